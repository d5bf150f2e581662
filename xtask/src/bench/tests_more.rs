//! The network, fleet and python sections on fixed figures, and the merge
//! of a partial run into an earlier one.

use super::super::link::tests::run;
use super::super::link::{Client, Peer, Set};
use super::super::*;
use super::{has, report};
use crate::fleet::{self as fleet_task, RunResult};
use crate::network::{self as network_task, Ping, Row, Versions};

fn ping(rate: f64, p50: f64, p99: f64, lost: u64) -> Ping {
    Ping {
        commands_per_s: Some(rate),
        p50_ms: Some(p50),
        p99_ms: Some(p99),
        max_ms: Some(p99 + 1.0),
        answered: Some(500 - lost),
        lost: Some(lost),
    }
}

/// Two bridges: the bare pty and socat with `nodelay`.
pub fn network() -> network_task::Report {
    network_task::Report {
        command: "cargo xtask bench-network --count 500".into(),
        build: "release".into(),
        count: 500,
        wire_limit_per_s: 174.5,
        cores: 2,
        load_average: Some("1.25".into()),
        versions: Versions {
            socat: Some("socat version 1.8.0.0".into()),
            ser2net: Some("ser2net version 4.6.1".into()),
        },
        rows: vec![
            Row {
                bridge: "none".into(),
                name: "none (`rover --port` on the pty)".into(),
                rover: Some(ping(170.44, 5.81, 6.38, 0)),
                python: None,
            },
            Row {
                bridge: "socat_nodelay".into(),
                name: "socat with `,nodelay`".into(),
                rover: Some(ping(160.04, 5.86, 9.0, 0)),
                python: Some(ping(158.96, 6.04, 12.35, 1)),
            },
        ],
    }
}

fn fleet_run(label: &str, n: u32, received: u64, expected: u64, p99: f64) -> RunResult {
    RunResult {
        label: label.into(),
        n,
        received,
        expected,
        loss: 1.0 - received as f64 / expected as f64,
        rate_ratio: received as f64 / (f64::from(n) * 10.0 * 10.0),
        p50_ms: Some(1.5),
        p99_ms: Some(p99),
        cpu_per_rover_pct: 20.0 / f64::from(n),
        rover_cpu_pct: 20.0,
        broker_cpu_pct: 4.0,
    }
}

/// One bridge alone within the bar, a fleet of 100 outside it (p99).
pub fn fleet() -> fleet_task::Report {
    fleet_task::Report {
        rate_hz: 10.0,
        seconds: 10,
        broker: "mosquitto version 2.0.21".into(),
        cores: 2,
        bar: fleet_task::BAR.into(),
        largest_passing: Some(1),
        runs: vec![
            fleet_run("one bridge alone", 1, 100, 100, 3.2),
            fleet_run("fleet of 100", 100, 9900, 10_000, 150.0),
        ],
    }
}

/// Two rounds of 1001 commands a client, chosen so that the CPU figures
/// are round numbers: the package 600 µs a command, pyserial 400 µs.
pub fn python() -> Set {
    Set {
        baud: Some(115_200),
        count: 1001,
        rounds: 2,
        peer: Some(Peer {
            python: "Python 3.11.7".into(),
            pyserial: "3.5".into(),
        }),
        peer_missing: None,
        runs: vec![
            run(Client::Pyserial, 0, 1, 0.006, 5.9, 0.030),
            run(Client::Python, 0, 1, 0.006, 6.0, 0.050),
            run(Client::Pyserial, 1, 1001, 5.8, 5.83, 0.430),
            run(Client::Python, 1, 1001, 5.9, 5.95, 0.650),
            run(Client::Pyserial, 2, 1001, 6.0, 5.85, 0.430),
            run(Client::Python, 2, 1001, 6.1, 5.97, 0.650),
        ],
    }
}

#[test]
fn network_table_and_commands() {
    let md = render(&report());
    has(
        &md,
        "## Network bridges (socat, ser2net)\n\nEach row puts a bridge",
    );
    has(
        &md,
        "```sh\ncargo xtask bench-network --count 500\n# target/bench/network.json holds the figures\n```",
    );
    has(
        &md,
        "500 NOPs a client through each bridge in front of the paced twin \
         (`rover sim --baud 115200 --pty-link`), loopback, release build, load average 1.25",
    );
    has(
        &md,
        "| none (`rover --port` on the pty) | 170.4/s, p50 5.8 ms, p99 6.4 ms, 0 lost | - |",
    );
    has(
        &md,
        "| socat with `,nodelay` | 160.0/s, p50 5.9 ms, p99 9.0 ms, 0 lost | 159.0/s, p50 6.0 ms, p99 12.3 ms, 1 lost |",
    );
    has(
        &md,
        "socat version 1.8.0.0; ser2net version 4.6.1; 2 cores.",
    );
}

