//! The ROS 2 closed loop in lockstep reproduces the offline closed loop
//! (`mpc_core::sim::closed_loop`): same controller, same plant, same references, but every
//! state and command crosses DDS between two participants (sim_node and mpc_node, each its own
//! RustDDS participant, run here as threads through their library entry points). Runs inside a
//! loopback-only network namespace.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use fgmpc_tests::netns;
use mpc_core::controller::Settings;
use mpc_core::design::fuzzy::FuzzyConfig;
use mpc_core::design::{ControllerConfig, HostController, Preconditioner, SolverConfig};
use mpc_core::plant::{PhParams, QuadrotorParams};
use mpc_core::sim::closed_loop::{self, LoopOptions, Observer, PhController, Trajectory};
use mpc_core::sim::{Plant, QuadrotorPlant};
use mpc_node::node::{self, NodeOptions};
use mpc_ros::args::RosArgs;
use mpc_ros::convert::{self, PlantKind};
use mpc_ros::msg::{FlowCommand, Odometry, PhState, WrenchStamped};
use mpc_ros::node::{NodeConfig, RosNode};
use mpc_ros::qos;
use mpc_ros::ros2_client::qos::History;
use sim_node::config::SimConfig;

/// States and commands by stamp (ns), as seen on the wire.
type Recorded = (BTreeMap<i64, Vec<f64>>, BTreeMap<i64, Vec<f64>>);

/// Upper bound of every wait: generous for a loaded 2-core machine running debug builds, and
/// reached only when the awaited event never comes.
const PATIENCE: Duration = Duration::from_secs(60);

