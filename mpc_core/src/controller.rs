//! The online linear MPC: measurement + reference → applied input `u(k) = u(k−1) + Δu(k)`,
//! as the [`ControlLaw`] [`LinearMpc`].
//!
//! The constant data ([`ControllerData`]) is immutable and can live in flash; the mutable part
//! is a small [`ControllerState`] (previous input, previous plant state, warm start) and a
//! [`Workspace`] of scratch vectors, both over the caller's storage so that no allocation is
//! needed ([`crate::law::Runner`] holds the three).
//!
//! The QP is solved in scaled absolute moves `z` with `U = D z`, `U = [u(k); …; u(k+Nc−1)]`
//! (method §2.4), so the input bounds are an exact box. Its linear term is assembled from three
//! precomputed gains (method §2.3: nothing that does not depend on the measurement is recomputed):
//!
//! ```text
//! f = F_Δx · Δx(k) + G · (yʳ − y(k)) + P · u(k−1)
//! ```

// Index loops mirror the matrix algebra (rows of row-major slices) and keep bounds checks
// hoistable; iterator chains over several slices read worse here.
#![allow(clippy::needless_range_loop)]

use crate::box_blocks::{self, BoxBlocks};
use crate::fgm::{self, BoxQp, FgmSettings, FgmWork, PolishOutcome, PolishWork, SetupError};
use crate::law::{Buffer, ControlLaw, Dims, Report};
use crate::qp::dual::{QpSettings, QpStatus};
use crate::qp::mpc::{MpcConstraints, MpcMeasurement, MpcWork};
use crate::real::{all_finite, Real};
use core::marker::PhantomData;

/// The controller's constant data: dimensions, the scaled condensed QP, its gains and bounds.
///
/// All matrices are row-major. `n = NC · NU` decision variables.
///
/// # Memory
/// Borrows `n² + n·(NX + NY + NU) + 3n + 2·NU + 2·NY` scalars.
#[derive(Clone, Copy, Debug)]
pub struct ControllerData<'a, R> {
    qp: BoxQp<'a, R>,
    nx: usize,
    nu: usize,
    ny: usize,
    state_gain: &'a [R],
    error_gain: &'a [R],
    input_gain: &'a [R],
    scaling: &'a [R],
    lower: &'a [R],
    upper: &'a [R],
    u_min: &'a [R],
    u_max: &'a [R],
    reference_min: &'a [R],
    reference_max: &'a [R],
    constraints: Option<MpcConstraints<'a, R>>,
    blocks: Option<BoxBlocks<'a, R>>,
}

/// The slices a [`ControllerData`] is built from (see the field docs for their shapes).
#[derive(Clone, Copy, Debug)]
pub struct ControllerParts<'a, R> {
    /// Plant states NX (the length of `Δx`).
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Outputs NY.
    pub ny: usize,
    /// Control horizon NC.
    pub nc: usize,
    /// Scaled Hessian `D H_U D`, n × n.
    pub hessian: &'a [R],
    /// `1/Lh` of the scaled Hessian.
    pub inv_lipschitz: R,
    /// Momentum `c` (eq. 15) of the scaled Hessian.
    pub momentum: R,
    /// `F_Δx`, n × NX.
    pub state_gain: &'a [R],
    /// `G`, n × NY (applied to `yʳ − y`).
    pub error_gain: &'a [R],
    /// `P`, n × NU (applied to `u(k−1)`).
    pub input_gain: &'a [R],
    /// Diagonal scaling `D`, n (`U = D z`).
    pub scaling: &'a [R],
    /// Input lower bounds, NU (physical units).
    pub u_min: &'a [R],
    /// Input upper bounds, NU.
    pub u_max: &'a [R],
    /// Scaled box lower bounds `u_min / D`, n.
    pub lower: &'a [R],
    /// Scaled box upper bounds `u_max / D`, n.
    pub upper: &'a [R],
    /// Lowest admissible reference, NY (the safe envelope).
    pub reference_min: &'a [R],
    /// Highest admissible reference, NY.
    pub reference_max: &'a [R],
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

