//! The Fast DDS interop harness shared by tests/tests/interop_fastdds.rs and
//! tests/tests/security.rs: the C++ peer (tests/interop/fastdds/peer.cpp, its types generated
//! by fastddsgen from tests/interop/fastdds/idl/), child processes with their stdout lines, the
//! lockstep loop watched (and steered) by the peer, and the checks of what it decoded.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{mpsc, OnceLock};
use std::time::{Duration, Instant};

use crate::netns;
use crate::nodes::{node_binaries, target_profile_dir};
use mpc_core::plant::{quadrotor, QuadrotorParams};
use mpc_ros::convert;
use mpc_ros::msg::{Odometry, RosMessage, SolverStats, Time, WrenchStamped};
use mpc_ros::msgdef;
use serde_json::Value;

pub const QUAD_TS_NS: i64 = 50_000_000;

/// The messages the peer uses; their dependencies follow.
pub const PEER_TYPES: [&str; 5] = [
    "nav_msgs/Odometry",
    "geometry_msgs/WrenchStamped",
    "geometry_msgs/PoseStamped",
    "rosgraph_msgs/Clock",
    "mpc_msgs/SolverStats",
];

/// Samples that may be missing (best-effort /clock under load, the first states while the
/// peers finish matching): at most this fraction. The reliable topics lose nothing once matched.
pub const MIN_RECEIVED: f64 = 0.95;

pub fn interop_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("interop/fastdds")
}

// --- The IDL files: the ROS 2 IDL mapping of the .msg files -------------------------------

/// The `.msg` file of `pkg/Type`: ours in mpc_msgs/msg, the standard ones in
/// mpc_ros/interfaces.
pub fn msg_file(full: &str) -> PathBuf {
    let (pkg, name) = full.split_once('/').expect("pkg/Type");
    let root = crate::repo_root();
    if pkg == "mpc_msgs" {
        root.join(format!("mpc_msgs/msg/{name}.msg"))
    } else {
        root.join(format!("mpc_ros/interfaces/{pkg}/msg/{name}.msg"))
    }
}

