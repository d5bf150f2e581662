//! The accumulators' time per input in interleaved rounds: every round
//! feeds each input twice and times the second (both accumulators, every
//! kind, 64 KiB and 1 MiB),
//! in an order that shifts by one each round, so that inputs compared with
//! each other are timed milliseconds apart. On a shared machine whose speed
//! changes for seconds at a time, a ratio of two inputs is then taken from
//! timings of the same state, round by round, rather than from two
//! benchmarks run seconds apart.
//!
//! ```text
//! cargo run --release -p roverhat-protocol --example accumulator_rounds -- 101
//! ```
//!
//! The argument is the number of rounds (default 101). Prints one JSON
//! object: `rounds` and `series`, each with `accumulator`, `input` (see
//! `benches/inputs/mod.rs`), `bytes`, `frames` and `drops` (the events one
//! feeding yields, checked before timing) and `ns` (one time per round).
//! `cargo xtask bench` runs it and takes medians over the rounds.

use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

use roverhat_protocol::accumulator::{CommandAccumulator, ResponseAccumulator};
use roverhat_protocol::frame::PREAMBLE;

#[path = "../benches/inputs/mod.rs"]
mod inputs;

use inputs::{Kind, KINDS};

/// The two input sizes: 64 KiB and 1 MiB.
const SIZES: [usize; 2] = [64 * 1024, 1024 * 1024];

/// One input of one accumulator.
struct Series {
    accumulator: &'static str,
    input: &'static str,
    bytes: Vec<u8>,
    run: fn(&[u8]) -> (u64, u64),
    events: (u64, u64),
    ns: Vec<u64>,
}

/// Whether `events` (frames, drops) are what `kind` must yield: no frame
/// from noise or preambles, every whole frame from valid frames, and every
/// real frame but perhaps the one cut by the end from near-valid input.
fn meant<K: Kind>(kind: &str, bytes: &[u8], (frames, drops): (u64, u64)) -> bool {
    match kind {
        "noise" => frames == 0,
        "preambles" => frames == 0 && drops > 0,
        "valid" => frames == (bytes.len() / K::LEN) as u64 && drops == 0,
        "near_valid" => {
            let pairs = bytes.windows(4).filter(|w| *w == PREAMBLE).count() as u64 / 2;
            frames + 1 >= pairs && frames <= pairs && drops + 1 >= pairs
        }
        _ => false,
    }
}

fn series<K: Kind>(out: &mut Vec<Series>) -> Result<(), String> {
    for input in KINDS {
        for len in SIZES {
            let bytes = inputs::input::<K>(input, len).ok_or(input)?;
            let events = K::run(&bytes);
            if !meant::<K>(input, &bytes, events) {
                return Err(format!(
                    "{} {input} {len}: {} frames and {} drops",
                    K::NAME,
                    events.0,
                    events.1
                ));
            }
            out.push(Series {
                accumulator: K::NAME,
                input,
                bytes,
                run: K::run,
                events,
                ns: Vec::new(),
            });
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let rounds = match std::env::args().nth(1).map(|a| a.parse::<usize>()) {
        None => 101,
        Some(Ok(n)) if n > 0 => n,
        Some(_) => {
            eprintln!("usage: accumulator_rounds [ROUNDS]  (a whole number above 0)");
            return ExitCode::from(2);
        }
    };
    let mut all = Vec::new();
    let built = series::<CommandAccumulator>(&mut all)
        .and_then(|()| series::<ResponseAccumulator>(&mut all));
    if let Err(e) = built {
        eprintln!("accumulator_rounds: an input does not mean what it says: {e}");
        return ExitCode::FAILURE;
    }
    let n = all.len();
    for round in 0..rounds {
        for i in 0..n {
            if let Some(s) = all.get_mut((round + i) % n) {
                // Once untimed, so that the timed pass finds the input in
                // the caches as a benchmark repeating it would.
                black_box((s.run)(black_box(&s.bytes)));
                let start = Instant::now();
                black_box((s.run)(black_box(&s.bytes)));
                let ns = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
                s.ns.push(ns);
            }
        }
    }
    let series: Vec<String> = all
        .iter()
        .map(|s| {
            let ns: Vec<String> = s.ns.iter().map(u64::to_string).collect();
            format!(
                "{{\"accumulator\":\"{}\",\"input\":\"{}\",\"bytes\":{},\"frames\":{},\"drops\":{},\"ns\":[{}]}}",
                s.accumulator,
                s.input,
                s.bytes.len(),
                s.events.0,
                s.events.1,
                ns.join(",")
            )
        })
        .collect();
    println!("{{\"rounds\":{rounds},\"series\":[{}]}}", series.join(","));
    ExitCode::SUCCESS
}
