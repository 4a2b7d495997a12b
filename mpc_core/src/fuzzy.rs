//! Takagi–Sugeno multi-model ("fuzzy") MPC, runtime part (paper Section VI, eqs 38–40 and 46–47;
//! method §3.3): the [`ControlLaw`] [`FuzzyMpc`] over [`FuzzyData`], [`FuzzyState`] and
//! [`FuzzyWorkspace`]. no_std, no allocation, f32 or f64.
//!
//! `m` local linear models `(Aʲ, Bʲ, Cʲ)` each get their own condensed QP in absolute moves
//! (method §2.4) and their own FGM solve per sample. A scheduling variable `φ = (1 − α)·y + α·yʳ` of one output (for
//! the pH reactor the pH, α = ½) gives the validities `ωʲ(φ)` from triangular
//! membership functions normalised so that `Σ ωʲ = 1` (eq 39); the applied move is the blend
//! (eq 38)
//!
//! ```text
//! Δu(k) = Σⱼ ωʲ Δuʲ(k),   u(k) = u(k−1) + Δu(k) = Σⱼ ωʲ Uʲ₀
//! ```
//!
//! Each `Uʲ₀` lies in the input box and the validities are a convex combination, so `u(k)`
//! lies in the box too (for the pH reactor `0 ≤ qB ≤ 0.5` always holds).
//!
//! **Validity-weighted move penalty (eq 46).** Model j penalises its moves with
//! `λʲ = ωʲ · wʲ`, `wʲ = ρ · gainⱼ²` (eq 47: `gainⱼ = Cⱼ(I − Aⱼ)⁻¹Bⱼ`, ρ a design scale), so
//! its scaled Hessian changes every sample: `Hʲ(λ) = H₀ʲ + λ Mʲ`, with `H₀ʲ` the output-tracking
//! part and `Mʲ` the move-penalty part for a unit weight (both precomputed, scaled by the fixed
//! diagonal `Dʲ`). The FGM constants use Weyl's bounds, valid for every `λ ≥ 0`:
//!
//! ```text
//! Lh(λ) = λmax(H₀) + λ·λmax(M) ≥ λmax(H(λ)),   μ(λ) = λmin(H₀) + λ·λmin(M) ≤ λmin(H(λ))
//! ```
//!
//! A constant-step FGM with `L ≥ λmax` and `0 < μ ≤ λmin` converges at the rate of `L/μ`, so the
//! solve is sound whatever the validity; `H(λ)` is formed in the workspace (`n²` additions per
//! active model and sample). The linear term's `u(k−1)` gain depends on `λ` the same way
//! (`P(λ) = P₀ + λ P_M`). A model with `ωʲ = 0` is not solved at all.
//!
//! Measurements are checked before anything else: a NaN or ±∞ in `x`, `y` or the reference
//! holds `u(k−1)` and never reaches the memberships or the solver ([`Status::NonFiniteInput`]).

// Index loops mirror the matrix algebra (rows of row-major slices) and keep bounds checks
// hoistable; iterator chains over several slices read worse here.
#![allow(clippy::needless_range_loop)]

use crate::controller::{
    assemble_linear_term, cold_start_moves, shift_moves, LinearGains, Settings,
};
use crate::fgm::{self, BoxQp, FgmWork, SetupError};
use crate::law::{Buffer, ControlLaw, Dims, Report};
use crate::qp::{
    DualQpParts, MpcConstraintParts, MpcConstraints, MpcMeasurement, MpcReport, MpcWork, QpReport,
    QpSettings, QpStatus,
};
use crate::real::{all_finite, Real};
use crate::status::Status;
use core::marker::PhantomData;

/// Largest number of local models (warm-start validity is kept in a 64-bit mask).
pub const MAX_MODELS: usize = 64;

/// The slices a [`FuzzyData`] is built from. All matrices are row-major; per-model blocks are
/// concatenated model after model (`m` models, `n = NC · NU` decision variables each).
///
/// # Memory
/// `m·(2n² + n·(NX + NY + 2NU) + 3n + 8) + 2NU + 2NY` scalars.
#[derive(Clone, Copy, Debug)]
pub struct FuzzyParts<'a, R> {
    /// Plant states NX.
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Outputs NY.
    pub ny: usize,
    /// Control horizon NC.
    pub nc: usize,
    /// Number of local models m.
    pub models: usize,
    /// Index of the output that schedules.
    pub schedule_output: usize,
    /// α in `φ = (1 − α)·y + α·yʳ` of that output: 0 schedules on the measurement, 1 on the
    /// reference, ½ on the midpoint of the move about to be made.
    pub schedule_reference_weight: R,
    /// Left foot of each triangular membership (m); equal to the peak for a left shoulder.
    pub membership_left: &'a [R],
    /// Peak of each membership (m), strictly increasing.
    pub membership_peak: &'a [R],
    /// Right foot of each membership (m); equal to the peak for a right shoulder.
    pub membership_right: &'a [R],
    /// Scaled output-tracking Hessians `D H₀ D` (m · n²).
    pub hessian_base: &'a [R],
    /// Scaled unit move-penalty Hessians `D M D` (m · n²).
    pub hessian_rate: &'a [R],
    /// `λmax(D H₀ D)` (m).
    pub lipschitz_base: &'a [R],
    /// `λmax(D M D)` (m).
    pub lipschitz_rate: &'a [R],
    /// A lower bound of `λmin(D H₀ D)` (m), ≥ 0.
    pub convexity_base: &'a [R],
    /// A lower bound of `λmin(D M D)` (m), ≥ 0; `convexity_base + convexity_rate > 0`.
    pub convexity_rate: &'a [R],
    /// Move weight per unit validity `wʲ = ρ gainⱼ²` (m), so `λʲ = ωʲ wʲ` (eq 46).
    pub rate_weight: &'a [R],
    /// `F_Δx` per model (m · n · NX).
    pub state_gain: &'a [R],
    /// `G` per model (m · n · NY), applied to `yʳ − y`.
    pub error_gain: &'a [R],
    /// `P₀` per model (m · n · NU), applied to `u(k−1)`.
    pub input_gain_base: &'a [R],
    /// `P_M` per model (m · n · NU): `P(λ) = P₀ + λ P_M`.
    pub input_gain_rate: &'a [R],
    /// Diagonal scalings `D` (m · n), `U = D z`.
    pub scaling: &'a [R],
    /// Scaled lower bounds `u_min / D` (m · n).
    pub lower: &'a [R],
    /// Scaled upper bounds `u_max / D` (m · n).
    pub upper: &'a [R],
    /// Input lower bounds (NU).
    pub u_min: &'a [R],
    /// Input upper bounds (NU).
    pub u_max: &'a [R],
    /// Lowest admissible reference (NY).
    pub reference_min: &'a [R],
    /// Highest admissible reference (NY).
    pub reference_max: &'a [R],
}

