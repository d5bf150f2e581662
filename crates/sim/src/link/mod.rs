//! Byte links between a host program and the twin's UART.
//!
//! A [`ByteLink`] is the UART as the device's side sees it: bytes from the host
//! come out of [`ByteLink::recv`], bytes the device writes go in through
//! [`ByteLink::send`]. Every call is given the current virtual time (µs) and
//! none blocks. Transports move the bytes to a real host:
//!
//! - `pty::PtyLink`: a pseudo-terminal, which host programs open as a
//!   serial port (feature `serve`);
//! - `tcp::TcpLink`: a TCP listener, several clients taking turns, one
//!   command in flight at a time (feature `serve`);
//! - [`mem::MemLink`]: an in-process pipe, for tests and embedding.
//!
//! Wrappers take a link and give a link, so they stack in any order
//! (smoltcp's `phy` wrappers are the model):
//!
//! - [`baud::BaudLink`]: paces both directions at a baud rate, in virtual
//!   time;
//! - [`fault::FaultLink`]: flips bits, drops bytes and inserts garbage,
//!   seeded, and counts what it did.
//!
//! The usual stack is `BaudLink<FaultLink<transport>>`: faults act on the
//! wire, and the pacing, nearest the device, decides when each byte lands.
//!
//! # Calling rule
//!
//! A serve loop calls, at virtual time `now`: [`ByteLink::recv`] to collect what
//! the device should see now, [`ByteLink::send`] with what the device wrote,
//! then [`ByteLink::poll`] so queued output makes progress. It must call again
//! no later than [`ByteLink::next_deadline`], and may sleep until then (or until
//! [`ByteLink::wait_readable`] returns) when nothing else is due.

use std::io;
use std::time::Duration;

pub mod baud;
pub mod fault;
pub mod mem;
#[cfg(feature = "serve")]
pub mod pty;
#[cfg(feature = "serve")]
pub mod tcp;

/// The standard stack over a transport: faults on the wire, then baud
/// pacing nearest the device. With no `--fault` and no `--baud` both layers
/// pass bytes straight through.
pub type UartLink<L> = baud::BaudLink<fault::FaultLink<L>>;

/// Builds the standard stack over `transport`.
///
/// # Errors
/// [`io::ErrorKind::InvalidInput`] for a baud rate of 0.
pub fn uart_stack<L: ByteLink>(
    transport: L,
    baud: Option<u32>,
    faults: Option<fault::FaultSpec>,
    seed: u64,
) -> io::Result<UartLink<L>> {
    let faulty = fault::FaultLink::new(transport, faults.unwrap_or_default(), seed);
    baud::BaudLink::with_baud(faulty, baud)
}

/// Most bytes a transport holds for a host that is not reading; past this
/// the oldest are dropped (a UART with nobody listening loses them too).
pub const MAX_PENDING_OUTPUT: usize = 64 * 1024;

/// The device's end of a byte stream to a host.
pub trait ByteLink {
    /// Appends to `out` the bytes from the host that the device receives by
    /// virtual time `now_us`.
    ///
    /// # Errors
    /// A transport failure that ends the link (a host that goes away is not
    /// an error: the link just waits for the next).
    fn recv(&mut self, now_us: u64, out: &mut Vec<u8>) -> io::Result<()>;

    /// Hands over bytes the device wrote at virtual time `now_us`.
    ///
    /// # Errors
    /// As for [`ByteLink::recv`].
    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()>;

    /// Moves queued bytes along: releases paced output that is due, retries
    /// writes a busy host refused.
    ///
    /// # Errors
    /// As for [`ByteLink::recv`].
    fn poll(&mut self, now_us: u64) -> io::Result<()> {
        let _ = now_us;
        Ok(())
    }

    /// The earliest virtual time at which [`ByteLink::recv`] or [`ByteLink::poll`]
    /// has something to do that waits only on time, if any.
    fn next_deadline(&self) -> Option<u64> {
        None
    }

    /// Sleeps until the host may have sent something, or `timeout` passes.
    /// The default just sleeps for `timeout`.
    ///
    /// # Errors
    /// A failure of the underlying wait.
    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        std::thread::sleep(timeout);
        Ok(())
    }

    /// Whether a host is attached (always `true` for a pseudo-terminal).
    fn is_connected(&self) -> bool {
        true
    }

    /// Clients that connected or left since the last call (a transport
    /// with clients, such as TCP); none by default.
    fn take_client_events(&mut self) -> Vec<ClientEvent> {
        Vec::new()
    }
}

/// A client of a transport connected or left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientEvent {
    /// The client's address.
    pub addr: std::net::SocketAddr,
    /// `true` when it connected, `false` when it left.
    pub connected: bool,
    /// Clients connected after the change.
    pub clients: usize,
}

impl std::fmt::Display for ClientEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "client {} {} ({} connected)",
            self.addr,
            if self.connected { "connected" } else { "left" },
            self.clients
        )
    }
}

