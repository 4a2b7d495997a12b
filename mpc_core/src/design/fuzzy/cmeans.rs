//! Fuzzy c-means clustering (Bezdek), the operating points of the local models.

use super::FuzzyDesignError;

/// Result of [`fuzzy_c_means`].
#[derive(Clone, Debug, PartialEq)]
pub struct ClusterResult {
    /// Cluster centres (each of the data's dimension), in the order of the deterministic start.
    pub centres: Vec<Vec<f64>>,
    /// Iterations run.
    pub iterations: usize,
    /// Final objective Σᵢ Σₖ uᵢₖ^q ‖xₖ − cᵢ‖².
    pub objective: f64,
}

/// Fuzzy c-means (Bezdek): minimises Σᵢ Σₖ uᵢₖ^q ‖xₖ − cᵢ‖² over memberships (Σᵢ uᵢₖ = 1) and
/// centres by alternating the two closed-form updates, from the deterministic start
/// `cᵢ = x[(2i+1)·N/(2c)]`, until no centre moves by more than `tolerance` (∞-norm).
///
/// # Errors
/// [`FuzzyDesignError::Invalid`] for fewer data points than clusters, mixed dimensions,
/// non-finite data, `fuzzifier ≤ 1` or no convergence within `max_iterations`.
pub fn fuzzy_c_means(
    data: &[Vec<f64>],
    clusters: usize,
    fuzzifier: f64,
    max_iterations: usize,
    tolerance: f64,
) -> Result<ClusterResult, FuzzyDesignError> {
    let invalid = |s: &str| Err(FuzzyDesignError::Invalid(format!("fuzzy c-means: {s}")));
    let n = data.len();
    if clusters == 0 || n < clusters {
        return invalid("need at least as many data points as clusters (≥ 1)");
    }
    let dim = data[0].len();
    if dim == 0
        || data
            .iter()
            .any(|x| x.len() != dim || x.iter().any(|v| !v.is_finite()))
    {
        return invalid("data points must be finite and of one dimension");
    }
    if !(fuzzifier > 1.0 && fuzzifier.is_finite()) {
        return invalid("fuzzifier must be > 1");
    }
    let mut centres: Vec<Vec<f64>> = (0..clusters)
        .map(|i| data[(2 * i + 1) * n / (2 * clusters)].clone())
        .collect();
    let exponent = 2.0 / (fuzzifier - 1.0);
    let mut u = vec![vec![0.0; n]; clusters];
    let mut d = vec![0.0; clusters];
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    // uᵢₖ = 1 / Σₗ (dᵢₖ/dₗₖ)^(2/(q−1)), with squared distances: the exponent halves. At the
    // usual fuzzifier q = 2 it is 1, and x^1 = x exactly: the power is skipped, same bits.
    let power = exponent / 2.0;
    for iteration in 1..=max_iterations {
        for k in 0..n {
            for (di, c) in d.iter_mut().zip(&centres) {
                *di = dist2(&data[k], c);
            }
            if let Some(hit) = d.iter().position(|&v| v == 0.0) {
                for (i, row) in u.iter_mut().enumerate() {
                    row[k] = if i == hit { 1.0 } else { 0.0 };
                }
                continue;
            }
            for i in 0..clusters {
                let s: f64 = if power == 1.0 {
                    d.iter().map(|&dl| d[i] / dl).sum()
                } else {
                    d.iter().map(|&dl| (d[i] / dl).powf(power)).sum()
                };
                u[i][k] = 1.0 / s;
            }
        }
        let mut largest_move: f64 = 0.0;
        for i in 0..clusters {
            let weights: Vec<f64> = u[i].iter().map(|v| v.powf(fuzzifier)).collect();
            let total: f64 = weights.iter().sum();
            if total <= 0.0 {
                return invalid("a cluster lost all its data (duplicate start points?)");
            }
            let new: Vec<f64> = (0..dim)
                .map(|j| (0..n).map(|k| weights[k] * data[k][j]).sum::<f64>() / total)
                .collect();
            for (a, b) in new.iter().zip(&centres[i]) {
                largest_move = largest_move.max((a - b).abs());
            }
            centres[i] = new;
        }
        if largest_move <= tolerance {
            let objective = (0..clusters)
                .map(|i| {
                    (0..n)
                        .map(|k| u[i][k].powf(fuzzifier) * dist2(&data[k], &centres[i]))
                        .sum::<f64>()
                })
                .sum();
            return Ok(ClusterResult {
                centres,
                iterations: iteration,
                objective,
            });
        }
    }
    invalid("no convergence within max_iterations")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn c_means_finds_two_obvious_clusters() {
        let mut data = vec![];
        for i in 0..10 {
            data.push(vec![0.0 + 0.01 * i as f64]);
            data.push(vec![5.0 + 0.01 * i as f64]);
        }
        data.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let r = fuzzy_c_means(&data, 2, 2.0, 1000, 1e-12).unwrap();
        let mut c: Vec<f64> = r.centres.iter().map(|c| c[0]).collect();
        c.sort_by(f64::total_cmp);
        // Each centre sits at its cluster's mean (0.045, 5.045) up to the pull of the other
        // cluster's tiny memberships (≈ (0.05/5)² relative).
        assert!(
            (c[0] - 0.045).abs() < 2e-3 && (c[1] - 5.045).abs() < 2e-3,
            "{c:?}"
        );
    }
}
