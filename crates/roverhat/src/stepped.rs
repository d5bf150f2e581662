//! The digital twin in virtual time: a [`Transport`] to a simulated board
//! whose clock moves only when the program says so.
//!
//! [`SimHandle`](crate::sim::SimHandle) runs its twin in step with the wall
//! clock, which suits demos and interactive use but not a program that must
//! give the same result every time it runs. A [`SteppedTwin`] holds the
//! same [`Twin`] (the firmware core on the physics model) and never looks
//! at the wall clock:
//!
//! - [`SteppedTwin::step`] moves virtual time forward: the rover drives,
//!   the board's timers (motor timeouts, resets) fire on the way;
//! - a [`Rover`](crate::Rover) over [`SteppedTwin::transport`] has each
//!   command answered at the twin's current virtual time, so sending
//!   commands does not move the clock.
//!
//! The twin is deterministic, so the same seed, the same commands and the
//! same steps give the same answers and sensor readings, bit for bit.
//!
//! A read with nothing to give returns at once, as if its deadline had
//! passed: nothing can arrive while virtual time stands still. The client
//! keeps its own timing on the wall clock (latencies, retries), so it
//! should run with [`SteppedTwin::client_config`], which never waits out a
//! reset window on the host's clock: a command sent inside one is answered
//! `BUSY` by the board (D10) and reported as [`Error::Busy`](crate::Error)
//! at once; step past the window and send again.
//!
//! ```
//! use roverhat::stepped::SteppedTwin;
//! use roverhat::sim::TwinConfig;
//! use roverhat::{Rover, Switch, Throttle};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = || -> Result<[i16; 3], Box<dyn std::error::Error>> {
//!     let twin = SteppedTwin::new(TwinConfig::default().with_seed(3))?;
//!     let mut rover = Rover::new(twin.transport()).with_config(SteppedTwin::client_config());
//!     rover.set_telemetry(Switch::On)?;
//!     rover.set_all([Throttle::new(60)?; 4])?;
//!     twin.step(Duration::from_millis(500));
//!     assert!(twin.view().pose.x_m > 1.5); // it drove off the centre line
//!     Ok(rover.read_sensors()?.raw.accel)
//! };
//! assert_eq!(run()?, run()?);
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::io;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use crate::client::Config;
use crate::transport::{take_pending, Transport};

pub use roverhat_sim::twin::{Twin, TwinConfig, TwinError, TwinView};

/// How far ahead of the host's clock [`SteppedTwin::client_config`] puts
/// the resets the client expects: far enough that it never waits for one.
const NEVER: Duration = Duration::from_secs(100 * 365 * 24 * 3600);

/// A twin stepped in virtual time; see the [module docs](self). Handles are
/// cheap clones of one twin.
#[derive(Clone)]
pub struct SteppedTwin {
    twin: Arc<Mutex<Twin>>,
}

impl std::fmt::Debug for SteppedTwin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SteppedTwin")
            .field("t_us", &self.now_us())
            .finish_non_exhaustive()
    }
}

impl SteppedTwin {
    /// A fresh twin from `config`, at virtual time 0.
    ///
    /// # Errors
    /// [`TwinError`] if the twin cannot be built.
    pub fn new(config: TwinConfig) -> Result<SteppedTwin, TwinError> {
        Ok(SteppedTwin::from_twin(Twin::new(config)?))
    }

