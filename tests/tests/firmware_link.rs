//! The link backend (`mpc_node::link`, what `--backend qemu|tcp:…` puts into the node)
//! against the QEMU firmware: closed loops on both nonlinear plants, a restart, the TCP serial
//! port, and every recorded bag in `bags/`.
//!
//! **Parity.** The firmware (thumbv7em code, generated f32 constants) and the host's f32
//! controllers (same design, x86-64 code) evaluate the same f32 operations in the same order,
//! IEEE `+ − × ÷ √` are correctly rounded on both, and Rust does not contract `a*b + c` into FMAs:
//! the commands must be bit-identical, no ulp allowance.
//!
//! **f32 against f64.** The f64 host controller, fed the same measurements, must stay within
//! [`QUADROTOR_F32_TOLERANCE`] / [`PH_F32_TOLERANCE`] of the board (see their comments).
//!
//! A missing `qemu-system-arm` fails these tests (with the install line); only
//! `FGMPC_SKIP_QEMU=1` skips them (`fgmpc_tests::require_qemu!`).

use fgmpc_tests::firmware::qemu_image;
use mpc_core::controller::Settings;
use mpc_core::design::fuzzy::{ph_fuzzy_design, FuzzyBuffers, HostFuzzy};
use mpc_core::design::{ControllerConfig, HostController, SolverConfig};
use mpc_core::design::{ControllerSpec, PhFuzzyConfig};
use mpc_core::plant::{PhParams, QuadrotorParams};
use mpc_core::sim::{PhPlant, Plant, QuadrotorPlant};
use mpc_node::backend::Backend;
use mpc_node::link::{connect, LinkBackend, LinkSpec};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// f32 vs f64, quadrotor, per input component relative to its box width: the Jacobi-scaled QP
/// has κ ≈ 4.3e3, so an f32 solution of the same 30-iteration FGM + exact finish can move by
/// about κ·ε₃₂ ≈ 5e-4 of the box; measured 2.4e-4 over the 40-step loop below, the bound
/// leaves room for an active-set difference within that accuracy.
const QUADROTOR_F32_TOLERANCE: f64 = 1e-3;
/// f32 vs f64, pH base flow, relative to the 0.5 L/min range: 50 plain FGM iterations per
/// model, blending of ≤ 2 models; same reasoning (measured 1e-6 over the loop below).
const PH_F32_TOLERANCE: f64 = 1e-3;

// Fails when qemu-system-arm is missing, unless FGMPC_SKIP_QEMU=1.
use fgmpc_tests::require_qemu;

