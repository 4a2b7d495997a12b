//! The SolverStats figures of the link backend (`mpc_node::link`) against the QEMU firmware,
//! as `mpc_msgs/msg/SolverStats.msg` defines them, next to the in-process f64 backend fed the
//! same measurements:
//!
//! - quadrotor law: the board's objective plus the host's constant is the full J, ≥ 0, equal
//!   to the f64 controller's J within the board's f32 rounding; the bound is the a priori bound
//!   (finite, ≥ 0); weights `[1]`.
//! - pH fuzzy law: the board reports no plan, so the cost is NaN (the one documented case of a
//!   solved step without a cost) and the bound +∞; the weights are the memberships the board
//!   schedules with, equal to the f64 controller's to f32 rounding, summing to 1.
//!
//! A missing `qemu-system-arm` fails these tests, unless `FGMPC_SKIP_QEMU=1`
//! (`fgmpc_tests::require_qemu!`).

use fgmpc_tests::firmware::qemu_image;
use fgmpc_tests::require_qemu;
use mpc_core::design::{ControllerConfig, ControllerSpec, PhFuzzyConfig, SolverConfig};
use mpc_core::plant::{PhParams, QuadrotorParams};
use mpc_core::sim::{PhPlant, Plant, QuadrotorPlant};
use mpc_node::backend::{in_process, Backend};
use mpc_node::link::{connect, LinkBackend, LinkSpec};
use std::time::Duration;

/// |J_board − J_host| for the quadrotor: the board's f32 objective cancels against the constant
/// c₀ = J(U = 0) ≈ 1e3, so it carries ≈ 1e-7·c₀ of rounding (measured up to 1.8e-4 over the
/// loop below), and its f32 plan differs from the f64 one by ≈ 1e-4 of the box, which moves J
/// by a relative 1e-5 at most near the optimum (measured 2.9e-5 at k = 2).
const QUADROTOR_COST_ABS: f64 = 1e-3;
const QUADROTOR_COST_REL: f64 = 1e-4;
/// Memberships from the f32 scheduling value the board uses against the host's f64 one.
const WEIGHT_TOLERANCE: f64 = 1e-5;

fn qemu_backend(controller: &ControllerSpec, u0: &[f64]) -> LinkBackend {
    let spec = LinkSpec::Qemu {
        image: Some(qemu_image().to_path_buf()),
    };
    let mut b = connect(&spec, controller, u0).expect("connect to the QEMU firmware");
    // Parity, not timing: a loaded machine gets a generous deadline.
    b.set_deadline(Duration::from_secs(10));
    b
}

#[test]
fn quadrotor_link_reports_the_full_cost_and_an_a_priori_bound() {
    require_qemu!();
    let controller = ControllerSpec::Linear(ControllerConfig::quadrotor(SolverConfig::default()));
    let params = QuadrotorParams::default();
    let hover = params.hover_input().to_vec();
    let mut board = qemu_backend(&controller, &hover);
    let mut host = in_process(&controller, &hover).unwrap();
    let mut plant = QuadrotorPlant::new(params);
    plant
        .set_state(&[0.1, 0.0, -0.2, 0.0, 1.2, 0.0, 0.1, 0.0, -0.1, 0.0, 0.2, 0.0])
        .unwrap();
    let mut worst: f64 = 0.0;
    // Through the transient to hover (J from 8.5 down to rounding), with a restart at k = 60.
    for k in 0..100 {
        if k == 60 {
            board.restart(&hover);
            host.restart(&hover);
        }
        let x = plant.state().to_vec();
        let y = QuadrotorParams::output(&x.clone().try_into().unwrap()).to_vec();
        let r = vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let b = board.step(&x, &y, &r).expect("the board solves");
        let h = host.step(&x, &y, &r).unwrap();
        assert!(
            b.cost.is_finite() && b.cost >= 0.0,
            "k = {k}: J = {}",
            b.cost
        );
        let d = (b.cost - h.cost).abs();
        worst = worst.max(d);
        assert!(
            d <= QUADROTOR_COST_ABS + QUADROTOR_COST_REL * h.cost,
            "k = {k}: board J {} vs host J {}",
            b.cost,
            h.cost
        );
        assert!(
            b.suboptimality_bound.is_finite() && b.suboptimality_bound >= 0.0,
            "k = {k}: bound {}",
            b.suboptimality_bound
        );
        assert_eq!(b.model_weights, vec![1.0], "k = {k}");
        plant.step(&b.input, 0.05).unwrap();
    }
    println!("quadrotor over the link: J within {worst:.2e} of the f64 controller's");
}

#[test]
fn ph_link_reports_memberships_and_no_cost() {
    require_qemu!();
    let controller = ControllerSpec::PhFuzzy(PhFuzzyConfig::default());
    let params = PhParams::default();
    let q0 = params.base_flow_for_ph(7.0).unwrap();
    let mut board = qemu_backend(&controller, &[q0]);
    let mut host = in_process(&controller, &[q0]).unwrap();
    let mut plant = PhPlant::at_steady_state(params, q0);
    for k in 0..20 {
        let x = plant.state().to_vec();
        let mut y = [0.0];
        plant.output(&mut y).unwrap();
        let r = [if k < 10 { 4.5 } else { 6.5 }];
        let b = board.step(&x, &y, &r).expect("the board solves");
        let h = host.step(&x, &y, &r).unwrap();
        assert!(
            b.cost.is_nan(),
            "k = {k}: the board reports no plan to cost"
        );
        assert!(
            h.cost.is_finite() && h.cost >= 0.0,
            "k = {k}: host J {}",
            h.cost
        );
        assert_eq!(b.suboptimality_bound, f64::INFINITY, "k = {k}");
        assert_eq!(b.model_weights.len(), 6, "k = {k}");
        let sum: f64 = b.model_weights.iter().sum();
        assert!((sum - 1.0).abs() <= 1e-12, "k = {k}: Σω = {sum}");
        for (wb, wh) in b.model_weights.iter().zip(&h.model_weights) {
            assert!(
                (wb - wh).abs() <= WEIGHT_TOLERANCE,
                "k = {k}: board weights {:?} vs host {:?}",
                b.model_weights,
                h.model_weights
            );
        }
        plant.step(&b.input, params.sample_time_s).unwrap();
    }
}
