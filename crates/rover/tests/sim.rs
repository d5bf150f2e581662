//! End-to-end tests of the twin from the command line: `--sim` as the
//! link, `rover sim` serving it on TCP, and `rover demo`.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command as Process, Stdio};
use std::time::{Duration, Instant};

use common::{run, snapshot_json};

#[test]
fn device_commands_over_the_in_process_twin() {
    let (out, err, code) = run(&["--sim", "throttle", "1=50", "2=-100"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.starts_with("0x0005 (Set Motor 1 and 2 Throttles): SUCCESS"),
        "{out}"
    );

    let (out, err, code) = run(&["--sim", "--json", "raw", "0x0003", "65"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("INV_PARAM"), "{err}");
    insta::assert_snapshot!("sim_inv_param", snapshot_json(&out));

    let (out, err, code) = run(&[
        "--sim", "watch", "--format", "csv", "--count", "3", "--rate", "50",
    ]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<&str> = out.lines().collect();
    assert_eq!(rows.len(), 4, "{out}");
    // Level and still: about 1 g on Z, with the twin's noise.
    let az: f64 = rows[1].split(',').nth(4).unwrap().parse().unwrap();
    assert!((900.0..1100.0).contains(&az), "{az}");

    let (out, err, code) = run(&["--sim", "--json", "ping", "--count", "20"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["answered"], 20);
    assert!(v["wire_limit_per_s"].is_null());

    let (_, err, code) = run(&["--sim", "--tcp", "127.0.0.1:1", "nop"]);
    assert_eq!(code, 2);
    assert!(err.contains("--tcp and --sim"), "{err}");
}

#[test]
fn demo_drives_to_the_wall_and_back() {
    let t0 = Instant::now();
    let (out, err, code) = run(&["demo"]);
    assert_eq!(code, 0, "{err}");
    assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());
    for needle in [
        "MODI on",
        "back after the reset",
        "driving out to the wall",
        "turning about 180 deg",
        "mission complete",
        "summary:",
        "distance driven",
        "final pose",
        "minimum TOF",
        "peak currents",
        "commands sent",
    ] {
        assert!(out.contains(needle), "{needle}: {out}");
    }

    let (out, err, code) = run(&["demo", "--json", "--seed", "3"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("mission complete"),
        "progress goes to stderr: {err}"
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["completed"], true, "{v}");
    let min_tof = v["min_tof_mm"].as_u64().unwrap();
    assert!((150..=320).contains(&min_tof), "stopped near 300 mm: {v}");
    let distance = v["distance_m"].as_f64().unwrap();
    assert!((1.5..3.5).contains(&distance), "{v}");
    let turned = v["turned_deg"].as_f64().unwrap();
    assert!((150.0..210.0).contains(&turned), "{v}");
    let heading = v["final_pose"]["heading_deg"].as_f64().unwrap();
    assert!(heading.abs() > 150.0, "facing back: {v}");
    assert!(v["peak_currents_a"][0].as_f64().unwrap() > 0.1, "{v}");
    assert!(v["commands_sent"].as_u64().unwrap() > 50, "{v}");
    assert_eq!(v["errors"], 0, "{v}");

    let (_, err, code) = run(&["--tcp", "127.0.0.1:1", "demo"]);
    assert_eq!(code, 2);
    assert!(err.contains("own in-process twin"), "{err}");
}

#[test]
fn rover_sim_serves_tcp_until_terminated() {
    let mut child = Process::new(env!("CARGO_BIN_EXE_rover"))
        .args([
            "sim",
            "--tcp",
            "127.0.0.1:0",
            "--nvm",
            ":memory:",
            "--seed",
            "5",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let banner = lines.next().unwrap().unwrap();
    let addr = banner
        .strip_prefix("tcp: ")
        .unwrap_or_else(|| panic!("{banner}"))
        .to_owned();

    let (out, err, code) = run(&["--tcp", &addr, "telemetry", "on"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("accel Z"), "{out}");
    let (out, err, code) = run(&["--tcp", &addr, "--json", "nop"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["telemetry"], true, "state carries over: {v}");

    let pid = child.id().to_string();
    assert!(Process::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            panic!("rover sim did not stop");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(status.code(), Some(0));

    // Its own options: help, and refusals with exit 2.
    let (out, _, code) = run(&["sim", "--help"]);
    assert_eq!(code, 0);
    assert!(out.contains("--arena") && out.contains("--speed"), "{out}");
    let (_, err, code) = run(&["sim", "--arena", "4"]);
    assert_eq!(code, 2, "{err}");
    let (_, err, code) = run(&["sim", "--port", "/dev/ttyUSB0"]);
    assert_eq!(code, 2, "{err}");
}
