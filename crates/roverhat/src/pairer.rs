//! Pairing BLE telemetry: packet 1 (IMU, TOF) and packet 2 (currents) of
//! one interval share an index (D15); [`Pairer`] joins them into one
//! sensor block. It knows nothing of links or clients: the client keeps
//! one per BLE link, and the telemetry readers take pairs from it.

use roverhat_protocol::ble::Telemetry;
use roverhat_protocol::frame::SensorBlock;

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
