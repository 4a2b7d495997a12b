//! ROS 2 bags (rosbag2 MCAP, method §6) for fgmpc: a writer, a reader, `info` and `repair`.
//!
//! The crate knows no message types. Per topic the caller supplies a [`TopicSpec`]: topic name,
//! ROS type name `pkg/msg/Type`, the full `ros2msg` schema text (the `.msg` text and its
//! dependencies, see [`ros2msg_schema`]) and the rosbag2 `offered_qos_profiles` YAML (see
//! [`Qos`]); per message the CDR bytes with their 4-byte encapsulation header, the receive time
//! (`log_time`) and the send time (`publish_time`) in ns.
//!
//! What a written bag holds: header profile `ros2` and a fixed library string ([`LIBRARY`]);
//! one Schema per type (encoding `ros2msg`); one Channel per topic (message encoding `cdr`,
//! metadata `offered_qos_profiles`); chunks (zstd single-threaded by default, lz4 or none) with
//! message indexes; the caller's Metadata records ([`BagWriter::add_metadata`], e.g. the
//! controller configuration under `fgmpc`); at finish a Metadata record `rosbag2` with
//! `serialized_metadata` (rosbag2 metadata YAML, version 8), then the summary: schemas,
//! channels, Statistics, chunk and metadata indexes, summary offsets, footer.
//!
//! - Bag folders: [`BagWriter::create`] on a path ending in `/` (or an existing directory)
//!   writes a rosbag2 bag folder as `ros2 bag record -o DIR` does (`DIR/DIR_0.mcap`, and
//!   `DIR/metadata.yaml` at finish); [`Bag::open`] and [`Bag::recover`] read a folder or a
//!   file ([`locate`]).
//! - Deterministic: the same calls give the same bytes (no clocks, no threads, ids in call
//!   order). The rosbag2 YAML names the output file: pin [`WriterOptions::file_name`] to compare
//!   bags written under different names.
//! - Crash-safe: every chunk is written whole and flushed when it closes (by size or by log-time
//!   span), so a killed recorder leaves a file whose complete chunks [`Bag::recover`] reads and
//!   [`repair`] rewrites whole.
//! - The reader ([`Bag::open`]) validates everything (framing, every CRC, decompression, ROS 2
//!   encodings, statistics) and never panics; each [`BagError`] names the record kind and byte
//!   offset at fault.

#![warn(missing_docs)]

mod error;
mod folder;
mod info;
mod parse;
mod qos;
mod reader;
mod repair;
mod writer;

pub use error::{BagError, Location, RecordKind};
pub use folder::{
    folder_file_name, is_folder_path, locate, locate_lenient, metadata_file_text, read_metadata,
    BagLocation, FolderMetadata, MAX_METADATA_VERSION, METADATA_FILE,
};
pub use info::{info, BagInfo, TopicInfo};
pub use qos::{offered_qos_profiles, ros2msg_schema, Durability, History, Qos, Reliability};
pub use reader::{Bag, Channel, MessageRef, Metadata, ReadLimits, Recovery, Schema, Statistics};
pub use repair::{repair, repair_bytes, repair_with, RepairReport};
pub use writer::{
    BagWriter, ChannelId, Compression, TopicSpec, WriterOptions, LIBRARY, ROSBAG2_METADATA_VERSION,
};
