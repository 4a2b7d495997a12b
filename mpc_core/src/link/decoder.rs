//! The streaming decoder: bytes in, messages or counted errors out.

use super::codec::parse;
use super::frame::*;
use super::message::*;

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
