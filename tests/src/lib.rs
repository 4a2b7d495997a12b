//! Shared helpers for the cross-crate tests.
pub mod firmware;
pub use mpc_ros::netns;
pub mod python;
