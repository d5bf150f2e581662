//! `cargo xtask bench-network`: `rover ping` through serial-to-TCP bridges
//! on this machine, beside a plain Python socket client
//! (`bench/tcp_ping.py`), as `docs/network.md` sets them up.
//!
//! The paced twin (`rover sim --baud 115200 --pty-link`) stands in for the
//! board; each row puts a bridge in front of its pty on a free loopback
//! port: none (`rover --port` on the pty itself), socat as first started,
//! socat with `nodelay`, ser2net with a plain TCP accepter, ser2net with
//! the configuration `docs/network.md` documents, and the same behind
//! ser2net's TLS accepter (a self-signed certificate made with openssl;
//! `rover` built with the feature `tls`). Every client run gets a fresh
//! bridge (socat without `fork` serves one connection).
//!
//! Writes the figures to `target/bench/network.json` and prints them as a
//! Markdown table. Needs `socat`, `ser2net`, `openssl` and `python3`.

use crate::util;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Options of `cargo xtask bench-network`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// NOPs each client sends through each bridge.
    #[arg(long, default_value_t = 500)]
    pub count: u32,
    /// Use the debug build of `rover` (faster to build, slower twin).
    #[arg(long)]
    pub debug: bool,
    /// Measure this `rover` binary (an older build, say) instead of
    /// building one.
    #[arg(long, value_name = "PATH")]
    pub rover: Option<PathBuf>,
}

/// Commands a second a 115200-baud wire carries when each waits for its
/// answer (D23).
const WIRE_LIMIT_PER_S: f64 = 174.5;

/// A child process, killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(cmd: &mut Command) -> Result<Proc> {
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {}", util::show(cmd)))?;
    Ok(Proc(child))
}

