//! The rate-limited fuzzy pH MPC on the board (method §2.4.3 and §3.3): `examples/
//! ph_rate_limited.yaml` (|qB(k) − qB(k−1)| ≤ 0.02 L/min per sample, hard) goes through
//! `fgmpc codegen --config` (`fgmpc::codegen::write_spec` → `ph_config.rs`, into its own
//! directory), the firmware is built with it (`FGMPC_PH_CONTROLLER`, into its own target
//! directory: the committed `firmware/src/generated/` and `firmware/target/` are not touched),
//! and the QEMU image closes a loop on the pH reactor through the link backend (what
//! `fgmpc run ph --config … --backend qemu:IMAGE` uses): every command bit-identical to the
//! host's f32 rate-limited fuzzy controller, with its status and its summed active-set
//! iterations, and every move within the bound, and the constrained report the Command carries
//! (what the node publishes as `mpc_msgs/ConstraintStats`) equal to the host f32 law's. The
//! default image (box-only pH law) is refused at the handshake for this configuration: its
//! hash covers the bounds.
//!
//! A missing `qemu-system-arm` fails these tests (with the install line); only
//! `FGMPC_SKIP_QEMU=1` skips them (`fgmpc_tests::require_qemu!`).

use fgmpc::codegen::write_spec;
use fgmpc::qemu_bench::{parse_bench, parse_link_stack_high_water, qemu_bench_output};
use fgmpc_tests::firmware::{build_firmware_with, qemu_image};
use fgmpc_tests::{repo_root, require_qemu};
use mpc_core::design::codegen::Target;
use mpc_core::design::fuzzy::{ph_fuzzy_design, HostFuzzy};
use mpc_core::design::{ControllerConfig, ControllerSpec, PhFuzzyConfig};
use mpc_core::plant::PhParams;
use mpc_core::sim::{PhPlant, Plant};
use mpc_node::backend::{Backend, ConstraintReport};
use mpc_node::link::{connect, LinkSpec};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

/// `examples/ph_rate_limited.yaml`.
fn rate_limited() -> PhFuzzyConfig {
    let path = repo_root().join("examples/ph_rate_limited.yaml");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let ControllerSpec::PhFuzzy(config) =
        ControllerSpec::from_yaml(&text, &path.display().to_string()).expect("the example")
    else {
        panic!("ph_rate_limited.yaml is a fuzzy pH configuration")
    };
    assert_eq!(
        config.fuzzy.input_rate_max.as_deref(),
        Some(&[0.02][..]),
        "the example's bound changed: adapt this test"
    );
    config
}

/// Generates the example into `target/firmware-own/ph_rate_limited/ph_config.rs`, builds the
/// firmware with it (once per test process) and returns the directory, which then holds copies
/// of both images.
fn built() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| build(&rate_limited()))
}

