//! `rover bridge`: one board on an MQTT broker, under `roverhat/NAME/`.
//!
//! | topic | direction | what |
//! |---|---|---|
//! | `status` | bridge → broker, retained | `{"status":"online",...}` with the link; `{"status":"offline"}` as the last will |
//! | `telemetry` | bridge → broker | a reading at `--rate`, the SDK's field names and SI units |
//! | `command` | broker → bridge | `{"command":"throttle 1=50","id":"..."}`, the CLI's vocabulary |
//! | `reply` | bridge → broker | `{"id":"...","ok":true,...}`: the board's code or the vocabulary's error |
//! | `drive` | broker → bridge | `{"left":L,"right":R,"t":MS}`, refreshed every 100 ms or faster |
//!
//! Every `drive` becomes one Set All Motor Throttles (Finite) (0x0014) with
//! a 250 ms timeout on each motor ([`DRIVE_TIMEOUT`]); motors 1 and 3 are
//! the left side, 2 and 4 the right (D20). The timeouts run on the board
//! (D8), so when drives stop coming, for any reason (the operator, the
//! network, the broker, this process), the motors stop 250 ms after the
//! last one applied, without the bridge doing anything. A drive is never
//! applied late: one whose `t` (Unix time in milliseconds, from the
//! sender's clock) is more than 250 ms old, more than 250 ms ahead, or
//! older than the bridge's latest connection to the broker is dropped and
//! counted ([`judge`]).
//!
//! The blocking SDK client lives on a thread of its own; the MQTT
//! connection on another. When the broker goes away the connection is
//! retried with a backoff ([`backoff`](super::mqtt::backoff)), the
//! subscriptions made again and the status set `online` again. A refused
//! login or subscription (a wrong password, an ACL) ends the bridge with a
//! message saying which.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use clap::Args;
use roverhat::{Error, LinkStats, Reading, Rover, Switch, Throttle, TimedThrottle, Timeout};
use rumqttc::v5::mqttbytes::v5::{Filter, LastWill, Packet, PubAckReason, SubscribeReasonCode};
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::{Client, Connection, Event, MqttOptions};
use rumqttc::Outgoing;
use serde_json::{json, Value};

use super::mqtt::{self, BrokerArgs, ROOT};
use crate::link::LinkArgs;
use crate::output::f32_value;
use crate::{device, interrupt, vocab, Console, Exit, Failure};

/// The board-side timeout of every drive, and the age past which a drive
/// message is dropped.
pub const DRIVE_TIMEOUT_MS: u64 = 250;

/// [`DRIVE_TIMEOUT_MS`] as a duration.
pub const DRIVE_TIMEOUT: Duration = Duration::from_millis(DRIVE_TIMEOUT_MS);

/// Consecutive link failures after which the bridge gives up on the board.
const LINK_FAILURES: u32 = 5;

/// Arguments of `rover bridge`.
#[derive(Debug, Clone, Args)]
pub struct BridgeArgs {
    /// The broker.
    #[command(flatten)]
    pub broker: BrokerArgs,

    /// The rover's name on the broker: its topics are roverhat/NAME/...
    #[arg(long, value_name = "NAME")]
    pub id: String,

    /// Telemetry readings published per second
    #[arg(long, value_name = "HZ", default_value_t = 10.0, value_parser = crate::watch::parse_rate)]
    pub rate: f64,
}

/// The topics of one rover.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `roverhat/NAME/status`.
    pub status: String,
    /// `roverhat/NAME/telemetry`.
    pub telemetry: String,
    /// `roverhat/NAME/command`.
    pub command: String,
    /// `roverhat/NAME/reply`.
    pub reply: String,
    /// `roverhat/NAME/drive`.
    pub drive: String,
}

impl Topics {
    /// The topics of rover `id`.
    #[must_use]
    pub fn new(id: &str) -> Topics {
        let t = |leaf: &str| format!("{ROOT}/{id}/{leaf}");
        Topics {
            status: t("status"),
            telemetry: t("telemetry"),
            command: t("command"),
            reply: t("reply"),
            drive: t("drive"),
        }
    }
}

