//! Shared helpers for the cross-crate tests.
pub mod firmware;
pub mod fuzz_entry;
pub use mpc_ros::netns;
pub mod python;
