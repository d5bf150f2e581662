//! The UART frames: 27-byte commands (host to board) and 39-byte responses
//! (board to host).
//!
//! Both start with the preamble `EF BE AD DE` (0xDEADBEEF little-endian) and
//! end with the XOR-8 of everything between preamble and checksum (D1).
//! All multi-byte fields are little-endian, currents are IEEE-754 binary32
//! (D2).
//!
//! ```text
//! command : EF BE AD DE | id (u16) | mailbox (20 bytes)          | crc
//!           0         3 | 4      5 | 6                        25 | 26
//! response: EF BE AD DE | id (u16) | code (u16) | sensors (30)   | crc
//!           0         3 | 4      5 | 6        7 | 8           37 | 38
//! ```
//!
//! [`CommandFrame`] and [`ResponseFrame`] are plain structs: `parse` checks
//! length, preamble and checksum, then reads fields; `to_bytes` / `emit`
//! write a frame with its checksum. No method panics on any input.

use crate::command::{Command, Mailbox, MAILBOX_LEN};
use crate::crc::xor8;
use crate::error::Error;
use crate::ids::{CommandId, ResponseCode};

/// The 4-byte preamble that starts every frame.
pub const PREAMBLE: [u8; 4] = [0xEF, 0xBE, 0xAD, 0xDE];
/// Length of a command frame.
pub const COMMAND_FRAME_LEN: usize = 27;
/// Length of a response frame.
pub const RESPONSE_FRAME_LEN: usize = 39;

mod field {
    use core::ops::Range;
    pub const PREAMBLE: Range<usize> = 0..4;
    pub const ID: Range<usize> = 4..6;
    pub const MAILBOX: Range<usize> = 6..26;
    pub const COMMAND_CRC: usize = 26;
    pub const CODE: Range<usize> = 6..8;
    pub const SENSORS: Range<usize> = 8..38;
    pub const RESPONSE_CRC: usize = 38;
}

/// Checks length, preamble and checksum of a frame of `N` bytes and returns
/// it as an array.
fn check<const N: usize>(bytes: &[u8]) -> Result<&[u8; N], Error> {
    let frame: &[u8; N] = bytes.try_into().map_err(|_| Error::Length {
        expected: N,
        actual: bytes.len(),
    })?;
    if frame.get(field::PREAMBLE) != Some(&PREAMBLE[..]) {
        return Err(Error::Preamble);
    }
    let (body, crc) = match frame.get(4..) {
        Some([body @ .., crc]) => (body, *crc),
        _ => return Err(Error::Preamble),
    };
    let computed = xor8(body);
    if computed != crc {
        return Err(Error::Crc {
            computed,
            received: crc,
        });
    }
    Ok(frame)
}

pub(crate) fn u16_at(bytes: &[u8], i: usize) -> u16 {
    match bytes.get(i..i + 2) {
        Some(&[a, b]) => u16::from_le_bytes([a, b]),
        _ => 0,
    }
}

pub(crate) fn i16_at(bytes: &[u8], i: usize) -> i16 {
    match bytes.get(i..i + 2) {
        Some(&[a, b]) => i16::from_le_bytes([a, b]),
        _ => 0,
    }
}

pub(crate) fn f32_at(bytes: &[u8], i: usize) -> f32 {
    match bytes.get(i..i + 4) {
        Some(&[a, b, c, d]) => f32::from_le_bytes([a, b, c, d]),
        _ => 0.0,
    }
}

fn put(out: &mut [u8], at: usize, bytes: &[u8]) {
    if let Some(dst) = out.get_mut(at..at + bytes.len()) {
        dst.copy_from_slice(bytes);
    }
}

/// A command frame: the command id and its raw mailbox.
///
/// The mailbox is kept raw so that any id and any parameter bytes can be
/// sent (`rover raw`) and so that the firmware can answer `INV_CMD` or
/// `INV_PARAM` for what it receives; [`CommandFrame::command`] decodes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CommandFrame {
    /// Bytes 4..=5.
    pub command_id: CommandId,
    /// Bytes 6..=25.
    pub mailbox: Mailbox,
}

