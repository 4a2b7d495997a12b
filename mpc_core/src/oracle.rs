//! Reference solver for QPs: Clarabel (interior point, pure Rust), used as the independent oracle
//! for J* in reports and tests: box-constrained QPs ([`box_qp`]), general QPs with equality and
//! inequality rows ([`general_qp`], Clarabel's zero and nonnegative cones), and the exact slack
//! formulation of hard and soft two-sided rows that `mpc_core::qp` solves ([`soft_qp`]).
//! (Feature `oracle`.)

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

/// Solves min ½zᵀHz + fᵀz s.t. lb ≤ z ≤ ub (infinite bounds allowed) with Clarabel at tight
/// tolerances; the interior-point solution is clamped onto the box (it sits ~1e-10 inside).
///
/// # Errors
/// Clarabel's setup error or a status other than solved, as text.
pub fn box_qp(
    h: &DMatrix<f64>,
    f: &DVector<f64>,
    lb: &DVector<f64>,
    ub: &DVector<f64>,
) -> Result<DVector<f64>, String> {
    let n = h.nrows();
    let upper_triangle = (0..n).map(|j| (0..=j).map(move |i| (i, h[(i, j)])).collect());
    let p = csc(n, n, upper_triangle);
    // Constraint rows Az ≤ b: z_i ≤ ub_i and −z_i ≤ −lb_i for the finite bounds.
    let mut b = vec![];
    let mut columns: Vec<Vec<(usize, f64)>> = vec![vec![]; n];
    for i in 0..n {
        for (sign, bound) in [(1.0, ub[i]), (-1.0, -lb[i])] {
            if bound.is_finite() {
                columns[i].push((b.len(), sign));
                b.push(bound);
            }
        }
    }
    let a = csc(b.len(), n, columns.into_iter());
    let cones = if b.is_empty() {
        vec![]
    } else {
        vec![SupportedConeT::NonnegativeConeT(b.len())]
    };
    let q: Vec<f64> = f.iter().copied().collect();
    // Tight tolerances first; Clarabel can stall short of 1e-12 on an ill-conditioned case
    // (InsufficientProgress), and then 1e-10 is asked for, still two orders below what the tests
    // compare against (1e-8 relative).
    let mut last = String::new();
    for tolerance in [1e-12, 1e-10] {
        let settings = DefaultSettings {
            verbose: false,
            tol_gap_abs: tolerance,
            tol_gap_rel: tolerance,
            tol_feas: tolerance,
            tol_ktratio: 1e-10,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|e| format!("clarabel setup: {e:?}"))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                return Ok(DVector::from_fn(n, |i, _| {
                    solver.solution.x[i].clamp(lb[i], ub[i])
                }))
            }
            other => last = format!("clarabel: {other:?}"),
        }
    }
    Err(last)
}

/// Why the oracle gave no solution.
#[derive(Clone, Debug, PartialEq)]
pub enum OracleError {
    /// Clarabel certified that the constraints have no common point.
    Infeasible,
    /// Setup error or another status, as text.
    Failed(String),
}

impl core::fmt::Display for OracleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            OracleError::Infeasible => write!(f, "clarabel: primal infeasible"),
            OracleError::Failed(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for OracleError {}

fn tight_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        tol_ktratio: 1e-10,
        max_iter: 500,
        ..DefaultSettings::default()
    }
}

