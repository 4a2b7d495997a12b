//! Shared by the constrained-QP tests: the QP of one sample in unscaled absolute moves U, built
//! independently of `design::constraints` (output rows by step-by-step simulation of the
//! velocity-form model, bounds from the relaxation rule of method §2.4.3 written out again), and
//! the constrained solve through the runtime (`mpc_core::qp`) in f64 or f32.

#![allow(dead_code)] // each test file uses part of it

use mpc_core::design::{ConstraintDesign, Design};
use mpc_core::oracle::{self, OracleError, SoftSolution};
use mpc_core::qp::{MpcMeasurement, MpcReport, MpcWork, QpSettings};
use mpc_core::real::Real;
use nalgebra::{DMatrix, DVector};

/// One sample's measurement, f64.
#[derive(Clone, Debug)]
pub struct Sample {
    pub dx: DVector<f64>,
    pub x: DVector<f64>,
    pub y: DVector<f64>,
    pub reference: DVector<f64>,
    pub u_prev: DVector<f64>,
}

/// The constrained QP in U: cost ½UᵀHU + fᵀU + c + Σρs.
pub struct ReferenceQp {
    pub h: DMatrix<f64>,
    pub f: DVector<f64>,
    pub constant: f64,
    pub rows: DMatrix<f64>,
    pub lo: DVector<f64>,
    pub hi: DVector<f64>,
    pub hard: usize,
    pub penalty: DVector<f64>,
}

/// y_c(k+1..k+NP) of absolute moves U by simulating Δx(k+1) = A Δx + B Δu, y_c += C_c Δx.
#[allow(clippy::too_many_arguments)] // the model and the sample, spelled out
pub fn simulate_outputs(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    cc: &DMatrix<f64>,
    s: &Sample,
    yc0: &DVector<f64>,
    u: &DVector<f64>,
    np: usize,
    nc: usize,
) -> Vec<DVector<f64>> {
    let nu = b.ncols();
    let (mut dx, mut yc, mut previous) = (s.dx.clone(), yc0.clone(), s.u_prev.clone());
    let mut out = vec![];
    for j in 0..np {
        let current = if j < nc {
            u.rows(j * nu, nu).into_owned()
        } else {
            previous.clone()
        };
        dx = a * &dx + b * (&current - &previous);
        yc += cc * &dx;
        previous = current;
        out.push(yc.clone());
    }
    out
}

/// The bounds of the rule, written out again: move 0 [max(min(u_min, b), a), min(max(u_max, a), b)],
/// move j [min(u_min, b + jδ), max(u_max, a − jδ)], a = u(k−1) − δ, b = u(k−1) + δ.
pub fn relaxed_box(u_min: f64, u_max: f64, delta: f64, u_prev: f64, j: usize) -> (f64, f64) {
    if !delta.is_finite() {
        return (u_min, u_max);
    }
    let (a, b) = (u_prev - delta, u_prev + delta);
    if j == 0 {
        (u_min.min(b).max(a), u_max.max(a).min(b))
    } else {
        (
            u_min.min(b + j as f64 * delta),
            u_max.max(a - j as f64 * delta),
        )
    }
}

/// The reference QP of `design` + `constraints` at sample `s`.
pub fn reference_qp(design: &Design, cons: &ConstraintDesign, s: &Sample) -> ReferenceQp {
    let p = &design.problem;
    let m = &p.model;
    let (nu, np, nc) = (m.nu(), p.prediction_horizon, p.control_horizon);
    let n = nu * nc;
    let qp = design.qp_instance(&s.dx, &s.y, &s.reference, &s.u_prev);
    let delta = cons
        .spec
        .input_rate_max
        .clone()
        .unwrap_or_else(|| DVector::from_element(nu, f64::INFINITY));
    let mut rows: Vec<DVector<f64>> = vec![];
    let (mut lo, mut hi) = (vec![], vec![]);
    for i in 0..n {
        let (l, h) = relaxed_box(
            p.u_min[i % nu],
            p.u_max[i % nu],
            delta[i % nu],
            s.u_prev[i % nu],
            i / nu,
        );
        let mut r = DVector::zeros(n);
        r[i] = 1.0;
        rows.push(r);
        lo.push(l);
        hi.push(h);
    }
    if cons.spec.input_rate_max.is_some() {
        for i in nu..n {
            let mut r = DVector::zeros(n);
            r[i] = 1.0;
            r[i - nu] = -1.0;
            rows.push(r);
            lo.push(-delta[i % nu]);
            hi.push(delta[i % nu]);
        }
    }
    let hard = rows.len();
    let mut penalty = vec![];
    if let Some(limits) = &cons.spec.output_limits {
        let cc = limits.map.clone().unwrap_or_else(|| m.c.clone());
        let yc0 = if limits.map.is_some() {
            &cc * &s.x
        } else {
            s.y.clone()
        };
        let zero = DVector::zeros(n);
        let base = simulate_outputs(&m.a, &m.b, &cc, s, &yc0, &zero, np, nc);
        let columns: Vec<Vec<DVector<f64>>> = (0..n)
            .map(|i| {
                let mut e = DVector::zeros(n);
                e[i] = 1.0;
                let y = simulate_outputs(&m.a, &m.b, &cc, s, &yc0, &e, np, nc);
                y.iter().zip(&base).map(|(a, b)| a - b).collect()
            })
            .collect();
        for j in limits.window.0..=limits.window.1 {
            for c in 0..cc.nrows() {
                if !(limits.min[c].is_finite() || limits.max[c].is_finite()) {
                    continue;
                }
                rows.push(DVector::from_fn(n, |i, _| columns[i][j - 1][c]));
                lo.push(limits.min[c] - base[j - 1][c]);
                hi.push(limits.max[c] - base[j - 1][c]);
                penalty.push(limits.penalty);
            }
        }
    }
    ReferenceQp {
        h: qp.hessian,
        f: qp.linear,
        constant: qp.constant,
        rows: DMatrix::from_fn(rows.len(), n, |r, i| rows[r][i]),
        lo: DVector::from_vec(lo),
        hi: DVector::from_vec(hi),
        hard,
        penalty: DVector::from_vec(penalty),
    }
}

