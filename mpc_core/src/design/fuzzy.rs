//! Offline design of the fuzzy multi-model MPC (paper Section VI, method §3.3): fuzzy c-means
//! centres, local linearisations, triangular memberships, one condensed QP per local model
//! split into its tracking and move-penalty parts, and the plain runtime data
//! ([`FuzzyBuffers`] → [`crate::fuzzy::FuzzyData`]).
//!
//! **The pH design (method §3.2–3.3).**
//! - *Operating data*: the steady-state titration curve over the whole input range
//!   `0 ≤ qB ≤ 0.5`, in the plane (qB, pH) normalised to the unit square and resampled at equal
//!   arc length ([`ph_operating_data`]). Uniform samples in qB would give the steep part of the
//!   curve (pH 4.2 → 6.4 within 0.05 L/min) a handful of points and no centre; equal arc length
//!   weighs every part of the curve by how much it moves the operating point.
//! - *Centres*: [`fuzzy_c_means`] with fuzzifier 2 and a deterministic start (data points at
//!   evenly spaced indices); the centres' qB coordinates are the operating points.
//! - *Local models*: the Jacobians of eqs 42–45 at each centre's steady state, discretised by ZOH
//!   at Ts = 0.5 min (the ODE's time unit is the minute). In the velocity form (method §2.1) the
//!   operating point's offsets cancel, so every local model takes the same measured Δx and y.
//! - *Scheduling variable*: the pH, taken as `φ = (1 − α)·pH(k) + α·pHʳ` with α = ½, the
//!   midpoint of the move about to be made. The plant's nonlinearity sits almost entirely in the
//!   output map (the state matrix is `−(qA+qB)/V·I` everywhere), so the pH is what tells which
//!   linearisation is valid. Scheduling on the measured pH alone (α = 0, the classical choice)
//!   uses the gain where the move starts, which for a move into the steep part is far too low:
//!   7.3 → 5.5 then overshoots by 68 % of the step; at α = ½ the overshoot is 34 %, at α = 1 7 %
//!   but with twice the IAE on the large steps (measured with [`crate::sim::closed_loop`]).
//! - *Memberships*: triangles peaking at each centre's steady-state pH, feet at the neighbouring
//!   peaks, shoulders beyond the outer ones: a partition of unity (eq 39), normalised anyway.
//! - *Move weight (eqs 46–47)*: `λʲ = ωʲ · gainⱼ²` exactly as method §3.3, `gainⱼ = Cⱼ(I − Aⱼ)⁻¹Bⱼ`.
//!   The paper gives no output weight; only its ratio to λ matters, and we use Q_y = 10 (with
//!   Q_y = 1 both the fuzzy and a single linear MPC are so cautious that the plant's
//!   nonlinearity hardly shows). [`FuzzyConfig::rate_weight_scale`] ρ (λ = ωʲ ρ gainⱼ², default
//!   1) stays available for tuning; Q_y = 10, ρ = 1 has the same minimiser as Q_y = 1, ρ = 0.1.

use super::bounds::{iteration_bound, spectrum};
use super::condense::{Design, DesignError, Preconditioner, Problem};
use super::model::{discretise_zoh, DiscreteModel};
use super::predict::move_difference_matrix;
use crate::controller::Settings;
use crate::fgm::SetupError;
use crate::fuzzy::{
    fuzzy_state_len, fuzzy_workspace_len, FuzzyController, FuzzyData, FuzzyParts, FuzzyReport,
    FuzzyState, FuzzyWorkspace,
};
use crate::plant::ph::{self, PhParams};
use crate::real::Real;
use nalgebra::{DMatrix, DVector};

/// Why a fuzzy design was refused. Each variant names the field or the model.
#[derive(Clone, Debug, PartialEq)]
pub enum FuzzyDesignError {
    /// `centres` has the wrong number of entries.
    CentreCount {
        /// Models requested.
        expected: usize,
        /// Centres given.
        got: usize,
    },
    /// A centre lies outside the input range (or is not finite).
    CentreOutOfRange {
        /// Index into `centres`.
        index: usize,
        /// Its value.
        value: f64,
        /// Input range.
        min: f64,
        /// Input range.
        max: f64,
    },
    /// The memberships are not a monotone partition (the rule broken is named).
    Membership(String),
    /// `I − Aⱼ` is singular, so the local gain of eq 47 does not exist.
    SingularGain {
        /// Model index j.
        model: usize,
        /// Smallest singular value of `I − Aⱼ` relative to the largest.
        relative_singular_value: f64,
    },
    /// The output-tracking Hessian `H₀` of a model is not positive definite (its move penalty
    /// could vanish with its validity).
    TrackingHessianSingular {
        /// Model index j.
        model: usize,
        /// λmin of the scaled `H₀`.
        convexity: f64,
    },
    /// The condensing of one local model failed.
    Design {
        /// Model index j.
        model: usize,
        /// The error.
        error: DesignError,
    },
    /// Any other bad field (named in the text).
    Invalid(String),
}

