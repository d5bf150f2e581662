//! Streaming reassembly of frames from a byte stream.
//!
//! A UART delivers bytes, not frames: they arrive in arbitrary pieces, may
//! start mid-frame, and may be corrupted. An [`Accumulator`] is fed slices of
//! bytes and hands back one event at a time together with the rest of the
//! slice, in the manner of postcard's `CobsAccumulator`:
//!
//! - [`Feed::Frame`]: a complete frame with preamble and valid checksum;
//! - [`Feed::Dropped`]: a candidate frame was thrown away, with the reason
//!   ([`DropReason::BadCrc`] per D3, [`DropReason::Timeout`] per D4);
//! - [`Feed::Consumed`]: the whole slice was taken, nothing complete yet.
//!
//! Bytes outside any candidate frame are skipped silently (counted in
//! [`Stats::skipped`]).
//!
//! # Resynchronisation (D3)
//!
//! When a candidate fails its checksum, the search for a preamble restarts
//! at the byte after the candidate's first preamble byte, inside the bytes
//! already buffered. So a real frame that begins inside a false candidate
//! (garbage that happened to contain `EF BE AD DE`) is still found. The
//! preamble cannot overlap itself, so every byte is examined by at most
//! `N / 4 + 1` candidates: time is linear in the input, whatever it is.
//!
//! # Inter-byte timeout (D4)
//!
//! The accumulator does not read a clock. The caller passes the time with
//! each slice ([`Accumulator::feed_at`]) or asks it to expire a stale
//! partial frame ([`Accumulator::poll_timeout`]); a partial frame whose last
//! byte is [`INTER_BYTE_TIMEOUT_US`] old is discarded. [`Accumulator::feed`]
//! ignores time altogether.
//!
//! ```
//! use roverhat_protocol::accumulator::{CommandAccumulator, Feed};
//! use roverhat_protocol::command::Command;
//! use roverhat_protocol::frame::CommandFrame;
//!
//! let frame = CommandFrame::from(Command::KillAll).to_bytes();
//! let mut stream = vec![0x00, 0xEF, 0x42]; // noise
//! stream.extend_from_slice(&frame);
//!
//! let mut acc = CommandAccumulator::new();
//! let mut rest = &stream[..];
//! let mut frames = Vec::new();
//! while !rest.is_empty() {
//!     rest = match acc.feed(rest) {
//!         Feed::Frame { frame, rest } => { frames.push(frame); rest }
//!         Feed::Dropped { rest, .. } => rest,
//!         Feed::Consumed => &[],
//!     };
//! }
//! assert_eq!(frames, [CommandFrame::from(Command::KillAll)]);
//! assert_eq!(acc.stats().skipped, 3);
//! ```

use crate::frame::{
    is_valid, CommandFrame, ResponseFrame, COMMAND_FRAME_LEN, PREAMBLE, RESPONSE_FRAME_LEN,
};

/// The inter-byte timeout of D4, in microseconds (10 ms).
pub const INTER_BYTE_TIMEOUT_US: u64 = 10_000;

/// Why a candidate frame was thrown away.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// A whole frame's worth of bytes arrived but the checksum did not match.
    BadCrc,
    /// A partial frame saw no new byte for [`INTER_BYTE_TIMEOUT_US`].
    Timeout,
}

impl core::fmt::Display for DropReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            DropReason::BadCrc => "bad CRC",
            DropReason::Timeout => "inter-byte timeout",
        })
    }
}

/// What one call to `feed` produced.
#[derive(Debug, Clone, PartialEq)]
pub enum Feed<'a, F> {
    /// The input was used up without completing a frame.
    Consumed,
    /// A frame with valid checksum, and the input not yet looked at.
    Frame {
        /// The frame.
        frame: F,
        /// The remaining input; feed it next.
        rest: &'a [u8],
    },
    /// A candidate frame was discarded, and the input not yet looked at.
    Dropped {
        /// Why.
        reason: DropReason,
        /// The remaining input; feed it next.
        rest: &'a [u8],
    },
}

