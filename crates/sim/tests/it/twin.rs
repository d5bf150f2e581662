//! The twin in virtual time through its in-process API: the guide's LED
//! sequences in both roles, link loss (D21), BLE telemetry timing (D15),
//! MODI and the TOF (D14), the NVM file across restarts (D18), CSA gains
//! (D16), determinism.

use crate::common;

use common::*;
use roverhat_firmware::Color::{Blue, Cyan, Green, Off};
use roverhat_firmware::{BleState, Color, Role};
use roverhat_protocol::ble::{CommandResponse, Telemetry};
use roverhat_protocol::command::{CsaGain, DeadZones, Motor, Switch};
use roverhat_protocol::frame::ResponseFrame;
use roverhat_protocol::{CommandId, ResponseCode};
use roverhat_sim::ble::{Characteristic, CONTROLLER_BOND};
use roverhat_sim::nvm::{FileNvm, Nvm};
use roverhat_sim::trace::TraceEvent;
use roverhat_sim::twin::{Twin, TwinConfig};

const MS: u64 = 1000;

fn central() -> Twin {
    Twin::new(TwinConfig::default().with_seed(5)).unwrap()
}

fn peripheral() -> Twin {
    Twin::new(
        TwinConfig::default()
            .with_seed(5)
            .with_role(Role::Peripheral),
    )
    .unwrap()
}

/// Runs to `until_ms` in 1 ms steps, collecting each LED change with its
/// time in ms (the first entry is the LEDs at the start).
fn leds_until(t: &mut Twin, until_ms: u64) -> Vec<(u64, [Color; 4])> {
    let mut seen = vec![(t.now() / MS, t.view().leds.0)];
    while t.now() < until_ms * MS {
        t.advance_to(t.now() + MS);
        let l = t.view().leds.0;
        if seen.last().map(|s| s.1) != Some(l) {
            seen.push((t.now() / MS, l));
        }
    }
    seen
}

fn uart(t: &mut Twin, at_us: u64, f: &[u8]) -> ResponseFrame {
    t.uart_input(at_us, f);
    ResponseFrame::parse(&t.take_uart_output()).unwrap()
}

fn ble_command(t: &mut Twin, id: u16, mailbox: &[u8]) {
    t.write_mailbox(mailbox).unwrap();
    t.write_command(&id.to_le_bytes()).unwrap();
}

#[test]
fn central_led_sequence_first_pairing_then_bonded() {
    let mut t = central();
    t.controller_connect().unwrap();
    let seq = leds_until(&mut t, 300);
    assert_eq!(
        seq,
        [
            (0, [Blue, Off, Off, Off]),      // Idle
            (5, [Blue, Blue, Off, Off]),     // Scanning
            (45, [Blue, Blue, Blue, Off]),   // Paired
            (105, [Blue, Blue, Blue, Cyan]), // Bond Saved (blue and green, D19)
            (145, [Blue, Blue, Blue, Blue]), // Encrypted Pair
        ]
    );
    assert_eq!(t.view().ble, BleState::Encrypted);
    // The bond went to NVM (D18).
    assert_eq!(t.snapshot().stored_settings.bond, Some(CONTROLLER_BOND));

    // System Reset: the link drops with the board; the controller comes
    // back, already bonded: no Bond Saved this time.
    let r = uart(&mut t, 400 * MS, &guide(0x0015));
    assert_eq!(r.code, ResponseCode::Success);
    t.advance_to(1400 * MS);
    assert!(!t.controller_connected());
    let seq = leds_until(&mut t, 1600);
    assert_eq!(
        seq,
        [
            (1400, [Blue, Off, Off, Off]),
            (1405, [Blue, Blue, Off, Off]),
            (1445, [Blue, Blue, Blue, Off]),
            (1485, [Blue, Blue, Blue, Blue]),
        ]
    );

    // Controller off: Idle, then scanning again.
    assert!(t.controller_disconnect());
    let seq = leds_until(&mut t, 1700);
    assert_eq!(
        seq,
        [
            (1600, [Blue, Off, Off, Off]),
            (1605, [Blue, Blue, Off, Off])
        ]
    );
}

