//! `rover sim --record FILE.mcap`: the twin served to other programs, its
//! ground truth recorded.
//!
//! The host on the other end of the pseudo-terminal or TCP link keeps its
//! own log (its commands and readings); what only the twin knows goes to
//! the file: `/roverhat/pose`, `/tf` and `/roverhat/twin` (true throttles,
//! currents, speeds, BLE role and state, LEDs, virtual time), about 20
//! times a second of wall time. The file ends properly at Ctrl-C.

use std::path::Path;
use std::time::{Duration, Instant};

use roverhat_sim::cli::SimArgs;
use roverhat_sim::serve::Server;
use roverhat_sim::signal::Shutdown;

use crate::{Console, Exit, Failure};

/// Wall time between two snapshots of the twin.
pub const PERIOD: Duration = Duration::from_millis(50);

/// Takes `--record FILE` (or `--record=FILE`) out of `rover sim`'s
/// options; returns the file, if given, and the options left.
///
/// # Errors
/// A usage message when `--record` has no file.
pub fn take_record_flag(
    args: &[std::ffi::OsString],
) -> Result<(Option<std::path::PathBuf>, Vec<std::ffi::OsString>), Failure> {
    let mut rest = Vec::new();
    let mut file = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let text = a.to_string_lossy();
        if text == "--record" {
            match it.next() {
                Some(f) => file = Some(f.into()),
                None => {
                    return Err(Failure::Usage(String::from(
                        "--record needs a file: rover sim --record FILE.mcap",
                    )))
                }
            }
        } else if let Some(f) = text.strip_prefix("--record=") {
            file = Some(f.into());
        } else {
            rest.push(a.clone());
        }
    }
    Ok((file, rest))
}

/// Serves the twin as `rover sim` does and records its ground truth to
/// `path` until Ctrl-C.
pub fn serve(sim: &SimArgs, path: &Path, con: &mut Console<'_>) -> Exit {
    let shutdown = match Shutdown::install() {
        Ok(s) => s,
        Err(e) => {
            return con.fail(&Failure::Usage(format!(
                "cannot install the Ctrl-C handler: {e}"
            )))
        }
    };
    let recorder = match super::record::create(path) {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    let mut server = match Server::new(sim) {
        Ok(s) => s,
        Err(e) => {
            con.note(&format!("error: {e}\n"));
            return Exit::Transport;
        }
    };
    con.print(&server.banner());
    con.note(&format!(
        "roverhat twin: recording its ground truth to {}\n",
        path.display()
    ));
    let mut last: Option<Instant> = None;
    let mut result = Ok(());
    while !shutdown.requested() {
        if let Err(e) = server.step() {
            result = Err(e);
            break;
        }
        if last.is_none_or(|t| t.elapsed() >= PERIOD) {
            last = Some(Instant::now());
            recorder.record_twin(&server.twin().view());
        }
    }
    server.finish(if result.is_ok() { "signal" } else { "error" });
    let summary = recorder.finish();
    match (result, summary) {
        (Ok(()), Ok(s)) => {
            con.note(&format!(
                "roverhat twin: {} snapshots of the twin in {}\n",
                s.count(roverhat::record::TWIN),
                path.display()
            ));
            Exit::Success
        }
        (Err(e), _) => {
            con.note(&format!("error: {e}\n"));
            Exit::Transport
        }
        (Ok(()), Err(e)) => con.fail(&Failure::Usage(e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_flag_is_taken_out() {
        let args: Vec<std::ffi::OsString> = ["--seed", "3", "--record", "x.mcap", "--speed", "2"]
            .iter()
            .map(Into::into)
            .collect();
        let (file, rest) = take_record_flag(&args).unwrap();
        assert_eq!(file, Some("x.mcap".into()));
        assert_eq!(rest.len(), 4);
        let (file, _) = take_record_flag(&["--record=y.mcap".into()]).unwrap();
        assert_eq!(file, Some("y.mcap".into()));
        assert!(take_record_flag(&["--record".into()]).is_err());
    }
}
