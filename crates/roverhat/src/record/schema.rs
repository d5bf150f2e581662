//! The messages of a recording, their JSON form and their JSON Schemas.
//!
//! Every channel carries JSON (message encoding `json`) described by a
//! JSON Schema (schema encoding `jsonschema`), so a viewer can list and
//! plot every field without knowing the project. The structs here are both
//! what the [`Recorder`](super::Recorder) writes and what the
//! [reader](super::Recording) parses; field names are part of the file
//! format.

use roverhat_protocol::command::{Command, Mailbox, Timeout};
use roverhat_protocol::frame::SensorBlock;
use roverhat_protocol::{CommandId, ResponseCode};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::reading::{Reading, Source};
#[cfg(feature = "sim")]
use crate::sim::TwinView;
use crate::stats::LinkStats;

/// Sensor readings, one a message.
pub const TELEMETRY: &str = "/roverhat/telemetry";
/// Every attempt of every command sent.
pub const COMMAND: &str = "/roverhat/command";
/// How each attempt ended.
pub const RESPONSE: &str = "/roverhat/response";
/// Link statistics, about once a second.
pub const LINK: &str = "/roverhat/link";
/// The twin's ground-truth pose, as `foxglove.PoseInFrame`.
pub const POSE: &str = "/roverhat/pose";
/// The same pose as a `foxglove.FrameTransform` from `arena` to `rover`.
pub const TF: &str = "/tf";
/// The twin's true state: wheel throttles and currents, speeds, TOF
/// distance, BLE role and state, LEDs, with its virtual time.
pub const TWIN: &str = "/roverhat/twin";

/// Every channel a recording may have, in the order they are listed.
pub const CHANNELS: [&str; 7] = [TELEMETRY, COMMAND, RESPONSE, LINK, POSE, TF, TWIN];

/// The frame the pose is given in: the arena, origin at its bottom-left
/// corner, x along the bottom wall, z up, metres.
pub const ARENA_FRAME: &str = "arena";
/// The rover's own frame: x forward, z up.
pub const ROVER_FRAME: &str = "rover";

/// The sensor values as they came off the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RawSensors {
    /// Accelerometer X, Y, Z counts.
    pub accel: [i16; 3],
    /// Gyroscope X, Y, Z counts.
    pub gyro: [i16; 3],
    /// TOF distance, mm (0 with MODI off).
    pub tof_mm: u16,
    /// Motor currents as sent, A.
    pub currents_a: [f32; 4],
}

/// A message of `/roverhat/telemetry`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TelemetryMessage {
    /// `uart` or `ble`.
    pub source: String,
    /// The BLE packets' index (D15), `null` over UART.
    pub ble_index: Option<u8>,
    /// Acceleration X, Y, Z, m/s^2 (D17).
    pub accel_mps2: [f32; 3],
    /// Angular rate X, Y, Z, rad/s (D17).
    pub gyro_rad_s: [f32; 3],
    /// TOF distance, m; `null` when MODI is off (the sensor reads 0).
    pub tof_m: Option<f32>,
    /// Motor 1..=4 currents, A, signed with the drive (D16).
    pub currents_a: [f32; 4],
    /// The raw values.
    pub raw: RawSensors,
    /// The twin's virtual time when the reading was taken, µs (twin runs
    /// only).
    pub twin_t_us: Option<u64>,
}

impl TelemetryMessage {
    /// The message for `reading`.
    #[must_use]
    pub fn new(reading: &Reading, twin_t_us: Option<u64>) -> TelemetryMessage {
        let (source, ble_index) = match reading.source {
            Source::Uart => ("uart", None),
            Source::Ble { index } => ("ble", Some(index)),
        };
        TelemetryMessage {
            source: source.into(),
            ble_index,
            accel_mps2: reading.accel_mps2(),
            gyro_rad_s: reading.gyro_rad_s(),
            tof_m: reading.tof_m(),
            currents_a: reading.currents_a(),
            raw: RawSensors {
                accel: reading.raw.accel,
                gyro: reading.raw.gyro,
                tof_mm: reading.raw.tof_mm,
                currents_a: reading.raw.currents,
            },
            twin_t_us,
        }
    }

    /// The sensor block of the raw values.
    #[must_use]
    pub fn block(&self) -> SensorBlock {
        SensorBlock {
            accel: self.raw.accel,
            gyro: self.raw.gyro,
            tof_mm: self.raw.tof_mm,
            currents: self.raw.currents_a,
        }
    }

