//! `fgmpc run`: the closed loop over ROS 2. Starts `sim_node` and `mpc_node` as separate
//! processes (the binaries next to `fgmpc`) inside a loopback-only network namespace, runs the
//! plant's scenario, records every topic of the loop into a rosbag2 MCAP file, stops both nodes
//! with SIGINT, and prints the control summary and the DDS figures.
//!
//! Recording: this process is a third DDS participant and records with the same [`Recorder`] as
//! `fgmpc record`, restricted to the plant's topics. Every message is stored with simulated time
//! as both log and publish time (its header stamp; the latest `/clock` sent before it for the pH
//! reference), ordered by (time, topic), so a deterministic lockstep run writes identical bytes
//! (in lockstep the node reports `solve_time_us = 0` for that reason). Repeats of one stamp on
//! one topic (the simulator repeats step 0 until the controller answers) are stored once. The bag
//! carries the controller configuration in a metadata record `fgmpc` (`controller`: the YAML of
//! [`ControllerSpec`], `plant`, `mode`, `duration_s`; `initial_input` when the scenario sets
//! one), so `fgmpc replay` can rebuild the controller. The summary is computed from the stored
//! messages as [`Recorder::poll_with`] hands them over, streaming: counts, running maxima,
//! "last sample outside the band" for settling, the references (one per set-point change);
//! only the newest 256 states and commands wait, to be folded in stamp order, so
//! the memory of a run does not grow with its length (`cargo bench -p fgmpc --bench soak`).
//!
//! `fgmpc run linear --config FILE` simulates the configuration's own `model:` block (sim_node's
//! `linear` plant) under its controller; the file's optional `scenario` section
//! ([`mpc_core::design::Scenario`]) sets duration (default 10 s), references (default zero),
//! initial state and input (default zero) — for any plant. A controller with input-rate bounds
//! or output limits also has `mpc/constraints` (`mpc_msgs/ConstraintStats`) recorded.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use mpc_core::plant::{quadrotor, PhParams, QuadrotorParams};
use mpc_core::sim::closed_loop::PH_PROGRAMME;
use mpc_ros::convert::{self, PlantKind};
use mpc_ros::latency::LatencyStats;
use mpc_ros::msg::{
    from_cdr, ConstraintStats, Float64, FlowCommand, InputVector, LinearState, Odometry, PhState,
    PoseStamped, ReferenceVector, SolverStats, WrenchStamped,
};
use mpc_ros::node::{NodeConfig, RosNode};
use mpc_ros::{netns, signals};
use sim_node::run::{SimProgress, SimSummary};

use crate::live;
use crate::recorder::Recorder;
use mpc_core::design::{ControllerSpec, Scenario};
use mpc_node::node::NodeSummary;

/// How simulated time runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeMode {
    /// As fast as the loop allows, deterministic.
    Lockstep,
    /// Simulated seconds per wall second.
    Realtime(f64),
}

/// What `fgmpc run` was asked for.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// Which plant.
    pub plant: PlantKind,
    /// Simulated seconds (default: the scenario's length).
    pub duration: Option<f64>,
    /// Bag to write.
    pub record: Option<PathBuf>,
    /// Time mode.
    pub mode: TimeMode,
    /// Controller configuration file (default: the plant's default controller).
    pub config: Option<PathBuf>,
    /// mpc_node's `backend` parameter (`None`: in-process), see [`mpc_node::link`].
    pub backend: Option<String>,
    /// Serve the topics to the Foxglove app on this loopback address ([`crate::live`]).
    pub foxglove: Option<std::net::SocketAddr>,
}

/// A sibling binary of the running executable (`target/…/sim_node` next to `fgmpc`).
///
/// # Errors
/// It does not exist.
pub fn sibling_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("path of the running executable")?;
    let mut dirs = vec![];
    if let Some(d) = exe.parent() {
        dirs.push(d.to_path_buf());
        // Test and bench executables live one level down, in deps/.
        if let Some(up) = d.parent() {
            dirs.push(up.to_path_buf());
        }
    }
    dirs.iter()
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            anyhow!(
                "{name} not found next to {} (build it: cargo build --release -p {})",
                exe.display(),
                if name == "sim_node" {
                    "sim_node"
                } else {
                    "mpc_node"
                }
            )
        })
}

/// The scenario: (duration s, reference times, reference values flattened), the file's
/// `scenario` section where it gives them, else the plant's own (a linear plant: 10 s, a zero
/// reference of its `ny` outputs from t = 0).
fn scenario(plant: PlantKind, file: Option<&Scenario>, ny: usize) -> (f64, Vec<f64>, Vec<f64>) {
    let (duration, mut times, mut values) = builtin_scenario(plant, ny);
    if let Some(s) = file {
        if !s.references.is_empty() {
            times = s.references.iter().map(|r| r.time).collect();
            values = s.references.iter().flat_map(|r| r.value.clone()).collect();
        }
        if let Some(d) = s.duration {
            return (d, times, values);
        }
    }
    (duration, times, values)
}

fn builtin_scenario(plant: PlantKind, ny: usize) -> (f64, Vec<f64>, Vec<f64>) {
    match plant {
        PlantKind::Linear => (10.0, vec![0.0], vec![0.0; ny]),
        // method §3.1: from the paper's initial state to hover at (0, 0, 1), about 10 s.
        PlantKind::Quadrotor => (
            10.0,
            vec![0.0],
            vec![0.0, 0.0, quadrotor::HOVER_ALTITUDE, 0.0],
        ),
        // The set-point programme of Fig. 9: 7 → 4.5 → 6.5 → 7.3 → 5.5.
        PlantKind::Ph => {
            let (mut t, mut times, mut values) = (0.0, vec![], vec![]);
            for (ph, minutes) in PH_PROGRAMME {
                times.push(t);
                values.push(ph);
                t += minutes * 60.0;
            }
            (t, times, values)
        }
    }
}

pub(crate) fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// The topics of one plant's loop, in the order [`crate::recorder::Recorder`] breaks ties of
/// log time with: clock, state, command, reference, stats (and the constraint stats of a
/// controller with constraints beyond the box).
fn plant_topics(plant: PlantKind, constraints: bool) -> Vec<String> {
    let p = plant.name();
    let mut topics = vec![
        "/clock".to_string(),
        format!("/{p}/state"),
        format!("/{p}/cmd"),
        format!("/{p}/reference"),
        format!("/{p}/mpc/stats"),
    ];
    if constraints {
        topics.push(format!("/{p}/mpc/constraints"));
    }
    topics
}

/// How many of the newest stamps wait before their state or command is folded into the summary
/// statistics: messages of a step may reach the recorder out of order (the pH reference is
/// handed over once the next `/clock` has arrived), and the statistics need them in stamp order
/// with the reference in force known. 256 samples is far more than any DDS delivery skew.
const ANALYSIS_LAG: usize = 256;

/// How many states wait for the first reference at most (a scenario whose first reference comes
/// late: the summary measures the samples before it against that first one); beyond, they are
/// folded without one.
const ANALYSIS_REFERENCE_WAIT: usize = 1 << 16;