fn wait_for(mut ready: impl FnMut() -> bool, what: &str) -> Result<()> {
    let give_up = Instant::now() + Duration::from_secs(10);
    while !ready() {
        if Instant::now() > give_up {
            bail!("{what} did not appear in 10 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

fn free_port() -> Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// Whether something listens on 127.0.0.1:`port` (read from /proc, so no
/// connection is opened).
fn listening(port: u16) -> bool {
    let want = format!("0100007F:{port:04X}");
    std::fs::read_to_string("/proc/net/tcp").is_ok_and(|t| {
        t.lines().any(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            f.get(1) == Some(&want.as_str()) && f.get(3) == Some(&"0A")
        })
    })
}

/// The bridges of the table.
#[derive(Debug, Clone, Copy)]
enum Bridge {
    None,
    SocatDefault,
    SocatNodelay,
    Ser2netDefault,
    Ser2netDocumented,
    Ser2netTls,
}

impl Bridge {
    const ALL: [Bridge; 6] = [
        Bridge::None,
        Bridge::SocatDefault,
        Bridge::SocatNodelay,
        Bridge::Ser2netDefault,
        Bridge::Ser2netDocumented,
        Bridge::Ser2netTls,
    ];

    fn name(self) -> &'static str {
        match self {
            Bridge::None => "none (`rover --port` on the pty)",
            Bridge::SocatDefault => "socat `TCP-LISTEN:P,reuseaddr FILE:PTY,raw,echo=0`",
            Bridge::SocatNodelay => "socat with `,nodelay`",
            Bridge::Ser2netDefault => {
                "ser2net `accepter: tcp,...`, `connector: serialdev,PTY,115200n81,local`"
            }
            Bridge::Ser2netDocumented => "ser2net, the configuration of docs/network.md",
            Bridge::Ser2netTls => "ser2net, the same behind its TLS accepter (`tls://`)",
        }
    }

    fn key(self) -> &'static str {
        match self {
            Bridge::None => "none",
            Bridge::SocatDefault => "socat_default",
            Bridge::SocatNodelay => "socat_nodelay",
            Bridge::Ser2netDefault => "ser2net_default",
            Bridge::Ser2netDocumented => "ser2net_documented",
            Bridge::Ser2netTls => "ser2net_tls",
        }
    }

    /// Starts the bridge in front of `pty` on `port`.
    fn start(self, pty: &Path, port: u16, dir: &Path) -> Result<Option<Proc>> {
        let proc = match self {
            Bridge::None => return Ok(None),
            Bridge::SocatDefault | Bridge::SocatNodelay => {
                let nodelay = if matches!(self, Bridge::SocatNodelay) {
                    ",nodelay"
                } else {
                    ""
                };
                spawn(
                    Command::new("socat")
                        .arg(format!(
                            "TCP-LISTEN:{port},bind=127.0.0.1,reuseaddr{nodelay}"
                        ))
                        .arg(format!("FILE:{},raw,echo=0", pty.display())),
                )?
            }
            Bridge::Ser2netDefault | Bridge::Ser2netDocumented | Bridge::Ser2netTls => {
                let yaml = match self {
                    Bridge::Ser2netDefault => format!(
                        "connection: &rover\n  accepter: tcp,127.0.0.1,{port}\n  \
                         connector: serialdev,{},115200n81,local\n",
                        pty.display()
                    ),
                    Bridge::Ser2netTls => documented_ser2net(pty, port)?.replace(
                        "accepter: tcp(nodelay),",
                        &format!(
                            "accepter: ssl(key={},cert={}),tcp(nodelay),",
                            dir.join("bridge.key").display(),
                            dir.join("bridge.crt").display()
                        ),
                    ),
                    _ => documented_ser2net(pty, port)?,
                };
                let config = dir.join(format!("ser2net-{port}.yaml"));
                std::fs::write(&config, yaml)?;
                spawn(
                    Command::new(ser2net())
                        .arg("-n")
                        .arg("-c")
                        .arg(&config)
                        .arg("-P")
                        .arg(dir.join(format!("ser2net-{port}.pid"))),
                )?
            }
        };
        wait_for(|| listening(port), self.name())?;
        Ok(Some(proc))
    }
}

/// `ser2net` from `PATH` or `/usr/sbin`.
fn ser2net() -> PathBuf {
    if util::have("ser2net") {
        PathBuf::from("ser2net")
    } else {
        PathBuf::from("/usr/sbin/ser2net")
    }
}

/// The ser2net configuration of `docs/network.md`, for `pty` on `port`.
fn documented_ser2net(pty: &Path, port: u16) -> Result<String> {
    let doc = std::fs::read_to_string(util::root().join("docs/network.md"))
        .context("cannot read docs/network.md")?;
    let body = doc
        .split_once("<!-- ser2net.yaml -->")
        .and_then(|(_, rest)| rest.split_once("```yaml\n"))
        .and_then(|(_, rest)| rest.split_once("```"))
        .map(|(body, _)| body)
        .context("docs/network.md has no ser2net.yaml block")?;
    Ok(body
        .replace("/dev/serial0", &pty.display().to_string())
        .replace("3333", &port.to_string()))
}

/// Runs a client that prints one JSON object.
fn client_json(cmd: &mut Command) -> Result<Value> {
    let out = cmd
        .stderr(Stdio::piped())
        .output()
        .with_context(|| format!("cannot start {}", util::show(cmd)))?;
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).with_context(|| {
        format!(
            "{} printed no JSON: {text} {}",
            util::show(cmd),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// The figures every client reports, by the same names.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(default)]
pub struct Ping {
    /// Answers a second.
    pub commands_per_s: Option<f64>,
    /// Median round trip, ms.
    pub p50_ms: Option<f64>,
    /// 99th percentile, ms.
    pub p99_ms: Option<f64>,
    /// Slowest, ms.
    pub max_ms: Option<f64>,
    /// Answers.
    pub answered: Option<u64>,
    /// Commands without an answer.
    pub lost: Option<u64>,
}

fn figures(v: &Value) -> Ping {
    Ping {
        commands_per_s: v["commands_per_s"].as_f64(),
        p50_ms: v["p50_ms"].as_f64(),
        p99_ms: v["p99_ms"].as_f64(),
        max_ms: v["max_ms"].as_f64(),
        answered: v["answered"].as_u64(),
        lost: v["lost"].as_u64(),
    }
}

/// One bridge's row.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Row {
    /// Its key (`socat_nodelay`, ...).
    pub bridge: String,
    /// What the table calls it.
    pub name: String,
    /// `rover ping`, unless the given build may lack TLS.
    pub rover: Option<Ping>,
    /// `bench/tcp_ping.py` (not on the bare pty).
    pub python: Option<Ping>,
}

/// The bridges' versions.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
pub struct Versions {
    /// `socat -V`.
    pub socat: Option<String>,
    /// `ser2net -v`.
    pub ser2net: Option<String>,
}

/// What one run measured (`target/bench/network.json`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Report {
    /// The command that gives the figures.
    pub command: String,
    /// `release`, `debug` or `given`.
    pub build: String,
    /// NOPs a client.
    pub count: u32,
    /// The D23 wire limit, commands/s.
    pub wire_limit_per_s: f64,
    /// Cores of the machine.
    pub cores: usize,
    /// Other work on the machine slows the paced twin and the bridges.
    pub load_average: Option<String>,
    /// The bridges' versions.
    pub versions: Versions,
    /// One row a bridge.
    pub rows: Vec<Row>,
}

fn cell(v: Option<&Ping>) -> String {
    let Some(v) = v else {
        return String::from("-");
    };
    let f = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.1}"));
    format!(
        "{}/s, p50 {} ms, p99 {} ms, {} lost",
        f(v.commands_per_s),
        f(v.p50_ms),
        f(v.p99_ms),
        v.lost.map_or("-".into(), |l| l.to_string())
    )
}

/// The tools the task needs, installed with apt (as root) when missing.
pub fn tools() -> Result<()> {
    let have_ser2net = || util::have("ser2net") || Path::new("/usr/sbin/ser2net").exists();
    if !["socat", "python3", "openssl"]
        .iter()
        .all(|t| util::have(t))
        || !have_ser2net()
    {
        util::apt_install(&["socat", "ser2net", "openssl", "python3"])
            .context("socat, ser2net, openssl and python3 are needed")?;
    }
    Ok(())
}

/// Runs the task.
pub fn run(args: &Args) -> Result<()> {
    tools()?;
    let report = measure(args, None)?;
    let path = util::target_dir().join("bench/network.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("wrote {}", path.display());
    print!("{}", markdown(&report));
    Ok(())
}

/// Measures every bridge. `built` is a `rover` built with the feature
/// `tls` (the release build of `cargo xtask bench`); without it, the task
/// builds one or takes `--rover`.
pub fn measure(args: &Args, built: Option<&Path>) -> Result<Report> {
    let profile = if args.debug { "debug" } else { "release" };
    let given = args.rover.is_some() && built.is_none();
    let rover = match (&args.rover, built) {
        (_, Some(path)) => path.to_path_buf(),
        (Some(path), None) => path.clone(),
        (None, None) => {
            let mut build = util::cargo();
            build.args([
                "build",
                "-p",
                "roverhat-cli",
                "--features",
                "tls",
                "--bin",
                "rover",
            ]);
            if !args.debug {
                build.arg("--release");
            }
            util::run(&mut build)?;
            util::target_dir().join(profile).join("rover")
        }
    };
    let python = util::root().join("bench/tcp_ping.py");

    let out_dir = util::target_dir().join("bench");
    let scratch = out_dir.join("network-run");
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch)?;
    let pty = scratch.join("pty");
    let _twin = spawn(
        Command::new(&rover)
            .args(["sim", "--baud", "115200", "--pty-link"])
            .arg(&pty),
    )?;
    wait_for(|| pty.exists(), "the twin's pty")?;
    let cert = scratch.join("bridge.crt");
    util::run(
        Command::new("openssl")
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
            .arg(scratch.join("bridge.key"))
            .arg("-out")
            .arg(&cert)
            .stderr(Stdio::null()),
    )?;

    let count = args.count.to_string();
    let mut rows = Vec::new();
    for bridge in Bridge::ALL {
        eprintln!("bench-network: {}", bridge.name());
        let port = free_port()?;
        let sdk = if matches!(bridge, Bridge::Ser2netTls) && given {
            // A given build may have no TLS.
            None
        } else {
            let _b = bridge.start(&pty, port, &scratch)?;
            let mut cmd = Command::new(&rover);
            match bridge {
                Bridge::None => cmd.arg("--port").arg(&pty),
                Bridge::Ser2netTls => cmd
                    .args(["--tcp", &format!("tls://127.0.0.1:{port}"), "--tls-ca"])
                    .arg(&cert),
                _ => cmd.args(["--tcp", &format!("127.0.0.1:{port}")]),
            };
            cmd.args(["--baud", "115200", "ping", "--count", &count, "--json"]);
            Some(figures(&client_json(&mut cmd)?))
        };
        let python_figures = match bridge {
            Bridge::None => None,
            _ => {
                let port = free_port()?;
                let _b = bridge.start(&pty, port, &scratch)?;
                let mut cmd = Command::new("python3");
                cmd.arg(&python)
                    .arg(format!("127.0.0.1:{port}"))
                    .args(["--count", &count]);
                if matches!(bridge, Bridge::Ser2netTls) {
                    cmd.arg("--tls-ca").arg(&cert);
                }
                Some(figures(&client_json(&mut cmd)?))
            }
        };
        rows.push(Row {
            bridge: bridge.key().into(),
            name: bridge.name().into(),
            rover: sdk,
            python: python_figures,
        });
    }
    let _ = std::fs::remove_dir_all(&scratch);

    let versions = Versions {
        socat: first_line(Command::new("socat").arg("-V"), "socat version"),
        ser2net: first_line(Command::new(ser2net()).arg("-v"), "ser2net version"),
    };
    std::fs::create_dir_all(&out_dir)?;
    Ok(Report {
        command: format!(
            "cargo xtask bench-network --count {}{}{}",
            args.count,
            if args.debug { " --debug" } else { "" },
            args.rover
                .as_ref()
                .filter(|_| given)
                .map_or(String::new(), |p| format!(" --rover {}", p.display()))
        ),
        build: if given { "given" } else { profile }.into(),
        count: args.count,
        wire_limit_per_s: WIRE_LIMIT_PER_S,
        cores: std::thread::available_parallelism().map_or(0, |n| n.get()),
        load_average: std::fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|l| l.split_whitespace().next().map(String::from)),
        versions,
        rows,
    })
}

