//! The fast gradient method on a box-constrained QP (method §2.5), and an optional exact finish on
//! the active set the iterations identified (method §2.7).
//!
//! Problem: minimise ½ zᵀ H z + fᵀ z subject to lb ≤ z ≤ ub, H symmetric positive definite
//! (n × n, row-major). Constant-step Nesterov scheme for strongly convex functions:
//!
//! ```text
//! z₀ = w₀ = P(initial guess)
//! repeat i = 1..i_max:
//!     z_new = P(w − (H w + f)/Lh)
//!     w     = z_new + c (z_new − z_old)
//!     z_old = z_new          (the paper's listing omits this step and diverges)
//! ```
//! with Lh = λ_max(H), μ = λ_min(H), c = (√Lh − √μ)/(√Lh + √μ) (paper eq. 15). Every iterate is
//! feasible, so stopping at any iteration still yields a usable point.

// Index loops mirror the matrix algebra (rows of row-major slices) and keep bounds checks
// hoistable; iterator chains over several slices read worse here.
#![allow(clippy::needless_range_loop)]

use crate::real::Real;

/// Largest problem the active-set finish ([`polish`]) handles (bit masks of this width).
pub const POLISH_MAX_VARIABLES: usize = 64;

/// Rounds of primal-dual active-set steps [`polish`] tries before its monotone primal phase.
const PRIMAL_DUAL_ROUNDS: u32 = 3;

/// A box-constrained QP's constant data: the Hessian and the FGM step constants.
///
/// # Memory
/// Borrows `n²` scalars (the Hessian); holds two more.
#[derive(Clone, Copy, Debug)]
pub struct BoxQp<'a, R> {
    n: usize,
    hessian: &'a [R],
    inverse: &'a [R],
    inv_lipschitz: R,
    momentum: R,
}

/// Why constant data was refused at construction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SetupError {
    /// A slice has the wrong length; the context names which one.
    Dimension(&'static str),
    /// A value is NaN, infinite or outside its admissible range; the context names which one.
    Value(&'static str),
}

impl core::fmt::Display for SetupError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SetupError::Dimension(what) => write!(f, "wrong dimension: {what}"),
            SetupError::Value(what) => write!(f, "invalid value: {what}"),
        }
    }
}

impl<'a, R: Real> BoxQp<'a, R> {
    /// Wraps a Hessian with its step constants `1/Lh` and momentum `c`.
    ///
    /// # Errors
    /// [`SetupError`] when `hessian.len() != n²`, `n == 0`, any entry is not finite,
    /// `inv_lipschitz` is not positive or `momentum` is outside `[0, 1)`.
    pub fn new(
        n: usize,
        hessian: &'a [R],
        inv_lipschitz: R,
        momentum: R,
    ) -> Result<Self, SetupError> {
        if n == 0 || hessian.len() != n * n {
            return Err(SetupError::Dimension("hessian must be n×n with n ≥ 1"));
        }
        if !crate::real::all_finite(hessian) {
            return Err(SetupError::Value("hessian has a non-finite entry"));
        }
        if !(inv_lipschitz.is_finite() && inv_lipschitz > R::ZERO) {
            return Err(SetupError::Value("inv_lipschitz must be finite and > 0"));
        }
        if !(momentum.is_finite() && momentum >= R::ZERO && momentum < R::ONE) {
            return Err(SetupError::Value("momentum must lie in [0, 1)"));
        }
        Ok(Self {
            n,
            hessian,
            inverse: &[],
            inv_lipschitz,
            momentum,
        })
    }

    /// Adds H⁻¹ (n × n, row-major, computed offline), which the exact finish ([`polish`]) needs.
    ///
    /// # Errors
    /// [`SetupError`] when `inverse.len() != n²` or an entry is not finite.
    pub fn with_inverse(mut self, inverse: &'a [R]) -> Result<Self, SetupError> {
        if inverse.len() != self.n * self.n {
            return Err(SetupError::Dimension("hessian_inverse must be n×n"));
        }
        if !crate::real::all_finite(inverse) {
            return Err(SetupError::Value("hessian_inverse has a non-finite entry"));
        }
        self.inverse = inverse;
        Ok(self)
    }

