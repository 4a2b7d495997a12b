//! Hardware in the loop: the controller runs on the board (or its QEMU image) behind the
//! `mpc_core::link` protocol, and this [`Backend`] puts it into the node.
//!
//! `--backend` / the node parameter `backend` takes:
//!
//! | spec | link |
//! |---|---|
//! | `serial:/dev/ttyACM0[@115200]` | a serial port, raw 8N1 through termios (the LaunchPad's debug USB) |
//! | `tcp:127.0.0.1:PORT` | QEMU's `-serial tcp:127.0.0.1:PORT,server=on` (loopback only) |
//! | `qemu[:IMAGE]` | starts `qemu-system-arm -M mps2-an386` with the firmware's QEMU image and talks over its stdio |
//! | `inprocess` | no link: the in-process `mpc_core` controller |
//!
//! **Handshake.** The host sends a Hello naming the controller it wants (dimensions and the
//! hash of the generated data, [`crate::codegen::controller_hash`]); the board switches to that
//! law and answers with its own Hello, which must match: same dimensions and the same hash, so
//! host and board run the same design (a board flashed with other constants is refused).
//!
//! **Timing.** Each step sends a Measurement and waits for the Command with its sequence number
//! for at most one sample period; no answer in time, a Fault, or a Command with a status that is
//! not a solve is a [`BackendError`], and the node's supervisor holds its safe command. Late
//! answers to earlier samples are recognised by their sequence number and dropped.
//!
//! **Measurement layout.** The quadrotor law takes the 12 plant states (the board computes
//! y = C x itself); the pH law takes the 3 concentrations followed by the measured pH (the pH is
//! no state: the sensor measures the charge-balance root), see `firmware/src/ph.rs`.
//!
//! The board computes in f32: inputs are f32 values widened to f64. Its `cost` is the scaled QP
//! objective without the measurement-dependent constant, so the backend reports the full J as
//! NaN (like the fuzzy in-process backend, whose blended move has no single QP cost either).

use crate::backend::{Backend, BackendError, BackendOutput, NodeController};
use crate::codegen::{self, Target};
use mpc_core::controller::Status;
use mpc_core::link::{
    encode, Command, Decoder, Endpoint, Hello, Measurement, Message, Vector, MAX_ENCODED,
};
use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Where the board is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkSpec {
    /// A serial device at a baud rate.
    Serial {
        /// Device path.
        path: PathBuf,
        /// Baud rate.
        baud: u32,
    },
    /// QEMU's TCP serial server on 127.0.0.1.
    Tcp {
        /// Port.
        port: u16,
    },
    /// Start QEMU with this image (default: [`default_qemu_image`]).
    Qemu {
        /// The firmware's QEMU ELF.
        image: Option<PathBuf>,
    },
}

/// Parses a `--backend` value; `Ok(None)` for the in-process controller.
///
/// # Errors
/// An unknown kind, a bad baud rate or port, or a TCP host other than 127.0.0.1/localhost.
pub fn parse_spec(spec: &str) -> Result<Option<LinkSpec>, BackendError> {
    let bad = |why: String| Err(BackendError(format!("--backend {spec}: {why}")));
    if spec.is_empty() || spec == "inprocess" {
        return Ok(None);
    }
    if spec == "qemu" {
        return Ok(Some(LinkSpec::Qemu { image: None }));
    }
    if let Some(image) = spec.strip_prefix("qemu:") {
        return Ok(Some(LinkSpec::Qemu {
            image: Some(PathBuf::from(image)),
        }));
    }
    if let Some(rest) = spec.strip_prefix("serial:") {
        let (path, baud) = match rest.rsplit_once('@') {
            Some((p, b)) => match b.parse::<u32>() {
                Ok(b) if baud_constant(b).is_some() => (p, b),
                _ => return bad(format!("unsupported baud rate {b:?}")),
            },
            None => (rest, 115_200),
        };
        if path.is_empty() {
            return bad("no device path".into());
        }
        return Ok(Some(LinkSpec::Serial {
            path: PathBuf::from(path),
            baud,
        }));
    }
    if let Some(rest) = spec.strip_prefix("tcp:") {
        let Some((host, port)) = rest.rsplit_once(':') else {
            return bad("expected tcp:127.0.0.1:PORT".into());
        };
        if host != "127.0.0.1" && host != "localhost" {
            return bad(format!(
                "the link only goes to QEMU on this machine: host must be 127.0.0.1, got {host}"
            ));
        }
        return match port.parse::<u16>() {
            Ok(port) if port > 0 => Ok(Some(LinkSpec::Tcp { port })),
            _ => bad(format!("bad port {port:?}")),
        };
    }
    bad("expected serial:DEVICE[@BAUD], tcp:127.0.0.1:PORT, qemu[:IMAGE] or inprocess".into())
}

