//! Serves the twin's UART on a pseudo-terminal (or TCP) until Ctrl-C:
//! `cargo run -p roverhat-sim --example serve -- [--tcp 127.0.0.1:0] [--speed max] ...`
//! takes the same options as `rover sim` (`--help` lists them).

use std::process::ExitCode;

use clap::Parser;
use roverhat_sim::cli::SimArgs;
use roverhat_sim::serve;
use roverhat_sim::signal::Shutdown;

/// The RoverHatGen2 digital twin.
#[derive(Debug, Parser)]
#[command(name = "serve")]
struct Cli {
    #[command(flatten)]
    sim: SimArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let shutdown = match Shutdown::install() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("serve: cannot install signal handlers: {e}");
            return ExitCode::FAILURE;
        }
    };
    match serve::run(&cli.sim, &shutdown) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("serve: {e}");
            ExitCode::FAILURE
        }
    }
}
