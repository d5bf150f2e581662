//! Sensor readings with units.
//!
//! A [`Reading`] is one sample of the board's sensors: the raw values as
//! they came off the wire (kept, so nothing is lost to rounding) and
//! accessors in engineering units (mg, mdps, mm) and SI units (m/s^2,
//! rad/s, m, A), using the factors of D17. Over UART a reading comes with
//! every response while telemetry is enabled (D14); over BLE it is a pair
//! of Unsolicited Data packets with the same index (D15).
//!
//! ```
//! use roverhat::{Reading, Source};
//! use roverhat::protocol::frame::SensorBlock;
//!
//! let raw = SensorBlock { accel: [0, 0, 4098], tof_mm: 250, ..SensorBlock::default() };
//! let r = Reading::new(raw, Source::Uart);
//! assert!((r.accel_mg()[2] - 999.9).abs() < 0.1);
//! assert!((r.accel_mps2()[2] - 9.806).abs() < 0.01);
//! assert_eq!(r.tof_m(), Some(0.25));
//! ```

use std::time::{Instant, SystemTime};

use roverhat_protocol::command::Motor;
use roverhat_protocol::frame::SensorBlock;
use roverhat_protocol::units;

/// Where a reading came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// The sensor block of a UART response frame.
    Uart,
    /// A pair of BLE Unsolicited Data packets with this index (D15).
    Ble {
        /// The packets' shared rolling index.
        index: u8,
    },
}

/// One sample of the board's sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// The values as received.
    pub raw: SensorBlock,
    /// When the host received it (monotonic clock).
    pub at: Instant,
    /// When the host received it (wall clock, for logs).
    pub time: SystemTime,
    /// Which link and packet it came from.
    pub source: Source,
}

impl Reading {
    /// A reading of `raw`, received now.
    #[must_use]
    pub fn new(raw: SensorBlock, source: Source) -> Reading {
        Reading {
            raw,
            at: Instant::now(),
            time: SystemTime::now(),
            source,
        }
    }

    /// Acceleration X, Y, Z in milli-g.
    #[must_use]
    pub fn accel_mg(&self) -> [f32; 3] {
        self.raw.accel.map(units::accel_mg)
    }

    /// Acceleration X, Y, Z in m/s^2.
    #[must_use]
    pub fn accel_mps2(&self) -> [f32; 3] {
        self.raw.accel.map(units::accel_mps2)
    }

    /// Angular rate X, Y, Z in milli-degrees per second.
    #[must_use]
    pub fn gyro_mdps(&self) -> [f32; 3] {
        self.raw.gyro.map(units::gyro_mdps)
    }

    /// Angular rate X, Y, Z in radians per second.
    #[must_use]
    pub fn gyro_rad_s(&self) -> [f32; 3] {
        self.raw.gyro.map(units::gyro_rad_s)
    }

    /// TOF distance in millimetres; zero while MODI is disabled (D14).
    #[must_use]
    pub fn tof_mm(&self) -> u16 {
        self.raw.tof_mm
    }

    /// TOF distance in metres, `None` when the sensor reports zero (MODI
    /// disabled or telemetry off).
    #[must_use]
    pub fn tof_m(&self) -> Option<f32> {
        (self.raw.tof_mm != 0).then(|| f32::from(self.raw.tof_mm) / 1000.0)
    }

    /// Motor 1..=4 currents in amperes, signed with the drive direction (D16).
    #[must_use]
    pub fn currents_a(&self) -> [f32; 4] {
        self.raw.currents
    }

    /// One motor's current in amperes.
    #[must_use]
    pub fn current_a(&self, motor: Motor) -> f32 {
        self.raw.currents.get(motor.index()).copied().unwrap_or(0.0)
    }

    /// Motor currents in milliamperes.
    #[must_use]
    pub fn currents_ma(&self) -> [f32; 4] {
        self.raw.currents.map(|a| a * 1000.0)
    }

    /// `true` when every field is zero, which is what the board sends while
    /// telemetry is disabled (D14).
    #[must_use]
    pub fn is_blank(&self) -> bool {
        self.raw == SensorBlock::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_per_d17() {
        let raw = SensorBlock {
            accel: [1000, -1000, 4098],
            gyro: [1000, 0, -2],
            tof_mm: 0,
            currents: [0.5, -0.25, 0.0, 0.825],
        };
        let r = Reading::new(raw, Source::Ble { index: 3 });
        assert_eq!(r.accel_mg()[0], 244.0);
        assert_eq!(r.gyro_mdps()[0], 17_500.0);
        assert!((r.gyro_rad_s()[0] - 0.305_433).abs() < 1e-5);
        assert_eq!(r.tof_m(), None);
        assert_eq!(r.current_a(Motor::M2), -0.25);
        assert_eq!(r.currents_ma()[3], 825.0);
        assert!(!r.is_blank());
        assert!(Reading::new(SensorBlock::default(), Source::Uart).is_blank());
    }
}