/// The QEMU image built by `cargo build --release` in `firmware/` (or `FGMPC_QEMU_IMAGE`).
pub fn default_qemu_image() -> PathBuf {
    if let Some(p) = std::env::var_os("FGMPC_QEMU_IMAGE") {
        return PathBuf::from(p);
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../firmware/target/thumbv7em-none-eabihf/release/qemu")
}

/// The `qemu-system-arm` arguments that boot the firmware's QEMU image in link mode `mode`
/// (`link`: quadrotor first, `link-ph`: pH first), with UART0 on stdio and deterministic
/// instruction counting.
pub fn qemu_link_args(image: &Path, mode: &str) -> Vec<String> {
    [
        "-M",
        "mps2-an386",
        "-cpu",
        "cortex-m4",
        "-icount",
        // sleep=off: without it QEMU stalls the busy-polling guest for about a second after
        // boot (measured), longer than a sample; the counts stay instructions either way.
        "shift=0,sleep=off",
        "-display",
        "none",
        "-monitor",
        "none",
        "-serial",
        "stdio",
        "-semihosting-config",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([
        format!("enable=on,target=native,arg={mode}"),
        "-kernel".into(),
        image.display().to_string(),
    ])
    .collect()
}

fn baud_constant(baud: u32) -> Option<libc::speed_t> {
    Some(match baud {
        9600 => libc::B9600,
        19_200 => libc::B19200,
        38_400 => libc::B38400,
        57_600 => libc::B57600,
        115_200 => libc::B115200,
        230_400 => libc::B230400,
        460_800 => libc::B460800,
        921_600 => libc::B921600,
        _ => return None,
    })
}

/// Opens a serial device raw (8N1, no flow control, no echo) at `baud` through termios.
fn open_serial(path: &Path, baud: u32) -> Result<std::fs::File, BackendError> {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::OpenOptionsExt;
    let err = |what: &str, e: std::io::Error| {
        BackendError(format!("serial {}: {what}: {e}", path.display()))
    };
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY)
        .open(path)
        .map_err(|e| err("open", e))?;
    let speed = baud_constant(baud).ok_or_else(|| BackendError(format!("baud {baud}")))?;
    let fd = file.as_raw_fd();
    // SAFETY: termios calls on a valid, open file descriptor with a zero-initialised struct
    // that tcgetattr fills in.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd, &mut t) != 0 {
            return Err(err("tcgetattr", std::io::Error::last_os_error()));
        }
        libc::cfmakeraw(&mut t);
        t.c_cflag |= libc::CLOCAL | libc::CREAD;
        t.c_cflag &= !(libc::CSTOPB | libc::CRTSCTS | libc::PARENB);
        t.c_cc[libc::VMIN] = 1;
        t.c_cc[libc::VTIME] = 0;
        if libc::cfsetispeed(&mut t, speed) != 0
            || libc::cfsetospeed(&mut t, speed) != 0
            || libc::tcsetattr(fd, libc::TCSANOW, &t) != 0
        {
            return Err(err("tcsetattr", std::io::Error::last_os_error()));
        }
        libc::tcflush(fd, libc::TCIOFLUSH);
    }
    Ok(file)
}

