//! The constrained MPC QP of one sample (method §2.4.3): the constant rows of the input box, the
//! input-rate bounds and the soft output limits, their right-hand sides formed from the
//! measurement, the [`dual`](super::dual) solve, and the exact clamp of the first move.
//!
//! Rows, all in physical units, in the scaled variables z (U = D z), n = NC·NU:
//!
//! ```text
//! box      rows 0..n           D_i z_i                    ∈ [ℓ_i, h_i]               hard
//! rate     rows n..n+(NC−1)NU  D_i z_i − D_{i−NU} z_{i−NU} ∈ [−δ, δ]  (moves 1..NC−1) hard
//! output   the rest            Γ_r z                      ∈ [y_min − φ_r, y_max − φ_r] soft
//! ```
//!
//! The first move's box row also carries its rate bound: |U₀ − u(k−1)| ≤ δ is the same
//! direction as the box row of U₀, so the two intervals are intersected. The free response of
//! output row r = (step j, constrained output c) is φ_r = y_c(k) + E_r Δx(k) + V_r u(k−1).
//!
//! **Relaxation rule** (run-time only cases). The rate bound is hard; the box gives way when it
//! cannot be reached. For input i with t = δ_i (shortened by 4 ulps of |u(k−1)| + δ_i so that
//! rounding can never let a move exceed δ_i), a = u(k−1) − t, b = u(k−1) + t:
//!
//! ```text
//! move 0:   [max(min(u_min, b), a),  min(max(u_max, a), b)]
//! move j:   [min(u_min, b + jδ),     max(u_max, a − jδ)]      (j = 1..NC−1)
//! ```
//!
//! When u(k−1) is inside the box (or within one move of it) these are the box ∩ rate interval and
//! the box. When a tightened box lies further than δ away, the first move is the point of the
//! rate interval nearest the box, and each later move's box is widened just enough to be
//! reachable: the plan approaches the box at the maximal rate and enters it as soon as it can.
//! The hard rows are therefore never infeasible, and the returned first move satisfies the
//! rate bound exactly and the box whenever the box is reachable within one move.

// Index loops mirror the matrix algebra (rows of row-major slices).
#![allow(clippy::needless_range_loop)]

use super::dual::{self, DualQp, DualQpParts, QpReport, QpSettings, QpStatus, QpWork, Slot};
use crate::fgm::SetupError;
use crate::real::{all_finite, Real};

/// The slices an [`MpcConstraints`] is built from (row-major matrices).
#[derive(Clone, Copy, Debug)]
pub struct MpcConstraintParts<'a, R> {
    /// Plant states NX (length of Δx and x).
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Measured outputs NY (length of y).
    pub ny: usize,
    /// Control horizon NC.
    pub nc: usize,
    /// The dual QP: factor of the scaled Hessian, rows M = A R⁻¹ in the order box, rate, output;
    /// `hard_rows` = n + (NC−1)·NU with rate bounds, n without.
    pub qp: DualQpParts<'a, R>,
    /// Diagonal scaling D (n): U = D z.
    pub scaling: &'a [R],
    /// Input box, lower (NU, physical).
    pub u_min: &'a [R],
    /// Input box, upper (NU).
    pub u_max: &'a [R],
    /// Rate bounds δ (NU, > 0, +∞ = none), or empty for no rate rows.
    pub rate_max: &'a [R],
    /// Constrained outputs y_c = C_c x (NYC × NX), or empty for y_c = y (NYC = NY).
    pub output_map: &'a [R],
    /// Output limits, lower (NYC; −∞ = none).
    pub output_min: &'a [R],
    /// Output limits, upper (NYC; +∞ = none).
    pub output_max: &'a [R],
    /// For each soft row, its constrained output (index into y_c).
    pub output_index: &'a [u16],
    /// E: free response of each soft row to Δx (soft rows × NX); empty with an
    /// [`output_pattern`](Self::output_pattern) (its listed entries are in `output_terms`).
    pub output_state_gain: &'a [R],
    /// V: free response of each soft row to u(k−1) (soft rows × NU); empty with an
    /// [`output_pattern`](Self::output_pattern).
    pub output_input_gain: &'a [R],
    /// Where E and V are not exactly zero, or empty for every entry (dense): for each soft row
    /// the running end of its list, then the lists, `[end_0, …, end_{s−1}, cols…]`, row r's
    /// columns `cols[end_{r−1}..end_r]` increasing over the joined row [E_r V_r] (a column
    /// c < NX is E's, c ≥ NX is V's column c − NX). The entries left out must be exactly 0 (the
    /// design lists every other one), so the free responses are the dense sums with their zero
    /// terms left out, bit for bit (method §2.4.3).
    pub output_pattern: &'a [u16],
    /// With an [`output_pattern`](Self::output_pattern): the entries of [E V] it lists, in its
    /// order (one per listed column); empty without one.
    pub output_terms: &'a [R],
}

