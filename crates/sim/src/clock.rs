//! Virtual time, and how fast it runs against the wall clock.
//!
//! The twin lives on virtual time: microseconds since the twin started,
//! a `u64` as the firmware core's `Instant` is. [`VirtualClock`] only moves
//! forward. A [`Pacer`] maps virtual time to real time for a [`Speed`]:
//! real time (`--speed real`, the default), `N` times real time
//! (`--speed N`), or as fast as the machine goes (`--speed max`), where
//! virtual time jumps straight to the next thing that happens.
//!
//! ```
//! use roverhat_sim::clock::Speed;
//!
//! assert_eq!("real".parse::<Speed>(), Ok(Speed::REAL_TIME));
//! assert_eq!("10".parse::<Speed>(), Ok(Speed::Factor(10.0)));
//! assert_eq!("max".parse::<Speed>(), Ok(Speed::Max));
//! assert!("0".parse::<Speed>().is_err());
//! ```

use std::fmt;
use std::str::FromStr;
use std::time::{Duration, Instant};

/// Virtual time, microseconds since the twin started.
pub type Micros = u64;

/// A clock that only moves forward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VirtualClock {
    now_us: Micros,
}

impl VirtualClock {
    /// A clock at time 0.
    #[must_use]
    pub fn new() -> VirtualClock {
        VirtualClock { now_us: 0 }
    }

    /// The current virtual time.
    #[must_use]
    pub fn now(&self) -> Micros {
        self.now_us
    }

    /// Moves to `t_us`; a time in the past leaves the clock where it is.
    pub fn advance_to(&mut self, t_us: Micros) {
        self.now_us = self.now_us.max(t_us);
    }

    /// Moves forward by `d` (saturating).
    pub fn advance_by(&mut self, d: Duration) {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        self.now_us = self.now_us.saturating_add(us);
    }
}

/// How fast virtual time runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// This many virtual seconds per real second (positive, finite).
    Factor(f64),
    /// As fast as possible: virtual time is not tied to real time.
    Max,
}

impl Speed {
    /// One virtual second per real second.
    pub const REAL_TIME: Speed = Speed::Factor(1.0);
    /// The largest factor accepted (beyond it, use `max`).
    pub const MAX_FACTOR: f64 = 1e6;
    /// The smallest factor accepted.
    pub const MIN_FACTOR: f64 = 1e-3;
}

impl Default for Speed {
    fn default() -> Speed {
        Speed::REAL_TIME
    }
}

impl fmt::Display for Speed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Speed::Factor(x) if *x == 1.0 => f.write_str("real"),
            Speed::Factor(x) => write!(f, "{x}"),
            Speed::Max => f.write_str("max"),
        }
    }
}

/// Why a `--speed` value was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SpeedError {
    /// Not `real`, `max` or a number.
    #[error("`{0}` is not a speed: use `real`, `max` or a factor such as 10 or 0.5")]
    NotASpeed(String),
    /// A number outside the accepted range.
    #[error("speed factor {0} is out of range: it must be from 0.001 to 1000000 (or `max`)")]
    OutOfRange(String),
}

impl FromStr for Speed {
    type Err = SpeedError;

    fn from_str(s: &str) -> Result<Speed, SpeedError> {
        let t = s.trim();
        match t.to_ascii_lowercase().as_str() {
            "real" | "realtime" | "real-time" => return Ok(Speed::REAL_TIME),
            "max" => return Ok(Speed::Max),
            _ => {}
        }
        let number = t.strip_suffix(['x', 'X']).unwrap_or(t);
        let x: f64 = number
            .parse()
            .map_err(|_| SpeedError::NotASpeed(s.to_owned()))?;
        if !(Speed::MIN_FACTOR..=Speed::MAX_FACTOR).contains(&x) {
            return Err(SpeedError::OutOfRange(s.to_owned()));
        }
        Ok(Speed::Factor(x))
    }
}

/// Ties virtual time to real time at a [`Speed`].
///
/// The pacer remembers one pair (real instant, virtual time) as its origin;
/// virtual time `t` is due at `origin_real + (t - origin_virtual) / factor`.
/// If the twin falls behind (the host machine is too slow for the factor),
/// [`Pacer::rebase`] lets it carry on from where it is instead of racing to
/// catch up.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    speed: Speed,
    origin_real: Instant,
    origin_virtual: Micros,
}

impl Pacer {
    /// A pacer whose origin is now (real) and `virtual_now`.
    #[must_use]
    pub fn new(speed: Speed, virtual_now: Micros) -> Pacer {
        Pacer {
            speed,
            origin_real: Instant::now(),
            origin_virtual: virtual_now,
        }
    }

    /// The speed.
    #[must_use]
    pub fn speed(&self) -> Speed {
        self.speed
    }

    /// Makes (now, `virtual_now`) the origin.
    pub fn rebase(&mut self, virtual_now: Micros) {
        self.origin_real = Instant::now();
        self.origin_virtual = virtual_now;
    }

    /// The real instant at which virtual time `t_us` is due; `None` at
    /// [`Speed::Max`].
    #[must_use]
    pub fn real_deadline(&self, t_us: Micros) -> Option<Instant> {
        match self.speed {
            Speed::Max => None,
            Speed::Factor(x) => {
                let dv = t_us.saturating_sub(self.origin_virtual);
                // Whole microseconds of virtual time; the division by a
                // factor within MIN..=MAX_FACTOR stays finite.
                let real = Duration::from_secs_f64(dv as f64 / 1e6 / x);
                self.origin_real.checked_add(real)
            }
        }
    }

