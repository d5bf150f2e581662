//! The renderer on fixed figures.

use super::divan::{Row, Unit};
use super::link::{self, Client};
use super::*;

#[path = "tests_more.rs"]
mod more;

fn bytes_row(path: &str, mb_s: f64) -> Row {
    Row {
        path: path.into(),
        median_ns: 1.0,
        median_rate: Some((mb_s * 1e6, Unit::Bytes)),
    }
}

fn items_row(path: &str, ns: f64) -> Row {
    Row {
        path: path.into(),
        median_ns: ns,
        median_rate: Some((1e9 / ns, Unit::Items)),
    }
}

/// Every section measured, with made-up but plausible figures.
pub fn report() -> Report {
    let mut acc_rows = Vec::new();
    for (acc, noise) in [
        ("CommandAccumulator", 1000.0),
        ("ResponseAccumulator", 1200.0),
    ] {
        for (kind, share) in [
            ("noise_input", 1.0),
            ("valid_frames", 0.5),
            ("preambles_back_to_back", 0.2),
            ("near_valid_overlapped", 0.4),
        ] {
            acc_rows.push(bytes_row(&format!("{kind}/{acc}/65536"), noise * share));
            acc_rows.push(bytes_row(
                &format!("{kind}/{acc}/1048576"),
                noise * share * 0.98,
            ));
        }
    }
    // The response accumulator's worst case is the slowest: 0.13 of noise.
    acc_rows.retain(|r| r.path != "preambles_back_to_back/ResponseAccumulator/1048576");
    acc_rows.push(bytes_row(
        "preambles_back_to_back/ResponseAccumulator/1048576",
        156.0,
    ));
    let mut unpaced = link::tests::paced();
    unpaced.baud = None;
    unpaced.count = 10_000;
    Report {
        quick: false,
        sections: SECTIONS.iter().map(|s| (*s).to_string()).collect(),
        machine: machine::Figures {
            date_utc: "2026-12-13 17:08".into(),
            nproc: 2,
            cpu: "Intel(R) Xeon(R) Processor".into(),
            kernel: "Linux 6.18".into(),
            rustc: "rustc 1.95.0".into(),
            valgrind: Some("valgrind-3.19.0".into()),
            load_at_start: "0.63 1.04 1.22".into(),
            git_revision: "85650dc".into(),
            uncommitted: vec![],
        },
        accumulators: Some(Measured::Measured(accumulators::Figures {
            divan: divan::Figures {
                samples: 200,
                rows: acc_rows,
                raw: "accumulators   fastest │ ...".into(),
            },
            rounds: None,
        })),
        firmware_core: Some(Measured::Measured(firmware_core::Figures {
            samples: 200,
            rows: vec![
                Row {
                    path: "set_motor1".into(),
                    median_ns: 123.8,
                    median_rate: Some((8.074e6, Unit::Items)),
                },
                items_row("nop", 110.0),
            ],
            raw: "device ...".into(),
        })),
        callgrind: Some(Measured::Measured(callgrind::Figures {
            n: 1000,
            valgrind: "valgrind-3.19.0".into(),
            rows: vec![callgrind::Row {
                example: "callgrind_command".into(),
                input: "set_motor1".into(),
                ir0: 302_873,
                ir1: 1_589_927,
            }],
        })),
        paced: Some(Measured::Measured(link::tests::paced())),
        unpaced: Some(Measured::Measured(unpaced)),
        syscalls: Some(Measured::Measured(syscalls::Figures {
            strace: "strace -- version 6.1".into(),
            counts: vec![
                syscalls::Count {
                    client: link::Client::Sdk,
                    baud: Some(115_200),
                    count: 500,
                    answered: 500,
                    per_command: 8.0,
                    by_call: vec![("ppoll".into(), 3.0), ("read".into(), 2.0)],
                },
                syscalls::Count {
                    client: link::Client::Pyserial,
                    baud: Some(115_200),
                    count: 500,
                    answered: 500,
                    per_command: 80.0,
                    by_call: vec![("pselect6".into(), 40.0), ("read".into(), 39.0)],
                },
            ],
        })),
        sim_speed: Some(Measured::Measured(sim_speed::Figures {
            virtual_s: 600,
            runs: 9,
            factor: 7146.0,
            printed: "600 virtual s ... speed factor 7146x\n".into(),
        })),
        footprint: Some(Measured::Measured(footprint::Figures {
            minimal: image("core", 14148, 0, 1896, 24, 4),
            board: image("board", 20480, 8, 3064, 32, 8),
            nrf: Some(image("nrf", 262144, 4096, 28672, 384, 96)),
        })),
        qemu: Some(Measured::Measured(qemu::tests::figures())),
        network: Some(Measured::Measured(more::network())),
        fleet: Some(Measured::Measured(more::fleet())),
        python: Some(Measured::Measured(more::python())),
        run_time_s: 101,
    }
}

