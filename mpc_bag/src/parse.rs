//! Bounds-checked little-endian parsing of MCAP record bodies.
//!
//! Written here rather than taken from `mcap::parse_record` so that every failure is an `Err`
//! with a reason (never a panic or a huge allocation on hostile lengths) and so that the reader
//! knows the byte offset of every record it looks at.

use std::collections::BTreeMap;

/// The MCAP magic, at the start and at the end of every file.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// A cursor over one record body. Every read checks the remaining length first.
pub(crate) struct Cur<'a> {
    buf: &'a [u8],
    pos: usize,
}

pub(crate) type ParseResult<T> = Result<T, String>;

impl<'a> Cur<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub(crate) fn take(&mut self, n: u64, what: &str) -> ParseResult<&'a [u8]> {
        let remaining = self.remaining();
        if n > remaining as u64 {
            return Err(format!(
                "{what} needs {n} bytes at body offset {}, only {remaining} left",
                self.pos
            ));
        }
        let n = n as usize;
        let out = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, what: &str) -> ParseResult<[u8; N]> {
        let bytes = self.take(N as u64, what)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    pub(crate) fn u16(&mut self, what: &str) -> ParseResult<u16> {
        self.array(what).map(u16::from_le_bytes)
    }

    pub(crate) fn u32(&mut self, what: &str) -> ParseResult<u32> {
        self.array(what).map(u32::from_le_bytes)
    }

    pub(crate) fn u64(&mut self, what: &str) -> ParseResult<u64> {
        self.array(what).map(u64::from_le_bytes)
    }

    /// A `uint32` length-prefixed byte array.
    pub(crate) fn bytes32(&mut self, what: &str) -> ParseResult<&'a [u8]> {
        let len = self.u32(what)?;
        self.take(u64::from(len), what)
    }

    /// A `uint32` length-prefixed UTF-8 string.
    pub(crate) fn string(&mut self, what: &str) -> ParseResult<String> {
        let bytes = self.bytes32(what)?;
        std::str::from_utf8(bytes)
            .map(str::to_owned)
            .map_err(|e| format!("{what} is not UTF-8: {e}"))
    }

    /// A `Map<string, string>`: a `uint32` byte length, then key/value pairs.
    pub(crate) fn string_map(&mut self, what: &str) -> ParseResult<BTreeMap<String, String>> {
        let bytes = self.bytes32(what)?;
        let mut inner = Cur::new(bytes);
        let mut map = BTreeMap::new();
        while inner.remaining() > 0 {
            let key = inner.string(what)?;
            let value = inner.string(what)?;
            map.insert(key, value);
        }
        Ok(map)
    }

    /// A `Map<uint16, uint64>`: a `uint32` byte length, then 10-byte pairs.
    pub(crate) fn count_map(&mut self, what: &str) -> ParseResult<BTreeMap<u16, u64>> {
        let bytes = self.bytes32(what)?;
        let mut inner = Cur::new(bytes);
        let mut map = BTreeMap::new();
        while inner.remaining() > 0 {
            let key = inner.u16(what)?;
            let value = inner.u64(what)?;
            map.insert(key, value);
        }
        Ok(map)
    }

    pub(crate) fn rest(&mut self) -> &'a [u8] {
        let out = &self.buf[self.pos..];
        self.pos = self.buf.len();
        out
    }

    /// Fails if bytes are left over where the record should have ended.
    pub(crate) fn end(&self, what: &str) -> ParseResult<()> {
        match self.remaining() {
            0 => Ok(()),
            n => Err(format!("{n} unexpected bytes after the {what}")),
        }
    }
}

/// One record's frame: opcode, body, and where it starts.
pub(crate) struct Frame<'a> {
    pub(crate) opcode: u8,
    pub(crate) offset: u64,
    pub(crate) body: &'a [u8],
}

/// The framing outcome at one position of a record stream.
pub(crate) enum Framed<'a> {
    /// A complete record.
    Record(Frame<'a>),
    /// The stream ends exactly here.
    End,
    /// A record starts here but does not fit: (opcode if readable, needed, available).
    Short(Option<u8>, u64, u64),
}

/// Frames the record at `pos` of `buf` (opcode u8, length u64, body).
pub(crate) fn frame(buf: &[u8], pos: usize) -> Framed<'_> {
    let available = (buf.len() - pos) as u64;
    if available == 0 {
        return Framed::End;
    }
    let opcode = buf[pos];
    if available < 9 {
        return Framed::Short(Some(opcode), 9, available);
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&buf[pos + 1..pos + 9]);
    let len = u64::from_le_bytes(len);
    let needed = len.saturating_add(9);
    if needed > available {
        return Framed::Short(Some(opcode), needed, available);
    }
    let start = pos + 9;
    Framed::Record(Frame {
        opcode,
        offset: pos as u64,
        body: &buf[start..start + len as usize],
    })
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        return "no bytes".to_owned();
    }
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}
