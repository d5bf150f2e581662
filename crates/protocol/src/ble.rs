//! BLE payloads of the Peripheral role.
//!
//! The board's GATT service (D22) has four characteristics, all within the
//! default ATT MTU (20-byte payload):
//!
//! | characteristic | UUID short id | access | payload |
//! |---|---|---|---|
//! | Mailbox | 0x0002 | write | the command's 20 parameter bytes, as the UART mailbox |
//! | Command | 0x0003 | write | command id, u16: runs it with the current mailbox |
//! | Command Response | 0x0004 | read, notify | [`CommandResponse`]: command id, response code |
//! | Unsolicited Data | 0x0005 | notify | [`Telemetry`] packets (D15) |
//!
//! The full 128-bit UUIDs put the short id into the base
//! `c9ddXXXX-70a4-4ca2-bb15-ee436024a55b` ([`uuid`]).
//!
//! Telemetry arrives as two 20-byte notifications per interval: packet id 1
//! (IMU and TOF) and, 100 ms later, packet id 2 (motor currents), both with
//! the same rolling index.
//!
//! ```
//! use roverhat_protocol::ble::{Telemetry, uuid, SERVICE};
//!
//! # fn main() -> Result<(), roverhat_protocol::Error> {
//! assert_eq!(SERVICE, uuid(0x0001));
//! let pkt = Telemetry::Currents { index: 7, currents: [0.1, 0.2, -0.3, 0.0] };
//! let bytes = pkt.to_bytes();
//! assert_eq!(bytes[..2], [2, 7]);
//! assert_eq!(Telemetry::parse(&bytes)?, pkt);
//! # Ok(())
//! # }
//! ```

use crate::command::{Mailbox, MAILBOX_LEN};
use crate::error::Error;
use crate::frame::{f32_at, i16_at, u16_at};
use crate::ids::{CommandId, ResponseCode};

/// The board's BLE role, chosen by SW1 at each power-on reset (D19).
///
/// With the `serde` feature it is written as `"central"` or `"peripheral"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Role {
    /// The default: the board scans for and drives from a game controller
    /// (D20).
    #[default]
    Central,
    /// SW1 held at power-on: the board advertises the control service and a
    /// host connects to it (D22).
    Peripheral,
}

impl Role {
    /// The role's name as the guide writes it: `Central` or `Peripheral`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Role::Central => "Central",
            Role::Peripheral => "Peripheral",
        }
    }
}

/// The base of the project's GATT UUIDs, with the short id bits zero.
pub const UUID_BASE: u128 = 0xc9dd_0000_70a4_4ca2_bb15_ee43_6024_a55b;

/// The 128-bit UUID with short id `short` in the base of D22.
#[must_use]
pub const fn uuid(short: u16) -> u128 {
    UUID_BASE | ((short as u128) << 96)
}

/// The "RoverHat Control" service.
pub const SERVICE: u128 = uuid(0x0001);
/// The Mailbox characteristic (write, 20 bytes).
pub const MAILBOX: u128 = uuid(0x0002);
/// The Command characteristic (write, u16 command id).
pub const COMMAND: u128 = uuid(0x0003);
/// The Command Response characteristic (read and notify, 4 bytes).
pub const COMMAND_RESPONSE: u128 = uuid(0x0004);
/// The Unsolicited Data characteristic (notify, 20 bytes).
pub const UNSOLICITED_DATA: u128 = uuid(0x0005);

/// Length of a telemetry notification.
pub const TELEMETRY_LEN: usize = 20;

/// Decodes a write to the Mailbox characteristic.
///
/// A write shorter than 20 bytes fills the rest of the mailbox with zeros,
/// so a client may send only the bytes a command uses (unused bytes are zero
/// per D2).
///
/// # Errors
/// [`Error::Length`] for an empty write or one longer than 20 bytes.
pub fn parse_mailbox_write(bytes: &[u8]) -> Result<Mailbox, Error> {
    let mut mailbox = [0u8; MAILBOX_LEN];
    match mailbox.get_mut(..bytes.len()) {
        Some(dst) if !bytes.is_empty() => {
            dst.copy_from_slice(bytes);
            Ok(mailbox)
        }
        _ => Err(Error::Length {
            expected: MAILBOX_LEN,
            actual: bytes.len(),
        }),
    }
}

