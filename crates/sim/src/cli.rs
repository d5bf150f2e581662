//! Command-line options of the twin (`rover sim`).
//!
//! [`SimArgs`] is a `clap` argument group, meant to be flattened into the
//! `rover` command's `sim` subcommand. Every value is checked as it is
//! parsed, with a message that says what was expected; options that depend
//! on one another (the start pose must fit in the arena) are checked by
//! [`SimArgs::plant_config`].
//!
//! ```
//! use clap::Parser;
//! use roverhat_sim::cli::SimArgs;
//!
//! #[derive(Parser)]
//! struct Cli {
//!     #[command(flatten)]
//!     sim: SimArgs,
//! }
//!
//! let cli = Cli::try_parse_from(["sim", "--arena", "4x3", "--start", "1,1,90", "--speed", "max"]).unwrap();
//! let cfg = cli.sim.plant_config().unwrap();
//! assert_eq!(cfg.arena.width_m, 4.0);
//! assert!(Cli::try_parse_from(["sim", "--arena", "4"]).is_err());
//! ```

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;

use crate::clock::Speed;
use crate::link::fault::FaultSpec;
use crate::nvm::{self, FileNvm, MemNvm, Nvm, NvmError};
use crate::physics::{Arena, PlantConfig, PlantError, Pose};

/// The `--nvm` value that keeps the NVM in memory only.
pub const NVM_IN_MEMORY: &str = ":memory:";

/// Baud rates accepted by `--baud`.
pub const BAUD_RANGE: (u32, u32) = (110, 4_000_000);

/// Options of the digital twin.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// Also make PATH a symlink to the pseudo-terminal (removed on exit)
    #[arg(long, value_name = "PATH")]
    pub pty_link: Option<PathBuf>,

    /// Serve the UART on TCP: PORT (on 127.0.0.1) or IP:PORT (any address
    /// only when given explicitly, e.g. 0.0.0.0:7000)
    #[arg(long, value_name = "ADDR", value_parser = parse_tcp_addr)]
    pub tcp: Option<SocketAddr>,

    /// Pace the UART at N baud, 8N1 (10 bits per byte), in virtual time;
    /// without it bytes pass at once
    #[arg(long, value_name = "N", value_parser = parse_baud)]
    pub baud: Option<u32>,

    /// Inject faults into the UART stream, e.g.
    /// bit-error-rate=1e-4,drop-rate=1e-3,garbage-rate=1e-3[,direction=both|to-device|to-host]
    #[arg(long, value_name = "SPEC")]
    pub fault: Option<FaultSpec>,

    /// Write a JSON Lines event trace to PATH (`-` for standard output),
    /// with the rover's pose at 10 Hz while it moves
    #[arg(long, value_name = "PATH")]
    pub trace: Option<PathBuf>,

    /// Settings (NVM) file [default: $XDG_DATA_HOME/roverhat/sim-nvm.bin,
    /// shared by every twin started without --nvm]; `:memory:` keeps it in
    /// memory only. An existing file must be a settings image; its
    /// directory must exist
    #[arg(long, value_name = "PATH")]
    pub nvm: Option<PathBuf>,

    /// Replace a settings file that is not a settings image by an erased
    /// one (without it such a file is refused and left unchanged)
    #[arg(long)]
    pub nvm_overwrite: bool,

    /// Seed of every random stream (sensor noise, faults)
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,

    /// Virtual time speed: `real`, a factor N (e.g. 10 or 0.5), or `max`
    #[arg(long, value_name = "real|max|N", default_value = "real")]
    pub speed: Speed,

    /// Hold SW1 at power-on: boot in the BLE Peripheral role (D19)
    #[arg(long)]
    pub peripheral: bool,

    /// Serve the BLE role on a real BLE host stack through the HCI
    /// controller at HOST:PORT (H4 over TCP; the twin connects to it):
    /// Central (drive from a HID game controller) or, with --peripheral,
    /// Peripheral
    #[arg(long, value_name = "HOST:PORT")]
    pub hci: Option<String>,

    /// Arena size in metres, WIDTHxHEIGHT
    #[arg(long, value_name = "WxH", default_value = "3x2", value_parser = parse_arena)]
    pub arena: Arena,

    /// Start pose: X,Y in metres from the arena's lower-left corner and the
    /// heading in degrees counter-clockwise from +X [default: centre, 0]
    #[arg(long, value_name = "X,Y,HEADING_DEG", value_parser = parse_start, allow_hyphen_values = true)]
    pub start: Option<Pose>,

    /// Battery voltage (a 2S Li-ion pack is 7.4 V nominal, 8.4 V full)
    #[arg(long, value_name = "VOLTS", default_value_t = PlantConfig::NOMINAL_BATTERY_V, value_parser = parse_battery)]
    pub battery: f64,

    /// Connect the twin's virtual game controller (Central role), its sticks moved from this terminal's keys: w/s left Y, i/k right Y, space centres (no real controller is read)
    #[arg(long)]
    pub gamepad: bool,
}