impl CommandFrame {
    /// A frame of `command_id` with `mailbox`.
    #[must_use]
    pub fn new(command_id: CommandId, mailbox: Mailbox) -> CommandFrame {
        CommandFrame {
            command_id,
            mailbox,
        }
    }

    /// Parses exactly one 27-byte frame.
    ///
    /// # Errors
    /// [`Error::Length`], [`Error::Preamble`] or [`Error::Crc`].
    pub fn parse(bytes: &[u8]) -> Result<CommandFrame, Error> {
        check::<COMMAND_FRAME_LEN>(bytes).map(CommandFrame::from_checked)
    }

    /// The fields of a frame whose preamble and checksum are known good
    /// (the accumulator checked them as the bytes came in).
    pub(crate) fn from_checked(frame: &[u8; COMMAND_FRAME_LEN]) -> CommandFrame {
        let mut mailbox = [0u8; MAILBOX_LEN];
        if let Some(src) = frame.get(field::MAILBOX) {
            mailbox.copy_from_slice(src);
        }
        CommandFrame {
            command_id: CommandId::from(u16_at(frame, field::ID.start)),
            mailbox,
        }
    }

    /// Decodes the mailbox into a typed command.
    ///
    /// # Errors
    /// As [`Command::decode`].
    pub fn command(&self) -> Result<Command, Error> {
        Command::decode(self.command_id, &self.mailbox)
    }

    /// The frame's 27 bytes, checksum included.
    #[must_use]
    pub fn to_bytes(&self) -> [u8; COMMAND_FRAME_LEN] {
        let mut out = [0u8; COMMAND_FRAME_LEN];
        put(&mut out, field::PREAMBLE.start, &PREAMBLE);
        put(
            &mut out,
            field::ID.start,
            &self.command_id.value().to_le_bytes(),
        );
        put(&mut out, field::MAILBOX.start, &self.mailbox);
        out[field::COMMAND_CRC] = xor8(out.get(4..field::COMMAND_CRC).unwrap_or(&[]));
        out
    }

    /// Writes the frame into the start of `out`; returns the length written.
    ///
    /// # Errors
    /// [`Error::Length`] if `out` is shorter than 27 bytes.
    pub fn emit(&self, out: &mut [u8]) -> Result<usize, Error> {
        let actual = out.len();
        let dst = out.get_mut(..COMMAND_FRAME_LEN).ok_or(Error::Length {
            expected: COMMAND_FRAME_LEN,
            actual,
        })?;
        dst.copy_from_slice(&self.to_bytes());
        Ok(COMMAND_FRAME_LEN)
    }
}

impl From<&Command> for CommandFrame {
    fn from(cmd: &Command) -> Self {
        CommandFrame::new(cmd.id(), cmd.encode_mailbox())
    }
}

impl From<Command> for CommandFrame {
    fn from(cmd: Command) -> Self {
        CommandFrame::from(&cmd)
    }
}

/// The sensor values carried by a response frame (bytes 8..=37).
///
/// All zero while telemetry is disabled (D14).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorBlock {
    /// Raw accelerometer X, Y, Z (LSB = 0.244 mg at +/-8 g).
    pub accel: [i16; 3],
    /// Raw gyroscope X, Y, Z (LSB = 17.5 mdps at +/-500 dps).
    pub gyro: [i16; 3],
    /// TOF distance in millimetres; zero unless MODI is enabled.
    pub tof_mm: u16,
    /// Motor 1..=4 currents in amperes, signed with the drive direction.
    pub currents: [f32; 4],
}

impl SensorBlock {
    /// Length of the block on the wire.
    pub const LEN: usize = 30;

