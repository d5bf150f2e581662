//! The default link, for command lines without a link flag: the
//! environment variables `ROVER_PORT` and `ROVER_TCP`, then a small TOML
//! file in the user's configuration directory.
//!
//! ```toml
//! # $XDG_CONFIG_HOME/roverhat/config.toml (~/.config/roverhat/config.toml)
//! port = "/dev/serial0"   # or: tcp = "127.0.0.1:7878" (one of the two)
//! baud = 115200           # the rate of a serial port
//! timeout = "80ms"        # as --timeout
//! ```
//!
//! A link flag (`--port`, `--tcp`, `--sim`, `--ble`, `--server`) wins over
//! both; `ROVER_PORT` / `ROVER_TCP` win over the file; `--baud` and
//! `--timeout` win over the file's `baud` and `timeout`. `ROVER_CONFIG`
//! names another file. `rover link` prints the link a command would use and
//! where each value came from ([`LinkOrigin`]).
//!
//! ```
//! use roverhat_cli::config::{Defaults, FileConfig};
//!
//! let file: FileConfig = toml::from_str("tcp = \"7999\"\ntimeout = \"80ms\"").unwrap();
//! assert_eq!(file.tcp.as_deref(), Some("7999"));
//! let d = Defaults::from_parts(|name| (name == "ROVER_PORT").then(|| "/dev/ttyUSB1".to_owned()), None);
//! assert_eq!(d.env_port.as_deref(), Some("/dev/ttyUSB1"));
//! ```

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use crate::Failure;

/// The environment variable naming a default serial port.
pub const ENV_PORT: &str = "ROVER_PORT";
/// The environment variable naming a default TCP address.
pub const ENV_TCP: &str = "ROVER_TCP";
/// The environment variable naming the configuration file.
pub const ENV_CONFIG: &str = "ROVER_CONFIG";

/// What the configuration file may say.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileConfig {
    /// A serial port, as `--port`.
    pub port: Option<String>,
    /// A TCP address, as `--tcp`.
    pub tcp: Option<String>,
    /// The baud rate of a serial port, as `--baud`.
    pub baud: Option<u32>,
    /// The timeout of each attempt, as `--timeout` (`"50ms"`).
    pub timeout: Option<String>,
}

/// Where one value of the link came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// A flag on the command line.
    Flag,
    /// An environment variable.
    Env(&'static str),
    /// The configuration file.
    File(PathBuf),
    /// The built-in default.
    Builtin,
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::Flag => f.write_str("the command line"),
            Origin::Env(name) => write!(f, "the environment ({name})"),
            Origin::File(path) => write!(f, "{}", path.display()),
            Origin::Builtin => f.write_str("the built-in default"),
        }
    }
}

/// Where the link, the baud rate and the timeout of a command came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkOrigin {
    /// The link's choice (`--port`, `--tcp`, ...).
    pub link: Origin,
    /// `--baud`.
    pub baud: Origin,
    /// `--timeout`.
    pub timeout: Origin,
}

impl Default for LinkOrigin {
    fn default() -> Self {
        LinkOrigin {
            link: Origin::Flag,
            baud: Origin::Builtin,
            timeout: Origin::Builtin,
        }
    }
}

/// The defaults found in the environment and the configuration file.
#[derive(Debug, Clone, Default)]
pub struct Defaults {
    /// `ROVER_PORT`, when set and not empty.
    pub env_port: Option<String>,
    /// `ROVER_TCP`, when set and not empty.
    pub env_tcp: Option<String>,
    /// The configuration file's path and contents, when it exists.
    pub file: Option<(PathBuf, FileConfig)>,
    /// The path looked at (shown by `rover link` even when absent).
    pub path: Option<PathBuf>,
}

/// The configuration file's path: `ROVER_CONFIG`, else `roverhat/config.toml`
/// in the user's configuration directory (`$XDG_CONFIG_HOME`, `~/.config`).
#[must_use]
pub fn config_path() -> Option<PathBuf> {
    match std::env::var_os(ENV_CONFIG) {
        Some(p) if !p.is_empty() => Some(PathBuf::from(p)),
        _ => dirs::config_dir().map(|d| d.join("roverhat").join("config.toml")),
    }
}

