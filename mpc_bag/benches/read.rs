//! Bag reading against the `mcap` crate's own reader: `cargo bench -p mpc_bag --bench read`.
//!
//! One hour of a 20 Hz odometry-sized topic (72 000 messages of 724 B CDR, zstd), written in one
//! chunk per second (the writer's default, about 3 300 chunks) and in a handful of 32 MiB
//! chunks. For each file: `Bag::from_bytes` (strict: framing, every CRC, decompression, ROS 2
//! checks, statistics; messages copied out and sorted), `Bag::from_bytes_lenient`, and
//! `mcap::MessageStream` (decompresses every chunk and yields every message, no CRC of the data
//! section or summary). Prints the median of a few runs of each, side by side; it asserts
//! nothing about time. `BENCH_RUNS=n` sets the runs; `BENCH_WRITE_DIR=dir` also writes the two
//! files there.

use std::hint::black_box;
use std::io::Cursor;
use std::time::{Duration, Instant};

use mpc_bag::{Bag, BagWriter, Compression, Qos, TopicSpec, WriterOptions};

const MESSAGES: u64 = 72_000;
const PERIOD_NS: u64 = 50_000_000;

fn recording(chunk_duration_ns: Option<u64>) -> Vec<u8> {
    let options = WriterOptions {
        compression: Compression::Zstd,
        chunk_size: if chunk_duration_ns.is_some() {
            256 * 1024
        } else {
            32 << 20
        },
        chunk_duration_ns,
        file_name: Some("hour.mcap".into()),
        ..WriterOptions::default()
    };
    let mut w = BagWriter::new(Cursor::new(Vec::new()), options).unwrap();
    let topic = w
        .add_topic(&TopicSpec {
            topic: "/quadrotor/state".into(),
            type_name: "nav_msgs/msg/Odometry".into(),
            schema_text: "std_msgs/Header header\nstring child_frame_id\n".into(),
            offered_qos_profiles: Qos::best_effort(5).to_yaml(),
        })
        .unwrap();
    let mut cdr = vec![0u8; 728];
    cdr[..4].copy_from_slice(&[0, 1, 0, 0]);
    for k in 0..MESSAGES {
        let t = k * PERIOD_NS;
        // A changing stamp and state, zero covariances: about as compressible as real odometry.
        cdr[4..12].copy_from_slice(&t.to_le_bytes());
        for (i, slot) in cdr[40..136].chunks_exact_mut(8).enumerate() {
            slot.copy_from_slice(&((k as f64 * 0.001).sin() * i as f64).to_le_bytes());
        }
        w.write(topic, t, t, &cdr).unwrap();
    }
    w.finish().unwrap().into_inner()
}

fn median(mut f: impl FnMut() -> u64, runs: usize) -> (Duration, u64) {
    let mut times = Vec::with_capacity(runs);
    let mut out = 0;
    for _ in 0..runs {
        let start = Instant::now();
        out = black_box(f());
        times.push(start.elapsed());
    }
    times.sort();
    (times[runs / 2], out)
}

fn main() {
    let runs = std::env::var("BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    println!(
        "bag reading, {MESSAGES} messages (one hour at 20 Hz), median of {runs} runs\n\
         {:<26} {:>10} {:>8} {:>12} {:>12} {:>12}",
        "file", "bytes", "chunks", "mpc_bag", "lenient", "mcap crate"
    );
    for (name, span) in [
        ("one chunk per second", Some(1_000_000_000)),
        ("32 MiB chunks", None),
    ] {
        let bytes = recording(span);
        if let Ok(dir) = std::env::var("BENCH_WRITE_DIR") {
            // The files themselves, e.g. for `fgmpc bag info` before and after a change.
            let file = format!("{dir}/{}.mcap", name.replace(' ', "_"));
            std::fs::write(&file, &bytes).unwrap();
        }
        let chunks = Bag::from_bytes(&bytes).unwrap().chunk_count();
        let (strict, n1) = median(|| Bag::from_bytes(&bytes).unwrap().message_count(), runs);
        let (lenient, n2) = median(
            || Bag::from_bytes_lenient(&bytes).unwrap().message_count(),
            runs,
        );
        let (mcap, n3) = median(
            || {
                mcap::MessageStream::new(&bytes)
                    .unwrap()
                    .map(|m| m.unwrap().data.len() as u64 / 728)
                    .sum()
            },
            runs,
        );
        assert_eq!((n1, n2, n3), (MESSAGES, MESSAGES, MESSAGES));
        let ms = |d: Duration| format!("{:.1} ms", d.as_secs_f64() * 1e3);
        println!(
            "{name:<26} {:>10} {chunks:>8} {:>12} {:>12} {:>12}",
            bytes.len(),
            ms(strict),
            ms(lenient),
            ms(mcap)
        );
    }
}
