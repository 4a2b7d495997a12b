//! Link self-test: feeds the [`App`] good and bad frames and checks what it answers and counts.
//!
//! Runs on the QEMU binary (semihosting reports the result and sets the exit code); the board
//! binary never runs it.

use crate::app::{App, LawInfo, LinkLaw, StepSummary};
use crate::counter::Counter;
use core::fmt::Write;
use mpc_core::link::{
    cobs_encode, crc32, encode, serialize, Decoder, Endpoint, FaultCode, FrameError, LinkCounters,
    Measurement, Message, Vector, MAX_ENCODED, MAX_FRAME,
};

/// A test double, not a controller: `input[i] = state[i] + reference[i]`, so a test can check
/// that a Command answers the right Measurement. Quadrotor dimensions (12 states, 6 references,
/// 4 inputs).
#[derive(Clone, Copy, Debug, Default)]
pub struct ProbeLaw {
    /// Steps run (bad frames must never get here).
    pub calls: u32,
}

impl LinkLaw for ProbeLaw {
    fn info(&self) -> LawInfo {
        LawInfo {
            n_state: 12,
            n_reference: 6,
            n_input: 4,
            n_models: 1,
            max_iterations: 0,
            sample_period_us: 50_000,
            controller_hash: 0x5052_4F42, // "PROB"
        }
    }

    fn step(&mut self, state: &[f32], reference: &[f32], input: &mut [f32]) -> Option<StepSummary> {
        self.calls += 1;
        for (i, u) in input.iter_mut().enumerate() {
            *u = state.get(i).copied().unwrap_or(0.0) + reference.get(i).copied().unwrap_or(0.0);
        }
        Some(StepSummary {
            status: mpc_core::status::Status::Converged,
            iterations: 0,
            cost: 0.0,
            constraints: None,
        })
    }
}

/// Replies collected from the App, decoded again.
struct Replies {
    decoder: Decoder,
    last: Option<Result<Message, FrameError>>,
    count: u32,
}

impl Replies {
    fn sink(&mut self) -> impl FnMut(&[u8]) + '_ {
        |bytes: &[u8]| {
            for &b in bytes {
                if let Some(r) = self.decoder.push(b) {
                    self.last = Some(r);
                    self.count += 1;
                }
            }
        }
    }
}

fn measurement(seq: u32, nan: bool) -> Message {
    let mut state = [0.0f32; 12];
    for (i, x) in state.iter_mut().enumerate() {
        *x = seq as f32 + i as f32;
    }
    if nan {
        state[5] = f32::NAN;
    }
    Message::Measurement(Measurement {
        seq,
        stamp_ns: None,
        state: Vector::from_slice(&state).unwrap_or_default(),
        reference: Vector::from_slice(&[0.5; 6]).unwrap_or_default(),
    })
}

fn frame(msg: &Message) -> ([u8; MAX_ENCODED], usize) {
    let mut buf = [0u8; MAX_ENCODED];
    let n = encode(msg, &mut buf).unwrap_or(0);
    (buf, n)
}

/// A frame of `msg` with `edit` applied to its raw bytes and the CRC recomputed, so only the
/// edited field is wrong.
fn edited_frame(msg: &Message, edit: impl FnOnce(&mut [u8])) -> ([u8; MAX_ENCODED], usize) {
    let mut raw = [0u8; MAX_FRAME];
    let n = serialize(msg, &mut raw);
    edit(&mut raw[..n - 4]);
    let crc = crc32(&raw[..n - 4]).to_le_bytes();
    raw[n - 4..n].copy_from_slice(&crc);
    let mut buf = [0u8; MAX_ENCODED];
    let k = cobs_encode(&raw[..n], &mut buf).unwrap_or(0);
    buf[k] = 0;
    (buf, k + 1)
}

fn feed<K: Counter>(app: &mut App<ProbeLaw, K>, rx: &mut Replies, bytes: &[u8]) {
    rx.last = None;
    let mut sink = rx.sink();
    for &b in bytes {
        app.on_byte(b, &mut sink);
    }
}

