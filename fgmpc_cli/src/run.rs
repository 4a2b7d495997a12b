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
//! one), so `fgmpc replay` can rebuild the controller. The summary is computed from decoded
//! copies of the stored messages, handed over by [`Recorder::poll_with`].
//!
//! `fgmpc run linear --config FILE` simulates the configuration's own `model:` block (sim_node's
//! `linear` plant) under its controller; the file's optional `scenario` section
//! ([`mpc_core::design::Scenario`]) sets duration (default 10 s), references (default zero),
//! initial state and input (default zero) — for any plant. A controller with input-rate bounds
//! or output limits also has `mpc/constraints` (`mpc_msgs/ConstraintStats`) recorded.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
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
use sim_node::run::SimSummary;

use crate::live::{self, LiveView};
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

fn list(v: &[f64]) -> String {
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

/// Decoded copies of the recorded messages, for the summary: state by stamp, command by stamp,
/// solver status counts, references (time, value) in arrival order; a linear plant's outputs by
/// stamp; the constraint reports (status counts, largest soft violation, most iterations).
#[derive(Default)]
struct Analysis {
    states: BTreeMap<i64, Vec<f64>>,
    commands: BTreeMap<i64, Vec<f64>>,
    statuses: BTreeMap<u8, u64>,
    references: Vec<(i64, Vec<f64>)>,
    outputs: BTreeMap<i64, Vec<f64>>,
    qp_statuses: BTreeMap<u8, u64>,
    qp_soft_violation: f64,
    qp_iterations: u32,
}

impl Analysis {
    /// Takes one stored message (the first of its stamp on its topic) of `plant`'s loop.
    fn observe(&mut self, plant: PlantKind, topic: &str, t: i64, cdr: &[u8]) {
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
                    self.states.entry(t).or_insert(m.x);
                    self.outputs.entry(t).or_insert(m.y);
                }
            }
            (PlantKind::Linear, "/cmd") => {
                if let Ok(m) = from_cdr::<InputVector>(cdr) {
                    self.commands.entry(t).or_insert(m.u);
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
                    self.states.entry(t).or_insert(x.to_vec());
                }
            }
            (PlantKind::Quadrotor, "/cmd") => {
                if let Ok(m) = from_cdr::<WrenchStamped>(cdr) {
                    self.commands
                        .entry(t)
                        .or_insert(convert::input_from_wrench(&m).to_vec());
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
                    self.states
                        .entry(t)
                        .or_insert(vec![m.acid, m.base, m.buffer, m.ph]);
                }
            }
            (PlantKind::Ph, "/cmd") => {
                if let Ok(m) = from_cdr::<FlowCommand>(cdr) {
                    self.commands.entry(t).or_insert(vec![m.base_flow]);
                }
            }
            (PlantKind::Ph, "/reference") => {
                if let Ok(m) = from_cdr::<Float64>(cdr) {
                    self.references.push((t, vec![m.data]));
                }
            }
            _ => {}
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
}

/// The last `TAG {json}` line of an exited node's stdout (read to its end: the reader thread
/// may still be forwarding the last lines when the process has exited).
fn summary_line<T: serde::de::DeserializeOwned>(
    rx: &mpsc::Receiver<String>,
    tag: &str,
) -> Option<T> {
    let mut last = None;
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(10)) {
        if let Some(s) = line.strip_prefix(tag) {
            last = Some(s.trim().to_string());
        }
    }
    last.and_then(|s| serde_json::from_str(&s).ok())
}

/// How long a lockstep simulator waits for a command before holding the last one. A lockstep
/// run is deterministic only if no step is held, so this is generous (a debug build on a loaded
/// machine); a controller that dies ends the run at once instead (see [`run`]).
pub const LOCKSTEP_TIMEOUT_S: f64 = 30.0;

