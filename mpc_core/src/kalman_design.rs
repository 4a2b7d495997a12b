//! Offline design of the steady-state Kalman filter (feature `design`, f64, nalgebra).
//!
//! For `x(k+1) = A x(k) + B u(k) + w(k)`, `y(k) = C x(k) + v(k)` with white `w ~ N(0, Q)` and
//! `v ~ N(0, R)`, the prior covariance `P` of the stationary filter solves the discrete algebraic
//! Riccati equation
//!
//! ```text
//! P = A (P − P Cᵀ S⁻¹ C P) Aᵀ + Q,   S = C P Cᵀ + R,
//! ```
//!
//! found here by iterating the Riccati recursion from `P₀ = Q` until it stops changing (it
//! converges when (A, C) is detectable and (A, Q^½) stabilisable, e.g. Q ≻ 0). The filter-form
//! gain is `K = P Cᵀ S⁻¹` and the posterior covariance `P⁺ = (I − K C) P`; the runtime in
//! [`crate::kalman`] uses K.

use crate::design::model::DiscreteModel;
use crate::design::quadrotor::hover_model;
use crate::plant::quadrotor::{self as quad, QuadrotorParams, NX, NY};
use crate::real::Real;
use nalgebra::DMatrix;

/// Stopping rule of the Riccati iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RiccatiSettings {
    /// Stop when `max|P_{i+1} − P_i| ≤ tolerance · max|P_{i+1}|`.
    pub tolerance: f64,
    /// Give up after this many iterations.
    pub max_iterations: usize,
}

impl Default for RiccatiSettings {
    /// Relative change 1e-13 (a few hundred ulps of the largest entry), at most 1 000 000
    /// iterations (a contraction with spectral radius 0.9999 needs ~3e5).
    fn default() -> Self {
        Self {
            tolerance: 1e-13,
            max_iterations: 1_000_000,
        }
    }
}

/// Why no filter was designed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KalmanDesignError {
    /// Matrix sizes do not fit; the context says which.
    Dimension(&'static str),
    /// A covariance is not symmetric positive (semi)definite, or a matrix is not finite.
    Value(&'static str),
    /// The innovation covariance S lost positive definiteness during the iteration.
    InnovationNotPositiveDefinite,
    /// The iteration did not settle within the allowed iterations (e.g. (A, C) not detectable).
    NoConvergence {
        /// Iterations run.
        iterations: usize,
        /// Last relative change.
        change: f64,
    },
}

impl core::fmt::Display for KalmanDesignError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension(what) => write!(f, "Kalman design: wrong dimension: {what}"),
            Self::Value(what) => write!(f, "Kalman design: invalid value: {what}"),
            Self::InnovationNotPositiveDefinite => {
                write!(
                    f,
                    "Kalman design: innovation covariance not positive definite"
                )
            }
            Self::NoConvergence { iterations, change } => write!(
                f,
                "Kalman design: Riccati iteration did not converge in {iterations} iterations \
                 (last relative change {change:e})"
            ),
        }
    }
}

impl std::error::Error for KalmanDesignError {}

/// A designed steady-state filter.
#[derive(Clone, Debug, PartialEq)]
pub struct KalmanDesign {
    /// Filter-form gain K = P Cᵀ S⁻¹, NX × NY.
    pub gain: DMatrix<f64>,
    /// Stationary prior covariance P (before the measurement update), NX × NX.
    pub prior_covariance: DMatrix<f64>,
    /// Stationary posterior covariance P⁺ = (I − K C) P, NX × NX.
    pub posterior_covariance: DMatrix<f64>,
    /// Innovation covariance S = C P Cᵀ + R, NY × NY.
    pub innovation_covariance: DMatrix<f64>,
    /// Riccati iterations used.
    pub iterations: usize,
    /// Relative residual of the Riccati equation at the returned P, `max|RHS − P| / max|P|`.
    pub riccati_residual: f64,
}

impl KalmanDesign {
    /// The gain row-major in the runtime's scalar type, for [`crate::kalman::KalmanParts::gain`].
    pub fn gain_row_major<R: Real>(&self) -> Vec<R> {
        row_major(&self.gain)
    }
}

