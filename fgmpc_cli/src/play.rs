//! `fgmpc play BAG [--rate R] [--loop]`: republishes a bag (an MCAP file or a rosbag2 bag
//! folder) like `ros2 bag play`.
//!
//! Every message is published on its recorded topic with its recorded timing (log-time gaps
//! divided by `--rate`) and the QoS the bag says was offered (`offered_qos_profiles` of its
//! channel; the method §5 profile of the topic when a channel carries none), `/clock` included, so
//! a node with `use_sim_time` follows the bag's time. Messages are decoded into the fgmpc types
//! before publishing (ros2-client publishes typed data), which also checks each one; a topic of
//! a type fgmpc does not know is reported and skipped.
//!
//! DDS runs only on loopback: `fgmpc play` re-runs itself in a loopback-only network namespace
//! (or, without one, restricts RustDDS to 127.0.0.1 when `ROS_LOCALHOST_ONLY=1`).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use mpc_bag::{Bag, Channel};
use mpc_ros::msg::{
    from_cdr, Clock, ConstraintStats, Float64, FlowCommand, InputVector, LinearState, Odometry,
    PhState, PoseStamped, ReferenceVector, RosMessage, SolverStats, WrenchStamped,
};
use mpc_ros::node::{NodeConfig, Publisher, RosNode};
use mpc_ros::ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};

use crate::recorder::known_topics;

/// A publisher of one topic, type erased: publishes CDR bytes as its type.
trait Outlet {
    fn publish(&self, cdr: &[u8]) -> Result<()>;
    fn subscribers(&self, node: &mut RosNode) -> usize;
}

struct TypedOutlet<M: RosMessage>(Publisher<M>);

impl<M: RosMessage> Outlet for TypedOutlet<M> {
    fn publish(&self, cdr: &[u8]) -> Result<()> {
        let m = from_cdr::<M>(cdr).map_err(|e| {
            anyhow!(
                "a message on {} does not decode as {}: {e}",
                self.0.topic(),
                M::info().ros_name()
            )
        })?;
        Ok(self.0.publish(m)?)
    }
    fn subscribers(&self, node: &mut RosNode) -> usize {
        self.0.subscription_count(node)
    }
}

fn outlet<M: RosMessage>(
    node: &mut RosNode,
    topic: &str,
    q: QosProfile,
) -> Result<Box<dyn Outlet>> {
    Ok(Box::new(TypedOutlet(node.publisher::<M>(topic, q)?)))
}

/// The QoS a channel says was offered: the first profile of its `offered_qos_profiles` (rosbag2
/// YAML, integer or named enums); `None` when it has none that parses.
pub fn offered_qos(channel: &Channel) -> Option<QosProfile> {
    let yaml: serde_yaml::Value = serde_yaml::from_str(channel.offered_qos_profiles()?).ok()?;
    let p = yaml.as_sequence()?.first()?;
    let field = |k: &str| -> Option<String> {
        let v = p.get(k)?;
        v.as_u64()
            .map(|n| n.to_string())
            .or_else(|| v.as_str().map(str::to_string))
    };
    let reliability = match field("reliability")?.as_str() {
        "1" | "reliable" => Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        },
        "2" | "best_effort" => Reliability::BestEffort,
        _ => return None,
    };
    let durability = match field("durability")?.as_str() {
        "1" | "transient_local" => Durability::TransientLocal,
        "2" | "volatile" => Durability::Volatile,
        _ => return None,
    };
    let depth = p
        .get("depth")
        .and_then(serde_yaml::Value::as_u64)
        .unwrap_or(1);
    let history = match field("history")?.as_str() {
        "1" | "keep_last" => History::KeepLast {
            depth: depth.max(1) as usize,
        },
        "2" | "keep_all" => History::KeepAll,
        _ => return None,
    };
    Some(
        QosProfile::subscription_default()
            .reliability(reliability)
            .durability(durability)
            .history(history),
    )
}

fn publisher_for(node: &mut RosNode, channel: &Channel) -> Result<Option<Box<dyn Outlet>>> {
    let spec_qos = known_topics()
        .into_iter()
        .find(|(t, ty, _)| *t == channel.topic && *ty == channel.type_name)
        .map(|(_, _, q)| q);
    let Some(q) = offered_qos(channel).or(spec_qos) else {
        bail!(
            "topic {} has no usable offered_qos_profiles and is not an fgmpc topic",
            channel.topic
        );
    };
    let topic = channel.topic.as_str();
    // A bag recorded before method §5's writers were all reliable (states were best effort)
    // is still played so that default rclcpp subscriptions get it.
    let q = mpc_ros::qos::offered_to_stock_readers(topic, q);
    Ok(Some(match channel.type_name.as_str() {
        "rosgraph_msgs/msg/Clock" => outlet::<Clock>(node, topic, q)?,
        "nav_msgs/msg/Odometry" => outlet::<Odometry>(node, topic, q)?,
        "geometry_msgs/msg/WrenchStamped" => outlet::<WrenchStamped>(node, topic, q)?,
        "geometry_msgs/msg/PoseStamped" => outlet::<PoseStamped>(node, topic, q)?,
        "mpc_msgs/msg/PhState" => outlet::<PhState>(node, topic, q)?,
        "mpc_msgs/msg/FlowCommand" => outlet::<FlowCommand>(node, topic, q)?,
        "std_msgs/msg/Float64" => outlet::<Float64>(node, topic, q)?,
        "mpc_msgs/msg/SolverStats" => outlet::<SolverStats>(node, topic, q)?,
        "mpc_msgs/msg/LinearState" => outlet::<LinearState>(node, topic, q)?,
        "mpc_msgs/msg/InputVector" => outlet::<InputVector>(node, topic, q)?,
        "mpc_msgs/msg/ReferenceVector" => outlet::<ReferenceVector>(node, topic, q)?,
        "mpc_msgs/msg/ConstraintStats" => outlet::<ConstraintStats>(node, topic, q)?,
        _ => return Ok(None),
    }))
}

