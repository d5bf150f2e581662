//! Integration tests of the roverhat SDK, in one test binary (one link on a
//! 2-core machine instead of one a file). Each module was a file of its own;
//! the fault campaigns (`campaign_*.rs`) stay separate binaries, run by
//! `cargo xtask campaigns`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

#[path = "../common/mod.rs"]
mod common;

mod ble;
mod ble_telemetry;
mod deadman;
#[cfg(feature = "sim")]
mod examples;
mod hardware;
#[cfg(feature = "mcap")]
mod record;
mod sim;
mod tcp;
mod uart;
