//! Motor timeouts (D8), the reset window (D10) and the power-on reset (D12).

use crate::common;

use common::{t, Bench};
use roverhat_firmware::settings::Settings;
use roverhat_firmware::{
    BleAction, BleState, ButtonState, Input, Instant, Output, ResetCause, Role,
};
use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Millis, Peripheral, Switch, TimedThrottle, Timeout,
};
use roverhat_protocol::ResponseCode;

fn finite(entries: [(i64, Timeout); 4]) -> Command {
    Command::SetAllFinite(entries.map(|(p, to)| TimedThrottle::new(t(p), to)))
}

fn ms(v: u64) -> Timeout {
    Timeout::millis(v).unwrap()
}

const U: (i64, Timeout) = (0, Timeout::Unchanged);

#[test]
fn d8_timeout_resolution_is_one_millisecond() {
    let mut b = Bench::new();
    b.run_to_ms(3);
    b.cmd(finite([(10, ms(1)), (20, ms(2)), (30, ms(1000)), U]));
    assert_eq!(b.dev.poll_timeout(), Some(Instant::from_millis(4)));
    b.run_to(Instant::from_micros(3_999));
    assert_eq!(b.motors(), [10, 20, 30, 0]);
    b.run_to_ms(4);
    assert_eq!(b.motors(), [0, 20, 30, 0]);
    b.run_to_ms(5);
    assert_eq!(b.motors(), [0, 0, 30, 0]);
    b.run_to_ms(1002);
    assert_eq!(b.motors(), [0, 0, 30, 0]);
    b.run_to_ms(1003);
    assert_eq!(b.motors(), [0; 4]);
    assert_eq!(b.dev.poll_timeout(), None);
}

#[test]
fn d8_zero_means_indefinitely_and_clears_a_timeout() {
    let mut b = Bench::new();
    b.cmd(finite([(40, ms(100)), U, U, U]));
    b.cmd(finite([(45, Timeout::Forever), U, U, U]));
    b.run_to_ms(100_000);
    assert_eq!(b.motors(), [45, 0, 0, 0]);
}

#[test]
fn d8_minus_one_keeps_a_running_timeout() {
    let mut b = Bench::new();
    b.cmd(finite([(40, ms(100)), U, U, U]));
    b.run_to_ms(50);
    b.cmd(finite([U, (10, Timeout::Forever), U, U]));
    b.run_to_ms(99);
    assert_eq!(b.motors(), [40, 10, 0, 0]);
    b.run_to_ms(100);
    assert_eq!(b.motors(), [0, 10, 0, 0]);
}

#[test]
fn d8_a_later_timeout_replaces_the_pending_one() {
    let mut b = Bench::new();
    b.cmd(finite([(40, ms(100)), U, U, U]));
    b.run_to_ms(50);
    b.cmd(finite([(60, ms(500)), U, U, U]));
    b.run_to_ms(549);
    assert_eq!(b.motors(), [60, 0, 0, 0]);
    b.run_to_ms(550);
    assert_eq!(b.motors(), [0; 4]);
}

#[test]
fn d8_every_throttle_command_replaces_the_pending_timeout() {
    let cmds = [
        Command::SetMotor1(t(5)),
        Command::SetMotors12([t(5), t(6)]),
        Command::SetAll([t(5); 4]),
        Command::KillAll,
    ];
    for cmd in cmds {
        let mut b = Bench::new();
        b.cmd(finite([
            (40, ms(100)),
            (40, ms(100)),
            (40, ms(100)),
            (40, ms(100)),
        ]));
        b.cmd(cmd);
        let after = b.motors();
        b.run_to_ms(1000);
        assert_eq!(b.motors()[0], after[0], "{cmd:?}");
    }
    // A command for another motor leaves motor 1's timeout alone.
    let mut b = Bench::new();
    b.cmd(finite([(40, ms(100)), U, U, U]));
    b.cmd(Command::SetMotor2(t(9)));
    b.cmd(Command::SetMotors34([t(1), t(2)]));
    b.run_to_ms(100);
    assert_eq!(b.motors(), [0, 9, 1, 2]);
}

#[test]
fn d8_longest_timeout_is_accepted() {
    let mut b = Bench::new();
    b.cmd(finite([(1, Timeout::After(Millis::MAX)), U, U, U]));
    assert_eq!(
        b.dev.poll_timeout(),
        Some(Instant::from_millis(u64::from(Millis::MAX.get())))
    );
    // 2^31-1 ms is about 24.8 days.
    b.run_to_ms(2_147_483_646);
    assert_eq!(b.motors()[0], 1);
    b.run_to_ms(2_147_483_647);
    assert_eq!(b.motors()[0], 0);
}

