//! rosbag2 bag folders: a directory with `metadata.yaml` beside its MCAP file, as
//! `ros2 bag record -o DIR` writes it (`DIR/metadata.yaml`, `DIR/DIR_0.mcap`).
//!
//! Writing ([`crate::BagWriter::create`] on a folder path, see [`is_folder_path`]): the MCAP
//! file is `<folder name>_0.mcap` and `metadata.yaml` is written when the bag is finished, from
//! the real counts, with the same rosbag2 metadata (version
//! [`crate::ROSBAG2_METADATA_VERSION`]) as the MCAP's `rosbag2` record, under the key
//! `rosbag2_bagfile_information`. Like rosbag2, nothing writes `metadata.yaml` before the end: a
//! folder without one is an unfinished recording (the recorder was killed), whose MCAP file
//! [`crate::Bag::recover`] reads and [`crate::repair`] rewrites, into a new folder with its
//! `metadata.yaml` when the output is a folder path.
//!
//! Reading ([`crate::Bag::open`] and [`crate::Bag::recover`] on a directory, [`locate`]): the
//! strict reader needs `metadata.yaml` (versions 1 to 9), storage `mcap`, no file or message
//! compression (MCAP chunk compression is the storage's own), exactly one file (fgmpc does not
//! read split bags), that file present, and its message counts (in all and per topic) equal to
//! those `metadata.yaml` gives. The lenient reader takes the file `metadata.yaml` names, or
//! without a usable `metadata.yaml` the folder's only `.mcap` file.

use std::path::{Path, PathBuf};

use crate::error::BagError;

/// The name of a bag folder's metadata file.
pub const METADATA_FILE: &str = "metadata.yaml";

/// The newest rosbag2 metadata version the reader accepts (Rolling's; version 9 writes
/// `offered_qos_profiles` as a YAML list with named enums, which the reader does not need).
pub const MAX_METADATA_VERSION: u64 = 9;

/// Whether an output path names a bag folder: it ends with a path separator (`out/run/`) or is
/// an existing directory. Any other path is a single MCAP file.
pub fn is_folder_path(path: &Path) -> bool {
    let text = path.as_os_str().to_string_lossy();
    text.ends_with('/') || text.ends_with(std::path::MAIN_SEPARATOR) || path.is_dir()
}

/// The MCAP file name of a bag folder: `<folder name>_0.mcap`, as `ros2 bag record -o DIR` names
/// its first file.
///
/// # Errors
/// [`BagError::Folder`] for a path without a last component that names a folder (`/`, `..`).
pub fn folder_file_name(dir: &Path) -> Result<String, BagError> {
    let name = match dir.file_name() {
        Some(n) => Some(n.to_owned()),
        // `.` and the like: the name of the folder they resolve to.
        None => std::fs::canonicalize(dir)
            .ok()
            .and_then(|d| d.file_name().map(ToOwned::to_owned)),
    };
    let name = name.ok_or_else(|| {
        folder_error(
            dir,
            "the path has no folder name to derive the MCAP file name <name>_0.mcap from; \
             name the bag folder (e.g. out/run/)",
        )
    })?;
    Ok(format!("{}_0.mcap", name.to_string_lossy()))
}

/// What a folder's `metadata.yaml` says (the fields the reader uses).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FolderMetadata {
    /// `version`.
    pub version: u64,
    /// `storage_identifier` (`mcap`).
    pub storage_identifier: String,
    /// `relative_file_paths`, as written.
    pub relative_file_paths: Vec<String>,
    /// `message_count`.
    pub message_count: u64,
    /// `topics_with_message_count`: (name, type, message_count), in file order.
    pub topics: Vec<(String, String, u64)>,
    /// `ros_distro` (version 8 and later; empty otherwise).
    pub ros_distro: String,
}

/// Where a bag path leads: the MCAP file to read, and for a folder its metadata.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagLocation {
    /// The MCAP file.
    pub file: PathBuf,
    /// The folder and its `metadata.yaml`, for a bag folder (`None` for a bare `.mcap` path, and
    /// for a folder without a usable `metadata.yaml` found by [`locate_lenient`]).
    pub folder: Option<(PathBuf, FolderMetadata)>,
}

pub(crate) fn folder_error(dir: &Path, reason: impl Into<String>) -> BagError {
    BagError::Folder {
        dir: dir.display().to_string(),
        reason: reason.into(),
    }
}

