//! Rewriting a damaged or unfinished bag whole.

use std::collections::BTreeMap;
use std::io::{Cursor, Seek, Write};
use std::path::Path;

use crate::error::BagError;
use crate::reader::{Bag, ReadLimits, Recovery};
use crate::writer::{BagWriter, ChannelId, TopicSpec, WriterOptions};

/// What [`repair`] kept and dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RepairReport {
    /// Messages written to the output.
    pub messages: u64,
    /// Chunks read from the input.
    pub chunks_read: u64,
    /// Metadata records copied (all but `rosbag2`, which is regenerated).
    pub metadata_copied: usize,
    /// What the lenient reader left out (`None`: the input was whole and is just rewritten).
    pub recovery: Option<Recovery>,
}

/// Reads `input` leniently (up to its last complete chunk) and writes `output` whole: header,
/// schemas, channels, the metadata records of the input, every recovered message with its
/// times and sequence number, a fresh `rosbag2` record, Statistics, summary and footer.
/// `input` and `output` must be different files.
///
/// # Errors
/// [`BagError`] if the input is not a ROS 2 MCAP bag at all, or the output cannot be written.
pub fn repair(
    input: impl AsRef<Path>,
    output: impl AsRef<Path>,
    options: WriterOptions,
) -> Result<RepairReport, BagError> {
    repair_with(input, output, options, ReadLimits::default())
}

/// [`repair`] with other [`ReadLimits`] for reading `input`.
///
/// # Errors
/// As [`repair`].
pub fn repair_with(
    input: impl AsRef<Path>,
    output: impl AsRef<Path>,
    options: WriterOptions,
    limits: ReadLimits,
) -> Result<RepairReport, BagError> {
    let bag = Bag::recover_with(input.as_ref(), limits)?;
    let writer = BagWriter::create(output.as_ref(), options)?;
    let (mut out, report) = rewrite(&bag, writer)?;
    std::io::Write::flush(&mut out)
        .map_err(|e| BagError::io(format!("writing {}", output.as_ref().display()), e))?;
    Ok(report)
}

/// [`repair`] in memory: the repaired bag's bytes and the report.
///
/// # Errors
/// As [`repair`].
pub fn repair_bytes(
    input: &[u8],
    options: WriterOptions,
    limits: ReadLimits,
) -> Result<(Vec<u8>, RepairReport), BagError> {
    let bag = Bag::from_bytes_lenient_with(input, limits)?;
    let writer = BagWriter::new(Cursor::new(Vec::new()), options)?;
    let (out, report) = rewrite(&bag, writer)?;
    Ok((out.into_inner(), report))
}

/// Writes everything `bag` holds through `writer` and finishes it.
fn rewrite<W: Write + Seek>(
    bag: &Bag,
    mut writer: BagWriter<W>,
) -> Result<(W, RepairReport), BagError> {
    let mut ids: BTreeMap<u16, ChannelId> = BTreeMap::new();
    for channel in bag.channels() {
        let schema = bag.schema(channel.schema_id).ok_or_else(|| {
            BagError::InvalidInput(format!("channel {} lost its schema", channel.topic))
        })?;
        let schema_text = schema.text().ok_or_else(|| {
            BagError::InvalidInput(format!("schema {} is not UTF-8 text", schema.name))
        })?;
        let id = writer.add_topic(&TopicSpec {
            topic: channel.topic.clone(),
            type_name: channel.type_name.clone(),
            schema_text: schema_text.to_owned(),
            offered_qos_profiles: channel.offered_qos_profiles().unwrap_or("").to_owned(),
        })?;
        ids.insert(channel.id, id);
    }
    let mut metadata_copied = 0;
    for m in bag.metadata().iter().filter(|m| m.name != "rosbag2") {
        writer.add_metadata(&m.name, m.entries.clone())?;
        metadata_copied += 1;
    }
    for m in bag.messages() {
        let Some(&id) = ids.get(&m.channel.id) else {
            continue;
        };
        writer.write_with_sequence(id, m.sequence, m.log_time, m.publish_time, m.data)?;
    }
    let messages = writer.message_count();
    let out = writer.finish()?;
    Ok((
        out,
        RepairReport {
            messages,
            chunks_read: bag.chunk_count(),
            metadata_copied,
            recovery: bag.recovery().cloned(),
        },
    ))
}