impl<T: ByteLink + ?Sized> ByteLink for &mut T {
    fn recv(&mut self, now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        T::recv(self, now_us, out)
    }
    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        T::send(self, now_us, data)
    }
    fn poll(&mut self, now_us: u64) -> io::Result<()> {
        T::poll(self, now_us)
    }
    fn next_deadline(&self) -> Option<u64> {
        T::next_deadline(self)
    }
    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        T::wait_readable(self, timeout)
    }
    fn is_connected(&self) -> bool {
        T::is_connected(self)
    }
    fn take_client_events(&mut self) -> Vec<ClientEvent> {
        T::take_client_events(self)
    }
}

impl<T: ByteLink + ?Sized> ByteLink for Box<T> {
    fn recv(&mut self, now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        T::recv(self, now_us, out)
    }
    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        T::send(self, now_us, data)
    }
    fn poll(&mut self, now_us: u64) -> io::Result<()> {
        T::poll(self, now_us)
    }
    fn next_deadline(&self) -> Option<u64> {
        T::next_deadline(self)
    }
    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        T::wait_readable(self, timeout)
    }
    fn is_connected(&self) -> bool {
        T::is_connected(self)
    }
    fn take_client_events(&mut self) -> Vec<ClientEvent> {
        T::take_client_events(self)
    }
}

/// Waits until one of `fds` is readable or `timeout` has passed.
///
/// `poll(2)` counts whole milliseconds: a longer wait polls for its whole
/// milliseconds and leaves the remainder to the next call, and a wait
/// shorter than 1 ms (the gaps between paced bytes at 115200 baud are
/// 87 us) is a zero-timeout poll, so the caller spins until the byte is due.
/// Spinning keeps the byte timing exact: sleeping instead overshoots by
/// 35-80 us a wait on this kind of machine even with the timer slack at
/// 1 us, which cost more of the wire rate than the spinning's CPU did
/// (`cargo xtask bench --only uart_sim`). An interrupted wait counts as done.
#[cfg(feature = "serve")]
pub(crate) fn wait_fds(fds: &mut [nix::poll::PollFd], timeout: Duration) -> io::Result<()> {
    use nix::poll::{poll, PollTimeout};
    let ms = u16::try_from(timeout.as_millis()).unwrap_or(u16::MAX);
    match poll(fds, PollTimeout::from(ms)) {
        Ok(_) | Err(nix::Error::EINTR) => Ok(()),
        Err(e) => Err(io::Error::from(e)),
    }
}

/// Output waiting for a host that is slow to read: a bounded FIFO that
/// drops its oldest bytes when full.
#[cfg(feature = "serve")]
#[derive(Debug, Default)]
pub(crate) struct Pending {
    bytes: std::collections::VecDeque<u8>,
    dropped: u64,
}

#[cfg(feature = "serve")]
impl Pending {
    pub(crate) fn push(&mut self, data: &[u8]) {
        self.bytes.extend(data);
        let over = self.bytes.len().saturating_sub(MAX_PENDING_OUTPUT);
        if over > 0 {
            self.bytes.drain(..over);
            self.dropped += over as u64;
        }
    }

    pub(crate) fn clear(&mut self) {
        self.bytes.clear();
    }

    pub(crate) fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Writes as much as `w` takes without blocking.
    pub(crate) fn flush_to(&mut self, w: &mut impl io::Write) -> io::Result<()> {
        while !self.bytes.is_empty() {
            let (front, _) = self.bytes.as_slices();
            match w.write(front) {
                Ok(0) => break,
                Ok(n) => {
                    self.bytes.drain(..n);
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_stack_paces_and_faults() {
        let (dev, host) = mem::pair();
        let spec: fault::FaultSpec = "drop-rate=1,direction=to-host".parse().unwrap();
        let mut link = uart_stack(dev, Some(115_200), Some(spec), 0).unwrap();
        host.write(&[0x5A; 27]);
        let mut got = Vec::new();
        link.recv(0, &mut got).unwrap();
        assert!(got.is_empty());
        link.recv(2344, &mut got).unwrap();
        assert_eq!(got, [0x5A; 27]);
        // Everything to the host is dropped, after its wire time.
        link.send(3000, &[1; 39]).unwrap();
        link.poll(10_000).unwrap();
        assert!(host.read_all().is_empty());
        assert_eq!(link.inner().stats_to_host().dropped, 39);
        assert_eq!(link.inner_mut().take_events().len(), 39);

        // No options: a plain pass-through.
        let (dev, host) = mem::pair();
        let mut link = uart_stack(dev, None, None, 0).unwrap();
        link.send(0, &[7, 8]).unwrap();
        assert_eq!(host.read_all(), [7, 8]);
        assert!(link.is_connected());
    }

    #[test]
    fn pending_is_bounded() {
        let mut p = Pending::default();
        p.push(&vec![1; MAX_PENDING_OUTPUT]);
        p.push(&[2, 3]);
        assert_eq!(p.dropped(), 2);
        let mut out = Vec::new();
        p.flush_to(&mut out).unwrap();
        assert_eq!(out.len(), MAX_PENDING_OUTPUT);
        assert_eq!(&out[out.len() - 2..], &[2, 3]);
        assert!(p.bytes.is_empty());
    }
}
