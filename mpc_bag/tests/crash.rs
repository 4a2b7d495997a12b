//! Crash safety: a recorder killed with SIGKILL leaves a file whose complete chunks are
//! readable, and `repair` rewrites it whole.

mod common;

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use mpc_bag::{repair, Bag, BagError, BagWriter, WriterOptions};

const CHILD_ENV: &str = "MPC_BAG_CRASH_CHILD_OUT";
const STEP_NS: u64 = 10_000_000;

fn options() -> WriterOptions {
    WriterOptions {
        // A chunk closes after the message 90 ms (of log time) past its first: 10 messages.
        chunk_duration_ns: Some(9 * STEP_NS),
        ..WriterOptions::default()
    }
}

fn check_values(bag: &Bag) {
    for (k, m) in bag.messages_on("/ph/reference").enumerate() {
        assert_eq!(m.sequence, k as u32 + 1);
        assert_eq!(m.log_time, k as u64 * STEP_NS);
        assert_eq!(m.data, float64_cdr(k as f64));
    }
}

#[test]
fn open_file_holds_every_flushed_chunk() {
    let dir = std::env::temp_dir().join(format!("mpc_bag_crash_snap_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("live.mcap");
    let mut w = BagWriter::create(&path, options()).unwrap();
    let ch = w.add_topic(&float64_spec("/ph/reference")).unwrap();
    for k in 0..25u64 {
        w.write(ch, k * STEP_NS, k * STEP_NS, &float64_cdr(k as f64))
            .unwrap();
    }
    // What a SIGKILL at this moment would leave on disk: two closed chunks of 10 messages.
    let snapshot = std::fs::read(&path).unwrap();
    let e = Bag::from_bytes(&snapshot).unwrap_err();
    assert!(matches!(e, BagError::MissingFooter { .. }), "{e}");
    let bag = Bag::from_bytes_lenient(&snapshot).unwrap();
    assert_eq!(bag.message_count(), 20);
    check_values(&bag);
    w.finish().unwrap();
    let bag = Bag::open(&path).unwrap();
    assert_eq!(bag.message_count(), 25);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The recorder run in a child process by `killed_recorder_leaves_readable_chunks`; does nothing
/// when run on its own.
#[test]
fn recorder_child() {
    let Ok(out) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut w = BagWriter::create(&out, options()).unwrap();
    let ch = w.add_topic(&float64_spec("/ph/reference")).unwrap();
    // Bounded, so an orphaned child ends by itself (about 60 s).
    for k in 0..60_000u64 {
        w.write(ch, k * STEP_NS, k * STEP_NS, &float64_cdr(k as f64))
            .unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    w.finish().unwrap();
}

fn wait_for_messages(path: &Path, at_least: u64) -> u64 {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(bytes) = std::fs::read(path) {
            if let Ok(bag) = Bag::from_bytes_lenient(&bytes) {
                if bag.message_count() >= at_least {
                    return bag.message_count();
                }
            }
        }
        assert!(
            Instant::now() < deadline,
            "the recorder child wrote nothing"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn killed_recorder_leaves_readable_chunks() {
    let dir: PathBuf = std::env::temp_dir().join(format!("mpc_bag_crash_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("killed.mcap");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "recorder_child", "--test-threads=1"])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let seen = wait_for_messages(&path, 50);
    // `Child::kill` is SIGKILL on Unix: no destructor, no finish.
    child.kill().unwrap();
    child.wait().unwrap();

    let bytes = std::fs::read(&path).unwrap();
    let e = Bag::from_bytes(&bytes).unwrap_err();
    assert!(
        matches!(
            e,
            BagError::MissingFooter { .. } | BagError::Truncated { .. }
        ),
        "{e}"
    );
    let bag = Bag::recover(&path).unwrap();
    let kept = bag.message_count();
    assert!(
        kept >= seen,
        "recovered {kept} < {seen} seen before the kill"
    );
    assert_eq!(kept % 10, 0, "only whole chunks of 10 messages survive");
    check_values(&bag);

    let fixed = dir.join("repaired.mcap");
    let report = repair(&path, &fixed, WriterOptions::default()).unwrap();
    assert_eq!(report.messages, kept);
    assert!(report.recovery.is_some());
    let bag = Bag::open(&fixed).unwrap();
    assert_eq!(bag.message_count(), kept);
    assert_eq!(bag.statistics().unwrap().message_count, kept);
    assert!(bag
        .rosbag2_metadata()
        .unwrap()
        .contains(&format!("message_count: {kept}\n")));
    check_values(&bag);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn repair_of_a_whole_bag_keeps_everything_and_is_deterministic() {
    let dir = std::env::temp_dir().join(format!("mpc_bag_repair_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("in.mcap");
    std::fs::write(&input, sample_bag(WriterOptions::default())).unwrap();
    let a = dir.join("a.mcap");
    let b = dir.join("b.mcap");
    let pinned = WriterOptions {
        file_name: Some("repaired.mcap".into()),
        ..WriterOptions::default()
    };
    let report = repair(&input, &a, pinned.clone()).unwrap();
    repair(&input, &b, pinned).unwrap();
    assert!(report.recovery.is_none());
    assert_eq!(report.metadata_copied, 1);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let original = Bag::open(&input).unwrap();
    let repaired = Bag::open(&a).unwrap();
    assert!(original
        .messages()
        .map(|m| (
            m.channel.topic.as_str(),
            m.sequence,
            m.log_time,
            m.publish_time,
            m.data
        ))
        .eq(repaired.messages().map(|m| (
            m.channel.topic.as_str(),
            m.sequence,
            m.log_time,
            m.publish_time,
            m.data
        ))));
    assert_eq!(
        original.metadata_named("fgmpc").unwrap().entries,
        repaired.metadata_named("fgmpc").unwrap().entries
    );
    // In-memory writers are deterministic too.
    let mut w = BagWriter::new(Cursor::new(Vec::new()), WriterOptions::default()).unwrap();
    write_sample(&mut w);
    assert_eq!(
        w.finish().unwrap().into_inner(),
        sample_bag(WriterOptions::default())
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
