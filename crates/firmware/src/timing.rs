//! The device's own delays: the reset window (D10) and the telemetry
//! schedule (D15).
//!
//! [`Timing::BOARD`] is the board's, and what [`Device::new`](crate::Device::new)
//! starts with. Hosts of the core that want shorter windows (tests of
//! programs built on the SDK) set other values with
//! [`Device::set_timing`](crate::Device::set_timing); the rules stay the
//! same, only the lengths change.

use roverhat_protocol::effect::{SETTINGS_RESET_MS, SYSTEM_RESET_MS};

/// Telemetry interval, ms (D15).
pub const TELEMETRY_PERIOD_MS: u64 = 1000;
/// Delay from packet id 1 to packet id 2 of one interval, ms (D15).
pub const TELEMETRY_GAP_MS: u64 = 100;

/// The device's delays, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Timing {
    /// From a successful Set Peripheral State / Set Motor CSA Gains to the
    /// power-on reset (D10).
    pub settings_reset_ms: u64,
    /// From a successful System Reset to the power-on reset (D10).
    pub system_reset_ms: u64,
    /// BLE telemetry interval (D15).
    pub telemetry_period_ms: u64,
    /// From packet id 1 to packet id 2 within an interval (D15); at most
    /// the period.
    pub telemetry_gap_ms: u64,
}

impl Timing {
    /// The board's: 500 ms, 1 s, 1 s, 100 ms.
    pub const BOARD: Timing = Timing {
        settings_reset_ms: SETTINGS_RESET_MS,
        system_reset_ms: SYSTEM_RESET_MS,
        telemetry_period_ms: TELEMETRY_PERIOD_MS,
        telemetry_gap_ms: TELEMETRY_GAP_MS,
    };
}

impl Default for Timing {
    fn default() -> Self {
        Timing::BOARD
    }
}
