//! Driving from the keyboard or a game controller, with a dead-man by design.
//!
//! [`Teleop`] is a state machine with no clock and no I/O: every input
//! comes with the time it happened (a [`Duration`] since the caller's start
//! point) and every output is a [`Command`] for the caller to send.
//!
//! # Dead-man refresh
//!
//! The rover only moves while drive commands keep coming. Each drive command
//! is Set All Motor Throttles (Finite), 0x0014, with every motor's throttle
//! and a short timeout ([`TeleopConfig::motor_timeout`], 250 ms by default):
//! the device stops each motor by itself when the timeout runs out (D8).
//! [`Teleop::tick`] emits a fresh one every [`TeleopConfig::tick`] (100 ms),
//! well before the last one expires, and at once whenever the throttles
//! change. If the host stops sending (it hangs, crashes, or the cable is
//! pulled) the rover stops within the motor timeout. On UART there is no
//! link to lose, so this is the dead-man the board offers (D21).
//!
//! Call [`Teleop::tick`] whenever [`Teleop::next_wakeup`] is reached (and
//! after any input), and send what it returns.
//!
//! # Keys
//!
//! Terminals send no key-up events: a drive key counts as held for
//! [`TeleopConfig::first_hold`] (600 ms) after its first press, long enough
//! to bridge the pause before the terminal's auto-repeat starts, then for
//! [`TeleopConfig::repeat_hold`] (150 ms) after each repeat. Let go and the
//! throttle is back at zero within that time. A release event, where the
//! terminal reports one, ends the hold at once.
//!
//! | key | tank mode | arcade mode |
//! |---|---|---|
//! | `W` / `S` | left side (motors 1, 3) forward / back | forward / back |
//! | `Up` / `Down` (or `I` / `K`) | right side (motors 2, 4) forward / back | forward / back |
//! | `A` / `D`, `Left` / `Right` | - | turn left / right |
//! | `1`..`9`, `0` | speed 10..90 %, 100 % | same |
//! | `+` / `-` | speed up / down a step | same |
//! | `M` or `Tab` | switch to arcade | switch to tank |
//! | `Space` | kill: Kill All Motors now, keys released | same |
//!
//! Control and Alt combinations never drive.
//!
//! # Game controller
//!
//! Stick values are int16 with up and right positive. Each goes through the
//! dead-zone rule of D20 ([`stick_throttle`]). Tank mode: left stick Y
//! drives motors 1 and 3, right stick Y motors 2 and 4, as the board does
//! in its Central role. Arcade mode: left stick Y is forward/back, right
//! stick X turns. A held keyboard drive key takes precedence over the
//! sticks.
//!
//! # Leaving
//!
//! Before the program ends, for whatever reason, the caller sends the
//! command [`Teleop::shutdown`] returns (Kill All Motors). After it, the
//! teleop emits nothing more.

use std::time::Duration;

use roverhat_protocol::command::{Command, Millis, Throttle, TimedThrottle, Timeout};

use crate::event::{Key, KeyCode, KeyKind};

mod config;

pub use crate::event::Sticks;
pub use config::{ConfigError, DriveMode, Speed, TeleopConfig};

/// Default interval between drive refreshes.
pub const DEFAULT_TICK: Duration = Duration::from_millis(100);
/// Default per-motor timeout carried by each drive command.
pub const DEFAULT_MOTOR_TIMEOUT: Duration = Duration::from_millis(250);
/// Default hold after the first press of a drive key.
pub const DEFAULT_FIRST_HOLD: Duration = Duration::from_millis(600);
/// Default hold after each auto-repeat of a drive key.
pub const DEFAULT_REPEAT_HOLD: Duration = Duration::from_millis(150);

pub use roverhat_protocol::command::{stick_throttle, STICK_FULL};

/// Arcade mixing: `forward` and `turn` (percent, turn right positive) to
/// left and right side throttles.
///
/// Left is `forward + turn`, right is `forward - turn`; when that exceeds
/// the larger of the two inputs both sides are scaled down together, so a
/// turn never drives a side faster than the speed asked for.
///
/// ```
/// use roverhat_tui::teleop::arcade_mix;
/// assert_eq!(arcade_mix(50, 0), (50, 50));
/// assert_eq!(arcade_mix(0, 50), (50, -50));   // spin right in place
/// assert_eq!(arcade_mix(50, 50), (50, 0));    // forward and right
/// ```
#[must_use]
pub fn arcade_mix(forward: i32, turn: i32) -> (i32, i32) {
    let forward = forward.clamp(-100, 100);
    let turn = turn.clamp(-100, 100);
    let (left, right) = (forward + turn, forward - turn);
    let biggest = left.abs().max(right.abs());
    let limit = forward.abs().max(turn.abs());
    if biggest > limit && biggest > 0 {
        (left * limit / biggest, right * limit / biggest)
    } else {
        (left, right)
    }
}

