//! Spectral constants and the FGM iteration bound (method §2.6; Richter, Jones, Morari 2012).

use nalgebra::DMatrix;

/// (λ_min, λ_max) of a symmetric matrix.
pub fn spectrum(m: &DMatrix<f64>) -> (f64, f64) {
    let eig = m.clone().symmetric_eigen().eigenvalues;
    let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
    let max = eig.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (min, max)
}

/// Smallest i with min{(1 − √(μ/Lh))^i, 4/(i+2)²} · Δ ≤ ε:
/// i_min = max(0, min{⌈(ln ε − ln Δ)/ln(1 − √(μ/Lh))⌉, ⌈2√(Δ/ε) − 2⌉}).
pub fn iteration_bound(lipschitz: f64, convexity: f64, gap: f64, epsilon: f64) -> u64 {
    if gap <= epsilon {
        return 0;
    }
    let sublinear = (2.0 * (gap / epsilon).sqrt() - 2.0).ceil();
    let q = 1.0 - (convexity / lipschitz).sqrt();
    let linear = if q > 0.0 && q < 1.0 {
        ((epsilon.ln() - gap.ln()) / q.ln()).ceil()
    } else if q <= 0.0 {
        1.0
    } else {
        f64::INFINITY
    };
    linear.min(sublinear).max(0.0) as u64
}

/// The bound's value min{(1 − √(μ/Lh))^i, 4/(i+2)²} · Δ after `i` iterations.
pub fn suboptimality_after(lipschitz: f64, convexity: f64, gap: f64, i: u32) -> f64 {
    let q = (1.0 - (convexity / lipschitz).sqrt()).max(0.0);
    let i = f64::from(i);
    q.powf(i).min(4.0 / ((i + 2.0) * (i + 2.0))) * gap
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_is_the_smallest_certified_count() {
        for &(l, mu, gap, eps) in &[
            (10.0, 1.0, 100.0, 1e-3),
            (1e4, 1.0, 5.0, 1e-6),
            (2.0, 2.0, 1.0, 1e-9),
        ] {
            let i = iteration_bound(l, mu, gap, eps);
            assert!(suboptimality_after(l, mu, gap, i as u32) <= eps * (1.0 + 1e-12));
            if i > 0 {
                assert!(suboptimality_after(l, mu, gap, i as u32 - 1) > eps);
            }
        }
    }

    #[test]
    fn spectrum_of_diagonal() {
        let m = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![3.0, 0.5, 7.0]));
        assert_eq!(spectrum(&m), (0.5, 7.0));
    }
}
