//! The hardware the core reads, behind small fallible traits.
//!
//! Each trait follows the shape of `embedded-hal`: an [`ErrorType`] names the
//! driver's error, the error tells its [`ErrorKind`], a trait has one or two
//! required methods, and `&mut T` implements every trait `T` does, so a
//! driver can be lent to the core without giving it away.
//!
//! | trait | used for |
//! |---|---|
//! | [`Imu`] | raw LSM6DSOX sample at +/-8 g, +/-500 dps (D17) |
//! | [`Tof`] | TOF distance in mm; only called while MODI is enabled (D14) |
//! | [`CurrentSense`] | CSA gain per motor, 12-bit ADC code per motor (D16) |
//! | [`Nvm`] | byte-addressed non-volatile memory for the settings (D18) |
//!
//! A [`Board`] bundles the four; [`Parts`] is a ready-made one from four
//! drivers. The device owns its board and lends it back through
//! `Device::board` / `Device::board_mut`, which is how the simulator moves its
//! physics models between steps.
//!
//! Motors and LEDs are not read, only driven: they are outputs of the core
//! (`Output::Motors`, `Output::Leds`), not traits.
//!
//! # Current-sense model
//!
//! The ADC is 12 bits with a 3.3 V reference and the amplifier output sits at
//! mid-scale for zero current, so
//! `amps = (code - 2048) * (3.3 / 4096) / gain_V_per_A`. [`code_to_amps`]
//! applies that and clamps to the gain's full scale; [`amps_to_code`] is its
//! inverse for models of the ADC.
//!
//! ```
//! use roverhat_firmware::hal::{amps_to_code, code_to_amps};
//! use roverhat_protocol::command::CsaGain;
//!
//! assert_eq!(code_to_amps(2048, CsaGain::G2), 0.0);
//! assert_eq!(code_to_amps(0, CsaGain::G2), -0.825);
//! assert!((code_to_amps(4095, CsaGain::G2) - 0.825).abs() < 1e-3);
//! assert_eq!(amps_to_code(0.5, CsaGain::G1), 2669);
//! ```

use core::convert::Infallible;

use roverhat_protocol::command::{CsaGain, Motor};

/// What went wrong in a driver, in terms the core can act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The bus (I2C, SPI, ...) reported an error or no acknowledge.
    Bus,
    /// The device is not ready or not fitted.
    NotReady,
    /// An address or argument is outside what the device has.
    OutOfRange,
    /// Anything else.
    Other,
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ErrorKind::Bus => "bus error",
            ErrorKind::NotReady => "device not ready",
            ErrorKind::OutOfRange => "out of range",
            ErrorKind::Other => "driver error",
        })
    }
}

/// A driver error.
pub trait Error: core::fmt::Debug {
    /// The kind of error.
    fn kind(&self) -> ErrorKind;
}

impl Error for Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

/// Names a driver's error type.
pub trait ErrorType {
    /// The error the driver returns.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// One raw IMU sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ImuSample {
    /// Accelerometer X, Y, Z (0.244 mg per LSB at +/-8 g).
    pub accel: [i16; 3],
    /// Gyroscope X, Y, Z (17.5 mdps per LSB at +/-500 dps).
    pub gyro: [i16; 3],
}

/// The inertial measurement unit.
pub trait Imu: ErrorType {
    /// Reads the latest sample.
    ///
    /// # Errors
    /// The driver's error; the core then reports zeros.
    fn read(&mut self) -> Result<ImuSample, Self::Error>;
}

impl<T: Imu + ?Sized> Imu for &mut T {
    fn read(&mut self) -> Result<ImuSample, Self::Error> {
        T::read(self)
    }
}

/// The time-of-flight distance sensor on the MODI module.
pub trait Tof: ErrorType {
    /// Reads the distance in millimetres.
    ///
    /// # Errors
    /// The driver's error; the core then reports 0.
    fn read_mm(&mut self) -> Result<u16, Self::Error>;
}

impl<T: Tof + ?Sized> Tof for &mut T {
    fn read_mm(&mut self) -> Result<u16, Self::Error> {
        T::read_mm(self)
    }
}