#[test]
fn peripheral_led_sequence() {
    let mut t = peripheral();
    t.host_connect().unwrap();
    let seq = leds_until(&mut t, 100);
    assert_eq!(
        seq,
        [
            (0, [Green, Off, Off, Off]),      // Idle
            (5, [Green, Green, Off, Off]),    // Advertising
            (20, [Green, Green, Green, Off]), // Paired
        ]
    );
    assert!(t.host_connected());
    assert!(t.host_disconnect());
    let seq = leds_until(&mut t, 200);
    assert_eq!(
        seq,
        [
            (100, [Green, Off, Off, Off]),
            (105, [Green, Green, Off, Off])
        ]
    );
    assert!(!t.host_connected());
    // The other role's API says why it cannot be used.
    let e = t.controller_connect().unwrap_err().to_string();
    assert!(e.contains("Peripheral role"), "{e}");
}

#[test]
fn d21_controller_link_loss_stops_the_motors() {
    let mut t = central();
    t.controller_connect().unwrap();
    t.advance_to(200 * MS);
    assert!(t.controller_connected());
    // Tank drive (D20): left Y full forward, right Y half back.
    t.controller_report(0, 32767, 0, -16384).unwrap();
    assert_eq!(t.view().throttles, [100, -50, 100, -50]);
    t.advance_to(700 * MS);
    assert!(t.view().yaw_rate_rps < -0.1, "turning right");
    // A UART command drives too (D24); the link loss still stops all.
    let r = uart(&mut t, 800 * MS, &guide(0x0013));
    assert_eq!(r.code, ResponseCode::Success);
    assert_eq!(t.view().throttles, [100; 4]);
    assert!(t.controller_disconnect());
    assert_eq!(t.view().throttles, [0; 4]);
    assert!(t.controller_report(0, 1, 0, 1).is_err());
}

#[test]
fn d21_host_link_loss_stops_the_motors_and_telemetry() {
    let mut t = peripheral();
    t.host_connect().unwrap();
    t.advance_to(50 * MS);
    ble_command(&mut t, 0x0019, &[1]);
    ble_command(&mut t, 0x0013, &[40, 40, 40, 40]);
    assert_eq!(t.view().throttles, [40; 4]);
    assert_eq!(t.view().telemetry, Switch::On);
    t.advance_to(300 * MS);
    t.host_disconnect();
    let v = t.view();
    assert_eq!(v.throttles, [0; 4]);
    assert_eq!(v.telemetry, Switch::Off, "guide: off on link termination");
    assert!(t.write_command(&[0x16, 0]).is_err());
}

#[test]
fn a_reset_drops_the_ble_link() {
    let mut t = peripheral();
    t.host_connect().unwrap();
    t.advance_to(50 * MS);
    let link = t.host_link().unwrap();
    ble_command(&mut t, 0x0015, &[]);
    let n = t.take_notifications();
    assert_eq!(n.len(), 1);
    t.advance_to(1049 * MS);
    assert!(t.host_connected());
    t.advance_to(1051 * MS);
    assert!(!t.host_connected());
    assert_eq!(t.view().ble, BleState::Idle);
    // The host connects again: a new link.
    t.host_connect().unwrap();
    t.advance_to(1100 * MS);
    assert!(t.host_link().is_some_and(|l| l > link));
}

#[test]
fn d15_telemetry_notifications_timing() {
    let mut t = peripheral();
    t.host_connect().unwrap();
    t.advance_to(50 * MS);
    let t0 = t.now();
    ble_command(&mut t, 0x0019, &[1]);
    t.advance_to(t0 + 3250 * MS);
    let n = t.take_notifications();
    // The command's answer at once...
    assert_eq!(n[0].t_us, t0);
    assert_eq!(n[0].characteristic, Characteristic::CommandResponse);
    let rsp = CommandResponse::parse(&n[0].value).unwrap();
    assert_eq!(rsp.command_id, CommandId::ControlTelemetry);
    assert_eq!(rsp.code, ResponseCode::Success);
    // ...then every 1000 ms packet id 1, and 100 ms later packet id 2, with
    // the same index, counting up (D15).
    let tel: Vec<_> = n[1..].iter().collect();
    assert_eq!(tel.len(), 6);
    for (k, pair) in tel.chunks(2).enumerate() {
        let k = k as u64;
        let (a, b) = (pair[0], pair[1]);
        assert_eq!(a.characteristic, Characteristic::UnsolicitedData);
        assert_eq!(a.value.len(), 20);
        assert_eq!(a.t_us, t0 + (k + 1) * 1000 * MS);
        assert_eq!(b.t_us, a.t_us + 100 * MS);
        match (Telemetry::parse(&a.value), Telemetry::parse(&b.value)) {
            (
                Ok(Telemetry::Imu {
                    index: i1,
                    accel,
                    tof_mm,
                    ..
                }),
                Ok(Telemetry::Currents {
                    index: i2,
                    currents,
                }),
            ) => {
                assert_eq!((i1, i2), (k as u8, k as u8));
                let z = f64::from(accel[2]) * 0.244;
                assert!((950.0..1050.0).contains(&z), "accel z {z} mg");
                assert_eq!(tof_mm, 0, "MODI is off (D14)");
                assert!(currents.iter().all(|c| c.abs() < 0.01), "{currents:?}");
            }
            other => panic!("{other:?}"),
        }
    }
    // No notifications without the command: a fresh twin stays silent.
    let mut quiet = peripheral();
    quiet.host_connect().unwrap();
    quiet.advance_to(5000 * MS);
    assert!(quiet.take_notifications().is_empty());
}