/// Constant data of the constrained MPC QP (flash).
///
/// # Memory
/// Borrows the [`DualQp`] (n² + m·n + soft rows) plus n + 3·NU + NYC·(NX + 2) scalars, one
/// `u16` per soft row, and E and V (soft rows · (NX + NU) scalars) or their pattern's listed
/// entries (one scalar and one `u16` each, and one `u16` per soft row).
#[derive(Clone, Copy, Debug)]
pub struct MpcConstraints<'a, R> {
    qp: DualQp<'a, R>,
    nx: usize,
    nu: usize,
    ny: usize,
    nc: usize,
    nyc: usize,
    rate_rows: usize,
    scaling: &'a [R],
    u_min: &'a [R],
    u_max: &'a [R],
    rate_max: &'a [R],
    output_map: &'a [R],
    output_min: &'a [R],
    output_max: &'a [R],
    output_index: &'a [u16],
    output_state_gain: &'a [R],
    output_input_gain: &'a [R],
    output_pattern: &'a [u16],
    output_terms: &'a [R],
}

/// Whether `pattern` and `terms` are a valid [`MpcConstraintParts::output_pattern`] and its
/// [`output_terms`](MpcConstraintParts::output_terms) for `soft` rows: both empty, or running
/// ends that do not decrease and end at the lists' length, columns increasing within a row and
/// below NX + NU, and one term per listed column.
fn pattern_valid<R>(pattern: &[u16], terms: &[R], soft: usize, nx: usize, nu: usize) -> bool {
    if pattern.is_empty() {
        return terms.is_empty();
    }
    if pattern.len() < soft {
        return false;
    }
    let (ends, cols) = pattern.split_at(soft);
    let mut start = 0;
    for &end in ends {
        let end = usize::from(end);
        if end < start || end > cols.len() {
            return false;
        }
        let mut next = 0;
        for &c in &cols[start..end] {
            let c = usize::from(c);
            if c < next || c >= nx + nu {
                return false;
            }
            next = c + 1;
        }
        start = end;
    }
    start == cols.len() && terms.len() == cols.len()
}

fn check(ok: bool, what: &'static str) -> Result<(), SetupError> {
    if ok {
        Ok(())
    } else {
        Err(SetupError::Dimension(what))
    }
}

