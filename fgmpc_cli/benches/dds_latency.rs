//! Benchmark (not a test): state → command latency over DDS on loopback and the lockstep step
//! rate of the quadrotor loop. sim_node and mpc_node run as two RustDDS participants (threads
//! of this process, through the nodes' library entry points), the simulator in lockstep for
//! 10 000 steps (500 s simulated) after the method §3.1 start; latency is measured by the simulator
//! from publishing a state to receiving the command stamped with it.
//!
//! `cargo bench -p mpc_node --bench dds_latency [-- STEPS]`. Re-runs itself inside a
//! loopback-only network namespace (`unshare -n`, root) unless already in one: no DDS traffic
//! leaves loopback. Goals: p99 ≤ 1 ms, ≥ 2 000 steps/s.

use std::sync::atomic::{AtomicBool, Ordering};

use mpc_node::node::{self, NodeOptions};
use mpc_ros::args::RosArgs;
use mpc_ros::convert::PlantKind;
use mpc_ros::node::{NodeConfig, RosNode};
use sim_node::config::SimConfig;

fn main() -> anyhow::Result<()> {
    let steps: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(10_000);
    if let Some(code) = mpc_ros::netns::isolate("dds_latency").map_err(anyhow::Error::msg)? {
        std::process::exit(code);
    }
    let duration = format!("duration:={:?}", (steps - 1) as f64 * 0.05);
    let (_, ros) = RosArgs::parse(["--ros-args", "-p", &duration, "-p", "lockstep_timeout:=0.5"])?;
    let sim_config = SimConfig::from_parameters(&ros.parameters("/quadrotor/sim_node")?)?;
    let mut options = NodeOptions::defaults(PlantKind::Quadrotor);
    options.use_sim_time = true;
    let stop = AtomicBool::new(false);
    let (sim, controller) = std::thread::scope(|scope| {
        let controller = scope.spawn(|| {
            let mut n = RosNode::new(NodeConfig::new("mpc_node", "/quadrotor")?)?;
            node::run(&mut n, &options, &stop)
        });
        let sim =
            RosNode::new(NodeConfig::new("sim_node", "/quadrotor").map_err(anyhow::Error::from)?)
                .map_err(anyhow::Error::from)
                .and_then(|mut n| sim_node::run::run(&mut n, &sim_config, &AtomicBool::new(false)));
        stop.store(true, Ordering::SeqCst);
        let controller = controller
            .join()
            .map_err(|_| anyhow::anyhow!("mpc_node panicked"));
        anyhow::Ok((sim, controller))
    })?;
    let sim = sim?;
    let controller = controller??;
    let l = sim.latency;
    println!(
        "DDS lockstep benchmark, quadrotor, {} steps (Ts = 0.05 s)",
        sim.steps
    );
    println!(
        "  state → command latency: median {:.1} µs, p99 {:.1} µs, max {:.1} µs ({} samples)",
        l.median_us, l.p99_us, l.max_us, l.count
    );
    println!(
        "  lockstep rate: {:.0} steps/s ({:.2} s wall), missed deadlines {}",
        sim.steps_per_s, sim.wall_s, sim.missed_deadlines
    );
    let s = controller.solve_time;
    println!(
        "  controller step inside mpc_node: median {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        s.median_us, s.p99_us, s.max_us
    );
    println!(
        "  goals: p99 ≤ 1000 µs: {}; ≥ 2000 steps/s: {}",
        if l.p99_us <= 1000.0 { "met" } else { "NOT met" },
        if sim.steps_per_s >= 2000.0 {
            "met"
        } else {
            "NOT met"
        }
    );
    Ok(())
}