    /// A view of data already checked by [`Self::new`] (a block of [`crate::box_blocks`]).
    pub(crate) fn trusted(n: usize, hessian: &'a [R], inv_lipschitz: R, momentum: R) -> Self {
        Self {
            n,
            hessian,
            inverse: &[],
            inv_lipschitz,
            momentum,
        }
    }

    /// [`Self::with_inverse`] for an inverse already checked.
    pub(crate) fn trusted_inverse(mut self, inverse: &'a [R]) -> Self {
        self.inverse = inverse;
        self
    }

    /// H⁻¹ if given (empty otherwise).
    pub fn inverse(&self) -> &'a [R] {
        self.inverse
    }

    /// Number of decision variables.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The Hessian, row-major.
    pub fn hessian(&self) -> &'a [R] {
        self.hessian
    }

    /// The step `1/Lh`.
    pub fn inv_lipschitz(&self) -> R {
        self.inv_lipschitz
    }

    /// The momentum coefficient `c` of eq. 15.
    pub fn momentum(&self) -> R {
        self.momentum
    }

    /// `out = H v + f`.
    pub fn gradient(&self, v: &[R], f: &[R], out: &mut [R]) {
        gradient_dyn(self.hessian, f, v, out, self.n);
    }

    /// ½ vᵀ H v + fᵀ v.
    pub fn cost(&self, v: &[R], f: &[R]) -> R {
        let n = self.n;
        let mut acc = R::ZERO;
        for i in 0..n {
            let row = &self.hessian[i * n..(i + 1) * n];
            let mut hv = R::ZERO;
            for j in 0..n {
                hv += row[j] * v[j];
            }
            acc += v[i] * (R::from_f64(0.5) * hv + f[i]);
        }
        acc
    }
}

/// When to stop iterating.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FgmSettings<R> {
    /// The iteration budget `i_max`.
    pub max_iterations: u32,
    /// Early exit when the gradient map `Lh ‖z_new − w‖∞` falls to this value (same units as
    /// the gradient). Zero or negative: always run `max_iterations` (deterministic cost).
    pub tolerance: R,
}

/// What one FGM run did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FgmStats<R> {
    /// Iterations performed.
    pub iterations: u32,
    /// `Lh ‖z_i − w_{i−1}‖∞` of the last iteration (the gradient-map norm; zero at a fixed point).
    pub gradient_map_norm: R,
    /// The early-exit criterion was met.
    pub converged: bool,
}

/// Work vectors of the FGM: the extrapolated point `w` and the gradient.
///
/// # Memory
/// `2n` scalars, borrowed.
pub struct FgmWork<'a, R> {
    /// Extrapolated point `w`.
    pub w: &'a mut [R],
    /// Gradient `H w + f`.
    pub gradient: &'a mut [R],
}

/// Projects `z` onto `[lb, ub]` in place.
pub fn project<R: Real>(z: &mut [R], lb: &[R], ub: &[R]) {
    for ((zi, &l), &u) in z.iter_mut().zip(lb).zip(ub) {
        *zi = zi.clamp_to(l, u);
    }
}

