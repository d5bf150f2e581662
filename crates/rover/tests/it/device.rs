//! End-to-end tests of the device commands, `watch`, `ping` and the error
//! contract: the `rover` binary runs against the SDK's fake board served
//! over TCP, as a script would run it against the simulator.

use crate::common;

use std::io::{BufRead, BufReader};
use std::process::{Command as Process, Stdio};
use std::time::{Duration, Instant};

use common::{run, run_on, snapshot_json, FakeServer};
use predicates::prelude::*;
use roverhat::{CsaGain, DeadZones, Switch};
use roverhat_protocol::{CommandId, ResponseCode};

const GUIDE_0005: [u8; 27] = [
    0xEF, 0xBE, 0xAD, 0xDE, 0x05, 0x00, 0x32, 0x9C, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xAB,
];

fn ok(server: &FakeServer, args: &str) -> String {
    let (out, err, code) = run_on(server, args);
    assert_eq!(code, 0, "{args}: {err}");
    assert!(err.is_empty(), "{args}: {err}");
    out
}

#[test]
fn throttle_kill_and_the_guide_frame() {
    let s = FakeServer::start();
    let out = ok(&s, "throttle 1=50 2=-100");
    assert!(
        out.starts_with("0x0005 (Set Motor 1 and 2 Throttles): SUCCESS (0x0000) in "),
        "{out}"
    );
    assert_eq!(s.device.motors(), [50, -100, 0, 0]);
    // Byte for byte the guide's example frame.
    assert_eq!(s.device.received()[0].to_bytes(), GUIDE_0005);

    ok(&s, "throttle 3=-7 4=7");
    assert_eq!(s.device.motors(), [50, -100, -7, 7]);
    ok(&s, "throttle 1=100 2=100 3=100 4=100");
    assert_eq!(s.device.motors(), [100; 4]);
    let out = ok(&s, "kill");
    assert!(
        out.starts_with("0x0007 (Kill All Motors): SUCCESS"),
        "{out}"
    );
    assert_eq!(s.device.motors(), [0; 4]);

    // The guide's 0x0014 example: motor 1 unchanged.
    ok(&s, "throttle 2=100@5s 3=50 4=-25@10s");
    assert_eq!(s.device.motors(), [0, 100, 50, -25]);
    ok(&s, "throttle 2=30@60ms");
    std::thread::sleep(Duration::from_millis(120));
    assert_eq!(s.device.motors()[1], 0, "the 60 ms timeout ran out (D8)");

    ok(&s, "send kill");
    assert_eq!(s.device.received_ids().last(), Some(&CommandId::KillAll));
}

#[test]
fn telemetry_shows_sensors_with_units() {
    let s = FakeServer::start();
    // Telemetry off: only the response line.
    let out = ok(&s, "nop");
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(out.starts_with("0x0016 (No Operation): SUCCESS"), "{out}");

    ok(&s, "telemetry on");
    assert!(s.device.telemetry_enabled());
    ok(&s, "throttle 1=50");
    let out = ok(&s, "nop");
    for needle in [
        "accel Z                 999.912 mg (raw 4098)",
        "gyro X                  0.0 mdps (raw 0)",
        "TOF distance            0 mm",
        "motor 1 current         0.300 A",
    ] {
        assert!(out.contains(needle), "{needle}: {out}");
    }
    ok(&s, "telemetry off");
    assert!(!s.device.telemetry_enabled());
}

#[test]
fn settings_commands_reach_the_board() {
    let s = FakeServer::quick_resets();
    ok(&s, "dead-zones 1 2 0x10 65535");
    assert_eq!(
        s.device.dead_zones(),
        DeadZones {
            left_x: 1,
            left_y: 2,
            right_x: 16,
            right_y: 65535
        }
    );

    let out = ok(&s, "csa-gains 0 1 1.0 2V/A");
    assert!(out.contains("resets 500 ms after this answer"), "{out}");
    assert_eq!(
        s.device.csa_gains(),
        [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2]
    );

    // The next command lands in the reset window: the client waits it out.
    let out = ok(&s, "peripheral modi on");
    assert!(
        out.starts_with("0x000D (Set Peripheral State): SUCCESS"),
        "{out}"
    );
    assert_eq!(s.device.modi(), Switch::On);

    let out = ok(&s, "reset");
    assert!(out.contains("resets 1000 ms"), "{out}");
    wait_for_reset(&s);
    assert_eq!(s.device.resets(), 3, "csa-gains, peripheral, reset");

    let out = ok(&s, "raw 0x0016");
    assert!(out.starts_with("0x0016 (No Operation): SUCCESS"), "{out}");
}

