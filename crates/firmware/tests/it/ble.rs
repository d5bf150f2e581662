//! BLE roles and LEDs (D19), driving from a game controller (D20), link loss
//! (D21), the GATT profile (D22) and one state for two links (D24).

use crate::common;

use common::{t, Bench};
use roverhat_firmware::settings::Bond;
use roverhat_firmware::{
    stick_throttle, BleAction, BleEvent, BleState, ButtonState, Color, Input, Instant, Leds,
    Output, Role, StickReport,
};
use roverhat_protocol::command::{Command, DeadZones, Switch, TimedThrottle, Timeout};
use roverhat_protocol::{CommandId, ResponseCode};
use Color::{Blue, Cyan, Green, Off};

const BOND: Bond = Bond::new([0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF], [7; 16]);

fn leds(b: &Bench) -> [Color; 4] {
    b.dev.leds().0
}

/// The LED outputs since the last `take`, in order.
fn led_outputs(b: &mut Bench) -> Vec<[Color; 4]> {
    b.take()
        .into_iter()
        .filter_map(|o| match o {
            Output::Leds(l) => Some(l.0),
            _ => None,
        })
        .collect()
}

fn sticks(ly: i16, ry: i16) -> BleEvent<'static> {
    BleEvent::Controller(StickReport {
        lx: 0,
        ly,
        rx: 0,
        ry,
    })
}

#[test]
fn d19_central_by_default_peripheral_with_sw1_held() {
    let mut b = Bench::new();
    assert_eq!(b.dev.role(), Role::Central);
    assert_eq!(leds(&b), [Blue, Off, Off, Off]);
    assert_eq!(
        b.take()[..],
        [
            Output::Reset(roverhat_firmware::ResetCause::PowerOn),
            Output::Leds(Leds([Blue, Off, Off, Off])),
            Output::Ble(BleAction::StartScanning { bond: None }),
        ]
    );
    let mut b = Bench::peripheral();
    assert_eq!(b.dev.role(), Role::Peripheral);
    assert_eq!(leds(&b), [Green, Off, Off, Off]);
    assert!(b.take().contains(&Output::Ble(BleAction::StartAdvertising)));
}

#[test]
fn d19_sw1_after_boot_does_not_change_the_role() {
    let mut b = Bench::new();
    b.input(Input::Sw1(ButtonState::Pressed));
    assert_eq!(b.dev.role(), Role::Central);
    assert_eq!(b.snap().sw1, ButtonState::Pressed);
    b.input(Input::Sw1(ButtonState::Released));
    b.dev.reset(b.now);
    assert_eq!(b.dev.role(), Role::Central);
}

#[test]
fn d19_central_led_table_new_bond() {
    let mut b = Bench::new();
    b.take();
    b.ble(BleEvent::ScanStarted);
    assert_eq!(b.dev.ble_state(), BleState::Scanning);
    b.ble(BleEvent::Connected);
    assert_eq!(b.dev.ble_state(), BleState::Paired);
    b.ble(BleEvent::BondStored(BOND));
    assert_eq!(b.dev.ble_state(), BleState::BondSaved);
    b.ble(BleEvent::EncryptionUp);
    assert_eq!(b.dev.ble_state(), BleState::Encrypted);
    b.ble(BleEvent::Disconnected);
    assert_eq!(b.dev.ble_state(), BleState::Idle);
    assert_eq!(
        led_outputs(&mut b),
        [
            [Blue, Blue, Off, Off],   // Scanning
            [Blue, Blue, Blue, Off],  // Paired
            [Blue, Blue, Blue, Cyan], // Bond Saved: blue + green
            [Blue, Blue, Blue, Blue], // Encrypted Pair
            [Blue, Off, Off, Off],    // Idle
        ]
    );
}

#[test]
fn d19_central_known_bond_goes_straight_to_encrypted() {
    let mut b = Bench::new();
    b.ble(BleEvent::ScanStarted);
    b.ble(BleEvent::Connected);
    b.ble(BleEvent::BondStored(BOND));
    let mut b = b.power_cycle(ButtonState::Released);
    assert!(b
        .take()
        .contains(&Output::Ble(BleAction::StartScanning { bond: Some(BOND) })));
    b.ble(BleEvent::ScanStarted);
    b.ble(BleEvent::Connected);
    b.ble(BleEvent::EncryptionUp);
    assert_eq!(b.dev.ble_state(), BleState::Encrypted);
    assert_eq!(leds(&b), [Blue; 4]);
}

