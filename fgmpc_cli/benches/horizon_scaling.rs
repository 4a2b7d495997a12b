//! Benchmark: the box-only quadrotor QP as the control horizon grows (issue 13 §3).
//!
//! For Nc = 3 … 100 (n = 4·Nc = 12 … 400 variables; Np = max(20, Nc)), the QP of
//! `ControllerConfig::quadrotor` with those horizons along the first [`STEPS`] samples of the
//! paper scenario's closed loop, driven by that horizon's own controller (200 FGM iterations +
//! up to 24 finish rounds). Every solver is judged by the same referee as `qp_solvers` (relative
//! cost gap ≤ 1e-6 against Clarabel at 1e-12, box violation ≤ 1e-7, at every step), with its
//! loosest passing tolerance; ours (FGM + Jacobi + active-set finish, the controller's solver)
//! with the fastest passing FGM iteration count. Per step: the median over the timed passes;
//! then the median and the worst step. Cold: every step from the solver's cold start (ours: from
//! U = 1⊗u(k−1); OSQP: warm_start off; DAQP: set up anew); warm: ours from the shifted previous
//! plan, OSQP from its previous x, y, DAQP from its previous working set. Clarabel has no warm
//! start (one row). Setup times (the others' factorisations; ours has none at run time) are
//! reported separately. Ours twice: the whole control step (forming f inside it) and the solve
//! alone on the controller's f (`box_blocks::solve`, checked bit for bit against the controller:
//! what the peers' figures cover), each at its own fastest passing FGM count; and our dual
//! active-set solver (`qp::dual`) on the same QP with the box as n hard rows (setup: its offline
//! design). Also: our cost per FGM iteration (200 iterations, no finish) against n².
//!
//! Run: `cargo bench -p fgmpc --bench horizon_scaling` (about 4 minutes; needs DAQP in `.venv`,
//! see `qp_solvers`). Writes `target/horizon_scaling.png` (`-- --figure PATH` elsewhere).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use fgmpc::plot::{Figure, Panel, Series, Stroke};
use fgmpc::report::{self, VARIANTS};
use mpc_core::controller::Settings;
use mpc_core::design::quadrotor::{paper_problem, paper_scenario, PREDICTION_HORIZON};
use mpc_core::design::{Design, HostController, Preconditioner, Problem};
use mpc_core::plant::quadrotor::{QuadrotorParams, SAMPLE_TIME_S};
use mpc_core::sim::closed_loop::{run, LoopOptions, Observer};
use mpc_core::sim::{Plant, QuadrotorPlant};
use serde_json::{json, Value};

#[allow(dead_code)] // qp_solvers uses the rest
mod common;

use common::*;

/// Control horizons swept.
const HORIZONS: [usize; 8] = [3, 5, 10, 16, 20, 30, 50, 100];
/// Closed-loop samples per horizon (the first 2 s of the paper scenario: the transient, where
/// the box is active, and the approach to the hover).
const STEPS: usize = 40;
/// FGM iteration counts tried before the finish.
const FGM_COUNTS: [u32; 9] = [0, 1, 2, 3, 5, 10, 20, 50, 100];
/// Largest n at which the FGM alone is searched (beyond, κ ≥ 10⁶ asks for more iterations than
/// the search's 65 536 or minutes of wall time).
const FGM_ALONE_MAX_N: usize = 120;
/// A solver whose single untimed pass along the loop takes longer is not tried at tighter
/// tolerances or larger n.
const PASS_BUDGET_S: f64 = 20.0;

fn passes(n: usize) -> usize {
    match n {
        0..=40 => 30,
        41..=200 => 10,
        _ => 5,
    }
}

fn problem(nc: usize) -> Problem {
    Problem {
        prediction_horizon: PREDICTION_HORIZON.max(nc),
        control_horizon: nc,
        ..paper_problem(&QuadrotorParams::default())
    }
}