fn wait_for_reset(s: &FakeServer) {
    let t0 = Instant::now();
    while s.device.in_reset_window() && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(!s.device.in_reset_window());
}

#[test]
fn json_replies() {
    let s = FakeServer::quick_resets();
    s.device.set_tof_mm(420);
    let cases = [
        ("throttle_12", "--json throttle 1=50 2=-100"),
        ("telemetry_on", "telemetry on --json"),
        ("nop_telemetry", "--json nop"),
        ("peripheral_on", "--json peripheral modi on"),
        ("nop_after_reset", "--json nop"),
        ("telemetry_on_again", "--json telemetry on"),
        ("kill_tof", "--json kill"),
    ];
    for (name, args) in cases {
        let (out, err, code) = run_on(&s, args);
        assert_eq!(code, 0, "{args}: {err}");
        assert_eq!(out.lines().count(), 1, "{out}");
        insta::assert_snapshot!(format!("json_{name}"), snapshot_json(&out));
        if name == "peripheral_on" {
            // The power-on reset stops the motors and turns telemetry off (D12).
            wait_for_reset(&s);
        }
    }
}

#[test]
fn device_errors_exit_1() {
    let s = FakeServer::start();
    // 0x65 = 101 %: raw bytes are sent unchecked, the board refuses them.
    let (out, err, code) = run_on(&s, "raw 0x0003 65");
    assert_eq!(code, 1, "{err}");
    assert!(out.is_empty());
    assert!(
        err.starts_with(
            "error: 0x0003 (Set Motor 1 Throttle): the device rejected a parameter (INV_PARAM)"
        ),
        "{err}"
    );
    assert!(err.contains("check the values"), "{err}");

    let (out, err, code) = run_on(&s, "--json raw 0x0042 01");
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("does not know this command (INV_CMD)"),
        "{err}"
    );
    insta::assert_snapshot!("json_inv_cmd", snapshot_json(&out));

    s.device.force_codes([ResponseCode::Failure]);
    let (_, err, code) = run_on(&s, "kill");
    assert_eq!(code, 1);
    assert!(err.contains("(FAILURE)"), "{err}");

    s.device.force_codes([ResponseCode::from(0x0042)]);
    let (_, err, code) = run_on(&s, "nop");
    assert_eq!(code, 1);
    assert!(err.contains("unknown response code 0x0042"), "{err}");
}

#[test]
fn out_of_range_is_refused_before_connecting() {
    let s = FakeServer::start();
    for args in [
        "throttle 1=101",
        "throttle 5=10",
        "throttle 1=10@0s",
        "telemetry maybe",
        "peripheral gps on",
        "dead-zones 1 2 3 65536",
        "csa-gains 0 1 2 4",
        "raw 0x10000",
        "kill now",
        "send frobnicate",
    ] {
        let (out, err, code) = run_on(&s, args);
        assert_eq!(code, 2, "{args}: {err}");
        assert!(out.is_empty(), "{args}: {out}");
        assert!(err.starts_with("error: "), "{args}: {err}");
    }
    assert_eq!(s.connections(), 0, "the link was never opened");
    assert!(s.device.received().is_empty());
}

