//! The link sections' measurements: two clients against `rover sim` over a
//! pseudo-terminal, each waiting for every answer.
//!
//! - `sdk`: `rover --port PTY ping --count N --json` (the roverhat SDK);
//! - `pyserial`: `bench/pyserial_ping.py` (plain pyserial) in a venv made
//!   from `bench/requirements.txt`;
//! - unpaced only, the floor: `floor_ping` (an example of `roverhat-sim`),
//!   the system calls of a request/response and nothing else, waiting in
//!   `poll` and, as a measure only, blocked in `read` without a timeout.
//!
//! One set per link setting, shared by the sections that report it: start
//! the twin, one 1-command run of each client (its start-up CPU), then the
//! rounds of N commands, clients taking turns. A client's CPU is its own
//! (`getrusage` of the waited child); the twin's is read from /proc around
//! each run.

use super::md::{self, SHOWN_ROVER};
use super::proc;
use super::twin::Twin;
use super::{Ctx, Measured};
use crate::util;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// The pinned peer requirements.
pub const REQUIREMENTS: &str = "bench/requirements.txt";
/// The peer client.
pub const PEER: &str = "bench/pyserial_ping.py";
/// The client on the `roverhat` Python package.
pub const PYTHON: &str = "bench/python_ping.py";
/// The floor client, an example of `roverhat-sim`.
pub const FLOOR: &str = "floor_ping";

/// A link setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Setting {
    /// `rover sim --baud 115200`.
    Paced,
    /// `rover sim` without pacing.
    Unpaced,
}

/// A client.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Client {
    /// `rover ping`.
    Sdk,
    /// `bench/pyserial_ping.py`.
    Pyserial,
    /// `bench/python_ping.py` (the `roverhat` Python package).
    Python,
    /// `floor_ping`: write, `poll`, read, nothing else.
    Floor,
    /// `floor_ping --wait vmin`: write, a `read` that blocks until the
    /// whole answer is there (no timeout: a measure, not a client).
    FloorVmin,
}

impl Client {
    /// The name the report gives it.
    pub fn label(self) -> &'static str {
        match self {
            Client::Sdk => "SDK (`rover ping`)",
            Client::Pyserial => "pyserial",
            Client::Python => "roverhat (Python)",
            Client::Floor => "floor (`floor_ping`: write, poll, read)",
            Client::FloorVmin => "floor, no timeout (`floor_ping --wait vmin`)",
        }
    }
}

/// The pyserial peer's environment.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Peer {
    /// `python -V` of the venv.
    pub python: String,
    /// pyserial's version, as pinned.
    pub pyserial: String,
}

/// One client run.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Run {
    /// Which client.
    pub client: Client,
    /// 0 for the 1-command start-up run, else the round.
    pub round: u32,
    /// Commands sent.
    pub sent: u32,
    /// Answers received.
    pub answered: u32,
    /// Wall time of the command loop, s (as the client reports it).
    pub elapsed_s: f64,
    /// Round-trip times, ms, nearest rank.
    pub min_ms: Option<f64>,
    /// Median.
    pub p50_ms: Option<f64>,
    /// 99th percentile.
    pub p99_ms: Option<f64>,
    /// Slowest.
    pub max_ms: Option<f64>,
    /// The client process's user CPU, s.
    pub user_s: f64,
    /// Its system CPU, s.
    pub sys_s: f64,
    /// The client's own count of its command loop (pyserial only): user, s.
    pub loop_user_s: Option<f64>,
    /// The same, system, s.
    pub loop_sys_s: Option<f64>,
    /// The twin's time on a CPU during the run, s.
    pub twin_cpu_s: f64,
    /// The twin's involuntary context switches during the run.
    pub twin_preempted: u64,
    /// 1-minute load average after the run.
    pub load1: Option<f64>,
}

