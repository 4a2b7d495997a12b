//! `fgmpc replay FILE [--tolerance T] [--resimulate]`: the regression check of a recorded
//! closed loop.
//!
//! The bag carries the controller it was recorded with (metadata record `fgmpc`, key
//! `controller`: the [`ControllerSpec`] YAML; key `plant`). Replay rebuilds that controller with
//! the node's own code — [`NodeOptions::supervisor`], i.e. the same backend behind the same
//! safety supervisor, with the node's defaults for the parameters `fgmpc run` does not set — and
//! feeds it the recorded messages in the order the node sees them: at each stamp the `/clock`
//! tick, then the references (the simulator publishes a reference before the state of its
//! step), then the state. States and references are decoded by the node's conversions
//! (`mpc_ros::convert`). Each computed command is paired with the recorded command of the same
//! stamp (method §5: a command carries its state's stamp), and the largest deviation per input
//! channel is reported. The same code on the same inputs gives the same f64 operations, so a
//! faithful replay deviates by exactly 0; the default tolerance only allows for a future change
//! of summation order.
//!
//! `--resimulate` reruns the whole loop offline in lockstep instead: the nonlinear plant of
//! `mpc_core::sim` (started as the simulator starts it: the simulator's default initial state
//! when the first recorded state is that one, else the first recorded state), its state passed
//! through the same message conversions as over DDS, the controller as above, and the recorded
//! references; it compares the resimulated states and commands with the recorded ones.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use mpc_bag::Bag;
use mpc_core::plant::{quadrotor, PhParams, QuadrotorParams};
use mpc_core::sim::{Disturbed, LinearPlant, PhPlant, Plant, QuadrotorPlant};
use mpc_ros::args::RosArgs;
use mpc_ros::convert::{self, PlantKind};
use mpc_ros::msg::{
    from_cdr, Clock, Float64, FlowCommand, InputVector, LinearState, Odometry, PhState,
    PoseStamped, ReferenceVector, SolverStats, Time, WrenchStamped,
};
use sim_node::config::SimConfig;

use mpc_core::design::ControllerSpec;
use mpc_node::node::NodeOptions;
use mpc_node::safety::{StateFault, Supervisor};

/// Default `--tolerance`: the largest accepted |computed − recorded| per input channel, in the
/// channel's units. Replay runs the recorded code path on bit-identical inputs and deviates by
/// exactly 0; 1e-9 (N, N·m, L/min) leaves room for a harmless reordering of sums and is still
/// six orders below any controller change worth noticing.
pub const DEFAULT_TOLERANCE: f64 = 1e-9;

/// What to check.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayOptions {
    /// Largest accepted deviation per channel.
    pub tolerance: f64,
    /// Rerun the plant too and compare trajectories.
    pub resimulate: bool,
    /// Replay with this controller instead of the bag's (to see what a change does).
    pub controller: Option<ControllerSpec>,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            tolerance: DEFAULT_TOLERANCE,
            resimulate: false,
            controller: None,
        }
    }
}

/// The largest deviation on one channel.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelDeviation {
    /// Channel name, e.g. `u1 thrust (force.z)`.
    pub name: String,
    /// Largest |computed − recorded|.
    pub max_abs: f64,
    /// Stamp (ns) where it occurs.
    pub at_ns: i64,
}

/// The outcome of a replay.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// The bag.
    pub file: String,
    /// Its plant.
    pub plant: PlantKind,
    /// Whether the plant was resimulated.
    pub resimulated: bool,
    /// Commands compared (paired by stamp).
    pub compared: usize,
    /// Recorded states with no recorded command of their stamp, or the reverse.
    pub unpaired: usize,
    /// Per input channel.
    pub inputs: Vec<ChannelDeviation>,
    /// Per state component (resimulation only).
    pub states: Vec<ChannelDeviation>,
    /// Commands whose SolverStats status differs from the recorded one.
    pub status_mismatches: usize,
    /// Largest |Δ iterations| against the recorded SolverStats.
    pub iteration_deviation: u32,
    /// The tolerance applied.
    pub tolerance: f64,
    /// Unstamped references moved to the sample the node took them in: (logged, applied) ns.
    pub moved_references: Vec<(i64, i64)>,
}

