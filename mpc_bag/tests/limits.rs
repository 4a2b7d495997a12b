//! What a hostile bag may ask of the reader is bounded (mpc_bag::ReadLimits): a small file of
//! repeated, well-compressed chunks used to make `fgmpc bag info` decompress gigabytes (a 64 KB
//! bag: 2.6 GB of memory, 9.6 s); a chunk may declare at most 1 GiB; one DataEnd record (each
//! hashed the whole file before it).

use mpc_bag::{repair_bytes, Bag, BagError, ReadLimits, RecordKind, WriterOptions};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![op];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

fn header() -> Vec<u8> {
    let mut b = string("ros2");
    b.extend(string("hostile"));
    record(0x01, &b)
}

/// A zstd chunk whose records are `size` bytes of empty unknown-opcode (0x80) records: legal
/// (readers skip unknown opcodes), and compressed a few thousand times.
fn bomb_chunk(size: usize) -> Vec<u8> {
    let records: Vec<u8> = (0..size / 9).flat_map(|_| record(0x80, &[])).collect();
    let compressed = zstd::bulk::compress(&records, 1).unwrap();
    let mut b = Vec::new();
    b.extend_from_slice(&0u64.to_le_bytes());
    b.extend_from_slice(&0u64.to_le_bytes());
    b.extend_from_slice(&(records.len() as u64).to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend(string("zstd"));
    b.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
    b.extend(compressed);
    record(0x06, &b)
}

fn file(records: &[Vec<u8>]) -> Vec<u8> {
    let mut f = MAGIC.to_vec();
    f.extend(header());
    for r in records {
        f.extend_from_slice(r);
    }
    f.extend(record(0x0F, &0u32.to_le_bytes()));
    let mut footer = Vec::new();
    footer.extend_from_slice(&0u64.to_le_bytes());
    footer.extend_from_slice(&0u64.to_le_bytes());
    footer.extend_from_slice(&0u32.to_le_bytes());
    f.extend(record(0x02, &footer));
    f.extend_from_slice(MAGIC);
    f
}

#[test]
fn repeated_compressed_chunks_cannot_decompress_past_the_total_limit() {
    // 40 chunks of 8 MiB each: 320 MiB from a file of a few hundred KB.
    let chunk = bomb_chunk(8 << 20);
    let bytes = file(&vec![chunk.clone(); 40]);
    assert!(bytes.len() < 400_000, "{}", bytes.len());
    let limit = ReadLimits::default().total_for(bytes.len() as u64);
    assert_eq!(limit, 64 << 20, "a small file gets the 64 MiB floor");
    for lenient in [false, true] {
        let err = if lenient {
            Bag::from_bytes_lenient(&bytes).unwrap_err()
        } else {
            Bag::from_bytes(&bytes).unwrap_err()
        };
        let BagError::LimitExceeded {
            at, needed, limit, ..
        } = &err
        else {
            panic!("expected LimitExceeded, got {err}");
        };
        assert_eq!(at.kind, RecordKind::Chunk);
        // Eight chunks fit in 64 MiB; the ninth is refused before it is decompressed.
        assert_eq!(at.offset as usize, 8 + header().len() + 8 * chunk.len());
        assert_eq!(*needed, 9 * ((8 << 20) / 9 * 9));
        assert_eq!(*limit, 64 << 20);
        let text = err.to_string();
        assert!(text.contains("ReadLimits::total_for"), "{text}");
        assert!(text.contains("Chunk record at byte offset"), "{text}");
    }
    let err = repair_bytes(&bytes, WriterOptions::default(), ReadLimits::default()).unwrap_err();
    assert!(matches!(err, BagError::LimitExceeded { .. }), "{err}");
    // A caller that trusts the file raises the limit.
    let bytes = file(&vec![chunk; 12]);
    assert!(Bag::from_bytes(&bytes).is_err());
    let bag = Bag::from_bytes_with(&bytes, ReadLimits::with_total(100 << 20)).unwrap();
    assert_eq!(bag.chunk_count(), 12);
    assert_eq!(bag.decompressed_bytes(), 12 * ((8 << 20) / 9 * 9));
}

#[test]
fn a_chunk_may_declare_at_most_the_chunk_limit() {
    let mut chunk = bomb_chunk(1 << 16);
    // Declared uncompressed size: 2 GiB (the body starts 9 bytes into the record).
    chunk[9 + 16..9 + 24].copy_from_slice(&(2u64 << 30).to_le_bytes());
    let err = Bag::from_bytes(&file(&[chunk])).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("ReadLimits::max_chunk_uncompressed")
            && text.contains("2147483648 bytes, above the limit of 1073741824"),
        "{text}"
    );
}

#[test]
fn a_second_data_end_is_refused() {
    let data_end = record(0x0F, &0u32.to_le_bytes());
    let err = Bag::from_bytes(&file(&[data_end])).unwrap_err();
    assert!(err.to_string().contains("a second DataEnd record"), "{err}");
}

#[test]
fn the_shipped_bags_decompress_far_inside_the_default_expansion() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../bags");
    for name in ["quadrotor_hover.mcap", "ph_setpoints.mcap"] {
        let bag = Bag::open(dir.join(name)).unwrap();
        let ratio = bag.decompressed_bytes() as f64 / bag.file_size() as f64;
        println!(
            "{name}: {} B decompress to {} B ({ratio:.1}×)",
            bag.file_size(),
            bag.decompressed_bytes()
        );
        assert!(
            ratio * 10.0 < ReadLimits::default().max_expansion as f64,
            "{name}: {ratio}"
        );
    }
}
