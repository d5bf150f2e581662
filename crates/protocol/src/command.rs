//! Typed commands and their 20-byte mailbox encoding.
//!
//! Every command of the board is a variant of [`Command`]. Parameters use
//! types that can only hold valid values ([`Throttle`], [`Timeout`],
//! [`CsaGain`], ...), so a `Command` always encodes to a mailbox the device
//! accepts. [`Command::decode`] goes the other way and checks every field;
//! its error names the first bad field, which is what the firmware answers
//! `INV_PARAM` from (D6-D9).
//!
//! Unused mailbox bytes are encoded as zero and ignored when decoding (D2).
//!
//! ```
//! use roverhat_protocol::command::{Command, Timeout, TimedThrottle, Throttle};
//!
//! # fn main() -> Result<(), roverhat_protocol::Error> {
//! // Motor 2 at 100 % for 5 s, every other motor unchanged.
//! let mut motors = [TimedThrottle::UNCHANGED; 4];
//! motors[1] = TimedThrottle::new(Throttle::new(100)?, Timeout::millis(5000)?);
//! let mailbox = Command::SetAllFinite(motors).encode_mailbox();
//! assert_eq!(mailbox[..10], [0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0x64, 0x88, 0x13, 0x00, 0x00]);
//! # Ok(())
//! # }
//! ```

use crate::error::Error;
use crate::ids::CommandId;

/// Length of a command mailbox in bytes.
pub const MAILBOX_LEN: usize = 20;

/// The parameter bytes of a command.
pub type Mailbox = [u8; MAILBOX_LEN];

/// One of the four motor channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Motor {
    /// Motor 1 (left side in tank drive, D20).
    M1,
    /// Motor 2 (right side).
    M2,
    /// Motor 3 (left side).
    M3,
    /// Motor 4 (right side).
    M4,
}

impl Motor {
    /// All four motors in order.
    pub const ALL: [Motor; 4] = [Motor::M1, Motor::M2, Motor::M3, Motor::M4];

    /// Zero-based index (motor 1 is 0).
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Motor::M1 => 0,
            Motor::M2 => 1,
            Motor::M3 => 2,
            Motor::M4 => 3,
        }
    }

    /// The motor's number as printed on the board, 1..=4.
    #[must_use]
    pub fn number(self) -> u8 {
        match self {
            Motor::M1 => 1,
            Motor::M2 => 2,
            Motor::M3 => 3,
            Motor::M4 => 4,
        }
    }

    /// The motor numbered `n` (1..=4).
    ///
    /// # Errors
    /// [`Error::OutOfRange`] for any other number.
    pub fn from_number(n: i64) -> Result<Motor, Error> {
        match n {
            1 => Ok(Motor::M1),
            2 => Ok(Motor::M2),
            3 => Ok(Motor::M3),
            4 => Ok(Motor::M4),
            _ => Err(Error::OutOfRange {
                field: Field::MotorNumber,
                value: n,
            }),
        }
    }
}

/// A parameter of a command, as named in errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Field {
    /// A motor throttle (the motor, where known).
    Throttle(Option<Motor>),
    /// A motor timeout of Set All Motor Throttles (Finite).
    Timeout(Option<Motor>),
    /// The peripheral id of Set Peripheral State.
    PeripheralId,
    /// The peripheral state of Set Peripheral State.
    PeripheralState,
    /// A CSA gain code.
    CsaGain(Option<Motor>),
    /// The enable byte of Control Telemetry.
    Telemetry,
    /// A motor number.
    MotorNumber,
}

impl Field {
    /// The values the field allows, for error messages.
    #[must_use]
    pub fn range(self) -> &'static str {
        match self {
            Field::Throttle(_) => "-100..=100 (percent)",
            Field::Timeout(_) => "-1 (unchanged), 0 (indefinitely) or 1..=2147483647 ms",
            Field::PeripheralId => "0 (MODI)",
            Field::PeripheralState | Field::Telemetry => "0 (off) or 1 (on)",
            Field::CsaGain(_) => "0..=3 (0.25, 0.5, 1 or 2 V/A)",
            Field::MotorNumber => "1..=4",
        }
    }
}