/// Solves min ½xᵀPx + qᵀx s.t. A_eq x = b_eq, A_in x ≤ b_in with Clarabel at tight tolerances
/// (P symmetric positive semidefinite; only its upper triangle is read). Either constraint block
/// may have zero rows.
///
/// # Errors
/// [`OracleError::Infeasible`] when Clarabel certifies infeasibility, otherwise
/// [`OracleError::Failed`] for a setup error or a status other than (almost) solved.
pub fn general_qp(
    p: &DMatrix<f64>,
    q: &DVector<f64>,
    a_eq: &DMatrix<f64>,
    b_eq: &DVector<f64>,
    a_in: &DMatrix<f64>,
    b_in: &DVector<f64>,
) -> Result<DVector<f64>, OracleError> {
    let n = p.nrows();
    let (me, mi) = (a_eq.nrows(), a_in.nrows());
    if p.ncols() != n
        || q.len() != n
        || a_eq.ncols() != n
        || a_in.ncols() != n
        || b_eq.len() != me
        || b_in.len() != mi
    {
        return Err(OracleError::Failed("general_qp: dimensions".into()));
    }
    let upper_triangle = (0..n).map(|j| {
        (0..=j)
            .filter(|&i| p[(i, j)] != 0.0)
            .map(move |i| (i, p[(i, j)]))
            .collect()
    });
    let pm = csc(n, n, upper_triangle);
    // Clarabel's form A x + s = b, s ∈ K: the zero cone (equalities) first, then the
    // nonnegative cone (s = b − A x ≥ 0).
    let columns = (0..n).map(|j| {
        let mut column = vec![];
        for i in 0..me {
            if a_eq[(i, j)] != 0.0 {
                column.push((i, a_eq[(i, j)]));
            }
        }
        for i in 0..mi {
            if a_in[(i, j)] != 0.0 {
                column.push((me + i, a_in[(i, j)]));
            }
        }
        column
    });
    let a = csc(me + mi, n, columns);
    let mut b: Vec<f64> = b_eq.iter().copied().collect();
    b.extend(b_in.iter().copied());
    let mut cones = vec![];
    if me > 0 {
        cones.push(SupportedConeT::ZeroConeT(me));
    }
    if mi > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(mi));
    }
    let q: Vec<f64> = q.iter().copied().collect();
    // Tight tolerances first; on degenerate instances the interior point method can stall there
    // (InsufficientProgress, AlmostSolved), and is then rerun at 1e-9, still far below what tests
    // compare.
    let mut last = String::new();
    for settings in [tight_settings(), loose_settings()] {
        let mut solver = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings)
            .map_err(|e| OracleError::Failed(format!("clarabel setup: {e:?}")))?;
        solver.solve();
        match solver.solution.status {
            // Not AlmostSolved: on some instances its "reduced accuracy" left a bound inactive
            // against a gradient of O(1) (a cost 1e-5 off); the looser rerun decides instead.
            SolverStatus::Solved => {
                // Clarabel can report a solved status for a point that is not (seen on
                // degenerate instances with equalities): accept only what checks out.
                let x = DVector::from_column_slice(&solver.solution.x[..n]);
                let scale = 1.0 + b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let eq = (a_eq * &x - b_eq).amax();
                let ineq = (a_in * &x - b_in).max().max(0.0);
                if x.iter().all(|v| v.is_finite()) && eq.max(ineq) <= 1e-7 * scale {
                    return Ok(x);
                }
                last = format!(
                    "clarabel: {:?} at a point violating its rows by {:e}",
                    solver.solution.status,
                    eq.max(ineq)
                );
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(OracleError::Infeasible)
            }
            other => last = format!("clarabel: {other:?}"),
        }
    }
    Err(OracleError::Failed(last))
}

fn loose_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-9,
        tol_gap_rel: 1e-9,
        tol_feas: 1e-9,
        tol_ktratio: 1e-7,
        max_iter: 500,
        ..DefaultSettings::default()
    }
}

/// The solution of [`soft_qp`].
#[derive(Clone, Debug)]
pub struct SoftSolution {
    /// The point z.
    pub z: DVector<f64>,
    /// The soft rows' slacks s (their violations at z).
    pub slack: DVector<f64>,
    /// ½zᵀHz + fᵀz + Σ ρ_r s_r.
    pub cost: f64,
    /// Largest violation of a hard row at z.
    pub hard_violation: f64,
    /// Largest violation of a soft row at z, max s_r.
    pub soft_violation: f64,
}

/// Solves the exact slack formulation of hard and soft two-sided rows:
///
/// ```text
/// minimise   ½ zᵀ H z + fᵀ z + Σ_soft ρ_r s_r
/// subject to lo_r ≤ a_r z ≤ hi_r                         (rows r < hard_rows)
///            lo_r − s_r ≤ a_r z ≤ hi_r + s_r,  s_r ≥ 0    (the others)
/// ```
///
/// with infinite bounds dropped, and a hard row with lo = hi as an equality. The slacks are
/// re-evaluated at the returned z (the interior-point values sit ~1e-10 off), and so is the cost.
///
/// Feasibility of the hard rows is decided first and separately, by the LP of
/// [`hard_infeasibility`]: the interior-point method can return a "solved" point of absurd cost
/// on an infeasible instance.
///
/// # Errors
/// [`OracleError::Infeasible`] when the hard rows cannot all hold (their least total violation
/// exceeds 1e-7 of the bounds' scale), otherwise as [`general_qp`].
pub fn soft_qp(
    h: &DMatrix<f64>,
    f: &DVector<f64>,
    rows: &DMatrix<f64>,
    lo: &DVector<f64>,
    hi: &DVector<f64>,
    hard_rows: usize,
    penalty: &DVector<f64>,
) -> Result<SoftSolution, OracleError> {
    let (n, m) = (h.nrows(), rows.nrows());
    let soft = m.saturating_sub(hard_rows);
    if rows.ncols() != n || lo.len() != m || hi.len() != m || penalty.len() != soft {
        return Err(OracleError::Failed("soft_qp: dimensions".into()));
    }
    let scale = 1.0
        + lo.iter()
            .chain(hi.iter())
            .filter(|x| x.is_finite())
            .fold(0.0f64, |a, x| a.max(x.abs()));
    if hard_rows > 0 {
        let hard = rows.rows(0, hard_rows).into_owned();
        let least = hard_infeasibility(
            &hard,
            &lo.rows(0, hard_rows).into_owned(),
            &hi.rows(0, hard_rows).into_owned(),
        )?;
        if least > 1e-7 * scale {
            return Err(OracleError::Infeasible);
        }
    }
    match soft_qp_with(h, f, rows, lo, hi, hard_rows, penalty, true) {
        Err(OracleError::Failed(_)) => soft_qp_with(h, f, rows, lo, hi, hard_rows, penalty, false),
        result => result,
    }
}

