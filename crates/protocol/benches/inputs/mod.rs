//! The accumulator benchmarks' inputs, seeded so that every run feeds the
//! same bytes: shared by the divan benchmark (`benches/accumulators.rs`),
//! the interleaved rounds (`examples/accumulator_rounds.rs`) and the
//! instruction counts (`examples/callgrind_accumulator.rs`).
//!
//! - `noise`: random bytes, the cost of hunting for a preamble;
//! - `valid`: well-formed frames back to back, the cost of the happy path;
//! - `preambles`: `EF BE AD DE` repeated, the worst case of D3's
//!   resynchronisation (every 4 bytes complete a false candidate, which is
//!   checked and dropped, the next one starting inside it);
//! - `near_valid`: a preamble and a body with a wrong checksum, each
//!   overlapped by a real frame that starts inside the false candidate, so
//!   every real frame is found only by the resynchronisation.

// Each user takes the inputs it needs.
#![allow(dead_code)]

use std::hint::black_box;

use roverhat_protocol::accumulator::{CommandAccumulator, Feed, ResponseAccumulator};
use roverhat_protocol::command::{Command, Throttle, TimedThrottle, Timeout};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock, PREAMBLE};
use roverhat_protocol::{CommandId, ResponseCode};

/// A splitmix64 generator: the inputs are the same on every run.
pub struct Rng(u64);

impl Rng {
    /// The generator every input starts from.
    pub fn seeded() -> Rng {
        Rng(0x5EED_0FBE_ADDE)
    }

    /// The next 64 bits.
    pub fn next(&mut self) -> u64 {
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

/// An accumulator type and how to make a valid frame for it.
pub trait Kind {
    /// Its frame's length.
    const LEN: usize;
    /// Its name.
    const NAME: &'static str;
    /// A valid frame whose contents vary with `rng`.
    fn frame(rng: &mut Rng) -> Vec<u8>;
    /// Feeds all of `input` to a fresh accumulator; returns the frames
    /// found and the candidates dropped.
    fn run(input: &[u8]) -> (u64, u64);
}

fn throttle(rng: &mut Rng) -> Throttle {
    Throttle::saturating(rng.below(201) as i64 - 100)
}

/// Drains one accumulator over `input`, counting frames and drops.
macro_rules! drain {
    ($acc:expr, $input:expr) => {{
        let mut acc = $acc;
        let mut rest: &[u8] = $input;
        let (mut frames, mut drops) = (0u64, 0u64);
        loop {
            rest = match acc.feed(rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest } => {
                    black_box(&frame);
                    frames += 1;
                    rest
                }
                Feed::Dropped { rest, .. } => {
                    drops += 1;
                    rest
                }
            };
        }
        (frames, drops)
    }};
}

impl Kind for CommandAccumulator {
    const LEN: usize = 27;
    const NAME: &'static str = "CommandAccumulator";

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

    fn run(input: &[u8]) -> (u64, u64) {
        drain!(CommandAccumulator::new(), input)
    }
}

impl Kind for ResponseAccumulator {
    const LEN: usize = 39;
    const NAME: &'static str = "ResponseAccumulator";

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

    fn run(input: &[u8]) -> (u64, u64) {
        drain!(ResponseAccumulator::new(), input)
    }
}

/// `len` random bytes.
pub fn noise(len: usize) -> Vec<u8> {
    let mut rng = Rng::seeded();
    (0..len).map(|_| rng.byte()).collect()
}

/// Valid frames back to back, cut at `len` bytes.
pub fn valid<K: Kind>(len: usize) -> Vec<u8> {
    let mut rng = Rng::seeded();
    let mut out = Vec::with_capacity(len + K::LEN);
    while out.len() < len {
        out.extend(K::frame(&mut rng));
    }
    out.truncate(len);
    out
}

/// The preamble repeated, `len` bytes.
pub fn preambles(len: usize) -> Vec<u8> {
    PREAMBLE.iter().copied().cycle().take(len).collect()
}

/// False candidates, each a preamble and `k` body bytes (0 <= k <= N - 5),
/// with a real frame right after it, inside the candidate's `N` bytes; cut
/// at `len` bytes. The body bytes never start a preamble, and one is
/// adjusted so that the candidate's checksum is wrong.
pub fn near_valid<K: Kind>(len: usize) -> Vec<u8> {
    let mut rng = Rng::seeded();
    let mut out = Vec::with_capacity(len + 2 * K::LEN);
    while out.len() < len {
        let k = rng.below(K::LEN as u64 - 4) as usize;
        let real = K::frame(&mut rng);
        let mut candidate = PREAMBLE.to_vec();
        candidate.extend((0..k).map(|_| rng.byte() & 0x7F));
        candidate.extend_from_slice(&real);
        let body = candidate.get(4..K::LEN - 1).unwrap_or_default();
        if candidate.get(K::LEN - 1) == Some(&xor8(body)) {
            // A checksum that happens to be right: spoil it with a body
            // byte; with no body, draw again (the real frame stays intact).
            match candidate.get_mut(4).filter(|_| k > 0) {
                Some(b) => *b ^= 0x01,
                None => continue,
            }
        }
        out.extend(candidate);
    }
    out.truncate(len);
    out
}

/// The inputs by name, as the reports call them.
pub const KINDS: [&str; 4] = ["noise", "valid", "preambles", "near_valid"];

/// The input `kind` (one of [`KINDS`]) of `len` bytes for `K`.
pub fn input<K: Kind>(kind: &str, len: usize) -> Option<Vec<u8>> {
    Some(match kind {
        "noise" => noise(len),
        "valid" => valid::<K>(len),
        "preambles" => preambles(len),
        "near_valid" => near_valid::<K>(len),
        _ => return None,
    })
}
