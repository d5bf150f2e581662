//! A link that dropped: what the app does while its caller reconnects.
//!
//! The caller says the link is down with [`App::set_reconnecting`] (and
//! again with fresh figures after each attempt), and that it is back with
//! [`App::link_restored`]. Meanwhile the dead-man rules hold:
//!
//! - driving stops at once: held keys are released and the sticks
//!   forgotten ([`Teleop::kill`](crate::Teleop::kill)), so nothing is
//!   driven when the link returns;
//! - drive keys, stick reports and the refresh timer do nothing, so no
//!   command queues up to go out once the link is back;
//! - the quit keys still quit (Kill All Motors first, as always, for the
//!   caller to try) and Space still asks for a kill;
//! - the header says the link is down and when the next attempt is.
//!
//! When the link is back, [`App::link_restored`] returns Kill All Motors to
//! send first when driving is on; the rover moves again only on the
//! operator's next key press or stick movement.
//!
//! ```
//! use std::time::Duration;
//! use roverhat_protocol::command::Command;
//! use roverhat_tui::outage::Reconnecting;
//! use roverhat_tui::{Action, App, Event, Key, Teleop};
//!
//! let ms = Duration::from_millis;
//! let mut app = App::new().with_teleop(Teleop::default());
//! let _ = app.handle_event(ms(0), Event::Key(Key::char('w')));
//! app.set_reconnecting(Reconnecting {
//!     attempts: 1,
//!     next_attempt_in: ms(200),
//!     error: "connection reset".into(),
//! });
//! // Keys and refreshes drive nothing while the link is down.
//! assert!(app.handle_event(ms(10), Event::Key(Key::char('w'))).is_empty());
//! assert!(app.handle_event(ms(300), Event::Tick).is_empty());
//! // Back: a kill goes first, and the next refresh drives zero.
//! assert_eq!(app.link_restored(), vec![Action::Send(Command::KillAll)]);
//! let refresh = app.handle_event(ms(400), Event::Tick);
//! assert!(matches!(refresh[..], [Action::Send(Command::SetAllFinite(m))]
//!     if m.iter().all(|t| t.throttle.get() == 0)));
//! ```

use std::time::Duration;

use roverhat_protocol::command::Command;

use crate::app::{Action, App};
use crate::event::{Event, KeyCode, KeyKind};

/// The link is down and the caller is reconnecting.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Reconnecting {
    /// Attempts made so far.
    pub attempts: u32,
    /// Time until the next attempt.
    pub next_attempt_in: Duration,
    /// Why the link dropped, or why the last attempt failed.
    pub error: String,
}

impl App {
    /// The link is down: stops driving (see the [module docs](self)) and
    /// shows `state` until [`App::link_restored`].
    pub fn set_reconnecting(&mut self, state: Reconnecting) {
        if let Some(tp) = self.teleop.as_mut() {
            // The kill cannot be sent: the board's motor timeouts stop
            // the rover; what matters here is that nothing is held.
            let _ = tp.kill();
        }
        self.reconnecting = Some(state);
    }

    /// The link is back: returns what to send first (Kill All Motors when
    /// driving is on, nothing for a dashboard that only watches).
    pub fn link_restored(&mut self) -> Vec<Action> {
        if self.reconnecting.take().is_none() || self.quit {
            return Vec::new();
        }
        match self.teleop.as_mut() {
            Some(tp) => vec![Action::Send(tp.kill())],
            None => Vec::new(),
        }
    }

    /// The reconnect state, while the link is down.
    #[must_use]
    pub fn reconnecting(&self) -> Option<&Reconnecting> {
        self.reconnecting.as_ref()
    }

    /// Input while the link is down: only quitting and kill requests.
    pub(crate) fn handle_while_down(&mut self, event: Event) -> Vec<Action> {
        match event {
            Event::Key(k) if k.kind != KeyKind::Release => {
                let quit = k.is_ctrl_c()
                    || (!k.has_command_modifier()
                        && matches!(k.code, KeyCode::Esc | KeyCode::Char('q' | 'Q')));
                if quit {
                    vec![Action::Send(self.shutdown()), Action::Quit]
                } else if k.code == KeyCode::Char(' ') && !k.has_command_modifier() {
                    vec![Action::Send(self.kill_now())]
                } else {
                    Vec::new()
                }
            }
            Event::Kill => vec![Action::Send(self.kill_now())],
            Event::Tick => {
                self.history.trim(self.now);
                Vec::new()
            }
            _ => Vec::new(),
        }
    }

    fn kill_now(&mut self) -> Command {
        match self.teleop.as_mut() {
            Some(tp) => tp.kill(),
            None => Command::KillAll,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Key, Sticks};
    use crate::Teleop;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn down() -> Reconnecting {
        Reconnecting {
            attempts: 0,
            next_attempt_in: ms(100),
            error: "gone".into(),
        }
    }

    #[test]
    fn nothing_drives_while_down_and_quit_still_quits() {
        let mut app = App::new().with_teleop(Teleop::default());
        let _ = app.handle_event(ms(0), Event::Key(Key::char('w')));
        app.set_reconnecting(down());
        // No timer runs: the caller waits for its next attempt, not for us.
        assert_eq!(app.next_wakeup(), None);
        for (i, ev) in [
            Event::Key(Key::char('w')),
            Event::Key(Key::new(KeyCode::Up)),
            Event::Key(Key::char('t')),
            Event::Gamepad(Sticks {
                ly: 32767,
                ..Sticks::CENTRED
            }),
            Event::Tick,
            Event::FocusLost,
        ]
        .into_iter()
        .enumerate()
        {
            assert!(
                app.handle_event(ms(10 + i as u64 * 100), ev).is_empty(),
                "{ev:?}"
            );
        }
        assert_eq!(
            app.handle_event(ms(900), Event::Key(Key::char(' '))),
            vec![Action::Send(Command::KillAll)]
        );
        assert_eq!(
            app.handle_event(ms(950), Event::Key(Key::char('q'))),
            vec![Action::Send(Command::KillAll), Action::Quit]
        );
        assert!(app.should_quit());
        assert!(app.link_restored().is_empty(), "quit: nothing more to send");
    }

    #[test]
    fn back_up_drives_only_on_a_new_key() {
        let mut app = App::new().with_teleop(Teleop::default());
        let _ = app.handle_event(ms(0), Event::Key(Key::char('w')));
        app.set_reconnecting(down());
        assert_eq!(app.link_restored(), vec![Action::Send(Command::KillAll)]);
        assert!(app.reconnecting().is_none());
        // The key held before the outage is forgotten.
        let acts = app.handle_event(ms(300), Event::Tick);
        assert!(
            acts.iter().all(|a| match a {
                Action::Send(Command::SetAllFinite(m)) => m.iter().all(|t| t.throttle.get() == 0),
                _ => false,
            }),
            "{acts:?}"
        );
        let acts = app.handle_event(ms(310), Event::Key(Key::char('w')));
        assert!(
            matches!(acts[..], [Action::Send(Command::SetAllFinite(m))] if m[0].throttle.get() == 50),
            "{acts:?}"
        );
        // A dashboard that only watches sends nothing on its return.
        let mut app = App::new();
        app.set_reconnecting(down());
        assert!(app.link_restored().is_empty());
        assert!(app.link_restored().is_empty());
    }
}
