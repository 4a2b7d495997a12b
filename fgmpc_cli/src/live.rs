//! The live view: `fgmpc run PLANT --foxglove HOST:PORT` serves the loop's topics to the
//! Foxglove app over the Foxglove WebSocket protocol, with Foxglove's own SDK (the `foxglove`
//! crate, its WebSocket server alone). The SDK negotiates the subprotocol `foxglove.sdk.v1` (the
//! messages of `foxglove.websocket.v1` under the name current Foxglove apps and bridges use; a
//! client offering only the old name gets HTTP 400) or `foxglove.sdk.v1.1`. The layout
//! `docs/foxglove/fgmpc.json` plots them.
//!
//! What is served: one channel per topic `fgmpc run` records, message encoding `cdr`, schema
//! encoding `ros2msg`, schema name the ROS type (`geometry_msgs/msg/WrenchStamped`) and schema
//! text the one the bag stores ([`schema_of`]: the `.msg` text and the definitions it depends
//! on, as rosbag2 writes them into MCAP), so the app decodes the
//! messages itself. The payloads are the CDR bytes the recorder stores, handed over as it takes
//! them (the first message of each stamp on each topic) with the bag's log time: simulated time
//! in ns since 0 (the app shows it as 1970-01-01 plus the simulated time).
//!
//! Best effort: the run never waits for a client. A client that connects late sees the messages
//! from then on, and on subscribing to a reference topic the last reference sent (the ROS
//! readers of the references are transient local for the same reason); a client that does not keep up loses the oldest messages of its queue (the SDK's
//! per-client backlog, 1024 messages); a channel nobody subscribes to costs one check per
//! message. The server runs on the SDK's own tokio threads: the run's thread only hands over
//! bytes and never blocks on a socket. The control loop itself is in `mpc_node` and `sim_node`,
//! other processes.
//!
//! Loopback only: the address must be a loopback address (127.0.0.0/8 or ::1). When `fgmpc run`
//! re-runs itself in a network namespace of its own (root with `unshare`, see
//! [`mpc_ros::netns`]), a server inside that namespace could not be reached from the caller's
//! loopback, so the outer process listens on the address in the caller's namespace and forwards
//! each connection into the run's ([`reexec_forwarding`]): it enters that namespace on the
//! connecting thread only (setns(2)), connects to the same address there and copies the bytes
//! both ways.
//!
//! The nodes have no such parameter: the SDK depends on the `mcap` crate, which the controller
//! node must not link (tests/tests/layering.rs), and the tool sees every topic of the loop
//! anyway.

use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _, Result};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, ChannelId, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};
use mpc_ros::msg::{all_types, TypeInfo};

use crate::recorder::known_topics;

/// The environment variable through which the outer `fgmpc run` tells the one it re-ran in a
/// namespace where to serve (the port it resolved, when `--foxglove` asked for port 0).
pub const ADDRESS_VAR: &str = "FGMPC_FOXGLOVE_ADDRESS";

/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "cdr";

/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "ros2msg";

/// Parses `--foxglove HOST:PORT`: an IP address (v4 or `[v6]`) and a port, loopback only.
///
/// # Errors
/// Not `IP:PORT`, or an address other than loopback.
pub fn parse_address(text: &str) -> Result<SocketAddr> {
    let addr: SocketAddr = text.parse().map_err(|_| {
        anyhow!(
            "--foxglove: expected IP:PORT (e.g. 127.0.0.1:8765, [::1]:8765, port 0 for any \
             free one), got {text:?}"
        )
    })?;
    if !addr.ip().is_loopback() {
        bail!(
            "--foxglove: {} is not a loopback address: the live view is served on loopback \
             only (127.0.0.1 or ::1)",
            addr.ip()
        );
    }
    Ok(addr)
}

/// The ROS type (`pkg/msg/Type`) of an fgmpc topic and its `ros2msg` schema text: the text the
/// bag stores for it ([`crate::recorder::topic_spec`] takes the same [`TypeInfo::schema`]).
///
/// # Errors
/// Not an fgmpc topic.
pub fn schema_of(topic: &str) -> Result<(String, String)> {
    let (_, type_name, _) = known_topics()
        .into_iter()
        .find(|(t, _, _)| *t == topic)
        .ok_or_else(|| anyhow!("--foxglove: {topic} is not an fgmpc topic"))?;
    let info: &'static TypeInfo = all_types()
        .into_iter()
        .find(|i| i.ros_name() == type_name)
        .ok_or_else(|| anyhow!("--foxglove: no message type {type_name} for {topic}"))?;
    Ok((type_name, info.schema()))
}

/// Whether a topic is latched: its last message is what a late subscriber needs (the references,
/// transient local in ROS, sent once per set-point change).
fn is_latched(topic: &str) -> bool {
    topic.ends_with("/reference")
}

/// The last message of each latched channel: log time ns and CDR bytes.
type Latest = Arc<Mutex<HashMap<ChannelId, (u64, Vec<u8>)>>>;

