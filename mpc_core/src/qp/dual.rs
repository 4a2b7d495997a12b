//! A dual active-set method (Goldfarb–Idnani family, in the form of DAQP: a primal active-set
//! method applied to the dual) for a strictly convex QP with general two-sided rows, hard or
//! soft (method §2.4.3).
//!
//! ```text
//! minimise   ½ zᵀ H z + fᵀ z + Σ_soft ρ_r s_r
//! subject to lo_r ≤ a_r z ≤ hi_r                 (hard rows r < m_h)
//!            lo_r − s_r ≤ a_r z ≤ hi_r + s_r,  s_r ≥ 0   (soft rows r ≥ m_h)
//! ```
//!
//! The constant data is the upper Cholesky factor R of H (H = Rᵀ R) and the rows in the dual
//! metric, M = A R⁻¹ (m × n), both computed offline. With v = R⁻ᵀ f and multipliers λ the primal
//! point is z = −R⁻¹ (v + Mᵀ λ); the multipliers of the soft rows are capped, |λ_r| ≤ ρ_r, which
//! is exactly the dual of the slack formulation above. The solve works with u = R z (row r's
//! activity is M_r u) and forms z = R⁻¹ u once, when it ends.

// Index loops mirror the matrix algebra (rows of row-major slices).
#![allow(clippy::needless_range_loop)]

// On hosts the small kernels of a block's solve (the triangular solves and products, the Gram
// entries and refactorisation, the refined primal point, the warm start's checks, the pass over
// the rows, the blocks' iterator) are inlined into it: `#[cfg_attr(not(target_arch = "arm"),
// inline(always))]`, the same operations in the same order. A settled warm solve of the limited
// quadrotor took 13 980 host instructions before, 13 380 after (callgrind on
// `mpc_core/examples/constrained_warm_profile.rs solve 10`, samples 40–159). The board keeps the
// calls: inlined copies would cost flash, and its counts are asserted as they are. On hosts the
// whole block solve is also compiled once per small width (`solve_dense`): 11 645 → 10 473 host
// instructions per solve and 18 848 → 17 357 per step on the same example, the board's one copy
// unchanged (a copy per width there costs about 8 KB of flash each).
//
// On every target the pass over the rows and the primal point are compiled once per block width
// of 2 to 4 variables besides the general width (`exact_candidate`, `Working::primal`): the width
// known to the compiler unrolls the rows' dot products, the same sums in the same order. On the
// board the limited quadrotor's blocks (3 variables each) took 59 520 → 51 390 instructions in its
// largest warm step for about 4 KB of flash, which `dot_cold` in the (cold) evaluation gives back
// (method §2.4.3, "On the board"). A one-variable block takes the general width: its rows are a
// single product, and a copy of its own cost 1.1 KB of flash. The Gram solve stays one
// out-of-line copy on the board, with working sets of up to three rows written out.

/// `$body` with `$w` bound to the block width `$n`: a constant for the common small blocks of 2
/// to 4 variables (the compiler unrolls their rows' dot products, the same sums in the same
/// order), any width otherwise. One copy of `$body` per arm.
macro_rules! by_width {
    ($n:expr, $w:ident => $body:expr) => {
        match $n {
            2 => {
                let $w = 2;
                $body
            }
            3 => {
                let $w = 3;
                $body
            }
            4 => {
                let $w = 4;
                $body
            }
            $w => $body,
        }
    };
}

use crate::fgm::SetupError;
use crate::real::{all_finite, Real};

/// Row states in the integer workspace.
const FREE: u16 = 0;
const ACTIVE_UPPER: u16 = 1;
const ACTIVE_LOWER: u16 = 2;
const SATURATED_UPPER: u16 = 3;
const SATURATED_LOWER: u16 = 4;

/// Largest number of rows (indices are stored as `u16`).
pub const MAX_ROWS: usize = u16::MAX as usize;

/// One entry of the solver's integer workspace (a row's state or a working-set index, all
/// below 2¹⁶): a `u16`, or a scalar of the law itself — every integer below 2¹⁶ is exact in f32
/// and f64 — so that a control law can keep the working set in its own float state between
/// samples (the warm start) without a second kind of storage.
pub trait Slot: Copy {
    /// The stored index.
    fn get(self) -> u16;
    /// Stores an index.
    fn put(value: u16) -> Self;
    /// Whether this is exactly `put(0)` (all bits zero): then `get()` is 0. Cheaper than
    /// `get()` for a float slot (no conversion); a slot that reads as 0 without being
    /// `put(0)` (a corrupted entry) answers false and is read by `get()` instead.
    fn is_put_zero(self) -> bool;
}

impl Slot for u16 {
    #[inline(always)]
    fn get(self) -> u16 {
        self
    }
    #[inline(always)]
    fn put(value: u16) -> Self {
        value
    }
    #[inline(always)]
    fn is_put_zero(self) -> bool {
        self == 0
    }
}

impl Slot for f32 {
    #[inline(always)]
    fn get(self) -> u16 {
        // A corrupted entry becomes some index < 2¹⁶, which every use bounds-checks. Through u32
        // (one saturating conversion, a single instruction on the FPU) and truncated: the same
        // value for every stored index, without clamping to 2¹⁶ − 1 on every read.
        (self as u32) as u16
    }
    #[inline(always)]
    fn put(value: u16) -> Self {
        f32::from(value)
    }
    #[inline(always)]
    fn is_put_zero(self) -> bool {
        self.to_bits() == 0
    }
}

impl Slot for f64 {
    #[inline(always)]
    fn get(self) -> u16 {
        // The low 16 bits of the mantissa of self + 2⁵²: exactly the stored index for every
        // integer 0 … 2¹⁶ − 1 (the sum is exact, its unit in the last place 1), some index < 2¹⁶
        // for a corrupted entry. An add and a move, where the saturating `as u16` of the host
        // (NaN and range checks around a truncating conversion) read every row state at several
        // times that cost.
        (self + 4_503_599_627_370_496.0).to_bits() as u16
    }
    #[inline(always)]
    fn put(value: u16) -> Self {
        f64::from(value)
    }
    #[inline(always)]
    fn is_put_zero(self) -> bool {
        self.to_bits() == 0
    }
}

/// The slices a [`DualQp`] is built from.
#[derive(Clone, Copy, Debug)]
pub struct DualQpParts<'a, R> {
    /// Variables n.
    pub n: usize,
    /// Upper Cholesky factor R of H (H = Rᵀ R), n × n row-major; entries below the diagonal are
    /// not read.
    pub factor: &'a [R],
    /// M = A R⁻¹, m × n row-major: the rows of the constraints in the dual metric.
    pub rows: &'a [R],
    /// Rows `0..hard_rows` are hard, the others soft.
    pub hard_rows: usize,
    /// ρ_r of each soft row (m − hard_rows entries, > 0).
    pub penalty: &'a [R],
    /// Decoupled blocks, or empty for one dense block (the layout above). With B blocks:
    /// `[B, n₀, m₀, h₀, …, n_{B−1}, m_{B−1}, h_{B−1}, vars…, rows…]`: block b owns n_b
    /// variables and m_b rows, its first h_b rows hard (global index < `hard_rows`) and the
    /// others soft; `vars` (n) lists the variables block after block, `rows` (m) the rows
    /// (global indices). Then `factor` holds the blocks' factors R_b (n_b × n_b each, one after
    /// another), `rows` their M_b = A_b R_b⁻¹ (m_b × n_b, local row order) and `penalty` the soft
    /// rows' ρ in block order. No row or Hessian entry may couple two blocks: the QP is then the
    /// sum of B independent QPs, each solved by itself (method §2.4.3).
    pub blocks: &'a [u16],
}

/// Constant data of the QP (flash): H = Rᵀ R as its factor, the rows M = A R⁻¹ and the soft
/// penalties.
///
/// # Memory
/// Borrows `n² + m·n + (m − m_h)` scalars.
#[derive(Clone, Copy, Debug)]
pub struct DualQp<'a, R> {
    n: usize,
    m: usize,
    hard_rows: usize,
    factor: &'a [R],
    rows: &'a [R],
    penalty: &'a [R],
    blocks: &'a [u16],
}

/// Where a block's variables and rows sit in the whole QP.
#[derive(Clone, Copy, Debug)]
pub enum BlockLists<'a> {
    /// The block is the whole (dense) QP.
    Identity,
    /// Global indices of the block's variables and rows.
    Listed {
        /// Variables (n_b).
        vars: &'a [u16],
        /// Rows (m_b), hard ones first.
        rows: &'a [u16],
    },
}

/// The blocks of a [`DualQp`], in order ([`DualQp::blocks`]): running offsets into the
/// concatenated factors, rows, penalties and lists.
#[derive(Clone, Copy, Debug)]
pub struct Blocks<'a, R> {
    qp: DualQp<'a, R>,
    /// The variable and row lists of all blocks (empty for a dense QP).
    var_lists: &'a [u16],
    row_lists: &'a [u16],
    next: usize,
    factor: usize,
    rows: usize,
    penalty: usize,
    vars: usize,
    row_list: usize,
}

impl<'a, R: Real> Iterator for Blocks<'a, R> {
    type Item = (DualQp<'a, R>, BlockLists<'a>);

    #[cfg_attr(not(target_arch = "arm"), inline(always))]
    fn next(&mut self) -> Option<Self::Item> {
        let qp = &self.qp;
        if self.next >= qp.block_count() {
            return None;
        }
        self.next += 1;
        if qp.blocks.is_empty() {
            return Some((*qp, BlockLists::Identity));
        }
        let (nb, mb, hb) = qp.block_size(self.next - 1);
        let (vars, rows) = (self.var_lists, self.row_lists);
        let sub = DualQp {
            n: nb,
            m: mb,
            hard_rows: hb,
            factor: &qp.factor[self.factor..self.factor + nb * nb],
            rows: &qp.rows[self.rows..self.rows + mb * nb],
            penalty: &qp.penalty[self.penalty..self.penalty + mb - hb],
            blocks: &[],
        };
        let lists = BlockLists::Listed {
            vars: &vars[self.vars..self.vars + nb],
            rows: &rows[self.row_list..self.row_list + mb],
        };
        self.factor += nb * nb;
        self.rows += mb * nb;
        self.penalty += mb - hb;
        self.vars += nb;
        self.row_list += mb;
        Some((sub, lists))
    }
}

/// Whether `list` holds each of 0..len exactly once.
fn is_permutation(list: &[u16], len: usize) -> bool {
    if list.len() != len {
        return false;
    }
    // No allocation and no scratch in a no_std setup check: pairwise, O(len²), once at setup.
    list.iter()
        .enumerate()
        .all(|(a, &x)| usize::from(x) < len && list[..a].iter().all(|&y| y != x))
}

/// Floats of the blocked solve's workspace: the multipliers of every block (n), then, reused
/// block after block, a dense workspace for the widest block without its multipliers
/// (n_b² + 6n_b), the block's f and z (2n_b) and its right-hand sides (2m_b).
const fn block_floats(n: usize, widest: usize, tallest: usize) -> usize {
    n + widest * widest + 8 * widest + 2 * tallest
}

