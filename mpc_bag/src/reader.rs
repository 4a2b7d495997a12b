//! Reading bags: a strict reader that validates the whole file, and a lenient one that recovers
//! the complete part of a damaged or unfinished file.
//!
//! The reader loads the file into memory and scans every record linearly from the start (our bags
//! are a few MB). It checks framing, every CRC stored in the file (chunk data, data section,
//! summary section), decompresses every chunk, and checks that the file is a ROS 2 bag (profile
//! `ros2`, `ros2msg` schemas, `cdr` channels). Errors name the record kind and byte offset.
//!
//! Its work is linear in the file and in what the file decompresses to, and what a file may
//! decompress to is bounded ([`ReadLimits`]): one chunk, and all chunks together relative to the
//! file size with an absolute cap, so a small hostile file cannot ask for gigabytes.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use crate::error::{BagError, Location, RecordKind};
use crate::parse::{frame, hex, Cur, Framed, MAGIC};

/// How much decompression a bag may ask of the reader. A chunk declares its decompressed size;
/// the reader refuses, before decompressing it, a chunk above
/// [`ReadLimits::max_chunk_uncompressed`] and a chunk that would bring the decompressed total of
/// the file above [`ReadLimits::total_for`] its size, with [`BagError::LimitExceeded`] naming the
/// limit and the chunk's offset. Memory and time of a read are then linear in that total.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Largest decompressed chunk. Default 1 GiB (the writer's chunks are a few hundred KiB).
    pub max_chunk_uncompressed: u64,
    /// The decompressed total may be this many times the file size... Default 256 (our bags
    /// decompress to 2–20 times their size).
    pub max_expansion: u64,
    /// ...but at least this many bytes, whatever the file size. Default 64 MiB.
    pub min_total_uncompressed: u64,
    /// ...and at most this many bytes, whatever the file size. Default 16 GiB.
    pub max_total_uncompressed: u64,
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self {
            max_chunk_uncompressed: 1 << 30,
            max_expansion: 256,
            min_total_uncompressed: 64 << 20,
            max_total_uncompressed: 16 << 30,
        }
    }
}

impl ReadLimits {
    /// No limits beyond what the machine has (for trusted files).
    pub const UNLIMITED: Self = Self {
        max_chunk_uncompressed: u64::MAX,
        max_expansion: u64::MAX,
        min_total_uncompressed: u64::MAX,
        max_total_uncompressed: u64::MAX,
    };

    /// The decompressed total allowed for a file of `file_size` bytes:
    /// `min(max_total, max(min_total, max_expansion · file_size))`.
    pub fn total_for(&self, file_size: u64) -> u64 {
        self.max_expansion
            .saturating_mul(file_size)
            .max(self.min_total_uncompressed)
            .min(self.max_total_uncompressed)
    }

    /// These limits with one total cap in bytes (`min_total_uncompressed` =
    /// `max_total_uncompressed` = `bytes`, expansion unlimited): what `--max-decompressed` sets.
    pub fn with_total(bytes: u64) -> Self {
        Self {
            max_expansion: u64::MAX,
            min_total_uncompressed: bytes,
            max_total_uncompressed: bytes,
            ..Self::default()
        }
    }
}

/// A schema record: one per message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schema {
    /// Schema id (non-zero).
    pub id: u16,
    /// The ROS type name, `pkg/msg/Type`.
    pub name: String,
    /// `ros2msg` (or `ros2idl`).
    pub encoding: String,
    /// The message definition text, dependencies included.
    pub data: Vec<u8>,
}

impl Schema {
    /// The definition as text, if it is UTF-8.
    pub fn text(&self) -> Option<&str> {
        std::str::from_utf8(&self.data).ok()
    }
}

/// A channel record: one per topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// Channel id.
    pub id: u16,
    /// Id of its schema.
    pub schema_id: u16,
    /// Topic name, e.g. `/quadrotor/state`.
    pub topic: String,
    /// The ROS type name (its schema's name).
    pub type_name: String,
    /// `cdr`.
    pub message_encoding: String,
    /// Channel metadata (`offered_qos_profiles`, ...).
    pub metadata: BTreeMap<String, String>,
    /// Messages read on this channel.
    pub message_count: u64,
}

impl Channel {
    /// The `offered_qos_profiles` YAML of the channel, if present.
    pub fn offered_qos_profiles(&self) -> Option<&str> {
        self.metadata
            .get("offered_qos_profiles")
            .map(String::as_str)
    }
}

/// A metadata record: a name and string pairs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Metadata {
    /// Record name, e.g. `rosbag2` or `fgmpc`.
    pub name: String,
    /// The key/value pairs.
    pub entries: BTreeMap<String, String>,
    /// Byte offset of the record in the file.
    pub offset: u64,
}

