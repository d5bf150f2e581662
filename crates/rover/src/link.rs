//! Choosing and opening the link to a board: the global flags `--port`,
//! `--baud`, `--tcp`, `--ble`, `--sim` and `--timeout`.
//!
//! Exactly one link must be named; `rover` never picks a serial port on
//! its own, because the wrong guess would send motor commands to some
//! other device. With no link the command fails with exit status 2 and a
//! message that lists the serial ports found and the flags to choose one
//! ([`no_link_message`]); two links at once are a usage error too.
//!
//! ```
//! use clap::Parser;
//! use roverhat_cli::link::{LinkArgs, LinkChoice};
//!
//! #[derive(Parser)]
//! struct Cli {
//!     #[command(flatten)]
//!     link: LinkArgs,
//! }
//!
//! let cli = Cli::parse_from(["rover", "--tcp", "127.0.0.1:7878", "--timeout", "80ms"]);
//! assert_eq!(cli.link.choice().unwrap(), LinkChoice::Tcp("127.0.0.1:7878".into()));
//! assert_eq!(cli.link.config().timeout.as_millis(), 80);
//! // An explicit --timeout holds over TCP too; without one the timeout adapts.
//! assert!(!cli.link.config().adaptive);
//! assert!(Cli::parse_from(["rover", "--tcp", "x:1"]).link.config().adaptive);
//!
//! let both = Cli::parse_from(["rover", "--tcp", "x:1", "--port", "/dev/ttyUSB0"]);
//! assert!(both.link.choice().unwrap_err().to_string().contains("one link"));
//! ```

use std::time::Duration;

use clap::Args;
use roverhat::transport::serial::DEFAULT_BAUD;
use roverhat::transport::{SerialTransport, TcpTransport};
use roverhat::{Config, Rover};
use roverhat_protocol::frame::{COMMAND_FRAME_LEN, RESPONSE_FRAME_LEN};

use roverhat::sim::{SimHandle, TwinConfig};

use crate::{ports, Failure};

/// The flags that choose a link, shared by every device command.
#[derive(Debug, Clone, Default, Args)]
pub struct LinkArgs {
    /// Serial port of the board (`/dev/serial0` on a Raspberry Pi, `/dev/ttyUSB0`, `COM3`) [default: ROVER_PORT, or port in the config file; `rover link` tells]
    #[arg(long, global = true, value_name = "PATH", help_heading = "Link")]
    pub port: Option<String>,

    /// Baud rate of --port [default: 115200, the board's rate]
    #[arg(long, global = true, value_name = "BAUD", help_heading = "Link")]
    pub baud: Option<u32>,

    /// TCP address of the simulator (`rover sim --tcp ADDR`) or a serial-to-TCP bridge, a bare
    /// PORT meaning 127.0.0.1:PORT; `tls://HOST:PORT` for a bridge's TLS accepter (feature `tls`,
    /// with --tls-ca) [default: ROVER_TCP, or tcp in the config file]
    #[arg(long, global = true, value_name = "ADDR", help_heading = "Link")]
    pub tcp: Option<String>,

    /// PEM file of the CA certificate(s) a `--tcp tls://..` bridge's certificate must chain to
    #[cfg(feature = "tls")]
    #[arg(long, global = true, value_name = "FILE", help_heading = "Link")]
    pub tls_ca: Option<std::path::PathBuf>,

    /// Bluetooth LE to a board in the Peripheral role: `--ble` for the first
    /// board advertising the RoverHat service, `--ble=NAME` or `--ble=AA:BB:..`
    #[cfg(feature = "ble")]
    #[arg(
        long,
        global = true,
        value_name = "NAME|ADDR",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "",
        help_heading = "Link"
    )]
    pub ble: Option<String>,

    /// The digital twin, in-process (a fresh board in a 3 m x 2 m arena, real time)
    #[arg(long, global = true, help_heading = "Link")]
    pub sim: bool,

    /// The board of a `rover serve` hub, e.g. http://127.0.0.1:8080 (token from --token or ROVER_TOKEN)
    #[arg(long, global = true, value_name = "URL", help_heading = "Link")]
    pub server: Option<String>,

    /// The token of `rover serve` (its own, or the hub's for --server) [env: ROVER_TOKEN]
    #[arg(long, global = true, value_name = "TOKEN", help_heading = "Link")]
    pub token: Option<String>,

    /// How long each attempt waits for the board's answer (e.g. 50ms, 0.2s) [default: 50ms over --port; over --tcp it follows the measured round trip]
    #[arg(
        long,
        global = true,
        value_name = "DURATION",
        value_parser = parse_timeout,
        help_heading = "Link"
    )]
    pub timeout: Option<Duration>,

    /// `--ble` in a build without the feature: refused with the feature's name.
    #[cfg(not(feature = "ble"))]
    #[arg(
        long = "ble",
        global = true,
        hide = true,
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = ""
    )]
    pub ble_unbuilt: Option<String>,

    /// Where the link, `--baud` and `--timeout` came from (flags, the
    /// environment or the configuration file, [`LinkArgs::resolve`]).
    #[arg(skip)]
    pub origin: crate::config::LinkOrigin,
}

