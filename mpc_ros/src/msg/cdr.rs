//! CDR bytes as ROS 2 puts them on the wire and in bags: a 4-byte encapsulation header
//! (`00 01 00 00`, little-endian CDR) followed by the body, aligned relative to the body's start.

use byteorder::{BigEndian, LittleEndian};
use rustdds::serialization::{from_bytes, to_vec};

use super::RosMessage;

/// The encapsulation header of little-endian plain CDR with no options.
pub const ENCAPSULATION_CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why bytes could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Fewer than the 4 bytes of the encapsulation header.
    #[error("CDR data too short: {0} bytes")]
    TooShort(usize),
    /// Not plain CDR (little or big endian), e.g. XCDR2 or a parameter list.
    #[error("unsupported CDR encapsulation {0:02x?}")]
    Encapsulation([u8; 2]),
    /// The body does not decode as the requested type.
    #[error("CDR body does not decode as {type_name}: {reason}")]
    Body {
        /// ROS name of the requested type.
        type_name: String,
        /// Decoder message.
        reason: String,
    },
}

/// Serialises `msg` as little-endian CDR with its encapsulation header.
///
/// # Panics
/// Never for the types of this crate: they hold only primitives, strings, sequences and fixed
/// arrays, all of which the CDR serialiser supports, and writing to a `Vec` cannot fail.
pub fn to_cdr<T: RosMessage>(msg: &T) -> Vec<u8> {
    let body = to_vec::<T, LittleEndian>(msg)
        .unwrap_or_else(|e| unreachable!("CDR serialisation of {}: {e}", T::info().ros_name()));
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&ENCAPSULATION_CDR_LE);
    out.extend_from_slice(&body);
    out
}

/// Decodes CDR bytes with their encapsulation header (little or big endian). Trailing bytes
/// after the message (alignment padding) are ignored.
///
/// # Errors
/// Data shorter than the header, another encapsulation, or a body that does not decode as `T`.
pub fn from_cdr<T: RosMessage>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::TooShort(bytes.len()));
    }
    let body = &bytes[4..];
    let decoded = match [bytes[0], bytes[1]] {
        [0x00, 0x01] => from_bytes::<T, LittleEndian>(body),
        [0x00, 0x00] => from_bytes::<T, BigEndian>(body),
        other => return Err(CdrError::Encapsulation(other)),
    };
    decoded.map(|(msg, _)| msg).map_err(|e| CdrError::Body {
        type_name: T::info().ros_name(),
        reason: e.to_string(),
    })
}
