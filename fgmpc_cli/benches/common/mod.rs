//! What the QP benches share (`qp_solvers`, `horizon_scaling`): the referee (cost gap against
//! Clarabel at 1e-12 and box feasibility), the timing helpers, our controller along a recorded
//! closed loop, the set-ups of OSQP and Clarabel for the box-only QP, and the protocol of the
//! Python peers (`qp_peers.py`).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use fgmpc::report::{self, Variant};
use mpc_core::controller::Settings;
use mpc_core::design::quadrotor::Scenario;
use mpc_core::design::{Design, HostController, Preconditioner, QpInstance};
use mpc_core::fgm::FgmSettings;
use mpc_core::real::Real;
use mpc_core::sim::closed_loop::{quadrotor_fig3, Trajectory};
use nalgebra::DVector;
use serde_json::Value;

/// The referee's cost-gap goal.
pub const GOAL: f64 = 1e-6;
/// The referee's box tolerance, relative to max(1, |bound|).
pub const BOX_TOL: f64 = 1e-7;
/// Tolerances tried, loosest first.
pub const LADDER: [f64; 10] = [
    1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12,
];

// ---------------------------------------------------------------------------------------------
// The referee

/// Result of refereeing one z (or the worst over a sequence).
#[derive(Clone, Copy, Debug, Default)]
pub struct Verdict {
    /// (J(z) − J*)/|J*|.
    pub gap: f64,
    /// Largest box violation, relative to max(1, |bound|).
    pub violation: f64,
}

impl Verdict {
    pub fn pass(&self) -> bool {
        self.gap <= GOAL && self.violation <= BOX_TOL
    }
    pub fn worst(self, other: Verdict) -> Verdict {
        let max = |a: f64, b: f64| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            }
        };
        Verdict {
            gap: max(self.gap, other.gap),
            violation: max(self.violation, other.violation),
        }
    }
    pub fn worst_of(verdicts: impl IntoIterator<Item = Verdict>) -> Verdict {
        verdicts.into_iter().fold(
            Verdict {
                gap: f64::NEG_INFINITY,
                violation: 0.0,
            },
            Verdict::worst,
        )
    }
}

/// One QP with its high-accuracy optimum.
pub struct Referee {
    pub qp: QpInstance,
    pub z_star: DVector<f64>,
    pub gradient: DVector<f64>,
    pub j_star: f64,
}

/// QPs whose optimum came from Clarabel at a looser tolerance (see [`Referee::new`]).
pub static LOOSER_ORACLE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

impl Referee {
    /// The optimum from the oracle (Clarabel at 1e-12); where it stops short of that (the
    /// long-horizon QPs, κ ≥ 10¹⁰: "insufficient progress"), from Clarabel at the tightest of
    /// 1e-11, 1e-10, 1e-9 it meets, clamped into the box (counted in [`LOOSER_ORACLE`]).
    pub fn new(qp: QpInstance) -> Self {
        let z_star = mpc_core::oracle::box_qp(&qp.hessian, &qp.linear, &qp.lower, &qp.upper)
            .unwrap_or_else(|e| {
                let d = clarabel_data(&qp);
                [1e-11, 1e-10, 1e-9]
                    .iter()
                    .find_map(|&eps| {
                        let mut s = clarabel_setup(&d, qp.linear.as_slice(), eps);
                        s.solve();
                        (s.solution.status == SolverStatus::Solved).then(|| {
                            DVector::from_iterator(
                                qp.linear.len(),
                                s.solution
                                    .x
                                    .iter()
                                    .enumerate()
                                    .map(|(i, x)| x.clamp(qp.lower[i], qp.upper[i])),
                            )
                        })
                    })
                    .inspect(|_| {
                        LOOSER_ORACLE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    })
                    .unwrap_or_else(|| panic!("no oracle solves the QP ({e})"))
            });
        let gradient = &qp.hessian * &z_star + &qp.linear;
        let j_star = qp.cost(&z_star);
        Self {
            qp,
            z_star,
            gradient,
            j_star,
        }
    }

