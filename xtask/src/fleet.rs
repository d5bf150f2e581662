//! `cargo xtask bench-fleet`: twins through one local mosquitto.
//!
//! Starts a mosquitto of its own on a free loopback port (a config written
//! under `target/bench/`, never the system service), then, one run after
//! the other in the same broker:
//!
//! 1. one bridge alone: `rover --sim bridge` (one process, one twin);
//! 2. `rover sim --fleet 100`: a hundred twins in one process, each with
//!    its bridge;
//! 3. with `--largest`, doubling fleets from 200 until one fails the bar
//!    (loss over 1 %, p99 latency over 100 ms, or under 95 % of the
//!    telemetry rate), to find the largest N this machine carries.
//!
//! A subscriber in this process takes every `roverhat/+/telemetry` message
//! for `--seconds` after a warm-up. Figures per run: message loss (gaps in
//! each rover's `seq`), end-to-end latency from the reading (`t`, when the
//! board answered) to the subscriber, p50 and p99, the telemetry rate
//! reached, and CPU (user + system, from `/proc`) of the rover process per
//! rover and of mosquitto. Writes `target/bench/fleet.json` and prints a
//! Markdown table.

use crate::util;
use anyhow::{bail, Context, Result};
use rumqttc::{Client, Event, MqttOptions, Packet, QoS};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::HashMap;
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Options of `cargo xtask bench-fleet`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Twins in the main run
    #[arg(long, default_value_t = 100)]
    pub n: u32,
    /// Telemetry readings a second, each twin
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    /// Seconds measured in each run (after a warm-up)
    #[arg(long, default_value_t = 10)]
    pub seconds: u64,
    /// Also double the fleet from 200 until it fails the bar
    #[arg(long)]
    pub largest: bool,
    /// The largest fleet --largest tries
    #[arg(long, default_value_t = 3200)]
    pub max_n: u32,
}

/// What one run measured.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct RunResult {
    /// What the table calls the run.
    pub label: String,
    /// Rovers in the run.
    #[serde(rename = "rovers")]
    pub n: u32,
    /// Telemetry messages received in the window (distinct `seq`).
    pub received: u64,
    /// Messages the `seq` ranges say were sent.
    pub expected: u64,
    /// 1 - received / expected.
    pub loss: f64,
    /// Received over rovers x rate x window.
    pub rate_ratio: f64,
    /// Reading to subscriber, median, ms.
    #[serde(rename = "latency_p50_ms")]
    pub p50_ms: Option<f64>,
    /// 99th percentile, ms.
    #[serde(rename = "latency_p99_ms")]
    pub p99_ms: Option<f64>,
    /// CPU of the rover process over rovers, % of a core.
    pub cpu_per_rover_pct: f64,
    /// CPU of the rover process, % of a core.
    #[serde(rename = "rover_process_cpu_pct")]
    pub rover_cpu_pct: f64,
    /// CPU of mosquitto, % of a core.
    #[serde(rename = "mosquitto_cpu_pct")]
    pub broker_cpu_pct: f64,
}

impl RunResult {
    /// Loss at most 1 %, p99 at most 100 ms, at least 95 % of the rate.
    pub fn passes(&self) -> bool {
        self.loss <= 0.01 && self.p99_ms.is_some_and(|p| p <= 100.0) && self.rate_ratio >= 0.95
    }
}

/// What the task measured (`target/bench/fleet.json`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Report {
    /// Readings a second, each twin.
    pub rate_hz: f64,
    /// Seconds measured a run.
    pub seconds: u64,
    /// `mosquitto -h`'s first line.
    pub broker: String,
    /// Cores of the machine.
    pub cores: usize,
    /// The bar a run passes.
    pub bar: String,
    /// The largest fleet that passed.
    pub largest_passing: Option<u32>,
    /// The runs, in order.
    pub runs: Vec<RunResult>,
}

/// The bar of [`RunResult::passes`], as the report says it.
pub const BAR: &str = "loss <= 1 %, p99 <= 100 ms, rate >= 95 %";

/// A message as the subscriber saw it.
#[derive(Debug, Clone, Copy)]
struct Seen {
    seq: u64,
    latency_ms: f64,
    at: Instant,
}

type Log = Arc<Mutex<HashMap<String, Vec<Seen>>>>;

fn now_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1000.0)
}