/// The link a command line names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkChoice {
    /// A serial port and its baud rate.
    Serial {
        /// The port's path.
        path: String,
        /// The baud rate.
        baud: u32,
    },
    /// A TCP address.
    Tcp(String),
    /// The in-process twin.
    Sim,
    /// A `rover serve` hub's URL.
    Server(String),
    /// Bluetooth LE: empty for the first board advertising the service,
    /// else a name or an address.
    #[cfg(feature = "ble")]
    Ble(String),
}

/// Parses `--timeout`: a duration with a unit, as the vocabulary writes
/// them (`50ms`, `0.2s`).
///
/// # Errors
/// The vocabulary's message for a malformed duration.
pub fn parse_timeout(text: &str) -> Result<Duration, String> {
    crate::vocab::parse_duration(text)
        .map(|ms| Duration::from_millis(u64::from(ms.get())))
        .map_err(|e| format!("{e} (e.g. 50ms or 0.5s)"))
}

impl LinkArgs {
    /// The flags of the links given, as written.
    fn given(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.port.is_some() {
            v.push("--port");
        }
        if self.tcp.is_some() {
            v.push("--tcp");
        }
        #[cfg(feature = "ble")]
        if self.ble.is_some() {
            v.push("--ble");
        }
        if self.sim {
            v.push("--sim");
        }
        if self.server.is_some() {
            v.push("--server");
        }
        v
    }

    /// Whether any link flag was given.
    #[must_use]
    pub fn any(&self) -> bool {
        !self.given().is_empty()
    }