/// Checked constant data of a fuzzy controller (can live in flash).
#[derive(Clone, Copy, Debug)]
pub struct FuzzyData<'a, R> {
    p: FuzzyParts<'a, R>,
    /// Hard input-rate bounds δ (NU), or empty: the box-only FGM path.
    rate_max: &'a [R],
}

fn check_len<R>(s: &[R], len: usize, what: &'static str) -> Result<(), SetupError> {
    if s.len() == len {
        Ok(())
    } else {
        Err(SetupError::Dimension(what))
    }
}

fn check_finite<R: Real>(s: &[R], what: &'static str) -> Result<(), SetupError> {
    if all_finite(s) {
        Ok(())
    } else {
        Err(SetupError::Value(what))
    }
}

/// Checks triangular memberships (left, peak, right per model) for a partition that covers
/// `[peak₀, peak_{m−1}]` with a positive sum everywhere: feet around their peak, peaks strictly
/// increasing, inner sides not degenerate, and neighbours overlapping.
///
/// # Errors
/// [`SetupError::Value`] saying which rule is broken.
pub fn check_memberships<R: Real>(left: &[R], peak: &[R], right: &[R]) -> Result<(), SetupError> {
    let m = peak.len();
    if m == 0 || left.len() != m || right.len() != m {
        return Err(SetupError::Dimension(
            "memberships need m ≥ 1 left, peak and right values",
        ));
    }
    check_finite(left, "membership_left has a non-finite entry")?;
    check_finite(peak, "membership_peak has a non-finite entry")?;
    check_finite(right, "membership_right has a non-finite entry")?;
    for j in 0..m {
        if !(left[j] <= peak[j] && peak[j] <= right[j]) {
            return Err(SetupError::Value(
                "membership: each triangle needs left ≤ peak ≤ right",
            ));
        }
    }
    for j in 1..m {
        if peak[j] <= peak[j - 1] {
            return Err(SetupError::Value(
                "membership: peaks must increase strictly (memberships not monotone)",
            ));
        }
        if right[j - 1] <= peak[j - 1] || left[j] >= peak[j] {
            return Err(SetupError::Value(
                "membership: inner sides of neighbouring triangles must have positive width",
            ));
        }
        if left[j] >= right[j - 1] || left[j] < left[j - 1] || right[j] < right[j - 1] {
            return Err(SetupError::Value(
                "membership: neighbouring triangles must overlap, feet in increasing order",
            ));
        }
    }
    Ok(())
}

/// Membership grade of one triangle at `phi` (a foot equal to the peak is a shoulder).
#[inline]
fn triangle<R: Real>(phi: R, left: R, peak: R, right: R) -> R {
    if phi < left || phi > right {
        R::ZERO
    } else if phi <= peak {
        if peak > left {
            (phi - left) / (peak - left)
        } else {
            R::ONE
        }
    } else if right > peak {
        (right - phi) / (right - peak)
    } else {
        R::ONE
    }
}

/// Normalised validities `ωʲ(φ)` (eq 39) of triangular memberships checked by
/// [`check_memberships`]; `φ` is first clamped to `[peak₀, peak_{m−1}]` (the outer models
/// extend as shoulders). `phi` must be finite; `out` has m entries.
pub fn validities<R: Real>(phi: R, left: &[R], peak: &[R], right: &[R], out: &mut [R]) {
    let m = peak.len();
    let phi = phi.clamp_to(peak[0], peak[m - 1]);
    let mut sum = R::ZERO;
    for j in 0..m {
        let w = triangle(phi, left[j], peak[j], right[j]);
        out[j] = w;
        sum += w;
    }
    // sum > 0 by the partition checks; the guard keeps a hand-made table from dividing by 0.
    if sum > R::ZERO {
        for w in out[..m].iter_mut() {
            *w = *w / sum;
        }
    }
}

