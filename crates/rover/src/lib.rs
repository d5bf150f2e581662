//! The `rover` command-line tool for the RoverHatGen2.
//!
//! The binary is a thin shell over this library so that every subcommand
//! can be tested in-process as well as end to end:
//!
//! - [`vocab`]: the command vocabulary (`throttle 1=50 2=-100`, `kill`,
//!   `raw 0x0042 ...`) shared by every subcommand that sends a command;
//! - [`hex`]: reading and printing bytes in hex;
//! - [`frame`]: `rover frame encode|decode`, the offline frame tool;
//! - [`link`]: the global flags that choose the link (`--port`, `--tcp`,
//!   `--sim`, `--ble`, `--timeout`);
//! - [`device`]: the device commands (`rover throttle 1=50`, `rover kill`,
//!   ... and `rover send COMMAND`);
//! - [`watch`], [`ping`], [`ports`]: live telemetry, link latency, the
//!   serial ports found;
//! - [`sim`]: the digital twin as an in-process link (`--sim`) and
//!   `rover sim`, which serves it on a pseudo-terminal or TCP;
//! - [`demo`]: `rover demo`, a short unattended mission on the twin;
//! - [`dashboard`] and [`teleop`]: the live dashboard and keyboard (or
//!   game-controller) driving, built on [`session`] (the app loop wired to
//!   a client, terminal-free), [`keys`] (terminal and scripted key input)
//!   and [`drive`] (driving options, the full-screen loop, text frames);
//! - [`cmd`]: runs to and from MCAP files (`record`, `replay`, `plot`,
//!   `dashboard --replay`, `sim --record`);
//! - [`config`]: the default link (`ROVER_PORT`, `ROVER_TCP`, the
//!   configuration file) and `rover link`;
//! - [`errors`]: how failures are told (one JSON object under `--json`,
//!   long arguments cut); [`logging`]: `-v` and `RUST_LOG`;
//! - [`output`]: how sensor values are printed, in text and JSON;
//! - [`interrupt`]: Ctrl-C as a flag for the long-running subcommands.
//!
//! [`run`] parses a command line and returns a [`Report`]: what was printed
//! on stdout and stderr and the exit status. [`run_on`] does the same but
//! writes to a [`Console`] as it goes, which is what the binary and the
//! streaming subcommands use.
//!
//! # Exit status
//!
//! Exit statuses are a contract that scripts rely on ([`Exit`]):
//!
//! | status | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | the device answered an error code (`INV_PARAM`, `INV_CMD`, `BUSY`, `FAILURE`), or `frame decode` was given an invalid frame |
//! | 2 | usage error: bad arguments, a value out of range, no link or two links given; nothing was sent and nothing is on stdout |
//! | 3 | transport error: no response, port missing or in use, permission denied, connection refused, link lost |
//!
//! Every error message on stderr says what to try next. Under `--json` a
//! failure also prints one object on stdout ([`errors`]).
//!
//! ```
//! let r = roverhat_cli::run(["rover", "frame", "encode", "kill"]);
//! assert_eq!(r.exit, roverhat_cli::Exit::Success);
//! assert!(r.stdout.starts_with("0xEF 0xBE 0xAD 0xDE 0x07 0x00"));
//!
//! // A throttle out of range never needs a link: it is refused first.
//! let r = roverhat_cli::run(["rover", "throttle", "1=150"]);
//! assert_eq!(r.exit.code(), 2);
//! assert!(r.stderr.contains("-100 to 100"));
//! ```

use std::ffi::OsString;
use std::fmt;
use std::io::Write;

use clap::{Parser, Subcommand};

pub mod cmd;
pub mod config;
pub mod drive;
pub mod errors;
pub mod hex;
pub mod interrupt;
pub mod keys;
pub mod link;
pub mod logging;
pub mod output;
pub mod session;
pub mod vocab;

#[cfg(feature = "ble")]
pub use cmd::ble;
pub use cmd::{dashboard, demo, device, frame, ping, ports, sim, teleop, watch};

/// The exit status of a `rover` invocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// 0: done.
    Success,
    /// 1: the device answered an error code, or the input was read but is
    /// invalid (a damaged frame, an unknown command id, a parameter the
    /// board would refuse).
    Invalid,
    /// 2: the command line itself is wrong; nothing was sent and nothing
    /// was printed on stdout.
    Usage,
    /// 3: the link failed: no response, port missing, permission denied,
    /// connection refused.
    Transport,
}

