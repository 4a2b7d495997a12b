//! Your own controller on the board. A model that is not the quadrotor — the AFTI-16 of
//! `examples/afti16.yaml` (continuous, 4 states, 2 inputs, 2 outputs, Np = 10, Nc = 3, inputs
//! within ±25°) — goes through `fgmpc codegen --config` (`fgmpc::codegen::write_spec`, into its
//! own directory), the firmware is built with it (`FGMPC_CONTROLLER`, into its own target
//! directory: the committed `firmware/src/generated/` and `firmware/target/` are not touched),
//! and the QEMU image closes a loop on the discretised plant through the link backend (what
//! `fgmpc run … --backend qemu` uses): every command bit-identical to the host's f32 controller,
//! with its status, iteration count and constrained-QP report (what the node publishes on
//! `mpc/constraints`). Twice: with the file's soft attack-angle limit (the constrained law, the
//! dual active-set solve on the board) and without it (box only: FGM and the exact finish). The generated file's flash and RAM estimate (computed from the dimensions)
//! must cover the image built from it: linker flash, static RAM plus the stack high-water mark
//! QEMU measures.
//!
//! A missing `qemu-system-arm` fails these tests (with the install line); only
//! `FGMPC_SKIP_QEMU=1` skips them (`fgmpc_tests::require_qemu!`).

use fgmpc::codegen::write_spec;
use fgmpc::qemu_bench::{parse_bench, parse_link_stack_high_water, qemu_bench_output};
use fgmpc_tests::firmware::{build_firmware, image_memory};
use fgmpc_tests::{repo_root, require_qemu};
use mpc_core::design::codegen::Target;
use mpc_core::design::config::budget;
use mpc_core::design::{ControllerConfig, ControllerSpec, HostController};
use mpc_node::backend::{Backend, ConstraintReport};
use mpc_node::link::{connect, LinkSpec};
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Duration;

/// `examples/afti16.yaml`, with or without its soft output limit.
fn afti16(limited: bool) -> ControllerConfig {
    let path = repo_root().join("examples/afti16.yaml");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let ControllerSpec::Linear(mut config) =
        ControllerSpec::from_yaml(&text, &path.display().to_string()).expect("afti16.yaml")
    else {
        panic!("afti16.yaml is a linear controller configuration")
    };
    assert!(
        config.output_limits.is_some() && config.input_rate_max.is_none(),
        "the example's constraints changed: adapt this test"
    );
    if !limited {
        config.output_limits = None;
        config.constraint_solver = None;
    }
    config
}

/// Generates `config` into `target/firmware-own/NAME/linear.rs`, builds the firmware with it and
/// returns the directory, which then holds copies of both images (`qemu`, `lm4f120`). One build
/// at a time: the two tests share one target directory (and its compiled dependencies).
fn build_with(name: &str, config: &ControllerConfig) -> PathBuf {
    static BUILD: Mutex<()> = Mutex::new(());
    let root = repo_root().join("target/firmware-own");
    let dir = root.join(name);
    let spec = ControllerSpec::Linear(config.clone());
    let (file, _) = write_spec(Target::Linear, &spec, &dir).expect("fgmpc codegen --config");
    assert_eq!(file, dir.join("linear.rs"));
    let _one = BUILD.lock().unwrap_or_else(|e| e.into_inner());
    let target = root.join("cargo-target");
    build_firmware(&target, Some(&file));
    for image in ["qemu", "lm4f120"] {
        std::fs::copy(
            target.join("thumbv7em-none-eabihf/release").join(image),
            dir.join(image),
        )
        .expect("copy the image");
    }
    dir
}

