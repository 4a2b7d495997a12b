//! The runtime data of a fuzzy design in precision `R`, owned on the host (the "flash image"):
//! what [`crate::fuzzy::FuzzyData`] borrows.

use crate::fgm::SetupError;
use crate::fuzzy::{
    fuzzy_rate_workspace_len, fuzzy_state_len, fuzzy_workspace_len, FuzzyData, FuzzyParts,
};
use crate::real::Real;

/// Owned runtime data of a fuzzy controller (field meanings as in [`FuzzyParts`]).
#[derive(Clone, Debug, Default, PartialEq)]
#[allow(missing_docs)] // each field is documented on FuzzyParts
pub struct FuzzyBuffers<R> {
    pub nx: usize,
    pub nu: usize,
    pub ny: usize,
    pub nc: usize,
    pub models: usize,
    pub schedule_output: usize,
    pub schedule_reference_weight: R,
    pub membership_left: Vec<R>,
    pub membership_peak: Vec<R>,
    pub membership_right: Vec<R>,
    pub hessian_base: Vec<R>,
    pub hessian_rate: Vec<R>,
    pub lipschitz_base: Vec<R>,
    pub lipschitz_rate: Vec<R>,
    pub convexity_base: Vec<R>,
    pub convexity_rate: Vec<R>,
    pub rate_weight: Vec<R>,
    pub state_gain: Vec<R>,
    pub error_gain: Vec<R>,
    pub input_gain_base: Vec<R>,
    pub input_gain_rate: Vec<R>,
    pub scaling: Vec<R>,
    pub lower: Vec<R>,
    pub upper: Vec<R>,
    pub u_min: Vec<R>,
    pub u_max: Vec<R>,
    pub reference_min: Vec<R>,
    pub reference_max: Vec<R>,
    /// Hard input-rate bounds δ (NU), empty without (see [`FuzzyData::with_input_rate_max`]).
    pub rate_max: Vec<R>,
}

impl<R: Real> FuzzyBuffers<R> {
    /// Borrows the buffers as checked runtime data.
    ///
    /// # Errors
    /// [`SetupError`] for inconsistent (hand-edited) buffers.
    pub fn data(&self) -> Result<FuzzyData<'_, R>, SetupError> {
        FuzzyData::new(FuzzyParts {
            nx: self.nx,
            nu: self.nu,
            ny: self.ny,
            nc: self.nc,
            models: self.models,
            schedule_output: self.schedule_output,
            schedule_reference_weight: self.schedule_reference_weight,
            membership_left: &self.membership_left,
            membership_peak: &self.membership_peak,
            membership_right: &self.membership_right,
            hessian_base: &self.hessian_base,
            hessian_rate: &self.hessian_rate,
            lipschitz_base: &self.lipschitz_base,
            lipschitz_rate: &self.lipschitz_rate,
            convexity_base: &self.convexity_base,
            convexity_rate: &self.convexity_rate,
            rate_weight: &self.rate_weight,
            state_gain: &self.state_gain,
            error_gain: &self.error_gain,
            input_gain_base: &self.input_gain_base,
            input_gain_rate: &self.input_gain_rate,
            scaling: &self.scaling,
            lower: &self.lower,
            upper: &self.upper,
            u_min: &self.u_min,
            u_max: &self.u_max,
            reference_min: &self.reference_min,
            reference_max: &self.reference_max,
        })?
        .with_input_rate_max(&self.rate_max)
    }

    /// Scalars of constant data (flash).
    pub fn constant_len(&self) -> usize {
        [
            &self.membership_left,
            &self.membership_peak,
            &self.membership_right,
            &self.hessian_base,
            &self.hessian_rate,
            &self.lipschitz_base,
            &self.lipschitz_rate,
            &self.convexity_base,
            &self.convexity_rate,
            &self.rate_weight,
            &self.state_gain,
            &self.error_gain,
            &self.input_gain_base,
            &self.input_gain_rate,
            &self.scaling,
            &self.lower,
            &self.upper,
            &self.u_min,
            &self.u_max,
            &self.reference_min,
            &self.reference_max,
            &self.rate_max,
        ]
        .iter()
        .map(|v| v.len())
        .sum()
    }

    /// Scalars of mutable data (RAM): the state plus one workspace.
    pub fn mutable_len(&self) -> usize {
        let n = self.nc * self.nu;
        let work = if self.rate_max.is_empty() {
            fuzzy_workspace_len(self.nx, self.nu, self.ny, n)
        } else {
            fuzzy_rate_workspace_len(self.nx, self.nu, self.ny, n)
        };
        fuzzy_state_len(self.nx, self.nu, self.models, n) + work
    }
}
