//! The client over BLE (D22), through the fake device's `BleLink`:
//! mailbox and command writes, Command Response notifications, stale and
//! mangled notifications, telemetry pairing (D15) and link loss (D21).

use crate::common;

use std::time::{Duration, Instant};

use common::{ble, t};
use roverhat::protocol::ble::Telemetry;
use roverhat::protocol::frame::SensorBlock;
use roverhat::{
    BleLink, CommandId, Error, LinkKind, LinkState, Motor, Notification, Peripheral, ResponseCode,
    Source, Switch,
};

#[test]
fn commands_go_as_mailbox_then_command_writes() {
    let (device, mut rover) = ble();
    assert_eq!(rover.link_kind(), LinkKind::Ble);
    let reply = rover.set_motors_12([t(50), t(-100)]).unwrap();
    assert_eq!(reply.command, CommandId::SetMotors12);
    assert!(reply.reading.is_none(), "BLE responses carry no sensors");
    assert_eq!(device.motors(), [50, -100, 0, 0]);
    let frame = *device.received().last().unwrap();
    assert_eq!(frame.command_id, CommandId::SetMotors12);
    assert_eq!(frame.mailbox[..3], [0x32, 0x9C, 0x00]);
    rover.set_motor(Motor::M4, t(7)).unwrap();
    rover.kill().unwrap();
    rover.nop().unwrap();
    assert_eq!(device.motors(), [0; 4]);
    assert_eq!(rover.stats().responses, 4);
}

#[test]
fn response_codes_over_ble() {
    let (device, mut rover) = ble();
    let mut mb = [0u8; 20];
    mb[0] = 7; // CSA gain code 7 (D9)
    let err = rover.send_raw(CommandId::SetCsaGains, mb).unwrap_err();
    assert!(matches!(err, Error::InvalidParam { .. }), "{err:?}");
    let err = rover.send_raw(0x0099u16, [0; 20]).unwrap_err();
    assert!(matches!(err, Error::InvalidCommand { .. }), "{err:?}");
    device.force_codes([ResponseCode::Failure]);
    assert!(matches!(rover.nop(), Err(Error::Failure { .. })));
}

#[test]
fn stale_and_mangled_notifications_are_skipped() {
    let (device, mut rover) = ble();
    // Left over from before the command: drained first.
    device.inject_notification(Notification::command_response(&[0x07, 0, 0, 0]));
    // Arrives after the command, before its answer.
    device.stale_response_before_next(CommandId::SetAll);
    rover.nop().unwrap();
    assert_eq!(rover.stats().stale_responses, 2);
    // A mangled answer: dropped, the command retried.
    device.corrupt_responses(1);
    let reply = rover.set_all([t(10); 4]).unwrap();
    assert_eq!(reply.attempts, 2);
    assert_eq!(rover.stats().crc_drops, 1);
    // Lost answers: retried, then NoResponse.
    device.drop_responses(5);
    let err = rover.nop().unwrap_err();
    assert!(
        matches!(err, Error::NoResponse { attempts: 3, .. }),
        "{err:?}"
    );
}

#[test]
fn telemetry_pairs_packets_by_index() {
    let (device, mut rover) = ble();
    device.set_modi(Switch::On);
    device.set_sensors(SensorBlock {
        accel: [0, 4098, 0],
        gyro: [0, 0, 100],
        tof_mm: 150,
        currents: [0.0; 4],
    });
    rover.set_all([t(100), t(0), t(-50), t(0)]).unwrap();
    let t0 = Instant::now();
    let readings: Vec<_> = rover
        .telemetry(Duration::from_secs(1))
        .unwrap()
        .take(3)
        .collect::<Result<_, _>>()
        .unwrap();
    // Every 40 ms in the short timing; three readings in well under 1 s.
    assert!(t0.elapsed() < Duration::from_millis(600));
    let idx: Vec<_> = readings
        .iter()
        .map(|r| match r.source {
            Source::Ble { index } => index,
            Source::Uart => panic!("not a BLE reading"),
        })
        .collect();
    assert_eq!(idx, [0, 1, 2]);
    for r in &readings {
        assert_eq!(r.tof_mm(), 150);
        assert!((r.accel_mps2()[1] - 9.8057).abs() < 1e-3);
        // Gain 3 clamps at 0.825 A (D16); the fake draws 0.6 A at 100 %.
        assert!((r.current_a(Motor::M1) - 0.6).abs() < 1e-6);
        assert!((r.current_a(Motor::M3) + 0.3).abs() < 1e-6);
    }
    assert_eq!(rover.stats().telemetry_readings, 3);
}

#[test]
fn unpaired_packets_are_counted_and_skipped() {
    let (device, mut rover) = ble();
    let mut stream = rover.telemetry(Duration::from_secs(1)).unwrap();
    // A packet 1 whose packet 2 never comes, with an index far from the
    // fake's own.
    let lone = Telemetry::Imu {
        index: 200,
        accel: [1, 1, 1],
        gyro: [0; 3],
        tof_mm: 0,
    };
    device.inject_notification(Notification::unsolicited(&lone.to_bytes()));
    // Junk on Unsolicited Data: unknown packet id 9.
    let mut junk = [0u8; 20];
    junk[0] = 9;
    device.inject_notification(Notification::unsolicited(&junk));
    let r = stream.next().unwrap().unwrap();
    assert!(matches!(r.source, Source::Ble { index: 0 }));
    assert!(stream.unpaired() >= 1);
    assert!(rover.stats().telemetry_unpaired >= 1);
    assert_eq!(rover.stats().crc_drops, 1);
}