impl<'a, R: Real> DualQp<'a, R> {
    /// Checks and wraps the parts.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] for lengths that do not fit (or more than [`MAX_ROWS`] rows),
    /// [`SetupError::Value`] for a non-finite entry, a non-positive diagonal of R or a
    /// non-positive penalty.
    pub fn new(p: DualQpParts<'a, R>) -> Result<Self, SetupError> {
        if !p.blocks.is_empty() {
            return Self::new_blocks(p);
        }
        let n = p.n;
        if n == 0 || p.factor.len() != n * n {
            return Err(SetupError::Dimension("factor must be n×n with n ≥ 1"));
        }
        let m = p.rows.len() / n;
        if m * n != p.rows.len() {
            return Err(SetupError::Dimension("rows must be m×n"));
        }
        if m > MAX_ROWS {
            return Err(SetupError::Dimension("at most 65535 rows"));
        }
        if p.hard_rows > m || p.penalty.len() != m - p.hard_rows {
            return Err(SetupError::Dimension(
                "penalty must have one entry per soft row (m − hard_rows)",
            ));
        }
        if !all_finite(p.factor) || !all_finite(p.rows) {
            return Err(SetupError::Value("factor or rows have a non-finite entry"));
        }
        if !(0..n).all(|i| p.factor[i * n + i] > R::ZERO) {
            return Err(SetupError::Value("the diagonal of the factor must be > 0"));
        }
        if !p.penalty.iter().all(|r| r.is_finite() && *r > R::ZERO) {
            return Err(SetupError::Value("penalties must be finite and > 0"));
        }
        Ok(Self {
            n,
            m,
            hard_rows: p.hard_rows,
            factor: p.factor,
            rows: p.rows,
            penalty: p.penalty,
            blocks: &[],
        })
    }

    /// [`DualQp::new`] for parts with decoupled blocks: every block is checked as a dense QP
    /// of its own, the lists as permutations, and the blocks' workspace against
    /// [`QpWork::floats_len`]`(n)`.
    fn new_blocks(p: DualQpParts<'a, R>) -> Result<Self, SetupError> {
        let (n, s) = (p.n, p.blocks);
        let count = usize::from(s[0]);
        if count == 0 || s.len() < 1 + 3 * count {
            return Err(SetupError::Dimension(
                "blocks: B ≥ 1 and three sizes per block",
            ));
        }
        let sizes = &s[1..1 + 3 * count];
        let sum = |k: usize| {
            (0..count)
                .map(|b| usize::from(sizes[3 * b + k]))
                .sum::<usize>()
        };
        let m = sum(1);
        if n == 0 || sum(0) != n || m > MAX_ROWS || s.len() != 1 + 3 * count + n + m {
            return Err(SetupError::Dimension(
                "blocks: the sizes must add up to n and m, with n + m listed indices",
            ));
        }
        if p.hard_rows > m || p.penalty.len() != m - p.hard_rows || sum(2) != p.hard_rows {
            return Err(SetupError::Dimension(
                "penalty must have one entry per soft row (m − hard_rows), and the blocks' hard rows add up to hard_rows",
            ));
        }
        let (vars, rows) = s[1 + 3 * count..].split_at(n);
        if !is_permutation(vars, n) || !is_permutation(rows, m) {
            return Err(SetupError::Dimension(
                "blocks: vars and rows must list every variable and row once",
            ));
        }
        let qp = Self {
            n,
            m,
            hard_rows: p.hard_rows,
            factor: p.factor,
            rows: p.rows,
            penalty: p.penalty,
            blocks: s,
        };
        let (mut factor_len, mut rows_len, mut widest, mut tallest) = (0, 0, 0, 0);
        let (mut v0, mut r0) = (0, 0);
        for b in 0..count {
            let (nb, mb, hb) = qp.block_size(b);
            let block_rows = &rows[r0..r0 + mb];
            let hard_first = block_rows[..hb.min(mb)]
                .iter()
                .all(|&r| usize::from(r) < p.hard_rows)
                && block_rows[hb.min(mb)..]
                    .iter()
                    .all(|&r| usize::from(r) >= p.hard_rows);
            if nb == 0 || hb > mb || !hard_first {
                return Err(SetupError::Dimension(
                    "blocks: each block has ≥ 1 variable and its hard rows first",
                ));
            }
            factor_len += nb * nb;
            rows_len += mb * nb;
            widest = widest.max(nb);
            tallest = tallest.max(mb);
            v0 += nb;
            r0 += mb;
        }
        debug_assert_eq!((v0, r0), (n, m));
        if p.factor.len() != factor_len || p.rows.len() != rows_len {
            return Err(SetupError::Dimension(
                "blocks: factor must hold Σ n_b² and rows Σ m_b·n_b entries",
            ));
        }
        if block_floats(n, widest, tallest) > QpWork::<R>::floats_len(n) {
            return Err(SetupError::Dimension(
                "blocks: their workspace exceeds the dense one (n² + 7n); use one block",
            ));
        }
        for (sub, _) in qp.blocks() {
            // Each block's own checks (finite entries, diagonal, penalties).
            Self::new(sub.parts())?;
        }
        Ok(qp)
    }

    /// The parts this QP was built from.
    pub fn parts(&self) -> DualQpParts<'a, R> {
        DualQpParts {
            n: self.n,
            factor: self.factor,
            rows: self.rows,
            hard_rows: self.hard_rows,
            penalty: self.penalty,
            blocks: self.blocks,
        }
    }

    /// Decoupled blocks B (1 for a dense QP).
    pub fn block_count(&self) -> usize {
        if self.blocks.is_empty() {
            1
        } else {
            usize::from(self.blocks[0])
        }
    }

    /// The width every block has (n for a dense QP), or `None` when they differ: the
    /// `WIDTH` a caller may compile the solve for
    /// ([`MpcConstraints::solve_for_width`](super::MpcConstraints::solve_for_width)).
    pub fn uniform_width(&self) -> Option<usize> {
        if self.blocks.is_empty() {
            return Some(self.n);
        }
        let first = self.block_size(0).0;
        (1..self.block_count())
            .all(|b| self.block_size(b).0 == first)
            .then_some(first)
    }

    /// (n_b, m_b, h_b) of block `b` (of a blocked QP).
    fn block_size(&self, b: usize) -> (usize, usize, usize) {
        let s = &self.blocks[1 + 3 * b..4 + 3 * b];
        (usize::from(s[0]), usize::from(s[1]), usize::from(s[2]))
    }

    /// Block `b` as a dense QP of its own, with its global variables and rows (a dense QP is
    /// its own single block); `None` past the last block.
    pub fn block(&self, b: usize) -> Option<(DualQp<'a, R>, BlockLists<'a>)> {
        self.blocks().nth(b)
    }

    /// The blocks in order, each as a dense QP of its own with its global variables and rows
    /// (a dense QP: itself, once).
    pub fn blocks(&self) -> Blocks<'a, R> {
        let (var_lists, row_lists) = if self.blocks.is_empty() {
            (&[][..], &[][..])
        } else {
            self.blocks[1 + 3 * self.block_count()..].split_at(self.n)
        };
        Blocks {
            qp: *self,
            var_lists,
            row_lists,
            next: 0,
            factor: 0,
            rows: 0,
            penalty: 0,
            vars: 0,
            row_list: 0,
        }
    }

    /// Variables n.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Rows m.
    pub fn m(&self) -> usize {
        self.m
    }
    /// Hard rows m_h (the first ones).
    pub fn hard_rows(&self) -> usize {
        self.hard_rows
    }
    /// The factor R, n × n row-major (upper triangle).
    pub fn factor(&self) -> &'a [R] {
        self.factor
    }
    /// The rows M = A R⁻¹, m × n row-major.
    pub fn rows(&self) -> &'a [R] {
        self.rows
    }
    /// The soft penalties ρ (m − m_h).
    pub fn penalty(&self) -> &'a [R] {
        self.penalty
    }

    fn row(&self, r: usize) -> &'a [R] {
        &self.rows[r * self.n..(r + 1) * self.n]
    }

    /// The cap on |λ_r|: ρ_r for a soft row, `None` for a hard one.
    fn cap(&self, r: usize) -> Option<R> {
        if r < self.hard_rows {
            None
        } else {
            Some(self.penalty[r - self.hard_rows])
        }
    }

    /// Row activities `A z` (m) of a point `z`, using `scratch` (n) for `R z` (block by block
    /// for a blocked QP).
    pub fn activities(&self, z: &[R], scratch: &mut [R], out: &mut [R]) {
        let n = self.n;
        if self.blocks.is_empty() {
            upper_times(self.factor, z, &mut scratch[..n], n);
            for r in 0..self.m.min(out.len()) {
                out[r] = dot(self.row(r), &scratch[..n]);
            }
            return;
        }
        for (sub, lists) in self.blocks() {
            let BlockLists::Listed { vars, rows } = lists else {
                unreachable!("a blocked QP lists its blocks")
            };
            let u = &mut scratch[..sub.n];
            block_times(&sub, vars, z, u);
            for (r, &g) in rows.iter().enumerate() {
                if let Some(o) = out.get_mut(usize::from(g)) {
                    *o = dot(sub.row(r), u);
                }
            }
        }
    }
}

/// Iteration cap and tolerances of [`solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings<R> {
    /// Hard cap on active-set iterations (each one working-set change or one equality-
    /// constrained solve); the work per iteration is bounded, so this bounds the work per solve.
    pub max_iterations: u32,
    /// Feasibility tolerance τ, relative: a row counts as violated when it exceeds its bound by
    /// more than τ·(1 + |bound|) (rows are in their physical units).
    pub tolerance: R,
    /// Start from the working set and multipliers left in the workspace by the previous solve
    /// (they are dual feasible for any new right-hand side); otherwise from λ = 0.
    pub warm_start: bool,
}

/// Default iteration cap of [`QpSettings`].
pub const DEFAULT_MAX_ITERATIONS: u32 = 200;

/// The default feasibility tolerance for precision `R`: 1e-9 in f64, 1e-5 in f32.
pub fn default_tolerance<R: Real>() -> R {
    if R::EPSILON.to_f64() < 1e-10 {
        R::from_f64(1e-9)
    } else {
        R::from_f64(1e-5)
    }
}

impl<R: Real> Default for QpSettings<R> {
    fn default() -> Self {
        Self {
            max_iterations: DEFAULT_MAX_ITERATIONS,
            tolerance: default_tolerance::<R>(),
            warm_start: false,
        }
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// The KKT conditions hold (to the tolerance): the optimum of the slack formulation.
    Converged,
    /// The iteration cap was reached; the point minimises the Lagrangian of dual-feasible
    /// multipliers, so it may violate constraints (see the report's violations).
    IterationLimit,
    /// The hard rows have no common point (a dual ray was found); the point is the last iterate.
    Infeasible,
    /// Wrong lengths, a non-finite `f`, a NaN bound, `lo > hi` or an infinite bound on the wrong
    /// side; nothing was solved.
    InvalidInput,
}

impl QpStatus {
    /// `true` for [`QpStatus::Converged`].
    pub fn converged(self) -> bool {
        self == QpStatus::Converged
    }
}

/// What one solve did, and the quality of the point it returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpReport<R> {
    /// How it ended.
    pub status: QpStatus,
    /// Active-set iterations performed.
    pub iterations: u32,
    /// ½ zᵀHz + fᵀz + Σ ρ_r s_r of the returned point (s = the soft rows' violations): the
    /// objective of the slack formulation.
    pub cost: R,
    /// ½ zᵀHz + fᵀz alone.
    pub objective: R,
    /// Σ ρ_r s_r alone.
    pub penalty: R,
    /// Largest violation of a hard row (its units), 0 when all hold.
    pub hard_violation: R,
    /// Largest violation of a soft row, max s_r.
    pub soft_violation: R,
    /// Rows in the final working set (active at their bound).
    pub active: u16,
    /// Soft rows whose multiplier sits at its cap ρ (violated, or exactly at the bound).
    pub saturated: u16,
}

