//! System calls per command of each client (`strace -f -c`), over the
//! paced twin (bytes one at a time, as a UART at 115200 baud sends them)
//! and the unpaced one (every byte at once, as from a UART's FIFO).
//!
//! Each client runs N commands under `strace -f -c -o FILE`, and once with
//! one command; the difference of the two totals over N - 1 is what a
//! command costs, start-up (the Python interpreter's included) cancelled.

use super::link::{self, Client};
use super::md::{self, f, Table};
use super::twin::Twin;
use super::{Ctx, Measured};
use crate::util;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// The section's heading.
pub const TITLE: &str = "System calls per command";

/// One client on one link.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Count {
    /// The client.
    pub client: Client,
    /// The twin's baud rate, `None` unpaced.
    pub baud: Option<u32>,
    /// Commands of the long run.
    pub count: u32,
    /// Answers in the long run (under strace).
    pub answered: u32,
    /// System calls per command, all kinds.
    pub per_command: f64,
    /// Per command, by system call (those above 0.05).
    pub by_call: Vec<(String, f64)>,
}

/// The figures.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// `strace -V`, first line.
    pub strace: String,
    /// Every client on every link.
    pub counts: Vec<Count>,
}

/// The calls of a `strace -c` summary, by name (the `total` line left out).
pub fn parse_summary(text: &str) -> BTreeMap<String, u64> {
    let mut calls = BTreeMap::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        // % time, seconds, usecs/call, calls, [errors], syscall
        if f.len() < 5 || f[0].starts_with('%') || f[0].starts_with('-') {
            continue;
        }
        let (Some(name), Ok(n)) = (f.last(), f[3].parse::<u64>()) else {
            continue;
        };
        if *name != "total" && f[0].parse::<f64>().is_ok() {
            calls.insert((*name).to_string(), n);
        }
    }
    calls
}

fn strace() -> Result<String> {
    if !util::have("strace") {
        util::apt_install(&["strace"]).context("strace is needed")?;
    }
    let v = util::output(Command::new("strace").arg("-V"))?;
    Ok(v.lines().next().unwrap_or_default().trim().to_string())
}

/// Runs `client` for `n` commands under strace; the calls by name and
/// the answers.
fn traced(
    twin: &Twin,
    rover: &Path,
    client: Client,
    n: u32,
    out: &Path,
) -> Result<(BTreeMap<String, u64>, u32)> {
    let mut cmd = Command::new("strace");
    cmd.args(["-f", "-c", "-o"]).arg(out);
    match client {
        Client::Sdk => {
            cmd.arg(rover).arg("--port").arg(&twin.pty).args([
                "ping",
                "--count",
                &n.to_string(),
                "--json",
            ]);
        }
        Client::Floor | Client::FloorVmin => {
            cmd.arg(link::floor_bin())
                .arg(&twin.pty)
                .args(["--count", &n.to_string(), "--wait"])
                .arg(if client == Client::Floor {
                    "poll"
                } else {
                    "vmin"
                });
        }
        Client::Pyserial | Client::Python => {
            cmd.arg(link::venv_python())
                .arg(link::PEER)
                .arg(&twin.pty)
                .args(["--count", &n.to_string()]);
        }
    }
    let limit = Duration::from_secs(60) + Duration::from_millis(100) * n;
    let c = super::proc::capture(&mut cmd, limit)?;
    let answered = match client {
        Client::Sdk | Client::Floor | Client::FloorVmin => link::parse_sdk(&c.stdout),
        Client::Pyserial | Client::Python => link::parse_pyserial(&c.stdout),
    }
    .map(|p| p.answered)
    .with_context(|| {
        format!(
            "{} exited {}: {}",
            util::show(&cmd),
            c.status,
            c.stderr.trim()
        )
    })?;
    let text =
        std::fs::read_to_string(out).with_context(|| format!("cannot read {}", out.display()))?;
    Ok((parse_summary(&text), answered))
}

/// Per command: the long run's calls less the one-command run's, over
/// the commands after the first.
pub fn per_command(
    long: &BTreeMap<String, u64>,
    one: &BTreeMap<String, u64>,
    n: u32,
) -> (f64, Vec<(String, f64)>) {
    let d = f64::from(n.saturating_sub(1).max(1));
    let mut by: Vec<(String, f64)> = long
        .iter()
        .map(|(k, &v)| {
            let base = one.get(k).copied().unwrap_or(0);
            (k.clone(), (v as f64 - base as f64) / d)
        })
        .filter(|(_, v)| *v > 0.05)
        .collect();
    by.sort_by(|a, b| b.1.total_cmp(&a.1));
    let total = long.values().sum::<u64>() as f64 - one.values().sum::<u64>() as f64;
    (total / d, by)
}