impl<'a, R: Real> FuzzyData<'a, R> {
    /// Checks and wraps the parts.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] naming the first slice whose length does not fit,
    /// [`SetupError::Value`] for non-finite entries, bad memberships (see
    /// [`check_memberships`]), non-positive scalings or curvature bounds, or `min > max`.
    pub fn new(p: FuzzyParts<'a, R>) -> Result<Self, SetupError> {
        if p.nx == 0 || p.nu == 0 || p.ny == 0 || p.nc == 0 {
            return Err(SetupError::Dimension("NX, NU, NY and NC must all be ≥ 1"));
        }
        if p.models == 0 || p.models > MAX_MODELS {
            return Err(SetupError::Dimension("models must lie in 1..=64"));
        }
        if p.nc * p.nu > fgm::POLISH_MAX_VARIABLES {
            return Err(SetupError::Dimension("n = NC·NU must not exceed 64"));
        }
        if p.schedule_output >= p.ny {
            return Err(SetupError::Dimension("schedule_output must be < NY"));
        }
        if !(p.schedule_reference_weight >= R::ZERO && p.schedule_reference_weight <= R::ONE) {
            return Err(SetupError::Value(
                "schedule_reference_weight must lie in [0, 1]",
            ));
        }
        let (m, n) = (p.models, p.nc * p.nu);
        check_len(p.membership_left, m, "membership_left must have m entries")?;
        check_len(p.membership_peak, m, "membership_peak must have m entries")?;
        check_len(
            p.membership_right,
            m,
            "membership_right must have m entries",
        )?;
        check_len(p.hessian_base, m * n * n, "hessian_base must be m · n²")?;
        check_len(p.hessian_rate, m * n * n, "hessian_rate must be m · n²")?;
        for (s, what) in [
            (p.lipschitz_base, "lipschitz_base must have m entries"),
            (p.lipschitz_rate, "lipschitz_rate must have m entries"),
            (p.convexity_base, "convexity_base must have m entries"),
            (p.convexity_rate, "convexity_rate must have m entries"),
            (p.rate_weight, "rate_weight must have m entries"),
        ] {
            check_len(s, m, what)?;
        }
        check_len(p.state_gain, m * n * p.nx, "state_gain must be m · n · NX")?;
        check_len(p.error_gain, m * n * p.ny, "error_gain must be m · n · NY")?;
        check_len(
            p.input_gain_base,
            m * n * p.nu,
            "input_gain_base must be m · n · NU",
        )?;
        check_len(
            p.input_gain_rate,
            m * n * p.nu,
            "input_gain_rate must be m · n · NU",
        )?;
        check_len(p.scaling, m * n, "scaling must be m · n")?;
        check_len(p.lower, m * n, "lower must be m · n")?;
        check_len(p.upper, m * n, "upper must be m · n")?;
        check_len(p.u_min, p.nu, "u_min must have NU entries")?;
        check_len(p.u_max, p.nu, "u_max must have NU entries")?;
        check_len(p.reference_min, p.ny, "reference_min must have NY entries")?;
        check_len(p.reference_max, p.ny, "reference_max must have NY entries")?;
        check_memberships(p.membership_left, p.membership_peak, p.membership_right)?;
        for (s, what) in [
            (p.hessian_base, "hessian_base has a non-finite entry"),
            (p.hessian_rate, "hessian_rate has a non-finite entry"),
            (p.state_gain, "state_gain has a non-finite entry"),
            (p.error_gain, "error_gain has a non-finite entry"),
            (p.input_gain_base, "input_gain_base has a non-finite entry"),
            (p.input_gain_rate, "input_gain_rate has a non-finite entry"),
            (p.lower, "lower has a non-finite entry"),
            (p.upper, "upper has a non-finite entry"),
            (p.u_min, "u_min has a non-finite entry"),
            (p.u_max, "u_max has a non-finite entry"),
        ] {
            check_finite(s, what)?;
        }
        let nonneg = |s: &[R]| s.iter().all(|v| v.is_finite() && *v >= R::ZERO);
        if !(nonneg(p.lipschitz_base)
            && nonneg(p.lipschitz_rate)
            && nonneg(p.convexity_base)
            && nonneg(p.convexity_rate)
            && nonneg(p.rate_weight))
        {
            return Err(SetupError::Value(
                "curvature bounds and rate weights must be finite and ≥ 0",
            ));
        }
        for j in 0..m {
            let (lb, lr) = (p.lipschitz_base[j], p.lipschitz_rate[j]);
            let (cb, cr) = (p.convexity_base[j], p.convexity_rate[j]);
            // μ(λ) > 0 for every λ ≥ 0 needs μ₀ > 0 (λ can be tiny), and μ ≤ L at both ends.
            if cb <= R::ZERO || cb > lb || cr > lr {
                return Err(SetupError::Value(
                    "each model needs 0 < convexity_base ≤ lipschitz_base and convexity_rate ≤ lipschitz_rate",
                ));
            }
        }
        if !p.scaling.iter().all(|d| d.is_finite() && *d > R::ZERO) {
            return Err(SetupError::Value("scaling entries must be finite and > 0"));
        }
        if p.u_min.iter().zip(p.u_max).any(|(lo, hi)| lo > hi)
            || p.lower.iter().zip(p.upper).any(|(lo, hi)| lo > hi)
        {
            return Err(SetupError::Value("input bounds must satisfy min ≤ max"));
        }
        if p.reference_min
            .iter()
            .zip(p.reference_max)
            .any(|(lo, hi)| lo.partial_cmp(hi).is_none_or(|o| o.is_gt()))
        {
            return Err(SetupError::Value(
                "reference_min must not exceed reference_max",
            ));
        }
        Ok(Self { p, rate_max: &[] })
    }

    /// Adds hard input-rate bounds |u(k+i) − u(k+i−1)| ≤ δ over the control horizon, u(k−1)
    /// included (method §2.4.3): every local QP is then solved with the dual active-set method
    /// ([`crate::qp::dual`]) on the box and rate rows, its Hessian factorised online (see
    /// [`FuzzyMpc`]). Empty `rate_max` leaves the box-only FGM path.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] unless `rate_max` has NU entries (or none),
    /// [`SetupError::Value`] for an entry that is NaN or ≤ 0 (+∞ = no bound on that input).
    pub fn with_input_rate_max(mut self, rate_max: &'a [R]) -> Result<Self, SetupError> {
        if !(rate_max.is_empty() || rate_max.len() == self.p.nu) {
            return Err(SetupError::Dimension(
                "input_rate_max must have NU entries or none",
            ));
        }
        if !rate_max.iter().all(|d| *d > R::ZERO) {
            return Err(SetupError::Value(
                "input_rate_max entries must be > 0 (or +∞)",
            ));
        }
        self.rate_max = rate_max;
        Ok(self)
    }

    /// The hard input-rate bounds δ (NU), empty without them.
    pub fn input_rate_max(&self) -> &'a [R] {
        self.rate_max
    }

    /// Hard rows of each local QP with rate bounds: the n box rows and the (NC−1)·NU rate rows
    /// (0 without rate bounds).
    pub fn hard_rows(&self) -> usize {
        if self.rate_max.is_empty() {
            0
        } else {
            self.n() + (self.p.nc - 1) * self.p.nu
        }
    }

    /// Floats the workspace needs: [`fuzzy_workspace_len`], or [`fuzzy_rate_workspace_len`]
    /// with rate bounds.
    pub fn workspace_len(&self) -> usize {
        let p = &self.p;
        if self.rate_max.is_empty() {
            fuzzy_workspace_len(p.nx, p.nu, p.ny, self.n())
        } else {
            fuzzy_rate_workspace_len(p.nx, p.nu, p.ny, self.n())
        }
    }

    /// The parts (checked).
    pub fn parts(&self) -> &FuzzyParts<'a, R> {
        &self.p
    }
    /// Number of local models m.
    pub fn models(&self) -> usize {
        self.p.models
    }
    /// Decision variables per model n = NC · NU.
    pub fn n(&self) -> usize {
        self.p.nc * self.p.nu
    }

    /// Validities `ωʲ(φ)` for a finite scheduling value `phi` into `out` (m entries).
    pub fn validities(&self, phi: R, out: &mut [R]) {
        validities(
            phi,
            self.p.membership_left,
            self.p.membership_peak,
            self.p.membership_right,
            out,
        );
    }
}

/// Floats a [`FuzzyState`] needs: `NU + NX + m + m·n`.
pub const fn fuzzy_state_len(nx: usize, nu: usize, models: usize, n: usize) -> usize {
    nu + nx + models + models * n
}

/// Floats a [`FuzzyWorkspace`] needs: `n² + 3n + n·NU + NX + NY` (one model is solved at a
/// time, so the workspace does not grow with m).
pub const fn fuzzy_workspace_len(nx: usize, nu: usize, ny: usize, n: usize) -> usize {
    3 * n + n * n + n * nu + ny + nx
}

