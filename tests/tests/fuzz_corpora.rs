//! Replays every fuzz corpus file (`fuzz/corpus/<target>/`) and every crash the fuzzer found
//! (`fuzz/regressions/<target>/`, each a regression test) through the fuzz targets' bodies,
//! `fgmpc_tests::fuzz_entry`, on the stable toolchain: what `cargo fuzz run <target>` checks,
//! without nightly or libFuzzer.
//!
//! `cargo test -p fgmpc_tests --test fuzz_corpora -- --ignored write_seed_corpora` writes the
//! seed inputs the corpora started from (`fuzz/seeds/<target>/`).

use std::collections::BTreeMap;
use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use fgmpc_tests::fuzz_entry::TARGETS;
use mpc_bag::{BagWriter, Compression, Qos, TopicSpec, WriterOptions};
use mpc_core::design::ControllerSpec;
use mpc_core::plant::PlantKind;
use mpc_ros::msg::{self, to_cdr, RosMessage};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

/// Runs `entry` on every file of `dir`; returns (files run, failures as "file: message").
fn replay(entry: fgmpc_tests::fuzz_entry::Entry, dir: &Path) -> (usize, Vec<String>) {
    let mut failures = Vec::new();
    let all = files(dir);
    for path in &all {
        let data = std::fs::read(path).unwrap();
        if let Err(panic) = catch_unwind(AssertUnwindSafe(|| entry(&data))) {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            failures.push(format!("{}: {message}", path.display()));
        }
    }
    (all.len(), failures)
}

/// Targets that also run another target's corpus (kept once in the repository):
/// `fuzz/corpus/bag_repair/` holds only what `bag_read`'s corpus does not already cover, so
/// `cargo +nightly fuzz run bag_repair fuzz/corpus/bag_repair fuzz/corpus/bag_read`.
const SHARED_CORPORA: &[(&str, &str)] = &[("bag_repair", "bag_read")];

#[test]
fn every_corpus_file_and_every_found_crash_replays_cleanly() {
    let mut failures = Vec::new();
    let mut counts = BTreeMap::new();
    for (target, entry) in TARGETS {
        let (mut corpus, f1) = replay(*entry, &fuzz_dir().join("corpus").join(target));
        assert!(corpus > 0, "fuzz/corpus/{target}/ is empty");
        failures.extend(f1);
        for (_, other) in SHARED_CORPORA.iter().filter(|(t, _)| t == target) {
            let (n, f) = replay(*entry, &fuzz_dir().join("corpus").join(other));
            corpus += n;
            failures.extend(f);
        }
        let (regressions, f2) = replay(*entry, &fuzz_dir().join("regressions").join(target));
        counts.insert(*target, (corpus, regressions));
        failures.extend(f2);
    }
    println!("corpus files, regression inputs per target: {counts:?}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_target_has_a_fuzz_target_file() {
    for (target, _) in TARGETS {
        let path = fuzz_dir().join("fuzz_targets").join(format!("{target}.rs"));
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            text.contains(&format!("fuzz_entry::{target}(")),
            "{} must call fgmpc_tests::fuzz_entry::{target}",
            path.display()
        );
    }
}

fn write(target: &str, name: &str, data: &[u8]) {
    let dir = fuzz_dir().join("seeds").join(target);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(name), data).unwrap();
}

fn cdr_seed<T: RosMessage>(m: &T) {
    write("cdr", &T::info().name.to_lowercase(), &to_cdr(m));
}

