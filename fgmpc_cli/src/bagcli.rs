//! `fgmpc bag info BAG` and `fgmpc bag repair IN -o OUT`: what a bag holds, and a damaged or
//! unfinished bag rewritten whole.
//!
//! A bag is an MCAP file or a rosbag2 bag folder (`metadata.yaml` beside its MCAP file, as
//! `ros2 bag record` and `fgmpc record -o DIR/` write it; see [`mpc_bag::locate`]). A folder
//! whose recorder was killed has no `metadata.yaml` (it is written at the end, as rosbag2 does):
//! `info` shows its MCAP file's readable part, and `repair DIR -o FIXED/` writes a complete
//! folder, `metadata.yaml` with the recovered counts included, leaving the damaged one as it is
//! (what `ros2 bag reindex` does for a rosbag2 folder, with the MCAP file rewritten too: a killed
//! recorder's file has no summary).
//!
//! Both say what is wrong with a bad file and where (record kind and byte offset, from
//! [`mpc_bag::BagError`]) and never panic. A bag whose recorder was killed is not valid as it
//! stands (no summary, no footer, maybe a half-written chunk); `info` then shows what the lenient
//! reader can still read — everything up to the last complete chunk — and says where reading
//! stopped and why, and `repair` writes that part out as a complete bag.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context, Result};
use mpc_bag::{Bag, BagError, BagInfo, ReadLimits, WriterOptions};

/// What `fgmpc bag info` found.
#[derive(Debug)]
pub struct InfoOutcome {
    /// The text to print (`ros2 bag info` layout, plus the fgmpc run it records).
    pub text: String,
    /// `None` for a valid bag; for a damaged or unfinished one, what the strict reader said.
    pub damage: Option<BagError>,
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The name `info` prints for a bag: its MCAP file's (for a folder, the file in it).
fn bag_file_name(path: &Path) -> String {
    match mpc_bag::locate_lenient(path) {
        Ok(found) => file_name(&found.file),
        Err(_) => file_name(path),
    }
}

/// The line `info` adds for a bag folder.
fn folder_line(path: &Path, out: &mut String) {
    if !path.is_dir() {
        return;
    }
    let _ = match mpc_bag::read_metadata(path) {
        Ok(m) => writeln!(
            out,
            "Bag folder:        {} ({}, rosbag2 metadata version {}, {} file)",
            path.display(),
            mpc_bag::METADATA_FILE,
            m.version,
            m.relative_file_paths.len()
        ),
        Err(_) => writeln!(
            out,
            "Bag folder:        {} (no usable {})",
            path.display(),
            mpc_bag::METADATA_FILE
        ),
    };
}

/// What to call the output of `repair` in the hint: a folder for a folder.
fn fixed_hint(path: &Path) -> &'static str {
    if path.is_dir() {
        "FIXED/"
    } else {
        "FIXED.mcap"
    }
}

fn info_text(bag: &Bag, name: &str) -> String {
    let mut text = BagInfo::of(bag, name).to_string();
    if !text.ends_with('\n') {
        text.push('\n');
    }
    text
}

/// The `fgmpc` metadata of a bag (controller, plant, mode), as `info` prints it.
fn fgmpc_lines(bag: &Bag, out: &mut String) {
    match bag.metadata_named("fgmpc") {
        Some(m) => {
            let get = |k: &str| m.entries.get(k).map_or("?", String::as_str);
            let _ = writeln!(
                out,
                "fgmpc run:         plant {}, {} time, {} s simulated; controller in metadata \
                 'fgmpc' ({} lines of YAML): `fgmpc replay` can check it",
                get("plant"),
                get("mode"),
                get("duration_s"),
                get("controller").lines().count()
            );
        }
        None => {
            let _ = writeln!(
                out,
                "fgmpc run:         none (no metadata record 'fgmpc': not recorded by `fgmpc run`, \
                 `fgmpc replay` cannot rebuild its controller)"
            );
        }
    }
}

