//! Benchmarks timed with a [`Counter`]: DWT cycles on the board, instructions under QEMU.
//!
//! Each benchmark runs its function `reps` times between two counter readings and subtracts the
//! cost of the same loop around an empty function, so the figure is the function's own cost.
//! Under QEMU the counter ticks once per 40 instructions, so repeating the call also refines the
//! resolution to 40 / `reps` instructions.

use crate::counter::{unit, Counter};
use core::fmt::Write;
use core::hint::black_box;
use mpc_core::decimal::Fixed;
use mpc_core::link::{
    crc32, encode, serialize, Decoder, Measurement, Message, Vector, MAX_ENCODED, MAX_FRAME,
    MAX_REFERENCE, MAX_STATE,
};

/// Cycles per instruction assumed to turn QEMU instruction counts into an estimated time on the
/// 80 MHz board, in tenths (15 = 1.5: flash wait states at 80 MHz, 2-cycle loads, 3-cycle vmla).
/// An assumption, stated wherever it is used; DWT on the board gives real cycles.
pub const ASSUMED_CPI_TENTHS: u32 = 15;

/// One benchmark result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Measured {
    /// Calls timed.
    pub reps: u32,
    /// Counts for all calls, loop overhead subtracted.
    pub total: u32,
}

impl Measured {
    /// Counts per call in tenths.
    pub fn per_call_tenths(&self) -> u32 {
        (u64::from(self.total) * 10 / u64::from(self.reps.max(1))) as u32
    }
}

/// Times `reps` calls of `f`, minus the same loop around an empty function.
pub fn measure<K: Counter>(counter: &K, reps: u32, mut f: impl FnMut()) -> Measured {
    let start = counter.now();
    for _ in 0..black_box(reps) {
        black_box(());
    }
    let empty = counter.since(start);
    let start = counter.now();
    for _ in 0..black_box(reps) {
        f();
    }
    let full = counter.since(start);
    Measured {
        reps,
        total: full.saturating_sub(empty),
    }
}

/// Prints one result line: `bench <name> reps=R total=T per_call=P.p <unit>`, plus, for
/// instruction counts, the estimated time at 80 MHz with [`ASSUMED_CPI_TENTHS`].
pub fn report<K: Counter>(out: &mut impl Write, name: &str, m: Measured) -> core::fmt::Result {
    let p = m.per_call_tenths();
    write!(
        out,
        "bench {name} reps={} total={} per_call={}.{} {}",
        m.reps,
        m.total,
        p / 10,
        p % 10,
        unit(K::KIND)
    )?;
    if K::KIND == mpc_core::link::CountKind::Instructions {
        // us = instructions * CPI / 80 MHz; in tenths of a microsecond.
        let tenth_us = u64::from(p) * u64::from(ASSUMED_CPI_TENTHS) / 800;
        write!(
            out,
            " est_at_80MHz_cpi{}.{}={}.{}us",
            ASSUMED_CPI_TENTHS / 10,
            ASSUMED_CPI_TENTHS % 10,
            tenth_us / 10,
            tenth_us % 10
        )?;
    }
    writeln!(out)
}

fn full_measurement() -> Message {
    let mut state = [0f32; MAX_STATE];
    for (i, x) in state.iter_mut().enumerate() {
        *x = i as f32 * 0.25 - 1.0;
    }
    Message::Measurement(Measurement {
        seq: 12345,
        stamp_ns: Some(1_000_000_000),
        state: Vector::from_slice(&state).unwrap_or_default(),
        reference: Vector::from_slice(&[1.0; MAX_REFERENCE]).unwrap_or_default(),
    })
}

/// Link benchmarks: CRC-32 over the largest raw frame, encoding it, and decoding it byte by byte.
pub fn link_benches<K: Counter>(counter: &K, out: &mut impl Write) -> core::fmt::Result {
    let msg = full_measurement();
    let mut raw = [0u8; MAX_FRAME];
    let n = serialize(&msg, &mut raw);
    let m = measure(counter, 100, || {
        black_box(crc32(black_box(&raw[..n - 4])));
    });
    report::<K>(out, "crc32_113B", m)?;

    let mut frame = [0u8; MAX_ENCODED];
    let m = measure(counter, 100, || {
        black_box(encode(black_box(&msg), &mut frame).ok());
    });
    report::<K>(out, "encode_measurement_16x8", m)?;

    let len = encode(&msg, &mut frame).unwrap_or(0);
    let mut decoder = Decoder::new();
    let mut frames = 0u32;
    let m = measure(counter, 100, || {
        for &b in black_box(&frame[..len]) {
            if let Some(Ok(msg)) = decoder.push(b) {
                frames += u32::from(matches!(msg, Message::Measurement(_)));
            }
        }
    });
    black_box(frames);
    report::<K>(out, "decode_measurement_16x8", m)
}

/// Iteration counts benchmarked for the linear law's step (Table I's 5, 10, 30, 60 and between).
pub const LINEAR_ITERATIONS: [u32; 8] = [5, 10, 15, 20, 25, 30, 40, 60];

