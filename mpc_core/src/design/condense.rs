//! The condensed QP in absolute moves U (method §2.3–2.4), its preconditioning, and the constant
//! data handed to the runtime.
//!
//! With Q̄ = I_Np ⊗ Q_y and R̄ = I_Nc ⊗ R_Δu, the full cost (method §2.3)
//! J = ‖K x̃ + L ΔU − Yr‖²_Q̄ + ‖ΔU‖²_R̄, rewritten in U = 1⊗u(k−1) + T ΔU, is
//! J(U) = ½ Uᵀ H_U U + f_Uᵀ U + c₀ with
//!
//! ```text
//! H_U = T⁻ᵀ · 2 (Lᵀ Q̄ L + R̄) · T⁻¹
//! f_U = F_Δx Δx + G (yʳ − y) + P u(k−1)
//! F_Δx = T⁻ᵀ · 2 Lᵀ Q̄ K_Δx,   G = −T⁻ᵀ · 2 Lᵀ Q̄ (1_Np ⊗ I),   P = −H_U (1_Nc ⊗ I)
//! ```
//! (the output columns of K are 1 ⊗ I, so y(k) and yʳ enter only through yʳ − y). The runtime
//! iterates on z = D⁻¹ U with D diagonal, H = D H_U D, f = D f_U and the box divided by D.

use super::bounds::{iteration_bound, spectrum};
use super::model::DiscreteModel;
use super::predict::{move_difference_matrix, prediction_matrices};
use crate::controller::{ControllerData, ControllerParts};
use crate::fgm::SetupError;
use crate::real::Real;
use nalgebra::{DMatrix, DVector};

/// Diagonal preconditioning of the QP in U (diagonal so that boxes stay boxes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Preconditioner {
    /// The paper's method: D = I.
    None,
    /// Jacobi scaling D = diag(H_U)^−½ (unit diagonal).
    #[default]
    Jacobi,
}

/// An MPC problem to design: model, horizons, weights, bounds.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The discrete plant model (not augmented).
    pub model: DiscreteModel,
    /// Prediction horizon Np.
    pub prediction_horizon: usize,
    /// Control horizon Nc ≤ Np.
    pub control_horizon: usize,
    /// Output weight Q_y (NY × NY, symmetric PSD).
    pub output_weight: DMatrix<f64>,
    /// Input-rate weight R_Δu (NU × NU, symmetric PD).
    pub input_rate_weight: DMatrix<f64>,
    /// Input lower bounds (NU; may be −∞).
    pub u_min: DVector<f64>,
    /// Input upper bounds (NU; may be +∞).
    pub u_max: DVector<f64>,
    /// Lowest admissible reference (NY; may be −∞).
    pub reference_min: DVector<f64>,
    /// Highest admissible reference (NY; may be +∞).
    pub reference_max: DVector<f64>,
}

/// Why a design was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum DesignError {
    /// A dimension does not fit; the string says which and how.
    Dimension(String),
    /// The condensed Hessian is not positive definite (λ_min ≤ 0).
    NotStronglyConvex(f64),
}

impl core::fmt::Display for DesignError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DesignError::Dimension(s) => write!(f, "{s}"),
            DesignError::NotStronglyConvex(mu) => write!(
                f,
                "the condensed Hessian is not positive definite (λ_min = {mu:e}); give R_Δu > 0"
            ),
        }
    }
}

impl std::error::Error for DesignError {}

/// A designed controller: the QP in U, its scaled form and the FGM constants (all f64).
#[derive(Clone, Debug)]
pub struct Design {
    /// The problem this was designed from.
    pub problem: Problem,
    /// The augmented model (eqs. 6–7).
    pub augmented: DiscreteModel,
    /// K of eq. 10 (corrected): Np·NY × (NX + NY).
    pub k: DMatrix<f64>,
    /// L of eqs. 11–12 in ΔU: Np·NY × Nc·NU.
    pub l: DMatrix<f64>,
    /// H_U (unscaled), n × n.
    pub hessian_u: DMatrix<f64>,
    /// F_Δx (unscaled), n × NX.
    pub state_gain_u: DMatrix<f64>,
    /// G (unscaled), n × NY.
    pub error_gain_u: DMatrix<f64>,
    /// P (unscaled), n × NU.
    pub input_gain_u: DMatrix<f64>,
    /// The preconditioner applied.
    pub preconditioner: Preconditioner,
    /// D (n).
    pub scaling: DVector<f64>,
    /// D H_U D.
    pub hessian: DMatrix<f64>,
    /// Lh = λ_max(D H_U D).
    pub lipschitz: f64,
    /// μ = λ_min(D H_U D).
    pub convexity: f64,
    /// c = (√Lh − √μ)/(√Lh + √μ), eq. 15.
    pub momentum: f64,
    /// The constraints beyond the input box (rate bounds, soft output limits) and their dual
    /// QP (method §2.4.3), attached by [`Design::with_constraints`]; `None`: box only, FGM.
    pub constraints: Option<Box<super::constraints::ConstraintDesign>>,
}

