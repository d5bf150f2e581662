//! Throughput of the frame accumulators on four kinds of input (see
//! `inputs/mod.rs`: noise, valid frames, back-to-back preambles and
//! near-valid candidates overlapped by real frames).
//!
//! Each kind runs at 64 KiB and 1 MiB: equal MB/s at both sizes means the
//! time per byte is constant. `cargo xtask bench` runs this and writes the
//! figures to `BENCHMARKS.md`; on its own:
//!
//! ```text
//! cargo bench -p roverhat-protocol --bench accumulators
//! ```
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use divan::counter::BytesCount;
use divan::Bencher;
use roverhat_protocol::accumulator::{CommandAccumulator, ResponseAccumulator};
use roverhat_protocol::frame::PREAMBLE;

mod inputs;

use inputs::{near_valid, noise, preambles, valid, Kind};

fn main() {
    divan::main();
}

/// Input sizes: 64 KiB and 1 MiB.
const SIZES: [usize; 2] = [64 * 1024, 1024 * 1024];

/// The frames a full-length input must yield, checked once before timing so
/// that a benchmark never measures an input that does not mean what it says.
fn check<K: Kind>(what: &str, input: &[u8], expect: impl Fn(u64) -> bool) {
    let (frames, _) = K::run(input);
    assert!(expect(frames), "{what}: {frames} frames");
}

fn bench<K: Kind>(bencher: Bencher, input: Vec<u8>) {
    bencher
        .counter(BytesCount::new(input.len()))
        .bench_local(|| K::run(black_box(&input)));
}

#[divan::bench(types = [CommandAccumulator, ResponseAccumulator], args = SIZES)]
fn noise_input<K: Kind>(bencher: Bencher, len: usize) {
    let input = noise(len);
    check::<K>("noise", &input, |f| f == 0);
    bench::<K>(bencher, input);
}

#[divan::bench(types = [CommandAccumulator, ResponseAccumulator], args = SIZES)]
fn valid_frames<K: Kind>(bencher: Bencher, len: usize) {
    let input = valid::<K>(len);
    check::<K>("valid", &input, |f| f == (len / K::LEN) as u64);
    bench::<K>(bencher, input);
}

#[divan::bench(types = [CommandAccumulator, ResponseAccumulator], args = SIZES)]
fn preambles_back_to_back<K: Kind>(bencher: Bencher, len: usize) {
    let input = preambles(len);
    check::<K>("preambles", &input, |f| f == 0);
    bench::<K>(bencher, input);
}

#[divan::bench(types = [CommandAccumulator, ResponseAccumulator], args = SIZES)]
fn near_valid_overlapped<K: Kind>(bencher: Bencher, len: usize) {
    let input = near_valid::<K>(len);
    // Every whole real frame is found; the one cut by the end is not.
    let pairs = input.windows(4).filter(|w| *w == PREAMBLE).count() as u64 / 2;
    check::<K>("near_valid", &input, |f| f + 1 >= pairs && f <= pairs);
    bench::<K>(bencher, input);
}
