//! Offline data of the constrained QP (method §2.4.3): the rows in U of the input box, the
//! input-rate bounds and the soft output limits, their free-response gains, and the factor the
//! dual active-set solver ([`crate::qp`]) needs, all in f64; handed to the runtime as plain
//! slices by [`ConstraintDesign::buffers`].
//!
//! Output rows. For constrained outputs y_c = C_c x (C_c = C unless configured), the augmented
//! model with output C_c gives, as in method §2.2, Y_c = K_c x̃_c + L_c ΔU with
//! x̃_c = [Δx; y_c]. With ΔU = T⁻¹ U − [u(k−1); 0; …] and U = D z:
//!
//! ```text
//! y_c(k+j) = y_c(k) + E_j Δx(k) + V_j u(k−1) + Γ_j z,
//! E = K_c[:, Δx columns],  V = −L_c[:, first move],  Γ = L_c T⁻¹ D
//! ```
//!
//! (the output columns of K_c are 1 ⊗ I, so y_c(k) is carried unchanged). Only the rows of the
//! chosen window and of outputs with a finite limit are kept.

use super::condense::Design;
use super::model::DiscreteModel;
use super::predict::{move_difference_matrix, prediction_matrices};
use super::structure::decoupled_blocks;
use crate::fgm::SetupError;
use crate::qp::{DualQp, DualQpParts, MpcConstraintParts, MpcConstraints};
use crate::real::Real;
use nalgebra::{DMatrix, DVector};

/// Default exact-penalty weight ρ of the soft output limits (cost units per unit of violation;
/// method §2.4.3 explains the choice).
pub const DEFAULT_OUTPUT_PENALTY: f64 = 1e3;

/// Soft output limits y_min ≤ y_c(k+j) ≤ y_max for j in a window of the prediction horizon.
#[derive(Clone, Debug, PartialEq)]
pub struct OutputLimits {
    /// C_c (NYC × NX) over the plant state; `None` constrains the model's outputs (C_c = C).
    pub map: Option<DMatrix<f64>>,
    /// Lower limits (NYC; −∞ = none).
    pub min: DVector<f64>,
    /// Upper limits (NYC; +∞ = none).
    pub max: DVector<f64>,
    /// Prediction steps (first, last), 1 ≤ first ≤ last ≤ NP.
    pub window: (usize, usize),
    /// Exact-penalty weight ρ > 0.
    pub penalty: f64,
}

/// The constraints beyond the input box.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ConstraintSpec {
    /// Hard rate bounds δ (NU, > 0, +∞ = none): |u(k+i) − u(k+i−1)| ≤ δ over the control
    /// horizon, i = 0 included (against u(k−1)).
    pub input_rate_max: Option<DVector<f64>>,
    /// Soft output limits.
    pub output_limits: Option<OutputLimits>,
}

/// Why constraint data was refused: the configuration field and the rule.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintError {
    /// Dotted configuration path (`input_rate_max[1]`, `output_limits.window`, …).
    pub field: String,
    /// The rule broken.
    pub message: String,
}

impl core::fmt::Display for ConstraintError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for ConstraintError {}

fn error<T>(field: impl Into<String>, message: impl Into<String>) -> Result<T, ConstraintError> {
    Err(ConstraintError {
        field: field.into(),
        message: message.into(),
    })
}

/// Checks hard input-rate bounds δ against the input box, as a configuration gives them (the
/// linear `ControllerConfig::input_rate_max` and the fuzzy `FuzzyConfig::input_rate_max`): NU
/// entries, each > 0 (`.inf` = none) and at least 64 f32 ulps of the input's magnitude (the
/// board computes u(k−1) ± δ in f32, so a smaller δ would be lost to rounding and the bound
/// could not be met).
///
/// # Errors
/// [`ConstraintError`] naming `input_rate_max` or `input_rate_max[i]` and the rule.
pub fn check_input_rate_max(
    rate: &[f64],
    u_min: &DVector<f64>,
    u_max: &DVector<f64>,
) -> Result<DVector<f64>, ConstraintError> {
    let nu = u_min.len();
    if rate.len() != nu {
        return error(
            "input_rate_max",
            format!("must have {nu} entries (one per input), got {}", rate.len()),
        );
    }
    for (i, &d) in rate.iter().enumerate() {
        let field = format!("input_rate_max[{i}]");
        if d.is_nan() || d <= 0.0 {
            return error(field, format!("must be > 0 (or .inf for none), got {d}"));
        }
        let magnitude = [u_min[i], u_max[i]]
            .iter()
            .filter(|x| x.is_finite())
            .fold(0.0_f64, |a, x| a.max(x.abs()));
        let floor = 64.0 * f64::from(f32::EPSILON) * magnitude;
        if d < floor {
            return error(
                field,
                format!(
                    "{d} cannot be met in f32 (the board's precision): it must be at \
                     least 64 ulps of the input's magnitude {magnitude}, i.e. ≥ {floor:.3e}"
                ),
            );
        }
    }
    Ok(DVector::from_row_slice(rate))
}