/// One solver at one horizon and mode.
#[derive(Clone, Debug)]
struct Cell {
    setting: String,
    verdict: Verdict,
    setup: Option<f64>,
    times: StepTimes,
}

fn fmt_cell(c: &Option<Cell>) -> String {
    match c {
        Some(c) => format!(
            "{:>9.2} {:>9.2} {:>9}",
            c.times.median,
            c.times.worst,
            c.setup.map_or("-".into(), |s| format!("{s:.0}"))
        ),
        None => format!("{:>9} {:>9} {:>9}", "fails", "-", "-"),
    }
}

/// Ours: the fastest passing FGM count before the finish, warm or cold, chosen twice: by the
/// whole control step, and by the solve alone on the controller's f ([`time_blocks_alone`], the
/// part of our step that the peers' figures cover). Also the solve alone's settings.
fn ours(
    design: &Design,
    seq: &Sequence,
    overhead: f64,
    warm: bool,
) -> (Option<Cell>, Option<Cell>, Option<Settings<f64>>) {
    // The finish's round cap raised with n (the shipped 12 stop it short from n = 80 on: the
    // active set changes in more places per step at long horizons).
    let finish = report::Variant {
        polish_rounds: VARIANTS[2].polish_rounds.max(design.n() as u32),
        ..VARIANTS[2]
    };
    let (mut step, mut alone): (Option<Cell>, Option<Cell>) = (None, None);
    let mut alone_settings = None;
    let faster = |best: &Option<Cell>, cell: &Cell| {
        best.as_ref()
            .is_none_or(|b| cell.times.median < b.times.median)
    };
    for i in FGM_COUNTS {
        let settings = loop_settings::<f64>(finish, i, warm);
        let (plans, rounds) = fgm_loop(design, seq, settings, None);
        let verdict = judge_all(&seq.referees, &plans);
        if !verdict.pass() {
            continue;
        }
        let max_rounds = rounds.iter().copied().max().unwrap_or(0);
        let cell = |times| Cell {
            setting: format!("{i} it + ≤{max_rounds} rounds"),
            verdict,
            setup: None,
            times,
        };
        let times = step_times(
            &time_fgm_loop(design, seq, settings, passes(design.n())),
            overhead,
        );
        let c = cell(times);
        if faster(&step, &c) {
            step = Some(c);
        }
        if let Some(runs) = time_blocks_alone(design, seq, settings, passes(design.n())) {
            let c = cell(step_times(&runs, overhead));
            if faster(&alone, &c) {
                alone = Some(c);
                alone_settings = Some(settings);
            }
        }
    }
    (step, alone, alone_settings)
}

/// Our solver alone on the QPs the controller solved (the others are handed f ready): one
/// untimed pass of the controller along the sequence records each step's f and starting point
/// (the shifted previous solution, or U = 1⊗u(k−1) cold), then `passes` timed passes run
/// `box_blocks::solve` alone on them. Every solution is checked bit for bit against the
/// controller's own (a mismatch panics: the replay would not be the controller's solve). `None`
/// for a design without decoupled blocks (the dense path is not replayed here).
fn time_blocks_alone(
    design: &Design,
    seq: &Sequence,
    settings: Settings<f64>,
    passes: usize,
) -> Option<Vec<Vec<f64>>> {
    let buffers = design.buffers::<f64>();
    let data = buffers.data().expect("consistent buffers");
    let blocks = *data.blocks()?;
    let n = design.n();
    let mut c =
        HostController::new(&buffers, settings, &seq.u_prev[0]).expect("consistent buffers");
    let (mut fs, mut starts, mut solutions) = (vec![], vec![], vec![]);
    for k in 0..seq.x.len() {
        c.state.set_input(&data, &seq.u_prev[k]);
        let mut start = c.state.solution().to_vec();
        if settings.warm_start && k > 0 {
            data.shift_warm_start(&mut start);
        } else {
            data.cold_start(c.state.input(), &mut start);
        }
        c.step(&seq.x[k], &seq.y[k], &seq.reference[k]);
        fs.push(c.work.linear_term(n).to_vec());
        starts.push(start);
        solutions.push(c.state.solution().to_vec());
    }
    let (mut w, mut gradient) = (vec![0.0; n], vec![0.0; n]);
    let mut scratch = vec![0.0; blocks.scratch_len()];
    let mut z = vec![0.0; n];
    let runs = (0..passes)
        .map(|_| {
            (0..fs.len())
                .map(|k| {
                    z.copy_from_slice(&starts[k]);
                    let t = Instant::now();
                    mpc_core::box_blocks::solve(
                        &blocks,
                        black_box(&fs[k]),
                        &mut z,
                        &mut w,
                        &mut gradient,
                        &mut scratch,
                        &settings.fgm,
                        settings.polish_rounds,
                    );
                    let elapsed = t.elapsed().as_secs_f64() * 1e6;
                    let same = z
                        .iter()
                        .zip(&solutions[k])
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(
                        same,
                        "step {k}: the replayed solve differs from the controller's"
                    );
                    elapsed
                })
                .collect()
        })
        .collect();
    Some(runs)
}

