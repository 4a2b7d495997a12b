//! The quadrotor QP of the paper (method §3.1): the reference numbers, the oracle, and the solver
//! variants to convergence.

use mpc_core::oracle;

use mpc_core::controller::{
    state_len, workspace_len, ControllerState, LinearMpc, Settings, Workspace,
};
use mpc_core::design::quadrotor::{paper_problem, paper_scenario};
use mpc_core::design::{Design, Preconditioner};
use mpc_core::fgm::FgmSettings;
use mpc_core::law::ControlLaw;
use mpc_core::plant::quadrotor::{QuadrotorParams, NX};
use nalgebra::{DMatrix, DVector};

fn design(p: Preconditioner) -> Design {
    Design::new(paper_problem(&QuadrotorParams::default()), p).unwrap()
}

fn k0_qp(d: &Design) -> mpc_core::design::QpInstance {
    let s = paper_scenario(&QuadrotorParams::default());
    let (dx, y, r, u) = s.initial_qp_data();
    d.qp_instance(&dx, &y, &r, &u)
}

#[test]
fn cost_at_zero_moves_is_about_20_8() {
    let d = design(Preconditioner::None);
    let qp = k0_qp(&d);
    let s = paper_scenario(&QuadrotorParams::default());
    let u0 = DVector::from_fn(12, |i, _| s.u_prev[i % 4]);
    let j0 = qp.cost(&u0);
    // method §3.1: "about 20.8".
    assert!((j0 - 20.8).abs() < 0.05, "J(ΔU = 0) = {j0}");
    // The QP form and the direct predictor form agree (both are the full J).
    let (dx, y, r, up) = s.initial_qp_data();
    let direct = d.full_cost(&dx, &y, &r, &up, &u0);
    assert!((j0 - direct).abs() < 1e-12 * j0, "{j0} vs {direct}");
}

#[test]
fn unconstrained_and_bounded_optima_match_spec() {
    let d = design(Preconditioner::None);
    let qp = k0_qp(&d);
    let chol = qp.hessian.clone().cholesky().unwrap();
    let z_free = -chol.solve(&qp.linear);
    let j_free = qp.cost(&z_free);
    // method §3.1: J* = 8.27736 without bounds (5 digits given).
    assert!(
        (j_free - 8.27736).abs() < 5e-6,
        "J* unbounded = {j_free:.10}"
    );
    let z = oracle::box_qp(&qp.hessian, &qp.linear, &qp.lower, &qp.upper).unwrap();
    let j = qp.cost(&z);
    // method §3.1 / 7: 8.492770479498 with the bounds (two independent computations agree to 1e-12).
    assert!((j - 8.492770479498).abs() < 1e-9, "J* bounded = {j:.12}");
    // Active set: u3 at its upper bound in move 1, u4 at its lower bound in moves 1 and 2.
    let tol = 1e-7;
    assert!((z[2] - qp.upper[2]).abs() < tol);
    assert!((z[3] - qp.lower[3]).abs() < tol);
    assert!((z[7] - qp.lower[7]).abs() < tol);
}

#[test]
fn full_cost_in_q_form_equals_predictor_form_anywhere() {
    let d = design(Preconditioner::Jacobi);
    let s = paper_scenario(&QuadrotorParams::default());
    let dx = DVector::from_fn(NX, |i, _| 0.01 * (i as f64 - 5.0));
    let y = DVector::from_vec(vec![0.3, -0.1, 1.4, 0.05, -0.02, 0.3]);
    let r = DVector::from_row_slice(&s.reference);
    let up = DVector::from_vec(vec![4.0, 0.01, -0.02, 0.003]);
    let qp = d.qp_instance(&dx, &y, &r, &up);
    for seed in 0..5 {
        let u = DVector::from_fn(12, |i, _| {
            up[i % 4] + 0.05 * ((i * 7 + seed * 3) % 5) as f64 - 0.1
        });
        let a = qp.cost(&u);
        let b = d.full_cost(&dx, &y, &r, &up, &u);
        assert!((a - b).abs() < 1e-11 * b.abs().max(1.0), "{a} vs {b}");
    }
}

/// Solves the k = 0 QP with the runtime controller (f64) and returns the full J of u(k)'s plan.
fn runtime_cost(p: Preconditioner, settings: Settings<f64>) -> (f64, u32) {
    let d = design(p);
    let buf = d.buffers::<f64>();
    let data = buf.data().unwrap();
    let params = QuadrotorParams::default();
    let s = paper_scenario(&params);
    let state_buf = vec![0.0; state_len(data.nx(), data.nu(), data.n())];
    let work_buf = vec![0.0; workspace_len(data.nx(), data.ny(), data.n())];
    let mut state = ControllerState::new(&data, state_buf, &s.u_prev).unwrap();
    let mut work = Workspace::new(&data, work_buf).unwrap();
    let law = LinearMpc::new(settings);
    let y = QuadrotorParams::output(&s.x0);
    let rep = law.step(&data, &mut state, &mut work, &s.x0, &y, &s.reference);
    let u = DVector::from_fn(12, |i, _| d.scaling[i] * state.solution()[i]);
    let (dx, yv, r, up) = s.initial_qp_data();
    (
        d.full_cost(&dx, &yv, &r, &up, &u),
        rep.iterations + rep.polish_rounds,
    )
}

#[test]
fn every_variant_converges_to_the_oracle_optimum() {
    let j_star = 8.492770479498;
    let long = |p| runtime_cost(p, Settings::plain(20_000)).0;
    for p in [Preconditioner::None, Preconditioner::Jacobi] {
        let j = long(p);
        assert!((j - j_star) / j_star < 1e-8, "{p:?}: J = {j:.12}");
    }
    let polished = Settings {
        fgm: FgmSettings {
            max_iterations: 30,
            tolerance: 0.0,
        },
        warm_start: false,
        polish_rounds: 12,
    };
    let (j, _) = runtime_cost(Preconditioner::Jacobi, polished);
    assert!((j - j_star).abs() / j_star < 1e-12, "polished: J = {j:.14}");
}

#[test]
fn hessian_conditioning_matches_spec() {
    // method §2.7: κ(H) 7.9e4 in U, 4.3e3 after Jacobi scaling; 4.4e5 in ΔU.
    let plain = design(Preconditioner::None).condition_number();
    let jacobi = design(Preconditioner::Jacobi).condition_number();
    assert!((plain / 7.9e4 - 1.0).abs() < 0.01, "κ plain {plain:e}");
    assert!((jacobi / 4.3e3 - 1.0).abs() < 0.01, "κ Jacobi {jacobi:e}");
    let d = design(Preconditioner::None);
    let t = mpc_core::design::predict::move_sum_matrix(4, 3);
    let h_du: DMatrix<f64> = t.transpose() * &d.hessian_u * &t;
    let (mu, l) = mpc_core::design::bounds::spectrum(&h_du);
    assert!((l / mu / 4.4e5 - 1.0).abs() < 0.01, "κ ΔU {:e}", l / mu);
}