/// The Statistics record of the summary section.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Statistics {
    /// Messages in the file.
    pub message_count: u64,
    /// Schemas in the file.
    pub schema_count: u16,
    /// Channels in the file.
    pub channel_count: u32,
    /// Attachments in the file.
    pub attachment_count: u32,
    /// Metadata records in the file.
    pub metadata_count: u32,
    /// Chunks in the file.
    pub chunk_count: u32,
    /// Earliest message log time, ns.
    pub message_start_time: u64,
    /// Latest message log time, ns.
    pub message_end_time: u64,
    /// Messages per channel id.
    pub channel_message_counts: BTreeMap<u16, u64>,
}

/// One message as stored.
#[derive(Debug, Clone, PartialEq, Eq)]
struct StoredMessage {
    channel_id: u16,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// A message of a bag, borrowed from it.
#[derive(Debug, Clone, Copy)]
pub struct MessageRef<'a> {
    /// Its channel.
    pub channel: &'a Channel,
    /// Sequence number as recorded.
    pub sequence: u32,
    /// Receive time, ns.
    pub log_time: u64,
    /// Send time, ns.
    pub publish_time: u64,
    /// CDR bytes including the 4-byte encapsulation header.
    pub data: &'a [u8],
}

/// What the lenient reader left out of a damaged or unfinished file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovery {
    /// Byte offset where reading stopped (the first damaged or incomplete record, or the end of
    /// a file that lacks its footer).
    pub stopped_at: u64,
    /// Bytes from there to the end of the file that were not used.
    pub dropped_bytes: u64,
    /// What was wrong there, as the strict reader would have reported it.
    pub reason: String,
}

/// A bag read into memory: schemas, channels, metadata, statistics and all messages.
#[derive(Debug, Clone)]
pub struct Bag {
    profile: String,
    library: String,
    schemas: BTreeMap<u16, Schema>,
    channels: BTreeMap<u16, Channel>,
    metadata: Vec<Metadata>,
    statistics: Option<Statistics>,
    messages: Vec<StoredMessage>,
    chunk_count: u64,
    compressions: Vec<String>,
    file_size: u64,
    decompressed_bytes: u64,
    recovery: Option<Recovery>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    Strict,
    Lenient,
}