impl core::fmt::Display for Field {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let (what, motor) = match self {
            Field::Throttle(m) => ("throttle", m),
            Field::Timeout(m) => ("timeout", m),
            Field::CsaGain(m) => ("CSA gain", m),
            Field::PeripheralId => return f.write_str("peripheral id"),
            Field::PeripheralState => return f.write_str("peripheral state"),
            Field::Telemetry => return f.write_str("telemetry enable"),
            Field::MotorNumber => return f.write_str("motor number"),
        };
        match motor {
            Some(m) => write!(f, "motor {} {what}", m.number()),
            None => f.write_str(what),
        }
    }
}

/// A motor throttle: signed percent, -100..=100 (D7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Throttle(i8);

impl Throttle {
    /// Stopped.
    pub const ZERO: Throttle = Throttle(0);
    /// Full forward.
    pub const MAX: Throttle = Throttle(100);
    /// Full reverse.
    pub const MIN: Throttle = Throttle(-100);

    /// A throttle of `percent`.
    ///
    /// # Errors
    /// [`Error::OutOfRange`] outside -100..=100.
    pub fn new(percent: i64) -> Result<Throttle, Error> {
        match i8::try_from(percent) {
            Ok(p) if (-100..=100).contains(&p) => Ok(Throttle(p)),
            _ => Err(Error::OutOfRange {
                field: Field::Throttle(None),
                value: percent,
            }),
        }
    }

    /// `percent` limited to -100..=100.
    #[must_use]
    pub fn saturating(percent: i64) -> Throttle {
        // The clamp makes the cast lossless.
        #[allow(clippy::cast_possible_truncation)]
        Throttle(percent.clamp(-100, 100) as i8)
    }

    /// The percentage.
    #[must_use]
    pub fn get(self) -> i8 {
        self.0
    }

    fn from_wire(byte: u8, field: Field, command: CommandId) -> Result<Throttle, Error> {
        let value = i8::from_le_bytes([byte]);
        if (-100..=100).contains(&value) {
            Ok(Throttle(value))
        } else {
            Err(Error::InvalidParam {
                command,
                field,
                value: i64::from(value),
            })
        }
    }

    fn to_wire(self) -> u8 {
        self.0.to_le_bytes()[0]
    }
}

/// Full deflection of a game-controller stick axis (int16, D20).
pub const STICK_FULL: i32 = 32767;

/// A stick value to a throttle by D20: a value `v` with `|v| <= dead_zone`
/// is 0, anything else `v * 100 / 32767`, truncated toward zero and clamped
/// to -100..=100.
///
/// ```
/// use roverhat_protocol::command::stick_throttle;
/// assert_eq!(stick_throttle(20, 20).get(), 0);
/// assert_eq!(stick_throttle(-21, 20).get(), 0); // -2100 / 32767 truncates to 0
/// assert_eq!(stick_throttle(16_384, 20).get(), 50);
/// assert_eq!(stick_throttle(-32_768, 0).get(), -100);
/// ```
#[must_use]
pub fn stick_throttle(value: i16, dead_zone: u16) -> Throttle {
    let v = i32::from(value);
    if v.unsigned_abs() <= u32::from(dead_zone) {
        return Throttle::ZERO;
    }
    // Integer division truncates toward zero, as D20 asks.
    Throttle::saturating(i64::from(v * 100 / STICK_FULL))
}

/// A finite timeout in milliseconds, 1..=2^31-1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Millis(u32);

impl Millis {
    /// The longest timeout the int32 wire field holds.
    pub const MAX: Millis = Millis(i32::MAX as u32);

    /// A timeout of `ms` milliseconds.
    ///
    /// # Errors
    /// [`Error::OutOfRange`] for 0 or more than 2^31-1.
    pub fn new(ms: u64) -> Result<Millis, Error> {
        match u32::try_from(ms) {
            Ok(v) if (1..=Millis::MAX.0).contains(&v) => Ok(Millis(v)),
            _ => Err(Error::OutOfRange {
                field: Field::Timeout(None),
                value: i64::try_from(ms).unwrap_or(i64::MAX),
            }),
        }
    }

    /// The number of milliseconds.
    #[must_use]
    pub fn get(self) -> u32 {
        self.0
    }
}

/// The per-motor timeout of Set All Motor Throttles (Finite) (D8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Timeout {
    /// Wire value -1: the motor is left exactly as it is.
    Unchanged,
    /// Wire value 0: the throttle holds until changed.
    Forever,
    /// The throttle holds for this long, then the motor stops.
    After(Millis),
}

