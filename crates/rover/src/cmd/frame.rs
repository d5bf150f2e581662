//! `rover frame`: encode and decode UART frames without a board.
//!
//! `encode` turns the command vocabulary ([`crate::vocab`]) into the 27
//! bytes of a command frame, printed in the vendor guide's `0xEF 0xBE ...`
//! notation so it can be pasted into a serial terminal. `decode` goes the
//! other way for both frame kinds: it tells a command frame (27 bytes) from
//! a response frame (39 bytes) by length, checks preamble and checksum
//! (D1), and names every field with its unit.
//!
//! A frame that is damaged (wrong length, no preamble, bad checksum) or that
//! the board would refuse (unknown id, D5; parameter out of range, D6-D9) is
//! reported on stderr with exit status 1. For the last two the fields are
//! still printed, each bad one marked, because seeing them is the point of
//! decoding.

use clap::{Args, Subcommand};
use roverhat_protocol::command::{CsaGain, Mailbox, Motor, MAILBOX_LEN};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{
    CommandFrame, ResponseFrame, COMMAND_FRAME_LEN, PREAMBLE, RESPONSE_FRAME_LEN,
};
use roverhat_protocol::{CommandId, Error, ResponseCode};
use serde_json::{json, Map, Value};

use crate::output::{f32_value, line, sensor_json, sensor_lines};
use crate::vocab::{CommandWords, GRAMMAR};
use crate::{hex, Report};

/// `rover frame encode --json`.
#[derive(serde::Serialize)]
struct Encoded {
    command_id: u16,
    bytes: Vec<u8>,
}

/// The subcommands of `rover frame`.
#[derive(Debug, Clone, Subcommand)]
pub enum FrameCommand {
    /// Print the 27-byte command frame of COMMAND in the guide's hex notation
    #[command(after_help = GRAMMAR)]
    Encode(EncodeArgs),
    /// Explain a command (27-byte) or response (39-byte) frame given in hex
    Decode(DecodeArgs),
}

/// Arguments of `rover frame encode`.
#[derive(Debug, Clone, Args)]
pub struct EncodeArgs {
    /// The command to encode.
    #[command(flatten)]
    pub command: CommandWords,
}

/// Arguments of `rover frame decode`.
#[derive(Debug, Clone, Args)]
pub struct DecodeArgs {
    /// The frame's bytes: `0xEF 0xBE ...`, `EF BE ...` or `EFBEADDE...`,
    /// in one or many arguments; commas are allowed. `-` or nothing reads
    /// them from stdin (`rover frame encode kill | rover frame decode`).
    #[arg(value_name = "HEX", num_args = 0..)]
    pub hex: Vec<String>,
}

/// Runs a `rover frame` subcommand.
#[must_use]
pub fn run(cmd: &FrameCommand, json: bool) -> Report {
    match cmd {
        FrameCommand::Encode(args) => encode(args, json),
        FrameCommand::Decode(args) if args.hex.is_empty() || args.hex == ["-"] => {
            match read_stdin() {
                Ok(words) => decode(&words, json),
                Err(m) => Report::usage(&m),
            }
        }
        FrameCommand::Decode(args) => decode(&args.hex, json),
    }
}

/// The most stdin `frame decode` reads: far more than any frame written in hex.
const STDIN_LIMIT: u64 = 64 * 1024;

/// The words of a frame piped in on stdin.
fn read_stdin() -> Result<Vec<String>, String> {
    use std::io::{IsTerminal, Read};
    let stdin = std::io::stdin();
    if stdin.is_terminal() {
        return Err(String::from(
            "give the frame's bytes in hex (e.g. `rover frame decode EF BE AD DE ...`), or pipe \
             them in: `rover frame encode kill | rover frame decode`",
        ));
    }
    let mut text = String::new();
    stdin
        .lock()
        .take(STDIN_LIMIT)
        .read_to_string(&mut text)
        .map_err(|e| format!("cannot read the frame from stdin: {e}"))?;
    Ok(text.split_whitespace().map(str::to_owned).collect())
}

/// `rover frame encode`: the frame of the command, or a usage error.
#[must_use]
pub fn encode(args: &EncodeArgs, json: bool) -> Report {
    match args.command.request() {
        Err(e) => Report::usage(&e.to_string()),
        Ok(req) => {
            let bytes = req.frame().to_bytes();
            if json {
                let v = Encoded {
                    command_id: req.command_id().value(),
                    bytes: bytes.to_vec(),
                };
                Report::ok(format!("{}\n", crate::output::to_json(&v)))
            } else {
                Report::ok(format!("{}\n", hex::guide_notation(&bytes)))
            }
        }
    }
}

