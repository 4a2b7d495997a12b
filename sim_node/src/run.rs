//! The simulator loop: publish `/clock` and the state of step k, take the command stamped with
//! step k (zero-order hold), integrate to k + 1.
//!
//! Lockstep waits for that command (up to `lockstep_timeout` of wall time, then holds the last
//! one and counts a missed deadline), so a run is deterministic and as fast as the loop allows;
//! the wait from publishing the state to receiving its command is the state → command latency.
//! Paced mode advances one sample every `Ts / real_time_factor` of wall time and applies whatever
//! command arrived by then. Scenario references are published before the state of their step,
//! so the controller has them when it computes that step.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use mpc_core::plant::{quadrotor, PhParams, QuadrotorParams};
use mpc_core::sim::{Disturbed, LinearPlant, PhPlant, Plant, QuadrotorPlant};
use mpc_ros::msg::{
    Clock, Float64, FlowCommand, InputVector, LinearState, Odometry, PhState, PoseStamped,
    ReferenceVector, RosMessage, Time, WrenchStamped,
};
use mpc_ros::node::{Publisher, RosNode, Subscription};
use mpc_ros::qos;
use mpc_ros::ros2_client::log::LogLevel;
use serde::Serialize;

use crate::config::{Mode, SimConfig};
use crate::live::Live;
use mpc_ros::convert::{self, PlantKind};
use mpc_ros::latency::{LatencyHistogram, LatencyStats};

/// What a run did; printed by the binary as one `SIM_SUMMARY {json}` line on stdout.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct SimSummary {
    /// States published (steps k = 0 … n).
    pub steps: u64,
    /// Steps whose command did not arrive in time (lockstep timeout or paced deadline): the
    /// previous command was held.
    pub missed_deadlines: u64,
    /// State publish → matching command receipt, over the steps whose command arrived.
    pub latency: LatencyStats,
    /// Wall time of the stepping loop, s.
    pub wall_s: f64,
    /// Steps per wall second.
    pub steps_per_s: f64,
    /// Simulated time of the last state, s.
    pub final_time_s: f64,
}

/// The environment variable that makes a run report its progress: set to N, the simulator
/// prints a [`PROGRESS_TAG`] line ([`SimProgress`]) on stdout every N steps (the soak bench of
/// `fgmpc`; unset or 0: no progress lines).
pub const PROGRESS_VAR: &str = "FGMPC_SIM_PROGRESS";

/// The prefix of a progress line: `SIM_PROGRESS {json}`.
pub const PROGRESS_TAG: &str = "SIM_PROGRESS";

/// The figures of one progress interval (the steps since the previous progress line).
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct SimProgress {
    /// Steps so far.
    pub steps: u64,
    /// Wall seconds since the stepping loop started.
    pub wall_s: f64,
    /// State → command latency over the interval's steps.
    pub latency: LatencyStats,
    /// The interval's three largest latencies: (step, wall seconds since the loop started, µs).
    pub worst: Vec<(u64, f64, f64)>,
    /// Steps of the interval whose latency exceeded 1 ms.
    pub over_1ms: u64,
    /// Missed deadlines so far.
    pub missed_deadlines: u64,
}

/// The progress interval in steps ([`PROGRESS_VAR`]; 0: none).
fn progress_every() -> u64 {
    std::env::var(PROGRESS_VAR)
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0)
}

/// Prints the progress line of the steps whose latencies (µs, with their step and wall time)
/// are `interval`.
fn print_progress(summary: &SimSummary, wall_s: f64, interval: &[(u64, f64, f64)]) {
    use std::io::Write;
    let samples: Vec<f64> = interval.iter().map(|s| s.2).collect();
    let mut worst = interval.to_vec();
    worst.sort_by(|a, b| b.2.total_cmp(&a.2));
    worst.truncate(3);
    let p = SimProgress {
        steps: summary.steps,
        wall_s,
        latency: LatencyStats::of(&samples),
        worst,
        over_1ms: samples.iter().filter(|us| **us > 1000.0).count() as u64,
        missed_deadlines: summary.missed_deadlines,
    };
    if let Ok(json) = serde_json::to_string(&p) {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{PROGRESS_TAG} {json}");
        let _ = out.flush();
    }
}

/// The plant-specific topics.
enum Io {
    Quadrotor {
        state: Publisher<Odometry>,
        cmd: Subscription<WrenchStamped>,
        reference: Publisher<PoseStamped>,
    },
    Ph {
        state: Publisher<PhState>,
        cmd: Subscription<FlowCommand>,
        reference: Publisher<Float64>,
    },
    Linear {
        state: Publisher<LinearState>,
        cmd: Subscription<InputVector>,
        reference: Publisher<ReferenceVector>,
        nu: usize,
    },
}

