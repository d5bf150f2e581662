//! The SDK against the in-process twin: commands over `SimTransport`, the
//! reset window waited out, telemetry with real sensor values; over
//! `SimBleLink` a command and telemetry notifications; the Central role's
//! controller.

use std::time::{Duration, Instant};

use roverhat::sim::{BleState, Role, SimHandle, TwinConfig};
use roverhat::{
    BleLink, CsaGain, Error, LinkState, Motor, Rover, Switch, Throttle, TimedThrottle, Timeout,
};

fn t(p: i64) -> Throttle {
    Throttle::new(p).unwrap()
}

#[test]
fn commands_over_the_uart() {
    let sim = SimHandle::new(TwinConfig::default().with_seed(2)).unwrap();
    assert_eq!(sim.speed(), 1.0);
    let mut rover = Rover::new(sim.transport()).with_config(sim.client_config());
    rover.set_motor(Motor::M1, t(40)).unwrap();
    rover.set_motors_34([t(-20), t(20)]).unwrap();
    assert_eq!(sim.view().throttles, [40, 0, -20, 20]);
    rover.kill().unwrap();
    assert_eq!(sim.view().throttles, [0; 4]);
    // Bad parameters never reach the motors (D6).
    let mut mb = [0u8; 20];
    mb[0] = 150;
    assert!(matches!(
        rover.send_raw(0x0003, mb),
        Err(Error::InvalidParam { .. })
    ));
    // Unknown ids answer INV_CMD (D5).
    assert!(matches!(
        rover.send_raw(0x0042, [0; 20]),
        Err(Error::InvalidCommand { .. })
    ));
    // A finite throttle stops on its own (D8), in the twin's time.
    let m = TimedThrottle::new(t(60), Timeout::millis(150).unwrap());
    rover.set_all_finite([m; 4]).unwrap();
    assert_eq!(sim.view().throttles, [60; 4]);
    let v = sim
        .wait_for(Duration::from_secs(2), |v| v.throttles == [0; 4])
        .expect("the timeout ran out");
    assert!(v.pose.x_m > 1.5, "it moved forward first: {:?}", v.pose);
    assert_eq!(rover.stats().responses, 6);
    assert_eq!(sim.view().counters.frames_accepted, 6);
}

#[test]
fn the_reset_window_is_waited_out() {
    // Five times real time: the 1 s System Reset window is 200 ms of wall
    // time, and the client's waits are scaled to match.
    let sim = SimHandle::default().with_speed(5.0);
    let mut rover = Rover::new(sim.transport()).with_config(sim.client_config());
    rover.set_telemetry(Switch::On).unwrap();
    rover.system_reset().unwrap();
    let start = Instant::now();
    // BUSY during the window (D10); the client waits and sends again.
    rover.set_all([t(30); 4]).unwrap();
    assert!(
        start.elapsed() >= Duration::from_millis(150),
        "{:?}",
        start.elapsed()
    );
    assert!(rover.stats().busy >= 1, "{:?}", rover.stats());
    assert_eq!(rover.stats().resets_seen, 1);
    let view = sim.view();
    assert_eq!(view.throttles, [30; 4]);
    assert_eq!(view.counters.resets, 2, "power-on and System Reset");
    // The client turned telemetry back on after the reset (D12).
    assert_eq!(view.telemetry, Switch::On);

    // A reset someone else asked for: the client sees BUSY and waits too.
    let f = roverhat::protocol::frame::CommandFrame::new(
        roverhat::CommandId::SetCsaGains,
        roverhat::Command::SetCsaGains([CsaGain::G1; 4]).encode_mailbox(),
    )
    .to_bytes();
    // The other host takes its own answer.
    let answer = sim.with_twin(|tw| {
        tw.uart_input(tw.now(), &f);
        tw.take_uart_output()
    });
    assert_eq!(answer.len(), 39);
    rover.set_motor(Motor::M2, t(10)).unwrap();
    let view = sim.view();
    assert_eq!(view.settings.gains, [CsaGain::G1; 4]);
    assert_eq!(view.throttles, [0, 10, 0, 0]);
}