/// `rover frame decode`: explains the frame written in `hex_args`.
#[must_use]
pub fn decode<S: AsRef<str>>(hex_args: &[S], json: bool) -> Report {
    let decoded = match hex::parse(hex_args) {
        Ok(bytes) => decode_bytes(&bytes),
        Err(e) => Decoded::failed(format!("not a frame: {e}"), Map::new()),
    };
    decoded.report(json)
}

/// One decoded field: a label and value for people, keys for JSON.
struct Param {
    label: String,
    text: String,
    json: Vec<(String, Value)>,
    /// The allowed values, when this field's value is not one of them.
    problem: Option<&'static str>,
}

impl Param {
    fn new(label: impl Into<String>, text: impl Into<String>) -> Param {
        Param {
            label: label.into(),
            text: text.into(),
            json: Vec::new(),
            problem: None,
        }
    }

    fn key(mut self, key: impl Into<String>, value: impl Into<Value>) -> Param {
        self.json.push((key.into(), value.into()));
        self
    }

    fn invalid_unless(mut self, ok: bool, allowed: &'static str) -> Param {
        if !ok {
            self.problem = Some(allowed);
        }
        self
    }
}

/// The outcome of decoding some bytes.
struct Decoded {
    text: String,
    json: Map<String, Value>,
    error: Option<String>,
}

impl Decoded {
    fn failed(error: String, mut json: Map<String, Value>) -> Decoded {
        json.insert("error".into(), Value::String(error.clone()));
        json.insert("valid".into(), Value::Bool(false));
        Decoded {
            text: String::new(),
            json,
            error: Some(error),
        }
    }

    fn report(mut self, as_json: bool) -> Report {
        if self.error.is_some() {
            // The failure's object under --json ([`crate::errors`]).
            self.json.insert("ok".into(), false.into());
            self.json.insert("kind".into(), "invalid".into());
            self.json
                .insert("exit_code".into(), crate::Exit::Invalid.code().into());
        }
        let stdout = if as_json {
            format!("{}\n", Value::Object(self.json))
        } else {
            self.text
        };
        match self.error {
            None => Report::ok(stdout),
            Some(e) => Report::invalid(stdout, &e),
        }
    }
}

fn decode_bytes(bytes: &[u8]) -> Decoded {
    let mut base = Map::new();
    base.insert("length".into(), bytes.len().into());
    let kind = match bytes.len() {
        0 => return Decoded::failed("no bytes given".into(), base),
        COMMAND_FRAME_LEN => "command",
        RESPONSE_FRAME_LEN => "response",
        n => {
            return Decoded::failed(
                format!(
                    "wrong length: {n} bytes (a command frame has {COMMAND_FRAME_LEN}, a response frame {RESPONSE_FRAME_LEN})"
                ),
                base,
            )
        }
    };
    base.insert("kind".into(), kind.into());
    let start = bytes.get(..4).unwrap_or(&[]);
    if start != PREAMBLE {
        return Decoded::failed(
            format!(
                "missing preamble: the frame starts {}, not {}",
                hex::guide_notation(start),
                hex::guide_notation(&PREAMBLE)
            ),
            base,
        );
    }
    let (body, received) = match bytes.get(4..) {
        Some([body @ .., crc]) => (body, *crc),
        _ => (&[][..], 0),
    };
    let computed = xor8(body);
    base.insert(
        "crc".into(),
        json!({"received": received, "computed": computed, "valid": received == computed}),
    );
    if received != computed {
        return Decoded::failed(
            format!(
                "bad CRC: the frame carries 0x{received:02X} but its bytes 4 to {} give 0x{computed:02X}; a receiver drops it (D1, D3)",
                bytes.len() - 2
            ),
            base,
        );
    }
    let header = format!(
        "{kind} frame: {} bytes, CRC 0x{received:02X} (valid)\n",
        bytes.len()
    );
    if kind == "command" {
        match CommandFrame::parse(bytes) {
            Ok(f) => command_report(&f, header, base),
            Err(e) => Decoded::failed(e.to_string(), base),
        }
    } else {
        match ResponseFrame::parse(bytes) {
            Ok(f) => response_report(&f, bytes, header, base),
            Err(e) => Decoded::failed(e.to_string(), base),
        }
    }
}

