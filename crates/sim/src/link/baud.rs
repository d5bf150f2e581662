//! Baud-rate pacing of a link, in virtual time.
//!
//! A UART at `B` baud, 8N1, sends ten bits per byte (start, eight data,
//! stop), so each byte occupies the wire for `10 / B` seconds and bytes
//! queue behind one another. [`BaudLink`] models that in both directions:
//!
//! - a byte the device sends is released to the host at the time its stop
//!   bit ends, counting from when it was sent or from when the byte before
//!   it finished, whichever is later;
//! - a byte the host sends reaches the device at the time its last bit
//!   would arrive: bytes read from the host at virtual time `t` go on the
//!   wire at `t` (or behind earlier ones) and come out of
//!   [`ByteLink::recv`] only once their time has come.
//!
//! Times are kept exactly (in units of 1/B µs) and rounded up to whole
//! microseconds, so a 27-byte frame at 115200 baud, 2343.75 µs, is complete
//! at 2344 µs and never sooner. Because everything runs on virtual time,
//! the pacing is the same at `--speed max` as in real time.
//!
//! ```
//! use roverhat_sim::link::{baud::BaudLink, mem, ByteLink};
//!
//! # fn main() -> std::io::Result<()> {
//! let (dev, host) = mem::pair();
//! let mut link = BaudLink::new(dev, 115_200)?;
//! host.write(&[0xAA; 27]);
//! let mut got = Vec::new();
//! link.recv(0, &mut got)?;
//! assert!(got.is_empty());
//! assert_eq!(link.next_deadline(), Some(87)); // first byte: 86.8 us
//! link.recv(2344, &mut got)?;
//! assert_eq!(got.len(), 27);
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::io;
use std::time::Duration;

use super::ByteLink;

/// Bits on the wire per byte at 8N1.
pub const BITS_PER_BYTE: u64 = 10;

/// One direction of a paced wire.
#[derive(Debug, Clone)]
pub struct Wire {
    baud: u64,
    /// When the wire is next free, in units of 1/baud µs.
    free_at: u128,
    queue: VecDeque<(u64, u8)>,
}

impl Wire {
    /// An idle wire at `baud` (must be non-zero).
    #[must_use]
    pub fn new(baud: u32) -> Wire {
        Wire {
            baud: u64::from(baud.max(1)),
            free_at: 0,
            queue: VecDeque::new(),
        }
    }

    /// Puts `byte` on the wire at virtual time `now_us`; returns the time it
    /// has fully arrived at the other end.
    pub fn push(&mut self, now_us: u64, byte: u8) -> u64 {
        let baud = u128::from(self.baud);
        let start = self.free_at.max(u128::from(now_us) * baud);
        let end = start + u128::from(BITS_PER_BYTE) * 1_000_000;
        self.free_at = end;
        let due = u64::try_from(end.div_ceil(baud)).unwrap_or(u64::MAX);
        self.queue.push_back((due, byte));
        due
    }

    /// Takes the next byte that has arrived by `now_us`.
    pub fn pop_due(&mut self, now_us: u64) -> Option<u8> {
        match self.queue.front() {
            Some(&(due, _)) if due <= now_us => self.queue.pop_front().map(|(_, b)| b),
            _ => None,
        }
    }

    /// When the next byte on the wire arrives.
    #[must_use]
    pub fn next_due(&self) -> Option<u64> {
        self.queue.front().map(|&(due, _)| due)
    }

    /// Bytes on the wire, not yet arrived.
    #[must_use]
    pub fn in_flight(&self) -> usize {
        self.queue.len()
    }
}

/// A link whose two directions run at a baud rate, or (built with
/// [`BaudLink::unpaced`]) pass bytes at once.
#[derive(Debug)]
pub struct BaudLink<L> {
    inner: L,
    wires: Option<Wires>,
    scratch: Vec<u8>,
}

#[derive(Debug)]
struct Wires {
    baud: u32,
    to_device: Wire,
    to_host: Wire,
}

