//! Link statistics kept by the client.
//!
//! [`LinkStats`] counts what happened on the link since the client was made
//! (or since [`Rover::reset_stats`](crate::Rover::reset_stats)): commands
//! sent, responses, timeouts, retries, junk thrown away, resets seen, and
//! a window of recent round-trip times from which [`Latency`] gives
//! percentiles. `rover ping` and the dashboard print these.

use std::collections::VecDeque;
use std::fmt;
use std::time::Duration;

/// How many recent latency samples are kept for percentiles.
pub const LATENCY_WINDOW: usize = 1024;

/// Round-trip times of answered commands.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Latency {
    window: VecDeque<Duration>,
    count: u64,
    total: Duration,
    max: Duration,
    min: Option<Duration>,
}

impl Latency {
    /// Adds one sample.
    pub fn record(&mut self, sample: Duration) {
        if self.window.len() == LATENCY_WINDOW {
            self.window.pop_front();
        }
        self.window.push_back(sample);
        self.count += 1;
        self.total = self.total.saturating_add(sample);
        self.max = self.max.max(sample);
        self.min = Some(self.min.map_or(sample, |m| m.min(sample)));
    }

    /// Number of samples ever recorded.
    #[must_use]
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0.0..=1.0) of the recent window, nearest rank;
    /// `None` without samples.
    #[must_use]
    pub fn percentile(&self, q: f64) -> Option<Duration> {
        if self.window.is_empty() {
            return None;
        }
        let mut sorted: Vec<Duration> = self.window.iter().copied().collect();
        sorted.sort_unstable();
        let q = q.clamp(0.0, 1.0);
        // Nearest rank: ceil(q * n), at least 1.
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let rank = ((q * sorted.len() as f64).ceil() as usize).max(1);
        sorted.get(rank - 1).copied()
    }

    /// Median of the recent window.
    #[must_use]
    pub fn p50(&self) -> Option<Duration> {
        self.percentile(0.5)
    }

    /// 99th percentile of the recent window.
    #[must_use]
    pub fn p99(&self) -> Option<Duration> {
        self.percentile(0.99)
    }

    /// Mean over all samples.
    #[must_use]
    pub fn mean(&self) -> Option<Duration> {
        let n = u32::try_from(self.count).ok().filter(|n| *n > 0)?;
        Some(self.total / n)
    }

    /// Largest sample ever recorded.
    #[must_use]
    pub fn max(&self) -> Option<Duration> {
        (self.count > 0).then_some(self.max)
    }

    /// Smallest sample ever recorded.
    #[must_use]
    pub fn min(&self) -> Option<Duration> {
        self.min
    }
}

/// Counters of one client's link.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct LinkStats {
    /// Command frames (or BLE command writes) sent, retries included.
    pub commands_sent: u64,
    /// Responses that matched the command awaited.
    pub responses: u64,
    /// Attempts that got no matching response in time.
    pub timeouts: u64,
    /// Attempts after the first one of a command (after a timeout or BUSY).
    pub retries: u64,
    /// Bytes thrown away: unread input before a command, partial frames,
    /// bytes outside any frame.
    pub stale_bytes: u64,
    /// Valid responses to another command id, thrown away.
    pub stale_responses: u64,
    /// Response frames dropped for a bad checksum (D3), or malformed BLE
    /// payloads.
    pub crc_drops: u64,
    /// `BUSY` answers received (each one waited out).
    pub busy: u64,
    /// Device resets the client knows happened (after System Reset, Set
    /// Peripheral State, Set CSA Gains, or a reset window seen as `BUSY`).
    pub resets_seen: u64,
    /// Telemetry readings produced (UART polls or BLE pairs).
    pub telemetry_readings: u64,
    /// BLE telemetry packets that found no partner with the same index.
    pub telemetry_unpaired: u64,
    /// Round-trip times of answered commands.
    pub latency: Latency,
}

impl LinkStats {
    /// Share of attempts that timed out, 0.0..=1.0.
    #[must_use]
    pub fn loss(&self) -> f64 {
        if self.commands_sent == 0 {
            return 0.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let r = self.timeouts as f64 / self.commands_sent as f64;
        r
    }
}

impl fmt::Display for LinkStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "sent {} answered {} timeouts {} retries {} busy {} resets {} stale bytes {} \
             stale responses {} crc drops {}",
            self.commands_sent,
            self.responses,
            self.timeouts,
            self.retries,
            self.busy,
            self.resets_seen,
            self.stale_bytes,
            self.stale_responses,
            self.crc_drops
        )?;
        if let (Some(p50), Some(p99)) = (self.latency.p50(), self.latency.p99()) {
            write!(f, " latency p50 {p50:?} p99 {p99:?}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_nearest_rank() {
        let mut l = Latency::default();
        assert_eq!(l.p50(), None);
        for ms in 1..=100 {
            l.record(Duration::from_millis(ms));
        }
        assert_eq!(l.p50(), Some(Duration::from_millis(50)));
        assert_eq!(l.p99(), Some(Duration::from_millis(99)));
        assert_eq!(l.percentile(1.0), Some(Duration::from_millis(100)));
        assert_eq!(l.percentile(0.0), Some(Duration::from_millis(1)));
        assert_eq!(l.max(), Some(Duration::from_millis(100)));
        assert_eq!(l.min(), Some(Duration::from_millis(1)));
        assert_eq!(l.mean(), Some(Duration::from_micros(50_500)));
    }

    #[test]
    fn window_is_bounded() {
        let mut l = Latency::default();
        for _ in 0..LATENCY_WINDOW {
            l.record(Duration::from_secs(1));
        }
        for _ in 0..LATENCY_WINDOW {
            l.record(Duration::from_millis(1));
        }
        assert_eq!(l.count(), 2 * LATENCY_WINDOW as u64);
        assert_eq!(l.p99(), Some(Duration::from_millis(1)));
        assert_eq!(l.max(), Some(Duration::from_secs(1)));
    }

    #[test]
    fn display_and_loss() {
        let mut s = LinkStats {
            commands_sent: 4,
            timeouts: 1,
            ..LinkStats::default()
        };
        assert_eq!(s.loss(), 0.25);
        s.latency.record(Duration::from_millis(6));
        let text = s.to_string();
        assert!(
            text.contains("timeouts 1") && text.contains("p99 6ms"),
            "{text}"
        );
    }
}