/// The loop: from rest (x = 0, u(−1) = 0), attack angle 0° and a pitch step to 10° (the
/// example's scenario), `steps` samples of 50 ms on the ZOH discretisation the design uses,
/// driven by the board's commands, each compared bit for bit with the host's f32 controller
/// fed the same f32 state. Returns the outputs along the loop.
fn closed_loop(config: &ControllerConfig, image: PathBuf, steps: usize) -> Vec<[f64; 2]> {
    let spec = ControllerSpec::Linear(config.clone());
    let design = config.design().expect("design");
    let model = &design.problem.model;
    let (nx, nu) = (model.nx(), model.nu());
    let buffers = design.buffers::<f32>();
    let mut host = HostController::with_law(&buffers, config.law::<f32>(), &vec![0.0; nu])
        .expect("host f32 controller");
    let mut board = connect(
        &LinkSpec::Qemu { image: Some(image) },
        &spec,
        &vec![0.0; nu],
    )
    .expect("connect to the QEMU firmware");
    // Parity, not timing, is the point here: a loaded test machine gets a generous deadline.
    board.set_deadline(Duration::from_secs(10));
    assert_eq!(usize::from(board.board().n_state), nx);
    let c32: Vec<f32> = (0..model.ny())
        .flat_map(|i| (0..nx).map(move |j| model.c[(i, j)] as f32))
        .collect();
    let reference = [0.0, 10.0];
    let r32 = [0.0f32, 10.0];
    // x(k+1) = A x(k) + B u(k), row by row.
    let advance = |x: &[f64], u: &[f64]| -> Vec<f64> {
        (0..nx)
            .map(|i| {
                (0..nx).map(|j| model.a[(i, j)] * x[j]).sum::<f64>()
                    + (0..nu).map(|j| model.b[(i, j)] * u[j]).sum::<f64>()
            })
            .collect()
    };
    let mut x = vec![0.0; nx];
    let mut outputs = Vec::new();
    for k in 0..steps {
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        // The board's y = C x, in f32 and in the same order.
        let y32: Vec<f32> = c32
            .chunks(nx)
            .map(|row| row.iter().zip(&x32).map(|(c, x)| c * x).sum())
            .collect();
        let report = host.step(&x32, &y32, &r32);
        let y: Vec<f64> = (0..model.ny())
            .map(|i| (0..nx).map(|j| model.c[(i, j)] * x[j]).sum())
            .collect();
        let out = board
            .step(&x, &y, &reference)
            .unwrap_or_else(|e| panic!("step {k}: {e} (host: {:?})", report.status));
        let host_u: Vec<f64> = host.input().iter().map(|&u| f64::from(u)).collect();
        assert_eq!(
            out.input.iter().map(|u| u.to_bits()).collect::<Vec<_>>(),
            host_u.iter().map(|u| u.to_bits()).collect::<Vec<_>>(),
            "step {k}: board {:?} host f32 {host_u:?}",
            out.input
        );
        assert_eq!(
            (out.status, out.iterations),
            (report.status, report.iterations),
            "step {k}"
        );
        // The constrained report the Command carries (mpc/constraints): the host f32 law's
        // (none from a box-only law).
        assert_eq!(
            out.constraints,
            report.constraints.as_ref().map(ConstraintReport::from_core),
            "step {k}"
        );
        outputs.push([y[0], y[1]]);
        x = advance(&x, &host_u);
    }
    outputs
}

/// What the generated file promises (flash, RAM from the dimensions) against the built image:
/// linker flash, and static RAM plus the stack high-water mark of the link application that
/// QEMU's `bench` mode measures. Returns the bench output.
fn estimate_covers_the_image(config: &ControllerConfig, dir: &std::path::Path) -> String {
    let design = config.design().unwrap();
    let b = design.buffers::<f32>();
    let c = config
        .constraints(&design)
        .unwrap()
        .map(|c| c.buffers::<f32>());
    let estimate = budget::LM4F120.footprint(&budget::LinearFootprint::of(&b, c.as_ref()));
    let (flash, static_ram) = image_memory(&dir.join("lm4f120"));
    let bench = qemu_bench_output(&dir.join("qemu")).expect("bench mode of the image");
    let stack = parse_link_stack_high_water(&bench).expect("stack high-water line");
    println!(
        "{}: estimate {estimate}; built: flash {flash} B, RAM {static_ram} B static + {stack} B \
         stack",
        dir.display()
    );
    assert!(
        flash <= estimate.flash,
        "flash {flash} B > estimate {estimate}"
    );
    assert!(
        static_ram + stack <= estimate.ram,
        "RAM {static_ram} + {stack} B > estimate {estimate}"
    );
    // The law's state and workspace are the static RAM (plus 8 B of the board's own).
    assert!(
        static_ram >= estimate.law_ram && static_ram <= estimate.law_ram + 16,
        "static RAM {static_ram} B, the law's {} B",
        estimate.law_ram
    );
    bench
}

