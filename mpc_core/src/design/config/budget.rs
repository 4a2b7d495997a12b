//! How large a design a configuration may ask for.
//!
//! A configuration can come from a file the user did not write: `fgmpc replay` rebuilds the
//! controller from the YAML a bag carries. Validation therefore refuses, before anything is
//! allocated, every configuration whose design would form a matrix of more than
//! [`MAX_MATRIX_ENTRIES`] entries or would spend more than [`MAX_WORK`] multiply-adds in its
//! dense products, and every fuzzy configuration with more local models than its runtime holds
//! ([`MAX_MODELS`]) or than its clustering can place within [`MAX_CLUSTER_WORK`]
//! ([`MAX_CLUSTERED_MODELS`]),
//! or with more moves than its runtime holds (`fuzzy.control_horizon` ≤
//! [`crate::fgm::POLISH_MAX_VARIABLES`]). The error names the field to lower and the limit.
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

use super::super::fuzzy::{PH_CLUSTER_MAX_ITERATIONS, PH_CLUSTER_POINTS};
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

/// Most distance ratios the fuzzy c-means of a fuzzy pH design may take in its worst case
/// ([`PH_CLUSTER_MAX_ITERATIONS`] iterations of [`PH_CLUSTER_POINTS`]` · models²`): 5·10⁸,
/// about 1 s in a release build here (the clustering of 32 models, 5 394 iterations and
/// 1.1·10⁹ ratios, took 2.4 s), and about ten times that unoptimised (the corpus replay of
/// `fuzz_corpora`). A ratio is a division, unlike [`MAX_WORK`]'s vectorised multiply-adds.
pub const MAX_CLUSTER_WORK: u64 = 500_000_000;

/// Most local models a fuzzy pH configuration may ask for: the design finds their operating
/// points by fuzzy c-means, and this is the most models whose worst case stays inside
/// [`MAX_CLUSTER_WORK`] (15: 4.5·10⁸ ratios; the clustering of 15 models converges in far fewer
/// than [`PH_CLUSTER_MAX_ITERATIONS`] iterations, 1 605 at 16 models).
pub const MAX_CLUSTERED_MODELS: usize = clustered_models_within(MAX_CLUSTER_WORK);
const _: () = assert!(MAX_CLUSTERED_MODELS <= MAX_MODELS);

const fn clustered_models_within(work: u64) -> usize {
    let per_model_pair = (PH_CLUSTER_MAX_ITERATIONS * PH_CLUSTER_POINTS) as u64;
    let mut c = 1usize;
    while ((c + 1) * (c + 1)) as u64 * per_model_pair <= work {
        c += 1;
    }
    c
}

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