fn build(config: &PhFuzzyConfig) -> PathBuf {
    let root = repo_root().join("target/firmware-own");
    let dir = root.join("ph_rate_limited");
    let spec = ControllerSpec::PhFuzzy(config.clone());
    let (file, _) = write_spec(Target::PhConfig, &spec, &dir).expect("fgmpc codegen --config");
    assert_eq!(file, dir.join("ph_config.rs"));
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(
        text.contains("pub const RATE_LIMITED: bool = true;"),
        "{text}"
    );
    // Its own target directory: the linear tests' builds run in parallel in other processes.
    let target = root.join("ph-cargo-target");
    build_firmware_with(&target, None, Some(&file));
    for image in ["qemu", "lm4f120"] {
        std::fs::copy(
            target.join("thumbv7em-none-eabihf/release").join(image),
            dir.join(image),
        )
        .expect("copy the image");
    }
    dir
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn rate_limited_ph_on_the_board_matches_the_host_bit_for_bit() {
    require_qemu!();
    let config = rate_limited();
    let delta = config.fuzzy.input_rate_max.as_ref().unwrap()[0];
    let dir = built();

    // The step's cost on the board: the bench's pH lines run the generated (rate-limited) law.
    let bench = qemu_bench_output(&dir.join("qemu")).expect("bench mode of the image");
    let stack = parse_link_stack_high_water(&bench).expect("stack high-water line");
    for line in parse_bench(&bench)
        .iter()
        .filter(|l| l.name.starts_with("ph_step_"))
    {
        println!(
            "rate-limited pH {}: {} instructions (≈ {:.2} ms at 80 MHz, CPI {})",
            line.name,
            line.instructions,
            line.estimated_ms(),
            line.cpi
        );
    }
    assert!(
        bench.contains("status=0 models_solved=2"),
        "the rate-limited bench steps converge:\n{bench}"
    );
    println!("link app stack high-water: {stack} B");
    assert!(stack < 16 * 1024, "stack {stack} B over the 16 KB reserve");

    let spec = ControllerSpec::PhFuzzy(config.clone());
    let params = PhParams::default();
    let q0 = params.base_flow_for_ph(7.0).unwrap();

    // The default image's pH law has no bounds: its hash differs, the handshake refuses it.
    let refused = connect(
        &LinkSpec::Qemu {
            image: Some(qemu_image().to_path_buf()),
        },
        &spec,
        &[q0],
    );
    let e = refused.err().expect("the default image is refused");
    assert!(e.0.contains("another controller"), "{e}");

    let design = ph_fuzzy_design(&params, config.fuzzy.clone(), config.preconditioner()).unwrap();
    let b32 = design.buffers::<f32>();
    // The node's FuzzyBackend takes its settings the same way.
    let s32 = ControllerConfig::quadrotor(config.solver.clone()).settings::<f32>();
    let mut host = HostFuzzy::new(&b32, s32, &[q0 as f32]).expect("host f32 controller");
    let mut board = connect(
        &LinkSpec::Qemu {
            image: Some(dir.join("qemu")),
        },
        &spec,
        &[q0],
    )
    .expect("connect to the rate-limited QEMU firmware");
    // Parity, not timing, is the point here: a loaded test machine gets a generous deadline.
    board.set_deadline(Duration::from_secs(10));
    assert_eq!((board.board().n_models, board.board().n_state), (6, 4));

    let mut plant = PhPlant::at_steady_state(params, q0);
    let ts = params.sample_time_s;
    let (mut u_prev, mut worst_move, mut iterations) = (q0 as f32, 0f64, 0u32);
    let steps = 40;
    for k in 0..steps {
        let x = plant.state().to_vec();
        let mut y = [0.0];
        plant.output(&mut y).unwrap();
        let r = [if k < 20 { 4.5 } else { 6.5 }];
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let report = host.step(&x32, &[y[0] as f32], &[r[0] as f32]);
        let out = board
            .step(&x, &y, &r)
            .unwrap_or_else(|e| panic!("step {k}: {e} (host: {:?})", report.status));
        let host_u: Vec<f64> = host.input().iter().map(|&u| f64::from(u)).collect();
        assert_eq!(
            bits(&out.input),
            bits(&host_u),
            "step {k}: board {:?} host f32 {host_u:?}",
            out.input
        );
        assert_eq!(
            (out.status, out.iterations),
            (report.status, report.iterations),
            "step {k}"
        );
        let c = report
            .constraints
            .expect("the rate-limited law reports its QPs");
        assert!(c.qp.status.converged(), "step {k}: {:?}", c.qp.status);
        // The board's constrained report (protocol 3), what the node publishes on
        // mpc/constraints: the host f32 law's, widened.
        assert_eq!(
            out.constraints,
            Some(ConstraintReport::from_core(&c)),
            "step {k}"
        );
        // The applied move keeps the bound in the board's f32 (the clamp's rounding allowed).
        let u = host.input()[0];
        let step = f64::from((u - u_prev).abs());
        assert!(
            step <= delta + 4.0 * f64::from(f32::EPSILON) * f64::from(u.abs()),
            "step {k}: |Δu| = {step}"
        );
        worst_move = worst_move.max(step);
        iterations += report.iterations;
        u_prev = u;
        plant.step(&host_u, ts).unwrap();
    }
    let mut y = [0.0];
    plant.output(&mut y).unwrap();
    println!(
        "rate-limited pH: {steps} commands bit-identical (status, active-set iterations: {} in \
         all); largest |Δu| {worst_move} L/min; pH after {steps} samples {:.3}",
        iterations, y[0]
    );
    assert!(
        worst_move > 0.9 * delta,
        "the bound was active: {worst_move}"
    );
}

/// The golden bag of the rate-limited loop (`bags/ph_rate_limited.mcap`, recorded in-process in
/// f64): its 361 recorded states and references go to the rate-limited board, whose commands
/// must equal the host f32 controller's fed the same samples bit for bit, and the recorded f64
/// commands within 1e-3 of the 0.5 L/min range.
#[test]
fn the_rate_limited_golden_bag_replays_bit_identically_on_the_board() {
    use mpc_ros::convert;
    use mpc_ros::msg::{from_cdr, Float64, FlowCommand, PhState};
    require_qemu!();
    let config = rate_limited();
    let path = repo_root().join("bags/ph_rate_limited.mcap");
    let name = path.display().to_string();
    let bag = mpc_bag::Bag::open(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    let yaml = bag
        .metadata_named("fgmpc")
        .and_then(|m| m.entries.get("controller"))
        .expect("the bag carries its controller");
    let spec = ControllerSpec::from_yaml(yaml, &name).unwrap();
    assert_eq!(spec, ControllerSpec::PhFuzzy(config.clone()), "{name}");
    let mut states: Vec<(u64, Vec<f64>, f64)> = bag
        .messages_on("/ph/state")
        .map(|m| {
            let s: PhState = from_cdr(m.data).unwrap();
            let (x, ph) = convert::ph_state_from_message(&s).unwrap();
            (m.log_time, x.to_vec(), ph)
        })
        .collect();
    states.sort_by_key(|s| s.0);
    let mut references: Vec<(u64, f64)> = bag
        .messages_on("/ph/reference")
        .map(|m| {
            let f: Float64 = from_cdr(m.data).unwrap();
            (m.log_time, convert::reference_from_float(&f).unwrap()[0])
        })
        .collect();
    references.sort_by_key(|r| r.0);
    let mut recorded: Vec<(u64, f64)> = bag
        .messages_on("/ph/cmd")
        .map(|m| {
            let c: FlowCommand = from_cdr(m.data).unwrap();
            (m.log_time, c.base_flow)
        })
        .collect();
    recorded.sort_by_key(|c| c.0);
    assert_eq!(states.len(), 361, "{name}");

    let params = PhParams::default();
    let q0 = params.base_flow_for_ph(7.0).unwrap();
    let design = ph_fuzzy_design(&params, config.fuzzy.clone(), config.preconditioner()).unwrap();
    let b32 = design.buffers::<f32>();
    let s32 = ControllerConfig::quadrotor(config.solver.clone()).settings::<f32>();
    let mut host = HostFuzzy::new(&b32, s32, &[q0 as f32]).unwrap();
    let dir = built();
    let mut board = connect(
        &LinkSpec::Qemu {
            image: Some(dir.join("qemu")),
        },
        &spec,
        &[q0],
    )
    .expect("connect to the rate-limited QEMU firmware");
    board.set_deadline(Duration::from_secs(10));
    let (mut worst, mut compared) = (0f64, 0);
    for (k, (t, x, ph)) in states.iter().enumerate() {
        // The latest reference logged before the state: the recorder stamps a reference with
        // the last /clock it saw, so one logged at a state's time arrived after that state (as
        // `fgmpc replay` pairs them); pH 7 (the programme's start) before the first.
        let r = references
            .iter()
            .rev()
            .find(|(rt, _)| rt < t)
            .map_or(7.0, |(_, r)| *r);
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let report = host.step(&x32, &[*ph as f32], &[r as f32]);
        let out = board
            .step(x, &[*ph], &[r])
            .unwrap_or_else(|e| panic!("sample {k}: {e} (host: {:?})", report.status));
        let host_u = f64::from(host.input()[0]);
        assert_eq!(
            out.input[0].to_bits(),
            host_u.to_bits(),
            "sample {k}: board {} host f32 {host_u}",
            out.input[0]
        );
        assert_eq!(
            (out.status, out.iterations),
            (report.status, report.iterations),
            "sample {k}"
        );
        assert_eq!(
            out.constraints,
            report.constraints.as_ref().map(ConstraintReport::from_core),
            "sample {k}"
        );
        if let Some((_, u64_)) = recorded.iter().find(|(ct, _)| ct == t) {
            worst = worst.max((host_u - u64_).abs() / 0.5);
            compared += 1;
        }
    }
    println!(
        "{name}: {} samples bit-identical on the rate-limited board; against the {compared} \
         recorded f64 commands at most {worst:.2e} of the range",
        states.len()
    );
    assert!(compared > 300, "{compared} recorded commands paired");
    assert!(
        worst <= 1e-3,
        "f32 vs recorded f64: {worst:.2e} of the range"
    );
}