impl Exit {
    /// The process exit code.
    #[must_use]
    pub fn code(self) -> u8 {
        match self {
            Exit::Success => 0,
            Exit::Invalid => 1,
            Exit::Usage => 2,
            Exit::Transport => 3,
        }
    }

    /// The status for an SDK error: 1 when the device answered an error
    /// code, 2 for a usage error, 3 when the link failed.
    #[must_use]
    pub fn for_error(e: &roverhat::Error) -> Exit {
        match e.kind() {
            roverhat::ErrorKind::Device => Exit::Invalid,
            roverhat::ErrorKind::Usage => Exit::Usage,
            roverhat::ErrorKind::Transport => Exit::Transport,
        }
    }
}

/// What an invocation prints and how it exits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Report {
    /// Text for stdout.
    pub stdout: String,
    /// Text for stderr.
    pub stderr: String,
    /// The exit status.
    pub exit: Exit,
}

impl Report {
    /// Success with `stdout`.
    #[must_use]
    pub fn ok(stdout: String) -> Report {
        Report {
            stdout,
            stderr: String::new(),
            exit: Exit::Success,
        }
    }

    /// Invalid input: `stdout` still carries what could be read, `error`
    /// goes to stderr.
    #[must_use]
    pub fn invalid(stdout: String, error: &str) -> Report {
        Report {
            stdout,
            stderr: format!("error: {error}\n"),
            exit: Exit::Invalid,
        }
    }

    /// A usage error: nothing on stdout.
    #[must_use]
    pub fn usage(error: &str) -> Report {
        Report {
            stdout: String::new(),
            stderr: format!("error: {error}\n"),
            exit: Exit::Usage,
        }
    }
}

/// Why a subcommand stopped.
#[derive(Debug)]
pub enum Failure {
    /// The command line is wrong (exit 2); nothing was sent.
    Usage(String),
    /// The SDK's error: the device's answer (exit 1), a usage error (2) or
    /// the link (3), by [`roverhat::Error::kind`] ([`Exit::for_error`]).
    Sdk(roverhat::Error),
}

impl Failure {
    /// The exit status for this failure.
    #[must_use]
    pub fn exit(&self) -> Exit {
        match self {
            Failure::Usage(_) => Exit::Usage,
            Failure::Sdk(e) => Exit::for_error(e),
        }
    }

    /// The kind of failure, as `--json` names it ([`errors`]).
    #[must_use]
    pub fn kind(&self) -> &'static str {
        match self {
            Failure::Usage(_) => "usage",
            Failure::Sdk(e) => errors::sdk_kind(e),
        }
    }

    /// What went wrong, without the hint. A command whose answer was lost
    /// may still have been carried out: the message says so.
    #[must_use]
    pub fn message(&self) -> String {
        match self {
            Failure::Usage(m) => m.clone(),
            Failure::Sdk(e @ roverhat::Error::NoResponse { command, .. })
                if *command != roverhat::CommandId::Nop =>
            {
                format!(
                    "{e}; the command was sent and may have been carried out (only its answer \
                     was lost)"
                )
            }
            Failure::Sdk(e) => e.to_string(),
        }
    }

    /// What to try next, when there is something to say.
    #[must_use]
    pub fn hint(&self) -> Option<String> {
        match self {
            Failure::Usage(_) => None,
            Failure::Sdk(e @ roverhat::Error::NoResponse { command, .. })
                if *command != roverhat::CommandId::Nop =>
            {
                Some(format!(
                    "if the motors may be running, `rover kill` stops them (Kill is safe to \
                     repeat); then {}",
                    e.hint().unwrap_or("check the link")
                ))
            }
            Failure::Sdk(e) => e.hint().map(str::to_owned),
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message())?;
        match self.hint() {
            Some(hint) => write!(f, "\nhint: {hint}"),
            None => Ok(()),
        }
    }
}

impl std::error::Error for Failure {}

impl From<roverhat::Error> for Failure {
    fn from(e: roverhat::Error) -> Self {
        Failure::Sdk(e)
    }
}

