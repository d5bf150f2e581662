//! The trace on UART1: one JSON object a line, in the shapes of
//! `rover sim --trace` (`roverhat_sim::trace`):
//!
//! ```text
//! {"t_ms":1234.500,"event":"motors","throttle":[50,50,-20,0]}
//! {"t_ms":1240.000,"event":"response","command_id":5,"code":0}
//! {"t_ms":1250.000,"event":"frame_dropped","reason":"bad_crc"}
//! {"t_ms":0.000,"event":"reset","cause":"power_on"}
//! ```
//!
//! `t_ms` is the board's time since its last boot.

use core::fmt::{self, Write};

use roverhat_firmware::{Instant, ResetCause};
use roverhat_protocol::command::Throttle;

use crate::cmsdk::Uart;

/// Writes trace lines on a UART.
pub struct Trace(pub Uart);

impl Write for Trace {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.0.write_all(s.as_bytes());
        Ok(())
    }
}

/// `t_ms` with three decimals.
struct Ms(Instant);

impl fmt::Display for Ms {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let us = self.0.as_micros();
        write!(f, "{}.{:03}", us / 1000, us % 1000)
    }
}

impl Trace {
    /// `motors`: the applied throttles of motors 1..=4.
    pub fn motors(&mut self, at: Instant, throttle: [Throttle; 4]) {
        let [m1, m2, m3, m4] = throttle.map(Throttle::get);
        let _ = writeln!(
            self,
            "{{\"t_ms\":{},\"event\":\"motors\",\"throttle\":[{m1},{m2},{m3},{m4}]}}",
            Ms(at)
        );
    }

    /// `response`: the command id answered and the response code.
    pub fn response(&mut self, t: Instant, command_id: u16, code: u16) {
        let _ = writeln!(
            self,
            "{{\"t_ms\":{},\"event\":\"response\",\"command_id\":{command_id},\"code\":{code}}}",
            Ms(t)
        );
    }

    /// `frame_dropped`: a candidate frame was discarded (`bad_crc`, D3, or
    /// `timeout`, D4).
    pub fn frame_dropped(&mut self, t: Instant, reason: &str) {
        let _ = writeln!(
            self,
            "{{\"t_ms\":{},\"event\":\"frame_dropped\",\"reason\":\"{reason}\"}}",
            Ms(t)
        );
    }

    /// `reset`: a power-on reset, with its cause.
    pub fn reset(&mut self, t: Instant, cause: ResetCause) {
        let cause = match cause {
            ResetCause::PowerOn => "power_on",
            ResetCause::External => "external",
            ResetCause::SystemReset => "system_reset",
            ResetCause::SettingsChanged => "settings_changed",
        };
        let _ = writeln!(
            self,
            "{{\"t_ms\":{},\"event\":\"reset\",\"cause\":\"{cause}\"}}",
            Ms(t)
        );
    }
}
