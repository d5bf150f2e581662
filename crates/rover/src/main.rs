//! The `rover` binary; everything lives in the `roverhat_cli` library.

use std::io::IsTerminal;
use std::process::ExitCode;

fn main() -> ExitCode {
    let stdout = std::io::stdout();
    let tty = stdout.is_terminal();
    let mut out = stdout.lock();
    let mut err = std::io::stderr();
    let mut con = roverhat_cli::Console::new(&mut out, &mut err, tty);
    let exit = roverhat_cli::run_on(std::env::args_os(), &mut con);
    ExitCode::from(exit.code())
}
