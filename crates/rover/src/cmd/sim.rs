//! The digital twin from the command line: `--sim` (the twin in-process
//! as the link of any device command) and `rover sim` (the twin served on
//! a pseudo-terminal or TCP for other programs).
//!
//! The in-process link is the SDK's own [`roverhat::sim`]: a
//! [`SimHandle`] runs the twin in step with the wall clock (`speed` times
//! as fast), and its [`transport`](SimHandle::transport) is the board's
//! UART. `--sim` opens a fresh twin at real time ([`open`]); `rover demo`
//! runs one faster. The device answers within 1 ms of virtual time (D23),
//! so a command's round trip is a fraction of a millisecond of wall time.
//!
//! A client over a faster-than-real-time twin must wait out resets in
//! virtual time too: [`client_config`] scales the SDK's reset and busy
//! waits by `1 / speed`.
//!
//! ```
//! use roverhat::Rover;
//! use roverhat_cli::sim::client_config;
//! use roverhat::sim::{SimHandle, TwinConfig};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let twin = SimHandle::new(TwinConfig::default())?.with_speed(4.0);
//! let mut rover = Rover::new(twin.transport()).with_config(client_config(4.0));
//! rover.set_all([roverhat::Throttle::new(50)?; 4])?;
//! assert_eq!(twin.view().throttles, [50; 4]);
//! rover.kill()?;
//! # Ok(())
//! # }
//! ```

use std::ffi::OsString;

use clap::{Args, Parser};
use roverhat::sim::{SimHandle, TwinConfig, TwinError};
use roverhat_sim::cli::SimArgs;

use crate::link::LinkArgs;
use crate::{Console, Exit, Failure};

/// A fresh twin (a new board in a 3 m x 2 m arena) from `config`, run
/// `speed` times as fast as the wall clock.
///
/// # Errors
/// [`TwinError`] if the twin cannot be built.
pub fn open(config: TwinConfig, speed: f64) -> Result<SimHandle, TwinError> {
    SimHandle::new(config).map(|h| h.with_speed(speed))
}

/// The SDK settings for a twin running `speed` times as fast (one
/// definition, in the SDK).
pub use roverhat::sim::client_config;

/// Arguments after `rover sim`, handed to the twin's own parser (its
/// options `--tcp` and `--baud` share their names with the link flags, so
/// they cannot be declared twice).
#[derive(Debug, Clone, Args)]
#[command(disable_help_flag = true)]
pub struct SimPassthrough {
    /// Options of the twin; `rover sim --help` lists them
    #[arg(
        value_name = "OPTIONS",
        num_args = 0..,
        trailing_var_arg = true,
        allow_hyphen_values = true
    )]
    pub args: Vec<OsString>,
}

/// The parser of `rover sim`'s own options.
#[derive(Debug, Parser)]
#[command(
    name = "rover sim",
    about = "Serve the digital twin's UART on a pseudo-terminal or TCP until Ctrl-C",
    after_help = "Connect with `rover --port PTY ...` or `rover --tcp ADDR ...`, or any program that speaks the UART protocol."
)]
struct SimCli {
    #[command(flatten)]
    sim: SimArgs,
    #[command(flatten)]
    fleet: crate::cmd::simfleet::FleetSimArgs,
}

/// Parses `rover sim`'s options: the link flags `--tcp` and `--baud`
/// given anywhere on the command line mean the twin's own.
///
/// # Errors
/// clap's error (help included) for the options.
#[cfg(test)]
fn sim_args(link: &LinkArgs, rest: &[OsString]) -> Result<SimArgs, clap::Error> {
    sim_cli(link, rest).map(|c| c.sim)
}

fn sim_cli(link: &LinkArgs, rest: &[OsString]) -> Result<SimCli, clap::Error> {
    let mut argv: Vec<OsString> = vec![OsString::from("rover sim")];
    if let Some(tcp) = &link.tcp {
        argv.push("--tcp".into());
        argv.push(tcp.into());
    }
    if let Some(baud) = link.baud {
        argv.push("--baud".into());
        argv.push(baud.to_string().into());
    }
    argv.extend(rest.iter().cloned());
    SimCli::try_parse_from(argv)
}

