//! Board link protocol, shared by the host (mpc_node) and the board (firmware).
//!
//! # Wire format
//!
//! Every message travels as one *frame*: its raw bytes are COBS-encoded (consistent overhead byte
//! stuffing, so the encoded bytes contain no `0x00`) and followed by a single `0x00` delimiter.
//! A sender may also put a `0x00` *before* a frame: empty frames are ignored, so this flushes
//! whatever partial frame the receiver holds after line noise.
//!
//! The raw (decoded) frame is, all integers and floats little-endian:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | protocol version, [`PROTOCOL_VERSION`] |
//! | 1 | 1 | message type, [`MessageType`] |
//! | 2 | n | body, a fixed layout per type (below) |
//! | 2 + n | 4 | CRC-32 (IEEE 802.3: reflected polynomial `0xEDB88320`, init and final XOR `0xFFFF_FFFF`) over bytes `0 .. 2 + n` |
//!
//! Bodies (`f32` is IEEE 754 single precision, `u16`/`u32`/`u64` unsigned):
//!
//! - **Hello** (`0x01`, 15 bytes): endpoint `u8` ([`Endpoint`]), `n_state u8`, `n_reference u8`,
//!   `n_input u8`, `n_models u8`, `max_iterations u16`, `sample_period_us u32`,
//!   `controller_hash u32`. Sent by either side; the board answers a Hello with its own.
//! - **Measurement** (`0x02`, 15 + 4·(n_state + n_reference) bytes): `seq u32`, `flags u8`
//!   (bit 0: the stamp is valid; other bits must be 0), `stamp_ns u64`, `n_state u8`,
//!   `n_reference u8`, `state [f32; n_state]`, `reference [f32; n_reference]`.
//! - **Command** (`0x03`, 17 + 4·n_input bytes): `seq u32` (of the measurement it answers),
//!   `status u8`, `count_kind u8` ([`CountKind`]), `iterations u16`, `count u32`, `cost f32`,
//!   `n_input u8`, `input [f32; n_input]`.
//! - **Stats** (`0x04`, 44 bytes): the receiver's [`LinkCounters`] (9 × `u32`, in field order),
//!   then `commands u32`, `faults u32`.
//! - **Fault** (`0x05`, 9 bytes): `code u8` ([`FaultCode`]), `seq u32`, `detail u32`.
//! - **StatsRequest** (`0x06`, 0 bytes): asks the other side for a Stats message.
//! - **Restart** (`0x07`, 1 + 4·n_input bytes): `n_input u8`, `input [f32; n_input]`. Host →
//!   board: forget the Δx history and the warm start (the next Measurement uses the k = 0 rest
//!   convention) and take `input` as u(k−1). Not answered; a wrong `n_input` gets a
//!   `DimensionMismatch` Fault with `seq` 0.
//!
//! The largest raw frame is [`MAX_FRAME`] bytes, the largest encoded one [`MAX_ENCODED`].
//!
//! # Receiving
//!
//! [`Decoder`] takes bytes one at a time into a fixed buffer and yields a message or an error at
//! each delimiter. Bad frames (bad COBS, bad CRC, too short, too long for the buffer, unknown
//! type, wrong version, wrong body length, invalid field, non-finite float) are dropped and
//! counted in [`LinkCounters`]; the caller gets the error, never the message, so it cannot act on
//! a bad frame. A frame that carries a NaN or infinity is reported as [`FrameError::NonFinite`]
//! with its sequence number, so the board can answer with a [`Fault`] and keep its last safe
//! command. Nothing here panics or allocates.

/// Version byte at offset 0 of every raw frame. Bump it on any layout change.
pub const PROTOCOL_VERSION: u8 = 1;

/// Largest plant state vector a Measurement can carry.
pub const MAX_STATE: usize = 16;
/// Largest reference vector a Measurement can carry.
pub const MAX_REFERENCE: usize = 8;
/// Largest input vector a Command can carry.
pub const MAX_INPUT: usize = 8;

const HEADER: usize = 2;
const CRC_LEN: usize = 4;
const HELLO_BODY: usize = 15;
const MEASUREMENT_FIXED: usize = 15;
const COMMAND_FIXED: usize = 17;
const STATS_BODY: usize = 44;
const FAULT_BODY: usize = 9;

/// Largest raw (decoded) frame: a Measurement with full state and reference vectors.
pub const MAX_FRAME: usize = HEADER + MEASUREMENT_FIXED + 4 * (MAX_STATE + MAX_REFERENCE) + CRC_LEN;

/// Largest encoded frame: COBS adds one byte per started 254-byte block, plus the delimiter.
pub const MAX_ENCODED: usize = MAX_FRAME + MAX_FRAME.div_ceil(254) + 1;

/// Message type byte at offset 1 of a raw frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum MessageType {
    /// [`Hello`].
    Hello = 0x01,
    /// [`Measurement`].
    Measurement = 0x02,
    /// [`Command`].
    Command = 0x03,
    /// [`Stats`].
    Stats = 0x04,
    /// [`Fault`].
    Fault = 0x05,
    /// [`Message::StatsRequest`].
    StatsRequest = 0x06,
    /// [`Message::Restart`].
    Restart = 0x07,
}

impl MessageType {
    /// The type for a type byte, if it is one.
    pub const fn from_u8(byte: u8) -> Option<Self> {
        match byte {
            0x01 => Some(Self::Hello),
            0x02 => Some(Self::Measurement),
            0x03 => Some(Self::Command),
            0x04 => Some(Self::Stats),
            0x05 => Some(Self::Fault),
            0x06 => Some(Self::StatsRequest),
            0x07 => Some(Self::Restart),
            _ => None,
        }
    }
}

/// Who sent a Hello.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Endpoint {
    /// The host (mpc_node or a test).
    Host = 0,
    /// The LM4F120 LaunchPad.
    Lm4f120 = 1,
    /// The QEMU mps2-an386 image.
    Qemu = 2,
}

