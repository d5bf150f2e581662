//! The two kinds of link behind a [`Rover`](super::Rover): a byte stream
//! (UART frames through an accumulator) and BLE (mailbox and command writes,
//! notifications, telemetry pairing). One attempt each: send, then wait for
//! the answer with the same command id until a deadline.

use super::*;

pub(crate) struct Answer {
    pub(crate) code: ResponseCode,
    pub(crate) sensors: Option<SensorBlock>,
    pub(crate) at: Instant,
}

pub(crate) struct StreamLink {
    pub(crate) transport: Box<dyn Transport>,
    // Boxed: two frames of room and their XORs make the accumulator the
    // largest part of the link (`clippy::large_enum_variant`).
    pub(crate) acc: Box<ResponseAccumulator>,
    pub(crate) seen: accumulator::Stats,
    pub(crate) buf: Vec<u8>,
    /// Frames written whose answer has not been read (nor thrown away as
    /// stale input): more than zero after an attempt timed out, until its
    /// late answer is seen.
    pub(crate) unanswered: u32,
    /// The line is quiet: the last attempt's answer was the last byte read,
    /// nothing before it was dropped, and every frame written has had its
    /// answer. The board answers each command once, so the next attempt
    /// then does not ask the link for stale input (a system call on a
    /// serial port); after anything else (a timeout, whose answer may
    /// still come, stray bytes, an error) it does (P7).
    pub(crate) quiet: bool,
}

impl StreamLink {
    pub(crate) fn sync_stats(&mut self, stats: &mut LinkStats) {
        let now = self.acc.stats();
        stats.crc_drops += now.crc_errors.saturating_sub(self.seen.crc_errors);
        stats.stale_bytes += now.skipped.saturating_sub(self.seen.skipped);
        self.seen = now;
    }

    pub(crate) fn attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        deadline: Instant,
        stats: &mut LinkStats,
    ) -> Result<Option<Answer>, Error> {
        let name = self.transport.describe();
        let io = |e| Error::from_io(&name, e);
        stats.stale_bytes += self.acc.pending() as u64;
        self.acc.clear();
        if !std::mem::take(&mut self.quiet) {
            let n = self.transport.discard_input().map_err(io)?;
            stats.stale_bytes += n as u64;
            // Whole answers among what was thrown away.
            let answers = n / roverhat_protocol::frame::RESPONSE_FRAME_LEN;
            self.unanswered = self
                .unanswered
                .saturating_sub(u32::try_from(answers).unwrap_or(u32::MAX));
        }
        let mut clean = true;
        let skipped_before = self.acc.stats().skipped;
        let frame = CommandFrame::new(id, *mailbox).to_bytes();
        self.transport.write_all(&frame).map_err(io)?;
        self.unanswered = self.unanswered.saturating_add(1);
        tracing::trace!(bytes = %Hex(&frame), "wrote");
        self.transport
            .expect_reply(roverhat_protocol::frame::RESPONSE_FRAME_LEN);
        loop {
            let n = self.transport.read(&mut self.buf, deadline).map_err(io)?;
            if n == 0 {
                self.sync_stats(stats);
                return Ok(None);
            }
            let at = Instant::now();
            let mut rest = self.buf.get(..n).unwrap_or(&[]);
            tracing::trace!(bytes = %Hex(rest), "read");
            while !rest.is_empty() {
                match self.acc.feed(rest) {
                    Feed::Consumed => rest = &[],
                    Feed::Dropped { rest: r, .. } => {
                        clean = false;
                        rest = r;
                    }
                    Feed::Frame { frame, rest: r } => {
                        self.unanswered = self.unanswered.saturating_sub(1);
                        if frame.command_id == id {
                            // Whatever follows the answer is not ours.
                            stats.stale_bytes += r.len() as u64;
                            // A bad checksum came as `Dropped`; bytes
                            // skipped before a preamble come as no event.
                            self.quiet = clean
                                && self.unanswered == 0
                                && r.is_empty()
                                && self.acc.stats().skipped == skipped_before;
                            self.sync_stats(stats);
                            return Ok(Some(Answer {
                                code: frame.code,
                                sensors: Some(frame.sensors),
                                at,
                            }));
                        }
                        stats.stale_responses += 1;
                        clean = false;
                        rest = r;
                    }
                }
            }
            self.sync_stats(stats);
        }
    }
}

/// Bytes in hex for the `trace` log, formatted only when it is on.
struct Hex<'a>(&'a [u8]);

impl std::fmt::Display for Hex<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, b) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// Telemetry packets kept while a command is in flight over BLE (32 s of
/// notifications at the rate of D15).
const TELEMETRY_QUEUE: usize = 64;

pub(crate) struct BleSide {
    pub(crate) link: Box<dyn BleLink>,
    /// Unsolicited Data packets taken off the link and not yet paired, with
    /// the instant each arrived.
    pub(crate) telemetry: VecDeque<(Telemetry, Instant)>,
    /// One pairer for the link, shared by every way of reading telemetry,
    /// so a packet 1 taken by one and its packet 2 by another still pair.
    pub(crate) pairer: Pairer,
}

impl BleSide {
    /// Takes one notification; returns a Command Response if it is one.
    pub(crate) fn take(
        &mut self,
        value: &[u8],
        ch: Characteristic,
        stats: &mut LinkStats,
    ) -> Option<CommandResponse> {
        match ch {
            Characteristic::CommandResponse => match CommandResponse::parse(value) {
                Ok(r) => Some(r),
                Err(_) => {
                    stats.crc_drops += 1;
                    None
                }
            },
            Characteristic::UnsolicitedData => {
                match Telemetry::parse(value) {
                    Ok(t) => {
                        if self.telemetry.len() == TELEMETRY_QUEUE {
                            self.telemetry.pop_front();
                            stats.telemetry_unpaired += 1;
                        }
                        self.telemetry.push_back((t, Instant::now()));
                    }
                    Err(_) => stats.crc_drops += 1,
                }
                None
            }
        }
    }

    pub(crate) fn attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        deadline: Instant,
        stats: &mut LinkStats,
    ) -> Result<Option<Answer>, Error> {
        // Answers to earlier attempts still queued are stale.
        while let Some(n) = self.link.recv(Instant::now())? {
            if self.take(&n.value, n.characteristic, stats).is_some() {
                stats.stale_responses += 1;
            }
        }
        self.link.write_mailbox(mailbox)?;
        self.link.write_command(wire::command_write(id))?;
        loop {
            let Some(n) = self.link.recv(deadline)? else {
                return Ok(None);
            };
            if let Some(r) = self.take(&n.value, n.characteristic, stats) {
                if r.command_id == id {
                    return Ok(Some(Answer {
                        code: r.code,
                        sensors: None,
                        at: Instant::now(),
                    }));
                }
                stats.stale_responses += 1;
            }
        }
    }
}

pub(crate) enum Backend {
    Stream(StreamLink),
    Ble(BleSide),
}

impl Backend {
    pub(crate) fn attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        deadline: Instant,
        stats: &mut LinkStats,
    ) -> Result<Option<Answer>, Error> {
        match self {
            Backend::Stream(s) => s.attempt(id, mailbox, deadline, stats),
            Backend::Ble(b) => b.attempt(id, mailbox, deadline, stats),
        }
    }

    pub(crate) fn describe(&self) -> String {
        match self {
            Backend::Stream(s) => s.transport.describe(),
            Backend::Ble(b) => b.link.describe(),
        }
    }
}
