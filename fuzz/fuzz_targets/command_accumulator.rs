//! Command frames (27 bytes) reassembled from arbitrary bytes, chunks and
//! arrival times; see `roverhat_fuzz::accumulate` for the input layout and
//! the invariants checked.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    roverhat_fuzz::accumulate::<{ roverhat_protocol::frame::COMMAND_FRAME_LEN }>(data);
});
