//! `rover shell`: an interactive prompt on one open link, for watching and
//! commanding in one session.
//!
//! The link is opened once. At the `rover>` prompt:
//!
//! - every device command of the vocabulary works as on the command line
//!   (`throttle 1=50 2=-100`, `kill`, `telemetry on`, `csa-gains 1 1 3 3`,
//!   `raw 0x0016`, or `send WORDS...`), and prints the same answer;
//! - `watch [--rate HZ] [--count N] [--duration D]` polls the sensors in
//!   the background and prints a row a reading above the prompt (the
//!   table fitted to the terminal, as `rover watch` does), while commands
//!   go on being typed; it turns telemetry on if it was off, and off again
//!   when it stops; Ctrl-C (or `stop`, `watch stop`) stops the watch, not
//!   the shell;
//! - `help` lists the commands, `help WORD` shows one;
//! - `exit`, `quit` or Ctrl-D leave: the watch stops, Kill All Motors is
//!   sent, and the last line says whether the board took it (exit 0 when
//!   it did, 3 when it could not be sent). SIGTERM and SIGHUP leave the
//!   same way.
//!
//! Tab completes the words (see [`complete`]); Up/Down and Ctrl-R walk
//! the history, which is kept in `--history FILE` (by default
//! `$XDG_STATE_HOME/rover/shell_history`, else
//! `~/.local/state/rover/shell_history`; `--no-history` keeps none).
//!
//! A command whose answer is an error prints it and the shell goes on. If
//! the link itself is lost, the watch stops and the next command opens the
//! link again.
//!
//! Without a terminal on stdin (`printf 'nop\nkill\n' | rover --sim
//! shell`) the lines are read one by one without editing, and the end of
//! input leaves as Ctrl-D does.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use clap::{Args, Parser};
use rustyline::error::ReadlineError;
use rustyline::history::DefaultHistory;
use rustyline::{CompletionType, Config, Editor, ExternalPrinter};
use serde_json::Value;

use crate::link::LinkArgs;
use crate::session::is_fatal;
use crate::vocab;
use crate::watch::layout::{terminal_width, Table};
use crate::{Console, Exit, Failure};
use roverhat::{LinkKind, Reading, Rover, Switch};

pub mod complete;

/// The prompt.
pub const PROMPT: &str = "rover> ";

/// The longest the shell waits before it looks at signals again.
const TICK: Duration = Duration::from_millis(50);

/// Arguments of `rover shell`.
#[derive(Debug, Clone, Args)]
#[command(after_help = SHELL_HELP)]
pub struct ShellArgs {
    /// Keep the history in FILE [default: $XDG_STATE_HOME/rover/shell_history, else
    /// ~/.local/state/rover/shell_history]
    #[arg(long, value_name = "FILE")]
    pub history: Option<PathBuf>,

    /// Keep no history file: the history lasts for this session only
    #[arg(long, conflicts_with = "history")]
    pub no_history: bool,
}

/// What `help` prints.
pub const SHELL_HELP: &str = "\
Shell commands:
  watch [--rate HZ] [--count N] [--duration D]
                        show readings in the background (Ctrl-C or `stop` ends it)
  stop, watch stop      stop the watch
  send COMMAND          send any command of the vocabulary (or type it bare)
  help [WORD]           this text, or one command's usage
  exit, quit, Ctrl-D    stop the motors (Kill All Motors) and leave
Tab completes, Up/Down and Ctrl-R search the history.
";

/// Options of the shell's `watch`.
#[derive(Debug, Parser)]
#[command(name = "watch", disable_help_flag = true, disable_version_flag = true)]
struct WatchLine {
    /// Polls per second over UART
    #[arg(long, value_name = "HZ", default_value_t = 10.0, value_parser = crate::watch::parse_rate)]
    rate: f64,
    /// Stop after N readings
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    count: Option<u64>,
    /// Stop after this long
    #[arg(long, value_name = "DURATION", value_parser = crate::link::parse_timeout)]
    duration: Option<Duration>,
}

/// What the prompt thread hands over.
enum FromPrompt {
    Line(String),
    Interrupted,
    Eof,
    Failed(String),
}

type Printer = Box<dyn ExternalPrinter + Send>;