/// Reads `path` strictly and summarises it; when the strict reader refuses the file but the
/// lenient one can read a complete part of it, summarises that part and reports the damage.
///
/// # Errors
/// A file that is not even partly a ROS 2 MCAP bag (empty, not MCAP, foreign profile, damaged
/// before its first complete chunk): the error names what and where.
pub fn info(path: &Path) -> Result<InfoOutcome> {
    info_with(path, ReadLimits::default())
}

/// [`info`] with other [`ReadLimits`] (`--max-decompressed`).
///
/// # Errors
/// As [`info`], and a bag that would decompress past the limits.
pub fn info_with(path: &Path, limits: ReadLimits) -> Result<InfoOutcome> {
    let name = bag_file_name(path);
    match Bag::open_with(path, limits) {
        Ok(bag) => {
            let mut text = info_text(&bag, &name);
            folder_line(path, &mut text);
            fgmpc_lines(&bag, &mut text);
            Ok(InfoOutcome { text, damage: None })
        }
        Err(strict) => {
            if matches!(strict, BagError::Io { .. }) {
                return Err(strict).with_context(|| format!("bag info {}", path.display()));
            }
            let bag = match Bag::recover_with(path, limits) {
                Ok(bag) => bag,
                Err(_) => {
                    return Err(strict)
                        .with_context(|| format!("{} is not a usable bag", path.display()))
                }
            };
            let mut text = format!(
                "DAMAGED OR UNFINISHED BAG: {strict}\n\
                 Readable part (up to the last complete chunk) follows; \
                 `fgmpc bag repair {} -o {}` rewrites it as a complete bag.\n",
                path.display(),
                fixed_hint(path)
            );
            if let Some(r) = bag.recovery() {
                let _ = writeln!(
                    text,
                    "Recovered:         {} messages in {} chunks; reading stopped at byte offset {} \
                     ({} bytes unused): {}",
                    bag.message_count(),
                    bag.chunk_count(),
                    r.stopped_at,
                    r.dropped_bytes,
                    r.reason
                );
            }
            text.push_str(&info_text(&bag, &name));
            folder_line(path, &mut text);
            fgmpc_lines(&bag, &mut text);
            Ok(InfoOutcome {
                text,
                damage: Some(strict),
            })
        }
    }
}

/// What `fgmpc bag repair` did, as it prints it.
#[derive(Debug)]
pub struct RepairOutcome {
    /// The text to print.
    pub text: String,
    /// Messages written to the output.
    pub messages: u64,
}

/// Rewrites the readable part of `input` (all of a valid bag; up to the last complete chunk of a
/// damaged one) as a complete bag `output`, metadata records included. The output names itself
/// in its rosbag2 metadata. Either may be a bag folder: `input` a folder with or without its
/// `metadata.yaml`, `output` a path ending in `/` or an existing folder, which gets
/// `OUT_0.mcap` and a `metadata.yaml` with the counts written.
///
/// # Errors
/// `input` equals `output`, or the input is not even partly a ROS 2 bag (the error names what and
/// where), or the output cannot be written.
pub fn repair(input: &Path, output: &Path) -> Result<RepairOutcome> {
    repair_with(input, output, ReadLimits::default())
}

