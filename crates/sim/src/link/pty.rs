//! A pseudo-terminal that host programs open as the board's serial port.
//!
//! The twin holds the master side; the slave side (`/dev/pts/N`) is what a
//! host opens, with any serial library, exactly as it would open
//! `/dev/ttyAMA0` on a Raspberry Pi. The slave is put in raw mode
//! (`cfmakeraw`): no echo, no line editing, no signals, no CR/LF
//! translation, no XON/XOFF, 8 data bits. All 256 byte values pass
//! unchanged in both directions. Baud-rate settings on the slave have no
//! effect on timing; wrap the link in a [`BaudLink`](super::baud::BaudLink)
//! for that.
//!
//! The twin keeps a descriptor of the slave open itself, so the terminal
//! stays valid while no host has it open, and hosts may come and go. Bytes
//! the device sends while no host is attached wait in the terminal's input
//! buffer (a few KiB) for the next host, as they would in a real UART's
//! FIFO; host libraries usually clear input on open.
//!
//! An optional symlink gives the slave a stable name (`--pty-link
//! /tmp/rover`); it is removed when the link is dropped.

use std::fs::{File, OpenOptions};
use std::io::{self, Read};
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::poll::{PollFd, PollFlags};
use nix::pty::{grantpt, posix_openpt, ptsname_r, unlockpt, PtyMaster};
use nix::sys::termios::{self, BaudRate, SetArg};

use super::{ByteLink, Pending};

/// The device's end of a pseudo-terminal.
#[derive(Debug)]
pub struct PtyLink {
    master: PtyMaster,
    _slave: File,
    slave_path: PathBuf,
    symlink: Option<PathBuf>,
    pending: Pending,
}

fn nix_err(e: nix::Error) -> io::Error {
    io::Error::from(e)
}

impl PtyLink {
    /// Opens a new pseudo-terminal in raw mode. With `symlink`, also makes
    /// that path a symbolic link to the slave device (replacing a stale
    /// symlink left there, but never a regular file or directory).
    ///
    /// # Errors
    /// The system's error if no terminal can be had, or
    /// [`io::ErrorKind::AlreadyExists`] if `symlink` names something that
    /// is not a symlink, or a symlink to a pseudo-terminal that is still
    /// open (another twin serves that path).
    pub fn open(symlink: Option<&Path>) -> io::Result<PtyLink> {
        let master = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).map_err(nix_err)?;
        grantpt(&master).map_err(nix_err)?;
        unlockpt(&master).map_err(nix_err)?;
        let slave_path = PathBuf::from(ptsname_r(&master).map_err(nix_err)?);
        let flags = fcntl(&master, FcntlArg::F_GETFL).map_err(nix_err)?;
        let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
        fcntl(&master, FcntlArg::F_SETFL(flags)).map_err(nix_err)?;

