//! Whether another program holds a serial port, asked before the port is
//! opened for real.
//!
//! A program that owns a port (`rover watch`, screen, minicom, a getty)
//! normally holds it exclusively: `TIOCEXCL`, which makes a second
//! `open(2)` fail with `EBUSY`, and an exclusive `flock(2)`. Opening the
//! port through `serialport` to find out is harmful: when its lock fails it
//! closes the port again and on the way clears the holder's `TIOCEXCL`,
//! and it reports both failures as "no device". So the transport first
//! opens the path itself, without becoming its controlling terminal and
//! without waiting for a carrier, and tries the same lock without
//! touching `TIOCEXCL`; the probe's descriptor is closed before the real
//! open.
//!
//! On Linux the holder is named from `/proc/*/fd` when this user may read
//! it. Other systems get "in use" without a name.

use std::io;
use std::path::Path;

/// What the probe found.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Probe {
    /// Nothing else holds the port (or the probe could not tell).
    Free,
    /// Another program holds it; its pid and name when known.
    Busy(Option<String>),
    /// The path does not exist.
    Missing,
}

/// Probes `path` before it is opened.
pub(crate) fn probe(path: &str) -> Probe {
    if !Path::new(path).exists() {
        return Probe::Missing;
    }
    match open_quietly(path) {
        Ok(file) => match file.try_lock() {
            Ok(()) => {
                let _ = file.unlock();
                Probe::Free
            }
            Err(std::fs::TryLockError::WouldBlock) => Probe::Busy(holder(path)),
            Err(std::fs::TryLockError::Error(_)) => Probe::Free,
        },
        Err(e) if e.raw_os_error() == Some(EBUSY) => Probe::Busy(holder(path)),
        // Permission and other errors: the real open reports them.
        Err(_) => Probe::Free,
    }
}

#[cfg(target_os = "linux")]
const EBUSY: i32 = 16;
#[cfg(not(target_os = "linux"))]
const EBUSY: i32 = 16; // the same number on the BSDs and macOS

#[cfg(unix)]
fn open_quietly(path: &str) -> io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)
}

#[cfg(not(unix))]
fn open_quietly(path: &str) -> io::Result<std::fs::File> {
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
}

/// The first other process with `path` open, as "pid N (name)".
#[cfg(target_os = "linux")]
pub(crate) fn holder(path: &str) -> Option<String> {
    let target = std::fs::canonicalize(path).ok()?;
    let me = std::process::id();
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == me {
            continue;
        }
        let Ok(fds) = std::fs::read_dir(entry.path().join("fd")) else {
            continue;
        };
        let holds = fds
            .flatten()
            .any(|fd| std::fs::read_link(fd.path()).is_ok_and(|l| l == target));
        if holds {
            let name = std::fs::read_to_string(entry.path().join("comm")).unwrap_or_default();
            return Some(format!("pid {pid} ({})", name.trim()));
        }
    }
    None
}

#[cfg(not(target_os = "linux"))]
pub(crate) fn holder(_path: &str) -> Option<String> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_path_is_missing() {
        assert_eq!(probe("/dev/roverhat-does-not-exist"), Probe::Missing);
    }

    #[test]
    fn a_locked_file_is_busy_and_names_its_holder_only_if_another_process() {
        let dir = std::env::temp_dir().join(format!("roverhat-busy-{}", std::process::id()));
        std::fs::write(&dir, b"").unwrap();
        let path = dir.to_str().unwrap();
        assert_eq!(probe(path), Probe::Free);
        let held = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .unwrap();
        held.lock().unwrap();
        // Held by this very process: busy, but not named (it is us).
        assert_eq!(probe(path), Probe::Busy(None));
        drop(held);
        assert_eq!(probe(path), Probe::Free);
        std::fs::remove_file(path).unwrap();
    }
}