/// The `.mcap` files directly in `dir`, sorted.
fn mcap_files(dir: &Path) -> Result<Vec<PathBuf>, BagError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| BagError::io(format!("reading {}", dir.display()), e))?;
    let mut files = vec![];
    for entry in entries {
        let entry = entry.map_err(|e| BagError::io(format!("reading {}", dir.display()), e))?;
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "mcap") && path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Reads and checks `dir/metadata.yaml`.
///
/// # Errors
/// [`BagError::Folder`] naming the field at fault: no `metadata.yaml` (with what the folder holds
/// instead), not YAML, a missing or mistyped field, a version above
/// [`MAX_METADATA_VERSION`], a storage other than `mcap`, file or message compression.
pub fn read_metadata(dir: &Path) -> Result<FolderMetadata, BagError> {
    let path = dir.join(METADATA_FILE);
    if !path.is_file() {
        let files = mcap_files(dir)?;
        return Err(folder_error(
            dir,
            match files.as_slice() {
                [] => format!("no {METADATA_FILE} and no .mcap file: not a rosbag2 bag folder"),
                [file] => format!(
                    "no {METADATA_FILE} beside {}: an unfinished recording (the recorder was \
                     killed before it could write it)? `fgmpc bag info` shows its readable part, \
                     `fgmpc bag repair {} -o FIXED/` rewrites it as a complete bag folder",
                    file.file_name().unwrap_or_default().to_string_lossy(),
                    dir.display()
                ),
                many => format!(
                    "no {METADATA_FILE}, and {} .mcap files: not a bag fgmpc can read",
                    many.len()
                ),
            },
        ));
    }
    let text = std::fs::read_to_string(&path)
        .map_err(|e| BagError::io(format!("reading {}", path.display()), e))?;
    parse_metadata(&text).map_err(|reason| folder_error(dir, format!("{METADATA_FILE}: {reason}")))
}

/// Parses the text of a `metadata.yaml`; the error names the field.
fn parse_metadata(text: &str) -> Result<FolderMetadata, String> {
    use serde_yaml::Value;
    let doc: Value = serde_yaml::from_str(text).map_err(|e| format!("not YAML: {e}"))?;
    const ROOT: &str = "rosbag2_bagfile_information";
    let info = doc
        .get(ROOT)
        .ok_or_else(|| format!("no key {ROOT}"))?
        .as_mapping()
        .ok_or_else(|| format!("{ROOT} is not a mapping"))?;
    let field = |name: &str| -> Result<&Value, String> {
        info.get(name)
            .ok_or_else(|| format!("field {ROOT}.{name} is missing"))
    };
    let uint = |v: &Value, name: &str| -> Result<u64, String> {
        v.as_u64()
            .ok_or_else(|| format!("field {name} is not a non-negative integer: {v:?}"))
    };
    let string = |v: &Value, name: &str| -> Result<String, String> {
        match v {
            Value::String(s) => Ok(s.clone()),
            Value::Null => Ok(String::new()),
            other => Err(format!("field {name} is not a string: {other:?}")),
        }
    };
    let version = uint(field("version")?, "version")?;
    if version == 0 || version > MAX_METADATA_VERSION {
        return Err(format!(
            "field version is {version}: fgmpc reads rosbag2 metadata versions 1 to \
             {MAX_METADATA_VERSION}"
        ));
    }
    let storage_identifier = string(field("storage_identifier")?, "storage_identifier")?;
    if storage_identifier != "mcap" {
        return Err(format!(
            "field storage_identifier is {storage_identifier:?}: fgmpc reads MCAP bags only \
             (`ros2 bag convert` writes one)"
        ));
    }
    let message_count = uint(field("message_count")?, "message_count")?;
    for key in ["compression_mode", "compression_format"] {
        let value = match info.get(key) {
            Some(v) => string(v, key)?,
            None => String::new(),
        };
        if key == "compression_mode" && !matches!(value.to_lowercase().as_str(), "" | "none") {
            return Err(format!(
                "field compression_mode is {value:?}: fgmpc reads uncompressed bag files only \
                 (MCAP chunk compression is fine; `ros2 bag convert` can decompress)"
            ));
        }
    }
    let paths = field("relative_file_paths")?
        .as_sequence()
        .ok_or("field relative_file_paths is not a list")?;
    let relative_file_paths = paths
        .iter()
        .enumerate()
        .map(|(i, v)| string(v, &format!("relative_file_paths[{i}]")))
        .collect::<Result<Vec<_>, _>>()?;
    let topics_field = field("topics_with_message_count")?;
    let topic_list = match topics_field {
        Value::Null => vec![],
        v => v
            .as_sequence()
            .ok_or("field topics_with_message_count is not a list")?
            .clone(),
    };
    let mut topics = vec![];
    for (i, t) in topic_list.iter().enumerate() {
        let at = format!("topics_with_message_count[{i}]");
        let meta = t
            .get("topic_metadata")
            .ok_or_else(|| format!("field {at}.topic_metadata is missing"))?;
        let get = |k: &str| -> Result<String, String> {
            let v = meta
                .get(k)
                .ok_or_else(|| format!("field {at}.topic_metadata.{k} is missing"))?;
            string(v, &format!("{at}.topic_metadata.{k}"))
        };
        let name = get("name")?;
        let type_name = get("type")?;
        let format = get("serialization_format")?;
        if format != "cdr" {
            return Err(format!(
                "field {at}.topic_metadata.serialization_format is {format:?} (topic {name}): \
                 fgmpc reads cdr only"
            ));
        }
        let count = uint(
            t.get("message_count")
                .ok_or_else(|| format!("field {at}.message_count is missing"))?,
            &format!("{at}.message_count"),
        )?;
        topics.push((name, type_name, count));
    }
    let ros_distro = match info.get("ros_distro") {
        Some(v) => string(v, "ros_distro")?,
        None => String::new(),
    };
    Ok(FolderMetadata {
        version,
        storage_identifier,
        relative_file_paths,
        message_count,
        topics,
        ros_distro,
    })
}