impl<'a, R: Real> MpcConstraints<'a, R> {
    /// Checks and wraps the parts.
    ///
    /// # Errors
    /// [`SetupError`] naming the first slice that does not fit, or a bound that is not valid
    /// (NaN, min > max, δ ≤ 0, a non-positive scaling).
    pub fn new(p: MpcConstraintParts<'a, R>) -> Result<Self, SetupError> {
        let qp = DualQp::new(p.qp)?;
        let n = qp.n();
        check(
            p.nx > 0 && p.nu > 0 && p.ny > 0 && p.nc > 0 && n == p.nc * p.nu,
            "NX, NU, NY, NC ≥ 1 and n = NC·NU",
        )?;
        let rate_rows = if p.rate_max.is_empty() {
            0
        } else {
            (p.nc - 1) * p.nu
        };
        check(
            p.rate_max.is_empty() || p.rate_max.len() == p.nu,
            "rate_max must have NU entries or none",
        )?;
        check(
            qp.hard_rows() == n + rate_rows,
            "hard rows must be the n box rows and the (NC−1)·NU rate rows",
        )?;
        let soft = qp.m() - qp.hard_rows();
        let nyc = if p.output_map.is_empty() {
            p.ny
        } else {
            p.output_map.len() / p.nx
        };
        check(
            p.output_map.is_empty() || p.output_map.len() == nyc * p.nx,
            "output_map must be NYC × NX",
        )?;
        check(p.scaling.len() == n, "scaling must have n entries")?;
        check(
            p.u_min.len() == p.nu && p.u_max.len() == p.nu,
            "u_min and u_max must have NU entries",
        )?;
        check(
            p.output_min.len() == nyc && p.output_max.len() == nyc,
            "output_min and output_max must have NYC entries",
        )?;
        check(
            p.output_index.len() == soft && p.output_index.iter().all(|&c| usize::from(c) < nyc),
            "output_index must name a constrained output for each soft row",
        )?;
        // Dense E and V, or (with a pattern) their listed entries alone.
        let dense = p.output_pattern.is_empty();
        check(
            p.output_state_gain.len() == if dense { soft * p.nx } else { 0 },
            "output_state_gain must be soft rows × NX (empty with an output_pattern)",
        )?;
        check(
            p.output_input_gain.len() == if dense { soft * p.nu } else { 0 },
            "output_input_gain must be soft rows × NU (empty with an output_pattern)",
        )?;
        check(
            pattern_valid(p.output_pattern, p.output_terms, soft, p.nx, p.nu),
            "output_pattern must list its columns row by row and increasing, with one of \
             output_terms for each",
        )?;
        let value = |ok: bool, what| {
            if ok {
                Ok(())
            } else {
                Err(SetupError::Value(what))
            }
        };
        value(
            p.scaling.iter().all(|d| d.is_finite() && *d > R::ZERO),
            "scaling entries must be finite and > 0",
        )?;
        value(
            all_finite(p.output_map)
                && all_finite(p.output_state_gain)
                && all_finite(p.output_input_gain)
                && all_finite(p.output_terms),
            "output gains have a non-finite entry",
        )?;
        let inf = R::from_f64(f64::INFINITY);
        value(
            p.u_min
                .iter()
                .zip(p.u_max)
                .all(|(&l, &h)| l <= h && l < inf && h > -inf),
            "u_min must not exceed u_max (and be no NaN, +∞ or −∞ on the wrong side)",
        )?;
        value(
            p.output_min
                .iter()
                .zip(p.output_max)
                .all(|(&l, &h)| l <= h && l < inf && h > -inf),
            "output_min must not exceed output_max",
        )?;
        value(
            p.rate_max.iter().all(|d| *d > R::ZERO),
            "rate_max entries must be > 0 (or +∞)",
        )?;
        Ok(Self {
            qp,
            nx: p.nx,
            nu: p.nu,
            ny: p.ny,
            nc: p.nc,
            nyc,
            rate_rows,
            scaling: p.scaling,
            u_min: p.u_min,
            u_max: p.u_max,
            rate_max: p.rate_max,
            output_map: p.output_map,
            output_min: p.output_min,
            output_max: p.output_max,
            output_index: p.output_index,
            output_state_gain: p.output_state_gain,
            output_input_gain: p.output_input_gain,
            output_pattern: p.output_pattern,
            output_terms: p.output_terms,
        })
    }

