//! Fault campaign: UART corruption through the simulator's fault wrapper.
//!
//! A host that waits for each response (the guide's advice) talks to the
//! twin in virtual time through [`FaultLink`]: host -> fault injector ->
//! `Twin::uart_input`, and the twin's output -> fault injector -> the
//! host's `ResponseAccumulator`. Every exchange is classified from the
//! bytes as sent and as received:
//!
//! - **clean**: no fault in either direction. It must be answered with the
//!   very bytes the device sent; a clean exchange that fails is a frame lost
//!   to a desync (none allowed, D3/D4).
//! - **bit errors only** in the request: the error pattern is the XOR of
//!   sent and received bytes. XOR-8 passes a pattern exactly when the
//!   preamble is intact and every bit column of bytes 4..=26 has an even
//!   number of flips. Each pattern's acceptance by the device (seen by an
//!   observer accumulator on the corrupted stream) must match that rule;
//!   a single-bit error is never accepted. The residual rate is set against
//!   what XOR-8 predicts for the observed weights.
//! - **framing faults** (a byte dropped or inserted): counted, with any
//!   frame they made the device accept.
//!
//! Every frame the device accepted that is not the one sent in its exchange
//! is an invented frame (counted, and whether the host ever sent it). Host
//! timeouts (50 ms, the SDK's default) are counted with what the next
//! exchange did. Commands vary and carry a sequence number in their
//! parameters, so an invented frame is told from a real one.
//!
//! Short variants run in `cargo test`; the long ones (100 000 commands per
//! setting) with `cargo test --release -p roverhat-sim --test campaign_uart
//! -- --ignored --nocapture`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::collections::HashSet;

use roverhat_protocol::accumulator::{CommandAccumulator, Feed, ResponseAccumulator};
use roverhat_protocol::command::{Command, DeadZones, Millis, Throttle, TimedThrottle, Timeout};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{CommandFrame, COMMAND_FRAME_LEN, RESPONSE_FRAME_LEN};
use roverhat_protocol::{CommandId, ResponseCode};
use roverhat_sim::link::fault::{Fault, FaultLink, FaultSpec, Way};
use roverhat_sim::link::{mem, ByteLink};
use roverhat_sim::twin::{Twin, TwinConfig};

/// One byte on the wire at 115200 baud, 8N1 (10 bits), µs.
const BYTE_US: f64 = 10.0 * 1e6 / 115_200.0;
/// How long the host waits for a response (the SDK's default), µs.
const HOST_TIMEOUT_US: u64 = 50_000;

fn wire_us(bytes: usize) -> u64 {
    (bytes as f64 * BYTE_US).round() as u64
}

/// Command number `seq`: varied commands whose mailboxes differ for every
/// `seq` below 2^31.
pub fn command(seq: u64) -> Command {
    let t = |k: u64| Throttle::saturating(((seq / 201u64.pow(k as u32)) % 201) as i64 - 100);
    let ms = Millis::new(100_000 + (seq % 1_000_000_000)).unwrap();
    match seq % 4 {
        0 => Command::SetAllFinite(
            [0, 1, 2, 3].map(|k| TimedThrottle::new(t(k), Timeout::After(ms))),
        ),
        1 => Command::SetDeadZones(DeadZones {
            left_x: seq as u16,
            left_y: (seq >> 16) as u16,
            right_x: !(seq as u16),
            right_y: 20,
        }),
        2 => Command::SetAll([t(0), t(1), t(2), t(3)]),
        _ => Command::SetAllFinite([
            TimedThrottle::UNCHANGED,
            TimedThrottle::new(t(0), Timeout::Forever),
            TimedThrottle::new(t(1), Timeout::After(ms)),
            TimedThrottle::new(t(2), Timeout::After(Millis::new(1 + seq % 1000).unwrap())),
        ]),
    }
}