/// One link setting's measurements.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Set {
    /// `--baud` given to the twin, if any.
    pub baud: Option<u32>,
    /// Commands a round.
    pub count: u32,
    /// Rounds a client.
    pub rounds: u32,
    /// The pyserial peer, when it ran.
    pub peer: Option<Peer>,
    /// Why it did not (`--skip`).
    pub peer_missing: Option<String>,
    /// Every run, in order.
    pub runs: Vec<Run>,
}

/// Figures of one client over the rounds (start-up run aside).
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Rounds.
    pub rounds: usize,
    /// Commands sent.
    pub sent: u32,
    /// Answers.
    pub answered: u32,
    /// Answers over elapsed time, rounds pooled.
    pub rate: f64,
    /// CPU µs a command: (CPU of the rounds less a start-up run each) over
    /// (commands less the start-up run's each).
    pub cpu_us: Option<f64>,
    /// The system-time part of `cpu_us`, µs a command.
    pub sys_us: Option<f64>,
    /// CPU of the 1-command run, ms.
    pub startup_ms: Option<f64>,
    /// Twin CPU s per wall s.
    pub twin_per_s: f64,
    /// Twin CPU µs per answer.
    pub twin_us: f64,
    /// Twin preemptions, rounds summed.
    pub preempted: u64,
    /// Median over rounds of each round's min, p50, p99 and max, ms.
    pub med_min: Option<f64>,
    /// Median of p50.
    pub med_p50: Option<f64>,
    /// Median of p99.
    pub med_p99: Option<f64>,
    /// Median of max.
    pub med_max: Option<f64>,
}

/// The median of some figures.
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

impl Set {
    /// The runs of rounds 1 and later.
    pub fn rounds_of(&self, c: Client) -> impl Iterator<Item = &Run> {
        self.runs
            .iter()
            .filter(move |r| r.client == c && r.round > 0)
    }

    /// The load range during the rounds, both clients.
    pub fn load_range(&self) -> Option<(f64, f64)> {
        let loads: Vec<f64> = self
            .runs
            .iter()
            .filter(|r| r.round > 0)
            .filter_map(|r| r.load1)
            .collect();
        let lo = loads.iter().copied().reduce(f64::min)?;
        let hi = loads.iter().copied().reduce(f64::max)?;
        Some((lo, hi))
    }

    /// One client's figures, if it ran.
    pub fn stats(&self, c: Client) -> Option<Stats> {
        let rounds: Vec<&Run> = self.rounds_of(c).collect();
        if rounds.is_empty() {
            return None;
        }
        let start = self.runs.iter().find(|r| r.client == c && r.round == 0);
        let k = rounds.len();
        let sent: u32 = rounds.iter().map(|r| r.sent).sum();
        let answered: u32 = rounds.iter().map(|r| r.answered).sum();
        let elapsed: f64 = rounds.iter().map(|r| r.elapsed_s).sum();
        let cpu: f64 = rounds.iter().map(|r| r.user_s + r.sys_s).sum();
        let twin: f64 = rounds.iter().map(|r| r.twin_cpu_s).sum();
        let per_s = |v: f64| if elapsed > 0.0 { v / elapsed } else { 0.0 };
        let sys: f64 = rounds.iter().map(|r| r.sys_s).sum();
        let per_command = |total: f64, of_start: fn(&Run) -> f64| {
            start.and_then(|s0| {
                let n = f64::from(sent) - k as f64 * f64::from(s0.sent);
                (n > 0.0).then(|| (total - k as f64 * of_start(s0)) / n * 1e6)
            })
        };
        let cpu_us = per_command(cpu, |s0| s0.user_s + s0.sys_s);
        let sys_us = per_command(sys, |s0| s0.sys_s);
        let med = |g: fn(&Run) -> Option<f64>| median(rounds.iter().filter_map(|r| g(r)).collect());
        Some(Stats {
            rounds: k,
            sent,
            answered,
            rate: per_s(f64::from(answered)),
            cpu_us,
            sys_us,
            startup_ms: start.map(|s| (s.user_s + s.sys_s) * 1e3),
            twin_per_s: per_s(twin),
            twin_us: if answered > 0 {
                twin / f64::from(answered) * 1e6
            } else {
                0.0
            },
            preempted: rounds.iter().map(|r| r.twin_preempted).sum(),
            med_min: med(|r| r.min_ms),
            med_p50: med(|r| r.p50_ms),
            med_p99: med(|r| r.p99_ms),
            med_max: med(|r| r.max_ms),
        })
    }