impl core::fmt::Display for FuzzyDesignError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::CentreCount { expected, got } => {
                write!(
                    f,
                    "centres: need {expected} entries (one per model), got {got}"
                )
            }
            Self::CentreOutOfRange {
                index,
                value,
                min,
                max,
            } => write!(
                f,
                "centres[{index}] = {value} lies outside the input range [{min}, {max}]"
            ),
            Self::Membership(s) => write!(f, "memberships: {s}"),
            Self::SingularGain {
                model,
                relative_singular_value,
            } => write!(
                f,
                "model {model}: I − A is singular (σmin/σmax = {relative_singular_value:e}), so \
                 gain = C (I − A)⁻¹ B (eq 47) is undefined"
            ),
            Self::TrackingHessianSingular { model, convexity } => write!(
                f,
                "model {model}: the tracking Hessian H₀ is not positive definite (λmin = \
                 {convexity:e}); need prediction_horizon ≥ control_horizon and C B ≠ 0"
            ),
            Self::Design { model, error } => write!(f, "model {model}: {error}"),
            Self::Invalid(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for FuzzyDesignError {}

/// Result of [`fuzzy_c_means`].
#[derive(Clone, Debug, PartialEq)]
pub struct ClusterResult {
    /// Cluster centres (each of the data's dimension), in the order of the deterministic start.
    pub centres: Vec<Vec<f64>>,
    /// Iterations run.
    pub iterations: usize,
    /// Final objective Σᵢ Σₖ uᵢₖ^q ‖xₖ − cᵢ‖².
    pub objective: f64,
}

/// Fuzzy c-means (Bezdek): minimises Σᵢ Σₖ uᵢₖ^q ‖xₖ − cᵢ‖² over memberships (Σᵢ uᵢₖ = 1) and
/// centres by alternating the two closed-form updates, from the deterministic start
/// `cᵢ = x[(2i+1)·N/(2c)]`, until no centre moves by more than `tolerance` (∞-norm).
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] for fewer data points than clusters, mixed dimensions,
/// non-finite data, `fuzzifier ≤ 1` or no convergence within `max_iterations`.
pub fn fuzzy_c_means(
    data: &[Vec<f64>],
    clusters: usize,
    fuzzifier: f64,
    max_iterations: usize,
    tolerance: f64,
) -> Result<ClusterResult, FuzzyDesignError> {
    let invalid = |s: &str| Err(FuzzyDesignError::Invalid(format!("fuzzy c-means: {s}")));
    let n = data.len();
    if clusters == 0 || n < clusters {
        return invalid("need at least as many data points as clusters (≥ 1)");
    }
    let dim = data[0].len();
    if dim == 0
        || data
            .iter()
            .any(|x| x.len() != dim || x.iter().any(|v| !v.is_finite()))
    {
        return invalid("data points must be finite and of one dimension");
    }
    if !(fuzzifier > 1.0 && fuzzifier.is_finite()) {
        return invalid("fuzzifier must be > 1");
    }
    let mut centres: Vec<Vec<f64>> = (0..clusters)
        .map(|i| data[(2 * i + 1) * n / (2 * clusters)].clone())
        .collect();
    let exponent = 2.0 / (fuzzifier - 1.0);
    let mut u = vec![vec![0.0; n]; clusters];
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    for iteration in 1..=max_iterations {
        for k in 0..n {
            let d: Vec<f64> = centres.iter().map(|c| dist2(&data[k], c)).collect();
            if let Some(hit) = d.iter().position(|&v| v == 0.0) {
                for (i, row) in u.iter_mut().enumerate() {
                    row[k] = if i == hit { 1.0 } else { 0.0 };
                }
                continue;
            }
            for i in 0..clusters {
                // uᵢₖ = 1 / Σₗ (dᵢₖ/dₗₖ)^(2/(q−1)), with squared distances: exponent halves.
                let s: f64 = d.iter().map(|&dl| (d[i] / dl).powf(exponent / 2.0)).sum();
                u[i][k] = 1.0 / s;
            }
        }
        let mut largest_move: f64 = 0.0;
        for i in 0..clusters {
            let weights: Vec<f64> = u[i].iter().map(|v| v.powf(fuzzifier)).collect();
            let total: f64 = weights.iter().sum();
            if total <= 0.0 {
                return invalid("a cluster lost all its data (duplicate start points?)");
            }
            let new: Vec<f64> = (0..dim)
                .map(|j| (0..n).map(|k| weights[k] * data[k][j]).sum::<f64>() / total)
                .collect();
            for (a, b) in new.iter().zip(&centres[i]) {
                largest_move = largest_move.max((a - b).abs());
            }
            centres[i] = new;
        }
        if largest_move <= tolerance {
            let objective = (0..clusters)
                .map(|i| {
                    (0..n)
                        .map(|k| u[i][k].powf(fuzzifier) * dist2(&data[k], &centres[i]))
                        .sum::<f64>()
                })
                .sum();
            return Ok(ClusterResult {
                centres,
                iterations: iteration,
                objective,
            });
        }
    }
    invalid("no convergence within max_iterations")
}

