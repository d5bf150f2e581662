//! `rover dashboard --replay FILE.mcap`: a recorded run in the dashboard.
//!
//! The charts, link statistics and (on twin runs) BLE role and LEDs show
//! the run as it was at the replay's position, which moves at the recorded
//! pace. Keys:
//!
//! | key | effect |
//! |---|---|
//! | `Space` | pause / play |
//! | `.` / `,` | step to the next / previous reading (pauses) |
//! | `Right` / `Left` | seek 5 s forward / back |
//! | `g` / `G` | the start / the end |
//! | `+` / `-` | play twice / half as fast |
//! | `q`, `Esc`, `Ctrl-C` | quit |
//!
//! Nothing is sent anywhere: a replay needs no link (and takes none).
//! Without a terminal, `--once` / `--frames N` print text frames as the
//! live dashboard does, each `--interval` of replay time after the last
//! (without waiting); `--keys-from-stdin` takes the keys above from stdin,
//! those that come within an `--interval` of real time before each frame.

use std::path::Path;
use std::time::{Duration, Instant};

use roverhat::record::{Event as RecEvent, Recording};
use roverhat::{Command, CsaGain, Throttle, Timeout};
use roverhat_tui::model::{DeviceInfo, LinkHealth, Rgb, Role, Sample};
use roverhat_tui::ratatui::buffer::Buffer;
use roverhat_tui::ratatui::layout::{Constraint, Layout, Rect};
use roverhat_tui::ratatui::text::Line;
use roverhat_tui::ratatui::widgets::Widget;
use roverhat_tui::{App, Event, Key, KeyCode, KeyKind, TerminalGuard};
use serde_json::json;

use crate::dashboard::DashboardArgs;
use crate::keys::{Input, ScriptInput, TerminalInput};
use crate::link::LinkArgs;
use crate::{interrupt, Console, Exit, Failure};

/// How far Left and Right seek.
pub const SEEK: Duration = Duration::from_secs(5);

#[derive(Debug, Clone)]
enum Item {
    Sample(Sample),
    Link(LinkHealth),
    Device(DeviceInfo),
}

/// A recording played into a dashboard [`App`].
#[derive(Debug, Clone)]
pub struct Player {
    timeline: Vec<(Duration, Item)>,
    readings: Vec<Duration>,
    span: Duration,
    pos: Duration,
    next: usize,
    app: App,
    paused: bool,
    speed: f64,
    label: String,
    base: DeviceInfo,
}

fn color(name: &str) -> Rgb {
    match name {
        "blue" => Rgb::BLUE,
        "green" => Rgb::GREEN,
        "cyan" => Rgb::CYAN,
        "red" => Rgb::RED,
        "off" => Rgb::OFF,
        "magenta" => Rgb {
            r: 255,
            g: 0,
            b: 255,
        },
        "yellow" => Rgb {
            r: 255,
            g: 255,
            b: 0,
        },
        _ => Rgb {
            r: 255,
            g: 255,
            b: 255,
        },
    }
}

fn throttles_after(c: &Command, th: &mut [Throttle; 4]) {
    let mut set = |i: usize, t: Throttle| {
        if let Some(x) = th.get_mut(i) {
            *x = t;
        }
    };
    match c {
        Command::SetMotor1(t) => set(0, *t),
        Command::SetMotor2(t) => set(1, *t),
        Command::SetMotor3(t) => set(2, *t),
        Command::SetMotor4(t) => set(3, *t),
        Command::SetMotors12(t) => t.iter().enumerate().for_each(|(i, t)| set(i, *t)),
        Command::SetMotors34(t) => t.iter().enumerate().for_each(|(i, t)| set(i + 2, *t)),
        Command::SetAll(t) => t.iter().enumerate().for_each(|(i, t)| set(i, *t)),
        Command::SetAllFinite(m) => m.iter().enumerate().for_each(|(i, m)| {
            if m.timeout != Timeout::Unchanged {
                set(i, m.throttle);
            }
        }),
        Command::KillAll => (0..4).for_each(|i| set(i, Throttle::ZERO)),
        _ => {}
    }
}