/// Measures the section.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    let strace = match ctx.need(strace())? {
        Ok(s) => s,
        Err(why) => return Ok(Measured::NotMeasured { why }),
    };
    let rover = link::rover(ctx)?;
    let peer = ctx.need(link::make_peer())?;
    let mut clients = vec![Client::Sdk];
    if peer.is_ok() {
        clients.push(Client::Pyserial);
    }
    let n_paced = if ctx.quick { 100 } else { 500 };
    let n_unpaced = if ctx.quick { 500 } else { 3000 };
    let mut counts = Vec::new();
    for (baud, n, name) in [
        (Some(super::wire::BAUD), n_paced, "syscalls-paced"),
        (None, n_unpaced, "syscalls-unpaced"),
    ] {
        let mut these = clients.clone();
        if baud.is_none() {
            // The floor beside them: the calls a request/response needs.
            link::floor()?;
            these.extend([Client::Floor, Client::FloorVmin]);
        }
        let twin = Twin::start(&rover, baud, &ctx.work, name)?;
        for &c in &these {
            eprintln!("bench: {name}: {c:?} under strace, {n} commands");
            let out = ctx.work.join(format!("{name}-{c:?}.strace"));
            let (one, _) = traced(&twin, &rover, c, 1, &out)?;
            let (long, answered) = traced(&twin, &rover, c, n, &out)?;
            if long.is_empty() {
                bail!("strace counted nothing for {c:?}");
            }
            let (per, by_call) = per_command(&long, &one, n);
            counts.push(Count {
                client: c,
                baud,
                count: n,
                answered,
                per_command: per,
                by_call,
            });
        }
        drop(twin);
    }
    Ok(Measured::Measured(Figures { strace, counts }))
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(&format!(
        "System calls of each client per NOP, counted by `strace -f -c` ({}): a run of N \
         commands less a run of one, over N - 1, so start-up cancels out. Paced: the twin \
         sends its answer a byte at a time at 115200 baud, as a UART does; unpaced: all at \
         once, as a UART's FIFO hands over a burst. strace slows every call, so the round \
         trips of these runs are not the figures of the other sections.",
        fig.strace
    ));
    s.push_str(&md::commands(&[
        "strace -f -c -o sdk.strace \"${CARGO_TARGET_DIR:-target}\"/release/rover --port /tmp/rover-pty ping --count 500 --json",
        "strace -f -c -o py.strace venv/bin/python bench/pyserial_ping.py /tmp/rover-pty --count 500",
        "strace -f -c -o floor.strace \"${CARGO_TARGET_DIR:-target}\"/release/examples/floor_ping /tmp/rover-pty --count 3000   # unpaced",
    ]));
    let mut t = Table::new(&[
        "client",
        "twin",
        "commands (answered)",
        "system calls per command",
        "of which",
    ]);
    for c in &fig.counts {
        let link = match c.baud {
            Some(b) => format!("paced, {b} baud"),
            None => "unpaced".to_string(),
        };
        let of: Vec<String> = c
            .by_call
            .iter()
            .take(6)
            .map(|(k, v)| format!("{k} {}", f(*v, 1)))
            .collect();
        t.row([
            c.client.label().to_string(),
            link,
            format!("{} ({})", c.count, c.answered),
            f(c.per_command, 1),
            of.join(", "),
        ]);
    }
    s.push_str(&t.render());
    for baud in [Some(super::wire::BAUD), None] {
        let get = |cl: Client| {
            fig.counts
                .iter()
                .find(|c| c.client == cl && c.baud == baud)
                .map(|c| c.per_command)
        };
        if let (Some(sdk), Some(py)) = (get(Client::Sdk), get(Client::Pyserial)) {
            if py > 0.0 {
                s.push_str(&md::para(&format!(
                    "{}: the SDK makes {} of pyserial's system calls a command.",
                    if baud.is_some() { "Paced" } else { "Unpaced" },
                    f(sdk / py, 2)
                )));
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const SUMMARY: &str = "\
% time     seconds  usecs/call     calls    errors syscall
------ ----------- ----------- --------- --------- ----------------
 50.00    0.000500           5       100           read
 30.00    0.000300           3       100        12 ppoll
 20.00    0.000200           2        10           write
------ ----------- ----------- --------- --------- ----------------
100.00    0.001000           4       210        12 total
";

    #[test]
    fn summary_lines_by_name() {
        let m = parse_summary(SUMMARY);
        assert_eq!(m.len(), 3);
        assert_eq!(m["read"], 100);
        assert_eq!(m["ppoll"], 100);
        assert_eq!(m["write"], 10);
    }

    #[test]
    fn per_command_cancels_start_up() {
        let long = parse_summary(SUMMARY);
        let mut one = BTreeMap::new();
        one.insert("read".to_string(), 1);
        one.insert("write".to_string(), 1);
        one.insert("ppoll".to_string(), 1);
        let (per, by) = per_command(&long, &one, 100);
        assert!((per - (210.0 - 3.0) / 99.0).abs() < 1e-9);
        let read = by.iter().find(|(k, _)| k == "read").unwrap();
        assert!((read.1 - 1.0).abs() < 1e-9);
        let write = by.iter().find(|(k, _)| k == "write").unwrap();
        assert!((write.1 - 9.0 / 99.0).abs() < 1e-9);
    }
}
