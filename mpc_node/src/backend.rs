//! Where the controller runs, behind one small interface: in this process ([`CoreBackend`],
//! `mpc_core`) now, the board over a serial or TCP link later. The node's topics and safety
//! logic ([`crate::safety`]) are the same either way.
//!
//! A backend only ever sees validated measurements (finite, in range) and a reference inside
//! the envelope it reports; it returns the input to apply and the solver's figures, or an error
//! (e.g. a link that timed out), after which the node holds a safe command.

use mpc_core::design::fuzzy::{ph_fuzzy_design, FuzzyBuffers, HostFuzzy};
use mpc_core::design::{
    ControllerBuffers, ControllerConfig, ControllerSpec, Design, HostController, PhFuzzyConfig,
};
use mpc_core::plant::PhParams;
use mpc_core::status::Status;
use nalgebra::DVector;

/// One solved sample.
#[derive(Clone, Debug, PartialEq)]
pub struct BackendOutput {
    /// The input to apply, u(k), inside the input bounds.
    pub input: Vec<f64>,
    /// How the solve ended.
    pub status: Status,
    /// FGM iterations (summed over local models for a multi-model controller).
    pub iterations: u32,
    /// The full cost J of method §2.3 of the planned moves.
    pub cost: f64,
    /// An a priori bound on J − J* (method §2.6; 0 when the exact finish proved optimality).
    pub suboptimality_bound: f64,
    /// Model validities ωʲ (empty for a single linear model).
    pub model_weights: Vec<f64>,
}

/// A backend failure; the node holds a safe command and reports it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct BackendError(pub String);

/// A controller the node can drive.
pub trait Backend: Send {
    /// Plant states NX the controller measures.
    fn state_dim(&self) -> usize;
    /// Outputs NY (and reference length).
    fn output_dim(&self) -> usize;
    /// Lowest and highest admissible input, NU each.
    fn input_bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// The safe reference envelope, NY each.
    fn reference_bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// One control step from the measured state `x`, output `y` and reference.
    ///
    /// # Errors
    /// The controller could not be reached or answered nonsense.
    fn step(
        &mut self,
        x: &[f64],
        y: &[f64],
        reference: &[f64],
    ) -> Result<BackendOutput, BackendError>;
    /// Forgets Δx history and warm start (the next step uses the k = 0 rest convention) and sets
    /// the previous input u(k−1) to `input`.
    fn restart(&mut self, input: &[f64]);
}

impl Backend for Box<dyn Backend> {
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn output_dim(&self) -> usize {
        (**self).output_dim()
    }
    fn input_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (**self).input_bounds()
    }
    fn reference_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (**self).reference_bounds()
    }
    fn step(
        &mut self,
        x: &[f64],
        y: &[f64],
        reference: &[f64],
    ) -> Result<BackendOutput, BackendError> {
        (**self).step(x, y, reference)
    }
    fn restart(&mut self, input: &[f64]) {
        (**self).restart(input)
    }
}

/// The in-process backend of `spec` with previous input `u_initial`.
///
/// # Errors
/// Design or setup failures.
pub fn in_process(
    spec: &ControllerSpec,
    u_initial: &[f64],
) -> Result<Box<dyn Backend>, BackendError> {
    Ok(match spec {
        ControllerSpec::Linear(c) => Box::new(CoreBackend::new(c, u_initial)?),
        ControllerSpec::PhFuzzy(c) => Box::new(FuzzyBackend::new(c, u_initial)?),
    })
}

/// The fuzzy multi-model MPC of `mpc_core` in this process, f64. Its cost and suboptimality
/// bound are reported as NaN: the blended move is no single QP's solution.
pub struct FuzzyBackend {
    buffers: &'static FuzzyBuffers<f64>,
    settings: mpc_core::controller::Settings<f64>,
    controller: HostFuzzy<'static, f64>,
}

