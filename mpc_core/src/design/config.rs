//! Controller configuration files (YAML): model source, Ts, horizons, weights, bounds and solver
//! options. Every rule broken is reported with the field's path.
//!
//! ```yaml
//! model: { kind: quadrotor }      # or { kind: linear, a: [[…]], b: [[…]], c: [[…]], time: continuous }
//! sample_time: 0.05               # s
//! prediction_horizon: 20
//! control_horizon: 3
//! output_weights: [10, 10, 10, 1, 1, 3]   # diagonal of Q_y
//! input_rate_weights: [1, 1, 1, 1]        # diagonal of R_Δu
//! input_min: [2.2956, -0.1291, -0.1291, -0.0439]   # optional; the plant's box by default
//! input_max: [6.8869, 0.1291, 0.1291, 0.0439]
//! solver: { iterations: 30, tolerance: 0.0, preconditioner: jacobi, warm_start: true, polish_rounds: 8 }
//! ```

use super::condense::{Design, Preconditioner, Problem};
use super::model::{discretise_zoh, DiscreteModel};
use super::quadrotor;
use crate::controller::Settings;
use crate::fgm::FgmSettings;
use crate::plant::quadrotor::QuadrotorParams;
use crate::real::Real;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A controller configuration, as read from YAML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Where the prediction model comes from.
    pub model: ModelConfig,
    /// Sample time Ts in seconds.
    pub sample_time: f64,
    /// Np.
    pub prediction_horizon: usize,
    /// Nc.
    pub control_horizon: usize,
    /// Diagonal of Q_y (NY entries, ≥ 0).
    pub output_weights: Vec<f64>,
    /// Diagonal of R_Δu (NU entries, > 0).
    pub input_rate_weights: Vec<f64>,
    /// Input lower bounds (NU); the plant's own when omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_min: Option<Vec<f64>>,
    /// Input upper bounds (NU).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_max: Option<Vec<f64>>,
    /// Safe reference envelope, lower (NY); the plant's own when omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_min: Option<Vec<f64>>,
    /// Safe reference envelope, upper (NY).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_max: Option<Vec<f64>>,
    /// Solver options.
    #[serde(default)]
    pub solver: SolverConfig,
}

/// The prediction model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelConfig {
    /// The paper's quadrotor linearised at hover (method §3.1 parameters).
    Quadrotor,
    /// A given linear model.
    Linear {
        /// A (rows).
        a: Vec<Vec<f64>>,
        /// B (rows).
        b: Vec<Vec<f64>>,
        /// C (rows).
        c: Vec<Vec<f64>>,
        /// `continuous` (discretised by ZOH at `sample_time`) or `discrete` (used as given).
        time: TimeDomain,
    },
}

/// Whether a linear model is continuous or already discrete.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeDomain {
    /// ẋ = A x + B u.
    Continuous,
    /// x(k+1) = A x(k) + B u(k).
    Discrete,
}

/// Solver options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverConfig {
    /// FGM iteration budget (≥ 1).
    pub iterations: u32,
    /// Early-exit tolerance on the gradient map (0 = fixed count).
    pub tolerance: f64,
    /// `none` (the paper) or `jacobi`.
    pub preconditioner: PreconditionerConfig,
    /// Warm start from the shifted previous solution.
    pub warm_start: bool,
    /// Rounds of the exact active-set finish (0 = the paper's plain FGM; default 8).
    pub polish_rounds: u32,
}

/// Preconditioner choice in configuration files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PreconditionerConfig {
    /// D = I.
    None,
    /// D = diag(H_U)^−½.
    #[default]
    Jacobi,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            iterations: 30,
            tolerance: 0.0,
            preconditioner: PreconditionerConfig::Jacobi,
            warm_start: true,
            polish_rounds: 8,
        }
    }
}

/// A configuration error: which field, and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// The configuration's source (file name) if known.
    pub source: String,
    /// Dotted path of the offending field (empty for a syntax error).
    pub field: String,
    /// The rule broken, with the value found.
    pub message: String,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let src = if self.source.is_empty() {
            "config"
        } else {
            &self.source
        };
        if self.field.is_empty() {
            write!(f, "config {src}: {}", self.message)
        } else {
            write!(f, "config {src}: {}: {}", self.field, self.message)
        }
    }
}