impl<R: Real> QpReport<R> {
    fn invalid() -> Self {
        Self {
            status: QpStatus::InvalidInput,
            iterations: 0,
            cost: R::ZERO,
            objective: R::ZERO,
            penalty: R::ZERO,
            hard_violation: R::ZERO,
            soft_violation: R::ZERO,
            active: 0,
            saturated: 0,
        }
    }
}

/// The solver's workspace: a float buffer and an index buffer, and the working set between
/// solves (for warm starts).
///
/// # Memory
/// [`QpWork::floats_len`]`(n) = n² + 7n` scalars and [`QpWork::indices_len`]`(n, m) = m + n`
/// `u16` (quadrotor with rate and angle limits, n = 12, m = 60: 228 floats and 72 indices).
/// The floats start with the working set's multipliers (n), then the solver's scratch; the
/// indices hold each row's state and the working set, block after block for a blocked QP
/// (block b: its m_b row states, then its n_b working-set slots, in local row indices).
pub struct QpWork<'a, R, I = u16> {
    floats: &'a mut [R],
    indices: &'a mut [I],
    count: usize,
    valid: bool,
}

impl<'a, R: Real, I: Slot> QpWork<'a, R, I> {
    /// Scalars needed for n variables: the Cholesky factor of the working set's Gram matrix
    /// (n²) and seven n-vectors.
    pub const fn floats_len(n: usize) -> usize {
        n * n + 7 * n
    }

    /// Indices needed: one state per row (m) and the working set (n).
    pub const fn indices_len(n: usize, m: usize) -> usize {
        m + n
    }

    /// Wraps the buffers (their lengths are checked by [`solve`]).
    pub fn new(floats: &'a mut [R], indices: &'a mut [I]) -> Self {
        Self {
            floats,
            indices,
            count: 0,
            valid: false,
        }
    }

    /// Whether the buffers are long enough for n variables and m rows.
    pub fn fits(&self, n: usize, m: usize) -> bool {
        self.floats.len() >= Self::floats_len(n) && self.indices.len() >= Self::indices_len(n, m)
    }

    /// A scratch n-vector (the last of the work vectors; not part of the warm-start state).
    pub(crate) fn scratch(&mut self, n: usize) -> &mut [R] {
        let start = n * n + 6 * n; // never the multipliers (0..n)
        &mut self.floats[start..start + n]
    }

    /// Declares the buffers to hold the working set of `warm` rows left by an earlier solve
    /// (`None`: nothing usable). A warm start checks every entry before using it, so stale
    /// or corrupted buffers cost iterations, never correctness.
    pub fn resume(&mut self, warm: Option<usize>) {
        self.valid = warm.is_some();
        self.count = warm.unwrap_or(0);
    }

    /// The working set's size after the last solve, `None` before any.
    pub fn warm_rows(&self) -> Option<usize> {
        self.valid.then_some(self.count)
    }

    /// The working set's multipliers (n entries, the first [`QpWork::warm_rows`] meaningful).
    pub fn warm_multipliers(&mut self, n: usize) -> &mut [R] {
        let end = n.min(self.floats.len());
        &mut self.floats[..end]
    }

    /// Forgets the working set (the next solve starts cold even with `warm_start`).
    pub fn reset(&mut self) {
        self.valid = false;
        self.count = 0;
    }

    /// The signed multipliers λ (m) of the last solve: > 0 at an upper bound, < 0 at a lower
    /// bound, ±ρ_r for a saturated soft row, 0 for an inactive row. Nothing is written if the
    /// lengths do not fit or no solve has run.
    pub fn multipliers(&self, qp: &DualQp<'_, R>, out: &mut [R]) {
        let (n, m) = (qp.n, qp.m);
        if out.len() != m || !self.valid || self.indices.len() < m + n || self.floats.len() < n {
            return;
        }
        let (mut io, mut mo) = (0, 0);
        for (sub, lists) in qp.blocks() {
            let (nb, mb) = (sub.n, sub.m);
            let (state, active) = self.indices[io..io + mb + nb].split_at(mb);
            let mu = &self.floats[mo..mo + nb];
            let global = |r: usize| match lists {
                BlockLists::Identity => r,
                BlockLists::Listed { rows, .. } => usize::from(rows[r]),
            };
            for r in 0..mb {
                out[global(r)] = match state[r].get() {
                    SATURATED_UPPER => sub.cap(r).unwrap_or(R::ZERO),
                    SATURATED_LOWER => -sub.cap(r).unwrap_or(R::ZERO),
                    _ => R::ZERO,
                };
            }
            let count = match lists {
                BlockLists::Identity => self.count,
                BlockLists::Listed { .. } => active_count(state),
            };
            for a in 0..count.min(nb) {
                let r = usize::from(active[a].get());
                if r < mb {
                    out[global(r)] = if state[r].get() == ACTIVE_LOWER {
                        -mu[a]
                    } else {
                        mu[a]
                    };
                }
            }
            io += mb + nb;
            mo += nb;
        }
    }
}

/// Rows in the working set (active at a bound) of a block's row states.
fn active_count<I: Slot>(state: &[I]) -> usize {
    state
        .iter()
        .filter(|s| matches!(s.get(), ACTIVE_UPPER | ACTIVE_LOWER))
        .count()
}

