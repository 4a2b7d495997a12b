//! The condensed predictor Y = K x̃ + L ΔU (eqs. 8–12, corrected in method §2.2).

use super::model::DiscreteModel;
use nalgebra::DMatrix;

/// K = [C̃Ã; C̃Ã²; …; C̃Ã^Np] and L with block (i, j) = C̃ Ã^(i−j) B̃ for i ≥ j (i = 1..Np,
/// j = 1..Nc), for the augmented model `aug` (Δu = 0 after Nc, i.e. the input is held).
///
/// Returns `(K, L)` of sizes (Np·NY × NX̃) and (Np·NY × Nc·NU).
pub fn prediction_matrices(
    aug: &DiscreteModel,
    np: usize,
    nc: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (nxa, nu, ny) = (aug.nx(), aug.nu(), aug.ny());
    let mut k = DMatrix::zeros(np * ny, nxa);
    let mut l = DMatrix::zeros(np * ny, nc * nu);
    // markov[m] = C̃ Ã^m B̃.
    let mut power = DMatrix::<f64>::identity(nxa, nxa);
    let mut markov = Vec::with_capacity(np);
    for i in 0..np {
        markov.push(&aug.c * &power * &aug.b);
        power = &aug.a * power;
        k.view_mut((i * ny, 0), (ny, nxa))
            .copy_from(&(&aug.c * &power));
    }
    for i in 0..np {
        for j in 0..nc.min(i + 1) {
            l.view_mut((i * ny, j * nu), (ny, nu))
                .copy_from(&markov[i - j]);
        }
    }
    (k, l)
}

/// The paper's input matrix of eqs. 11–12 in absolute moves U, built from the original
/// (non-augmented) A, B, C: L₁ block (i, j) = C A^(i−j) B; in L₂ the last column sums the held
/// input, C (Σ_{m=0}^{i−Nc} A^m) B.
pub fn paper_input_matrix(model: &DiscreteModel, np: usize, nc: usize) -> DMatrix<f64> {
    let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
    let mut markov = Vec::with_capacity(np);
    let mut power = DMatrix::<f64>::identity(nx, nx);
    for _ in 0..np {
        markov.push(&model.c * &power * &model.b);
        power = &model.a * power;
    }
    let mut l = DMatrix::zeros(np * ny, nc * nu);
    for i in 0..np {
        for j in 0..nc.min(i + 1) {
            let block = if j + 1 == nc {
                (0..=i - j).fold(DMatrix::zeros(ny, nu), |acc, m| acc + &markov[m])
            } else {
                markov[i - j].clone()
            };
            l.view_mut((i * ny, j * nu), (ny, nu)).copy_from(&block);
        }
    }
    l
}

/// T of method §2.4: U = 1⊗u(k−1) + T ΔU, block lower-triangular of NU × NU identities.
pub fn move_sum_matrix(nu: usize, nc: usize) -> DMatrix<f64> {
    let mut t = DMatrix::zeros(nc * nu, nc * nu);
    for i in 0..nc {
        for j in 0..=i {
            t.view_mut((i * nu, j * nu), (nu, nu)).fill_with_identity();
        }
    }
    t
}

/// T⁻¹: block bidiagonal, identities on the diagonal and −I below (ΔU = T⁻¹ (U − 1⊗u(k−1))).
pub fn move_difference_matrix(nu: usize, nc: usize) -> DMatrix<f64> {
    let mut t = DMatrix::identity(nc * nu, nc * nu);
    for i in 1..nc {
        t.view_mut((i * nu, (i - 1) * nu), (nu, nu))
            .copy_from(&(-DMatrix::<f64>::identity(nu, nu)));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::model::discretise_zoh;

    fn example() -> DiscreteModel {
        // A lightly damped two-mass system with two inputs and two outputs.
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0, 1.0, 0.0, 0.0, -2.0, -0.1, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, -1.5, -0.2,
            ],
        );
        let b = DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.3, 1.0]);
        let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        discretise_zoh(&a, &b, &c, 0.1)
    }

    #[test]
    fn paper_form_times_t_equals_augmented_form() {
        let m = example();
        let (np, nc) = (9, 3);
        let (_, l) = prediction_matrices(&m.augmented(), np, nc);
        let lp = paper_input_matrix(&m, np, nc) * move_sum_matrix(m.nu(), nc);
        // Both are sums of the same few Markov parameters; 1e-14 relative allows for the
        // different summation order.
        assert!((&l - lp).abs().max() <= 1e-14 * l.abs().max());
    }

    #[test]
    fn condensed_prediction_matches_step_by_step_simulation() {
        let m = example();
        let aug = m.augmented();
        let (np, nc) = (7, 3);
        let (k, l) = prediction_matrices(&aug, np, nc);
        let x0 = nalgebra::DVector::from_vec(vec![0.1, -0.2, 0.3, 0.05, 0.7, -0.4]);
        let du = nalgebra::DVector::from_vec(vec![0.5, -0.1, 0.2, 0.3, -0.6, 0.05]);
        let y = &k * &x0 + &l * &du;
        let mut x = x0.clone();
        for i in 0..np {
            let u = if i < nc {
                du.rows(i * 2, 2).into_owned()
            } else {
                nalgebra::DVector::zeros(2)
            };
            x = &aug.a * &x + &aug.b * u;
            let yi = &aug.c * &x;
            assert!((yi - y.rows(i * 2, 2)).abs().max() < 1e-13);
        }
    }

    #[test]
    fn t_inverse_is_inverse() {
        let t = move_sum_matrix(3, 4);
        let ti = move_difference_matrix(3, 4);
        assert_eq!(t * ti, DMatrix::identity(12, 12));
    }
}
