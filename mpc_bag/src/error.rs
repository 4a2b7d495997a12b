//! The one error type of the crate: what is wrong with a bag, and where.

use std::fmt;

/// MCAP record kinds, by opcode (MCAP spec), plus the file magic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordKind {
    /// The 8-byte magic at the start or the end of the file.
    Magic,
    /// Opcode 0x01.
    Header,
    /// Opcode 0x02.
    Footer,
    /// Opcode 0x03.
    Schema,
    /// Opcode 0x04.
    Channel,
    /// Opcode 0x05.
    Message,
    /// Opcode 0x06.
    Chunk,
    /// Opcode 0x07.
    MessageIndex,
    /// Opcode 0x08.
    ChunkIndex,
    /// Opcode 0x09.
    Attachment,
    /// Opcode 0x0A.
    AttachmentIndex,
    /// Opcode 0x0B.
    Statistics,
    /// Opcode 0x0C.
    Metadata,
    /// Opcode 0x0D.
    MetadataIndex,
    /// Opcode 0x0E.
    SummaryOffset,
    /// Opcode 0x0F.
    DataEnd,
    /// Any other opcode (readers skip these, as the MCAP spec asks).
    Unknown(u8),
}

impl RecordKind {
    /// The record kind of an MCAP opcode.
    pub fn from_opcode(op: u8) -> Self {
        match op {
            0x01 => Self::Header,
            0x02 => Self::Footer,
            0x03 => Self::Schema,
            0x04 => Self::Channel,
            0x05 => Self::Message,
            0x06 => Self::Chunk,
            0x07 => Self::MessageIndex,
            0x08 => Self::ChunkIndex,
            0x09 => Self::Attachment,
            0x0A => Self::AttachmentIndex,
            0x0B => Self::Statistics,
            0x0C => Self::Metadata,
            0x0D => Self::MetadataIndex,
            0x0E => Self::SummaryOffset,
            0x0F => Self::DataEnd,
            other => Self::Unknown(other),
        }
    }
}

impl fmt::Display for RecordKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unknown(op) => write!(f, "unknown record (opcode {op:#04x})"),
            Self::Magic => f.write_str("magic"),
            other => write!(f, "{other:?} record"),
        }
    }
}

/// Where in a file a record sits: its kind and byte offset, and for records inside a chunk, the
/// file offset of that chunk (the record offset is then within the decompressed chunk data).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// The kind of record.
    pub kind: RecordKind,
    /// Byte offset of the record's opcode: in the file, or in the decompressed chunk.
    pub offset: u64,
    /// File offset of the enclosing chunk record, for records inside a chunk.
    pub chunk: Option<u64>,
}