pub fn msg_spec(full: &str) -> msgdef::MsgSpec {
    let path = msg_file(full);
    let text =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let pkg = full.split_once('/').unwrap().0;
    msgdef::parse(&text, pkg).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `PEER_TYPES` and everything they use, sorted.
pub fn idl_types() -> BTreeSet<String> {
    let mut all = BTreeSet::new();
    let mut todo: Vec<String> = PEER_TYPES.iter().map(|s| s.to_string()).collect();
    while let Some(t) = todo.pop() {
        if all.insert(t.clone()) {
            todo.extend(msg_spec(&t).dependencies());
        }
    }
    all
}

pub fn idl_path(full: &str) -> PathBuf {
    let (pkg, name) = full.split_once('/').unwrap();
    interop_dir().join(format!("idl/{pkg}/msg/{name}.idl"))
}

// --- The peer: fastddsgen + g++, once per change of its sources ------------------------------

pub const FASTDDS_HEADER: &str = "/usr/include/fastdds/dds/domain/DomainParticipant.hpp";
pub const CXXFLAGS: [&str; 3] = ["-std=c++14", "-O1", "-pthread"];
pub const LIBS: [&str; 3] = ["-lfastrtps", "-lfastcdr", "-pthread"];

pub fn missing(what: &str, package: &str, detail: &str) -> ! {
    panic!(
        "the Fast DDS interop tests need {what} ({detail}): install Debian's {package} \
         (`apt-get install -y fastddsgen libfastrtps-dev g++`; `./run-tests --setup-only` does)"
    )
}

pub fn run(cmd: &mut Command, what: &str) {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Compiles `sources` into `obj_dir` with `CXXFLAGS`, two at a time (the machine has two
/// cores); returns the object files.
pub fn compile(sources: &[PathBuf], include: &Path, obj_dir: &Path) -> Vec<PathBuf> {
    std::fs::create_dir_all(obj_dir).unwrap();
    let mut objects = vec![];
    let mut running: Vec<(Child, PathBuf)> = vec![];
    let finish = |(mut child, src): (Child, PathBuf)| {
        let status = child.wait().unwrap();
        assert!(
            status.success(),
            "g++ -c {} failed ({status})",
            src.display()
        );
    };
    for (i, src) in sources.iter().enumerate() {
        let o = obj_dir.join(format!(
            "{i}_{}.o",
            src.file_stem().unwrap().to_string_lossy()
        ));
        if running.len() == 2 {
            finish(running.remove(0));
        }
        let child = Command::new("g++")
            .args(CXXFLAGS)
            .arg("-I")
            .arg(include)
            .arg("-c")
            .arg(src)
            .arg("-o")
            .arg(&o)
            .spawn()
            .unwrap_or_else(|e| panic!("start g++: {e}"));
        running.push((child, src.clone()));
        objects.push(o);
    }
    for r in running {
        finish(r);
    }
    objects
}

/// Whether `stamp` holds `inputs` (what was built from them is still there).
pub fn up_to_date(stamp: &Path, inputs: &str) -> bool {
    std::fs::read_to_string(stamp).ok().as_deref() == Some(inputs)
}

/// The peer executable, built (outside the namespace) when its inputs changed: the types
/// (fastddsgen and g++ on the IDL files, about 2.5 min on a loaded 2-core machine) when the
/// IDL or a tool changed, the peer itself (seconds) when peer.cpp did.
pub fn peer_binary() -> &'static Path {
    static PEER: OnceLock<PathBuf> = OnceLock::new();
    PEER.get_or_init(|| {
        let dir = target_profile_dir()
            .parent()
            .expect("target directory")
            .join("fastdds_peer");
        let exe = dir.join("fastdds_peer");
        if std::env::var_os(netns::INSIDE_VAR).is_some() {
            assert!(exe.is_file(), "{} not built", exe.display());
            return exe;
        }
        // The tools first: a missing one fails here, with what to install.
        let mut tools = format!("{CXXFLAGS:?} {LIBS:?}\n");
        match Command::new("fastddsgen").arg("-version").output() {
            Ok(o) if o.status.success() => tools.push_str(&String::from_utf8_lossy(&o.stdout)),
            Ok(o) => missing(
                "a working fastddsgen",
                "fastddsgen",
                &format!("`fastddsgen -version`: {}", o.status),
            ),
            Err(e) => missing("fastddsgen", "fastddsgen", &format!("not found: {e}")),
        }
        match Command::new("g++").arg("--version").output() {
            Ok(o) if o.status.success() => tools.push_str(&String::from_utf8_lossy(&o.stdout)),
            _ => missing("a C++ compiler", "g++", "`g++ --version` does not run"),
        }
        if !Path::new(FASTDDS_HEADER).is_file() {
            missing(
                "Fast DDS",
                "libfastrtps-dev",
                &format!("no {FASTDDS_HEADER}"),
            );
        }
        let types = idl_types();
        let idl_root = interop_dir().join("idl");
        let source = interop_dir().join("peer.cpp");
        let gen = dir.join("gen");
        let type_obj = dir.join("types");
        let mut type_inputs = tools;
        for t in &types {
            type_inputs.push_str(&std::fs::read_to_string(idl_path(t)).unwrap());
        }
        let peer_inputs = format!("{type_inputs}{}", std::fs::read_to_string(&source).unwrap());
        let (type_stamp, peer_stamp) = (dir.join("types.stamp"), dir.join("peer.stamp"));
        if exe.is_file() && up_to_date(&peer_stamp, &peer_inputs) {
            return exe;
        }
        let start = Instant::now();
        let mut type_sources = vec![];
        for t in &types {
            let (pkg, name) = t.split_once('/').unwrap();
            let d = gen.join(pkg).join("msg");
            type_sources.push(d.join(format!("{name}.cxx")));
            type_sources.push(d.join(format!("{name}PubSubTypes.cxx")));
        }
        let type_objects = if up_to_date(&type_stamp, &type_inputs) {
            let objects: Vec<PathBuf> = (0..type_sources.len())
                .map(|i| {
                    let stem = type_sources[i].file_stem().unwrap().to_string_lossy();
                    type_obj.join(format!("{i}_{stem}.o"))
                })
                .collect();
            assert!(
                objects.iter().all(|o| o.is_file()),
                "objects in {}",
                type_obj.display()
            );
            objects
        } else {
            let _ = std::fs::remove_dir_all(&dir);
            // fastddsgen writes a file's types and those of its includes flat into -d; one run
            // per package puts each type's code under gen/<pkg>/msg/, where includes expect it.
            let mut by_pkg: BTreeMap<&str, Vec<String>> = BTreeMap::new();
            for t in &types {
                let (pkg, name) = t.split_once('/').unwrap();
                by_pkg
                    .entry(pkg)
                    .or_default()
                    .push(format!("{pkg}/msg/{name}.idl"));
            }
            for (pkg, files) in &by_pkg {
                let out = gen.join(pkg).join("msg");
                std::fs::create_dir_all(&out).unwrap();
                run(
                    Command::new("fastddsgen")
                        .args(["-replace", "-cs", "-typeros2", "-d"])
                        .arg(&out)
                        .arg("-I")
                        .arg(&idl_root)
                        .args(files)
                        .current_dir(&idl_root),
                    &format!("fastddsgen for {pkg}"),
                );
            }
            let objects = compile(&type_sources, &gen, &type_obj);
            std::fs::write(&type_stamp, &type_inputs).unwrap();
            objects
        };
        let mut objects = compile(&[source], &gen, &dir.join("peer"));
        objects.extend(type_objects);
        run(
            Command::new("g++")
                .args(&objects)
                .arg("-o")
                .arg(&exe)
                .args(LIBS),
            "linking the Fast DDS peer",
        );
        std::fs::write(&peer_stamp, &peer_inputs).unwrap();
        println!(
            "built {} ({} sources) in {:.1} s",
            exe.display(),
            objects.len(),
            start.elapsed().as_secs_f64()
        );
        exe
    })
}

// --- The node binaries and child processes --------------------------------------------------

/// The sim_node and mpc_node executables of this test's build profile.
/// A child process whose stdout lines are collected on a thread. Dropping it kills the
/// process if it still runs, so a failed test leaves nothing behind.
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub lines: mpsc::Receiver<String>,
    pub seen: Vec<String>,
}

impl Proc {
    pub fn spawn(name: &str, cmd: &mut Command) -> Self {
        // Domain 0 for everyone: the peer's profile lists domain 0's discovery ports.
        let mut child = cmd
            .env_remove("ROS_DOMAIN_ID")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        let stdout = child.stdout.take().expect("piped stdout");
        let lines = crate::nodes::line_reader(stdout);
        Self {
            name: name.into(),
            child,
            lines,
            seen: vec![],
        }
    }

    pub fn node(bin: &Path, params: &[String]) -> Self {
        Self::node_with(bin, params, &[])
    }

    /// As [`Proc::node`], with more environment variables (e.g. `ROS_SECURITY_*`).
    pub fn node_with(bin: &Path, params: &[String], env: &[(String, String)]) -> Self {
        let name = bin.file_name().unwrap().to_string_lossy().into_owned();
        let mut cmd = Command::new(bin);
        cmd.envs(env.iter().map(|(k, v)| (k, v)));
        cmd.arg("--ros-args")
            // The DDS library's errors (a security handshake or key exchange that failed, a
            // message that could not be encoded) are seen in the test's output: with the
            // peer's events, the only view of a discovery that does not complete. (Its
            // warnings are too many: a secured participant warns on each send to itself.)
            .args(["--log-level", "rustdds:=error"])
            .args(params.iter().flat_map(|p| ["-p", p.as_str()]))
            .env("ROS_LOCALHOST_ONLY", "1")
            .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .stdin(Stdio::null());
        Self::spawn(&name, &mut cmd)
    }

    pub fn peer(args: &[&str]) -> Self {
        Self::peer_with(&interop_dir().join("loopback.xml"), args)
    }

    /// As [`Proc::peer`], with the participant of the XML profile `profile` (profile name
    /// `fgmpc_loopback`; e.g. [`secured_profile`]'s).
    pub fn peer_with(profile: &Path, args: &[&str]) -> Self {
        let mut cmd = Command::new(peer_binary());
        cmd.arg(profile)
            .args(args)
            // No other profile file may change the participant (Fast DDS reads these).
            .env_remove("FASTRTPS_DEFAULT_PROFILES_FILE")
            .env_remove("FASTDDS_DEFAULT_PROFILES_FILE")
            .env("SKIP_DEFAULT_XML", "1")
            .current_dir(interop_dir())
            .stdin(Stdio::piped());
        Self::spawn("fastdds_peer", &mut cmd)
    }

    /// Moves the lines that arrived so far into `seen`.
    pub fn drain(&mut self) {
        while let Ok(line) = self.lines.try_recv() {
            self.seen.push(line);
        }
    }

    pub fn expect_line(&mut self, want: &str, timeout: Duration) {
        self.wait_for_line(timeout, |l| l == want)
    }

    pub fn wait_for_line(&mut self, timeout: Duration, done: impl FnMut(&str) -> bool) {
        if self.try_wait_for_line(timeout, done) {
            return;
        }
        panic!(
            "{}: the awaited line did not come within {timeout:?}; output so far: {:?}",
            self.name, self.seen
        );
    }

    /// Whether a stdout line for which `done` holds (called on every line, in order) came
    /// within `timeout`.
    pub fn try_wait_for_line(
        &mut self,
        timeout: Duration,
        mut done: impl FnMut(&str) -> bool,
    ) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Ok(line) = self.lines.recv_timeout(Duration::from_millis(50)) {
                let found = done(&line);
                self.seen.push(line);
                if found {
                    return true;
                }
            }
        }
        false
    }

    /// The exit status, or `None` after `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return Some(status);
            }
            if start.elapsed() > timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    pub fn interrupt(&self) {
        let status = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(status.success(), "kill -INT {}", self.name);
    }

    pub fn close_stdin(&mut self) {
        drop(self.child.stdin.take());
    }

    /// Every stdout line (call after the process exited: waits for end of file).
    pub fn output(mut self) -> Vec<String> {
        let mut lines = std::mem::take(&mut self.seen);
        while let Ok(line) = self.lines.recv_timeout(Duration::from_secs(5)) {
            lines.push(line);
        }
        lines
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

pub fn summary(lines: &[String], prefix: &str) -> Value {
    lines
        .iter()
        .find_map(|l| l.strip_prefix(prefix))
        .map(|json| serde_json::from_str(json.trim()).unwrap())
        .unwrap_or_else(|| panic!("no {prefix} line in {lines:?}"))
}

pub fn typed<T: RosMessage>(v: &Value) -> T {
    serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("decoding {v}: {e}"))
}