#[test]
fn d8_throttle_zero_with_timeout_is_harmless() {
    let mut b = Bench::new();
    b.cmd(finite([(0, ms(10)), U, U, U]));
    b.run_to_ms(20);
    assert_eq!(b.motors(), [0; 4]);
}

// ---- reset window (D10) ------------------------------------------------

fn window_case(cmd: Command, window_ms: u64, cause: ResetCause) {
    let mut b = Bench::new();
    b.run_to_ms(1000);
    b.cmd(Command::SetAll([t(30); 4]));
    assert_eq!(b.cmd(cmd), ResponseCode::Success, "{cmd:?}");
    let at = Instant::from_millis(1000 + window_ms);
    assert_eq!(b.dev.reset_pending(), Some(at));

    // BUSY for everything but Kill and NOP, valid or not.
    b.run_for_ms(1);
    for other in [
        Command::SetMotor1(t(1)),
        Command::SetAll([t(1); 4]),
        Command::ControlTelemetry(Switch::On),
        Command::SystemReset,
        Command::SetCsaGains([CsaGain::G0_5; 4]),
        Command::SetDeadZones(DeadZones::DEFAULT),
        finite([(1, ms(5)), U, U, U]),
    ] {
        assert_eq!(b.cmd(other), ResponseCode::Busy, "{other:?}");
    }
    let mut bad = [0u8; 20];
    bad[0] = 101;
    assert_eq!(b.uart_raw(0x0003, bad), ResponseCode::Busy);
    // Unknown ids are still not commands.
    assert_eq!(b.uart_raw(0x0042, [0; 20]), ResponseCode::InvCmd);
    assert_eq!(b.motors(), [30; 4]);
    assert_eq!(b.snap().telemetry, Switch::Off);
    assert_eq!(b.cmd(Command::Nop), ResponseCode::Success);
    assert_eq!(b.cmd(Command::KillAll), ResponseCode::Success);
    assert_eq!(b.motors(), [0; 4]);
    // The window does not move.
    assert_eq!(b.dev.reset_pending(), Some(at));

    b.take();
    b.run_to(Instant::from_micros(at.as_micros() - 1));
    assert!(b.take().is_empty());
    b.run_to(at);
    assert!(b.take().contains(&Output::Reset(cause)));
    assert_eq!(b.dev.reset_pending(), None);
    assert_eq!(b.cmd(Command::SetMotor1(t(1))), ResponseCode::Success);
}

#[test]
fn d10_system_reset_after_one_second() {
    window_case(Command::SystemReset, 1000, ResetCause::SystemReset);
}

#[test]
fn d10_peripheral_state_resets_after_500_ms() {
    window_case(
        Command::SetPeripheralState {
            peripheral: Peripheral::Modi,
            state: Switch::On,
        },
        500,
        ResetCause::SettingsChanged,
    );
}

#[test]
fn d10_csa_gains_reset_after_500_ms() {
    window_case(
        Command::SetCsaGains([CsaGain::G1; 4]),
        500,
        ResetCause::SettingsChanged,
    );
}

#[test]
fn d10_response_comes_before_the_reset() {
    let mut b = Bench::new();
    b.cmd(Command::SystemReset);
    b.run_to_ms(1000);
    let uart = b.log.iter().position(|(_, o)| matches!(o, Output::Uart(_)));
    let reset = b
        .log
        .iter()
        .rposition(|(_, o)| matches!(o, Output::Reset(ResetCause::SystemReset)));
    assert!(uart.unwrap() < reset.unwrap());
}

// ---- power-on reset (D12) ---------------------------------------------

