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
//! # Constraints beyond the input box (method §2.4.3), all optional:
//! input_rate_max: [0.1, 0.03, 0.03, 0.01]  # hard |Δu_i| ≤ δ_i per sample (> 0, .inf = none)
//! output_limits:                           # soft, exact ℓ1 penalty
//!   min: [null, null, null, -0.05, -0.05, null]   # per constrained output; null/-.inf = none
//!   max: [null, null, null, 0.05, 0.05, null]
//!   window: [1, 20]                        # prediction steps j (default [1, NP])
//!   penalty: 1.0e3                         # ρ per unit of violation (default 1e3)
//!   # constrained_outputs: [[…]]           # C_c over the state (default: the model's C)
//! constraint_solver: { iterations: 200 }   # dual active-set cap (tolerance: relative, default per precision)
//! ```

use super::condense::{Design, Preconditioner, Problem};
use super::constraints::{
    check_input_rate_max, ConstraintDesign, ConstraintSpec, OutputLimits, DEFAULT_OUTPUT_PENALTY,
};
use super::model::{discretise_zoh, DiscreteModel};
use super::quadrotor;
use crate::controller::Settings;
use crate::fgm::FgmSettings;
use crate::plant::quadrotor::QuadrotorParams;
use crate::qp::QpSettings;
use crate::real::Real;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

pub mod budget;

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
    /// Hard input-rate bounds |u(k+i) − u(k+i−1)| ≤ δ over the control horizon, u(k−1)
    /// included (NU entries, > 0; `.inf` = none for that input). (The constraint fields are
    /// boxed to keep this struct, a variant of `ControllerSpec`, small.)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_rate_max: Option<Box<[f64]>>,
    /// Soft output limits over a window of the prediction horizon (method §2.4.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_limits: Option<Box<OutputLimitsConfig>>,
    /// Options of the constrained QP's solver (used with rate bounds or output limits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constraint_solver: Option<Box<ConstraintSolverConfig>>,
}

/// Soft output limits y_min ≤ y_c(k+j) ≤ y_max, j in `window`, with the exact penalty ρ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputLimitsConfig {
    /// C_c (rows over the plant state) defining the constrained outputs y_c = C_c x; the model's
    /// outputs (C_c = C, y_c = y) when omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constrained_outputs: Option<Vec<Vec<f64>>>,
    /// Lower limits, one per constrained output (`null` or `-.inf` = none); all none if omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<Vec<Option<f64>>>,
    /// Upper limits (`null` or `.inf` = none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<Vec<Option<f64>>>,
    /// Prediction steps [first, last], 1 ≤ first ≤ last ≤ NP; [1, NP] when omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<[usize; 2]>,
    /// Exact-penalty weight ρ > 0 (cost per unit of violation); 1e3 when omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub penalty: Option<f64>,
}

/// Options of the constrained QP's dual active-set solver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConstraintSolverConfig {
    /// Hard cap on active-set iterations (≥ 1).
    pub iterations: u32,
    /// Relative feasibility tolerance τ (> 0); the precision's default (1e-9 in f64, 1e-5 in
    /// f32) when omitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
}

impl Default for ConstraintSolverConfig {
    fn default() -> Self {
        Self {
            iterations: crate::qp::dual::DEFAULT_MAX_ITERATIONS,
            tolerance: None,
        }
    }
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
            input_rate_max: None,
            output_limits: None,
            constraint_solver: None,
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

    /// The constrained QP's solver settings (cold start; the caller chooses warm starts).
    pub fn qp_settings<R: Real>(&self) -> QpSettings<R> {
        let c = self
            .constraint_solver
            .as_deref()
            .cloned()
            .unwrap_or_default();
        let default = QpSettings::<R>::default();
        QpSettings {
            max_iterations: c.iterations,
            tolerance: c.tolerance.map_or(default.tolerance, R::from_f64),
            ..default
        }
    }

