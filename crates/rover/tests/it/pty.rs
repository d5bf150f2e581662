//! `rover watch` and `rover shell` on a real terminal: each run gets a
//! pseudo-terminal of a given size as its stdin, stdout and stderr, and
//! the test reads what the terminal would show and types into it.
//!
//! Every wait is bounded and every child is killed when a test fails.

use std::fs::File;
use std::io::{Read, Write};
use std::process::{Child, Command as Process, Stdio};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use nix::pty::{openpty, Winsize};

/// A `rover` run on a pseudo-terminal; killed when dropped.
pub struct OnPty {
    child: Child,
    master: File,
    screen: Arc<Mutex<Vec<u8>>>,
}

impl Drop for OnPty {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl OnPty {
    /// Starts `rover ARGS` on a `cols` x `rows` terminal, in `dir`, with
    /// `HOME` there too (so nothing of the user's is read or written).
    pub fn start(args: &[&str], cols: u16, rows: u16, dir: &std::path::Path) -> OnPty {
        let size = Winsize {
            ws_row: rows,
            ws_col: cols,
            ws_xpixel: 0,
            ws_ypixel: 0,
        };
        let pty = openpty(Some(&size), None).unwrap();
        let slave = File::from(pty.slave);
        let child = Process::new(assert_cmd::cargo::cargo_bin("rover"))
            .args(args)
            .current_dir(dir)
            .env("HOME", dir)
            .env("TERM", "xterm")
            .env_remove("XDG_STATE_HOME")
            .stdin(Stdio::from(slave.try_clone().unwrap()))
            .stdout(Stdio::from(slave.try_clone().unwrap()))
            .stderr(Stdio::from(slave))
            .spawn()
            .unwrap();
        let master = File::from(pty.master);
        let mut reader = master.try_clone().unwrap();
        let screen = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&screen);
        thread::spawn(move || {
            let mut buf = [0u8; 4096];
            // EIO once the child has gone and the slave is closed.
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0 {
                    break;
                }
                sink.lock().unwrap().extend_from_slice(&buf[..n]);
            }
        });
        OnPty {
            child,
            master,
            screen,
        }
    }

    /// Everything the terminal received so far, as text.
    pub fn output(&self) -> String {
        String::from_utf8_lossy(&self.screen.lock().unwrap()).into_owned()
    }

    /// Waits at most `limit` until the output has `count` matches of
    /// `needle`; panics with the output when it does not.
    pub fn wait_for_count(&self, needle: &str, count: usize, limit: Duration) -> String {
        let t0 = Instant::now();
        loop {
            let out = self.output();
            if out.matches(needle).count() >= count {
                return out;
            }
            assert!(
                t0.elapsed() < limit,
                "no {count}x {needle:?} within {limit:?}; the terminal shows:\n{out}"
            );
            thread::sleep(Duration::from_millis(20));
        }
    }

    /// As [`OnPty::wait_for_count`] for one match.
    pub fn wait_for(&self, needle: &str, limit: Duration) -> String {
        self.wait_for_count(needle, 1, limit)
    }

    /// Types `bytes` at the terminal.
    pub fn type_bytes(&mut self, bytes: &[u8]) {
        self.master.write_all(bytes).unwrap();
        self.master.flush().unwrap();
    }

    /// Waits at most `limit` for the exit status.
    pub fn wait_exit(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if let Some(s) = self.child.try_wait().unwrap() {
                return Some(s);
            }
            thread::sleep(Duration::from_millis(10));
        }
        None
    }
}

