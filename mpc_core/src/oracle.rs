//! Reference solver for box-constrained QPs: Clarabel (interior point, pure Rust), used as the
//! independent oracle for J* in reports and tests. (Feature `oracle`.)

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
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        tol_ktratio: 1e-10,
        ..DefaultSettings::default()
    };
    let q: Vec<f64> = f.iter().copied().collect();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| format!("clarabel setup: {e:?}"))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(DVector::from_fn(n, |i, _| {
            solver.solution.x[i].clamp(lb[i], ub[i])
        })),
        other => Err(format!("clarabel: {other:?}")),
    }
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
