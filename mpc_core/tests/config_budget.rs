//! Regression tests for configurations a bag or a file can carry: every size the design would
//! allocate or compute with is bounded at validation (mpc_core::design::config::budget), and
//! the error names the field and the limit instead of panicking, aborting or running for
//! minutes.

use mpc_core::design::config::budget::{MAX_CLUSTERED_MODELS, MAX_ITERATIONS, MAX_MODELS};
use mpc_core::design::{ControllerConfig, ControllerSpec};

fn quadrotor(np: &str, nc: &str) -> String {
    format!(
        "model: {{ kind: quadrotor }}\nsample_time: 0.05\nprediction_horizon: {np}\n\
         control_horizon: {nc}\noutput_weights: [10, 10, 10, 1, 1, 3]\n\
         input_rate_weights: [1, 1, 1, 1]\n"
    )
}

fn refused(text: &str) -> String {
    ControllerSpec::from_yaml(text, "bag metadata")
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn a_huge_prediction_horizon_is_refused_not_a_capacity_overflow() {
    // The 312-byte bag of the fuzzing report: Np = 2⁶⁴ − 1 panicked with "capacity overflow".
    let e = refused(&quadrotor("18446744073709551615", "3"));
    assert!(
        e.contains("prediction_horizon: the design would form a matrix"),
        "{e}"
    );
    assert!(e.contains("MAX_MATRIX_ENTRIES"), "{e}");
}

#[test]
fn twenty_thousand_steps_are_refused_not_a_115_gb_allocation() {
    let e = refused(&quadrotor("20000", "3"));
    assert!(
        e.starts_with("config bag metadata: prediction_horizon:"),
        "{e}"
    );
    assert!(e.contains("14400000000 entries"), "{e}");
}

#[test]
fn four_hundred_by_four_hundred_is_refused_not_sixteen_seconds() {
    let e = refused(&quadrotor("400", "400"));
    assert!(
        e.contains("prediction_horizon:") || e.contains("control_horizon:"),
        "{e}"
    );
    let e = refused(&quadrotor("300", "300"));
    assert!(e.contains("control_horizon: the design would take"), "{e}");
    assert!(e.contains("MAX_WORK"), "{e}");
}

#[test]
fn large_linear_models_are_refused_before_their_discretisation() {
    // NX = 400, continuous: the ZOH exponential alone would take 64·401³ ≈ 4·10⁹ multiply-adds.
    let nx = 400;
    let zeros = format!("[{}]", vec!["0"; nx].join(","));
    let text = format!(
        "model: {{ kind: linear, a: [{}], b: [{}], c: [{zeros}], time: continuous }}\n\
         sample_time: 0.1\nprediction_horizon: 2\ncontrol_horizon: 1\noutput_weights: [1]\n\
         input_rate_weights: [1]\n",
        vec![zeros.clone(); nx].join(","),
        vec!["[1]"; nx].join(",")
    );
    let e = refused(&text);
    assert!(e.contains("model: the design would take"), "{e}");
}

#[test]
fn solver_budgets_are_bounded() {
    let text = quadrotor("20", "3") + "solver: { iterations: 4000000000 }\n";
    let e = refused(&text);
    assert!(
        e.contains(&format!("solver.iterations: must be ≤ {MAX_ITERATIONS}")),
        "{e}"
    );
    let e = refused(&(quadrotor("20", "3") + "solver: { polish_rounds: 4000000000 }\n"));
    assert!(e.contains("solver.polish_rounds: must be ≤"), "{e}");
}

#[test]
fn fuzzy_models_and_horizons_are_bounded() {
    // The error for a fuzzy pH configuration of these models and horizons.
    let fuzzy = |models: &str, np: &str, nc: &str| {
        refused(&format!(
            "fuzzy: {{ models: {models}, prediction_horizon: {np}, control_horizon: {nc}, \
             rate_weight_scale: 1, schedule_reference_weight: 0.5, output_weights: [10] }}\n\
             solver: {{ iterations: 50 }}\n"
        ))
    };
    let e = fuzzy("100000", "10", "10");
    assert!(
        e.contains(&format!("fuzzy.models: must lie in 1..={MAX_MODELS}")),
        "{e}"
    );
    let e = fuzzy("6", "18446744073709551615", "10");
    assert!(
        e.contains("fuzzy.prediction_horizon: the design would"),
        "{e}"
    );
    // More models than the clustering of the operating points can place within the work budget
    // (found by fuzzing: 40 models took minutes in fuzzy c-means).
    let e = fuzzy(&(MAX_CLUSTERED_MODELS + 1).to_string(), "10", "10");
    assert!(
        e.contains(&format!(
            "fuzzy.models: the design clusters at most {MAX_CLUSTERED_MODELS} operating points"
        )),
        "{e}"
    );
    // More moves than the fuzzy runtime blends: refused before any work is estimated.
    let e = fuzzy("15", "400", "400");
    assert!(
        e.contains("fuzzy.control_horizon: the fuzzy controller blends at most 64 moves"),
        "{e}"
    );
    let e = fuzzy("15", "2000", "64");
    assert!(
        e.contains("fuzzy.prediction_horizon: the design would")
            || e.contains("fuzzy.control_horizon: the design would take"),
        "{e}"
    );
    assert!(e.contains("15 designs share"), "{e}");
    let weights = vec!["1"; 5000].join(",");
    let e = refused(&format!(
        "fuzzy: {{ models: 6, prediction_horizon: 10, control_horizon: 10, \
         rate_weight_scale: 1, schedule_reference_weight: 0.5, output_weights: [{weights}] }}\n\
         solver: {{ iterations: 50 }}\n"
    ));
    assert!(
        e.contains("fuzzy.output_weights: the design would form"),
        "{e}"
    );
}

#[test]
fn the_shipped_configurations_stay_inside_the_budget() {
    for plant in [
        mpc_core::plant::PlantKind::Quadrotor,
        mpc_core::plant::PlantKind::Ph,
    ] {
        let spec = ControllerSpec::default_for(plant);
        assert_eq!(
            ControllerSpec::from_yaml(&spec.to_yaml(), "default").unwrap(),
            spec
        );
    }
    ControllerConfig::from_yaml(&quadrotor("60", "10"), "larger but fine").unwrap();
}