impl Endpoint {
    const fn from_u8(byte: u8) -> Option<Self> {
        match byte {
            0 => Some(Self::Host),
            1 => Some(Self::Lm4f120),
            2 => Some(Self::Qemu),
            _ => None,
        }
    }
}

/// What the `count` field of a [`Command`] measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum CountKind {
    /// Not measured.
    None = 0,
    /// Core clock cycles from the DWT cycle counter (the real board).
    Cycles = 1,
    /// Retired instructions: SysTick under QEMU `-icount shift=0` times 40 (SPEC 4). Not cycles.
    Instructions = 2,
}

impl CountKind {
    const fn from_u8(byte: u8) -> Option<Self> {
        match byte {
            0 => Some(Self::None),
            1 => Some(Self::Cycles),
            2 => Some(Self::Instructions),
            _ => None,
        }
    }
}

/// Why a [`Fault`] was sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum FaultCode {
    /// A Measurement carried a NaN or infinity; the last safe command is kept.
    NonFiniteMeasurement = 1,
    /// A Measurement's dimensions do not match the controller's (detail: `n_state << 8 | n_ref`).
    DimensionMismatch = 2,
    /// The control step overran its sample period (detail: the count it took).
    DeadlineMiss = 3,
    /// The board restarted after a watchdog reset.
    WatchdogReset = 4,
    /// The board has no controller for this request.
    NotConfigured = 5,
    /// A frame was dropped by the decoder (detail: the [`FrameError`] code).
    BadFrame = 6,
}

impl FaultCode {
    const fn from_u8(byte: u8) -> Option<Self> {
        match byte {
            1 => Some(Self::NonFiniteMeasurement),
            2 => Some(Self::DimensionMismatch),
            3 => Some(Self::DeadlineMiss),
            4 => Some(Self::WatchdogReset),
            5 => Some(Self::NotConfigured),
            6 => Some(Self::BadFrame),
            _ => None,
        }
    }
}

/// A vector of at most `N` f32s stored inline (no heap).
///
/// # Memory
/// `4 N + 1` bytes (plus padding).
#[derive(Clone, Copy, Debug)]
pub struct Vector<const N: usize> {
    len: u8,
    data: [f32; N],
}

impl<const N: usize> Vector<N> {
    /// The empty vector.
    pub const fn new() -> Self {
        Self {
            len: 0,
            data: [0.0; N],
        }
    }

    /// A copy of `values`, or `None` if it holds more than `N` (or 255) numbers.
    pub fn from_slice(values: &[f32]) -> Option<Self> {
        if values.len() > N || values.len() > usize::from(u8::MAX) {
            return None;
        }
        let mut v = Self::new();
        v.data[..values.len()].copy_from_slice(values);
        v.len = values.len() as u8;
        Some(v)
    }

    /// The numbers held.
    pub fn as_slice(&self) -> &[f32] {
        &self.data[..usize::from(self.len)]
    }

    /// How many numbers are held.
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// Whether no number is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn all_finite(&self) -> bool {
        self.as_slice().iter().all(|x| x.is_finite())
    }
}

impl<const N: usize> Default for Vector<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// Bitwise equality of the held numbers, so that NaN payloads compare equal to themselves.
impl<const N: usize> PartialEq for Vector<N> {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len
            && self
                .as_slice()
                .iter()
                .zip(other.as_slice())
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

/// Version handshake: who is talking and the dimensions of its controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hello {
    /// The sender.
    pub endpoint: Endpoint,
    /// Plant state dimension the sender's controller expects in a Measurement.
    pub n_state: u8,
    /// Reference dimension the sender's controller expects.
    pub n_reference: u8,
    /// Input dimension of a Command.
    pub n_input: u8,
    /// Number of local models (1 for plain MPC, 6 for the pH fuzzy MPC).
    pub n_models: u8,
    /// Iteration limit of the FGM per step.
    pub max_iterations: u16,
    /// Sample period Ts in microseconds (the host's deadline for an answer).
    pub sample_period_us: u32,
    /// Identifies the controller data (a hash of the generated constants), so host and board can
    /// check they run the same design.
    pub controller_hash: u32,
}

/// Plant measurement and reference, host → board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// Sequence number, echoed by the Command that answers it.
    pub seq: u32,
    /// Simulated time of the sample in nanoseconds, if the host has one.
    pub stamp_ns: Option<u64>,
    /// Measured plant state x(k) (not the augmented state).
    pub state: Vector<MAX_STATE>,
    /// Output reference y_r (constant over the horizon).
    pub reference: Vector<MAX_REFERENCE>,
}

/// Control input and solver statistics, board → host.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Sequence number of the Measurement this answers.
    pub seq: u32,
    /// Solver status code (the controller's status as a byte).
    pub status: u8,
    /// FGM iterations run.
    pub iterations: u16,
    /// What `count` measures.
    pub count_kind: CountKind,
    /// Cost of the control step in cycles or instructions, see `count_kind`.
    pub count: u32,
    /// Cost of the returned solution as the sender computes it. The firmware sends the QP
    /// objective `½ zᵀ H z + fᵀ z` in its scaled variables, without the measurement-dependent
    /// constant of SPEC 2.3's full J (the host adds that constant if it wants J).
    pub cost: f32,
    /// The input u(k) to apply.
    pub input: Vector<MAX_INPUT>,
}

/// Frames seen by a [`Decoder`], by outcome.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Frames accepted and returned as messages.
    pub frames_ok: u32,
    /// Frames whose CRC did not match.
    pub bad_crc: u32,
    /// Frames shorter than header + CRC, or whose COBS block ran past the delimiter.
    pub truncated: u32,
    /// Frames longer than [`MAX_FRAME`], discarded up to the next delimiter.
    pub oversized: u32,
    /// Frames with an unknown message type.
    pub unknown_type: u32,
    /// Frames with another protocol version.
    pub wrong_version: u32,
    /// Frames whose body length does not fit their type and dimensions.
    pub wrong_length: u32,
    /// Frames with an out-of-range field (enum byte, flag bit, dimension over capacity).
    pub invalid_field: u32,
    /// Frames carrying a NaN or infinity.
    pub non_finite: u32,
}