/// Dot product with four partial sums (the rows are short, so a single accumulator would make
/// the loop latency-bound); the order of the additions is fixed, the same on every target.
#[inline(always)]
fn dot<R: Real>(a: &[R], b: &[R]) -> R {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [R::ZERO; 4];
    // Chunks of four without index arithmetic: no bounds checks in the loop (the sums and their
    // order are those of the indexed form, acc[j] += a[4q + j]·b[4q + j]).
    let (qa, qb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (qa.remainder(), qb.remainder());
    for (x, y) in qa.zip(qb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut tail = R::ZERO;
    // The remainder's terms in order, written out on the board (no loop for 1 to 3 terms: the
    // blocks' rows are that short); the loop on hosts, where the branches cost more than they
    // save.
    #[cfg(target_arch = "arm")]
    match (ra, rb) {
        ([x0], [y0]) => tail += *x0 * *y0,
        ([x0, x1], [y0, y1]) => {
            tail += *x0 * *y0;
            tail += *x1 * *y1;
        }
        ([x0, x1, x2], [y0, y1, y2]) => {
            tail += *x0 * *y0;
            tail += *x1 * *y1;
            tail += *x2 * *y2;
        }
        _ => {}
    }
    #[cfg(not(target_arch = "arm"))]
    for (x, y) in ra.iter().zip(rb) {
        tail += *x * *y;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail
}

/// [`dot`] as one out-of-line copy on the board, for code off the hot path: [`evaluate`] runs only
/// for a solve that did not converge (a converged one evaluates itself), and its inlined dot
/// products cost flash for nothing. Same sums, same order.
#[cfg_attr(target_arch = "arm", inline(never))]
fn dot_cold<R: Real>(a: &[R], b: &[R]) -> R {
    dot(a, b)
}

/// `out = R z` for the upper triangle of `r`.
#[cfg_attr(not(target_arch = "arm"), inline(always))]
fn upper_times<R: Real>(r: &[R], z: &[R], out: &mut [R], n: usize) {
    for i in 0..n {
        out[i] = dot_cold(&r[i * n + i..(i + 1) * n], &z[i..n]);
    }
}

/// Solves `Rᵀ v = f` (forward substitution with the transpose of the upper factor). Inlined
/// into each copy of the solve: `n` is a constant in the board's copy for one width.
#[inline(always)]
fn solve_transposed<R: Real>(r: &[R], f: &[R], v: &mut [R], n: usize) {
    for i in 0..n {
        let mut acc = f[i];
        for j in 0..i {
            acc -= r[j * n + i] * v[j];
        }
        v[i] = acc / r[i * n + i];
    }
}

/// Solves `R z = b` (back substitution), inlined as [`solve_transposed`].
#[inline(always)]
fn solve_upper<R: Real>(r: &[R], b: &[R], z: &mut [R], n: usize) {
    for i in (0..n).rev() {
        let acc = b[i] - dot(&r[i * n + i + 1..(i + 1) * n], &z[i + 1..n]);
        z[i] = acc / r[i * n + i];
    }
}

fn sign<R: Real>(state: u16) -> R {
    if state == ACTIVE_LOWER || state == SATURATED_LOWER {
        -R::ONE
    } else {
        R::ONE
    }
}

/// The oriented bound b̃ of a row in a given state: hi for an upper side, −lo for a lower side.
fn oriented_bound<R: Real>(state: u16, lo: R, hi: R) -> R {
    if state == ACTIVE_LOWER || state == SATURATED_LOWER {
        -lo
    } else {
        hi
    }
}

/// Every row's lo ≤ hi, lo < +∞, hi > −∞ and neither NaN: exactly hi − lo ≥ 0 (NaN for a NaN
/// bound and for lo = hi = ±∞, negative for lo > hi, +∞ or a finite h − l ≥ 0 otherwise; an
/// overflow of two finite bounds gives +∞, still ≥ 0): one subtraction and one comparison per
/// row instead of three comparisons.
fn bounds_valid<R: Real>(lo: &[R], hi: &[R]) -> bool {
    lo.iter().zip(hi).all(|(&l, &h)| h - l >= R::ZERO)
}

/// The factorisation state of the working set: `factor` holds the lower Cholesky factor of
/// G = M̃_W M̃_Wᵀ with row stride n. `W`: n as a constant (the board's copy of the solve for one
/// width), or 0 for `qp.n`.
struct Working<'w, 'q, R, I, const W: usize> {
    qp: &'w DualQp<'q, R>,
    factor: &'w mut [R],
    state: &'w mut [I],
    active: &'w mut [I],
    mu: &'w mut [R],
    count: usize,
    /// Relative pivot threshold for linear independence.
    pivot: R,
}

impl<R: Real, I: Slot, const W: usize> Working<'_, '_, R, I, W> {
    /// Variables n of the QP: `W`, or `qp.n` when that is 0.
    #[inline(always)]
    fn n(&self) -> usize {
        if W == 0 {
            self.qp.n
        } else {
            W
        }
    }

    /// Row r of M̃ (n entries).
    #[inline(always)]
    fn row(&self, r: usize) -> &[R] {
        let n = self.n();
        &self.qp.rows[r * n..(r + 1) * n]
    }

    /// G_ab = s_a s_b M_ra · M_rb.
    #[cfg_attr(not(target_arch = "arm"), inline(always))]
    fn gram(&self, a: usize, b: usize) -> R {
        let (ra, rb) = (
            usize::from(self.active[a].get()),
            usize::from(self.active[b].get()),
        );
        let g = dot(self.row(ra), self.row(rb));
        if (self.state[ra].get() == ACTIVE_LOWER) == (self.state[rb].get() == ACTIVE_LOWER) {
            g
        } else {
            -g
        }
    }

    /// Recomputes rows `from..count` of the factor (rows before `from` are unchanged by a
    /// removal after them). A row whose pivot is not clearly positive (round-off made the set
    /// dependent) is dropped from the working set with multiplier 0, and the factorisation
    /// continues.
    #[cfg_attr(not(target_arch = "arm"), inline(always))]
    fn refactor_from(&mut self, from: usize) {
        let n = self.n();
        let mut a = from;
        while a < self.count {
            let mut ok = true;
            for b in 0..=a {
                let g = self.gram(a, b);
                let mut s = g;
                for c in 0..b {
                    s -= self.factor[a * n + c] * self.factor[b * n + c];
                }
                if a == b {
                    let norm = g;
                    if !(s.is_finite() && s > self.pivot * norm) {
                        ok = false;
                        break;
                    }
                    self.factor[a * n + a] = s.sqrt();
                } else {
                    self.factor[a * n + b] = s / self.factor[b * n + b];
                }
            }
            if ok {
                a += 1;
            } else {
                let r = usize::from(self.active[a].get());
                self.state[r] = I::put(FREE);
                self.remove_slot(a);
            }
        }
    }

    /// Appends row `c` on `side` with multiplier `value`, given l = L⁻¹ g (`l`, of length
    /// `count`) and its Schur complement `schur` > 0: the factor grows by one row.
    fn append(&mut self, c: usize, side: u16, value: R, l: &[R], schur: R) {
        let (n, k) = (self.n(), self.count);
        self.factor[k * n..k * n + k].copy_from_slice(l);
        self.factor[k * n + k] = schur.sqrt();
        self.active[k] = I::put(c as u16);
        self.mu[k] = value;
        self.state[c] = I::put(side);
        self.count += 1;
    }

    /// Deletes slot `a` from the ordered working set (state left to the caller).
    fn remove_slot(&mut self, a: usize) {
        for b in a..self.count - 1 {
            self.active[b] = self.active[b + 1];
            self.mu[b] = self.mu[b + 1];
        }
        self.count -= 1;
    }

    /// Removes slot `a`, puts its row in `new_state`, and refactors.
    ///
    /// The factor is updated, not recomputed: deleting row and column a of G leaves the rows
    /// before a as they are, and the trailing block L₂₂ (rows after a, shifted up) satisfies
    /// L₂₂′L₂₂′ᵀ = L₂₂L₂₂ᵀ + x xᵀ with x the removed column below the diagonal: a rank-one
    /// update by rotations, O(k²) and no Gram entries (a refactorisation needs (k − a)·k dot
    /// products of rows). An update of a positive definite matrix stays positive definite, so no
    /// row becomes dependent. `x` is scratch (at least `count` entries).
    fn remove(&mut self, a: usize, new_state: u16, x: &mut [R]) {
        let (n, k) = (self.n(), self.count);
        let r = usize::from(self.active[a].get());
        self.state[r] = I::put(new_state);
        let t = k - a - 1;
        // Rows a + 1 … k − 1 move up one row, dropping column a (saved in x).
        for b in a..k - 1 {
            let (dst, src) = (b * n, (b + 1) * n);
            x[b - a] = self.factor[src + a];
            for c in 0..a {
                self.factor[dst + c] = self.factor[src + c];
            }
            for c in a..=b {
                self.factor[dst + c] = self.factor[src + c + 1];
            }
        }
        self.remove_slot(a);
        // L₂₂ ← chol(L₂₂L₂₂ᵀ + x xᵀ), column by column.
        for j in 0..t {
            let dj = (a + j) * n + a + j;
            let diag = self.factor[dj];
            let root = (diag * diag + x[j] * x[j]).sqrt();
            if !(root.is_finite() && root > R::ZERO && diag > R::ZERO) {
                // Not reachable for a positive definite factor; recompute to be safe.
                self.refactor_from(a);
                return;
            }
            let (c, s) = (root / diag, x[j] / diag);
            self.factor[dj] = root;
            for i in j + 1..t {
                let e = (a + i) * n + a + j;
                let l = (self.factor[e] + s * x[i]) / c;
                self.factor[e] = l;
                x[i] = c * x[i] - s * l;
            }
        }
    }

    /// Solves L x = b in place (length `count`).
    fn forward(&self, x: &mut [R]) {
        let n = self.n();
        for a in 0..x.len().min(self.count) {
            let mut s = x[a];
            for c in 0..a {
                s -= self.factor[a * n + c] * x[c];
            }
            x[a] = s / self.factor[a * n + a];
        }
    }

    /// Solves Lᵀ x = b in place (length `count`).
    fn backward(&self, x: &mut [R]) {
        let n = self.n();
        let k = x.len().min(self.count);
        for a in (0..k).rev() {
            let mut s = x[a];
            for c in a + 1..k {
                s -= self.factor[c * n + a] * x[c];
            }
            x[a] = s / self.factor[a * n + a];
        }
    }

    /// Round-off level of the ray's components: √ε max|Δμ|. Smaller components are the noise
    /// of exact zeros to working precision (rows of W the dependency does not involve);
    /// letting them block would take absurd steps instead of finding the ray.
    fn noise_level(&self, x: &[R]) -> R {
        let mut largest = R::ZERO;
        for v in x.iter().take(self.count) {
            if v.abs() > largest {
                largest = v.abs();
            }
        }
        R::EPSILON.sqrt() * largest
    }

    /// Solves L Lᵀ x = b in place (length `count`). Out of line on the board, one copy for each
    /// copy of the solve (the general one and the one for a declared width), called by every
    /// width of [`Working::primal`] (inlined into each it cost flash and saved no instructions).
    #[cfg_attr(target_arch = "arm", inline(never))]
    fn solve_gram(&self, x: &mut [R]) {
        let (n, k) = (self.n(), x.len().min(self.count));
        // Working sets of up to three rows written out: the operations of the loops in their
        // order, without their index arithmetic (a block's working set is this small whenever
        // the block has at most three variables).
        let f = &*self.factor;
        match (k, &mut x[..k]) {
            (1, [x0]) if !f.is_empty() => {
                *x0 = *x0 / f[0] / f[0];
            }
            (2, [x0, x1]) if f.len() > n + 1 => {
                let (l00, l10, l11) = (f[0], f[n], f[n + 1]);
                let y0 = *x0 / l00;
                let y1 = (*x1 - l10 * y0) / l11;
                *x1 = y1 / l11;
                *x0 = (y0 - l10 * *x1) / l00;
            }
            (3, [x0, x1, x2]) if f.len() > 2 * n + 2 => {
                let (l00, l10, l11) = (f[0], f[n], f[n + 1]);
                let (l20, l21, l22) = (f[2 * n], f[2 * n + 1], f[2 * n + 2]);
                let y0 = *x0 / l00;
                let y1 = (*x1 - l10 * y0) / l11;
                let y2 = ((*x2 - l20 * y0) - l21 * y1) / l22;
                *x2 = y2 / l22;
                *x1 = (y1 - l21 * *x2) / l11;
                *x0 = ((y0 - l10 * *x1) - l20 * *x2) / l00;
            }
            _ => {
                self.forward(x);
                self.backward(x);
            }
        }
    }

    /// The primal point of the current working set in the factor's coordinates, u = R z:
    /// u = −(w_fixed + M̃_Wᵀ μ), then one refinement u += M̃_Wᵀ G⁻¹ r with r = b̃_W − M̃_W u, the
    /// residual of the active rows computed from u itself: the projection onto the active rows,
    /// which removes the cancellation error of large multipliers from the constrained
    /// directions. The rows are judged at u (row r's activity is M̃_r u); z = R⁻¹ u is formed
    /// once, when the solve ends. Leaves u in `u`; `r` is scratch (n); `n` = `qp.n` (a constant
    /// in a width's own copy of the solve).
    #[cfg_attr(not(target_arch = "arm"), inline(always))]
    fn primal(&self, lo: &[R], hi: &[R], w_fixed: &[R], u: &mut [R], r: &mut [R], n: usize) {
        by_width!(n, w => self.primal_of_width(lo, hi, w_fixed, u, r, w))
    }

    /// [`Working::primal`] for rows of width `n` (= `qp.n`).
    #[inline(always)]
    fn primal_of_width(
        &self,
        lo: &[R],
        hi: &[R],
        w_fixed: &[R],
        u: &mut [R],
        r: &mut [R],
        n: usize,
    ) {
        let k = self.count;
        let u = &mut u[..n];
        // Slot a's row index, its side and its row of M̃.
        let slot = |a: usize| {
            let row = usize::from(self.active[a].get());
            (
                row,
                self.state[row].get(),
                &self.qp.rows[row * n..(row + 1) * n],
            )
        };
        // u = −w_fixed − Σ_W s_a μ_a M̃_aᵀ: the negated sums of w_fixed + M̃_Wᵀ μ, term by term
        // (negation is exact and the rounding symmetric, so these are the same bits negated).
        for (x, &w) in u.iter_mut().zip(&w_fixed[..n]) {
            *x = -w;
        }
        for a in 0..k {
            let (_, s, m) = slot(a);
            axpy(m, -(sign::<R>(s) * self.mu[a]), u);
        }
        if k == 0 {
            return;
        }
        for a in 0..k {
            let (row, s, m) = slot(a);
            r[a] = oriented_bound(s, lo[row], hi[row]) - sign::<R>(s) * dot(m, u);
        }
        self.solve_gram(&mut r[..k]);
        for a in 0..k {
            let (_, s, m) = slot(a);
            axpy(m, sign::<R>(s) * r[a], u);
        }
    }

    /// Whether W's multipliers have grown beyond any optimum's of this data: max |μ_a|·‖M_a‖
    /// above (1 + ‖w_fixed‖∞)·ε^(−3/4) (ε^(−3/4) ≈ 5.6e11 in f64, 1.6e5 in f32), the forces
    /// swamping the linear term by far more than the working precision can resolve.
    fn ran_away(&self, w_fixed: &[R]) -> bool {
        let mut scale = R::ZERO;
        for x in w_fixed {
            if x.abs() > scale {
                scale = x.abs();
            }
        }
        // ε^(−3/4) of the precision, as a constant (no roots at run time).
        let factor = if R::EPSILON.to_f64() < 1e-10 {
            R::from_f64(5.6e11)
        } else {
            R::from_f64(1.6e5)
        };
        let limit = (R::ONE + scale) * factor;
        let limit = limit * limit;
        (0..self.count).any(|a| {
            let row = self.row(usize::from(self.active[a].get()));
            self.mu[a] * self.mu[a] * dot(row, row) > limit
        })
    }

    /// Whether every row of W holds its bound at the point with R z = `u` (to the tolerance
    /// τ(1 + |b̃|) and the round-off of M_r u, as [`exact_candidate`] judges the other rows).
    fn working_rows_hold(&self, lo: &[R], hi: &[R], u: &[R], tolerance: R) -> bool {
        (0..self.count).all(|a| {
            let r = usize::from(self.active[a].get());
            let s = self.state[r].get();
            let bound = oriented_bound(s, lo[r], hi[r]);
            let row = self.row(r);
            let residual = (bound - sign::<R>(s) * dot(row, u)).abs();
            residual <= tolerance * (R::ONE + bound.abs()) || residual <= round_off(row, u, bound)
        })
    }
}

/// Adds `scale·M_r` to `w`.
fn axpy_row<R: Real>(qp: &DualQp<'_, R>, r: usize, scale: R, w: &mut [R]) {
    axpy(qp.row(r), scale, w);
}

/// Adds `scale·m` to `w`.
#[inline(always)]
fn axpy<R: Real>(m: &[R], scale: R, w: &mut [R]) {
    for (wi, mi) in w.iter_mut().zip(m) {
        *wi += scale * *mi;
    }
}

/// Solves the QP for right-hand sides `lo`, `hi` (m each; ±∞ allowed on the open side) and the
/// linear term `f` (n); the point is written to `z`.
///
/// Cold start: λ = 0, the unconstrained minimiser −H⁻¹f. Each iteration either (a) solves the
/// equality-constrained problem of the working set W for its multipliers and, if one leaves its
/// range [0, ρ_r] (or [0, ∞) for a hard row), steps to the range's boundary and drops the
/// blocking row (to inactive at 0, to *saturated* at ρ_r: fixed at ρ_r and moved into the linear
/// term), or (b) adds the most violated row, or releases the saturated soft row that has become
/// satisfied; a row linearly dependent on W is handled by a step along the dual ray that keeps
/// z fixed, which ends when some multiplier reaches its range's boundary or proves the hard rows
/// infeasible. The dual objective never increases; without degeneracy it strictly decreases, so
/// the method ends in finitely many iterations, and `settings.max_iterations` caps them.
///
/// Before every decision the primal point is refined so that W's rows hold to rounding (large
/// multipliers make v + Mᵀλ a sum of terms far larger than itself), and rows are judged from it.
///
/// Work per iteration, at most 3m·n + 9n² + ⅔n³ multiply-adds (the slacks of all rows, the
/// refinement, a refactorisation when a row leaves W); no allocation, no panics.
pub fn solve<R: Real, I: Slot>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &mut [R],
    work: &mut QpWork<'_, R, I>,
    settings: &QpSettings<R>,
) -> QpReport<R> {
    solve_with::<R, I, 0>(qp, f, lo, hi, z, work, settings, true).0
}

/// [`solve`] without filling the report's evaluation (`cost`, `objective`, `penalty` and the
/// violations left 0), for a caller that changes the point and evaluates it itself
/// ([`MpcConstraints::solve`](super::MpcConstraints::solve) clamps the first move of a plan cut
/// short); returned apart instead when the solve converged: the evaluation of the point written
/// to `z`, from the solve's own last pass over the rows. It is taken at u = R z as the solve
/// holds it, so it equals [`evaluate`] of `z` to rounding (z = R⁻¹u rounds once more).
///
/// `WIDTH`: the width of the QP's blocks (its n when it has none) as the caller knows it when
/// compiling, or 0. On the board the solve of blocks of that width is compiled for it alone
/// (every row's products of a constant length); blocks of other widths take the one general
/// copy. Hosts compile every small width anyway ([`solve_dense`]), so there it changes nothing.
#[allow(clippy::too_many_arguments)] // solve's operands and the flag
pub(crate) fn solve_unevaluated<R: Real, I: Slot, const WIDTH: usize>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &mut [R],
    work: &mut QpWork<'_, R, I>,
    settings: &QpSettings<R>,
) -> (QpReport<R>, Option<Evaluation<R>>) {
    solve_with::<R, I, WIDTH>(qp, f, lo, hi, z, work, settings, false)
}

#[allow(clippy::too_many_arguments)] // solve's operands and the flag
fn solve_with<R: Real, I: Slot, const WIDTH: usize>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &mut [R],
    work: &mut QpWork<'_, R, I>,
    settings: &QpSettings<R>,
    report: bool,
) -> (QpReport<R>, Option<Evaluation<R>>) {
    let (n, m) = (qp.n, qp.m);
    if f.len() != n
        || lo.len() != m
        || hi.len() != m
        || z.len() != n
        || work.floats.len() < QpWork::<R, I>::floats_len(n)
        || work.indices.len() < QpWork::<R, I>::indices_len(n, m)
    {
        return (QpReport::invalid(), None);
    }
    if !all_finite(f) || !bounds_valid(lo, hi) {
        return (QpReport::invalid(), None);
    }
    let warm = settings.warm_start && work.valid && work.count <= n;
    work.valid = false;
    let (mut r, at_solution) = if qp.blocks.is_empty() {
        let (mu, scratch) = work.floats.split_at_mut(n);
        let (state, active) = work.indices.split_at_mut(m);
        let previous = if warm { Some(work.count) } else { None };
        let (r, count, at) = solve_dense::<R, I, WIDTH>(
            qp,
            f,
            lo,
            hi,
            z,
            mu,
            scratch,
            state,
            &mut active[..n],
            previous,
            settings,
            &Evaluation::zero(),
        );
        work.count = count;
        // As evaluate_dense: ½‖R z‖² + fᵀz.
        let at = at.map(|e| Evaluation {
            objective: e.objective + dot(f, z),
            ..e
        });
        (r, at)
    } else {
        let (r, count, at) = solve_blocks::<R, I, WIDTH>(qp, f, lo, hi, z, work, warm, settings);
        work.count = count;
        (r, at)
    };
    work.valid = true;
    if report {
        // The solve's own evaluation of its converged point, else evaluated here.
        let e = match at_solution {
            Some(e) => e,
            None => evaluate(qp, f, lo, hi, z, work.scratch(n)),
        };
        r.objective = e.objective;
        r.penalty = e.penalty;
        r.cost = e.objective + e.penalty;
        r.hard_violation = e.hard_violation;
        r.soft_violation = e.soft_violation;
    }
    (r, at_solution)
}

