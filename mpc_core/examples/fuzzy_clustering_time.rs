//! How long the fuzzy pH design's clustering takes as the number of local models grows (the
//! bound `mpc_core::design::config::budget::MAX_CLUSTERED_MODELS`, fuzz/README.md):
//!
//! ```text
//! cargo run --release -p mpc_core --example fuzzy_clustering_time -- 6 12 16 32 40
//! ```
//!
//! For each model count c it runs the clustering of `ph_centres` (fuzzy c-means of the
//! `PH_CLUSTER_POINTS` operating points, fuzzifier 2, at most `PH_CLUSTER_MAX_ITERATIONS`
//! iterations, tolerance 1e-12) once and prints the iterations, the wall time and the objective.
//! Counts above the configuration bound are run too: the bound is what this measures.

use std::time::Instant;

use mpc_core::design::fuzzy::{
    fuzzy_c_means, ph_operating_data, PH_CLUSTER_MAX_ITERATIONS, PH_CLUSTER_POINTS,
};
use mpc_core::plant::PhParams;

fn main() {
    let data = ph_operating_data(&PhParams::default(), PH_CLUSTER_POINTS).expect("pH data");
    let counts: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("model counts: positive integers"))
        .collect();
    let counts = if counts.is_empty() { vec![6] } else { counts };
    println!(
        "fuzzy c-means of {PH_CLUSTER_POINTS} pH operating points (at most \
         {PH_CLUSTER_MAX_ITERATIONS} iterations), one run per model count:"
    );
    for c in counts {
        let start = Instant::now();
        let result = fuzzy_c_means(&data, c, 2.0, PH_CLUSTER_MAX_ITERATIONS, 1e-12);
        let s = start.elapsed().as_secs_f64();
        match result {
            Ok(r) => println!(
                "  {c:>3} models: {:>5} iterations, {s:.3} s, objective {:.6e}",
                r.iterations, r.objective
            ),
            Err(e) => println!("  {c:>3} models: {e} after {s:.3} s"),
        }
    }
}