/// Triangular memberships over the scheduling variable (left foot, peak, right foot per model).
#[derive(Clone, Debug, PartialEq)]
pub struct Memberships {
    /// Left feet (= peak for the left shoulder).
    pub left: Vec<f64>,
    /// Peaks, strictly increasing.
    pub peak: Vec<f64>,
    /// Right feet (= peak for the right shoulder).
    pub right: Vec<f64>,
}

impl Memberships {
    /// The standard partition of unity on sorted `peaks`: feet at the neighbouring peaks,
    /// shoulders at both ends.
    ///
    /// # Errors
    /// [`FuzzyDesignError::Membership`] if the peaks are not finite and strictly increasing.
    pub fn partition(peaks: &[f64]) -> Result<Self, FuzzyDesignError> {
        let m = peaks.len();
        let s = Self {
            left: (0..m).map(|j| peaks[j.saturating_sub(1)]).collect(),
            peak: peaks.to_vec(),
            right: (0..m)
                .map(|j| peaks[(j + 1).min(m.saturating_sub(1))])
                .collect(),
        };
        s.check()?;
        Ok(s)
    }

    /// Checks the partition rules of [`crate::fuzzy::check_memberships`] and says which model
    /// breaks them.
    ///
    /// # Errors
    /// [`FuzzyDesignError::Membership`] naming the model.
    pub fn check(&self) -> Result<(), FuzzyDesignError> {
        let m = self.peak.len();
        if m == 0 || self.left.len() != m || self.right.len() != m {
            return Err(FuzzyDesignError::Membership(
                "left, peak and right need one entry per model".into(),
            ));
        }
        for j in 0..m {
            if let Err(e) = crate::fuzzy::check_memberships(
                &self.left[j.saturating_sub(1)..=j],
                &self.peak[j.saturating_sub(1)..=j],
                &self.right[j.saturating_sub(1)..=j],
            ) {
                return Err(FuzzyDesignError::Membership(format!(
                    "model {j} (left {}, peak {}, right {}): {e}",
                    self.left[j], self.peak[j], self.right[j]
                )));
            }
        }
        Ok(())
    }

    /// Normalised validities at `phi` (host convenience over [`crate::fuzzy::validities`]).
    pub fn validities(&self, phi: f64) -> Vec<f64> {
        let mut out = vec![0.0; self.peak.len()];
        crate::fuzzy::validities(phi, &self.left, &self.peak, &self.right, &mut out);
        out
    }
}

/// `gain = C (I − A)⁻¹ B` of eq 47 (NY × NU), the local model's steady-state gain.
///
/// # Errors
/// [`FuzzyDesignError::SingularGain`] (reported as model `model`) when `I − A` is singular to
/// working precision (σmin/σmax < 1e-12), e.g. for a model with an integrator.
pub fn local_gain(model: &DiscreteModel, index: usize) -> Result<DMatrix<f64>, FuzzyDesignError> {
    let nx = model.nx();
    let i_minus_a = DMatrix::identity(nx, nx) - &model.a;
    let sv = i_minus_a.clone().singular_values();
    let (lo, hi) = (sv.min(), sv.max());
    let relative = if hi > 0.0 { lo / hi } else { 0.0 };
    if relative.is_nan() || relative < 1e-12 {
        return Err(FuzzyDesignError::SingularGain {
            model: index,
            relative_singular_value: relative,
        });
    }
    let solved = i_minus_a
        .lu()
        .solve(&model.b)
        .ok_or(FuzzyDesignError::SingularGain {
            model: index,
            relative_singular_value: relative,
        })?;
    Ok(&model.c * solved)
}

/// MPC settings shared by all local models.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FuzzyConfig {
    /// Number of local models m (the paper: 6).
    pub models: usize,
    /// Np.
    pub prediction_horizon: usize,
    /// Nc.
    pub control_horizon: usize,
    /// Output weight Q_y (diagonal, NY entries).
    pub output_weights: Vec<f64>,
    /// ρ in `λʲ = ωʲ ρ gainⱼ²` (eq 46 has ρ = 1).
    pub rate_weight_scale: f64,
    /// Operating points (input values, one per model, increasing); `None`: fuzzy c-means.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centres: Option<Vec<f64>>,
    /// α of the scheduling variable `φ = (1 − α)·y + α·yʳ` (see [`crate::fuzzy`]).
    pub schedule_reference_weight: f64,
}

impl Default for FuzzyConfig {
    /// Six models, Np = Nc = 10 (5 min ahead at Ts = 30 s), Q = 10, ρ = 1,
    /// centres from fuzzy c-means, scheduling on the midpoint α = ½ (see the module docs).
    fn default() -> Self {
        Self {
            models: 6,
            prediction_horizon: 10,
            control_horizon: 10,
            output_weights: vec![10.0],
            rate_weight_scale: 1.0,
            centres: None,
            schedule_reference_weight: 0.5,
        }
    }
}

