//! `rover ble scan`: Bluetooth LE devices in range (cargo feature `ble`).
//!
//! Lists what the adapter hears during `--duration`: address, advertised
//! name, signal strength, and whether the device advertises the RoverHat
//! Control service (D22), which a board does in the Peripheral role (SW1
//! held at power-on). Either the name or the address then goes to
//! `--ble=NAME|ADDR`.

use std::time::Duration;

use clap::{Args, Subcommand};
use roverhat::BleError;
use serde::Serialize;

/// One device in `rover ble scan --json`.
#[derive(Serialize)]
struct SeenJson<'a> {
    address: &'a str,
    name: Option<&'a str>,
    rssi_dbm: Option<i16>,
    roverhat: bool,
}

/// `rover ble scan --json`.
#[derive(Serialize)]
struct ScanJson<'a> {
    devices: Vec<SeenJson<'a>>,
}

use crate::{Console, Exit, Failure};

/// The subcommands of `rover ble`.
#[derive(Debug, Clone, Subcommand)]
pub enum BleCommand {
    /// List BLE devices in range; RoverHats in the Peripheral role are marked
    Scan(ScanArgs),
}

/// Arguments of `rover ble scan`.
#[derive(Debug, Clone, Args)]
pub struct ScanArgs {
    /// How long to listen (e.g. 5s)
    #[arg(long, value_name = "DURATION", default_value = "5s",
          value_parser = crate::link::parse_timeout)]
    pub duration: Duration,

    /// List every device, not only RoverHats
    #[arg(long)]
    pub all: bool,
}

pub use roverhat::ble::btleplug::Seen;

/// Listens for `duration` on the first adapter, through the SDK's BLE
/// adapter ([`roverhat::ble::btleplug::scan`]).
///
/// # Errors
/// [`BleError::NoAdapter`] or a backend error.
pub fn scan(duration: Duration) -> Result<Vec<Seen>, BleError> {
    roverhat::ble::btleplug::scan(duration)
}

/// `rover ble ...`.
pub fn run(cmd: &BleCommand, json: bool, con: &mut Console<'_>) -> Exit {
    let BleCommand::Scan(args) = cmd;
    let seen = match scan(args.duration) {
        Ok(s) => s,
        Err(e) => return con.fail(&Failure::Sdk(roverhat::Error::from(e))),
    };
    let shown: Vec<&Seen> = seen.iter().filter(|s| args.all || s.roverhat).collect();
    let text = if json {
        let devices = shown
            .iter()
            .map(|s| SeenJson {
                address: &s.address,
                name: s.name.as_deref(),
                rssi_dbm: s.rssi,
                roverhat: s.roverhat,
            })
            .collect();
        format!("{}\n", crate::output::to_json(&ScanJson { devices }))
    } else if shown.is_empty() {
        format!(
            "no RoverHat heard in {:?} ({} other device(s); --all lists them): boot the board \
             with SW1 held so it advertises in the Peripheral role (LED D1 green)\n",
            args.duration,
            seen.len()
        )
    } else {
        shown
            .iter()
            .map(|s| {
                format!(
                    "{}  {:<20} {:>5}  {}\n",
                    s.address,
                    s.name.as_deref().unwrap_or("(no name)"),
                    s.rssi
                        .map_or_else(|| String::from("?"), |r| format!("{r}dBm")),
                    if s.roverhat { "RoverHat" } else { "" }
                )
            })
            .collect()
    };
    con.print(&text);
    Exit::Success
}
