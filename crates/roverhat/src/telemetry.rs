//! Telemetry as an iterator of [`Reading`]s.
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
use std::time::{Duration, Instant};

use roverhat_protocol::ble::Telemetry;
use roverhat_protocol::command::Switch;
use roverhat_protocol::frame::SensorBlock;

use crate::client::{LinkKind, Rover};
use crate::reading::{Reading, Source};
use crate::Error;

/// Pairs BLE telemetry packets 1 and 2 by their index (D15).
///
/// A packet whose partner never comes (lost notification, index moved on)
/// is dropped and counted; a pair yields one reading.
///
/// ```
/// use roverhat::telemetry::Pairer;
/// use roverhat::protocol::ble::Telemetry;
///
/// let mut p = Pairer::default();
/// let imu = Telemetry::Imu { index: 9, accel: [1, 2, 3], gyro: [0; 3], tof_mm: 80 };
/// let cur = Telemetry::Currents { index: 9, currents: [0.5; 4] };
/// assert!(p.push(imu).is_none());
/// let (index, block) = p.push(cur).unwrap();
/// assert_eq!((index, block.tof_mm, block.currents[0]), (9, 80, 0.5));
/// ```
#[derive(Debug, Clone, Default)]
pub struct Pairer {
    imu: Option<(u8, [i16; 3], [i16; 3], u16)>,
    currents: Option<(u8, [f32; 4])>,
    unpaired: u64,
}

impl Pairer {
    /// Takes one packet; returns the index and the combined block when it
    /// completes a pair.
    pub fn push(&mut self, packet: Telemetry) -> Option<(u8, SensorBlock)> {
        match packet {
            Telemetry::Imu {
                index,
                accel,
                gyro,
                tof_mm,
            } => {
                if self.imu.replace((index, accel, gyro, tof_mm)).is_some() {
                    self.unpaired += 1;
                }
            }
            Telemetry::Currents { index, currents } => {
                if self.currents.replace((index, currents)).is_some() {
                    self.unpaired += 1;
                }
            }
        }
        match (self.imu, self.currents) {
            (Some((i, accel, gyro, tof_mm)), Some((j, currents))) if i == j => {
                self.imu = None;
                self.currents = None;
                Some((
                    i,
                    SensorBlock {
                        accel,
                        gyro,
                        tof_mm,
                        currents,
                    },
                ))
            }
            (Some(_), Some(_)) => {
                // Different intervals: keep the packet that just came.
                match packet {
                    Telemetry::Imu { .. } => self.currents = None,
                    Telemetry::Currents { .. } => self.imu = None,
                }
                self.unpaired += 1;
                None
            }
            _ => None,
        }
    }

    /// Packets dropped for want of a partner.
    #[must_use]
    pub fn unpaired(&self) -> u64 {
        self.unpaired
    }
}

/// Readings from a [`Rover`], one per `next`; see the [module docs](self).
#[derive(Debug)]
pub struct TelemetryStream<'r> {
    rover: &'r mut Rover,
    period: Duration,
    next_poll: Instant,
    pairer: Pairer,
    max_wait: Duration,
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
            pairer: Pairer::default(),
            max_wait: Duration::from_millis(2500),
            rover: self,
        })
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

    /// Packets dropped for want of a partner (BLE).
    #[must_use]
    pub fn unpaired(&self) -> u64 {
        self.pairer.unpaired()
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
        loop {
            let before = self.pairer.unpaired();
            let got = self.rover.next_ble_packet(deadline)?;
            let Some(packet) = got else {
                return Err(Error::NoTelemetry {
                    waited: start.elapsed(),
                });
            };
            let paired = self.pairer.push(packet);
            self.rover.stats_mut().telemetry_unpaired += self.pairer.unpaired() - before;
            if let Some((index, block)) = paired {
                return Ok(Reading::new(block, Source::Ble { index }));
            }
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
