//! Simulation of the plants over one sample (feature `std`): the [`Plant`] trait that the
//! simulator node and the offline closed loop drive, its implementations (the two nonlinear
//! plants and a user's [`LinearPlant`]), and optional disturbances ([`Disturbed`]).
//!
//! Inputs are held constant over a sample (zero-order hold). The quadrotor is integrated with
//! the adaptive Dormand–Prince 5(4) scheme of [`integrator`]; the pH reactor uses the exact
//! solution of its ODE for a held base flow ([`crate::plant::PhParams::exact_solution_min`]); a
//! linear plant steps by its discrete model (for a continuous one, the design's ZOH
//! discretisation at the sample time, exact under a held input).
//! Durations passed to [`Plant::step`] are in **seconds** for every plant.
//!
//! Input handling, the same for every plant (a linear plant's bounds are its configuration's
//! input box, the actuator's range):
//! - a non-finite input component (NaN, ±∞) is replaced by the last applied value of that
//!   component and reported in [`StepInfo::non_finite_input`];
//! - the input is saturated to the plant's physical bounds (rotor forces within `[0, m g/2]`
//!   for the quadrotor, method §3.1; `0 ≤ qB ≤ 0.5` L/min for the pump, method §3.2) and this is
//!   reported in [`StepInfo::saturated`].

pub mod closed_loop;
pub mod disturbance;
pub mod integrator;

pub use disturbance::{Disturbances, GaussianRng, NoiseSpec, SplitMix64, StepDisturbance};
pub use integrator::{Dopri5, Dopri5Settings, IntegrationError, IntegrationStats};

use crate::design::config::ConfigError;
use crate::design::{ControllerConfig, DiscreteModel};
use crate::plant::{ph, quadrotor, PhParams, QuadrotorParams};
use disturbance::NoiseSource;
use nalgebra::DVector;

/// Why a simulation call failed. The plant is left unchanged by a failed call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimError {
    /// A slice has the wrong length.
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// The time step is not finite and positive.
    InvalidTimeStep,
    /// A state given to [`Plant::set_state`] is not finite.
    NonFiniteState,
    /// The integrator failed.
    Integration(IntegrationError),
}

impl core::fmt::Display for SimError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::DimensionMismatch {
                what,
                expected,
                got,
            } => write!(f, "{what}: expected length {expected}, got {got}"),
            Self::InvalidTimeStep => write!(f, "time step must be finite and > 0"),
            Self::NonFiniteState => write!(f, "state is not finite"),
            Self::Integration(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {}

/// What happened during one [`Plant::step`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    /// Some input component was non-finite and its previous value was held.
    pub non_finite_input: bool,
    /// Some input component was clamped to the plant's bounds.
    pub saturated: bool,
    /// Integrator counters (all zero for a plant with an exact solution).
    pub integration: IntegrationStats,
}

/// A simulated plant advanced one sample at a time with a zero-order-hold input.
pub trait Plant {
    /// Number of states.
    fn state_dim(&self) -> usize;
    /// Number of inputs.
    fn input_dim(&self) -> usize;
    /// Number of outputs.
    fn output_dim(&self) -> usize;
    /// Simulated time, s.
    fn time_s(&self) -> f64;
    /// Current state (the plant's own units, documented in [`crate::plant`]).
    fn state(&self) -> &[f64];
    /// Input applied over the last step (after hold of non-finite values and saturation).
    fn applied_input(&self) -> &[f64];
    /// Replaces the state (time is kept).
    ///
    /// # Errors
    /// [`SimError::DimensionMismatch`] or [`SimError::NonFiniteState`].
    fn set_state(&mut self, x: &[f64]) -> Result<(), SimError>;
    /// Holds `u` for `dt_seconds` and advances state and time.
    ///
    /// # Errors
    /// Wrong `u` length, a non-positive or non-finite `dt_seconds`, or an integrator failure;
    /// the plant is then unchanged.
    fn step(&mut self, u: &[f64], dt_seconds: f64) -> Result<StepInfo, SimError>;
    /// Noise-free output y = h(x) into `y`.
    ///
    /// # Errors
    /// [`SimError::DimensionMismatch`] if `y` has the wrong length.
    fn output(&self, y: &mut [f64]) -> Result<(), SimError>;
    /// Measured output: the noise-free output here; [`Disturbed`] adds steps and noise.
    ///
    /// # Errors
    /// As [`Plant::output`].
    fn measure(&mut self, y: &mut [f64]) -> Result<(), SimError> {
        self.output(y)
    }
    /// Measured full state: the true state here; [`Disturbed`] adds state noise.
    ///
    /// # Errors
    /// [`SimError::DimensionMismatch`] if `x` has the wrong length.
    fn measure_state(&mut self, x: &mut [f64]) -> Result<(), SimError> {
        check_len("state", self.state_dim(), x.len())?;
        x.copy_from_slice(self.state());
        Ok(())
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), SimError> {
    if expected == got {
        Ok(())
    } else {
        Err(SimError::DimensionMismatch {
            what,
            expected,
            got,
        })
    }
}

fn check_dt(dt: f64) -> Result<(), SimError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(SimError::InvalidTimeStep)
    }
}