/// Floats a [`FuzzyWorkspace`] needs with hard input-rate bounds: [`fuzzy_workspace_len`] (its
/// `H(λ)` becomes the factor R in place) plus, for the one local QP solved at a time with
/// m = 2n − NU hard rows, the rows M = A R⁻¹ (m·n), the infinite output limits of "no soft
/// rows" (2·NY), the blended plan (n), one first move (NU), a copy of the hard rows' bounds
/// (2m), [`MpcWork::floats_len`]`(n, m, NY)` = n² + 7n + 2m + NY and the dual solver's
/// working set and row states, m + n indices held as floats. The pH MPC (n = 10, m = 19):
/// 144 + 190 + 2 + 10 + 1 + 38 + 209 + 29 = 623 floats (2 492 bytes in f32).
pub const fn fuzzy_rate_workspace_len(nx: usize, nu: usize, ny: usize, n: usize) -> usize {
    let m = 2 * n - nu;
    fuzzy_workspace_len(nx, nu, ny, n)
        + m * n
        + 2 * ny
        + n
        + nu
        + 2 * m
        + MpcWork::<f64, f64>::floats_len(n, m, ny)
        + MpcWork::<f64, f64>::indices_len(n, m)
}

/// Mutable state: previous input, previous plant state, last validities, and every model's last
/// solution (warm start), generic over its storage.
///
/// # Memory
/// [`fuzzy_state_len`]`(NX, NU, m, n) = NU + NX + m + m·n` floats (70 for the six-model pH
/// MPC with Nc = 10) plus a flag and a 64-bit mask.
pub struct FuzzyState<R, B> {
    buffer: B,
    scalar: PhantomData<R>,
    nx: usize,
    nu: usize,
    m: usize,
    n: usize,
    started: bool,
    solution_valid: u64,
}

impl<R, B> FuzzyState<R, B> {
    /// Forgets the previous state and warm starts (the next step uses Δx = 0); keeps the
    /// previous input.
    pub fn restart(&mut self) {
        self.started = false;
        self.solution_valid = 0;
    }
}

impl<R: Real, B: AsRef<[R]> + AsMut<[R]>> FuzzyState<R, B> {
    /// Takes `buffer` (at least [`fuzzy_state_len`] floats); the previous input is `u_initial`
    /// clamped into the bounds.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] for a short buffer or wrong `u_initial` length,
    /// [`SetupError::Value`] for a non-finite `u_initial`.
    pub fn new(
        data: &FuzzyData<'_, R>,
        mut buffer: B,
        u_initial: &[R],
    ) -> Result<Self, SetupError> {
        let p = &data.p;
        let (m, n) = (p.models, data.n());
        if buffer.as_ref().len() < fuzzy_state_len(p.nx, p.nu, m, n) {
            return Err(SetupError::Dimension("fuzzy state buffer too short"));
        }
        check_len(u_initial, p.nu, "u_initial must have NU entries")?;
        check_finite(u_initial, "u_initial has a non-finite entry")?;
        let b = buffer.as_mut();
        for i in 0..p.nu {
            b[i] = u_initial[i].clamp_to(p.u_min[i], p.u_max[i]);
        }
        for w in &mut b[p.nu + p.nx..p.nu + p.nx + m] {
            *w = R::ZERO;
        }
        Ok(Self {
            buffer,
            scalar: PhantomData,
            nx: p.nx,
            nu: p.nu,
            m,
            n,
            started: false,
            solution_valid: 0,
        })
    }

    /// The input applied last.
    pub fn input(&self) -> &[R] {
        &self.buffer.as_ref()[..self.nu]
    }

    /// The validities `ωʲ` of the last solved step (zeros before the first).
    pub fn validities(&self) -> &[R] {
        &self.buffer.as_ref()[self.nu + self.nx..self.nu + self.nx + self.m]
    }

    /// Model j's last solution in its scaled absolute moves.
    pub fn solution(&self, j: usize) -> &[R] {
        let start = self.nu + self.nx + self.m + j * self.n;
        &self.buffer.as_ref()[start..start + self.n]
    }

    /// Continues from the previous plant state `x_prev` (NX finite entries; otherwise a
    /// restart): the next step differences against it (Δx = x − x_prev), every local solve
    /// cold. See `ControllerState::resume` (a controller replacing another between steps).
    pub fn resume(&mut self, x_prev: &[R]) {
        self.restart();
        if x_prev.len() == self.nx && all_finite(x_prev) {
            let (nu, nx) = (self.nu, self.nx);
            self.buffer.as_mut()[nu..nu + nx].copy_from_slice(x_prev);
            self.started = true;
        }
    }

    /// Replaces the previous input (e.g. after a hold decided outside the controller), clamped
    /// into the bounds; ignored unless it has NU finite entries.
    pub fn set_input(&mut self, data: &FuzzyData<'_, R>, u: &[R]) {
        let p = &data.p;
        if u.len() == self.nu && all_finite(u) {
            let b = self.buffer.as_mut();
            for i in 0..self.nu {
                b[i] = u[i].clamp_to(p.u_min[i], p.u_max[i]);
            }
        }
    }
}

/// Scratch vectors of one step (see [`fuzzy_workspace_len`]).
///
/// # Memory
/// [`fuzzy_workspace_len`]`(NX, NU, NY, n) = n² + 3n + n·NU + NX + NY` floats (144 for the pH
/// MPC with Nc = 10): the linear term, the FGM's two vectors, one model's `H(λ)` and `P(λ)`,
/// the error and Δx.
pub struct FuzzyWorkspace<R, B> {
    buffer: B,
    scalar: PhantomData<R>,
}

impl<R: Real, B: AsRef<[R]> + AsMut<[R]>> FuzzyWorkspace<R, B> {
    /// Takes `buffer` (at least [`fuzzy_workspace_len`] floats).
    ///
    /// # Errors
    /// [`SetupError::Dimension`] for a short buffer.
    pub fn new(data: &FuzzyData<'_, R>, buffer: B) -> Result<Self, SetupError> {
        if buffer.as_ref().len() < data.workspace_len() {
            return Err(SetupError::Dimension("fuzzy workspace buffer too short"));
        }
        Ok(Self {
            buffer,
            scalar: PhantomData,
        })
    }
}