    /// Reads a block from its 30 wire bytes (shorter input reads as zero).
    #[must_use]
    pub fn from_bytes(bytes: &[u8]) -> SensorBlock {
        SensorBlock {
            accel: [i16_at(bytes, 0), i16_at(bytes, 2), i16_at(bytes, 4)],
            gyro: [i16_at(bytes, 6), i16_at(bytes, 8), i16_at(bytes, 10)],
            tof_mm: u16_at(bytes, 12),
            currents: [
                f32_at(bytes, 14),
                f32_at(bytes, 18),
                f32_at(bytes, 22),
                f32_at(bytes, 26),
            ],
        }
    }

    /// The block's 30 wire bytes.
    #[must_use]
    pub fn to_bytes(&self) -> [u8; SensorBlock::LEN] {
        // Every offset a constant: straight stores, no loop.
        let mut out = [0u8; SensorBlock::LEN];
        let [a0, a1, a2] = self.accel;
        let [g0, g1, g2] = self.gyro;
        let [c0, c1, c2, c3] = self.currents;
        put(&mut out, 0, &a0.to_le_bytes());
        put(&mut out, 2, &a1.to_le_bytes());
        put(&mut out, 4, &a2.to_le_bytes());
        put(&mut out, 6, &g0.to_le_bytes());
        put(&mut out, 8, &g1.to_le_bytes());
        put(&mut out, 10, &g2.to_le_bytes());
        put(&mut out, 12, &self.tof_mm.to_le_bytes());
        put(&mut out, 14, &c0.to_le_bytes());
        put(&mut out, 18, &c1.to_le_bytes());
        put(&mut out, 22, &c2.to_le_bytes());
        put(&mut out, 26, &c3.to_le_bytes());
        out
    }
}

/// A response frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResponseFrame {
    /// The id of the command answered (bytes 4..=5).
    pub command_id: CommandId,
    /// The outcome (bytes 6..=7).
    pub code: ResponseCode,
    /// The sensor values (bytes 8..=37).
    pub sensors: SensorBlock,
}

impl ResponseFrame {
    /// A response to `command_id` with `code` and `sensors`.
    #[must_use]
    pub fn new(command_id: CommandId, code: ResponseCode, sensors: SensorBlock) -> ResponseFrame {
        ResponseFrame {
            command_id,
            code,
            sensors,
        }
    }

    /// Parses exactly one 39-byte frame.
    ///
    /// # Errors
    /// [`Error::Length`], [`Error::Preamble`] or [`Error::Crc`].
    pub fn parse(bytes: &[u8]) -> Result<ResponseFrame, Error> {
        check::<RESPONSE_FRAME_LEN>(bytes).map(ResponseFrame::from_checked)
    }

    /// The fields of a frame whose preamble and checksum are known good
    /// (the accumulator checked them as the bytes came in).
    pub(crate) fn from_checked(frame: &[u8; RESPONSE_FRAME_LEN]) -> ResponseFrame {
        ResponseFrame {
            command_id: CommandId::from(u16_at(frame, field::ID.start)),
            code: ResponseCode::from(u16_at(frame, field::CODE.start)),
            sensors: SensorBlock::from_bytes(frame.get(field::SENSORS).unwrap_or(&[])),
        }
    }

    /// The frame's 39 bytes, checksum included.
    #[must_use]
    pub fn to_bytes(&self) -> [u8; RESPONSE_FRAME_LEN] {
        let mut out = [0u8; RESPONSE_FRAME_LEN];
        put(&mut out, field::PREAMBLE.start, &PREAMBLE);
        put(
            &mut out,
            field::ID.start,
            &self.command_id.value().to_le_bytes(),
        );
        put(
            &mut out,
            field::CODE.start,
            &self.code.value().to_le_bytes(),
        );
        put(&mut out, field::SENSORS.start, &self.sensors.to_bytes());
        out[field::RESPONSE_CRC] = xor8(out.get(4..field::RESPONSE_CRC).unwrap_or(&[]));
        out
    }

