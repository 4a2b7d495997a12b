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

/// A closed-loop scenario for `fgmpc run`: the optional top-level `scenario` section of a
/// configuration file. It is not part of the controller (a bag stores the controller without it,
/// and the nodes ignore it); every field is optional.
///
/// ```yaml
/// scenario:
///   duration: 10                  # simulated seconds (default: the plant's scenario; 10 s linear)
///   references:                   # NY values from each time on (default: zero from t = 0)
///     - { time: 0, value: [0, 10] }
///   initial_state: [0, 0, 0, 0]   # NX values (linear plant: default zero)
///   initial_input: [0, 0]         # NU values, u(−1) of plant and controller (default zero)
/// ```
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Simulated run length, s (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Reference changes in time order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub references: Vec<ScenarioReference>,
    /// The plant's initial state (NX).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_state: Option<Vec<f64>>,
    /// The input held before the first command, and the controller's u(−1) (NU).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_input: Option<Vec<f64>>,
}

/// One reference change of a [`Scenario`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioReference {
    /// Simulated time from which it holds, s.
    pub time: f64,
    /// The output reference (NY values).
    pub value: Vec<f64>,
}

impl Scenario {
    /// Checks lengths and values against the controller's `(NX, NU, NY)`.
    fn check(&self, (nx, nu, ny): (usize, usize, usize)) -> Result<(), (String, String)> {
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err((
                    "scenario.duration".into(),
                    format!("must be a positive number of seconds, got {d}"),
                ));
            }
        }
        let mut previous = f64::NEG_INFINITY;
        for (i, r) in self.references.iter().enumerate() {
            if !(r.time.is_finite() && r.time >= previous && r.time >= 0.0) {
                return Err((
                    format!("scenario.references[{i}].time"),
                    format!(
                        "must be finite, ≥ 0 and not before the previous one, got {}",
                        r.time
                    ),
                ));
            }
            previous = r.time;
            vector(
                &r.value,
                ny,
                &format!("scenario.references[{i}].value"),
                "output",
            )?;
        }
        if let Some(x) = &self.initial_state {
            vector(x, nx, "scenario.initial_state", "plant state")?;
        }
        if let Some(u) = &self.initial_input {
            vector(u, nu, "scenario.initial_input", "input")?;
        }
        Ok(())
    }
}

