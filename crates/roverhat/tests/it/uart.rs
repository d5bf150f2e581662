//! The client over a UART byte stream, against the fake device: every
//! command, every response code, stale input, id mismatches, drops,
//! corruption, delays, reset windows and telemetry.

use crate::common;

use std::time::{Duration, Instant};

use common::{short_timing, t, uart};
use roverhat::protocol::frame::SensorBlock;
use roverhat::testing::FakeDevice;
use roverhat::{
    Command, CommandId, Config, CsaGain, DeadZones, Error, Motor, Peripheral, ResponseCode, Rover,
    Source, Switch, TimedThrottle, Timeout,
};

#[test]
fn every_typed_command_reaches_the_device_and_acts() {
    let (device, mut rover) = uart();
    rover.set_motor(Motor::M1, t(10)).unwrap();
    rover.set_motor(Motor::M2, t(-20)).unwrap();
    rover.set_motor(Motor::M3, t(30)).unwrap();
    rover.set_motor(Motor::M4, t(-40)).unwrap();
    assert_eq!(device.motors(), [10, -20, 30, -40]);
    rover.set_motors_12([t(1), t(2)]).unwrap();
    rover.set_motors_34([t(3), t(4)]).unwrap();
    assert_eq!(device.motors(), [1, 2, 3, 4]);
    rover.set_all([t(100), t(-100), t(0), t(50)]).unwrap();
    assert_eq!(device.motors(), [100, -100, 0, 50]);
    rover
        .set_all_finite([
            TimedThrottle::UNCHANGED,
            TimedThrottle::new(t(60), Timeout::Forever),
            TimedThrottle::new(t(70), Timeout::millis(40).unwrap()),
            TimedThrottle::UNCHANGED,
        ])
        .unwrap();
    assert_eq!(device.motors(), [100, 60, 70, 50]);
    std::thread::sleep(Duration::from_millis(60));
    // D8: motor 3 stopped at its timeout, the others are untouched.
    assert_eq!(device.motors(), [100, 60, 0, 50]);
    rover.kill().unwrap();
    assert_eq!(device.motors(), [0; 4]);
    rover.nop().unwrap();
    let dz = DeadZones {
        left_x: 1,
        left_y: 2,
        right_x: 300,
        right_y: 65535,
    };
    rover.set_dead_zones(dz).unwrap();
    assert_eq!(device.dead_zones(), dz);
    rover.set_telemetry(Switch::On).unwrap();
    assert!(device.telemetry_enabled());
    rover.set_telemetry(Switch::Off).unwrap();
    assert!(!device.telemetry_enabled());

    let gains = [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2];
    rover.set_csa_gains(gains).unwrap();
    assert_eq!(device.csa_gains(), gains);
    rover.set_peripheral(Peripheral::Modi, Switch::On).unwrap();
    assert_eq!(device.modi(), Switch::On);
    rover.system_reset().unwrap();

    let ids = device.received_ids();
    for id in [
        CommandId::SetMotor1,
        CommandId::SetMotor2,
        CommandId::SetMotor3,
        CommandId::SetMotor4,
        CommandId::SetMotors12,
        CommandId::SetMotors34,
        CommandId::SetAll,
        CommandId::SetAllFinite,
        CommandId::KillAll,
        CommandId::Nop,
        CommandId::SetDeadZones,
        CommandId::ControlTelemetry,
        CommandId::SetCsaGains,
        CommandId::SetPeripheralState,
        CommandId::SystemReset,
    ] {
        assert!(ids.contains(&id), "{id} never reached the device");
    }
}

#[test]
fn send_and_send_raw_carry_exact_mailboxes() {
    let (device, mut rover) = uart();
    let cmd = Command::SetMotors12([t(50), t(-100)]);
    let reply = rover.send(cmd).unwrap();
    assert_eq!(reply.command, CommandId::SetMotors12);
    assert_eq!(reply.attempts, 1);
    let last = *device.received().last().unwrap();
    // The guide's example frame for 0x0005.
    assert_eq!(
        last.to_bytes()[..8],
        [0xEF, 0xBE, 0xAD, 0xDE, 0x05, 0x00, 0x32, 0x9C]
    );
    let mut mb = [0u8; 20];
    mb[0] = 0x64;
    rover.send_raw(0x0003u16, mb).unwrap();
    assert_eq!(device.motors()[0], 100);
}

