//! `cargo +nightly fuzz run ros_args`: see fgmpc_tests::fuzz_entry::ros_args.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fgmpc_tests::fuzz_entry::ros_args(data));
