//! The behaviour of the RoverHatGen2, written once for the board and the
//! simulator.
//!
//! [`Device`] is a sans-IO state machine in the manner of `quinn-proto`: it
//! never reads a clock, never blocks and touches hardware only through the
//! small traits of [`hal`]. The same core runs on a Cortex-M board and inside
//! the digital twin. It is `no_std`, allocates nothing, forbids `unsafe`, and
//! no input can make it panic.
//!
//! # The calling rule
//!
//! 1. Feed every input as it happens: [`Device::handle`] with the current
//!    [`Instant`] and an [`Input`] (UART bytes, a [`BleEvent`], SW1's level).
//! 2. Drain [`Device::poll_output`] until it returns `None`, carrying out each
//!    [`Output`]: send UART bytes, notify, start the radio, drive the motors,
//!    light the LEDs.
//! 3. Sleep until [`Device::poll_timeout`] (or the next input, whichever is
//!    first), then call [`Device::handle_timeout`] with the time and drain
//!    outputs again.
//!
//! ```
//! use roverhat_firmware::hal::{self, ImuSample, Parts, RamNvm};
//! use roverhat_firmware::{ButtonState, Device, Input, Instant, Output};
//! use roverhat_protocol::command::{Command, CsaGain, Motor, Throttle};
//! use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
//! use roverhat_protocol::ResponseCode;
//! use core::convert::Infallible;
//!
//! // A board whose sensors read zero.
//! struct Still;
//! impl hal::ErrorType for Still { type Error = Infallible; }
//! impl hal::Imu for Still {
//!     fn read(&mut self) -> Result<ImuSample, Infallible> { Ok(ImuSample::default()) }
//! }
//! impl hal::Tof for Still {
//!     fn read_mm(&mut self) -> Result<u16, Infallible> { Ok(0) }
//! }
//! impl hal::CurrentSense for Still {
//!     fn set_gain(&mut self, _: Motor, _: CsaGain) -> Result<(), Infallible> { Ok(()) }
//!     fn read_code(&mut self, _: Motor) -> Result<u16, Infallible> { Ok(hal::ADC_MID) }
//! }
//!
//! # fn main() -> Result<(), roverhat_protocol::Error> {
//! let board = Parts { imu: Still, tof: Still, current: Still, nvm: RamNvm::<512>::new() };
//! let mut dev = Device::new(board, Instant::ZERO, ButtonState::Released);
//! while dev.poll_output().is_some() {} // reset, LEDs, start scanning
//!
//! let t = Instant::from_millis(10);
//! let frame = CommandFrame::from(Command::SetMotor1(Throttle::new(100)?)).to_bytes();
//! dev.handle(t, Input::Uart(&frame));
//! let mut response = None;
//! while let Some(out) = dev.poll_output() {
//!     if let Output::Uart(bytes) = out {
//!         response = Some(ResponseFrame::parse(&bytes)?);
//!     }
//! }
//! assert_eq!(response.map(|r| r.code), Some(ResponseCode::Success));
//! assert_eq!(dev.motors()[0].get(), 100);
//! assert_eq!(dev.poll_timeout(), None); // nothing pending
//! # Ok(())
//! # }
//! ```
//!
//! # What the core does
//!
//! - Commands over the UART (27-byte frames, resync and inter-byte timeout
//!   by [`roverhat_protocol::accumulator`], D3/D4) and over the GATT profile
//!   (D22), with one state for both and the response on the link the command
//!   came from (D24). Parameters are validated atomically (D6-D9).
//! - Motors: throttles, kill, finite timeouts (D8), stop on link loss (D21).
//! - The reset window (D10) and the power-on reset (D12).
//! - Telemetry in UART responses (D14) and as BLE notifications (D15),
//!   currents clamped to the CSA full scale (D16).
//! - The settings store with two CRC-checked slots ([`settings`], D18).
//! - BLE roles and LEDs (D19, see [`io`] for the event model) and driving
//!   from a game controller (D20).
//! - Pairing and bonding in the Peripheral role (D25): commands over BLE
//!   only from a bonded host on an encrypted link, new bonds only in the
//!   pairing window after each boot, four host bonds kept.
//!
//! # Choices the guide leaves open
//!
//! - Commands: an unknown id answers `INV_CMD` even during the reset window;
//!   a known command other than Kill and NOP answers `BUSY` there without
//!   its parameters being looked at (D5, D10). The response to Control
//!   Telemetry "on" already carries sensor data (sampled as it is built,
//!   D14).
//! - Telemetry notifications start one period (1000 ms) after they become
//!   due (telemetry enabled while a Peripheral-role host is connected), id 1
//!   then id 2 100 ms later (D15). An interval cut short by disabling or a
//!   link loss still uses up its packet index.
//! - Stick reports are not commands: they drive the motors during the reset
//!   window too, and replace pending finite timeouts like any throttle (D8,
//!   D24).
//! - Settings: dead zones and the bond apply at once; MODI and CSA gains
//!   apply at the power-on reset that follows their command (D10, D12).
//!
//! # Timers
//!
//! Every deadline (motor timeouts, inter-byte timeout, reset, telemetry,
//! radio retry) sits in one table; [`Device::poll_timeout`] is its minimum.
//! Deadlines are exact to the microsecond of the [`Instant`] given, so a
//! 5000 ms motor timeout set at `t` ends at `t + 5 s` when
//! `handle_timeout` is called then. [`Device::handle`] first handles any
//! deadline already due, so a late `handle_timeout` changes nothing.
//!
//! # The output queue
//!
//! Outputs wait in a ring of [`OUTPUT_CAPACITY`] entries. One call produces
//! a handful of them (a command: response, motors, NVM write; a reset: five),
//! so a caller that drains after each call never fills it. If it does fill:
//! a new command is dropped unanswered and without effect (counted in
//! [`Counters::commands_dropped`]), as if its frame had been lost; a motor
//! or LED change is kept as a flag and the latest state is delivered once
//! the queue drains; any other output is dropped and counted in
//! [`Counters::outputs_dropped`]. Nothing panics.
//!
//! Decision ids such as "D8" refer to `docs/decisions.md`, the project's record
//! of what the vendor's guide leaves open.
#![no_std]

#[cfg(test)]
extern crate std;

pub mod crc32;
mod device;
pub mod hal;
pub mod io;
mod queue;
pub mod settings;
pub mod time;
mod timers;
pub mod timing;

pub use device::{
    stick_throttle, Counters, Device, Origin, Snapshot, NVM_COMMIT_POLL_MS, NVM_COMMIT_WAIT_MS,
    OUTPUT_CAPACITY, PAIRING_WINDOW_MS, RADIO_RETRY_MS, SETTINGS_RESET_MS, SYSTEM_RESET_MS,
    TELEMETRY_GAP_MS, TELEMETRY_PERIOD_MS,
};
pub use io::{
    BleAction, BleEvent, BleState, ButtonState, Color, Deadlines, HostAccess, Input, Leds,
    Notification, NvmWrite, Output, PeerAddress, ResetCause, Role, StickReport, WriteOutcome,
};
pub use settings::{AddressKind, Bond, HostBonds, Security, Settings};
pub use time::{Duration, Instant};
pub use timing::Timing;
