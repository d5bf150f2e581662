//! Serial-port transport: the Raspberry Pi's UART or a USB serial adapter.
//!
//! The board speaks 115200 baud, 8 data bits, no parity, 1 stop bit, no flow
//! control; [`SerialTransport::builder`] sets all of that and lets the baud
//! rate and the read granularity be changed.
//!
//! ```no_run
//! use roverhat::transport::SerialTransport;
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let port = SerialTransport::builder("/dev/serial0")
//!     .baud_rate(115_200)
//!     .poll_interval(Duration::from_millis(20))
//!     .open()?;
//! let mut rover = roverhat::Rover::new(port);
//! rover.kill()?;
//! # Ok(())
//! # }
//! ```
//!
//! Opening a port the user may not use gives [`Error::PermissionDenied`],
//! whose message says how to join the `dialout` group.

use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use serialport::{ClearBuffer, DataBits, FlowControl, Parity, SerialPort, StopBits};

/// The open port. On Unix it is the `termios` port itself, whose
/// descriptor the transport also writes and reads without waiting first
/// (see `write_all` below); elsewhere any port.
#[cfg(unix)]
type Port = serialport::TTYPort;
#[cfg(not(unix))]
type Port = Box<dyn SerialPort>;

use super::Transport;
use crate::Error;

/// The board's baud rate.
pub const DEFAULT_BAUD: u32 = 115_200;

/// Options for a serial port; see [`SerialTransport::builder`].
#[derive(Debug, Clone)]
pub struct SerialBuilder {
    path: String,
    baud: u32,
    poll_interval: Duration,
}

impl SerialBuilder {
    /// The baud rate (default 115200, the board's only rate).
    #[must_use]
    pub fn baud_rate(mut self, baud: u32) -> Self {
        self.baud = baud;
        self
    }

    /// The longest single blocking read (default 50 ms). Reads always end
    /// at their deadline; this only bounds how long one system call
    /// blocks.
    #[must_use]
    pub fn poll_interval(mut self, interval: Duration) -> Self {
        self.poll_interval = interval.max(Duration::from_millis(1));
        self
    }

    /// Opens the port and sets 8N1, no flow control.
    ///
    /// # Errors
    /// [`Error::PermissionDenied`], [`Error::PortNotFound`],
    /// [`Error::PortBusy`] or [`Error::Io`].
    pub fn open(self) -> Result<SerialTransport, Error> {
        match super::busy::probe(&self.path) {
            super::busy::Probe::Missing => {
                return Err(Error::PortNotFound { port: self.path });
            }
            super::busy::Probe::Busy(holder) => {
                return Err(Error::PortBusy {
                    port: self.path,
                    holder,
                });
            }
            super::busy::Probe::Free => {}
        }
        let builder = serialport::new(&self.path, self.baud)
            .data_bits(DataBits::Eight)
            .parity(Parity::None)
            .stop_bits(StopBits::One)
            .flow_control(FlowControl::None)
            .timeout(self.poll_interval);
        #[cfg(unix)]
        let port = {
            let port = builder
                .open_native()
                .map_err(|e| open_error(&self.path, e))?;
            direct::non_blocking(&port).map_err(|source| Error::Io {
                link: self.path.clone(),
                source,
            })?;
            port
        };
        #[cfg(not(unix))]
        let port = builder.open().map_err(|e| open_error(&self.path, e))?;
        Ok(SerialTransport {
            port,
            name: format!("serial {} @{}", self.path, self.baud),
            poll_interval: self.poll_interval,
            byte_time: byte_time(self.baud),
            expected: 0,
        })
    }
}

