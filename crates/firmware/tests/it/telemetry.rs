//! Telemetry: off at boot (D13), the UART sensor block (D14), BLE
//! notifications (D15), current clamping (D16).

use crate::common;

use common::{t, Bench};
use roverhat_firmware::hal::{amps_to_code, ImuSample};
use roverhat_firmware::settings::{self, Settings};
use roverhat_firmware::{BleEvent, ButtonState, Instant};
use roverhat_protocol::ble::Telemetry;
use roverhat_protocol::command::{Command, CsaGain, Peripheral, Switch};
use roverhat_protocol::ResponseCode;

const SAMPLE: ImuSample = ImuSample {
    accel: [100, -200, 4098],
    gyro: [-1, 2, -3],
};

fn with_sensors(b: &mut Bench) {
    let board = b.dev.board_mut();
    board.imu.sample = SAMPLE;
    board.tof.mm = 321;
    board.current.codes = [
        amps_to_code(0.5, CsaGain::G2),
        amps_to_code(-0.25, CsaGain::G2),
        4095,
        0,
    ];
}

#[test]
fn d13_off_at_boot_and_zero_sensor_block() {
    let mut b = Bench::new();
    with_sensors(&mut b);
    assert_eq!(b.snap().telemetry, Switch::Off);
    let rsp = b.uart_full(Command::Nop);
    assert_eq!(rsp.sensors, Default::default());
    assert_eq!(b.dev.board().imu.reads, 0, "no sensor read while disabled");
}

#[test]
fn d14_uart_responses_carry_sensors_while_enabled() {
    let mut b = Bench::new();
    with_sensors(&mut b);
    // The response to the enabling command already carries data.
    let on = b.uart_full(Command::ControlTelemetry(Switch::On));
    assert_eq!(on.sensors.accel, SAMPLE.accel);
    let rsp = b.uart_full(Command::Nop);
    assert_eq!(rsp.sensors.accel, SAMPLE.accel);
    assert_eq!(rsp.sensors.gyro, SAMPLE.gyro);
    // MODI off: no TOF distance, and the TOF is not even read.
    assert_eq!(rsp.sensors.tof_mm, 0);
    assert_eq!(b.dev.board().tof.reads, 0);
    let c = rsp.sensors.currents;
    assert!((c[0] - 0.5).abs() < 1e-3, "{c:?}");
    assert!((c[1] + 0.25).abs() < 1e-3, "{c:?}");
    // D16: clamped to the gain-3 full scale.
    assert!(c[2] <= 0.825 && c[2] > 0.824, "{c:?}");
    assert_eq!(c[3], -0.825);
    // Values are sampled when the response is built.
    b.dev.board_mut().imu.sample.accel[0] = 7;
    assert_eq!(b.uart_full(Command::Nop).sensors.accel[0], 7);
    // BUSY and INV_CMD responses carry the block too.
    assert_eq!(b.uart_raw(0x0099, [0; 20]), ResponseCode::InvCmd);
    // Disabled again: zeros.
    let off = b.uart_full(Command::ControlTelemetry(Switch::Off));
    assert_eq!(off.sensors, Default::default());
}

#[test]
fn d14_tof_only_with_modi_enabled() {
    let mut b = Bench::new();
    b.cmd(Command::SetPeripheralState {
        peripheral: Peripheral::Modi,
        state: Switch::On,
    });
    b.run_to_ms(500);
    assert_eq!(b.snap().settings.modi, Switch::On);
    with_sensors(&mut b);
    b.cmd(Command::ControlTelemetry(Switch::On));
    assert_eq!(b.uart_full(Command::Nop).sensors.tof_mm, 321);
    assert!(b.dev.board().tof.reads > 0);
}

#[test]
fn d16_clamp_at_every_gain() {
    for gain in CsaGain::ALL {
        let mut s = Settings::DEFAULT;
        s.gains = [gain; 4];
        let mut mem = roverhat_firmware::hal::RamNvm::new();
        settings::save(&mut mem, None, &s).unwrap();
        let mut b = Bench::boot(mem, ButtonState::Released);
        b.dev.board_mut().current.codes = [0, 4095, 2048, u16::MAX];
        b.cmd(Command::ControlTelemetry(Switch::On));
        let c = b.uart_full(Command::Nop).sensors.currents;
        let fs = gain.full_scale_amps();
        assert_eq!(c[0], -fs, "{gain:?}");
        assert!(c[1] <= fs && c[1] > 0.999 * fs, "{gain:?}");
        assert_eq!(c[2], 0.0);
        assert!(c[3] <= fs);
    }
}

#[test]
fn sensor_faults_read_as_zero() {
    let mut b = Bench::new();
    with_sensors(&mut b);
    b.dev.board_mut().imu.fail = true;
    b.cmd(Command::ControlTelemetry(Switch::On));
    let rsp = b.uart_full(Command::Nop);
    assert_eq!(rsp.sensors.accel, [0; 3]);
    assert!(b.snap().counters.hal_errors >= 1);
}

fn peripheral_with_telemetry() -> Bench {
    let mut b = Bench::peripheral();
    with_sensors(&mut b);
    b.run_to_ms(1000);
    b.connect_host();
    let rsp = b.gatt(Command::ControlTelemetry(Switch::On));
    assert_eq!(rsp.len(), 1);
    assert_eq!(rsp[0].code, ResponseCode::Success);
    b
}

