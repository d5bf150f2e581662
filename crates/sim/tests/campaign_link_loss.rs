//! Fault campaign: BLE link loss while driving, in both roles (D21).
//!
//! Each trial drives the twin for a random time and drops the link at a
//! random moment, in virtual time:
//!
//! - **Central role**: the virtual game controller connects (bonds the
//!   first time, then reconnects with the bond), sends stick reports every
//!   10 ms (its control tick), and is switched off
//!   (`controller_disconnect`) at a random point of a tick.
//! - **Peripheral role**: a host connects and drives with GATT writes (Set
//!   All Motor Throttles, or Set All Motor Throttles (Finite) with no
//!   timeout) at random intervals, sometimes with telemetry on, and
//!   disconnects (`host_disconnect`) at a random moment.
//!
//! In a third of the trials the last throttle before the cut comes over
//! the UART instead (D24): D21 stops every motor whatever set it. The
//! latency from the disconnect to all four applied throttles at zero is
//! measured in virtual time and must be within one control tick; no motor
//! timeout may stay armed.
//!
//! Short variants (200 trials per role) run in `cargo test`; the long ones
//! (5000 per role) with `cargo test --release -p roverhat-sim --test
//! campaign_link_loss -- --ignored --nocapture`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use roverhat_firmware::{BleState, Role};
use roverhat_protocol::command::{Command, Throttle};
use roverhat_protocol::frame::CommandFrame;
use roverhat_sim::rng::{SimRng, Stream};
use roverhat_sim::twin::{Twin, TwinConfig};

/// The controller's report interval, and the bound on the stop latency, µs.
const TICK_US: u64 = 10_000;

#[derive(Debug, Default)]
struct Tally {
    trials: u32,
    running_at_cut: u32,
    uart_last: u32,
    max_latency_us: u64,
    late: u32,
}

fn stick(rng: &mut SimRng) -> i16 {
    let v = 2_000 + rng.below(30_767) as i32;
    (if rng.chance(0.5) { -v } else { v }) as i16
}

fn throttles(rng: &mut SimRng) -> [Throttle; 4] {
    [0; 4].map(|_| Throttle::saturating(i64::from(rng.below(201)) - 100))
}

/// Advances until `pred` holds, at most `limit_us` of virtual time.
fn wait(twin: &mut Twin, limit_us: u64, pred: impl Fn(&Twin) -> bool) -> bool {
    let end = twin.now() + limit_us;
    while !pred(twin) {
        if twin.now() >= end {
            return false;
        }
        let next = twin
            .next_deadline()
            .unwrap_or(end)
            .min(end)
            .max(twin.now() + 1);
        twin.advance_to(next);
    }
    true
}

/// After a cut at `t_cut`: the time until every applied throttle is zero.
fn stop_latency(twin: &mut Twin, t_cut: u64) -> u64 {
    let stopped = |t: &Twin| t.view().throttles == [0; 4];
    assert!(
        wait(twin, 1_000_000, stopped),
        "motors still running 1 s after the link loss"
    );
    assert!(
        twin.snapshot().deadlines.motors.iter().all(Option::is_none),
        "a motor timeout survived the link loss"
    );
    twin.now() - t_cut
}

fn uart_drive(twin: &mut Twin, rng: &mut SimRng) {
    let f = CommandFrame::from(Command::SetAll(throttles(rng))).to_bytes();
    let t = twin.now() + u64::from(rng.below(TICK_US as u32));
    twin.uart_input(t, &f);
    let _ = twin.take_uart_output();
}

fn record(tally: &mut Tally, twin: &mut Twin, t_cut: u64, running: bool) {
    let latency = stop_latency(twin, t_cut);
    tally.trials += 1;
    tally.running_at_cut += u32::from(running);
    tally.max_latency_us = tally.max_latency_us.max(latency);
    tally.late += u32::from(latency > TICK_US);
}