/// Runs the FGM from the initial guess in `z` (projected first); the result is left in `z`.
///
/// Every slice must have length `qp.n()`; otherwise nothing is done and zero iterations are
/// reported (the constructors of [`crate::controller`] make that impossible). `lb ≤ ub`
/// elementwise is the caller's contract.
pub fn solve<R: Real>(
    qp: &BoxQp<'_, R>,
    f: &[R],
    lb: &[R],
    ub: &[R],
    z: &mut [R],
    work: &mut FgmWork<'_, R>,
    settings: &FgmSettings<R>,
) -> FgmStats<R> {
    let n = qp.n;
    if f.len() != n
        || lb.len() != n
        || ub.len() != n
        || z.len() != n
        || work.w.len() != n
        || work.gradient.len() != n
    {
        return FgmStats {
            iterations: 0,
            gradient_map_norm: R::ZERO,
            converged: false,
        };
    }
    project(z, lb, ub);
    work.w.copy_from_slice(z);
    if settings.max_iterations == 0 {
        // What the iteration below returns for a budget of 0 (the finish alone from the
        // projected start, e.g. warm-started at long horizons), without its set-up.
        return FgmStats {
            iterations: 0,
            gradient_map_norm: R::ZERO,
            converged: false,
        };
    }
    // Sizes met in practice get a constant-size kernel: the compiler unrolls and vectorises the
    // axpy loop (method §7: 1.9× in f64, 2.6× in f32 over a runtime-size row-dot loop).
    macro_rules! dispatch {
        ($($size:literal),*) => {
            match n {
                $($size => iterate::<R, $size>(qp, f, lb, ub, z, work.w, work.gradient, settings),)*
                _ => iterate_dyn(qp, f, lb, ub, z, work.w, work.gradient, settings, n),
            }
        };
    }
    dispatch!(3, 4, 5, 6, 8, 10, 12, 16, 20)
}

#[allow(clippy::too_many_arguments)] // the FGM's operands, kept apart so each can live where it must
#[inline(never)]
fn iterate<R: Real, const N: usize>(
    qp: &BoxQp<'_, R>,
    f: &[R],
    lb: &[R],
    ub: &[R],
    z: &mut [R],
    w: &mut [R],
    g: &mut [R],
    settings: &FgmSettings<R>,
) -> FgmStats<R> {
    if N <= SMALL {
        return iterate_small::<R, N>(qp, f, lb, ub, z, w, settings);
    }
    iterate_with(qp, f, lb, ub, z, w, g, settings, N, gradient_fixed::<R, N>)
}

/// Largest size whose whole iteration runs on local copies ([`iterate_small`]).
const SMALL: usize = 4;

/// [`iterate_with`] for a small QP (a decoupled block of [`crate::box_blocks`]) on local copies
/// of H, f, the bounds and both iterates, so that the compiler can keep them in registers
/// across the iterations instead of reloading them from memory in every one. The gradient's
/// operations and their order are [`gradient_fixed`]'s (g_i = f_i + h_i0 v_0 + h_i1 v_1 + …),
/// so the iterates are bit-identical to it.
#[allow(clippy::too_many_arguments)] // see `iterate`
#[inline(always)]
fn iterate_small<R: Real, const N: usize>(
    qp: &BoxQp<'_, R>,
    f: &[R],
    lb: &[R],
    ub: &[R],
    z: &mut [R],
    w: &mut [R],
    settings: &FgmSettings<R>,
) -> FgmStats<R> {
    let h: [[R; N]; N] = core::array::from_fn(|i| core::array::from_fn(|j| qp.hessian[i * N + j]));
    let local = |v: &[R]| -> [R; N] { core::array::from_fn(|i| v[i]) };
    let (f, lb, ub) = (local(f), local(lb), local(ub));
    let (mut zl, mut wl) = (local(z), local(w));
    let mut g = [R::ZERO; N];
    let gradient = |w: &[R], g: &mut [R]| {
        for i in 0..N {
            let mut acc = f[i];
            for j in 0..N {
                acc += h[i][j] * w[j];
            }
            g[i] = acc;
        }
    };
    let stats = iterate_with(
        qp,
        &f,
        &lb,
        &ub,
        &mut zl,
        &mut wl,
        &mut g,
        settings,
        N,
        |_, _, v, g| gradient(v, g),
    );
    z[..N].copy_from_slice(&zl);
    w[..N].copy_from_slice(&wl);
    stats
}