fn command_report(frame: &CommandFrame, header: String, mut json: Map<String, Value>) -> Decoded {
    let id = frame.command_id;
    let mut text = header;
    line(&mut text, "command", &id_text(id));
    line(&mut text, "mailbox", &hex::plain(&frame.mailbox));
    json.insert("command_id".into(), id.value().into());
    json.insert("command".into(), id.name().into());
    json.insert("known".into(), id.is_known().into());
    json.insert("mailbox".into(), frame.mailbox.to_vec().into());

    let params = command_params(id, &frame.mailbox);
    if id.is_known() && params.is_empty() {
        line(&mut text, "parameters", "none");
    }
    let mut map = Map::new();
    for p in &params {
        let value = match p.problem {
            None => p.text.clone(),
            Some(allowed) => format!("{}  <- INVALID, allowed: {allowed}", p.text),
        };
        line(&mut text, &p.label, &value);
        for (k, v) in &p.json {
            map.insert(k.clone(), v.clone());
        }
    }
    json.insert("params".into(), Value::Object(map));
    let invalid: Vec<Value> = params
        .iter()
        .filter_map(|p| {
            p.problem
                .map(|allowed| json!({"field": p.label, "value": p.text, "allowed": allowed}))
        })
        .collect();
    json.insert("invalid_params".into(), invalid.into());

    let used = used_len(id);
    if id.is_known()
        && frame
            .mailbox
            .get(used..)
            .is_some_and(|r| r.iter().any(|&b| b != 0))
    {
        line(
            &mut text,
            "unused mailbox bytes",
            &format!("{used} to 19 are not all zero (ignored on receipt, D2)"),
        );
    }

    let error = match frame.command() {
        Ok(_) => None,
        Err(Error::UnknownCommand(raw)) => Some(format!(
            "unknown command id 0x{raw:04X}; the board answers INV_CMD (D5)"
        )),
        Err(e) => Some(crate::errors::tidy(&format!(
            "{e}; the board answers INV_PARAM (D6)"
        ))),
    };
    json.insert("valid".into(), error.is_none().into());
    if let Some(e) = &error {
        text.push_str(&format!("INVALID: {e}\n"));
        json.insert("error".into(), e.clone().into());
    }
    Decoded { text, json, error }
}

fn id_text(id: CommandId) -> String {
    if id.is_known() {
        format!("0x{:04X} {}", id.value(), id.name())
    } else {
        format!("0x{:04X} (unknown)", id.value())
    }
}

/// Number of mailbox bytes the command uses.
fn used_len(id: CommandId) -> usize {
    match id {
        CommandId::SetMotor1
        | CommandId::SetMotor2
        | CommandId::SetMotor3
        | CommandId::SetMotor4
        | CommandId::ControlTelemetry => 1,
        CommandId::SetMotors12 | CommandId::SetMotors34 | CommandId::SetPeripheralState => 2,
        CommandId::SetAll | CommandId::SetCsaGains => 4,
        CommandId::SetDeadZones => 8,
        CommandId::SetAllFinite => MAILBOX_LEN,
        CommandId::KillAll | CommandId::SystemReset | CommandId::Nop | CommandId::Unknown(_) => 0,
    }
}

fn byte(mb: &Mailbox, i: usize) -> u8 {
    mb.get(i).copied().unwrap_or(0)
}

const THROTTLE_RANGE: &str = "-100 to 100 %";

fn throttle_param(mb: &Mailbox, at: usize, motor: Motor) -> Param {
    let v = i8::from_le_bytes([byte(mb, at)]);
    let n = motor.number();
    Param::new(format!("motor {n} throttle"), format!("{v} %"))
        .key(format!("motor{n}_throttle_pct"), v)
        .invalid_unless((-100..=100).contains(&v), THROTTLE_RANGE)
}

