//! Seeded fault injection on a link: bit errors, lost bytes, garbage.
//!
//! [`FaultLink`] wraps a link and, for each byte passing in the chosen
//! direction(s), independently:
//!
//! 1. inserts a random byte in front of it with probability
//!    `garbage-rate` (line noise that a UART took for a start bit);
//! 2. drops it with probability `drop-rate` (an overrun);
//! 3. otherwise flips each of its eight bits with probability
//!    `bit-error-rate`.
//!
//! Every decision comes from a [`SimRng`] seeded per direction, so a run is
//! repeatable, and every fault is counted ([`FaultStats`]) and logged
//! ([`FaultLink::take_events`]) for the trace.
//!
//! The options are given as a spec string, parsed by [`FaultSpec`]:
//!
//! ```
//! use roverhat_sim::link::fault::{Direction, FaultSpec};
//!
//! let spec: FaultSpec = "bit-error-rate=1e-4,drop-rate=0.001,direction=to-device".parse().unwrap();
//! assert_eq!(spec.bit_error_rate, 1e-4);
//! assert_eq!(spec.direction, Direction::ToDevice);
//! assert!("drop-rate=2".parse::<FaultSpec>().is_err());
//! ```

use std::fmt;
use std::io;
use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::ByteLink;
use crate::rng::{SimRng, Stream};

/// Which way faults apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Both directions (the default).
    #[default]
    Both,
    /// Host to device only.
    ToDevice,
    /// Device to host only.
    ToHost,
}

impl Direction {
    /// Whether faults apply to bytes going to the device.
    #[must_use]
    pub fn to_device(self) -> bool {
        matches!(self, Direction::Both | Direction::ToDevice)
    }

    /// Whether faults apply to bytes going to the host.
    #[must_use]
    pub fn to_host(self) -> bool {
        matches!(self, Direction::Both | Direction::ToHost)
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Direction::Both => "both",
            Direction::ToDevice => "to-device",
            Direction::ToHost => "to-host",
        })
    }
}

/// What a `--fault` spec string did wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FaultSpecError {
    /// Nothing was given.
    #[error("empty fault spec; expected e.g. bit-error-rate=1e-4,drop-rate=1e-3")]
    Empty,
    /// An item without `=`.
    #[error("`{0}` is not KEY=VALUE")]
    NotKeyValue(String),
    /// A key that is not one of the known ones.
    #[error(
        "unknown fault key `{0}`; known keys: bit-error-rate, drop-rate, garbage-rate, direction"
    )]
    UnknownKey(String),
    /// The same key twice.
    #[error("fault key `{0}` given twice")]
    Duplicate(String),
    /// A rate that is not a number in `[0, 1]`.
    #[error("{key}={value}: a rate must be a number from 0 to 1 (e.g. 1e-4)")]
    BadRate {
        /// The key.
        key: String,
        /// The value given.
        value: String,
    },
    /// A direction other than `both`, `to-device`, `to-host`.
    #[error("direction={0}: expected both, to-device or to-host")]
    BadDirection(String),
}

/// Fault rates and direction, from a `--fault` spec string.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FaultSpec {
    /// Probability that each bit is flipped.
    pub bit_error_rate: f64,
    /// Probability that each byte is lost.
    pub drop_rate: f64,
    /// Probability that a random byte is inserted before each byte.
    pub garbage_rate: f64,
    /// Which way faults apply.
    pub direction: Direction,
}

impl FaultSpec {
    /// Whether the spec does nothing.
    #[must_use]
    pub fn is_clean(&self) -> bool {
        self.bit_error_rate == 0.0 && self.drop_rate == 0.0 && self.garbage_rate == 0.0
    }
}

impl FromStr for FaultSpec {
    type Err = FaultSpecError;