#[allow(clippy::too_many_arguments)] // see `iterate`
#[inline(always)]
fn iterate_dyn<R: Real>(
    qp: &BoxQp<'_, R>,
    f: &[R],
    lb: &[R],
    ub: &[R],
    z: &mut [R],
    w: &mut [R],
    g: &mut [R],
    settings: &FgmSettings<R>,
    n: usize,
) -> FgmStats<R> {
    iterate_with(qp, f, lb, ub, z, w, g, settings, n, |h, f, v, g| {
        gradient_dyn(h, f, v, g, n)
    })
}

#[allow(clippy::too_many_arguments)] // see `iterate`
#[inline(always)]
fn iterate_with<R: Real>(
    qp: &BoxQp<'_, R>,
    f: &[R],
    lb: &[R],
    ub: &[R],
    z: &mut [R],
    w: &mut [R],
    g: &mut [R],
    settings: &FgmSettings<R>,
    n: usize,
    gradient: impl Fn(&[R], &[R], &[R], &mut [R]),
) -> FgmStats<R> {
    let (h, f, lb, ub) = (&qp.hessian[..n * n], &f[..n], &lb[..n], &ub[..n]);
    let (z, w, g) = (&mut z[..n], &mut w[..n], &mut g[..n]);
    let step = qp.inv_lipschitz;
    let momentum = qp.momentum;
    // Early exit compares ‖z_new − w‖∞ with tolerance/Lh, which saves a multiply per element.
    let threshold = settings.tolerance * step;
    let mut iterations = 0;
    let mut last_move = R::ZERO;
    let mut converged = false;
    // With a fixed count (tolerance ≤ 0) only the last iteration needs the gradient-map norm;
    // the others skip its abs/compare per element.
    let untracked = if settings.tolerance > R::ZERO {
        0
    } else {
        settings.max_iterations.saturating_sub(1)
    };
    while iterations < untracked {
        gradient(h, f, w, g);
        project_and_extrapolate::<R, false>(z, w, g, lb, ub, step, momentum);
        iterations += 1;
    }
    while iterations < settings.max_iterations {
        gradient(h, f, w, g);
        last_move = project_and_extrapolate::<R, true>(z, w, g, lb, ub, step, momentum);
        iterations += 1;
        if last_move <= threshold {
            converged = true;
            break;
        }
    }
    FgmStats {
        iterations,
        gradient_map_norm: last_move / step,
        converged,
    }
}

/// The projected gradient step and the extrapolation of one iteration:
/// `t = P(w − g/Lh)`, `w ← t + c (t − z)`, `z ← t`. With `TRACK` it also returns
/// `‖t − w‖∞` (the early-exit and gradient-map measure), otherwise zero.
#[inline(always)]
fn project_and_extrapolate<R: Real, const TRACK: bool>(
    z: &mut [R],
    w: &mut [R],
    g: &[R],
    lb: &[R],
    ub: &[R],
    step: R,
    momentum: R,
) -> R {
    let mut largest = R::ZERO;
    for i in 0..z.len() {
        let t = (w[i] - step * g[i]).clamp_to(lb[i], ub[i]);
        if TRACK {
            let d = (t - w[i]).abs();
            if d > largest {
                largest = d;
            }
        }
        w[i] = t + momentum * (t - z[i]);
        z[i] = t;
    }
    largest
}

/// [`gradient_dyn`] for a size known at compile time. On the Cortex-M4, `v` is first copied into
/// a local array so that, fully unrolled, it stays in FPU registers across all rows; the
/// arithmetic (and its order) is unchanged.
#[inline(always)]
fn gradient_fixed<R: Real, const N: usize>(h: &[R], f: &[R], v: &[R], g: &mut [R]) {
    if cfg!(target_arch = "arm") {
        let (h, f, g) = (&h[..N * N], &f[..N], &mut g[..N]);
        let v: [R; N] = core::array::from_fn(|j| v[j]);
        for i in 0..N {
            let row = &h[i * N..(i + 1) * N];
            let mut acc = f[i];
            for j in 0..N {
                acc += row[j] * v[j];
            }
            g[i] = acc;
        }
    } else {
        gradient_dyn(h, f, v, g, N);
    }
}

