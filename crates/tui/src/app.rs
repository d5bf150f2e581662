//! The dashboard application: events in, actions out, a widget to draw.
//!
//! [`App`] follows the shape of ratatui's example apps: the caller owns the
//! terminal and the event loop, hands every input to [`App::handle_event`]
//! and carries out the [`Action`]s it returns, in order, then draws the app
//! with `frame.render_widget(&app, frame.area())`.
//!
//! Keys of the dashboard itself:
//!
//! | key | effect |
//! |---|---|
//! | `q`, `Esc`, `Ctrl-C` | quit: Kill All Motors, then [`Action::Quit`] |
//! | `Space` | Kill All Motors |
//! | `t` | telemetry on/off (Control Telemetry, 0x0019) |
//!
//! With a [`Teleop`] attached ([`App::with_teleop`]) its driving keys work
//! too (see [`crate::teleop`]).

use std::time::Duration;

use roverhat_protocol::command::{Command, Switch};

use crate::event::{Event, Key, KeyCode, KeyKind};
use crate::model::{DeviceInfo, History, LinkHealth, Sample};
use crate::teleop::{KeyEffect, Teleop};

/// Something the caller must do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Send this command to the board now (a drive refresh, Kill All
    /// Motors, Control Telemetry).
    Send(Command),
    /// Leave: restore the terminal and exit. Always comes after a
    /// `Send(Command::KillAll)` in the same list.
    Quit,
}

/// What the app draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum View {
    /// Charts, gauges, link statistics and LEDs (`rover dashboard`).
    #[default]
    Dashboard,
    /// A compact driving view with the link statistics (`rover teleop`).
    Teleop,
}

/// The dashboard's state; see the [module docs](self).
#[derive(Debug, Clone, Default)]
pub struct App {
    pub(crate) view: View,
    pub(crate) history: History,
    pub(crate) link: Option<LinkHealth>,
    pub(crate) device: DeviceInfo,
    pub(crate) teleop: Option<Teleop>,
    pub(crate) now: Duration,
    pub(crate) quit: bool,
    /// The twin's arena and pose, when the board is a simulated one.
    pub(crate) arena: Option<crate::arena::ArenaView>,
    /// Set while the link is down and the caller reconnects.
    pub(crate) reconnecting: Option<crate::outage::Reconnecting>,
}

impl App {
    /// A dashboard with no data and driving disabled.
    #[must_use]
    pub fn new() -> App {
        App::default()
    }

    /// Enables driving with `teleop` (drive while watching).
    #[must_use]
    pub fn with_teleop(mut self, teleop: Teleop) -> App {
        self.teleop = Some(teleop);
        self
    }

    /// Draws `view`.
    #[must_use]
    pub fn with_view(mut self, view: View) -> App {
        self.view = view;
        self
    }

    /// The current view.
    #[must_use]
    pub fn view(&self) -> View {
        self.view
    }

    /// The attached teleop, if driving is enabled.
    #[must_use]
    pub fn teleop(&self) -> Option<&Teleop> {
        self.teleop.as_ref()
    }

    /// The attached teleop, to change its mode or speed.
    pub fn teleop_mut(&mut self) -> Option<&mut Teleop> {
        self.teleop.as_mut()
    }

    /// Adds a sensor sample taken at `t`; samples older than 30 s scroll
    /// off the charts.
    pub fn push_sample(&mut self, t: Duration, sample: Sample) {
        self.now = self.now.max(t);
        self.history.push(t, sample);
        self.history.trim(self.now);
    }

    /// Replaces the link statistics.
    pub fn set_link_stats(&mut self, stats: LinkHealth) {
        self.link = Some(stats);
    }

    /// Replaces the device information.
    pub fn set_device_info(&mut self, info: DeviceInfo) {
        self.device = info;
    }

    /// The samples on the charts.
    #[must_use]
    pub fn history(&self) -> &History {
        &self.history
    }

    /// The link statistics last set.
    #[must_use]
    pub fn link_stats(&self) -> Option<&LinkHealth> {
        self.link.as_ref()
    }

    /// The device information last set (telemetry reflects `t` presses).
    #[must_use]
    pub fn device_info(&self) -> &DeviceInfo {
        &self.device
    }

