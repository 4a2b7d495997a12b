//! Controller constants generated from the host design (f32, in flash). Regenerated and diffed
//! by `tests/tests/firmware_qemu.rs`; never edited by hand. Written by `fgmpc codegen`.

/// The linear MPC's constants: `quadrotor.rs` here (method §3.1, the default image), or the file
/// `FGMPC_CONTROLLER` names at build time (`fgmpc codegen --config FILE`: any linear model that
/// fits the board; see `build.rs`). Every linear law of the firmware is built from this module.
// Laid out by the generator, which the regenerate-and-diff test compares byte for byte; the
// literals are exact f32 values as printed (some happen to be within an ulp of π).
#[rustfmt::skip]
#[allow(clippy::excessive_precision, clippy::unreadable_literal, clippy::approx_constant)]
pub mod linear {
    include!(env!("FGMPC_LINEAR_CONSTANTS"));
}
#[rustfmt::skip]
pub mod ph;
