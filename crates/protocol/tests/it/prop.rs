//! Property tests of the wire crate: round trips of every command, response
//! and BLE payload, totality of the decoders, and the frame accumulators
//! against a simple reference model of D3/D4.

use proptest::prelude::*;
use roverhat_protocol::accumulator::{
    Accumulator, CommandAccumulator, Feed, ResponseAccumulator, INTER_BYTE_TIMEOUT_US,
};
use roverhat_protocol::ble::{
    command_write, parse_command_write, parse_mailbox_write, CommandResponse, Telemetry,
};
use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Peripheral, Switch, Throttle, TimedThrottle, Timeout, MAILBOX_LEN,
};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{
    CommandFrame, ResponseFrame, SensorBlock, COMMAND_FRAME_LEN, PREAMBLE, RESPONSE_FRAME_LEN,
};
use roverhat_protocol::{CommandId, Error, ResponseCode};

// ---------------------------------------------------------------- strategies

fn throttle() -> impl Strategy<Value = Throttle> {
    (-100i64..=100).prop_map(|p| Throttle::new(p).unwrap())
}

fn timeout() -> impl Strategy<Value = Timeout> {
    prop_oneof![
        Just(Timeout::Unchanged),
        Just(Timeout::Forever),
        (1u64..=i32::MAX as u64).prop_map(|ms| Timeout::millis(ms).unwrap()),
        // The edges of the range.
        Just(Timeout::millis(1).unwrap()),
        Just(Timeout::millis(i32::MAX as u64).unwrap()),
    ]
}

/// A motor entry of 0x0014 as it decodes: an unchanged motor always has
/// throttle zero, since its throttle byte is ignored (D8).
fn timed() -> impl Strategy<Value = TimedThrottle> {
    (throttle(), timeout()).prop_map(|(t, to)| match to {
        Timeout::Unchanged => TimedThrottle::UNCHANGED,
        to => TimedThrottle::new(t, to),
    })
}

fn csa_gain() -> impl Strategy<Value = CsaGain> {
    (0u8..=3).prop_map(|c| CsaGain::from_code(c).unwrap())
}

fn switch() -> impl Strategy<Value = Switch> {
    any::<bool>().prop_map(Switch::from)
}

/// Every command with valid parameters.
fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        throttle().prop_map(Command::SetMotor1),
        throttle().prop_map(Command::SetMotor2),
        [throttle(), throttle()].prop_map(Command::SetMotors12),
        Just(Command::KillAll),
        switch().prop_map(|state| Command::SetPeripheralState {
            peripheral: Peripheral::Modi,
            state
        }),
        throttle().prop_map(Command::SetMotor3),
        throttle().prop_map(Command::SetMotor4),
        [throttle(), throttle()].prop_map(Command::SetMotors34),
        [throttle(), throttle(), throttle(), throttle()].prop_map(Command::SetAll),
        [timed(), timed(), timed(), timed()].prop_map(Command::SetAllFinite),
        Just(Command::SystemReset),
        Just(Command::Nop),
        any::<[u16; 4]>().prop_map(|[a, b, c, d]| Command::SetDeadZones(DeadZones {
            left_x: a,
            left_y: b,
            right_x: c,
            right_y: d,
        })),
        [csa_gain(), csa_gain(), csa_gain(), csa_gain()].prop_map(Command::SetCsaGains),
        switch().prop_map(Command::ControlTelemetry),
    ]
}

fn finite_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        any::<f32>().prop_filter("finite", |f| f.is_finite()),
        Just(0.0f32),
        Just(-0.0f32),
        -6.6f32..=6.6f32,
    ]
}

fn sensors() -> impl Strategy<Value = SensorBlock> {
    (
        any::<[i16; 3]>(),
        any::<[i16; 3]>(),
        any::<u16>(),
        [finite_f32(), finite_f32(), finite_f32(), finite_f32()],
    )
        .prop_map(|(accel, gyro, tof_mm, currents)| SensorBlock {
            accel,
            gyro,
            tof_mm,
            currents,
        })
}

