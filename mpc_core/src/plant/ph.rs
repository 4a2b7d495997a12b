//! pH neutralisation CSTR of the paper's Section VI (eqs 41–45, Table 1; method §3.2).
//!
//! States `x = [x1, x2, x3] = [[A⁻], [B⁺], [X⁻]]` in mol/L (eq 41); input `u = qB`, the base flow
//! in L/min; output pH. Dynamics (eqs 42–44):
//!
//! ```text
//! ẋ1 = qA/V (x1i − x1) − qB/V x1
//! ẋ2 = −qA/V x2 + qB/V (x2i − x2)
//! ẋ3 = −qA/V x3 + qB/V (x3i − x3)
//! ```
//!
//! **Time unit: the minute.** With flows in L/min and V in L, [`PhParams::rhs`] is a derivative
//! per minute. Functions that take a duration say so in their name (`_min` or `_s`); the sample
//! time Ts = 30 s is 0.5 min ([`PhParams::sample_time_min`]).
//!
//! Output (eq 45, with the minus sign the paper drops): h = [H⁺] is the unique root of the charge
//! balance `r(h) = h + x2 + x3 − x1 − Kw/h − x3/(1 + Kx h/Kw) = 0`, and pH = −log10 h. Since
//! `r'(h) = 1 + Kw/h² + x3 (Kx/Kw)/(1 + Kx h/Kw)² > 0` for x3 ≥ 0, the root is unique; it is
//! found by bracketing in ln h and a safeguarded Newton iteration ([`PhParams::solve_hydrogen`]).
//!
//! For a held qB the ODE is linear in x with the same rate (qA + qB)/V in every component, so
//! `x(t) = x_ss + e^{−(qA+qB) t/V} (x0 − x_ss)` exactly ([`PhParams::exact_solution_min`]).

/// Number of states.
pub const NX: usize = 3;

/// Largest number of iterations of the safeguarded Newton solve of eq 45; bisection alone
/// needs at most about 60 from the initial bracket, so this is never reached for finite data.
const MAX_SOLVE_ITERATIONS: usize = 200;

/// Convergence tolerance of the solve in ln h: a relative error of 1e-14 in h, i.e. ~4e-15 in pH.
const LN_H_TOL: f64 = 1e-14;

/// Parameters of the pH CSTR (Table 1 and method §3.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhParams {
    /// Acid inlet concentration x1i, mol/L.
    pub acid_inlet: f64,
    /// Base inlet concentration x2i, mol/L.
    pub base_inlet: f64,
    /// Buffer inlet concentration x3i, mol/L (the buffer enters with the base stream).
    pub buffer_inlet: f64,
    /// Buffer dissociation constant Kx, mol/L.
    pub kx: f64,
    /// Water dissociation constant Kw, mol²/L².
    pub kw: f64,
    /// Reactor volume V, L.
    pub volume: f64,
    /// Acid flow qA, L/min (omitted by the paper; method §3.2 fixes 1 L/min).
    pub acid_flow: f64,
    /// Lower bound of the base flow qB, L/min.
    pub base_flow_min: f64,
    /// Upper bound of the base flow qB, L/min.
    pub base_flow_max: f64,
    /// Controller sample time Ts, s.
    pub sample_time_s: f64,
}

impl Default for PhParams {
    /// The values of Table 1 and method §3.2.
    fn default() -> Self {
        Self {
            acid_inlet: 1.2e-3,
            base_inlet: 2.0e-3,
            buffer_inlet: 2.5e-3,
            kx: 1e-7,
            kw: 1e-14,
            volume: 2.5,
            acid_flow: 1.0,
            base_flow_min: 0.0,
            base_flow_max: 0.5,
            sample_time_s: 30.0,
        }
    }
}

/// Converts a duration in seconds to the ODE's time unit, minutes.
pub fn minutes_from_seconds(seconds: f64) -> f64 {
    seconds / 60.0
}

impl PhParams {
    /// Sample time Ts in the ODE's unit, minutes (30 s = 0.5 min).
    pub fn sample_time_min(&self) -> f64 {
        minutes_from_seconds(self.sample_time_s)
    }

    /// Clamps qB into `[base_flow_min, base_flow_max]`. NaN is returned unchanged.
    pub fn clamp_base_flow(&self, qb: f64) -> f64 {
        if qb < self.base_flow_min {
            self.base_flow_min
        } else if qb > self.base_flow_max {
            self.base_flow_max
        } else {
            qb
        }
    }

