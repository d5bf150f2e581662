//! Event wiring of `dashboard` and `teleop` without a terminal: the app
//! loop runs against the SDK's fake board and the in-process twin, driven
//! by synthetic events, and every action must reach the board as the
//! right command.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use roverhat::sim::{Role, SimHandle, TwinConfig};
use roverhat::testing::FakeDevice;
use roverhat::{Command, CommandId, Rover, Switch, Throttle, Timeout};
use roverhat_protocol::frame::SensorBlock;
use roverhat_tui::{App, Event, Key, KeyCode, Rgb, Teleop, TeleopConfig, View};

use roverhat_cli::keys::{Input, NoInput};
use roverhat_cli::session::{Ended, Flow, Session, SessionConfig};
use roverhat_cli::Exit;

fn key(c: char) -> Event {
    Event::Key(Key::char(c))
}

fn teleop_session(device: &FakeDevice) -> Session {
    let app = App::new()
        .with_view(View::Teleop)
        .with_teleop(Teleop::default());
    let mut s = Session::new(
        Rover::new(device.transport()),
        None,
        app,
        SessionConfig::teleop(),
    );
    s.begin().unwrap();
    s
}

/// The commands the device received, decoded.
fn commands(device: &FakeDevice) -> Vec<Command> {
    device
        .received()
        .iter()
        .map(|f| Command::decode(f.command_id, &f.mailbox).unwrap())
        .collect()
}

fn drives(device: &FakeDevice) -> Vec<[i8; 4]> {
    commands(device)
        .into_iter()
        .filter_map(|c| match c {
            Command::SetAllFinite(m) => Some(m.map(|x| x.throttle.get())),
            _ => None,
        })
        .collect()
}

/// Runs turns without input for `d`.
fn run_for(s: &mut Session, d: Duration) {
    let end = Instant::now() + d;
    while Instant::now() < end {
        let left = end.saturating_duration_since(Instant::now());
        assert_eq!(
            s.turn(&mut NoInput, left.min(Duration::from_millis(20)))
                .unwrap(),
            Flow::Continue
        );
    }
}

#[test]
fn a_drive_key_reaches_the_board_as_0x0014_with_the_dead_man_timeout() {
    let device = FakeDevice::new();
    let mut s = teleop_session(&device);
    assert_eq!(s.handle(key('w')).unwrap(), Flow::Continue);
    assert_eq!(
        device.motors(),
        [50, 0, 50, 0],
        "tank: W drives the left side"
    );
    let last = *commands(&device).last().unwrap();
    let Command::SetAllFinite(m) = last else {
        panic!("{last:?}");
    };
    for motor in m {
        let Timeout::After(ms) = motor.timeout else {
            panic!("{motor:?}");
        };
        assert_eq!(ms.get(), 250, "every motor carries the 250 ms timeout");
    }
    assert_eq!(
        s.handle(Event::Key(Key::new(KeyCode::Up))).unwrap(),
        Flow::Continue
    );
    assert_eq!(device.motors(), [50, 50, 50, 50]);
    // Speed 8 at once, then arcade.
    s.handle(key('8')).unwrap();
    assert_eq!(device.motors(), [80; 4]);
    s.handle(key('m')).unwrap();
    s.handle(key('d')).unwrap();
    assert_eq!(device.motors(), [80, -80, 80, -80], "arcade: D spins right");
}

#[test]
fn refreshes_keep_coming_and_space_kills_at_once() {
    let device = FakeDevice::new();
    let mut s = teleop_session(&device);
    s.handle(key('w')).unwrap();
    let before = drives(&device).len();
    run_for(&mut s, Duration::from_millis(450));
    let refreshes = drives(&device).len() - before;
    // 100 ms cadence: 4 in 450 ms (a slow machine may give 3).
    assert!((3..=6).contains(&refreshes), "{refreshes}");
    assert!(drives(&device)
        .iter()
        .rev()
        .take(3)
        .all(|d| *d == [50, 0, 50, 0]));
    assert_eq!(
        device.motors(),
        [50, 0, 50, 0],
        "still driving: the key is held"
    );

    s.handle(key(' ')).unwrap();
    assert_eq!(device.received_ids().last(), Some(&CommandId::KillAll));
    assert_eq!(device.motors(), [0; 4]);
    // The refreshes after a kill drive nothing.
    run_for(&mut s, Duration::from_millis(150));
    assert_eq!(drives(&device).last(), Some(&[0; 4]));
    assert!(!s.app().should_quit());
}

