//! `rover fleet`: every rover on a broker, and commands to any of them.
//!
//! - `rover fleet --mqtt URL`: a live table of every rover seen on the
//!   broker (its retained `status`, the age of its last `telemetry`, the
//!   rate it arrives at, and the link statistics the bridge publishes),
//!   refreshed every second; `--json` prints one object a refresh,
//!   `--once` a single one after `--wait`.
//! - `rover fleet --mqtt URL send NAME COMMAND...`: one command of the
//!   vocabulary to rover NAME through its bridge, and its reply; `send all
//!   COMMAND...` to every rover whose status is `online`.
//! - `rover fleet --mqtt URL drive NAME LEFT RIGHT`: drive messages every
//!   100 ms for `--for` (1 s); the motors stop 250 ms after the last.
//!
//! The exit status of `send` is the worst of the replies': 1 for a device
//! error code, 2 for a command the vocabulary refuses (checked here before
//! anything is sent), 3 for no reply in time or no rover online.

use std::collections::{BTreeMap, VecDeque};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread;
use std::time::{Duration, Instant};

use clap::{Args, Subcommand};
use rumqttc::v5::mqttbytes::v5::{Filter, Packet, PubAckReason, SubscribeReasonCode};
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::{Client, Event, MqttOptions};
use serde_json::{json, Value};

use super::bridge::{check_id, Topics};
use super::mqtt::{self, BrokerArgs, ROOT};
use crate::link::{parse_timeout, LinkArgs};
use crate::{interrupt, vocab, Console, Exit, Failure};

/// Arguments of `rover fleet`.
#[derive(Debug, Clone, Args)]
pub struct FleetArgs {
    /// The broker.
    #[command(flatten)]
    pub broker: BrokerArgs,

    /// Print one table (or JSON object) after listening for --wait, then exit
    #[arg(long)]
    pub once: bool,

    /// How long to listen for the rovers on the broker (--once, `send all`)
    #[arg(long, value_name = "DURATION", default_value = "1s", value_parser = parse_timeout)]
    pub wait: Duration,

    /// Stop the live view after this long
    #[arg(long, value_name = "DURATION", value_parser = parse_timeout)]
    pub duration: Option<Duration>,

    /// Send a command or drive instead of watching.
    #[command(subcommand)]
    pub action: Option<FleetAction>,
}

/// `rover fleet send` and `rover fleet drive`.
#[derive(Debug, Clone, Subcommand)]
pub enum FleetAction {
    /// Send a command of the vocabulary to rover NAME (or `all`) and print the reply
    #[command(after_help = vocab::GRAMMAR)]
    Send {
        /// The rover, or `all` for every rover online
        name: String,
        /// The command, e.g. `kill` or "throttle 1=50"
        #[arg(required = true, num_args = 1.., allow_negative_numbers = true, trailing_var_arg = true)]
        command: Vec<String>,
        /// How long to wait for each reply
        #[arg(long, value_name = "DURATION", default_value = "3s", value_parser = parse_timeout)]
        timeout: Duration,
    },
    /// Drive rover NAME: LEFT and RIGHT in percent, refreshed every 100 ms for --for
    Drive {
        /// The rover
        name: String,
        /// Left side throttle, -100..=100
        #[arg(allow_negative_numbers = true)]
        left: i64,
        /// Right side throttle, -100..=100
        #[arg(allow_negative_numbers = true)]
        right: i64,
        /// How long to drive
        #[arg(long = "for", value_name = "DURATION", default_value = "1s", value_parser = parse_timeout)]
        duration: Duration,
    },
}

/// The field `key` of `v`, `null` when absent.
#[must_use]
pub fn field<'a>(v: &'a Value, key: &str) -> &'a Value {
    v.get(key).unwrap_or(&Value::Null)
}

