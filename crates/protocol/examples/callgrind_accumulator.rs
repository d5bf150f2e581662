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

use roverhat_protocol::accumulator::{CommandAccumulator, ResponseAccumulator};

#[path = "../benches/inputs/mod.rs"]
mod inputs;

use inputs::Kind;

const LEN: usize = 1024;

/// The input `kind` of 1 KiB, made as the divan benchmark makes it.
fn input(kind: &str, response: bool) -> Option<Vec<u8>> {
    if response {
        inputs::input::<ResponseAccumulator>(kind, LEN)
    } else {
        inputs::input::<CommandAccumulator>(kind, LEN)
    }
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
    // A fresh accumulator drains the input each time (`Kind::run`).
    let run = if response {
        <ResponseAccumulator as Kind>::run
    } else {
        <CommandAccumulator as Kind>::run
    };
    let mut events = 0;
    for _ in 0..n {
        let (frames, drops) = run(black_box(&bytes[..]));
        events += frames + drops;
    }
    println!("{events} events");
    ExitCode::SUCCESS
}