/// A strictly convex QP with general rows in the dual solver's form (f64): H = Rᵀ R and
/// M = A R⁻¹, and, when no Hessian entry or row couples them, its decoupled blocks.
#[derive(Clone, Debug, PartialEq)]
pub struct DualQpDesign {
    /// R, upper triangular, H = Rᵀ R.
    pub factor: DMatrix<f64>,
    /// A (m × n), the rows in the QP's variables.
    pub rows: DMatrix<f64>,
    /// M = A R⁻¹ (m × n).
    pub dual_rows: DMatrix<f64>,
    /// Rows `0..hard_rows` are hard.
    pub hard_rows: usize,
    /// ρ of each soft row.
    pub penalty: DVector<f64>,
    /// The decoupled blocks the runtime solves one by one, when there are at least two and
    /// their workspace fits in the dense one's; `None`: one dense QP.
    pub blocks: Option<Vec<DualBlock>>,
}

/// One decoupled block of a [`DualQpDesign`]: variables and rows that no Hessian entry and no
/// row connects to the rest, exactly (entries that are exactly 0).
#[derive(Clone, Debug, PartialEq)]
pub struct DualBlock {
    /// Its variables (global indices, increasing).
    pub vars: Vec<usize>,
    /// Its rows (global indices): the hard ones, then the soft ones, each increasing.
    pub rows: Vec<usize>,
    /// Hard rows among them.
    pub hard_rows: usize,
    /// R_b, H_b = R_bᵀ R_b for H_b = H restricted to the block.
    pub factor: DMatrix<f64>,
    /// M_b = A_b R_b⁻¹ (rows × vars of the block).
    pub dual_rows: DMatrix<f64>,
}

impl DualQpDesign {
    /// Factorises H and transforms the rows; finds the decoupled blocks and factorises each.
    ///
    /// # Errors
    /// A message if H is not square and positive definite, or the sizes do not fit.
    pub fn new(
        hessian: &DMatrix<f64>,
        rows: &DMatrix<f64>,
        hard_rows: usize,
        penalty: &DVector<f64>,
    ) -> Result<Self, String> {
        let n = hessian.nrows();
        if !hessian.is_square() || n == 0 || rows.ncols() != n {
            return Err(format!(
                "H must be n×n and A m×n, got H {}×{}, A {}×{}",
                hessian.nrows(),
                hessian.ncols(),
                rows.nrows(),
                rows.ncols()
            ));
        }
        if hard_rows > rows.nrows() || penalty.len() != rows.nrows() - hard_rows {
            return Err("one penalty per soft row".into());
        }
        let symmetric = (hessian + hessian.transpose()) * 0.5;
        let (factor, dual_rows) = factor_and_rows(&symmetric, rows)?;
        let mut design = Self {
            factor,
            rows: rows.clone(),
            dual_rows,
            hard_rows,
            penalty: penalty.clone(),
            blocks: None,
        };
        let components = decoupled_blocks(&symmetric, rows);
        if components.len() >= 2 && rows.nrows() <= usize::from(u16::MAX) {
            let mut blocks = vec![];
            let mut row_block = vec![0; rows.nrows()];
            for (b, vars) in components.iter().enumerate() {
                for r in 0..rows.nrows() {
                    if vars.iter().any(|&j| rows[(r, j)] != 0.0) {
                        row_block[r] = b;
                    }
                }
            }
            for (b, vars) in components.iter().enumerate() {
                let mine = |r: &usize| row_block[*r] == b;
                let mut list: Vec<usize> = (0..hard_rows).filter(mine).collect();
                let hard = list.len();
                list.extend((hard_rows..rows.nrows()).filter(mine));
                let h =
                    DMatrix::from_fn(vars.len(), vars.len(), |i, j| symmetric[(vars[i], vars[j])]);
                let a = DMatrix::from_fn(list.len(), vars.len(), |r, j| rows[(list[r], vars[j])]);
                let (factor, dual_rows) = factor_and_rows(&h, &a)?;
                blocks.push(DualBlock {
                    vars: vars.clone(),
                    rows: list,
                    hard_rows: hard,
                    factor,
                    dual_rows,
                });
            }
            let widest = blocks.iter().map(|b| b.vars.len()).max().unwrap_or(0);
            let tallest = blocks.iter().map(|b| b.rows.len()).max().unwrap_or(0);
            // The runtime's rule (qp::dual): the blocks' workspace within the dense one's.
            if n + widest * widest + 8 * widest + 2 * tallest <= n * n + 7 * n {
                design.blocks = Some(blocks);
            }
        }
        Ok(design)
    }

