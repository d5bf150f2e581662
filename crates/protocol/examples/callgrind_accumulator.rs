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

#[path = "../benches/inputs/mod.rs"]
mod inputs;

const LEN: usize = 1024;

/// The input `kind` of 1 KiB, made as the divan benchmark makes it.
fn input(kind: &str, response: bool) -> Option<Vec<u8>> {
    if response {
        inputs::input::<ResponseAccumulator>(kind, LEN)
    } else {
        inputs::input::<CommandAccumulator>(kind, LEN)
    }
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