fn vector(v: &[f64], len: usize, field: &str, per: &str) -> Result<(), (String, String)> {
    if v.len() != len {
        return Err((
            field.into(),
            format!("must have {len} entries (one per {per}), got {}", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err((
            format!("{field}[{i}]"),
            format!("must be finite, got {}", v[i]),
        ));
    }
    Ok(())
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
    /// The built-in controller of `plant`: the paper's quadrotor MPC with the default solver, or
    /// the fuzzy pH MPC; `None` for [`PlantKind::Linear`], whose model (and so whose controller)
    /// only a configuration file gives.
    pub fn built_in(plant: PlantKind) -> Option<Self> {
        match plant {
            PlantKind::Quadrotor => Some(Self::Linear(ControllerConfig::quadrotor(
                SolverConfig::default(),
            ))),
            PlantKind::Ph => Some(Self::PhFuzzy(PhFuzzyConfig::default())),
            PlantKind::Linear => None,
        }
    }

    /// The default controller of a built-in plant: the paper's quadrotor MPC with the default
    /// solver, or the fuzzy pH MPC.
    ///
    /// # Panics
    /// For [`PlantKind::Linear`], which has no built-in controller (see [`Self::built_in`]).
    pub fn default_for(plant: PlantKind) -> Self {
        Self::built_in(plant).unwrap_or_else(|| {
            panic!("the linear plant has no built-in controller: give a configuration file")
        })
    }

    /// Parses a configuration file's text: a fuzzy pH file has a top-level `fuzzy` key,
    /// anything else is a [`ControllerConfig`]. A fuzzy file is designed once to validate it.
    /// A top-level `scenario` section ([`Scenario`], for `fgmpc run`) is checked and set aside.
    ///
    /// # Errors
    /// Syntax or validation errors, naming `source` and the field.
    pub fn from_yaml(text: &str, source: &str) -> Result<Self, ConfigError> {
        Self::from_yaml_with_scenario(text, source).map(|(spec, _)| spec)
    }

    /// As [`Self::from_yaml`], with the file's `scenario` section if it has one, checked against
    /// the controller's dimensions.
    ///
    /// # Errors
    /// Syntax or validation errors, naming `source` and the field (`scenario.…` for the
    /// scenario).
    pub fn from_yaml_with_scenario(
        text: &str,
        source: &str,
    ) -> Result<(Self, Option<Scenario>), ConfigError> {
        let error = |field: &str, message: String| ConfigError {
            source: source.into(),
            field: field.into(),
            message,
        };
        let mut value: serde_yaml::Value =
            serde_yaml::from_str(text).map_err(|e| error("", e.to_string()))?;
        let scenario = match value.as_mapping_mut().and_then(|m| m.remove("scenario")) {
            None => None,
            Some(v) => Some(
                serde_yaml::from_value::<Scenario>(v)
                    .map_err(|e| error("scenario", e.to_string()))?,
            ),
        };
        let spec = if value.get("fuzzy").is_some() {
            let c: PhFuzzyConfig =
                serde_yaml::from_value(value).map_err(|e| error("", e.to_string()))?;
            super::config::budget::check_fuzzy(&c).map_err(|(f, m)| error(&f, m))?;
            ph_fuzzy_design(&PhParams::default(), c.fuzzy.clone(), c.preconditioner())
                .map_err(|e| error("fuzzy", e.to_string()))?;
            Self::PhFuzzy(c)
        } else if scenario.is_none() {
            // The text itself, so that syntax errors keep serde's line and column.
            Self::Linear(ControllerConfig::from_yaml(text, source)?)
        } else {
            let c: ControllerConfig =
                serde_yaml::from_value(value).map_err(|e| error("", e.to_string()))?;
            c.design().map_err(|mut e| {
                e.source = source.into();
                e
            })?;
            Self::Linear(c)
        };
        if let Some(s) = &scenario {
            let dims = spec.dimensions().map_err(|mut e| {
                e.source = source.into();
                e
            })?;
            s.check(dims).map_err(|(f, m)| error(&f, m))?;
        }
        Ok((spec, scenario))
    }

    /// `(NX, NU, NY)` of the controller's plant model.
    ///
    /// # Errors
    /// A linear configuration that does not design.
    pub fn dimensions(&self) -> Result<(usize, usize, usize), ConfigError> {
        match self {
            Self::Linear(c) => {
                let m = c.design()?.problem.model;
                Ok((m.nx(), m.nu(), m.ny()))
            }
            Self::PhFuzzy(_) => Ok((crate::plant::ph::NX, 1, 1)),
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
        assert!(ControllerSpec::built_in(PlantKind::Linear).is_none());
    }

    const LINEAR: &str = "model: { kind: linear, a: [[0.9]], b: [[0.1]], c: [[1]], time: discrete }\n\
                          sample_time: 0.1\nprediction_horizon: 5\ncontrol_horizon: 2\n\
                          output_weights: [1]\ninput_rate_weights: [0.1]\ninput_min: [-1]\ninput_max: [1]\n";

    #[test]
    fn a_scenario_section_is_checked_and_set_aside() {
        let text = format!(
            "{LINEAR}scenario: {{ duration: 5, references: [{{ time: 0, value: [0.5] }}], \
             initial_state: [0.2] }}\n"
        );
        let (spec, scenario) = ControllerSpec::from_yaml_with_scenario(&text, "s.yaml").unwrap();
        assert_eq!(spec, ControllerSpec::from_yaml(LINEAR, "s.yaml").unwrap());
        let scenario = scenario.unwrap();
        assert_eq!(scenario.duration, Some(5.0));
        assert_eq!(scenario.references[0].value, vec![0.5]);
        assert!(!spec.to_yaml().contains("scenario"));
        assert_eq!(spec.dimensions().unwrap(), (1, 1, 1));
        for (extra, expected) in [
            (
                "scenario: { duration: 0 }",
                "scenario.duration: must be a positive number",
            ),
            (
                "scenario: { references: [{ time: 0, value: [1, 2] }] }",
                "scenario.references[0].value: must have 1 entries (one per output), got 2",
            ),
            (
                "scenario: { references: [{ time: 2, value: [1] }, { time: 1, value: [1] }] }",
                "scenario.references[1].time: must be finite, ≥ 0 and not before the previous one",
            ),
            (
                "scenario: { initial_state: [1, 2] }",
                "scenario.initial_state: must have 1 entries",
            ),
            (
                "scenario: { initial_input: [.nan] }",
                "scenario.initial_input[0]: must be finite",
            ),
            ("scenario: { stop: 3 }", "scenario: unknown field `stop`"),
        ] {
            let e = ControllerSpec::from_yaml(&format!("{LINEAR}{extra}\n"), "s.yaml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(expected), "{extra}: {e}");
        }
        // The controller's own errors still name their field with a scenario present.
        let e = ControllerSpec::from_yaml(
            &format!("{}scenario: {{}}\n", LINEAR.replace("[0.1]\n", "[0]\n")),
            "s.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("input_rate_weights[0]"), "{e}");
    }
}