/// One local model's designed QP, split as `H(λ) = H₀ + λ M` (all unscaled in U, f64).
#[derive(Clone, Debug)]
pub struct LocalDesign {
    /// The local discrete model (A, B, C).
    pub model: DiscreteModel,
    /// Operating point: input value.
    pub operating_input: f64,
    /// Operating point: scheduling value (the membership peak).
    pub operating_schedule: f64,
    /// gain = C (I − A)⁻¹ B (eq 47, first output and input).
    pub gain: f64,
    /// `w = ρ gain²`: λ at validity 1.
    pub rate_weight: f64,
    /// The full design at `λ = w` (validity 1), for reports and the baseline.
    pub nominal: Design,
    /// `D H₀ D`.
    pub hessian_base: DMatrix<f64>,
    /// `D M D`.
    pub hessian_rate: DMatrix<f64>,
    /// `P₀` (unscaled, n × NU).
    pub input_gain_base: DMatrix<f64>,
    /// `P_M` (unscaled, n × NU).
    pub input_gain_rate: DMatrix<f64>,
    /// (λmin, λmax) of `D H₀ D`.
    pub spectrum_base: (f64, f64),
    /// (λmin, λmax) of `D M D`.
    pub spectrum_rate: (f64, f64),
}

impl LocalDesign {
    /// The FGM's bounds (Lh(λ), μ(λ)) at validity `omega` (Weyl, see [`crate::fuzzy`]).
    pub fn bounds_at(&self, omega: f64) -> (f64, f64) {
        let lambda = omega * self.rate_weight;
        (
            self.spectrum_base.1 + lambda * self.spectrum_rate.1,
            self.spectrum_base.0 + lambda * self.spectrum_rate.0,
        )
    }

    /// Certified cold-start iterations for suboptimality `epsilon` at validity `omega` (method §2.6
    /// with the bounds of [`Self::bounds_at`]), if the box is bounded.
    pub fn certified_iterations(&self, omega: f64, epsilon: f64) -> Option<u64> {
        let (l, mu) = self.bounds_at(omega);
        let p = &self.nominal.problem;
        let nu = p.model.nu();
        let d = &self.nominal.scaling;
        let r2: f64 = (0..d.len())
            .map(|i| ((p.u_max[i % nu] - p.u_min[i % nu]) / d[i]).powi(2))
            .sum();
        r2.is_finite()
            .then(|| iteration_bound(l, mu, 0.5 * l * r2, epsilon))
    }
}

/// A designed fuzzy controller.
#[derive(Clone, Debug)]
pub struct FuzzyDesign {
    /// Local models in increasing order of their scheduling value.
    pub locals: Vec<LocalDesign>,
    /// Memberships over the scheduling variable.
    pub memberships: Memberships,
    /// Index of the measured output that schedules.
    pub schedule_output: usize,
    /// The configuration.
    pub config: FuzzyConfig,
    /// Input bounds (NU).
    pub u_min: DVector<f64>,
    /// Input bounds (NU).
    pub u_max: DVector<f64>,
    /// Reference envelope (NY).
    pub reference_min: DVector<f64>,
    /// Reference envelope (NY).
    pub reference_max: DVector<f64>,
}

/// Local models, memberships and bounds from which [`FuzzyDesign::new`] builds the design.
#[derive(Clone, Debug)]
pub struct LocalModels {
    /// `(model, operating input)` per local model, in the memberships' order.
    pub models: Vec<(DiscreteModel, f64)>,
    /// Memberships over the scheduling output.
    pub memberships: Memberships,
    /// Index of the scheduling output.
    pub schedule_output: usize,
    /// Input bounds.
    pub u_min: DVector<f64>,
    /// Input bounds.
    pub u_max: DVector<f64>,
    /// Reference envelope.
    pub reference_min: DVector<f64>,
    /// Reference envelope.
    pub reference_max: DVector<f64>,
}

