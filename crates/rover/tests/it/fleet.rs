//! `rover bridge`, `rover fleet` and `rover sim --fleet` through a real
//! mosquitto, started here on a free loopback port with a config written
//! here (never the system service).
//!
//! These tests run when `ROVERHAT_MQTT=1` (`.ci/run` sets it after
//! installing `mosquitto` and `mosquitto-clients`); with it set, a missing
//! mosquitto fails them. The TLS test needs the cargo feature `tls` and the
//! `openssl` command.

use std::io::{BufRead, BufReader};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::thread;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::{json, Value};

fn enabled() -> bool {
    if std::env::var("ROVERHAT_MQTT").as_deref() != Ok("1") {
        return false;
    }
    for tool in [
        "mosquitto",
        "mosquitto_sub",
        "mosquitto_pub",
        "mosquitto_passwd",
    ] {
        let found = Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .is_ok_and(|o| o.status.success());
        assert!(
            found,
            "ROVERHAT_MQTT=1 but `{tool}` is missing: apt-get install -y mosquitto mosquitto-clients"
        );
    }
    true
}

fn rover_bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("rover")
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn now_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        * 1000.0
}

/// A mosquitto of our own.
struct Broker {
    conf: PathBuf,
    port: u16,
    child: Option<Child>,
    _dir: tempfile::TempDir,
}

impl Broker {
    /// Starts mosquitto with `extra` config lines (a listener on a free
    /// port is written first; `{dir}` in `extra` is the broker's dir).
    fn start(extra: &str) -> Broker {
        let dir = tempfile::tempdir().unwrap();
        Broker::start_in(dir, extra)
    }

    fn start_in(dir: tempfile::TempDir, extra: &str) -> Broker {
        let port = free_port();
        let conf = dir.path().join("mosquitto.conf");
        // Run as root (CI), mosquitto would switch to its own user, which
        // cannot read this directory.
        let root = Command::new("id")
            .arg("-u")
            .output()
            .is_ok_and(|o| o.stdout.starts_with(b"0"));
        let text = format!(
            "{}listener {port} 127.0.0.1\npersistence false\nlog_type error\nlog_type warning\n{}\n",
            if root { "user root\n" } else { "" },
            extra.replace("{dir}", &dir.path().display().to_string())
        );
        std::fs::write(&conf, text).unwrap();
        let mut b = Broker {
            conf,
            port,
            child: None,
            _dir: dir,
        };
        b.launch();
        b
    }

    fn launch(&mut self) {
        let child = Command::new("mosquitto")
            .arg("-c")
            .arg(&self.conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("mosquitto runs");
        self.child = Some(child);
        let t0 = Instant::now();
        while TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "mosquitto did not start"
            );
            thread::sleep(Duration::from_millis(20));
        }
    }

    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    fn url(&self) -> String {
        format!("mqtt://127.0.0.1:{}", self.port)
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A child process killed when dropped.
struct Proc(Child);

impl Proc {
    fn spawn(cmd: &mut Command) -> Proc {
        Proc(
            cmd.stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap(),
        )
    }

    fn terminate(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.0.id().to_string()])
            .status();
    }

    /// Waits for the end, at most `limit`; the exit code and stderr.
    fn wait_output(mut self, limit: Duration) -> (Option<i32>, String) {
        let t0 = Instant::now();
        loop {
            if let Some(status) = self.0.try_wait().unwrap() {
                let mut err = String::new();
                if let Some(mut e) = self.0.stderr.take() {
                    let _ = std::io::Read::read_to_string(&mut e, &mut err);
                }
                return (status.code(), err);
            }
            assert!(
                t0.elapsed() < limit,
                "process still running after {limit:?}"
            );
            thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `mosquitto_sub -v` on some topics, each message parsed as JSON.
struct Sub {
    _proc: Proc,
    rx: Receiver<(String, Value)>,
}

impl Sub {
    fn new(broker: &Broker, topics: &[&str], extra: &[&str]) -> Sub {
        let mut cmd = Command::new("mosquitto_sub");
        cmd.args(["-h", "127.0.0.1", "-p", &broker.port.to_string(), "-v"]);
        for t in topics {
            cmd.args(["-t", t]);
        }
        cmd.args(extra);
        let mut proc = Proc::spawn(&mut cmd);
        let out = proc.0.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if let Some((topic, payload)) = line.split_once(' ') {
                    let v = serde_json::from_str(payload).unwrap_or(Value::Null);
                    if tx.send((topic.to_owned(), v)).is_err() {
                        break;
                    }
                }
            }
        });
        // mosquitto_sub has no "subscribed" signal; give it a moment.
        thread::sleep(Duration::from_millis(300));
        Sub { _proc: proc, rx }
    }

    /// The first message on `topic` that `pred` accepts, within `limit`.
    fn wait(&self, topic: &str, limit: Duration, pred: impl Fn(&Value) -> bool) -> Value {
        let t0 = Instant::now();
        loop {
            let left = limit.saturating_sub(t0.elapsed());
            match self.rx.recv_timeout(left) {
                Ok((t, v)) if t == topic && pred(&v) => return v,
                Ok(_) => {}
                Err(_) => panic!("nothing on {topic} matched within {limit:?}"),
            }
        }
    }
}