    pub fn judge(&self, z: &DVector<f64>) -> Verdict {
        let d = z - &self.z_star;
        let gap =
            (self.gradient.dot(&d) + 0.5 * d.dot(&(&self.qp.hessian * &d))) / self.j_star.abs();
        let violation = (0..z.len())
            .map(|i| {
                let (lo, hi) = (self.qp.lower[i], self.qp.upper[i]);
                ((lo - z[i]) / lo.abs().max(1.0))
                    .max((z[i] - hi) / hi.abs().max(1.0))
                    .max(0.0)
            })
            .fold(
                0.0,
                |a: f64, b| if b.is_nan() { f64::NAN } else { a.max(b) },
            );
        Verdict {
            gap: if z.iter().all(|v| v.is_finite()) {
                gap
            } else {
                f64::NAN
            },
            violation,
        }
    }
}

pub fn judge_all(referees: &[Referee], zs: &[DVector<f64>]) -> Verdict {
    assert_eq!(referees.len(), zs.len());
    Verdict::worst_of(referees.iter().zip(zs).map(|(r, z)| r.judge(z)))
}

pub fn fmt_verdict(v: Verdict) -> String {
    format!("{:>9.1e} {:>8.1e}", v.gap, v.violation)
}

// ---------------------------------------------------------------------------------------------
// Timing

/// Median cost of reading the timer twice, µs (subtracted from every sample timed here).
pub fn timer_overhead_us() -> f64 {
    let mut s: Vec<f64> = (0..20_001)
        .map(|_| {
            let t = Instant::now();
            black_box(t.elapsed().as_secs_f64() * 1e6)
        })
        .collect();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// Median and worst over the steps of a sequence, each step's time the median over passes.
#[derive(Clone, Copy, Debug)]
pub struct StepTimes {
    pub median: f64,
    pub worst: f64,
    pub worst_step: usize,
}

/// `samples[pass][k]` in µs, less `overhead`.
pub fn step_times(samples: &[Vec<f64>], overhead: f64) -> StepTimes {
    let steps = samples[0].len();
    let per_step: Vec<f64> = (0..steps)
        .map(|k| {
            let at: Vec<f64> = samples.iter().map(|p| (p[k] - overhead).max(0.0)).collect();
            median(&at)
        })
        .collect();
    let (worst_step, worst) = per_step
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("a non-empty sequence");
    StepTimes {
        median: median(&per_step),
        worst,
        worst_step,
    }
}

/// A single timed call, µs.
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let out = black_box(f());
    (out, t.elapsed().as_secs_f64() * 1e6)
}

// ---------------------------------------------------------------------------------------------
// The closed-loop sequence

/// The QPs along the exact closed loop, with what the controller is given at each step.
pub struct Sequence {
    pub referees: Vec<Referee>,
    pub x: Vec<Vec<f64>>,
    pub y: Vec<Vec<f64>>,
    pub reference: Vec<Vec<f64>>,
    /// u(k−1) at step k.
    pub u_prev: Vec<Vec<f64>>,
    /// Largest |u(k) − z*(k)₀| between the loop's applied inputs and the oracle on our QPs.
    pub consistency: f64,
}

pub fn record_loop(plain: &Design, scenario: &Scenario) -> Sequence {
    let steps = fgmpc::simulate::QUADROTOR_STEPS;
    let trajectory = quadrotor_fig3(Preconditioner::Jacobi, exact_settings(), steps, None, false)
        .expect("the paper scenario runs");
    sequence_of(plain, scenario, &trajectory)
}

/// The settings that drive the recorded loops: 200 FGM iterations and up to 24 finish rounds.
pub fn exact_settings() -> Settings<f64> {
    Settings {
        fgm: FgmSettings {
            max_iterations: 200,
            tolerance: 0.0,
        },
        warm_start: false,
        polish_rounds: 24,
    }
}

