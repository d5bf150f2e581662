//! The firmware on an emulated microcontroller: `cargo xtask qemu` and
//! `cargo xtask qemu-test`.
//!
//! `boards/qemu-mps2-an386/` (a Cargo project of its own, like `fuzz/`)
//! builds the firmware core into a `thumbv7em-none-eabihf` image for QEMU's
//! `mps2-an386` board (Cortex-M4F). This module builds it, starts
//! `qemu-system-arm` with UART0 on a pseudo-terminal (linked at the path the
//! user gives, as `rover sim --pty-link` does) and UART1, the board's JSON
//! trace, in a file, and stops QEMU on SIGINT or SIGTERM.
//!
//! QEMU reads a pseudo-terminal only while a program has it open, and it
//! looks for one only once a second; a host that opens the link and writes
//! at once would wait for that second, and the answer the board sends
//! before QEMU notices is lost. So the task holds the terminal open itself
//! for as long as QEMU runs (it never reads from it): every `rover`
//! invocation then finds a link that is already live.

use crate::{footprint, util};
use anyhow::{bail, Context, Result};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// The board crate, relative to the repository root.
pub const BOARD_DIR: &str = "boards/qemu-mps2-an386";
const BOARD_BIN: &str = "roverhat-qemu-mps2-an386";
const QEMU: &str = "qemu-system-arm";
const MACHINE: &str = "mps2-an386";
const FLASH_BUDGET: u64 = 32 * 1024;
const RAM_BUDGET: u64 = 8 * 1024;

/// Options of `cargo xtask qemu`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Make UART0 (the board's protocol) reachable at this path, a symlink
    /// to QEMU's pseudo-terminal (replaced if it is a symlink already).
    #[arg(long, value_name = "PATH")]
    pub pty_link: PathBuf,
    /// Write UART1, the board's trace (JSON lines), to this file.
    #[arg(long, value_name = "PATH")]
    pub trace: Option<PathBuf>,
}

/// Options of `cargo xtask qemu-test`.
#[derive(clap::Args, Debug)]
pub struct TestArgs {
    /// Keep the trace of the run in this file (else a temporary one).
    #[arg(long, value_name = "PATH")]
    pub trace: Option<PathBuf>,
    /// More arguments for the test binary (after `--`), e.g. `--nocapture`.
    #[arg(last = true)]
    pub test_args: Vec<String>,
}