/// Moves every byte `reader` produces into a channel (a thread per link; it ends at EOF).
fn pump(mut reader: impl Read + Send + 'static) -> mpsc::Receiver<u8> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while let Ok(n) = reader.read(&mut buf) {
            if n == 0 || buf[..n].iter().any(|&b| tx.send(b).is_err()) {
                break;
            }
        }
    });
    rx
}

/// Which law the host wants on the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Law {
    Quadrotor,
    Ph,
}

/// The board's controller as a [`Backend`].
pub struct LinkBackend {
    tx: Box<dyn Write + Send>,
    rx: mpsc::Receiver<u8>,
    decoder: Decoder,
    child: Option<Child>,
    law: Law,
    board: Hello,
    seq: u32,
    deadline: Duration,
    nx: usize,
    ny: usize,
    /// (input bounds, reference bounds) of the host's design.
    bounds: (Bounds, Bounds),
}

/// Lower and upper bounds.
type Bounds = (Vec<f64>, Vec<f64>);

impl Drop for LinkBackend {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Opens the link of `spec` (see [`parse_spec`]) to a board running `controller`, whose previous
/// input is `u_initial`.
///
/// For `qemu`, the QEMU child is killed when the backend is dropped, and also (Linux
/// `PR_SET_PDEATHSIG`) when the thread that called `connect` ends: connect from the thread that
/// keeps the backend (the node's main thread).
///
/// # Errors
/// The link cannot be opened, the board does not answer the Hello within 30 s, or it runs
/// other controller data than the host's design.
pub fn connect(
    spec: &LinkSpec,
    controller: &NodeController,
    u_initial: &[f64],
) -> Result<LinkBackend, BackendError> {
    let (law, target) = match controller {
        NodeController::Linear(_) => (Law::Quadrotor, Target::Quadrotor),
        NodeController::PhFuzzy(_) => (Law::Ph, Target::Ph),
    };
    let hash = codegen::controller_hash(target, controller)
        .map_err(|e| BackendError(format!("controller data: {e}")))?;
    // The host-side design gives the dimensions and bounds the supervisor checks against.
    let local = controller.backend(u_initial)?;
    let bounds = (local.input_bounds(), local.reference_bounds());
    let (nx, ny) = (local.state_dim(), local.output_dim());
    let nu = bounds.0 .0.len();
    let (tx, rx, child): (Box<dyn Write + Send>, _, _) = match spec {
        LinkSpec::Serial { path, baud } => {
            let file = open_serial(path, *baud)?;
            let reader = file
                .try_clone()
                .map_err(|e| BackendError(format!("serial {}: {e}", path.display())))?;
            (Box::new(file), pump(reader), None)
        }
        LinkSpec::Tcp { port } => {
            let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, *port));
            let start = Instant::now();
            let stream = loop {
                match TcpStream::connect_timeout(&addr, Duration::from_secs(1)) {
                    Ok(s) => break s,
                    Err(e) if start.elapsed() > Duration::from_secs(10) => {
                        return Err(BackendError(format!("tcp {addr}: {e}")))
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(100)),
                }
            };
            let _ = stream.set_nodelay(true);
            let reader = stream
                .try_clone()
                .map_err(|e| BackendError(format!("tcp {addr}: {e}")))?;
            (Box::new(stream), pump(reader), None)
        }
        LinkSpec::Qemu { image } => {
            let image = image.clone().unwrap_or_else(default_qemu_image);
            if !image.is_file() {
                return Err(BackendError(format!(
                    "qemu: no firmware image at {} (build it: cd firmware && cargo build --release)",
                    image.display()
                )));
            }
            let mode = if law == Law::Ph { "link-ph" } else { "link" };
            let mut command = std::process::Command::new("qemu-system-arm");
            command
                .args(qemu_link_args(&image, mode))
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::null());
            // QEMU must not outlive the node, even if the node is killed without unwinding.
            // SAFETY: prctl(PR_SET_PDEATHSIG) is async-signal-safe and touches no memory of the
            // parent; it runs in the child between fork and exec.
            unsafe {
                use std::os::unix::process::CommandExt;
                command.pre_exec(|| {
                    libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                    Ok(())
                });
            }
            let mut child = command
                .spawn()
                .map_err(|e| BackendError(format!("starting qemu-system-arm: {e}")))?;
            let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
                let _ = child.kill();
                return Err(BackendError("qemu: no stdio pipes".into()));
            };
            (Box::new(stdin), pump(stdout), Some(child))
        }
    };
    let (n_state, n_reference, n_models) = match law {
        Law::Quadrotor => (nx, ny, 1),
        Law::Ph => (nx + ny, ny, 6),
    };
    let wanted = Hello {
        endpoint: Endpoint::Host,
        n_state: n_state as u8,
        n_reference: n_reference as u8,
        n_input: nu as u8,
        n_models,
        max_iterations: 0,
        sample_period_us: (controller.sample_time() * 1e6).round() as u32,
        controller_hash: hash,
    };
    let mut link = LinkBackend {
        tx,
        rx,
        decoder: Decoder::new(),
        child,
        law,
        board: wanted,
        seq: 0,
        deadline: Duration::from_secs_f64(controller.sample_time()),
        nx,
        ny,
        bounds,
    };
    // A leading delimiter flushes whatever partial frame the board holds.
    link.write(&[0])?;
    link.send(&Message::Hello(wanted))?;
    // The Stats answer to a StatsRequest sent right after our Hello marks the end of the Hello's
    // answer: the last board Hello before it is the reply (a boot-time Hello may come first).
    link.send(&Message::StatsRequest)?;
    let give_up = Instant::now() + Duration::from_secs(30);
    let mut answer = None;
    let board = loop {
        match link.recv_until(give_up)? {
            Some(Message::Hello(h)) if h.endpoint != Endpoint::Host => answer = Some(h),
            Some(Message::Stats(_)) if answer.is_some() => break answer.unwrap_or(wanted),
            Some(_) => {}
            None => {
                return Err(BackendError(
                    "the board did not answer the Hello within 30 s".into(),
                ))
            }
        }
    };
    if (
        board.n_state,
        board.n_reference,
        board.n_input,
        board.n_models,
    ) != (
        wanted.n_state,
        wanted.n_reference,
        wanted.n_input,
        wanted.n_models,
    ) || board.controller_hash != hash
    {
        return Err(BackendError(format!(
            "the board runs another controller: {board:?}; the host's design needs {} states, \
             {} references, {} inputs, {} models and data hash {hash:#010x} (regenerate with \
             `fgmpc codegen` and rebuild/flash the firmware)",
            wanted.n_state, wanted.n_reference, wanted.n_input, wanted.n_models
        )));
    }
    link.board = board;
    link.restart(u_initial);
    Ok(link)
}