#[test]
fn d15_id1_then_id2_100_ms_later_every_second() {
    let mut b = peripheral_with_telemetry();
    b.run_to_ms(5000);
    let log = b.telemetry_log();
    let got: Vec<(u64, u8, u8)> = log
        .iter()
        .map(|(at, p)| (at.as_millis(), p.packet_id(), p.index()))
        .collect();
    assert_eq!(
        got,
        [
            (2000, 1, 0),
            (2100, 2, 0),
            (3000, 1, 1),
            (3100, 2, 1),
            (4000, 1, 2),
            (4100, 2, 2),
            (5000, 1, 3),
        ]
    );
    match log[0].1 {
        Telemetry::Imu {
            accel,
            gyro,
            tof_mm,
            ..
        } => {
            assert_eq!(accel, SAMPLE.accel);
            assert_eq!(gyro, SAMPLE.gyro);
            assert_eq!(tof_mm, 0, "MODI off");
        }
        other => panic!("{other:?}"),
    }
    match log[1].1 {
        Telemetry::Currents { currents, .. } => {
            assert!((currents[0] - 0.5).abs() < 1e-3);
            assert_eq!(currents[3], -0.825);
        }
        other => panic!("{other:?}"),
    }
    // Reserved bytes are zero on the air.
    let bytes = log[0].1.to_bytes();
    assert_eq!(bytes[16..], [0; 4]);
}

#[test]
fn d15_index_wraps_from_255_to_0() {
    let mut b = peripheral_with_telemetry();
    b.run_to_ms(2000 + 257 * 1000);
    let idx: Vec<u8> = b
        .telemetry_log()
        .iter()
        .filter(|(_, p)| p.packet_id() == 1)
        .map(|(_, p)| p.index())
        .collect();
    assert_eq!(idx.len(), 258);
    assert_eq!(idx[255], 255);
    assert_eq!(idx[256], 0);
    assert_eq!(idx[257], 1);
}

#[test]
fn d15_not_sent_without_a_host_or_in_the_central_role() {
    // Peripheral, enabled over UART, nobody connected.
    let mut b = Bench::peripheral();
    b.cmd(Command::ControlTelemetry(Switch::On));
    b.run_to_ms(5000);
    assert!(b.telemetry_log().is_empty());
    assert_eq!(b.dev.poll_timeout(), None);
    // A host connects: notifications start, one period later.
    b.connect_host();
    b.run_to_ms(6100);
    assert_eq!(b.telemetry_log().len(), 2);

    // Central role: never, even when enabled and linked to a controller.
    let mut b = Bench::new();
    b.cmd(Command::ControlTelemetry(Switch::On));
    b.ble(BleEvent::ScanStarted);
    b.ble(BleEvent::Connected);
    b.run_to_ms(5000);
    assert!(b.telemetry_log().is_empty());
}

#[test]
fn d15_disabled_on_link_termination() {
    let mut b = peripheral_with_telemetry();
    b.run_to_ms(2050); // id 1 of index 0 sent, id 2 pending
    b.ble(BleEvent::Disconnected);
    assert_eq!(b.snap().telemetry, Switch::Off);
    b.run_to_ms(10_000);
    assert_eq!(b.telemetry_log().len(), 1);
    // Reconnecting does not re-enable it: the host must resend the command.
    b.connect_host();
    b.run_to_ms(20_000);
    assert_eq!(b.telemetry_log().len(), 1);
    b.gatt(Command::ControlTelemetry(Switch::On));
    b.run_to_ms(21_000);
    let log = b.telemetry_log();
    assert_eq!(log.len(), 2);
    // The interrupted interval used up index 0.
    assert_eq!(log[1].1.index(), 1);
}

#[test]
fn d15_disable_command_stops_notifications() {
    let mut b = peripheral_with_telemetry();
    b.run_to_ms(3500);
    assert_eq!(b.telemetry_log().len(), 4);
    b.gatt(Command::ControlTelemetry(Switch::Off));
    b.run_to_ms(9000);
    assert_eq!(b.telemetry_log().len(), 4);
    assert_eq!(b.dev.poll_timeout(), None);
}

#[test]
fn d15_late_wakeups_do_not_burst() {
    // A caller that wakes up late gets one interval's packets, not a backlog.
    let mut b = peripheral_with_telemetry();
    b.now = Instant::from_millis(60_000);
    b.dev.handle_timeout(b.now);
    while let Some(o) = b.dev.poll_output() {
        b.log.push((b.now, o));
    }
    assert!(b.telemetry_log().len() <= 2);
    assert!(b.dev.poll_timeout().unwrap() > b.now);
}

#[test]
fn d12_reset_restarts_the_index_and_disables() {
    let mut b = peripheral_with_telemetry();
    b.run_to_ms(4200);
    b.gatt(Command::SystemReset);
    b.run_to_ms(6000);
    assert_eq!(b.snap().telemetry, Switch::Off);
    assert_eq!(b.snap().telemetry_index, 0);
    assert!(b
        .telemetry_log()
        .iter()
        .all(|(at, _)| at.as_millis() < 5200));
    assert_eq!(b.cmd(Command::SetMotor1(t(1))), ResponseCode::Success);
}