/// "Settled from when on": the stamp of the sample after the last one outside a band, folded
/// sample by sample in stamp order.
#[derive(Default, Clone, Copy)]
struct Settling {
    /// Some sample was outside the band.
    left: bool,
    /// The last sample was outside the band (not settled yet).
    outside: bool,
    /// The stamp of the first sample after the last one outside.
    since: Option<i64>,
}

impl Settling {
    fn fold(&mut self, t: i64, outside: bool) {
        if outside {
            self.left = true;
            self.outside = true;
            self.since = None;
        } else if self.outside {
            self.outside = false;
            self.since = Some(t);
        }
    }

    /// `None`: never outside; `Some(None)`: outside at the last sample; `Some(Some(t))`: inside
    /// from `t` on.
    fn result(&self) -> Option<Option<i64>> {
        self.left.then_some(self.since)
    }
}

/// One output of a linear plant: when it last left a band that is known only at the end (1 % of
/// the largest reference step, over all references recorded), folded in stamp order. Kept: the
/// samples whose |error| exceeds that of every later sample (the only candidates for "the last
/// sample outside" of any band), above the band the references so far give (the final band is
/// at least that), with the stamp of the sample after each.
#[derive(Default)]
struct LinearOutput {
    first: Option<i64>,
    last_error: f64,
    /// (|error|, stamp of the next sample), |error| strictly decreasing.
    candidates: Vec<(f64, Option<i64>)>,
    /// The newest candidate is the newest sample (its successor is not known yet).
    newest_is_candidate: bool,
}

impl LinearOutput {
    fn fold(&mut self, t: i64, error: f64, band_so_far: f64) {
        if self.newest_is_candidate {
            if let Some(c) = self.candidates.last_mut() {
                c.1 = Some(t);
            }
        }
        self.first.get_or_insert(t);
        self.last_error = error;
        let e = error.abs();
        while self
            .candidates
            .last()
            .is_some_and(|c| c.0 <= e || c.0 <= band_so_far)
        {
            self.candidates.pop();
        }
        self.newest_is_candidate = e > band_so_far;
        if self.newest_is_candidate {
            self.candidates.push((e, None));
        }
    }

    /// From when on the output stays within ±`band` (`None`: not within the run).
    fn settled(&self, band: f64) -> Option<i64> {
        match self.candidates.iter().rev().find(|c| c.0 > band) {
            Some(c) => c.1,
            None => self.first,
        }
    }
}

/// One set-point of the pH programme: its samples' settling (±0.1) and final error.
struct PhSegment {
    start: i64,
    reference: f64,
    last: Option<f64>,
    settling: Settling,
}

/// The summary statistics of the recorded loop, computed as the messages arrive (streaming: the
/// memory does not grow with the length of the run, see [`ANALYSIS_LAG`]): counts of states and
/// commands, solver status counts, the references (time, value) in arrival order (one per
/// set-point change), the settling and final errors, the largest bound and rate violation of
/// the commands, the largest output-limit violation of a linear plant, the constraint reports
/// (status counts, largest soft violation, most iterations).
struct Analysis {
    plant: PlantKind,
    /// [`ANALYSIS_LAG`] (smaller in the tests).
    lag: usize,
    /// Input box, hard rate bounds and their slack (see [`Analysis::new`]).
    lo: Vec<f64>,
    hi: Vec<f64>,
    rate_max: Option<Vec<f64>>,
    ulp: f64,
    output_min: Option<Vec<f64>>,
    output_max: Option<Vec<f64>>,
    /// Received, not folded yet: states (with a linear plant's outputs) and commands by stamp.
    pending_states: BTreeMap<i64, (Vec<f64>, Vec<f64>)>,
    pending_commands: BTreeMap<i64, Vec<f64>>,
    states: u64,
    commands: u64,
    /// Newest stamp of a command and of solver statistics received.
    newest_command: Option<i64>,
    newest_stats: Option<i64>,
    statuses: BTreeMap<u8, u64>,
    references: Vec<(i64, Vec<f64>)>,
    qp_statuses: BTreeMap<u8, u64>,
    qp_soft_violation: f64,
    qp_iterations: u32,
    previous_command: Option<Vec<f64>>,
    bound_violation: f64,
    rate_violation: f64,
    /// Quadrotor: settling of position and yaw, last (position error, yaw error).
    quad: Settling,
    quad_last: Option<(f64, f64)>,
    /// pH: one entry per set-point (consecutive equal references merged).
    ph: Vec<PhSegment>,
    /// Linear: the first output, the largest reference step so far, per-output folding, the
    /// largest output-limit violation.
    y0: Option<Vec<f64>>,
    linear_step: f64,
    linear_steps_from: usize,
    linear_previous: Vec<f64>,
    linear: Vec<LinearOutput>,
    output_violation: f64,
}

impl Analysis {
    /// For `plant`'s loop under `limits`; `f32` when the controller computes in single precision
    /// (a board).
    fn new(plant: PlantKind, limits: &Limits, f32_controller: bool) -> Self {
        let (lo, hi) = match plant {
            PlantKind::Quadrotor => {
                let q = QuadrotorParams::default();
                (q.input_lower().to_vec(), q.input_upper().to_vec())
            }
            PlantKind::Ph => {
                let p = PhParams::default();
                (vec![p.base_flow_min], vec![p.base_flow_max])
            }
            PlantKind::Linear => (limits.u_min.clone(), limits.u_max.clone()),
        };
        // The hard rate bounds, on consecutive recorded commands. Allowed: the rounding of u ± δ
        // in the controller's precision (f64 in this process; a board computes in f32, where a
        // few ulps of |u| stay far below δ, which validation keeps at 64 ulps or more).
        let ulp = if f32_controller {
            f64::from(f32::EPSILON)
        } else {
            f64::EPSILON
        };
        Self {
            plant,
            lag: ANALYSIS_LAG,
            lo,
            hi,
            rate_max: limits.rate_max.clone(),
            ulp,
            output_min: limits.output_min.clone(),
            output_max: limits.output_max.clone(),
            pending_states: BTreeMap::new(),
            pending_commands: BTreeMap::new(),
            states: 0,
            commands: 0,
            newest_command: None,
            newest_stats: None,
            statuses: BTreeMap::new(),
            references: vec![],
            qp_statuses: BTreeMap::new(),
            qp_soft_violation: 0.0,
            qp_iterations: 0,
            previous_command: None,
            bound_violation: 0.0,
            rate_violation: 0.0,
            quad: Settling::default(),
            quad_last: None,
            ph: vec![],
            y0: None,
            linear_step: 0.0,
            linear_steps_from: 0,
            linear_previous: vec![],
            linear: vec![],
            output_violation: 0.0,
        }
    }

