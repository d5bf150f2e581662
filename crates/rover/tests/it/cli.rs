//! End-to-end tests of the `rover frame` commands: the binary is run as a
//! script would run it, and its stdout, stderr and exit status checked.

use std::time::Duration;

use assert_cmd::Command;
use predicates::prelude::*;
use roverhat_protocol::command::{
    Command as Cmd, CsaGain, DeadZones, Peripheral, Switch, Throttle, TimedThrottle, Timeout,
};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock};
use roverhat_protocol::{CommandId, ResponseCode};

/// The six example frames of the vendor guide's UART section, each with the
/// vocabulary that names it.
const GUIDE: &[(&str, &str, &str)] = &[
    (
        "guide_0005",
        "throttle 1=50 2=-100",
        "0xEF 0xBE 0xAD 0xDE 0x05 0x00 0x32 0x9C 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0xAB",
    ),
    (
        "guide_0013",
        "throttle 1=100 2=100 3=100 4=100",
        "0xEF 0xBE 0xAD 0xDE 0x13 0x00 0x64 0x64 0x64 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x13",
    ),
    (
        "guide_0007",
        "kill",
        "0xEF 0xBE 0xAD 0xDE 0x07 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x07",
    ),
    (
        "guide_0003",
        "throttle 1=100",
        "0xEF 0xBE 0xAD 0xDE 0x03 0x00 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x67",
    ),
    (
        "guide_0014",
        "throttle 2=100@5s 3=50 4=-25@10s",
        "0xEF 0xBE 0xAD 0xDE 0x14 0x00 0x00 0xFF 0xFF 0xFF 0xFF 0x64 0x88 0x13 0x00 0x00 0x32 0x00 0x00 0x00 0x00 0xE7 0x10 0x27 0x00 0x00 0x09",
    ),
    (
        "guide_0015",
        "reset",
        "0xEF 0xBE 0xAD 0xDE 0x15 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x15",
    ),
];

fn rover() -> Command {
    let mut c = Command::cargo_bin("rover").unwrap();
    c.timeout(Duration::from_secs(20));
    c
}

fn words(s: &str) -> Vec<&str> {
    s.split_whitespace().collect()
}

/// Runs `rover ARGS`; returns (stdout, stderr, exit code).
fn run(args: &[&str]) -> (String, String, i32) {
    let out = rover().args(args).output().unwrap();
    (
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
        out.status.code().unwrap_or(-1),
    )
}

fn encode(vocab: &str) -> String {
    let mut args = vec!["frame", "encode"];
    args.extend(words(vocab));
    let (out, err, code) = run(&args);
    assert_eq!(code, 0, "{vocab}: {err}");
    assert!(err.is_empty(), "{vocab}: {err}");
    out
}

