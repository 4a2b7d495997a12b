//! A profiling driver for the box-only quadrotor's warm-started solve (issue 13 §3): the paper
//! scenario's controller with its horizons (`-- NC`, default 3: n = 4·Nc) in its decoupled
//! blocks, 0 FGM iterations and up to 12 finish rounds from the shifted previous plan, the
//! setting with which `cargo bench -p fgmpc --bench horizon_scaling` finds it fastest. The first
//! 40 samples of the closed loop are run once by the controller (recording each step's f and
//! starting point), then [`replay`] runs `box_blocks::solve` alone on them `PASSES` times, each
//! result checked bit for bit against the controller's:
//!
//! ```text
//! cargo build --release -p mpc_core --example box_warm_profile
//! valgrind --tool=callgrind --toggle-collect='*replay*' \
//!     target/release/examples/box_warm_profile 3 20
//! valgrind --tool=callgrind --toggle-collect='*whole_steps*' \
//!     target/release/examples/box_warm_profile 3 20 step
//! ```
//!
//! Arguments: Nc (default 3), passes (default 20), and `step` to time the whole control step
//! instead ([`whole_steps`]: forming f, the warm start, the solve and the step's bookkeeping, on
//! the recorded inputs). Prints the finish rounds per sample, the
//! instructions' denominator (samples replayed) and the median of single timed calls in µs.

use std::hint::black_box;
use std::time::Instant;

use mpc_core::box_blocks::{self, BoxBlocks};
use mpc_core::controller::Settings;
use mpc_core::design::quadrotor::{paper_problem, PREDICTION_HORIZON};
use mpc_core::design::{Design, HostController, Preconditioner, Problem};
use mpc_core::fgm::FgmSettings;
use mpc_core::plant::quadrotor::{QuadrotorParams, SAMPLE_TIME_S};
use mpc_core::sim::closed_loop::run_quadrotor_paper_start;

const STEPS: usize = 40;

/// What each step's solve was given, and what the controller returned.
struct Recorded {
    f: Vec<Vec<f64>>,
    start: Vec<Vec<f64>>,
    solution: Vec<Vec<f64>>,
    rounds: Vec<u32>,
}

/// What the controller was given at each sample.
type Inputs = mpc_core::sim::closed_loop::ControllerInputs;

fn record(design: &Design, settings: Settings<f64>) -> (Recorded, Inputs) {
    let buffers = design.buffers::<f64>();
    let data = buffers.data().expect("consistent buffers");
    let n = design.n();
    let u0 = mpc_core::design::quadrotor::paper_scenario(&QuadrotorParams::default()).u_prev;
    // The loop once with the controller, to get its states; then step by step again below.
    let mut c = HostController::new(&buffers, settings, &u0).expect("buffers");
    let trajectory = run_quadrotor_paper_start(&mut c, STEPS, SAMPLE_TIME_S).expect("runs");
    let inputs = trajectory.controller_inputs(&u0);
    let mut c = HostController::new(&buffers, settings, &u0).expect("buffers");
    let mut rec = Recorded {
        f: vec![],
        start: vec![],
        solution: vec![],
        rounds: vec![],
    };
    for k in 0..STEPS {
        c.set_input(&inputs.u_prev[k]);
        let mut start = c.state.solution().to_vec();
        if k > 0 {
            data.shift_warm_start(&mut start);
        } else {
            data.cold_start(c.state.input(), &mut start);
        }
        let report = c.step(&inputs.x[k], &inputs.y[k], &inputs.r[k]);
        rec.f.push(c.work.linear_term(n).to_vec());
        rec.start.push(start);
        rec.solution.push(c.state.solution().to_vec());
        rec.rounds.push(report.polish_rounds);
    }
    (rec, inputs)
}