/// The longest configuration file read; anything longer is not one.
const MAX_FILE: u64 = 64 * 1024;

/// Reads and parses the configuration file at `path`; `Ok(None)` when it
/// does not exist.
///
/// # Errors
/// [`Failure::Usage`] naming the file when it cannot be read or parsed.
pub fn read_file(path: &Path) -> Result<Option<FileConfig>, Failure> {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(Failure::Usage(format!(
                "cannot read the configuration file {}: {e}",
                path.display()
            )))
        }
    };
    if !meta.is_file() || meta.len() > MAX_FILE {
        return Err(Failure::Usage(format!(
            "{} is not a configuration file (a small TOML file with port, tcp, baud, timeout)",
            path.display()
        )));
    }
    let text = std::fs::read_to_string(path).map_err(|e| {
        Failure::Usage(format!(
            "cannot read the configuration file {}: {e}",
            path.display()
        ))
    })?;
    let parsed: FileConfig = toml::from_str(&text).map_err(|e| {
        Failure::Usage(format!(
            "the configuration file {} is not valid: {} (it takes port, tcp, baud and timeout)",
            path.display(),
            e.message()
        ))
    })?;
    if parsed.port.is_some() && parsed.tcp.is_some() {
        return Err(Failure::Usage(format!(
            "the configuration file {} names both port and tcp; keep one",
            path.display()
        )));
    }
    Ok(Some(parsed))
}

impl Defaults {
    /// The defaults of this process: its environment and its configuration
    /// file.
    ///
    /// # Errors
    /// As [`read_file`].
    pub fn load() -> Result<Defaults, Failure> {
        let path = config_path();
        let file = match &path {
            Some(p) => read_file(p)?.map(|f| (p.clone(), f)),
            None => None,
        };
        let mut d = Defaults::from_parts(|name| std::env::var(name).ok(), file);
        d.path = path;
        Ok(d)
    }

    /// Defaults from an environment lookup and a parsed file.
    pub fn from_parts(
        env: impl Fn(&str) -> Option<String>,
        file: Option<(PathBuf, FileConfig)>,
    ) -> Defaults {
        let var = |name: &str| env(name).filter(|v| !v.trim().is_empty());
        Defaults {
            env_port: var(ENV_PORT),
            env_tcp: var(ENV_TCP),
            path: file.as_ref().map(|(p, _)| p.clone()),
            file,
        }
    }

    /// The file's `timeout`, parsed.
    ///
    /// # Errors
    /// [`Failure::Usage`] naming the file when the value is not a duration.
    pub fn file_timeout(&self) -> Result<Option<(Duration, PathBuf)>, Failure> {
        let Some((path, f)) = &self.file else {
            return Ok(None);
        };
        let Some(t) = &f.timeout else {
            return Ok(None);
        };
        crate::link::parse_timeout(t)
            .map(|d| Some((d, path.clone())))
            .map_err(|e| Failure::Usage(format!("timeout in {}: {e}", path.display())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_file_takes_four_keys() {
        let f: FileConfig =
            toml::from_str("port = \"/dev/serial0\"\nbaud = 9600\ntimeout = \"80ms\"").unwrap();
        assert_eq!(f.port.as_deref(), Some("/dev/serial0"));
        assert_eq!(f.baud, Some(9600));
        assert!(toml::from_str::<FileConfig>("prot = \"x\"").is_err());
    }

    #[test]
    fn a_bad_file_is_named() {
        let dir = std::env::temp_dir().join(format!("roverhat-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("config.toml");
        std::fs::write(&p, "port = 5").unwrap();
        let e = read_file(&p).unwrap_err().to_string();
        assert!(e.contains("config.toml") && e.contains("not valid"), "{e}");
        std::fs::write(&p, "port = \"a\"\ntcp = \"b\"").unwrap();
        assert!(read_file(&p).unwrap_err().to_string().contains("both"));
        assert_eq!(read_file(&dir.join("absent.toml")).unwrap(), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn empty_variables_are_unset() {
        let d = Defaults::from_parts(|_| Some(String::from(" ")), None);
        assert!(d.env_port.is_none() && d.env_tcp.is_none());
    }
}
