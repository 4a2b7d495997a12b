//! `cargo +nightly fuzz run bag_read`: see fgmpc_tests::fuzz_entry::bag_read.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fgmpc_tests::fuzz_entry::bag_read(data));
