//! Integration tests of the digital twin, in one test binary (one link on a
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

mod determinism;
mod floor_ping;
mod golden;
#[cfg(feature = "hci")]
mod hci_reset;
mod pose_trace;
mod serve_e2e;
mod settings_file;
mod tcp_clients;
mod twin;
