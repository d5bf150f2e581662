//! Fault campaign: power cuts during settings writes (D18).
//!
//! The "board" is a child process: this test binary run again with
//! `ROVERHAT_POWERCUT_NVM` set, which runs a twin on a file-backed NVM
//! (`nvm::FileNvm`, every 4-byte write flushed to disk) and sends Set Stick
//! Dead Zones (0x0017) with a known sequence of values over its UART,
//! printing each acknowledged value. The parent kills it with SIGKILL after
//! a random delay, then boots a fresh twin on the same file and checks that
//! the dead zones it loads are the last acknowledged value or the one in
//! flight (or, with nothing acknowledged, the value from before the run or
//! the first one in flight), never anything else: never a mix, never
//! garbage, never the defaults once a value was stored.
//!
//! Trials also count how many kills left a torn record in a slot (the
//! write was cut part-way), which shows the cuts land inside writes (on a
//! disk where `fdatasync` takes time; on a RAM file system most cuts fall
//! between writes).
//!
//! The short variant (20 cuts) runs in `cargo test`; the long one (500)
//! with `cargo test --release -p roverhat-sim --test campaign_power --
//! --ignored --nocapture`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use roverhat_firmware::settings::{self, RECORD_LEN, SLOT_LEN};
use roverhat_protocol::command::{Command, DeadZones};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
use roverhat_protocol::ResponseCode;
use roverhat_sim::nvm::{FileNvm, Nvm, DEFAULT_CAPACITY};
use roverhat_sim::rng::{SimRng, Stream};
use roverhat_sim::twin::{Twin, TwinConfig};

const NVM_VAR: &str = "ROVERHAT_POWERCUT_NVM";
const START_VAR: &str = "ROVERHAT_POWERCUT_START";

/// The dead zones written as value number `k`: distinct for every `k`
/// below 2^32 and never the defaults.
fn value(k: u64) -> DeadZones {
    DeadZones {
        left_x: k as u16,
        left_y: (k >> 16) as u16,
        right_x: 1000 + (k % 50_000) as u16,
        right_y: !(k as u16),
    }
}

fn twin_on(path: &Path) -> Twin {
    let nvm = FileNvm::open(path, DEFAULT_CAPACITY).unwrap();
    Twin::new(TwinConfig::default().with_nvm(Nvm::File(nvm))).unwrap()
}

/// The child: writes values `start, start + 1, ...` until killed (or 10 s).
#[test]
fn campaign_power_child() {
    let Some(path) = std::env::var_os(NVM_VAR) else {
        return; // only runs when the parent starts it
    };
    let start: u64 = std::env::var(START_VAR).unwrap().parse().unwrap();
    let mut twin = twin_on(Path::new(&path));
    println!("\nREADY");
    let begun = Instant::now();
    let mut t = 1_000;
    for k in start.. {
        let f = CommandFrame::from(Command::SetDeadZones(value(k))).to_bytes();
        twin.uart_input(t, &f);
        let r = ResponseFrame::parse(&twin.take_uart_output()).unwrap();
        assert_eq!(r.code, ResponseCode::Success);
        println!("\nACK {k}");
        t += 6_000;
        if begun.elapsed() > Duration::from_secs(10) {
            break;
        }
    }
}

/// What one cut left behind.
struct Cut {
    acked: Option<u64>,
    loaded: DeadZones,
    torn: bool,
    lines: usize,
}

/// Runs the child on `path` from value `start`, kills it `delay` after it
/// is ready, and boots a fresh twin on the file.
fn cut(path: &Path, start: u64, delay: Duration) -> Cut {
    let exe = std::env::current_exe().unwrap();
    let mut child = Process::new(exe)
        .args([
            "--exact",
            "campaign_power_child",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(NVM_VAR, path)
        .env(START_VAR, start.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel::<String>();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut lines = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx.recv_timeout(left).expect("child ready within 20 s");
        let ready = line.contains("READY");
        lines.push(line);
        if ready {
            break;
        }
    }
    std::thread::sleep(delay);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    reader.join().unwrap();
    lines.extend(rx.try_iter());
    let acked = lines
        .iter()
        .filter_map(|l| l.split("ACK ").nth(1))
        .filter_map(|n| n.trim().parse::<u64>().ok())
        .max();

    let bytes = std::fs::read(path).unwrap();
    let torn = (0..2).any(|s| {
        let rec = &bytes[s * SLOT_LEN..s * SLOT_LEN + RECORD_LEN];
        // Erased slots (never written) are not torn.
        settings::decode(rec).is_none() && rec.iter().any(|&b| b != 0xFF)
    });
    let twin = twin_on(path);
    Cut {
        acked,
        loaded: twin.snapshot().settings.dead_zones,
        torn,
        lines: lines.len(),
    }
}

fn campaign(trials: u32, seed: u64) {
    let dir = std::env::temp_dir().join(format!(
        "roverhat-campaign-power-{}-{trials}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path: PathBuf = dir.join("nvm.bin");
    let _ = std::fs::remove_file(&path);
    let mut rng = SimRng::new(seed, Stream::Other(2));
    let mut before = DeadZones::DEFAULT;
    let mut next = 0u64;
    let (mut writes, mut torn, mut none_acked, mut in_flight_won) = (0u64, 0u32, 0u32, 0u32);
    let wall = Instant::now();
    for trial in 0..trials {
        // Up to 80 ms after the child is ready: from before its first write
        // to several writes in.
        let delay = Duration::from_micros(u64::from(rng.below(80_000)));
        let c = cut(&path, next, delay);
        let ok = match c.acked {
            Some(k) => {
                writes += k + 1 - next;
                if c.loaded == value(k + 1) {
                    in_flight_won += 1;
                }
                c.loaded == value(k) || c.loaded == value(k + 1)
            }
            None => {
                none_acked += 1;
                if c.loaded == value(next) {
                    in_flight_won += 1;
                }
                c.loaded == before || c.loaded == value(next)
            }
        };
        assert!(
            ok,
            "trial {trial}: after acks up to {:?} (from {next}) the NVM holds {:?}",
            c.acked, c.loaded
        );
        assert!(c.lines > 0);
        torn += u32::from(c.torn);
        before = c.loaded;
        next = c.acked.map_or(next, |k| k + 1) + 1;
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "campaign power cuts={trials} acked_writes={writes} torn_records_at_cut={torn} \
         cuts_before_first_ack={none_acked} in_flight_value_survived={in_flight_won} \
         bad_restarts=0 wall_s={:.1}",
        wall.elapsed().as_secs_f64()
    );
}

#[test]
fn campaign_power_cut_short() {
    campaign(20, 1);
}

#[test]
#[ignore = "long campaign: cargo test --release -- --ignored"]
fn campaign_power_cut_long() {
    campaign(500, 2);
}