    /// The flags of the link group given (the links, `--baud`, `--timeout`,
    /// `--token`), for the subcommands that open no link and refuse them.
    #[must_use]
    pub fn flags_given(&self) -> Vec<&'static str> {
        let mut v = self.given();
        #[cfg(not(feature = "ble"))]
        if self.ble_unbuilt.is_some() {
            v.push("--ble");
        }
        if self.baud.is_some() {
            v.push("--baud");
        }
        if self.timeout.is_some() {
            v.push("--timeout");
        }
        if self.token.is_some() {
            v.push("--token");
        }
        #[cfg(feature = "tls")]
        if self.tls_ca.is_some() {
            v.push("--tls-ca");
        }
        v
    }

    /// Refuses the link flags for a subcommand that opens no link.
    ///
    /// # Errors
    /// [`Failure::Usage`] naming the flags given and why they do not apply.
    pub fn refuse(&self, why: &str) -> Result<(), Failure> {
        let given = self.flags_given();
        if given.is_empty() {
            Ok(())
        } else {
            Err(Failure::Usage(format!(
                "{why}; drop {}",
                given.join(" and ")
            )))
        }
    }

    /// Fills in the link, `--baud` and `--timeout` from `defaults` where the
    /// command line gives none (`ROVER_PORT` / `ROVER_TCP` over the
    /// configuration file), and notes where each came from in
    /// [`LinkArgs::origin`].
    ///
    /// # Errors
    /// [`Failure::Usage`] when both variables are set, or the file's
    /// timeout is not a duration.
    pub fn resolve(&mut self, defaults: &crate::config::Defaults) -> Result<(), Failure> {
        use crate::config::{Origin, ENV_PORT, ENV_TCP};
        #[cfg(not(feature = "ble"))]
        let ble_flag = self.ble_unbuilt.is_some();
        #[cfg(feature = "ble")]
        let ble_flag = false;
        let file = defaults.file.as_ref();
        if !self.any() && !ble_flag {
            match (&defaults.env_port, &defaults.env_tcp) {
                (Some(_), Some(_)) => {
                    return Err(Failure::Usage(format!(
                        "{ENV_PORT} and {ENV_TCP} each name a link; unset one (a link flag \
                         on the command line wins over both)"
                    )))
                }
                (Some(p), None) => {
                    self.port = Some(p.clone());
                    self.origin.link = Origin::Env(ENV_PORT);
                }
                (None, Some(t)) => {
                    self.tcp = Some(t.clone());
                    self.origin.link = Origin::Env(ENV_TCP);
                }
                (None, None) => {
                    if let Some((path, f)) = file {
                        if let Some(p) = &f.port {
                            self.port = Some(p.clone());
                            self.origin.link = Origin::File(path.clone());
                        } else if let Some(t) = &f.tcp {
                            self.tcp = Some(t.clone());
                            self.origin.link = Origin::File(path.clone());
                        }
                    }
                }
            }
        }
        if self.baud.is_some() {
            self.origin.baud = Origin::Flag;
        } else if let (Some((path, f)), true) = (file, self.port.is_some()) {
            // A baud rate is a serial port's: over TCP only --baud says the
            // far end is a UART.
            if let Some(b) = f.baud {
                self.baud = Some(b);
                self.origin.baud = Origin::File(path.clone());
            }
        }
        if self.timeout.is_some() {
            self.origin.timeout = Origin::Flag;
        } else if let Some((t, path)) = defaults.file_timeout()? {
            self.timeout = Some(t);
            self.origin.timeout = Origin::File(path);
        }
        Ok(())
    }

    /// The one link named.
    ///
    /// # Errors
    /// [`Failure::Usage`] when none or more than one is named, or when
    /// `--baud` is given without a serial port or as zero.
    pub fn choice(&self) -> Result<LinkChoice, Failure> {
        let given = self.given();
        if given.len() > 1 {
            return Err(Failure::Usage(format!(
                "{} each name a link; give one link only",
                given.join(" and ")
            )));
        }
        if self.baud == Some(0) {
            return Err(Failure::Usage(String::from(
                "--baud 0 is not a baud rate; the board runs at 115200",
            )));
        }
        #[cfg(not(feature = "ble"))]
        if self.ble_unbuilt.is_some() {
            return Err(Failure::Usage(String::from(
                "--ble needs rover built with the cargo feature `ble` \
                 (cargo install --path crates/rover --features ble)",
            )));
        }
        self.check_timeout()?;
        if let Some(path) = &self.port {
            return Ok(LinkChoice::Serial {
                path: path.clone(),
                baud: self.baud.unwrap_or(DEFAULT_BAUD),
            });
        }
        if let Some(addr) = &self.tcp {
            return Ok(LinkChoice::Tcp(tcp_address(addr)));
        }
        #[cfg(feature = "ble")]
        if let Some(target) = &self.ble {
            return Ok(LinkChoice::Ble(target.clone()));
        }
        if self.sim {
            return Ok(LinkChoice::Sim);
        }
        if let Some(url) = &self.server {
            return Ok(LinkChoice::Server(url.clone()));
        }
        Err(Failure::Usage(no_link_message(&ports::list())))
    }

    /// Refuses a `--timeout` shorter than one round trip on a wire of known
    /// baud rate: it could only ever time out, after the command was sent.
    fn check_timeout(&self) -> Result<(), Failure> {
        let (Some(timeout), Some(baud)) = (self.timeout, self.wire_baud()) else {
            return Ok(());
        };
        let least = round_trip(baud);
        if timeout >= least {
            return Ok(());
        }
        let from = match &self.origin.timeout {
            crate::config::Origin::File(p) => format!(" (timeout in {})", p.display()),
            _ => String::new(),
        };
        Err(Failure::Usage(format!(
            "--timeout {} ms{from} is shorter than one round trip at {baud} baud \
             ({COMMAND_FRAME_LEN} bytes out and {RESPONSE_FRAME_LEN} back take {:.1} ms); \
             give at least {} ms, or leave --timeout out (50 ms)",
            timeout.as_millis(),
            least.as_secs_f64() * 1000.0,
            least.as_millis() + u128::from(!least.subsec_nanos().is_multiple_of(1_000_000)),
        )))
    }

    /// The client settings the flags ask for.
    #[must_use]
    pub fn config(&self) -> Config {
        let config = Config::default();
        match self.timeout {
            Some(t) => config.timeout(t),
            None => config,
        }
    }

    /// Opens the link and returns a client over it.
    ///
    /// # Errors
    /// As [`LinkArgs::choice`]; then the SDK's error for a link that cannot
    /// be opened (port missing, permission, connection refused).
    pub fn open(&self) -> Result<Rover, Failure> {
        self.open_watched().map(|(rover, _)| rover)
    }

    /// Opens the link as [`LinkArgs::open`] does, and also returns the
    /// in-process twin when the link is `--sim`, so its state (LEDs, BLE
    /// role, settings) can be shown beside what the client sees.
    ///
    /// # Errors
    /// As [`LinkArgs::open`].
    pub fn open_watched(&self) -> Result<(Rover, Option<SimHandle>), Failure> {
        let config = self.config();
        let mut twin = None;
        let rover = match self.choice()? {
            LinkChoice::Serial { path, baud } => {
                Rover::new(SerialTransport::builder(path).baud_rate(baud).open()?)
            }
            LinkChoice::Tcp(addr) => match addr.strip_prefix("tls://") {
                Some(tls) => Rover::new(self.open_tls(tls, &config)?),
                None => Rover::new(
                    TcpTransport::builder(addr)
                        .connect_timeout(config.timeout.max(Duration::from_secs(2)))
                        .connect()?,
                ),
            },
            LinkChoice::Sim => {
                let handle = crate::sim::open(TwinConfig::default(), 1.0)
                    .map_err(|e| Failure::Usage(format!("cannot start the twin: {e}")))?;
                let rover = Rover::new(handle.transport());
                twin = Some(handle);
                rover
            }
            #[cfg(feature = "ble")]
            LinkChoice::Ble(target) => Rover::over_ble(open_ble(&target)?),
            LinkChoice::Server(url) => {
                let rover = crate::cmd::serve::open_server(&url, self.token.as_deref())?;
                // The hub retries on its side: wait for its answer.
                let wait = self.timeout.unwrap_or(crate::cmd::serve::SERVER_TIMEOUT);
                return Ok((rover.with_config(config.timeout(wait)), None));
            }
        };
        Ok((rover.with_config(config), twin))
    }

    /// A `--tcp tls://ADDR` link.
    #[cfg(feature = "tls")]
    fn open_tls(
        &self,
        addr: &str,
        config: &Config,
    ) -> Result<roverhat::transport::TlsTransport, Failure> {
        let mut builder = roverhat::transport::TlsTransport::builder(addr)
            .connect_timeout(config.timeout.max(Duration::from_secs(3)));
        if let Some(ca) = &self.tls_ca {
            builder = builder.ca_file(ca);
        }
        Ok(builder.connect()?)
    }

    /// Without the `tls` feature a `tls://` address is refused.
    #[cfg(not(feature = "tls"))]
    #[allow(clippy::unused_self)]
    fn open_tls(&self, _addr: &str, _config: &Config) -> Result<TcpTransport, Failure> {
        Err(Failure::Usage(String::from(
            "`--tcp tls://..` needs rover built with the cargo feature `tls`",
        )))
    }

    /// The baud rate the wire runs at, when the link is a UART at a known
    /// rate: `--port` (at `--baud`), or `--tcp` with an explicit `--baud`
    /// (a serial-to-TCP bridge).
    #[must_use]
    pub fn wire_baud(&self) -> Option<u32> {
        if self.port.is_some() {
            Some(self.baud.unwrap_or(DEFAULT_BAUD))
        } else if self.tcp.is_some() {
            self.baud
        } else {
            None
        }
    }
}

