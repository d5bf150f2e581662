//! Wire formats of the RoverHatGen2 motor-controller HAT.
//!
//! This crate owns every byte that crosses the board's links:
//!
//! - [`ids`]: command ids and response codes, which never fail to convert
//!   (unknown values keep their number, per D5).
//! - [`command`]: a typed [`Command`](command::Command) for every command of
//!   the board, with validated parameter types, and the 20-byte mailbox
//!   encoding in both directions. Decoding names the bad field, which is what
//!   the firmware answers `INV_PARAM` from (D6-D9).
//! - [`frame`]: the 27-byte UART command frame and the 39-byte response frame
//!   with its sensor block, and the XOR-8 CRC of D1.
//! - [`effect`]: what each command does to each motor (D8), and which
//!   commands schedule a reset (D10).
//! - [`accumulator`]: streaming reassembly of frames from a byte stream, with
//!   resynchronisation per D3 and the inter-byte timeout of D4.
//! - [`ble`]: the 20-byte telemetry notifications (D15) and the GATT
//!   characteristic payloads and UUIDs of D22.
//! - [`units`]: raw sensor values to engineering and SI units (D17).
//!
//! The crate is `no_std`, allocates nothing and forbids `unsafe`. No input
//! can make it panic: every parser returns a typed error instead.
//!
//! Decision ids such as "D3" refer to `docs/decisions.md`, the project's record of
//! what the vendor's guide leaves open.
//!
//! ```
//! use roverhat_protocol::command::{Command, Throttle};
//! use roverhat_protocol::frame::CommandFrame;
//!
//! # fn main() -> Result<(), roverhat_protocol::Error> {
//! let cmd = Command::SetMotors12([Throttle::new(50)?, Throttle::new(-100)?]);
//! let bytes = CommandFrame::from(&cmd).to_bytes();
//! assert_eq!(bytes[..8], [0xEF, 0xBE, 0xAD, 0xDE, 0x05, 0x00, 0x32, 0x9C]);
//! assert_eq!(bytes[26], 0xAB);
//!
//! let back = CommandFrame::parse(&bytes)?;
//! assert_eq!(Command::decode(back.command_id, &back.mailbox)?, cmd);
//! # Ok(())
//! # }
//! ```
#![no_std]

#[cfg(test)]
extern crate std;

pub mod accumulator;
pub mod ble;
pub mod command;
pub mod crc;
pub mod effect;
mod error;
pub mod frame;
pub mod ids;
pub mod units;

pub use error::Error;
pub use ids::{CommandId, ResponseCode};
