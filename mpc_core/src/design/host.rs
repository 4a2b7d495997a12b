//! The two control laws on the host: the generic owner [`Runner`] with `Vec` storage, borrowing
//! its constant data from the design's buffers ([`ControllerBuffers`], [`FuzzyBuffers`]). What
//! the ROS node's in-process backend, the offline closed loop and the reports run.

use super::condense::ControllerBuffers;
use super::fuzzy::FuzzyBuffers;
use crate::controller::{LinearMpc, Settings};
use crate::fgm::SetupError;
use crate::fuzzy::FuzzyMpc;
use crate::law::Runner;
use crate::real::Real;

/// The linear MPC with its state and workspace on the heap.
pub type HostController<'a, R> = Runner<'a, LinearMpc<R>, Vec<R>, Vec<R>>;

/// The fuzzy multi-model MPC with its state and workspace on the heap.
pub type HostFuzzy<'a, R> = Runner<'a, FuzzyMpc<R>, Vec<R>, Vec<R>>;

impl<'a, R: Real> HostController<'a, R> {
    /// The linear MPC of `buffers` with `settings` and previous input `u_initial`.
    ///
    /// # Errors
    /// [`SetupError`] from the data checks or a wrong-sized / non-finite `u_initial`.
    pub fn new(
        buffers: &'a ControllerBuffers<R>,
        settings: Settings<R>,
        u_initial: &[R],
    ) -> Result<Self, SetupError> {
        Self::with_law(buffers, LinearMpc::new(settings), u_initial)
    }

    /// The linear MPC of `buffers` as `law` (e.g. [`super::ControllerConfig::law`], which also
    /// carries the constrained solve's settings) with previous input `u_initial`.
    ///
    /// # Errors
    /// As [`HostController::new`].
    pub fn with_law(
        buffers: &'a ControllerBuffers<R>,
        law: LinearMpc<R>,
        u_initial: &[R],
    ) -> Result<Self, SetupError> {
        Runner::on_heap(law, buffers.data()?, u_initial)
    }

    /// The planned absolute moves U = D z of the last solve.
    pub fn planned_moves(&self) -> Vec<R> {
        let d = self.data.scaling();
        self.state
            .solution()
            .iter()
            .zip(d)
            .map(|(z, d)| *z * *d)
            .collect()
    }
}

impl<'a, R: Real> HostFuzzy<'a, R> {
    /// The fuzzy MPC of `buffers` with `settings` and previous input `u_initial`.
    ///
    /// # Errors
    /// [`SetupError`] from the data checks or a bad `u_initial`.
    pub fn new(
        buffers: &'a FuzzyBuffers<R>,
        settings: Settings<R>,
        u_initial: &[R],
    ) -> Result<Self, SetupError> {
        Runner::on_heap(FuzzyMpc::new(settings), buffers.data()?, u_initial)
    }

    /// The validities ωʲ of the last step.
    pub fn validities(&self) -> &[R] {
        self.state.validities()
    }

    /// The blended plan of the last step in absolute moves, `U = Σⱼ ωʲ Uʲ` over the valid
    /// models (`Uʲ = Dʲ zʲ`, n = Nc·NU values): eq 38 applied to every move of the horizon, so
    /// its first move is the applied u(k) (up to the rounding the runtime's clamp guards).
    pub fn blended_moves(&self) -> Vec<R> {
        let p = self.data.parts();
        let n = self.data.n();
        let mut out = vec![R::ZERO; n];
        for (j, &omega) in self.validities().iter().enumerate() {
            if omega <= R::ZERO {
                continue;
            }
            let d = &p.scaling[j * n..(j + 1) * n];
            for ((o, z), d) in out.iter_mut().zip(self.state.solution(j)).zip(d) {
                *o += omega * (*d * *z);
            }
        }
        out
    }
}