fn open_error(path: &str, e: serialport::Error) -> Error {
    let port = path.to_owned();
    let busy = e.description.to_ascii_lowercase().contains("busy");
    match e.kind {
        // serialport says "no device" for EBUSY and a failed lock too.
        serialport::ErrorKind::NoDevice if std::path::Path::new(path).exists() => Error::PortBusy {
            holder: super::busy::holder(path),
            port,
        },
        serialport::ErrorKind::NoDevice => Error::PortNotFound { port },
        serialport::ErrorKind::Io(io::ErrorKind::NotFound) => Error::PortNotFound { port },
        serialport::ErrorKind::Io(io::ErrorKind::PermissionDenied) => Error::PermissionDenied {
            port,
            source: io::Error::new(io::ErrorKind::PermissionDenied, e.description),
        },
        _ if busy => Error::PortBusy {
            holder: super::busy::holder(path),
            port,
        },
        serialport::ErrorKind::Io(kind) => Error::Io {
            link: port,
            source: io::Error::new(kind, e.description),
        },
        _ => Error::Io {
            link: port,
            source: io::Error::other(e.description),
        },
    }
}

/// An open serial port.
///
/// # System calls per command
///
/// A read asks the port for whatever has arrived, which at the wire's
/// pace is one byte: waking for each of a 39-byte reply costs 39 waits and
/// 39 reads. After [`Transport::expect_reply`] the port instead waits for
/// the reply's first byte, then sleeps for the wire time of the rest (10
/// bits a byte at the baud rate, less a byte and a half and the timer's
/// slack, so that it wakes before the last byte is due), and reads what
/// has come: bytes that arrive at once (an unpaced link, a UART's FIFO)
/// are read in one go with no sleep, and a reply that comes late is waited
/// for as before, up to the same deadline. Writing does not wait for the
/// bytes to leave (`tcdrain`): the reply cannot come before they have.
pub struct SerialTransport {
    port: Port,
    name: String,
    poll_interval: Duration,
    /// The wire time of one byte (8N1: 10 bits).
    byte_time: Duration,
    /// Bytes of the reply announced by `expect_reply` not yet read.
    expected: usize,
}

/// The wire time of one 8N1 byte at `baud` (zero for a zero rate).
fn byte_time(baud: u32) -> Duration {
    if baud == 0 {
        return Duration::ZERO;
    }
    Duration::from_nanos(10_000_000_000 / u64::from(baud))
}

/// What a sleep may overrun (Linux's default timer slack is 50 µs, and
/// waking takes some more).
const SLEEP_OVERRUN: Duration = Duration::from_micros(80);

impl std::fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTransport")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl SerialTransport {
    /// Options for the port at `path` (`/dev/serial0`, `/dev/ttyUSB0`, `COM3`).
    #[must_use]
    pub fn builder(path: impl Into<String>) -> SerialBuilder {
        SerialBuilder {
            path: path.into(),
            baud: DEFAULT_BAUD,
            poll_interval: Duration::from_millis(50),
        }
    }

    /// Opens `path` at 115200 8N1.
    ///
    /// # Errors
    /// As [`SerialBuilder::open`].
    pub fn open(path: impl Into<String>) -> Result<SerialTransport, Error> {
        SerialTransport::builder(path).open()
    }

    /// Serial ports the system knows about, by name.
    ///
    /// # Errors
    /// The system could not list its ports.
    pub fn available_ports() -> Result<Vec<String>, Error> {
        serialport::available_ports()
            .map(|ports| ports.into_iter().map(|p| p.port_name).collect())
            .map_err(|e| Error::Io {
                link: String::from("serial port list"),
                source: io::Error::other(e.description),
            })
    }
}

fn to_io(e: serialport::Error) -> io::Error {
    let kind = match e.kind {
        serialport::ErrorKind::Io(kind) => kind,
        serialport::ErrorKind::NoDevice => io::ErrorKind::NotConnected,
        _ => io::ErrorKind::Other,
    };
    io::Error::new(kind, e.description)
}