impl FuzzyDesign {
    /// Designs every local QP: checks the memberships, computes gainⱼ (eq 47), condenses at
    /// `λ = ρ gainⱼ²`, and splits the Hessian into its tracking and move-penalty parts.
    ///
    /// # Errors
    /// [`FuzzyDesignError`] naming the model or field: bad memberships, a singular `I − A`, a
    /// failed condensing, or a tracking Hessian that is not positive definite.
    pub fn new(
        locals: LocalModels,
        config: FuzzyConfig,
        preconditioner: Preconditioner,
    ) -> Result<Self, FuzzyDesignError> {
        let m = locals.models.len();
        if m == 0 || m != locals.memberships.peak.len() || m != config.models {
            return Err(FuzzyDesignError::Invalid(format!(
                "models: {} configured, {} local models, {} memberships",
                config.models,
                m,
                locals.memberships.peak.len()
            )));
        }
        if !(0.0..=1.0).contains(&config.schedule_reference_weight) {
            return Err(FuzzyDesignError::Invalid(format!(
                "schedule_reference_weight: must lie in [0, 1], got {}",
                config.schedule_reference_weight
            )));
        }
        if !(config.rate_weight_scale > 0.0 && config.rate_weight_scale.is_finite()) {
            return Err(FuzzyDesignError::Invalid(format!(
                "rate_weight_scale: must be finite and > 0, got {}",
                config.rate_weight_scale
            )));
        }
        locals.memberships.check()?;
        let mut designed = Vec::with_capacity(m);
        for (j, (model, operating_input)) in locals.models.iter().enumerate() {
            let (nu, ny) = (model.nu(), model.ny());
            let gain = local_gain(model, j)?[(0, 0)];
            let rate_weight = config.rate_weight_scale * gain * gain;
            let problem = Problem {
                model: model.clone(),
                prediction_horizon: config.prediction_horizon,
                control_horizon: config.control_horizon,
                output_weight: DMatrix::from_diagonal(&DVector::from_row_slice(
                    &config.output_weights,
                )),
                input_rate_weight: DMatrix::identity(nu, nu) * rate_weight,
                u_min: locals.u_min.clone(),
                u_max: locals.u_max.clone(),
                reference_min: locals.reference_min.clone(),
                reference_max: locals.reference_max.clone(),
            };
            if config.output_weights.len() != ny {
                return Err(FuzzyDesignError::Invalid(format!(
                    "output_weights: need {ny} entries, got {}",
                    config.output_weights.len()
                )));
            }
            let nominal = Design::new(problem, preconditioner)
                .map_err(|error| FuzzyDesignError::Design { model: j, error })?;
            let t_inv = move_difference_matrix(nu, config.control_horizon);
            // The unit move penalty in U: M = T⁻ᵀ · 2 I · T⁻¹ (cost ½ Uᵀ H U, method §2.3).
            let rate_u = t_inv.transpose() * &t_inv * 2.0;
            let base_u = &nominal.hessian_u - &rate_u * rate_weight;
            let d = DMatrix::from_diagonal(&nominal.scaling);
            let hessian_base = symmetric(&d * &base_u * &d);
            let hessian_rate = symmetric(&d * &rate_u * &d);
            let spectrum_base = spectrum(&hessian_base);
            let spectrum_rate = spectrum(&hessian_rate);
            if spectrum_base.0.is_nan() || spectrum_base.0 <= 0.0 {
                return Err(FuzzyDesignError::TrackingHessianSingular {
                    model: j,
                    convexity: spectrum_base.0,
                });
            }
            let n = nominal.n();
            let stacked = DMatrix::from_fn(n, nu, |i, k| if i % nu == k { 1.0 } else { 0.0 });
            designed.push(LocalDesign {
                model: model.clone(),
                operating_input: *operating_input,
                operating_schedule: locals.memberships.peak[j],
                gain,
                rate_weight,
                input_gain_base: -(&base_u * &stacked),
                input_gain_rate: -(&rate_u * &stacked),
                nominal,
                hessian_base,
                hessian_rate,
                spectrum_base,
                spectrum_rate,
            });
        }
        Ok(Self {
            locals: designed,
            memberships: locals.memberships,
            schedule_output: locals.schedule_output,
            config,
            u_min: locals.u_min,
            u_max: locals.u_max,
            reference_min: locals.reference_min,
            reference_max: locals.reference_max,
        })
    }

    /// Decision variables per model.
    pub fn n(&self) -> usize {
        self.locals[0].nominal.n()
    }

