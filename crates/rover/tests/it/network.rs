//! `rover --tcp` through serial-to-TCP bridges, as a Pi owner runs it
//! (`docs/network.md`): the paced twin (`rover sim --baud 115200
//! --pty-link`) behind socat and ser2net, each started with a config the
//! test writes on a free loopback port, and behind a relay that holds
//! every answer back.
//!
//! The bridge tests need `socat` and `ser2net` and take half a minute, so
//! they run when `ROVERHAT_BRIDGE_TESTS=1` (set by `.ci/run`) and then fail
//! if a tool is missing. Without it they pass with a note; the relay test
//! with the fake board always runs.

use crate::common;

use std::fs;
use std::io::{self, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::Mutex;
use std::thread;
use std::time::{Duration, Instant};

use common::FakeServer;
use roverhat::transport::TcpTransport;
use roverhat::{Config, Error, Rover};
use serde_json::Value;

const ENV: &str = "ROVERHAT_BRIDGE_TESTS";

/// Commands a second a 115200-baud wire carries when each waits for its
/// answer (D23).
const WIRE_LIMIT_PER_S: f64 = 174.5;

/// The paced runs share two cores; one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn bridge_tests() -> bool {
    match std::env::var(ENV) {
        Ok(v) if v == "1" => true,
        _ => {
            eprintln!("{ENV} is not 1: the bridge tests (socat, ser2net) are not run");
            false
        }
    }
}

/// The path of `tool`, which must be installed when the bridge tests run.
fn require(tool: &str) -> PathBuf {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let dirs = std::env::split_paths(&path).chain(["/usr/sbin", "/sbin"].map(PathBuf::from));
    for dir in dirs {
        let p = dir.join(tool);
        if p.is_file() {
            return p;
        }
    }
    panic!("{ENV}=1 but `{tool}` is not installed (apt-get install -y {tool})");
}

/// A child process, killed when dropped.
struct Proc(Child);

