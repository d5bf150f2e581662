//! The command vocabulary: the words a user types to name a command.
//!
//! Every subcommand of `rover` that sends something to the board takes the
//! same words after its own name, so `rover frame encode throttle 1=50` and
//! a device command such as `rover send throttle 1=50` mean the same frame.
//! [`parse`] turns the words into a [`Request`]: a typed
//! [`Command`] or, for `raw`, a [`CommandFrame`] with any id and mailbox.
//! Errors name the argument at fault and the values it allows
//! ([`VocabError`]); front ends exit with status 2 on them.
//!
//! The grammar ([`GRAMMAR`] is the same text, for `--help`):
//!
//! ```text
//! throttle M=PCT[@DURATION] ...   motors M 1 to 4, PCT -100 to 100 (a trailing % is allowed)
//! kill                            stop every motor (0x0007)
//! reset                           system reset (0x0015)
//! nop                             no operation, polls the sensors (0x0016)
//! telemetry on|off                (0x0019)
//! peripheral modi on|off          (0x000D)
//! dead-zones LX LY RX RY          each 0 to 65535 (0x0017)
//! csa-gains G1 G2 G3 G4           each a code 0 to 3 or a gain in V/A (0x0018)
//! raw ID [MAILBOX-HEX ...]        any id, 0x0000 to 0xFFFF or decimal; up to 20 mailbox bytes
//! ```
//!
//! **Which throttle command.** The set of motors named picks the command:
//! {1} 0x0003, {2} 0x0004, {1,2} 0x0005, {3} 0x0010, {4} 0x0011, {3,4}
//! 0x0012, all four 0x0013, in any order. A `@DURATION` on any motor, or any
//! other set of motors, selects Set All Motor Throttles (Finite), 0x0014: a
//! named motor without a duration runs until changed (timeout 0), a motor
//! not named is left as it is (timeout -1, per D8). A duration is a number
//! with a unit, `ms`, `s` or `min`, fractions allowed (`1.5s`), and must
//! come to a whole number of milliseconds in 1 to 2147483647.
//!
//! **CSA gains.** A bare integer is a gain *code* (0 = 0.25 V/A, 1 = 0.5,
//! 2 = 1.0, 3 = 2.0 V/A). A value with a decimal point or the unit `V/A` is a
//! *gain*: `1` is code 1 (0.5 V/A) while `1.0` and `1V/A` are the 1 V/A gain
//! (code 2).
//!
//! **Numbers.** Integers are decimal; `dead-zones` values and `raw` ids may
//! also be written in hex with `0x`. Raw mailbox bytes follow the rules of
//! [`crate::hex`] and are zero-padded to 20 bytes.
//!
//! ```
//! use roverhat_cli::vocab::{parse, Request};
//! use roverhat_protocol::CommandId;
//!
//! // The guide's 0x0014 example: motor 1 unchanged, 2 for 5 s, 3 until
//! // changed, 4 for 10 s.
//! let req = parse(&["throttle", "2=100@5s", "3=50", "4=-25@10s"]).unwrap();
//! assert_eq!(req.command_id(), CommandId::SetAllFinite);
//! assert_eq!(req.frame().to_bytes()[26], 0x09);
//!
//! let err = parse(&["throttle", "1=101"]).unwrap_err();
//! assert!(err.to_string().contains("-100 to 100"));
//! ```

use std::fmt;

use roverhat_protocol::command::{Command, Millis};
use roverhat_protocol::frame::CommandFrame;
use roverhat_protocol::CommandId;

mod args;
use args::{csa_gains, dead_zones, no_args, peripheral, raw, telemetry, throttle};

/// The grammar of the vocabulary, for help texts.
pub const GRAMMAR: &str = "\
COMMAND vocabulary:
  throttle M=PCT[@DURATION] ...   motors M 1 to 4, PCT -100 to 100
  kill                            stop every motor (0x0007)
  reset                           system reset (0x0015)
  nop                             no operation, polls the sensors (0x0016)
  telemetry on|off                sensor data in responses (0x0019)
  peripheral modi on|off          enable the MODI/TOF module (0x000D)
  dead-zones LX LY RX RY          stick dead zones, each 0 to 65535 (0x0017)
  csa-gains G1 G2 G3 G4           code 0 to 3, or gain 0.25|0.5|1.0|2.0 V/A (0x0018)
  raw ID [MAILBOX-HEX ...]        any id (0x.. or decimal), up to 20 mailbox bytes

