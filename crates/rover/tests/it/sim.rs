//! End-to-end tests of the twin from the command line: `--sim` as the
//! link, `rover sim` serving it on TCP, and `rover demo`.

use crate::common;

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

/// A `rover sim` child process, killed when dropped.
struct Served {
    child: std::process::Child,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `rover sim ARGS` and returns it with the value of its first
/// stdout line that starts with `prefix`.
fn serve(args: &[&str], prefix: &str) -> (Served, String) {
    let mut child = Process::new(env!("CARGO_BIN_EXE_rover"))
        .arg("sim")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let served = Served { child };
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx.recv_timeout(left).expect("rover sim printed no banner");
        if let Some(value) = line.strip_prefix(prefix) {
            return (served, value.trim().to_owned());
        }
    }
}

#[test]
fn watch_ping_and_errors_over_the_simulators_pseudo_terminal() {
    let link = std::env::temp_dir().join(format!("rover-e2e-{}", std::process::id()));
    let link_s = link.to_str().unwrap().to_owned();
    let (_sim, _) = serve(
        &[
            "--pty-link",
            &link_s,
            "--nvm",
            ":memory:",
            "--baud",
            "115200",
        ],
        "pty-link:",
    );

    // watch --format json: JSON Lines with real sensor values (about +1 g on Z).
    let (out, err, code) = run(&[
        "--port", &link_s, "watch", "--format", "json", "--count", "3", "--rate", "20",
    ]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 3, "{out}");
    for row in &rows {
        let sensors = &row["sensors"];
        let z = sensors["accel_z_mg"].as_f64().unwrap();
        assert!((900.0..1100.0).contains(&z), "{row}");
        assert_eq!(sensors["tof_mm"], 0, "MODI is off (D14): {row}");
    }

    // ping against the paced link: every NOP answered, at most the wire rate.
    let (out, err, code) = run(&["--port", &link_s, "--json", "ping", "--count", "20"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["answered"], 20, "{v}");
    let rate = v["commands_per_s"].as_f64().unwrap();
    // The upper bound is the check: pacing holds the link to the wire rate
    // (D23). The lower bound only catches a link that barely moves; a
    // loaded 2-core machine can stall the twin or this client for many
    // milliseconds, so it stays far below the rate of a quiet machine.
    assert!(
        rate > 20.0 && rate <= 175.0,
        "D23 limits the paced link to 174.5/s: {v}"
    );

    // A device error is exit 1, bad input exit 2 with nothing sent.
    let (_, err, code) = run(&["--port", &link_s, "raw", "0x0042"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("INV_CMD"), "{err}");
    let (out, err, code) = run(&["--port", &link_s, "throttle", "1=101"]);
    assert_eq!((code, out.as_str()), (2, ""), "{err}");
    assert!(err.contains("-100 to 100"), "{err}");
    let (_, err, code) = run(&["--port", &link_s, "throttle", "1=40@2s"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn a_vanished_simulator_is_a_transport_error() {
    let (sim, addr) = serve(&["--tcp", "127.0.0.1:0", "--nvm", ":memory:"], "tcp:");
    let (_, err, code) = run(&["--tcp", &addr, "nop"]);
    assert_eq!(code, 0, "{err}");
    drop(sim);
    let (out, err, code) = run(&["--tcp", &addr, "nop"]);
    assert_eq!(code, 3, "{out}{err}");
    assert!(
        err.contains("rover sim"),
        "the message says what to try: {err}"
    );
}