    /// Right-hand side of eqs 42–44, mol/(L·min). NaN propagates.
    pub fn rhs(&self, x: &[f64; NX], qb: f64) -> [f64; NX] {
        let (qa, v) = (self.acid_flow, self.volume);
        [
            qa / v * (self.acid_inlet - x[0]) - qb / v * x[0],
            -qa / v * x[1] + qb / v * (self.base_inlet - x[1]),
            -qa / v * x[2] + qb / v * (self.buffer_inlet - x[2]),
        ]
    }

    /// State Jacobian ∂f/∂x of eqs 42–44, per minute: `−(qA + qB)/V · I`.
    pub fn jacobian_state(&self, qb: f64) -> [[f64; NX]; NX] {
        let d = -(self.acid_flow + qb) / self.volume;
        [[d, 0.0, 0.0], [0.0, d, 0.0], [0.0, 0.0, d]]
    }

    /// Input Jacobian ∂f/∂qB of eqs 42–44 at `x`, mol/L per L (per minute per L/min).
    pub fn jacobian_input(&self, x: &[f64; NX]) -> [f64; NX] {
        let v = self.volume;
        [
            -x[0] / v,
            (self.base_inlet - x[1]) / v,
            (self.buffer_inlet - x[2]) / v,
        ]
    }

    /// Charge-balance residual `r(h)` of eq 45 at concentrations `x` and [H⁺] = h > 0, mol/L.
    pub fn charge_balance(&self, x: &[f64; NX], h: f64) -> f64 {
        let ratio = self.kx / self.kw;
        h + x[1] + x[2] - x[0] - self.kw / h - x[2] / (1.0 + ratio * h)
    }

    /// Derivative `∂r/∂h` of the charge balance (positive for x3 ≥ 0).
    fn charge_balance_slope(&self, x: &[f64; NX], h: f64) -> f64 {
        let ratio = self.kx / self.kw;
        let d = 1.0 + ratio * h;
        1.0 + self.kw / (h * h) + x[2] * ratio / (d * d)
    }

    /// Hydrogen-ion concentration h = [H⁺] (mol/L) solving eq 45 for the concentrations `x`.
    ///
    /// Method: bracket the root in t = ln h (start from pH 16 … −2 and widen by decades while the
    /// residual has the wrong sign), then iterate Newton steps in t, falling back to bisection
    /// whenever a Newton step leaves the current bracket. Converges to a relative error of about
    /// 1e-14 in h whatever the pH (tested from pH −1 to 15).
    ///
    /// Returns `None` if any concentration or parameter is non-finite, or if no sign change is
    /// found (only for absurd data, e.g. concentrations beyond 1e150 mol/L or a negative x3 large
    /// enough to make r non-monotone without a root). Never panics.
    pub fn solve_hydrogen(&self, x: &[f64; NX]) -> Option<f64> {
        if !x.iter().all(|v| v.is_finite()) || !self.kw.is_finite() || !self.kx.is_finite() {
            return None;
        }
        let r = |t: f64| self.charge_balance(x, libm::exp(t));
        let decade = core::f64::consts::LN_10;
        let (mut lo, mut hi) = (-16.0 * decade, 2.0 * decade);
        // exp(±700) stays finite; 30 decades per side covers any concentration up to 1e150.
        let mut widen = 0;
        while r(lo) > 0.0 {
            lo -= 10.0 * decade;
            widen += 1;
            if widen > 30 || lo < -700.0 {
                return None;
            }
        }
        widen = 0;
        while r(hi) < 0.0 {
            hi += 10.0 * decade;
            widen += 1;
            if widen > 30 || hi > 700.0 {
                return None;
            }
        }
        let mut t = 0.5 * (lo + hi);
        for _ in 0..MAX_SOLVE_ITERATIONS {
            let h = libm::exp(t);
            let value = self.charge_balance(x, h);
            if value == 0.0 {
                return Some(h);
            }
            if value > 0.0 {
                hi = t;
            } else {
                lo = t;
            }
            // dr/dt = h dr/dh.
            let slope = h * self.charge_balance_slope(x, h);
            let newton = t - value / slope;
            let next = if newton > lo && newton < hi && newton.is_finite() {
                newton
            } else {
                0.5 * (lo + hi)
            };
            let step = next - t;
            t = next;
            if step.abs() <= LN_H_TOL || hi - lo <= LN_H_TOL {
                return Some(libm::exp(t));
            }
        }
        Some(libm::exp(t))
    }