impl Bag {
    /// Opens a bag strictly: any damage, a missing footer or a non-ROS 2 file is an error.
    /// `path` is an MCAP file or a rosbag2 bag folder (a directory with `metadata.yaml`, see
    /// [`crate::locate`]); a folder's file must hold the counts its `metadata.yaml` gives.
    ///
    /// # Errors
    /// [`BagError`] naming what is wrong and where (record kind, byte offset; for a folder,
    /// [`BagError::Folder`] naming the `metadata.yaml` field).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::open_with(path, ReadLimits::default())
    }

    /// [`Bag::open`] with other [`ReadLimits`].
    ///
    /// # Errors
    /// As [`Bag::open`].
    pub fn open_with(path: impl AsRef<Path>, limits: ReadLimits) -> Result<Self, BagError> {
        let found = crate::folder::locate(path.as_ref())?;
        let bag = Self::from_bytes_with(&read_file(&found.file)?, limits)?;
        if let Some((dir, metadata)) = &found.folder {
            crate::folder::check_counts(dir, metadata, &found.file, &bag)?;
        }
        Ok(bag)
    }

    /// Opens a bag leniently: reads up to the first damaged or incomplete record (for a file
    /// whose recorder was killed: up to its last complete chunk) and says in
    /// [`Bag::recovery`] what was left out. Foreign (non-ROS 2) content is still an error.
    /// `path` is an MCAP file or a bag folder: the file its `metadata.yaml` names, or without
    /// one (an unfinished recording) the folder's only `.mcap` file ([`crate::locate_lenient`]).
    ///
    /// # Errors
    /// [`BagError`] when not even the start of the file is a ROS 2 MCAP bag.
    pub fn recover(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::recover_with(path, ReadLimits::default())
    }

    /// [`Bag::recover`] with other [`ReadLimits`].
    ///
    /// # Errors
    /// As [`Bag::recover`].
    pub fn recover_with(path: impl AsRef<Path>, limits: ReadLimits) -> Result<Self, BagError> {
        let found = crate::folder::locate_lenient(path.as_ref())?;
        Self::from_bytes_lenient_with(&read_file(&found.file)?, limits)
    }

    /// [`Bag::open`] on bytes in memory.
    ///
    /// # Errors
    /// As [`Bag::open`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, BagError> {
        scan(bytes, Mode::Strict, ReadLimits::default())
    }

    /// [`Bag::open_with`] on bytes in memory.
    ///
    /// # Errors
    /// As [`Bag::open`].
    pub fn from_bytes_with(bytes: &[u8], limits: ReadLimits) -> Result<Self, BagError> {
        scan(bytes, Mode::Strict, limits)
    }

    /// [`Bag::recover`] on bytes in memory.
    ///
    /// # Errors
    /// As [`Bag::recover`].
    pub fn from_bytes_lenient(bytes: &[u8]) -> Result<Self, BagError> {
        scan(bytes, Mode::Lenient, ReadLimits::default())
    }

    /// [`Bag::recover_with`] on bytes in memory.
    ///
    /// # Errors
    /// As [`Bag::recover`].
    pub fn from_bytes_lenient_with(bytes: &[u8], limits: ReadLimits) -> Result<Self, BagError> {
        scan(bytes, Mode::Lenient, limits)
    }

    /// Bytes the chunks of this bag decompressed to, all together (what
    /// [`ReadLimits::total_for`] bounds).
    pub fn decompressed_bytes(&self) -> u64 {
        self.decompressed_bytes
    }

    /// The header profile (`ros2`).
    pub fn profile(&self) -> &str {
        &self.profile
    }

    /// The header library string of the writer.
    pub fn library(&self) -> &str {
        &self.library
    }

    /// Schemas by id.
    pub fn schemas(&self) -> impl Iterator<Item = &Schema> {
        self.schemas.values()
    }

    /// A schema by id.
    pub fn schema(&self, id: u16) -> Option<&Schema> {
        self.schemas.get(&id)
    }

    /// Channels by id.
    pub fn channels(&self) -> impl Iterator<Item = &Channel> {
        self.channels.values()
    }

    /// The channel of a topic (the first, if a topic has several channels).
    pub fn channel_by_topic(&self, topic: &str) -> Option<&Channel> {
        self.channels.values().find(|c| c.topic == topic)
    }

    /// The channel of a topic that must exist with the given type.
    ///
    /// # Errors
    /// [`BagError::MissingTopic`] or [`BagError::TopicType`].
    pub fn require_topic(&self, topic: &str, type_name: &str) -> Result<&Channel, BagError> {
        let channel = self
            .channel_by_topic(topic)
            .ok_or_else(|| BagError::MissingTopic {
                topic: topic.to_owned(),
                available: self
                    .channels
                    .values()
                    .map(|c| c.topic.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })?;
        if channel.type_name != type_name {
            return Err(BagError::TopicType {
                topic: topic.to_owned(),
                expected: type_name.to_owned(),
                found: channel.type_name.clone(),
            });
        }
        Ok(channel)
    }

    /// Metadata records in file order (including `rosbag2`).
    pub fn metadata(&self) -> &[Metadata] {
        &self.metadata
    }

    /// The first metadata record with this name.
    pub fn metadata_named(&self, name: &str) -> Option<&Metadata> {
        self.metadata.iter().find(|m| m.name == name)
    }

    /// The `serialized_metadata` YAML of the `rosbag2` metadata record, if present.
    pub fn rosbag2_metadata(&self) -> Option<&str> {
        self.metadata_named("rosbag2")
            .and_then(|m| m.entries.get("serialized_metadata"))
            .map(String::as_str)
    }

    /// The Statistics record, if the file has one (a recovered file usually does not).
    pub fn statistics(&self) -> Option<&Statistics> {
        self.statistics.as_ref()
    }

    /// All messages, in log-time order (ties in file order).
    pub fn messages(&self) -> impl Iterator<Item = MessageRef<'_>> {
        self.messages.iter().filter_map(move |m| {
            let channel = self.channels.get(&m.channel_id)?;
            Some(MessageRef {
                channel,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: &m.data,
            })
        })
    }

    /// The messages of one topic, in log-time order.
    pub fn messages_on<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = MessageRef<'a>> {
        self.messages().filter(move |m| m.channel.topic == topic)
    }

    /// Number of messages.
    pub fn message_count(&self) -> u64 {
        self.messages.len() as u64
    }

    /// Earliest log time, ns (0 for a bag without messages).
    pub fn start_time(&self) -> u64 {
        self.messages.first().map_or(0, |m| m.log_time)
    }

    /// Latest log time, ns (0 for a bag without messages).
    pub fn end_time(&self) -> u64 {
        self.messages.last().map_or(0, |m| m.log_time)
    }

    /// Number of chunk records read.
    pub fn chunk_count(&self) -> u64 {
        self.chunk_count
    }

    /// The distinct chunk compressions used ("zstd", "lz4", "" for none).
    pub fn compressions(&self) -> &[String] {
        &self.compressions
    }

    /// File size in bytes.
    pub fn file_size(&self) -> u64 {
        self.file_size
    }

    /// For a bag read by [`Bag::recover`]: what was left out (`None` if the file was whole).
    pub fn recovery(&self) -> Option<&Recovery> {
        self.recovery.as_ref()
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>, BagError> {
    std::fs::read(path).map_err(|e| BagError::io(format!("reading {}", path.display()), e))
}

/// Content records (allowed inside chunks and at top level), parsed but not yet applied.
enum Content {
    Schema(Schema),
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
        metadata: BTreeMap<String, String>,
    },
    Message(StoredMessage),
    Skip,
}