#[test]
fn no_link_lists_ports_and_exits_2() {
    for args in [&["kill"][..], &["watch"], &["ping"], &["throttle", "1=5"]] {
        common::rover()
            .args(args)
            .assert()
            .code(2)
            .stdout(predicate::str::is_empty())
            .stderr(predicate::str::contains("no link to a board given"))
            .stderr(
                predicate::str::contains("Serial ports found:")
                    .or(predicate::str::contains("No serial ports were found")),
            )
            .stderr(predicate::str::contains("--port PATH"))
            .stderr(predicate::str::contains("--tcp ADDR"));
    }
    common::rover()
        .args(["--port", "/dev/x", "--tcp", "127.0.0.1:1", "kill"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains(
            "--port and --tcp each name a link",
        ));
    common::rover()
        .args(["kill", "--timeout", "50"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("no unit"));
}

#[test]
fn transport_errors_exit_3() {
    // Nobody listens on a port just released.
    let addr = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string();
    let (out, err, code) = run(&["--tcp", &addr, "kill"]);
    assert_eq!(code, 3, "{err}");
    assert!(out.is_empty());
    assert!(
        err.starts_with(&format!("error: cannot connect to {addr}")),
        "{err}"
    );
    assert!(err.contains("rover sim --tcp"), "{err}");

    let s = FakeServer::start();
    s.device.set_silent(true);
    let t0 = Instant::now();
    let (_, err, code) = run_on(&s, "--timeout 30ms nop");
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("error: no response to 0x0016 (No Operation)"),
        "{err}"
    );
    assert!(err.contains("3 attempt(s), 30ms each"), "{err}");
    assert!(err.contains("baud rate is 115200"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(5));

    let (_, err, code) = run(&["--port", "/dev/roverhat-no-such-port", "kill"]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("/dev/roverhat-no-such-port not found"),
        "{err}"
    );
    assert!(err.contains("rover ports"), "{err}");
}

#[test]
fn watch_json_lines() {
    let s = FakeServer::start();
    let (out, err, code) = run_on(&s, "watch --format json --count 5 --rate 100");
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("telemetry was off: turning it on"), "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 5, "{out}");
    for (i, l) in lines.iter().enumerate() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["seq"], i);
        assert_eq!(v["sensors"]["accel_z_raw"], 4098);
    }
    insta::assert_snapshot!("watch_json_first", snapshot_json(lines[0]));
    assert!(!s.device.telemetry_enabled(), "restored to off");

    // --json picks JSON Lines too; telemetry already on stays on, quietly.
    ok(&s, "telemetry on");
    let (out, err, code) = run_on(&s, "--json watch --count 2 --rate 100");
    assert_eq!(code, 0, "{err}");
    assert!(err.is_empty(), "{err}");
    assert_eq!(out.lines().count(), 2);
    assert!(s.device.telemetry_enabled());
}

#[test]
fn watch_csv_and_table() {
    let s = FakeServer::start();
    ok(&s, "throttle 1=50 2=-100");
    let (out, err, code) = run_on(&s, "watch --format csv --count 3 --rate 100");
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 4, "{out}");
    assert_eq!(
        lines[0],
        "seq,t_s,accel_x_mg,accel_y_mg,accel_z_mg,gyro_x_mdps,gyro_y_mdps,gyro_z_mdps,tof_mm,motor1_current_a,motor2_current_a,motor3_current_a,motor4_current_a"
    );
    for (i, row) in lines[1..].iter().enumerate() {
        let cells: Vec<&str> = row.split(',').collect();
        assert_eq!(cells.len(), 13, "{row}");
        assert_eq!(cells[0], i.to_string());
        assert_eq!(
            &cells[2..],
            ["0.000", "0.000", "999.912", "0.0", "0.0", "0.0", "0", "0.3", "-0.6", "0", "0"]
        );
    }

    let (out, err, code) = run_on(&s, "watch --count 2 --rate 50");
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 3, "{out}");
    assert!(
        lines[0].contains("az(mg)") && lines[0].contains("I4(A)"),
        "{out}"
    );
    assert!(lines[1].contains("999.9"), "{out}");
    assert!(err.contains("2 readings in"), "{err}");

    // --duration ends it too.
    let t0 = Instant::now();
    let (out, _, code) = run_on(&s, "watch --format csv --duration 300ms --rate 20");
    assert_eq!(code, 0);
    assert!(t0.elapsed() < Duration::from_secs(5));
    let rows = out.lines().count() - 1;
    assert!((2..=9).contains(&rows), "{rows} rows in 300 ms at 20 Hz");
    assert!(!s.device.telemetry_enabled());
}

