//! The arguments of each command of the vocabulary: one parser a
//! command, each naming the argument at fault and what it allows.

use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Millis, Motor, Peripheral, Switch, Throttle, TimedThrottle,
    Timeout, MAILBOX_LEN,
};
use roverhat_protocol::frame::CommandFrame;
use roverhat_protocol::CommandId;

use super::{
    parse_duration, VocabError, DURATION_ALLOWED, GAIN_ALLOWED, THROTTLE_ALLOWED, THROTTLE_USAGE,
};

pub(super) fn no_args(
    command: &'static str,
    usage: &'static str,
    args: &[&str],
    cmd: Command,
) -> Result<Command, VocabError> {
    if args.is_empty() {
        Ok(cmd)
    } else {
        Err(VocabError::Arity {
            command,
            usage,
            got: args.len(),
        })
    }
}

fn invalid(
    command: &'static str,
    arg: &str,
    problem: impl Into<String>,
    allowed: &'static str,
) -> VocabError {
    VocabError::Invalid {
        command,
        arg: arg.to_owned(),
        problem: problem.into(),
        allowed,
    }
}

pub(super) fn throttle(args: &[&str]) -> Result<Command, VocabError> {
    if args.is_empty() {
        return Err(VocabError::Arity {
            command: "throttle",
            usage: THROTTLE_USAGE,
            got: 0,
        });
    }
    let mut slots: [Option<(Throttle, Option<Millis>)>; 4] = [None; 4];
    let mut any_duration = false;
    for &arg in args {
        let (motor, pct, duration) = throttle_arg(arg)?;
        let slot = slots
            .get_mut(motor.index())
            .ok_or_else(|| invalid("throttle", arg, "no such motor", THROTTLE_ALLOWED))?;
        if slot.is_some() {
            return Err(invalid(
                "throttle",
                arg,
                format!("motor {} is named twice", motor.number()),
                "each motor 1 to 4 at most once",
            ));
        }
        any_duration |= duration.is_some();
        *slot = Some((pct, duration));
    }
    let t = |i: usize| slots.get(i).copied().flatten().map(|(t, _)| t);
    let named: Vec<bool> = slots.iter().map(Option::is_some).collect();
    if !any_duration {
        let simple = match (named.as_slice(), t(0), t(1), t(2), t(3)) {
            ([true, false, false, false], Some(a), _, _, _) => Some(Command::SetMotor1(a)),
            ([false, true, false, false], _, Some(b), _, _) => Some(Command::SetMotor2(b)),
            ([true, true, false, false], Some(a), Some(b), _, _) => {
                Some(Command::SetMotors12([a, b]))
            }
            ([false, false, true, false], _, _, Some(c), _) => Some(Command::SetMotor3(c)),
            ([false, false, false, true], _, _, _, Some(d)) => Some(Command::SetMotor4(d)),
            ([false, false, true, true], _, _, Some(c), Some(d)) => {
                Some(Command::SetMotors34([c, d]))
            }
            ([true, true, true, true], Some(a), Some(b), Some(c), Some(d)) => {
                Some(Command::SetAll([a, b, c, d]))
            }
            _ => None,
        };
        if let Some(cmd) = simple {
            return Ok(cmd);
        }
    }
    let mut motors = [TimedThrottle::UNCHANGED; 4];
    for (m, slot) in motors.iter_mut().zip(slots) {
        if let Some((throttle, duration)) = slot {
            let timeout = duration.map_or(Timeout::Forever, Timeout::After);
            *m = TimedThrottle::new(throttle, timeout);
        }
    }
    Ok(Command::SetAllFinite(motors))
}