impl Proc {
    fn spawn(cmd: &mut Command) -> Proc {
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {cmd:?}: {e}"));
        Proc(child)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // A stopped process must be continued to die of SIGKILL promptly.
        let _ = Command::new("kill")
            .args(["-CONT", &self.0.id().to_string()])
            .status();
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A scratch directory, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("roverhat-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// The paced twin on a pty; returns the process and the pty's link path.
fn twin(dir: &Path) -> (Proc, PathBuf) {
    let link = dir.join("pty");
    let proc = Proc::spawn(
        Command::new(env!("CARGO_BIN_EXE_rover"))
            .args(["sim", "--baud", "115200", "--pty-link"])
            .arg(&link),
    );
    wait_for(|| link.exists(), "the twin's pty link");
    (proc, link)
}

fn wait_for(mut ready: impl FnMut() -> bool, what: &str) {
    let give_up = Instant::now() + Duration::from_secs(10);
    while !ready() {
        assert!(Instant::now() < give_up, "{what} did not appear in 10 s");
        thread::sleep(Duration::from_millis(20));
    }
}

/// A loopback port nobody listens on now.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Whether something listens on 127.0.0.1:`port`, read from /proc so the
/// check opens no connection (socat without `fork` serves one only).
fn listening(port: u16) -> bool {
    let want = format!("0100007F:{port:04X}");
    fs::read_to_string("/proc/net/tcp").is_ok_and(|t| {
        t.lines().any(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            f.get(1) == Some(&want.as_str()) && f.get(3) == Some(&"0A")
        })
    })
}

/// socat from a loopback port to the pty, as `docs/network.md` writes it.
fn socat(pty: &Path, port: u16, nodelay: bool) -> Proc {
    let listen = format!(
        "TCP-LISTEN:{port},bind=127.0.0.1,reuseaddr{}",
        if nodelay { ",nodelay" } else { "" }
    );
    let proc = Proc::spawn(
        Command::new(require("socat"))
            .arg(listen)
            .arg(format!("FILE:{},raw,echo=0", pty.display())),
    );
    wait_for(|| listening(port), "socat's port");
    proc
}

/// The ser2net configuration `docs/network.md` documents, for `pty` on
/// `port`.
fn documented_ser2net(pty: &Path, port: u16) -> String {
    let doc = include_str!("../../../../docs/network.md");
    let start = doc
        .find("<!-- ser2net.yaml -->")
        .expect("docs/network.md marks its ser2net.yaml");
    let body = doc[start..]
        .split_once("```yaml\n")
        .and_then(|(_, rest)| rest.split_once("```"))
        .expect("a yaml block after the marker")
        .0;
    assert!(body.contains("/dev/serial0") && body.contains("3333"));
    body.replace("/dev/serial0", &pty.display().to_string())
        .replace("3333", &port.to_string())
}

/// ser2net as a user first writes it: a plain TCP accepter.
fn default_ser2net(pty: &Path, port: u16) -> String {
    format!(
        "connection: &rover\n  accepter: tcp,127.0.0.1,{port}\n  \
         connector: serialdev,{},115200n81,local\n",
        pty.display()
    )
}

fn ser2net(dir: &Path, yaml: &str, port: u16) -> Proc {
    let config = dir.join("ser2net.yaml");
    fs::write(&config, yaml).unwrap();
    let proc = Proc::spawn(
        Command::new(require("ser2net"))
            .arg("-n")
            .arg("-c")
            .arg(&config)
            .arg("-P")
            .arg(dir.join("ser2net.pid")),
    );
    wait_for(|| listening(port), "ser2net's port");
    proc
}

/// `rover --tcp 127.0.0.1:PORT [EXTRA] ping --count N --json`: the summary
/// and the exit code.
fn ping(port: u16, count: u32, extra: &[&str]) -> (Value, i32) {
    let addr = format!("127.0.0.1:{port}");
    let mut args = vec!["--tcp", addr.as_str()];
    args.extend_from_slice(extra);
    ping_with(&args, count)
}

/// `rover LINK-ARGS ping --count N --json`.
fn ping_with(link: &[&str], count: u32) -> (Value, i32) {
    let count = count.to_string();
    let mut args = link.to_vec();
    args.extend(["ping", "--count", count.as_str(), "--json"]);
    let (out, err, code) = common::run(&args);
    // The summary is the first line; a run that ends in a failure adds the
    // failure's object after it (`--json`: one object per line).
    let first = out.lines().next().unwrap_or("");
    let v = serde_json::from_str(first)
        .unwrap_or_else(|e| panic!("ping printed no JSON ({e}): {out} {err}"));
    if code != 0 {
        let failure: Value = out
            .lines()
            .nth(1)
            .and_then(|l| serde_json::from_str(l).ok())
            .unwrap_or_else(|| panic!("a failed ping ends with its failure object: {out}"));
        assert_eq!(failure["ok"], false, "{out}");
        assert_eq!(failure["exit_code"], code, "{out}");
    }
    (v, code)
}

fn rate(v: &Value) -> f64 {
    v["commands_per_s"].as_f64().unwrap()
}

/// 1000 NOPs, none lost, at `min_share` of the wire limit or better.
///
/// Every run must lose nothing. The rate may take up to three runs: a
/// loaded machine can stall the twin or the bridge for a few milliseconds
/// here and there, while what this guards against (Nagle and delayed ACKs,
/// 40 ms a round trip) is slow on every run.
fn thousand_nops(port: u16, min_share: f64, what: &str, mut again: impl FnMut()) {
    let mut rates = Vec::new();
    for run in 0..3 {
        if run > 0 {
            again();
        }
        let (v, code) = ping(port, 1000, &[]);
        eprintln!("{what}: {v}");
        assert_eq!(code, 0, "{what}: {v}");
        assert_eq!(v["lost"], 0, "{what}: {v}");
        rates.push(rate(&v));
        if rate(&v) >= min_share * WIRE_LIMIT_PER_S {
            return;
        }
    }
    panic!("{what}: {rates:?} commands/s in three runs, wanted {min_share} of {WIRE_LIMIT_PER_S}");
}

#[test]
fn socat_as_first_started_runs_near_the_wire_rate() {
    if !bridge_tests() {
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = Scratch::new("socat");
    let (_twin, pty) = twin(&dir.0);
    let port = free_port();
    // socat serves one connection and exits: a second run needs a new one.
    let mut bridge = Some(socat(&pty, port, false));
    thousand_nops(port, 0.9, "socat, default", || {
        drop(bridge.take());
        bridge = Some(socat(&pty, port, false));
    });
}

#[test]
fn ser2net_documented_config_runs_near_the_wire_rate() {
    if !bridge_tests() {
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = Scratch::new("ser2net-doc");
    let (_twin, pty) = twin(&dir.0);
    let port = free_port();
    let _bridge = ser2net(&dir.0, &documented_ser2net(&pty, port), port);
    thousand_nops(port, 0.8, "ser2net, documented", || {});
}

#[test]
fn ser2net_as_first_configured_loses_nothing() {
    if !bridge_tests() {
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = Scratch::new("ser2net-default");
    let (_twin, pty) = twin(&dir.0);
    let port = free_port();
    let _bridge = ser2net(&dir.0, &default_ser2net(&pty, port), port);
    // Its own character delay and Nagle cost speed, but no answer.
    thousand_nops(port, 0.0, "ser2net, default", || {});
}

#[test]
fn a_bridge_that_hangs_is_reported_within_seconds() {
    if !bridge_tests() {
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = Scratch::new("dead");
    let (_twin, pty) = twin(&dir.0);
    let port = free_port();
    let bridge = ser2net(&dir.0, &documented_ser2net(&pty, port), port);

    // Mid-run: the bridge stops (as a Pi that drops off the network does:
    // the connection stays up, nothing answers).
    let stopper = {
        let pid = bridge.0.id().to_string();
        thread::spawn(move || {
            thread::sleep(Duration::from_millis(1500));
            Command::new("kill").args(["-STOP", &pid]).status().unwrap();
            Instant::now()
        })
    };
    let (v, code) = ping(port, 100_000, &[]);
    let ended = Instant::now();
    let stopped = stopper.join().unwrap();
    assert_eq!(code, 3, "{v}");
    assert!(v["answered"].as_u64().unwrap() > 50, "{v}");
    let took = ended - stopped;
    assert!(
        took < Duration::from_secs(6),
        "ping took {took:?} to give up"
    );

    // A fresh command to the hung bridge: connected, never answered.
    let t0 = Instant::now();
    let (_, err, code) = common::run(&["--tcp", &format!("127.0.0.1:{port}"), "nop"]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("no response"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());

    // Gone altogether: reported at once.
    drop(bridge);
    let t0 = Instant::now();
    let (_, err, code) = common::run(&["--tcp", &format!("127.0.0.1:{port}"), "nop"]);
    assert_eq!(code, 3, "{err}");
    assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
}

// ---- TLS --------------------------------------------------------------------

/// A self-signed certificate for 127.0.0.1 and its key, made with openssl;
/// returns (certificate, key).
#[cfg(feature = "tls")]
fn self_signed(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    let (cert, key) = (
        dir.join(format!("{name}.crt")),
        dir.join(format!("{name}.key")),
    );
    let ok = Command::new(require("openssl"))
        .args([
            "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
        ])
        .args([
            "-subj",
            "/CN=127.0.0.1",
            "-addext",
            "subjectAltName=IP:127.0.0.1",
        ])
        .args(["-addext", "basicConstraints=critical,CA:FALSE"])
        .arg("-keyout")
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success();
    assert!(ok, "openssl could not make a certificate");
    (cert, key)
}

/// ser2net's TLS accepter with the documented options, and `rover --tcp
/// tls://..`: every answer, near the plain figures; a certificate the
/// client does not trust, and plain TCP to the TLS port, are refused.
#[cfg(feature = "tls")]
#[test]
fn ser2net_tls_accepter() {
    if !bridge_tests() {
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = Scratch::new("tls");
    let (_twin, pty) = twin(&dir.0);
    let (cert, key) = self_signed(&dir.0, "bridge");
    let (other, _) = self_signed(&dir.0, "other");
    let port = free_port();
    let yaml = documented_ser2net(&pty, port).replace(
        "accepter: tcp(nodelay),",
        &format!(
            "accepter: ssl(key={},cert={}),tcp(nodelay),",
            key.display(),
            cert.display()
        ),
    );
    assert!(yaml.contains("ssl(key="), "{yaml}");
    let _bridge = ser2net(&dir.0, &yaml, port);

    let addr = format!("tls://127.0.0.1:{port}");
    let cert_s = cert.display().to_string();
    let (v, code) = ping_with(&["--tcp", &addr, "--tls-ca", &cert_s], 500);
    eprintln!("ser2net, TLS: {v}");
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["lost"], 0, "{v}");
    assert!(v["link"].as_str().unwrap().starts_with("tls "), "{v}");
    assert!(rate(&v) >= 0.7 * WIRE_LIMIT_PER_S, "{v}");

    let other_s = other.display().to_string();
    let (_, err, code) = common::run(&["--tcp", &addr, "--tls-ca", &other_s, "nop"]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("cannot connect"), "{err}");
    let (_, err, code) = common::run(&["--tcp", &addr, "nop"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--tls-ca"), "{err}");
}

// ---- a relay that holds answers back --------------------------------------

/// A TCP proxy from a loopback port to `upstream` that forwards commands
/// at once and holds every chunk of answer bytes for `hold`, as a slow
/// network path would. Serves one connection.
fn relay(upstream: String, hold: Duration) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    thread::spawn(move || {
        let Ok((client, _)) = listener.accept() else {
            return;
        };
        let Ok(server) = TcpStream::connect(&upstream) else {
            return;
        };
        let _ = client.set_nodelay(true);
        let _ = server.set_nodelay(true);
        let (mut c_in, mut s_out) = (client.try_clone().unwrap(), server.try_clone().unwrap());
        thread::spawn(move || {
            let _ = io::copy(&mut c_in, &mut s_out);
            let _ = s_out.shutdown(Shutdown::Write);
        });
        let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
        let mut s_in = server;
        thread::spawn(move || {
            let mut buf = [0u8; 512];
            while let Ok(n) = s_in.read(&mut buf) {
                if n == 0 || tx.send((Instant::now() + hold, buf[..n].to_vec())).is_err() {
                    break;
                }
            }
        });
        let mut c_out = client;
        for (due, bytes) in rx {
            thread::sleep(due.saturating_duration_since(Instant::now()));
            if c_out.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = c_out.shutdown(Shutdown::Both);
    });
    addr
}

/// The SDK behind a relay that holds each answer 60 ms: more than the
/// serial port's fixed 50 ms. The adaptive timeout starts generous and
/// settles above the round trip; an explicit timeout still holds.
#[test]
fn sdk_follows_a_slow_relay_and_an_explicit_timeout_holds() {
    let board = FakeServer::start();
    let hold = Duration::from_millis(60);

    let mut rover = Rover::new(TcpTransport::connect(relay(board.addr.clone(), hold)).unwrap());
    assert_eq!(rover.attempt_timeout(), Duration::from_secs(1));
    for _ in 0..30 {
        let reply = rover.nop().unwrap();
        assert!(reply.latency >= hold, "{reply:?}");
    }
    assert_eq!(rover.stats().timeouts, 0, "{:?}", rover.stats());
    let srtt = rover.rto().unwrap().srtt().unwrap();
    assert!(srtt >= hold, "{srtt:?}");
    let t = rover.attempt_timeout();
    assert!(
        t > srtt + Duration::from_millis(190) && t < Duration::from_millis(500),
        "{t:?}"
    );
    drop(rover);

    // An explicit 50 ms holds over TCP too, and gives up on the answer.
    let mut fixed = Rover::new(TcpTransport::connect(relay(board.addr.clone(), hold)).unwrap())
        .with_config(
            Config::default()
                .timeout(Duration::from_millis(50))
                .attempts(1),
        );
    assert_eq!(fixed.attempt_timeout(), Duration::from_millis(50));
    let err = fixed.nop().unwrap_err();
    assert!(
        matches!(err, Error::NoResponse { timeout, .. } if timeout == Duration::from_millis(50)),
        "{err:?}"
    );
}

/// The paced twin behind a relay that holds each answer 30 ms, through
/// `rover --tcp`: nothing lost.
#[test]
fn paced_twin_behind_a_30ms_relay_loses_nothing() {
    if !bridge_tests() {
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let port = free_port();
    let _twin = Proc::spawn(Command::new(env!("CARGO_BIN_EXE_rover")).args([
        "sim",
        "--baud",
        "115200",
        "--tcp",
        &format!("127.0.0.1:{port}"),
    ]));
    wait_for(|| listening(port), "the twin's port");
    let addr = relay(format!("127.0.0.1:{port}"), Duration::from_millis(30));
    let relay_port: u16 = addr.rsplit(':').next().unwrap().parse().unwrap();
    let (v, code) = ping(relay_port, 300, &[]);
    eprintln!("30 ms relay: {v}");
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["lost"], 0, "{v}");
    assert!(v["p50_ms"].as_f64().unwrap() >= 30.0, "{v}");
}