Throttle: motors {1} {2} {1,2} {3} {4} {3,4} {1,2,3,4} give 0x0003, 0x0004,
0x0005, 0x0010, 0x0011, 0x0012, 0x0013. A @DURATION (ms, s or min, e.g. 5s,
1.5s, 250ms) or any other set of motors gives 0x0014: named motors without a
duration run until changed, motors not named are left unchanged.
CSA gains: a bare integer is a code (1 = 0.5 V/A); a value with a decimal
point or V/A is a gain (1.0 or 1V/A = code 2).

Examples:
  throttle 1=50 2=-100
  throttle 2=100@5s 3=50 4=-25@10s
  csa-gains 3 3 2.0 0.25V/A
  raw 0x0042 01 02 03";

/// The first words of the vocabulary.
pub const WORDS: &[&str] = &[
    "throttle",
    "kill",
    "reset",
    "nop",
    "telemetry",
    "peripheral",
    "dead-zones",
    "csa-gains",
    "raw",
];

/// What a command line asks to send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// A typed command with valid parameters.
    Command(Command),
    /// A frame with any id and mailbox, as written after `raw`.
    Raw(CommandFrame),
}

impl Request {
    /// The frame to put on the wire.
    #[must_use]
    pub fn frame(&self) -> CommandFrame {
        match self {
            Request::Command(c) => CommandFrame::from(c),
            Request::Raw(f) => *f,
        }
    }

    /// The id of the command sent.
    #[must_use]
    pub fn command_id(&self) -> CommandId {
        match self {
            Request::Command(c) => c.id(),
            Request::Raw(f) => f.command_id,
        }
    }

    /// The typed command, unless this is a `raw` request.
    #[must_use]
    pub fn command(&self) -> Option<&Command> {
        match self {
            Request::Command(c) => Some(c),
            Request::Raw(_) => None,
        }
    }
}

/// Why words do not form a command.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum VocabError {
    /// No words at all.
    Empty,
    /// The first word is not in the vocabulary.
    UnknownWord {
        /// The word given.
        word: String,
        /// The closest word of the vocabulary, if one is close.
        suggestion: Option<&'static str>,
    },
    /// A command got the wrong number of arguments.
    Arity {
        /// The command word.
        command: &'static str,
        /// How the command is written.
        usage: &'static str,
        /// How many arguments were given.
        got: usize,
    },
    /// An argument is malformed or out of range.
    Invalid {
        /// The command word.
        command: &'static str,
        /// The argument as written.
        arg: String,
        /// What is wrong with it.
        problem: String,
        /// The values the argument allows.
        allowed: &'static str,
    },
}

impl fmt::Display for VocabError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VocabError::Empty => write!(f, "no command given (one of: {})", WORDS.join(", ")),
            VocabError::UnknownWord { word, suggestion } => {
                write!(f, "unknown command '{}'", crate::errors::clip(word))?;
                if let Some(s) = suggestion {
                    write!(f, " (did you mean '{s}'?)")?;
                }
                write!(f, "; commands: {}", WORDS.join(", "))
            }
            VocabError::Arity {
                command,
                usage,
                got,
            } => write!(
                f,
                "wrong number of arguments for {command}: got {got}; usage: {usage}"
            ),
            VocabError::Invalid {
                command,
                arg,
                problem,
                allowed,
            } => write!(
                f,
                "invalid argument '{}' for {command}: {problem} (allowed: {allowed})",
                crate::errors::clip(arg)
            ),
        }
    }
}

impl std::error::Error for VocabError {}

/// The words of a command as a clap argument group, for every subcommand
/// that takes the vocabulary.
#[derive(Debug, Clone, clap::Args)]
pub struct CommandWords {
    /// The command, e.g. `throttle 1=50 2=-100` (see the vocabulary below).
    #[arg(
        value_name = "COMMAND",
        required = true,
        num_args = 1..,
        allow_negative_numbers = true
    )]
    pub words: Vec<String>,
}

impl CommandWords {
    /// Parses the words; see [`parse`].
    ///
    /// # Errors
    /// As [`parse`].
    pub fn request(&self) -> Result<Request, VocabError> {
        parse(&self.words)
    }
}

