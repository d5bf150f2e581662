//! Clean shutdown on SIGINT and SIGTERM.
//!
//! [`Shutdown::install`] makes SIGINT (Ctrl-C) and SIGTERM set a flag
//! instead of killing the process; the serve loop polls
//! [`Shutdown::requested`] and returns, so destructors run: the pty
//! symlink is removed, the trace is flushed. A second SIGINT while the
//! first is still being handled exits at once with status 130, for a loop
//! that is stuck.
//!
//! ```
//! use roverhat_sim::signal::Shutdown;
//!
//! let s = Shutdown::new(); // not tied to signals
//! assert!(!s.requested());
//! s.request();
//! assert!(s.requested());
//! ```

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use signal_hook::consts::{SIGINT, SIGTERM};

/// Exit status of a second Ctrl-C (128 + SIGINT).
pub const FORCED_EXIT_STATUS: i32 = 130;

/// A shared "please stop" flag.
#[derive(Debug, Clone, Default)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
}

impl Shutdown {
    /// A flag that only [`Shutdown::request`] sets.
    #[must_use]
    pub fn new() -> Shutdown {
        Shutdown::default()
    }

    /// A flag that SIGINT and SIGTERM set (see the module docs).
    ///
    /// # Errors
    /// The system's error if the handlers cannot be installed.
    pub fn install() -> io::Result<Shutdown> {
        let s = Shutdown::new();
        // Registered first, so it sees the flag before this signal sets it:
        // it exits only when an earlier signal already did.
        signal_hook::flag::register_conditional_shutdown(
            SIGINT,
            FORCED_EXIT_STATUS,
            Arc::clone(&s.flag),
        )?;
        signal_hook::flag::register(SIGINT, Arc::clone(&s.flag))?;
        signal_hook::flag::register(SIGTERM, Arc::clone(&s.flag))?;
        Ok(s)
    }

    /// Whether a stop was asked for.
    #[must_use]
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// Asks for a stop.
    pub fn request(&self) {
        self.flag.store(true, Ordering::Relaxed);
    }

    /// The flag itself, to share with other code.
    #[must_use]
    pub fn flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.flag)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigterm_sets_the_flag() {
        let s = Shutdown::install().unwrap();
        assert!(!s.requested());
        signal_hook::low_level::raise(SIGTERM).unwrap();
        // Handlers run synchronously on raise in a single thread, but allow
        // for delivery to another thread of the test harness.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while !s.requested() && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert!(s.requested());
        let other = s.clone();
        assert!(other.requested());
        assert!(s.flag().load(Ordering::Relaxed));
    }
}