/// What the shell asks of the prompt thread.
enum Go {
    /// Read the next line.
    Prompt,
    /// Make a printer for text above the prompt (while a watch runs; the
    /// editor leaves typed-ahead keys unread while one exists, so there is
    /// none the rest of the time).
    Printer,
}

/// SIGINT (stop the watch) and SIGTERM/SIGHUP (leave) as flags.
struct Signals {
    interrupt: Arc<AtomicBool>,
    leave: Arc<AtomicBool>,
}

impl Signals {
    fn install() -> Signals {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        let interrupt = Arc::new(AtomicBool::new(false));
        let leave = Arc::new(AtomicBool::new(false));
        let _ = signal_hook::flag::register(SIGINT, Arc::clone(&interrupt));
        let _ = signal_hook::flag::register(SIGTERM, Arc::clone(&leave));
        let _ = signal_hook::flag::register(SIGHUP, Arc::clone(&leave));
        Signals { interrupt, leave }
    }
}

/// The background watch.
struct Watch {
    period: Duration,
    next: Instant,
    start: Instant,
    seq: u64,
    count: Option<u64>,
    end: Option<Instant>,
    /// Telemetry was turned on for the watch (and goes off with it).
    turned_on: bool,
    table: Option<Table>,
}

/// The shell's state: the link, the watch, where text goes.
struct Shell<'c, 'o> {
    rover: Option<Rover>,
    link: LinkArgs,
    json: bool,
    con: &'c mut Console<'o>,
    printer: Option<Printer>,
    go: Sender<Go>,
    printers: Receiver<Option<Printer>>,
    watch: Option<Watch>,
    sent: u64,
}

/// What a line asks of the loop.
enum Step {
    Prompt,
    Leave,
}

/// The default history file.
fn default_history() -> Option<PathBuf> {
    let state = std::env::var_os("XDG_STATE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME")
                .filter(|v| !v.is_empty())
                .map(|h| PathBuf::from(h).join(".local").join("state"))
        })?;
    Some(state.join("rover").join("shell_history"))
}