    /// The runtime data in precision `R`: blocked when [`DualQpDesign::blocks`] is set.
    pub fn buffers<R: Real>(&self) -> DualQpBuffers<R> {
        let Some(blocks) = &self.blocks else {
            return self.dense_buffers();
        };
        let n = self.factor.nrows();
        let mut structure = vec![blocks.len() as u16];
        let (mut factor, mut rows, mut penalty) = (vec![], vec![], vec![]);
        for b in blocks {
            structure.extend([b.vars.len(), b.rows.len(), b.hard_rows].map(|x| x as u16));
            factor.extend(row_major::<R>(&b.factor));
            rows.extend(row_major::<R>(&b.dual_rows));
            penalty.extend(
                b.rows[b.hard_rows..]
                    .iter()
                    .map(|&r| R::from_f64(self.penalty[r - self.hard_rows])),
            );
        }
        for b in blocks {
            structure.extend(b.vars.iter().map(|&v| v as u16));
        }
        for b in blocks {
            structure.extend(b.rows.iter().map(|&r| r as u16));
        }
        DualQpBuffers {
            n,
            m: self.rows.nrows(),
            factor,
            rows,
            hard_rows: self.hard_rows,
            penalty,
            blocks: structure,
        }
    }

    /// The runtime data of the whole QP as one dense block, in precision `R`.
    pub fn dense_buffers<R: Real>(&self) -> DualQpBuffers<R> {
        DualQpBuffers {
            n: self.factor.nrows(),
            m: self.rows.nrows(),
            factor: row_major(&self.factor),
            rows: row_major(&self.dual_rows),
            hard_rows: self.hard_rows,
            penalty: self.penalty.iter().map(|x| R::from_f64(*x)).collect(),
            blocks: vec![],
        }
    }
}

/// R (upper, H = Rᵀ R) and M = A R⁻¹.
fn factor_and_rows(
    hessian: &DMatrix<f64>,
    rows: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), String> {
    let chol = hessian
        .clone()
        .cholesky()
        .ok_or_else(|| "H is not positive definite".to_string())?;
    let lower = chol.l();
    let dual_rows = lower
        .solve_lower_triangular(&rows.transpose())
        .ok_or_else(|| "singular factor".to_string())?
        .transpose();
    Ok((lower.transpose(), dual_rows))
}

fn row_major<R: Real>(m: &DMatrix<f64>) -> Vec<R> {
    let mut v = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            v.push(R::from_f64(m[(i, j)]));
        }
    }
    v
}

fn to_vec<R: Real>(v: &DVector<f64>) -> Vec<R> {
    v.iter().map(|x| R::from_f64(*x)).collect()
}

/// Owned runtime data of a [`DualQp`].
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)] // fields as in DualQpParts
pub struct DualQpBuffers<R> {
    pub n: usize,
    /// Rows m (the block layout's `rows` holds fewer than m·n entries).
    pub m: usize,
    pub factor: Vec<R>,
    pub rows: Vec<R>,
    pub hard_rows: usize,
    pub penalty: Vec<R>,
    pub blocks: Vec<u16>,
}

impl<R: Real> DualQpBuffers<R> {
    /// The borrowed parts.
    pub fn parts(&self) -> DualQpParts<'_, R> {
        DualQpParts {
            n: self.n,
            factor: &self.factor,
            rows: &self.rows,
            hard_rows: self.hard_rows,
            penalty: &self.penalty,
            blocks: &self.blocks,
        }
    }

    /// Borrows the buffers as checked runtime data.
    ///
    /// # Errors
    /// [`SetupError`] if the buffers were altered into an inconsistent state.
    pub fn data(&self) -> Result<DualQp<'_, R>, SetupError> {
        DualQp::new(self.parts())
    }
}

/// The constrained QP of a designed controller: rows, gains and the dual factorisation (f64).
#[derive(Clone, Debug)]
pub struct ConstraintDesign {
    /// Plant states NX.
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Measured outputs NY.
    pub ny: usize,
    /// Control horizon NC.
    pub nc: usize,
    /// The specification designed from.
    pub spec: ConstraintSpec,
    /// Rate rows (NC − 1)·NU, 0 without rate bounds.
    pub rate_rows: usize,
    /// A: every row in the scaled variables z, physical units (m × n): n box rows, the rate
    /// rows, the output rows.
    pub rows: DMatrix<f64>,
    /// The output rows in unscaled U (soft rows × n): Γ_U = L_c T⁻¹.
    pub output_rows_u: DMatrix<f64>,
    /// For each soft row: (prediction step j, constrained output c).
    pub output_row_of: Vec<(usize, usize)>,
    /// E (soft rows × NX).
    pub output_state_gain: DMatrix<f64>,
    /// V (soft rows × NU).
    pub output_input_gain: DMatrix<f64>,
    /// D of the design.
    pub scaling: DVector<f64>,
    /// Input box.
    pub u_min: DVector<f64>,
    /// Input box.
    pub u_max: DVector<f64>,
    /// The dual solver's data (factor of the design's scaled Hessian, M = A R⁻¹).
    pub dual: DualQpDesign,
}