    fn from_str(s: &str) -> Result<FaultSpec, FaultSpecError> {
        let mut spec = FaultSpec::default();
        let mut seen: Vec<&str> = Vec::new();
        let items: Vec<&str> = s
            .split(',')
            .map(str::trim)
            .filter(|i| !i.is_empty())
            .collect();
        if items.is_empty() {
            return Err(FaultSpecError::Empty);
        }
        for item in items {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| FaultSpecError::NotKeyValue(item.to_owned()))?;
            let (key, value) = (key.trim(), value.trim());
            let slot = match key {
                "bit-error-rate" | "ber" => &mut spec.bit_error_rate,
                "drop-rate" => &mut spec.drop_rate,
                "garbage-rate" => &mut spec.garbage_rate,
                "direction" => {
                    spec.direction = match value {
                        "both" => Direction::Both,
                        "to-device" | "host-to-device" | "rx" => Direction::ToDevice,
                        "to-host" | "device-to-host" | "tx" => Direction::ToHost,
                        _ => return Err(FaultSpecError::BadDirection(value.to_owned())),
                    };
                    if seen.contains(&"direction") {
                        return Err(FaultSpecError::Duplicate(key.to_owned()));
                    }
                    seen.push("direction");
                    continue;
                }
                _ => return Err(FaultSpecError::UnknownKey(key.to_owned())),
            };
            let canonical = if key == "ber" { "bit-error-rate" } else { key };
            if seen.contains(&canonical) {
                return Err(FaultSpecError::Duplicate(canonical.to_owned()));
            }
            seen.push(canonical);
            let rate: f64 = value.parse().map_err(|_| FaultSpecError::BadRate {
                key: key.to_owned(),
                value: value.to_owned(),
            })?;
            if !(0.0..=1.0).contains(&rate) {
                return Err(FaultSpecError::BadRate {
                    key: key.to_owned(),
                    value: value.to_owned(),
                });
            }
            *slot = rate;
        }
        Ok(spec)
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "bit-error-rate={},drop-rate={},garbage-rate={},direction={}",
            self.bit_error_rate, self.drop_rate, self.garbage_rate, self.direction
        )
    }
}

/// Which way a byte was going when it was hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Way {
    /// Host to device.
    ToDevice,
    /// Device to host.
    ToHost,
}

/// One fault that was injected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Fault {
    /// Bits of a byte were flipped.
    BitError {
        /// The byte as sent.
        original: u8,
        /// The byte as received.
        corrupted: u8,
    },
    /// A byte was lost.
    Drop {
        /// The lost byte.
        byte: u8,
    },
    /// A random byte was inserted.
    Garbage {
        /// The inserted byte.
        byte: u8,
    },
}

/// A fault with its time and direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FaultEvent {
    /// Virtual time, µs.
    pub t_us: u64,
    /// Which way the byte went.
    pub way: Way,
    /// What happened to it.
    pub fault: Fault,
}

/// Counts of one direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultStats {
    /// Bytes that passed the injector (before faults).
    pub bytes: u64,
    /// Bits flipped in total.
    pub bits_flipped: u64,
    /// Bytes with at least one flipped bit.
    pub bytes_corrupted: u64,
    /// Bytes dropped.
    pub dropped: u64,
    /// Garbage bytes inserted.
    pub inserted: u64,
}

/// Most events kept for [`FaultLink::take_events`] between two calls; the
/// counts stay exact beyond it.
pub const MAX_EVENTS: usize = 10_000;

#[derive(Debug)]
struct Injector {
    rng: SimRng,
    active: bool,
    stats: FaultStats,
}

impl Injector {
    fn apply(
        &mut self,
        spec: &FaultSpec,
        way: Way,
        now_us: u64,
        input: &[u8],
        out: &mut Vec<u8>,
        events: &mut Vec<FaultEvent>,
    ) {
        let mut log = |fault| {
            if events.len() < MAX_EVENTS {
                events.push(FaultEvent {
                    t_us: now_us,
                    way,
                    fault,
                });
            }
        };
        for &b in input {
            self.stats.bytes += 1;
            if !self.active {
                out.push(b);
                continue;
            }
            if self.rng.chance(spec.garbage_rate) {
                let g = self.rng.byte();
                self.stats.inserted += 1;
                out.push(g);
                log(Fault::Garbage { byte: g });
            }
            if self.rng.chance(spec.drop_rate) {
                self.stats.dropped += 1;
                log(Fault::Drop { byte: b });
                continue;
            }
            let mut c = b;
            if spec.bit_error_rate > 0.0 {
                for bit in 0..8 {
                    if self.rng.chance(spec.bit_error_rate) {
                        c ^= 1 << bit;
                        self.stats.bits_flipped += 1;
                    }
                }
            }
            if c != b {
                self.stats.bytes_corrupted += 1;
                log(Fault::BitError {
                    original: b,
                    corrupted: c,
                });
            }
            out.push(c);
        }
    }
}

/// A link with faults injected per a [`FaultSpec`].
#[derive(Debug)]
pub struct FaultLink<L> {
    inner: L,
    spec: FaultSpec,
    to_device: Injector,
    to_host: Injector,
    events: Vec<FaultEvent>,
    scratch: Vec<u8>,
}

