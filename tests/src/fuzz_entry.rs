//! The bodies of the `cargo fuzz` targets in `fuzz/` (nightly, libFuzzer), as plain functions of
//! the input bytes, so that the stable test `tests/tests/fuzz_corpora.rs` replays every corpus
//! file (`fuzz/corpus/<target>/`) and every crash found (`fuzz/regressions/<target>/`) through
//! exactly the code the fuzzer ran.
//!
//! Each function feeds its input to one parser of untrusted bytes and panics only when a
//! property fails (an error is a fine answer to bad input; a panic, an abort, a hang or an
//! allocation out of proportion is not):
//!
//! | target | what | properties |
//! |---|---|---|
//! | `cdr` | [`mpc_ros::msg::from_cdr`] of every message type the nodes and the tool receive | a decoded message re-encodes to bytes that decode to the same encoding; the conversions the nodes apply do not panic |
//! | `link` | [`mpc_core::link::Decoder`] (the host's and the board's receiver) and [`mpc_core::link::parse`] | every accepted frame re-encodes to a frame that decodes to the same message; the decoder's counters add up |
//! | `bag_read` | [`mpc_bag::Bag::from_bytes_with`] (strict) and the lenient reader | a bag the strict reader accepts reads the same leniently, without a recovery; messages come in log-time order; `info` does not panic |
//! | `bag_repair` | [`mpc_bag::repair_bytes`] | the output is a valid bag (strict reader) with the recovered messages, and repairing it again keeps them |
//! | `controller_yaml` | [`ControllerSpec::from_yaml`] and the design it triggers | an accepted spec round-trips through YAML, designs, and gives runtime data that passes its checks |
//! | `ros_args` | [`mpc_ros::args::RosArgs::parse`] of NUL-separated arguments, node names, remaps | resolution of accepted arguments does not panic |
//! | `params_file` | [`mpc_ros::args::params_from_text`] for a node named on the first line | no panic, bounded time (`**` keys) |

use mpc_bag::{repair_bytes, Bag, BagInfo, Compression, ReadLimits, WriterOptions};
use mpc_core::design::fuzzy::ph_fuzzy_design;
use mpc_core::design::ControllerSpec;
use mpc_core::link::{encode, parse, serialize, Decoder, Message, MAX_ENCODED, MAX_FRAME};
use mpc_core::plant::PhParams;
use mpc_ros::args::{params_from_text, NameResolver, RosArgs};
use mpc_ros::msg::{self, from_cdr, to_cdr, RosMessage};

/// A fuzz target's body.
pub type Entry = fn(&[u8]);

/// The fuzz targets, by the name of their `fuzz/fuzz_targets/<name>.rs` and corpus directory.
pub const TARGETS: &[(&str, Entry)] = &[
    ("cdr", cdr),
    ("link", link),
    ("bag_read", bag_read),
    ("bag_repair", bag_repair),
    ("controller_yaml", controller_yaml),
    ("ros_args", ros_args),
    ("params_file", params_file),
];

/// The read limits of the bag targets: the defaults with an 8 MiB floor instead of 64 MiB, so
/// that a fuzzing run spends its time on parsing rather than on decompressing.
pub fn bag_limits() -> ReadLimits {
    ReadLimits {
        min_total_uncompressed: 8 << 20,
        max_chunk_uncompressed: 8 << 20,
        ..ReadLimits::default()
    }
}

fn round_trip<T: RosMessage>(data: &[u8]) -> Option<T> {
    let m = from_cdr::<T>(data).ok()?;
    let bytes = to_cdr(&m);
    let again: T = from_cdr(&bytes).unwrap_or_else(|e| {
        panic!(
            "{}: re-encoded message does not decode: {e}",
            T::info().ros_name()
        )
    });
    assert_eq!(
        to_cdr(&again),
        bytes,
        "{}: encoding is not stable",
        T::info().ros_name()
    );
    Some(m)
}

