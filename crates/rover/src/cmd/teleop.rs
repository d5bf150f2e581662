//! `rover teleop`: drive the rover from the keyboard (and, with the cargo
//! feature `gamepad`, a game controller), with a dead-man by design.
//!
//! Every drive update is Set All Motor Throttles (Finite), 0x0014, with a
//! short timeout on every motor (`--motor-timeout`, 250 ms), sent again
//! every `--refresh` (100 ms), so a host that freezes, crashes or loses
//! its link stops the rover by itself within the timeout (D8, D21).
//! `Space` stops at once (Kill All Motors). Leaving in any way (`q`,
//! `Esc`, Ctrl-C, SIGTERM, SIGHUP, a lost terminal, a panic, the end of
//! a key script) sends Kill All Motors first while the link is there,
//! and the last line says whether the board took it.
//!
//! When the link drops, teleop opens it again with backoff and drives
//! nothing meanwhile: held keys are forgotten, and the rover moves again
//! only on a key pressed after the link is back (see
//! [`crate::session::reconnect`]).
//!
//! | key | tank (the default) | arcade |
//! |---|---|---|
//! | `W` / `S` | left side forward / back | forward / back |
//! | `Up` / `Down` | right side forward / back | forward / back |
//! | `A` / `D`, `Left` / `Right` | - | turn left / right |
//! | `1`..`9`, `0`, `+`, `-` | speed 10..90 %, 100 %, a step up or down | same |
//! | `m`, `Tab` | to arcade | to tank |
//! | `t` | telemetry on/off | same |
//!
//! Terminals report no key releases (except those that speak the kitty
//! keyboard protocol, which is asked for): a drive key holds for 600 ms
//! after its first press and 150 ms after each auto-repeat.
//!
//! A game controller (feature `gamepad`, unless `--no-gamepad`) drives
//! with the board's own rules: dead zone `--dead-zone` (D20), tank on the
//! two Y axes, arcade on left Y and right X; its east button (B) kills.
//!
//! # Scripts
//!
//! With `--keys-from-stdin` no terminal is needed: stdin is read as one
//! key name a line (`w`, `up`, `space`, `q`, `release w`, `wait 200ms`;
//! see [`crate::keys`]), and every change of what is sent is printed as a
//! line (`0.412 s  drive 50 0 50 0`; JSON Lines with `--json`). The end
//! of stdin stops the motors and ends the program, as `q` does.
//!
//! ```text
//! printf 'w\nup\nwait 500ms\nspace\nq\n' | rover --sim teleop --keys-from-stdin
//! ```

use clap::Args;
use roverhat::Command;
use roverhat_tui::{App, Teleop, View};
use serde::Serialize;
use serde_json::Value;

use crate::drive::{have_terminal, run_terminal, DriveArgs};
use crate::keys::ScriptInput;
use crate::link::LinkArgs;
use crate::output::decimal_value;
use crate::session::{Ended, Flow, Sent, Session, SessionConfig};
use crate::{interrupt, Console, Exit, Failure};

/// The last line of `rover teleop --json`.
#[derive(Serialize)]
struct TeleopSummary {
    summary: bool,
    ended: &'static str,
    commands_sent: u64,
    failed: u64,
    link: String,
    stopped: bool,
}

/// One line of `rover teleop --json`: a command the session sent.
#[derive(Serialize)]
struct TeleopStep<'a> {
    t_s: Value,
    command_id: u16,
    sent: &'static str,
    throttle: Option<[i8; 4]>,
    ok: bool,
    error: Option<&'a str>,
}

/// Arguments of `rover teleop`.
#[derive(Debug, Clone, Args)]
#[command(after_help = SCRIPT_HELP)]
pub struct TeleopArgs {
    /// Read keys from stdin, one key name a line, instead of the terminal (see below)
    #[arg(long)]
    pub keys_from_stdin: bool,

    /// Driving options.
    #[command(flatten)]
    pub driving: DriveArgs,
}

/// The script format, for `--help`.
pub const SCRIPT_HELP: &str = "\
Keys: W/S left side, Up/Down right side (tank; `m` for arcade: W/S drive,
A/D turn), 1-9 0 speed, +/- step, Space kill, t telemetry, q or Esc quit.

--keys-from-stdin reads one key name a line: a character (w, s, a, d, m, t,
+, -, 1..9, 0, q), up, down, left, right, space, esc, tab, enter, ctrl-c;
`release KEY` or `repeat KEY`; `wait DURATION` (e.g. wait 200ms) pauses the
script; `#` starts a comment. A drive key holds 600 ms after a press, so
repeat it to keep driving. The end of stdin stops the motors and quits.
Example:  printf 'w\\nup\\nwait 500ms\\nq\\n' | rover --sim teleop --keys-from-stdin";

