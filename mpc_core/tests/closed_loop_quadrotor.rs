//! The quadrotor closed loop of paper Fig. 3 (method §3.1) on the nonlinear plant: the paper's plain
//! FGM at 30 iterations against the exact QP solution per step (checked against Clarabel), and
//! the optional steady-state Kalman filter on noisy measurements (seeded).

use mpc_core::oracle;

use mpc_core::controller::{Settings, Status};
use mpc_core::design::quadrotor::{paper_problem, paper_scenario};
use mpc_core::design::{Design, Preconditioner};
use mpc_core::fgm::FgmSettings;
use mpc_core::kalman_design::QuadrotorNoise;
use mpc_core::plant::quadrotor::{QuadrotorParams, NX};
use mpc_core::sim::closed_loop::{quadrotor_fig3, KalmanOption, Sample, Trajectory};
use nalgebra::DVector;

/// 6 s of flight (120 samples at Ts = 50 ms).
const STEPS: usize = 120;

/// The exact QP per step: Jacobi-scaled FGM, 400 iterations, then the active-set finish.
fn exact() -> (Preconditioner, Settings<f64>) {
    (
        Preconditioner::Jacobi,
        Settings {
            fgm: FgmSettings {
                max_iterations: 400,
                tolerance: 0.0,
            },
            warm_start: false,
            polish_rounds: 12,
        },
    )
}

fn settled(s: &Sample) -> bool {
    // Within 1 cm of (0, 0, 1) and 0.01 rad of level flight with zero yaw.
    let e = [s.output[0], s.output[1], s.output[2] - 1.0];
    e.iter().all(|v| v.abs() <= 0.01) && s.output[3..].iter().all(|v| v.abs() <= 0.01)
}

fn final_error(t: &Trajectory) -> f64 {
    let last = t.samples.last().unwrap();
    last.output
        .iter()
        .zip(&last.reference)
        .map(|(y, r)| (y - r).abs())
        .fold(0.0, f64::max)
}

#[test]
fn fgm30_against_the_exact_closed_loop() {
    let params = QuadrotorParams::default();
    let (pe, se) = exact();
    let exact = quadrotor_fig3(pe, se, STEPS, None, false).unwrap();
    let (lo, hi) = (params.input_lower(), params.input_upper());
    assert!(exact.inputs_within(&lo, &hi), "an input left its bounds");
    // Every exact step was proved optimal by the active-set finish.
    assert!(exact
        .samples
        .iter()
        .all(|s| s.control.status == Status::Converged));
    let ts_exact = exact.settling_time(settled);
    eprintln!(
        "exact: settling (1 cm, 0.01 rad) {ts_exact:?} s, final error {:.2e}",
        final_error(&exact)
    );
    assert!(ts_exact.is_some_and(|t| t <= 2.0), "{ts_exact:?}");
    assert!(final_error(&exact) < 1e-5);
    let variants = [
        // (name, preconditioner, warm start, deviation bound, settles within 6 s)
        (
            "paper: plain FGM-30, cold",
            Preconditioner::None,
            false,
            0.4,
            false,
        ),
        ("plain FGM-30, warm", Preconditioner::None, true, 0.2, true),
        (
            "Jacobi FGM-30, cold",
            Preconditioner::Jacobi,
            false,
            0.15,
            true,
        ),
    ];
    for (name, pre, warm, bound, settles) in variants {
        let settings = Settings {
            warm_start: warm,
            ..Settings::plain(30)
        };
        let t = quadrotor_fig3(pre, settings, STEPS, None, false).unwrap();
        assert!(
            t.inputs_within(&lo, &hi),
            "{name}: an input left its bounds"
        );
        assert!(t.samples.iter().all(|s| s.control.status.solved()));
        let (deviation, output) = t.max_output_deviation(&exact);
        let ts = t.settling_time(settled);
        eprintln!(
            "{name}: max |y − y_exact| = {deviation:.4} (output {output}), settling {ts:?} s, \
             final error {:.2e}",
            final_error(&t)
        );
        // Measured: 0.301 (z), 0.134 (φ), 0.110 (φ; transient roll only, settles in 1.8 s); the cold plain FGM's altitude loop is
        // poorly damped (κ = 7.9e4: 30 iterations barely move the thrust direction, method §2.7)
        // and over 20 s its oscillation grows, so it must not be claimed to settle.
        assert!(deviation < bound, "{name}: deviation {deviation}");
        assert_eq!(ts.is_some(), settles, "{name}: settling {ts:?}");
    }
}

