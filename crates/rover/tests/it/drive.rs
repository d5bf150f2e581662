//! End-to-end tests of `rover teleop` and `rover dashboard` as processes:
//! against `rover sim` over TCP (with its JSON Lines trace as the witness
//! of what the motors did) and over its pseudo-terminal, against the
//! in-process twin, and against the fake board.
//!
//! Every wait is bounded and every child is killed when a test fails.

use crate::common;

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command as Process, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use common::{rover, FakeServer};
use roverhat::{Command, CommandId, Timeout};
use serde_json::Value;

/// Board-side timeout of every teleop drive command (the default).
const MOTOR_TIMEOUT_MS: f64 = 250.0;
/// Interval between drive refreshes (the default).
const TICK_MS: f64 = 100.0;

/// A child process killed when dropped.
struct Kid(Child);

impl Drop for Kid {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Kid {
    /// Waits at most `limit` for the exit status.
    fn wait_for(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if let Some(s) = self.0.try_wait().unwrap() {
                return Some(s);
            }
            thread::sleep(Duration::from_millis(5));
        }
        None
    }
}

fn bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("rover")
}

fn trace_path(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "{name}-{}-{}.jsonl",
        std::process::id(),
        Instant::now().elapsed().as_nanos()
    ));
    let _ = std::fs::remove_file(&p);
    p
}

/// Starts `rover sim` with `args`; returns it and the first banner line's
/// value (`tcp: ADDR` or `pty: PATH`).
fn start_sim(args: &[&str], banner: &str) -> (Kid, String) {
    let mut child = Process::new(bin())
        .arg("sim")
        .args(["--nvm", ":memory:", "--seed", "1"])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let kid = Kid(child);
    let (tx, rx) = std::sync::mpsc::channel();
    thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    let prefix = format!("{banner}: ");
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(10) {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(100)) {
            if let Some(v) = line.strip_prefix(&prefix) {
                return (kid, v.to_owned());
            }
        }
    }
    panic!("rover sim printed no `{banner}:` line");
}

