//! DDS Security against an independent implementation: our real nodes (RustDDS's builtin
//! PKI-DH, Access-Permissions and AES-GCM-GMAC plugins) with keystores made by
//! `fgmpc security`'s functions, and eProsima Fast DDS 2.9 (Debian's `libfastrtps-dev`, built
//! with DDS Security) as the peer, secured through its XML profile's `dds.sec.*` properties.
//!
//! (a) A Fast DDS peer with an identity and permissions of the keystore decodes the loop and
//!     steers it with a reference. (b) A peer without an identity, (c) one whose identity and
//!     permissions come from another CA, and (d) one whose permissions let it read the state but
//!     not publish `/quadrotor/reference` cannot steer it: a secured Fast DDS observer with full
//!     rights watches the vehicle stay on its scenario (hover at (0, 0, 1)). (e) A capture of `lo`
//!     during `fgmpc run --keystore` holds none of the recorded payloads (and the same capture of
//!     an open run holds them: the check can fail). (f) Secured nodes refuse a missing or broken
//!     keystore with an error that names the enclave and the file or the reason.
//!
//! Everything that starts a participant runs in its own loopback-only network namespace.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use fgmpc::security as keystore;
use fgmpc_tests::fastdds::*;
use fgmpc_tests::netns;
use fgmpc_tests::nodes::node_binaries;
use mpc_core::plant::quadrotor;
use mpc_ros::msg::Time;
use mpc_ros::security::SecurityEnv;
use serde_json::Value;

/// A fresh directory for one test's keystores and files.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fgmpc_security_{test}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A keystore at `root` with the enclaves `names` (default, allow-everything permissions).
fn keystore_with(root: &Path, names: &[&str]) -> PathBuf {
    keystore::create_keystore(root).unwrap();
    for n in names {
        keystore::create_enclave(root, n).unwrap();
    }
    root.to_path_buf()
}

fn env_pairs(e: &SecurityEnv) -> Vec<(String, String)> {
    e.vars()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}

/// The secured loop: sim_node and mpc_node with their enclaves of `root`, the peer of
/// `profile`.
fn secured_setup(root: &Path, profile: PathBuf) -> LoopSetup {
    LoopSetup {
        profile,
        mpc_env: env_pairs(&SecurityEnv::enforce(root, "/fgmpc/mpc_node")),
        sim_env: env_pairs(&SecurityEnv::enforce(root, "/fgmpc/sim_node")),
        await_readers: SECURED_AWAIT,
        state_subscribers: 2,
    }
}

/// What the build of the peer and the nodes needs, outside the namespace; then `body` inside.
/// One test at a time: each secured loop is paced against the wall clock with a Fast DDS peer,
/// and several at once on a loaded 2-core machine missed their discovery waits.
fn in_loopback_ns(test_name: &str, body: impl FnOnce()) {
    peer_binary();
    node_binaries();
    let _turn = one_loop_at_a_time();
    netns::run_in_loopback_ns(test_name, body);
}

fn one_loop_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOOP: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOOP.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

const NODES: [&str; 2] = ["/fgmpc/sim_node", "/fgmpc/mpc_node"];

#[test]
fn a_fastdds_peer_with_identity_and_permissions_decodes_and_steers_the_secured_loop() {
    in_loopback_ns(
        "a_fastdds_peer_with_identity_and_permissions_decodes_and_steers_the_secured_loop",
        || {
            let dir = scratch("valid");
            let root = keystore_with(&dir.join("keystore"), &[NODES[0], NODES[1], "/fgmpc/peer"]);
            let enclave = keystore::enclave_dir(&root, "/fgmpc/peer");
            let profile = peer_profile(&dir.join("peer.xml"), 10, Some(&enclave));
            let setup = secured_setup(&root, profile);
            // As interop_fastdds's volatile case, secured: the peer writes hover at TARGET
            // once it has the state of t = 1 s and its writer matched the controller's reader.
            let run = run_loop_with(
                &setup,
                10.0,
                &["0.3", "-0.2", "1.3", "0.0", "1.0", "volatile"],
            );
            let w = &run.watched;
            let states = check_decoded(&run, 201);
            let (i, event) = reference_event(w);
            assert!(
                first_writer_match(w).is_some_and(|m| m < i),
                "{:?}",
                w.events
            );
            let after = event["after"].as_f64().unwrap();
            check_steered(&states, Time::from_secs_f64(after).to_nanos());
            std::fs::remove_dir_all(&dir).unwrap();
        },
    );
}

