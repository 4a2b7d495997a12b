//! How large a design a configuration may ask for.
//!
//! A configuration can come from a file the user did not write: `fgmpc replay` rebuilds the
//! controller from the YAML a bag carries. Validation therefore refuses, before anything is
//! allocated, every configuration whose design would form a matrix of more than
//! [`MAX_MATRIX_ENTRIES`] entries or would spend more than [`MAX_WORK`] multiply-adds in its
//! dense products, and every fuzzy configuration with more than [`MAX_MODELS`] local models.
//! The error names the field to lower and the limit.
//!
//! What the design of one linear MPC forms (NX̃ = NX + NY, n = Nc·NU, m = Np·NY; see
//! [`super::super::condense`] and [`super::super::predict`]):
//!
//! | matrix | entries |
//! |---|---|
//! | ZOH exponential (continuous models) | (NX + NU)² |
//! | augmented Ã | NX̃² |
//! | K | m · NX̃ |
//! | L, Lᵀ Q̄ | m · n |
//! | Q̄ = I_Np ⊗ Q_y (dense) | m² |
//! | R̄, T⁻¹, H_U, D H_U D | n² |
//!
//! and its dense products cost about (multiply-adds) the sum of `64·(NX + NU)³` (ZOH: Taylor
//! terms and squarings), `Np·NX̃²·(NX̃ + 2·NY)` (powers of Ã), `n·m²` (Lᵀ Q̄), `3·n²·m`
//! (Lᵀ Q̄ L and the gains), `n·m·NX̃` and `16·n³` (congruences, spectrum, inverse). The paper's
//! quadrotor controller (NX = 12, NU = 4, NY = 6, Np = 20, Nc = 3) forms at most 14 400 entries
//! and costs about 4.7·10⁵ multiply-adds; the budget admits, e.g., the quadrotor with Np = 300
//! and Nc = 60, and refuses Np = Nc = 400 (about 9·10¹⁰ multiply-adds by this count; 12–16 s)
//! or Np = 20 000 (a 115 GB Q̄).

use super::super::spec::PhFuzzyConfig;
use super::{ControllerConfig, SolverConfig, TimeDomain};
use nalgebra::DMatrix;

/// Largest matrix a design may form: 2²² entries (32 MiB of f64).
pub const MAX_MATRIX_ENTRIES: u64 = 1 << 22;

/// Largest number of multiply-adds the dense products of one design may take: 2·10⁹ by the
/// count above, which overestimates (the quadrotor with Np = 300, Nc = 60, 1.3·10⁹, designs in
/// 0.2 s in a release build; Np = Nc = 400, 9·10¹⁰, took 12 s). A fuzzy design pays it once per
/// local model, and its models together must stay below it.
pub const MAX_WORK: u64 = 2_000_000_000;

/// Most local models a fuzzy configuration may ask for (the runtime's limit,
/// [`crate::fuzzy::MAX_MODELS`]).
pub const MAX_MODELS: usize = crate::fuzzy::MAX_MODELS;

/// Most FGM iterations per step a configuration may ask for (`solver.iterations`): each
/// replayed or simulated step runs them all when the tolerance is 0.
pub const MAX_ITERATIONS: u32 = 100_000;

/// Most rounds of the active-set finish (`solver.polish_rounds`).
pub const MAX_POLISH_ROUNDS: u32 = 1_000;

/// Checks the solver's per-step budget against [`MAX_ITERATIONS`] and [`MAX_POLISH_ROUNDS`].
///
/// # Errors
/// `(field, message)` naming the field and the limit.
pub fn check_solver(solver: &SolverConfig) -> Result<(), (String, String)> {
    let over = |field: &str, got: u32, limit: u32, name: &str| {
        Err((
            field.to_string(),
            format!("must be ≤ {limit} (mpc_core::design::config::budget::{name}), got {got}"),
        ))
    };
    if solver.iterations > MAX_ITERATIONS {
        return over(
            "solver.iterations",
            solver.iterations,
            MAX_ITERATIONS,
            "MAX_ITERATIONS",
        );
    }
    if solver.polish_rounds > MAX_POLISH_ROUNDS {
        return over(
            "solver.polish_rounds",
            solver.polish_rounds,
            MAX_POLISH_ROUNDS,
            "MAX_POLISH_ROUNDS",
        );
    }
    Ok(())
}