pub fn ns(t: Time) -> i64 {
    t.to_nanos()
}

/// The peer's event lines in order (participants discovered and authenticated, matches, QoS
/// conflicts): how far a discovery that did not complete got.
pub fn events(lines: &[String]) -> Vec<&str> {
    lines
        .iter()
        .filter(|l| l.starts_with("{\"event\""))
        .map(String::as_str)
        .collect()
}

// --- A closed loop watched (and steered) by Fast DDS ----------------------------------------

/// What the Fast DDS peer received, by topic (message JSON), and its events in order.
#[derive(Default)]
pub struct Watched {
    pub states: Vec<Value>,
    pub commands: Vec<Value>,
    pub stats: Vec<Value>,
    pub clocks: Vec<Value>,
    pub events: Vec<Value>,
}

pub fn watched(lines: &[String]) -> Watched {
    let mut w = Watched::default();
    for line in lines {
        let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        if v.is_string() {
            continue;
        }
        if v.get("event").is_some() {
            w.events.push(v);
            continue;
        }
        let slot = match v["topic"].as_str().unwrap() {
            "rt/quadrotor/state" => &mut w.states,
            "rt/quadrotor/cmd" => &mut w.commands,
            "rt/quadrotor/mpc/stats" => &mut w.stats,
            "rt/clock" => &mut w.clocks,
            other => panic!("unexpected topic {other}"),
        };
        slot.push(v["msg"].clone());
    }
    w
}

