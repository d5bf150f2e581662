//! An in-memory pair of connected transports.
//!
//! What one end writes, the other reads. Each end is `Send`, so the device
//! side can run on another thread. When one end is dropped, the other's
//! reads fail with [`io::ErrorKind::UnexpectedEof`] once the bytes already
//! sent are consumed, and its writes fail with
//! [`io::ErrorKind::BrokenPipe`].

use std::collections::VecDeque;
use std::io;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::time::Instant;

use super::Transport;

/// One end of an in-memory byte pipe; see [`pair`].
#[derive(Debug)]
pub struct MemoryTransport {
    tx: Sender<Vec<u8>>,
    rx: Receiver<Vec<u8>>,
    pending: VecDeque<u8>,
    name: String,
}

/// Two connected ends.
#[must_use]
pub fn pair() -> (MemoryTransport, MemoryTransport) {
    let (a_tx, b_rx) = mpsc::channel();
    let (b_tx, a_rx) = mpsc::channel();
    (
        MemoryTransport {
            tx: a_tx,
            rx: a_rx,
            pending: VecDeque::new(),
            name: String::from("memory (host end)"),
        },
        MemoryTransport {
            tx: b_tx,
            rx: b_rx,
            pending: VecDeque::new(),
            name: String::from("memory (device end)"),
        },
    )
}

impl MemoryTransport {
    fn take_pending(&mut self, buf: &mut [u8]) -> usize {
        super::take_pending(&mut self.pending, buf)
    }
}

impl Transport for MemoryTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        if bytes.is_empty() {
            return Ok(());
        }
        self.tx
            .send(bytes.to_vec())
            .map_err(|_| io::Error::new(io::ErrorKind::BrokenPipe, "the other end is closed"))
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        loop {
            if !self.pending.is_empty() {
                return Ok(self.take_pending(buf));
            }
            let wait = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(wait) {
                Ok(chunk) => self.pending.extend(chunk),
                Err(RecvTimeoutError::Timeout) => return Ok(0),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "the other end is closed",
                    ))
                }
            }
        }
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        let mut n = self.pending.len();
        self.pending.clear();
        loop {
            match self.rx.try_recv() {
                Ok(chunk) => n += chunk.len(),
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => return Ok(n),
            }
        }
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn soon() -> Instant {
        Instant::now() + Duration::from_millis(20)
    }

    #[test]
    fn bytes_cross_in_order_and_split_over_reads() {
        let (mut a, mut b) = pair();
        a.write_all(&[1, 2, 3]).unwrap();
        a.write_all(&[4, 5]).unwrap();
        let mut buf = [0u8; 2];
        assert_eq!(b.read(&mut buf, soon()).unwrap(), 2);
        assert_eq!(buf, [1, 2]);
        assert_eq!(b.discard_input().unwrap(), 3);
        assert_eq!(b.read(&mut buf, Instant::now()).unwrap(), 0);
    }

    #[test]
    fn closed_end_is_an_error_not_silence() {
        let (mut a, b) = pair();
        drop(b);
        assert_eq!(
            a.write_all(&[1]).unwrap_err().kind(),
            io::ErrorKind::BrokenPipe
        );
        let mut buf = [0u8; 4];
        assert_eq!(
            a.read(&mut buf, soon()).unwrap_err().kind(),
            io::ErrorKind::UnexpectedEof
        );
    }
}