    /// Where the reading came from.
    #[must_use]
    pub fn source(&self) -> Source {
        match self.ble_index {
            Some(index) if self.source == "ble" => Source::Ble { index },
            _ => Source::Uart,
        }
    }
}

/// A message of `/roverhat/command`: one attempt of one command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandMessage {
    /// The command id.
    pub id: u16,
    /// Its name as the vendor's guide spells it.
    pub name: String,
    /// Which attempt it is, from 1.
    pub attempt: u32,
    /// The parameters decoded (`null` when the mailbox does not decode,
    /// as for an unknown id or a raw out-of-range value).
    pub params: Value,
    /// The 20 mailbox bytes as sent.
    pub mailbox: Vec<u8>,
}

impl CommandMessage {
    /// The message for an attempt of `id` with `mailbox`.
    #[must_use]
    pub fn new(id: CommandId, mailbox: &Mailbox, attempt: u32) -> CommandMessage {
        CommandMessage {
            id: id.value(),
            name: id.name().into(),
            attempt,
            params: Command::decode(id, mailbox).map_or(Value::Null, |c| params(&c)),
            mailbox: mailbox.to_vec(),
        }
    }

    /// The mailbox bytes (zero-padded or cut to 20).
    #[must_use]
    pub fn mailbox(&self) -> Mailbox {
        let mut mb = Mailbox::default();
        for (d, s) in mb.iter_mut().zip(&self.mailbox) {
            *d = *s;
        }
        mb
    }

    /// The command, when the mailbox decodes.
    #[must_use]
    pub fn command(&self) -> Option<Command> {
        Command::decode(CommandId::from(self.id), &self.mailbox()).ok()
    }
}

fn throttles(t: &[roverhat_protocol::command::Throttle]) -> Value {
    Value::from(t.iter().map(|t| i64::from(t.get())).collect::<Vec<_>>())
}

/// A command's parameters as a JSON object.
#[must_use]
pub fn params(command: &Command) -> Value {
    match command {
        Command::SetMotor1(t) => json!({"motor": 1, "throttle": t.get()}),
        Command::SetMotor2(t) => json!({"motor": 2, "throttle": t.get()}),
        Command::SetMotor3(t) => json!({"motor": 3, "throttle": t.get()}),
        Command::SetMotor4(t) => json!({"motor": 4, "throttle": t.get()}),
        Command::SetMotors12(t) => json!({"motors": [1, 2], "throttle": throttles(t)}),
        Command::SetMotors34(t) => json!({"motors": [3, 4], "throttle": throttles(t)}),
        Command::SetAll(t) => json!({"throttle": throttles(t)}),
        Command::SetAllFinite(m) => {
            let timeout: Vec<Value> = m
                .iter()
                .map(|m| match m.timeout {
                    Timeout::Unchanged => Value::from("unchanged"),
                    Timeout::Forever => Value::from("forever"),
                    Timeout::After(ms) => Value::from(ms.get()),
                })
                .collect();
            let t: Vec<_> = m.iter().map(|m| m.throttle).collect();
            json!({"throttle": throttles(&t), "timeout_ms": timeout})
        }
        Command::SetPeripheralState { state, .. } => {
            json!({"peripheral": "modi", "state": switch(*state)})
        }
        Command::SetDeadZones(d) => json!({
            "left_x": d.left_x, "left_y": d.left_y, "right_x": d.right_x, "right_y": d.right_y
        }),
        Command::SetCsaGains(g) => {
            let g: Vec<f32> = g.iter().map(|g| g.volts_per_amp()).collect();
            json!({"gain_v_per_a": g})
        }
        Command::ControlTelemetry(s) => json!({"state": switch(*s)}),
        Command::KillAll | Command::SystemReset | Command::Nop => json!({}),
    }
}

fn switch(s: roverhat_protocol::command::Switch) -> &'static str {
    match s {
        roverhat_protocol::command::Switch::On => "on",
        roverhat_protocol::command::Switch::Off => "off",
    }
}