/// CDR decoding of every message type of `mpc_ros::msg`, and the conversions the nodes and
/// `fgmpc replay` apply to what they receive.
pub fn cdr(data: &[u8]) {
    use mpc_ros::convert;
    if let Some(m) = round_trip::<msg::Odometry>(data) {
        let _ = convert::state_from_odometry(&m);
    }
    if let Some(m) = round_trip::<msg::PoseStamped>(data) {
        let _ = convert::reference_from_pose(&m);
    }
    if let Some(m) = round_trip::<msg::Float64>(data) {
        let _ = convert::reference_from_float(&m);
    }
    if let Some(m) = round_trip::<msg::PhState>(data) {
        let _ = convert::ph_state_from_message(&m);
    }
    if let Some(m) = round_trip::<msg::WrenchStamped>(data) {
        let _ = convert::input_from_wrench(&m);
    }
    if let Some(m) = round_trip::<msg::Quaternion>(data) {
        let _ = convert::euler_from_quaternion(&m);
    }
    if let Some(m) = round_trip::<msg::LinearState>(data) {
        let _ = convert::linear_state_from_message(&m, m.x.len(), m.y.len());
        let _ = convert::linear_state_from_message(&m, 4, 2);
    }
    if let Some(m) = round_trip::<msg::ReferenceVector>(data) {
        let _ = convert::reference_from_vector(&m, m.values.len());
        let _ = convert::reference_from_vector(&m, 2);
    }
    round_trip::<msg::InputVector>(data);
    round_trip::<msg::ConstraintStats>(data);
    round_trip::<msg::FlowCommand>(data);
    round_trip::<msg::Clock>(data);
    round_trip::<msg::SolverStats>(data);
    round_trip::<msg::Header>(data);
    round_trip::<msg::Time>(data);
    round_trip::<msg::Twist>(data);
    round_trip::<msg::PoseWithCovariance>(data);
    round_trip::<msg::TwistWithCovariance>(data);
}

fn raw_of(m: &Message) -> Vec<u8> {
    let mut raw = [0u8; MAX_FRAME];
    let n = serialize(m, &mut raw);
    raw[..n].to_vec()
}

/// Re-encodes an accepted message and decodes it again on a fresh decoder.
fn check_reencoding(m: &Message) {
    let mut frame = [0u8; MAX_ENCODED];
    let n = encode(m, &mut frame).expect("MAX_ENCODED holds every frame");
    let mut d = Decoder::new();
    let out: Vec<_> = frame[..n].iter().filter_map(|&b| d.push(b)).collect();
    assert_eq!(out.len(), 1, "one frame gives one outcome: {out:?}");
    let again = out[0].as_ref().expect("a re-encoded frame decodes");
    assert_eq!(raw_of(again), raw_of(m), "re-encoding changed {m:?}");
    assert_eq!(parse(&raw_of(m)).as_ref(), Ok(m));
}

/// The link: the input as a byte stream into the decoder both ends run, then as a raw frame
/// body with its CRC made valid (so that the fuzzer reaches the field checks).
pub fn link(data: &[u8]) {
    let mut d = Decoder::new();
    let mut outcomes = 0u32;
    for &b in data {
        if let Some(r) = d.push(b) {
            outcomes += 1;
            if let Ok(m) = &r {
                check_reencoding(m);
            }
        }
    }
    let c = d.counters();
    assert_eq!(c.frames_ok.wrapping_add(c.dropped()), outcomes, "{c:?}");
    if let Ok(m) = parse(data) {
        check_reencoding(&m);
    }
    let mut raw = data.to_vec();
    raw.extend_from_slice(&mpc_core::link::crc32(data).to_le_bytes());
    // Not byte-canonical: a Measurement whose flags say "no stamp" carries a stamp field that
    // is ignored (and re-encoded as 0), so only the message is compared.
    if let Ok(m) = parse(&raw) {
        check_reencoding(&m);
    }
}

/// The strict and the lenient bag reader, and `info`.
pub fn bag_read(data: &[u8]) {
    let strict = Bag::from_bytes_with(data, bag_limits());
    let lenient = Bag::from_bytes_lenient_with(data, bag_limits());
    if let Ok(bag) = &strict {
        let l = lenient
            .as_ref()
            .expect("a strictly valid bag reads leniently");
        assert!(l.recovery().is_none(), "{:?}", l.recovery());
        assert_eq!(l.message_count(), bag.message_count());
        assert!(bag.decompressed_bytes() <= bag_limits().total_for(data.len() as u64));
    }
    if let Ok(bag) = &lenient {
        let times: Vec<u64> = bag.messages().map(|m| m.log_time).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "log-time order");
        assert_eq!(times.len() as u64, bag.message_count());
        let _ = BagInfo::of(bag, "fuzz.mcap").to_string();
        // Several channels may share a topic: count by channel id.
        for c in bag.channels() {
            let on = bag.messages().filter(|m| m.channel.id == c.id).count();
            assert_eq!(c.message_count, on as u64, "channel {}", c.id);
        }
    }
}