/// One instance of the QP in unscaled U: cost = ½ Uᵀ H U + fᵀ U + constant = the full J.
#[derive(Clone, Debug)]
pub struct QpInstance {
    /// H_U.
    pub hessian: DMatrix<f64>,
    /// f_U.
    pub linear: DVector<f64>,
    /// c₀, so that the cost equals the full J of method §2.3.
    pub constant: f64,
    /// Lower bounds (1 ⊗ u_min).
    pub lower: DVector<f64>,
    /// Upper bounds (1 ⊗ u_max).
    pub upper: DVector<f64>,
}

impl QpInstance {
    /// ½ Uᵀ H U + fᵀ U + c₀.
    pub fn cost(&self, u: &DVector<f64>) -> f64 {
        0.5 * u.dot(&(&self.hessian * u)) + self.linear.dot(u) + self.constant
    }
}

fn check(cond: bool, msg: impl FnOnce() -> String) -> Result<(), DesignError> {
    if cond {
        Ok(())
    } else {
        Err(DesignError::Dimension(msg()))
    }
}

impl Design {
    /// Condenses, preconditions and computes the FGM constants.
    ///
    /// # Errors
    /// [`DesignError::Dimension`] for sizes that do not fit, [`DesignError::NotStronglyConvex`]
    /// when the Hessian is singular.
    pub fn new(problem: Problem, preconditioner: Preconditioner) -> Result<Self, DesignError> {
        let m = &problem.model;
        let (nx, nu, ny) = (m.nx(), m.nu(), m.ny());
        let (np, nc) = (problem.prediction_horizon, problem.control_horizon);
        check(
            m.a.is_square() && m.b.nrows() == nx && m.c.ncols() == nx,
            || {
                format!(
                    "model: A must be NX×NX, B NX×NU, C NY×NX (got A {}×{}, B {}×{}, C {}×{})",
                    m.a.nrows(),
                    m.a.ncols(),
                    m.b.nrows(),
                    m.b.ncols(),
                    m.c.nrows(),
                    m.c.ncols()
                )
            },
        )?;
        check(nc >= 1 && np >= nc, || {
            format!(
                "horizons: need 1 ≤ control_horizon ≤ prediction_horizon, got Nc = {nc}, Np = {np}"
            )
        })?;
        check(problem.output_weight.shape() == (ny, ny), || {
            format!("output weight must be {ny}×{ny}")
        })?;
        check(problem.input_rate_weight.shape() == (nu, nu), || {
            format!("input-rate weight must be {nu}×{nu}")
        })?;
        for (v, len, name) in [
            (&problem.u_min, nu, "u_min"),
            (&problem.u_max, nu, "u_max"),
            (&problem.reference_min, ny, "reference_min"),
            (&problem.reference_max, ny, "reference_max"),
        ] {
            check(v.len() == len, || {
                format!("{name} must have {len} entries, got {}", v.len())
            })?;
        }
        let augmented = m.augmented();
        let (k, l) = prediction_matrices(&augmented, np, nc);
        let q_bar = DMatrix::from_fn(np * ny, np * ny, |i, j| {
            if i / ny == j / ny {
                problem.output_weight[(i % ny, j % ny)]
            } else {
                0.0
            }
        });
        let r_bar = DMatrix::from_fn(nc * nu, nc * nu, |i, j| {
            if i / nu == j / nu {
                problem.input_rate_weight[(i % nu, j % nu)]
            } else {
                0.0
            }
        });
        let t_inv = move_difference_matrix(nu, nc);
        let lt_q = l.transpose() * &q_bar * 2.0;
        let mut hessian_u = t_inv.transpose() * (&lt_q * &l + &r_bar * 2.0) * &t_inv;
        symmetrise(&mut hessian_u);
        let state_gain_u = t_inv.transpose() * &lt_q * k.columns(0, nx);
        let stacked_identity =
            DMatrix::from_fn(np * ny, ny, |i, j| if i % ny == j { 1.0 } else { 0.0 });
        let error_gain_u = -(t_inv.transpose() * &lt_q * stacked_identity);
        let stacked_input =
            DMatrix::from_fn(nc * nu, nu, |i, j| if i % nu == j { 1.0 } else { 0.0 });
        let input_gain_u = -(&hessian_u * stacked_input);
        let scaling = match preconditioner {
            Preconditioner::None => DVector::from_element(nc * nu, 1.0),
            Preconditioner::Jacobi => hessian_u.diagonal().map(|d| 1.0 / d.sqrt()),
        };
        let d = DMatrix::from_diagonal(&scaling);
        let mut hessian = &d * &hessian_u * &d;
        symmetrise(&mut hessian);
        let (convexity, lipschitz) = spectrum(&hessian);
        if convexity.is_nan() || convexity <= 0.0 {
            return Err(DesignError::NotStronglyConvex(convexity));
        }
        let momentum =
            (lipschitz.sqrt() - convexity.sqrt()) / (lipschitz.sqrt() + convexity.sqrt());
        Ok(Self {
            problem,
            augmented,
            k,
            l,
            hessian_u,
            state_gain_u,
            error_gain_u,
            input_gain_u,
            preconditioner,
            scaling,
            hessian,
            lipschitz,
            convexity,
            momentum,
            constraints: None,
        })
    }