impl SerialTransport {
    /// Reads the rest of an announced reply: the first bytes as they come,
    /// then a sleep over the wire time of the rest, then what is there.
    /// Each read takes all that has come, up to `buf`'s length: bytes past
    /// the reply (there should be none) reach the client with it, which
    /// then knows the line is not quiet.
    fn read_reply(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        let want = self.expected.min(buf.len());
        let mut got = self.read_some(buf, deadline)?;
        while got > 0 && got < want {
            let missing = u32::try_from(want - got).unwrap_or(u32::MAX);
            // Wake a byte and a half before the last byte is due.
            let nap = self
                .byte_time
                .checked_mul(missing)
                .unwrap_or(Duration::MAX)
                .saturating_sub(self.byte_time * 3 / 2)
                .saturating_sub(SLEEP_OVERRUN);
            let now = Instant::now();
            let wake = (now + nap).min(deadline);
            if wake > now && nap > self.byte_time {
                std::thread::sleep(wake - now);
            }
            let rest = buf.get_mut(got..).unwrap_or_default();
            // After the nap the rest has mostly come: read it at once, and
            // wait only for what has not.
            let n = match self.read_now(rest)? {
                0 => self.read_some(rest, deadline)?,
                n => n,
            };
            if n == 0 {
                break;
            }
            got += n;
        }
        self.expected = self.expected.saturating_sub(got);
        Ok(got)
    }

    /// One wait for input (until `deadline`) and one read of what is there.
    fn read_some(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        loop {
            let wait = deadline.saturating_duration_since(Instant::now());
            if wait.is_zero() {
                let ready = self.port.bytes_to_read().map_err(to_io)?;
                if ready == 0 {
                    return Ok(0);
                }
            }
            let slice = wait.clamp(Duration::from_millis(1), self.poll_interval);
            self.port.set_timeout(slice).map_err(to_io)?;
            match self.port.read(buf) {
                Ok(0) => {
                    if Instant::now() >= deadline {
                        return Ok(0);
                    }
                }
                Ok(n) => return Ok(n),
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut
                            | io::ErrorKind::WouldBlock
                            | io::ErrorKind::Interrupted
                    ) =>
                {
                    if Instant::now() >= deadline {
                        return Ok(0);
                    }
                }
                Err(e) => return Err(e),
            }
        }
    }
}

impl SerialTransport {
    /// Reads what has arrived without waiting: `Ok(0)` when nothing has.
    #[cfg(unix)]
    fn read_now(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match direct::read(&self.port, buf) {
            Err(e) if is_retry(&e) => Ok(0),
            r => r,
        }
    }

    #[cfg(not(unix))]
    #[allow(clippy::unused_self, clippy::unnecessary_wraps)]
    fn read_now(&mut self, _buf: &mut [u8]) -> io::Result<usize> {
        Ok(0)
    }
}

/// An error that means "not now": nothing to read, no room to write, or a
/// signal in between.
#[cfg(unix)]
fn is_retry(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
    )
}

impl Transport for SerialTransport {
    // No `flush` in either: it is `tcdrain`, which waits until the UART has
    // sent the bytes (2.3 ms for a command at 115200 baud) and adds a
    // system call and a wake-up to every command.

