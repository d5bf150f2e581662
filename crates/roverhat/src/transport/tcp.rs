//! TCP transport, for the simulator's `rover sim --tcp ADDR` or a
//! serial-to-TCP bridge.
//!
//! The connection sets `TCP_NODELAY`: commands are 27 bytes and every one
//! waits for its answer, so Nagle's algorithm would only add latency.
//!
//! ```no_run
//! use roverhat::transport::TcpTransport;
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let link = TcpTransport::builder("127.0.0.1:7878")
//!     .connect_timeout(Duration::from_secs(1))
//!     .connect()?;
//! let mut rover = roverhat::Rover::new(link);
//! rover.nop()?;
//! # Ok(())
//! # }
//! ```

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use super::Transport;
use crate::Error;

/// Options for a TCP connection; see [`TcpTransport::builder`].
#[derive(Debug, Clone)]
pub struct TcpBuilder {
    addr: String,
    connect_timeout: Duration,
    nodelay: bool,
}

impl TcpBuilder {
    /// How long to wait for the connection (default 2 s).
    #[must_use]
    pub fn connect_timeout(mut self, timeout: Duration) -> Self {
        self.connect_timeout = timeout;
        self
    }

    /// Whether to set `TCP_NODELAY` (default `true`).
    #[must_use]
    pub fn nodelay(mut self, nodelay: bool) -> Self {
        self.nodelay = nodelay;
        self
    }

    /// Resolves the address and connects, trying each resolved address in
    /// turn.
    ///
    /// # Errors
    /// [`Error::Connect`] when no address could be reached.
    pub fn connect(self) -> Result<TcpTransport, Error> {
        let connect_err = |source| Error::Connect {
            addr: self.addr.clone(),
            source,
        };
        let addrs: Vec<SocketAddr> = self.addr.to_socket_addrs().map_err(connect_err)?.collect();
        let timeout = self.connect_timeout.max(Duration::from_millis(1));
        let mut last = io::Error::new(io::ErrorKind::NotFound, "the address resolved to nothing");
        for addr in addrs {
            match TcpStream::connect_timeout(&addr, timeout) {
                Ok(stream) => {
                    stream.set_nodelay(self.nodelay).map_err(connect_err)?;
                    return Ok(TcpTransport {
                        stream,
                        name: format!("tcp {addr}"),
                    });
                }
                Err(e) => last = e,
            }
        }
        Err(connect_err(last))
    }
}

/// A TCP connection carrying the UART byte stream.
#[derive(Debug)]
pub struct TcpTransport {
    stream: TcpStream,
    name: String,
}

impl TcpTransport {
    /// Options for connecting to `addr` (`host:port`).
    #[must_use]
    pub fn builder(addr: impl Into<String>) -> TcpBuilder {
        TcpBuilder {
            addr: addr.into(),
            connect_timeout: Duration::from_secs(2),
            nodelay: true,
        }
    }

    /// Connects to `addr` with the default options.
    ///
    /// # Errors
    /// [`Error::Connect`].
    pub fn connect(addr: impl Into<String>) -> Result<TcpTransport, Error> {
        TcpTransport::builder(addr).connect()
    }

    /// Wraps a connected stream (sets `TCP_NODELAY`).
    ///
    /// # Errors
    /// Setting the socket option failed.
    pub fn from_stream(stream: TcpStream) -> io::Result<TcpTransport> {
        stream.set_nodelay(true)?;
        let name = match stream.peer_addr() {
            Ok(a) => format!("tcp {a}"),
            Err(_) => String::from("tcp"),
        };
        Ok(TcpTransport { stream, name })
    }
}

fn eof() -> io::Error {
    io::Error::new(
        io::ErrorKind::UnexpectedEof,
        "the peer closed the connection",
    )
}

impl Transport for TcpTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.stream.write_all(bytes)?;
        self.stream.flush()
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        let wait = deadline.saturating_duration_since(Instant::now());
        // A zero read timeout means "block forever" to the OS: poll instead.
        if wait.is_zero() {
            self.stream.set_nonblocking(true)?;
            let r = self.stream.read(buf);
            self.stream.set_nonblocking(false)?;
            return match r {
                Ok(0) => Err(eof()),
                Ok(n) => Ok(n),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(0),
                Err(e) => Err(e),
            };
        }
        self.stream.set_read_timeout(Some(wait))?;
        match self.stream.read(buf) {
            Ok(0) => Err(eof()),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        let mut total = 0;
        let mut scratch = [0u8; 256];
        self.stream.set_nonblocking(true)?;
        let result = loop {
            match self.stream.read(&mut scratch) {
                Ok(0) => break Err(eof()),
                Ok(n) => total += n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break Ok(total),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => break Err(e),
            }
        };
        self.stream.set_nonblocking(false)?;
        result
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    #[test]
    fn round_trip_discard_and_eof() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let mut host = TcpTransport::builder(&addr)
            .connect_timeout(Duration::from_millis(500))
            .connect()
            .unwrap();
        let (mut peer, _) = listener.accept().unwrap();
        assert!(host.describe().starts_with("tcp 127.0.0.1:"));

        peer.write_all(b"stale").unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(host.discard_input().unwrap(), 5);

        host.write_all(b"hi").unwrap();
        let mut got = [0u8; 2];
        peer.read_exact(&mut got).unwrap();
        assert_eq!(&got, b"hi");

        let mut buf = [0u8; 8];
        let t0 = Instant::now();
        assert_eq!(
            host.read(&mut buf, t0 + Duration::from_millis(30)).unwrap(),
            0
        );
        assert!(t0.elapsed() >= Duration::from_millis(25));
        assert_eq!(host.read(&mut buf, Instant::now()).unwrap(), 0);

        drop(peer);
        let err = host
            .read(&mut buf, Instant::now() + Duration::from_millis(200))
            .unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::UnexpectedEof);
    }

    #[test]
    fn refused_connection_names_the_simulator() {
        // Bind then drop to get a port nobody listens on.
        let addr = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let err = TcpTransport::builder(addr.to_string())
            .connect_timeout(Duration::from_millis(200))
            .connect()
            .unwrap_err();
        assert!(matches!(err, Error::Connect { .. }));
        assert!(
            err.hint().unwrap_or("").contains("rover sim --tcp"),
            "{err}"
        );
        assert_eq!(err.kind(), crate::ErrorKind::Transport);
    }
}
