//! fgmpc core: condensed, input-constrained linear MPC with integral action, solved online by
//! Nesterov's fast gradient method (Novak & Chalupa, "Implementation Aspects of Embedded MPC with
//! Fast Gradient Method"; corrections in SPEC.md).
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

pub mod controller;
#[cfg(feature = "design")]
pub mod design;
pub mod fgm;
pub mod fuzzy;
pub mod kalman;
#[cfg(feature = "design")]
pub mod kalman_design;
pub mod link;
#[cfg(feature = "oracle")]
pub mod oracle;
pub mod plant;
pub mod real;
#[cfg(feature = "sim")]
pub mod sim;
