//! The crate's error type.

use crate::command::Field;
use crate::ids::CommandId;

/// Everything that can be wrong with bytes or values handed to this crate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// A value is outside the range its field allows.
    OutOfRange {
        /// The field the value was meant for.
        field: Field,
        /// The value given.
        value: i64,
    },
    /// A mailbox parameter is out of range; the firmware answers `INV_PARAM`.
    InvalidParam {
        /// The command whose mailbox was decoded.
        command: CommandId,
        /// The first field that is out of range.
        field: Field,
        /// Its value as found in the mailbox.
        value: i64,
    },
    /// The command id is not one of the board's (D5).
    UnknownCommand(u16),
    /// A buffer has the wrong length.
    Length {
        /// The length the format needs.
        expected: usize,
        /// The length given.
        actual: usize,
    },
    /// A frame does not start with the preamble `EF BE AD DE`.
    Preamble,
    /// A frame's checksum byte does not match its contents (D1).
    Crc {
        /// The checksum computed over the frame.
        computed: u8,
        /// The checksum byte the frame carries.
        received: u8,
    },
    /// A BLE telemetry packet has an id other than 1 or 2.
    UnknownPacket(u8),
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::OutOfRange { field, value } => {
                write!(
                    f,
                    "{field} out of range: {value} (allowed: {})",
                    field.range()
                )
            }
            Error::InvalidParam {
                command,
                field,
                value,
            } => write!(
                f,
                "invalid parameter for {command}: {field} is {value} (allowed: {})",
                field.range()
            ),
            Error::UnknownCommand(id) => write!(f, "unknown command id 0x{id:04X}"),
            Error::Length { expected, actual } => {
                write!(f, "wrong length: {actual} bytes, expected {expected}")
            }
            Error::Preamble => write!(f, "missing preamble EF BE AD DE"),
            Error::Crc { computed, received } => write!(
                f,
                "bad CRC: frame carries 0x{received:02X}, contents give 0x{computed:02X}"
            ),
            Error::UnknownPacket(id) => write!(f, "unknown telemetry packet id {id}"),
        }
    }
}

impl core::error::Error for Error {}
