//! The firmware's hardware, made of the physics plant and the NVM store.
//!
//! [`SimBoard`] is the [`Board`] the firmware core runs on inside the twin.
//! Its IMU, TOF sensor and current-sense ADC are all the one
//! [`Plant`]: a read samples the plant's state at the end of its last
//! integration step and draws fresh noise, exactly what
//! [`Plant::imu_raw`], [`Plant::tof_mm`] and [`Plant::read_csa_code`]
//! return. Setting a CSA gain sets it on the plant's amplifier model, so
//! the ADC codes saturate at the gain's full scale (D16) as the board's do.
//! The NVM is an [`Nvm`] (a file or memory).
//!
//! The plant's drivers never fail. NVM errors reach the firmware with the
//! [`ErrorKind`] of [`NvmError::kind`](hal::Error::kind): a settings write
//! that fails answers `FAILURE` (D11).
//!
//! The board does not move the plant in time: whoever calls the firmware
//! first advances the plant to the firmware's `now` ([`crate::twin::Twin`]
//! does).
//!
//! ```
//! use roverhat_firmware::hal::{Board, Imu};
//! use roverhat_sim::board::SimBoard;
//! use roverhat_sim::nvm::{MemNvm, Nvm};
//! use roverhat_sim::physics::{Plant, PlantConfig};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let plant = Plant::new(PlantConfig::default())?;
//! let mut board = SimBoard::new(plant, Nvm::Memory(MemNvm::new(4096)));
//! let sample = board.imu().read()?;
//! // At rest and level: about +1 g on Z (0.244 mg per LSB).
//! assert!((3900..4300).contains(&sample.accel[2]));
//! # Ok(())
//! # }
//! ```

use core::convert::Infallible;

use roverhat_firmware::hal::{self, Board, ErrorKind, ImuSample};
use roverhat_protocol::command::{CsaGain, Motor};

use crate::nvm::{Nvm, NvmError};
use crate::physics::Plant;

/// The twin's board: the plant behind the sensor traits, and the NVM.
#[derive(Debug)]
pub struct SimBoard {
    /// The physical rover the sensors measure.
    pub plant: Plant,
    /// The settings memory.
    pub nvm: Nvm,
}

impl SimBoard {
    /// A board over `plant` and `nvm`.
    #[must_use]
    pub fn new(plant: Plant, nvm: Nvm) -> SimBoard {
        SimBoard { plant, nvm }
    }
}

impl Board for SimBoard {
    type Imu = Plant;
    type Tof = Plant;
    type Current = Plant;
    type Nvm = Nvm;

    fn imu(&mut self) -> &mut Plant {
        &mut self.plant
    }
    fn tof(&mut self) -> &mut Plant {
        &mut self.plant
    }
    fn current(&mut self) -> &mut Plant {
        &mut self.plant
    }
    fn nvm(&mut self) -> &mut Nvm {
        &mut self.nvm
    }
}

impl hal::ErrorType for Plant {
    type Error = Infallible;
}

impl hal::Imu for Plant {
    fn read(&mut self) -> Result<ImuSample, Infallible> {
        let raw = self.imu_raw();
        Ok(ImuSample {
            accel: raw.accel,
            gyro: raw.gyro,
        })
    }
}

impl hal::Tof for Plant {
    fn read_mm(&mut self) -> Result<u16, Infallible> {
        Ok(self.tof_mm())
    }
}

impl hal::CurrentSense for Plant {
    fn set_gain(&mut self, motor: Motor, gain: CsaGain) -> Result<(), Infallible> {
        self.set_csa_gain(motor, gain);
        Ok(())
    }

    fn read_code(&mut self, motor: Motor) -> Result<u16, Infallible> {
        Ok(self.read_csa_code(motor))
    }
}

impl hal::Error for NvmError {
    fn kind(&self) -> ErrorKind {
        match self {
            NvmError::OutOfRange { .. } => ErrorKind::OutOfRange,
            NvmError::Io { .. } => ErrorKind::Bus,
            _ => ErrorKind::Other,
        }
    }
}

impl hal::ErrorType for Nvm {
    type Error = NvmError;
}

impl hal::Nvm for Nvm {
    fn capacity(&self) -> usize {
        Nvm::capacity(self)
    }

    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), NvmError> {
        Nvm::read(self, offset, buf)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), NvmError> {
        Nvm::write(self, offset, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nvm::MemNvm;
    use crate::physics::PlantConfig;
    use hal::{CurrentSense, Nvm as _, Tof, ADC_MID};

    fn board() -> SimBoard {
        SimBoard::new(
            Plant::new(PlantConfig::default()).unwrap(),
            Nvm::Memory(MemNvm::new(256)),
        )
    }

    #[test]
    fn sensors_read_the_plant() {
        let mut b = board();
        let mm = b.tof().read_mm().unwrap();
        // Centre of the 3 m arena, facing +x: about 1.5 m minus the offset.
        assert!((1200..1600).contains(&mm), "{mm}");
        let code = b.current().read_code(Motor::M1).unwrap();
        assert!(code.abs_diff(ADC_MID) < 10, "{code}");
        b.current().set_gain(Motor::M2, CsaGain::G0_25).unwrap();
        assert_eq!(b.plant.csa_gain(Motor::M2), CsaGain::G0_25);
    }

    #[test]
    fn nvm_errors_have_kinds() {
        let mut b = board();
        assert_eq!(b.nvm().capacity(), 256);
        let e = b.nvm().write(254, &[0; 4]).unwrap_err();
        assert_eq!(hal::Error::kind(&e), ErrorKind::OutOfRange);
        b.nvm().write(4, &[1, 2]).unwrap();
        let mut buf = [0; 3];
        b.nvm().read(3, &mut buf).unwrap();
        assert_eq!(buf, [0xFF, 1, 2]);
    }
}
