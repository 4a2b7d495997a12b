//! rosbag2 bag folders: the writer makes `DIR/DIR_0.mcap` and `DIR/metadata.yaml` for a folder
//! path, the readers take the folder or the file, and a bad folder gets an error naming what is
//! wrong. (That `rosbags` opens such a folder is checked in tests/tests/bag_folder.rs.)

mod common;

use std::path::{Path, PathBuf};

use common::*;
use mpc_bag::{
    locate, read_metadata, repair, Bag, BagError, BagWriter, WriterOptions, METADATA_FILE,
};

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mpc_bag_folder_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// 30 clock ticks and 3 references, 10 ms apart.
fn write(path: &Path) {
    let mut w = BagWriter::create(path, WriterOptions::default()).unwrap();
    let clock = w.add_topic(&clock_spec()).unwrap();
    let reference = w.add_topic(&float64_spec("/ph/reference")).unwrap();
    for k in 0..30u64 {
        let t = 1_000_000_000 + k * 10_000_000;
        w.write(clock, t, t, &clock_cdr(t)).unwrap();
        if k % 10 == 0 {
            w.write(reference, t, t, &float64_cdr(k as f64)).unwrap();
        }
    }
    w.finish().unwrap();
}

fn yaml(path: &Path) -> serde_yaml::Value {
    serde_yaml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn error_text(e: &BagError) -> String {
    e.to_string()
}

#[test]
fn a_folder_path_makes_a_rosbag2_folder_with_the_files_metadata() {
    let root = temp("write");
    let dir = root.join("run");
    // Ending in '/': a folder, created.
    write(Path::new(&format!("{}/", dir.display())));
    let file = dir.join("run_0.mcap");
    assert!(file.is_file());
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, [METADATA_FILE, "run_0.mcap"]);

    // metadata.yaml is the MCAP's rosbag2 record under rosbag2_bagfile_information.
    let from_file = Bag::open(&file).unwrap();
    let inner: serde_yaml::Value =
        serde_yaml::from_str(from_file.rosbag2_metadata().unwrap()).unwrap();
    let meta = yaml(&dir.join(METADATA_FILE));
    assert_eq!(meta["rosbag2_bagfile_information"], inner);
    let info = &meta["rosbag2_bagfile_information"];
    assert_eq!(info["version"], 8);
    assert_eq!(info["storage_identifier"], "mcap");
    assert_eq!(info["message_count"], 33);
    assert_eq!(info["relative_file_paths"][0], "run_0.mcap");
    assert_eq!(info["files"][0]["path"], "run_0.mcap");
    assert_eq!(info["files"][0]["message_count"], 33);
    assert_eq!(
        info["starting_time"]["nanoseconds_since_epoch"],
        1_000_000_000u64
    );
    assert_eq!(info["duration"]["nanoseconds"], 290_000_000u64);
    let topics = info["topics_with_message_count"].as_sequence().unwrap();
    let counts: Vec<(String, u64)> = topics
        .iter()
        .map(|t| {
            (
                t["topic_metadata"]["name"].as_str().unwrap().to_owned(),
                t["message_count"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        counts,
        [("/clock".to_owned(), 30), ("/ph/reference".to_owned(), 3)]
    );
    // The QoS offered as the channel carries it (whatever the writer's profiles are).
    for (t, c) in topics.iter().zip(from_file.channels()) {
        assert_eq!(
            t["topic_metadata"]["offered_qos_profiles"].as_str(),
            c.offered_qos_profiles()
        );
    }

    // The folder reads as the file does.
    let from_dir = Bag::open(&dir).unwrap();
    assert_eq!(from_dir.message_count(), 33);
    let pairs = |b: &Bag| -> Vec<(String, u64, Vec<u8>)> {
        b.messages()
            .map(|m| (m.channel.topic.clone(), m.log_time, m.data.to_vec()))
            .collect()
    };
    assert_eq!(pairs(&from_dir), pairs(&from_file));
    assert_eq!(Bag::recover(&dir).unwrap().message_count(), 33);
    let found = locate(&dir).unwrap();
    assert_eq!(found.file, file);
    assert_eq!(found.folder.unwrap().1, read_metadata(&dir).unwrap());

    // An existing folder (no trailing '/') is a folder too: written again, same bytes.
    let before = std::fs::read(&file).unwrap();
    write(&dir);
    assert_eq!(std::fs::read(&file).unwrap(), before);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_file_path_stays_a_single_file() {
    let root = temp("single");
    let file = root.join("run.mcap");
    write(&file);
    let names: Vec<_> = std::fs::read_dir(&root).unwrap().collect();
    assert_eq!(names.len(), 1, "only the .mcap file");
    // Written as a folder under the same file name, the MCAP bytes are the file's.
    let dir = root.join("d");
    let mut w = BagWriter::create(
        dir.join(""),
        WriterOptions {
            file_name: Some("run.mcap".into()),
            ..WriterOptions::default()
        },
    )
    .unwrap();
    assert_eq!(w.folder(), Some(dir.join("").as_path()));
    let clock = w.add_topic(&clock_spec()).unwrap();
    let reference = w.add_topic(&float64_spec("/ph/reference")).unwrap();
    for k in 0..30u64 {
        let t = 1_000_000_000 + k * 10_000_000;
        w.write(clock, t, t, &clock_cdr(t)).unwrap();
        if k % 10 == 0 {
            w.write(reference, t, t, &float64_cdr(k as f64)).unwrap();
        }
    }
    w.finish().unwrap();
    assert_eq!(
        std::fs::read(dir.join("run.mcap")).unwrap(),
        std::fs::read(&file).unwrap()
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_dropped_writer_still_writes_metadata_yaml() {
    let root = temp("drop");
    let dir = root.join("dropped/");
    {
        let mut w = BagWriter::create(&dir, WriterOptions::default()).unwrap();
        let clock = w.add_topic(&clock_spec()).unwrap();
        w.write(clock, 5, 5, &clock_cdr(5)).unwrap();
    }
    assert_eq!(Bag::open(&dir).unwrap().message_count(), 1);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_folders_get_errors_naming_what_is_wrong() {
    let root = temp("bad");
    let dir = root.join("run");
    write(&dir.join(""));
    let meta_path = dir.join(METADATA_FILE);
    let good = std::fs::read_to_string(&meta_path).unwrap();

    // No metadata.yaml: an unfinished recording; the lenient reader takes the one .mcap file.
    std::fs::remove_file(&meta_path).unwrap();
    let e = error_text(&Bag::open(&dir).unwrap_err());
    assert!(
        e.contains("no metadata.yaml beside run_0.mcap") && e.contains("fgmpc bag repair"),
        "{e}"
    );
    assert_eq!(Bag::recover(&dir).unwrap().message_count(), 33);
    // Repair of the folder into a new folder writes metadata.yaml again.
    let fixed = root.join("fixed/");
    let report = repair(&dir, &fixed, WriterOptions::default()).unwrap();
    assert_eq!(report.messages, 33);
    assert_eq!(Bag::open(&fixed).unwrap().message_count(), 33);
    assert!(root.join("fixed/fixed_0.mcap").is_file());

    // Counts that disagree with the file.
    std::fs::write(
        &meta_path,
        good.replacen("message_count: 33", "message_count: 34", 1),
    )
    .unwrap();
    let e = error_text(&Bag::open(&dir).unwrap_err());
    assert!(
        e.contains("message_count 34, run_0.mcap holds 33 messages"),
        "{e}"
    );
    let per_topic = good
        .replacen("message_count: 30", "message_count: 29", 1)
        .replacen("message_count: 3\n", "message_count: 4\n", 1);
    assert_ne!(per_topic, good);
    std::fs::write(&meta_path, per_topic).unwrap();
    let e = error_text(&Bag::open(&dir).unwrap_err());
    assert!(e.contains("topic counts"), "{e}");

    // A field the reader needs, a version it does not know, a missing file, two files.
    for (from, to, want) in [
        (
            "storage_identifier: mcap",
            "storage_identifier: sqlite3",
            "storage_identifier",
        ),
        ("version: 8", "version: 10", "field version is 10"),
        ("  message_count: 33\n", "", "message_count is missing"),
        (
            "- \"run_0.mcap\"\n  files",
            "- \"gone_0.mcap\"\n  files",
            "\"gone_0.mcap\", which is missing",
        ),
        (
            "- \"run_0.mcap\"\n  files",
            "- \"run_0.mcap\"\n    - \"run_1.mcap\"\n  files",
            "lists 2 files",
        ),
    ] {
        let bad = good.replacen(from, to, 1);
        assert_ne!(bad, good, "{from}");
        std::fs::write(&meta_path, bad).unwrap();
        let e = Bag::open(&dir).unwrap_err();
        assert!(matches!(e, BagError::Folder { .. }), "{e}");
        let text = error_text(&e);
        assert!(
            text.contains(want) && text.contains("bag folder"),
            "{from}: {text}"
        );
    }
    std::fs::write(&meta_path, "rosbag2_bagfile_information: [").unwrap();
    assert!(error_text(&Bag::open(&dir).unwrap_err()).contains("not YAML"));

    // A folder with neither metadata.yaml nor a bag.
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = error_text(&Bag::open(&empty).unwrap_err());
    assert!(e.contains("no metadata.yaml and no .mcap file"), "{e}");
    assert!(Bag::recover(&empty).is_err());
    let _ = std::fs::remove_dir_all(&root);
}