/// Checks a fuzzy pH configuration: 1 ≤ `fuzzy.models` ≤ [`MAX_MODELS`] and ≤
/// [`MAX_CLUSTERED_MODELS`], every local design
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
    if f.models > MAX_CLUSTERED_MODELS {
        return Err((
            "fuzzy.models".into(),
            format!(
                "the design clusters at most {MAX_CLUSTERED_MODELS} operating points \
                 (mpc_core::design::config::budget::MAX_CLUSTERED_MODELS: fuzzy c-means over \
                 {PH_CLUSTER_POINTS} points, up to {PH_CLUSTER_MAX_ITERATIONS} iterations, \
                 costs points · models² per iteration), got {}",
                f.models
            ),
        ));
    }
    // The fuzzy runtime blends the local plans in fixed arrays of the finish's size, on the
    // board as on the host (mpc_core::fuzzy): a longer control horizon cannot run.
    let moves = f.control_horizon;
    if moves > crate::fgm::POLISH_MAX_VARIABLES {
        return Err((
            "fuzzy.control_horizon".into(),
            format!(
                "the fuzzy controller blends at most {} moves (control_horizon times its one \
                 input; mpc_core::fgm::POLISH_MAX_VARIABLES), got {moves}",
                crate::fgm::POLISH_MAX_VARIABLES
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

/// A board the firmware image is linked for: its memories and what the image needs besides the
/// linear law's constants and RAM (measured, see [`LM4F120`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Board {
    /// Name in messages.
    pub name: &'static str,
    /// Flash bytes (`memory.x`).
    pub flash: u64,
    /// RAM bytes (`memory.x`).
    pub ram: u64,
    /// Flash of the image without the linear law's constants: code (both laws, the dual
    /// active-set solver, the link), the fuzzy pH law's constants, vector table.
    pub image_flash: u64,
    /// Flash of the dual active-set solve's copy for one block width, which an image whose
    /// constrained QP's blocks share a width carries besides the general one
    /// ([`ConstrainedFootprint::block_width`]).
    pub width_solve_flash: u64,
    /// RAM of the image without the linear law's state and workspace (which are static, in
    /// `.bss`): the stack of the link application serving both laws and the other statics.
    pub image_ram: u64,
}

/// [`Board::width_solve_flash`] of the LM4F120 image: the dual active-set solve compiled for one
/// block width (its scan, primal point and factor updates with rows of that constant length),
/// besides the general copy. Measured (`llvm-size` of the lm4f120 images built with the
/// generated `DUAL_BLOCK_WIDTH` and with it set to 0): 23 276 B for the AFTI-16 with its attack
/// limit (one dense block of width 6: 135 044 → 158 320 B), 19 492 B for the rate- and
/// tilt-limited quadrotor (blocks of width 3: 141 124 → 160 616 B); 24 KiB allowed.
pub const WIDTH_SOLVE_FLASH: u64 = 24 * 1024;

/// The Stellaris LM4F120 (256 KB flash, 32 KB SRAM, `firmware/memory.x`) with the firmware of
/// `firmware/`: both laws, the link, the watchdog.
///
/// `image_flash` and `image_ram` are measured (commit 2d41b5a + the generic linear law) and rounded
/// up. Flash of the lm4f120 image less the linear law's constants: 106 792 B with the quadrotor law
/// (109 224 B − 2 432 B), 104 304 B with a 4-state, 2-input model (box only), 108 236 B with it and
/// a soft output limit, 107 008 B with the quadrotor at Nc = 10, 111 000 B with the rate- and
/// tilt-limited quadrotor (code unrolled for the law's dimensions, both laws' dual active-set
/// paths, the pH law's 7 168 B of constants). The decoupled blocks of the constrained QP (method
/// §2.4.3) added about 10 KB of code to the constrained images: the AFTI-16 with its attack limit
/// 115 940 B → 125 920 B of flash (124 452 B without its 1 468 B of constants; `llvm-size` of the
/// `firmware_own_controller` images). The box QP's blocked FGM (method §2.5.1) added 6 360 B to the
/// quadrotor's lm4f120 image (126 504 B → 132 864 B, 450 B of it constants); the other images'
/// growth was not measured. The dual active-set solver's work of method §2.4.3 ("On the board":
/// kernels compiled once per block width, the evaluation's dot products out of line) added 280 B
/// to the AFTI-16 images (132 344 → 132 624 B with its attack limit, 131 156 B without its
/// constants; box only 127 944 → 128 224 B) and 1 340 B to the default lm4f120 image (the
/// quadrotor law: 135 792 → 137 132 B, 134 250 B without its 2 882 B of constants); its
/// small-case kernels after that (the two rows before the last of that table) 936 B more
/// (→ 138 068 B), and the work of its last row (the free responses' listed entries, the general
/// copy's share of the per-width copy's changes) 1 500 B more (138 128 → 139 628 B, 136 746 B
/// without its constants): 136 KiB allowed. RAM: the linear law's state and workspace are static (`.bss`,
/// counted from the dimensions); the rest is 8 B of statics and the stack of the link application
/// serving both laws, whose high-water mark QEMU measures at 8 440–8 512 B for all five laws above:
/// 10 KiB allowed. `tests/tests/firmware_own_controller.rs` checks that the estimate of a generated
/// controller covers the image built from it. (`firmware/memory-report.sh` budgets a 16 KiB stack
/// and wants 25 % headroom: a stricter rule, for the images this repository ships.)
pub const LM4F120: Board = Board {
    name: "LM4F120",
    flash: 256 * 1024,
    ram: 32 * 1024,
    image_flash: 136 * 1024,
    width_solve_flash: WIDTH_SOLVE_FLASH,
    image_ram: 10 * 1024,
};

/// The sizes that decide a linear law's memory on the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinearFootprint {
    /// Plant states NX.
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Outputs NY.
    pub ny: usize,
    /// Control horizon NC.
    pub nc: usize,
    /// The constrained QP's sizes, if the law has constraints beyond the box.
    pub constraints: Option<ConstrainedFootprint>,
    /// The box QP's decoupled blocks (method §2.5.1), if any: their floats (H_b, H_b⁻¹, steps,
    /// momenta, bounds in block order) and the `u16` entries of their list (1 + B + n).
    pub box_blocks: Option<(usize, usize)>,
}

/// The sizes of a constrained QP (method §2.4.3) that decide its memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConstrainedFootprint {
    /// Rows m (box, rate, soft output).
    pub rows: usize,
    /// Hard rows (box and rate).
    pub hard_rows: usize,
    /// Constrained outputs NYC.
    pub nyc: usize,
    /// Whether there are rate bounds (NU entries of δ).
    pub rate: bool,
    /// Whether the constrained outputs have their own map C_c (NYC × NX).
    pub output_map: bool,
    /// Decoupled blocks of the QP (`None`: one dense block): the factors' floats Σ n_b², the
    /// rows' Σ m_b·n_b, and the block lists' `u16` entries (1 + 3B + n + m).
    pub blocks: Option<(usize, usize, usize)>,
    /// `u16` entries of the soft rows' pattern of non-zero free-response gains (0: dense).
    pub pattern: usize,
    /// The width all the QP's blocks share, which the firmware compiles its solve for
    /// ([`ConstraintBuffers::block_width`](super::super::constraints::ConstraintBuffers::block_width);
    /// 0: none, the general copy alone).
    pub block_width: usize,
}

impl LinearFootprint {
    /// The sizes of the runtime data `b` (with constraints `c`, if any).
    pub fn of(
        b: &super::super::condense::ControllerBuffers<f32>,
        c: Option<&super::super::constraints::ConstraintBuffers<f32>>,
    ) -> Self {
        Self {
            nx: b.nx,
            nu: b.nu,
            ny: b.ny,
            nc: b.nc,
            constraints: c.map(|c| ConstrainedFootprint {
                rows: c.qp.m,
                hard_rows: c.qp.hard_rows,
                nyc: c.output_min.len(),
                rate: !c.rate_max.is_empty(),
                output_map: !c.output_map.is_empty(),
                blocks: (!c.qp.blocks.is_empty()).then_some((
                    c.qp.factor.len(),
                    c.qp.rows.len(),
                    c.qp.blocks.len(),
                )),
                pattern: c.output_pattern.len(),
                block_width: c.block_width(),
            }),
            box_blocks: b
                .blocks
                .as_ref()
                .map(|k| (k.constant_len(), k.blocks.len())),
        }
    }

    /// Decision variables n = NC · NU.
    pub fn n(&self) -> usize {
        self.nc * self.nu
    }

    /// Bytes of the generated controller constants (f32, `u16` row indices), from the
    /// dimensions: H and H⁻¹ (n² each), F_Δx, G, P (n · (NX + NY + NU)), D and the scaled box
    /// (3n), the input box and the reference envelope (2 NU + 2 NY), C (NY · NX), the initial
    /// input (NU); with constraints the factor R (n²), the rows M (m · n), the soft penalties,
    /// δ, C_c, the output limits (2 NYC), E and V (soft rows · (NX + NU), or with their
    /// pattern its listed entries and the pattern itself) and the soft rows' output indices
    /// (with decoupled blocks, their factors and rows instead of R and M, and the block
    /// lists); with the box QP's blocks, their data and list.
    pub fn constant_bytes(&self) -> u64 {
        let (nx, nu, ny, n) = (self.nx, self.nu, self.ny, self.n());
        let mut floats = mul(&[2, n, n])
            .saturating_add(mul(&[n, nx + ny + nu]))
            .saturating_add(mul(&[3, n]))
            .saturating_add(mul(&[2, nu + ny]))
            .saturating_add(mul(&[ny, nx]))
            .saturating_add(nu as u64);
        let mut indices = 0u64;
        if let Some(c) = &self.constraints {
            let soft = c.rows.saturating_sub(c.hard_rows);
            let (factor, rows, lists) = match c.blocks {
                Some((f, r, l)) => (f as u64, r as u64, l as u64),
                None => (mul(&[n, n]), mul(&[c.rows, n]), 0),
            };
            floats = floats
                .saturating_add(factor)
                .saturating_add(rows)
                .saturating_add(soft as u64)
                .saturating_add(if c.rate { nu as u64 } else { 0 })
                .saturating_add(if c.output_map { mul(&[c.nyc, nx]) } else { 0 })
                .saturating_add(mul(&[2, c.nyc]))
                .saturating_add(if c.pattern > 0 {
                    // E and V's listed entries alone: one per listed column.
                    c.pattern.saturating_sub(soft) as u64
                } else {
                    mul(&[soft, nx + nu])
                });
            indices = (soft as u64)
                .saturating_add(lists)
                .saturating_add(c.pattern as u64);
        }
        if let Some((f, l)) = self.box_blocks {
            floats = floats.saturating_add(f as u64);
            indices = indices.saturating_add(l as u64);
        }
        floats
            .saturating_mul(4)
            .saturating_add(indices.saturating_mul(2))
    }

    /// Floats of the law's state ([`crate::controller::state_len`], or
    /// [`crate::controller::state_len_constrained`] with constraints).
    pub fn state_len(&self) -> usize {
        let n = self.n();
        match &self.constraints {
            None => crate::controller::state_len(self.nx, self.nu, n),
            Some(c) => crate::controller::state_len_constrained(self.nx, self.nu, n, c.rows),
        }
    }

    /// Floats of the law's workspace ([`crate::controller::workspace_len`], or
    /// [`crate::controller::workspace_len_constrained`] with constraints).
    pub fn workspace_len(&self) -> usize {
        let n = self.n();
        match &self.constraints {
            None => crate::controller::workspace_len(self.nx, self.ny, n),
            Some(c) => {
                crate::controller::workspace_len_constrained(self.nx, self.ny, n, c.rows, c.nyc)
            }
        }
    }

    /// Bytes of the law's static RAM: state and workspace (f32).
    pub fn ram_bytes(&self) -> u64 {
        mul(&[4, self.state_len() + self.workspace_len()])
    }
}

/// A linear law's memory on a board: its constants and RAM, and the whole image's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoardFootprint {
    /// The board.
    pub board: Board,
    /// The law's sizes.
    pub law: LinearFootprint,
    /// Bytes of its constants (flash).
    pub constants: u64,
    /// Bytes of its state and workspace (static RAM).
    pub law_ram: u64,
    /// The image's flash: [`Board::image_flash`] + the constants (+
    /// [`Board::width_solve_flash`] for a law with a block width).
    pub flash: u64,
    /// The image's RAM: [`Board::image_ram`] + the law's RAM.
    pub ram: u64,
}