impl Io {
    fn new(node: &mut RosNode, plant: PlantKind, nu: usize) -> Result<Self> {
        Ok(match plant {
            PlantKind::Quadrotor => Self::Quadrotor {
                state: node.publisher("state", qos::state())?,
                cmd: node.subscription("cmd", qos::command())?,
                reference: node.publisher("reference", qos::reference())?,
            },
            PlantKind::Ph => Self::Ph {
                state: node.publisher("state", qos::state())?,
                cmd: node.subscription("cmd", qos::command())?,
                reference: node.publisher("reference", qos::reference())?,
            },
            PlantKind::Linear => Self::Linear {
                state: node.publisher("state", qos::state())?,
                cmd: node.subscription("cmd", qos::command())?,
                reference: node.publisher("reference", qos::reference())?,
                nu,
            },
        })
    }

    /// (state subscribers, reference subscribers, command publishers) as discovery sees them.
    fn matched(&self, n: &RosNode) -> (usize, usize, usize) {
        match self {
            Self::Quadrotor {
                state,
                cmd,
                reference,
            } => (
                state.subscription_count(n),
                reference.subscription_count(n),
                cmd.publisher_count(n),
            ),
            Self::Ph {
                state,
                cmd,
                reference,
            } => (
                state.subscription_count(n),
                reference.subscription_count(n),
                cmd.publisher_count(n),
            ),
            Self::Linear {
                state,
                cmd,
                reference,
                ..
            } => (
                state.subscription_count(n),
                reference.subscription_count(n),
                cmd.publisher_count(n),
            ),
        }
    }

    fn publish_state(
        &self,
        plant: &mut dyn Plant,
        config: &SimConfig,
        stamp: Time,
        live: Option<&Live>,
    ) -> Result<()> {
        match self {
            Self::Quadrotor { state, .. } => {
                let mut x = [0.0; quadrotor::NX];
                plant.measure_state(&mut x)?;
                let d = &config.disturbances;
                if d.output_step.is_some() || d.output_noise.is_some() {
                    let mut y = [0.0; quadrotor::NY];
                    plant.measure(&mut y)?;
                    for (i, s) in quadrotor::OUTPUT_STATES.iter().enumerate() {
                        x[*s] = y[i];
                    }
                }
                let m = convert::odometry_from_state(&x, stamp);
                tap(live, state.topic(), stamp, &m);
                state.publish(m)?;
            }
            Self::Ph { state, .. } => {
                let mut x = [0.0; 3];
                plant.measure_state(&mut x)?;
                let mut y = [0.0];
                plant.measure(&mut y)?;
                let m = convert::ph_state_message(&x, y[0], stamp);
                tap(live, state.topic(), stamp, &m);
                state.publish(m)?;
            }
            Self::Linear { state, .. } => {
                let mut x = vec![0.0; plant.state_dim()];
                plant.measure_state(&mut x)?;
                let mut y = vec![0.0; plant.output_dim()];
                plant.measure(&mut y)?;
                let m = convert::linear_state_message(&x, &y, stamp);
                tap(live, state.topic(), stamp, &m);
                state.publish(m)?;
            }
        }
        Ok(())
    }

    fn publish_reference(&self, value: &[f64], stamp: Time, live: Option<&Live>) -> Result<()> {
        match self {
            Self::Quadrotor { reference, .. } => {
                let m = convert::pose_reference([value[0], value[1], value[2]], value[3], stamp);
                tap(live, reference.topic(), stamp, &m);
                reference.publish(m)?
            }
            Self::Ph { reference, .. } => {
                let m = Float64 { data: value[0] };
                tap(live, reference.topic(), stamp, &m);
                reference.publish(m)?
            }
            Self::Linear { reference, .. } => {
                let m = convert::reference_vector(value, stamp);
                tap(live, reference.topic(), stamp, &m);
                reference.publish(m)?
            }
        }
        Ok(())
    }

    /// The next command (stamp, input) within `timeout`.
    fn next_command(
        &self,
        timeout: Duration,
        live: Option<&Live>,
    ) -> Result<Option<(Time, Vec<f64>)>> {
        Ok(match self {
            Self::Quadrotor { cmd, .. } => cmd.recv_timeout(timeout)?.map(|(m, _)| {
                tap(live, cmd.topic(), m.header.stamp, &m);
                (m.header.stamp, convert::input_from_wrench(&m).to_vec())
            }),
            Self::Ph { cmd, .. } => cmd.recv_timeout(timeout)?.map(|(m, _)| {
                tap(live, cmd.topic(), m.header.stamp, &m);
                (m.header.stamp, vec![m.base_flow])
            }),
            // A command of the wrong length is held like a non-finite one (the plant keeps
            // its previous input).
            Self::Linear { cmd, nu, .. } => cmd.recv_timeout(timeout)?.map(|(m, _)| {
                tap(live, cmd.topic(), m.header.stamp, &m);
                let u = if m.u.len() == *nu {
                    m.u
                } else {
                    vec![f64::NAN; *nu]
                };
                (m.header.stamp, u)
            }),
        })
    }
}