/// Where a subcommand writes: stdout, stderr, and whether stdout is a
/// terminal (for `watch`'s refreshing table).
///
/// A closed stdout (`rover watch | head -3`) is remembered, so streaming
/// commands can stop quietly ([`Console::closed`]). Under `--json` the
/// console also remembers the last error it wrote, so that a failure
/// always ends with one JSON object on stdout ([`errors`]).
pub struct Console<'a> {
    out: &'a mut dyn Write,
    err: &'a mut dyn Write,
    tty: bool,
    closed: bool,
    json: bool,
    /// The last `error: ...` written to stderr: message, hint and kind.
    last_error: Option<(String, Option<String>, Option<&'static str>)>,
    /// Whether the failure was already told as JSON on stdout.
    json_told: bool,
}

impl fmt::Debug for Console<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Console")
            .field("tty", &self.tty)
            .field("closed", &self.closed)
            .finish_non_exhaustive()
    }
}

impl<'a> Console<'a> {
    /// A console over two writers; `tty` tells whether `out` is a terminal.
    pub fn new(out: &'a mut dyn Write, err: &'a mut dyn Write, tty: bool) -> Console<'a> {
        Console {
            out,
            err,
            tty,
            closed: false,
            json: false,
            last_error: None,
            json_told: false,
        }
    }

    /// Whether failures are also told as one JSON object on stdout.
    #[must_use]
    pub fn json(&self) -> bool {
        self.json
    }

    /// Tells failures as JSON too (`--json`).
    pub fn set_json(&mut self, json: bool) {
        self.json = json;
    }

    /// Notes that the failure has been told as a JSON object on stdout
    /// already (a device refusal, a damaged frame), so no other follows.
    pub fn json_told(&mut self) {
        self.json_told = true;
    }

    /// Whether stdout is a terminal.
    #[must_use]
    pub fn is_tty(&self) -> bool {
        self.tty
    }

    /// Writes `text` to stdout and flushes it. Returns `false` once stdout
    /// is closed (the reader went away) or fails.
    pub fn print(&mut self, text: &str) -> bool {
        if self.closed {
            return false;
        }
        let r = self
            .out
            .write_all(text.as_bytes())
            .and_then(|()| self.out.flush());
        if r.is_err() {
            self.closed = true;
        }
        !self.closed
    }

    /// Whether writing to stdout has failed (a closed pipe).
    #[must_use]
    pub fn closed(&self) -> bool {
        self.closed
    }

    /// Writes `text` to stderr; errors there are ignored, as there is
    /// nowhere left to report them.
    pub fn note(&mut self, text: &str) {
        let text = errors::tidy(text);
        if let Some((message, hint)) = errors::error_of(&text) {
            self.last_error = Some((message, hint, None));
        }
        let _ = self
            .err
            .write_all(text.as_bytes())
            .and_then(|()| self.err.flush());
    }

    /// Reports `failure` on stderr (`error: ...`) and returns its status.
    pub fn fail(&mut self, failure: &Failure) -> Exit {
        self.note(&format!("error: {failure}\n"));
        self.last_error = Some((
            errors::tidy(&failure.message()),
            failure.hint().map(|h| errors::tidy(&h)),
            Some(failure.kind()),
        ));
        failure.exit()
    }

    /// Under `--json`, prints the one JSON object of a failed command
    /// unless it was told already.
    pub fn finish(&mut self, exit: Exit) {
        if !self.json || exit == Exit::Success || self.json_told {
            return;
        }
        let (message, hint, kind) = self
            .last_error
            .take()
            .unwrap_or_else(|| (String::from("the command failed"), None, None));
        let line = errors::json_line(exit, kind, &message, hint.as_deref());
        self.json_told = true;
        self.print(&line);
    }
}

/// How the exit codes are explained in `--help`.
pub const EXIT_HELP: &str = "\
Exit status:
  0  success
  1  the device answered an error code (INV_PARAM, INV_CMD, BUSY, FAILURE),
     or `frame decode` was given an invalid frame
  2  usage error: bad arguments, a value out of range, no link or two links
     given (nothing was sent)
  3  transport error: no response, port missing or in use, permission
     denied, connection refused, link lost

Device commands need exactly one link: --port PATH, --tcp ADDR, --sim (the
in-process twin), or --ble with the cargo feature `ble`. `rover ports` lists
serial ports. Without a link flag, ROVER_PORT or ROVER_TCP names the link,
else port or tcp in the configuration file; `rover link` shows which, and
where it came from.

