//! `rover sim --peripheral --hci HOST:PORT` against a Bumble central on a
//! Bumble virtual controller (`crates/ble/tests/bumble/harness.py`): the
//! twin as a real BLE device.
//!
//! Gated: runs when `ROVERHAT_BUMBLE_PYTHON` names a Python with `bumble`
//! 0.0.236 (`.ci/run` sets it); with the variable set and the interpreter
//! or package missing, the test fails.

use std::process::{Command as Process, Stdio};

#[path = "../../../ble/tests/bumble/launch.rs"]
mod launch;
use launch::{start_harness, Started};

#[test]
fn the_twin_is_a_ble_peripheral_through_hci() {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let Started {
        child: mut bumble,
        port,
        lines,
        reader,
    } = start_harness(&python, &["peripheral", "--no-window"]);
    let trace = std::env::temp_dir().join(format!("roverhat-hci-{}.jsonl", std::process::id()));
    let mut sim = Process::new(env!("CARGO_BIN_EXE_rover"))
        .args([
            "sim",
            "--peripheral",
            "--nvm",
            ":memory:",
            "--tcp",
            "127.0.0.1:0",
        ])
        .arg("--hci")
        .arg(format!("127.0.0.1:{port}"))
        .arg("--trace")
        .arg(&trace)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    // The reader ends with the harness's output, so this sees every line.
    let checks: Vec<String> = lines.iter().collect();
    reader.join().unwrap();
    let status = bumble.wait().unwrap();
    let pid = sim.id().to_string();
    let _ = Process::new("kill").args(["-TERM", &pid]).status();
    let _ = sim.wait();
    for c in &checks {
        println!("{c}");
    }
    assert!(status.success(), "harness: {checks:#?}");
    for name in [
        "found_by_service_uuid",
        "name",
        "unencrypted_mailbox_refused",
        "paired_encrypted",
        "set_motor1_success",
        "throttle_101_inv_param",
        "unknown_id_inv_cmd",
        "telemetry_pairs",
        "accel_z_near_1g",
        "reencrypted_from_bond",
        "bonded_command_after_reconnect",
    ] {
        let line = checks
            .iter()
            .find(|l| l.contains(&format!("\"check\": \"{name}\"")))
            .unwrap_or_else(|| panic!("check {name} missing: {checks:#?}"));
        assert!(line.contains("\"ok\": true"), "{line}");
    }

    // D21 in the twin's trace: motor 1 ran at 50 until the link dropped,
    // and stopped at that very instant.
    let text = std::fs::read_to_string(&trace).unwrap();
    let _ = std::fs::remove_file(&trace);
    let events: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let t_of = |pred: &dyn Fn(&serde_json::Value) -> bool| {
        events
            .iter()
            .find(|e| pred(e))
            .map(|e| e["t_ms"].as_f64().unwrap())
    };
    let ran =
        t_of(&|e| e["event"] == "motors" && e["throttle"] == serde_json::json!([50, 0, 0, 0]))
            .expect("motor 1 at 50 in the trace");
    let dropped = t_of(&|e| {
        e["event"] == "ble" && e["state"] == "disconnected" && e["t_ms"].as_f64().unwrap() > ran
    })
    .expect("the link loss in the trace");
    let stopped = t_of(&|e| {
        e["event"] == "motors"
            && e["throttle"] == serde_json::json!([0, 0, 0, 0])
            && e["t_ms"].as_f64().unwrap() > ran
    })
    .expect("the motors stop");
    assert!(
        (stopped - dropped).abs() < 1e-6,
        "stop at {stopped} ms, link loss at {dropped} ms"
    );
}

#[test]
fn the_twin_drives_from_a_ble_gamepad_through_hci() {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let Started {
        child: mut bumble,
        port,
        lines,
        reader,
    } = start_harness(&python, &["central"]);
    let trace = std::env::temp_dir().join(format!("roverhat-hci-c-{}.jsonl", std::process::id()));
    let mut sim = Process::new(env!("CARGO_BIN_EXE_rover"))
        .args(["sim", "--nvm", ":memory:", "--tcp", "127.0.0.1:0"])
        .arg("--hci")
        .arg(format!("127.0.0.1:{port}"))
        .arg("--trace")
        .arg(&trace)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    // The reader ends with the harness's output, so this sees every line.
    let checks: Vec<String> = lines.iter().collect();
    reader.join().unwrap();
    let status = bumble.wait().unwrap();
    let pid = sim.id().to_string();
    let _ = Process::new("kill").args(["-TERM", &pid]).status();
    let _ = sim.wait();
    for c in &checks {
        println!("{c}");
    }
    assert!(status.success(), "harness: {checks:#?}");

    let text = std::fs::read_to_string(&trace).unwrap();
    let _ = std::fs::remove_file(&trace);
    let events: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // D20 then D21: tank drive, the dead zone, forward, stopped when the
    // gamepad goes away.
    let motors: Vec<serde_json::Value> = events
        .iter()
        .filter(|e| e["event"] == "motors")
        .map(|e| e["throttle"].clone())
        .collect();
    assert_eq!(
        motors,
        [
            serde_json::json!([100, -100, 100, -100]),
            serde_json::json!([0, 0, 0, 0]),
            serde_json::json!([100, 100, 100, 100]),
            serde_json::json!([0, 0, 0, 0]),
        ],
        "{text}"
    );
    // D19: the Central LED states in the trace.
    let states: Vec<String> = events
        .iter()
        .filter(|e| e["event"] == "ble")
        .map(|e| e["state"].as_str().unwrap().to_owned())
        .collect();
    for want in [
        "scanning",
        "connected",
        "bonded",
        "encrypted",
        "disconnected",
    ] {
        assert!(
            states.iter().any(|s| s == want),
            "{want} missing: {states:?}"
        );
    }
    // RGB4: Bond Saved (cyan), then Encrypted Pair (blue), then dark.
    let rgb4: Vec<&str> = events
        .iter()
        .filter(|e| e["event"] == "led" && e["led"] == 4)
        .map(|e| e["color"].as_str().unwrap())
        .collect();
    assert_eq!(rgb4, ["cyan", "blue", "off"], "{text}");
}
