//! The first constrained scenario at k = 0 (method §2.4.3): the paper's quadrotor QP
//! (method §3.1) with hard input-rate bounds |Δu1| ≤ 0.1 N, |Δu2|, |Δu3| ≤ 0.03 N·m,
//! |Δu4| ≤ 0.01 N·m and the roll and pitch angles (outputs θ and φ of the model, C selects
//! x, y, z, θ, φ, ψ) softly limited to ±0.05 rad over the whole prediction horizon. The initial
//! angles (θ = 0.1, φ = −0.1) are outside the limits and no admissible torque brings them back
//! in one sample, so the soft limits are necessarily violated: the exact penalty decides.
//! Solved by the dual active-set method in f64 and f32 and by Clarabel on the same slack
//! formulation; the figures are asserted below and printed with `--nocapture`.

mod common;

use common::{
    first_move_is_hard_feasible, oracle_solve, reference_qp, solve_runtime, solve_sequence, Sample,
};
use mpc_core::design::quadrotor::paper_scenario;
use mpc_core::design::ControllerConfig;
use mpc_core::plant::quadrotor::QuadrotorParams;
use mpc_core::qp::{QpSettings, QpStatus};
use nalgebra::DVector;

const YAML: &str = "\
model: { kind: quadrotor }
sample_time: 0.05
prediction_horizon: 20
control_horizon: 3
output_weights: [10, 10, 10, 1, 1, 3]
input_rate_weights: [1, 1, 1, 1]
input_rate_max: [0.1, 0.03, 0.03, 0.01]
output_limits:
  min: [null, null, null, -0.05, -0.05, null]
  max: [null, null, null, 0.05, 0.05, null]
";

fn sample() -> Sample {
    let s = paper_scenario(&QuadrotorParams::default());
    let (dx, y, reference, u_prev) = s.initial_qp_data();
    Sample {
        dx,
        x: DVector::from_row_slice(&s.x0),
        y,
        reference,
        u_prev,
    }
}

#[test]
fn k0_constrained_quadrotor_qp() {
    let config = ControllerConfig::from_yaml(YAML, "quadrotor_constrained.yaml").unwrap();
    let design = config.design().unwrap();
    let cons = config.constraints(&design).unwrap().unwrap();
    // 12 box rows, 8 rate rows (moves 2 and 3), 2 angles × 20 steps.
    assert_eq!((cons.n(), cons.hard_rows(), cons.m()), (12, 20, 60));
    let s = sample();
    let q = reference_qp(&design, &cons, &s);
    let oracle = oracle_solve(&q).unwrap();
    let j_oracle = oracle.cost + q.constant;
    let settings64 = config.qp_settings::<f64>();
    let settings32 = config.qp_settings::<f32>();
    let r64 = solve_runtime(&design, &cons, &s, &settings64);
    let r32 = solve_runtime(&design, &cons, &s, &settings32);
    println!("k = 0 constrained quadrotor QP (J = tracking + move cost, P = ρ·Σ violations):");
    println!(
        "  Clarabel : J + P = {:.9}  (J = {:.9}, P = {:.9}), max violation {:.6e} rad, hard {:.1e}",
        j_oracle,
        j_oracle - oracle.slack.dot(&q.penalty),
        oracle.slack.dot(&q.penalty),
        oracle.soft_violation,
        oracle.hard_violation
    );
    for (name, r) in [("f64", &r64), ("f32", &r32)] {
        let q = r.report.qp;
        println!(
            "  dual {name} : J + P = {:.9}  (J = {:.9}, P = {:.9}), max violation {:.6e} rad, hard {:.1e}, {:?} in {} iterations, {} active, {} saturated",
            q.cost + common_constant(&design, &s),
            q.objective + common_constant(&design, &s),
            q.penalty,
            q.soft_violation,
            q.hard_violation,
            q.status,
            q.iterations,
            q.active,
            q.saturated
        );
        println!("    first move u(0) = {:?}", r.first_move);
        first_move_is_hard_feasible(r).unwrap();
    }
    // f64: the optimum of the slack formulation, to Clarabel's accuracy.
    let q64 = r64.report.qp;
    assert_eq!(q64.status, QpStatus::Converged);
    let j64 = q64.cost + q.constant;
    assert!(
        (j64 - j_oracle).abs() <= 1e-6 * j_oracle.abs(),
        "{j64} vs {j_oracle}"
    );
    assert!((q64.soft_violation - oracle.soft_violation).abs() <= 1e-6);
    assert!(q64.hard_violation <= 1e-9);
    // The plan's tracking cost agrees with the design's direct predictor (independent form).
    let direct = design.full_cost(&s.dx, &s.y, &s.reference, &s.u_prev, &r64.u);
    assert!(
        (q64.objective + q.constant - direct).abs() <= 1e-9 * direct,
        "{direct}"
    );
    // f32 on the same data: the exact penalty's forces ρ·M_r dominate the saturated rows, so
    // f32 keeps about ρ·ε of the cost (method §2.4.3); the first move is as f64's to the data's
    // rounding.
    let q32 = r32.report.qp;
    assert_eq!(q32.status, QpStatus::Converged);
    let j32 = q32.cost + q.constant;
    assert!(
        (j32 - j_oracle).abs() <= 1e-3 * j_oracle.abs(),
        "{j32} vs {j_oracle}"
    );
    assert!((q32.soft_violation - oracle.soft_violation).abs() <= 1e-6);
    for (a, b) in r32.first_move.iter().zip(&r64.first_move) {
        assert!((a - b).abs() <= 1e-5, "{a} vs {b}");
    }
    // The figures, recorded (method §2.4.3): J + P, J, the largest angle violation (at the first
    // predicted sample), the iterations; every input makes its largest admissible first move.
    assert!(
        (j_oracle - 149.642951566).abs() <= 1e-8,
        "J + P = {j_oracle:.12}"
    );
    let tracking = q64.objective + q.constant;
    assert!(
        (tracking - 20.967399838).abs() <= 1e-8,
        "J = {tracking:.12}"
    );
    assert!((oracle.soft_violation - 0.042277594728).abs() <= 1e-11);
    // Summed over the QP's four decoupled blocks (thrust, roll, pitch, yaw).
    assert_eq!((q64.iterations, q32.iterations), (27, 26));
    let hover = QuadrotorParams::default().hover_input();
    let expected = [hover[0] - 0.1, -0.03, 0.03, -0.01];
    for (u, e) in r64.first_move.iter().zip(expected) {
        assert!((u - e).abs() <= 1e-12, "{u} vs {e}");
    }
}