/// Checks a rover name: 1 to 64 characters, letters, digits, `-`, `_`
/// and `.`, and not `all` (which `rover fleet send` reserves).
///
/// # Errors
/// A message saying what is allowed.
pub fn check_id(id: &str) -> Result<(), String> {
    let ok_chars = id
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if id.is_empty() || id.len() > 64 || !ok_chars {
        return Err(format!(
            "`{id}` is not a rover name: use 1 to 64 letters, digits, `-`, `_` or `.` \
             (it becomes the topic level roverhat/NAME/)"
        ));
    }
    if id == "all" {
        return Err(String::from(
            "`all` is reserved (`rover fleet send all ...` commands every rover); pick another --id",
        ));
    }
    Ok(())
}

/// A drive message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Left side (motors 1 and 3), percent.
    pub left: Throttle,
    /// Right side (motors 2 and 4), percent.
    pub right: Throttle,
    /// When it was sent, Unix milliseconds by the sender's clock.
    pub t_ms: f64,
}

fn throttle_field(v: &Value, name: &str) -> Result<Throttle, String> {
    let x = v
        .get(name)
        .and_then(Value::as_f64)
        .ok_or_else(|| format!("`{name}` is missing or not a number"))?;
    if !(-100.0..=100.0).contains(&x) {
        return Err(format!("`{name}` {x} is out of range -100 to 100"));
    }
    // In range and rounded: the conversion is exact.
    #[allow(clippy::cast_possible_truncation)]
    Throttle::new(x.round() as i64).map_err(|e| format!("`{name}`: {e}"))
}

/// Parses a `drive` payload: `{"left": L, "right": R, "t": MS}`.
///
/// # Errors
/// A message naming the field at fault.
pub fn parse_drive(payload: &[u8]) -> Result<Drive, String> {
    let v: Value =
        serde_json::from_slice(payload).map_err(|e| format!("drive is not JSON: {e}"))?;
    let t_ms = v
        .get("t")
        .and_then(Value::as_f64)
        .filter(|t| t.is_finite())
        .ok_or("`t` (Unix time in milliseconds) is missing or not a number")?;
    Ok(Drive {
        left: throttle_field(&v, "left")?,
        right: throttle_field(&v, "right")?,
        t_ms,
    })
}

/// What becomes of a drive message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Fresh: send it to the board.
    Apply,
    /// Older than the timeout by this many milliseconds of age.
    Stale {
        /// Its age, ms.
        age_ms: f64,
    },
    /// Sent before the bridge's latest connection to the broker.
    BeforeReconnect,
    /// Dated further ahead of this clock than the timeout: the clocks
    /// disagree, and its age cannot be told.
    Ahead {
        /// How far ahead, ms.
        ahead_ms: f64,
    },
}

/// Judges a drive sent at `t_ms`, now `now_ms`, the bridge connected to
/// the broker since `connected_at_ms` (all Unix milliseconds).
#[must_use]
pub fn judge(t_ms: f64, now_ms: f64, connected_at_ms: f64, timeout_ms: f64) -> Verdict {
    let age = now_ms - t_ms;
    if t_ms < connected_at_ms {
        Verdict::BeforeReconnect
    } else if age > timeout_ms {
        Verdict::Stale { age_ms: age }
    } else if -age > timeout_ms {
        Verdict::Ahead { ahead_ms: -age }
    } else {
        Verdict::Apply
    }
}

/// The four motors of a drive, each for `timeout` (D20: 1 and 3 left,
/// 2 and 4 right).
#[must_use]
pub fn drive_motors(d: &Drive, timeout: roverhat::Millis) -> [TimedThrottle; 4] {
    let t = Timeout::After(timeout);
    [
        TimedThrottle::new(d.left, t),
        TimedThrottle::new(d.right, t),
        TimedThrottle::new(d.left, t),
        TimedThrottle::new(d.right, t),
    ]
}