/// Current sensing of the four motor channels.
pub trait CurrentSense: ErrorType {
    /// Sets the amplifier gain of `motor`'s channel.
    ///
    /// # Errors
    /// The driver's error; the core counts it and goes on.
    fn set_gain(&mut self, motor: Motor, gain: CsaGain) -> Result<(), Self::Error>;

    /// Reads the 12-bit ADC code (0..=4095) of `motor`'s channel.
    ///
    /// # Errors
    /// The driver's error; the core then reports 0 A.
    fn read_code(&mut self, motor: Motor) -> Result<u16, Self::Error>;
}

impl<T: CurrentSense + ?Sized> CurrentSense for &mut T {
    fn set_gain(&mut self, motor: Motor, gain: CsaGain) -> Result<(), Self::Error> {
        T::set_gain(self, motor, gain)
    }

    fn read_code(&mut self, motor: Motor) -> Result<u16, Self::Error> {
        T::read_code(self, motor)
    }
}

/// The most bytes the core hands to one [`Nvm::write`] call.
///
/// A power cut is modelled as falling between two calls: each call either
/// happens whole or not at all.
pub const NVM_WRITE_MAX: usize = 4;

/// Byte-addressed, rewritable non-volatile memory (EEPROM or FRAM semantics:
/// any byte can be written again without an erase).
///
/// The core writes at most [`NVM_WRITE_MAX`] bytes per call, at offsets
/// that are multiples of [`NVM_WRITE_MAX`], and reads every record back
/// after writing it; a write that fails or does not read back as written
/// makes the command answer `FAILURE` (D11).
///
/// # Split-phase stores
///
/// A write is durable when [`Nvm::write`] returns (an EEPROM, FRAM, or the
/// twin's flushed file), unless the store says otherwise through
/// [`Nvm::pending`]. A store that cannot write synchronously (flash that
/// must be erased first and is written in radio timeslots) keeps the bytes
/// in a write-back image, answers reads from it at once, commits the image
/// later as a whole (old image or new one after a power cut), and reports
/// `pending()` until that commit is done. The core then holds the power-on
/// reset that applies new settings until `pending()` is `false` (polled
/// every [`NVM_COMMIT_POLL_MS`](crate::NVM_COMMIT_POLL_MS), for at most
/// [`NVM_COMMIT_WAIT_MS`](crate::NVM_COMMIT_WAIT_MS)), so what a command's
/// `SUCCESS` announced is on the chip when it takes effect (D18).
pub trait Nvm: ErrorType {
    /// Size in bytes.
    fn capacity(&self) -> usize;

    /// Fills `buf` from `offset`.
    ///
    /// # Errors
    /// The driver's error, for example [`ErrorKind::OutOfRange`] past the end.
    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), Self::Error>;

    /// Writes `data` at `offset`.
    ///
    /// # Errors
    /// The driver's error, for example [`ErrorKind::OutOfRange`] past the end.
    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), Self::Error>;

    /// `true` while bytes already written are not yet durable (a
    /// split-phase store, see above). The default, for stores whose writes
    /// are durable on return, is `false`.
    fn pending(&self) -> bool {
        false
    }
}

impl<T: Nvm + ?Sized> Nvm for &mut T {
    fn capacity(&self) -> usize {
        T::capacity(self)
    }

    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), Self::Error> {
        T::read(self, offset, buf)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), Self::Error> {
        T::write(self, offset, data)
    }

    fn pending(&self) -> bool {
        T::pending(self)
    }
}

/// Everything the core reads from the board.
pub trait Board {
    /// The IMU driver.
    type Imu: Imu;
    /// The TOF driver.
    type Tof: Tof;
    /// The current-sense driver.
    type Current: CurrentSense;
    /// The NVM driver.
    type Nvm: Nvm;

    /// The IMU.
    fn imu(&mut self) -> &mut Self::Imu;
    /// The TOF sensor.
    fn tof(&mut self) -> &mut Self::Tof;
    /// The current sensing.
    fn current(&mut self) -> &mut Self::Current;
    /// The NVM.
    fn nvm(&mut self) -> &mut Self::Nvm;
}

impl<T: Board + ?Sized> Board for &mut T {
    type Imu = T::Imu;
    type Tof = T::Tof;
    type Current = T::Current;
    type Nvm = T::Nvm;

