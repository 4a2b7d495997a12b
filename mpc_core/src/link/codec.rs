//! Messages to raw frames and back (fixed little-endian layouts, checked on the way in).

use super::frame::*;
use super::message::*;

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
            w.u8(u8::from(c.constraints.is_some()));
            w.f32s(c.input.as_slice());
            if let Some(q) = &c.constraints {
                w.u8(q.status_code());
                w.u16(q.iterations);
                w.u16(q.active);
                w.u16(q.saturated);
                w.u16(q.relaxed_moves);
                w.f32s(&[q.cost, q.soft_violation, q.hard_violation]);
            }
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
            let flags = r.u8();
            let reported = flags & 1 != 0;
            expect(COMMAND_FIXED + 4 * n_input + usize::from(reported) * COMMAND_CONSTRAINTS)?;
            let count_kind = CountKind::from_u8(count_kind).ok_or(FrameError::InvalidField)?;
            if flags & !1 != 0 || n_input > MAX_INPUT {
                return Err(FrameError::InvalidField);
            }
            let input = r.vector(n_input);
            let constraints = if reported {
                let qp_status =
                    ConstraintSummary::status_from_code(r.u8()).ok_or(FrameError::InvalidField)?;
                Some(ConstraintSummary {
                    qp_status,
                    iterations: r.u16(),
                    active: r.u16(),
                    saturated: r.u16(),
                    relaxed_moves: r.u16(),
                    cost: r.f32(),
                    soft_violation: r.f32(),
                    hard_violation: r.f32(),
                })
            } else {
                None
            };
            if !(cost.is_finite()
                && input.all_finite()
                && constraints
                    .as_ref()
                    .is_none_or(ConstraintSummary::all_finite))
            {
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
                constraints,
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