#[test]
fn device_codes_are_device_errors() {
    let (device, mut rover) = uart();
    // A real INV_PARAM: throttle 101 (D7); nothing changes (D6).
    let mut mb = [0u8; 20];
    mb[0] = 101;
    let err = rover.send_raw(CommandId::SetMotor1, mb).unwrap_err();
    assert!(
        matches!(
            err,
            Error::InvalidParam {
                command: CommandId::SetMotor1
            }
        ),
        "{err:?}"
    );
    assert_eq!(device.motors(), [0; 4]);
    // A real INV_CMD: unknown id (D5); sent once.
    let before = device.received().len();
    let err = rover.send_raw(0x0042u16, [0; 20]).unwrap_err();
    assert!(matches!(
        err,
        Error::InvalidCommand {
            command: CommandId::Unknown(0x42)
        }
    ));
    assert_eq!(device.received().len(), before + 1);
    // FAILURE (D11) and a code the SDK does not know.
    device.force_codes([ResponseCode::Failure, ResponseCode::Unknown(0x0042)]);
    assert!(matches!(rover.nop().unwrap_err(), Error::Failure { .. }));
    let err = rover.nop().unwrap_err();
    assert!(
        matches!(err, Error::UnknownCode { code: 0x42, .. }),
        "{err:?}"
    );
    for e in [
        Error::InvalidParam {
            command: CommandId::Nop,
        },
        err,
    ] {
        assert_eq!(e.kind(), roverhat::ErrorKind::Device);
    }
    // The link is still fine afterwards.
    rover.nop().unwrap();
}

#[test]
fn stale_input_before_a_command_is_discarded() {
    let (device, mut rover) = uart();
    device.inject_uart(&[0x00, 0xEF, 0xBE, 0x13, 0x37, 0x42, 0xFF]);
    device.inject_response(roverhat::protocol::frame::ResponseFrame::new(
        CommandId::Nop,
        ResponseCode::Success,
        SensorBlock::default(),
    ));
    rover.kill().unwrap();
    let s = rover.stats();
    assert_eq!(s.stale_bytes, 7 + 39);
    assert_eq!(s.responses, 1);
    assert_eq!(s.retries, 0);
}

#[test]
fn noise_inside_the_answer_stream_is_skipped() {
    let (device, mut rover) = uart();
    // Garbage with a false preamble (D3) arrives after the command, just
    // before its answer.
    device.noise_before_next_response(&[0x11, 0xEF, 0xBE, 0xAD, 0xDE, 0x01, 0x02]);
    rover.nop().unwrap();
    let s = rover.stats();
    assert_eq!(s.retries, 0);
    // The false candidate swallows the start of the real frame and fails
    // its checksum; resync finds the real frame inside it.
    assert_eq!(s.crc_drops, 1);
    assert!(s.stale_bytes >= 1, "{s:?}");
}

#[test]
fn a_response_with_another_id_is_stale() {
    let (device, mut rover) = uart();
    device.stale_response_before_next(CommandId::KillAll);
    let reply = rover.set_all([t(5); 4]).unwrap();
    assert_eq!(reply.command, CommandId::SetAll);
    assert_eq!(reply.attempts, 1);
    assert_eq!(rover.stats().stale_responses, 1);
    assert_eq!(device.motors(), [5; 4]);
}

#[test]
fn corrupted_answer_is_dropped_and_the_command_retried() {
    let (device, mut rover) = uart();
    device.corrupt_responses(1);
    let reply = rover.set_all([t(20); 4]).unwrap();
    assert_eq!(reply.attempts, 2);
    let s = rover.stats();
    assert_eq!(
        (s.crc_drops, s.timeouts, s.retries, s.commands_sent),
        (1, 1, 1, 2)
    );
    // The absolute set ran twice, with the same result.
    assert_eq!(device.motors(), [20; 4]);
}