const THROTTLE_USAGE: &str = "throttle M=PCT[@DURATION] ... (motors 1 to 4, at least one)";
const THROTTLE_ALLOWED: &str = "M=PCT or M=PCT@DURATION, M 1 to 4, PCT -100 to 100";
const DURATION_ALLOWED: &str =
    "a number with unit ms, s or min, a whole number of ms in 1 to 2147483647";
const GAIN_ALLOWED: &str =
    "code 0 to 3, or gain 0.25, 0.5, 1.0 or 2.0 V/A written with a decimal point or V/A";

/// Parses the words of a command.
///
/// # Errors
/// [`VocabError`] naming the word or argument at fault.
pub fn parse<S: AsRef<str>>(words: &[S]) -> Result<Request, VocabError> {
    let Some((first, args)) = words.split_first() else {
        return Err(VocabError::Empty);
    };
    let args: Vec<&str> = args.iter().map(AsRef::as_ref).collect();
    let word = first.as_ref();
    let cmd = match word {
        "throttle" => throttle(&args)?,
        "kill" => no_args("kill", "kill", &args, Command::KillAll)?,
        "reset" => no_args("reset", "reset", &args, Command::SystemReset)?,
        "nop" => no_args("nop", "nop", &args, Command::Nop)?,
        "telemetry" => telemetry(&args)?,
        "peripheral" => peripheral(&args)?,
        "dead-zones" => dead_zones(&args)?,
        "csa-gains" => csa_gains(&args)?,
        "raw" => return raw(&args).map(Request::Raw),
        other => {
            return Err(VocabError::UnknownWord {
                word: other.to_owned(),
                suggestion: suggest(other),
            })
        }
    };
    Ok(Request::Command(cmd))
}

/// Parses a duration such as `5s`, `1.5s`, `250ms` or `2min`.
///
/// # Errors
/// A message saying what is wrong (no unit, not whole milliseconds, zero,
/// too long).
pub fn parse_duration(text: &str) -> Result<Millis, String> {
    let lower = text.to_ascii_lowercase();
    let (number, unit_ms) = if let Some(n) = lower.strip_suffix("ms") {
        (n, 1u128)
    } else if let Some(n) = lower.strip_suffix("min") {
        (n, 60_000)
    } else if let Some(n) = lower.strip_suffix('s') {
        (n, 1000)
    } else {
        let text = crate::errors::clip(text);
        let unit: String = lower
            .chars()
            .rev()
            .take_while(char::is_ascii_alphabetic)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        if unit.is_empty() {
            return Err(format!("duration '{text}' has no unit (ms, s or min)"));
        }
        return Err(format!(
            "duration '{text}' has an unknown unit '{}' (units: ms, s, min)",
            crate::errors::clip(&unit)
        ));
    };
    let text = crate::errors::clip(text);
    let (int, frac) = number.split_once('.').unwrap_or((number, ""));
    let digits_ok = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
    if (int.is_empty() && frac.is_empty()) || !digits_ok(int) || !digits_ok(frac) {
        return Err(format!("duration '{text}' is not a number with a unit"));
    }
    // Anything longer than this is far beyond the 2^31 ms limit.
    if int.trim_start_matches('0').len() > 12 || frac.len() > 12 {
        return Err(format!("duration '{text}' is too long"));
    }
    let int_val: u128 = if int.is_empty() {
        0
    } else {
        int.parse()
            .map_err(|_| format!("duration '{text}' is too long"))?
    };
    let (frac_val, scale): (u128, u128) = if frac.is_empty() {
        (0, 1)
    } else {
        let v = frac
            .parse()
            .map_err(|_| format!("duration '{text}' is not a number"))?;
        (v, 10u128.pow(frac.len() as u32))
    };
    let frac_ms = frac_val * unit_ms;
    if frac_ms % scale != 0 {
        return Err(format!(
            "duration '{text}' is not a whole number of milliseconds"
        ));
    }
    let ms = int_val * unit_ms + frac_ms / scale;
    if ms == 0 {
        return Err("duration is zero (leave out @DURATION to run until changed)".to_owned());
    }
    u64::try_from(ms)
        .ok()
        .and_then(|ms| Millis::new(ms).ok())
        .ok_or_else(|| format!("duration '{text}' is {ms} ms, longer than 2147483647 ms"))
}

