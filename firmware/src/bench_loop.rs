//! The constrained linear law along a recorded closed loop (feature `bench-loop`; the generated
//! file `FGMPC_CONTROLLER` names must carry the loop, as `tests/tests/firmware_constrained_speed.rs`
//! appends it).

use crate::bench::{heapless_name, measure, report, Measured};
use crate::counter::Counter;
use core::fmt::Write;
use core::hint::black_box;

/// The constrained law along a recorded closed loop (the generated file must
/// carry `BENCH_LOOP_STEPS`, `BENCH_LOOP_STATES` and `BENCH_LOOP_REFERENCES`): the
/// law is reset, fed the recorded states and references in order (k = 0 cold, then warm-started
/// with the generated settings, its own previous input as u(k−1)), and every step is timed on
/// its own. The sequence is replayed [`LOOP_REPS`] times from the reset, so each step's count is
/// resolved to 40 / `LOOP_REPS` instructions. Prints the warm steps' (k ≥ 1) median and maximum
/// as `bench NAME_step_constrained_warm_median|max` lines, then every step's instructions and
/// active-set iterations.
#[inline(never)]
pub fn constrained_loop_bench<K: Counter>(counter: &K, out: &mut impl Write) -> core::fmt::Result {
    use crate::app::LinkLaw;
    use crate::control::LinearLaw;
    use crate::generated::linear::{
        BENCH_LOOP_REFERENCES, BENCH_LOOP_STATES, BENCH_LOOP_STEPS, NAME, NU, NX, NY,
    };
    let Ok(mut mpc) = LinearLaw::new(crate::control::linear_settings()) else {
        return writeln!(out, "bench linear loop: controller data rejected");
    };
    let mut totals = [0u32; BENCH_LOOP_STEPS];
    let mut iterations = [0u32; BENCH_LOOP_STEPS];
    let mut input = [0f32; NU];
    for _ in 0..black_box(LOOP_REPS) {
        mpc.reset();
        for k in 0..BENCH_LOOP_STEPS {
            let x = &BENCH_LOOP_STATES[k * NX..(k + 1) * NX];
            let r = &BENCH_LOOP_REFERENCES[k * NY..(k + 1) * NY];
            let s = counter.now();
            let summary = mpc.step(black_box(x), black_box(r), &mut input);
            totals[k] += counter.since(s);
            iterations[k] = summary.map_or(u32::MAX, |s| u32::from(s.iterations));
        }
    }
    // Each step's total over the repetitions, less the counter's own cost (a reading pair
    // around nothing, the same number of times).
    let pair = measure(counter, LOOP_REPS, || {
        let s = counter.now();
        black_box(counter.since(s));
    })
    .total;
    for t in totals.iter_mut() {
        *t = t.saturating_sub(pair);
    }
    let mut warm = [0u32; BENCH_LOOP_STEPS];
    let w = BENCH_LOOP_STEPS - 1;
    warm[..w].copy_from_slice(&totals[1..]);
    warm[..w].sort_unstable();
    let median = if w % 2 == 1 {
        warm[w / 2]
    } else {
        (warm[w / 2 - 1] + warm[w / 2]) / 2
    };
    let max = warm[..w].iter().copied().max().unwrap_or(0);
    let mut name = heapless_name::<48>();
    let _ = write!(name, "{NAME}_step_constrained_warm_median");
    report::<K>(
        out,
        name.as_str(),
        Measured {
            reps: LOOP_REPS,
            total: median,
        },
    )?;
    name.len = 0;
    let _ = write!(name, "{NAME}_step_constrained_warm_max");
    report::<K>(
        out,
        name.as_str(),
        Measured {
            reps: LOOP_REPS,
            total: max,
        },
    )?;
    write!(out, "  loop steps={BENCH_LOOP_STEPS} instructions=[")?;
    for (k, t) in totals.iter().enumerate() {
        let p = Measured {
            reps: LOOP_REPS,
            total: *t,
        }
        .per_call_tenths();
        write!(
            out,
            "{}{}.{}",
            if k == 0 { "" } else { ", " },
            p / 10,
            p % 10
        )?;
    }
    write!(out, "] iterations=[")?;
    for (k, i) in iterations.iter().enumerate() {
        write!(out, "{}{i}", if k == 0 { "" } else { ", " })?;
    }
    writeln!(out, "]")
}

/// Replays of the recorded loop in [`constrained_loop_bench`].
pub const LOOP_REPS: u32 = 4;