/// The fuzzy multi-model MPC (method §3.3) as a [`ControlLaw`]: its tuning is the solver
/// [`Settings`] shared by all local models, its data a [`FuzzyData`], its state a
/// [`FuzzyState`] and its workspace a [`FuzzyWorkspace`].
///
/// `settings.polish_rounds` is ignored: the exact active-set finish needs the Hessian's inverse
/// computed offline, and `λʲ(ωʲ)` makes every local Hessian depend on the measurement.
///
/// Its [`Report`]: `Converged` if every solved model met the early-exit tolerance,
/// `MaxIterations` otherwise, the hold statuses as for the linear MPC; `iterations` summed over
/// the solved models, `models_solved` those with `ωʲ > 0`.
///
/// **With input-rate bounds** ([`FuzzyData::with_input_rate_max`], method §2.4.3) each valid
/// model's QP in absolute moves carries the box and rate rows and is solved by the dual
/// active-set method ([`MpcConstraints::solve`], options `constrained`, cold start): `H(λ)` is
/// factorised in the workspace (H = RᵀR, n³/6) and the rows M = A R⁻¹ formed from R (n³/6 +
/// (m − n)·n), since λ changes them every sample. Each model's first move is clamped into the
/// first move's hard interval, so is their convex blend, and the applied input is clamped into
/// it once more: |u(k) − u(k−1)| ≤ δ holds exactly. Then `Converged` means every local QP
/// converged, `iterations` sums their active-set iterations, and [`Report::constraints`]
/// carries the worst local status, that sum, the ω-weighted local costs and the largest hard
/// violation of the blended plan Σ ωʲ Uʲ (first move as applied). Without rate bounds
/// `constraints` is `None` and the step is the FGM path above.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FuzzyMpc<R> {
    /// FGM budget, tolerance and warm start of every local solve.
    pub settings: Settings<R>,
    /// Iteration cap and tolerance of every local dual active-set solve when the data has
    /// input-rate bounds (always cold-started: each local Hessian changes every sample).
    pub constrained: QpSettings<R>,
}

impl<R: Real> FuzzyMpc<R> {
    /// The law with `settings` (and the default [`QpSettings`] for rate-limited data).
    pub fn new(settings: Settings<R>) -> Self {
        Self {
            settings,
            constrained: QpSettings::default(),
        }
    }

    /// This law with `constrained` as the options of the local constrained solves (data with
    /// input-rate bounds only; always cold-started, whatever its `warm_start` says).
    pub fn with_constrained(mut self, constrained: QpSettings<R>) -> Self {
        self.constrained = constrained;
        self
    }

    /// One step with hard input-rate bounds (measurement and reference already checked): each
    /// valid model's QP in U with the box and rate rows, `H(λ)` factorised online, solved by
    /// [`MpcConstraints::solve`] (right-hand sides and relaxation rule, [`crate::qp::dual`],
    /// exact clamp of the first move); then the blend of the first moves, clamped again into
    /// the first move's hard interval. Not inlined: the box-only step keeps its own frame.
    #[inline(never)]
    fn step_rate_limited<'d, S: Buffer<R>, W: Buffer<R>>(
        &self,
        data: &FuzzyData<'d, R>,
        state: &mut FuzzyState<R, S>,
        work: &mut FuzzyWorkspace<R, W>,
        x: &[R],
        y: &[R],
        reference: &[R],
    ) -> Report<R> {
        let p = &data.p;
        let (m, n, nx, nu, ny) = (p.models, data.n(), p.nx, p.nu, p.ny);
        let rows_count = data.hard_rows();
        let started = state.started;
        let mut valid = state.solution_valid;
        let (u_prev, rest) = state.buffer.as_mut().split_at_mut(nu);
        let (x_prev, rest) = rest.split_at_mut(nx);
        let (weights, solutions) = rest.split_at_mut(m);
        let (f, rest) = work.buffer.as_mut().split_at_mut(n);
        // The FGM's two vectors are not used on this path.
        let (_, rest) = rest.split_at_mut(2 * n);
        let (factor, rest) = rest.split_at_mut(n * n);
        let (input_gain, rest) = rest.split_at_mut(n * nu);
        let (error, rest) = rest.split_at_mut(ny);
        let (dx, rest) = rest.split_at_mut(nx);
        let (rows, rest) = rest.split_at_mut(rows_count * n);
        let (no_limits, rest) = rest.split_at_mut(2 * ny);
        let (plan, rest) = rest.split_at_mut(n);
        let (first_move, rest) = rest.split_at_mut(nu);
        let (bounds, rest) = rest.split_at_mut(2 * rows_count);
        let (qp_floats, rest) = rest.split_at_mut(MpcWork::<R, R>::floats_len(n, rows_count, ny));
        // The working set and row states as floats (qp::dual::Slot): one kind of storage.
        let qp_indices = &mut rest[..MpcWork::<R, R>::indices_len(n, rows_count)];
        if !started {
            x_prev.copy_from_slice(x);
        }
        for i in 0..nx {
            dx[i] = x[i] - x_prev[i];
        }
        for i in 0..ny {
            error[i] = reference[i] - y[i];
        }
        // No output limits: y_c = y, all limits infinite (and no soft rows).
        let (no_min, no_max) = no_limits.split_at_mut(ny);
        no_min.fill(R::from_f64(f64::NEG_INFINITY));
        no_max.fill(R::from_f64(f64::INFINITY));
        let (o, alpha) = (p.schedule_output, p.schedule_reference_weight);
        data.validities((R::ONE - alpha) * y[o] + alpha * reference[o], weights);
        let settings = QpSettings {
            warm_start: false,
            ..self.constrained
        };
        let mut blended = [R::ZERO; fgm::POLISH_MAX_VARIABLES];
        // The hard rows' right-hand sides of the first solve (the same for every model).
        let mut have_bounds = false;
        plan.fill(R::ZERO);
        let mut report = Report::held(Status::Converged);
        let mut summary = BlendSummary::<R>::new();
        for j in 0..m {
            let omega = weights[j];
            if omega <= R::ZERO {
                valid &= !(1u64 << j);
                continue;
            }
            let lambda = omega * p.rate_weight[j];
            let block = |s: &'d [R], size: usize| &s[j * size..(j + 1) * size];
            let (h0, hm) = (block(p.hessian_base, n * n), block(p.hessian_rate, n * n));
            for i in 0..n * n {
                factor[i] = h0[i] + lambda * hm[i];
            }
            let (pb, pr) = (
                block(p.input_gain_base, n * nu),
                block(p.input_gain_rate, n * nu),
            );
            for i in 0..n * nu {
                input_gain[i] = pb[i] + lambda * pr[i];
            }
            let gains = LinearGains {
                state: block(p.state_gain, n * nx),
                error: block(p.error_gain, n * ny),
                input: &input_gain[..n * nu],
            };
            assemble_linear_term(&gains, n, &dx[..nx], &error[..ny], &u_prev[..nu], f);
            let d = block(p.scaling, n);
            let z = &mut solutions[j * n..(j + 1) * n];
            // H(λ) = RᵀR and M = A R⁻¹ of this sample (A: the box and rate rows in z).
            let formed = cholesky_upper(factor, n) && dual_rows(factor, d, nu, rows);
            let constraints = if formed {
                MpcConstraints::new(MpcConstraintParts {
                    nx,
                    nu,
                    ny,
                    nc: p.nc,
                    qp: DualQpParts {
                        n,
                        factor,
                        rows,
                        hard_rows: rows_count,
                        penalty: &[],
                        blocks: &[],
                    },
                    scaling: d,
                    u_min: p.u_min,
                    u_max: p.u_max,
                    rate_max: data.rate_max,
                    output_map: &[],
                    output_min: no_min,
                    output_max: no_max,
                    output_index: &[],
                    output_state_gain: &[],
                    output_input_gain: &[],
                    output_pattern: &[],
                    output_terms: &[],
                })
                .ok()
            } else {
                None
            };
            let meas = MpcMeasurement { dx, x, y, u_prev };
            if let Some(c) = constraints {
                let mut qp_work = MpcWork::new(&c, qp_floats, qp_indices);
                let r = c.solve(f, &meas, z, first_move, &mut qp_work, &settings);
                summary.add(omega, &r);
                if !have_bounds && r.qp.status != QpStatus::InvalidInput {
                    let (lo, hi) = qp_work.bounds(&c);
                    if lo.len() == rows_count {
                        bounds[..rows_count].copy_from_slice(lo);
                        bounds[rows_count..].copy_from_slice(hi);
                        have_bounds = true;
                    }
                }
            } else {
                // Unreachable with checked data (H(λ) ≻ 0 and finite): the model proposes
                // "hold", u(k−1) over the horizon, inside every move's hard interval.
                cold_start_moves(&u_prev[..nu], d, nu, z);
                first_move.copy_from_slice(&u_prev[..nu]);
                summary.failed();
            }
            report.models_solved += 1;
            valid |= 1u64 << j;
            for i in 0..n {
                // The first move as applied (exactly inside its hard interval), the rest U = D z.
                let u = if i < nu { first_move[i] } else { d[i] * z[i] };
                plan[i] += omega * u;
            }
            for i in 0..nu {
                blended[i] += omega * (first_move[i] - u_prev[i]);
            }
        }
        for i in 0..nu {
            // Σ ωʲ Uʲ₀ is a convex combination of points of the first move's hard interval (its
            // box row, merged with the rate bound); the clamp makes the applied input satisfy
            // the hard bounds exactly after rounding. Without any solve: hold u(k−1).
            let (lo, hi) = if have_bounds {
                (bounds[i], bounds[rows_count + i])
            } else {
                (u_prev[i], u_prev[i])
            };
            let u = (u_prev[i] + blended[i]).clamp_to(lo, hi);
            plan[i] = u;
            first_move[i] = u;
        }
        if have_bounds {
            let (lo, hi) = bounds.split_at(rows_count);
            summary.hard_violation = hard_violation(plan, lo, hi, nu);
        }
        report.constraints = Some(summary.report());
        u_prev.copy_from_slice(&first_move[..nu]);
        report.status = summary.status();
        report.iterations = summary.iterations;
        x_prev.copy_from_slice(x);
        state.started = true;
        state.solution_valid = valid;
        report
    }
}

