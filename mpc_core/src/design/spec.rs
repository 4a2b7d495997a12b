//! What a node, a bag or a board image is built from: one controller specification, a linear
//! MPC ([`ControllerConfig`]) or the fuzzy pH MPC ([`PhFuzzyConfig`]). Its YAML text is what a
//! bag stores (metadata record `fgmpc`, method §6) to rebuild the controller, and what
//! [`super::codegen`] turns into firmware constants.

use super::config::{ConfigError, PreconditionerConfig};
use super::fuzzy::{ph_fuzzy_design, FuzzyConfig};
use super::{ControllerConfig, Preconditioner, SolverConfig};
use crate::plant::{PhParams, PlantKind};
use serde::{Deserialize, Serialize};

/// The fuzzy pH controller's design options as a YAML file (method §3.3): the local models and
/// weights under `fuzzy`, the preconditioner and FGM budget under `solver`.
///
/// ```yaml
/// fuzzy: { models: 6, prediction_horizon: 10, control_horizon: 10, output_weights: [10],
///          rate_weight_scale: 1, schedule_reference_weight: 0.5 }   # centres: fuzzy c-means
/// solver: { iterations: 50, warm_start: false, preconditioner: jacobi }
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhFuzzyConfig {
    /// Local models and weights.
    pub fuzzy: FuzzyConfig,
    /// FGM budget, warm start, preconditioner (`polish_rounds` is ignored: the fuzzy Hessian
    /// changes online, see `mpc_core::fuzzy`).
    pub solver: SolverConfig,
}

impl Default for PhFuzzyConfig {
    /// [`FuzzyConfig::default`] with the paper's method: 50 cold-started FGM iterations per local
    /// model, Jacobi scaling.
    fn default() -> Self {
        Self {
            fuzzy: FuzzyConfig::default(),
            solver: SolverConfig {
                iterations: 50,
                tolerance: 0.0,
                preconditioner: PreconditionerConfig::Jacobi,
                warm_start: false,
                polish_rounds: 0,
            },
        }
    }
}

impl PhFuzzyConfig {
    /// The diagonal scaling of every local QP.
    pub fn preconditioner(&self) -> Preconditioner {
        match self.solver.preconditioner {
            PreconditionerConfig::None => Preconditioner::None,
            PreconditionerConfig::Jacobi => Preconditioner::Jacobi,
        }
    }
}

/// The controller a node runs, a bag records and a board image carries.
#[derive(Clone, Debug, PartialEq)]
pub enum ControllerSpec {
    /// One linear MPC.
    Linear(ControllerConfig),
    /// The six-model fuzzy MPC of the pH reactor.
    PhFuzzy(PhFuzzyConfig),
}

impl ControllerSpec {
    /// The default controller of `plant`: the paper's quadrotor MPC with the default solver,
    /// or the fuzzy pH MPC.
    pub fn default_for(plant: PlantKind) -> Self {
        match plant {
            PlantKind::Quadrotor => {
                Self::Linear(ControllerConfig::quadrotor(SolverConfig::default()))
            }
            PlantKind::Ph => Self::PhFuzzy(PhFuzzyConfig::default()),
        }
    }

    /// Parses a configuration file's text: a fuzzy pH file has a top-level `fuzzy` key,
    /// anything else is a [`ControllerConfig`]. A fuzzy file is designed once to validate it.
    ///
    /// # Errors
    /// Syntax or validation errors, naming `source` and the field.
    pub fn from_yaml(text: &str, source: &str) -> Result<Self, ConfigError> {
        let error = |field: &str, message: String| ConfigError {
            source: source.into(),
            field: field.into(),
            message,
        };
        let value: serde_yaml::Value =
            serde_yaml::from_str(text).map_err(|e| error("", e.to_string()))?;
        if value.get("fuzzy").is_some() {
            let c: PhFuzzyConfig =
                serde_yaml::from_value(value).map_err(|e| error("", e.to_string()))?;
            super::config::budget::check_fuzzy(&c).map_err(|(f, m)| error(&f, m))?;
            ph_fuzzy_design(&PhParams::default(), c.fuzzy.clone(), c.preconditioner())
                .map_err(|e| error("fuzzy", e.to_string()))?;
            Ok(Self::PhFuzzy(c))
        } else {
            ControllerConfig::from_yaml(text, source).map(Self::Linear)
        }
    }

    /// YAML text (round-trips through [`Self::from_yaml`]).
    pub fn to_yaml(&self) -> String {
        match self {
            Self::Linear(c) => c.to_yaml(),
            Self::PhFuzzy(c) => serde_yaml::to_string(c).unwrap_or_default(),
        }
    }

    /// Sample time Ts, s.
    pub fn sample_time(&self) -> f64 {
        match self {
            Self::Linear(c) => c.sample_time,
            Self::PhFuzzy(_) => PhParams::default().sample_time_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specifications_round_trip_through_yaml() {
        for plant in [PlantKind::Quadrotor, PlantKind::Ph] {
            let c = ControllerSpec::default_for(plant);
            let back = ControllerSpec::from_yaml(&c.to_yaml(), "round trip").unwrap();
            assert_eq!(back, c);
        }
        let e = ControllerSpec::from_yaml("fuzzy: { models: 6 }\nsolver: {}\n", "p.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("config p.yaml:"), "{e}");
    }
}