impl LinkCounters {
    /// All dropped frames.
    pub fn dropped(&self) -> u32 {
        self.bad_crc
            .wrapping_add(self.truncated)
            .wrapping_add(self.oversized)
            .wrapping_add(self.unknown_type)
            .wrapping_add(self.wrong_version)
            .wrapping_add(self.wrong_length)
            .wrapping_add(self.invalid_field)
            .wrapping_add(self.non_finite)
    }

    fn count(&mut self, error: FrameError) {
        let c = match error {
            FrameError::BadCrc => &mut self.bad_crc,
            FrameError::Truncated => &mut self.truncated,
            FrameError::Oversized => &mut self.oversized,
            FrameError::UnknownType(_) => &mut self.unknown_type,
            FrameError::WrongVersion(_) => &mut self.wrong_version,
            FrameError::WrongLength => &mut self.wrong_length,
            FrameError::InvalidField => &mut self.invalid_field,
            FrameError::NonFinite { .. } => &mut self.non_finite,
        };
        *c = c.wrapping_add(1);
    }
}

/// Link health report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// The sender's decoder counters.
    pub counters: LinkCounters,
    /// Commands sent since start.
    pub commands: u32,
    /// Faults sent since start.
    pub faults: u32,
}

/// Something went wrong on the sender's side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault {
    /// What.
    pub code: FaultCode,
    /// Sequence number of the Measurement concerned (0 if none).
    pub seq: u32,
    /// Code-specific detail.
    pub detail: u32,
}

/// One link message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    /// Version handshake.
    Hello(Hello),
    /// Host → board measurement.
    Measurement(Measurement),
    /// Board → host command.
    Command(Command),
    /// Link health.
    Stats(Stats),
    /// Fault report.
    Fault(Fault),
    /// Ask for a Stats message.
    StatsRequest,
    /// Host → board: restart the controller with this previous input u(k−1).
    Restart(Vector<MAX_INPUT>),
}

impl Message {
    /// The type byte of this message.
    pub fn message_type(&self) -> MessageType {
        match self {
            Self::Hello(_) => MessageType::Hello,
            Self::Measurement(_) => MessageType::Measurement,
            Self::Command(_) => MessageType::Command,
            Self::Stats(_) => MessageType::Stats,
            Self::Fault(_) => MessageType::Fault,
            Self::StatsRequest => MessageType::StatsRequest,
            Self::Restart(_) => MessageType::Restart,
        }
    }
}

/// Why a received frame was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The CRC did not match.
    BadCrc,
    /// Shorter than header + CRC, or the last COBS block ran past the delimiter.
    Truncated,
    /// Longer than [`MAX_FRAME`].
    Oversized,
    /// Unknown message type byte.
    UnknownType(u8),
    /// Another protocol version.
    WrongVersion(u8),
    /// Body length does not fit the type and its dimensions.
    WrongLength,
    /// An enum byte, flag bit or dimension out of range.
    InvalidField,
    /// A float field is NaN or infinite; `seq` is the frame's sequence number.
    NonFinite {
        /// Type of the offending frame.
        message_type: MessageType,
        /// Its sequence number.
        seq: u32,
    },
}

impl FrameError {
    /// A small stable code for this error (used as [`Fault::detail`]).
    pub fn code(&self) -> u32 {
        match self {
            Self::BadCrc => 1,
            Self::Truncated => 2,
            Self::Oversized => 3,
            Self::UnknownType(_) => 4,
            Self::WrongVersion(_) => 5,
            Self::WrongLength => 6,
            Self::InvalidField => 7,
            Self::NonFinite { .. } => 8,
        }
    }
}

/// The output buffer is too small for the encoded frame (needs at most [`MAX_ENCODED`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferTooSmall;

const CRC_TABLE: [u32; 256] = crc_table();

const fn crc_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            bit += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

/// CRC-32 (IEEE 802.3 / zlib) of `data`; `crc32(b"123456789") == 0xCBF4_3926`.
pub fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc = CRC_TABLE[((crc ^ u32::from(b)) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

/// COBS-encodes `src` into `dst` (no delimiter) and returns the encoded length.
///
/// # Errors
/// [`BufferTooSmall`] if `dst` is shorter than `src.len() + src.len() / 254 + 1`.
pub fn cobs_encode(src: &[u8], dst: &mut [u8]) -> Result<usize, BufferTooSmall> {
    if dst.len() < src.len() + src.len() / 254 + 1 {
        return Err(BufferTooSmall);
    }
    let mut code_at = 0;
    let mut out = 1;
    let mut code: u8 = 1;
    for &b in src {
        if b == 0 {
            dst[code_at] = code;
            code_at = out;
            out += 1;
            code = 1;
        } else {
            dst[out] = b;
            out += 1;
            code += 1;
            if code == 0xFF {
                dst[code_at] = code;
                code_at = out;
                out += 1;
                code = 1;
            }
        }
    }
    dst[code_at] = code;
    Ok(out)
}

/// Little-endian writer over a fixed buffer; callers size the buffer to [`MAX_FRAME`], which
/// holds every message, so writes past the end are impossible by construction and are ignored.
struct Writer<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, bytes: &[u8]) {
        if let Some(dst) = self.buf.get_mut(self.len..self.len + bytes.len()) {
            dst.copy_from_slice(bytes);
            self.len += bytes.len();
        }
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }
}