/// The blocks of a blocked QP one after another (module docs of [`DualQpParts::blocks`]): each
/// gathers its f and right-hand sides, solves as a dense QP in its part of the workspace, and
/// scatters its z. The report adds the iterations, rows and saturations up; the status is the
/// worst block's (infeasible before the iteration limit before converged). Returns the report
/// (unevaluated), the working sets' total size and, if every block converged, the evaluation of
/// the returned point (the blocks' own, continued block after block as [`evaluate`] does).
#[allow(clippy::too_many_arguments)] // solve's operands
fn solve_blocks<R: Real, I: Slot, const WIDTH: usize>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &mut [R],
    work: &mut QpWork<'_, R, I>,
    warm: bool,
    settings: &QpSettings<R>,
) -> (QpReport<R>, usize, Option<Evaluation<R>>) {
    let n = qp.n;
    let (mut widest, mut tallest) = (0, 0);
    for b in 0..qp.block_count() {
        let (nb, mb, _) = qp.block_size(b);
        widest = widest.max(nb);
        tallest = tallest.max(mb);
    }
    let (mu_all, rest) = work.floats.split_at_mut(n);
    let (scratch, rest) = rest.split_at_mut(widest * widest + 6 * widest);
    let (fb, rest) = rest.split_at_mut(widest);
    let (zb, rest) = rest.split_at_mut(widest);
    let (lob, rest) = rest.split_at_mut(tallest);
    let hib = &mut rest[..tallest];
    let mut total = QpReport {
        status: QpStatus::Converged,
        ..QpReport::invalid()
    };
    let (mut io, mut mo, mut count) = (0, 0, 0);
    let mut evaluated = Some(Evaluation::zero());
    for (sub, lists) in qp.blocks() {
        let BlockLists::Listed { vars, rows } = lists else {
            unreachable!("a blocked QP lists its blocks")
        };
        let (nb, mb) = (sub.n, sub.m);
        for (x, &v) in fb.iter_mut().zip(vars) {
            *x = f[usize::from(v)];
        }
        for ((l, h), &r) in lob.iter_mut().zip(hib.iter_mut()).zip(rows) {
            *l = lo[usize::from(r)];
            *h = hi[usize::from(r)];
        }
        let (state, active) = work.indices[io..io + mb + nb].split_at_mut(mb);
        // Every slot is offered to the warm start: the block's working set is the rows whose
        // state is active, which the slots list first (the rest is checked and dropped).
        let previous = warm.then_some(nb);
        let before = evaluated.unwrap_or_else(Evaluation::zero);
        let (r, c, at) = solve_dense::<R, I, WIDTH>(
            &sub,
            &fb[..nb],
            &lob[..mb],
            &hib[..mb],
            &mut zb[..nb],
            &mut mu_all[mo..mo + nb],
            scratch,
            state,
            active,
            previous,
            settings,
            &before,
        );
        for (&x, &v) in zb.iter().zip(vars) {
            z[usize::from(v)] = x;
        }
        // As evaluate's blocks: objective += ½‖R_b z_b‖² + Σ f_v z_v (the block's variables in
        // order); the rows' part continued by the block's own solve.
        evaluated = match (evaluated, at) {
            (Some(e), Some(at)) => {
                let mut linear = R::ZERO;
                for (&fv, &zv) in fb[..nb].iter().zip(&zb[..nb]) {
                    linear += fv * zv;
                }
                Some(Evaluation {
                    objective: e.objective + (at.objective + linear),
                    ..at
                })
            }
            _ => None,
        };
        total.status = match (total.status, r.status) {
            (QpStatus::Infeasible, _) | (_, QpStatus::Infeasible) => QpStatus::Infeasible,
            (QpStatus::IterationLimit, _) | (_, QpStatus::IterationLimit) => {
                QpStatus::IterationLimit
            }
            _ => QpStatus::Converged,
        };
        total.iterations += r.iterations;
        total.active += r.active;
        total.saturated += r.saturated;
        count += c;
        io += mb + nb;
        mo += nb;
    }
    (total, count, evaluated)
}

/// The dense solve (one block): `mu` (n) holds the working set's multipliers, `scratch` at
/// least n² + 6n floats, `state` (m) and `active` (n) the row states and the working set,
/// `previous` the working set's size of the solve to warm-start from. Returns the report
/// (unevaluated), the size of the final working set and, if it converged, the evaluation of the
/// returned point as [`evaluate`] continues it from `before` (the QPs solved before this one, a
/// blocked QP's earlier blocks): its rows' violations and penalties, and as the objective
/// ½‖R z‖² alone (the caller adds fᵀz).
#[allow(clippy::too_many_arguments)] // solve's operands, split
#[inline(always)]
fn solve_dense<R: Real, I: Slot, const WIDTH: usize>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &mut [R],
    mu: &mut [R],
    scratch: &mut [R],
    state: &mut [I],
    active: &mut [I],
    previous: Option<usize>,
    settings: &QpSettings<R>,
    before: &Evaluation<R>,
) -> (QpReport<R>, usize, Option<Evaluation<R>>) {
    // On hosts, where flash is no constraint, one copy of the whole solve per small width (every
    // row's products of a constant length); on the board one general copy, its scan and primal
    // point specialised inside (a copy per width there costs about 8 KB of flash each), and
    // one copy for the width `WIDTH` its caller compiles for, if any.
    #[cfg(not(target_arch = "arm"))]
    return by_width!(qp.n, n => solve_dense_of_width::<R, I, 0>(
        qp, f, lo, hi, z, mu, scratch, state, active, previous, settings, before, n
    ));
    #[cfg(target_arch = "arm")]
    if WIDTH != 0 && qp.n == WIDTH {
        solve_dense_copy::<R, I, WIDTH>(
            qp, f, lo, hi, z, mu, scratch, state, active, previous, settings, before,
        )
    } else {
        solve_dense_copy::<R, I, 0>(
            qp, f, lo, hi, z, mu, scratch, state, active, previous, settings, before,
        )
    }
}