impl<'a, R: Real> ControllerData<'a, R> {
    /// Checks and wraps the parts.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] naming the first slice whose length does not fit the
    /// dimensions, [`SetupError::Value`] for non-finite entries, a non-positive scaling, or
    /// bounds with `min > max`.
    pub fn new(p: ControllerParts<'a, R>) -> Result<Self, SetupError> {
        if p.nx == 0 || p.nu == 0 || p.ny == 0 || p.nc == 0 {
            return Err(SetupError::Dimension("NX, NU, NY and NC must all be ≥ 1"));
        }
        let n = p.nc * p.nu;
        let qp = BoxQp::new(n, p.hessian, p.inv_lipschitz, p.momentum)?;
        check_len(p.state_gain, n * p.nx, "state_gain must be n × NX")?;
        check_len(p.error_gain, n * p.ny, "error_gain must be n × NY")?;
        check_len(p.input_gain, n * p.nu, "input_gain must be n × NU")?;
        check_len(p.scaling, n, "scaling must have n entries")?;
        check_len(p.lower, n, "lower must have n entries")?;
        check_len(p.upper, n, "upper must have n entries")?;
        check_len(p.u_min, p.nu, "u_min must have NU entries")?;
        check_len(p.u_max, p.nu, "u_max must have NU entries")?;
        check_len(p.reference_min, p.ny, "reference_min must have NY entries")?;
        check_len(p.reference_max, p.ny, "reference_max must have NY entries")?;
        check_finite(p.state_gain, "state_gain has a non-finite entry")?;
        check_finite(p.error_gain, "error_gain has a non-finite entry")?;
        check_finite(p.input_gain, "input_gain has a non-finite entry")?;
        check_finite(p.u_min, "u_min has a non-finite entry")?;
        check_finite(p.u_max, "u_max has a non-finite entry")?;
        check_finite(p.lower, "lower has a non-finite entry")?;
        check_finite(p.upper, "upper has a non-finite entry")?;
        if !p.scaling.iter().all(|d| d.is_finite() && *d > R::ZERO) {
            return Err(SetupError::Value("scaling entries must be finite and > 0"));
        }
        if p.u_min.iter().zip(p.u_max).any(|(lo, hi)| lo > hi) {
            return Err(SetupError::Value("u_min must not exceed u_max"));
        }
        if p.lower.iter().zip(p.upper).any(|(lo, hi)| lo > hi) {
            return Err(SetupError::Value("lower must not exceed upper"));
        }
        // NaN envelopes are refused; ±∞ means "unbounded".
        if p.reference_min
            .iter()
            .zip(p.reference_max)
            .any(|(lo, hi)| lo.partial_cmp(hi).is_none_or(|o| o.is_gt()))
        {
            return Err(SetupError::Value(
                "reference_min must not exceed reference_max",
            ));
        }
        Ok(Self {
            qp,
            nx: p.nx,
            nu: p.nu,
            ny: p.ny,
            state_gain: p.state_gain,
            error_gain: p.error_gain,
            input_gain: p.input_gain,
            scaling: p.scaling,
            lower: p.lower,
            upper: p.upper,
            u_min: p.u_min,
            u_max: p.u_max,
            reference_min: p.reference_min,
            reference_max: p.reference_max,
            constraints: None,
            blocks: None,
        })
    }

    /// Adds the box QP's decoupled blocks (method §2.5.1, [`crate::box_blocks`]): the FGM and
    /// its finish then run block by block, each with its own step and momentum. The blocks
    /// must be this Hessian's exactly: every entry between two blocks zero, every entry inside
    /// one equal to the block's, the bounds those of the box in block order.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] for blocks of another n or whose scratch exceeds the finish's
    /// workspace (n² + 4n), [`SetupError::Value`] when they are not this QP's blocks.
    pub fn with_blocks(mut self, blocks: BoxBlocks<'a, R>) -> Result<Self, SetupError> {
        let n = self.n();
        if blocks.n() != n || blocks.scratch_len() > fgm::PolishWork::<R>::len(n) {
            return Err(SetupError::Dimension(
                "box blocks designed for another n, or wider than n − 1",
            ));
        }
        let h = self.qp.hessian();
        for (b, block) in blocks.blocks().enumerate() {
            let nb = block.qp.n();
            for (a, &i) in block.vars.iter().enumerate() {
                let i = usize::from(i);
                if blocks.parts().lower[block.offset + a] != self.lower[i]
                    || blocks.parts().upper[block.offset + a] != self.upper[i]
                {
                    return Err(SetupError::Value(
                        "box blocks: their bounds are not the box's",
                    ));
                }
                for (c, &j) in block.vars.iter().enumerate() {
                    if block.qp.hessian()[a * nb + c] != h[i * n + usize::from(j)] {
                        return Err(SetupError::Value(
                            "box blocks: a block's Hessian is not the Hessian's",
                        ));
                    }
                }
                // Entries towards every other block's variables must be exactly zero.
                for (other, o) in blocks.blocks().enumerate() {
                    if other == b {
                        continue;
                    }
                    if o.vars.iter().any(|&j| h[i * n + usize::from(j)] != R::ZERO) {
                        return Err(SetupError::Value(
                            "box blocks: a Hessian entry couples two blocks",
                        ));
                    }
                }
            }
        }
        self.blocks = Some(blocks);
        Ok(self)
    }