/// A message of `/roverhat/response`: how one attempt ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseMessage {
    /// The command id.
    pub id: u16,
    /// Whether an answer came in time.
    pub answered: bool,
    /// The response code, `null` when none came.
    pub code: Option<u16>,
    /// The code's name (`SUCCESS`, `BUSY`, ...), `null` when none came.
    pub code_name: Option<String>,
    /// Round-trip time of the attempt (the time waited when unanswered), ms.
    pub latency_ms: f64,
    /// Attempts of this command so far, this one included.
    pub attempts: u32,
}

impl ResponseMessage {
    /// The response code, if one came.
    #[must_use]
    pub fn code(&self) -> Option<ResponseCode> {
        self.code.map(ResponseCode::from)
    }
}

/// A message of `/roverhat/link`: the client's counters (see
/// [`LinkStats`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct LinkMessage {
    pub commands_sent: u64,
    pub responses: u64,
    pub timeouts: u64,
    pub retries: u64,
    pub stale_bytes: u64,
    pub stale_responses: u64,
    pub crc_drops: u64,
    pub busy: u64,
    pub resets_seen: u64,
    pub telemetry_readings: u64,
    pub telemetry_unpaired: u64,
    /// Share of attempts that timed out.
    pub loss: f64,
    /// Median round trip of the recent window, ms.
    pub latency_p50_ms: Option<f64>,
    /// 99th percentile round trip of the recent window, ms.
    pub latency_p99_ms: Option<f64>,
}

impl LinkMessage {
    /// The message for `stats`.
    #[must_use]
    pub fn new(stats: &LinkStats) -> LinkMessage {
        let ms = |d: Option<std::time::Duration>| d.map(|d| d.as_secs_f64() * 1000.0);
        LinkMessage {
            commands_sent: stats.commands_sent,
            responses: stats.responses,
            timeouts: stats.timeouts,
            retries: stats.retries,
            stale_bytes: stats.stale_bytes,
            stale_responses: stats.stale_responses,
            crc_drops: stats.crc_drops,
            busy: stats.busy,
            resets_seen: stats.resets_seen,
            telemetry_readings: stats.telemetry_readings,
            telemetry_unpaired: stats.telemetry_unpaired,
            loss: stats.loss(),
            latency_p50_ms: ms(stats.latency.p50()),
            latency_p99_ms: ms(stats.latency.p99()),
        }
    }

    /// The counters as [`LinkStats`] (without the latency window).
    #[must_use]
    pub fn stats(&self) -> LinkStats {
        LinkStats {
            commands_sent: self.commands_sent,
            responses: self.responses,
            timeouts: self.timeouts,
            retries: self.retries,
            stale_bytes: self.stale_bytes,
            stale_responses: self.stale_responses,
            crc_drops: self.crc_drops,
            busy: self.busy,
            resets_seen: self.resets_seen,
            telemetry_readings: self.telemetry_readings,
            telemetry_unpaired: self.telemetry_unpaired,
            ..LinkStats::default()
        }
    }
}

/// `foxglove.Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds since the Unix epoch.
    #[must_use]
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: u32::try_from(ns % 1_000_000_000).unwrap_or(0),
        }
    }
}

/// `foxglove.Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// A rotation of `yaw` radians about +z.
    #[must_use]
    pub fn yaw(yaw: f64) -> Quaternion {
        let h = yaw / 2.0;
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: h.sin(),
            w: h.cos(),
        }
    }

    /// The rotation about +z, radians.
    #[must_use]
    pub fn to_yaw(self) -> f64 {
        2.0 * self.z.atan2(self.w)
    }
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// A message of `/roverhat/pose`, in the shape of `foxglove.PoseInFrame`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInFrame {
    /// When the pose was taken (the host's clock, as the log time).
    pub timestamp: Time,
    /// `arena`.
    pub frame_id: String,
    /// The rover's centre and heading.
    pub pose: Pose,
}

/// A message of `/tf`, in the shape of `foxglove.FrameTransform`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// When the pose was taken (the host's clock, as the log time).
    pub timestamp: Time,
    /// `arena`.
    pub parent_frame_id: String,
    /// `rover`.
    pub child_frame_id: String,
    /// The rover's centre in the arena.
    pub translation: Vector3,
    /// The rover's heading.
    pub rotation: Quaternion,
}

