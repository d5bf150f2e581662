//! Feeds 64 KiB of one kind of input through an accumulator N times, for
//! counting instructions under callgrind (time per byte without the
//! machine's load).
//!
//! `cargo xtask bench` runs it under `valgrind --tool=callgrind` with N = 0
//! and N = 10 and divides the difference of the totals by 10 x 65536, the
//! instructions per byte:
//!
//! ```text
//! cargo build --release -p roverhat-protocol --example callgrind_accumulator
//! valgrind --tool=callgrind target/release/examples/callgrind_accumulator 10 preambles command
//! ```
//!
//! Arguments: `N (noise | preambles | valid) (command | response)`: seeded
//! random bytes; `EF BE AD DE` repeated (a false candidate every 4 bytes,
//! D3); valid frames back to back.

use std::hint::black_box;
use std::process::ExitCode;

use roverhat_protocol::accumulator::{CommandAccumulator, Feed, ResponseAccumulator};
use roverhat_protocol::command::{Command, Throttle};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock, PREAMBLE};
use roverhat_protocol::{CommandId, ResponseCode};

const LEN: usize = 64 * 1024;

/// The same splitmix64 stream as the divan benchmark's noise.
fn noise() -> Vec<u8> {
    let mut s: u64 = 0x5EED_0FBE_ADDE;
    (0..LEN)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (z ^ (z >> 31)) as u8
        })
        .collect()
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
    let kind = args.get(1).map_or("noise", String::as_str);
    let response = match args.get(2).map_or("command", String::as_str) {
        "command" => Some(false),
        "response" => Some(true),
        _ => None,
    };
    let (Some(n), Some(response)) = (n, response) else {
        eprintln!(
            "usage: callgrind_accumulator N (noise | preambles | valid) (command | response)"
        );
        return ExitCode::from(2);
    };
    let Some(bytes) = input(kind, response) else {
        eprintln!("unknown input {kind:?}: noise, preambles or valid");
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