/// One of the board's copies of [`solve_dense`]: for blocks of the width `W` (= `qp.n`), or
/// the general one (`W` = 0, any width, known at run time).
#[cfg(target_arch = "arm")]
#[inline(never)]
#[allow(clippy::too_many_arguments)] // solve_dense's operands
fn solve_dense_copy<R: Real, I: Slot, const W: usize>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &mut [R],
    mu: &mut [R],
    scratch: &mut [R],
    state: &mut [I],
    active: &mut [I],
    previous: Option<usize>,
    settings: &QpSettings<R>,
    before: &Evaluation<R>,
) -> (QpReport<R>, usize, Option<Evaluation<R>>) {
    let n = if W == 0 { qp.n } else { W };
    solve_dense_of_width::<R, I, W>(
        qp, f, lo, hi, z, mu, scratch, state, active, previous, settings, before, n,
    )
}

/// [`solve_dense`] for blocks of width `n` (= `qp.n`; a constant in the callers' copies for
/// small widths on hosts). The same operations in the same order at every width.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // solve_dense's operands and the width
fn solve_dense_of_width<R: Real, I: Slot, const W: usize>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &mut [R],
    mu: &mut [R],
    scratch: &mut [R],
    state: &mut [I],
    active: &mut [I],
    previous: Option<usize>,
    settings: &QpSettings<R>,
    before: &Evaluation<R>,
    n: usize,
) -> (QpReport<R>, usize, Option<Evaluation<R>>) {
    // Row r of M̃ with the width as the caller knows it.
    let row = |r: usize| &qp.rows[r * n..(r + 1) * n];
    let (factor, rest) = scratch.split_at_mut(n * n);
    let (v, rest) = rest.split_at_mut(n);
    let (w_fixed, rest) = rest.split_at_mut(n);
    let (target, rest) = rest.split_at_mut(n);
    let (tmp, rest) = rest.split_at_mut(n);
    let direction = &mut rest[..n];
    let warm = previous.is_some();
    let inf = R::from_f64(f64::INFINITY);

    // v = R⁻ᵀ f, and the fixed forces of the saturated rows the warm start keeps.
    solve_transposed(qp.factor, f, v, n);
    let mut count = 0;
    if let Some(previous) = previous {
        count = sanitise_warm_start(qp, lo, hi, state, active, mu, previous, v, w_fixed);
    } else {
        state.fill(I::put(FREE));
        w_fixed.copy_from_slice(v);
    }
    let tolerance = settings.tolerance;
    let mut ws = Working::<R, I, W> {
        qp,
        factor,
        state,
        active,
        mu,
        count,
        pivot: R::from_f64(1e4) * R::EPSILON,
    };
    if warm {
        // May drop rows from W (to free), never a saturated one: w_fixed stays as it is.
        ws.refactor_from(0);
    }

    let start = RowsAt {
        hard: before.hard_violation,
        soft: before.soft_violation,
        penalty: before.penalty,
    };
    let mut at_solution = None;
    let mut iterations = 0;
    let mut status = QpStatus::IterationLimit;
    while iterations < settings.max_iterations {
        iterations += 1;
        let k = ws.count;
        // (a) Equality-constrained multipliers of W: G μ* = −(b̃_W + M̃_W w_fixed).
        for a in 0..k {
            let r = usize::from(ws.active[a].get());
            let s = ws.state[r].get();
            target[a] = -(oriented_bound(s, lo[r], hi[r]) + sign::<R>(s) * dot(row(r), w_fixed));
        }
        ws.solve_gram(&mut target[..k]);
        let mut alpha = R::ONE;
        let mut blocking: Option<(usize, u16)> = None;
        // μ takes μ* and `target` keeps the multipliers before (a swap, for the step below).
        for a in 0..k {
            let (now, next) = (ws.mu[a], target[a]);
            ws.mu[a] = next;
            target[a] = now;
            let r = usize::from(ws.active[a].get());
            if next < R::ZERO {
                let t = now / (now - next);
                if t < alpha {
                    alpha = t;
                    blocking = Some((a, FREE));
                }
            } else if let Some(cap) = qp.cap(r) {
                if next > cap {
                    let t = (cap - now) / (next - now);
                    if t < alpha {
                        alpha = t;
                        blocking = Some((a, saturated_state(ws.state[r].get())));
                    }
                }
            }
        }
        if let Some((a, new_state)) = blocking {
            let alpha = alpha.clamp_to(R::ZERO, R::ONE);
            // μ ← μ_before + α (μ* − μ_before).
            for b in 0..k {
                ws.mu[b] = target[b] + alpha * (ws.mu[b] - target[b]);
            }
            ws.remove(a, new_state, target);
            if new_state != FREE {
                fixed_force::<R, I, W>(qp, ws.state, v, w_fixed);
            }
            continue;
        }
        // (b) The primal point of W, refined so that W's rows hold to rounding (w sums terms
        // that can be far larger than itself when multipliers are large), and from it the most
        // violated inactive row, or the saturated row most clearly satisfied.
        let (candidate, rows_at) = if W != 0 {
            ws.primal_of_width(lo, hi, w_fixed, tmp, target, n);
            scan_rows(qp, &ws, lo, hi, tmp, n, tolerance, start)
        } else {
            ws.primal(lo, hi, w_fixed, tmp, target, n);
            exact_candidate(qp, &ws, lo, hi, tmp, n, tolerance, start)
        };
        let Some((c, c_state)) = candidate else {
            // No row to add or release: converged — unless the multipliers have run away along
            // a dual ray that the pivot test did not recognise (nearly parallel hard rows with
            // incompatible bounds: |μ| ~ 1e15, z lost to cancellation, W's own rows violated).
            // Such a point is no optimum: the hard rows have no common point to working
            // precision. (Large but finite multipliers with W's rows holding to the f32 data's
            // rounding are a converged point.)
            status = if ws.ran_away(w_fixed) && !ws.working_rows_hold(lo, hi, tmp, tolerance) {
                QpStatus::Infeasible
            } else {
                // The returned point is this one: its evaluation is at hand (½‖R z‖², rows).
                at_solution = Some(Evaluation {
                    objective: R::from_f64(0.5) * dot(tmp, tmp),
                    penalty: rows_at.penalty,
                    hard_violation: rows_at.hard,
                    soft_violation: rows_at.soft,
                });
                QpStatus::Converged
            };
            break;
        };
        // Add row c on its side (μ_c from 0 upwards) or release a saturated one (from ρ down).
        let releasing = c_state == SATURATED_UPPER || c_state == SATURATED_LOWER;
        let side = active_state(c_state);
        let sc = sign::<R>(side);
        let row_c = row(c);
        // g = M̃_W M̃_cᵀ, l = L⁻¹ g (in tmp), Schur complement ‖M_c‖² − ‖l‖².
        for a in 0..k {
            let r = usize::from(ws.active[a].get());
            tmp[a] = sign::<R>(ws.state[r].get()) * sc * dot(row(r), row_c);
        }
        ws.forward(&mut tmp[..k]);
        let norm = dot(row_c, row_c);
        let schur = norm - dot(&tmp[..k], &tmp[..k]);
        let start = if releasing {
            qp.cap(c).unwrap_or(R::ZERO)
        } else {
            R::ZERO
        };
        if k < n && schur > ws.pivot * norm {
            ws.append(c, side, start, &tmp[..k], schur);
            if releasing {
                fixed_force::<R, I, W>(qp, ws.state, v, w_fixed);
            }
            continue;
        }
        // Dependent: along the ray Δμ_c = d, Δμ_W = −d·G⁻¹g (d = +1 adding, −1 releasing) w and z
        // stay fixed and the dual objective falls at the rate |σ_c|; go to the first boundary.
        let d = if releasing { -R::ONE } else { R::ONE };
        // Lᵀ x = −d·l solved for x directly: the bits of −d·(L⁻ᵀ l) (negation is exact and the
        // rounding symmetric).
        for a in 0..k {
            direction[a] = -d * tmp[a];
        }
        ws.backward(&mut direction[..k]);
        // Row c's own range: up to ρ_c when adding a soft row, down to 0 when releasing.
        let mut step = qp.cap(c).unwrap_or(inf);
        let mut block: Option<(usize, u16)> = None;
        let noise = ws.noise_level(&direction[..k]);
        for a in 0..k {
            let (p, now) = (direction[a], ws.mu[a]);
            let r = usize::from(ws.active[a].get());
            if p.abs() <= noise {
                continue;
            }
            if p < R::ZERO {
                let t = now / -p;
                if t < step {
                    step = t;
                    block = Some((a, FREE));
                }
            } else if p > R::ZERO {
                if let Some(cap) = qp.cap(r) {
                    let t = (cap - now) / p;
                    if t < step {
                        step = t;
                        block = Some((a, saturated_state(ws.state[r].get())));
                    }
                }
            }
        }
        if step >= inf {
            if k < n && schur > R::from_f64(64.0) * R::EPSILON * norm {
                // Not dependent to round-off, only ill-conditioned: no ray, add the row.
                ws.append(c, side, start, &tmp[..k], schur);
                if releasing {
                    fixed_force::<R, I, W>(qp, ws.state, v, w_fixed);
                }
                continue;
            }
            // A dual ray: the hard rows have no common point (Farkas).
            status = QpStatus::Infeasible;
            break;
        }
        let step = if step > R::ZERO { step } else { R::ZERO };
        for a in 0..k {
            let cap = qp.cap(usize::from(ws.active[a].get())).unwrap_or(inf);
            ws.mu[a] = (ws.mu[a] + step * direction[a]).clamp_to(R::ZERO, cap);
        }
        // The saturated rows change unless a row of W left to free and c was not saturated.
        let saturation_changed = releasing || !matches!(block, Some((_, FREE)));
        match block {
            // Row c ran through its own range: saturated (added) or inactive (released).
            None => {
                ws.state[c] = I::put(if releasing {
                    FREE
                } else {
                    saturated_state(side)
                });
            }
            // A row of W reached its boundary and leaves; c takes its place (independent now).
            Some((a, new_state)) => {
                ws.remove(a, new_state, target);
                let k = ws.count;
                ws.active[k] = I::put(c as u16);
                ws.mu[k] = start + d * step;
                ws.state[c] = I::put(side);
                ws.count += 1;
                ws.refactor_from(k);
            }
        }
        if saturation_changed {
            fixed_force::<R, I, W>(qp, ws.state, v, w_fixed);
        }
    }
    if status != QpStatus::Converged {
        // The point of the working set reached (dual feasible, maybe primal infeasible).
        ws.primal(lo, hi, w_fixed, tmp, target, n);
    }
    // z = R⁻¹ u, once.
    solve_upper(qp.factor, tmp, z, n);
    let saturated = ws
        .state
        .iter()
        .filter(|s| matches!(s.get(), SATURATED_UPPER | SATURATED_LOWER))
        .count() as u16;
    let report = QpReport {
        status,
        iterations,
        active: ws.count as u16,
        saturated,
        ..QpReport::invalid()
    };
    (report, ws.count, at_solution)
}