/// [`parse_spec`] then [`connect`]: the backend a `--backend` value asks for (the in-process one
/// for `inprocess`).
///
/// # Errors
/// As [`parse_spec`], [`connect`] and [`NodeController::backend`].
pub fn backend(
    spec: &str,
    controller: &NodeController,
    u_initial: &[f64],
) -> Result<Box<dyn Backend>, BackendError> {
    match parse_spec(spec)? {
        None => controller.backend(u_initial),
        Some(s) => Ok(Box::new(connect(&s, controller, u_initial)?)),
    }
}

impl LinkBackend {
    /// The board's Hello.
    pub fn board(&self) -> &Hello {
        &self.board
    }

    /// The longest wait for a Command (one sample period by default).
    pub fn set_deadline(&mut self, deadline: Duration) {
        self.deadline = deadline;
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), BackendError> {
        self.tx
            .write_all(bytes)
            .and_then(|()| self.tx.flush())
            .map_err(|e| BackendError(format!("link write: {e}")))
    }

    fn send(&mut self, msg: &Message) -> Result<(), BackendError> {
        let mut buf = [0u8; MAX_ENCODED];
        let n = encode(msg, &mut buf).map_err(|_| BackendError("link: frame too large".into()))?;
        self.write(&buf[..n])
    }

