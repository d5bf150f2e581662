//! [`Recorder`]: a client's run, written to an MCAP file as it happens.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde::Serialize;

use crate::client::Rover;
use crate::observe::{AnswerEvent, CommandEvent, Observer};
use crate::reading::Reading;
#[cfg(feature = "sim")]
use crate::sim::{SimHandle, TwinView};
use crate::stats::LinkStats;

use super::schema::{
    self, CommandMessage, LinkMessage, ResponseMessage, TelemetryMessage, CHANNELS,
};
#[cfg(feature = "sim")]
use super::schema::{FrameTransform, PoseInFrame, Time, TwinMessage, ARENA_FRAME, ROVER_FRAME};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The file could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The path given.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// Writing to the file failed (disk full, file system gone).
    #[error("writing {path} failed: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// What a finished recording holds.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordSummary {
    /// Messages written per channel, in the order of
    /// [`CHANNELS`](super::CHANNELS).
    pub messages: BTreeMap<&'static str, u64>,
}

impl RecordSummary {
    /// Messages written on `topic`.
    #[must_use]
    pub fn count(&self, topic: &str) -> u64 {
        self.messages.get(topic).copied().unwrap_or(0)
    }

    /// Messages written on every channel.
    #[must_use]
    pub fn total(&self) -> u64 {
        self.messages.values().sum()
    }
}

type Mcap = mcap::Writer<BufWriter<File>>;

struct Inner {
    path: PathBuf,
    writer: Option<Mcap>,
    /// Channel ids by position in `CHANNELS`, registered on first use.
    channels: [Option<u16>; CHANNELS.len()],
    sequence: [u32; CHANNELS.len()],
    flush_every: Duration,
    last_flush: Instant,
    link_every: Duration,
    last_link: Option<Instant>,
    #[cfg(feature = "sim")]
    twin: Option<SimHandle>,
    error: Option<RecordError>,
}