fn free_port() -> Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// CPU seconds (user + system) of a process so far.
fn cpu_seconds(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the command name, which is in parentheses.
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .context("malformed /proc stat")?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 here.
    let ticks: f64 = f
        .get(11..13)
        .context("short /proc stat")?
        .iter()
        .map(|x| x.parse::<f64>().unwrap_or(0.0))
        .sum();
    let hz = util::output(Command::new("getconf").arg("CLK_TCK"))
        .ok()
        .and_then(|s| s.trim().parse::<f64>().ok())
        .unwrap_or(100.0);
    Ok(ticks / hz)
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.0.id().to_string()])
            .status();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            thread::sleep(Duration::from_millis(50));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_broker(dir: &Path) -> Result<(Killed, u16)> {
    std::fs::create_dir_all(dir)?;
    let port = free_port()?;
    let root = util::output(Command::new("id").arg("-u"))
        .map(|s| s.trim() == "0")
        .unwrap_or(false);
    let conf = dir.join("mosquitto.conf");
    std::fs::write(
        &conf,
        format!(
            "{}listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n\
             max_queued_messages 10000\nlog_type error\n",
            if root { "user root\n" } else { "" }
        ),
    )?;
    let child = Command::new(mosquitto())
        .arg("-c")
        .arg(&conf)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start mosquitto: apt-get install -y mosquitto")?;
    let broker = Killed(child);
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        if t0.elapsed() > Duration::from_secs(10) {
            bail!("mosquitto did not listen on port {port}");
        }
        thread::sleep(Duration::from_millis(20));
    }
    Ok((broker, port))
}

fn subscribe(port: u16, log: Log) -> Result<Client> {
    let mut o = MqttOptions::new(
        format!("bench-fleet-{}", std::process::id()),
        "127.0.0.1",
        port,
    );
    o.set_keep_alive(Duration::from_secs(30));
    o.set_max_packet_size(64 * 1024, 64 * 1024);
    let (client, mut connection) = Client::new(o, 64);
    client.subscribe("roverhat/+/telemetry", QoS::AtMostOnce)?;
    thread::spawn(move || {
        for event in connection.iter() {
            match event {
                Ok(Event::Incoming(Packet::Publish(p))) => {
                    let at = Instant::now();
                    let recv = now_ms();
                    let Ok(v) = serde_json::from_slice::<Value>(&p.payload) else {
                        continue;
                    };
                    let (Some(seq), Some(t)) = (v["seq"].as_u64(), v["t"].as_f64()) else {
                        continue;
                    };
                    let name = p.topic.split('/').nth(1).unwrap_or("").to_owned();
                    if let Ok(mut l) = log.lock() {
                        l.entry(name).or_default().push(Seen {
                            seq,
                            latency_ms: recv - t,
                            at,
                        });
                    }
                }
                Ok(_) => {}
                Err(_) => thread::sleep(Duration::from_millis(100)),
            }
        }
    });
    Ok(client)
}

fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    let i = (sorted.len().checked_sub(1)? as f64 * q).round() as usize;
    sorted.get(i).copied()
}

fn measure_run(
    label: &str,
    n: u32,
    prefix: &str,
    mut cmd: Command,
    broker_pid: u32,
    args: &Args,
    log: &Log,
) -> Result<RunResult> {
    eprintln!("$ {}", util::show(&cmd));
    let child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start rover")?;
    let proc = Killed(child);
    let pid = proc.0.id();
    // Warm-up: every rover heard from, then two more seconds.
    let t0 = Instant::now();
    loop {
        let seen = log
            .lock()
            .map(|l| l.keys().filter(|k| k.starts_with(prefix)).count())
            .unwrap_or(0);
        if seen >= n as usize {
            break;
        }
        if t0.elapsed() > Duration::from_secs(60 + u64::from(n) / 10) {
            bail!("{label}: only {seen} of {n} rovers were heard from");
        }
        thread::sleep(Duration::from_millis(100));
    }
    thread::sleep(Duration::from_secs(2));
    let start = Instant::now();
    let (cpu0, bcpu0) = (cpu_seconds(pid)?, cpu_seconds(broker_pid)?);
    thread::sleep(Duration::from_secs(args.seconds));
    let end = Instant::now();
    let (cpu1, bcpu1) = (cpu_seconds(pid)?, cpu_seconds(broker_pid)?);
    // Late messages of the window still arrive; then stop.
    thread::sleep(Duration::from_millis(500));
    drop(proc);
    let window = end.duration_since(start).as_secs_f64();
    let mut latencies = Vec::new();
    let (mut received, mut expected) = (0u64, 0u64);
    if let Ok(mut l) = log.lock() {
        for (name, seen) in l.iter().filter(|(k, _)| k.starts_with(prefix)) {
            let _ = name;
            let w: Vec<&Seen> = seen
                .iter()
                .filter(|s| s.at >= start && s.at < end)
                .collect();
            let (Some(lo), Some(hi)) =
                (w.iter().map(|s| s.seq).min(), w.iter().map(|s| s.seq).max())
            else {
                continue;
            };
            let mut seqs: Vec<u64> = w.iter().map(|s| s.seq).collect();
            seqs.sort_unstable();
            seqs.dedup();
            received += seqs.len() as u64;
            expected += hi - lo + 1;
            latencies.extend(w.iter().map(|s| s.latency_ms));
        }
        l.retain(|k, _| !k.starts_with(prefix));
    }
    latencies.sort_by(f64::total_cmp);
    let ideal = f64::from(n) * args.rate * window;
    let rover_cpu = (cpu1 - cpu0) / window * 100.0;
    Ok(RunResult {
        label: label.to_owned(),
        n,
        received,
        expected,
        loss: if expected == 0 {
            1.0
        } else {
            1.0 - received as f64 / expected as f64
        },
        rate_ratio: received as f64 / ideal,
        p50_ms: percentile(&latencies, 0.50),
        p99_ms: percentile(&latencies, 0.99),
        cpu_per_rover_pct: rover_cpu / f64::from(n),
        rover_cpu_pct: rover_cpu,
        broker_cpu_pct: (bcpu1 - bcpu0) / window * 100.0,
    })
}