/// `g = H v + f`.
///
/// H is symmetric, so row i is column i and both loop orders perform the same additions in the
/// same order (g_i = f_i + h_i0 v_0 + h_i1 v_1 + …): results are bit-identical across targets.
/// On hosts the column (axpy) order vectorises; on the Cortex-M4 (scalar FPU) the row order
/// keeps the accumulator in a register instead of storing g after every column.
#[inline(always)]
fn gradient_dyn<R: Real>(h: &[R], f: &[R], v: &[R], g: &mut [R], n: usize) {
    let (h, f, v, g) = (&h[..n * n], &f[..n], &v[..n], &mut g[..n]);
    if cfg!(target_arch = "arm") {
        for i in 0..n {
            let row = &h[i * n..(i + 1) * n];
            let mut acc = f[i];
            for j in 0..n {
                acc += row[j] * v[j];
            }
            g[i] = acc;
        }
    } else {
        g.copy_from_slice(f);
        for j in 0..n {
            let vj = v[j];
            let column = &h[j * n..(j + 1) * n];
            for i in 0..n {
                g[i] += column[i] * vj;
            }
        }
    }
}

/// How the active-set finish ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolishOutcome {
    /// KKT conditions hold on the final active set: the point is the exact QP optimum (to
    /// round-off).
    Optimal,
    /// The round budget ran out; the point is feasible and no worse than the FGM's.
    RoundLimit,
    /// No H⁻¹ was given, the problem is larger than [`POLISH_MAX_VARIABLES`], or a reduced
    /// system was not numerically positive definite; the FGM point is kept.
    Skipped,
}

/// Work space of [`polish`].
///
/// # Memory
/// `n² + 4n` scalars, borrowed.
pub struct PolishWork<'a, R> {
    /// Cholesky factor of the active block of H⁻¹ (up to `n²`).
    pub factor: &'a mut [R],
    /// Unconstrained minimiser −H⁻¹ f (`n`).
    pub unconstrained: &'a mut [R],
    /// Candidate point on the current face (`n`).
    pub candidate: &'a mut [R],
    /// Multipliers of the active bounds, = the gradient there (`n`).
    pub multipliers: &'a mut [R],
    /// The FGM point the finish started from (`n`).
    pub start: &'a mut [R],
}

impl<R> PolishWork<'_, R> {
    /// Scalars needed for `n` variables.
    pub const fn len(n: usize) -> usize {
        n * n + 4 * n
    }
}

/// What [`polish`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolishStats {
    /// How it ended.
    pub outcome: PolishOutcome,
    /// Reduced systems solved.
    pub rounds: u32,
}