fn throttle_arg(arg: &str) -> Result<(Motor, Throttle, Option<Millis>), VocabError> {
    let Some((motor, rest)) = arg.split_once('=') else {
        return Err(invalid(
            "throttle",
            arg,
            "expected M=PCT or M=PCT@DURATION",
            THROTTLE_ALLOWED,
        ));
    };
    let number: i64 = motor.parse().map_err(|_| {
        invalid(
            "throttle",
            arg,
            format!("motor '{}' is not a number", crate::errors::clip(motor)),
            "motors 1 to 4",
        )
    })?;
    let motor = Motor::from_number(number).map_err(|_| {
        invalid(
            "throttle",
            arg,
            format!("there is no motor {number}"),
            "motors 1 to 4",
        )
    })?;
    let (pct, duration) = match rest.split_once('@') {
        Some((p, d)) => (p, Some(d)),
        None => (rest, None),
    };
    let pct_digits = pct.strip_suffix('%').unwrap_or(pct);
    let value: i64 = pct_digits.parse().map_err(|_| {
        let unsigned = pct_digits.trim_start_matches(['+', '-']);
        let problem = if !unsigned.is_empty() && unsigned.bytes().all(|b| b.is_ascii_digit()) {
            "is out of range"
        } else {
            "is not a whole number"
        };
        invalid(
            "throttle",
            arg,
            format!(
                "motor {} throttle '{}' {problem}",
                motor.number(),
                crate::errors::clip(pct)
            ),
            "-100 to 100 %",
        )
    })?;
    let throttle = Throttle::new(value).map_err(|_| {
        invalid(
            "throttle",
            arg,
            format!("motor {} throttle {value} is out of range", motor.number()),
            "-100 to 100 %",
        )
    })?;
    let duration = match duration {
        None => None,
        Some(d) => Some(parse_duration(d).map_err(|p| {
            invalid(
                "throttle",
                arg,
                format!("motor {}: {p}", motor.number()),
                DURATION_ALLOWED,
            )
        })?),
    };
    Ok((motor, throttle, duration))
}

fn switch(command: &'static str, arg: &str) -> Result<Switch, VocabError> {
    if arg.eq_ignore_ascii_case("on") {
        Ok(Switch::On)
    } else if arg.eq_ignore_ascii_case("off") {
        Ok(Switch::Off)
    } else {
        Err(invalid(command, arg, "expected on or off", "on, off"))
    }
}

pub(super) fn telemetry(args: &[&str]) -> Result<Command, VocabError> {
    match args {
        [arg] => Ok(Command::ControlTelemetry(switch("telemetry", arg)?)),
        _ => Err(VocabError::Arity {
            command: "telemetry",
            usage: "telemetry on|off",
            got: args.len(),
        }),
    }
}

pub(super) fn peripheral(args: &[&str]) -> Result<Command, VocabError> {
    match args {
        [name, state] => {
            if !(name.eq_ignore_ascii_case("modi") || *name == "0" || *name == "0x00") {
                return Err(invalid(
                    "peripheral",
                    name,
                    "unknown peripheral",
                    "modi (peripheral id 0)",
                ));
            }
            Ok(Command::SetPeripheralState {
                peripheral: Peripheral::Modi,
                state: switch("peripheral", state)?,
            })
        }
        _ => Err(VocabError::Arity {
            command: "peripheral",
            usage: "peripheral modi on|off",
            got: args.len(),
        }),
    }
}

/// An unsigned integer, decimal or `0x` hex. `Err(true)` when it is a
/// number too big for `u64`, `Err(false)` when it is not a number.
fn uint(text: &str) -> Result<u64, bool> {
    let (digits, radix) = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(h) => (h, 16),
        None => (text, 10),
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_digit(radix)) {
        return Err(false);
    }
    u64::from_str_radix(digits, radix).map_err(|_| true)
}

pub(super) fn dead_zones(args: &[&str]) -> Result<Command, VocabError> {
    let &[lx, ly, rx, ry] = args else {
        return Err(VocabError::Arity {
            command: "dead-zones",
            usage: "dead-zones LX LY RX RY (each 0 to 65535)",
            got: args.len(),
        });
    };
    let one = |arg: &str, name: &str| -> Result<u16, VocabError> {
        let problem = match uint(arg) {
            Ok(v) => match u16::try_from(v) {
                Ok(v) => return Ok(v),
                Err(_) => format!("{name} dead zone {v} is out of range"),
            },
            Err(true) => format!("{name} dead zone is out of range"),
            Err(false) => format!("{name} dead zone is not a whole number"),
        };
        Err(invalid("dead-zones", arg, problem, "0 to 65535"))
    };
    Ok(Command::SetDeadZones(DeadZones {
        left_x: one(lx, "left stick X")?,
        left_y: one(ly, "left stick Y")?,
        right_x: one(rx, "right stick X")?,
        right_y: one(ry, "right stick Y")?,
    }))
}

