//! TCP transport, for the simulator's `rover sim --tcp ADDR` or a
//! serial-to-TCP bridge (ser2net, socat) in front of the board's UART; see
//! `docs/network.md`.
//!
//! # Small segments, both ways
//!
//! Commands are 27 bytes and every one waits for its answer, so two TCP
//! habits meant for bulk transfers only add latency here:
//!
//! - **Nagle's algorithm** holds a small segment back while an earlier one
//!   is unacknowledged. The connection sets `TCP_NODELAY`, so each command
//!   leaves at once.
//! - **Delayed acknowledgements**: a receiver waits (40 ms on Linux) before
//!   acknowledging, hoping to piggyback the ACK on data of its own. A bridge
//!   forwards an answer a few bytes at a time as the UART delivers them;
//!   if the bridge has Nagle on (socat's and ser2net's default), its second
//!   segment waits for the ACK of the first, which this end delays: 40 ms
//!   lost on every answer. On Linux (and Android) the transport sets
//!   `TCP_QUICKACK` before each wait for input and again after each read,
//!   since the kernel drops back to delayed ACKs on its own. Other systems
//!   have no per-socket switch: macOS and the BSDs delay ACKs as their
//!   `net.inet.tcp.delayed_ack` sysctl says, Windows as its
//!   `TcpAckFrequency` registry value says. There, turn Nagle off on the
//!   bridge instead (`nodelay` for socat, `tcp(nodelay)` for ser2net),
//!   which fixes the stall at its source for every client.
//!
//! # Timeouts
//!
//! A network hop makes the round trip unknown in advance, so the transport
//! asks the client for attempt timeouts that follow the measured round trip
//! ([`Transport::adaptive_timeout`], [`crate::rto`]), generous until the
//! first answer. [`TcpBuilder::adaptive_timeout`] changes or turns that off.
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
use crate::rto::RtoConfig;
use crate::Error;

/// Options for a TCP connection; see [`TcpTransport::builder`].
#[derive(Debug, Clone)]
pub struct TcpBuilder {
    addr: String,
    connect_timeout: Duration,
    nodelay: bool,
    quickack: bool,
    rto: Option<RtoConfig>,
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

    /// Whether to keep delayed acknowledgements off while waiting for
    /// input, through `TCP_QUICKACK` (default `true`; Linux and Android
    /// only, elsewhere this does nothing).
    #[must_use]
    pub fn quickack(mut self, quickack: bool) -> Self {
        self.quickack = quickack;
        self
    }

    /// How the client times attempts over this link: `Some` for timeouts
    /// that follow the measured round trip (default
    /// [`RtoConfig::default`]), `None` for the client's fixed
    /// [`Config::timeout`](crate::Config::timeout).
    #[must_use]
    pub fn adaptive_timeout(mut self, rto: Option<RtoConfig>) -> Self {
        self.rto = rto;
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
                    let link = TcpTransport {
                        stream,
                        name: format!("tcp {addr}"),
                        quickack: self.quickack,
                        rto: self.rto,
                    };
                    link.quick_ack().map_err(connect_err)?;
                    return Ok(link);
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
    quickack: bool,
    rto: Option<RtoConfig>,
}

impl TcpTransport {
    /// Options for connecting to `addr` (`host:port`).
    #[must_use]
    pub fn builder(addr: impl Into<String>) -> TcpBuilder {
        TcpBuilder {
            addr: addr.into(),
            connect_timeout: Duration::from_secs(2),
            nodelay: true,
            quickack: true,
            rto: Some(RtoConfig::default()),
        }
    }

    /// Connects to `addr` with the default options.
    ///
    /// # Errors
    /// [`Error::Connect`].
    pub fn connect(addr: impl Into<String>) -> Result<TcpTransport, Error> {
        TcpTransport::builder(addr).connect()
    }