fn ns(time: SystemTime) -> u64 {
    time.duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl Inner {
    fn fail(&mut self, reason: impl std::fmt::Display) {
        if self.error.is_none() {
            self.error = Some(RecordError::Write {
                path: self.path.clone(),
                reason: reason.to_string(),
            });
        }
        // Nothing more goes to a file that failed once (the writer's drop
        // still tries to end it).
        self.writer = None;
    }

    fn channel(&mut self, index: usize) -> Option<u16> {
        if let Some(Some(id)) = self.channels.get(index) {
            return Some(*id);
        }
        let topic = CHANNELS.get(index)?;
        let (name, schema) = schema::schema(topic)?;
        let writer = self.writer.as_mut()?;
        let registered = writer
            .add_schema(name, "jsonschema", schema.to_string().as_bytes())
            .and_then(|sid| writer.add_channel(sid, topic, "json", &BTreeMap::new()));
        match registered {
            Ok(id) => {
                if let Some(slot) = self.channels.get_mut(index) {
                    *slot = Some(id);
                }
                Some(id)
            }
            Err(e) => {
                self.fail(e);
                None
            }
        }
    }

    fn write(&mut self, topic: &str, log_ns: u64, message: &impl Serialize) {
        let Some(index) = CHANNELS.iter().position(|t| *t == topic) else {
            return;
        };
        let Some(channel_id) = self.channel(index) else {
            return;
        };
        let data = match serde_json::to_vec(message) {
            Ok(d) => d,
            Err(e) => return self.fail(e),
        };
        let sequence = match self.sequence.get_mut(index) {
            Some(s) => {
                *s = s.wrapping_add(1);
                *s
            }
            None => 0,
        };
        let Some(writer) = self.writer.as_mut() else {
            return;
        };
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: log_ns,
            publish_time: log_ns,
        };
        if let Err(e) = writer.write_to_known_channel(&header, &data) {
            return self.fail(e);
        }
        if self.last_flush.elapsed() >= self.flush_every {
            self.flush();
        }
    }

    /// Ends the chunk and hands it to the operating system, so a process
    /// killed after this loses nothing before it.
    fn flush(&mut self) {
        self.last_flush = Instant::now();
        if let Some(w) = self.writer.as_mut() {
            if let Err(e) = w.flush() {
                self.fail(e);
            }
        }
    }

    #[cfg(feature = "sim")]
    fn twin_view(&mut self, view: &TwinView, log_ns: u64) {
        let twin = TwinMessage::new(view);
        let pose = twin.pose();
        let timestamp = Time::from_ns(log_ns);
        self.write(
            schema::POSE,
            log_ns,
            &PoseInFrame {
                timestamp,
                frame_id: ARENA_FRAME.into(),
                pose,
            },
        );
        self.write(
            schema::TF,
            log_ns,
            &FrameTransform {
                timestamp,
                parent_frame_id: ARENA_FRAME.into(),
                child_frame_id: ROVER_FRAME.into(),
                translation: pose.position,
                rotation: pose.orientation,
            },
        );
        self.write(schema::TWIN, log_ns, &twin);
    }

    fn link(&mut self, stats: &LinkStats, log_ns: u64, force: bool) {
        let due = self
            .last_link
            .is_none_or(|t| t.elapsed() >= self.link_every);
        if due || force {
            self.last_link = Some(Instant::now());
            self.write(schema::LINK, log_ns, &LinkMessage::new(stats));
        }
    }

    fn finish(&mut self) -> Result<RecordSummary, RecordError> {
        let mut summary = RecordSummary::default();
        if let Some(mut w) = self.writer.take() {
            match w.finish() {
                Ok(s) => {
                    for (id, channel) in &s.channels {
                        let count = s
                            .stats
                            .as_ref()
                            .and_then(|st| st.channel_message_counts.get(id))
                            .copied()
                            .unwrap_or(0);
                        if let Some(t) = CHANNELS.iter().find(|t| **t == channel.topic) {
                            summary.messages.insert(t, count);
                        }
                    }
                }
                Err(e) => self.fail(e),
            }
            let mut file = w.into_inner();
            if let Err(e) = file.flush() {
                self.fail(e);
            }
        }
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(summary),
        }
    }
}