impl std::error::Error for ConfigError {}

fn matrix(rows: &[Vec<f64>], field: &str) -> Result<DMatrix<f64>, (String, String)> {
    let r = rows.len();
    let c = rows.first().map_or(0, Vec::len);
    if r == 0 || c == 0 {
        return Err((
            field.into(),
            "must be a non-empty matrix (list of rows)".into(),
        ));
    }
    if let Some(i) = rows.iter().position(|row| row.len() != c) {
        return Err((
            format!("{field}[{i}]"),
            format!("row has {} entries, row 0 has {c}", rows[i].len()),
        ));
    }
    if let Some(i) = rows
        .iter()
        .position(|row| row.iter().any(|v| !v.is_finite()))
    {
        return Err((format!("{field}[{i}]"), "entries must be finite".into()));
    }
    Ok(DMatrix::from_fn(r, c, |i, j| rows[i][j]))
}

impl ControllerConfig {
    /// The paper's quadrotor controller with the given solver options.
    pub fn quadrotor(solver: SolverConfig) -> Self {
        Self {
            model: ModelConfig::Quadrotor,
            sample_time: crate::plant::quadrotor::SAMPLE_TIME_S,
            prediction_horizon: quadrotor::PREDICTION_HORIZON,
            control_horizon: quadrotor::CONTROL_HORIZON,
            output_weights: quadrotor::OUTPUT_WEIGHTS.to_vec(),
            input_rate_weights: quadrotor::INPUT_RATE_WEIGHTS.to_vec(),
            input_min: None,
            input_max: None,
            reference_min: None,
            reference_max: None,
            solver,
        }
    }

    /// Parses and validates YAML text; `source` names it in errors.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field and the rule (syntax errors carry serde's line/column).
    pub fn from_yaml(text: &str, source: &str) -> Result<Self, ConfigError> {
        let config: Self = serde_yaml::from_str(text).map_err(|e| ConfigError {
            source: source.into(),
            field: String::new(),
            message: e.to_string(),
        })?;
        config.design().map(|_| config).map_err(|mut e| {
            e.source = source.into();
            e
        })
    }

    /// YAML text of this configuration (what a bag stores to rebuild the controller).
    pub fn to_yaml(&self) -> String {
        serde_yaml::to_string(self).unwrap_or_default()
    }

    /// The runtime solver settings.
    pub fn settings<R: Real>(&self) -> Settings<R> {
        Settings {
            fgm: FgmSettings {
                max_iterations: self.solver.iterations,
                tolerance: R::from_f64(self.solver.tolerance),
            },
            warm_start: self.solver.warm_start,
            polish_rounds: self.solver.polish_rounds,
        }
    }

    /// Validates every field and designs the controller.
    ///
    /// # Errors
    /// [`ConfigError`] for the first rule broken (field path and rule).
    pub fn design(&self) -> Result<Design, ConfigError> {
        self.build().map_err(|(field, message)| ConfigError {
            source: String::new(),
            field,
            message,
        })
    }