/// The pieces of text a terminal shows, roughly: split at line feeds,
/// carriage returns and cursor or erase sequences (text after one of
/// them starts a new piece), colours and other attributes removed.
pub fn pieces(out: &str) -> Vec<String> {
    let mut plain = String::new();
    let mut chars = out.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\x1b' {
            // CSI: ESC [ params final-byte; other escapes: one more char.
            if chars.peek() == Some(&'[') {
                chars.next();
                for d in chars.by_ref() {
                    if ('@'..='~').contains(&d) {
                        if d != 'm' {
                            plain.push('\n');
                        }
                        break;
                    }
                }
            } else {
                chars.next();
            }
            continue;
        }
        plain.push(c);
    }
    plain
        .split(['\n', '\r'])
        .map(str::to_owned)
        .filter(|l| !l.is_empty())
        .collect()
}

#[test]
fn watch_fits_an_80_column_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let mut run = OnPty::start(
        &["--sim", "watch", "--count", "5", "--rate", "50"],
        80,
        24,
        dir.path(),
    );
    let status = run.wait_exit(Duration::from_secs(20)).expect("watch ended");
    let out = run.wait_for("5 readings", Duration::from_secs(5));
    assert!(status.success(), "{out}");
    let pieces = pieces(&out);
    for p in &pieces {
        assert!(
            p.chars().count() < 80,
            "{} columns: {p:?}",
            p.chars().count()
        );
    }
    // The compact table: every field, names over units.
    assert!(
        pieces.iter().any(|p| p.contains("tof") && p.contains("I4")),
        "{out}"
    );
    assert!(pieces.iter().any(|p| p.contains("(dps)")), "{out}");
    // A reading at rest: about 1 g on Z, in whole milli-g.
    assert!(
        pieces.iter().any(|p| p
            .split_whitespace()
            .nth(3)
            .is_some_and(|az| az.starts_with("9") || az.starts_with("10"))),
        "{out}"
    );
}

#[test]
fn watch_keeps_the_wide_table_on_a_wide_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let mut run = OnPty::start(&["--sim", "watch", "--count", "2"], 140, 24, dir.path());
    run.wait_exit(Duration::from_secs(20)).expect("watch ended");
    let out = run.wait_for("2 readings", Duration::from_secs(5));
    assert!(out.contains(roverhat_cli::watch::TABLE_HEADER), "{out}");
}

/// Rows of readings in the compact table: twelve numbers.
fn reading_rows(out: &str) -> usize {
    pieces(out)
        .iter()
        .filter(|p| {
            let cells: Vec<&str> = p.split_whitespace().collect();
            cells.len() == 12 && cells.iter().all(|c| c.parse::<f64>().is_ok())
        })
        .count()
}

#[test]
fn shell_runs_commands_a_background_watch_and_survives_ctrl_c() {
    let dir = tempfile::tempdir().unwrap();
    let history = dir.path().join("history");
    let history_s = history.to_str().unwrap().to_owned();
    let mut sh = OnPty::start(
        &["--sim", "shell", "--history", &history_s],
        80,
        24,
        dir.path(),
    );
    let long = Duration::from_secs(15);
    sh.wait_for("rover> ", long);
    // A command, as on the command line.
    sh.type_bytes(b"nop\r");
    sh.wait_for("0x0016 (No Operation): SUCCESS", long);
    sh.wait_for_count("rover> ", 2, long);
    // A watch in the background: rows come while the prompt is there.
    sh.type_bytes(b"watch --rate 20\r");
    let t0 = Instant::now();
    while reading_rows(&sh.output()) < 5 {
        assert!(t0.elapsed() < long, "no readings:\n{}", sh.output());
        thread::sleep(Duration::from_millis(20));
    }
    let out = sh.output();
    assert!(out.contains("telemetry was off: turning it on"), "{out}");
    for p in pieces(&out) {
        assert!(p.chars().count() < 80, "{p:?} in\n{out}");
    }
    // Ctrl-C stops the watch, not the shell.
    sh.type_bytes(b"\x03");
    let out = sh.wait_for("watch stopped:", long);
    assert!(out.contains("telemetry off again"), "{out}");
    let rows = reading_rows(&out);
    thread::sleep(Duration::from_millis(300));
    assert_eq!(
        reading_rows(&sh.output()),
        rows,
        "rows after the watch stopped"
    );
    // Still there: Tab completes a word, Up brings back the last line.
    sh.type_bytes(b"telem\toff\r");
    sh.wait_for("0x0019 (Control Telemetry): SUCCESS", long);
    sh.type_bytes(b"kill\r");
    sh.wait_for("0x0007 (Kill All Motors): SUCCESS", long);
    sh.type_bytes(b"\x1b[A\r");
    sh.wait_for_count("0x0007 (Kill All Motors): SUCCESS", 2, long);
    // A mistake is reported and the shell goes on.
    sh.type_bytes(b"throttle 1=150\r");
    sh.wait_for("invalid argument '1=150'", long);
    // Ctrl-D leaves, stopping the motors.
    sh.type_bytes(b"\x04");
    let status = sh.wait_exit(long).expect("the shell ended");
    let out = sh.wait_for("motors stopped (Kill All Motors)", long);
    assert!(status.success(), "{out}");
    let kept = std::fs::read_to_string(&history).unwrap();
    for line in ["nop", "watch --rate 20", "telemetry off", "kill"] {
        assert!(kept.lines().any(|l| l == line), "{line:?} not in {kept:?}");
    }
}

