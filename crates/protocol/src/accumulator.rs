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
/// moved to by advancing an offset into a buffer of [`ROOM`] frames' room,
/// not by moving bytes (a frame's length of them is moved back when the offset
/// would pass a frame's length). Every byte is thus looked at once,
/// whatever the input; a candidate's bytes that arrive as one word (4
/// bytes, as on back-to-back preambles) are stored, XORed and searched
/// for a preamble's end as a word.
#[derive(Debug, Clone)]
pub struct Accumulator<const N: usize> {
    /// Room for [`ROOM`] frames: the candidate is `buf[off..off + len]`.
    buf: [[u8; N]; ROOM],
    /// At the buffer position of a preamble's last byte, the prefix XOR
    /// through it (other positions may hold the prefix XOR there, or
    /// anything: only preamble ends are read).
    xor_at: [[u8; N]; ROOM],
    off: usize,
    len: usize,
    /// XOR of every byte stored since the accumulator was made.
    run: u8,
    /// Bit `j`: a whole preamble starts at byte `j` of the candidate
    /// (`j >= 4`).
    starts: u64,
    /// The candidate's last four bytes, the last in the high byte (kept
    /// while it holds four or more).
    window: u32,
    last_byte_us: Option<u64>,
    /// The counters but `skipped`, which follows from them (see
    /// [`Accumulator::stats`]).
    stats: Stats,
    /// Bytes of partial frames forgotten (by [`Accumulator::clear`] or the
    /// timeout): neither skipped nor in a frame.
    forgotten: u64,
    /// Candidates that their last word completed and that were dropped
    /// for a bad checksum: each is 4 bytes and a checksum error more than
    /// `stats` says (one counter where the case repeats every 4 bytes).
    word_drops: u64,
}

impl<const N: usize> Default for Accumulator<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// The frames' room in an accumulator's buffer: a rejected candidate's
/// successor starts further on in it, and only when the end of the room
/// is reached is a frame's length of bytes moved back to its start. More
/// room, fewer moves: on back-to-back preambles one every `3 * N / 4`
/// candidates rather than every `N / 4` with room for two.
const ROOM: usize = 4;

/// The preamble as a little-endian `u32`: its first byte the lowest.
const PREAMBLE_LE: u32 = u32::from_le_bytes(PREAMBLE);

/// A one in every byte of a word.
const ONES: u64 = 0x0101_0101_0101_0101;
/// The preamble's last byte (`DE`) in every byte of a word: a word XORed
/// with it has a zero byte where the word has a `DE`.
const LAST_EVERYWHERE: u64 = ONES * PREAMBLE[3] as u64;

/// Where a preamble lies in the eight bytes `window` then `word` (each
/// little-endian, so the first byte lowest), starting at byte 1 to 4 of
/// them: so ending in `word`. As the preamble does not overlap itself, at
/// most one of the four places holds it.
#[inline(always)]
fn preamble_in(window: u32, word: u32) -> Option<usize> {
    let at = |q: u32| window >> (8 * q) | word << (32 - 8 * q);
    if at(1) == PREAMBLE_LE {
        Some(1)
    } else if at(2) == PREAMBLE_LE {
        Some(2)
    } else if at(3) == PREAMBLE_LE {
        Some(3)
    } else if word == PREAMBLE_LE {
        Some(4)
    } else {
        None
    }
}