        let slave = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NOCTTY | nix::libc::O_NONBLOCK)
            .open(&slave_path)?;
        let mut tio = termios::tcgetattr(&slave).map_err(nix_err)?;
        termios::cfmakeraw(&mut tio);
        termios::cfsetspeed(&mut tio, BaudRate::B115200).map_err(nix_err)?;
        termios::tcsetattr(&slave, SetArg::TCSANOW, &tio).map_err(nix_err)?;

        let mut link = PtyLink {
            master,
            _slave: slave,
            slave_path,
            symlink: None,
            pending: Pending::default(),
        };
        if let Some(path) = symlink {
            link.make_symlink(path)?;
        }
        Ok(link)
    }

    fn make_symlink(&mut self, path: &Path) -> io::Result<()> {
        match std::fs::symlink_metadata(path) {
            // A link to a live pseudo-terminal is another twin's: taking it
            // over would strand that twin (and its exit would delete ours).
            // A dangling one was left by a twin that died: replace it.
            Ok(meta) if meta.file_type().is_symlink() => {
                if std::fs::metadata(path).is_ok() {
                    let target = std::fs::read_link(path).unwrap_or_default();
                    return Err(io::Error::new(
                        io::ErrorKind::AlreadyExists,
                        format!(
                            "{} is already served (it links to {}, which is open): stop \
                             that twin or choose another path",
                            path.display(),
                            target.display()
                        ),
                    ));
                }
                std::fs::remove_file(path)?;
            }
            Ok(_) => {
                return Err(io::Error::new(
                    io::ErrorKind::AlreadyExists,
                    format!("{} exists and is not a symlink", path.display()),
                ))
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        std::os::unix::fs::symlink(&self.slave_path, path)?;
        self.symlink = Some(path.to_path_buf());
        Ok(())
    }

    /// The slave device a host opens, e.g. `/dev/pts/3`.
    #[must_use]
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// The symlink to the slave, if one was made.
    #[must_use]
    pub fn symlink(&self) -> Option<&Path> {
        self.symlink.as_deref()
    }

    /// Output bytes dropped because no host read them in time.
    #[must_use]
    pub fn dropped_output(&self) -> u64 {
        self.pending.dropped()
    }
}

impl Drop for PtyLink {
    fn drop(&mut self) {
        if let Some(link) = self.symlink.take() {
            // Only remove it if it is still ours.
            if std::fs::read_link(&link).is_ok_and(|t| t == self.slave_path) {
                let _ = std::fs::remove_file(&link);
            }
        }
    }
}

impl ByteLink for PtyLink {
    fn recv(&mut self, _now_us: u64, out: &mut Vec<u8>) -> io::Result<()> {
        let mut buf = [0u8; 1024];
        loop {
            match (&self.master).read(&mut buf) {
                Ok(0) => return Ok(()),
                Ok(n) => out.extend_from_slice(buf.get(..n).unwrap_or_default()),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                // EIO: no slave open anywhere (cannot happen while we hold
                // one, but harmless if it does).
                Err(e) if e.raw_os_error() == Some(nix::libc::EIO) => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }

    fn send(&mut self, now_us: u64, data: &[u8]) -> io::Result<()> {
        self.pending.push(data);
        self.poll(now_us)
    }

    fn poll(&mut self, _now_us: u64) -> io::Result<()> {
        match self.pending.flush_to(&mut &self.master) {
            Err(e) if e.raw_os_error() == Some(nix::libc::EIO) => {
                self.pending.clear();
                Ok(())
            }
            r => r,
        }
    }

    fn wait_readable(&self, timeout: Duration) -> io::Result<()> {
        let mut fds = [PollFd::new(self.master.as_fd(), PollFlags::POLLIN)];
        super::wait_fds(&mut fds, timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::time::Instant;

    /// Opens the slave as a host would: plain file I/O, nonblocking so the
    /// test can bound its time.
    fn open_host(path: &Path) -> File {
        OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NOCTTY | nix::libc::O_NONBLOCK)
            .open(path)
            .unwrap()
    }

    fn host_read(f: &mut File, want: usize) -> Vec<u8> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        let mut buf = [0u8; 512];
        while got.len() < want && Instant::now() < deadline {
            match f.read(&mut buf) {
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => panic!("{e}"),
            }
        }
        got
    }

    fn device_read(link: &mut PtyLink, want: usize) -> Vec<u8> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        while got.len() < want && Instant::now() < deadline {
            link.recv(0, &mut got).unwrap();
            if got.len() < want {
                link.wait_readable(Duration::from_millis(10)).unwrap();
            }
        }
        got
    }

    #[test]
    fn all_byte_values_pass_both_ways() {
        let mut link = PtyLink::open(None).unwrap();
        let mut host = open_host(link.slave_path());
        let all: Vec<u8> = (0..=255).collect();
        // Twice over, so CR, LF, ^C, ^S, ^Q, ^D and 0xFF all appear in
        // different neighbourhoods.
        let stream: Vec<u8> = all.iter().chain(all.iter().rev()).copied().collect();

        host.write_all(&stream).unwrap();
        assert_eq!(device_read(&mut link, stream.len()), stream);

        link.send(0, &stream).unwrap();
        assert_eq!(host_read(&mut host, stream.len()), stream);
        // No echo came back to the device.
        let mut extra = Vec::new();
        link.recv(0, &mut extra).unwrap();
        assert!(extra.is_empty());
    }

    #[test]
    fn hosts_can_come_and_go() {
        let mut link = PtyLink::open(None).unwrap();
        for round in 0..3u8 {
            let mut host = open_host(link.slave_path());
            host.write_all(&[round, b'\r', b'\n']).unwrap();
            assert_eq!(device_read(&mut link, 3), [round, b'\r', b'\n']);
            link.send(0, &[0x11, 0x13, round]).unwrap();
            assert_eq!(host_read(&mut host, 3), [0x11, 0x13, round]);
        }
    }

    #[test]
    fn symlink_made_and_removed() {
        let dir = std::env::temp_dir().join(format!("roverhat-pty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rover");
        // A stale symlink is replaced.
        let _ = std::fs::remove_file(&path);
        std::os::unix::fs::symlink("/nonexistent", &path).unwrap();
        let link = PtyLink::open(Some(&path)).unwrap();
        assert_eq!(std::fs::read_link(&path).unwrap(), link.slave_path());
        assert_eq!(link.symlink(), Some(path.as_path()));
        let mut host = open_host(&path);
        host.write_all(b"x").unwrap();
        drop(host);
        // A second twin on the same path is refused, and the first keeps it.
        let e = PtyLink::open(Some(&path)).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::AlreadyExists);
        assert!(e.to_string().contains("already served"), "{e}");
        assert_eq!(std::fs::read_link(&path).unwrap(), link.slave_path());
        drop(link);
        assert!(std::fs::symlink_metadata(&path).is_err());
        // A regular file is never replaced.
        std::fs::write(&path, b"keep").unwrap();
        let e = PtyLink::open(Some(&path)).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::AlreadyExists);
        assert_eq!(std::fs::read(&path).unwrap(), b"keep");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