fn small_bag(compression: Compression, chunk_duration_ns: Option<u64>) -> Vec<u8> {
    let options = WriterOptions {
        compression,
        chunk_size: 4096,
        chunk_duration_ns,
        file_name: Some("seed.mcap".into()),
        ..WriterOptions::default()
    };
    let mut w = BagWriter::new(Cursor::new(Vec::new()), options).unwrap();
    let spec = |topic: &str, info: &'static msg::TypeInfo| TopicSpec {
        topic: topic.into(),
        type_name: info.ros_name(),
        schema_text: info.schema(),
        offered_qos_profiles: Qos::reliable(1).to_yaml(),
    };
    let clock = w.add_topic(&spec("/clock", msg::Clock::info())).unwrap();
    let reference = w
        .add_topic(&spec("/ph/reference", msg::Float64::info()))
        .unwrap();
    let spec_yaml = ControllerSpec::default_for(PlantKind::Ph).to_yaml();
    w.add_metadata(
        "fgmpc",
        BTreeMap::from([
            ("plant".to_owned(), "ph".to_owned()),
            ("controller".to_owned(), spec_yaml),
        ]),
    )
    .unwrap();
    for k in 0..6u64 {
        let t = k * 500_000_000;
        let c = msg::Clock {
            clock: msg::Time::from_nanos(t as i64),
        };
        w.write(clock, t, t, &to_cdr(&c)).unwrap();
        let r = msg::Float64 {
            data: 7.0 + k as f64,
        };
        w.write(reference, t + 1, t, &to_cdr(&r)).unwrap();
    }
    w.finish().unwrap().into_inner()
}

/// Offset of a raw Command's `flags` byte (version, type, then 16 bytes of fixed fields and
/// `n_input`).
const HEADER_AND_COMMAND_FLAGS: usize = 2 + 17;

/// Raw link frame bodies (without the CRC, which the `link` target appends) and encoded frames.
fn link_seeds() {
    let v = mpc_core::link::PROTOCOL_VERSION;
    let f32s = |n: usize| -> Vec<u8> { (0..n).flat_map(|i| (i as f32).to_le_bytes()).collect() };
    let mut bodies: Vec<(&str, Vec<u8>)> = Vec::new();
    let mut hello = vec![v, 0x01, 1, 12, 6, 4, 1];
    hello.extend_from_slice(&30u16.to_le_bytes());
    hello.extend_from_slice(&50_000u32.to_le_bytes());
    hello.extend_from_slice(&0xdead_beefu32.to_le_bytes());
    bodies.push(("hello", hello));
    let mut measurement = vec![v, 0x02];
    measurement.extend_from_slice(&7u32.to_le_bytes());
    measurement.push(1);
    measurement.extend_from_slice(&1_000_000u64.to_le_bytes());
    measurement.extend_from_slice(&[12, 6]);
    measurement.extend(f32s(18));
    bodies.push(("measurement", measurement));
    let mut command = vec![v, 0x03];
    command.extend_from_slice(&7u32.to_le_bytes());
    command.extend_from_slice(&[0, 0]);
    command.extend_from_slice(&30u16.to_le_bytes());
    command.extend_from_slice(&1234u32.to_le_bytes());
    command.extend_from_slice(&1.5f32.to_le_bytes());
    command.extend_from_slice(&[4, 0]);
    command.extend(f32s(4));
    bodies.push(("command", command.clone()));
    // With the constrained QP's report (flags bit 0): status, four u16 counts, three f32s.
    let mut constrained = command;
    constrained[HEADER_AND_COMMAND_FLAGS] = 1;
    constrained.push(1);
    constrained.extend((0..4u16).flat_map(|i| (7 * i).to_le_bytes()));
    constrained.extend(f32s(3));
    bodies.push(("command_constrained", constrained));
    let mut stats = vec![v, 0x04];
    stats.extend((0..11u32).flat_map(|i| i.to_le_bytes()));
    bodies.push(("stats", stats));
    let mut fault = vec![v, 0x05, 1];
    fault.extend_from_slice(&7u32.to_le_bytes());
    fault.extend_from_slice(&0u32.to_le_bytes());
    bodies.push(("fault", fault));
    bodies.push(("stats_request", vec![v, 0x06]));
    let mut restart = vec![v, 0x07, 4];
    restart.extend(f32s(4));
    bodies.push(("restart", restart));
    let mut stream = Vec::new();
    for (name, body) in &bodies {
        write("link", &format!("raw_{name}"), body);
        let mut raw = body.clone();
        raw.extend_from_slice(&mpc_core::link::crc32(body).to_le_bytes());
        // A seed is a valid frame of the current layout (the fuzzer mutates from there).
        assert!(
            mpc_core::link::parse(&raw).is_ok(),
            "seed {name}: {:?}",
            mpc_core::link::parse(&raw)
        );
        let mut enc = vec![0u8; raw.len() + raw.len() / 254 + 2];
        let n = mpc_core::link::cobs_encode(&raw, &mut enc).unwrap();
        enc.truncate(n);
        enc.push(0);
        stream.extend_from_slice(&enc);
    }
    write("link", "stream_of_every_type", &stream);
}