    /// Wraps a connected stream with the default options (sets
    /// `TCP_NODELAY`, quick ACKs, adaptive timeouts).
    ///
    /// # Errors
    /// Setting a socket option failed.
    pub fn from_stream(stream: TcpStream) -> io::Result<TcpTransport> {
        stream.set_nodelay(true)?;
        let name = match stream.peer_addr() {
            Ok(a) => format!("tcp {a}"),
            Err(_) => String::from("tcp"),
        };
        let link = TcpTransport {
            stream,
            name,
            quickack: true,
            rto: Some(RtoConfig::default()),
        };
        link.quick_ack()?;
        Ok(link)
    }

    /// Turns delayed acknowledgements off, if asked to, until the kernel
    /// next turns them back on.
    fn quick_ack(&self) -> io::Result<()> {
        if self.quickack {
            set_quickack(&self.stream)?;
        }
        Ok(())
    }

    /// Reads once with the read timeout already set, re-arming quick ACKs
    /// before the wait and after the data.
    /// Quick ACKs only save time, so failing to set them is not an error
    /// of the read.
    fn read_once(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let _ = self.quick_ack();
        let r = self.stream.read(buf);
        if matches!(r, Ok(n) if n > 0) {
            let _ = self.quick_ack();
        }
        r
    }
}

/// Turns delayed acknowledgements off until the kernel next turns them
/// back on (`TCP_QUICKACK` is not sticky), where the system has the switch.
#[cfg(any(target_os = "linux", target_os = "android"))]
pub(super) fn set_quickack(stream: &TcpStream) -> io::Result<()> {
    socket2::SockRef::from(stream).set_tcp_quickack(true)
}

/// Other systems have no per-socket switch for delayed ACKs (see the
/// module docs).
#[cfg(not(any(target_os = "linux", target_os = "android")))]
#[allow(clippy::unnecessary_wraps)]
pub(super) fn set_quickack(_stream: &TcpStream) -> io::Result<()> {
    Ok(())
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
            let r = self.read_once(buf);
            self.stream.set_nonblocking(false)?;
            return match r {
                Ok(0) => Err(eof()),
                Ok(n) => Ok(n),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(0),
                Err(e) => Err(e),
            };
        }
        self.stream.set_read_timeout(Some(wait))?;
        match self.read_once(buf) {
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

    fn adaptive_timeout(&self) -> Option<RtoConfig> {
        self.rto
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
    fn options_and_timing_hint() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let host = TcpTransport::connect(&addr).unwrap();
        assert!(host.stream.nodelay().unwrap());
        assert_eq!(host.adaptive_timeout(), Some(RtoConfig::default()));
        let fixed = TcpTransport::builder(&addr)
            .adaptive_timeout(None)
            .quickack(false)
            .connect()
            .unwrap();
        assert_eq!(fixed.adaptive_timeout(), None);
        let (peer, _) = listener.accept().unwrap();
        let accepted = TcpTransport::from_stream(peer).unwrap();
        assert!(accepted.adaptive_timeout().is_some());
    }

    /// Quick ACKs are on after connecting and again after every read that
    /// brought data (the kernel turns them off on its own).
    #[cfg(any(target_os = "linux", target_os = "android"))]
    #[test]
    fn quick_acks_are_rearmed_around_reads() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let mut host = TcpTransport::connect(&addr).unwrap();
        let (mut peer, _) = listener.accept().unwrap();
        let quick = |t: &TcpTransport| socket2::SockRef::from(&t.stream).tcp_quickack().unwrap();
        assert!(quick(&host));
        let mut buf = [0u8; 64];
        for _ in 0..20 {
            host.write_all(&[0u8; 27]).unwrap();
            let mut cmd = [0u8; 27];
            peer.read_exact(&mut cmd).unwrap();
            for chunk in [0u8; 39].chunks(7) {
                peer.write_all(chunk).unwrap();
            }
            let mut got = 0;
            while got < 39 {
                got += host
                    .read(&mut buf, Instant::now() + Duration::from_millis(500))
                    .unwrap();
                assert!(quick(&host));
            }
        }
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