impl Player {
    /// A player of `run`, named `label` on screen, at its start, playing.
    #[must_use]
    pub fn new(run: &Recording, label: &str) -> Player {
        let first = run.span_ns().map_or(0, |(f, _)| f);
        let at = |ns: u64| Duration::from_nanos(ns.saturating_sub(first));
        let base = DeviceInfo {
            transport: format!("replay of {label}"),
            telemetry: true,
            role: None,
            leds: None,
        };
        let mut timeline = Vec::new();
        let mut readings = Vec::new();
        let mut throttle = [Throttle::ZERO; 4];
        let mut gains = [CsaGain::G2; 4];
        let mut last_link: Option<(Duration, u64)> = None;
        for e in run.entries() {
            let t = at(e.log_time_ns);
            match &e.event {
                RecEvent::Reading { reading, .. } => {
                    readings.push(t);
                    timeline.push((
                        t,
                        Item::Sample(Sample::from_sensors(&reading.raw, gains, throttle)),
                    ));
                }
                RecEvent::Command {
                    id,
                    mailbox,
                    attempt: 1,
                } => {
                    if let Ok(c) = Command::decode(*id, mailbox) {
                        throttles_after(&c, &mut throttle);
                        if let Command::SetCsaGains(g) = c {
                            gains = g;
                        }
                    }
                }
                RecEvent::Link(m) => {
                    let rate = match last_link {
                        Some((t0, n0)) if t > t0 => {
                            m.responses.saturating_sub(n0) as f64 / (t - t0).as_secs_f64()
                        }
                        _ => 0.0,
                    };
                    last_link = Some((t, m.responses));
                    let ms = |v: Option<f64>| {
                        v.and_then(|v| Duration::try_from_secs_f64(v / 1000.0).ok())
                    };
                    timeline.push((
                        t,
                        Item::Link(LinkHealth {
                            commands_per_sec: rate,
                            latency_p50: ms(m.latency_p50_ms),
                            latency_p99: ms(m.latency_p99_ms),
                            timeouts: m.timeouts,
                            crc_drops: m.crc_drops,
                            resets: m.resets_seen,
                        }),
                    ));
                }
                RecEvent::Twin(tw) => {
                    timeline.push((
                        t,
                        Item::Device(DeviceInfo {
                            telemetry: tw.telemetry,
                            role: Some(if tw.role == "peripheral" {
                                Role::Peripheral
                            } else {
                                Role::Central
                            }),
                            leds: Some(
                                [0, 1, 2, 3]
                                    .map(|i| color(tw.leds.get(i).map_or("off", String::as_str))),
                            ),
                            ..base.clone()
                        }),
                    ));
                }
                _ => {}
            }
        }
        let span = run
            .span_ns()
            .map_or(Duration::ZERO, |(f, l)| Duration::from_nanos(l - f));
        let mut p = Player {
            timeline,
            readings,
            span,
            pos: Duration::ZERO,
            next: 0,
            app: App::new(),
            paused: false,
            speed: 1.0,
            label: label.to_owned(),
            base,
        };
        p.rebuild();
        p
    }

    fn rebuild(&mut self) {
        self.app = App::new();
        self.app.set_device_info(self.base.clone());
        self.next = 0;
        self.catch_up();
    }

    /// Feeds the app everything up to the position.
    fn catch_up(&mut self) {
        while let Some((t, item)) = self.timeline.get(self.next) {
            if *t > self.pos {
                break;
            }
            match item {
                Item::Sample(s) => self.app.push_sample(*t, *s),
                Item::Link(l) => self.app.set_link_stats(*l),
                Item::Device(d) => self.app.set_device_info(d.clone()),
            }
            self.next += 1;
        }
        let _ = self.app.handle_event(self.pos, Event::Tick);
    }

    /// Moves to `pos` (clamped to the run).
    pub fn seek_to(&mut self, pos: Duration) {
        let pos = pos.min(self.span);
        let back = pos < self.pos;
        self.pos = pos;
        if back {
            self.rebuild();
        } else {
            self.catch_up();
        }
    }