impl ConstraintDesign {
    /// Builds the rows and gains for `design`.
    ///
    /// # Errors
    /// [`ConstraintError`] naming the configuration field: sizes that do not fit, invalid
    /// limits, a window outside 1..NP, a non-positive δ, or a constrained output that no move
    /// can influence within the window.
    pub fn new(design: &Design, spec: &ConstraintSpec) -> Result<Self, ConstraintError> {
        let p = &design.problem;
        let m = &p.model;
        let (nx, nu, ny) = (m.nx(), m.nu(), m.ny());
        let (np, nc) = (p.prediction_horizon, p.control_horizon);
        let n = nc * nu;
        let d = &design.scaling;
        if let Some(delta) = &spec.input_rate_max {
            if delta.len() != nu {
                return error(
                    "input_rate_max",
                    format!(
                        "must have {nu} entries (one per input), got {}",
                        delta.len()
                    ),
                );
            }
            if let Some(i) = delta.iter().position(|x| x.is_nan() || *x <= 0.0) {
                return error(
                    format!("input_rate_max[{i}]"),
                    format!("must be > 0 (or .inf for none), got {}", delta[i]),
                );
            }
        }
        let rate_rows = if spec.input_rate_max.is_some() {
            (nc - 1) * nu
        } else {
            0
        };
        let mut hard = DMatrix::zeros(n + rate_rows, n);
        for i in 0..n {
            hard[(i, i)] = d[i];
        }
        for r in 0..rate_rows {
            let i = r + nu;
            hard[(n + r, i)] = d[i];
            hard[(n + r, i - nu)] = -d[i - nu];
        }
        let mut soft_u = DMatrix::zeros(0, n);
        let mut state_gain = DMatrix::zeros(0, nx);
        let mut input_gain = DMatrix::zeros(0, nu);
        let mut row_of = vec![];
        let mut penalty = 0.0;
        if let Some(limits) = &spec.output_limits {
            let map = limits.map.clone().unwrap_or_else(|| m.c.clone());
            if map.ncols() != nx || map.nrows() == 0 {
                return error(
                    "output_limits.constrained_outputs",
                    format!(
                        "must have {nx} columns (one per plant state) and ≥ 1 row, got {}×{}",
                        map.nrows(),
                        map.ncols()
                    ),
                );
            }
            let nyc = map.nrows();
            for (v, name) in [(&limits.min, "min"), (&limits.max, "max")] {
                if v.len() != nyc {
                    return error(
                        format!("output_limits.{name}"),
                        format!(
                            "must have {nyc} entries (one per constrained output), got {}",
                            v.len()
                        ),
                    );
                }
            }
            for c in 0..nyc {
                let (lo, hi) = (limits.min[c], limits.max[c]);
                if lo.is_nan() || lo == f64::INFINITY {
                    return error(
                        format!("output_limits.min[{c}]"),
                        format!("must be a number, −.inf or null, got {lo}"),
                    );
                }
                if hi.is_nan() || hi == f64::NEG_INFINITY {
                    return error(
                        format!("output_limits.max[{c}]"),
                        format!("must be a number, .inf or null, got {hi}"),
                    );
                }
                if lo > hi {
                    return error(
                        format!("output_limits.min[{c}]"),
                        format!("must not exceed output_limits.max[{c}] ({hi}), got {lo}"),
                    );
                }
            }
            let kept: Vec<usize> = (0..nyc)
                .filter(|&c| limits.min[c].is_finite() || limits.max[c].is_finite())
                .collect();
            if kept.is_empty() {
                return error(
                    "output_limits",
                    "every limit is infinite or null: give a finite one or remove output_limits",
                );
            }
            let (first, last) = limits.window;
            if !(1 <= first && first <= last && last <= np) {
                return error(
                    "output_limits.window",
                    format!(
                        "must be [first, last] with 1 ≤ first ≤ last ≤ prediction_horizon ({np}), got [{first}, {last}]"
                    ),
                );
            }
            if !(limits.penalty.is_finite() && limits.penalty > 0.0) {
                return error(
                    "output_limits.penalty",
                    format!("must be finite and > 0, got {}", limits.penalty),
                );
            }
            penalty = limits.penalty;
            let model_c = DiscreteModel {
                a: m.a.clone(),
                b: m.b.clone(),
                c: map.clone(),
            };
            let (kc, lc) = prediction_matrices(&model_c.augmented(), np, nc);
            let gamma_u = &lc * move_difference_matrix(nu, nc);
            for j in first..=last {
                for &c in &kept {
                    row_of.push((j, c));
                }
            }
            let rows = row_of.len();
            soft_u = DMatrix::from_fn(rows, n, |r, i| {
                let (j, c) = row_of[r];
                gamma_u[((j - 1) * nyc + c, i)]
            });
            state_gain = DMatrix::from_fn(rows, nx, |r, i| {
                let (j, c) = row_of[r];
                kc[((j - 1) * nyc + c, i)]
            });
            input_gain = DMatrix::from_fn(rows, nu, |r, i| {
                let (j, c) = row_of[r];
                -lc[((j - 1) * nyc + c, i)]
            });
            let scale = gamma_u.amax().max(f64::MIN_POSITIVE);
            for &c in &kept {
                let influence = (0..rows)
                    .filter(|&r| row_of[r].1 == c)
                    .map(|r| soft_u.row(r).amax())
                    .fold(0.0, f64::max);
                if influence <= 1e-12 * scale {
                    return error(
                        "output_limits.window",
                        format!(
                            "constrained output {c} does not depend on any move within steps {first}..{last} \
                             (its limit would only be checked, never enforced): start the window later"
                        ),
                    );
                }
            }
        }
        let soft = soft_u.nrows();
        let scaled_soft = &soft_u * DMatrix::from_diagonal(d);
        let mut rows = DMatrix::zeros(n + rate_rows + soft, n);
        rows.rows_mut(0, n + rate_rows).copy_from(&hard);
        rows.rows_mut(n + rate_rows, soft).copy_from(&scaled_soft);
        let dual = DualQpDesign::new(
            &design.hessian,
            &rows,
            n + rate_rows,
            &DVector::from_element(soft, penalty),
        )
        .map_err(|message| ConstraintError {
            field: "model".into(),
            message,
        })?;
        Ok(Self {
            nx,
            nu,
            ny,
            nc,
            spec: spec.clone(),
            rate_rows,
            rows,
            output_rows_u: soft_u,
            output_row_of: row_of,
            output_state_gain: state_gain,
            output_input_gain: input_gain,
            scaling: d.clone(),
            u_min: p.u_min.clone(),
            u_max: p.u_max.clone(),
            dual,
        })
    }

