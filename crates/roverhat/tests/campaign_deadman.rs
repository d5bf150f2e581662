//! Fault campaign: the host crashes while the dead-man helper drives.
//!
//! Two variants of one question: when a host stops refreshing at a random
//! moment (a crash: no more refreshes and no `Drop`, as `mem::forget` of the
//! guard), how long after the last refresh that reached the board are all
//! motors at zero? It must be at most the dead-man timeout (D8, D21).
//!
//! - **sdk**: the real [`DeadMan`] over a [`SimHandle`] transport (the twin
//!   in-process, 10 times faster than real time), refreshing from a control
//!   loop that calls `tick` every millisecond. The board's trace gives the
//!   virtual time of the last 0x0014 frame it received and of the motor
//!   stop. Refreshes that came so late that the motors stopped while the
//!   guard was alive are counted (they err on the safe side).
//! - **virtual**: the same refresh schedule (timeout 250 ms, refresh every
//!   100 ms) spoken directly to the twin in virtual time, with the crash at
//!   any microsecond of a refresh period; deterministic and fast, so many
//!   more trials.
//!
//! Short variants run in `cargo test`; the long ones with `cargo test
//! --release -p roverhat --test campaign_deadman -- --ignored --nocapture`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::io::{self, Write};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use roverhat::sim::{SimHandle, Twin, TwinConfig};
use roverhat::{DeadMan, Rover, Throttle};
use roverhat_protocol::command::{Command, Millis, TimedThrottle, Timeout};
use roverhat_protocol::frame::CommandFrame;
use roverhat_sim::rng::{SimRng, Stream};
use roverhat_sim::trace::{parse_line, TraceEvent, TraceWriter};

const TIMEOUT_MS: u64 = 250;
const PERIOD_MS: u64 = 100;
const SET_ALL_FINITE: u16 = 0x0014;

/// A trace sink the test reads back while the twin writes it.
#[derive(Clone, Default)]
struct Buf(Arc<Mutex<Vec<u8>>>);

