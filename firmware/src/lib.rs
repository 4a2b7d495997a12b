//! fgmpc firmware application, shared by the `lm4f120` board binary and the `qemu` binary.
//!
//! Board setup (clocks, UART, timers) lives in each binary's `board` module; everything here is
//! plain logic over the [`mpc_core::link`] protocol, a [`counter::Counter`] and a
//! [`app::LinkLaw`] (the core's control law in its generic owner, adapted to the link), so the two binaries run the same code.
#![no_std]
#![warn(missing_docs)]

pub mod app;
pub mod bench;
#[cfg(feature = "bench-loop")]
pub mod bench_loop;
pub mod control;
pub mod counter;
pub mod generated;
pub mod laws;
pub mod ph;
pub mod selftest;
