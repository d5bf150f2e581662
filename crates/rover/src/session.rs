//! The loop behind `rover dashboard` and `rover teleop`: a
//! [`roverhat_tui::App`] wired to a [`Rover`].
//!
//! A [`Session`] owns the client and the app. Each [`Session::turn`]
//!
//! 1. over a UART link, polls the sensors with NOP when a reading is due
//!    (telemetry on; the answers to drive commands carry readings too,
//!    D14); over BLE, takes the telemetry readings that have arrived since
//!    the last turn ([`Rover::poll_telemetry`], never waiting: the board
//!    notifies about once a second, D15, and notifications that came in
//!    while a command was in flight were kept for it), each charted at the
//!    time it arrived;
//! 2. hands the app the link statistics, the device facts (and, over the
//!    in-process twin, its BLE role, LEDs and CSA gains);
//! 3. waits for one input until the app's next wake-up (the teleop's drive
//!    refresh, at most every 100 ms), the next sensor poll, the caller's
//!    redraw limit, or over BLE with telemetry on at most
//!    [`BLE_TELEMETRY_CHECK`], whichever is first;
//! 4. gives the input (or a tick) to the app and carries out its
//!    [`Action`]s in order: every `Send` goes to the board through the
//!    SDK, so a drive key becomes a Set All Motor Throttles (Finite)
//!    (0x0014) with a short timeout, Space becomes Kill All Motors.
//!
//! The session never touches the terminal: the input comes through
//! [`Input`], and the caller draws [`Session::app`]
//! wherever it likes. That is what lets the tests run it against the
//! SDK's fake board or the twin with synthetic events.
//!
//! # Reconnecting
//!
//! With [`Session::with_reconnect`] a link that drops does not end the
//! session: it opens the link again with backoff ([`reconnect`]), and
//! meanwhile the app drives nothing and says so ([`roverhat_tui::outage`]).
//! Once the link is back, Kill All Motors goes first when driving is on,
//! telemetry is put as the session wants it, and the rover moves again on
//! the operator's next key only.
//!
//! # Leaving
//!
//! [`Session::finish`] sends Kill All Motors (unless the last command that
//! reached the board was one already) and then puts telemetry back as it
//! was found. Dropping an unfinished session does the same, so a panic
//! that unwinds through the loop still stops the motors while the link is
//! there. A link error other than a timeout ends the session with exit
//! status 3; timeouts and refused commands are counted and the loop goes
//! on (the next refresh is on its way, and the board's own motor timeouts
//! stop the rover if none arrives, D8, D21).
//!
//! ```
//! use std::time::Duration;
//! use roverhat::{testing::FakeDevice, Rover};
//! use roverhat_tui::{App, Event, Key, Teleop};
//! use roverhat_cli::keys::NoInput;
//! use roverhat_cli::session::{Session, SessionConfig};
//!
//! # fn main() -> Result<(), roverhat_cli::Failure> {
//! let device = FakeDevice::new();
//! let app = App::new().with_teleop(Teleop::default());
//! let mut s = Session::new(Rover::new(device.transport()), None, app, SessionConfig::teleop());
//! s.begin()?;
//! s.handle(Event::Key(Key::char('w')))?;
//! assert_eq!(device.motors(), [50, 0, 50, 0]);
//! s.turn(&mut NoInput, Duration::from_millis(10))?;
//! s.finish()?;
//! assert_eq!(device.motors(), [0; 4]);
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use roverhat::protocol::effect;
use roverhat::sim::{Color, SimHandle};
use roverhat::{Command, CsaGain, Error, LinkKind, Reading, Rover, Switch, Throttle};
use roverhat_tui::{Action, App, DeviceInfo, Event, KeyCode, KeyKind, Rgb, Sample};
use roverhat_tui::{LinkHealth, Teleop, TeleopConfig};

use crate::keys::Input;
use crate::{interrupt, Failure};

pub mod reconnect;

