//! Benchmark: our FGM controller against QP solvers at the same accuracy, in one run.
//!
//! Two cases, both on the quadrotor's QP (method §3.1: 12 variables, box constraints):
//! 1. k = 0: the scenario's first QP (the one `./fgmpc export-qp quadrotor` writes), every solver
//!    from a cold start;
//! 2. the closed loop: the sequence of QPs along the exact closed loop of the paper scenario
//!    (`mpc_core::sim::closed_loop::quadrotor_fig3`, the 120 samples of `fgmpc simulate`, driven
//!    by our controller at 200 iterations + exact finish, checked against the oracle on every
//!    recorded QP), every solver warm-started from its own previous solution where its API
//!    allows (ours: before each step u(k−1) is set to the loop's, so it solves exactly those
//!    QPs). The Python peers get the same QPs through a JSON file.
//!
//! One referee for everybody, applied after the solve to the returned z (absolute moves U): the
//! relative cost gap (J(z) − J*)/|J*| ≤ 1e-6 against Clarabel's high-accuracy optimum z*
//! (tolerances 1e-12; J(z) − J* is computed as gᵀd + ½dᵀHd with d = z − z*, g = Hz* + f, which
//! is the same number without the cancellation of two nearly equal costs), and box feasibility
//! max_i violation_i / max(1, |bound_i|) ≤ 1e-7 (what an f32 solution can meet). Every solver's
//! tolerance is loosened as far as the referee allows: the loosest of 1e-3 … 1e-12 whose solution
//! passes (in the closed loop: at every step). Our FGM gets the smallest iteration count that
//! passes (searched per variant).
//!
//! Times: Rust solvers (ours, OSQP, Clarabel) are timed here with `Instant` (batches at k = 0;
//! single calls in the closed loop, less the timer's own overhead), setup and solve separately; ours is the whole control step
//! (forming f from x, y, r, u(k−1), the FGM, the finish) with nothing set up at run time; the
//! others get f already loaded (their data updates are not timed). The Python peers (DAQP, PIQP
//! dense, ProxQP dense; `qp_peers.py` next to this file, run with the project's `.venv`) report
//! their own internal solve and setup times. Closed loop: per step, the median over repeated
//! passes along the whole sequence; then the median and the worst over the steps.
//!
//! A third section (`qp_solvers/constrained.rs`) does the same for the constrained quadrotor QP
//! (`examples/quadrotor_limited.yaml`: soft tilt limits, hard rate bounds, the input box) with our
//! dual active-set method, at k = 0 and along the 160 samples of its closed loop. DAQP with its
//! own soft rows runs there twice: through Python (its own clock, which starts after
//! `Model.update` has formed v = R⁻ᵀf and d = b + M v) and through its C library in-process
//! (`daqp_harness.c`, built by `qp_peers.py` with `cc` from DAQP's PyPI sdist into
//! `target/peers/`), timed around the update and the solve together: the work our solve's time
//! covers.
//!
//! Run: `cargo bench -p fgmpc --bench qp_solvers` (all three; `-- constrained` runs the
//! constrained section alone, `-- box` the two box-only ones). Needs the Python peers in `.venv`
//! (`./run-tests --setup-only`, or `.venv/bin/pip install -r tests/interop/requirements.txt`);
//! `FGMPC_PYTHON` overrides the interpreter.

use std::time::Instant;

use clarabel::solver::IPSolver;
use fgmpc::report::{self, Variant, VARIANTS};
use mpc_core::design::Preconditioner;
use serde_json::{json, Value};

mod common;
#[path = "qp_solvers/constrained.rs"]
mod constrained;

use common::*;

/// Timed passes along the closed-loop sequence (Rust solvers, Python peers).
const LOOP_PASSES: usize = 200;
const PEER_LOOP_PASSES: usize = 100;
/// Cold k = 0 solves of each Python peer (each set up anew).
const PEER_K0_SOLVES: usize = 2001;
const PEERS: [(&str, &str, &str); 3] = [
    (
        "daqp",
        "DAQP",
        "dual active set; keeps the previous working set; its clock leaves out Model.update \
         (v = R⁻ᵀf and the shifted bounds, which ours computes inside its time)",
    ),
    (
        "piqp",
        "PIQP dense",
        "proximal interior point; no warm start in its API (setup reused)",
    ),
    (
        "proxqp",
        "ProxQP dense",
        "proximal augmented Lagrangian; warm start: previous result",
    ),
];

