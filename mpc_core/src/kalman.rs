//! Steady-state Kalman filter, runtime part (no_std, no allocation, f32 or f64).
//!
//! The paper's conclusion notes that a Kalman filter for state estimation fits in the control
//! period beside the solver; this is that filter for a linear model in deviation coordinates
//! about an operating point `(x_op, u_op)` (for the quadrotor: hover, eqs 26–27):
//!
//! ```text
//! prediction:  x⁻(k) = x_op + A (x̂(k−1) − x_op) + B (u(k−1) − u_op)
//! update:      x̂(k)  = x⁻(k) + K (y(k) − C x⁻(k))
//! ```
//!
//! with y measured in absolute units and `C x_op` the output at the operating point (so `y − C x⁻`
//! is the innovation; this holds for any linear output `y = C x`, such as the quadrotor's
//! position/attitude selection). The constant gain K (filter form, NX × NY) is designed offline
//! by `kalman_design` (feature `design`) from the discrete algebraic Riccati equation. Per step the
//! cost is `NX² + NX·NU + 2·NX·NY` multiply-adds. The model may be the plain plant model or the
//! augmented one of eq 7: the runtime only sees matrices.

use crate::fgm::SetupError;
use crate::real::{all_finite, Real};

/// What one [`KalmanData::step`] did. The estimate is never made non-finite.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KalmanStatus {
    /// Prediction and measurement update.
    Updated,
    /// A measurement component was NaN or ±∞: only the prediction was applied.
    MeasurementRejected,
    /// An input component was NaN or ±∞: the estimate was left unchanged (no prediction with a
    /// meaningless input, no update).
    InputRejected,
    /// A slice passed to [`KalmanData::step`] had the wrong length: nothing was changed.
    DimensionMismatch,
}

/// Constant data of the filter: model, gain and operating point, all row-major.
///
/// # Memory
/// Borrows `NX² + NX·NU + 2·NX·NY + NX + NU` scalars (A, B, C, K, x_op, u_op).
#[derive(Clone, Copy, Debug)]
pub struct KalmanData<'a, R> {
    nx: usize,
    nu: usize,
    ny: usize,
    a: &'a [R],
    b: &'a [R],
    c: &'a [R],
    gain: &'a [R],
    x_op: &'a [R],
    u_op: &'a [R],
}

/// The parts of a [`KalmanData`], as plain slices (row-major).
#[derive(Clone, Copy, Debug)]
pub struct KalmanParts<'a, R> {
    /// States NX.
    pub nx: usize,
    /// Inputs NU.
    pub nu: usize,
    /// Outputs NY.
    pub ny: usize,
    /// Discrete state matrix A, NX × NX.
    pub a: &'a [R],
    /// Discrete input matrix B, NX × NU.
    pub b: &'a [R],
    /// Output matrix C, NY × NX.
    pub c: &'a [R],
    /// Steady-state filter gain K, NX × NY.
    pub gain: &'a [R],
    /// State at the operating point, NX.
    pub x_op: &'a [R],
    /// Input at the operating point, NU.
    pub u_op: &'a [R],
}

fn check_len<R>(s: &[R], len: usize, what: &'static str) -> Result<(), SetupError> {
    if s.len() == len {
        Ok(())
    } else {
        Err(SetupError::Dimension(what))
    }
}

/// `out = m · v` for a row-major `m` with `v.len()` columns.
fn mat_vec<R: Real>(m: &[R], v: &[R], out: &mut [R]) {
    let cols = v.len();
    for (row, o) in m.chunks_exact(cols).zip(out.iter_mut()) {
        let mut acc = R::ZERO;
        for (&mij, &vj) in row.iter().zip(v) {
            acc += mij * vj;
        }
        *o = acc;
    }
}

impl<'a, R: Real> KalmanData<'a, R> {
    /// Checks and wraps the parts.
    ///
    /// # Errors
    /// [`SetupError::Dimension`] naming the first slice whose length does not fit the dimensions
    /// (or a zero dimension), [`SetupError::Value`] naming the first slice with a non-finite
    /// entry.
    pub fn new(p: KalmanParts<'a, R>) -> Result<Self, SetupError> {
        if p.nx == 0 || p.nu == 0 || p.ny == 0 {
            return Err(SetupError::Dimension("NX, NU and NY must all be ≥ 1"));
        }
        check_len(p.a, p.nx * p.nx, "A must be NX × NX")?;
        check_len(p.b, p.nx * p.nu, "B must be NX × NU")?;
        check_len(p.c, p.ny * p.nx, "C must be NY × NX")?;
        check_len(p.gain, p.nx * p.ny, "K must be NX × NY")?;
        check_len(p.x_op, p.nx, "x_op must have NX entries")?;
        check_len(p.u_op, p.nu, "u_op must have NU entries")?;
        for (s, what) in [
            (p.a, "A is not finite"),
            (p.b, "B is not finite"),
            (p.c, "C is not finite"),
            (p.gain, "K is not finite"),
            (p.x_op, "x_op is not finite"),
            (p.u_op, "u_op is not finite"),
        ] {
            if !all_finite(s) {
                return Err(SetupError::Value(what));
            }
        }
        Ok(Self {
            nx: p.nx,
            nu: p.nu,
            ny: p.ny,
            a: p.a,
            b: p.b,
            c: p.c,
            gain: p.gain,
            x_op: p.x_op,
            u_op: p.u_op,
        })
    }

