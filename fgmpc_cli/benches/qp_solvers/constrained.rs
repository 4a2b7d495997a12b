//! The constrained section of `qp_solvers`: the limited quadrotor's QP (`examples/
//! quadrotor_limited.yaml`: |φ|, |θ| ≤ 0.05 rad soft over the whole prediction horizon with the
//! exact ℓ1 penalty ρ = 1e3, hard input-rate bounds, the input box; n = 12 moves, m = 60 rows:
//! 12 box, 8 rate, 40 soft), solved by our dual active-set method (method §2.4.3) and by
//! Clarabel, OSQP, DAQP, PIQP and ProxQP at the same accuracy.
//!
//! The QP of each sample is built in unscaled absolute moves U by `reference_qp` of
//! `mpc_core/tests/common` (independently of `design::constraints`: output rows by simulating
//! the model step by step, the bounds' relaxation rule written out again). The other solvers get
//! its slack formulation, the same for all: variables x = (U, s), s ≥ 0 one slack per soft row,
//!
//! ```text
//! min ½UᵀHU + fᵀU + ρ·Σs   s.t.  box: ℓ ≤ U ≤ h,  rate: lo ≤ A U ≤ hi,  soft: lo − s ≤ A U ≤ hi + s
//! ```
//!
//! (a soft row becomes two general rows, A U − s ≤ hi and A U + s ≥ lo). Its Hessian is singular
//! in s; each solver gets what its documentation prescribes for that: nothing for the
//! interior-point and proximal methods (Clarabel, PIQP, ProxQP) and OSQP (ADMM needs only a
//! semidefinite P); DAQP its proximal-point iterations (`eps_prox`, automatic for singular
//! problems by default). DAQP's own soft constraints (linear weight w = ρ plus a quadratic term
//! s²/(2ρ_q), ρ_q = 1e8, on the QP in U) are a second DAQP row, marked as such.
//!
//! The referee (the same for all, on the U each returns): J(U) = ½UᵀHU + fᵀU + c + ρ·Σ viol(U)
//! (the slacks re-evaluated from U, the least a solver's s could be), the relative gap
//! (J(U) − J*)/(1 + |J*|) ≤ 1e-6 against Clarabel at 1e-12 (`oracle::soft_qp`; the 1 because J*
//! falls to 0 once this loop settles, where a pure relative gap is undefined; it is 1 + 150 at
//! k = 0, and J* > 1 in the first samples of the loop), hard rows violated by at
//! most 1e-6·max(1, |bound|), and the largest soft violation within 1e-6 of the optimum's (the
//! least possible one). Every solver at the loosest tolerance of 1e-3 … 1e-12 that passes (along
//! the loop: at every sample); one that passes at none is reported as missing, with its verdict
//! at the tightest tolerance, and not timed.
//!
//! Two workloads: k = 0 (cold; the tilt limit cannot be met from the SPEC 3.1 start, the soft
//! rows are violated) and the closed loop (160 samples of the nonlinear quadrotor under our
//! controller, recorded first; then every solver on the same sequence, warm-started the way it
//! supports). Times as in the box-only sections: ours is the whole control step (f and the
//! right-hand sides formed from x, y, r, u(k−1), the solve, the report), timed here; OSQP and
//! Clarabel timed here, their data updates not timed; the Python peers by their own clocks.
//! Setup (problem construction and factorisations) is printed apart for every solver: ours is
//! the offline design of the constrained data (`ConstraintDesign::new`: rows, R, M = A R⁻¹).

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SupportedConeT};
use fgmpc::report;
use mpc_core::controller::LinearMpc;
use mpc_core::design::quadrotor::paper_scenario;
use mpc_core::design::{ConstraintDesign, ControllerConfig, HostController};
use mpc_core::plant::quadrotor::QuadrotorParams;
use mpc_core::qp::{self, MpcMeasurement, QpSettings, QpStatus, QpWork};
use mpc_core::sim::closed_loop::{run_quadrotor_paper_start, ControllerInputs};
use nalgebra::{DMatrix, DVector};
use serde_json::{json, Value};

use super::{
    clarabel_settings, csc, f64s, median, peer_solve_us, peer_times, peer_z, run_peers, step_times,
    timed, StepTimes, LADDER,
};

#[path = "../../../mpc_core/tests/common/mod.rs"]
mod reference;

use reference::{oracle_solve, reference_qp, ReferenceQp, Sample};

/// The referee's goals: relative cost gap, hard violation (relative to max(1, |bound|)), and
/// the difference of the largest soft violation from the optimum's.
const GOAL: f64 = 1e-6;
const HARD_TOL: f64 = 1e-6;
const SOFT_TOL: f64 = 1e-6;
/// Closed-loop samples (as `mpc_core/tests/closed_loop_constrained.rs`).
const STEPS: usize = 160;
const LOOP_PASSES: usize = 200;
const PEER_LOOP_PASSES: usize = 100;
/// Rounds of the interleaved comparison of our solve alone with DAQP's C library.
const PAIRED_ROUNDS: usize = 10;
const PEER_K0_SOLVES: usize = 2001;
/// OSQP's infinity.
const OSQP_INFTY: f64 = 1e30;

// ---------------------------------------------------------------------------------------------
// The referee

#[derive(Clone, Copy, Debug)]
struct Verdict {
    gap: f64,
    hard: f64,
    soft: f64,
}

impl Verdict {
    fn pass(&self) -> bool {
        self.gap <= GOAL && self.hard <= HARD_TOL && self.soft <= SOFT_TOL
    }
    fn worst(self, o: Verdict) -> Verdict {
        let max = |a: f64, b: f64| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            }
        };
        Verdict {
            gap: max(self.gap, o.gap),
            hard: max(self.hard, o.hard),
            soft: max(self.soft, o.soft),
        }
    }
    fn none() -> Verdict {
        Verdict {
            gap: f64::NEG_INFINITY,
            hard: 0.0,
            soft: 0.0,
        }
    }
}

fn fmt(v: Verdict) -> String {
    format!("{:>9.1e} {:>8.1e} {:>8.1e}", v.gap, v.hard, v.soft)
}

/// One sample's QP with its high-accuracy optimum.
struct Referee {
    qp: ReferenceQp,
    u_star: DVector<f64>,
    /// Full cost at U* (with the constant c and the penalty).
    j_star: f64,
    /// Largest soft violation at U*.
    soft_star: f64,
}