/// The rover name and leaf of a topic `roverhat/NAME/LEAF`.
#[must_use]
pub fn split_topic(topic: &str) -> Option<(&str, &str)> {
    let mut it = topic.split('/');
    match (it.next(), it.next(), it.next(), it.next()) {
        (Some(root), Some(name), Some(leaf), None) if root == ROOT && !name.is_empty() => {
            Some((name, leaf))
        }
        _ => None,
    }
}

/// What the fleet view knows of one rover.
#[derive(Debug, Clone, Default)]
pub struct Entry {
    /// `online`, `offline`, or `?` before any status.
    pub status: String,
    /// The link, from the status.
    pub link: String,
    /// Why it is offline (`lost`: the last will; `stopped`).
    pub reason: String,
    /// When the last telemetry arrived.
    pub last_telemetry: Option<Instant>,
    /// Arrival times in the last 5 s (for the rate).
    arrivals: VecDeque<Instant>,
    /// The last telemetry message.
    pub telemetry: Value,
}

/// Every rover seen, by name.
#[derive(Debug, Clone, Default)]
pub struct FleetState {
    /// The rovers.
    pub rovers: BTreeMap<String, Entry>,
}

const RATE_WINDOW: Duration = Duration::from_secs(5);

impl FleetState {
    /// Takes in one message; returns the rover it was about.
    pub fn update(&mut self, topic: &str, payload: &[u8], now: Instant) -> Option<String> {
        let (name, leaf) = split_topic(topic)?;
        let v: Value = serde_json::from_slice(payload).ok()?;
        match leaf {
            "status" => {
                let e = self.rovers.entry(name.to_owned()).or_default();
                e.status = field(&v, "status").as_str().unwrap_or("?").to_owned();
                if let Some(l) = field(&v, "link").as_str() {
                    e.link = l.to_owned();
                }
                e.reason = field(&v, "reason").as_str().unwrap_or("").to_owned();
            }
            "telemetry" => {
                let e = self.rovers.entry(name.to_owned()).or_default();
                if e.status.is_empty() {
                    e.status = String::from("?");
                }
                e.last_telemetry = Some(now);
                e.arrivals.push_back(now);
                while e
                    .arrivals
                    .front()
                    .is_some_and(|t| now.saturating_duration_since(*t) > RATE_WINDOW)
                {
                    e.arrivals.pop_front();
                }
                e.telemetry = v;
            }
            _ => return None,
        }
        Some(name.to_owned())
    }

    /// The names whose status is `online`.
    #[must_use]
    pub fn online(&self) -> Vec<String> {
        self.rovers
            .iter()
            .filter(|(_, e)| e.status == "online")
            .map(|(n, _)| n.clone())
            .collect()
    }

    /// One JSON object a rover.
    #[must_use]
    pub fn rows(&self, now: Instant) -> Vec<Value> {
        self.rovers
            .iter()
            .map(|(name, e)| {
                let age = e
                    .last_telemetry
                    .map(|t| now.saturating_duration_since(t).as_secs_f64());
                let t = &e.telemetry;
                json!({
                    "id": name,
                    "status": e.status,
                    "reason": e.reason,
                    "link": e.link,
                    "telemetry_age_s": age,
                    "telemetry_hz": rate(&e.arrivals, now),
                    "seq": field(t, "seq"),
                    "accel_mps2": field(t, "accel_mps2"),
                    "tof_m": field(t, "tof_m"),
                    "currents_a": field(t, "currents_a"),
                    "link_stats": field(t, "link"),
                    "bridge": field(t, "bridge"),
                })
            })
            .collect()
    }