#[test]
fn d14_modi_switches_the_tof() {
    let mut t = central();
    let on = frame(0x0019, &[1]);
    let r = uart(&mut t, 10 * MS, &on);
    assert_eq!(r.sensors.tof_mm, 0, "MODI off by default");
    assert!(r.sensors.accel[2] > 3900);

    // MODI on: stored, then the reset 500 ms later applies it (D10, D12).
    let r = uart(&mut t, 20 * MS, &frame(0x000D, &[0, 1]));
    assert_eq!(r.code, ResponseCode::Success);
    t.advance_to(600 * MS);
    assert_eq!(t.view().settings.modi, Switch::On);
    assert_eq!(t.view().telemetry, Switch::Off, "a reset turns it off");
    let r = uart(&mut t, 700 * MS, &on);
    let truth = t.plant().tof_distance_m() * 1000.0;
    let mm = f64::from(r.sensors.tof_mm);
    assert!(mm > 0.0 && (mm - truth).abs() < 60.0, "{mm} vs {truth}");

    // Driving towards the wall shortens it.
    uart(&mut t, 710 * MS, &frame(0x0013, &[60, 60, 60, 60]));
    let r = uart(&mut t, 1500 * MS, &frame(0x0016, &[]));
    assert!(f64::from(r.sensors.tof_mm) < mm - 100.0, "{:?}", r.sensors);

    // MODI off again: zero.
    uart(&mut t, 1510 * MS, &frame(0x0007, &[]));
    uart(&mut t, 1520 * MS, &frame(0x000D, &[0, 0]));
    t.advance_to(2100 * MS);
    let r = uart(&mut t, 2200 * MS, &on);
    assert_eq!(r.sensors.tof_mm, 0);
}

#[test]
fn d16_csa_gains_reach_the_adc() {
    let mut t = central();
    let r = uart(&mut t, 10 * MS, &frame(0x0018, &[0, 1, 2, 3]));
    assert_eq!(r.code, ResponseCode::Success);
    t.advance_to(600 * MS);
    let gains = [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2];
    assert_eq!(t.view().settings.gains, gains);
    for (m, g) in Motor::ALL.into_iter().zip(gains) {
        assert_eq!(t.plant().csa_gain(m), g);
    }
}