/// Every field of the mailbox of `id`, each checked against its range.
fn command_params(id: CommandId, mb: &Mailbox) -> Vec<Param> {
    use Motor::{M1, M2, M3, M4};
    match id {
        CommandId::SetMotor1 => vec![throttle_param(mb, 0, M1)],
        CommandId::SetMotor2 => vec![throttle_param(mb, 0, M2)],
        CommandId::SetMotor3 => vec![throttle_param(mb, 0, M3)],
        CommandId::SetMotor4 => vec![throttle_param(mb, 0, M4)],
        CommandId::SetMotors12 => vec![throttle_param(mb, 0, M1), throttle_param(mb, 1, M2)],
        CommandId::SetMotors34 => vec![throttle_param(mb, 0, M3), throttle_param(mb, 1, M4)],
        CommandId::SetAll => Motor::ALL
            .iter()
            .map(|&m| throttle_param(mb, m.index(), m))
            .collect(),
        CommandId::SetAllFinite => Motor::ALL
            .iter()
            .flat_map(|&m| finite_params(mb, m))
            .collect(),
        CommandId::SetPeripheralState => {
            let pid = byte(mb, 0);
            let state = byte(mb, 1);
            let (name, pname) = match pid {
                0 => ("MODI", Value::from("MODI")),
                _ => ("unknown", Value::Null),
            };
            vec![
                Param::new("peripheral id", format!("0x{pid:02X} ({name})"))
                    .key("peripheral_id", pid)
                    .key("peripheral", pname)
                    .invalid_unless(pid == 0, "0x00 (MODI)"),
                switch_param(
                    "peripheral state",
                    "peripheral_state",
                    state,
                    "enabled",
                    "disabled",
                ),
            ]
        }
        CommandId::SetDeadZones => {
            let names = [
                ("left stick X", "left_x"),
                ("left stick Y", "left_y"),
                ("right stick X", "right_x"),
                ("right stick Y", "right_y"),
            ];
            names
                .iter()
                .enumerate()
                .map(|(i, (label, key))| {
                    let v = u16::from_le_bytes([byte(mb, 2 * i), byte(mb, 2 * i + 1)]);
                    Param::new(format!("{label} dead zone"), format!("+/-{v}"))
                        .key(format!("{key}_dead_zone"), v)
                })
                .collect()
        }
        CommandId::SetCsaGains => Motor::ALL
            .iter()
            .map(|&m| {
                let code = byte(mb, m.index());
                let n = m.number();
                let p = Param::new(format!("motor {n} CSA gain"), gain_text(code))
                    .key(format!("motor{n}_csa_gain_code"), code);
                match CsaGain::from_code(code) {
                    Ok(g) => p
                        .key(
                            format!("motor{n}_csa_gain_v_per_a"),
                            f32_value(g.volts_per_amp()),
                        )
                        .key(
                            format!("motor{n}_csa_full_scale_a"),
                            f32_value(g.full_scale_amps()),
                        ),
                    Err(_) => p.invalid_unless(false, "code 0 to 3"),
                }
            })
            .collect(),
        CommandId::ControlTelemetry => {
            vec![switch_param(
                "telemetry",
                "telemetry",
                byte(mb, 0),
                "on",
                "off",
            )]
        }
        CommandId::KillAll | CommandId::SystemReset | CommandId::Nop | CommandId::Unknown(_) => {
            Vec::new()
        }
    }
}

fn switch_param(label: &str, key: &str, v: u8, on: &str, off: &str) -> Param {
    let (word, flag) = match v {
        0 => (off, Value::Bool(false)),
        1 => (on, Value::Bool(true)),
        _ => ("invalid", Value::Null),
    };
    Param::new(label, format!("{v} ({word})"))
        .key(key.to_owned(), v)
        .key(format!("{key}_on"), flag)
        .invalid_unless(v <= 1, "0 or 1")
}

fn gain_text(code: u8) -> String {
    match CsaGain::from_code(code) {
        Ok(g) => format!(
            "code {code}: {:?} V/A, full scale +/-{} A",
            g.volts_per_amp(),
            g.full_scale_amps()
        ),
        Err(_) => format!("code {code}"),
    }
}

fn finite_params(mb: &Mailbox, m: Motor) -> Vec<Param> {
    let at = m.index() * 5;
    let n = m.number();
    let raw = i32::from_le_bytes([
        byte(mb, at + 1),
        byte(mb, at + 2),
        byte(mb, at + 3),
        byte(mb, at + 4),
    ]);
    let mut throttle = throttle_param(mb, at, m);
    let (text, mode) = match raw {
        -1 => ("-1 (unchanged)".to_owned(), "unchanged"),
        0 => ("0 (indefinitely)".to_owned(), "indefinitely"),
        t if t > 0 => (format!("{t} ms{}", seconds(t)), "timed"),
        t => (format!("{t} ms"), "invalid"),
    };
    if raw == -1 {
        // D8: the throttle of an unchanged motor is ignored, whatever it is.
        throttle.problem = None;
        throttle.text.push_str(" (ignored)");
    }
    let timeout = Param::new(format!("motor {n} timeout"), text)
        .key(format!("motor{n}_timeout_ms"), raw)
        .key(format!("motor{n}_mode"), mode)
        .invalid_unless(
            raw >= -1,
            "-1 (unchanged), 0 (indefinitely) or 1 to 2147483647 ms",
        );
    vec![throttle, timeout]
}