/// What a key did to the teleop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use]
pub enum KeyEffect {
    /// Not a teleop key.
    Ignored,
    /// A teleop key; nothing to send.
    Handled,
    /// A teleop key; send this command now.
    Send(Command),
}

/// One direction held on one control.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Hold {
    /// +1 or -1.
    sign: i32,
    until: Duration,
}

/// Which control a drive key works.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Control {
    /// Tank: left side; arcade: forward/back.
    A,
    /// Tank: right side; arcade: turn.
    B,
}

/// The keyboard and game-controller driving state machine; see the
/// [module docs](self).
#[derive(Debug, Clone)]
pub struct Teleop {
    config: TeleopConfig,
    timeout: Millis,
    mode: DriveMode,
    speed: Speed,
    a: Option<Hold>,
    b: Option<Hold>,
    sticks: Sticks,
    /// When the next refresh is due; `None` before the first tick.
    next_refresh: Option<Duration>,
    /// The throttles of the last drive command emitted.
    sent: [Throttle; 4],
    stopped: bool,
}

impl Default for Teleop {
    fn default() -> Self {
        Teleop::from_valid(TeleopConfig::default(), Millis::MAX)
    }
}

impl Teleop {
    /// A teleop with `config`.
    ///
    /// # Errors
    /// A [`ConfigError`] when the motor timeout does not outlast the refresh
    /// interval or does not fit the command.
    pub fn new(config: TeleopConfig) -> Result<Teleop, ConfigError> {
        let timeout = config.timeout()?;
        Ok(Teleop::from_valid(config, timeout))
    }

    fn from_valid(config: TeleopConfig, fallback: Millis) -> Teleop {
        let timeout = config.timeout().unwrap_or(fallback);
        Teleop {
            config,
            timeout,
            mode: config.mode,
            speed: config.speed,
            a: None,
            b: None,
            sticks: Sticks::CENTRED,
            next_refresh: None,
            sent: [Throttle::ZERO; 4],
            stopped: false,
        }
    }

    /// The settings.
    #[must_use]
    pub fn config(&self) -> &TeleopConfig {
        &self.config
    }

    /// The current mode.
    #[must_use]
    pub fn mode(&self) -> DriveMode {
        self.mode
    }

    /// The current keyboard speed.
    #[must_use]
    pub fn speed(&self) -> Speed {
        self.speed
    }

    /// The sticks as last reported.
    #[must_use]
    pub fn sticks(&self) -> Sticks {
        self.sticks
    }

    /// The throttles of the last drive command emitted (all zero after a
    /// kill).
    #[must_use]
    pub fn last_sent(&self) -> [Throttle; 4] {
        self.sent
    }

    /// `true` after [`Teleop::shutdown`].
    #[must_use]
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// Switches to `mode`; held keys are released.
    pub fn set_mode(&mut self, mode: DriveMode) {
        if mode != self.mode {
            self.mode = mode;
            self.a = None;
            self.b = None;
        }
    }

    /// Sets the keyboard speed.
    pub fn set_speed(&mut self, speed: Speed) {
        self.speed = speed;
    }

    /// The throttles of motors 1..=4 the controls ask for at `now`.
    #[must_use]
    pub fn throttles(&self, now: Duration) -> [Throttle; 4] {
        if self.stopped {
            return [Throttle::ZERO; 4];
        }
        let held = |h: Option<Hold>| h.filter(|h| now < h.until).map_or(0, |h| h.sign);
        let (ka, kb) = (held(self.a), held(self.b));
        let (left, right) = if ka != 0 || kb != 0 {
            let p = self.speed.percent();
            match self.mode {
                DriveMode::Tank => (ka * p, kb * p),
                DriveMode::Arcade => arcade_mix(ka * p, kb * p),
            }
        } else {
            let [_lx, ly, rx, ry] = self.sticks.throttles(&self.config.dead_zones);
            let (ly, rx, ry) = (
                i32::from(ly.get()),
                i32::from(rx.get()),
                i32::from(ry.get()),
            );
            match self.mode {
                DriveMode::Tank => (ly, ry),
                DriveMode::Arcade => arcade_mix(ly, rx),
            }
        };
        let (l, r) = (
            Throttle::saturating(i64::from(left)),
            Throttle::saturating(i64::from(right)),
        );
        // Motors 1 and 3 are the left side, 2 and 4 the right (D20).
        [l, r, l, r]
    }

    /// The drive command for `throttles`: 0x0014 with the motor timeout on
    /// every motor.
    #[must_use]
    pub fn drive_command(&self, throttles: [Throttle; 4]) -> Command {
        let timeout = Timeout::After(self.timeout);
        Command::SetAllFinite(throttles.map(|t| TimedThrottle::new(t, timeout)))
    }