    /// On Unix the frame goes to the descriptor at once (it is
    /// non-blocking): one system call, where the port's own `write` waits
    /// for room with `poll` first every time. Only when the output buffer is
    /// full does it wait, through the port, for at most its timeout.
    #[cfg(unix)]
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut rest = bytes;
        while !rest.is_empty() {
            let n = match direct::write(&self.port, rest) {
                Ok(n) => n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => self.port.write(rest)?,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => 0,
                Err(e) => return Err(e),
            };
            rest = rest.get(n..).unwrap_or_default();
        }
        Ok(())
    }

    #[cfg(not(unix))]
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.port.write_all(bytes)
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        if self.expected > 0 {
            return self.read_reply(buf, deadline);
        }
        self.read_some(buf, deadline)
    }

    fn expect_reply(&mut self, len: usize) {
        self.expected = len;
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        self.expected = 0;
        let n = self.port.bytes_to_read().map_err(to_io)?;
        // Nothing to throw away, nothing to clear: one system call.
        if n > 0 {
            self.port.clear(ClearBuffer::Input).map_err(to_io)?;
        }
        Ok(usize::try_from(n).unwrap_or(usize::MAX))
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

/// Reads and writes on the port's own descriptor, without the `poll` that
/// the port's `Read` and `Write` make before each call. The descriptor
/// belongs to the `TTYPort` that each function borrows, so it is open for
/// the whole call. nix 0.26 (the version `serialport` itself builds on)
/// takes the raw descriptor.
#[cfg(unix)]
mod direct {
    use std::io;
    use std::os::unix::io::AsRawFd;

    use nix::fcntl::{fcntl, FcntlArg, OFlag};
    use serialport::TTYPort;

    /// Puts the port in non-blocking mode, so that a write with no room
    /// and a read with nothing to read return at once.
    pub(super) fn non_blocking(port: &TTYPort) -> io::Result<()> {
        fcntl(port.as_raw_fd(), FcntlArg::F_SETFL(OFlag::O_NONBLOCK))?;
        Ok(())
    }

    pub(super) fn write(port: &TTYPort, bytes: &[u8]) -> io::Result<usize> {
        Ok(nix::unistd::write(port.as_raw_fd(), bytes)?)
    }

    pub(super) fn read(port: &TTYPort, buf: &mut [u8]) -> io::Result<usize> {
        Ok(nix::unistd::read(port.as_raw_fd(), buf)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_sim::link::pty::PtyLink;
    use roverhat_sim::link::ByteLink;

    /// The twin's pseudo-terminal, unpaced, and the port on its other end.
    fn pty_pair() -> (PtyLink, SerialTransport) {
        let link = PtyLink::open(None).unwrap();
        let port = SerialTransport::open(link.slave_path().to_string_lossy()).unwrap();
        (link, port)
    }

    fn device_read(link: &mut PtyLink, want: usize) -> Vec<u8> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        while got.len() < want && Instant::now() < deadline {
            link.recv(0, &mut got).unwrap();
            if got.len() < want {
                link.wait_readable(Duration::from_millis(5)).unwrap();
            }
        }
        got
    }

    #[test]
    fn read_waits_for_its_deadline_and_no_longer() {
        let (_link, mut port) = pty_pair();
        let mut buf = [0u8; 64];
        let start = Instant::now();
        let n = port
            .read(&mut buf, start + Duration::from_millis(30))
            .unwrap();
        let took = start.elapsed();
        assert_eq!(n, 0);
        assert!(took >= Duration::from_millis(30), "{took:?}");
        assert!(took < Duration::from_secs(1), "{took:?}");
    }

    #[test]
    fn bytes_already_in_are_read_even_past_the_deadline() {
        let (mut link, mut port) = pty_pair();
        link.send(0, &[1, 2, 3]).unwrap();
        // Let the terminal carry them over, then ask with a deadline gone.
        std::thread::sleep(Duration::from_millis(20));
        let mut buf = [0u8; 64];
        let n = port.read(&mut buf, Instant::now()).unwrap();
        assert_eq!(&buf[..n], [1, 2, 3]);
        assert_eq!(port.read(&mut buf, Instant::now()).unwrap(), 0);
    }

    /// The request cycle over a terminal: stale input is counted and thrown
    /// away, the command reaches the device whole, and an answer that comes
    /// a byte at a time (as a paced UART sends it) is read entirely, none of
    /// it lost to the next command's discard.
    #[test]
    fn discard_write_and_a_trickled_answer() {
        let (mut link, mut port) = pty_pair();
        link.send(0, &[0xAA; 5]).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(port.discard_input().unwrap(), 5);

        let command: Vec<u8> = (0..27).collect();
        port.write_all(&command).unwrap();
        assert_eq!(device_read(&mut link, 27), command);

        let answer: Vec<u8> = (100..139).collect();
        let writer = std::thread::spawn(move || {
            for &b in &answer {
                link.send(0, &[b]).unwrap();
                std::thread::sleep(Duration::from_micros(87));
            }
            link
        });
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut got = Vec::new();
        let mut buf = [0u8; 64];
        while got.len() < 39 {
            let n = port.read(&mut buf, deadline).unwrap();
            assert!(n > 0, "timed out with {} of 39 bytes", got.len());
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, (100..139).collect::<Vec<u8>>());
        let _link = writer.join().unwrap();
        assert_eq!(port.discard_input().unwrap(), 0);
    }

    /// Sends `answer` from the device end a byte every `gap` (all at once
    /// for a zero gap), in a thread that hands the link back.
    fn send_paced(
        mut link: PtyLink,
        answer: Vec<u8>,
        gap: Duration,
    ) -> std::thread::JoinHandle<PtyLink> {
        std::thread::spawn(move || {
            if gap.is_zero() {
                link.send(0, &answer).unwrap();
            } else {
                for &b in &answer {
                    link.send(0, &[b]).unwrap();
                    std::thread::sleep(gap);
                }
            }
            link
        })
    }

    /// Reads until `want` bytes or a read of nothing; returns the bytes and
    /// how many reads gave some.
    fn read_reply(port: &mut SerialTransport, want: usize, deadline: Instant) -> (Vec<u8>, usize) {
        let mut got = Vec::new();
        let mut reads = 0;
        let mut buf = [0u8; 512];
        while got.len() < want {
            let n = port.read(&mut buf, deadline).unwrap();
            if n == 0 {
                break;
            }
            reads += 1;
            got.extend_from_slice(&buf[..n]);
        }
        (got, reads)
    }

    /// With the reply announced, a reply trickling in at the wire's pace is
    /// read whole in a few reads (not one a byte), with nothing lost and
    /// not much later than its last byte; one that comes at once is read
    /// in one.
    #[test]
    fn an_announced_reply_is_read_in_few_wake_ups() {
        let (link, mut port) = pty_pair();
        let answer: Vec<u8> = (100..139).collect();
        port.expect_reply(39);
        let writer = send_paced(link, answer.clone(), byte_time(115_200));
        let start = Instant::now();
        let (got, reads) = read_reply(&mut port, 39, start + Duration::from_secs(2));
        let took = start.elapsed();
        let link = writer.join().unwrap();
        assert_eq!(got, answer);
        assert!(reads <= 4, "{reads} reads");
        // 39 bytes take 3.4 ms at 115200 baud (the sender sleeps longer).
        assert!(took >= Duration::from_micros(3300), "{took:?}");

        port.expect_reply(39);
        let writer = send_paced(link, answer.clone(), Duration::ZERO);
        let (got, reads) = read_reply(&mut port, 39, Instant::now() + Duration::from_secs(2));
        let _link = writer.join().unwrap();
        assert_eq!(got, answer);
        assert!(reads <= 2, "{reads} reads");
    }

    /// A reply shorter than announced gives what came, and the read after
    /// it gives nothing at its deadline, no later.
    #[test]
    fn a_short_reply_ends_at_the_deadline() {
        let (link, mut port) = pty_pair();
        port.expect_reply(39);
        let writer = send_paced(link, vec![7; 10], byte_time(115_200));
        let start = Instant::now();
        let deadline = start + Duration::from_millis(60);
        let (got, _) = read_reply(&mut port, 39, deadline);
        let took = start.elapsed();
        let _link = writer.join().unwrap();
        assert_eq!(got, vec![7; 10]);
        assert!(took >= Duration::from_millis(60), "{took:?}");
        assert!(took < Duration::from_secs(1), "{took:?}");
    }

    #[test]
    fn byte_times() {
        assert_eq!(byte_time(115_200), Duration::from_nanos(86_805));
        assert_eq!(byte_time(0), Duration::ZERO);
        assert_eq!(byte_time(1), Duration::from_secs(10));
    }

    #[test]
    fn missing_port_is_not_found() {
        let err = SerialTransport::builder("/dev/roverhat-does-not-exist")
            .open()
            .unwrap_err();
        assert!(matches!(err, Error::PortNotFound { .. }), "{err:?}");
        assert_eq!(err.kind(), crate::ErrorKind::Transport);
    }

    #[test]
    fn open_errors_map_to_hints() {
        let e = open_error(
            "/dev/ttyAMA0",
            serialport::Error::new(
                serialport::ErrorKind::Io(io::ErrorKind::PermissionDenied),
                "Permission denied",
            ),
        );
        assert!(e.hint().unwrap_or("").contains("dialout"));
        let e = open_error(
            "/dev/ttyAMA0",
            serialport::Error::new(serialport::ErrorKind::Unknown, "Device or resource busy"),
        );
        assert!(matches!(e, Error::PortBusy { .. }));
    }
}