    /// This design with `constraints` (built from it by
    /// [`super::constraints::ConstraintDesign::new`]): its runtime buffers then carry them and
    /// the controller solves the constrained QP (method §2.4.3) instead of the box QP.
    pub fn with_constraints(mut self, constraints: super::constraints::ConstraintDesign) -> Self {
        self.constraints = Some(Box::new(constraints));
        self
    }

    /// Decision variables n = Nc · NU.
    pub fn n(&self) -> usize {
        self.hessian.nrows()
    }

    /// (D H_U D)⁻¹, in f64 from a Cholesky factorisation (the Hessian is positive definite).
    pub fn hessian_inverse(&self) -> DMatrix<f64> {
        let mut inv = self
            .hessian
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| DMatrix::zeros(self.n(), self.n()));
        symmetrise(&mut inv);
        inv
    }

    /// κ = Lh/μ of the scaled Hessian.
    pub fn condition_number(&self) -> f64 {
        self.lipschitz / self.convexity
    }

    /// The full cost J of method §2.3 of absolute moves `u_moves` (n), evaluated directly from the
    /// predictor (independent of the QP form): ΔU = T⁻¹ (U − 1⊗u(k−1)), Y = K x̃ + L ΔU.
    pub fn full_cost(
        &self,
        dx: &DVector<f64>,
        y: &DVector<f64>,
        reference: &DVector<f64>,
        u_prev: &DVector<f64>,
        u_moves: &DVector<f64>,
    ) -> f64 {
        let p = &self.problem;
        let (nu, ny) = (p.model.nu(), p.model.ny());
        let (np, nc) = (p.prediction_horizon, p.control_horizon);
        let (yhat, du) = self.predict(dx, y, u_prev, u_moves);
        let mut j = 0.0;
        for i in 0..np {
            let e = yhat.rows(i * ny, ny) - reference;
            j += e.dot(&(&p.output_weight * &e));
        }
        for i in 0..nc {
            let d = du.rows(i * nu, nu);
            j += d.dot(&(&p.input_rate_weight * d));
        }
        j
    }

    /// The two terms of [`Self::full_cost`] separately: the output tracking ‖Y − Yr‖²_Q̄ and
    /// the move penalty ‖ΔU‖²_R̄ with this problem's R_Δu (for a controller that scales R_Δu
    /// online, as the fuzzy MPC does with its validity).
    pub fn cost_terms(
        &self,
        dx: &DVector<f64>,
        y: &DVector<f64>,
        reference: &DVector<f64>,
        u_prev: &DVector<f64>,
        u_moves: &DVector<f64>,
    ) -> (f64, f64) {
        let p = &self.problem;
        let (nu, ny) = (p.model.nu(), p.model.ny());
        let (np, nc) = (p.prediction_horizon, p.control_horizon);
        let (yhat, du) = self.predict(dx, y, u_prev, u_moves);
        let mut tracking = 0.0;
        for i in 0..np {
            let e = yhat.rows(i * ny, ny) - reference;
            tracking += e.dot(&(&p.output_weight * &e));
        }
        let mut moves = 0.0;
        for i in 0..nc {
            let d = du.rows(i * nu, nu);
            moves += d.dot(&(&p.input_rate_weight * d));
        }
        (tracking, moves)
    }

    /// Predicted outputs Y = K x̃ + L ΔU and the moves ΔU = T⁻¹ (U − 1⊗u(k−1)) of absolute
    /// moves `u_moves`.
    fn predict(
        &self,
        dx: &DVector<f64>,
        y: &DVector<f64>,
        u_prev: &DVector<f64>,
        u_moves: &DVector<f64>,
    ) -> (DVector<f64>, DVector<f64>) {
        let p = &self.problem;
        let (nu, ny) = (p.model.nu(), p.model.ny());
        let nc = p.control_horizon;
        let mut x_aug = DVector::zeros(dx.len() + ny);
        x_aug.rows_mut(0, dx.len()).copy_from(dx);
        x_aug.rows_mut(dx.len(), ny).copy_from(y);
        let du = move_difference_matrix(nu, nc)
            * (u_moves - DVector::from_fn(nc * nu, |i, _| u_prev[i % nu]));
        let yhat = &self.k * x_aug + &self.l * &du;
        (yhat, du)
    }

    /// The QP of one sample in unscaled U, with the constant that makes its cost the full J.
    pub fn qp_instance(
        &self,
        dx: &DVector<f64>,
        y: &DVector<f64>,
        reference: &DVector<f64>,
        u_prev: &DVector<f64>,
    ) -> QpInstance {
        let n = self.n();
        let nu = self.problem.model.nu();
        let linear = &self.state_gain_u * dx
            + &self.error_gain_u * (reference - y)
            + &self.input_gain_u * u_prev;
        let constant = self.full_cost(dx, y, reference, u_prev, &DVector::zeros(n));
        QpInstance {
            hessian: self.hessian_u.clone(),
            linear,
            constant,
            lower: DVector::from_fn(n, |i, _| self.problem.u_min[i % nu]),
            upper: DVector::from_fn(n, |i, _| self.problem.u_max[i % nu]),
        }
    }

    /// Radius-based cold-start bound Δ ≤ (Lh/2)·r² with r the diameter of the scaled box
    /// (method §2.6); `None` for an unbounded box.
    pub fn cold_start_gap(&self) -> Option<f64> {
        let nu = self.problem.model.nu();
        let r2: f64 = (0..self.n())
            .map(|i| {
                let w = (self.problem.u_max[i % nu] - self.problem.u_min[i % nu]) / self.scaling[i];
                w * w
            })
            .sum();
        r2.is_finite().then_some(0.5 * self.lipschitz * r2)
    }

    /// Iterations that certify suboptimality `epsilon` from a cold start (method §2.6), if the box
    /// is bounded.
    pub fn certified_iterations(&self, epsilon: f64) -> Option<u64> {
        self.cold_start_gap()
            .map(|gap| iteration_bound(self.lipschitz, self.convexity, gap, epsilon))
    }

    /// The runtime data in precision `R` (owned buffers; borrow them with
    /// [`ControllerBuffers::data`]).
    pub fn buffers<R: Real>(&self) -> ControllerBuffers<R> {
        let p = &self.problem;
        let (nx, nu, ny) = (p.model.nx(), p.model.nu(), p.model.ny());
        let n = self.n();
        let d = &self.scaling;
        let row_major = |m: &DMatrix<f64>, scale_rows: bool| -> Vec<R> {
            let mut v = Vec::with_capacity(m.len());
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    let s = if scale_rows { d[i] } else { 1.0 };
                    v.push(R::from_f64(s * m[(i, j)]));
                }
            }
            v
        };
        let to_vec = |v: &DVector<f64>| v.iter().map(|x| R::from_f64(*x)).collect::<Vec<R>>();
        // Rounding 1/Lh to the runtime precision must not lengthen the step past 1/Lh.
        let inv_lipschitz = R::from_f64(1.0 / self.lipschitz * (1.0 - 4.0 * R::EPSILON.to_f64()));
        ControllerBuffers {
            nx,
            nu,
            ny,
            nc: p.control_horizon,
            hessian: row_major(&self.hessian, false),
            hessian_inverse: row_major(&self.hessian_inverse(), false),
            inv_lipschitz,
            momentum: R::from_f64(self.momentum),
            state_gain: row_major(&self.state_gain_u, true),
            error_gain: row_major(&self.error_gain_u, true),
            input_gain: row_major(&self.input_gain_u, true),
            scaling: to_vec(d),
            u_min: to_vec(&p.u_min),
            u_max: to_vec(&p.u_max),
            lower: (0..n)
                .map(|i| R::from_f64(p.u_min[i % nu] / d[i]))
                .collect(),
            upper: (0..n)
                .map(|i| R::from_f64(p.u_max[i % nu] / d[i]))
                .collect(),
            reference_min: to_vec(&p.reference_min),
            reference_max: to_vec(&p.reference_max),
            constraints: self.constraints.as_ref().map(|c| c.buffers()),
        }
    }
}