pub struct LoopRun {
    pub watched: Watched,
    pub sim: Value,
    pub mpc: Value,
    pub wall: Duration,
}

/// The two binaries in lockstep for `duration` simulated seconds with the peer (started first,
/// with `peer_extra` after its timeout) watching; the simulator waits for two state
/// subscribers, mpc_node and the peer, so the peer's reliable state reader must match. With a
/// reference to publish, the simulator starts once the peer's writer has matched mpc_node's
/// reader (discovery takes its time; the loop, in lockstep, does not wait for it).
pub fn run_loop(duration: f64, peer_extra: &[&str]) -> LoopRun {
    run_loop_with(&LoopSetup::open(), duration, peer_extra)
}

/// How [`run_loop_with`] starts the peer and the nodes.
pub struct LoopSetup {
    /// The peer's XML profile.
    pub profile: PathBuf,
    /// Extra environment of mpc_node and of sim_node.
    pub mpc_env: Vec<(String, String)>,
    /// Extra environment of sim_node.
    pub sim_env: Vec<(String, String)>,
    /// DDS topics whose peer readers must have matched mpc_node's writers before sim_node
    /// starts (secured runs: see [`SECURED_AWAIT`]).
    pub await_readers: &'static [&'static str],
    /// State subscribers sim_node waits for (mpc_node, the peer, and any other reader).
    pub state_subscribers: usize,
}

/// The peer readers a secured loop waits for: mpc_node's writers.
pub const SECURED_AWAIT: &[&str] = &["rt/quadrotor/cmd", "rt/quadrotor/mpc/stats"];

impl LoopSetup {
    /// No security: loopback.xml, the nodes' default environment.
    pub fn open() -> Self {
        Self {
            profile: interop_dir().join("loopback.xml"),
            mpc_env: vec![],
            sim_env: vec![],
            await_readers: &[],
            state_subscribers: 2,
        }
    }
}

/// Discovery that did not complete: what was awaited, the peer's event lines, and whether the
/// peer had authenticated a participant (the stall of docs/security.md, "Known issue").
struct Stall {
    what: String,
    events: Vec<String>,
    authorized: bool,
}

