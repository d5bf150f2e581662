//! [`Recording`]: a recorded run read back as the SDK's types.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mcap::read::Options;
use roverhat_protocol::command::Mailbox;
use roverhat_protocol::{CommandId, ResponseCode};
use serde::de::DeserializeOwned;

use crate::reading::Reading;

use super::schema::{
    self, CommandMessage, FrameTransform, LinkMessage, PoseInFrame, ResponseMessage,
    TelemetryMessage, TwinMessage, CHANNELS,
};

/// Why a file could not be read as a recording.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be read at all.
    #[error("cannot read {path}: {reason}")]
    Io {
        /// The path given.
        path: PathBuf,
        /// What the system said.
        reason: String,
    },
    /// The file is empty.
    #[error("the file is empty: not an MCAP recording")]
    Empty,
    /// The file does not start with the MCAP magic bytes.
    #[error("not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap,
    /// The file starts as MCAP but not one message could be read from it
    /// (cut off before its first chunk, or damaged).
    #[error("no message could be read: {reason}")]
    Damaged {
        /// What the MCAP reader said.
        reason: String,
    },
    /// A valid MCAP file without any of the channels a recording has.
    #[error(
        "an MCAP file, but not a roverhat recording: none of its channels ({}) is one of ours (/roverhat/telemetry, /roverhat/command, ...)",
        if channels.is_empty() { String::from("none") } else { channels.join(", ") }
    )]
    Foreign {
        /// The channels it has.
        channels: Vec<String>,
    },
    /// A message on one of our channels does not parse.
    #[error("message {sequence} on {topic} does not parse: {reason}")]
    BadMessage {
        /// The channel.
        topic: String,
        /// The message's sequence number.
        sequence: u32,
        /// What the parser said.
        reason: String,
    },
}

/// One message of a recording, as the SDK's types.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Event {
    /// A sensor reading (`/roverhat/telemetry`). Its
    /// [`time`](Reading::time) is the log time; its [`at`](Reading::at)
    /// keeps the spacing of the log times from the moment the file was
    /// read.
    Reading {
        /// The reading.
        reading: Reading,
        /// The twin's virtual time, µs, on twin runs.
        twin_t_us: Option<u64>,
    },
    /// One attempt of a command (`/roverhat/command`).
    Command {
        /// The command id.
        id: CommandId,
        /// The parameters as sent.
        mailbox: Mailbox,
        /// Which attempt, from 1.
        attempt: u32,
    },
    /// How an attempt ended (`/roverhat/response`).
    Response {
        /// The command id.
        id: CommandId,
        /// The response code; `None` when no answer came in time.
        code: Option<ResponseCode>,
        /// Round-trip time (time waited when unanswered).
        latency: Duration,
        /// Attempts so far.
        attempts: u32,
    },
    /// Link statistics (`/roverhat/link`).
    Link(LinkMessage),
    /// The twin's pose (`/roverhat/pose`).
    Pose(PoseInFrame),
    /// The twin's pose as a transform (`/tf`).
    Transform(FrameTransform),
    /// The twin's true state (`/roverhat/twin`).
    Twin(TwinMessage),
}

/// One message with its channel and log time.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// The channel's topic (one of [`CHANNELS`]).
    pub topic: &'static str,
    /// The message's sequence number on its channel.
    pub sequence: u32,
    /// When the host received it, ns since the Unix epoch.
    pub log_time_ns: u64,
    /// The message.
    pub event: Event,
}

impl Entry {
    /// The log time as a wall-clock time.
    #[must_use]
    pub fn time(&self) -> SystemTime {
        UNIX_EPOCH + Duration::from_nanos(self.log_time_ns)
    }
}

/// A recording read back: its messages in file order.
///
/// A file cut short (a recorder killed outright) reads up to its last
/// complete chunk; [`Recording::truncated`] then says why it ends there.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    entries: Vec<Entry>,
    foreign: BTreeMap<String, u64>,
    truncated: Option<String>,
}

fn parse<T: DeserializeOwned>(topic: &str, sequence: u32, data: &[u8]) -> Result<T, ReadError> {
    serde_json::from_slice(data).map_err(|e| ReadError::BadMessage {
        topic: topic.into(),
        sequence,
        reason: e.to_string(),
    })
}