/// Ours without the finish (FGM + Jacobi alone, warm-started): the smallest iteration count that
/// passes at every step, searched up to 65 536 where n ≤ [`FGM_ALONE_MAX_N`].
fn ours_fgm_alone(design: &Design, seq: &Sequence, overhead: f64) -> Option<Cell> {
    if design.n() > FGM_ALONE_MAX_N {
        return None;
    }
    let v = VARIANTS[1];
    let i = loop_iterations::<f64>(design, seq, v)?;
    let settings = loop_settings::<f64>(v, i, true);
    let (plans, _) = fgm_loop(design, seq, settings, None);
    Some(Cell {
        setting: format!("{i} it"),
        verdict: judge_all(&seq.referees, &plans),
        setup: None,
        times: step_times(
            &time_fgm_loop(design, seq, settings, passes(design.n())),
            overhead,
        ),
    })
}

/// Our cost of one FGM iteration (no finish, cold, 200 iterations per step), ns.
fn ns_per_iteration(design: &Design, seq: &Sequence, overhead: f64) -> f64 {
    let plain_fgm = Settings::<f64> {
        polish_rounds: 0,
        ..loop_settings(VARIANTS[1], 200, false)
    };
    let t = step_times(&time_fgm_loop(design, seq, plain_fgm, 3), overhead);
    t.median * 1e3 / 200.0
}

/// A Rust solver's loosest passing tolerance and its timed passes; `None` if none passes or a
/// pass exceeds [`PASS_BUDGET_S`] (`slow` is then set).
fn rust_solver(
    seq: &Sequence,
    overhead: f64,
    n: usize,
    slow: &mut bool,
    mut pass: impl FnMut(f64, Option<(&mut Vec<f64>, &mut Vec<f64>)>) -> Vec<nalgebra::DVector<f64>>,
) -> Option<Cell> {
    if *slow {
        return None;
    }
    for eps in LADDER {
        let (zs, t) = timed(|| pass(eps, None));
        if t * 1e-6 > PASS_BUDGET_S {
            *slow = true;
            return None;
        }
        if !judge_all(&seq.referees, &zs).pass() {
            continue;
        }
        let (mut setups, mut samples) = (vec![], vec![]);
        let mut verdict = Verdict::worst_of([]);
        for _ in 0..passes(n) {
            let mut t = vec![];
            let zs = pass(eps, Some((&mut setups, &mut t)));
            verdict = verdict.worst(judge_all(&seq.referees, &zs));
            samples.push(t);
        }
        if verdict.pass() {
            return Some(Cell {
                setting: format!("{eps:.0e}"),
                verdict,
                setup: Some(median(&setups)),
                times: step_times(&samples, overhead),
            });
        }
    }
    None
}

