//! Interop: a bag written by `mpc_bag` opens and decodes in the Python readers method §6 names
//! (`rosbags` and `mcap-ros2-support`), via `tests/interop/bag_check.py`.
//!
//! Schemas and CDR are built by hand here (std_msgs/Float64, rosgraph_msgs/Clock and the nested
//! geometry_msgs/PointStamped with its Header → Time dependency chain), so this test checks the
//! bag container independently of the message crate.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use mpc_bag::{ros2msg_schema, Bag, BagWriter, Compression, Qos, TopicSpec, WriterOptions};

const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";
const HEADER_MSG: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const POINT_MSG: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
const SAMPLES: u64 = 40;
const TS_NS: u64 = 50_000_000;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("interop/bag_check.py")
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fgmpc_bag_python_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn time_cdr(b: &mut Vec<u8>, ns: u64) {
    b.extend_from_slice(&((ns / 1_000_000_000) as i32).to_le_bytes());
    b.extend_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
}

fn point_stamped_cdr(ns: u64, frame: &str, p: [f64; 3]) -> Vec<u8> {
    let mut b = CDR_LE.to_vec();
    time_cdr(&mut b, ns);
    b.extend_from_slice(&(frame.len() as u32 + 1).to_le_bytes());
    b.extend_from_slice(frame.as_bytes());
    b.push(0);
    for v in p {
        // CDR aligns float64 to 8 bytes, counted from the end of the encapsulation header.
        while !(b.len() - 4).is_multiple_of(8) {
            b.push(0);
        }
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

fn point(k: u64) -> [f64; 3] {
    [
        0.1 * k as f64,
        -0.2 + 0.005 * k as f64,
        1.2 - 0.004 * k as f64,
    ]
}

/// Writes the interop bag: /clock, /quadrotor/position (nested, with dependencies),
/// /ph/reference (std_msgs/Float64), plus an `fgmpc` metadata record.
fn write_bag(path: &Path, compression: Compression) {
    let mut w = BagWriter::create(
        path,
        WriterOptions {
            compression,
            chunk_size: 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let clock = w
        .add_topic(&TopicSpec {
            topic: "/clock".into(),
            type_name: "rosgraph_msgs/msg/Clock".into(),
            schema_text: ros2msg_schema(
                "builtin_interfaces/Time clock\n",
                &[("builtin_interfaces/msg/Time", TIME_MSG)],
            ),
            offered_qos_profiles: Qos::best_effort(1).to_yaml(),
        })
        .unwrap();
    let position = w
        .add_topic(&TopicSpec {
            topic: "/quadrotor/position".into(),
            type_name: "geometry_msgs/msg/PointStamped".into(),
            schema_text: ros2msg_schema(
                "std_msgs/Header header\nPoint point\n",
                &[
                    ("std_msgs/msg/Header", HEADER_MSG),
                    ("builtin_interfaces/msg/Time", TIME_MSG),
                    ("geometry_msgs/msg/Point", POINT_MSG),
                ],
            ),
            offered_qos_profiles: Qos::best_effort(5).to_yaml(),
        })
        .unwrap();
    let reference = w
        .add_topic(&TopicSpec {
            topic: "/ph/reference".into(),
            type_name: "std_msgs/msg/Float64".into(),
            schema_text: "float64 data\n".into(),
            offered_qos_profiles: Qos::reliable(1).transient_local().to_yaml(),
        })
        .unwrap();
    w.add_metadata(
        "fgmpc",
        BTreeMap::from([("config".to_owned(), "plant: quadrotor\n".to_owned())]),
    )
    .unwrap();
    for k in 0..SAMPLES {
        let t = k * TS_NS;
        let mut c = CDR_LE.to_vec();
        time_cdr(&mut c, t);
        w.write(clock, t, t, &c).unwrap();
        w.write(
            position,
            t + 1_000_000,
            t,
            &point_stamped_cdr(t, "world", point(k)),
        )
        .unwrap();
        if k % 10 == 0 {
            let mut r = CDR_LE.to_vec();
            r.extend_from_slice(&(4.0 + k as f64 / 8.0).to_le_bytes());
            w.write(reference, t + 2_000_000, t, &r).unwrap();
        }
    }
    w.finish().unwrap();
}

fn bag_check(path: &Path, extra: &[String]) -> std::process::Output {
    Command::new(fgmpc_tests::python::python_path())
        .arg(script())
        .arg(path)
        .args(extra)
        .output()
        .expect("run the venv's python (./run-tests creates it)")
}

fn expectations() -> Vec<String> {
    let k = 7u64;
    let p = point(k);
    let mut args = vec![
        "--expect".into(),
        format!("/clock={SAMPLES}"),
        "--expect".into(),
        format!("/quadrotor/position={SAMPLES}"),
        "--expect".into(),
        "/ph/reference=4".into(),
        "--check".into(),
        "/ph/reference[2].data=6.5".into(),
        "--check".into(),
        format!("/clock[{k}].clock.nanosec=350000000"),
        "--check".into(),
        format!("/quadrotor/position[{k}].header.frame_id=world"),
        "--check".into(),
        format!("/quadrotor/position[{k}].header.stamp.nanosec=350000000"),
    ];
    for (axis, v) in ["x", "y", "z"].iter().zip(p) {
        args.push("--check".into());
        // {:?} prints the shortest representation that round-trips, so Python's float() gets
        // the identical f64 and the script compares exactly.
        args.push(format!("/quadrotor/position[{k}].point.{axis}={v:?}"));
    }
    args
}

#[test]
fn rust_bag_opens_and_decodes_in_rosbags_and_mcap_ros2() {
    for (name, compression) in [
        ("zstd", Compression::Zstd),
        ("lz4", Compression::Lz4),
        ("none", Compression::None),
    ] {
        let dir = out_dir(name);
        let path = dir.join("interop.mcap");
        write_bag(&path, compression);
        let out = bag_check(&path, &expectations());
        assert!(
            out.status.success(),
            "{name}: bag_check failed ({})\nstdout:\n{}\nstderr:\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn bag_check_fails_on_wrong_expectations() {
    let dir = out_dir("wrong");
    let path = dir.join("interop.mcap");
    write_bag(&path, Compression::Zstd);
    for wrong in [
        ["--expect", "/clock=41"],
        ["--expect", "/missing=1"],
        ["--check", "/ph/reference[0].data=4.5"],
        ["--check", "/quadrotor/position[0].header.frame_id=map"],
    ] {
        let args: Vec<String> = wrong.iter().map(|s| s.to_string()).collect();
        let out = bag_check(&path, &args);
        assert_eq!(out.status.code(), Some(1), "{wrong:?} should fail");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bag_check_fails_on_a_damaged_bag_and_passes_after_repair() {
    let dir = out_dir("repair");
    let whole = dir.join("whole.mcap");
    write_bag(&whole, Compression::Zstd);
    let bytes = std::fs::read(&whole).unwrap();
    // Cut the file inside its data section (about the first half; the summary and the rosbag2
    // record take the rest), as a killed recorder would leave it.
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    assert_eq!(bag_check(&cut, &[]).status.code(), Some(1));

    let repaired = dir.join("repaired.mcap");
    let report = mpc_bag::repair(&cut, &repaired, WriterOptions::default()).unwrap();
    assert!(report.recovery.is_some());
    let bag = Bag::open(&repaired).unwrap();
    assert_eq!(bag.message_count(), report.messages);
    assert!(
        report.messages > 0 && report.messages < 2 * SAMPLES + 4,
        "{report:?} of {} bytes",
        bytes.len()
    );
    let per_topic: Vec<String> = bag
        .channels()
        .flat_map(|c| {
            [
                "--expect".into(),
                format!("{}={}", c.topic, c.message_count),
            ]
        })
        .collect();
    let out = bag_check(&repaired, &per_topic);
    assert!(
        out.status.success(),
        "repaired bag failed bag_check:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
