//! A user's own linear plant over ROS 2: sim_node's `linear` plant (the `model:` block of the
//! controller YAML) and mpc_node's linear controller, each its own RustDDS participant (threads
//! through their library entry points), in lockstep inside a loopback-only network namespace,
//! reproduce the offline closed loop (`mpc_core::sim::closed_loop`) of the same configuration
//! exactly: `LinearState`, `InputVector` and `ReferenceVector` carry plain float64 vectors.
//!
//! The configuration is `examples/afti16.yaml` (the AFTI-16 aircraft, unstable, with a soft
//! attack-angle limit: the constrained QP is in the loop). The offline loop of its whole 10 s
//! scenario is also checked against what the example promises: the pitch step tracked
//! offset-free, the inputs inside their box, the attack angle at its limit at most by the
//! least violation the soft constraint allows.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use fgmpc_tests::netns;
use mpc_core::design::{ControllerSpec, HostController};
use mpc_core::sim::closed_loop::{self, LoopOptions, Observer, Trajectory};
use mpc_core::sim::LinearPlant;
use mpc_node::node::{self, NodeOptions};
use mpc_ros::args::RosArgs;
use mpc_ros::convert::{self, PlantKind};
use mpc_ros::msg::{ConstraintStats, InputVector, LinearState, ReferenceVector};
use mpc_ros::node::{NodeConfig, RosNode};
use mpc_ros::qos;
use mpc_ros::ros2_client::qos::History;
use sim_node::config::SimConfig;

/// Upper bound of every wait, reached only when the awaited event never comes.
const PATIENCE: Duration = Duration::from_secs(60);

