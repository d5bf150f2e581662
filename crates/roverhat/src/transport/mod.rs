//! Byte-stream links to the board's UART: the [`Transport`] trait and its
//! implementations.
//!
//! A transport moves bytes and nothing else; framing, matching responses
//! and retries live in [`Rover`](crate::Rover). That keeps each transport a
//! few lines and lets anything that can carry bytes talk to a RoverHat:
//!
//! - [`serial`]: a serial port (the Pi's UART, a USB adapter), 115200 8N1;
//! - [`tcp`]: a TCP connection, such as the simulator's `rover sim --tcp ADDR`;
//! - `tls` (cargo feature `tls`): TLS over TCP, for ser2net's TLS accepter;
//! - [`memory`]: an in-memory pair of ends, for tests and in-process devices;
//! - `server` (cargo feature `server`): the board of a `rover serve` hub,
//!   over its WebSocket.
//!
//! # Implementing a transport
//!
//! Three methods: write all bytes, read with a deadline, discard unread
//! input. A read that reaches its deadline with nothing to give returns
//! `Ok(0)`; a link that has ended returns an error (for example
//! [`io::ErrorKind::UnexpectedEof`] or [`io::ErrorKind::BrokenPipe`]), never
//! `Ok(0)`, so the client can tell silence from a lost link.
//!
//! ```
//! use roverhat::transport::{memory, Transport};
//! use std::time::{Duration, Instant};
//!
//! # fn main() -> std::io::Result<()> {
//! let (mut host, mut device) = memory::pair();
//! host.write_all(b"ping")?;
//! let mut buf = [0u8; 8];
//! let n = device.read(&mut buf, Instant::now() + Duration::from_millis(10))?;
//! assert_eq!(&buf[..n], b"ping");
//! // Nothing more: the read gives up at its deadline.
//! assert_eq!(device.read(&mut buf, Instant::now() + Duration::from_millis(1))?, 0);
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::io;
use std::time::Instant;

mod busy;
pub mod memory;
pub mod serial;
#[cfg(feature = "server")]
pub mod server;
pub mod tcp;
#[cfg(feature = "tls")]
pub mod tls;

pub use memory::MemoryTransport;
pub use serial::{SerialBuilder, SerialTransport};
pub use tcp::{TcpBuilder, TcpTransport};
#[cfg(feature = "tls")]
pub use tls::{TlsBuilder, TlsTransport};

/// A bidirectional byte stream to a RoverHat's UART (or something that
/// speaks like one).
pub trait Transport: Send {
    /// Writes all of `bytes` and flushes them towards the device.
    ///
    /// # Errors
    /// Any I/O error of the link.
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()>;

    /// Reads bytes that have arrived into `buf`, waiting until `deadline`
    /// for at least one. Returns `Ok(0)` only when the deadline passed with
    /// nothing to read (or `buf` is empty).
    ///
    /// # Errors
    /// Any I/O error of the link; the end of the stream is an error too
    /// ([`io::ErrorKind::UnexpectedEof`]).
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize>;

    /// Throws away input that has arrived and not been read. Returns how
    /// many bytes were thrown away, as far as the link can tell.
    ///
    /// # Errors
    /// Any I/O error of the link.
    fn discard_input(&mut self) -> io::Result<usize>;

    /// A hint, given after each command is written, that a reply of `len`
    /// bytes is due. A transport whose bytes trickle in (a UART at its
    /// baud rate) may use it to wake once for the whole reply instead of
    /// once a byte; [`Transport::read`] still returns what has come by its
    /// deadline. The default ignores it.
    fn expect_reply(&mut self, len: usize) {
        let _ = len;
    }

    /// A short description for messages, such as `serial /dev/ttyAMA0` or
    /// `tcp 127.0.0.1:7878`.
    fn describe(&self) -> String {
        String::from("byte stream")
    }

    /// `Some` when the link's round trip is not known in advance (a network
    /// hop before the UART) and the client should time each attempt from
    /// the round trips it measures ([`rto`](crate::rto)) rather than use
    /// its fixed [`Config::timeout`](crate::Config::timeout). `None` (the
    /// default) for a serial port or an in-process device.
    fn adaptive_timeout(&self) -> Option<crate::rto::RtoConfig> {
        None
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        (**self).read(buf, deadline)
    }
    fn discard_input(&mut self) -> io::Result<usize> {
        (**self).discard_input()
    }
    fn expect_reply(&mut self, len: usize) {
        (**self).expect_reply(len);
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn adaptive_timeout(&self) -> Option<crate::rto::RtoConfig> {
        (**self).adaptive_timeout()
    }
}

impl<T: Transport + ?Sized> Transport for &mut T {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        (**self).read(buf, deadline)
    }
    fn discard_input(&mut self) -> io::Result<usize> {
        (**self).discard_input()
    }
    fn expect_reply(&mut self, len: usize) {
        (**self).expect_reply(len);
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn adaptive_timeout(&self) -> Option<crate::rto::RtoConfig> {
        (**self).adaptive_timeout()
    }
}

/// Moves as many bytes of `pending` as fit into `buf`; returns how many.
pub(crate) fn take_pending(pending: &mut VecDeque<u8>, buf: &mut [u8]) -> usize {
    let n = buf.len().min(pending.len());
    for (slot, b) in buf.iter_mut().zip(pending.drain(..n)) {
        *slot = b;
    }
    n
}

/// [`Transport::read`] for an in-process device that is polled rather than
/// woken: `poll(now, pending)` brings the device up to `now`, appends the
/// bytes it has released, and says when it next releases any. Returns as
/// soon as bytes are pending, `Ok(0)` once `deadline` has really passed,
/// and sleeps in between for at most `slice` at a time.
#[cfg(any(feature = "sim", feature = "testing", test))]
pub(crate) fn read_polled(
    pending: &mut VecDeque<u8>,
    buf: &mut [u8],
    deadline: Instant,
    slice: std::time::Duration,
    mut poll: impl FnMut(Instant, &mut VecDeque<u8>) -> io::Result<Option<Instant>>,
) -> io::Result<usize> {
    if buf.is_empty() {
        return Ok(0);
    }
    loop {
        let now = Instant::now();
        let next = poll(now, pending)?;
        if !pending.is_empty() {
            return Ok(take_pending(pending, buf));
        }
        if now >= deadline {
            return Ok(0);
        }
        let wake = next.map_or(deadline, |t| t.min(deadline)).min(now + slice);
        std::thread::sleep(wake.saturating_duration_since(now));
    }
}