/// The documented k = 0 step counts of the AFTI-16 under QEMU (firmware/README step 3, method
/// §2.4.3): box only (`linear_step_it30_finish8`) and with its soft attack limit
/// (`linear_step_constrained`). Each must stay within 2 % of its figure (code layout elsewhere
/// moves counts by a few; a change of the solver's work moves them by more, and then the
/// documents are updated with the test).
const AFTI16_STEP_INSTRUCTIONS: [(&str, f64); 2] = [
    ("linear_step_it30_finish8", 11_188.0),
    ("linear_step_constrained", 13_912.0),
];

fn check_documented_count(name: &str, measured: f64) {
    let (_, documented) = AFTI16_STEP_INSTRUCTIONS
        .iter()
        .find(|(n, _)| *n == name)
        .expect("a documented bench line");
    let drift = (measured - documented).abs() / documented;
    assert!(
        drift <= 0.02,
        "{name}: {measured} instructions, documented {documented} (drift {:.1} % > 2 %): update \
         firmware/README.md, docs/method.md and this test",
        100.0 * drift
    );
}

#[test]
fn afti16_box_only_on_the_board_matches_the_host_bit_for_bit() {
    require_qemu!();
    let config = afti16(false);
    let dir = build_with("afti16_box", &config);
    let text = std::fs::read_to_string(dir.join("linear.rs")).unwrap();
    assert!(text.contains("pub const NX: usize = 4;") && !text.contains("CONSTRAINED"));
    let bench = estimate_covers_the_image(&config, &dir);
    let lines = parse_bench(&bench);
    let step = lines
        .iter()
        .find(|l| l.name == "linear_step_it30_finish8")
        .expect("the linear law's bench line");
    println!(
        "AFTI-16 box only, k = 0 step: {} instructions",
        step.instructions
    );
    check_documented_count(&step.name, step.instructions);
    let y = closed_loop(&config, dir.join("qemu"), 60);
    let pitch = y.last().unwrap()[1];
    println!("AFTI-16 box only: 60 commands bit-identical; pitch after 3 s {pitch:.4}°");
    assert!((pitch - 10.0).abs() < 0.5, "pitch {pitch}");
}

#[test]
fn afti16_with_its_attack_limit_on_the_board_matches_the_host_bit_for_bit() {
    require_qemu!();
    let config = afti16(true);
    let dir = build_with("afti16", &config);
    let text = std::fs::read_to_string(dir.join("linear.rs")).unwrap();
    assert!(text.contains("pub const CONSTRAINED: bool = true;"));
    let bench = estimate_covers_the_image(&config, &dir);
    let lines = parse_bench(&bench);
    let step = lines
        .iter()
        .find(|l| l.name == "linear_step_constrained")
        .expect("the constrained step's bench line");
    println!(
        "AFTI-16 with the attack limit, k = 0 step: {} instructions",
        step.instructions
    );
    check_documented_count(&step.name, step.instructions);
    let y = closed_loop(&config, dir.join("qemu"), 60);
    let worst_attack = y.iter().map(|o| o[0].abs()).fold(0.0, f64::max);
    let pitch = y.last().unwrap()[1];
    println!(
        "AFTI-16 with the attack limit: 60 commands bit-identical; |attack| ≤ {worst_attack:.4}°, \
         pitch after 3 s {pitch:.4}°"
    );
    assert!((pitch - 10.0).abs() < 0.5, "pitch {pitch}");
}

/// `fgmpc codegen --config` of a controller the LM4F120 cannot hold (the quadrotor with
/// Nc = 20: n = 80, a 6 400-entry finish factor in RAM) is refused with its flash and RAM
/// against the board's, and writes nothing.
#[test]
fn a_controller_too_large_for_the_board_is_refused_and_nothing_is_written() {
    let dir = repo_root().join("target/firmware-own/too_large");
    let _ = std::fs::remove_dir_all(&dir);
    let config = ControllerConfig {
        control_horizon: 20,
        ..ControllerConfig::quadrotor(mpc_core::design::SolverConfig::default())
    };
    let e = write_spec(Target::Linear, &ControllerSpec::Linear(config), &dir)
        .unwrap_err()
        .to_string();
    println!("{e}");
    for part in [
        "does not fit the LM4F120",
        "B of 262144 B",
        "B of 32768 B (too large)",
        "Nc = 20",
    ] {
        assert!(e.contains(part), "{part:?} not in {e}");
    }
    assert!(!dir.join("linear.rs").exists());
}