    /// The dual QP (rows, factor, penalties).
    pub fn qp(&self) -> &DualQp<'a, R> {
        &self.qp
    }
    /// Decision variables n.
    pub fn n(&self) -> usize {
        self.qp.n()
    }
    /// Rows m (box, rate, output).
    pub fn m(&self) -> usize {
        self.qp.m()
    }
    /// Inputs NU.
    pub fn nu(&self) -> usize {
        self.nu
    }
    /// Plant states NX.
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Measured outputs NY.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Diagonal scaling D (n).
    pub fn scaling(&self) -> &'a [R] {
        self.scaling
    }
    /// Input box (u_min, u_max), NU each.
    pub fn input_box(&self) -> (&'a [R], &'a [R]) {
        (self.u_min, self.u_max)
    }
    /// Constrained outputs NYC.
    pub fn nyc(&self) -> usize {
        self.nyc
    }
    /// Rate rows (NC−1)·NU, or 0 without rate bounds.
    pub fn rate_rows(&self) -> usize {
        self.rate_rows
    }

    /// The rate bound δ_i actually enforced on the first move, t ≤ δ_i: shortened by
    /// 4 ulps of |u(k−1)| + δ_i so that u(k−1) ± t, rounded, stays within δ_i of u(k−1);
    /// +∞ without a rate bound, 0 if δ_i is below the rounding of u(k−1) (the input holds).
    fn first_rate(&self, i: usize, u_prev: R) -> R {
        let inf = R::from_f64(f64::INFINITY);
        if self.rate_max.is_empty() {
            return inf;
        }
        let delta = self.rate_max[i];
        if delta >= inf {
            return inf;
        }
        let t = delta - R::from_f64(4.0) * R::EPSILON * (u_prev.abs() + delta);
        if t > R::ZERO {
            t
        } else {
            R::ZERO
        }
    }

    /// The hard interval of the first move of input `i` under the relaxation rule (module
    /// docs): box ∩ rate interval, or the rate interval's point nearest the box; `None` for
    /// `i ≥ NU`.
    pub fn first_move_interval(&self, i: usize, u_prev: R) -> Option<(R, R)> {
        if i >= self.nu {
            return None;
        }
        Some(self.interval(i, u_prev))
    }

    fn interval(&self, i: usize, u_prev: R) -> (R, R) {
        let t = self.first_rate(i, u_prev);
        let (a, b) = (u_prev - t, u_prev + t);
        let lo = max(min(self.u_min[i], b), a);
        let hi = min(max(self.u_max[i], a), b);
        (lo, hi)
    }

    /// Writes the constrained outputs y_c = C_c x (or y) into `yc` (NYC).
    fn constrained_outputs(&self, x: &[R], y: &[R], yc: &mut [R]) {
        if self.output_map.is_empty() {
            yc.copy_from_slice(&y[..self.nyc]);
        } else {
            for c in 0..self.nyc {
                let row = &self.output_map[c * self.nx..(c + 1) * self.nx];
                let mut acc = R::ZERO;
                for (a, b) in row.iter().zip(x) {
                    acc += *a * *b;
                }
                yc[c] = acc;
            }
        }
    }

    /// Forms the right-hand sides `lo`, `hi` (m) of one sample from the measurement, and the
    /// constrained outputs `yc` (NYC); returns how many moves had their box widened by the
    /// relaxation rule (0 when u(k−1) is inside the box or within one move of it), or `None`
    /// (nothing written) when a length does not fit.
    pub fn bounds(
        &self,
        meas: &MpcMeasurement<'_, R>,
        lo: &mut [R],
        hi: &mut [R],
        yc: &mut [R],
    ) -> Option<u32> {
        let (nu, nc, nx, m) = (self.nu, self.nc, self.nx, self.m());
        if lo.len() != m
            || hi.len() != m
            || yc.len() != self.nyc
            || meas.dx.len() != nx
            || meas.x.len() != nx
            || meas.y.len() != self.ny
            || meas.u_prev.len() != nu
        {
            return None;
        }
        let mut relaxed_moves = 0u32;
        for i in 0..nu {
            let up = meas.u_prev[i];
            let t = self.first_rate(i, up);
            let (a, b) = (up - t, up + t);
            let (l0, h0) = self.interval(i, up);
            lo[i] = l0;
            hi[i] = h0;
            let delta = if self.rate_max.is_empty() {
                R::from_f64(f64::INFINITY)
            } else {
                self.rate_max[i]
            };
            let (mut reach_up, mut reach_down) = (b, a);
            let mut relaxed = l0 > self.u_max[i] || h0 < self.u_min[i];
            for j in 1..nc {
                reach_up += delta;
                reach_down -= delta;
                let r = j * nu + i;
                lo[r] = min(self.u_min[i], reach_up);
                hi[r] = max(self.u_max[i], reach_down);
                if lo[r] < self.u_min[i] || hi[r] > self.u_max[i] {
                    relaxed = true;
                }
            }
            if relaxed {
                relaxed_moves = relaxed_moves.max(self.relaxed_count(i, a, b, delta));
            }
        }
        let n = self.n();
        for r in n..n + self.rate_rows {
            let delta = self.rate_max[(r - n) % nu];
            lo[r] = -delta;
            hi[r] = delta;
        }
        self.constrained_outputs(meas.x, meas.y, yc);
        let first_soft = n + self.rate_rows;
        let soft = self.qp.m() - first_soft;
        let (dx, u_prev) = (meas.dx, meas.u_prev);
        if self.output_pattern.is_empty() {
            let rhs = lo[first_soft..].iter_mut().zip(&mut hi[first_soft..]);
            // Zipped slices (no bounds checks); the sums in the order of the pattern's form.
            let gains = self.output_state_gain[..soft * nx]
                .chunks_exact(nx)
                .zip(self.output_input_gain[..soft * nu].chunks_exact(nu));
            for (((e, v), &c), (lo, hi)) in gains.zip(self.output_index).zip(rhs) {
                let c = usize::from(c);
                let mut free = yc[c];
                for (a, b) in e.iter().zip(dx) {
                    free += *a * *b;
                }
                for (a, b) in v.iter().zip(u_prev) {
                    free += *a * *b;
                }
                *lo = self.output_min[c] - free;
                *hi = self.output_max[c] - free;
            }
        } else {
            // The same sums without their exactly zero terms: row r's listed columns and entries
            // are the pattern's cols[ends[r − 1]..ends[r]] and the terms alongside (`new`
            // checked the lists).
            let (ends, cols) = self.output_pattern.split_at(soft);
            let rhs = lo[first_soft..].iter_mut().zip(&mut hi[first_soft..]);
            let mut start = 0;
            for ((&c, (lo, hi)), &end) in self.output_index.iter().zip(rhs).zip(ends) {
                let (c, end) = (usize::from(c), usize::from(end));
                let mut free = yc[c];
                let listed = cols[start..end].iter().zip(&self.output_terms[start..end]);
                for (&k, &g) in listed {
                    let k = usize::from(k);
                    free += g * if k < nx { dx[k] } else { u_prev[k - nx] };
                }
                start = end;
                *lo = self.output_min[c] - free;
                *hi = self.output_max[c] - free;
            }
        }
        Some(relaxed_moves)
    }

    /// Moves (counted from the first) whose box input `i` cannot reach within the rate bound.
    fn relaxed_count(&self, i: usize, a: R, b: R, delta: R) -> u32 {
        let (mut down, mut up) = (a, b);
        let mut count = 0;
        for j in 0..self.nc {
            if j > 0 {
                down -= delta;
                up += delta;
            }
            if down > self.u_max[i] || up < self.u_min[i] {
                count = j as u32 + 1;
            }
        }
        count
    }

    /// The hold move when the measurement is unusable: u(k−1) clamped into the first move's hard
    /// interval, or (u(k−1) itself not finite) zero clamped into the box.
    fn hold(&self, u_prev: &[R], first_move: &mut [R]) {
        let usable = u_prev.len() == self.nu && all_finite(u_prev);
        for i in 0..self.nu.min(first_move.len()) {
            first_move[i] = if usable {
                let (lo, hi) = self.interval(i, u_prev[i]);
                u_prev[i].clamp_to(lo, hi)
            } else {
                R::ZERO.clamp_to(self.u_min[i], self.u_max[i])
            };
        }
    }

    /// Solves the constrained QP of one sample.
    ///
    /// `f` (n) is the QP's linear term in scaled variables, formed as for the box-only QP
    /// (method §2.4.1); `meas` the sample's Δx, x, y and u(k−1). The plan is written to `z` (n,
    /// scaled) and the first move, in physical units, to `first_move` (NU).
    ///
    /// The first move always satisfies the hard bounds exactly, whatever the status: it is the
    /// solver's U₀ clamped into the first move's hard interval (box ∩ rate, or the relaxation
    /// rule's point). With an unusable measurement (wrong length, NaN/∞) nothing is solved, the
    /// status is [`QpStatus::InvalidInput`] and the first move holds u(k−1) clamped into that
    /// interval (`z` holds that move over the horizon).
    ///
    /// Work: m·(NX + NU) for the right-hand sides, the dual solve, and n² + m·n for the report of
    /// a solve that did not converge (a converged one is evaluated by the solve itself).
    pub fn solve<I: Slot>(
        &self,
        f: &[R],
        meas: &MpcMeasurement<'_, R>,
        z: &mut [R],
        first_move: &mut [R],
        work: &mut MpcWork<'_, R, I>,
        settings: &QpSettings<R>,
    ) -> MpcReport<R> {
        self.solve_for_width::<I, 0>(f, meas, z, first_move, work, settings)
    }

    /// [`MpcConstraints::solve`] compiled for QPs whose blocks (or, without blocks, the QP
    /// itself) have `WIDTH` variables, as a caller that knows its data when compiling can say
    /// (the generated firmware); 0 for any. The same operations and results whatever `WIDTH`:
    /// on the board the solve of blocks of that width is compiled for that width alone (blocks
    /// of another width take the general copy), which saves instructions and costs about 7 KB
    /// of flash; hosts compile every small width anyway.
    pub fn solve_for_width<I: Slot, const WIDTH: usize>(
        &self,
        f: &[R],
        meas: &MpcMeasurement<'_, R>,
        z: &mut [R],
        first_move: &mut [R],
        work: &mut MpcWork<'_, R, I>,
        settings: &QpSettings<R>,
    ) -> MpcReport<R> {
        let (n, nu) = (self.n(), self.nu);
        let lengths_ok = f.len() == n
            && z.len() == n
            && first_move.len() == nu
            && meas.dx.len() == self.nx
            && meas.x.len() == self.nx
            && meas.y.len() == self.ny
            && meas.u_prev.len() == nu
            && work.fits(self);
        let finite = lengths_ok
            && all_finite(f)
            && all_finite(meas.dx)
            && all_finite(meas.x)
            && all_finite(meas.y)
            && all_finite(meas.u_prev);
        if !finite {
            self.hold(meas.u_prev, first_move);
            if z.len() == n && first_move.len() == nu {
                for i in 0..n {
                    z[i] = first_move[i % nu] / self.scaling[i];
                }
            }
            let qp = QpReport::<R> {
                status: QpStatus::InvalidInput,
                iterations: 0,
                cost: R::ZERO,
                objective: R::ZERO,
                penalty: R::ZERO,
                hard_violation: R::ZERO,
                soft_violation: R::ZERO,
                active: 0,
                saturated: 0,
            };
            return MpcReport {
                qp,
                relaxed_moves: 0,
            };
        }
        let m = self.m();
        let (lo, rest) = work.rhs.split_at_mut(m);
        let (hi, rest) = rest.split_at_mut(m);
        let yc = &mut rest[..self.nyc];
        let relaxed_moves = self.bounds(meas, lo, hi, yc).unwrap_or(0);
        // Unevaluated: the plan is evaluated below, after the first move's clamp.
        let (mut qp, at_solution) =
            dual::solve_unevaluated::<R, I, WIDTH>(&self.qp, f, lo, hi, z, &mut work.qp, settings);
        if qp.status == QpStatus::InvalidInput {
            // Only reachable through overflow in the right-hand sides.
            self.hold(meas.u_prev, first_move);
            for i in 0..n {
                z[i] = first_move[i % nu] / self.scaling[i];
            }
            return MpcReport { qp, relaxed_moves };
        }
        // The first move is U₀ clamped into its hard interval. A converged plan holds its hard
        // rows to the feasibility tolerance (τ(1 + |bound|) and the slack's round-off), so the
        // clamp moves U₀ by no more than that: the plan stays the solver's point, and the report
        // is the solve's own evaluation of it. A plan cut short
        // (iteration limit, infeasible) takes the clamped move and is evaluated as returned.
        for i in 0..nu {
            let planned = self.scaling[i] * z[i];
            let u0 = planned.clamp_to(lo[i], hi[i]);
            first_move[i] = u0;
            if at_solution.is_none() && u0.to_f64().to_bits() != planned.to_f64().to_bits() {
                z[i] = u0 / self.scaling[i];
            }
        }
        let e = match at_solution {
            Some(e) => e,
            None => dual::evaluate(&self.qp, f, lo, hi, z, work.qp.scratch(n)),
        };
        qp.objective = e.objective;
        qp.penalty = e.penalty;
        qp.cost = e.objective + e.penalty;
        qp.hard_violation = e.hard_violation;
        qp.soft_violation = e.soft_violation;
        MpcReport { qp, relaxed_moves }
    }
}

