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
/// The fuzzy pH MPC's constants: `ph.rs` here (method §3.3, the default image), or the file
/// `FGMPC_PH_CONTROLLER` names at build time (`fgmpc codegen --config FILE` of a fuzzy pH file,
/// e.g. with input-rate bounds: `RATE_LIMITED`, `RATE_MAX`; see `build.rs`, which copies the
/// file without its inner attributes into `OUT_DIR`).
#[rustfmt::skip]
#[allow(clippy::excessive_precision, clippy::unreadable_literal, clippy::approx_constant)]
pub mod ph {
    include!(env!("FGMPC_PH_CONSTANTS"));
}