    /// Lets `elapsed` of real time pass: the position moves at the speed
    /// unless paused, and stops (paused) at the end.
    pub fn advance(&mut self, elapsed: Duration) {
        if self.paused {
            return;
        }
        let pos = self.pos + elapsed.mul_f64(self.speed);
        if pos >= self.span {
            self.paused = true;
        }
        self.seek_to(pos);
    }

    /// Handles a key; returns `true` for a quit key.
    pub fn key(&mut self, key: &Key) -> bool {
        if key.kind == KeyKind::Release {
            return false;
        }
        if key.is_ctrl_c() {
            return true;
        }
        match key.code {
            KeyCode::Char('q') | KeyCode::Esc => return true,
            // At the end there is nothing left to play.
            KeyCode::Char(' ') if !self.paused || self.pos < self.span => {
                self.paused = !self.paused;
            }
            KeyCode::Char('.') => {
                self.paused = true;
                if let Some(t) = self.readings.iter().find(|t| **t > self.pos) {
                    self.seek_to(*t);
                }
            }
            KeyCode::Char(',') => {
                self.paused = true;
                let prev = self.readings.iter().rev().find(|t| **t < self.pos).copied();
                self.seek_to(prev.unwrap_or(Duration::ZERO));
            }
            KeyCode::Right => self.seek_to(self.pos + SEEK),
            KeyCode::Left => self.seek_to(self.pos.saturating_sub(SEEK)),
            KeyCode::Char('g') => self.seek_to(Duration::ZERO),
            KeyCode::Char('G') => self.seek_to(self.span),
            KeyCode::Char('+') => self.speed = (self.speed * 2.0).min(64.0),
            KeyCode::Char('-') => self.speed = (self.speed / 2.0).max(1.0 / 64.0),
            _ => {}
        }
        false
    }

    /// The position in the run.
    #[must_use]
    pub fn position(&self) -> Duration {
        self.pos
    }

    /// Whether playing is paused.
    #[must_use]
    pub fn paused(&self) -> bool {
        self.paused
    }

    /// The dashboard as of the position.
    #[must_use]
    pub fn app(&self) -> &App {
        &self.app
    }

    /// The status line: file, position, speed, keys.
    #[must_use]
    pub fn status(&self) -> String {
        let shown = self.readings.iter().filter(|t| **t <= self.pos).count();
        format!(
            "replay {}  {:.2} / {:.2} s  reading {shown}/{}  x{}  {}  (Space pause, . , step, ← → seek, + - speed)",
            self.label,
            self.pos.as_secs_f64(),
            self.span.as_secs_f64(),
            self.readings.len(),
            self.speed,
            if self.paused { "paused" } else { "playing" },
        )
    }

    /// Draws the dashboard with the status line under it.
    pub fn render(&self, area: Rect, buf: &mut Buffer) {
        let [main, last] =
            Layout::vertical([Constraint::Min(0), Constraint::Length(1)]).areas(area);
        crate::drive::render(&self.app, false, main, buf);
        Line::from(self.status()).render(last, buf);
    }

    /// One frame as text, as `dashboard --once` prints it.
    #[must_use]
    pub fn render_text(&self, width: u16, height: u16) -> String {
        let area = Rect::new(0, 0, width, height);
        let mut buf = Buffer::empty(area);
        self.render(area, &mut buf);
        let mut text = String::new();
        for y in 0..height {
            let mut line = String::new();
            for x in 0..width {
                if let Some(cell) = buf.cell((x, y)) {
                    line.push_str(cell.symbol());
                }
            }
            text.push_str(line.trim_end());
            text.push('\n');
        }
        text
    }
}

