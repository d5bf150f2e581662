//! TLS over TCP (cargo feature `tls`, through rustls), for a bridge that
//! encrypts: ser2net's TLS accepter (`accepter: ssl(key=..,cert=..),tcp,..`,
//! see `docs/network.md`). `rover --tcp tls://HOST:PORT --tls-ca FILE`.
//!
//! The server's certificate is checked against the CA certificates of a
//! PEM file given with [`TlsBuilder::ca_file`] (for a self-signed ser2net
//! key, its own certificate), for the host name of the address (or
//! [`TlsBuilder::server_name`]). The socket underneath is set up as the
//! plain [`TcpTransport`](super::TcpTransport)'s: `TCP_NODELAY`, quick
//! ACKs on Linux, and attempt timeouts that follow the round trip.
//!
//! ```no_run
//! use roverhat::transport::TlsTransport;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let link = TlsTransport::builder("pi.local:3334")
//!     .ca_file("ser2net.crt")
//!     .connect()?;
//! let mut rover = roverhat::Rover::new(link);
//! rover.nop()?;
//! # Ok(())
//! # }
//! ```

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, ServerName};
use rustls::{ClientConfig, ClientConnection, RootCertStore, StreamOwned};

use super::tcp::set_quickack;
use super::Transport;
use crate::rto::RtoConfig;
use crate::Error;

/// Options for a TLS connection; see [`TlsTransport::builder`].
#[derive(Debug, Clone)]
pub struct TlsBuilder {
    addr: String,
    ca_file: Option<PathBuf>,
    server_name: Option<String>,
    connect_timeout: Duration,
    rto: Option<RtoConfig>,
}

impl TlsBuilder {
    /// The PEM file of the CA certificates that may sign the bridge's
    /// certificate (required).
    #[must_use]
    pub fn ca_file(mut self, path: impl Into<PathBuf>) -> Self {
        self.ca_file = Some(path.into());
        self
    }

    /// The name the certificate must be valid for (default: the host of
    /// the address).
    #[must_use]
    pub fn server_name(mut self, name: impl Into<String>) -> Self {
        self.server_name = Some(name.into());
        self
    }

    /// How long to wait for the connection and the handshake (default 3 s).
    #[must_use]
    pub fn connect_timeout(mut self, timeout: Duration) -> Self {
        self.connect_timeout = timeout;
        self
    }

    /// As [`TcpBuilder::adaptive_timeout`](super::TcpBuilder::adaptive_timeout).
    #[must_use]
    pub fn adaptive_timeout(mut self, rto: Option<RtoConfig>) -> Self {
        self.rto = rto;
        self
    }

    /// Connects and completes the handshake.
    ///
    /// # Errors
    /// [`Error::Usage`] without a CA file or with a host that is no valid
    /// server name; [`Error::Connect`] when the file cannot be read, no
    /// address answers, or the handshake fails (an untrusted certificate,
    /// a bridge that does not speak TLS).
    pub fn connect(self) -> Result<TlsTransport, Error> {
        let connect_err = |source| Error::Connect {
            addr: self.addr.clone(),
            source,
        };
        let Some(ca_file) = &self.ca_file else {
            return Err(Error::Usage(format!(
                "a TLS link to {} needs the CA certificate that signed the bridge's (--tls-ca FILE)",
                self.addr
            )));
        };
        let mut roots = RootCertStore::empty();
        let certs = CertificateDer::pem_file_iter(ca_file).map_err(|e| {
            connect_err(io::Error::other(format!(
                "cannot read {}: {e}",
                ca_file.display()
            )))
        })?;
        for cert in certs {
            let cert = cert.map_err(|e| {
                connect_err(io::Error::other(format!("{}: {e}", ca_file.display())))
            })?;
            roots.add(cert).map_err(|e| {
                connect_err(io::Error::other(format!("{}: {e}", ca_file.display())))
            })?;
        }
        if roots.is_empty() {
            return Err(connect_err(io::Error::other(format!(
                "{} holds no certificate",
                ca_file.display()
            ))));
        }
        let host = self
            .server_name
            .clone()
            .unwrap_or_else(|| host_of(&self.addr));
        let name = ServerName::try_from(host.clone())
            .map_err(|_| Error::Usage(format!("`{host}` is not a TLS server name")))?;
        // ring builds with a C compiler alone; its key exchanges are the
        // ones ser2net's OpenSSL offers. (rustls deprecates it in favour of
        // aws-lc-rs only for post-quantum key exchange.)
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let config = ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .map_err(|e| connect_err(io::Error::other(e)))?
            .with_root_certificates(roots)
            .with_no_client_auth();
        let conn = ClientConnection::new(Arc::new(config), name)
            .map_err(|e| connect_err(io::Error::other(e)))?;

        let addrs: Vec<SocketAddr> = self.addr.to_socket_addrs().map_err(connect_err)?.collect();
        let timeout = self.connect_timeout.max(Duration::from_millis(1));
        let mut last = io::Error::new(io::ErrorKind::NotFound, "the address resolved to nothing");
        let mut sock = None;
        for addr in addrs {
            match TcpStream::connect_timeout(&addr, timeout) {
                Ok(s) => {
                    sock = Some((s, addr));
                    break;
                }
                Err(e) => last = e,
            }
        }
        let Some((sock, peer)) = sock else {
            return Err(connect_err(last));
        };
        sock.set_nodelay(true).map_err(connect_err)?;
        sock.set_read_timeout(Some(timeout)).map_err(connect_err)?;
        sock.set_write_timeout(Some(timeout)).map_err(connect_err)?;
        let mut stream = StreamOwned::new(conn, sock);
        while stream.conn.is_handshaking() {
            stream
                .conn
                .complete_io(&mut stream.sock)
                .map_err(connect_err)?;
        }
        stream.sock.set_write_timeout(None).map_err(connect_err)?;
        let _ = set_quickack(&stream.sock);
        Ok(TlsTransport {
            stream,
            name: format!("tls {peer}"),
            rto: self.rto,
        })
    }
}