impl Timeout {
    /// [`Timeout::After`] `ms` milliseconds.
    ///
    /// # Errors
    /// [`Error::OutOfRange`] for 0 or more than 2^31-1.
    pub fn millis(ms: u64) -> Result<Timeout, Error> {
        Millis::new(ms).map(Timeout::After)
    }

    /// The int32 wire value.
    #[must_use]
    pub fn to_wire(self) -> i32 {
        match self {
            Timeout::Unchanged => -1,
            Timeout::Forever => 0,
            // Millis holds at most i32::MAX.
            Timeout::After(ms) => i32::try_from(ms.0).unwrap_or(i32::MAX),
        }
    }

    /// From the int32 wire value; `None` below -1.
    #[must_use]
    pub fn from_wire(value: i32) -> Option<Timeout> {
        match value {
            -1 => Some(Timeout::Unchanged),
            0 => Some(Timeout::Forever),
            v => u32::try_from(v).ok().map(|v| Timeout::After(Millis(v))),
        }
    }
}

/// One motor's entry in Set All Motor Throttles (Finite).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TimedThrottle {
    /// The throttle; ignored (and decoded as zero) when the timeout is
    /// [`Timeout::Unchanged`].
    pub throttle: Throttle,
    /// How long the throttle holds.
    pub timeout: Timeout,
}

impl TimedThrottle {
    /// Leave the motor as it is (wire: throttle 0, timeout -1).
    pub const UNCHANGED: TimedThrottle = TimedThrottle {
        throttle: Throttle::ZERO,
        timeout: Timeout::Unchanged,
    };

    /// `throttle` for `timeout`.
    #[must_use]
    pub fn new(throttle: Throttle, timeout: Timeout) -> TimedThrottle {
        TimedThrottle { throttle, timeout }
    }
}

/// A current-sense amplifier gain (D16).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum CsaGain {
    /// Code 0: 0.25 V/A, full scale +/-6.6 A.
    G0_25,
    /// Code 1: 0.5 V/A, full scale +/-3.3 A.
    G0_5,
    /// Code 2: 1 V/A, full scale +/-1.65 A.
    G1,
    /// Code 3: 2 V/A, full scale +/-0.825 A (the default).
    #[default]
    G2,
}

impl CsaGain {
    /// All gains by code.
    pub const ALL: [CsaGain; 4] = [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2];

    /// The wire code, 0..=3.
    #[must_use]
    pub fn code(self) -> u8 {
        match self {
            CsaGain::G0_25 => 0,
            CsaGain::G0_5 => 1,
            CsaGain::G1 => 2,
            CsaGain::G2 => 3,
        }
    }

    /// The gain with wire code `code`.
    ///
    /// # Errors
    /// [`Error::OutOfRange`] above 3.
    pub fn from_code(code: u8) -> Result<CsaGain, Error> {
        match code {
            0 => Ok(CsaGain::G0_25),
            1 => Ok(CsaGain::G0_5),
            2 => Ok(CsaGain::G1),
            3 => Ok(CsaGain::G2),
            _ => Err(Error::OutOfRange {
                field: Field::CsaGain(None),
                value: i64::from(code),
            }),
        }
    }

    /// The amplifier gain in volts per ampere.
    #[must_use]
    pub fn volts_per_amp(self) -> f32 {
        match self {
            CsaGain::G0_25 => 0.25,
            CsaGain::G0_5 => 0.5,
            CsaGain::G1 => 1.0,
            CsaGain::G2 => 2.0,
        }
    }

    /// The largest current the channel can report at this gain, in amperes.
    #[must_use]
    pub fn full_scale_amps(self) -> f32 {
        match self {
            CsaGain::G0_25 => 6.6,
            CsaGain::G0_5 => 3.3,
            CsaGain::G1 => 1.65,
            CsaGain::G2 => 0.825,
        }
    }
}

/// Stick dead zones for the Central role (D20); default 20 each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DeadZones {
    /// Left stick X.
    pub left_x: u16,
    /// Left stick Y.
    pub left_y: u16,
    /// Right stick X.
    pub right_x: u16,
    /// Right stick Y.
    pub right_y: u16,
}

impl DeadZones {
    /// The factory setting: 20 on every axis.
    pub const DEFAULT: DeadZones = DeadZones {
        left_x: 20,
        left_y: 20,
        right_x: 20,
        right_y: 20,
    };
}