/// Finishes an FGM point `z` (feasible) with a primal active-set method.
///
/// The bounds that one more projected gradient step would clamp `z` to are taken as active and
/// `z` snaps to them. On a face (active set A held at its bounds b) the minimiser is
/// `z = z_u + H⁻¹[:, A] ν` with `z_u = −H⁻¹ f` and `H⁻¹[A, A] ν = b − z_u[A]`, and ν is the
/// gradient on A, i.e. the bounds' multipliers: only a |A| × |A| system is factorised per round,
/// using the H⁻¹ precomputed offline. First, up to three primal-dual rounds re-select the whole
/// active set from each candidate (violated bounds in, wrong-sign multipliers out); if that
/// does not settle, primal rounds follow from the FGM point: a candidate outside the box is
/// approached as far as feasibility allows and the blocking bound is added; at a feasible
/// candidate, a bound whose multiplier has the wrong sign is released. `z` stays feasible and every round lowers the
/// cost; `Optimal` means the KKT conditions hold (the exact optimum), and a finish that runs out
/// of rounds falls back to the FGM point if that was better, so the result is never worse than
/// the FGM's.
pub fn polish<R: Real>(
    qp: &BoxQp<'_, R>,
    f: &[R],
    lb: &[R],
    ub: &[R],
    z: &mut [R],
    work: &mut PolishWork<'_, R>,
    max_rounds: u32,
) -> PolishStats {
    // Sizes met in practice (those of `solve`: the decoupled blocks of Nc moves and small dense
    // QPs) get a copy with every loop bound a constant: unrolled and without bounds checks, the
    // same operations in the same order, so bit-identical to the general one (method §2.7.2:
    // 1.8× fewer host instructions per warm solve of the quadrotor's blocks of 3, 1.1× at blocks
    // of 20). Not on the board: a copy costs flash (6.7 KB for n = 3 alone), and the board's
    // instruction counts stay those of the general copy.
    #[cfg(target_arch = "arm")]
    {
        polish_sized::<R, 0>(qp, f, lb, ub, z, work, max_rounds)
    }
    #[cfg(not(target_arch = "arm"))]
    {
        macro_rules! dispatch {
            ($($size:literal),*) => {
                match qp.n {
                    $($size => polish_sized::<R, $size>(qp, f, lb, ub, z, work, max_rounds),)*
                    _ => polish_sized::<R, 0>(qp, f, lb, ub, z, work, max_rounds),
                }
            };
        }
        dispatch!(3, 4, 5, 6, 8, 10, 12, 16, 20)
    }
}

