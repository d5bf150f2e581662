//! The least a blocking client can do for a command on a serial port: write
//! the NOP frame, wait until the answer is readable, read it. No library
//! sits between it and the system calls, so its CPU per command is the
//! floor that any blocking request/response client pays on the same port
//! (the SDK's own figure is measured beside it by `cargo xtask bench`).
//!
//! ```text
//! rover sim --pty-link /tmp/rover-pty --nvm :memory: &
//! cargo run --release -p roverhat-sim --example floor_ping -- /tmp/rover-pty --count 10000
//! ```
//!
//! `--wait poll` (the default) waits in `poll` with a 50 ms limit an
//! answer, as a client must. `--wait vmin` instead blocks in `read` until
//! the 39 bytes are there (termios `VMIN`): one system call fewer, but a
//! lost answer blocks it for good, so it is a measure of the kernel's
//! least, not a way to write a client.
//!
//! Prints one JSON line in the shape of `rover ping --json`: `sent`,
//! `answered`, `elapsed_ms` and the round trips' `min_ms`, `p50_ms`,
//! `p99_ms` and `max_ms`. Exit code 2 for a bad command line, 3 when the
//! port cannot be opened or fails.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use nix::sys::termios::{self, SetArg, SpecialCharacterIndices};
use roverhat_protocol::command::Command;
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{CommandFrame, PREAMBLE, RESPONSE_FRAME_LEN};

const USAGE: &str = "usage: floor_ping PORT [--count N] [--wait poll|vmin]";

/// How long one answer is waited for in `poll` mode (the SDK's attempt).
const ATTEMPT: Duration = Duration::from_millis(50);

#[derive(Clone, Copy, PartialEq)]
enum Wait {
    Poll,
    Vmin,
}

struct Options {
    port: String,
    count: u32,
    wait: Wait,
}

fn parse(mut args: impl Iterator<Item = String>) -> Result<Options, String> {
    let (mut port, mut count, mut wait) = (None, 1000, Wait::Poll);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--count" => {
                let v = args.next().ok_or("--count needs a value")?;
                count = v
                    .parse()
                    .map_err(|_| format!("--count wants a whole number, not {v:?}"))?;
            }
            "--wait" => {
                wait = match args.next().as_deref() {
                    Some("poll") => Wait::Poll,
                    Some("vmin") => Wait::Vmin,
                    other => return Err(format!("--wait is poll or vmin, not {other:?}")),
                };
            }
            _ if a.starts_with("--") => return Err(format!("unknown option {a:?}")),
            _ if port.is_none() => port = Some(a),
            _ => return Err(format!("unexpected argument {a:?}")),
        }
    }
    let port = port.ok_or("give the port")?;
    Ok(Options { port, count, wait })
}

/// Opens the port raw; in `vmin` mode a read blocks until a whole answer
/// is there.
fn open(o: &Options) -> io::Result<File> {
    let mut flags = nix::libc::O_NOCTTY;
    if o.wait == Wait::Poll {
        flags |= nix::libc::O_NONBLOCK;
    }
    let port = OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(flags)
        .open(&o.port)?;
    let mut t = termios::tcgetattr(port.as_fd())?;
    termios::cfmakeraw(&mut t);
    if o.wait == Wait::Vmin {
        for (at, v) in [
            (SpecialCharacterIndices::VMIN, RESPONSE_FRAME_LEN as u8),
            (SpecialCharacterIndices::VTIME, 0),
        ] {
            if let Some(c) = t.control_chars.get_mut(at as usize) {
                *c = v;
            }
        }
    }
    termios::tcsetattr(port.as_fd(), SetArg::TCSANOW, &t)?;
    Ok(port)
}

/// Reads one answer's bytes into `buf`; how many came before the limit.
fn answer(port: &mut File, wait: Wait, buf: &mut [u8; 64]) -> io::Result<usize> {
    let deadline = Instant::now() + ATTEMPT;
    let mut got = 0;
    while got < RESPONSE_FRAME_LEN {
        if wait == Wait::Poll {
            let left = deadline.saturating_duration_since(Instant::now());
            let ms = u16::try_from(left.as_millis()).unwrap_or(u16::MAX);
            let mut fds = [PollFd::new(port.as_fd(), PollFlags::POLLIN)];
            if poll(&mut fds, PollTimeout::from(ms))? == 0 {
                break;
            }
        }
        match port.read(buf.get_mut(got..).unwrap_or_default()) {
            Ok(0) => return Err(io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// A whole answer with preamble and checksum (D1).
fn valid(bytes: &[u8]) -> bool {
    match bytes.split_last() {
        Some((&crc, body)) if bytes.len() == RESPONSE_FRAME_LEN => {
            bytes.starts_with(&PREAMBLE) && xor8(body.get(4..).unwrap_or_default()) == crc
        }
        _ => false,
    }
}

/// The nearest-rank percentile of sorted times.
fn rank(sorted: &[f64], p: f64) -> Option<f64> {
    let n = sorted.len();
    let i = ((p / 100.0 * n as f64).ceil() as usize).clamp(1, n.max(1)) - 1;
    sorted.get(i).copied()
}

fn json(v: Option<f64>) -> String {
    v.map_or_else(|| "null".to_owned(), |v| format!("{v:.3}"))
}

fn run(o: &Options) -> io::Result<String> {
    let mut port = open(o)?;
    let frame = CommandFrame::from(Command::Nop).to_bytes();
    let mut buf = [0u8; 64];
    let mut times = Vec::with_capacity(o.count as usize);
    let start = Instant::now();
    for _ in 0..o.count {
        let t0 = Instant::now();
        port.write_all(&frame)?;
        let n = answer(&mut port, o.wait, &mut buf)?;
        if valid(buf.get(..n).unwrap_or_default()) {
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let elapsed = start.elapsed().as_secs_f64() * 1e3;
    times.sort_by(f64::total_cmp);
    Ok(format!(
        "{{\"sent\":{},\"answered\":{},\"elapsed_ms\":{elapsed:.3},\"min_ms\":{},\"p50_ms\":{},\"p99_ms\":{},\"max_ms\":{}}}",
        o.count,
        times.len(),
        json(times.first().copied()),
        json(rank(&times, 50.0)),
        json(rank(&times, 99.0)),
        json(times.last().copied()),
    ))
}

fn main() -> ExitCode {
    let o = match parse(std::env::args().skip(1)) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("floor_ping: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(&o) {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("floor_ping: {}: {e}", o.port);
            ExitCode::from(3)
        }
    }
}
