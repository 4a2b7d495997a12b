//! The QEMU firmware as a test: builds `firmware/` for thumbv7em-none-eabihf, boots the `qemu`
//! image on `qemu-system-arm -M mps2-an386 -icount shift=0` under `timeout`, and judges it by
//! its exit status (semihosting `debug::exit`: 0 on success, 1 on failure or panic). The link
//! test talks to the firmware's UART0 over QEMU's stdio (no network).
//!
//! A missing `qemu-system-arm` fails these tests (with the install line); only
//! `FGMPC_SKIP_QEMU=1` skips them (`fgmpc_tests::require_qemu!`).

use fgmpc_tests::firmware::{firmware_dir, qemu_image};
use mpc_core::link::{
    cobs_encode, crc32, encode, serialize, Decoder, FaultCode, FrameError, Measurement, Message,
    Vector, MAX_ENCODED, MAX_FRAME, PROTOCOL_VERSION,
};
use std::io::{Read, Write};
use std::process::{Command, Output, Stdio};
use std::sync::mpsc;
use std::time::Duration;

fn qemu_args(mode: &str) -> Vec<String> {
    [
        "-M",
        "mps2-an386",
        "-cpu",
        "cortex-m4",
        "-icount",
        "shift=0",
        "-display",
        "none",
        "-monitor",
        "none",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([
        "-semihosting-config".into(),
        format!("enable=on,target=native,arg={mode}"),
        "-kernel".into(),
        qemu_image().display().to_string(),
    ])
    .collect()
}

/// Runs the image in `mode` to completion (at most 60 s) with the serial port unconnected.
fn run_mode(mode: &str) -> Output {
    Command::new("timeout")
        .args(["60", "qemu-system-arm"])
        .args(qemu_args(mode))
        .args(["-serial", "null"])
        .stdin(Stdio::null())
        .output()
        .expect("run qemu-system-arm under timeout")
}

// Fails when qemu-system-arm is missing, unless FGMPC_SKIP_QEMU=1.
use fgmpc_tests::require_qemu;

#[test]
fn selftest_calibration_and_bench_pass_under_qemu() {
    require_qemu!();
    let out = run_mode("all");
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}");
    assert_eq!(out.status.code(), Some(0), "qemu run failed:\n{text}");
    assert!(text.contains("qemu all: ok"));
    // method §4: one SysTick tick per 40 instructions under -icount shift=0, DWT does not count.
    // The reading may straddle one tick boundary, so 5000 ± 1.
    let ticks: u32 = text
        .split("200000 instructions -> ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no calibration line in\n{text}"));
    assert!(ticks.abs_diff(5000) <= 1, "{ticks} ticks");
    assert!(text.contains("DWT CYCCNT advanced by 0"), "{text}");
    assert!(text.contains("selftest link: 18 checks passed"), "{text}");
    let benches: Vec<&str> = text.lines().filter(|l| l.starts_with("bench ")).collect();
    assert!(benches.len() >= 3, "{text}");
    assert!(benches.iter().all(|l| l.contains(" instructions ")));
}

#[test]
fn instruction_counts_repeat_exactly() {
    require_qemu!();
    let a = run_mode("bench");
    let b = run_mode("bench");
    assert_eq!(a.status.code(), Some(0));
    assert_eq!(
        String::from_utf8_lossy(&a.stdout),
        String::from_utf8_lossy(&b.stdout)
    );
}

#[test]
fn a_panic_fails_the_run() {
    require_qemu!();
    let out = run_mode("panic");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("panic requested"));
}

/// The firmware in a link mode behind QEMU's stdio serial port.
struct Link {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
    rx: mpsc::Receiver<u8>,
    decoder: Decoder,
}