/// Where the NVM lives, per `--nvm`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NvmLocation {
    /// A file.
    File(PathBuf),
    /// Memory only (`--nvm :memory:`).
    Memory,
}

impl SimArgs {
    /// The plant configuration these options describe.
    ///
    /// # Errors
    /// [`PlantError`] if the options do not fit together (a start pose
    /// outside the arena, for example).
    pub fn plant_config(&self) -> Result<PlantConfig, PlantError> {
        let cfg = PlantConfig {
            arena: self.arena,
            start: self.start,
            battery_v: self.battery,
            seed: self.seed,
            ..PlantConfig::default()
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Where the NVM lives: `--nvm`, or the default file.
    ///
    /// # Errors
    /// [`NvmError::NoDataDir`] when there is no default location.
    pub fn nvm_location(&self) -> Result<NvmLocation, NvmError> {
        match &self.nvm {
            Some(p) if p.as_os_str() == NVM_IN_MEMORY => Ok(NvmLocation::Memory),
            Some(p) => Ok(NvmLocation::File(p.clone())),
            None => nvm::default_path().map(NvmLocation::File),
        }
    }

    /// Opens the NVM these options name, `capacity` bytes.
    ///
    /// # Errors
    /// [`SimArgs::nvm_location`]'s or [`FileNvm::open`]'s.
    pub fn open_nvm(&self, capacity: usize) -> Result<Nvm, NvmError> {
        Ok(match self.nvm_location()? {
            NvmLocation::File(p) => {
                if self.nvm.is_none() {
                    // The default file's own directory is the one made.
                    if let Some(dir) = p.parent() {
                        std::fs::create_dir_all(dir).map_err(|source| NvmError::Io {
                            path: p.clone(),
                            source,
                        })?;
                    }
                }
                Nvm::File(if self.nvm_overwrite {
                    FileNvm::open_overwrite(p, capacity)?
                } else {
                    FileNvm::open(p, capacity)?
                })
            }
            NvmLocation::Memory => Nvm::Memory(MemNvm::new(capacity)),
        })
    }

    /// The banner line naming the settings file: `nvm: PATH`, with
    /// `(shared default)` for the default file every twin started without
    /// `--nvm` uses, or `nvm: :memory:`. `None` when there is no default
    /// location.
    #[must_use]
    pub fn nvm_banner(&self) -> Option<String> {
        match self.nvm_location().ok()? {
            NvmLocation::Memory => Some(format!("nvm: {NVM_IN_MEMORY}\n")),
            NvmLocation::File(p) if self.nvm.is_none() => Some(format!(
                "nvm: {} (shared default: every twin without --nvm keeps its settings here)\n",
                p.display()
            )),
            NvmLocation::File(p) => Some(format!("nvm: {}\n", p.display())),
        }
    }
}

/// Parses `--tcp`: `PORT`, `IP:PORT`, `[IPv6]:PORT` or `localhost:PORT`.
///
/// # Errors
/// A message saying what was expected.
pub fn parse_tcp_addr(s: &str) -> Result<SocketAddr, String> {
    let t = s.trim();
    if let Ok(port) = t.parse::<u16>() {
        return Ok(SocketAddr::new(
            IpAddr::from(crate::link::tcp::DEFAULT_IP),
            port,
        ));
    }
    if let Some(port) = t.strip_prefix("localhost:") {
        if let Ok(port) = port.parse::<u16>() {
            return Ok(SocketAddr::new(
                IpAddr::from(crate::link::tcp::DEFAULT_IP),
                port,
            ));
        }
    }
    t.parse::<SocketAddr>().map_err(|_| {
        format!("`{s}` is not a TCP address: use PORT (on 127.0.0.1) or IP:PORT, e.g. 7000 or 0.0.0.0:7000")
    })
}

/// Parses `--baud`.
///
/// # Errors
/// A message naming the accepted range.
pub fn parse_baud(s: &str) -> Result<u32, String> {
    let (lo, hi) = BAUD_RANGE;
    let b: u32 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a baud rate: give a whole number such as 115200"))?;
    if !(lo..=hi).contains(&b) {
        return Err(format!("baud rate {b} is out of range {lo}..={hi}"));
    }
    Ok(b)
}

fn number(s: &str, what: &str) -> Result<f64, String> {
    let x: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{what} `{}` is not a number", s.trim()))?;
    if !x.is_finite() {
        return Err(format!("{what} must be finite, got {x}"));
    }
    Ok(x)
}

/// Parses `--arena WxH` (metres, both positive; `x` or `X` between).
///
/// # Errors
/// A message saying what was expected.
pub fn parse_arena(s: &str) -> Result<Arena, String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT in metres, e.g. 3x2 or 2.5x1.5"))?;
    let width_m = number(w, "arena width")?;
    let height_m = number(h, "arena height")?;
    if width_m <= 0.0 || height_m <= 0.0 {
        return Err(format!(
            "arena must have positive width and height, got {width_m}x{height_m}"
        ));
    }
    if width_m > 1000.0 || height_m > 1000.0 {
        return Err(format!(
            "arena of {width_m}x{height_m} m is larger than the 1000 m limit"
        ));
    }
    Ok(Arena { width_m, height_m })
}

/// Parses `--start X,Y,HEADING_DEG`.
///
/// # Errors
/// A message saying what was expected.
pub fn parse_start(s: &str) -> Result<Pose, String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [x, y, heading] = parts.as_slice() else {
        return Err(format!(
            "`{s}` is not X,Y,HEADING_DEG, e.g. 0.5,1,90 (metres, metres, degrees)"
        ));
    };
    let x = number(x, "start x")?;
    let y = number(y, "start y")?;
    let heading = number(heading, "start heading")?;
    Ok(Pose::new(x, y, heading))
}