    /// The box QP's decoupled blocks, if given.
    pub fn blocks(&self) -> Option<&BoxBlocks<'a, R>> {
        self.blocks.as_ref()
    }

    /// Adds input-rate bounds and soft output limits (method §2.4.3): the step then solves the
    /// constrained QP with the dual active-set method ([`crate::qp`]) instead of the FGM, and
    /// needs the longer state and workspace of [`state_len_constrained`] and
    /// [`workspace_len_constrained`].
    ///
    /// # Errors
    /// [`SetupError::Dimension`] when the constraints were designed for other dimensions or
    /// the controller has more than [`MAX_INPUTS`] inputs, [`SetupError::Value`] when their
    /// scaling or input box is not this controller's.
    pub fn with_constraints(mut self, c: MpcConstraints<'a, R>) -> Result<Self, SetupError> {
        if (c.nx(), c.nu(), c.ny(), c.n()) != (self.nx, self.nu, self.ny, self.n()) {
            return Err(SetupError::Dimension(
                "constraints designed for other NX, NU, NY or n",
            ));
        }
        if self.nu > MAX_INPUTS {
            return Err(SetupError::Dimension(
                "constraints support at most MAX_INPUTS = 16 inputs",
            ));
        }
        if c.scaling() != self.scaling || c.input_box() != (self.u_min, self.u_max) {
            return Err(SetupError::Value(
                "constraints designed with another scaling or input box",
            ));
        }
        self.constraints = Some(c);
        Ok(self)
    }

    /// The constraints beyond the box, if any.
    pub fn constraints(&self) -> Option<&MpcConstraints<'a, R>> {
        self.constraints.as_ref()
    }

    /// Adds H⁻¹ of the scaled Hessian (n × n, computed offline), which enables the exact
    /// active-set finish (`Settings::polish_rounds`); without it the finish is skipped.
    ///
    /// # Errors
    /// [`SetupError`] for a wrong length or a non-finite entry.
    pub fn with_hessian_inverse(mut self, inverse: &'a [R]) -> Result<Self, SetupError> {
        self.qp = self.qp.with_inverse(inverse)?;
        Ok(self)
    }

    /// Plant states NX.
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Inputs NU.
    pub fn nu(&self) -> usize {
        self.nu
    }
    /// Outputs NY.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Decision variables n = NC · NU.
    pub fn n(&self) -> usize {
        self.qp.n()
    }
    /// Control horizon NC.
    pub fn nc(&self) -> usize {
        self.qp.n() / self.nu
    }
    /// The scaled box QP.
    pub fn qp(&self) -> &BoxQp<'a, R> {
        &self.qp
    }
    /// Diagonal scaling `D` (`U = D z`).
    pub fn scaling(&self) -> &'a [R] {
        self.scaling
    }
    /// Scaled lower bounds.
    pub fn lower(&self) -> &'a [R] {
        self.lower
    }
    /// Scaled upper bounds.
    pub fn upper(&self) -> &'a [R] {
        self.upper
    }
    /// Input lower bounds.
    pub fn u_min(&self) -> &'a [R] {
        self.u_min
    }
    /// Input upper bounds.
    pub fn u_max(&self) -> &'a [R] {
        self.u_max
    }

    /// Assembles the QP's linear term `f = F_Δx Δx + G (yʳ − y) + P u(k−1)` into `f`.
    pub fn linear_term(&self, dx: &[R], error: &[R], u_prev: &[R], f: &mut [R]) {
        let gains = LinearGains {
            state: self.state_gain,
            error: self.error_gain,
            input: self.input_gain,
        };
        assemble_linear_term(&gains, self.n(), dx, error, u_prev, f);
    }

    /// Writes the cold start `U = [u(k−1); …; u(k−1)]` (ΔU = 0) in scaled variables.
    pub fn cold_start(&self, u_prev: &[R], z: &mut [R]) {
        cold_start_moves(u_prev, self.scaling, self.nu, z);
    }

    /// Shifts the previous solution by one move and repeats the last (method §2.5 warm start).
    pub fn shift_warm_start(&self, z: &mut [R]) {
        shift_moves(self.scaling, self.nu, z);
    }
}

/// The three gains of the QP's linear term (row-major): `F_Δx` n × NX, `G` n × NY, `P` n × NU.
/// The fuzzy controller assembles one per local model per step, so this works on bare slices.
pub(crate) struct LinearGains<'s, R> {
    pub(crate) state: &'s [R],
    pub(crate) error: &'s [R],
    pub(crate) input: &'s [R],
}

/// `f = F_Δx Δx + G (yʳ − y) + P u(k−1)` for `n` decision variables (NX, NY, NU from the
/// lengths of `dx`, `error`, `u_prev`).
pub(crate) fn assemble_linear_term<R: Real>(
    gains: &LinearGains<'_, R>,
    n: usize,
    dx: &[R],
    error: &[R],
    u_prev: &[R],
    f: &mut [R],
) {
    // On hosts, rows four at a time (every size): each entry of Δx, r − y and u(k−1) is loaded
    // once for four rows, and four chains of additions run side by side (0.3 µs less per
    // constrained quadrotor step than the constant-size kernel, `constrained_warm_profile step`).
    // Each row's own additions and their order are unchanged, so the result is bit-identical.
    #[cfg(not(target_arch = "arm"))]
    linear_term_interleaved(gains, n, dx, error, u_prev, f);
    // On the board, the quadrotor's sizes get a constant-size kernel (unrolled); the additions
    // and their order are the same, so the result is bit-identical.
    #[cfg(target_arch = "arm")]
    {
        if (dx.len(), error.len(), u_prev.len(), n) == (12, 6, 4, 12) {
            return linear_term_fixed::<R, 12, 6, 4, 12>(gains, dx, error, u_prev, f);
        }
        linear_term_rows(gains, 0..n, dx, error, u_prev, f);
    }
}

/// Rows `rows` of [`assemble_linear_term`], one at a time.
fn linear_term_rows<R: Real>(
    gains: &LinearGains<'_, R>,
    rows: core::ops::Range<usize>,
    dx: &[R],
    error: &[R],
    u_prev: &[R],
    f: &mut [R],
) {
    let (nx, ny, nu) = (dx.len(), error.len(), u_prev.len());
    for i in rows {
        let mut acc = R::ZERO;
        let row = &gains.state[i * nx..(i + 1) * nx];
        for (a, b) in row.iter().zip(dx) {
            acc += *a * *b;
        }
        let row = &gains.error[i * ny..(i + 1) * ny];
        for (a, b) in row.iter().zip(error) {
            acc += *a * *b;
        }
        let row = &gains.input[i * nu..(i + 1) * nu];
        for (a, b) in row.iter().zip(u_prev) {
            acc += *a * *b;
        }
        f[i] = acc;
    }
}

