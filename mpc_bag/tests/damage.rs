//! Bad input: every kind of damage gets a clear error naming the record and offset, never a
//! panic; the lenient reader recovers what precedes the damage.

mod common;

use std::collections::BTreeMap;
use std::io::Cursor;

use common::*;
use mpc_bag::{Bag, BagError, RecordKind, WriterOptions};

/// (opcode, offset, body length) of every top-level record, walking the framing.
fn records(bytes: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        out.push((bytes[pos], pos, len));
        if bytes[pos] == 0x02 {
            break;
        }
        pos += 9 + len;
    }
    out
}

fn small_chunks() -> WriterOptions {
    WriterOptions {
        chunk_size: 500,
        ..WriterOptions::default()
    }
}

#[test]
fn empty_file_and_non_mcap_are_named() {
    let e = Bag::from_bytes(&[]).unwrap_err();
    assert!(matches!(e, BagError::Empty), "{e}");
    assert_eq!(e.to_string(), "empty file: 0 bytes, not an MCAP bag");

    let e = Bag::from_bytes(b"bag,topic,value\n1,/x,2\n").unwrap_err();
    assert!(matches!(e, BagError::BadMagic { offset: 0, .. }), "{e}");
    assert!(
        e.to_string()
            .contains("not an MCAP file: bad magic at byte offset 0"),
        "{e}"
    );
    assert!(Bag::from_bytes_lenient(b"PK\x03\x04").is_err());
}

#[test]
fn truncation_at_every_offset_is_an_error_and_recovery_is_monotone() {
    let bytes = sample_bag(small_chunks());
    let full = Bag::from_bytes(&bytes).unwrap().message_count();
    let data_end = records(&bytes)
        .iter()
        .find(|r| r.0 == 0x0F)
        .map(|r| r.1)
        .unwrap();
    let mut last_recovered = 0;
    for len in 0..bytes.len() {
        let cut = &bytes[..len];
        let e = Bag::from_bytes(cut).expect_err("a truncated bag must not open strictly");
        let text = e.to_string();
        assert!(
            matches!(
                e,
                BagError::Empty | BagError::Truncated { .. } | BagError::MissingFooter { .. }
            ),
            "cut at {len}: {text}"
        );
        assert!(len == 0 || text.contains("offset"), "cut at {len}: {text}");
        if let Ok(bag) = Bag::from_bytes_lenient(cut) {
            let n = bag.message_count();
            assert!(n >= last_recovered, "cut at {len}: {n} < {last_recovered}");
            assert!(bag.recovery().is_some(), "cut at {len}");
            if len >= data_end {
                assert_eq!(n, full, "cut at {len}, after the data section");
            }
            last_recovered = n;
        } else {
            // Only a file cut inside its magic or Header is beyond recovery.
            assert!(len < 8 + 9 + 40, "cut at {len} not recovered");
        }
    }
    assert_eq!(last_recovered, full);
}