/// Our dual active-set method (`qp::dual`, method §2.4.3) on the same box QP, the box as n hard
/// rows: set up once (H = RᵀR and M = R⁻¹, in H's decoupled blocks when it has them; the setup
/// is that design, timed), then one solve per step, warm-started from the previous working set or
/// cold (the working set forgotten before each step): z per step, and (setup µs, step µs) if timed.
fn dual_loop(
    seq: &Sequence,
    eps: f64,
    warm: bool,
    times: Option<(&mut Vec<f64>, &mut Vec<f64>)>,
) -> Vec<nalgebra::DVector<f64>> {
    use mpc_core::design::constraints::DualQpDesign;
    use mpc_core::qp::{dual, QpSettings, QpWork};
    let qp0 = &seq.referees[0].qp;
    let n = qp0.linear.len();
    let (buffers, setup) = timed(|| {
        let identity = nalgebra::DMatrix::<f64>::identity(n, n);
        DualQpDesign::new(&qp0.hessian, &identity, n, &nalgebra::DVector::zeros(0))
            .expect("H is positive definite")
            .buffers::<f64>()
    });
    let data = buffers.data().expect("consistent buffers");
    let mut floats = vec![0.0; QpWork::<f64>::floats_len(n)];
    let mut indices = vec![0u16; QpWork::<f64>::indices_len(n, n)];
    let mut work = QpWork::new(&mut floats, &mut indices);
    let settings = QpSettings {
        max_iterations: 10 * n as u32 + 200,
        tolerance: eps,
        warm_start: warm,
    };
    let mut zs = vec![];
    let mut step = vec![];
    let mut z = vec![0.0; n];
    for r in &seq.referees {
        if !warm {
            work.reset();
        }
        let (f, lo, hi) = (
            r.qp.linear.as_slice(),
            r.qp.lower.as_slice(),
            r.qp.upper.as_slice(),
        );
        let (report, t) = timed(|| dual::solve(&data, f, lo, hi, &mut z, &mut work, &settings));
        zs.push(if report.status.converged() {
            nalgebra::DVector::from_row_slice(&z)
        } else {
            nalgebra::DVector::from_element(n, f64::NAN)
        });
        step.push(t);
    }
    if let Some((s, t)) = times {
        s.push(setup);
        t.extend(step);
    }
    zs
}