fn guide_notation(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("0x{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A JSON line from stdout, pretty-printed for a readable snapshot.
fn pretty_json(stdout: &str) -> String {
    assert!(stdout.ends_with('\n'), "{stdout}");
    assert_eq!(stdout.lines().count(), 1, "one JSON object per line");
    let v: serde_json::Value = serde_json::from_str(stdout).unwrap();
    serde_json::to_string_pretty(&v).unwrap()
}

#[test]
fn guide_examples_encode_byte_for_byte() {
    for (_, vocab, frame) in GUIDE {
        assert_eq!(encode(vocab), format!("{frame}\n"), "{vocab}");
    }
}

#[test]
fn guide_examples_decode() {
    for (name, vocab, frame) in GUIDE {
        let (out, err, code) = run(&["frame", "decode", frame]);
        assert_eq!(code, 0, "{vocab}: {err}");
        assert!(err.is_empty());
        insta::assert_snapshot!(format!("decode_text_{name}"), out);

        let (out, _, code) = run(&["--json", "frame", "decode", frame]);
        assert_eq!(code, 0);
        insta::assert_snapshot!(format!("decode_json_{name}"), pretty_json(&out));
    }
}

#[test]
fn decode_accepts_every_hex_spelling() {
    let (_, _, frame) = GUIDE[0];
    let bare: String = frame.replace("0x", "");
    let packed: String = bare.replace(' ', "");
    let commas: String = frame.replace(' ', ",");
    let lower = frame.to_lowercase();
    let (want, _, _) = run(&["frame", "decode", frame]);
    let spellings: Vec<Vec<String>> = vec![
        words(frame).into_iter().map(String::from).collect(),
        words(&bare).into_iter().map(String::from).collect(),
        vec![packed.clone()],
        vec![packed[..20].to_owned(), packed[20..].to_owned()],
        vec![commas],
        vec![lower],
        // Ten spaced bytes, then the other seventeen packed, in one argument.
        vec![format!("{} {}", &bare[..30], &packed[20..])],
    ];
    for args in spellings {
        let mut argv = vec!["frame".to_owned(), "decode".to_owned()];
        argv.extend(args.iter().cloned());
        let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
        let (out, err, code) = run(&argv);
        assert_eq!(code, 0, "{args:?}: {err}");
        assert_eq!(out, want, "{args:?}");
    }
    // Prefixed and bare bytes mixed in one quoted argument.
    let mixed = format!("0xEF BE 0xAD,DE {}", &packed[8..]);
    let (out, _, code) = run(&["frame", "decode", &mixed]);
    assert_eq!(code, 0);
    assert_eq!(out, want);
}

/// Every word of the vocabulary gives the frame of the command it names.
#[test]
fn every_vocabulary_word_encodes() {
    let t = |p: i64| Throttle::new(p).unwrap();
    let cases: Vec<(&str, CommandFrame)> = vec![
        ("throttle 1=-7", Cmd::SetMotor1(t(-7)).into()),
        ("throttle 2=7", Cmd::SetMotor2(t(7)).into()),
        ("throttle 2=1 1=2", Cmd::SetMotors12([t(2), t(1)]).into()),
        ("throttle 3=-100", Cmd::SetMotor3(t(-100)).into()),
        ("throttle 4=100", Cmd::SetMotor4(t(100)).into()),
        (
            "throttle 3=33 4=44",
            Cmd::SetMotors34([t(33), t(44)]).into(),
        ),
        (
            "throttle 1=1 2=2 3=3 4=4",
            Cmd::SetAll([t(1), t(2), t(3), t(4)]).into(),
        ),
        (
            "throttle 1=10 4=40@1.5s",
            Cmd::SetAllFinite([
                TimedThrottle::new(t(10), Timeout::Forever),
                TimedThrottle::UNCHANGED,
                TimedThrottle::UNCHANGED,
                TimedThrottle::new(t(40), Timeout::millis(1500).unwrap()),
            ])
            .into(),
        ),
        (
            "throttle 3=-5@2min",
            Cmd::SetAllFinite([
                TimedThrottle::UNCHANGED,
                TimedThrottle::UNCHANGED,
                TimedThrottle::new(t(-5), Timeout::millis(120_000).unwrap()),
                TimedThrottle::UNCHANGED,
            ])
            .into(),
        ),
        ("kill", Cmd::KillAll.into()),
        ("reset", Cmd::SystemReset.into()),
        ("nop", Cmd::Nop.into()),
        ("telemetry on", Cmd::ControlTelemetry(Switch::On).into()),
        ("telemetry off", Cmd::ControlTelemetry(Switch::Off).into()),
        (
            "peripheral modi on",
            Cmd::SetPeripheralState {
                peripheral: Peripheral::Modi,
                state: Switch::On,
            }
            .into(),
        ),
        (
            "peripheral modi off",
            Cmd::SetPeripheralState {
                peripheral: Peripheral::Modi,
                state: Switch::Off,
            }
            .into(),
        ),
        (
            "dead-zones 20 300 4000 65535",
            Cmd::SetDeadZones(DeadZones {
                left_x: 20,
                left_y: 300,
                right_x: 4000,
                right_y: 65535,
            })
            .into(),
        ),
        (
            "csa-gains 0 0.5 1V/A 3",
            Cmd::SetCsaGains([CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2]).into(),
        ),
        (
            "raw 0x0042 01 02 03",
            CommandFrame::new(CommandId::Unknown(0x42), {
                let mut mb = [0; 20];
                mb[..3].copy_from_slice(&[1, 2, 3]);
                mb
            }),
        ),
        (
            "raw 25 01",
            CommandFrame::new(CommandId::ControlTelemetry, {
                let mut mb = [0; 20];
                mb[0] = 1;
                mb
            }),
        ),
    ];
    for (vocab, frame) in cases {
        assert_eq!(
            encode(vocab),
            format!("{}\n", guide_notation(&frame.to_bytes())),
            "{vocab}"
        );
    }
}

#[test]
fn encode_json() {
    for (name, vocab, _) in GUIDE.iter().take(2).chain(GUIDE.iter().skip(4).take(1)) {
        let mut args = vec!["frame", "encode", "--json"];
        args.extend(words(vocab));
        let (out, err, code) = run(&args);
        assert_eq!(code, 0, "{err}");
        insta::assert_snapshot!(format!("encode_json_{name}"), pretty_json(&out));
    }
    // The JSON bytes are the text bytes.
    let (out, _, _) = run(&["frame", "encode", "--json", "raw", "0xBEEF", "AA"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["command_id"], 0xBEEF);
    let bytes: Vec<u8> = v["bytes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| u8::try_from(b.as_u64().unwrap()).unwrap())
        .collect();
    assert_eq!(bytes.len(), 27);
    assert_eq!(
        format!("{}\n", guide_notation(&bytes)),
        encode("raw 0xBEEF AA")
    );
    // --json is accepted anywhere.
    let (a, _, _) = run(&["--json", "frame", "encode", "kill"]);
    let (b, _, _) = run(&["frame", "encode", "kill", "--json"]);
    assert_eq!(a, b);
}

fn response_hex(frame: &ResponseFrame) -> String {
    guide_notation(&frame.to_bytes())
}

#[test]
fn decode_responses() {
    let live = SensorBlock {
        accel: [-12, 34, 4098],
        gyro: [1, -1, 300],
        tof_mm: 1234,
        currents: [0.5, -0.25, 0.825, -6.6],
    };
    let cases = [
        (
            "response_success_telemetry",
            ResponseFrame::new(CommandId::SetMotors12, ResponseCode::Success, live),
        ),
        (
            "response_nop_zero",
            ResponseFrame::new(
                CommandId::Nop,
                ResponseCode::Success,
                SensorBlock::default(),
            ),
        ),
        (
            "response_inv_cmd",
            ResponseFrame::new(
                CommandId::Unknown(0x42),
                ResponseCode::InvCmd,
                SensorBlock::default(),
            ),
        ),
        (
            "response_busy_unknown_code",
            ResponseFrame::new(CommandId::SetCsaGains, ResponseCode::Unknown(7), live),
        ),
    ];
    for (name, frame) in cases {
        let hex = response_hex(&frame);
        let (out, err, code) = run(&["frame", "decode", &hex]);
        assert_eq!(code, 0, "{name}: {err}");
        insta::assert_snapshot!(format!("decode_text_{name}"), out);
        let (out, _, code) = run(&["frame", "decode", "--json", &hex]);
        assert_eq!(code, 0);
        insta::assert_snapshot!(format!("decode_json_{name}"), pretty_json(&out));
    }
    // Every response code is named.
    for code in ResponseCode::ALL {
        let f = ResponseFrame::new(CommandId::Nop, *code, SensorBlock::default());
        let (out, _, _) = run(&["frame", "decode", &response_hex(&f)]);
        assert!(out.contains(code.name()), "{out}");
    }
    // A NaN current is shown, and is null in JSON.
    let nan = SensorBlock {
        currents: [f32::NAN, 0.0, f32::INFINITY, 0.0],
        ..SensorBlock::default()
    };
    let hex = response_hex(&ResponseFrame::new(
        CommandId::Nop,
        ResponseCode::Success,
        nan,
    ));
    let (out, _, code) = run(&["frame", "decode", &hex]);
    assert_eq!(code, 0);
    assert!(out.contains("motor 1 current         NaN A"), "{out}");
    let (out, _, _) = run(&["frame", "decode", "--json", &hex]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["sensors"]["motor1_current_a"].is_null());
    assert!(v["sensors"]["motor3_current_a"].is_null());
}

#[test]
fn decode_every_command_word() {
    // Decoding what encode printed names each parameter with its unit.
    let cases: &[(&str, &[&str])] = &[
        ("throttle 1=-7", &["motor 1 throttle        -7 %"]),
        (
            "throttle 3=33 4=44",
            &[
                "motor 3 throttle        33 %",
                "motor 4 throttle        44 %",
            ],
        ),
        (
            "throttle 1=10 4=40@1.5s",
            &[
                "motor 1 timeout         0 (indefinitely)",
                "motor 2 timeout         -1 (unchanged)",
                "motor 4 timeout         1500 ms (1.5 s)",
            ],
        ),
        (
            "kill",
            &["0x0007 Kill All Motors", "parameters              none"],
        ),
        ("nop", &["0x0016 No Operation"]),
        ("telemetry on", &["telemetry               1 (on)"]),
        ("telemetry off", &["telemetry               0 (off)"]),
        (
            "peripheral modi on",
            &[
                "peripheral id           0x00 (MODI)",
                "peripheral state        1 (enabled)",
            ],
        ),
        (
            "dead-zones 20 300 4000 65535",
            &[
                "left stick X dead zone  +/-20",
                "right stick Y dead zone +/-65535",
            ],
        ),
        (
            "csa-gains 0 1 2 3",
            &[
                "motor 1 CSA gain        code 0: 0.25 V/A, full scale +/-6.6 A",
                "motor 2 CSA gain        code 1: 0.5 V/A, full scale +/-3.3 A",
                "motor 3 CSA gain        code 2: 1.0 V/A, full scale +/-1.65 A",
                "motor 4 CSA gain        code 3: 2.0 V/A, full scale +/-0.825 A",
            ],
        ),
    ];
    for (vocab, needles) in cases {
        let frame = encode(vocab);
        let (out, err, code) = run(&["frame", "decode", frame.trim_end()]);
        assert_eq!(code, 0, "{vocab}: {err}");
        for n in *needles {
            assert!(out.contains(n), "{vocab}: missing {n:?} in\n{out}");
        }
    }
}

/// Frames that parse but that the board refuses: fields still printed,
/// the fault on stdout and stderr, exit 1.
#[test]
fn decode_refused_frames() {
    let cases: &[(&str, &str, &str)] = &[
        (
            "refused_unknown_id",
            "raw 0x0042 01 02 03",
            "unknown command id 0x0042",
        ),
        (
            "refused_throttle",
            "raw 0x0003 65",
            "motor 1 throttle is 101",
        ),
        (
            "refused_timeout",
            "raw 0x0014 00 FE FF FF FF",
            "motor 1 timeout is -2",
        ),
        (
            "refused_peripheral",
            "raw 0x000D 01 01",
            "peripheral id is 1",
        ),
        (
            "refused_gain",
            "raw 0x0018 03 03 04 03",
            "motor 3 CSA gain is 4",
        ),
        (
            "refused_telemetry",
            "raw 0x0019 02",
            "telemetry enable is 2",
        ),
    ];
    for (name, vocab, needle) in cases {
        let frame = encode(vocab);
        let (out, err, code) = run(&["frame", "decode", frame.trim_end()]);
        assert_eq!(code, 1, "{vocab}");
        assert!(err.starts_with("error: "), "{err}");
        assert!(err.contains(needle), "{vocab}: {err}");
        assert!(out.contains("INVALID"), "{out}");
        insta::assert_snapshot!(format!("decode_text_{name}"), out);
        let (out, err, code) = run(&["frame", "decode", "--json", frame.trim_end()]);
        assert_eq!(code, 1);
        assert!(err.contains(needle));
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["valid"], false);
        assert!(v["error"].as_str().unwrap().contains(needle));
        insta::assert_snapshot!(format!("decode_json_{name}"), pretty_json(&out));
    }
    // An unchanged motor's throttle byte is ignored (D8): not refused.
    let frame = encode("raw 0x0014 7F FF FF FF FF");
    let (out, _, code) = run(&["frame", "decode", frame.trim_end()]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("127 % (ignored)"));
    // Non-zero unused bytes are pointed out but accepted (D2).
    let frame = encode("raw 0x0016 AA");
    let (out, _, code) = run(&["frame", "decode", frame.trim_end()]);
    assert_eq!(code, 0);
    assert!(
        out.contains("unused mailbox bytes    0 to 19 are not all zero"),
        "{out}"
    );
}

/// Damaged input: nothing decoded, the fault on stderr, exit 1.
#[test]
fn decode_damaged_frames() {
    let (_, _, good) = GUIDE[0];
    let bad_crc = good.replace("0xAB", "0xAC");
    let bad_preamble = good.replacen("0xEF", "0xEE", 1);
    let short = good.rsplit_once(' ').unwrap().0.to_owned();
    let long = format!("{good} 0x00");
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "bad_crc",
            bad_crc,
            "bad CRC: the frame carries 0xAC but its bytes 4 to 25 give 0xAB",
        ),
        (
            "bad_preamble",
            bad_preamble,
            "missing preamble: the frame starts 0xEE 0xBE 0xAD 0xDE",
        ),
        ("short", short, "wrong length: 26 bytes"),
        ("long", long, "wrong length: 28 bytes"),
        (
            "odd_digit",
            "EF BE A".to_owned(),
            "'A' has an odd number of hex digits",
        ),
        ("not_hex", "EF BE XY".to_owned(), "'XY' is not hex"),
        ("empty", ",".to_owned(), "no bytes given"),
    ];
    for (name, input, needle) in cases {
        let (out, err, code) = run(&["frame", "decode", &input]);
        assert_eq!(code, 1, "{name}");
        assert!(out.is_empty(), "{name}: {out}");
        assert!(err.contains(needle), "{name}: {err}");
        let (out, err, code) = run(&["frame", "decode", "--json", &input]);
        assert_eq!(code, 1, "{name}");
        assert!(err.contains(needle), "{name}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(v["error"].as_str().unwrap().contains(needle), "{name}");
        assert_eq!(v["valid"], false);
        insta::assert_snapshot!(format!("decode_json_damaged_{name}"), pretty_json(&out));
    }
    // A response with a bad CRC (D1 covers bytes 4..=37).
    let mut r = ResponseFrame::new(
        CommandId::Nop,
        ResponseCode::Success,
        SensorBlock::default(),
    )
    .to_bytes();
    r[38] ^= 0xFF;
    let (_, err, code) = run(&["frame", "decode", &guide_notation(&r)]);
    assert_eq!(code, 1);
    assert!(err.contains("bytes 4 to 37"), "{err}");
}

/// Bad vocabulary: the argument and its range on stderr, exit 2, empty
/// stdout.
#[test]
fn encode_usage_errors() {
    let cases: &[(&str, &str)] = &[
        ("throttle 1=101", "invalid argument '1=101' for throttle: motor 1 throttle 101 is out of range (allowed: -100 to 100 %)"),
        ("throttle 5=1", "there is no motor 5 (allowed: motors 1 to 4)"),
        ("throttle 1=1 1=2", "motor 1 is named twice"),
        ("throttle 2=100@5", "duration '5' has no unit"),
        ("throttle 2=100@0s", "duration is zero"),
        ("throttle 2=100@2147483648ms", "longer than 2147483647 ms"),
        ("throttle", "usage: throttle M=PCT"),
        ("telemetry maybe", "invalid argument 'maybe' for telemetry"),
        ("peripheral gps on", "invalid argument 'gps' for peripheral"),
        ("dead-zones 1 2 3 65536", "invalid argument '65536' for dead-zones: right stick Y dead zone 65536 is out of range (allowed: 0 to 65535)"),
        ("dead-zones 1 2 3", "wrong number of arguments for dead-zones: got 3"),
        ("dead-zones -1 2 3 4", "invalid argument '-1' for dead-zones"),
        ("csa-gains 0 1 2 4", "motor 4 gain code 4 is out of range"),
        ("csa-gains 0 1 2 3.0", "motor 4 has no gain of 3.0 V/A"),
        ("raw 0x10000", "command id 65536 is out of range (allowed: 0x0000 to 0xFFFF"),
        ("raw 1 0x5", "'0x5' has an odd number of hex digits"),
        ("raw 1 000102030405060708090A0B0C0D0E0F1011121314", "mailbox has 21 bytes (allowed: up to 20 bytes"),
        ("kill 1", "wrong number of arguments for kill"),
        ("throtle 1=1", "unknown command 'throtle' (did you mean 'throttle'?)"),
    ];
    for (vocab, needle) in cases {
        for json in [false, true] {
            let mut args = vec!["frame", "encode"];
            if json {
                args.push("--json");
            }
            args.extend(words(vocab));
            // Under --json the failure is one object on stdout.
            let stdout = if json {
                predicate::str::starts_with("{\"ok\":false,\"kind\":\"usage\",\"exit_code\":2,")
                    .boxed()
            } else {
                predicate::str::is_empty().boxed()
            };
            rover()
                .args(&args)
                .assert()
                .code(2)
                .stdout(stdout)
                .stderr(predicate::str::starts_with("error: "))
                .stderr(predicate::str::contains(*needle));
        }
    }
}

/// clap's own usage errors are exit 2 too; help is exit 0.
#[test]
fn command_line_errors() {
    let cases: &[&[&str]] = &[
        &[],
        &["frame"],
        &["frame", "encode"],
        &["frame", "transmogrify"],
        &["frobnicate"],
        &["frame", "encode", "--bogus", "kill"],
    ];
    for args in cases {
        rover()
            .args(*args)
            .assert()
            .code(2)
            .stdout(predicate::str::is_empty())
            .stderr(predicate::str::is_empty().not());
    }
    rover()
        .args(["frame", "encode", "--help"])
        .assert()
        .success()
        .stdout(predicate::str::contains("COMMAND vocabulary"))
        .stdout(predicate::str::contains("csa-gains G1 G2 G3 G4"));
    rover()
        .args(["frame", "decode", "--help"])
        .assert()
        .success()
        .stdout(predicate::str::contains("[HEX]..."));
    // Without bytes, decode reads stdin: nothing there is no frame.
    rover()
        .args(["frame", "decode"])
        .write_stdin("")
        .assert()
        .code(1)
        .stderr(predicate::str::contains("no bytes given"));
    rover()
        .arg("--version")
        .assert()
        .success()
        .stdout(predicate::str::starts_with("rover "));
    rover()
        .args(["frame", "encde", "kill"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("encode"));
}

/// Every frame of docs/protocol.md tagged with a vocabulary line encodes to
/// the bytes shown there.
#[test]
fn protocol_doc_frames_match_the_vocabulary() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/protocol.md");
    let doc = std::fs::read_to_string(path).unwrap();
    let mut checked = 0;
    let mut lines = doc.lines();
    while let Some(l) = lines.next() {
        if l.trim() != "```frame" {
            continue;
        }
        let label = lines.next().unwrap().trim();
        let mut hex = Vec::new();
        for l in lines.by_ref() {
            if l.trim() == "```" {
                break;
            }
            hex.push(l.trim());
        }
        let Some(vocab) = label.strip_prefix("# rover frame encode ") else {
            continue;
        };
        assert_eq!(encode(vocab).trim_end(), hex.join(" "), "{vocab}");
        checked += 1;
    }
    assert!(checked >= 6, "only {checked} command frames in the doc");
}