/// A matrix row-major in the runtime's scalar type.
pub fn row_major<R: Real>(m: &DMatrix<f64>) -> Vec<R> {
    let mut out = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            out.push(R::from_f64(m[(i, j)]));
        }
    }
    out
}

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0, |acc, v| acc.max(v.abs()))
}

fn symmetrise(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

fn check_covariance(
    m: &DMatrix<f64>,
    n: usize,
    what: &'static str,
) -> Result<(), KalmanDesignError> {
    if m.nrows() != n || m.ncols() != n {
        return Err(KalmanDesignError::Dimension(what));
    }
    if !m.iter().all(|v| v.is_finite()) {
        return Err(KalmanDesignError::Value(what));
    }
    let asym = max_abs(&(m - m.transpose()));
    if asym > 1e-12 * max_abs(m) {
        return Err(KalmanDesignError::Value(what));
    }
    Ok(())
}

/// The quantities of one Riccati step from a prior P.
struct RiccatiStep {
    gain: DMatrix<f64>,
    posterior: DMatrix<f64>,
    innovation: DMatrix<f64>,
    next_prior: DMatrix<f64>,
}

/// One Riccati step from prior P.
fn riccati_step(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<RiccatiStep, KalmanDesignError> {
    let s = symmetrise(&(c * p * c.transpose() + r));
    let chol = s
        .clone()
        .cholesky()
        .ok_or(KalmanDesignError::InnovationNotPositiveDefinite)?;
    // K = P Cᵀ S⁻¹  ⇔  S Kᵀ = C P (S and P symmetric).
    let gain = chol.solve(&(c * p)).transpose();
    // P⁺ = P − K S Kᵀ: symmetric by construction, unlike (I − K C) P in floating point.
    let posterior = symmetrise(&(p - &gain * &s * gain.transpose()));
    let next = symmetrise(&(a * &posterior * a.transpose() + q));
    Ok(RiccatiStep {
        gain,
        posterior,
        innovation: s,
        next_prior: next,
    })
}

/// Designs the steady-state filter of `(A, C)` with process covariance `q` (NX × NX, symmetric,
/// positive semidefinite) and measurement covariance `r` (NY × NY, symmetric positive definite).
///
/// # Errors
/// [`KalmanDesignError::Dimension`] / [`KalmanDesignError::Value`] for malformed inputs,
/// [`KalmanDesignError::InnovationNotPositiveDefinite`] if `r` is not positive definite, and
/// [`KalmanDesignError::NoConvergence`] when the iteration does not settle.
pub fn design_steady_state(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    settings: RiccatiSettings,
) -> Result<KalmanDesign, KalmanDesignError> {
    let nx = a.nrows();
    if nx == 0 || a.ncols() != nx {
        return Err(KalmanDesignError::Dimension(
            "A must be square and non-empty",
        ));
    }
    if c.ncols() != nx || c.nrows() == 0 {
        return Err(KalmanDesignError::Dimension(
            "C must be NY × NX with NY ≥ 1",
        ));
    }
    if !a.iter().chain(c.iter()).all(|v| v.is_finite()) {
        return Err(KalmanDesignError::Value("A and C must be finite"));
    }
    check_covariance(q, nx, "Q must be a symmetric NX × NX matrix")?;
    check_covariance(r, c.nrows(), "R must be a symmetric NY × NY matrix")?;
    let mut p = q.clone();
    let mut change = f64::INFINITY;
    for iteration in 1..=settings.max_iterations {
        let next = riccati_step(a, c, q, r, &p)?.next_prior;
        let scale = max_abs(&next).max(f64::MIN_POSITIVE);
        change = max_abs(&(&next - &p)) / scale;
        p = next;
        if !change.is_finite() {
            break;
        }
        if change <= settings.tolerance {
            let step = riccati_step(a, c, q, r, &p)?;
            let riccati_residual =
                max_abs(&(&step.next_prior - &p)) / max_abs(&p).max(f64::MIN_POSITIVE);
            return Ok(KalmanDesign {
                gain: step.gain,
                prior_covariance: p,
                posterior_covariance: step.posterior,
                innovation_covariance: step.innovation,
                iterations: iteration,
                riccati_residual,
            });
        }
    }
    Err(KalmanDesignError::NoConvergence {
        iterations: settings.max_iterations,
        change,
    })
}

/// Noise model of the quadrotor filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadrotorNoise {
    /// Standard deviation of the measurement noise on `[x, y, z, θ, φ, ψ]` (m, m, m, rad, rad,
    /// rad).
    pub measurement_std: [f64; NY],
    /// Spectral density (as a standard deviation, unit/s²·√s) of white acceleration noise on
    /// `[ẍ, ÿ, z̈, θ̈, φ̈, ψ̈]`: the unmodelled forces and torques (m/s², rad/s²).
    pub acceleration_std: [f64; NY],
}

impl Default for QuadrotorNoise {
    /// 2 cm position and 0.01 rad attitude noise (an indoor motion-capture or good GNSS/IMU
    /// fusion); acceleration noise 0.5 m/s² and 1 rad/s² per √s.
    fn default() -> Self {
        Self {
            measurement_std: [0.02, 0.02, 0.02, 0.01, 0.01, 0.01],
            acceleration_std: [0.5, 0.5, 0.5, 1.0, 1.0, 1.0],
        }
    }
}

/// The quadrotor's process covariance at sample time `ts`: each (position, rate) pair driven by
/// continuous white acceleration noise of density σ² has the exact discrete covariance
/// `σ² [[ts³/3, ts²/2], [ts²/2, ts]]` (drag neglected in Q: β/m·ts ≈ 0.03).
pub fn quadrotor_process_covariance(noise: &QuadrotorNoise, ts: f64) -> DMatrix<f64> {
    let mut q = DMatrix::zeros(NX, NX);
    for (k, &sigma) in noise.acceleration_std.iter().enumerate() {
        let (pos, rate) = (2 * k, 2 * k + 1);
        let s2 = sigma * sigma;
        q[(pos, pos)] = s2 * ts * ts * ts / 3.0;
        q[(pos, rate)] = s2 * ts * ts / 2.0;
        q[(rate, pos)] = s2 * ts * ts / 2.0;
        q[(rate, rate)] = s2 * ts;
    }
    q
}

/// The quadrotor filter: the hover model at [`quad::SAMPLE_TIME_S`] (the controller's
/// linearisation, ZOH, 12 states) and its steady-state design for `noise`.
///
/// # Errors
/// As [`design_steady_state`] (not expected for positive noise levels).
pub fn quadrotor_filter(
    params: &QuadrotorParams,
    noise: &QuadrotorNoise,
) -> Result<(DiscreteModel, KalmanDesign), KalmanDesignError> {
    let model = hover_model(params, quad::SAMPLE_TIME_S);
    let q = quadrotor_process_covariance(noise, quad::SAMPLE_TIME_S);
    let r = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        NY,
        noise.measurement_std.iter().map(|s| s * s),
    ));
    let design = design_steady_state(&model.a, &model.c, &q, &r, RiccatiSettings::default())?;
    Ok((model, design))
}

