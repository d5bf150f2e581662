//! What `rover dashboard` and `rover teleop` share: the driving options,
//! the full-screen terminal loop and the text rendering of a frame.
//!
//! The terminal loop enters raw mode and the alternate screen, draws the
//! app after every input and at least every 50 ms, and leaves in this
//! order whatever the reason (q, Esc, Ctrl-C, SIGTERM, SIGHUP, a lost
//! terminal, a link error): Kill All Motors, telemetry back as it was,
//! terminal restored. A panic restores the terminal from the panic hook,
//! and the session's own drop sends Kill All Motors as the panic unwinds.
//!
//! ```
//! use roverhat_cli::drive::render_text;
//! use roverhat_tui::App;
//!
//! let text = render_text(&App::new(), 80, 24, true);
//! assert_eq!(text.lines().count(), 24);
//! assert!(text.contains("q/Esc quit") && text.contains("e enable driving"));
//! ```

use std::io::IsTerminal;
use std::time::Duration;

use clap::{Args, ValueEnum};
use roverhat::DeadZones;
use roverhat_tui::ratatui::buffer::Buffer;
use roverhat_tui::ratatui::layout::{Constraint, Layout, Rect};
use roverhat_tui::ratatui::style::Stylize;
use roverhat_tui::ratatui::text::{Line, Span};
use roverhat_tui::ratatui::widgets::Widget;
use roverhat_tui::terminal::install_panic_hook;
use roverhat_tui::{App, DriveMode, Speed, Teleop, TeleopConfig, TerminalGuard};

use crate::keys::TerminalInput;
use crate::session::{Ended, Flow, Session};
use crate::Failure;

/// Redraw at least this often.
pub const FRAME: Duration = Duration::from_millis(50);

/// The drive mode, as `--mode` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// W/S drive the left side, Up/Down the right side.
    Tank,
    /// W/S or Up/Down forward and back, A/D or Left/Right turn.
    Arcade,
}

/// The driving options of `teleop` and `dashboard --drive`.
#[derive(Debug, Clone, Args)]
pub struct DriveArgs {
    /// Drive mode to start in (`m` switches)
    #[arg(long, value_enum, ignore_case = true, default_value_t = ModeArg::Tank, help_heading = "Driving")]
    pub mode: ModeArg,

    /// Keyboard speed to start with: a level 1..=10, 10 % of full throttle a level
    #[arg(
        long,
        value_name = "LEVEL",
        default_value_t = 5,
        value_parser = clap::value_parser!(u8).range(1..=10),
        help_heading = "Driving"
    )]
    pub speed: u8,

    /// Timeout carried by every drive command (0x0014): the rover stops this long after
    /// the last refresh it received (D8)
    #[arg(
        long,
        value_name = "DURATION",
        default_value = "250ms",
        value_parser = crate::link::parse_timeout,
        help_heading = "Driving"
    )]
    pub motor_timeout: Duration,

    /// Interval between drive refreshes; shorter than --motor-timeout
    #[arg(
        long,
        value_name = "DURATION",
        default_value = "100ms",
        value_parser = crate::link::parse_timeout,
        help_heading = "Driving"
    )]
    pub refresh: Duration,

    /// Game-controller stick dead zone for all four axes (D20)
    #[arg(long, value_name = "N", default_value_t = 20, help_heading = "Driving")]
    pub dead_zone: u16,

    /// Do not read game controllers
    #[cfg(feature = "gamepad")]
    #[arg(long, help_heading = "Driving")]
    pub no_gamepad: bool,
}

impl DriveArgs {
    /// The teleop settings the options ask for.
    ///
    /// # Errors
    /// [`Failure::Usage`] when the timeout does not outlast the refresh.
    pub fn config(&self) -> Result<TeleopConfig, Failure> {
        let dz = self.dead_zone;
        let config = TeleopConfig::default()
            .mode(match self.mode {
                ModeArg::Tank => DriveMode::Tank,
                ModeArg::Arcade => DriveMode::Arcade,
            })
            .speed(Speed::new(self.speed).unwrap_or_default())
            .motor_timeout(self.motor_timeout)
            .tick(self.refresh)
            .dead_zones(DeadZones {
                left_x: dz,
                left_y: dz,
                right_x: dz,
                right_y: dz,
            });
        Teleop::new(config)
            .map(|_| config)
            .map_err(|e| Failure::Usage(format!("{e} (--motor-timeout, --refresh)")))
    }

    /// A game controller to read, unless `--no-gamepad`; a failure to
    /// start one is noted in `notes` and driving goes on by keyboard.
    #[cfg(feature = "gamepad")]
    pub fn gamepad(&self, notes: &mut Vec<String>) -> Option<roverhat_tui::gamepad::Gamepad> {
        if self.no_gamepad {
            return None;
        }
        match roverhat_tui::gamepad::Gamepad::new() {
            Ok(pad) => Some(pad),
            Err(e) => {
                notes.push(format!("keyboard only: {e}"));
                None
            }
        }
    }
}