/// [`assemble_linear_term`] four rows at a time (the rest one at a time): per row the same
/// additions in the same order as [`linear_term_rows`].
#[cfg(not(target_arch = "arm"))]
fn linear_term_interleaved<R: Real>(
    gains: &LinearGains<'_, R>,
    n: usize,
    dx: &[R],
    error: &[R],
    u_prev: &[R],
    f: &mut [R],
) {
    let quads = n / 4;
    for (q, out) in f[..4 * quads].chunks_exact_mut(4).enumerate() {
        let mut acc = [R::ZERO; 4];
        for (gain, v) in [
            (gains.state, dx),
            (gains.error, error),
            (gains.input, u_prev),
        ] {
            // The four rows 4q … 4q + 3 of a row-major gain (its width is v's length).
            let width = v.len();
            let rows = &gain[4 * q * width..4 * (q + 1) * width];
            let (r0, rest) = rows.split_at(width);
            let (r1, rest) = rest.split_at(width);
            let (r2, r3) = rest.split_at(width);
            for ((((a0, a1), a2), a3), x) in r0.iter().zip(r1).zip(r2).zip(r3).zip(v) {
                acc[0] += *a0 * *x;
                acc[1] += *a1 * *x;
                acc[2] += *a2 * *x;
                acc[3] += *a3 * *x;
            }
        }
        out.copy_from_slice(&acc);
    }
    linear_term_rows(gains, 4 * quads..n, dx, error, u_prev, f);
}

#[cfg(target_arch = "arm")]
fn linear_term_fixed<R: Real, const NX: usize, const NY: usize, const NU: usize, const N: usize>(
    gains: &LinearGains<'_, R>,
    dx: &[R],
    error: &[R],
    u_prev: &[R],
    f: &mut [R],
) {
    let (dx, error, u_prev, f) = (&dx[..NX], &error[..NY], &u_prev[..NU], &mut f[..N]);
    let (fx, fe, fu) = (
        &gains.state[..N * NX],
        &gains.error[..N * NY],
        &gains.input[..N * NU],
    );
    for i in 0..N {
        let mut acc = R::ZERO;
        for k in 0..NX {
            acc += fx[i * NX + k] * dx[k];
        }
        for k in 0..NY {
            acc += fe[i * NY + k] * error[k];
        }
        for k in 0..NU {
            acc += fu[i * NU + k] * u_prev[k];
        }
        f[i] = acc;
    }
}

/// The cold start `U = [u(k−1); …; u(k−1)]` (ΔU = 0) in scaled variables `z = U / D`.
pub(crate) fn cold_start_moves<R: Real>(u_prev: &[R], scaling: &[R], nu: usize, z: &mut [R]) {
    for (i, zi) in z.iter_mut().enumerate().take(scaling.len()) {
        *zi = u_prev[i % nu] / scaling[i];
    }
}

/// The warm start: `U_new[k] = U_old[k+1]`, the last move repeated, in scaled variables.
pub(crate) fn shift_moves<R: Real>(scaling: &[R], nu: usize, z: &mut [R]) {
    let n = scaling.len();
    for i in 0..n.saturating_sub(nu) {
        z[i] = z[i + nu] * scaling[i + nu] / scaling[i];
    }
}

/// Solver options that may change at run time without redesign.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings<R> {
    /// FGM iteration budget and early-exit tolerance.
    pub fgm: FgmSettings<R>,
    /// Start from the shifted previous solution instead of ΔU = 0.
    pub warm_start: bool,
    /// Rounds of the exact active-set finish after the FGM (0 = the paper's plain FGM).
    pub polish_rounds: u32,
}

impl<R: Real> Settings<R> {
    /// The paper's method: `iterations` FGM steps, cold start, no early exit, no finish.
    pub fn plain(iterations: u32) -> Self {
        Self {
            fgm: FgmSettings {
                max_iterations: iterations,
                tolerance: R::ZERO,
            },
            warm_start: false,
            polish_rounds: 0,
        }
    }
}

pub use crate::status::Status;

/// The linear MPC's mutable state: previous input, previous plant state and warm start.
///
/// Generic over its storage `B` (`&mut [R]`, an array, or a `Vec` on the host).
///
/// # Memory
/// [`state_len`]`(NX, NU, n) = NU + NX + n` floats (28 for the quadrotor) plus two flags.
pub struct ControllerState<R, B> {
    buffer: B,
    scalar: PhantomData<R>,
    nx: usize,
    nu: usize,
    n: usize,
    /// Rows of the constrained QP (0: box only).
    m: usize,
    started: bool,
    solution_valid: bool,
    /// Working-set size of the last constrained solve (its warm start), if usable.
    warm_rows: Option<usize>,
}

/// Floats a [`ControllerState`] needs for NX states, NU inputs and n decision variables.
pub const fn state_len(nx: usize, nu: usize, n: usize) -> usize {
    nu + nx + n
}

/// Floats a [`Workspace`] needs for NX states, NY outputs and n decision variables:
/// `n² + 7n + NX + NY`.
pub const fn workspace_len(nx: usize, ny: usize, n: usize) -> usize {
    3 * n + nx + ny + n * n + 4 * n
}