/// Owned runtime data of a filter (the "flash image"), convertible to [`crate::kalman::KalmanData`].
#[derive(Clone, Debug, PartialEq)]
pub struct KalmanImage<R> {
    /// States NX.
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Outputs NY.
    pub ny: usize,
    /// A row-major.
    pub a: Vec<R>,
    /// B row-major.
    pub b: Vec<R>,
    /// C row-major.
    pub c: Vec<R>,
    /// K row-major.
    pub gain: Vec<R>,
    /// Operating-point state.
    pub x_op: Vec<R>,
    /// Operating-point input.
    pub u_op: Vec<R>,
}

impl<R: Real> KalmanImage<R> {
    /// Collects model, gain and operating point.
    pub fn new(model: &DiscreteModel, design: &KalmanDesign, x_op: &[f64], u_op: &[f64]) -> Self {
        Self {
            nx: model.nx(),
            nu: model.nu(),
            ny: model.ny(),
            a: row_major(&model.a),
            b: row_major(&model.b),
            c: row_major(&model.c),
            gain: design.gain_row_major(),
            x_op: x_op.iter().map(|&v| R::from_f64(v)).collect(),
            u_op: u_op.iter().map(|&v| R::from_f64(v)).collect(),
        }
    }

    /// The quadrotor filter about hover (eqs 26–27).
    ///
    /// # Errors
    /// As [`quadrotor_filter`].
    pub fn quadrotor(
        params: &QuadrotorParams,
        noise: &QuadrotorNoise,
    ) -> Result<Self, KalmanDesignError> {
        let (model, design) = quadrotor_filter(params, noise)?;
        Ok(Self::new(
            &model,
            &design,
            &params.hover_state(),
            &params.hover_input(),
        ))
    }