/// Sends a client that subscribes to a latched channel the channel's last message at once, so a
/// late client sees the reference in force (as a transient-local ROS reader would).
struct Latch {
    channels: HashMap<ChannelId, Arc<RawChannel>>,
    latest: Latest,
}

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        // Called after the subscription is in place, on the server's thread: only a copy and a
        // non-blocking send.
        let Some(raw) = self.channels.get(&channel.id()) else {
            return;
        };
        let last = self
            .latest
            .lock()
            .ok()
            .and_then(|m| m.get(&channel.id()).cloned());
        if let Some((t, cdr)) = last {
            raw.log_with_meta_to_sink(&cdr, PartialMetadata::with_log_time(t), client.sink_id());
        }
    }
}

/// A running Foxglove WebSocket server with one channel per recorded topic.
pub struct LiveView {
    server: Option<WebSocketServerHandle>,
    channels: BTreeMap<String, Arc<RawChannel>>,
    latest: Latest,
    addr: SocketAddr,
    /// Messages handed to the server (those with a subscriber at the time).
    sent: u64,
    /// Kept so the channels live as long as the server.
    _context: Arc<Context>,
}

impl LiveView {
    /// Starts serving `topics` (fgmpc topics, [`crate::recorder::known_topics`]) on `addr`
    /// (port 0: any free port, see [`LiveView::addr`]).
    ///
    /// # Errors
    /// An unknown topic, the address is taken or cannot be bound, or a channel cannot be
    /// created.
    pub fn start(addr: SocketAddr, topics: &[String]) -> Result<Self> {
        // A context of our own: the SDK's global one would also collect channels other code
        // in this process might create.
        let context = Context::new();
        let mut channels = BTreeMap::new();
        for topic in topics {
            let (type_name, schema_text) = schema_of(topic)?;
            let schema = Schema::new(type_name, SCHEMA_ENCODING, schema_text.into_bytes());
            let channel = ChannelBuilder::new(topic.clone())
                .message_encoding(MESSAGE_ENCODING)
                .schema(schema)
                .context(&context)
                .build_raw()
                .with_context(|| format!("Foxglove channel for {topic}"))?;
            channels.insert(topic.clone(), channel);
        }
        let latest = Latest::default();
        let latch = Latch {
            channels: channels
                .iter()
                .filter(|(t, _)| is_latched(t))
                .map(|(_, c)| (c.id(), c.clone()))
                .collect(),
            latest: latest.clone(),
        };
        let server = WebSocketServer::new()
            .name("fgmpc run")
            .bind(addr.ip().to_string(), addr.port())
            .listener(Arc::new(latch))
            .context(&context)
            .start_blocking()
            .map_err(|e| anyhow!("--foxglove {addr}: cannot serve there: {e}"))?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        Ok(Self {
            server: Some(server),
            channels,
            latest,
            addr,
            sent: 0,
            _context: context,
        })
    }

    /// Where it listens (the port resolved when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Hands one message to the server: topic, log time in ns, CDR bytes. Never blocks; a topic
    /// not served is ignored.
    pub fn log(&mut self, topic: &str, log_time_ns: i64, cdr: &[u8]) {
        if let Some(channel) = self.channels.get(topic) {
            if is_latched(topic) {
                if let Ok(mut latest) = self.latest.lock() {
                    latest.insert(channel.id(), (log_time_ns.max(0) as u64, cdr.to_vec()));
                }
            }
            if channel.has_sinks() {
                self.sent += 1;
            }
            channel.log_with_meta(
                cdr,
                PartialMetadata::with_log_time(log_time_ns.max(0) as u64),
            );
        }
    }

    /// Messages handed over while some client subscribed to their channel.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Stops the server (closes the connections; does not wait for them).
    pub fn stop(mut self) {
        if let Some(server) = self.server.take() {
            server.stop().detach_all();
        }
    }
}

/// The network namespace of process `pid` as the kernel names it (`net:[inode]`).
fn namespace_of(pid: &str) -> Option<std::path::PathBuf> {
    std::fs::read_link(format!("/proc/{pid}/ns/net")).ok()
}

