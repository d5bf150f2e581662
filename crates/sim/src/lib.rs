//! Digital twin of the RoverHatGen2.
//!
//! The twin runs the firmware core on models of the hardware it drives and
//! serves the board's UART to host programs as a real serial port would.
//!
//! - [`twin`]: [`twin::Twin`], the firmware core (`roverhat-firmware`) on
//!   the plant, stepped in virtual time, with UART and in-process BLE
//!   (Peripheral-role host, Central-role game controller) and a read-only
//!   view for hosts.
//! - [`serve`]: the serve loop behind `rover sim`: the UART on a
//!   pseudo-terminal and/or TCP, paced by `--speed` and `--baud`, with
//!   `--fault` injection and a `--trace`.
//! - [`board`]: the firmware's hardware traits over the plant and the NVM.
//! - [`ble`]: the simulated BLE stack and its delays.
//!
//! The parts below do not depend on the firmware:
//!
//! - [`physics`]: motors, H-bridges, the rover in its arena, and the IMU,
//!   TOF and current-sense models, stepped by [`physics::Plant`].
//! - [`nvm`]: the settings memory, file-backed so it survives restarts like
//!   flash, or in memory.
//! - [`link`]: byte links a host sees (pseudo-terminal, TCP, in memory) and
//!   the wrappers that pace them at a baud rate or inject faults.
//! - [`trace`]: the JSON Lines event trace.
//! - [`clock`]: virtual time and its mapping to real time (`--speed`).
//! - [`cli`]: the `rover sim` command-line options (feature `serve`).
//! - [`signal`]: clean shutdown on SIGINT/SIGTERM (feature `serve`).
//! - [`rng`]: the seeded random streams behind every bit of noise.
//!
//! Everything is deterministic under [`cli::SimArgs::seed`]: the same seed
//! and the same host input give the same run, bit for bit.
//!
//! ```
//! use roverhat_sim::twin::{Twin, TwinConfig};
//! use roverhat_firmware::Role;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut twin = Twin::new(TwinConfig::default().with_role(Role::Peripheral))?;
//! twin.host_connect()?;
//! twin.advance_to(50_000); // the board advertises, the host connects
//! assert!(twin.host_connected());
//! twin.write_mailbox(&[1])?; // Control Telemetry: on
//! twin.write_command(&[0x19, 0x00])?;
//! twin.advance_to(1_200_000);
//! // The command's answer, then telemetry packets 1 and 2 (D15).
//! assert_eq!(twin.take_notifications().len(), 3);
//! # Ok(())
//! # }
//! ```
//!
//! Decision ids such as "D16" refer to `docs/decisions.md`, the project's record
//! of what the vendor's guide leaves open.

pub mod ble;
pub mod board;
#[cfg(feature = "serve")]
pub mod cli;
pub mod clock;
pub mod link;
pub mod nvm;
pub mod physics;
pub mod rng;
#[cfg(feature = "serve")]
pub mod serve;
#[cfg(feature = "serve")]
pub mod signal;
pub mod trace;
pub mod twin;

/// The firmware core the twin runs (its types appear in the twin's API).
pub use roverhat_firmware as firmware;