    /// The table for people.
    #[must_use]
    pub fn table(&self, now: Instant) -> String {
        let mut s = format!(
            "{:<16} {:<8} {:>7} {:>6} {:>8} {:>8} {:>6} {:>9}  {}\n",
            "NAME", "STATUS", "AGE(s)", "HZ", "CMDS", "TIMEOUTS", "RETRY", "P50(ms)", "LINK"
        );
        for row in self.rows(now) {
            let num = |v: &Value| {
                v.as_u64()
                    .map_or_else(|| String::from("-"), |n| n.to_string())
            };
            let age = field(&row, "telemetry_age_s")
                .as_f64()
                .map_or_else(|| String::from("-"), |a| format!("{a:.1}"));
            let hz = field(&row, "telemetry_hz")
                .as_f64()
                .map_or_else(|| String::from("-"), |h| format!("{h:.1}"));
            let l = field(&row, "link_stats");
            let p50 = field(l, "latency_p50_ms")
                .as_f64()
                .map_or_else(|| String::from("-"), |p| format!("{p:.2}"));
            let mut status = field(&row, "status").as_str().unwrap_or("?").to_owned();
            if let Some(r) = field(&row, "reason").as_str().filter(|r| !r.is_empty()) {
                status = format!("{status}:{r}");
            }
            s.push_str(&format!(
                "{:<16} {:<8} {:>7} {:>6} {:>8} {:>8} {:>6} {:>9}  {}\n",
                field(&row, "id").as_str().unwrap_or(""),
                status,
                age,
                hz,
                num(field(l, "commands")),
                num(field(l, "timeouts")),
                num(field(l, "retries")),
                p50,
                field(&row, "link").as_str().unwrap_or(""),
            ));
        }
        if self.rovers.is_empty() {
            s.push_str("(no rover seen yet)\n");
        }
        s
    }
}

/// Messages a second over the arrivals of the last window (the age
/// column tells a rover that went quiet).
fn rate(arrivals: &VecDeque<Instant>, _now: Instant) -> Option<f64> {
    let (first, last) = (arrivals.front()?, arrivals.back()?);
    let span = last.saturating_duration_since(*first).as_secs_f64();
    if arrivals.len() < 2 || span <= 0.0 {
        return None;
    }
    #[allow(clippy::cast_precision_loss)]
    Some((arrivals.len() - 1) as f64 / span)
}

/// What the listener's thread reports.
#[derive(Debug)]
pub enum Heard {
    /// Connected and subscribed.
    Ready,
    /// A message.
    Message {
        /// Its topic.
        topic: String,
        /// Its payload.
        payload: Vec<u8>,
    },
    /// The connection failed for good (login refused, ACL).
    Fatal(String),
    /// The broker cannot be reached (retrying).
    Retrying(String),
    /// The broker's ACL refused a message this client published.
    Refused,
}

/// An MQTT client subscribed to some topics, its events on a channel.
pub struct Listener {
    /// The client, for publishing.
    pub client: Client,
    /// What was heard.
    pub heard: Receiver<Heard>,
}

impl std::fmt::Debug for Listener {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Listener").finish_non_exhaustive()
    }
}