/// Re-runs this `fgmpc run` in a loopback-only network namespace of its own (as
/// [`mpc_ros::netns::reexec_in_namespace`]) and forwards `addr` in this namespace to the live
/// view it serves there; returns its exit code. The address is bound before the run starts (port
/// 0 resolved: the run serves on the same port, told by [`ADDRESS_VAR`]). Each connection gets a
/// thread that enters the run's namespace (setns(2) acts on the calling thread alone), connects
/// to the address there (retrying while the server there is not up yet, at most 60 s) and copies
/// bytes both ways until either side closes.
///
/// # Errors
/// The address cannot be bound, or the run cannot be started.
pub fn reexec_forwarding(addr: SocketAddr) -> Result<i32> {
    let listener = TcpListener::bind(addr).with_context(|| format!("--foxglove {addr}"))?;
    let local = listener.local_addr()?;
    eprintln!(
        "fgmpc run: forwarding {local} into the run's own network namespace (the live view is \
         served there)"
    );
    let mut run = mpc_ros::netns::reexec_command()
        .map_err(anyhow::Error::msg)?
        .env(ADDRESS_VAR, local.to_string())
        .spawn()
        .context("starting unshare")?;
    let pid = run.id();
    std::thread::spawn(move || {
        for client in listener.incoming().map_while(Result::ok) {
            std::thread::spawn(move || {
                if let Err(e) = forward_one(client, local, pid) {
                    eprintln!("fgmpc run: Foxglove connection not forwarded: {e:#}");
                }
            });
        }
    });
    // SIGINT/SIGTERM here (`kill PID` names this process alone) go on to the run, which then
    // stops its nodes and finishes its bag as it does when signalled itself.
    let stop = mpc_ros::signals::install().map_err(anyhow::Error::msg)?;
    let mut forwarded = false;
    loop {
        if let Some(status) = run.try_wait()? {
            return Ok(status.code().unwrap_or(1));
        }
        if stop.load(Ordering::SeqCst) && !forwarded {
            // SAFETY: kill(2) on the pid of a child we started and have not reaped.
            unsafe {
                libc::kill(pid as libc::pid_t, libc::SIGINT);
            }
            forwarded = true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn forward_one(client: TcpStream, addr: SocketAddr, pid: u32) -> Result<()> {
    let pid = pid.to_string();
    let start = Instant::now();
    // The re-run process enters its namespace right after it starts (unshare(2), then exec).
    loop {
        match (namespace_of(&pid), namespace_of("self")) {
            (Some(theirs), Some(ours)) if theirs != ours => break,
            (None, _) => bail!("the run (pid {pid}) has ended"),
            _ if start.elapsed() > Duration::from_secs(60) => {
                bail!("the run (pid {pid}) did not enter its network namespace")
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    let ns = std::fs::File::open(format!("/proc/{pid}/ns/net"))
        .with_context(|| format!("opening the network namespace of pid {pid}"))?;
    // SAFETY: setns(2) on a namespace file descriptor we hold open; it changes this thread's
    // network namespace only, and this thread does nothing else afterwards.
    if unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) } != 0 {
        bail!(
            "entering the run's network namespace: {}",
            std::io::Error::last_os_error()
        );
    }
    let server = loop {
        match TcpStream::connect(addr) {
            Ok(s) => break s,
            Err(e) if start.elapsed() > Duration::from_secs(60) => {
                bail!("connecting to the live view at {addr} in the run's namespace: {e}")
            }
            Err(_) => {
                if namespace_of(&pid).is_none() {
                    bail!("the run (pid {pid}) has ended");
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    };
    let (c2, s2) = (client.try_clone()?, server.try_clone()?);
    let upstream = std::thread::spawn(move || pump(c2, s2));
    pump(server, client);
    let _ = upstream.join();
    Ok(())
}

/// Copies `from` to `to` until `from` ends, then closes `to` for writing.
fn pump(mut from: TcpStream, mut to: TcpStream) {
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if to.write_all(&buf[..n]).is_err() {
                    break;
                }
            }
        }
    }
    let _ = to.shutdown(Shutdown::Write);
    let _ = from.shutdown(Shutdown::Read);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_is_served_with_the_schema_its_bag_stores() {
        use mpc_ros::msg::{Odometry, RosMessage, WrenchStamped};
        for (topic, ty, q) in known_topics() {
            let (name, schema) = schema_of(topic).unwrap();
            let spec = match ty.as_str() {
                "nav_msgs/msg/Odometry" => crate::recorder::topic_spec::<Odometry>(topic, &q),
                "geometry_msgs/msg/WrenchStamped" => {
                    crate::recorder::topic_spec::<WrenchStamped>(topic, &q)
                }
                _ => continue,
            };
            assert_eq!(
                (name, schema),
                (spec.type_name, spec.schema_text),
                "{topic}"
            );
        }
        let (name, schema) = schema_of("/ph/mpc/stats").unwrap();
        assert_eq!(name, "mpc_msgs/msg/SolverStats");
        assert!(schema.contains("float64[] model_weights"), "{schema}");
        assert!(schema.contains("\nMSG: std_msgs/Header\n"), "{schema}");
        assert_eq!(
            Odometry::info().schema(),
            schema_of("/quadrotor/state").unwrap().1
        );
        let e = schema_of("/chatter").unwrap_err().to_string();
        assert!(e.contains("/chatter is not an fgmpc topic"), "{e}");
    }

    #[test]
    fn the_address_is_ip_port_on_loopback() {
        assert_eq!(
            parse_address("127.0.0.1:8765").unwrap(),
            "127.0.0.1:8765".parse().unwrap()
        );
        assert_eq!(parse_address("[::1]:0").unwrap().port(), 0);
        let e = parse_address("0.0.0.0:8765").unwrap_err().to_string();
        assert!(
            e.contains("--foxglove") && e.contains("not a loopback"),
            "{e}"
        );
        let e = parse_address("localhost:8765").unwrap_err().to_string();
        assert!(e.contains("--foxglove") && e.contains("IP:PORT"), "{e}");
        assert!(parse_address("127.0.0.1").is_err());
    }
}