fn bad(at: Location, reason: String) -> BagError {
    BagError::BadRecord { at, reason }
}

fn parse_content(opcode: u8, body: &[u8], at: Location) -> Result<Content, BagError> {
    let mut c = Cur::new(body);
    let wrap = |r: String| bad(at, r);
    match opcode {
        0x03 => {
            let id = c.u16("schema id").map_err(wrap)?;
            let name = c.string("schema name").map_err(wrap)?;
            let encoding = c.string("schema encoding").map_err(wrap)?;
            let data = c.bytes32("schema data").map_err(wrap)?.to_vec();
            c.end("schema data").map_err(wrap)?;
            if id == 0 {
                return Err(bad(at, "schema id 0 is reserved for \"no schema\"".into()));
            }
            if encoding != "ros2msg" && encoding != "ros2idl" {
                return Err(BagError::ForeignSchema { at, name, encoding });
            }
            Ok(Content::Schema(Schema {
                id,
                name,
                encoding,
                data,
            }))
        }
        0x04 => {
            let id = c.u16("channel id").map_err(wrap)?;
            let schema_id = c.u16("schema id").map_err(wrap)?;
            let topic = c.string("topic").map_err(wrap)?;
            let message_encoding = c.string("message encoding").map_err(wrap)?;
            let metadata = c.string_map("channel metadata").map_err(wrap)?;
            c.end("channel metadata").map_err(wrap)?;
            Ok(Content::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
                metadata,
            })
        }
        0x05 => {
            let channel_id = c.u16("channel id").map_err(wrap)?;
            let sequence = c.u32("sequence").map_err(wrap)?;
            let log_time = c.u64("log time").map_err(wrap)?;
            let publish_time = c.u64("publish time").map_err(wrap)?;
            let data = c.rest().to_vec();
            if data.len() < 4 {
                return Err(bad(
                    at,
                    format!(
                        "message data has {} bytes, less than the 4-byte CDR encapsulation header",
                        data.len()
                    ),
                ));
            }
            Ok(Content::Message(StoredMessage {
                channel_id,
                sequence,
                log_time,
                publish_time,
                data,
            }))
        }
        _ => Ok(Content::Skip),
    }
}

#[derive(Default)]
struct State {
    schemas: BTreeMap<u16, Schema>,
    channels: BTreeMap<u16, Channel>,
    messages: Vec<StoredMessage>,
    /// While a chunk is applied: what it added, so that a chunk that fails half-way can be taken
    /// back in time proportional to the chunk (not to the state).
    journal: Option<Journal>,
}

#[derive(Default)]
struct Journal {
    messages: usize,
    schemas: Vec<u16>,
    channels: Vec<u16>,
}

impl State {
    /// Starts a chunk: what follows can be undone by [`State::rollback`].
    fn begin(&mut self) {
        self.journal = Some(Journal {
            messages: self.messages.len(),
            ..Journal::default()
        });
    }

    /// Keeps what the chunk added.
    fn commit(&mut self) {
        self.journal = None;
    }

    /// Takes back everything added since [`State::begin`].
    fn rollback(&mut self) {
        let Some(journal) = self.journal.take() else {
            return;
        };
        for m in self.messages.drain(journal.messages..) {
            if let Some(c) = self.channels.get_mut(&m.channel_id) {
                c.message_count -= 1;
            }
        }
        for id in journal.channels {
            self.channels.remove(&id);
        }
        for id in journal.schemas {
            self.schemas.remove(&id);
        }
    }