/// The QPs of `plain` along a recorded closed loop of the quadrotor.
pub fn sequence_of(plain: &Design, scenario: &Scenario, trajectory: &Trajectory) -> Sequence {
    let nu = scenario.u_prev.len();
    let mut seq = Sequence {
        referees: vec![],
        x: vec![],
        y: vec![],
        reference: vec![],
        u_prev: vec![],
        consistency: 0.0,
    };
    for (k, s) in trajectory.samples.iter().enumerate() {
        let u_prev = if k == 0 {
            scenario.u_prev.to_vec()
        } else {
            trajectory.samples[k - 1].input.clone()
        };
        // The controller's own convention: Δx(0) = 0 (rest), then x(k) − x(k−1).
        let dx = if k == 0 {
            DVector::zeros(s.controller_state.len())
        } else {
            DVector::from_iterator(
                s.controller_state.len(),
                s.controller_state
                    .iter()
                    .zip(&trajectory.samples[k - 1].controller_state)
                    .map(|(a, b)| a - b),
            )
        };
        let qp = plain.qp_instance(
            &dx,
            &DVector::from_row_slice(&s.measured),
            &DVector::from_row_slice(&s.reference),
            &DVector::from_row_slice(&u_prev),
        );
        let referee = Referee::new(qp);
        for i in 0..nu {
            seq.consistency = seq.consistency.max((referee.z_star[i] - s.input[i]).abs());
        }
        seq.referees.push(referee);
        seq.x.push(s.controller_state.clone());
        seq.y.push(s.measured.clone());
        seq.reference.push(s.reference.clone());
        seq.u_prev.push(u_prev);
    }
    let first = &seq.referees[0].qp;
    for r in &seq.referees {
        assert!(
            r.qp.hessian == first.hessian && r.qp.lower == first.lower && r.qp.upper == first.upper,
            "only the linear term changes along the loop"
        );
    }
    seq
}

// ---------------------------------------------------------------------------------------------
// Ours

pub fn loop_settings<R: Real>(v: Variant, iterations: u32, warm: bool) -> Settings<R> {
    Settings {
        warm_start: warm,
        ..v.settings(iterations)
    }
}

/// One pass of our controller along the sequence (u(k−1) set to the loop's before each step, so
/// that it solves exactly the sequence's QPs): the plans, the finish rounds, and the step times
/// if asked for.
pub fn fgm_loop<R: Real>(
    design: &Design,
    seq: &Sequence,
    settings: Settings<R>,
    mut times: Option<&mut Vec<f64>>,
) -> (Vec<DVector<f64>>, Vec<u32>) {
    let buffers = design.buffers::<R>();
    let cast = |v: &[f64]| v.iter().map(|x| R::from_f64(*x)).collect::<Vec<R>>();
    let xs: Vec<Vec<R>> = seq.x.iter().map(|v| cast(v)).collect();
    let ys: Vec<Vec<R>> = seq.y.iter().map(|v| cast(v)).collect();
    let rs: Vec<Vec<R>> = seq.reference.iter().map(|v| cast(v)).collect();
    let us: Vec<Vec<R>> = seq.u_prev.iter().map(|v| cast(v)).collect();
    let mut c = HostController::new(&buffers, settings, &us[0]).expect("consistent buffers");
    // The same constant data the controller holds (for `set_input`'s clamp into the bounds).
    let data = buffers.data().expect("consistent buffers");
    let n = design.n();
    let (mut plans, mut rounds) = (vec![], vec![]);
    for k in 0..xs.len() {
        c.state.set_input(&data, &us[k]);
        let (report, t) = timed(|| c.step(black_box(&xs[k]), &ys[k], &rs[k]));
        if let Some(v) = times.as_deref_mut() {
            v.push(t);
        }
        plans.push(DVector::from_iterator(
            n,
            c.planned_moves().iter().map(|v| v.to_f64()),
        ));
        rounds.push(report.polish_rounds);
    }
    (plans, rounds)
}

