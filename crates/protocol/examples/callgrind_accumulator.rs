//! Feeds 1 KiB of one kind of input through a fresh accumulator N times,
//! for counting instructions under callgrind (time per byte without the
//! machine's load).
//!
//! `cargo xtask bench` runs it under `valgrind --tool=callgrind` with N = 0
//! and N = 1000 and divides the difference of the totals by 1000, the
//! instructions per KiB:
//!
//! ```text
//! cargo build --release -p roverhat-protocol --example callgrind_accumulator
//! valgrind --tool=callgrind target/release/examples/callgrind_accumulator 1000 preambles_command
//! ```
//!
//! Arguments: `N KIND_ACCUMULATOR`, the kind `noise` (seeded random bytes),
//! `preambles` (`EF BE AD DE` repeated: a false candidate every 4 bytes,
//! D3), `near_valid` (a false candidate overlapped by a real frame that
//! starts inside it, as in the divan benchmark) or `valid` (valid frames
//! back to back), the accumulator `command` or `response`:
//! `noise_command`, `near_valid_response`, ...

use std::hint::black_box;
use std::process::ExitCode;

use roverhat_protocol::accumulator::{CommandAccumulator, Feed, ResponseAccumulator};
use roverhat_protocol::command::{Command, Throttle};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock, PREAMBLE};
use roverhat_protocol::{CommandId, ResponseCode};

const LEN: usize = 1024;

/// The divan benchmark's splitmix64 generator and seed.
struct Rng(u64);

impl Rng {
    fn new() -> Self {
        Rng(0x5EED_0FBE_ADDE)
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// The same stream as the divan benchmark's noise.
fn noise() -> Vec<u8> {
    let mut rng = Rng::new();
    (0..LEN).map(|_| rng.next() as u8).collect()
}

/// A false candidate (the preamble and `k` body bytes below `0x80`, so
/// none starts a preamble, `k` short of a frame's body) followed by
/// `frame`, which thus starts inside it; a candidate whose checksum
/// happens to be right is spoiled, as in the divan benchmark.
fn near_valid(frame: &[u8]) -> Vec<u8> {
    let n = frame.len();
    let mut rng = Rng::new();
    let mut out = Vec::with_capacity(LEN + 2 * n);
    while out.len() < LEN {
        let k = (rng.next() % (n as u64 - 4)) as usize;
        let mut candidate = PREAMBLE.to_vec();
        candidate.extend((0..k).map(|_| rng.next() as u8 & 0x7F));
        candidate.extend_from_slice(frame);
        let body = candidate.get(4..n - 1).unwrap_or_default();
        if candidate.get(n - 1) == Some(&xor8(body)) {
            if k == 0 {
                continue;
            }
            if let Some(b) = candidate.get_mut(4) {
                *b ^= 0x01;
            }
        }
        out.extend(candidate);
    }
    out.truncate(LEN);
    out
}

fn input(kind: &str, response: bool) -> Option<Vec<u8>> {
    let frame = if response {
        ResponseFrame::new(
            CommandId::Nop,
            ResponseCode::Success,
            SensorBlock::default(),
        )
        .to_bytes()
        .to_vec()
    } else {
        CommandFrame::from(Command::SetMotor1(Throttle::saturating(42)))
            .to_bytes()
            .to_vec()
    };
    let v: Vec<u8> = match kind {
        "noise" => noise(),
        "preambles" => PREAMBLE.iter().copied().cycle().take(LEN).collect(),
        "near_valid" => near_valid(&frame),
        "valid" => frame.iter().copied().cycle().take(LEN).collect(),
        _ => return None,
    };
    Some(v)
}

macro_rules! drain {
    ($acc:expr, $input:expr) => {{
        let mut acc = $acc;
        let mut rest: &[u8] = $input;
        let mut events = 0u64;
        loop {
            rest = match acc.feed(rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest } => {
                    black_box(&frame);
                    events += 1;
                    rest
                }
                Feed::Dropped { rest, .. } => {
                    events += 1;
                    rest
                }
            };
        }
        events
    }};
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n = args.first().and_then(|a| a.parse::<u64>().ok());
    let which = args.get(1).map_or("noise_command", String::as_str);
    let (kind, response) = match which.rsplit_once('_') {
        Some((kind, "command")) => (kind, Some(false)),
        Some((kind, "response")) => (kind, Some(true)),
        _ => (which, None),
    };
    let usage = "usage: callgrind_accumulator N (noise | preambles | near_valid | valid)_(command | response)";
    let (Some(n), Some(response)) = (n, response) else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    let Some(bytes) = input(kind, response) else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    let mut events = 0;
    for _ in 0..n {
        events += if response {
            drain!(ResponseAccumulator::new(), black_box(&bytes[..]))
        } else {
            drain!(CommandAccumulator::new(), black_box(&bytes[..]))
        };
    }
    println!("{events} events");
    ExitCode::SUCCESS
}
