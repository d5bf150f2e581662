//! `rover sim --fleet N --mqtt URL`: N twins in one process, each with a
//! bridge of its own (its own MQTT connection, its own threads), named
//! `PREFIX1` ... `PREFIXN` (`twin-1` ... by default). For trying a fleet
//! view without a fleet, and for measuring a broker
//! (`cargo xtask bench-fleet`).
//!
//! Twin `i` is seeded with `--seed` plus `i`, so every twin's noise
//! differs; all share `--arena`, `--start`, `--battery` and a `--speed`
//! factor. Each keeps its settings memory in memory only.

use std::thread;
use std::time::Duration;

use clap::Args;
use roverhat::sim::{SimHandle, TwinConfig};
use roverhat::Rover;
use roverhat_sim::cli::SimArgs;
use roverhat_sim::clock::Speed;

use super::bridge::{self, check_id, Settings};
use super::mqtt::BrokerArgs;
use crate::{interrupt, Console, Exit, Failure};

/// The options `rover sim` takes for a fleet.
#[derive(Debug, Clone, Default, Args)]
pub struct FleetSimArgs {
    /// Run N twins in this process, each bridged to --mqtt (no pty or TCP)
    #[arg(long, value_name = "N", requires = "mqtt", value_parser = clap::value_parser!(u32).range(1..=10_000), help_heading = "Fleet")]
    pub fleet: Option<u32>,

    /// The broker of --fleet: mqtt://HOST[:PORT] or mqtts://HOST[:PORT]
    #[arg(long, value_name = "URL", help_heading = "Fleet")]
    pub mqtt: Option<String>,

    /// User name for the broker (every twin logs in as it)
    #[arg(long, value_name = "NAME", help_heading = "Fleet")]
    pub username: Option<String>,

    /// File holding the broker password (its first line)
    #[arg(
        long,
        value_name = "PATH",
        requires = "username",
        help_heading = "Fleet"
    )]
    pub password_file: Option<std::path::PathBuf>,

    /// PEM file of the CA that signed the broker's certificate (mqtts://)
    #[arg(long, value_name = "PATH", help_heading = "Fleet")]
    pub ca_file: Option<std::path::PathBuf>,

    /// Names of the twins: PREFIX1 ... PREFIXN
    #[arg(
        long,
        value_name = "PREFIX",
        default_value = "twin-",
        help_heading = "Fleet"
    )]
    pub prefix: String,

    /// Telemetry readings a second, each twin
    #[arg(long, value_name = "HZ", default_value_t = 10.0, value_parser = crate::watch::parse_rate, help_heading = "Fleet")]
    pub rate: f64,
}

/// The names of a fleet of `n` with `prefix`.
#[must_use]
pub fn names(prefix: &str, n: u32) -> Vec<String> {
    (1..=n).map(|i| format!("{prefix}{i}")).collect()
}

/// Runs the fleet until Ctrl-C.
pub fn run(sim: &SimArgs, fleet: &FleetSimArgs, n: u32, con: &mut Console<'_>) -> Exit {
    let refuse = |what: &str| {
        Failure::Usage(format!(
            "--fleet runs in-process twins reached through the broker; drop {what}"
        ))
    };
    if sim.tcp.is_some() || sim.pty_link.is_some() || sim.baud.is_some() {
        return con.fail(&refuse("--tcp, --pty-link and --baud"));
    }
    if sim.trace.is_some() || sim.gamepad || sim.peripheral || sim.fault.is_some() {
        return con.fail(&refuse("--trace, --gamepad, --peripheral and --fault"));
    }
    if sim.nvm.is_some() {
        return con.fail(&refuse(
            "--nvm (each twin of a fleet keeps its settings in memory)",
        ));
    }
    let speed = match sim.speed {
        Speed::Factor(f) => f,
        Speed::Max => return con.fail(&refuse("--speed max (give a factor)")),
    };
    let names = names(&fleet.prefix, n);
    if let Some(e) = names.last().and_then(|n| check_id(n).err()) {
        return con.fail(&Failure::Usage(e));
    }
    let broker = BrokerArgs {
        mqtt: fleet.mqtt.clone().unwrap_or_default(),
        username: fleet.username.clone(),
        password_file: fleet.password_file.clone(),
        ca_file: fleet.ca_file.clone(),
    };
    let mut plant = match sim.plant_config() {
        Ok(p) => p,
        Err(e) => return con.fail(&Failure::Usage(e.to_string())),
    };
    let seed = plant.seed;
    interrupt::install();
    let mut bridges = Vec::new();
    let mut twins = Vec::new();
    for (i, name) in (1u64..).zip(&names) {
        let options = match broker.options(&format!("roverhat-bridge-{name}")) {
            Ok(o) => o,
            Err(f) => return con.fail(&f),
        };
        plant.seed = seed.wrapping_add(i);
        let config = TwinConfig {
            plant: plant.clone(),
            ..TwinConfig::default()
        };
        let twin = match SimHandle::new(config) {
            Ok(t) => t.with_speed(speed),
            Err(e) => return con.fail(&Failure::Usage(format!("cannot start twin {name}: {e}"))),
        };
        let rover = Rover::new(twin.transport()).with_config(twin.client_config());
        let link = format!("twin {i} of {n} (in-process)");
        bridges.push(bridge::spawn(
            rover,
            link,
            Settings {
                id: name.clone(),
                rate: fleet.rate,
                options,
            },
        ));
        twins.push(twin);
    }
    con.print(&format!(
        "fleet: {n} twins bridged to {} as {}1..{}{n} (Ctrl-C stops)\n",
        broker.mqtt, fleet.prefix, fleet.prefix
    ));
    let mut all_up = false;
    let mut failure = None;
    while !interrupt::requested() && failure.is_none() {
        thread::sleep(Duration::from_millis(100));
        for b in &bridges {
            let _ = b.notes();
        }
        failure = bridges.iter().find_map(bridge::Running::failed);
        if !all_up && bridges.iter().all(bridge::Running::connected) {
            all_up = true;
            con.note(&format!("all {n} bridges connected\n"));
        }
    }
    let stoppers: Vec<_> = bridges
        .into_iter()
        .map(|b| thread::spawn(move || b.stop()))
        .collect();
    for s in stoppers {
        let _ = s.join();
    }
    drop(twins);
    match failure {
        None => Exit::Success,
        Some(m) => {
            con.note(&format!("error: {m}\n"));
            Exit::Transport
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_count_from_one() {
        assert_eq!(names("twin-", 3), ["twin-1", "twin-2", "twin-3"]);
        assert!(names("x", 0).is_empty());
    }
}
