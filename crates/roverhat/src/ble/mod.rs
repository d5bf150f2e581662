//! Bluetooth LE links to a board in the Peripheral role (D22).
//!
//! Over BLE a command is two writes and a notification: the 20 parameter
//! bytes go to the Mailbox characteristic, the command id to the Command
//! characteristic, and the board answers on Command Response. Telemetry
//! arrives on Unsolicited Data (D15).
//!
//! [`BleLink`] is that much and no more, so the client can be tested
//! against a fake link and the simulator can provide an in-process one. The
//! real radio is the `btleplug` adapter in `ble::btleplug` (cargo feature
//! `ble`).
//!
//! The characteristic UUIDs are the project's (D22); [`GattUuids`] lets a
//! user point the client at firmware that uses others.

use std::time::Instant;

use roverhat_protocol::ble as wire;
use roverhat_protocol::command::Mailbox;

#[cfg(feature = "ble")]
pub mod btleplug;

/// The GATT UUIDs the client uses; [`Default`] gives the ones of D22.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GattUuids {
    /// The "RoverHat Control" service.
    pub service: u128,
    /// Mailbox (write, 20 bytes).
    pub mailbox: u128,
    /// Command (write, u16 command id).
    pub command: u128,
    /// Command Response (read and notify, 4 bytes).
    pub command_response: u128,
    /// Unsolicited Data (notify, 20 bytes).
    pub unsolicited_data: u128,
}

impl GattUuids {
    /// The UUIDs of D22: base `c9ddXXXX-70a4-4ca2-bb15-ee436024a55b` with
    /// short ids 0x0001..=0x0005.
    pub const D22: GattUuids = GattUuids {
        service: wire::SERVICE,
        mailbox: wire::MAILBOX,
        command: wire::COMMAND,
        command_response: wire::COMMAND_RESPONSE,
        unsolicited_data: wire::UNSOLICITED_DATA,
    };

    /// UUIDs with the same layout of short ids in another base (the short
    /// id bits of `base`, bits 96..=111, are replaced).
    #[must_use]
    pub const fn with_base(base: u128) -> GattUuids {
        let base = base & !(0xFFFF_u128 << 96);
        GattUuids {
            service: base | (0x0001 << 96),
            mailbox: base | (0x0002 << 96),
            command: base | (0x0003 << 96),
            command_response: base | (0x0004 << 96),
            unsolicited_data: base | (0x0005 << 96),
        }
    }
}

impl Default for GattUuids {
    fn default() -> Self {
        GattUuids::D22
    }
}

/// Formats a UUID in the usual 8-4-4-4-12 form.
#[must_use]
pub fn format_uuid(uuid: u128) -> String {
    let h = format!("{uuid:032x}");
    format!(
        "{}-{}-{}-{}-{}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

/// Parses a UUID in the 8-4-4-4-12 form (or 32 bare hex digits).
#[must_use]
pub fn parse_uuid(text: &str) -> Option<u128> {
    let hex: String = text.chars().filter(|c| *c != '-').collect();
    if hex.len() != 32 {
        return None;
    }
    u128::from_str_radix(&hex, 16).ok()
}

/// Which characteristic a notification came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Characteristic {
    /// Command Response: command id and response code.
    CommandResponse,
    /// Unsolicited Data: a telemetry packet.
    UnsolicitedData,
}

/// A notification as received, payload not yet parsed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Notification {
    /// The characteristic it came from.
    pub characteristic: Characteristic,
    /// Its value.
    pub value: Vec<u8>,
}

impl Notification {
    /// A Command Response notification.
    #[must_use]
    pub fn command_response(value: &[u8]) -> Notification {
        Notification {
            characteristic: Characteristic::CommandResponse,
            value: value.to_vec(),
        }
    }

    /// An Unsolicited Data notification.
    #[must_use]
    pub fn unsolicited(value: &[u8]) -> Notification {
        Notification {
            characteristic: Characteristic::UnsolicitedData,
            value: value.to_vec(),
        }
    }
}

/// Whether the link is up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LinkState {
    /// Connected, characteristics found, notifications subscribed.
    Connected,
    /// The link dropped (or was never made).
    Disconnected,
}

