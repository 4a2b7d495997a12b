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
//! dual active-set method, at k = 0 and along the 160 samples of its closed loop.
//!
//! Run: `cargo bench -p fgmpc --bench qp_solvers` (all three; `-- constrained` runs the
//! constrained section alone, `-- box` the two box-only ones). Needs the Python peers in `.venv`
//! (`./run-tests --setup-only`, or `.venv/bin/pip install -r tests/interop/requirements.txt`);
//! `FGMPC_PYTHON` overrides the interpreter.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use fgmpc::report::{self, Variant, VARIANTS};
use mpc_core::controller::Settings;
use mpc_core::design::quadrotor::Scenario;
use mpc_core::design::{Design, HostController, Preconditioner, QpInstance};
use mpc_core::fgm::FgmSettings;
use mpc_core::real::Real;
use mpc_core::sim::closed_loop::quadrotor_fig3;
use nalgebra::DVector;
use serde_json::{json, Value};

#[path = "qp_solvers/constrained.rs"]
mod constrained;

/// The referee's cost-gap goal.
const GOAL: f64 = 1e-6;
/// The referee's box tolerance, relative to max(1, |bound|).
const BOX_TOL: f64 = 1e-7;
/// Tolerances tried, loosest first.
const LADDER: [f64; 10] = [
    1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12,
];
/// Timed passes along the closed-loop sequence (Rust solvers, Python peers).
const LOOP_PASSES: usize = 200;
const PEER_LOOP_PASSES: usize = 100;
/// Cold k = 0 solves of each Python peer (each set up anew).
const PEER_K0_SOLVES: usize = 2001;

// ---------------------------------------------------------------------------------------------
// The referee

/// Result of refereeing one z (or the worst over a sequence).
#[derive(Clone, Copy, Debug, Default)]
struct Verdict {
    /// (J(z) − J*)/|J*|.
    gap: f64,
    /// Largest box violation, relative to max(1, |bound|).
    violation: f64,
}