    /// The commands that reproduce the set, as the report shows them.
    pub fn commands(&self) -> Vec<String> {
        let baud = self
            .baud
            .map(|b| format!("--baud {b} "))
            .unwrap_or_default();
        let n = self.count;
        let mut v: Vec<String> = vec![
            "cargo build --release -p roverhat-cli".into(),
            format!("python3 -m venv venv && venv/bin/pip install -r {REQUIREMENTS}"),
            format!(
                "{SHOWN_ROVER} sim {baud}--pty-link /tmp/rover-pty --nvm :memory: &   # prints pty-link: /tmp/rover-pty"
            ),
            format!("time {SHOWN_ROVER} --port /tmp/rover-pty ping --count {n} --json   # user + sys: the client's CPU"),
            format!("time venv/bin/python {PEER} /tmp/rover-pty --count {n}"),
        ];
        if self.runs.iter().any(|r| r.client == Client::Floor) {
            v.push(format!(
                "cargo build --release -p roverhat-sim --example {FLOOR}"
            ));
            for wait in ["poll", "vmin"] {
                v.push(format!(
                    "time target/release/examples/{FLOOR} /tmp/rover-pty --count {n} --wait {wait}"
                ));
            }
        }
        v.push("kill %1".into());
        v
    }

    /// Every run as a table, with what its columns mean.
    pub fn rounds_table(&self) -> String {
        let mut t = md::Table::new(&[
            "client",
            "round",
            "answered / sent",
            "elapsed, s",
            "commands/s",
            "min, ms",
            "p50, ms",
            "p99, ms",
            "max, ms",
            "client CPU, s (user + sys)",
            "twin CPU, s",
            "twin preempted",
            "load (1 min)",
        ]);
        for r in &self.runs {
            t.row([
                r.client.label().to_string(),
                if r.round == 0 {
                    "start-up (1 command)".into()
                } else {
                    r.round.to_string()
                },
                format!("{} / {}", r.answered, r.sent),
                md::f(r.elapsed_s, 3),
                if r.elapsed_s > 0.0 {
                    md::f(f64::from(r.answered) / r.elapsed_s, 1)
                } else {
                    String::new()
                },
                md::opt(r.min_ms, 3),
                md::opt(r.p50_ms, 3),
                md::opt(r.p99_ms, 3),
                md::opt(r.max_ms, 3),
                format!("{} + {}", md::f(r.user_s, 3), md::f(r.sys_s, 3)),
                md::f(r.twin_cpu_s, 4),
                r.twin_preempted.to_string(),
                md::opt(r.load1, 2),
            ]);
        }
        let mut s = t.render();
        s.push_str(&md::para(
            "Commands/s: answers over elapsed time. Client CPU: user + system time of the \
             client process alone (`getrusage` of the waited child). Twin CPU: time on a \
             CPU of the `rover sim` process during the run (/proc/PID/schedstat); twin \
             preempted: its involuntary context switches during the run \
             (/proc/PID/status).",
        ));
        s
    }
}

/// What a client printed, in one shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Ping {
    /// Commands sent.
    pub sent: u32,
    /// Answers.
    pub answered: u32,
    /// Wall time of the loop, s.
    pub elapsed_s: f64,
    /// min, p50, p99, max, ms.
    pub min_ms: Option<f64>,
    /// p50.
    pub p50_ms: Option<f64>,
    /// p99.
    pub p99_ms: Option<f64>,
    /// max.
    pub max_ms: Option<f64>,
    /// The client's own count of its loop's CPU, s (user, sys).
    pub loop_cpu: Option<(f64, f64)>,
}