    fn apply(&mut self, content: Content, at: Location) -> Result<(), BagError> {
        match content {
            Content::Schema(schema) => match self.schemas.get(&schema.id) {
                Some(known) if *known != schema => Err(BagError::Inconsistent {
                    at,
                    reason: format!(
                        "schema id {} is defined again with other content ({:?} vs {:?})",
                        schema.id, known.name, schema.name
                    ),
                }),
                Some(_) => Ok(()),
                None => {
                    if let Some(j) = &mut self.journal {
                        j.schemas.push(schema.id);
                    }
                    self.schemas.insert(schema.id, schema);
                    Ok(())
                }
            },
            Content::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
                metadata,
            } => {
                if schema_id == 0 {
                    return Err(bad(
                        at,
                        format!(
                            "channel {topic:?} has no schema (schema id 0); a ROS 2 bag needs a \
                             ros2msg schema per topic"
                        ),
                    ));
                }
                let Some(schema) = self.schemas.get(&schema_id) else {
                    return Err(BagError::UnknownId {
                        at,
                        what: "schema",
                        id: schema_id,
                    });
                };
                if message_encoding != "cdr" {
                    return Err(BagError::ForeignEncoding {
                        at,
                        topic,
                        encoding: message_encoding,
                    });
                }
                let channel = Channel {
                    id,
                    schema_id,
                    topic,
                    type_name: schema.name.clone(),
                    message_encoding,
                    metadata,
                    message_count: 0,
                };
                let same = |known: &Channel| {
                    known.schema_id == channel.schema_id
                        && known.topic == channel.topic
                        && known.message_encoding == channel.message_encoding
                        && known.metadata == channel.metadata
                };
                match self.channels.get(&id) {
                    Some(known) if !same(known) => Err(BagError::Inconsistent {
                        at,
                        reason: format!(
                            "channel id {id} is defined again with other content (topic {:?} vs \
                             {:?})",
                            known.topic, channel.topic
                        ),
                    }),
                    Some(_) => Ok(()),
                    None => {
                        if let Some(j) = &mut self.journal {
                            j.channels.push(id);
                        }
                        self.channels.insert(id, channel);
                        Ok(())
                    }
                }
            }
            Content::Message(message) => {
                let Some(channel) = self.channels.get_mut(&message.channel_id) else {
                    return Err(BagError::UnknownId {
                        at,
                        what: "channel",
                        id: message.channel_id,
                    });
                };
                channel.message_count += 1;
                self.messages.push(message);
                Ok(())
            }
            Content::Skip => Ok(()),
        }
    }
}