impl<'a, F> Feed<'a, F> {
    fn map<G>(self, f: impl FnOnce(F) -> G) -> Feed<'a, G> {
        match self {
            Feed::Consumed => Feed::Consumed,
            Feed::Frame { frame, rest } => Feed::Frame {
                frame: f(frame),
                rest,
            },
            Feed::Dropped { reason, rest } => Feed::Dropped { reason, rest },
        }
    }
}

/// Counters kept by an accumulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// Bytes fed.
    pub bytes: u64,
    /// Valid frames produced.
    pub frames: u64,
    /// Candidates dropped for a bad checksum.
    pub crc_errors: u64,
    /// Partial frames dropped by the inter-byte timeout.
    pub timeouts: u64,
    /// Bytes skipped outside any candidate frame.
    pub skipped: u64,
}

/// Reassembles frames of `N` bytes (preamble, body, XOR-8 checksum).
///
/// Use [`CommandAccumulator`] or [`ResponseAccumulator`] for typed frames.
#[derive(Debug, Clone)]
pub struct Accumulator<const N: usize> {
    buf: [u8; N],
    len: usize,
    last_byte_us: Option<u64>,
    stats: Stats,
}

impl<const N: usize> Default for Accumulator<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Accumulator<N> {
    /// An empty accumulator.
    #[must_use]
    pub const fn new() -> Self {
        Accumulator {
            buf: [0; N],
            len: 0,
            last_byte_us: None,
            stats: Stats {
                bytes: 0,
                frames: 0,
                crc_errors: 0,
                timeouts: 0,
                skipped: 0,
            },
        }
    }

    /// The counters so far.
    #[must_use]
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// Number of bytes of a partial frame held.
    #[must_use]
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Forgets any partial frame (counters stay).
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// When a held partial frame will expire (D4), in the caller's
    /// microseconds; `None` when nothing is held or no time was given.
    #[must_use]
    pub fn deadline_us(&self) -> Option<u64> {
        if self.len == 0 {
            return None;
        }
        self.last_byte_us
            .map(|t| t.saturating_add(INTER_BYTE_TIMEOUT_US))
    }

    /// Discards a partial frame whose last byte is at least
    /// [`INTER_BYTE_TIMEOUT_US`] older than `now_us`.
    pub fn poll_timeout(&mut self, now_us: u64) -> Option<DropReason> {
        // Compare elapsed time rather than against `deadline_us`, which
        // saturates: near the end of the clock's range a saturated deadline
        // would expire a partial frame no time after its last byte.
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

    /// Feeds `input` that arrived at `now_us`: first expires a stale partial
    /// frame (returning [`Feed::Dropped`] with all of `input` as the rest),
    /// then works as [`Accumulator::feed`].
    pub fn feed_at<'a>(&mut self, now_us: u64, input: &'a [u8]) -> Feed<'a, [u8; N]> {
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