/// Time of forming the QP's linear term f = F_Δx·Δx + G·(r − y) + P·u(k−1) alone (the part of
/// our control step that the other solvers are handed ready), µs, on step 1's data.
pub fn linear_term_us<R: Real>(design: &Design, seq: &Sequence) -> f64 {
    let buffers = design.buffers::<R>();
    let data = buffers.data().expect("consistent buffers");
    let cast = |v: &[f64]| v.iter().map(|x| R::from_f64(*x)).collect::<Vec<R>>();
    let dx = cast(
        &seq.x[1]
            .iter()
            .zip(&seq.x[0])
            .map(|(a, b)| a - b)
            .collect::<Vec<_>>(),
    );
    let error = cast(
        &seq.reference[1]
            .iter()
            .zip(&seq.y[1])
            .map(|(r, y)| r - y)
            .collect::<Vec<_>>(),
    );
    let u = cast(&seq.u_prev[1]);
    let mut f = vec![R::ZERO; design.n()];
    report::median_us(41, 5000, || {
        data.linear_term(black_box(&dx), &error, &u, &mut f);
        black_box(&f);
    })
}

pub fn time_fgm_loop<R: Real>(
    design: &Design,
    seq: &Sequence,
    settings: Settings<R>,
    passes: usize,
) -> Vec<Vec<f64>> {
    (0..passes)
        .map(|_| {
            let mut t = Vec::with_capacity(seq.referees.len());
            fgm_loop(design, seq, settings, Some(&mut t));
            t
        })
        .collect()
}

/// Smallest iteration count whose plans pass `reaches`; doubling, then bisection in the last
/// interval (gaps are not monotone in the count, method §2.7: the first count found there).
pub fn smallest_iterations(reaches: impl Fn(u32) -> bool) -> Option<u32> {
    let mut hi = 1;
    while !reaches(hi) {
        hi *= 2;
        if hi > 1 << 16 {
            return None;
        }
    }
    let mut lo = hi / 2;
    while lo + 1 < hi {
        let mid = (lo + hi) / 2;
        if reaches(mid) {
            hi = mid
        } else {
            lo = mid
        }
    }
    Some(hi)
}

pub fn k0_iterations<R: Real>(
    design: &Design,
    scenario: &Scenario,
    v: Variant,
    referee: &Referee,
) -> Option<u32> {
    smallest_iterations(|i| {
        referee
            .judge(&report::solve_k0::<R>(design, scenario, v.settings(i)).moves)
            .pass()
    })
}

pub fn loop_iterations<R: Real>(design: &Design, seq: &Sequence, v: Variant) -> Option<u32> {
    smallest_iterations(|i| {
        let (plans, _) = fgm_loop::<R>(design, seq, loop_settings(v, i, true), None);
        judge_all(&seq.referees, &plans).pass()
    })
}

/// A Rust solver's timed passes along the sequence at one tolerance.
pub struct LoopTiming {
    pub eps: f64,
    /// The worst over every step of every timed pass.
    pub verdict: Verdict,
    pub setup: f64,
    pub times: StepTimes,
}

/// The loosest tolerance of [`LADDER`] at which every one of `passes` timed passes of
/// `pass(eps, times)` passes the referee at every step, with those passes' times.
pub fn timed_loop_at_loosest(
    seq: &Sequence,
    overhead: f64,
    passes: usize,
    mut pass: impl FnMut(f64, Option<(&mut Vec<f64>, &mut Vec<f64>)>) -> Vec<DVector<f64>>,
) -> Option<LoopTiming> {
    for eps in LADDER {
        if !judge_all(&seq.referees, &pass(eps, None)).pass() {
            continue;
        }
        let (mut setups, mut samples) = (vec![], vec![]);
        let mut verdict = Verdict::worst_of([]);
        for _ in 0..passes {
            let mut t = vec![];
            let zs = pass(eps, Some((&mut setups, &mut t)));
            verdict = verdict.worst(judge_all(&seq.referees, &zs));
            samples.push(t);
        }
        if verdict.pass() {
            return Some(LoopTiming {
                eps,
                verdict,
                setup: median(&setups),
                times: step_times(&samples, overhead),
            });
        }
    }
    None
}

// ---------------------------------------------------------------------------------------------
// OSQP (Rust crate, C library)