/// The attacker's reference target: far from the scenario's hover.
const INTRUDER_TARGET: [&str; 6] = ["1.0", "2.0", "3.0", "0.0", "1.0", "volatile"];

/// The loop secured with `root`, watched by a secured Fast DDS observer (participant 10, full
/// rights), while a second Fast DDS peer of profile `intruder` (participant 11) tries to write
/// hover at (1, 2, 3) from t = 1 s. The vehicle must stay on its scenario: settled at hover
/// (0, 0, 1). Returns the intruder's output lines (JSON).
/// `reads`: the intruder may read the state (sim_node then waits for it too, so that it does not
/// start before the observer's reader matched).
fn intruder_cannot_steer(dir: &Path, root: &Path, intruder: &Path, reads: bool) -> Vec<Value> {
    let observer_enclave = keystore::enclave_dir(root, "/fgmpc/observer");
    let observer = peer_profile(&dir.join("observer.xml"), 10, Some(&observer_enclave));
    let mut intruder = Proc::peer_with(intruder, &{
        let mut a = vec!["120"];
        a.extend(INTRUDER_TARGET);
        a
    });
    intruder.wait_for_line(Duration::from_secs(20), |l| {
        l == "\"ready\"" || l.contains("cannot")
    });
    let mut setup = secured_setup(root, observer);
    setup.state_subscribers += usize::from(reads);
    let run = run_loop_with(&setup, 10.0, &[]);
    let states = check_decoded(&run, 201);
    intruder.close_stdin();
    let status = intruder.wait(Duration::from_secs(10));
    // Fast DDS prints its own log lines (e.g. its security manager's errors) on stdout too.
    let (json, log): (Vec<String>, Vec<String>) = intruder
        .output()
        .into_iter()
        .partition(|l| l.starts_with('{') || l.starts_with('"'));
    for l in &log {
        println!("intruder's Fast DDS log: {l}");
    }
    let lines: Vec<Value> = json
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect();
    assert!(
        status.is_some_and(|s| s.success()),
        "the intruder peer failed ({status:?}): {lines:?}"
    );
    let wrote: Vec<&Value> = lines.iter().filter(|v| v["event"] == "reference").collect();
    let matched_writer: Vec<&Value> = lines
        .iter()
        .filter(|v| v["event"] == "matched" && v["entity"] == "writer")
        .collect();
    let (_, last) = states.last_key_value().unwrap();
    let hover = [0.0, 0.0, 1.0];
    let error = [quadrotor::X, quadrotor::Y, quadrotor::Z]
        .iter()
        .zip(hover)
        .map(|(&i, h)| (last[i] - h).powi(2))
        .sum::<f64>()
        .sqrt();
    println!(
        "intruder: {} lines, {} state samples, writer matches {matched_writer:?}, references \
         written {}; vehicle at the end {:.3e} m from the scenario's hover",
        lines.len(),
        lines
            .iter()
            .filter(|v| v["topic"] == "rt/quadrotor/state")
            .count(),
        wrote.len(),
        error
    );
    assert!(
        matched_writer.is_empty() && wrote.is_empty(),
        "the intruder's reference writer matched a reader: {matched_writer:?} {wrote:?}"
    );
    assert!(
        error <= 1e-3,
        "the vehicle left its scenario: {error} m from hover at the end"
    );
    lines
}

fn states_received(lines: &[Value]) -> usize {
    lines
        .iter()
        .filter(|v| v["topic"] == "rt/quadrotor/state")
        .count()
}

