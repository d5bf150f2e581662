//! Host SDK for the RoverHatGen2 motor-controller HAT.
//!
//! A [`Rover`] sends the board's commands and waits for their answers over
//! one link:
//!
//! - a UART byte stream behind the [`Transport`] trait: a serial port
//!   ([`transport::serial`]), TCP to the simulator ([`transport::tcp`]), an
//!   in-memory pair ([`transport::memory`]), or anything else that carries
//!   bytes;
//! - Bluetooth LE to a board in the Peripheral role, behind the
//!   [`BleLink`] trait ([`ble`]; the real radio through `btleplug` with the
//!   cargo feature `ble`).
//!
//! On top of the link the client keeps one command in flight, matches each
//! answer by command id, drops stale and corrupt input, retries what is safe
//! to retry, waits out reset windows, and counts what happened
//! ([`LinkStats`]). Device answers other than `SUCCESS` and link failures
//! are distinct [`Error`] variants of three kinds ([`Error::kind`]: device,
//! usage, transport), each with a short message and a hint of what to try
//! next ([`Error::hint`]).
//!
//! Sensor values come as [`Reading`]s with units, one per answer over UART
//! or as a [`telemetry`] stream. [`DeadMan`] keeps motors running only while
//! the host keeps refreshing them.
//!
//! The `testing` module (in tests, or with the cargo feature `testing`) has a fake
//! board that runs the real firmware on the twin, so the examples here run:
//!
//! ```
//! use roverhat::{Rover, Motor, Throttle, Switch, Error};
//! use roverhat::testing::FakeDevice;
//!
//! # fn main() -> Result<(), Error> {
//! let device = FakeDevice::new();
//! let mut rover = Rover::new(device.transport());
//!
//! rover.set_all([Throttle::new(30)?; 4])?;
//! rover.set_telemetry(Switch::On)?;
//! let reading = rover.read_sensors()?;
//! println!("accel {:?} m/s^2, currents {:?} A", reading.accel_mps2(), reading.currents_a());
//! rover.kill()?;
//!
//! // A throttle out of range never leaves the host...
//! assert!(Throttle::new(150).is_err());
//! // ...but raw bytes do, and the board says what it thinks of them.
//! let mut mailbox = [0u8; 20];
//! mailbox[0] = 150;
//! let err = rover.send_raw(0x0003, mailbox).unwrap_err();
//! assert!(matches!(err, Error::InvalidParam { .. }));
//! assert_eq!(err.kind(), roverhat::ErrorKind::Device);
//! # Ok(())
//! # }
//! ```
//!
//! To talk to a board or the simulator instead, open a real link:
//! `Rover::open_serial("/dev/serial0")?` or
//! `Rover::connect_tcp("127.0.0.1:7878")?`.
//!
//! Any other link plugs in the same way: implement [`Transport`] (write
//! all, read with a deadline, discard input) for a byte stream, or
//! [`BleLink`] (write mailbox, write command, receive notifications, link
//! state) for a GATT link, and hand it to [`Rover::new`] or
//! [`Rover::over_ble`].
//!
//! Decision ids such as "D10" refer to `docs/decisions.md`, the project's record
//! of what the vendor's guide leaves open.

pub mod ble;
pub mod client;
pub mod deadman;
mod error;
pub mod observe;
mod pairer;
pub mod reading;
#[cfg(feature = "mcap")]
pub mod record;
pub mod rto;
#[cfg(feature = "sim")]
pub mod sim;
pub mod stats;
#[cfg(feature = "sim")]
pub mod stepped;
pub mod telemetry;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod transport;

pub use roverhat_protocol as protocol;

pub use ble::{BleError, BleLink, GattUuids, LinkState, Notification};
pub use client::{safe_to_repeat, Config, LinkKind, Reply, Rover};
pub use deadman::DeadMan;
pub use error::{Error, ErrorKind};
pub use reading::{Reading, Source};
pub use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Mailbox, Millis, Motor, Peripheral, Switch, Throttle,
    TimedThrottle, Timeout,
};
pub use roverhat_protocol::{CommandId, ResponseCode};
pub use stats::{Latency, LinkStats};
pub use telemetry::TelemetryStream;
pub use transport::Transport;

/// The SDK examples of `docs/user-guide.md`, compiled as doc tests so the
/// guide cannot drift from the API.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/user-guide.md")]
pub struct UserGuide;

/// The SDK examples of `docs/network.md`, compiled as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/network.md")]
pub struct NetworkGuide;
