//! Starting the Bumble harness (`harness.py` beside this file) from a test:
//! shared by the BLE crate's suites and the twin's and the CLI's `--hci`
//! tests, which include this file with `#[path]`.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;

/// `crates/ble/tests/bumble/harness.py`, from any crate beside `ble`.
pub fn harness() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../ble/tests/bumble/harness.py")
}

/// A started harness: the process, the TCP port of its H4 controller, and
/// the lines it prints after the port, read on a thread of their own.
pub struct Started {
    pub child: Child,
    pub port: u16,
    pub lines: mpsc::Receiver<String>,
    pub reader: JoinHandle<()>,
}

/// Starts `harness.py ARGS...` with the Python of `ROVERHAT_BUMBLE_PYTHON`
/// and reads the port it prints first.
pub fn start_harness(python: &std::ffi::OsStr, args: &[&str]) -> Started {
    let mut child = Command::new(python)
        .arg(harness())
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("ROVERHAT_BUMBLE_PYTHON={python:?} does not run: {e}"));
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let port: u16 = lines
        .next()
        .expect("the harness prints its port (is bumble installed?)")
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    Started {
        child,
        port,
        lines: rx,
        reader,
    }
}