impl Default for DeadZones {
    fn default() -> Self {
        DeadZones::DEFAULT
    }
}

/// An optional peripheral of Set Peripheral State.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Peripheral {
    /// Id 0x00: the MODI module, which carries the TOF sensor.
    Modi,
}

/// On or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Switch {
    /// Wire value 0.
    #[default]
    Off,
    /// Wire value 1.
    On,
}

impl Switch {
    /// `true` for [`Switch::On`].
    #[must_use]
    pub fn is_on(self) -> bool {
        self == Switch::On
    }

    fn from_wire(byte: u8, field: Field, command: CommandId) -> Result<Switch, Error> {
        match byte {
            0 => Ok(Switch::Off),
            1 => Ok(Switch::On),
            v => Err(Error::InvalidParam {
                command,
                field,
                value: i64::from(v),
            }),
        }
    }

    fn to_wire(self) -> u8 {
        match self {
            Switch::Off => 0,
            Switch::On => 1,
        }
    }
}

impl From<bool> for Switch {
    fn from(on: bool) -> Self {
        if on {
            Switch::On
        } else {
            Switch::Off
        }
    }
}

/// A command of the board with its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// 0x0003: motor 1 throttle.
    SetMotor1(Throttle),
    /// 0x0004: motor 2 throttle.
    SetMotor2(Throttle),
    /// 0x0005: motor 1 and 2 throttles.
    SetMotors12([Throttle; 2]),
    /// 0x0007: stop every motor.
    KillAll,
    /// 0x000D: enable or disable a peripheral (stored; the device resets).
    SetPeripheralState {
        /// Which peripheral.
        peripheral: Peripheral,
        /// Its new state.
        state: Switch,
    },
    /// 0x0010: motor 3 throttle.
    SetMotor3(Throttle),
    /// 0x0011: motor 4 throttle.
    SetMotor4(Throttle),
    /// 0x0012: motor 3 and 4 throttles.
    SetMotors34([Throttle; 2]),
    /// 0x0013: all four throttles.
    SetAll([Throttle; 4]),
    /// 0x0014: all four throttles, each with a timeout (D8).
    SetAllFinite([TimedThrottle; 4]),
    /// 0x0015: power-on reset after 1 s.
    SystemReset,
    /// 0x0016: does nothing; polls the sensor block.
    Nop,
    /// 0x0017: stick dead zones (stored).
    SetDeadZones(DeadZones),
    /// 0x0018: CSA gains of motors 1..=4 (stored; the device resets).
    SetCsaGains([CsaGain; 4]),
    /// 0x0019: telemetry on or off.
    ControlTelemetry(Switch),
}

fn byte(mb: &Mailbox, i: usize) -> u8 {
    mb.get(i).copied().unwrap_or(0)
}

fn u16_at(mb: &Mailbox, i: usize) -> u16 {
    u16::from_le_bytes([byte(mb, i), byte(mb, i + 1)])
}

fn i32_at(mb: &Mailbox, i: usize) -> i32 {
    i32::from_le_bytes([
        byte(mb, i),
        byte(mb, i + 1),
        byte(mb, i + 2),
        byte(mb, i + 3),
    ])
}

fn put(mb: &mut Mailbox, at: usize, bytes: &[u8]) {
    if let Some(dst) = mb.get_mut(at..at + bytes.len()) {
        dst.copy_from_slice(bytes);
    }
}

impl Command {
    /// The command's id.
    #[must_use]
    pub fn id(&self) -> CommandId {
        match self {
            Command::SetMotor1(_) => CommandId::SetMotor1,
            Command::SetMotor2(_) => CommandId::SetMotor2,
            Command::SetMotors12(_) => CommandId::SetMotors12,
            Command::KillAll => CommandId::KillAll,
            Command::SetPeripheralState { .. } => CommandId::SetPeripheralState,
            Command::SetMotor3(_) => CommandId::SetMotor3,
            Command::SetMotor4(_) => CommandId::SetMotor4,
            Command::SetMotors34(_) => CommandId::SetMotors34,
            Command::SetAll(_) => CommandId::SetAll,
            Command::SetAllFinite(_) => CommandId::SetAllFinite,
            Command::SystemReset => CommandId::SystemReset,
            Command::Nop => CommandId::Nop,
            Command::SetDeadZones(_) => CommandId::SetDeadZones,
            Command::SetCsaGains(_) => CommandId::SetCsaGains,
            Command::ControlTelemetry(_) => CommandId::ControlTelemetry,
        }
    }