#[test]
fn corrupted_chunk_is_named_with_its_offset_and_recovery_stops_before_it() {
    let bytes = sample_bag(small_chunks());
    let chunks: Vec<_> = records(&bytes)
        .into_iter()
        .filter(|r| r.0 == 0x06)
        .collect();
    assert!(chunks.len() >= 4);
    let (_, offset, len) = chunks[2];
    // Count the messages of the chunks before the damaged one from an intact prefix.
    let before = Bag::from_bytes_lenient(&bytes[..offset])
        .unwrap()
        .message_count();

    // A flipped byte in the compressed records: the decompressor or the CRC catches it.
    let mut bad = bytes.clone();
    bad[offset + 9 + len - 3] ^= 0x5a;
    let e = Bag::from_bytes(&bad).unwrap_err();
    match &e {
        BagError::Crc { at, .. } | BagError::Decompress { at, .. } => {
            assert_eq!(at.kind, RecordKind::Chunk);
            assert_eq!(at.offset, offset as u64);
        }
        other => panic!("expected a chunk CRC or decompression error, got {other}"),
    }
    assert!(
        e.to_string()
            .contains(&format!("Chunk record at byte offset {offset}")),
        "{e}"
    );
    let bag = Bag::from_bytes_lenient(&bad).unwrap();
    assert_eq!(bag.message_count(), before);
    assert_eq!(bag.recovery().unwrap().stopped_at, offset as u64);

    // The chunk header's CRC itself.
    let mut bad = bytes.clone();
    bad[offset + 9 + 24] ^= 0x01;
    let e = Bag::from_bytes(&bad).unwrap_err();
    assert!(
        matches!(
            e,
            BagError::Crc {
                what: "chunk data",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn missing_footer_is_named() {
    let bytes = sample_bag(WriterOptions::default());
    let data_end = records(&bytes).iter().find(|r| r.0 == 0x0F).unwrap().1;
    let e = Bag::from_bytes(&bytes[..data_end]).unwrap_err();
    assert!(
        matches!(e, BagError::MissingFooter { offset } if offset == data_end as u64),
        "{e}"
    );
    assert!(e.to_string().starts_with("missing footer"), "{e}");
    let bag = Bag::from_bytes_lenient(&bytes[..data_end]).unwrap();
    assert_eq!(bag.message_count(), 2 * SAMPLES + 4);
    // Closing magic damaged.
    let mut bad = bytes.clone();
    let n = bad.len();
    bad[n - 2] = b'X';
    let e = Bag::from_bytes(&bad).unwrap_err();
    assert!(
        matches!(e, BagError::BadMagic { offset, .. } if offset == n as u64 - 8),
        "{e}"
    );
}

fn foreign_bag(profile: &str, schema_encoding: &str, message_encoding: &str) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .profile(profile)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w
        .add_schema("pkg/msg/Thing", schema_encoding, b"{}")
        .unwrap();
    let ch = w
        .add_channel(schema, "/thing", message_encoding, &BTreeMap::new())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        },
        b"\x00\x01\x00\x00{\"a\": 1}",
    )
    .unwrap();
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn foreign_bags_are_named_in_strict_and_lenient_mode() {
    let plain = foreign_bag("", "jsonschema", "json");
    for read in [Bag::from_bytes, Bag::from_bytes_lenient] {
        let e = read(&plain).unwrap_err();
        assert!(matches!(e, BagError::ForeignProfile { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("not a ROS 2 bag: Header record at byte offset 8 has profile \"\""),
            "{e}"
        );
        let e = read(&foreign_bag("ros2", "jsonschema", "cdr")).unwrap_err();
        assert!(
            matches!(&e, BagError::ForeignSchema { encoding, .. } if encoding == "jsonschema"),
            "{e}"
        );
        assert!(
            e.to_string().contains("Schema record at byte offset"),
            "{e}"
        );
        let e = read(&foreign_bag("ros2", "ros2msg", "json")).unwrap_err();
        assert!(
            matches!(&e, BagError::ForeignEncoding { topic, encoding, .. }
                if topic == "/thing" && encoding == "json"),
            "{e}"
        );
        assert!(
            e.to_string().contains("Channel record at byte offset"),
            "{e}"
        );
    }
    // The same writer with ROS 2 settings gives a bag this reader accepts.
    let ok = Bag::from_bytes(&foreign_bag("ros2", "ros2msg", "cdr")).unwrap();
    assert_eq!(ok.message_count(), 1);
}

#[test]
fn random_byte_flips_never_panic_and_never_pass_the_strict_reader() {
    let bytes = sample_bag(small_chunks());
    let full = Bag::from_bytes(&bytes).unwrap().message_count();
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    for round in 0..2000 {
        let mut bad = bytes.clone();
        let flips = 1 + rng.next() % 3;
        for _ in 0..flips {
            let at = (rng.next() % bad.len() as u64) as usize;
            let bit = 1u8 << (rng.next() % 8);
            bad[at] ^= bit;
        }
        // Every byte of a finished bag is covered by a CRC, the framing or the magic.
        assert!(
            Bag::from_bytes(&bad).is_err(),
            "round {round}: damage not detected"
        );
        if let Ok(bag) = Bag::from_bytes_lenient(&bad) {
            assert!(bag.message_count() <= full, "round {round}");
        }
    }
    // Random garbage behind a valid magic.
    for round in 0..500 {
        let len = (rng.next() % 300) as usize;
        let mut garbage = b"\x89MCAP0\r\n".to_vec();
        garbage.extend((0..len).map(|_| rng.next() as u8));
        if round % 2 == 0 && garbage.len() > 9 {
            garbage[8] = 0x01; // pretend a Header starts here
        }
        assert!(Bag::from_bytes(&garbage).is_err());
        let _ = Bag::from_bytes_lenient(&garbage);
    }
}
