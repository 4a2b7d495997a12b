//! A controller that owns its state and workspace on the host (Vec storage), borrowing the
//! constant data from [`ControllerBuffers`].

use super::condense::ControllerBuffers;
use crate::controller::{
    state_len, workspace_len, Controller, ControllerState, Settings, StepReport, Workspace,
};
use crate::fgm::SetupError;
use crate::real::Real;

/// Constant data + owned mutable state: what the ROS node and the offline closed loop run.
pub struct HostController<'a, R> {
    /// Data and settings.
    pub controller: Controller<'a, R>,
    /// Previous input, previous state, warm start.
    pub state: ControllerState<R, Vec<R>>,
    /// Scratch.
    pub work: Workspace<R, Vec<R>>,
}

impl<'a, R: Real> HostController<'a, R> {
    /// Builds a controller whose previous input is `u_initial`.
    ///
    /// # Errors
    /// [`SetupError`] from the data checks or a wrong-sized / non-finite `u_initial`.
    pub fn new(
        buffers: &'a ControllerBuffers<R>,
        settings: Settings<R>,
        u_initial: &[R],
    ) -> Result<Self, SetupError> {
        let data = buffers.data()?;
        let (nx, nu, ny, n) = (data.nx(), data.nu(), data.ny(), data.n());
        let state = ControllerState::new(&data, vec![R::ZERO; state_len(nx, nu, n)], u_initial)?;
        let work = Workspace::new(&data, vec![R::ZERO; workspace_len(nx, ny, n)])?;
        Ok(Self {
            controller: Controller::new(data, settings),
            state,
            work,
        })
    }

    /// One control step; afterwards [`Self::input`] is u(k).
    pub fn step(&mut self, x: &[R], y: &[R], reference: &[R]) -> StepReport<R> {
        self.controller
            .step(&mut self.state, &mut self.work, x, y, reference)
    }

    /// The input applied last.
    pub fn input(&self) -> &[R] {
        self.state.input()
    }

    /// The planned absolute moves U = D z of the last solve.
    pub fn planned_moves(&self) -> Vec<R> {
        let d = self.controller.data.scaling();
        self.state
            .solution()
            .iter()
            .zip(d)
            .map(|(z, d)| *z * *d)
            .collect()
    }
}