/// Checks a fuzzy pH configuration: 1 ≤ `fuzzy.models` ≤ [`MAX_MODELS`], every local design
/// (NX = 3, NU = 1, NY = the output weights given, continuous) inside [`MAX_MATRIX_ENTRIES`],
/// all of them together inside [`MAX_WORK`], and the solver inside [`check_solver`].
///
/// # Errors
/// `(field, message)` naming the field (`fuzzy.models`, `fuzzy.prediction_horizon`, ...) and the
/// limit.
pub fn check_fuzzy(config: &PhFuzzyConfig) -> Result<(), (String, String)> {
    let f = &config.fuzzy;
    if f.models == 0 || f.models > MAX_MODELS {
        return Err((
            "fuzzy.models".into(),
            format!(
                "must lie in 1..={MAX_MODELS} (mpc_core::design::config::budget::MAX_MODELS), \
                 got {}",
                f.models
            ),
        ));
    }
    let size = DesignSize {
        nx: crate::plant::ph::NX,
        nu: 1,
        ny: f.output_weights.len().max(1),
        np: f.prediction_horizon,
        nc: f.control_horizon,
        continuous: true,
    };
    size.check("output_weights", f.models)
        .map_err(|(field, message)| (format!("fuzzy.{field}"), message))?;
    check_solver(&config.solver)
}

/// The sizes a design is formed from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DesignSize {
    /// Plant states NX.
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Outputs NY.
    pub ny: usize,
    /// Prediction horizon Np.
    pub np: usize,
    /// Control horizon Nc.
    pub nc: usize,
    /// Whether the model is discretised (ZOH) by the design.
    pub continuous: bool,
}

fn mul(factors: &[usize]) -> u64 {
    factors
        .iter()
        .fold(1u64, |acc, &f| acc.saturating_mul(f as u64))
}

impl DesignSize {
    /// The size of the design of `config` with model matrices `a`, `b`, `c` given in `time`.
    pub fn of(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
        config: &ControllerConfig,
        time: TimeDomain,
    ) -> Self {
        Self {
            nx: a.nrows(),
            nu: b.ncols(),
            ny: c.nrows(),
            np: config.prediction_horizon,
            nc: config.control_horizon,
            continuous: time == TimeDomain::Continuous,
        }
    }

    /// Entries of the model-only matrices: the ZOH exponential and Ã.
    pub fn model_entries(&self) -> u64 {
        let zoh = if self.continuous {
            mul(&[self.nx + self.nu, self.nx + self.nu])
        } else {
            0
        };
        zoh.max(mul(&[self.nx + self.ny, self.nx + self.ny]))
    }

    /// Entries of the largest matrix that grows with Np alone (Q̄, K).
    pub fn prediction_entries(&self) -> u64 {
        let m = self.np.saturating_mul(self.ny);
        mul(&[m, m]).max(mul(&[m, self.nx + self.ny]))
    }

    /// Entries of the largest matrix that grows with Nc (L, Lᵀ Q̄, H_U).
    pub fn control_entries(&self) -> u64 {
        let (n, m) = (
            self.nc.saturating_mul(self.nu),
            self.np.saturating_mul(self.ny),
        );
        mul(&[n, m]).max(mul(&[n, n]))
    }

    /// Entries of the largest matrix the design forms.
    pub fn largest_matrix(&self) -> u64 {
        self.model_entries()
            .max(self.prediction_entries())
            .max(self.control_entries())
    }

    /// Multiply-adds of the model's discretisation and of the powers of Ã.
    pub fn model_work(&self) -> u64 {
        let nxa = self.nx + self.ny;
        let zoh = if self.continuous {
            mul(&[64, self.nx + self.nu, self.nx + self.nu, self.nx + self.nu])
        } else {
            0
        };
        zoh.saturating_add(mul(&[self.np, nxa, nxa, nxa + 2 * self.ny]))
    }

    /// Multiply-adds of the condensing products (everything that grows with Nc).
    pub fn condensing_work(&self) -> u64 {
        let (n, m) = (
            self.nc.saturating_mul(self.nu),
            self.np.saturating_mul(self.ny),
        );
        mul(&[n, m, m])
            .saturating_add(mul(&[3, n, n, m]))
            .saturating_add(mul(&[n, m, self.nx + self.ny]))
            .saturating_add(mul(&[16, n, n, n]))
    }

    /// Multiply-adds of the whole design.
    pub fn work(&self) -> u64 {
        self.model_work().saturating_add(self.condensing_work())
    }