/// Starts the peer (with `peer_extra` after its timeout) and mpc_node, and waits for the matches
/// the loop needs: the peer's reference writer with mpc_node's reader when it writes one, and the
/// peer's readers of `setup.await_readers`.
fn discover(setup: &LoopSetup, peer_extra: &[&str]) -> Result<(Proc, Proc), Stall> {
    let mut peer_args = vec!["120"];
    peer_args.extend_from_slice(peer_extra);
    let mut peer = Proc::peer_with(&setup.profile, &peer_args);
    peer.expect_line("\"ready\"", Duration::from_secs(20));
    let mpc = Proc::node_with(
        &node_binaries().mpc,
        &[
            "plant:=quadrotor".into(),
            "use_sim_time:=true".into(),
            "report_solve_time:=false".into(),
        ],
        &setup.mpc_env,
    );
    let mpc_started = Instant::now();
    let stall = |peer: &Proc, what: String| {
        let events: Vec<String> = events(&peer.seen).into_iter().map(String::from).collect();
        let authorized = events
            .iter()
            .any(|e| e.contains("\"status\":\"authorized\""));
        Stall {
            what,
            events,
            authorized,
        }
    };
    if !peer_extra.is_empty() {
        let matched = peer.try_wait_for_line(Duration::from_secs(30), |line| {
            line.contains("\"event\":\"matched\"") && line.contains("\"entity\":\"writer\"")
        });
        if !matched {
            return Err(stall(
                &peer,
                format!(
                    "the peer's reference writer ({}) matched no reader of mpc_node within 30 s",
                    peer_extra[5]
                ),
            ));
        }
        println!(
            "the peer's reference writer matched mpc_node's reader {:.2} s after mpc_node started",
            mpc_started.elapsed().as_secs_f64()
        );
    }
    // Secured discovery (handshakes, key exchange) can take longer than the lockstep loop: a
    // reader of mpc_node's reliable volatile writers matched late misses their first samples.
    let mut pending: Vec<&str> = setup.await_readers.to_vec();
    let seen_match = |line: &str, pending: &mut Vec<&str>| {
        if line.contains("\"event\":\"matched\"") && line.contains("\"entity\":\"reader\"") {
            pending.retain(|t| !line.contains(&format!("\"topic\":\"{t}\"")));
        }
    };
    // Lines read while waiting for the writer's match count too.
    for line in peer.seen.clone() {
        seen_match(&line, &mut pending);
    }
    if !pending.is_empty() {
        let all = peer.try_wait_for_line(Duration::from_secs(60), |line| {
            seen_match(line, &mut pending);
            pending.is_empty()
        });
        if !all {
            return Err(stall(
                &peer,
                format!("the peer's readers of {pending:?} matched no writer within 60 s"),
            ));
        }
        println!(
            "the peer's readers of {:?} matched mpc_node's writers {:.2} s after mpc_node started",
            setup.await_readers,
            mpc_started.elapsed().as_secs_f64()
        );
    }
    Ok((peer, mpc))
}