/// Decodes a write to the Command characteristic.
///
/// # Errors
/// [`Error::Length`] unless the write is exactly 2 bytes.
pub fn parse_command_write(bytes: &[u8]) -> Result<CommandId, Error> {
    match bytes {
        &[lo, hi] => Ok(CommandId::from(u16::from_le_bytes([lo, hi]))),
        _ => Err(Error::Length {
            expected: 2,
            actual: bytes.len(),
        }),
    }
}

/// The payload of a write to the Command characteristic.
#[must_use]
pub fn command_write(id: CommandId) -> [u8; 2] {
    id.value().to_le_bytes()
}

/// The value of the Command Response characteristic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CommandResponse {
    /// The command answered.
    pub command_id: CommandId,
    /// Its outcome.
    pub code: ResponseCode,
}

impl CommandResponse {
    /// Length on the air.
    pub const LEN: usize = 4;

    /// The 4 bytes of the characteristic.
    #[must_use]
    pub fn to_bytes(&self) -> [u8; 4] {
        let [a, b] = self.command_id.value().to_le_bytes();
        let [c, d] = self.code.value().to_le_bytes();
        [a, b, c, d]
    }

    /// Reads the characteristic's value.
    ///
    /// # Errors
    /// [`Error::Length`] unless `bytes` is exactly 4 bytes.
    pub fn parse(bytes: &[u8]) -> Result<CommandResponse, Error> {
        match bytes {
            &[a, b, c, d] => Ok(CommandResponse {
                command_id: CommandId::from(u16::from_le_bytes([a, b])),
                code: ResponseCode::from(u16::from_le_bytes([c, d])),
            }),
            _ => Err(Error::Length {
                expected: 4,
                actual: bytes.len(),
            }),
        }
    }
}

/// One Unsolicited Data notification (D15).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Telemetry {
    /// Packet id 1: raw IMU and TOF distance.
    Imu {
        /// Rolling packet index, shared with the interval's current packet.
        index: u8,
        /// Raw accelerometer X, Y, Z.
        accel: [i16; 3],
        /// Raw gyroscope X, Y, Z.
        gyro: [i16; 3],
        /// TOF distance in mm (zero unless MODI is enabled).
        tof_mm: u16,
    },
    /// Packet id 2: motor currents in amperes.
    Currents {
        /// Rolling packet index.
        index: u8,
        /// Motor 1..=4 currents.
        currents: [f32; 4],
    },
}

impl Telemetry {
    /// The packet id (1 or 2).
    #[must_use]
    pub fn packet_id(&self) -> u8 {
        match self {
            Telemetry::Imu { .. } => 1,
            Telemetry::Currents { .. } => 2,
        }
    }

    /// The rolling packet index.
    #[must_use]
    pub fn index(&self) -> u8 {
        match self {
            Telemetry::Imu { index, .. } | Telemetry::Currents { index, .. } => *index,
        }
    }

    /// The 20 bytes of the notification; reserved bytes are zero.
    #[must_use]
    pub fn to_bytes(&self) -> [u8; TELEMETRY_LEN] {
        let mut out = [0u8; TELEMETRY_LEN];
        out[0] = self.packet_id();
        out[1] = self.index();
        let mut at = 2;
        let mut put = |bytes: &[u8]| {
            if let Some(dst) = out.get_mut(at..at + bytes.len()) {
                dst.copy_from_slice(bytes);
            }
            at += bytes.len();
        };
        match self {
            Telemetry::Imu {
                accel,
                gyro,
                tof_mm,
                ..
            } => {
                for v in accel.iter().chain(gyro.iter()) {
                    put(&v.to_le_bytes());
                }
                put(&tof_mm.to_le_bytes());
            }
            Telemetry::Currents { currents, .. } => {
                for c in currents {
                    put(&c.to_le_bytes());
                }
            }
        }
        out
    }