    /// The runtime data in precision `R` (owned; borrow with [`FuzzyBuffers::data`]).
    pub fn buffers<R: Real>(&self) -> FuzzyBuffers<R> {
        let first = &self.locals[0].nominal.problem.model;
        let (nx, nu, ny) = (first.nx(), first.nu(), first.ny());
        let r = |v: f64| R::from_f64(v);
        let mut b = FuzzyBuffers {
            nx,
            nu,
            ny,
            nc: self.config.control_horizon,
            models: self.locals.len(),
            schedule_output: self.schedule_output,
            schedule_reference_weight: r(self.config.schedule_reference_weight),
            membership_left: self.memberships.left.iter().map(|v| r(*v)).collect(),
            membership_peak: self.memberships.peak.iter().map(|v| r(*v)).collect(),
            membership_right: self.memberships.right.iter().map(|v| r(*v)).collect(),
            u_min: self.u_min.iter().map(|v| r(*v)).collect(),
            u_max: self.u_max.iter().map(|v| r(*v)).collect(),
            reference_min: self.reference_min.iter().map(|v| r(*v)).collect(),
            reference_max: self.reference_max.iter().map(|v| r(*v)).collect(),
            ..FuzzyBuffers::default()
        };
        for l in &self.locals {
            let d = &l.nominal.scaling;
            let push_rows = |out: &mut Vec<R>, m: &DMatrix<f64>, scale_rows: bool| {
                for i in 0..m.nrows() {
                    for j in 0..m.ncols() {
                        let s = if scale_rows { d[i] } else { 1.0 };
                        out.push(r(s * m[(i, j)]));
                    }
                }
            };
            push_rows(&mut b.hessian_base, &l.hessian_base, false);
            push_rows(&mut b.hessian_rate, &l.hessian_rate, false);
            // The bounds are rounded outward (L up, μ down) so f32 data stays conservative.
            let widen = 1.0 + 8.0 * R::EPSILON.to_f64();
            b.lipschitz_base.push(r(l.spectrum_base.1 * widen));
            b.lipschitz_rate.push(r(l.spectrum_rate.1 * widen));
            b.convexity_base.push(r(l.spectrum_base.0 / widen));
            b.convexity_rate
                .push(r((l.spectrum_rate.0 / widen).max(0.0)));
            b.rate_weight.push(r(l.rate_weight));
            push_rows(&mut b.state_gain, &l.nominal.state_gain_u, true);
            push_rows(&mut b.error_gain, &l.nominal.error_gain_u, true);
            push_rows(&mut b.input_gain_base, &l.input_gain_base, true);
            push_rows(&mut b.input_gain_rate, &l.input_gain_rate, true);
            for i in 0..d.len() {
                b.scaling.push(r(d[i]));
                b.lower.push(r(self.u_min[i % nu] / d[i]));
                b.upper.push(r(self.u_max[i % nu] / d[i]));
            }
        }
        b
    }

    /// Bytes of constants by the paper's eq 48, `m · n_b · Np · no · (Np·no + ns + Nc·ni)`,
    /// with `ns` the plant's states.
    pub fn paper_memory_bytes(&self, bytes_per_number: usize) -> usize {
        let model = &self.locals[0].model;
        let (ns, ni, no) = (model.nx(), model.nu(), model.ny());
        let (np, nc) = (self.config.prediction_horizon, self.config.control_horizon);
        self.locals.len() * bytes_per_number * np * no * (np * no + ns + nc * ni)
    }
}

fn symmetric(m: DMatrix<f64>) -> DMatrix<f64> {
    let t = m.transpose();
    (m + t) * 0.5
}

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
        })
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
        ]
        .iter()
        .map(|v| v.len())
        .sum()
    }

    /// Scalars of mutable data (RAM): the state plus one workspace.
    pub fn mutable_len(&self) -> usize {
        let n = self.nc * self.nu;
        fuzzy_state_len(self.nx, self.nu, self.models, n)
            + fuzzy_workspace_len(self.nx, self.nu, self.ny, n)
    }
}

/// A fuzzy controller owning its state and workspace on the host.
pub struct HostFuzzy<'a, R> {
    /// Data and settings.
    pub controller: FuzzyController<'a, R>,
    /// Previous input and state, validities, warm starts.
    pub state: FuzzyState<R, Vec<R>>,
    /// Scratch.
    pub work: FuzzyWorkspace<R, Vec<R>>,
}

impl<'a, R: Real> HostFuzzy<'a, R> {
    /// Builds a controller whose previous input is `u_initial`.
    ///
    /// # Errors
    /// [`SetupError`] from the data checks or a bad `u_initial`.
    pub fn new(
        buffers: &'a FuzzyBuffers<R>,
        settings: Settings<R>,
        u_initial: &[R],
    ) -> Result<Self, SetupError> {
        let data = buffers.data()?;
        let n = data.n();
        let p = *data.parts();
        let state = FuzzyState::new(
            &data,
            vec![R::ZERO; fuzzy_state_len(p.nx, p.nu, p.models, n)],
            u_initial,
        )?;
        let work = FuzzyWorkspace::new(
            &data,
            vec![R::ZERO; fuzzy_workspace_len(p.nx, p.nu, p.ny, n)],
        )?;
        Ok(Self {
            controller: FuzzyController::new(data, settings),
            state,
            work,
        })
    }

    /// One control step; afterwards [`Self::input`] is u(k).
    pub fn step(&mut self, x: &[R], y: &[R], reference: &[R]) -> FuzzyReport {
        self.controller
            .step(&mut self.state, &mut self.work, x, y, reference)
    }

    /// The input applied last.
    pub fn input(&self) -> &[R] {
        self.state.input()
    }

    /// The validities of the last step.
    pub fn validities(&self) -> &[R] {
        self.state.validities()
    }
}

