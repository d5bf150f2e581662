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
pub mod dashboard_replay;
pub mod demo;
pub mod device;
pub mod fleet;
pub mod frame;
pub mod mqtt;
pub mod ping;
pub mod plot;
pub mod ports;
pub mod record;
pub mod replay;
pub mod serve;
pub mod shell;
pub mod shellgen;
pub mod sim;
pub mod sim_record;
pub mod simfleet;
pub mod teleop;
pub mod watch;