/// `rover ping --json`'s output.
pub fn parse_sdk(text: &str) -> Result<Ping> {
    #[derive(Deserialize)]
    struct Sdk {
        sent: u32,
        answered: u32,
        elapsed_ms: f64,
        min_ms: Option<f64>,
        p50_ms: Option<f64>,
        p99_ms: Option<f64>,
        max_ms: Option<f64>,
    }
    let s: Sdk = serde_json::from_str(text.trim()).context("rover ping printed no JSON summary")?;
    Ok(Ping {
        sent: s.sent,
        answered: s.answered,
        elapsed_s: s.elapsed_ms / 1e3,
        min_ms: s.min_ms,
        p50_ms: s.p50_ms,
        p99_ms: s.p99_ms,
        max_ms: s.max_ms,
        loop_cpu: None,
    })
}

/// `bench/pyserial_ping.py`'s output.
pub fn parse_pyserial(text: &str) -> Result<Ping> {
    #[derive(Deserialize)]
    struct Py {
        count: u32,
        answered: u32,
        elapsed_s: f64,
        min_ms: Option<f64>,
        p50_ms: Option<f64>,
        p99_ms: Option<f64>,
        max_ms: Option<f64>,
        loop_user_s: f64,
        loop_sys_s: f64,
    }
    let p: Py =
        serde_json::from_str(text.trim()).context("pyserial_ping.py printed no JSON summary")?;
    Ok(Ping {
        sent: p.count,
        answered: p.answered,
        elapsed_s: p.elapsed_s,
        min_ms: p.min_ms,
        p50_ms: p.p50_ms,
        p99_ms: p.p99_ms,
        max_ms: p.max_ms,
        loop_cpu: Some((p.loop_user_s, p.loop_sys_s)),
    })
}

/// The version pinned for `package` in a requirements file.
pub fn pinned(requirements: &str, package: &str) -> Option<String> {
    requirements.lines().find_map(|l| {
        let (name, v) = l.split('#').next()?.split_once("==")?;
        (name.trim() == package).then(|| v.trim().to_string())
    })
}

/// The first field of /proc/loadavg.
pub fn load1(loadavg: &str) -> Option<f64> {
    loadavg.split_whitespace().next()?.parse().ok()
}

pub(super) fn read(path: String) -> Option<String> {
    std::fs::read_to_string(path).ok()
}

/// Builds the release `rover` once.
pub(super) fn rover(ctx: &mut Ctx) -> Result<PathBuf> {
    if let Some(r) = &ctx.rover {
        return Ok(r.clone());
    }
    proc::run(
        // With TLS: the network section's `tls://` row needs it.
        util::cargo().args([
            "build",
            "-q",
            "--release",
            "-p",
            "roverhat-cli",
            "--features",
            "tls",
        ]),
        Duration::from_secs(45 * 60),
    )?;
    let r = util::target_dir().join("release/rover");
    ctx.rover = Some(r.clone());
    Ok(r)
}

/// The floor client's binary (built by [`floor`]).
pub(super) fn floor_bin() -> PathBuf {
    util::target_dir().join("release/examples").join(FLOOR)
}

/// Builds the floor client.
pub(super) fn floor() -> Result<()> {
    proc::build_example("roverhat-sim", FLOOR)
}

pub(super) fn venv_python() -> PathBuf {
    util::target_dir().join("bench-venv/bin/python")
}

