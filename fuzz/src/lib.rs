//! Shared harnesses of the fuzz targets: the accumulator targets' (below),
//! the firmware core's ([`firmware`]) and the recording reader's
//! ([`recording`]).
//!
//! Input layout, chosen so that a seed is easy to write by hand:
//!
//! - byte 0: `c`, the number of control bytes is `c % 16`;
//! - the next `c % 16` bytes are control bytes, used in turn, one per chunk:
//!   the low 6 bits give the chunk size (`0..=62` means 1..=63 bytes, `63`
//!   means the rest of the stream), the top 2 bits the time since the
//!   previous chunk (0, 1 ms, 9.999 ms, or 2^62 us, far past the
//!   inter-byte timeout of D4);
//! - the rest is the byte stream.
//!
//! With no control bytes the stream is fed in one piece with `feed` (no
//! time); with control bytes it is fed with `feed_at`.
//!
//! Checked on every input:
//!
//! - every call makes progress: the rest is shorter than the input, except
//!   for one inter-byte timeout drop at the start of a chunk;
//! - every byte is counted (`stats.bytes`), and without timeouts every byte
//!   is in a frame, skipped, or still pending;
//! - every frame has the preamble and a valid checksum, parses, and
//!   re-encodes to the same bytes; the typed accumulator agrees;
//! - the frames are exactly those of the reference scan of D3 (at each
//!   position, a window that is a valid frame is taken whole, else move on
//!   by one byte), run separately on each stretch of stream between gaps of
//!   10 ms or more.

pub mod firmware;
pub mod recording;

use roverhat_protocol::accumulator::{
    Accumulator, CommandAccumulator, DropReason, Feed, ResponseAccumulator, INTER_BYTE_TIMEOUT_US,
};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{
    CommandFrame, ResponseFrame, COMMAND_FRAME_LEN, PREAMBLE, RESPONSE_FRAME_LEN,
};

/// One chunk of the stream: where it ends and when it arrives.
struct Chunk {
    end: usize,
    time_us: Option<u64>,
}

fn chunks(data: &[u8]) -> (Vec<Chunk>, &[u8]) {
    let Some((&c, rest)) = data.split_first() else {
        return (Vec::new(), &[]);
    };
    let n = usize::from(c % 16).min(rest.len());
    let (control, stream) = rest.split_at(n);
    let mut out = Vec::new();
    if control.is_empty() {
        if !stream.is_empty() {
            out.push(Chunk {
                end: stream.len(),
                time_us: None,
            });
        }
        return (out, stream);
    }
    let (mut at, mut now, mut k) = (0usize, 0u64, 0usize);
    while at < stream.len() {
        let b = control[k % control.len()];
        let size = match b & 0x3F {
            63 => stream.len() - at,
            s => usize::from(s) + 1,
        };
        if k > 0 {
            let gap = match b >> 6 {
                0 => 0,
                1 => 1_000,
                2 => INTER_BYTE_TIMEOUT_US - 1,
                _ => 1 << 62,
            };
            now = now.saturating_add(gap);
        }
        at = (at + size).min(stream.len());
        out.push(Chunk {
            end: at,
            time_us: Some(now),
        });
        k += 1;
    }
    (out, stream)
}

fn is_frame(w: &[u8]) -> bool {
    w.len() >= 5 && w[..4] == PREAMBLE && xor8(&w[4..w.len() - 1]) == w[w.len() - 1]
}

/// The reference scan of D3.
fn reference(stream: &[u8], n: usize, out: &mut Vec<Vec<u8>>) {
    let mut i = 0;
    while i + n <= stream.len() {
        if is_frame(&stream[i..i + n]) {
            out.push(stream[i..i + n].to_vec());
            i += n;
        } else {
            i += 1;
        }
    }
}

/// Re-encodes a raw frame through the typed frame of its length.
fn reencode(raw: &[u8]) -> Vec<u8> {
    match raw.len() {
        COMMAND_FRAME_LEN => CommandFrame::parse(raw)
            .expect("a frame from the accumulator parses")
            .to_bytes()
            .to_vec(),
        RESPONSE_FRAME_LEN => ResponseFrame::parse(raw)
            .expect("a frame from the accumulator parses")
            .to_bytes()
            .to_vec(),
        n => panic!("no frame type of length {n}"),
    }
}

/// The typed accumulator of length `N`, fed the same way.
enum Typed {
    Command(CommandAccumulator),
    Response(ResponseAccumulator),
}

