//! Attempt timeouts that follow the measured round trip, for links whose
//! round trip is not known in advance (a serial-to-TCP bridge, a VPN, Wi-Fi).
//!
//! A serial port's round trip is fixed by the wire: 5.73 ms for a command
//! and its answer at 115200 baud (D23), so a fixed timeout of a few times
//! that ([`Config::timeout`](crate::Config::timeout), 50 ms) is right
//! there. Behind a bridge the answer may come tens of milliseconds later,
//! and a fixed 50 ms turns a slow link into a lossy one. Over such links
//! the client keeps an [`RtoEstimator`], computed the way TCP computes its
//! retransmission timeout (RFC 6298):
//!
//! - the first round trip `R` sets `SRTT = R` and `RTTVAR = R / 2`;
//! - each later one updates `RTTVAR = 3/4 RTTVAR + 1/4 |SRTT - R|`, then
//!   `SRTT = 7/8 SRTT + 1/8 R`;
//! - the timeout is `SRTT + max(G, 4 RTTVAR)`, no less than
//!   [`RtoConfig::min`] (the D23 wire time by default) and no more than
//!   [`RtoConfig::max`];
//! - before the first round trip it is [`RtoConfig::initial`] (generous);
//! - an attempt that times out doubles the timeout (up to the cap) until a
//!   round trip is measured again;
//! - the first answer after a timeout is not measured (Karn's rule): it may
//!   be the late answer to the attempt that timed out, which asked the same
//!   command id, and would make the round trip look short.
//!
//! `G` ([`RtoConfig::slack`], 200 ms by default, the least retransmission
//! timeout of Linux's own TCP) is the least margin kept
//! above the smoothed round trip. On a quiet link the deviation shrinks to
//! almost nothing, and a timeout that close to the mean would lose every
//! answer that one stall holds up: a busy Pi or host descheduling the
//! bridge or the client for tens of milliseconds, or a delayed TCP
//! acknowledgement (40 ms on Linux, up to 200 ms elsewhere). A generous
//! margin costs little over TCP, which loses no bytes itself: only an
//! answer the UART really lost waits the whole timeout.
//!
//! ```
//! use roverhat::rto::{RtoConfig, RtoEstimator};
//! use std::time::Duration;
//!
//! let mut rto = RtoEstimator::new(RtoConfig::default());
//! assert_eq!(rto.timeout(), Duration::from_secs(1)); // generous at first
//! for _ in 0..50 {
//!     rto.on_round_trip(Duration::from_millis(36));
//! }
//! let t = rto.timeout();
//! assert!(t >= Duration::from_millis(236) && t < Duration::from_millis(240), "{t:?}");
//! rto.on_timeout();
//! assert_eq!(rto.timeout(), 2 * t);
//! rto.on_round_trip(Duration::from_millis(1)); // maybe the late answer: skipped
//! assert_eq!(rto.timeout(), 2 * t);
//! ```

use std::time::Duration;

use roverhat_protocol::frame::{COMMAND_FRAME_LEN, RESPONSE_FRAME_LEN};

/// The time a command and its answer occupy a 115200-baud 8N1 wire
/// (27 + 39 bytes at 10 bits a byte, D23): 5.729 ms. No answer can come
/// sooner over a bridge to the board's UART.
pub const WIRE_ROUND_TRIP: Duration = Duration::from_nanos(
    ((COMMAND_FRAME_LEN + RESPONSE_FRAME_LEN) as u64) * 10 * 1_000_000_000 / 115_200,
);

/// The settings of an [`RtoEstimator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtoConfig {
    /// The timeout before any round trip was measured (default 1 s, as
    /// RFC 6298 starts).
    pub initial: Duration,
    /// The least timeout (default [`WIRE_ROUND_TRIP`], D23).
    pub min: Duration,
    /// The greatest timeout, after any backoff (default 1 s, so a dead
    /// link is reported within a few seconds even by a command sent three
    /// times).
    pub max: Duration,
    /// The least margin above the smoothed round trip (`G`, default 200 ms).
    pub slack: Duration,
}