    /// The 20-byte mailbox for this command; unused bytes are zero.
    #[must_use]
    pub fn encode_mailbox(&self) -> Mailbox {
        let mut mb = [0u8; MAILBOX_LEN];
        match self {
            Command::SetMotor1(t)
            | Command::SetMotor2(t)
            | Command::SetMotor3(t)
            | Command::SetMotor4(t) => mb[0] = t.to_wire(),
            Command::SetMotors12([a, b]) | Command::SetMotors34([a, b]) => {
                mb[0] = a.to_wire();
                mb[1] = b.to_wire();
            }
            Command::SetAll(ts) => {
                for (i, t) in ts.iter().enumerate() {
                    put(&mut mb, i, &[t.to_wire()]);
                }
            }
            Command::SetAllFinite(ms) => {
                for (i, m) in ms.iter().enumerate() {
                    let throttle = match m.timeout {
                        Timeout::Unchanged => 0,
                        _ => m.throttle.to_wire(),
                    };
                    put(&mut mb, i * 5, &[throttle]);
                    put(&mut mb, i * 5 + 1, &m.timeout.to_wire().to_le_bytes());
                }
            }
            Command::SetPeripheralState { peripheral, state } => {
                mb[0] = match peripheral {
                    Peripheral::Modi => 0,
                };
                mb[1] = state.to_wire();
            }
            Command::SetDeadZones(dz) => {
                put(&mut mb, 0, &dz.left_x.to_le_bytes());
                put(&mut mb, 2, &dz.left_y.to_le_bytes());
                put(&mut mb, 4, &dz.right_x.to_le_bytes());
                put(&mut mb, 6, &dz.right_y.to_le_bytes());
            }
            Command::SetCsaGains(gs) => {
                for (i, g) in gs.iter().enumerate() {
                    put(&mut mb, i, &[g.code()]);
                }
            }
            Command::ControlTelemetry(s) => mb[0] = s.to_wire(),
            Command::KillAll | Command::SystemReset | Command::Nop => {}
        }
        mb
    }

