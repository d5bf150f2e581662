//! Throughput of the frame accumulators on four kinds of input.
//!
//! - `noise`: seeded random bytes, the cost of hunting for a preamble;
//! - `valid`: well-formed frames back to back, the cost of the happy path;
//! - `preambles`: `EF BE AD DE` repeated, the worst case of D3's
//!   resynchronisation (every 4 bytes complete a false candidate, which is
//!   checked and dropped, the next one starting inside it);
//! - `near_valid`: a preamble and a body with a wrong checksum, each
//!   overlapped by a real frame that starts inside the false candidate, so
//!   every real frame is found only by the resynchronisation.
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
use roverhat_protocol::accumulator::{CommandAccumulator, Feed, ResponseAccumulator};
use roverhat_protocol::command::{Command, Throttle, TimedThrottle, Timeout};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock, PREAMBLE};
use roverhat_protocol::{CommandId, ResponseCode};

fn main() {
    divan::main();
}

/// Input sizes: 64 KiB and 1 MiB.
const SIZES: [usize; 2] = [64 * 1024, 1024 * 1024];

/// A splitmix64 generator: the inputs are the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn byte(&mut self) -> u8 {
        self.next() as u8
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

const SEED: u64 = 0x5EED_0FBE_ADDE;

/// An accumulator type and how to make a valid frame for it.
trait Kind {
    const LEN: usize;
    /// A valid frame whose contents vary with `rng`.
    fn frame(rng: &mut Rng) -> Vec<u8>;
    /// Feeds all of `input` to a fresh accumulator; returns the frames found.
    fn run(input: &[u8]) -> u64;
}

fn throttle(rng: &mut Rng) -> Throttle {
    Throttle::saturating(rng.below(201) as i64 - 100)
}

/// Drains one accumulator over `input`, counting frames.
macro_rules! drain {
    ($acc:expr, $input:expr) => {{
        let mut acc = $acc;
        let mut rest: &[u8] = $input;
        let mut frames = 0u64;
        loop {
            rest = match acc.feed(rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest } => {
                    black_box(&frame);
                    frames += 1;
                    rest
                }
                Feed::Dropped { rest, .. } => rest,
            };
        }
        frames
    }};
}

impl Kind for CommandAccumulator {
    const LEN: usize = 27;

    fn frame(rng: &mut Rng) -> Vec<u8> {
        let cmd = match rng.below(3) {
            0 => Command::SetMotor1(throttle(rng)),
            1 => Command::SetAll([throttle(rng), throttle(rng), throttle(rng), throttle(rng)]),
            _ => Command::SetAllFinite(
                [TimedThrottle::new(
                    throttle(rng),
                    Timeout::millis(rng.below(5000)).unwrap_or(Timeout::Unchanged),
                ); 4],
            ),
        };
        CommandFrame::from(cmd).to_bytes().to_vec()
    }

    fn run(input: &[u8]) -> u64 {
        drain!(CommandAccumulator::new(), input)
    }
}

impl Kind for ResponseAccumulator {
    const LEN: usize = 39;

    fn frame(rng: &mut Rng) -> Vec<u8> {
        let mut v = || rng.next() as i16;
        let sensors = SensorBlock {
            accel: [v(), v(), v()],
            gyro: [v(), v(), v()],
            tof_mm: v() as u16,
            currents: [0.1, -0.2, 0.3, -0.4],
        };
        ResponseFrame::new(CommandId::SetAll, ResponseCode::Success, sensors)
            .to_bytes()
            .to_vec()
    }

    fn run(input: &[u8]) -> u64 {
        drain!(ResponseAccumulator::new(), input)
    }
}

fn noise(len: usize) -> Vec<u8> {
    let mut rng = Rng(SEED);
    (0..len).map(|_| rng.byte()).collect()
}

fn valid<K: Kind>(len: usize) -> Vec<u8> {
    let mut rng = Rng(SEED);
    let mut out = Vec::with_capacity(len + K::LEN);
    while out.len() < len {
        out.extend(K::frame(&mut rng));
    }
    out.truncate(len);
    out
}

fn preambles(len: usize) -> Vec<u8> {
    PREAMBLE.iter().copied().cycle().take(len).collect()
}

/// A false candidate (preamble and `k` body bytes, 0 <= k <= N - 5) and a
/// real frame that begins right after it, inside the candidate's `N` bytes.
/// The body bytes never start a preamble, and one is adjusted so that the
/// candidate's checksum is wrong.
fn near_valid<K: Kind>(len: usize) -> Vec<u8> {
    let mut rng = Rng(SEED);
    let mut out = Vec::with_capacity(len + 2 * K::LEN);
    while out.len() < len {
        let k = rng.below(K::LEN as u64 - 4) as usize;
        let real = K::frame(&mut rng);
        let mut candidate = PREAMBLE.to_vec();
        candidate.extend((0..k).map(|_| rng.byte() & 0x7F));
        candidate.extend_from_slice(&real);
        if xor8(&candidate[4..K::LEN - 1]) == candidate[K::LEN - 1] {
            // A checksum that happens to be right: spoil it with a body
            // byte; with no body, draw again (the real frame stays intact).
            if k > 0 {
                candidate[4] ^= 0x01;
            } else {
                continue;
            }
        }
        out.extend(candidate);
    }
    out.truncate(len);
    out
}

/// The frames a full-length input must yield, checked once before timing so
/// that a benchmark never measures an input that does not mean what it says.
fn check<K: Kind>(what: &str, input: &[u8], expect: impl Fn(u64) -> bool) {
    let frames = K::run(input);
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