/// The decompression a file has used so far against what it may use, and the zstd context
/// reused for every chunk (creating one per chunk was a seventh of the reading time).
struct Budget {
    limits: ReadLimits,
    file_size: u64,
    used: u64,
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

impl Budget {
    /// Takes `size` decompressed bytes for the chunk at `at`, or refuses.
    fn take(&mut self, size: u64, at: Location) -> Result<(), BagError> {
        if size > self.limits.max_chunk_uncompressed {
            return Err(BagError::LimitExceeded {
                at,
                what: "the chunk's declared decompressed size",
                needed: size,
                limit: self.limits.max_chunk_uncompressed,
                name: "ReadLimits::max_chunk_uncompressed".into(),
            });
        }
        let total = self.limits.total_for(self.file_size);
        let needed = self.used.saturating_add(size);
        if needed > total {
            return Err(BagError::LimitExceeded {
                at,
                what: "the decompressed total of the file's chunks up to this one",
                needed,
                limit: total,
                name: format!(
                    "ReadLimits::total_for({} B file) = min(max_total_uncompressed {}, \
                     max(min_total_uncompressed {}, max_expansion {} × file size))",
                    self.file_size,
                    self.limits.max_total_uncompressed,
                    self.limits.min_total_uncompressed,
                    self.limits.max_expansion
                ),
            });
        }
        self.used = needed;
        Ok(())
    }
}

/// Decompresses and CRC-checks a chunk, then applies its records to `state`: all of them, or
/// (on an error) none. Returns the chunk's compression.
fn apply_chunk(
    body: &[u8],
    at: Location,
    state: &mut State,
    budget: &mut Budget,
) -> Result<String, BagError> {
    let mut c = Cur::new(body);
    let wrap = |r: String| bad(at, r);
    let _start = c.u64("message start time").map_err(wrap)?;
    let _end = c.u64("message end time").map_err(wrap)?;
    let uncompressed_size = c.u64("uncompressed size").map_err(wrap)?;
    let uncompressed_crc = c.u32("uncompressed CRC").map_err(wrap)?;
    let compression = c.string("compression").map_err(wrap)?;
    let compressed_size = c.u64("compressed size").map_err(wrap)?;
    let compressed = c
        .take(compressed_size, "compressed records")
        .map_err(wrap)?;
    c.end("chunk records").map_err(wrap)?;
    budget.take(uncompressed_size, at)?;
    let records = decompress(
        &compression,
        compressed,
        uncompressed_size,
        at,
        &mut budget.zstd,
    )?;
    if uncompressed_crc != 0 {
        let computed = crc32fast::hash(&records);
        if computed != uncompressed_crc {
            return Err(BagError::Crc {
                at,
                what: "chunk data",
                stored: uncompressed_crc,
                computed,
            });
        }
    }
    state.begin();
    match apply_records(&records, at, state) {
        Ok(()) => {
            state.commit();
            Ok(compression)
        }
        Err(e) => {
            state.rollback();
            Err(e)
        }
    }
}

/// Frames, parses and applies the records of a decompressed chunk.
fn apply_records(records: &[u8], at: Location, state: &mut State) -> Result<(), BagError> {
    let mut pos = 0usize;
    loop {
        match frame(records, pos) {
            Framed::End => return Ok(()),
            Framed::Short(op, needed, available) => {
                let inner = Location {
                    kind: op.map_or(RecordKind::Unknown(0), RecordKind::from_opcode),
                    offset: pos as u64,
                    chunk: Some(at.offset),
                };
                return Err(bad(
                    inner,
                    format!("record needs {needed} bytes, the chunk has {available} left"),
                ));
            }
            Framed::Record(f) => {
                let inner = Location {
                    kind: RecordKind::from_opcode(f.opcode),
                    offset: f.offset,
                    chunk: Some(at.offset),
                };
                if !matches!(f.opcode, 0x03..=0x05) && f.opcode < 0x80 {
                    return Err(bad(
                        inner,
                        "only Schema, Channel and Message records may appear in a chunk".into(),
                    ));
                }
                pos = (f.offset as usize) + 9 + f.body.len();
                state.apply(parse_content(f.opcode, f.body, inner)?, inner)?;
            }
        }
    }
}

fn decompress(
    compression: &str,
    data: &[u8],
    size: u64,
    at: Location,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> Result<Vec<u8>, BagError> {
    let fail = |reason: String| BagError::Decompress {
        at,
        compression: compression.to_owned(),
        reason,
    };
    // The declared size has passed the ReadLimits budget, so it may size the buffer; a stream
    // that decompresses to more does not fit and fails, one that gives less is caught below.
    let capacity = usize::try_from(size).map_err(|_| fail(format!("size {size}")))?;
    let mut out = Vec::new();
    match compression {
        "" => out.extend_from_slice(data),
        "zstd" => {
            let d = match zstd {
                Some(d) => d,
                None => {
                    zstd.insert(zstd::bulk::Decompressor::new().map_err(|e| fail(e.to_string()))?)
                }
            };
            out.reserve_exact(capacity);
            d.decompress_to_buffer(data, &mut out)
                .map_err(|e| fail(format!("{e} (the chunk header declares {size} bytes)")))?;
        }
        "lz4" => {
            // Read at most one byte more than declared, so an oversized stream is detected.
            out.reserve_exact(capacity.saturating_add(1));
            lz4::Decoder::new(data)
                .and_then(|d| d.take(size + 1).read_to_end(&mut out))
                .map_err(|e| fail(e.to_string()))?;
        }
        other => {
            return Err(BagError::UnsupportedCompression {
                at,
                compression: other.to_owned(),
            })
        }
    }
    if out.len() as u64 != size {
        return Err(fail(format!(
            "decompressed to {}{} bytes, the chunk header declares {size}",
            out.len().min(capacity.saturating_add(1)),
            if out.len() as u64 > size { "+" } else { "" }
        )));
    }
    Ok(out)
}

fn parse_statistics(body: &[u8], at: Location) -> Result<Statistics, BagError> {
    let mut c = Cur::new(body);
    let r = (|| {
        let s = Statistics {
            message_count: c.u64("message count")?,
            schema_count: c.u16("schema count")?,
            channel_count: c.u32("channel count")?,
            attachment_count: c.u32("attachment count")?,
            metadata_count: c.u32("metadata count")?,
            chunk_count: c.u32("chunk count")?,
            message_start_time: c.u64("message start time")?,
            message_end_time: c.u64("message end time")?,
            channel_message_counts: c.count_map("channel message counts")?,
        };
        c.end("channel message counts")?;
        Ok(s)
    })();
    r.map_err(|reason| bad(at, reason))
}

fn parse_metadata(body: &[u8], at: Location) -> Result<Metadata, BagError> {
    let mut c = Cur::new(body);
    let r = (|| {
        let name = c.string("metadata name")?;
        let entries = c.string_map("metadata entries")?;
        c.end("metadata entries")?;
        Ok(Metadata {
            name,
            entries,
            offset: at.offset,
        })
    })();
    r.map_err(|reason| bad(at, reason))
}

/// Errors about what a file is (not about damage), and limits the file would break: never
/// recovered from (a recovery past a limit would silently drop the rest of a trusted file).
fn is_fatal(e: &BagError) -> bool {
    matches!(
        e,
        BagError::ForeignProfile { .. }
            | BagError::ForeignSchema { .. }
            | BagError::ForeignEncoding { .. }
            | BagError::UnsupportedCompression { .. }
            | BagError::LimitExceeded { .. }
    )
}

struct Scanner<'a> {
    bytes: &'a [u8],
    state: State,
    budget: Budget,
    metadata: Vec<Metadata>,
    statistics: Option<(Statistics, Location)>,
    chunk_count: u64,
    compressions: Vec<String>,
    in_summary: bool,
}

/// What ended the record loop.
enum Stop {
    Footer,
    Damage(u64, BagError),
}

impl<'a> Scanner<'a> {
    fn run(&mut self, mut pos: usize) -> Stop {
        loop {
            let f = match frame(self.bytes, pos) {
                Framed::End => {
                    return Stop::Damage(pos as u64, BagError::MissingFooter { offset: pos as u64 })
                }
                Framed::Short(op, needed, available) => {
                    let kind = op.map_or(RecordKind::Unknown(0), RecordKind::from_opcode);
                    return Stop::Damage(
                        pos as u64,
                        BagError::Truncated {
                            at: Location::file(kind, pos as u64),
                            needed,
                            available,
                        },
                    );
                }
                Framed::Record(f) => f,
            };
            let at = Location::file(RecordKind::from_opcode(f.opcode), f.offset);
            let next = pos + 9 + f.body.len();
            match self.record(&f, at, next) {
                Ok(true) => return Stop::Footer,
                Ok(false) => pos = next,
                Err(e) => return Stop::Damage(pos as u64, e),
            }
        }
    }