fn publish(broker: &Broker, topic: &str, payload: &str, extra: &[&str]) {
    let ok = Command::new("mosquitto_pub")
        .args([
            "-h",
            "127.0.0.1",
            "-p",
            &broker.port.to_string(),
            "-t",
            topic,
            "-m",
            payload,
        ])
        .args(extra)
        .status()
        .unwrap()
        .success();
    assert!(ok, "mosquitto_pub {topic}");
}

fn rover(args: &[&str]) -> (String, String, i32) {
    let out = Command::new(rover_bin()).args(args).output().unwrap();
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        out.status.code().unwrap_or(-1),
    )
}

fn bridge(link: &[&str], broker_args: &[&str], id: &str) -> Proc {
    let mut cmd = Command::new(rover_bin());
    cmd.args(link)
        .arg("bridge")
        .args(broker_args)
        .args(["--id", id, "--rate", "20"]);
    Proc::spawn(&mut cmd)
}

const SEC: Duration = Duration::from_secs(1);

#[test]
fn telemetry_commands_and_the_last_will() {
    if !enabled() {
        return;
    }
    let broker = Broker::start("allow_anonymous true");
    let url = broker.url();
    let sub = Sub::new(
        &broker,
        &[
            "roverhat/r1/status",
            "roverhat/r1/telemetry",
            "roverhat/r1/reply",
        ],
        &[],
    );
    let mut b = bridge(&["--sim"], &["--mqtt", &url], "r1");

    let status = sub.wait("roverhat/r1/status", 10 * SEC, |v| v["status"] == "online");
    assert!(
        status["link"].as_str().unwrap().contains("twin"),
        "{status}"
    );
    let t = sub.wait("roverhat/r1/telemetry", 5 * SEC, |_| true);
    let az = t["accel_mps2"][2].as_f64().unwrap();
    assert!((az - 9.8).abs() < 0.5, "{t}");
    assert_eq!(t["gyro_rad_s"].as_array().unwrap().len(), 3);
    assert_eq!(t["currents_a"].as_array().unwrap().len(), 4);
    assert!(t["tof_m"].is_null(), "MODI off: no TOF reading");
    let age = now_ms() - t["t"].as_f64().unwrap();
    assert!((0.0..1000.0).contains(&age), "{age}");

    // Commands in the vocabulary, answered with their id.
    publish(
        &broker,
        "roverhat/r1/command",
        r#"{"command": "throttle 1=50", "id": "c1"}"#,
        &[],
    );
    let r = sub.wait("roverhat/r1/reply", 5 * SEC, |v| v["id"] == "c1");
    assert_eq!(
        (r["ok"].as_bool(), r["response"].as_str()),
        (Some(true), Some("SUCCESS")),
        "{r}"
    );
    publish(
        &broker,
        "roverhat/r1/command",
        r#"{"command": "throttle 1=150", "id": "c2"}"#,
        &[],
    );
    let r = sub.wait("roverhat/r1/reply", 5 * SEC, |v| v["id"] == "c2");
    assert_eq!(r["kind"], "usage", "{r}");
    assert!(r["error"].as_str().unwrap().contains("-100 to 100"), "{r}");
    publish(
        &broker,
        "roverhat/r1/command",
        r#"{"command": "raw 0x0003 65", "id": "c3"}"#,
        &[],
    );
    let r = sub.wait("roverhat/r1/reply", 5 * SEC, |v| v["id"] == "c3");
    assert_eq!(
        (r["kind"].as_str(), r["response"].as_str()),
        (Some("device"), Some("INV_PARAM")),
        "{r}"
    );

    // The fleet view and its commands.
    let (out, err, code) = rover(&["fleet", "--mqtt", &url, "--once", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    let row = &v["rovers"][0];
    assert_eq!(
        (row["id"].as_str(), row["status"].as_str()),
        (Some("r1"), Some("online")),
        "{v}"
    );
    assert!(row["telemetry_age_s"].as_f64().unwrap() < 1.0, "{v}");
    assert!(row["link_stats"]["responses"].as_u64().unwrap() > 0, "{v}");
    let (out, err, code) = rover(&["fleet", "--mqtt", &url, "send", "r1", "throttle 2=-40"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.starts_with("r1: 0x0004") && out.contains("SUCCESS"),
        "{out}"
    );
    let (_, err, code) = rover(&["fleet", "--mqtt", &url, "send", "r1", "raw", "0x0003", "65"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("INV_PARAM") || err.is_empty(), "{err}");
    let (_, err, code) = rover(&["fleet", "--mqtt", &url, "send", "all", "throttle", "1=101"]);
    assert_eq!(code, 2, "refused before sending: {err}");
    let (out, err, code) = rover(&["fleet", "--mqtt", &url, "send", "all", "kill"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("r1: 0x0007"), "{out}");
    let (_, err, code) = rover(&[
        "fleet",
        "--mqtt",
        &url,
        "send",
        "--timeout",
        "0.5s",
        "nobody",
        "kill",
    ]);
    assert_eq!(code, 3);
    assert!(err.contains("no reply from nobody"), "{err}");

    // SIGKILL: the broker publishes the last will within the keepalive.
    b.0.kill().unwrap();
    let t0 = Instant::now();
    let off = sub.wait("roverhat/r1/status", 15 * SEC, |v| v["status"] == "offline");
    assert_eq!(off["reason"], "lost", "{off}");
    assert!(t0.elapsed() < Duration::from_secs(10), "{:?}", t0.elapsed());
    // Retained: a late subscriber sees it too.
    let late = Sub::new(&broker, &["roverhat/r1/status"], &[]);
    late.wait("roverhat/r1/status", 5 * SEC, |v| v["status"] == "offline");
}

/// The events of a trace of the twin: (t_ms, event).
fn trace_events(path: &Path) -> Vec<(f64, Value)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .map(|v| (v["t_ms"].as_f64().unwrap(), v))
        .collect()
}

#[test]
fn drives_stop_within_the_timeout_and_stale_ones_are_dropped() {
    if !enabled() {
        return;
    }
    let broker = Broker::start("allow_anonymous true");
    let url = broker.url();
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("trace.jsonl");
    let sim_port = free_port();
    let mut sim = Proc::spawn(Command::new(rover_bin()).args([
        "sim",
        "--tcp",
        &sim_port.to_string(),
        "--nvm",
        ":memory:",
        "--trace",
        trace.to_str().unwrap(),
    ]));
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", sim_port)).is_err() {
        assert!(t0.elapsed() < 10 * SEC, "rover sim did not start");
        thread::sleep(Duration::from_millis(20));
    }
    let sub = Sub::new(
        &broker,
        &["roverhat/d1/status", "roverhat/d1/telemetry"],
        &[],
    );
    let tcp = format!("127.0.0.1:{sim_port}");
    let mut b = bridge(&["--tcp", &tcp], &["--mqtt", &url], "d1");
    sub.wait("roverhat/d1/status", 10 * SEC, |v| v["status"] == "online");

    let (out, err, code) = rover(&[
        "fleet", "--mqtt", &url, "drive", "d1", "40", "-30", "--for", "1s",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("drive messages"), "{out}");
    thread::sleep(Duration::from_millis(500));
    // Too old, and dated ahead: both dropped.
    let stale = json!({"left": 90, "right": 90, "t": now_ms() - 1000.0}).to_string();
    publish(&broker, "roverhat/d1/drive", &stale, &[]);
    let ahead = json!({"left": 90, "right": 90, "t": now_ms() + 5000.0}).to_string();
    publish(&broker, "roverhat/d1/drive", &ahead, &[]);
    publish(
        &broker,
        "roverhat/d1/drive",
        r#"{"left": 90, "right": 90}"#,
        &[],
    );
    let t = sub.wait("roverhat/d1/telemetry", 5 * SEC, |v| {
        v["bridge"]["drives_dropped"].as_u64() >= Some(3)
    });
    let applied = t["bridge"]["drives_applied"].as_u64().unwrap();
    assert!((5..=12).contains(&applied), "{t}");

    b.terminate();
    let (code, err) = b.wait_output(10 * SEC);
    assert_eq!(code, Some(0), "{err}");
    sim.terminate();
    let _ = sim.wait_output(10 * SEC);

    let events = trace_events(&trace);
    let drives: Vec<f64> = events
        .iter()
        .filter(|(_, e)| e["event"] == "response" && e["command_id"] == 0x14)
        .map(|(t, _)| *t)
        .collect();
    assert_eq!(
        drives.len() as u64,
        applied,
        "every drive applied reached the board, and no other"
    );
    let last = *drives.last().unwrap();
    let running = events
        .iter()
        .any(|(_, e)| e["event"] == "motors" && e["throttle"] == json!([40, -30, 40, -30]));
    assert!(running, "the drive set the motors");
    assert!(
        !events
            .iter()
            .any(|(_, e)| e["event"] == "motors" && e["throttle"][0] == 90),
        "a stale drive was applied"
    );
    let stop = events
        .iter()
        .find(|(t, e)| *t >= last && e["event"] == "motors" && e["throttle"] == json!([0, 0, 0, 0]))
        .map(|(t, _)| *t)
        .expect("the motors stopped");
    let after = stop - last;
    assert!(
        (0.0..=251.0).contains(&after),
        "motors stopped {after} ms after the last drive"
    );
}

#[test]
fn a_broker_restart_is_survived_without_stale_drives() {
    if !enabled() {
        return;
    }
    let mut broker = Broker::start("allow_anonymous true");
    let url = broker.url();
    let b = bridge(&["--sim"], &["--mqtt", &url], "s1");
    {
        let sub = Sub::new(&broker, &["roverhat/s1/status"], &[]);
        sub.wait("roverhat/s1/status", 10 * SEC, |v| v["status"] == "online");
    }
    let before_restart = now_ms();
    broker.kill();
    thread::sleep(Duration::from_millis(1500));
    broker.launch();
    let sub = Sub::new(
        &broker,
        &["roverhat/s1/status", "roverhat/s1/telemetry"],
        &[],
    );
    let status = sub.wait("roverhat/s1/status", 15 * SEC, |v| v["status"] == "online");
    let connected_at = status["connected_at"].as_f64().unwrap();
    assert!(connected_at > before_restart, "{status}");
    let t = sub.wait("roverhat/s1/telemetry", 5 * SEC, |_| true);
    let applied0 = t["bridge"]["drives_applied"].as_u64().unwrap();
    let dropped0 = t["bridge"]["drives_dropped"].as_u64().unwrap();
    // Dated before the reconnect: dropped, however young.
    let old = json!({"left": 50, "right": 50, "t": connected_at - 1.0}).to_string();
    publish(&broker, "roverhat/s1/drive", &old, &[]);
    let t = sub.wait("roverhat/s1/telemetry", 5 * SEC, |v| {
        v["bridge"]["drives_dropped"].as_u64() > Some(dropped0)
    });
    assert_eq!(
        t["bridge"]["drives_applied"].as_u64(),
        Some(applied0),
        "{t}"
    );
    // Subscribed again: a fresh drive and a command get through.
    let fresh = json!({"left": 50, "right": 50, "t": now_ms()}).to_string();
    publish(&broker, "roverhat/s1/drive", &fresh, &[]);
    sub.wait("roverhat/s1/telemetry", 5 * SEC, |v| {
        v["bridge"]["drives_applied"].as_u64() > Some(applied0)
    });
    let (out, err, code) = rover(&["fleet", "--mqtt", &url, "send", "s1", "nop"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("SUCCESS"), "{out}");
    drop(b);
}

#[test]
fn wrong_passwords_and_acls_are_refused_clearly() {
    if !enabled() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let passwd = dir.path().join("passwd");
    for (i, (user, pw)) in [("r1", "pw-r1"), ("fleet", "pw-fleet")].iter().enumerate() {
        let mut cmd = Command::new("mosquitto_passwd");
        if i == 0 {
            cmd.arg("-c");
        }
        let ok = cmd
            .arg("-b")
            .arg(&passwd)
            .args([user, pw])
            .status()
            .unwrap()
            .success();
        assert!(ok, "mosquitto_passwd");
    }
    std::fs::write(dir.path().join("acl"), ACL).unwrap();
    for (name, text) in [
        ("good", "pw-r1\n"),
        ("bad", "nope\n"),
        ("fleet", "pw-fleet\n"),
    ] {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let p = |n: &str| dir.path().join(n).display().to_string();
    let (good, bad, fleet_pw) = (p("good"), p("bad"), p("fleet"));
    let broker = Broker::start_in(
        dir,
        "allow_anonymous false\npassword_file {dir}/passwd\nacl_file {dir}/acl",
    );
    let url = broker.url();

    let b = bridge(
        &["--sim"],
        &["--mqtt", &url, "--username", "r1", "--password-file", &bad],
        "r1",
    );
    let (code, err) = b.wait_output(15 * SEC);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("the broker refused the login"), "{err}");

    // r1 may not read another rover's commands.
    let b = bridge(
        &["--sim"],
        &["--mqtt", &url, "--username", "r1", "--password-file", &good],
        "r2",
    );
    let (code, err) = b.wait_output(15 * SEC);
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("the broker's ACL refused a message to roverhat/r2/status"),
        "{err}"
    );

    // Its own topics work, and the operator reaches it.
    let _b = bridge(
        &["--sim"],
        &["--mqtt", &url, "--username", "r1", "--password-file", &good],
        "r1",
    );
    let auth = ["-u", "fleet", "-P", "pw-fleet"];
    let sub = Sub::new(&broker, &["roverhat/r1/status"], &auth);
    sub.wait("roverhat/r1/status", 10 * SEC, |v| v["status"] == "online");
    let fleet = [
        "fleet",
        "--mqtt",
        &url,
        "--username",
        "fleet",
        "--password-file",
        &fleet_pw,
    ];
    let mut args = fleet.to_vec();
    args.extend(["send", "r1", "kill"]);
    let (out, err, code) = rover(&args);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("SUCCESS"), "{out}");
    // A rover's own user may not send it commands; the operator does.
    let r1 = [
        "fleet",
        "--mqtt",
        &url,
        "--username",
        "r1",
        "--password-file",
        &good,
    ];
    let mut args = r1.to_vec();
    args.extend(["send", "r1", "kill"]);
    let (_, err, code) = rover(&args);
    assert_eq!(code, 3);
    assert!(
        err.contains("ACL refused the command to roverhat/r1/command"),
        "{err}"
    );
    // Anonymous: refused, with a message.
    let (_, err, code) = rover(&["fleet", "--mqtt", &url, "--once"]);
    assert_ne!(code, 0);
    assert!(err.contains("refused the login"), "{err}");
}

/// Each rover user to its own topics; `fleet` to all (as docs/fleet.md).
const ACL: &str = "\
pattern write roverhat/%u/status
pattern write roverhat/%u/telemetry
pattern write roverhat/%u/reply
pattern read roverhat/%u/command
pattern read roverhat/%u/drive

user fleet
topic readwrite roverhat/#
";

#[test]
fn a_fleet_of_twins_in_one_process() {
    if !enabled() {
        return;
    }
    let broker = Broker::start("allow_anonymous true");
    let url = broker.url();
    let _fleet = Proc::spawn(Command::new(rover_bin()).args([
        "sim", "--fleet", "3", "--mqtt", &url, "--rate", "5", "--prefix", "lab-",
    ]));
    let t0 = Instant::now();
    loop {
        let (out, err, code) = rover(&[
            "fleet", "--mqtt", &url, "--once", "--json", "--wait", "1.5s",
        ]);
        assert_eq!(code, 0, "{err}");
        let v: Value = serde_json::from_str(out.trim()).unwrap();
        let rows = v["rovers"].as_array().unwrap();
        let live = rows
            .iter()
            .filter(|r| r["status"] == "online" && r["seq"].as_u64().is_some())
            .count();
        if live == 3 {
            let names: Vec<&str> = rows.iter().map(|r| r["id"].as_str().unwrap()).collect();
            assert_eq!(names, ["lab-1", "lab-2", "lab-3"]);
            break;
        }
        assert!(t0.elapsed() < 20 * SEC, "{v}");
    }
    let (out, err, code) = rover(&["fleet", "--mqtt", &url, "send", "all", "throttle", "1=20"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(out.lines().count(), 3, "{out}");
}

#[cfg(feature = "tls")]
#[test]
fn tls_with_a_certificate_made_here() {
    if !enabled() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ssl = |args: &[&str]| {
        let ok = Command::new("openssl")
            .args(args)
            .current_dir(d)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .expect("ROVERHAT_MQTT=1 needs the openssl command for the TLS test")
            .success();
        assert!(ok, "openssl {args:?}");
    };
    ssl(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=roverhat test CA",
    ]);
    ssl(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=127.0.0.1",
    ]);
    std::fs::write(d.join("ext"), "subjectAltName=IP:127.0.0.1\n").unwrap();
    ssl(&[
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.pem",
        "-days",
        "2",
        "-extfile",
        "ext",
    ]);
    let ca = d.join("ca.pem").display().to_string();
    let broker = Broker::start_in(
        dir,
        "allow_anonymous true\ncafile {dir}/ca.pem\ncertfile {dir}/server.pem\nkeyfile {dir}/server.key",
    );
    let url = format!("mqtts://127.0.0.1:{}", broker.port);
    let sub = Sub::new(&broker, &["roverhat/t1/telemetry"], &["--cafile", &ca]);
    let _b = bridge(&["--sim"], &["--mqtt", &url, "--ca-file", &ca], "t1");
    let t = sub.wait("roverhat/t1/telemetry", 10 * SEC, |_| true);
    assert!(t["accel_mps2"].is_array(), "{t}");
    let (out, err, code) = rover(&[
        "fleet",
        "--mqtt",
        &url,
        "--ca-file",
        &ca,
        "send",
        "t1",
        "nop",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("SUCCESS"), "{out}");
    // Without the CA the broker's certificate is not trusted.
    let (_, err, code) = rover(&["fleet", "--mqtt", &url, "--once"]);
    assert_ne!(code, 0);
    assert!(err.contains("TLS"), "{err}");
}

#[cfg(not(feature = "tls"))]
#[test]
fn tls_with_a_certificate_made_here() {
    assert!(
        std::env::var("ROVERHAT_MQTT").as_deref() != Ok("1"),
        "ROVERHAT_MQTT=1 tests TLS too: build with --features tls"
    );
}