#[test]
fn quit_kills_first_then_puts_telemetry_back() {
    let device = FakeDevice::new();
    let mut s = Session::new(
        Rover::new(device.transport()),
        None,
        App::new(),
        SessionConfig::dashboard(),
    );
    s.begin().unwrap();
    assert!(device.telemetry_enabled(), "the dashboard turns it on");
    assert_eq!(s.telemetry_was_off(), Some(true));
    // t toggles: off, then on again.
    s.handle(key('t')).unwrap();
    assert!(!device.telemetry_enabled());
    assert!(!s.app().device_info().telemetry);
    s.handle(key('t')).unwrap();
    assert!(device.telemetry_enabled());
    // No teleop: drive keys do nothing, `e` turns driving on.
    s.handle(key('w')).unwrap();
    assert_eq!(device.motors(), [0; 4]);
    assert!(s.can_enable_driving());
    s.handle(key('e')).unwrap();
    assert!(s.app().teleop().is_some() && !s.can_enable_driving());
    s.handle(key('w')).unwrap();
    assert_eq!(device.motors(), [50, 0, 50, 0]);

    assert_eq!(s.handle(key('q')).unwrap(), Flow::End(Ended::Quit));
    let n = device.received_ids().len();
    s.finish().unwrap();
    let ids = device.received_ids();
    assert_eq!(ids[n - 1], CommandId::KillAll, "q sent Kill All Motors");
    assert_eq!(
        &ids[n..],
        &[CommandId::ControlTelemetry],
        "then only telemetry off, no second kill"
    );
    assert!(!device.telemetry_enabled());
    assert_eq!(device.motors(), [0; 4]);
    // Nothing after finishing.
    s.finish().unwrap();
    assert_eq!(device.received_ids().len(), n + 1);
}

#[test]
fn ctrl_c_esc_and_the_end_of_a_script_all_stop_the_motors() {
    for quit in [
        Event::Key(Key::ctrl('c')),
        Event::Key(Key::new(KeyCode::Esc)),
        key('q'),
    ] {
        let device = FakeDevice::new();
        let mut s = teleop_session(&device);
        s.handle(key('s')).unwrap();
        assert_eq!(device.motors(), [-50, 0, -50, 0]);
        assert_eq!(s.handle(quit).unwrap(), Flow::End(Ended::Quit), "{quit:?}");
        assert_eq!(device.received_ids().last(), Some(&CommandId::KillAll));
        assert_eq!(device.motors(), [0; 4]);
    }
}

#[test]
fn sensor_samples_reach_the_charts_with_the_commanded_throttles() {
    let device = FakeDevice::new();
    // The TOF sensor sits on the MODI module (D14).
    device.set_modi(roverhat::Switch::On);
    device.set_sensors(SensorBlock {
        accel: [0, 0, 4098],
        gyro: [2000, 0, 0],
        tof_mm: 300,
        currents: [0.0; 4],
    });
    let app = App::new().with_teleop(Teleop::default());
    let mut s = Session::new(
        Rover::new(device.transport()),
        None,
        app,
        SessionConfig::dashboard(),
    );
    s.begin().unwrap();
    s.handle(key('w')).unwrap();
    run_for(&mut s, Duration::from_millis(300));
    let history = s.app().history();
    // Polls at 20 Hz plus the drive answers.
    assert!(history.len() >= 5, "{}", history.len());
    let (_, latest) = history.latest().unwrap();
    assert!((latest.accel_g[2] - 1.0).abs() < 0.01);
    assert!((latest.gyro_dps[0] - 35.0).abs() < 0.01);
    assert_eq!(latest.tof_mm, Some(300));
    // The fake board draws current on the motors that run.
    assert!(
        latest.current_a[0] > 0.1 && latest.current_a[1] == 0.0,
        "{latest:?}"
    );
    assert_eq!(latest.throttle.map(Throttle::get), [50, 0, 50, 0]);
    let link = s.app().link_stats().unwrap();
    assert!(link.commands_per_sec > 10.0, "{link:?}");
    assert!(link.latency_p50.is_some() && link.latency_p99.is_some());
    assert!(
        s.app().device_info().transport.contains("fake"),
        "{:?}",
        s.app().device_info()
    );
}