fn spawn(binary: &Path, args: &[String], log: &Path) -> Result<(Child, mpsc::Receiver<String>)> {
    let log_file =
        std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let mut child = Command::new(binary)
        .args(args)
        .env("ROS_LOCALHOST_ONLY", "1")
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
    let mut analysis = Analysis::default();
    let mut live = match options.foxglove {
        Some(addr) => {
            let view = LiveView::start(addr, &topics)?;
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
    let (mut mpc, mpc_out) = spawn(&mpc_bin, &mpc_args, &dir.join("mpc_node.log"))?;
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
    let (mut sim, sim_out) = spawn(&sim_bin, &sim_args, &dir.join("sim_node.log"))?;
    let ts = controller.sample_time();
    // Stamps of the commands and stats stored so far, to know when the last ones are in.
    let stored = std::cell::RefCell::new((BTreeSet::new(), BTreeSet::new()));
    let mut observe = |topic: &str, t: i64, cdr: &[u8]| {
        let mut s = stored.borrow_mut();
        if topic.ends_with("/cmd") {
            s.0.insert(t);
        } else if topic.ends_with("/mpc/stats") {
            s.1.insert(t);
        }
        if let Some(view) = live.as_mut() {
            view.log(topic, t, cdr);
        }
        analysis.observe(plant, topic, t, cdr)
    };
    let sim_status = loop {
        let n = recorder.poll_with(&mut observe)?;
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
    let sim_summary: Option<SimSummary> = summary_line(&sim_out, "SIM_SUMMARY");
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
            let s = stored.borrow();
            s.0.contains(&t) && s.1.contains(&t)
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
    let node_summary: Option<NodeSummary> = summary_line(&mpc_out, "MPC_SUMMARY");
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
    let _ = std::fs::remove_dir_all(&dir);
    let mut report = RunReport {
        sim: sim_summary.unwrap_or_default(),
        node: node_summary.unwrap_or_default(),
        recorded,
        ..Default::default()
    };
    report.text = summarise(plant, &analysis, &mut report, ts, options, &limits);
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

fn summarise(
    plant: PlantKind,
    rec: &Analysis,
    report: &mut RunReport,
    ts: f64,
    options: &RunOptions,
    limits: &Limits,
) -> String {
    use std::fmt::Write;
    let mut out = String::new();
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
    // The hard rate bounds, on consecutive recorded commands. Allowed: the rounding of u ± δ in
    // the controller's precision (f64 in this process; a board computes in f32, where a few ulps
    // of |u| stay far below δ, which validation keeps at 64 ulps or more).
    let ulp = if options.backend.is_some() {
        f64::from(f32::EPSILON)
    } else {
        f64::EPSILON
    };
    let rate_violation = limits.rate_max.as_ref().map_or(0.0, |d| {
        rec.commands
            .values()
            .zip(rec.commands.values().skip(1))
            .flat_map(|(a, b)| {
                a.iter().zip(b).zip(d).map(|((a, b), d)| {
                    let slack = 4.0 * ulp * (a.abs().max(b.abs()) + d);
                    ((b - a).abs() - d - slack).max(0.0)
                })
            })
            .fold(0.0, f64::max)
    });
    let violation = rec
        .commands
        .values()
        .flat_map(|u| {
            u.iter()
                .zip(lo.iter().zip(&hi))
                .map(|(v, (l, h))| (l - v).max(v - h).max(0.0))
        })
        .fold(0.0, f64::max);
    let violation = violation.max(rate_violation);
    report.bound_violation = violation;
    let _ = writeln!(
        out,
        "fgmpc run {} over ROS 2 ({}), {} states, {} commands recorded",
        plant.name(),
        match options.mode {
            TimeMode::Lockstep => "lockstep".to_string(),
            TimeMode::Realtime(f) => format!("real-time factor {f}"),
        },
        rec.states.len(),
        rec.commands.len()
    );
    let reference_at = |t: i64| -> Vec<f64> {
        rec.references
            .iter()
            .rev()
            .find(|(rt, _)| *rt <= t)
            .or(rec.references.first())
            .map(|(_, v)| v.clone())
            .unwrap_or_default()
    };
    match plant {
        PlantKind::Quadrotor => {
            // Position error and yaw error against the reference in force.
            let errors: Vec<(i64, f64, f64)> = rec
                .states
                .iter()
                .map(|(t, x)| {
                    let r = reference_at(*t);
                    let r = if r.len() == 6 {
                        r
                    } else {
                        vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
                    };
                    let e = ((x[quadrotor::X] - r[0]).powi(2)
                        + (x[quadrotor::Y] - r[1]).powi(2)
                        + (x[quadrotor::Z] - r[2]).powi(2))
                    .sqrt();
                    (*t, e, (x[quadrotor::PSI] - r[5]).abs())
                })
                .collect();
            let band = 0.02;
            let settle = errors
                .iter()
                .rposition(|(_, e, yaw)| *e > band || *yaw > band)
                .map(|i| errors.get(i + 1).map(|s| s.0));
            let _ = match settle {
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
            if let Some((_, e, yaw)) = errors.last() {
                let _ = writeln!(
                    out,
                    "  final position error {e:.2e} m, yaw error {yaw:.2e} rad"
                );
            }
        }
        PlantKind::Ph => {
            let mut segments: Vec<(i64, f64)> =
                rec.references.iter().map(|(t, v)| (*t, v[0])).collect();
            segments.dedup_by(|a, b| a.1 == b.1);
            for (i, (start, ph_ref)) in segments.iter().enumerate() {
                let end = segments.get(i + 1).map_or(i64::MAX, |s| s.0);
                let inside: Vec<(i64, f64)> = rec
                    .states
                    .range(*start..end)
                    .map(|(t, s)| (*t, s[3]))
                    .collect();
                let Some(last) = inside.last() else { continue };
                let settled = inside
                    .iter()
                    .rposition(|(_, ph)| (ph - ph_ref).abs() > 0.1)
                    .map_or(Some(*start), |i| inside.get(i + 1).map(|s| s.0));
                let _ = writeln!(
                    out,
                    "  pH {ph_ref:.1} from {:.0} min: settled (±0.1) after {}, final error {:.1e}",
                    *start as f64 / 60e9,
                    settled.map_or("not settled".into(), |t| format!(
                        "{:.1} min",
                        (t - start) as f64 / 60e9
                    )),
                    last.1 - ph_ref
                );
            }
        }
        PlantKind::Linear => summarise_linear(&mut out, rec, limits),
    }
    let _ = writeln!(
        out,
        "  constraint check: largest bound violation of {} commands: {violation:.1e}",
        rec.commands.len()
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
fn summarise_linear(out: &mut String, rec: &Analysis, limits: &Limits) {
    use std::fmt::Write;
    let Some((_, y0)) = rec.outputs.iter().next() else {
        return;
    };
    let reference_at = |t: i64| -> Option<&Vec<f64>> {
        rec.references
            .iter()
            .rev()
            .find(|(rt, _)| *rt <= t)
            .or(rec.references.first())
            .map(|(_, v)| v)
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
    for i in 0..y0.len() {
        let errors: Vec<(i64, f64)> = rec
            .outputs
            .iter()
            .filter_map(|(t, y)| Some((*t, y.get(i)? - reference_at(*t)?.get(i)?)))
            .collect();
        let Some((_, last)) = errors.last() else {
            continue;
        };
        let settled = errors
            .iter()
            .rposition(|(_, e)| e.abs() > band)
            .map_or(Some(errors[0].0), |k| errors.get(k + 1).map(|s| s.0));
        let _ = writeln!(
            out,
            "  output y{i}: final error {last:.2e}; within ±{band:.3} (1 % of the largest \
             reference step) {}",
            settled.map_or("not within the run".to_string(), |t| format!(
                "from {:.2} s on",
                t as f64 * 1e-9
            ))
        );
    }
    if let (Some(lo), Some(hi)) = (&limits.output_min, &limits.output_max) {
        let worst = rec
            .outputs
            .values()
            .flat_map(|y| {
                y.iter()
                    .zip(lo.iter().zip(hi))
                    .map(|(v, (l, h))| (l - v).max(v - h).max(0.0))
            })
            .fold(0.0, f64::max);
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
mod tests {
    use super::*;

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