/// [`polish`] for n = `N`, or for any n with `N` = 0.
fn polish_sized<R: Real, const N: usize>(
    qp: &BoxQp<'_, R>,
    f: &[R],
    lb: &[R],
    ub: &[R],
    z: &mut [R],
    work: &mut PolishWork<'_, R>,
    max_rounds: u32,
) -> PolishStats {
    let n = if N == 0 { qp.n } else { N };
    let skipped = |rounds| PolishStats {
        outcome: PolishOutcome::Skipped,
        rounds,
    };
    if n > POLISH_MAX_VARIABLES
        || qp.inverse.len() != n * n
        || f.len() != n
        || lb.len() != n
        || ub.len() != n
        || z.len() != n
        || work.factor.len() < n * n
        || work.unconstrained.len() < n
        || work.candidate.len() < n
        || work.multipliers.len() < n
        || work.start.len() < n
    {
        return skipped(0);
    }
    let (h, inv) = (qp.hessian, qp.inverse);
    let zu = &mut work.unconstrained[..n];
    // The gradient at z picks the initial active set; z_u = −H⁻¹ f serves every face.
    let g = &mut work.candidate[..n];
    gradient_dyn(h, f, z, g, n);
    let mut fixed: u64 = 0;
    let mut at_upper: u64 = 0;
    // A bound is taken as active when one more projected gradient step would clamp the
    // variable there (the FGM's own identification of the active set); the variable snaps to it.
    let step = qp.inv_lipschitz;
    let start = &mut work.start[..n];
    start.copy_from_slice(z);
    for i in 0..n {
        let trial = z[i] - step * g[i];
        if trial <= lb[i] && g[i] > R::ZERO {
            fixed |= 1 << i;
            z[i] = lb[i];
        } else if trial >= ub[i] && g[i] < R::ZERO {
            fixed |= 1 << i;
            at_upper |= 1 << i;
            z[i] = ub[i];
        }
    }
    for i in 0..n {
        let row = &inv[i * n..(i + 1) * n];
        let mut acc = R::ZERO;
        for j in 0..n {
            acc -= row[j] * f[j];
        }
        zu[i] = acc;
    }
    // Multipliers are gradients of magnitude ~ Lh·|z| + |f|; the tolerance is a few hundred ulps
    // of that scale so round-off never releases a bound that is truly active.
    let mut scale = R::ONE;
    for i in 0..n {
        let s = f[i].abs() + z[i].abs() / qp.inv_lipschitz;
        if s > scale {
            scale = s;
        }
    }
    let tolerance = R::from_f64(256.0) * R::EPSILON * scale;
    let mut rounds = 0;
    // Phase 1, primal-dual active-set steps: every face solve re-selects the whole active set
    // from the candidate's bound violations and the multipliers' signs, so several missing
    // bounds are found in one solve (the primal method below finds one per solve). An unchanged
    // set means a feasible candidate with correct multipliers: the KKT point. It can cycle on
    // some Hessians, so it gets a few rounds and then hands over, from the unchanged FGM point.
    let (mut dual_fixed, mut dual_upper) = (fixed, at_upper);
    while rounds < max_rounds.min(PRIMAL_DUAL_ROUNDS) {
        rounds += 1;
        if !solve_face(
            inv,
            zu,
            lb,
            ub,
            dual_fixed,
            dual_upper,
            n,
            work.factor,
            work.candidate,
            work.multipliers,
        ) {
            break;
        }
        let candidate = &work.candidate[..n];
        let (mut next_fixed, mut next_upper) = (0u64, 0u64);
        let mut slot = 0;
        for i in 0..n {
            let bit = 1u64 << i;
            if dual_fixed & bit != 0 {
                let nu = work.multipliers[slot];
                slot += 1;
                let keep = if dual_upper & bit != 0 {
                    nu <= tolerance
                } else {
                    nu >= -tolerance
                };
                if keep {
                    next_fixed |= bit;
                    next_upper |= dual_upper & bit;
                }
            } else if candidate[i] < lb[i] {
                next_fixed |= bit;
            } else if candidate[i] > ub[i] {
                next_fixed |= bit;
                next_upper |= bit;
            }
        }
        if next_fixed == dual_fixed && next_upper == dual_upper {
            z.copy_from_slice(candidate);
            return PolishStats {
                outcome: PolishOutcome::Optimal,
                rounds,
            };
        }
        dual_fixed = next_fixed;
        dual_upper = next_upper;
    }
    // Phase 2, primal active-set steps from the FGM point: monotone, feasible throughout.
    while rounds < max_rounds {
        rounds += 1;
        if !solve_face(
            inv,
            zu,
            lb,
            ub,
            fixed,
            at_upper,
            n,
            work.factor,
            work.candidate,
            work.multipliers,
        ) {
            return skipped(rounds);
        }
        let candidate = &work.candidate[..n];
        let mut alpha = R::ONE;
        let mut blocking: Option<(usize, bool)> = None;
        for i in 0..n {
            if fixed & (1 << i) != 0 {
                continue;
            }
            let d = candidate[i] - z[i];
            if candidate[i] < lb[i] && d < R::ZERO {
                let a = (lb[i] - z[i]) / d;
                if a < alpha {
                    alpha = a;
                    blocking = Some((i, false));
                }
            } else if candidate[i] > ub[i] && d > R::ZERO {
                let a = (ub[i] - z[i]) / d;
                if a < alpha {
                    alpha = a;
                    blocking = Some((i, true));
                }
            }
        }
        for i in 0..n {
            z[i] = if fixed & (1 << i) != 0 {
                candidate[i]
            } else {
                (z[i] + alpha * (candidate[i] - z[i])).clamp_to(lb[i], ub[i])
            };
        }
        if let Some((i, upper)) = blocking {
            z[i] = if upper { ub[i] } else { lb[i] };
            fixed |= 1 << i;
            if upper {
                at_upper |= 1 << i;
            } else {
                at_upper &= !(1 << i);
            }
            continue;
        }
        // Full step: z is the face's minimiser and ν its multipliers.
        let mut worst: Option<usize> = None;
        let mut worst_violation = tolerance;
        for (slot, i) in (0..n).filter(|i| fixed & (1 << i) != 0).enumerate() {
            let nu = work.multipliers[slot];
            // At a lower bound the gradient must point up (ν ≥ 0), at an upper bound down.
            let violation = if at_upper & (1 << i) != 0 { nu } else { -nu };
            if violation > worst_violation {
                worst_violation = violation;
                worst = Some(i);
            }
        }
        match worst {
            None => {
                return PolishStats {
                    outcome: PolishOutcome::Optimal,
                    rounds,
                }
            }
            Some(i) => {
                fixed &= !(1 << i);
                at_upper &= !(1 << i);
            }
        }
    }
    // Snapping to the identified bounds may have cost more than the rounds recovered: keep the
    // better of the finish and the FGM point.
    if qp.cost(z, f) > qp.cost(&work.start[..n], f) {
        z.copy_from_slice(&work.start[..n]);
    }
    PolishStats {
        outcome: PolishOutcome::RoundLimit,
        rounds,
    }
}

