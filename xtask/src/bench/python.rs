//! The `roverhat` Python package (`bench/python_ping.py`) beside the
//! pyserial peer (`bench/pyserial_ping.py`), both against one paced twin
//! (`rover sim --baud 115200 --pty-link`), rounds taking turns.
//!
//! The package is built into the bench's venv (the pyserial peer's, from
//! `bench/requirements.txt`) with `pip install .` from the repository root:
//! maturin from PyPI compiles the extension (`pyproject.toml`), into this
//! run's cargo target directory.

use super::link::{self, Client, Set, PEER, PYTHON, REQUIREMENTS};
use super::md::{self, f, opt, Table, SHOWN_ROVER};
use super::{proc, wire, Ctx, Measured};
use crate::util;
use anyhow::{Context, Result};
use std::process::Command;
use std::time::Duration;

/// The section's heading.
pub const TITLE: &str = "roverhat Python package";

/// `pip install .` into the bench's venv (the build is incremental; pip
/// replaces an installed copy), then checks that it imports.
fn install() -> Result<()> {
    let pip = util::target_dir().join("bench-venv/bin/pip");
    let mut cmd = Command::new(pip);
    cmd.args(["install", "-q", "--disable-pip-version-check", "."])
        .env("CARGO_TARGET_DIR", util::target_dir())
        .current_dir(util::root());
    eprintln!("$ {}", util::show(&cmd));
    proc::run(&mut cmd, Duration::from_secs(45 * 60))
        .context("pip install . failed (maturin builds the package from PyPI)")?;
    proc::run(
        Command::new(link::venv_python()).args(["-c", "import roverhat"]),
        Duration::from_secs(60),
    )
    .context("the venv cannot import roverhat after pip install .")
}

/// The venv's pyserial, then the package.
fn prepare() -> Result<link::Peer> {
    let peer = link::make_peer()?;
    install()?;
    Ok(peer)
}

/// Measures both clients on one paced twin.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Set>> {
    let (count, rounds) = if ctx.quick { (200, 1) } else { (1500, 3) };
    let peer = match ctx.need(prepare())? {
        Ok(p) => p,
        Err(why) => return Ok(Measured::NotMeasured { why }),
    };
    let rover = link::rover(ctx)?;
    let baud = Some(wire::BAUD);
    let runs = link::rounds_of(
        ctx,
        &rover,
        baud,
        "python",
        &[Client::Pyserial, Client::Python],
        count,
        rounds,
    )?;
    Ok(Measured::Measured(Set {
        baud,
        count,
        rounds,
        peer: Some(peer),
        peer_missing: None,
        runs,
    }))
}

fn ratio(a: Option<f64>, b: Option<f64>) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b != 0.0 => f(a / b, 2),
        _ => String::new(),
    }
}

/// The commands that reproduce the section.
pub fn commands(set: &Set) -> Vec<String> {
    let n = set.count;
    let baud = set.baud.unwrap_or(wire::BAUD);
    vec![
        "cargo build --release -p roverhat-cli".into(),
        format!("python3 -m venv venv && venv/bin/pip install -r {REQUIREMENTS} ."),
        format!(
            "{SHOWN_ROVER} sim --baud {baud} --pty-link /tmp/rover-pty --nvm :memory: &"
        ),
        format!("time venv/bin/python {PYTHON} /tmp/rover-pty --count {n}   # user + sys: the client's CPU"),
        format!("time venv/bin/python {PEER} /tmp/rover-pty --count {n}"),
        "kill %1".into(),
    ]
}

/// The section's body.
pub fn render(set: &Set) -> String {
    let (Some(py), Some(ps)) = (set.stats(Client::Python), set.stats(Client::Pyserial)) else {
        return md::para("Not measured: a client did not run.");
    };
    let mut s = md::para(&format!(
        "`{PYTHON}` sends NOP through `roverhat.Rover.nop()` (the SDK's discipline, \
         in the package built with `pip install .`); `{PEER}` with pyserial alone, as \
         in the section on the peer. Both in one venv{}, against one paced twin, \
         clients taking turns; rounds: {}, commands a round: {}. CPU per command: the client \
         process's user + system time (`getrusage` of the waited child) less that of \
         a 1-command run, over the commands.",
        set.peer
            .as_ref()
            .map(|p| format!(" ({}, pyserial {})", p.python, p.pyserial))
            .unwrap_or_default(),
        set.rounds,
        set.count
    ));
    s.push_str(&md::commands(&commands(set)));
    let limit = wire::rate();
    let mut t = Table::new(&[
        &format!("figure at {} baud", set.baud.unwrap_or(wire::BAUD)),
        Client::Python.label(),
        Client::Pyserial.label(),
        "roverhat / pyserial",
    ]);
    t.row([
        "commands/s".to_string(),
        f(py.rate, 1),
        f(ps.rate, 1),
        ratio(Some(py.rate), Some(ps.rate)),
    ]);
    t.row([
        "fraction of the wire limit".to_string(),
        f(py.rate / limit, 3),
        f(ps.rate / limit, 3),
        String::new(),
    ]);
    t.row([
        "answered / sent".to_string(),
        format!("{} / {}", py.answered, py.sent),
        format!("{} / {}", ps.answered, ps.sent),
        String::new(),
    ]);
    t.row([
        "median round trip (median over rounds), ms".to_string(),
        opt(py.med_p50, 3),
        opt(ps.med_p50, 3),
        ratio(py.med_p50, ps.med_p50),
    ]);
    t.row([
        "p99 round trip (median over rounds), ms".to_string(),
        opt(py.med_p99, 3),
        opt(ps.med_p99, 3),
        ratio(py.med_p99, ps.med_p99),
    ]);
    t.row([
        "CPU per command, µs".to_string(),
        opt(py.cpu_us, 1),
        opt(ps.cpu_us, 1),
        ratio(py.cpu_us, ps.cpu_us),
    ]);
    t.row([
        "CPU of a 1-command run (start-up), ms".to_string(),
        opt(py.startup_ms, 1),
        opt(ps.startup_ms, 1),
        ratio(py.startup_ms, ps.startup_ms),
    ]);
    s.push_str(&t.render());
    s
}
