//! Any bytes as a recording file: the reader never panics, and what it
//! accepts holds only our channels, in order, with every message parsed
//! (see `roverhat_fuzz::recording`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    roverhat_fuzz::recording::run(data);
});
