//! The twin's event trace, as JSON Lines.
//!
//! Each line is one JSON object with the virtual time `t_ms` (milliseconds,
//! a float) and the `event` name first, then the event's fields. Two shapes
//! are relied on by scripts and will not change:
//!
//! ```text
//! {"t_ms":1234.5,"event":"motors","throttle":[50,50,-20,0]}
//! {"t_ms":1240.0,"event":"response","command_id":5,"code":0}
//! ```
//!
//! `throttle` lists motors 1..=4 in percent; `command_id` and `code` are the
//! numeric command id and response code. Other events are listed in
//! [`TraceEvent`]; new ones may be added, so readers should skip events
//! they do not know.
//!
//! ```
//! use roverhat_sim::trace::{TraceEvent, TraceWriter};
//!
//! # fn main() -> std::io::Result<()> {
//! let mut w = TraceWriter::new(Vec::new());
//! w.write(1_234_500, &TraceEvent::Motors { throttle: [50, 50, -20, 0] })?;
//! let text = String::from_utf8(w.into_inner()).unwrap();
//! assert_eq!(text, "{\"t_ms\":1234.5,\"event\":\"motors\",\"throttle\":[50,50,-20,0]}\n");
//! # Ok(())
//! # }
//! ```

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use roverhat_protocol::ble::Role;
use serde::{Deserialize, Serialize};

use crate::link::fault::{Fault, FaultEvent, Way};

/// Why the UART frame accumulator discarded a candidate frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameDropReason {
    /// The checksum did not match (D3).
    BadCrc,
    /// The inter-byte timeout expired on a partial frame (D4).
    Timeout,
}

impl From<roverhat_protocol::accumulator::DropReason> for FrameDropReason {
    fn from(r: roverhat_protocol::accumulator::DropReason) -> FrameDropReason {
        use roverhat_protocol::accumulator::DropReason;
        match r {
            DropReason::BadCrc => FrameDropReason::BadCrc,
            DropReason::Timeout => FrameDropReason::Timeout,
        }
    }
}

/// One event of the twin.
///
/// Serialised with the variant's snake_case name as `event` and its fields
/// alongside (see the module docs for the line layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
#[non_exhaustive]
pub enum TraceEvent {
    /// The twin started.
    Start {
        /// The seed of every random stream.
        seed: u64,
        /// Where hosts connect (pty path or TCP address), if anywhere.
        #[serde(skip_serializing_if = "Option::is_none", default)]
        endpoint: Option<String>,
    },
    /// The motor throttles changed: motors 1..=4, percent.
    Motors {
        /// Throttle of each motor.
        throttle: [i8; 4],
    },
    /// The device sent a response frame.
    Response {
        /// The command id it answers.
        command_id: u16,
        /// The response code.
        code: u16,
    },
    /// A complete, well-formed command frame arrived.
    Frame {
        /// Its command id (known or not).
        command_id: u16,
    },
    /// A candidate command frame was discarded.
    FrameDropped {
        /// Why.
        reason: FrameDropReason,
    },
    /// The device went through a power-on reset.
    Reset {
        /// What caused it: `power_on`, `external`, `system_reset` or
        /// `settings_changed`.
        cause: String,
    },
    /// An LED changed.
    Led {
        /// The LED, 1..=4 (D1..D4).
        led: u8,
        /// Its colour: `off`, `blue`, `green`, `cyan`, ...
        color: String,
    },
    /// The firmware wrote the NVM.
    NvmWrite {
        /// First byte written.
        offset: usize,
        /// Bytes written.
        len: usize,
        /// The settings record's sequence number, when it was a record.
        #[serde(skip_serializing_if = "Option::is_none", default)]
        sequence: Option<u32>,
        /// Whether the record read back as written (D11), when known.
        #[serde(skip_serializing_if = "Option::is_none", default)]
        verified: Option<bool>,
    },
    /// A BLE link changed state.
    Ble {
        /// Which role's link.
        role: Role,
        /// The new state, e.g. `scanning`, `advertising`, `connected`,
        /// `bonded`, `encrypted`, `disconnected`.
        state: String,
    },
    /// The device answered a command written over BLE (a Command Response
    /// notification, D22).
    BleResponse {
        /// The command id it answers.
        command_id: u16,
        /// The response code.
        code: u16,
    },
    /// The device sent a telemetry notification (D15).
    Telemetry {
        /// Packet id: 1 for IMU and TOF, 2 for currents.
        packet_id: u8,
        /// The packet index.
        index: u8,
    },
    /// A game-controller report reached the device (Central role, D20).
    Sticks {
        /// Left stick X.
        lx: i16,
        /// Left stick Y.
        ly: i16,
        /// Right stick X.
        rx: i16,
        /// Right stick Y.
        ry: i16,
    },
    /// A host attached to or left the UART link (TCP client, for example).
    Host {
        /// Whether a host is now attached.
        connected: bool,
    },
    /// Where the rover is (`rover sim --trace`: sampled at 10 Hz, written
    /// when it changed; see [`Twin::trace_pose_every`](crate::twin::Twin::trace_pose_every)).
    Pose {
        /// Centre, metres from the arena's left wall, to the millimetre.
        x_m: f64,
        /// Centre, metres from the arena's bottom wall, to the millimetre.
        y_m: f64,
        /// Heading, degrees counter-clockwise from +x in (-180, 180], to
        /// the tenth.
        heading_deg: f64,
    },
    /// A client connected to or left a link that takes several (TCP).
    Client {
        /// Its address.
        addr: String,
        /// `true` when it connected, `false` when it left.
        connected: bool,
        /// Clients connected after the change.
        clients: usize,
    },
    /// The fault injector changed a byte.
    Fault {
        /// Which way the byte was going.
        direction: Way,
        /// What was done.
        #[serde(flatten)]
        fault: Fault,
    },
    /// The twin stopped.
    Stop {
        /// Why, e.g. `signal`, `end_of_script`.
        reason: String,
    },
}