/// Floats a [`ControllerState`] needs with constraints of m rows: [`state_len`] plus the warm
/// start of the dual solver, the working set's multipliers (n) and its indices, one per row
/// and per working-set slot (m + n, stored as exact small integers in the scalar type).
pub const fn state_len_constrained(nx: usize, nu: usize, n: usize, m: usize) -> usize {
    state_len(nx, nu, n) + n + m + n
}

/// Floats a [`Workspace`] needs with constraints of m rows over NYC constrained outputs: the
/// linear term, the error, Δx and the constrained solve's work
/// (`n² + 8n + 2m + NYC + NX + NY`).
pub const fn workspace_len_constrained(
    nx: usize,
    ny: usize,
    n: usize,
    m: usize,
    nyc: usize,
) -> usize {
    n + ny + nx + MpcWork::<f64>::floats_len(n, m, nyc)
}

/// [`state_len`] or [`state_len_constrained`], as `data` needs.
fn state_len_of<R: Real>(data: &ControllerData<'_, R>) -> usize {
    match &data.constraints {
        Some(c) => state_len_constrained(data.nx, data.nu, data.n(), c.m()),
        None => state_len(data.nx, data.nu, data.n()),
    }
}

/// [`workspace_len`] or [`workspace_len_constrained`], as `data` needs.
fn workspace_len_of<R: Real>(data: &ControllerData<'_, R>) -> usize {
    match &data.constraints {
        Some(c) => workspace_len_constrained(data.nx, data.ny, data.n(), c.m(), c.nyc()),
        None => workspace_len(data.nx, data.ny, data.n()),
    }
}

impl<R, B> ControllerState<R, B> {
    /// Forgets the previous state and warm start (the next step uses the k = 0 rest
    /// convention, Δx = 0); keeps the previous input.
    pub fn restart(&mut self) {
        self.started = false;
        self.solution_valid = false;
        self.warm_rows = None;
    }
}

impl<R: Real, B: AsRef<[R]> + AsMut<[R]>> ControllerState<R, B> {
    /// Takes `buffer` (at least [`state_len`] floats) as the state and sets the
    /// previous input to `u_initial` clamped into the bounds.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] if `buffer` is too short or `u_initial` has the wrong length,
    /// [`SetupError::Value`] if `u_initial` is not finite.
    pub fn new(
        data: &ControllerData<'_, R>,
        mut buffer: B,
        u_initial: &[R],
    ) -> Result<Self, SetupError> {
        let (nx, nu, n) = (data.nx, data.nu, data.n());
        if buffer.as_ref().len() < state_len_of(data) {
            return Err(SetupError::Dimension(
                "state buffer shorter than the controller's state length",
            ));
        }
        check_len(u_initial, nu, "u_initial must have NU entries")?;
        check_finite(u_initial, "u_initial has a non-finite entry")?;
        let b = buffer.as_mut();
        for i in 0..nu {
            b[i] = u_initial[i].clamp_to(data.u_min[i], data.u_max[i]);
        }
        Ok(Self {
            buffer,
            scalar: PhantomData,
            nx,
            nu,
            n,
            m: data.constraints.map_or(0, |c| c.m()),
            started: false,
            solution_valid: false,
            warm_rows: None,
        })
    }

    /// The input applied last, `u(k−1)` before a step and `u(k)` after it.
    pub fn input(&self) -> &[R] {
        &self.buffer.as_ref()[..self.nu]
    }

    /// The last solution in scaled absolute moves `z` (`U = D z`).
    pub fn solution(&self) -> &[R] {
        &self.buffer.as_ref()[self.nu + self.nx..self.nu + self.nx + self.n]
    }

    /// Continues from the previous plant state `x_prev` (NX finite entries; otherwise a
    /// restart): the next step differences against it (Δx = x − x_prev) as if this controller
    /// had seen it at the step before, and starts its solve cold. For a controller that replaces
    /// another between two steps (new weights or bounds, same plant): with the old one's input
    /// ([`Self::set_input`]) and previous state the swap is bumpless in u(k−1) and Δx.
    pub fn resume(&mut self, x_prev: &[R]) {
        self.restart();
        if x_prev.len() == self.nx && all_finite(x_prev) {
            let (nu, nx) = (self.nu, self.nx);
            self.buffer.as_mut()[nu..nu + nx].copy_from_slice(x_prev);
            self.started = true;
        }
    }

    /// Replaces the previous input (e.g. after a hold decided outside the controller); clamps it.
    pub fn set_input(&mut self, data: &ControllerData<'_, R>, u: &[R]) {
        if u.len() == self.nu && all_finite(u) {
            let b = self.buffer.as_mut();
            for i in 0..self.nu {
                b[i] = u[i].clamp_to(data.u_min[i], data.u_max[i]);
            }
        }
    }

    fn parts(&mut self) -> (&mut [R], &mut [R], &mut [R]) {
        let (u_prev, rest) = self.buffer.as_mut().split_at_mut(self.nu);
        let (x_prev, rest) = rest.split_at_mut(self.nx);
        (u_prev, x_prev, &mut rest[..self.n])
    }