impl<L: ByteLink> BaudLink<L> {
    /// Paces `inner` at `baud` bits per second.
    ///
    /// # Errors
    /// [`io::ErrorKind::InvalidInput`] for a baud rate of 0.
    pub fn new(inner: L, baud: u32) -> io::Result<BaudLink<L>> {
        if baud == 0 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "baud rate must be positive",
            ));
        }
        Ok(BaudLink {
            inner,
            wires: Some(Wires {
                baud,
                to_device: Wire::new(baud),
                to_host: Wire::new(baud),
            }),
            scratch: Vec::new(),
        })
    }

    /// `inner` without pacing: bytes pass the moment they are sent.
    #[must_use]
    pub fn unpaced(inner: L) -> BaudLink<L> {
        BaudLink {
            inner,
            wires: None,
            scratch: Vec::new(),
        }
    }

    /// Paces `inner` at `baud`, or not at all for `None`.
    ///
    /// # Errors
    /// As [`BaudLink::new`].
    pub fn with_baud(inner: L, baud: Option<u32>) -> io::Result<BaudLink<L>> {
        match baud {
            Some(b) => BaudLink::new(inner, b),
            None => Ok(BaudLink::unpaced(inner)),
        }
    }

    /// The baud rate, if paced.
    #[must_use]
    pub fn baud(&self) -> Option<u32> {
        self.wires.as_ref().map(|w| w.baud)
    }

    /// Time one byte occupies the wire (zero when unpaced).
    #[must_use]
    pub fn byte_time(&self) -> Duration {
        self.baud().map_or(Duration::ZERO, |b| {
            Duration::from_nanos(BITS_PER_BYTE * 1_000_000_000 / u64::from(b))
        })
    }

    /// The wrapped link.
    #[must_use]
    pub fn inner(&self) -> &L {
        &self.inner
    }

    /// The wrapped link, mutably.
    pub fn inner_mut(&mut self) -> &mut L {
        &mut self.inner
    }

    /// When the next byte on the wire to the device arrives, if one is on
    /// its way (never when unpaced).
    #[must_use]
    pub fn next_arrival(&self) -> Option<u64> {
        self.wires.as_ref().and_then(|w| w.to_device.next_due())
    }

    /// Appends to `out` the bytes already on the wire to the device that
    /// have arrived by `now_us`, without taking anything new from the host
    /// (unlike [`ByteLink::recv`]); unpaced, there is never anything on the
    /// wire.
    ///
    /// With [`BaudLink::queue_output`], this lets a serve loop that woke up
    /// late land the bytes that came due while it was not running at their
    /// own times, one [`BaudLink::next_arrival`] after another, before it
    /// lets anything later happen.
    pub fn recv_arrived(&mut self, now_us: u64, out: &mut Vec<u8>) {
        if let Some(w) = self.wires.as_mut() {
            while let Some(b) = w.to_device.pop_due(now_us) {
                out.push(b);
            }
        }
    }

    /// Puts bytes the device wrote at virtual time `now_us` on the wire to
    /// the host, like [`ByteLink::send`], but releases nothing yet, not even
    /// bytes already due: the next [`ByteLink::poll`] (or `send`) does. A serve
    /// loop catching up uses it so that no host sees, and answers, anything
    /// before the loop has read the clock it takes the host's next bytes
    /// at. Unpaced, the bytes are handed over at once.
    ///
    /// # Errors
    /// As [`ByteLink::send`] (only when unpaced).
    pub fn queue_output(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        let Some(w) = self.wires.as_mut() else {
            return self.inner.send(now_us, data);
        };
        for &b in data {
            w.to_host.push(now_us, b);
        }
        Ok(())
    }

    /// Unwraps the link (bytes still on the wire are lost).
    pub fn into_inner(self) -> L {
        self.inner
    }
}

