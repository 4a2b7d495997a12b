//! The local QPs of the fuzzy MPC: each local model condensed at its nominal move weight and
//! split into its tracking and move-penalty parts (`H(λ) = H₀ + λ M`), and the runtime data of
//! all of them ([`FuzzyDesign::buffers`]).

use super::{FuzzyBuffers, FuzzyDesignError, Memberships};
use crate::design::bounds::{iteration_bound, spectrum};
use crate::design::condense::{Design, Preconditioner, Problem};
use crate::design::constraints::check_input_rate_max;
use crate::design::model::DiscreteModel;
use crate::design::predict::move_difference_matrix;
use crate::real::Real;
use nalgebra::{DMatrix, DVector};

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
    /// Hard input-rate bounds |u(k+i) − u(k+i−1)| ≤ δ per sample over the control horizon,
    /// u(k−1) included (NU entries, > 0; `.inf` = none for that input; method §2.4.3). Each
    /// local QP is then solved by the dual active-set method with its factor formed online
    /// (see [`crate::fuzzy::FuzzyMpc`]); omitted: the box-only FGM of the paper.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_rate_max: Option<Vec<f64>>,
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
            input_rate_max: None,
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

    /// The full cost Jʲ (method §2.3, constant included) of absolute moves `u_moves` under this
    /// model's QP at validity `omega`: its own prediction and output weight, and the move weight
    /// λʲ = ωʲ wʲ the runtime solves with (eq 46).
    pub fn full_cost(
        &self,
        omega: f64,
        dx: &DVector<f64>,
        y: &DVector<f64>,
        reference: &DVector<f64>,
        u_prev: &DVector<f64>,
        u_moves: &DVector<f64>,
    ) -> f64 {
        // The nominal design's R_Δu is w·I, so the move penalty at λ = ω w is ω times its own.
        let (tracking, moves) = self.nominal.cost_terms(dx, y, reference, u_prev, u_moves);
        tracking + omega * moves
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
        if let Some(rate) = &config.input_rate_max {
            check_input_rate_max(rate, &locals.u_min, &locals.u_max)
                .map_err(|e| FuzzyDesignError::Invalid(e.to_string()))?;
        }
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
            rate_max: self
                .config
                .input_rate_max
                .iter()
                .flatten()
                .map(|v| r(*v))
                .collect(),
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

    /// The full cost of the blended controller (the `cost` of `mpc_msgs/SolverStats`): the
    /// validity-weighted sum `J = Σⱼ ωʲ Jʲ(U)` of the local models' full costs
    /// ([`LocalDesign::full_cost`]) at absolute moves `u_moves`, i.e. the cost of the blended QP
    /// `Σⱼ ωʲ QPʲ` the validities make of the local ones. With one valid model it is that
    /// model's J; it is finite for finite data and ≥ 0. `weights` are the validities ωʲ (m).
    pub fn full_cost(
        &self,
        weights: &[f64],
        dx: &DVector<f64>,
        y: &DVector<f64>,
        reference: &DVector<f64>,
        u_prev: &DVector<f64>,
        u_moves: &DVector<f64>,
    ) -> f64 {
        self.locals
            .iter()
            .zip(weights)
            .filter(|(_, w)| **w > 0.0)
            .map(|(l, w)| w * l.full_cost(*w, dx, y, reference, u_prev, u_moves))
            .sum()
    }
}

fn symmetric(m: DMatrix<f64>) -> DMatrix<f64> {
    let t = m.transpose();
    (m + t) * 0.5
}
