//! The recording reader's harness (`fuzz_targets/recording_reader.rs`) and
//! its seeds.
//!
//! Input: the bytes of a file. [`run`] reads them with
//! `roverhat::record::Recording::from_bytes` and checks, on every input:
//!
//! - it returns (no panic, no hang) with a recording or a reason;
//! - an accepted recording is not empty, every entry is on one of our
//!   channels, the per-channel counts add up to the entries;
//! - reading any prefix of an accepted file gives a prefix of its entries
//!   or a reason (checked on a few cut points, not all, to stay fast).
//!
//! The seeds ([`seeds`]) are small recordings written in memory with fixed
//! times, so they are the same on every run: a complete one with every
//! channel, the same cut inside its last chunk, a foreign MCAP file, one
//! with a message that is not JSON, and one cut after its header.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::time::{Duration, Instant, UNIX_EPOCH};

use roverhat::protocol::frame::SensorBlock;
use roverhat::record::schema::{
    self, CommandMessage, FrameTransform, LinkMessage, PoseInFrame, ResponseMessage,
    TelemetryMessage, Time, TwinMessage,
};
use roverhat::record::{Recording, CHANNELS};
use roverhat::{CommandId, LinkStats, Reading, Source};

/// Reads `data` as a recording and checks what the module docs list.
pub fn run(data: &[u8]) {
    let Ok(run) = Recording::from_bytes(data) else {
        return;
    };
    let entries = run.entries();
    assert!(!entries.is_empty());
    assert!(entries.iter().all(|e| CHANNELS.contains(&e.topic)));
    let total: u64 = run.counts().values().sum();
    assert_eq!(total, entries.len() as u64);
    for cut in [data.len() / 2, data.len().saturating_sub(9)] {
        if let Ok(part) = Recording::from_bytes(data.get(..cut).unwrap_or(&[])) {
            let n = part.entries().len();
            assert!(n <= entries.len());
            for (a, b) in part.entries().iter().zip(entries) {
                assert_eq!(
                    (a.topic, a.sequence, a.log_time_ns),
                    (b.topic, b.sequence, b.log_time_ns)
                );
            }
        }
    }
}

struct Writer {
    mcap: mcap::Writer<Cursor<Vec<u8>>>,
    channels: BTreeMap<&'static str, u16>,
    seq: u32,
}

impl Writer {
    fn new() -> Writer {
        let mcap = mcap::WriteOptions::new()
            .compression(None)
            .library("roverhat-fuzz")
            .chunk_size(Some(1024))
            .create(Cursor::new(Vec::new()))
            .expect("an in-memory writer");
        Writer {
            mcap,
            channels: BTreeMap::new(),
            seq: 0,
        }
    }

    fn put(&mut self, topic: &'static str, encoding: &str, t_ms: u64, data: &[u8]) {
        let id = match self.channels.get(topic) {
            Some(id) => *id,
            None => {
                let sid = match schema::schema(topic) {
                    Some((name, s)) => self
                        .mcap
                        .add_schema(name, "jsonschema", s.to_string().as_bytes())
                        .expect("schema"),
                    None => 0,
                };
                let id = self
                    .mcap
                    .add_channel(sid, topic, encoding, &BTreeMap::new())
                    .expect("channel");
                self.channels.insert(topic, id);
                id
            }
        };
        self.seq += 1;
        let ns = 1_700_000_000_000_000_000 + t_ms * 1_000_000;
        self.mcap
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: self.seq,
                    log_time: ns,
                    publish_time: ns,
                },
                data,
            )
            .expect("message");
    }

    fn json(&mut self, topic: &'static str, t_ms: u64, message: &impl serde::Serialize) {
        let data = serde_json::to_vec(message).expect("json");
        self.put(topic, "json", t_ms, &data);
    }

    fn finish(mut self) -> Vec<u8> {
        self.mcap.finish().expect("finish");
        self.mcap.into_inner().into_inner()
    }
}