    /// Handles a key at `now`.
    pub fn handle_key(&mut self, now: Duration, key: &Key) -> KeyEffect {
        if self.stopped || key.has_command_modifier() {
            return KeyEffect::Ignored;
        }
        if key.code == KeyCode::Char(' ') {
            if key.kind == KeyKind::Release {
                return KeyEffect::Handled;
            }
            return KeyEffect::Send(self.kill());
        }
        if let Some((control, sign)) = self.drive_key(key.code) {
            self.drive(now, control, sign, key.kind);
            return self.send_if_changed(now);
        }
        if key.kind == KeyKind::Release {
            return KeyEffect::Ignored;
        }
        let handled = match key.code {
            KeyCode::Char('m' | 'M') | KeyCode::Tab => {
                self.set_mode(self.mode.toggled());
                true
            }
            KeyCode::Char('+' | '=') => {
                self.speed = self.speed.up();
                true
            }
            KeyCode::Char('-' | '_') => {
                self.speed = self.speed.down();
                true
            }
            KeyCode::Char('0') => {
                self.speed = Speed::MAX;
                true
            }
            KeyCode::Char(c @ '1'..='9') => {
                let level = c.to_digit(10).and_then(|d| u8::try_from(d).ok());
                if let Some(s) = level.and_then(Speed::new) {
                    self.speed = s;
                }
                true
            }
            _ => false,
        };
        if handled {
            self.send_if_changed(now)
        } else {
            KeyEffect::Ignored
        }
    }

    fn drive_key(&self, code: KeyCode) -> Option<(Control, i32)> {
        let lower = match code {
            KeyCode::Char(c) => KeyCode::Char(c.to_ascii_lowercase()),
            other => other,
        };
        match (self.mode, lower) {
            (DriveMode::Tank, KeyCode::Char('w')) => Some((Control::A, 1)),
            (DriveMode::Tank, KeyCode::Char('s')) => Some((Control::A, -1)),
            (DriveMode::Tank, KeyCode::Up | KeyCode::Char('i')) => Some((Control::B, 1)),
            (DriveMode::Tank, KeyCode::Down | KeyCode::Char('k')) => Some((Control::B, -1)),
            (DriveMode::Arcade, KeyCode::Char('w' | 'i') | KeyCode::Up) => Some((Control::A, 1)),
            (DriveMode::Arcade, KeyCode::Char('s' | 'k') | KeyCode::Down) => Some((Control::A, -1)),
            (DriveMode::Arcade, KeyCode::Char('d') | KeyCode::Right) => Some((Control::B, 1)),
            (DriveMode::Arcade, KeyCode::Char('a') | KeyCode::Left) => Some((Control::B, -1)),
            _ => None,
        }
    }

    fn drive(&mut self, now: Duration, control: Control, sign: i32, kind: KeyKind) {
        let slot = match control {
            Control::A => &mut self.a,
            Control::B => &mut self.b,
        };
        let live = slot.filter(|h| h.sign == sign && now < h.until);
        *slot = match kind {
            KeyKind::Release => {
                if live.is_some() {
                    None
                } else {
                    *slot
                }
            }
            // A repeat, or a press while the same direction is still held,
            // keeps driving; it never shortens the hold.
            KeyKind::Press | KeyKind::Repeat => match live {
                Some(h) => Some(Hold {
                    sign,
                    until: h.until.max(now.saturating_add(self.config.repeat_hold)),
                }),
                None => Some(Hold {
                    sign,
                    until: now.saturating_add(self.config.first_hold),
                }),
            },
        };
    }

    fn send_if_changed(&mut self, now: Duration) -> KeyEffect {
        match self.refresh_if_changed(now) {
            Some(cmd) => KeyEffect::Send(cmd),
            None => KeyEffect::Handled,
        }
    }

    fn refresh_if_changed(&mut self, now: Duration) -> Option<Command> {
        let wanted = self.throttles(now);
        (wanted != self.sent).then(|| self.emit(now, wanted))
    }

    fn emit(&mut self, now: Duration, throttles: [Throttle; 4]) -> Command {
        self.sent = throttles;
        self.next_refresh = Some(now.saturating_add(self.config.tick));
        self.drive_command(throttles)
    }

    /// The game controller now reads `sticks`. Returns a command to send at
    /// once when the throttles change.
    pub fn set_sticks(&mut self, now: Duration, sticks: Sticks) -> Option<Command> {
        self.sticks = sticks;
        if self.stopped {
            return None;
        }
        self.refresh_if_changed(now)
    }

    /// Releases every held key (the terminal lost focus, say). Returns a
    /// command to send at once when the throttles change.
    pub fn release_all(&mut self, now: Duration) -> Option<Command> {
        self.a = None;
        self.b = None;
        if self.stopped {
            return None;
        }
        self.refresh_if_changed(now)
    }

