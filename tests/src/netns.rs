//! Running DDS tests inside a network namespace that has only loopback (SPEC 5: no DDS
//! traffic may leave loopback on these machines).
//!
//! A test calls [`run_in_loopback_ns`] with its own name: outside the namespace, that re-runs
//! the test binary, filtered to that one test, under `unshare -n` with `lo` up, and asserts it
//! passed; inside, it checks that no other interface exists and runs the body. Child processes
//! (nodes, the CycloneDDS peer) inherit the namespace. Needs root (or user namespaces).

use std::ffi::OsStr;
use std::process::Command;

/// Set in the environment of a test re-run inside the namespace.
pub const INSIDE_VAR: &str = "FGMPC_IN_LOOPBACK_NETNS";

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