/// Runs every check; returns the number passed or the first failure.
pub fn run<K: Counter>(counter: K, log: &mut impl Write) -> Result<u32, &'static str> {
    let mut app = App::new(Endpoint::Qemu, ProbeLaw::default(), counter);
    let mut rx = Replies {
        decoder: Decoder::new(),
        last: None,
        count: 0,
    };
    let mut checks = 0u32;
    let mut check = |ok: bool, what: &'static str| -> Result<(), &'static str> {
        if ok {
            checks += 1;
            Ok(())
        } else {
            Err(what)
        }
    };
    let mut expect = LinkCounters::default();

    // Hello handshake.
    let (f, n) = frame(&Message::Hello(match app.hello() {
        Message::Hello(h) => h,
        _ => return Err("hello"),
    }));
    feed(&mut app, &mut rx, &f[..n]);
    expect.frames_ok += 1;
    check(
        matches!(rx.last, Some(Ok(Message::Hello(h))) if h.n_state == 12 && h.endpoint == Endpoint::Qemu),
        "hello is answered with our hello",
    )?;

    // A good measurement gives the probe's command.
    let (good, good_len) = frame(&measurement(1, false));
    feed(&mut app, &mut rx, &good[..good_len]);
    expect.frames_ok += 1;
    let ok = match rx.last {
        Some(Ok(Message::Command(c))) => {
            c.seq == 1 && c.input.as_slice() == [1.5, 2.5, 3.5, 4.5] && c.count_kind == K::KIND
        }
        _ => false,
    };
    check(ok, "good measurement answered with its command")?;
    check(app.law().calls == 1, "law ran once")?;
    let safe = [1.5f32, 2.5, 3.5, 4.5];

    // Corrupted: one byte flipped in the middle of a frame.
    let (mut bad, n) = frame(&measurement(2, false));
    bad[n / 2] ^= 0x20;
    feed(&mut app, &mut rx, &bad[..n]);
    expect.bad_crc += 1;
    check(rx.last.is_none(), "corrupted frame gets no reply")?;
    check(
        *app.counters() == expect,
        "corrupted frame counted as bad CRC",
    )?;

    // Truncated: the first half of a frame, then a delimiter. The frame has no zero bytes
    // before its CRC, so it is one long COBS block and the cut lands inside it.
    let dense = Message::Measurement(Measurement {
        seq: 0x0303_0303,
        stamp_ns: Some(0x0101_0101_0101_0101),
        state: Vector::from_slice(&[1.1; 12]).unwrap_or_default(),
        reference: Vector::from_slice(&[1.1; 6]).unwrap_or_default(),
    });
    let (f, n) = frame(&dense);
    feed(&mut app, &mut rx, &f[..n / 2]);
    feed(&mut app, &mut rx, &[0]);
    expect.truncated += 1;
    check(
        rx.last.is_none() && *app.counters() == expect,
        "truncated frame counted",
    )?;

    // Oversized: more bytes than any frame, then a delimiter.
    for _ in 0..3 * MAX_ENCODED {
        feed(&mut app, &mut rx, &[0x42]);
    }
    feed(&mut app, &mut rx, &[0]);
    expect.oversized += 1;
    check(
        rx.last.is_none() && *app.counters() == expect,
        "oversized frame counted",
    )?;

    // Wrong protocol version, valid CRC.
    let (f, n) = edited_frame(&measurement(4, false), |raw| raw[0] = 9);
    feed(&mut app, &mut rx, &f[..n]);
    expect.wrong_version += 1;
    check(
        rx.last.is_none() && *app.counters() == expect,
        "wrong version counted",
    )?;

    // Unknown message type, valid CRC.
    let (f, n) = edited_frame(&measurement(5, false), |raw| raw[1] = 0x7E);
    feed(&mut app, &mut rx, &f[..n]);
    expect.unknown_type += 1;
    check(
        rx.last.is_none() && *app.counters() == expect,
        "unknown type counted",
    )?;

    // Wrong length: the dimensions claim one more state than the frame carries.
    let (f, n) = edited_frame(&measurement(6, false), |raw| raw[2 + 13] = 13);
    feed(&mut app, &mut rx, &f[..n]);
    expect.wrong_length += 1;
    check(
        rx.last.is_none() && *app.counters() == expect,
        "wrong length counted",
    )?;

    // NaN in the state: a fault naming the sequence number, the law does not run.
    let (f, n) = frame(&measurement(7, true));
    feed(&mut app, &mut rx, &f[..n]);
    expect.non_finite += 1;
    check(
        matches!(rx.last, Some(Ok(Message::Fault(x))) if x.code == FaultCode::NonFiniteMeasurement && x.seq == 7),
        "NaN measurement answered with a fault",
    )?;
    check(*app.counters() == expect, "NaN measurement counted")?;

    // Dimension mismatch: a valid frame with 3 states.
    let mismatch = Message::Measurement(Measurement {
        seq: 8,
        stamp_ns: None,
        state: Vector::from_slice(&[1.0; 3]).unwrap_or_default(),
        reference: Vector::from_slice(&[0.0; 6]).unwrap_or_default(),
    });
    let (f, n) = frame(&mismatch);
    feed(&mut app, &mut rx, &f[..n]);
    expect.frames_ok += 1;
    check(
        matches!(rx.last, Some(Ok(Message::Fault(x))) if x.code == FaultCode::DimensionMismatch && x.seq == 8),
        "dimension mismatch answered with a fault",
    )?;

    check(app.law().calls == 1, "no bad frame reached the law")?;
    check(app.last_input() == safe, "last safe command kept")?;

    // Garbage without a delimiter, then a delimiter-led good frame: resynchronised.
    feed(&mut app, &mut rx, &[0x13, 0x37, 0xFF, 0x01, 0x02]);
    feed(&mut app, &mut rx, &[0]);
    expect.truncated += 1;
    let (f, n) = frame(&measurement(9, false));
    feed(&mut app, &mut rx, &f[..n]);
    expect.frames_ok += 1;
    check(
        matches!(rx.last, Some(Ok(Message::Command(c))) if c.seq == 9),
        "resynchronised after garbage",
    )?;

    // Stats report the same counters.
    let (f, n) = frame(&Message::StatsRequest);
    feed(&mut app, &mut rx, &f[..n]);
    expect.frames_ok += 1;
    let ok = match rx.last {
        Some(Ok(Message::Stats(s))) => s.counters == expect && s.commands == 2 && s.faults == 2,
        _ => false,
    };
    check(ok, "stats carry the counters")?;
    check(rx.decoder.counters().dropped() == 0, "every reply decodes")?;

    writeln!(
        log,
        "selftest link: {checks} checks passed; counters {:?}",
        app.counters()
    )
    .ok();
    Ok(checks)
}