/// Hands a message to the live view, if one is on.
fn tap<M: RosMessage>(live: Option<&Live>, topic: &str, stamp: Time, msg: &M) {
    if let Some(l) = live {
        l.log(topic, stamp, msg);
    }
}

fn build_plant(config: &SimConfig) -> Result<Box<dyn Plant>> {
    let d = config.disturbances.clone();
    let mut plant: Box<dyn Plant> = match config.plant {
        PlantKind::Quadrotor => {
            let mut p = QuadrotorPlant::new(QuadrotorParams::default());
            // The input "applied before t = 0" is the initial input: one zero-length hold.
            p.set_state(&config.initial_state)?;
            Box::new(Disturbed::new(p, d)?)
        }
        PlantKind::Ph => {
            let params = PhParams {
                sample_time_s: config.sample_time,
                ..PhParams::default()
            };
            let mut p = PhPlant::at_steady_state(params, config.initial_input[0]);
            p.set_state(&config.initial_state)?;
            Box::new(Disturbed::new(p, d)?)
        }
        PlantKind::Linear => {
            let model = config
                .model
                .as_deref()
                .ok_or_else(|| anyhow!("the linear plant needs its configuration"))?;
            let mut p = LinearPlant::from_config(model)?;
            p.set_input(&config.initial_input)?;
            Box::new(Disturbed::new(p, d)?)
        }
    };
    plant.set_state(&config.initial_state)?;
    Ok(plant)
}

