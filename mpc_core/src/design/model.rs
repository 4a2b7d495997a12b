//! Discrete-time models: zero-order-hold discretisation and the velocity-form augmentation.

use nalgebra::DMatrix;

/// A discrete-time linear model x(k+1) = A x(k) + B u(k), y(k) = C x(k) (paper eq. 5).
#[derive(Clone, Debug, PartialEq)]
pub struct DiscreteModel {
    /// State matrix A (NX × NX).
    pub a: DMatrix<f64>,
    /// Input matrix B (NX × NU).
    pub b: DMatrix<f64>,
    /// Output matrix C (NY × NX).
    pub c: DMatrix<f64>,
}

impl DiscreteModel {
    /// Plant states NX.
    pub fn nx(&self) -> usize {
        self.a.nrows()
    }
    /// Inputs NU.
    pub fn nu(&self) -> usize {
        self.b.ncols()
    }
    /// Outputs NY.
    pub fn ny(&self) -> usize {
        self.c.nrows()
    }

    /// The velocity-form model of eqs. 6–7: state x̃ = [Δx; y], input Δu,
    /// `Ã = [[A, 0], [C A, I]]`, `B̃ = [[B], [C B]]`, `C̃ = [0, I]`.
    pub fn augmented(&self) -> DiscreteModel {
        let (nx, nu, ny) = (self.nx(), self.nu(), self.ny());
        let mut a = DMatrix::zeros(nx + ny, nx + ny);
        a.view_mut((0, 0), (nx, nx)).copy_from(&self.a);
        a.view_mut((nx, 0), (ny, nx))
            .copy_from(&(&self.c * &self.a));
        a.view_mut((nx, nx), (ny, ny)).fill_with_identity();
        let mut b = DMatrix::zeros(nx + ny, nu);
        b.view_mut((0, 0), (nx, nu)).copy_from(&self.b);
        b.view_mut((nx, 0), (ny, nu))
            .copy_from(&(&self.c * &self.b));
        let mut c = DMatrix::zeros(ny, nx + ny);
        c.view_mut((0, nx), (ny, ny)).fill_with_identity();
        DiscreteModel { a, b, c }
    }
}

/// Zero-order-hold discretisation of ẋ = A x + B u at sample time `ts`:
/// [[Ad, Bd], [0, I]] = exp([[A, B], [0, 0]] · ts) (matrix exponential, not Euler).
pub fn discretise_zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    ts: f64,
) -> DiscreteModel {
    let (nx, nu) = (a.nrows(), b.ncols());
    let mut m = DMatrix::zeros(nx + nu, nx + nu);
    m.view_mut((0, 0), (nx, nx)).copy_from(&(a * ts));
    m.view_mut((0, nx), (nx, nu)).copy_from(&(b * ts));
    let e = expm(&m);
    DiscreteModel {
        a: e.view((0, 0), (nx, nx)).into_owned(),
        b: e.view((0, nx), (nx, nu)).into_owned(),
        c: c.clone(),
    }
}

/// Matrix exponential by scaling and squaring with a Taylor series.
///
/// The matrix is scaled by 2⁻ˢ until its 1-norm is below ½; 30 Taylor terms then bound the
/// truncation error by (½)³⁰/30! ≈ 1e-42 relative, far under f64 round-off, and s squarings
/// follow. Adequate for the small, moderately scaled matrices of MPC design.
pub fn expm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    let norm = (0..n)
        .map(|j| m.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.5 {
        scale *= 0.5;
        squarings += 1;
    }
    let x = m * scale;
    let mut term = DMatrix::identity(n, n);
    let mut sum = DMatrix::identity(n, n);
    for k in 1..=30 {
        term = &term * &x / k as f64;
        sum += &term;
    }
    for _ in 0..squarings {
        sum = &sum * &sum;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_of_rotation_generator_is_rotation() {
        let t = 1.3_f64;
        let m = DMatrix::from_row_slice(2, 2, &[0.0, -t, t, 0.0]);
        let e = expm(&m);
        let expected = DMatrix::from_row_slice(2, 2, &[t.cos(), -t.sin(), t.sin(), t.cos()]);
        // Scaling and squaring loses a few ulps per squaring; 1e-14 is ~50 ulps.
        assert!((e - expected).abs().max() < 1e-14);
    }

    #[test]
    fn zoh_of_double_integrator_is_exact() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let ts = 0.05;
        let d = discretise_zoh(&a, &b, &c, ts);
        let ad = DMatrix::from_row_slice(2, 2, &[1.0, ts, 0.0, 1.0]);
        let bd = DMatrix::from_row_slice(2, 1, &[ts * ts / 2.0, ts]);
        assert!((d.a - ad).abs().max() < 1e-15);
        assert!((d.b - bd).abs().max() < 1e-15);
    }

    #[test]
    fn zoh_of_first_order_lag_matches_closed_form() {
        let (p, ts) = (-0.7, 0.3);
        let d = discretise_zoh(
            &DMatrix::from_element(1, 1, p),
            &DMatrix::from_element(1, 1, 2.0),
            &DMatrix::from_element(1, 1, 1.0),
            ts,
        );
        let ad = (p * ts).exp();
        assert!((d.a[(0, 0)] - ad).abs() < 1e-15);
        assert!((d.b[(0, 0)] - 2.0 * (ad - 1.0) / p).abs() < 1e-15);
    }
}