#[test]
fn d19_peripheral_led_table() {
    let mut b = Bench::peripheral();
    b.take();
    b.ble(BleEvent::AdvertisingStarted);
    assert_eq!(b.dev.ble_state(), BleState::Advertising);
    b.ble(BleEvent::Connected);
    assert_eq!(b.dev.ble_state(), BleState::Paired);
    // No bond states on the LEDs of this role; the host's bond is kept
    // apart from the controller's (D25).
    b.ble(BleEvent::BondStored(BOND));
    b.ble(BleEvent::EncryptionUp);
    assert_eq!(b.dev.ble_state(), BleState::Paired);
    assert_eq!(b.snap().settings.hosts.iter().next(), Some(&BOND));
    b.ble(BleEvent::Disconnected);
    assert_eq!(
        led_outputs(&mut b),
        [
            [Green, Green, Off, Off],   // Advertising
            [Green, Green, Green, Off], // Paired
            [Green, Off, Off, Off],     // Idle
        ]
    );
    assert_eq!(b.snap().settings.bond, None);
    assert_eq!(b.snap().counters.ble_ignored, 1);
}

#[test]
fn d19_every_state_of_both_tables_is_reached() {
    use std::collections::HashSet;
    let mut seen = HashSet::new();
    let mut c = Bench::new();
    seen.insert((Role::Central, c.dev.ble_state(), leds(&c)));
    for e in [
        BleEvent::ScanStarted,
        BleEvent::Connected,
        BleEvent::BondStored(BOND),
        BleEvent::EncryptionUp,
    ] {
        c.ble(e);
        seen.insert((Role::Central, c.dev.ble_state(), leds(&c)));
    }
    let mut p = Bench::peripheral();
    seen.insert((Role::Peripheral, p.dev.ble_state(), leds(&p)));
    for e in [BleEvent::AdvertisingStarted, BleEvent::Connected] {
        p.ble(e);
        seen.insert((Role::Peripheral, p.dev.ble_state(), leds(&p)));
    }
    let expected = [
        (Role::Central, BleState::Idle, [Blue, Off, Off, Off]),
        (Role::Central, BleState::Scanning, [Blue, Blue, Off, Off]),
        (Role::Central, BleState::Paired, [Blue, Blue, Blue, Off]),
        (Role::Central, BleState::BondSaved, [Blue, Blue, Blue, Cyan]),
        (Role::Central, BleState::Encrypted, [Blue, Blue, Blue, Blue]),
        (Role::Peripheral, BleState::Idle, [Green, Off, Off, Off]),
        (
            Role::Peripheral,
            BleState::Advertising,
            [Green, Green, Off, Off],
        ),
        (
            Role::Peripheral,
            BleState::Paired,
            [Green, Green, Green, Off],
        ),
    ];
    assert_eq!(seen, expected.into_iter().collect());
    assert_eq!(Cyan.rgb(), [false, true, true]);
}

#[test]
fn radio_stopped_goes_idle_and_retries() {
    let mut b = Bench::new();
    b.ble(BleEvent::ScanStarted);
    b.take();
    b.run_to_ms(100);
    b.ble(BleEvent::RadioStopped);
    assert_eq!(b.dev.ble_state(), BleState::Idle);
    assert_eq!(b.dev.poll_timeout(), Some(Instant::from_millis(1100)));
    b.run_to_ms(1100);
    assert!(b
        .take()
        .contains(&Output::Ble(BleAction::StartScanning { bond: None })));
    b.ble(BleEvent::ScanStarted);
    assert_eq!(b.dev.ble_state(), BleState::Scanning);
}

#[test]
fn disconnect_restarts_the_radio() {
    let mut b = Bench::peripheral();
    b.connect_host();
    b.take();
    b.ble(BleEvent::Disconnected);
    assert!(b.take().contains(&Output::Ble(BleAction::StartAdvertising)));
    // A second disconnect is stale and ignored.
    b.ble(BleEvent::Disconnected);
    assert!(b.take().is_empty());
}