/// The one MCAP file `metadata` names in `dir`.
fn named_file(dir: &Path, metadata: &FolderMetadata) -> Result<PathBuf, BagError> {
    let [relative] = metadata.relative_file_paths.as_slice() else {
        return Err(folder_error(
            dir,
            format!(
                "{METADATA_FILE}: field relative_file_paths lists {} files: fgmpc reads bags of \
                 exactly one file (a split bag can be merged with `ros2 bag convert`)",
                metadata.relative_file_paths.len()
            ),
        ));
    };
    // Versions before 4 gave the path with the folder in front; the file is in the folder.
    let name = Path::new(relative)
        .file_name()
        .ok_or_else(|| {
            folder_error(
                dir,
                format!("{METADATA_FILE}: relative_file_paths[0] {relative:?} names no file"),
            )
        })?
        .to_owned();
    let file = dir.join(name);
    if !file.is_file() {
        return Err(folder_error(
            dir,
            format!(
                "{METADATA_FILE} names the file {relative:?}, which is missing from the folder"
            ),
        ));
    }
    Ok(file)
}

/// Where the strict reader finds a bag: `path` itself unless it is a directory; for a directory,
/// the file its `metadata.yaml` names.
///
/// # Errors
/// For a directory: as [`read_metadata`], more than one file, the file missing.
pub fn locate(path: &Path) -> Result<BagLocation, BagError> {
    if !path.is_dir() {
        return Ok(BagLocation {
            file: path.to_path_buf(),
            folder: None,
        });
    }
    let metadata = read_metadata(path)?;
    let file = named_file(path, &metadata)?;
    Ok(BagLocation {
        file,
        folder: Some((path.to_path_buf(), metadata)),
    })
}

/// Where the lenient reader finds a bag: as [`locate`], but for a folder without a usable
/// `metadata.yaml` (an unfinished recording), its only `.mcap` file.
///
/// # Errors
/// For a directory that has neither a usable `metadata.yaml` nor exactly one `.mcap` file.
pub fn locate_lenient(path: &Path) -> Result<BagLocation, BagError> {
    match locate(path) {
        Ok(found) => Ok(found),
        Err(strict) if path.is_dir() => match mcap_files(path)?.as_slice() {
            [file] => Ok(BagLocation {
                file: file.clone(),
                folder: None,
            }),
            _ => Err(strict),
        },
        Err(e) => Err(e),
    }
}

/// Checks that a bag read from a folder holds what its `metadata.yaml` says: the message count,
/// and the count of every topic (topics without messages are left out on both sides: rosbag2
/// lists a topic it subscribed to even when nothing arrived).
pub(crate) fn check_counts(
    dir: &Path,
    metadata: &FolderMetadata,
    file: &Path,
    bag: &crate::Bag,
) -> Result<(), BagError> {
    let name = file.file_name().unwrap_or_default().to_string_lossy();
    if metadata.message_count != bag.message_count() {
        return Err(folder_error(
            dir,
            format!(
                "{METADATA_FILE} gives message_count {}, {name} holds {} messages (a stale \
                 {METADATA_FILE}? `fgmpc bag repair {} -o FIXED/` writes a consistent folder)",
                metadata.message_count,
                bag.message_count(),
                dir.display()
            ),
        ));
    }
    let mut said = std::collections::BTreeMap::<&str, u64>::new();
    for (topic, _, n) in &metadata.topics {
        *said.entry(topic.as_str()).or_default() += n;
    }
    let mut held = std::collections::BTreeMap::<&str, u64>::new();
    for c in bag.channels() {
        *held.entry(c.topic.as_str()).or_default() += c.message_count;
    }
    said.retain(|_, n| *n > 0);
    held.retain(|_, n| *n > 0);
    if said != held {
        return Err(folder_error(
            dir,
            format!("{METADATA_FILE} gives the topic counts {said:?}, {name} holds {held:?}"),
        ));
    }
    Ok(())
}