/// `rover teleop`.
pub fn run(args: &TeleopArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let config = match args.driving.config() {
        Ok(c) => c,
        Err(f) => return con.fail(&f),
    };
    if !args.keys_from_stdin && !have_terminal(con.is_tty()) {
        return con.fail(&Failure::Usage(String::from(
            "rover teleop needs a terminal on stdin and stdout; to drive from a script use \
             --keys-from-stdin (one key name a line: w, up, space, q, wait 200ms)",
        )));
    }
    let (rover, twin) = match link.open_watched() {
        Ok(x) => x,
        Err(f) => return con.fail(&f),
    };
    interrupt::install();
    let app = App::new()
        .with_view(View::Teleop)
        .with_teleop(Teleop::new(config).unwrap_or_default());
    #[allow(unused_mut)]
    let reopen_link = link.clone();
    let mut session = Session::new(rover, twin, app, SessionConfig::teleop())
        .with_reconnect(move || reopen_link.open_watched());
    #[allow(unused_mut)]
    let mut notes: Vec<String> = Vec::new();
    #[cfg(feature = "gamepad")]
    if let Some(pad) = args.driving.gamepad(&mut notes) {
        session = session.with_gamepad(pad);
    }
    if let Err(f) = session.begin() {
        return con.fail(&f);
    }
    let mut bad_lines: Vec<String> = Vec::new();
    let (ended, finish) = if args.keys_from_stdin {
        let mut input = ScriptInput::stdin();
        let mut printer = Printer::new(json);
        let ended = loop {
            let flow = session.turn(&mut input, crate::drive::FRAME);
            for w in input.take_warnings() {
                con.note(&format!("warning: {w}\n"));
                bad_lines.push(w);
            }
            printer.print(&session.take_log(), con);
            match flow {
                Ok(Flow::Continue) => {}
                Ok(Flow::End(why)) => break Ok(why),
                Err(f) => break Err(f),
            }
        };
        let finish = session.finish();
        printer.print(&session.take_log(), con);
        (ended, finish)
    } else {
        match run_terminal(&mut session) {
            Ok(o) => (o.ended, o.finish),
            Err(f) => return con.fail(&f),
        }
    };
    for n in notes {
        con.note(&format!("note: {n}\n"));
    }
    let (sent, failed) = session.counts();
    let why = match &ended {
        Ok(Ended::Quit) => "quit",
        Ok(Ended::Signal) => "stopped by a signal",
        Ok(Ended::InputLost) => "the terminal went away",
        Err(_) => "the link failed",
    };
    let stopped = if session.motors_stopped() {
        String::from("motors stopped (Kill All Motors)")
    } else {
        crate::dashboard::stop_text(false, finish.as_ref().err())
    };
    let line = if json {
        format!(
            "{}\n",
            crate::output::to_json(&TeleopSummary {
                summary: true,
                ended: why,
                commands_sent: sent,
                failed,
                link: session.rover().link_name(),
                stopped: session.motors_stopped(),
            })
        )
    } else {
        format!(
            "teleop: {why}; {sent} commands sent ({failed} failed) on {}; {stopped}\n",
            session.rover().link_name()
        )
    };
    if args.keys_from_stdin {
        con.print(&line);
    } else {
        con.note(&line);
    }
    match (ended, finish) {
        (Err(f), _) | (Ok(_), Err(f)) => con.fail(&f),
        (Ok(_), Ok(())) => match bad_lines.first() {
            // The script ran with its good lines; its bad ones fail it.
            Some(first) => {
                con.note(&format!(
                    "error: the key script has {} line(s) that are not keys, skipped; the first is {first}\n",
                    bad_lines.len()
                ));
                Exit::Invalid
            }
            None => Exit::Success,
        },
    }
}

/// Prints what changed: a drive with new throttles, a kill, telemetry, a
/// failed command.
struct Printer {
    json: bool,
    last_drive: Option<[i8; 4]>,
}

impl Printer {
    fn new(json: bool) -> Printer {
        Printer {
            json,
            last_drive: None,
        }
    }

    fn print(&mut self, log: &[Sent], con: &mut Console<'_>) {
        for s in log {
            let (word, throttle) = match s.command {
                Command::SetAllFinite(m) => {
                    let t = m.map(|x| x.throttle.get());
                    if s.error.is_none() && self.last_drive == Some(t) {
                        continue;
                    }
                    ("drive", Some(t))
                }
                Command::KillAll => ("kill", None),
                Command::ControlTelemetry(sw) if sw.is_on() => ("telemetry on", None),
                Command::ControlTelemetry(_) => ("telemetry off", None),
                Command::Nop if s.error.is_none() => continue,
                _ => ("command", None),
            };
            if s.error.is_none() {
                self.last_drive = Some(throttle.unwrap_or([0; 4]));
            }
            let t = s.at.as_secs_f64();
            let line = if self.json {
                format!(
                    "{}\n",
                    crate::output::to_json(&TeleopStep {
                        t_s: decimal_value(&format!("{t:.3}")),
                        command_id: s.command.id().value(),
                        sent: word,
                        throttle,
                        ok: s.error.is_none(),
                        error: s.error.as_deref(),
                    })
                )
            } else {
                let mut l = format!("{t:8.3} s  {word}");
                if let Some(t) = throttle {
                    l.push_str(&format!(" {} {} {} {}", t[0], t[1], t[2], t[3]));
                }
                if let Some(e) = &s.error {
                    l.push_str(&format!("  FAILED: {e}"));
                }
                l.push('\n');
                l
            };
            con.print(&line);
        }
    }
}