impl Board {
    /// The memory of an image carrying the linear law of sizes `law`.
    pub fn footprint(&self, law: &LinearFootprint) -> BoardFootprint {
        let constants = law.constant_bytes();
        let law_ram = law.ram_bytes();
        let width_solve = match law.constraints {
            Some(c) if c.block_width != 0 => self.width_solve_flash,
            _ => 0,
        };
        BoardFootprint {
            board: *self,
            law: *law,
            constants,
            law_ram,
            flash: self
                .image_flash
                .saturating_add(width_solve)
                .saturating_add(constants),
            ram: self.image_ram.saturating_add(law_ram),
        }
    }
}

impl BoardFootprint {
    /// Checks that the image fits the board: flash and RAM within the board's, and the
    /// dimensions within the link's frames (NX ≤ 16 states, NY ≤ 8 references, NU ≤ 8 inputs).
    ///
    /// # Errors
    /// A message with the computed flash and RAM against the board's (or the dimension that
    /// does not fit a frame).
    pub fn check(&self) -> Result<(), String> {
        use crate::link::{MAX_INPUT, MAX_REFERENCE, MAX_STATE};
        let l = &self.law;
        let b = &self.board;
        for (what, got, limit) in [
            ("plant states NX", l.nx, MAX_STATE),
            ("outputs (references) NY", l.ny, MAX_REFERENCE),
            ("inputs NU", l.nu, MAX_INPUT),
        ] {
            if got > limit {
                return Err(format!(
                    "does not fit the {} link: {what} = {got}, a frame carries at most {limit} \
                     (mpc_core::link)",
                    b.name
                ));
            }
        }
        if self.flash > b.flash || self.ram > b.ram {
            return Err(format!(
                "does not fit the {}: {self} (NX = {}, NU = {}, NY = {}, Nc = {}{}; lower \
                 control_horizon or the model's size)",
                b.name,
                l.nx,
                l.nu,
                l.ny,
                l.nc,
                match &l.constraints {
                    None => String::new(),
                    Some(c) => format!(", {} constraint rows", c.rows),
                }
            ));
        }
        Ok(())
    }
}

