//! Cost counters: DWT cycles on the board, instructions under QEMU.

use mpc_core::link::CountKind;

/// A free-running counter used to time a control step or a benchmark.
pub trait Counter {
    /// What the counts are. Under QEMU they are instructions, not cycles.
    const KIND: CountKind;

    /// Counts per tick of the underlying timer (the resolution of one reading).
    const RESOLUTION: u32;

    /// The current reading.
    fn now(&self) -> u32;

    /// Counts elapsed since `start` (a reading of [`Counter::now`]), wrap-around handled.
    fn since(&self, start: u32) -> u32;
}

/// Name of a count kind for human-readable output.
pub fn unit(kind: CountKind) -> &'static str {
    match kind {
        CountKind::None => "(not measured)",
        CountKind::Cycles => "cycles",
        CountKind::Instructions => "instructions",
    }
}