    /// Handles one top-level record; `Ok(true)` after the Footer.
    fn record(
        &mut self,
        f: &crate::parse::Frame<'_>,
        at: Location,
        next: usize,
    ) -> Result<bool, BagError> {
        match f.opcode {
            0x01 => Err(bad(at, "a second Header record".into())),
            0x02 => {
                self.footer(f.body, at, next)?;
                Ok(true)
            }
            0x03..=0x05 => {
                let content = parse_content(f.opcode, f.body, at)?;
                self.state.apply(content, at)?;
                Ok(false)
            }
            0x06 => {
                // Applied as a whole: a chunk that fails half-way adds nothing.
                let compression = apply_chunk(f.body, at, &mut self.state, &mut self.budget)?;
                self.chunk_count += 1;
                if !self.compressions.contains(&compression) {
                    self.compressions.push(compression);
                }
                Ok(false)
            }
            0x0B => {
                self.statistics = Some((parse_statistics(f.body, at)?, at));
                Ok(false)
            }
            0x0C => {
                let metadata = parse_metadata(f.body, at)?;
                // Summary-section repeats are not expected, but would not be new records.
                if !self.in_summary {
                    self.metadata.push(metadata);
                }
                Ok(false)
            }
            0x0F => {
                if self.in_summary {
                    // One DataEnd ends the data section; each would hash the file up to it.
                    return Err(bad(at, "a second DataEnd record".into()));
                }
                let mut c = Cur::new(f.body);
                let stored = c.u32("data section CRC").map_err(|r| bad(at, r))?;
                if stored != 0 {
                    let computed = crc32fast::hash(&self.bytes[..at.offset as usize]);
                    if computed != stored {
                        return Err(BagError::Crc {
                            at,
                            what: "data section",
                            stored,
                            computed,
                        });
                    }
                }
                self.in_summary = true;
                Ok(false)
            }
            // Indexes, attachments, summary offsets and unknown opcodes carry nothing this
            // reader needs; the CRCs above cover their bytes.
            _ => Ok(false),
        }
    }

