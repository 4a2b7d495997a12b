//! The link's messages and the reasons a frame is dropped.

use super::frame::*;
use crate::qp::{MpcReport, QpStatus};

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
    pub(super) const fn from_u8(byte: u8) -> Option<Self> {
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
    /// Retired instructions: SysTick under QEMU `-icount shift=0` times 40 (method §4). Not cycles.
    Instructions = 2,
}

impl CountKind {
    pub(super) const fn from_u8(byte: u8) -> Option<Self> {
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
    pub(super) const fn from_u8(byte: u8) -> Option<Self> {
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
    pub(super) len: u8,
    pub(super) data: [f32; N],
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

    pub(super) fn all_finite(&self) -> bool {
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
    /// How the step ended: a [`crate::status::Status`] as its byte (decode with
    /// `Status::try_from`; the same values as `mpc_msgs/SolverStats.status`).
    pub status: u8,
    /// FGM iterations run.
    pub iterations: u16,
    /// What `count` measures.
    pub count_kind: CountKind,
    /// Cost of the control step in cycles or instructions, see `count_kind`.
    pub count: u32,
    /// Cost of the returned solution as the sender computes it. The firmware sends the QP
    /// objective `½ zᵀ H z + fᵀ z` in its scaled variables, without the measurement-dependent
    /// constant of method §2.3's full J (the host adds that constant if it wants J).
    pub cost: f32,
    /// The input u(k) to apply.
    pub input: Vector<MAX_INPUT>,
    /// The constrained QP's report of this step (method §2.4.3), from a law with constraints
    /// beyond the input box; `None` from a box-only law (or a step that solved no constrained
    /// QP).
    pub constraints: Option<ConstraintSummary>,
}

/// What the constrained QP of one step did, as a [`Command`] carries it: the core's
/// [`MpcReport`] in the board's f32, the counts saturated at `u16::MAX` (what
/// `mpc_msgs/ConstraintStats` publishes; the fuzzy MPC's blend summary has the same fields).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstraintSummary {
    /// How the solve ended.
    pub qp_status: QpStatus,
    /// Active-set iterations (summed over the local solves of the fuzzy MPC).
    pub iterations: u16,
    /// Rows in the final working set.
    pub active: u16,
    /// Soft rows whose multiplier sits at its cap ρ.
    pub saturated: u16,
    /// Moves whose box the relaxation rule widened.
    pub relaxed_moves: u16,
    /// ½ zᵀHz + fᵀz + Σ ρ s of the returned plan (no constant term of method §2.3).
    pub cost: f32,
    /// Largest soft-row violation.
    pub soft_violation: f32,
    /// Largest hard-row violation of the plan.
    pub hard_violation: f32,
}

impl ConstraintSummary {
    /// The summary of the core's report (counts saturated at `u16::MAX`).
    pub fn from_report(r: &MpcReport<f32>) -> Self {
        let short = |v: u32| v.min(u32::from(u16::MAX)) as u16;
        Self {
            qp_status: r.qp.status,
            iterations: short(r.qp.iterations),
            active: r.qp.active,
            saturated: r.qp.saturated,
            relaxed_moves: short(r.relaxed_moves),
            cost: r.qp.cost,
            soft_violation: r.qp.soft_violation,
            hard_violation: r.qp.hard_violation,
        }
    }

    /// Its status byte on the wire: 0 converged, 1 iteration limit, 2 infeasible, 3 invalid
    /// input (the `QP_*` values of `mpc_msgs/ConstraintStats`).
    pub const fn status_code(&self) -> u8 {
        match self.qp_status {
            QpStatus::Converged => 0,
            QpStatus::IterationLimit => 1,
            QpStatus::Infeasible => 2,
            QpStatus::InvalidInput => 3,
        }
    }

    pub(super) const fn status_from_code(code: u8) -> Option<QpStatus> {
        match code {
            0 => Some(QpStatus::Converged),
            1 => Some(QpStatus::IterationLimit),
            2 => Some(QpStatus::Infeasible),
            3 => Some(QpStatus::InvalidInput),
            _ => None,
        }
    }

    pub(super) fn all_finite(&self) -> bool {
        self.cost.is_finite() && self.soft_violation.is_finite() && self.hard_violation.is_finite()
    }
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

    pub(super) fn count(&mut self, error: FrameError) {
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
