//! Shared oracle: Clarabel (interior point, pure Rust) for the exact box-QP optimum.
#![allow(dead_code)] // each test binary uses a subset

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

/// Solves min ½zᵀHz + fᵀz s.t. lb ≤ z ≤ ub (finite or infinite bounds) with Clarabel at tight
/// tolerances. Returns the minimiser.
pub fn clarabel_box_qp(
    h: &DMatrix<f64>,
    f: &DVector<f64>,
    lb: &DVector<f64>,
    ub: &DVector<f64>,
) -> DVector<f64> {
    let n = h.nrows();
    // Upper triangle of H in CSC.
    let mut colptr = vec![0];
    let mut rowval = vec![];
    let mut nzval = vec![];
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(h[(i, j)]);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    // Rows: z ≤ ub (finite ones), −z ≤ −lb (finite ones).
    let mut rows: Vec<(usize, f64, f64)> = vec![];
    for i in 0..n {
        if ub[i].is_finite() {
            rows.push((i, 1.0, ub[i]));
        }
        if lb[i].is_finite() {
            rows.push((i, -1.0, -lb[i]));
        }
    }
    let m = rows.len();
    let mut trip: Vec<Vec<(usize, f64)>> = vec![vec![]; n];
    for (r, (i, s, _)) in rows.iter().enumerate() {
        trip[*i].push((r, *s));
    }
    let mut colptr = vec![0];
    let mut rowval = vec![];
    let mut nzval = vec![];
    for col in &trip {
        for (r, v) in col {
            rowval.push(*r);
            nzval.push(*v);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, n, colptr, rowval, nzval);
    let b: Vec<f64> = rows.iter().map(|r| r.2).collect();
    let cones = if m > 0 {
        vec![SupportedConeT::NonnegativeConeT(m)]
    } else {
        vec![]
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
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("clarabel setup");
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "clarabel: {:?}",
        solver.solution.status
    );
    DVector::from_vec(solver.solution.x.clone())
}

/// Projects a Clarabel point (interior, ~1e-10 from the bounds) onto the box.
pub fn clamp(z: &DVector<f64>, lb: &DVector<f64>, ub: &DVector<f64>) -> DVector<f64> {
    DVector::from_fn(z.len(), |i, _| z[i].clamp(lb[i], ub[i]))
}