    /// Takes one stored message (the first of its stamp on its topic) of the loop.
    fn observe(&mut self, topic: &str, t: i64, cdr: &[u8]) {
        let plant = self.plant;
        let Some(name) = topic
            .strip_prefix('/')
            .and_then(|s| s.strip_prefix(plant.name()))
        else {
            return;
        };
        match (plant, name) {
            (_, "/mpc/stats") => {
                if let Ok(m) = from_cdr::<SolverStats>(cdr) {
                    *self.statuses.entry(m.status).or_default() += 1;
                    self.newest_stats = Some(self.newest_stats.map_or(t, |n| n.max(t)));
                }
            }
            (_, "/mpc/constraints") => {
                if let Ok(m) = from_cdr::<ConstraintStats>(cdr) {
                    *self.qp_statuses.entry(m.qp_status).or_default() += 1;
                    if m.qp_status != ConstraintStats::QP_NOT_SOLVED {
                        self.qp_soft_violation = self.qp_soft_violation.max(m.soft_violation);
                        self.qp_iterations = self.qp_iterations.max(m.iterations);
                    }
                }
            }
            (PlantKind::Linear, "/state") => {
                if let Ok(m) = from_cdr::<LinearState>(cdr) {
                    self.add_state(t, m.x, m.y);
                }
            }
            (PlantKind::Linear, "/cmd") => {
                if let Ok(m) = from_cdr::<InputVector>(cdr) {
                    self.add_command(t, m.u);
                }
            }
            (PlantKind::Linear, "/reference") => {
                if let Ok(m) = from_cdr::<ReferenceVector>(cdr) {
                    self.references.push((t, m.values));
                }
            }
            (PlantKind::Quadrotor, "/state") => {
                if let Some(x) = from_cdr::<Odometry>(cdr)
                    .ok()
                    .and_then(|m| convert::state_from_odometry(&m).ok())
                {
                    self.add_state(t, x.to_vec(), vec![]);
                }
            }
            (PlantKind::Quadrotor, "/cmd") => {
                if let Ok(m) = from_cdr::<WrenchStamped>(cdr) {
                    self.add_command(t, convert::input_from_wrench(&m).to_vec());
                }
            }
            (PlantKind::Quadrotor, "/reference") => {
                if let Some(v) = from_cdr::<PoseStamped>(cdr)
                    .ok()
                    .and_then(|m| convert::reference_from_pose(&m).ok())
                {
                    self.references.push((t, v.to_vec()));
                }
            }
            (PlantKind::Ph, "/state") => {
                if let Ok(m) = from_cdr::<PhState>(cdr) {
                    self.add_state(t, vec![m.acid, m.base, m.buffer, m.ph], vec![]);
                }
            }
            (PlantKind::Ph, "/cmd") => {
                if let Ok(m) = from_cdr::<FlowCommand>(cdr) {
                    self.add_command(t, vec![m.base_flow]);
                }
            }
            (PlantKind::Ph, "/reference") => {
                if let Ok(m) = from_cdr::<Float64>(cdr) {
                    self.references.push((t, vec![m.data]));
                }
            }
            _ => {}
        }
        self.fold(false);
    }

    fn add_state(&mut self, t: i64, x: Vec<f64>, y: Vec<f64>) {
        if let std::collections::btree_map::Entry::Vacant(e) = self.pending_states.entry(t) {
            e.insert((x, y));
            self.states += 1;
        }
    }

    fn add_command(&mut self, t: i64, u: Vec<f64>) {
        self.newest_command = Some(self.newest_command.map_or(t, |n| n.max(t)));
        if let std::collections::btree_map::Entry::Vacant(e) = self.pending_commands.entry(t) {
            e.insert(u);
            self.commands += 1;
        }
    }

    /// Folds the states and commands older than the newest [`ANALYSIS_LAG`] ones (`all`: every
    /// one, at the end of the run) into the statistics, in stamp order.
    fn fold(&mut self, all: bool) {
        while all || self.pending_commands.len() > self.lag {
            let Some((_, u)) = self.pending_commands.pop_first() else {
                break;
            };
            self.fold_command(u);
        }
        while all
            || (self.pending_states.len() > self.lag
                && (!self.references.is_empty()
                    || self.pending_states.len() > ANALYSIS_REFERENCE_WAIT))
        {
            let Some((t, (x, y))) = self.pending_states.pop_first() else {
                break;
            };
            self.fold_state(t, &x, &y);
        }
    }

    fn fold_command(&mut self, u: Vec<f64>) {
        for (v, (l, h)) in u.iter().zip(self.lo.iter().zip(&self.hi)) {
            self.bound_violation = self.bound_violation.max((l - v).max(v - h).max(0.0));
        }
        if let (Some(d), Some(a)) = (&self.rate_max, &self.previous_command) {
            for ((a, b), d) in a.iter().zip(&u).zip(d) {
                let slack = 4.0 * self.ulp * (a.abs().max(b.abs()) + d);
                self.rate_violation = self
                    .rate_violation
                    .max(((b - a).abs() - d - slack).max(0.0));
            }
        }
        self.previous_command = Some(u);
    }

    /// The reference in force at `t`: the last received with a time ≤ `t`, else the first.
    fn reference_at(&self, t: i64) -> Option<&Vec<f64>> {
        self.references
            .iter()
            .rev()
            .find(|(rt, _)| *rt <= t)
            .or(self.references.first())
            .map(|(_, v)| v)
    }

    fn fold_state(&mut self, t: i64, x: &[f64], y: &[f64]) {
        match self.plant {
            PlantKind::Quadrotor => {
                // Position error and yaw error against the reference in force.
                let r = match self.reference_at(t) {
                    Some(r) if r.len() == 6 => r.clone(),
                    _ => vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                };
                let e = ((x[quadrotor::X] - r[0]).powi(2)
                    + (x[quadrotor::Y] - r[1]).powi(2)
                    + (x[quadrotor::Z] - r[2]).powi(2))
                .sqrt();
                let yaw = (x[quadrotor::PSI] - r[5]).abs();
                self.quad
                    .fold(t, e > QUADROTOR_BAND || yaw > QUADROTOR_BAND);
                self.quad_last = Some((e, yaw));
            }
            PlantKind::Ph => {
                // The set-points so far, consecutive equal ones merged (the first kept).
                let known: usize = self.ph.len();
                let mut merged = 0;
                let mut previous: Option<f64> = None;
                for (rt, v) in &self.references {
                    if previous != Some(v[0]) {
                        if merged >= known {
                            self.ph.push(PhSegment {
                                start: *rt,
                                reference: v[0],
                                last: None,
                                settling: Settling::default(),
                            });
                        }
                        merged += 1;
                    }
                    previous = Some(v[0]);
                }
                let segment = (0..self.ph.len()).find(|i| {
                    self.ph[*i].start <= t && self.ph.get(i + 1).is_none_or(|n| t < n.start)
                });
                if let Some(s) = segment.map(|i| &mut self.ph[i]) {
                    let ph = x[3];
                    s.settling.fold(t, (ph - s.reference).abs() > 0.1);
                    s.last = Some(ph);
                }
            }
            PlantKind::Linear => {
                if self.y0.is_none() {
                    self.y0 = Some(y.to_vec());
                    self.linear_previous = y.to_vec();
                    self.linear = (0..y.len()).map(|_| LinearOutput::default()).collect();
                }
                // The largest reference step so far (references in arrival order, from y0).
                for (_, r) in &self.references[self.linear_steps_from..] {
                    for (a, b) in r.iter().zip(&self.linear_previous) {
                        self.linear_step = self.linear_step.max((a - b).abs());
                    }
                    self.linear_previous = r.clone();
                }
                self.linear_steps_from = self.references.len();
                let band = 0.01 * self.linear_step;
                let r = self.reference_at(t).cloned();
                for (i, out) in self.linear.iter_mut().enumerate() {
                    if let Some(e) = r.as_ref().and_then(|r| Some(y.get(i)? - r.get(i)?)) {
                        out.fold(t, e, band);
                    }
                }
                if let (Some(lo), Some(hi)) = (&self.output_min, &self.output_max) {
                    for (v, (l, h)) in y.iter().zip(lo.iter().zip(hi)) {
                        self.output_violation =
                            self.output_violation.max((l - v).max(v - h).max(0.0));
                    }
                }
            }
        }
    }
}

