//! `rover dashboard`: live charts of the last 30 s, link statistics, and
//! (with `--drive`, or the `e` key) driving while watching.
//!
//! The dashboard shows acceleration (g), angular rate (dps), the TOF
//! distance (mm), the four motor currents (A, with the full scale of the
//! CSA gain marked, D16: the board cannot be asked its gains, so give
//! them with `--csa-gains` after changing them; over `--sim` the twin's
//! own are used), the throttle last commanded to each motor, the
//! link's commands per second, round-trip p50/p99, timeouts, CRC drops and
//! resets seen, and, over the in-process twin (`--sim`), the BLE role,
//! the LED colours and the arena seen from above with the rover's pose
//! (x, y, heading) and the track it drove. It turns telemetry on (D13: off at boot) and off again
//! on exit when it was off. Over UART it polls with NOP at `--rate`; over
//! BLE (`--ble`) the board notifies on its own about once a second (D15),
//! and each reading goes on the charts as it arrives, drive commands or
//! not, without holding up the keys or the redraws.
//!
//! When the link drops, the dashboard opens it again with backoff and
//! drives nothing meanwhile (the header says "LINK DOWN, reconnecting");
//! see [`crate::session::reconnect`]. On leaving it says whether Kill All
//! Motors reached the board.
//!
//! Keys: `q`/`Esc` quit, `Space` kill, `t` telemetry on/off, `e` enable
//! driving; with driving on, the teleop keys of `rover teleop`.
//!
//! It needs a terminal on stdin and stdout. Without one it exits with
//! status 2, unless asked for text frames: `--once` (one frame) or
//! `--frames N`, printed every `--interval` at `--size`, for logs and
//! scripts; `--keys-from-stdin` then reads keys as `rover teleop` does.

use std::time::Duration;

use clap::Args;
use roverhat_tui::{App, Teleop};
use serde::Serialize;
use serde_json::Value;

/// One frame of `rover dashboard --json` (the text screen, line by line).
#[derive(Serialize)]
struct TextFrame<'a> {
    frame: u64,
    t_s: Value,
    lines: Vec<&'a str>,
}

use crate::drive::{have_terminal, render_text, run_terminal, DriveArgs};
use crate::keys::{Input, NoInput, ScriptInput};
use crate::link::LinkArgs;
use crate::session::{Ended, Flow, Session, SessionConfig};
use crate::{interrupt, Console, Exit, Failure};

/// Arguments of `rover dashboard`.
#[derive(Debug, Clone, Args)]
pub struct DashboardArgs {
    /// Drive while watching: the teleop keys work from the start (else `e` turns them on)
    #[arg(long)]
    pub drive: bool,

    /// Sensor polls per second over UART
    #[arg(long, value_name = "HZ", default_value_t = 20.0, value_parser = crate::watch::parse_rate)]
    pub rate: f64,

    /// Print one text frame instead of the full-screen view (no terminal needed)
    #[arg(long, conflicts_with = "frames")]
    pub once: bool,

    /// Print N text frames, one every --interval, instead of the full-screen view
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub frames: Option<u64>,

    /// Time between text frames (and before the first)
    #[arg(long, value_name = "DURATION", default_value = "1s", value_parser = crate::link::parse_timeout)]
    pub interval: Duration,

    /// Size of text frames, COLSxROWS
    #[arg(long, value_name = "COLSxROWS", default_value = "100x30", value_parser = crate::drive::parse_size)]
    pub size: (u16, u16),

    /// With text frames: read keys from stdin, one key name a line (see `rover teleop --help`)
    #[arg(long)]
    pub keys_from_stdin: bool,

    /// The board's current-sense gains, motors 1..4 (as `csa-gains` takes them), for the
    /// full scale of the current chart [default: code 3 each, ±0.825 A, D16]
    #[arg(long, value_name = "G", num_args = 4, allow_negative_numbers = true)]
    pub csa_gains: Option<Vec<String>>,

    /// Play a recorded run (MCAP) instead of a live link: Space pause, ./, step, Left/Right seek
    #[arg(long, value_name = "FILE.mcap")]
    pub replay: Option<std::path::PathBuf>,

    /// Driving options.
    #[command(flatten)]
    pub driving: DriveArgs,
}

