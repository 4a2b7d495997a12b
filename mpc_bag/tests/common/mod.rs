//! Hand-built schemas and CDR for the mpc_bag tests (the crate knows no message types).
#![allow(dead_code)] // each test file uses a different part of this module

use std::collections::BTreeMap;
use std::io::Cursor;

use mpc_bag::{ros2msg_schema, BagWriter, Qos, TopicSpec, WriterOptions};

pub const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";
pub const HEADER_MSG: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
pub const POINT_MSG: &str = "float64 x\nfloat64 y\nfloat64 z\n";

pub fn float64_spec(topic: &str) -> TopicSpec {
    TopicSpec {
        topic: topic.into(),
        type_name: "std_msgs/msg/Float64".into(),
        schema_text: "float64 data\n".into(),
        offered_qos_profiles: Qos::reliable(1).transient_local().to_yaml(),
    }
}

/// geometry_msgs/msg/PointStamped: a nested type with a dependency chain Header → Time.
pub fn point_stamped_spec(topic: &str) -> TopicSpec {
    TopicSpec {
        topic: topic.into(),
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
    }
}

pub fn clock_spec() -> TopicSpec {
    TopicSpec {
        topic: "/clock".into(),
        type_name: "rosgraph_msgs/msg/Clock".into(),
        schema_text: ros2msg_schema(
            "builtin_interfaces/Time clock\n",
            &[("builtin_interfaces/msg/Time", TIME_MSG)],
        ),
        offered_qos_profiles: Qos::best_effort(1).to_yaml(),
    }
}

const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

fn align(buf: &mut Vec<u8>, n: usize) {
    // CDR alignment counts from the end of the encapsulation header.
    while !(buf.len() - 4).is_multiple_of(n) {
        buf.push(0);
    }
}

pub fn float64_cdr(value: f64) -> Vec<u8> {
    let mut b = CDR_LE.to_vec();
    b.extend_from_slice(&value.to_le_bytes());
    b
}

pub fn clock_cdr(ns: u64) -> Vec<u8> {
    let mut b = CDR_LE.to_vec();
    b.extend_from_slice(&((ns / 1_000_000_000) as i32).to_le_bytes());
    b.extend_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    b
}

pub fn point_stamped_cdr(ns: u64, frame: &str, p: [f64; 3]) -> Vec<u8> {
    let mut b = CDR_LE.to_vec();
    b.extend_from_slice(&((ns / 1_000_000_000) as i32).to_le_bytes());
    b.extend_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    b.extend_from_slice(&(frame.len() as u32 + 1).to_le_bytes());
    b.extend_from_slice(frame.as_bytes());
    b.push(0);
    for v in p {
        align(&mut b, 8);
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

/// Messages of the sample bag: 20 samples at 50 ms on three topics.
pub const SAMPLES: u64 = 20;
pub const TS_NS: u64 = 50_000_000;

/// Writes the sample bag with the given options into memory.
pub fn sample_bag(options: WriterOptions) -> Vec<u8> {
    let mut w = BagWriter::new(Cursor::new(Vec::new()), options).unwrap();
    write_sample(&mut w);
    w.finish().unwrap().into_inner()
}

pub fn write_sample<W: std::io::Write + std::io::Seek>(w: &mut BagWriter<W>) {
    let clock = w.add_topic(&clock_spec()).unwrap();
    let point = w
        .add_topic(&point_stamped_spec("/quadrotor/position"))
        .unwrap();
    let reference = w.add_topic(&float64_spec("/ph/reference")).unwrap();
    w.add_metadata(
        "fgmpc",
        BTreeMap::from([
            (
                "config".to_owned(),
                "plant: quadrotor\nhorizon: 20\n".to_owned(),
            ),
            ("version".to_owned(), "0.1.0".to_owned()),
        ]),
    )
    .unwrap();
    for k in 0..SAMPLES {
        let t = k * TS_NS;
        w.write(clock, t, t, &clock_cdr(t)).unwrap();
        // Received 1 ms after sending: log_time = receive, publish_time = send.
        w.write(
            point,
            t + 1_000_000,
            t,
            &point_stamped_cdr(t, "world", [k as f64, -(k as f64), 1.0 + 0.01 * k as f64]),
        )
        .unwrap();
        if k % 5 == 0 {
            w.write(
                reference,
                t + 2_000_000,
                t,
                &float64_cdr(4.0 + k as f64 / 10.0),
            )
            .unwrap();
        }
    }
}

/// A small xorshift generator: reproducible "random" flips without a dependency.
pub struct XorShift(pub u64);

impl XorShift {
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
}
