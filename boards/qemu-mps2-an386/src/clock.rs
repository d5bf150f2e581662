//! The core's [`Instant`] from timer 0, free-running at 25 MHz.
//!
//! The 32-bit counter wraps every 171.8 s; [`Clock::now`] extends it to 64
//! bits in software, which is exact as long as it is called at least once a
//! wrap. The main loop never sleeps longer than [`MAX_SLEEP_US`], so it is.

use roverhat_firmware::Instant;

use crate::cmsdk::{Timer, SYSCLK_HZ};

/// Ticks per microsecond.
pub const TICKS_PER_US: u64 = SYSCLK_HZ as u64 / 1_000_000;
/// The longest the main loop sleeps, microseconds (well under one wrap).
pub const MAX_SLEEP_US: u64 = 10_000_000;

/// Time since boot.
pub struct Clock {
    timer: Timer,
    last: u32,
    ticks: u64,
}

impl Clock {
    /// Starts `timer` counting; time 0 is now.
    pub fn start(timer: Timer) -> Clock {
        timer.start_free_running();
        Clock {
            timer,
            last: timer.value(),
            ticks: 0,
        }
    }

    /// Now.
    pub fn now(&mut self) -> Instant {
        let raw = self.timer.value();
        // A down-counter: the ticks elapsed are last - raw, modulo 2^32.
        self.ticks = self
            .ticks
            .saturating_add(u64::from(self.last.wrapping_sub(raw)));
        self.last = raw;
        Instant::from_micros(self.ticks / TICKS_PER_US)
    }
}
