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
//! bytes are not scanned again for that: where each preamble lies and the
//! prefix XOR there were noted as they came in (see [`Accumulator`]), so
//! every byte is looked at once and time is linear in the input, whatever
//! it is.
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

use crate::frame::{CommandFrame, ResponseFrame, COMMAND_FRAME_LEN, PREAMBLE, RESPONSE_FRAME_LEN};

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
///
/// `N` is between 5 and 64 (checked when the program is built).
///
/// # How a rejected candidate costs no rescan
///
/// The checksum of a candidate is the XOR of its body, which is the
/// difference of two prefix XORs: the XOR of every byte stored so far, and
/// the same value taken right after the candidate's preamble. While a
/// candidate's bytes come in, the accumulator notes where a preamble
/// completes inside it (a bit per byte offset) and the prefix XOR at that
/// point. When the candidate fails, the next candidate is the lowest noted
/// offset, or a partial preamble at the end: found with one
/// `trailing_zeros`, checked with one XOR once its last byte arrives, and
/// moved to by advancing an offset into a buffer of two frames' room, not
/// by moving bytes (they are moved back once per frame's length of
/// advance). Every byte is thus looked at once, whatever the input.
#[derive(Debug, Clone)]
pub struct Accumulator<const N: usize> {
    /// Room for two frames: the candidate is `buf[off..off + len]`.
    buf: [[u8; N]; 2],
    /// At the buffer position where a preamble starts, the prefix XOR
    /// through its last byte.
    xor_at: [[u8; N]; 2],
    off: usize,
    len: usize,
    /// XOR of every byte stored since the accumulator was made.
    run: u8,
    /// Bit `j`: a whole preamble starts at byte `j` of the candidate
    /// (`j >= 4`).
    starts: u64,
    /// The candidate's last four bytes, the first in the high byte;
    /// cleared after its preamble.
    window: u32,
    last_byte_us: Option<u64>,
    stats: Stats,
}

impl<const N: usize> Default for Accumulator<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// The preamble as a big-endian `u32` of its bytes in the order they
/// arrive.
const PREAMBLE_IN_ARRIVAL_ORDER: u32 = u32::from_be_bytes(PREAMBLE);

/// The XOR of `bytes`, and whether `needle` is among them, eight bytes at
/// a time.
#[inline(always)]
fn xor_and_find(bytes: &[u8], needle: u8) -> (u8, bool) {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGHS: u64 = 0x8080_8080_8080_8080;
    let words = bytes.chunks_exact(8);
    let rest = words.remainder();
    let (mut xor, mut zero_bytes) = (0u64, 0u64);
    for word in words {
        let w = u64::from_le_bytes(<[u8; 8]>::try_from(word).unwrap_or([0; 8]));
        xor ^= w;
        // A byte of `t` is zero where `w` holds the needle; this sets its
        // high bit (and sets none when no byte is zero).
        let t = w ^ (ONES * u64::from(needle));
        zero_bytes |= t.wrapping_sub(ONES) & !t & HIGHS;
    }
    let folded = xor ^ (xor >> 32);
    let folded = folded ^ (folded >> 16);
    let folded = folded ^ (folded >> 8);
    let mut x = folded as u8;
    let mut found = zero_bytes != 0;
    for &b in rest {
        x ^= b;
        found |= b == needle;
    }
    (x, found)
}

/// The preamble byte that extends a partial match of `matched` bytes.
#[inline(always)]
fn preamble_byte(matched: usize) -> u8 {
    // `matched` is below 4; the mask lets the compiler drop the bounds
    // check.
    PREAMBLE.get(matched & 3).copied().unwrap_or(PREAMBLE[0])
}

impl<const N: usize> Accumulator<N> {
    /// A frame has a preamble and a checksum, and the offsets of the
    /// preambles inside a candidate fit in a `u64`.
    const FITS: () = assert!(N > PREAMBLE.len() && N <= 64, "N must be 5..=64");