/// [`run_loop`] with the peer's profile and the nodes' environment of `setup`.
pub fn run_loop_with(setup: &LoopSetup, duration: f64, peer_extra: &[&str]) -> LoopRun {
    let bins = node_binaries();
    let start = Instant::now();
    let (mut peer, mut mpc) = match discover(setup, peer_extra) {
        Ok(pair) => pair,
        Err(stall) if stall.authorized => {
            // The known stall of secured discovery (docs/security.md, "Known issue"): Fast DDS
            // authorized mpc_node's participant, yet no endpoint matched. Fresh processes, once.
            println!(
                "secured discovery stalled after authentication ({}); the peer's events: {:#?}; \
                 starting the peer and mpc_node again, once",
                stall.what, stall.events
            );
            discover(setup, peer_extra).unwrap_or_else(|again| {
                panic!(
                    "{} (the second attempt too; authorized: {}); the peer's events \
                     (participants, matches, QoS conflicts): {:#?}",
                    again.what, again.authorized, again.events
                )
            })
        }
        Err(stall) => panic!(
            "{}; the peer's events (participants, matches, QoS conflicts): {:#?}",
            stall.what, stall.events
        ),
    };
    let sim_args = [
        "plant:=quadrotor".into(),
        format!("duration:={duration}"),
        format!("wait_for_subscribers:={}", setup.state_subscribers),
        // A state the controller did not get is sent again after this long (it answers a
        // repeated stamp). At 10 s, a CI run of the secured read-only-peer test, whose
        // best-effort state readers lost samples under load, outran the 90 s below.
        "lockstep_timeout:=2.0".into(),
    ];
    let mut restarted = false;
    let (sim_status, sim) = loop {
        let mut sim = Proc::node_with(&bins.sim, &sim_args, &setup.sim_env);
        if let Some(status) = sim.wait(Duration::from_secs(90)) {
            break (status, sim);
        }
        peer.drain();
        let seen = events(&peer.seen);
        // The second known stall of secured RustDDS (docs/security.md, "Known issue"): the
        // peer authorized our participants and matched mpc_node, then dropped sim_node's
        // participant, which stopped (its security plugins' mutex polled for the rest of the
        // run). Fresh processes, once; any other failure, or a second stall, fails the test.
        let secured_drop = seen.iter().any(|e| e.contains("\"status\":\"authorized\""))
            && seen.iter().any(|e| e.contains("\"status\":\"dropped\""));
        if secured_drop && !restarted {
            println!(
                "sim_node did not finish within 90 s and the peer dropped a secured participant; \
                 the peer's events: {seen:#?}; starting the peer, mpc_node and sim_node again, once"
            );
            restarted = true;
            drop(sim);
            drop(mpc);
            drop(peer);
            (peer, mpc) = discover(setup, peer_extra).unwrap_or_else(|again| {
                panic!(
                    "{} (after the restart; authorized: {}); the peer's events: {:#?}",
                    again.what, again.authorized, again.events
                )
            });
            continue;
        }
        panic!(
            "sim_node did not finish within 90 s (it waits for two state subscribers: mpc_node \
             and the Fast DDS peer's reliable reader){}; the peer's events (participants, \
             matches, QoS conflicts): {seen:#?}",
            if restarted { ", after the restart" } else { "" }
        );
    };
    assert!(sim_status.success(), "sim_node failed: {sim_status}");
    let sim = summary(&sim.output(), "SIM_SUMMARY ");
    // The last command and stats may still be on their way (reliable: they come).
    let last =
        serde_json::to_value(Time::from_secs_f64(sim["final_time_s"].as_f64().unwrap())).unwrap();
    let mut pending = vec!["rt/quadrotor/cmd", "rt/quadrotor/mpc/stats"];
    peer.wait_for_line(Duration::from_secs(30), |line| {
        if let Ok(v) = serde_json::from_str::<Value>(line) {
            if v["msg"]["header"]["stamp"] == last {
                pending.retain(|t| v["topic"].as_str() != Some(*t));
            }
        }
        pending.is_empty()
    });
    mpc.interrupt();
    let mpc_status = mpc.wait(Duration::from_secs(10));
    assert!(
        mpc_status.is_some_and(|s| s.success()),
        "mpc_node failed: {mpc_status:?}"
    );
    peer.close_stdin();
    let peer_status = peer.wait(Duration::from_secs(10));
    assert!(
        peer_status.is_some_and(|s| s.success()),
        "the Fast DDS peer failed: {peer_status:?}"
    );
    let mpc = summary(&mpc.output(), "MPC_SUMMARY ");
    LoopRun {
        watched: watched(&peer.output()),
        sim,
        mpc,
        wall: start.elapsed(),
    }
}

/// Stamps in order of receipt increase, except that the simulator repeats step 0 until the
/// controller answers; all lie on the sample grid `0, ts, …, last·ts`.
pub fn check_stamps(what: &str, stamps: &[i64], last: i64) -> BTreeSet<i64> {
    for w in stamps.windows(2) {
        assert!(
            w[1] > w[0] || (w[1] == w[0] && w[0] == 0),
            "{what}: stamp {} after {}",
            w[1],
            w[0]
        );
    }
    for s in stamps {
        assert!(
            s % QUAD_TS_NS == 0 && (0..=last).contains(&(s / QUAD_TS_NS)),
            "{what}: stamp {s} ns off the grid"
        );
    }
    stamps.iter().copied().collect()
}

pub fn assert_received(what: &str, got: usize, of: usize) {
    assert!(
        got as f64 >= MIN_RECEIVED * of as f64,
        "{what}: only {got} of {of} received"
    );
}