/// `rover shell`.
pub fn run(args: &ShellArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let rover = match link.open() {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    let history = if args.no_history {
        None
    } else {
        args.history.clone().or_else(default_history)
    };
    let signals = Signals::install();
    let saved_tty = TtyState::save();
    let (to_main, from_prompt) = mpsc::channel();
    let (go, go_rx) = mpsc::channel();
    let (printer_tx, printer_rx) = mpsc::channel();
    let prompt =
        thread::spawn(move || prompt_loop(history.as_ref(), &to_main, &go_rx, &printer_tx));
    let mut shell = Shell {
        link: link.clone(),
        json,
        con,
        printer: None,
        go,
        printers: printer_rx,
        watch: None,
        sent: 0,
        rover: None,
    };
    let name = rover.link_name();
    shell.rover = Some(rover);
    shell.con.print(&format!(
        "rover shell on {name}\n\
         Commands as on the command line; `watch` in the background (Ctrl-C stops it);\n\
         `help` lists them; Ctrl-D or `exit` stops the motors and leaves.\n"
    ));
    let mut prompt_alive = shell.go.send(Go::Prompt).is_ok();
    while prompt_alive {
        if signals.leave.load(Ordering::SeqCst) {
            break;
        }
        if signals.interrupt.swap(false, Ordering::SeqCst) {
            shell.stop_watch("stopped");
        }
        let wait = shell.watch.as_ref().map_or(TICK, |w| {
            w.next.saturating_duration_since(Instant::now()).min(TICK)
        });
        match from_prompt.recv_timeout(wait) {
            Ok(FromPrompt::Line(line)) => match shell.line(&line) {
                Step::Prompt => prompt_alive = shell.go.send(Go::Prompt).is_ok(),
                Step::Leave => break,
            },
            Ok(FromPrompt::Interrupted) => {
                if shell.watch.is_some() {
                    shell.stop_watch("stopped");
                } else {
                    shell
                        .con
                        .print("(Ctrl-D or `exit` leaves; Ctrl-C stops a watch)\n");
                }
                prompt_alive = shell.go.send(Go::Prompt).is_ok();
            }
            Ok(FromPrompt::Eof) => break,
            Ok(FromPrompt::Failed(e)) => {
                shell.con.note(&format!("error: the prompt failed: {e}\n"));
                break;
            }
            Err(RecvTimeoutError::Timeout) => shell.poll_watch(),
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    let exit = shell.leave();
    drop(shell);
    // The prompt thread ends once it is waiting for its turn; one still
    // inside the editor (a signal arrived) is left to the process's end,
    // and the terminal is put back here.
    if prompt.is_finished() || !signals.leave.load(Ordering::SeqCst) {
        let _ = prompt.join();
    }
    saved_tty.restore();
    exit
}

/// The editor's side: reads a line each time the shell says go.
fn prompt_loop(
    history: Option<&PathBuf>,
    to_main: &Sender<FromPrompt>,
    go: &Receiver<Go>,
    printer_tx: &Sender<Option<Printer>>,
) {
    let config = Config::builder()
        .auto_add_history(false)
        .completion_type(CompletionType::List)
        .build();
    let mut editor = match Editor::<complete::ShellHelper, DefaultHistory>::with_config(config) {
        Ok(e) => e,
        Err(e) => {
            let _ = to_main.send(FromPrompt::Failed(e.to_string()));
            return;
        }
    };
    editor.set_helper(Some(complete::ShellHelper));
    if let Some(path) = history {
        let _ = editor.load_history(path);
    }
    while let Ok(go) = go.recv() {
        if let Go::Printer = go {
            let printer = editor
                .create_external_printer()
                .ok()
                .map(|p| Box::new(p) as Printer);
            let _ = printer_tx.send(printer);
            continue;
        }
        let msg = match editor.readline(PROMPT) {
            Ok(line) => {
                if !line.trim().is_empty() {
                    let _ = editor.add_history_entry(line.as_str());
                    if let Some(path) = history {
                        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                            let _ = std::fs::create_dir_all(dir);
                        }
                        let _ = editor.save_history(path);
                    }
                }
                FromPrompt::Line(line)
            }
            Err(ReadlineError::Interrupted) => FromPrompt::Interrupted,
            Err(ReadlineError::Eof) => FromPrompt::Eof,
            Err(e) => FromPrompt::Failed(e.to_string()),
        };
        let last = matches!(msg, FromPrompt::Eof | FromPrompt::Failed(_));
        if to_main.send(msg).is_err() || last {
            return;
        }
    }
}

impl Shell<'_, '_> {
    /// Prints `text` (ending in a newline) above the prompt when one is
    /// shown, else on stdout.
    fn show(&mut self, text: &str) {
        match self.printer.as_mut() {
            Some(p) => {
                if p.print(text.to_owned()).is_err() {
                    self.printer = None;
                    self.con.print(text);
                }
            }
            None => {
                self.con.print(text);
            }
        }
    }

    fn error(&mut self, f: &Failure) {
        self.con.note(&format!("error: {f}\n"));
    }

    /// The link, opened again if it was lost.
    fn rover(&mut self) -> Result<&mut Rover, Failure> {
        if self.rover.is_none() {
            self.con.note("opening the link again\n");
            self.rover = Some(self.link.open()?);
        }
        self.rover
            .as_mut()
            .ok_or_else(|| Failure::Usage(String::from("no link")))
    }

    fn line(&mut self, line: &str) -> Step {
        let words: Vec<String> = line.split_whitespace().map(str::to_owned).collect();
        let Some(first) = words.first().map(String::as_str) else {
            return Step::Prompt;
        };
        match first {
            "exit" | "quit" => return Step::Leave,
            "help" => self.help(words.get(1).map(String::as_str)),
            "stop" => self.stop_watch("stopped"),
            "watch" if words.get(1).is_some_and(|w| w == "stop") => self.stop_watch("stopped"),
            "watch" => self.start_watch(&words),
            "send" => self.command(words.get(1..).unwrap_or_default()),
            _ => self.command(&words),
        }
        Step::Prompt
    }

    fn help(&mut self, word: Option<&str>) {
        let text = match word {
            None => format!("{SHELL_HELP}\n{}\n", vocab::GRAMMAR),
            Some("watch") => String::from(
                "watch [--rate HZ] [--count N] [--duration D]: readings in the background \
                 (10 per second by default); Ctrl-C, `stop` or `watch stop` ends it\n",
            ),
            Some(w) => match vocab::GRAMMAR
                .lines()
                .find(|l| l.trim_start().starts_with(w))
            {
                Some(l) => format!("{}\n", l.trim()),
                None => format!("no command '{w}'; `help` lists them\n"),
            },
        };
        self.con.print(&text);
    }

    fn command(&mut self, words: &[String]) {
        let req = match vocab::parse(words) {
            Ok(r) => r,
            Err(e) => {
                let mut msg = e.to_string();
                if matches!(e, vocab::VocabError::UnknownWord { .. }) {
                    msg.push_str("; in the shell also: watch, stop, help, exit");
                }
                self.error(&Failure::Usage(msg));
                return;
            }
        };
        let json = self.json;
        let result = self.rover().map(|rover| {
            crate::device::execute(rover, &req).map(|reply| {
                if json {
                    format!(
                        "{}\n",
                        Value::Object(crate::device::reply_json(rover, &req, &reply))
                    )
                } else {
                    crate::device::reply_text(&req, &reply)
                }
            })
        });
        self.sent += 1;
        match result {
            Err(f) => self.error(&f),
            Ok(Ok(text)) => {
                self.con.print(&text);
            }
            Ok(Err(e)) => {
                let fatal = is_fatal(&e);
                self.error(&Failure::Sdk(e));
                if fatal {
                    self.link_lost();
                }
            }
        }
    }

    fn link_lost(&mut self) {
        if let Some(w) = self.watch.take() {
            let n = w.seq;
            self.show(&format!(
                "watch stopped: the link was lost ({n} readings)\n"
            ));
            self.printer = None;
        }
        self.rover = None;
        self.con
            .note("the link was lost; the next command opens it again\n");
    }

    fn start_watch(&mut self, words: &[String]) {
        if self.watch.is_some() {
            self.con
                .print("already watching: Ctrl-C or `stop` ends it first\n");
            return;
        }
        let opts = match WatchLine::try_parse_from(words) {
            Ok(o) => o,
            Err(e) => {
                let text = e.render().to_string();
                let first = text.lines().next().unwrap_or("bad watch options");
                self.error(&Failure::Usage(format!(
                    "{}; usage: watch [--rate HZ] [--count N] [--duration D]",
                    first.trim_start_matches("error: ")
                )));
                return;
            }
        };
        let on = match self.rover() {
            Err(f) => {
                self.error(&f);
                return;
            }
            Ok(rover) => match rover.link_kind() {
                LinkKind::Ble => Ok(false),
                LinkKind::Stream => rover.read_sensors().map(|r| !r.is_blank()),
            },
        };
        let turned_on = match on {
            Ok(true) => false,
            Ok(false) => match self.rover().map(|r| r.set_telemetry(Switch::On)) {
                Ok(Ok(_)) => {
                    self.con.note(
                        "telemetry was off: turning it on for watching (off again when it stops)\n",
                    );
                    true
                }
                Ok(Err(e)) => return self.watch_failed(e),
                Err(f) => return self.error(&f),
            },
            Err(e) => return self.watch_failed(e),
        };
        let now = Instant::now();
        // The prompt thread is waiting for its turn: it makes the printer.
        self.printer = if self.go.send(Go::Printer).is_ok() {
            self.printers
                .recv_timeout(Duration::from_secs(2))
                .ok()
                .flatten()
        } else {
            None
        };
        self.watch = Some(Watch {
            period: Duration::from_secs_f64(1.0 / opts.rate),
            next: now,
            start: now,
            seq: 0,
            count: opts.count,
            end: opts.duration.map(|d| now + d),
            turned_on,
            table: None,
        });
    }

    fn watch_failed(&mut self, e: roverhat::Error) {
        let fatal = is_fatal(&e);
        self.error(&Failure::Sdk(e));
        if fatal {
            self.link_lost();
        }
    }

    /// Takes the next reading when one is due and prints it.
    fn poll_watch(&mut self) {
        let now = Instant::now();
        let Some(w) = self.watch.as_ref() else {
            return;
        };
        if w.count.is_some_and(|n| w.seq >= n) || w.end.is_some_and(|e| now >= e) {
            self.stop_watch("done");
            return;
        }
        if now < w.next {
            return;
        }
        let reading = match self.rover.as_mut() {
            None => return,
            Some(rover) => match rover.link_kind() {
                LinkKind::Stream => rover.read_sensors().map(Some),
                LinkKind::Ble => rover.poll_telemetry(Duration::ZERO),
            },
        };
        match reading {
            Ok(Some(r)) if r.is_blank() => self.telemetry_again(),
            Ok(Some(r)) => self.print_reading(&r),
            Ok(None) => {}
            Err(e) if is_fatal(&e) => {
                self.error(&Failure::Sdk(e));
                self.link_lost();
                return;
            }
            // A reading that did not come: the next one is due anyway.
            Err(_) => {}
        }
        if let Some(w) = self.watch.as_mut() {
            w.next += w.period;
            if w.next < now {
                w.next = now + w.period;
            }
        }
    }

    /// The board reset (a command of the shell's, or another host's):
    /// telemetry is off again (D12); turn it back on for the watch.
    fn telemetry_again(&mut self) {
        if let Some(rover) = self.rover.as_mut() {
            if rover.set_telemetry(Switch::On).is_ok() {
                if let Some(w) = self.watch.as_mut() {
                    w.turned_on = true;
                }
            }
        }
    }

    fn print_reading(&mut self, r: &Reading) {
        let Some(w) = self.watch.as_mut() else {
            return;
        };
        let t = r.at.saturating_duration_since(w.start);
        let seq = w.seq;
        w.seq += 1;
        let text = if self.json {
            format!("{}\n", crate::watch::json_row(seq, t, r))
        } else {
            let fits = Table::for_width(terminal_width());
            let mut text = String::new();
            if w.table != Some(fits) {
                w.table = Some(fits);
                text.push_str(&fits.header());
                text.push('\n');
            }
            text.push_str(&fits.row(seq, t, r));
            text.push('\n');
            text
        };
        self.show(&text);
    }

    fn stop_watch(&mut self, why: &str) {
        let Some(w) = self.watch.take() else {
            return;
        };
        let secs = w.start.elapsed().as_secs_f64();
        let mut text = format!("watch {why}: {} readings in {secs:.1} s", w.seq);
        if w.turned_on {
            match self.rover.as_mut().map(|r| r.set_telemetry(Switch::Off)) {
                Some(Ok(_)) => text.push_str("; telemetry off again"),
                Some(Err(e)) => text.push_str(&format!("; telemetry left on ({e})")),
                None => {}
            }
        }
        text.push('\n');
        self.show(&text);
        self.printer = None;
    }

    fn sent_text(&self) -> String {
        match self.sent {
            1 => String::from("1 command"),
            n => format!("{n} commands"),
        }
    }

    /// Leaving: the watch stops, the motors are stopped.
    fn leave(&mut self) -> Exit {
        self.stop_watch("stopped");
        let outcome = match self.rover.as_mut() {
            Some(rover) => rover.kill().map(|_| rover.link_name()),
            None => {
                let f = Failure::Usage(String::from("the link was lost"));
                self.con.note(&format!(
                    "shell: {} sent; {}\n",
                    self.sent_text(),
                    crate::dashboard::stop_text(false, Some(&f))
                ));
                return Exit::Transport;
            }
        };
        match outcome {
            Ok(name) => {
                self.con.note(&format!(
                    "shell: {} sent on {name}; motors stopped (Kill All Motors)\n",
                    self.sent_text()
                ));
                Exit::Success
            }
            Err(e) => {
                let f = Failure::Sdk(e);
                self.con.note(&format!(
                    "shell: {} sent; {}\n",
                    self.sent_text(),
                    crate::dashboard::stop_text(false, Some(&f))
                ));
                f.exit()
            }
        }
    }
}

/// The terminal's settings on stdin, put back on leaving whatever state
/// the line editor was in.
struct TtyState {
    #[cfg(unix)]
    saved: Option<rustix::termios::Termios>,
}

impl TtyState {
    fn save() -> TtyState {
        TtyState {
            #[cfg(unix)]
            saved: rustix::termios::tcgetattr(std::io::stdin()).ok(),
        }
    }

    fn restore(&self) {
        #[cfg(unix)]
        if let Some(t) = &self.saved {
            let _ = rustix::termios::tcsetattr(
                std::io::stdin(),
                rustix::termios::OptionalActions::Now,
                t,
            );
        }
    }
}