impl FuzzyBackend {
    /// Designs the fuzzy pH controller of `config`, previous input `u_initial`.
    ///
    /// # Errors
    /// The design fails, or `u_initial` is not one finite number.
    pub fn new(config: &PhFuzzyConfig, u_initial: &[f64]) -> Result<Self, BackendError> {
        let design = ph_fuzzy_design(
            &PhParams::default(),
            config.fuzzy.clone(),
            config.preconditioner(),
        )
        .map_err(|e| BackendError(format!("fuzzy design: {e}")))?;
        let buffers: &'static FuzzyBuffers<f64> = Box::leak(Box::new(design.buffers()));
        let settings = ControllerConfig::quadrotor(config.solver.clone()).settings();
        let controller = HostFuzzy::new(buffers, settings, u_initial)
            .map_err(|e| BackendError(format!("fuzzy controller setup: {e:?}")))?;
        Ok(Self {
            buffers,
            settings,
            controller,
        })
    }
}

impl Backend for FuzzyBackend {
    fn state_dim(&self) -> usize {
        self.buffers.nx
    }
    fn output_dim(&self) -> usize {
        self.buffers.ny
    }
    fn input_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (self.buffers.u_min.clone(), self.buffers.u_max.clone())
    }
    fn reference_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.buffers.reference_min.clone(),
            self.buffers.reference_max.clone(),
        )
    }
    fn step(
        &mut self,
        x: &[f64],
        y: &[f64],
        reference: &[f64],
    ) -> Result<BackendOutput, BackendError> {
        let report = self.controller.step(x, y, reference);
        if !report.status.solved() {
            return Err(BackendError(format!(
                "controller refused the sample: {:?}",
                report.status
            )));
        }
        Ok(BackendOutput {
            input: self.controller.input().to_vec(),
            status: report.status,
            iterations: report.iterations,
            cost: f64::NAN,
            suboptimality_bound: f64::NAN,
            model_weights: self.controller.validities().to_vec(),
        })
    }
    fn restart(&mut self, input: &[f64]) {
        // The state has no "set input": a fresh one is a restart with u(−1) = input.
        if let Ok(c) = HostFuzzy::new(self.buffers, self.settings, input) {
            self.controller = c;
        }
    }
}

/// The linear MPC of `mpc_core` in this process, f64.
pub struct CoreBackend {
    design: Design,
    controller: HostController<'static, f64>,
    x_prev: Option<Vec<f64>>,
    cold_start_gap: f64,
}

impl CoreBackend {
    /// Designs the controller of `config`, previous input `u_initial`.
    ///
    /// # Errors
    /// The configuration does not design, or `u_initial` has the wrong length or is not finite.
    pub fn new(config: &ControllerConfig, u_initial: &[f64]) -> Result<Self, BackendError> {
        let design = config.design().map_err(|e| BackendError(e.to_string()))?;
        // The runtime borrows its constant data (it may live in flash on the board); one design
        // per node lives for the whole process.
        let buffers: &'static ControllerBuffers<f64> = Box::leak(Box::new(design.buffers()));
        let controller = HostController::new(buffers, config.settings(), u_initial)
            .map_err(|e| BackendError(format!("controller setup: {e:?}")))?;
        let cold_start_gap = design.cold_start_gap().unwrap_or(f64::INFINITY);
        Ok(Self {
            design,
            controller,
            x_prev: None,
            cold_start_gap,
        })
    }

    /// The design (for reports).
    pub fn design(&self) -> &Design {
        &self.design
    }

    fn bound(&self, iterations: u32) -> f64 {
        let (lh, mu) = (self.design.lipschitz, self.design.convexity);
        let linear = (1.0 - (mu / lh).sqrt()).powi(iterations.min(i32::MAX as u32) as i32);
        let sublinear = 4.0 / (f64::from(iterations) + 2.0).powi(2);
        // The FGM bound is on ½UᵀHU + fᵀU; J of method §2.3 is twice that (plus a constant).
        2.0 * linear.min(sublinear) * self.cold_start_gap
    }
}