    /// The parts and, after them, the dual solver's warm start: multipliers (n) and indices
    /// (m + n).
    fn constrained_parts(&mut self) -> ConstrainedParts<'_, R> {
        let (n, m) = (self.n, self.m);
        let (u_prev, rest) = self.buffer.as_mut().split_at_mut(self.nu);
        let (x_prev, rest) = rest.split_at_mut(self.nx);
        let (solution, rest) = rest.split_at_mut(n);
        let (multipliers, rest) = rest.split_at_mut(n);
        ConstrainedParts {
            u_prev,
            x_prev,
            solution,
            multipliers,
            indices: &mut rest[..m + n],
        }
    }
}

struct ConstrainedParts<'s, R> {
    u_prev: &'s mut [R],
    x_prev: &'s mut [R],
    solution: &'s mut [R],
    multipliers: &'s mut [R],
    indices: &'s mut [R],
}

/// Scratch vectors of one step, generic over storage as [`ControllerState`].
///
/// # Memory
/// [`workspace_len`]`(NX, NY, n) = n² + 7n + NX + NY` floats (246 for the quadrotor): the
/// linear term, the FGM's two vectors, the error, Δx, and the active-set finish's factor and
/// four vectors.
pub struct Workspace<R, B> {
    buffer: B,
    scalar: PhantomData<R>,
}

impl<R: Real, B: AsRef<[R]> + AsMut<[R]>> Workspace<R, B> {
    /// Takes `buffer` (at least [`workspace_len`] floats) as the work vectors.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] if `buffer` is too short.
    pub fn new(data: &ControllerData<'_, R>, buffer: B) -> Result<Self, SetupError> {
        if buffer.as_ref().len() < workspace_len_of(data) {
            return Err(SetupError::Dimension("workspace buffer too short"));
        }
        Ok(Self {
            buffer,
            scalar: PhantomData,
        })
    }

    /// The QP linear term `f` of the last step (first n floats).
    pub fn linear_term(&self, n: usize) -> &[R] {
        &self.buffer.as_ref()[..n]
    }
}

/// The linear MPC (method §2) as a [`ControlLaw`]: its tuning is the solver [`Settings`], its
/// data a [`ControllerData`], its state a [`ControllerState`] and its workspace a
/// [`Workspace`].
///
/// `BLOCK_WIDTH`: the width of the constrained QP's blocks (its n without blocks) when the
/// caller knows it as it compiles (the generated firmware), or 0
/// ([`MpcConstraints::solve_for_width`]): the same results, fewer instructions on the board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearMpc<R, const BLOCK_WIDTH: usize = 0> {
    /// Solver options.
    pub settings: Settings<R>,
    /// Options of the constrained solve (data with constraints only); its `warm_start` is
    /// `settings.warm_start`.
    pub constrained: QpSettings<R>,
}

impl<R: Real> LinearMpc<R> {
    /// The law with `settings` (and the default options of the constrained solve).
    pub fn new(settings: Settings<R>) -> Self {
        Self {
            settings,
            constrained: QpSettings::default(),
        }
    }

    /// This law with `constrained` as the options of the constrained solve.
    pub fn with_constrained(mut self, constrained: QpSettings<R>) -> Self {
        self.constrained = constrained;
        self
    }

    /// This law compiled for constrained QPs whose blocks have `WIDTH` variables (see
    /// [`LinearMpc`]).
    pub fn for_block_width<const WIDTH: usize>(self) -> LinearMpc<R, WIDTH> {
        LinearMpc {
            settings: self.settings,
            constrained: self.constrained,
        }
    }
}

impl<R: Real, const BLOCK_WIDTH: usize> LinearMpc<R, BLOCK_WIDTH> {
    /// The step with constraints (method §2.4.3): the linear term as for the box QP, then the
    /// dual active-set solve warm-started from the last working set, and u(k) = its first move,
    /// which satisfies the box and the rate bound exactly whatever the solve's status.
    #[allow(clippy::too_many_arguments)] // the step's operands, split as in `step`
    fn step_constrained<S: Buffer<R>, W: Buffer<R>>(
        &self,
        d: &ControllerData<'_, R>,
        c: &MpcConstraints<'_, R>,
        state: &mut ControllerState<R, S>,
        work: &mut Workspace<R, W>,
        x: &[R],
        y: &[R],
        reference: &[R],
    ) -> Report<R> {
        let n = d.n();
        let started = state.started;
        let warm = if self.settings.warm_start && state.solution_valid {
            state.warm_rows
        } else {
            None
        };
        let p = state.constrained_parts();
        let (f, rest) = work.buffer.as_mut().split_at_mut(n);
        let (error, rest) = rest.split_at_mut(d.ny);
        let (dx, floats) = rest.split_at_mut(d.nx);
        if !started {
            p.x_prev.copy_from_slice(x);
        }
        for i in 0..d.nx {
            dx[i] = x[i] - p.x_prev[i];
        }
        for i in 0..d.ny {
            error[i] = reference[i] - y[i];
        }
        d.linear_term(dx, error, p.u_prev, f);
        let mut qp_work = MpcWork::resume(c, floats, p.indices, warm);
        if warm.is_some() {
            qp_work.warm_multipliers(n).copy_from_slice(p.multipliers);
        }
        let mut first_move = [R::ZERO; MAX_INPUTS];
        let nu = d.nu.min(MAX_INPUTS);
        let settings = QpSettings {
            warm_start: warm.is_some(),
            ..self.constrained
        };
        let meas = MpcMeasurement {
            dx,
            x,
            y,
            u_prev: p.u_prev,
        };
        let report = c.solve_for_width::<_, BLOCK_WIDTH>(
            f,
            &meas,
            p.solution,
            &mut first_move[..nu],
            &mut qp_work,
            &settings,
        );
        let warm_rows = qp_work.warm_rows();
        p.multipliers.copy_from_slice(qp_work.warm_multipliers(n));
        let status = match report.qp.status {
            QpStatus::Converged => Status::Converged,
            QpStatus::IterationLimit | QpStatus::Infeasible => Status::MaxIterations,
            // Only through overflow of the right-hand sides: the input was held.
            QpStatus::InvalidInput => {
                state.restart();
                return Report {
                    constraints: Some(report),
                    ..Report::held(Status::NonFiniteInput)
                };
            }
        };
        p.u_prev.copy_from_slice(&first_move[..nu]);
        p.x_prev.copy_from_slice(x);
        state.started = true;
        state.solution_valid = true;
        state.warm_rows = warm_rows;
        Report {
            status,
            iterations: report.qp.iterations,
            polish_rounds: 0,
            proved_optimal: report.qp.status == QpStatus::Converged,
            models_solved: 1,
            gradient_map_norm: R::ZERO,
            constraints: Some(report),
        }
    }
}