/// Parses `--battery VOLTS`.
///
/// # Errors
/// A message naming the accepted range.
pub fn parse_battery(s: &str) -> Result<f64, String> {
    let v = number(s.trim().trim_end_matches(['V', 'v']), "battery voltage")?;
    let (lo, hi) = PlantConfig::BATTERY_RANGE_V;
    if !(lo..=hi).contains(&v) {
        return Err(format!(
            "battery voltage {v} V is out of range {lo}..={hi} V"
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        sim: SimArgs,
    }

    fn parse(args: &[&str]) -> Result<SimArgs, String> {
        let mut v = vec!["sim"];
        v.extend_from_slice(args);
        Cli::try_parse_from(v)
            .map(|c| c.sim)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn defaults() {
        let a = parse(&[]).unwrap();
        assert_eq!(a.seed, 0);
        assert_eq!(a.speed, Speed::REAL_TIME);
        assert_eq!(a.arena, Arena::DEFAULT);
        assert_eq!(a.battery, 7.4);
        assert!(a.tcp.is_none() && a.baud.is_none() && a.fault.is_none());
        assert!(!a.peripheral && !a.gamepad);
        let cfg = a.plant_config().unwrap();
        assert_eq!(cfg.start_pose(), Arena::DEFAULT.centre());
    }

    #[test]
    fn every_option() {
        let a = parse(&[
            "--pty-link",
            "/tmp/rover",
            "--tcp",
            "7000",
            "--baud",
            "115200",
            "--fault",
            "bit-error-rate=1e-4,drop-rate=0.001",
            "--trace",
            "-",
            "--nvm",
            ":memory:",
            "--seed",
            "42",
            "--speed",
            "max",
            "--peripheral",
            "--arena",
            "5X4",
            "--start",
            "1,2,-90",
            "--battery",
            "8.4",
            "--gamepad",
        ])
        .unwrap();
        assert_eq!(a.pty_link, Some(PathBuf::from("/tmp/rover")));
        assert_eq!(a.tcp, Some("127.0.0.1:7000".parse().unwrap()));
        assert_eq!(a.baud, Some(115_200));
        assert_eq!(a.fault.unwrap().drop_rate, 0.001);
        assert_eq!(a.seed, 42);
        assert_eq!(a.speed, Speed::Max);
        assert!(a.peripheral && a.gamepad);
        assert_eq!(a.nvm_location().unwrap(), NvmLocation::Memory);
        assert!(matches!(a.open_nvm(64).unwrap(), Nvm::Memory(_)));
        let cfg = a.plant_config().unwrap();
        assert_eq!(cfg.arena.width_m, 5.0);
        assert_eq!(cfg.battery_v, 8.4);
        assert_eq!(cfg.seed, 42);
        let s = cfg.start_pose();
        assert_eq!((s.x_m, s.y_m), (1.0, 2.0));
        assert!((s.heading_deg() + 90.0).abs() < 1e-9);
    }

    #[test]
    fn bad_values_have_clear_messages() {
        let cases: &[(&[&str], &str)] = &[
            (&["--tcp", "nope"], "is not a TCP address"),
            (&["--tcp", "70000"], "is not a TCP address"),
            (&["--baud", "fast"], "is not a baud rate"),
            (&["--baud", "0"], "out of range"),
            (&["--fault", "loss=1"], "unknown fault key `loss`"),
            (
                &["--fault", "drop-rate=7"],
                "a rate must be a number from 0 to 1",
            ),
            (&["--speed", "warp"], "is not a speed"),
            (&["--speed", "0"], "out of range"),
            (&["--seed", "x"], "invalid value 'x' for '--seed <N>'"),
            (&["--arena", "3"], "is not WIDTHxHEIGHT"),
            (&["--arena", "3xtwo"], "arena height `two` is not a number"),
            (&["--arena", "0x2"], "positive width and height"),
            (&["--arena", "infx2"], "must be finite"),
            (&["--start", "1,2"], "is not X,Y,HEADING_DEG"),
            (
                &["--start", "1,2,north"],
                "start heading `north` is not a number",
            ),
            (&["--battery", "0.5"], "out of range"),
            (&["--battery", "lots"], "is not a number"),
            (&["--bogus"], "unexpected argument"),
        ];
        for (args, msg) in cases {
            let e = parse(args).unwrap_err();
            assert!(e.contains(msg), "{args:?}: {e}");
        }
    }

    #[test]
    fn start_must_fit_the_arena() {
        let a = parse(&["--arena", "2x2", "--start", "1.95,1,0"]).unwrap();
        let e = a.plant_config().unwrap_err().to_string();
        assert!(e.contains("does not fit in the arena"), "{e}");
        let a = parse(&["--arena", "2x2", "--start", "5,5,0"]).unwrap();
        assert!(a.plant_config().is_err());
    }

    #[test]
    fn tcp_forms() {
        assert_eq!(
            parse_tcp_addr("0.0.0.0:7000").unwrap(),
            "0.0.0.0:7000".parse().unwrap()
        );
        assert_eq!(
            parse_tcp_addr("localhost:80").unwrap(),
            "127.0.0.1:80".parse().unwrap()
        );
        assert_eq!(
            parse_tcp_addr("[::1]:9").unwrap(),
            "[::1]:9".parse().unwrap()
        );
        assert_eq!(parse_battery("7.4V").unwrap(), 7.4);
    }

    #[test]
    fn nvm_file_location() {
        let a = parse(&["--nvm", "/tmp/x.bin"]).unwrap();
        assert_eq!(
            a.nvm_location().unwrap(),
            NvmLocation::File(PathBuf::from("/tmp/x.bin"))
        );
    }

    #[test]
    fn help_lists_the_options() {
        let e = parse(&["--help"]).unwrap_err();
        for opt in [
            "--pty-link",
            "--tcp",
            "--baud",
            "--fault",
            "--trace",
            "--nvm",
            "--seed",
            "--speed",
            "--peripheral",
            "--arena",
            "--start",
            "--battery",
            "--gamepad",
        ] {
            assert!(e.contains(opt), "{opt} missing from help");
        }
    }
}