#[test]
fn exact_steps_match_clarabel() {
    let params = QuadrotorParams::default();
    let (pe, se) = exact();
    let steps = 40;
    let t = quadrotor_fig3(pe, se, steps, None, false).unwrap();
    let design = Design::new(paper_problem(&params), Preconditioner::Jacobi).unwrap();
    let scenario = paper_scenario(&params);
    let mut u_prev = DVector::from_row_slice(&scenario.u_prev);
    let mut x_prev = DVector::from_row_slice(&t.samples[0].state);
    for s in &t.samples {
        let x = DVector::from_row_slice(&s.state);
        let dx = &x - &x_prev;
        let qp = design.qp_instance(
            &dx,
            &DVector::from_row_slice(&s.measured),
            &DVector::from_row_slice(&s.reference),
            &u_prev,
        );
        let z = oracle::box_qp(&qp.hessian, &qp.linear, &qp.lower, &qp.upper).unwrap();
        for i in 0..4 {
            // Clarabel at 1e-12 gaps vs an active-set optimum: agree to ~1e-7 of the inputs' scale.
            assert!(
                (z[i] - s.input[i]).abs() <= 1e-6,
                "t = {}: u{i} {} vs Clarabel {}",
                s.time_s,
                s.input[i],
                z[i]
            );
        }
        u_prev = DVector::from_row_slice(&s.input);
        x_prev = x;
    }
    assert_eq!(x_prev.len(), NX);
}

#[test]
fn kalman_filter_in_the_loop_is_seeded_and_settles() {
    // 2 cm / 0.01 rad measurement noise; the filter assumes 1/20 of the default acceleration
    // noise (smooth rate estimates: with the default the aggressive exact MPC saturates its
    // torques on noise and loses the vehicle after ~5 s).
    let mut noise = QuadrotorNoise::default();
    for a in noise.acceleration_std.iter_mut() {
        *a *= 0.05;
    }
    let option = KalmanOption { noise, seed: 7 };
    let (pe, se) = exact();
    let a = quadrotor_fig3(pe, se, STEPS, Some(option), false).unwrap();
    let b = quadrotor_fig3(pe, se, STEPS, Some(option), false).unwrap();
    assert_eq!(a, b, "a seeded run must repeat exactly");
    let params = QuadrotorParams::default();
    assert!(a.inputs_within(&params.input_lower(), &params.input_upper()));
    // The hover error over the last 2 s stays within a few noise levels (measured 0.097 over
    // 4–10 s; the noise-free loop settles to < 1e-5).
    for s in &a.samples[STEPS - 40..] {
        let e = s
            .output
            .iter()
            .zip(&s.reference)
            .map(|(y, r)| (y - r).abs());
        assert!(e.fold(0.0, f64::max) < 0.15, "t = {}", s.time_s);
    }
    // The filter beats the raw measurement on position (RMS over the last 2 s).
    let rms = |f: &dyn Fn(&Sample) -> f64| {
        (a.samples[STEPS - 40..]
            .iter()
            .map(|s| f(s).powi(2))
            .sum::<f64>()
            / 40.0)
            .sqrt()
    };
    let raw = rms(&|s| s.measured[0] - s.output[0]);
    let filtered = rms(&|s| s.controller_state[0] - s.state[0]);
    eprintln!("x position error RMS: measured {raw:.4} m, filtered {filtered:.4} m");
    assert!(filtered < raw);
}
