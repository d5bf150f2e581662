//! The device commands: `rover throttle 1=50 2=-100`, `rover kill`,
//! `rover telemetry on`, ... and `rover send COMMAND` for any word of the
//! vocabulary.
//!
//! Each command line is parsed with [`crate::vocab`] before the link is
//! opened, so a value out of range is refused with exit status 2 and
//! nothing is sent, not even a connection made. Then the command goes to
//! the board through the SDK's [`Rover`] (one command in flight, retries
//! only where a repeat is harmless), and the answer is printed:
//!
//! - text: the command and response code, the round-trip time, and, when
//!   the answer carries sensor values (telemetry on, D14), every field
//!   with its unit;
//! - JSON (`--json`): one object with the same facts; `sensors` is `null`
//!   while telemetry is off or over BLE, whose answers carry none.
//!
//! A device answer other than `SUCCESS` exits 1 (with `--json` the object
//! is still printed, `"ok": false`); link failures exit 3. After Set
//! Peripheral State, Set Motor CSA Gains and System Reset the board
//! reboots (D10); the output says when, and the next `rover` command that
//! meets the reset window waits it out.

use clap::{Args, Subcommand};
use roverhat::{Error, Reply, Rover};
use roverhat_protocol::ResponseCode;
use serde_json::{Map, Value};

use crate::link::LinkArgs;
use crate::output::{millis_text, millis_value, sensor_json, sensor_lines};
use crate::vocab::{self, Request};
use crate::{Console, Exit, Failure};

/// `--json` output of a command the board refused.
#[derive(serde::Serialize)]
struct DeviceRefusal {
    link: String,
    command_id: u16,
    command: &'static str,
    response_code: u16,
    response: &'static str,
    ok: bool,
    error: String,
    hint: Option<&'static str>,
    kind: &'static str,
    exit_code: u8,
}

/// The device commands of `rover`, one per word of the vocabulary.
#[derive(Debug, Clone, Subcommand)]
pub enum DeviceCommand {
    /// Set motor throttles, e.g. `throttle 1=50 2=-100`.
    #[command(
        about = "Set motor throttles: M=PCT[@DURATION] ..., e.g. `throttle 1=50 2=-100`",
        after_help = vocab::GRAMMAR
    )]
    Throttle(Words),
    /// Stop every motor (0x0007)
    #[command(after_help = vocab::GRAMMAR)]
    Kill(Words),
    /// Turn sensor data in the board's answers on or off: `telemetry on|off`
    #[command(after_help = vocab::GRAMMAR)]
    Telemetry(Words),
    /// Enable or disable the MODI (TOF) module: `peripheral modi on|off`; the board resets
    #[command(after_help = vocab::GRAMMAR)]
    Peripheral(Words),
    /// Set the game-controller stick dead zones: `dead-zones LX LY RX RY`
    #[command(name = "dead-zones", after_help = vocab::GRAMMAR)]
    DeadZones(Words),
    /// Set the current-sense gains: `csa-gains G1 G2 G3 G4`; the board resets
    #[command(name = "csa-gains", after_help = vocab::GRAMMAR)]
    CsaGains(Words),
    /// Reset the board (0x0015); it reboots 1 s after answering
    #[command(after_help = vocab::GRAMMAR)]
    Reset(Words),
    /// Do nothing (0x0016); the answer carries the sensors when telemetry is on
    #[command(after_help = vocab::GRAMMAR)]
    Nop(Words),
    /// Send any command id with raw mailbox bytes: `raw ID [HEX ...]`
    #[command(after_help = vocab::GRAMMAR)]
    Raw(Words),
}

impl DeviceCommand {
    /// The vocabulary word and the arguments after it.
    #[must_use]
    pub fn words(&self) -> (&'static str, &[String]) {
        let (word, w) = match self {
            DeviceCommand::Throttle(w) => ("throttle", w),
            DeviceCommand::Kill(w) => ("kill", w),
            DeviceCommand::Telemetry(w) => ("telemetry", w),
            DeviceCommand::Peripheral(w) => ("peripheral", w),
            DeviceCommand::DeadZones(w) => ("dead-zones", w),
            DeviceCommand::CsaGains(w) => ("csa-gains", w),
            DeviceCommand::Reset(w) => ("reset", w),
            DeviceCommand::Nop(w) => ("nop", w),
            DeviceCommand::Raw(w) => ("raw", w),
        };
        (word, &w.args)
    }
}

/// The arguments after a device command's name, as the vocabulary reads
/// them.
#[derive(Debug, Clone, Args)]
pub struct Words {
    /// The command's arguments (see the vocabulary below)
    #[arg(value_name = "ARGS", num_args = 0.., allow_negative_numbers = true)]
    pub args: Vec<String>,
}

/// Runs `rover WORD ARGS...`: parses the words, then sends them.
pub fn run_words(
    word: &str,
    args: &[String],
    link: &LinkArgs,
    json: bool,
    con: &mut Console<'_>,
) -> Exit {
    let mut words = vec![word.to_owned()];
    words.extend(args.iter().cloned());
    match vocab::parse(&words) {
        Ok(req) => send(&req, link, json, con),
        Err(e) => con.fail(&Failure::Usage(e.to_string())),
    }
}

