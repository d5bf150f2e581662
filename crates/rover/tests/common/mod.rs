//! Helpers for the end-to-end tests: a `FakeDevice` served over TCP, and
//! running the `rover` binary against it.
#![allow(dead_code)]

use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use roverhat::testing::{FakeDevice, Timing};
use roverhat::transport::Transport;
use serde_json::Value;

/// The longest a server thread lives, so a stuck test cannot hang CI.
const SERVER_LIFETIME: Duration = Duration::from_secs(120);

/// A fake board behind a TCP listener on 127.0.0.1. Each connection (one
/// `rover` invocation) gets the UART side of the same device, so state
/// carries over from one command to the next, as on a real board.
pub struct FakeServer {
    /// `127.0.0.1:PORT`, for `--tcp`.
    pub addr: String,
    /// The device, to look inside and inject faults.
    pub device: FakeDevice,
    connections: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl FakeServer {
    /// Serves a fresh device with the board's timing.
    pub fn start() -> FakeServer {
        FakeServer::with_device(FakeDevice::new())
    }

    /// Serves a device whose reset windows are short (100 ms for settings,
    /// 150 ms for System Reset), for commands that reset the board.
    pub fn quick_resets() -> FakeServer {
        FakeServer::with_device(FakeDevice::with_timing(Timing {
            settings_reset_delay: Duration::from_millis(100),
            system_reset_delay: Duration::from_millis(150),
            ..Timing::default()
        }))
    }

    /// Serves `device`.
    pub fn with_device(device: FakeDevice) -> FakeServer {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let connections = Arc::new(AtomicUsize::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let handle = {
            let device = device.clone();
            let connections = Arc::clone(&connections);
            let stop = Arc::clone(&stop);
            thread::spawn(move || accept_loop(&listener, &device, &connections, &stop))
        };
        FakeServer {
            addr,
            device,
            connections,
            stop,
            handle: Some(handle),
        }
    }

    /// How many connections were accepted so far.
    pub fn connections(&self) -> usize {
        self.connections.load(Ordering::SeqCst)
    }
}

impl Drop for FakeServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn accept_loop(
    listener: &TcpListener,
    device: &FakeDevice,
    connections: &AtomicUsize,
    stop: &AtomicBool,
) {
    let give_up = Instant::now() + SERVER_LIFETIME;
    while !stop.load(Ordering::SeqCst) && Instant::now() < give_up {
        match listener.accept() {
            Ok((stream, _)) => {
                connections.fetch_add(1, Ordering::SeqCst);
                let _ = serve(stream, device, stop, give_up);
            }
            Err(_) => thread::sleep(Duration::from_millis(2)),
        }
    }
}

/// Pumps bytes between one connection and the device until the peer
/// closes it.
fn serve(
    mut stream: TcpStream,
    device: &FakeDevice,
    stop: &AtomicBool,
    give_up: Instant,
) -> io::Result<()> {
    stream.set_nonblocking(true)?;
    stream.set_nodelay(true)?;
    let mut uart = device.transport();
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::SeqCst) && Instant::now() < give_up {
        match stream.read(&mut buf) {
            Ok(0) => return Ok(()),
            Ok(n) => uart.write_all(&buf[..n])?,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(e),
        }
        let n = uart.read(&mut buf, Instant::now() + Duration::from_millis(1))?;
        let mut rest = &buf[..n];
        while !rest.is_empty() {
            match stream.write(rest) {
                Ok(k) => rest = &rest[k..],
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    thread::sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(e),
            }
        }
    }
    Ok(())
}

/// `rover` with a time limit.
pub fn rover() -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("rover").unwrap();
    c.timeout(Duration::from_secs(30));
    c
}

/// Runs `rover ARGS`; returns (stdout, stderr, exit code).
pub fn run(args: &[&str]) -> (String, String, i32) {
    let out = rover().args(args).output().unwrap();
    (
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
        out.status.code().unwrap_or(-1),
    )
}

/// Runs `rover --tcp ADDR ARGS...` against `server`.
pub fn run_on(server: &FakeServer, args: &str) -> (String, String, i32) {
    let mut all = vec!["--tcp", server.addr.as_str()];
    all.extend(args.split_whitespace());
    run(&all)
}

/// Replaces values that change from run to run (timings, the port of the
/// link) so a JSON snapshot is stable.
pub fn redact(v: &mut Value) {
    const TIMED: &[&str] = &[
        "latency_ms",
        "min_ms",
        "p50_ms",
        "p99_ms",
        "max_ms",
        "elapsed_ms",
        "commands_per_s",
        "t_s",
        "time_unix_ms",
        "link",
    ];
    match v {
        Value::Object(map) => {
            for (k, val) in map.iter_mut() {
                if TIMED.contains(&k.as_str()) && !val.is_null() {
                    *val = Value::String(format!("[{k}]"));
                } else {
                    redact(val);
                }
            }
        }
        Value::Array(items) => items.iter_mut().for_each(redact),
        _ => {}
    }
}

/// One JSON line, redacted and pretty-printed for a snapshot.
pub fn snapshot_json(line: &str) -> String {
    let mut v: Value = serde_json::from_str(line).unwrap();
    redact(&mut v);
    serde_json::to_string_pretty(&v).unwrap()
}