/// The venv with the pinned pyserial, made when missing.
pub(super) fn make_peer() -> Result<Peer> {
    let requirements = std::fs::read_to_string(REQUIREMENTS)
        .with_context(|| format!("cannot read {REQUIREMENTS}"))?;
    let want = pinned(&requirements, "pyserial")
        .with_context(|| format!("{REQUIREMENTS} pins no pyserial version"))?;
    let python = venv_python();
    let minute = Duration::from_secs(60);
    let has = |python: &Path| {
        proc::capture(
            Command::new(python).args([
                "-c",
                &format!("import serial, sys; sys.exit(serial.__version__ != '{want}')"),
            ]),
            minute,
        )
        .is_ok_and(|c| c.status.success())
    };
    if !has(&python) {
        let venv_ok = util::have("python3")
            && proc::capture(
                Command::new("python3").args(["-c", "import venv, ensurepip"]),
                minute,
            )
            .is_ok_and(|c| c.status.success());
        if !venv_ok {
            util::apt_install(&["python3", "python3-venv"])
                .context("python3 with venv is needed for the pyserial peer")?;
        }
        let dir = util::target_dir().join("bench-venv");
        if dir.exists() {
            std::fs::remove_dir_all(&dir)
                .with_context(|| format!("cannot remove {}", dir.display()))?;
        }
        proc::run(
            Command::new("python3").arg("-m").arg("venv").arg(&dir),
            5 * minute,
        )
        .context("python3 -m venv failed")?;
        proc::run(
            Command::new(dir.join("bin/pip")).args([
                "install",
                "-q",
                "--disable-pip-version-check",
                "-r",
                REQUIREMENTS,
            ]),
            10 * minute,
        )
        .with_context(|| format!("pip install -r {REQUIREMENTS} failed"))?;
        if !has(&python) {
            bail!("the venv has no pyserial {want} after pip install -r {REQUIREMENTS}");
        }
    }
    let v = proc::capture(Command::new(&python).arg("-V"), minute)?;
    let version = format!("{}{}", v.stdout.trim(), v.stderr.trim());
    Ok(Peer {
        python: version,
        pyserial: want,
    })
}

fn client_run(twin: &mut Twin, rover: &Path, client: Client, round: u32, n: u32) -> Result<Run> {
    let mut cmd = match client {
        Client::Sdk => {
            let mut c = Command::new(rover);
            c.arg("--port")
                .arg(&twin.pty)
                .args(["ping", "--count", &n.to_string(), "--json"]);
            c
        }
        Client::Floor | Client::FloorVmin => {
            let mut c = Command::new(floor_bin());
            c.arg(&twin.pty).args(["--count", &n.to_string(), "--wait"]);
            c.arg(if client == Client::Floor {
                "poll"
            } else {
                "vmin"
            });
            c
        }
        Client::Pyserial | Client::Python => {
            let script = if client == Client::Python {
                PYTHON
            } else {
                PEER
            };
            let mut c = Command::new(venv_python());
            c.arg(script)
                .arg(&twin.pty)
                .args(["--count", &n.to_string()]);
            c
        }
    };
    // At most 100 ms a command (the clients give up on an answer after
    // 50 ms), plus start-up.
    let limit = Duration::from_secs(30) + Duration::from_millis(100) * n;
    let (twin0, pre0) = (twin.cpu_s(), twin.preempted());
    let (u0, s0) = proc::children_cpu();
    let c = proc::capture(&mut cmd, limit)?;
    let (u1, s1) = proc::children_cpu();
    let (twin1, pre1) = (twin.cpu_s(), twin.preempted());
    let parsed = match client {
        // The floor prints `rover ping --json`'s fields.
        Client::Sdk | Client::Floor | Client::FloorVmin => parse_sdk(&c.stdout),
        Client::Pyserial | Client::Python => parse_pyserial(&c.stdout),
    };
    let p = match parsed {
        Ok(p) => p,
        Err(e) => {
            twin.check_alive()?;
            return Err(e.context(format!(
                "{} exited {}: {}",
                util::show(&cmd),
                c.status,
                c.stderr.trim()
            )));
        }
    };
    Ok(Run {
        client,
        round,
        sent: p.sent,
        answered: p.answered,
        elapsed_s: p.elapsed_s,
        min_ms: p.min_ms,
        p50_ms: p.p50_ms,
        p99_ms: p.p99_ms,
        max_ms: p.max_ms,
        user_s: u1 - u0,
        sys_s: s1 - s0,
        loop_user_s: p.loop_cpu.map(|c| c.0),
        loop_sys_s: p.loop_cpu.map(|c| c.1),
        twin_cpu_s: twin1 - twin0,
        twin_preempted: pre1.saturating_sub(pre0),
        load1: read("/proc/loadavg".into()).as_deref().and_then(load1),
    })
}