fn central(trials: u32, seed: u64) -> Tally {
    let mut rng = SimRng::new(seed, Stream::Other(3));
    let mut twin = Twin::new(TwinConfig::default().with_seed(seed)).unwrap();
    let mut tally = Tally::default();
    for _ in 0..trials {
        twin.controller_connect().unwrap();
        let ready = |t: &Twin| t.controller_connected() && t.view().ble == BleState::Encrypted;
        assert!(
            wait(&mut twin, 2_000_000, ready),
            "controller did not connect"
        );
        let reports = 1 + rng.below(60);
        for _ in 0..reports {
            twin.advance_to(twin.now() + TICK_US);
            twin.controller_report(
                stick(&mut rng),
                stick(&mut rng),
                stick(&mut rng),
                stick(&mut rng),
            )
            .unwrap();
        }
        if rng.chance(1.0 / 3.0) {
            uart_drive(&mut twin, &mut rng);
            tally.uart_last += 1;
        }
        // The cut: anywhere within the next tick, the report's own
        // microsecond included.
        twin.advance_to(twin.now() + u64::from(rng.below(TICK_US as u32)));
        let t_cut = twin.now();
        let running = twin.view().throttles != [0; 4];
        assert!(twin.controller_disconnect(), "the link was up");
        record(&mut tally, &mut twin, t_cut, running);
        // The controller stays off for a while before the next trial.
        twin.advance_to(twin.now() + u64::from(rng.below(50_000)));
    }
    tally
}

fn peripheral(trials: u32, seed: u64) -> Tally {
    let mut rng = SimRng::new(seed, Stream::Other(4));
    let mut twin = Twin::new(
        TwinConfig::default()
            .with_seed(seed)
            .with_role(Role::Peripheral),
    )
    .unwrap();
    let mut tally = Tally::default();
    for _ in 0..trials {
        twin.host_connect().unwrap();
        assert!(
            wait(&mut twin, 2_000_000, Twin::host_connected),
            "host did not connect"
        );
        if rng.chance(0.5) {
            twin.write_mailbox(&[1]).unwrap();
            twin.write_command(&[0x19, 0x00]).unwrap(); // telemetry on
        }
        let writes = 1 + rng.below(30);
        for _ in 0..writes {
            twin.advance_to(twin.now() + 1_000 + u64::from(rng.below(50_000)));
            let t = throttles(&mut rng);
            let cmd = if rng.chance(0.5) {
                Command::SetAll(t)
            } else {
                Command::SetAllFinite(t.map(|t| {
                    roverhat_protocol::command::TimedThrottle::new(
                        t,
                        roverhat_protocol::command::Timeout::Forever,
                    )
                }))
            };
            twin.write_mailbox(&cmd.encode_mailbox()).unwrap();
            twin.write_command(&cmd.id().value().to_le_bytes()).unwrap();
            let _ = twin.take_notifications();
        }
        if rng.chance(1.0 / 3.0) {
            uart_drive(&mut twin, &mut rng);
            tally.uart_last += 1;
        }
        twin.advance_to(twin.now() + u64::from(rng.below(TICK_US as u32)));
        let t_cut = twin.now();
        let running = twin.view().throttles != [0; 4];
        assert!(twin.host_disconnect(), "the link was up");
        record(&mut tally, &mut twin, t_cut, running);
        twin.advance_to(twin.now() + u64::from(rng.below(50_000)));
    }
    tally
}

fn report(role: &str, t: &Tally) {
    println!(
        "campaign link-loss {role}: trials={} motors_running_at_cut={} last_throttle_from_uart={} \
         max_stop_latency_us={} over_one_tick={}",
        t.trials, t.running_at_cut, t.uart_last, t.max_latency_us, t.late
    );
    assert_eq!(t.late, 0);
    assert!(
        t.running_at_cut * 10 >= t.trials * 9,
        "most cuts must hit a driving rover"
    );
}

#[test]
fn campaign_link_loss_short() {
    report("central", &central(200, 1));
    report("peripheral", &peripheral(200, 2));
}

#[test]
#[ignore = "long campaign: cargo test --release -- --ignored"]
fn campaign_link_loss_long() {
    report("central", &central(5_000, 3));
    report("peripheral", &peripheral(5_000, 4));
}