impl ReplayReport {
    /// The largest deviation over all channels (inputs and, resimulated, states).
    pub fn max_deviation(&self) -> f64 {
        self.inputs
            .iter()
            .chain(&self.states)
            .map(|c| c.max_abs)
            .fold(0.0, f64::max)
    }

    /// Within tolerance, every command paired, no status changed.
    pub fn passed(&self) -> bool {
        self.compared > 0
            && self.unpaired == 0
            && self.status_mismatches == 0
            && self.max_deviation() <= self.tolerance
    }
}

impl fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "fgmpc replay {} ({}{}): {} commands compared by stamp, {} unpaired",
            self.file,
            self.plant.name(),
            if self.resimulated {
                ", plant resimulated in lockstep"
            } else {
                ", recorded states"
            },
            self.compared,
            self.unpaired
        )?;
        let width = self
            .inputs
            .iter()
            .chain(&self.states)
            .map(|c| c.name.chars().count())
            .max()
            .unwrap_or(0);
        let line = |f: &mut fmt::Formatter<'_>, c: &ChannelDeviation| {
            let pad = width - c.name.chars().count();
            writeln!(
                f,
                "  {}{:pad$}  max |Δ| {:.3e} at t = {:.3} s{}",
                c.name,
                "",
                c.max_abs,
                c.at_ns as f64 * 1e-9,
                if c.max_abs > self.tolerance {
                    "  > tolerance"
                } else {
                    ""
                }
            )
        };
        writeln!(f, " commands:")?;
        for c in &self.inputs {
            line(f, c)?;
        }
        if !self.states.is_empty() {
            writeln!(f, " states:")?;
            for c in &self.states {
                line(f, c)?;
            }
        }
        for (logged, applied) in &self.moved_references {
            writeln!(
                f,
                "  unstamped reference logged at {:.3} s taken as received before the state of \
                 {:.3} s (the recorder stamps it with the latest /clock it had seen)",
                *logged as f64 * 1e-9,
                *applied as f64 * 1e-9
            )?;
        }
        writeln!(
            f,
            "  solver status differs on {} commands; iterations differ by up to {}",
            self.status_mismatches, self.iteration_deviation
        )?;
        writeln!(
            f,
            "{}: largest deviation {:.3e}, tolerance {:.1e}",
            if self.passed() { "PASS" } else { "FAIL" },
            self.max_deviation(),
            self.tolerance
        )
    }
}

/// One input to the controller, in node order within a stamp.
#[derive(Clone, Debug)]
enum Event {
    Clock,
    /// A reference; `Some(id)` for an unstamped one (logged at the recorder's latest `/clock`).
    Reference(Result<Vec<f64>, String>, Option<usize>),
    State(Measurement),
}

type Measurement = Result<(Vec<f64>, Vec<f64>), StateFault>;

impl Event {
    fn rank(&self) -> u8 {
        match self {
            Self::Clock => 0,
            Self::Reference(..) => 1,
            Self::State(_) => 2,
        }
    }
}

/// The recorded run, decoded.
struct Recording {
    plant: PlantKind,
    controller: ControllerSpec,
    /// (NX, NU, NY) of the controller.
    dims: (usize, usize, usize),
    /// The `initial_input` the run gave the nodes (metadata key), if any.
    initial_input: Option<Vec<f64>>,
    /// (stamp ns, event) in node order.
    events: Vec<(i64, Event)>,
    /// Recorded commands by stamp.
    commands: BTreeMap<i64, Vec<f64>>,
    /// Recorded SolverStats (status, iterations) by stamp.
    stats: BTreeMap<i64, (u8, u32)>,
    /// Recorded core states by stamp.
    states: BTreeMap<i64, Vec<f64>>,
    /// Unstamped references.
    unstamped: usize,
}

fn decode<M: mpc_ros::msg::RosMessage>(topic: &str, log_time: u64, data: &[u8]) -> Result<M> {
    from_cdr::<M>(data).map_err(|e| {
        anyhow!(
            "message on {topic} at log time {} ns does not decode as {}: {e}",
            log_time,
            M::info().ros_name()
        )
    })
}