    /// The next good message before `until`; bad frames are counted by the decoder and skipped.
    fn recv_until(&mut self, until: Instant) -> Result<Option<Message>, BackendError> {
        loop {
            let Some(left) = until.checked_duration_since(Instant::now()) else {
                return Ok(None);
            };
            match self.rx.recv_timeout(left) {
                Ok(b) => {
                    if let Some(Ok(m)) = self.decoder.push(b) {
                        return Ok(Some(m));
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => return Ok(None),
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(BackendError("the link closed".into()))
                }
            }
        }
    }

    /// Sends one Measurement and waits for its Command.
    fn exchange(&mut self, state: &[f32], reference: &[f32]) -> Result<Command, BackendError> {
        self.seq = self.seq.wrapping_add(1);
        let seq = self.seq;
        let (Some(state), Some(reference)) =
            (Vector::from_slice(state), Vector::from_slice(reference))
        else {
            return Err(BackendError("measurement too large for the link".into()));
        };
        self.send(&Message::Measurement(Measurement {
            seq,
            stamp_ns: None,
            state,
            reference,
        }))?;
        let until = Instant::now() + self.deadline;
        loop {
            match self.recv_until(until)? {
                Some(Message::Command(c)) if c.seq == seq => return Ok(c),
                Some(Message::Fault(f)) if f.seq == seq => {
                    return Err(BackendError(format!("the board answered a fault: {f:?}")))
                }
                // Late answers to earlier samples, Hellos, Stats: not this sample's.
                Some(_) => {}
                None => {
                    return Err(BackendError(format!(
                        "the board did not answer sample {seq} within {:.0} ms",
                        self.deadline.as_secs_f64() * 1e3
                    )))
                }
            }
        }
    }
}

fn status(byte: u8) -> Option<Status> {
    Some(match byte {
        0 => Status::Converged,
        1 => Status::MaxIterations,
        2 => Status::NonFiniteInput,
        3 => Status::InvalidDimension,
        4 => Status::ReferenceOutOfRange,
        _ => return None,
    })
}

/// f64 → f32 for the wire: the board computes in f32.
fn narrow(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

impl Backend for LinkBackend {
    fn state_dim(&self) -> usize {
        self.nx
    }
    fn output_dim(&self) -> usize {
        self.ny
    }
    fn input_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.bounds.0.clone()
    }
    fn reference_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.bounds.1.clone()
    }

    fn step(
        &mut self,
        x: &[f64],
        y: &[f64],
        reference: &[f64],
    ) -> Result<BackendOutput, BackendError> {
        if x.len() != self.nx || y.len() != self.ny || reference.len() != self.ny {
            return Err(BackendError(format!(
                "measurement has {} states, {} outputs, {} references; the board needs {}, {}, {}",
                x.len(),
                y.len(),
                reference.len(),
                self.nx,
                self.ny,
                self.ny
            )));
        }
        let mut state = narrow(x);
        if self.law == Law::Ph {
            state.extend(narrow(y));
        }
        let c = self.exchange(&state, &narrow(reference))?;
        let st = status(c.status).filter(|s| s.solved()).ok_or_else(|| {
            BackendError(format!("the board held its input: status {}", c.status))
        })?;
        let input: Vec<f64> = c.input.as_slice().iter().map(|&u| f64::from(u)).collect();
        if input.len() != self.bounds.0 .0.len() {
            return Err(BackendError(format!(
                "the board sent {} inputs",
                input.len()
            )));
        }
        Ok(BackendOutput {
            input,
            status: st,
            iterations: u32::from(c.iterations),
            cost: f64::NAN,
            suboptimality_bound: f64::NAN,
            model_weights: Vec::new(),
        })
    }