/// Whether both stdin and stdout are terminals (`stdout_tty` is what the
/// console says of stdout).
#[must_use]
pub fn have_terminal(stdout_tty: bool) -> bool {
    stdout_tty && std::io::stdin().is_terminal()
}

/// Draws `app` into `area` of `buf`, with a last line offering the `e`
/// key when `hint` is set and there is room.
pub fn render(app: &App, hint: bool, area: Rect, buf: &mut Buffer) {
    if hint && area.height > 13 && area.width >= 40 {
        let [main, last] =
            Layout::vertical([Constraint::Min(0), Constraint::Length(1)]).areas(area);
        app.render(main, buf);
        Line::from(vec![
            Span::raw("e").bold().cyan(),
            Span::raw(" enable driving (teleop keys)"),
        ])
        .render(last, buf);
    } else {
        app.render(area, buf);
    }
}

/// One frame as text: `height` lines of at most `width` columns, trailing
/// blanks trimmed.
#[must_use]
pub fn render_text(app: &App, width: u16, height: u16, hint: bool) -> String {
    let area = Rect::new(0, 0, width, height);
    let mut buf = Buffer::empty(area);
    render(app, hint, area, &mut buf);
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

/// Parses `--size COLSxROWS` (20x8 ..= 500x200).
///
/// # Errors
/// A message with an example.
pub fn parse_size(text: &str) -> Result<(u16, u16), String> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse::<u16>().ok()?, h.trim().parse::<u16>().ok()?)));
    match parsed {
        Some((w, h)) if (20..=500).contains(&w) && (8..=200).contains(&h) => Ok((w, h)),
        _ => Err(format!(
            "'{text}' is not a frame size COLSxROWS from 20x8 to 500x200 (e.g. 100x30)"
        )),
    }
}

/// How the terminal loop ended.
#[derive(Debug)]
pub struct TerminalOutcome {
    /// Why it stopped, or the link error that stopped it.
    pub ended: Result<Ended, Failure>,
    /// The error of the final Kill All Motors or telemetry restore.
    pub finish: Result<(), Failure>,
}

/// Runs `session` full-screen until it ends; see the [module docs](self).
///
/// # Errors
/// The terminal could not be set up (nothing was sent yet but the
/// session's start; the session is finished before returning).
pub fn run_terminal(session: &mut Session) -> Result<TerminalOutcome, Failure> {
    install_panic_hook();
    let mut term = match TerminalGuard::enter() {
        Ok(t) => t.with_key_releases(),
        Err(e) => {
            let _ = session.finish();
            return Err(Failure::Usage(format!("cannot use the terminal: {e}")));
        }
    };
    let mut input = TerminalInput;
    let ended = loop {
        let hint = session.can_enable_driving();
        let drawn = term
            .terminal()
            .draw(|f| {
                let area = f.area();
                render(session.app(), hint, area, f.buffer_mut());
            })
            .map(|_| ());
        if drawn.is_err() {
            break Ok(Ended::InputLost);
        }
        match session.turn(&mut input, FRAME) {
            Ok(Flow::Continue) => {}
            Ok(Flow::End(why)) => break Ok(why),
            Err(f) => break Err(f),
        }
    };
    // Motors first, then the terminal.
    let finish = session.finish();
    let _ = term.restore();
    Ok(TerminalOutcome { ended, finish })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes() {
        assert_eq!(parse_size("100x30"), Ok((100, 30)));
        assert_eq!(parse_size("80X24"), Ok((80, 24)));
        for bad in ["100", "10x5", "x", "100x", "axb", "1000x30"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn drive_options_are_checked() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            drive: DriveArgs,
        }
        let ok = Cli::parse_from(["x", "--mode", "arcade", "--speed", "10"]);
        let cfg = ok.drive.config().unwrap();
        assert_eq!(cfg.mode, DriveMode::Arcade);
        assert_eq!(cfg.speed, Speed::MAX);
        assert_eq!(cfg.motor_timeout, Duration::from_millis(250));
        let bad = Cli::parse_from(["x", "--motor-timeout", "100ms", "--refresh", "100ms"]);
        let msg = bad.drive.config().unwrap_err().to_string();
        assert!(msg.contains("longer than the refresh"), "{msg}");
        assert!(Cli::try_parse_from(["x", "--speed", "11"]).is_err());
    }

    #[test]
    fn text_frames_fit_any_size() {
        let app = App::new();
        for (w, h) in [(20, 8), (40, 12), (100, 30), (200, 60)] {
            let t = render_text(&app, w, h, true);
            assert_eq!(t.lines().count(), usize::from(h));
            assert!(t.lines().all(|l| l.chars().count() <= usize::from(w)));
        }
        assert!(!render_text(&app, 80, 24, false).contains("enable driving"));
    }
}