impl TraceEvent {
    /// The trace event of an injected fault, with its time in µs.
    #[must_use]
    pub fn from_fault(e: &FaultEvent) -> (u64, TraceEvent) {
        (
            e.t_us,
            TraceEvent::Fault {
                direction: e.way,
                fault: e.fault,
            },
        )
    }
}

/// One line of the trace, as read back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceRecord {
    /// Virtual time, milliseconds.
    pub t_ms: f64,
    /// The event.
    #[serde(flatten)]
    pub event: TraceEvent,
}

#[derive(Serialize)]
struct Line<'a> {
    t_ms: f64,
    #[serde(flatten)]
    event: &'a TraceEvent,
}

/// Writes [`TraceEvent`]s as JSON Lines to any [`Write`].
///
/// Each event is flushed as it is written, so a script following the file
/// sees it at once and a killed twin leaves complete lines.
#[derive(Debug)]
pub struct TraceWriter<W: Write> {
    out: W,
    events: u64,
}

impl<W: Write> TraceWriter<W> {
    /// A writer over `out`.
    pub fn new(out: W) -> TraceWriter<W> {
        TraceWriter { out, events: 0 }
    }

    /// Writes `event` at virtual time `t_us` (µs) as one line.
    ///
    /// # Errors
    /// The writer's error.
    pub fn write(&mut self, t_us: u64, event: &TraceEvent) -> io::Result<()> {
        let line = Line {
            // Exact for any time below 2^53 us (285 years).
            #[allow(clippy::cast_precision_loss)]
            t_ms: t_us as f64 / 1000.0,
            event,
        };
        serde_json::to_writer(&mut self.out, &line).map_err(io::Error::other)?;
        self.out.write_all(b"\n")?;
        self.out.flush()?;
        self.events += 1;
        Ok(())
    }

    /// Events written so far.
    #[must_use]
    pub fn events(&self) -> u64 {
        self.events
    }

    /// The underlying writer.
    pub fn into_inner(self) -> W {
        self.out
    }
}

/// Opens a trace file (`-` for standard output), truncating an old one.
///
/// # Errors
/// The system's error if the file cannot be created.
pub fn open(path: &Path) -> io::Result<TraceWriter<Box<dyn Write + Send>>> {
    let out: Box<dyn Write + Send> = if path.as_os_str() == "-" {
        Box::new(io::stdout())
    } else {
        Box::new(BufWriter::new(File::create(path)?))
    };
    Ok(TraceWriter::new(out))
}

