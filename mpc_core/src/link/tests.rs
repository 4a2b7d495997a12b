use super::frame::{CRC_LEN, HEADER};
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
        constraints: None,
    })
}

/// A constrained law's Command: the QP report follows the input.
fn constrained_command(seq: u32) -> Message {
    Message::Command(Command {
        seq,
        status: 0,
        iterations: 30,
        count_kind: CountKind::Cycles,
        count: 555_220,
        cost: -3.25,
        input: Vector::from_slice(&[4.6, 0.01, -0.02, 0.0]).unwrap(),
        constraints: Some(ConstraintSummary {
            qp_status: crate::qp::QpStatus::IterationLimit,
            iterations: 23,
            active: 17,
            saturated: 2,
            relaxed_moves: 1,
            cost: 149.64292,
            soft_violation: 1.5e-3,
            hard_violation: 0.0,
        }),
    })
}

fn samples() -> [Message; 9] {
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
        constrained_command(8),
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
    assert_eq!(dec.counters().frames_ok, 9);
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
    // The previous version (whose Command status bytes meant something else) is refused.
    content[0] = PROTOCOL_VERSION - 1;
    assert_eq!(
        feed(&mut dec, &with_crc(&content)),
        std::vec![Err(FrameError::WrongVersion(PROTOCOL_VERSION - 1))]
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
        // The Command's flags: only bit 0 (the constrained report) is defined.
        (command(1), HEADER + 17, 2),
        (constrained_command(1), HEADER + 17, 3),
        // The report's QP status: 0..=3 only (255, "not solved", is no report at all).
        (constrained_command(1), HEADER + 18 + 16, 4),
        (constrained_command(1), HEADER + 18 + 16, 255),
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
    assert_eq!(dec.counters().invalid_field, 8);
    // A report flag without the report's bytes, and report bytes without the flag.
    for (msg, flags) in [(command(1), 1u8), (constrained_command(1), 0)] {
        let n = serialize(&msg, &mut raw);
        let mut content = raw[..n - CRC_LEN].to_vec();
        content[HEADER + 17] = flags;
        assert_eq!(
            feed(&mut dec, &with_crc(&content)),
            std::vec![Err(FrameError::WrongLength)],
            "{msg:?}"
        );
    }
    // The report's layout: status, four u16 counts, three f32s, after the input.
    let n = serialize(&constrained_command(1), &mut raw);
    let report = &raw[n - CRC_LEN - 21..n - CRC_LEN];
    assert_eq!(report[0], 1);
    assert_eq!(u16::from_le_bytes([report[1], report[2]]), 23);
    assert_eq!(u16::from_le_bytes([report[7], report[8]]), 1);
    assert_eq!(
        f32::from_le_bytes(report[9..13].try_into().unwrap()),
        149.64292
    );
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
        for field in 0..3 {
            let Message::Command(mut c) = constrained_command(45) else {
                unreachable!()
            };
            let q = c.constraints.as_mut().unwrap();
            *[&mut q.cost, &mut q.soft_violation, &mut q.hard_violation][field] = bad;
            let (buf, n) = frame(&Message::Command(c));
            assert!(matches!(
                feed(&mut dec, &buf[..n])[..],
                [Err(FrameError::NonFinite { seq: 45, .. })]
            ));
        }
    }
    assert_eq!(dec.counters().non_finite, 18);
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

fn arb_constraints() -> impl Strategy<Value = Option<ConstraintSummary>> {
    proptest::option::of(
        (
            0..4u8,
            proptest::array::uniform4(any::<u16>()),
            proptest::array::uniform3(-1e9f32..1e9),
        )
            .prop_map(|(status, n, v)| ConstraintSummary {
                qp_status: ConstraintSummary::status_from_code(status).unwrap(),
                iterations: n[0],
                active: n[1],
                saturated: n[2],
                relaxed_moves: n[3],
                cost: v[0],
                soft_violation: v[1],
                hard_violation: v[2],
            }),
    )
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
            arb_vec::<MAX_INPUT>(),
            arb_constraints()
        )
            .prop_map(
                |(seq, status, iterations, kind, count, cost, input, constraints)| {
                    Message::Command(Command {
                        seq,
                        status,
                        iterations,
                        count_kind: CountKind::from_u8(kind).unwrap(),
                        count,
                        cost,
                        input,
                        constraints,
                    })
                }
            ),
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