    /// Steps `twin` from its current virtual time.
    #[must_use]
    pub fn from_twin(twin: Twin) -> SteppedTwin {
        SteppedTwin {
            twin: Arc::new(Mutex::new(twin)),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Twin> {
        self.twin.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Moves virtual time forward by `d` (saturating at the end of time).
    pub fn step(&self, d: Duration) {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let mut t = self.lock();
        let to = t.now().saturating_add(us);
        t.advance_to(to);
    }

    /// Moves virtual time forward to `t_us` (a time in the past does
    /// nothing).
    pub fn advance_to(&self, t_us: u64) {
        self.lock().advance_to(t_us);
    }

    /// The virtual time, µs.
    #[must_use]
    pub fn now_us(&self) -> u64 {
        self.lock().now()
    }

    /// What the twin is doing.
    #[must_use]
    pub fn view(&self) -> TwinView {
        self.lock().view()
    }

    /// Runs `f` on the twin (for anything the transport does not offer).
    pub fn with_twin<R>(&self, f: impl FnOnce(&mut Twin) -> R) -> R {
        f(&mut self.lock())
    }

    /// The board's UART.
    #[must_use]
    pub fn transport(&self) -> SteppedTransport {
        SteppedTransport {
            twin: self.clone(),
            pending: VecDeque::new(),
        }
    }

    /// The client configuration for a stepped twin: a `BUSY` answer is
    /// reported at once instead of waited out, the client never expects a
    /// reset on its own clock (the twin resets in virtual time, when
    /// stepped), and telemetry is not turned back on behind the program's
    /// back. Everything the client sends is then decided by the program's
    /// calls alone.
    #[must_use]
    pub fn client_config() -> Config {
        Config {
            busy_wait: Duration::ZERO,
            busy_poll: Duration::ZERO,
            boot_grace: Duration::ZERO,
            settings_reset_delay: NEVER,
            system_reset_delay: NEVER,
            restore_telemetry: false,
            ..Config::default()
        }
    }
}

/// The UART of a [`SteppedTwin`]'s board: bytes written reach the board at
/// its current virtual time; a read takes what it answered, at once.
#[derive(Debug)]
pub struct SteppedTransport {
    twin: SteppedTwin,
    pending: VecDeque<u8>,
}

impl Transport for SteppedTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut t = self.twin.lock();
        let now = t.now();
        t.uart_input(now, bytes);
        Ok(())
    }

    /// Never waits: virtual time does not move while the client reads, so
    /// what has not arrived will not arrive before `deadline`.
    fn read(&mut self, buf: &mut [u8], _deadline: Instant) -> io::Result<usize> {
        if self.pending.is_empty() {
            self.pending.extend(self.twin.lock().take_uart_output());
        }
        Ok(take_pending(&mut self.pending, buf))
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        let n = self.pending.len() + self.twin.lock().take_uart_output().len();
        self.pending.clear();
        Ok(n)
    }

    fn describe(&self) -> String {
        String::from("twin (UART, virtual time)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CommandId, Error, Peripheral, Rover, Switch, Throttle};

    fn rover(seed: u64) -> (SteppedTwin, Rover) {
        let twin = SteppedTwin::new(TwinConfig::default().with_seed(seed)).unwrap();
        let rover = Rover::new(twin.transport()).with_config(SteppedTwin::client_config());
        (twin, rover)
    }

    fn trajectory(seed: u64) -> Vec<[i16; 6]> {
        let (twin, mut rover) = rover(seed);
        rover.set_telemetry(Switch::On).unwrap();
        let mut out = Vec::new();
        for i in 0..20 {
            rover.set_all([Throttle::new(i * 5).unwrap(); 4]).unwrap();
            twin.step(Duration::from_millis(50));
            let r = rover.read_sensors().unwrap();
            let [a, b, c] = r.raw.accel;
            let [d, e, f] = r.raw.gyro;
            out.push([a, b, c, d, e, f]);
        }
        out
    }

    #[test]
    fn same_seed_same_readings() {
        assert_eq!(trajectory(11), trajectory(11));
        assert_ne!(trajectory(11), trajectory(12));
    }

    #[test]
    fn commands_do_not_move_the_clock() {
        let (twin, mut rover) = rover(1);
        for _ in 0..10 {
            rover.nop().unwrap();
        }
        assert_eq!(twin.now_us(), 0);
        twin.step(Duration::from_millis(1500));
        assert_eq!(twin.now_us(), 1_500_000);
    }

    #[test]
    fn reset_window_answers_busy_until_stepped_past() {
        let (twin, mut rover) = rover(1);
        rover.set_telemetry(Switch::On).unwrap();
        rover.set_peripheral(Peripheral::Modi, Switch::On).unwrap();
        // D10: inside the 500 ms window everything but NOP and Kill is BUSY.
        let err = rover.set_all([Throttle::new(10).unwrap(); 4]).unwrap_err();
        assert!(
            matches!(
                err,
                Error::Busy {
                    command: CommandId::SetAll,
                    ..
                }
            ),
            "{err}"
        );
        rover.kill().unwrap();
        twin.step(Duration::from_millis(600));
        rover.set_all([Throttle::new(10).unwrap(); 4]).unwrap();
        assert_eq!(twin.view().throttles, [10; 4]);
        // D12: the reset turned telemetry off; the client did not turn it back on.
        assert_eq!(twin.view().telemetry, Switch::Off);
        assert!(rover.read_sensors().unwrap().is_blank());
    }

    #[test]
    fn motor_timeouts_run_in_virtual_time() {
        use crate::{Millis, TimedThrottle, Timeout};
        let (twin, mut rover) = rover(1);
        let t = TimedThrottle::new(
            Throttle::new(40).unwrap(),
            Timeout::After(Millis::new(200).unwrap()),
        );
        rover.set_all_finite([t; 4]).unwrap();
        twin.step(Duration::from_millis(199));
        assert_eq!(twin.view().throttles, [40; 4]);
        twin.step(Duration::from_millis(2));
        assert_eq!(twin.view().throttles, [0; 4]);
    }
}
