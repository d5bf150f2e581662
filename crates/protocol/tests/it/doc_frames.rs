//! Every example frame of `docs/protocol.md` is a golden test.
//!
//! The document tags each example with a fenced block (`frame` or
//! `telemetry`) whose first line names what the bytes are. This test reads
//! the document, and for every block checks that the bytes parse (preamble,
//! length and checksum, D1) and equal the encoding of what the label names.
//! Command labels use the `rover` vocabulary, which this crate cannot parse,
//! so the commands they name are built here from a table; the CLI's own
//! tests check the same labels through its parser.

use std::collections::BTreeSet;

use roverhat_protocol::ble::Telemetry;
use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Peripheral, Switch, Throttle, TimedThrottle, Timeout,
};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock};
use roverhat_protocol::{CommandId, ResponseCode};

const DOC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/protocol.md");

/// The six example frames of the vendor guide: the doc must show them all.
const GUIDE_EXAMPLES: &[&str] = &[
    "throttle 1=50 2=-100",
    "throttle 1=100 2=100 3=100 4=100",
    "kill",
    "throttle 1=100",
    "throttle 2=100@5s 3=50 4=-25@10s",
    "reset",
];

fn t(p: i64) -> Throttle {
    Throttle::new(p).unwrap()
}

fn timed(p: i64, ms: u64) -> TimedThrottle {
    TimedThrottle::new(t(p), Timeout::millis(ms).unwrap())
}

fn forever(p: i64) -> TimedThrottle {
    TimedThrottle::new(t(p), Timeout::Forever)
}

/// The command each vocabulary label of the doc names.
fn command_table() -> Vec<(&'static str, Command)> {
    let un = TimedThrottle::UNCHANGED;
    vec![
        ("throttle 1=100", Command::SetMotor1(t(100))),
        (
            "throttle 1=50 2=-100",
            Command::SetMotors12([t(50), t(-100)]),
        ),
        ("throttle 3=40 4=-40", Command::SetMotors34([t(40), t(-40)])),
        (
            "throttle 1=100 2=100 3=100 4=100",
            Command::SetAll([t(100); 4]),
        ),
        (
            "throttle 2=100@5s 3=50 4=-25@10s",
            Command::SetAllFinite([un, timed(100, 5000), forever(50), timed(-25, 10_000)]),
        ),
        (
            "throttle 1=25@250ms 2=25@250ms 3=25@250ms 4=25@250ms",
            Command::SetAllFinite([timed(25, 250); 4]),
        ),
        (
            "throttle 1=-30 3=-30",
            Command::SetAllFinite([forever(-30), un, forever(-30), un]),
        ),
        ("kill", Command::KillAll),
        (
            "peripheral modi on",
            Command::SetPeripheralState {
                peripheral: Peripheral::Modi,
                state: Switch::On,
            },
        ),
        ("reset", Command::SystemReset),
        ("nop", Command::Nop),
        (
            "dead-zones 20 20 100 100",
            Command::SetDeadZones(DeadZones {
                left_x: 20,
                left_y: 20,
                right_x: 100,
                right_y: 100,
            }),
        ),
        (
            "csa-gains 3 3 1 0",
            Command::SetCsaGains([CsaGain::G2, CsaGain::G2, CsaGain::G0_5, CsaGain::G0_25]),
        ),
        ("telemetry on", Command::ControlTelemetry(Switch::On)),
    ]
}

/// A fenced example: its tag, label line and bytes.
struct Block {
    tag: String,
    label: String,
    bytes: Vec<u8>,
    line: usize,
}

fn blocks(doc: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut lines = doc.lines().enumerate();
    while let Some((n, l)) = lines.next() {
        let Some(tag) = l.trim().strip_prefix("```") else {
            continue;
        };
        if tag != "frame" && tag != "telemetry" {
            // Skip any other fenced block whole.
            for (_, l) in lines.by_ref() {
                if l.trim() == "```" {
                    break;
                }
            }
            continue;
        }
        let (_, label) = lines.next().expect("label line");
        let label = label
            .trim()
            .strip_prefix("# ")
            .unwrap_or_else(|| panic!("line {}: block without a # label", n + 2))
            .to_owned();
        let mut bytes = Vec::new();
        for (_, l) in lines.by_ref() {
            if l.trim() == "```" {
                break;
            }
            for tok in l.split_whitespace() {
                let digits = tok
                    .strip_prefix("0x")
                    .unwrap_or_else(|| panic!("line {}: '{tok}' not in 0x notation", n + 1));
                assert_eq!(digits.len(), 2, "line {}: '{tok}'", n + 1);
                bytes.push(u8::from_str_radix(digits, 16).unwrap());
            }
        }
        out.push(Block {
            tag: tag.to_owned(),
            label,
            bytes,
            line: n + 1,
        });
    }
    out
}

/// `key=a,b,c` options of a label.
fn option<'a>(words: &[&'a str], key: &str) -> Option<Vec<&'a str>> {
    words
        .iter()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
        .map(|v| v.split(',').collect())
}