/// `rover dashboard --replay FILE`.
pub fn run(
    file: &Path,
    args: &DashboardArgs,
    link: &LinkArgs,
    json: bool,
    con: &mut Console<'_>,
) -> Exit {
    if link.any() {
        return con.fail(&Failure::Usage(String::from(
            "--replay plays a file and sends nothing; drop the link flags",
        )));
    }
    if args.drive {
        return con.fail(&Failure::Usage(String::from(
            "--replay plays a file; there is nothing to drive (drop --drive)",
        )));
    }
    let frames = if args.once { Some(1) } else { args.frames };
    if frames.is_none() && !crate::drive::have_terminal(con.is_tty()) {
        return con.fail(&Failure::Usage(String::from(
            "rover dashboard needs a terminal on stdin and stdout; without one, print text \
             frames with --once or --frames N",
        )));
    }
    if frames.is_none() && args.keys_from_stdin {
        return con.fail(&Failure::Usage(String::from(
            "--keys-from-stdin goes with text frames (--once or --frames N)",
        )));
    }
    let recording = match super::replay::open(file) {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    if let Some(note) = super::replay::truncation_note(file, &recording) {
        con.note(&note);
    }
    let label = file.file_name().map_or_else(
        || file.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut player = Player::new(&recording, &label);
    interrupt::install();
    match frames {
        Some(n) => text_frames(&mut player, n, args, json, con),
        None => terminal(&mut player, con),
    }
}

fn text_frames(
    player: &mut Player,
    n: u64,
    args: &DashboardArgs,
    json: bool,
    con: &mut Console<'_>,
) -> Exit {
    let (w, h) = args.size;
    let mut keys = args.keys_from_stdin.then(ScriptInput::stdin);
    for i in 0..n {
        if interrupt::requested() {
            break;
        }
        player.advance(args.interval);
        if let Some(input) = keys.as_mut() {
            // The keys that come within an interval of real time.
            let due = Instant::now() + args.interval;
            loop {
                let now = Instant::now();
                if now >= due {
                    break;
                }
                match input.next_event(due - now) {
                    Ok(Some(Event::Key(k))) => {
                        if player.key(&k) {
                            return Exit::Success;
                        }
                    }
                    Ok(Some(_)) => {}
                    Ok(None) | Err(_) => break,
                }
            }
        }
        let text = player.render_text(w, h);
        let out = if json {
            let lines: Vec<&str> = text.lines().collect();
            format!(
                "{}\n",
                json!({
                    "frame": i,
                    "t_s": crate::output::decimal_value(&format!("{:.3}", player.position().as_secs_f64())),
                    "paused": player.paused(),
                    "lines": lines,
                })
            )
        } else {
            format!("{text}\n")
        };
        if !con.print(&out) {
            break;
        }
    }
    Exit::Success
}

fn terminal(player: &mut Player, con: &mut Console<'_>) -> Exit {
    roverhat_tui::terminal::install_panic_hook();
    let mut term = match TerminalGuard::enter() {
        Ok(t) => t,
        Err(e) => return con.fail(&Failure::Usage(format!("cannot use the terminal: {e}"))),
    };
    let mut input = TerminalInput;
    let mut last = Instant::now();
    let mut failed = None;
    loop {
        if interrupt::requested() {
            break;
        }
        let drawn = term
            .terminal()
            .draw(|f| {
                let area = f.area();
                player.render(area, f.buffer_mut());
            })
            .map(|_| ());
        if drawn.is_err() {
            break;
        }
        match input.next_event(crate::drive::FRAME) {
            Ok(Some(Event::Key(k))) => {
                if player.key(&k) {
                    break;
                }
            }
            Ok(_) => {}
            Err(e) => {
                failed = Some(e);
                break;
            }
        }
        let now = Instant::now();
        player.advance(now - last);
        last = now;
    }
    let _ = term.restore();
    if let Some(e) = failed {
        con.note(&format!("note: the terminal went away: {e}\n"));
    }
    con.note(&format!(
        "dashboard: replay ended at {:.2} s\n",
        player.position().as_secs_f64()
    ));
    Exit::Success
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_by_name() {
        assert_eq!(color("blue"), Rgb::BLUE);
        assert_eq!(color("off"), Rgb::OFF);
    }
}