impl ReferenceQp {
    /// ½UᵀHU + fᵀU + Σ ρ_r s_r (without the constant) of a plan, in f64, and the largest hard
    /// and soft violations.
    pub fn evaluate(&self, u: &DVector<f64>) -> (f64, f64, f64) {
        let au = &self.rows * u;
        let (mut hard, mut soft, mut penalty) = (0.0f64, 0.0f64, 0.0);
        for r in 0..au.len() {
            let v = (au[r] - self.hi[r]).max(self.lo[r] - au[r]).max(0.0);
            if r < self.hard {
                hard = hard.max(v);
            } else {
                soft = soft.max(v);
                penalty += self.penalty[r - self.hard] * v;
            }
        }
        (
            0.5 * u.dot(&(&self.h * u)) + self.f.dot(u) + penalty,
            hard,
            soft,
        )
    }
}

/// Clarabel on the reference QP (cost without the constant).
pub fn oracle_solve(q: &ReferenceQp) -> Result<SoftSolution, OracleError> {
    oracle::soft_qp(&q.h, &q.f, &q.rows, &q.lo, &q.hi, q.hard, &q.penalty)
}

/// The runtime's answer in precision R, widened to f64.
pub struct Constrained {
    pub report: MpcReport<f64>,
    /// The plan in unscaled U.
    pub u: DVector<f64>,
    /// The first move exactly as returned (widened).
    pub first_move: Vec<f64>,
    /// u(k−1) and δ exactly as the runtime saw them (rounded to R, widened).
    pub u_prev: Vec<f64>,
    pub delta: Vec<f64>,
    pub u_min: Vec<f64>,
    pub u_max: Vec<f64>,
    /// Machine epsilon of R.
    pub epsilon: f64,
    /// The plan in the scaled variables z (U = D z) and the rows' signed multipliers λ.
    pub z: DVector<f64>,
    pub multipliers: DVector<f64>,
}

fn widen<R: Real>(v: &[R]) -> Vec<f64> {
    v.iter().map(|x| x.to_f64()).collect()
}

/// Solves with the runtime in precision R: f = D f_U formed in f64 and rounded, the rest from
/// the R-precision buffers.
pub fn solve_runtime<R: Real>(
    design: &Design,
    cons: &ConstraintDesign,
    s: &Sample,
    settings: &QpSettings<R>,
) -> Constrained {
    solve_sequence(design, cons, core::slice::from_ref(s), settings)
        .pop()
        .unwrap()
}