/// The host part of `host:port` (`[v6]:port` too).
fn host_of(addr: &str) -> String {
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
    host.trim_start_matches('[')
        .trim_end_matches(']')
        .to_string()
}

/// A TLS connection carrying the UART byte stream.
#[derive(Debug)]
pub struct TlsTransport {
    stream: StreamOwned<ClientConnection, TcpStream>,
    name: String,
    rto: Option<RtoConfig>,
}

impl TlsTransport {
    /// Options for connecting to `addr` (`host:port`).
    #[must_use]
    pub fn builder(addr: impl Into<String>) -> TlsBuilder {
        TlsBuilder {
            addr: addr.into(),
            ca_file: None,
            server_name: None,
            connect_timeout: Duration::from_secs(3),
            rto: Some(RtoConfig::default()),
        }
    }

    fn read_once(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let _ = set_quickack(&self.stream.sock);
        let r = self.stream.read(buf);
        if matches!(r, Ok(n) if n > 0) {
            let _ = set_quickack(&self.stream.sock);
        }
        r
    }
}

fn eof() -> io::Error {
    io::Error::new(
        io::ErrorKind::UnexpectedEof,
        "the peer closed the connection",
    )
}

fn is_quiet(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

impl Transport for TlsTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.stream.write_all(bytes)?;
        self.stream.flush()
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        let wait = deadline.saturating_duration_since(Instant::now());
        let r = if wait.is_zero() {
            self.stream.sock.set_nonblocking(true)?;
            let r = self.read_once(buf);
            self.stream.sock.set_nonblocking(false)?;
            r
        } else {
            self.stream.sock.set_read_timeout(Some(wait))?;
            self.read_once(buf)
        };
        match r {
            Ok(0) => Err(eof()),
            Ok(n) => Ok(n),
            Err(e) if is_quiet(&e) => Ok(0),
            Err(e) => Err(e),
        }
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        let mut total = 0;
        let mut scratch = [0u8; 256];
        self.stream.sock.set_nonblocking(true)?;
        let result = loop {
            match self.stream.read(&mut scratch) {
                Ok(0) => break Err(eof()),
                Ok(n) => total += n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break Ok(total),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => break Err(e),
            }
        };
        self.stream.sock.set_nonblocking(false)?;
        result
    }

    fn describe(&self) -> String {
        self.name.clone()
    }

    fn adaptive_timeout(&self) -> Option<RtoConfig> {
        self.rto
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_of_addresses() {
        assert_eq!(host_of("pi.local:3334"), "pi.local");
        assert_eq!(host_of("127.0.0.1:1"), "127.0.0.1");
        assert_eq!(host_of("[::1]:3334"), "::1");
    }

    #[test]
    fn a_ca_file_is_required_and_read() {
        let err = TlsTransport::builder("127.0.0.1:1").connect().unwrap_err();
        assert!(matches!(err, Error::Usage(_)), "{err}");
        assert!(err.to_string().contains("--tls-ca"), "{err}");
        let err = TlsTransport::builder("127.0.0.1:1")
            .ca_file("/nonexistent/ca.pem")
            .connect()
            .unwrap_err();
        assert!(err.to_string().contains("/nonexistent/ca.pem"), "{err}");
    }
}