/// The node's decoding of a quadrotor state message (node.rs `Io::next_state`).
fn quadrotor_measurement(m: &Odometry) -> Measurement {
    convert::state_from_odometry(m)
        .map(|x| (x.to_vec(), QuadrotorParams::output(&x).to_vec()))
        .map_err(|e| StateFault::from(&e))
}

/// The node's decoding of a linear plant's state message.
fn linear_measurement(m: &LinearState, (nx, _, ny): (usize, usize, usize)) -> Measurement {
    convert::linear_state_from_message(m, nx, ny).map_err(|e| StateFault::from(&e))
}

/// The node's decoding of a pH state message.
fn ph_measurement(m: &PhState) -> Measurement {
    convert::ph_state_from_message(m)
        .map(|(x, ph)| (x.to_vec(), vec![ph]))
        .map_err(|e| StateFault::from(&e))
}

fn read(path: &Path, controller: Option<&ControllerSpec>) -> Result<Recording> {
    let bag = Bag::open(path).with_context(|| format!("replay {}", path.display()))?;
    let meta = bag.metadata_named("fgmpc").ok_or_else(|| {
        anyhow!(
            "replay {}: no metadata record 'fgmpc' (topics: {}): only bags recorded by `fgmpc run` \
             carry the controller to rebuild",
            path.display(),
            bag.channels()
                .map(|c| c.topic.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    let entry = |k: &str| {
        meta.entries.get(k).ok_or_else(|| {
            anyhow!(
                "replay {}: metadata 'fgmpc' at byte offset {} has no key {k:?}",
                path.display(),
                meta.offset
            )
        })
    };
    let plant = PlantKind::parse(entry("plant")?)
        .map_err(|e| anyhow!("replay {}: metadata 'fgmpc' key plant: {e}", path.display()))?;
    let controller = match controller {
        Some(c) => c.clone(),
        None => ControllerSpec::from_yaml(
            entry("controller")?,
            &format!("{} metadata 'fgmpc' key controller", path.display()),
        )?,
    };
    let dims = controller.dimensions()?;
    let initial_input = match meta.entries.get("initial_input") {
        None => None,
        Some(text) => Some(serde_yaml::from_str::<Vec<f64>>(text).map_err(|e| {
            anyhow!(
                "replay {}: metadata 'fgmpc' key initial_input: {e}",
                path.display()
            )
        })?),
    };
    let p = plant.name();
    let (state_topic, cmd_topic, ref_topic, stats_topic) = (
        format!("/{p}/state"),
        format!("/{p}/cmd"),
        format!("/{p}/reference"),
        format!("/{p}/mpc/stats"),
    );
    let (state_type, cmd_type, ref_type) = match plant {
        PlantKind::Quadrotor => (
            "nav_msgs/msg/Odometry",
            "geometry_msgs/msg/WrenchStamped",
            "geometry_msgs/msg/PoseStamped",
        ),
        PlantKind::Ph => (
            "mpc_msgs/msg/PhState",
            "mpc_msgs/msg/FlowCommand",
            "std_msgs/msg/Float64",
        ),
        PlantKind::Linear => (
            "mpc_msgs/msg/LinearState",
            "mpc_msgs/msg/InputVector",
            "mpc_msgs/msg/ReferenceVector",
        ),
    };
    bag.require_topic(&state_topic, state_type)?;
    bag.require_topic(&cmd_topic, cmd_type)?;
    let mut rec = Recording {
        plant,
        controller,
        dims,
        initial_input,
        events: vec![],
        commands: BTreeMap::new(),
        stats: BTreeMap::new(),
        states: BTreeMap::new(),
        unstamped: 0,
    };
    for m in bag.messages() {
        let topic = m.channel.topic.as_str();
        let t = m.log_time as i64;
        if topic == "/clock" {
            let c: Clock = decode(topic, m.log_time, m.data)?;
            rec.events.push((c.clock.to_nanos(), Event::Clock));
        } else if topic == state_topic {
            let (stamp, measurement) = match plant {
                PlantKind::Quadrotor => {
                    let s: Odometry = decode(topic, m.log_time, m.data)?;
                    (s.header.stamp.to_nanos(), quadrotor_measurement(&s))
                }
                PlantKind::Ph => {
                    let s: PhState = decode(topic, m.log_time, m.data)?;
                    (s.header.stamp.to_nanos(), ph_measurement(&s))
                }
                PlantKind::Linear => {
                    let s: LinearState = decode(topic, m.log_time, m.data)?;
                    (s.header.stamp.to_nanos(), linear_measurement(&s, dims))
                }
            };
            if let Ok((x, _)) = &measurement {
                rec.states.entry(stamp).or_insert(x.clone());
            }
            rec.events.push((stamp, Event::State(measurement)));
        } else if topic == cmd_topic {
            let (stamp, u) = match plant {
                PlantKind::Quadrotor => {
                    let c: WrenchStamped = decode(topic, m.log_time, m.data)?;
                    (
                        c.header.stamp.to_nanos(),
                        convert::input_from_wrench(&c).to_vec(),
                    )
                }
                PlantKind::Ph => {
                    let c: FlowCommand = decode(topic, m.log_time, m.data)?;
                    (c.header.stamp.to_nanos(), vec![c.base_flow])
                }
                PlantKind::Linear => {
                    let c: InputVector = decode(topic, m.log_time, m.data)?;
                    (c.header.stamp.to_nanos(), c.u)
                }
            };
            rec.commands.entry(stamp).or_insert(u);
        } else if topic == ref_topic {
            bag.require_topic(&ref_topic, ref_type)?;
            let (stamp, r, id) = match plant {
                PlantKind::Quadrotor => {
                    let r: PoseStamped = decode(topic, m.log_time, m.data)?;
                    (
                        r.header.stamp.to_nanos(),
                        convert::reference_from_pose(&r)
                            .map(|v| v.to_vec())
                            .map_err(|e| e.to_string()),
                        None,
                    )
                }
                // std_msgs/Float64 has no stamp: the recorder logs it at the simulated time.
                PlantKind::Ph => {
                    let r: Float64 = decode(topic, m.log_time, m.data)?;
                    (
                        t,
                        convert::reference_from_float(&r)
                            .map(|v| v.to_vec())
                            .map_err(|e| e.to_string()),
                        Some(rec.unstamped),
                    )
                }
                PlantKind::Linear => {
                    let r: ReferenceVector = decode(topic, m.log_time, m.data)?;
                    (
                        r.header.stamp.to_nanos(),
                        convert::reference_from_vector(&r, dims.2).map_err(|e| e.to_string()),
                        None,
                    )
                }
            };
            rec.unstamped += usize::from(id.is_some());
            rec.events.push((stamp, Event::Reference(r, id)));
        } else if topic == stats_topic {
            let s: SolverStats = decode(topic, m.log_time, m.data)?;
            rec.stats
                .entry(s.header.stamp.to_nanos())
                .or_insert((s.status, s.iterations));
        }
    }
    // Stable: references keep their recorded order within a stamp.
    rec.events.sort_by_key(|(t, e)| (*t, e.rank()));
    if rec.states.is_empty() {
        bail!(
            "replay {}: no usable state on {state_topic} to replay",
            path.display()
        );
    }
    Ok(rec)
}

fn supervisor(rec: &Recording) -> Result<Supervisor<Box<dyn mpc_node::backend::Backend>>> {
    // As `fgmpc run` starts mpc_node: the plant's defaults, this controller, simulated time.
    let mut options = match rec.plant {
        PlantKind::Linear => NodeOptions::with_controller(rec.plant, rec.controller.clone()),
        _ => {
            let mut o = NodeOptions::defaults(rec.plant);
            o.controller = rec.controller.clone();
            o
        }
    };
    if let Some(u) = &rec.initial_input {
        options.initial_input = u.clone();
    }
    options.use_sim_time = true;
    options.report_solve_time = false;
    options.supervisor()
}

fn input_names(plant: PlantKind, nu: usize) -> Vec<String> {
    let fixed: Vec<&str> = match plant {
        PlantKind::Quadrotor => vec![
            "u1 thrust (force.z)",
            "u2 pitch torque (torque.y)",
            "u3 roll torque (torque.x)",
            "u4 yaw torque (torque.z)",
        ],
        PlantKind::Ph => vec!["qB base flow (base_flow)"],
        PlantKind::Linear => return (0..nu).map(|i| format!("u{i} (u[{i}])")).collect(),
    };
    fixed.into_iter().map(String::from).collect()
}

fn state_names(plant: PlantKind, nx: usize) -> Vec<String> {
    let fixed: Vec<&str> = match plant {
        PlantKind::Quadrotor => vec![
            "x", "x rate", "y", "y rate", "z", "z rate", "θ pitch", "θ rate", "φ roll", "φ rate",
            "ψ yaw", "ψ rate",
        ],
        PlantKind::Ph => vec!["[A⁻] acid", "[B⁺] base", "[X⁻] buffer"],
        PlantKind::Linear => return (0..nx).map(|i| format!("x{i} (x[{i}])")).collect(),
    };
    fixed.into_iter().map(String::from).collect()
}

/// Largest |a − b| per component over stamps present in both; (deviations, paired, unpaired).
fn compare(
    names: &[String],
    computed: &BTreeMap<i64, Vec<f64>>,
    recorded: &BTreeMap<i64, Vec<f64>>,
) -> (Vec<ChannelDeviation>, usize, usize) {
    let mut out: Vec<ChannelDeviation> = names
        .iter()
        .map(|n| ChannelDeviation {
            name: n.clone(),
            max_abs: 0.0,
            at_ns: 0,
        })
        .collect();
    let mut paired = 0;
    for (t, a) in computed {
        let Some(b) = recorded.get(t) else { continue };
        paired += 1;
        for (c, (x, y)) in out.iter_mut().zip(a.iter().zip(b)) {
            // NaN on either side (a broken answer) counts as infinitely far.
            let d = if x == y { 0.0 } else { (x - y).abs() };
            let d = if d.is_nan() { f64::INFINITY } else { d };
            if d > c.max_abs {
                c.max_abs = d;
                c.at_ns = *t;
            }
        }
    }
    let unpaired = computed.len() + recorded.len() - 2 * paired;
    (out, paired, unpaired)
}

/// Replays `path` (see the module documentation).
///
/// # Errors
/// The bag cannot be read strictly, lacks the `fgmpc` metadata or the plant's topics, a message
/// does not decode, the controller does not rebuild, or (resimulating) the plant fails.
pub fn replay(path: &Path, options: &ReplayOptions) -> Result<ReplayReport> {
    if options.tolerance.is_nan() || options.tolerance < 0.0 {
        bail!(
            "--tolerance: must be a non-negative number, got {}",
            options.tolerance
        );
    }
    let mut rec = read(path, options.controller.as_ref())?;
    let moved_references = place_unstamped_references(&mut rec, options.tolerance)?;
    let mut commands: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    let mut stats: BTreeMap<i64, (u8, u32)> = BTreeMap::new();
    let mut resimulated_states = BTreeMap::new();
    if options.resimulate {
        let mut sup = supervisor(&rec)?;
        resimulate(
            &rec,
            &mut sup,
            &mut commands,
            &mut stats,
            &mut resimulated_states,
        )?;
    } else {
        (commands, stats) = replay_events(&rec, None)?;
    }
    let (nx, nu, _) = rec.dims;
    let (inputs, compared, unpaired) =
        compare(&input_names(rec.plant, nu), &commands, &rec.commands);
    let states = if options.resimulate {
        compare(
            &state_names(rec.plant, nx),
            &resimulated_states,
            &rec.states,
        )
        .0
    } else {
        vec![]
    };
    let mut status_mismatches = 0;
    let mut iteration_deviation = 0;
    for (t, (status, iterations)) in &stats {
        if let Some((s, i)) = rec.stats.get(t) {
            status_mismatches += usize::from(s != status);
            iteration_deviation = iteration_deviation.max(i.abs_diff(*iterations));
        }
    }
    Ok(ReplayReport {
        file: path.display().to_string(),
        plant: rec.plant,
        resimulated: options.resimulate,
        compared,
        unpaired,
        inputs,
        states,
        status_mismatches,
        iteration_deviation,
        tolerance: options.tolerance,
        moved_references,
    })
}

type Commands = BTreeMap<i64, Vec<f64>>;
type StatsByStamp = BTreeMap<i64, (u8, u32)>;

/// Feeds the recorded events (up to stamp `until`) to a fresh supervisor, as the node would.
fn replay_events(rec: &Recording, until: Option<i64>) -> Result<(Commands, StatsByStamp)> {
    let mut sup = supervisor(rec)?;
    let (mut commands, mut stats) = (BTreeMap::new(), BTreeMap::new());
    let mut now: Option<i64> = None;
    for (t, event) in &rec.events {
        if until.is_some_and(|u| *t > u) {
            break;
        }
        match event {
            Event::Clock => {
                now = Some(*t);
                let _ = sup.on_time(*t);
            }
            Event::Reference(r, _) => {
                let _ = sup.on_reference(r.clone());
            }
            Event::State(m) => {
                let d = sup.on_state(Time::from_nanos(*t), now.unwrap_or(*t), m.clone());
                if !d.repeat {
                    commands.entry(*t).or_insert(d.input.clone());
                    stats.entry(*t).or_insert((d.status, d.iterations));
                }
            }
        }
    }
    Ok((commands, stats))
}

/// Places each unstamped reference (`std_msgs/Float64` on `/ph/reference`) at the sample the
/// node evidently took it in. The recorder logs such a message at the latest `/clock` it had
/// seen, which can be one sample early or late (the reference is reliable, the clock best
/// effort, and DDS does not order across topics), while the node takes it before the state of
/// the step it was published for. Of the recorded sample and its two neighbours, the first
/// (in that order) under which the commands around it match the recorded ones within
/// `tolerance` is used; none matching leaves the recorded time (and the replay then fails
/// there). Returns (recorded, applied) stamps of the moved ones.
fn place_unstamped_references(rec: &mut Recording, tolerance: f64) -> Result<Vec<(i64, i64)>> {
    let ts = (rec.controller.sample_time() * 1e9).round() as i64;
    let mut moved = vec![];
    for id in 0..rec.unstamped {
        let position = |rec: &Recording| {
            rec.events
                .iter()
                .position(|(_, e)| matches!(e, Event::Reference(_, Some(i)) if *i == id))
        };
        let Some(at) = position(rec) else { continue };
        let recorded = rec.events[at].0;
        let mut chosen = recorded;
        for candidate in [recorded, recorded - ts, recorded + ts] {
            if let Some(at) = position(rec) {
                rec.events[at].0 = candidate;
            }
            rec.events.sort_by_key(|(t, e)| (*t, e.rank()));
            let window = (recorded - ts)..=(recorded + 2 * ts);
            let (commands, _) = replay_events(rec, Some(*window.end()))?;
            let matches = commands.range(window).all(|(t, u)| {
                rec.commands.get(t).is_some_and(|r| {
                    u.iter()
                        .zip(r)
                        .all(|(a, b)| a == b || (a - b).abs() <= tolerance)
                })
            });
            if matches {
                chosen = candidate;
                break;
            }
        }
        if let Some(at) = position(rec) {
            rec.events[at].0 = chosen;
        }
        rec.events.sort_by_key(|(t, e)| (*t, e.rank()));
        if chosen != recorded {
            moved.push((recorded, chosen));
        }
    }
    Ok(moved)
}

/// The simulator's plant at the start of the recorded run.
fn initial_plant(rec: &Recording) -> Result<(Box<dyn Plant>, f64)> {
    if rec.plant == PlantKind::Linear {
        return initial_linear_plant(rec);
    }
    let (_, args) = RosArgs::parse(["--ros-args", "-p", &format!("plant:={}", rec.plant.name())])?;
    let config = SimConfig::from_parameters(&args.parameters("/sim_node")?)?;
    let (first_t, first) = rec
        .states
        .iter()
        .next()
        .map(|(t, x)| (*t, x.clone()))
        .ok_or_else(|| anyhow!("no recorded state"))?;
    if first_t != 0 {
        bail!(
            "--resimulate: the first recorded state is at t = {} s, not 0: the run's start is \
             not in the bag",
            first_t as f64 * 1e-9
        );
    }
    // The recorded quadrotor state went through a quaternion, so it is the simulator's default
    // only to rounding: take the exact default then (as the simulator did).
    let x0 = if first
        .iter()
        .zip(&config.initial_state)
        .all(|(a, b)| (a - b).abs() <= 1e-9)
    {
        config.initial_state.clone()
    } else {
        first
    };
    let disturbances = config.disturbances.clone();
    let mut plant: Box<dyn Plant> = match rec.plant {
        PlantKind::Quadrotor => Box::new(Disturbed::new(
            QuadrotorPlant::new(QuadrotorParams::default()),
            disturbances,
        )?),
        PlantKind::Linear => return initial_linear_plant(rec),
        PlantKind::Ph => {
            let params = PhParams {
                sample_time_s: config.sample_time,
                ..PhParams::default()
            };
            Box::new(Disturbed::new(
                PhPlant::at_steady_state(params, config.initial_input[0]),
                disturbances,
            )?)
        }
    };
    plant.set_state(&x0)?;
    Ok((plant, config.sample_time))
}

/// A linear plant as the simulator builds it from the bag's controller: the recorded first
/// state (carried exactly, as plain float64), the run's initial input (zero by default).
fn initial_linear_plant(rec: &Recording) -> Result<(Box<dyn Plant>, f64)> {
    let ControllerSpec::Linear(config) = &rec.controller else {
        bail!("--resimulate: a linear plant needs a linear controller configuration");
    };
    let (first_t, first) = rec
        .states
        .iter()
        .next()
        .ok_or_else(|| anyhow!("no recorded state"))?;
    if *first_t != 0 {
        bail!(
            "--resimulate: the first recorded state is at t = {} s, not 0: the run's start is \
             not in the bag",
            *first_t as f64 * 1e-9
        );
    }
    let mut plant = LinearPlant::from_config(config)?;
    plant.set_state(first)?;
    if let Some(u) = &rec.initial_input {
        plant.set_input(u)?;
    }
    let ts = plant.sample_time_s();
    Ok((Box::new(plant), ts))
}

/// The loop in lockstep without DDS: measure, convert as over the wire, control, step.
fn resimulate(
    rec: &Recording,
    sup: &mut Supervisor<Box<dyn mpc_node::backend::Backend>>,
    commands: &mut BTreeMap<i64, Vec<f64>>,
    stats: &mut BTreeMap<i64, (u8, u32)>,
    states: &mut BTreeMap<i64, Vec<f64>>,
) -> Result<()> {
    let (mut plant, ts) = initial_plant(rec)?;
    let references: Vec<(i64, Result<Vec<f64>, String>)> = rec
        .events
        .iter()
        .filter_map(|(t, e)| match e {
            Event::Reference(r, _) => Some((*t, r.clone())),
            _ => None,
        })
        .collect();
    let mut next_reference = 0;
    let ts_ns = (ts * 1e9).round() as i64;
    for (k, recorded_t) in rec.states.keys().enumerate() {
        let t = k as i64 * ts_ns;
        if t != *recorded_t {
            bail!(
                "--resimulate: recorded state {k} is stamped {} s, expected {} s (a step is \
                 missing from the bag)",
                *recorded_t as f64 * 1e-9,
                t as f64 * 1e-9
            );
        }
        let _ = sup.on_time(t);
        while next_reference < references.len() && references[next_reference].0 <= t {
            let _ = sup.on_reference(references[next_reference].1.clone());
            next_reference += 1;
        }
        let stamp = Time::from_nanos(t);
        let measurement = match rec.plant {
            PlantKind::Quadrotor => {
                let mut x = [0.0; quadrotor::NX];
                plant.measure_state(&mut x)?;
                quadrotor_measurement(&convert::odometry_from_state(&x, stamp))
            }
            PlantKind::Ph => {
                let mut x = [0.0; 3];
                plant.measure_state(&mut x)?;
                let mut y = [0.0];
                plant.measure(&mut y)?;
                ph_measurement(&convert::ph_state_message(&x, y[0], stamp))
            }
            PlantKind::Linear => {
                let mut x = vec![0.0; plant.state_dim()];
                plant.measure_state(&mut x)?;
                let mut y = vec![0.0; plant.output_dim()];
                plant.measure(&mut y)?;
                linear_measurement(&convert::linear_state_message(&x, &y, stamp), rec.dims)
            }
        };
        if let Ok((x, _)) = &measurement {
            states.insert(t, x.clone());
        }
        let d = sup.on_state(stamp, t, measurement);
        commands.insert(t, d.input.clone());
        stats.insert(t, (d.status, d.iterations));
        if k + 1 < rec.states.len() {
            plant
                .step(&d.input, ts)
                .map_err(|e| anyhow!("plant step at t = {} s: {e}", t as f64 * 1e-9))?;
        }
    }
    Ok(())
}

/// `fgmpc replay FILE [--tolerance T] [--resimulate] [--config FILE]`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// A bag recorded by `fgmpc run` (it carries its controller in metadata `fgmpc`): the .mcap
    /// file, or the bag folder `--record DIR/` wrote.
    pub file: std::path::PathBuf,
    /// Largest accepted |computed − recorded| per channel, in the channel's units.
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Rerun the whole loop (plant too) offline in lockstep and compare trajectories.
    #[arg(long)]
    pub resimulate: bool,
    /// Replay with this controller configuration instead of the bag's (shows what a change
    /// would do to the recorded run).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Also draw the recorded run as a PNG: outputs against references and limits, inputs
    /// against their box, moves against the rate bounds.
    #[arg(long, value_name = "PNG")]
    pub plot: Option<std::path::PathBuf>,
}

/// Draws the recorded run of the bag at `path` (see [`crate::replay_figure`]); returns whether
/// text could be drawn.
///
/// # Errors
/// The bag cannot be read, or the figure cannot be drawn or written.
pub fn plot(path: &Path, out: &Path) -> Result<bool> {
    let rec = read(path, None)?;
    let mut outputs = BTreeMap::new();
    let mut references = Vec::new();
    for (t, e) in &rec.events {
        match e {
            Event::State(Ok((_, y))) => {
                outputs.entry(*t).or_insert_with(|| y.clone());
            }
            Event::Reference(Ok(r), _) => references.push((*t, r.clone())),
            _ => {}
        }
    }
    let initial_input = rec
        .initial_input
        .clone()
        .unwrap_or_else(|| match rec.plant {
            PlantKind::Linear => vec![0.0; rec.dims.1],
            _ => NodeOptions::defaults(rec.plant).initial_input,
        });
    let run = crate::replay_figure::RecordedRun {
        plant: rec.plant,
        controller: &rec.controller,
        outputs,
        references,
        commands: &rec.commands,
        initial_input,
        input_names: input_names(rec.plant, rec.dims.1),
    };
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    crate::replay_figure::render(&run, &format!("{name} ({})", rec.plant.name()), out)
}

/// Runs `fgmpc replay`, prints the report; exit status 1 past the tolerance.
///
/// # Errors
/// As [`replay`], or an unreadable `--config`.
pub fn command(args: ReplayArgs) -> Result<i32> {
    let controller = match &args.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Some(ControllerSpec::from_yaml(&text, &p.display().to_string())?)
        }
        None => None,
    };
    let report = replay(
        &args.file,
        &ReplayOptions {
            tolerance: args.tolerance,
            resimulate: args.resimulate,
            controller,
        },
    )?;
    print!("{report}");
    if let Some(out) = &args.plot {
        let text = plot(&args.file, out)?;
        println!(
            "figure: {}{}",
            out.display(),
            if text {
                ""
            } else {
                " (drawn without text: install fonts-dejavu-core)"
            }
        );
    }
    Ok(i32::from(!report.passed()))
}
