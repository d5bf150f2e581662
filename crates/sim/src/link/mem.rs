//! An in-process link: the host end is a handle in the same program.
//!
//! ```
//! use roverhat_sim::link::{mem, ByteLink};
//!
//! # fn main() -> std::io::Result<()> {
//! let (mut dev, host) = mem::pair();
//! host.write(b"hi");
//! let mut got = Vec::new();
//! dev.recv(0, &mut got)?;
//! assert_eq!(got, b"hi");
//! dev.send(0, &[0xFF, 0x00])?;
//! assert_eq!(host.read_all(), [0xFF, 0x00]);
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::io;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use super::ByteLink;

#[derive(Debug, Default)]
struct Pipes {
    to_device: VecDeque<u8>,
    to_host: VecDeque<u8>,
    host_attached: bool,
}

fn lock(p: &Mutex<Pipes>) -> MutexGuard<'_, Pipes> {
    p.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The device's end of an in-process pipe.
#[derive(Debug)]
pub struct MemLink {
    pipes: Arc<Mutex<Pipes>>,
}

/// The host's end of an in-process pipe; it may move to another thread.
#[derive(Debug, Clone)]
pub struct MemHost {
    pipes: Arc<Mutex<Pipes>>,
}

/// A connected pair of ends.
#[must_use]
pub fn pair() -> (MemLink, MemHost) {
    let pipes = Arc::new(Mutex::new(Pipes {
        host_attached: true,
        ..Pipes::default()
    }));
    (
        MemLink {
            pipes: Arc::clone(&pipes),
        },
        MemHost { pipes },
    )
}

impl MemHost {
    /// Sends bytes to the device.
    pub fn write(&self, data: &[u8]) {
        lock(&self.pipes).to_device.extend(data);
    }

    /// Takes every byte the device has sent so far.
    #[must_use]
    pub fn read_all(&self) -> Vec<u8> {
        lock(&self.pipes).to_host.drain(..).collect()
    }

    /// Marks the host as gone or back ([`ByteLink::is_connected`]).
    pub fn set_attached(&self, attached: bool) {
        lock(&self.pipes).host_attached = attached;
    }
}

impl ByteLink for MemLink {
    fn recv(&mut self, _now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        out.extend(lock(&self.pipes).to_device.drain(..));
        Ok(())
    }

    fn send(&mut self, _now_us: u64, data: &[u8]) -> io::Result<()> {
        lock(&self.pipes).to_host.extend(data);
        Ok(())
    }

    fn is_connected(&self) -> bool {
        lock(&self.pipes).host_attached
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_ways_across_threads() {
        let (mut dev, host) = pair();
        let h = host.clone();
        std::thread::spawn(move || h.write(&[1, 2, 3]))
            .join()
            .unwrap();
        let mut got = Vec::new();
        dev.recv(5, &mut got).unwrap();
        assert_eq!(got, [1, 2, 3]);
        dev.send(5, &[9]).unwrap();
        assert_eq!(host.read_all(), [9]);
        assert!(host.read_all().is_empty());
        assert!(dev.is_connected());
        host.set_attached(false);
        assert!(!dev.is_connected());
    }
}