    fn footer(&mut self, body: &[u8], at: Location, next: usize) -> Result<(), BagError> {
        let mut c = Cur::new(body);
        let wrap = |r: String| bad(at, r);
        let summary_start = c.u64("summary start").map_err(wrap)?;
        let _summary_offset_start = c.u64("summary offset start").map_err(wrap)?;
        let stored = c.u32("summary CRC").map_err(wrap)?;
        c.end("summary CRC").map_err(wrap)?;
        let rest = &self.bytes[next..];
        if rest.len() < MAGIC.len() {
            return Err(BagError::Truncated {
                at: Location::file(RecordKind::Magic, next as u64),
                needed: MAGIC.len() as u64,
                available: rest.len() as u64,
            });
        }
        if &rest[..8] != MAGIC {
            return Err(BagError::BadMagic {
                offset: next as u64,
                found: hex(&rest[..8]),
            });
        }
        if rest.len() > 8 {
            return Err(bad(
                at,
                format!("{} bytes follow the closing magic", rest.len() - 8),
            ));
        }
        if stored != 0 {
            let start = if summary_start == 0 {
                at.offset
            } else {
                summary_start
            };
            // The summary CRC covers the summary section and the footer up to the CRC field.
            let crc_end = at.offset as usize + 9 + 16;
            if start > at.offset {
                return Err(bad(
                    at,
                    format!("summary start {summary_start} lies after the footer"),
                ));
            }
            let computed = crc32fast::hash(&self.bytes[start as usize..crc_end]);
            if computed != stored {
                return Err(BagError::Crc {
                    at,
                    what: "summary section",
                    stored,
                    computed,
                });
            }
        }
        Ok(())
    }
}

fn scan(bytes: &[u8], mode: Mode, limits: ReadLimits) -> Result<Bag, BagError> {
    if bytes.is_empty() {
        return Err(BagError::Empty);
    }
    if bytes.len() < MAGIC.len() {
        if MAGIC.starts_with(bytes) {
            return Err(BagError::Truncated {
                at: Location::file(RecordKind::Magic, 0),
                needed: MAGIC.len() as u64,
                available: bytes.len() as u64,
            });
        }
        return Err(BagError::BadMagic {
            offset: 0,
            found: hex(bytes),
        });
    }
    if &bytes[..8] != MAGIC {
        return Err(BagError::BadMagic {
            offset: 0,
            found: hex(&bytes[..8]),
        });
    }
    // The Header must come first; without it nothing can be recovered.
    let header = match frame(bytes, 8) {
        Framed::Record(f) if f.opcode == 0x01 => f,
        Framed::Record(f) => {
            return Err(bad(
                Location::file(RecordKind::from_opcode(f.opcode), 8),
                "the first record must be the Header".into(),
            ))
        }
        Framed::End => return Err(BagError::MissingFooter { offset: 8 }),
        Framed::Short(_, needed, available) => {
            return Err(BagError::Truncated {
                at: Location::file(RecordKind::Header, 8),
                needed,
                available,
            })
        }
    };
    let header_at = Location::file(RecordKind::Header, 8);
    let mut c = Cur::new(header.body);
    let profile = c.string("profile").map_err(|r| bad(header_at, r))?;
    let library = c.string("library").map_err(|r| bad(header_at, r))?;
    c.end("library").map_err(|r| bad(header_at, r))?;
    if profile != "ros2" {
        return Err(BagError::ForeignProfile {
            at: header_at,
            profile,
        });
    }
    let mut scanner = Scanner {
        bytes,
        state: State::default(),
        budget: Budget {
            limits,
            file_size: bytes.len() as u64,
            used: 0,
            zstd: None,
        },
        metadata: Vec::new(),
        statistics: None,
        chunk_count: 0,
        compressions: Vec::new(),
        in_summary: false,
    };
    let stop = scanner.run(8 + 9 + header.body.len());
    let recovery = match stop {
        Stop::Footer => None,
        Stop::Damage(_, e) if mode == Mode::Strict || is_fatal(&e) => return Err(e),
        Stop::Damage(offset, e) => Some(Recovery {
            stopped_at: offset,
            dropped_bytes: bytes.len() as u64 - offset,
            reason: e.to_string(),
        }),
    };
    let Scanner {
        state,
        budget,
        metadata,
        statistics,
        chunk_count,
        compressions,
        ..
    } = scanner;
    let State {
        schemas,
        channels,
        mut messages,
        ..
    } = state;
    if mode == Mode::Strict {
        if let Some((stats, at)) = &statistics {
            let counted: BTreeMap<u16, u64> = channels
                .values()
                .filter(|c| c.message_count > 0)
                .map(|c| (c.id, c.message_count))
                .collect();
            let listed: BTreeMap<u16, u64> = stats
                .channel_message_counts
                .iter()
                .filter(|(_, &n)| n > 0)
                .map(|(&k, &v)| (k, v))
                .collect();
            if stats.message_count != messages.len() as u64 || listed != counted {
                return Err(BagError::Inconsistent {
                    at: *at,
                    reason: format!(
                        "statistics list {} messages ({listed:?} by channel), the file holds {} \
                         ({counted:?})",
                        stats.message_count,
                        messages.len()
                    ),
                });
            }
        }
    }
    messages.sort_by_key(|m| m.log_time);
    Ok(Bag {
        profile,
        library,
        schemas,
        channels,
        metadata,
        statistics: statistics.map(|(s, _)| s),
        messages,
        chunk_count,
        compressions,
        file_size: bytes.len() as u64,
        decompressed_bytes: budget.used,
        recovery,
    })
}