impl<R: Real> ControlLaw for FuzzyMpc<R> {
    type Real = R;
    type Data<'d> = FuzzyData<'d, R>;
    type State<B> = FuzzyState<R, B>;
    type Workspace<B> = FuzzyWorkspace<R, B>;

    fn dims(data: &FuzzyData<'_, R>) -> Dims {
        let p = &data.p;
        Dims {
            nx: p.nx,
            nu: p.nu,
            ny: p.ny,
            models: p.models,
        }
    }

    fn input_bounds<'d>(data: &Self::Data<'d>) -> (&'d [R], &'d [R]) {
        (data.p.u_min, data.p.u_max)
    }

    fn reference_bounds<'d>(data: &Self::Data<'d>) -> (&'d [R], &'d [R]) {
        (data.p.reference_min, data.p.reference_max)
    }

    fn state_len(data: &FuzzyData<'_, R>) -> usize {
        let p = &data.p;
        fuzzy_state_len(p.nx, p.nu, p.models, data.n())
    }

    fn workspace_len(data: &FuzzyData<'_, R>) -> usize {
        data.workspace_len()
    }

    fn new_state<B: Buffer<R>>(
        data: &FuzzyData<'_, R>,
        buffer: B,
        u_initial: &[R],
    ) -> Result<FuzzyState<R, B>, SetupError> {
        FuzzyState::new(data, buffer, u_initial)
    }

    fn new_workspace<B: Buffer<R>>(
        data: &FuzzyData<'_, R>,
        buffer: B,
    ) -> Result<FuzzyWorkspace<R, B>, SetupError> {
        FuzzyWorkspace::new(data, buffer)
    }

    /// One control step (see [`ControlLaw::step`]); afterwards the state's
    /// [`FuzzyState::validities`] are the `ωʲ` used.
    ///
    /// Non-finite data is rejected before the memberships and the solver see it.
    fn step<'d, S: Buffer<R>, W: Buffer<R>>(
        &self,
        data: &FuzzyData<'d, R>,
        state: &mut FuzzyState<R, S>,
        work: &mut FuzzyWorkspace<R, W>,
        x: &[R],
        y: &[R],
        reference: &[R],
    ) -> Report<R> {
        let p = &data.p;
        if x.len() != p.nx || y.len() != p.ny {
            state.restart();
            return Report::held(Status::InvalidState);
        }
        if reference.len() != p.ny {
            state.restart();
            return Report::held(Status::InvalidReference);
        }
        if !(all_finite(x) && all_finite(y) && all_finite(reference)) {
            state.restart();
            return Report::held(Status::NonFiniteInput);
        }
        let in_envelope = reference
            .iter()
            .zip(p.reference_min.iter().zip(p.reference_max))
            .all(|(r, (lo, hi))| r >= lo && r <= hi);
        if !in_envelope {
            return Report::held(Status::InvalidReference);
        }
        if !data.rate_max.is_empty() {
            return self.step_rate_limited(data, state, work, x, y, reference);
        }
        let (m, n, nx, nu, ny) = (p.models, data.n(), p.nx, p.nu, p.ny);
        let started = state.started;
        let mut valid = state.solution_valid;
        let (u_prev, rest) = state.buffer.as_mut().split_at_mut(nu);
        let (x_prev, rest) = rest.split_at_mut(nx);
        let (weights, solutions) = rest.split_at_mut(m);
        let (f, rest) = work.buffer.as_mut().split_at_mut(n);
        let (w, rest) = rest.split_at_mut(n);
        let (gradient, rest) = rest.split_at_mut(n);
        let (hessian, rest) = rest.split_at_mut(n * n);
        let (input_gain, rest) = rest.split_at_mut(n * nu);
        let (error, rest) = rest.split_at_mut(ny);
        let dx = &mut rest[..nx];
        if !started {
            x_prev.copy_from_slice(x);
        }
        for i in 0..nx {
            dx[i] = x[i] - x_prev[i];
        }
        for i in 0..ny {
            error[i] = reference[i] - y[i];
        }
        let (o, alpha) = (p.schedule_output, p.schedule_reference_weight);
        data.validities((R::ONE - alpha) * y[o] + alpha * reference[o], weights);
        // The blended move Δu (eq 38); NU ≤ n ≤ 64 is checked at construction.
        let mut blended = [R::ZERO; fgm::POLISH_MAX_VARIABLES];
        // Converged until a local solve runs out of iterations.
        let mut report = Report::held(Status::Converged);
        for j in 0..m {
            let omega = weights[j];
            if omega <= R::ZERO {
                valid &= !(1u64 << j);
                continue;
            }
            let lambda = omega * p.rate_weight[j];
            let block = |s: &'d [R], size: usize| &s[j * size..(j + 1) * size];
            let (h0, hm) = (block(p.hessian_base, n * n), block(p.hessian_rate, n * n));
            for i in 0..n * n {
                hessian[i] = h0[i] + lambda * hm[i];
            }
            let lipschitz = p.lipschitz_base[j] + lambda * p.lipschitz_rate[j];
            let convexity = p.convexity_base[j] + lambda * p.convexity_rate[j];
            // Rounding 1/Lh must not lengthen the step past 1/Lh.
            let inv_lipschitz = R::ONE / lipschitz * (R::ONE - R::from_f64(4.0) * R::EPSILON);
            let (sl, sc) = (lipschitz.sqrt(), convexity.sqrt());
            let momentum = (sl - sc) / (sl + sc);
            let Ok(qp) = BoxQp::new(n, hessian, inv_lipschitz, momentum) else {
                // Unreachable with checked data; the model then proposes "hold" (Δuʲ = 0).
                valid &= !(1u64 << j);
                report.status = Status::MaxIterations;
                continue;
            };
            let (pb, pr) = (
                block(p.input_gain_base, n * nu),
                block(p.input_gain_rate, n * nu),
            );
            for i in 0..n * nu {
                input_gain[i] = pb[i] + lambda * pr[i];
            }
            let gains = LinearGains {
                state: block(p.state_gain, n * nx),
                error: block(p.error_gain, n * ny),
                input: &input_gain[..n * nu],
            };
            assemble_linear_term(&gains, n, &dx[..nx], &error[..ny], &u_prev[..nu], f);
            let d = block(p.scaling, n);
            let z = &mut solutions[j * n..(j + 1) * n];
            if self.settings.warm_start && valid & (1u64 << j) != 0 {
                shift_moves(d, nu, z);
            } else {
                cold_start_moves(&u_prev[..nu], d, nu, z);
            }
            let (lower, upper) = (block(p.lower, n), block(p.upper, n));
            let stats = fgm::solve(
                &qp,
                f,
                lower,
                upper,
                z,
                &mut FgmWork {
                    w: &mut *w,
                    gradient: &mut *gradient,
                },
                &self.settings.fgm,
            );
            let converged = stats.converged;
            if !converged {
                report.status = Status::MaxIterations;
            }
            report.iterations += stats.iterations;
            report.models_solved += 1;
            valid |= 1u64 << j;
            for i in 0..nu {
                // Δuʲ of eq 38: the model's first move minus u(k−1).
                blended[i] += omega * (d[i] * z[i] - u_prev[i]);
            }
        }
        for i in 0..nu {
            // Σ ωʲ Uʲ₀ is a convex combination of points in the box; the clamp only guards
            // against rounding.
            u_prev[i] = (u_prev[i] + blended[i]).clamp_to(p.u_min[i], p.u_max[i]);
        }
        x_prev.copy_from_slice(x);
        state.started = true;
        state.solution_valid = valid;
        report
    }

    fn restart<S>(&self, state: &mut FuzzyState<R, S>) {
        state.restart();
    }

    fn set_input<S: Buffer<R>>(
        &self,
        data: &FuzzyData<'_, R>,
        state: &mut FuzzyState<R, S>,
        u: &[R],
    ) {
        state.set_input(data, u);
    }

    fn input<'s, S: Buffer<R>>(&self, state: &'s FuzzyState<R, S>) -> &'s [R] {
        state.input()
    }

    fn model_weights<'s, S: Buffer<R>>(&self, state: &'s FuzzyState<R, S>) -> &'s [R] {
        state.validities()
    }
}

