//! The RoverHatGen2's BLE application, written once for the board and the
//! twin.
//!
//! `no_std`, no allocation, no `unsafe`, and no input can make it panic.
//!
//! - [`hid`]: the Central role's view of a game controller (D20). A
//!   HID-over-GATT controller (service 0x1812) describes its input reports
//!   in a report map; [`hid::StickLayout::parse`] finds the four stick axes
//!   in it and [`hid::StickLayout::sticks`] turns one input report into the
//!   [`StickReport`](roverhat_firmware::StickReport) the firmware core
//!   drives from.
//!
//! - [`peripheral`] (feature `stack`): the Peripheral role over
//!   trouble-host, generic over the HCI controller: the D22 GATT server
//!   with the pairing rule of D25, bonds kept in the core's settings.
//!
//! Decision ids such as "D20" refer to `docs/decisions.md`.
#![no_std]

#[cfg(test)]
extern crate std;

#[cfg(feature = "stack")]
pub mod central;
pub mod hid;
#[cfg(feature = "stack")]
pub mod peripheral;