    /// Runs the timers at `now`: returns the drive command to send when a
    /// refresh is due or a key hold has just expired, else `None`.
    ///
    /// A refresh is due on the first tick and then every
    /// [`TeleopConfig::tick`]. Refreshes continue while stopped at zero
    /// throttle, so the device state is always the one last sent.
    pub fn tick(&mut self, now: Duration) -> Option<Command> {
        if self.stopped {
            return None;
        }
        self.expire(now);
        match self.next_refresh {
            Some(due) if now < due => {}
            due => {
                let wanted = self.throttles(now);
                let cmd = self.emit(now, wanted);
                // Keep the cadence when the caller is a little late; after
                // a stall, start it again from now.
                if let Some(due) = due.filter(|d| now < d.saturating_add(self.config.tick)) {
                    self.next_refresh = Some(due.saturating_add(self.config.tick));
                }
                return Some(cmd);
            }
        }
        self.refresh_if_changed(now)
    }

    fn expire(&mut self, now: Duration) {
        for slot in [&mut self.a, &mut self.b] {
            if slot.is_some_and(|h| now >= h.until) {
                *slot = None;
            }
        }
    }

    /// When [`Teleop::tick`] next has something to do: the next refresh or
    /// the end of a key hold, whichever is first. `Some(ZERO)` before the
    /// first tick, `None` after shutdown.
    #[must_use]
    pub fn next_wakeup(&self) -> Option<Duration> {
        if self.stopped {
            return None;
        }
        let refresh = self.next_refresh.unwrap_or(Duration::ZERO);
        let holds = [self.a, self.b].into_iter().flatten().map(|h| h.until);
        Some(holds.fold(refresh, Duration::min))
    }

    /// Stops at once: held keys are released and the sticks forgotten until
    /// they move again; returns Kill All Motors to send now. Driving resumes
    /// with the next key press or stick report.
    pub fn kill(&mut self) -> Command {
        self.a = None;
        self.b = None;
        self.sticks = Sticks::CENTRED;
        self.sent = [Throttle::ZERO; 4];
        Command::KillAll
    }

