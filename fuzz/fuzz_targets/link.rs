//! `cargo +nightly fuzz run link`: see fgmpc_tests::fuzz_entry::link.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fgmpc_tests::fuzz_entry::link(data));