impl<L: ByteLink> FaultLink<L> {
    /// Wraps `inner`; the fault decisions follow `seed`.
    #[must_use]
    pub fn new(inner: L, spec: FaultSpec, seed: u64) -> FaultLink<L> {
        let injector = |stream, active| Injector {
            rng: SimRng::new(seed, stream),
            active,
            stats: FaultStats::default(),
        };
        FaultLink {
            inner,
            spec,
            to_device: injector(Stream::FaultToDevice, spec.direction.to_device()),
            to_host: injector(Stream::FaultToHost, spec.direction.to_host()),
            events: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// The spec in force.
    #[must_use]
    pub fn spec(&self) -> &FaultSpec {
        &self.spec
    }

    /// What was done to bytes going to the device.
    #[must_use]
    pub fn stats_to_device(&self) -> FaultStats {
        self.to_device.stats
    }

    /// What was done to bytes going to the host.
    #[must_use]
    pub fn stats_to_host(&self) -> FaultStats {
        self.to_host.stats
    }

    /// The faults injected since the last call (at most [`MAX_EVENTS`]).
    pub fn take_events(&mut self) -> Vec<FaultEvent> {
        std::mem::take(&mut self.events)
    }

    /// The wrapped link.
    #[must_use]
    pub fn inner(&self) -> &L {
        &self.inner
    }

    /// The wrapped link, mutably.
    pub fn inner_mut(&mut self) -> &mut L {
        &mut self.inner
    }
}

impl<L: ByteLink> ByteLink for FaultLink<L> {
    fn recv(&mut self, now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        self.scratch.clear();
        self.inner.recv(now_us, &mut self.scratch)?;
        self.to_device.apply(
            &self.spec,
            Way::ToDevice,
            now_us,
            &self.scratch,
            out,
            &mut self.events,
        );
        Ok(())
    }

    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        self.scratch.clear();
        let mut faulty = std::mem::take(&mut self.scratch);
        self.to_host.apply(
            &self.spec,
            Way::ToHost,
            now_us,
            data,
            &mut faulty,
            &mut self.events,
        );
        let r = self.inner.send(now_us, &faulty);
        self.scratch = faulty;
        r
    }

    fn poll(&mut self, now_us: u64) -> io::Result<()> {
        self.inner.poll(now_us)
    }

    fn next_deadline(&self) -> Option<u64> {
        self.inner.next_deadline()
    }

    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        self.inner.wait_readable(timeout)
    }

    fn is_connected(&self) -> bool {
        self.inner.is_connected()
    }