#[test]
fn fleet_table_bar_and_commands() {
    let md = render(&report());
    has(
        &md,
        "cargo xtask bench-fleet --n 100 --rate 10 --seconds 10\n",
    );
    has(&md, "`rover sim --fleet 100` (100 twins in one process");
    has(
        &md,
        "| one bridge alone | 1 | 100 | 0.00 % | 100.0 % | 1.50 ms | 3.20 ms | 20.00 % | 20.0 % | 4.0 % |",
    );
    // 9900 of 10000: 1 % lost, 99 % of 100 x 10 Hz x 10 s.
    has(
        &md,
        "| fleet of 100 | 100 | 9900 | 1.00 % | 99.0 % | 1.50 ms | 150.00 ms | 0.20 % | 20.0 % | 4.0 % |",
    );
    has(
        &md,
        "| run | bar: loss <= 1 %, p99 <= 100 ms, rate >= 95 % |",
    );
    has(
        &md,
        "| one bridge alone | met |\n| fleet of 100 | not met |\n",
    );
}

#[test]
fn python_beside_pyserial() {
    let md = render(&report());
    has(
        &md,
        "| figure at 115200 baud | roverhat (Python) | pyserial | roverhat / pyserial |",
    );
    // 2002 answers in 12.0 s against 2002 in 11.8 s.
    has(&md, "| commands/s | 166.8 | 169.7 | 0.98 |");
    // (2 x 0.650 - 2 x 0.050) / 2000 and (2 x 0.430 - 2 x 0.030) / 2000.
    has(&md, "| CPU per command, µs | 600.0 | 400.0 | 1.50 |");
    has(
        &md,
        "| CPU of a 1-command run (start-up), ms | 50.0 | 30.0 | 1.67 |",
    );
    has(&md, "| answered / sent | 2002 / 2002 | 2002 / 2002 |  |");
    has(&md, "venv/bin/pip install -r bench/requirements.txt .\n");
    has(
        &md,
        "time venv/bin/python bench/python_ping.py /tmp/rover-pty --count 1001",
    );
    has(&md, "(Python 3.11.7, pyserial 3.5)");
}

#[test]
fn a_partial_run_keeps_the_other_sections() {
    let earlier = report();
    let mut fresh = report();
    fresh.sections = vec!["machine".into(), "python".into()];
    fresh.quick = true;
    fresh.run_time_s = 7;
    let mut set = python();
    set.count = 200;
    fresh.python = Some(Measured::Measured(set));
    fresh.network = None;
    fresh.qemu = None;
    fresh.machine.nproc = 4;
    let m = merge(earlier.clone(), fresh);
    assert_eq!(m.sections, SECTIONS);
    assert!(matches!(&m.python, Some(Measured::Measured(s)) if s.count == 200));
    assert_eq!(
        serde_json::to_value(&m.network).unwrap(),
        serde_json::to_value(&earlier.network).unwrap()
    );
    assert!(m.qemu.is_some() && m.paced.is_some() && m.fleet.is_some());
    assert_eq!((m.machine.nproc, m.run_time_s, m.quick), (4, 7, true));

    // A section the fresh run measured replaces the earlier one, even as
    // not measured; a section neither ran stays out.
    let mut earlier = report();
    earlier.sections = vec!["machine".into(), "qemu".into(), "network".into()];
    let mut fresh = report();
    fresh.sections = vec!["machine".into(), "callgrind".into(), "network".into()];
    fresh.network = Some(Measured::NotMeasured {
        why: "socat is needed".into(),
    });
    let m = merge(earlier, fresh);
    assert_eq!(m.sections, ["machine", "callgrind", "qemu", "network"]);
    assert!(matches!(m.network, Some(Measured::NotMeasured { .. })));
    let md = render(&m);
    assert!(!md.contains("## Firmware footprint"));
    has(&md, "Not measured (`--skip`): socat is needed.");
}

#[test]
fn the_paced_set_follows_either_of_its_sections() {
    let earlier = report();
    let mut fresh = report();
    fresh.sections = vec!["machine".into(), "pyserial_peer".into()];
    if let Some(Measured::Measured(s)) = &mut fresh.paced {
        s.count = 3;
    }
    let m = merge(earlier, fresh);
    assert!(matches!(&m.paced, Some(Measured::Measured(s)) if s.count == 3));
}

#[test]
fn figures_of_an_older_run_still_read() {
    let mut v = serde_json::to_value(report()).unwrap();
    let o = v.as_object_mut().unwrap();
    for k in ["network", "fleet", "python"] {
        o.remove(k);
    }
    let r: Report = serde_json::from_value(v).unwrap();
    assert!(r.network.is_none() && r.fleet.is_none() && r.python.is_none());
}

