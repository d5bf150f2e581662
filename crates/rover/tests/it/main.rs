//! Integration tests of the rover command, in one test binary (one link on a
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

mod arena;
mod browser;
mod busy;
mod cli;
mod cli_args;
mod device;
mod drive;
mod fleet;
mod network;
mod pty;
mod qemu;
mod reconnect;
mod record;
mod serve;
mod session;
mod sim;
mod sim_hci;