impl Write for Buf {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Buf {
    /// Takes the complete lines written so far.
    fn take_lines(&self) -> Vec<(u64, TraceEvent)> {
        let mut v = self.0.lock().unwrap();
        let end = v.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let text: Vec<u8> = v.drain(..end).collect();
        String::from_utf8(text)
            .unwrap()
            .lines()
            .map(|l| {
                let r = parse_line(l).unwrap();
                ((r.t_ms * 1000.0).round() as u64, r.event)
            })
            .collect()
    }
}

fn random_throttles(rng: &mut SimRng) -> [Throttle; 4] {
    // Never all zero, so a stop is visible.
    [0; 4].map(|_| Throttle::saturating(10 + i64::from(rng.below(91))))
}

#[derive(Debug, Default)]
struct Tally {
    trials: u32,
    refreshes: u64,
    worst_us: u64,
    best_us: u64,
    premature_stops: u32,
}

fn report(name: &str, t: &Tally) {
    println!(
        "campaign deadman {name}: trials={} refreshes={} worst_stop_after_last_refresh_ms={:.3} \
         best_ms={:.3} timeout_ms={TIMEOUT_MS} stops_while_alive={}",
        t.trials,
        t.refreshes,
        t.worst_us as f64 / 1000.0,
        t.best_us as f64 / 1000.0,
        t.premature_stops
    );
    assert!(
        t.worst_us <= TIMEOUT_MS * 1000,
        "stopped later than the timeout"
    );
}

/// The SDK's guard over the in-process twin, crashed at random moments.
fn sdk(trials: u32, seed: u64) -> Tally {
    const SPEED: f64 = 10.0;
    let trace = Buf::default();
    let writer: Box<dyn Write + Send> = Box::new(trace.clone());
    let cfg = TwinConfig::default()
        .with_seed(seed)
        .with_trace(TraceWriter::new(writer));
    let sim = SimHandle::new(cfg).unwrap().with_speed(SPEED);
    let mut rover = Rover::new(sim.transport()).with_config(sim.client_config());
    let mut rng = SimRng::new(seed, Stream::Other(5));
    let mut t = Tally {
        best_us: u64::MAX,
        ..Tally::default()
    };
    for trial in 0..trials {
        let _ = trace.take_lines();
        let drive = random_throttles(&mut rng);
        let mut guard = DeadMan::new(&mut rover, Duration::from_millis(TIMEOUT_MS))
            .unwrap()
            .refresh_every(Duration::from_secs_f64(PERIOD_MS as f64 / 1000.0 / SPEED));
        guard.drive(drive).unwrap();
        // The control loop runs 0..60 ms of real time (0..600 ms virtual).
        let run = Duration::from_micros(u64::from(rng.below(60_000)));
        let start = Instant::now();
        while start.elapsed() < run {
            guard.tick().unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        std::mem::forget(guard); // the crash: no refresh, no Kill
        let stopped = sim.wait_for(Duration::from_secs(2), |v| v.throttles == [0; 4]);
        assert!(stopped.is_some(), "trial {trial}: motors never stopped");
        // Read the board's own account.
        let events = trace.take_lines();
        let mut last_refresh = None;
        let mut running = false;
        let mut stop_at = None;
        for (at, e) in &events {
            match e {
                TraceEvent::Frame { command_id } if *command_id == SET_ALL_FINITE => {
                    last_refresh = Some(*at);
                    t.refreshes += 1;
                }
                TraceEvent::Motors { throttle } => {
                    if *throttle == [0; 4] {
                        if running {
                            stop_at = Some(*at);
                        }
                        running = false;
                    } else {
                        running = true;
                        stop_at = None;
                    }
                }
                _ => {}
            }
        }
        // A stop that some later refresh undid happened while the guard
        // was alive.
        let zero_stops = events
            .iter()
            .filter(|(_, e)| matches!(e, TraceEvent::Motors { throttle } if *throttle == [0; 4]))
            .count();
        t.premature_stops += u32::try_from(zero_stops.saturating_sub(1)).unwrap();
        let last = last_refresh.expect("at least the first drive reached the board");
        let stop = stop_at.expect("a final stop in the trace");
        let latency = stop - last;
        t.worst_us = t.worst_us.max(latency);
        t.best_us = t.best_us.min(latency);
        t.trials += 1;
    }
    t
}

/// The same schedule against the twin in virtual time.
fn virtual_time(trials: u32, seed: u64) -> Tally {
    let mut twin = Twin::new(TwinConfig::default().with_seed(seed)).unwrap();
    let mut rng = SimRng::new(seed, Stream::Other(6));
    let mut t = Tally {
        best_us: u64::MAX,
        ..Tally::default()
    };
    let timeout = Timeout::After(Millis::new(TIMEOUT_MS).unwrap());
    for _ in 0..trials {
        let drive = random_throttles(&mut rng);
        let frame = CommandFrame::from(Command::SetAllFinite(
            drive.map(|d| TimedThrottle::new(d, timeout)),
        ))
        .to_bytes();
        // Refreshes every 100 ms (with up to 2 ms of host jitter), then a
        // crash at a random microsecond of the period.
        let refreshes = 1 + rng.below(20);
        let mut last = 0;
        for i in 0..refreshes {
            if i > 0 {
                twin.advance_to(twin.now() + PERIOD_MS * 1000 + u64::from(rng.below(2_000)));
                assert_ne!(twin.view().throttles, [0; 4], "stopped while refreshed");
            }
            last = twin.now() + 2_344; // the frame's last byte at 115200 baud
            twin.uart_input(last, &frame);
            let _ = twin.take_uart_output();
            t.refreshes += 1;
        }
        let crash = last + u64::from(rng.below((PERIOD_MS * 1000) as u32));
        twin.advance_to(crash);
        // Step to each deadline until the motors stop.
        while twin.view().throttles != [0; 4] {
            let next = twin.next_deadline().expect("a motor timeout is armed");
            assert!(next <= last + TIMEOUT_MS * 1000, "no stop by the timeout");
            twin.advance_to(next);
        }
        let latency = twin.now() - last;
        t.worst_us = t.worst_us.max(latency);
        t.best_us = t.best_us.min(latency);
        t.trials += 1;
        twin.advance_to(twin.now() + u64::from(rng.below(100_000)));
    }
    t
}

#[test]
fn campaign_deadman_short() {
    report("sdk (10x)", &sdk(8, 1));
    report("virtual", &virtual_time(300, 2));
}

#[test]
#[ignore = "long campaign: cargo test --release -- --ignored"]
fn campaign_deadman_long() {
    report("sdk (10x)", &sdk(300, 3));
    report("virtual", &virtual_time(10_000, 4));
}