    /// Decision variables n.
    pub fn n(&self) -> usize {
        self.nc * self.nu
    }

    /// Rows m.
    pub fn m(&self) -> usize {
        self.rows.nrows()
    }

    /// Hard rows (box and rate).
    pub fn hard_rows(&self) -> usize {
        self.n() + self.rate_rows
    }

    /// Constrained outputs NYC (rows of C_c, or NY).
    pub fn nyc(&self) -> usize {
        match &self.spec.output_limits {
            Some(OutputLimits { map: Some(c), .. }) => c.nrows(),
            _ => self.ny,
        }
    }

    /// The runtime data in precision `R` (owned; borrow with [`ConstraintBuffers::data`]).
    pub fn buffers<R: Real>(&self) -> ConstraintBuffers<R> {
        let nyc = self.nyc();
        let (output_map, output_min, output_max) = match &self.spec.output_limits {
            Some(l) => (
                l.map.as_ref().map(row_major).unwrap_or_default(),
                to_vec(&l.min),
                to_vec(&l.max),
            ),
            None => (
                vec![],
                vec![R::from_f64(f64::NEG_INFINITY); nyc],
                vec![R::from_f64(f64::INFINITY); nyc],
            ),
        };
        // E and V as their pattern's listed entries, or dense when none is exactly 0.
        let output_pattern = output_pattern(&self.output_state_gain, &self.output_input_gain);
        let (output_state_gain, output_input_gain, output_terms) = if output_pattern.is_empty() {
            let (e, v) = self.output_gains();
            (e, v, Vec::new())
        } else {
            let terms = listed_terms(
                &self.output_state_gain,
                &self.output_input_gain,
                &output_pattern,
            );
            (Vec::new(), Vec::new(), terms)
        };
        ConstraintBuffers {
            nx: self.nx,
            nu: self.nu,
            ny: self.ny,
            nc: self.nc,
            qp: self.dual.buffers(),
            scaling: to_vec(&self.scaling),
            u_min: to_vec(&self.u_min),
            u_max: to_vec(&self.u_max),
            rate_max: self
                .spec
                .input_rate_max
                .as_ref()
                .map(to_vec)
                .unwrap_or_default(),
            output_map,
            output_min,
            output_max,
            output_index: self.output_row_of.iter().map(|&(_, c)| c as u16).collect(),
            output_state_gain,
            output_input_gain,
            output_pattern,
            output_terms,
        }
    }

    /// E and V dense (soft rows × NX and × NU, row-major) in precision `R`: what the free
    /// responses are, whichever form [`ConstraintDesign::buffers`] carries them in.
    pub fn output_gains<R: Real>(&self) -> (Vec<R>, Vec<R>) {
        (
            row_major(&self.output_state_gain),
            row_major(&self.output_input_gain),
        )
    }
}