fn complete() -> Vec<u8> {
    let mut w = Writer::new();
    let mailbox = [1u8; 20];
    w.json(
        schema::COMMAND,
        0,
        &CommandMessage::new(CommandId::ControlTelemetry, &mailbox, 1),
    );
    w.json(
        schema::RESPONSE,
        1,
        &ResponseMessage {
            id: 0x19,
            answered: true,
            code: Some(0),
            code_name: Some("SUCCESS".into()),
            latency_ms: 0.4,
            attempts: 1,
        },
    );
    w.json(schema::LINK, 1, &LinkMessage::new(&LinkStats::default()));
    let twin = TwinMessage {
        t_us: 5000,
        x_m: 1.5,
        y_m: 1.0,
        heading_rad: 0.0,
        speed_mps: 0.0,
        yaw_rate_rps: 0.0,
        at_wall: false,
        throttles: [0; 4],
        currents_a: [0.0; 4],
        tof_distance_m: 1.4,
        telemetry: true,
        role: "central".into(),
        ble: "scanning".into(),
        leds: ["blue".into(), "off".into(), "off".into(), "off".into()],
        host_connected: false,
        controller_connected: false,
    };
    for i in 0..12u64 {
        let reading = Reading {
            raw: SensorBlock {
                accel: [0, 0, 4096],
                gyro: [1, -2, 3],
                tof_mm: if i % 2 == 0 { 0 } else { 1400 },
                currents: [0.1, -0.1, 0.0, 0.825],
            },
            at: Instant::now(),
            time: UNIX_EPOCH + Duration::from_millis(i),
            source: Source::Uart,
        };
        w.json(
            schema::TELEMETRY,
            2 + i * 50,
            &TelemetryMessage::new(&reading, Some(i * 50_000)),
        );
        let pose = twin.pose();
        let timestamp = Time::from_ns(i * 50_000_000);
        w.json(
            schema::POSE,
            2 + i * 50,
            &PoseInFrame {
                timestamp,
                frame_id: "arena".into(),
                pose,
            },
        );
        w.json(
            schema::TF,
            2 + i * 50,
            &FrameTransform {
                timestamp,
                parent_frame_id: "arena".into(),
                child_frame_id: "rover".into(),
                translation: pose.position,
                rotation: pose.orientation,
            },
        );
        w.json(schema::TWIN, 2 + i * 50, &twin);
    }
    w.finish()
}

/// `full` with the first record inside its first chunk claiming the whole
/// chunk: the MCAP reader's own arithmetic overflowed on such a record
/// (found by this target), so the reader must stop before that chunk.
fn chunk_overrun(full: &[u8]) -> Vec<u8> {
    let mut b = full.to_vec();
    let u64_at = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
    let header_len = u64_at(&b, 9) as usize;
    let chunk = 8 + 9 + header_len;
    assert_eq!(
        b[chunk], 0x06,
        "the first record after the header is a chunk"
    );
    let body = chunk + 9;
    let records_len = u64_at(&b, body + 32);
    let first = body + 40;
    b[first + 1..first + 9].copy_from_slice(&records_len.to_le_bytes());
    b
}

/// `full` with its header's profile string claiming 4 GiB: the MCAP
/// reader allocated that much before looking (found by this target).
fn header_overlong(full: &[u8]) -> Vec<u8> {
    let mut b = full.to_vec();
    b[17..21].copy_from_slice(&0xFFFF_FFFCu32.to_le_bytes());
    b
}

/// The committed seeds of `fuzz/seeds/recording_reader/`: name and bytes.
#[must_use]
pub fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let full = complete();
    // Cut inside the data: the last chunks and the summary are gone.
    let cut = full.get(..full.len() * 2 / 3).unwrap_or(&[]).to_vec();
    let header_only = full.get(..mcap::MAGIC.len() + 40).unwrap_or(&[]).to_vec();
    let mut foreign = Writer::new();
    foreign.put("/camera/image", "raw", 0, b"\x00\x01\x02");
    let mut bad_json = Writer::new();
    bad_json.put(schema::TELEMETRY, "json", 0, b"{\"source\":");
    let overrun = chunk_overrun(&full);
    let overlong = header_overlong(&full);
    vec![
        ("chunk_overrun", overrun),
        ("header_overlong", overlong),
        ("complete", full),
        ("cut", cut),
        ("header_only", header_only),
        ("foreign", foreign.finish()),
        ("bad_json", bad_json.finish()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The committed seeds are those of [`seeds`] and read as expected;
    /// with `ROVERHAT_WRITE_SEEDS=1` they are written first.
    #[test]
    fn seeds_match_and_pass() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("seeds/recording_reader");
        let write = std::env::var_os("ROVERHAT_WRITE_SEEDS").is_some();
        if write {
            std::fs::create_dir_all(&dir).unwrap();
        }
        for (name, bytes) in seeds() {
            let path = dir.join(name);
            if write {
                std::fs::write(&path, &bytes).unwrap();
            }
            assert_eq!(std::fs::read(&path).unwrap(), bytes, "{name} is stale");
            run(&bytes);
        }
        let ok = |name: &str| {
            let (_, b) = seeds().into_iter().find(|s| s.0 == name).unwrap();
            Recording::from_bytes(&b)
        };
        let full = ok("complete").unwrap();
        assert_eq!(full.readings().count(), 12);
        assert!(full.truncated().is_none());
        let cut = ok("cut").unwrap();
        assert!(cut.truncated().is_some());
        assert!(cut.entries().len() < full.entries().len());
        assert!(ok("header_only").is_err());
        // Stops before the damaged first chunk: nothing is left.
        assert!(ok("chunk_overrun").is_err());
        assert!(ok("header_overlong").is_err());
        assert!(ok("foreign").is_err());
        assert!(ok("bad_json").is_err());
    }
}