#[test]
fn reset_with_a_link_up_disconnects_first() {
    let mut b = Bench::peripheral();
    b.connect_host();
    b.gatt(Command::SystemReset);
    b.take();
    b.run_to_ms(1000);
    let outs = b.take();
    assert_eq!(outs[0], Output::Ble(BleAction::Disconnect));
    assert!(matches!(outs[1], Output::Reset(_)));
    assert_eq!(b.dev.ble_state(), BleState::Idle);
    // The stack's late report of that link going down changes nothing.
    b.ble(BleEvent::Disconnected);
    assert!(b.take().is_empty());
}

// ---- D20: driving from the sticks ------------------------------------------

#[test]
fn d20_throttle_formula() {
    let cases = [
        (0i16, 20u16, 0i8),
        (20, 20, 0),
        (-20, 20, 0),
        (21, 20, 0),    // 2100 / 32767 = 0.06 -> 0
        (328, 20, 1),   // 32800 / 32767 = 1.001 -> 1
        (-328, 20, -1), // truncated toward zero
        (327, 0, 0),
        (16384, 20, 50), // 50.0015 -> 50
        (-16384, 20, -50),
        (32767, 20, 100),
        (-32767, 20, -100),
        (-32768, 20, -100), // -100.003 -> -100
        (32767, 32767, 0),
        (-32768, 32767, -100),
        (-32768, 65535, 0),
        (1000, 999, 3),
        (1000, 1000, 0),
    ];
    for (v, dz, want) in cases {
        assert_eq!(stick_throttle(v, dz).get(), want, "v {v} dz {dz}");
    }
}

fn central_linked() -> Bench {
    let mut b = Bench::new();
    b.ble(BleEvent::ScanStarted);
    b.ble(BleEvent::Connected);
    b
}

#[test]
fn d20_tank_mix() {
    let mut b = central_linked();
    b.ble(sticks(16384, -32767));
    assert_eq!(b.motors(), [50, -100, 50, -100]);
    b.ble(BleEvent::Controller(StickReport {
        lx: 30000,
        ly: 0,
        rx: -30000,
        ry: 3277,
    }));
    // X axes drive nothing (reserved).
    assert_eq!(b.motors(), [0, 10, 0, 10]);
    assert_eq!(b.snap().counters.stick_reports, 2);
}

#[test]
fn d20_uses_the_stored_dead_zones() {
    let mut b = central_linked();
    let dz = DeadZones {
        left_x: 5000,
        left_y: 10_000,
        right_x: 0,
        right_y: 100,
    };
    assert_eq!(b.cmd(Command::SetDeadZones(dz)), ResponseCode::Success);
    b.ble(BleEvent::Controller(StickReport {
        lx: 4000,
        ly: 9000,
        rx: 1,
        ry: 9000,
    }));
    assert_eq!(b.motors(), [0, 27, 0, 27]);
    // The snapshot shows the sticks after their dead zones.
    assert_eq!(
        b.snap().sticks,
        StickReport {
            lx: 0,
            ly: 0,
            rx: 1,
            ry: 9000
        }
    );
}

#[test]
fn d20_reports_are_ignored_unless_linked_as_central() {
    let mut b = Bench::new();
    b.ble(sticks(30000, 30000));
    assert_eq!(b.motors(), [0; 4]);
    let mut p = Bench::peripheral();
    p.connect_host();
    p.ble(sticks(30000, 30000));
    assert_eq!(p.motors(), [0; 4]);
}

// ---- D21: link loss ------------------------------------------------------

#[test]
fn d21_link_loss_stops_every_motor_in_the_central_role() {
    let mut b = central_linked();
    b.ble(sticks(30000, -30000));
    b.cmd(Command::SetAllFinite(
        [TimedThrottle::new(t(40), Timeout::millis(5000).unwrap()); 4],
    ));
    b.take();
    b.ble(BleEvent::Disconnected);
    assert_eq!(b.motors(), [0; 4]);
    assert_eq!(b.take()[0], Output::Motors([t(0); 4]));
    assert_eq!(b.snap().deadlines.motors, [None; 4]);
    // Telemetry is kept in the Central role (only Peripheral disables it).
}

#[test]
fn d21_link_loss_stops_motors_set_over_uart_in_the_peripheral_role() {
    let mut b = Bench::peripheral();
    b.connect_host();
    b.cmd(Command::SetAll([t(60); 4]));
    b.ble(BleEvent::Disconnected);
    assert_eq!(b.motors(), [0; 4]);
}