    /// Feeds `input`, stopping at the first complete or dropped frame.
    pub fn feed<'a>(&mut self, input: &'a [u8]) -> Feed<'a, [u8; N]> {
        for (i, &b) in input.iter().enumerate() {
            self.stats.bytes += 1;
            if let Some(event) = self.push(b) {
                let rest = input.get(i + 1..).unwrap_or(&[]);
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
            if PREAMBLE.get(self.len) == Some(&b) {
                self.store(b);
            } else {
                // The preamble does not overlap itself: after a mismatch a
                // new candidate can only start at this very byte.
                let restart = usize::from(b == PREAMBLE[0]);
                self.stats.skipped += (self.len + 1 - restart) as u64;
                self.len = 0;
                if restart == 1 {
                    self.store(b);
                }
            }
            return None;
        }
        self.store(b);
        if self.len < N {
            return None;
        }
        if is_valid(&self.buf) {
            self.len = 0;
            self.stats.frames += 1;
            Some(Ok(self.buf))
        } else {
            self.stats.crc_errors += 1;
            self.resync();
            Some(Err(DropReason::BadCrc))
        }
    }

    fn store(&mut self, b: u8) {
        if let Some(slot) = self.buf.get_mut(self.len) {
            *slot = b;
            self.len += 1;
        }
    }

    /// After a bad checksum: keep the buffered bytes from the first place
    /// after the candidate's start that could begin a preamble (D3).
    fn resync(&mut self) {
        let start = (1..N).find(|&i| {
            let tail = self.buf.get(i..N).unwrap_or(&[]);
            let n = tail.len().min(PREAMBLE.len());
            tail.get(..n) == PREAMBLE.get(..n)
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
    }
}

macro_rules! typed_accumulator {
    ($(#[$attr:meta])* $name:ident, $frame:ty, $len:expr) => {
        $(#[$attr])*
        #[derive(Debug, Clone, Default)]
        pub struct $name {
            inner: Accumulator<{ $len }>,
        }

        impl $name {
            /// An empty accumulator.
            #[must_use]
            pub const fn new() -> Self {
                $name {
                    inner: Accumulator::new(),
                }
            }

            /// Feeds `input`; see [`Accumulator::feed`].
            pub fn feed<'a>(&mut self, input: &'a [u8]) -> Feed<'a, $frame> {
                self.inner.feed(input).map(|bytes| {
                    // A checksum-valid frame of the right length always parses.
                    <$frame>::parse(&bytes).unwrap_or_else(|_| Default::default())
                })
            }

            /// Feeds `input` that arrived at `now_us`; see
            /// [`Accumulator::feed_at`].
            pub fn feed_at<'a>(&mut self, now_us: u64, input: &'a [u8]) -> Feed<'a, $frame> {
                self.inner
                    .feed_at(now_us, input)
                    .map(|bytes| <$frame>::parse(&bytes).unwrap_or_else(|_| Default::default()))
            }

            /// Expires a stale partial frame; see [`Accumulator::poll_timeout`].
            pub fn poll_timeout(&mut self, now_us: u64) -> Option<DropReason> {
                self.inner.poll_timeout(now_us)
            }

            /// When a held partial frame expires; see
            /// [`Accumulator::deadline_us`].
            #[must_use]
            pub fn deadline_us(&self) -> Option<u64> {
                self.inner.deadline_us()
            }

            /// Bytes of a partial frame held.
            #[must_use]
            pub fn pending(&self) -> usize {
                self.inner.pending()
            }

            /// Forgets any partial frame.
            pub fn clear(&mut self) {
                self.inner.clear()
            }

            /// The counters so far.
            #[must_use]
            pub fn stats(&self) -> Stats {
                self.inner.stats()
            }
        }
    };
}

impl Default for CommandFrame {
    fn default() -> Self {
        CommandFrame::new(crate::ids::CommandId::Nop, [0; crate::command::MAILBOX_LEN])
    }
}

impl Default for ResponseFrame {
    fn default() -> Self {
        ResponseFrame::new(
            crate::ids::CommandId::Nop,
            crate::ids::ResponseCode::Success,
            crate::frame::SensorBlock::default(),
        )
    }
}

