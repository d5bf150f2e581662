//! The broker flags shared by `rover bridge`, `rover fleet` and
//! `rover sim --fleet`: `--mqtt URL`, `--username`, `--password-file`,
//! `--ca-file`, and the client options they make.
//!
//! `mqtt://HOST[:PORT]` is plain TCP (port 1883 by default);
//! `mqtts://HOST[:PORT]` is TLS through rustls (port 8883), checked
//! against `--ca-file` or, without it, the system's roots. TLS needs
//! `rover` built with the cargo feature `tls`.
//!
//! ```
//! use roverhat_cli::cmd::mqtt::BrokerUrl;
//!
//! let url = BrokerUrl::parse("mqtt://127.0.0.1:1884").unwrap();
//! assert_eq!((url.host.as_str(), url.port, url.tls), ("127.0.0.1", 1884, false));
//! assert_eq!(BrokerUrl::parse("mqtts://broker.lan").unwrap().port, 8883);
//! assert!(BrokerUrl::parse("http://x").is_err());
//! ```

use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use clap::Args;
use rumqttc::v5::mqttbytes::v5::ConnectReturnCode;
use rumqttc::v5::{ConnectionError, MqttOptions};

use crate::Failure;

/// The first level of every topic.
pub const ROOT: &str = "roverhat";

/// The keepalive of every client: the broker declares a silent client
/// gone after 1.5 keepalives, 7.5 s, and publishes its last will.
pub const KEEPALIVE: Duration = Duration::from_secs(5);

/// The broker flags.
#[derive(Debug, Clone, Default, Args)]
pub struct BrokerArgs {
    /// The broker: mqtt://HOST[:PORT] (1883) or mqtts://HOST[:PORT] (TLS, 8883)
    #[arg(long, value_name = "URL", help_heading = "Broker")]
    pub mqtt: String,

    /// User name to log in to the broker with
    #[arg(long, value_name = "NAME", help_heading = "Broker")]
    pub username: Option<String>,

    /// File holding the password (its first line); needs --username
    #[arg(
        long,
        value_name = "PATH",
        requires = "username",
        help_heading = "Broker"
    )]
    pub password_file: Option<PathBuf>,

    /// PEM file of the certificate authority that signed the broker's
    /// certificate (mqtts:// only) [default: the system's roots]
    #[arg(long, value_name = "PATH", help_heading = "Broker")]
    pub ca_file: Option<PathBuf>,
}

/// A broker address as `--mqtt` writes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerUrl {
    /// Host name or IP address.
    pub host: String,
    /// TCP port.
    pub port: u16,
    /// `mqtts://`: TLS.
    pub tls: bool,
}

impl BrokerUrl {
    /// Parses `mqtt://HOST[:PORT]` or `mqtts://HOST[:PORT]` (`[::1]:PORT`
    /// for IPv6).
    ///
    /// # Errors
    /// A message saying what was expected.
    pub fn parse(text: &str) -> Result<BrokerUrl, String> {
        let t = text.trim();
        let (rest, tls) = if let Some(r) = t.strip_prefix("mqtts://") {
            (r, true)
        } else if let Some(r) = t.strip_prefix("mqtt://") {
            (r, false)
        } else {
            return Err(format!(
                "`{text}` is not a broker URL: use mqtt://HOST[:PORT] or mqtts://HOST[:PORT], \
                 e.g. mqtt://127.0.0.1:1883"
            ));
        };
        let rest = rest.trim_end_matches('/');
        let default_port = if tls { 8883 } else { 1883 };
        let (host, port) = if let Some(v6) = rest.strip_prefix('[') {
            let (host, after) = v6
                .split_once(']')
                .ok_or_else(|| format!("`{text}`: an IPv6 address needs its closing `]`"))?;
            match after.strip_prefix(':') {
                Some(p) => (host, Some(p)),
                None if after.is_empty() => (host, None),
                None => return Err(format!("`{text}`: expected `:PORT` after `]`")),
            }
        } else {
            match rest.rsplit_once(':') {
                Some((h, p)) => (h, Some(p)),
                None => (rest, None),
            }
        };
        if host.is_empty() || host.contains(['/', '@', ' ']) {
            return Err(format!(
                "`{text}` names no host: use mqtt://HOST[:PORT] (credentials go in --username and --password-file)"
            ));
        }
        let port = match port {
            None => default_port,
            Some(p) => match p.parse::<u16>() {
                Ok(n) if n > 0 => n,
                _ => return Err(format!("`{p}` in `{text}` is not a TCP port (1 to 65535)")),
            },
        };
        Ok(BrokerUrl {
            host: host.to_owned(),
            port,
            tls,
        })
    }
}

impl std::fmt::Display for BrokerUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let scheme = if self.tls { "mqtts" } else { "mqtt" };
        if self.host.contains(':') {
            write!(f, "{scheme}://[{}]:{}", self.host, self.port)
        } else {
            write!(f, "{scheme}://{}:{}", self.host, self.port)
        }
    }
}

/// The password: the first line of `path`, without its line ending.
///
/// # Errors
/// [`Failure::Usage`] when the file cannot be read.
pub fn read_password(path: &std::path::Path) -> Result<String, Failure> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Failure::Usage(format!(
            "cannot read the password file {}: {e}",
            path.display()
        ))
    })?;
    Ok(text.lines().next().unwrap_or("").to_owned())
}

impl BrokerArgs {
    /// The broker URL.
    ///
    /// # Errors
    /// [`Failure::Usage`] for a malformed URL.
    pub fn url(&self) -> Result<BrokerUrl, Failure> {
        BrokerUrl::parse(&self.mqtt).map_err(Failure::Usage)
    }