#[test]
fn d21_no_link_no_effect_on_uart_driving() {
    // With no BLE link at all the UART drives freely.
    let mut b = Bench::peripheral();
    b.cmd(Command::SetAll([t(60); 4]));
    b.ble(BleEvent::Disconnected);
    assert_eq!(b.motors(), [60; 4]);
}

// ---- D22: the GATT profile ---------------------------------------------------

#[test]
fn d22_every_command_over_gatt() {
    let mut b = Bench::peripheral();
    b.connect_host();
    let cases = [
        (Command::SetMotor1(t(10)), [10, 0, 0, 0]),
        (Command::SetMotor2(t(20)), [10, 20, 0, 0]),
        (Command::SetMotor3(t(30)), [10, 20, 30, 0]),
        (Command::SetMotor4(t(40)), [10, 20, 30, 40]),
        (Command::SetMotors12([t(-1), t(-2)]), [-1, -2, 30, 40]),
        (Command::SetMotors34([t(-3), t(-4)]), [-1, -2, -3, -4]),
        (Command::SetAll([t(9); 4]), [9; 4]),
        (Command::KillAll, [0; 4]),
        (
            Command::SetAllFinite([TimedThrottle::new(t(5), Timeout::Forever); 4]),
            [5; 4],
        ),
        (Command::Nop, [5; 4]),
        (Command::ControlTelemetry(Switch::On), [5; 4]),
        (Command::SetDeadZones(DeadZones::DEFAULT), [5; 4]),
    ];
    for (cmd, motors) in cases {
        let rsp = b.gatt(cmd);
        assert_eq!(rsp.len(), 1, "{cmd:?}");
        assert_eq!(rsp[0].command_id, cmd.id());
        assert_eq!(rsp[0].code, ResponseCode::Success, "{cmd:?}");
        assert_eq!(b.motors(), motors, "{cmd:?}");
    }
    let rsp = b.gatt(Command::SetCsaGains([Default::default(); 4]));
    assert_eq!(rsp[0].code, ResponseCode::Success);
    let rsp = b.gatt(Command::SystemReset);
    assert_eq!(rsp[0].code, ResponseCode::Busy);
    assert_eq!(b.snap().counters.ble_commands, 14);
}

#[test]
fn d22_gatt_errors() {
    let mut b = Bench::peripheral();
    b.connect_host();
    // Short mailbox write: the rest is zero.
    b.ble(BleEvent::MailboxWrite(&[101]));
    let from = b.log.len();
    b.ble(BleEvent::CommandWrite(
        &CommandId::SetMotor1.value().to_le_bytes(),
    ));
    let rsp = b.notifications_from(from);
    assert_eq!(rsp[0].code, ResponseCode::InvParam);
    let from = b.log.len();
    b.ble(BleEvent::CommandWrite(&[0x42, 0x00]));
    let rsp = b.notifications_from(from);
    assert_eq!(rsp[0].code, ResponseCode::InvCmd);
    assert_eq!(rsp[0].command_id, CommandId::Unknown(0x42));
    // Malformed writes are ignored.
    let from = b.log.len();
    b.ble(BleEvent::CommandWrite(&[0x03]));
    b.ble(BleEvent::MailboxWrite(&[0; 21]));
    b.ble(BleEvent::MailboxWrite(&[]));
    assert!(b.notifications_from(from).is_empty());
    assert_eq!(b.snap().counters.ble_ignored, 3);
    // The mailbox keeps the last good write; it is cleared on a new link.
    b.ble(BleEvent::MailboxWrite(&[33]));
    b.ble(BleEvent::Disconnected);
    b.connect_host();
    b.ble(BleEvent::CommandWrite(
        &CommandId::SetMotor1.value().to_le_bytes(),
    ));
    assert_eq!(b.motors(), [0; 4]);
}

#[test]
fn d22_gatt_writes_ignored_in_central_role_or_unlinked() {
    let mut b = central_linked();
    b.ble(BleEvent::MailboxWrite(&[50]));
    b.ble(BleEvent::CommandWrite(&[0x03, 0x00]));
    assert_eq!(b.motors(), [0; 4]);
    let mut p = Bench::peripheral();
    p.ble(BleEvent::MailboxWrite(&[50]));
    p.ble(BleEvent::CommandWrite(&[0x03, 0x00]));
    assert_eq!(p.motors(), [0; 4]);
}