/// Starts `rover LINK... teleop --keys-from-stdin`, stdout collected on a
/// thread.
fn start_teleop(link: &[&str]) -> (Kid, ChildStdin, std::sync::mpsc::Receiver<String>) {
    let mut child = Process::new(bin())
        .args(link)
        .args(["teleop", "--keys-from-stdin"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdin = child.stdin.take().unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    thread::spawn(move || {
        let mut out = String::new();
        let _ = stdout.read_to_string(&mut out);
        let mut err = String::new();
        let _ = stderr.read_to_string(&mut err);
        let _ = tx.send(format!("{out}\n--- stderr ---\n{err}"));
    });
    (Kid(child), stdin, rx)
}

/// The trace's events so far.
fn events(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn is_motors(e: &Value) -> Option<Vec<i64>> {
    (e["event"] == "motors").then(|| {
        e["throttle"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect()
    })
}

fn t_ms(e: &Value) -> f64 {
    e["t_ms"].as_f64().unwrap()
}

/// Waits at most `limit` for an event after index `from` that `pred`
/// accepts; returns its index.
fn wait_event(
    path: &Path,
    from: usize,
    limit: Duration,
    pred: impl Fn(&Value) -> bool,
) -> Option<usize> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        let ev = events(path);
        if let Some(i) = ev.iter().skip(from).position(&pred) {
            return Some(from + i);
        }
        thread::sleep(Duration::from_millis(2));
    }
    None
}

fn send_keys(stdin: &mut ChildStdin, keys: &str) {
    stdin.write_all(keys.as_bytes()).unwrap();
    stdin.flush().unwrap();
}

#[test]
fn sigkill_mid_drive_the_twin_stops_within_the_dead_man_timeout() {
    let trace = trace_path("deadman");
    let trace_s = trace.to_str().unwrap();
    let (_sim, addr) = start_sim(&["--tcp", "127.0.0.1:0", "--trace", trace_s], "tcp");
    let (mut teleop, mut keys, _out) = start_teleop(&["--tcp", &addr]);

    // Drive forward on both sides; keep the keys held with repeats.
    send_keys(&mut keys, "w\nup\n");
    let running = wait_event(&trace, 0, Duration::from_secs(10), |e| {
        is_motors(e).is_some_and(|t| t == [50, 50, 50, 50])
    })
    .expect("the motors never ran");
    for _ in 0..4 {
        thread::sleep(Duration::from_millis(80));
        send_keys(&mut keys, "w\nup\n");
    }
    // The host dies without a word.
    teleop.0.kill().unwrap();
    let killed = Instant::now();
    let stopped = wait_event(&trace, running, Duration::from_secs(3), |e| {
        is_motors(e).is_some_and(|t| t == [0, 0, 0, 0])
    })
    .expect("the motors never stopped");
    let wall = killed.elapsed();
    assert!(teleop.wait_for(Duration::from_secs(5)).is_some());

    let ev = events(&trace);
    let stop_at = t_ms(&ev[stopped]);
    // The last drive refresh the twin answered before it stopped.
    let last_refresh = ev[..stopped]
        .iter()
        .rev()
        .find(|e| e["event"] == "response" && e["command_id"] == 0x0014)
        .map(t_ms)
        .expect("no 0x0014 answered");
    let kills = ev[running..stopped]
        .iter()
        .filter(|e| e["event"] == "response" && e["command_id"] == 0x0007)
        .count();
    assert_eq!(kills, 0, "nobody sent Kill All Motors: the timeout did it");
    let latency = stop_at - last_refresh;
    eprintln!(
        "dead-man stop: {latency:.1} ms after the last refresh (trace time), \
         {:.1} ms of wall time after SIGKILL",
        wall.as_secs_f64() * 1000.0
    );
    assert!(
        latency <= MOTOR_TIMEOUT_MS + TICK_MS,
        "stopped {latency:.1} ms after the last refresh"
    );
    assert!(
        latency >= MOTOR_TIMEOUT_MS - 5.0,
        "{latency:.1} ms: stopped before its timeout?"
    );
    assert!(wall <= Duration::from_millis(400), "{wall:?}");
    let _ = std::fs::remove_file(&trace);
}

#[test]
fn sigterm_and_end_of_script_send_kill_all_motors_at_once() {
    let trace = trace_path("sigterm");
    let trace_s = trace.to_str().unwrap();
    let (_sim, addr) = start_sim(&["--tcp", "127.0.0.1:0", "--trace", trace_s], "tcp");

    // SIGTERM while driving.
    let (mut teleop, mut keys, out) = start_teleop(&["--tcp", &addr]);
    send_keys(&mut keys, "s\n");
    let running = wait_event(&trace, 0, Duration::from_secs(10), |e| {
        is_motors(e).is_some_and(|t| t == [-50, 0, -50, 0])
    })
    .expect("the motors never ran");
    let pid = teleop.0.id().to_string();
    assert!(Process::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let status = teleop
        .wait_for(Duration::from_secs(5))
        .expect("teleop did not stop on SIGTERM");
    assert_eq!(status.code(), Some(0));
    let text = out.recv_timeout(Duration::from_secs(5)).unwrap();
    assert!(text.contains("stopped by a signal"), "{text}");
    assert!(text.contains("kill"), "{text}");
    let kill = wait_event(&trace, running, Duration::from_secs(2), |e| {
        e["event"] == "response" && e["command_id"] == 0x0007
    })
    .expect("no Kill All Motors after SIGTERM");
    let ev = events(&trace);
    let zero = ev[running..=kill]
        .iter()
        .rposition(|e| is_motors(e).is_some_and(|t| t == [0, 0, 0, 0]));
    assert!(zero.is_some(), "the kill stopped the motors");

    // The end of the script: Kill All Motors, exit 0.
    let mark = events(&trace).len();
    let (mut teleop, mut keys, out) = start_teleop(&["--tcp", &addr]);
    send_keys(&mut keys, "up\nwait 150ms\n");
    drop(keys);
    let status = teleop.wait_for(Duration::from_secs(5)).expect("no exit");
    assert_eq!(status.code(), Some(0));
    let text = out.recv_timeout(Duration::from_secs(5)).unwrap();
    assert!(text.contains("drive 0 50 0 50"), "{text}");
    assert!(text.contains("teleop: quit"), "{text}");
    let ev = events(&trace);
    let last_response = ev[mark..]
        .iter()
        .rev()
        .find(|e| e["event"] == "response")
        .unwrap();
    assert_eq!(last_response["command_id"], 0x0007, "{last_response}");
    let _ = std::fs::remove_file(&trace);
}

#[test]
fn teleop_over_the_simulators_pseudo_terminal() {
    let (_sim, pty) = start_sim(&[], "pty");
    let (mut teleop, mut keys, out) = start_teleop(&["--port", &pty]);
    send_keys(&mut keys, "m\nw\nd\nwait 200ms\nspace\nq\n");
    let status = teleop.wait_for(Duration::from_secs(10)).expect("no exit");
    let text = out.recv_timeout(Duration::from_secs(5)).unwrap();
    assert_eq!(status.code(), Some(0), "{text}");
    // Arcade: forward, then forward and right.
    assert!(text.contains("drive 50 50 50 50"), "{text}");
    assert!(text.contains("drive 50 0 50 0"), "{text}");
    assert!(text.contains("kill"), "{text}");
    assert!(text.contains("(0 failed)"), "{text}");
}

#[test]
fn teleop_script_against_the_fake_board_and_the_twin() {
    let server = FakeServer::start();
    let out = rover()
        .args([
            "--tcp",
            &server.addr,
            "--json",
            "teleop",
            "--keys-from-stdin",
        ])
        .args(["--speed", "3", "--motor-timeout", "400ms"])
        .write_stdin("w\nbogus\nwait 250ms\n")
        .output()
        .unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    let stderr = String::from_utf8(out.stderr).unwrap();
    // The script ran its good lines; its bad line fails it (exit 1).
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("line 2: 'bogus' is not a key name"),
        "{stderr}"
    );
    let lines: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        lines
            .iter()
            .any(|l| l["throttle"] == serde_json::json!([30, 0, 30, 0])),
        "{stdout}"
    );
    let failure = lines.last().unwrap();
    assert_eq!(failure["kind"], "invalid", "{failure}");
    assert!(
        failure["error"].as_str().unwrap().contains("line 2"),
        "{failure}"
    );
    let summary = &lines[lines.len() - 2];
    assert_eq!(summary["summary"], true, "{summary}");
    assert_eq!(summary["stopped"], true, "{summary}");
    // What the board saw: 0x0014 with the timeout asked for, then a kill.
    let frames = server.device.received();
    let drive = frames
        .iter()
        .filter(|f| f.command_id == CommandId::SetAllFinite)
        .map(|f| Command::decode(f.command_id, &f.mailbox).unwrap())
        .find(|c| matches!(c, Command::SetAllFinite(m) if m[0].throttle.get() == 30))
        .expect("no drive");
    let Command::SetAllFinite(m) = drive else {
        panic!("not a 0x0014: {drive:?}")
    };
    assert!(m
        .iter()
        .all(|x| matches!(x.timeout, Timeout::After(ms) if ms.get() == 400)));
    assert_eq!(frames.last().unwrap().command_id, CommandId::KillAll);
    assert_eq!(server.device.motors(), [0; 4]);

    let out = rover()
        .args(["--sim", "teleop", "--keys-from-stdin", "--mode", "arcade"])
        .write_stdin("up\nright\nwait 100ms\nq\n")
        .output()
        .unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(stdout.contains("drive 50 0 50 0"), "{stdout}");
    assert!(stdout.contains("on twin (UART"), "{stdout}");
}

#[test]
fn dashboard_text_frames_and_the_terminal_requirement() {
    let out = rover()
        .args(["--sim", "dashboard", "--once", "--interval", "400ms"])
        .args(["--size", "80x24"])
        .output()
        .unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let frame: Vec<&str> = stdout.lines().collect();
    assert_eq!(frame.len(), 25, "24 lines and a blank one: {stdout}");
    for needle in [
        "roverhat dashboard",
        "twin (UART, 1x)",
        "telemetry on",
        "accel (g)",
        "gyro (dps)",
        "TOF distance (mm)",
        "current (A) FS ±0.825",
        "cmd/s",
        "rtt p50",
        "role Central",
        "q/Esc quit  Space kill  t telemetry on/off",
    ] {
        assert!(stdout.contains(needle), "{needle}:\n{stdout}");
    }
    assert!(frame.iter().all(|l| l.chars().count() <= 80));
    assert!(stderr.contains("telemetry off again"), "{stderr}");

    // Driving inside, from a script, with JSON frames.
    let server = FakeServer::start();
    let out = rover()
        .args(["--tcp", &server.addr, "--json", "dashboard", "--drive"])
        .args(["--frames", "2", "--interval", "300ms", "--keys-from-stdin"])
        .write_stdin("w\nup\nwait 2s\n")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let stdout = String::from_utf8(out.stdout).unwrap();
    let frames: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(frames.len(), 2, "{stdout}");
    // The first frame, 300 ms in, while the keys still hold (600 ms).
    let text = frames[0]["lines"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(text.contains("tank: W/S left"), "{text}");
    assert!(text.contains("+50"), "{text}");
    assert_eq!(
        server.device.received_ids().last(),
        Some(&CommandId::ControlTelemetry)
    );
    assert!(!server.device.telemetry_enabled());
    assert_eq!(server.device.motors(), [0; 4]);

    // No terminal: a clear refusal, exit 2, nothing sent.
    for (args, needle) in [
        (&["--sim", "dashboard"][..], "--once or --frames N"),
        (&["--sim", "teleop"][..], "--keys-from-stdin"),
        (
            &["--sim", "dashboard", "--keys-from-stdin"][..],
            "text frames",
        ),
        (
            &[
                "--sim",
                "teleop",
                "--keys-from-stdin",
                "--motor-timeout",
                "50ms",
            ][..],
            "longer than the refresh",
        ),
    ] {
        let out = rover().args(args).output().unwrap();
        let stderr = String::from_utf8(out.stderr).unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty());
    }
    let server = FakeServer::start();
    let out = rover()
        .args(["--tcp", &server.addr, "dashboard"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(server.connections(), 0, "refused before connecting");
}
