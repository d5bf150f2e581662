//! The firmware core on a stub board fed an arbitrary script of UART
//! chunks, BLE events, SW1 changes, resets, time steps and NVM or sensor
//! failures; see `roverhat_fuzz::firmware` for the input layout and the
//! invariants checked after every step.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = roverhat_fuzz::firmware::run(data);
});