/// One image's sizes, budgets in KiB.
fn image(
    name: &str,
    text: u64,
    data: u64,
    bss: u64,
    flash_kib: u64,
    ram_kib: u64,
) -> crate::footprint::Figures {
    crate::footprint::Figures {
        image: name.into(),
        text,
        data,
        bss,
        flash: text + data,
        ram: data + bss,
        flash_budget: flash_kib * 1024,
        ram_budget: ram_kib * 1024,
        flash_by_origin: [("roverhat_firmware".to_string(), text / 2)].into(),
        ram_by_origin: Default::default(),
        largest: vec![(text / 4, "T".into(), format!("{name}::main"))],
    }
}

fn has(md: &str, line: &str) {
    assert!(md.contains(line), "missing {line:?} in\n{md}");
}

#[test]
fn sections_come_in_report_order() {
    let md = render(&report());
    let headings: Vec<&str> = md.lines().filter(|l| l.starts_with("## ")).collect();
    assert_eq!(
        headings,
        [
            "## Machine",
            "## Goals",
            "## Frame accumulator throughput",
            "## Firmware core on the host",
            "## Instruction counts (callgrind)",
            "## UART throughput through the simulator at 115200 baud",
            "## pyserial peer client",
            "## Host overhead (no baud pacing)",
            "## System calls per command",
            "## Simulator speed factor",
            "## Firmware footprint",
            "## The firmware on an emulated board (QEMU mps2-an386)",
            "## Network bridges (socat, ser2net)",
            "## Fleet over MQTT (mosquitto)",
            "## roverhat Python package",
        ]
    );
    assert!(md.starts_with("# Benchmarks\n"));
    assert!(md.ends_with("Run time: 101 s.\n"));
    has(&md, "| mode | full (`cargo xtask bench`) |");
}

#[test]
fn ratios_are_computed_from_the_figures() {
    let md = render(&report());
    // Accumulators: 1 MiB over 64 KiB, and over noise.
    has(&md, "| `valid_frames` | 500 | 490 | 0.98 | 0.50 |");
    has(
        &md,
        "| `preambles_back_to_back` | 240 | 156 | 0.65 | 0.13 |",
    );
    has(
        &md,
        "`preambles_back_to_back` (`ResponseAccumulator`) | 0.13 and 7.5x |",
    );
    // 156 / 240 is 35 % below: the scaling goal is not met.
    has(
        &md,
        "| 35 % | at most 10 % (constant time per byte): not met |",
    );
    // Firmware core: 8.074 M/s over 174.5/s.
    has(&md, "| `set_motor1` | 124 | 8.07 million | 46257 |");
    has(&md, "| `nop_with_telemetry` | missing |");
    // Callgrind: (1589927 - 302873) / 1000.
    has(&md, "| 302873 | 1589927 | 1287.1 |");
    // The SDK at 2002 answers in 11.8 s: 169.7/s, 0.972 of the wire limit.
    has(
        &md,
        "| SDK (`rover ping`) | 169.7 | **0.972** | at least 0.99: not met | 5.830 | 200.0 |",
    );
    has(&md, "| pyserial | 169.7 | **0.972** |  | 5.840 | 400.0 |");
    has(&md, "| wire time (D23) | 5729.2 | 0.0 | 1.000 |");
    has(
        &md,
        "| fastest (median over rounds of each round's fastest) | 5780.0 | 50.8 | 0.991 |",
    );
    has(
        &md,
        "| median (median over rounds) | 5830.0 | 100.8 | 0.983 |",
    );
    has(&md, "| mean (elapsed / answers) | 5894.1 | 164.9 | 0.972 |");
    has(&md, "| twin preempted, SDK rounds | 200 |");
    has(
        &md,
        "| load average (1 min) after each round | 1.10 to 1.20 |",
    );
    // pyserial against the SDK.
    has(&md, "| CPU per command, µs | 200.0 | 400.0 | 2.00 |");
    // (0.1075 + 0.1075) s over 1001 commands.
    has(&md, " | 214.8 |");
    // Footprint: both images, each beside its budgets.
    has(
        &md,
        "| minimal board | flash | 14148 | 13.8 | 24.0 | 58 % | within budget: met |",
    );
    has(
        &md,
        "| minimal board | RAM | 1896 | 1.9 | 4.0 | 46 % | within budget: met |",
    );
    // 20488 of 32768 bytes of flash, 3072 of 8192 of RAM.
    has(
        &md,
        "| QEMU board image | flash | 20488 | 20.0 | 32.0 | 63 % | within budget: met |",
    );
    has(
        &md,
        "| QEMU board image | RAM | 3072 | 3.0 | 8.0 | 38 % | within budget: met |",
    );
    has(
        &md,
        "<summary>cargo xtask footprint output, QEMU board image</summary>",
    );
    has(&md, "target: thumbv7em-none-eabihf, image: board\n");
    // 266240 of 393216 bytes of flash, 32768 of 98304 of RAM.
    has(
        &md,
        "| nRF52840 image | flash | 266240 | 260.0 | 384.0 | 68 % | within budget: met |",
    );
    has(
        &md,
        "| nRF52840 image | RAM | 32768 | 32.0 | 96.0 | 33 % | within budget: met |",
    );
    has(
        &md,
        "<summary>cargo xtask nrf output, nRF52840 image</summary>",
    );
    has(
        &md,
        "Speed factor: **7146x** real time, the median of 9 runs",
    );
}

