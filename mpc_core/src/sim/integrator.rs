//! Adaptive Dormand–Prince 5(4) integrator (Dormand & Prince 1980; Hairer, Nørsett & Wanner,
//! *Solving ODEs I*, §II.4–5) with per-component error control.
//!
//! The local error estimate is the difference of the embedded 5th- and 4th-order solutions; a
//! step is accepted when `‖err‖ ≤ 1` in the RMS norm scaled by `atol + rtol·max(|y0ᵢ|, |y1ᵢ|)`.
//! The solution is propagated with the 5th-order weights (local extrapolation), and the last stage
//! is reused as the first of the next step (FSAL). The final step is shortened to land exactly on
//! the end time, so one call integrates one sample with a zero-order-hold input held inside `rhs`.

/// Nodes c of the Dormand–Prince tableau.
const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];

/// Lower-triangular coefficients a of the tableau, row i = stage i + 1.
const A: [[f64; 6]; 6] = [
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];

/// Error weights e = b₅ − b₄ (7 stages, FSAL stage last).
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Settings of [`Dopri5`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dopri5Settings {
    /// Relative tolerance of the local error (per component).
    pub rtol: f64,
    /// Absolute tolerance of the local error (per component, in the state's units).
    pub atol: f64,
    /// Largest step, in the time unit of the ODE (`f64::INFINITY` for none).
    pub max_step: f64,
    /// Largest number of attempted steps per [`Dopri5::integrate`] call.
    pub max_steps: usize,
}

impl Default for Dopri5Settings {
    /// `rtol = 1e-11`, `atol = 1e-13`: tight enough that one quadrotor sample matches a
    /// high-accuracy reference to ≤ 1e-9 relative (see the tests); at most 100 000 steps.
    fn default() -> Self {
        Self {
            rtol: 1e-11,
            atol: 1e-13,
            max_step: f64::INFINITY,
            max_steps: 100_000,
        }
    }
}

/// Why an integration stopped early. The state is left at the last accepted step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntegrationError {
    /// Settings or arguments are unusable; the text says which.
    InvalidArgument(&'static str),
    /// [`Dopri5Settings::max_steps`] attempts did not reach the end time.
    MaxStepsExceeded,
    /// The step size fell below the resolution of the time variable.
    StepSizeUnderflow,
    /// The right-hand side returned NaN or ±∞.
    NonFiniteDerivative,
}

impl core::fmt::Display for IntegrationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::InvalidArgument(what) => write!(f, "invalid integrator argument: {what}"),
            Self::MaxStepsExceeded => write!(f, "integrator: maximum number of steps exceeded"),
            Self::StepSizeUnderflow => write!(f, "integrator: step size underflow"),
            Self::NonFiniteDerivative => write!(f, "integrator: non-finite derivative"),
        }
    }
}

impl std::error::Error for IntegrationError {}

/// Counters of one [`Dopri5::integrate`] call.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IntegrationStats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Size of the last accepted step.
    pub last_step: f64,
}

/// Dormand–Prince 5(4) integrator with its stage buffers.
///
/// # Memory
/// 10 vectors of the state dimension, allocated on the first call and reused.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    /// The settings used by every call.
    pub settings: Dopri5Settings,
    k: [Vec<f64>; 7],
    stage: Vec<f64>,
    next: Vec<f64>,
    error: Vec<f64>,
    /// Step size proposed for the next call (continuation), 0 if none.
    proposed_step: f64,
}

impl Dopri5 {
    /// An integrator with the given settings.
    pub fn new(settings: Dopri5Settings) -> Self {
        Self {
            settings,
            k: Default::default(),
            stage: Vec::new(),
            next: Vec::new(),
            error: Vec::new(),
            proposed_step: 0.0,
        }
    }

    fn resize(&mut self, n: usize) {
        for k in &mut self.k {
            k.resize(n, 0.0);
        }
        self.stage.resize(n, 0.0);
        self.next.resize(n, 0.0);
        self.error.resize(n, 0.0);
    }