    fn build(&self) -> Result<Design, (String, String)> {
        let err = |f: &str, m: String| Err((f.to_string(), m));
        if !(self.sample_time.is_finite() && self.sample_time > 0.0) {
            return err(
                "sample_time",
                format!(
                    "must be a positive number of seconds, got {}",
                    self.sample_time
                ),
            );
        }
        if self.control_horizon == 0 {
            return err("control_horizon", "must be ≥ 1, got 0".into());
        }
        if self.prediction_horizon < self.control_horizon {
            return err(
                "prediction_horizon",
                format!(
                    "must be ≥ control_horizon ({}), got {}",
                    self.control_horizon, self.prediction_horizon
                ),
            );
        }
        if self.solver.iterations == 0 {
            return err("solver.iterations", "must be ≥ 1, got 0".into());
        }
        if !(self.solver.tolerance.is_finite() && self.solver.tolerance >= 0.0) {
            return err(
                "solver.tolerance",
                format!("must be ≥ 0, got {}", self.solver.tolerance),
            );
        }
        let (model, default_bounds, default_envelope) = match &self.model {
            ModelConfig::Quadrotor => {
                let p = QuadrotorParams::default();
                (
                    quadrotor::hover_model(&p, self.sample_time),
                    Some((p.input_lower().to_vec(), p.input_upper().to_vec())),
                    Some(quadrotor::reference_envelope()),
                )
            }
            ModelConfig::Linear { a, b, c, time } => {
                let a = matrix(a, "model.a")?;
                let b = matrix(b, "model.b")?;
                let c = matrix(c, "model.c")?;
                if !a.is_square() {
                    return err(
                        "model.a",
                        format!("must be square, got {}×{}", a.nrows(), a.ncols()),
                    );
                }
                if b.nrows() != a.nrows() {
                    return err(
                        "model.b",
                        format!("must have {} rows (as A), got {}", a.nrows(), b.nrows()),
                    );
                }
                if c.ncols() != a.nrows() {
                    return err(
                        "model.c",
                        format!("must have {} columns (as A), got {}", a.nrows(), c.ncols()),
                    );
                }
                let m = match time {
                    TimeDomain::Continuous => discretise_zoh(&a, &b, &c, self.sample_time),
                    TimeDomain::Discrete => DiscreteModel { a, b, c },
                };
                (m, None, None)
            }
        };
        let (nu, ny) = (model.nu(), model.ny());
        let weights = |v: &[f64],
                       len: usize,
                       field: &str,
                       strict: bool|
         -> Result<DMatrix<f64>, (String, String)> {
            if v.len() != len {
                return Err((
                    field.into(),
                    format!(
                        "must have {len} entries (one per {}), got {}",
                        if field.starts_with("output") {
                            "output"
                        } else {
                            "input"
                        },
                        v.len()
                    ),
                ));
            }
            if let Some(i) = v
                .iter()
                .position(|w| !w.is_finite() || *w < 0.0 || (strict && *w == 0.0))
            {
                let rule = if strict { "> 0" } else { "≥ 0" };
                return Err((
                    format!("{field}[{i}]"),
                    format!("must be finite and {rule}, got {}", v[i]),
                ));
            }
            Ok(DMatrix::from_diagonal(&DVector::from_row_slice(v)))
        };
        let output_weight = weights(&self.output_weights, ny, "output_weights", false)?;
        let input_rate_weight = weights(&self.input_rate_weights, nu, "input_rate_weights", true)?;
        let vector = |v: &Option<Vec<f64>>,
                      default: Option<Vec<f64>>,
                      fill: f64,
                      len: usize,
                      field: &str|
         -> Result<DVector<f64>, (String, String)> {
            let v = match (v, default) {
                (Some(v), _) => v.clone(),
                (None, Some(d)) => d,
                (None, None) => vec![fill; len],
            };
            if v.len() != len {
                return Err((
                    field.into(),
                    format!("must have {len} entries, got {}", v.len()),
                ));
            }
            if let Some(i) = v.iter().position(|x| x.is_nan()) {
                return Err((format!("{field}[{i}]"), "must be a number".into()));
            }
            Ok(DVector::from_vec(v))
        };
        let (dmin, dmax) = default_bounds.unzip();
        let u_min = vector(&self.input_min, dmin, f64::NEG_INFINITY, nu, "input_min")?;
        let u_max = vector(&self.input_max, dmax, f64::INFINITY, nu, "input_max")?;
        if let Some(i) = (0..nu).find(|&i| u_min[i] > u_max[i]) {
            return err(
                &format!("input_min[{i}]"),
                format!(
                    "must not exceed input_max[{i}] ({}), got {}",
                    u_max[i], u_min[i]
                ),
            );
        }
        let (emin, emax) = default_envelope
            .map(|(a, b)| (a.as_slice().to_vec(), b.as_slice().to_vec()))
            .unzip();
        let reference_min = vector(
            &self.reference_min,
            emin,
            f64::NEG_INFINITY,
            ny,
            "reference_min",
        )?;
        let reference_max = vector(
            &self.reference_max,
            emax,
            f64::INFINITY,
            ny,
            "reference_max",
        )?;
        if let Some(i) = (0..ny).find(|&i| reference_min[i] > reference_max[i]) {
            return err(
                &format!("reference_min[{i}]"),
                format!(
                    "must not exceed reference_max[{i}] ({}), got {}",
                    reference_max[i], reference_min[i]
                ),
            );
        }
        let problem = Problem {
            model,
            prediction_horizon: self.prediction_horizon,
            control_horizon: self.control_horizon,
            output_weight,
            input_rate_weight,
            u_min,
            u_max,
            reference_min,
            reference_max,
        };
        let preconditioner = match self.solver.preconditioner {
            PreconditionerConfig::None => Preconditioner::None,
            PreconditionerConfig::Jacobi => Preconditioner::Jacobi,
        };
        Design::new(problem, preconditioner).map_err(|e| ("model".to_string(), e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad_yaml(extra: &str) -> String {
        format!(
            "model: {{ kind: quadrotor }}\nsample_time: 0.05\nprediction_horizon: 20\ncontrol_horizon: 3\n\
             output_weights: [10, 10, 10, 1, 1, 3]\ninput_rate_weights: [1, 1, 1, 1]\n{extra}"
        )
    }

    fn error_of(text: &str) -> String {
        ControllerConfig::from_yaml(text, "q.yaml")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn the_paper_configuration_parses_and_designs() {
        let c = ControllerConfig::from_yaml(&quad_yaml(""), "q.yaml").unwrap();
        assert_eq!(c, ControllerConfig::quadrotor(SolverConfig::default()));
        let back = ControllerConfig::from_yaml(&c.to_yaml(), "round trip").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn errors_name_the_field_and_the_rule() {
        let e = error_of(&quad_yaml("").replace("prediction_horizon: 20", "prediction_horizon: 2"));
        assert_eq!(
            e,
            "config q.yaml: prediction_horizon: must be ≥ control_horizon (3), got 2"
        );
        let e = error_of(&quad_yaml("").replace("[10, 10, 10, 1, 1, 3]", "[10, 10, 10, 1, 1]"));
        assert!(e.contains("output_weights: must have 6 entries"), "{e}");
        let e = error_of(&quad_yaml("").replace("[1, 1, 1, 1]", "[1, 0, 1, 1]"));
        assert!(
            e.contains("input_rate_weights[1]: must be finite and > 0, got 0"),
            "{e}"
        );
        let e = error_of(&quad_yaml(
            "input_min: [7, -1, -1, -1]\ninput_max: [6, 1, 1, 1]\n",
        ));
        assert!(
            e.contains("input_min[0]: must not exceed input_max[0]"),
            "{e}"
        );
        let e = error_of(&quad_yaml("").replace("sample_time: 0.05", "sample_time: -1"));
        assert!(e.contains("sample_time: must be a positive number"), "{e}");
        let e = error_of(&quad_yaml("solver: { iterations: 0 }\n"));
        assert!(e.contains("solver.iterations: must be ≥ 1"), "{e}");
        let e = error_of(&quad_yaml("solver: { iteration: 5 }\n"));
        assert!(e.contains("unknown field `iteration`"), "{e}");
        let e = error_of(&quad_yaml("horizon: 5\n"));
        assert!(e.contains("unknown field `horizon`"), "{e}");
    }

    #[test]
    fn linear_models_are_checked() {
        let text = "model: { kind: linear, a: [[1, 0.1], [0, 1]], b: [[0], [0.1], [3]], c: [[1, 0]], time: discrete }\n\
                    sample_time: 0.1\nprediction_horizon: 10\ncontrol_horizon: 2\noutput_weights: [1]\ninput_rate_weights: [0.1]\n";
        assert!(error_of(text).contains("model.b: must have 2 rows (as A), got 3"));
        let ok = text.replace("[[0], [0.1], [3]]", "[[0], [0.1]]");
        let c = ControllerConfig::from_yaml(&ok, "lin.yaml").unwrap();
        assert_eq!(c.design().unwrap().n(), 2);
        let ragged = ok.replace("[[1, 0.1], [0, 1]]", "[[1, 0.1], [0]]");
        assert!(error_of(&ragged).contains("model.a[1]: row has 1 entries, row 0 has 2"));
    }
}