#[test]
fn timeouts_are_counted_and_a_lost_link_ends_with_status_3() {
    let device = FakeDevice::new();
    let mut s = teleop_session(&device);
    device.drop_responses(3);
    // The three attempts of one drive go unanswered: counted, not fatal.
    assert_eq!(s.handle(key('w')).unwrap(), Flow::Continue);
    assert_eq!(s.counts().1, 1);
    assert!(s.last_error().unwrap().contains("no response"));
    s.turn(&mut NoInput, Duration::from_millis(5)).unwrap();
    assert_eq!(s.app().link_stats().unwrap().timeouts, 3);
    // The cable is pulled.
    device.unplug();
    let err = loop {
        match s.turn(&mut NoInput, Duration::from_millis(20)) {
            Ok(Flow::Continue) => {}
            Ok(other) => panic!("{other:?}"),
            Err(e) => break e,
        }
    };
    assert_eq!(err.exit(), Exit::Transport, "{err}");
    assert!(s.finish().is_err(), "the kill cannot reach the board");
}

struct Panicking;

impl Input for Panicking {
    fn next_event(&mut self, _: Duration) -> std::io::Result<Option<Event>> {
        panic!("the input broke");
    }
}

#[test]
fn a_panic_in_the_loop_still_stops_the_motors() {
    let device = FakeDevice::new();
    let result = catch_unwind(AssertUnwindSafe(|| {
        let mut s = teleop_session(&device);
        s.handle(key('w')).unwrap();
        assert_eq!(device.motors(), [50, 0, 50, 0]);
        let _ = s.turn(&mut Panicking, Duration::from_millis(10));
    }));
    assert!(result.is_err());
    assert_eq!(device.received_ids().last(), Some(&CommandId::KillAll));
    assert_eq!(device.motors(), [0; 4]);
}