With --json every failure prints one object on stdout:
  {\"ok\":false,\"kind\":\"usage|device|invalid|transport\",\"exit_code\":N,\"error\":\"...\",\"hint\":...}";

/// The `rover` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "rover",
    version,
    about = "Tools for the RoverHatGen2 motor-controller HAT",
    propagate_version = true,
    after_help = EXIT_HELP
)]
pub struct Cli {
    /// Print JSON (one object per line) instead of text; a failure is one object too
    #[arg(long, global = true)]
    pub json: bool,

    /// Log every frame sent and received on stderr, with timing: -v frames, -vv bytes too (else RUST_LOG)
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,

    /// The link to the board.
    #[command(flatten)]
    pub link: link::LinkArgs,

    /// What to do.
    #[command(subcommand)]
    pub command: TopCommand,
}

/// The subcommands of `rover`.
#[derive(Debug, Clone, Subcommand)]
pub enum TopCommand {
    /// The device commands, one per word of the vocabulary.
    #[command(flatten)]
    Device(device::DeviceCommand),
    /// Send any COMMAND of the vocabulary (the same words as `frame encode`)
    #[command(after_help = vocab::GRAMMAR)]
    Send(vocab::CommandWords),
    /// Show telemetry live: a table, JSON Lines or CSV
    Watch(watch::WatchArgs),
    /// Record a run to an MCAP file (commands, answers, readings; ground truth over --sim)
    Record(cmd::record::RecordArgs),
    /// Print a recorded run (MCAP) as `watch` prints a live one
    Replay(cmd::replay::ReplayArgs),
    /// Draw a recorded run (MCAP) as one picture, SVG or PNG
    Plot(cmd::plot::PlotArgs),
    /// Measure round-trip latency and commands per second with NOPs
    Ping(ping::PingArgs),
    /// List serial ports, with USB details where available
    Ports,
    /// Serve the digital twin on a pseudo-terminal or TCP (`rover sim --help`)
    Sim(sim::SimPassthrough),
    /// Drive a short mission on the in-process twin: to a wall, turn, back
    Demo(demo::DemoArgs),
    /// Live charts of the sensors, link statistics and LEDs; drive while watching with --drive
    Dashboard(dashboard::DashboardArgs),
    /// Drive from the keyboard (or a game controller), with a dead-man refresh
    Teleop(teleop::TeleopArgs),
    /// An interactive prompt on one open link: commands, `watch` in the background, history
    Shell(cmd::shell::ShellArgs),
    /// Bridge the board to an MQTT broker as roverhat/ID/... until Ctrl-C
    Bridge(cmd::bridge::BridgeArgs),
    /// Every rover on an MQTT broker, live; `send NAME|all COMMAND`, `drive NAME L R`
    Fleet(cmd::fleet::FleetArgs),
    /// Web dashboard and phone teleop, and a hub others reach with --server
    Serve(cmd::serve::ServeArgs),
    /// Bluetooth LE tools
    #[cfg(feature = "ble")]
    #[command(subcommand)]
    Ble(ble::BleCommand),
    /// Bluetooth LE tools (needs the cargo feature `ble`)
    #[cfg(not(feature = "ble"))]
    #[command(hide = true)]
    Ble(cmd::shellgen::Unbuilt),
    /// Encode and decode UART frames offline
    #[command(subcommand)]
    Frame(frame::FrameCommand),
    /// Show the link a command would use and where it came from (flags, ROVER_PORT/ROVER_TCP, the config file)
    Link,
    /// Print a shell completion script: `rover completions bash > ~/.local/share/bash-completion/completions/rover`
    Completions(cmd::shellgen::CompletionsArgs),
    /// Write the man page rover(1) to stdout, or the pages of every subcommand to --out DIR
    Man(cmd::shellgen::ManArgs),
}

/// Parses `args` (the first is the program name), runs the command and
/// collects what it printed.
pub fn run<I, T>(args: I) -> Report
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let mut out = Vec::new();
    let mut err = Vec::new();
    let exit = {
        let mut con = Console::new(&mut out, &mut err, false);
        run_on(args, &mut con)
    };
    Report {
        stdout: String::from_utf8_lossy(&out).into_owned(),
        stderr: String::from_utf8_lossy(&err).into_owned(),
        exit,
    }
}