impl Location {
    /// A record at a file offset.
    pub fn file(kind: RecordKind, offset: u64) -> Self {
        Self {
            kind,
            offset,
            chunk: None,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.chunk {
            None => write!(f, "{} at byte offset {}", self.kind, self.offset),
            Some(chunk) => write!(
                f,
                "{} at byte offset {} of the decompressed Chunk record at byte offset {chunk}",
                self.kind, self.offset
            ),
        }
    }
}

/// Everything that can go wrong reading, writing or repairing a bag. Every variant about file
/// content says what is wrong and where (record kind and byte offset).
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The operating system refused a read or write.
    #[error("{context}: {source}")]
    Io {
        /// What was being done, e.g. "reading bags/run.mcap".
        context: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file has no bytes at all.
    #[error("empty file: 0 bytes, not an MCAP bag")]
    Empty,
    /// The file does not start (or end) with the MCAP magic.
    #[error("not an MCAP file: bad magic at byte offset {offset} (found {found})")]
    BadMagic {
        /// Byte offset of the magic that did not match.
        offset: u64,
        /// The bytes found there, in hex.
        found: String,
    },
    /// A record extends past the end of the file.
    #[error(
        "truncated file: {at} needs {needed} bytes but only {available} remain \
         (recorder killed? `repair` rewrites the complete part)"
    )]
    Truncated {
        /// The record that is cut short.
        at: Location,
        /// Bytes the record needs from its offset.
        needed: u64,
        /// Bytes the file has from that offset.
        available: u64,
    },
    /// All records are complete but the file ends without a Footer and the closing magic.
    #[error(
        "missing footer: the file ends at byte offset {offset} without a Footer record and \
         closing magic (recorder killed between chunks? `repair` rewrites it whole)"
    )]
    MissingFooter {
        /// The file length, where the Footer was expected.
        offset: u64,
    },
    /// A record's body cannot be parsed.
    #[error("malformed {at}: {reason}")]
    BadRecord {
        /// The record.
        at: Location,
        /// What is wrong with it.
        reason: String,
    },
    /// A CRC stored in the file does not match the bytes it covers.
    #[error(
        "corrupted {at}: {what} CRC mismatch (stored {stored:#010x}, computed {computed:#010x})"
    )]
    Crc {
        /// The record holding the CRC.
        at: Location,
        /// Which CRC: "chunk data", "data section" or "summary section".
        what: &'static str,
        /// The stored CRC.
        stored: u32,
        /// The CRC of the bytes actually in the file.
        computed: u32,
    },
    /// A chunk's compressed data does not decompress to its declared size.
    #[error("corrupted {at}: {compression} decompression failed: {reason}")]
    Decompress {
        /// The chunk.
        at: Location,
        /// The chunk's compression ("zstd", "lz4" or "" for none).
        compression: String,
        /// What the decompressor said.
        reason: String,
    },
    /// A chunk uses a compression this reader does not know.
    #[error(
        "{at}: unsupported chunk compression {compression:?} (expected \"\", \"zstd\" or \"lz4\")"
    )]
    UnsupportedCompression {
        /// The chunk.
        at: Location,
        /// The compression named in its header.
        compression: String,
    },
    /// The header profile is not `ros2`: this is an MCAP file but not a ROS 2 bag.
    #[error("not a ROS 2 bag: {at} has profile {profile:?}, expected \"ros2\"")]
    ForeignProfile {
        /// The Header record.
        at: Location,
        /// The profile found.
        profile: String,
    },
    /// A schema is not a ROS 2 message definition.
    #[error(
        "not a ROS 2 bag: {at}: schema {name:?} has encoding {encoding:?}, expected \"ros2msg\" \
         (or \"ros2idl\")"
    )]
    ForeignSchema {
        /// The Schema record.
        at: Location,
        /// The schema's name.
        name: String,
        /// Its encoding.
        encoding: String,
    },
    /// A channel's messages are not CDR.
    #[error("not a ROS 2 bag: {at}: topic {topic:?} has message encoding {encoding:?}, expected \"cdr\"")]
    ForeignEncoding {
        /// The Channel record.
        at: Location,
        /// The channel's topic.
        topic: String,
        /// Its message encoding.
        encoding: String,
    },
    /// A record refers to a schema or channel id that was not defined before it.
    #[error("{at}: refers to {what} id {id}, which no earlier record defines")]
    UnknownId {
        /// The referring record.
        at: Location,
        /// "channel" or "schema".
        what: &'static str,
        /// The id.
        id: u16,
    },
    /// Two records contradict each other (repeated ids with other content, wrong counts).
    #[error("inconsistent bag: {at}: {reason}")]
    Inconsistent {
        /// The later of the two records.
        at: Location,
        /// What disagrees.
        reason: String,
    },
    /// Reading the bag would take more than a [`crate::ReadLimits`] allows (decompressed bytes
    /// of one chunk or of all chunks together).
    #[error(
        "{at}: {what} is {needed} bytes, above the limit of {limit} bytes ({name}; for a \
         trusted bag raise it with ReadLimits, `fgmpc bag info|repair --max-decompressed BYTES`)"
    )]
    LimitExceeded {
        /// The record that asked for it.
        at: Location,
        /// What would be too large, e.g. "the decompressed total after this chunk".
        what: &'static str,
        /// How many bytes it would be.
        needed: u64,
        /// The limit in force.
        limit: u64,
        /// Which limit: `ReadLimits::max_chunk_uncompressed` or `ReadLimits::max_total_uncompressed`
        /// (with the file-size rule).
        name: String,
    },
    /// A topic the caller needs is not in the bag.
    #[error("bag has no topic {topic:?} (topics: {available})")]
    MissingTopic {
        /// The topic asked for.
        topic: String,
        /// The topics the bag has, comma-separated.
        available: String,
    },
    /// A topic exists with another message type than the caller needs.
    #[error("topic {topic:?} has type {found:?}, expected {expected:?}")]
    TopicType {
        /// The topic.
        topic: String,
        /// The type the caller needs.
        expected: String,
        /// The type in the bag.
        found: String,
    },
    /// A rosbag2 bag folder is not one fgmpc can read (no or a bad `metadata.yaml`, a missing
    /// file, counts that disagree with the MCAP file), or cannot be written there.
    #[error("bag folder {dir}: {reason}")]
    Folder {
        /// The folder.
        dir: String,
        /// What is wrong, naming the `metadata.yaml` field at fault.
        reason: String,
    },
    /// The caller handed the writer something a valid bag cannot hold.
    #[error("invalid input to the bag writer: {0}")]
    InvalidInput(String),
    /// The `mcap` writer failed.
    #[error("MCAP writer: {0}")]
    Mcap(#[from] mcap::McapError),
}

impl BagError {
    pub(crate) fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        Self::Io {
            context: context.into(),
            source,
        }
    }
}