fn command_id() -> impl Strategy<Value = CommandId> {
    prop_oneof![
        prop::sample::select(CommandId::ALL.to_vec()),
        any::<u16>().prop_map(CommandId::from),
    ]
}

fn response_code() -> impl Strategy<Value = ResponseCode> {
    prop_oneof![
        prop::sample::select(ResponseCode::ALL.to_vec()),
        any::<u16>().prop_map(ResponseCode::from),
    ]
}

fn telemetry() -> impl Strategy<Value = Telemetry> {
    prop_oneof![
        (
            any::<u8>(),
            any::<[i16; 3]>(),
            any::<[i16; 3]>(),
            any::<u16>()
        )
            .prop_map(|(index, accel, gyro, tof_mm)| Telemetry::Imu {
                index,
                accel,
                gyro,
                tof_mm
            }),
        (
            any::<u8>(),
            [finite_f32(), finite_f32(), finite_f32(), finite_f32()]
        )
            .prop_map(|(index, currents)| Telemetry::Currents { index, currents }),
    ]
}

/// A checksum-valid frame of `n` bytes with an arbitrary body.
fn valid_frame(n: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), n - 5).prop_map(|body| {
        let mut f = PREAMBLE.to_vec();
        f.extend_from_slice(&body);
        f.push(xor8(&body));
        f
    })
}

/// Noise that likes to look like the start of a frame.
fn garbage() -> impl Strategy<Value = Vec<u8>> {
    let piece = prop_oneof![
        4 => prop::collection::vec(any::<u8>(), 1..8),
        2 => Just(PREAMBLE.to_vec()),
        2 => (1usize..=3).prop_map(|k| PREAMBLE[..k].to_vec()),
        1 => prop::collection::vec(any::<u8>(), 0..40).prop_map(|tail| {
            let mut v = PREAMBLE.to_vec();
            v.extend(tail);
            v
        }),
        1 => prop::sample::select(PREAMBLE.to_vec()).prop_map(|b| vec![b]),
    ];
    prop::collection::vec(piece, 0..6).prop_map(|ps| ps.concat())
}

/// A stream of frames and garbage; returns the stream and where each real
/// frame starts.
fn stream(n: usize) -> impl Strategy<Value = (Vec<u8>, Vec<usize>)> {
    prop::collection::vec(
        (garbage(), prop::option::weighted(0.7, valid_frame(n))),
        0..8,
    )
    .prop_map(|parts| {
        let mut s = Vec::new();
        let mut starts = Vec::new();
        for (g, f) in parts {
            s.extend(g);
            if let Some(f) = f {
                starts.push(s.len());
                s.extend(f);
            }
        }
        (s, starts)
    })
}

fn chunk_sizes() -> impl Strategy<Value = Vec<usize>> {
    prop::collection::vec(
        prop_oneof![1usize..=3, 1usize..=64, Just(27), Just(39), Just(1000)],
        1..8,
    )
}

// ----------------------------------------------------------- reference model

fn window_is_frame(w: &[u8]) -> bool {
    w.len() >= 5 && w[..4] == PREAMBLE && xor8(&w[4..w.len() - 1]) == w[w.len() - 1]
}

/// The specification of D3 as a scan: at position i, if the N bytes from i
/// are a preamble and a valid checksum, that is a frame and the scan jumps
/// to i + N, else it moves to i + 1.
fn reference(stream: &[u8], n: usize) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + n <= stream.len() {
        if window_is_frame(&stream[i..i + n]) {
            out.push(stream[i..i + n].to_vec());
            i += n;
        } else {
            i += 1;
        }
    }
    out
}

/// `true` when some window that does not start at a real frame would pass
/// as a frame: a phantom.
fn has_phantom(stream: &[u8], starts: &[usize], n: usize) -> bool {
    (0..stream.len().saturating_sub(n - 1))
        .any(|i| !starts.contains(&i) && window_is_frame(&stream[i..i + n]))
}

