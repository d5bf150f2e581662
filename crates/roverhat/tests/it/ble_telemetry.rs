//! `Rover::poll_telemetry` over the in-process twin's BLE link (Peripheral
//! role): readings arrive about once a (virtual) second, packets 1 and 2
//! paired by index (D15), and none is lost while commands come and go in
//! between.

use std::time::{Duration, Instant};

use roverhat::sim::{Role, SimHandle, TwinConfig};
use roverhat::{Error, Reading, Rover, Source, Switch, Throttle};

/// Five times real time: one telemetry interval is 200 ms of wall time.
const SPEED: f64 = 5.0;

fn t(p: i64) -> Throttle {
    Throttle::new(p).unwrap()
}

fn peripheral() -> (SimHandle, Rover) {
    let sim = SimHandle::new(
        TwinConfig::default()
            .with_role(Role::Peripheral)
            .with_seed(7),
    )
    .unwrap()
    .with_speed(SPEED);
    let rover = Rover::over_ble(sim.ble_link()).with_config(sim.client_config());
    (sim, rover)
}

fn index(r: &Reading) -> u8 {
    match r.source {
        Source::Ble { index } => index,
        Source::Uart => panic!("not a BLE reading: {r:?}"),
    }
}

/// Virtual seconds between two readings' arrivals.
fn gap_s(a: &Reading, b: &Reading) -> f64 {
    b.at.saturating_duration_since(a.at).as_secs_f64() * SPEED
}

/// Takes every reading that has arrived, without waiting.
fn drain(rover: &mut Rover, into: &mut Vec<Reading>) {
    while let Some(r) = rover.poll_telemetry(Duration::ZERO).unwrap() {
        into.push(r);
    }
}

/// Waits (bounded) until the board has sent `packets` telemetry packets.
fn wait_packets(sim: &SimHandle, packets: u32) {
    sim.wait_for(Duration::from_secs(5), |v| {
        v.counters.telemetry_packets >= packets
    })
    .expect("the board kept notifying");
}

#[test]
fn readings_arrive_once_a_second_paired_by_index() {
    let (sim, mut rover) = peripheral();
    rover.set_telemetry(Switch::On).unwrap();
    assert_eq!(sim.view().telemetry, Switch::On);

    // Nothing before the first interval, and no wait for it.
    let t0 = Instant::now();
    assert!(rover.poll_telemetry(Duration::ZERO).unwrap().is_none());
    assert!(
        t0.elapsed() < Duration::from_millis(50),
        "{:?}",
        t0.elapsed()
    );

    // Polls with nothing but polls in between.
    let mut readings = Vec::new();
    while readings.len() < 4 {
        assert!(t0.elapsed() < Duration::from_secs(5), "{readings:?}");
        if let Some(r) = rover.poll_telemetry(Duration::from_millis(20)).unwrap() {
            readings.push(r);
        }
    }
    // Telemetry starts one interval after it is enabled: packet 1 at 1 s,
    // packet 2 at 1.1 s (D15).
    let first = readings.first().unwrap();
    let took = first.at.saturating_duration_since(t0).as_secs_f64() * SPEED;
    assert!((0.9..1.5).contains(&took), "{took} s");
    let indices: Vec<u8> = readings.iter().map(index).collect();
    assert_eq!(indices, [0, 1, 2, 3]);
    for pair in readings.windows(2) {
        let gap = gap_s(&pair[0], &pair[1]);
        assert!((0.7..1.3).contains(&gap), "{gap} s between readings");
    }
    for r in &readings {
        // At rest and level: +1 g on Z (D17), nothing on X and Y.
        let mg = r.accel_mg();
        assert!((mg[2] - 1000.0).abs() < 60.0, "{r:?}");
        assert!(mg[0].abs() < 60.0 && mg[1].abs() < 60.0, "{r:?}");
        assert_eq!(r.tof_mm(), 0, "MODI off (D14)");
        assert!(r.time <= std::time::SystemTime::now());
    }
    assert_eq!(rover.stats().telemetry_readings, 4);
    assert_eq!(rover.stats().telemetry_unpaired, 0);
    rover.kill().unwrap();
}