/// Over BLE with telemetry on, the longest a turn waits for input before
/// it looks for notifications again, so a reading reaches the charts
/// within this long of its arrival whatever wait the caller allows.
pub const BLE_TELEMETRY_CHECK: Duration = Duration::from_millis(100);

/// The most BLE readings one turn takes, so a flood cannot hold up the
/// loop (the rest wait for the next turn).
const BLE_READINGS_PER_TURN: usize = 64;

/// How a session treats telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TelemetryUse {
    /// Turn it on for the session and put it back as found on exit
    /// (`rover dashboard`).
    Enable,
    /// Leave it as it is; show readings when it happens to be on
    /// (`rover teleop`).
    Leave,
}

/// Settings of a [`Session`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionConfig {
    /// How often to poll the sensors with NOP while telemetry is on, over
    /// a UART link (`None`: only the readings that come back with drive
    /// commands). Over BLE readings come as notifications whatever this
    /// says.
    pub poll: Option<Duration>,
    /// Whether to turn telemetry on.
    pub telemetry: TelemetryUse,
    /// When set, the `e` key attaches a teleop with these settings
    /// (driving enabled from inside the dashboard).
    pub drive_on_key: Option<TeleopConfig>,
}

impl SessionConfig {
    /// The dashboard's: telemetry on, sensors polled at 20 Hz, `e` enables
    /// driving with the default teleop.
    #[must_use]
    pub fn dashboard() -> SessionConfig {
        SessionConfig {
            poll: Some(Duration::from_millis(50)),
            telemetry: TelemetryUse::Enable,
            drive_on_key: Some(TeleopConfig::default()),
        }
    }

    /// The teleop's: telemetry left alone, no polling.
    #[must_use]
    pub fn teleop() -> SessionConfig {
        SessionConfig {
            poll: None,
            telemetry: TelemetryUse::Leave,
            drive_on_key: None,
        }
    }
}

/// Why a session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// A quit key (q, Esc, Ctrl-C in raw mode), or the end of a key script.
    Quit,
    /// Ctrl-C, SIGTERM or SIGHUP arrived as a signal.
    Signal,
    /// The input went away (the terminal was lost).
    InputLost,
}

/// What [`Session::turn`] says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// Stop: call [`Session::finish`].
    End(Ended),
}

/// One command the session sent, for logs.
#[derive(Debug, Clone, PartialEq)]
pub struct Sent {
    /// When, since the session started.
    pub at: Duration,
    /// The command.
    pub command: Command,
    /// `None` when the board answered `SUCCESS`, else the error.
    pub error: Option<String>,
}

/// The throttles last commanded, with the board's timeouts applied
/// (D8) and its resets (D10, D12): what the motors should be doing by
/// what was sent. Each command's effect comes from
/// [`roverhat::protocol::effect`], the model the firmware runs.
///
/// ```
/// use std::time::Duration;
/// use roverhat::{Command, Millis, Throttle, TimedThrottle, Timeout};
/// use roverhat_cli::session::Commanded;
///
/// let mut c = Commanded::default();
/// let t = TimedThrottle::new(Throttle::new(40)?, Timeout::After(Millis::new(250)?));
/// c.apply(Duration::ZERO, &Command::SetAllFinite([t; 4]));
/// assert_eq!(c.at(Duration::from_millis(249))[0].get(), 40);
/// assert_eq!(c.at(Duration::from_millis(250))[0].get(), 0);
/// # Ok::<(), roverhat::protocol::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Commanded {
    throttle: [Throttle; 4],
    expires: [Option<Duration>; 4],
    /// When the reset a command scheduled happens.
    reset_at: Option<Duration>,
    settings_reset_delay: Duration,
    system_reset_delay: Duration,
}

impl Default for Commanded {
    /// Motors stopped, with the board's reset delays (D10).
    fn default() -> Self {
        Commanded::with_reset_delays(
            Duration::from_millis(effect::SETTINGS_RESET_MS),
            Duration::from_millis(effect::SYSTEM_RESET_MS),
        )
    }
}