impl Referee {
    fn new(qp: ReferenceQp) -> Self {
        let sol = oracle_solve(&qp).expect("Clarabel solves the constrained quadrotor QP");
        let (j, _, soft) = qp.evaluate(&sol.z);
        Self {
            j_star: j + qp.constant,
            soft_star: soft,
            u_star: sol.z,
            qp,
        }
    }

    fn judge(&self, u: &DVector<f64>) -> Verdict {
        if u.len() != self.u_star.len() || !u.iter().all(|v| v.is_finite()) {
            return Verdict {
                gap: f64::NAN,
                hard: f64::NAN,
                soft: f64::NAN,
            };
        }
        let (j, _, soft) = self.qp.evaluate(u);
        let au = &self.qp.rows * u;
        let hard = (0..self.qp.hard)
            .map(|r| {
                let (lo, hi) = (self.qp.lo[r], self.qp.hi[r]);
                ((lo - au[r]) / lo.abs().max(1.0))
                    .max((au[r] - hi) / hi.abs().max(1.0))
                    .max(0.0)
            })
            .fold(0.0, f64::max);
        Verdict {
            gap: (j + self.qp.constant - self.j_star) / (1.0 + self.j_star.abs()),
            hard,
            soft: (soft - self.soft_star).abs(),
        }
    }
}

fn judge_all(referees: &[Referee], us: &[DVector<f64>]) -> Verdict {
    assert_eq!(referees.len(), us.len());
    referees
        .iter()
        .zip(us)
        .fold(Verdict::none(), |v, (r, u)| v.worst(r.judge(u)))
}

// ---------------------------------------------------------------------------------------------
// The slack formulation every other solver gets

/// x = (U, s): min ½xᵀPx + qᵀx, xl ≤ x ≤ xu, l ≤ C x ≤ u. P and C are the same at every sample.
struct Slack {
    n: usize,
    nv: usize,
    p: DMatrix<f64>,
    c: DMatrix<f64>,
}

/// The per-sample data of [`Slack`] (±∞ where a side is open).
struct SlackData {
    q: Vec<f64>,
    xl: Vec<f64>,
    xu: Vec<f64>,
    l: Vec<f64>,
    u: Vec<f64>,
}

impl Slack {
    fn new(q: &ReferenceQp) -> Self {
        let n = q.h.nrows();
        let m = q.rows.nrows();
        let ns = m - q.hard;
        for r in 0..n {
            for j in 0..n {
                assert_eq!(
                    q.rows[(r, j)],
                    if r == j { 1.0 } else { 0.0 },
                    "the first n rows are the input box"
                );
            }
        }
        let nv = n + ns;
        let mut p = DMatrix::zeros(nv, nv);
        p.view_mut((0, 0), (n, n)).copy_from(&q.h);
        let mut rows: Vec<DVector<f64>> = vec![];
        for r in n..q.hard {
            let mut v = DVector::zeros(nv);
            v.rows_mut(0, n).copy_from(&q.rows.row(r).transpose());
            rows.push(v);
        }
        for r in q.hard..m {
            for (finite, sign) in [(q.hi[r].is_finite(), -1.0), (q.lo[r].is_finite(), 1.0)] {
                if finite {
                    let mut v = DVector::zeros(nv);
                    v.rows_mut(0, n).copy_from(&q.rows.row(r).transpose());
                    v[n + r - q.hard] = sign;
                    rows.push(v);
                }
            }
        }
        let c = DMatrix::from_fn(rows.len(), nv, |i, j| rows[i][j]);
        Self { n, nv, p, c }
    }

    fn data(&self, q: &ReferenceQp) -> SlackData {
        let (n, m) = (self.n, q.rows.nrows());
        let inf = f64::INFINITY;
        let mut qv: Vec<f64> = q.f.iter().copied().collect();
        qv.extend(q.penalty.iter());
        let mut xl: Vec<f64> = q.lo.rows(0, n).iter().copied().collect();
        let mut xu: Vec<f64> = q.hi.rows(0, n).iter().copied().collect();
        xl.extend(std::iter::repeat_n(0.0, m - q.hard));
        xu.extend(std::iter::repeat_n(inf, m - q.hard));
        let (mut l, mut u) = (vec![], vec![]);
        for r in n..q.hard {
            l.push(q.lo[r]);
            u.push(q.hi[r]);
        }
        for r in q.hard..m {
            if q.hi[r].is_finite() {
                l.push(-inf);
                u.push(q.hi[r]);
            }
            if q.lo[r].is_finite() {
                l.push(q.lo[r]);
                u.push(inf);
            }
        }
        assert_eq!(l.len(), self.c.nrows());
        SlackData {
            q: qv,
            xl,
            xu,
            l,
            u,
        }
    }
}

fn first_n(x: &[f64], n: usize) -> DVector<f64> {
    if x.len() < n {
        return DVector::from_element(n, f64::NAN);
    }
    DVector::from_row_slice(&x[..n])
}

// ---------------------------------------------------------------------------------------------
// OSQP (Rust crate): A = [I; C], bounds [xl; l] … [xu; u]

fn osqp_bounds(s: &SlackData) -> (Vec<f64>, Vec<f64>) {
    let clip = |v: f64| v.clamp(-OSQP_INFTY, OSQP_INFTY);
    let l = s.xl.iter().chain(&s.l).map(|v| clip(*v)).collect();
    let u = s.xu.iter().chain(&s.u).map(|v| clip(*v)).collect();
    (l, u)
}

fn osqp_problem(sl: &Slack, d: &SlackData, eps: f64, warm: bool) -> osqp::Problem {
    let nv = sl.nv;
    let p = osqp::CscMatrix::from_column_iter(nv, nv, sl.p.iter().copied()).into_upper_tri();
    let mc = sl.c.nrows();
    let a = osqp::CscMatrix::from_column_iter(
        nv + mc,
        nv,
        (0..nv).flat_map(|j| {
            (0..nv + mc).map(move |i| {
                if i < nv {
                    if i == j {
                        1.0
                    } else {
                        0.0
                    }
                } else {
                    sl.c[(i - nv, j)]
                }
            })
        }),
    );
    let (l, u) = osqp_bounds(d);
    let settings = osqp::Settings::default()
        .eps_abs(eps)
        .eps_rel(eps)
        .verbose(false)
        .warm_start(warm)
        .polish(true)
        .adaptive_rho_interval(Some(25))
        .check_termination(Some(1))
        .max_iter(100_000);
    osqp::Problem::new(p, &d.q, a, &l, &u, &settings).expect("osqp setup")
}

fn osqp_solve(prob: &mut osqp::Problem, n: usize) -> DVector<f64> {
    osqp_solve_status(prob, n).0
}

