//! The constrained quadrotor step on the board (issue 10, "Speed"): the rate- and tilt-limited
//! quadrotor of `examples/quadrotor_limited.yaml` (n = 12, m = 60 rows) generated with
//! `fgmpc codegen --config` (`fgmpc::codegen::write_spec`, into `target/firmware-speed/`), a
//! recorded closed loop appended to the generated file (`BENCH_LOOP_STATES`,
//! `BENCH_LOOP_REFERENCES`: the states and references the host's f32 controller saw on the
//! nonlinear plant from the paper's tilted start, [`STEPS`] samples), and the firmware built with
//! it; QEMU's `bench` mode then times the cold k = 0 step (`quadrotor_step_constrained`) and every
//! step of the replayed loop (k = 0 cold, then warm-started), printing the warm steps' median and
//! maximum. The counts are deterministic (`-icount shift=0`: two runs print the same) and must
//! stay within 2 % of the documented figures; the board's iterations per step must equal the host
//! f32 controller's.
//!
//! A missing `qemu-system-arm` fails this test (with the install line); only
//! `FGMPC_SKIP_QEMU=1` skips it (`fgmpc_tests::require_qemu!`).

use fgmpc::codegen::write_spec;
use fgmpc::qemu_bench::{parse_bench, qemu_bench_output};
use fgmpc_tests::firmware::firmware_dir;
use fgmpc_tests::{repo_root, require_qemu};
use mpc_core::design::codegen::Target;
use mpc_core::design::quadrotor::paper_scenario;
use mpc_core::design::{ControllerSpec, HostController};
use mpc_core::plant::quadrotor::QuadrotorParams;
use mpc_core::sim::closed_loop::run_quadrotor_paper_start;
use std::fmt::Write as _;

/// Samples of the recorded loop (2 s at Ts = 50 ms: the transient, where the tilt limit and the
/// rate bounds are active).
const STEPS: usize = 40;

/// The documented instruction counts (per step; method §2.4.3, firmware/README): cold k = 0,
/// warm median, warm maximum. The counts are deterministic (two runs must print the same), and
/// each must stay within 2 % of its figure (code layout elsewhere moves them by a few tens).
const EXPECTED: [f64; 3] = [55_936.0, 17_990.0, 37_080.0];

/// The goal of issue 10 for the constrained step: 60 000 instructions. Every step meets it: the
/// cold k = 0 step and the warm-started steps along the loop (median and maximum).
const STEP_GOAL: f64 = 60_000.0;

/// `cargo build --release --features bench-loop` in firmware/ with `FGMPC_CONTROLLER=file`.
fn build_with_loop(target_dir: &std::path::Path, file: &std::path::Path) {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = std::process::Command::new(cargo)
        .args([
            "build",
            "--release",
            "--locked",
            "--bin",
            "qemu",
            "--features",
            "bench-loop",
        ])
        .current_dir(firmware_dir())
        .env("CARGO_TARGET_DIR", target_dir)
        .env("FGMPC_CONTROLLER", file)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .expect("run cargo in firmware/");
    assert!(
        status.success(),
        "firmware build with the recorded loop failed"
    );
}

