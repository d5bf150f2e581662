//! Integration tests of roverhat-ble, in one test binary.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::unreachable
)]

#[cfg(feature = "stack")]
mod bumble;
mod controllers;