/// Parses one trace line.
///
/// # Errors
/// The JSON error if the line is not a trace record.
pub fn parse_line(line: &str) -> Result<TraceRecord, serde_json::Error> {
    serde_json::from_str(line)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(t_us: u64, e: &TraceEvent) -> String {
        let mut w = TraceWriter::new(Vec::new());
        w.write(t_us, e).unwrap();
        assert_eq!(w.events(), 1);
        String::from_utf8(w.into_inner()).unwrap()
    }

    #[test]
    fn fixed_shapes_exact_text() {
        assert_eq!(
            line(
                1_234_500,
                &TraceEvent::Motors {
                    throttle: [50, -100, 0, 7]
                }
            ),
            "{\"t_ms\":1234.5,\"event\":\"motors\",\"throttle\":[50,-100,0,7]}\n"
        );
        assert_eq!(
            line(
                2_000,
                &TraceEvent::Response {
                    command_id: 5,
                    code: 0
                }
            ),
            "{\"t_ms\":2.0,\"event\":\"response\",\"command_id\":5,\"code\":0}\n"
        );
        assert_eq!(
            line(
                1,
                &TraceEvent::Response {
                    command_id: 0x19,
                    code: 0xFD
                }
            ),
            "{\"t_ms\":0.001,\"event\":\"response\",\"command_id\":25,\"code\":253}\n"
        );
    }

    #[test]
    fn other_events_text() {
        let cases = [
            (
                TraceEvent::FrameDropped {
                    reason: roverhat_protocol::accumulator::DropReason::BadCrc.into(),
                },
                r#"{"t_ms":0.0,"event":"frame_dropped","reason":"bad_crc"}"#,
            ),
            (
                TraceEvent::Frame { command_id: 0x16 },
                r#"{"t_ms":0.0,"event":"frame","command_id":22}"#,
            ),
            (
                TraceEvent::Led {
                    led: 4,
                    color: "cyan".into(),
                },
                r#"{"t_ms":0.0,"event":"led","led":4,"color":"cyan"}"#,
            ),
            (
                TraceEvent::NvmWrite {
                    offset: 8,
                    len: 4,
                    sequence: None,
                    verified: None,
                },
                r#"{"t_ms":0.0,"event":"nvm_write","offset":8,"len":4}"#,
            ),
            (
                TraceEvent::NvmWrite {
                    offset: 64,
                    len: 52,
                    sequence: Some(2),
                    verified: Some(true),
                },
                r#"{"t_ms":0.0,"event":"nvm_write","offset":64,"len":52,"sequence":2,"verified":true}"#,
            ),
            (
                TraceEvent::Telemetry {
                    packet_id: 2,
                    index: 7,
                },
                r#"{"t_ms":0.0,"event":"telemetry","packet_id":2,"index":7}"#,
            ),
            (
                TraceEvent::Ble {
                    role: Role::Peripheral,
                    state: "connected".into(),
                },
                r#"{"t_ms":0.0,"event":"ble","role":"peripheral","state":"connected"}"#,
            ),
            (
                TraceEvent::Fault {
                    direction: Way::ToDevice,
                    fault: Fault::BitError {
                        original: 1,
                        corrupted: 3,
                    },
                },
                r#"{"t_ms":0.0,"event":"fault","direction":"to-device","kind":"bit_error","original":1,"corrupted":3}"#,
            ),
            (
                TraceEvent::Start {
                    seed: 3,
                    endpoint: None,
                },
                r#"{"t_ms":0.0,"event":"start","seed":3}"#,
            ),
            (
                TraceEvent::Reset {
                    cause: "system_reset".into(),
                },
                r#"{"t_ms":0.0,"event":"reset","cause":"system_reset"}"#,
            ),
        ];
        for (e, want) in cases {
            let got = line(0, &e);
            assert_eq!(got.trim_end(), want);
            // And every line reads back as the same event.
            let rec = parse_line(&got).unwrap();
            assert_eq!(rec.event, e);
            assert_eq!(rec.t_ms, 0.0);
        }
    }

    #[test]
    fn fault_events_convert() {
        let f = FaultEvent {
            t_us: 1500,
            way: Way::ToHost,
            fault: Fault::Drop { byte: 0xEF },
        };
        let (t, e) = TraceEvent::from_fault(&f);
        assert_eq!(t, 1500);
        assert_eq!(
            line(t, &e).trim_end(),
            r#"{"t_ms":1.5,"event":"fault","direction":"to-host","kind":"drop","byte":239}"#
        );
    }

    #[test]
    fn file_trace() {
        let dir = std::env::temp_dir().join(format!("roverhat-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.jsonl");
        {
            let mut w = open(&path).unwrap();
            w.write(0, &TraceEvent::Motors { throttle: [0; 4] })
                .unwrap();
            w.write(
                10,
                &TraceEvent::Stop {
                    reason: "signal".into(),
                },
            )
            .unwrap();
            // Flushed per event: visible before the writer is dropped.
            let text = std::fs::read_to_string(&path).unwrap();
            assert_eq!(text.lines().count(), 2);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