/// [`repair`] with other [`ReadLimits`] (`--max-decompressed`).
///
/// # Errors
/// As [`repair`], and an input that would decompress past the limits.
pub fn repair_with(input: &Path, output: &Path, limits: ReadLimits) -> Result<RepairOutcome> {
    let same = |a: &Path, b: &Path| {
        a == b || (b.exists() && std::fs::canonicalize(a).ok() == std::fs::canonicalize(b).ok())
    };
    // The files themselves too: a folder's MCAP file given as the output, or the folder whose
    // file is the input.
    let input_file =
        mpc_bag::locate_lenient(input).map_or_else(|_| input.to_path_buf(), |f| f.file);
    let output_file = if mpc_bag::is_folder_path(output) {
        mpc_bag::folder_file_name(output).map_or_else(|_| output.to_path_buf(), |n| output.join(n))
    } else {
        output.to_path_buf()
    };
    if same(input, output) || same(&input_file, &output_file) || same(&input_file, output) {
        bail!(
            "bag repair: the output {} is the input; write the repaired bag to another file or \
             folder",
            output.display()
        );
    }
    let report = mpc_bag::repair_with(input, output, WriterOptions::default(), limits)
        .with_context(|| format!("bag repair {} -o {}", input.display(), output.display()))?;
    let mut text = String::new();
    match &report.recovery {
        None => {
            let _ = writeln!(
                text,
                "{} was complete: {} messages in {} chunks rewritten to {}",
                input.display(),
                report.messages,
                report.chunks_read,
                output.display()
            );
        }
        Some(r) => {
            let _ = writeln!(
                text,
                "{}: reading stopped at byte offset {} ({}); {} bytes after it dropped",
                input.display(),
                r.stopped_at,
                r.reason,
                r.dropped_bytes
            );
            let _ = writeln!(
                text,
                "recovered {} messages from {} complete chunks into {}",
                report.messages,
                report.chunks_read,
                output.display()
            );
        }
    }
    if mpc_bag::is_folder_path(output) {
        let _ = writeln!(
            text,
            "bag folder {}: {} and {} written",
            output.display(),
            file_name(&output_file),
            mpc_bag::METADATA_FILE
        );
    }
    let _ = writeln!(
        text,
        "{} metadata record(s) copied; the output passes the strict reader",
        report.metadata_copied
    );
    // Check the claim just made.
    Bag::open_with(output, limits).with_context(|| format!("re-reading {}", output.display()))?;
    Ok(RepairOutcome {
        text,
        messages: report.messages,
    })
}

/// `fgmpc bag …`.
#[derive(Debug, clap::Subcommand)]
pub enum BagCommand {
    /// Topics, types, counts, duration, chunks and the fgmpc run a bag records (like
    /// `ros2 bag info`); for a damaged or unfinished bag, its readable part and where it stops
    /// (exit status 1).
    Info {
        /// The bag: an .mcap file, or a rosbag2 bag folder (its metadata.yaml names the .mcap
        /// file; a folder without one, an unfinished recording, is read as damaged).
        file: std::path::PathBuf,
        /// Most bytes all chunks together may decompress to (default: 256 × the file size,
        /// at least 64 MiB, at most 16 GiB): a bound against hostile files.
        #[arg(long, value_name = "BYTES")]
        max_decompressed: Option<u64>,
    },
    /// Rewrites the readable part of a damaged or unfinished bag (a killed recorder: up to its
    /// last complete chunk) as a complete bag: a file, or a bag folder with a metadata.yaml of
    /// the counts written (`ros2 bag reindex` for a folder whose recorder was killed).
    Repair {
        /// The damaged bag: an .mcap file or a bag folder (with or without metadata.yaml).
        input: std::path::PathBuf,
        /// Where to write the repaired bag: an .mcap file, or a bag folder (a path ending in `/`
        /// or an existing folder: OUT/OUT_0.mcap and OUT/metadata.yaml). Not the input.
        #[arg(short = 'o', long = "output")]
        output: std::path::PathBuf,
        /// As for `info`.
        #[arg(long, value_name = "BYTES")]
        max_decompressed: Option<u64>,
    },
}

fn limits(max_decompressed: Option<u64>) -> ReadLimits {
    max_decompressed.map_or_else(ReadLimits::default, ReadLimits::with_total)
}

/// Runs `fgmpc bag …`; returns the exit status.
///
/// # Errors
/// As [`info`] and [`repair`].
pub fn command(cmd: BagCommand) -> Result<i32> {
    match cmd {
        BagCommand::Info {
            file,
            max_decompressed,
        } => {
            let outcome = info_with(&file, limits(max_decompressed))?;
            print!("{}", outcome.text);
            Ok(i32::from(outcome.damage.is_some()))
        }
        BagCommand::Repair {
            input,
            output,
            max_decompressed,
        } => {
            print!(
                "{}",
                repair_with(&input, &output, limits(max_decompressed))?.text
            );
            Ok(0)
        }
    }
}