    fn restart(&mut self, input: &[f64]) {
        if let Some(v) = Vector::from_slice(&narrow(input)) {
            // Not answered; a failure shows as a fault or a timeout at the next step.
            let _ = self.send(&Message::Restart(v));
        }
    }
}

/// One line of the firmware's QEMU benchmark output.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchLine {
    /// Benchmark name (`quadrotor_step_it30`, `ph_step_all6_models_it50`, …).
    pub name: String,
    /// Instructions per call (deterministic under `-icount shift=0`).
    pub instructions: f64,
    /// The CPI factor the firmware assumes for its estimate.
    pub cpi: f64,
}

impl BenchLine {
    /// Estimated milliseconds at 80 MHz with the stated CPI (an assumption, not a measurement).
    pub fn estimated_ms(&self) -> f64 {
        self.instructions * self.cpi / 80e6 * 1e3
    }
}

/// Parses `bench NAME reps=R total=T per_call=P instructions est_at_80MHz_cpiC=Eus` lines.
pub fn parse_bench(text: &str) -> Vec<BenchLine> {
    text.lines()
        .filter_map(|l| {
            let mut w = l.strip_prefix("bench ")?.split_whitespace();
            let name = w.next()?.to_string();
            let mut instructions = None;
            let mut cpi = None;
            let mut instruction_unit = false;
            for t in w {
                if let Some(v) = t.strip_prefix("per_call=") {
                    instructions = v.parse::<f64>().ok();
                } else if t == "instructions" {
                    instruction_unit = true;
                } else if let Some(v) = t.strip_prefix("est_at_80MHz_cpi") {
                    cpi = v.split('=').next().and_then(|c| c.parse::<f64>().ok());
                }
            }
            instruction_unit.then_some(())?;
            Some(BenchLine {
                name,
                instructions: instructions?,
                cpi: cpi?,
            })
        })
        .collect()
}

/// Runs the firmware's `bench` mode under QEMU (`-icount shift=0`, 120 s at most) and parses it.
///
/// # Errors
/// No image or QEMU, a failing run, or no benchmark lines.
pub fn run_qemu_bench(image: &Path) -> Result<Vec<BenchLine>, BackendError> {
    if !image.is_file() {
        return Err(BackendError(format!(
            "no firmware image at {} (build it: cd firmware && cargo build --release)",
            image.display()
        )));
    }
    let mut args = qemu_link_args(image, "bench");
    // The benchmark: exact instruction counting (sleep=on is QEMU's default), no serial port.
    if let Some(i) = args.iter().position(|a| a.starts_with("shift=0")) {
        args[i] = "shift=0".into();
    }
    if let Some(i) = args.iter().position(|a| a == "stdio") {
        args[i] = "null".into();
    }
    let out = std::process::Command::new("timeout")
        .arg("120")
        .arg("qemu-system-arm")
        .args(&args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| BackendError(format!("starting qemu-system-arm: {e}")))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(BackendError(format!(
            "firmware bench under QEMU failed ({}):\n{text}",
            out.status
        )));
    }
    let lines = parse_bench(&text);
    if lines.is_empty() {
        return Err(BackendError(format!("no benchmark lines in:\n{text}")));
    }
    Ok(lines)
}