/// `rover dashboard`.
pub fn run(args: &DashboardArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    if let Some(file) = &args.replay {
        return crate::cmd::dashboard_replay::run(file, args, link, json, con);
    }
    let teleop_config = match args.driving.config() {
        Ok(c) => c,
        Err(f) => return con.fail(&f),
    };
    let gains = match args.csa_gains.as_deref().map(parse_gains).transpose() {
        Ok(g) => g,
        Err(f) => return con.fail(&f),
    };
    let frames = if args.once { Some(1) } else { args.frames };
    if frames.is_none() {
        if args.keys_from_stdin {
            return con.fail(&Failure::Usage(String::from(
                "--keys-from-stdin goes with text frames (--once or --frames N); \
                 `rover teleop --keys-from-stdin` drives from a script without frames",
            )));
        }
        if !have_terminal(con.is_tty()) {
            return con.fail(&Failure::Usage(String::from(
                "rover dashboard needs a terminal on stdin and stdout; without one, print text \
                 frames with --once or --frames N (e.g. `rover --sim dashboard --frames 3`)",
            )));
        }
    }
    let (rover, twin) = match link.open_watched() {
        Ok(x) => x,
        Err(f) => return con.fail(&f),
    };
    interrupt::install();
    let mut app = App::new();
    if args.drive {
        app = app.with_teleop(Teleop::new(teleop_config).unwrap_or_default());
    }
    let config = SessionConfig {
        poll: Some(Duration::from_secs_f64(1.0 / args.rate)),
        drive_on_key: Some(teleop_config),
        ..SessionConfig::dashboard()
    };
    let reopen_link = link.clone();
    let mut session =
        Session::new(rover, twin, app, config).with_reconnect(move || reopen_link.open_watched());
    if let Some(g) = gains {
        session = session.with_gains(g);
    }
    #[allow(unused_mut)]
    let mut notes: Vec<String> = Vec::new();
    #[cfg(feature = "gamepad")]
    if args.drive {
        if let Some(pad) = args.driving.gamepad(&mut notes) {
            session = session.with_gamepad(pad);
        }
    }
    if let Err(f) = session.begin() {
        return con.fail(&f);
    }
    let (ended, finish) = match frames {
        Some(n) => {
            let mut script;
            let mut none = NoInput;
            let input: &mut dyn Input = if args.keys_from_stdin {
                script = ScriptInput::stdin();
                &mut script
            } else {
                &mut none
            };
            let ended = print_frames(&mut session, input, n, args, json, con);
            (ended, session.finish())
        }
        None => match run_terminal(&mut session) {
            Ok(o) => (o.ended, o.finish),
            Err(f) => return con.fail(&f),
        },
    };
    for n in notes {
        con.note(&format!("note: {n}\n"));
    }
    summary(&session, &ended, &finish, con);
    match (ended, finish) {
        (Err(f), _) | (Ok(_), Err(f)) => con.fail(&f),
        (Ok(_), Ok(())) => Exit::Success,
    }
}

/// Prints `n` frames, one every `--interval`, while the session runs.
fn print_frames(
    session: &mut Session,
    input: &mut dyn Input,
    n: u64,
    args: &DashboardArgs,
    json: bool,
    con: &mut Console<'_>,
) -> Result<Ended, Failure> {
    let (w, h) = args.size;
    for i in 0..n {
        let due = session.elapsed() + args.interval;
        loop {
            let now = session.elapsed();
            if now >= due {
                break;
            }
            match session.turn(input, (due - now).min(crate::drive::FRAME))? {
                Flow::Continue => {}
                Flow::End(why) => return Ok(why),
            }
        }
        let text = render_text(session.app(), w, h, session.can_enable_driving());
        let out = if json {
            let lines: Vec<&str> = text.lines().collect();
            format!(
                "{}\n",
                crate::output::to_json(&TextFrame {
                    frame: i,
                    t_s: crate::output::decimal_value(&format!(
                        "{:.3}",
                        session.elapsed().as_secs_f64()
                    )),
                    lines,
                })
            )
        } else {
            format!("{text}\n")
        };
        if !con.print(&out) {
            break;
        }
    }
    Ok(Ended::Quit)
}

/// Parses `--csa-gains G1 G2 G3 G4` with the vocabulary's rules.
fn parse_gains(words: &[String]) -> Result<[roverhat::CsaGain; 4], Failure> {
    let mut all = vec![String::from("csa-gains")];
    all.extend(words.iter().cloned());
    match crate::vocab::parse(&all) {
        Ok(crate::vocab::Request::Command(roverhat::Command::SetCsaGains(g))) => Ok(g),
        Ok(_) => Err(Failure::Usage(String::from("--csa-gains takes four gains"))),
        Err(e) => Err(Failure::Usage(format!("--csa-gains: {e}"))),
    }
}

/// The last line: why the dashboard ended, and what became of the motors
/// and telemetry, as far as the board confirmed it.
fn summary(
    session: &Session,
    ended: &Result<Ended, Failure>,
    finish: &Result<(), Failure>,
    con: &mut Console<'_>,
) {
    let (sent, failed) = session.counts();
    let why = match ended {
        Ok(Ended::Quit) => "quit",
        Ok(Ended::Signal) => "stopped by a signal",
        Ok(Ended::InputLost) => "the terminal went away",
        Err(_) => "the link failed",
    };
    let mut text = format!(
        "dashboard: {why}; {sent} commands sent ({failed} failed) on {}; {}",
        session.rover().link_name(),
        stop_text(session.motors_stopped(), finish.as_ref().err())
    );
    if session.telemetry_was_off() == Some(true) && finish.is_ok() {
        text.push_str("; telemetry off again");
    }
    text.push('\n');
    if let (Some(e), true) = (session.last_error(), failed > 0) {
        text.push_str(&format!("last error: {e}\n"));
    }
    con.note(&text);
}

/// What leaving did to the motors: stopped only when the board took Kill
/// All Motors.
#[must_use]
pub fn stop_text(stopped: bool, error: Option<&Failure>) -> String {
    match (stopped, error) {
        (true, _) => String::from("motors stopped"),
        (false, Some(e)) => format!(
            "Kill All Motors could not be sent ({}): drive commands from the dashboard and \
             teleop time out on the board by themselves, but a throttle set without a timeout \
             keeps running: run `rover kill` once the link is back",
            e.to_string().lines().next().unwrap_or("link error")
        ),
        (false, None) => String::from("Kill All Motors was not confirmed by the board"),
    }
}