    /// Integrates `ẏ = rhs(t, y)` from `t0` to `t1 > t0`, overwriting `y` with `y(t1)`.
    ///
    /// `rhs(t, y, dy)` writes the derivative into `dy`. The first step size comes from the
    /// previous call when the dimension is unchanged (a simulator calls this once per sample),
    /// otherwise from the derivative's scale (Hairer–Wanner's starting-step heuristic).
    ///
    /// # Errors
    /// See [`IntegrationError`]; on error `y` holds the state at the last accepted step.
    pub fn integrate<F>(
        &mut self,
        mut rhs: F,
        t0: f64,
        t1: f64,
        y: &mut [f64],
    ) -> Result<IntegrationStats, IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
    {
        let s = self.settings;
        let tolerances_ok = s.rtol >= 0.0 && s.atol >= 0.0 && s.rtol + s.atol > 0.0;
        if !tolerances_ok {
            return Err(IntegrationError::InvalidArgument(
                "tolerances must be ≥ 0, not both 0",
            ));
        }
        if s.max_step.is_nan() || s.max_step <= 0.0 {
            return Err(IntegrationError::InvalidArgument("max_step must be > 0"));
        }
        let times_ok = t0.is_finite() && t1.is_finite() && t1 >= t0;
        if !times_ok {
            return Err(IntegrationError::InvalidArgument("need finite t0 ≤ t1"));
        }
        if !y.iter().all(|v| v.is_finite()) {
            return Err(IntegrationError::InvalidArgument(
                "initial state is not finite",
            ));
        }
        let n = y.len();
        let mut stats = IntegrationStats::default();
        if t1 == t0 || n == 0 {
            return Ok(stats);
        }
        if self.k[0].len() != n {
            self.proposed_step = 0.0;
        }
        self.resize(n);

        rhs(t0, y, &mut self.k[0]);
        stats.rhs_evaluations += 1;
        if !self.k[0].iter().all(|v| v.is_finite()) {
            return Err(IntegrationError::NonFiniteDerivative);
        }
        let mut h = if self.proposed_step > 0.0 {
            self.proposed_step
        } else {
            self.initial_step(&mut rhs, t0, y, t1 - t0, &mut stats)?
        };
        let mut t = t0;
        let mut attempts = 0;
        while t < t1 {
            attempts += 1;
            if attempts > s.max_steps {
                return Err(IntegrationError::MaxStepsExceeded);
            }
            h = h.min(s.max_step);
            let remaining = t1 - t;
            // Avoid a sliver of a last step: stretch to the end when within 1 % of it.
            let last = h >= remaining * 0.99;
            let step = if last { remaining } else { h };
            if step <= 16.0 * f64::EPSILON * t.abs().max(t1.abs()) && !last {
                return Err(IntegrationError::StepSizeUnderflow);
            }
            self.attempt(&mut rhs, t, step, y);
            stats.rhs_evaluations += 6;
            let err = self.error_norm(y);
            if !err.is_finite() {
                // Treat a non-finite trial as a failed step; if shrinking does not help, give up.
                h = step * 0.2;
                stats.rejected += 1;
                if h <= 16.0 * f64::EPSILON * t.abs().max(t1.abs()) {
                    return Err(IntegrationError::NonFiniteDerivative);
                }
                continue;
            }
            // Classic controller: safety 0.9, exponent 1/5 (error of order 5 in h), factor in
            // [0.2, 5] so one bad estimate cannot collapse or explode the step.
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 {
                t = if last { t1 } else { t + step };
                y.copy_from_slice(&self.next);
                self.k.swap(0, 6);
                stats.accepted += 1;
                stats.last_step = step;
                // A step shortened to hit t1 says little about the natural step: keep the larger.
                h = if last {
                    (step * factor).max(h)
                } else {
                    step * factor
                };
            } else {
                stats.rejected += 1;
                h = step * factor.min(1.0);
            }
        }
        self.proposed_step = h;
        Ok(stats)
    }