/// Holds non-finite components at their previous value and clamps into `[lo, hi]`; returns
/// `(non_finite, saturated)`.
fn condition_input(u: &mut [f64], previous: &[f64], lo: &[f64], hi: &[f64]) -> (bool, bool) {
    let (mut non_finite, mut saturated) = (false, false);
    for i in 0..u.len() {
        if !u[i].is_finite() {
            u[i] = previous[i];
            non_finite = true;
        }
        if u[i] < lo[i] {
            u[i] = lo[i];
            saturated = true;
        } else if u[i] > hi[i] {
            u[i] = hi[i];
            saturated = true;
        }
    }
    (non_finite, saturated)
}

/// The nonlinear quadrotor of method §3.1 integrated by Dormand–Prince 5(4).
#[derive(Debug, Clone)]
pub struct QuadrotorPlant {
    /// Physical parameters.
    pub params: QuadrotorParams,
    state: [f64; quadrotor::NX],
    input: [f64; quadrotor::NU],
    time_s: f64,
    integrator: Dopri5,
}

impl QuadrotorPlant {
    /// At hover (eq 26) with the hover input applied (eq 27), time 0, default integrator.
    pub fn new(params: QuadrotorParams) -> Self {
        Self::with_integrator(params, Dopri5Settings::default())
    }

    /// As [`Self::new`] with explicit integrator settings.
    pub fn with_integrator(params: QuadrotorParams, settings: Dopri5Settings) -> Self {
        Self {
            state: params.hover_state(),
            input: params.hover_input(),
            params,
            time_s: 0.0,
            integrator: Dopri5::new(settings),
        }
    }
}

impl Plant for QuadrotorPlant {
    fn state_dim(&self) -> usize {
        quadrotor::NX
    }
    fn input_dim(&self) -> usize {
        quadrotor::NU
    }
    fn output_dim(&self) -> usize {
        quadrotor::NY
    }
    fn time_s(&self) -> f64 {
        self.time_s
    }
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn applied_input(&self) -> &[f64] {
        &self.input
    }
    fn set_state(&mut self, x: &[f64]) -> Result<(), SimError> {
        check_len("state", quadrotor::NX, x.len())?;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFiniteState);
        }
        self.state.copy_from_slice(x);
        Ok(())
    }
    fn step(&mut self, u: &[f64], dt_seconds: f64) -> Result<StepInfo, SimError> {
        check_len("input", quadrotor::NU, u.len())?;
        check_dt(dt_seconds)?;
        let mut held = [0.0; quadrotor::NU];
        held.copy_from_slice(u);
        let (non_finite_input, saturated) = condition_input(
            &mut held,
            &self.input,
            &self.params.input_lower(),
            &self.params.input_upper(),
        );
        let params = self.params;
        let mut x = self.state;
        let rhs = |_t: f64, y: &[f64], dy: &mut [f64]| {
            let state: [f64; quadrotor::NX] = core::array::from_fn(|i| y[i]);
            dy.copy_from_slice(&params.rhs(&state, &held));
        };
        let integration = self
            .integrator
            .integrate(rhs, 0.0, dt_seconds, &mut x)
            .map_err(SimError::Integration)?;
        self.state = x;
        self.input = held;
        self.time_s += dt_seconds;
        Ok(StepInfo {
            non_finite_input,
            saturated,
            integration,
        })
    }
    fn output(&self, y: &mut [f64]) -> Result<(), SimError> {
        check_len("output", quadrotor::NY, y.len())?;
        y.copy_from_slice(&QuadrotorParams::output(&self.state));
        Ok(())
    }
}