/// Everything the peer decoded is what the .msg files promise; returns the states by stamp.
pub fn check_decoded(run: &LoopRun, steps: i64) -> BTreeMap<i64, [f64; 12]> {
    let w = &run.watched;
    assert_eq!(run.sim["steps"], steps);
    assert_eq!(run.sim["missed_deadlines"], 0);
    let by_status = run.mpc["commands_by_status"].as_object().unwrap();
    // Solved steps only: no INVALID_REFERENCE (the peer's reference was accepted), no holds.
    assert!(
        by_status.keys().all(|s| s == "0" || s == "1"),
        "{by_status:?}"
    );
    let mut stamps = vec![];
    let mut states = BTreeMap::new();
    for v in &w.states {
        let m: Odometry = typed(v);
        assert_eq!(
            (m.header.frame_id.as_str(), m.child_frame_id.as_str()),
            ("world", "base_link")
        );
        let q = m.pose.pose.orientation;
        let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
        assert!((norm - 1.0).abs() <= 1e-12, "|q| = {norm}");
        let x = convert::state_from_odometry(&m).unwrap();
        assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
        stamps.push(ns(m.header.stamp));
        states.insert(ns(m.header.stamp), x);
    }
    let state_set = check_stamps("state", &stamps, steps - 1);
    assert_received("states", state_set.len(), steps as usize);
    if let Some(first) = states.get(&0) {
        // Angles cross DDS as a quaternion: back within a few ulps.
        let x0 = mpc_core::design::quadrotor::paper_scenario(&QuadrotorParams::default()).x0;
        let dx = first.iter().zip(&x0).map(|(a, b)| (a - b).abs());
        assert!(dx.fold(0.0, f64::max) <= 1e-12, "x(0) = {first:?}");
    }

    let p = QuadrotorParams::default();
    let (lo, hi) = (p.input_lower(), p.input_upper());
    let mut command_stamps = vec![];
    for v in &w.commands {
        let m: WrenchStamped = typed(v);
        assert_eq!(m.header.frame_id, "base_link");
        let u = convert::input_from_wrench(&m);
        for i in 0..quadrotor::NU {
            assert!(
                u[i].is_finite() && u[i] >= lo[i] && u[i] <= hi[i],
                "u = {u:?}"
            );
        }
        assert_eq!((m.wrench.force.x, m.wrench.force.y), (0.0, 0.0));
        command_stamps.push(ns(m.header.stamp));
    }
    let command_set = check_stamps("cmd", &command_stamps, steps - 1);
    // Reliable and matched before the first state: every step's command.
    assert_eq!(command_set.len(), steps as usize, "commands");
    let paired = command_set.intersection(&state_set).count();
    assert_received(
        "commands stamped like a received state",
        paired,
        steps as usize,
    );

    let mut reported = vec![];
    for v in &w.stats {
        let stamp = ns(typed(&v["header"]["stamp"]));
        let status = v["status"].as_u64().unwrap() as u8;
        assert!(status <= SolverStats::STATUS_MAX_ITERATIONS, "{v}");
        assert!(v["iterations"].as_u64().unwrap() > 0, "{v}");
        assert_eq!(v["solve_time_us"].as_f64(), Some(0.0), "{v}");
        assert!(
            v["cost"]
                .as_f64()
                .is_some_and(|c| c.is_finite() && c >= 0.0),
            "{v}"
        );
        let bound = &v["suboptimality_bound"];
        assert!(
            bound.as_f64().is_some_and(|b| b >= 0.0) || bound == "inf",
            "{v}"
        );
        let weights: Vec<f64> = v["model_weights"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_f64().unwrap())
            .collect();
        assert_eq!(weights, [1.0], "{v}");
        reported.push(stamp);
    }
    let reported = check_stamps("stats", &reported, steps - 1);
    assert_eq!(reported, command_set, "one SolverStats per command");

    let clocks: Vec<i64> = w.clocks.iter().map(|v| ns(typed(&v["clock"]))).collect();
    let clock_set = check_stamps("clock", &clocks, steps - 1);
    assert_received("clock ticks", clock_set.len(), steps as usize);
    println!(
        "Fast DDS decoded {} states, {} commands, {} stats, {} clock ticks ({} distinct state \
         stamps of {steps}); wall {:.1} s",
        w.states.len(),
        w.commands.len(),
        w.stats.len(),
        w.clocks.len(),
        state_set.len(),
        run.wall.as_secs_f64()
    );
    states
}

/// Builds what the run needs here (the namespace has no business compiling), then runs `body`
/// in a fresh loopback-only network namespace.
pub fn in_loopback_ns(test_name: &str, body: impl FnOnce()) {
    peer_binary();
    node_binaries();
    netns::run_in_loopback_ns(test_name, body);
}

pub const TARGET: [f64; 3] = [0.3, -0.2, 1.3];