    /// One trial step from (t, y) of size h: fills `next` with the 5th-order solution, `k[6]`
    /// with its derivative and `error` with the embedded error estimate.
    fn attempt<F>(&mut self, rhs: &mut F, t: f64, h: f64, y: &[f64])
    where
        F: FnMut(f64, &[f64], &mut [f64]),
    {
        for stage in 1..7 {
            let row = &A[stage - 1];
            for (i, (out, &yi)) in self.stage.iter_mut().zip(y).enumerate() {
                let mut acc = 0.0;
                for (j, &a) in row.iter().enumerate().take(stage) {
                    acc += a * self.k[j][i];
                }
                *out = yi + h * acc;
            }
            rhs(t + C[stage] * h, &self.stage, &mut self.k[stage]);
        }
        // The last stage is evaluated at the 5th-order solution itself (FSAL): keep it.
        self.next.copy_from_slice(&self.stage);
        for (i, out) in self.error.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (j, &e) in E.iter().enumerate() {
                acc += e * self.k[j][i];
            }
            *out = h * acc;
        }
    }

    fn error_norm(&self, y: &[f64]) -> f64 {
        let s = self.settings;
        let mut sum = 0.0;
        for ((&y0, &y1), &e) in y.iter().zip(&self.next).zip(&self.error) {
            let r = e / (s.atol + s.rtol * y0.abs().max(y1.abs()));
            sum += r * r;
        }
        (sum / y.len() as f64).sqrt()
    }

    /// Starting step (Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.4): a first guess from the
    /// ratio of state to derivative scale, refined by one Euler probe of the second derivative.
    fn initial_step<F>(
        &mut self,
        rhs: &mut F,
        t0: f64,
        y: &[f64],
        span: f64,
        stats: &mut IntegrationStats,
    ) -> Result<f64, IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
    {
        let s = self.settings;
        let n = y.len() as f64;
        let scale = |v: f64| s.atol + s.rtol * v.abs();
        let d0 = (y.iter().map(|&v| (v / scale(v)).powi(2)).sum::<f64>() / n).sqrt();
        let d1 = (y
            .iter()
            .zip(&self.k[0])
            .map(|(&v, &f)| (f / scale(v)).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        }
        .min(span);
        for ((out, &yi), &fi) in self.stage.iter_mut().zip(y).zip(&self.k[0]) {
            *out = yi + h0 * fi;
        }
        let mut probe = std::mem::take(&mut self.next);
        rhs(t0 + h0, &self.stage, &mut probe);
        stats.rhs_evaluations += 1;
        if !probe.iter().all(|v| v.is_finite()) {
            self.next = probe;
            return Err(IntegrationError::NonFiniteDerivative);
        }
        let d2 = (y
            .iter()
            .zip(probe.iter().zip(&self.k[0]))
            .map(|(&v, (&f1, &f0))| ((f1 - f0) / scale(v)).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
            / h0;
        self.next = probe;
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(0.2)
        };
        Ok((100.0 * h0).min(h1).min(span))
    }
}

impl Default for Dopri5 {
    fn default() -> Self {
        Self::new(Dopri5Settings::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::quadrotor::{self, NU, NX};
    use crate::plant::{PhParams, QuadrotorParams};

    /// Acceptance bound: one sample within 1e-9 relative of the reference.
    const SAMPLE_REL_TOL: f64 = 1e-9;

    /// Largest componentwise error relative to max(|reference|, floor): the floor keeps
    /// components that are (near) zero from demanding an absolute accuracy below rounding.
    fn rel_error(got: &[f64], reference: &[f64], floor: f64) -> f64 {
        got.iter()
            .zip(reference)
            .map(|(g, r)| (g - r).abs() / r.abs().max(floor))
            .fold(0.0, f64::max)
    }

    fn quadrotor_rhs(
        p: QuadrotorParams,
        u: [f64; NU],
    ) -> impl FnMut(f64, &[f64], &mut [f64]) + Clone {
        move |_t, y, dy| {
            let x: [f64; NX] = core::array::from_fn(|i| y[i]);
            dy.copy_from_slice(&p.rhs(&x, &u));
        }
    }

    /// Classic RK4 with a fixed step: an independent reference for smooth right-hand sides.
    fn rk4<F: FnMut(f64, &[f64], &mut [f64])>(mut f: F, t1: f64, y: &mut [f64], n: usize) {
        let h = t1 / n as f64;
        let m = y.len();
        let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; m],
        );
        for s in 0..n {
            let t = s as f64 * h;
            f(t, y, &mut k1);
            for i in 0..m {
                tmp[i] = y[i] + 0.5 * h * k1[i];
            }
            f(t + 0.5 * h, &tmp, &mut k2);
            for i in 0..m {
                tmp[i] = y[i] + 0.5 * h * k2[i];
            }
            f(t + 0.5 * h, &tmp, &mut k3);
            for i in 0..m {
                tmp[i] = y[i] + h * k3[i];
            }
            f(t + h, &tmp, &mut k4);
            for i in 0..m {
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }

    #[test]
    fn ph_sample_matches_exact_solution() {
        let p = PhParams::default();
        let mut dp = Dopri5::default();
        for (x0, qb) in [
            ([1.2e-3, 0.0, 0.0], 0.5),
            (p.steady_state(0.1).unwrap(), 0.3),
            (p.steady_state(0.5).unwrap(), 0.0),
            ([1e-4, 1.9e-3, 2.4e-3], 0.267),
        ] {
            let mut x = x0;
            dp.integrate(
                |_t, y, dy| {
                    let s = [y[0], y[1], y[2]];
                    dy.copy_from_slice(&p.rhs(&s, qb));
                },
                0.0,
                p.sample_time_min(),
                &mut x,
            )
            .unwrap();
            let exact = p.exact_solution_min(&x0, qb, p.sample_time_min()).unwrap();
            // Floor 1e-6 mol/L: concentrations are O(1e-3); a component starting at 0 is still
            // judged relative to a scale far below the data.
            let err = rel_error(&x, &exact, 1e-6);
            assert!(err <= SAMPLE_REL_TOL, "qB={qb}: rel error {err:e}");
        }
    }

    #[test]
    fn quadrotor_vertical_motion_matches_closed_form() {
        // Level attitude, thrust u1: ż' = (u1 − m g − β ż)/m, so ż relaxes exponentially to
        // v∞ = (u1 − m g)/β with time constant m/β.
        let p = QuadrotorParams::default();
        let mut dp = Dopri5::default();
        for (u1, z0, vz0) in [
            (1.3 * p.hover_thrust(), 1.0, 0.7),
            (0.5 * p.hover_thrust(), 2.0, -1.2),
            (0.0, 1.0, 0.0),
        ] {
            let u = [u1, 0.0, 0.0, 0.0];
            let mut x = [0.0; NX];
            x[quadrotor::Z] = z0;
            x[quadrotor::Z_RATE] = vz0;
            let t = quadrotor::SAMPLE_TIME_S;
            dp.integrate(quadrotor_rhs(p, u), 0.0, t, &mut x).unwrap();
            let v_inf = (u1 - p.hover_thrust()) / p.drag;
            let tau = p.mass / p.drag;
            let decay = (-t / tau).exp();
            let vz = v_inf + (vz0 - v_inf) * decay;
            let z = z0 + v_inf * t + (vz0 - v_inf) * tau * (1.0 - decay);
            let err = rel_error(&[x[quadrotor::Z], x[quadrotor::Z_RATE]], &[z, vz], 1e-3);
            assert!(err <= SAMPLE_REL_TOL, "u1={u1}: rel error {err:e}");
            assert!(x
                .iter()
                .enumerate()
                .all(|(i, &v)| i == quadrotor::Z || i == quadrotor::Z_RATE || v == 0.0));
        }
    }

    #[test]
    fn quadrotor_pure_yaw_matches_closed_form() {
        let p = QuadrotorParams::default();
        let mut x = p.hover_state();
        x[quadrotor::PSI] = 0.2;
        x[quadrotor::PSI_RATE] = -0.5;
        let u = [p.hover_thrust(), 0.0, 0.0, p.input_upper()[3]];
        let t = quadrotor::SAMPLE_TIME_S;
        Dopri5::default()
            .integrate(quadrotor_rhs(p, u), 0.0, t, &mut x)
            .unwrap();
        let alpha = u[3] / p.izz;
        let psi = 0.2 - 0.5 * t + 0.5 * alpha * t * t;
        let rate = -0.5 + alpha * t;
        let err = rel_error(
            &[x[quadrotor::PSI], x[quadrotor::PSI_RATE]],
            &[psi, rate],
            1e-3,
        );
        assert!(err <= SAMPLE_REL_TOL, "rel error {err:e}");
    }

    #[test]
    fn quadrotor_general_sample_matches_fine_rk4() {
        let p = QuadrotorParams::default();
        let mut x0 = [0.0; NX];
        // The method §3.1 scenario's start with non-zero rates and an off-hover input.
        x0[quadrotor::X] = 0.1;
        x0[quadrotor::Y] = -0.2;
        x0[quadrotor::Z] = 1.2;
        x0[quadrotor::THETA] = 0.1;
        x0[quadrotor::PHI] = -0.1;
        x0[quadrotor::PSI] = 0.2;
        x0[quadrotor::X_RATE] = 0.3;
        x0[quadrotor::THETA_RATE] = 2.0;
        x0[quadrotor::PHI_RATE] = -3.0;
        let u = [5.5, 0.12, -0.1, 0.03];
        let t = quadrotor::SAMPLE_TIME_S;
        let mut x = x0;
        let stats = Dopri5::default()
            .integrate(quadrotor_rhs(p, u), 0.0, t, &mut x)
            .unwrap();
        // RK4 with h = 2.5e-6 s: truncation ~ h⁴ |f⁽⁵⁾| t ≪ 1e-15; rounding over 20 000 steps
        // ≲ 1e-12 relative. So the reference is good to ~1e-12, three digits below the bound.
        let mut reference = x0;
        rk4(quadrotor_rhs(p, u), t, &mut reference, 20_000);
        let err = rel_error(&x, &reference, 1e-3);
        assert!(err <= SAMPLE_REL_TOL, "rel error {err:e}, {stats:?}");
        // Over a longer horizon with large angles the tolerance still holds (step control).
        let mut x = x0;
        x[quadrotor::THETA] = 1.2;
        let mut reference = x;
        Dopri5::default()
            .integrate(quadrotor_rhs(p, u), 0.0, 1.0, &mut x)
            .unwrap();
        rk4(quadrotor_rhs(p, u), 1.0, &mut reference, 100_000);
        let err = rel_error(&x, &reference, 1e-3);
        assert!(err <= SAMPLE_REL_TOL, "1 s: rel error {err:e}");
    }

    #[test]
    fn arguments_are_validated() {
        let mut dp = Dopri5::default();
        let f = |_t: f64, _y: &[f64], dy: &mut [f64]| dy[0] = 1.0;
        let mut y = [0.0];
        assert!(matches!(
            dp.integrate(f, 1.0, 0.0, &mut y),
            Err(IntegrationError::InvalidArgument(_))
        ));
        let mut nan = [f64::NAN];
        assert!(dp.integrate(f, 0.0, 1.0, &mut nan).is_err());
        let blow_up = |_t: f64, _y: &[f64], dy: &mut [f64]| dy[0] = f64::NAN;
        assert_eq!(
            dp.integrate(blow_up, 0.0, 1.0, &mut y),
            Err(IntegrationError::NonFiniteDerivative)
        );
        assert_eq!(dp.integrate(f, 0.0, 0.0, &mut y).map(|s| s.accepted), Ok(0));
        dp.integrate(f, 0.0, 2.0, &mut y).unwrap();
        // ẏ = 1 is integrated exactly by any Runge–Kutta scheme.
        assert!((y[0] - 2.0).abs() < 1e-14);
    }
}
