//! Soak campaign: the twin's UART at the maximum command rate of a host
//! that waits for each response, through the simulator's standard link
//! stack (`uart_stack`: baud pacing at 115200 over the fault layer, with no
//! faults), in virtual time.
//!
//! Each exchange puts a 27-byte command on the paced wire, collects it at
//! the device once its last stop bit is in, and hands the 39-byte response
//! back through the same wire: 5.73 ms a command, the ~174.5 commands per
//! second of D23. Checked: every command answered SUCCESS with its own id,
//! no timeout, no checksum drop or skipped byte on either side (no
//! desync), and the process's resident memory flat between the end of a
//! warm-up and the end of the run (`VmRSS` of `/proc/self/status`).
//!
//! The short variant runs one simulated minute in `cargo test`; the long
//! one a simulated hour: `cargo test --release -p roverhat-sim --test
//! campaign_soak -- --ignored --nocapture`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::time::Instant;

use roverhat_protocol::accumulator::{Feed, ResponseAccumulator};
use roverhat_protocol::command::{Command, DeadZones, Millis, Throttle, TimedThrottle, Timeout};
use roverhat_protocol::frame::{CommandFrame, COMMAND_FRAME_LEN, RESPONSE_FRAME_LEN};
use roverhat_protocol::ResponseCode;
use roverhat_sim::link::{mem, uart_stack, ByteLink};
use roverhat_sim::twin::{Twin, TwinConfig};

const BAUD: u32 = 115_200;

/// Wire time of `n` bytes at 115200 baud 8N1, rounded up to whole µs as
/// the baud layer does.
fn wire_us(n: usize) -> u64 {
    (n as u64 * 10 * 1_000_000).div_ceil(u64::from(BAUD))
}

/// Varied commands, each with parameters that change with `seq`.
fn command(seq: u64) -> Command {
    let t = |k: u64| Throttle::saturating(((seq / 201u64.pow(k as u32)) % 201) as i64 - 100);
    match seq % 5 {
        0 => Command::SetAllFinite(
            [0, 1, 2, 3]
                .map(|k| TimedThrottle::new(t(k), Timeout::After(Millis::new(250).unwrap()))),
        ),
        1 => Command::SetDeadZones(DeadZones {
            left_x: seq as u16,
            left_y: 20,
            right_x: 20,
            right_y: (seq >> 16) as u16,
        }),
        2 => Command::SetAll([t(0), t(1), t(2), t(3)]),
        3 => Command::Nop,
        _ => Command::KillAll,
    }
}

/// Resident set size of this process, kB.
fn rss_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

struct Soak {
    commands: u64,
    timeouts: u64,
    bad: u64,
    virtual_s: f64,
    wall_s: f64,
    rss_start: u64,
    rss_warm: u64,
    rss_end: u64,
}

fn soak(virtual_us: u64, warm_up_us: u64) -> Soak {
    let wall = Instant::now();
    let rss_start = rss_kb();
    let (dev_end, host) = mem::pair();
    let mut link = uart_stack(dev_end, Some(BAUD), None, 1).unwrap();
    let mut twin = Twin::new(TwinConfig::default().with_seed(1)).unwrap();
    let mut acc = ResponseAccumulator::new();
    let (mut commands, mut timeouts, mut bad) = (0u64, 0u64, 0u64);
    let mut rss_warm = None;
    let mut t = 0u64;
    let mut rx = Vec::new();
    let mut seq = 0u64;
    let start = 1_000u64;
    t += start;
    while t < start + virtual_us {
        if rss_warm.is_none() && t >= start + warm_up_us {
            rss_warm = Some(rss_kb());
        }
        let cmd = command(seq);
        seq += 1;
        let frame = CommandFrame::from(&cmd).to_bytes();
        host.write(&frame);
        rx.clear();
        link.recv(t, &mut rx).unwrap(); // onto the wire at t
        let t_dev = t + wire_us(COMMAND_FRAME_LEN);
        link.recv(t_dev, &mut rx).unwrap();
        assert_eq!(rx.len(), COMMAND_FRAME_LEN, "the whole frame is in");
        twin.uart_input(t_dev, &rx);
        let out = twin.take_uart_output();
        link.send(t_dev, &out).unwrap();
        let t_host = t_dev + wire_us(out.len());
        link.poll(t_host).unwrap();
        let got = host.read_all();
        commands += 1;
        let mut frames = Vec::new();
        let mut rest = &got[..];
        loop {
            match acc.feed_at(t_host, rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest: r } => {
                    frames.push(frame);
                    rest = r;
                }
                Feed::Dropped { rest: r, .. } => rest = r,
            }
        }
        match frames.as_slice() {
            [] => {
                timeouts += 1;
                t += 50_000;
            }
            [r] => {
                if r.command_id != cmd.id() || r.code != ResponseCode::Success {
                    bad += 1;
                }
                assert_eq!(got.len(), RESPONSE_FRAME_LEN);
                t = t_host;
            }
            _ => {
                bad += 1;
                t = t_host;
            }
        }
    }
    let c = twin.view().counters;
    assert_eq!(c.frames_accepted, commands, "every command accepted once");
    assert_eq!((c.crc_drops, c.uart_timeouts, c.bytes_skipped), (0, 0, 0));
    let s = acc.stats();
    assert_eq!((s.crc_errors, s.timeouts, s.skipped), (0, 0, 0));
    assert_eq!(s.frames, commands);
    Soak {
        commands,
        timeouts,
        bad,
        virtual_s: (t - start) as f64 / 1e6,
        wall_s: wall.elapsed().as_secs_f64(),
        rss_start,
        rss_warm: rss_warm.unwrap_or(rss_start),
        rss_end: rss_kb(),
    }
}

fn report(name: &str, s: &Soak) {
    println!(
        "campaign soak {name}: commands={} timeouts={} bad_responses={} virtual_s={:.1} \
         commands_per_virtual_s={:.1} wall_s={:.1} rss_kb(start,warm,end)=({},{},{}) \
         rss_growth_after_warmup_kb={}",
        s.commands,
        s.timeouts,
        s.bad,
        s.virtual_s,
        s.commands as f64 / s.virtual_s,
        s.wall_s,
        s.rss_start,
        s.rss_warm,
        s.rss_end,
        s.rss_end as i64 - s.rss_warm as i64,
    );
}

fn check(s: &Soak) {
    assert_eq!(s.timeouts, 0);
    assert_eq!(s.bad, 0);
    let rate = s.commands as f64 / s.virtual_s;
    // D23: 5.73 ms a command at 115200 baud.
    assert!((rate - 174.5).abs() < 0.5, "{rate} commands/s");
    assert!(
        s.rss_end <= s.rss_warm + 1024,
        "memory grew {} kB after warm-up",
        s.rss_end as i64 - s.rss_warm as i64
    );
}

#[test]
fn campaign_soak_short() {
    let s = soak(60_000_000, 10_000_000);
    report("one simulated minute", &s);
    check(&s);
}

#[test]
#[ignore = "long campaign: cargo test --release -- --ignored"]
fn campaign_soak_long() {
    let s = soak(3_600_000_000, 60_000_000);
    report("one simulated hour", &s);
    check(&s);
}