/// Writes a run to an MCAP file: every command a [`Rover`] sends, every
/// answer, every reading, the link statistics about once a second, and,
/// when it watches a twin, the twin's ground truth. See the
/// [module docs](super).
///
/// A `Recorder` is a cheap handle: clones share one file. Attach one to a
/// client with [`Recorder::attach`]; end the file with
/// [`Recorder::finish`] (dropping the last handle ends it too, without a
/// report of errors).
///
/// Writing never holds up the client: a write that fails stops the
/// recording and the error waits for [`Recorder::finish`] (or
/// [`Recorder::error`]).
#[derive(Clone)]
pub struct Recorder {
    inner: Arc<Mutex<Inner>>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self.lock();
        f.debug_struct("Recorder")
            .field("path", &s.path)
            .field("open", &s.writer.is_some())
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates (or truncates) `path` and writes the MCAP header.
    ///
    /// # Errors
    /// [`RecordError::Create`] when the file cannot be created;
    /// [`RecordError::Write`] when its header cannot be written.
    pub fn create(path: impl AsRef<Path>) -> Result<Recorder, RecordError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| RecordError::Create {
            path: path.clone(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("roverhat ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(super::CHUNK_SIZE))
            .create(BufWriter::new(file))
            .map_err(|e| RecordError::Write {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        Ok(Recorder {
            inner: Arc::new(Mutex::new(Inner {
                path,
                writer: Some(writer),
                channels: [None; CHANNELS.len()],
                sequence: [0; CHANNELS.len()],
                flush_every: super::FLUSH_EVERY,
                last_flush: Instant::now(),
                link_every: Duration::from_secs(1),
                last_link: None,
                #[cfg(feature = "sim")]
                twin: None,
                error: None,
            })),
        })
    }

    /// The same recorder, ending a chunk and flushing it to the file at
    /// least every `interval` (default 1 s): a process killed outright
    /// loses at most that much.
    #[must_use]
    pub fn flush_interval(self, interval: Duration) -> Recorder {
        self.lock().flush_every = interval;
        self
    }

    /// The same recorder, also writing the ground truth of `twin`
    /// (`/roverhat/pose`, `/tf`, `/roverhat/twin`) with every reading.
    #[cfg(feature = "sim")]
    #[must_use]
    pub fn track_twin(self, twin: SimHandle) -> Recorder {
        self.lock().twin = Some(twin);
        self
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Attaches a handle of this recorder to `rover` as its observer.
    pub fn attach(&self, rover: &mut Rover) {
        rover.set_observer(self.clone());
    }

    /// The file being written.
    #[must_use]
    pub fn path(&self) -> PathBuf {
        self.lock().path.clone()
    }

    /// Writes one reading (the observer does this for the client's own).
    pub fn record_reading(&self, reading: &Reading) {
        let mut s = self.lock();
        let log_ns = ns(reading.time);
        #[cfg(feature = "sim")]
        let view = s.twin.as_ref().map(SimHandle::view);
        #[cfg(feature = "sim")]
        let twin_t_us = view.as_ref().map(|v| v.t_us);
        #[cfg(not(feature = "sim"))]
        let twin_t_us = None;
        s.write(
            schema::TELEMETRY,
            log_ns,
            &TelemetryMessage::new(reading, twin_t_us),
        );
        #[cfg(feature = "sim")]
        if let Some(v) = view {
            s.twin_view(&v, log_ns);
        }
    }

    /// Writes the twin's state `view` as received now.
    #[cfg(feature = "sim")]
    pub fn record_twin(&self, view: &TwinView) {
        self.lock().twin_view(view, ns(SystemTime::now()));
    }

    /// Writes the link statistics `stats` now.
    pub fn record_link(&self, stats: &LinkStats) {
        self.lock().link(stats, ns(SystemTime::now()), true);
    }

    /// Writes `stats` if a second has passed since the link statistics
    /// were last written (answers write them the same way), for links
    /// where readings come without commands (BLE).
    pub fn record_link_if_due(&self, stats: &LinkStats) {
        self.lock().link(stats, ns(SystemTime::now()), false);
    }

    /// Ends the current chunk and flushes it to the file.
    pub fn flush(&self) {
        self.lock().flush();
    }

    /// The first write error, if any (the recording stopped there).
    #[must_use]
    pub fn error(&self) -> Option<String> {
        self.lock().error.as_ref().map(ToString::to_string)
    }

    /// Writes the summary and footer and closes the file. Later writes
    /// through any handle are dropped.
    ///
    /// # Errors
    /// The first error met while recording or finishing.
    pub fn finish(&self) -> Result<RecordSummary, RecordError> {
        self.lock().finish()
    }
}

impl Observer for Recorder {
    fn command(&mut self, e: &CommandEvent<'_>) {
        self.lock().write(
            schema::COMMAND,
            ns(e.time),
            &CommandMessage::new(e.id, e.mailbox, e.attempt),
        );
    }

    fn answer(&mut self, e: &AnswerEvent<'_>) {
        let mut s = self.lock();
        let log_ns = ns(e.time);
        s.write(
            schema::RESPONSE,
            log_ns,
            &ResponseMessage {
                id: e.id.value(),
                answered: e.code.is_some(),
                code: e.code.map(|c| c.value()),
                code_name: e.code.map(|c| c.name().to_owned()),
                latency_ms: e.latency.as_secs_f64() * 1000.0,
                attempts: e.attempt,
            },
        );
        s.link(e.stats, log_ns, false);
    }

    fn reading(&mut self, reading: &Reading) {
        self.record_reading(reading);
    }
}
