//! The floor client (`examples/floor_ping.rs`) against a served twin: every
//! NOP answered in both waiting modes, and a bad command line or a missing
//! port refused with its exit code.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use roverhat_sim::serve::Server;
use roverhat_sim::signal::Shutdown;

use crate::common::args;

/// `target/<profile>/examples/floor_ping`, built by `cargo test` beside
/// this test binary (`target/<profile>/deps/`).
fn floor_ping() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile = exe.parent().and_then(|deps| deps.parent()).unwrap();
    profile.join("examples").join("floor_ping")
}

/// Runs the client; killed after 30 s (`--wait vmin` has no timeout of
/// its own, so a lost answer would block it for good).
fn run(list: &[&str]) -> (i32, String, String) {
    let path = floor_ping();
    let mut child = Command::new(&path)
        .args(list)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {} (built by cargo test): {e}", path.display()));
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("floor_ping {list:?} still running after 30 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A JSON number field of the client's one line.
fn field(json: &str, name: &str) -> Option<f64> {
    let v: serde_json::Value = serde_json::from_str(json.trim()).ok()?;
    v.get(name)?.as_f64()
}

#[test]
fn every_nop_is_answered_waiting_in_poll_or_blocked_in_read() {
    let mut server = Server::new(&args(&["--nvm", ":memory:"])).unwrap();
    let pty = server.pty_path().unwrap();
    let stop = Shutdown::new();
    let stop_server = stop.clone();
    let t = std::thread::spawn(move || server.run_until(&stop_server));
    for wait in ["poll", "vmin"] {
        let pty = pty.to_string_lossy();
        let (code, out, err) = run(&[&pty, "--count", "200", "--wait", wait]);
        assert_eq!(code, 0, "{wait}: {out}{err}");
        assert_eq!(field(&out, "sent"), Some(200.0), "{wait}: {out}");
        assert_eq!(field(&out, "answered"), Some(200.0), "{wait}: {out}");
        let (min, p50, max) = (
            field(&out, "min_ms").unwrap(),
            field(&out, "p50_ms").unwrap(),
            field(&out, "max_ms").unwrap(),
        );
        assert!(0.0 < min && min <= p50 && p50 <= max, "{wait}: {out}");
    }
    stop.request();
    t.join().unwrap().unwrap();
}

#[test]
fn a_bad_command_line_exits_2_and_a_missing_port_3() {
    for bad in [
        &[][..],
        &["/dev/null", "--count", "x"],
        &["/dev/null", "--wait", "spin"],
        &["/dev/null", "--fast"],
    ] {
        let (code, out, err) = run(bad);
        assert_eq!(code, 2, "{bad:?}: {out}{err}");
        assert!(err.contains("usage: floor_ping"), "{bad:?}: {err}");
    }
    let (code, _, err) = run(&["/nonexistent/port", "--count", "1"]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("/nonexistent/port"), "{err}");
}
