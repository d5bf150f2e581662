//! A small LSM6DSOX register driver: the raw samples the core wants.
//!
//! The core takes raw int16 samples at ±8 g and ±500 dps (D17), so the
//! driver sets those ranges, 104 Hz output, block data update and address
//! auto-increment, and reads the six output words in one burst. Over any
//! `embedded-hal` 1.0 I2C bus (blocking: a burst is 13 bytes, about 0.4 ms
//! at 400 kHz).

use embedded_hal::i2c::I2c;
use roverhat_firmware::hal::ImuSample;

/// The address with SDO/SA0 low (Adafruit's and most breakouts').
pub const ADDRESS: u8 = 0x6A;
/// The address with SDO/SA0 high.
pub const ADDRESS_ALT: u8 = 0x6B;
/// What `WHO_AM_I` reads.
pub const WHO_AM_I_VALUE: u8 = 0x6C;

/// Register addresses.
pub mod reg {
    /// Identification.
    pub const WHO_AM_I: u8 = 0x0F;
    /// Accelerometer control: ODR and full scale.
    pub const CTRL1_XL: u8 = 0x10;
    /// Gyroscope control: ODR and full scale.
    pub const CTRL2_G: u8 = 0x11;
    /// Block data update, auto-increment, software reset.
    pub const CTRL3_C: u8 = 0x12;
    /// First output register (gyro X low byte); accel follows the gyro.
    pub const OUTX_L_G: u8 = 0x22;
}

/// 104 Hz, ±8 g (FS_XL = 0b11).
pub const CTRL1_XL_104HZ_8G: u8 = 0x4C;
/// 104 Hz, ±500 dps (FS_G = 0b01).
pub const CTRL2_G_104HZ_500DPS: u8 = 0x44;
/// Block data update and register address auto-increment.
pub const CTRL3_C_BDU_INC: u8 = 0x44;

/// Accelerometer sensitivity, mg per LSB, for the FS_XL bits of `CTRL1_XL`
/// (0b00 ±2 g, 0b01 ±16 g, 0b10 ±4 g, 0b11 ±8 g; datasheet table 2).
#[must_use]
pub fn accel_mg_per_lsb(ctrl1_xl: u8) -> f32 {
    match (ctrl1_xl >> 2) & 0b11 {
        0b00 => 0.061,
        0b01 => 0.488,
        0b10 => 0.122,
        _ => 0.244,
    }
}

/// Gyroscope sensitivity, mdps per LSB, for the FS_G bits of `CTRL2_G`
/// (0b00 ±250, 0b01 ±500, 0b10 ±1000, 0b11 ±2000 dps; FS_125 clear).
#[must_use]
pub fn gyro_mdps_per_lsb(ctrl2_g: u8) -> f32 {
    match (ctrl2_g >> 2) & 0b11 {
        0b00 => 8.75,
        0b01 => 17.5,
        0b10 => 35.0,
        _ => 70.0,
    }
}

/// Why the driver failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error<E> {
    /// The bus failed.
    Bus(E),
    /// `WHO_AM_I` read something else: not an LSM6DSOX.
    WrongId(u8),
}

/// The driver.
#[derive(Debug)]
pub struct Lsm6dsox {
    address: u8,
}

impl Lsm6dsox {
    /// Checks the chip at `address` and configures it.
    ///
    /// # Errors
    /// A bus error, or [`Error::WrongId`].
    pub fn init<B: I2c>(bus: &mut B, address: u8) -> Result<Lsm6dsox, Error<B::Error>> {
        let mut id = [0u8];
        bus.write_read(address, &[reg::WHO_AM_I], &mut id)
            .map_err(Error::Bus)?;
        let [id] = id;
        if id != WHO_AM_I_VALUE {
            return Err(Error::WrongId(id));
        }
        for (r, v) in [
            (reg::CTRL3_C, CTRL3_C_BDU_INC),
            (reg::CTRL1_XL, CTRL1_XL_104HZ_8G),
            (reg::CTRL2_G, CTRL2_G_104HZ_500DPS),
        ] {
            bus.write(address, &[r, v]).map_err(Error::Bus)?;
        }
        Ok(Lsm6dsox { address })
    }

    /// Reads the latest sample.
    ///
    /// # Errors
    /// A bus error.
    pub fn read<B: I2c>(&self, bus: &mut B) -> Result<ImuSample, Error<B::Error>> {
        let mut raw = [0u8; 12];
        bus.write_read(self.address, &[reg::OUTX_L_G], &mut raw)
            .map_err(Error::Bus)?;
        Ok(decode(&raw))
    }
}