/// Runs the simulator on `node` until the configured duration or `stop`.
///
/// # Errors
/// DDS failures, an integrator failure, or no controller within `startup_timeout`.
pub fn run(node: &mut RosNode, config: &SimConfig, stop: &AtomicBool) -> Result<SimSummary> {
    let mut plant = build_plant(config)?;
    let io = Io::new(node, config.plant, plant.input_dim())?;
    let clock = node.clock_publisher()?;
    let live = match config.foxglove {
        Some(addr) => {
            let l = Live::start(node, config.plant, addr)?;
            node.log(
                LogLevel::Info,
                Time::default(),
                &format!("live view for Foxglove on ws://{}", l.addr()),
            );
            Some(l)
        }
        None => None,
    };
    let live = live.as_ref();
    let ts_ns = (config.sample_time * 1e9).round() as i64;
    let last_step = config
        .duration
        .map(|d| (d / config.sample_time + 1e-9).floor() as u64);
    let stopped = || stop.load(Ordering::SeqCst);

    // Wait until the controller (and a recorder) can hear us, so that no step is lost.
    let begin = Instant::now();
    let need_refs = if config.references.is_empty() {
        0
    } else {
        config.wait_for_subscribers
    };
    let need_cmd = usize::from(config.mode == Mode::Lockstep);
    loop {
        let (s, r, c) = io.matched(node);
        if s >= config.wait_for_subscribers && r >= need_refs && c >= need_cmd {
            break;
        }
        if stopped() {
            return Ok(SimSummary::default());
        }
        if begin.elapsed().as_secs_f64() > config.startup_timeout {
            bail!(
                "no controller after {} s: {s} state subscriber(s) of {} wanted, {r} reference \
                 subscriber(s), {c} command publisher(s)",
                config.startup_timeout,
                config.wait_for_subscribers
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Discovery is not symmetric in time: give the peers a moment to match us back.
    std::thread::sleep(Duration::from_millis(200));
    node.log(
        LogLevel::Info,
        Time::default(),
        &format!(
            "simulating {} ({:?}, Ts = {} s{})",
            config.plant.name(),
            config.mode,
            config.sample_time,
            config
                .duration
                .map_or(String::new(), |d| format!(", {d} s"))
        ),
    );

    let mut u = config.initial_input.clone();
    let mut next_reference = 0;
    let mut summary = SimSummary::default();
    // Folded as they come: a run of any length keeps the same memory.
    let mut latencies = LatencyHistogram::new();
    let every = progress_every();
    let mut interval: Vec<(u64, f64, f64)> = vec![];
    let mut loop_start = Instant::now();
    let mut k: u64 = 0;
    loop {
        let stamp = Time::from_nanos(k as i64 * ts_ns);
        let t = k as f64 * config.sample_time;
        while next_reference < config.references.len()
            && config.references[next_reference].time_s <= t + 1e-9
        {
            io.publish_reference(&config.references[next_reference].value, stamp, live)?;
            next_reference += 1;
        }
        let publish = |plant: &mut dyn Plant| -> Result<Instant> {
            let c = Clock { clock: stamp };
            tap(live, "/clock", stamp, &c);
            clock.publish(c)?;
            io.publish_state(plant, config, stamp, live)?;
            if let Some(l) = live {
                l.poll();
            }
            Ok(Instant::now())
        };
        if k == 0 && config.start_on_stdin {
            let mut held = 0u32;
            let started = hold_until_start(
                || {
                    held += 1;
                    // Step 0's references again with each repeat of step 0: a volatile reader
                    // that matched before its keys were exchanged (the secured recorder's) lost
                    // the first. Same stamp, so a recorder stores it once.
                    if held > 1 {
                        for r in &config.references[..next_reference] {
                            io.publish_reference(&r.value, stamp, live)?;
                        }
                    }
                    publish(plant.as_mut()).map(|_| ())
                },
                config.startup_timeout,
                &stopped,
                std::io::stdin(),
            )?;
            if !started {
                return Ok(summary);
            }
            node.log(
                LogLevel::Info,
                stamp,
                &format!(
                    "start gate: step 0 held for {:.2} s (published {}) until `start`",
                    loop_start.elapsed().as_secs_f64(),
                    if held == 1 {
                        "once".to_string()
                    } else {
                        format!("{held} times")
                    }
                ),
            );
            loop_start = Instant::now();
        }
        let mut sent = publish(plant.as_mut())?;
        summary.steps += 1;
        summary.final_time_s = t;

        // Wait for the command of this step (lockstep) or for the next sample time (paced).
        let deadline = match config.mode {
            Mode::Lockstep => None,
            Mode::Paced { real_time_factor } => Some(
                loop_start
                    + Duration::from_secs_f64(
                        (k + 1) as f64 * config.sample_time / real_time_factor,
                    ),
            ),
        };
        let patience = if k == 0 {
            config.startup_timeout
        } else {
            config.lockstep_timeout
        };
        let step_start = Instant::now();
        let mut got = false;
        loop {
            if stopped() {
                break;
            }
            let now = Instant::now();
            let remaining = match deadline {
                Some(d) if now >= d => break,
                Some(d) => d - now,
                None => {
                    let waited = now - step_start;
                    if waited.as_secs_f64() >= patience {
                        break;
                    }
                    // Before the first command, repeat step 0 now and then: the first state
                    // can be lost while the peers finish matching (the controller answers a
                    // repeated stamp with the same command).
                    if k == 0 && !got && now - sent > Duration::from_millis(250) {
                        sent = publish(plant.as_mut())?;
                    }
                    Duration::from_secs_f64(patience) - waited
                }
            };
            match io.next_command(remaining.min(Duration::from_millis(50)), live)? {
                Some((s, input)) if s == stamp => {
                    if !got {
                        let us = sent.elapsed().as_secs_f64() * 1e6;
                        latencies.record(us);
                        if every > 0 {
                            interval.push((k, loop_start.elapsed().as_secs_f64(), us));
                        }
                    }
                    got = true;
                    u = input;
                    if deadline.is_none() {
                        break;
                    }
                }
                // A late command of an earlier step (paced mode) is still the latest command.
                Some((s, input)) if s < stamp && deadline.is_some() => u = input,
                _ => {}
            }
        }
        if stopped() {
            break;
        }
        if !got {
            summary.missed_deadlines += 1;
            node.log(
                LogLevel::Warn,
                stamp,
                &format!("no command for t = {t} s in time: holding the last one"),
            );
        }
        if every > 0 && (summary.steps % every == 0 || last_step.is_some_and(|n| k >= n)) {
            print_progress(&summary, loop_start.elapsed().as_secs_f64(), &interval);
            interval.clear();
        }
        if last_step.is_some_and(|n| k >= n) {
            break;
        }
        plant
            .step(&u, config.sample_time)
            .map_err(|e| anyhow!("plant step at t = {t} s: {e}"))?;
        k += 1;
    }
    summary.wall_s = loop_start.elapsed().as_secs_f64();
    summary.steps_per_s = summary.steps as f64 / summary.wall_s.max(1e-9);
    summary.latency = latencies.stats();
    node.log(
        LogLevel::Info,
        Time::from_nanos(k as i64 * ts_ns),
        &format!(
            "done: {} steps, {} missed deadlines, {:.0} steps/s",
            summary.steps, summary.missed_deadlines, summary.steps_per_s
        ),
    );
    Ok(summary)
}

/// `start_gate:=stdin` ([`crate::config`]): publishes step 0 every 250 ms until a line `start`
/// arrives on `input` (standard input). `Ok(false)` when stopped first.
///
/// # Errors
/// The input ended or failed before `start`, or `startup_timeout` passed.
fn hold_until_start(
    mut publish: impl FnMut() -> Result<()>,
    startup_timeout: f64,
    stopped: &impl Fn() -> bool,
    input: impl std::io::Read + Send + 'static,
) -> Result<bool> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut input = std::io::BufReader::new(input);
        let mut line = String::new();
        loop {
            line.clear();
            match std::io::BufRead::read_line(&mut input, &mut line) {
                Ok(0) | Err(_) => {
                    let _ = tx.send(false);
                    return;
                }
                Ok(_) if line.trim() == "start" => {
                    let _ = tx.send(true);
                    return;
                }
                Ok(_) => {}
            }
        }
    });
    let begin = Instant::now();
    loop {
        if stopped() {
            return Ok(false);
        }
        if begin.elapsed().as_secs_f64() > startup_timeout {
            bail!("start_gate:=stdin: no `start` on standard input within {startup_timeout} s");
        }
        publish()?;
        match rx.recv_timeout(Duration::from_millis(250)) {
            Ok(true) => return Ok(true),
            Ok(false) | Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                bail!("start_gate:=stdin: standard input ended before a line `start`")
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_start_gate_holds_step_0_until_start() {
        let never = || false;
        let hold = |input: &'static [u8], stopped: &dyn Fn() -> bool| {
            let mut published = 0;
            let r = hold_until_start(
                || {
                    published += 1;
                    Ok(())
                },
                5.0,
                &stopped,
                input,
            );
            (r.map_err(|e| e.to_string()), published)
        };
        // Step 0 is published before the input is waited for (again every 250 ms while the
        // reader has not answered); other lines are ignored.
        for input in [&b"start\n"[..], b"go\n  start  \n"] {
            let (r, published) = hold(input, &never);
            assert_eq!(r, Ok(true));
            assert!(published >= 1);
        }
        let (r, published) = hold(b"", &never);
        assert!(
            r.as_ref()
                .is_err_and(|e| e.contains("standard input ended before a line `start`")),
            "{r:?}"
        );
        assert!(published >= 1);
        assert_eq!(hold(b"", &|| true), (Ok(false), 0));
    }

    #[test]
    fn percentiles_use_nearest_rank() {
        let samples: Vec<f64> = (1..=200).map(f64::from).collect();
        let s = LatencyStats::of(&samples);
        assert_eq!(
            (s.count, s.median_us, s.p99_us, s.max_us),
            (200, 100.0, 198.0, 200.0)
        );
        assert_eq!(LatencyStats::of(&[]), LatencyStats::default());
    }

    #[test]
    fn plants_start_where_configured() {
        let mut config = SimConfig::from_parameters(&Default::default()).unwrap();
        let plant = build_plant(&config).unwrap();
        assert_eq!(plant.state(), &config.initial_state[..]);
        config.plant = PlantKind::Ph;
        config.initial_state = PhParams::default().steady_state(0.3).unwrap().to_vec();
        config.initial_input = vec![0.3];
        let plant = build_plant(&config).unwrap();
        assert_eq!(plant.applied_input(), &[0.3]);
        config.plant = PlantKind::Linear;
        assert!(build_plant(&config).is_err(), "no model");
        config.model = Some(Box::new(
            mpc_core::design::ControllerConfig::from_yaml(
                "model: { kind: linear, a: [[0.5, 0], [0, 0.2]], b: [[1], [0]], c: [[1, 1]], \
                 time: discrete }\nsample_time: 0.5\nprediction_horizon: 4\ncontrol_horizon: 1\n\
                 output_weights: [1]\ninput_rate_weights: [1]\ninput_min: [-1]\ninput_max: [1]\n",
                "t.yaml",
            )
            .unwrap(),
        ));
        config.initial_state = vec![1.0, 2.0];
        config.initial_input = vec![3.0];
        config.sample_time = 0.5;
        let mut plant = build_plant(&config).unwrap();
        assert_eq!(plant.state(), &[1.0, 2.0]);
        assert_eq!(plant.applied_input(), &[1.0], "clamped into the box");
        plant.step(&[0.5], 0.5).unwrap();
        assert_eq!(plant.state(), &[1.0, 0.4]);
    }
}
