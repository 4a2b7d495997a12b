//! `cargo +nightly fuzz run controller_yaml`: see fgmpc_tests::fuzz_entry::controller_yaml.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fgmpc_tests::fuzz_entry::controller_yaml(data));
