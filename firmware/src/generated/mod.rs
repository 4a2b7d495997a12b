//! Controller constants generated from the host design (f32, in flash). Regenerated and diffed
//! by `tests/tests/firmware_qemu.rs`; never edited by hand. Written by `fgmpc codegen quadrotor|ph`.

// Laid out by the generator, which the regenerate-and-diff test compares byte for byte.
#[rustfmt::skip]
pub mod quadrotor;
#[rustfmt::skip]
pub mod ph;