/// A `command` message: the id to answer with and the vocabulary's words.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandMsg {
    /// The `id`, echoed in the reply (`null` when absent).
    pub id: Value,
    /// The command line, e.g. `throttle 1=50`.
    pub command: String,
}

/// Parses a `command` payload. A payload that is not JSON is read as the
/// command line itself (with no id), so `mosquitto_pub -m kill` works.
///
/// # Errors
/// The id (if one was found) and a message.
pub fn parse_command(payload: &[u8]) -> Result<CommandMsg, (Value, String)> {
    let text = std::str::from_utf8(payload)
        .map_err(|_| (Value::Null, String::from("command is not UTF-8")))?;
    match serde_json::from_str::<Value>(text) {
        Ok(Value::Object(o)) => {
            let id = o.get("id").cloned().unwrap_or(Value::Null);
            match o.get("command").and_then(Value::as_str) {
                Some(c) => Ok(CommandMsg {
                    id,
                    command: c.to_owned(),
                }),
                None => Err((
                    id,
                    String::from("`command` is missing or not a string, e.g. {\"command\": \"kill\", \"id\": \"1\"}"),
                )),
            }
        }
        Ok(_) | Err(_) if !text.trim_start().starts_with('{') => Ok(CommandMsg {
            id: Value::Null,
            command: text.trim().to_owned(),
        }),
        _ => Err((Value::Null, String::from("command is not a JSON object"))),
    }
}

/// The reply to a command that could not be run: a usage error of the
/// vocabulary or the message itself.
#[must_use]
pub fn usage_reply(id: &Value, error: &str) -> Value {
    json!({"id": id, "ok": false, "kind": "usage", "error": error})
}

/// The reply to `command` once the board answered (or the link failed).
#[must_use]
pub fn reply_json(
    id: &Value,
    command: &str,
    req: &vocab::Request,
    r: &Result<roverhat::Reply, Error>,
) -> Value {
    let cid = req.command_id();
    match r {
        Ok(reply) => json!({
            "id": id,
            "ok": true,
            "command": command,
            "command_id": cid.value(),
            "response": roverhat::ResponseCode::Success.name(),
            "response_code": 0,
            "latency_ms": reply.latency.as_secs_f64() * 1000.0,
            "attempts": reply.attempts,
        }),
        Err(e) => {
            let code = device::device_code(e);
            let kind = match e.kind() {
                roverhat::ErrorKind::Device => "device",
                roverhat::ErrorKind::Usage => "usage",
                roverhat::ErrorKind::Transport => "transport",
            };
            json!({
                "id": id,
                "ok": false,
                "kind": kind,
                "command": command,
                "command_id": cid.value(),
                "response": code.map(|c| c.name()),
                "response_code": code.map(|c| c.value()),
                "error": e.to_string(),
                "hint": e.hint(),
            })
        }
    }
}

/// What the bridge has done, published with every reading.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Readings handed to the MQTT client.
    pub telemetry: u64,
    /// Readings dropped because the client's queue was full (broker away).
    pub telemetry_dropped: u64,
    /// Commands answered.
    pub commands: u64,
    /// Drives sent to the board.
    pub drives_applied: u64,
    /// Drives dropped: stale, dated ahead, from before a reconnect, or
    /// malformed.
    pub drives_dropped: u64,
}

fn floats(v: [f32; N3]) -> Value {
    Value::Array(v.iter().map(|&x| f32_value(x)).collect())
}
const N3: usize = 3;

/// The link statistics as JSON (the fleet view's columns).
#[must_use]
pub fn link_json(s: &LinkStats) -> Value {
    json!({
        "commands": s.commands_sent,
        "responses": s.responses,
        "timeouts": s.timeouts,
        "retries": s.retries,
        "crc_drops": s.crc_drops,
        "busy": s.busy,
        "latency_p50_ms": s.latency.p50().map(|d| d.as_secs_f64() * 1000.0),
        "latency_p99_ms": s.latency.p99().map(|d| d.as_secs_f64() * 1000.0),
    })
}