/// What feeding produced.
#[derive(Debug, Default)]
struct Outcome {
    frames: Vec<Vec<u8>>,
    crc_drops: u64,
    timeout_drops: u64,
}

/// Feeds `stream` in chunks whose sizes cycle through `sizes`, checking
/// that every call makes progress, until each chunk is consumed.
fn feed_chunks<const N: usize>(
    acc: &mut Accumulator<N>,
    stream: &[u8],
    sizes: &[usize],
    mut time: impl FnMut(usize) -> Option<u64>,
) -> Result<Outcome, TestCaseError> {
    let mut out = Outcome::default();
    let mut at = 0;
    let mut k = 0;
    while at < stream.len() {
        let size = sizes[k % sizes.len()].min(stream.len() - at);
        let now = time(k);
        k += 1;
        let mut rest = &stream[at..at + size];
        at += size;
        let mut timeouts_this_chunk = 0;
        loop {
            let before = rest.len();
            let fed = match now {
                Some(t) => acc.feed_at(t, rest),
                None => acc.feed(rest),
            };
            match fed {
                Feed::Consumed => break,
                Feed::Frame { frame, rest: r } => {
                    prop_assert!(r.len() < before, "a frame must consume input");
                    out.frames.push(frame.to_vec());
                    rest = r;
                }
                Feed::Dropped { reason, rest: r } => {
                    match reason {
                        roverhat_protocol::accumulator::DropReason::BadCrc => {
                            prop_assert!(r.len() < before);
                            out.crc_drops += 1;
                        }
                        roverhat_protocol::accumulator::DropReason::Timeout => {
                            // A stale partial frame is dropped at most once,
                            // before any byte of the chunk is looked at.
                            prop_assert_eq!(r.len(), before);
                            prop_assert_eq!(before, size);
                            timeouts_this_chunk += 1;
                            prop_assert!(timeouts_this_chunk <= 1);
                            out.timeout_drops += 1;
                        }
                    }
                    rest = r;
                }
            }
        }
    }
    Ok(out)
}

fn check_counters<const N: usize>(
    acc: &Accumulator<N>,
    stream: &[u8],
    out: &Outcome,
) -> Result<(), TestCaseError> {
    let s = acc.stats();
    prop_assert_eq!(s.bytes, stream.len() as u64);
    prop_assert_eq!(s.frames, out.frames.len() as u64);
    prop_assert_eq!(s.crc_errors, out.crc_drops);
    prop_assert_eq!(s.timeouts, out.timeout_drops);
    prop_assert!(acc.pending() < N);
    if s.timeouts == 0 {
        // Every byte is in a frame, was skipped, or is still held.
        prop_assert_eq!(
            s.bytes,
            s.frames * N as u64 + s.skipped + acc.pending() as u64
        );
    }
    Ok(())
}

fn accumulator_matches_reference<const N: usize>(
    stream: &[u8],
    sizes: &[usize],
) -> Result<Outcome, TestCaseError> {
    let mut acc = Accumulator::<N>::new();
    let out = feed_chunks(&mut acc, stream, sizes, |_| None)?;
    prop_assert_eq!(&out.frames, &reference(stream, N));
    for f in &out.frames {
        prop_assert!(window_is_frame(f));
    }
    check_counters(&acc, stream, &out)?;
    Ok(out)
}

// ------------------------------------------------------------------- tests

