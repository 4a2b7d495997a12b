//! Latency statistics both nodes and the tool report (state → command, solve time).

use serde::{Deserialize, Serialize};

/// Median, 99th and 99.9th percentile and maximum of a set of durations, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyStats {
    /// Number of samples.
    pub count: usize,
    /// Median, µs.
    pub median_us: f64,
    /// 99th percentile (nearest rank), µs.
    pub p99_us: f64,
    /// 99.9th percentile (nearest rank), µs.
    #[serde(default)]
    pub p999_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
}

impl LatencyStats {
    /// The statistics of `samples_us` (any order).
    pub fn of(samples_us: &[f64]) -> Self {
        let mut s = samples_us.to_vec();
        s.sort_by(f64::total_cmp);
        let rank = |q: f64| {
            if s.is_empty() {
                0.0
            } else {
                // Nearest-rank percentile: the smallest value with at least q of the samples ≤ it.
                let i = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
                s[i]
            }
        };
        Self {
            count: s.len(),
            median_us: rank(0.5),
            p99_us: rank(0.99),
            p999_us: rank(0.999),
            max_us: s.last().copied().unwrap_or(0.0),
        }
    }
}