/// The pH CSTR of method §3.2, advanced by the exact solution for a held base flow.
///
/// State in mol/L, input qB in L/min, output pH; [`Plant::step`] takes seconds and converts to
/// the ODE's minutes.
#[derive(Debug, Clone)]
pub struct PhPlant {
    /// Process parameters.
    pub params: PhParams,
    state: [f64; ph::NX],
    input: [f64; 1],
    time_s: f64,
}

impl PhPlant {
    /// At the steady state of the base flow `qb` (clamped to the pump's range; NaN → minimum),
    /// which is also the applied input; time 0.
    pub fn at_steady_state(params: PhParams, qb: f64) -> Self {
        let qb = if qb.is_finite() {
            params.clamp_base_flow(qb)
        } else {
            params.base_flow_min
        };
        // qA + qB > 0 for any qB in the pump range, so the closed form exists; fall back to
        // pure acid feed for a misconfigured (non-positive) acid flow.
        let state = params
            .steady_state(qb)
            .unwrap_or([params.acid_inlet, 0.0, 0.0]);
        Self {
            params,
            state,
            input: [qb],
            time_s: 0.0,
        }
    }
}

impl Plant for PhPlant {
    fn state_dim(&self) -> usize {
        ph::NX
    }
    fn input_dim(&self) -> usize {
        1
    }
    fn output_dim(&self) -> usize {
        1
    }
    fn time_s(&self) -> f64 {
        self.time_s
    }
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn applied_input(&self) -> &[f64] {
        &self.input
    }
    fn set_state(&mut self, x: &[f64]) -> Result<(), SimError> {
        check_len("state", ph::NX, x.len())?;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFiniteState);
        }
        self.state.copy_from_slice(x);
        Ok(())
    }
    fn step(&mut self, u: &[f64], dt_seconds: f64) -> Result<StepInfo, SimError> {
        check_len("input", 1, u.len())?;
        check_dt(dt_seconds)?;
        let mut held = [u[0]];
        let (non_finite_input, saturated) = condition_input(
            &mut held,
            &self.input,
            &[self.params.base_flow_min],
            &[self.params.base_flow_max],
        );
        let t_min = ph::minutes_from_seconds(dt_seconds);
        let next = self
            .params
            .exact_solution_min(&self.state, held[0], t_min)
            .ok_or(SimError::Integration(IntegrationError::InvalidArgument(
                "pH: qA + qB must be > 0",
            )))?;
        self.state = next;
        self.input = held;
        self.time_s += dt_seconds;
        Ok(StepInfo {
            non_finite_input,
            saturated,
            integration: IntegrationStats::default(),
        })
    }
    fn output(&self, y: &mut [f64]) -> Result<(), SimError> {
        check_len("output", 1, y.len())?;
        // The solve succeeds for every finite state, and the state is always finite.
        y[0] = self.params.ph(&self.state).unwrap_or(f64::NAN);
        Ok(())
    }
}

/// A linear plant x(k+1) = A x(k) + B u(k), y(k) = C x(k), advanced one sample by its discrete
/// model: the `model:` block of a controller configuration, discretised (when continuous) by
/// the same zero-order hold at the same sample time as the controller's design
/// ([`ControllerConfig::design`]), so a held input is integrated exactly. The input is
/// saturated to the configuration's input box (the actuator's range; unbounded where the
/// configuration gives none).
#[derive(Debug, Clone)]
pub struct LinearPlant {
    model: DiscreteModel,
    sample_time_s: f64,
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    state: Vec<f64>,
    input: Vec<f64>,
    time_s: f64,
}

impl LinearPlant {
    /// The plant of `model` (discrete, at `sample_time_s`) with input box `[u_min, u_max]`, at
    /// rest: zero state, zero input (clamped into the box), time 0.
    ///
    /// # Errors
    /// [`SimError::DimensionMismatch`] for bounds of the wrong length,
    /// [`SimError::InvalidTimeStep`] for a non-positive sample time.
    pub fn new(
        model: DiscreteModel,
        sample_time_s: f64,
        u_min: Vec<f64>,
        u_max: Vec<f64>,
    ) -> Result<Self, SimError> {
        check_dt(sample_time_s)?;
        check_len("input lower bound", model.nu(), u_min.len())?;
        check_len("input upper bound", model.nu(), u_max.len())?;
        let input = u_min
            .iter()
            .zip(&u_max)
            .map(|(lo, hi)| 0.0_f64.clamp(*lo, *hi))
            .collect();
        Ok(Self {
            state: vec![0.0; model.nx()],
            input,
            sample_time_s,
            u_min,
            u_max,
            model,
            time_s: 0.0,
        })
    }