/// The outcome of a run, printed by `fgmpc run`.
#[derive(Debug, Default)]
pub struct RunReport {
    /// The text summary.
    pub text: String,
    /// The simulator's figures.
    pub sim: SimSummary,
    /// The controller node's figures.
    pub node: NodeSummary,
    /// Largest bound violation of any recorded command (0 when all are inside).
    pub bound_violation: f64,
    /// Messages written to the bag.
    pub recorded: u64,
    /// `panicked` lines in the two nodes' stderr logs (a thread that panicked without ending
    /// its process; a node that died fails the run instead).
    pub log_panics: u64,
}

/// The last `TAG {json}` line of an exited node's stdout (read to its end: the reader thread
/// may still be forwarding the last lines when the process has exited), `last` if none is left;
/// the other lines go to `other`.
fn summary_line<T: serde::de::DeserializeOwned>(
    rx: &mpsc::Receiver<String>,
    tag: &str,
    mut last: Option<String>,
    mut other: impl FnMut(&str),
) -> Option<T> {
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(10)) {
        if let Some(s) = line.strip_prefix(tag) {
            last = Some(s.trim().to_string());
        } else {
            other(&line);
        }
    }
    last.and_then(|s| serde_json::from_str(&s).ok())
}

/// How long a lockstep simulator waits for a command before holding the last one. A lockstep
/// run is deterministic only if no step is held, so this is generous (a debug build on a loaded
/// machine); a controller that dies ends the run at once instead (see [`run`]).
pub const LOCKSTEP_TIMEOUT_S: f64 = 30.0;

/// Starts `binary` with `args`, behind the command `prefix` when it is not empty (e.g.
/// `ip netns exec NAME`, [`run_placed`]).
fn spawn(
    prefix: &[String],
    binary: &Path,
    args: &[String],
    log: &Path,
    stdin: Stdio,
) -> Result<(Child, mpsc::Receiver<String>)> {
    let log_file =
        std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let mut command = match prefix.split_first() {
        Some((program, rest)) => {
            let mut c = Command::new(program);
            c.args(rest).arg(binary);
            c
        }
        None => Command::new(binary),
    };
    let mut child = command
        .args(args)
        .env("ROS_LOCALHOST_ONLY", "1")
        .envs(crate::security::child_env(binary))
        .stdin(stdin)
        .stdout(Stdio::piped())
        .stderr(log_file)
        .spawn()
        .with_context(|| format!("starting {}", binary.display()))?;
    let stdout = child.stdout.take().context("piped stdout")?;
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    Ok((child, rx))
}

fn interrupt(child: &Child) {
    // SAFETY: kill(2) on the pid of a child we started and have not reaped.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
}