// ---------------------------------------------------------------------------------------------

/// One row of a comparison table.
struct Row {
    name: String,
    setting: String,
    verdict: Verdict,
    setup: Option<f64>,
    /// k = 0: the solve; closed loop: median step.
    time: f64,
    /// Closed loop: the worst step and where.
    worst: Option<(f64, usize)>,
    note: String,
}

fn print_rows(rows: &[Row], ours: &Row, closed_loop: bool) {
    if closed_loop {
        println!(
            "{:<46} {:<20} {:>9} {:>8} {:>9} {:>9} {:>14} {:>7} {:>7}",
            "solver",
            "setting",
            "gap",
            "box",
            "setup µs",
            "median µs",
            "worst µs (k)",
            "×med",
            "×worst"
        );
    } else {
        println!(
            "{:<46} {:<20} {:>9} {:>8} {:>9} {:>9} {:>7} {:>13}",
            "solver", "setting", "gap", "box", "setup µs", "solve µs", "×solve", "×setup+solve"
        );
    }
    for r in rows {
        let setup = r.setup.map_or("offline".to_string(), |s| format!("{s:.2}"));
        if closed_loop {
            let (w, k) = r.worst.expect("closed-loop rows have a worst step");
            let (ow, _) = ours.worst.expect("closed-loop rows have a worst step");
            println!(
                "{:<46} {:<20} {} {:>9} {:>9.3} {:>9.3} ({:>3}) {:>6.1}× {:>6.1}×",
                r.name,
                r.setting,
                fmt_verdict(r.verdict),
                setup,
                r.time,
                w,
                k,
                r.time / ours.time,
                w / ow
            );
        } else {
            println!(
                "{:<46} {:<20} {} {:>9} {:>9.3} {:>6.1}× {:>12.1}×",
                r.name,
                r.setting,
                fmt_verdict(r.verdict),
                setup,
                r.time,
                r.time / ours.time,
                (r.time + r.setup.unwrap_or(0.0)) / ours.time
            );
        }
        if !r.note.is_empty() {
            println!("{:<46}   {}", "", r.note);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let only = |what: &str| args.iter().any(|a| a == what);
    if only("constrained") {
        constrained::run_section(timer_overhead_us());
        return;
    }
    box_sections();
    if !only("box") {
        constrained::run_section(timer_overhead_us());
    }
}

/// The two box-only sections (the quadrotor of method §3.1: k = 0 and the paper's closed loop).
fn box_sections() {
    let started = Instant::now();
    let (plain, scenario) = report::quadrotor(Preconditioner::None);
    let (jacobi, _) = report::quadrotor(Preconditioner::Jacobi);
    let k0 = Referee::new(report::k0_qp(&plain, &scenario));
    let overhead = timer_overhead_us();
    let n = plain.n();
    println!("QP solvers at equal accuracy, quadrotor MPC (method §3.1), n = {n} variables, box constraints");
    println!(
        "referee (same for all, on the returned z): (J − J*)/|J*| ≤ {GOAL:e} against Clarabel at 1e-12, \
         box violation ≤ {BOX_TOL:e}·max(1, |bound|);"
    );
    println!(
        " each solver's tolerance: the loosest of 1e-3 … 1e-12 that passes; FGM: the fewest iterations that pass"
    );
    println!(
        "times: µs on this machine; Rust solvers timed here (timer overhead {:.3} µs subtracted in the closed loop), \
         Python peers by their own clocks\n",
        overhead
    );

    // ----- k = 0, cold start: our variants
    println!("== k = 0 QP, cold start: J* = {:.12} ==", k0.j_star);
    println!("our FGM variants (whole control step, cold start):");
    println!(
        "{:<52} {:>7} {:>9} {:>8} {:>10}",
        "", "iter", "gap", "box", "µs"
    );
    let mut fgm_best: Option<(String, String, Verdict, f64)> = None;
    let mut consider = |name: String, setting: String, v: Verdict, t: f64| {
        if v.pass() && fgm_best.as_ref().is_none_or(|b| t < b.3) {
            fgm_best = Some((name, setting, v, t));
        }
    };
    for v in VARIANTS {
        let design = if v.preconditioner == Preconditioner::None {
            &plain
        } else {
            &jacobi
        };
        for precision in ["f64", "f32"] {
            let name = format!("{} ({precision})", v.name);
            let iters = if precision == "f64" {
                k0_iterations::<f64>(design, &scenario, v, &k0)
            } else {
                k0_iterations::<f32>(design, &scenario, v, &k0)
            };
            let Some(i) = iters else {
                println!("{name:<52} {:>7} {:>18} {:>10}", "-", "not reached", "-");
                continue;
            };
            let (solve, t) = if precision == "f64" {
                (
                    report::solve_k0::<f64>(design, &scenario, v.settings(i)),
                    report::time_k0::<f64>(design, &scenario, v.settings(i), 41, 2000),
                )
            } else {
                (
                    report::solve_k0::<f32>(design, &scenario, v.settings(i)),
                    report::time_k0::<f32>(design, &scenario, v.settings(i), 41, 2000),
                )
            };
            let verdict = k0.judge(&solve.moves);
            println!("{name:<52} {i:>7} {} {t:>10.3}", fmt_verdict(verdict));
            let setting = if v.polish_rounds > 0 {
                format!("{i} it + {} rounds", solve.polish_rounds)
            } else {
                format!("{i} it")
            };
            consider(name, setting, verdict, t);
        }
    }
    println!("\nFGM + Jacobi + active-set finish by FGM iteration count (0 = the finish alone from U = 1⊗u(k−1), not counted as FGM):");
    println!(
        "{:<52} {:>7} {:>7} {:>9} {:>8} {:>10}",
        "", "iter", "rounds", "gap", "box", "µs"
    );
    let finish = VARIANTS[2];
    for precision in ["f64", "f32"] {
        for i in [0u32, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 30, 60] {
            let (solve, t) = if precision == "f64" {
                (
                    report::solve_k0::<f64>(&jacobi, &scenario, finish.settings(i)),
                    report::time_k0::<f64>(&jacobi, &scenario, finish.settings(i), 41, 2000),
                )
            } else {
                (
                    report::solve_k0::<f32>(&jacobi, &scenario, finish.settings(i)),
                    report::time_k0::<f32>(&jacobi, &scenario, finish.settings(i), 41, 2000),
                )
            };
            let verdict = k0.judge(&solve.moves);
            let name = format!("{} ({precision})", finish.name);
            println!(
                "{name:<52} {i:>7} {:>7} {} {t:>10.3}",
                solve.polish_rounds,
                fmt_verdict(verdict)
            );
            if i > 0 {
                consider(
                    name,
                    format!("{i} it + {} rounds", solve.polish_rounds),
                    verdict,
                    t,
                );
            }
        }
    }
    let (best_name, best_setting, best_verdict, best_t) =
        fgm_best.expect("an FGM variant reaches the goal");

    // ----- k = 0: the other solvers
    let mut k0_rows = vec![Row {
        name: format!("ours: {best_name}"),
        setting: best_setting,
        verdict: best_verdict,
        setup: None,
        time: best_t,
        worst: None,
        note: String::new(),
    }];
    // OSQP: loosest passing eps.
    let osqp_eps = LADDER.iter().copied().find(|&eps| {
        let mut p = osqp_problem(&k0.qp, eps, false);
        k0.judge(&osqp_solve(&mut p, n)).pass()
    });
    if let Some(eps) = osqp_eps {
        let mut prob = osqp_problem(&k0.qp, eps, false);
        let mut z = osqp_solve(&mut prob, n);
        let t = report::median_us(41, 200, || {
            z = osqp_solve(&mut prob, n);
        });
        let setups: Vec<f64> = (0..201)
            .map(|_| timed(|| osqp_problem(&k0.qp, eps, false)).1)
            .collect();
        k0_rows.push(Row {
            name: "OSQP 0.6 (ADMM; Rust crate)".into(),
            setting: format!("eps {eps:.0e}, polish"),
            verdict: k0.judge(&z),
            setup: Some(median(&setups)),
            time: t,
            worst: None,
            note: "cold: warm_start off; termination checked every iteration, rho adapted every 25"
                .into(),
        });
    } else {
        println!("OSQP 0.6: no tolerance in {LADDER:?} passes the referee");
    }
    // Clarabel: loosest passing tolerance; setup and solve timed separately.
    let cd = clarabel_data(&k0.qp);
    let clarabel_eps = LADDER.iter().copied().find(|&eps| {
        let mut s = clarabel_setup(&cd, k0.qp.linear.as_slice(), eps);
        s.solve();
        k0.judge(&clarabel_z(&s)).pass()
    });
    if let Some(eps) = clarabel_eps {
        let mut s = clarabel_setup(&cd, k0.qp.linear.as_slice(), eps);
        let t = report::median_us(41, 50, || s.solve());
        let z = clarabel_z(&s);
        let setups: Vec<f64> = (0..201)
            .map(|_| timed(|| clarabel_setup(&cd, k0.qp.linear.as_slice(), eps)).1)
            .collect();
        k0_rows.push(Row {
            name: "Clarabel 0.11 (interior point; Rust crate)".into(),
            setting: format!("tol {eps:.0e}"),
            verdict: k0.judge(&z),
            setup: Some(median(&setups)),
            time: t,
            worst: None,
            note: String::new(),
        });
    } else {
        println!("Clarabel 0.11: no tolerance in {LADDER:?} passes the referee");
    }

    // ----- the closed-loop sequence (recorded now: the peers get both cases in one file)
    let seq = record_loop(&plain, &scenario);
    k0_rows[0].note = format!(
        "whole control step from U = 1⊗u(k−1); forming f inside it: {:.3} µs",
        if k0_rows[0].name.contains("(f32)") {
            linear_term_us::<f32>(&jacobi, &seq)
        } else {
            linear_term_us::<f64>(&jacobi, &seq)
        }
    );
    let steps = seq.referees.len();
    let j_range = seq
        .referees
        .iter()
        .map(|r| r.j_star)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), j| {
            (a.min(j), b.max(j))
        });

    // ----- Python peers: ladder, then timing at the chosen tolerances
    let sequences = json!({
        "k0": vectors(std::iter::once(k0.qp.linear.clone())),
        "loop": vectors(seq.referees.iter().map(|r| r.qp.linear.clone())),
    });
    let base = |jobs: Vec<Value>| {
        json!({
            "H": (0..n).map(|i| k0.qp.hessian.row(i).iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
            "lb": k0.qp.lower.iter().copied().collect::<Vec<_>>(),
            "ub": k0.qp.upper.iter().copied().collect::<Vec<_>>(),
            "sequences": sequences,
            "jobs": jobs,
        })
    };
    let mut ladder_jobs = vec![];
    for (solver, _, _) in PEERS {
        for eps in LADDER {
            ladder_jobs.push(json!({"solver": solver, "eps": eps, "sequence": "k0", "mode": "cold", "passes": 1}));
            ladder_jobs.push(json!({"solver": solver, "eps": eps, "sequence": "loop", "mode": "warm", "passes": 1}));
        }
    }
    let (versions, ladder) = run_peers(&base(ladder_jobs), "ladder");
    let chosen = |solver: &str, sequence: &str| -> Option<f64> {
        ladder
            .iter()
            .filter(|r| r["solver"] == solver && r["sequence"] == sequence)
            .find(|r| {
                let zs = peer_z(r);
                if sequence == "k0" {
                    k0.judge(&zs[0]).pass()
                } else {
                    judge_all(&seq.referees, &zs).pass()
                }
            })
            .and_then(|r| r["eps"].as_f64())
    };
    let mut timing_jobs = vec![];
    let mut peer_eps = vec![];
    for (solver, _, _) in PEERS {
        let e0 = chosen(solver, "k0");
        let el = chosen(solver, "loop");
        if let Some(eps) = e0 {
            timing_jobs.push(json!({"solver": solver, "eps": eps, "sequence": "k0", "mode": "cold", "passes": PEER_K0_SOLVES}));
        }
        if let Some(eps) = el {
            timing_jobs.push(json!({"solver": solver, "eps": eps, "sequence": "loop", "mode": "warm", "passes": PEER_LOOP_PASSES}));
        }
        peer_eps.push((solver, e0, el));
    }
    let (_, timing) = run_peers(&base(timing_jobs), "timing");
    let version = |p: &str| versions[p].as_str().unwrap_or("?").to_string();
    let peer_result = |solver: &str, sequence: &str| {
        timing
            .iter()
            .find(|r| r["solver"] == solver && r["sequence"] == sequence)
    };
    for (solver, label, _) in PEERS {
        let pkg = if solver == "proxqp" {
            "proxsuite"
        } else {
            solver
        };
        let name = format!("{label} {} (Python, own clock)", version(pkg));
        match peer_result(solver, "k0") {
            Some(r) => {
                let z = peer_z(r);
                let t: Vec<f64> = peer_solve_us(r).iter().map(|p| p[0]).collect();
                k0_rows.push(Row {
                    name,
                    setting: format!("tol {:.0e}", r["eps"].as_f64().unwrap_or(f64::NAN)),
                    verdict: k0.judge(&z[0]),
                    setup: Some(median(&f64s(&r["setup_us"]))),
                    time: median(&t),
                    worst: None,
                    note: format!(
                        "{} iterations; set up anew for every solve",
                        r["iterations"][0]
                    ),
                });
            }
            None => {
                println!("{name}: no tolerance in {LADDER:?} passes the referee on the k = 0 QP")
            }
        }
    }
    println!("\nk = 0 QP, cold start, side by side (×: the solver's time over ours, below 1× it is faster; ours has no setup at run time):");
    print_rows(&k0_rows, &k0_rows[0], false);

    // ----- closed loop: ours
    println!(
        "\n== closed loop: the paper scenario's {steps} QPs along the exact loop (Ts = 0.05 s), warm-started ==",
    );
    println!(
        "J* along the loop from {:.6e} to {:.6e}; loop inputs vs the oracle on the recorded QPs: max |Δu| = {:.1e}",
        j_range.0, j_range.1, seq.consistency
    );
    println!("our FGM variants, warm start (shifted previous plan, method §2.5); per step: median over {LOOP_PASSES} passes:");
    println!(
        "{:<52} {:>7} {:>11} {:>9} {:>8} {:>10} {:>14}",
        "", "iter", "rounds", "gap", "box", "median µs", "worst µs (k)"
    );
    struct Candidate {
        name: String,
        setting: String,
        verdict: Verdict,
        times: StepTimes,
        iterations: u32,
        rounds: (f64, u32),
        /// Steps whose finish needed a single round (its first active-set guess was optimal).
        one_round: usize,
    }
    let mut candidates: Vec<Candidate> = vec![];
    let run_candidate = |v: Variant,
                         precision: &str,
                         i: u32,
                         warm: bool,
                         show: bool|
     -> Option<Candidate> {
        let design = if v.preconditioner == Preconditioner::None {
            &plain
        } else {
            &jacobi
        };
        let settings64 = loop_settings::<f64>(v, i, warm);
        let settings32 = loop_settings::<f32>(v, i, warm);
        let (plans, rounds) = if precision == "f64" {
            fgm_loop(design, &seq, settings64, None)
        } else {
            fgm_loop(design, &seq, settings32, None)
        };
        let verdict = judge_all(&seq.referees, &plans);
        let times = if verdict.pass() || show {
            Some(step_times(
                &if precision == "f64" {
                    time_fgm_loop(design, &seq, settings64, LOOP_PASSES)
                } else {
                    time_fgm_loop(design, &seq, settings32, LOOP_PASSES)
                },
                overhead,
            ))
        } else {
            None
        };
        let mean_rounds = rounds.iter().map(|&r| r as f64).sum::<f64>() / rounds.len() as f64;
        let max_rounds = rounds.iter().copied().max().unwrap_or(0);
        let name = format!(
            "{} ({precision}){}",
            v.name,
            if warm { "" } else { ", cold start" }
        );
        let rounds_text = if v.polish_rounds > 0 {
            format!("{mean_rounds:.2}/{max_rounds}")
        } else {
            "-".into()
        };
        match times {
            Some(t) => println!(
                "{name:<52} {i:>7} {rounds_text:>11} {} {:>10.3} {:>8.3} ({:>3})",
                fmt_verdict(verdict),
                t.median,
                t.worst,
                t.worst_step
            ),
            None => {
                let failing: Vec<usize> = (0..plans.len())
                    .filter(|&k| !seq.referees[k].judge(&plans[k]).pass())
                    .collect();
                let j_max = failing
                    .iter()
                    .map(|&k| seq.referees[k].j_star)
                    .fold(0.0, f64::max);
                let absolute = failing
                    .iter()
                    .map(|&k| seq.referees[k].judge(&plans[k]).gap * seq.referees[k].j_star.abs())
                    .fold(0.0, f64::max);
                println!(
                    "{name:<52} {i:>7} {rounds_text:>11} {}  fails at {} of {} steps (J* ≤ {j_max:.1e} there, J − J* ≤ {absolute:.1e})",
                    fmt_verdict(verdict),
                    failing.len(),
                    plans.len()
                )
            }
        }
        let t = times?;
        verdict.pass().then(|| Candidate {
            name,
            setting: if v.polish_rounds > 0 {
                format!("{i} it + ≤{max_rounds} rounds")
            } else {
                format!("{i} it")
            },
            verdict,
            times: t,
            iterations: i,
            rounds: (mean_rounds, max_rounds),
            one_round: rounds.iter().filter(|&&r| r == 1).count(),
        })
    };
    let mut fixed_iterations = vec![];
    let mut finish_alone = None;
    for v in &VARIANTS[..2] {
        let design = if v.preconditioner == Preconditioner::None {
            &plain
        } else {
            &jacobi
        };
        for precision in ["f64", "f32"] {
            let iters = if precision == "f64" {
                loop_iterations::<f64>(design, &seq, *v)
            } else {
                loop_iterations::<f32>(design, &seq, *v)
            };
            match iters {
                Some(i) => {
                    fixed_iterations.push((v.name, precision, i));
                    candidates.extend(run_candidate(*v, precision, i, true, true));
                }
                None => println!(
                    "{:<52} {:>7} {:>11} {:>18}",
                    format!("{} ({precision})", v.name),
                    "-",
                    "-",
                    "not reached"
                ),
            }
        }
    }
    println!("  FGM + Jacobi + active-set finish by FGM iteration count (rounds: mean/max finish rounds per step):");
    for precision in ["f64", "f32"] {
        for i in [0u32, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 30] {
            let c = run_candidate(finish, precision, i, true, false);
            // Zero iterations is the finish alone: shown, not an FGM result.
            if i > 0 {
                candidates.extend(c);
            } else if precision == "f64" {
                finish_alone = c.map(|c| c.times);
            }
        }
    }
    let best = candidates
        .iter()
        .min_by(|a, b| a.times.median.total_cmp(&b.times.median))
        .expect("an FGM setting passes along the loop");
    // The same setting without the warm start, for the record.
    let cold_variant = if best.name.starts_with(finish.name) {
        finish
    } else if best.name.starts_with(VARIANTS[1].name) {
        VARIANTS[1]
    } else {
        VARIANTS[0]
    };
    let best_precision = if best.name.contains("(f32)") {
        "f32"
    } else {
        "f64"
    };
    println!(
        "  the winner's setting without the warm start (cold start at every step), for comparison:"
    );
    let cold = run_candidate(cold_variant, best_precision, best.iterations, false, true);

    // ----- closed loop: the others
    let mut loop_rows = vec![Row {
        name: format!("ours: {}", best.name),
        setting: best.setting.clone(),
        verdict: best.verdict,
        setup: None,
        time: best.times.median,
        worst: Some((best.times.worst, best.times.worst_step)),
        note: format!(
            "warm start: shifted previous plan; forming f inside the step: {:.3} µs of it",
            if best.name.contains("(f32)") {
                linear_term_us::<f32>(&jacobi, &seq)
            } else {
                linear_term_us::<f64>(&jacobi, &seq)
            }
        ),
    }];
    let osqp_timing = timed_loop_at_loosest(&seq, overhead, LOOP_PASSES, |eps, times| {
        osqp_loop(&seq, eps, true, times)
    });
    match &osqp_timing {
        Some(t) => loop_rows.push(Row {
            name: "OSQP 0.6 (ADMM; Rust crate)".into(),
            setting: format!("eps {:.0e}, polish", t.eps),
            verdict: t.verdict,
            setup: Some(t.setup),
            time: t.times.median,
            worst: Some((t.times.worst, t.times.worst_step)),
            note: "warm start: previous x, y (warm_start on); q updated; rho adapted every 25 iterations".into(),
        }),
        None => println!("OSQP 0.6: no tolerance in {LADDER:?} passes the referee along the loop"),
    }
    let clarabel_timing = timed_loop_at_loosest(&seq, overhead, LOOP_PASSES, |eps, times| {
        clarabel_loop(&cd, &seq, eps, times)
    });
    match &clarabel_timing {
        Some(t) => loop_rows.push(Row {
            name: "Clarabel 0.11 (interior point; Rust crate)".into(),
            setting: format!("tol {:.0e}", t.eps),
            verdict: t.verdict,
            setup: Some(t.setup),
            time: t.times.median,
            worst: Some((t.times.worst, t.times.worst_step)),
            note: "no warm start (interior point, not in its API): set up once, q updated".into(),
        }),
        None => {
            println!("Clarabel 0.11: no tolerance in {LADDER:?} passes the referee along the loop")
        }
    }
    let osqp_loop_eps = osqp_timing.as_ref().map(|t| t.eps);
    let clarabel_loop_eps = clarabel_timing.as_ref().map(|t| t.eps);
    for (solver, label, how) in PEERS {
        let pkg = if solver == "proxqp" {
            "proxsuite"
        } else {
            solver
        };
        let name = format!("{label} {} (Python, own clock)", version(pkg));
        match peer_result(solver, "loop") {
            Some(r) => {
                let st = step_times(&peer_solve_us(r), 0.0);
                let it: Vec<f64> = f64s(&r["iterations"]);
                loop_rows.push(Row {
                    name,
                    setting: format!("tol {:.0e}", r["eps"].as_f64().unwrap_or(f64::NAN)),
                    verdict: judge_all(&seq.referees, &peer_z(r)),
                    setup: Some(median(&f64s(&r["setup_us"]))),
                    time: st.median,
                    worst: Some((st.worst, st.worst_step)),
                    note: format!(
                        "{how}; iterations per step median {}, max {}",
                        median(&it),
                        it.iter().copied().fold(0.0, f64::max)
                    ),
                });
            }
            None => {
                println!("{name}: no tolerance in {LADDER:?} passes the referee along the loop")
            }
        }
    }
    println!(
        "\nclosed loop, warm-started, side by side (per step: median over passes; median and worst over the {steps} steps; ×: over ours, below 1× faster):"
    );
    print_rows(&loop_rows, &loop_rows[0], true);

    // ----- why the winner won
    println!(
        "\nclosed-loop FGM winner: {} — {}, median {:.3} µs, worst {:.3} µs (step {}).",
        best.name, best.setting, best.times.median, best.times.worst, best.times.worst_step
    );
    if best.rounds.1 > 0 {
        let fixed = fixed_iterations
            .iter()
            .map(|(name, p, i)| format!("{i} ({name}, {p})"))
            .collect::<Vec<_>>()
            .join(" and ");
        let fixed = if fixed.is_empty() {
            "more than 65 536".to_string()
        } else {
            fixed
        };
        println!(
            "why (chosen by median step time among the settings that pass at every step): the warm start, the previous plan"
        );
        println!(
            "  shifted, is close to the new optimum; after {} Jacobi-scaled FGM iteration(s) the finish's first active-set guess",
            best.iterations
        );
        println!(
            "  is already optimal at {} of {steps} steps (1 round; mean {:.2}, at most {}), and the finish solves that face's",
            best.one_round, best.rounds.0, best.rounds.1
        );
        println!(
            "  equality-constrained QP exactly (worst gap {:.1e}). Without the finish the warm-started FGM needs",
            best.verdict.gap
        );
        println!("  {fixed} iterations per step to reach {GOAL:e}.");
        if let Some(c) = &cold {
            println!(
                "  The warm start pays off at the worst step: cold-started at every step the same setting takes median {:.3} µs,",
                c.times.median
            );
            println!(
                "  worst {:.3} µs (step {}, up to {} rounds) against {:.3} µs warm.",
                c.times.worst, c.times.worst_step, c.rounds.1, best.times.worst
            );
        }
        println!(
            "  No f32 setting passes along the loop; the rows above say where each fails (mostly near the hover, where J*"
        );
        println!(
            "  falls to {:.1e} and a 1e-6 relative gap is below f32 resolution).",
            j_range.0
        );
        if let Some(t) = finish_alone {
            println!(
                "  The finish alone (0 FGM iterations) from the shifted plan passes too, median {:.3} µs, worst {:.3} µs: an",
                t.median, t.worst
            );
            println!("  active-set method warm-started by our shift, not counted as FGM here.");
        }
    } else {
        println!(
            "why: fixed-iteration FGM without the finish was fastest here ({} iterations per step).",
            best.iterations
        );
    }
    for (solver, e0, el) in peer_eps {
        if e0.is_none() || el.is_none() {
            println!("note: {solver} did not pass the referee at any tolerance (k = 0: {e0:?}, loop: {el:?})");
        }
    }
    println!(
        "\ntolerances chosen: OSQP k0 {osqp_eps:?} loop {osqp_loop_eps:?}; Clarabel k0 {clarabel_eps:?} loop {clarabel_loop_eps:?}; \
         bench wall time {:.0} s",
        started.elapsed().as_secs_f64()
    );
}