#[test]
fn no_reading_is_lost_while_commands_are_sent_in_between() {
    let (sim, mut rover) = peripheral();
    rover.set_telemetry(Switch::On).unwrap();
    let mut readings = Vec::new();

    // Commands back to back with polls between them: nearly every
    // notification arrives while a command waits for its answer.
    let mut sent = 0u32;
    let until = Instant::now() + Duration::from_secs_f64(4.3 / SPEED);
    while Instant::now() < until {
        if sent.is_multiple_of(2) {
            rover.nop().unwrap();
        } else {
            rover.set_all([t(0); 4]).unwrap();
        }
        sent += 1;
        drain(&mut rover, &mut readings);
    }
    assert!(sent > 20, "{sent} commands");
    assert!(readings.len() >= 3, "{readings:?}");

    // Spinning in place (left forward, right back) for three intervals of
    // commands only, no poll at all: every notification comes in during a
    // command and is kept.
    rover.set_all([t(30), t(-30), t(30), t(-30)]).unwrap();
    let spin_from = sim.view().counters.telemetry_packets;
    let until = Instant::now() + Duration::from_secs_f64(3.0 / SPEED);
    let mut quiet_commands = 0u32;
    while Instant::now() < until {
        rover.nop().unwrap();
        quiet_commands += 1;
    }
    assert!(quiet_commands > 10, "{quiet_commands} commands");
    let quiet = readings.len();
    // Finish the interval under way, then take everything.
    let packets = sim.view().counters.telemetry_packets;
    wait_packets(&sim, packets + packets % 2);
    rover.kill().unwrap();
    drain(&mut rover, &mut readings);
    assert!(
        readings.len() >= quiet + 3,
        "{} then {}",
        quiet,
        readings.len()
    );

    // Every packet the board sent became part of one reading.
    let packets = sim.view().counters.telemetry_packets;
    assert_eq!(packets % 2, 0);
    assert_eq!(readings.len(), packets as usize / 2, "{readings:?}");
    assert_eq!(rover.stats().telemetry_unpaired, 0);
    let indices: Vec<usize> = readings.iter().map(|r| usize::from(index(r))).collect();
    assert_eq!(indices, (0..readings.len()).collect::<Vec<_>>());
    // Arrival times are when the notifications came, not when they were
    // taken: still about a second apart.
    for pair in readings.windows(2) {
        let gap = gap_s(&pair[0], &pair[1]);
        assert!((0.7..1.3).contains(&gap), "{gap} s between readings");
    }
    for r in &readings {
        assert!((r.accel_mg()[2] - 1000.0).abs() < 100.0, "{r:?}");
    }
    // Packet 2 of the spinning intervals: current in every motor, with the
    // direction of drive (D16). Packet 1: turning about Z.
    let spinning: Vec<&Reading> = readings
        .iter()
        .filter(|r| u32::from(index(r)) * 2 >= spin_from + 2)
        .take(2)
        .collect();
    assert!(!spinning.is_empty());
    for r in spinning {
        let c = r.currents_a();
        assert!(c[0] > 0.01 && c[2] > 0.01, "{r:?}");
        assert!(c[1] < -0.01 && c[3] < -0.01, "{r:?}");
        assert!(r.gyro_mdps()[2].abs() > 1000.0, "{r:?}");
    }
}

#[test]
fn a_wait_is_bounded_and_a_lost_link_is_reported() {
    let (sim, mut rover) = peripheral();
    // Telemetry off: nothing comes, and the wait is kept to.
    let t0 = Instant::now();
    assert!(rover
        .poll_telemetry(Duration::from_millis(60))
        .unwrap()
        .is_none());
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(60) && took < Duration::from_millis(300),
        "{took:?}"
    );
    // On: a wait of one and a half intervals gets the first reading.
    rover.set_telemetry(Switch::On).unwrap();
    let r = rover
        .poll_telemetry(Duration::from_secs_f64(1.5 / SPEED))
        .unwrap()
        .expect("a reading within 1.5 s");
    assert_eq!(index(&r), 0);
    assert_eq!(sim.view().telemetry, Switch::On);

    // The board reboots (a System Reset ends the link, D12): the next poll
    // says so.
    rover.system_reset().unwrap();
    let err = loop {
        match rover.poll_telemetry(Duration::from_millis(20)) {
            Ok(_) => assert!(t0.elapsed() < Duration::from_secs(5)),
            Err(e) => break e,
        }
    };
    assert!(matches!(err, Error::LinkLost), "{err:?}");
}

#[test]
fn over_the_uart_it_is_a_usage_error() {
    let sim = SimHandle::default().with_speed(SPEED);
    let mut rover = Rover::new(sim.transport()).with_config(sim.client_config());
    let err = rover.poll_telemetry(Duration::from_secs(1)).unwrap_err();
    assert!(matches!(err, Error::Usage(_)), "{err:?}");
    assert_eq!(err.kind(), roverhat::ErrorKind::Usage);
    assert!(err.to_string().contains("read_sensors"), "{err}");
}