    /// The plant of a linear configuration: its model as the design discretises it, at its
    /// sample time, with its input box.
    ///
    /// # Errors
    /// The configuration does not design ([`ConfigError`] naming the field).
    pub fn from_config(config: &ControllerConfig) -> Result<Self, ConfigError> {
        let problem = config.design()?.problem;
        let u_min = problem.u_min.iter().copied().collect();
        let u_max = problem.u_max.iter().copied().collect();
        Self::new(problem.model, config.sample_time, u_min, u_max).map_err(|e| ConfigError {
            source: String::new(),
            field: "model".into(),
            message: e.to_string(),
        })
    }

    /// The discrete model.
    pub fn model(&self) -> &DiscreteModel {
        &self.model
    }

    /// The sample time its model is discretised at, s.
    pub fn sample_time_s(&self) -> f64 {
        self.sample_time_s
    }

    /// Replaces the applied input (the input held before the first step), clamped into the box.
    ///
    /// # Errors
    /// [`SimError::DimensionMismatch`] or [`SimError::NonFiniteState`] for a non-finite input.
    pub fn set_input(&mut self, u: &[f64]) -> Result<(), SimError> {
        check_len("input", self.model.nu(), u.len())?;
        if !u.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFiniteState);
        }
        for (i, v) in u.iter().enumerate() {
            self.input[i] = v.clamp(self.u_min[i], self.u_max[i]);
        }
        Ok(())
    }
}

impl Plant for LinearPlant {
    fn state_dim(&self) -> usize {
        self.model.nx()
    }
    fn input_dim(&self) -> usize {
        self.model.nu()
    }
    fn output_dim(&self) -> usize {
        self.model.ny()
    }
    fn time_s(&self) -> f64 {
        self.time_s
    }
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn applied_input(&self) -> &[f64] {
        &self.input
    }
    fn set_state(&mut self, x: &[f64]) -> Result<(), SimError> {
        check_len("state", self.model.nx(), x.len())?;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFiniteState);
        }
        self.state.copy_from_slice(x);
        Ok(())
    }
    /// One sample; `dt_seconds` must be the model's sample time (to 1e-9 relative): the
    /// discrete model holds for that period only.
    fn step(&mut self, u: &[f64], dt_seconds: f64) -> Result<StepInfo, SimError> {
        check_len("input", self.model.nu(), u.len())?;
        check_dt(dt_seconds)?;
        if (dt_seconds - self.sample_time_s).abs() > 1e-9 * self.sample_time_s {
            return Err(SimError::InvalidTimeStep);
        }
        let mut held = u.to_vec();
        let (non_finite_input, saturated) =
            condition_input(&mut held, &self.input, &self.u_min, &self.u_max);
        let x = DVector::from_column_slice(&self.state);
        let next = &self.model.a * x + &self.model.b * DVector::from_column_slice(&held);
        if !next.iter().all(|v| v.is_finite()) {
            return Err(SimError::Integration(IntegrationError::InvalidArgument(
                "linear plant: the state left the f64 range",
            )));
        }
        self.state.copy_from_slice(next.as_slice());
        self.input = held;
        self.time_s += dt_seconds;
        Ok(StepInfo {
            non_finite_input,
            saturated,
            integration: IntegrationStats::default(),
        })
    }
    fn output(&self, y: &mut [f64]) -> Result<(), SimError> {
        check_len("output", self.model.ny(), y.len())?;
        let out = &self.model.c * DVector::from_column_slice(&self.state);
        y.copy_from_slice(out.as_slice());
        Ok(())
    }
}

/// A plant with [`Disturbances`]: input step before the plant, output step and noise on
/// [`Plant::measure`], state noise on [`Plant::measure_state`]. [`Plant::output`] stays the
/// noise-free truth.
#[derive(Debug, Clone)]
pub struct Disturbed<P> {
    /// The undisturbed plant.
    pub plant: P,
    spec: Disturbances,
    output_noise: Option<NoiseSource>,
    state_noise: Option<NoiseSource>,
}

impl<P: Plant> Disturbed<P> {
    /// Wraps `plant`.
    ///
    /// # Errors
    /// [`SimError::DimensionMismatch`] when a disturbance's length does not match the signal it
    /// acts on.
    pub fn new(plant: P, spec: Disturbances) -> Result<Self, SimError> {
        if let Some(s) = &spec.input_step {
            check_len("input step", plant.input_dim(), s.magnitude.len())?;
        }
        if let Some(s) = &spec.output_step {
            check_len("output step", plant.output_dim(), s.magnitude.len())?;
        }
        if let Some(n) = &spec.output_noise {
            check_len("output noise", plant.output_dim(), n.std_dev.len())?;
        }
        if let Some(n) = &spec.state_noise {
            check_len("state noise", plant.state_dim(), n.std_dev.len())?;
        }
        Ok(Self {
            output_noise: spec.output_noise.as_ref().map(NoiseSource::new),
            state_noise: spec.state_noise.as_ref().map(NoiseSource::new),
            plant,
            spec,
        })
    }