/// The text of a folder's `metadata.yaml` for the rosbag2 metadata YAML `inner` (what the MCAP's
/// `rosbag2` record holds): `inner` under the key `rosbag2_bagfile_information`.
pub fn metadata_file_text(inner: &str) -> String {
    let mut out = String::from("rosbag2_bagfile_information:\n");
    for line in inner.lines() {
        if !line.is_empty() {
            out.push_str("  ");
            out.push_str(line);
        }
        out.push('\n');
    }
    out
}

/// Writes `dir/metadata.yaml` through a temporary file renamed into place, so a reader sees the
/// old file or the new one, never half of one.
pub(crate) fn write_metadata_file(dir: &Path, inner: &str) -> Result<(), BagError> {
    let path = dir.join(METADATA_FILE);
    let tmp = dir.join(format!(".{METADATA_FILE}.tmp"));
    std::fs::write(&tmp, metadata_file_text(inner))
        .map_err(|e| BagError::io(format!("writing {}", tmp.display()), e))?;
    std::fs::rename(&tmp, &path).map_err(|e| {
        BagError::io(
            format!("renaming {} to {}", tmp.display(), path.display()),
            e,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "rosbag2_bagfile_information:
  version: 8
  storage_identifier: mcap
  duration:
    nanoseconds: 5
  starting_time:
    nanoseconds_since_epoch: 1
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: \"\"
        type_description_hash: \"\"
      message_count: 3
  compression_format: \"\"
  compression_mode: \"\"
  relative_file_paths:
    - run_0.mcap
  files: []
  custom_data: ~
  ros_distro: jazzy
";

    #[test]
    fn metadata_parses_and_names_bad_fields() {
        let m = parse_metadata(GOOD).unwrap();
        assert_eq!(m.version, 8);
        assert_eq!(m.relative_file_paths, ["run_0.mcap"]);
        assert_eq!(
            m.topics,
            [("/clock".into(), "rosgraph_msgs/msg/Clock".into(), 3)]
        );
        assert_eq!(m.ros_distro, "jazzy");
        for (from, to, field) in [
            ("version: 8", "version: 10", "field version is 10"),
            (
                "storage_identifier: mcap",
                "storage_identifier: sqlite3",
                "storage_identifier",
            ),
            (
                "message_count: 3\n  topics",
                "message_count: -3\n  topics",
                "message_count",
            ),
            (
                "compression_mode: \"\"",
                "compression_mode: file",
                "compression_mode",
            ),
            (
                "serialization_format: cdr",
                "serialization_format: json",
                "serialization_format",
            ),
            (
                "        name: /clock\n",
                "",
                "topics_with_message_count[0].topic_metadata.name",
            ),
            (
                "  relative_file_paths:\n    - run_0.mcap\n",
                "",
                "relative_file_paths",
            ),
        ] {
            let bad = GOOD.replacen(from, to, 1);
            assert_ne!(bad, GOOD, "{from}");
            let e = parse_metadata(&bad).unwrap_err();
            assert!(e.contains(field), "{from} -> {to}: {e}");
        }
        assert!(parse_metadata("version: [")
            .unwrap_err()
            .contains("not YAML"));
        assert!(parse_metadata("a: 1")
            .unwrap_err()
            .contains("rosbag2_bagfile_information"));
    }

    #[test]
    fn folder_paths_and_file_names() {
        assert!(is_folder_path(Path::new("out/run/")));
        assert!(!is_folder_path(Path::new("out/run.mcap")));
        assert!(is_folder_path(&std::env::temp_dir()));
        assert_eq!(
            folder_file_name(Path::new("out/run/")).unwrap(),
            "run_0.mcap"
        );
        assert!(folder_file_name(Path::new("/")).is_err());
    }

    #[test]
    fn the_file_text_nests_the_inner_yaml() {
        let inner =
            "version: 8\ntopics_with_message_count:\n  - topic_metadata:\n      name: \"/a\"\n";
        let text = metadata_file_text(inner);
        let doc: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
        let again: serde_yaml::Value = serde_yaml::from_str(inner).unwrap();
        assert_eq!(doc["rosbag2_bagfile_information"], again);
    }
}