impl Typed {
    fn new(n: usize) -> Typed {
        if n == COMMAND_FRAME_LEN {
            Typed::Command(CommandAccumulator::new())
        } else {
            Typed::Response(ResponseAccumulator::new())
        }
    }

    /// Feeds one slice; returns the frame's bytes, or whether anything was
    /// dropped, and the rest.
    fn feed<'a>(&mut self, now: Option<u64>, input: &'a [u8]) -> (Option<Vec<u8>>, bool, &'a [u8]) {
        fn split<F>(
            f: Feed<'_, F>,
            bytes: impl Fn(F) -> Vec<u8>,
        ) -> (Option<Vec<u8>>, bool, &[u8]) {
            match f {
                Feed::Consumed => (None, false, &[]),
                Feed::Frame { frame, rest } => (Some(bytes(frame)), false, rest),
                Feed::Dropped { rest, .. } => (None, true, rest),
            }
        }
        match self {
            Typed::Command(a) => {
                let f = match now {
                    Some(t) => a.feed_at(t, input),
                    None => a.feed(input),
                };
                split(f, |fr| fr.to_bytes().to_vec())
            }
            Typed::Response(a) => {
                let f = match now {
                    Some(t) => a.feed_at(t, input),
                    None => a.feed(input),
                };
                split(f, |fr| fr.to_bytes().to_vec())
            }
        }
    }
}

/// Runs one fuzz input through an accumulator of `N`-byte frames and
/// checks the invariants listed in the crate docs.
pub fn accumulate<const N: usize>(data: &[u8]) {
    let (chunks, stream) = chunks(data);
    let mut acc = Accumulator::<N>::new();
    let mut typed = Typed::new(N);
    let mut frames: Vec<Vec<u8>> = Vec::new();
    let mut typed_frames: Vec<Vec<u8>> = Vec::new();
    let (mut crc_drops, mut timeout_drops) = (0u64, 0u64);
    let mut expected = Vec::new();
    let mut stretch_start = 0usize;
    let mut start = 0usize;
    let mut last_time: Option<u64> = None;

    for chunk in &chunks {
        if let (Some(prev), Some(now)) = (last_time, chunk.time_us) {
            if now - prev >= INTER_BYTE_TIMEOUT_US {
                reference(&stream[stretch_start..start], N, &mut expected);
                stretch_start = start;
            }
        }
        last_time = chunk.time_us;

        let input = &stream[start..chunk.end];
        let mut rest = input;
        let mut first = true;
        loop {
            let before = rest.len();
            let fed = match chunk.time_us {
                Some(t) => acc.feed_at(t, rest),
                None => acc.feed(rest),
            };
            match fed {
                Feed::Consumed => break,
                Feed::Frame { frame, rest: r } => {
                    assert!(r.len() < before);
                    assert!(is_frame(&frame));
                    assert_eq!(reencode(&frame), frame.to_vec());
                    frames.push(frame.to_vec());
                    rest = r;
                }
                Feed::Dropped { reason, rest: r } => {
                    match reason {
                        DropReason::BadCrc => {
                            assert!(r.len() < before);
                            crc_drops += 1;
                        }
                        DropReason::Timeout => {
                            assert!(first, "a timeout drop only starts a chunk");
                            assert_eq!(r.len(), before);
                            timeout_drops += 1;
                        }
                    }
                    rest = r;
                }
            }
            first = false;
        }

        let mut rest = input;
        loop {
            let (frame, dropped, r) = typed.feed(chunk.time_us, rest);
            if let Some(f) = frame {
                typed_frames.push(f);
            } else if !dropped {
                break;
            }
            rest = r;
        }

        start = chunk.end;
        let s = acc.stats();
        assert_eq!(s.bytes, start as u64);
        assert!(acc.pending() < N);
    }
    reference(&stream[stretch_start..], N, &mut expected);

    let s = acc.stats();
    assert_eq!(s.bytes, stream.len() as u64);
    assert_eq!(s.frames, frames.len() as u64);
    assert_eq!(s.crc_errors, crc_drops);
    assert_eq!(s.timeouts, timeout_drops);
    if s.timeouts == 0 {
        assert_eq!(
            s.bytes,
            s.frames * N as u64 + s.skipped + acc.pending() as u64
        );
    }
    assert_eq!(frames, expected, "frames differ from the reference scan");
    assert_eq!(typed_frames, frames, "typed and raw accumulators differ");
}