/// The [`MpcConstraintParts::output_pattern`] of E and V (soft rows × NX and × NU): for each
/// soft row the columns of [E_r V_r] that are not exactly 0 (zero in f64 is zero in every
/// precision), or empty (dense) when none is 0.
pub fn output_pattern(state_gain: &DMatrix<f64>, input_gain: &DMatrix<f64>) -> Vec<u16> {
    let (rows, nx, nu) = (state_gain.nrows(), state_gain.ncols(), input_gain.ncols());
    let mut ends = Vec::with_capacity(rows);
    let mut cols = Vec::new();
    for r in 0..rows {
        for c in 0..nx + nu {
            let v = if c < nx {
                state_gain[(r, c)]
            } else {
                input_gain[(r, c - nx)]
            };
            if v != 0.0 {
                cols.push(c as u16);
            }
        }
        ends.push(cols.len() as u16);
    }
    if cols.len() == rows * (nx + nu) || cols.len() > usize::from(u16::MAX) {
        return Vec::new();
    }
    ends.extend(cols);
    ends
}

/// The entries of [E V] that `pattern` ([`output_pattern`], not empty) lists, in its order: the
/// [`MpcConstraintParts::output_terms`].
fn listed_terms<R: Real>(
    state_gain: &DMatrix<f64>,
    input_gain: &DMatrix<f64>,
    pattern: &[u16],
) -> Vec<R> {
    let (soft, nx) = (state_gain.nrows(), state_gain.ncols());
    let (ends, cols) = pattern.split_at(soft);
    let mut terms = Vec::with_capacity(cols.len());
    let mut start = 0;
    for (r, &end) in ends.iter().enumerate() {
        for &c in &cols[start..usize::from(end)] {
            let c = usize::from(c);
            terms.push(R::from_f64(if c < nx {
                state_gain[(r, c)]
            } else {
                input_gain[(r, c - nx)]
            }));
        }
        start = usize::from(end);
    }
    terms
}

/// Owned runtime data of [`MpcConstraints`] (the "flash image" on the host); fields as in
/// [`MpcConstraintParts`].
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)] // each field is documented on MpcConstraintParts
pub struct ConstraintBuffers<R> {
    pub nx: usize,
    pub nu: usize,
    pub ny: usize,
    pub nc: usize,
    pub qp: DualQpBuffers<R>,
    pub scaling: Vec<R>,
    pub u_min: Vec<R>,
    pub u_max: Vec<R>,
    pub rate_max: Vec<R>,
    pub output_map: Vec<R>,
    pub output_min: Vec<R>,
    pub output_max: Vec<R>,
    pub output_index: Vec<u16>,
    pub output_state_gain: Vec<R>,
    pub output_input_gain: Vec<R>,
    pub output_pattern: Vec<u16>,
    pub output_terms: Vec<R>,
}

