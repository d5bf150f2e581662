//! `rover record`: a run to an MCAP file, over any link.
//!
//! Turns telemetry on (and off again at the end if it was off), polls at
//! `--rate` over UART (BLE notifies at its own 1 Hz, D15), and writes
//! every command, answer and reading, the link statistics about once a
//! second and, over `--sim`, the twin's ground truth, through the SDK's
//! [`Recorder`]. It stops after `--duration` or at Ctrl-C (SIGINT, SIGTERM,
//! SIGHUP) and ends the file properly either way. Killed outright, it
//! leaves a file that `rover replay` reads up to its last chunk (chunks are
//! flushed at least once a second).
//!
//! The channels are listed in [`roverhat::record`]. Exit status: 0 when
//! the file is complete, 2 when it cannot be created, 3 when the link
//! failed (the file still ends properly, with what came before).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;
use roverhat::record::{self, Recorder};
use roverhat::{LinkKind, Rover, Switch};
use serde_json::json;

use crate::link::LinkArgs;
use crate::{interrupt, Console, Exit, Failure};

/// Arguments of `rover record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// The MCAP file to write (replaced if it exists)
    #[arg(long, value_name = "FILE.mcap")]
    pub out: PathBuf,

    /// Stop after this long (e.g. 10s, 2min) [default: until Ctrl-C]
    #[arg(long, value_name = "DURATION", value_parser = crate::link::parse_timeout)]
    pub duration: Option<Duration>,

    /// Polls per second over UART (BLE notifies at its own 1 Hz)
    #[arg(long, value_name = "HZ", default_value_t = 10.0, value_parser = crate::watch::parse_rate)]
    pub rate: f64,
}

/// Creates the recorder for `path`, as a usage error when it cannot be.
///
/// # Errors
/// [`Failure::Usage`] naming the file.
pub fn create(path: &std::path::Path) -> Result<Recorder, Failure> {
    Recorder::create(path).map_err(|e| Failure::Usage(e.to_string()))
}

/// `rover record`.
pub fn run(args: &RecordArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let (mut rover, twin) = match link.open_watched() {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    let recorder = match create(&args.out) {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    let recorder = match twin {
        Some(t) => recorder.track_twin(t),
        None => recorder,
    };
    recorder.attach(&mut rover);
    interrupt::install();
    let start = Instant::now();
    let outcome = record(&mut rover, &recorder, args);
    recorder.record_link(rover.stats());
    let summary = recorder.finish();
    let secs = start.elapsed().as_secs_f64();
    let summary = match summary {
        Ok(s) => s,
        Err(e) => return con.fail(&Failure::Usage(e.to_string())),
    };
    let readings = summary.count(record::TELEMETRY);
    let commands = summary.count(record::COMMAND);
    if json {
        con.print(&format!(
            "{}\n",
            json!({
                "file": args.out.display().to_string(),
                "seconds": (secs * 1000.0).round() / 1000.0,
                "messages": summary.messages,
            })
        ));
    }
    con.note(&format!(
        "recorded {readings} readings, {commands} commands and {} messages in all in {secs:.1} s on {} to {}\n",
        summary.total(),
        rover.link_name(),
        args.out.display()
    ));
    match outcome {
        Ok(()) => Exit::Success,
        Err(f) => con.fail(&f),
    }
}

/// Records until the duration ends, Ctrl-C or a link failure.
fn record(rover: &mut Rover, recorder: &Recorder, args: &RecordArgs) -> Result<(), Failure> {
    let was_on = rover.link_kind() != LinkKind::Ble && !rover.read_sensors()?.is_blank();
    let end = args.duration.map(|d| Instant::now() + d);
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let result = (|| {
        let mut telemetry = rover.telemetry(period)?;
        loop {
            if end.is_some_and(|e| Instant::now() >= e) || interrupt::requested() {
                return Ok(());
            }
            match telemetry.next() {
                Some(Ok(_)) => recorder.record_link_if_due(telemetry.rover().stats()),
                Some(Err(e)) => return Err(Failure::Sdk(e)),
                None => return Ok(()),
            }
        }
    })();
    if !was_on {
        let off = rover.set_telemetry(Switch::Off);
        if result.is_ok() {
            off?;
        }
    }
    result
}