    /// The latest time the app has seen.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.now
    }

    /// `true` once the app has asked to quit.
    #[must_use]
    pub fn should_quit(&self) -> bool {
        self.quit
    }

    /// When the app next needs an [`Event::Tick`]: the teleop's next drive
    /// refresh or key expiry. `None` without driving (tick at the redraw
    /// rate then) or after quitting.
    #[must_use]
    pub fn next_wakeup(&self) -> Option<Duration> {
        if self.quit || self.reconnecting.is_some() {
            return None;
        }
        self.teleop.as_ref().and_then(Teleop::next_wakeup)
    }

    /// Stops the motors for good: returns Kill All Motors for the caller to
    /// send before it exits for any reason other than a quit key (SIGTERM,
    /// lost terminal, an error). After this the app emits nothing.
    pub fn shutdown(&mut self) -> Command {
        self.quit = true;
        match self.teleop.as_mut() {
            Some(tp) => tp.shutdown(),
            None => Command::KillAll,
        }
    }

    /// Handles one input that arrived at `now`; returns what the caller
    /// must do, in order.
    pub fn handle_event(&mut self, now: Duration, event: Event) -> Vec<Action> {
        if self.quit {
            return Vec::new();
        }
        self.now = self.now.max(now);
        if self.reconnecting.is_some() {
            return self.handle_while_down(event);
        }
        let mut out = Vec::new();
        match event {
            Event::Key(key) => self.on_key(now, &key, &mut out),
            Event::Tick => {
                self.history.trim(self.now);
            }
            Event::Gamepad(sticks) => {
                if let Some(cmd) = self.teleop.as_mut().and_then(|t| t.set_sticks(now, sticks)) {
                    out.push(Action::Send(cmd));
                }
            }
            Event::Kill => out.push(Action::Send(self.kill())),
            Event::FocusLost => {
                if let Some(cmd) = self.teleop.as_mut().and_then(|t| t.release_all(now)) {
                    out.push(Action::Send(cmd));
                }
            }
        }
        // Timers run after every input, so a refresh that fell due while
        // keys were arriving is never skipped.
        if let Some(cmd) = self.teleop.as_mut().and_then(|t| t.tick(now)) {
            out.push(Action::Send(cmd));
        }
        out
    }

    fn kill(&mut self) -> Command {
        match self.teleop.as_mut() {
            Some(tp) => tp.kill(),
            None => Command::KillAll,
        }
    }

    fn on_key(&mut self, now: Duration, key: &Key, out: &mut Vec<Action>) {
        let quit_key = key.is_ctrl_c()
            || (!key.has_command_modifier()
                && matches!(key.code, KeyCode::Esc | KeyCode::Char('q' | 'Q')));
        if quit_key && key.kind != KeyKind::Release {
            out.push(Action::Send(self.shutdown()));
            out.push(Action::Quit);
            return;
        }
        if let Some(tp) = self.teleop.as_mut() {
            match tp.handle_key(now, key) {
                KeyEffect::Send(cmd) => {
                    out.push(Action::Send(cmd));
                    return;
                }
                KeyEffect::Handled => return,
                KeyEffect::Ignored => {}
            }
        }
        if key.kind == KeyKind::Release || key.has_command_modifier() {
            return;
        }
        match key.code {
            KeyCode::Char(' ') => out.push(Action::Send(self.kill())),
            KeyCode::Char('t' | 'T') => {
                self.device.telemetry = !self.device.telemetry;
                let switch = Switch::from(self.device.telemetry);
                out.push(Action::Send(Command::ControlTelemetry(switch)));
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Modifiers;
    use crate::event::Sticks;
    use roverhat_protocol::command::Throttle;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn key(app: &mut App, at: u64, k: Key) -> Vec<Action> {
        app.handle_event(ms(at), Event::Key(k))
    }

    fn throttles(actions: &[Action]) -> Vec<[i8; 4]> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Send(Command::SetAllFinite(m)) => Some(m.map(|x| x.throttle.get())),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn quit_keys_kill_first() {
        let quits = [
            Key::char('q'),
            Key::char('Q'),
            Key::new(KeyCode::Esc),
            Key::ctrl('c'),
            Key::char('C').with_modifiers(Modifiers::CTRL | Modifiers::SHIFT),
        ];
        for k in quits {
            for with_teleop in [false, true] {
                let mut app = App::new();
                if with_teleop {
                    app = app.with_teleop(Teleop::default());
                    let _ = key(&mut app, 0, Key::char('w'));
                }
                let actions = key(&mut app, 10, k);
                assert_eq!(
                    actions,
                    vec![Action::Send(Command::KillAll), Action::Quit],
                    "{k:?} teleop {with_teleop}"
                );
                assert!(app.should_quit());
                // Nothing after quitting.
                assert!(app.handle_event(ms(500), Event::Tick).is_empty());
                assert!(key(&mut app, 600, Key::char('w')).is_empty());
                assert_eq!(app.next_wakeup(), None);
            }
        }
    }

    #[test]
    fn ctrl_other_letters_do_not_quit() {
        let mut app = App::new();
        assert!(key(&mut app, 0, Key::ctrl('q')).is_empty());
        assert!(key(&mut app, 0, Key::ctrl('t')).is_empty());
        assert!(!app.should_quit());
    }

    #[test]
    fn space_kills_with_and_without_teleop() {
        let mut app = App::new();
        assert_eq!(
            key(&mut app, 0, Key::char(' ')),
            vec![Action::Send(Command::KillAll)]
        );
        let mut app = App::new().with_teleop(Teleop::default());
        let _ = app.handle_event(ms(0), Event::Tick);
        let _ = key(&mut app, 10, Key::new(KeyCode::Up));
        assert_eq!(
            key(&mut app, 20, Key::char(' ')),
            vec![Action::Send(Command::KillAll)]
        );
        assert_eq!(
            app.handle_event(ms(20), Event::Kill),
            vec![Action::Send(Command::KillAll)]
        );
        assert!(!app.should_quit());
        // The next refresh drives nothing.
        assert_eq!(
            throttles(&app.handle_event(ms(200), Event::Tick)),
            vec![[0; 4]]
        );
    }

    #[test]
    fn telemetry_toggles() {
        let mut app = App::new();
        assert_eq!(
            key(&mut app, 0, Key::char('t')),
            vec![Action::Send(Command::ControlTelemetry(Switch::On))]
        );
        assert!(app.device_info().telemetry);
        assert_eq!(
            key(&mut app, 0, Key::char('t')),
            vec![Action::Send(Command::ControlTelemetry(Switch::Off))]
        );
        // Driving enabled: t is still telemetry.
        let mut app = App::new().with_teleop(Teleop::default());
        let acts = key(&mut app, 0, Key::char('t'));
        assert_eq!(
            acts.first(),
            Some(&Action::Send(Command::ControlTelemetry(Switch::On)))
        );
    }

    #[test]
    fn dashboard_without_teleop_never_drives() {
        let mut app = App::new();
        for (i, k) in [Key::char('w'), Key::new(KeyCode::Up), Key::char('5')]
            .into_iter()
            .enumerate()
        {
            assert!(key(&mut app, i as u64, k).is_empty());
        }
        assert!(app.handle_event(ms(100), Event::Tick).is_empty());
        assert!(app
            .handle_event(
                ms(100),
                Event::Gamepad(Sticks {
                    ly: 32767,
                    ..Sticks::CENTRED
                })
            )
            .is_empty());
        assert_eq!(app.next_wakeup(), None);
    }

    #[test]
    fn drive_through_the_app_refreshes_each_tick() {
        let mut app = App::new().with_teleop(Teleop::default());
        let mut log = Vec::new();
        let mut now = 0;
        while now <= 1000 {
            if now == 200 {
                log.extend(throttles(&key(&mut app, now, Key::char('w'))));
            }
            let wake = app.next_wakeup().unwrap();
            if ms(now) >= wake {
                log.extend(throttles(&app.handle_event(ms(now), Event::Tick)));
            }
            now += 10;
        }
        // 0, 100 idle; 200 press (sent at once); refreshes to 800 = hold end.
        assert_eq!(log.first(), Some(&[0; 4]));
        assert!(log.contains(&[50, 0, 50, 0]));
        assert_eq!(log.last(), Some(&[0; 4]));
        assert_eq!(log.len(), 11, "{log:?}");
    }

    #[test]
    fn gamepad_and_focus_events_reach_teleop() {
        let mut app = App::new().with_teleop(Teleop::default());
        let _ = app.handle_event(ms(0), Event::Tick);
        let acts = app.handle_event(
            ms(10),
            Event::Gamepad(Sticks {
                ly: -32768,
                ry: 32767,
                ..Sticks::CENTRED
            }),
        );
        assert_eq!(throttles(&acts), vec![[-100, 100, -100, 100]]);
        let _ = key(&mut app, 20, Key::char('w'));
        let acts = app.handle_event(ms(30), Event::FocusLost);
        assert_eq!(throttles(&acts), vec![[-100, 100, -100, 100]]);
    }

    #[test]
    fn shutdown_for_signals() {
        let mut app = App::new().with_teleop(Teleop::default());
        let _ = key(&mut app, 0, Key::char('w'));
        assert_eq!(app.shutdown(), Command::KillAll);
        assert!(app.should_quit());
        assert!(app.teleop().is_some_and(Teleop::is_stopped));
        assert!(app.handle_event(ms(100), Event::Tick).is_empty());
    }

    /// Random key storms (xorshift, fixed seeds) against the dead-man rules.
    #[test]
    fn random_input_keeps_the_dead_man_rules() {
        let keys = [
            Key::char('w'),
            Key::char('s'),
            Key::new(KeyCode::Up),
            Key::new(KeyCode::Down),
            Key::char('a'),
            Key::char('d'),
            Key::new(KeyCode::Left),
            Key::new(KeyCode::Right),
            Key::char('m'),
            Key::char('+'),
            Key::char('-'),
            Key::char('7'),
            Key::char(' '),
            Key::char('t'),
            Key::char('x'),
            Key::char('w').with_kind(KeyKind::Release),
        ];
        for seed in 1..=20u64 {
            let mut rng = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            let mut next = move || {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                rng
            };
            let mut app = App::new().with_teleop(Teleop::default());
            let mut last_drive: Option<u64> = None;
            let mut last_input: u64 = 0;
            for now in (0..10_000u64).step_by(10) {
                let mut actions = app.handle_event(ms(now), Event::Tick);
                if next() % 4 == 0 {
                    let k = keys[(next() % keys.len() as u64) as usize];
                    if k.kind == KeyKind::Press
                        && !matches!(
                            k.code,
                            KeyCode::Char('m' | ' ' | 't' | 'x' | '+' | '-' | '7')
                        )
                    {
                        last_input = now;
                    }
                    actions.extend(key(&mut app, now, k));
                }
                for a in actions {
                    match a {
                        Action::Send(Command::SetAllFinite(m)) => {
                            if let Some(prev) = last_drive {
                                assert!(
                                    now - prev <= 100,
                                    "seed {seed}: gap {} ms at {now}",
                                    now - prev
                                );
                            }
                            last_drive = Some(now);
                            for x in m {
                                assert_eq!(x.timeout.to_wire(), 250);
                                assert!((-100..=100).contains(&x.throttle.get()));
                                if x.throttle.get() != 0 {
                                    assert!(
                                        now - last_input < 600,
                                        "seed {seed}: driving {} ms after the last key",
                                        now - last_input
                                    );
                                }
                            }
                        }
                        Action::Send(Command::KillAll | Command::ControlTelemetry(_)) => {}
                        other => panic!("seed {seed}: unexpected {other:?}"),
                    }
                }
            }
            assert!(last_drive.is_some());
            let end = key(&mut app, 10_000, Key::new(KeyCode::Esc));
            assert_eq!(end, vec![Action::Send(Command::KillAll), Action::Quit]);
        }
    }

    #[test]
    fn samples_scroll_with_time() {
        let mut app = App::new();
        app.push_sample(ms(0), Sample::default());
        app.push_sample(
            ms(1000),
            Sample {
                throttle: [Throttle::MAX; 4],
                ..Sample::default()
            },
        );
        assert_eq!(app.history().len(), 2);
        let _ = app.handle_event(ms(30_500), Event::Tick);
        assert_eq!(app.history().len(), 1);
        let _ = app.handle_event(ms(40_000), Event::Tick);
        assert!(app.history().is_empty());
        assert_eq!(app.now(), ms(40_000));
    }
}