#[test]
fn against_the_twin_role_leds_and_the_dead_man() {
    let twin = SimHandle::new(TwinConfig::default()).unwrap();
    let app = App::new().with_teleop(Teleop::default());
    let mut s = Session::new(
        Rover::new(twin.transport()),
        Some(twin.clone()),
        app,
        SessionConfig::dashboard(),
    );
    s.begin().unwrap();
    let info = s.app().device_info().clone();
    assert_eq!(info.role.map(|r| r.name()), Some("Central"));
    // Central: LED 1 blue from boot (then 2 as it scans), no bond yet.
    let leds = info.leds.unwrap();
    assert_eq!(leds[0], Rgb::BLUE, "{leds:?}");
    assert_eq!(leds[3], Rgb::OFF, "{leds:?}");
    assert!(info.telemetry);

    s.handle(Event::Key(Key::new(KeyCode::Up))).unwrap();
    s.handle(key('w')).unwrap();
    assert_eq!(twin.view().throttles, [50; 4]);
    run_for(&mut s, Duration::from_millis(250));
    assert_eq!(twin.view().throttles, [50; 4], "refreshed");
    let (_, latest) = *s.app().history().latest().unwrap();
    assert!((latest.accel_g[2] - 1.0).abs() < 0.2, "{latest:?}");
    assert!(
        latest.current_a.iter().any(|c| c.abs() > 0.01),
        "{latest:?}"
    );

    // The host freezes: no more refreshes. The twin stops by itself within
    // the 250 ms motor timeout.
    let frozen = Instant::now();
    while twin.view().throttles != [0; 4] {
        assert!(
            frozen.elapsed() < Duration::from_millis(400),
            "still driving"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let stop = frozen.elapsed();
    assert!(stop <= Duration::from_millis(260), "{stop:?}");
    s.finish().unwrap();
    assert_eq!(twin.view().throttles, [0; 4]);
}

#[test]
fn over_ble_the_charts_fill_from_notifications_as_they_arrive() {
    // A Peripheral-role twin at ten times real time: one telemetry
    // interval (D15) is 100 ms of wall time.
    let twin = SimHandle::new(TwinConfig::default().with_role(Role::Peripheral))
        .unwrap()
        .with_speed(10.0);
    let rover = Rover::over_ble(twin.ble_link()).with_config(twin.client_config());
    // The board's motor timeouts run in its own time (D8): ten times the
    // default 250 ms keeps the motors going between the 100 ms refreshes.
    let config = SessionConfig {
        drive_on_key: Some(TeleopConfig::default().motor_timeout(Duration::from_millis(2500))),
        ..SessionConfig::dashboard()
    };
    let mut s = Session::new(rover, Some(twin.clone()), App::new(), config);
    s.begin().unwrap();
    assert_eq!(
        twin.view().telemetry,
        Switch::On,
        "the dashboard turns it on"
    );
    assert!(s.app().device_info().telemetry);
    assert_eq!(
        s.app().device_info().role.map(|r| r.name()),
        Some("Peripheral")
    );
    assert!(s.app().history().is_empty());

    // Ticks only. Readings at 1.1, 2.1, 3.1 and 4.1 virtual seconds.
    run_for(&mut s, Duration::from_millis(460));
    let history = s.app().history();
    assert!((3..=5).contains(&history.len()), "{}", history.len());
    // No NOP polling over BLE: Control Telemetry was the only command.
    assert_eq!(s.rover().stats().commands_sent, 1);
    assert_eq!(s.counts(), (1, 0));
    // Each reading is charted when its notification arrives, not in a
    // batch: no two arrive together, and on average they are one interval
    // apart. A loaded machine delays a single arrival by tens of
    // milliseconds (then the next gap is as much shorter), so the bounds of
    // one gap are wide and the mean is held tight.
    let times: Vec<Duration> = history.iter().map(|(t, _)| *t).collect();
    for pair in times.windows(2) {
        let gap = pair[1] - pair[0];
        assert!(
            gap >= Duration::from_millis(20) && gap <= Duration::from_millis(200),
            "{times:?}"
        );
    }
    if let (Some(first), Some(last)) = (times.first(), times.last()) {
        let intervals = u32::try_from(times.len() - 1).unwrap();
        let mean = (*last - *first) / intervals;
        assert!(
            mean >= Duration::from_millis(80) && mean <= Duration::from_millis(120),
            "{times:?}"
        );
    }
    for (_, sample) in history.iter() {
        assert!((sample.accel_g[2] - 1.0).abs() < 0.1, "{sample:?}");
        assert_eq!(sample.tof_mm, None, "MODI off (D14)");
    }
    let before = history.len();

    // Driving from the dashboard, spinning in place (tank: W the left side
    // forward, Down the right side back): refreshes go out every 100 ms
    // (real), and the readings that arrive while they wait for their
    // answers are charted too, with the throttles commanded.
    s.handle(key('e')).unwrap();
    s.handle(key('w')).unwrap();
    s.handle(Event::Key(Key::new(KeyCode::Down))).unwrap();
    assert_eq!(twin.view().throttles, [50, -50, 50, -50]);
    run_for(&mut s, Duration::from_millis(420));
    let history = s.app().history();
    assert!(
        history.len() >= before + 3,
        "{before} then {}",
        history.len()
    );
    let (_, latest) = *history.latest().unwrap();
    assert_eq!(latest.throttle.map(Throttle::get), [50, -50, 50, -50]);
    // Packet 2 (currents, signed with the drive, D16) and packet 1 (the
    // turn about Z) of the same interval.
    let c = latest.current_a;
    assert!(c[0] > 0.01 && c[2] > 0.01, "{latest:?}");
    assert!(c[1] < -0.01 && c[3] < -0.01, "{latest:?}");
    assert!(latest.gyro_dps[2].abs() > 1.0, "{latest:?}");
    assert_eq!(s.rover().stats().telemetry_unpaired, 0);
    let (sent, failed) = s.counts();
    assert!(sent >= 4 && failed == 0, "{sent} sent, {failed} failed");

    s.finish().unwrap();
    let view = twin.view();
    assert_eq!(view.throttles, [0; 4]);
    assert_eq!(view.telemetry, Switch::Off, "put back as found");
}

#[test]
fn over_ble_a_lost_link_ends_the_dashboard_with_status_3() {
    let twin = SimHandle::new(TwinConfig::default().with_role(Role::Peripheral))
        .unwrap()
        .with_speed(10.0);
    let rover = Rover::over_ble(twin.ble_link()).with_config(twin.client_config());
    let mut s = Session::new(
        rover,
        Some(twin.clone()),
        App::new(),
        SessionConfig::dashboard(),
    );
    s.begin().unwrap();
    run_for(&mut s, Duration::from_millis(150));
    assert!(!s.app().history().is_empty());
    // The board reboots: it drops the BLE link (D12).
    twin.with_twin(roverhat::sim::Twin::reset);
    let start = Instant::now();
    let err = loop {
        assert!(start.elapsed() < Duration::from_secs(2), "still going");
        match s.turn(&mut NoInput, Duration::from_millis(20)) {
            Ok(Flow::Continue) => {}
            Ok(other) => panic!("{other:?}"),
            Err(e) => break e,
        }
    };
    assert_eq!(err.exit(), Exit::Transport, "{err}");
}