impl<const N: usize> Accumulator<N> {
    /// Stores four bytes at buffer position `base`, with the prefix XORs
    /// through each of them (the running XOR before them being `run`);
    /// returns the bytes as one little-endian word and those prefix XORs.
    #[inline(always)]
    fn store_word(&mut self, base: usize, bytes: [u8; 4], run: u8) -> (u32, u32) {
        let v = u32::from_le_bytes(bytes);
        // Byte `k` of `p`: the prefix XOR through byte `k` (`run` taken in
        // with the first byte is carried into every one).
        let mut p = v ^ u32::from(run);
        p ^= p << 8;
        p ^= p << 16;
        let dst = self.buf.as_flattened_mut().get_mut(base..base + 4);
        let xors = self.xor_at.as_flattened_mut().get_mut(base..base + 4);
        if let (Some(dst), Some(xors)) = (
            dst.and_then(|d| <&mut [u8; 4]>::try_from(d).ok()),
            xors.and_then(|x| <&mut [u8; 4]>::try_from(x).ok()),
        ) {
            *dst = bytes;
            *xors = p.to_le_bytes();
        }
        (v, p)
    }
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
            buf: [[0; N]; ROOM],
            xor_at: [[0; N]; ROOM],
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
            forgotten: 0,
            word_drops: 0,
        }
    }

    /// The counters so far.
    #[must_use]
    pub fn stats(&self) -> Stats {
        // Every byte fed is held, in a frame, forgotten or skipped: the
        // skipped ones are what the others leave, so no step counts them.
        let bytes = self
            .stats
            .bytes
            .wrapping_add(self.word_drops.wrapping_mul(4));
        let framed = self.stats.frames.wrapping_mul(N as u64);
        let skipped = bytes.wrapping_sub(framed);
        let skipped = skipped.wrapping_sub(self.len as u64);
        Stats {
            bytes,
            crc_errors: self.stats.crc_errors.wrapping_add(self.word_drops),
            skipped: skipped.wrapping_sub(self.forgotten),
            ..self.stats
        }
    }

    /// Number of bytes of a partial frame held.
    #[must_use]
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Forgets any partial frame (counters stay).
    pub fn clear(&mut self) {
        self.forgotten += self.len as u64;
        self.reset();
    }

    /// Starts over with nothing held (the bytes held are counted where
    /// they went by the caller).
    #[inline(always)]
    fn reset(&mut self) {
        self.len = 0;
        self.off = 0;
        self.starts = 0;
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
        self.feed_at_with(now_us, input, |bytes| *bytes)
    }

    /// [`Accumulator::feed_at`], a frame made by `frame` as in
    /// [`Accumulator::feed_with`].
    #[inline(always)]
    fn feed_at_with<'a, F>(
        &mut self,
        now_us: u64,
        input: &'a [u8],
        frame: impl FnOnce(&[u8; N]) -> F,
    ) -> Feed<'a, F> {
        if let Some(reason) = self.poll_timeout(now_us) {
            return Feed::Dropped {
                reason,
                rest: input,
            };
        }
        if !input.is_empty() {
            self.last_byte_us = Some(now_us);
        }
        self.feed_with(input, frame)
    }

    /// Feeds `input`, stopping at the first complete or dropped frame.
    #[inline]
    pub fn feed<'a>(&mut self, input: &'a [u8]) -> Feed<'a, [u8; N]> {
        self.feed_with(input, |bytes| *bytes)
    }

    /// [`Accumulator::feed`], a frame handed out as `frame` makes it from
    /// the checked bytes (read in place: no copy of them is made first).
    #[inline(always)]
    fn feed_with<'a, F>(
        &mut self,
        input: &'a [u8],
        frame: impl FnOnce(&[u8; N]) -> F,
    ) -> Feed<'a, F> {
        // The case that repeats on hostile input (a candidate every few
        // bytes): inside a candidate, with the rest of it in `input`. A
        // candidate that needs one word more (a rejected one's successor
        // on back-to-back preambles) is looked for first, by its length
        // alone (for `N < 8` that length is a partial preamble's).
        let word_short = N - 4 >= PREAMBLE.len() && self.len == N - 4;
        if word_short {
            if let Some((word, rest)) = input.split_first_chunk::<4>() {
                return self.last_word(*word, rest, frame);
            }
        } else if self.len >= PREAMBLE.len() {
            if let Some((chunk, rest)) = input.split_at_checked(N - self.len) {
                self.extend(chunk);
                self.stats.bytes += chunk.len() as u64;
                return self.complete(rest, frame);
            }
        }
        match self.feed_slow(input) {
            Some(rest) => self.complete(rest, frame),
            None => Feed::Consumed,
        }
    }

    /// Takes what `input` holds of a candidate; the rest of `input` when a
    /// whole candidate is held, `None` when all of it was used first.
    #[inline(never)]
    fn feed_slow<'a>(&mut self, input: &'a [u8]) -> Option<&'a [u8]> {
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
                return Some(input.get(i..).unwrap_or(&[]));
            }
        }
        self.stats.bytes += i as u64;
        None
    }

    /// Looks for a preamble while fewer than its bytes are held; returns
    /// how many bytes of `input` it took (up to the preamble's last).
    #[inline(always)]
    fn hunt(&mut self, input: &[u8]) -> usize {
        let mut len = self.len;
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
        self.len = len;
        // What is held is always the preamble's first bytes: write all
        // four (room is there, as `off <= (ROOM - 1) * N`); those past `len` are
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
            if let Some(slot) = self
                .xor_at
                .as_flattened_mut()
                .get_mut(self.off + PREAMBLE.len() - 1)
            {
                *slot = self.run;
            }
            self.starts = 0;
            self.window = PREAMBLE_LE;
        }
        used
    }

    /// The candidate's last four bytes, in one word (every candidate on
    /// back-to-back preambles): [`Accumulator::extend_word`] and
    /// [`Accumulator::complete`] in one, the state kept in registers
    /// between them.
    #[inline(always)]
    fn last_word<'a, F>(
        &mut self,
        bytes: [u8; 4],
        rest: &'a [u8],
        frame: impl FnOnce(&[u8; N]) -> F,
    ) -> Feed<'a, F> {
        // The offset is never past the last frame's room; saying so here
        // lets the two buffer accesses below go without a bounds check
        // (and the case that repeats with fewer branches).
        let off = self.off.min((ROOM - 1) * N);
        let (len, window, mut starts) = (N - 4, self.window, self.starts);
        let base = off + len;
        let (v, p) = self.store_word(base, bytes, self.run);
        if let Some(q) = preamble_in(window, v) {
            starts |= 1u64.wrapping_shl((len + q - 4) as u32);
        }
        let run = (p >> 24) as u8;
        self.run = run;
        self.window = v;
        let opened = self.xor_at.as_flattened().get(off + PREAMBLE.len() - 1);
        // One branch for both: `|`, not `||`.
        if (starts == 0) | (opened.copied().unwrap_or(!run) == run) {
            // A frame, or a bad checksum with no whole preamble after the
            // candidate's own: the general way.
            self.starts = starts;
            self.len = len + 4;
            self.stats.bytes += 4;
            return self.complete(rest, frame);
        }
        self.word_drops += 1;
        self.skip_to_preamble(starts);
        Feed::Dropped {
            reason: DropReason::BadCrc,
            rest,
        }
    }

    /// Appends body bytes to the candidate, noting every preamble that
    /// completes among them.
    ///
    /// Four bytes at a time where it can (a rejected candidate on
    /// back-to-back preambles takes 4): one store of the bytes, one of
    /// their prefix XORs computed in a word, and the four places a
    /// preamble could end at looked at together (see [`preamble_in`]).
    #[inline(always)]
    fn extend(&mut self, chunk: &[u8]) {
        if let Ok(word) = <[u8; 4]>::try_from(chunk) {
            self.extend_word(word);
            return;
        }
        if chunk.len() > 8 {
            self.extend_long(chunk);
            return;
        }
        let base = self.off + self.len;
        let end = base + chunk.len();
        let (Some(dst), Some(xors)) = (
            self.buf.as_flattened_mut().get_mut(base..end),
            self.xor_at.as_flattened_mut().get_mut(base..end),
        ) else {
            return; // unreachable: `off <= (ROOM - 1) * N` and `len + chunk.len() <= N`
        };
        let (mut run, mut window, mut starts) = (self.run, self.window, self.starts);
        // The candidate byte the next one of `chunk` becomes (`at >= 4`).
        let mut at = self.len;
        let mut words = chunk.chunks_exact(4);
        let mut dst_words = dst.chunks_exact_mut(4);
        let mut xor_words = xors.chunks_exact_mut(4);
        for ((w, d), x) in (&mut words).zip(&mut dst_words).zip(&mut xor_words) {
            let bytes = <[u8; 4]>::try_from(w).unwrap_or([0; 4]);
            d.copy_from_slice(&bytes);
            let v = u32::from_le_bytes(bytes);
            // Byte `k` of `p`: the prefix XOR through byte `k`.
            let mut p = v ^ u32::from(run);
            p ^= p << 8;
            p ^= p << 16;
            x.copy_from_slice(&p.to_le_bytes());
            run = (p >> 24) as u8;
            if let Some(q) = preamble_in(window, v) {
                starts |= 1u64.wrapping_shl((at + q - 4) as u32);
            }
            window = v;
            at += 4;
        }
        let rest = words.remainder().iter();
        let rest = rest
            .zip(dst_words.into_remainder())
            .zip(xor_words.into_remainder());
        for ((&b, d), x) in rest {
            *d = b;
            run ^= b;
            *x = run;
            window = window >> 8 | u32::from(b) << 24;
            if window == PREAMBLE_LE {
                // It starts at candidate byte >= 4: the preamble does not
                // overlap itself, so none ends inside the candidate's own.
                starts |= 1u64.wrapping_shl((at - 3) as u32);
            }
            at += 1;
        }
        self.run = run;
        self.window = window;
        self.starts = starts;
        self.len = at;
    }

    /// [`Accumulator::extend`] for a chunk of exactly one word, without
    /// a loop.
    #[inline(always)]
    fn extend_word(&mut self, bytes: [u8; 4]) {
        let (len, run, window) = (self.len, self.run, self.window);
        let base = self.off + len;
        let (v, p) = self.store_word(base, bytes, run);
        if let Some(q) = preamble_in(window, v) {
            self.starts |= 1u64.wrapping_shl((len + q - 4) as u32);
        }
        self.run = (p >> 24) as u8;
        self.window = v;
        self.len = len + 4;
    }

    /// [`Accumulator::extend`] for a chunk of more than 8 bytes (a frame's
    /// body in one piece): copied, XORed and searched for a preamble's
    /// last byte eight bytes at a time (the last eight overlapping the
    /// word before when the length is not a multiple of 8), and searched
    /// for whole preambles (see [`Accumulator::note_preambles`]) only if
    /// it holds such a byte.
    #[inline(never)]
    fn extend_long(&mut self, chunk: &[u8]) {
        const HIGHS: u64 = 0x8080_8080_8080_8080;
        let base = self.off + self.len;
        let Some(dst) = self
            .buf
            .as_flattened_mut()
            .get_mut(base..base + chunk.len())
        else {
            return; // unreachable: `off <= (ROOM - 1) * N` and `len + chunk.len() <= N`
        };
        let needle = LAST_EVERYWHERE;
        let (mut xor, mut found) = (0u64, 0u64);
        // A byte of `t` is zero where `w` holds the needle; this sets a
        // high bit then (and sets none when no byte is zero).
        let mut take = |w: u64| {
            xor ^= w;
            let t = w ^ needle;
            found |= t.wrapping_sub(ONES) & !t & HIGHS;
        };
        for (w, d) in chunk.chunks_exact(8).zip(dst.chunks_exact_mut(8)) {
            d.copy_from_slice(w);
            take(u64::from_le_bytes(<[u8; 8]>::try_from(w).unwrap_or([0; 8])));
        }
        let new = chunk.len() % 8;
        if new != 0 {
            // The last eight bytes, of which the last `new` are not taken
            // yet: the others are shifted out (zeros, not the needle).
            let at = chunk.len() - 8;
            let last = chunk.get(at..).and_then(|l| <[u8; 8]>::try_from(l).ok());
            let last = last.unwrap_or([0; 8]);
            if let Some(d) = dst
                .get_mut(at..)
                .and_then(|d| <&mut [u8; 8]>::try_from(d).ok())
            {
                *d = last;
            }
            take(u64::from_le_bytes(last) >> (8 * (8 - new)));
        }
        let xor = xor ^ (xor >> 32);
        let xor = xor ^ (xor >> 16);
        let xor = xor ^ (xor >> 8);
        if found != 0 {
            self.note_preambles(base, chunk);
        }
        let last = chunk.get(chunk.len() - 4..).unwrap_or(&[0; 4]);
        self.window = u32::from_le_bytes(<[u8; 4]>::try_from(last).unwrap_or([0; 4]));
        self.run ^= xor as u8;
        self.len += chunk.len();
    }

    /// Notes every preamble that ends among `chunk`, the candidate's bytes
    /// from buffer position `base` on (`window` still its last four bytes
    /// before them, so a preamble may begin before `chunk`).
    ///
    /// Only a preamble's last byte, `DE`, can end one: they are found eight
    /// bytes at a time, and the four bytes ending at each are compared as
    /// a word taken from the eight (and the four before them). No byte
    /// waits for the one before it, as it would through a window shifted
    /// a byte at a time, and nothing is read back from the buffer just
    /// written. The prefix XOR at a preamble's end comes from the XORs of
    /// the word's first bytes, taken in the word. Kept out of line: most
    /// frames' bodies hold no `DE`, and their path stays short without it.
    #[inline(never)]
    fn note_preambles(&mut self, base: usize, chunk: &[u8]) {
        const LOWS: u64 = 0x7F7F_7F7F_7F7F_7F7F;
        let xor_at = self.xor_at.as_flattened_mut();
        let (mut run, mut starts, mut before) = (self.run, self.starts, self.window);
        // Candidate byte and buffer position of the word's first byte.
        let (mut at, mut pos) = (self.len, base);
        let mut scan = |w: u64| {
            // High bit of each byte of `w` that is `DE` (exactly: no
            // borrow runs from one byte into the next).
            let t = w ^ LAST_EVERYWHERE;
            let mut ends = !(((t & LOWS) + LOWS) | t | LOWS);
            // Byte `i` of `p`: the XOR of the word's bytes through `i`.
            let mut p = w ^ (w << 8);
            p ^= p << 16;
            p ^= p << 32;
            while ends != 0 {
                let i = ends.trailing_zeros() / 8;
                ends &= ends - 1;
                // The four bytes through byte `i` of `w`.
                let four = ((u128::from(w) << 32 | u128::from(before)) >> (8 * (i + 1))) as u32;
                if four == PREAMBLE_LE {
                    let i = i as usize;
                    starts |= 1u64.wrapping_shl((at + i - 3) as u32);
                    if let Some(slot) = xor_at.get_mut(pos + i) {
                        *slot = run ^ (p >> (8 * i)) as u8;
                    }
                }
            }
            run ^= (p >> 56) as u8;
            before = (w >> 32) as u32;
            at += 8;
            pos += 8;
        };
        let mut rest = chunk;
        while let Some((word, tail)) = rest.split_first_chunk::<8>() {
            scan(u64::from_le_bytes(*word));
            rest = tail;
        }
        if !rest.is_empty() {
            // The last eight bytes (`chunk` holds more), shifted so that
            // the ones not scanned yet come first and zeros (not `DE`, and
            // leaving the XORs as they are) fill the rest.
            let last = chunk.last_chunk::<8>().copied().unwrap_or([0; 8]);
            scan(u64::from_le_bytes(last) >> (8 * (8 - rest.len())));
        }
        self.starts = starts;
    }

    /// How many of the candidate's last bytes are a preamble's first bytes
    /// (0 to 3). None of them is a byte of the candidate's own preamble
    /// that could count: the preamble's only `EF` is its first byte, 4 or
    /// more bytes back from the candidate's last three.
    #[inline(always)]
    fn tail(&self) -> usize {
        let [_, a, b, c] = self.window.to_le_bytes();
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
    fn complete<'a, F>(
        &mut self,
        rest: &'a [u8],
        frame: impl FnOnce(&[u8; N]) -> F,
    ) -> Feed<'a, F> {
        let opened = self
            .xor_at
            .as_flattened()
            .get(self.off + PREAMBLE.len() - 1)
            .copied()
            .unwrap_or(!self.run);
        if self.run == opened {
            let held = self.buf.as_flattened().get(self.off..self.off + N);
            let held = held.and_then(|b| <&[u8; N]>::try_from(b).ok());
            let frame = frame(held.unwrap_or(&[0; N]));
            self.reset();
            self.stats.frames += 1;
            Feed::Frame { frame, rest }
        } else {
            self.stats.crc_errors += 1;
            self.resync();
            Feed::Dropped {
                reason: DropReason::BadCrc,
                rest,
            }
        }
    }

    /// After a bad checksum: keep the buffered bytes from the first place
    /// after the candidate's start that could begin a preamble (D3): the
    /// first whole preamble noted, else a partial one at the end.
    #[inline(always)]
    fn resync(&mut self) {
        if self.starts != 0 {
            self.skip_to_preamble(self.starts);
            return;
        }
        // A partial preamble (or none, `skip == N`): the search continues
        // byte by byte, with `starts` clear as it is.
        let skip = N - self.tail();
        if skip == N {
            self.reset();
            return;
        }
        self.len = N - skip;
        self.advance(skip);
    }

    /// [`Accumulator::resync`] with a whole preamble noted in `starts`
    /// (not 0): the new candidate begins at the first, `skip <= N - 4`,
    /// and its own preamble is bit 0 after the shift.
    #[inline(always)]
    fn skip_to_preamble(&mut self, starts: u64) {
        let skip = starts.trailing_zeros() as usize;
        self.starts = starts.wrapping_shr(skip as u32) & !1;
        self.len = N - skip;
        self.advance(skip);
    }

    /// Moves the start of the candidate `skip` bytes on.
    #[inline(always)]
    fn advance(&mut self, skip: usize) {
        if self.off + skip > (ROOM - 1) * N {
            self.move_back(skip);
        } else {
            self.off += skip;
        }
    }

    /// Moves the rejected candidate (the new one is its end) to the start
    /// of the buffer, so that the new one starts at `skip` and `off <= (ROOM - 1) * N`
    /// holds again. A whole frame's length moves, a constant: a few word
    /// copies rather than a call to `memmove`.
    #[inline(always)]
    fn move_back(&mut self, skip: usize) {
        let off = self.off;
        let held = |flat: &[u8]| {
            let bytes = flat.get(off..off + N);
            bytes.and_then(|b| <[u8; N]>::try_from(b).ok())
        };
        if let (Some(bytes), [first, ..]) = (held(self.buf.as_flattened()), &mut self.buf) {
            *first = bytes;
        }
        if let (Some(xors), [first, ..]) = (held(self.xor_at.as_flattened()), &mut self.xor_at) {
            *first = xors;
        }
        self.off = skip;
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
                self.inner.feed_with(input, <$frame>::from_checked)
            }

            /// Feeds `input` that arrived at `now_us`; see
            /// [`Accumulator::feed_at`].
            pub fn feed_at<'a>(&mut self, now_us: u64, input: &'a [u8]) -> Feed<'a, $frame> {
                self.inner.feed_at_with(now_us, input, <$frame>::from_checked)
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
    fn clear_keeps_the_counters() {
        let f = cmd(Command::KillAll);
        let mut stream = std::vec![1, 2, 3];
        stream.extend_from_slice(&f[..10]);
        let mut acc = Accumulator::<27>::new();
        assert!(drain(&mut acc, &stream).is_empty());
        let before = acc.stats();
        assert_eq!(before.skipped, 3);
        acc.clear();
        assert_eq!((acc.stats(), acc.pending()), (before, 0));
        // The forgotten bytes are not counted as skipped later either.
        assert_eq!(drain(&mut acc, &f), [Ok(f)]);
        assert_eq!(acc.stats().skipped, 3);
        assert_eq!(acc.stats().bytes, 40);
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