/// The end of a box-QP step: u(k) from the first move, x(k) remembered, the report.
fn finish_step<R: Real, S: Buffer<R>>(
    d: &ControllerData<'_, R>,
    state: &mut ControllerState<R, S>,
    status: Status,
    stats: fgm::FgmStats<R>,
    polish_rounds: u32,
    proved_optimal: bool,
    x: &[R],
) -> Report<R> {
    let (u_prev, x_prev, solution) = state.parts();
    for i in 0..d.nu {
        // The clamp only guards against rounding in D·z; z is already inside the box.
        u_prev[i] = (d.scaling[i] * solution[i]).clamp_to(d.u_min[i], d.u_max[i]);
    }
    x_prev.copy_from_slice(x);
    state.started = true;
    state.solution_valid = true;
    Report {
        status,
        iterations: stats.iterations,
        polish_rounds,
        proved_optimal,
        models_solved: 1,
        gradient_map_norm: stats.gradient_map_norm,
        constraints: None,
    }
}

/// Largest NU of a controller with constraints (the first move is formed on the stack).
pub const MAX_INPUTS: usize = 16;

impl<R: Real, const BLOCK_WIDTH: usize> ControlLaw for LinearMpc<R, BLOCK_WIDTH> {
    type Real = R;
    type Data<'d> = ControllerData<'d, R>;
    type State<B> = ControllerState<R, B>;
    type Workspace<B> = Workspace<R, B>;

    fn dims(data: &ControllerData<'_, R>) -> Dims {
        Dims {
            nx: data.nx,
            nu: data.nu,
            ny: data.ny,
            models: 1,
        }
    }