/// " (5 s)" for timeouts of a second or more.
fn seconds(ms: i32) -> String {
    if ms < 1000 {
        return String::new();
    }
    let s = f64::from(ms) / 1000.0;
    format!(" ({s} s)")
}

fn response_report(
    frame: &ResponseFrame,
    bytes: &[u8],
    header: String,
    mut json: Map<String, Value>,
) -> Decoded {
    let id = frame.command_id;
    let code = frame.code;
    let mut text = header;
    line(&mut text, "command", &id_text(id));
    line(&mut text, "response", &code_text(code));
    json.insert("command_id".into(), id.value().into());
    json.insert("command".into(), id.name().into());
    json.insert("response_code".into(), code.value().into());
    json.insert("response".into(), code.name().into());

    let s = &frame.sensors;
    text.push_str(&sensor_lines(s));
    let sensors = sensor_json(s);
    let all_zero = bytes.get(8..38).is_some_and(|b| b.iter().all(|&x| x == 0));
    if all_zero {
        line(&mut text, "sensors", "all zero (telemetry off, D14)");
    }
    json.insert("sensors".into(), Value::Object(sensors));
    json.insert("sensors_zero".into(), all_zero.into());
    json.insert("valid".into(), true.into());
    Decoded {
        text,
        json,
        error: None,
    }
}

fn code_text(code: ResponseCode) -> String {
    let meaning = match code {
        ResponseCode::Success => "carried out",
        ResponseCode::Busy => "busy, waiting for a reset (D10)",
        ResponseCode::InvParam => "a parameter is out of range, nothing changed (D6)",
        ResponseCode::InvCmd => "unknown command id (D5)",
        ResponseCode::Failure => "could not be carried out (D11)",
        ResponseCode::Unknown(_) => "not a code of the board",
    };
    format!("0x{:04X} {}: {meaning}", code.value(), code.name())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::decimal_value;
    use roverhat_protocol::command::Command;

    /// A small deterministic generator for mailboxes.
    fn lcg(state: &mut u64) -> u8 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (*state >> 56) as u8
    }

    #[test]
    fn field_checks_agree_with_the_protocol_crate() {
        let mut state = 7;
        for round in 0..4000 {
            let id = CommandId::ALL[round % CommandId::ALL.len()];
            let mut mb = [0u8; MAILBOX_LEN];
            for b in &mut mb {
                // Small values often, so valid mailboxes show up too.
                let r = lcg(&mut state);
                *b = if r < 160 { r % 5 } else { r };
            }
            if round % 3 == 0 {
                // Timeout -1 for some motors of 0x0014.
                mb[1..5].copy_from_slice(&[0xFF; 4]);
            }
            let params = command_params(id, &mb);
            let flagged = params.iter().any(|p| p.problem.is_some());
            let rejected = Command::decode(id, &mb).is_err();
            assert_eq!(flagged, rejected, "{id} {mb:02X?}");
        }
    }

    #[test]
    fn decimal_json() {
        assert_eq!(f32_value(0.825).to_string(), "0.825");
        assert_eq!(f32_value(f32::NAN), Value::Null);
        assert_eq!(f32_value(f32::INFINITY), Value::Null);
        assert_eq!(decimal_value("-2.928").to_string(), "-2.928");
    }

    #[test]
    fn used_lengths_match_encodings() {
        // A command's encoding never puts a non-zero byte past its used length.
        let cmds = [
            Command::SetMotor1(roverhat_protocol::command::Throttle::MIN),
            Command::SetMotors34([roverhat_protocol::command::Throttle::MIN; 2]),
            Command::SetCsaGains([CsaGain::G2; 4]),
            Command::SetDeadZones(roverhat_protocol::command::DeadZones {
                left_x: 0xFFFF,
                left_y: 0xFFFF,
                right_x: 0xFFFF,
                right_y: 0xFFFF,
            }),
        ];
        for c in cmds {
            let mb = c.encode_mailbox();
            let used = used_len(c.id());
            assert!(mb[used..].iter().all(|&b| b == 0), "{c:?}");
            assert_ne!(mb[used - 1], 0, "{c:?}");
        }
    }
}