fn common_constant(design: &mpc_core::design::Design, s: &Sample) -> f64 {
    design
        .qp_instance(&s.dx, &s.y, &s.reference, &s.u_prev)
        .constant
}

fn designed() -> (
    ControllerConfig,
    mpc_core::design::Design,
    mpc_core::design::ConstraintDesign,
) {
    let config = ControllerConfig::from_yaml(YAML, "quadrotor_constrained.yaml").unwrap();
    let design = config.design().unwrap();
    let cons = config.constraints(&design).unwrap().unwrap();
    (config, design, cons)
}

/// u(k−1) far outside a box that was just tightened (here: the plant's own box, u(k−1) from
/// some other controller): u1 is 1.11 N above its bound (12 moves at 0.1 N), u2 0.071 N·m
/// above (3 moves at 0.03), u3 as far below; u4 inside. Three moves are relaxed (the control
/// horizon). The rate bound holds exactly, the
/// box is approached at the maximal rate, and the rest is the QP's optimum (Clarabel).
#[test]
fn an_unreachable_box_is_approached_at_the_maximal_rate() {
    let (config, design, cons) = designed();
    let mut s = sample();
    s.u_prev = DVector::from_vec(vec![8.0, 0.2, -0.2, 0.01]);
    for r in [
        solve_runtime(&design, &cons, &s, &config.qp_settings::<f64>()),
        solve_runtime(&design, &cons, &s, &config.qp_settings::<f32>()),
    ] {
        first_move_is_hard_feasible(&r).unwrap();
        // The held torques drive the angles far out: 38 of the 40 soft rows saturate, each one
        // an iteration (printed; the default cap of 200 applies to each of the four blocks).
        println!(
            "unreachable box: {} iterations, {} soft rows saturated",
            r.report.qp.iterations, r.report.qp.saturated
        );
        assert_eq!(r.report.qp.status, QpStatus::Converged, "{:?}", r.report);
        assert_eq!(r.report.relaxed_moves, 3);
        let u = &r.first_move;
        assert!(
            (u[0] - 7.9).abs() < 1e-5 && (u[1] - 0.17).abs() < 1e-6 && (u[2] + 0.17).abs() < 1e-6
        );
    }
    let q = reference_qp(&design, &cons, &s);
    let o = oracle_solve(&q).unwrap();
    let r = solve_runtime(&design, &cons, &s, &config.qp_settings::<f64>());
    assert!((r.report.qp.cost - o.cost).abs() <= 1e-6 * (o.cost + q.constant).abs());
}

/// A measurement with NaN is not solved: the previous input is held (inside its interval).
#[test]
fn an_unusable_measurement_holds_the_previous_input() {
    let (config, design, cons) = designed();
    let mut s = sample();
    s.x[3] = f64::NAN;
    let r = solve_runtime(&design, &cons, &s, &config.qp_settings::<f64>());
    assert_eq!(r.report.qp.status, QpStatus::InvalidInput);
    assert_eq!(r.first_move, r.u_prev);
    first_move_is_hard_feasible(&r).unwrap();
}

/// Warm starts (the previous working set and multipliers) reach the same optimum.
#[test]
fn warm_starts_reach_the_same_optimum() {
    let (config, design, cons) = designed();
    let s0 = sample();
    let mut s1 = s0.clone();
    s1.dx[1] = 0.01; // some motion since the last sample
    s1.y[3] -= 0.004;
    s1.u_prev = DVector::from_vec(vec![4.49108, -0.03, 0.03, -0.01]);
    let cold = QpSettings {
        warm_start: false,
        ..config.qp_settings::<f64>()
    };
    let warm = QpSettings {
        warm_start: true,
        ..cold
    };
    let c = solve_sequence(&design, &cons, &[s0.clone(), s1.clone()], &cold);
    let w = solve_sequence(&design, &cons, &[s0, s1], &warm);
    for (c, w) in c.iter().zip(&w) {
        assert_eq!(w.report.qp.status, QpStatus::Converged);
        assert!((c.report.qp.cost - w.report.qp.cost).abs() <= 1e-9 * c.report.qp.cost.abs());
    }
    println!(
        "second sample: cold {} iterations, warm {}",
        c[1].report.qp.iterations, w[1].report.qp.iterations
    );
    assert!(w[1].report.qp.iterations < c[1].report.qp.iterations);
}

#[test]
fn settings_default_is_cold_with_a_cap() {
    let s = QpSettings::<f64>::default();
    assert!(!s.warm_start && s.max_iterations > 0);
}
