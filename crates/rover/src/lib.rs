//! The `rover` command-line tool for the RoverHatGen2.
//!
//! The binary is a thin shell over this library so that every subcommand
//! can be tested in-process as well as end to end:
//!
//! - [`vocab`]: the command vocabulary (`throttle 1=50 2=-100`, `kill`,
//!   `raw 0x0042 ...`) shared by every subcommand that sends a command;
//! - [`hex`]: reading and printing bytes in hex;
//! - [`frame`]: `rover frame encode|decode`, the offline frame tool.
//!
//! [`run`] parses a command line and returns a [`Report`]: what to print on
//! stdout and stderr and the exit status. Exit statuses are a contract that
//! scripts rely on ([`Exit`]): 0 success, 1 a frame or reply that is invalid,
//! 2 a usage error (bad arguments), with nothing on stdout.
//!
//! ```
//! let r = rover_cli::run(["rover", "frame", "encode", "kill"]);
//! assert_eq!(r.exit, rover_cli::Exit::Success);
//! assert!(r.stdout.starts_with("0xEF 0xBE 0xAD 0xDE 0x07 0x00"));
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use std::ffi::OsString;

use clap::{Parser, Subcommand};

pub mod frame;
pub mod hex;
pub mod vocab;

/// The exit status of a `rover` invocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// 0: done.
    Success,
    /// 1: the input was read but is invalid (a damaged frame, an unknown
    /// command id, a parameter the board would refuse).
    Invalid,
    /// 2: the command line itself is wrong; nothing was printed on stdout.
    Usage,
}

impl Exit {
    /// The process exit code.
    #[must_use]
    pub fn code(self) -> u8 {
        match self {
            Exit::Success => 0,
            Exit::Invalid => 1,
            Exit::Usage => 2,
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

/// The `rover` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "rover",
    version,
    about = "Tools for the RoverHatGen2 motor-controller HAT",
    propagate_version = true
)]
pub struct Cli {
    /// Print JSON (one object per line) instead of text.
    #[arg(long, global = true)]
    pub json: bool,

    /// What to do.
    #[command(subcommand)]
    pub command: TopCommand,
}

/// The subcommands of `rover`.
#[derive(Debug, Clone, Subcommand)]
pub enum TopCommand {
    /// Encode and decode UART frames offline
    #[command(subcommand)]
    Frame(frame::FrameCommand),
}

/// Parses `args` (the first is the program name) and runs the command.
pub fn run<I, T>(args: I) -> Report
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let mut text = e.render().to_string();
            if !text.ends_with('\n') {
                text.push('\n');
            }
            return if e.use_stderr() {
                Report {
                    stdout: String::new(),
                    stderr: text,
                    exit: Exit::Usage,
                }
            } else {
                // --help and --version.
                Report::ok(text)
            };
        }
    };
    match &cli.command {
        TopCommand::Frame(cmd) => frame::run(cmd, cli.json),
    }
}