/// What `fgmpc play` should do.
#[derive(Clone, Debug, PartialEq)]
pub struct PlayOptions {
    /// Playback speed (log-time gaps are divided by it).
    pub rate: f64,
    /// Start again from the beginning at the end, until stopped.
    pub repeat: bool,
    /// Wall time to wait after creating the publishers, for subscribers to discover them.
    pub delay: Duration,
    /// Before starting, wait up to this long for this many subscribers on every topic.
    pub wait_for_subscribers: Option<(usize, Duration)>,
}

/// Plays `path` on a new node until the end (or `stop`); returns the messages published.
///
/// # Errors
/// The bag cannot be read strictly, DDS errors, a message that does not decode.
pub fn play(path: &Path, options: &PlayOptions, stop: &AtomicBool) -> Result<u64> {
    if !(options.rate.is_finite() && options.rate > 0.0) {
        bail!("--rate: must be a positive factor, got {}", options.rate);
    }
    let bag = Bag::open(path).with_context(|| format!("play {}", path.display()))?;
    let mut node = RosNode::new(NodeConfig::new("fgmpc_play", "/")?)?;
    let mut outlets: BTreeMap<u16, Box<dyn Outlet>> = BTreeMap::new();
    for channel in bag.channels() {
        match publisher_for(&mut node, channel)? {
            Some(o) => {
                outlets.insert(channel.id, o);
            }
            None => eprintln!(
                "fgmpc play: skipping {} ({}): not a type fgmpc can publish",
                channel.topic, channel.type_name
            ),
        }
    }
    if let Some((n, timeout)) = options.wait_for_subscribers {
        let start = Instant::now();
        while outlets.values().any(|o| o.subscribers(&mut node) < n) {
            if start.elapsed() > timeout || stop.load(Ordering::SeqCst) {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    std::thread::sleep(options.delay);
    let first = bag.start_time();
    let mut published = 0;
    loop {
        let start = Instant::now();
        for m in bag.messages() {
            if stop.load(Ordering::SeqCst) {
                return Ok(published);
            }
            let Some(o) = outlets.get(&m.channel.id) else {
                continue;
            };
            let due = Duration::from_secs_f64((m.log_time - first) as f64 * 1e-9 / options.rate);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
            o.publish(m.data)?;
            published += 1;
        }
        if !options.repeat || stop.load(Ordering::SeqCst) {
            break;
        }
    }
    // Let reliable writers deliver the last samples before the node goes away.
    std::thread::sleep(Duration::from_millis(300));
    Ok(published)
}

/// `fgmpc play BAG [--rate R] [--loop]`.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// The bag: an .mcap file, or a rosbag2 bag folder (metadata.yaml and its .mcap file).
    pub file: std::path::PathBuf,
    /// Playback speed factor.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Play again from the start at the end, until SIGINT/SIGTERM.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Seconds to wait after creating the publishers, for subscribers to discover them.
    #[arg(long, default_value_t = 1.0)]
    pub delay: f64,
}

/// Runs `fgmpc play`; returns the exit status.
///
/// # Errors
/// As [`play`], or no way to keep DDS on loopback.
pub fn command(args: PlayArgs) -> Result<i32> {
    if !(args.delay.is_finite() && args.delay >= 0.0) {
        bail!("--delay: must be ≥ 0 seconds, got {}", args.delay);
    }
    // Check the bag before setting up DDS: a bad file is reported as it is.
    Bag::open(&args.file).with_context(|| format!("play {}", args.file.display()))?;
    if let Some(code) = mpc_ros::netns::isolate("fgmpc play").map_err(anyhow::Error::msg)? {
        return Ok(code);
    }
    let stop = mpc_ros::signals::install().map_err(anyhow::Error::msg)?;
    let n = play(
        &args.file,
        &PlayOptions {
            rate: args.rate,
            repeat: args.repeat,
            delay: Duration::from_secs_f64(args.delay),
            wait_for_subscribers: None,
        },
        stop,
    )?;
    println!(
        "fgmpc play: {n} messages published from {}",
        args.file.display()
    );
    Ok(0)
}
