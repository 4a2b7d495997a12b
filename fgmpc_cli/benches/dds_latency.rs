//! Benchmark (not a test): state → command latency over DDS on loopback and the lockstep step
//! rate of the quadrotor loop, with the nodes as separate processes exactly as `fgmpc run`
//! starts them: this bench calls [`fgmpc::run::run`], which starts the release binaries
//! `sim_node` and `mpc_node` (next to the bench's own directory, `target/release/`), records
//! nothing to disk but listens on every topic as a third participant, and collects the nodes'
//! `SIM_SUMMARY` / `MPC_SUMMARY` lines. The simulator runs in lockstep for STEPS steps (default
//! 10 000, i.e. 499.95 s simulated at Ts = 0.05 s) from the method §3.1 start; the latency is
//! measured by the simulator from publishing a state to receiving the command stamped with it.
//!
//! `cargo bench -p fgmpc --bench dds_latency [-- STEPS]`. The bench first builds the two nodes
//! itself (`cargo build --release -p sim_node -p mpc_node`, so that they are never stale) and
//! fails naming that command if it cannot. It re-runs
//! itself inside a loopback-only network namespace (`unshare -n`, root) and refuses to start DDS
//! anywhere else: no DDS traffic leaves loopback. Goals: p99 ≤ 1 ms, ≥ 2 000 steps/s.

use std::process::Command;

use anyhow::{bail, Context};
use fgmpc::run::{self, RunOptions, TimeMode};
use mpc_ros::convert::PlantKind;
use mpc_ros::{netns, signals};

/// Sample time of the quadrotor loop, s.
const TS: f64 = 0.05;

/// Builds the node binaries `fgmpc run` starts (release, next to `target/release/deps/` where
/// this bench runs), outside the namespace: cargo may need the network there for nothing, but
/// the namespace has none.
fn build_nodes() -> anyhow::Result<()> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.toml");
    let command = "cargo build --release -p sim_node -p mpc_node";
    eprintln!("dds_latency: {command}");
    let status = Command::new(&cargo)
        .args([
            "build",
            "--release",
            "--quiet",
            "--manifest-path",
            manifest,
            "-p",
            "sim_node",
            "-p",
            "mpc_node",
        ])
        .status()
        .with_context(|| format!("starting cargo; build the nodes yourself: {command}"))?;
    if !status.success() {
        bail!("building the nodes failed ({status}); run: {command}");
    }
    for name in ["sim_node", "mpc_node"] {
        run::sibling_binary(name).with_context(|| format!("after `{command}`"))?;
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let steps: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(10_000);
    if steps < 2 {
        bail!("STEPS must be at least 2, got {steps}");
    }
    let inside = netns::interfaces() == ["lo"];
    if !inside {
        build_nodes()?;
    }
    if let Some(code) = netns::isolate("dds_latency").map_err(anyhow::Error::msg)? {
        std::process::exit(code);
    }
    // `isolate` would also accept a localhost-only environment; this bench does not.
    if netns::interfaces() != ["lo"] {
        bail!(
            "dds_latency runs DDS only inside a loopback-only network namespace (root and \
             `unshare` needed); interfaces here: {:?}",
            netns::interfaces()
        );
    }
    let stop = signals::install().map_err(anyhow::Error::msg)?;
    let options = RunOptions {
        plant: PlantKind::Quadrotor,
        duration: Some((steps - 1) as f64 * TS),
        record: None,
        mode: TimeMode::Lockstep,
        config: None,
        backend: None,
        foxglove: None,
    };
    let report = run::run(&options, stop)?;
    let s = &report.sim;
    let l = &s.latency;
    let c = &report.node.solve_time;
    println!(
        "DDS lockstep benchmark: quadrotor, sim_node and mpc_node as separate processes (as `fgmpc run`), \
         loopback-only network namespace"
    );
    println!(
        "{} steps (Ts = {TS} s, {:.2} s simulated), {:.2} s wall\n",
        s.steps, s.final_time_s, s.wall_s
    );
    println!(
        "{:<44} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "µs", "median", "p99", "p99.9", "max", "samples"
    );
    println!(
        "{:<44} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}",
        "state → command latency (measured by sim_node)",
        l.median_us,
        l.p99_us,
        l.p999_us,
        l.max_us,
        l.count
    );
    println!(
        "{:<44} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}",
        "controller step inside mpc_node", c.median_us, c.p99_us, c.p999_us, c.max_us, c.count
    );
    println!(
        "\nlockstep rate: {:.0} steps/s; missed deadlines (no command within the lockstep timeout, {} s): {} of {}",
        s.steps_per_s,
        run::LOCKSTEP_TIMEOUT_S,
        s.missed_deadlines,
        s.steps
    );
    println!(
        "goals: p99 ≤ 1000 µs: {}; ≥ 2000 steps/s: {}; largest command bound violation {:.1e}",
        if l.p99_us <= 1000.0 { "met" } else { "NOT met" },
        if s.steps_per_s >= 2000.0 {
            "met"
        } else {
            "NOT met"
        },
        report.bound_violation
    );
    println!("\n`fgmpc run`'s summary of the same run:\n{}", report.text);
    Ok(())
}