/// OSQP's U (NaNs without a solution) and the name of its status.
fn osqp_solve_status(prob: &mut osqp::Problem, n: usize) -> (DVector<f64>, &'static str) {
    let nan = || DVector::from_element(n, f64::NAN);
    match prob.solve() {
        osqp::Status::Solved(s) => (first_n(s.x(), n), "solved"),
        osqp::Status::SolvedInaccurate(s) => (first_n(s.x(), n), "solved inaccurate"),
        osqp::Status::MaxIterationsReached(_) => (nan(), "iteration cap (100 000)"),
        osqp::Status::TimeLimitReached(_) => (nan(), "time limit"),
        osqp::Status::PrimalInfeasible(_) | osqp::Status::PrimalInfeasibleInaccurate(_) => {
            (nan(), "primal infeasible")
        }
        osqp::Status::DualInfeasible(_) | osqp::Status::DualInfeasibleInaccurate(_) => {
            (nan(), "dual infeasible")
        }
        _ => (nan(), "other"),
    }
}

/// Which samples of a warm-started OSQP pass end without a solution, by status.
fn osqp_statuses(sl: &Slack, data: &[SlackData], eps: f64) -> Vec<&'static str> {
    let mut prob = osqp_problem(sl, &data[0], eps, true);
    let mut out = vec![];
    for (k, d) in data.iter().enumerate() {
        if k > 0 {
            prob.update_lin_cost(&d.q);
            let (l, u) = osqp_bounds(d);
            prob.update_bounds(&l, &u);
        }
        out.push(osqp_solve_status(&mut prob, sl.n).1);
    }
    out
}

/// One OSQP pass along `data`: set up on the first QP, then q and the bounds updated, warm start
/// (previous x, y) if `warm`. Returns U per QP and (setup µs, solve µs per QP).
fn osqp_pass(
    sl: &Slack,
    data: &[SlackData],
    eps: f64,
    warm: bool,
) -> (Vec<DVector<f64>>, f64, Vec<f64>) {
    let (mut prob, setup) = timed(|| osqp_problem(sl, &data[0], eps, warm));
    let (mut us, mut t) = (vec![], vec![]);
    for (k, d) in data.iter().enumerate() {
        if k > 0 {
            prob.update_lin_cost(&d.q);
            let (l, u) = osqp_bounds(d);
            prob.update_bounds(&l, &u);
        }
        let (u, dt) = timed(|| osqp_solve(&mut prob, sl.n));
        us.push(u);
        t.push(dt);
    }
    (us, setup, t)
}

// ---------------------------------------------------------------------------------------------
// Clarabel (Rust crate): A x + s = b, s ≥ 0, one row per finite side

struct ClarabelCon {
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    /// For each row of A: (sign, index into [xl|xu|l|u] as (is_general, is_upper, i)).
    sides: Vec<(bool, bool, usize)>,
}

impl ClarabelCon {
    fn new(sl: &Slack, d: &SlackData) -> Self {
        let nv = sl.nv;
        let p = csc(
            nv,
            nv,
            (0..nv)
                .map(|j| {
                    (0..=j)
                        .filter(|&i| sl.p[(i, j)] != 0.0)
                        .map(|i| (i, sl.p[(i, j)]))
                        .collect()
                })
                .collect(),
        );
        let mut sides = vec![];
        for i in 0..nv {
            if d.xu[i].is_finite() {
                sides.push((false, true, i));
            }
            if d.xl[i].is_finite() {
                sides.push((false, false, i));
            }
        }
        for i in 0..sl.c.nrows() {
            if d.u[i].is_finite() {
                sides.push((true, true, i));
            }
            if d.l[i].is_finite() {
                sides.push((true, false, i));
            }
        }
        let mut columns: Vec<Vec<(usize, f64)>> = vec![vec![]; nv];
        for (row, &(general, upper, i)) in sides.iter().enumerate() {
            let sign = if upper { 1.0 } else { -1.0 };
            if general {
                for (j, column) in columns.iter_mut().enumerate() {
                    if sl.c[(i, j)] != 0.0 {
                        column.push((row, sign * sl.c[(i, j)]));
                    }
                }
            } else {
                columns[i].push((row, sign));
            }
        }
        let a = csc(sides.len(), nv, columns);
        Self { p, a, sides }
    }

    fn b(&self, d: &SlackData) -> Vec<f64> {
        self.sides
            .iter()
            .map(|&(general, upper, i)| match (general, upper) {
                (false, true) => d.xu[i],
                (false, false) => -d.xl[i],
                (true, true) => d.u[i],
                (true, false) => -d.l[i],
            })
            .collect()
    }

    fn setup(&self, d: &SlackData, eps: f64) -> DefaultSolver<f64> {
        let cones = vec![SupportedConeT::NonnegativeConeT(self.sides.len())];
        DefaultSolver::new(
            &self.p,
            &d.q,
            &self.a,
            &self.b(d),
            &cones,
            clarabel_settings(eps),
        )
        .expect("clarabel setup")
    }
}

fn clarabel_u(s: &DefaultSolver<f64>, n: usize) -> DVector<f64> {
    use clarabel::solver::SolverStatus;
    match s.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => first_n(&s.solution.x, n),
        _ => DVector::from_element(n, f64::NAN),
    }
}

fn clarabel_pass(
    cc: &ClarabelCon,
    n: usize,
    data: &[SlackData],
    eps: f64,
) -> (Vec<DVector<f64>>, f64, Vec<f64>) {
    let (mut s, setup) = timed(|| cc.setup(&data[0], eps));
    let (mut us, mut t) = (vec![], vec![]);
    for (k, d) in data.iter().enumerate() {
        if k > 0 {
            s.update_q(&d.q).expect("clarabel q update");
            s.update_b(&cc.b(d)).expect("clarabel b update");
        }
        let ((), dt) = timed(|| s.solve());
        us.push(clarabel_u(&s, n));
        t.push(dt);
    }
    (us, setup, t)
}

// ---------------------------------------------------------------------------------------------
// The closed loop, recorded

struct Recorded {
    x: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
    r: Vec<Vec<f64>>,
    u_prev: Vec<Vec<f64>>,
    /// Our reported cost (without c) per sample, and the iterations.
    cost: Vec<f64>,
    iterations: Vec<u32>,
}