/// `fgmpc table1 --target qemu`: the QEMU instruction counts of one whole control step and
/// their estimated time at 80 MHz beside the paper's milliseconds on the board.
///
/// # Errors
/// As [`run_qemu_bench`].
pub fn table1_qemu(image: &Path, paper: &[(u32, f64, f64)]) -> Result<String, BackendError> {
    use std::fmt::Write as _;
    let lines = run_qemu_bench(image)?;
    let cpi = lines.first().map_or(1.5, |l| l.cpi);
    let find = |name: &str| lines.iter().find(|l| l.name == name);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "On target: the firmware under QEMU mps2-an386 (Cortex-M4F, -icount shift=0), one whole \
         control step (y = C x, linear term, cold start, FGM with Jacobi scaling, input) at the \
         k = 0 scenario, f32.\nCounts are instructions (SysTick × 40), deterministic, not cycles; \
         est. ms = instructions × CPI {cpi} / 80 MHz, the CPI an assumption (flash wait states, \
         2-cycle loads, 3-cycle vmla); real cycles come from DWT on the board (`--features \
         board-bench`). The paper's board: double precision in software."
    );
    let _ = writeln!(
        out,
        "  {:>22} | {:>9} | {:>12} {:>10} | {:>7}",
        "iterations", "paper ms", "QEMU instr", "est. ms", "speed-up"
    );
    for &(iterations, _, paper_ms) in paper {
        if let Some(l) = find(&format!("quadrotor_step_it{iterations}")) {
            let ms = l.estimated_ms();
            let _ = writeln!(
                out,
                "  {:>22} | {:>9.2} | {:>12.0} {:>10.3} | {:>6.0}×",
                iterations,
                paper_ms,
                l.instructions,
                ms,
                paper_ms / ms
            );
        }
    }
    for l in &lines {
        let label = if let Some(rest) = l.name.strip_prefix("quadrotor_step_it") {
            match rest.split_once("_finish") {
                Some((it, rounds)) => format!("{it} + finish({rounds})"),
                None => continue,
            }
        } else if let Some(rest) = l.name.strip_prefix("ph_step_") {
            format!("pH {rest}")
        } else {
            continue;
        };
        let _ = writeln!(
            out,
            "  {:>22} | {:>9} | {:>12.0} {:>10.3} |",
            label,
            "—",
            l.instructions,
            l.estimated_ms()
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_lines_parse() {
        let l = parse_bench(
            "bench counts: instructions under QEMU\n\
             bench quadrotor_step_it30 reps=10 total=254000 per_call=25400.0 instructions est_at_80MHz_cpi1.5=476.2us\n\
               status=1 iterations=30\n\
             bench crc reps=1 total=5 per_call=5.0 cycles\n",
        );
        assert_eq!(
            l,
            vec![BenchLine {
                name: "quadrotor_step_it30".into(),
                instructions: 25400.0,
                cpi: 1.5
            }]
        );
        assert!((l[0].estimated_ms() - 0.47625).abs() < 1e-12);
    }

    #[test]
    fn specs_parse_and_tcp_stays_on_loopback() {
        assert_eq!(parse_spec("inprocess").unwrap(), None);
        assert_eq!(
            parse_spec("serial:/dev/ttyACM0").unwrap(),
            Some(LinkSpec::Serial {
                path: "/dev/ttyACM0".into(),
                baud: 115_200
            })
        );
        assert_eq!(
            parse_spec("serial:/dev/ttyUSB1@57600").unwrap(),
            Some(LinkSpec::Serial {
                path: "/dev/ttyUSB1".into(),
                baud: 57_600
            })
        );
        assert_eq!(
            parse_spec("tcp:127.0.0.1:5555").unwrap(),
            Some(LinkSpec::Tcp { port: 5555 })
        );
        assert_eq!(
            parse_spec("qemu").unwrap(),
            Some(LinkSpec::Qemu { image: None })
        );
        for bad in [
            "tcp:10.0.0.1:5555",
            "tcp:0.0.0.0:1",
            "tcp:127.0.0.1:x",
            "serial:/dev/ttyACM0@123",
            "udp:1",
        ] {
            assert!(parse_spec(bad).is_err(), "{bad}");
        }
    }
}