    /// The disturbances in use.
    pub fn disturbances(&self) -> &Disturbances {
        &self.spec
    }
}

impl<P: Plant> Plant for Disturbed<P> {
    fn state_dim(&self) -> usize {
        self.plant.state_dim()
    }
    fn input_dim(&self) -> usize {
        self.plant.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.plant.output_dim()
    }
    fn time_s(&self) -> f64 {
        self.plant.time_s()
    }
    fn state(&self) -> &[f64] {
        self.plant.state()
    }
    fn applied_input(&self) -> &[f64] {
        self.plant.applied_input()
    }
    fn set_state(&mut self, x: &[f64]) -> Result<(), SimError> {
        self.plant.set_state(x)
    }
    fn step(&mut self, u: &[f64], dt_seconds: f64) -> Result<StepInfo, SimError> {
        match &self.spec.input_step {
            Some(step) => {
                let mut disturbed = u.to_vec();
                step.apply(self.plant.time_s(), &mut disturbed);
                self.plant.step(&disturbed, dt_seconds)
            }
            None => self.plant.step(u, dt_seconds),
        }
    }
    fn output(&self, y: &mut [f64]) -> Result<(), SimError> {
        self.plant.output(y)
    }
    fn measure(&mut self, y: &mut [f64]) -> Result<(), SimError> {
        self.plant.measure(y)?;
        if let Some(step) = &self.spec.output_step {
            step.apply(self.plant.time_s(), y);
        }
        if let Some(noise) = &mut self.output_noise {
            noise.apply(y);
        }
        Ok(())
    }
    fn measure_state(&mut self, x: &mut [f64]) -> Result<(), SimError> {
        self.plant.measure_state(x)?;
        if let Some(noise) = &mut self.state_noise {
            noise.apply(x);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadrotor_hover_stays_put_and_nan_input_is_held() {
        let p = QuadrotorParams::default();
        let mut plant = QuadrotorPlant::new(p);
        let info = plant.step(&p.hover_input(), 0.05).unwrap();
        assert!(!info.non_finite_input && !info.saturated);
        // Hover is an equilibrium to rounding (≈1e-15 m/s² residual acceleration).
        assert!((plant.state()[quadrotor::Z] - 1.0).abs() < 1e-14);
        let info = plant.step(&[f64::NAN, 0.0, 10.0, 0.0], 0.05).unwrap();
        assert!(info.non_finite_input && info.saturated);
        assert_eq!(plant.applied_input()[0], p.hover_thrust());
        assert_eq!(plant.applied_input()[2], p.input_upper()[2]);
        assert!(plant.state().iter().all(|v| v.is_finite()));
        assert!((plant.time_s() - 0.1).abs() < 1e-15);
    }

    #[test]
    fn bad_arguments_leave_plant_unchanged() {
        let mut plant = QuadrotorPlant::new(QuadrotorParams::default());
        let before = plant.state().to_vec();
        assert!(matches!(
            plant.step(&[1.0; 3], 0.05),
            Err(SimError::DimensionMismatch { .. })
        ));
        assert_eq!(
            plant.step(&[4.6, 0.0, 0.0, 0.0], f64::NAN),
            Err(SimError::InvalidTimeStep)
        );
        assert_eq!(
            plant.set_state(&[f64::NAN; 12]),
            Err(SimError::NonFiniteState)
        );
        assert_eq!(plant.state(), &before[..]);
        assert_eq!(plant.time_s(), 0.0);
    }

    #[test]
    fn ph_plant_steps_in_seconds_with_exact_solution() {
        let params = PhParams::default();
        let mut plant = PhPlant::at_steady_state(params, 0.0);
        let x0 = plant.state().to_vec();
        plant.step(&[0.3], 30.0).unwrap();
        let rate = (params.acid_flow + 0.3) / params.volume;
        let xss = params.steady_state(0.3).unwrap();
        for i in 0..3 {
            let exact = xss[i] + (-rate * 0.5).exp() * (x0[i] - xss[i]);
            assert!((plant.state()[i] - exact).abs() <= 1e-18);
        }
        // After many residence times the plant reaches the titration value.
        for _ in 0..200 {
            plant.step(&[0.3], 30.0).unwrap();
        }
        let mut y = [0.0];
        plant.output(&mut y).unwrap();
        assert!((y[0] - params.titration(0.3).unwrap()).abs() < 1e-9);
        let info = plant.step(&[f64::NAN], 30.0).unwrap();
        assert!(info.non_finite_input);
        assert_eq!(plant.applied_input(), &[0.3]);
        let info = plant.step(&[0.9], 30.0).unwrap();
        assert!(info.saturated);
        assert_eq!(plant.applied_input(), &[0.5]);
    }

    #[test]
    fn linear_plant_steps_by_the_designs_discretisation() {
        let text = "model: { kind: linear, a: [[0, 1], [0, 0]], b: [[0], [1]], c: [[1, 0]], \
                    time: continuous }\nsample_time: 0.1\nprediction_horizon: 10\n\
                    control_horizon: 2\noutput_weights: [1]\ninput_rate_weights: [0.1]\n\
                    input_min: [-1]\ninput_max: [2]\n";
        let config = ControllerConfig::from_yaml(text, "di.yaml").unwrap();
        let mut plant = LinearPlant::from_config(&config).unwrap();
        assert_eq!(
            (plant.state_dim(), plant.input_dim(), plant.output_dim()),
            (2, 1, 1)
        );
        assert_eq!(plant.state(), &[0.0, 0.0]);
        // The exact ZOH of the double integrator: x = (Ts²/2, Ts) after one unit step.
        let info = plant.step(&[1.0], 0.1).unwrap();
        assert!(!info.saturated);
        assert!((plant.state()[0] - 0.005).abs() < 1e-15 && (plant.state()[1] - 0.1).abs() < 1e-15);
        let mut y = [0.0];
        plant.output(&mut y).unwrap();
        assert_eq!(y[0], plant.state()[0]);
        // Saturation at the box, NaN held, other sample times refused.
        assert!(plant.step(&[5.0], 0.1).unwrap().saturated);
        assert_eq!(plant.applied_input(), &[2.0]);
        assert!(plant.step(&[f64::NAN], 0.1).unwrap().non_finite_input);
        assert_eq!(plant.applied_input(), &[2.0]);
        assert_eq!(plant.step(&[0.0], 0.05), Err(SimError::InvalidTimeStep));
        assert!(matches!(
            plant.set_state(&[1.0]),
            Err(SimError::DimensionMismatch { .. })
        ));
        plant.set_input(&[-3.0]).unwrap();
        assert_eq!(plant.applied_input(), &[-1.0]);
    }

    #[test]
    fn disturbances_are_applied_and_seeded() {
        let params = PhParams::default();
        let spec = Disturbances {
            input_step: Some(StepDisturbance {
                time_s: 60.0,
                magnitude: vec![0.1],
            }),
            output_step: Some(StepDisturbance {
                time_s: 0.0,
                magnitude: vec![0.5],
            }),
            output_noise: Some(NoiseSpec {
                std_dev: vec![0.01],
                seed: 3,
            }),
            state_noise: None,
        };
        let mut a = Disturbed::new(PhPlant::at_steady_state(params, 0.2), spec.clone()).unwrap();
        let mut b = Disturbed::new(PhPlant::at_steady_state(params, 0.2), spec).unwrap();
        let (mut ya, mut yb, mut truth) = ([0.0], [0.0], [0.0]);
        for k in 0..4 {
            a.step(&[0.2], 30.0).unwrap();
            b.step(&[0.2], 30.0).unwrap();
            a.measure(&mut ya).unwrap();
            b.measure(&mut yb).unwrap();
            a.output(&mut truth).unwrap();
            assert_eq!(ya, yb);
            // Output step 0.5 plus noise of 0.01 (a 6-sigma bound).
            assert!((ya[0] - truth[0] - 0.5).abs() < 0.06);
            let expected = if k >= 2 { 0.3 } else { 0.2 };
            assert!((a.applied_input()[0] - expected).abs() < 1e-15, "k={k}");
        }
        let bad = Disturbances {
            output_noise: Some(NoiseSpec {
                std_dev: vec![0.1, 0.1],
                seed: 0,
            }),
            ..Default::default()
        };
        assert!(Disturbed::new(PhPlant::at_steady_state(params, 0.2), bad).is_err());
    }
}