#[cfg(feature = "ble")]
fn open_ble(target: &str) -> Result<roverhat::ble::btleplug::BtleplugLink, Failure> {
    use roverhat::ble::btleplug::BtleplugLink;
    let builder = BtleplugLink::builder();
    let builder = if target.is_empty() {
        builder
    } else if is_ble_address(target) {
        builder.address(target)
    } else {
        builder.name(target)
    };
    builder
        .connect()
        .map_err(|e| Failure::Sdk(roverhat::Error::from(e)))
}

/// Whether `text` is written as a BLE address (`AA:BB:CC:DD:EE:FF`).
#[cfg(any(feature = "ble", test))]
fn is_ble_address(text: &str) -> bool {
    let parts: Vec<&str> = text.split(':').collect();
    parts.len() == 6
        && parts
            .iter()
            .all(|p| p.len() == 2 && p.chars().all(|c| c.is_ascii_hexdigit()))
}

/// How long one command and its answer take on a UART at `baud`: a
/// command frame out and a response frame back, 10 bits a byte (8N1).
///
/// ```
/// let rt = roverhat_cli::link::round_trip(115_200);
/// assert_eq!(rt.as_micros(), 5729); // 66 bytes * 10 bits / 115200 baud
/// ```
#[must_use]
pub fn round_trip(baud: u32) -> Duration {
    let bits = (COMMAND_FRAME_LEN + RESPONSE_FRAME_LEN) as u64 * 10;
    Duration::from_nanos(bits * 1_000_000_000 / u64::from(baud.max(1)))
}

