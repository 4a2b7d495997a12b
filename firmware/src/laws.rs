//! Both controllers in one image: the linear MPC (the quadrotor by default, or the configuration
//! the image was generated for) and the fuzzy pH MPC, one of them active.
//!
//! The host picks the controller with its Hello: the law whose dimensions (`n_state`,
//! `n_reference`, `n_input`, `n_models`) or non-zero `controller_hash` match the host's becomes
//! active, restarted from its initial input, and the board's Hello answer names it. A Hello that
//! matches neither (e.g. all zeros, a plain probe) changes nothing.

use crate::app::{LawInfo, LinkLaw, StepSummary};
use crate::control::{linear_settings, LinearLaw};
use crate::generated::{linear, ph};
use crate::ph::{ph_settings, PhFuzzyMpc};
use mpc_core::fgm::SetupError;
use mpc_core::link::Hello;

/// Which controller answers Measurements.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Active {
    /// The linear MPC of `generated::linear` (by default the quadrotor of method §3.1).
    Linear,
    /// The six-model fuzzy pH MPC (method §3.3).
    Ph,
}

/// Both generated controllers with their generated settings.
///
/// # Memory
/// The two laws' RAM (f32 state and workspace: 1 096 bytes for the quadrotor, 856 for pH) plus
/// slice headers; the constants of both stay in flash.
pub struct BoardLaws {
    linear: LinearLaw,
    ph: PhFuzzyMpc,
    active: Active,
}

impl BoardLaws {
    /// Both laws, `active` answering first.
    ///
    /// # Errors
    /// [`SetupError`] from either law's data checks.
    pub fn new(active: Active) -> Result<Self, SetupError> {
        Ok(Self {
            linear: LinearLaw::new(linear_settings())?,
            ph: PhFuzzyMpc::new(ph_settings())?,
            active,
        })
    }

    /// The active law.
    pub fn active(&self) -> Active {
        self.active
    }

    fn law(&self) -> &dyn LinkLaw {
        match self.active {
            Active::Linear => &self.linear,
            Active::Ph => &self.ph,
        }
    }

    fn law_mut(&mut self) -> &mut dyn LinkLaw {
        match self.active {
            Active::Linear => &mut self.linear,
            Active::Ph => &mut self.ph,
        }
    }
}

fn matches(info: &LawInfo, wanted: &Hello) -> bool {
    (wanted.controller_hash != 0 && wanted.controller_hash == info.controller_hash)
        || (
            wanted.n_state,
            wanted.n_reference,
            wanted.n_input,
            wanted.n_models,
        ) == (info.n_state, info.n_reference, info.n_input, info.n_models)
}

impl LinkLaw for BoardLaws {
    fn info(&self) -> LawInfo {
        self.law().info()
    }

    fn step(&mut self, state: &[f32], reference: &[f32], input: &mut [f32]) -> Option<StepSummary> {
        self.law_mut().step(state, reference, input)
    }

    fn cost(&self) -> Option<f32> {
        self.law().cost()
    }

    fn restart(&mut self, input: &[f32]) -> bool {
        self.law_mut().restart(input)
    }

    fn select(&mut self, wanted: &Hello) {
        let next = if matches(&self.linear.info(), wanted) {
            Active::Linear
        } else if matches(&self.ph.info(), wanted) {
            Active::Ph
        } else {
            return;
        };
        if next != self.active {
            self.active = next;
            match next {
                Active::Linear => self.linear.restart(&linear::U_INITIAL),
                Active::Ph => self.ph.restart(&ph::U_INITIAL),
            };
        }
    }
}