fn messages(bag: &Bag) -> Vec<(String, u32, u64, u64, Vec<u8>)> {
    bag.messages()
        .map(|m| {
            (
                m.channel.topic.clone(),
                m.sequence,
                m.log_time,
                m.publish_time,
                m.data.to_vec(),
            )
        })
        .collect()
}

/// `fgmpc bag repair` in memory.
pub fn bag_repair(data: &[u8]) {
    // Uncompressed output: a zstd context per repair made the target 20 times slower, and the
    // reader's side of compression is fuzzed by `bag_read`.
    let options = || WriterOptions {
        file_name: Some("repaired.mcap".into()),
        compression: Compression::None,
        ..WriterOptions::default()
    };
    let Ok((out, report)) = repair_bytes(data, options(), bag_limits()) else {
        return;
    };
    let repaired = Bag::from_bytes(&out).expect("a repaired bag is valid");
    assert_eq!(repaired.message_count(), report.messages);
    let (again, _) = repair_bytes(&out, options(), bag_limits()).expect("repairs again");
    let twice = Bag::from_bytes(&again).expect("valid");
    assert_eq!(messages(&twice), messages(&repaired));
}

/// The controller YAML a bag, a node or `fgmpc codegen` reads, and the design it triggers.
pub fn controller_yaml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(spec) = ControllerSpec::from_yaml(text, "fuzz") else {
        return;
    };
    let yaml = spec.to_yaml();
    let back = ControllerSpec::from_yaml(&yaml, "round trip")
        .unwrap_or_else(|e| panic!("an accepted spec must round-trip: {e}\n{yaml}"));
    assert_eq!(back.to_yaml(), yaml);
    match &spec {
        ControllerSpec::Linear(c) => {
            let d = c.design().expect("validated");
            // A linear model without input_min/input_max validates with an infinite box, which
            // the FGM runtime refuses (an error, not a panic: fuzz/regressions/controller_yaml/
            // input_max_omitted_gives_an_infinite_box); every other accepted spec must run.
            let p = &d.problem;
            if p.u_min.iter().chain(p.u_max.iter()).all(|u| u.is_finite()) {
                d.buffers::<f64>().data().expect("f64 runtime data");
            } else {
                assert!(d.buffers::<f64>().data().is_err());
            }
            let _ = d.buffers::<f32>().data();
        }
        ControllerSpec::PhFuzzy(c) => {
            let d = ph_fuzzy_design(&PhParams::default(), c.fuzzy.clone(), c.preconditioner())
                .expect("validated");
            d.buffers::<f64>().data().expect("f64 runtime data");
            let _ = d.buffers::<f32>().data();
        }
    }
}

/// `--ros-args` parsing: the input split at NUL bytes into arguments.
pub fn ros_args(data: &[u8]) {
    let args: Vec<String> = data
        .split(|&b| b == 0)
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    // Params files are read from disk: a fuzzer must not name /dev/zero.
    if args.iter().any(|a| a == "--params-file") {
        return;
    }
    let Ok((_, ros)) = RosArgs::parse(args) else {
        return;
    };
    let node = ros.node_name("mpc_node");
    let ns = ros.namespace("mpc_node", "/quadrotor");
    if let Ok(r) = NameResolver::new(&node, &ns, &ros) {
        for name in ["state", "~/stats", "/clock", "cmd/x"] {
            let _ = r.resolve(name);
        }
        let _ = ros.parameters(&r.fully_qualified_node());
    }
}

/// A params file's text; its first line names the node (`/quadrotor/mpc_node` if empty).
pub fn params_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (node, body) = text.split_once('\n').unwrap_or(("", text));
    let node = if node.is_empty() {
        "/quadrotor/mpc_node"
    } else {
        node
    };
    let _ = params_from_text(body, "fuzz.yaml", node);
}
