//! The accumulator against its previous implementation, which rescanned a
//! rejected candidate's bytes (D3): the same events, the same rest of the
//! input, the same counters and the same partial frame after every call,
//! bit for bit, on streams made to be hard (back-to-back and partial
//! preambles, candidates overlapping real frames) and in chunks of any size,
//! with and without time (D4).

use proptest::prelude::*;
use roverhat_protocol::accumulator::{Accumulator, DropReason, Feed, Stats, INTER_BYTE_TIMEOUT_US};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{COMMAND_FRAME_LEN, PREAMBLE, RESPONSE_FRAME_LEN};

/// The accumulator as it was: a buffer of `N` bytes, every rejected
/// candidate rescanned for the next preamble and its bytes moved down.
struct Previous<const N: usize> {
    buf: [u8; N],
    len: usize,
    last_byte_us: Option<u64>,
    stats: Stats,
}

impl<const N: usize> Previous<N> {
    fn new() -> Self {
        Previous {
            buf: [0; N],
            len: 0,
            last_byte_us: None,
            stats: Stats::default(),
        }
    }

    fn poll_timeout(&mut self, now_us: u64) -> Option<DropReason> {
        let last = self.last_byte_us.filter(|_| self.len > 0);
        match last {
            Some(last) if now_us.saturating_sub(last) >= INTER_BYTE_TIMEOUT_US => {
                self.len = 0;
                self.stats.timeouts += 1;
                Some(DropReason::Timeout)
            }
            _ => None,
        }
    }

    fn feed_at<'a>(&mut self, now_us: u64, input: &'a [u8]) -> Feed<'a, [u8; N]> {
        if let Some(reason) = self.poll_timeout(now_us) {
            return Feed::Dropped {
                reason,
                rest: input,
            };
        }
        if !input.is_empty() {
            self.last_byte_us = Some(now_us);
        }
        self.feed(input)
    }

    fn feed<'a>(&mut self, input: &'a [u8]) -> Feed<'a, [u8; N]> {
        for (i, &b) in input.iter().enumerate() {
            self.stats.bytes += 1;
            if let Some(event) = self.push(b) {
                let rest = &input[i + 1..];
                return match event {
                    Ok(frame) => Feed::Frame { frame, rest },
                    Err(reason) => Feed::Dropped { reason, rest },
                };
            }
        }
        Feed::Consumed
    }

    fn push(&mut self, b: u8) -> Option<Result<[u8; N], DropReason>> {
        if self.len < PREAMBLE.len() {
            if PREAMBLE[self.len] == b {
                self.buf[self.len] = b;
                self.len += 1;
            } else {
                let restart = usize::from(b == PREAMBLE[0]);
                self.stats.skipped += (self.len + 1 - restart) as u64;
                self.len = 0;
                if restart == 1 {
                    self.buf[0] = b;
                    self.len = 1;
                }
            }
            return None;
        }
        self.buf[self.len] = b;
        self.len += 1;
        if self.len < N {
            return None;
        }
        if xor8(&self.buf[4..N - 1]) == self.buf[N - 1] {
            self.len = 0;
            self.stats.frames += 1;
            Some(Ok(self.buf))
        } else {
            self.stats.crc_errors += 1;
            let start = (1..N).find(|&i| {
                let tail = &self.buf[i..N];
                let n = tail.len().min(PREAMBLE.len());
                tail[..n] == PREAMBLE[..n]
            });
            match start {
                Some(i) => {
                    self.stats.skipped += i as u64;
                    self.buf.copy_within(i..N, 0);
                    self.len = N - i;
                }
                None => {
                    self.stats.skipped += N as u64;
                    self.len = 0;
                }
            }
            Some(Err(DropReason::BadCrc))
        }
    }
}

/// One call's result, with the rest as a length (both refer to one input).
fn event<const N: usize>(feed: Feed<'_, [u8; N]>) -> (Option<Result<[u8; N], DropReason>>, usize) {
    match feed {
        Feed::Consumed => (None, 0),
        Feed::Frame { frame, rest } => (Some(Ok(frame)), rest.len()),
        Feed::Dropped { reason, rest } => (Some(Err(reason)), rest.len()),
    }
}