#[test]
fn dropped_answers_are_retried_up_to_the_limit() {
    let (device, mut rover) = uart();
    device.drop_responses(2);
    assert_eq!(rover.nop().unwrap().attempts, 3);
    device.drop_responses(3);
    let t0 = Instant::now();
    let err = rover.nop().unwrap_err();
    assert!(
        matches!(
            err,
            Error::NoResponse {
                attempts: 3,
                command: CommandId::Nop,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(err.kind(), roverhat::ErrorKind::Transport);
    assert!(err.hint().unwrap_or("").contains("115200"));
    // Three attempts of 30 ms, and not much more.
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(90) && took < Duration::from_millis(400),
        "{took:?}"
    );
    assert_eq!(rover.stats().timeouts, 5);
}

#[test]
fn reset_triggering_commands_are_never_repeated() {
    for (cmd, id) in [
        (Command::SystemReset, CommandId::SystemReset),
        (
            Command::SetPeripheralState {
                peripheral: Peripheral::Modi,
                state: Switch::On,
            },
            CommandId::SetPeripheralState,
        ),
        (
            Command::SetCsaGains([CsaGain::G1; 4]),
            CommandId::SetCsaGains,
        ),
    ] {
        let (device, mut rover) = uart();
        device.drop_responses(1);
        let err = rover.send(cmd).unwrap_err();
        assert!(
            matches!(err, Error::NoResponse { attempts: 1, .. }),
            "{err:?}"
        );
        let n = device.received_ids().iter().filter(|i| **i == id).count();
        assert_eq!(n, 1, "{id} sent {n} times");
        // It did run: the device is in its reset window.
        assert!(device.in_reset_window());
    }
}

#[test]
fn late_answer_to_a_timed_out_attempt_is_used_or_discarded() {
    let (device, mut rover) = uart();
    device.delay_responses(Duration::from_millis(45));
    // Attempt 1 times out at 30 ms; its answer arrives at 45 ms, during
    // attempt 2, with the same id.
    let reply = rover.nop().unwrap();
    assert_eq!(reply.attempts, 2);
    device.delay_responses(Duration::ZERO);
    // Attempt 2's own answer arrives later and is thrown away before the
    // next command.
    std::thread::sleep(Duration::from_millis(60));
    rover.set_all([t(9); 4]).unwrap();
    assert!(rover.stats().stale_bytes >= 39, "{:?}", rover.stats());
    assert_eq!(device.motors(), [9; 4]);
}

/// The fake's transport, counting the client's checks for stale input.
struct CountingDiscards {
    inner: roverhat::testing::FakeTransport,
    discards: std::sync::Arc<std::sync::atomic::AtomicU32>,
}

impl roverhat::transport::Transport for CountingDiscards {
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.inner.write_all(bytes)
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> std::io::Result<usize> {
        self.inner.read(buf, deadline)
    }

    fn discard_input(&mut self) -> std::io::Result<usize> {
        self.discards
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.inner.discard_input()
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }
}

#[test]
fn a_quiet_line_is_checked_for_stale_input_only_after_a_timeout() {
    use std::sync::atomic::Ordering::Relaxed;
    let device = FakeDevice::with_timing(common::short_timing());
    let discards = std::sync::Arc::default();
    let transport = CountingDiscards {
        inner: device.transport(),
        discards: std::sync::Arc::clone(&discards),
    };
    let mut rover = Rover::new(transport).with_config(common::short_config());
    // The first command checks; answered cleanly, the next ones need not.
    for _ in 0..3 {
        rover.nop().unwrap();
    }
    assert_eq!(discards.load(Relaxed), 1);
    // A timed-out attempt leaves an answer due: every attempt checks until
    // it has come and gone.
    device.delay_responses(Duration::from_millis(45));
    assert_eq!(rover.nop().unwrap().attempts, 2);
    device.delay_responses(Duration::ZERO);
    assert_eq!(discards.load(Relaxed), 2);
    std::thread::sleep(Duration::from_millis(60));
    rover.set_all([t(9); 4]).unwrap();
    assert_eq!(discards.load(Relaxed), 3);
    assert!(rover.stats().stale_bytes >= 39, "{:?}", rover.stats());
    assert_eq!(device.motors(), [9; 4]);
    // Quiet again.
    rover.nop().unwrap();
    rover.nop().unwrap();
    assert_eq!(discards.load(Relaxed), 3);
}

#[test]
fn busy_during_a_reset_window_then_success_after_it() {
    let (device, mut rover) = uart();
    rover.set_all([t(30); 4]).unwrap();
    let t0 = Instant::now();
    rover.set_peripheral(Peripheral::Modi, Switch::On).unwrap();
    // D10: Kill runs and NOP succeeds inside the window.
    rover.kill().unwrap();
    assert_eq!(device.motors(), [0; 4]);
    rover.nop().unwrap();
    assert!(device.in_reset_window());
    // Anything else is BUSY until the reset; the client waits it out.
    rover.set_all([t(40); 4]).unwrap();
    let took = t0.elapsed();
    assert!(took >= Duration::from_millis(120), "{took:?}");
    assert!(took < Duration::from_millis(400), "{took:?}");
    assert_eq!(device.resets(), 1);
    assert_eq!(device.motors(), [40; 4]);
    assert!(rover.stats().busy >= 1);
    assert_eq!(rover.stats().resets_seen, 1);
    // And keeps working.
    rover.nop().unwrap();
}

#[test]
fn an_unknown_id_in_the_reset_window_is_inv_cmd() {
    // The firmware checks the id first (D5): an unknown one is no
    // command, reset window (D10) or not.
    let (device, mut rover) = uart();
    rover.system_reset().unwrap();
    assert!(device.in_reset_window());
    let err = rover.send_raw(0x0099u16, [0; 20]).unwrap_err();
    assert!(matches!(err, Error::InvalidCommand { .. }), "{err:?}");
    assert!(device.in_reset_window(), "answered at once, not waited out");
    assert_eq!(rover.stats().busy, 0);
}

#[test]
fn a_reset_announced_only_by_busy_is_waited_out() {
    let (device, mut rover) = uart();
    // Another host's reset (D24): the client did not see it coming.
    device.schedule_reset(Duration::from_millis(100));
    rover.set_motor(Motor::M2, t(25)).unwrap();
    assert_eq!(device.resets(), 1);
    assert_eq!(device.motors(), [0, 25, 0, 0]);
    let s = rover.stats();
    assert!(s.busy >= 2, "{s:?}");
    assert_eq!(s.resets_seen, 1);
}

#[test]
fn busy_for_too_long_is_a_busy_error() {
    let device = FakeDevice::with_timing(short_timing());
    let mut rover = Rover::new(device.transport()).with_config(
        Config::default()
            .timeout(Duration::from_millis(30))
            .busy_wait(Duration::from_millis(100))
            .busy_poll(Duration::from_millis(10)),
    );
    device.force_codes([ResponseCode::Busy; 50]);
    let t0 = Instant::now();
    let err = rover.set_all([t(1); 4]).unwrap_err();
    assert!(
        matches!(
            err,
            Error::Busy {
                command: CommandId::SetAll,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(err.kind(), roverhat::ErrorKind::Device);
    assert!(t0.elapsed() < Duration::from_millis(300));
}

#[test]
fn system_reset_with_the_boards_own_timing() {
    // D10 at full length: one test pays the real second.
    let device = FakeDevice::new();
    let mut rover = Rover::new(device.transport());
    rover.set_telemetry(Switch::On).unwrap();
    rover.system_reset().unwrap();
    let t0 = Instant::now();
    rover.set_dead_zones(DeadZones::DEFAULT).unwrap();
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(950) && took < Duration::from_millis(1300),
        "{took:?}"
    );
    assert_eq!(device.resets(), 1);
    // The reset disabled telemetry (D12); the client turned it back on.
    assert!(device.telemetry_enabled());
    assert_eq!(rover.stats().resets_seen, 1);
}

#[test]
fn telemetry_restored_after_a_reset_the_client_caused() {
    let (device, mut rover) = uart();
    rover.set_telemetry(Switch::On).unwrap();
    rover.system_reset().unwrap();
    std::thread::sleep(Duration::from_millis(230));
    assert!(!device.telemetry_enabled(), "D12: reset disables telemetry");
    let r = rover.nop().unwrap().reading.unwrap();
    assert!(device.telemetry_enabled());
    assert!(!r.is_blank(), "the NOP after the restore carries sensors");
    assert!(rover.telemetry_wanted());
}

#[test]
fn readings_carry_units_and_tof_only_with_modi() {
    let (device, mut rover) = uart();
    let r = rover.read_sensors().unwrap();
    assert!(r.is_blank(), "telemetry off: all zero (D14)");
    device.set_sensors(SensorBlock {
        accel: [4098, 0, -4098],
        gyro: [1000, 0, 0],
        tof_mm: 321,
        currents: [0.0; 4],
    });
    rover.set_telemetry(Switch::On).unwrap();
    rover.set_all([t(50), t(-50), t(100), t(0)]).unwrap();
    let r = rover.read_sensors().unwrap();
    assert_eq!(r.source, Source::Uart);
    assert!((r.accel_mps2()[0] - 9.8057).abs() < 1e-3);
    assert!((r.accel_mg()[2] + 999.9).abs() < 0.1);
    assert!((r.gyro_rad_s()[0] - 0.3054).abs() < 1e-3);
    assert_eq!(r.raw.accel, [4098, 0, -4098]);
    assert_eq!(r.tof_mm(), 0, "MODI is off");
    let c = r.currents_a();
    assert!((c[0] - 0.3).abs() < 1e-6 && (c[1] + 0.3).abs() < 1e-6);
    assert!((c[2] - 0.6).abs() < 1e-6 && c[3] == 0.0);
    device.set_modi(Switch::On);
    let r = rover.read_sensors().unwrap();
    assert_eq!(r.tof_m(), Some(0.321));
}

#[test]
fn uart_telemetry_stream_polls_at_the_chosen_rate() {
    let (device, mut rover) = uart();
    device.set_modi(Switch::On);
    device.set_tof_mm(777);
    let t0 = Instant::now();
    let readings: Vec<_> = rover
        .telemetry(Duration::from_millis(10))
        .unwrap()
        .take(6)
        .collect::<Result<_, _>>()
        .unwrap();
    let took = t0.elapsed();
    assert_eq!(readings.len(), 6);
    assert!(readings.iter().all(|r| r.tof_mm() == 777));
    assert!(readings.windows(2).all(|w| w[0].at < w[1].at));
    // Six polls 10 ms apart: at least 50 ms.
    assert!(
        took >= Duration::from_millis(50) && took < Duration::from_millis(500),
        "{took:?}"
    );
    assert_eq!(rover.stats().telemetry_readings, 6);
    assert!(device.telemetry_enabled());
}

#[test]
fn statistics_and_latency_percentiles() {
    let (_device, mut rover) = uart();
    for _ in 0..20 {
        rover.nop().unwrap();
    }
    let s = rover.stats().clone();
    assert_eq!((s.commands_sent, s.responses), (20, 20));
    let p50 = s.latency.p50().unwrap();
    let p99 = s.latency.p99().unwrap();
    assert!(p50 <= p99 && p99 < Duration::from_millis(30));
    assert_eq!(s.latency.count(), 20);
    rover.reset_stats();
    assert_eq!(rover.stats().commands_sent, 0);
}

#[test]
fn unplugged_port_is_a_transport_error() {
    let (device, mut rover) = uart();
    device.unplug();
    let err = rover.nop().unwrap_err();
    assert!(matches!(err, Error::Disconnected { .. }), "{err:?}");
    assert_eq!(err.kind(), roverhat::ErrorKind::Transport);
    assert!(err.hint().unwrap_or("").contains("reconnect"));
}

#[test]
fn nothing_out_of_range_leaves_the_host() {
    let (device, mut rover) = uart();
    assert!(roverhat::Throttle::new(-101).is_err());
    let err: Error = roverhat::Throttle::new(101).unwrap_err().into();
    assert_eq!(err.kind(), roverhat::ErrorKind::Usage);
    assert!(device.received().is_empty());
    rover.nop().unwrap();
}

#[test]
fn rover_and_errors_can_move_between_threads() {
    fn send<T: Send>() {}
    fn send_sync<T: Send + Sync + std::error::Error + 'static>() {}
    send::<Rover>();
    send_sync::<Error>();
    let (device, mut rover) = uart();
    let handle = std::thread::spawn(move || rover.nop().map(|r| r.command));
    assert_eq!(handle.join().unwrap().unwrap(), CommandId::Nop);
    assert_eq!(device.received_ids(), [CommandId::Nop]);
}