/// Parses `args` (the first is the program name) and runs the command,
/// writing to `con` as it goes.
pub fn run_on<I, T>(args: I, con: &mut Console<'_>) -> Exit
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    // Known before parsing, so that a usage error is JSON too.
    con.set_json(
        args.iter()
            .skip(1)
            .take_while(|a| *a != "--")
            .any(|a| a == "--json"),
    );
    let cli = match Cli::try_parse_from(&args) {
        Ok(cli) => cli,
        Err(e) => {
            let mut text = e.render().to_string();
            if !text.ends_with('\n') {
                text.push('\n');
            }
            return if e.use_stderr() {
                con.note(&text);
                con.finish(Exit::Usage);
                Exit::Usage
            } else {
                // --help and --version.
                con.print(&text);
                Exit::Success
            };
        }
    };
    con.set_json(cli.json);
    logging::init(cli.verbose);
    let exit = dispatch(cli, con);
    con.finish(exit);
    exit
}

/// The subcommands that open a link, and so take the default link of
/// [`config`].
fn takes_a_link(command: &TopCommand) -> bool {
    matches!(
        command,
        TopCommand::Device(_)
            | TopCommand::Send(_)
            | TopCommand::Watch(_)
            | TopCommand::Record(_)
            | TopCommand::Ping(_)
            | TopCommand::Dashboard(_)
            | TopCommand::Teleop(_)
            | TopCommand::Bridge(_)
            | TopCommand::Serve(_)
            | TopCommand::Link
    )
}

fn dispatch(mut cli: Cli, con: &mut Console<'_>) -> Exit {
    if takes_a_link(&cli.command) {
        let resolved = config::Defaults::load().and_then(|d| cli.link.resolve(&d));
        if let Err(f) = resolved {
            return con.fail(&f);
        }
    }
    let json = cli.json;
    let link = &cli.link;
    let offline = match &cli.command {
        TopCommand::Ports => Some("rover ports opens no link"),
        TopCommand::Frame(_) => Some("rover frame works offline and opens no link"),
        TopCommand::Demo(_) => Some("rover demo runs its own in-process twin"),
        TopCommand::Completions(_) | TopCommand::Man(_) => Some("this command opens no link"),
        _ => None,
    };
    if let Some(why) = offline {
        if let Err(f) = link.refuse(why) {
            return con.fail(&f);
        }
    }
    match &cli.command {
        TopCommand::Device(cmd) => {
            let (word, args) = cmd.words();
            device::run_words(word, args, link, json, con)
        }
        TopCommand::Send(w) => match w.request() {
            Ok(req) => device::send(&req, link, json, con),
            Err(e) => con.fail(&Failure::Usage(e.to_string())),
        },
        TopCommand::Watch(args) => watch::run(args, link, json, con),
        TopCommand::Record(args) => cmd::record::run(args, link, json, con),
        TopCommand::Replay(args) => cmd::replay::run(args, json, con),
        TopCommand::Plot(args) => cmd::plot::run(args, con),
        TopCommand::Ping(args) => ping::run(args, link, json, con),
        TopCommand::Ports => ports::run(json, con),
        TopCommand::Sim(args) => sim::serve(args, link, con),
        TopCommand::Demo(args) => demo::run(args, json, con),
        TopCommand::Dashboard(args) => dashboard::run(args, link, json, con),
        TopCommand::Teleop(args) => teleop::run(args, link, json, con),
        TopCommand::Shell(args) => cmd::shell::run(args, link, json, con),
        TopCommand::Bridge(args) => cmd::bridge::run(args, link, json, con),
        TopCommand::Fleet(args) => cmd::fleet::run(args, link, json, con),
        TopCommand::Serve(args) => cmd::serve::run(args, link, json, con),
        #[cfg(feature = "ble")]
        TopCommand::Ble(cmd) => ble::run(cmd, json, con),
        #[cfg(not(feature = "ble"))]
        TopCommand::Ble(_) => con.fail(&Failure::Usage(String::from(
            "rover ble needs rover built with the cargo feature `ble` \
             (cargo install --path crates/rover --features ble)",
        ))),
        TopCommand::Frame(cmd) => {
            let r = frame::run(cmd, json);
            if json && r.exit == Exit::Invalid {
                // The decoded object carries the error.
                con.json_told();
            }
            con.print(&r.stdout);
            con.note(&r.stderr);
            r.exit
        }
        TopCommand::Link => cmd::shellgen::link(link, json, con),
        TopCommand::Completions(args) => cmd::shellgen::completions(args, con),
        TopCommand::Man(args) => cmd::shellgen::man(args, con),
    }
}