#[test]
fn d12_power_on_reset_restores_the_boot_state() {
    let mut b = Bench::new();
    b.cmd(finite([(10, ms(60_000)), (20, Timeout::Forever), U, U]));
    b.cmd(Command::ControlTelemetry(Switch::On));
    b.cmd(Command::SetDeadZones(DeadZones {
        left_x: 1,
        left_y: 2,
        right_x: 3,
        right_y: 4,
    }));
    b.cmd(Command::SetCsaGains([
        CsaGain::G0_25,
        CsaGain::G0_5,
        CsaGain::G1,
        CsaGain::G2,
    ]));
    // The gains are stored but apply only after the reset.
    assert_eq!(b.snap().settings.gains, [CsaGain::G2; 4]);
    assert_eq!(b.snap().stored_settings.gains[0], CsaGain::G0_25);
    // SW1 held when the reset comes: the role changes (D19).
    b.input(Input::Sw1(ButtonState::Pressed));
    b.take();
    b.run_to_ms(500);

    let s = b.snap();
    assert_eq!(s.motors.map(|m| m.get()), [0; 4]);
    assert_eq!(s.deadlines, Default::default(), "all timeouts cleared");
    assert_eq!(s.telemetry, Switch::Off);
    assert_eq!(s.telemetry_index, 0);
    assert_eq!(s.role, Role::Peripheral);
    assert_eq!(s.ble, BleState::Idle);
    assert_eq!(
        s.settings.gains,
        [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2]
    );
    assert_eq!(s.settings.dead_zones.right_y, 4);
    assert_eq!(s.settings, s.stored_settings);
    // The gains went to the amplifiers.
    assert_eq!(
        b.dev.board().current.gains,
        [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2].map(Some)
    );
    let outs = b.take();
    assert!(outs.contains(&Output::Reset(ResetCause::SettingsChanged)));
    assert!(outs.contains(&Output::Ble(BleAction::StartAdvertising)));
    assert!(outs
        .iter()
        .any(|o| matches!(o, Output::Motors(m) if m.iter().all(|x| x.get() == 0))));
}

#[test]
fn d12_partial_frame_is_lost_in_a_reset() {
    let mut b = Bench::new();
    b.cmd(Command::SystemReset);
    b.run_to_ms(995);
    let frame = roverhat_protocol::frame::CommandFrame::from(Command::SetMotor1(t(9))).to_bytes();
    b.uart(&frame[..20]);
    b.run_to_ms(1000);
    b.run_to_ms(1001);
    assert!(b.uart(&frame[20..]).is_empty());
    assert_eq!(b.motors(), [0; 4]);
}

#[test]
fn external_reset_and_power_cycle() {
    let mut b = Bench::new();
    b.cmd(Command::SetAll([t(50); 4]));
    b.take();
    b.dev.reset(Instant::from_millis(5));
    while let Some(o) = b.dev.poll_output() {
        b.log.push((b.now, o));
    }
    assert!(b.take().contains(&Output::Reset(ResetCause::External)));
    assert_eq!(b.motors(), [0; 4]);
    let b = b.power_cycle(ButtonState::Released);
    assert_eq!(
        b.log.first().map(|x| x.1),
        Some(Output::Reset(ResetCause::PowerOn))
    );
    assert_eq!(b.snap().settings, Settings::DEFAULT);
    assert_eq!(b.snap().counters.resets, 1);
}

#[test]
fn time_never_goes_backwards() {
    let mut b = Bench::new();
    b.run_to_ms(100);
    b.cmd(finite([(10, ms(10)), U, U, U]));
    // An input stamped earlier is taken as happening now.
    b.dev
        .handle(Instant::from_millis(1), Input::Sw1(ButtonState::Released));
    assert_eq!(b.snap().now, Instant::from_millis(100));
    assert_eq!(b.dev.poll_timeout(), Some(Instant::from_millis(110)));
}

#[test]
fn other_timing_changes_the_window_lengths_not_the_rules() {
    use roverhat_firmware::Timing;
    assert_eq!(Timing::default(), Timing::BOARD);
    assert_eq!(
        (
            Timing::BOARD.settings_reset_ms,
            Timing::BOARD.system_reset_ms
        ),
        (500, 1000),
        "D10"
    );
    let mut b = Bench::new();
    b.dev.set_timing(Timing {
        settings_reset_ms: 120,
        system_reset_ms: 200,
        ..Timing::BOARD
    });
    b.cmd(Command::SetAll([t(30); 4]));
    let on = Command::SetPeripheralState {
        peripheral: Peripheral::Modi,
        state: Switch::On,
    };
    assert_eq!(b.cmd(on), ResponseCode::Success);
    assert_eq!(b.dev.reset_pending(), Some(Instant::from_millis(120)));
    // D10 as ever: BUSY, unknown ids INV_CMD, motors kept until the reset.
    assert_eq!(b.cmd(Command::SetMotor1(t(5))), ResponseCode::Busy);
    assert_eq!(b.uart_raw(0x0042, [0; 20]), ResponseCode::InvCmd);
    b.run_to_ms(119);
    assert_eq!(b.motors(), [30; 4]);
    b.run_to_ms(120);
    assert_eq!(b.motors(), [0; 4]);
    assert_eq!(b.snap().settings.modi, Switch::On);
    b.run_to_ms(200);
    assert_eq!(b.cmd(Command::SystemReset), ResponseCode::Success);
    assert_eq!(b.dev.reset_pending(), Some(Instant::from_millis(400)));
}