/// The word of the vocabulary closest to `word`, if it is close enough to
/// be a typo.
fn suggest(word: &str) -> Option<&'static str> {
    WORDS
        .iter()
        .map(|w| (strsim::levenshtein(word, w), *w))
        .filter(|(d, w)| *d <= 2.max(w.len() / 3))
        .min_by_key(|(d, _)| *d)
        .map(|(_, w)| w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_protocol::command::{
        CsaGain, DeadZones, Peripheral, Switch, Throttle, TimedThrottle, Timeout,
    };

    fn words(s: &str) -> Vec<&str> {
        s.split_whitespace().collect()
    }

    fn t(p: i64) -> Throttle {
        Throttle::new(p).unwrap()
    }

    fn ms(v: u64) -> Timeout {
        Timeout::millis(v).unwrap()
    }

    fn cmd(s: &str) -> Command {
        match parse(&words(s)) {
            Ok(Request::Command(c)) => c,
            other => panic!("{s}: {other:?}"),
        }
    }

    #[test]
    fn good_commands() {
        use TimedThrottle as TT;
        let un = TT::UNCHANGED;
        let cases: Vec<(&str, Command)> = vec![
            ("throttle 1=100", Command::SetMotor1(t(100))),
            ("throttle 2=-1", Command::SetMotor2(t(-1))),
            (
                "throttle 1=50 2=-100",
                Command::SetMotors12([t(50), t(-100)]),
            ),
            (
                "throttle 2=-100 1=50",
                Command::SetMotors12([t(50), t(-100)]),
            ),
            ("throttle 3=0", Command::SetMotor3(t(0))),
            ("throttle 4=+7", Command::SetMotor4(t(7))),
            ("throttle 3=1 4=2", Command::SetMotors34([t(1), t(2)])),
            ("throttle 4=2 3=1", Command::SetMotors34([t(1), t(2)])),
            (
                "throttle 1=50% 2=-100%",
                Command::SetMotors12([t(50), t(-100)]),
            ),
            (
                "throttle 1=100 2=100 3=100 4=100",
                Command::SetAll([t(100); 4]),
            ),
            (
                "throttle 4=4 2=2 3=3 1=1",
                Command::SetAll([t(1), t(2), t(3), t(4)]),
            ),
            (
                "throttle 2=100@5s 3=50 4=-25@10s",
                Command::SetAllFinite([
                    un,
                    TT::new(t(100), ms(5000)),
                    TT::new(t(50), Timeout::Forever),
                    TT::new(t(-25), ms(10_000)),
                ]),
            ),
            (
                "throttle 1=10 3=30",
                Command::SetAllFinite([
                    TT::new(t(10), Timeout::Forever),
                    un,
                    TT::new(t(30), Timeout::Forever),
                    un,
                ]),
            ),
            (
                "throttle 1=10 2=20 3=30",
                Command::SetAllFinite([
                    TT::new(t(10), Timeout::Forever),
                    TT::new(t(20), Timeout::Forever),
                    TT::new(t(30), Timeout::Forever),
                    un,
                ]),
            ),
            (
                "throttle 1=10@1ms",
                Command::SetAllFinite([TT::new(t(10), ms(1)), un, un, un]),
            ),
            (
                "throttle 4=-25@10000ms",
                Command::SetAllFinite([un, un, un, TT::new(t(-25), ms(10_000))]),
            ),
            (
                "throttle 1=1@1.5s 2=2@2min 3=3@0.25MIN 4=4@2147483647ms",
                Command::SetAllFinite([
                    TT::new(t(1), ms(1500)),
                    TT::new(t(2), ms(120_000)),
                    TT::new(t(3), ms(15_000)),
                    TT::new(t(4), ms(2_147_483_647)),
                ]),
            ),
            ("kill", Command::KillAll),
            ("reset", Command::SystemReset),
            ("nop", Command::Nop),
            ("telemetry on", Command::ControlTelemetry(Switch::On)),
            ("telemetry OFF", Command::ControlTelemetry(Switch::Off)),
            (
                "peripheral modi on",
                Command::SetPeripheralState {
                    peripheral: Peripheral::Modi,
                    state: Switch::On,
                },
            ),
            (
                "peripheral MODI off",
                Command::SetPeripheralState {
                    peripheral: Peripheral::Modi,
                    state: Switch::Off,
                },
            ),
            (
                "dead-zones 0 20 0xFFFF 65535",
                Command::SetDeadZones(DeadZones {
                    left_x: 0,
                    left_y: 20,
                    right_x: 0xFFFF,
                    right_y: 65535,
                }),
            ),
            (
                "csa-gains 0 1 2 3",
                Command::SetCsaGains([CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2]),
            ),
            (
                "csa-gains 0.25 0.5 1.0 2.0",
                Command::SetCsaGains([CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2]),
            ),
            (
                "csa-gains 0.25V/A .5v/a 1V/A 2.00V/A",
                Command::SetCsaGains([CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2]),
            ),
            // The rule that makes `1` unambiguous: code 1 versus 1.0 V/A.
            (
                "csa-gains 1 1.0 1V/A 1.",
                Command::SetCsaGains([CsaGain::G0_5, CsaGain::G1, CsaGain::G1, CsaGain::G1]),
            ),
        ];
        for (text, want) in cases {
            assert_eq!(cmd(text), want, "{text}");
        }
    }

    #[test]
    fn raw_requests() {
        let cases: Vec<(&str, u16, Vec<u8>)> = vec![
            ("raw 0x0042", 0x42, vec![]),
            ("raw 66", 0x42, vec![]),
            ("raw 0xFFFF 01", 0xFFFF, vec![1]),
            ("raw 0x05 32 9C", 0x05, vec![0x32, 0x9C]),
            ("raw 5 0x32,0x9C", 0x05, vec![0x32, 0x9C]),
            (
                "raw 0x14 00FFFFFFFF 64",
                0x14,
                vec![0, 0xFF, 0xFF, 0xFF, 0xFF, 0x64],
            ),
            (
                "raw 0 000102030405060708090A0B0C0D0E0F10111213",
                0,
                (0..20).collect(),
            ),
        ];
        for (text, id, prefix) in cases {
            let Ok(Request::Raw(f)) = parse(&words(text)) else {
                panic!("{text}")
            };
            assert_eq!(f.command_id.value(), id, "{text}");
            let mut mb = [0u8; 20];
            mb[..prefix.len()].copy_from_slice(&prefix);
            assert_eq!(f.mailbox, mb, "{text}");
        }
        // A raw frame of a known id is sent as written, invalid or not.
        let req = parse(&words("raw 3 65")).unwrap();
        assert_eq!(req.command_id(), CommandId::SetMotor1);
        assert!(req.command().is_none());
        assert!(req.frame().command().is_err());
    }

    #[test]
    fn bad_commands() {
        // (words, argument named in the error, text the message must hold)
        let cases: &[(&str, &str, &str)] = &[
            ("throttle", "throttle", "usage: throttle M=PCT"),
            ("throttle 1=101", "'1=101'", "-100 to 100"),
            ("throttle 1=-101", "'1=-101'", "-100 to 100"),
            (
                "throttle 1=1000000000000000000000",
                "'1=1000000000000000000000'",
                "out of range",
            ),
            ("throttle 5=10", "'5=10'", "no motor 5"),
            ("throttle 0=10", "'0=10'", "motors 1 to 4"),
            ("throttle x=10", "'x=10'", "motor 'x' is not a number"),
            ("throttle 1", "'1'", "expected M=PCT"),
            ("throttle 1=", "'1='", "not a whole number"),
            ("throttle 1=5.5", "'1=5.5'", "not a whole number"),
            ("throttle 1=50 1=20", "'1=20'", "motor 1 is named twice"),
            ("throttle 2=50@5s 2=1", "'2=1'", "named twice"),
            ("throttle 1=50@5", "'1=50@5'", "has no unit"),
            ("throttle 1=50@", "'1=50@'", "has no unit"),
            ("throttle 1=50@0s", "'1=50@0s'", "zero"),
            ("throttle 1=50@0ms", "'1=50@0ms'", "zero"),
            (
                "throttle 1=50@1.0005s",
                "'1=50@1.0005s'",
                "whole number of milliseconds",
            ),
            (
                "throttle 1=50@0.5ms",
                "'1=50@0.5ms'",
                "whole number of milliseconds",
            ),
            (
                "throttle 1=50@2147483648ms",
                "'1=50@2147483648ms'",
                "longer than 2147483647 ms",
            ),
            ("throttle 1=50@36000min", "'1=50@36000min'", "longer than"),
            (
                "throttle 1=50@99999999999999999s",
                "'1=50@99999999999999999s'",
                "too long",
            ),
            ("throttle 1=50@-1s", "'1=50@-1s'", "not a number"),
            (
                "throttle 1=50@5h",
                "'1=50@5h'",
                "unknown unit 'h' (units: ms, s, min)",
            ),
            ("throttle 1=50@.s", "'1=50@.s'", "not a number"),
            ("kill now", "kill", "got 1"),
            ("reset 1", "reset", "got 1"),
            ("nop x y", "nop", "got 2"),
            ("telemetry", "telemetry", "usage: telemetry on|off"),
            ("telemetry 1", "'1'", "on, off"),
            ("telemetry on off", "telemetry", "got 2"),
            ("peripheral tof on", "'tof'", "modi"),
            ("peripheral modi maybe", "'maybe'", "on, off"),
            (
                "peripheral modi",
                "peripheral",
                "usage: peripheral modi on|off",
            ),
            ("dead-zones 1 2 3", "dead-zones", "got 3"),
            ("dead-zones 1 2 3 65536", "'65536'", "0 to 65535"),
            ("dead-zones -1 2 3 4", "'-1'", "0 to 65535"),
            (
                "dead-zones 1 x 3 4",
                "'x'",
                "left stick Y dead zone is not a whole number",
            ),
            (
                "dead-zones 1 2 99999999999999999999999 4",
                "'99999999999999999999999'",
                "out of range",
            ),
            ("csa-gains 0 1 2", "csa-gains", "got 3"),
            ("csa-gains 0 1 2 4", "'4'", "code 4 is out of range"),
            ("csa-gains 0 1 2 3.0", "'3.0'", "no gain of 3.0 V/A"),
            ("csa-gains 0 1 2 0.3V/A", "'0.3V/A'", "no gain"),
            ("csa-gains 0 1 2 V/A", "'V/A'", "not a number"),
            ("csa-gains 0 1 2 x", "'x'", "not a code or a gain"),
            ("csa-gains 0 1 2 1.2.3", "'1.2.3'", "not a number"),
            ("csa-gains -1 1 2 3", "'-1'", "motor 1"),
            ("raw", "raw", "usage: raw ID"),
            ("raw 0x10000", "'0x10000'", "0x0000 to 0xFFFF"),
            ("raw 65536", "'65536'", "out of range"),
            ("raw zz", "'zz'", "not a number"),
            ("raw 5 0x5", "'0x5'", "odd number of hex digits"),
            ("raw 5 GG", "'GG'", "not hex"),
            (
                "raw 5 000102030405060708090A0B0C0D0E0F1011121314",
                "'000102030405060708090A0B0C0D0E0F1011121314'",
                "mailbox has 21 bytes",
            ),
            ("throtle 1=5", "'throtle'", "did you mean 'throttle'"),
            ("frobnicate", "'frobnicate'", "commands: throttle"),
        ];
        for (text, arg, needle) in cases {
            let err = parse(&words(text)).unwrap_err();
            let msg = err.to_string();
            assert!(msg.contains(arg), "{text}: {msg}");
            assert!(msg.contains(needle), "{text}: {msg}");
        }
        assert_eq!(parse::<&str>(&[]), Err(VocabError::Empty));
    }

    #[test]
    fn durations() {
        let good: &[(&str, u32)] = &[
            ("1ms", 1),
            ("5s", 5000),
            ("5S", 5000),
            ("1.5s", 1500),
            ("0.001s", 1),
            (".5s", 500),
            ("2.s", 2000),
            ("1min", 60_000),
            ("0.5min", 30_000),
            ("007s", 7000),
            ("2147483.647s", 2_147_483_647),
        ];
        for (text, want) in good {
            assert_eq!(parse_duration(text).map(Millis::get), Ok(*want), "{text}");
        }
        for bad in [
            "",
            "s",
            "ms",
            "5",
            "5 s",
            "1e3ms",
            "0s",
            "0.0001s",
            "2147483.648s",
            "+5s",
        ] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn every_word_is_parsed() {
        for w in WORDS {
            let err = parse(&[*w, "?", "?", "?", "?", "?"]);
            assert!(
                !matches!(err, Err(VocabError::UnknownWord { .. })),
                "{w}: {err:?}"
            );
        }
    }

    #[test]
    fn suggestions() {
        assert_eq!(suggest("throtle"), Some("throttle"));
        assert_eq!(suggest("dead-zone"), Some("dead-zones"));
        assert_eq!(suggest("csa"), None);
        assert_eq!(suggest("telemetr"), Some("telemetry"));
        assert_eq!(suggest("xyzzy"), None);
    }
}