    /// Checks the size against [`MAX_MATRIX_ENTRIES`] and [`MAX_WORK`] (the latter divided by
    /// `designs`, the number of designs of this size the configuration asks for). `model`
    /// names the model's field.
    ///
    /// # Errors
    /// `(field, message)`: the field to lower (`model`, `prediction_horizon`,
    /// `control_horizon`) and what the design would need against which limit.
    pub fn check(&self, model: &str, designs: usize) -> Result<(), (String, String)> {
        let designs = designs.max(1) as u64;
        let what = format!(
            "NX = {}, NU = {}, NY = {}, Np = {}, Nc = {}",
            self.nx, self.nu, self.ny, self.np, self.nc
        );
        // Sizes saturate at u64::MAX: say so rather than print a wrong count.
        let count = |n: u64| {
            if n == u64::MAX {
                "over 2⁶⁴".to_string()
            } else {
                n.to_string()
            }
        };
        let entries = |field: &str, got: u64| {
            Err((
                field.to_string(),
                format!(
                    "the design would form a matrix of {} entries ({what}), above the limit \
                     of {MAX_MATRIX_ENTRIES} (mpc_core::design::config::budget::MAX_MATRIX_ENTRIES)",
                    count(got)
                ),
            ))
        };
        if self.model_entries() > MAX_MATRIX_ENTRIES {
            return entries(model, self.model_entries());
        }
        if self.prediction_entries() > MAX_MATRIX_ENTRIES {
            return entries("prediction_horizon", self.prediction_entries());
        }
        if self.control_entries() > MAX_MATRIX_ENTRIES {
            return entries("control_horizon", self.control_entries());
        }
        let budget = MAX_WORK / designs;
        let per = if designs > 1 {
            format!(" ({designs} designs share the limit of {MAX_WORK})")
        } else {
            String::new()
        };
        let work = |field: &str, got: u64| {
            Err((
                field.to_string(),
                format!(
                    "the design would take {} multiply-adds ({what}), above the limit of \
                     {budget}{per} (mpc_core::design::config::budget::MAX_WORK)",
                    count(got)
                ),
            ))
        };
        let model_only = DesignSize { nc: 0, ..*self };
        if model_only.work() > budget {
            // Only the model and Np contribute: a smaller Nc would not help.
            let field = if (DesignSize {
                np: 1,
                ..model_only
            })
            .work()
                > budget
            {
                model
            } else {
                "prediction_horizon"
            };
            return work(field, model_only.work());
        }
        if self.work() > budget {
            return work("control_horizon", self.work());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quadrotor(np: usize, nc: usize) -> DesignSize {
        DesignSize {
            nx: 12,
            nu: 4,
            ny: 6,
            np,
            nc,
            continuous: false,
        }
    }

    #[test]
    fn the_paper_design_is_far_inside_the_budget() {
        let q = quadrotor(20, 3);
        assert_eq!(q.largest_matrix(), 120 * 120);
        assert!(q.work() < 1_000_000, "{}", q.work());
        assert_eq!(q.check("model", 1), Ok(()));
        assert_eq!(quadrotor(300, 60).check("model", 1), Ok(()));
    }

    #[test]
    fn oversized_designs_name_the_field() {
        let (field, message) = quadrotor(20_000, 3).check("model", 1).unwrap_err();
        assert_eq!(field, "prediction_horizon");
        assert!(message.contains("14400000000 entries"), "{message}");
        assert!(message.contains("MAX_MATRIX_ENTRIES"), "{message}");
        let (field, message) = quadrotor(300, 300).check("model", 1).unwrap_err();
        assert_eq!(field, "control_horizon");
        assert!(message.contains("MAX_WORK"), "{message}");
        let (field, _) = quadrotor(usize::MAX, usize::MAX)
            .check("model", 1)
            .unwrap_err();
        assert_eq!(field, "prediction_horizon");
        let big = DesignSize {
            nx: 3000,
            ..quadrotor(1, 1)
        };
        assert_eq!(big.check("model.a", 1).unwrap_err().0, "model.a");
        let wide = DesignSize {
            nx: 400,
            continuous: true,
            ..quadrotor(1, 1)
        };
        assert_eq!(wide.check("model.a", 1).unwrap_err().0, "model.a");
    }

    #[test]
    fn designs_share_the_work_limit() {
        let ph = DesignSize {
            nx: 3,
            nu: 1,
            ny: 1,
            np: 400,
            nc: 400,
            continuous: true,
        };
        assert_eq!(ph.check("model", 1), Ok(()));
        assert_eq!(ph.check("model", 64).unwrap_err().0, "control_horizon");
    }
}