/// In place: the upper Cholesky factor R (H = RᵀR) of the symmetric n × n matrix in `a`
/// (row-major), written over the upper triangle; the lower triangle keeps H (the dual solver
/// reads only the upper one). `false` if a pivot is not positive and finite. n³/6 multiply-adds.
fn cholesky_upper<R: Real>(a: &mut [R], n: usize) -> bool {
    for i in 0..n {
        let mut pivot = a[i * n + i];
        for k in 0..i {
            pivot -= a[k * n + i] * a[k * n + i];
        }
        if !(pivot > R::ZERO && pivot.is_finite()) {
            return false;
        }
        let diagonal = pivot.sqrt();
        a[i * n + i] = diagonal;
        for j in i + 1..n {
            let mut acc = a[i * n + j];
            for k in 0..i {
                acc -= a[k * n + i] * a[k * n + j];
            }
            a[i * n + j] = acc / diagonal;
        }
    }
    true
}

/// The hard rows in the dual metric, M = A R⁻¹ (m × n into `rows`), for the box rows
/// a_i = D_i e_iᵀ (i < n) and the rate rows a_{n+q} = a_{q+NU} − a_q: each box row by one
/// forward substitution with Rᵀ (zero before column i), each rate row as the difference of two
/// box rows. `false` if an entry is not finite. n³/6 + (m − n)·n operations.
fn dual_rows<R: Real>(r: &[R], d: &[R], nu: usize, rows: &mut [R]) -> bool {
    let n = d.len();
    let m = rows.len() / n;
    for i in 0..n {
        let row = &mut rows[i * n..(i + 1) * n];
        for v in row[..i].iter_mut() {
            *v = R::ZERO;
        }
        row[i] = d[i] / r[i * n + i];
        for k in i + 1..n {
            let mut acc = R::ZERO;
            for l in i..k {
                acc += r[l * n + k] * row[l];
            }
            row[k] = -acc / r[k * n + k];
        }
    }
    for q in 0..m - n {
        let (box_rows, rate_rows) = rows.split_at_mut(n * n);
        let (upper, lower) = (
            &box_rows[(q + nu) * n..(q + nu + 1) * n],
            &box_rows[q * n..(q + 1) * n],
        );
        for k in 0..n {
            rate_rows[q * n + k] = upper[k] - lower[k];
        }
    }
    all_finite(rows)
}