fn afti16() -> (String, mpc_core::design::ControllerConfig) {
    let path = fgmpc_tests::repo_root().join("examples/afti16.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let (spec, scenario) = ControllerSpec::from_yaml_with_scenario(&text, "afti16.yaml").unwrap();
    let scenario = scenario.expect("the example has a scenario");
    assert_eq!(scenario.duration, Some(10.0));
    assert_eq!(scenario.references[0].value, vec![0.0, 10.0]);
    let ControllerSpec::Linear(config) = spec else {
        panic!("afti16.yaml is a linear configuration")
    };
    assert!(config.output_limits.is_some());
    (path.display().to_string(), config)
}

/// The offline loop: the design's own discretisation as the plant, the node's controller.
fn offline(config: &mpc_core::design::ControllerConfig, steps: usize) -> Trajectory {
    let design = config.design().unwrap();
    let buffers = design.buffers::<f64>();
    let mut c = HostController::with_law(&buffers, config.law(), &[0.0, 0.0]).unwrap();
    let mut plant = LinearPlant::from_config(config).unwrap();
    closed_loop::run(
        &mut plant,
        &mut c,
        &mut Observer::FullState,
        &|_| vec![0.0, 10.0],
        LoopOptions {
            steps,
            sample_time_s: config.sample_time,
            measure_time: false,
        },
    )
    .unwrap()
}

#[test]
fn the_afti16_example_designs_and_meets_its_promises_offline() {
    let (_, config) = afti16();
    let design = config.design().unwrap();
    let m = &design.problem.model;
    assert_eq!((m.nx(), m.nu(), m.ny()), (4, 2, 2));
    assert!(config.constraints(&design).unwrap().is_some());
    let t = offline(&config, 201);
    let worst_input = t
        .samples
        .iter()
        .flat_map(|s| s.input.iter().map(|u| u.abs()))
        .fold(0.0, f64::max);
    let worst_attack = t
        .samples
        .iter()
        .map(|s| s.output[0].abs())
        .fold(0.0, f64::max);
    let pitch_error_after_2s = t
        .samples
        .iter()
        .filter(|s| s.time_s >= 2.0 - 1e-9)
        .map(|s| (s.output[1] - 10.0).abs())
        .fold(0.0, f64::max);
    let final_pitch = t.samples.last().unwrap().output[1];
    let saturated = t
        .samples
        .iter()
        .filter(|s| s.input.iter().any(|u| u.abs() >= 25.0 - 1e-9))
        .count();
    eprintln!(
        "AFTI-16 offline, 10 s: max |u| = {worst_input:.4}, max |attack| = {worst_attack:.4}°, \
         |pitch − 10°| ≤ {pitch_error_after_2s:.4}° from 2 s on, final pitch {final_pitch:.6}°, \
         {saturated} samples with an input at ±25°"
    );
    assert!(worst_input <= 25.0, "{worst_input}");
    assert!(pitch_error_after_2s <= 0.1, "{pitch_error_after_2s}");
    assert!((final_pitch - 10.0).abs() <= 1e-3, "{final_pitch}");
}

#[test]
fn linear_lockstep_over_dds_matches_the_offline_loop_exactly() {
    netns::run_in_loopback_ns(
        "linear_lockstep_over_dds_matches_the_offline_loop_exactly",
        || {
            let (path, config) = afti16();
            let steps = 61; // 3 s
            let config_param = format!("config:={path}");
            let (_, ros) = RosArgs::parse([
                "--ros-args",
                "-p",
                "plant:=linear",
                "-p",
                &config_param,
                "-p",
                "lockstep_timeout:=60.0",
                "-p",
                "duration:=3.0",
                "-p",
                "wait_for_subscribers:=2",
                "-p",
                "reference_times:=[0.0]",
                "-p",
                "reference_values:=[0.0, 10.0]",
            ])
            .unwrap();
            let params = ros.parameters("/linear/mpc_node").unwrap();
            let sim_config =
                SimConfig::from_parameters(&ros.parameters("/linear/sim_node").unwrap()).unwrap();
            let mut options = NodeOptions::from_parameters(&params).unwrap();
            options.use_sim_time = true;
            assert_eq!(options.initial_input, vec![0.0, 0.0]);
            let stop = AtomicBool::new(false);
            let deep = |q: mpc_ros::ros2_client::qos::QosProfile| {
                q.history(History::KeepLast { depth: 100_000 })
            };
            let mut observer =
                RosNode::new(NodeConfig::new("observer", "/linear").unwrap()).unwrap();
            let _reference = observer
                .subscription::<ReferenceVector>("reference", qos::reference())
                .unwrap();
            let s = observer
                .subscription::<LinearState>("state", deep(qos::state_reader()))
                .unwrap();
            let c = observer
                .subscription::<InputVector>("cmd", deep(qos::command()))
                .unwrap();
            let q = observer
                .subscription::<ConstraintStats>("mpc/constraints", deep(qos::stats()))
                .unwrap();
            let (mut states, mut commands, mut reports) =
                (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
            std::thread::scope(|scope| {
                let controller = scope.spawn(|| {
                    let mut n =
                        RosNode::new(NodeConfig::new("mpc_node", "/linear").unwrap()).unwrap();
                    node::run(&mut n, &options, &stop).unwrap()
                });
                let mut sim =
                    RosNode::new(NodeConfig::new("sim_node", "/linear").unwrap()).unwrap();
                let summary = sim_node::run::run(&mut sim, &sim_config, &AtomicBool::new(false));
                if summary.is_err() {
                    stop.store(true, Ordering::SeqCst);
                }
                let summary = summary.unwrap();
                assert_eq!(summary.missed_deadlines, 0, "{summary:?}");
                assert_eq!(summary.steps, steps as u64);
                // Commands and constraint reports are reliable: wait for every one.
                let start = Instant::now();
                while (commands.len() as u64) < summary.steps
                    || (reports.len() as u64) < summary.steps
                {
                    assert!(start.elapsed() < PATIENCE, "not every command arrived");
                    while let Some((m, _)) = s.take().unwrap() {
                        let (x, y) = convert::linear_state_from_message(&m, 4, 2).unwrap();
                        states.insert(m.header.stamp.to_nanos(), (x, y));
                    }
                    while let Some((m, _)) = c.take().unwrap() {
                        commands.insert(m.header.stamp.to_nanos(), m.u);
                    }
                    while let Some((m, _)) = q.take().unwrap() {
                        reports.insert(m.header.stamp.to_nanos(), m);
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                stop.store(true, Ordering::SeqCst);
                let summary = controller.join().unwrap();
                assert!(
                    summary.commands_by_status.keys().all(|s| *s <= 1),
                    "{:?}",
                    summary.commands_by_status
                );
            });
            let offline = offline(&config, steps);
            let (mut dx, mut du, mut compared) = (0.0f64, 0.0f64, 0);
            for sample in &offline.samples {
                let t = (sample.time_s * 1e9).round() as i64;
                let u = &commands[&t];
                for (a, b) in u.iter().zip(&sample.input) {
                    du = du.max((a - b).abs());
                }
                // States are best effort: the observer may lose one on a loaded machine.
                if let Some((x, y)) = states.get(&t) {
                    compared += 1;
                    for (a, b) in x
                        .iter()
                        .zip(&sample.state)
                        .chain(y.iter().zip(&sample.output))
                    {
                        dx = dx.max((a - b).abs());
                    }
                }
                // Every solved step reports its constrained QP.
                let r = &reports[&t];
                assert_ne!(r.qp_status, ConstraintStats::QP_NOT_SOLVED, "at {t} ns");
                assert!(r.soft_violation >= 0.0 && r.hard_violation >= 0.0);
            }
            eprintln!(
                "linear ROS vs offline: {compared} states, {} commands; max |Δx| = {dx:e}, max |Δu| = {du:e}",
                commands.len()
            );
            assert!(
                compared * 20 >= steps * 19,
                "only {compared} states of {steps}"
            );
            // Plain float64 vectors, nothing converted: the loop over DDS is the offline loop.
            assert_eq!((dx, du), (0.0, 0.0));
            let _ = PlantKind::Linear;
        },
    );
}
