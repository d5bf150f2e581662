//! Watching a [`Rover`] at work: an [`Observer`] sees every command the
//! client sends, every answer (or its absence), and every reading it hands
//! out, as it happens.
//!
//! The client calls its observer at three points:
//!
//! - [`Observer::command`] just before an attempt goes out (retries and
//!   the NOPs that check a board is back after a reset included), with the
//!   mailbox bytes sent;
//! - [`Observer::answer`] when that attempt ends: the response code and
//!   round-trip time, or `None` for an attempt that timed out, with the
//!   link statistics so far;
//! - [`Observer::reading`] for each sensor reading the client hands out:
//!   the block of a UART answer while telemetry is on, or a BLE pair.
//!   Blank blocks (telemetry off, D14) are not readings and are not shown.
//!
//! The [`record`](crate::record) module's `Recorder` is an observer that
//! writes all of it to an MCAP file. An observer runs on the client's own
//! thread between two I/O calls, so it should be quick.
//!
//! ```
//! use std::sync::{Arc, Mutex};
//! use roverhat::observe::{AnswerEvent, CommandEvent, Observer};
//! use roverhat::testing::FakeDevice;
//! use roverhat::{CommandId, Rover};
//!
//! #[derive(Clone, Default)]
//! struct Log(Arc<Mutex<Vec<String>>>);
//!
//! impl Observer for Log {
//!     fn command(&mut self, e: &CommandEvent<'_>) {
//!         self.0.lock().unwrap().push(format!("sent {}", e.id.name()));
//!     }
//!     fn answer(&mut self, e: &AnswerEvent<'_>) {
//!         let code = e.code.map_or("none", |c| c.name());
//!         self.0.lock().unwrap().push(format!("answer {code}"));
//!     }
//! }
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let device = FakeDevice::new();
//! let mut rover = Rover::new(device.transport());
//! let log = Log::default();
//! rover.set_observer(log.clone());
//! rover.kill()?;
//! assert_eq!(*log.0.lock().unwrap(), ["sent Kill All Motors", "answer SUCCESS"]);
//! # Ok(())
//! # }
//! ```

use std::time::{Duration, Instant, SystemTime};

use roverhat_protocol::command::Mailbox;
use roverhat_protocol::{CommandId, ResponseCode};

use crate::client::Rover;
use crate::reading::Reading;
use crate::stats::LinkStats;

/// One attempt about to be sent.
#[derive(Debug, Clone, Copy)]
#[non_exhaustive]
pub struct CommandEvent<'a> {
    /// The command id.
    pub id: CommandId,
    /// The parameters as sent.
    pub mailbox: &'a Mailbox,
    /// Which attempt of this command it is, from 1.
    pub attempt: u32,
    /// When it was sent (monotonic clock).
    pub at: Instant,
    /// When it was sent (wall clock).
    pub time: SystemTime,
}

/// How one attempt ended.
#[derive(Debug, Clone, Copy)]
#[non_exhaustive]
pub struct AnswerEvent<'a> {
    /// The command id answered (or not).
    pub id: CommandId,
    /// The response code, `None` when no matching answer came in time.
    pub code: Option<ResponseCode>,
    /// Which attempt of the command it was, from 1.
    pub attempt: u32,
    /// Round-trip time of an answered attempt; the time waited otherwise.
    pub latency: Duration,
    /// When the attempt ended (wall clock).
    pub time: SystemTime,
    /// The link statistics after this attempt.
    pub stats: &'a LinkStats,
}

/// Something that watches a client; see the [module docs](self). Every
/// method does nothing by default.
pub trait Observer: Send {
    /// An attempt is about to go out.
    fn command(&mut self, event: &CommandEvent<'_>) {
        let _ = event;
    }

    /// An attempt ended.
    fn answer(&mut self, event: &AnswerEvent<'_>) {
        let _ = event;
    }

    /// The client hands out a reading.
    fn reading(&mut self, reading: &Reading) {
        let _ = reading;
    }
}

impl Rover {
    /// Attaches `observer`, replacing any other.
    pub fn set_observer(&mut self, observer: impl Observer + 'static) {
        self.observer = Some(Box::new(observer));
    }

    /// Detaches the observer and returns it.
    pub fn take_observer(&mut self) -> Option<Box<dyn Observer>> {
        self.observer.take()
    }

    /// Shows `reading` to the observer, unless it is blank (D14).
    pub(crate) fn observe_reading(&mut self, reading: &Reading) {
        if let Some(o) = &mut self.observer {
            if !reading.is_blank() {
                o.reading(reading);
            }
        }
    }
}