#[inline(always)]
fn min<R: Real>(a: R, b: R) -> R {
    if b < a {
        b
    } else {
        a
    }
}

#[inline(always)]
fn max<R: Real>(a: R, b: R) -> R {
    if b > a {
        b
    } else {
        a
    }
}

/// One sample's measurement as the constrained QP needs it.
#[derive(Clone, Copy, Debug)]
pub struct MpcMeasurement<'a, R> {
    /// Δx(k) = x(k) − x(k−1) (NX; 0 at a start, method §2.1).
    pub dx: &'a [R],
    /// x(k) (NX), for constrained outputs C_c x; unused when y_c = y.
    pub x: &'a [R],
    /// y(k) (NY).
    pub y: &'a [R],
    /// u(k−1) (NU).
    pub u_prev: &'a [R],
}

/// What one constrained solve did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcReport<R> {
    /// The QP's status, iterations, cost and violations, evaluated at the returned plan: for a
    /// converged solve the solver's point, by the solve's own last pass over the rows (its
    /// applied first move is U₀ clamped into the hard interval, a change no larger than the
    /// feasibility tolerance to which its hard rows hold); for a solve cut short the plan with
    /// that clamped first move. The
    /// cost is ½zᵀHz + fᵀz + Σρ s without the constant c of method §2.3.
    pub qp: QpReport<R>,
    /// Moves, counted from the first, whose box the relaxation rule widened because it was out
    /// of reach at the maximal rate (0 normally).
    pub relaxed_moves: u32,
}