    /// An empty accumulator.
    #[must_use]
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::FITS;
        Accumulator {
            buf: [[0; N]; 2],
            xor_at: [[0; N]; 2],
            off: 0,
            len: 0,
            run: 0,
            starts: 0,
            window: 0,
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
        self.off = 0;
        self.starts = 0;
        self.window = 0;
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
                self.clear();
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
    #[inline]
    pub fn feed<'a>(&mut self, input: &'a [u8]) -> Feed<'a, [u8; N]> {
        // The case that repeats on a clean stream: nothing held, and the
        // input starts with a whole valid frame. The general path would
        // take its preamble, then its body (XOR 0 with the checksum), and
        // hand it out; the same state results.
        if self.len == 0 {
            if let (Some(frame), Some(rest)) = (input.get(..N), input.get(N..)) {
                let body = frame.get(PREAMBLE.len()..).unwrap_or(&[]);
                if frame.starts_with(&PREAMBLE) && crate::crc::xor8(body) == 0 {
                    let mut out = [0; N];
                    out.copy_from_slice(frame);
                    self.clear();
                    self.stats.bytes += N as u64;
                    self.stats.frames += 1;
                    return Feed::Frame { frame: out, rest };
                }
            }
        }
        // The case that repeats on hostile input (a candidate every few
        // bytes): inside a candidate, with the rest of it in `input`.
        if self.len >= PREAMBLE.len() {
            let need = N - self.len;
            if let (Some(chunk), Some(rest)) = (input.get(..need), input.get(need..)) {
                self.extend(chunk);
                self.stats.bytes += need as u64;
                return match self.complete() {
                    Ok(frame) => Feed::Frame { frame, rest },
                    Err(reason) => Feed::Dropped { reason, rest },
                };
            }
        }
        self.feed_slow(input)
    }

    #[inline(never)]
    fn feed_slow<'a>(&mut self, input: &'a [u8]) -> Feed<'a, [u8; N]> {
        let mut i = 0;
        loop {
            if self.len < PREAMBLE.len() {
                i += self.hunt(input.get(i..).unwrap_or(&[]));
                if self.len < PREAMBLE.len() {
                    break;
                }
            }
            // Inside a candidate: take the bytes it still needs at once.
            let chunk = input.get(i..).unwrap_or(&[]);
            let chunk = chunk.get(..N - self.len).unwrap_or(chunk);
            if chunk.is_empty() {
                break;
            }
            self.extend(chunk);
            i += chunk.len();
            if self.len == N {
                self.stats.bytes += i as u64;
                let rest = input.get(i..).unwrap_or(&[]);
                return match self.complete() {
                    Ok(frame) => Feed::Frame { frame, rest },
                    Err(reason) => Feed::Dropped { reason, rest },
                };
            }
        }
        self.stats.bytes += i as u64;
        Feed::Consumed
    }

    /// Looks for a preamble while fewer than its bytes are held; returns
    /// how many bytes of `input` it took (up to the preamble's last).
    #[inline(always)]
    fn hunt(&mut self, input: &[u8]) -> usize {
        let held = self.len;
        let mut len = held;
        let mut used = input.len();
        for (k, &b) in input.iter().enumerate() {
            if b == preamble_byte(len) {
                len += 1;
                if len == PREAMBLE.len() {
                    used = k + 1;
                    break;
                }
            } else {
                // The preamble does not overlap itself: after a mismatch
                // a new candidate can only start at this very byte.
                len = usize::from(b == PREAMBLE[0]);
            }
        }
        // Each byte taken either joined the held preamble or was skipped
        // (with any it displaced): the held count grew by the former.
        self.stats.skipped += (used + held - len) as u64;
        self.len = len;
        // What is held is always the preamble's first bytes: write all
        // four (room is there, as `off <= N`); those past `len` are
        // overwritten before they count.
        if let Some(dst) = self
            .buf
            .as_flattened_mut()
            .get_mut(self.off..self.off + PREAMBLE.len())
        {
            dst.copy_from_slice(&PREAMBLE);
        }
        if len == PREAMBLE.len() {
            // A candidate opens: note the prefix XOR through its preamble;
            // its body is searched for preambles afresh.
            if let Some(slot) = self.xor_at.as_flattened_mut().get_mut(self.off) {
                *slot = self.run;
            }
            self.starts = 0;
            self.window = 0;
        }
        used
    }

    /// Appends body bytes to the candidate, noting every preamble that
    /// completes among them.
    #[inline(always)]
    fn extend(&mut self, chunk: &[u8]) {
        if chunk.len() > 8 {
            self.extend_long(chunk);
            return;
        }
        let base = self.off + self.len;
        let mut run = self.run;
        let mut window = self.window;
        let mut starts = self.starts;
        let Some(dst) = self
            .buf
            .as_flattened_mut()
            .get_mut(base..base + chunk.len())
        else {
            return; // unreachable: `off <= N` and `len + chunk.len() <= N`
        };
        let xor_at = self.xor_at.as_flattened_mut();
        // Byte by byte rather than `copy_from_slice`: the chunks are short
        // (4 bytes on back-to-back preambles) and a call to `memcpy` costs
        // more than the copy.
        for (k, (slot, &b)) in dst.iter_mut().zip(chunk).enumerate() {
            *slot = b;
            run ^= b;
            window = window << 8 | u32::from(b);
            if window == PREAMBLE_IN_ARRIVAL_ORDER {
                // A preamble ends here; it starts 3 bytes back, at
                // candidate byte >= 4 (the window was cleared there).
                let j = self.len + k + 1 - PREAMBLE.len();
                starts |= 1u64.wrapping_shl(j as u32);
                if let Some(slot) = xor_at.get_mut(self.off + j) {
                    *slot = run;
                }
            }
        }
        self.len += chunk.len();
        self.run = run;
        self.window = window;
        self.starts = starts;
    }

    /// [`Accumulator::extend`] for a chunk of more than 8 bytes (a frame's
    /// body in one piece): copied and XORed a slice at a time, and
    /// searched for preambles byte by byte only if it holds a preamble's
    /// last byte.
    #[inline(never)]
    fn extend_long(&mut self, chunk: &[u8]) {
        let base = self.off + self.len;
        if let Some(dst) = self
            .buf
            .as_flattened_mut()
            .get_mut(base..base + chunk.len())
        {
            dst.copy_from_slice(chunk);
        }
        let (xor, holds_last) = xor_and_find(chunk, PREAMBLE[3]);
        if holds_last {
            let xor_at = self.xor_at.as_flattened_mut();
            let (mut run, mut window) = (self.run, self.window);
            for (k, &b) in chunk.iter().enumerate() {
                run ^= b;
                window = window << 8 | u32::from(b);
                if window == PREAMBLE_IN_ARRIVAL_ORDER {
                    let j = self.len + k + 1 - PREAMBLE.len();
                    self.starts |= 1u64.wrapping_shl(j as u32);
                    if let Some(slot) = xor_at.get_mut(self.off + j) {
                        *slot = run;
                    }
                }
            }
            self.run = run;
            self.window = window;
        } else {
            self.run ^= xor;
            let tail = chunk.get(chunk.len().saturating_sub(4)..).unwrap_or(chunk);
            self.window = tail.iter().fold(self.window, |w, &b| w << 8 | u32::from(b));
        }
        self.len += chunk.len();
    }

    /// How many of the candidate's last bytes are a preamble's first bytes
    /// (0 to 3). The window holds no byte of the candidate's own preamble
    /// that could count: it was cleared after it, and the preamble's only
    /// `EF` is 4 or more bytes back from anything it shares the window with.
    #[inline(always)]
    fn tail(&self) -> usize {
        let [.., a, b, c] = self.window.to_be_bytes();
        if [a, b, c] == [PREAMBLE[0], PREAMBLE[1], PREAMBLE[2]] {
            3
        } else if [b, c] == [PREAMBLE[0], PREAMBLE[1]] {
            2
        } else {
            usize::from(c == PREAMBLE[0])
        }
    }

    /// A whole candidate is held: a frame, or a bad checksum and a resync.
    #[inline(always)]
    fn complete(&mut self) -> Result<[u8; N], DropReason> {
        let opened = self
            .xor_at
            .as_flattened()
            .get(self.off)
            .copied()
            .unwrap_or(!self.run);
        if self.run == opened {
            let mut frame = [0; N];
            if let Some(bytes) = self.buf.as_flattened().get(self.off..self.off + N) {
                frame.copy_from_slice(bytes);
            }
            self.clear();
            self.stats.frames += 1;
            Ok(frame)
        } else {
            self.stats.crc_errors += 1;
            self.resync();
            Err(DropReason::BadCrc)
        }
    }

    /// After a bad checksum: keep the buffered bytes from the first place
    /// after the candidate's start that could begin a preamble (D3): the
    /// first whole preamble noted, else a partial one at the end.
    #[inline(always)]
    fn resync(&mut self) {
        let skip = if self.starts != 0 {
            self.starts.trailing_zeros() as usize
        } else if self.tail() > 0 {
            N - self.tail()
        } else {
            N
        };
        self.stats.skipped += skip as u64;
        if skip == N {
            self.clear();
            return;
        }
        self.off += skip;
        self.len = N - skip;
        // The new candidate's own preamble is bit 0 after the shift.
        self.starts = self.starts.wrapping_shr(skip as u32) & !1;
        if self.len < PREAMBLE.len() {
            // A partial preamble: the search continues byte by byte.
            self.starts = 0;
            self.window = 0;
        }
        if self.off > N {
            // Move the candidate back to the start (slicing to its end
            // first: `copy_within` then stays inside the slice).
            let (off, end) = (self.off, self.off + self.len);
            if let Some(bytes) = self.buf.as_flattened_mut().get_mut(..end) {
                bytes.copy_within(off.., 0);
            }
            if let Some(xors) = self.xor_at.as_flattened_mut().get_mut(..end) {
                xors.copy_within(off.., 0);
            }
            self.off = 0;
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
            #[inline]
            pub fn feed<'a>(&mut self, input: &'a [u8]) -> Feed<'a, $frame> {
                // The accumulator checked preamble and checksum already.
                self.inner.feed(input).map(|bytes| <$frame>::from_checked(&bytes))
            }

            /// Feeds `input` that arrived at `now_us`; see
            /// [`Accumulator::feed_at`].
            pub fn feed_at<'a>(&mut self, now_us: u64, input: &'a [u8]) -> Feed<'a, $frame> {
                self.inner
                    .feed_at(now_us, input)
                    .map(|bytes| <$frame>::from_checked(&bytes))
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
    fn xor_and_find_agrees_with_bytewise() {
        let mut x = 0x1234_5678_9abc_def0_u64;
        for len in 0..70 {
            for _ in 0..50 {
                let bytes: Vec<u8> = (0..len)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        // Often the needle and its neighbours.
                        [0xDE, 0xDD, 0xDF, 0x00, x as u8][(x >> 20) as usize % 5]
                    })
                    .collect();
                let want = (crate::crc::xor8(&bytes), bytes.contains(&0xDE));
                assert_eq!(xor_and_find(&bytes, 0xDE), want, "{bytes:02x?}");
            }
        }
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