/// What can go wrong on a BLE link.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BleError {
    /// The connection dropped.
    #[error("the BLE link was lost; reconnect")]
    LinkLost,
    /// No Bluetooth adapter is present or powered.
    #[error("no Bluetooth adapter found: check that Bluetooth is on (`bluetoothctl power on`)")]
    NoAdapter,
    /// No board matching the name or address was seen while scanning.
    #[error(
        "no BLE device matching {target} was found: power the board with SW1 held so it \
         boots in the Peripheral role (LED D1 green), and move closer"
    )]
    NotFound {
        /// The name or address searched for.
        target: String,
    },
    /// The device lacks a characteristic of the profile.
    #[error(
        "the device has no characteristic {uuid}: is it a RoverHat, or does its firmware \
         use other UUIDs (override them with GattUuids)?"
    )]
    MissingCharacteristic {
        /// The UUID looked for, 8-4-4-4-12 form.
        uuid: String,
    },
    /// An error of the Bluetooth stack.
    #[error("Bluetooth error: {0}; check that bluetoothd is running and the board is in range")]
    Backend(String),
}

/// A connected BLE link to a board's RoverHat Control service.
///
/// The client calls these from one thread, one command at a time:
/// [`write_mailbox`](BleLink::write_mailbox), then
/// [`write_command`](BleLink::write_command), then
/// [`recv`](BleLink::recv) until the Command Response for that id arrives.
/// Unsolicited Data notifications may arrive at any point and come out of
/// the same `recv`.
pub trait BleLink: Send {
    /// Writes the 20 parameter bytes to the Mailbox characteristic.
    ///
    /// # Errors
    /// [`BleError::LinkLost`] once the link is down, or a backend error.
    fn write_mailbox(&mut self, mailbox: &Mailbox) -> Result<(), BleError>;

    /// Writes a command id (u16, little-endian) to the Command
    /// characteristic, which runs the command with the mailbox.
    ///
    /// # Errors
    /// As [`BleLink::write_mailbox`].
    fn write_command(&mut self, command: [u8; 2]) -> Result<(), BleError>;

    /// The next notification, waiting until `deadline`; `Ok(None)` when
    /// the deadline passed with none.
    ///
    /// # Errors
    /// [`BleError::LinkLost`] once the link is down (after the
    /// notifications already received have been handed out).
    fn recv(&mut self, deadline: Instant) -> Result<Option<Notification>, BleError>;

    /// Whether the link is up.
    fn state(&self) -> LinkState;

    /// A short description for messages (`ble AA:BB:CC:DD:EE:FF`).
    fn describe(&self) -> String {
        String::from("ble")
    }
}

impl<T: BleLink + ?Sized> BleLink for Box<T> {
    fn write_mailbox(&mut self, mailbox: &Mailbox) -> Result<(), BleError> {
        (**self).write_mailbox(mailbox)
    }
    fn write_command(&mut self, command: [u8; 2]) -> Result<(), BleError> {
        (**self).write_command(command)
    }
    fn recv(&mut self, deadline: Instant) -> Result<Option<Notification>, BleError> {
        (**self).recv(deadline)
    }
    fn state(&self) -> LinkState {
        (**self).state()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
}

impl<T: BleLink + ?Sized> BleLink for &mut T {
    fn write_mailbox(&mut self, mailbox: &Mailbox) -> Result<(), BleError> {
        (**self).write_mailbox(mailbox)
    }
    fn write_command(&mut self, command: [u8; 2]) -> Result<(), BleError> {
        (**self).write_command(command)
    }
    fn recv(&mut self, deadline: Instant) -> Result<Option<Notification>, BleError> {
        (**self).recv(deadline)
    }
    fn state(&self) -> LinkState {
        (**self).state()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d22_uuids_and_override() {
        let u = GattUuids::default();
        assert_eq!(
            format_uuid(u.service),
            "c9dd0001-70a4-4ca2-bb15-ee436024a55b"
        );
        assert_eq!(
            format_uuid(u.unsolicited_data),
            "c9dd0005-70a4-4ca2-bb15-ee436024a55b"
        );
        assert_eq!(GattUuids::with_base(wire::UUID_BASE), GattUuids::D22);
        let other =
            GattUuids::with_base(parse_uuid("12345678-0000-1000-8000-00805f9b34fb").unwrap());
        assert_eq!(
            format_uuid(other.command),
            "12340003-0000-1000-8000-00805f9b34fb"
        );
        assert_eq!(parse_uuid("xyz"), None);
        assert_eq!(parse_uuid(&format_uuid(u.mailbox)), Some(u.mailbox));
    }
}
