//! Digital twin of the RoverHatGen2.
//!
//! The twin runs the firmware core on models of the hardware it drives and
//! serves the board's UART to host programs as a real serial port would.
//! This crate holds the parts that do not depend on the firmware itself:
//!
//! - [`physics`]: motors, H-bridges, the rover in its arena, and the IMU,
//!   TOF and current-sense models, stepped by [`physics::Plant`].
//! - [`nvm`]: the settings memory, file-backed so it survives restarts like
//!   flash, or in memory.
//! - [`link`]: byte links a host sees (pseudo-terminal, TCP, in memory) and
//!   the wrappers that pace them at a baud rate or inject faults.
//! - [`trace`]: the JSON Lines event trace.
//! - [`clock`]: virtual time and its mapping to real time (`--speed`).
//! - [`cli`]: the `rover sim` command-line options.
//! - [`signal`]: clean shutdown on SIGINT/SIGTERM.
//! - [`rng`]: the seeded random streams behind every bit of noise.
//!
//! Everything is deterministic under [`cli::SimArgs::seed`]: the same seed
//! and the same host input give the same run, bit for bit.
//!
//! Decision ids such as "D16" refer to `decisions.md`, the project's record
//! of what the vendor's guide leaves open.
#![forbid(unsafe_code)]
#![warn(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing,
        clippy::unreachable,
        clippy::todo,
        clippy::unimplemented
    )
)]

pub mod cli;
pub mod clock;
pub mod link;
pub mod nvm;
pub mod physics;
pub mod rng;
pub mod signal;
pub mod trace;