impl Backend for CoreBackend {
    fn state_dim(&self) -> usize {
        self.controller.dims().nx
    }
    fn output_dim(&self) -> usize {
        self.controller.dims().ny
    }
    fn input_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let (lo, hi) = self.controller.input_bounds();
        (lo.to_vec(), hi.to_vec())
    }
    fn reference_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let p = &self.design.problem;
        (
            p.reference_min.iter().copied().collect(),
            p.reference_max.iter().copied().collect(),
        )
    }
    fn step(
        &mut self,
        x: &[f64],
        y: &[f64],
        reference: &[f64],
    ) -> Result<BackendOutput, BackendError> {
        let u_prev = DVector::from_column_slice(self.controller.input());
        let report = self.controller.step(x, y, reference);
        if !report.status.solved() {
            return Err(BackendError(format!(
                "controller refused the sample: {:?}",
                report.status
            )));
        }
        // Δx as the controller saw it: zero at the first sample after a (re)start.
        let dx = match &self.x_prev {
            Some(prev) => DVector::from_iterator(x.len(), x.iter().zip(prev).map(|(a, b)| a - b)),
            None => DVector::zeros(x.len()),
        };
        self.x_prev = Some(x.to_vec());
        let cost = self.design.full_cost(
            &dx,
            &DVector::from_column_slice(y),
            &DVector::from_column_slice(reference),
            &u_prev,
            &DVector::from_vec(self.controller.planned_moves()),
        );
        let proved = report.status == Status::Converged && report.polish_rounds > 0;
        Ok(BackendOutput {
            input: self.controller.input().to_vec(),
            status: report.status,
            iterations: report.iterations,
            cost,
            suboptimality_bound: if proved {
                0.0
            } else {
                self.bound(report.iterations)
            },
            model_weights: Vec::new(),
        })
    }
    fn restart(&mut self, input: &[f64]) {
        self.controller.restart();
        self.controller.set_input(input);
        self.x_prev = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpc_core::design::SolverConfig;
    use mpc_core::plant::{PlantKind, QuadrotorParams};

    #[test]
    fn fuzzy_backend_blends_and_stays_in_bounds() {
        let params = PhParams::default();
        let q0 = params.base_flow_for_ph(7.0).unwrap();
        let x = params.steady_state(q0).unwrap();
        let mut b = in_process(&ControllerSpec::default_for(PlantKind::Ph), &[q0]).unwrap();
        let out = b.step(&x, &[7.0], &[4.5]).unwrap();
        assert!((out.model_weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(out.input[0] >= 0.0 && out.input[0] <= 0.5);
        assert!(out.input[0] < q0, "less base to go acid");
    }

    #[test]
    fn core_backend_reproduces_the_paper_k0_cost() {
        let p = QuadrotorParams::default();
        let s = mpc_core::design::quadrotor::paper_scenario(&p);
        let config = ControllerConfig::quadrotor(SolverConfig::default());
        let mut b = CoreBackend::new(&config, &s.u_prev).unwrap();
        let y = QuadrotorParams::output(&s.x0);
        let out = b.step(&s.x0, &y, &s.reference).unwrap();
        // method §3.1: bounded optimum J* = 8.4927705; the default solver finishes exactly.
        assert!((out.cost - 8.4927705).abs() < 1e-6, "{}", out.cost);
        assert!(out.suboptimality_bound >= 0.0);
        let (lo, hi) = b.input_bounds();
        assert!(out
            .input
            .iter()
            .zip(lo.iter().zip(&hi))
            .all(|(u, (l, h))| u >= l && u <= h));
        b.restart(&p.hover_input());
        let again = b.step(&s.x0, &y, &s.reference).unwrap();
        assert_eq!(
            again.input, out.input,
            "a restart returns to the k = 0 convention"
        );
    }
}