fn spawn_watch(s: &FakeServer, format: &str) -> std::process::Child {
    Process::new(env!("CARGO_BIN_EXE_rover"))
        .args([
            "--tcp", &s.addr, "watch", "--format", format, "--rate", "50",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_bounded(child: &mut std::process::Child) -> i32 {
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code().unwrap_or(-1);
        }
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            panic!("rover watch did not stop");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn watch_stops_cleanly_on_ctrl_c() {
    let s = FakeServer::start();
    let mut child = spawn_watch(&s, "json");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    for _ in 0..3 {
        let l = lines.next().unwrap().unwrap();
        assert!(l.starts_with("{\"ble_index\""), "{l}");
    }
    assert!(s.device.telemetry_enabled());
    let pid = child.id().to_string();
    let killed = Process::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(killed.success());
    assert_eq!(wait_bounded(&mut child), 0);
    assert!(!s.device.telemetry_enabled(), "restored on Ctrl-C");
}

#[test]
fn watch_stops_cleanly_when_the_pipe_closes() {
    let s = FakeServer::start();
    let mut child = spawn_watch(&s, "csv");
    {
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        assert!(lines.next().unwrap().unwrap().starts_with("seq,"));
        assert!(lines.next().unwrap().unwrap().starts_with("0,"));
    } // `head -2`: the reader goes away.
    assert_eq!(wait_bounded(&mut child), 0);
    assert!(!s.device.telemetry_enabled(), "restored on EPIPE");
}

#[test]
fn ping_json() {
    let s = FakeServer::start();
    let (out, err, code) = run_on(&s, "ping --count 20 --json");
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["sent"], 20);
    assert_eq!(v["answered"], 20);
    let min = v["min_ms"].as_f64().unwrap();
    let p50 = v["p50_ms"].as_f64().unwrap();
    let p99 = v["p99_ms"].as_f64().unwrap();
    let max = v["max_ms"].as_f64().unwrap();
    assert!(min > 0.0 && min <= p50 && p50 <= p99 && p99 <= max, "{v}");
    assert!(v["commands_per_s"].as_f64().unwrap() > 10.0, "{v}");
    insta::assert_snapshot!("ping_json", snapshot_json(&out));
    let nops = s
        .device
        .received_ids()
        .iter()
        .filter(|&&id| id == CommandId::Nop)
        .count();
    assert_eq!(nops, 20);

    // Through a serial bridge at a known rate the wire limit applies (D23).
    let (out, _, code) = run_on(&s, "--baud 115200 ping --count 5");
    assert_eq!(code, 0);
    assert!(out.contains("wire limit  174.5 commands/s"), "{out}");
    // The fake board is not paced: faster than the wire, the run says so
    // instead of giving a fraction (on a slow machine it may not be faster).
    assert!(
        out.contains("27+39 bytes at 10 bits a byte at 115200 baud")
            || out.contains("rover sim --baud 115200"),
        "{out}"
    );
    let (out, _, _) = run_on(&s, "ping --count 5");
    assert!(out.contains("5 NOPs sent, 5 answered, 0 lost"), "{out}");
    assert!(out.contains("wire limit  does not apply"), "{out}");

    // Every answer lost: a transport error.
    s.device.set_silent(true);
    let (out, err, code) = run_on(&s, "--timeout 20ms ping --count 3 --json");
    assert_eq!(code, 3, "{err}");
    let (summary, failure) = out.trim_end().split_once('\n').unwrap();
    let v: serde_json::Value = serde_json::from_str(summary).unwrap();
    assert_eq!((v["sent"].as_u64(), v["lost"].as_u64()), (Some(3), Some(3)));
    // Then the failure's own object.
    let f: serde_json::Value = serde_json::from_str(failure).unwrap();
    assert_eq!(
        (f["kind"].as_str(), f["exit_code"].as_u64()),
        (Some("transport"), Some(3))
    );
    assert!(err.contains("no response"), "{err}");
}

#[test]
fn help_documents_exit_codes() {
    common::rover()
        .arg("--help")
        .assert()
        .success()
        .stdout(predicate::str::contains("Exit status:"))
        .stdout(predicate::str::contains("3  transport error"))
        .stdout(predicate::str::contains("--timeout <DURATION>"));
    common::rover()
        .args(["throttle", "--help"])
        .assert()
        .success()
        .stdout(predicate::str::contains("COMMAND vocabulary"));
}