impl Commanded {
    /// Motors stopped, for a board that resets `settings` after Set
    /// Peripheral State or Set Motor CSA Gains and `system` after System
    /// Reset (the board's are 500 ms and 1 s, D10; a twin run faster
    /// than real time has shorter ones).
    #[must_use]
    pub fn with_reset_delays(settings: Duration, system: Duration) -> Commanded {
        Commanded {
            throttle: [Throttle::ZERO; 4],
            expires: [None; 4],
            reset_at: None,
            settings_reset_delay: settings,
            system_reset_delay: system,
        }
    }

    /// Takes `command`, answered `SUCCESS` at `now`, into account. A
    /// command that schedules a reset leaves the motors running until the
    /// reset happens (D10); the reset stops them (D12).
    pub fn apply(&mut self, now: Duration, command: &Command) {
        let _ = self.at(now);
        for ((slot, expires), e) in self
            .throttle
            .iter_mut()
            .zip(self.expires.iter_mut())
            .zip(effect::motor_effect(command))
        {
            if let Some(t) = e.throttle() {
                *slot = t;
                *expires = e
                    .timeout()
                    .map(|ms| now + Duration::from_millis(u64::from(ms.get())));
            }
        }
        let delay = match effect::reset_after_ms(command.id()) {
            Some(effect::SYSTEM_RESET_MS) => Some(self.system_reset_delay),
            Some(_) => Some(self.settings_reset_delay),
            None => None,
        };
        if let Some(d) = delay {
            self.reset_at.get_or_insert(now + d);
        }
    }

    /// The throttles at `now`, timeouts run out and a pending reset done.
    #[must_use]
    pub fn at(&mut self, now: Duration) -> [Throttle; 4] {
        if self.reset_at.is_some_and(|r| now >= r) {
            self.reset_at = None;
            self.throttle = [Throttle::ZERO; 4];
            self.expires = [None; 4];
        }
        for (t, e) in self.throttle.iter_mut().zip(self.expires.iter_mut()) {
            if e.is_some_and(|e| now >= e) {
                (*t, *e) = (Throttle::ZERO, None);
            }
        }
        self.throttle
    }
}

/// Answers per second over the last two seconds.
#[derive(Debug, Clone, Default)]
struct RateMeter {
    points: VecDeque<(Duration, u64)>,
}

impl RateMeter {
    const SPAN: Duration = Duration::from_secs(2);

    fn push(&mut self, now: Duration, total: u64) -> f64 {
        self.points.push_back((now, total));
        while self
            .points
            .front()
            .is_some_and(|(t, _)| now.saturating_sub(*t) > Self::SPAN)
        {
            self.points.pop_front();
        }
        match (self.points.front(), self.points.back()) {
            (Some((t0, n0)), Some((t1, n1))) if t1 > t0 => {
                #[allow(clippy::cast_precision_loss)]
                let n = n1.saturating_sub(*n0) as f64;
                n / (*t1 - *t0).as_secs_f64()
            }
            _ => 0.0,
        }
    }
}

/// An error after which the link cannot be used: anything of the link
/// group (exit 3) except a command that went unanswered.
#[must_use]
pub fn is_fatal(e: &Error) -> bool {
    e.is_transport_error() && !matches!(e, Error::NoResponse { .. })
}

fn rgb(c: Color) -> Rgb {
    match c {
        Color::Off => Rgb::OFF,
        Color::Blue => Rgb::BLUE,
        Color::Green => Rgb::GREEN,
        Color::Cyan => Rgb::CYAN,
    }
}