/// Opens the link, sends `req` and prints the answer.
pub fn send(req: &Request, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let mut rover = match link.open() {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    match execute(&mut rover, req) {
        Ok(reply) => {
            let text = if json {
                format!("{}\n", Value::Object(reply_json(&rover, req, &reply)))
            } else {
                reply_text(req, &reply)
            };
            con.print(&text);
            if link.sim && !json {
                if let Some(what) = lost_with_the_twin(req) {
                    con.note(&sim_note(what));
                }
            }
            Exit::Success
        }
        Err(e) => {
            if json {
                if let Some(code) = device_code(&e) {
                    let v = DeviceRefusal {
                        link: rover.link_name(),
                        command_id: req.command_id().value(),
                        command: req.command_id().name(),
                        response_code: code.value(),
                        response: code.name(),
                        ok: false,
                        error: e.to_string(),
                        hint: e.hint(),
                        kind: "device",
                        exit_code: Exit::Invalid.code(),
                    };
                    con.print(&format!("{}\n", crate::output::to_json(&v)));
                    con.json_told();
                }
            }
            con.fail(&Failure::Sdk(e))
        }
    }
}

/// What a command changes that the one-command twin of `--sim` throws
/// away when the command ends, if anything.
#[must_use]
pub fn lost_with_the_twin(req: &Request) -> Option<&'static str> {
    use roverhat_protocol::CommandId as Id;
    match req.command_id() {
        Id::ControlTelemetry if req.frame().mailbox.first() == Some(&1) => {
            Some("telemetry being on")
        }
        Id::SetPeripheralState => Some("the stored MODI setting"),
        Id::SetCsaGains => Some("the stored CSA gains"),
        Id::SetDeadZones => Some("the stored dead zones"),
        _ => None,
    }
}

/// The note printed once after a `--sim` command whose effect ends with
/// its twin.
#[must_use]
pub fn sim_note(what: &str) -> String {
    format!(
        "note: --sim runs an in-process twin that lives for this one command; {what} ends with \
         it, and the next `rover --sim` starts a fresh board. For a twin that lasts, run \
         `rover sim --pty-link ./rover.pty` in another terminal and use `rover --port ./rover.pty ...`\n"
    )
}

/// Sends a request, typed or raw.
///
/// # Errors
/// The SDK's error.
pub fn execute(rover: &mut Rover, req: &Request) -> Result<Reply, Error> {
    match req {
        Request::Command(c) => rover.send(*c),
        Request::Raw(f) => rover.send_raw(f.command_id, f.mailbox),
    }
}

/// The response code behind a device error.
#[must_use]
pub fn device_code(e: &Error) -> Option<ResponseCode> {
    match e {
        Error::InvalidParam { .. } => Some(ResponseCode::InvParam),
        Error::InvalidCommand { .. } => Some(ResponseCode::InvCmd),
        Error::Busy { .. } => Some(ResponseCode::Busy),
        Error::Failure { .. } => Some(ResponseCode::Failure),
        Error::UnknownCode { code, .. } => Some(ResponseCode::from(*code)),
        _ => None,
    }
}

/// Milliseconds from a successful answer to the reset it schedules (D10).
pub use roverhat::protocol::effect::reset_after_ms;

pub(crate) fn reply_text(req: &Request, reply: &Reply) -> String {
    let id = req.command_id();
    let mut text = format!(
        "{id}: {} in {}",
        ResponseCode::Success,
        millis_text(reply.latency)
    );
    if reply.attempts > 1 {
        text.push_str(&format!(" ({} attempts)", reply.attempts));
    }
    text.push('\n');
    if let Some(reading) = reply.reading.filter(|r| !r.is_blank()) {
        text.push_str(&sensor_lines(&reading.raw));
    }
    if let Some(ms) = reset_after_ms(id) {
        text.push_str(&format!(
            "the board resets {ms} ms after this answer (D10); until then it answers BUSY to \
             everything but NOP and Kill, and telemetry is off after it (D12)\n"
        ));
    }
    text
}

pub(crate) fn reply_json(rover: &Rover, req: &Request, reply: &Reply) -> Map<String, Value> {
    let id = req.command_id();
    let mut m = Map::new();
    m.insert("link".into(), rover.link_name().into());
    m.insert("command_id".into(), id.value().into());
    m.insert("command".into(), id.name().into());
    m.insert("response_code".into(), ResponseCode::Success.value().into());
    m.insert("response".into(), ResponseCode::Success.name().into());
    m.insert("ok".into(), true.into());
    m.insert("attempts".into(), reply.attempts.into());
    m.insert("latency_ms".into(), millis_value(reply.latency));
    let (telemetry, sensors) = match reply.reading {
        None => (Value::Null, Value::Null),
        Some(r) if r.is_blank() => (false.into(), Value::Null),
        Some(r) => (true.into(), Value::Object(sensor_json(&r.raw))),
    };
    m.insert("telemetry".into(), telemetry);
    m.insert("sensors".into(), sensors);
    if let Some(ms) = reset_after_ms(id) {
        m.insert("reset_after_ms".into(), ms.into());
    }
    m
}