/// Writes the raw frame of `msg` (header, body, CRC) into `raw` and returns its length.
pub fn serialize(msg: &Message, raw: &mut [u8; MAX_FRAME]) -> usize {
    let mut w = Writer { buf: raw, len: 0 };
    w.u8(PROTOCOL_VERSION);
    w.u8(msg.message_type() as u8);
    match msg {
        Message::Hello(h) => {
            w.u8(h.endpoint as u8);
            w.u8(h.n_state);
            w.u8(h.n_reference);
            w.u8(h.n_input);
            w.u8(h.n_models);
            w.u16(h.max_iterations);
            w.u32(h.sample_period_us);
            w.u32(h.controller_hash);
        }
        Message::Measurement(m) => {
            w.u32(m.seq);
            w.u8(u8::from(m.stamp_ns.is_some()));
            w.u64(m.stamp_ns.unwrap_or(0));
            w.u8(m.state.len);
            w.u8(m.reference.len);
            w.f32s(m.state.as_slice());
            w.f32s(m.reference.as_slice());
        }
        Message::Command(c) => {
            w.u32(c.seq);
            w.u8(c.status);
            w.u8(c.count_kind as u8);
            w.u16(c.iterations);
            w.u32(c.count);
            w.f32s(&[c.cost]);
            w.u8(c.input.len);
            w.f32s(c.input.as_slice());
        }
        Message::Stats(s) => {
            let c = &s.counters;
            for v in [
                c.frames_ok,
                c.bad_crc,
                c.truncated,
                c.oversized,
                c.unknown_type,
                c.wrong_version,
                c.wrong_length,
                c.invalid_field,
                c.non_finite,
                s.commands,
                s.faults,
            ] {
                w.u32(v);
            }
        }
        Message::Fault(f) => {
            w.u8(f.code as u8);
            w.u32(f.seq);
            w.u32(f.detail);
        }
        Message::StatsRequest => {}
        Message::Restart(input) => {
            w.u8(input.len);
            w.f32s(input.as_slice());
        }
    }
    let crc = crc32(&w.buf[..w.len]);
    w.u32(crc);
    w.len
}

/// Encodes `msg` as a complete frame (COBS + `0x00` delimiter) into `out`; returns its length.
///
/// # Errors
/// [`BufferTooSmall`] if `out` cannot hold the frame; [`MAX_ENCODED`] bytes always suffice.
pub fn encode(msg: &Message, out: &mut [u8]) -> Result<usize, BufferTooSmall> {
    let mut raw = [0u8; MAX_FRAME];
    let n = serialize(msg, &mut raw);
    let k = cobs_encode(&raw[..n], out)?;
    *out.get_mut(k).ok_or(BufferTooSmall)? = 0;
    Ok(k + 1)
}

/// Little-endian reader over a body whose length was checked beforehand.
struct Reader<'a> {
    buf: &'a [u8],
}

impl Reader<'_> {
    fn take<const K: usize>(&mut self) -> [u8; K] {
        let mut out = [0u8; K];
        if let Some((head, tail)) = self.buf.split_at_checked(K) {
            out.copy_from_slice(head);
            self.buf = tail;
        }
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    fn vector<const N: usize>(&mut self, n: usize) -> Vector<N> {
        let mut v = Vector::<N>::new();
        for x in v.data.iter_mut().take(n) {
            *x = self.f32();
        }
        v.len = n.min(N) as u8;
        v
    }
}

/// Parses one raw (COBS-decoded) frame, checking in order: length, CRC, version, type, body
/// length, fields, finiteness.
///
/// # Errors
/// The first check that fails, as a [`FrameError`].
pub fn parse(raw: &[u8]) -> Result<Message, FrameError> {
    if raw.len() < HEADER + CRC_LEN {
        return Err(FrameError::Truncated);
    }
    if raw.len() > MAX_FRAME {
        return Err(FrameError::Oversized);
    }
    let (content, crc) = raw.split_at(raw.len() - CRC_LEN);
    let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if crc32(content) != crc {
        return Err(FrameError::BadCrc);
    }
    if content[0] != PROTOCOL_VERSION {
        return Err(FrameError::WrongVersion(content[0]));
    }
    let message_type =
        MessageType::from_u8(content[1]).ok_or(FrameError::UnknownType(content[1]))?;
    let body = &content[HEADER..];
    let mut r = Reader { buf: body };
    let expect = |n: usize| {
        if body.len() == n {
            Ok(())
        } else {
            Err(FrameError::WrongLength)
        }
    };
    match message_type {
        MessageType::Hello => {
            expect(HELLO_BODY)?;
            let endpoint = Endpoint::from_u8(r.u8()).ok_or(FrameError::InvalidField)?;
            Ok(Message::Hello(Hello {
                endpoint,
                n_state: r.u8(),
                n_reference: r.u8(),
                n_input: r.u8(),
                n_models: r.u8(),
                max_iterations: r.u16(),
                sample_period_us: r.u32(),
                controller_hash: r.u32(),
            }))
        }
        MessageType::Measurement => {
            if body.len() < MEASUREMENT_FIXED {
                return Err(FrameError::WrongLength);
            }
            let seq = r.u32();
            let flags = r.u8();
            let stamp = r.u64();
            let n_state = usize::from(r.u8());
            let n_reference = usize::from(r.u8());
            expect(MEASUREMENT_FIXED + 4 * (n_state + n_reference))?;
            if flags & !1 != 0 || n_state > MAX_STATE || n_reference > MAX_REFERENCE {
                return Err(FrameError::InvalidField);
            }
            let m = Measurement {
                seq,
                stamp_ns: (flags & 1 != 0).then_some(stamp),
                state: r.vector(n_state),
                reference: r.vector(n_reference),
            };
            if !(m.state.all_finite() && m.reference.all_finite()) {
                return Err(FrameError::NonFinite { message_type, seq });
            }
            Ok(Message::Measurement(m))
        }
        MessageType::Command => {
            if body.len() < COMMAND_FIXED {
                return Err(FrameError::WrongLength);
            }
            let seq = r.u32();
            let status = r.u8();
            let count_kind = r.u8();
            let iterations = r.u16();
            let count = r.u32();
            let cost = r.f32();
            let n_input = usize::from(r.u8());
            expect(COMMAND_FIXED + 4 * n_input)?;
            let count_kind = CountKind::from_u8(count_kind).ok_or(FrameError::InvalidField)?;
            if n_input > MAX_INPUT {
                return Err(FrameError::InvalidField);
            }
            let input = r.vector(n_input);
            if !(cost.is_finite() && input.all_finite()) {
                return Err(FrameError::NonFinite { message_type, seq });
            }
            Ok(Message::Command(Command {
                seq,
                status,
                iterations,
                count_kind,
                count,
                cost,
                input,
            }))
        }
        MessageType::Stats => {
            expect(STATS_BODY)?;
            Ok(Message::Stats(Stats {
                counters: LinkCounters {
                    frames_ok: r.u32(),
                    bad_crc: r.u32(),
                    truncated: r.u32(),
                    oversized: r.u32(),
                    unknown_type: r.u32(),
                    wrong_version: r.u32(),
                    wrong_length: r.u32(),
                    invalid_field: r.u32(),
                    non_finite: r.u32(),
                },
                commands: r.u32(),
                faults: r.u32(),
            }))
        }
        MessageType::Fault => {
            expect(FAULT_BODY)?;
            let code = FaultCode::from_u8(r.u8()).ok_or(FrameError::InvalidField)?;
            Ok(Message::Fault(Fault {
                code,
                seq: r.u32(),
                detail: r.u32(),
            }))
        }
        MessageType::StatsRequest => {
            expect(0)?;
            Ok(Message::StatsRequest)
        }
        MessageType::Restart => {
            if body.is_empty() {
                return Err(FrameError::WrongLength);
            }
            let n_input = usize::from(r.u8());
            expect(1 + 4 * n_input)?;
            if n_input > MAX_INPUT {
                return Err(FrameError::InvalidField);
            }
            let input = r.vector(n_input);
            if !input.all_finite() {
                return Err(FrameError::NonFinite {
                    message_type,
                    seq: 0,
                });
            }
            Ok(Message::Restart(input))
        }
    }
}