    /// Reads a notification. Reserved bytes are ignored.
    ///
    /// # Errors
    /// [`Error::Length`] unless `bytes` is 20 bytes long,
    /// [`Error::UnknownPacket`] for a packet id other than 1 or 2.
    pub fn parse(bytes: &[u8]) -> Result<Telemetry, Error> {
        let b: &[u8; TELEMETRY_LEN] = bytes.try_into().map_err(|_| Error::Length {
            expected: TELEMETRY_LEN,
            actual: bytes.len(),
        })?;
        let i16_at = |i: usize| i16_at(b, i);
        let index = b[1];
        match b[0] {
            1 => Ok(Telemetry::Imu {
                index,
                accel: [i16_at(2), i16_at(4), i16_at(6)],
                gyro: [i16_at(8), i16_at(10), i16_at(12)],
                tof_mm: u16_at(b, 14),
            }),
            2 => {
                let f = |i: usize| f32_at(b, i);
                Ok(Telemetry::Currents {
                    index,
                    currents: [f(2), f(6), f(10), f(14)],
                })
            }
            other => Err(Error::UnknownPacket(other)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uuids_per_d22() {
        assert_eq!(
            std::format!("{SERVICE:032x}"),
            "c9dd000170a44ca2bb15ee436024a55b"
        );
        assert_eq!(
            std::format!("{UNSOLICITED_DATA:032x}"),
            "c9dd000570a44ca2bb15ee436024a55b"
        );
        assert_eq!(uuid(0x0003), COMMAND);
    }

    #[test]
    fn imu_packet_layout() {
        let p = Telemetry::Imu {
            index: 255,
            accel: [0x0102, -1, 4098],
            gyro: [0, 0x7FFF, -0x8000],
            tof_mm: 500,
        };
        let b = p.to_bytes();
        assert_eq!(
            b,
            [
                1, 255, 0x02, 0x01, 0xFF, 0xFF, 0x02, 0x10, 0x00, 0x00, 0xFF, 0x7F, 0x00, 0x80,
                0xF4, 0x01, 0, 0, 0, 0
            ]
        );
        assert_eq!(Telemetry::parse(&b).unwrap(), p);
    }

    #[test]
    fn currents_packet_layout() {
        let p = Telemetry::Currents {
            index: 0,
            currents: [1.0, -0.5, 0.0, 6.6],
        };
        let b = p.to_bytes();
        assert_eq!(b[..2], [2, 0]);
        assert_eq!(b[2..6], 1.0f32.to_le_bytes());
        assert_eq!(b[6..10], (-0.5f32).to_le_bytes());
        assert_eq!(b[18..], [0, 0]);
        assert_eq!(Telemetry::parse(&b).unwrap(), p);
    }

    #[test]
    fn telemetry_errors() {
        assert_eq!(
            Telemetry::parse(&[1; 19]),
            Err(Error::Length {
                expected: 20,
                actual: 19
            })
        );
        let mut b = [0u8; 20];
        b[0] = 3;
        assert_eq!(Telemetry::parse(&b), Err(Error::UnknownPacket(3)));
    }

    #[test]
    fn gatt_writes() {
        assert_eq!(
            parse_command_write(&[0x14, 0x00]),
            Ok(CommandId::SetAllFinite)
        );
        assert_eq!(command_write(CommandId::Nop), [0x16, 0x00]);
        assert!(parse_command_write(&[0x14]).is_err());
        assert!(parse_command_write(&[0x14, 0, 0]).is_err());
        let mb = parse_mailbox_write(&[0x32, 0x9C]).unwrap();
        assert_eq!(mb[..3], [0x32, 0x9C, 0x00]);
        assert!(parse_mailbox_write(&[]).is_err());
        assert!(parse_mailbox_write(&[0; 21]).is_err());
        assert!(parse_mailbox_write(&[0; 20]).is_ok());
        let r = CommandResponse {
            command_id: CommandId::SetCsaGains,
            code: ResponseCode::InvParam,
        };
        assert_eq!(r.to_bytes(), [0x18, 0x00, 0xFD, 0x00]);
        assert_eq!(CommandResponse::parse(&r.to_bytes()), Ok(r));
        assert!(CommandResponse::parse(&[0; 3]).is_err());
    }
}
