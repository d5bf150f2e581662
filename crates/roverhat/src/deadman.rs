//! A dead-man's switch: motors run only while the host keeps saying so.
//!
//! The UART has no notion of a link that can drop (D21), so a host that
//! crashes mid-drive would leave the rover driving. [`DeadMan`] drives with
//! Set All Motor Throttles (Finite) (0x0014) and a short timeout on every
//! motor, and refreshes it well before it runs out. The timers run on the
//! board (D8), so:
//!
//! - **If the host stops refreshing for any reason** (the process crashed
//!   or was killed, the machine froze, the cable came out, the link lost
//!   every frame), every motor stops at most `timeout` after the last
//!   refresh that reached the board. Nothing on the host has to run for
//!   that to happen.
//! - **A normal end** (the guard dropped, also when unwinding from a panic)
//!   sends Kill All Motors at once, so the rover does not coast for the
//!   rest of the timeout. This part is best effort: it needs a live link.
//! - **While refreshes arrive**, the throttles hold. A refresh that needs
//!   retries arrives later; if the retries take longer than the slack
//!   (`timeout` minus the refresh period) the motors stop briefly, which
//!   errs on the safe side.
//!
//! The default is a 250 ms timeout refreshed every 100 ms, which leaves
//! room for one lost refresh and its retry. Call [`DeadMan::tick`] in the
//! control loop (it refreshes when due) or [`DeadMan::refresh`] at your own
//! pace; [`DeadMan::drive`] sets new throttles and counts as a refresh.
//!
//! ```
//! use roverhat::{DeadMan, Rover, Throttle, testing::FakeDevice};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let device = FakeDevice::new();
//! let mut rover = Rover::new(device.transport());
//! {
//!     let mut guard = DeadMan::new(&mut rover, Duration::from_millis(250))?;
//!     guard.drive([Throttle::new(40)?; 4])?;
//!     assert_eq!(device.motors(), [40; 4]);
//!     guard.tick()?; // refreshes once 100 ms have passed
//! } // dropped: Kill All Motors
//! assert_eq!(device.motors(), [0; 4]);
//! # Ok(())
//! # }
//! ```

use std::time::{Duration, Instant};

use roverhat_protocol::command::{Millis, Throttle, TimedThrottle, Timeout};

use crate::client::{Reply, Rover};
use crate::Error;

/// The default dead-man timeout.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(250);

/// Drives the motors with board-side timeouts and stops them when dropped;
/// see the [module docs](self) for the guarantees.
#[derive(Debug)]
pub struct DeadMan<'r> {
    rover: &'r mut Rover,
    timeout: Millis,
    refresh_every: Duration,
    throttles: [Throttle; 4],
    last_refresh: Option<Instant>,
}

impl<'r> DeadMan<'r> {
    /// A guard over `rover` whose motors stop `timeout` after the last
    /// refresh. The refresh period is 40 % of the timeout (100 ms for
    /// 250 ms). Nothing is sent until [`DeadMan::drive`].
    ///
    /// # Errors
    /// [`Error::Invalid`] for a timeout under 1 ms or over 2^31-1 ms.
    pub fn new(rover: &'r mut Rover, timeout: Duration) -> Result<DeadMan<'r>, Error> {
        let ms = u64::try_from(timeout.as_millis()).unwrap_or(u64::MAX);
        let timeout = Millis::new(ms)?;
        Ok(DeadMan {
            rover,
            timeout,
            refresh_every: Duration::from_millis(u64::from(timeout.get()) * 2 / 5),
            throttles: [Throttle::ZERO; 4],
            last_refresh: None,
        })
    }

    /// Changes the refresh period (it should stay well under the timeout).
    #[must_use]
    pub fn refresh_every(mut self, period: Duration) -> Self {
        self.refresh_every = period;
        self
    }

    /// The board-side timeout.
    #[must_use]
    pub fn timeout(&self) -> Duration {
        Duration::from_millis(u64::from(self.timeout.get()))
    }

    /// The refresh period.
    #[must_use]
    pub fn period(&self) -> Duration {
        self.refresh_every
    }

    /// The throttles being held.
    #[must_use]
    pub fn throttles(&self) -> [Throttle; 4] {
        self.throttles
    }

    /// When the next refresh is due (now if none was sent yet).
    #[must_use]
    pub fn next_refresh(&self) -> Instant {
        self.last_refresh
            .map_or_else(Instant::now, |t| t + self.refresh_every)
    }

    /// Sets all four throttles, each for the timeout, and counts as a
    /// refresh.
    ///
    /// # Errors
    /// As [`Rover::set_all_finite`].
    pub fn drive(&mut self, throttles: [Throttle; 4]) -> Result<Reply, Error> {
        self.throttles = throttles;
        self.refresh()
    }

    /// Sends the held throttles again, restarting the board's timers.
    ///
    /// # Errors
    /// As [`Rover::set_all_finite`].
    pub fn refresh(&mut self) -> Result<Reply, Error> {
        let timeout = Timeout::After(self.timeout);
        let motors = self.throttles.map(|t| TimedThrottle::new(t, timeout));
        let sent = Instant::now();
        let reply = self.rover.set_all_finite(motors)?;
        self.last_refresh = Some(sent);
        Ok(reply)
    }

    /// Refreshes if the period has passed since the last refresh; call it
    /// from the control loop.
    ///
    /// # Errors
    /// As [`DeadMan::refresh`].
    pub fn tick(&mut self) -> Result<Option<Reply>, Error> {
        match self.last_refresh {
            Some(t) if t.elapsed() < self.refresh_every => Ok(None),
            _ => self.refresh().map(Some),
        }
    }

    /// Stops the motors now (Kill All Motors); the guard stays usable and
    /// holds zero throttles.
    ///
    /// # Errors
    /// As [`Rover::kill`].
    pub fn stop(&mut self) -> Result<Reply, Error> {
        self.throttles = [Throttle::ZERO; 4];
        self.rover.kill()
    }

    /// The client, for other commands (reading sensors, say) between
    /// refreshes.
    pub fn rover(&mut self) -> &mut Rover {
        self.rover
    }
}

impl Drop for DeadMan<'_> {
    fn drop(&mut self) {
        // Best effort: if the link is gone, the board's timers stop the
        // motors within the timeout anyway.
        let _ = self.rover.kill();
    }
}