pub fn osqp_problem(qp: &QpInstance, eps: f64, warm: bool) -> osqp::Problem {
    let n = qp.hessian.nrows();
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|i| qp.hessian.row(i).iter().copied().collect())
        .collect();
    let p = osqp::CscMatrix::from(&rows).into_upper_tri();
    let eye: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect();
    let a = osqp::CscMatrix::from(&eye);
    let settings = osqp::Settings::default()
        .eps_abs(eps)
        .eps_rel(eps)
        .verbose(false)
        .warm_start(warm)
        .polish(true)
        // A fixed interval: the default adapts rho after a fraction of the measured setup time,
        // so the iterates (and whether the polish succeeds) would depend on the machine's load.
        .adaptive_rho_interval(Some(25))
        .check_termination(Some(1))
        .max_iter(100_000);
    osqp::Problem::new(
        p,
        qp.linear.as_slice(),
        a,
        qp.lower.as_slice(),
        qp.upper.as_slice(),
        &settings,
    )
    .expect("osqp setup")
}

/// OSQP's z, or NaNs when it reports no solution (the referee fails those).
pub fn osqp_solve(prob: &mut osqp::Problem, n: usize) -> DVector<f64> {
    match prob.solve() {
        osqp::Status::Solved(s) | osqp::Status::SolvedInaccurate(s) => {
            DVector::from_row_slice(s.x())
        }
        _ => DVector::from_element(n, f64::NAN),
    }
}

/// One OSQP pass along the sequence, set up once, q updated per step, warm-started (previous x, y)
/// or cold (warm_start off): z per step, and (setup µs, step µs) if timed.
pub fn osqp_loop(
    seq: &Sequence,
    eps: f64,
    warm: bool,
    times: Option<(&mut Vec<f64>, &mut Vec<f64>)>,
) -> Vec<DVector<f64>> {
    let n = seq.referees[0].qp.linear.len();
    let (mut prob, setup) = timed(|| osqp_problem(&seq.referees[0].qp, eps, warm));
    let mut zs = vec![];
    let mut step = vec![];
    for (k, r) in seq.referees.iter().enumerate() {
        if k > 0 {
            prob.update_lin_cost(r.qp.linear.as_slice());
        }
        let (z, t) = timed(|| osqp_solve(&mut prob, n));
        zs.push(z);
        step.push(t);
    }
    if let Some((s, t)) = times {
        s.push(setup);
        t.extend(step);
    }
    zs
}

// ---------------------------------------------------------------------------------------------
// Clarabel (Rust crate)

pub struct ClarabelData {
    pub p: CscMatrix<f64>,
    pub a: CscMatrix<f64>,
    pub b: Vec<f64>,
    pub cones: Vec<SupportedConeT<f64>>,
}

pub fn csc(m: usize, n: usize, columns: Vec<Vec<(usize, f64)>>) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for column in columns {
        for (row, value) in column {
            rowval.push(row);
            nzval.push(value);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// The box QP in Clarabel's form: P upper triangle, Az + s = b with s ≥ 0 (z ≤ ub, −z ≤ −lb).
pub fn clarabel_data(qp: &QpInstance) -> ClarabelData {
    let n = qp.hessian.nrows();
    let p = csc(
        n,
        n,
        (0..n)
            .map(|j| (0..=j).map(|i| (i, qp.hessian[(i, j)])).collect())
            .collect(),
    );
    let a = csc(
        2 * n,
        n,
        (0..n)
            .map(|i| vec![(2 * i, 1.0), (2 * i + 1, -1.0)])
            .collect(),
    );
    let b = (0..n).flat_map(|i| [qp.upper[i], -qp.lower[i]]).collect();
    ClarabelData {
        p,
        a,
        b,
        cones: vec![SupportedConeT::NonnegativeConeT(2 * n)],
    }
}

pub fn clarabel_settings(eps: f64) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: eps,
        tol_gap_rel: eps,
        tol_feas: eps,
        tol_ktratio: (eps * 1e2).min(1e-6),
        // Data updates (the closed loop's new q) need the presolver off; it would remove nothing
        // here (every bound is finite).
        presolve_enable: false,
        ..DefaultSettings::default()
    }
}

pub fn clarabel_setup(d: &ClarabelData, q: &[f64], eps: f64) -> DefaultSolver<f64> {
    DefaultSolver::new(&d.p, q, &d.a, &d.b, &d.cones, clarabel_settings(eps))
        .expect("clarabel setup")
}

