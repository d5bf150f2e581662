//! Helpers shared by the integration tests: short timings so that every
//! test finishes in well under a second or two.
#![allow(dead_code)]

use std::time::Duration;

use roverhat::testing::{FakeDevice, Timing};
use roverhat::{Config, Rover, Throttle};

/// Reset windows of 120 ms (settings) and 200 ms (System Reset), BLE
/// telemetry every 40 ms with packet 2 10 ms after packet 1.
pub fn short_timing() -> Timing {
    Timing {
        settings_reset_delay: Duration::from_millis(120),
        system_reset_delay: Duration::from_millis(200),
        telemetry_period: Duration::from_millis(40),
        pair_gap: Duration::from_millis(10),
    }
}

/// A client configuration that matches [`short_timing`], with 30 ms
/// attempts.
pub fn short_config() -> Config {
    Config::default()
        .timeout(Duration::from_millis(30))
        .settings_reset_delay(Duration::from_millis(120))
        .system_reset_delay(Duration::from_millis(200))
        .busy_wait(Duration::from_millis(400))
        .boot_grace(Duration::from_millis(100))
}

/// A fake with short timing and a client over its UART.
pub fn uart() -> (FakeDevice, Rover) {
    let device = FakeDevice::with_timing(short_timing());
    let rover = Rover::new(device.transport()).with_config(short_config());
    (device, rover)
}

/// A fake with short timing and a client over its BLE side.
pub fn ble() -> (FakeDevice, Rover) {
    let device = FakeDevice::with_timing(short_timing());
    let rover = Rover::over_ble(device.ble_link()).with_config(short_config());
    (device, rover)
}

pub fn t(p: i64) -> Throttle {
    Throttle::new(p).unwrap()
}
