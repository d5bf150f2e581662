//! The UART byte stream over TCP, one client at a time.
//!
//! [`TcpLink::bind`] listens on `127.0.0.1` unless told otherwise (the twin
//! is a development tool; listening on other interfaces must be asked for).
//! The first client to connect gets the stream. While it is connected,
//! **further clients are refused**: their connection is accepted and closed
//! at once, so they see an immediate end of stream instead of hanging. When
//! the client disconnects, the next one to connect takes its place.
//!
//! Bytes the device sends while no client is connected are discarded, as
//! a UART's output is with nothing on the wire.

use std::io::{self, Read};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsFd;
use std::time::Duration;

use nix::poll::{PollFd, PollFlags};

use super::{ByteLink, Pending};

/// The default listening address's IP: loopback only.
pub const DEFAULT_IP: [u8; 4] = [127, 0, 0, 1];

/// The device's end of a TCP listener.
#[derive(Debug)]
pub struct TcpLink {
    listener: TcpListener,
    client: Option<(TcpStream, SocketAddr)>,
    pending: Pending,
    refused: u64,
    connections: u64,
}

impl TcpLink {
    /// Listens on `addr` (port 0 picks a free port; see
    /// [`TcpLink::local_addr`]).
    ///
    /// # Errors
    /// The system's error if the address cannot be bound.
    pub fn bind(addr: SocketAddr) -> io::Result<TcpLink> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        Ok(TcpLink {
            listener,
            client: None,
            pending: Pending::default(),
            refused: 0,
            connections: 0,
        })
    }

    /// The address actually listened on.
    ///
    /// # Errors
    /// The system's error.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// The connected client's address.
    #[must_use]
    pub fn peer(&self) -> Option<SocketAddr> {
        self.client.as_ref().map(|(_, a)| *a)
    }

    /// Clients refused because another was connected.
    #[must_use]
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Clients that got the stream, in total.
    #[must_use]
    pub fn connections(&self) -> u64 {
        self.connections
    }

    fn disconnect(&mut self) {
        if let Some((s, _)) = self.client.take() {
            let _ = s.shutdown(Shutdown::Both);
        }
        self.pending.clear();
    }

    fn read_client(&mut self, out: &mut Vec<u8>) {
        let mut buf = [0u8; 1024];
        let mut gone = false;
        if let Some((s, _)) = self.client.as_mut() {
            loop {
                match s.read(&mut buf) {
                    Ok(0) => {
                        gone = true;
                        break;
                    }
                    Ok(n) => out.extend_from_slice(buf.get(..n).unwrap_or_default()),
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(_) => {
                        gone = true;
                        break;
                    }
                }
            }
        }
        if gone {
            self.disconnect();
        }
    }

    fn accept_pending(&mut self) -> io::Result<()> {
        loop {
            match self.listener.accept() {
                Ok((stream, addr)) => {
                    if self.client.is_some() {
                        let _ = stream.shutdown(Shutdown::Both);
                        self.refused += 1;
                    } else {
                        stream.set_nonblocking(true)?;
                        stream.set_nodelay(true)?;
                        self.client = Some((stream, addr));
                        self.connections += 1;
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                // A client that gave up before we accepted it.
                Err(e) if e.kind() == io::ErrorKind::ConnectionAborted => {}
                Err(e) => return Err(e),
            }
        }
    }
}

impl ByteLink for TcpLink {
    fn recv(&mut self, _now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        // Read first: a client that has just closed is noticed before a
        // new one is judged, so reconnecting never gets refused.
        self.read_client(out);
        self.accept_pending()?;
        self.read_client(out);
        Ok(())
    }

    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        if self.client.is_some() {
            self.pending.push(data);
        }
        self.poll(now_us)
    }

    fn poll(&mut self, _now_us: u64) -> io::Result<()> {
        let result = match self.client.as_mut() {
            Some((s, _)) => self.pending.flush_to(s),
            None => Ok(()),
        };
        if result.is_err() {
            self.disconnect();
        }
        Ok(())
    }

    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        let mut fds = vec![PollFd::new(self.listener.as_fd(), PollFlags::POLLIN)];
        if let Some((s, _)) = &self.client {
            fds.push(PollFd::new(s.as_fd(), PollFlags::POLLIN));
        }
        super::wait_fds(&mut fds, timeout)
    }

    fn is_connected(&self) -> bool {
        self.client.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::net::{Ipv4Addr, SocketAddrV4};
    use std::time::Instant;

    fn local() -> TcpLink {
        TcpLink::bind(SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0))).unwrap()
    }

    fn connect(link: &TcpLink) -> TcpStream {
        let s = TcpStream::connect(link.local_addr().unwrap()).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        s
    }

    fn device_read(link: &mut TcpLink, want: usize) -> Vec<u8> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        while got.len() < want && Instant::now() < deadline {
            link.recv(0, &mut got).unwrap();
            link.wait_readable(Duration::from_millis(10)).unwrap();
        }
        got
    }

    fn until(link: &mut TcpLink, cond: impl Fn(&TcpLink) -> bool) {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut sink = Vec::new();
        while !cond(link) && Instant::now() < deadline {
            link.recv(0, &mut sink).unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(cond(link));
    }

    #[test]
    fn round_trip_all_bytes() {
        let mut link = local();
        assert!(link.local_addr().unwrap().ip().is_loopback());
        let mut c = connect(&link);
        let all: Vec<u8> = (0..=255).collect();
        c.write_all(&all).unwrap();
        assert_eq!(device_read(&mut link, 256), all);
        assert!(link.is_connected());
        assert!(link.peer().is_some());
        link.send(0, &all).unwrap();
        let mut back = vec![0u8; 256];
        c.read_exact(&mut back).unwrap();
        assert_eq!(back, all);
    }

    #[test]
    fn second_client_is_refused_and_the_next_one_served() {
        let mut link = local();
        let mut first = connect(&link);
        first.write_all(b"a").unwrap();
        assert_eq!(device_read(&mut link, 1), b"a");

        let mut second = connect(&link);
        until(&mut link, |l| l.refused() == 1);
        let mut buf = [0u8; 1];
        // Refused: closed at once (end of stream or reset, never a hang).
        assert!(matches!(second.read(&mut buf), Ok(0) | Err(_)));

        // The first is unaffected.
        link.send(0, b"b").unwrap();
        first.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"b");

        // When it leaves, a new client gets the stream.
        drop(first);
        until(&mut link, |l| !l.is_connected());
        let mut third = connect(&link);
        third.write_all(b"c").unwrap();
        assert_eq!(device_read(&mut link, 1), b"c");
        assert_eq!(link.connections(), 2);
        link.send(0, b"d").unwrap();
        third.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"d");
    }

    #[test]
    fn output_without_a_client_is_discarded() {
        let mut link = local();
        link.send(0, b"lost").unwrap();
        let mut c = connect(&link);
        until(&mut link, TcpLink::is_connected);
        link.send(0, b"kept").unwrap();
        let mut buf = [0u8; 4];
        c.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"kept");
    }
}
