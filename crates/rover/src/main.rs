//! The `rover` binary; everything lives in the `rover_cli` library.

use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    let report = rover_cli::run(std::env::args_os());
    // A closed pipe (`rover ... | head`) is not worth a panic.
    let _ = std::io::stdout().write_all(report.stdout.as_bytes());
    let _ = std::io::stderr().write_all(report.stderr.as_bytes());
    ExitCode::from(report.exit.code())
}
