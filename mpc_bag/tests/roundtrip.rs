//! Write a bag, read it back: every record kind method §6 asks for, values, order, determinism.

mod common;

use std::collections::BTreeMap;
use std::io::Cursor;

use common::*;
use mpc_bag::{info, Bag, BagInfo, BagWriter, Compression, WriterOptions, LIBRARY};

#[test]
fn sample_bag_reads_back_with_everything_spec6_asks_for() {
    let bytes = sample_bag(WriterOptions::default());
    let bag = Bag::from_bytes(&bytes).unwrap();
    assert_eq!(bag.profile(), "ros2");
    assert_eq!(bag.library(), LIBRARY);
    assert!(bag.recovery().is_none());

    let schemas: Vec<_> = bag
        .schemas()
        .map(|s| (s.name.as_str(), s.encoding.as_str()))
        .collect();
    assert_eq!(
        schemas,
        [
            ("rosgraph_msgs/msg/Clock", "ros2msg"),
            ("geometry_msgs/msg/PointStamped", "ros2msg"),
            ("std_msgs/msg/Float64", "ros2msg"),
        ]
    );
    let point = bag
        .schemas()
        .find(|s| s.name.ends_with("PointStamped"))
        .unwrap();
    let sep = format!("\n{}\n", "=".repeat(80));
    assert_eq!(
        point.text().unwrap(),
        format!(
            "std_msgs/Header header\nPoint point{sep}MSG: std_msgs/Header\n\
             builtin_interfaces/Time stamp\nstring frame_id{sep}MSG: builtin_interfaces/Time\n\
             int32 sec\nuint32 nanosec{sep}MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"
        )
    );

    for c in bag.channels() {
        assert_eq!(c.message_encoding, "cdr");
        let qos = c.offered_qos_profiles().unwrap();
        assert!(qos.starts_with("- history: 1\n  depth: "), "{qos}");
    }
    let reference = bag
        .require_topic("/ph/reference", "std_msgs/msg/Float64")
        .unwrap();
    assert!(reference
        .offered_qos_profiles()
        .unwrap()
        .contains("durability: 1"));
    assert_eq!(reference.message_count, 4);
    assert!(bag
        .require_topic("/ph/reference", "std_msgs/msg/String")
        .is_err());
    let missing = bag
        .require_topic("/nope", "std_msgs/msg/Float64")
        .unwrap_err();
    assert!(missing.to_string().contains("/clock"), "{missing}");

    let stats = bag.statistics().unwrap();
    assert_eq!(stats.message_count, 2 * SAMPLES + 4);
    assert_eq!(stats.schema_count, 3);
    assert_eq!(stats.channel_count, 3);
    assert_eq!(stats.metadata_count, 2);
    assert_eq!(stats.message_start_time, 0);
    assert_eq!(stats.message_end_time, (SAMPLES - 1) * TS_NS + 1_000_000);

    let fgmpc = bag.metadata_named("fgmpc").unwrap();
    assert_eq!(fgmpc.entries["version"], "0.1.0");
    assert_eq!(fgmpc.entries["config"], "plant: quadrotor\nhorizon: 20\n");

    let yaml = bag.rosbag2_metadata().unwrap();
    for line in [
        "version: 8\n",
        "storage_identifier: mcap\n",
        "duration:\n  nanoseconds: 951000000\n",
        "starting_time:\n  nanoseconds_since_epoch: 0\n",
        "message_count: 44\n",
        "      name: \"/ph/reference\"\n      type: \"std_msgs/msg/Float64\"\n      \
         serialization_format: cdr\n",
        "    message_count: 4\n",
        "compression_format: \"\"\ncompression_mode: \"\"\n",
        "relative_file_paths:\n  - \"bag.mcap\"\n",
    ] {
        assert!(yaml.contains(line), "missing {line:?} in\n{yaml}");
    }

    // Log-time order, values intact, sequence per topic from 1.
    let times: Vec<u64> = bag.messages().map(|m| m.log_time).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
    let points: Vec<_> = bag.messages_on("/quadrotor/position").collect();
    assert_eq!(points.len() as u64, SAMPLES);
    for (k, m) in points.iter().enumerate() {
        let t = k as u64 * TS_NS;
        assert_eq!(m.sequence, k as u32 + 1);
        assert_eq!(m.publish_time, t);
        assert_eq!(m.log_time, t + 1_000_000);
        assert_eq!(
            m.data,
            point_stamped_cdr(t, "world", [k as f64, -(k as f64), 1.0 + 0.01 * k as f64])
        );
    }
}

#[test]
fn messages_written_out_of_order_come_back_in_log_time_order() {
    let mut w = BagWriter::new(Cursor::new(Vec::new()), WriterOptions::default()).unwrap();
    let ch = w.add_topic(&float64_spec("/x")).unwrap();
    for (t, v) in [(30, 3.0), (10, 1.0), (20, 2.0), (10, 1.5)] {
        w.write(ch, t, t, &float64_cdr(v)).unwrap();
    }
    let bytes = w.finish().unwrap().into_inner();
    let bag = Bag::from_bytes(&bytes).unwrap();
    let got: Vec<(u64, Vec<u8>)> = bag
        .messages()
        .map(|m| (m.log_time, m.data.to_vec()))
        .collect();
    let want: Vec<(u64, Vec<u8>)> = [(10, 1.0), (10, 1.5), (20, 2.0), (30, 3.0)]
        .iter()
        .map(|&(t, v)| (t, float64_cdr(v)))
        .collect();
    assert_eq!(got, want);
}

