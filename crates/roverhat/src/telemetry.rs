//! Telemetry as [`Reading`]s: a blocking iterator, or over BLE a
//! non-blocking poll.
//!
//! [`Rover::telemetry`] turns telemetry on and returns a
//! [`TelemetryStream`]. How readings come depends on the link:
//!
//! - over UART the board sends nothing unasked, so the stream polls with
//!   NOP at the chosen period and yields each answer's sensor block (D14);
//! - over BLE the board notifies once a second, packet 1 (IMU, TOF) then
//!   packet 2 (currents) with the same index (D15); the stream pairs them
//!   by index with a [`Pairer`] and ignores the period.
//!
//! The stream never ends on its own: each item is a reading or the error
//! that stopped one (a lost link, no telemetry in time). Use `take`, or
//! stop at the first error. [`TelemetryStream::rover`] gives the client
//! back between readings, for programs that react to what they read.
//!
//! A program with a loop of its own (a user interface that must not
//! block) takes BLE readings with [`Rover::poll_telemetry`] instead: it
//! sends nothing, hands out the next pair that has arrived, and waits no
//! longer than it is told. Notifications that arrive while a command waits
//! for its answer are kept for it (up to 64 packets, the oldest dropped
//! first), so sending commands between polls loses no reading. One pairer
//! per link serves both ways of reading.
//!
//! ```
//! use roverhat::{Rover, testing::FakeDevice};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let device = FakeDevice::new();
//! device.set_tof_mm(420);
//! let mut rover = Rover::new(device.transport());
//! for reading in rover.telemetry(Duration::from_millis(5))?.take(3) {
//!     let reading = reading?;
//!     assert!((reading.accel_mps2()[2] - 9.8).abs() < 0.1);
//! }
//! # Ok(())
//! # }
//! ```

use std::thread;
use std::time::{Duration, Instant, SystemTime};

use roverhat_protocol::command::Switch;
use roverhat_protocol::frame::SensorBlock;

use crate::client::{LinkKind, Rover};
use crate::reading::{Reading, Source};
use crate::Error;

pub use crate::pairer::Pairer;

/// Readings from a [`Rover`], one per `next`; see the [module docs](self).
#[derive(Debug)]
pub struct TelemetryStream<'r> {
    rover: &'r mut Rover,
    period: Duration,
    next_poll: Instant,
    /// The link pairer's count of unpaired packets when the stream began.
    unpaired_at_start: u64,
    max_wait: Duration,
}

/// A reading of a BLE pair whose last packet arrived at `at`.
fn ble_reading(index: u8, raw: SensorBlock, at: Instant) -> Reading {
    let ago = Instant::now().saturating_duration_since(at);
    let now = SystemTime::now();
    Reading {
        raw,
        at,
        time: now.checked_sub(ago).unwrap_or(now),
        source: Source::Ble { index },
    }
}

impl Rover {
    /// Turns telemetry on and returns a stream of readings: over UART one
    /// NOP poll every `period`; over BLE one reading per notification pair
    /// (about 1 Hz, D15; `period` is not used).
    ///
    /// # Errors
    /// Turning telemetry on failed.
    pub fn telemetry(&mut self, period: Duration) -> Result<TelemetryStream<'_>, Error> {
        self.set_telemetry(Switch::On)?;
        Ok(TelemetryStream {
            period,
            next_poll: Instant::now(),
            unpaired_at_start: self.ble_unpaired(),
            max_wait: Duration::from_millis(2500),
            rover: self,
        })
    }

    /// Over BLE: the next telemetry reading that has arrived, waiting at
    /// most `wait` for one; `Ok(None)` when none completed in that time.
    ///
    /// Nothing is sent: turn telemetry on first
    /// ([`set_telemetry`](Rover::set_telemetry)), and again after a
    /// reconnect (the board turns it off when the link drops). Packets
    /// are taken in the order they arrived, those kept while commands were
    /// in flight first, and paired by index (D15); a packet whose partner
    /// never came is dropped and counted in
    /// [`LinkStats::telemetry_unpaired`](crate::LinkStats::telemetry_unpaired).
    /// At most one reading comes back a call: call again until `None` to
    /// take everything that is there. `Duration::ZERO` never sleeps.
    ///
    /// A reading's [`at`](Reading::at) is when its last packet reached
    /// the host, which may be before this call.
    ///
    /// ```
    /// use std::time::Duration;
    /// use roverhat::testing::{FakeDevice, Timing};
    /// use roverhat::{Rover, Source, Switch};
    ///
    /// # fn main() -> Result<(), roverhat::Error> {
    /// // A fake that notifies every 40 ms instead of every second.
    /// let device = FakeDevice::with_timing(Timing {
    ///     telemetry_period: Duration::from_millis(40),
    ///     pair_gap: Duration::from_millis(10),
    ///     ..Timing::default()
    /// });
    /// let mut rover = Rover::over_ble(device.ble_link());
    /// rover.set_telemetry(Switch::On)?;
    /// // Nothing yet: the first pair comes one interval after telemetry is on.
    /// assert!(rover.poll_telemetry(Duration::ZERO)?.is_none());
    /// let reading = rover.poll_telemetry(Duration::from_millis(500))?.expect("a pair");
    /// assert_eq!(reading.source, Source::Ble { index: 0 });
    /// assert!((reading.accel_mps2()[2] - 9.8).abs() < 0.1);
    /// # Ok(())
    /// # }
    /// ```
    ///
    /// # Errors
    /// [`Error::Usage`] over UART, where readings come with the answers
    /// ([`Rover::read_sensors`], [`Rover::telemetry`]);
    /// [`Error::LinkLost`] once the link is down and what it had received
    /// has been handed out.
    pub fn poll_telemetry(&mut self, wait: Duration) -> Result<Option<Reading>, Error> {
        if self.link_kind() != LinkKind::Ble {
            return Err(Error::Usage(String::from(
                "over UART the sensors come with each answer: use Rover::read_sensors or \
                 Rover::telemetry",
            )));
        }
        let now = Instant::now();
        let deadline = now.checked_add(wait).unwrap_or(now);
        let Some((index, raw, at)) = self.next_ble_pair(deadline)? else {
            return Ok(None);
        };
        self.stats_mut().telemetry_readings += 1;
        let reading = ble_reading(index, raw, at);
        self.observe_reading(&reading);
        Ok(Some(reading))
    }
}

