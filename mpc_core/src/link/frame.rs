//! Frame layout constants, the CRC-32 and COBS stuffing.

/// Version byte at offset 0 of every raw frame. Bump it on any layout change or change of a
/// field's meaning.
///
/// 2: the Command's `status` byte is a [`crate::status::Status`], the numbering
/// `mpc_msgs/SolverStats` uses (version 1 had 3 = invalid dimension, 4 = reference out of
/// range).
///
/// 3: the Command has a `flags` byte after `n_input` and, with its bit 0, the constrained QP's
/// report ([`crate::link::ConstraintSummary`], 21 bytes) after the input.
pub const PROTOCOL_VERSION: u8 = 3;

/// Largest plant state vector a Measurement can carry.
pub const MAX_STATE: usize = 16;
/// Largest reference vector a Measurement can carry.
pub const MAX_REFERENCE: usize = 8;
/// Largest input vector a Command can carry.
pub const MAX_INPUT: usize = 8;

pub(crate) const HEADER: usize = 2;
pub(crate) const CRC_LEN: usize = 4;
pub(crate) const HELLO_BODY: usize = 15;
pub(crate) const MEASUREMENT_FIXED: usize = 15;
pub(crate) const COMMAND_FIXED: usize = 18;
/// The constrained report's bytes in a Command: status `u8`, iterations, active, saturated,
/// relaxed moves `u16`, cost, soft and hard violation `f32`.
pub(crate) const COMMAND_CONSTRAINTS: usize = 21;
pub(crate) const STATS_BODY: usize = 44;
pub(crate) const FAULT_BODY: usize = 9;

/// Largest raw (decoded) frame: a Measurement with full state and reference vectors.
pub const MAX_FRAME: usize = HEADER + MEASUREMENT_FIXED + 4 * (MAX_STATE + MAX_REFERENCE) + CRC_LEN;

/// Largest encoded frame: COBS adds one byte per started 254-byte block, plus the delimiter.
pub const MAX_ENCODED: usize = MAX_FRAME + MAX_FRAME.div_ceil(254) + 1;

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