    /// The control law of this configuration: the FGM settings and, for a design with
    /// constraints, the constrained solve's (its warm start follows `solver.warm_start`).
    pub fn law<R: Real>(&self) -> crate::controller::LinearMpc<R> {
        crate::controller::LinearMpc::new(self.settings()).with_constrained(self.qp_settings())
    }

    /// The constraints beyond the input box as a design-level specification (`None` without
    /// rate bounds and output limits), for a controller designed from this configuration.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field.
    pub fn constraint_spec(&self, design: &Design) -> Result<Option<ConstraintSpec>, ConfigError> {
        self.spec_of(design)
            .map_err(|(field, message)| ConfigError {
                source: String::new(),
                field,
                message,
            })
    }

    /// The constrained QP's data for `design` (designed from this configuration); `None` when
    /// there are neither rate bounds nor output limits.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field.
    pub fn constraints(&self, design: &Design) -> Result<Option<ConstraintDesign>, ConfigError> {
        self.build_constraints(design)
            .map_err(|(field, message)| ConfigError {
                source: String::new(),
                field,
                message,
            })
    }

    fn build_constraints(
        &self,
        design: &Design,
    ) -> Result<Option<ConstraintDesign>, (String, String)> {
        let Some(spec) = self.spec_of(design)? else {
            return Ok(None);
        };
        let nu = design.problem.model.nu();
        if nu > crate::controller::MAX_INPUTS {
            let field = if self.input_rate_max.is_some() {
                "input_rate_max"
            } else {
                "output_limits"
            };
            return Err((
                field.into(),
                format!(
                    "constraints beyond the input box support at most {} inputs, the model has {nu}",
                    crate::controller::MAX_INPUTS
                ),
            ));
        }
        ConstraintDesign::new(design, &spec)
            .map(Some)
            .map_err(|e| (e.field, e.message))
    }