    fn imu(&mut self) -> &mut Self::Imu {
        T::imu(self)
    }
    fn tof(&mut self) -> &mut Self::Tof {
        T::tof(self)
    }
    fn current(&mut self) -> &mut Self::Current {
        T::current(self)
    }
    fn nvm(&mut self) -> &mut Self::Nvm {
        T::nvm(self)
    }
}

/// Sensors that always read the same plausible values: at rest, level,
/// TOF 250 mm, a small current on every channel. For examples, benchmarks
/// and bring-up, where the values do not matter but the calls must happen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Still;

impl Still {
    /// The IMU sample it reads: about +1 g on Z, a little rate noise.
    pub const SAMPLE: ImuSample = ImuSample {
        accel: [10, -20, 4096],
        gyro: [1, 2, 3],
    };
    /// The TOF distance it reads, in mm.
    pub const TOF_MM: u16 = 250;
    /// The current-sense code it reads (a little above mid-scale).
    pub const CODE: u16 = ADC_MID + 100;
}

impl ErrorType for Still {
    type Error = Infallible;
}

impl Imu for Still {
    fn read(&mut self) -> Result<ImuSample, Infallible> {
        Ok(Still::SAMPLE)
    }
}

impl Tof for Still {
    fn read_mm(&mut self) -> Result<u16, Infallible> {
        Ok(Still::TOF_MM)
    }
}

impl CurrentSense for Still {
    fn set_gain(&mut self, _: Motor, _: CsaGain) -> Result<(), Infallible> {
        Ok(())
    }

    fn read_code(&mut self, _: Motor) -> Result<u16, Infallible> {
        Ok(Still::CODE)
    }
}

/// A board of [`Still`] sensors and `N` bytes of RAM NVM.
pub type StillBoard<const N: usize> = Parts<Still, Still, Still, RamNvm<N>>;

impl<const N: usize> Parts<Still, Still, Still, RamNvm<N>> {
    /// [`Still`] sensors with erased RAM NVM.
    #[must_use]
    pub fn still() -> Self {
        Parts {
            imu: Still,
            tof: Still,
            current: Still,
            nvm: RamNvm::new(),
        }
    }
}

/// A [`Board`] made of four drivers, reachable as public fields.
#[derive(Debug, Clone, Default)]
pub struct Parts<I, T, C, N> {
    /// The IMU driver.
    pub imu: I,
    /// The TOF driver.
    pub tof: T,
    /// The current-sense driver.
    pub current: C,
    /// The NVM driver.
    pub nvm: N,
}

impl<I: Imu, T: Tof, C: CurrentSense, N: Nvm> Board for Parts<I, T, C, N> {
    type Imu = I;
    type Tof = T;
    type Current = C;
    type Nvm = N;

    fn imu(&mut self) -> &mut I {
        &mut self.imu
    }
    fn tof(&mut self) -> &mut T {
        &mut self.tof
    }
    fn current(&mut self) -> &mut C {
        &mut self.current
    }
    fn nvm(&mut self) -> &mut N {
        &mut self.nvm
    }
}

/// NVM held in RAM, `N` bytes, erased to `0xFF`.
///
/// A stand-in for an EEPROM in tests, examples and the simulator (which can
/// save [`RamNvm::as_bytes`] to a file and restore it with
/// [`RamNvm::from_bytes`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RamNvm<const N: usize> {
    bytes: [u8; N],
}

impl<const N: usize> Default for RamNvm<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> RamNvm<N> {
    /// Erased memory (every byte `0xFF`).
    #[must_use]
    pub const fn new() -> Self {
        RamNvm { bytes: [0xFF; N] }
    }

    /// Memory with the given contents.
    #[must_use]
    pub const fn from_bytes(bytes: [u8; N]) -> Self {
        RamNvm { bytes }
    }

    /// The contents.
    #[must_use]
    pub fn as_bytes(&self) -> &[u8; N] {
        &self.bytes
    }

    /// The contents, writable (to inject corruption).
    pub fn as_bytes_mut(&mut self) -> &mut [u8; N] {
        &mut self.bytes
    }
}

impl<const N: usize> ErrorType for RamNvm<N> {
    type Error = ErrorKind;
}