    /// States NX.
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

    /// Length of the `work` slice that [`Self::step`] needs: `2·NX + NU + NY`.
    pub fn work_len(&self) -> usize {
        2 * self.nx + self.nu + self.ny
    }

    /// One filter step: predict with the input `u_prev` applied over the last sample, then
    /// correct with the measurement `y` taken now; `estimate` (NX) is x̂(k−1) on entry and x̂(k) on
    /// return.
    ///
    /// `work` must have [`Self::work_len`] entries; on return its first NX entries hold the
    /// prior x⁻(k) and the NY entries from `2·NX + NU` on the innovation `y − C x⁻` (zero unless
    /// [`KalmanStatus::Updated`]).
    ///
    /// Never panics; see [`KalmanStatus`] for non-finite data and wrong lengths.
    pub fn step(&self, estimate: &mut [R], u_prev: &[R], y: &[R], work: &mut [R]) -> KalmanStatus {
        let (nx, nu, ny) = (self.nx, self.nu, self.ny);
        if estimate.len() != nx
            || u_prev.len() != nu
            || y.len() != ny
            || work.len() != self.work_len()
        {
            return KalmanStatus::DimensionMismatch;
        }
        if !all_finite(u_prev) {
            return KalmanStatus::InputRejected;
        }
        let (prior, rest) = work.split_at_mut(nx);
        let (dx, rest) = rest.split_at_mut(nx);
        let (du, innovation) = rest.split_at_mut(nu);
        for ((d, &e), &o) in dx.iter_mut().zip(estimate.iter()).zip(self.x_op) {
            *d = e - o;
        }
        for ((d, &u), &o) in du.iter_mut().zip(u_prev).zip(self.u_op) {
            *d = u - o;
        }
        // prior = x_op + A dx + B du
        mat_vec(self.a, dx, prior);
        for ((p, row), &o) in prior.iter_mut().zip(self.b.chunks_exact(nu)).zip(self.x_op) {
            let mut acc = *p;
            for (&bij, &dj) in row.iter().zip(du.iter()) {
                acc += bij * dj;
            }
            *p = acc + o;
        }
        if !all_finite(y) {
            innovation.iter_mut().for_each(|v| *v = R::ZERO);
            estimate.copy_from_slice(prior);
            return KalmanStatus::MeasurementRejected;
        }
        mat_vec(self.c, prior, innovation);
        for (i, &yi) in innovation.iter_mut().zip(y) {
            *i = yi - *i;
        }
        mat_vec(self.gain, innovation, estimate);
        for (e, &p) in estimate.iter_mut().zip(prior.iter()) {
            *e += p;
        }
        KalmanStatus::Updated
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ONE: [f64; 1] = [1.0];
    const HALF: [f64; 1] = [0.5];
    const X_OP: [f64; 1] = [2.0];

    /// Scalar random walk x(k+1) = x(k) + u(k), y = x, gain 0.5 and operating point x = 2, u = 1.
    fn parts() -> KalmanParts<'static, f64> {
        KalmanParts {
            nx: 1,
            nu: 1,
            ny: 1,
            a: &ONE,
            b: &ONE,
            c: &ONE,
            gain: &HALF,
            x_op: &X_OP,
            u_op: &ONE,
        }
    }

    #[test]
    fn scalar_step_is_the_formula() {
        let data = KalmanData::new(parts()).unwrap();
        let mut work = [0.0; 4];
        let mut x = [3.0];
        // prior = 2 + (3 − 2) + (1.5 − 1) = 3.5; update 3.5 + 0.5 (4.5 − 3.5) = 4.
        assert_eq!(
            data.step(&mut x, &[1.5], &[4.5], &mut work),
            KalmanStatus::Updated
        );
        assert_eq!(x, [4.0]);
        assert_eq!(
            data.step(&mut x, &[1.0], &[f64::NAN], &mut work),
            KalmanStatus::MeasurementRejected
        );
        assert_eq!(x, [4.0]);
        assert_eq!(
            data.step(&mut x, &[f64::INFINITY], &[4.0], &mut work),
            KalmanStatus::InputRejected
        );
        assert_eq!(x, [4.0]);
        assert_eq!(
            data.step(&mut x, &[1.0], &[4.0], &mut [0.0; 3]),
            KalmanStatus::DimensionMismatch
        );
        assert_eq!(x, [4.0]);
    }

    #[test]
    fn setup_errors_name_the_slice() {
        let parts = parts();
        let bad_gain = [0.5, 0.5];
        assert_eq!(
            KalmanData::new(KalmanParts {
                gain: &bad_gain,
                ..parts
            })
            .err(),
            Some(SetupError::Dimension("K must be NX × NY"))
        );
        let nan = [f64::NAN];
        assert_eq!(
            KalmanData::new(KalmanParts { a: &nan, ..parts }).err(),
            Some(SetupError::Value("A is not finite"))
        );
        let data32 = KalmanData::<f32>::new(KalmanParts {
            nx: 1,
            nu: 1,
            ny: 1,
            a: &[1.0],
            b: &[1.0],
            c: &[1.0],
            gain: &[0.5],
            x_op: &[2.0],
            u_op: &[1.0],
        })
        .unwrap();
        let mut x = [3.0f32];
        data32.step(&mut x, &[1.5], &[4.5], &mut [0.0; 4]);
        assert_eq!(x, [4.0]);
    }
}