/// The pH plant's steady-state operating data over the input range: `samples` points of the
/// titration curve in the unit square (qB/range, (pH − pH_min)/(pH_max − pH_min)), equally
/// spaced in arc length (see the module docs).
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] if the titration curve cannot be evaluated or `samples < 2`.
pub fn ph_operating_data(
    params: &PhParams,
    samples: usize,
) -> Result<Vec<Vec<f64>>, FuzzyDesignError> {
    if samples < 2 {
        return Err(FuzzyDesignError::Invalid("samples: need ≥ 2".into()));
    }
    let (lo, hi) = (params.base_flow_min, params.base_flow_max);
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(FuzzyDesignError::Invalid(format!(
            "base flow range [{lo}, {hi}] is empty or not finite"
        )));
    }
    let titration = |q: f64| {
        params
            .titration(q)
            .ok_or_else(|| FuzzyDesignError::Invalid(format!("titration at qB = {q} failed")))
    };
    // A fine polyline (≈ 1e-4 L/min steps) resolves the steep part's arc length to < 0.1 %.
    let fine = 4000;
    let mut curve = Vec::with_capacity(fine + 1);
    for i in 0..=fine {
        let q = lo + (hi - lo) * i as f64 / fine as f64;
        curve.push((q, titration(q)?));
    }
    let (p_lo, p_hi) = (curve[0].1, curve[fine].1);
    let normal = |(q, p): (f64, f64)| [(q - lo) / (hi - lo), (p - p_lo) / (p_hi - p_lo)];
    let mut arc = vec![0.0];
    for w in curve.windows(2) {
        let (a, b) = (normal(w[0]), normal(w[1]));
        arc.push(arc.last().copied().unwrap_or(0.0) + (b[0] - a[0]).hypot(b[1] - a[1]));
    }
    let total = arc[fine];
    let mut out = Vec::with_capacity(samples);
    let mut seg = 0;
    for k in 0..samples {
        let s = total * k as f64 / (samples - 1) as f64;
        while seg + 1 < fine && arc[seg + 1] < s {
            seg += 1;
        }
        let t = ((s - arc[seg]) / (arc[seg + 1] - arc[seg])).clamp(0.0, 1.0);
        let (a, b) = (normal(curve[seg]), normal(curve[seg + 1]));
        out.push(vec![a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
    }
    Ok(out)
}

/// Operating points of the pH plant (qB, L/min, increasing): fuzzy c-means of
/// [`ph_operating_data`] (201 points, fuzzifier 2), the centres' qB coordinates.
///
/// # Errors
/// As [`ph_operating_data`] and [`fuzzy_c_means`].
pub fn ph_centres(params: &PhParams, models: usize) -> Result<Vec<f64>, FuzzyDesignError> {
    let data = ph_operating_data(params, 201)?;
    let result = fuzzy_c_means(&data, models, 2.0, 10_000, 1e-12)?;
    let (lo, hi) = (params.base_flow_min, params.base_flow_max);
    let mut centres: Vec<f64> = result
        .centres
        .iter()
        .map(|c| lo + c[0] * (hi - lo))
        .collect();
    centres.sort_by(f64::total_cmp);
    Ok(centres)
}

/// The pH plant linearised at the steady state of base flow `qb` and discretised by ZOH at
/// Ts (in minutes): `A = e^{−(qA+qB)Ts/V} I`, `B` from `∂f/∂qB`, `C = ∂pH/∂x`.
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] if the steady state or pH cannot be computed at `qb`.
pub fn ph_local_model(params: &PhParams, qb: f64) -> Result<DiscreteModel, FuzzyDesignError> {
    let fail = || FuzzyDesignError::Invalid(format!("pH plant: no steady state at qB = {qb}"));
    let x = params.steady_state(qb).ok_or_else(fail)?;
    let (_, grad) = params.ph_and_gradient(&x).ok_or_else(fail)?;
    let ja = params.jacobian_state(qb);
    let jb = params.jacobian_input(&x);
    let a = DMatrix::from_fn(ph::NX, ph::NX, |i, j| ja[i][j]);
    let b = DMatrix::from_fn(ph::NX, 1, |i, _| jb[i]);
    let c = DMatrix::from_fn(1, ph::NX, |_, j| grad[j]);
    Ok(discretise_zoh(&a, &b, &c, params.sample_time_min()))
}

/// The reference envelope of the pH controllers: the titration values at the input bounds.
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] if the titration curve cannot be evaluated.
pub fn ph_reference_envelope(params: &PhParams) -> Result<(f64, f64), FuzzyDesignError> {
    let t = |q| {
        params
            .titration(q)
            .ok_or_else(|| FuzzyDesignError::Invalid(format!("titration at qB = {q} failed")))
    };
    Ok((t(params.base_flow_min)?, t(params.base_flow_max)?))
}

