//! A session whose link drops opens it again, with backoff, and keeps the
//! dead-man guarantees meanwhile.
//!
//! While the link is down:
//!
//! - nothing is sent (there is nothing to send it on); the app drives
//!   nothing and shows "LINK DOWN, reconnecting" with the attempt count
//!   ([`roverhat_tui::outage`]); every drive command sent before the drop
//!   carried a short timeout, so the board stops by itself (D8, D21);
//! - attempts follow [`Backoff`]: 100 ms after the drop, then twice as long
//!   each time, at most [`Backoff::MAX`] apart;
//! - the quit keys and signals still end the session; leaving then says
//!   that Kill All Motors could not be sent.
//!
//! Once an attempt succeeds, the session asks the board whether telemetry
//! is on, sends Kill All Motors first when driving is on, and turns
//! telemetry on again if it uses it (a board that rebooted has it off,
//! D12). The rover moves again only on the operator's next key.
//!
//! ```
//! use std::time::Duration;
//! use roverhat_cli::session::reconnect::Backoff;
//!
//! let mut b = Backoff::default();
//! let ms = |v| Duration::from_millis(v);
//! let waits: Vec<Duration> = (0..7).map(|_| b.next_delay()).collect();
//! assert_eq!(waits, [ms(100), ms(200), ms(400), ms(800), ms(1600), ms(2000), ms(2000)]);
//! ```

use std::time::Duration;

use roverhat::sim::SimHandle;
use roverhat::{Command, Error, LinkKind, Rover, Switch};
use roverhat_tui::arena::{ArenaSize, TwinPose};
use roverhat_tui::outage::Reconnecting;
use roverhat_tui::Action;

use super::{Sent, Session, TelemetryUse};
use crate::Failure;

/// Opens the link again: a fresh client, and the twin when the link is
/// the in-process one.
pub type Reopen = Box<dyn FnMut() -> Result<(Rover, Option<SimHandle>), Failure>>;

/// The waits between reconnect attempts: doubling from [`Backoff::FIRST`]
/// up to [`Backoff::MAX`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Backoff {
    tries: u32,
}

impl Backoff {
    /// The wait before the first attempt.
    pub const FIRST: Duration = Duration::from_millis(100);
    /// The longest wait between attempts.
    pub const MAX: Duration = Duration::from_secs(2);

    /// The wait before the next attempt.
    pub fn next_delay(&mut self) -> Duration {
        let d = Self::FIRST
            .saturating_mul(1u32 << self.tries.min(16))
            .min(Self::MAX);
        self.tries = self.tries.saturating_add(1);
        d
    }
}

/// The state of a session whose link is down.
#[derive(Debug)]
pub(super) struct Down {
    /// When the next attempt is due (session time).
    pub(super) next_try: Duration,
    backoff: Backoff,
    attempts: u32,
    /// What ended the link.
    pub(super) error: Error,
    /// Why the last attempt failed.
    last_attempt: Option<String>,
}

/// The arena of a twin.
pub(super) fn arena_of(twin: &SimHandle) -> ArenaSize {
    let a = twin.with_twin(|t| t.plant().config().arena);
    ArenaSize {
        width_m: a.width_m,
        height_m: a.height_m,
    }
}

/// A twin's pose as the dashboard takes it.
pub(super) fn pose_of(p: &roverhat_sim::physics::Pose) -> TwinPose {
    TwinPose {
        x_m: p.x_m,
        y_m: p.y_m,
        heading_deg: p.heading_deg(),
    }
}

impl Session {
    /// Reconnects with `reopen` when the link drops, instead of ending
    /// (see the [module docs](self)).
    #[must_use]
    pub fn with_reconnect(
        mut self,
        reopen: impl FnMut() -> Result<(Rover, Option<SimHandle>), Failure> + 'static,
    ) -> Session {
        self.reopen = Some(Box::new(reopen));
        self
    }

    /// The current-sense gains the board runs with (`--csa-gains`), for
    /// the full scale of the current chart (D16); no command reads them
    /// back. Over the in-process twin its own settings are used instead.
    #[must_use]
    pub fn with_gains(mut self, gains: [roverhat::CsaGain; 4]) -> Session {
        self.gains_given = Some(gains);
        self.gains = gains;
        self
    }

    /// Whether the link is down and the session reconnecting.
    #[must_use]
    pub fn is_reconnecting(&self) -> bool {
        self.down.is_some()
    }

    /// Whether the last command that reached the board and acts on the
    /// motors was Kill All Motors (after [`Session::finish`]: whether
    /// leaving stopped them, as far as the board confirmed).
    #[must_use]
    pub fn motors_stopped(&self) -> bool {
        self.killed
    }

    /// The link failed: reconnect if the session does, else end.
    pub(super) fn lost(&mut self, e: Error) -> Result<(), Failure> {
        if self.reopen.is_none() || self.finished {
            return Err(Failure::Sdk(e));
        }
        let now = self.start.elapsed();
        let mut backoff = Backoff::default();
        let wait = backoff.next_delay();
        self.last_error = Some(e.to_string());
        self.down = Some(Down {
            next_try: now + wait,
            backoff,
            attempts: 0,
            error: e,
            last_attempt: None,
        });
        self.show_down();
        Ok(())
    }

    /// A command the app asked for while the link is down.
    pub(super) fn not_sent(&mut self, cmd: Command) {
        self.log.push(Sent {
            at: self.start.elapsed(),
            command: cmd,
            error: Some(String::from("not sent: the link is down (reconnecting)")),
        });
    }

    /// Tries the link again when an attempt is due.
    pub(super) fn reconnect_if_due(&mut self) {
        let now = self.start.elapsed();
        let due = self.down.as_ref().is_some_and(|d| now >= d.next_try);
        if !due || self.finished {
            self.show_down();
            return;
        }
        let Some(reopen) = self.reopen.as_mut() else {
            return;
        };
        let outcome = reopen().and_then(|(rover, twin)| {
            self.rover = rover;
            if let Some(t) = twin {
                self.arena = Some(arena_of(&t));
                self.twin = Some(t);
            }
            self.rejoin().map_err(Failure::Sdk)
        });
        match outcome {
            Ok(()) => self.down = None,
            Err(f) => {
                if let Some(d) = self.down.as_mut() {
                    d.attempts = d.attempts.saturating_add(1);
                    d.last_attempt = Some(f.to_string());
                    d.next_try = self.start.elapsed() + d.backoff.next_delay();
                }
                self.show_down();
            }
        }
    }

    /// On a fresh link: find out about telemetry, stop the motors when
    /// driving is on, and put telemetry as the session wants it.
    fn rejoin(&mut self) -> Result<(), Error> {
        let on = match self.rover.link_kind() {
            LinkKind::Stream => !self.rover.read_sensors()?.is_blank(),
            LinkKind::Ble => false,
        };
        self.telemetry_on = on;
        for action in self.app.link_restored() {
            if let Action::Send(cmd) = action {
                self.send_now(cmd)?;
            }
        }
        if self.config.telemetry == TelemetryUse::Enable && !on {
            self.send_now(Command::ControlTelemetry(Switch::On))?;
        }
        Ok(())
    }

    fn show_down(&mut self) {
        let now = self.start.elapsed();
        if let Some(d) = &self.down {
            self.app.set_reconnecting(Reconnecting {
                attempts: d.attempts,
                next_attempt_in: d.next_try.saturating_sub(now),
                error: d
                    .last_attempt
                    .clone()
                    .unwrap_or_else(|| d.error.to_string()),
            });
        }
    }
}