    /// Borrowed runtime view.
    ///
    /// # Errors
    /// As [`crate::kalman::KalmanData::new`] (only for hand-edited images).
    pub fn data(&self) -> Result<crate::kalman::KalmanData<'_, R>, crate::fgm::SetupError> {
        crate::kalman::KalmanData::new(crate::kalman::KalmanParts {
            nx: self.nx,
            nu: self.nu,
            ny: self.ny,
            a: &self.a,
            b: &self.b,
            c: &self.c,
            gain: &self.gain,
            x_op: &self.x_op,
            u_op: &self.u_op,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kalman::KalmanStatus;
    use crate::plant::quadrotor::NU;
    use crate::sim::{Disturbances, GaussianRng, NoiseSpec, Plant, QuadrotorPlant};
    use nalgebra::DVector;

    #[test]
    fn gain_converges_and_solves_the_riccati_equation() {
        let p = QuadrotorParams::default();
        let (model, design) = quadrotor_filter(&p, &QuadrotorNoise::default()).unwrap();
        // Converged P reproduces itself through the recursion to ~tolerance.
        assert!(
            design.riccati_residual <= 1e-12,
            "{}",
            design.riccati_residual
        );
        assert!(design.iterations < 10_000, "{}", design.iterations);
        // Error dynamics x̃⁺ = (I − K C) A x̃ are Schur stable.
        let ikc = DMatrix::identity(NX, NX) - &design.gain * &model.c;
        let radius = (ikc * &model.a)
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0, "spectral radius {radius}");
        // Posterior variance of each measured output is below its measurement variance.
        let noise = QuadrotorNoise::default();
        for (k, &s) in quad::OUTPUT_STATES.iter().enumerate() {
            let v = design.posterior_covariance[(s, s)];
            assert!(v < noise.measurement_std[k].powi(2), "output {k}: {v}");
        }
    }

    #[test]
    fn scalar_design_matches_closed_form() {
        // Random walk a = 1, c = 1: P = (q + sqrt(q² + 4 q r))/2.
        let (q, r) = (0.3, 2.0);
        let d = design_steady_state(
            &DMatrix::from_element(1, 1, 1.0),
            &DMatrix::from_element(1, 1, 1.0),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
            RiccatiSettings::default(),
        )
        .unwrap();
        let exact = 0.5 * (q + (q * q + 4.0 * q * r).sqrt());
        // Stopping rule 1e-13 relative change on a contraction of rate ≈ 0.7: error ≲ 3e-13.
        assert!((d.prior_covariance[(0, 0)] - exact).abs() <= 1e-12 * exact);
        assert!((d.gain[(0, 0)] - exact / (exact + r)).abs() <= 1e-12);
    }

    #[test]
    fn malformed_inputs_and_undetectable_models_are_errors() {
        let one = DMatrix::from_element(1, 1, 1.0);
        let bad_r = DMatrix::from_element(2, 2, 1.0);
        assert!(matches!(
            design_steady_state(&one, &one, &one, &bad_r, RiccatiSettings::default()),
            Err(KalmanDesignError::Dimension(_))
        ));
        let neg = DMatrix::from_element(1, 1, -1.0);
        assert_eq!(
            design_steady_state(&one, &one, &one, &neg, RiccatiSettings::default()).err(),
            Some(KalmanDesignError::InnovationNotPositiveDefinite)
        );
        // An unstable mode that is not measured: P grows without bound.
        let a = DMatrix::from_row_slice(2, 2, &[1.1, 0.0, 0.0, 0.5]);
        let c = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
        let q = DMatrix::identity(2, 2);
        let settings = RiccatiSettings {
            tolerance: 1e-13,
            max_iterations: 2_000,
        };
        assert!(matches!(
            design_steady_state(&a, &c, &q, &one, settings),
            Err(KalmanDesignError::NoConvergence { .. })
        ));
    }

    /// Linear model driven by the design's own noise: the filter's output error variance is well
    /// below the raw measurement noise and matches the design's posterior covariance.
    #[test]
    fn filter_beats_raw_measurements_on_a_noisy_linear_run() {
        let params = QuadrotorParams::default();
        let noise = QuadrotorNoise::default();
        let (model, design) = quadrotor_filter(&params, &noise).unwrap();
        let image = KalmanImage::<f64>::new(
            &model,
            &design,
            &params.hover_state(),
            &params.hover_input(),
        );
        let data = image.data().unwrap();
        let q = quadrotor_process_covariance(&noise, quad::SAMPLE_TIME_S);
        // Q is positive definite (each 2×2 block has determinant σ⁴ ts⁴/12 > 0).
        let q_half = q.clone().cholesky().unwrap().l();
        let mut rng = GaussianRng::new(2024);
        let hover = DVector::from_row_slice(&params.hover_state());
        let mut x = hover.clone();
        let mut estimate = params.hover_state();
        let mut work = vec![0.0; data.work_len()];
        let (steps, burn_in) = (20_000, 200);
        let mut raw = [0.0; NY];
        let mut filtered = [0.0; NY];
        let mut posterior = [0.0; NY];
        for k in 0..steps {
            // A small excitation so that u ≠ u_op is exercised.
            let t = k as f64 * quad::SAMPLE_TIME_S;
            let u = [
                params.hover_thrust() + 0.1 * (0.7 * t).sin(),
                0.01 * (1.3 * t).sin(),
                -0.01 * (0.9 * t).cos(),
                0.005 * (0.4 * t).sin(),
            ];
            let du =
                DVector::from_iterator(NU, u.iter().zip(params.hover_input()).map(|(a, b)| a - b));
            let w = &q_half * DVector::from_fn(NX, |_, _| rng.next_standard_normal());
            x = &hover + &model.a * (&x - &hover) + &model.b * du + w;
            let y: Vec<f64> = quad::OUTPUT_STATES
                .iter()
                .zip(noise.measurement_std)
                .map(|(&s, sd)| x[s] + sd * rng.next_standard_normal())
                .collect();
            assert_eq!(
                data.step(&mut estimate, &u, &y, &mut work),
                KalmanStatus::Updated
            );
            if k >= burn_in {
                for (i, &s) in quad::OUTPUT_STATES.iter().enumerate() {
                    raw[i] += (y[i] - x[s]).powi(2);
                    filtered[i] += (estimate[s] - x[s]).powi(2);
                }
            }
        }
        let n = (steps - burn_in) as f64;
        for (i, &s) in quad::OUTPUT_STATES.iter().enumerate() {
            raw[i] /= n;
            filtered[i] /= n;
            posterior[i] = design.posterior_covariance[(s, s)];
            // The design's promise, checked empirically: P⁺/R is 0.52 for positions and 0.78 for
            // angles; with ≈5 % sampling error on both variances, 0.9 cannot fail by chance.
            assert!(
                filtered[i] < 0.9 * raw[i],
                "output {i}: {} vs {}",
                filtered[i],
                raw[i]
            );
            // And equal to P⁺ within sampling error: 19 800 correlated samples, effective
            // count ≳ 1000, relative standard error ≲ 5 %; allow 20 %.
            assert!(
                (filtered[i] / posterior[i] - 1.0).abs() < 0.2,
                "output {i}: empirical {} vs P⁺ {}",
                filtered[i],
                posterior[i]
            );
        }
    }

    /// The nonlinear quadrotor (Dormand–Prince) measured with seeded noise: the f32 filter on
    /// the hover linearisation still estimates the outputs better than the raw measurements.
    #[test]
    fn f32_filter_on_the_nonlinear_plant() {
        let params = QuadrotorParams::default();
        let noise = QuadrotorNoise::default();
        let image = KalmanImage::<f32>::quadrotor(&params, &noise).unwrap();
        let data = image.data().unwrap();
        let spec = Disturbances {
            output_noise: Some(NoiseSpec {
                std_dev: noise.measurement_std.to_vec(),
                seed: 11,
            }),
            ..Default::default()
        };
        let mut plant = crate::sim::Disturbed::new(QuadrotorPlant::new(params), spec).unwrap();
        // Attitude oscillations θ = 0.05 sin t, φ = 0.04 sin 0.8t, ψ = 0.2 + 0.1 sin 0.5t (set by
        // their initial rates and the torques I·θ̈), so the tilt couples into x and y, with an
        // oscillating thrust; the tilt keeps sin θ − θ below 2e-5 rad.
        let attitude = [
            (quad::THETA, 0.05, 1.0, params.iyy),
            (quad::PHI, 0.04, 0.8, params.ixx),
        ];
        let yaw = (0.1, 0.5, params.izz);
        let mut start = params.hover_state();
        start[quad::X] = 0.1;
        start[quad::Y] = -0.2;
        start[quad::Z] = 1.2;
        start[quad::PSI] = 0.2;
        for &(idx, amp, omega, _) in &attitude {
            start[idx + 1] = amp * omega;
        }
        start[quad::PSI_RATE] = yaw.0 * yaw.1;
        plant.set_state(&start).unwrap();
        let mut estimate: Vec<f32> = start.iter().map(|&v| v as f32).collect();
        let mut work = vec![0.0f32; data.work_len()];
        let mut y = [0.0; NY];
        let (mut raw, mut filtered) = (0.0, 0.0);
        let steps = 400;
        for k in 0..steps {
            // Torques sampled at the middle of the sample to follow the sinusoids under ZOH.
            let t = (k as f64 + 0.5) * quad::SAMPLE_TIME_S;
            let torque = |(_, amp, omega, inertia): (usize, f64, f64, f64)| {
                -inertia * amp * omega * omega * (omega * t).sin()
            };
            let u = [
                params.hover_thrust() + 0.2 * (0.5 * t).sin(),
                torque(attitude[0]),
                torque(attitude[1]),
                -yaw.2 * yaw.0 * yaw.1 * yaw.1 * (yaw.1 * t).sin(),
            ];
            plant.step(&u, quad::SAMPLE_TIME_S).unwrap();
            plant.measure(&mut y).unwrap();
            let u32: Vec<f32> = u.iter().map(|&v| v as f32).collect();
            let y32: Vec<f32> = y.iter().map(|&v| v as f32).collect();
            assert_eq!(
                data.step(&mut estimate, &u32, &y32, &mut work),
                KalmanStatus::Updated
            );
            if k >= 40 {
                for (i, &s) in quad::OUTPUT_STATES.iter().enumerate() {
                    let truth = plant.state()[s];
                    raw += ((y[i] - truth) / noise.measurement_std[i]).powi(2);
                    filtered += ((estimate[s] as f64 - truth) / noise.measurement_std[i]).powi(2);
                }
            }
        }
        // Normalised by each channel's σ. For its own noise model the design predicts a ratio
        // of 0.65 (mean P⁺/R over the outputs); this plant has no random process noise, and the
        // run measures 0.56. 0.8 leaves room for seed-to-seed variation over 360 samples.
        assert!(filtered < 0.8 * raw, "filtered {filtered} vs raw {raw}");
    }
}
