//! `cargo +nightly fuzz run params_file`: see fgmpc_tests::fuzz_entry::params_file.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fgmpc_tests::fuzz_entry::params_file(data));
