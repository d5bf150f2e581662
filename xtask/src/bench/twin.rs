//! `rover sim` in the background for the link sections, and what /proc
//! says of its CPU time. The guard stops the twin however the task ends
//! (its `Drop`; the interrupt handler of [`proc`] for signals).

use super::link::read;
use super::proc::{self, Live};
use crate::util;
use anyhow::{bail, Context, Result};
use nix::sys::signal::Signal;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The first field of /proc/PID/schedstat (ns on a CPU) as seconds, else
/// user + system ticks of /proc/PID/stat at 100 Hz.
pub fn cpu_s(schedstat: Option<&str>, stat: Option<&str>) -> Option<f64> {
    if let Some(ns) = schedstat
        .and_then(|s| s.split_whitespace().next())
        .and_then(|v| v.parse::<f64>().ok())
    {
        return Some(ns / 1e9);
    }
    // Fields after the command name, which is in parentheses.
    let rest = stat?.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
    // utime and stime are fields 14 and 15, 12 and 13 after the name.
    Some((ticks(11)? + ticks(12)?) / 100.0)
}

/// `nonvoluntary_ctxt_switches` of /proc/PID/status.
pub fn preempted(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("nonvoluntary_ctxt_switches:"))
        .and_then(|v| v.trim().parse().ok())
}

/// `rover sim` in the background on a pty; stopped when dropped.
#[derive(Debug)]
pub struct Twin {
    child: Child,
    _live: Live,
    /// The pty's symlink.
    pub pty: PathBuf,
    err: PathBuf,
}

impl Twin {
    /// Starts the twin and waits (at most 20 s) for its `pty-link:` line.
    pub fn start(rover: &Path, baud: Option<u32>, work: &Path, name: &str) -> Result<Self> {
        let pty = work.join(format!("{name}.pty"));
        let out = work.join(format!("{name}.sim.out"));
        let err = work.join(format!("{name}.sim.err"));
        let mut cmd = Command::new(rover);
        cmd.arg("sim");
        if let Some(b) = baud {
            cmd.args(["--baud", &b.to_string()]);
        }
        cmd.arg("--pty-link")
            .arg(&pty)
            .args(["--nvm", ":memory:"])
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&out)?)
            .stderr(std::fs::File::create(&err)?);
        eprintln!("$ {} &", util::show(&cmd));
        let child = cmd.spawn().context("cannot start rover sim")?;
        let live = Live::new(child.id());
        let mut twin = Self {
            child,
            _live: live,
            pty,
            err,
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let printed = std::fs::read_to_string(&out).unwrap_or_default();
            if printed.lines().any(|l| l.starts_with("pty-link: ")) {
                return Ok(twin);
            }
            if let Ok(Some(status)) = twin.child.try_wait() {
                proc::yield_to_interrupt();
                bail!("rover sim exited ({status}): {}", twin.stderr());
            }
            if Instant::now() > deadline {
                bail!(
                    "rover sim printed no pty-link line within 20 s: {}",
                    twin.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.err)
            .unwrap_or_default()
            .trim()
            .to_string()
    }

    /// Its CPU seconds so far.
    pub fn cpu_s(&self) -> f64 {
        let pid = self.child.id();
        cpu_s(
            read(format!("/proc/{pid}/schedstat")).as_deref(),
            read(format!("/proc/{pid}/stat")).as_deref(),
        )
        .unwrap_or(0.0)
    }

    /// Its involuntary context switches so far.
    pub fn preempted(&self) -> u64 {
        read(format!("/proc/{}/status", self.child.id()))
            .as_deref()
            .and_then(preempted)
            .unwrap_or(0)
    }

    /// Fails when the twin is no longer running.
    pub fn check_alive(&mut self) -> Result<()> {
        if let Ok(Some(status)) = self.child.try_wait() {
            bail!("rover sim exited ({status}): {}", self.stderr());
        }
        Ok(())
    }
}

impl Drop for Twin {
    fn drop(&mut self) {
        if let Ok(Some(_)) = self.child.try_wait() {
            return;
        }
        proc::signal(self.child.id(), Signal::SIGTERM);
        if proc::wait_limited(&mut self.child, Duration::from_secs(5), "rover sim").is_err() {
            eprintln!("bench: rover sim ignored SIGTERM and was killed");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_files() {
        assert_eq!(cpu_s(Some("8642900000 12345 678\n"), None), Some(8.6429));
        let stat = "4242 (rover sim) S 1 2 3 4 5 6 7 8 9 10 250 50 0 0 20 0 3 0";
        assert_eq!(cpu_s(Some("garbage"), Some(stat)), Some(3.0));
        assert_eq!(cpu_s(None, Some("4242 (x")), None);
        assert_eq!(
            preempted(
                "Name:\trover\nvoluntary_ctxt_switches:\t9\nnonvoluntary_ctxt_switches:\t568\n"
            ),
            Some(568)
        );
        assert_eq!(preempted("Name: x\n"), None);
    }
}
