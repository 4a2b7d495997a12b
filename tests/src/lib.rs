//! Shared helpers for the cross-crate tests.
pub mod firmware;
pub mod netns;