    /// Client options for `client_id`: the address, the keepalive, a clean
    /// session, the credentials and TLS.
    ///
    /// # Errors
    /// [`Failure::Usage`] for a malformed URL, an unreadable password or CA
    /// file, `--ca-file` without `mqtts://`, or TLS in a build without it.
    pub fn options(&self, client_id: &str) -> Result<MqttOptions, Failure> {
        let url = self.url()?;
        let mut o = MqttOptions::new(client_id, url.host.clone(), url.port);
        o.set_keep_alive(KEEPALIVE);
        o.set_clean_start(true);
        o.set_max_packet_size(Some(64 * 1024));
        if let Some(user) = &self.username {
            let password = match &self.password_file {
                Some(p) => read_password(p)?,
                None => String::new(),
            };
            o.set_credentials(user.clone(), password);
        }
        if self.ca_file.is_some() && !url.tls {
            return Err(Failure::Usage(String::from(
                "--ca-file is for TLS: write the broker as mqtts://HOST[:PORT]",
            )));
        }
        if url.tls {
            tls(&mut o, self.ca_file.as_deref())?;
        }
        Ok(o)
    }
}

#[cfg(feature = "tls")]
fn tls(o: &mut MqttOptions, ca_file: Option<&std::path::Path>) -> Result<(), Failure> {
    use rumqttc::{TlsConfiguration, Transport};
    // rustls needs one process-wide crypto provider; a second install is
    // refused harmlessly. ring rather than aws-lc keeps the build free of
    // cmake; it offers no post-quantum key exchange, hence the deprecation.
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
    let config = match ca_file {
        Some(path) => {
            let ca = std::fs::read(path).map_err(|e| {
                Failure::Usage(format!("cannot read the CA file {}: {e}", path.display()))
            })?;
            TlsConfiguration::Simple {
                ca,
                alpn: None,
                client_auth: None,
            }
        }
        None => TlsConfiguration::default(),
    };
    o.set_transport(Transport::tls_with_config(config));
    Ok(())
}

#[cfg(not(feature = "tls"))]
fn tls(_: &mut MqttOptions, _: Option<&std::path::Path>) -> Result<(), Failure> {
    Err(Failure::Usage(String::from(
        "mqtts:// needs rover built with TLS: cargo install roverhat-cli --features tls",
    )))
}

/// What a connection error means, in words, with what to try; `None` for
/// errors worth retrying (the broker away, a network timeout).
#[must_use]
pub fn fatal_error(e: &ConnectionError) -> Option<String> {
    match e {
        ConnectionError::ConnectionRefused(code) => Some(match code {
            ConnectReturnCode::BadUserNamePassword => String::from(
                "the broker refused the login: bad user name or password \
                 (check --username and the first line of --password-file)",
            ),
            ConnectReturnCode::NotAuthorized => String::from(
                "the broker refused the login: not authorized \
                 (the broker wants --username and --password-file, or this user may not connect)",
            ),
            ConnectReturnCode::BadClientId | ConnectReturnCode::ClientIdentifierNotValid => {
                String::from("the broker refused the client id (try another --id)")
            }
            other => format!("the broker refused the connection: {other:?}"),
        }),
        #[cfg(feature = "tls")]
        ConnectionError::Tls(t) => Some(format!(
            "TLS to the broker failed: {t} (check --ca-file and that the broker's certificate \
             names the host in --mqtt)"
        )),
        _ => None,
    }
}

/// Milliseconds since the Unix epoch, as the `t` of every message.
#[must_use]
pub fn now_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1000.0)
}

/// The wait before reconnect attempt `n` (from 0): 250 ms doubling to 5 s.
#[must_use]
pub fn backoff(attempt: u32) -> Duration {
    let ms = 250u64.saturating_mul(1u64 << attempt.min(5));
    Duration::from_millis(ms.min(5000))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls() {
        let u = BrokerUrl::parse("mqtt://localhost").unwrap();
        assert_eq!((u.host.as_str(), u.port, u.tls), ("localhost", 1883, false));
        let u = BrokerUrl::parse("mqtts://[::1]:9000/").unwrap();
        assert_eq!((u.host.as_str(), u.port, u.tls), ("::1", 9000, true));
        assert_eq!(u.to_string(), "mqtts://[::1]:9000");
        for bad in [
            "127.0.0.1:1883",
            "mqtt://",
            "mqtt://:1883",
            "mqtt://h:0",
            "mqtt://h:99999",
            "mqtt://user:pw@h",
            "tcp://h",
        ] {
            assert!(BrokerUrl::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn backoff_grows_to_a_cap() {
        assert_eq!(backoff(0), Duration::from_millis(250));
        assert_eq!(backoff(1), Duration::from_millis(500));
        assert_eq!(backoff(4), Duration::from_secs(4));
        assert_eq!(backoff(30), Duration::from_secs(5));
    }

    #[test]
    fn login_errors_say_what_to_check() {
        let e = ConnectionError::ConnectionRefused(ConnectReturnCode::BadUserNamePassword);
        assert!(fatal_error(&e).unwrap().contains("--password-file"));
        assert!(fatal_error(&ConnectionError::RequestsDone).is_none());
    }

    #[test]
    fn options_check_the_flags() {
        let args = BrokerArgs {
            mqtt: "mqtt://127.0.0.1:1".into(),
            ca_file: Some("/nonexistent".into()),
            ..BrokerArgs::default()
        };
        let e = args.options("x").unwrap_err().to_string();
        assert!(e.contains("mqtts://"), "{e}");
        let args = BrokerArgs {
            mqtt: "mqtt://127.0.0.1:1".into(),
            username: Some("u".into()),
            password_file: Some("/nonexistent/pw".into()),
            ..BrokerArgs::default()
        };
        let e = args.options("x").unwrap_err().to_string();
        assert!(e.contains("password file"), "{e}");
    }
}