    /// Writes the frame into the start of `out`; returns the length written.
    ///
    /// # Errors
    /// [`Error::Length`] if `out` is shorter than 39 bytes.
    pub fn emit(&self, out: &mut [u8]) -> Result<usize, Error> {
        let actual = out.len();
        let dst = out.get_mut(..RESPONSE_FRAME_LEN).ok_or(Error::Length {
            expected: RESPONSE_FRAME_LEN,
            actual,
        })?;
        dst.copy_from_slice(&self.to_bytes());
        Ok(RESPONSE_FRAME_LEN)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command::{Switch, Throttle, TimedThrottle, Timeout};

    /// Parses the guide's "0xEF 0xBE ..." notation.
    fn hex(s: &str) -> std::vec::Vec<u8> {
        s.split_whitespace()
            .map(|t| u8::from_str_radix(t.trim_start_matches("0x"), 16).unwrap())
            .collect()
    }

    fn t(p: i64) -> Throttle {
        Throttle::new(p).unwrap()
    }

    /// The seven example frames of the guide's "UART Interface Debug"
    /// section, with the command each one encodes.
    fn guide_examples() -> std::vec::Vec<(&'static str, Command)> {
        std::vec![
            (
                "0xEF 0xBE 0xAD 0xDE 0x05 0x00 0x32 0x9C 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0xAB",
                Command::SetMotors12([t(50), t(-100)]),
            ),
            (
                "0xEF 0xBE 0xAD 0xDE 0x13 0x00 0x64 0x64 0x64 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x13",
                Command::SetAll([t(100); 4]),
            ),
            (
                "0xEF 0xBE 0xAD 0xDE 0x07 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x07",
                Command::KillAll,
            ),
            (
                "0xEF 0xBE 0xAD 0xDE 0x03 0x00 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x67",
                Command::SetMotor1(t(100)),
            ),
            (
                "0xEF 0xBE 0xAD 0xDE 0x14 0x00 0x00 0xFF 0xFF 0xFF 0xFF 0x64 0x88 0x13 0x00 0x00 0x32 0x00 0x00 0x00 0x00 0xE7 0x10 0x27 0x00 0x00 0x09",
                Command::SetAllFinite([
                    TimedThrottle::UNCHANGED,
                    TimedThrottle::new(t(100), Timeout::millis(5000).unwrap()),
                    TimedThrottle::new(t(50), Timeout::Forever),
                    TimedThrottle::new(t(-25), Timeout::millis(10_000).unwrap()),
                ]),
            ),
            (
                "0xEF 0xBE 0xAD 0xDE 0x15 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x15",
                Command::SystemReset,
            ),
        ]
    }

    #[test]
    fn guide_examples_encode_byte_for_byte() {
        for (text, cmd) in guide_examples() {
            assert_eq!(
                CommandFrame::from(&cmd).to_bytes().to_vec(),
                hex(text),
                "{cmd:?}"
            );
        }
    }

    #[test]
    fn guide_examples_decode() {
        for (text, cmd) in guide_examples() {
            let frame = CommandFrame::parse(&hex(text)).unwrap();
            assert_eq!(frame.command_id, cmd.id());
            assert_eq!(frame.command().unwrap(), cmd);
        }
    }

    #[test]
    fn command_frame_errors() {
        let good = CommandFrame::from(Command::Nop).to_bytes();
        assert_eq!(
            CommandFrame::parse(&good[..26]),
            Err(Error::Length {
                expected: 27,
                actual: 26
            })
        );
        let mut bad = good;
        bad[0] = 0xEE;
        assert_eq!(CommandFrame::parse(&bad), Err(Error::Preamble));
        let mut bad = good;
        bad[26] ^= 0x01;
        assert_eq!(
            CommandFrame::parse(&bad),
            Err(Error::Crc {
                computed: 0x16,
                received: 0x17
            })
        );
        // A bit flip in the body is caught too.
        let mut bad = good;
        bad[10] ^= 0x40;
        assert!(matches!(CommandFrame::parse(&bad), Err(Error::Crc { .. })));
    }

    #[test]
    fn response_frame_per_d1_for_every_code() {
        let sensors = SensorBlock {
            accel: [-12, 34, 4098],
            gyro: [1, -1, 300],
            tof_mm: 1234,
            currents: [0.5, -0.25, 0.825, -6.6],
        };
        for code in ResponseCode::ALL {
            let frame = ResponseFrame::new(CommandId::SetMotors12, *code, sensors);
            let bytes = frame.to_bytes();
            assert_eq!(bytes.len(), 39);
            assert_eq!(bytes[..4], PREAMBLE);
            assert_eq!(bytes[4..8], [0x05, 0x00, code.value() as u8, 0x00]);
            // D1: the CRC covers bytes 4..=37.
            assert_eq!(bytes[38], xor8(&bytes[4..=37]));
            assert_eq!(ResponseFrame::parse(&bytes).unwrap(), frame);
        }
    }

    #[test]
    fn response_golden_bytes() {
        // Success for command 0x0016 with telemetry off: all sensor bytes zero.
        let bytes = ResponseFrame::new(
            CommandId::Nop,
            ResponseCode::Success,
            SensorBlock::default(),
        )
        .to_bytes();
        let mut expected = [0u8; 39];
        expected[..6].copy_from_slice(&[0xEF, 0xBE, 0xAD, 0xDE, 0x16, 0x00]);
        expected[38] = 0x16;
        assert_eq!(bytes, expected);

        // INV_CMD for unknown id 0x0042 (D5).
        let bytes = ResponseFrame::new(
            CommandId::Unknown(0x42),
            ResponseCode::InvCmd,
            SensorBlock::default(),
        )
        .to_bytes();
        assert_eq!(bytes[4..8], [0x42, 0x00, 0xFE, 0x00]);
        assert_eq!(bytes[38], 0x42 ^ 0xFE);

        // Field layout of the sensor block.
        let s = SensorBlock {
            accel: [0x0102, 0, 0],
            gyro: [0, 0, -2],
            tof_mm: 0xBEEF,
            currents: [1.0, 0.0, 0.0, 0.0],
        };
        let b = ResponseFrame::new(CommandId::Nop, ResponseCode::Success, s).to_bytes();
        assert_eq!(b[8..10], [0x02, 0x01]);
        assert_eq!(b[18..20], [0xFE, 0xFF]);
        assert_eq!(b[20..22], [0xEF, 0xBE]);
        assert_eq!(b[22..26], 1.0f32.to_le_bytes());
    }

    #[test]
    fn response_errors() {
        let good = ResponseFrame::new(CommandId::Nop, ResponseCode::Busy, SensorBlock::default())
            .to_bytes();
        assert!(matches!(
            ResponseFrame::parse(&good[1..]),
            Err(Error::Length { .. })
        ));
        let mut bad = good;
        bad[20] = 1;
        assert!(matches!(ResponseFrame::parse(&bad), Err(Error::Crc { .. })));
        // A command frame is not a response frame.
        let cmd = CommandFrame::from(Command::ControlTelemetry(Switch::On)).to_bytes();
        assert!(ResponseFrame::parse(&cmd).is_err());
    }

    #[test]
    fn emit_needs_room() {
        let mut small = [0u8; 10];
        assert!(CommandFrame::from(Command::Nop).emit(&mut small).is_err());
        let mut big = [0u8; 64];
        assert_eq!(CommandFrame::from(Command::Nop).emit(&mut big), Ok(27));
        assert_eq!(
            ResponseFrame::new(
                CommandId::Nop,
                ResponseCode::Success,
                SensorBlock::default()
            )
            .emit(&mut big),
            Ok(39)
        );
    }
}
