//! `cargo +nightly fuzz run cdr`: see fgmpc_tests::fuzz_entry::cdr.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fgmpc_tests::fuzz_entry::cdr(data));