/// Measures one setting.
pub fn measure(ctx: &mut Ctx, setting: Setting) -> Result<Measured<Set>> {
    let (count, rounds, baud, name) = match (setting, ctx.quick) {
        (Setting::Paced, false) => (1500, 3, Some(super::wire::BAUD), "paced"),
        (Setting::Paced, true) => (200, 1, Some(super::wire::BAUD), "paced"),
        (Setting::Unpaced, false) => (10_000, 5, None, "unpaced"),
        (Setting::Unpaced, true) => (1000, 1, None, "unpaced"),
    };
    let rover = rover(ctx)?;
    if ctx.peer.is_none() {
        ctx.peer = Some(ctx.need(make_peer())?);
    }
    let (peer, peer_missing) = match ctx.peer.clone() {
        Some(Ok(p)) => (Some(p), None),
        Some(Err(why)) => (None, Some(why)),
        None => (None, None),
    };
    let mut clients = vec![Client::Sdk];
    if peer.is_some() {
        clients.push(Client::Pyserial);
    }
    if setting == Setting::Unpaced {
        floor()?;
        clients.extend([Client::Floor, Client::FloorVmin]);
    }
    let runs = rounds_of(ctx, &rover, baud, name, &clients, count, rounds)?;
    Ok(Measured::Measured(Set {
        baud,
        count,
        rounds,
        peer,
        peer_missing,
        runs,
    }))
}