/// Streaming frame decoder: push received bytes one at a time.
///
/// COBS is undone on the fly into a fixed buffer of [`MAX_FRAME`] bytes; a frame that does not
/// fit is discarded up to its delimiter and counted as oversized.
///
/// # Memory
/// [`MAX_FRAME`] + 48 bytes, no heap.
#[derive(Clone, Debug)]
pub struct Decoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    /// Data bytes left in the current COBS block; 0 means the next byte is a code byte.
    block_left: u8,
    /// A zero is owed before the next block (the previous code was below 0xFF).
    zero_pending: bool,
    /// At least one byte of the current frame has arrived.
    started: bool,
    /// The current frame overflowed the buffer; discard up to the delimiter.
    overflow: bool,
    counters: LinkCounters,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// An idle decoder with zeroed counters.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_FRAME],
            len: 0,
            block_left: 0,
            zero_pending: false,
            started: false,
            overflow: false,
            counters: LinkCounters {
                frames_ok: 0,
                bad_crc: 0,
                truncated: 0,
                oversized: 0,
                unknown_type: 0,
                wrong_version: 0,
                wrong_length: 0,
                invalid_field: 0,
                non_finite: 0,
            },
        }
    }

    /// Outcomes of all frames so far.
    pub fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    /// Takes one received byte. At a delimiter that ends a non-empty frame, returns the message or
    /// why the frame was dropped (already counted); otherwise `None`.
    pub fn push(&mut self, byte: u8) -> Option<Result<Message, FrameError>> {
        if byte == 0 {
            return self.end_frame();
        }
        self.started = true;
        if self.overflow {
            return None;
        }
        if self.block_left == 0 {
            if self.zero_pending {
                self.store(0);
            }
            self.zero_pending = byte != 0xFF;
            self.block_left = byte - 1;
        } else {
            self.store(byte);
            self.block_left -= 1;
        }
        None
    }

    fn store(&mut self, byte: u8) {
        match self.buf.get_mut(self.len) {
            Some(slot) => {
                *slot = byte;
                self.len += 1;
            }
            None => self.overflow = true,
        }
    }

    fn end_frame(&mut self) -> Option<Result<Message, FrameError>> {
        let started = self.started;
        let result = if self.overflow {
            Err(FrameError::Oversized)
        } else if self.block_left != 0 {
            Err(FrameError::Truncated)
        } else {
            parse(&self.buf[..self.len])
        };
        self.len = 0;
        self.block_left = 0;
        self.zero_pending = false;
        self.started = false;
        self.overflow = false;
        if !started {
            return None;
        }
        match result {
            Ok(_) => self.counters.frames_ok = self.counters.frames_ok.wrapping_add(1),
            Err(e) => self.counters.count(e),
        }
        Some(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn hello() -> Message {
        Message::Hello(Hello {
            endpoint: Endpoint::Qemu,
            n_state: 12,
            n_reference: 6,
            n_input: 4,
            n_models: 1,
            max_iterations: 30,
            sample_period_us: 50_000,
            controller_hash: 0xDEAD_BEEF,
        })
    }

    fn measurement(seq: u32) -> Message {
        let state: [f32; 12] = [0.1, 0.0, -0.2, 0.0, 1.2, 0.0, 0.1, 0.0, -0.1, 0.0, 0.2, 0.0];
        Message::Measurement(Measurement {
            seq,
            stamp_ns: Some(50_000_000 * u64::from(seq)),
            state: Vector::from_slice(&state).unwrap(),
            reference: Vector::from_slice(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap(),
        })
    }

    fn command(seq: u32) -> Message {
        Message::Command(Command {
            seq,
            status: 1,
            iterations: 30,
            count_kind: CountKind::Instructions,
            count: 23_000,
            cost: 8.5,
            input: Vector::from_slice(&[4.59, 0.0, 0.129, -0.0439]).unwrap(),
        })
    }

    fn samples() -> [Message; 8] {
        let full = Message::Measurement(Measurement {
            seq: u32::MAX,
            stamp_ns: None,
            state: Vector::from_slice(&[f32::MAX; MAX_STATE]).unwrap(),
            reference: Vector::from_slice(&[-0.0; MAX_REFERENCE]).unwrap(),
        });
        [
            hello(),
            measurement(7),
            full,
            command(7),
            Message::Stats(Stats {
                counters: LinkCounters {
                    frames_ok: 1,
                    bad_crc: 2,
                    truncated: 3,
                    oversized: 4,
                    unknown_type: 5,
                    wrong_version: 6,
                    wrong_length: 7,
                    invalid_field: 8,
                    non_finite: 9,
                },
                commands: 10,
                faults: 11,
            }),
            Message::Fault(Fault {
                code: FaultCode::NonFiniteMeasurement,
                seq: 3,
                detail: 0,
            }),
            Message::StatsRequest,
            Message::Restart(Vector::from_slice(&[0.25, -1.5]).unwrap()),
        ]
    }

    fn frame(msg: &Message) -> ([u8; MAX_ENCODED], usize) {
        let mut out = [0u8; MAX_ENCODED];
        let n = encode(msg, &mut out).unwrap();
        (out, n)
    }

    /// Feeds `bytes` and collects every outcome.
    fn feed(dec: &mut Decoder, bytes: &[u8]) -> std::vec::Vec<Result<Message, FrameError>> {
        bytes.iter().filter_map(|&b| dec.push(b)).collect()
    }

    /// Raw frame with a valid CRC over arbitrary content (to build wrong-but-checksummed frames).
    fn with_crc(content: &[u8]) -> std::vec::Vec<u8> {
        let mut v = content.to_vec();
        v.extend_from_slice(&crc32(content).to_le_bytes());
        let mut out = std::vec![0u8; v.len() + v.len() / 254 + 2];
        let n = cobs_encode(&v, &mut out).unwrap();
        out.truncate(n);
        out.push(0);
        out
    }

    #[test]
    fn crc32_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn cobs_known_vectors() {
        let cases: &[(&[u8], &[u8])] = &[
            (&[], &[1]),
            (&[0], &[1, 1]),
            (&[0, 0], &[1, 1, 1]),
            (&[0x11, 0x22, 0x00, 0x33], &[3, 0x11, 0x22, 2, 0x33]),
            (&[0x11, 0x00, 0x00, 0x00], &[2, 0x11, 1, 1, 1]),
        ];
        for (src, want) in cases {
            let mut out = [0u8; 16];
            let n = cobs_encode(src, &mut out).unwrap();
            assert_eq!(&out[..n], *want, "{src:?}");
        }
        let src: std::vec::Vec<u8> = (1..=254).collect();
        let mut out = [0u8; 300];
        let n = cobs_encode(&src, &mut out).unwrap();
        assert_eq!(n, 256);
        assert_eq!(out[0], 0xFF);
        assert_eq!(out[255], 1);
        assert!(cobs_encode(&src, &mut out[..255]).is_err());
    }

    #[test]
    fn sizes() {
        assert_eq!(MAX_FRAME, 117);
        for msg in samples() {
            let mut raw = [0u8; MAX_FRAME];
            let n = serialize(&msg, &mut raw);
            let (_, k) = frame(&msg);
            assert!(k <= MAX_ENCODED && n <= MAX_FRAME);
        }
        let mut small = [0u8; 10];
        assert_eq!(encode(&hello(), &mut small), Err(BufferTooSmall));
    }

    #[test]
    fn round_trip_samples() {
        let mut dec = Decoder::new();
        for msg in samples() {
            let (buf, n) = frame(&msg);
            assert!(!buf[..n - 1].contains(&0));
            assert_eq!(feed(&mut dec, &buf[..n]), std::vec![Ok(msg)]);
        }
        assert_eq!(dec.counters().frames_ok, 8);
        assert_eq!(dec.counters().dropped(), 0);
    }

    #[test]
    fn leading_and_repeated_delimiters_are_ignored() {
        let mut dec = Decoder::new();
        let (buf, n) = frame(&command(1));
        let mut stream = std::vec![0, 0, 0];
        stream.extend_from_slice(&buf[..n]);
        stream.extend_from_slice(&[0, 0]);
        assert_eq!(feed(&mut dec, &stream), std::vec![Ok(command(1))]);
        assert_eq!(dec.counters().dropped(), 0);
    }

    /// Every single-byte substitution anywhere in every sample frame is detected: the frame is
    /// dropped, and the decoder recovers for the next good frame.
    #[test]
    fn every_single_byte_corruption_is_detected() {
        for msg in samples() {
            let (buf, n) = frame(&msg);
            for pos in 0..n {
                for value in 0..=255u8 {
                    if value == buf[pos] {
                        continue;
                    }
                    let mut bad = buf;
                    bad[pos] = value;
                    let mut dec = Decoder::new();
                    let outcomes = feed(&mut dec, &bad[..n]);
                    assert!(
                        outcomes.iter().all(|o| o.is_err()),
                        "{msg:?}: byte {pos} = {value:#x} accepted: {outcomes:?}"
                    );
                    // A corrupted delimiter merges with the next frame: the sender's leading
                    // 0x00 flushes it.
                    let after = feed(&mut dec, &[0]);
                    assert!(after.iter().all(|o| o.is_err()));
                    assert_eq!(feed(&mut dec, &buf[..n]), std::vec![Ok(msg)]);
                    assert_eq!(dec.counters().frames_ok, 1);
                    assert!(dec.counters().dropped() >= 1);
                }
            }
        }
    }

    #[test]
    fn truncated_frames_are_dropped() {
        let msg = measurement(3);
        let (buf, n) = frame(&msg);
        for cut in 1..n - 1 {
            let mut dec = Decoder::new();
            let mut stream = buf[..cut].to_vec();
            stream.push(0);
            let out = feed(&mut dec, &stream);
            assert_eq!(out.len(), 1);
            assert!(
                matches!(out[0], Err(FrameError::Truncated | FrameError::BadCrc)),
                "cut {cut}: {out:?}"
            );
            assert_eq!(feed(&mut dec, &buf[..n]), std::vec![Ok(msg)]);
        }
        let mut dec = Decoder::new();
        assert_eq!(
            feed(&mut dec, &[3, 1, 0]),
            std::vec![Err(FrameError::Truncated)]
        );
        assert_eq!(
            feed(&mut dec, &[5, 1, 0]),
            std::vec![Err(FrameError::Truncated)]
        );
        assert_eq!(dec.counters().truncated, 2);
    }

    #[test]
    fn oversized_frames_are_dropped_and_counted_once() {
        let mut dec = Decoder::new();
        let junk = [0x5Au8; 3 * MAX_ENCODED];
        assert!(feed(&mut dec, &junk).is_empty());
        assert_eq!(feed(&mut dec, &[0]), std::vec![Err(FrameError::Oversized)]);
        assert_eq!(dec.counters().oversized, 1);
        // A frame of exactly MAX_FRAME + 1 raw bytes, valid CRC and all.
        let mut content = std::vec![PROTOCOL_VERSION, MessageType::Measurement as u8];
        content.resize(MAX_FRAME + 1 - CRC_LEN, 1);
        assert_eq!(
            feed(&mut dec, &with_crc(&content)),
            std::vec![Err(FrameError::Oversized)]
        );
        let (buf, n) = frame(&hello());
        assert_eq!(feed(&mut dec, &buf[..n]), std::vec![Ok(hello())]);
        assert_eq!(parse(&[1; MAX_FRAME + 1]), Err(FrameError::Oversized));
    }

    #[test]
    fn wrong_version_unknown_type_and_wrong_length() {
        let mut dec = Decoder::new();
        let mut raw = [0u8; MAX_FRAME];
        let n = serialize(&hello(), &mut raw);
        let mut content = raw[..n - CRC_LEN].to_vec();
        content[0] = 2;
        assert_eq!(
            feed(&mut dec, &with_crc(&content)),
            std::vec![Err(FrameError::WrongVersion(2))]
        );
        content[0] = PROTOCOL_VERSION;
        content[1] = 0x7F;
        assert_eq!(
            feed(&mut dec, &with_crc(&content)),
            std::vec![Err(FrameError::UnknownType(0x7F))]
        );
        content[1] = MessageType::Hello as u8;
        content.push(0);
        assert_eq!(
            feed(&mut dec, &with_crc(&content)),
            std::vec![Err(FrameError::WrongLength)]
        );
        // A measurement whose dimensions claim more floats than it carries.
        let n = serialize(&measurement(1), &mut raw);
        let mut content = raw[..n - CRC_LEN].to_vec();
        content[HEADER + 13] = 13;
        assert_eq!(
            feed(&mut dec, &with_crc(&content)),
            std::vec![Err(FrameError::WrongLength)]
        );
        // Dimensions over capacity with a matching length.
        let mut content = std::vec![PROTOCOL_VERSION, MessageType::Measurement as u8];
        content.extend_from_slice(&[0; 13]);
        content.extend_from_slice(&[MAX_STATE as u8 + 1, 0]);
        content.extend_from_slice(&[0; 4 * (MAX_STATE + 1)]);
        assert_eq!(
            feed(&mut dec, &with_crc(&content)),
            std::vec![Err(FrameError::InvalidField)]
        );
        let c = dec.counters();
        assert_eq!(
            (
                c.wrong_version,
                c.unknown_type,
                c.wrong_length,
                c.invalid_field
            ),
            (1, 1, 2, 1)
        );
        assert_eq!(c.frames_ok, 0);
    }

    #[test]
    fn invalid_fields() {
        let mut dec = Decoder::new();
        let mut raw = [0u8; MAX_FRAME];
        // Endpoint, count kind, fault code, measurement flag bits.
        for (msg, offset, value) in [
            (hello(), HEADER, 9u8),
            (command(1), HEADER + 5, 3),
            (
                Message::Fault(Fault {
                    code: FaultCode::DeadlineMiss,
                    seq: 0,
                    detail: 0,
                }),
                HEADER,
                0,
            ),
            (measurement(1), HEADER + 4, 2),
        ] {
            let n = serialize(&msg, &mut raw);
            let mut content = raw[..n - CRC_LEN].to_vec();
            content[offset] = value;
            assert_eq!(
                feed(&mut dec, &with_crc(&content)),
                std::vec![Err(FrameError::InvalidField)],
                "{msg:?}"
            );
        }
        assert_eq!(dec.counters().invalid_field, 4);
    }

    #[test]
    fn non_finite_fields_are_flagged_with_their_sequence_number() {
        let mut dec = Decoder::new();
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let Message::Measurement(mut m) = measurement(42) else {
                unreachable!()
            };
            m.state = Vector::from_slice(&[0.0, bad]).unwrap();
            let (buf, n) = frame(&Message::Measurement(m));
            assert_eq!(
                feed(&mut dec, &buf[..n]),
                std::vec![Err(FrameError::NonFinite {
                    message_type: MessageType::Measurement,
                    seq: 42
                })]
            );
            let Message::Measurement(mut m) = measurement(43) else {
                unreachable!()
            };
            m.reference = Vector::from_slice(&[bad]).unwrap();
            let (buf, n) = frame(&Message::Measurement(m));
            assert!(matches!(
                feed(&mut dec, &buf[..n])[..],
                [Err(FrameError::NonFinite { seq: 43, .. })]
            ));
            let Message::Command(mut c) = command(44) else {
                unreachable!()
            };
            c.cost = bad;
            let (buf, n) = frame(&Message::Command(c));
            assert!(matches!(
                feed(&mut dec, &buf[..n])[..],
                [Err(FrameError::NonFinite { seq: 44, .. })]
            ));
        }
        assert_eq!(dec.counters().non_finite, 9);
        assert_eq!(dec.counters().frames_ok, 0);
    }

    #[test]
    fn vector_capacity() {
        assert!(Vector::<2>::from_slice(&[1.0, 2.0, 3.0]).is_none());
        let v = Vector::<2>::from_slice(&[1.0]).unwrap();
        assert_eq!(
            (v.len(), v.is_empty(), v.as_slice()),
            (1, false, &[1.0][..])
        );
        assert!(Vector::<2>::default().is_empty());
    }

    fn arb_vec<const N: usize>() -> impl Strategy<Value = Vector<N>> {
        proptest::collection::vec(-1e6f32..1e6, 0..=N).prop_map(|v| Vector::from_slice(&v).unwrap())
    }

    fn arb_message() -> impl Strategy<Value = Message> {
        prop_oneof![
            (
                any::<u8>(),
                any::<u8>(),
                any::<u8>(),
                any::<u8>(),
                any::<u16>(),
                any::<u32>(),
                any::<u32>(),
                0..3u8
            )
                .prop_map(|(a, b, c, d, e, f, g, who)| Message::Hello(Hello {
                    endpoint: Endpoint::from_u8(who).unwrap(),
                    n_state: a,
                    n_reference: b,
                    n_input: c,
                    n_models: d,
                    max_iterations: e,
                    sample_period_us: f,
                    controller_hash: g,
                })),
            (
                any::<u32>(),
                any::<Option<u64>>(),
                arb_vec::<MAX_STATE>(),
                arb_vec::<MAX_REFERENCE>()
            )
                .prop_map(|(seq, stamp_ns, state, reference)| Message::Measurement(
                    Measurement {
                        seq,
                        stamp_ns,
                        state,
                        reference,
                    }
                )),
            (
                any::<u32>(),
                any::<u8>(),
                any::<u16>(),
                0..3u8,
                any::<u32>(),
                -1e9f32..1e9,
                arb_vec::<MAX_INPUT>()
            )
                .prop_map(|(seq, status, iterations, kind, count, cost, input)| {
                    Message::Command(Command {
                        seq,
                        status,
                        iterations,
                        count_kind: CountKind::from_u8(kind).unwrap(),
                        count,
                        cost,
                        input,
                    })
                }),
            (proptest::array::uniform11(any::<u32>())).prop_map(|v| Message::Stats(Stats {
                counters: LinkCounters {
                    frames_ok: v[0],
                    bad_crc: v[1],
                    truncated: v[2],
                    oversized: v[3],
                    unknown_type: v[4],
                    wrong_version: v[5],
                    wrong_length: v[6],
                    invalid_field: v[7],
                    non_finite: v[8],
                },
                commands: v[9],
                faults: v[10],
            })),
            (1..7u8, any::<u32>(), any::<u32>()).prop_map(|(code, seq, detail)| Message::Fault(
                Fault {
                    code: FaultCode::from_u8(code).unwrap(),
                    seq,
                    detail,
                }
            )),
            Just(Message::StatsRequest),
            arb_vec::<MAX_INPUT>().prop_map(Message::Restart),
        ]
    }

    proptest! {
        #[test]
        fn prop_round_trip(msgs in proptest::collection::vec(arb_message(), 1..8)) {
            let mut dec = Decoder::new();
            let mut got = std::vec::Vec::new();
            for msg in &msgs {
                let (buf, n) = frame(msg);
                prop_assert!(!buf[..n - 1].contains(&0));
                got.extend(feed(&mut dec, &buf[..n]));
            }
            let want: std::vec::Vec<_> = msgs.into_iter().map(Ok).collect();
            prop_assert_eq!(got, want);
        }

        #[test]
        fn prop_garbage_never_panics_and_resynchronises(
            garbage in proptest::collection::vec(any::<u8>(), 0..600),
            msg in arb_message(),
        ) {
            let mut dec = Decoder::new();
            for o in feed(&mut dec, &garbage) {
                // Random bytes pass a CRC-32 with probability 2^-32: treat any hit as a failure.
                prop_assert!(o.is_err());
            }
            let c = *dec.counters();
            prop_assert_eq!(c.frames_ok, 0);
            let (buf, n) = frame(&msg);
            let mut stream = std::vec![0u8];
            stream.extend_from_slice(&buf[..n]);
            // The leading delimiter flushes a partial garbage frame (an error), then the good
            // frame decodes.
            let mut out = feed(&mut dec, &stream);
            prop_assert_eq!(out.pop(), Some(Ok(msg)));
            prop_assert!(out.len() <= 1 && out.iter().all(|o| o.is_err()));
            prop_assert_eq!(dec.counters().frames_ok, 1);
        }

        #[test]
        fn prop_single_byte_corruption_detected(
            msg in arb_message(),
            pos in any::<prop::sample::Index>(),
            flip in 1..=255u8,
        ) {
            let (mut buf, n) = frame(&msg);
            let pos = pos.index(n);
            buf[pos] ^= flip;
            let mut dec = Decoder::new();
            let mut stream = buf[..n].to_vec();
            stream.push(0);
            for o in feed(&mut dec, &stream) {
                prop_assert!(o.is_err());
            }
        }

        #[test]
        fn prop_parse_never_panics(raw in proptest::collection::vec(any::<u8>(), 0..200)) {
            let _ = parse(&raw);
        }
    }
}