/// One reading as a `telemetry` payload.
#[must_use]
pub fn telemetry_json(
    seq: u64,
    t_ms: f64,
    r: &Reading,
    stats: &LinkStats,
    counters: &Counters,
) -> Value {
    let c = r.currents_a();
    json!({
        "seq": seq,
        "t": t_ms,
        "accel_mps2": floats(r.accel_mps2()),
        "gyro_rad_s": floats(r.gyro_rad_s()),
        "tof_m": r.tof_m().map_or(Value::Null, f32_value),
        "currents_a": Value::Array(c.iter().map(|&x| f32_value(x)).collect()),
        "link": link_json(stats),
        "bridge": {
            "telemetry": counters.telemetry,
            "telemetry_dropped": counters.telemetry_dropped,
            "commands": counters.commands,
            "drives_applied": counters.drives_applied,
            "drives_dropped": counters.drives_dropped,
        },
    })
}

/// The retained `status` while the bridge is connected.
#[must_use]
pub fn status_online(id: &str, link: &str, rate: f64, connected_at_ms: f64) -> Value {
    json!({
        "status": "online",
        "id": id,
        "link": link,
        "rate_hz": rate,
        "connected_at": connected_at_ms,
        "drive_timeout_ms": DRIVE_TIMEOUT_MS,
        "version": env!("CARGO_PKG_VERSION"),
    })
}

/// The retained `status` after the bridge: its last will (`reason`
/// `"lost"`) or its own last word.
#[must_use]
pub fn status_offline(id: &str, reason: &str) -> Value {
    json!({"status": "offline", "id": id, "reason": reason})
}

/// What a bridge is told to run.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The rover's name.
    pub id: String,
    /// Readings a second.
    pub rate: f64,
    /// The broker's client options (the last will is set here).
    pub options: MqttOptions,
}

enum Work {
    Command(Vec<u8>),
    Drive { payload: Vec<u8>, epoch: u64 },
}

struct Shared {
    stop: AtomicBool,
    /// Bumped on every connection to the broker.
    epoch: AtomicU64,
    /// Unix ms of the latest connection, as f64 bits.
    connected_at: AtomicU64,
    connected: AtomicBool,
    fatal: Mutex<Option<String>>,
    notes: Mutex<Sender<String>>,
}

impl Shared {
    fn note(&self, text: String) {
        let tx = self.notes.lock().unwrap_or_else(PoisonError::into_inner);
        let _ = tx.send(text);
    }

    fn fail(&self, text: String) {
        let mut f = self.fatal.lock().unwrap_or_else(PoisonError::into_inner);
        if f.is_none() {
            *f = Some(text);
        }
        self.stop.store(true, Ordering::SeqCst);
    }

    fn connected_at(&self) -> f64 {
        f64::from_bits(self.connected_at.load(Ordering::SeqCst))
    }
}

/// A bridge at work: two threads, stopped by [`Running::stop`].
pub struct Running {
    id: String,
    topics: Topics,
    client: Client,
    shared: Arc<Shared>,
    notes: Receiver<String>,
    rover: Option<JoinHandle<()>>,
    mqtt: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Running {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Running")
            .field("id", &self.id)
            .finish_non_exhaustive()
    }
}