#[test]
fn telemetry_arriving_during_commands_is_kept() {
    let (_device, mut rover) = ble();
    rover.set_telemetry(Switch::On).unwrap();
    // Keep the link busy with commands for a few intervals.
    let until = Instant::now() + Duration::from_millis(130);
    while Instant::now() < until {
        rover.nop().unwrap();
    }
    let mut stream = rover.telemetry(Duration::from_secs(1)).unwrap();
    let t0 = Instant::now();
    let r = stream.next().unwrap().unwrap();
    // Already queued: no wait for the next interval.
    assert!(
        t0.elapsed() < Duration::from_millis(15),
        "{:?}",
        t0.elapsed()
    );
    assert!(matches!(r.source, Source::Ble { index: 0 }));
}

#[test]
fn no_telemetry_in_time_is_an_error() {
    let (device, mut rover) = ble();
    let mut stream = rover
        .telemetry(Duration::from_secs(1))
        .unwrap()
        .max_wait(Duration::from_millis(30));
    // Turn it off behind the stream's back.
    stream.rover().set_telemetry(Switch::Off).unwrap();
    assert!(!device.telemetry_enabled());
    let err = stream.next().unwrap().unwrap_err();
    assert!(matches!(err, Error::NoTelemetry { .. }), "{err:?}");
    assert_eq!(err.kind(), roverhat::ErrorKind::Transport);
}

#[test]
fn link_loss_is_link_lost_and_stops_the_motors() {
    let (device, mut rover) = ble();
    rover.set_all([t(60); 4]).unwrap();
    device.lose_ble_link();
    // D21: the board stops every motor when the link drops.
    assert_eq!(device.motors(), [0; 4]);
    let err = rover.nop().unwrap_err();
    assert!(matches!(err, Error::LinkLost), "{err:?}");
    assert_eq!(err.kind(), roverhat::ErrorKind::Transport);
    assert!(err.hint().unwrap_or("").contains("reconnect"));
}

#[test]
fn link_loss_ends_a_telemetry_stream() {
    let (device, mut rover) = ble();
    let mut stream = rover.telemetry(Duration::from_secs(1)).unwrap();
    stream.next().unwrap().unwrap();
    device.lose_ble_link();
    assert!(matches!(stream.next(), Some(Err(Error::LinkLost))));
}

#[test]
fn a_reset_over_ble_ends_the_link() {
    let (device, mut rover) = ble();
    rover.set_peripheral(Peripheral::Modi, Switch::On).unwrap();
    std::thread::sleep(Duration::from_millis(140));
    // The board rebooted: the host has to reconnect.
    assert!(matches!(rover.nop(), Err(Error::LinkLost)));
    assert_eq!(device.resets(), 1);
    let mut rover = roverhat::Rover::over_ble(device.ble_link());
    rover.nop().unwrap();
}

#[test]
fn the_fake_link_reports_its_state() {
    let device = roverhat::testing::FakeDevice::new();
    let mut link = device.ble_link();
    assert_eq!(link.state(), LinkState::Connected);
    assert_eq!(link.recv(Instant::now()).unwrap(), None);
    device.lose_ble_link();
    assert_eq!(link.state(), LinkState::Disconnected);
    assert!(link.write_mailbox(&[0; 20]).is_err());
}

#[test]
fn poll_telemetry_hands_out_what_arrived_during_commands() {
    let (device, mut rover) = ble();
    rover.set_telemetry(Switch::On).unwrap();
    let on = Instant::now();
    assert!(rover.poll_telemetry(Duration::ZERO).unwrap().is_none());
    // Commands only for three 40 ms intervals: pairs complete at 50, 90
    // and 130 ms, the next at 170 ms.
    while on.elapsed() < Duration::from_millis(150) {
        rover.nop().unwrap();
    }
    let t0 = Instant::now();
    let mut readings = Vec::new();
    while let Some(r) = rover.poll_telemetry(Duration::ZERO).unwrap() {
        readings.push(r);
    }
    assert!(
        t0.elapsed() < Duration::from_millis(15),
        "{:?}",
        t0.elapsed()
    );
    let idx: Vec<_> = readings
        .iter()
        .map(|r| match r.source {
            Source::Ble { index } => index,
            Source::Uart => panic!("not a BLE reading"),
        })
        .collect();
    assert_eq!(idx, [0, 1, 2]);
    // Each reading carries the time its notification came, not the poll's.
    for (n, r) in readings.iter().enumerate() {
        let ms = r.at.saturating_duration_since(on).as_millis();
        let expect = 50 + 40 * n as u128;
        assert!(ms + 5 >= expect && ms < expect + 25, "{n}: {ms} ms");
    }
    assert_eq!(rover.stats().telemetry_readings, 3);
    // A stream on the same client goes on from there.
    let r = rover
        .telemetry(Duration::from_secs(1))
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    assert!(matches!(r.source, Source::Ble { index: 3 }), "{r:?}");

    device.lose_ble_link();
    let err = rover.poll_telemetry(Duration::from_millis(10)).unwrap_err();
    assert!(matches!(err, Error::LinkLost), "{err:?}");
}

#[test]
fn poll_telemetry_skips_lone_packets() {
    let (device, mut rover) = ble();
    rover.set_telemetry(Switch::On).unwrap();
    let lone = Telemetry::Currents {
        index: 77,
        currents: [0.1; 4],
    };
    device.inject_notification(Notification::unsolicited(&lone.to_bytes()));
    let r = rover
        .poll_telemetry(Duration::from_millis(200))
        .unwrap()
        .expect("the first real pair");
    assert!(matches!(r.source, Source::Ble { index: 0 }), "{r:?}");
    assert_eq!(rover.stats().telemetry_unpaired, 1);
}