/// [`soft_qp`] with hard rows of lo = hi as equalities (`equalities`) or as two inequalities.
#[allow(clippy::too_many_arguments)] // the QP's operands
fn soft_qp_with(
    h: &DMatrix<f64>,
    f: &DVector<f64>,
    rows: &DMatrix<f64>,
    lo: &DVector<f64>,
    hi: &DVector<f64>,
    hard_rows: usize,
    penalty: &DVector<f64>,
    equalities: bool,
) -> Result<SoftSolution, OracleError> {
    let (n, m) = (h.nrows(), rows.nrows());
    let soft = m - hard_rows;
    let nv = n + soft;
    let mut p = DMatrix::zeros(nv, nv);
    p.view_mut((0, 0), (n, n)).copy_from(h);
    let mut q = DVector::zeros(nv);
    q.rows_mut(0, n).copy_from(f);
    q.rows_mut(n, soft).copy_from(penalty);
    let (mut eq, mut b_eq, mut ineq, mut b_in) = (vec![], vec![], vec![], vec![]);
    let row = |r: usize, sign: f64, slack: Option<usize>| {
        let mut v = DVector::zeros(nv);
        for j in 0..n {
            v[j] = sign * rows[(r, j)];
        }
        if let Some(s) = slack {
            v[n + s] = -1.0;
        }
        v
    };
    for r in 0..m {
        let slack = (r >= hard_rows).then(|| r - hard_rows);
        if slack.is_none() && lo[r] == hi[r] && lo[r].is_finite() && equalities {
            eq.push(row(r, 1.0, None));
            b_eq.push(hi[r]);
            continue;
        }
        if hi[r].is_finite() {
            ineq.push(row(r, 1.0, slack));
            b_in.push(hi[r]);
        }
        if lo[r].is_finite() {
            ineq.push(row(r, -1.0, slack));
            b_in.push(-lo[r]);
        }
        if let Some(s) = slack {
            let mut v = DVector::zeros(nv);
            v[n + s] = -1.0;
            ineq.push(v);
            b_in.push(0.0);
        }
    }
    let stack = |v: &[DVector<f64>]| DMatrix::from_fn(v.len(), nv, |i, j| v[i][j]);
    let x = general_qp(
        &p,
        &q,
        &stack(&eq),
        &DVector::from_vec(b_eq),
        &stack(&ineq),
        &DVector::from_vec(b_in),
    )?;
    let z = x.rows(0, n).into_owned();
    let az = rows * &z;
    let violation = |r: usize| (az[r] - hi[r]).max(lo[r] - az[r]).max(0.0);
    let slack = DVector::from_fn(soft, |s, _| violation(hard_rows + s));
    let hard_violation = (0..hard_rows.min(m)).map(violation).fold(0.0, f64::max);
    let soft_violation = slack.iter().copied().fold(0.0, f64::max);
    let cost = 0.5 * z.dot(&(h * &z)) + f.dot(&z) + penalty.dot(&slack);
    Ok(SoftSolution {
        z,
        slack,
        cost,
        hard_violation,
        soft_violation,
    })
}

/// The least total violation Σ t_r of rows lo ≤ A z ≤ hi (the LP min 1ᵀt s.t.
/// lo − t ≤ A z ≤ hi + t, t ≥ 0): zero exactly when they have a common point.
///
/// # Errors
/// As [`general_qp`].
pub fn hard_infeasibility(
    rows: &DMatrix<f64>,
    lo: &DVector<f64>,
    hi: &DVector<f64>,
) -> Result<f64, OracleError> {
    let (m, n) = (rows.nrows(), rows.ncols());
    let nv = n + m;
    let mut q = DVector::zeros(nv);
    q.rows_mut(n, m).fill(1.0);
    let (mut ineq, mut b) = (vec![], vec![]);
    for r in 0..m {
        for (sign, bound) in [(1.0, hi[r]), (-1.0, -lo[r])] {
            if bound.is_finite() {
                let mut v = DVector::zeros(nv);
                for j in 0..n {
                    v[j] = sign * rows[(r, j)];
                }
                v[n + r] = -1.0;
                ineq.push(v);
                b.push(bound);
            }
        }
        let mut v = DVector::zeros(nv);
        v[n + r] = -1.0;
        ineq.push(v);
        b.push(0.0);
    }
    let a = DMatrix::from_fn(ineq.len(), nv, |i, j| ineq[i][j]);
    let x = general_qp(
        &DMatrix::zeros(nv, nv),
        &q,
        &DMatrix::zeros(0, nv),
        &DVector::zeros(0),
        &a,
        &DVector::from_vec(b),
    )?;
    // Re-evaluate at z: the least violation of the point found.
    let z = x.rows(0, n).into_owned();
    let az = rows * &z;
    Ok((0..m)
        .map(|r| (az[r] - hi[r]).max(lo[r] - az[r]).max(0.0))
        .sum())
}

fn csc(m: usize, n: usize, columns: impl Iterator<Item = Vec<(usize, f64)>>) -> CscMatrix<f64> {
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