#[test]
fn shell_exit_stops_the_motors_of_a_twin_served_elsewhere() {
    // `rover sim` on TCP: the shell drives, `exit` sends Kill All Motors
    // and says the board took it, and the link is free for the next one.
    let dir = tempfile::tempdir().unwrap();
    let mut sim = Process::new(assert_cmd::cargo::cargo_bin("rover"))
        .args(["sim", "--tcp", "127.0.0.1:0", "--nvm", ":memory:"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut banner = String::new();
    let mut out = std::io::BufReader::new(sim.stdout.take().unwrap());
    let addr = loop {
        banner.clear();
        assert!(std::io::BufRead::read_line(&mut out, &mut banner).unwrap() > 0);
        if let Some(a) = banner.trim().strip_prefix("tcp: ") {
            break a.to_owned();
        }
    };
    let mut sh = OnPty::start(
        &["--tcp", &addr, "shell", "--no-history"],
        100,
        24,
        dir.path(),
    );
    let long = Duration::from_secs(15);
    sh.wait_for("rover> ", long);
    sh.type_bytes(b"throttle 1=40 2=40\r");
    sh.wait_for("SUCCESS", long);
    sh.type_bytes(b"exit\r");
    let status = sh.wait_exit(long).expect("the shell ended");
    let out = sh.wait_for("motors stopped", long);
    assert!(status.success(), "{out}");
    // The next client gets the twin.
    let r = roverhat_cli::run(["rover", "--tcp", &addr, "--json", "nop"]);
    assert_eq!(r.exit, roverhat_cli::Exit::Success, "{}", r.stderr);
    let _ = sim.kill();
    let _ = sim.wait();
    assert!(
        !dir.path().join(".local").exists(),
        "--no-history wrote a file"
    );
}

#[test]
fn shell_reads_a_script_without_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let out = assert_cmd::Command::cargo_bin("rover")
        .unwrap()
        .args(["--sim", "--json", "shell", "--no-history"])
        .env("HOME", dir.path())
        .write_stdin("nop\nthrottle 1=20@1s\nbogus\nkill\n")
        .timeout(Duration::from_secs(20))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let answers: Vec<serde_json::Value> = stdout
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let ids: Vec<i64> = answers
        .iter()
        .map(|a| a["command_id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids, [0x16, 0x14, 0x07], "{stdout}");
    assert!(stderr.contains("unknown command 'bogus'"), "{stderr}");
    assert!(stderr.contains("3 commands sent"), "{stderr}");
    assert!(
        stderr.contains("motors stopped (Kill All Motors)"),
        "{stderr}"
    );
}