/// `cargo xtask qemu`: builds, starts, serves until a signal.
pub fn run(args: &Args) -> Result<()> {
    let elf = build()?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("cannot install the signal handlers")?;
    }
    let mut emu = Emulator::start(&elf, &args.pty_link, args.trace.as_deref())?;
    println!("pty: {}", emu.pty);
    println!("pty-link: {}", args.pty_link.display());
    if let Some(t) = &args.trace {
        println!("trace: {}", t.display());
    }
    println!(
        "QEMU {MACHINE} serving; try `cargo run -p roverhat-cli -- --port {} ping`; Ctrl-C stops",
        args.pty_link.display()
    );
    while !stop.load(Ordering::SeqCst) {
        if let Some(status) = emu.child.try_wait()? {
            // Ctrl-C in a terminal reaches QEMU too; only an exit without
            // a signal to us is a failure.
            if stop.load(Ordering::SeqCst) {
                break;
            }
            bail!("{QEMU} ended on its own ({status})");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(emu);
    eprintln!("QEMU stopped");
    Ok(())
}

/// `cargo xtask qemu-test`: builds, starts QEMU, runs the end-to-end suite
/// `crates/rover/tests/qemu.rs` against it with `ROVERHAT_QEMU=1`.
pub fn test(args: &TestArgs) -> Result<()> {
    let elf = build()?;
    let dir = util::target_dir().join("qemu-test");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let link = dir.join(format!("uart0-{}", std::process::id()));
    let trace = args
        .trace
        .clone()
        .unwrap_or_else(|| dir.join(format!("trace-{}.jsonl", std::process::id())));
    let _emu = Emulator::start(&elf, &link, Some(&trace))?;
    util::run(
        util::cargo()
            .args([
                "test",
                "-p",
                "roverhat-cli",
                "--test",
                "it",
                "--",
                "qemu::",
                "--test-threads=1",
            ])
            .args(&args.test_args)
            .env("ROVERHAT_QEMU", "1")
            .env("ROVERHAT_QEMU_PORT", &link)
            .env("ROVERHAT_QEMU_TRACE", &trace),
    )?;
    // The SDK's real-board test, with the emulated board as the board.
    util::run(
        util::cargo()
            .args([
                "test",
                "-p",
                "roverhat",
                "--test",
                "it",
                "--",
                "hardware::",
                "--test-threads=1",
            ])
            .env("ROVERHAT_TEST_PORT", &link),
    )
}

/// Builds the board's image (release) and returns its path.
pub fn build() -> Result<PathBuf> {
    build_with(util::run)
}

/// [`build`], the cargo command run by `run` (the bench runs it under a
/// time limit).
pub fn build_with(run: impl FnOnce(&mut Command) -> Result<()>) -> Result<PathBuf> {
    util::ensure_target(footprint::TARGET)?;
    let target_dir = util::target_dir().join("boards");
    // The board's own `.cargo/config.toml` (target, linker script) applies
    // only when cargo runs inside its directory.
    run(util::cargo()
        .current_dir(util::root().join(BOARD_DIR))
        .args(["build", "-q", "--release", "--locked", "--target-dir"])
        .arg(&target_dir))?;
    let elf = target_dir
        .join(footprint::TARGET)
        .join("release")
        .join(BOARD_BIN);
    if !elf.is_file() {
        bail!("{} was not built", elf.display());
    }
    Ok(elf)
}

/// The board image's figures for the footprint report.
pub fn footprint(size: &str, top: usize) -> Result<footprint::Figures> {
    footprint_of(size, &build()?, top)
}

/// The figures of the board image at `elf`, against its budgets.
pub fn footprint_of(size: &str, elf: &Path, top: usize) -> Result<footprint::Figures> {
    let mut f = footprint::measure(
        size,
        elf,
        "the mps2-an386 board image (boards/qemu-mps2-an386)",
        top,
    )?;
    f.flash_budget = FLASH_BUDGET;
    f.ram_budget = RAM_BUDGET;
    Ok(f)
}

/// A running QEMU with UART0 on a pseudo-terminal; stopped when dropped.
pub struct Emulator {
    child: Child,
    /// QEMU's pseudo-terminal (`/dev/pts/N`).
    pub pty: String,
    link: PathBuf,
    /// Held open so QEMU always sees the terminal connected (module docs).
    _hold: Option<File>,
}

impl Emulator {
    /// Starts QEMU on `elf`, links `link` to UART0's terminal and sends
    /// UART1 to `trace` (or nowhere). Fails when QEMU is missing or does
    /// not come up within 10 s.
    pub fn start(elf: &Path, link: &Path, trace: Option<&Path>) -> Result<Emulator> {
        Self::start_guarded(elf, link, trace, |_| ()).map(|(emu, ())| emu)
    }

    /// [`Emulator::start`], handing QEMU's pid to `guard` as soon as it
    /// runs; the guard comes back with the emulator (the bench puts the pid
    /// on its list of children to stop on a signal).
    pub fn start_guarded<G>(
        elf: &Path,
        link: &Path,
        trace: Option<&Path>,
        guard: impl FnOnce(u32) -> G,
    ) -> Result<(Emulator, G)> {
        if !util::have(QEMU) {
            bail!("{QEMU} not found: install it (Debian: apt-get install qemu-system-arm)");
        }
        if link
            .symlink_metadata()
            .is_ok_and(|m| m.file_type().is_symlink())
        {
            std::fs::remove_file(link)
                .with_context(|| format!("cannot replace {}", link.display()))?;
        } else if link.exists() {
            bail!("{} exists and is not a symlink", link.display());
        }
        let uart1 = match trace {
            Some(p) => format!("file,id=uart1,path={}", p.display()),
            None => "null,id=uart1".to_string(),
        };
        let mut cmd = Command::new(QEMU);
        cmd.args(["-M", MACHINE, "-nographic", "-monitor", "none"])
            .args(["-chardev", "pty,id=uart0", "-serial", "chardev:uart0"])
            .args(["-chardev", &uart1, "-serial", "chardev:uart1"])
            .arg("-kernel")
            .arg(elf)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        eprintln!("$ {}", util::show(&cmd));
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {QEMU}"))?;
        let guard = guard(child.id());
        // From here on, dropping `emu` on an error stops QEMU.
        let mut emu = Emulator {
            child,
            pty: String::new(),
            link: link.to_path_buf(),
            _hold: None,
        };
        emu.pty = wait_for_pty(&mut emu.child)?;
        let hold = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(&emu.pty)
            .with_context(|| format!("cannot open {}", emu.pty))?;
        emu._hold = Some(hold);
        warm_up(&emu.pty)?;
        std::os::unix::fs::symlink(&emu.pty, link)
            .with_context(|| format!("cannot link {} to {}", link.display(), emu.pty))?;
        Ok((emu, guard))
    }

    /// Fails when QEMU is no longer running.
    pub fn check_alive(&mut self) -> Result<()> {
        if let Some(status) = self.child.try_wait()? {
            bail!("{QEMU} ended on its own ({status})");
        }
        Ok(())
    }
}

/// The name of the QEMU program.
pub const PROGRAM: &str = QEMU;
/// The emulated machine.
pub const BOARD: &str = MACHINE;

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.link);
    }
}