fn ints<const N: usize>(words: &[&str], key: &str) -> [i64; N] {
    let mut out = [0; N];
    if let Some(v) = option(words, key) {
        assert_eq!(v.len(), N, "{key}");
        for (o, s) in out.iter_mut().zip(v) {
            *o = s.parse().unwrap();
        }
    }
    out
}

fn currents(words: &[&str]) -> [f32; 4] {
    let mut out = [0.0; 4];
    if let Some(v) = option(words, "currents") {
        assert_eq!(v.len(), 4);
        for (o, s) in out.iter_mut().zip(v) {
            *o = s.parse().unwrap();
        }
    }
    out
}

fn i16s(v: [i64; 3]) -> [i16; 3] {
    v.map(|x| i16::try_from(x).unwrap())
}

fn code_by_name(name: &str) -> ResponseCode {
    *ResponseCode::ALL
        .iter()
        .find(|c| c.name() == name)
        .unwrap_or_else(|| panic!("no response code {name}"))
}

fn expected_response(label: &str) -> ResponseFrame {
    let words: Vec<&str> = label.split_whitespace().collect();
    assert_eq!(words[0], "response");
    let id = u16::from_str_radix(words[1].strip_prefix("0x").unwrap(), 16).unwrap();
    let sensors = SensorBlock {
        accel: i16s(ints(&words, "accel")),
        gyro: i16s(ints(&words, "gyro")),
        tof_mm: u16::try_from(ints::<1>(&words, "tof")[0]).unwrap(),
        currents: currents(&words),
    };
    ResponseFrame::new(CommandId::from(id), code_by_name(words[2]), sensors)
}

fn expected_telemetry(label: &str) -> Telemetry {
    let words: Vec<&str> = label.split_whitespace().collect();
    let index = u8::try_from(ints::<1>(&words, "index")[0]).unwrap();
    match words[0] {
        "imu" => Telemetry::Imu {
            index,
            accel: i16s(ints(&words, "accel")),
            gyro: i16s(ints(&words, "gyro")),
            tof_mm: u16::try_from(ints::<1>(&words, "tof")[0]).unwrap(),
        },
        "currents" => Telemetry::Currents {
            index,
            currents: currents(&words),
        },
        other => panic!("unknown telemetry label {other}"),
    }
}

#[test]
fn every_doc_example_is_what_its_label_says() {
    let doc = std::fs::read_to_string(DOC).expect("docs/protocol.md");
    let table = command_table();
    let mut seen_commands = BTreeSet::new();
    let (mut commands, mut responses, mut packets) = (0, 0, 0);
    for b in blocks(&doc) {
        let at = format!("docs/protocol.md:{} ({})", b.line, b.label);
        match b.tag.as_str() {
            "telemetry" => {
                let want = expected_telemetry(&b.label);
                assert_eq!(Telemetry::parse(&b.bytes), Ok(want), "{at}");
                assert_eq!(want.to_bytes().to_vec(), b.bytes, "{at}");
                packets += 1;
            }
            _ => {
                if let Some(vocab) = b.label.strip_prefix("rover frame encode ") {
                    let (_, cmd) = table
                        .iter()
                        .find(|(words, _)| *words == vocab)
                        .unwrap_or_else(|| panic!("{at}: add '{vocab}' to the table"));
                    let frame =
                        CommandFrame::parse(&b.bytes).unwrap_or_else(|e| panic!("{at}: {e}"));
                    assert_eq!(frame.command(), Ok(*cmd), "{at}");
                    assert_eq!(CommandFrame::from(cmd).to_bytes().to_vec(), b.bytes, "{at}");
                    seen_commands.insert(vocab.to_owned());
                    commands += 1;
                } else {
                    let want = expected_response(&b.label);
                    let frame =
                        ResponseFrame::parse(&b.bytes).unwrap_or_else(|e| panic!("{at}: {e}"));
                    assert_eq!(frame, want, "{at}");
                    assert_eq!(want.to_bytes().to_vec(), b.bytes, "{at}");
                    responses += 1;
                }
            }
        }
    }
    for g in GUIDE_EXAMPLES {
        assert!(seen_commands.contains(*g), "guide example '{g}' missing");
    }
    for (words, _) in &table {
        assert!(
            seen_commands.contains(*words),
            "table entry '{words}' unused"
        );
    }
    assert!(commands >= 6 && responses >= 3 && packets >= 2);
}

#[test]
fn block_reader_rejects_what_it_does_not_know() {
    let doc = "text\n```frame\n# response 0x0016 SUCCESS\n0xEF 0xBE\n0xAD\n```\n```rust\nlet x = 1;\n```\n";
    let b = blocks(doc);
    assert_eq!(b.len(), 1);
    assert_eq!(b[0].bytes, [0xEF, 0xBE, 0xAD]);
    assert_eq!(b[0].line, 2);
    let r = std::panic::catch_unwind(|| blocks("```frame\nno label\n```\n"));
    assert!(r.is_err());
}