/// The linear law's benchmark scenario, generated with its constants: for the quadrotor the
/// paper's k = 0 scenario (method §3.1: initial state, hover reference at (0, 0, 1) with zero
/// angles), for another linear model a unit step on every output from rest.
pub use crate::generated::linear::{SCENARIO_REFERENCE, SCENARIO_STATE};

/// One control step of the linear law (measurement → input, the whole `LinkLaw::step`: y = C x,
/// linear term, cold start, plain FGM with Jacobi scaling) at its benchmark scenario, for each of
/// [`LINEAR_ITERATIONS`] (the paper's method), then once with the generated settings (FGM +
/// exact active-set finish). Each timed call starts from the same cold state; the reset is timed
/// separately and subtracted. Names: `NAME_step_itK` with the generated `NAME` (`quadrotor` for
/// the default image). A law with constraints beyond the box is benchmarked once,
/// `NAME_step_constrained`.
pub fn linear_benches<K: Counter>(counter: &K, out: &mut impl Write) -> core::fmt::Result {
    use crate::generated::linear::NAME;
    use mpc_core::controller::Settings;
    let mut name = heapless_name::<40>();
    if crate::control::CONSTRAINED {
        // The step is the constrained QP's dual active-set solve (cold, from λ = 0, at k = 0),
        // whatever the FGM settings: one bench with the generated ones.
        let _ = write!(name, "{NAME}_step_constrained");
        linear_bench(
            counter,
            out,
            name.as_str(),
            crate::control::linear_settings(),
        )?;
        #[cfg(feature = "bench-loop")]
        crate::bench_loop::constrained_loop_bench(counter, out)?;
        return Ok(());
    }
    for iterations in LINEAR_ITERATIONS {
        name.len = 0;
        let _ = write!(name, "{NAME}_step_it{iterations}");
        linear_bench(counter, out, name.as_str(), Settings::plain(iterations))?;
    }
    // The generated settings (warm start has nothing to start from at k = 0, so this is the
    // FGM plus the exact active-set finish).
    let settings = crate::control::linear_settings();
    name.len = 0;
    let _ = write!(
        name,
        "{NAME}_step_it{}_finish{}",
        settings.fgm.max_iterations, settings.polish_rounds
    );
    linear_bench(counter, out, name.as_str(), settings)
}

/// One iteration count; kept out of line so that the loop above does not give each unrolled
/// pass its own copy of the controller on the stack.
#[inline(never)]
fn linear_bench<K: Counter>(
    counter: &K,
    out: &mut impl Write,
    name: &str,
    settings: mpc_core::controller::Settings<f32>,
) -> core::fmt::Result {
    use crate::app::LinkLaw;
    use crate::control::LinearLaw;
    use crate::generated::linear::NU;

    const REPS: u32 = 10;
    let Ok(mut mpc) = LinearLaw::new(settings) else {
        return writeln!(out, "bench linear: controller data rejected");
    };
    let mut input = [0f32; NU];
    let mut summary = None;
    let with_step = measure(counter, REPS, || {
        mpc.reset();
        summary = mpc.step(
            black_box(&SCENARIO_STATE),
            black_box(&SCENARIO_REFERENCE),
            &mut input,
        );
    });
    let reset_only = measure(counter, REPS, || {
        mpc.reset();
        black_box(&mpc);
    });
    let m = Measured {
        reps: REPS,
        total: with_step.total.saturating_sub(reset_only.total),
    };
    report::<K>(out, name, m)?;
    if let Some(s) = summary {
        write!(
            out,
            "  status={} iterations={} objective={} u=[",
            s.status.code(),
            s.iterations,
            Fixed(mpc.objective(), 6),
        )?;
        for (i, &u) in input.iter().enumerate() {
            write!(out, "{}{}", if i == 0 { "" } else { ", " }, Fixed(u, 6))?;
        }
        writeln!(out, "]")?;
    }
    Ok(())
}

/// A small fixed-capacity string for benchmark names (no heap).
pub(crate) struct NameBuf<const N: usize> {
    buf: [u8; N],
    pub(crate) len: usize,
}

pub(crate) fn heapless_name<const N: usize>() -> NameBuf<N> {
    NameBuf {
        buf: [0; N],
        len: 0,
    }
}

impl<const N: usize> NameBuf<N> {
    pub(crate) fn as_str(&self) -> &str {
        core::str::from_utf8(&self.buf[..self.len]).unwrap_or("?")
    }
}

impl<const N: usize> Write for NameBuf<N> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let dst = self
            .buf
            .get_mut(self.len..self.len + s.len())
            .ok_or(core::fmt::Error)?;
        dst.copy_from_slice(s.as_bytes());
        self.len += s.len();
        Ok(())
    }
}

/// pH scenarios of the benchmark: `(name, measured state ‖ pH, reference pH)`. The states are
/// the steady states at pH 7.0 and 4.5 (method §3.2; the Fig. 9 programme starts at 7 and steps to
/// 4.5; qB = 0.369 23 and 0.258 28 L/min), so the scheduling variable `φ = ½ (pH + pHʳ)` lands between two membership peaks and
/// two local models are valid.
pub const PH_SCENARIOS: [(&str, [f32; 4], f32); 2] = [
    (
        "ph7_to_4.5",
        [8.764_045e-4, 5.393_258e-4, 6.741_573e-4, 7.0],
        4.5,
    ),
    (
        "ph4.5_to_6.5",
        [9.536_852e-4, 4.105_246e-4, 5.131_558e-4, 4.5],
        6.5,
    ),
];