/// A CSA gain argument: a bare integer is a code, a value with a decimal
/// point or `V/A` is a gain in volts per ampere.
fn csa_gain(arg: &str, motor: u8) -> Result<CsaGain, VocabError> {
    let bad = |problem: String| invalid("csa-gains", arg, problem, GAIN_ALLOWED);
    let lower = arg.to_ascii_lowercase();
    let unit = lower.strip_suffix("v/a").map(str::trim_end);
    if unit.is_none() && !lower.contains('.') {
        return match uint(arg) {
            Ok(code) => u8::try_from(code)
                .ok()
                .and_then(|c| CsaGain::from_code(c).ok())
                .ok_or_else(|| bad(format!("motor {motor} gain code {code} is out of range"))),
            Err(_) => Err(bad(format!("motor {motor} gain is not a code or a gain"))),
        };
    }
    let number = unit.unwrap_or(&lower);
    let valid_number = !number.is_empty()
        && number.bytes().all(|b| b.is_ascii_digit() || b == b'.')
        && number.bytes().filter(|&b| b == b'.').count() <= 1
        && number != ".";
    let value: f64 = if valid_number {
        number.parse().unwrap_or(f64::NAN)
    } else {
        f64::NAN
    };
    if value.is_nan() {
        return Err(bad(format!("motor {motor} gain is not a number")));
    }
    CsaGain::ALL
        .into_iter()
        .find(|g| f64::from(g.volts_per_amp()) == value)
        .ok_or_else(|| bad(format!("motor {motor} has no gain of {number} V/A")))
}

pub(super) fn csa_gains(args: &[&str]) -> Result<Command, VocabError> {
    let &[a, b, c, d] = args else {
        return Err(VocabError::Arity {
            command: "csa-gains",
            usage: "csa-gains G1 G2 G3 G4 (code 0 to 3 or gain in V/A)",
            got: args.len(),
        });
    };
    Ok(Command::SetCsaGains([
        csa_gain(a, 1)?,
        csa_gain(b, 2)?,
        csa_gain(c, 3)?,
        csa_gain(d, 4)?,
    ]))
}

pub(super) fn raw(args: &[&str]) -> Result<CommandFrame, VocabError> {
    let Some((id, mailbox)) = args.split_first() else {
        return Err(VocabError::Arity {
            command: "raw",
            usage: "raw ID [MAILBOX-HEX ...]",
            got: 0,
        });
    };
    let id_value = match uint(id) {
        Ok(v) => u16::try_from(v).map_err(|_| {
            invalid(
                "raw",
                id,
                format!("command id {v} is out of range"),
                "0x0000 to 0xFFFF (or 0 to 65535)",
            )
        })?,
        Err(_) => {
            return Err(invalid(
                "raw",
                id,
                "command id is not a number",
                "0x0000 to 0xFFFF (or 0 to 65535)",
            ))
        }
    };
    let bytes = crate::hex::parse(mailbox).map_err(|e| {
        invalid(
            "raw",
            &mailbox.join(" "),
            format!("mailbox: {e}"),
            "up to 20 bytes of hex",
        )
    })?;
    let mut mb = [0u8; MAILBOX_LEN];
    match mb.get_mut(..bytes.len()) {
        Some(dst) => dst.copy_from_slice(&bytes),
        None => {
            return Err(invalid(
                "raw",
                &mailbox.join(" "),
                format!("mailbox has {} bytes", bytes.len()),
                "up to 20 bytes of hex",
            ))
        }
    }
    Ok(CommandFrame::new(CommandId::from(id_value), mb))
}