/// Starts the twin, runs a start-up run of each client, then the rounds,
/// clients taking turns.
pub(super) fn rounds_of(
    ctx: &Ctx,
    rover: &Path,
    baud: Option<u32>,
    name: &str,
    clients: &[Client],
    count: u32,
    rounds: u32,
) -> Result<Vec<Run>> {
    let mut twin = Twin::start(rover, baud, &ctx.work, name)?;
    let mut runs = Vec::new();
    for &c in clients {
        eprintln!("bench: {name}: {c:?} start-up run");
        runs.push(client_run(&mut twin, rover, c, 0, 1)?);
    }
    for round in 1..=rounds {
        for &c in clients {
            eprintln!("bench: {name}: {c:?} round {round}, {count} commands");
            runs.push(client_run(&mut twin, rover, c, round, count)?);
        }
    }
    drop(twin);
    Ok(runs)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    #[test]
    fn sdk_ping_json() {
        let out = r#"{"answered":1500,"commands_per_s":170.4,"elapsed_ms":8801.2,"link":"/tmp/p","lost":0,"max_ms":38.513,"min_ms":5.78,"p50_ms":5.819,"p99_ms":6.376,"sent":1500,"wire_baud":115200,"wire_limit":"x","wire_limit_per_s":174.5}"#;
        let p = parse_sdk(&format!("{out}\n")).unwrap();
        assert_eq!((p.sent, p.answered), (1500, 1500));
        assert!((p.elapsed_s - 8.8012).abs() < 1e-12);
        assert_eq!(p.p99_ms, Some(6.376));
        assert_eq!(p.loop_cpu, None);
        // Every answer lost: no times, still a summary.
        let p = parse_sdk(r#"{"sent":3,"answered":0,"elapsed_ms":150.0,"min_ms":null,"p50_ms":null,"p99_ms":null,"max_ms":null}"#).unwrap();
        assert_eq!((p.answered, p.min_ms), (0, None));
        assert!(parse_sdk("error: no such port").is_err());
        assert!(parse_sdk("").is_err());
    }

    #[test]
    fn pyserial_ping_json() {
        let out = r#"{"client": "pyserial 3.5", "port": "/tmp/p", "count": 1500, "answered": 1499, "lost": 1, "elapsed_s": 8.792, "commands_per_s": 170.5, "min_ms": 5.793, "p50_ms": 5.828, "p99_ms": 6.175, "max_ms": 10.253, "loop_user_s": 0.349, "loop_sys_s": 0.281}"#;
        let p = parse_pyserial(out).unwrap();
        assert_eq!((p.sent, p.answered), (1500, 1499));
        assert_eq!(p.loop_cpu, Some((0.349, 0.281)));
        assert!(parse_pyserial(r#"{"count": 1}"#).is_err());
    }

    #[test]
    fn loadavg_and_requirements() {
        assert_eq!(load1("0.91 1.00 1.22 2/300 4242\n"), Some(0.91));
        assert_eq!(load1(""), None);
        assert_eq!(
            pinned(
                "# the peer\npyserial==3.5  # pinned\nother==1\n",
                "pyserial"
            )
            .as_deref(),
            Some("3.5")
        );
        assert_eq!(pinned("pyserial>=3", "pyserial"), None);
    }

    pub fn run(client: Client, round: u32, sent: u32, elapsed: f64, p50: f64, cpu: f64) -> Run {
        Run {
            client,
            round,
            sent,
            answered: sent,
            elapsed_s: elapsed,
            min_ms: Some(p50 - 0.05),
            p50_ms: Some(p50),
            p99_ms: Some(p50 + 0.5),
            max_ms: Some(p50 + 3.0),
            user_s: cpu / 2.0,
            sys_s: cpu / 2.0,
            loop_user_s: (client == Client::Pyserial).then_some(cpu / 4.0),
            loop_sys_s: (client == Client::Pyserial).then_some(cpu / 4.0),
            twin_cpu_s: elapsed * 0.98,
            twin_preempted: 100,
            load1: Some(1.0 + f64::from(round) / 10.0),
        }
    }

    /// A paced set of two rounds a client, the figures chosen so that the
    /// derived CPU figures are round numbers.
    pub fn paced() -> Set {
        Set {
            baud: Some(115_200),
            count: 1001,
            rounds: 2,
            peer: Some(Peer {
                python: "Python 3.11.7".into(),
                pyserial: "3.5".into(),
            }),
            peer_missing: None,
            runs: vec![
                run(Client::Sdk, 0, 1, 0.006, 5.8, 0.004),
                run(Client::Pyserial, 0, 1, 0.006, 5.9, 0.030),
                run(Client::Sdk, 1, 1001, 5.8, 5.82, 0.204),
                run(Client::Pyserial, 1, 1001, 5.8, 5.83, 0.430),
                run(Client::Sdk, 2, 1001, 6.0, 5.84, 0.204),
                run(Client::Pyserial, 2, 1001, 6.0, 5.85, 0.430),
            ],
        }
    }

    #[test]
    fn stats_pool_the_rounds() {
        let set = paced();
        let s = set.stats(Client::Sdk).unwrap();
        assert_eq!((s.rounds, s.sent, s.answered), (2, 2002, 2002));
        assert!((s.rate - 2002.0 / 11.8).abs() < 1e-9);
        // (0.408 - 2 x 0.004) / (2002 - 2) = 200 µs.
        assert!((s.cpu_us.unwrap() - 200.0).abs() < 1e-9);
        assert!((s.startup_ms.unwrap() - 4.0).abs() < 1e-9);
        assert!((s.twin_per_s - 0.98).abs() < 1e-9);
        assert_eq!(s.preempted, 200);
        assert!((s.med_p50.unwrap() - 5.83).abs() < 1e-9);
        assert!((s.med_min.unwrap() - 5.78).abs() < 1e-9);
        let p = set.stats(Client::Pyserial).unwrap();
        assert!((p.cpu_us.unwrap() - 400.0).abs() < 1e-9);
        assert_eq!(set.load_range(), Some((1.1, 1.2)));
        let mut sdk_only = set.clone();
        sdk_only.runs.retain(|r| r.client == Client::Sdk);
        assert_eq!(sdk_only.stats(Client::Pyserial), None);
    }

    #[test]
    fn medians() {
        assert_eq!(median(vec![]), None);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }
}