impl Link {
    fn start(mode: &str) -> Self {
        // Spawned directly (not under `timeout`) so that Drop's kill reaches QEMU itself; every
        // wait below is bounded.
        let mut child = Command::new("qemu-system-arm")
            .args(qemu_args(mode))
            .args(["-serial", "stdio"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start qemu-system-arm");
        let stdin = child.stdin.take().expect("piped stdin");
        let mut stdout = child.stdout.take().expect("piped stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 256];
            while let Ok(n) = stdout.read(&mut buf) {
                if n == 0 || buf[..n].iter().any(|&b| tx.send(b).is_err()) {
                    break;
                }
            }
        });
        Self {
            child,
            stdin,
            rx,
            decoder: Decoder::new(),
        }
    }

    fn send(&mut self, bytes: &[u8]) {
        self.stdin.write_all(bytes).expect("write to qemu serial");
        self.stdin.flush().expect("flush qemu serial");
    }

    fn send_msg(&mut self, msg: &Message) {
        let mut buf = [0u8; MAX_ENCODED];
        let n = encode(msg, &mut buf).expect("encode");
        self.send(&buf[..n]);
    }

    /// The next frame from the board within `wait`, or `None`.
    fn recv(&mut self, wait: Duration) -> Option<Result<Message, FrameError>> {
        let deadline = std::time::Instant::now() + wait;
        loop {
            let left = deadline.checked_duration_since(std::time::Instant::now())?;
            let b = self.rx.recv_timeout(left).ok()?;
            if let Some(r) = self.decoder.push(b) {
                return Some(r);
            }
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn measurement(seq: u32, state0: f32) -> Message {
    let mut state = [0.0f32; 12];
    state[0] = state0;
    state[2] = 1.0;
    Message::Measurement(Measurement {
        seq,
        stamp_ns: Some(u64::from(seq) * 50_000_000),
        state: Vector::from_slice(&state).unwrap(),
        reference: Vector::from_slice(&[0.25, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap(),
    })
}

/// A frame of `msg` with its raw bytes edited and the CRC recomputed.
fn edited(msg: &Message, edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut raw = [0u8; MAX_FRAME];
    let n = serialize(msg, &mut raw);
    let mut content = raw[..n - 4].to_vec();
    edit(&mut content);
    content.extend_from_slice(&crc32(&content).to_le_bytes());
    let mut out = vec![0u8; content.len() + content.len() / 254 + 2];
    let k = cobs_encode(&content, &mut out).unwrap();
    out.truncate(k);
    out.push(0);
    out
}

const REPLY: Duration = Duration::from_secs(10);

#[test]
fn bad_frames_over_the_uart_are_counted_and_ignored() {
    require_qemu!();
    let mut link = Link::start("link-probe");
    let hello = link.recv(Duration::from_secs(30));
    assert!(
        matches!(hello, Some(Ok(Message::Hello(h))) if h.n_state == 12 && h.n_input == 4),
        "{hello:?}"
    );

    link.send_msg(&measurement(1, 0.5));
    let Some(Ok(Message::Command(c))) = link.recv(REPLY) else {
        panic!("no command for a good measurement")
    };
    // The probe law (a test double, not a controller) answers input[i] = state[i] + ref[i].
    assert_eq!((c.seq, c.input.as_slice()), (1, &[0.75, 0.0, 2.0, 0.0][..]));

    let mut good = [0u8; MAX_ENCODED];
    let n = encode(&measurement(2, 9.0), &mut good).unwrap();
    let mut corrupted = good[..n].to_vec();
    // Flip one bit, never into a 0x00 (which would split the frame into two bad ones).
    corrupted[n / 2] ^= if corrupted[n / 2] == 0x40 { 0x20 } else { 0x40 };
    link.send(&corrupted);
    link.send(&good[..n / 3]);
    link.send(&[0]);
    link.send(&[0x77; 3 * MAX_ENCODED]);
    link.send(&[0]);
    link.send(&edited(&measurement(3, 9.0), |raw| {
        raw[0] = PROTOCOL_VERSION + 1
    }));
    link.send(&edited(&measurement(4, 9.0), |raw| raw[1] = 0x55));
    link.send(&edited(&measurement(5, 9.0), |raw| {
        raw.truncate(raw.len() - 4)
    }));
    let Message::Measurement(mut m) = measurement(6, 9.0) else {
        unreachable!()
    };
    m.reference = Vector::from_slice(&[f32::NAN, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    link.send_msg(&Message::Measurement(m));
    let fault = link.recv(REPLY);
    assert!(
        matches!(fault, Some(Ok(Message::Fault(f))) if f.code == FaultCode::NonFiniteMeasurement && f.seq == 6),
        "{fault:?}"
    );

    link.send_msg(&Message::StatsRequest);
    let Some(Ok(Message::Stats(s))) = link.recv(REPLY) else {
        panic!("no stats")
    };
    let c = s.counters;
    // Hello from us was not sent; good frames: measurement 1 and the stats request.
    assert_eq!(c.frames_ok, 2, "{c:?}");
    assert_eq!(c.non_finite, 1, "{c:?}");
    assert_eq!(c.oversized, 1, "{c:?}");
    assert_eq!(
        (c.wrong_version, c.unknown_type, c.wrong_length),
        (1, 1, 1),
        "{c:?}"
    );
    // The corrupted frame fails its CRC; the one-third frame fails COBS or CRC.
    assert_eq!(c.bad_crc + c.truncated, 2, "{c:?}");
    assert_eq!((s.commands, s.faults), (1, 1));

    // Still running, and nothing bad reached the law.
    link.send_msg(&measurement(7, -0.25));
    let Some(Ok(Message::Command(c))) = link.recv(REPLY) else {
        panic!("no command after the bad frames")
    };
    assert_eq!((c.seq, c.input.as_slice()), (7, &[0.0, 0.0, 2.0, 0.0][..]));
    assert_eq!(link.decoder.counters().dropped(), 0);
}

/// The committed generated constants equal a fresh `fgmpc codegen` of the default designs
/// (`UPDATE_GOLDEN=1` rewrites them on purpose); a difference is reported item by item.
#[test]
fn generated_constants_are_current() {
    use fgmpc::codegen::load_config;
    use mpc_core::design::codegen::{describe_difference, render, Target};
    let dir = firmware_dir().join("src/generated");
    let mut stale = String::new();
    for target in [Target::Quadrotor, Target::Ph] {
        let path = dir.join(target.file_name());
        let fresh = render(&load_config(target, None).unwrap()).unwrap();
        if std::env::var_os("UPDATE_GOLDEN").is_some() {
            std::fs::write(&path, &fresh).expect("write generated constants");
            continue;
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        if let Some(d) = describe_difference(&committed, &fresh) {
            stale.push_str(&format!("{} differs from the design:\n{d}", path.display()));
        }
    }
    assert!(
        stale.is_empty(),
        "{stale}regenerate on purpose with UPDATE_GOLDEN=1 (or `fgmpc codegen quadrotor|ph`)"
    );
}

/// Parity: the QEMU firmware (generated f32 constants, thumbv7em code) and the host's f32
/// controller (same design, x86-64 code) return bit-identical commands over a closed loop on the
/// nonlinear quadrotor from the paper's initial state. Both evaluate the same f32 operations in
/// the same order and Rust does not contract a*b+c into FMAs, so no ulp allowance is needed.
#[test]
fn qemu_commands_match_the_host_f32_controller_bit_for_bit() {
    use mpc_core::design::{ControllerConfig, HostController, SolverConfig};
    use mpc_core::plant::quadrotor::QuadrotorParams;
    use mpc_core::sim::{Plant, QuadrotorPlant};

    require_qemu!();
    let config = ControllerConfig::quadrotor(SolverConfig::default());
    let design = config.design().expect("quadrotor design");
    let buffers = design.buffers::<f32>();
    let params = QuadrotorParams::default();
    let u0: Vec<f32> = params.hover_input().iter().map(|&u| u as f32).collect();
    let mut host = HostController::new(&buffers, config.settings::<f32>(), &u0).unwrap();
    let c = &design.problem.model.c;
    let c32: Vec<f32> = (0..c.nrows())
        .flat_map(|i| (0..c.ncols()).map(move |j| c[(i, j)] as f32))
        .collect();
    let (nx, ny) = (c.ncols(), c.nrows());

    let mut plant = QuadrotorPlant::new(params);
    let mut x0 = vec![0.0; nx];
    for (i, v) in [0.1, 0.0, -0.2, 0.0, 1.2, 0.0, 0.1, 0.0, -0.1, 0.0, 0.2, 0.0]
        .into_iter()
        .enumerate()
    {
        x0[i] = v;
    }
    plant.set_state(&x0).unwrap();
    let reference = [0.0f32, 0.0, 1.0, 0.0, 0.0, 0.0];

    let mut link = Link::start("link");
    let hello = link.recv(Duration::from_secs(30));
    assert!(
        matches!(hello, Some(Ok(Message::Hello(h))) if usize::from(h.n_state) == nx && h.max_iterations == 30),
        "{hello:?}"
    );
    for k in 0..40u32 {
        let x: Vec<f32> = plant.state().iter().map(|&v| v as f32).collect();
        // The firmware's y = C x, in the same order.
        let y: Vec<f32> = (0..ny)
            .map(|i| {
                c32[i * nx..(i + 1) * nx]
                    .iter()
                    .zip(&x)
                    .map(|(c, x)| c * x)
                    .sum()
            })
            .collect();
        let report = host.step(&x, &y, &reference);
        link.send_msg(&Message::Measurement(Measurement {
            seq: k,
            stamp_ns: Some(u64::from(k) * 50_000_000),
            state: Vector::from_slice(&x).unwrap(),
            reference: Vector::from_slice(&reference).unwrap(),
        }));
        let Some(Ok(Message::Command(cmd))) = link.recv(REPLY) else {
            panic!("no command at step {k}")
        };
        let host_bits: Vec<u32> = host.input().iter().map(|v| v.to_bits()).collect();
        let board_bits: Vec<u32> = cmd.input.as_slice().iter().map(|v| v.to_bits()).collect();
        assert_eq!(
            (cmd.seq, cmd.status, u32::from(cmd.iterations)),
            (k, report.status as u8, report.iterations)
        );
        assert_eq!(
            board_bits,
            host_bits,
            "step {k}: board {:?} host {:?}",
            cmd.input.as_slice(),
            host.input()
        );
        let u: Vec<f64> = host.input().iter().map(|&v| f64::from(v)).collect();
        plant.step(&u, 0.05).unwrap();
    }
    // The loop settles towards hover at z = 1 (a sanity check that this was a real loop).
    let z = plant.state()[4];
    assert!((z - 1.0).abs() < 0.2, "z = {z}");
}

/// The fuzzy pH law behind the UART: corrupted, truncated, oversized, wrong-version, NaN
/// (state, pH and reference), mis-dimensioned and bad Restart frames are counted and ignored;
/// the board keeps running and its commands equal the host f32 fuzzy controller fed only the
/// good frames, bit for bit (so no bad frame reached the law).
#[test]
fn ph_law_ignores_bad_frames_over_the_uart() {
    use mpc_core::design::fuzzy::{ph_fuzzy_design, HostFuzzy};
    use mpc_core::design::ControllerConfig;
    use mpc_core::design::PhFuzzyConfig;
    use mpc_core::plant::PhParams;

    require_qemu!();
    let config = PhFuzzyConfig::default();
    let params = PhParams::default();
    let design = ph_fuzzy_design(&params, config.fuzzy.clone(), config.preconditioner()).unwrap();
    let buffers = design.buffers::<f32>();
    let settings = ControllerConfig::quadrotor(config.solver.clone()).settings::<f32>();
    let q0 = params.base_flow_for_ph(7.0).unwrap() as f32;
    let mut host = HostFuzzy::new(&buffers, settings, &[q0]).unwrap();
    let x7 = params.steady_state(f64::from(q0)).unwrap();
    let good = |seq: u32, ph: f32| {
        let mut state: Vec<f32> = x7.iter().map(|&v| v as f32).collect();
        state.push(ph);
        Message::Measurement(Measurement {
            seq,
            stamp_ns: Some(u64::from(seq) * 30_000_000_000),
            state: Vector::from_slice(&state).unwrap(),
            reference: Vector::from_slice(&[4.5]).unwrap(),
        })
    };
    let mut link = Link::start("link-ph");
    let hello = link.recv(Duration::from_secs(30));
    assert!(
        matches!(hello, Some(Ok(Message::Hello(h))) if (h.n_state, h.n_reference, h.n_input, h.n_models) == (4, 1, 1, 6)),
        "{hello:?}"
    );
    let expect_command = |link: &mut Link, host: &mut HostFuzzy<'_, f32>, seq: u32, ph: f32| {
        let Message::Measurement(m) = good(seq, ph) else {
            unreachable!()
        };
        let s = m.state.as_slice();
        host.step(&s[..3], &s[3..], m.reference.as_slice());
        link.send_msg(&Message::Measurement(m));
        let Some(Ok(Message::Command(c))) = link.recv(REPLY) else {
            panic!("no command for good measurement {seq}")
        };
        assert_eq!(c.seq, seq);
        assert_eq!(
            c.input.as_slice()[0].to_bits(),
            host.input()[0].to_bits(),
            "seq {seq}: board {:?} host {:?}",
            c.input.as_slice(),
            host.input()
        );
    };
    expect_command(&mut link, &mut host, 1, 7.0);

    let mut frame = [0u8; MAX_ENCODED];
    let n = encode(&good(2, 6.9), &mut frame).unwrap();
    let mut corrupted = frame[..n].to_vec();
    corrupted[n / 2] ^= if corrupted[n / 2] == 0x40 { 0x20 } else { 0x40 };
    link.send(&corrupted);
    link.send(&frame[..n / 3]);
    link.send(&[0]);
    link.send(&[0x5A; 3 * MAX_ENCODED]);
    link.send(&[0]);
    link.send(&edited(&good(3, 6.9), |raw| raw[0] = 7));
    let nan_state = |seq: u32, index: usize| {
        let Message::Measurement(mut m) = good(seq, 6.9) else {
            unreachable!()
        };
        let mut s = m.state.as_slice().to_vec();
        s[index] = f32::NAN;
        m.state = Vector::from_slice(&s).unwrap();
        Message::Measurement(m)
    };
    // NaN in a concentration, NaN in the measured pH, ∞ in the reference: a Fault each.
    for (seq, msg) in [
        (4, nan_state(4, 1)),
        (5, nan_state(5, 3)),
        (6, {
            let Message::Measurement(mut m) = good(6, 6.9) else {
                unreachable!()
            };
            m.reference = Vector::from_slice(&[f32::INFINITY]).unwrap();
            Message::Measurement(m)
        }),
    ] {
        link.send_msg(&msg);
        let f = link.recv(REPLY);
        assert!(
            matches!(f, Some(Ok(Message::Fault(f))) if f.code == FaultCode::NonFiniteMeasurement && f.seq == seq),
            "{f:?}"
        );
    }
    // A quadrotor-sized Measurement: valid frame, wrong dimensions for this law.
    link.send_msg(&measurement(7, 0.5));
    let f = link.recv(REPLY);
    assert!(
        matches!(f, Some(Ok(Message::Fault(f))) if f.code == FaultCode::DimensionMismatch && f.seq == 7),
        "{f:?}"
    );
    // Restart frames: NaN (dropped, counted), wrong length (a Fault, nothing restarted).
    link.send_msg(&Message::Restart(Vector::from_slice(&[f32::NAN]).unwrap()));
    link.send_msg(&Message::Restart(Vector::from_slice(&[0.1, 0.2]).unwrap()));
    let f = link.recv(REPLY);
    assert!(
        matches!(f, Some(Ok(Message::Fault(f))) if f.code == FaultCode::DimensionMismatch && f.seq == 0),
        "{f:?}"
    );

    link.send_msg(&Message::StatsRequest);
    let Some(Ok(Message::Stats(s))) = link.recv(REPLY) else {
        panic!("no stats")
    };
    let c = s.counters;
    assert_eq!(c.non_finite, 4, "{c:?}");
    assert_eq!(c.oversized, 1, "{c:?}");
    assert_eq!(c.wrong_version, 1, "{c:?}");
    assert_eq!(c.bad_crc + c.truncated, 2, "{c:?}");
    // Good frames: measurements 1 and 7, the wrong-length Restart, the stats request.
    assert_eq!(c.frames_ok, 4, "{c:?}");
    assert_eq!((s.commands, s.faults), (1, 5));

    // Still running, and the law's state saw only the good frames.
    expect_command(&mut link, &mut host, 8, 6.8);
    expect_command(&mut link, &mut host, 9, 6.5);
    assert_eq!(link.decoder.counters().dropped(), 0);
}
