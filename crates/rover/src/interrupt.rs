//! Ctrl-C, SIGTERM and SIGHUP as a flag, so long-running subcommands
//! (`watch`, `ping`, `demo`, `dashboard`, `teleop`) stop between two
//! commands, put the board back as they found it (motors stopped first),
//! print their summary and exit 0. SIGHUP is the signal of a closed
//! terminal window or a dropped SSH session.
//!
//! The handlers are installed on first use by [`install`]. A second Ctrl-C
//! while the first is being handled ends the process at once with status
//! 130, for a link that hangs.
//!
//! ```
//! // Without a signal the flag stays down.
//! roverhat_cli::interrupt::install();
//! assert!(!roverhat_cli::interrupt::requested());
//! ```

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// Exit status of a second Ctrl-C (128 + SIGINT).
pub const FORCED_EXIT_STATUS: i32 = 130;

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// Installs the handlers (once per process). If the system refuses, the
/// default behaviour stays: Ctrl-C ends the process.
pub fn install() {
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        // Registered first, so it sees the flag before this signal sets it.
        let _ = signal_hook::flag::register_conditional_shutdown(
            SIGINT,
            FORCED_EXIT_STATUS,
            Arc::clone(&flag),
        );
        let _ = signal_hook::flag::register(SIGINT, Arc::clone(&flag));
        let _ = signal_hook::flag::register(SIGTERM, Arc::clone(&flag));
        let _ = signal_hook::flag::register(SIGHUP, Arc::clone(&flag));
        flag
    });
}

/// Whether Ctrl-C, SIGTERM or SIGHUP arrived since [`install`].
#[must_use]
pub fn requested() -> bool {
    FLAG.get().is_some_and(|f| f.load(Ordering::Relaxed))
}