impl TelemetryStream<'_> {
    /// How long `next` waits for a BLE pair before yielding
    /// [`Error::NoTelemetry`] (default 2.5 s: two and a half intervals).
    #[must_use]
    pub fn max_wait(mut self, wait: Duration) -> Self {
        self.max_wait = wait;
        self
    }

    /// The client, to send commands between readings.
    pub fn rover(&mut self) -> &mut Rover {
        self.rover
    }

    /// Packets dropped for want of a partner since the stream began (BLE).
    #[must_use]
    pub fn unpaired(&self) -> u64 {
        self.rover
            .ble_unpaired()
            .saturating_sub(self.unpaired_at_start)
    }

    fn poll_uart(&mut self) -> Result<Reading, Error> {
        let now = Instant::now();
        if self.next_poll > now {
            thread::sleep(self.next_poll - now);
        }
        // A fixed rate; after a stall, start again from now.
        self.next_poll += self.period;
        let now = Instant::now();
        if self.next_poll + self.period < now {
            self.next_poll = now + self.period;
        }
        let reply = self.rover.nop()?;
        reply.reading.ok_or(Error::NoTelemetry {
            waited: reply.latency,
        })
    }

    fn wait_ble(&mut self) -> Result<Reading, Error> {
        let start = Instant::now();
        let deadline = start + self.max_wait;
        match self.rover.next_ble_pair(deadline)? {
            Some((index, raw, at)) => {
                let reading = ble_reading(index, raw, at);
                self.rover.observe_reading(&reading);
                Ok(reading)
            }
            None => Err(Error::NoTelemetry {
                waited: start.elapsed(),
            }),
        }
    }
}

impl Iterator for TelemetryStream<'_> {
    type Item = Result<Reading, Error>;

    fn next(&mut self) -> Option<Self::Item> {
        let r = match self.rover.link_kind() {
            LinkKind::Stream => self.poll_uart(),
            LinkKind::Ble => self.wait_ble(),
        };
        if r.is_ok() {
            self.rover.stats_mut().telemetry_readings += 1;
        }
        Some(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_protocol::ble::Telemetry;

    fn imu(index: u8) -> Telemetry {
        Telemetry::Imu {
            index,
            accel: [index.into(), 0, 0],
            gyro: [0; 3],
            tof_mm: 0,
        }
    }

    fn cur(index: u8) -> Telemetry {
        Telemetry::Currents {
            index,
            currents: [f32::from(index); 4],
        }
    }

    #[test]
    fn pairs_by_index_in_either_order() {
        let mut p = Pairer::default();
        assert!(p.push(cur(4)).is_none());
        let (i, b) = p.push(imu(4)).unwrap();
        assert_eq!((i, b.accel[0], b.currents[0]), (4, 4, 4.0));
        assert_eq!(p.unpaired(), 0);
    }

    #[test]
    fn lost_partner_is_dropped_and_counted() {
        let mut p = Pairer::default();
        assert!(p.push(imu(1)).is_none());
        // Packet 2 of interval 1 lost; interval 2 arrives.
        assert!(p.push(imu(2)).is_none());
        assert_eq!(p.unpaired(), 1);
        assert_eq!(p.push(cur(2)).unwrap().0, 2);
        // A currents packet of another interval than the held IMU packet.
        assert!(p.push(imu(3)).is_none());
        assert!(p.push(cur(4)).is_none());
        assert_eq!(p.unpaired(), 2);
        assert!(p.push(imu(4)).is_some());
    }

    #[test]
    fn index_wraps_255_to_0() {
        let mut p = Pairer::default();
        p.push(imu(255));
        assert_eq!(p.push(cur(255)).unwrap().0, 255);
        p.push(imu(0));
        assert_eq!(p.push(cur(0)).unwrap().0, 0);
    }
}