#[test]
fn d18_nvm_file_survives_a_restart() {
    let dir = temp_dir("nvm");
    let path = dir.join("nvm.bin");
    let dz = DeadZones {
        left_x: 100,
        left_y: 5000,
        right_x: 300,
        right_y: 100,
    };
    {
        let nvm = Nvm::File(FileNvm::open(&path, 4096).unwrap());
        let mut t = Twin::new(TwinConfig::default().with_nvm(nvm)).unwrap();
        let mut mb = Vec::new();
        for v in [dz.left_x, dz.left_y, dz.right_x, dz.right_y] {
            mb.extend_from_slice(&v.to_le_bytes());
        }
        let r = uart(&mut t, 10 * MS, &frame(0x0017, &mb));
        assert_eq!(r.code, ResponseCode::Success);
        assert_eq!(t.view().settings.dead_zones, dz, "dead zones apply at once");
    }
    // A new twin on the same file boots with them.
    let nvm = Nvm::File(FileNvm::open(&path, 4096).unwrap());
    let mut t = Twin::new(TwinConfig::default().with_nvm(nvm)).unwrap();
    let snap = t.snapshot();
    assert_eq!(snap.settings.dead_zones, dz);
    assert_eq!(snap.stored_settings.dead_zones, dz);
    assert!(snap.nvm_slot.is_some());
    // And drives with them (D20): 4000 is inside the left Y dead zone.
    t.controller_connect().unwrap();
    t.advance_to(200 * MS);
    t.controller_report(0, 4000, 0, 6554).unwrap();
    assert_eq!(t.view().throttles, [0, 20, 0, 20]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// One scripted session on a twin with an in-memory trace.
fn session(seed: u64) -> String {
    let buf = SharedBuf::default();
    let mut t = Twin::new(
        TwinConfig::default()
            .with_seed(seed)
            .with_trace(buf.trace()),
    )
    .unwrap();
    t.controller_connect().unwrap();
    uart(&mut t, 1000, &frame(0x0019, &[1]));
    for (k, (id, _)) in GUIDE_FRAMES.iter().enumerate() {
        let at = (k as u64 + 1) * 300 * MS;
        t.uart_input(at, &guide(*id));
        t.uart_input(at + 50 * MS, &frame(0x0016, &[]));
    }
    t.advance_to(2500 * MS);
    t.controller_report(0, 20000, 0, -20000).unwrap();
    t.uart_input(2600 * MS, &[0xEF, 0xBE, 0xAD, 0xDE, 0x16]);
    t.advance_to(12_000 * MS);
    t.finish_trace("end_of_script");
    buf.text()
}

#[test]
fn same_seed_same_trace() {
    let a = session(8);
    let b = session(8);
    assert_eq!(a, b);
    assert_ne!(a, session(9), "the seed reaches the sensor noise");
    // The trace shows the whole story.
    let recs: Vec<_> = a
        .lines()
        .map(|l| roverhat_sim::trace::parse_line(l).unwrap())
        .collect();
    let has = |f: &dyn Fn(&TraceEvent) -> bool| recs.iter().any(|r| f(&r.event));
    assert!(has(&|e| matches!(e, TraceEvent::Start { seed: 8, .. })));
    assert!(has(
        &|e| matches!(e, TraceEvent::Ble { state, .. } if state == "bonded")
    ));
    assert!(has(&|e| matches!(e, TraceEvent::NvmWrite { .. })));
    assert!(has(&|e| matches!(e, TraceEvent::Sticks { ly: 20000, .. })));
    assert!(has(&|e| matches!(e, TraceEvent::FrameDropped { .. })));
    assert!(has(
        &|e| matches!(e, TraceEvent::Led { led: 4, color } if color == "cyan")
    ));
    assert!(has(
        &|e| matches!(e, TraceEvent::Reset { cause } if cause == "system_reset")
    ));
}

#[test]
fn d25_the_in_process_host_bonds_in_the_window_and_a_late_new_host_is_refused() {
    // Inside the pairing window the virtual host bonds and commands.
    let mut t = peripheral();
    t.host_connect().unwrap();
    t.advance_to(100 * MS);
    assert_eq!(t.snapshot().settings.hosts.len(), 1);
    t.write_mailbox(&[40]).unwrap();
    t.write_command(&0x0003u16.to_le_bytes()).unwrap();
    assert_eq!(t.view().throttles, [40, 0, 0, 0]);
    assert!(t.host_disconnect());
    // After the window it still reconnects from its bond.
    t.advance_to(61_000 * MS);
    t.host_connect().unwrap();
    t.advance_to(61_100 * MS);
    t.write_mailbox(&[60]).unwrap();
    t.write_command(&0x0003u16.to_le_bytes()).unwrap();
    assert_eq!(t.view().throttles, [60, 0, 0, 0]);

    // A board that boots and sees its first host after 60 s refuses it.
    let mut t = peripheral();
    t.advance_to(60_000 * MS);
    t.host_connect().unwrap();
    t.advance_to(60_100 * MS);
    assert!(t.host_connected());
    assert!(t.snapshot().settings.hosts.is_empty());
    t.write_mailbox(&[40]).unwrap();
    t.write_command(&0x0003u16.to_le_bytes()).unwrap();
    assert_eq!(t.view().throttles, [0; 4]);
    assert!(t.take_notifications().is_empty());
    assert_eq!(t.snapshot().counters.ble_refused, 2);
    assert_eq!(t.snapshot().counters.bonds_refused, 0);
}