impl core::fmt::Display for BoardFootprint {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let b = &self.board;
        let flash_over = if self.flash > b.flash {
            " (too large)"
        } else {
            ""
        };
        let ram_over = if self.ram > b.ram { " (too large)" } else { "" };
        write!(
            f,
            "flash {} B of {} B{flash_over} ({} B of controller constants), RAM {} B of {} \
             B{ram_over} ({} B of controller state and workspace)",
            self.flash, b.flash, self.constants, self.ram, b.ram, self.law_ram
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clustering_bound_is_the_most_models_inside_the_work_budget() {
        let worst = |c: usize| (PH_CLUSTER_MAX_ITERATIONS * PH_CLUSTER_POINTS * c * c) as u64;
        assert_eq!(MAX_CLUSTERED_MODELS, 15);
        assert!(worst(MAX_CLUSTERED_MODELS) <= MAX_CLUSTER_WORK);
        assert!(worst(MAX_CLUSTERED_MODELS + 1) > MAX_CLUSTER_WORK);
    }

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
    fn a_fuzzy_control_horizon_beyond_the_runtime_is_refused_by_name() {
        // Found by `cargo fuzz run controller_yaml`: Nc = 68 validated and designed, and only
        // the runtime data refused it (fuzz/regressions/controller_yaml/).
        let mut c = PhFuzzyConfig::default();
        c.fuzzy.control_horizon = 68;
        c.fuzzy.prediction_horizon = 79;
        let (field, message) = check_fuzzy(&c).unwrap_err();
        assert_eq!(field, "fuzzy.control_horizon");
        assert!(
            message.contains("at most 64") && message.contains("got 68"),
            "{message}"
        );
        c.fuzzy.control_horizon = 64;
        assert_eq!(check_fuzzy(&c), Ok(()));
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