#[test]
fn telemetry_readings_are_real_sensor_values() {
    let sim = SimHandle::default().with_speed(4.0);
    let mut rover = Rover::new(sim.transport()).with_config(sim.client_config());
    let reading = {
        let mut stream = rover.telemetry(Duration::from_millis(5)).unwrap();
        let first = stream.next().unwrap().unwrap();
        // At rest and level: +1 g on Z, nothing on X and Y, no rotation.
        let a = first.accel_mps2();
        assert!((a[2] - 9.81).abs() < 0.3, "{a:?}");
        assert!(a[0].abs() < 0.3 && a[1].abs() < 0.3, "{a:?}");
        assert!(first.gyro_rad_s().iter().all(|g| g.abs() < 0.05));
        assert_eq!(first.tof_mm(), 0, "MODI off (D14)");
        stream.rover().set_all([t(80); 4]).unwrap();
        std::thread::sleep(Duration::from_millis(100));
        stream.next().unwrap().unwrap()
    };
    // Driving: current through every motor, signed forward.
    assert!(
        reading.currents_a().iter().all(|&c| c > 0.02),
        "{reading:?}"
    );
    assert!(sim.view().speed_mps > 0.05);
    rover.kill().unwrap();
}

fn peripheral(speed: f64) -> SimHandle {
    SimHandle::new(TwinConfig::default().with_role(Role::Peripheral))
        .unwrap()
        .with_speed(speed)
}

#[test]
fn a_command_and_telemetry_over_ble() {
    let sim = peripheral(10.0);
    let link = sim.ble_link();
    assert_eq!(link.state(), LinkState::Connected);
    assert!(sim.view().host_connected);
    assert_eq!(sim.view().ble, BleState::Paired);
    let mut rover = Rover::over_ble(link).with_config(sim.client_config());
    rover.set_all([t(25); 4]).unwrap();
    assert_eq!(sim.view().throttles, [25; 4]);
    // Notifications once a (virtual) second, paired by index (D15).
    let (a, b) = {
        let mut stream = rover.telemetry(Duration::ZERO).unwrap();
        let a = stream.next().unwrap().unwrap();
        (a, stream.next().unwrap().unwrap())
    };
    match (a.source, b.source) {
        (roverhat::Source::Ble { index: i }, roverhat::Source::Ble { index: j }) => {
            assert_eq!(j, i.wrapping_add(1));
        }
        other => panic!("{other:?}"),
    }
    assert!((a.accel_mps2()[2] - 9.81).abs() < 1.0, "{a:?}");
    assert!(b.currents_a().iter().all(|&c| c > 0.0), "{b:?}");
    rover.kill().unwrap();
}

#[test]
fn ble_link_loss_is_reported_and_stops_the_motors() {
    let sim = peripheral(1.0);
    let mut link = sim.ble_link();
    link.write_mailbox(&[
        50, 50, 50, 50, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    ])
    .unwrap();
    link.write_command([0x13, 0x00]).unwrap();
    let n = link
        .recv(Instant::now() + Duration::from_millis(50))
        .unwrap()
        .unwrap();
    assert_eq!(n.value, [0x13, 0x00, 0x00, 0x00]);
    assert_eq!(sim.view().throttles, [50; 4]);
    assert!(link.disconnect());
    assert_eq!(sim.view().throttles, [0; 4], "D21");
    assert_eq!(link.state(), LinkState::Disconnected);
    let mut rover = Rover::over_ble(link);
    assert!(matches!(rover.nop(), Err(Error::LinkLost)));
    // A new link connects again.
    let mut rover = Rover::over_ble(sim.ble_link());
    rover.nop().unwrap();

    // On a Central-role board there is nothing to connect to.
    let central = SimHandle::default();
    let mut link = central.ble_link();
    assert_eq!(link.state(), LinkState::Disconnected);
    let e = link.write_command([0x16, 0]).unwrap_err().to_string();
    assert!(e.contains("Central role"), "{e}");
}

#[test]
fn the_game_controller_drives_the_central_role() {
    let sim = SimHandle::default().with_speed(10.0);
    let pad = sim.controller();
    pad.connect().unwrap();
    assert!(pad.wait_ready(Duration::from_secs(2)));
    assert_eq!(sim.view().ble, BleState::Encrypted);
    pad.report(0, 16384, 0, 16384).unwrap();
    assert_eq!(sim.view().throttles, [50; 4]);
    assert!(pad.disconnect());
    assert_eq!(sim.view().throttles, [0; 4], "D21");
    assert!(pad.report(0, 1, 0, 1).is_err());
    // The Peripheral role has no controller.
    assert!(peripheral(1.0).controller().connect().is_err());
}