/// [`solve_runtime`] over several samples with one workspace (so `settings.warm_start` carries
/// the working set from one sample to the next).
pub fn solve_sequence<R: Real>(
    design: &Design,
    cons: &ConstraintDesign,
    samples: &[Sample],
    settings: &QpSettings<R>,
) -> Vec<Constrained> {
    let buffers = cons.buffers::<R>();
    let data = buffers.data().unwrap();
    let (n, m) = (data.n(), data.m());
    let mut floats = vec![R::ZERO; MpcWork::<R>::floats_len(n, m, data.nyc())];
    let mut indices = vec![0u16; MpcWork::<R>::indices_len(n, m)];
    let mut work = MpcWork::new(&data, &mut floats, &mut indices);
    let mut out = vec![];
    for s in samples {
        let qp = design.qp_instance(&s.dx, &s.y, &s.reference, &s.u_prev);
        let f: Vec<R> = (0..n)
            .map(|i| R::from_f64(design.scaling[i] * qp.linear[i]))
            .collect();
        let r = |v: &DVector<f64>| v.iter().map(|x| R::from_f64(*x)).collect::<Vec<R>>();
        let (dx, x, y, u_prev) = (r(&s.dx), r(&s.x), r(&s.y), r(&s.u_prev));
        let meas = MpcMeasurement {
            dx: &dx,
            x: &x,
            y: &y,
            u_prev: &u_prev,
        };
        let mut z = vec![R::ZERO; n];
        let mut first = vec![R::ZERO; data.nu()];
        let report = data.solve(&f, &meas, &mut z, &mut first, &mut work, settings);
        let mut multipliers = vec![R::ZERO; m];
        work.qp().multipliers(data.qp(), &mut multipliers);
        let q = report.qp;
        let report = MpcReport {
            qp: mpc_core::qp::QpReport {
                status: q.status,
                iterations: q.iterations,
                cost: q.cost.to_f64(),
                objective: q.objective.to_f64(),
                penalty: q.penalty.to_f64(),
                hard_violation: q.hard_violation.to_f64(),
                soft_violation: q.soft_violation.to_f64(),
                active: q.active,
                saturated: q.saturated,
            },
            relaxed_moves: report.relaxed_moves,
        };
        out.push(Constrained {
            report,
            u: DVector::from_fn(n, |i, _| buffers.scaling[i].to_f64() * z[i].to_f64()),
            first_move: widen(&first),
            u_prev: widen(&u_prev),
            delta: if buffers.rate_max.is_empty() {
                vec![f64::INFINITY; data.nu()]
            } else {
                widen(&buffers.rate_max)
            },
            u_min: widen(&buffers.u_min),
            u_max: widen(&buffers.u_max),
            epsilon: R::EPSILON.to_f64(),
            z: DVector::from_vec(widen(&z)),
            multipliers: DVector::from_vec(widen(&multipliers)),
        });
    }
    out
}

/// The KKT conditions of the slack formulation at a converged f64 solve, in the scaled
/// variables, independently of the solver: H z + f + Aᵀλ = 0, λ_r > 0 only at an upper bound and
/// < 0 only at a lower one, |λ_r| ≤ ρ on soft rows with |λ_r| = ρ where violated, hard rows
/// feasible. Sufficient for optimality (convex problem); used where Clarabel fails.
pub fn kkt_residual(design: &Design, cons: &ConstraintDesign, s: &Sample, c: &Constrained) -> f64 {
    let qp = design.qp_instance(&s.dx, &s.y, &s.reference, &s.u_prev);
    let f = DVector::from_fn(qp.linear.len(), |i, _| design.scaling[i] * qp.linear[i]);
    let (a, z, l) = (&cons.rows, &c.z, &c.multipliers);
    let rq = reference_qp(design, cons, s);
    let g = &design.hessian * z + &f + a.transpose() * l;
    let scale =
        1.0 + f.amax() + design.hessian.amax() * z.amax() + (a.abs().transpose() * l.abs()).amax();
    let mut worst = g.amax() / scale;
    let az = a * z;
    for r in 0..a.nrows() {
        let tol = 1e-9 * (1.0 + az[r].abs());
        let (at_hi, at_lo) = (az[r] >= rq.hi[r] - tol, az[r] <= rq.lo[r] + tol);
        if (l[r] > 0.0 && !at_hi) || (l[r] < 0.0 && !at_lo) {
            worst = worst.max(l[r].abs() / scale);
        }
        let v = (az[r] - rq.hi[r]).max(rq.lo[r] - az[r]).max(0.0);
        if r < rq.hard {
            worst = worst.max(v / (1.0 + rq.hi[r].abs().min(rq.lo[r].abs())));
        } else {
            let rho = rq.penalty[r - rq.hard];
            worst = worst.max((l[r].abs() - rho).max(0.0) / scale);
            if v > tol {
                worst = worst.max((rho - l[r].abs()) / scale);
            }
        }
    }
    worst
}

/// The exact guarantee on the first move (checked in f64, exact for f32 data): the rate bound
/// always, the box whenever it is reachable within one move, otherwise the rate interval's
/// point nearest the box.
pub fn first_move_is_hard_feasible(c: &Constrained) -> Result<(), String> {
    for i in 0..c.first_move.len() {
        let (u, up, d) = (c.first_move[i], c.u_prev[i], c.delta[i]);
        if !u.is_finite() {
            return Err(format!("input {i}: {u}"));
        }
        if d.is_finite() && (u - up).abs() > d {
            return Err(format!("input {i}: |{u} − {up}| > δ = {d}"));
        }
        let reachable = up - d <= c.u_max[i] && up + d >= c.u_min[i];
        if reachable {
            if u < c.u_min[i] || u > c.u_max[i] {
                return Err(format!(
                    "input {i}: {u} outside [{}, {}]",
                    c.u_min[i], c.u_max[i]
                ));
            }
        } else {
            // Approached at the maximal rate: u(k−1) ± δ on the box's side, up to the few ulps
            // by which the runtime shortens δ so that rounding cannot exceed it.
            let target = if up > c.u_max[i] { up - d } else { up + d };
            if (u - target).abs() > 16.0 * c.epsilon * (up.abs() + d) {
                return Err(format!(
                    "input {i}: {u}, expected the maximal-rate move {target}"
                ));
            }
        }
    }
    Ok(())
}
