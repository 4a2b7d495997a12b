//! `ros2 bag info` for our bags.

use std::fmt;
use std::path::Path;

use crate::error::BagError;
use crate::reader::Bag;

/// One topic line of [`BagInfo`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// ROS type name.
    pub type_name: String,
    /// Messages on the topic.
    pub count: u64,
    /// `cdr`.
    pub serialization_format: String,
}

/// What `ros2 bag info` shows; `Display` prints it in the same layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagInfo {
    /// File name.
    pub file: String,
    /// File size in bytes.
    pub size_bytes: u64,
    /// `ros_distro` of the rosbag2 metadata, if any.
    pub ros_distro: String,
    /// Last minus first log time, ns.
    pub duration_ns: u64,
    /// First log time, ns since the epoch (simulated time starts at 0).
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
    /// Messages in the bag.
    pub message_count: u64,
    /// Topics in channel order.
    pub topics: Vec<TopicInfo>,
    /// Chunk records.
    pub chunk_count: u64,
    /// Chunk compressions used.
    pub compression: String,
    /// Names of the metadata records.
    pub metadata: Vec<String>,
    /// MCAP header library string.
    pub library: String,
}

/// Reads a bag strictly and summarises it.
///
/// # Errors
/// As [`Bag::open`].
pub fn info(path: impl AsRef<Path>) -> Result<BagInfo, BagError> {
    let path = path.as_ref();
    let bag = Bag::open(path)?;
    let file = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    Ok(BagInfo::of(&bag, &file))
}

impl BagInfo {
    /// The summary of a bag already read; `file` is the name to print.
    pub fn of(bag: &Bag, file: &str) -> Self {
        let ros_distro = bag
            .rosbag2_metadata()
            .and_then(|y| {
                y.lines()
                    .find_map(|l| l.strip_prefix("ros_distro:"))
                    .map(|v| v.trim().trim_matches('"').to_owned())
            })
            .unwrap_or_default();
        let compression = bag
            .compressions()
            .iter()
            .map(|c| if c.is_empty() { "none" } else { c.as_str() })
            .collect::<Vec<_>>()
            .join(", ");
        Self {
            file: file.to_owned(),
            size_bytes: bag.file_size(),
            ros_distro,
            duration_ns: bag.end_time() - bag.start_time(),
            start_ns: bag.start_time(),
            end_ns: bag.end_time(),
            message_count: bag.message_count(),
            topics: bag
                .channels()
                .map(|c| TopicInfo {
                    topic: c.topic.clone(),
                    type_name: c.type_name.clone(),
                    count: c.message_count,
                    serialization_format: c.message_encoding.clone(),
                })
                .collect(),
            chunk_count: bag.chunk_count(),
            compression,
            metadata: bag.metadata().iter().map(|m| m.name.clone()).collect(),
            library: bag.library().to_owned(),
        }
    }
}

/// rosbag2's size format: B without decimals, then KiB/MiB/GiB/TiB with one.
fn format_size(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut size = bytes as f64;
    let mut unit = 0;
    while size >= 1024.0 && unit < UNITS.len() - 1 {
        size /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{size:.1} {}", UNITS[unit])
    }
}

/// `Mon dd yyyy HH:MM:SS.nnnnnnnnn (secs.nnnnnnnnn)` in UTC, like rosbag2 (which uses local
/// time; UTC keeps the output independent of the machine).
fn format_time(ns: u64) -> String {
    const MONTHS: [&str; 12] = [
        "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
    ];
    let secs = ns / 1_000_000_000;
    let frac = ns % 1_000_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let (year, month, day) = civil_from_days(days);
    format!(
        "{} {day:>2} {year} {:02}:{:02}:{:02}.{frac:09} ({secs}.{frac:09})",
        MONTHS[(month - 1) as usize],
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Proleptic Gregorian date of a day count since 1970-01-01.
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    // Shift the epoch to 0000-03-01 so leap days fall at the end of a 400-year era.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z.rem_euclid(146_097);
    let year_of_era =
        (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let mp = (5 * day_of_year + 2) / 153;
    let day = (day_of_year - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "Files:             {}", self.file)?;
        writeln!(f, "Bag size:          {}", format_size(self.size_bytes))?;
        writeln!(f, "Storage id:        mcap")?;
        if !self.ros_distro.is_empty() {
            writeln!(f, "ROS Distro:        {}", self.ros_distro)?;
        }
        writeln!(
            f,
            "Duration:          {}.{:09}s",
            self.duration_ns / 1_000_000_000,
            self.duration_ns % 1_000_000_000
        )?;
        writeln!(f, "Start:             {}", format_time(self.start_ns))?;
        writeln!(f, "End:               {}", format_time(self.end_ns))?;
        writeln!(f, "Messages:          {}", self.message_count)?;
        let width = self.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
        let type_width = self
            .topics
            .iter()
            .map(|t| t.type_name.len())
            .max()
            .unwrap_or(0);
        for (i, t) in self.topics.iter().enumerate() {
            let lead = if i == 0 {
                "Topic information: "
            } else {
                "                   "
            };
            writeln!(
                f,
                "{lead}Topic: {:width$} | Type: {:type_width$} | Count: {} | Serialization Format: {}",
                t.topic, t.type_name, t.count, t.serialization_format
            )?;
        }
        if self.topics.is_empty() {
            writeln!(f, "Topic information: ")?;
        }
        writeln!(
            f,
            "Chunks:            {} ({})",
            self.chunk_count,
            if self.compression.is_empty() {
                "none"
            } else {
                &self.compression
            }
        )?;
        writeln!(f, "Metadata records:  {}", self.metadata.join(", "))?;
        write!(f, "Writer:            {}", self.library)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_match_known_instants() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(19_723), (2024, 1, 1));
        // 2000-02-29: a leap day of a year divisible by 400.
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(
            format_time(1_704_067_200_500_000_000),
            "Jan  1 2024 00:00:00.500000000 (1704067200.500000000)"
        );
        assert_eq!(
            format_time(0),
            "Jan  1 1970 00:00:00.000000000 (0.000000000)"
        );
    }

    #[test]
    fn sizes_match_rosbag2() {
        assert_eq!(format_size(512), "512 B");
        assert_eq!(format_size(1536), "1.5 KiB");
        assert_eq!(format_size(5 * 1024 * 1024), "5.0 MiB");
    }
}
