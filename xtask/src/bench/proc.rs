//! Children of the bench: every one runs under a time limit, and every one
//! still running is stopped when the task is interrupted (SIGINT, SIGTERM,
//! SIGHUP) or returns.

use crate::util;
use anyhow::{bail, Context, Result};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::io::Read;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::Duration;
use wait_timeout::ChildExt;

/// Pids of the children not yet waited for.
static LIVE: Mutex<Vec<u32>> = Mutex::new(Vec::new());
/// Set once a signal has asked the task to stop.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Once the task is interrupted, the child that just ended was stopped by
/// the signal handler, which is about to exit the process: wait for that
/// instead of reporting the child's end as a failure.
pub fn yield_to_interrupt() {
    while INTERRUPTED.load(Ordering::SeqCst) {
        std::thread::park();
    }
}

/// A child's pid on the list of those to stop on interrupt, for as long
/// as this lives.
#[derive(Debug)]
pub struct Live(u32);

impl Live {
    /// Puts `pid` on the list.
    pub fn new(pid: u32) -> Self {
        if let Ok(mut v) = LIVE.lock() {
            v.push(pid);
        }
        Self(pid)
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Ok(mut v) = LIVE.lock() {
            v.retain(|&p| p != self.0);
        }
    }
}

/// Sends `sig` to `pid`, ignoring a process already gone.
pub fn signal(pid: u32, sig: Signal) {
    if let Ok(pid) = i32::try_from(pid) {
        let _ = kill(Pid::from_raw(pid), sig);
    }
}

/// On SIGINT, SIGTERM or SIGHUP: stop every child on the list (SIGTERM,
/// then SIGKILL for those that linger) and exit with 128 + the signal.
pub fn stop_children_on_interrupt() -> Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
        .context("cannot install the signal handlers")?;
    std::thread::spawn(move || {
        if let Some(sig) = signals.forever().next() {
            INTERRUPTED.store(true, Ordering::SeqCst);
            let pids: Vec<u32> = LIVE.lock().map(|v| v.clone()).unwrap_or_default();
            eprintln!(
                "bench: interrupted, stopping {} child process(es)",
                pids.len()
            );
            for &p in &pids {
                signal(p, Signal::SIGTERM);
            }
            std::thread::sleep(Duration::from_millis(500));
            for &p in &pids {
                signal(p, Signal::SIGKILL);
            }
            std::process::exit(128 + sig);
        }
    });
    Ok(())
}

/// What a finished child printed.
#[derive(Debug)]
pub struct Captured {
    /// How it exited.
    pub status: ExitStatus,
    /// Its standard output.
    pub stdout: String,
    /// Its standard error (empty when it went to the terminal).
    pub stderr: String,
}

fn reader(pipe: Option<impl Read + Send + 'static>) -> Option<JoinHandle<Vec<u8>>> {
    pipe.map(|mut p| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = p.read_to_end(&mut buf);
            buf
        })
    })
}

fn joined(h: Option<JoinHandle<Vec<u8>>>) -> String {
    h.and_then(|h| h.join().ok())
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default()
}

/// Waits for `child` at most `limit`; kills it when the limit passes.
pub fn wait_limited(child: &mut Child, limit: Duration, what: &str) -> Result<ExitStatus> {
    match child
        .wait_timeout(limit)
        .with_context(|| format!("cannot wait for {what}"))?
    {
        Some(status) => Ok(status),
        None => {
            let _ = child.kill();
            let _ = child.wait();
            bail!(
                "{what} did not finish within {} s and was stopped",
                limit.as_secs()
            )
        }
    }
}

fn spawn_wait(cmd: &mut Command, limit: Duration, stdout: bool, stderr: bool) -> Result<Captured> {
    let shown = util::show(cmd);
    eprintln!("$ {shown}");
    cmd.stdin(Stdio::null());
    if stdout {
        cmd.stdout(Stdio::piped());
    }
    if stderr {
        cmd.stderr(Stdio::piped());
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("cannot start {shown}"))?;
    let live = Live::new(child.id());
    let out = reader(child.stdout.take());
    let err = reader(child.stderr.take());
    // On a time-out the readers are left behind: a grandchild may still
    // hold the pipes open.
    let status = wait_limited(&mut child, limit, &shown);
    yield_to_interrupt();
    let status = status?;
    drop(live);
    Ok(Captured {
        status,
        stdout: joined(out),
        stderr: joined(err),
    })
}

/// Runs a command with the terminal as its output; fails unless it exits 0
/// within `limit`.
pub fn run(cmd: &mut Command, limit: Duration) -> Result<()> {
    let c = spawn_wait(cmd, limit, false, false)?;
    if !c.status.success() {
        bail!("{} failed ({})", util::show(cmd), c.status);
    }
    Ok(())
}

/// Runs a command and returns its standard output (its errors go to the
/// terminal); fails unless it exits 0 within `limit`.
pub fn output(cmd: &mut Command, limit: Duration) -> Result<String> {
    let c = spawn_wait(cmd, limit, true, false)?;
    if !c.status.success() {
        bail!("{} failed ({})", util::show(cmd), c.status);
    }
    Ok(c.stdout)
}

/// Runs a command, both outputs captured, whatever its exit status; fails
/// only when it cannot start or outlives `limit`.
pub fn capture(cmd: &mut Command, limit: Duration) -> Result<Captured> {
    spawn_wait(cmd, limit, true, true)
}

/// User and system CPU seconds of all children waited for so far.
pub fn children_cpu() -> (f64, f64) {
    use nix::sys::resource::{getrusage, UsageWho};
    let secs = |t: nix::sys::time::TimeVal| t.tv_sec() as f64 + t.tv_usec() as f64 / 1e6;
    match getrusage(UsageWho::RUSAGE_CHILDREN) {
        Ok(u) => (secs(u.user_time()), secs(u.system_time())),
        Err(_) => (0.0, 0.0),
    }
}

/// Builds one example of `package` in release; it lands in
/// `target/release/examples/`.
pub fn build_example(package: &str, name: &str) -> Result<()> {
    run(
        util::cargo().args(["build", "-q", "--release", "-p", package, "--example", name]),
        Duration::from_secs(45 * 60),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_that_outlives_its_limit_is_stopped() {
        let start = std::time::Instant::now();
        let err = capture(Command::new("sleep").arg("30"), Duration::from_millis(200)).unwrap_err();
        assert!(err.to_string().contains("did not finish"), "{err}");
        assert!(start.elapsed() < Duration::from_secs(10));
    }

    #[test]
    fn output_and_status_come_back() {
        let c = capture(
            Command::new("sh").args(["-c", "echo out; echo err >&2; exit 3"]),
            Duration::from_secs(10),
        )
        .unwrap();
        assert_eq!(c.stdout, "out\n");
        assert_eq!(c.stderr, "err\n");
        assert_eq!(c.status.code(), Some(3));
        assert!(output(&mut Command::new("false"), Duration::from_secs(10)).is_err());
    }

    #[test]
    fn children_cpu_grows_with_a_busy_child() {
        let (u0, s0) = children_cpu();
        run(
            Command::new("sh").args(["-c", "i=0; while [ $i -lt 200000 ]; do i=$((i+1)); done"]),
            Duration::from_secs(60),
        )
        .unwrap();
        let (u1, s1) = children_cpu();
        assert!(u1 + s1 > u0 + s0);
    }
}
