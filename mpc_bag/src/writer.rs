//! The bag writer: rosbag2-valid MCAP (method §6), deterministic and crash-safe.
//!
//! Chunks are closed by this writer, not by the `mcap` crate: a chunk ends once it holds
//! [`WriterOptions::chunk_size`] bytes of records or spans [`WriterOptions::chunk_duration_ns`]
//! of log time, and is then written whole and the file flushed. The `mcap` writer is run with
//! seeking disabled, so it assembles each chunk in memory: the file never holds a half-written
//! chunk except while one is being written, and a recorder killed at any moment leaves a file
//! whose complete chunks [`crate::Bag::recover`] and [`crate::repair`] can read.
//!
//! Bytes are deterministic for the same input: the library string is fixed, zstd runs
//! single-threaded, ids are assigned in call order, and nothing reads a clock.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use mcap::records::MessageHeader;

use crate::error::BagError;

/// The library string of the MCAP header: fixed, so identical runs give identical bytes.
pub const LIBRARY: &str = concat!("fgmpc-mpc_bag/", env!("CARGO_PKG_VERSION"));

/// rosbag2 metadata format version written in `serialized_metadata` (Iron and later read it;
/// version 8 keeps `offered_qos_profiles` as the same YAML string the channels carry).
pub const ROSBAG2_METADATA_VERSION: u32 = 8;

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// zstd (default level, single-threaded).
    Zstd,
    /// lz4 frames.
    Lz4,
}

/// How a bag is written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriterOptions {
    /// Chunk compression; zstd by default.
    pub compression: Compression,
    /// A chunk is closed (written and flushed) once its uncompressed records reach this many
    /// bytes. Default 256 KiB.
    pub chunk_size: u64,
    /// A chunk is also closed once its messages span this much log time, so a slow recording
    /// reaches the disk regularly. Default 1 s; `None` closes on size only.
    pub chunk_duration_ns: Option<u64>,
    /// The MCAP header library string. Default [`LIBRARY`].
    pub library: String,
    /// The file name recorded in `relative_file_paths` / `files` of the rosbag2 metadata.
    /// `None`: the file name of the path given to [`BagWriter::create`] (or `bag.mcap` for
    /// [`BagWriter::new`]). Set it to keep bytes identical across different output names.
    pub file_name: Option<String>,
    /// `ros_distro` of the rosbag2 metadata. Default empty: no ROS distribution wrote the bag.
    pub ros_distro: String,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            chunk_size: 256 * 1024,
            chunk_duration_ns: Some(1_000_000_000),
            library: LIBRARY.to_owned(),
            file_name: None,
            ros_distro: String::new(),
        }
    }
}

/// A topic to record: everything a bag needs to know about it, supplied by the caller (this
/// crate does not know any message type).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSpec {
    /// Topic name with its leading slash, e.g. `/ph/reference`.
    pub topic: String,
    /// ROS type name `pkg/msg/Type`, e.g. `std_msgs/msg/Float64`.
    pub type_name: String,
    /// Full `ros2msg` schema: the `.msg` text and its dependencies (see [`crate::ros2msg_schema`]).
    pub schema_text: String,
    /// rosbag2 `offered_qos_profiles` YAML (see [`crate::Qos`]).
    pub offered_qos_profiles: String,
}

/// Handle of a topic added to a [`BagWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ChannelId(u16);

impl ChannelId {
    /// The MCAP channel id.
    pub fn id(self) -> u16 {
        self.0
    }
}

#[derive(Debug)]
struct ChannelState {
    spec: TopicSpec,
    count: u64,
    next_sequence: u32,
}

/// Size of a Message record without its data: opcode, length, channel id, sequence, two times.
const MESSAGE_RECORD_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// Writes a rosbag2-valid MCAP bag. Call [`BagWriter::finish`] at the end; dropping an
/// unfinished writer finishes it too, ignoring errors.
pub struct BagWriter<W: Write + Seek> {
    mcap: Option<mcap::Writer<W>>,
    options: WriterOptions,
    file_name: String,
    schemas: BTreeMap<String, (u16, String)>,
    channels: Vec<ChannelState>,
    /// Index into `channels` by MCAP channel id, and the topics taken: lookups stay logarithmic
    /// when a bag being repaired has thousands of channels.
    channel_index: BTreeMap<u16, usize>,
    topics: BTreeSet<String>,
    chunk_bytes: u64,
    chunk_first_log_time: Option<u64>,
    bounds: Option<(u64, u64)>,
    /// The bag folder whose `metadata.yaml` is written at finish (`None`: a bare MCAP file).
    folder: Option<std::path::PathBuf>,
}