impl Recording {
    /// Reads the recording at `path`.
    ///
    /// # Errors
    /// [`ReadError`]: the file cannot be read, is not MCAP, holds no
    /// message, is not a roverhat recording, or one of its messages does
    /// not parse.
    pub fn open(path: impl AsRef<Path>) -> Result<Recording, ReadError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| ReadError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Recording::from_bytes(&bytes)
    }

    /// Reads a recording from the bytes of a file.
    ///
    /// # Errors
    /// As [`Recording::open`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Recording, ReadError> {
        if bytes.is_empty() {
            return Err(ReadError::Empty);
        }
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(ReadError::NotMcap);
        }
        // Only whole, consistent records go to the MCAP reader (see
        // `sound_records`); what follows is the part a crash cut off.
        let (data, damage, compressed) = sound_records(bytes);
        let stream = mcap::MessageStream::new_with_options(&data, Options::IgnoreEndMagic.into())
            .map_err(|e| ReadError::Damaged {
            reason: e.to_string(),
        })?;
        let mut entries = Vec::new();
        let mut foreign: BTreeMap<String, u64> = BTreeMap::new();
        let mut truncated = damage;
        let opened = Instant::now();
        let mut first_ns: Option<u64> = None;
        for message in stream {
            let message = match message {
                Ok(m) => m,
                Err(e) => {
                    truncated.get_or_insert_with(|| e.to_string());
                    break;
                }
            };
            let ours = CHANNELS
                .iter()
                .copied()
                .find(|t| *t == message.channel.topic)
                .filter(|_| message.channel.message_encoding == "json");
            let Some(topic) = ours else {
                *foreign.entry(message.channel.topic.clone()).or_default() += 1;
                continue;
            };
            let seq = message.sequence;
            let data: &[u8] = &message.data;
            let log_ns = message.log_time;
            let event = match topic {
                schema::TELEMETRY => {
                    let m: TelemetryMessage = parse(topic, seq, data)?;
                    let first = *first_ns.get_or_insert(log_ns);
                    let offset = Duration::from_nanos(log_ns.saturating_sub(first));
                    Event::Reading {
                        reading: Reading {
                            raw: m.block(),
                            at: opened.checked_add(offset).unwrap_or(opened),
                            time: UNIX_EPOCH + Duration::from_nanos(log_ns),
                            source: m.source(),
                        },
                        twin_t_us: m.twin_t_us,
                    }
                }
                schema::COMMAND => {
                    let m: CommandMessage = parse(topic, seq, data)?;
                    Event::Command {
                        id: CommandId::from(m.id),
                        mailbox: m.mailbox(),
                        attempt: m.attempt,
                    }
                }
                schema::RESPONSE => {
                    let m: ResponseMessage = parse(topic, seq, data)?;
                    let latency = if m.latency_ms.is_finite() && m.latency_ms >= 0.0 {
                        Duration::try_from_secs_f64(m.latency_ms / 1000.0).unwrap_or(Duration::MAX)
                    } else {
                        Duration::ZERO
                    };
                    Event::Response {
                        id: CommandId::from(m.id),
                        code: m.code(),
                        latency,
                        attempts: m.attempts,
                    }
                }
                schema::LINK => Event::Link(parse(topic, seq, data)?),
                schema::POSE => Event::Pose(parse(topic, seq, data)?),
                schema::TF => Event::Transform(parse(topic, seq, data)?),
                _ => Event::Twin(parse(topic, seq, data)?),
            };
            entries.push(Entry {
                topic,
                sequence: seq,
                log_time_ns: log_ns,
                event,
            });
        }
        if entries.is_empty() {
            if !foreign.is_empty() {
                return Err(ReadError::Foreign {
                    channels: foreign.into_keys().collect(),
                });
            }
            if compressed > 0 {
                return Err(ReadError::Damaged {
                    reason: format!(
                        "its {compressed} chunks are compressed (zstd or lz4); recordings are \
                         written uncompressed and this reader has no decompressor"
                    ),
                });
            }
            return Err(ReadError::Damaged {
                reason: truncated.unwrap_or_else(|| {
                    String::from("the file holds no messages (cut off before its first chunk?)")
                }),
            });
        }
        if truncated.is_none() && compressed > 0 {
            truncated = Some(format!("{compressed} compressed chunks were skipped"));
        }
        if truncated.is_none() && !bytes.ends_with(mcap::MAGIC) {
            truncated = Some(String::from("the file has no footer"));
        }
        Ok(Recording {
            entries,
            foreign,
            truncated,
        })
    }

    /// Every message of ours, in file order.
    #[must_use]
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// The readings, in order.
    pub fn readings(&self) -> impl Iterator<Item = &Reading> {
        self.entries.iter().filter_map(|e| match &e.event {
            Event::Reading { reading, .. } => Some(reading),
            _ => None,
        })
    }

    /// Messages on channels that are not ours (kept count of, skipped).
    #[must_use]
    pub fn foreign(&self) -> &BTreeMap<String, u64> {
        &self.foreign
    }

    /// Why the file ends early, when it was cut short: it was read up to
    /// its last complete chunk.
    #[must_use]
    pub fn truncated(&self) -> Option<&str> {
        self.truncated.as_deref()
    }

    /// Messages per channel of ours.
    #[must_use]
    pub fn counts(&self) -> BTreeMap<&'static str, u64> {
        let mut m = BTreeMap::new();
        for e in &self.entries {
            *m.entry(e.topic).or_default() += 1;
        }
        m
    }

    /// The first and last log times, ns since the Unix epoch.
    #[must_use]
    pub fn span_ns(&self) -> Option<(u64, u64)> {
        let first = self.entries.iter().map(|e| e.log_time_ns).min()?;
        let last = self.entries.iter().map(|e| e.log_time_ns).max()?;
        Some((first, last))
    }
}

// ---- what the MCAP reader is given -------------------------------------