/// The minimiser on the face where the `fixed` variables sit at their bounds (upper where
/// `at_upper`): `candidate = z_u + H⁻¹[:, A] ν` with `H⁻¹[A, A] ν = b − z_u[A]` (Cholesky of the
/// k × k block, k = |A|). Writes ν (in the order of A) to `multipliers`. Returns `false` when the
/// block is not numerically positive definite.
#[allow(clippy::too_many_arguments)] // the reduced system's operands
#[cfg_attr(not(target_arch = "arm"), inline(always))] // into polish's sized copies (host)
fn solve_face<R: Real>(
    inv: &[R],
    zu: &[R],
    lb: &[R],
    ub: &[R],
    fixed: u64,
    at_upper: u64,
    n: usize,
    factor: &mut [R],
    candidate: &mut [R],
    multipliers: &mut [R],
) -> bool {
    let mut active = [0u8; POLISH_MAX_VARIABLES];
    let mut k = 0;
    for i in 0..n {
        if fixed & (1 << i) != 0 {
            active[k] = i as u8;
            k += 1;
        }
    }
    let active = &active[..k];
    let nu = &mut multipliers[..k];
    for (a, &i) in active.iter().enumerate() {
        let i = usize::from(i);
        let bound = if at_upper & (1 << i) != 0 {
            ub[i]
        } else {
            lb[i]
        };
        nu[a] = bound - zu[i];
        for (b, &j) in active[..=a].iter().enumerate() {
            factor[a * k + b] = inv[i * n + usize::from(j)];
        }
    }
    // In-place lower Cholesky of H⁻¹[A, A], then forward and back substitution for ν.
    for a in 0..k {
        for b in 0..=a {
            let mut s = factor[a * k + b];
            for c in 0..b {
                s -= factor[a * k + c] * factor[b * k + c];
            }
            if a == b {
                let i = usize::from(active[a]);
                if !s.is_finite() || s <= R::EPSILON * inv[i * n + i].abs() {
                    return false;
                }
                factor[a * k + a] = s.sqrt();
            } else {
                factor[a * k + b] = s / factor[b * k + b];
            }
        }
    }
    for a in 0..k {
        let mut s = nu[a];
        for c in 0..a {
            s -= factor[a * k + c] * nu[c];
        }
        nu[a] = s / factor[a * k + a];
    }
    for a in (0..k).rev() {
        let mut s = nu[a];
        for c in a + 1..k {
            s -= factor[c * k + a] * nu[c];
        }
        nu[a] = s / factor[a * k + a];
    }
    for i in 0..n {
        let row = &inv[i * n..(i + 1) * n];
        let mut acc = zu[i];
        for (a, &j) in active.iter().enumerate() {
            acc += row[usize::from(j)] * nu[a];
        }
        candidate[i] = acc;
    }
    // On the face the active entries are exactly their bounds (not round-off away from them).
    for &i in active {
        let i = usize::from(i);
        candidate[i] = if at_upper & (1 << i) != 0 {
            ub[i]
        } else {
            lb[i]
        };
    }
    true
}
