//! Runs recorded to MCAP files, and read back (cargo feature `mcap`, on by
//! default).
//!
//! [MCAP](https://mcap.dev) is the log format of Foxglove and the ROS 2
//! tooling. A [`Recorder`] attached to a [`Rover`](crate::Rover) writes
//! every command attempt, every answer and every reading the client hands
//! out, the link statistics about once a second, and, when it tracks the
//! in-process twin, the twin's ground truth. A [`Recording`] reads such a
//! file back as the SDK's types ([`Event`]).
//!
//! # Channels
//!
//! | topic | schema | one message per |
//! |---|---|---|
//! | `/roverhat/telemetry` | `roverhat.Telemetry` | reading: `accel_mps2` (3), `gyro_rad_s` (3), `tof_m` (`null` with MODI off), `currents_a` (4), `raw`, `source`, `twin_t_us` |
//! | `/roverhat/command` | `roverhat.Command` | attempt sent: `id`, `name`, `attempt`, `params` (decoded), `mailbox` (20 bytes) |
//! | `/roverhat/response` | `roverhat.Response` | attempt ended: `id`, `answered`, `code`, `code_name`, `latency_ms`, `attempts` |
//! | `/roverhat/link` | `roverhat.LinkStats` | second or so: the [`LinkStats`](crate::LinkStats) counters, loss, latency p50/p99 |
//! | `/roverhat/pose` | `foxglove.PoseInFrame` | twin reading: the true pose in frame `arena` |
//! | `/tf` | `foxglove.FrameTransform` | twin reading: `arena` to `rover` |
//! | `/roverhat/twin` | `roverhat.Twin` | twin reading: virtual time `t_us`, true throttles, currents, speeds, TOF distance, BLE role and state, LEDs |
//!
//! Messages are JSON (message encoding `json`), each channel with a JSON
//! Schema (schema encoding `jsonschema`), so Foxglove plots any field
//! without a plugin and its 3D panel draws the path from `/tf`.
//!
//! Log time (and publish time) is the host's receive time, ns since the
//! Unix epoch. The twin's virtual time is inside the messages
//! (`twin_t_us`, `t_us`).
//!
//! # Chunks and crashes
//!
//! Chunks are written uncompressed. The MCAP crate's compressors (zstd,
//! lz4) are C libraries; leaving them out keeps the build pure Rust, and
//! a recording is small (a 20 Hz run is a few kB a second of JSON). Every
//! reader, Foxglove and the Python `mcap` package included, reads
//! uncompressed chunks. A chunk ends and is flushed to the file at least
//! once a second ([`Recorder::flush_interval`]), so a recorder killed
//! outright leaves a file whose complete chunks [`Recording`] (and `rover
//! replay`) still reads; [`Recording::truncated`] says it was cut short.
//! [`Recorder::finish`] (or dropping the last handle) writes the summary
//! and footer.
//!
//! ```
//! use roverhat::record::{Event, Recorder, Recording};
//! use roverhat::testing::FakeDevice;
//! use roverhat::{Rover, Switch};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let path = std::env::temp_dir().join(format!("roverhat-doc-{}.mcap", std::process::id()));
//! let device = FakeDevice::new();
//! let mut rover = Rover::new(device.transport());
//! let recorder = Recorder::create(&path)?;
//! recorder.attach(&mut rover);
//! rover.set_telemetry(Switch::On)?;
//! let seen = rover.read_sensors()?;
//! let summary = recorder.finish()?;
//! assert_eq!(summary.count("/roverhat/command"), 2);
//!
//! let run = Recording::open(&path)?;
//! assert_eq!(run.readings().next().map(|r| r.raw), Some(seen.raw));
//! assert!(run.truncated().is_none());
//! assert!(matches!(run.entries()[0].event, Event::Command { attempt: 1, .. }));
//! # std::fs::remove_file(&path)?;
//! # Ok(())
//! # }
//! ```

use std::time::Duration;

mod reader;
pub mod schema;
mod writer;

pub use reader::{Entry, Event, ReadError, Recording};
pub use schema::{
    ARENA_FRAME, CHANNELS, COMMAND, LINK, POSE, RESPONSE, ROVER_FRAME, TELEMETRY, TF, TWIN,
};
pub use writer::{RecordError, RecordSummary, Recorder};

/// Target size of a chunk before it is closed, bytes.
pub const CHUNK_SIZE: u64 = 256 * 1024;

/// Longest time between two flushes by default.
pub const FLUSH_EVERY: Duration = Duration::from_secs(1);