/// The sample in the 12 output bytes from `OUTX_L_G` (gyro X, Y, Z, then
/// accel X, Y, Z, each little-endian).
#[must_use]
pub fn decode(raw: &[u8; 12]) -> ImuSample {
    let [g0, g1, g2, g3, g4, g5, a0, a1, a2, a3, a4, a5] = *raw;
    let w = |lo, hi| i16::from_le_bytes([lo, hi]);
    ImuSample {
        gyro: [w(g0, g1), w(g2, g3), w(g4, g5)],
        accel: [w(a0, a1), w(a2, a3), w(a4, a5)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal::i2c::{ErrorKind, ErrorType, Operation};
    use std::vec::Vec;

    /// A register file on a bus: writes set registers, a write-read reads
    /// from the register written with auto-increment.
    struct Chip {
        regs: [u8; 128],
        writes: Vec<(u8, u8)>,
    }

    impl ErrorType for Chip {
        type Error = ErrorKind;
    }

    impl I2c for Chip {
        fn transaction(&mut self, addr: u8, ops: &mut [Operation<'_>]) -> Result<(), ErrorKind> {
            if addr != ADDRESS {
                return Err(ErrorKind::NoAcknowledge(
                    embedded_hal::i2c::NoAcknowledgeSource::Address,
                ));
            }
            let mut at = 0usize;
            for op in ops {
                match op {
                    Operation::Write(w) => {
                        at = usize::from(w[0]);
                        for (i, v) in w[1..].iter().enumerate() {
                            self.regs[at + i] = *v;
                            self.writes.push((w[0] + i as u8, *v));
                        }
                    }
                    Operation::Read(r) => {
                        for (i, b) in r.iter_mut().enumerate() {
                            *b = self.regs[at + i];
                        }
                    }
                }
            }
            Ok(())
        }
    }

    fn chip() -> Chip {
        let mut regs = [0u8; 128];
        regs[usize::from(reg::WHO_AM_I)] = WHO_AM_I_VALUE;
        Chip {
            regs,
            writes: Vec::new(),
        }
    }

    #[test]
    fn configures_the_ranges_of_d17() {
        let mut c = chip();
        Lsm6dsox::init(&mut c, ADDRESS).unwrap();
        assert_eq!(c.regs[usize::from(reg::CTRL1_XL)] >> 4, 0b0100, "104 Hz");
        assert_eq!((c.regs[usize::from(reg::CTRL1_XL)] >> 2) & 3, 0b11, "±8 g");
        assert_eq!(
            (c.regs[usize::from(reg::CTRL2_G)] >> 2) & 3,
            0b01,
            "±500 dps"
        );
        assert_eq!(c.regs[usize::from(reg::CTRL3_C)] & 0x44, 0x44);
        // Block data update is set before the sensors start.
        assert_eq!(c.writes[0].0, reg::CTRL3_C);
    }

    #[test]
    fn the_configured_ranges_give_the_units_of_d17() {
        use roverhat_protocol::units::{ACCEL_MG_PER_LSB, GYRO_MDPS_PER_LSB};
        assert_eq!(accel_mg_per_lsb(CTRL1_XL_104HZ_8G), ACCEL_MG_PER_LSB);
        assert_eq!(gyro_mdps_per_lsb(CTRL2_G_104HZ_500DPS), GYRO_MDPS_PER_LSB);
        // The full scales hold ±8 g and ±500 dps.
        let g = f32::from(i16::MAX) * accel_mg_per_lsb(CTRL1_XL_104HZ_8G) / 1000.0;
        assert!((7.9..8.1).contains(&g), "{g}");
        let dps = f32::from(i16::MAX) * gyro_mdps_per_lsb(CTRL2_G_104HZ_500DPS) / 1000.0;
        assert!(dps >= 500.0, "{dps}");
        // +1 g lying flat reads about 4098.
        assert!((f32::from(4098i16) * ACCEL_MG_PER_LSB - 1000.0).abs() < 1.0);
    }

    #[test]
    fn wrong_chip_or_no_chip() {
        let mut c = chip();
        c.regs[usize::from(reg::WHO_AM_I)] = 0x69; // an LSM6DS3
        assert_eq!(
            Lsm6dsox::init(&mut c, ADDRESS).unwrap_err(),
            Error::WrongId(0x69)
        );
        assert!(matches!(
            Lsm6dsox::init(&mut chip(), ADDRESS_ALT),
            Err(Error::Bus(_))
        ));
    }

    #[test]
    fn reads_gyro_then_accel_little_endian() {
        let mut c = chip();
        let imu = Lsm6dsox::init(&mut c, ADDRESS).unwrap();
        // +1 g on Z at 0.244 mg/LSB is 4098; a gyro of -17.5 mdps is -1.
        let words: [i16; 6] = [-1, 2, 300, 10, -20, 4098];
        for (i, w) in words.iter().enumerate() {
            let at = usize::from(reg::OUTX_L_G) + 2 * i;
            c.regs[at..at + 2].copy_from_slice(&w.to_le_bytes());
        }
        let s = imu.read(&mut c).unwrap();
        assert_eq!(s.gyro, [-1, 2, 300]);
        assert_eq!(s.accel, [10, -20, 4098]);
    }
}