#[test]
fn the_floor_clients_show_beside_the_sdk_unpaced() {
    let mut r = report();
    let Some(Measured::Measured(set)) = r.unpaced.as_mut() else {
        panic!("the fixed report has an unpaced set");
    };
    for c in [Client::Floor, Client::FloorVmin] {
        set.runs.push(run(c, 0, 1, 0.006, 5.8, 0.002));
        set.runs.push(run(c, 1, 1001, 5.8, 5.81, 0.162));
        set.runs.push(run(c, 2, 1001, 6.0, 5.82, 0.162));
    }
    let md = render(&r);
    // (0.324 - 2 * 0.002) s over 2000 commands: 160 µs, against pyserial's 400.
    has(
        &md,
        "| the floor: write, poll, read and nothing else (`floor_ping`), of pyserial's | 160.0 µs: 0.40 |",
    );
    has(
        &md,
        "| the floor without a timeout (`floor_ping --wait vmin`), of pyserial's | 160.0 µs: 0.40 |",
    );
    has(&md, "| floor (`floor_ping`: write, poll, read) |");
    has(
        &md,
        "time target/release/examples/floor_ping /tmp/rover-pty --count 10000 --wait vmin\n",
    );
    // Paced, the floor did not run and has no row of its own.
    assert_eq!(md.matches("| the floor").count(), 2, "{md}");
}

/// Rounds where noise takes 1000 ns a MiB and `near_valid` of the
/// command accumulator twice that, but for one round where the machine
/// was slow for both (the ratio holds) and one where only `near_valid`
/// was (an outlier the median leaves out).
fn rounds() -> accumulators::Rounds {
    let series = |acc: &str, input: &str, bytes: u64, ns: Vec<u64>| accumulators::Series {
        accumulator: acc.into(),
        input: input.into(),
        bytes,
        frames: 0,
        drops: 0,
        ns,
    };
    let mut all = Vec::new();
    for acc in accumulators::ACCUMULATORS {
        for (_, _, kind) in accumulators::KINDS {
            let (small, big) = if acc == "CommandAccumulator" && kind == "near_valid" {
                (vec![125, 250, 125], vec![2000, 4000, 6000])
            } else {
                (vec![62, 125, 62], vec![1000, 2000, 1000])
            };
            all.push(series(acc, kind, accumulators::SMALL, small));
            all.push(series(acc, kind, accumulators::BIG, big));
        }
    }
    accumulators::Rounds {
        rounds: 3,
        series: all,
    }
}

#[test]
fn accumulator_ratios_come_from_the_rounds_pairwise() {
    let r = rounds();
    // Per round 1000/2000, 2000/4000, 1000/6000: the median is 0.5.
    assert_eq!(r.ratio("near_valid", "CommandAccumulator"), Some(0.5));
    assert_eq!(r.ratio("preambles", "ResponseAccumulator"), Some(1.0));
    // 1 MiB over 64 KiB: (250/65536) / (4000/1048576) = 1.0 in round 2.
    let x = r.scaling("near_valid", "CommandAccumulator").unwrap();
    assert!((x - 1.0).abs() < 1e-12, "{x}");
    let mut report = report();
    let Some(Measured::Measured(acc)) = report.accumulators.as_mut() else {
        panic!("the fixed report has accumulator figures");
    };
    acc.rounds = Some(r);
    let (ratio, kind, name) = acc.slowest().unwrap();
    assert_eq!(
        (ratio, kind, name),
        (0.5, "near_valid_overlapped", "CommandAccumulator")
    );
    let md = render(&report);
    has(&md, "### Interleaved rounds");
    has(&md, "--example accumulator_rounds -- 3\n");
    has(
        &md,
        "| accumulator, slowest input against noise (1 MiB, interleaved rounds) | 0.50 (`near_valid_overlapped`, `CommandAccumulator`) | >= 0.5 | met |",
    );
    has(
        &md,
        "| `CommandAccumulator` | `near_valid` | 524288 | 262144 | 1.00 | 0.50 |",
    );
}

#[test]
fn accumulator_figures_without_rounds_still_load() {
    let old = r#"{"samples":200,"rows":[],"raw":"x"}"#;
    let fig: accumulators::Figures = serde_json::from_str(old).unwrap();
    assert_eq!((fig.divan.samples, fig.rounds), (200, None));
    let text = accumulators::parse_rounds(
        r#"{"rounds":1,"series":[{"accumulator":"CommandAccumulator","input":"noise","bytes":65536,"frames":0,"drops":0,"ns":[5]}]}"#,
    )
    .unwrap();
    assert_eq!(text.series[0].ns, [5]);
    assert!(accumulators::parse_rounds("no figures").is_err());
}