    /// Decodes the command `id` with parameters `mailbox`, checking every
    /// field (D6-D9). Unused mailbox bytes are ignored (D2).
    ///
    /// # Errors
    /// [`Error::UnknownCommand`] for an id the board does not know (the
    /// device answers `INV_CMD`), [`Error::InvalidParam`] naming the first
    /// out-of-range field (the device answers `INV_PARAM`).
    pub fn decode(id: CommandId, mailbox: &Mailbox) -> Result<Command, Error> {
        let throttle = |i: usize, motor: Motor| {
            Throttle::from_wire(byte(mailbox, i), Field::Throttle(Some(motor)), id)
        };
        Ok(match id {
            CommandId::SetMotor1 => Command::SetMotor1(throttle(0, Motor::M1)?),
            CommandId::SetMotor2 => Command::SetMotor2(throttle(0, Motor::M2)?),
            CommandId::SetMotors12 => {
                Command::SetMotors12([throttle(0, Motor::M1)?, throttle(1, Motor::M2)?])
            }
            CommandId::KillAll => Command::KillAll,
            CommandId::SetPeripheralState => {
                let pid = byte(mailbox, 0);
                if pid != 0 {
                    return Err(Error::InvalidParam {
                        command: id,
                        field: Field::PeripheralId,
                        value: i64::from(pid),
                    });
                }
                Command::SetPeripheralState {
                    peripheral: Peripheral::Modi,
                    state: Switch::from_wire(byte(mailbox, 1), Field::PeripheralState, id)?,
                }
            }
            CommandId::SetMotor3 => Command::SetMotor3(throttle(0, Motor::M3)?),
            CommandId::SetMotor4 => Command::SetMotor4(throttle(0, Motor::M4)?),
            CommandId::SetMotors34 => {
                Command::SetMotors34([throttle(0, Motor::M3)?, throttle(1, Motor::M4)?])
            }
            CommandId::SetAll => Command::SetAll([
                throttle(0, Motor::M1)?,
                throttle(1, Motor::M2)?,
                throttle(2, Motor::M3)?,
                throttle(3, Motor::M4)?,
            ]),
            CommandId::SetAllFinite => {
                let mut out = [TimedThrottle::UNCHANGED; 4];
                for (slot, motor) in out.iter_mut().zip(Motor::ALL) {
                    let at = motor.index() * 5;
                    let raw = i32_at(mailbox, at + 1);
                    let timeout = Timeout::from_wire(raw).ok_or(Error::InvalidParam {
                        command: id,
                        field: Field::Timeout(Some(motor)),
                        value: i64::from(raw),
                    })?;
                    *slot = match timeout {
                        // D8: the throttle byte of an unchanged motor is ignored.
                        Timeout::Unchanged => TimedThrottle::UNCHANGED,
                        t => TimedThrottle::new(throttle(at, motor)?, t),
                    };
                }
                Command::SetAllFinite(out)
            }
            CommandId::SystemReset => Command::SystemReset,
            CommandId::Nop => Command::Nop,
            CommandId::SetDeadZones => Command::SetDeadZones(DeadZones {
                left_x: u16_at(mailbox, 0),
                left_y: u16_at(mailbox, 2),
                right_x: u16_at(mailbox, 4),
                right_y: u16_at(mailbox, 6),
            }),
            CommandId::SetCsaGains => {
                let mut gains = [CsaGain::G2; 4];
                for (slot, motor) in gains.iter_mut().zip(Motor::ALL) {
                    let code = byte(mailbox, motor.index());
                    *slot = CsaGain::from_code(code).map_err(|_| Error::InvalidParam {
                        command: id,
                        field: Field::CsaGain(Some(motor)),
                        value: i64::from(code),
                    })?;
                }
                Command::SetCsaGains(gains)
            }
            CommandId::ControlTelemetry => Command::ControlTelemetry(Switch::from_wire(
                byte(mailbox, 0),
                Field::Telemetry,
                id,
            )?),
            CommandId::Unknown(raw) => return Err(Error::UnknownCommand(raw)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mb(prefix: &[u8]) -> Mailbox {
        let mut m = [0u8; MAILBOX_LEN];
        m[..prefix.len()].copy_from_slice(prefix);
        m
    }

    #[test]
    fn throttle_range_per_d7() {
        assert!(Throttle::new(-100).is_ok());
        assert!(Throttle::new(100).is_ok());
        for bad in [-101, 101, 127, -128, 1000, i64::MIN] {
            assert!(matches!(
                Throttle::new(bad),
                Err(Error::OutOfRange { field: Field::Throttle(None), value }) if value == bad
            ));
        }
        assert_eq!(Throttle::saturating(250).get(), 100);
        assert_eq!(Throttle::saturating(-250).get(), -100);
    }

    #[test]
    fn bad_params_name_the_field() {
        // (command, mailbox, expected field, expected value)
        let cases: &[(CommandId, &[u8], Field, i64)] = &[
            (
                CommandId::SetMotor1,
                &[101],
                Field::Throttle(Some(Motor::M1)),
                101,
            ),
            (
                CommandId::SetMotor2,
                &[0x80],
                Field::Throttle(Some(Motor::M2)),
                -128,
            ),
            (
                CommandId::SetMotors12,
                &[0, 0x9B],
                Field::Throttle(Some(Motor::M2)),
                -101,
            ),
            (
                CommandId::SetMotor3,
                &[0x7F],
                Field::Throttle(Some(Motor::M3)),
                127,
            ),
            (
                CommandId::SetMotor4,
                &[0x65],
                Field::Throttle(Some(Motor::M4)),
                101,
            ),
            (
                CommandId::SetMotors34,
                &[0x65, 0],
                Field::Throttle(Some(Motor::M3)),
                101,
            ),
            (
                CommandId::SetAll,
                &[0, 0, 0, 0x65],
                Field::Throttle(Some(Motor::M4)),
                101,
            ),
            (
                CommandId::SetPeripheralState,
                &[1, 1],
                Field::PeripheralId,
                1,
            ),
            (
                CommandId::SetPeripheralState,
                &[0, 2],
                Field::PeripheralState,
                2,
            ),
            (
                CommandId::SetCsaGains,
                &[3, 3, 4, 3],
                Field::CsaGain(Some(Motor::M3)),
                4,
            ),
            (CommandId::ControlTelemetry, &[2], Field::Telemetry, 2),
            (
                CommandId::SetAllFinite,
                &[0, 0xFE, 0xFF, 0xFF, 0xFF],
                Field::Timeout(Some(Motor::M1)),
                -2,
            ),
            (
                CommandId::SetAllFinite,
                &[0, 0, 0, 0, 0, 0x65, 0x10, 0, 0, 0],
                Field::Throttle(Some(Motor::M2)),
                101,
            ),
            (
                CommandId::SetAllFinite,
                &[0; 16]
                    .iter()
                    .copied()
                    .chain([0, 0, 0, 0x80])
                    .collect::<std::vec::Vec<_>>(),
                Field::Timeout(Some(Motor::M4)),
                i64::from(i32::MIN),
            ),
        ];
        for (id, bytes, field, value) in cases {
            let err = Command::decode(*id, &mb(bytes)).unwrap_err();
            assert_eq!(
                err,
                Error::InvalidParam {
                    command: *id,
                    field: *field,
                    value: *value
                },
                "{id} {bytes:02X?}"
            );
        }
    }

    #[test]
    fn unchanged_motor_ignores_its_throttle_byte_d8() {
        // Throttle byte 0x7F (127, out of range) with timeout -1: ignored.
        let cmd = Command::decode(
            CommandId::SetAllFinite,
            &mb(&[0x7F, 0xFF, 0xFF, 0xFF, 0xFF]),
        )
        .unwrap();
        let Command::SetAllFinite(m) = cmd else {
            panic!("wrong variant")
        };
        assert_eq!(m[0], TimedThrottle::UNCHANGED);
        // Motors 2..4 have timeout 0: indefinitely at throttle 0.
        assert_eq!(m[1], TimedThrottle::new(Throttle::ZERO, Timeout::Forever));
    }

    #[test]
    fn longest_timeout() {
        let cmd = Command::decode(
            CommandId::SetAllFinite,
            &mb(&[0x10, 0xFF, 0xFF, 0xFF, 0x7F]),
        )
        .unwrap();
        let Command::SetAllFinite(m) = cmd else {
            panic!("wrong variant")
        };
        assert_eq!(m[0].timeout, Timeout::After(Millis::MAX));
        assert!(Timeout::millis(0).is_err());
        assert!(Timeout::millis(1 << 31).is_err());
        assert!(Timeout::millis((1 << 31) - 1).is_ok());
    }

    #[test]
    fn unused_bytes_ignored_d2() {
        let mut m = [0xAA; MAILBOX_LEN];
        m[0] = 1;
        assert_eq!(
            Command::decode(CommandId::ControlTelemetry, &m).unwrap(),
            Command::ControlTelemetry(Switch::On)
        );
        assert_eq!(Command::decode(CommandId::Nop, &m).unwrap(), Command::Nop);
        assert_eq!(
            Command::decode(CommandId::KillAll, &m).unwrap(),
            Command::KillAll
        );
    }

    #[test]
    fn unknown_id_per_d5() {
        assert_eq!(
            Command::decode(CommandId::Unknown(0x0042), &[0; 20]),
            Err(Error::UnknownCommand(0x0042))
        );
    }

    #[test]
    fn dead_zones_and_gains_layout() {
        let dz = DeadZones {
            left_x: 0x0102,
            left_y: 0x0304,
            right_x: 0xFFFF,
            right_y: 0,
        };
        assert_eq!(
            Command::SetDeadZones(dz).encode_mailbox()[..8],
            [0x02, 0x01, 0x04, 0x03, 0xFF, 0xFF, 0x00, 0x00]
        );
        let g = [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2];
        assert_eq!(Command::SetCsaGains(g).encode_mailbox()[..4], [0, 1, 2, 3]);
        assert_eq!(CsaGain::G2.full_scale_amps(), 0.825);
        assert_eq!(CsaGain::default(), CsaGain::G2);
    }

    #[test]
    fn field_messages() {
        let e = Error::InvalidParam {
            command: CommandId::SetMotor2,
            field: Field::Throttle(Some(Motor::M2)),
            value: 101,
        };
        assert_eq!(
            std::format!("{e}"),
            "invalid parameter for 0x0004 (Set Motor 2 Throttle): motor 2 throttle is 101 (allowed: -100..=100 (percent))"
        );
    }
}
