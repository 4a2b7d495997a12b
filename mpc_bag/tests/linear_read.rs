//! Reading a bag is linear in its chunk count: the work measure is the bytes the reader
//! allocates (a counting global allocator; deterministic, no clock), which must not grow with
//! the number of chunks the same messages are split into. The reader used to copy its whole
//! state for every chunk, so a one-hour recording in one-second chunks (3 273 of them here)
//! allocated over a thousand times what the same messages in one chunk did.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::sync::atomic::{AtomicU64, Ordering};

use mpc_bag::{Bag, BagWriter, Compression, Qos, TopicSpec, WriterOptions};

struct Counting;

static ALLOCATED: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATED.fetch_add(layout.size() as u64, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATED.fetch_add(new_size as u64, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// One hour of a 10 Hz Float64 topic, chunked every second (3 600 chunks) or never (1 chunk).
fn hour(chunk_duration_ns: Option<u64>) -> Vec<u8> {
    let options = WriterOptions {
        compression: Compression::None,
        chunk_size: u64::MAX,
        chunk_duration_ns,
        file_name: Some("hour.mcap".into()),
        ..WriterOptions::default()
    };
    let mut w = BagWriter::new(Cursor::new(Vec::new()), options).unwrap();
    let topic = w
        .add_topic(&TopicSpec {
            topic: "/ph/reference".into(),
            type_name: "std_msgs/msg/Float64".into(),
            schema_text: "float64 data\n".into(),
            offered_qos_profiles: Qos::reliable(1).to_yaml(),
        })
        .unwrap();
    for k in 0..36_000u64 {
        let t = k * 100_000_000;
        let mut cdr = vec![0, 1, 0, 0];
        cdr.extend_from_slice(&(k as f64).to_le_bytes());
        w.write(topic, t, t, &cdr).unwrap();
    }
    w.finish().unwrap().into_inner()
}

fn allocated_reading(bytes: &[u8]) -> (u64, Bag) {
    let before = ALLOCATED.load(Ordering::Relaxed);
    let bag = Bag::from_bytes(bytes).unwrap();
    (ALLOCATED.load(Ordering::Relaxed) - before, bag)
}

#[test]
fn reading_allocates_the_same_for_one_chunk_and_for_3600() {
    let one = hour(None);
    let many = hour(Some(1_000_000_000));
    let (one_bytes, one_bag) = allocated_reading(&one);
    let (many_bytes, many_bag) = allocated_reading(&many);
    println!(
        "allocated reading: 1 chunk {one_bytes} B, {} chunks {many_bytes} B",
        many_bag.chunk_count()
    );
    assert_eq!(one_bag.chunk_count(), 1);
    assert!(many_bag.chunk_count() > 3_000, "{}", many_bag.chunk_count());
    assert_eq!(one_bag.message_count(), 36_000);
    assert_eq!(many_bag.message_count(), 36_000);
    // The 3 600-chunk file is larger (message indexes, chunk headers) and its messages Vec
    // grows the same way: allow 3×, far below the ~1 600× of a per-chunk copy.
    assert!(
        many_bytes <= 3 * one_bytes,
        "reading {} chunks allocated {many_bytes} bytes, one chunk {one_bytes}",
        many_bag.chunk_count()
    );
}