#[test]
fn each_figure_has_its_command() {
    let md = render(&report());
    has(
        &md,
        "cargo bench -p roverhat-protocol --bench accumulators -- --sample-count 200\n",
    );
    has(
        &md,
        "cargo bench -p roverhat-firmware --bench device -- --sample-count 200\n",
    );
    has(&md, "valgrind --tool=callgrind --callgrind-out-file=cg.out \"${CARGO_TARGET_DIR:-target}\"/release/examples/callgrind_command 1000 set_motor1\n");
    has(
        &md,
        "release/rover sim --baud 115200 --pty-link /tmp/rover-pty",
    );
    has(&md, "release/rover sim --pty-link /tmp/rover-pty");
    has(&md, "ping --count 10000 --json");
    has(
        &md,
        "time venv/bin/python bench/pyserial_ping.py /tmp/rover-pty --count 1001\n",
    );
    has(
        &md,
        "cargo run --release -p roverhat-sim --example twin_speed -- 600 9\n",
    );
    has(&md, "```sh\ncargo xtask footprint\ncargo xtask nrf\n```");
    has(&md, "`cargo xtask qemu --pty-link /tmp/qemu-uart0 &` then ");
    has(
        &md,
        "rover --port /tmp/qemu-uart0 ping --count 2000 --json`",
    );
}

#[test]
fn the_report_recommends_nothing() {
    let md = render(&report()).to_lowercase();
    for word in ["sleep", "spin", "busy", "should", "fix", "rerun on"] {
        assert!(!md.contains(word), "the report says {word:?}");
    }
}

#[test]
fn sections_not_measured_say_why() {
    let mut r = report();
    r.callgrind = Some(Measured::NotMeasured {
        why: "valgrind is needed".into(),
    });
    if let Some(Measured::Measured(set)) = &mut r.paced {
        set.runs.retain(|run| run.client == Client::Sdk);
        set.peer = None;
        set.peer_missing = Some("python3 with venv is needed".into());
    }
    r.sections = vec!["machine".into(), "callgrind".into(), "pyserial_peer".into()];
    let md = render(&r);
    has(
        &md,
        "## Instruction counts (callgrind)\n\nNot measured (`--skip`): valgrind is needed.\n",
    );
    has(
        &md,
        "## pyserial peer client\n\nNot measured (`--skip`): python3 with venv is needed.\n",
    );
    assert!(!md.contains("## Firmware footprint"));
    r.qemu = Some(Measured::NotMeasured {
        why: "qemu-system-arm is needed".into(),
    });
    r.sections.push("qemu".into());
    has(
        &render(&r),
        "## The firmware on an emulated board (QEMU mps2-an386)\n\nNot measured (`--skip`): qemu-system-arm is needed.\n",
    );
}

#[test]
fn figures_survive_json() {
    let r = report();
    let json = serde_json::to_string(&r).unwrap();
    let back: Report = serde_json::from_str(&json).unwrap();
    assert_eq!(render(&back), render(&r));
}

#[test]
fn sections_are_selected_in_report_order() {
    assert_eq!(select(&[]).unwrap().len(), SECTIONS.len());
    assert_eq!(
        select(&["footprint".into(), "callgrind".into()]).unwrap(),
        ["machine", "goals", "callgrind", "footprint"]
    );
    assert!(select(&["nope".into()]).is_err());
}

#[test]
fn the_wire_limit_is_d23s() {
    assert_eq!(format!("{:.2}", wire::us()), "5729.17");
    assert_eq!(format!("{:.1}", wire::rate()), "174.5");
}

#[test]
fn a_missing_tool_fails_unless_skipped() {
    let ctx = |skip| Ctx {
        quick: true,
        skip,
        work: PathBuf::from("unused"),
        rover: None,
        peer: None,
    };
    let missing = || -> Result<()> { bail!("valgrind is needed") };
    let err = ctx(false).need(missing()).unwrap_err();
    assert!(format!("{err:#}").contains("valgrind is needed"));
    assert!(format!("{err:#}").contains("--skip"));
    assert_eq!(
        ctx(true).need(missing()).unwrap(),
        Err("valgrind is needed".to_string())
    );
    assert_eq!(ctx(false).need(Ok(7)).unwrap(), Ok(7));
}