#[test]
fn a_fastdds_peer_without_identity_cannot_steer_the_secured_loop() {
    in_loopback_ns(
        "a_fastdds_peer_without_identity_cannot_steer_the_secured_loop",
        || {
            let dir = scratch("no_identity");
            let root = keystore_with(
                &dir.join("keystore"),
                &[NODES[0], NODES[1], "/fgmpc/observer"],
            );
            let intruder = peer_profile(&dir.join("intruder.xml"), 11, None);
            let lines = intruder_cannot_steer(&dir, &root, &intruder, false);
            assert_eq!(states_received(&lines), 0, "an open peer read the state");
            std::fs::remove_dir_all(&dir).unwrap();
        },
    );
}

#[test]
fn a_fastdds_peer_of_another_ca_cannot_steer_the_secured_loop() {
    in_loopback_ns(
        "a_fastdds_peer_of_another_ca_cannot_steer_the_secured_loop",
        || {
            let dir = scratch("other_ca");
            let root = keystore_with(
                &dir.join("keystore"),
                &[NODES[0], NODES[1], "/fgmpc/observer"],
            );
            // Same enclave name, same layout, its own CA: identity, governance and
            // permissions all valid for that CA, none for ours.
            let other = keystore_with(&dir.join("other"), &["/fgmpc/intruder"]);
            let enclave = keystore::enclave_dir(&other, "/fgmpc/intruder");
            let intruder = peer_profile(&dir.join("intruder.xml"), 11, Some(&enclave));
            let lines = intruder_cannot_steer(&dir, &root, &intruder, false);
            assert_eq!(
                states_received(&lines),
                0,
                "a foreign CA's peer read the state"
            );
            std::fs::remove_dir_all(&dir).unwrap();
        },
    );
}

/// A policy that lets `/fgmpc/intruder` read everything of /quadrotor and publish nothing but
/// what rmw needs for the graph.
const READ_ONLY_POLICY: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<policy version="0.2.0">
  <enclaves>
    <enclave path="/fgmpc/intruder">
      <profiles>
        <profile ns="/quadrotor" node="intruder">
          <topics subscribe="ALLOW">
            <topic>state</topic>
            <topic>cmd</topic>
            <topic>mpc/stats</topic>
            <topic>/clock</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
"#;

#[test]
fn a_fastdds_peer_without_publish_rights_cannot_steer_the_secured_loop() {
    in_loopback_ns(
        "a_fastdds_peer_without_publish_rights_cannot_steer_the_secured_loop",
        || {
            let dir = scratch("read_only");
            let root = keystore_with(
                &dir.join("keystore"),
                &[NODES[0], NODES[1], "/fgmpc/observer", "/fgmpc/intruder"],
            );
            let policy = dir.join("read_only.xml");
            std::fs::write(&policy, READ_ONLY_POLICY).unwrap();
            keystore::create_permission(&root, "/fgmpc/intruder", &policy).unwrap();
            let enclave = keystore::enclave_dir(&root, "/fgmpc/intruder");
            let permissions = std::fs::read_to_string(enclave.join("permissions.xml")).unwrap();
            assert!(
                permissions.contains("<topic>rt/quadrotor/state</topic>")
                    && !permissions.contains("reference")
                    && !permissions.contains("rt/*"),
                "{permissions}"
            );
            // A compliant Fast DDS refuses to create the writer its permissions lack:
            let honest = peer_profile(&dir.join("honest.xml"), 11, Some(&enclave));
            let mut peer = Proc::peer_with(&honest, &{
                let mut a = vec!["20"];
                a.extend(INTRUDER_TARGET);
                a
            });
            let status = peer.wait(Duration::from_secs(20));
            let said = peer.output().join("\n");
            assert!(
                status.is_some_and(|s| !s.success())
                    && said.contains("rt/quadrotor/reference topic not found in allow rule"),
                "the read-only Fast DDS peer created its reference writer ({status:?}): {said}"
            );
            // the intruder emulates one that ignores its own access control: its copy of the
            // governance (signed by our CA, as a stolen or edited one would be) does not
            // control writes on the reference topic, so it creates the writer and offers it.
            // Our nodes check the intruder's permissions themselves.
            let governance = std::fs::read_to_string(dir.join("keystore/enclaves/governance.xml"))
                .unwrap()
                .replacen(
                    "<topic_rule>",
                    "<topic_rule>\n          <topic_expression>rt/quadrotor/reference</topic_expression>\n          <enable_discovery_protection>true</enable_discovery_protection>\n          <enable_liveliness_protection>true</enable_liveliness_protection>\n          <enable_read_access_control>true</enable_read_access_control>\n          <enable_write_access_control>false</enable_write_access_control>\n          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>\n          <data_protection_kind>ENCRYPT</data_protection_kind>\n        </topic_rule>\n        <topic_rule>",
                    1,
                );
            let own = dir.join("intruder_enclave");
            std::fs::create_dir_all(&own).unwrap();
            for f in mpc_ros::security::ENCLAVE_FILES {
                std::fs::copy(enclave.join(f), own.join(f)).unwrap();
            }
            std::fs::write(own.join("governance.xml"), governance).unwrap();
            let signed = Command::new("openssl")
                .args(["smime", "-sign", "-text", "-md", "sha256", "-in"])
                .arg(own.join("governance.xml"))
                .arg("-out")
                .arg(own.join("governance.p7s"))
                .arg("-signer")
                .arg(root.join("public/permissions_ca.cert.pem"))
                .arg("-inkey")
                .arg(root.join("private/permissions_ca.key.pem"))
                .status()
                .expect("run openssl");
            assert!(signed.success());
            let intruder = peer_profile(&dir.join("intruder.xml"), 11, Some(&own));
            let lines = intruder_cannot_steer(&dir, &root, &intruder, true);
            // Authenticated and allowed to read: the denial is the publish right alone.
            assert!(
                states_received(&lines) > 0,
                "the read-only peer got no state: {:?}",
                &lines[..lines.len().min(20)]
            );
            std::fs::remove_dir_all(&dir).unwrap();
        },
    );
}