// ---- D24: one state, two links --------------------------------------------

#[test]
fn d24_last_command_wins_and_answers_on_its_own_link() {
    let mut b = Bench::peripheral();
    b.connect_host();
    b.take();
    b.cmd(Command::SetMotor1(t(10)));
    let outs = b.take();
    assert!(outs.iter().any(|o| matches!(o, Output::Uart(_))));
    assert!(!outs.iter().any(|o| matches!(o, Output::BleNotify(_))));
    assert_eq!(b.motors(), [10, 0, 0, 0]);

    let rsp = b.gatt(Command::SetMotor1(t(-10)));
    assert_eq!(rsp.len(), 1);
    let outs = b.take();
    assert!(!outs.iter().any(|o| matches!(o, Output::Uart(_))));
    assert_eq!(b.motors(), [-10, 0, 0, 0]);

    b.cmd(Command::SetMotor1(t(20)));
    assert_eq!(b.motors(), [20, 0, 0, 0]);
    // Telemetry switched on over UART is the same switch BLE sees.
    b.cmd(Command::ControlTelemetry(Switch::On));
    b.run_for_ms(1000);
    assert_eq!(b.telemetry_log().len(), 1);
}

#[test]
fn d24_uart_overrides_sticks_until_the_next_report() {
    let mut b = central_linked();
    b.ble(sticks(32767, 32767));
    assert_eq!(b.motors(), [100; 4]);
    b.cmd(Command::SetMotor2(t(-50)));
    assert_eq!(b.motors(), [100, -50, 100, 100]);
    b.ble(sticks(0, 0));
    assert_eq!(b.motors(), [0; 4]);
    // A stick report also replaces a finite timeout (D8).
    b.cmd(Command::SetAllFinite(
        [TimedThrottle::new(t(40), Timeout::millis(10).unwrap()); 4],
    ));
    b.ble(sticks(3277, 3277));
    b.run_for_ms(100);
    assert_eq!(b.motors(), [10; 4]);
}

#[test]
fn bond_write_failure_stays_paired() {
    let mut b = central_linked();
    b.dev.board_mut().nvm.fault = common::NvmFault::WriteError;
    b.ble(BleEvent::BondStored(BOND));
    assert_eq!(b.dev.ble_state(), BleState::Paired);
    assert_eq!(b.snap().settings.bond, None);
    assert_eq!(b.snap().counters.nvm_failures, 1);
    b.ble(BleEvent::EncryptionUp);
    assert_eq!(b.dev.ble_state(), BleState::Encrypted);
}

#[test]
fn a_full_queue_still_delivers_the_latest_motor_and_led_state() {
    // A caller that never drains: the ring fills up, but the last motor and
    // LED states come out once it does drain.
    let mut b = Bench::new();
    let now = b.now;
    for i in 0..40 {
        b.dev.handle(now, Input::Ble(BleEvent::ScanStarted));
        b.dev.handle(now, Input::Ble(BleEvent::Connected));
        b.dev.handle(now, Input::Ble(sticks(i * 500, 0)));
        b.dev.handle(now, Input::Ble(BleEvent::Disconnected));
    }
    b.dev.handle(now, Input::Ble(BleEvent::ScanStarted));
    b.dev.handle(now, Input::Ble(BleEvent::Connected));
    b.dev.handle(now, Input::Ble(sticks(32767, -32767)));
    let mut outs = Vec::new();
    while let Some(o) = b.dev.poll_output() {
        outs.push(o);
    }
    assert!(b.dev.counters().outputs_dropped > 0);
    let last_motors = outs.iter().rev().find_map(|o| match o {
        Output::Motors(m) => Some(*m),
        _ => None,
    });
    let last_leds = outs.iter().rev().find_map(|o| match o {
        Output::Leds(l) => Some(*l),
        _ => None,
    });
    assert_eq!(last_motors, Some(b.dev.motors()));
    assert_eq!(b.motors(), [100, -100, 100, -100]);
    assert_eq!(last_leds, Some(Leds([Blue, Blue, Blue, Off])));
}