impl Default for RtoConfig {
    fn default() -> Self {
        RtoConfig {
            initial: Duration::from_secs(1),
            min: WIRE_ROUND_TRIP,
            max: Duration::from_secs(1),
            slack: Duration::from_millis(200),
        }
    }
}

impl RtoConfig {
    /// Sets [`RtoConfig::initial`].
    #[must_use]
    pub fn initial(mut self, value: Duration) -> Self {
        self.initial = value;
        self
    }

    /// Sets [`RtoConfig::min`].
    #[must_use]
    pub fn min(mut self, value: Duration) -> Self {
        self.min = value;
        self
    }

    /// Sets [`RtoConfig::max`].
    #[must_use]
    pub fn max(mut self, value: Duration) -> Self {
        self.max = value;
        self
    }

    /// Sets [`RtoConfig::slack`].
    #[must_use]
    pub fn slack(mut self, value: Duration) -> Self {
        self.slack = value;
        self
    }

    /// `value` held between `min` and `max` (`max` wins if they cross).
    fn clamp(&self, value: Duration) -> Duration {
        value
            .max(self.min)
            .min(self.max.max(Duration::from_millis(1)))
    }
}

/// The smoothed round trip and its deviation, and the timeout they give;
/// see the [module docs](self).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtoEstimator {
    config: RtoConfig,
    /// `(SRTT, RTTVAR)` once a round trip was measured.
    smoothed: Option<(Duration, Duration)>,
    /// The timeout now, backoff included.
    timeout: Duration,
    /// An attempt timed out and no answer was taken since (Karn's rule).
    after_timeout: bool,
}

impl RtoEstimator {
    /// An estimator that has measured nothing yet.
    #[must_use]
    pub fn new(config: RtoConfig) -> RtoEstimator {
        RtoEstimator {
            timeout: config.clamp(config.initial),
            smoothed: None,
            after_timeout: false,
            config,
        }
    }

    /// The settings in use.
    #[must_use]
    pub fn config(&self) -> &RtoConfig {
        &self.config
    }

    /// How long the next attempt waits for its answer.
    #[must_use]
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// The smoothed round trip, once one was measured.
    #[must_use]
    pub fn srtt(&self) -> Option<Duration> {
        self.smoothed.map(|(s, _)| s)
    }

    /// The round-trip deviation, once one was measured.
    #[must_use]
    pub fn rttvar(&self) -> Option<Duration> {
        self.smoothed.map(|(_, v)| v)
    }

    /// Takes the round trip of an answered attempt. The first answer after
    /// a timeout is not measured (Karn's rule): the timeout stays where the
    /// backoff left it until the next answer.
    pub fn on_round_trip(&mut self, rtt: Duration) {
        if std::mem::take(&mut self.after_timeout) {
            return;
        }
        let (srtt, rttvar) = match self.smoothed {
            None => (rtt, rtt / 2),
            Some((srtt, rttvar)) => {
                let err = srtt.abs_diff(rtt);
                (
                    (srtt - srtt / 8).saturating_add(rtt / 8),
                    (rttvar - rttvar / 4).saturating_add(err / 4),
                )
            }
        };
        self.smoothed = Some((srtt, rttvar));
        let margin = self.config.slack.max(rttvar.saturating_mul(4));
        self.timeout = self.config.clamp(srtt.saturating_add(margin));
    }