fn qemu_backend(controller: &ControllerSpec, u0: &[f64]) -> LinkBackend {
    let spec = LinkSpec::Qemu {
        image: Some(qemu_image().to_path_buf()),
    };
    let mut b = connect(&spec, controller, u0).expect("connect to the QEMU firmware");
    // Parity, not timing, is the point here: a loaded test machine gets a generous deadline.
    b.set_deadline(Duration::from_secs(10));
    b
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn widen(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

fn narrow(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

type FuzzyParts32 = (&'static FuzzyBuffers<f32>, Settings<f32>);
type FuzzyParts64 = (&'static FuzzyBuffers<f64>, Settings<f64>);

/// The host twins of the board's two laws: f32 (bit-identical) and f64 (tolerance).
enum Twins {
    Quadrotor {
        f32: Box<HostController<'static, f32>>,
        f64: Box<HostController<'static, f64>>,
        c: Vec<f32>,
        c64: Vec<f64>,
    },
    Ph {
        f32: Box<HostFuzzy<'static, f32>>,
        f64: Box<HostFuzzy<'static, f64>>,
        parts: (FuzzyParts32, FuzzyParts64),
    },
}

impl Twins {
    fn new(controller: &ControllerSpec, u0: &[f64]) -> Self {
        match controller {
            ControllerSpec::Linear(config) => {
                let design = config.design().expect("design");
                let b32 = Box::leak(Box::new(design.buffers::<f32>()));
                let b64 = Box::leak(Box::new(design.buffers::<f64>()));
                let c = &design.problem.model.c;
                let c64: Vec<f64> = (0..c.nrows())
                    .flat_map(|i| (0..c.ncols()).map(move |j| c[(i, j)]))
                    .collect();
                Self::Quadrotor {
                    f32: Box::new(
                        HostController::new(b32, config.settings::<f32>(), &narrow(u0)).unwrap(),
                    ),
                    f64: Box::new(HostController::new(b64, config.settings::<f64>(), u0).unwrap()),
                    c: narrow(&c64),
                    c64,
                }
            }
            ControllerSpec::PhFuzzy(config) => {
                let design = ph_fuzzy_design(
                    &PhParams::default(),
                    config.fuzzy.clone(),
                    config.preconditioner(),
                )
                .unwrap();
                let b32: &'static FuzzyBuffers<f32> = Box::leak(Box::new(design.buffers()));
                let b64: &'static FuzzyBuffers<f64> = Box::leak(Box::new(design.buffers()));
                // The node's FuzzyBackend takes its settings the same way.
                let s32 = ControllerConfig::quadrotor(config.solver.clone()).settings::<f32>();
                let s64 = ControllerConfig::quadrotor(config.solver.clone()).settings::<f64>();
                Self::Ph {
                    f32: Box::new(HostFuzzy::new(b32, s32, &narrow(u0)).unwrap()),
                    f64: Box::new(HostFuzzy::new(b64, s64, u0).unwrap()),
                    parts: ((b32, s32), (b64, s64)),
                }
            }
        }
    }

    /// One step of both: (f32 input widened, solved?, f64 input).
    fn step(&mut self, x: &[f64], y: &[f64], r: &[f64]) -> (Vec<f64>, bool, Vec<f64>) {
        let (x32, r32) = (narrow(x), narrow(r));
        match self {
            Self::Quadrotor { f32, f64, c, c64 } => {
                // The board's y = C x, in f32 and in the same order.
                let nx = x.len();
                let y32: Vec<f32> = c
                    .chunks(nx)
                    .map(|row| row.iter().zip(&x32).map(|(c, x)| c * x).sum())
                    .collect();
                let y64: Vec<f64> = c64
                    .chunks(nx)
                    .map(|row| row.iter().zip(x).map(|(c, x)| c * x).sum())
                    .collect();
                let s = f32.step(&x32, &y32, &r32).status.solved();
                f64.step(x, &y64, r);
                (widen(f32.input()), s, f64.input().to_vec())
            }
            Self::Ph { f32, f64, .. } => {
                let s = f32.step(&x32, &narrow(y), &r32).status.solved();
                f64.step(x, y, r);
                (widen(f32.input()), s, f64.input().to_vec())
            }
        }
    }

    /// What `Backend::restart` does on the board.
    fn restart(&mut self, u: &[f64]) {
        match self {
            Self::Quadrotor { f32, f64, .. } => {
                f32.restart();
                f32.set_input(&narrow(u));
                f64.restart();
                f64.set_input(u);
            }
            Self::Ph { f32, f64, parts } => {
                // The board forgets the history and takes u; the node's FuzzyBackend builds a
                // fresh controller: the same next step.
                f32.restart();
                f32.set_input(&narrow(u));
                let (_, (b64, s64)) = *parts;
                **f64 = HostFuzzy::new(b64, s64, u).unwrap();
            }
        }
    }
}

/// Steps the board and the host twins through `samples` = (x, y, reference), restarting both
/// from `u_restart` before the samples listed in `restarts`. Asserts bit-identical f32 commands
/// and the f32 / f64 tolerance (relative to the input box); returns the number of commands
/// compared and the largest relative f32/f64 difference.
fn compare(
    board: &mut LinkBackend,
    twins: &mut Twins,
    samples: &[(Vec<f64>, Vec<f64>, Vec<f64>)],
    restarts: &[(usize, Vec<f64>)],
    tolerance: f64,
    what: &str,
) -> (usize, f64) {
    let (lo, hi) = board.input_bounds();
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for (k, (x, y, r)) in samples.iter().enumerate() {
        if let Some((_, u)) = restarts.iter().find(|(at, _)| *at == k) {
            board.restart(u);
            twins.restart(u);
        }
        let (host, solved, host64) = twins.step(x, y, r);
        match board.step(x, y, r) {
            Ok(out) => {
                assert!(solved, "{what} step {k}: the board solved, the host held");
                assert_eq!(
                    bits(&out.input),
                    bits(&host),
                    "{what} step {k}: board {:?} host f32 {:?}",
                    out.input,
                    host
                );
                for i in 0..host.len() {
                    let rel = (host[i] - host64[i]).abs() / (hi[i] - lo[i]);
                    worst = worst.max(rel);
                    assert!(
                        rel <= tolerance,
                        "{what} step {k}: u[{i}] f32 {} vs f64 {} ({rel:.2e} of the box)",
                        host[i],
                        host64[i]
                    );
                }
                compared += 1;
            }
            Err(e) => assert!(
                !solved,
                "{what} step {k}: the board failed ({e}), the host solved"
            ),
        }
    }
    (compared, worst)
}

/// A closed loop on the nonlinear quadrotor driven by the board's commands, from the paper's
/// initial state, with a reference step at k = 20 and a restart at k = 30.
#[test]
fn quadrotor_over_the_link_backend_matches_the_host_bit_for_bit() {
    require_qemu!();
    let controller = ControllerSpec::Linear(ControllerConfig::quadrotor(SolverConfig::default()));
    let params = QuadrotorParams::default();
    let hover = params.hover_input().to_vec();
    let mut board = qemu_backend(&controller, &hover);
    assert_eq!(board.board().n_models, 1);
    let mut twins = Twins::new(&controller, &hover);
    let mut plant = QuadrotorPlant::new(params);
    let x0 = [0.1, 0.0, -0.2, 0.0, 1.2, 0.0, 0.1, 0.0, -0.1, 0.0, 0.2, 0.0];
    plant.set_state(&x0).unwrap();
    let mut worst: f64 = 0.0;
    for k in 0..40 {
        let x = plant.state().to_vec();
        let y = QuadrotorParams::output(&x.clone().try_into().unwrap()).to_vec();
        let r = if k < 20 {
            vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        } else {
            vec![0.3, -0.2, 1.1, 0.0, 0.0, 0.1]
        };
        let restart = if k == 30 {
            vec![(0, hover.clone())]
        } else {
            vec![]
        };
        let (n, w) = compare(
            &mut board,
            &mut twins,
            &[(x, y, r)],
            &restart,
            QUADROTOR_F32_TOLERANCE,
            "quadrotor",
        );
        assert_eq!(n, 1);
        worst = worst.max(w);
        let Twins::Quadrotor { f32, .. } = &twins else {
            unreachable!()
        };
        plant.step(&widen(f32.input()), 0.05).unwrap();
    }
    println!("quadrotor: 40 commands bit-identical; f32 vs f64 at most {worst:.2e} of the box");
    let z = plant.state()[4];
    assert!((z - 1.1).abs() < 0.2, "z = {z}");
}

/// The fuzzy pH law over the link (Hello selects it on the board): a closed loop on the pH
/// reactor through the Fig. 9 set-points 7 → 4.5 → 6.5, with a restart, bit-identical to the
/// host's f32 fuzzy controller.
#[test]
fn ph_over_the_link_backend_matches_the_host_bit_for_bit() {
    require_qemu!();
    let controller = ControllerSpec::PhFuzzy(PhFuzzyConfig::default());
    let params = PhParams::default();
    let q0 = params.base_flow_for_ph(7.0).unwrap();
    let mut board = qemu_backend(&controller, &[q0]);
    assert_eq!(
        (board.board().n_models, board.board().n_state),
        (6, 4),
        "the board switched to the pH law"
    );
    let mut twins = Twins::new(&controller, &[q0]);
    let mut plant = PhPlant::at_steady_state(params, q0);
    let mut worst: f64 = 0.0;
    let ts = params.sample_time_s;
    for k in 0..40 {
        let x = plant.state().to_vec();
        let mut y = [0.0];
        plant.output(&mut y).unwrap();
        let r = vec![if k < 20 { 4.5 } else { 6.5 }];
        let restart = if k == 25 {
            vec![(0, vec![0.3])]
        } else {
            vec![]
        };
        let (n, w) = compare(
            &mut board,
            &mut twins,
            &[(x, y.to_vec(), r)],
            &restart,
            PH_F32_TOLERANCE,
            "pH",
        );
        assert_eq!(n, 1);
        worst = worst.max(w);
        let Twins::Ph { f32, .. } = &twins else {
            unreachable!()
        };
        plant.step(&widen(f32.input()), ts).unwrap();
    }
    let mut y = [0.0];
    plant.output(&mut y).unwrap();
    println!(
        "pH: 40 commands bit-identical; f32 vs f64 at most {worst:.2e} of the range; pH {}",
        y[0]
    );
    assert!((y[0] - 6.5).abs() < 0.3, "pH = {}", y[0]);
}

/// `--backend tcp:127.0.0.1:PORT` against QEMU's TCP serial server (loopback only).
#[test]
fn tcp_serial_port_on_loopback() {
    require_qemu!();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap();
    let mut args = mpc_node::link::qemu_link_args(qemu_image(), "link");
    let serial = args.iter().position(|a| a == "stdio").unwrap();
    args[serial] = format!("tcp:127.0.0.1:{port},server=on,wait=off");
    let mut qemu = Command::new("qemu-system-arm")
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let result =
        std::panic::catch_unwind(|| five_quadrotor_steps(&format!("tcp:127.0.0.1:{port}"), "tcp"));
    let _ = qemu.kill();
    let _ = qemu.wait();
    assert_eq!(result.expect("tcp link"), 5);
}

/// Five quadrotor steps over the link given by `spec` (`tcp:…` or `serial:…`), compared with the
/// host twins; returns how many commands matched.
fn five_quadrotor_steps(spec: &str, label: &str) -> usize {
    let controller = ControllerSpec::default_for(mpc_ros::convert::PlantKind::Quadrotor);
    let hover = QuadrotorParams::default().hover_input().to_vec();
    let spec = mpc_node::link::parse_spec(spec).unwrap().unwrap();
    let mut board = connect(&spec, &controller, &hover).expect("connect to the board");
    board.set_deadline(Duration::from_secs(10));
    let mut twins = Twins::new(&controller, &hover);
    let x = vec![0.1, 0.0, -0.2, 0.0, 1.2, 0.0, 0.1, 0.0, -0.1, 0.0, 0.2, 0.0];
    let y = QuadrotorParams::output(&x.clone().try_into().unwrap()).to_vec();
    let r = vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let samples = vec![(x, y, r); 5];
    compare(
        &mut board,
        &mut twins,
        &samples,
        &[],
        QUADROTOR_F32_TOLERANCE,
        label,
    )
    .0
}

/// `--backend serial:DEVICE@115200` through termios, against QEMU's `-serial pty` (a pseudo
/// terminal stands in for the LaunchPad's /dev/ttyACM0).
#[test]
fn serial_port_through_a_pty() {
    use std::io::BufRead;
    require_qemu!();
    let mut args = mpc_node::link::qemu_link_args(qemu_image(), "link");
    let serial = args.iter().position(|a| a == "stdio").unwrap();
    args[serial] = "pty".into();
    let mut qemu = Command::new("qemu-system-arm")
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // "char device redirected to /dev/pts/N (label serial0)"
    let mut line = String::new();
    let mut out = std::io::BufReader::new(qemu.stdout.take().unwrap());
    out.read_line(&mut line).unwrap();
    let device = line
        .split_whitespace()
        .find(|w| w.starts_with("/dev/"))
        .map(String::from);
    let result = std::panic::catch_unwind(|| {
        let device = device.expect("QEMU names its pty");
        five_quadrotor_steps(&format!("serial:{device}@115200"), "serial")
    });
    let _ = qemu.kill();
    let _ = qemu.wait();
    assert_eq!(result.expect("serial link"), 5);
}

/// Every bag in `bags/`: its recorded states and references go to the board over the link, and
/// the commands must equal the host f32 controller's bit for bit (and the f64 controller's
/// within tolerance). A bag whose controller is not the firmware's generated design (another
/// configuration) is reported and skipped: the board cannot run it.
#[test]
fn every_bag_replays_bit_identically_on_the_board() {
    require_qemu!();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bags");
    let mut bags: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect()
        })
        .unwrap_or_default();
    bags.sort();
    // bags/ is part of the repository: no bags means a broken checkout, not a pass.
    assert!(
        !bags.is_empty(),
        "no bags in {}: nothing to replay on the board",
        dir.display()
    );
    for path in bags {
        replay_bag(&path);
    }
}

fn replay_bag(path: &Path) {
    use mpc_ros::convert;
    use mpc_ros::msg::{from_cdr, Float64, Odometry, PhState, PoseStamped};
    let name = path.display().to_string();
    let bag = mpc_bag::Bag::open(path).unwrap_or_else(|e| panic!("{name}: {e}"));
    let meta = bag.metadata_named("fgmpc");
    let plant = meta
        .and_then(|m| m.entries.get("plant").cloned())
        .unwrap_or_else(|| {
            if bag.channel_by_topic("/ph/state").is_some() {
                "ph".into()
            } else {
                "quadrotor".into()
            }
        });
    let kind = convert::PlantKind::parse(&plant).unwrap();
    if kind == convert::PlantKind::Linear {
        eprintln!("{name}: skipped, the firmware carries no linear plant's design");
        return;
    }
    let controller = match meta.and_then(|m| m.entries.get("controller")) {
        Some(yaml) => ControllerSpec::from_yaml(yaml, &name).unwrap(),
        None => ControllerSpec::default_for(kind),
    };
    let default = ControllerSpec::default_for(kind);
    if controller != default {
        eprintln!("{name}: skipped, its controller is not the firmware's generated design");
        return;
    }
    // (stamp, x, y) in stamp order; references by time, the latest one at or before a state.
    let mut states: Vec<(u64, Vec<f64>, Vec<f64>)> = vec![];
    let mut references: Vec<(u64, Vec<f64>)> = vec![];
    let topic = |t: &str| format!("/{plant}/{t}");
    for m in bag.messages_on(&topic("state")) {
        match kind {
            convert::PlantKind::Linear => unreachable!("skipped above"),
            convert::PlantKind::Quadrotor => {
                let o: Odometry = from_cdr(m.data).unwrap();
                let x = convert::state_from_odometry(&o).unwrap();
                let y = QuadrotorParams::output(&x).to_vec();
                states.push((m.log_time, x.to_vec(), y));
            }
            convert::PlantKind::Ph => {
                let s: PhState = from_cdr(m.data).unwrap();
                let (x, ph) = convert::ph_state_from_message(&s).unwrap();
                states.push((m.log_time, x.to_vec(), vec![ph]));
            }
        }
    }
    for m in bag.messages_on(&topic("reference")) {
        let r = match kind {
            convert::PlantKind::Linear => unreachable!("skipped above"),
            convert::PlantKind::Quadrotor => {
                let p: PoseStamped = from_cdr(m.data).unwrap();
                convert::reference_from_pose(&p).unwrap().to_vec()
            }
            convert::PlantKind::Ph => {
                let f: Float64 = from_cdr(m.data).unwrap();
                convert::reference_from_float(&f).unwrap().to_vec()
            }
        };
        references.push((m.log_time, r));
    }
    states.sort_by_key(|s| s.0);
    states.dedup_by_key(|s| s.0);
    references.sort_by_key(|r| r.0);
    let fallback = match kind {
        convert::PlantKind::Linear => unreachable!("skipped above"),
        convert::PlantKind::Quadrotor => vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        convert::PlantKind::Ph => vec![7.0],
    };
    let samples: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = states
        .into_iter()
        .map(|(t, x, y)| {
            let r = references
                .iter()
                .rev()
                .find(|(rt, _)| *rt <= t)
                .map_or(fallback.clone(), |(_, r)| r.clone());
            (x, y, r)
        })
        .collect();
    let u0 = match kind {
        convert::PlantKind::Linear => unreachable!("skipped above"),
        convert::PlantKind::Quadrotor => QuadrotorParams::default().hover_input().to_vec(),
        convert::PlantKind::Ph => vec![PhParams::default().base_flow_for_ph(7.0).unwrap()],
    };
    let mut board = qemu_backend(&controller, &u0);
    let mut twins = Twins::new(&controller, &u0);
    let tolerance = match kind {
        convert::PlantKind::Linear => unreachable!("skipped above"),
        convert::PlantKind::Quadrotor => QUADROTOR_F32_TOLERANCE,
        convert::PlantKind::Ph => PH_F32_TOLERANCE,
    };
    let (n, worst) = compare(&mut board, &mut twins, &samples, &[], tolerance, &name);
    println!(
        "{name}: {n} of {} commands bit-identical on the board; f32 vs f64 at most {worst:.2e}",
        samples.len()
    );
    assert!(n > 0, "{name}: no command compared");
}