const OP_HEADER: u8 = 0x01;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0F;

/// A reader over a record's fields that never reads past its end.
struct Fields<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    fn new(bytes: &'a [u8]) -> Fields<'a> {
        Fields { bytes, at: 0 }
    }

    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let out = self.bytes.get(self.at..end)?;
        self.at = end;
        Some(out)
    }

    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }

    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }

    /// A string or byte array with a `u32` length before it.
    fn prefixed(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.u32()?).ok()?;
        self.take(n)
    }

    fn rest(&self) -> &'a [u8] {
        self.bytes.get(self.at..).unwrap_or(&[])
    }

    /// The next record: opcode and body.
    fn record(&mut self) -> Option<(u8, &'a [u8])> {
        let op = *self.take(1)?.first()?;
        let len = usize::try_from(self.u64()?).ok()?;
        Some((op, self.take(len)?))
    }
}

/// Whether every length inside a header, schema, channel or message
/// record stays inside it (the MCAP reader allocates what a length says
/// before it looks).
fn record_is_sound(op: u8, body: &[u8]) -> bool {
    let mut f = Fields::new(body);
    let ok = match op {
        OP_HEADER => f.prefixed().and_then(|_| f.prefixed()).is_some(),
        OP_SCHEMA => f
            .take(2)
            .and_then(|_| f.prefixed())
            .and_then(|_| f.prefixed())
            .and_then(|_| f.prefixed())
            .is_some(),
        OP_CHANNEL => {
            let fixed = f
                .take(4)
                .and_then(|_| f.prefixed())
                .and_then(|_| f.prefixed());
            match fixed.and_then(|_| f.prefixed()) {
                Some(map) => {
                    let mut m = Fields::new(map);
                    while !m.rest().is_empty() {
                        if m.prefixed().and_then(|_| m.prefixed()).is_none() {
                            return false;
                        }
                    }
                    true
                }
                None => false,
            }
        }
        OP_MESSAGE => f.take(2 + 4 + 8 + 8).is_some(),
        _ => false,
    };
    ok
}

/// What the records of an uncompressed chunk are, if they are all sound:
/// schemas, channels and messages only.
fn chunk_records(body: &[u8]) -> Result<Option<&[u8]>, ()> {
    let mut f = Fields::new(body);
    // start and end times, then the uncompressed size and CRC.
    f.take(16).ok_or(())?;
    let size = f.u64().ok_or(())?;
    f.take(4).ok_or(())?;
    let compression = f.prefixed().ok_or(())?;
    let len = usize::try_from(f.u64().ok_or(())?).map_err(|_| ())?;
    let records = f.take(len).ok_or(())?;
    if !compression.is_empty() {
        return Ok(None);
    }
    if u64::try_from(records.len()).ok() != Some(size) {
        return Err(());
    }
    let mut r = Fields::new(records);
    while !r.rest().is_empty() {
        let (op, inner) = r.record().ok_or(())?;
        if !matches!(op, OP_SCHEMA | OP_CHANNEL | OP_MESSAGE) || !record_is_sound(op, inner) {
            return Err(());
        }
    }
    Ok(Some(records))
}

/// What the MCAP reader is given: the magic, then the data section's
/// header, schema, channel and message records and uncompressed chunks,
/// each checked to hold together, up to the data end record or the first
/// record that does not (a file cut by a crash ends in a partial chunk).
/// Other records (indexes, attachments, metadata) are left out, as are
/// compressed chunks (no decompressor is built in; counted). Returns the
/// bytes, why they stop short of the data end (if they do), and how many
/// compressed chunks were left out.
fn sound_records(bytes: &[u8]) -> (Vec<u8>, Option<String>, usize) {
    let mut out = mcap::MAGIC.to_vec();
    let mut f = Fields::new(bytes.get(mcap::MAGIC.len()..).unwrap_or(&[]));
    let mut compressed = 0;
    loop {
        let at = f.at + mcap::MAGIC.len();
        if f.rest().is_empty() {
            return (
                out,
                Some(String::from("the file ends without its data end record")),
                compressed,
            );
        }
        let start = f.at;
        let Some((op, body)) = f.record() else {
            return (
                out,
                Some(format!("the record at byte {at} is cut short")),
                compressed,
            );
        };
        let whole = f.bytes.get(start..f.at).unwrap_or(&[]);
        match op {
            OP_DATA_END => {
                out.extend_from_slice(whole);
                return (out, None, compressed);
            }
            OP_CHUNK => match chunk_records(body) {
                Ok(Some(_)) => out.extend_from_slice(whole),
                Ok(None) => compressed += 1,
                Err(()) => {
                    return (
                        out,
                        Some(format!("the chunk at byte {at} is damaged")),
                        compressed,
                    )
                }
            },
            OP_HEADER | OP_SCHEMA | OP_CHANNEL | OP_MESSAGE => {
                if !record_is_sound(op, body) {
                    return (
                        out,
                        Some(format!("the record at byte {at} is damaged")),
                        compressed,
                    );
                }
                out.extend_from_slice(whole);
            }
            _ => {}
        }
    }
}