/// Starts a bridge for `rover` (named `link` in its status).
#[must_use]
pub fn spawn(rover: Rover, link: String, settings: Settings) -> Running {
    let topics = Topics::new(&settings.id);
    let mut options = settings.options;
    let will = status_offline(&settings.id, "lost").to_string();
    options.set_last_will(LastWill::new(
        topics.status.clone(),
        will,
        QoS::AtLeastOnce,
        true,
        None,
    ));
    let (client, connection) = Client::new(options, 256);
    let (note_tx, notes) = mpsc::channel();
    let shared = Arc::new(Shared {
        stop: AtomicBool::new(false),
        epoch: AtomicU64::new(0),
        connected_at: AtomicU64::new(f64::INFINITY.to_bits()),
        connected: AtomicBool::new(false),
        fatal: Mutex::new(None),
        notes: Mutex::new(note_tx),
    });
    let (work_tx, work_rx) = mpsc::channel();
    let mqtt = {
        let (client, shared, topics) = (client.clone(), Arc::clone(&shared), topics.clone());
        let status = move |at: f64| status_online(&settings.id, &link, settings.rate, at);
        thread::Builder::new()
            .name(format!("mqtt-{}", topics.status))
            .spawn(move || mqtt_loop(connection, &client, &shared, &topics, &status, &work_tx))
            .ok()
    };
    let rover = {
        let (client, shared, topics) = (client.clone(), Arc::clone(&shared), topics.clone());
        let rate = settings.rate;
        thread::Builder::new()
            .name(format!("rover-{}", topics.status))
            .spawn(move || {
                if let Err(e) = rover_loop(rover, &work_rx, &client, &shared, &topics, rate) {
                    shared.fail(e);
                }
            })
            .ok()
    };
    if mqtt.is_none() || rover.is_none() {
        shared.fail(String::from("cannot start the bridge's threads"));
    }
    Running {
        id: topics.status.clone(),
        topics,
        client,
        shared,
        notes,
        rover,
        mqtt,
    }
}

impl Running {
    /// Whether the bridge stopped on its own (a refused login, the board's
    /// link lost).
    #[must_use]
    pub fn failed(&self) -> Option<String> {
        self.shared
            .fatal
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Whether the bridge is connected to the broker now.
    #[must_use]
    pub fn connected(&self) -> bool {
        self.shared.connected.load(Ordering::SeqCst)
    }

    /// Notes for stderr since the last call (connections, retries).
    pub fn notes(&self) -> Vec<String> {
        self.notes.try_iter().collect()
    }

    /// Stops the bridge: the board's motors are killed, the status set
    /// `offline` (reason `stopped`, or the failure), and the broker left.
    /// Waits at most about 2 s for the threads.
    pub fn stop(mut self) -> Option<String> {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.rover.take() {
            let _ = h.join();
        }
        let failure = self.failed();
        let id = self
            .topics
            .status
            .split('/')
            .nth(1)
            .unwrap_or_default()
            .to_owned();
        let reason = failure.as_deref().unwrap_or("stopped");
        let _ = self.client.try_publish(
            self.topics.status.clone(),
            QoS::AtLeastOnce,
            true,
            status_offline(&id, reason).to_string(),
        );
        let _ = self.client.try_disconnect();
        if let Some(h) = self.mqtt.take() {
            let t0 = Instant::now();
            while !h.is_finished() && t0.elapsed() < Duration::from_secs(2) {
                thread::sleep(Duration::from_millis(10));
            }
            if h.is_finished() {
                let _ = h.join();
            }
        }
        failure
    }
}

fn mqtt_loop(
    mut connection: Connection,
    client: &Client,
    shared: &Shared,
    topics: &Topics,
    status: &dyn Fn(f64) -> Value,
    work: &Sender<Work>,
) {
    let mut attempt = 0u32;
    let mut ever = false;
    for event in connection.iter() {
        match event {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                let at = mqtt::now_ms();
                shared.connected_at.store(at.to_bits(), Ordering::SeqCst);
                shared.epoch.fetch_add(1, Ordering::SeqCst);
                shared.connected.store(true, Ordering::SeqCst);
                attempt = 0;
                let subs = [
                    Filter::new(topics.command.clone(), QoS::AtLeastOnce),
                    Filter::new(topics.drive.clone(), QoS::AtMostOnce),
                ];
                let _ = client.try_subscribe_many(subs);
                let _ = client.try_publish(
                    topics.status.clone(),
                    QoS::AtLeastOnce,
                    true,
                    status(at).to_string(),
                );
                shared.note(format!(
                    "{} to the broker; {} online",
                    if ever { "reconnected" } else { "connected" },
                    topics.status.trim_end_matches("/status")
                ));
                ever = true;
            }
            Ok(Event::Incoming(Packet::SubAck(ack))) => {
                if ack
                    .return_codes
                    .iter()
                    .any(|c| !matches!(c, SubscribeReasonCode::Success(_)))
                {
                    shared.fail(format!(
                        "the broker refused the subscription to {} and {}: its ACL must let \
                         this user read them (and write {ROOT}/NAME/status, telemetry and reply); \
                         see docs/fleet.md",
                        topics.command, topics.drive
                    ));
                    let _ = client.try_disconnect();
                }
            }
            Ok(Event::Incoming(Packet::PubAck(ack)))
                if ack.reason == PubAckReason::NotAuthorized =>
            {
                shared.fail(format!(
                    "the broker's ACL refused a message to {ROOT}/{id}/status or reply: it must let \
                     this user write {ROOT}/{id}/status, telemetry and reply, and read command and \
                     drive; see docs/fleet.md",
                    id = topics.status.split('/').nth(1).unwrap_or_default()
                ));
                let _ = client.try_disconnect();
            }
            Ok(Event::Incoming(Packet::Publish(p))) => {
                let item = if p.topic == topics.drive.as_bytes() {
                    Work::Drive {
                        payload: p.payload.to_vec(),
                        epoch: shared.epoch.load(Ordering::SeqCst),
                    }
                } else if p.topic == topics.command.as_bytes() {
                    Work::Command(p.payload.to_vec())
                } else {
                    continue;
                };
                if work.send(item).is_err() {
                    break;
                }
            }
            Ok(Event::Incoming(Packet::Disconnect(_))) => {
                shared.connected.store(false, Ordering::SeqCst);
            }
            Ok(Event::Outgoing(Outgoing::Disconnect)) => break,
            Ok(_) => {}
            Err(e) => {
                shared.connected.store(false, Ordering::SeqCst);
                if let Some(msg) = mqtt::fatal_error(&e) {
                    shared.fail(msg);
                    break;
                }
                if shared.stop.load(Ordering::SeqCst) {
                    break;
                }
                let wait = mqtt::backoff(attempt);
                attempt = attempt.saturating_add(1);
                shared.note(format!(
                    "broker connection: {e}; retrying in {} ms",
                    wait.as_millis()
                ));
                let t0 = Instant::now();
                while t0.elapsed() < wait && !shared.stop.load(Ordering::SeqCst) {
                    thread::sleep(Duration::from_millis(20));
                }
            }
        }
    }
    shared.connected.store(false, Ordering::SeqCst);
}

