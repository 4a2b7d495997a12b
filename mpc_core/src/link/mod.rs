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
//! - **Command** (`0x03`, 18 + 4·n_input bytes, + 21 with the constrained report): `seq u32`
//!   (of the measurement it answers), `status u8` ([`crate::status::Status`]), `count_kind u8`
//!   ([`CountKind`]), `iterations u16`, `count u32`, `cost f32`, `n_input u8`, `flags u8`
//!   (bit 0: the constrained report follows the input; other bits must be 0),
//!   `input [f32; n_input]`, then with bit 0 the [`ConstraintSummary`]: `qp_status u8`
//!   (0 converged, 1 iteration limit, 2 infeasible, 3 invalid input; other values are refused),
//!   `iterations u16`, `active u16`, `saturated u16`, `relaxed_moves u16`, `cost f32`,
//!   `soft_violation f32`, `hard_violation f32` (finite, like every float of a frame).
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

mod codec;
mod decoder;
mod frame;
mod message;
#[cfg(test)]
mod tests;

pub use codec::{encode, parse, serialize};
pub use decoder::Decoder;
pub use frame::{
    cobs_encode, crc32, BufferTooSmall, MAX_ENCODED, MAX_FRAME, MAX_INPUT, MAX_REFERENCE,
    MAX_STATE, PROTOCOL_VERSION,
};
pub use message::{
    Command, ConstraintSummary, CountKind, Endpoint, Fault, FaultCode, FrameError, Hello,
    LinkCounters, Measurement, Message, MessageType, Stats, Vector,
};