    /// Takes an attempt that timed out: the next waits twice as long, up
    /// to [`RtoConfig::max`].
    pub fn on_timeout(&mut self) {
        self.timeout = self.config.clamp(self.timeout.saturating_mul(2));
        self.after_timeout = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn wire_round_trip_is_the_d23_figure() {
        // 66 bytes * 10 bits / 115200 baud = 5.729 ms (D23).
        assert_eq!(WIRE_ROUND_TRIP.as_micros(), 5729);
    }

    #[test]
    fn starts_generous_within_its_bounds() {
        let rto = RtoEstimator::new(RtoConfig::default());
        assert_eq!(rto.timeout(), ms(1000));
        assert_eq!(rto.srtt(), None);
        let capped = RtoEstimator::new(RtoConfig::default().initial(ms(5000)));
        assert_eq!(capped.timeout(), ms(1000));
        let floored = RtoEstimator::new(RtoConfig::default().initial(Duration::ZERO));
        assert_eq!(floored.timeout(), WIRE_ROUND_TRIP);
    }

    #[test]
    fn first_sample_sets_srtt_and_half_of_it_as_deviation() {
        let mut rto = RtoEstimator::new(RtoConfig::default());
        rto.on_round_trip(ms(100));
        assert_eq!(rto.srtt(), Some(ms(100)));
        assert_eq!(rto.rttvar(), Some(ms(50)));
        // 100 + max(200, 4 * 50)
        assert_eq!(rto.timeout(), ms(300));
        rto.on_round_trip(ms(300));
        // RTTVAR = 3/4 * 50 + 1/4 * 200 = 87.5; SRTT = 7/8 * 100 + 1/8 * 300 = 125.
        assert_eq!(rto.timeout(), ms(475));
    }

    #[test]
    fn later_samples_follow_rfc_6298() {
        let mut rto = RtoEstimator::new(RtoConfig::default());
        rto.on_round_trip(ms(80));
        rto.on_round_trip(ms(160));
        // RTTVAR = 3/4 * 40 + 1/4 * |80 - 160| = 50; SRTT = 7/8 * 80 + 1/8 * 160 = 90.
        assert_eq!(rto.rttvar(), Some(ms(50)));
        assert_eq!(rto.srtt(), Some(ms(90)));
        // 90 + max(200, 4 * 50)
        assert_eq!(rto.timeout(), ms(290));
    }

    #[test]
    fn a_steady_link_converges_to_srtt_plus_slack() {
        let mut rto = RtoEstimator::new(RtoConfig::default());
        for _ in 0..200 {
            rto.on_round_trip(ms(6));
        }
        assert_eq!(rto.srtt(), Some(ms(6)));
        let t = rto.timeout();
        assert!(t >= ms(206) && t < ms(207), "{t:?}");
    }

    #[test]
    fn floor_and_cap_hold() {
        let tight = RtoConfig::default().slack(Duration::ZERO);
        let mut rto = RtoEstimator::new(tight);
        for _ in 0..200 {
            rto.on_round_trip(Duration::from_micros(100));
        }
        assert_eq!(rto.timeout(), WIRE_ROUND_TRIP);
        rto.on_round_trip(ms(10_000));
        assert_eq!(rto.timeout(), ms(1000));
    }

    #[test]
    fn timeouts_back_off_until_a_round_trip_is_measured() {
        let mut rto = RtoEstimator::new(RtoConfig::default());
        for _ in 0..100 {
            rto.on_round_trip(ms(6));
        }
        let base = rto.timeout();
        rto.on_timeout();
        assert_eq!(rto.timeout(), base * 2);
        rto.on_timeout();
        assert_eq!(rto.timeout(), base * 4);
        for _ in 0..10 {
            rto.on_timeout();
        }
        assert_eq!(rto.timeout(), ms(1000));
        // The first answer after a timeout may be the late one: not measured.
        rto.on_round_trip(Duration::from_micros(10));
        assert_eq!(rto.timeout(), ms(1000));
        assert_eq!(rto.srtt(), Some(ms(6)));
        // The next brings the timeout back to the estimate.
        rto.on_round_trip(ms(6));
        assert!(rto.timeout() < ms(210), "{:?}", rto.timeout());
    }

    #[test]
    fn a_slower_link_is_followed_upward() {
        let mut rto = RtoEstimator::new(RtoConfig::default());
        for _ in 0..100 {
            rto.on_round_trip(ms(6));
        }
        // A bridge starts holding every answer 30 ms more.
        for _ in 0..100 {
            rto.on_round_trip(ms(36));
        }
        let t = rto.timeout();
        assert!(t > ms(235) && t < ms(240), "{t:?}");
    }

    #[test]
    fn crossed_bounds_do_not_panic() {
        let odd = RtoConfig::default().min(ms(500)).max(ms(100));
        let mut rto = RtoEstimator::new(odd);
        assert_eq!(rto.timeout(), ms(100));
        rto.on_round_trip(Duration::MAX);
        rto.on_round_trip(Duration::MAX);
        rto.on_timeout();
        rto.on_round_trip(Duration::ZERO);
        assert_eq!(rto.timeout(), ms(100));
    }
}
