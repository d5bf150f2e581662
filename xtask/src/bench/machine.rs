//! The machine, toolchain and revision the figures were measured on.

use super::{md, proc};
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::process::Command;
use std::time::Duration;

/// Folders whose changes change the figures.
const MEASURED: &[&str] = &[
    "crates/protocol",
    "crates/firmware",
    "crates/sim",
    "crates/roverhat",
    "crates/rover",
    "bench",
    "xtask",
];

/// Facts about the machine.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// `date -u '+%Y-%m-%d %H:%M'` at the start.
    pub date_utc: String,
    /// CPUs available to the run.
    pub nproc: usize,
    /// `model name` from /proc/cpuinfo.
    pub cpu: String,
    /// `uname -sr`.
    pub kernel: String,
    /// `rustc -V`.
    pub rustc: String,
    /// `valgrind --version`, when installed at the start.
    pub valgrind: Option<String>,
    /// The three load averages of /proc/loadavg at the start.
    pub load_at_start: String,
    /// `git rev-parse --short HEAD`.
    pub git_revision: String,
    /// Measured folders with uncommitted changes.
    pub uncommitted: Vec<String>,
}

fn line_of(cmd: &mut Command) -> Option<String> {
    proc::capture(cmd, Duration::from_secs(30))
        .ok()
        .filter(|c| c.status.success())
        .map(|c| c.stdout.trim().to_string())
        .filter(|s| !s.is_empty())
}

/// Folders (two levels, `crates/sim`) of `git status --porcelain` lines.
pub fn changed_folders(porcelain: &str) -> Vec<String> {
    let mut v: Vec<String> = porcelain
        .lines()
        .filter_map(|l| l.get(3..))
        .map(|p| p.rsplit(" -> ").next().unwrap_or(p).trim_matches('"'))
        .map(|p| p.split('/').take(2).collect::<Vec<_>>().join("/"))
        .collect();
    v.sort();
    v.dedup();
    v
}

/// Reads the facts.
pub fn measure(_quick: bool) -> Result<Figures> {
    let unknown = || "unknown".to_string();
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(unknown);
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|t| t.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(unknown);
    let porcelain = proc::capture(
        Command::new("git")
            .args(["status", "--porcelain", "--"])
            .args(MEASURED),
        Duration::from_secs(30),
    )
    .map(|c| c.stdout)
    .unwrap_or_default();
    Ok(Figures {
        date_utc: line_of(Command::new("date").args(["-u", "+%Y-%m-%d %H:%M"]))
            .unwrap_or_else(unknown),
        nproc: std::thread::available_parallelism().map_or(1, usize::from),
        cpu,
        kernel: line_of(Command::new("uname").arg("-sr")).unwrap_or_else(unknown),
        rustc: line_of(Command::new("rustc").arg("-V")).unwrap_or_else(unknown),
        valgrind: line_of(Command::new("valgrind").arg("--version")),
        load_at_start: load,
        git_revision: line_of(Command::new("git").args(["rev-parse", "--short", "HEAD"]))
            .unwrap_or_else(unknown),
        uncommitted: changed_folders(&porcelain),
    })
}

/// The section.
pub fn render(m: &Figures, quick: bool) -> String {
    let mut s = md::heading("Machine");
    let mut rev = m.git_revision.clone();
    if !m.uncommitted.is_empty() {
        rev.push_str(&format!(
            " (with uncommitted changes in {})",
            m.uncommitted.join(" ")
        ));
    }
    let mode = if quick {
        "quick (`cargo xtask bench --quick`)"
    } else {
        "full (`cargo xtask bench`)"
    };
    let mut t = md::Table::aligned(&["fact", "value"], vec![md::Align::Left, md::Align::Left]);
    t.row(["date (UTC)", m.date_utc.as_str()])
        .row(["nproc".to_string(), m.nproc.to_string()])
        .row(["CPU", m.cpu.as_str()])
        .row(["kernel", m.kernel.as_str()])
        .row(["rustc", m.rustc.as_str()])
        .row(["valgrind", m.valgrind.as_deref().unwrap_or("not installed")])
        .row(["load average at start", m.load_at_start.as_str()])
        .row(["git revision", rev.as_str()])
        .row(["mode", mode]);
    s.push_str(&t.render());
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changed_folders_from_porcelain() {
        let p = " M crates/sim/src/serve.rs\n?? bench/new.py\nR  crates/sim/a.rs -> crates/rover/b.rs\n M crates/sim/Cargo.toml\n";
        assert_eq!(
            changed_folders(p),
            ["bench/new.py", "crates/rover", "crates/sim"]
        );
        assert!(changed_folders("").is_empty());
    }
}