    fn take_client_events(&mut self) -> Vec<super::ClientEvent> {
        self.inner.take_client_events()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::mem;

    fn spec(s: &str) -> FaultSpec {
        s.parse().unwrap()
    }

    #[test]
    fn parse_good_specs() {
        let s = spec("bit-error-rate=1e-4, drop-rate=0.01,garbage-rate=0");
        assert_eq!(s.bit_error_rate, 1e-4);
        assert_eq!(s.drop_rate, 0.01);
        assert_eq!(s.garbage_rate, 0.0);
        assert_eq!(s.direction, Direction::Both);
        assert_eq!(
            spec("drop-rate=1,direction=to-host").direction,
            Direction::ToHost
        );
        assert_eq!(spec("ber=0.5").bit_error_rate, 0.5);
        // Display round-trips.
        let s = spec("garbage-rate=0.25,direction=to-device");
        assert_eq!(s.to_string().parse::<FaultSpec>().unwrap(), s);
        assert!(spec("drop-rate=0").is_clean());
    }

    #[test]
    fn parse_errors_are_clear() {
        let cases = [
            ("", "empty"),
            (" , ", "empty"),
            ("drop-rate", "not KEY=VALUE"),
            ("loss=0.1", "unknown fault key `loss`"),
            ("drop-rate=abc", "drop-rate=abc: a rate must be a number"),
            ("drop-rate=1.5", "from 0 to 1"),
            ("drop-rate=-0.1", "from 0 to 1"),
            ("drop-rate=NaN", "from 0 to 1"),
            ("drop-rate=0.1,drop-rate=0.2", "given twice"),
            ("ber=0.1,bit-error-rate=0.2", "given twice"),
            ("direction=up", "expected both, to-device or to-host"),
            ("direction=both,direction=both", "given twice"),
        ];
        for (input, msg) in cases {
            let e = input.parse::<FaultSpec>().unwrap_err().to_string();
            assert!(e.contains(msg), "{input:?}: {e}");
        }
    }

    /// Sends `n` bytes each way through a fault link and returns it.
    fn run(spec: FaultSpec, n: usize, seed: u64) -> (FaultLink<mem::MemLink>, Vec<u8>, Vec<u8>) {
        let (dev, host) = mem::pair();
        let mut link = FaultLink::new(dev, spec, seed);
        let data: Vec<u8> = (0..n).map(|i| (i % 251) as u8).collect();
        host.write(&data);
        let mut at_device = Vec::new();
        link.recv(0, &mut at_device).unwrap();
        link.send(0, &data).unwrap();
        (link, at_device, host.read_all())
    }

    /// `count` is within 5 standard deviations of a binomial(n, p) mean.
    fn within_bounds(count: u64, n: u64, p: f64) {
        let mean = n as f64 * p;
        let sd = (n as f64 * p * (1.0 - p)).sqrt();
        assert!(
            (count as f64 - mean).abs() <= 5.0 * sd + 1.0,
            "{count} vs mean {mean} (sd {sd})"
        );
    }

    #[test]
    fn rates_are_statistically_right() {
        let n = 200_000;
        let s = spec("bit-error-rate=1e-3,drop-rate=0.01,garbage-rate=0.005");
        let (mut link, at_device, at_host) = run(s, n, 7);
        for st in [link.stats_to_device(), link.stats_to_host()] {
            assert_eq!(st.bytes, n as u64);
            within_bounds(st.dropped, n as u64, 0.01);
            within_bounds(st.inserted, n as u64, 0.005);
            // Bits of bytes that were not dropped.
            within_bounds(st.bits_flipped, 8 * (n as u64 - st.dropped), 1e-3);
            assert!(st.bytes_corrupted <= st.bits_flipped);
        }
        let d = link.stats_to_device();
        assert_eq!(at_device.len() as u64, d.bytes - d.dropped + d.inserted);
        let h = link.stats_to_host();
        assert_eq!(at_host.len() as u64, h.bytes - h.dropped + h.inserted);
        let total: u64 = [d, h]
            .iter()
            .map(|s| s.dropped + s.inserted + s.bytes_corrupted)
            .sum();
        let events = link.take_events();
        assert_eq!(events.len() as u64, total.min(MAX_EVENTS as u64));
        assert!(link.take_events().is_empty());
    }

    #[test]
    fn zero_rates_change_nothing() {
        let n = 100_000;
        let (mut link, at_device, at_host) = run(FaultSpec::default(), n, 1);
        let data: Vec<u8> = (0..n).map(|i| (i % 251) as u8).collect();
        assert_eq!(at_device, data);
        assert_eq!(at_host, data);
        let st = link.stats_to_device();
        assert_eq!((st.dropped, st.inserted, st.bits_flipped), (0, 0, 0));
        assert!(link.take_events().is_empty());
    }

    #[test]
    fn direction_limits_faults() {
        let n = 10_000;
        let (link, at_device, at_host) = run(spec("drop-rate=0.5,direction=to-host"), n, 3);
        assert_eq!(at_device.len(), n);
        assert!(at_host.len() < n);
        assert_eq!(link.stats_to_device().dropped, 0);
        let (link, at_device, at_host) = run(spec("drop-rate=0.5,direction=to-device"), n, 3);
        assert!(at_device.len() < n);
        assert_eq!(at_host.len(), n);
        assert_eq!(link.stats_to_host().dropped, 0);
    }

    #[test]
    fn same_seed_same_faults() {
        let s = spec("bit-error-rate=0.01,drop-rate=0.01,garbage-rate=0.01");
        let (_, a, b) = run(s, 5000, 9);
        let (_, c, d) = run(s, 5000, 9);
        let (_, e, _) = run(s, 5000, 10);
        assert_eq!((a.clone(), b), (c, d));
        assert_ne!(a, e);
    }

    #[test]
    fn events_describe_the_faults() {
        let (mut link, _, _) = run(spec("bit-error-rate=1,direction=to-device"), 3, 0);
        let ev = link.take_events();
        assert_eq!(ev.len(), 3);
        assert_eq!(
            ev[1],
            FaultEvent {
                t_us: 0,
                way: Way::ToDevice,
                fault: Fault::BitError {
                    original: 1,
                    corrupted: 0xFE
                }
            }
        );
    }
}