/// Polynomial coefficients of `sum over even k of C(n, k) x^k`, then its
/// 8th power, up to `max_w`: the number of error patterns of weight `w`
/// over `n` bytes whose 8 bit columns all have even weight.
fn even_column_patterns(n: u64, max_w: usize) -> Vec<f64> {
    let binom = |n: u64, k: u64| -> f64 {
        if k > n {
            return 0.0;
        }
        (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
    };
    let col: Vec<f64> = (0..=max_w as u64)
        .map(|k| if k % 2 == 0 { binom(n, k) } else { 0.0 })
        .collect();
    let mut acc = vec![0.0; max_w + 1];
    acc[0] = 1.0;
    for _ in 0..8 {
        let mut next = vec![0.0; max_w + 1];
        for (i, a) in acc.iter().enumerate() {
            for (j, c) in col.iter().enumerate() {
                if i + j <= max_w {
                    next[i + j] += a * c;
                }
            }
        }
        acc = next;
    }
    acc
}

/// The chance that XOR-8 passes a uniformly random error pattern of weight
/// `w` over a frame of `len` bytes (preamble intact, every column of the
/// checked bytes even), for `w` in `0..=max_w`.
pub fn xor8_pass_rate(len: usize, max_w: usize) -> Vec<f64> {
    let body = (len - 4) as u64;
    let bits = 8 * len as u64;
    let even = even_column_patterns(body, max_w);
    (0..=max_w)
        .map(|w| {
            let all = (0..w as u64).fold(1.0, |acc, i| acc * (bits - i) as f64 / (i + 1) as f64);
            even[w] / all
        })
        .collect()
}

/// XOR-8's verdict on an error pattern: passes iff the preamble is intact
/// and the checked bytes' XOR is zero.
fn xor8_passes(pattern: &[u8]) -> bool {
    pattern[..4].iter().all(|&b| b == 0) && xor8(&pattern[4..]) == 0
}

/// Counts of one direction's bit-error-only patterns by weight.
#[derive(Debug, Default, Clone)]
pub struct ByWeight {
    /// Patterns seen, index = number of flipped bits.
    pub seen: Vec<u64>,
    /// Of those, accepted by the receiver's accumulator.
    pub accepted: Vec<u64>,
}

impl ByWeight {
    fn add(&mut self, w: usize, accepted: bool) {
        if self.seen.len() <= w {
            self.seen.resize(w + 1, 0);
            self.accepted.resize(w + 1, 0);
        }
        self.seen[w] += 1;
        self.accepted[w] += u64::from(accepted);
    }

    /// Expected accepted patterns of weight >= 2 for the observed weights.
    pub fn expected_multi(&self, len: usize) -> f64 {
        let rate = xor8_pass_rate(len, self.seen.len().max(1));
        self.seen
            .iter()
            .enumerate()
            .skip(2)
            .map(|(w, &n)| n as f64 * rate[w])
            .sum::<f64>()
            + 0.0 // an empty sum is -0.0
    }

    /// Accepted patterns of weight >= 2.
    pub fn accepted_multi(&self) -> u64 {
        self.accepted.iter().skip(2).sum()
    }

    /// Patterns of weight >= 2.
    pub fn seen_multi(&self) -> u64 {
        self.seen.iter().skip(2).sum()
    }
}

/// What a campaign run counted.
#[derive(Debug, Default, Clone)]
pub struct Report {
    /// Commands sent.
    pub commands: u64,
    /// Exchanges with no fault either way.
    pub clean: u64,
    /// Clean exchanges that were not answered correctly (desync losses).
    pub clean_lost: u64,
    /// Responses received intact with the command's id.
    pub answered: u64,
    /// Exchanges the host gave up on.
    pub timeouts: u64,
    /// Timeouts whose next exchange was clean and answered.
    pub timeout_recovered_next: u64,
    /// Timeouts whose next exchange was itself hit by a fault.
    pub timeout_next_hit: u64,
    /// Timeouts whose next exchange was clean but lost.
    pub timeout_not_recovered: u64,
    /// Longest run of consecutive timeouts.
    pub max_consecutive_timeouts: u64,
    /// Frames the device accepted that differ from the one sent in their
    /// exchange.
    pub invented: u64,
    /// Of those, frames the host never sent at all.
    pub invented_never_sent: u64,
    /// Of those, the ones that came from drops or inserted bytes.
    pub invented_from_framing: u64,
    /// Invented frames that the device answered SUCCESS (changed state).
    pub invented_success: u64,
    /// Requests with bit errors only, by weight.
    pub requests: ByWeight,
    /// Responses with bit errors only, by weight.
    pub responses: ByWeight,
    /// Requests hit by a drop or an inserted byte.
    pub framing_requests: u64,
    /// Responses hit by a drop or an inserted byte.
    pub framing_responses: u64,
    /// Responses the host accepted that differ from what the device sent.
    pub corrupted_responses_accepted: u64,
    /// Bits flipped, bytes dropped, bytes inserted (both directions).
    pub faults: (u64, u64, u64),
    /// Frames the device counted as accepted (its own accumulator).
    pub device_frames: u64,
    /// Virtual time at the end, µs.
    pub virtual_us: u64,
}

fn faults_of(events: &[roverhat_sim::link::fault::FaultEvent], way: Way) -> (u64, bool) {
    let mut bits = 0;
    let mut framing = false;
    for e in events.iter().filter(|e| e.way == way) {
        match e.fault {
            Fault::BitError {
                original,
                corrupted,
            } => bits += u64::from((original ^ corrupted).count_ones()),
            Fault::Drop { .. } | Fault::Garbage { .. } => framing = true,
        }
    }
    (bits, framing)
}

fn pattern(sent: &[u8], got: &[u8]) -> Vec<u8> {
    sent.iter().zip(got).map(|(a, b)| a ^ b).collect()
}

/// Runs `n` exchanges through a fault link with `spec`, seeded by `seed`.
pub fn run(spec: &str, n: u64, seed: u64) -> Report {
    let spec: FaultSpec = spec.parse().unwrap();
    let (dev_end, host) = mem::pair();
    let mut link = FaultLink::new(dev_end, spec, seed);
    let mut twin = Twin::new(TwinConfig::default().with_seed(seed)).unwrap();
    let mut observer = CommandAccumulator::new();
    let mut host_acc = ResponseAccumulator::new();
    let mut sent_set: HashSet<[u8; COMMAND_FRAME_LEN]> = HashSet::new();
    let mut r = Report::default();
    let mut t: u64 = 1_000;
    let mut last_timed_out = false;
    let mut run_of_timeouts = 0u64;

    // Telemetry on, so responses carry sensor data (D14).
    let first = CommandFrame::from(Command::ControlTelemetry(
        roverhat_protocol::command::Switch::On,
    ))
    .to_bytes();
    twin.uart_input(t, &first);
    let _ = twin.take_uart_output();
    observer.feed_at(t, &first);

    for seq in 0..n {
        let cmd = command(seq);
        let frame = CommandFrame::from(&cmd).to_bytes();
        sent_set.insert(frame);
        r.commands += 1;

        // Host -> wire -> device.
        host.write(&frame);
        let t_dev = t + wire_us(COMMAND_FRAME_LEN);
        let mut rx = Vec::new();
        link.recv(t_dev, &mut rx).unwrap();
        let ev_req = link.take_events();
        let (req_bits, req_framing) = faults_of(&ev_req, Way::ToDevice);

        let mut accepted: Vec<[u8; COMMAND_FRAME_LEN]> = Vec::new();
        let mut rest = &rx[..];
        loop {
            match observer.feed_at(t_dev, rest) {
                Feed::Consumed => break,
                Feed::Frame { frame: f, rest: x } => {
                    accepted.push(f.to_bytes());
                    rest = x;
                }
                Feed::Dropped { rest: x, .. } => rest = x,
            }
        }
        twin.uart_input(t_dev, &rx);
        let out = twin.take_uart_output();

        // Device -> wire -> host.
        link.send(t_dev, &out).unwrap();
        let ev_rsp = link.take_events();
        let (rsp_bits, rsp_framing) = faults_of(&ev_rsp, Way::ToHost);
        let got = host.read_all();
        let t_host = t_dev + wire_us(got.len().max(out.len()));
        let mut responses = Vec::new();
        let mut rest = &got[..];
        loop {
            match host_acc.feed_at(t_host, rest) {
                Feed::Consumed => break,
                Feed::Frame { frame: f, rest: x } => {
                    responses.push(f);
                    rest = x;
                }
                Feed::Dropped { rest: x, .. } => rest = x,
            }
        }

        // The request's fate.
        for a in &accepted {
            if *a != frame {
                r.invented += 1;
                r.invented_never_sent += u64::from(!sent_set.contains(a));
                r.invented_from_framing += u64::from(req_framing);
            }
        }
        if req_framing {
            r.framing_requests += 1;
        } else if req_bits > 0 {
            let p = pattern(&frame, &rx);
            let w = p.iter().map(|b| b.count_ones() as usize).sum::<usize>();
            let took = accepted.iter().any(|a| *a != frame);
            assert_eq!(
                took,
                xor8_passes(&p),
                "seq {seq}: device acceptance of pattern {p:02x?} differs from XOR-8"
            );
            assert!(
                !(w == 1 && took),
                "seq {seq}: a single-bit error was accepted"
            );
            r.requests.add(w, took);
        }
        // What the device said about invented frames.
        if accepted.len() == 1 && accepted[0] != frame && out.len() >= RESPONSE_FRAME_LEN {
            let code = u16::from_le_bytes([out[6], out[7]]);
            r.invented_success += u64::from(code == ResponseCode::Success.value());
        }

        // The response's fate.
        if rsp_framing {
            r.framing_responses += 1;
        } else if rsp_bits > 0 && out.len() == RESPONSE_FRAME_LEN {
            let p = pattern(&out, &got);
            let w = p.iter().map(|b| b.count_ones() as usize).sum::<usize>();
            let took = responses.iter().any(|f| f.to_bytes()[..] != out[..]);
            assert_eq!(
                took,
                xor8_passes(&p),
                "seq {seq}: host acceptance differs from XOR-8"
            );
            r.responses.add(w, took);
        }
        for f in &responses {
            if out.len() != RESPONSE_FRAME_LEN || f.to_bytes()[..] != out[..] {
                r.corrupted_responses_accepted += 1;
            }
        }

        // The host's view.
        let answered = responses.len() == 1
            && out.len() == RESPONSE_FRAME_LEN
            && responses[0].to_bytes()[..] == out[..]
            && responses[0].command_id == cmd.id();
        let clean = ev_req.is_empty() && ev_rsp.is_empty();
        if clean {
            r.clean += 1;
            if !answered {
                r.clean_lost += 1;
            }
        }
        if last_timed_out {
            match (clean, answered) {
                (true, true) => r.timeout_recovered_next += 1,
                (true, false) => r.timeout_not_recovered += 1,
                (false, _) => r.timeout_next_hit += 1,
            }
        }
        if responses.is_empty() {
            r.timeouts += 1;
            run_of_timeouts += 1;
            r.max_consecutive_timeouts = r.max_consecutive_timeouts.max(run_of_timeouts);
            last_timed_out = true;
            t += HOST_TIMEOUT_US;
        } else {
            r.answered += u64::from(answered);
            run_of_timeouts = 0;
            last_timed_out = false;
            t = t_host;
        }
    }
    let (d, h) = (link.stats_to_device(), link.stats_to_host());
    r.faults = (
        d.bits_flipped + h.bits_flipped,
        d.dropped + h.dropped,
        d.inserted + h.inserted,
    );
    r.device_frames = twin.view().counters.frames_accepted;
    r.virtual_us = twin.now();
    // The device's accumulator agrees with the observer (plus the first
    // frame, telemetry on).
    assert_eq!(r.device_frames, observer.stats().frames);
    r
}

fn print(name: &str, spec: &str, r: &Report) {
    println!(
        "campaign uart {name} [{spec}]: commands={} clean={} clean_lost={} answered={} \
         timeouts={} (next clean+answered={}, next hit={}, not recovered={}, max run={}) \
         invented={} (never sent={}, from framing={}, answered SUCCESS={}) \
         single_bit_req={} single_bit_accepted={} multi_bit_req={} multi_bit_accepted={} \
         expected_by_xor8={:.2} framing_req={} framing_rsp={} \
         multi_bit_rsp={} rsp_accepted={} rsp_expected={:.2} corrupted_rsp_accepted={} \
         faults(bits,drops,inserts)={:?} virtual_s={:.1}",
        r.commands,
        r.clean,
        r.clean_lost,
        r.answered,
        r.timeouts,
        r.timeout_recovered_next,
        r.timeout_next_hit,
        r.timeout_not_recovered,
        r.max_consecutive_timeouts,
        r.invented,
        r.invented_never_sent,
        r.invented_from_framing,
        r.invented_success,
        r.requests.seen.get(1).copied().unwrap_or(0),
        r.requests.accepted.get(1).copied().unwrap_or(0),
        r.requests.seen_multi(),
        r.requests.accepted_multi(),
        r.requests.expected_multi(COMMAND_FRAME_LEN),
        r.framing_requests,
        r.framing_responses,
        r.responses.seen_multi(),
        r.responses.accepted_multi(),
        r.responses.expected_multi(RESPONSE_FRAME_LEN),
        r.corrupted_responses_accepted,
        r.faults,
        r.virtual_us as f64 / 1e6,
    );
    println!(
        "campaign uart {name} request weights (seen/accepted): {:?}",
        r.requests
            .seen
            .iter()
            .zip(&r.requests.accepted)
            .enumerate()
            .skip(1)
            .map(|(w, (s, a))| format!("w{w}:{s}/{a}"))
            .collect::<Vec<_>>()
    );
}

/// The invariants every setting must hold.
fn check(r: &Report) {
    assert_eq!(r.clean_lost, 0, "a clean exchange was lost: desync");
    assert_eq!(r.timeout_not_recovered, 0, "a timeout was not recovered");
    assert_eq!(r.requests.accepted.get(1).copied().unwrap_or(0), 0);
    assert_eq!(r.responses.accepted.get(1).copied().unwrap_or(0), 0);
    // Losses come only from exchanges that were hit.
    assert!(r.timeouts <= r.commands - r.clean);
    // The residual multi-bit acceptance is what XOR-8 predicts (per-pattern
    // agreement is asserted in `run`; this checks the rate model too).
    for (by, len) in [
        (&r.requests, COMMAND_FRAME_LEN),
        (&r.responses, RESPONSE_FRAME_LEN),
    ] {
        let exp = by.expected_multi(len);
        let got = by.accepted_multi() as f64;
        assert!(
            (got - exp).abs() <= 5.0 * exp.sqrt() + 3.0,
            "accepted {got} vs XOR-8 expectation {exp:.2}"
        );
    }
}

const SETTINGS: [(&str, &str); 6] = [
    ("ber-1e-5", "bit-error-rate=1e-5"),
    ("ber-1e-4", "bit-error-rate=1e-4"),
    ("ber-1e-3", "bit-error-rate=1e-3"),
    ("garbage-1e-3", "garbage-rate=1e-3"),
    ("drop-1e-3", "drop-rate=1e-3"),
    (
        "mixed-1e-4",
        "bit-error-rate=1e-4,drop-rate=1e-4,garbage-rate=1e-4",
    ),
];

fn campaign(n: u64) {
    for (i, (name, spec)) in SETTINGS.iter().enumerate() {
        let r = run(spec, n, 0xC0FFEE + i as u64);
        print(name, spec, &r);
        check(&r);
    }
}

#[test]
fn campaign_uart_corruption_short() {
    campaign(2_000);
}

#[test]
#[ignore = "long campaign: cargo test --release -- --ignored"]
fn campaign_uart_corruption_long() {
    campaign(100_000);
}

#[test]
fn xor8_model_is_right() {
    let rate = xor8_pass_rate(COMMAND_FRAME_LEN, 4);
    assert_eq!(rate[1], 0.0);
    // Two flips pass iff both are in the same column of the 23 checked
    // bytes: 8 * C(23, 2) of C(216, 2) patterns.
    assert!((rate[2] - 8.0 * 253.0 / 23_220.0).abs() < 1e-12);
    assert_eq!(rate[3], 0.0);
    // Every single-bit pattern fails, every same-column pair passes.
    let mut p = [0u8; 27];
    p[10] = 0x04;
    assert!(!xor8_passes(&p));
    p[20] = 0x04;
    assert!(xor8_passes(&p));
    p[0] = 0x01;
    assert!(!xor8_passes(&p));
}

#[test]
fn commands_are_distinct() {
    let mut seen = HashSet::new();
    for seq in 0..20_000 {
        let f = CommandFrame::from(command(seq)).to_bytes();
        assert!(seen.insert(f), "seq {seq}");
        assert!(Command::decode(
            CommandId::from(u16::from_le_bytes([f[4], f[5]])),
            &f[6..26].try_into().unwrap()
        )
        .is_ok());
    }
}