/// A message of `/roverhat/twin`: the twin's true state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwinMessage {
    /// Virtual time, µs.
    pub t_us: u64,
    /// Centre, m from the left wall.
    pub x_m: f64,
    /// Centre, m from the bottom wall.
    pub y_m: f64,
    /// Heading, rad counter-clockwise from +x.
    pub heading_rad: f64,
    /// Forward speed, m/s.
    pub speed_mps: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rps: f64,
    /// Against a wall.
    pub at_wall: bool,
    /// Throttles the firmware applies, motors 1..=4, percent.
    pub throttles: [i8; 4],
    /// True winding currents, A.
    pub currents_a: [f64; 4],
    /// True distance from the TOF sensor to the wall ahead, m.
    pub tof_distance_m: f64,
    /// Telemetry on.
    pub telemetry: bool,
    /// BLE role (`central` or `peripheral`).
    pub role: String,
    /// BLE state.
    pub ble: String,
    /// LED colours RGB1..=RGB4.
    pub leds: [String; 4],
    /// A Peripheral-role host is connected.
    pub host_connected: bool,
    /// The virtual game controller is connected.
    pub controller_connected: bool,
}

#[cfg(feature = "sim")]
fn lower(d: &impl std::fmt::Debug) -> String {
    format!("{d:?}").to_ascii_lowercase()
}

impl TwinMessage {
    /// The message for `view`.
    #[cfg(feature = "sim")]
    #[must_use]
    pub fn new(view: &TwinView) -> TwinMessage {
        TwinMessage {
            t_us: view.t_us,
            x_m: view.pose.x_m,
            y_m: view.pose.y_m,
            heading_rad: view.pose.heading_rad,
            speed_mps: view.speed_mps,
            yaw_rate_rps: view.yaw_rate_rps,
            at_wall: view.at_wall,
            throttles: view.throttles,
            currents_a: view.currents_a,
            tof_distance_m: view.tof_distance_m,
            telemetry: view.telemetry == roverhat_protocol::command::Switch::On,
            role: lower(&view.role),
            ble: lower(&view.ble),
            leds: view.leds.0.map(|c| lower(&c)),
            host_connected: view.host_connected,
            controller_connected: view.controller_connected,
        }
    }

    /// The pose as `foxglove.Pose`.
    #[must_use]
    pub fn pose(&self) -> Pose {
        Pose {
            position: Vector3 {
                x: self.x_m,
                y: self.y_m,
                z: 0.0,
            },
            orientation: Quaternion::yaw(self.heading_rad),
        }
    }
}

// ---- JSON Schemas ------------------------------------------------------

fn num_array(n: usize, description: &str) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n,
           "description": description})
}

fn int_array(n: usize, description: &str) -> Value {
    json!({"type": "array", "items": {"type": "integer"}, "minItems": n, "maxItems": n,
           "description": description})
}

fn object(title: &str, properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

fn time_schema() -> Value {
    json!({"type": "object", "title": "foxglove.Time", "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
    }})
}

fn vector3_schema() -> Value {
    json!({"type": "object", "title": "foxglove.Vector3", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}
    }})
}

fn quaternion_schema() -> Value {
    json!({"type": "object", "title": "foxglove.Quaternion", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"},
        "w": {"type": "number"}
    }})
}