/// Polls `done` until it holds (panics after [`PATIENCE`]).
fn until(mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < PATIENCE, "not done within {PATIENCE:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Lockstep, and every step's command in time (the timeout below is generous), so the loop over
/// DDS is the offline loop.
fn check_summary(summary: &sim_node::run::SimSummary) {
    assert_eq!(summary.missed_deadlines, 0, "{summary:?}");
}

/// States are best effort (the observer may lose one on a loaded machine; at most 5 % here):
/// those received must match, and every command (reliable) must.
fn check_received_states(ros: &Recorded, steps: usize) {
    assert!(ros.0.len() <= steps, "{} states of {steps}", ros.0.len());
    assert!(
        ros.0.len() * 20 >= steps * 19,
        "only {} states of {steps} received",
        ros.0.len()
    );
    assert_eq!(ros.1.len(), steps, "commands");
}

fn ros_loop(plant: PlantKind, sim_params: &[&str]) -> Recorded {
    // A command later than the simulator's lockstep timeout is held (a missed deadline): in a
    // debug build on a loaded machine one step can take longer than the default 1 s.
    let mut args = vec!["--ros-args", "-p", "lockstep_timeout:=60.0"];
    args.extend_from_slice(sim_params);
    let (_, ros) = RosArgs::parse(args).unwrap();
    let ns = format!("/{}", plant.name());
    let sim_config =
        SimConfig::from_parameters(&ros.parameters(&format!("{ns}/sim_node")).unwrap()).unwrap();
    let mut options = NodeOptions::defaults(plant);
    options.use_sim_time = true;
    let stop = AtomicBool::new(false);
    let deep =
        |q: mpc_ros::ros2_client::qos::QosProfile| q.history(History::KeepLast { depth: 100_000 });
    let mut observer = RosNode::new(NodeConfig::new("observer", &ns).unwrap()).unwrap();
    // The simulator waits for two subscribers (controller and observer) on state and reference.
    let _reference = match plant {
        PlantKind::Quadrotor => Ok(observer
            .subscription::<mpc_ros::msg::PoseStamped>("reference", qos::reference())
            .unwrap()),
        PlantKind::Ph => Err(observer
            .subscription::<mpc_ros::msg::Float64>("reference", qos::reference())
            .unwrap()),
        PlantKind::Linear => unreachable!("tests/ros_linear.rs runs the linear plant's loop"),
    };
    let (mut states, mut commands) = (BTreeMap::new(), BTreeMap::new());
    std::thread::scope(|scope| {
        let controller = scope.spawn(|| {
            let mut n = RosNode::new(NodeConfig::new("mpc_node", &ns).unwrap()).unwrap();
            node::run(&mut n, &options, &stop).unwrap()
        });
        let mut sim = RosNode::new(NodeConfig::new("sim_node", &ns).unwrap()).unwrap();
        match plant {
            PlantKind::Quadrotor => {
                let s = observer
                    .subscription::<Odometry>("state", deep(qos::state_reader()))
                    .unwrap();
                let c = observer
                    .subscription::<WrenchStamped>("cmd", deep(qos::command()))
                    .unwrap();
                let summary = sim_node::run::run(&mut sim, &sim_config, &AtomicBool::new(false));
                if summary.is_err() {
                    stop.store(true, Ordering::SeqCst);
                }
                let summary = summary.unwrap();
                check_summary(&summary);
                // Commands are reliable: wait for every one (the last may still be on its way).
                until(|| {
                    while let Some((m, _)) = s.take().unwrap() {
                        let x = convert::state_from_odometry(&m).unwrap();
                        states.insert(m.header.stamp.to_nanos(), x.to_vec());
                    }
                    while let Some((m, _)) = c.take().unwrap() {
                        let u = convert::input_from_wrench(&m);
                        commands.insert(m.header.stamp.to_nanos(), u.to_vec());
                    }
                    commands.len() as u64 >= summary.steps
                });
            }
            PlantKind::Ph => {
                let s = observer
                    .subscription::<PhState>("state", deep(qos::state_reader()))
                    .unwrap();
                let c = observer
                    .subscription::<FlowCommand>("cmd", deep(qos::command()))
                    .unwrap();
                let summary = sim_node::run::run(&mut sim, &sim_config, &AtomicBool::new(false));
                if summary.is_err() {
                    stop.store(true, Ordering::SeqCst);
                }
                let summary = summary.unwrap();
                check_summary(&summary);
                until(|| {
                    while let Some((m, _)) = s.take().unwrap() {
                        states.insert(m.header.stamp.to_nanos(), vec![m.acid, m.base, m.buffer]);
                    }
                    while let Some((m, _)) = c.take().unwrap() {
                        commands.insert(m.header.stamp.to_nanos(), vec![m.base_flow]);
                    }
                    commands.len() as u64 >= summary.steps
                });
            }
            PlantKind::Linear => unreachable!("see above"),
        }
        stop.store(true, Ordering::SeqCst);
        let summary = controller.join().unwrap();
        // Every command was a solve: no holds, no repeats beyond the start-up handshake.
        assert!(
            summary.commands_by_status.keys().all(|s| *s <= 1),
            "{:?}",
            summary.commands_by_status
        );
    });
    (states, commands)
}

/// Largest |a − b| over the samples the offline loop has, per (state, input).
fn deviation(ros: &Recorded, offline: &Trajectory) -> (f64, f64) {
    let (mut dx, mut du) = (0.0f64, 0.0f64);
    for s in &offline.samples {
        let t = (s.time_s * 1e9).round() as i64;
        let u = ros
            .1
            .get(&t)
            .unwrap_or_else(|| panic!("no ROS command at {t} ns"));
        // A best-effort state the observer lost is not compared (check_received_states).
        for (a, b) in ros.0.get(&t).into_iter().flatten().zip(&s.state) {
            dx = dx.max((a - b).abs());
        }
        for (a, b) in u.iter().zip(&s.input) {
            du = du.max((a - b).abs());
        }
    }
    (dx, du)
}

#[test]
fn quadrotor_lockstep_over_dds_matches_the_offline_loop() {
    netns::run_in_loopback_ns(
        "quadrotor_lockstep_over_dds_matches_the_offline_loop",
        || {
            let ros = ros_loop(
                PlantKind::Quadrotor,
                &["-p", "duration:=10.0", "-p", "wait_for_subscribers:=2"],
            );
            check_received_states(&ros, 201);
            // The offline loop: the same plant from the same state, the node's default controller.
            let p = QuadrotorParams::default();
            let scenario = mpc_core::design::quadrotor::paper_scenario(&p);
            let config = ControllerConfig::quadrotor(SolverConfig::default());
            let design = config.design().unwrap();
            let buffers = design.buffers::<f64>();
            let mut c = HostController::new(&buffers, config.settings(), &scenario.u_prev).unwrap();
            let mut plant = QuadrotorPlant::new(p);
            plant.set_state(&scenario.x0).unwrap();
            let offline = closed_loop::run(
                &mut plant,
                &mut c,
                &mut Observer::FullState,
                &|_| scenario.reference.to_vec(),
                LoopOptions {
                    steps: 201,
                    sample_time_s: 0.05,
                    measure_time: false,
                },
            )
            .unwrap();
            let (dx, du) = deviation(&ros, &offline);
            eprintln!("quadrotor ROS vs offline: max |Δx| = {dx:.3e}, max |Δu| = {du:.3e}");
            // Over DDS the angles travel as a quaternion: φ, θ, ψ come back within a few ulps
            // (≈1e-16 rad) per sample. The closed loop is stable and the controller (FGM +
            // exact finish) Lipschitz away from active-set changes, so those ulps stay ulps; 1e-9
            // leaves six orders of margin and still catches any real difference (a lost, late or
            // reordered command changes the trajectory by ≥ 1e-4).
            assert!(dx <= 1e-9 && du <= 1e-9, "Δx {dx:e}, Δu {du:e}");
        },
    );
}

#[test]
fn ph_lockstep_over_dds_matches_the_offline_fuzzy_loop_exactly() {
    netns::run_in_loopback_ns(
        "ph_lockstep_over_dds_matches_the_offline_fuzzy_loop_exactly",
        || {
            let times = "reference_times:=[0.0, 1200.0, 3600.0, 6000.0, 8400.0]";
            let values = "reference_values:=[7.0, 4.5, 6.5, 7.3, 5.5]";
            let ros = ros_loop(
                PlantKind::Ph,
                &[
                    "-p",
                    "plant:=ph",
                    "-p",
                    "duration:=10770.0",
                    "-p",
                    "wait_for_subscribers:=2",
                    "-p",
                    times,
                    "-p",
                    values,
                ],
            );
            check_received_states(&ros, 360);
            // ph_fig9: exact plant from the steady state of pH 7, the Fig. 9 programme, the fuzzy
            // controller with the node's default (50 cold-started FGM iterations per model).
            let offline = closed_loop::ph_fig9(
                PhController::Fuzzy,
                FuzzyConfig::default(),
                Preconditioner::Jacobi,
                Settings::plain(50),
                false,
            )
            .unwrap();
            assert_eq!(offline.samples.len(), 360);
            let (dx, du) = deviation(&ros, &offline);
            eprintln!("pH ROS vs offline: max |Δx| = {dx:.3e}, max |Δu| = {du:.3e}");
            // PhState carries the concentrations and the pH as plain float64: nothing is
            // converted, so the loop over DDS is the offline loop bit for bit.
            assert_eq!((dx, du), (0.0, 0.0));
            let _ = PhParams::default();
        },
    );
}