/// Feeds both in the same chunks (at the same times, if any) and compares
/// after every call.
fn same_as_previous<const N: usize>(
    stream: &[u8],
    sizes: &[usize],
    gaps: Option<&[u64]>,
) -> Result<(), TestCaseError> {
    let mut new = Accumulator::<N>::new();
    let mut old = Previous::<N>::new();
    let (mut at, mut k, mut now) = (0, 0, 0u64);
    while at < stream.len() {
        let size = sizes[k % sizes.len()].min(stream.len() - at);
        if let Some(gaps) = gaps {
            now += gaps[k % gaps.len()];
        }
        let mut rest = &stream[at..at + size];
        at += size;
        k += 1;
        loop {
            let (a, a_rest) = match gaps {
                Some(_) => event(new.feed_at(now, rest)),
                None => event(new.feed(rest)),
            };
            let (b, b_rest) = match gaps {
                Some(_) => event(old.feed_at(now, rest)),
                None => event(old.feed(rest)),
            };
            prop_assert_eq!(a, b);
            prop_assert_eq!(a_rest, b_rest);
            prop_assert_eq!(new.stats(), old.stats);
            prop_assert_eq!(new.pending(), old.len);
            if a.is_none() {
                break;
            }
            rest = &rest[rest.len() - a_rest..];
        }
    }
    if gaps.is_some() {
        prop_assert_eq!(
            new.poll_timeout(now + INTER_BYTE_TIMEOUT_US),
            old.poll_timeout(now + INTER_BYTE_TIMEOUT_US)
        );
        prop_assert_eq!(new.stats(), old.stats);
    }
    Ok(())
}

/// A checksum-valid frame of `n` bytes.
fn valid_frame(n: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), n - 5).prop_map(|body| {
        let mut f = PREAMBLE.to_vec();
        f.extend_from_slice(&body);
        f.push(xor8(&body));
        f
    })
}

/// Streams dense in preambles: whole, partial, repeated, and frames.
fn hard_stream(n: usize) -> impl Strategy<Value = Vec<u8>> {
    let piece = prop_oneof![
        3 => (1usize..12).prop_map(|k| PREAMBLE.repeat(k)),
        3 => (1usize..=3).prop_map(|k| PREAMBLE[..k].to_vec()),
        2 => prop::collection::vec(prop::sample::select(PREAMBLE.to_vec()), 1..12),
        2 => prop::collection::vec(any::<u8>(), 1..10),
        2 => valid_frame(n),
        1 => valid_frame(n).prop_map(|mut f| {
            // A frame whose checksum is one bit off.
            let last = f.len() - 1;
            f[last] ^= 1;
            f
        }),
    ];
    prop::collection::vec(piece, 0..40).prop_map(|ps| ps.concat())
}

fn sizes() -> impl Strategy<Value = Vec<usize>> {
    prop::collection::vec(prop_oneof![1usize..=5, 1usize..=80, Just(1000)], 1..6)
}

fn gaps() -> impl Strategy<Value = Vec<u64>> {
    prop::collection::vec(
        prop_oneof![
            4 => Just(0u64),
            1 => Just(INTER_BYTE_TIMEOUT_US - 1),
            1 => Just(INTER_BYTE_TIMEOUT_US),
        ],
        1..6,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn command_accumulator_is_the_previous_one(s in hard_stream(COMMAND_FRAME_LEN), z in sizes()) {
        same_as_previous::<COMMAND_FRAME_LEN>(&s, &z, None)?;
    }

    #[test]
    fn response_accumulator_is_the_previous_one(s in hard_stream(RESPONSE_FRAME_LEN), z in sizes()) {
        same_as_previous::<RESPONSE_FRAME_LEN>(&s, &z, None)?;
    }

    #[test]
    fn any_bytes_as_the_previous_one(s in prop::collection::vec(any::<u8>(), 0..600), z in sizes()) {
        same_as_previous::<COMMAND_FRAME_LEN>(&s, &z, None)?;
        same_as_previous::<RESPONSE_FRAME_LEN>(&s, &z, None)?;
    }

    #[test]
    fn with_time_as_the_previous_one(s in hard_stream(COMMAND_FRAME_LEN), z in sizes(), g in gaps()) {
        same_as_previous::<COMMAND_FRAME_LEN>(&s, &z, Some(&g))?;
        same_as_previous::<RESPONSE_FRAME_LEN>(&s, &z, Some(&g))?;
    }
}

/// Every frame length the type allows, on back-to-back preambles with a
/// frame at the end, and small sizes byte by byte.
#[test]
fn other_lengths_as_the_previous_one() {
    fn run<const N: usize>() {
        let mut s = PREAMBLE.repeat(40);
        s.extend_from_slice(&[0xEF, 0xBE]);
        s.extend_from_slice(&PREAMBLE);
        s.extend(std::iter::repeat_n(0, N - 5));
        s.push(0);
        for sizes in [&[1usize][..], &[3, 7], &[1000]] {
            same_as_previous::<N>(&s, sizes, None).unwrap();
        }
    }
    run::<5>();
    run::<6>();
    run::<8>();
    run::<9>();
    run::<27>();
    run::<39>();
    run::<63>();
    run::<64>();
}
