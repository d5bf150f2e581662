//! Raw sensor values to physical units (D17).
//!
//! The LSM6DSOX runs at +/-8 g and +/-500 dps: one accelerometer LSB is
//! 0.244 mg, one gyroscope LSB is 17.5 mdps.
//!
//! ```
//! use roverhat_protocol::units;
//! assert!((units::accel_mg(4098) - 999.912).abs() < 1e-3);
//! assert!((units::gyro_mdps(-2) + 35.0).abs() < 1e-6);
//! ```

/// Milli-g per accelerometer LSB at +/-8 g.
pub const ACCEL_MG_PER_LSB: f32 = 0.244;
/// Milli-degrees per second per gyroscope LSB at +/-500 dps.
pub const GYRO_MDPS_PER_LSB: f32 = 17.5;
/// Standard gravity, m/s^2.
pub const STANDARD_GRAVITY: f32 = 9.806_65;

/// Accelerometer raw value to milli-g.
#[must_use]
pub fn accel_mg(raw: i16) -> f32 {
    f32::from(raw) * ACCEL_MG_PER_LSB
}

/// Accelerometer raw value to m/s^2.
#[must_use]
pub fn accel_mps2(raw: i16) -> f32 {
    accel_mg(raw) * 1e-3 * STANDARD_GRAVITY
}

/// Gyroscope raw value to milli-degrees per second.
#[must_use]
pub fn gyro_mdps(raw: i16) -> f32 {
    f32::from(raw) * GYRO_MDPS_PER_LSB
}

/// Gyroscope raw value to radians per second.
#[must_use]
pub fn gyro_rad_s(raw: i16) -> f32 {
    gyro_mdps(raw) * 1e-3 * (core::f32::consts::PI / 180.0)
}

/// Milli-g to the nearest accelerometer raw value, saturating at full scale.
#[must_use]
pub fn accel_raw_from_mg(mg: f32) -> i16 {
    saturate(mg / ACCEL_MG_PER_LSB)
}

/// Milli-degrees per second to the nearest gyroscope raw value, saturating.
#[must_use]
pub fn gyro_raw_from_mdps(mdps: f32) -> i16 {
    saturate(mdps / GYRO_MDPS_PER_LSB)
}

fn saturate(v: f32) -> i16 {
    // `as` from float saturates and maps NaN to 0.
    #[allow(clippy::cast_possible_truncation)]
    let r = if v >= 0.0 { v + 0.5 } else { v - 0.5 } as i16;
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d17_factors() {
        assert_eq!(accel_mg(1000), 244.0);
        assert_eq!(gyro_mdps(1000), 17_500.0);
        assert!((accel_mps2(4098) - 9.8057).abs() < 1e-3);
        assert!((gyro_rad_s(1000) - 0.305_433).abs() < 1e-5);
    }

    #[test]
    fn inverse_saturates() {
        assert_eq!(accel_raw_from_mg(1000.0), 4098);
        assert_eq!(accel_raw_from_mg(-1000.0), -4098);
        assert_eq!(accel_raw_from_mg(1e9), i16::MAX);
        assert_eq!(accel_raw_from_mg(-1e9), i16::MIN);
        assert_eq!(gyro_raw_from_mdps(f32::NAN), 0);
        assert_eq!(gyro_raw_from_mdps(17.5 * 3.0), 3);
    }
}