fn rover_loop(
    mut rover: Rover,
    work: &Receiver<Work>,
    client: &Client,
    shared: &Shared,
    topics: &Topics,
    rate: f64,
) -> Result<(), String> {
    let lost = |e: &Error| format!("the link to the board failed: {e}");
    rover.set_telemetry(Switch::On).map_err(|e| lost(&e))?;
    let timeout = roverhat::Millis::new(DRIVE_TIMEOUT_MS).map_err(|e| e.to_string())?;
    let period = Duration::from_secs_f64(1.0 / rate.clamp(0.1, 1000.0));
    let mut counters = Counters::default();
    let mut failures = 0u32;
    let mut seq = 0u64;
    let mut next = Instant::now();
    let check = |r: Result<(), Error>, failures: &mut u32| -> Result<(), String> {
        match r {
            Err(e) if e.is_transport_error() => {
                *failures += 1;
                if *failures >= LINK_FAILURES {
                    return Err(lost(&e));
                }
                Ok(())
            }
            _ => {
                *failures = 0;
                Ok(())
            }
        }
    };
    while !shared.stop.load(Ordering::SeqCst) {
        let wait = next
            .saturating_duration_since(Instant::now())
            .min(Duration::from_millis(50));
        match work.recv_timeout(wait) {
            Ok(Work::Command(payload)) => {
                counters.commands += 1;
                let (reply, r) = match parse_command(&payload) {
                    Err((id, e)) => (usage_reply(&id, &e), Ok(())),
                    Ok(msg) => {
                        let words: Vec<&str> = msg.command.split_whitespace().collect();
                        match vocab::parse(&words) {
                            Err(e) => (usage_reply(&msg.id, &e.to_string()), Ok(())),
                            Ok(req) => {
                                let r = device::execute(&mut rover, &req);
                                let v = reply_json(&msg.id, &msg.command, &req, &r);
                                (v, r.map(|_| ()))
                            }
                        }
                    }
                };
                let _ = client.try_publish(
                    topics.reply.clone(),
                    QoS::AtLeastOnce,
                    false,
                    reply.to_string(),
                );
                check(r, &mut failures)?;
            }
            Ok(Work::Drive { payload, epoch }) => {
                let verdict = parse_drive(&payload).map(|d| {
                    let v = if epoch == shared.epoch.load(Ordering::SeqCst) {
                        judge(
                            d.t_ms,
                            mqtt::now_ms(),
                            shared.connected_at(),
                            DRIVE_TIMEOUT_MS as f64,
                        )
                    } else {
                        Verdict::BeforeReconnect
                    };
                    (d, v)
                });
                match verdict {
                    Ok((d, Verdict::Apply)) => {
                        counters.drives_applied += 1;
                        let r = rover.set_all_finite(drive_motors(&d, timeout));
                        check(r.map(|_| ()), &mut failures)?;
                    }
                    _ => counters.drives_dropped += 1,
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = Instant::now();
        if now >= next {
            next += period;
            if next < now {
                next = now + period;
            }
            match rover.read_sensors() {
                Ok(reading) => {
                    failures = 0;
                    seq += 1;
                    counters.telemetry += 1;
                    let v = telemetry_json(seq, mqtt::now_ms(), &reading, rover.stats(), &counters);
                    if client
                        .try_publish(
                            topics.telemetry.clone(),
                            QoS::AtMostOnce,
                            false,
                            v.to_string(),
                        )
                        .is_err()
                    {
                        counters.telemetry_dropped += 1;
                    }
                }
                Err(e) => check(Err(e), &mut failures)?,
            }
        }
    }
    // A normal end: stop the motors now rather than at their timeouts
    // (a `throttle` command has none).
    let _ = rover.kill();
    Ok(())
}

/// `rover bridge`: opens the link, bridges it until Ctrl-C.
pub fn run(args: &BridgeArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    if let Err(e) = check_id(&args.id) {
        return con.fail(&Failure::Usage(e));
    }
    let options = match args.broker.options(&format!("roverhat-bridge-{}", args.id)) {
        Ok(o) => o,
        Err(f) => return con.fail(&f),
    };
    let rover = match link.open() {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    interrupt::install();
    let name = rover.link_name();
    let url = args.broker.mqtt.clone();
    let running = spawn(
        rover,
        name.clone(),
        Settings {
            id: args.id.clone(),
            rate: args.rate,
            options,
        },
    );
    let banner = if json {
        format!(
            "{}\n",
            json!({"event": "bridge", "id": args.id, "link": name, "broker": url})
        )
    } else {
        format!(
            "bridging {name} to {url} as {ROOT}/{}/ (Ctrl-C stops)\n",
            args.id
        )
    };
    con.print(&banner);
    while !interrupt::requested() && running.failed().is_none() {
        for n in running.notes() {
            con.note(&format!("{n}\n"));
        }
        thread::sleep(Duration::from_millis(50));
    }
    for n in running.notes() {
        con.note(&format!("{n}\n"));
    }
    match running.stop() {
        None => Exit::Success,
        Some(msg) => {
            // A refused login, subscription or message, TLS, or the board's
            // link: all failures of a link (exit 3).
            con.note(&format!("error: {msg}\n"));
            Exit::Transport
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_and_names() {
        let t = Topics::new("r1");
        assert_eq!(t.status, "roverhat/r1/status");
        assert_eq!(t.drive, "roverhat/r1/drive");
        assert!(check_id("lab-3.a_b").is_ok());
        for bad in ["", "a/b", "a+", "#", "all", "a b", &"x".repeat(65)] {
            assert!(check_id(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn drives_parse_and_check_their_fields() {
        let d = parse_drive(br#"{"left": 50, "right": -20.4, "t": 1000.5}"#).unwrap();
        assert_eq!((d.left.get(), d.right.get(), d.t_ms), (50, -20, 1000.5));
        for (bad, needle) in [
            (&br#"{"left": 50, "right": 0}"#[..], "`t`"),
            (br#"{"left": 150, "right": 0, "t": 1}"#, "out of range"),
            (br#"{"right": 0, "t": 1}"#, "`left`"),
            (br#"{"left": "x", "right": 0, "t": 1}"#, "`left`"),
            (b"nope", "not JSON"),
        ] {
            let e = parse_drive(bad).unwrap_err();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn drives_are_never_applied_late() {
        let connected = 10_000.0;
        assert_eq!(judge(20_000.0, 20_100.0, connected, 250.0), Verdict::Apply);
        assert_eq!(judge(20_000.0, 20_250.0, connected, 250.0), Verdict::Apply);
        assert_eq!(
            judge(20_000.0, 20_251.0, connected, 250.0),
            Verdict::Stale { age_ms: 251.0 }
        );
        // Sent before the latest connection, even if young.
        assert_eq!(
            judge(9_990.0, 10_050.0, connected, 250.0),
            Verdict::BeforeReconnect
        );
        assert_eq!(
            judge(30_000.0, 20_000.0, connected, 250.0),
            Verdict::Ahead { ahead_ms: 10_000.0 }
        );
        // Not connected yet: the connection time is +inf, nothing applies.
        assert_eq!(
            judge(1.0, 1.0, f64::INFINITY, 250.0),
            Verdict::BeforeReconnect
        );
    }

    #[test]
    fn drives_set_both_sides_with_the_timeout() {
        let d = Drive {
            left: Throttle::new(40).unwrap(),
            right: Throttle::new(-30).unwrap(),
            t_ms: 0.0,
        };
        let m = drive_motors(&d, roverhat::Millis::new(250).unwrap());
        let percents: Vec<i8> = m.iter().map(|t| t.throttle.get()).collect();
        assert_eq!(percents, [40, -30, 40, -30]);
        assert!(m.iter().all(|t| t.timeout.to_wire() == 250));
    }

    #[test]
    fn commands_parse() {
        let c = parse_command(br#"{"command": "throttle 1=50", "id": "a7"}"#).unwrap();
        assert_eq!(c.command, "throttle 1=50");
        assert_eq!(c.id, json!("a7"));
        let c = parse_command(b"kill").unwrap();
        assert_eq!((c.command.as_str(), &c.id), ("kill", &Value::Null));
        let (id, e) = parse_command(br#"{"id": 3}"#).unwrap_err();
        assert_eq!(id, json!(3));
        assert!(e.contains("`command`"), "{e}");
        assert!(parse_command(b"{broken").is_err());
        assert!(parse_command(&[0xff, 0xfe]).is_err());
    }

    #[test]
    fn replies_carry_the_id_and_the_code() {
        let req = vocab::parse(&["throttle", "1=50"]).unwrap();
        let ok = roverhat::Reply {
            command: req.command_id(),
            reading: None,
            latency: Duration::from_micros(1500),
            attempts: 1,
        };
        let v = reply_json(&json!("x1"), "throttle 1=50", &req, &Ok(ok));
        assert_eq!(v["id"], "x1");
        assert_eq!(v["ok"], true);
        assert_eq!(v["response"], "SUCCESS");
        assert_eq!(v["command_id"], 3);
        let u = usage_reply(&json!("x2"), "bad");
        assert_eq!(
            (u["id"].as_str(), u["kind"].as_str()),
            (Some("x2"), Some("usage"))
        );
        let off = status_offline("r1", "lost");
        assert_eq!(off["status"], "offline");
        let on = status_online("r1", "twin", 10.0, 5.0);
        assert_eq!(
            (on["status"].as_str(), on["link"].as_str()),
            (Some("online"), Some("twin"))
        );
    }
}