#[test]
fn constrained_quadrotor_step_cold_and_along_the_loop() {
    require_qemu!();
    let path = repo_root().join("examples/quadrotor_limited.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let spec = ControllerSpec::from_yaml(&text, &path.display().to_string()).unwrap();
    let ControllerSpec::Linear(config) = &spec else {
        panic!("quadrotor_limited.yaml is a linear controller configuration")
    };
    let root = repo_root().join("target/firmware-speed");
    let dir = root.join("quadrotor_limited");
    let (file, _) = write_spec(Target::Linear, &spec, &dir).expect("fgmpc codegen --config");

    // The host's f32 controller on the nonlinear plant from the paper's start.
    let design = config.design().unwrap();
    let b32 = design.buffers::<f32>();
    let scenario = paper_scenario(&QuadrotorParams::default());
    let u0: Vec<f32> = scenario.u_prev.iter().map(|v| *v as f32).collect();
    let mut host = HostController::with_law(&b32, config.law(), &u0).unwrap();
    let t = run_quadrotor_paper_start(&mut host, STEPS, config.sample_time).unwrap();
    let host_iterations: Vec<u32> = t.samples.iter().map(|s| s.control.iterations).collect();
    let table = |name: &str, rows: Vec<&Vec<f64>>| {
        let width = rows[0].len();
        let mut s = format!(
            "/// Recorded loop, row-major by sample.\npub static {name}: [f32; {}] = [\n",
            rows.len() * width
        );
        for row in rows {
            for v in row {
                write!(s, "{:?}, ", *v as f32).unwrap();
            }
            s.push('\n');
        }
        s.push_str("];\n");
        s
    };
    let mut generated = std::fs::read_to_string(&file).unwrap();
    write!(
        generated,
        "\n/// Samples of the recorded closed loop (tests/tests/firmware_constrained_speed.rs).\n\
         pub const BENCH_LOOP_STEPS: usize = {STEPS};\n{}{}",
        table(
            "BENCH_LOOP_STATES",
            t.samples.iter().map(|s| &s.controller_state).collect()
        ),
        table(
            "BENCH_LOOP_REFERENCES",
            t.samples.iter().map(|s| &s.reference).collect()
        )
    )
    .unwrap();
    std::fs::write(&file, generated).unwrap();

    build_with_loop(&root.join("cargo-target"), &file);
    let image = root.join("cargo-target/thumbv7em-none-eabihf/release/qemu");
    let bench = qemu_bench_output(&image).expect("bench mode of the image");
    let again = qemu_bench_output(&image).expect("bench mode of the image");
    assert_eq!(bench, again, "instruction counts must repeat exactly");
    let lines = parse_bench(&bench);
    let count = |name: &str| {
        lines
            .iter()
            .find(|l| l.name == name)
            .unwrap_or_else(|| panic!("no bench line {name} in\n{bench}"))
            .instructions
    };
    let cold = count("quadrotor_step_constrained");
    let median = count("quadrotor_step_constrained_warm_median");
    let max = count("quadrotor_step_constrained_warm_max");
    let detail = bench
        .lines()
        .find_map(|l| l.strip_prefix("  loop steps="))
        .expect("the loop's detail line");
    let list = |key: &str| -> Vec<f64> {
        let s = detail.split(key).nth(1).unwrap();
        s[..s.find(']').unwrap()]
            .split(", ")
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let per_step = list("instructions=[");
    let board_iterations: Vec<u32> = list("iterations=[").iter().map(|v| *v as u32).collect();
    println!(
        "constrained quadrotor on QEMU: cold k = 0 {cold} instructions; warm k = 1 … {}: median \
         {median}, max {max}",
        STEPS - 1
    );
    println!("per step: {per_step:?}");
    println!("iterations per step (board): {board_iterations:?}");
    let warm_iterations = &board_iterations[1..];
    println!(
        "warm iterations: mean {:.2}, max {}",
        warm_iterations.iter().sum::<u32>() as f64 / warm_iterations.len() as f64,
        warm_iterations.iter().max().unwrap()
    );
    assert_eq!(board_iterations, host_iterations, "board against host f32");
    for (got, figure) in [cold, median, max].iter().zip(EXPECTED) {
        assert!(
            (got - figure).abs() <= 0.02 * figure,
            "{got} instructions, the documented figure is {figure}: update method §2.4.3 and \
             firmware/README (cold, warm median, warm max: {cold}, {median}, {max})"
        );
    }
    assert!(
        cold <= STEP_GOAL && median <= STEP_GOAL && max <= STEP_GOAL,
        "cold {cold}, warm median {median}, max {max}"
    );
}
