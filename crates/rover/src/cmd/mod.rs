//! The subcommands of `rover`, one module each. Each has a `run` (or
//! `serve`, `send`) entry point that [`crate::run_on`] dispatches to, and
//! prints through a [`crate::Console`].
//!
//! The modules shared by several subcommands (the vocabulary, links,
//! output formats, the terminal-free session loop) live at the crate root.

#[cfg(feature = "ble")]
pub mod ble;
pub mod bridge;
pub mod dashboard;
pub mod demo;
pub mod device;
pub mod fleet;
pub mod frame;
pub mod mqtt;
pub mod ping;
pub mod ports;
pub mod sim;
pub mod simfleet;
pub mod teleop;
pub mod watch;