/// One whole fuzzy pH control step (measurement → input: Δx, memberships, for every valid local
/// model H(λ), 1/Lh, c, the linear term, cold start and the FGM with the generated iteration
/// count, then the blend), for each of [`PH_SCENARIOS`] with the generated memberships, and once
/// with memberships under which all six local models are valid and solved (the paper's cost).
/// Each timed call starts from the same cold state; the reset is timed separately and
/// subtracted.
pub fn ph_benches<K: Counter>(counter: &K, out: &mut impl Write) -> core::fmt::Result {
    use crate::ph::{ph_data, ph_data_all_models_valid, ph_settings};
    let mut name = heapless_name::<48>();
    for (label, state, reference) in PH_SCENARIOS {
        name.len = 0;
        let _ = write!(
            name,
            "ph_step_{label}_it{}",
            ph_settings().fgm.max_iterations
        );
        ph_bench(
            counter,
            out,
            name.as_str(),
            ph_data(),
            ph_settings(),
            &state,
            reference,
        )?;
    }
    let (_, state, reference) = PH_SCENARIOS[0];
    name.len = 0;
    let _ = write!(
        name,
        "ph_step_all6_models_it{}",
        ph_settings().fgm.max_iterations
    );
    ph_bench(
        counter,
        out,
        name.as_str(),
        ph_data_all_models_valid(),
        ph_settings(),
        &state,
        reference,
    )
}

/// FGM iteration budgets of the Fig. 8 benchmark (the host's `fgmpc fig8` uses the same).
pub const FIG8_ITERATIONS: [u32; 5] = [10, 25, 50, 100, 200];

/// Paper Fig. 8 on the target: one fuzzy pH step with all six local models valid (the paper
/// solves every local model each sample), cold start, the paper's plain FGM budget `i_max`
/// (no early exit: tolerance 0) for each of [`FIG8_ITERATIONS`], at the first scenario of
/// [`PH_SCENARIOS`]. Names `fig8_npNP_itI` with the generated horizon; build the image with
/// another `FGMPC_PH_CONTROLLER` for other horizons.
pub fn fig8_benches<K: Counter>(counter: &K, out: &mut impl Write) -> core::fmt::Result {
    use crate::ph::ph_data_all_models_valid;
    use mpc_core::controller::Settings;
    let (_, state, reference) = PH_SCENARIOS[0];
    let mut name = heapless_name::<48>();
    for iterations in FIG8_ITERATIONS {
        name.len = 0;
        let _ = write!(name, "fig8_np{}_it{iterations}", crate::generated::ph::NP);
        ph_bench(
            counter,
            out,
            name.as_str(),
            ph_data_all_models_valid(),
            Settings::plain(iterations),
            &state,
            reference,
        )?;
    }
    Ok(())
}

#[inline(never)]
fn ph_bench<K: Counter>(
    counter: &K,
    out: &mut impl Write,
    name: &str,
    data: Result<mpc_core::fuzzy::FuzzyData<'static, f32>, mpc_core::fgm::SetupError>,
    settings: mpc_core::controller::Settings<f32>,
    state: &[f32; 4],
    reference: f32,
) -> core::fmt::Result {
    use crate::app::LinkLaw;
    use crate::generated::ph::U_INITIAL;
    use crate::ph::PhFuzzyMpc;

    const REPS: u32 = 4;
    let Ok(mut mpc) = data.and_then(|d| PhFuzzyMpc::with_data(d, settings)) else {
        return writeln!(out, "bench ph: controller data rejected");
    };
    let reference = [reference];
    let mut input = [0f32; 1];
    let mut summary = None;
    let mut w = [0f32; crate::generated::ph::MODELS];
    let mut solved = 0;
    let with_step = measure(counter, REPS, || {
        mpc.reset_to(&U_INITIAL);
        summary = mpc.step(black_box(state), black_box(&reference), &mut input);
        w.copy_from_slice(mpc.validities());
        solved = mpc.models_solved();
    });
    let reset_only = measure(counter, REPS, || {
        mpc.reset_to(&U_INITIAL);
        black_box(&mpc);
    });
    let m = Measured {
        reps: REPS,
        total: with_step.total.saturating_sub(reset_only.total),
    };
    report::<K>(out, name, m)?;
    if let Some(s) = summary {
        writeln!(
            out,
            "  status={} models_solved={} iterations={} u=[{}] w=[{}, {}, {}, {}, {}, {}]",
            s.status.code(),
            solved,
            s.iterations,
            Fixed(input[0], 6),
            Fixed(w[0], 3),
            Fixed(w[1], 3),
            Fixed(w[2], 3),
            Fixed(w[3], 3),
            Fixed(w[4], 3),
            Fixed(w[5], 3)
        )?;
    }
    Ok(())
}