/// The fuzzy pH controller of method §3.3: centres (given or from fuzzy c-means), local models,
/// memberships on the measured pH, local QPs.
///
/// # Errors
/// [`FuzzyDesignError::CentreCount`] / [`FuzzyDesignError::CentreOutOfRange`] for given centres
/// that do not fit, [`FuzzyDesignError::Membership`] if two centres give the same pH (not
/// increasing), and the errors of [`FuzzyDesign::new`].
pub fn ph_fuzzy_design(
    params: &PhParams,
    config: FuzzyConfig,
    preconditioner: Preconditioner,
) -> Result<FuzzyDesign, FuzzyDesignError> {
    let centres = match &config.centres {
        Some(c) => c.clone(),
        None => ph_centres(params, config.models)?,
    };
    if centres.len() != config.models {
        return Err(FuzzyDesignError::CentreCount {
            expected: config.models,
            got: centres.len(),
        });
    }
    let (lo, hi) = (params.base_flow_min, params.base_flow_max);
    for (index, &value) in centres.iter().enumerate() {
        if !(value >= lo && value <= hi) {
            return Err(FuzzyDesignError::CentreOutOfRange {
                index,
                value,
                min: lo,
                max: hi,
            });
        }
    }
    let mut peaks = Vec::with_capacity(centres.len());
    let mut models = Vec::with_capacity(centres.len());
    for &q in &centres {
        peaks.push(params.titration(q).ok_or_else(|| {
            FuzzyDesignError::Invalid(format!("titration at centre qB = {q} failed"))
        })?);
        models.push((ph_local_model(params, q)?, q));
    }
    let memberships = Memberships::partition(&peaks)?;
    let (r_lo, r_hi) = ph_reference_envelope(params)?;
    FuzzyDesign::new(
        LocalModels {
            models,
            memberships,
            schedule_output: 0,
            u_min: DVector::from_element(1, lo),
            u_max: DVector::from_element(1, hi),
            reference_min: DVector::from_element(1, r_lo),
            reference_max: DVector::from_element(1, r_hi),
        },
        config,
        preconditioner,
    )
}

/// The baseline: one linear MPC for the pH plant designed at the steady state of `target_ph`
/// with the same horizons, output weight and `λ = ρ gain²` (validity 1) as the fuzzy design.
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] for a pH outside the titration range, and the errors of
/// [`local_gain`] and [`Design::new`] (reported as model 0).
pub fn ph_linear_design(
    params: &PhParams,
    config: &FuzzyConfig,
    preconditioner: Preconditioner,
    target_ph: f64,
) -> Result<Design, FuzzyDesignError> {
    let qb = params.base_flow_for_ph(target_ph).ok_or_else(|| {
        FuzzyDesignError::Invalid(format!(
            "operating pH {target_ph} outside the titration range"
        ))
    })?;
    let model = ph_local_model(params, qb)?;
    let gain = local_gain(&model, 0)?[(0, 0)];
    let (r_lo, r_hi) = ph_reference_envelope(params)?;
    let problem = Problem {
        model,
        prediction_horizon: config.prediction_horizon,
        control_horizon: config.control_horizon,
        output_weight: DMatrix::from_diagonal(&DVector::from_row_slice(&config.output_weights)),
        input_rate_weight: DMatrix::from_element(1, 1, config.rate_weight_scale * gain * gain),
        u_min: DVector::from_element(1, params.base_flow_min),
        u_max: DVector::from_element(1, params.base_flow_max),
        reference_min: DVector::from_element(1, r_lo),
        reference_max: DVector::from_element(1, r_hi),
    };
    Design::new(problem, preconditioner)
        .map_err(|error| FuzzyDesignError::Design { model: 0, error })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn c_means_finds_two_obvious_clusters() {
        let mut data = vec![];
        for i in 0..10 {
            data.push(vec![0.0 + 0.01 * i as f64]);
            data.push(vec![5.0 + 0.01 * i as f64]);
        }
        data.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let r = fuzzy_c_means(&data, 2, 2.0, 1000, 1e-12).unwrap();
        let mut c: Vec<f64> = r.centres.iter().map(|c| c[0]).collect();
        c.sort_by(f64::total_cmp);
        // Each centre sits at its cluster's mean (0.045, 5.045) up to the pull of the other
        // cluster's tiny memberships (≈ (0.05/5)² relative).
        assert!(
            (c[0] - 0.045).abs() < 2e-3 && (c[1] - 5.045).abs() < 2e-3,
            "{c:?}"
        );
    }

    #[test]
    fn ph_centres_cover_the_steep_part() {
        let p = PhParams::default();
        let c = ph_centres(&p, 6).unwrap();
        let peaks: Vec<f64> = c.iter().map(|&q| p.titration(q).unwrap()).collect();
        assert!(c.iter().all(|&q| (0.0..=0.5).contains(&q)));
        // At least one model inside pH 4…6 (the steep part, gain > 30 pH per L/min).
        assert!(
            peaks.iter().any(|&ph| (4.0..6.0).contains(&ph)),
            "{peaks:?}"
        );
    }

    #[test]
    fn local_gain_matches_the_titration_slope() {
        let p = PhParams::default();
        for q in [0.1, 0.27, 0.37, 0.45] {
            let g = local_gain(&ph_local_model(&p, q).unwrap(), 0).unwrap()[(0, 0)];
            let slope = p.steady_state_gain(q).unwrap();
            // The linearisation's DC gain is the titration curve's derivative exactly.
            assert!(
                (g - slope).abs() <= 1e-8 * slope.abs(),
                "qB={q}: {g} vs {slope}"
            );
        }
    }
}