proptest! {
    #[test]
    fn every_command_round_trips(cmd in command()) {
        let mailbox = cmd.encode_mailbox();
        prop_assert_eq!(Command::decode(cmd.id(), &mailbox), Ok(cmd));
        let frame = CommandFrame::from(&cmd);
        let bytes = frame.to_bytes();
        prop_assert_eq!(&bytes[..4], &PREAMBLE[..]);
        prop_assert_eq!(u16::from_le_bytes([bytes[4], bytes[5]]), cmd.id().value());
        prop_assert_eq!(bytes[26], xor8(&bytes[4..26]));
        let parsed = CommandFrame::parse(&bytes).unwrap();
        prop_assert_eq!(parsed, frame);
        prop_assert_eq!(parsed.command(), Ok(cmd));
    }

    #[test]
    fn mailbox_decoder_is_total(id in any::<u16>(), mailbox in any::<[u8; MAILBOX_LEN]>()) {
        let id = CommandId::from(id);
        match Command::decode(id, &mailbox) {
            Ok(cmd) => {
                prop_assert_eq!(cmd.id(), id);
                // Re-encoding keeps the meaning, even when it normalises
                // ignored bytes.
                prop_assert_eq!(Command::decode(id, &cmd.encode_mailbox()), Ok(cmd));
            }
            Err(Error::UnknownCommand(raw)) => {
                prop_assert!(!id.is_known());
                prop_assert_eq!(raw, id.value());
            }
            Err(Error::InvalidParam { command, .. }) => {
                prop_assert!(id.is_known());
                prop_assert_eq!(command, id);
            }
            Err(other) => prop_assert!(false, "unexpected error {other:?}"),
        }
    }

    #[test]
    fn every_response_round_trips(
        id in command_id(),
        code in response_code(),
        sensors in sensors(),
    ) {
        let frame = ResponseFrame::new(id, code, sensors);
        let bytes = frame.to_bytes();
        prop_assert_eq!(bytes[38], xor8(&bytes[4..38]));
        prop_assert_eq!(ResponseFrame::parse(&bytes), Ok(frame));
        prop_assert_eq!(SensorBlock::from_bytes(&sensors.to_bytes()), sensors);
    }

    #[test]
    fn any_checksum_valid_frame_reencodes_to_itself(
        cmd in valid_frame(COMMAND_FRAME_LEN),
        resp in valid_frame(RESPONSE_FRAME_LEN),
    ) {
        // Bit for bit, NaN currents included.
        let c = CommandFrame::parse(&cmd).unwrap();
        prop_assert_eq!(c.to_bytes().to_vec(), cmd);
        let r = ResponseFrame::parse(&resp).unwrap();
        prop_assert_eq!(r.to_bytes().to_vec(), resp);
    }

    #[test]
    fn frame_parsers_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..64)) {
        let c = CommandFrame::parse(&bytes);
        let r = ResponseFrame::parse(&bytes);
        if bytes.len() != COMMAND_FRAME_LEN {
            prop_assert!(
                matches!(c, Err(Error::Length { .. })),
                "expected a length error, got {:?}",
                c
            );
        }
        if bytes.len() != RESPONSE_FRAME_LEN {
            prop_assert!(
                matches!(r, Err(Error::Length { .. })),
                "expected a length error, got {:?}",
                r
            );
        }
        prop_assert_eq!(c.is_ok(), bytes.len() == COMMAND_FRAME_LEN && window_is_frame(&bytes));
        prop_assert_eq!(r.is_ok(), bytes.len() == RESPONSE_FRAME_LEN && window_is_frame(&bytes));
    }

    #[test]
    fn telemetry_round_trips(pkt in telemetry()) {
        let bytes = pkt.to_bytes();
        prop_assert_eq!(bytes[0], pkt.packet_id());
        prop_assert_eq!(bytes[1], pkt.index());
        // Reserved bytes are zero (D15).
        let reserved = if pkt.packet_id() == 1 { &bytes[16..] } else { &bytes[18..] };
        prop_assert!(reserved.iter().all(|&b| b == 0));
        prop_assert_eq!(Telemetry::parse(&bytes), Ok(pkt));
    }

    #[test]
    fn telemetry_parser_is_total(bytes in prop::collection::vec(any::<u8>(), 0..32)) {
        match Telemetry::parse(&bytes) {
            Ok(pkt) => {
                prop_assert_eq!(bytes.len(), 20);
                prop_assert!(bytes[0] == 1 || bytes[0] == 2);
                // Everything but the reserved bytes survives a round trip.
                let again = pkt.to_bytes();
                let used = if bytes[0] == 1 { 16 } else { 18 };
                prop_assert_eq!(&again[..used], &bytes[..used]);
            }
            Err(Error::Length { expected: 20, actual }) => {
                prop_assert_eq!(actual, bytes.len());
                prop_assert_ne!(actual, 20);
            }
            Err(Error::UnknownPacket(id)) => {
                prop_assert_eq!(bytes.len(), 20);
                prop_assert_eq!(id, bytes[0]);
            }
            Err(other) => prop_assert!(false, "unexpected error {other:?}"),
        }
    }

    #[test]
    fn gatt_writes(
        id in any::<u16>(),
        write in prop::collection::vec(any::<u8>(), 0..24),
        code in any::<u16>(),
    ) {
        let cid = CommandId::from(id);
        prop_assert_eq!(parse_command_write(&command_write(cid)), Ok(cid));
        prop_assert_eq!(parse_command_write(&write).is_ok(), write.len() == 2);

        match parse_mailbox_write(&write) {
            Ok(mb) => {
                prop_assert!((1..=MAILBOX_LEN).contains(&write.len()));
                prop_assert_eq!(&mb[..write.len()], &write[..]);
                prop_assert!(mb[write.len()..].iter().all(|&b| b == 0));
            }
            Err(e) => {
                prop_assert!(write.is_empty() || write.len() > MAILBOX_LEN);
                prop_assert_eq!(e, Error::Length { expected: MAILBOX_LEN, actual: write.len() });
            }
        }

        let r = CommandResponse { command_id: cid, code: ResponseCode::from(code) };
        prop_assert_eq!(CommandResponse::parse(&r.to_bytes()), Ok(r));
        prop_assert_eq!(CommandResponse::parse(&write).is_ok(), write.len() == 4);
    }

    /// A command written over BLE (mailbox, then id) means what the same
    /// command means over the UART.
    #[test]
    fn ble_command_matches_uart(cmd in command()) {
        let mb = parse_mailbox_write(&cmd.encode_mailbox()).unwrap();
        let id = parse_command_write(&command_write(cmd.id())).unwrap();
        prop_assert_eq!(Command::decode(id, &mb), Ok(cmd));
    }

    #[test]
    fn command_accumulator_matches_reference(
        (s, _) in stream(COMMAND_FRAME_LEN),
        sizes in chunk_sizes(),
    ) {
        accumulator_matches_reference::<COMMAND_FRAME_LEN>(&s, &sizes)?;
    }

    #[test]
    fn response_accumulator_matches_reference(
        (s, _) in stream(RESPONSE_FRAME_LEN),
        sizes in chunk_sizes(),
    ) {
        accumulator_matches_reference::<RESPONSE_FRAME_LEN>(&s, &sizes)?;
    }

    #[test]
    fn without_phantoms_exactly_the_real_frames_come_out(
        (cs, cstarts) in stream(COMMAND_FRAME_LEN),
        (rs, rstarts) in stream(RESPONSE_FRAME_LEN),
        sizes in chunk_sizes(),
    ) {
        prop_assume!(!has_phantom(&cs, &cstarts, COMMAND_FRAME_LEN));
        prop_assume!(!has_phantom(&rs, &rstarts, RESPONSE_FRAME_LEN));
        let want: Vec<Vec<u8>> = cstarts.iter().map(|&i| cs[i..i + 27].to_vec()).collect();
        let out = accumulator_matches_reference::<COMMAND_FRAME_LEN>(&cs, &sizes)?;
        prop_assert_eq!(out.frames, want);
        let want: Vec<Vec<u8>> = rstarts.iter().map(|&i| rs[i..i + 39].to_vec()).collect();
        let out = accumulator_matches_reference::<RESPONSE_FRAME_LEN>(&rs, &sizes)?;
        prop_assert_eq!(out.frames, want);
    }

    #[test]
    fn accumulator_survives_any_bytes(
        bytes in prop::collection::vec(any::<u8>(), 0..400),
        sizes in chunk_sizes(),
    ) {
        accumulator_matches_reference::<COMMAND_FRAME_LEN>(&bytes, &sizes)?;
        accumulator_matches_reference::<RESPONSE_FRAME_LEN>(&bytes, &sizes)?;
    }

    /// The typed accumulators hand out exactly the parsed raw frames.
    #[test]
    fn typed_accumulators_agree_with_raw(
        (cs, _) in stream(COMMAND_FRAME_LEN),
        (rs, _) in stream(RESPONSE_FRAME_LEN),
    ) {
        let mut acc = CommandAccumulator::new();
        let mut got = Vec::new();
        let mut rest = &cs[..];
        loop {
            match acc.feed(rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest: r } => { got.push(frame.to_bytes().to_vec()); rest = r; }
                Feed::Dropped { rest: r, .. } => rest = r,
            }
        }
        prop_assert_eq!(got, reference(&cs, COMMAND_FRAME_LEN));
        prop_assert_eq!(acc.stats().bytes, cs.len() as u64);

        let mut acc = ResponseAccumulator::new();
        let mut got = Vec::new();
        let mut rest = &rs[..];
        loop {
            match acc.feed(rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest: r } => { got.push(frame.to_bytes().to_vec()); rest = r; }
                Feed::Dropped { rest: r, .. } => rest = r,
            }
        }
        prop_assert_eq!(got, reference(&rs, RESPONSE_FRAME_LEN));
        prop_assert_eq!(acc.stats().bytes, rs.len() as u64);
    }

    /// With time (D4): chunks separated by a gap of 10 ms or more start
    /// afresh, so the output is the reference model run on each stretch of
    /// stream between such gaps. Shorter gaps change nothing.
    #[test]
    fn inter_byte_timeout_splits_the_stream(
        (s, _) in stream(COMMAND_FRAME_LEN),
        sizes in chunk_sizes(),
        gaps in prop::collection::vec(
            prop_oneof![
                Just(0u64),
                Just(1_000),
                Just(INTER_BYTE_TIMEOUT_US - 1),
                Just(INTER_BYTE_TIMEOUT_US),
                Just(50_000),
            ],
            1..6,
        ),
    ) {
        // Chunk k arrives at time[k]; the gap before chunk k is gaps[k % len]
        // (none before the first).
        let mut times = Vec::new();
        let mut chunk_bounds = Vec::new();
        let (mut at, mut k, mut now) = (0usize, 0usize, 0u64);
        while at < s.len() {
            if k > 0 {
                now += gaps[k % gaps.len()];
            }
            times.push(now);
            chunk_bounds.push(at);
            at += sizes[k % sizes.len()].min(s.len() - at);
            k += 1;
        }
        // Stretches between gaps of 10 ms or more.
        let mut want = Vec::new();
        let mut seg_start = 0;
        for k in 1..chunk_bounds.len() {
            if times[k] - times[k - 1] >= INTER_BYTE_TIMEOUT_US {
                want.extend(reference(&s[seg_start..chunk_bounds[k]], COMMAND_FRAME_LEN));
                seg_start = chunk_bounds[k];
            }
        }
        want.extend(reference(&s[seg_start..], COMMAND_FRAME_LEN));

        let mut acc = Accumulator::<COMMAND_FRAME_LEN>::new();
        let out = feed_chunks(&mut acc, &s, &sizes, |k| Some(times[k]))?;
        prop_assert_eq!(&out.frames, &want);
        check_counters(&acc, &s, &out)?;
        if gaps.iter().all(|&g| g < INTER_BYTE_TIMEOUT_US) {
            prop_assert_eq!(out.timeout_drops, 0);
        }
    }
}
