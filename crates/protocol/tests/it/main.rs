//! Integration tests of roverhat-protocol, in one test binary (one link on a
//! 2-core machine instead of one a file). Each module was a file of its own;
//! the fault campaigns (`campaign_*.rs`) stay separate binaries, run by
//! `cargo xtask campaigns`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod bench_inputs;
mod d3_previous;
mod doc_frames;
mod prop;
