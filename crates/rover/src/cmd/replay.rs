//! `rover replay`: a recorded run printed as `rover watch` prints a live
//! one.
//!
//! The readings of `/roverhat/telemetry` come out in the formats of
//! `watch` (`--format table|json|csv`, the same columns and keys), with
//! `t_s` counted from the first message of the file. `--speed max` (the
//! default) prints at once; `--speed 1` keeps the recorded pace, `--speed
//! N` runs N times as fast. A summary of every channel goes to stderr.
//!
//! A file cut short (a recorder killed outright) is read up to its last
//! complete chunk, with a warning on stderr, and exits 0. A file that is
//! not a recording (missing, empty, not MCAP, damaged before its first
//! message, an MCAP file without our channels) exits 2 with the reason,
//! before anything is printed on stdout.

use std::path::{Path, PathBuf};
use std::thread;
use std::time::{Duration, Instant};

use clap::Args;
use roverhat::record::{Event, Recording};

use crate::watch::{csv_row, json_row, table_row, Format, CSV_HEADER};
use crate::{interrupt, Console, Exit, Failure};

/// How fast a replay runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// As fast as it prints.
    Max,
    /// This many times the recorded pace.
    Factor(f64),
}

/// Parses `--speed`: `max`, or a factor in 0.01..=1000.
///
/// # Errors
/// A message naming what is accepted.
pub fn parse_speed(text: &str) -> Result<Speed, String> {
    if text.eq_ignore_ascii_case("max") {
        return Ok(Speed::Max);
    }
    match text.parse::<f64>() {
        Ok(x) if (0.01..=1000.0).contains(&x) => Ok(Speed::Factor(x)),
        _ => Err(format!(
            "'{text}' is not a speed: give max, or a factor in 0.01 to 1000 (1 is the recorded pace)"
        )),
    }
}

/// Arguments of `rover replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The MCAP file (from `rover record`, `demo --record` or `sim --record`)
    #[arg(value_name = "FILE.mcap")]
    pub file: PathBuf,

    /// max, or a factor of the recorded pace (1 = as recorded)
    #[arg(long, value_name = "1|N|max", default_value = "max", value_parser = parse_speed)]
    pub speed: Speed,

    /// Output format [default: table, or json with --json]
    #[arg(long, value_enum, ignore_case = true)]
    pub format: Option<Format>,
}

/// Reads the recording at `path`; a file that is not one is a usage error
/// (exit 2) naming the file.
///
/// # Errors
/// [`Failure::Usage`] with the reader's reason.
pub fn open(path: &Path) -> Result<Recording, Failure> {
    Recording::open(path).map_err(|e| Failure::Usage(format!("{}: {e}", path.display())))
}

/// The warning for a file cut short, if it was.
#[must_use]
pub fn truncation_note(path: &Path, run: &Recording) -> Option<String> {
    run.truncated().map(|why| {
        format!(
            "warning: {} was cut short ({why}); read up to its last complete chunk\n",
            path.display()
        )
    })
}

/// `rover replay`.
pub fn run(args: &ReplayArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let format = args
        .format
        .unwrap_or(if json { Format::Json } else { Format::Table });
    let run = match open(&args.file) {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    if let Some(note) = truncation_note(&args.file, &run) {
        con.note(&note);
    }
    interrupt::install();
    let first = run.span_ns().map_or(0, |(f, _)| f);
    match format {
        Format::Table => {
            con.print(&format!("{}\n", crate::watch::TABLE_HEADER));
        }
        Format::Csv => {
            con.print(&format!("{CSV_HEADER}\n"));
        }
        Format::Json => {}
    }
    let start = Instant::now();
    let mut seq = 0u64;
    for entry in run.entries() {
        let Event::Reading { reading, .. } = &entry.event else {
            continue;
        };
        let t = Duration::from_nanos(entry.log_time_ns.saturating_sub(first));
        if let Speed::Factor(x) = args.speed {
            let due = start + t.div_f64(x);
            while Instant::now() < due && !interrupt::requested() {
                thread::sleep((due - Instant::now()).min(Duration::from_millis(50)));
            }
        }
        if interrupt::requested() {
            break;
        }
        let line = match format {
            Format::Json => json_row(seq, t, reading).to_string(),
            Format::Csv => csv_row(seq, t, reading),
            Format::Table => table_row(seq, t, reading),
        };
        if !con.print(&format!("{line}\n")) {
            break;
        }
        seq += 1;
    }
    let counts = run.counts();
    let list: Vec<String> = counts.iter().map(|(t, n)| format!("{t} {n}")).collect();
    let span = run
        .span_ns()
        .map_or(0.0, |(f, l)| Duration::from_nanos(l - f).as_secs_f64());
    con.note(&format!(
        "{seq} readings over {span:.2} s from {}; messages: {}\n",
        args.file.display(),
        list.join(", ")
    ));
    Exit::Success
}