typed_accumulator!(
    /// Reassembles 27-byte command frames (the device's side of the UART).
    CommandAccumulator,
    CommandFrame,
    COMMAND_FRAME_LEN
);
typed_accumulator!(
    /// Reassembles 39-byte response frames (the host's side of the UART).
    ResponseAccumulator,
    ResponseFrame,
    RESPONSE_FRAME_LEN
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command::{Command, Switch, Throttle};
    use std::vec::Vec;

    fn drain<const N: usize>(
        acc: &mut Accumulator<N>,
        mut input: &[u8],
    ) -> Vec<Result<[u8; N], DropReason>> {
        let mut out = Vec::new();
        loop {
            match acc.feed(input) {
                Feed::Consumed => return out,
                Feed::Frame { frame, rest } => {
                    out.push(Ok(frame));
                    input = rest;
                }
                Feed::Dropped { reason, rest } => {
                    out.push(Err(reason));
                    input = rest;
                }
            }
        }
    }

    fn cmd(c: Command) -> [u8; 27] {
        CommandFrame::from(c).to_bytes()
    }

    #[test]
    fn frame_split_anywhere() {
        let f = cmd(Command::SetMotor1(Throttle::new(100).unwrap()));
        for split in 0..=27 {
            let mut acc = Accumulator::<27>::new();
            let mut out = drain(&mut acc, &f[..split]);
            out.extend(drain(&mut acc, &f[split..]));
            assert_eq!(out, [Ok(f)], "split at {split}");
        }
    }

    #[test]
    fn false_preamble_overlapping_valid_frame_is_not_lost_d3() {
        let f = cmd(Command::ControlTelemetry(Switch::On));
        // A false preamble, 5 bytes of garbage, then the real frame: the
        // false candidate swallows the real frame's first 18 bytes.
        let mut stream = std::vec![0xEF, 0xBE, 0xAD, 0xDE, 1, 2, 3, 4, 5];
        stream.extend_from_slice(&f);
        let mut acc = Accumulator::<27>::new();
        let out = drain(&mut acc, &stream);
        assert_eq!(out, [Err(DropReason::BadCrc), Ok(f)]);
        assert_eq!(acc.stats().crc_errors, 1);
        assert_eq!(acc.stats().frames, 1);
    }

    #[test]
    fn back_to_back_preambles() {
        let f = cmd(Command::Nop);
        let mut stream = Vec::new();
        for _ in 0..20 {
            stream.extend_from_slice(&PREAMBLE);
        }
        stream.extend_from_slice(&f);
        let mut acc = Accumulator::<27>::new();
        let out = drain(&mut acc, &stream);
        assert_eq!(out.last(), Some(&Ok(f)));
        assert!(out[..out.len() - 1]
            .iter()
            .all(|e| *e == Err(DropReason::BadCrc)));
    }

    #[test]
    fn partial_preamble_then_frame() {
        let f = cmd(Command::KillAll);
        let mut stream = std::vec![0xEF, 0xBE, 0xAD, 0xEF, 0xBE, 0xEF];
        stream.extend_from_slice(&f);
        let mut acc = Accumulator::<27>::new();
        assert_eq!(drain(&mut acc, &stream), [Ok(f)]);
        assert_eq!(acc.stats().skipped, 6);
    }

    #[test]
    fn timeout_discards_partial_d4() {
        let f = cmd(Command::KillAll);
        let mut acc = CommandAccumulator::new();
        assert_eq!(acc.feed_at(0, &f[..10]), Feed::Consumed);
        assert_eq!(acc.deadline_us(), Some(10_000));
        assert_eq!(acc.poll_timeout(9_999), None);
        // 10 ms later the rest arrives: the partial frame was stale.
        match acc.feed_at(10_000, &f[10..]) {
            Feed::Dropped {
                reason: DropReason::Timeout,
                rest,
            } => assert_eq!(rest.len(), 17),
            other => panic!("{other:?}"),
        }
        assert_eq!(acc.pending(), 0);
        // The next whole frame goes through.
        assert!(matches!(acc.feed_at(20_000, &f), Feed::Frame { .. }));
        assert_eq!(acc.stats().timeouts, 1);
    }

    #[test]
    fn timely_bytes_do_not_expire() {
        let f = cmd(Command::KillAll);
        let mut acc = CommandAccumulator::new();
        for (i, b) in f.iter().enumerate() {
            let out = acc.feed_at(i as u64 * 9_000, core::slice::from_ref(b));
            if i == 26 {
                assert!(matches!(out, Feed::Frame { .. }));
            } else {
                assert_eq!(out, Feed::Consumed);
            }
        }
    }

    #[test]
    fn no_timeout_at_the_end_of_the_clock_range() {
        let f = cmd(Command::KillAll);
        let mut acc = CommandAccumulator::new();
        assert_eq!(acc.feed_at(u64::MAX - 5, &f[..10]), Feed::Consumed);
        assert_eq!(acc.poll_timeout(u64::MAX), None);
        assert!(matches!(
            acc.feed_at(u64::MAX, &f[10..]),
            Feed::Frame { .. }
        ));
    }

    #[test]
    fn response_accumulator_types() {
        let r = crate::frame::ResponseFrame::new(
            crate::ids::CommandId::Nop,
            crate::ids::ResponseCode::Success,
            crate::frame::SensorBlock::default(),
        );
        let mut acc = ResponseAccumulator::new();
        match acc.feed(&r.to_bytes()) {
            Feed::Frame { frame, rest } => {
                assert_eq!(frame, r);
                assert!(rest.is_empty());
            }
            other => panic!("{other:?}"),
        }
    }
}