impl Verdict {
    fn pass(&self) -> bool {
        self.gap <= GOAL && self.violation <= BOX_TOL
    }
    fn worst(self, other: Verdict) -> Verdict {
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
    fn worst_of(verdicts: impl IntoIterator<Item = Verdict>) -> Verdict {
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
struct Referee {
    qp: QpInstance,
    z_star: DVector<f64>,
    gradient: DVector<f64>,
    j_star: f64,
}

impl Referee {
    fn new(qp: QpInstance) -> Self {
        let z_star = mpc_core::oracle::box_qp(&qp.hessian, &qp.linear, &qp.lower, &qp.upper)
            .expect("the oracle solves the quadrotor QP");
        let gradient = &qp.hessian * &z_star + &qp.linear;
        let j_star = qp.cost(&z_star);
        Self {
            qp,
            z_star,
            gradient,
            j_star,
        }
    }

    fn judge(&self, z: &DVector<f64>) -> Verdict {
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

fn judge_all(referees: &[Referee], zs: &[DVector<f64>]) -> Verdict {
    assert_eq!(referees.len(), zs.len());
    Verdict::worst_of(referees.iter().zip(zs).map(|(r, z)| r.judge(z)))
}

fn fmt_verdict(v: Verdict) -> String {
    format!("{:>9.1e} {:>8.1e}", v.gap, v.violation)
}

// ---------------------------------------------------------------------------------------------
// Timing

/// Median cost of reading the timer twice, µs (subtracted from every sample timed here).
fn timer_overhead_us() -> f64 {
    let mut s: Vec<f64> = (0..20_001)
        .map(|_| {
            let t = Instant::now();
            black_box(t.elapsed().as_secs_f64() * 1e6)
        })
        .collect();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// Median and worst over the steps of a sequence, each step's time the median over passes.
#[derive(Clone, Copy, Debug)]
struct StepTimes {
    median: f64,
    worst: f64,
    worst_step: usize,
}

/// `samples[pass][k]` in µs, less `overhead`.
fn step_times(samples: &[Vec<f64>], overhead: f64) -> StepTimes {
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
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let out = black_box(f());
    (out, t.elapsed().as_secs_f64() * 1e6)
}

// ---------------------------------------------------------------------------------------------
// The closed-loop sequence

/// The QPs along the exact closed loop, with what the controller is given at each step.
struct Sequence {
    referees: Vec<Referee>,
    x: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
    reference: Vec<Vec<f64>>,
    /// u(k−1) at step k.
    u_prev: Vec<Vec<f64>>,
    /// Largest |u(k) − z*(k)₀| between the loop's applied inputs and the oracle on our QPs.
    consistency: f64,
}

fn record_loop(plain: &Design, scenario: &Scenario) -> Sequence {
    let steps = fgmpc::simulate::QUADROTOR_STEPS;
    let exact = Settings {
        fgm: FgmSettings {
            max_iterations: 200,
            tolerance: 0.0,
        },
        warm_start: false,
        polish_rounds: 24,
    };
    let trajectory = quadrotor_fig3(Preconditioner::Jacobi, exact, steps, None, false)
        .expect("the paper scenario runs");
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

fn loop_settings<R: Real>(v: Variant, iterations: u32, warm: bool) -> Settings<R> {
    Settings {
        warm_start: warm,
        ..v.settings(iterations)
    }
}

/// One pass of our controller along the sequence (u(k−1) set to the loop's before each step, so
/// that it solves exactly the sequence's QPs): the plans, the finish rounds, and the step times
/// if asked for.
fn fgm_loop<R: Real>(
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
fn linear_term_us<R: Real>(design: &Design, seq: &Sequence) -> f64 {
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

fn time_fgm_loop<R: Real>(design: &Design, seq: &Sequence, settings: Settings<R>) -> Vec<Vec<f64>> {
    (0..LOOP_PASSES)
        .map(|_| {
            let mut t = Vec::with_capacity(seq.referees.len());
            fgm_loop(design, seq, settings, Some(&mut t));
            t
        })
        .collect()
}

/// Smallest iteration count whose plans pass `reaches`; doubling, then bisection in the last
/// interval (gaps are not monotone in the count, method §2.7: the first count found there).
fn smallest_iterations(reaches: impl Fn(u32) -> bool) -> Option<u32> {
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

fn k0_iterations<R: Real>(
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

fn loop_iterations<R: Real>(design: &Design, seq: &Sequence, v: Variant) -> Option<u32> {
    smallest_iterations(|i| {
        let (plans, _) = fgm_loop::<R>(design, seq, loop_settings(v, i, true), None);
        judge_all(&seq.referees, &plans).pass()
    })
}

/// A Rust solver's timed passes along the sequence at one tolerance.
struct LoopTiming {
    eps: f64,
    /// The worst over every step of every timed pass.
    verdict: Verdict,
    setup: f64,
    times: StepTimes,
}

/// The loosest tolerance of [`LADDER`] at which every one of [`LOOP_PASSES`] timed passes of
/// `pass(eps, times)` passes the referee at every step, with those passes' times.
fn timed_loop_at_loosest(
    seq: &Sequence,
    overhead: f64,
    mut pass: impl FnMut(f64, Option<(&mut Vec<f64>, &mut Vec<f64>)>) -> Vec<DVector<f64>>,
) -> Option<LoopTiming> {
    for eps in LADDER {
        if !judge_all(&seq.referees, &pass(eps, None)).pass() {
            continue;
        }
        let (mut setups, mut samples) = (vec![], vec![]);
        let mut verdict = Verdict::worst_of([]);
        for _ in 0..LOOP_PASSES {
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

fn osqp_problem(qp: &QpInstance, eps: f64, warm: bool) -> osqp::Problem {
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
fn osqp_solve(prob: &mut osqp::Problem, n: usize) -> DVector<f64> {
    match prob.solve() {
        osqp::Status::Solved(s) | osqp::Status::SolvedInaccurate(s) => {
            DVector::from_row_slice(s.x())
        }
        _ => DVector::from_element(n, f64::NAN),
    }
}

/// One warm-started OSQP pass along the sequence: z per step, and (setup µs, step µs) if timed.
fn osqp_loop(
    seq: &Sequence,
    eps: f64,
    times: Option<(&mut Vec<f64>, &mut Vec<f64>)>,
) -> Vec<DVector<f64>> {
    let n = seq.referees[0].qp.linear.len();
    let (mut prob, setup) = timed(|| osqp_problem(&seq.referees[0].qp, eps, true));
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

struct ClarabelData {
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

fn csc(m: usize, n: usize, columns: Vec<Vec<(usize, f64)>>) -> CscMatrix<f64> {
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
fn clarabel_data(qp: &QpInstance) -> ClarabelData {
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

fn clarabel_settings(eps: f64) -> DefaultSettings<f64> {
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

fn clarabel_setup(d: &ClarabelData, q: &[f64], eps: f64) -> DefaultSolver<f64> {
    DefaultSolver::new(&d.p, q, &d.a, &d.b, &d.cones, clarabel_settings(eps))
        .expect("clarabel setup")
}

/// Clarabel's z as returned (not clamped), or NaNs without a solution.
fn clarabel_z(s: &DefaultSolver<f64>) -> DVector<f64> {
    match s.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => DVector::from_row_slice(&s.solution.x),
        _ => DVector::from_element(s.solution.x.len(), f64::NAN),
    }
}

/// One Clarabel pass along the sequence: set up once, q updated, every solve from Clarabel's
/// own initial point (an interior-point method, no warm start).
fn clarabel_loop(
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

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("fgmpc_cli sits in the workspace")
        .to_path_buf()
}

fn python() -> PathBuf {
    std::env::var_os("FGMPC_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join(".venv/bin/python"))
}

/// Runs `qp_peers.py` on `spec` (H, lb, ub, sequences, jobs); its results in job order.
fn run_peers(spec: &Value, tag: &str) -> (Value, Vec<Value>) {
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
             `python3 -m venv .venv && .venv/bin/pip install -r tests/interop/requirements.txt`",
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

fn peer_z(result: &Value) -> Vec<DVector<f64>> {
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

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn peer_solve_us(result: &Value) -> Vec<Vec<f64>> {
    result["solve_us"]
        .as_array()
        .expect("solve_us")
        .iter()
        .map(f64s)
        .collect()
}

fn vectors(v: impl Iterator<Item = DVector<f64>>) -> Value {
    Value::from(
        v.map(|d| d.iter().copied().collect::<Vec<_>>())
            .collect::<Vec<_>>(),
    )
}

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
                    time_fgm_loop(design, &seq, settings64)
                } else {
                    time_fgm_loop(design, &seq, settings32)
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
    let osqp_timing =
        timed_loop_at_loosest(&seq, overhead, |eps, times| osqp_loop(&seq, eps, times));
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
    let clarabel_timing = timed_loop_at_loosest(&seq, overhead, |eps, times| {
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