/// DAQP's jobs on the horizon's box QP (`qp_peers.py`): H, the box and the loop's linear terms.
fn daqp_spec(seq: &Sequence, n: usize, jobs: Vec<Value>) -> Value {
    let qp = &seq.referees[0].qp;
    json!({
        "H": (0..n).map(|i| qp.hessian.row(i).iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
        "lb": qp.lower.iter().copied().collect::<Vec<_>>(),
        "ub": qp.upper.iter().copied().collect::<Vec<_>>(),
        "sequences": {"loop": vectors(seq.referees.iter().map(|r| r.qp.linear.clone()))},
        "jobs": jobs,
    })
}

/// DAQP's warm job through its C library in-process (`daqp_c`, benches/daqp_harness.c: each
/// sample timed around its update and its solve, as our solve alone is timed), `passes` passes.
fn daqp_c_job(eps: f64, passes: usize) -> Value {
    json!({"solver": "daqp_c", "eps": eps, "sequence": "loop", "mode": "warm", "passes": passes})
}

/// DAQP (Python, own clock) cold and warm along the sequence; the same warm through its C
/// library, timed as ours ([`daqp_c_job`]); the version; the warm tolerance that passed.
#[allow(clippy::type_complexity)] // the cells as the table takes them
fn daqp(
    seq: &Sequence,
    n: usize,
) -> (
    Option<Cell>,
    Option<Cell>,
    Option<Cell>,
    String,
    Option<f64>,
) {
    let spec = |jobs: Vec<Value>| daqp_spec(seq, n, jobs);
    let mut ladder = vec![];
    for mode in ["cold", "warm"] {
        for eps in LADDER {
            ladder.push(json!({"solver": "daqp", "eps": eps, "sequence": "loop", "mode": mode, "passes": 1}));
        }
    }
    let (versions, results) = run_peers(&spec(ladder), "horizon-ladder");
    let chosen = |mode: &str| {
        results
            .iter()
            .filter(|r| r["mode"] == mode)
            .find(|r| judge_all(&seq.referees, &peer_z(r)).pass())
            .and_then(|r| r["eps"].as_f64())
    };
    let mut jobs = vec![];
    for mode in ["cold", "warm"] {
        if let Some(eps) = chosen(mode) {
            jobs.push(json!({"solver": "daqp", "eps": eps, "sequence": "loop", "mode": mode, "passes": passes(n)}));
        }
    }
    let warm_eps = chosen("warm");
    if let Some(eps) = warm_eps {
        jobs.push(daqp_c_job(eps, passes(n)));
    }
    let (_, timing) = run_peers(&spec(jobs), "horizon-timing");
    let cell = |solver: &str, mode: &str| {
        timing
            .iter()
            .find(|r| r["solver"] == solver && r["mode"] == mode)
            .map(|r| Cell {
                setting: format!("{:.0e}", r["eps"].as_f64().unwrap_or(f64::NAN)),
                verdict: judge_all(&seq.referees, &peer_z(r)),
                setup: Some(median(&f64s(&r["setup_us"]))),
                times: step_times(&peer_solve_us(r), 0.0),
            })
    };
    let version = versions["daqp"].as_str().unwrap_or("?").to_string();
    (
        cell("daqp", "cold"),
        cell("daqp", "warm"),
        cell("daqp_c", "warm"),
        version,
        warm_eps,
    )
}

/// "lo–hi" of a series.
fn range(v: &[f64]) -> String {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    format!("{lo:.2}–{hi:.2}")
}

/// Rounds of the interleaved comparison of our solve alone with DAQP's C library.
const PAIRED_ROUNDS: usize = 10;

/// Our solve alone (warm, `settings`) and DAQP's C library (warm, `eps`) timed in turn in
/// [`PAIRED_ROUNDS`] rounds, a share of the passes each: a process here runs at one of two
/// speed levels about 1.6× apart, and the table's rows time one solver after the other, so
/// their ratio depends on where each landed; the ratio per round does not. Returns the rounds'
/// warm medians (ours, DAQP's), µs.
fn paired_rounds(
    design: &Design,
    seq: &Sequence,
    overhead: f64,
    settings: Settings<f64>,
    eps: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = design.n();
    let share = (passes(n) / PAIRED_ROUNDS).max(2);
    let (mut ours, mut theirs) = (vec![], vec![]);
    for _ in 0..PAIRED_ROUNDS {
        let Some(runs) = time_blocks_alone(design, seq, settings, share) else {
            break;
        };
        ours.push(step_times(&runs, overhead).median);
        let (_, r) = run_peers(
            &daqp_spec(seq, n, vec![daqp_c_job(eps, share)]),
            "horizon-paired",
        );
        theirs.push(step_times(&peer_solve_us(&r[0]), 0.0).median);
    }
    (ours, theirs)
}

/// The QPs of the horizon's own closed loop.
fn sequence(plain: &Design, jacobi: &Design) -> Sequence {
    let params = QuadrotorParams::default();
    let scenario = paper_scenario(&params);
    let buffers = jacobi.buffers::<f64>();
    let mut controller =
        HostController::new(&buffers, exact_settings(), &scenario.u_prev).expect("buffers");
    let mut plant = QuadrotorPlant::new(params);
    plant.set_state(&scenario.x0).expect("the scenario's state");
    let reference = scenario.reference.to_vec();
    let trajectory = run(
        &mut plant,
        &mut controller,
        &mut Observer::FullState,
        &|_t: f64| reference.clone(),
        LoopOptions {
            steps: STEPS,
            sample_time_s: SAMPLE_TIME_S,
            measure_time: false,
        },
    )
    .expect("the closed loop runs");
    sequence_of(plain, &scenario, &trajectory)
}

/// One solver's cells at one horizon.
struct Row {
    /// The name in the tables and the figure's legend.
    name: &'static str,
    /// The name in the summary's header.
    short: &'static str,
    /// Whether the figure's cold panel shows it (not for a row without cold figures, or with
    /// the same ones warm and cold).
    cold_panel: bool,
    cold: Option<Cell>,
    warm: Option<Cell>,
}

struct Line {
    np: usize,
    n: usize,
    design_s: f64,
    kappa: f64,
    ns_iter: f64,
    cells: Vec<Row>,
}

fn main() {
    let started = Instant::now();
    let args: Vec<String> = std::env::args().collect();
    let figure = args
        .iter()
        .position(|a| a == "--figure")
        .and_then(|i| args.get(i + 1))
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target/horizon_scaling.png"));
    // `-- 50 100`: only those control horizons.
    let chosen: Vec<usize> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let overhead = timer_overhead_us();
    println!(
        "box-only quadrotor QP (method §3.1) against the control horizon: Np = max(20, Nc), n = 4·Nc; \
         {STEPS} closed-loop steps per horizon"
    );
    println!(
        "referee: (J − J*)/|J*| ≤ {GOAL:e} against Clarabel at 1e-12 and box ≤ {BOX_TOL:e} at every step; times in µs \
         (median step, worst step, setup), per step the median over the timed passes"
    );
    let mut lines: Vec<Line> = vec![];
    let (mut osqp_slow_cold, mut osqp_slow_warm, mut clarabel_slow) = (false, false, false);
    let mut daqp_version = String::new();
    // Per n: DAQP's C time over our solve alone's, interleaved (median and range over rounds).
    let mut paired: Vec<(usize, f64, String)> = vec![];
    for nc in HORIZONS
        .into_iter()
        .filter(|nc| chosen.is_empty() || chosen.contains(nc))
    {
        let p = problem(nc);
        let (np, n) = (p.prediction_horizon, nc * 4);
        let (jacobi, design_s) = {
            let t = Instant::now();
            let d = Design::new(p.clone(), Preconditioner::Jacobi).expect("designs");
            (d, t.elapsed().as_secs_f64())
        };
        let plain = Design::new(p, Preconditioner::None).expect("designs");
        let seq = sequence(&plain, &jacobi);
        let (cold, cold_alone, _) = ours(&jacobi, &seq, overhead, false);
        let (warm, warm_alone, alone_settings) = ours(&jacobi, &seq, overhead, true);
        let row = |name, short, cold, warm| Row {
            name,
            short,
            cold_panel: true,
            cold,
            warm,
        };
        let mut cells = vec![
            row("ours: FGM + Jacobi + finish (f64)", "ours", cold, warm),
            row(
                "ours: the same, solve alone (f given)",
                "ours, solve alone",
                cold_alone,
                warm_alone,
            ),
        ];
        let mut dual_slow = false;
        let cold = rust_solver(&seq, overhead, n, &mut dual_slow, |eps, t| {
            dual_loop(&seq, eps, false, t)
        });
        let warm = rust_solver(&seq, overhead, n, &mut dual_slow, |eps, t| {
            dual_loop(&seq, eps, true, t)
        });
        cells.push(row(
            "ours: dual active set (f64)",
            "ours, dual AS",
            cold,
            warm,
        ));
        cells.push(Row {
            cold_panel: false,
            ..row(
                "ours: FGM + Jacobi alone (f64; warm only, n ≤ 120)",
                "ours, FGM alone",
                None,
                ours_fgm_alone(&jacobi, &seq, overhead),
            )
        });
        let cold = rust_solver(&seq, overhead, n, &mut osqp_slow_cold, |eps, t| {
            osqp_loop(&seq, eps, false, t)
        });
        let warm = rust_solver(&seq, overhead, n, &mut osqp_slow_warm, |eps, t| {
            osqp_loop(&seq, eps, true, t)
        });
        cells.push(row("OSQP 0.6 (ADMM, polish)", "OSQP", cold, warm));
        let cd = clarabel_data(&seq.referees[0].qp);
        let c = rust_solver(&seq, overhead, n, &mut clarabel_slow, |eps, t| {
            clarabel_loop(&cd, &seq, eps, t)
        });
        cells.push(Row {
            cold_panel: false,
            ..row(
                "Clarabel 0.11 (IPM, no warm start)",
                "Clarabel",
                c.clone(),
                c,
            )
        });
        let (dc, dw, dw_c, v, warm_eps) = daqp(&seq, n);
        daqp_version = v;
        cells.push(row("DAQP (Python, own clock)", "DAQP", dc, dw));
        cells.push(Row {
            cold_panel: false,
            ..row("DAQP (C in-process, update + solve)", "DAQP C", None, dw_c)
        });
        // Our solve alone and DAQP's C library on equal terms, interleaved.
        if let (Some(settings), Some(eps)) = (alone_settings, warm_eps) {
            let (o, d) = paired_rounds(&jacobi, &seq, overhead, settings, eps);
            let ratios: Vec<f64> = d.iter().zip(&o).map(|(d, o)| d / o).collect();
            if !ratios.is_empty() {
                println!(
                    "n = {n}: our solve alone and DAQP's C library (update + solve), warm, interleaved in {} rounds: \
                     per round the loop's median µs: ours {}, DAQP {}; DAQP's time over ours per round: median {:.2} (range {}; > 1: ours faster)",
                    ratios.len(),
                    range(&o),
                    range(&d),
                    median(&ratios),
                    range(&ratios)
                );
                paired.push((n, median(&ratios), range(&ratios)));
            }
        }
        let line = Line {
            np,
            n,
            design_s,
            kappa: jacobi.condition_number(),
            ns_iter: ns_per_iteration(&jacobi, &seq, overhead),
            cells,
        };
        println!(
            "\n== Nc = {nc}, Np = {np}, n = {n}: design {:.3} s ({:?} condensing), κ(D H D) = {:.2e}; ours per FGM iteration {:.0} ns = {:.3} ns·n⁻²·10³ ==",
            line.design_s,
            jacobi.condensing(),
            line.kappa,
            line.ns_iter,
            line.ns_iter / (n * n) as f64 * 1e3
        );
        println!(
            "{:<36} {:<22} {:>9} {:>9} {:>9} | {:<22} {:>9} {:>9} {:>9}",
            "solver",
            "cold: setting",
            "median",
            "worst",
            "setup",
            "warm: setting",
            "median",
            "worst",
            "setup"
        );
        for Row {
            name,
            cold: c,
            warm: w,
            cold_panel,
            ..
        } in &line.cells
        {
            let setting = |c: &Option<Cell>| {
                c.as_ref().map_or("-".into(), |c| {
                    format!("{} ({:.0e})", c.setting, c.verdict.gap.max(0.0))
                })
            };
            // A warm-only row (no cold figures by design) is not a failure.
            let cold = if c.is_none() && !cold_panel {
                format!("{:<22} {:>9} {:>9} {:>9}", "(warm only)", "-", "-", "-")
            } else {
                format!("{:<22} {}", setting(c), fmt_cell(c))
            };
            println!("{name:<36} {cold} | {:<22} {}", setting(w), fmt_cell(w));
        }
        lines.push(line);
    }

    // ----- summary: median step, warm and cold, against n
    println!("\nsummary: median step µs (warm / cold) against n; ratio: the solver's warm median over ours (the whole step)");
    let rows = &lines[0].cells;
    print!("{:>5} {:>5} {:>9} {:>8}", "n", "Np", "κ", "ns/it");
    for r in rows {
        print!(" | {:>19}", r.short);
    }
    println!();
    for l in &lines {
        print!(
            "{:>5} {:>5} {:>9.1e} {:>8.0}",
            l.n, l.np, l.kappa, l.ns_iter
        );
        let ours_warm = l.cells[0].warm.as_ref().map(|c| c.times.median);
        for Row {
            cold: c, warm: w, ..
        } in &l.cells
        {
            let m = |c: &Option<Cell>| {
                c.as_ref()
                    .map_or("-".into(), |c| format!("{:.1}", c.times.median))
            };
            let ratio = match (w, ours_warm) {
                (Some(w), Some(o)) => format!("{:.1}×", w.times.median / o),
                _ => "-".into(),
            };
            print!(" | {:>7}/{:>6} {:>5}", m(w), m(c), ratio);
        }
        println!();
    }
    if osqp_slow_cold || osqp_slow_warm || clarabel_slow {
        println!(
            "note: a solver with a pass over {PASS_BUDGET_S} s was not tried further (OSQP cold {osqp_slow_cold}, warm {osqp_slow_warm}; Clarabel {clarabel_slow})"
        );
    }
    println!("DAQP {daqp_version}");
    println!(
        "\nour solve alone and DAQP's C library (update + solve) on equal terms, warm, interleaved in {PAIRED_ROUNDS} rounds: \
         DAQP's time over ours, median of the rounds (range; > 1: ours faster)"
    );
    for (n, m, r) in &paired {
        println!("  n = {n:>3}: {m:.2} ({r})");
    }
    let looser = LOOSER_ORACLE.load(std::sync::atomic::Ordering::Relaxed);
    if looser > 0 {
        println!(
            "note: at {looser} QPs the oracle at 1e-12 stopped short (insufficient progress); their optimum is Clarabel's at 1e-11 … 1e-9"
        );
    }

    // ----- figure: log10 of the median step against log10 n
    let series = |warm: bool| {
        rows.iter()
            .enumerate()
            .filter(|(_, r)| warm || r.cold_panel)
            .map(|(i, r)| Series {
                name: r.name.into(),
                points: lines
                    .iter()
                    .filter_map(|l| {
                        let r = &l.cells[i];
                        let c = if warm { &r.warm } else { &r.cold };
                        c.as_ref()
                            .map(|c| ((l.n as f64).log10(), c.times.median.max(1e-3).log10()))
                    })
                    .collect(),
                stroke: Stroke::Solid,
                color: i,
            })
            .collect::<Vec<_>>()
    };
    let mut warm_panel = series(true);
    warm_panel.push(Series {
        name: "ours: one FGM iteration (ns → µs·10³)".into(),
        points: lines
            .iter()
            .map(|l| ((l.n as f64).log10(), (l.ns_iter).log10()))
            .collect(),
        stroke: Stroke::Dashed,
        color: rows.len(),
    });
    let fig = Figure {
        caption: "box-only quadrotor QP: median closed-loop step to a 1e-6 cost gap against n (log10-log10); cargo bench -p fgmpc --bench horizon_scaling".into(),
        x_label: "log10 n".into(),
        panels: vec![
            Panel {
                title: "warm-started: log10 µs (dashed: one FGM iteration, log10 ns)".into(),
                series: warm_panel,
            },
            Panel {
                title: "cold start at every step: log10 µs".into(),
                series: series(false),
            },
        ],
        columns: 2,
        panel_size: (720, 520),
    };
    if let Some(dir) = figure.parent() {
        let _ = std::fs::create_dir_all(dir);
    }
    match fig.render(&figure) {
        Ok(text) => println!(
            "figure: {}{}",
            figure.display(),
            if text { "" } else { " (no font: no text)" }
        ),
        Err(e) => println!("figure not written: {e}"),
    }
    println!("bench wall time {:.0} s", started.elapsed().as_secs_f64());
}