/// The dashboard wired to a client; see the [module docs](self).
pub struct Session {
    rover: Rover,
    twin: Option<SimHandle>,
    app: App,
    config: SessionConfig,
    start: Instant,
    commanded: Commanded,
    gains: [CsaGain; 4],
    next_poll: Duration,
    telemetry_on: bool,
    telemetry_at_start: Option<bool>,
    rate: RateMeter,
    log: Vec<Sent>,
    sent: u64,
    failed: u64,
    last_error: Option<String>,
    /// The last command that reached the board was Kill All Motors.
    stopped: bool,
    finished: bool,
    #[cfg(feature = "gamepad")]
    gamepad: Option<roverhat_tui::gamepad::Gamepad>,
    /// Gains given by the caller (`--csa-gains`); the twin's own win.
    gains_given: Option<[CsaGain; 4]>,
    /// The arena of the twin, if the link is one.
    arena: Option<roverhat_tui::arena::ArenaSize>,
    /// How to open the link again, if the session reconnects.
    reopen: Option<reconnect::Reopen>,
    /// Set while the link is down.
    down: Option<reconnect::Down>,
    /// The last command that reached the board and acts on the motors
    /// was Kill All Motors.
    killed: bool,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("rover", &self.rover)
            .field("config", &self.config)
            .field("sent", &self.sent)
            .field("failed", &self.failed)
            .finish_non_exhaustive()
    }
}

impl Session {
    /// A session of `app` over `rover`; `twin` is the in-process twin
    /// behind `rover`, if it is one (for the role, LEDs and gains).
    #[must_use]
    pub fn new(rover: Rover, twin: Option<SimHandle>, app: App, config: SessionConfig) -> Session {
        let c = rover.config();
        let commanded = Commanded::with_reset_delays(c.settings_reset_delay, c.system_reset_delay);
        let arena = twin.as_ref().map(reconnect::arena_of);
        Session {
            rover,
            twin,
            app,
            config,
            start: Instant::now(),
            commanded,
            gains: [CsaGain::default(); 4],
            next_poll: Duration::ZERO,
            telemetry_on: false,
            telemetry_at_start: None,
            rate: RateMeter::default(),
            log: Vec::new(),
            sent: 0,
            failed: 0,
            last_error: None,
            stopped: false,
            finished: false,
            #[cfg(feature = "gamepad")]
            gamepad: None,
            gains_given: None,
            arena,
            reopen: None,
            down: None,
            killed: false,
        }
    }

    /// Reads game-controller input from `pad` as well (cargo feature
    /// `gamepad`).
    #[cfg(feature = "gamepad")]
    #[must_use]
    pub fn with_gamepad(mut self, pad: roverhat_tui::gamepad::Gamepad) -> Session {
        self.gamepad = Some(pad);
        self
    }

    /// The app, to draw it.
    #[must_use]
    pub fn app(&self) -> &App {
        &self.app
    }

    /// The client.
    #[must_use]
    pub fn rover(&self) -> &Rover {
        &self.rover
    }