/// The runs as a Markdown table.
pub fn table(runs: &[RunResult]) -> String {
    let ms = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2} ms"));
    let mut s = String::from(
        "| run | rovers | messages | loss | rate reached | latency p50 | latency p99 | CPU per rover | rover process | mosquitto |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in runs {
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} % | {:.1} % | {} | {} | {:.2} % | {:.1} % | {:.1} % |\n",
            r.label,
            r.n,
            r.received,
            r.loss * 100.0,
            r.rate_ratio * 100.0,
            ms(r.p50_ms),
            ms(r.p99_ms),
            r.cpu_per_rover_pct,
            r.rover_cpu_pct,
            r.broker_cpu_pct,
        ));
    }
    s.push_str("\nCPU is user + system time over the window, in % of one core.\n");
    s
}

/// Whether mosquitto is here, installed with apt (as root) when missing.
pub fn tools() -> Result<()> {
    if !util::have("mosquitto") && !Path::new("/usr/sbin/mosquitto").exists() {
        util::apt_install(&["mosquitto"]).context("bench-fleet needs mosquitto")?;
    }
    Ok(())
}

/// Runs the benchmark.
pub fn run(args: &Args) -> Result<()> {
    tools()?;
    util::run(util::cargo().args(["build", "--release", "-p", "roverhat-cli", "--bin", "rover"]))?;
    let rover: PathBuf = util::target_dir().join("release").join("rover");
    let report = measure(args, &rover)?;
    let path = util::target_dir().join("bench/fleet.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")?;
    print!("{}", table(&report.runs));
    match report.largest_passing {
        Some(n) => println!("Largest fleet within the bar ({BAR}): {n}"),
        None => println!("No run met the bar ({BAR})"),
    }
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// The runs of the task with the release `rover` at `rover`.
pub fn measure(args: &Args, rover: &Path) -> Result<Report> {
    let out_dir = util::target_dir().join("bench");
    let (broker, port) = start_broker(&out_dir.join("fleet-mosquitto"))?;
    let url = format!("mqtt://127.0.0.1:{port}");
    let log: Log = Arc::default();
    let _sub = subscribe(port, Arc::clone(&log))?;
    thread::sleep(Duration::from_millis(300));
    let rate = args.rate.to_string();
    let bpid = broker.0.id();

    let mut runs = Vec::new();
    let mut solo = Command::new(rover);
    solo.args([
        "--sim", "bridge", "--mqtt", &url, "--id", "solo", "--rate", &rate,
    ]);
    runs.push(measure_run(
        "one bridge alone",
        1,
        "solo",
        solo,
        bpid,
        args,
        &log,
    )?);

    let fleet = |n: u32, prefix: &str| {
        let mut c = Command::new(rover);
        c.args([
            "sim",
            "--fleet",
            &n.to_string(),
            "--mqtt",
            &url,
            "--rate",
            &rate,
        ]);
        c.args(["--prefix", prefix]);
        c
    };
    let main = measure_run(
        &format!("fleet of {}", args.n),
        args.n,
        "f-",
        fleet(args.n, "f-"),
        bpid,
        args,
        &log,
    )?;
    runs.push(main);
    let mut largest = runs.iter().filter(|r| r.passes()).map(|r| r.n).max();
    if args.largest {
        let mut n = 200;
        while n <= args.max_n {
            let prefix = format!("l{n}-");
            let r = measure_run(
                &format!("fleet of {n}"),
                n,
                &prefix,
                fleet(n, &prefix),
                bpid,
                args,
                &log,
            );
            match r {
                Ok(r) => {
                    let ok = r.passes();
                    runs.push(r);
                    if !ok {
                        break;
                    }
                    largest = Some(n);
                }
                Err(e) => {
                    eprintln!("fleet of {n}: {e}");
                    break;
                }
            }
            n *= 2;
        }
    }
    // `mosquitto -h` exits 3 after its version line.
    let version = Command::new(mosquitto())
        .arg("-h")
        .stderr(Stdio::null())
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .next()
                .map(str::to_owned)
        })
        .unwrap_or_default();
    drop(broker);
    std::fs::create_dir_all(&out_dir)?;
    Ok(Report {
        rate_hz: args.rate,
        seconds: args.seconds,
        broker: version.trim().into(),
        cores: thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        bar: BAR.into(),
        largest_passing: largest,
        runs,
    })
}

/// `mosquitto` from `PATH` or `/usr/sbin`.
fn mosquitto() -> PathBuf {
    if util::have("mosquitto") {
        PathBuf::from("mosquitto")
    } else {
        PathBuf::from("/usr/sbin/mosquitto")
    }
}