impl BagWriter<BufWriter<File>> {
    /// Creates (truncates) a bag file, and its directory if that is missing.
    ///
    /// A folder path (ending in `/` or an existing directory, see [`crate::is_folder_path`])
    /// makes a rosbag2 bag folder instead: the folder (created if missing), the MCAP file
    /// `<folder name>_0.mcap` in it ([`WriterOptions::file_name`] if set), and at finish
    /// `metadata.yaml` with the same rosbag2 metadata as the file's `rosbag2` record (see the
    /// crate's `folder` docs).
    ///
    /// # Errors
    /// [`BagError::Io`] if the file cannot be created, [`BagError::Mcap`] if the header cannot
    /// be written, [`BagError::Folder`] for a folder path without a folder name (`/`).
    pub fn create(path: impl AsRef<Path>, options: WriterOptions) -> Result<Self, BagError> {
        let path = path.as_ref();
        if crate::folder::is_folder_path(path) {
            let name = match &options.file_name {
                Some(n) => n.clone(),
                None => crate::folder::folder_file_name(path)?,
            };
            std::fs::create_dir_all(path)
                .map_err(|e| BagError::io(format!("creating directory {}", path.display()), e))?;
            let file_path = path.join(&name);
            let file = File::create(&file_path)
                .map_err(|e| BagError::io(format!("creating {}", file_path.display()), e))?;
            let mut writer = Self::with_file_name(BufWriter::new(file), options, name)?;
            writer.folder = Some(path.to_path_buf());
            return Ok(writer);
        }
        // Like `ros2 bag record -o`, a missing output directory is created.
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| BagError::io(format!("creating directory {}", dir.display()), e))?;
        }
        let file = File::create(path)
            .map_err(|e| BagError::io(format!("creating {}", path.display()), e))?;
        let name = options.file_name.clone().unwrap_or_else(|| {
            path.file_name().map_or_else(
                || "bag.mcap".to_owned(),
                |n| n.to_string_lossy().into_owned(),
            )
        });
        Self::with_file_name(BufWriter::new(file), options, name)
    }
}

impl<W: Write + Seek> BagWriter<W> {
    /// Writes a bag to any seekable writer (e.g. a `Cursor<Vec<u8>>`).
    ///
    /// # Errors
    /// [`BagError::Mcap`] if the header cannot be written.
    pub fn new(writer: W, options: WriterOptions) -> Result<Self, BagError> {
        let name = options
            .file_name
            .clone()
            .unwrap_or_else(|| "bag.mcap".to_owned());
        Self::with_file_name(writer, options, name)
    }

    fn with_file_name(
        writer: W,
        options: WriterOptions,
        file_name: String,
    ) -> Result<Self, BagError> {
        let compression = match options.compression {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        };
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(options.library.clone())
            .compression(compression)
            // Chunks are closed by `write`, see the module docs.
            .chunk_size(None)
            .disable_seeking(true)
            .compression_threads(0)
            .create(writer)?;
        Ok(Self {
            mcap: Some(mcap),
            options,
            file_name,
            schemas: BTreeMap::new(),
            channels: Vec::new(),
            channel_index: BTreeMap::new(),
            topics: BTreeSet::new(),
            chunk_bytes: 0,
            chunk_first_log_time: None,
            bounds: None,
            folder: None,
        })
    }

    fn mcap(&mut self) -> Result<&mut mcap::Writer<W>, BagError> {
        self.mcap
            .as_mut()
            .ok_or_else(|| BagError::InvalidInput("the bag is already finished".into()))
    }

    /// Adds a topic. Its type's schema is written once per type name.
    ///
    /// # Errors
    /// [`BagError::InvalidInput`] for a topic added twice, a malformed topic or type name, or a
    /// type name given with two different schema texts.
    pub fn add_topic(&mut self, spec: &TopicSpec) -> Result<ChannelId, BagError> {
        check_topic(&spec.topic)?;
        check_type_name(&spec.type_name)?;
        if self.topics.contains(&spec.topic) {
            return Err(BagError::InvalidInput(format!(
                "topic {} added twice",
                spec.topic
            )));
        }
        let schema_id = match self.schemas.get(&spec.type_name) {
            Some((_, text)) if *text != spec.schema_text => {
                return Err(BagError::InvalidInput(format!(
                    "type {} given with two different schema texts (topic {})",
                    spec.type_name, spec.topic
                )))
            }
            Some((id, _)) => *id,
            None => {
                let id = self.mcap()?.add_schema(
                    &spec.type_name,
                    "ros2msg",
                    spec.schema_text.as_bytes(),
                )?;
                self.chunk_bytes += 32 + (spec.type_name.len() + spec.schema_text.len()) as u64;
                self.schemas
                    .insert(spec.type_name.clone(), (id, spec.schema_text.clone()));
                id
            }
        };
        let metadata = BTreeMap::from([(
            "offered_qos_profiles".to_owned(),
            spec.offered_qos_profiles.clone(),
        )]);
        let mcap_id = self
            .mcap()?
            .add_channel(schema_id, &spec.topic, "cdr", &metadata)?;
        self.chunk_bytes += 64 + (spec.topic.len() + spec.offered_qos_profiles.len()) as u64;
        self.topics.insert(spec.topic.clone());
        self.channel_index.insert(mcap_id, self.channels.len());
        self.channels.push(ChannelState {
            spec: spec.clone(),
            count: 0,
            next_sequence: 1,
        });
        Ok(ChannelId(mcap_id))
    }