fn record(config: &ControllerConfig) -> Recorded {
    let design = config.design().expect("the example designs");
    let buffers = design.buffers::<f64>();
    let u_before = paper_scenario(&QuadrotorParams::default()).u_prev;
    let mut controller =
        HostController::with_law(&buffers, config.law(), &u_before).expect("consistent buffers");
    let t = run_quadrotor_paper_start(&mut controller, STEPS, config.sample_time)
        .expect("the limited quadrotor runs");
    let reports: Vec<_> = (t.samples.iter().enumerate())
        .map(|(k, s)| {
            let c = s.control.constraints.clone().expect("a constrained report");
            assert_eq!(c.status, QpStatus::Converged, "sample {k}");
            c
        })
        .collect();
    let ControllerInputs { x, y, r, u_prev } = t.controller_inputs(&u_before);
    Recorded {
        x,
        y,
        r,
        u_prev,
        cost: reports.iter().map(|c| c.cost).collect(),
        iterations: reports.iter().map(|c| c.iterations).collect(),
    }
}

fn samples(rec: &Recorded) -> Vec<Sample> {
    (0..rec.x.len())
        .map(|k| {
            let x = DVector::from_row_slice(&rec.x[k]);
            let prev = DVector::from_row_slice(&rec.x[k.saturating_sub(1)]);
            Sample {
                dx: &x - prev,
                x,
                y: DVector::from_row_slice(&rec.y[k]),
                reference: DVector::from_row_slice(&rec.r[k]),
                u_prev: DVector::from_row_slice(&rec.u_prev[k]),
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Ours

fn law_at(config: &ControllerConfig, eps: f64, warm: bool) -> LinearMpc<f64> {
    let mut law = config.law::<f64>();
    law.constrained.tolerance = eps;
    law.settings.warm_start = warm;
    law
}

/// One pass of our controller along the recording (u(k−1) set to the loop's before each step,
/// so that it solves exactly the recorded QPs): the plans U and the step times, µs.
fn ours_pass(
    buffers: &mpc_core::design::ControllerBuffers<f64>,
    law: LinearMpc<f64>,
    rec: &Recorded,
    upto: usize,
) -> (Vec<DVector<f64>>, Vec<f64>, Vec<u32>) {
    let mut c = HostController::with_law(buffers, law, &rec.u_prev[0]).expect("buffers");
    let (mut plans, mut t, mut it) = (vec![], vec![], vec![]);
    for k in 0..upto {
        c.set_input(&rec.u_prev[k]);
        let (report, dt) = timed(|| c.step(black_box(&rec.x[k]), &rec.y[k], &rec.r[k]));
        t.push(dt);
        it.push(report.iterations);
        plans.push(DVector::from_vec(c.planned_moves()));
    }
    (plans, t, it)
}

/// One pass of `qp::dual::solve` alone along the samples (one workspace, warm-started from the
/// previous working set if `warm`): f and the right-hand sides formed first, untimed, by the
/// controller's own code; the plans U = D z, and the solve times (µs) if asked for.
fn dual_pass(
    data: &mpc_core::controller::ControllerData<'_, f64>,
    samples: &[Sample],
    rec: &Recorded,
    eps: f64,
    warm: bool,
    mut times: Option<&mut Vec<f64>>,
) -> Vec<DVector<f64>> {
    let mc = data.constraints().expect("constraints");
    let (n, m) = (mc.n(), mc.m());
    let mut floats = vec![0.0; QpWork::<f64>::floats_len(n)];
    let mut indices = vec![0u16; QpWork::<f64>::indices_len(n, m)];
    let mut work = QpWork::<f64, u16>::new(&mut floats, &mut indices);
    let (mut f, mut lo, mut hi, mut yc) = (
        vec![0.0; n],
        vec![0.0; m],
        vec![0.0; m],
        vec![0.0; mc.nyc()],
    );
    let mut z = vec![0.0; n];
    let mut plans = vec![];
    for (k, s) in samples.iter().enumerate() {
        let err: Vec<f64> = s.reference.iter().zip(&s.y).map(|(r, y)| r - y).collect();
        data.linear_term(s.dx.as_slice(), &err, &rec.u_prev[k], &mut f);
        let meas = MpcMeasurement {
            dx: s.dx.as_slice(),
            x: s.x.as_slice(),
            y: s.y.as_slice(),
            u_prev: &rec.u_prev[k],
        };
        mc.bounds(&meas, &mut lo, &mut hi, &mut yc)
            .expect("lengths");
        let settings = QpSettings {
            tolerance: eps,
            warm_start: warm && k > 0,
            ..QpSettings::default()
        };
        let (report, t) = timed(|| {
            qp::solve(
                mc.qp(),
                black_box(&f),
                &lo,
                &hi,
                &mut z,
                &mut work,
                &settings,
            )
        });
        assert_eq!(report.status, QpStatus::Converged, "sample {k}");
        if let Some(v) = times.as_deref_mut() {
            v.push(t);
        }
        plans.push(DVector::from_iterator(
            n,
            z.iter().zip(mc.scaling()).map(|(z, d)| z * d),
        ));
    }
    plans
}

// ---------------------------------------------------------------------------------------------
// The tables

struct Row {
    name: String,
    setting: String,
    verdict: Verdict,
    setup: Option<f64>,
    time: f64,
    worst: Option<(f64, usize)>,
    note: String,
}

fn print_rows(rows: &[Row], closed_loop: bool) {
    let ours = &rows[0];
    println!(
        "{:<44} {:<16} {:>9} {:>8} {:>8} {:>9} {:>10} {:>14} {:>7} {:>7}",
        "solver",
        "setting",
        "gap",
        "hard",
        "soft",
        "setup µs",
        if closed_loop {
            "median µs"
        } else {
            "solve µs"
        },
        if closed_loop { "worst µs (k)" } else { "" },
        "×",
        if closed_loop { "×worst" } else { "" }
    );
    for r in rows {
        let setup = r.setup.map_or("-".into(), |s| format!("{s:.1}"));
        let (worst, xworst) = match (r.worst, ours.worst) {
            (Some((w, k)), Some((ow, _))) => {
                (format!("{w:>8.2} ({k:>3})"), format!("{:>6.1}×", w / ow))
            }
            _ => (String::new(), String::new()),
        };
        println!(
            "{:<44} {:<16} {} {:>9} {:>10.2} {:>14} {:>6.1}× {:>7}",
            r.name,
            r.setting,
            fmt(r.verdict),
            setup,
            r.time,
            worst,
            r.time / ours.time,
            xworst
        );
        if !r.note.is_empty() {
            println!("{:<44}   {}", "", r.note);
        }
    }
}

fn qp_json(d: &SlackData, q: &ReferenceQp) -> Value {
    json!({
        "q": d.q, "xl": d.xl, "xu": d.xu, "l": d.l, "u": d.u,
        "f": q.f.iter().copied().collect::<Vec<_>>(),
        "lo": q.lo.iter().copied().collect::<Vec<_>>(),
        "hi": q.hi.iter().copied().collect::<Vec<_>>(),
    })
}

fn matrix_json(m: &DMatrix<f64>) -> Value {
    Value::from(
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect::<Vec<_>>())
            .collect::<Vec<_>>(),
    )
}

/// The Python peers of this section: (job solver, package, label, clock, note). ProxQP (dense,
/// `qp_peers.py` has it as "proxqp") is left out: on this slack formulation it took up to
/// 10 000 iterations (≈ 1.5 s) at some samples of the loop without reaching its tolerance, which
/// made the tolerance ladder take many minutes.
const PEERS: [(&str, &str, &str, &str, &str); 4] = [
    (
        "daqp",
        "daqp",
        "DAQP",
        "Python, own clock",
        "slack form, eps_prox automatic (proximal point); warm: Model.update keeps the working set; \
         its clock leaves out Model.update, which forms v = R⁻ᵀf and d = b + M v (m·n products; \
         our solve does the same work inside its time)",
    ),
    (
        "daqp_soft",
        "daqp",
        "DAQP own soft rows",
        "Python, own clock",
        "QP in U, sense 8, w = ρ, ρ_q = 1e8 (not the identical formulation); warm: working set kept; \
         its clock leaves out Model.update (v = R⁻ᵀf, d = b + M v), which our solve times",
    ),
    (
        "daqp_soft_c",
        "daqp",
        "DAQP own soft rows",
        "C in-process, our clock",
        "the same through DAQP's C library (its PyPI sdist, built with its setup.py's flags: \
         benches/daqp_harness.c); warm samples timed around daqp_update_ldp + daqp_solve, \
         the work our solve's time covers (cold: daqp_solve timed, the update is in the setup)",
    ),
    (
        "piqp",
        "piqp",
        "PIQP dense",
        "Python, own clock",
        "slack form; no warm start in its API (setup reused, own initial point)",
    ),
];

pub fn run_section(overhead: f64) {
    let started = Instant::now();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/quadrotor_limited.yaml");
    let text = std::fs::read_to_string(&path).expect("examples/quadrotor_limited.yaml");
    let config = ControllerConfig::from_yaml(&text, &path.display().to_string()).expect("valid");
    let design = config.design().expect("the example designs");
    let cons = design
        .constraints
        .as_deref()
        .expect("the example has constraints");
    let buffers = design.buffers::<f64>();

    // ----- the recording and the referee
    let rec = record(&config);
    let samples = samples(&rec);
    let referees: Vec<Referee> = samples
        .iter()
        .map(|s| Referee::new(reference_qp(&design, cons, s)))
        .collect();
    let (n, m, hard) = (
        referees[0].qp.h.nrows(),
        referees[0].qp.rows.nrows(),
        referees[0].qp.hard,
    );
    let slack = Slack::new(&referees[0].qp);
    let mut structure = 0.0f64;
    for r in &referees {
        structure = structure
            .max((&r.qp.h - &referees[0].qp.h).amax())
            .max((&r.qp.rows - &referees[0].qp.rows).amax());
    }
    let data: Vec<SlackData> = referees.iter().map(|r| slack.data(&r.qp)).collect();
    let consistency = referees
        .iter()
        .zip(&rec.cost)
        .map(|(r, c)| (c + r.qp.constant - r.j_star).abs() / (1.0 + r.j_star.abs()))
        .fold(0.0, f64::max);
    let violating = referees.iter().filter(|r| r.soft_star > 1e-9).count();
    let j_range = referees.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| {
        (a.min(r.j_star), b.max(r.j_star))
    });
    println!(
        "\n\n== constrained quadrotor QP (examples/quadrotor_limited.yaml, method §2.4.3): n = {n} moves, m = {m} rows \
         ({n} box, {} rate, {} soft: |φ|, |θ| ≤ 0.05 over Np = 20, ρ = 1e3) ==",
        hard - n,
        m - hard
    );
    println!(
        "every solver but ours gets the slack formulation: {} variables (U, s), {} simple bounds, {} general rows (each soft row twice);",
        slack.nv,
        slack.nv,
        slack.c.nrows()
    );
    println!(
        "referee on the returned U: (J − J*)/(1 + |J*|) ≤ {GOAL:e} against Clarabel at 1e-12 (J with c and ρ·Σviol(U)), hard violation ≤ {HARD_TOL:e}·max(1, |b|),"
    );
    println!(
        " |max soft violation − the optimum's| ≤ {SOFT_TOL:e}; each solver at the loosest tolerance of 1e-3 … 1e-12 that passes"
    );
    println!(
        "the loop: {STEPS} samples (Ts = 0.05 s) of the nonlinear quadrotor under our controller; the soft rows are violated at {violating} \
         of them (the tilt limit cannot hold from the start); J* from {:.4e} to {:.4e}; H and the rows the same at every sample to {structure:.0e};",
        j_range.0, j_range.1
    );
    println!(
        " our loop's reported costs vs Clarabel on the independently built QPs: max relative difference {consistency:.1e}; our iterations per sample max {}, mean {:.2}",
        rec.iterations.iter().max().unwrap_or(&0),
        rec.iterations.iter().sum::<u32>() as f64 / rec.iterations.len() as f64
    );

    // ----- ours
    let loosest_ours = |warm: bool, upto: usize| {
        LADDER.iter().copied().find(|&eps| {
            let (plans, _, _) = ours_pass(&buffers, law_at(&config, eps, warm), &rec, upto);
            judge_all(&referees[..upto], &plans).pass()
        })
    };
    let spec = config
        .constraint_spec(&design)
        .expect("spec")
        .expect("constraints");
    let ours_setup: Vec<f64> = (0..21)
        .map(|_| {
            timed(|| {
                let c = ConstraintDesign::new(&design, &spec).expect("designs");
                black_box(c.buffers::<f64>());
            })
            .1
        })
        .collect();
    let ours_setup = median(&ours_setup);
    // Forming f and the right-hand sides (inside our step; the others are handed them).
    let data0 = buffers.data().expect("buffers");
    let mc = data0.constraints().expect("constraints");
    let rhs_us = {
        let s = &samples[1];
        let (dx, x, y) = (
            s.dx.as_slice().to_vec(),
            s.x.as_slice().to_vec(),
            s.y.as_slice().to_vec(),
        );
        let err: Vec<f64> = s.reference.iter().zip(&y).map(|(r, y)| r - y).collect();
        let up = s.u_prev.as_slice().to_vec();
        let (mut f, mut lo, mut hi, mut yc) = (
            vec![0.0; n],
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; mc.nyc()],
        );
        report::median_us(41, 5000, || {
            data0.linear_term(black_box(&dx), &err, &up, &mut f);
            let meas = MpcMeasurement {
                dx: &dx,
                x: &x,
                y: &y,
                u_prev: &up,
            };
            mc.bounds(&meas, &mut lo, &mut hi, &mut yc);
            black_box((&f, &lo, &hi));
        })
    };
    let mut k0_rows = vec![];
    let mut loop_rows = vec![];
    let ours_k0_eps = loosest_ours(false, 1);
    match ours_k0_eps {
        Some(eps) => {
            let mut c =
                HostController::with_law(&buffers, law_at(&config, eps, false), &rec.u_prev[0])
                    .expect("buffers");
            let mut iterations = 0;
            // Single cold calls, timed as the loop's samples (median of 2001, less the timer's
            // overhead); the median of batches of 500 is printed beside it (on this loaded
            // machine the two differed by up to 1.5× either way from run to run).
            let singles: Vec<f64> = (0..2001)
                .map(|_| {
                    c.restart();
                    c.set_input(&rec.u_prev[0]);
                    let (report, t) = timed(|| c.step(black_box(&rec.x[0]), &rec.y[0], &rec.r[0]));
                    iterations = report.iterations;
                    (t - overhead).max(0.0)
                })
                .collect();
            let t = median(&singles);
            let batched = report::median_us(41, 500, || {
                c.restart();
                c.set_input(&rec.u_prev[0]);
                black_box(c.step(black_box(&rec.x[0]), &rec.y[0], &rec.r[0]));
            });
            let plan = DVector::from_vec(c.planned_moves());
            k0_rows.push(Row {
                name: "ours: dual active set (f64)".into(),
                setting: format!("tol {eps:.0e}"),
                verdict: referees[0].judge(&plan),
                setup: Some(ours_setup),
                time: t,
                worst: None,
                note: format!(
                    "whole control step, cold, median of single calls ({batched:.2} µs in batches of 500); {iterations} iterations; forming f and the {m} right-hand sides inside it: {rhs_us:.2} µs; setup = the offline design"
                ),
            });
        }
        None => panic!("our solver misses the referee at k = 0 at every tolerance"),
    }
    let ours_loop = |warm: bool| -> Option<(Row, StepTimes)> {
        let eps = loosest_ours(warm, STEPS)?;
        let mut verdict = Verdict::none();
        let mut passes = vec![];
        let mut its = vec![];
        for _ in 0..LOOP_PASSES {
            let (plans, t, it) = ours_pass(&buffers, law_at(&config, eps, warm), &rec, STEPS);
            verdict = verdict.worst(judge_all(&referees, &plans));
            passes.push(t);
            its = it;
        }
        let st = step_times(&passes, overhead);
        Some((
            Row {
                name: format!(
                    "ours: dual active set (f64){}",
                    if warm { "" } else { ", cold" }
                ),
                setting: format!("tol {eps:.0e}"),
                verdict,
                setup: Some(ours_setup),
                time: st.median,
                worst: Some((st.worst, st.worst_step)),
                note: format!(
                    "{}; iterations per sample median {}, max {}",
                    if warm {
                        "whole control step, warm: the last working set and its multipliers (kept in the law's state)"
                    } else {
                        "whole control step, cold at every sample (warm_start off)"
                    },
                    median(&its.iter().map(|&i| i as f64).collect::<Vec<_>>()),
                    its.iter().max().unwrap_or(&0)
                ),
            },
            st,
        ))
    };
    let warm = ours_loop(true).expect("our warm-started loop passes the referee");
    let cold = ours_loop(false);
    loop_rows.push(warm.0);

    // ----- ours, the solver alone (`qp::dual::solve` on f and the right-hand sides formed
    // beforehand, as the other solvers are handed them), at the loop's tolerance
    let solver_eps = LADDER
        .iter()
        .copied()
        .find(|&eps| {
            let us = dual_pass(&data0, &samples, &rec, eps, true, None);
            judge_all(&referees, &us).pass()
        })
        .expect("the dual solve alone passes along the loop");
    // `count` timed passes of the solve alone along the loop, and the referee's worst verdict.
    let solve_alone_passes = |count: usize| {
        let (mut passes, mut verdict) = (vec![], Verdict::none());
        for _ in 0..count {
            let mut t = vec![];
            let us = dual_pass(&data0, &samples, &rec, solver_eps, true, Some(&mut t));
            verdict = verdict.worst(judge_all(&referees, &us));
            passes.push(t);
        }
        (passes, verdict)
    };
    let (passes, solver_verdict) = solve_alone_passes(LOOP_PASSES);
    let st = step_times(&passes, overhead);
    loop_rows.push(Row {
        name: "ours: qp::dual::solve alone (f64)".into(),
        setting: format!("tol {solver_eps:.0e}"),
        verdict: solver_verdict,
        setup: Some(ours_setup),
        time: st.median,
        worst: Some((st.worst, st.worst_step)),
        note: "the solve on f and the right-hand sides formed beforehand (not timed), warm from the last working set".into(),
    });
    let k0_solver = {
        let mut t = vec![];
        for _ in 0..201 {
            let mut one = vec![];
            dual_pass(
                &data0,
                &samples[..1],
                &rec,
                ours_k0_eps.unwrap_or(1e-9),
                false,
                Some(&mut one),
            );
            t.push((one[0] - overhead).max(0.0));
        }
        median(&t)
    };
    k0_rows[0]
        .note
        .push_str(&format!("; qp::dual::solve alone: {k0_solver:.2} µs"));

    // ----- OSQP
    let osqp_k0 = LADDER.iter().copied().find(|&eps| {
        let mut p = osqp_problem(&slack, &data[0], eps, false);
        referees[0].judge(&osqp_solve(&mut p, n)).pass()
    });
    match osqp_k0 {
        Some(eps) => {
            let mut prob = osqp_problem(&slack, &data[0], eps, false);
            let mut u = osqp_solve(&mut prob, n);
            let t = report::median_us(41, 50, || u = osqp_solve(&mut prob, n));
            let setups: Vec<f64> = (0..101)
                .map(|_| timed(|| osqp_problem(&slack, &data[0], eps, false)).1)
                .collect();
            k0_rows.push(Row {
                name: "OSQP 0.6 (ADMM; Rust crate)".into(),
                setting: format!("eps {eps:.0e}, polish"),
                verdict: referees[0].judge(&u),
                setup: Some(median(&setups)),
                time: t,
                worst: None,
                note: "cold (warm_start off); rho adapted every 25 iterations".into(),
            });
        }
        None => {
            let mut p = osqp_problem(&slack, &data[0], 1e-12, false);
            println!(
                "OSQP 0.6 misses the referee at k = 0 at every tolerance (at 1e-12: gap, hard, soft = {})",
                fmt(referees[0].judge(&osqp_solve(&mut p, n)))
            );
        }
    }
    let osqp_loop = LADDER
        .iter()
        .copied()
        .find(|&eps| judge_all(&referees, &osqp_pass(&slack, &data, eps, true).0).pass());
    match osqp_loop {
        Some(eps) => {
            let (mut setups, mut passes, mut verdict) = (vec![], vec![], Verdict::none());
            for _ in 0..LOOP_PASSES {
                let (us, s, t) = osqp_pass(&slack, &data, eps, true);
                verdict = verdict.worst(judge_all(&referees, &us));
                setups.push(s);
                passes.push(t);
            }
            let st = step_times(&passes, overhead);
            loop_rows.push(Row {
                name: "OSQP 0.6 (ADMM; Rust crate)".into(),
                setting: format!("eps {eps:.0e}, polish"),
                verdict,
                setup: Some(median(&setups)),
                time: st.median,
                worst: Some((st.worst, st.worst_step)),
                note: "warm start: previous x, y (warm_start on); q and bounds updated (not timed)"
                    .into(),
            });
        }
        None => {
            println!("OSQP 0.6 misses the referee along the loop at every tolerance:");
            for eps in [1e-4, 1e-6, 1e-8, 1e-10, 1e-12] {
                let us = osqp_pass(&slack, &data, eps, true).0;
                let failing: Vec<usize> = (0..us.len())
                    .filter(|&k| !referees[k].judge(&us[k]).pass())
                    .collect();
                let statuses = osqp_statuses(&slack, &data, eps);
                let mut unsolved: Vec<(&str, usize)> = vec![];
                for s in statuses.iter().filter(|s| !s.starts_with("solved")) {
                    match unsolved.iter_mut().find(|(name, _)| name == s) {
                        Some(e) => e.1 += 1,
                        None => unsolved.push((s, 1)),
                    }
                }
                let solved_failing: Vec<Verdict> = failing
                    .iter()
                    .filter(|&&k| !us[k][0].is_nan())
                    .map(|&k| referees[k].judge(&us[k]))
                    .collect();
                let worst = solved_failing
                    .iter()
                    .copied()
                    .fold(Verdict::none(), Verdict::worst);
                println!(
                    "  eps {eps:.0e}: fails at {} of {STEPS} samples (first {:?}); without a solution: {unsolved:?}{}",
                    failing.len(),
                    failing.first(),
                    if solved_failing.is_empty() {
                        String::new()
                    } else {
                        format!(
                            "; {} solved but off: worst gap, hard, soft = {}",
                            solved_failing.len(),
                            fmt(worst)
                        )
                    }
                );
            }
        }
    }

    // ----- Clarabel
    let cc = ClarabelCon::new(&slack, &data[0]);
    let clarabel_k0 = LADDER.iter().copied().find(|&eps| {
        let mut s = cc.setup(&data[0], eps);
        s.solve();
        referees[0].judge(&clarabel_u(&s, n)).pass()
    });
    if let Some(eps) = clarabel_k0 {
        let mut s = cc.setup(&data[0], eps);
        let t = report::median_us(41, 20, || s.solve());
        let setups: Vec<f64> = (0..101)
            .map(|_| timed(|| cc.setup(&data[0], eps)).1)
            .collect();
        k0_rows.push(Row {
            name: "Clarabel 0.11 (interior point; Rust crate)".into(),
            setting: format!("tol {eps:.0e}"),
            verdict: referees[0].judge(&clarabel_u(&s, n)),
            setup: Some(median(&setups)),
            time: t,
            worst: None,
            note: String::new(),
        });
    } else {
        println!("Clarabel 0.11 misses the referee at k = 0 at every tolerance");
    }
    let clarabel_loop = LADDER
        .iter()
        .copied()
        .find(|&eps| judge_all(&referees, &clarabel_pass(&cc, n, &data, eps).0).pass());
    if let Some(eps) = clarabel_loop {
        let (mut setups, mut passes, mut verdict) = (vec![], vec![], Verdict::none());
        for _ in 0..LOOP_PASSES / 4 {
            let (us, s, t) = clarabel_pass(&cc, n, &data, eps);
            verdict = verdict.worst(judge_all(&referees, &us));
            setups.push(s);
            passes.push(t);
        }
        let st = step_times(&passes, overhead);
        loop_rows.push(Row {
            name: "Clarabel 0.11 (interior point; Rust crate)".into(),
            setting: format!("tol {eps:.0e}"),
            verdict,
            setup: Some(median(&setups)),
            time: st.median,
            worst: Some((st.worst, st.worst_step)),
            note: "no warm start (interior point): set up once, q and b updated".into(),
        });
    } else {
        println!("Clarabel 0.11 misses the referee along the loop at every tolerance");
    }

    // ----- Python peers
    let native = &referees[0].qp;
    let base = |jobs: Vec<Value>| {
        json!({
            "kind": "general",
            "P": matrix_json(&slack.p),
            "C": matrix_json(&slack.c),
            "native": {
                "H": matrix_json(&native.h),
                "A": matrix_json(&native.rows),
                "hard": native.hard,
                "penalty": native.penalty.iter().copied().collect::<Vec<_>>(),
            },
            "sequences": {
                "k0": [qp_json(&data[0], &referees[0].qp)],
                "loop": data.iter().zip(&referees).map(|(d, r)| qp_json(d, &r.qp)).collect::<Vec<_>>(),
            },
            "jobs": jobs,
        })
    };
    let mut ladder_jobs = vec![];
    for (solver, ..) in PEERS {
        for eps in LADDER {
            ladder_jobs.push(json!({"solver": solver, "eps": eps, "sequence": "k0", "mode": "cold", "passes": 1}));
            ladder_jobs.push(json!({"solver": solver, "eps": eps, "sequence": "loop", "mode": "warm", "passes": 1}));
        }
    }
    let (versions, ladder) = run_peers(&base(ladder_jobs), "constrained-ladder");
    let us_of = |r: &Value| -> Vec<DVector<f64>> {
        peer_z(r)
            .into_iter()
            .map(|z| first_n(z.as_slice(), n))
            .collect()
    };
    let verdict_of = |r: &Value| -> Verdict {
        let us = us_of(r);
        if r["sequence"] == "k0" {
            referees[0].judge(&us[0])
        } else {
            judge_all(&referees, &us)
        }
    };
    let mut timing_jobs = vec![];
    let mut chosen = vec![];
    for (solver, ..) in PEERS {
        for (sequence, mode, passes) in [
            ("k0", "cold", PEER_K0_SOLVES),
            ("loop", "warm", PEER_LOOP_PASSES),
        ] {
            let tried: Vec<&Value> = ladder
                .iter()
                .filter(|r| r["solver"] == solver && r["sequence"] == sequence)
                .collect();
            match tried.iter().find(|r| verdict_of(r).pass()) {
                Some(r) => {
                    let eps = r["eps"].as_f64().unwrap_or(f64::NAN);
                    timing_jobs.push(json!({"solver": solver, "eps": eps, "sequence": sequence, "mode": mode, "passes": passes}));
                    chosen.push((solver, sequence, None));
                }
                None => {
                    let last = tried.last().map(|r| verdict_of(r));
                    chosen.push((solver, sequence, last));
                }
            }
        }
    }
    let (_, timing) = run_peers(&base(timing_jobs), "constrained-timing");
    for (solver, pkg, label, clock, how) in PEERS {
        let name = format!(
            "{label} {} ({clock})",
            versions[pkg].as_str().unwrap_or("?")
        );
        for sequence in ["k0", "loop"] {
            let miss = chosen
                .iter()
                .find(|c| c.0 == solver && c.1 == sequence)
                .and_then(|c| c.2);
            if let Some(v) = miss {
                println!(
                    "{name}: misses the referee {} at every tolerance (at 1e-12: gap, hard, soft = {}); not timed",
                    if sequence == "k0" { "at k = 0" } else { "along the loop" },
                    fmt(v)
                );
                continue;
            }
            let Some(r) = timing
                .iter()
                .find(|r| r["solver"] == solver && r["sequence"] == sequence)
            else {
                continue;
            };
            let it = f64s(&r["iterations"]);
            let setup = Some(median(&f64s(&r["setup_us"])));
            let setting = format!("tol {:.0e}", r["eps"].as_f64().unwrap_or(f64::NAN));
            if sequence == "k0" {
                let t: Vec<f64> = peer_solve_us(r).iter().map(|p| p[0]).collect();
                k0_rows.push(Row {
                    name: name.clone(),
                    setting,
                    verdict: verdict_of(r),
                    setup,
                    time: median(&t),
                    worst: None,
                    note: format!("{how}; {} iterations; set up anew for every solve", it[0]),
                });
            } else {
                let st = step_times(&peer_solve_us(r), 0.0);
                // The C harness also reports DAQP's own clock for the same solves.
                let own = r.get("own_solve_us").map(|_| {
                    let o = step_times(&peer_times(r, "own_solve_us"), 0.0);
                    format!(
                        "; the harness's clock pair ({:.3} µs) subtracted; DAQP's own clock (solve alone) in the same solves: median {:.2}, worst {:.2} µs",
                        r["clock_us"].as_f64().unwrap_or(f64::NAN),
                        o.median,
                        o.worst
                    )
                });
                loop_rows.push(Row {
                    name: name.clone(),
                    setting,
                    verdict: verdict_of(r),
                    setup,
                    time: st.median,
                    worst: Some((st.worst, st.worst_step)),
                    note: format!(
                        "{how}; iterations per sample median {}, max {}{}",
                        median(&it),
                        it.iter().copied().fold(0.0, f64::max),
                        own.unwrap_or_default()
                    ),
                });
            }
        }
    }
    if let Some((row, _)) = cold {
        loop_rows.push(row);
    }

    println!(
        "\nconstrained k = 0 QP (J* = {:.9}, the soft rows violated by up to {:.4e} rad at the optimum), cold, side by side (×: over ours):",
        referees[0].j_star, referees[0].soft_star
    );
    print_rows(&k0_rows, false);
    println!(
        "\nconstrained closed loop, {STEPS} samples, warm-started where the API allows (per sample: median over passes; median and worst over the samples; ×: over ours):"
    );
    print_rows(&loop_rows, true);
    // ----- ours and DAQP's C library on equal terms, interleaved: a process here runs at one of
    // two speed levels about 1.6× apart (ours and the harness alike), and the rows above time one
    // solver after the other, so a run's ratio depends on where each landed. Here each round
    // times our solve alone and then the C harness for a share of the passes, and the ratio is
    // taken per round.
    let c_eps = timing
        .iter()
        .find(|r| r["solver"] == "daqp_soft_c" && r["sequence"] == "loop")
        .and_then(|r| r["eps"].as_f64());
    if let Some(c_eps) = c_eps {
        let (mut ours_m, mut daqp_m) = (vec![], vec![]);
        for _ in 0..PAIRED_ROUNDS {
            let ours_round =
                step_times(&solve_alone_passes(LOOP_PASSES / PAIRED_ROUNDS).0, overhead).median;
            let job = json!({"solver": "daqp_soft_c", "eps": c_eps, "sequence": "loop", "mode": "warm",
                "passes": PEER_LOOP_PASSES / PAIRED_ROUNDS});
            let (_, r) = run_peers(&base(vec![job]), "constrained-paired");
            let daqp_round = step_times(&peer_solve_us(&r[0]), 0.0).median;
            ours_m.push(ours_round);
            daqp_m.push(daqp_round);
        }
        let ratios: Vec<f64> = daqp_m.iter().zip(&ours_m).map(|(d, o)| d / o).collect();
        let range = |v: &[f64]| {
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
            format!("{lo:.2}–{hi:.2}")
        };
        println!(
            "\nours (qp::dual::solve alone) and DAQP own soft rows (C in-process, update + solve), interleaved in {PAIRED_ROUNDS} rounds \
             ({} and {} passes each per round): per round, the loop's median µs: ours {}, DAQP {}; \
             DAQP's time over ours per round: median {:.2} (range {}; > 1: ours faster)",
            LOOP_PASSES / PAIRED_ROUNDS,
            PEER_LOOP_PASSES / PAIRED_ROUNDS,
            range(&ours_m),
            range(&daqp_m),
            median(&ratios),
            range(&ratios)
        );
    }
    println!(
        "tolerances: ours k0/loop as in the rows; OSQP k0 {osqp_k0:?} loop {osqp_loop:?}; Clarabel k0 {clarabel_k0:?} loop {clarabel_loop:?}; section wall time {:.0} s",
        started.elapsed().as_secs_f64()
    );
}