/// Workspace of [`MpcConstraints::solve`]: the right-hand sides and the dual solver's
/// workspace (which keeps the working set for warm starts).
///
/// # Memory
/// [`MpcWork::floats_len`]`(n, m, NYC) = n² + 7n + 2m + NYC` scalars and
/// [`MpcWork::indices_len`]`(n, m) = m + n` `u16` (quadrotor with rate and angle limits,
/// n = 12, m = 60, NYC = 6: 354 floats and 72 indices).
pub struct MpcWork<'a, R, I = u16> {
    rhs: &'a mut [R],
    qp: QpWork<'a, R, I>,
}

impl<'a, R: Real, I: Slot> MpcWork<'a, R, I> {
    /// Scalars needed.
    pub const fn floats_len(n: usize, m: usize, nyc: usize) -> usize {
        QpWork::<R, I>::floats_len(n) + 2 * m + nyc
    }

    /// Indices needed.
    pub const fn indices_len(n: usize, m: usize) -> usize {
        QpWork::<R, I>::indices_len(n, m)
    }

    /// Splits the buffers for `data` (lengths are checked by [`MpcConstraints::solve`], which
    /// refuses a workspace that is too short).
    pub fn new(data: &MpcConstraints<'_, R>, floats: &'a mut [R], indices: &'a mut [I]) -> Self {
        let split = (2 * data.m() + data.nyc).min(floats.len());
        let (rhs, rest) = floats.split_at_mut(split);
        Self {
            rhs,
            qp: QpWork::new(rest, indices),
        }
    }