fn first_line(cmd: &mut Command, containing: &str) -> Option<String> {
    let out = cmd.stderr(Stdio::piped()).output().ok()?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    text.lines()
        .find(|l| l.contains(containing))
        .map(|l| l.trim().to_string())
}

/// The figures as a Markdown table, one row a bridge.
pub fn markdown(report: &Report) -> String {
    let mut t = format!(
        "{} NOPs a client through each bridge in front of the paced twin \
         (`rover sim --baud 115200 --pty-link`), loopback, {} build, load average {}; \
         wire limit {} commands/s (D23).\n\n\
         | bridge | `rover ping` (SDK) | Python socket client |\n|---|---|---|\n",
        report.count,
        report.build,
        report.load_average.as_deref().unwrap_or("?"),
        report.wire_limit_per_s
    );
    for row in &report.rows {
        t.push_str(&format!(
            "| {} | {} | {} |\n",
            row.name,
            cell(row.rover.as_ref()),
            cell(row.python.as_ref())
        ));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_config_is_found_and_filled_in() {
        let yaml = documented_ser2net(Path::new("/tmp/x/pty"), 4242).unwrap();
        assert!(
            yaml.contains("serialdev,/tmp/x/pty,115200n81,local"),
            "{yaml}"
        );
        assert!(yaml.contains("127.0.0.1,4242"), "{yaml}");
        assert!(yaml.contains("nodelay") && yaml.contains("chardelay: false"));
    }

    #[test]
    fn table_cells() {
        let report = Report {
            command: "cargo xtask bench-network --count 10".into(),
            build: "release".into(),
            count: 10,
            wire_limit_per_s: 174.5,
            cores: 2,
            load_average: Some("0.50".into()),
            versions: Versions::default(),
            rows: vec![Row {
                bridge: "socat_default".into(),
                name: "socat".into(),
                rover: Some(figures(&serde_json::json!(
                    {"commands_per_s": 160.04, "p50_ms": 5.86, "p99_ms": 9.0, "lost": 0}
                ))),
                python: None,
            }],
        };
        let t = markdown(&report);
        assert!(
            t.contains("| socat | 160.0/s, p50 5.9 ms, p99 9.0 ms, 0 lost | - |"),
            "{t}"
        );
    }
}