/// `rover sim`: serves the twin until Ctrl-C.
pub fn serve(args: &SimPassthrough, link: &LinkArgs, con: &mut Console<'_>) -> Exit {
    if link.port.is_some() {
        return con.fail(&Failure::Usage(String::from(
            "rover sim makes a pseudo-terminal for hosts to open (--pty-link PATH names it); \
             --port names a port to talk to",
        )));
    }
    let mut foreign = Vec::new();
    if link.sim {
        foreign.push("--sim");
    }
    if link.server.is_some() {
        foreign.push("--server");
    }
    if link.timeout.is_some() {
        foreign.push("--timeout");
    }
    if link.token.is_some() {
        foreign.push("--token");
    }
    #[cfg(not(feature = "ble"))]
    if link.ble_unbuilt.is_some() {
        foreign.push("--ble");
    }
    #[cfg(feature = "ble")]
    if link.ble.is_some() {
        foreign.push("--ble");
    }
    if !foreign.is_empty() {
        return con.fail(&Failure::Usage(format!(
            "rover sim serves the twin (on --pty-link PATH or --tcp ADDR) and opens no link; \
             drop {}",
            foreign.join(" and ")
        )));
    }
    let (record, rest) = match crate::cmd::sim_record::take_record_flag(&args.args) {
        Ok(x) => x,
        Err(f) => return con.fail(&f),
    };
    let sim = match sim_cli(link, &rest) {
        Ok(SimCli {
            sim,
            fleet: fleet @ crate::cmd::simfleet::FleetSimArgs { fleet: Some(n), .. },
        }) => return crate::cmd::simfleet::run(&sim, &fleet, n, con),
        Ok(s) => s.sim,
        Err(e) => {
            let text = e.render().to_string();
            return if e.use_stderr() {
                con.note(&text);
                Exit::Usage
            } else {
                con.print(&text);
                Exit::Success
            };
        }
    };
    // Options that do not fit together (a start pose outside the arena)
    // are a usage error, found before anything is served.
    if let Err(e) = sim.plant_config() {
        return con.fail(&Failure::Usage(e.to_string()));
    }
    if let Some(path) = &record {
        return crate::cmd::sim_record::serve(&sim, path, con);
    }
    let shutdown = match roverhat_sim::signal::Shutdown::install() {
        Ok(s) => s,
        Err(e) => {
            return con.fail(&Failure::Usage(format!(
                "cannot install the Ctrl-C handler: {e}"
            )))
        }
    };
    match roverhat_sim::serve::run(&sim, &shutdown) {
        Ok(()) => Exit::Success,
        Err(e) => {
            con.note(&format!("error: {e}\n"));
            Exit::Transport
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat::{Rover, Switch, Throttle};
    use std::thread;
    use std::time::Duration;
    use std::time::Instant;

    #[test]
    fn commands_reach_the_twin() {
        let twin = open(TwinConfig::default(), 1.0).unwrap();
        let mut rover = Rover::new(twin.transport());
        rover.set_all([Throttle::new(40).unwrap(); 4]).unwrap();
        assert_eq!(twin.view().throttles, [40; 4]);
        rover.set_telemetry(Switch::On).unwrap();
        let r = rover.read_sensors().unwrap();
        assert!(
            (r.accel_mg()[2] - 1000.0).abs() < 100.0,
            "{:?}",
            r.accel_mg()
        );
        rover.kill().unwrap();
        assert_eq!(twin.view().throttles, [0; 4]);
        assert!(rover.link_name().contains("twin"));
    }

    #[test]
    fn fast_twin_waits_out_resets_in_virtual_time() {
        let speed = 20.0;
        let twin = open(TwinConfig::default(), speed).unwrap();
        let mut rover = Rover::new(twin.transport()).with_config(client_config(speed));
        rover.set_telemetry(Switch::On).unwrap();
        let t0 = Instant::now();
        rover
            .set_peripheral(roverhat::Peripheral::Modi, Switch::On)
            .unwrap();
        // 500 ms of twin time is 25 ms here. The first command after it
        // checks that the board is back, and turns telemetry on again.
        thread::sleep(Duration::from_millis(40));
        let r = rover.read_sensors().unwrap();
        assert!(
            t0.elapsed() < Duration::from_millis(400),
            "{:?}",
            t0.elapsed()
        );
        assert_eq!(rover.stats().resets_seen, 1);
        assert!(r.tof_mm() > 0, "MODI on: the TOF reads");
        assert_eq!(twin.view().telemetry, Switch::On);
    }

    #[test]
    fn sim_options_take_the_link_flags() {
        let link = LinkArgs {
            tcp: Some("127.0.0.1:0".into()),
            baud: Some(9600),
            ..LinkArgs::default()
        };
        let a = sim_args(&link, &["--seed".into(), "7".into()]).unwrap();
        assert_eq!(a.seed, 7);
        assert_eq!(a.baud, Some(9600));
        assert!(a.tcp.is_some());
        let help = sim_args(&LinkArgs::default(), &["--help".into()]).unwrap_err();
        assert!(!help.use_stderr());
        assert!(help.render().to_string().contains("--arena"));
    }
}