/// The limited quadrotor of `examples/quadrotor_limited.yaml` (soft tilt limits, hard rate
/// bounds: the constrained law with n = 12, m = 60 rows) on the board, closing the loop on the
/// nonlinear quadrotor from the paper's tilted start: every command, status and iteration count
/// bit-identical to the host's f32 controller fed the same f32 state, every move within its
/// rate bound; the generated file's flash and RAM estimate covers the image (its solve compiled
/// for the blocks' width 3 as well: `DUAL_BLOCK_WIDTH`).
#[test]
fn limited_quadrotor_on_the_board_matches_the_host_bit_for_bit() {
    use mpc_core::design::quadrotor::paper_scenario;
    use mpc_core::plant::quadrotor::QuadrotorParams;
    use mpc_core::sim::{Plant, QuadrotorPlant};
    require_qemu!();
    let path = repo_root().join("examples/quadrotor_limited.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let ControllerSpec::Linear(config) =
        ControllerSpec::from_yaml(&text, &path.display().to_string()).unwrap()
    else {
        panic!("quadrotor_limited.yaml is a linear controller configuration")
    };
    let dir = build_with("quadrotor_limited", &config);
    estimate_covers_the_image(&config, &dir);
    let design = config.design().unwrap();
    let buffers = design.buffers::<f32>();
    let params = QuadrotorParams::default();
    let scenario = paper_scenario(&params);
    let u0: Vec<f32> = scenario.u_prev.iter().map(|&u| u as f32).collect();
    let mut host = HostController::with_law(&buffers, config.law::<f32>(), &u0).unwrap();
    let spec = ControllerSpec::Linear(config.clone());
    let mut board = connect(
        &LinkSpec::Qemu {
            image: Some(dir.join("qemu")),
        },
        &spec,
        &scenario.u_prev,
    )
    .expect("connect to the QEMU firmware");
    board.set_deadline(Duration::from_secs(10));
    let mut plant = QuadrotorPlant::new(params);
    plant.set_state(&scenario.x0).unwrap();
    let reference = scenario.reference;
    let r32: Vec<f32> = reference.iter().map(|&r| r as f32).collect();
    let delta = config.input_rate_max.as_deref().unwrap();
    let mut previous: Vec<f64> = u0.iter().map(|&u| f64::from(u)).collect();
    let (mut x, mut y) = ([0.0; 12], [0.0; 6]);
    let mut iterations = Vec::new();
    for k in 0..40 {
        plant.measure_state(&mut x).unwrap();
        plant.measure(&mut y).unwrap();
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let y32: Vec<f32> = y.iter().map(|&v| v as f32).collect();
        let report = host.step(&x32, &y32, &r32);
        let out = board
            .step(&x, &y, &reference)
            .unwrap_or_else(|e| panic!("step {k}: {e} (host: {:?})", report.status));
        let host_u: Vec<f64> = host.input().iter().map(|&u| f64::from(u)).collect();
        assert_eq!(
            out.input.iter().map(|u| u.to_bits()).collect::<Vec<_>>(),
            host_u.iter().map(|u| u.to_bits()).collect::<Vec<_>>(),
            "step {k}: board {:?} host f32 {host_u:?}",
            out.input
        );
        assert_eq!(
            (out.status, out.iterations),
            (report.status, report.iterations),
            "step {k}"
        );
        // The constrained report the Command carries (mpc/constraints): the host f32 law's
        // (none from a box-only law).
        assert_eq!(
            out.constraints,
            report.constraints.as_ref().map(ConstraintReport::from_core),
            "step {k}"
        );
        for i in 0..4 {
            assert!(
                (host_u[i] - previous[i]).abs() <= delta[i],
                "step {k}: input {i} moved {} > {}",
                host_u[i] - previous[i],
                delta[i]
            );
        }
        iterations.push(out.iterations);
        previous = host_u.clone();
        plant.step(&host_u, config.sample_time).unwrap();
    }
    println!(
        "limited quadrotor on the board: 40 commands bit-identical, active-set iterations {iterations:?}"
    );
}