    /// Ends driving: returns Kill All Motors, which the caller must send
    /// before it exits (on q, Esc, Ctrl-C, SIGTERM, a panic or a lost
    /// terminal alike). After this the teleop ignores keys and emits no
    /// more drive commands.
    pub fn shutdown(&mut self) -> Command {
        let cmd = self.kill();
        self.stopped = true;
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_protocol::command::DeadZones;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn t(p: i64) -> Throttle {
        Throttle::saturating(p)
    }

    /// The throttles carried by a drive command, checking its timeout.
    fn finite(cmd: Command, timeout_ms: u32) -> [i8; 4] {
        match cmd {
            Command::SetAllFinite(m) => {
                for x in m {
                    assert_eq!(
                        x.timeout,
                        Timeout::After(Millis::new(timeout_ms.into()).unwrap())
                    );
                }
                m.map(|x| x.throttle.get())
            }
            other => panic!("expected SetAllFinite, got {other:?}"),
        }
    }

    fn sent(effect: KeyEffect) -> [i8; 4] {
        match effect {
            KeyEffect::Send(cmd) => finite(cmd, 250),
            other => panic!("expected a command, got {other:?}"),
        }
    }

    fn press(tp: &mut Teleop, at: u64, code: KeyCode) -> KeyEffect {
        tp.handle_key(ms(at), &Key::new(code))
    }

    // ---- D20 dead zones ----

    #[test]
    fn d20_dead_zone_boundaries() {
        // At the dead zone: zero. Just above: scaled. Just below: zero.
        for dz in [0u16, 20, 100, 5000] {
            let d = i16::try_from(dz).unwrap();
            assert_eq!(stick_throttle(d, dz), Throttle::ZERO, "at +{dz}");
            assert_eq!(stick_throttle(-d, dz), Throttle::ZERO, "at -{dz}");
            if dz > 0 {
                assert_eq!(stick_throttle(d - 1, dz), Throttle::ZERO, "below +{dz}");
            }
            let above = d + 1;
            let expect = i64::from(above) * 100 / 32767;
            assert_eq!(
                i64::from(stick_throttle(above, dz).get()),
                expect,
                "above +{dz}"
            );
            assert_eq!(
                i64::from(stick_throttle(-above, dz).get()),
                -expect,
                "above -{dz}"
            );
        }
        // Just above the default dead zone the throttle still truncates to 0;
        // 328 is the first value that gives 1 %.
        assert_eq!(stick_throttle(21, 20).get(), 0);
        assert_eq!(stick_throttle(327, 20).get(), 0);
        assert_eq!(stick_throttle(328, 20).get(), 1);
        assert_eq!(stick_throttle(-328, 20).get(), -1);
        assert_eq!(stick_throttle(5001, 5000).get(), 15);
    }

    #[test]
    fn d20_scaling_truncates_and_clamps() {
        assert_eq!(stick_throttle(32767, 20).get(), 100);
        assert_eq!(stick_throttle(-32767, 20).get(), -100);
        // -32768 * 100 / 32767 is -100.003: clamps to -100.
        assert_eq!(stick_throttle(-32768, 20).get(), -100);
        assert_eq!(stick_throttle(-32768, 0).get(), -100);
        // 16383 * 100 / 32767 = 49.998 truncates to 49, not 50.
        assert_eq!(stick_throttle(16383, 20).get(), 49);
        assert_eq!(stick_throttle(-16383, 20).get(), -49);
        // A dead zone of 32768 or more silences the stick entirely.
        assert_eq!(stick_throttle(-32768, 32768).get(), 0);
        assert_eq!(stick_throttle(32767, u16::MAX).get(), 0);
        assert_eq!(stick_throttle(-32768, 32767).get(), -100);
    }

    #[test]
    fn gamepad_tank_maps_left_y_to_1_3_and_right_y_to_2_4() {
        let mut tp = Teleop::default();
        let s = Sticks {
            lx: 30000,
            ly: 16384,
            rx: -30000,
            ry: -32768,
        };
        let cmd = tp.set_sticks(ms(0), s).unwrap();
        assert_eq!(finite(cmd, 250), [50, -100, 50, -100]);
        // X axes do nothing in tank mode.
        let cmd = tp
            .set_sticks(
                ms(10),
                Sticks {
                    lx: 32767,
                    ..Sticks::CENTRED
                },
            )
            .unwrap();
        assert_eq!(finite(cmd, 250), [0; 4]);
    }

    #[test]
    fn gamepad_dead_zones_are_per_axis() {
        let dz = DeadZones {
            left_x: 0,
            left_y: 1000,
            right_x: 0,
            right_y: 10,
        };
        let mut tp = Teleop::new(TeleopConfig::default().dead_zones(dz)).unwrap();
        assert_eq!(
            tp.set_sticks(
                ms(0),
                Sticks {
                    ly: 1000,
                    ry: 1000,
                    ..Sticks::CENTRED
                }
            )
            .map(|c| finite(c, 250)),
            Some([0, 3, 0, 3])
        );
        assert_eq!(
            tp.set_sticks(
                ms(1),
                Sticks {
                    ly: 1001,
                    ry: 10,
                    ..Sticks::CENTRED
                }
            )
            .map(|c| finite(c, 250)),
            Some([3, 0, 3, 0])
        );
        assert_eq!(
            tp.set_sticks(
                ms(2),
                Sticks {
                    ly: -1001,
                    ry: -11,
                    ..Sticks::CENTRED
                }
            )
            .map(|c| finite(c, 250)),
            Some([-3, 0, -3, 0])
        );
        // No change, nothing to send.
        assert_eq!(
            tp.set_sticks(
                ms(3),
                Sticks {
                    ly: -1002,
                    ry: -11,
                    ..Sticks::CENTRED
                }
            ),
            None
        );
    }

    #[test]
    fn gamepad_arcade_uses_left_y_and_right_x() {
        let mut tp = Teleop::new(TeleopConfig::default().mode(DriveMode::Arcade)).unwrap();
        let cmd = tp
            .set_sticks(
                ms(0),
                Sticks {
                    ly: 32767,
                    ..Sticks::CENTRED
                },
            )
            .unwrap();
        assert_eq!(finite(cmd, 250), [100, 100, 100, 100]);
        let cmd = tp
            .set_sticks(
                ms(1),
                Sticks {
                    rx: 16384,
                    ..Sticks::CENTRED
                },
            )
            .unwrap();
        assert_eq!(finite(cmd, 250), [50, -50, 50, -50]);
        let cmd = tp
            .set_sticks(
                ms(2),
                Sticks {
                    ly: 16384,
                    rx: -16384,
                    ..Sticks::CENTRED
                },
            )
            .unwrap();
        assert_eq!(finite(cmd, 250), [0, 50, 0, 50]);
        // Inside the right X dead zone: straight on.
        let cmd = tp
            .set_sticks(
                ms(3),
                Sticks {
                    ly: 16384,
                    rx: 20,
                    ..Sticks::CENTRED
                },
            )
            .unwrap();
        assert_eq!(finite(cmd, 250), [50; 4]);
    }

    #[test]
    fn keys_take_precedence_over_sticks() {
        let mut tp = Teleop::default();
        let _ = tp.set_sticks(
            ms(0),
            Sticks {
                ly: 32767,
                ry: 32767,
                ..Sticks::CENTRED
            },
        );
        assert_eq!(
            sent(press(&mut tp, 10, KeyCode::Char('s'))),
            [-50, 0, -50, 0]
        );
        // When the key expires the sticks drive again.
        assert_eq!(tp.tick(ms(700)).map(|c| finite(c, 250)), Some([100; 4]));
    }

    // ---- mixing ----

    #[test]
    fn arcade_mix_table() {
        let cases = [
            ((0, 0), (0, 0)),
            ((60, 0), (60, 60)),
            ((-60, 0), (-60, -60)),
            ((0, 60), (60, -60)),
            ((0, -60), (-60, 60)),
            ((60, 60), (60, 0)),
            ((60, -60), (0, 60)),
            ((-60, 60), (0, -60)),
            ((100, 50), (100, 33)),
            ((50, 100), (100, -33)),
            ((300, 0), (100, 100)),
            ((-100, -100), (-100, 0)),
        ];
        for ((f, r), want) in cases {
            assert_eq!(arcade_mix(f, r), want, "forward {f}, turn {r}");
        }
    }

    #[test]
    fn tank_keys_drive_each_side() {
        let mut tp = Teleop::default();
        assert_eq!(sent(press(&mut tp, 0, KeyCode::Char('w'))), [50, 0, 50, 0]);
        assert_eq!(sent(press(&mut tp, 10, KeyCode::Down)), [50, -50, 50, -50]);
        // The opposite key on a side replaces the direction.
        assert_eq!(
            sent(press(&mut tp, 20, KeyCode::Char('S'))),
            [-50, -50, -50, -50]
        );
        assert_eq!(
            sent(press(&mut tp, 30, KeyCode::Char('i'))),
            [-50, 50, -50, 50]
        );
        // Arcade-only keys do nothing in tank mode.
        assert_eq!(press(&mut tp, 40, KeyCode::Left), KeyEffect::Ignored);
        assert_eq!(press(&mut tp, 40, KeyCode::Char('a')), KeyEffect::Ignored);
    }

    #[test]
    fn arcade_keys_mix() {
        let mut tp = Teleop::new(TeleopConfig::default().mode(DriveMode::Arcade)).unwrap();
        assert_eq!(sent(press(&mut tp, 0, KeyCode::Up)), [50; 4]);
        assert_eq!(sent(press(&mut tp, 10, KeyCode::Right)), [50, 0, 50, 0]);
        assert_eq!(sent(press(&mut tp, 20, KeyCode::Char('a'))), [0, 50, 0, 50]);
        assert_eq!(
            sent(press(&mut tp, 30, KeyCode::Char('s'))),
            [-50, 0, -50, 0]
        );
        let _ = tp.release_all(ms(40));
        assert_eq!(
            sent(press(&mut tp, 50, KeyCode::Char('d'))),
            [50, -50, 50, -50]
        );
    }

    #[test]
    fn mode_toggle_releases_keys() {
        let mut tp = Teleop::default();
        let _ = press(&mut tp, 0, KeyCode::Char('w'));
        assert_eq!(sent(press(&mut tp, 10, KeyCode::Char('m'))), [0; 4]);
        assert_eq!(tp.mode(), DriveMode::Arcade);
        assert_eq!(press(&mut tp, 20, KeyCode::Tab), KeyEffect::Handled);
        assert_eq!(tp.mode(), DriveMode::Tank);
    }

    // ---- speed ----

    #[test]
    fn speed_steps() {
        let mut tp = Teleop::default();
        assert_eq!(tp.speed().percent(), 50);
        assert_eq!(press(&mut tp, 0, KeyCode::Char('3')), KeyEffect::Handled);
        assert_eq!(tp.speed().percent(), 30);
        assert_eq!(sent(press(&mut tp, 10, KeyCode::Up)), [0, 30, 0, 30]);
        // Changing speed while driving sends the new throttle at once.
        assert_eq!(sent(press(&mut tp, 20, KeyCode::Char('+'))), [0, 40, 0, 40]);
        assert_eq!(sent(press(&mut tp, 30, KeyCode::Char('-'))), [0, 30, 0, 30]);
        assert_eq!(
            sent(press(&mut tp, 40, KeyCode::Char('0'))),
            [0, 100, 0, 100]
        );
        let _ = press(&mut tp, 50, KeyCode::Char('='));
        assert_eq!(tp.speed(), Speed::MAX);
        let _ = press(&mut tp, 60, KeyCode::Char('1'));
        let _ = press(&mut tp, 70, KeyCode::Char('_'));
        assert_eq!(tp.speed(), Speed::MIN);
        let _ = press(&mut tp, 80, KeyCode::Char('9'));
        assert_eq!(tp.speed().percent(), 90);
        assert_eq!(Speed::new(0), None);
        assert_eq!(Speed::new(11), None);
    }

    // ---- key hold ----

    #[test]
    fn key_hold_expires_without_repeats() {
        let mut tp = Teleop::default();
        assert_eq!(sent(press(&mut tp, 0, KeyCode::Char('w'))), [50, 0, 50, 0]);
        assert_eq!(tp.throttles(ms(599)), [t(50), t(0), t(50), t(0)]);
        assert_eq!(tp.throttles(ms(600)), [Throttle::ZERO; 4]);
        // The hold's end is a wakeup, and the tick there sends zero at once.
        let _ = tp.tick(ms(0));
        assert_eq!(tp.next_wakeup(), Some(ms(100)));
        let _ = tp.tick(ms(500));
        assert_eq!(tp.next_wakeup(), Some(ms(600)));
        assert_eq!(tp.tick(ms(600)).map(|c| finite(c, 250)), Some([0; 4]));
    }

    #[test]
    fn key_repeats_extend_the_hold_briefly() {
        let mut tp = Teleop::default();
        let _ = press(&mut tp, 0, KeyCode::Up);
        // Terminal auto-repeat: first repeat after 500 ms, then every 33 ms.
        let mut at = 500;
        while at <= 2000 {
            assert_eq!(press(&mut tp, at, KeyCode::Up), KeyEffect::Handled);
            assert_eq!(tp.throttles(ms(at + 30)), [t(0), t(50), t(0), t(50)]);
            at += 33;
        }
        let last = at - 33;
        // Released after the last repeat: zero within the repeat hold.
        assert_eq!(tp.throttles(ms(last + 149)), [t(0), t(50), t(0), t(50)]);
        assert_eq!(tp.throttles(ms(last + 150)), [Throttle::ZERO; 4]);
    }

    #[test]
    fn quick_second_press_does_not_shorten_the_hold() {
        let mut tp = Teleop::default();
        let _ = press(&mut tp, 0, KeyCode::Char('w'));
        let _ = press(&mut tp, 100, KeyCode::Char('w'));
        assert_eq!(tp.throttles(ms(590)), [t(50), t(0), t(50), t(0)]);
        assert_eq!(tp.throttles(ms(600)), [Throttle::ZERO; 4]);
        // After expiry a press starts a fresh first hold.
        let _ = press(&mut tp, 700, KeyCode::Char('w'));
        assert_eq!(tp.throttles(ms(1299)), [t(50), t(0), t(50), t(0)]);
    }

    #[test]
    fn release_event_stops_at_once() {
        let mut tp = Teleop::default();
        let _ = press(&mut tp, 0, KeyCode::Char('w'));
        let up = Key::char('w').with_kind(KeyKind::Release);
        assert_eq!(sent(tp.handle_key(ms(50), &up)), [0; 4]);
        // Releasing the other direction's key leaves the side alone.
        let _ = press(&mut tp, 60, KeyCode::Char('w'));
        let s_up = Key::char('s').with_kind(KeyKind::Release);
        assert_eq!(tp.handle_key(ms(70), &s_up), KeyEffect::Handled);
        assert_eq!(tp.throttles(ms(80)), [t(50), t(0), t(50), t(0)]);
        // Repeat kinds hold like presses.
        let rep = Key::char('w').with_kind(KeyKind::Repeat);
        assert_eq!(tp.handle_key(ms(600), &rep), KeyEffect::Handled);
        assert_eq!(tp.throttles(ms(700)), [t(50), t(0), t(50), t(0)]);
    }

    #[test]
    fn modified_keys_never_drive() {
        let mut tp = Teleop::default();
        assert_eq!(tp.handle_key(ms(0), &Key::ctrl('w')), KeyEffect::Ignored);
        assert_eq!(tp.handle_key(ms(0), &Key::ctrl('c')), KeyEffect::Ignored);
        assert_eq!(tp.throttles(ms(1)), [Throttle::ZERO; 4]);
        assert_eq!(press(&mut tp, 0, KeyCode::Char('q')), KeyEffect::Ignored);
    }

    // ---- dead-man cadence ----

    #[test]
    fn refresh_every_tick_with_timeout_longer_than_tick() {
        let mut tp = Teleop::default();
        assert_eq!(tp.next_wakeup(), Some(Duration::ZERO));
        let mut sends = Vec::new();
        // Hold W with auto-repeat every 30 ms from 0 to 3 s; tick every 10 ms.
        for at in (0..3000u64).step_by(10) {
            if at % 30 == 0 {
                if let KeyEffect::Send(c) = press(&mut tp, at, KeyCode::Char('w')) {
                    sends.push((at, c));
                }
            }
            if let Some(c) = tp.tick(ms(at)) {
                sends.push((at, c));
            }
        }
        assert!(sends.len() >= 30, "{} sends", sends.len());
        // Every command is 0x0014 with the 250 ms timeout, and the gap
        // between two commands never reaches the timeout.
        for pair in sends.windows(2) {
            assert!(
                pair[1].0 - pair[0].0 <= 100,
                "gap {:?}",
                pair[1].0 - pair[0].0
            );
        }
        for (_, c) in &sends {
            assert_eq!(finite(*c, 250), [50, 0, 50, 0]);
        }
        assert!(tp.config().motor_timeout > tp.config().tick);
    }

    #[test]
    fn idle_refresh_sends_zero_each_tick() {
        let mut tp = Teleop::default();
        let mut at = Vec::new();
        for now in (0..=1000u64).step_by(25) {
            if let Some(c) = tp.tick(ms(now)) {
                assert_eq!(finite(c, 250), [0; 4]);
                at.push(now);
            }
        }
        assert_eq!(at, (0..=1000).step_by(100).collect::<Vec<_>>());
    }

    #[test]
    fn slightly_late_ticks_keep_the_cadence() {
        let mut tp = Teleop::default();
        let mut at = Vec::new();
        // The caller wakes 4 ms late every time.
        let mut now = 0;
        while now < 1000 {
            if tp.tick(ms(now)).is_some() {
                at.push(now);
            }
            now = tp.next_wakeup().unwrap().as_millis() as u64 + 4;
        }
        assert_eq!(at, vec![0, 104, 204, 304, 404, 504, 604, 704, 804, 904]);
    }

    #[test]
    fn late_ticks_do_not_burst() {
        let mut tp = Teleop::default();
        assert!(tp.tick(ms(0)).is_some());
        // The caller stalled for a second: one refresh, then the normal cadence.
        assert!(tp.tick(ms(1000)).is_some());
        assert!(tp.tick(ms(1001)).is_none());
        assert!(tp.tick(ms(1099)).is_none());
        assert!(tp.tick(ms(1100)).is_some());
    }

    #[test]
    fn custom_cadence_and_validation() {
        let cfg = TeleopConfig::default().tick(ms(50)).motor_timeout(ms(120));
        let mut tp = Teleop::new(cfg).unwrap();
        assert_eq!(tp.tick(ms(0)).map(|c| finite(c, 120)), Some([0; 4]));
        assert!(tp.tick(ms(49)).is_none());
        assert!(tp.tick(ms(50)).is_some());

        let bad = TeleopConfig::default().tick(ms(250)).motor_timeout(ms(250));
        assert!(matches!(
            Teleop::new(bad),
            Err(ConfigError::TimeoutNotAfterTick { .. })
        ));
        let zero = TeleopConfig::default().tick(Duration::ZERO);
        assert_eq!(Teleop::new(zero).err(), Some(ConfigError::ZeroTick));
        let huge = TeleopConfig::default().motor_timeout(Duration::from_secs(3_000_000));
        assert!(matches!(
            Teleop::new(huge),
            Err(ConfigError::TimeoutOutOfRange(_))
        ));
        assert!(ConfigError::ZeroTick.to_string().contains("zero"));
    }

    // ---- kill and shutdown ----

    #[test]
    fn space_kills_at_once() {
        let mut tp = Teleop::default();
        let _ = press(&mut tp, 0, KeyCode::Char('w'));
        let _ = tp.set_sticks(
            ms(0),
            Sticks {
                ry: 32767,
                ..Sticks::CENTRED
            },
        );
        assert_eq!(
            press(&mut tp, 10, KeyCode::Char(' ')),
            KeyEffect::Send(Command::KillAll)
        );
        assert_eq!(tp.last_sent(), [Throttle::ZERO; 4]);
        // Nothing is held any more: the next refresh is zero.
        assert_eq!(tp.tick(ms(200)).map(|c| finite(c, 250)), Some([0; 4]));
        // Driving resumes with the next press.
        assert_eq!(sent(press(&mut tp, 300, KeyCode::Up)), [0, 50, 0, 50]);
    }

    #[test]
    fn shutdown_returns_kill_and_silences() {
        let mut tp = Teleop::default();
        let _ = press(&mut tp, 0, KeyCode::Char('w'));
        assert_eq!(tp.shutdown(), Command::KillAll);
        assert!(tp.is_stopped());
        assert_eq!(tp.tick(ms(100)), None);
        assert_eq!(tp.next_wakeup(), None);
        assert_eq!(press(&mut tp, 110, KeyCode::Char('w')), KeyEffect::Ignored);
        assert_eq!(
            tp.set_sticks(
                ms(120),
                Sticks {
                    ly: 32767,
                    ..Sticks::CENTRED
                }
            ),
            None
        );
        assert_eq!(tp.throttles(ms(130)), [Throttle::ZERO; 4]);
    }

    #[test]
    fn times_near_the_end_of_duration_do_not_overflow() {
        let mut tp = Teleop::default();
        let end = Duration::MAX;
        let _ = tp.tick(end);
        let _ = tp.handle_key(end, &Key::char('w'));
        let _ = tp.handle_key(end, &Key::char('w'));
        let _ = tp.tick(end);
        // Time going backwards is tolerated too.
        let _ = tp.tick(Duration::ZERO);
        let _ = tp.handle_key(Duration::ZERO, &Key::new(KeyCode::Up));
    }

    #[test]
    fn focus_lost_releases() {
        let mut tp = Teleop::default();
        let _ = press(&mut tp, 0, KeyCode::Char('w'));
        assert_eq!(tp.release_all(ms(10)).map(|c| finite(c, 250)), Some([0; 4]));
        assert_eq!(tp.release_all(ms(20)), None);
    }
}