impl<R: Real> ConstraintBuffers<R> {
    /// Borrows the buffers as checked runtime data.
    ///
    /// # Errors
    /// [`SetupError`] if the buffers were altered into an inconsistent state.
    pub fn data(&self) -> Result<MpcConstraints<'_, R>, SetupError> {
        MpcConstraints::new(MpcConstraintParts {
            nx: self.nx,
            nu: self.nu,
            ny: self.ny,
            nc: self.nc,
            qp: self.qp.parts(),
            scaling: &self.scaling,
            u_min: &self.u_min,
            u_max: &self.u_max,
            rate_max: &self.rate_max,
            output_map: &self.output_map,
            output_min: &self.output_min,
            output_max: &self.output_max,
            output_index: &self.output_index,
            output_state_gain: &self.output_state_gain,
            output_input_gain: &self.output_input_gain,
            output_pattern: &self.output_pattern,
            output_terms: &self.output_terms,
        })
    }

    /// The width every block of the QP has (its n without blocks), which the generated firmware
    /// compiles its solve for ([`crate::controller::LinearMpc::for_block_width`]), or 0 when
    /// the blocks' widths differ (or the data does not check).
    pub fn block_width(&self) -> usize {
        crate::qp::DualQp::new(self.qp.parts())
            .ok()
            .and_then(|q| q.uniform_width())
            .unwrap_or(0)
    }

    /// Scalars of constant data (what goes to flash), not counting the `u16` output indices.
    pub fn constant_len(&self) -> usize {
        self.qp.factor.len()
            + self.qp.rows.len()
            + self.qp.penalty.len()
            + self.scaling.len()
            + self.u_min.len()
            + self.u_max.len()
            + self.rate_max.len()
            + self.output_map.len()
            + self.output_min.len()
            + self.output_max.len()
            + self.output_state_gain.len()
            + self.output_input_gain.len()
            + self.output_terms.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::predict::move_difference_matrix;
    use crate::design::quadrotor::paper_problem;
    use crate::design::Preconditioner;
    use crate::plant::quadrotor::QuadrotorParams;
    use crate::qp::MpcMeasurement;

    /// The paper's quadrotor design (method §3.1), Jacobi-scaled.
    fn quadrotor() -> Design {
        Design::new(
            paper_problem(&QuadrotorParams::default()),
            Preconditioner::Jacobi,
        )
        .unwrap()
    }

    fn limits(window: (usize, usize)) -> ConstraintSpec {
        ConstraintSpec {
            input_rate_max: Some(DVector::from_vec(vec![0.1, 0.03, 0.03, 0.01])),
            output_limits: Some(OutputLimits {
                map: None,
                min: DVector::from_vec(vec![f64::NEG_INFINITY, -1.0, 0.0, -0.05, -0.05, -3.0]),
                max: DVector::from_vec(vec![f64::INFINITY, 1.0, 2.0, 0.05, 0.05, 3.0]),
                window,
                penalty: 1e3,
            }),
        }
    }

    /// y_c(k+j) = y + E_j Δx + V_j u(k−1) + Γ_j U must be the design's own predictor
    /// Y = K x̃ + L ΔU (method §2.2) with ΔU = T⁻¹ (U − 1⊗u(k−1)).
    #[test]
    fn output_rows_reproduce_the_predictor() {
        let design = quadrotor();
        let cons = ConstraintDesign::new(&design, &limits((3, 17))).unwrap();
        let (nx, nu, ny, nc) = (12, 4, 6, 3);
        let dx = DVector::from_fn(nx, |i, _| 0.01 * (i as f64 - 4.0));
        let y = DVector::from_vec(vec![0.3, -0.1, 1.4, 0.05, -0.02, 0.3]);
        let up = DVector::from_vec(vec![4.0, 0.01, -0.02, 0.003]);
        let u = DVector::from_fn(nc * nu, |i, _| up[i % nu] + 0.01 * ((i * 7) % 5) as f64);
        let mut x_aug = DVector::zeros(nx + ny);
        x_aug.rows_mut(0, nx).copy_from(&dx);
        x_aug.rows_mut(nx, ny).copy_from(&y);
        let du =
            move_difference_matrix(nu, nc) * (&u - DVector::from_fn(nc * nu, |i, _| up[i % nu]));
        let predicted = &design.k * x_aug + &design.l * du;
        // Outputs 1..5 have a finite limit, output 0 none: 5 rows per step, steps 3..17.
        assert_eq!(cons.output_row_of.len(), 5 * 15);
        assert_eq!(cons.output_row_of[0], (3, 1));
        let rows_u = &cons.output_rows_u * &u;
        for (r, &(j, c)) in cons.output_row_of.iter().enumerate() {
            let condensed = y[c]
                + (cons.output_state_gain.row(r) * &dx)[0]
                + (cons.output_input_gain.row(r) * &up)[0]
                + rows_u[r];
            let direct = predicted[(j - 1) * ny + c];
            assert!(
                (condensed - direct).abs() <= 1e-12 * (1.0 + direct.abs()),
                "{r}: {condensed} vs {direct}"
            );
        }
        // The rows in z are the rows in U times D, and M = A R⁻¹ with RᵀR = H.
        let scaled = cons
            .rows
            .rows(cons.hard_rows(), cons.output_row_of.len())
            .into_owned();
        assert!(
            (scaled - &cons.output_rows_u * DMatrix::from_diagonal(&design.scaling)).amax() < 1e-12
        );
        let back = &cons.dual.dual_rows * &cons.dual.factor;
        assert!((back - &cons.rows).amax() < 1e-10 * cons.rows.amax());
        let h = cons.dual.factor.transpose() * &cons.dual.factor;
        assert!((h - &design.hessian).amax() < 1e-12 * design.hessian.amax());
    }

    #[test]
    fn rows_are_box_rate_output_in_that_order() {
        let design = quadrotor();
        let cons = ConstraintDesign::new(&design, &limits((1, 20))).unwrap();
        let d = &design.scaling;
        assert_eq!((cons.n(), cons.hard_rows(), cons.m()), (12, 20, 20 + 100));
        for i in 0..12 {
            assert_eq!(cons.rows[(i, i)], d[i]);
        }
        // Rate row of move 2, input 3: D_7 z_7 − D_3 z_3.
        let r = 12 + 3;
        assert_eq!((cons.rows[(r, 7)], cons.rows[(r, 3)]), (d[7], -d[3]));
        let b = cons.buffers::<f32>();
        let data = b.data().unwrap();
        assert_eq!((data.m(), data.rate_rows(), data.nyc()), (120, 8, 6));
        // Without rate bounds there are no rate rows.
        let spec = ConstraintSpec {
            input_rate_max: None,
            ..limits((1, 20))
        };
        assert_eq!(
            ConstraintDesign::new(&design, &spec).unwrap().hard_rows(),
            12
        );
    }

    /// The soft rows' free responses through the pattern of E and V's exact zeros and its listed
    /// entries are the dense sums bit for bit (f32 and f64); the listed entries are E and V's
    /// non-zeros; a pattern that lists a column twice or out of order, runs past the lists, or
    /// does not have one term per column, or comes with dense E and V, is refused by `new`.
    #[test]
    fn output_pattern_skips_exact_zeros_only() {
        let design = quadrotor();
        let cons = ConstraintDesign::new(&design, &limits((1, 20))).unwrap();
        fn compare<R: Real>(cons: &ConstraintDesign) {
            let b = cons.buffers::<R>();
            let soft = b.output_index.len();
            let listed = b.output_pattern.len() - soft;
            // Quadrotor: each soft row's output is one angle or position, so few columns.
            assert!(listed > 0 && listed < soft * (b.nx + b.nu) / 2, "{listed}");
            assert!(b.output_state_gain.is_empty() && b.output_input_gain.is_empty());
            let (e, v) = cons.output_gains::<R>();
            // Every non-zero of [E V] is listed (with its value), in row order.
            let nonzeros: Vec<R> = (0..soft)
                .flat_map(|r| {
                    let row = e[r * b.nx..(r + 1) * b.nx].iter();
                    row.chain(&v[r * b.nu..(r + 1) * b.nu]).copied()
                })
                .filter(|x| *x != R::ZERO)
                .collect();
            assert_eq!(nonzeros, b.output_terms);
            let mut dense = b.clone();
            dense.output_pattern.clear();
            dense.output_terms.clear();
            (dense.output_state_gain, dense.output_input_gain) = (e, v);
            let (sparse, dense) = (b.data().unwrap(), dense.data().unwrap());
            let (nx, m) = (b.nx, sparse.m());
            for k in 0..20 {
                let v = |i: usize, s: f64| R::from_f64(s * ((i * 7 + k * 3) % 11) as f64 - 0.3);
                let dx: Vec<R> = (0..nx).map(|i| v(i, 0.013)).collect();
                let x: Vec<R> = (0..nx).map(|i| v(i, 0.07)).collect();
                let y: Vec<R> = (0..b.ny).map(|i| v(i, 0.05)).collect();
                let u_prev: Vec<R> = (0..b.nu).map(|i| v(i, 0.4)).collect();
                let meas = MpcMeasurement {
                    dx: &dx,
                    x: &x,
                    y: &y,
                    u_prev: &u_prev,
                };
                let mut out = [
                    vec![R::ZERO; m],
                    vec![R::ZERO; m],
                    vec![R::ZERO; m],
                    vec![R::ZERO; m],
                ];
                let mut yc = vec![R::ZERO; sparse.nyc()];
                let [lo_s, hi_s, lo_d, hi_d] = &mut out;
                sparse.bounds(&meas, lo_s, hi_s, &mut yc).unwrap();
                dense.bounds(&meas, lo_d, hi_d, &mut yc).unwrap();
                let bits = |a: &[R]| a.iter().map(|x| x.to_f64().to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(lo_s), bits(lo_d));
                assert_eq!(bits(hi_s), bits(hi_d));
            }
        }
        compare::<f32>(&cons);
        compare::<f64>(&cons);
        let b = cons.buffers::<f64>();
        // One block per input, of its Nc = 3 moves: the width the firmware compiles for.
        assert_eq!(b.block_width(), 3);
        let soft = b.output_index.len();
        let refused = |edit: &dyn Fn(&mut ConstraintBuffers<f64>)| {
            let mut bad = b.clone();
            edit(&mut bad);
            bad.data().is_err()
        };
        assert!(!refused(&|_| ()));
        // A column left out of the lists (row 0's last, the ends shortened) with its term kept.
        assert!(refused(&|b| {
            let p = &mut b.output_pattern;
            let end0 = usize::from(p[0]);
            p.remove(soft + end0 - 1);
            for e in p[..soft].iter_mut() {
                *e -= 1;
            }
        }));
        // Row 0's first column listed twice (with its term twice).
        assert!(refused(&|b| {
            let p = &mut b.output_pattern;
            let c = p[soft];
            p.insert(soft, c);
            for e in p[..soft].iter_mut() {
                *e += 1;
            }
            b.output_terms.insert(0, b.output_terms[0]);
        }));
        // A column beyond NX + NU, an end past the lists, the lists cut short.
        let nxu = (b.nx + b.nu) as u16;
        assert!(refused(&|b| b.output_pattern[soft] = nxu));
        assert!(refused(&|b| b.output_pattern[soft - 1] += 1));
        assert!(refused(&|b| b.output_pattern.truncate(soft - 1)));
        // Dense E beside the pattern, and terms without a pattern.
        assert!(refused(&|b| b.output_state_gain = vec![0.0; soft * b.nx]));
        assert!(refused(&|b| b.output_pattern.clear()));
    }
}