fn symmetrise(m: &mut DMatrix<f64>) {
    let t = m.transpose();
    *m = (&*m + t) * 0.5;
}

/// Owned runtime data (the "flash image" on the host), in precision `R`; field meanings as in
/// [`ControllerParts`].
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)] // each field is documented on ControllerParts
pub struct ControllerBuffers<R> {
    pub nx: usize,
    pub nu: usize,
    pub ny: usize,
    pub nc: usize,
    pub hessian: Vec<R>,
    /// H⁻¹ of the scaled Hessian, for the exact finish (empty: finish unavailable).
    pub hessian_inverse: Vec<R>,
    pub inv_lipschitz: R,
    pub momentum: R,
    pub state_gain: Vec<R>,
    pub error_gain: Vec<R>,
    pub input_gain: Vec<R>,
    pub scaling: Vec<R>,
    pub u_min: Vec<R>,
    pub u_max: Vec<R>,
    pub lower: Vec<R>,
    pub upper: Vec<R>,
    pub reference_min: Vec<R>,
    pub reference_max: Vec<R>,
    /// The constrained QP's data (rate bounds, output limits), if the design has any.
    pub constraints: Option<super::constraints::ConstraintBuffers<R>>,
}

impl<R: Real> ControllerBuffers<R> {
    /// Borrows the buffers as checked runtime data.
    ///
    /// # Errors
    /// [`SetupError`] if the buffers were altered into an inconsistent state.
    pub fn data(&self) -> Result<ControllerData<'_, R>, SetupError> {
        ControllerData::new(ControllerParts {
            nx: self.nx,
            nu: self.nu,
            ny: self.ny,
            nc: self.nc,
            hessian: &self.hessian,
            inv_lipschitz: self.inv_lipschitz,
            momentum: self.momentum,
            state_gain: &self.state_gain,
            error_gain: &self.error_gain,
            input_gain: &self.input_gain,
            scaling: &self.scaling,
            u_min: &self.u_min,
            u_max: &self.u_max,
            lower: &self.lower,
            upper: &self.upper,
            reference_min: &self.reference_min,
            reference_max: &self.reference_max,
        })
        .and_then(|d| {
            if self.hessian_inverse.is_empty() {
                Ok(d)
            } else {
                d.with_hessian_inverse(&self.hessian_inverse)
            }
        })
        .and_then(|d| match &self.constraints {
            Some(c) => d.with_constraints(c.data()?),
            None => Ok(d),
        })
    }

    /// Scalars of constant data (what goes to flash).
    pub fn constant_len(&self) -> usize {
        self.hessian.len()
            + self.hessian_inverse.len()
            + 2
            + self.state_gain.len()
            + self.error_gain.len()
            + self.input_gain.len()
            + self.scaling.len()
            + self.u_min.len()
            + self.u_max.len()
            + self.lower.len()
            + self.upper.len()
            + self.reference_min.len()
            + self.reference_max.len()
            + self.constraints.as_ref().map_or(0, |c| c.constant_len())
    }
}