fn wait_with_timeout(child: &mut Child, timeout: Duration) -> Result<std::process::ExitStatus> {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait()? {
            return Ok(s);
        }
        if start.elapsed() > timeout {
            child.kill()?;
            return Ok(child.wait()?);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Runs the closed loop (call inside the loopback namespace, see [`isolation`]).
///
/// # Errors
/// Missing binaries, a node that fails, DDS or bag errors.
pub fn run(options: &RunOptions, stop: &AtomicBool) -> Result<RunReport> {
    run_with_progress(options, stop, &mut |_| {})
}

/// What a run reports while it goes ([`run_with_progress`]): the simulator's progress line
/// and the nodes' process ids (to read their memory from `/proc`).
#[derive(Clone, Debug)]
pub struct Progress {
    /// The simulator's figures over the last interval.
    pub sim: SimProgress,
    /// States received by this process so far.
    pub states: u64,
    /// Process id of `mpc_node`.
    pub mpc_pid: u32,
    /// Process id of `sim_node`.
    pub sim_pid: u32,
}

/// As [`run`], handing `progress` every progress line of the simulator: with the environment
/// variable [`sim_node::run::PROGRESS_VAR`] set to N, sim_node reports every N steps (the soak
/// bench, `cargo bench -p fgmpc --bench soak`).
///
/// # Errors
/// As [`run`].
pub fn run_with_progress(
    options: &RunOptions,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunReport> {
    run_placed(options, stop, progress, &[], &[])
}

/// As [`run_with_progress`], starting `sim_node` behind the command `sim_prefix` (e.g.
/// `ip netns exec NAME`: the simulator in another network namespace than this process and
/// `mpc_node`, `fgmpc faults --class network`; an empty prefix starts it directly), and
/// `mpc_node` with the extra parameters `mpc_params` (`NAME:=VALUE` each).
///
/// # Errors
/// As [`run`].
pub fn run_placed(
    options: &RunOptions,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
    sim_prefix: &[String],
    mpc_params: &[String],
) -> Result<RunReport> {
    let sim_bin = sibling_binary("sim_node")?;
    let mpc_bin = sibling_binary("mpc_node")?;
    let plant = options.plant;
    let (controller, file_scenario) = match &options.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            ControllerSpec::from_yaml_with_scenario(&text, &path.display().to_string())?
        }
        None => (
            ControllerSpec::built_in(plant).ok_or_else(|| {
                anyhow!(
                    "fgmpc run linear: --config FILE is required (the model: block of its YAML \
                     is the plant)"
                )
            })?,
            None,
        ),
    };
    if plant == PlantKind::Linear && matches!(controller, ControllerSpec::PhFuzzy(_)) {
        bail!("fgmpc run linear: a fuzzy pH configuration has no linear model to simulate");
    }
    let (_, _, ny) = controller.dimensions()?;
    // The quadrotor's scenario references are x, y, z, yaw (the simulator's PoseStamped), not
    // the controller's six outputs: keep its own.
    if plant == PlantKind::Quadrotor
        && file_scenario
            .as_ref()
            .is_some_and(|s| !s.references.is_empty())
    {
        bail!(
            "fgmpc run quadrotor: the configuration's scenario.references are not used for the \
             quadrotor (its reference is a pose: x, y, z, yaw); remove them"
        );
    }
    let limits = Limits::of(&controller)?;
    let constraints = mpc_node::backend::has_constraints(&controller);
    let dir = std::env::temp_dir().join(format!("fgmpc-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let config_path = dir.join("controller.yaml");
    let yaml = controller.to_yaml();
    std::fs::write(&config_path, &yaml)?;
    let (scenario_s, ref_times, ref_values) = scenario(plant, file_scenario.as_ref(), ny);
    let initial_state = file_scenario.as_ref().and_then(|s| s.initial_state.clone());
    let initial_input = file_scenario.as_ref().and_then(|s| s.initial_input.clone());
    let duration = options.duration.unwrap_or(scenario_s);
    let lockstep = options.mode == TimeMode::Lockstep;

    let mut node = RosNode::new(NodeConfig::new("fgmpc_recorder", "/")?)?;
    let topics = plant_topics(plant, constraints);
    let mut recorder = Recorder::open(&mut node, &topics, options.record.as_deref())?;
    // The simulation starts at 0: an unstamped reference sent before any /clock is logged there.
    recorder.start_clock_at(0);
    let mode = match options.mode {
        TimeMode::Lockstep => "lockstep".to_string(),
        TimeMode::Realtime(f) => format!("realtime {f}"),
    };
    let mut metadata = BTreeMap::from([
        ("controller".to_string(), yaml.clone()),
        ("plant".to_string(), plant.name().to_string()),
        ("mode".to_string(), mode),
        ("duration_s".to_string(), format!("{duration:?}")),
    ]);
    if let Some(u) = &initial_input {
        metadata.insert("initial_input".to_string(), list(u));
    }
    recorder.add_metadata("fgmpc", metadata)?;
    let analysis =
        std::cell::RefCell::new(Analysis::new(plant, &limits, options.backend.is_some()));
    let mut live = match options.foxglove {
        Some(addr) => {
            let view = live::start(addr, &topics)?;
            eprintln!(
                "fgmpc run: Foxglove live view on ws://{} (open it in the Foxglove app with \
                 docs/foxglove/fgmpc.json)",
                view.addr()
            );
            Some(view)
        }
        None => None,
    };

    let p = plant.name();
    let mut mpc_args = vec![
        "--ros-args".to_string(),
        "-p".into(),
        format!("plant:={p}"),
        "-p".into(),
        format!("config:={}", config_path.display()),
        "-p".into(),
        "use_sim_time:=true".into(),
    ];
    if lockstep {
        mpc_args.extend(["-p".into(), "report_solve_time:=false".into()]);
    }
    if let Some(b) = &options.backend {
        mpc_args.extend(["-p".into(), format!("backend:={b}")]);
    }
    if let Some(u) = &initial_input {
        mpc_args.extend(["-p".into(), format!("initial_input:={}", list(u))]);
    }
    for p in mpc_params {
        mpc_args.extend(["-p".into(), p.clone()]);
    }
    let (mut mpc, mpc_out) = spawn(
        &[],
        &mpc_bin,
        &mpc_args,
        &dir.join("mpc_node.log"),
        Stdio::inherit(),
    )?;
    // The recorder must hear the controller's first command: wait for its writers.
    let start = Instant::now();
    while (
        recorder.publisher_count(&mut node, &topics[2]),
        recorder.publisher_count(&mut node, &topics[4]),
    ) != (1, 1)
    {
        if let Some(s) = mpc.try_wait()? {
            bail!(
                "mpc_node exited ({s}); its log: {}",
                std::fs::read_to_string(dir.join("mpc_node.log")).unwrap_or_default()
            );
        }
        if start.elapsed() > Duration::from_secs(30) || stop.load(Ordering::SeqCst) {
            interrupt(&mpc);
            bail!("mpc_node was not discovered within 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut sim_args = vec![
        "--ros-args".to_string(),
        "-p".into(),
        format!("plant:={p}"),
        "-p".into(),
        format!("duration:={duration:?}"),
        "-p".into(),
        "wait_for_subscribers:=2".into(),
        "-p".into(),
        format!("reference_times:={}", list(&ref_times)),
        "-p".into(),
        format!("reference_values:={}", list(&ref_values)),
    ];
    if plant == PlantKind::Linear {
        sim_args.extend(["-p".into(), format!("config:={}", config_path.display())]);
    }
    if let Some(x) = &initial_state {
        sim_args.extend(["-p".into(), format!("initial_state:={}", list(x))]);
    }
    if let Some(u) = &initial_input {
        sim_args.extend(["-p".into(), format!("initial_input:={}", list(u))]);
    }
    match options.mode {
        TimeMode::Lockstep => sim_args.extend([
            "-p".into(),
            "mode:=lockstep".into(),
            "-p".into(),
            format!("lockstep_timeout:={LOCKSTEP_TIMEOUT_S:?}"),
        ]),
        TimeMode::Realtime(f) => sim_args.extend([
            "-p".into(),
            "mode:=paced".into(),
            "-p".into(),
            format!("real_time_factor:={f:?}"),
        ]),
    }
    // Secured, two endpoints match before their keys are exchanged, and a best-effort reader
    // (the recorder's state and /clock) loses what is sent before, as does a volatile one (the
    // recorder's reference; once in a CI run): the simulator holds step 0 until the recorder
    // has heard it, its reference and the controller's answer (sim_node's start_gate).
    let gated = crate::security::secured();
    let reference_at_0 = ref_times.iter().any(|&t| t <= 1e-9);
    if gated {
        sim_args.extend(["-p".into(), "start_gate:=stdin".into()]);
    }
    let (mut sim, sim_out) = spawn(
        sim_prefix,
        &sim_bin,
        &sim_args,
        &dir.join("sim_node.log"),
        if gated {
            Stdio::piped()
        } else {
            Stdio::inherit()
        },
    )?;
    let mut start_gate = sim.stdin.take();
    let clock_heard = std::cell::Cell::new(false);
    let ts = controller.sample_time();
    let mut observe = |topic: &str, t: i64, cdr: &[u8]| {
        if topic == "/clock" {
            clock_heard.set(true);
        }
        if let Some(view) = live.as_mut() {
            view.log(topic, t, cdr);
        }
        analysis.borrow_mut().observe(topic, t, cdr)
    };
    // The simulator's stdout while it runs: its progress lines go to `progress`, its summary
    // line is kept.
    let (mpc_pid, sim_pid) = (mpc.id(), sim.id());
    let mut on_sim_line = |line: &str| {
        if let Some(p) = line
            .strip_prefix(sim_node::run::PROGRESS_TAG)
            .and_then(|s| serde_json::from_str::<SimProgress>(s.trim()).ok())
        {
            progress(&Progress {
                sim: p,
                states: analysis.borrow().states,
                mpc_pid,
                sim_pid,
            });
        }
    };
    let mut sim_summary_line = None;
    let sim_status = loop {
        let n = recorder.poll_with(&mut observe)?;
        // Step 0's reference too, when the scenario has one (the simulator sends it again with
        // each repeat of step 0 until then).
        let heard_step_0 = || {
            let a = analysis.borrow();
            clock_heard.get()
                && a.states > 0
                && a.newest_command.is_some()
                && (!reference_at_0 || !a.references.is_empty())
        };
        if let Some(mut stdin) = start_gate.take_if(|_| heard_step_0()) {
            // A simulator that already exited shows below; its stdin is then closed.
            let _ = writeln!(stdin, "start").and_then(|()| stdin.flush());
        }
        while let Ok(line) = sim_out.try_recv() {
            match line.strip_prefix("SIM_SUMMARY") {
                Some(s) => sim_summary_line = Some(s.trim().to_string()),
                None => on_sim_line(&line),
            }
        }
        if let Some(s) = sim.try_wait()? {
            break s;
        }
        if stop.load(Ordering::SeqCst) {
            interrupt(&sim);
        }
        if let Some(s) = mpc.try_wait()? {
            // The simulator would wait out its lockstep timeout at every remaining step.
            interrupt(&sim);
            let _ = wait_with_timeout(&mut sim, Duration::from_secs(10));
            bail!(
                "mpc_node exited during the run ({s}); its log:\n{}",
                std::fs::read_to_string(dir.join("mpc_node.log")).unwrap_or_default()
            );
        }
        if n == 0 {
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    let sim_summary: Option<SimSummary> =
        summary_line(&sim_out, "SIM_SUMMARY", sim_summary_line, on_sim_line);
    // The last command and stats may still be on their way. In lockstep the simulator received
    // that command, so both were published (reliably): wait until the recorder has them. Paced,
    // the last state may have gone unanswered: allow a moment.
    let last_stamp = sim_summary
        .as_ref()
        .map(|s| mpc_ros::msg::Time::from_secs_f64(s.final_time_s).to_nanos());
    let settle = Instant::now();
    loop {
        let n = recorder.poll_with(&mut observe)?;
        // Stored while the simulator ran or just now: both count.
        let last_in = last_stamp.is_some_and(|t| {
            let a = analysis.borrow();
            a.newest_command.is_some_and(|c| c >= t) && a.newest_stats.is_some_and(|s| s >= t)
        });
        let patience = match options.mode {
            TimeMode::Lockstep if last_stamp.is_some() => Duration::from_secs(30),
            _ => Duration::from_millis(300),
        };
        if last_in || settle.elapsed() > patience || mpc.try_wait()?.is_some() {
            break;
        }
        if n == 0 {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    interrupt(&mpc);
    let mpc_status = wait_with_timeout(&mut mpc, Duration::from_secs(10))?;
    recorder.poll_with(&mut observe)?;
    let (recorded, _) = recorder.finish()?;
    if let Some(view) = live {
        eprintln!(
            "fgmpc run: Foxglove live view: {} messages handed to subscribed clients",
            view.sent()
        );
        view.stop();
    }
    let node_summary: Option<NodeSummary> = summary_line(&mpc_out, "MPC_SUMMARY", None, |_| {});
    if !sim_status.success() || sim_summary.is_none() {
        bail!(
            "sim_node failed ({sim_status}); its log:\n{}",
            std::fs::read_to_string(dir.join("sim_node.log")).unwrap_or_default()
        );
    }
    if !mpc_status.success() || node_summary.is_none() {
        bail!(
            "mpc_node failed ({mpc_status}); its log:\n{}",
            std::fs::read_to_string(dir.join("mpc_node.log")).unwrap_or_default()
        );
    }
    let logs = ["sim_node.log", "mpc_node.log"]
        .map(|f| std::fs::read_to_string(dir.join(f)).unwrap_or_default());
    if gated {
        if let Some((_, said)) = logs[0].lines().find_map(|l| l.split_once("start gate:")) {
            eprintln!("fgmpc run: secured, sim_node's start gate:{said}");
        }
    }
    let log_panics = logs
        .iter()
        .map(|t| t.lines().filter(|l| l.contains("panicked")).count() as u64)
        .sum();
    let _ = std::fs::remove_dir_all(&dir);
    let mut report = RunReport {
        sim: sim_summary.unwrap_or_default(),
        node: node_summary.unwrap_or_default(),
        recorded,
        log_panics,
        ..Default::default()
    };
    let states = analysis.borrow().states;
    if states < report.sim.steps {
        eprintln!(
            "fgmpc run: warning: {states} of the simulator's {} states recorded (this process \
             fell behind by more than the samples its readers keep)",
            report.sim.steps
        );
    }
    report.text = summarise(plant, &mut analysis.borrow_mut(), &mut report, ts, options);
    Ok(report)
}

/// What the summary checks the recorded loop against: the input box (the plant's physical one
/// for the built-in plants, the configuration's for a linear plant), the hard input-rate bounds
/// (a linear configuration's or a fuzzy pH file's `fuzzy.input_rate_max`),
/// the soft output limits (over the model's outputs, when they constrain them directly).
struct Limits {
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    rate_max: Option<Vec<f64>>,
    output_min: Option<Vec<f64>>,
    output_max: Option<Vec<f64>>,
}

impl Limits {
    fn of(controller: &ControllerSpec) -> Result<Self> {
        let mut limits = Limits {
            u_min: vec![],
            u_max: vec![],
            rate_max: None,
            output_min: None,
            output_max: None,
        };
        if let ControllerSpec::Linear(c) = controller {
            let p = c.design()?.problem;
            limits.u_min = p.u_min.iter().copied().collect();
            limits.u_max = p.u_max.iter().copied().collect();
            limits.rate_max = c.input_rate_max.as_ref().map(|v| v.to_vec());
            if let Some(o) = c.output_limits.as_deref() {
                if o.constrained_outputs.is_none() {
                    let ny = p.model.ny();
                    let fill = |v: &Option<Vec<Option<f64>>>, none: f64| {
                        v.as_ref().map_or(vec![none; ny], |v| {
                            v.iter().map(|x| x.unwrap_or(none)).collect()
                        })
                    };
                    limits.output_min = Some(fill(&o.min, f64::NEG_INFINITY));
                    limits.output_max = Some(fill(&o.max, f64::INFINITY));
                }
            }
        }
        if let ControllerSpec::PhFuzzy(c) = controller {
            limits.rate_max = c.fuzzy.input_rate_max.clone();
        }
        Ok(limits)
    }
}

/// The settling band of the quadrotor's summary: position (m) and yaw (rad).
const QUADROTOR_BAND: f64 = 0.02;

fn summarise(
    plant: PlantKind,
    rec: &mut Analysis,
    report: &mut RunReport,
    ts: f64,
    options: &RunOptions,
) -> String {
    use std::fmt::Write;
    rec.fold(true);
    let mut out = String::new();
    let violation = rec.bound_violation.max(rec.rate_violation);
    report.bound_violation = violation;
    let _ = writeln!(
        out,
        "fgmpc run {} over ROS 2 ({}), {} states, {} commands recorded",
        plant.name(),
        match options.mode {
            TimeMode::Lockstep => "lockstep".to_string(),
            TimeMode::Realtime(f) => format!("real-time factor {f}"),
        },
        rec.states,
        rec.commands
    );
    match plant {
        PlantKind::Quadrotor => {
            let band = QUADROTOR_BAND;
            let _ = match rec.quad.result() {
                None => writeln!(
                    out,
                    "  settling time (|Δp| ≤ {band} m, |Δψ| ≤ {band} rad): 0 s"
                ),
                Some(Some(t)) => writeln!(
                    out,
                    "  settling time (|Δp| ≤ {band} m, |Δψ| ≤ {band} rad): {:.2} s",
                    t as f64 * 1e-9
                ),
                Some(None) => writeln!(out, "  settling time: not settled within the run"),
            };
            if let Some((e, yaw)) = rec.quad_last {
                let _ = writeln!(
                    out,
                    "  final position error {e:.2e} m, yaw error {yaw:.2e} rad"
                );
            }
        }
        PlantKind::Ph => {
            for s in &rec.ph {
                let Some(last) = s.last else { continue };
                let settled = s.settling.result().unwrap_or(Some(s.start));
                let _ = writeln!(
                    out,
                    "  pH {:.1} from {:.0} min: settled (±0.1) after {}, final error {:.1e}",
                    s.reference,
                    s.start as f64 / 60e9,
                    settled.map_or("not settled".into(), |t| format!(
                        "{:.1} min",
                        (t - s.start) as f64 / 60e9
                    )),
                    last - s.reference
                );
            }
        }
        PlantKind::Linear => summarise_linear(&mut out, rec),
    }
    let _ = writeln!(
        out,
        "  constraint check: largest bound violation of {} commands: {violation:.1e}",
        rec.commands
    );
    let names = [
        "converged",
        "max_iterations",
        "non_finite_input",
        "invalid_state",
        "stale_state",
        "invalid_reference",
        "time_jump",
        "no_state",
        "hold",
    ];
    let statuses: Vec<String> = rec
        .statuses
        .iter()
        .map(|(s, n)| format!("{} {n}", names.get(*s as usize).unwrap_or(&"?")))
        .collect();
    let _ = writeln!(out, "  solver status: {}", statuses.join(", "));
    if !rec.qp_statuses.is_empty() {
        let qp_names = [
            "converged",
            "iteration_limit",
            "infeasible",
            "invalid_input",
        ];
        let qp: Vec<String> = rec
            .qp_statuses
            .iter()
            .map(|(s, n)| {
                let name = if *s == ConstraintStats::QP_NOT_SOLVED {
                    "not_solved"
                } else {
                    qp_names.get(*s as usize).unwrap_or(&"?")
                };
                format!("{name} {n}")
            })
            .collect();
        let _ = writeln!(
            out,
            "  constrained QP: {}; at most {} active-set iterations; largest soft violation {:.3e}",
            qp.join(", "),
            rec.qp_iterations,
            rec.qp_soft_violation
        );
    }
    let s = &report.sim;
    let l: &LatencyStats = &s.latency;
    let _ = writeln!(
        out,
        "  DDS state → command latency over {} steps: median {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        l.count, l.median_us, l.p99_us, l.max_us
    );
    let _ = writeln!(
        out,
        "  missed deadlines: {} of {} steps ({}); {:.0} steps/s ({:.1} s wall for {:.1} s simulated, Ts = {ts} s)",
        s.missed_deadlines,
        s.steps,
        match options.mode {
            TimeMode::Lockstep => "lockstep timeout".to_string(),
            TimeMode::Realtime(f) => format!("no command within Ts/{f}"),
        },
        s.steps_per_s,
        s.wall_s,
        s.final_time_s
    );
    let st = &report.node.solve_time;
    let _ = writeln!(
        out,
        "  controller step in mpc_node: median {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        st.median_us, st.p99_us, st.max_us
    );
    if let Some(path) = &options.record {
        let _ = writeln!(
            out,
            "  bag: {} ({} messages)",
            path.display(),
            report.recorded
        );
    }
    out
}

/// A linear plant's summary: per output, the reference in force at the end, the final error,
/// and when the output last left a band of 1 % of the largest reference step (settling); the
/// largest output-limit violation at the sample instants (soft limits).
fn summarise_linear(out: &mut String, rec: &Analysis) {
    use std::fmt::Write;
    let Some(y0) = &rec.y0 else {
        return;
    };
    let mut step = 0.0_f64;
    let mut previous = y0.clone();
    for (_, r) in &rec.references {
        for (a, b) in r.iter().zip(&previous) {
            step = step.max((a - b).abs());
        }
        previous = r.clone();
    }
    let band = 0.01 * step;
    for (i, output) in rec.linear.iter().enumerate() {
        if output.first.is_none() {
            continue;
        }
        let last = output.last_error;
        let _ = writeln!(
            out,
            "  output y{i}: final error {last:.2e}; within ±{band:.3} (1 % of the largest \
             reference step) {}",
            output
                .settled(band)
                .map_or("not within the run".to_string(), |t| format!(
                    "from {:.2} s on",
                    t as f64 * 1e-9
                ))
        );
    }
    if rec.output_min.is_some() && rec.output_max.is_some() {
        let worst = rec.output_violation;
        let _ = writeln!(
            out,
            "  output limits (soft): largest violation at the samples {worst:.3e}"
        );
    }
}

/// `fgmpc run PLANT [--duration S] [--record FILE] [--realtime F] [--config FILE]
/// [--foxglove IP:PORT]`: isolates DDS (re-running itself in a loopback-only namespace when
/// needed, forwarding the live view's port into it, see [`crate::live`]), runs, prints the
/// report. Returns the process exit code.
///
/// # Errors
/// Bad arguments, no way to isolate DDS, or a failed run.
pub fn command(
    plant: &str,
    duration: Option<f64>,
    record: Option<PathBuf>,
    realtime: Option<f64>,
    config: Option<PathBuf>,
    backend: Option<String>,
    foxglove: Option<String>,
) -> Result<i32> {
    let plant = PlantKind::parse(plant).map_err(anyhow::Error::msg)?;
    if let Some(d) = duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration: must be a positive number of seconds, got {d}");
        }
    }
    let mode = match realtime {
        None => TimeMode::Lockstep,
        Some(f) if f.is_finite() && f > 0.0 => TimeMode::Realtime(f),
        Some(f) => bail!("--realtime: must be a positive factor, got {f}"),
    };
    let mut foxglove = foxglove.as_deref().map(live::parse_address).transpose()?;
    if let Some(addr) = foxglove {
        match std::env::var(live::ADDRESS_VAR) {
            // Re-run by the process below: serve where it forwards to.
            Ok(inner) => foxglove = Some(live::parse_address(&inner)?),
            Err(_) => {
                if netns::isolation("fgmpc run").map_err(anyhow::Error::msg)?
                    == netns::Isolation::Reexec
                {
                    return live::reexec_forwarding(addr);
                }
            }
        }
    }
    if let Some(code) = netns::isolate("fgmpc run").map_err(anyhow::Error::msg)? {
        return Ok(code);
    }
    let stop = signals::install().map_err(anyhow::Error::msg)?;
    let options = RunOptions {
        plant,
        duration,
        record,
        mode,
        config,
        backend,
        foxglove,
    };
    let report = run(&options, stop)?;
    print!("{}", report.text);
    Ok(if report.bound_violation > 0.0 { 1 } else { 0 })
}

#[cfg(test)]
#[path = "run_batch_summary.rs"]
mod batch_summary;

#[cfg(test)]
mod tests {
    use super::*;

    /// The summary of each golden bag's messages, streamed (in the bag's order, and with
    /// neighbouring messages swapped as DDS may deliver them), is the text the batch summary
    /// (every state and command kept, as `fgmpc run` did before) prints.
    #[test]
    fn the_streaming_summary_prints_what_the_batch_one_did() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bags");
        let mut checked = 0;
        for name in [
            "quadrotor_hover.mcap",
            "quadrotor_limited.mcap",
            "ph_setpoints.mcap",
            "ph_rate_limited.mcap",
            "afti16.mcap",
        ] {
            let bag = mpc_bag::Bag::open(dir.join(name)).unwrap();
            let meta = &bag.metadata_named("fgmpc").unwrap().entries;
            let plant = PlantKind::parse(&meta["plant"]).unwrap();
            let spec = ControllerSpec::from_yaml(&meta["controller"], name).unwrap();
            let limits = Limits::of(&spec).unwrap();
            let options = RunOptions {
                plant,
                duration: None,
                record: None,
                mode: TimeMode::Lockstep,
                config: None,
                backend: None,
                foxglove: None,
            };
            let messages: Vec<(String, i64, Vec<u8>)> = bag
                .messages()
                .map(|m| (m.channel.topic.clone(), m.log_time as i64, m.data.to_vec()))
                .collect();
            let mut batch = batch_summary::Analysis::default();
            for (topic, t, cdr) in &messages {
                batch.observe(plant, topic, *t, cdr);
            }
            let expected = batch_summary::summarise(
                plant,
                &batch,
                &mut RunReport::default(),
                spec.sample_time(),
                &options,
                &limits,
            );
            // Swapped neighbours: every pair of messages of different topics but references.
            let mut swapped = messages.clone();
            for pair in swapped.chunks_mut(2) {
                if pair.len() == 2 && !pair.iter().any(|m| m.0.ends_with("/reference")) {
                    pair.swap(0, 1);
                }
            }
            // A lag of at least one state: a reference is stored after the state of its stamp.
            for (order, lag) in [(&messages, ANALYSIS_LAG), (&messages, 1), (&swapped, 2)] {
                let mut streamed = Analysis::new(plant, &limits, false);
                streamed.lag = lag;
                for (topic, t, cdr) in order {
                    streamed.observe(topic, *t, cdr);
                }
                let text = summarise(
                    plant,
                    &mut streamed,
                    &mut RunReport::default(),
                    spec.sample_time(),
                    &options,
                );
                assert_eq!(text, expected, "{name}");
            }
            assert!(expected.contains("commands recorded"), "{expected}");
            println!("{name}:\n{expected}");
            checked += 1;
        }
        assert_eq!(checked, 5);
    }

    /// The summary's memory does not grow with the run: after 20 000 quadrotor steps (state,
    /// command, a reference every 1 000 steps alternating between two set-points, as a long
    /// programme does) no more than the newest [`ANALYSIS_LAG`] states and commands wait, and the
    /// statistics are those of every step.
    #[test]
    fn the_summary_keeps_a_bounded_window_whatever_the_length_of_the_run() {
        let spec = ControllerSpec::built_in(PlantKind::Quadrotor).unwrap();
        let limits = Limits::of(&spec).unwrap();
        let mut a = Analysis::new(PlantKind::Quadrotor, &limits, false);
        let ts = 50_000_000_i64;
        let mut most_waiting = 0;
        for k in 0..20_000_i64 {
            let stamp = mpc_ros::msg::Time::from_nanos(k * ts);
            if k % 1_000 == 0 {
                let z = if k % 2_000 == 0 { 1.0 } else { 2.0 };
                let r = convert::pose_reference([0.0, 0.0, z], 0.0, stamp);
                a.observe("/quadrotor/reference", k * ts, &mpc_ros::msg::to_cdr(&r));
            }
            // At the set-point for the last 500 steps of each 1 000, 1 m away before.
            let settled = k % 1_000 >= 500;
            let z = if k % 2_000 < 1_000 { 1.0 } else { 2.0 } + if settled { 0.0 } else { 1.0 };
            let mut x = [0.0; quadrotor::NX];
            x[quadrotor::Z] = z;
            let state = convert::odometry_from_state(&x, stamp);
            a.observe("/quadrotor/state", k * ts, &mpc_ros::msg::to_cdr(&state));
            let u = convert::wrench_from_input(&[0.0; quadrotor::NU], stamp);
            a.observe("/quadrotor/cmd", k * ts, &mpc_ros::msg::to_cdr(&u));
            most_waiting = most_waiting
                .max(a.pending_states.len())
                .max(a.pending_commands.len());
        }
        assert_eq!(most_waiting, ANALYSIS_LAG);
        assert_eq!(
            (a.states, a.commands, a.references.len()),
            (20_000, 20_000, 20)
        );
        let text = summarise(
            PlantKind::Quadrotor,
            &mut a,
            &mut RunReport::default(),
            0.05,
            &RunOptions {
                plant: PlantKind::Quadrotor,
                duration: None,
                record: None,
                mode: TimeMode::Lockstep,
                config: None,
                backend: None,
                foxglove: None,
            },
        );
        assert!(a.pending_states.is_empty() && a.pending_commands.is_empty());
        // The last set-point change at step 19 000, settled 500 steps later: 19 500 × 0.05 s.
        assert!(text.contains("0.02 rad): 975.00 s\n"), "{text}");
        assert!(
            text.contains("20000 states, 20000 commands recorded"),
            "{text}"
        );
    }

    /// The linear settling candidates answer "from when on within ±band" for any band at the
    /// end, as the scan over every sample does.
    #[test]
    fn linear_settling_candidates_answer_for_any_final_band() {
        let errors: Vec<f64> = (0..400)
            .map(|k| {
                let t = k as f64 * 0.05;
                (-(t / 3.0)).exp() * (3.0 * t).cos() * 2.0 + if k == 250 { 0.3 } else { 0.0 }
            })
            .collect();
        for band_so_far in [0.0, 0.01, 0.05] {
            let mut out = LinearOutput::default();
            for (k, e) in errors.iter().enumerate() {
                out.fold(k as i64, *e, band_so_far);
            }
            for band in [0.05, 0.1, 0.2, 0.29, 0.5, 1.0, 3.0] {
                let scan = errors
                    .iter()
                    .rposition(|e| e.abs() > band)
                    .map_or(Some(0), |k| (k + 1 < errors.len()).then_some(k as i64 + 1));
                assert_eq!(out.settled(band), scan, "band {band}");
            }
        }
        // Outside at the last sample: not within the run.
        let mut out = LinearOutput::default();
        out.fold(0, 0.0, 0.0);
        out.fold(1, 1.0, 0.0);
        assert_eq!(out.settled(0.5), None);
        assert_eq!(out.candidates.len(), 1);
    }

    #[test]
    fn a_linear_scenario_comes_from_the_file_or_is_ten_seconds_at_zero() {
        assert_eq!(
            scenario(PlantKind::Linear, None, 2),
            (10.0, vec![0.0], vec![0.0, 0.0])
        );
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/afti16.yaml");
        let text = std::fs::read_to_string(&path).unwrap();
        let (spec, file) = ControllerSpec::from_yaml_with_scenario(&text, "afti16.yaml").unwrap();
        assert_eq!(
            scenario(PlantKind::Linear, file.as_ref(), 2),
            (10.0, vec![0.0], vec![0.0, 10.0])
        );
        assert!(mpc_node::backend::has_constraints(&spec));
        assert_eq!(
            plant_topics(PlantKind::Linear, true).last().unwrap(),
            "/linear/mpc/constraints"
        );
        assert_eq!(plant_topics(PlantKind::Quadrotor, false).len(), 5);
        let limits = Limits::of(&spec).unwrap();
        assert_eq!(
            (limits.u_min, limits.u_max),
            (vec![-25.0; 2], vec![25.0; 2])
        );
        assert_eq!(limits.output_min.unwrap()[0], -0.5);
        assert_eq!(limits.output_max.unwrap()[1], f64::INFINITY);
        // A file's duration alone keeps the plant's references.
        let only = Scenario {
            duration: Some(3.0),
            ..Scenario::default()
        };
        let (d, times, _) = scenario(PlantKind::Ph, Some(&only), 1);
        assert_eq!((d, times.len()), (3.0, 5));
    }
}