#[test]
#[ignore = "writes fuzz/seeds/; run by hand when the message types or formats change"]
fn write_seed_corpora() {
    for m in [
        msg::Odometry::default(),
        mpc_ros::convert::odometry_from_state(&[0.5; 12], msg::Time::from_nanos(1_500_000_000)),
    ] {
        cdr_seed(&m);
    }
    cdr_seed(&mpc_ros::convert::pose_reference(
        [1.0, 2.0, 3.0],
        0.1,
        msg::Time::from_nanos(5),
    ));
    cdr_seed(&msg::Float64 { data: 7.0 });
    cdr_seed(&mpc_ros::convert::ph_state_message(
        &[0.1, 0.2, 0.3],
        7.0,
        msg::Time::from_nanos(5),
    ));
    cdr_seed(&mpc_ros::convert::wrench_from_input(
        &[4.0, 0.0, 0.0, 0.0],
        msg::Time::from_nanos(5),
    ));
    cdr_seed(&mpc_ros::convert::flow_command(
        0.2,
        msg::Time::from_nanos(5),
    ));
    cdr_seed(&msg::Clock::default());
    cdr_seed(&msg::SolverStats::default());
    link_seeds();
    let bag = small_bag(Compression::Zstd, Some(1_000_000_000));
    for target in ["bag_read", "bag_repair"] {
        write(target, "zstd", &bag);
        write(target, "lz4", &small_bag(Compression::Lz4, None));
        write(
            target,
            "none",
            &small_bag(Compression::None, Some(600_000_000)),
        );
        write(target, "truncated", &bag[..bag.len() * 2 / 3]);
    }
    for plant in [PlantKind::Quadrotor, PlantKind::Ph] {
        write(
            "controller_yaml",
            plant.name(),
            ControllerSpec::default_for(plant).to_yaml().as_bytes(),
        );
    }
    write(
        "controller_yaml",
        "linear",
        b"model: { kind: linear, a: [[1, 0.1], [0, 1]], b: [[0], [0.1]], c: [[1, 0]], \
          time: continuous }\nsample_time: 0.1\nprediction_horizon: 10\ncontrol_horizon: 2\n\
          output_weights: [1]\ninput_rate_weights: [0.1]\ninput_min: [-1]\ninput_max: [1]\n\
          solver: { iterations: 20, preconditioner: none, polish_rounds: 2 }\n",
    );
    write(
        "ros_args",
        "typical",
        b"--plant\0ph\0--ros-args\0-r\0__ns:=/lab\0-r\0mpc_node:state:=/x/state\0-p\0rate:=[1, 2.5]\0\
          --log-level\0DEBUG\0--\0--x\0--ros-args\0-p\0mpc_node:use_sim_time:=true\0-r\0__node:=ctl",
    );
    write(
        "params_file",
        "nested",
        b"/quadrotor/mpc_node\n/**:\n  ros__parameters:\n    use_sim_time: true\n\
          quadrotor:\n  mpc_node:\n    ros__parameters:\n      mpc: { horizon: 20, q: [10, 1.5] }\n\
          /**/mpc_node:\n  ros__parameters:\n    mode: lockstep\n    flags: [yes, off]\n",
    );
}