/// The rows' part of an [`Evaluation`] at the point with R z = `u`, continued from the values
/// before this QP (`hard`, `soft` the largest violations so far, `penalty` the running sum, in
/// row order): what [`evaluate`] computes for these rows.
#[derive(Clone, Copy, Debug)]
struct RowsAt<R> {
    hard: R,
    soft: R,
    penalty: R,
}

/// One row r of [`exact_candidate`]: the candidate updated if it is a free row violated, or a
/// saturated row satisfied, by more than any row before; then, as long as no candidate has been
/// found in this pass (else the pass is not the last and its evaluation is not used), its
/// violation (as [`violation`]) accounted for in `e` ([`account_row`]). A free row within its
/// bounds, the usual case, costs nothing more than its test ([`judge_free`]): its violation is 0,
/// which changes nothing in `e` (all start at +0 and only grow).
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the row, the running candidate and the evaluation
fn judge_row<R: Real>(
    (r, h): (usize, usize),
    row: &[R],
    u: &[R],
    (lo, hi): (R, R),
    s: u16,
    tolerance: R,
    (best, candidate): (&mut R, &mut Option<(usize, u16)>),
    e: &mut RowsAt<R>,
    penalty: &[R],
) {
    let active = s == ACTIVE_UPPER || s == ACTIVE_LOWER;
    if active && candidate.is_some() {
        return;
    }
    let az = dot(row, u);
    let v = if s == FREE {
        match judge_free(r, row, u, az, (lo, hi), tolerance, (best, candidate)) {
            Some(v) => v,
            None => return,
        }
    } else {
        if !active {
            let bound = oriented_bound(s, lo, hi);
            let slack = bound - sign::<R>(s) * az;
            if slack > *best
                && slack > tolerance * (R::ONE + bound.abs())
                && slack > round_off(row, u, bound)
            {
                *best = slack;
                *candidate = Some((r, s));
            }
        }
        violation(az, lo, hi)
    };
    account_row((r, h), v, candidate, e, penalty);
}

/// A free row r at its activity `az` = M_r u: `None` within its bounds (or NaN); else its
/// violation (exactly az − hi or lo − az), the candidate updated if it is violated by more than
/// any row before and by more than τ(1 + |b̃|) and the round-off of M_r u.
#[inline(always)]
fn judge_free<R: Real>(
    r: usize,
    row: &[R],
    u: &[R],
    az: R,
    (lo, hi): (R, R),
    tolerance: R,
    (best, candidate): (&mut R, &mut Option<(usize, u16)>),
) -> Option<R> {
    // With lo ≤ hi at most one side is violated; az − hi is exactly −(hi − az) (the rounding
    // is symmetric), so these are the bits of the smaller slack negated.
    let (v, side, bound) = if hi - az < R::ZERO {
        (az - hi, ACTIVE_UPPER, hi)
    } else if az - lo < R::ZERO {
        (lo - az, ACTIVE_LOWER, lo)
    } else {
        return None;
    };
    if v > *best && v > tolerance * (R::ONE + bound.abs()) && v > round_off(row, u, bound) {
        *best = v;
        *candidate = Some((r, side));
    }
    Some(v)
}

/// Row r's violation `v` in the evaluation `e` (the largest hard or soft violation, and ρ_r
/// times it added to the penalty for a soft row, r ≥ h, `penalty[r − h]`), unless a candidate
/// has been found in this pass.
#[inline(always)]
fn account_row<R: Real>(
    (r, h): (usize, usize),
    v: R,
    candidate: &Option<(usize, u16)>,
    e: &mut RowsAt<R>,
    penalty: &[R],
) {
    if candidate.is_some() {
        return;
    }
    if r < h {
        if v > e.hard {
            e.hard = v;
        }
    } else {
        if v > e.soft {
            e.soft = v;
        }
        if let Some(&rho) = penalty.get(r - h) {
            e.penalty += rho * v;
        }
    }
}

/// The row to add or release judged from an accurate z: `u` = R z (n). Free rows violated by
/// more than τ(1 + |b̃|), saturated rows satisfied by more than that (plus the round-off of
/// M_r u in both cases). Also the rows' evaluation at this point, continued from `start`
/// (every row visited in order, hard then soft, as [`evaluate`] does): when no row is returned
/// the point is the solution, and this is its evaluation (when one is, the evaluation is
/// incomplete: it stops at the first candidate).
#[cfg_attr(not(target_arch = "arm"), inline(always))]
#[allow(clippy::too_many_arguments)] // the scan's operands and the width
fn exact_candidate<R: Real, I: Slot, const W: usize>(
    qp: &DualQp<'_, R>,
    ws: &Working<'_, '_, R, I, W>,
    lo: &[R],
    hi: &[R],
    u: &[R],
    n: usize,
    tolerance: R,
    start: RowsAt<R>,
) -> (Option<(usize, u16)>, RowsAt<R>) {
    by_width!(n, w => scan_rows(qp, ws, lo, hi, u, w, tolerance, start))
}

/// [`exact_candidate`]'s pass over the rows, of width `n` (= `qp.n`).
#[inline(always)]
#[allow(clippy::too_many_arguments)] // exact_candidate's operands and the width
fn scan_rows<R: Real, I: Slot, const W: usize>(
    qp: &DualQp<'_, R>,
    ws: &Working<'_, '_, R, I, W>,
    lo: &[R],
    hi: &[R],
    u: &[R],
    n: usize,
    tolerance: R,
    start: RowsAt<R>,
) -> (Option<(usize, u16)>, RowsAt<R>) {
    let mut best = R::ZERO;
    let mut candidate = None;
    let mut e = start;
    let (m, h) = (qp.m, qp.hard_rows);
    // Slices of exactly m rows, walked together: no bounds checks in the loop.
    let rows = qp.rows[..m * n].chunks_exact(n);
    // The point as a local array when the width is one of the small constants: its entries
    // stay in registers across the rows instead of being loaded again for each.
    let mut local = [R::ZERO; 4];
    let u = if n <= 4 {
        local[..n].copy_from_slice(&u[..n]);
        &local[..n]
    } else {
        &u[..n]
    };
    let bounds = lo[..m].iter().zip(&hi[..m]);
    for (r, ((row, (&lo, &hi)), st)) in rows.zip(bounds).zip(&ws.state[..m]).enumerate() {
        if st.is_put_zero() {
            // A free row (most rows), without reading the state's index: judge_row's free
            // branch. Within its bounds it costs its two tests alone.
            let az = dot(row, u);
            let running = (&mut best, &mut candidate);
            if let Some(v) = judge_free(r, row, u, az, (lo, hi), tolerance, running) {
                account_row((r, h), v, &candidate, &mut e, qp.penalty);
            }
            continue;
        }
        let running = (&mut best, &mut candidate);
        let s = st.get();
        judge_row(
            (r, h),
            row,
            u,
            (lo, hi),
            s,
            tolerance,
            running,
            &mut e,
            qp.penalty,
        );
    }
    (candidate, e)
}

/// Round-off level of a slack b − M_r u: 8 ε (|b| + Σ_j |M_rj| |u_j|).
fn round_off<R: Real>(row: &[R], u: &[R], bound: R) -> R {
    let mut acc = bound.abs();
    for (m, a) in row.iter().zip(u) {
        acc += m.abs() * *a;
    }
    R::from_f64(8.0) * R::EPSILON * acc
}

fn saturated_state(s: u16) -> u16 {
    if s == ACTIVE_LOWER || s == SATURATED_LOWER {
        SATURATED_LOWER
    } else {
        SATURATED_UPPER
    }
}

fn active_state(s: u16) -> u16 {
    if s == ACTIVE_LOWER || s == SATURATED_LOWER {
        ACTIVE_LOWER
    } else {
        ACTIVE_UPPER
    }
}

/// `w_fixed = v + Σ_saturated ±ρ_r M_rᵀ`: the unconstrained part and the fixed forces of the
/// saturated soft rows.
///
/// At the run-time width (`W` = 0) inlined where it is called; for a constant width `W` (the
/// board's copy of the solve for one width) one copy of its own, out of line (faster and 2.2 KB
/// smaller there than inlined at its four calls).
#[inline(always)]
fn fixed_force<R: Real, I: Slot, const W: usize>(
    qp: &DualQp<'_, R>,
    state: &[I],
    v: &[R],
    w_fixed: &mut [R],
) {
    if W == 0 {
        fixed_force_of_width(qp, state, v, w_fixed, qp.n);
    } else {
        fixed_force_fixed::<R, I, W>(qp, state, v, w_fixed);
    }
}

/// [`fixed_force`] for the constant width `W`, one copy out of line.
#[inline(never)]
fn fixed_force_fixed<R: Real, I: Slot, const W: usize>(
    qp: &DualQp<'_, R>,
    state: &[I],
    v: &[R],
    w_fixed: &mut [R],
) {
    fixed_force_of_width(qp, state, v, w_fixed, W);
}

/// [`fixed_force`] for rows of width `n` (= `qp.n`).
#[inline(always)]
fn fixed_force_of_width<R: Real, I: Slot>(
    qp: &DualQp<'_, R>,
    state: &[I],
    v: &[R],
    w_fixed: &mut [R],
    n: usize,
) {
    w_fixed.copy_from_slice(v);
    let (h, m) = (qp.hard_rows, qp.m);
    // The soft rows' states, penalties and rows walked together (no bounds checks inside).
    let soft = state[h..m].iter().zip(&qp.penalty[..m - h]);
    for ((st, &rho), row) in soft.zip(qp.rows[h * n..m * n].chunks_exact(n)) {
        let s = st.get();
        if s == SATURATED_UPPER || s == SATURATED_LOWER {
            axpy(row, sign::<R>(s) * rho, w_fixed);
        }
    }
}