    /// Time since the session started.
    #[must_use]
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }

    /// Whether the `e` key would enable driving now (the dashboard shows
    /// the key while it does).
    #[must_use]
    pub fn can_enable_driving(&self) -> bool {
        self.config.drive_on_key.is_some() && self.app.teleop().is_none() && !self.finished
    }

    /// Whether telemetry was off when the session began (so it is turned
    /// off again on exit); `None` before [`Session::begin`] or when the
    /// session leaves telemetry alone.
    #[must_use]
    pub fn telemetry_was_off(&self) -> Option<bool> {
        match self.config.telemetry {
            TelemetryUse::Enable => self.telemetry_at_start.map(|on| !on),
            TelemetryUse::Leave => None,
        }
    }

    /// Commands sent so far and how many of them failed.
    #[must_use]
    pub fn counts(&self) -> (u64, u64) {
        (self.sent, self.failed)
    }

    /// The last error a command met, if any.
    #[must_use]
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// The commands sent since the last call, oldest first.
    pub fn take_log(&mut self) -> Vec<Sent> {
        std::mem::take(&mut self.log)
    }

    /// Finds out whether telemetry is on, and turns it on when the
    /// session uses it.
    ///
    /// # Errors
    /// The SDK's error when the board does not answer.
    pub fn begin(&mut self) -> Result<(), Failure> {
        let on = match self.rover.link_kind() {
            // A NOP's answer tells: all zero while telemetry is off (D14).
            LinkKind::Stream => {
                let r = self.rover.read_sensors()?;
                self.take_reading(self.start.elapsed(), &r);
                !r.is_blank()
            }
            // A fresh BLE link always starts with telemetry off.
            LinkKind::Ble => false,
        };
        self.telemetry_on = on;
        self.telemetry_at_start = Some(on);
        if self.config.telemetry == TelemetryUse::Enable && !on {
            self.send(Command::ControlTelemetry(Switch::On))?;
        }
        self.refresh_view();
        Ok(())
    }

    /// One round of the loop (see the [module docs](self)): waits at most
    /// `max_wait` for input.
    ///
    /// # Errors
    /// A link error after which the link cannot be used (exit 3).
    pub fn turn(&mut self, input: &mut dyn Input, max_wait: Duration) -> Result<Flow, Failure> {
        if interrupt::requested() {
            return Ok(Flow::End(Ended::Signal));
        }
        self.reconnect_if_due();
        self.poll_if_due()?;
        self.take_notified()?;
        self.refresh_view();
        #[cfg(feature = "gamepad")]
        {
            let events = self.gamepad.as_mut().map(|p| p.poll()).unwrap_or_default();
            for ev in events {
                if let Flow::End(why) = self.handle(ev)? {
                    return Ok(Flow::End(why));
                }
            }
        }
        let now = self.start.elapsed();
        let mut due = now + max_wait;
        if let Some(w) = self.app.next_wakeup() {
            due = due.min(w);
        }
        if self.polling() {
            due = due.min(self.next_poll);
        }
        if self.telemetry_on && self.rover.link_kind() == LinkKind::Ble && self.down.is_none() {
            due = due.min(now + BLE_TELEMETRY_CHECK);
        }
        if let Some(d) = &self.down {
            due = due.min(d.next_try);
        }
        #[allow(unused_mut)]
        let mut wait = due.saturating_sub(now);
        #[cfg(feature = "gamepad")]
        if self.gamepad.is_some() {
            wait = wait.min(Duration::from_millis(20));
        }
        let event = match input.next_event(wait) {
            Ok(e) => e.unwrap_or(Event::Tick),
            Err(_) => return Ok(Flow::End(Ended::InputLost)),
        };
        if interrupt::requested() {
            return Ok(Flow::End(Ended::Signal));
        }
        self.handle(event)
    }

    /// Hands one input to the app now and carries out what it asks.
    ///
    /// # Errors
    /// As [`Session::turn`].
    pub fn handle(&mut self, event: Event) -> Result<Flow, Failure> {
        if self.finished {
            return Ok(Flow::End(Ended::Quit));
        }
        if let Event::Key(k) = event {
            let enable = k.code == KeyCode::Char('e')
                && k.kind != KeyKind::Release
                && !k.has_command_modifier();
            if enable && self.can_enable_driving() {
                if let Some(cfg) = self.config.drive_on_key {
                    let teleop = Teleop::new(cfg).unwrap_or_default();
                    self.app = std::mem::take(&mut self.app).with_teleop(teleop);
                }
                return self.handle(Event::Tick);
            }
        }
        let now = self.start.elapsed();
        for action in self.app.handle_event(now, event) {
            match action {
                Action::Send(cmd) => self.send(cmd)?,
                Action::Quit => return Ok(Flow::End(Ended::Quit)),
            }
        }
        Ok(Flow::Continue)
    }

    /// Stops the motors (Kill All Motors, unless the last command that
    /// reached the board was one), then puts telemetry back as it was
    /// found. Safe to call more than once.
    ///
    /// # Errors
    /// A link error from either step; both are tried.
    pub fn finish(&mut self) -> Result<(), Failure> {
        if self.finished {
            return Ok(());
        }
        let kill = self.app.shutdown();
        self.finished = true;
        if let Some(down) = self.down.take() {
            // Nothing can reach the board: say why, send nothing.
            return Err(Failure::Sdk(down.error));
        }
        let mut first_error = None;
        if !self.stopped {
            if let Err(e) = self.send_now(kill) {
                first_error = Some(e);
            }
        }
        if self.config.telemetry == TelemetryUse::Enable {
            if let Some(was) = self.telemetry_at_start {
                if was != self.telemetry_on {
                    if let Err(e) = self.send_now(Command::ControlTelemetry(Switch::from(was))) {
                        first_error.get_or_insert(e);
                    }
                }
            }
        }
        match first_error {
            Some(e) => Err(Failure::Sdk(e)),
            None => Ok(()),
        }
    }

    fn polling(&self) -> bool {
        self.config.poll.is_some()
            && self.down.is_none()
            && self.telemetry_on
            && self.rover.link_kind() == LinkKind::Stream
    }

    fn poll_if_due(&mut self) -> Result<(), Failure> {
        let now = self.start.elapsed();
        if !self.polling() || now < self.next_poll {
            return Ok(());
        }
        self.send(Command::Nop)
    }

    /// Over BLE: hands the app every telemetry reading that has arrived,
    /// at the time it arrived. Only errors that end the link are returned.
    fn take_notified(&mut self) -> Result<(), Failure> {
        if self.rover.link_kind() != LinkKind::Ble || self.down.is_some() {
            return Ok(());
        }
        for _ in 0..BLE_READINGS_PER_TURN {
            match self.rover.poll_telemetry(Duration::ZERO) {
                Ok(Some(r)) => {
                    let at = r.at.saturating_duration_since(self.start);
                    self.take_reading(at, &r);
                }
                Ok(None) => break,
                Err(e) if is_fatal(&e) => return self.lost(e),
                Err(e) => {
                    self.last_error = Some(e.to_string());
                    break;
                }
            }
        }
        Ok(())
    }

    /// Sends `cmd`, recording it; only errors that end the link are
    /// returned.
    fn send(&mut self, cmd: Command) -> Result<(), Failure> {
        if self.down.is_some() {
            self.not_sent(cmd);
            return Ok(());
        }
        match self.send_now(cmd) {
            Ok(()) => Ok(()),
            Err(e) if is_fatal(&e) => self.lost(e),
            Err(_) => Ok(()),
        }
    }

    fn send_now(&mut self, cmd: Command) -> Result<(), Error> {
        let at = self.start.elapsed();
        self.sent += 1;
        if let Some(period) = self.config.poll {
            // Any answer carries a reading: the next poll is one period on.
            self.next_poll = at + period;
        }
        let result = self.rover.send(cmd);
        let now = self.start.elapsed();
        match &result {
            Ok(reply) => {
                self.commanded.apply(now, &cmd);
                self.stopped = matches!(cmd, Command::KillAll);
                if self.stopped {
                    self.killed = true;
                } else if effect::motor_effect(&cmd)
                    .iter()
                    .any(|e| e.throttle().is_some())
                {
                    self.killed = false;
                }
                if let Command::ControlTelemetry(s) = cmd {
                    self.telemetry_on = s.is_on();
                }
                if let Some(r) = reply.reading {
                    self.take_reading(now, &r);
                }
            }
            Err(e) => {
                self.failed += 1;
                self.last_error = Some(e.to_string());
                if matches!(cmd, Command::ControlTelemetry(_)) {
                    // The app flipped its flag on the key; show the truth.
                    self.refresh_view();
                }
            }
        }
        self.log.push(Sent {
            at,
            command: cmd,
            error: result.as_ref().err().map(ToString::to_string),
        });
        result.map(|_| ())
    }

    fn take_reading(&mut self, now: Duration, r: &Reading) {
        if r.is_blank() {
            return;
        }
        let throttle = self.commanded.at(now);
        self.app
            .push_sample(now, Sample::from_sensors(&r.raw, self.gains, throttle));
    }

    fn refresh_view(&mut self) {
        let now = self.start.elapsed();
        let stats = self.rover.stats();
        let per_sec = self.rate.push(now, stats.responses);
        self.app.set_link_stats(LinkHealth {
            commands_per_sec: per_sec,
            latency_p50: stats.latency.p50(),
            latency_p99: stats.latency.p99(),
            timeouts: stats.timeouts,
            crc_drops: stats.crc_drops,
            resets: stats.resets_seen,
        });
        let mut info = DeviceInfo {
            transport: self.rover.link_name(),
            telemetry: self.telemetry_on,
            role: None,
            leds: None,
        };
        if let Some(twin) = &self.twin {
            let view = twin.view();
            info.role = Some(view.role);
            info.leds = Some(view.leds.0.map(rgb));
            self.gains = view.settings.gains;
            if let Some(size) = self.arena {
                self.app.set_twin_pose(size, reconnect::pose_of(&view.pose));
            }
        } else if let Some(g) = self.gains_given {
            self.gains = g;
        }
        self.app.set_device_info(info);
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // An early return or a panic unwinding through the loop: stop the
        // motors while the link is still there.
        let _ = self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat::protocol::frame::{CommandFrame, ResponseFrame};
    use roverhat::{Millis, ResponseCode, TimedThrottle, Timeout};

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn commanded_follows_every_throttle_command() {
        let mut c = Commanded::default();
        let t = |p| Throttle::new(p).unwrap();
        c.apply(ms(0), &Command::SetMotors12([t(10), t(-20)]));
        c.apply(ms(0), &Command::SetMotor4(t(40)));
        assert_eq!(c.at(ms(0)).map(Throttle::get), [10, -20, 0, 40]);
        let after = |v| Timeout::After(Millis::new(v).unwrap());
        c.apply(
            ms(100),
            &Command::SetAllFinite([
                TimedThrottle::UNCHANGED,
                TimedThrottle::new(t(60), after(50)),
                TimedThrottle::new(t(70), Timeout::Forever),
                TimedThrottle::new(t(-5), after(500)),
            ]),
        );
        assert_eq!(c.at(ms(120)).map(Throttle::get), [10, 60, 70, -5]);
        assert_eq!(c.at(ms(150)).map(Throttle::get), [10, 0, 70, -5]);
        assert_eq!(c.at(ms(600)).map(Throttle::get), [10, 0, 70, 0]);
        c.apply(ms(600), &Command::Nop);
        assert_eq!(c.at(ms(600)).map(Throttle::get), [10, 0, 70, 0]);
        c.apply(ms(600), &Command::KillAll);
        assert_eq!(c.at(ms(600)), [Throttle::ZERO; 4]);
        c.apply(ms(600), &Command::SetAll([t(1), t(2), t(3), t(4)]));
        c.apply(ms(600), &Command::SetMotors34([t(-3), t(-4)]));
        c.apply(ms(600), &Command::SetMotor1(t(9)));
        assert_eq!(c.at(ms(601)).map(Throttle::get), [9, 2, -3, -4]);
    }

    #[test]
    fn commanded_keeps_driving_until_the_reset_happens() {
        // D10: the motors keep their state through the reset window; the
        // reset itself stops them (D12).
        let t = |p| Throttle::new(p).unwrap();
        let mut c = Commanded::default();
        c.apply(ms(0), &Command::SetAll([t(30); 4]));
        c.apply(ms(100), &Command::SystemReset);
        assert_eq!(c.at(ms(1099)).map(Throttle::get), [30; 4]);
        assert_eq!(c.at(ms(1100)), [Throttle::ZERO; 4]);
        // A settings command: 500 ms, or the delays the client was given.
        let mut c = Commanded::with_reset_delays(ms(50), ms(100));
        c.apply(ms(0), &Command::SetMotor2(t(-40)));
        c.apply(ms(10), &Command::SetCsaGains([CsaGain::G1; 4]));
        assert_eq!(c.at(ms(59)).map(Throttle::get), [0, -40, 0, 0]);
        // A throttle accepted after the reset drives again.
        c.apply(ms(70), &Command::SetMotor1(t(5)));
        assert_eq!(c.at(ms(70)).map(Throttle::get), [5, 0, 0, 0]);
        // Kill inside the window stops at once; the reset still comes.
        let mut c = Commanded::default();
        c.apply(ms(0), &Command::SetAll([t(30); 4]));
        c.apply(
            ms(0),
            &Command::SetPeripheralState {
                peripheral: roverhat::Peripheral::Modi,
                state: Switch::On,
            },
        );
        c.apply(ms(10), &Command::KillAll);
        assert_eq!(c.at(ms(10)), [Throttle::ZERO; 4]);
        assert_eq!(c.at(ms(500)), [Throttle::ZERO; 4]);
    }

    /// Runs `cmd` on the twin's firmware at `at_ms` of virtual time over
    /// its UART and returns the answer's code.
    fn run_on_twin(twin: &mut roverhat::sim::Twin, at_ms: u64, cmd: &Command) -> ResponseCode {
        let t = at_ms * 1000;
        twin.advance_to(t);
        twin.uart_input(t, &CommandFrame::from(cmd).to_bytes());
        let out = twin.take_uart_output();
        ResponseFrame::parse(&out).unwrap().code
    }

    #[test]
    fn commanded_predicts_what_the_firmware_does() {
        // The same script through the real firmware (on the twin, in
        // virtual time) and through `Commanded`: at every check both say
        // the same throttles (D8, D10, D12).
        let t = |p| Throttle::new(p).unwrap();
        let after = |v| Timeout::After(Millis::new(v).unwrap());
        let script: [(u64, Option<Command>); 16] = [
            (0, Some(Command::SetAll([t(30); 4]))),
            (
                100,
                Some(Command::SetAllFinite([
                    TimedThrottle::UNCHANGED,
                    TimedThrottle::new(t(60), after(200)),
                    TimedThrottle::new(t(70), Timeout::Forever),
                    TimedThrottle::new(t(-40), after(50)),
                ])),
            ),
            (149, None),
            (150, None),
            (200, Some(Command::SetCsaGains([CsaGain::G1; 4]))),
            // BUSY inside the window: not applied by either.
            (300, Some(Command::SetMotor1(t(5)))),
            (699, None),
            (700, None),
            (750, Some(Command::SetMotors34([t(-3), t(4)]))),
            (800, Some(Command::SystemReset)),
            (900, Some(Command::SetMotor4(t(9)))),
            (1000, Some(Command::KillAll)),
            (1100, Some(Command::Nop)),
            (1799, None),
            (1800, None),
            (1850, Some(Command::SetAll([t(5), t(6), t(7), t(8)]))),
        ];
        let mut twin = roverhat::sim::Twin::default();
        let mut c = Commanded::default();
        for (at, cmd) in script {
            if let Some(cmd) = cmd {
                if run_on_twin(&mut twin, at, &cmd) == ResponseCode::Success {
                    c.apply(ms(at), &cmd);
                }
            } else {
                twin.advance_to(at * 1000);
            }
            let firmware = twin.view().throttles;
            assert_eq!(c.at(ms(at)).map(Throttle::get), firmware, "at {at} ms");
        }
        assert_eq!(twin.view().throttles, [5, 6, 7, 8]);
    }

    #[test]
    fn rate_meter_counts_answers_per_second() {
        let mut r = RateMeter::default();
        assert_eq!(r.push(ms(0), 0), 0.0);
        assert_eq!(r.push(ms(500), 10), 20.0);
        assert_eq!(r.push(ms(1000), 20), 20.0);
        // Old points leave the window.
        assert_eq!(r.push(ms(5000), 20), 0.0);
    }
}