#[test]
fn same_input_gives_identical_bytes_for_every_compression() {
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let options = WriterOptions {
            compression,
            chunk_size: 600,
            ..WriterOptions::default()
        };
        let a = sample_bag(options.clone());
        let b = sample_bag(options);
        assert_eq!(a, b, "{compression:?}");
        let bag = Bag::from_bytes(&a).unwrap();
        assert!(
            bag.chunk_count() > 3,
            "{compression:?}: {} chunks",
            bag.chunk_count()
        );
        let name = match compression {
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
            Compression::None => "",
        };
        assert_eq!(bag.compressions(), [name.to_owned()]);
    }
}

#[test]
fn chunks_close_on_log_time_span() {
    let options = WriterOptions {
        chunk_duration_ns: Some(200_000_000),
        ..WriterOptions::default()
    };
    let bag = Bag::from_bytes(&sample_bag(options)).unwrap();
    // The first chunk holds only schemas and channels (add_metadata closed it); then 20
    // samples over 0.95 s of log time, a chunk per 0.2 s: 5 more.
    assert_eq!(bag.chunk_count(), 6);
    let bag = Bag::from_bytes(&sample_bag(WriterOptions {
        chunk_duration_ns: None,
        ..WriterOptions::default()
    }))
    .unwrap();
    assert_eq!(bag.chunk_count(), 2);
}

#[test]
fn writer_rejects_what_a_ros2_bag_cannot_hold() {
    let mut w = BagWriter::new(Cursor::new(Vec::new()), WriterOptions::default()).unwrap();
    let ch = w.add_topic(&float64_spec("/x")).unwrap();
    let err = |e: mpc_bag::BagError| e.to_string();
    assert!(err(w.add_topic(&float64_spec("/x")).unwrap_err()).contains("twice"));
    assert!(err(w.add_topic(&float64_spec("x")).unwrap_err()).contains("topic"));
    let mut bad_type = float64_spec("/y");
    bad_type.type_name = "std_msgs/Float64".into();
    assert!(err(w.add_topic(&bad_type).unwrap_err()).contains("pkg/msg/Type"));
    let mut other_schema = float64_spec("/z");
    other_schema.schema_text = "float32 data\n".into();
    assert!(err(w.add_topic(&other_schema).unwrap_err()).contains("two different schema"));
    assert!(err(w.write(ch, 0, 0, &[0, 1, 0]).unwrap_err()).contains("4-byte"));
    assert!(err(w.write(ch, 0, 0, &[0, 7, 0, 0, 1]).unwrap_err()).contains("00 07"));
    assert!(err(w.add_metadata("rosbag2", BTreeMap::new()).unwrap_err()).contains("reserved"));
    // The rejected calls left the bag valid.
    w.write(ch, 5, 5, &float64_cdr(1.0)).unwrap();
    let bag = Bag::from_bytes(&w.finish().unwrap().into_inner()).unwrap();
    assert_eq!(bag.message_count(), 1);
    assert_eq!(bag.channels().count(), 1);
}

#[test]
fn info_prints_like_ros2_bag_info() {
    let dir = std::env::temp_dir().join(format!("mpc_bag_info_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("sample.mcap");
    std::fs::write(&path, sample_bag(WriterOptions::default())).unwrap();
    let i = info(&path).unwrap();
    assert_eq!(i.message_count, 44);
    assert_eq!(i.duration_ns, 951_000_000);
    let text = i.to_string();
    for line in [
        "Files:             sample.mcap\n",
        "Storage id:        mcap\n",
        "Duration:          0.951000000s\n",
        "Start:             Jan  1 1970 00:00:00.000000000 (0.000000000)\n",
        "End:               Jan  1 1970 00:00:00.951000000 (0.951000000)\n",
        "Messages:          44\n",
        "Topic information: Topic: /clock              | Type: rosgraph_msgs/msg/Clock        \
         | Count: 20 | Serialization Format: cdr\n",
        "                   Topic: /ph/reference       | Type: std_msgs/msg/Float64           \
         | Count: 4 | Serialization Format: cdr\n",
        "Metadata records:  fgmpc, rosbag2\n",
    ] {
        assert!(text.contains(line), "missing {line:?} in\n{text}");
    }
    assert_eq!(i, BagInfo::of(&Bag::open(&path).unwrap(), "sample.mcap"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn create_makes_a_missing_output_directory() {
    let dir = std::env::temp_dir().join(format!("mpc_bag_mkdir_{}", std::process::id()));
    let path = dir.join("out").join("run.mcap");
    let w = BagWriter::create(&path, WriterOptions::default()).unwrap();
    w.finish().unwrap();
    assert_eq!(Bag::open(&path).unwrap().message_count(), 0);
    std::fs::remove_dir_all(&dir).unwrap();
}