/// Keeps what is usable of the previous working set for a warm start: valid states, bounds
/// still finite on the active side, multipliers inside their range (clamped). Returns |W|, and
/// writes the fixed forces of the saturated rows kept, `w_fixed = v + Σ ±ρ_r M_rᵀ` (as
/// [`fixed_force`], in the same order: one pass over the rows for both).
#[allow(clippy::too_many_arguments)] // the warm start's operands and the fixed force's
#[cfg_attr(not(target_arch = "arm"), inline(always))]
fn sanitise_warm_start<R: Real, I: Slot>(
    qp: &DualQp<'_, R>,
    lo: &[R],
    hi: &[R],
    state: &mut [I],
    active: &mut [I],
    mu: &mut [R],
    previous: usize,
    v: &[R],
    w_fixed: &mut [R],
) -> usize {
    let m = qp.m;
    let inf = R::from_f64(f64::INFINITY);
    w_fixed.copy_from_slice(v);
    let mut active_rows = 0;
    for r in 0..m {
        let s = state[r].get();
        if s == FREE {
            // Most rows: nothing to check or keep.
            continue;
        }
        let ok = match s {
            ACTIVE_UPPER => hi[r] < inf,
            ACTIVE_LOWER => lo[r] > -inf,
            SATURATED_UPPER => hi[r] < inf && r >= qp.hard_rows,
            SATURATED_LOWER => lo[r] > -inf && r >= qp.hard_rows,
            _ => false,
        };
        if !ok {
            state[r] = I::put(FREE);
        } else if s == SATURATED_UPPER || s == SATURATED_LOWER {
            axpy_row(qp, r, sign::<R>(s) * qp.penalty[r - qp.hard_rows], w_fixed);
        } else if s != FREE {
            active_rows += 1;
        }
    }
    let mut count = 0;
    for a in 0..previous.min(active.len()) {
        let r = usize::from(active[a].get());
        let listed = active[..count].iter().any(|x| usize::from(x.get()) == r);
        if r < m && !listed && (state[r].get() == ACTIVE_UPPER || state[r].get() == ACTIVE_LOWER) {
            let cap = qp.cap(r).unwrap_or(inf);
            let value = if mu[a].is_finite() { mu[a] } else { R::ZERO };
            active[count] = active[a];
            mu[count] = value.clamp_to(R::ZERO, cap);
            count += 1;
        }
    }
    // Each slot kept names a distinct active row: all active rows are listed unless fewer
    // were kept (stale or corrupted buffers), and only then is there an unlisted row to free.
    if active_rows > count {
        for r in 0..m {
            if (state[r].get() == ACTIVE_UPPER || state[r].get() == ACTIVE_LOWER)
                && !active[..count].iter().any(|x| usize::from(x.get()) == r)
            {
                state[r] = I::put(FREE);
            }
        }
    }
    count
}

/// Objective and constraint violations of a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation<R> {
    /// ½ zᵀHz + fᵀz.
    pub objective: R,
    /// Σ ρ_r s_r over the soft rows.
    pub penalty: R,
    /// Largest violation of a hard row.
    pub hard_violation: R,
    /// Largest violation of a soft row.
    pub soft_violation: R,
}

impl<R: Real> Evaluation<R> {
    /// Nothing evaluated yet (all zero).
    fn zero() -> Self {
        Self {
            objective: R::ZERO,
            penalty: R::ZERO,
            hard_violation: R::ZERO,
            soft_violation: R::ZERO,
        }
    }
}

/// How far `az` lies outside [lo, hi] (0 inside).
#[inline(always)]
fn violation<R: Real>(az: R, lo: R, hi: R) -> R {
    if az > hi {
        az - hi
    } else if az < lo {
        lo - az
    } else {
        R::ZERO
    }
}

/// Evaluates `z` (n) against the QP: objective ½‖R z‖² + fᵀz and the violations of every row,
/// with `scratch` (n) for R z. Returns zeros if lengths do not fit. A blocked QP is evaluated
/// block by block (the objective and penalty added up, the violations' maxima taken).
pub fn evaluate<R: Real>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &[R],
    scratch: &mut [R],
) -> Evaluation<R> {
    let (n, m) = (qp.n, qp.m);
    let mut e = Evaluation::zero();
    if f.len() != n || z.len() != n || scratch.len() < n || lo.len() != m || hi.len() != m {
        return e;
    }
    if qp.blocks.is_empty() {
        return evaluate_dense(qp, f, lo, hi, z, scratch);
    }
    for (sub, lists) in qp.blocks() {
        let BlockLists::Listed { vars, rows } = lists else {
            unreachable!("a blocked QP lists its blocks")
        };
        let u = &mut scratch[..sub.n];
        block_times(&sub, vars, z, u);
        let mut linear = R::ZERO;
        for &v in vars {
            linear += f[usize::from(v)] * z[usize::from(v)];
        }
        e.objective += R::from_f64(0.5) * dot_cold(u, u) + linear;
        for (r, &g) in rows.iter().enumerate() {
            let g = usize::from(g);
            let v = violation(dot_cold(sub.row(r), u), lo[g], hi[g]);
            if r < sub.hard_rows {
                if v > e.hard_violation {
                    e.hard_violation = v;
                }
            } else {
                if v > e.soft_violation {
                    e.soft_violation = v;
                }
                e.penalty += sub.penalty[r - sub.hard_rows] * v;
            }
        }
    }
    e
}

/// `u = R_b z_b` of block `sub` with variables `vars`, read from the whole `z`.
fn block_times<R: Real>(sub: &DualQp<'_, R>, vars: &[u16], z: &[R], u: &mut [R]) {
    let nb = sub.n;
    for i in 0..nb {
        let mut acc = R::ZERO;
        for j in i..nb {
            acc += sub.factor[i * nb + j] * z[usize::from(vars[j])];
        }
        u[i] = acc;
    }
}

/// [`evaluate`] of a dense QP.
fn evaluate_dense<R: Real>(
    qp: &DualQp<'_, R>,
    f: &[R],
    lo: &[R],
    hi: &[R],
    z: &[R],
    scratch: &mut [R],
) -> Evaluation<R> {
    let (n, m) = (qp.n, qp.m);
    let mut e = Evaluation::zero();
    let u = &mut scratch[..n];
    upper_times(qp.factor, z, u, n);
    e.objective = R::from_f64(0.5) * dot_cold(u, u) + dot_cold(f, z);
    // Hard rows, then soft rows with their penalties: zipped slices, no bounds checks.
    let h = qp.hard_rows;
    let rows = qp.rows[..h * n].chunks_exact(n);
    for (row, (&lo, &hi)) in rows.zip(lo[..h].iter().zip(&hi[..h])) {
        let v = violation(dot_cold(row, u), lo, hi);
        if v > e.hard_violation {
            e.hard_violation = v;
        }
    }
    let rows = qp.rows[h * n..m * n].chunks_exact(n);
    let soft = lo[h..].iter().zip(&hi[h..]).zip(qp.penalty);
    for (row, ((&lo, &hi), &rho)) in rows.zip(soft) {
        let v = violation(dot_cold(row, u), lo, hi);
        if v > e.soft_violation {
            e.soft_violation = v;
        }
        e.penalty += rho * v;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    const INF: f64 = f64::INFINITY;

    /// `bounds_valid`'s hi − lo ≥ 0 is the three comparisons it replaced, for every pair of
    /// special and ordinary values, in f32 and f64.
    #[test]
    fn bounds_valid_is_the_three_comparisons() {
        fn check<R: Real>() {
            let max = R::from_f64(if R::EPSILON.to_f64() < 1e-10 {
                f64::MAX
            } else {
                f32::MAX as f64
            });
            let values = [
                -INF,
                -1.0,
                -1e-300,
                -0.0,
                0.0,
                1e-300,
                0.5,
                1.0,
                INF,
                f64::NAN,
            ]
            .map(R::from_f64)
            .into_iter()
            .chain([max, -max, R::EPSILON * R::EPSILON * R::EPSILON]);
            let values: Vec<R> = values.collect();
            let inf = R::from_f64(INF);
            for &l in &values {
                for &h in &values {
                    let three = l <= h && l < inf && h > -inf;
                    assert_eq!(bounds_valid(&[l], &[h]), three, "[{l:?}, {h:?}]");
                }
            }
        }
        check::<f32>();
        check::<f64>();
    }

    /// min ½‖z‖² − z₁ − z₂ (H = I, so R = I and M = A), with the given rows.
    fn solve_small(
        rows: &[f64],
        hard: usize,
        penalty: &[f64],
        lo: &[f64],
        hi: &[f64],
    ) -> ([f64; 2], QpReport<f64>) {
        let factor = [1.0, 0.0, 0.0, 1.0];
        let qp = DualQp::new(DualQpParts {
            n: 2,
            factor: &factor,
            rows,
            hard_rows: hard,
            penalty,
            blocks: &[],
        })
        .unwrap();
        let mut floats = [0.0; QpWork::<f64>::floats_len(2)];
        let mut indices = [0u16; 8];
        let mut work = QpWork::new(&mut floats, &mut indices);
        let mut z = [0.0; 2];
        let r = solve(
            &qp,
            &[-1.0, -1.0],
            lo,
            hi,
            &mut z,
            &mut work,
            &QpSettings::default(),
        );
        (z, r)
    }

    #[test]
    fn unconstrained_hard_and_soft() {
        let (z, r) = solve_small(&[], 0, &[], &[], &[]);
        assert_eq!(
            (z, r.status, r.iterations),
            ([1.0, 1.0], QpStatus::Converged, 1)
        );
        // z₁ + z₂ ≤ 1 hard: z = (½, ½), multiplier ½.
        let (z, r) = solve_small(&[1.0, 1.0], 1, &[], &[-INF], &[1.0]);
        assert!(
            (z[0] - 0.5).abs() < 1e-15 && (z[1] - 0.5).abs() < 1e-15,
            "{z:?}"
        );
        assert_eq!(
            (r.status, r.active, r.saturated),
            (QpStatus::Converged, 1, 0)
        );
        // Soft with ρ = ¼ < ½: the cap binds, z = (¾, ¾), violation ½, cost −0.8125.
        let (z, r) = solve_small(&[1.0, 1.0], 0, &[0.25], &[-INF], &[1.0]);
        assert!(
            (z[0] - 0.75).abs() < 1e-15 && (z[1] - 0.75).abs() < 1e-15,
            "{z:?}"
        );
        assert_eq!(
            (r.status, r.active, r.saturated),
            (QpStatus::Converged, 0, 1)
        );
        assert!((r.soft_violation - 0.5).abs() < 1e-15 && (r.cost + 0.8125).abs() < 1e-15);
        // Soft with ρ = 1 > ½: exact, the hard solution.
        let (z, r) = solve_small(&[1.0, 1.0], 0, &[1.0], &[-INF], &[1.0]);
        assert!((z[0] - 0.5).abs() < 1e-15 && r.soft_violation < 1e-15);
    }

    #[test]
    fn infeasible_and_invalid_inputs_are_reported() {
        // z₁ ≤ 0 and z₁ ≥ 1, both hard (the same direction twice).
        let (_, r) = solve_small(&[1.0, 0.0, 1.0, 0.0], 2, &[], &[-INF, 1.0], &[0.0, INF]);
        assert_eq!(r.status, QpStatus::Infeasible);
        assert!(r.hard_violation > 0.49);
        for (lo, hi) in [([2.0], [1.0]), ([f64::NAN], [1.0]), ([INF], [INF])] {
            let (_, r) = solve_small(&[1.0, 1.0], 1, &[], &lo, &hi);
            assert_eq!((r.status, r.iterations), (QpStatus::InvalidInput, 0));
        }
        let factor = [1.0, 0.0, 0.0, 0.0];
        let parts = DualQpParts {
            n: 2,
            factor: &factor,
            rows: &[],
            hard_rows: 0,
            penalty: &[],
            blocks: &[],
        };
        assert!(DualQp::<f64>::new(parts).is_err());
    }
}