    fn input_bounds<'d>(data: &Self::Data<'d>) -> (&'d [R], &'d [R]) {
        (data.u_min, data.u_max)
    }

    fn reference_bounds<'d>(data: &Self::Data<'d>) -> (&'d [R], &'d [R]) {
        (data.reference_min, data.reference_max)
    }

    fn state_len(data: &ControllerData<'_, R>) -> usize {
        state_len_of(data)
    }

    fn workspace_len(data: &ControllerData<'_, R>) -> usize {
        workspace_len_of(data)
    }

    fn new_state<B: Buffer<R>>(
        data: &ControllerData<'_, R>,
        buffer: B,
        u_initial: &[R],
    ) -> Result<ControllerState<R, B>, SetupError> {
        ControllerState::new(data, buffer, u_initial)
    }

    fn new_workspace<B: Buffer<R>>(
        data: &ControllerData<'_, R>,
        buffer: B,
    ) -> Result<Workspace<R, B>, SetupError> {
        Workspace::new(data, buffer)
    }

    /// One control step (see [`ControlLaw::step`]): Δx and the error, the linear term, the
    /// cold or warm start, the FGM, optionally the exact finish, and `u(k)` from the first move.
    ///
    /// Invalid measurements leave `u(k−1)` applied and say why in the status, and the next good
    /// sample restarts Δx with the k = 0 convention.
    fn step<S: Buffer<R>, W: Buffer<R>>(
        &self,
        d: &ControllerData<'_, R>,
        state: &mut ControllerState<R, S>,
        work: &mut Workspace<R, W>,
        x: &[R],
        y: &[R],
        reference: &[R],
    ) -> Report<R> {
        if x.len() != d.nx || y.len() != d.ny {
            state.restart();
            return Report::held(Status::InvalidState);
        }
        if reference.len() != d.ny {
            state.restart();
            return Report::held(Status::InvalidReference);
        }
        if !(all_finite(x) && all_finite(y) && all_finite(reference)) {
            state.restart();
            return Report::held(Status::NonFiniteInput);
        }
        let in_envelope = reference
            .iter()
            .zip(d.reference_min.iter().zip(d.reference_max))
            .all(|(r, (lo, hi))| r >= lo && r <= hi);
        if !in_envelope {
            return Report::held(Status::InvalidReference);
        }
        if let Some(c) = &d.constraints {
            return self.step_constrained(d, c, state, work, x, y, reference);
        }
        let n = d.n();
        let started = state.started;
        let solution_valid = state.solution_valid;
        let (u_prev, x_prev, solution) = state.parts();
        let (f, rest) = work.buffer.as_mut().split_at_mut(n);
        let (w, rest) = rest.split_at_mut(n);
        let (gradient, rest) = rest.split_at_mut(n);
        let (error, rest) = rest.split_at_mut(d.ny);
        let (dx, polish) = rest.split_at_mut(d.nx);
        // k = 0 "rest" convention (method §3.1): the state one sample earlier equals x(0).
        if !started {
            x_prev.copy_from_slice(x);
        }
        for i in 0..d.nx {
            dx[i] = x[i] - x_prev[i];
        }
        for i in 0..d.ny {
            error[i] = reference[i] - y[i];
        }
        d.linear_term(dx, error, u_prev, f);
        if self.settings.warm_start && solution_valid {
            d.shift_warm_start(solution);
        } else {
            d.cold_start(u_prev, solution);
        }
        if let Some(blocks) = &d.blocks {
            let b = box_blocks::solve(
                blocks,
                f,
                solution,
                w,
                gradient,
                polish,
                &self.settings.fgm,
                self.settings.polish_rounds,
            );
            let status = if b.fgm.converged || b.proved_optimal {
                Status::Converged
            } else {
                Status::MaxIterations
            };
            return finish_step(
                d,
                state,
                status,
                b.fgm,
                b.polish_rounds,
                b.proved_optimal,
                x,
            );
        }
        let stats = fgm::solve(
            &d.qp,
            f,
            d.lower,
            d.upper,
            solution,
            &mut FgmWork { w, gradient },
            &self.settings.fgm,
        );
        let mut status = if stats.converged {
            Status::Converged
        } else {
            Status::MaxIterations
        };
        let mut polish_rounds = 0;
        let mut proved_optimal = false;
        if self.settings.polish_rounds > 0 {
            let (factor, rest) = polish.split_at_mut(n * n);
            let (unconstrained, rest) = rest.split_at_mut(n);
            let (candidate, rest) = rest.split_at_mut(n);
            let (multipliers, start) = rest.split_at_mut(n);
            let p = fgm::polish(
                &d.qp,
                f,
                d.lower,
                d.upper,
                solution,
                &mut PolishWork {
                    factor,
                    unconstrained,
                    candidate,
                    multipliers,
                    start,
                },
                self.settings.polish_rounds,
            );
            polish_rounds = p.rounds;
            if p.outcome == PolishOutcome::Optimal {
                status = Status::Converged;
                proved_optimal = true;
            }
        }
        finish_step(d, state, status, stats, polish_rounds, proved_optimal, x)
    }

    fn restart<S>(&self, state: &mut ControllerState<R, S>) {
        state.restart();
    }

    fn set_input<S: Buffer<R>>(
        &self,
        data: &ControllerData<'_, R>,
        state: &mut ControllerState<R, S>,
        u: &[R],
    ) {
        state.set_input(data, u);
    }

    fn input<'s, S: Buffer<R>>(&self, state: &'s ControllerState<R, S>) -> &'s [R] {
        state.input()
    }

    fn model_weights<'s, S: Buffer<R>>(&self, _state: &'s ControllerState<R, S>) -> &'s [R] {
        &[]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic values of magnitude below 10³, spread over six decades, of both signs
    /// (zeros included).
    fn values<R: Real>(seed: &mut u64, len: usize) -> Vec<R> {
        (0..len)
            .map(|_| {
                *seed = seed
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                let u = (*seed >> 11) as f64 / (1u64 << 53) as f64;
                let x = if seed.is_multiple_of(17) {
                    0.0
                } else {
                    2.0 * u - 1.0
                };
                R::from_f64(x * 10f64.powi((*seed % 7) as i32 - 3))
            })
            .collect()
    }

    /// The linear term as the build computes it equals the one-row-at-a-time reference bit for
    /// bit, for sizes with and without a remainder of rows (and the quadrotor's).
    fn linear_term_matches_rows<R: Real>() {
        let mut seed = 7;
        for (nx, ny, nu, n) in [
            (12, 6, 4, 12),
            (12, 6, 4, 20),
            (3, 2, 1, 7),
            (5, 1, 2, 1),
            (4, 2, 2, 0),
        ] {
            let (state, error_gain, input) = (
                values::<R>(&mut seed, n * nx),
                values::<R>(&mut seed, n * ny),
                values::<R>(&mut seed, n * nu),
            );
            let gains = LinearGains {
                state: &state,
                error: &error_gain,
                input: &input,
            };
            let (dx, error, u_prev) = (
                values::<R>(&mut seed, nx),
                values::<R>(&mut seed, ny),
                values::<R>(&mut seed, nu),
            );
            let (mut f, mut reference) = (vec![R::ONE; n], vec![R::ONE; n]);
            assemble_linear_term(&gains, n, &dx, &error, &u_prev, &mut f);
            linear_term_rows(&gains, 0..n, &dx, &error, &u_prev, &mut reference);
            for i in 0..n {
                assert_eq!(
                    f[i].to_f64().to_bits(),
                    reference[i].to_f64().to_bits(),
                    "row {i} of n = {n}"
                );
            }
        }
    }

    #[test]
    fn linear_term_is_bit_identical_to_the_row_by_row_sum() {
        linear_term_matches_rows::<f64>();
        linear_term_matches_rows::<f32>();
    }
}