impl Listener {
    /// Connects with `options` and subscribes to `topics` (again after
    /// every reconnection).
    ///
    /// # Errors
    /// [`Failure::Usage`] if the thread cannot start.
    pub fn start(options: MqttOptions, topics: Vec<String>) -> Result<Listener, Failure> {
        let (client, mut connection) = Client::new(options, 1024);
        let (tx, heard) = mpsc::channel();
        let sub = client.clone();
        thread::Builder::new()
            .name(String::from("mqtt-listener"))
            .spawn(move || {
                let mut attempt = 0u32;
                for event in connection.iter() {
                    let sent = match event {
                        Ok(Event::Incoming(Packet::ConnAck(_))) => {
                            attempt = 0;
                            let filters = topics
                                .iter()
                                .map(|t| Filter::new(t.clone(), QoS::AtLeastOnce));
                            let _ = sub.try_subscribe_many(filters);
                            Ok(())
                        }
                        Ok(Event::Incoming(Packet::SubAck(ack))) => {
                            if ack
                                .return_codes
                                .iter()
                                .any(|c| !matches!(c, SubscribeReasonCode::Success(_)))
                            {
                                let _ = tx.send(Heard::Fatal(format!(
                                    "the broker refused the subscription to {}: its ACL must let this user read them (see docs/fleet.md)",
                                    topics.join(", ")
                                )));
                                break;
                            }
                            tx.send(Heard::Ready)
                        }
                        Ok(Event::Incoming(Packet::PubAck(ack)))
                            if ack.reason == PubAckReason::NotAuthorized =>
                        {
                            tx.send(Heard::Refused)
                        }
                        Ok(Event::Incoming(Packet::Publish(p))) => tx.send(Heard::Message {
                            topic: String::from_utf8_lossy(&p.topic).into_owned(),
                            payload: p.payload.to_vec(),
                        }),
                        Ok(Event::Outgoing(rumqttc::Outgoing::Disconnect)) => break,
                        Ok(_) => Ok(()),
                        Err(e) => {
                            if let Some(m) = mqtt::fatal_error(&e) {
                                let _ = tx.send(Heard::Fatal(m));
                                break;
                            }
                            let wait = mqtt::backoff(attempt);
                            attempt = attempt.saturating_add(1);
                            let r = tx.send(Heard::Retrying(format!("broker connection: {e}")));
                            thread::sleep(wait);
                            r
                        }
                    };
                    if sent.is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| Failure::Usage(format!("cannot start the MQTT thread: {e}")))?;
        Ok(Listener { client, heard })
    }

    /// Waits until subscribed, at most `timeout`; messages heard meanwhile
    /// go to `on_message`.
    ///
    /// # Errors
    /// A message for a refused login or subscription, or a broker that did
    /// not answer in time.
    pub fn ready(
        &self,
        timeout: Duration,
        mut on_message: impl FnMut(String, Vec<u8>),
    ) -> Result<(), String> {
        let t0 = Instant::now();
        let mut last = String::new();
        loop {
            let left = timeout.saturating_sub(t0.elapsed());
            match self.heard.recv_timeout(left) {
                Ok(Heard::Ready) => return Ok(()),
                Ok(Heard::Message { topic, payload }) => on_message(topic, payload),
                Ok(Heard::Fatal(m)) => return Err(m),
                Ok(Heard::Retrying(m)) => last = m,
                Ok(Heard::Refused) => {}
                Err(_) => {
                    return Err(format!(
                        "no answer from the broker within {:.0} s{}",
                        timeout.as_secs_f64(),
                        if last.is_empty() {
                            String::new()
                        } else {
                            format!(" ({last})")
                        }
                    ))
                }
            }
        }
    }
}

fn client_id(what: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("roverhat-fleet-{what}-{}-{nanos:x}", std::process::id())
}

const CONNECT_WAIT: Duration = Duration::from_secs(10);

/// `rover fleet`.
pub fn run(args: &FleetArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    if link.any() {
        return con.fail(&Failure::Usage(String::from(
            "rover fleet talks to rovers through the broker; drop the link flags",
        )));
    }
    match &args.action {
        None => view(args, json, con),
        Some(FleetAction::Send {
            name,
            command,
            timeout,
        }) => send(args, name, &command.join(" "), *timeout, json, con),
        Some(FleetAction::Drive {
            name,
            left,
            right,
            duration,
        }) => drive(args, name, *left, *right, *duration, con),
    }
}

fn view(args: &FleetArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let options = match args.broker.options(&client_id("view")) {
        Ok(o) => o,
        Err(f) => return con.fail(&f),
    };
    let topics = vec![format!("{ROOT}/+/status"), format!("{ROOT}/+/telemetry")];
    let listener = match Listener::start(options, topics) {
        Ok(l) => l,
        Err(f) => return con.fail(&f),
    };
    let mut state = FleetState::default();
    if let Err(m) = listener.ready(CONNECT_WAIT, |t, p| {
        state.update(&t, &p, Instant::now());
    }) {
        return con.fail(&Failure::Sdk(roverhat::Error::from_io(
            &args.broker.mqtt,
            std::io::Error::other(m),
        )));
    }
    interrupt::install();
    let t0 = Instant::now();
    let mut next = if args.once {
        t0 + args.wait
    } else {
        t0 + Duration::from_millis(300)
    };
    loop {
        let now = Instant::now();
        if now >= next {
            let text = if json {
                format!(
                    "{}\n",
                    json!({"t": mqtt::now_ms(), "rovers": state.rows(now)})
                )
            } else if con.is_tty() && !args.once {
                format!("\x1b[H\x1b[2J{}", state.table(now))
            } else {
                format!("{}\n", state.table(now))
            };
            if !con.print(&text) || args.once {
                break;
            }
            next = now + Duration::from_secs(1);
        }
        if interrupt::requested() || args.duration.is_some_and(|d| t0.elapsed() >= d) {
            break;
        }
        match listener.heard.recv_timeout(
            next.saturating_duration_since(Instant::now())
                .min(Duration::from_millis(100)),
        ) {
            Ok(Heard::Message { topic, payload }) => {
                state.update(&topic, &payload, Instant::now());
            }
            Ok(Heard::Fatal(m)) => return con.fail(&Failure::Usage(m)),
            Ok(Heard::Retrying(m)) => con.note(&format!("{m}; retrying\n")),
            Ok(Heard::Ready | Heard::Refused) | Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    let _ = listener.client.try_disconnect();
    Exit::Success
}

/// The exit status a reply stands for.
#[must_use]
pub fn reply_exit(reply: &Value) -> Exit {
    if field(reply, "ok") == true {
        return Exit::Success;
    }
    match field(reply, "kind").as_str() {
        Some("device") => Exit::Invalid,
        Some("usage") => Exit::Usage,
        _ => Exit::Transport,
    }
}

/// A reply as a line of text.
#[must_use]
pub fn reply_text(name: &str, reply: &Value) -> String {
    if field(reply, "ok") == true {
        let id = field(reply, "command_id")
            .as_u64()
            .and_then(|n| u16::try_from(n).ok())
            .map(roverhat::CommandId::from);
        let what = id.map_or_else(|| String::from("command"), |i| i.to_string());
        format!(
            "{name}: {what}: SUCCESS in {:.2} ms\n",
            field(reply, "latency_ms").as_f64().unwrap_or(0.0)
        )
    } else {
        format!(
            "{name}: error: {}\n",
            field(reply, "error")
                .as_str()
                .unwrap_or("the bridge gave no reason")
        )
    }
}

fn worse(a: Exit, b: Exit) -> Exit {
    let rank = |e: Exit| match e {
        Exit::Success => 0,
        Exit::Invalid => 1,
        Exit::Usage => 2,
        Exit::Transport => 3,
    };
    if rank(b) > rank(a) {
        b
    } else {
        a
    }
}

fn send(
    args: &FleetArgs,
    name: &str,
    command: &str,
    timeout: Duration,
    json: bool,
    con: &mut Console<'_>,
) -> Exit {
    let words: Vec<&str> = command.split_whitespace().collect();
    if let Err(e) = vocab::parse(&words) {
        return con.fail(&Failure::Usage(e.to_string()));
    }
    let all = name == "all";
    if !all {
        if let Err(e) = check_id(name) {
            return con.fail(&Failure::Usage(e));
        }
    }
    let options = match args.broker.options(&client_id("send")) {
        Ok(o) => o,
        Err(f) => return con.fail(&f),
    };
    let topics = if all {
        vec![format!("{ROOT}/+/status"), format!("{ROOT}/+/reply")]
    } else {
        let t = Topics::new(name);
        vec![t.status, t.reply]
    };
    let listener = match Listener::start(options, topics) {
        Ok(l) => l,
        Err(f) => return con.fail(&f),
    };
    let mut state = FleetState::default();
    let mut replies: BTreeMap<String, Value> = BTreeMap::new();
    let take =
        |state: &mut FleetState, replies: &mut BTreeMap<String, Value>, t: &str, p: &[u8]| {
            if let Some((n, "reply")) = split_topic(t) {
                if let Ok(v) = serde_json::from_slice::<Value>(p) {
                    if let Some(id) = field(&v, "id").as_str() {
                        replies.insert(id.to_owned(), v);
                    }
                }
                let _ = n;
            } else {
                state.update(t, p, Instant::now());
            }
        };
    if let Err(m) = listener.ready(CONNECT_WAIT, |t, p| take(&mut state, &mut replies, &t, &p)) {
        return con.fail(&Failure::Sdk(roverhat::Error::from_io(
            &args.broker.mqtt,
            std::io::Error::other(m),
        )));
    }
    let targets = if all {
        // Retained statuses arrive at once; give them --wait.
        let t0 = Instant::now();
        while t0.elapsed() < args.wait {
            if let Ok(Heard::Message { topic, payload }) =
                listener.heard.recv_timeout(Duration::from_millis(20))
            {
                take(&mut state, &mut replies, &topic, &payload);
            }
        }
        let online = state.online();
        if online.is_empty() {
            con.note("error: no rover is online on this broker (rover fleet lists those seen)\n");
            return Exit::Transport;
        }
        online
    } else {
        vec![name.to_owned()]
    };
    let base = client_id("cmd");
    let mut pending: BTreeMap<String, String> = BTreeMap::new();
    for (i, target) in targets.iter().enumerate() {
        let id = format!("{base}-{i}");
        let msg = json!({"command": command, "id": id});
        if listener
            .client
            .try_publish(
                Topics::new(target).command,
                QoS::AtLeastOnce,
                false,
                msg.to_string(),
            )
            .is_err()
        {
            con.note(&format!(
                "error: {target}: the MQTT client's queue is full\n"
            ));
            continue;
        }
        pending.insert(id, target.clone());
    }
    let t0 = Instant::now();
    let mut exit = Exit::Success;
    while !pending.is_empty() && t0.elapsed() < timeout {
        let done: Vec<String> = pending
            .keys()
            .filter(|id| replies.contains_key(*id))
            .cloned()
            .collect();
        for id in done {
            if let (Some(target), Some(reply)) = (pending.remove(&id), replies.get(&id)) {
                let mut out = reply.clone();
                if let Some(o) = out.as_object_mut() {
                    o.insert(String::from("rover"), json!(target));
                }
                con.print(&if json {
                    format!("{out}\n")
                } else {
                    reply_text(&target, reply)
                });
                exit = worse(exit, reply_exit(reply));
            }
        }
        match listener.heard.recv_timeout(Duration::from_millis(20)) {
            Ok(Heard::Message { topic, payload }) => {
                take(&mut state, &mut replies, &topic, &payload);
            }
            Ok(Heard::Refused) => {
                con.note(&format!(
                    "error: the broker's ACL refused the command to {}: this user may not \
                     write it (see docs/fleet.md)\n",
                    if all {
                        format!("{ROOT}/+/command")
                    } else {
                        Topics::new(name).command
                    }
                ));
                return Exit::Transport;
            }
            _ => {}
        }
    }
    for target in pending.values() {
        let status = state
            .rovers
            .get(target)
            .map_or("never seen", |e| e.status.as_str());
        con.note(&format!(
            "error: no reply from {target} within {:.1} s (its status: {status}); \
             is its bridge running? `rover fleet --mqtt URL` lists rovers\n",
            timeout.as_secs_f64()
        ));
        exit = Exit::Transport;
    }
    let _ = listener.client.try_disconnect();
    thread::sleep(Duration::from_millis(20));
    exit
}

fn drive(
    args: &FleetArgs,
    name: &str,
    left: i64,
    right: i64,
    duration: Duration,
    con: &mut Console<'_>,
) -> Exit {
    if let Err(e) = check_id(name) {
        return con.fail(&Failure::Usage(e));
    }
    for (side, v) in [("LEFT", left), ("RIGHT", right)] {
        if !(-100..=100).contains(&v) {
            return con.fail(&Failure::Usage(format!(
                "{side} {v} is out of range -100 to 100"
            )));
        }
    }
    let options = match args.broker.options(&client_id("drive")) {
        Ok(o) => o,
        Err(f) => return con.fail(&f),
    };
    let listener = match Listener::start(options, vec![Topics::new(name).status]) {
        Ok(l) => l,
        Err(f) => return con.fail(&f),
    };
    if let Err(m) = listener.ready(CONNECT_WAIT, |_, _| {}) {
        return con.fail(&Failure::Sdk(roverhat::Error::from_io(
            &args.broker.mqtt,
            std::io::Error::other(m),
        )));
    }
    interrupt::install();
    let topic = Topics::new(name).drive;
    let t0 = Instant::now();
    let mut sent = 0u64;
    while t0.elapsed() < duration && !interrupt::requested() {
        let msg = json!({"left": left, "right": right, "t": mqtt::now_ms()});
        if listener
            .client
            .try_publish(topic.clone(), QoS::AtMostOnce, false, msg.to_string())
            .is_ok()
        {
            sent += 1;
        }
        thread::sleep(Duration::from_millis(100));
    }
    con.print(&format!(
        "{name}: {sent} drive messages in {:.1} s; the motors stop 250 ms after the last\n",
        t0.elapsed().as_secs_f64()
    ));
    let _ = listener.client.try_disconnect();
    thread::sleep(Duration::from_millis(50));
    Exit::Success
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_split() {
        assert_eq!(split_topic("roverhat/r1/status"), Some(("r1", "status")));
        assert_eq!(split_topic("roverhat//status"), None);
        assert_eq!(split_topic("other/r1/status"), None);
        assert_eq!(split_topic("roverhat/r1/a/b"), None);
    }

    #[test]
    fn the_view_follows_status_and_telemetry() {
        let mut s = FleetState::default();
        let t0 = Instant::now();
        s.update(
            "roverhat/r1/status",
            br#"{"status":"online","link":"twin"}"#,
            t0,
        );
        for i in 0..11u64 {
            let p = json!({"seq": i, "link": {"commands": i, "timeouts": 0, "retries": 0, "latency_p50_ms": 0.5}});
            s.update(
                "roverhat/r1/telemetry",
                p.to_string().as_bytes(),
                t0 + Duration::from_millis(100 * i),
            );
        }
        s.update(
            "roverhat/r2/status",
            br#"{"status":"offline","reason":"lost"}"#,
            t0,
        );
        assert_eq!(s.online(), ["r1"]);
        let now = t0 + Duration::from_millis(1500);
        let rows = s.rows(now);
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0]["seq"], 10);
        let age = rows[0]["telemetry_age_s"].as_f64().unwrap();
        assert!((age - 0.5).abs() < 1e-6, "{age}");
        let hz = rows[0]["telemetry_hz"].as_f64().unwrap();
        assert!((hz - 10.0).abs() < 0.5, "{hz}");
        let table = s.table(now);
        assert!(table.contains("offline:lost"), "{table}");
        assert!(table.lines().nth(1).unwrap().starts_with("r1 "), "{table}");
        // Garbage is ignored.
        assert_eq!(s.update("roverhat/r3/status", b"{", now), None);
    }

    #[test]
    fn replies_map_to_exits() {
        assert_eq!(reply_exit(&json!({"ok": true})), Exit::Success);
        assert_eq!(
            reply_exit(&json!({"ok": false, "kind": "device"})),
            Exit::Invalid
        );
        assert_eq!(
            reply_exit(&json!({"ok": false, "kind": "usage"})),
            Exit::Usage
        );
        assert_eq!(reply_exit(&json!({"ok": false})), Exit::Transport);
        let t = reply_text(
            "r1",
            &json!({"ok": true, "command_id": 7, "latency_ms": 0.25}),
        );
        assert!(
            t.starts_with("r1: 0x0007") && t.contains("SUCCESS in 0.25 ms"),
            "{t}"
        );
        assert_eq!(worse(Exit::Invalid, Exit::Success), Exit::Invalid);
    }
}
