//! The ROS 2 simulator node (SPEC 5): one nonlinear plant (quadrotor or pH reactor) stepped with
//! a zero-order-hold command, publishing its state and `/clock` in simulated time, in lockstep
//! with the controller or paced against the wall clock.
//!
//! - [`convert`]: messages ↔ plant vectors (also used by `mpc_node`), unit-tested without DDS.
//! - [`config`]: the node's parameters.
//! - [`run`]: the simulation loop.
//! - [`signals`]: SIGINT/SIGTERM as a stop flag.
#![warn(missing_docs)]

pub mod config;
pub mod convert;
pub mod run;
pub mod signals;