impl<const N: usize> Nvm for RamNvm<N> {
    fn capacity(&self) -> usize {
        N
    }

    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), ErrorKind> {
        let end = offset.checked_add(buf.len()).ok_or(ErrorKind::OutOfRange)?;
        let src = self.bytes.get(offset..end).ok_or(ErrorKind::OutOfRange)?;
        buf.copy_from_slice(src);
        Ok(())
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), ErrorKind> {
        let end = offset
            .checked_add(data.len())
            .ok_or(ErrorKind::OutOfRange)?;
        let dst = self
            .bytes
            .get_mut(offset..end)
            .ok_or(ErrorKind::OutOfRange)?;
        dst.copy_from_slice(data);
        Ok(())
    }
}

/// ADC reference voltage of the current sensing, volts.
pub const ADC_VREF: f32 = 3.3;
/// ADC code at zero current (mid-scale).
pub const ADC_MID: u16 = 2048;
/// Largest ADC code (12 bits).
pub const ADC_MAX: u16 = 4095;

const VOLTS_PER_CODE: f32 = ADC_VREF / 4096.0;

/// The current in amperes for ADC `code` at `gain`, clamped to the gain's
/// full scale (D16). Codes above [`ADC_MAX`] read as [`ADC_MAX`].
#[must_use]
pub fn code_to_amps(code: u16, gain: CsaGain) -> f32 {
    let code = f32::from(code.min(ADC_MAX));
    let amps = (code - f32::from(ADC_MID)) * VOLTS_PER_CODE / gain.volts_per_amp();
    let fs = gain.full_scale_amps();
    amps.clamp(-fs, fs)
}

/// The ADC code that `amps` produces at `gain` (nearest code, saturating at
/// 0 and [`ADC_MAX`]; NaN gives mid-scale).
#[must_use]
pub fn amps_to_code(amps: f32, gain: CsaGain) -> u16 {
    let v = f32::from(ADC_MID) + amps * gain.volts_per_amp() / VOLTS_PER_CODE;
    if v.is_nan() {
        return ADC_MID;
    }
    let v = v.clamp(0.0, f32::from(ADC_MAX));
    // In 0..=4095 after the clamp: the cast is exact after rounding.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let code = (v + 0.5) as u16;
    code.min(ADC_MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d16_full_scales() {
        for gain in CsaGain::ALL {
            let fs = gain.full_scale_amps();
            assert_eq!(code_to_amps(0, gain), -fs, "{gain:?}");
            let top = code_to_amps(ADC_MAX, gain);
            assert!(top > 0.999 * fs && top <= fs, "{gain:?} {top}");
            assert_eq!(code_to_amps(u16::MAX, gain), top);
            assert_eq!(code_to_amps(ADC_MID, gain), 0.0);
        }
    }

    #[test]
    fn amps_round_trip() {
        for gain in CsaGain::ALL {
            for code in [0u16, 1, 100, 2047, 2048, 2049, 3000, 4094, 4095] {
                assert_eq!(amps_to_code(code_to_amps(code, gain), gain), code);
            }
            assert_eq!(amps_to_code(1e9, gain), ADC_MAX);
            assert_eq!(amps_to_code(-1e9, gain), 0);
            assert_eq!(amps_to_code(f32::NAN, gain), ADC_MID);
        }
    }

    #[test]
    fn ram_nvm_bounds() {
        let mut nvm = RamNvm::<8>::new();
        assert_eq!(nvm.capacity(), 8);
        nvm.write(4, &[1, 2, 3, 4]).unwrap();
        let mut buf = [0; 4];
        nvm.read(4, &mut buf).unwrap();
        assert_eq!(buf, [1, 2, 3, 4]);
        assert_eq!(nvm.write(6, &[0; 4]), Err(ErrorKind::OutOfRange));
        assert_eq!(nvm.read(usize::MAX, &mut buf), Err(ErrorKind::OutOfRange));
        assert_eq!(nvm.as_bytes()[..4], [0xFF; 4]);
    }

    #[test]
    fn blanket_impl_for_mut_ref() {
        fn cap(mut n: impl Nvm) -> usize {
            let mut b = [0u8; 1];
            let _ = n.read(0, &mut b);
            n.capacity()
        }
        let mut nvm = RamNvm::<16>::new();
        assert_eq!(cap(&mut nvm), 16);
        assert_eq!(cap(nvm), 16);
    }
}