impl<L: ByteLink> ByteLink for BaudLink<L> {
    fn recv(&mut self, now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        let Some(w) = self.wires.as_mut() else {
            return self.inner.recv(now_us, out);
        };
        self.scratch.clear();
        self.inner.recv(now_us, &mut self.scratch)?;
        for &b in &self.scratch {
            w.to_device.push(now_us, b);
        }
        while let Some(b) = w.to_device.pop_due(now_us) {
            out.push(b);
        }
        Ok(())
    }

    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        let Some(w) = self.wires.as_mut() else {
            return self.inner.send(now_us, data);
        };
        for &b in data {
            w.to_host.push(now_us, b);
        }
        self.poll(now_us)
    }

    fn poll(&mut self, now_us: u64) -> io::Result<()> {
        if let Some(w) = self.wires.as_mut() {
            self.scratch.clear();
            while let Some(b) = w.to_host.pop_due(now_us) {
                self.scratch.push(b);
            }
            if !self.scratch.is_empty() {
                self.inner.send(now_us, &self.scratch)?;
            }
        }
        self.inner.poll(now_us)
    }

    fn next_deadline(&self) -> Option<u64> {
        let (a, b) = self.wires.as_ref().map_or((None, None), |w| {
            (w.to_device.next_due(), w.to_host.next_due())
        });
        [a, b, self.inner.next_deadline()]
            .into_iter()
            .flatten()
            .min()
    }

    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        self.inner.wait_readable(timeout)
    }

    fn is_connected(&self) -> bool {
        self.inner.is_connected()
    }

    fn take_client_events(&mut self) -> Vec<super::ClientEvent> {
        self.inner.take_client_events()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::mem;

    #[test]
    fn frame_of_27_bytes_at_115200() {
        let (dev, host) = mem::pair();
        let mut link = BaudLink::new(dev, 115_200).unwrap();
        // 27 * 10 / 115200 s = 2343.75 us.
        host.write(&[0x55; 27]);
        let mut got = Vec::new();
        link.recv(1000, &mut got).unwrap();
        assert!(got.is_empty());
        link.recv(1000 + 2343, &mut got).unwrap();
        assert_eq!(got.len(), 26);
        assert_eq!(link.next_deadline(), Some(1000 + 2344));
        link.recv(1000 + 2344, &mut got).unwrap();
        assert_eq!(got.len(), 27);
        assert_eq!(link.next_deadline(), None);
        assert_eq!(link.byte_time(), Duration::from_nanos(86_805));
    }

    #[test]
    fn device_output_is_released_byte_by_byte() {
        let (dev, host) = mem::pair();
        let mut link = BaudLink::new(dev, 115_200).unwrap();
        link.send(0, &[1; 39]).unwrap();
        assert!(host.read_all().is_empty());
        let mut seen = 0;
        let mut last_release = 0;
        let mut t = 0;
        while seen < 39 {
            let next = link.next_deadline().unwrap();
            assert!(next > t);
            t = next;
            link.poll(t).unwrap();
            let n = host.read_all().len();
            if n > 0 {
                last_release = t;
            }
            seen += n;
        }
        // 39 bytes: 3385.4 us, rounded up.
        assert_eq!(last_release, 3386);
    }

    #[test]
    fn bytes_queue_behind_earlier_ones_and_idle_gaps_reset() {
        let mut w = Wire::new(9600);
        // 10 / 9600 s = 1041.67 us per byte.
        assert_eq!(w.push(0, 1), 1042);
        assert_eq!(w.push(0, 2), 2084);
        // Sent later than the wire frees up: starts at its own time.
        assert_eq!(w.push(10_000, 3), 11_042);
        assert_eq!(w.in_flight(), 3);
        assert_eq!(w.pop_due(2083), Some(1));
        assert_eq!(w.pop_due(2083), None);
        assert_eq!(w.pop_due(20_000), Some(2));
        assert_eq!(w.pop_due(20_000), Some(3));
        assert_eq!(w.next_due(), None);
    }

    #[test]
    fn exact_over_long_runs() {
        // 115200 bytes take exactly 10 s: no rounding drift.
        let mut w = Wire::new(115_200);
        let mut last = 0;
        for _ in 0..115_200 {
            last = w.push(0, 0);
        }
        assert_eq!(last, 10_000_000);
    }

    #[test]
    fn catching_up_by_arrivals() {
        let (dev, host) = mem::pair();
        let mut link = BaudLink::new(dev, 115_200).unwrap();
        host.write(&[1, 2, 3]);
        let mut got = Vec::new();
        link.recv(0, &mut got).unwrap();
        assert!(got.is_empty());
        assert_eq!(link.next_arrival(), Some(87));
        // More from the host: left with the host until the next recv.
        host.write(&[4]);
        link.recv_arrived(174, &mut got);
        assert_eq!(got, [1, 2]);
        assert_eq!(link.next_arrival(), Some(261));
        // Queued output waits for a poll even when it is due.
        link.queue_output(174, &[9; 2]).unwrap();
        assert!(host.read_all().is_empty());
        link.recv_arrived(10_000, &mut got);
        assert_eq!(got, [1, 2, 3]);
        assert_eq!(link.next_arrival(), None);
        assert_eq!(link.next_deadline(), Some(261));
        link.poll(10_000).unwrap();
        assert_eq!(host.read_all(), [9, 9]);
        link.recv(10_000, &mut got).unwrap();
        assert_eq!(got, [1, 2, 3]);
        link.recv(10_087, &mut got).unwrap();
        assert_eq!(got, [1, 2, 3, 4]);

        // Unpaced: nothing is ever on the wire.
        let (dev, host) = mem::pair();
        let mut link = BaudLink::unpaced(dev);
        host.write(&[5]);
        link.recv_arrived(0, &mut got);
        assert_eq!(got, [1, 2, 3, 4]);
        assert_eq!(link.next_arrival(), None);
        link.queue_output(0, &[6]).unwrap();
        assert_eq!(host.read_all(), [6]);
    }

    #[test]
    fn unpaced_passes_at_once() {
        let (dev, host) = mem::pair();
        let mut link = BaudLink::with_baud(dev, None).unwrap();
        assert_eq!(link.baud(), None);
        assert_eq!(link.byte_time(), Duration::ZERO);
        host.write(&[1, 2, 3]);
        let mut got = Vec::new();
        link.recv(0, &mut got).unwrap();
        assert_eq!(got, [1, 2, 3]);
        link.send(0, &[4]).unwrap();
        assert_eq!(host.read_all(), [4]);
        assert_eq!(link.next_deadline(), None);
    }

    #[test]
    fn zero_baud_is_refused() {
        let (dev, _host) = mem::pair();
        assert!(BaudLink::new(dev, 0).is_err());
    }
}