    /// As [`MpcWork::new`], over buffers that a previous solve left with a working set of
    /// `warm` rows (from [`MpcWork::warm_rows`]): a caller that keeps the indices and the
    /// multipliers between samples but not the wrapper warm-starts from them.
    pub fn resume(
        data: &MpcConstraints<'_, R>,
        floats: &'a mut [R],
        indices: &'a mut [I],
        warm: Option<usize>,
    ) -> Self {
        let mut w = Self::new(data, floats, indices);
        w.qp.resume(warm);
        w
    }

    /// The working set's size after the last solve, `None` before any (see [`MpcWork::resume`]).
    pub fn warm_rows(&self) -> Option<usize> {
        self.qp.warm_rows()
    }

    /// The multipliers of the working set (n; only the first [`MpcWork::warm_rows`] mean
    /// anything): with the indices, what a warm start needs.
    pub fn warm_multipliers(&mut self, n: usize) -> &mut [R] {
        self.qp.warm_multipliers(n)
    }

    /// Forgets the working set (the next solve starts cold).
    pub fn reset(&mut self) {
        self.qp.reset();
    }

    /// The dual solver's workspace (multipliers of the last solve).
    pub fn qp(&self) -> &QpWork<'a, R, I> {
        &self.qp
    }

    /// The right-hand sides of the last solve: (lo, hi), m each.
    pub fn bounds(&self, data: &MpcConstraints<'_, R>) -> (&[R], &[R]) {
        let m = data.m();
        if self.rhs.len() < 2 * m {
            return (&[], &[]);
        }
        (&self.rhs[..m], &self.rhs[m..2 * m])
    }

    fn fits(&self, data: &MpcConstraints<'_, R>) -> bool {
        self.rhs.len() == 2 * data.m() + data.nyc && self.qp.fits(data.n(), data.m())
    }
}