/// Clarabel's z as returned (not clamped), or NaNs without a solution.
pub fn clarabel_z(s: &DefaultSolver<f64>) -> DVector<f64> {
    match s.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => DVector::from_row_slice(&s.solution.x),
        _ => DVector::from_element(s.solution.x.len(), f64::NAN),
    }
}

/// One Clarabel pass along the sequence: set up once, q updated, every solve from Clarabel's
/// own initial point (an interior-point method, no warm start).
pub fn clarabel_loop(
    d: &ClarabelData,
    seq: &Sequence,
    eps: f64,
    times: Option<(&mut Vec<f64>, &mut Vec<f64>)>,
) -> Vec<DVector<f64>> {
    let (mut s, setup) = timed(|| clarabel_setup(d, seq.referees[0].qp.linear.as_slice(), eps));
    let mut zs = vec![];
    let mut step = vec![];
    for (k, r) in seq.referees.iter().enumerate() {
        if k > 0 {
            s.update_q(&r.qp.linear.as_slice().to_vec())
                .expect("clarabel data update");
        }
        let ((), t) = timed(|| s.solve());
        zs.push(clarabel_z(&s));
        step.push(t);
    }
    if let Some((su, t)) = times {
        su.push(setup);
        t.extend(step);
    }
    zs
}

// ---------------------------------------------------------------------------------------------
// Python peers

pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("fgmpc_cli sits in the workspace")
        .to_path_buf()
}

pub fn python() -> PathBuf {
    std::env::var_os("FGMPC_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join(".venv/bin/python"))
}

/// Runs `qp_peers.py` on `spec` (H, lb, ub, sequences, jobs); its results in job order.
pub fn run_peers(spec: &Value, tag: &str) -> (Value, Vec<Value>) {
    let dir = std::env::temp_dir().join(format!("fgmpc-qp-solvers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let jobs = dir.join(format!("{tag}-jobs.json"));
    let out = dir.join(format!("{tag}-out.json"));
    std::fs::write(&jobs, serde_json::to_string(spec).expect("json")).expect("write jobs");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("benches/qp_peers.py");
    let py = python();
    let status = std::process::Command::new(&py)
        .arg(&script)
        .arg(&jobs)
        .arg(&out)
        .status();
    let ok = matches!(status, Ok(s) if s.success());
    if !ok {
        panic!(
            "the Python peers did not run ({} {}: {status:?}). They need DAQP, PIQP and \
             ProxSuite in the project venv: `./run-tests --setup-only`, or \
             `python3 -m venv .venv && .venv/bin/pip install -r tests/interop/requirements.txt`; \
             the constrained section's C DAQP row also `cc` and PyPI (DAQP's sdist, once)",
            py.display(),
            script.display()
        );
    }
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("peer output")).expect("json");
    let _ = std::fs::remove_dir_all(&dir);
    (
        v["versions"].clone(),
        v["results"].as_array().expect("results").clone(),
    )
}

pub fn peer_z(result: &Value) -> Vec<DVector<f64>> {
    result["z"]
        .as_array()
        .expect("z")
        .iter()
        .map(|z| {
            DVector::from_iterator(
                z.as_array().expect("z").len(),
                z.as_array()
                    .expect("z")
                    .iter()
                    .map(|v| v.as_f64().unwrap_or(f64::NAN)),
            )
        })
        .collect()
}

pub fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

pub fn peer_solve_us(result: &Value) -> Vec<Vec<f64>> {
    peer_times(result, "solve_us")
}

/// A per-pass, per-QP series of a peer's result (`solve_us`, or `own_solve_us` of the C DAQP
/// harness), µs.
pub fn peer_times(result: &Value, key: &str) -> Vec<Vec<f64>> {
    result[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key}"))
        .iter()
        .map(f64s)
        .collect()
}

pub fn vectors(v: impl Iterator<Item = DVector<f64>>) -> Value {
    Value::from(
        v.map(|d| d.iter().copied().collect::<Vec<_>>())
            .collect::<Vec<_>>(),
    )
}