    /// The virtual time the wall clock has reached; `None` at
    /// [`Speed::Max`], where virtual time follows the work instead.
    #[must_use]
    pub fn virtual_now(&self) -> Option<Micros> {
        match self.speed {
            Speed::Max => None,
            Speed::Factor(x) => {
                let real = self.origin_real.elapsed().as_secs_f64();
                // Non-negative and finite; saturates for absurd spans.
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let dv = (real * x * 1e6) as u64;
                Some(self.origin_virtual.saturating_add(dv))
            }
        }
    }

    /// How long to wait, from now, until virtual time `t_us` is due (zero
    /// if it is already, and always zero at [`Speed::Max`]).
    #[must_use]
    pub fn time_until(&self, t_us: Micros) -> Duration {
        self.real_deadline(t_us).map_or(Duration::ZERO, |d| {
            d.saturating_duration_since(Instant::now())
        })
    }

    /// How far behind the wall clock virtual time `t_us` is (zero if ahead
    /// or at [`Speed::Max`]).
    #[must_use]
    pub fn lag(&self, t_us: Micros) -> Duration {
        match self.real_deadline(t_us) {
            Some(d) => Instant::now().saturating_duration_since(d),
            None => Duration::ZERO,
        }
    }

    /// Sleeps until virtual time `t_us` is due, but for at most `cap`
    /// (so a serve loop stays responsive to signals and host input).
    pub fn sleep_until(&self, t_us: Micros, cap: Duration) {
        let d = self.time_until(t_us).min(cap);
        if !d.is_zero() {
            std::thread::sleep(d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_speeds() {
        let ok = [
            ("real", Speed::REAL_TIME),
            ("REAL", Speed::REAL_TIME),
            ("1", Speed::REAL_TIME),
            ("max", Speed::Max),
            ("10", Speed::Factor(10.0)),
            ("10x", Speed::Factor(10.0)),
            (" 0.5 ", Speed::Factor(0.5)),
            ("1e3", Speed::Factor(1000.0)),
        ];
        for (s, want) in ok {
            assert_eq!(s.parse::<Speed>(), Ok(want), "{s}");
        }
        let bad = [
            ("", "is not a speed"),
            ("fast", "is not a speed"),
            ("x", "is not a speed"),
            ("0", "out of range"),
            ("-2", "out of range"),
            ("inf", "out of range"),
            ("NaN", "out of range"),
            ("1e9", "out of range"),
        ];
        for (s, msg) in bad {
            let e = s.parse::<Speed>().unwrap_err().to_string();
            assert!(e.contains(msg), "{s}: {e}");
        }
        assert_eq!(Speed::REAL_TIME.to_string(), "real");
        assert_eq!(Speed::Factor(2.5).to_string(), "2.5");
        assert_eq!(Speed::Max.to_string(), "max");
    }

    #[test]
    fn clock_is_monotonic() {
        let mut c = VirtualClock::new();
        c.advance_to(100);
        c.advance_to(50);
        assert_eq!(c.now(), 100);
        c.advance_by(Duration::from_millis(2));
        assert_eq!(c.now(), 2100);
        c.advance_by(Duration::MAX);
        assert_eq!(c.now(), u64::MAX);
    }

    #[test]
    fn pacer_maps_virtual_to_real() {
        let p = Pacer::new(Speed::Factor(1000.0), 5_000);
        // One virtual second at 1000x is one real millisecond.
        let d = p.real_deadline(1_005_000).unwrap() - p.real_deadline(5_000).unwrap();
        assert_eq!(d, Duration::from_millis(1));
        assert!(p.time_until(0).is_zero());
        assert!(p.time_until(1_005_000) <= Duration::from_millis(1));
        let start = Instant::now();
        p.sleep_until(10_005_000, Duration::from_secs(1));
        let slept = start.elapsed();
        assert!(slept >= Duration::from_millis(9), "{slept:?}");
        assert!(slept < Duration::from_secs(1), "{slept:?}");
        let v = p.virtual_now().unwrap();
        assert!(v >= 10_005_000, "{v}");
        assert!(p.lag(5_000) >= Duration::from_millis(9));
    }

    #[test]
    fn max_speed_never_waits() {
        let mut p = Pacer::new(Speed::Max, 0);
        assert_eq!(p.real_deadline(u64::MAX), None);
        assert_eq!(p.virtual_now(), None);
        assert!(p.time_until(u64::MAX).is_zero());
        assert!(p.lag(0).is_zero());
        let start = Instant::now();
        p.sleep_until(u64::MAX, Duration::from_secs(10));
        assert!(start.elapsed() < Duration::from_secs(1));
        p.rebase(7);
        assert_eq!(p.speed(), Speed::Max);
    }

    #[test]
    fn cap_bounds_the_sleep() {
        let p = Pacer::new(Speed::REAL_TIME, 0);
        let start = Instant::now();
        p.sleep_until(3_600_000_000, Duration::from_millis(5));
        assert!(start.elapsed() < Duration::from_secs(1));
    }
}