/// `--tcp` as a socket address: a bare port is on 127.0.0.1, as
/// `rover sim --tcp PORT` listens.
#[must_use]
pub fn tcp_address(addr: &str) -> String {
    match addr.trim().parse::<u16>() {
        Ok(port) => format!("127.0.0.1:{port}"),
        Err(_) => addr.to_owned(),
    }
}

/// The message for a device command given no link: the ports found and
/// the flags that choose one.
#[must_use]
pub fn no_link_message(found: &[ports::PortInfo]) -> String {
    let mut m = String::from("no link to a board given; rover never picks one on its own.\n");
    if found.is_empty() {
        m.push_str("No serial ports were found.\n");
    } else {
        m.push_str("Serial ports found:\n");
        for p in found {
            m.push_str(&format!("  {}\n", p.summary()));
        }
    }
    m.push_str(
        "Choose one link:\n\
         \x20 --port PATH     a serial port: /dev/serial0 is the Raspberry Pi's UART (enable it\n\
         \x20                 in raspi-config), /dev/ttyUSB0 a USB adapter; --baud sets the rate\n\
         \x20 --tcp ADDR      the simulator or a serial-to-TCP bridge, e.g. --tcp 127.0.0.1:7878\n\
         \x20                 (start the simulator with `rover sim --tcp 127.0.0.1:7878`)\n",
    );
    if cfg!(feature = "ble") {
        m.push_str(
            "  --ble[=NAME]    Bluetooth LE to a board booted in the Peripheral role (hold SW1\n\
             \x20                 at power-on); `rover ble scan` lists boards\n",
        );
    } else {
        m.push_str("  (Bluetooth LE needs rover built with the cargo feature `ble`)\n");
    }
    m.push_str("  --sim           the digital twin, in-process (`rover demo` shows it driving)\n");
    m.push_str(
        "  --server URL    the board of a `rover serve` hub (token: --token or ROVER_TOKEN)\n",
    );
    m.push_str(
        "A default link comes from ROVER_PORT or ROVER_TCP, or port/tcp in the configuration \
         file (`rover link` shows where it looks).\n",
    );
    m.push_str("`rover ports` lists serial ports with their USB details.");
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_link_only() {
        let none = LinkArgs::default();
        let msg = none.choice().unwrap_err().to_string();
        assert!(
            msg.contains("--port PATH") && msg.contains("--tcp ADDR"),
            "{msg}"
        );
        let both = LinkArgs {
            port: Some("/dev/x".into()),
            tcp: Some("a:1".into()),
            ..LinkArgs::default()
        };
        assert!(matches!(both.choice(), Err(Failure::Usage(_))));
        let serial = LinkArgs {
            port: Some("/dev/x".into()),
            baud: Some(9600),
            ..LinkArgs::default()
        };
        assert_eq!(
            serial.choice().unwrap(),
            LinkChoice::Serial {
                path: "/dev/x".into(),
                baud: 9600
            }
        );
        assert_eq!(serial.wire_baud(), Some(9600));
        let zero = LinkArgs {
            baud: Some(0),
            ..serial
        };
        assert!(zero.choice().is_err());
    }

    #[test]
    fn message_lists_ports() {
        let ports = [ports::PortInfo::plain("/dev/ttyUSB7")];
        let m = no_link_message(&ports);
        assert!(m.contains("Serial ports found:\n  /dev/ttyUSB7"), "{m}");
        assert!(no_link_message(&[]).contains("No serial ports were found"));
    }

    #[test]
    fn timeouts_and_addresses() {
        assert_eq!(parse_timeout("50ms"), Ok(Duration::from_millis(50)));
        assert_eq!(parse_timeout("0.2s"), Ok(Duration::from_millis(200)));
        assert!(parse_timeout("50").unwrap_err().contains("no unit"));
        assert!(is_ble_address("AA:bb:0C:DD:EE:FF"));
        assert!(!is_ble_address("RoverHat"));
        assert!(!is_ble_address("AA:BB:CC:DD:EE"));
    }
}