    /// Writes one message: CDR bytes with their 4-byte encapsulation header, receive time
    /// (`log_time`) and send time (`publish_time`) in ns. Sequence numbers count per topic from 1.
    ///
    /// # Errors
    /// [`BagError::InvalidInput`] for an unknown channel or data without a CDR header;
    /// [`BagError::Mcap`] if writing fails.
    pub fn write(
        &mut self,
        channel: ChannelId,
        log_time: u64,
        publish_time: u64,
        cdr: &[u8],
    ) -> Result<(), BagError> {
        let sequence = self.state(channel)?.next_sequence;
        self.write_with_sequence(channel, sequence, log_time, publish_time, cdr)
    }

    fn state(&mut self, channel: ChannelId) -> Result<&mut ChannelState, BagError> {
        self.channel_index
            .get(&channel.0)
            .and_then(|&i| self.channels.get_mut(i))
            .ok_or_else(|| BagError::InvalidInput(format!("unknown channel id {}", channel.0)))
    }

    pub(crate) fn write_with_sequence(
        &mut self,
        channel: ChannelId,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        cdr: &[u8],
    ) -> Result<(), BagError> {
        check_cdr(cdr).map_err(|reason| {
            let topic = self
                .channel_index
                .get(&channel.0)
                .and_then(|&i| self.channels.get(i))
                .map_or("?", |c| c.spec.topic.as_str());
            BagError::InvalidInput(format!("message on {topic}: {reason}"))
        })?;
        let state = self.state(channel)?;
        state.count += 1;
        state.next_sequence = sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel.0,
            sequence,
            log_time,
            publish_time,
        };
        self.mcap()?.write_to_known_channel(&header, cdr)?;
        self.bounds = Some(match self.bounds {
            None => (log_time, log_time),
            Some((lo, hi)) => (lo.min(log_time), hi.max(log_time)),
        });
        self.chunk_bytes += MESSAGE_RECORD_OVERHEAD + cdr.len() as u64;
        let first = *self.chunk_first_log_time.get_or_insert(log_time);
        let span_reached = self
            .options
            .chunk_duration_ns
            .is_some_and(|d| log_time.saturating_sub(first) >= d);
        if self.chunk_bytes >= self.options.chunk_size || span_reached {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the current chunk (if any), writes it and flushes the output. Everything written
    /// so far is then readable by [`crate::Bag::recover`] even if the process dies.
    ///
    /// # Errors
    /// [`BagError::Mcap`] if writing fails.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.mcap()?.flush()?;
        self.chunk_bytes = 0;
        self.chunk_first_log_time = None;
        Ok(())
    }