// --- The capture -------------------------------------------------------------------------------

/// `fgmpc run quadrotor --duration 3 --record BAG [--keystore K]` in this process, `tcpdump -i
/// lo` capturing meanwhile; returns (bag payloads, capture bytes).
fn captured_run(dir: &Path, keystore_dir: Option<&Path>) -> (Vec<Vec<u8>>, Vec<u8>) {
    let pcap = dir.join("lo.pcap");
    let mut tcpdump = Command::new("tcpdump")
        // Each packet handed over and written as it comes (--immediate-mode, -U): buffered in
        // blocks, the packets still waiting when the run ended were lost at the SIGINT below,
        // and on a loaded CI machine the open run's control check saw 121-155 of 184 payloads.
        .args([
            "-i",
            "lo",
            "--immediate-mode",
            "-U",
            "-s",
            "0",
            "-B",
            "32768",
            "-w",
        ])
        .arg(&pcap)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tcpdump missing (apt-get install tcpdump; ./run-tests --setup-only does)");
    // tcpdump says "listening on lo" once it captures.
    let mut err = std::io::BufReader::new(tcpdump.stderr.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut err, &mut line).unwrap();
    assert!(line.contains("listening on lo"), "tcpdump: {line}");
    if let Some(k) = keystore_dir {
        keystore::secure_run(k).unwrap();
    }
    let bag = dir.join(if keystore_dir.is_some() {
        "secured.mcap"
    } else {
        "open.mcap"
    });
    let options = fgmpc::run::RunOptions {
        plant: mpc_ros::convert::PlantKind::parse("quadrotor").unwrap(),
        duration: Some(3.0),
        record: Some(bag.clone()),
        mode: fgmpc::run::TimeMode::Lockstep,
        config: None,
        backend: None,
        foxglove: None,
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    let report = fgmpc::run::run(&options, &stop).unwrap();
    assert!(report.recorded > 0, "{}", report.text);
    // Let tcpdump write what it still holds: stop once the capture has not grown for 0.6 s.
    let size = || std::fs::metadata(&pcap).map_or(0, |m| m.len());
    let (mut last, mut still, start) = (size(), 0, std::time::Instant::now());
    while still < 3 && start.elapsed() < std::time::Duration::from_secs(15) {
        std::thread::sleep(std::time::Duration::from_millis(200));
        let now = size();
        still = if now == last { still + 1 } else { 0 };
        last = now;
    }
    let killed = Command::new("kill")
        .args(["-INT", &tcpdump.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert!(tcpdump.wait().unwrap().success());
    // Its closing lines: packets captured, received by the filter, dropped by the kernel.
    let mut stats = String::new();
    std::io::Read::read_to_string(&mut err, &mut stats).unwrap();
    println!("tcpdump: {}", stats.trim().replace('\n', "; "));
    // Short payloads (a /clock sample is 8 bytes) could match RTPS header bytes by chance.
    let payloads = mpc_bag::Bag::open(&bag)
        .unwrap()
        .messages()
        .map(|m| m.data[4..].to_vec())
        .filter(|p| p.len() >= MIN_PAYLOAD)
        .collect();
    (payloads, std::fs::read(&pcap).unwrap())
}

/// Payloads shorter than this are not looked for.
const MIN_PAYLOAD: usize = 24;

fn contains(haystack: &[u8], needle: &[u8]) -> bool {
    haystack.windows(needle.len()).any(|w| w == needle)
}

#[test]
fn a_capture_of_the_secured_run_holds_no_plain_payload() {
    node_binaries();
    let _turn = one_loop_at_a_time();
    netns::run_in_loopback_ns(
        "a_capture_of_the_secured_run_holds_no_plain_payload",
        || {
            let dir = scratch("capture");
            // The same run open first (this process's environment is still insecure).
            let (open, open_capture) = captured_run(&dir, None);
            let found = open.iter().filter(|p| contains(&open_capture, p)).count();
            println!(
                "open run: {found} of {} payloads in the capture",
                open.len()
            );
            assert!(
            found * 10 >= open.len() * 9,
            "the open run's capture holds only {found} of {} payloads: the check cannot see them",
            open.len()
        );
            let (secured, capture) = captured_run(&dir, Some(&dir.join("keystore")));
            // The lockstep loop is deterministic: the secured run must record exactly what the
            // open one did. (Before sim_node's start gate, the secured recorder lost the states
            // sent before its keys were exchanged: 7 of 61 kept in one CI run under load.)
            let missing = open.iter().filter(|p| !secured.contains(p)).count();
            assert!(
                missing == 0 && secured.len() == open.len(),
                "the secured run recorded {} payloads, the open run {}; {missing} of the open \
                 run's are missing from the secured bag",
                secured.len(),
                open.len()
            );
            // Looked for: what the secured run recorded, and the open run's payloads too.
            let mut candidates = secured.clone();
            candidates.extend(open.iter().filter(|p| !secured.contains(p)).cloned());
            let shared = open.iter().filter(|p| secured.contains(p)).count();
            let leaked: Vec<usize> = candidates
                .iter()
                .enumerate()
                .filter(|(_, p)| contains(&capture, p))
                .map(|(i, _)| i)
                .collect();
            println!(
                "secured run: {} of {} payloads in the capture ({} recorded, {shared} of them \
                 also in the open run; {} bytes captured)",
                leaked.len(),
                candidates.len(),
                secured.len(),
                capture.len()
            );
            assert!(!secured.is_empty(), "the secured run recorded nothing");
            assert!(
                leaked.is_empty(),
                "{} payloads of the loop in plain on lo in the secured run (candidates \
                 {leaked:?}; the first {} are the secured run's own)",
                leaked.len(),
                secured.len()
            );
            std::fs::remove_dir_all(&dir).unwrap();
        },
    );
}

// --- Refusals ----------------------------------------------------------------------------------

/// sim_node started with `vars`; its exit status must be a failure, its stderr is returned.
fn refused(vars: &[(String, String)]) -> String {
    refused_with(&[], vars)
}

/// [`refused`] with `extra` ROS arguments after `--ros-args -p duration:=1.0`.
fn refused_with(extra: &[&str], vars: &[(String, String)]) -> String {
    let out = Command::new(&node_binaries().sim)
        .args(["--ros-args", "-p", "duration:=1.0"])
        .args(extra)
        .env("ROS_LOCALHOST_ONLY", "1")
        .env("RUST_BACKTRACE", "0")
        .envs(vars.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !out.status.success(),
        "sim_node started with {vars:?}: {err}"
    );
    err
}

#[test]
fn secured_nodes_refuse_a_missing_or_broken_keystore() {
    node_binaries();
    netns::run_in_loopback_ns("secured_nodes_refuse_a_missing_or_broken_keystore", || {
        let dir = scratch("refuse");
        let enclave = "/fgmpc/sim_node";
        let vars = |root: &Path| env_pairs(&SecurityEnv::enforce(root, enclave));
        // No keystore.
        let e = refused(&vars(&dir.join("nowhere")));
        assert!(
            e.contains("security: enclave /fgmpc/sim_node") && e.contains("no such directory"),
            "{e}"
        );
        let root = keystore_with(&dir.join("keystore"), &[enclave]);
        let files = keystore::enclave_dir(&root, enclave);
        // Each file missing in turn is named.
        for f in mpc_ros::security::ENCLAVE_FILES {
            let path = files.join(f);
            let kept = dir.join("kept");
            std::fs::rename(&path, &kept).unwrap();
            let e = refused(&vars(&root));
            assert!(e.contains(&path.display().to_string()), "{f}: {e}");
            std::fs::rename(&kept, &path).unwrap();
        }
        // An identity of another CA: certificate and key valid, not for this keystore's CA.
        let other = keystore_with(&dir.join("other"), &[enclave]);
        let other_files = keystore::enclave_dir(&other, enclave);
        for f in ["cert.pem", "key.pem"] {
            std::fs::copy(other_files.join(f), files.join(f)).unwrap();
        }
        let e = refused(&vars(&root));
        assert!(e.contains("refuses the enclave's files"), "{e}");
        keystore::create_enclave(&root, "/fgmpc/fresh").unwrap();
        // Permissions whose signed text was edited.
        let fresh = keystore::enclave_dir(&root, "/fgmpc/fresh");
        let signed = std::fs::read_to_string(fresh.join("permissions.p7s")).unwrap();
        std::fs::write(
            fresh.join("permissions.p7s"),
            signed.replacen("<default>DENY</default>", "<default>ALLOW</default>", 1),
        )
        .unwrap();
        let e = refused(&env_pairs(&SecurityEnv::enforce(&root, "/fgmpc/fresh")));
        assert!(e.contains("refuses the enclave's files"), "{e}");
        // Garbage where the certificate should be.
        keystore::create_enclave(&root, "/fgmpc/garbage").unwrap();
        let garbage = keystore::enclave_dir(&root, "/fgmpc/garbage");
        std::fs::write(garbage.join("cert.pem"), "not a certificate\n").unwrap();
        let e = refused(&env_pairs(&SecurityEnv::enforce(&root, "/fgmpc/garbage")));
        assert!(e.contains("refuses the enclave's files"), "{e}");
        // `--enclave` names the enclave when ROS_SECURITY_ENCLAVE_OVERRIDE is not set, and the
        // variable wins when it is (rcl's precedence): each refusal names the enclave it used.
        let no_override = env_pairs(&SecurityEnv {
            enclave: None,
            ..SecurityEnv::enforce(&root, enclave)
        });
        let e = refused_with(&["--enclave", "/fgmpc/absent"], &no_override);
        assert!(
            e.contains("security: enclave /fgmpc/absent") && e.contains("no enclave directory"),
            "{e}"
        );
        let e = refused_with(
            &["--enclave", "/fgmpc/fresh"],
            &env_pairs(&SecurityEnv::enforce(&root, "/fgmpc/absent_too")),
        );
        assert!(e.contains("security: enclave /fgmpc/absent_too"), "{e}");
        let e = refused_with(&["--enclave", "fgmpc/relative"], &no_override);
        assert!(
            e.contains("fgmpc/relative") && e.contains("absolute"),
            "{e}"
        );
        // A bad variable value is named too.
        let e = refused(&[("ROS_SECURITY_ENABLE".into(), "yes".into())]);
        assert!(e.contains("ROS_SECURITY_ENABLE"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    });
}