/// Largest violation of the hard rows by a plan U in physical units (n): the box rows (the
/// first move's merged with its rate bound) and the rate rows U_i − U_{i−NU}, against their
/// right-hand sides `lo`, `hi` (m each).
fn hard_violation<R: Real>(plan: &[R], lo: &[R], hi: &[R], nu: usize) -> R {
    let n = plan.len();
    let mut worst = R::ZERO;
    for r in 0..lo.len() {
        let activity = if r < n {
            plan[r]
        } else {
            let i = r - n + nu;
            plan[i] - plan[i - nu]
        };
        let v = if activity > hi[r] {
            activity - hi[r]
        } else if activity < lo[r] {
            lo[r] - activity
        } else {
            R::ZERO
        };
        if v > worst {
            worst = v;
        }
    }
    worst
}

/// What the local constrained solves of one step add up to ([`Report::constraints`] of the
/// fuzzy MPC).
struct BlendSummary<R> {
    status: QpStatus,
    iterations: u32,
    cost: R,
    objective: R,
    hard_violation: R,
    active: u16,
    relaxed_moves: u32,
    failed: bool,
}

impl<R: Real> BlendSummary<R> {
    fn new() -> Self {
        Self {
            status: QpStatus::Converged,
            iterations: 0,
            cost: R::ZERO,
            objective: R::ZERO,
            hard_violation: R::ZERO,
            active: 0,
            relaxed_moves: 0,
            failed: false,
        }
    }

    /// One local solve at validity `omega`.
    fn add(&mut self, omega: R, r: &MpcReport<R>) {
        let q = &r.qp;
        self.iterations = self.iterations.saturating_add(q.iterations);
        // The worst status: InvalidInput > Infeasible > IterationLimit > Converged.
        let rank = |s: QpStatus| match s {
            QpStatus::Converged => 0,
            QpStatus::IterationLimit => 1,
            QpStatus::Infeasible => 2,
            QpStatus::InvalidInput => 3,
        };
        if rank(q.status) > rank(self.status) {
            self.status = q.status;
        }
        self.cost += omega * q.cost;
        self.objective += omega * q.objective;
        self.active = self.active.max(q.active);
        self.relaxed_moves = self.relaxed_moves.max(r.relaxed_moves);
    }

    /// A model that could not be set up (it held u(k−1)).
    fn failed(&mut self) {
        self.failed = true;
    }

    /// The step's status: `Converged` when every solved model's QP converged.
    fn status(&self) -> Status {
        if self.failed || self.status != QpStatus::Converged {
            Status::MaxIterations
        } else {
            Status::Converged
        }
    }

    fn report(&self) -> MpcReport<R> {
        MpcReport {
            qp: QpReport {
                status: if self.failed && self.status == QpStatus::Converged {
                    QpStatus::InvalidInput
                } else {
                    self.status
                },
                iterations: self.iterations,
                cost: self.cost,
                objective: self.objective,
                penalty: R::ZERO,
                hard_violation: self.hard_violation,
                soft_violation: R::ZERO,
                active: self.active,
                saturated: 0,
            },
            relaxed_moves: self.relaxed_moves,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_of_unity_with_shoulders() {
        let left = [1.0, 1.0, 2.0];
        let peak = [1.0, 2.0, 4.0];
        let right = [2.0, 4.0, 4.0];
        check_memberships(&left, &peak, &right).unwrap();
        let mut w = [0.0; 3];
        for &(phi, expect) in &[
            (0.0, [1.0, 0.0, 0.0]),
            (1.5, [0.5, 0.5, 0.0]),
            (3.0, [0.0, 0.5, 0.5]),
            (9.0, [0.0, 0.0, 1.0]),
        ] {
            validities(phi, &left, &peak, &right, &mut w);
            assert_eq!(w, expect, "phi = {phi}");
        }
    }

    #[test]
    fn rate_bounds_are_checked_and_factors_formed() {
        // H = [[4, 2], [2, 3]]: R = [[2, 1], [0, √2]] (upper), RᵀR = H.
        let mut h = [4.0, 2.0, 2.0, 3.0];
        assert!(cholesky_upper(&mut h, 2));
        let r = [h[0], h[1], 0.0, h[3]];
        assert_eq!((r[0], r[1]), (2.0, 1.0));
        assert!((r[3] - 2f64.sqrt()).abs() < 1e-15);
        // Box rows D e_iᵀ and one rate row (NU = 1, NC = 2): M = A R⁻¹, so M R = A.
        let d = [0.5, 2.0];
        let mut m = [0.0; 6];
        assert!(dual_rows(&h, &d, 1, &mut m));
        let a = [[0.5, 0.0], [0.0, 2.0], [-0.5, 2.0]];
        for (row, want) in m.chunks(2).zip(a) {
            let back = [row[0] * r[0], row[0] * r[1] + row[1] * r[3]];
            assert!((back[0] - want[0]).abs() < 1e-15 && (back[1] - want[1]).abs() < 1e-15);
        }
        let mut not_pd = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_upper(&mut not_pd, 2));
        // Only the largest violation of the hard rows counts.
        let v = hard_violation(&[0.3, 0.6], &[0.0, 0.0, -0.2], &[0.5, 0.5, 0.2], 1);
        assert!((v - 0.1).abs() < 1e-15, "{v}");
    }

    #[test]
    fn bad_memberships_are_refused() {
        // Peaks out of order.
        assert!(check_memberships(&[1.0, 0.5], &[1.0, 0.8], &[2.0, 2.0]).is_err());
        // A gap between neighbours: at 2.5 no model would be valid.
        assert!(check_memberships(&[1.0, 2.5], &[1.0, 3.0], &[2.0, 3.0]).is_err());
        // A foot on the wrong side of its peak.
        assert!(check_memberships(&[1.0, 3.5], &[1.0, 3.0], &[2.0, 3.0]).is_err());
    }
}