    /// Adds a metadata record (e.g. the controller configuration under the name `fgmpc`). It is
    /// written at once, after closing the current chunk.
    ///
    /// # Errors
    /// [`BagError::InvalidInput`] for the name `rosbag2` (the writer owns that record);
    /// [`BagError::Mcap`] if writing fails.
    pub fn add_metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), BagError> {
        if name == "rosbag2" {
            return Err(BagError::InvalidInput(
                "metadata name \"rosbag2\" is reserved: the writer adds it at finish".into(),
            ));
        }
        self.mcap()?.write_metadata(&mcap::records::Metadata {
            name: name.to_owned(),
            metadata: entries,
        })?;
        self.chunk_bytes = 0;
        self.chunk_first_log_time = None;
        Ok(())
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.channels.iter().map(|c| c.count).sum()
    }

    /// Finishes the bag: last chunk, the `rosbag2` metadata record, summary (schemas, channels,
    /// Statistics, indexes) and footer; then flushes the underlying writer and, for a bag
    /// folder, writes its `metadata.yaml`. Returns the underlying writer.
    ///
    /// # Errors
    /// [`BagError::Mcap`] if writing fails, [`BagError::Io`] if flushing or writing
    /// `metadata.yaml` fails.
    pub fn finish(mut self) -> Result<W, BagError> {
        self.close()
    }

    /// Whether this writer makes a bag folder (its `metadata.yaml` is written at finish).
    pub fn folder(&self) -> Option<&Path> {
        self.folder.as_deref()
    }

    fn close(&mut self) -> Result<W, BagError> {
        self.finish_in_place()?;
        let yaml = self.rosbag2_yaml();
        let mcap = self
            .mcap
            .take()
            .ok_or_else(|| BagError::InvalidInput("the bag is already finished".into()))?;
        let mut out = mcap.into_inner();
        // The MCAP file is whole on disk before metadata.yaml says it is.
        out.flush()
            .map_err(|e| BagError::io(format!("writing {}", self.file_name), e))?;
        if let Some(dir) = &self.folder {
            crate::folder::write_metadata_file(dir, &yaml)?;
        }
        Ok(out)
    }

    fn finish_in_place(&mut self) -> Result<(), BagError> {
        let yaml = self.rosbag2_yaml();
        let mcap = self.mcap()?;
        mcap.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".to_owned(),
            metadata: BTreeMap::from([("serialized_metadata".to_owned(), yaml)]),
        })?;
        mcap.finish()?;
        Ok(())
    }

    /// The rosbag2 `serialized_metadata` YAML (format version 8), every string double-quoted.
    fn rosbag2_yaml(&self) -> String {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let duration = end - start;
        let count = self.message_count();
        let name = yaml_str(&self.file_name);
        let mut y = String::new();
        y.push_str(&format!("version: {ROSBAG2_METADATA_VERSION}\n"));
        y.push_str("storage_identifier: mcap\n");
        y.push_str(&format!("duration:\n  nanoseconds: {duration}\n"));
        y.push_str(&format!(
            "starting_time:\n  nanoseconds_since_epoch: {start}\n"
        ));
        y.push_str(&format!("message_count: {count}\n"));
        if self.channels.is_empty() {
            y.push_str("topics_with_message_count: []\n");
        } else {
            y.push_str("topics_with_message_count:\n");
        }
        for c in &self.channels {
            y.push_str("  - topic_metadata:\n");
            y.push_str(&format!("      name: {}\n", yaml_str(&c.spec.topic)));
            y.push_str(&format!("      type: {}\n", yaml_str(&c.spec.type_name)));
            y.push_str("      serialization_format: cdr\n");
            y.push_str(&format!(
                "      offered_qos_profiles: {}\n",
                yaml_str(&c.spec.offered_qos_profiles)
            ));
            y.push_str("      type_description_hash: \"\"\n");
            y.push_str(&format!("    message_count: {}\n", c.count));
        }
        y.push_str("compression_format: \"\"\n");
        y.push_str("compression_mode: \"\"\n");
        y.push_str(&format!("relative_file_paths:\n  - {name}\n"));
        y.push_str(&format!("files:\n  - path: {name}\n"));
        y.push_str(&format!(
            "    starting_time:\n      nanoseconds_since_epoch: {start}\n"
        ));
        y.push_str(&format!("    duration:\n      nanoseconds: {duration}\n"));
        y.push_str(&format!("    message_count: {count}\n"));
        y.push_str("custom_data: ~\n");
        y.push_str(&format!(
            "ros_distro: {}\n",
            yaml_str(&self.options.ros_distro)
        ));
        y
    }
}

impl<W: Write + Seek> Drop for BagWriter<W> {
    fn drop(&mut self) {
        if self.mcap.is_some() {
            let _ = self.close();
        }
    }
}

/// A YAML double-quoted scalar.
pub(crate) fn yaml_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if (c as u32) < 0x20 || c as u32 == 0x7f => {
                out.push_str(&format!("\\x{:02x}", c as u32));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn check_topic(topic: &str) -> Result<(), BagError> {
    let ok = topic.starts_with('/')
        && topic.len() > 1
        && topic
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
        && !topic.contains("//")
        && !topic.ends_with('/');
    if ok {
        Ok(())
    } else {
        Err(BagError::InvalidInput(format!(
            "topic {topic:?} is not a fully qualified ROS topic name (e.g. /ph/state)"
        )))
    }
}

fn check_type_name(name: &str) -> Result<(), BagError> {
    let parts: Vec<&str> = name.split('/').collect();
    let ident = |s: &str| {
        !s.is_empty()
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && s.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
    };
    if parts.len() == 3 && parts[1] == "msg" && ident(parts[0]) && ident(parts[2]) {
        Ok(())
    } else {
        Err(BagError::InvalidInput(format!(
            "type name {name:?} is not of the form pkg/msg/Type"
        )))
    }
}

/// Checks for the CDR encapsulation header: 00 00 (big endian) or 00 01 (little endian), then
/// two option bytes.
fn check_cdr(data: &[u8]) -> Result<(), String> {
    match data {
        [0, 0 | 1, _, _, ..] => Ok(()),
        [a, b, _, _, ..] => Err(format!(
            "CDR encapsulation header {a:02x} {b:02x} is neither 00 00 (CDR_BE) nor 00 01 (CDR_LE)"
        )),
        _ => Err(format!(
            "{} bytes, less than the 4-byte CDR encapsulation header",
            data.len()
        )),
    }
}