    /// pH = −log10 h of the concentrations `x` (eq 45). `None` exactly when
    /// [`Self::solve_hydrogen`] is `None` (non-finite input).
    pub fn ph(&self, x: &[f64; NX]) -> Option<f64> {
        self.solve_hydrogen(x).map(|h| -libm::log10(h))
    }

    /// pH and its gradient ∂pH/∂x (L/mol) at `x`, by the implicit function theorem on eq 45:
    /// `∂h/∂xᵢ = −(∂r/∂xᵢ)/(∂r/∂h)` and `∂pH/∂xᵢ = −(∂h/∂xᵢ)/(h ln 10)`, with
    /// `∂r/∂x = [−1, 1, 1 − 1/(1 + Kx h/Kw)]`. This row is the output matrix C of a local
    /// linearisation. `None` for non-finite input.
    pub fn ph_and_gradient(&self, x: &[f64; NX]) -> Option<(f64, [f64; NX])> {
        let h = self.solve_hydrogen(x)?;
        let ratio = self.kx / self.kw;
        let dr_dx = [-1.0, 1.0, 1.0 - 1.0 / (1.0 + ratio * h)];
        let scale = 1.0 / (h * core::f64::consts::LN_10 * self.charge_balance_slope(x, h));
        Some((
            -libm::log10(h),
            [dr_dx[0] * scale, dr_dx[1] * scale, dr_dx[2] * scale],
        ))
    }

    /// Steady state for a held base flow qB (L/min), closed form of eqs 42–44 with ẋ = 0:
    /// `x_ss = [qA x1i, qB x2i, qB x3i]/(qA + qB)`. `None` if qB is non-finite or qA + qB ≤ 0.
    pub fn steady_state(&self, qb: f64) -> Option<[f64; NX]> {
        let q = self.acid_flow + qb;
        if !qb.is_finite() || q <= 0.0 || !q.is_finite() {
            return None;
        }
        Some([
            self.acid_flow * self.acid_inlet / q,
            qb * self.base_inlet / q,
            qb * self.buffer_inlet / q,
        ])
    }

    /// Titration curve: steady-state pH for a held qB (L/min). method §3.2 values: qB = 0 → 2.921,
    /// 0.25 → 4.216, 0.5 → 7.718.
    pub fn titration(&self, qb: f64) -> Option<f64> {
        self.ph(&self.steady_state(qb)?)
    }

    /// Steady-state gain dpH/dqB of the titration curve (pH per L/min), analytic:
    /// `∂pH/∂x · dx_ss/dqB` with `dx_ss/dqB = [−qA x1i, qA x2i, qA x3i]/(qA + qB)²`.
    /// method §3.2: peak ≈ 107 near qB = 0.267.
    pub fn steady_state_gain(&self, qb: f64) -> Option<f64> {
        let x = self.steady_state(qb)?;
        let (_, grad) = self.ph_and_gradient(&x)?;
        let q = self.acid_flow + qb;
        let k = self.acid_flow / (q * q);
        let dx = [
            -k * self.acid_inlet,
            k * self.base_inlet,
            k * self.buffer_inlet,
        ];
        Some(grad[0] * dx[0] + grad[1] * dx[1] + grad[2] * dx[2])
    }