/// The schema name and JSON Schema of channel `topic`; `None` for a topic
/// that is not one of [`CHANNELS`].
#[must_use]
pub fn schema(topic: &str) -> Option<(&'static str, Value)> {
    let nullable_number = json!({"type": ["number", "null"]});
    Some(match topic {
        TELEMETRY => (
            "roverhat.Telemetry",
            object(
                "roverhat.Telemetry",
                json!({
                    "source": {"type": "string", "enum": ["uart", "ble"]},
                    "ble_index": {"type": ["integer", "null"]},
                    "accel_mps2": num_array(3, "acceleration X, Y, Z, m/s^2"),
                    "gyro_rad_s": num_array(3, "angular rate X, Y, Z, rad/s"),
                    "tof_m": {"type": ["number", "null"],
                              "description": "TOF distance, m; null with MODI off"},
                    "currents_a": num_array(4, "motor 1..4 currents, A"),
                    "raw": {"type": "object", "properties": {
                        "accel": int_array(3, "accelerometer counts"),
                        "gyro": int_array(3, "gyroscope counts"),
                        "tof_mm": {"type": "integer"},
                        "currents_a": num_array(4, "currents as sent, A"),
                    }},
                    "twin_t_us": {"type": ["integer", "null"],
                                  "description": "the twin's virtual time, us"},
                }),
            ),
        ),
        COMMAND => (
            "roverhat.Command",
            object(
                "roverhat.Command",
                json!({
                    "id": {"type": "integer"},
                    "name": {"type": "string"},
                    "attempt": {"type": "integer"},
                    "params": {"type": ["object", "null"]},
                    "mailbox": int_array(20, "the 20 mailbox bytes"),
                }),
            ),
        ),
        RESPONSE => (
            "roverhat.Response",
            object(
                "roverhat.Response",
                json!({
                    "id": {"type": "integer"},
                    "answered": {"type": "boolean"},
                    "code": {"type": ["integer", "null"]},
                    "code_name": {"type": ["string", "null"]},
                    "latency_ms": {"type": "number"},
                    "attempts": {"type": "integer"},
                }),
            ),
        ),
        LINK => {
            let mut p = serde_json::Map::new();
            for k in [
                "commands_sent",
                "responses",
                "timeouts",
                "retries",
                "stale_bytes",
                "stale_responses",
                "crc_drops",
                "busy",
                "resets_seen",
                "telemetry_readings",
                "telemetry_unpaired",
            ] {
                p.insert(k.into(), json!({"type": "integer"}));
            }
            p.insert("loss".into(), json!({"type": "number"}));
            p.insert("latency_p50_ms".into(), nullable_number.clone());
            p.insert("latency_p99_ms".into(), nullable_number);
            ("roverhat.LinkStats", object("roverhat.LinkStats", p.into()))
        }
        POSE => (
            "foxglove.PoseInFrame",
            object(
                "foxglove.PoseInFrame",
                json!({
                    "timestamp": time_schema(),
                    "frame_id": {"type": "string"},
                    "pose": {"type": "object", "title": "foxglove.Pose", "properties": {
                        "position": vector3_schema(),
                        "orientation": quaternion_schema(),
                    }},
                }),
            ),
        ),
        TF => (
            "foxglove.FrameTransform",
            object(
                "foxglove.FrameTransform",
                json!({
                    "timestamp": time_schema(),
                    "parent_frame_id": {"type": "string"},
                    "child_frame_id": {"type": "string"},
                    "translation": vector3_schema(),
                    "rotation": quaternion_schema(),
                }),
            ),
        ),
        TWIN => {
            let s = json!({"type": "string"});
            let b = json!({"type": "boolean"});
            let n = json!({"type": "number"});
            (
                "roverhat.Twin",
                object(
                    "roverhat.Twin",
                    json!({
                        "t_us": {"type": "integer", "description": "virtual time, us"},
                        "x_m": n, "y_m": n, "heading_rad": n, "speed_mps": n,
                        "yaw_rate_rps": n, "at_wall": b,
                        "throttles": int_array(4, "applied throttles, percent"),
                        "currents_a": num_array(4, "true winding currents, A"),
                        "tof_distance_m": n, "telemetry": b, "role": s, "ble": s,
                        "leds": {"type": "array", "items": {"type": "string"},
                                 "minItems": 4, "maxItems": 4},
                        "host_connected": b, "controller_connected": b,
                    }),
                ),
            )
        }
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_has_a_schema_listing_its_fields() {
        for topic in CHANNELS {
            let (name, s) = schema(topic).unwrap();
            assert!(!name.is_empty());
            assert_eq!(s["type"], "object", "{topic}");
            assert!(!s["required"].as_array().unwrap().is_empty(), "{topic}");
        }
        assert!(schema("/other").is_none());
    }

    #[test]
    fn command_params_decode() {
        let c = Command::SetAll([roverhat_protocol::command::Throttle::new(50).unwrap(); 4]);
        let m = CommandMessage::new(c.id(), &c.encode_mailbox(), 1);
        assert_eq!(m.params, json!({"throttle": [50, 50, 50, 50]}));
        assert_eq!(m.command(), Some(c));
        assert_eq!(m.name, "Set All Motor Throttles");
        let raw = CommandMessage::new(CommandId::Unknown(0x42), &[7; 20], 2);
        assert_eq!(raw.params, Value::Null);
        assert_eq!(raw.mailbox(), [7; 20]);
    }

    #[test]
    fn yaw_round_trips() {
        for yaw in [0.0, 1.0, -2.5, 3.1] {
            assert!((Quaternion::yaw(yaw).to_yaw() - yaw).abs() < 1e-9);
        }
    }
}
