//! Keeping DDS on loopback (method §5: no DDS traffic may leave loopback on these machines).
//!
//! Tools ([`isolate`]): `fgmpc run`, `record` and `play` re-run themselves under `unshare -n`
//! in a namespace with only `lo` when they can, or accept an explicit localhost-only
//! environment, and refuse otherwise.
//!
//! Tests ([`run_in_loopback_ns`]): a test calls [`run_in_loopback_ns`] with its own name: outside the namespace, that re-runs
//! the test binary, filtered to that one test, under `unshare -n` with `lo` up, and asserts it
//! passed; inside, it checks that no other interface exists and runs the body. Child processes
//! (nodes, the CycloneDDS peer) inherit the namespace. Needs root (or user namespaces).

use std::ffi::OsStr;
use std::process::Command;

/// Set in the environment of a test re-run inside the namespace.
pub const INSIDE_VAR: &str = "FGMPC_IN_LOOPBACK_NETNS";

/// Set in the environment of a tool re-run inside the namespace (so it never re-runs twice).
const TOOL_INSIDE_VAR: &str = "FGMPC_RUN_IN_NETNS";

/// The interfaces of this process's network namespace (from `/proc/self/net/dev`, which,
/// unlike `/sys/class/net`, follows the namespace of the reading process).
pub fn interfaces() -> Vec<String> {
    std::fs::read_to_string("/proc/self/net/dev")
        .unwrap_or_default()
        .lines()
        .skip(2)
        .filter_map(|l| l.split(':').next())
        .map(|s| s.trim().to_string())
        .collect()
}

/// The transmitted-packet counter of interface `name` in this namespace.
pub fn tx_packets(name: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/net/dev").ok()?;
    text.lines().skip(2).find_map(|l| {
        let (iface, counters) = l.split_once(':')?;
        if iface.trim() != name {
            return None;
        }
        // Receive: bytes packets errs drop fifo frame compressed multicast; then transmit.
        counters.split_whitespace().nth(9)?.parse().ok()
    })
}

/// A command that runs `program` in a new network namespace, after bringing `lo` up and running
/// the shell commands `setup` (e.g. adding a dummy interface; may be empty).
pub fn loopback_ns_command(setup: &str, program: impl AsRef<OsStr>) -> Command {
    let script = if setup.is_empty() {
        "ip link set lo up && exec \"$@\"".to_string()
    } else {
        format!("ip link set lo up && {setup} && exec \"$@\"")
    };
    let mut cmd = Command::new("unshare");
    cmd.args(["--net", "sh", "-c", &script, "sh"]).arg(program);
    cmd
}

/// Runs `body` inside a fresh network namespace that has only `lo`. `test_name` is the test's
/// name as the test harness knows it (for a top-level test function, its name).
///
/// # Panics
/// If the namespace cannot be created, the inner run fails, or (inside) another interface exists.
pub fn run_in_loopback_ns(test_name: &str, body: impl FnOnce()) {
    run_in_netns_with(test_name, "", &["lo"], body)
}

/// Like [`run_in_loopback_ns`], but runs the shell commands `setup` in the namespace first and
/// expects exactly the interfaces `expected` there (e.g. `["lo", "dummy0"]`).
///
/// # Panics
/// As [`run_in_loopback_ns`].
pub fn run_in_netns_with(test_name: &str, setup: &str, expected: &[&str], body: impl FnOnce()) {
    if std::env::var_os(INSIDE_VAR).is_some() {
        let mut found = interfaces();
        found.sort();
        let mut want: Vec<String> = expected.iter().map(|s| s.to_string()).collect();
        want.sort();
        assert_eq!(
            found, want,
            "refusing to run DDS: this network namespace has other interfaces"
        );
        body();
        return;
    }
    let exe = std::env::current_exe().expect("path of the test binary");
    let output = loopback_ns_command(setup, exe)
        .args([test_name, "--exact", "--nocapture", "--test-threads=1"])
        .env(INSIDE_VAR, "1")
        .output()
        .expect("run unshare (root or user namespaces needed)");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("{stdout}");
    eprintln!("{stderr}");
    assert!(
        output.status.success(),
        "{test_name} failed inside the network namespace ({})",
        output.status
    );
    assert!(
        stdout.contains("1 passed"),
        "{test_name} did not run inside the network namespace"
    );
}

/// How a tool may start DDS participants (never off loopback).
#[derive(Debug, PartialEq)]
pub enum Isolation {
    /// Already in a namespace that has only `lo`.
    LoopbackNamespace,
    /// Re-run the tool under `unshare -n` (root, unshare available).
    Reexec,
    /// No namespace possible, but `ROS_LOCALHOST_ONLY=1` / `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`
    /// restricts DDS to 127.0.0.1.
    LocalhostOnly,
}

/// Decides how to isolate DDS traffic, or says why it cannot.
///
/// # Errors
/// Not root or no `unshare`, and no explicit localhost-only environment.
pub fn isolation(tool: &str) -> Result<Isolation, String> {
    if interfaces() == ["lo"] {
        return Ok(Isolation::LoopbackNamespace);
    }
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let unshare = std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join("unshare").is_file()));
    if root && unshare && std::env::var_os(TOOL_INSIDE_VAR).is_none() {
        return Ok(Isolation::Reexec);
    }
    let var = |k: &str| std::env::var(k).ok();
    if var("ROS_LOCALHOST_ONLY").as_deref() == Some("1")
        || var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref() == Some("LOCALHOST")
    {
        return Ok(Isolation::LocalhostOnly);
    }
    Err(format!(
        "{tool} starts DDS participants and must keep them on loopback: it needs root and \
         `unshare` for a loopback-only network namespace (root: {root}, unshare found: {unshare}), \
         or set ROS_LOCALHOST_ONLY=1 to restrict DDS to 127.0.0.1 without one"
    ))
}

/// Re-runs this process's command line in a new network namespace with only `lo` up; returns
/// its exit code.
///
/// # Errors
/// `unshare` could not be started.
pub fn reexec_in_namespace() -> Result<i32, String> {
    let status = reexec_command()?
        .status()
        .map_err(|e| format!("starting unshare: {e}"))?;
    Ok(status.code().unwrap_or(1))
}

/// The command [`reexec_in_namespace`] runs: this process's command line in a new network
/// namespace with only `lo` up, marked so that it never re-runs itself again (for a caller that
/// has to do something while it runs, as `fgmpc run --foxglove` forwards a port into it).
///
/// # Errors
/// The path of the running executable is unknown.
pub fn reexec_command() -> Result<Command, String> {
    let exe = std::env::current_exe().map_err(|e| format!("path of the executable: {e}"))?;
    let mut cmd = loopback_ns_command("", exe);
    cmd.args(std::env::args_os().skip(1))
        .env(TOOL_INSIDE_VAR, "1");
    Ok(cmd)
}

/// What a tool does first: `Some(exit code)` when it was re-run in a loopback-only namespace
/// (the caller returns that code), `None` when it may go on here (in such a namespace, or with a
/// localhost-only environment, which it says on stderr).
///
/// # Errors
/// As [`isolation`] and [`reexec_in_namespace`].
pub fn isolate(tool: &str) -> Result<Option<i32>, String> {
    match isolation(tool)? {
        Isolation::Reexec => reexec_in_namespace().map(Some),
        Isolation::LocalhostOnly => {
            eprintln!(
                "{tool}: no network namespace (not root or no unshare); DDS restricted to \
                 127.0.0.1 by the environment"
            );
            Ok(None)
        }
        Isolation::LoopbackNamespace => Ok(None),
    }
}