/// The whole control step along the recorded inputs, each result checked against the record.
#[inline(never)]
fn whole_steps(
    c: &mut HostController<'_, f64>,
    inputs: &Inputs,
    rec: &Recorded,
    times: &mut [Vec<f64>],
) {
    c.restart();
    for (k, times) in times.iter_mut().enumerate() {
        c.set_input(&inputs.u_prev[k]);
        let t = Instant::now();
        black_box(c.step(black_box(&inputs.x[k]), &inputs.y[k], &inputs.r[k]));
        times.push(t.elapsed().as_secs_f64() * 1e6);
        assert_eq!(c.state.solution(), &rec.solution[k][..], "sample {k}");
    }
}

#[inline(never)]
fn replay(
    blocks: &BoxBlocks<'_, f64>,
    rec: &Recorded,
    settings: &Settings<f64>,
    scratch: (&mut [f64], &mut [f64], &mut [f64], &mut [f64]),
    times: &mut [Vec<f64>],
) {
    let (z, w, gradient, polish) = scratch;
    for (k, times) in times.iter_mut().enumerate() {
        z.copy_from_slice(&rec.start[k]);
        let t = Instant::now();
        box_blocks::solve(
            blocks,
            black_box(&rec.f[k]),
            z,
            w,
            gradient,
            polish,
            &settings.fgm,
            settings.polish_rounds,
        );
        times.push(t.elapsed().as_secs_f64() * 1e6);
        let same = z
            .iter()
            .zip(&rec.solution[k])
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "sample {k}: the replay differs from the controller");
    }
}

fn main() {
    let all: Vec<String> = std::env::args().skip(1).collect();
    let step_mode = all.iter().any(|a| a == "step");
    let args: Vec<usize> = all
        .iter()
        .filter(|a| *a != "step")
        .map(|a| a.parse().expect("Nc and passes are integers"))
        .collect();
    let nc = args.first().copied().unwrap_or(3);
    let passes = args.get(1).copied().unwrap_or(20);
    let problem = Problem {
        prediction_horizon: PREDICTION_HORIZON.max(nc),
        control_horizon: nc,
        ..paper_problem(&QuadrotorParams::default())
    };
    let design = Design::new(problem, Preconditioner::Jacobi).expect("designs");
    let settings = Settings {
        fgm: FgmSettings {
            max_iterations: 0,
            tolerance: 0.0,
        },
        warm_start: true,
        polish_rounds: 12,
    };
    let (rec, inputs) = record(&design, settings);
    let buffers = design.buffers::<f64>();
    let data = buffers.data().expect("consistent buffers");
    let blocks = *data.blocks().expect("the quadrotor's decoupled blocks");
    let n = design.n();
    let (mut z, mut w, mut g) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut polish = vec![0.0; blocks.scratch_len()];
    // Room for every pass up front: no allocation inside the profiled functions.
    let mut times: Vec<Vec<f64>> = (0..STEPS).map(|_| Vec::with_capacity(passes)).collect();
    if step_mode {
        let u0 = mpc_core::design::quadrotor::paper_scenario(&QuadrotorParams::default()).u_prev;
        let mut c = HostController::new(&buffers, settings, &u0).expect("buffers");
        for _ in 0..passes {
            whole_steps(&mut c, &inputs, &rec, &mut times);
        }
    }
    for _ in 0..if step_mode { 0 } else { passes } {
        replay(
            &blocks,
            &rec,
            &settings,
            (&mut z, &mut w, &mut g, &mut polish),
            &mut times,
        );
    }
    let mut medians: Vec<f64> = times
        .iter_mut()
        .map(|t| {
            t.sort_by(f64::total_cmp);
            t[t.len() / 2]
        })
        .collect();
    println!(
        "n = {n}, {} blocks, {passes} passes of {STEPS} samples ({} solves); finish rounds per sample: {:?}",
        blocks.count(),
        passes * STEPS,
        rec.rounds
    );
    medians.sort_by(f64::total_cmp);
    println!(
        "per sample (median of the passes' single calls): median {:.3} µs, worst {:.3} µs (timer included)",
        medians[STEPS / 2],
        medians[STEPS - 1]
    );
}
