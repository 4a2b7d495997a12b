//! The paper's quadrotor controller (Section V, method §3.1): hover linearisation, weights,
//! horizons, bounds, and the Table I / Fig. 3 scenario.

use super::condense::Problem;
use super::model::{discretise_zoh, DiscreteModel};
use crate::plant::quadrotor::{self as quad, QuadrotorParams, NU, NX, NY};
use nalgebra::{DMatrix, DVector};

/// Prediction horizon Np of the paper.
pub const PREDICTION_HORIZON: usize = 20;
/// Control horizon Nc (12 decision variables with 4 inputs).
pub const CONTROL_HORIZON: usize = 3;
/// Output weight diag(10, 10, 10, 1, 1, 3) on (x, y, z, θ, φ, ψ) (method §3.1: the paper swaps the
/// names Q and R).
pub const OUTPUT_WEIGHTS: [f64; NY] = [10.0, 10.0, 10.0, 1.0, 1.0, 3.0];
/// Input-rate weight I₄.
pub const INPUT_RATE_WEIGHTS: [f64; NU] = [1.0; NU];

/// The linearisation at hover (eqs. 26–27) from the plant's analytic Jacobians, discretised by
/// ZOH at `ts` (including the β terms).
pub fn hover_model(params: &QuadrotorParams, ts: f64) -> DiscreteModel {
    let x = params.hover_state();
    let u = params.hover_input();
    let ja = params.jacobian_state(&x, &u);
    let jb = params.jacobian_input(&x);
    let a = DMatrix::from_fn(NX, NX, |i, j| ja[i][j]);
    let b = DMatrix::from_fn(NX, NU, |i, j| jb[i][j]);
    let cm = QuadrotorParams::output_matrix();
    let c = DMatrix::from_fn(NY, NX, |i, j| cm[i][j]);
    discretise_zoh(&a, &b, &c, ts)
}

/// The safe reference envelope for (x, y, z, θ, φ, ψ): positions within ±10 m (z in [0, 10] m),
/// pitch and roll within ±0.5 rad (the linearisation is poor beyond), yaw within ±π.
pub fn reference_envelope() -> (DVector<f64>, DVector<f64>) {
    (
        DVector::from_vec(vec![-10.0, -10.0, 0.0, -0.5, -0.5, -core::f64::consts::PI]),
        DVector::from_vec(vec![10.0, 10.0, 10.0, 0.5, 0.5, core::f64::consts::PI]),
    )
}

/// The paper's MPC problem for `params` (method §3.1).
pub fn paper_problem(params: &QuadrotorParams) -> Problem {
    let (reference_min, reference_max) = reference_envelope();
    Problem {
        model: hover_model(params, quad::SAMPLE_TIME_S),
        prediction_horizon: PREDICTION_HORIZON,
        control_horizon: CONTROL_HORIZON,
        output_weight: DMatrix::from_diagonal(&DVector::from_row_slice(&OUTPUT_WEIGHTS)),
        input_rate_weight: DMatrix::from_diagonal(&DVector::from_row_slice(&INPUT_RATE_WEIGHTS)),
        u_min: DVector::from_row_slice(&params.input_lower()),
        u_max: DVector::from_row_slice(&params.input_upper()),
        reference_min,
        reference_max,
    }
}

/// The scenario of Table I / Fig. 3.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Initial plant state: x = 0.1, y = −0.2, z = 1.2, θ = 0.1, φ = −0.1, ψ = 0.2, rates 0.
    pub x0: [f64; NX],
    /// Input before k = 0: hover.
    pub u_prev: [f64; NU],
    /// Reference: hover at (0, 0, 1), zero angles.
    pub reference: [f64; NY],
}

/// The paper's scenario (eqs. 35–37).
pub fn paper_scenario(params: &QuadrotorParams) -> Scenario {
    let mut x0 = [0.0; NX];
    x0[quad::X] = 0.1;
    x0[quad::Y] = -0.2;
    x0[quad::Z] = 1.2;
    x0[quad::THETA] = 0.1;
    x0[quad::PHI] = -0.1;
    x0[quad::PSI] = 0.2;
    Scenario {
        x0,
        u_prev: params.hover_input(),
        reference: [0.0, 0.0, quad::HOVER_ALTITUDE, 0.0, 0.0, 0.0],
    }
}

impl Scenario {
    /// The k = 0 data with the rest convention (Δx(0) = 0, y(0) = C x0): (Δx, y, yʳ, u(−1)).
    pub fn initial_qp_data(&self) -> (DVector<f64>, DVector<f64>, DVector<f64>, DVector<f64>) {
        (
            DVector::zeros(NX),
            DVector::from_row_slice(&QuadrotorParams::output(&self.x0)),
            DVector::from_row_slice(&self.reference),
            DVector::from_row_slice(&self.u_prev),
        )
    }
}