pub fn position_error(x: &[f64; 12]) -> f64 {
    let e = [
        x[quadrotor::X] - TARGET[0],
        x[quadrotor::Y] - TARGET[1],
        x[quadrotor::Z] - TARGET[2],
    ];
    e.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The reference the peer wrote: its index among the events, and the event.
pub fn reference_event(w: &Watched) -> (usize, &Value) {
    w.events
        .iter()
        .enumerate()
        .find(|(_, e)| e["event"] == "reference")
        .unwrap_or_else(|| {
            panic!(
                "the peer never wrote its reference (no reader matched its writer); events: {:?}",
                w.events
            )
        })
}

pub fn first_writer_match(w: &Watched) -> Option<usize> {
    w.events.iter().position(|e| {
        e["event"] == "matched" && e["entity"] == "writer" && e["count"].as_u64() > Some(0)
    })
}

/// The vehicle ends at the target and at rest; returns the error at `from` and the settling
/// time (from then on within 1 cm).
pub fn check_steered(states: &BTreeMap<i64, [f64; 12]>, from: i64) -> (f64, f64) {
    let at_reference = states
        .range(..=from)
        .next_back()
        .or_else(|| states.iter().next())
        .map(|(_, x)| position_error(x))
        .unwrap();
    let settled = states
        .iter()
        .rev()
        .take_while(|(_, x)| position_error(x) <= 0.01)
        .last()
        .map(|(t, _)| *t as f64 * 1e-9)
        .unwrap_or(f64::INFINITY);
    let (_, last) = states.last_key_value().unwrap();
    let rest = [
        quadrotor::X_RATE,
        quadrotor::Y_RATE,
        quadrotor::Z_RATE,
        quadrotor::THETA,
        quadrotor::PHI,
        quadrotor::PSI,
    ]
    .iter()
    .map(|&i| last[i].abs())
    .fold(0.0, f64::max);
    println!(
        "position error to {TARGET:?}: {at_reference:.3} m when the reference was written, \
         {:.2e} m at the end, within 1 cm from {settled:.2} s on; |rates, angles| at the end \
         {rest:.2e}",
        position_error(last)
    );
    assert!(at_reference > 0.2, "the vehicle was already there");
    assert!(
        position_error(last) <= 1e-3 && rest <= 1e-3,
        "the vehicle did not settle on the reference: error {}, |rates, angles| {rest}",
        position_error(last)
    );
    (at_reference, settled)
}

// --- DDS Security: the peer's participant secured with an SROS2 enclave -------------------------

/// The DDS Security properties of Fast DDS's builtin plugins (PKI-DH, Access-Permissions,
/// AES-GCM-GMAC) for the enclave in `enclave_dir` (SROS2's file names), as XML `<property>`s.
pub fn security_properties(enclave_dir: &Path) -> String {
    let file = |f: &str| format!("file://{}", enclave_dir.join(f).display());
    let props = [
        ("dds.sec.auth.plugin", "builtin.PKI-DH".to_string()),
        (
            "dds.sec.auth.builtin.PKI-DH.identity_ca",
            file("identity_ca.cert.pem"),
        ),
        (
            "dds.sec.auth.builtin.PKI-DH.identity_certificate",
            file("cert.pem"),
        ),
        ("dds.sec.auth.builtin.PKI-DH.private_key", file("key.pem")),
        (
            "dds.sec.access.plugin",
            "builtin.Access-Permissions".to_string(),
        ),
        (
            "dds.sec.access.builtin.Access-Permissions.permissions_ca",
            file("permissions_ca.cert.pem"),
        ),
        (
            "dds.sec.access.builtin.Access-Permissions.governance",
            file("governance.p7s"),
        ),
        (
            "dds.sec.access.builtin.Access-Permissions.permissions",
            file("permissions.p7s"),
        ),
        ("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC".to_string()),
    ];
    props
        .iter()
        .map(|(k, v)| format!("<property><name>{k}</name><value>{v}</value></property>"))
        .collect()
}

/// loopback.xml's participant as participant `participant_id` (10 is loopback.xml's; two peers
/// need two), secured with the enclave in `enclave_dir` when given; written to `out`.
pub fn peer_profile(out: &Path, participant_id: u32, enclave_dir: Option<&Path>) -> PathBuf {
    let base = std::fs::read_to_string(interop_dir().join("loopback.xml")).unwrap();
    let mut xml = base.replacen(
        "<participantID>10</participantID>",
        &format!("<participantID>{participant_id}</participantID>"),
        1,
    );
    assert_eq!(
        participant_id == 10,
        xml == base,
        "loopback.xml's participantID"
    );
    if let Some(dir) = enclave_dir {
        let policy = format!(
            "<propertiesPolicy><properties>{}</properties></propertiesPolicy></rtps>",
            security_properties(dir)
        );
        assert_eq!(xml.matches("</rtps>").count(), 1, "loopback.xml's <rtps>");
        xml = xml.replacen("</rtps>", &policy, 1);
    }
    std::fs::write(out, xml).unwrap();
    out.to_path_buf()
}