    /// Base flow qB (L/min) whose steady state has the given pH, searched in
    /// `[base_flow_min, base_flow_max]` by bisection (the titration curve is increasing).
    /// `None` if the target is non-finite or outside the range's pH values.
    pub fn base_flow_for_ph(&self, target_ph: f64) -> Option<f64> {
        if !target_ph.is_finite() {
            return None;
        }
        let (mut lo, mut hi) = (self.base_flow_min, self.base_flow_max);
        let (ph_lo, ph_hi) = (self.titration(lo)?, self.titration(hi)?);
        if target_ph < ph_lo || target_ph > ph_hi {
            return None;
        }
        // 60 halvings of a 0.5 L/min interval reach ~4e-19 L/min, below f64 resolution.
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.titration(mid)? < target_ph {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(0.5 * (lo + hi))
    }

    /// Exact solution of eqs 42–44 after `t_min` minutes with qB held: every component relaxes
    /// to the steady state with the rate (qA + qB)/V, `x(t) = x_ss + e^{−(qA+qB) t/V}(x0 − x_ss)`.
    ///
    /// Returns `None` if qB or t is non-finite or qA + qB ≤ 0.
    pub fn exact_solution_min(&self, x0: &[f64; NX], qb: f64, t_min: f64) -> Option<[f64; NX]> {
        if !t_min.is_finite() {
            return None;
        }
        let xss = self.steady_state(qb)?;
        let decay = libm::exp(-(self.acid_flow + qb) * t_min / self.volume);
        Some(core::array::from_fn(|i| xss[i] + decay * (x0[i] - xss[i])))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn titration_values_of_spec() {
        let p = PhParams::default();
        let table = [
            (0.0, 2.921),
            (0.10, 3.166),
            (0.20, 3.602),
            (0.25, 4.216),
            (0.30, 6.400),
            (0.35, 6.875),
            (0.40, 7.176),
            (0.50, 7.718),
        ];
        for (qb, expected) in table {
            let ph = p.titration(qb).unwrap();
            // method §3.2 prints 3 decimals: agreement to 3 decimals means rounding gives the same value.
            assert!(
                (ph - expected).abs() <= 5e-4,
                "qB={qb}: pH {ph} vs {expected}"
            );
        }
    }

    #[test]
    fn peak_gain_and_neutral_point() {
        let p = PhParams::default();
        let (mut best, mut best_q) = (0.0, 0.0);
        for i in 0..=5000 {
            let qb = 1e-4 * i as f64;
            let g = p.steady_state_gain(qb).unwrap();
            if g > best {
                best = g;
                best_q = qb;
            }
        }
        // method §3.2 gives "≈ 107 near 0.267" (3 digits): grid step 1e-4 L/min resolves the peak.
        assert!((best - 107.0).abs() < 0.5, "peak gain {best}");
        assert!((best_q - 0.267).abs() < 1e-3, "peak at {best_q}");
        let q7 = p.base_flow_for_ph(7.0).unwrap();
        assert!((q7 - 0.369).abs() < 5e-4, "pH 7 at {q7}");
    }

    #[test]
    fn gain_matches_finite_difference_of_titration() {
        let p = PhParams::default();
        for qb in [0.01, 0.1, 0.25, 0.267, 0.3, 0.369, 0.45] {
            let d = 1e-6;
            let fd = (p.titration(qb + d).unwrap() - p.titration(qb - d).unwrap()) / (2.0 * d);
            let g = p.steady_state_gain(qb).unwrap();
            // Truncation ~ d² pH''' ≲ 1e-5 at the steep part (pH''' ~ 1e7); relative 1e-6.
            assert!(
                (fd - g).abs() <= 1e-6 * g.abs() + 1e-6,
                "qB={qb}: {g} vs {fd}"
            );
        }
    }

    #[test]
    fn ph_gradient_matches_central_differences() {
        let p = PhParams::default();
        let points = [
            p.steady_state(0.0).unwrap(),
            p.steady_state(0.267).unwrap(),
            p.steady_state(0.369).unwrap(),
            p.steady_state(0.5).unwrap(),
            [1e-3, 1.5e-3, 0.5e-3],
            [2e-4, 1e-4, 3e-3],
        ];
        for x in points {
            let (ph, grad) = p.ph_and_gradient(&x).unwrap();
            for j in 0..NX {
                // Steps of 1e-9 mol/L (≈1e-6 of the concentrations): the pH is smooth on that
                // scale even at the steep part (curvature scale ≈ 1e-5 mol/L).
                let d = 1e-9;
                let (mut xp, mut xm) = (x, x);
                xp[j] += d;
                xm[j] -= d;
                let fd = (p.ph(&xp).unwrap() - p.ph(&xm).unwrap()) / (2.0 * d);
                // Rounding of the pH (~1e-15) over 2d gives ~1e-6 absolute; relative 1e-5.
                assert!(
                    (fd - grad[j]).abs() <= 1e-5 * grad[j].abs() + 1e-5,
                    "pH {ph}, x{j}: {} vs {fd}",
                    grad[j]
                );
            }
        }
    }

    #[test]
    fn rhs_jacobians_match_central_differences() {
        let p = PhParams::default();
        for (x, qb) in [
            ([1e-3, 5e-4, 6e-4], 0.2),
            ([0.0, 0.0, 0.0], 0.0),
            ([1.2e-3, 2e-3, 2.5e-3], 0.5),
        ] {
            let a = p.jacobian_state(qb);
            let b = p.jacobian_input(&x);
            let d = 1e-6;
            for j in 0..NX {
                let (mut xp, mut xm) = (x, x);
                xp[j] += d;
                xm[j] -= d;
                let (fp, fm) = (p.rhs(&xp, qb), p.rhs(&xm, qb));
                for i in 0..NX {
                    // The RHS is affine in x: only rounding (~1e-19/1e-6) remains.
                    assert!(((fp[i] - fm[i]) / (2.0 * d) - a[i][j]).abs() <= 1e-10);
                }
            }
            let (fp, fm) = (p.rhs(&x, qb + 1e-6), p.rhs(&x, qb - 1e-6));
            for i in 0..NX {
                // Affine in qB as well.
                assert!(((fp[i] - fm[i]) / 2e-6 - b[i]).abs() <= 1e-10);
            }
        }
    }

    /// Builds concentrations whose charge balance has the root `h`, solving eq 45 for x2 (or
    /// for x1 when the required x2 would be negative).
    fn concentrations_for(p: &PhParams, h: f64, x1: f64, x3: f64) -> [f64; NX] {
        let ratio = p.kx / p.kw;
        let x2 = x1 - h + p.kw / h + x3 / (1.0 + ratio * h) - x3;
        if x2 >= 0.0 {
            [x1, x2, x3]
        } else {
            let x1 = h + x3 - p.kw / h - x3 / (1.0 + ratio * h);
            [x1, 0.0, x3]
        }
    }

    #[test]
    fn ph_round_trip_over_full_range_and_extreme_concentrations() {
        let p = PhParams::default();
        for &x3 in &[0.0, 1e-6, 2.5e-3, 1.0, 10.0] {
            for &x1 in &[0.0, 1e-8, 1.2e-3, 1.0, 10.0] {
                for k in 0..=160 {
                    let ph = -1.0 + 0.1 * k as f64;
                    let h = libm::pow(10.0, -ph);
                    let x = concentrations_for(&p, h, x1, x3);
                    let got = p.solve_hydrogen(&x).unwrap();
                    // The root is only defined to the rounding of r's terms divided by the
                    // slope: eps·Σ|terms|/(h r'(h)) relative; 8× that plus 1e-13 for the solve.
                    let terms = h + x[0] + x[1] + x[2] + p.kw / h + x[2];
                    let cond = terms / (h * p.charge_balance_slope(&x, h));
                    let tol = 1e-13 + 8.0 * f64::EPSILON * cond;
                    assert!(
                        ((got - h) / h).abs() <= tol,
                        "pH {ph} x={x:?}: {got} vs {h} (tol {tol})"
                    );
                }
            }
        }
    }

    #[test]
    fn non_finite_concentrations_give_none() {
        let p = PhParams::default();
        assert!(p.ph(&[f64::NAN, 0.0, 0.0]).is_none());
        assert!(p.ph(&[0.0, f64::INFINITY, 0.0]).is_none());
        assert!(p.ph_and_gradient(&[0.0, 0.0, f64::NEG_INFINITY]).is_none());
        assert!(p.steady_state(f64::NAN).is_none());
        assert!(p.steady_state(-1.0).is_none());
        assert!(p.base_flow_for_ph(f64::NAN).is_none());
        assert!(p.base_flow_for_ph(12.0).is_none());
    }

    #[test]
    fn pure_water_is_neutral() {
        let p = PhParams::default();
        let ph = p.ph(&[0.0, 0.0, 0.0]).unwrap();
        // h = sqrt(Kw) exactly; the solve's 1e-14 relative tolerance in h.
        assert!((ph - 7.0).abs() < 1e-13, "{ph}");
    }

    #[test]
    fn exact_solution_satisfies_ode() {
        let p = PhParams::default();
        let x0 = [1.2e-3, 0.0, 0.0];
        let qb = 0.3;
        let t = 0.37;
        let d = 1e-5;
        let xp = p.exact_solution_min(&x0, qb, t + d).unwrap();
        let xm = p.exact_solution_min(&x0, qb, t - d).unwrap();
        let x = p.exact_solution_min(&x0, qb, t).unwrap();
        let f = p.rhs(&x, qb);
        for i in 0..NX {
            // Central difference error ~ d² |x'''| ≈ 1e-10 · 1e-3 · (0.52)³; rounding 1e-19/1e-5.
            assert!(((xp[i] - xm[i]) / (2.0 * d) - f[i]).abs() <= 1e-12);
        }
        assert_eq!(p.exact_solution_min(&x0, qb, 0.0).unwrap(), x0);
        assert_eq!(p.sample_time_min(), 0.5);
    }
}
