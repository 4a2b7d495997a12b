//! `cargo +nightly fuzz run bag_repair`: see fgmpc_tests::fuzz_entry::bag_repair.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fgmpc_tests::fuzz_entry::bag_repair(data));