    fn spec_of(&self, design: &Design) -> Result<Option<ConstraintSpec>, (String, String)> {
        let err = |f: &str, m: String| Err((f.to_string(), m));
        if let Some(c) = &self.constraint_solver {
            if c.iterations == 0 {
                return err("constraint_solver.iterations", "must be ≥ 1, got 0".into());
            }
            if let Some(t) = c.tolerance {
                if !(t.is_finite() && t > 0.0) {
                    return err(
                        "constraint_solver.tolerance",
                        format!("must be finite and > 0, got {t}"),
                    );
                }
            }
        }
        if self.input_rate_max.is_none() && self.output_limits.is_none() {
            return Ok(None);
        }
        let p = &design.problem;
        let (nx, ny) = (p.model.nx(), p.model.ny());
        let input_rate_max = match &self.input_rate_max {
            None => None,
            Some(v) => Some(
                check_input_rate_max(v, &p.u_min, &p.u_max).map_err(|e| (e.field, e.message))?,
            ),
        };
        let output_limits = match &self.output_limits {
            None => None,
            Some(o) => {
                let map = match &o.constrained_outputs {
                    None => None,
                    Some(rows) => {
                        let c = matrix(rows, "output_limits.constrained_outputs")?;
                        if c.ncols() != nx {
                            return err(
                                "output_limits.constrained_outputs",
                                format!(
                                    "must have {nx} columns (one per plant state), got {}",
                                    c.ncols()
                                ),
                            );
                        }
                        Some(c)
                    }
                };
                let nyc = map.as_ref().map_or(ny, |c| c.nrows());
                let limits = |v: &Option<Vec<Option<f64>>>,
                              name: &str,
                              none: f64|
                 -> Result<DVector<f64>, (String, String)> {
                    match v {
                        None => Ok(DVector::from_element(nyc, none)),
                        Some(v) if v.len() != nyc => Err((
                            format!("output_limits.{name}"),
                            format!(
                                "must have {nyc} entries (one per constrained output), got {}",
                                v.len()
                            ),
                        )),
                        Some(v) => Ok(DVector::from_iterator(
                            nyc,
                            v.iter().map(|x| x.unwrap_or(none)),
                        )),
                    }
                };
                let min = limits(&o.min, "min", f64::NEG_INFINITY)?;
                let max = limits(&o.max, "max", f64::INFINITY)?;
                let window = o.window.unwrap_or([1, p.prediction_horizon]);
                Some(OutputLimits {
                    map,
                    min,
                    max,
                    window: (window[0], window[1]),
                    penalty: o.penalty.unwrap_or(DEFAULT_OUTPUT_PENALTY),
                })
            }
        };
        Ok(Some(ConstraintSpec {
            input_rate_max,
            output_limits,
        }))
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
        budget::check_solver(&self.solver)?;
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
                budget::DesignSize::of(&a, &b, &c, self, *time).check("model", 1)?;
                let m = match time {
                    TimeDomain::Continuous => discretise_zoh(&a, &b, &c, self.sample_time),
                    TimeDomain::Discrete => DiscreteModel { a, b, c },
                };
                (m, None, None)
            }
        };
        let (nu, ny) = (model.nu(), model.ny());
        budget::DesignSize::of(&model.a, &model.b, &model.c, self, TimeDomain::Discrete)
            .check("model", 1)?;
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
        let design = Design::new(problem, preconditioner)
            .map_err(|e| ("model".to_string(), e.to_string()))?;
        // The constraints are validated with the rest and travel with the design (its buffers
        // carry them to the controller).
        Ok(match self.build_constraints(&design)? {
            Some(c) => design.with_constraints(c),
            None => design,
        })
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

    const LIMITS: &str = "input_rate_max: [0.1, 0.03, 0.03, 0.01]\n\
                          output_limits:\n  min: [null, null, null, -0.05, -0.05, -.inf]\n  \
                          max: [null, null, null, 0.05, 0.05, .inf]\n  window: [2, 20]\n  penalty: 500\n\
                          constraint_solver: { iterations: 40 }\n";

    #[test]
    fn constraints_parse_design_and_round_trip() {
        let c = ControllerConfig::from_yaml(&quad_yaml(LIMITS), "q.yaml").unwrap();
        assert_eq!(
            c.input_rate_max.as_deref(),
            Some(&[0.1, 0.03, 0.03, 0.01][..])
        );
        let back = ControllerConfig::from_yaml(&c.to_yaml(), "round trip").unwrap();
        assert_eq!(back, c);
        let design = c.design().unwrap();
        let cons = c.constraints(&design).unwrap().unwrap();
        // 12 box rows, 8 rate rows, θ and φ over steps 2..20.
        assert_eq!((cons.hard_rows(), cons.m()), (20, 20 + 2 * 19));
        assert_eq!(c.qp_settings::<f32>().max_iterations, 40);
        assert_eq!(c.qp_settings::<f32>().tolerance, 1e-5);
        let spec = c.constraint_spec(&design).unwrap().unwrap();
        let limits = spec.output_limits.unwrap();
        assert_eq!((limits.window, limits.penalty), ((2, 20), 500.0));
        assert_eq!(limits.min[0], f64::NEG_INFINITY);
        // Defaults: window [1, NP], ρ = 1e3; nothing beyond the box without the fields.
        let c = ControllerConfig::from_yaml(
            &quad_yaml("output_limits: { max: [null, null, null, 0.05, 0.05, null] }\n"),
            "q.yaml",
        )
        .unwrap();
        let limits = c
            .constraint_spec(&design)
            .unwrap()
            .unwrap()
            .output_limits
            .unwrap();
        assert_eq!((limits.window, limits.penalty), ((1, 20), 1e3));
        let plain = ControllerConfig::quadrotor(SolverConfig::default());
        assert!(plain.constraints(&design).unwrap().is_none());
        assert!(!plain.to_yaml().contains("input_rate_max"));
    }

    #[test]
    fn constraint_errors_name_the_field() {
        let cases = [
            ("input_rate_max: [0.1, 0.03, 0.03]\n", "input_rate_max: must have 4 entries (one per input), got 3"),
            ("input_rate_max: [0.1, 0, 0.03, 0.01]\n", "input_rate_max[1]: must be > 0 (or .inf for none), got 0"),
            ("input_rate_max: [0.1, 1e-9, 0.03, 0.01]\n", "input_rate_max[1]: 0.000000001 cannot be met in f32"),
            ("output_limits: { min: [0, 0, 0, 0, 0] }\n", "output_limits.min: must have 6 entries (one per constrained output), got 5"),
            (
                "output_limits: { min: [null, null, null, 0.1, null, null], max: [null, null, null, 0.05, null, null] }\n",
                "output_limits.min[3]: must not exceed output_limits.max[3] (0.05), got 0.1",
            ),
            ("output_limits: { min: [.inf, null, null, null, null, null] }\n", "output_limits.min[0]: must be a number, −.inf or null, got inf"),
            ("output_limits: { max: [null, null, null, null, null, null] }\n", "output_limits: every limit is infinite or null"),
            ("output_limits: { max: [1, 1, 1, 1, 1, 1], window: [0, 5] }\n", "output_limits.window: must be [first, last] with 1 ≤ first ≤ last ≤ prediction_horizon (20), got [0, 5]"),
            ("output_limits: { max: [1, 1, 1, 1, 1, 1], window: [6, 5] }\n", "got [6, 5]"),
            ("output_limits: { max: [1, 1, 1, 1, 1, 1], window: [1, 21] }\n", "got [1, 21]"),
            ("output_limits: { max: [1, 1, 1, 1, 1, 1], penalty: 0 }\n", "output_limits.penalty: must be finite and > 0, got 0"),
            ("output_limits: { constrained_outputs: [[1, 0]], max: [1] }\n", "output_limits.constrained_outputs: must have 12 columns (one per plant state), got 2"),
            ("output_limits: { maximum: [1, 1, 1, 1, 1, 1] }\n", "unknown field `maximum`"),
            ("constraint_solver: { iterations: 0 }\ninput_rate_max: [1, 1, 1, 1]\n", "constraint_solver.iterations: must be ≥ 1, got 0"),
            ("constraint_solver: { tolerance: -1 }\n", "constraint_solver.tolerance: must be finite and > 0, got -1"),
        ];
        for (extra, expected) in cases {
            let e = error_of(&quad_yaml(extra));
            assert!(e.contains(expected), "{extra}: {e}");
        }
        // A limit on the position of a double integrator at step 1 cannot be influenced by u(k).
        let text = "model: { kind: linear, a: [[1, 0.1], [0, 1]], b: [[0], [0.1]], c: [[1, 0]], time: discrete }\n\
                    sample_time: 0.1\nprediction_horizon: 10\ncontrol_horizon: 2\noutput_weights: [1]\ninput_rate_weights: [0.1]\n\
                    input_min: [-1]\ninput_max: [1]\noutput_limits: { max: [1], window: [1, 1] }\n";
        let e = error_of(text);
        assert!(e.contains("output_limits.window: constrained output 0 does not depend on any move within steps 1..1"), "{e}");
        // More inputs than the constrained step forms on its stack (MAX_INPUTS = 16).
        let b_row = format!("[{}]", vec!["1"; 17].join(", "));
        let wide = format!(
            "model: {{ kind: linear, a: [[0.5]], b: [{b_row}], c: [[1]], time: discrete }}\n\
             sample_time: 0.1\nprediction_horizon: 2\ncontrol_horizon: 1\noutput_weights: [1]\n\
             input_rate_weights: [{}]\ninput_rate_max: [{}]\n",
            vec!["1"; 17].join(", "),
            vec!["1"; 17].join(", ")
        );
        let e = error_of(&wide);
        assert!(e.contains("input_rate_max: constraints beyond the input box support at most 16 inputs, the model has 17"), "{e}");
        assert!(
            ControllerConfig::from_yaml(&text.replace("[1, 1] }", "[1, 2] }"), "lin.yaml").is_ok()
        );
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