/// One NOP (0x0016) frame: preamble, id, empty mailbox, XOR checksum.
fn nop_frame() -> [u8; 27] {
    let mut f = [0u8; 27];
    f[..4].copy_from_slice(&[0xEF, 0xBE, 0xAD, 0xDE]);
    f[4] = 0x16;
    f[26] = f[4..26].iter().fold(0, |a, b| a ^ b);
    f
}

/// Checks that the board answers a NOP before anyone else gets the link.
///
/// QEMU translates guest code the first time it runs it, and on a loaded
/// machine that can hold up the first frame's bytes for longer than the
/// 10 ms inter-byte timeout (D4); one exchange here pays that cost. Fails
/// when the board does not answer within three tries of a second each.
fn warm_up(pty: &str) -> Result<()> {
    use std::io::{ErrorKind, Read, Write};
    let mut port = OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(pty)
        .with_context(|| format!("cannot open {pty}"))?;
    for _ in 0..3 {
        port.write_all(&nop_frame())
            .with_context(|| format!("cannot write to {pty}"))?;
        let end = Instant::now() + Duration::from_secs(1);
        let mut got = Vec::new();
        let mut buf = [0u8; 64];
        while Instant::now() < end {
            match port.read(&mut buf) {
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                Err(e) => return Err(e).with_context(|| format!("cannot read {pty}")),
            }
            if answered_nop(&got) {
                return Ok(());
            }
        }
    }
    bail!("the emulated board did not answer a NOP on {pty} within 3 s")
}

/// Whether `bytes` hold a response frame to NOP (id 0x0016, SUCCESS).
fn answered_nop(bytes: &[u8]) -> bool {
    bytes.windows(39).any(|w| {
        w[..8] == [0xEF, 0xBE, 0xAD, 0xDE, 0x16, 0x00, 0x00, 0x00]
            && w[4..38].iter().fold(0, |a, b| a ^ b) == w[38]
    })
}

/// Reads QEMU's output until it names UART0's terminal
/// ("char device redirected to /dev/pts/N (label uart0)").
fn wait_for_pty(child: &mut Child) -> Result<String> {
    let (tx, rx) = mpsc::channel();
    for out in [
        child
            .stdout
            .take()
            .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        child
            .stderr
            .take()
            .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
    ]
    .into_iter()
    .flatten()
    {
        let tx = tx.clone();
        // Keeps draining QEMU's output for its whole life, so it never
        // blocks on a full pipe.
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line.clone()).is_err() {
                    eprintln!("qemu: {line}");
                }
            }
        });
    }
    drop(tx);
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut seen = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) => {
                if let Some(pty) = pty_of(&line, "uart0") {
                    return Ok(pty);
                }
                seen.push(line);
            }
            Err(_) => bail!(
                "{QEMU} did not report its pseudo-terminal within 10 s:\n{}",
                seen.join("\n")
            ),
        }
    }
}

/// The terminal path in QEMU's line about the chardev `label`.
fn pty_of(line: &str, label: &str) -> Option<String> {
    let rest = line.strip_prefix("char device redirected to ")?;
    let (path, tail) = rest.split_once(' ')?;
    (tail.trim() == format!("(label {label})")).then(|| path.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nop_frames() {
        let f = nop_frame();
        assert_eq!(f[4..6], [0x16, 0x00]);
        assert_eq!(f[26], 0x16, "the checksum of an empty mailbox is the id");
        let mut answer = vec![0xAA; 3];
        answer.extend_from_slice(&[0xEF, 0xBE, 0xAD, 0xDE, 0x16, 0x00, 0x00, 0x00]);
        answer.extend_from_slice(&[0; 30]);
        answer.push(0x16);
        assert!(answered_nop(&answer));
        *answer.last_mut().unwrap() = 0x17;
        assert!(!answered_nop(&answer));
    }

    #[test]
    fn qemu_pty_lines() {
        assert_eq!(
            pty_of(
                "char device redirected to /dev/pts/7 (label uart0)",
                "uart0"
            ),
            Some("/dev/pts/7".into())
        );
        assert_eq!(
            pty_of(
                "char device redirected to /dev/pts/7 (label uart1)",
                "uart0"
            ),
            None
        );
        assert_eq!(pty_of("qemu-system-arm: warning", "uart0"), None);
    }
}
