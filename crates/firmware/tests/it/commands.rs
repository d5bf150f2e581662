//! Every command over the UART: response codes, atomic validation, framing.

use crate::common;

use common::{t, Bench, NvmFault};
use roverhat_firmware::settings::Settings;
use roverhat_firmware::{Instant, Output};
use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Peripheral, Switch, TimedThrottle, Timeout, MAILBOX_LEN,
};
use roverhat_protocol::crc::xor8;
use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
use roverhat_protocol::{CommandId, ResponseCode};

fn mb(prefix: &[u8]) -> [u8; MAILBOX_LEN] {
    let mut m = [0u8; MAILBOX_LEN];
    m[..prefix.len()].copy_from_slice(prefix);
    m
}

fn finite_mb(entries: [(i8, i32); 4]) -> [u8; MAILBOX_LEN] {
    let mut m = [0u8; MAILBOX_LEN];
    for (i, (thr, to)) in entries.iter().enumerate() {
        m[i * 5] = thr.to_le_bytes()[0];
        m[i * 5 + 1..i * 5 + 5].copy_from_slice(&to.to_le_bytes());
    }
    m
}

#[test]
fn every_command_succeeds_with_valid_parameters() {
    let cases = [
        Command::SetMotor1(t(10)),
        Command::SetMotor2(t(-20)),
        Command::SetMotors12([t(1), t(2)]),
        Command::KillAll,
        Command::SetMotor3(t(30)),
        Command::SetMotor4(t(-40)),
        Command::SetMotors34([t(3), t(4)]),
        Command::SetAll([t(5), t(6), t(7), t(8)]),
        Command::SetAllFinite([TimedThrottle::new(t(9), Timeout::Forever); 4]),
        Command::Nop,
        Command::SetDeadZones(DeadZones {
            left_x: 1,
            left_y: 2,
            right_x: 3,
            right_y: 4,
        }),
        Command::ControlTelemetry(Switch::On),
        Command::ControlTelemetry(Switch::Off),
    ];
    let mut b = Bench::new();
    for cmd in cases {
        let rsp = b.uart_full(cmd);
        assert_eq!(rsp.command_id, cmd.id());
        assert_eq!(rsp.code, ResponseCode::Success, "{cmd:?}");
    }
    // The three commands that end in a reset, each on a fresh device.
    for cmd in [
        Command::SetPeripheralState {
            peripheral: Peripheral::Modi,
            state: Switch::On,
        },
        Command::SetCsaGains([CsaGain::G1; 4]),
        Command::SystemReset,
    ] {
        let mut b = Bench::new();
        assert_eq!(b.cmd(cmd), ResponseCode::Success, "{cmd:?}");
        assert!(b.dev.reset_pending().is_some());
    }
}

#[test]
fn motor_commands_set_the_right_motors() {
    let mut b = Bench::new();
    b.cmd(Command::SetMotor1(t(11)));
    b.cmd(Command::SetMotor2(t(-22)));
    b.cmd(Command::SetMotor3(t(33)));
    b.cmd(Command::SetMotor4(t(-44)));
    assert_eq!(b.motors(), [11, -22, 33, -44]);
    b.cmd(Command::SetMotors12([t(100), t(-100)]));
    assert_eq!(b.motors(), [100, -100, 33, -44]);
    b.cmd(Command::SetMotors34([t(0), t(1)]));
    assert_eq!(b.motors(), [100, -100, 0, 1]);
    b.cmd(Command::SetAll([t(-1), t(-2), t(-3), t(-4)]));
    assert_eq!(b.motors(), [-1, -2, -3, -4]);
    b.cmd(Command::KillAll);
    assert_eq!(b.motors(), [0; 4]);
}

#[test]
fn d5_unknown_ids_answer_inv_cmd_with_the_same_id() {
    let mut b = Bench::new();
    for id in [
        0x0000u16, 0x0001, 0x0002, 0x0006, 0x0008, 0x000C, 0x000E, 0x000F, 0x001A, 0xFFFF,
    ] {
        assert_eq!(
            b.uart_raw(id, mb(&[100, 100, 100, 100])),
            ResponseCode::InvCmd,
            "{id:#x}"
        );
    }
    assert_eq!(b.motors(), [0; 4]);
    assert_eq!(b.snap().counters.inv_cmd, 10);
}

#[test]
fn d6_to_d9_invalid_parameters_change_nothing() {
    // (command id, mailbox) pairs with one bad field each.
    let cases: Vec<(u16, [u8; MAILBOX_LEN])> = vec![
        (0x0003, mb(&[101])),
        (0x0004, mb(&[0x9B])),     // -101
        (0x0005, mb(&[10, 0x80])), // motor 2 = -128
        (0x0005, mb(&[127, 10])),
        (0x0010, mb(&[0x65])), // 101
        (0x0011, mb(&[0x9B])),
        (0x0012, mb(&[5, 101])),
        (0x0013, mb(&[1, 2, 3, 101])),
        (0x0013, mb(&[101, 2, 3, 4])),
        // D8: timeout below -1, and a bad throttle with a real timeout.
        (0x0014, finite_mb([(10, 0), (10, 0), (10, 0), (10, -2)])),
        (
            0x0014,
            finite_mb([(10, 0), (10, i32::MIN), (10, 0), (10, 0)]),
        ),
        (0x0014, finite_mb([(10, 100), (101, 100), (10, 0), (10, 0)])),
        // D9: peripheral id and state, telemetry, CSA gains.
        (0x000D, mb(&[1, 1])),
        (0x000D, mb(&[0, 2])),
        (0x000D, mb(&[0xFF, 0])),
        (0x0019, mb(&[2])),
        (0x0019, mb(&[0xFF])),
        (0x0018, mb(&[3, 3, 3, 4])),
        (0x0018, mb(&[0xFF, 0, 0, 0])),
    ];
    let mut b = Bench::new();
    b.cmd(Command::SetAll([t(1), t(2), t(3), t(4)]));
    let before = b.snap();
    let writes = b.dev.board().nvm.writes;
    for (id, mailbox) in cases {
        assert_eq!(
            b.uart_raw(id, mailbox),
            ResponseCode::InvParam,
            "{id:#x} {mailbox:?}"
        );
        let now = b.snap();
        assert_eq!(now.motors, before.motors, "{id:#x}");
        assert_eq!(now.deadlines, before.deadlines, "{id:#x}");
        assert_eq!(now.telemetry, before.telemetry);
        assert_eq!(now.stored_settings, before.stored_settings);
        assert_eq!(now.reset_pending, None);
    }
    assert_eq!(
        b.dev.board().nvm.writes,
        writes,
        "no NVM write on INV_PARAM"
    );
}

#[test]
fn d8_minus_one_ignores_the_throttle_byte() {
    // Throttle byte 0x80 (-128) is out of range but ignored with timeout -1.
    let mut b = Bench::new();
    b.cmd(Command::SetAll([t(7); 4]));
    let code = b.uart_raw(
        0x0014,
        finite_mb([(-128, -1), (-128, -1), (50, 0), (-128, -1)]),
    );
    assert_eq!(code, ResponseCode::Success);
    assert_eq!(b.motors(), [7, 7, 50, 7]);
}

#[test]
fn d2_unused_mailbox_bytes_are_ignored() {
    let mut b = Bench::new();
    let mut m = mb(&[42]);
    m[1..].fill(0xAA);
    assert_eq!(b.uart_raw(0x0003, m), ResponseCode::Success);
    assert_eq!(b.motors(), [42, 0, 0, 0]);
}

#[test]
fn d11_failed_nvm_write_answers_failure() {
    for fault in [NvmFault::WriteError, NvmFault::Corrupting] {
        let mut b = Bench::new();
        b.dev.board_mut().nvm.fault = fault;
        let dz = DeadZones {
            left_x: 9,
            left_y: 9,
            right_x: 9,
            right_y: 9,
        };
        assert_eq!(
            b.cmd(Command::SetDeadZones(dz)),
            ResponseCode::Failure,
            "{fault:?}"
        );
        assert_eq!(b.snap().settings.dead_zones, DeadZones::DEFAULT);
        assert_eq!(
            b.cmd(Command::SetCsaGains([CsaGain::G0_25; 4])),
            ResponseCode::Failure
        );
        assert_eq!(
            b.cmd(Command::SetPeripheralState {
                peripheral: Peripheral::Modi,
                state: Switch::On
            }),
            ResponseCode::Failure
        );
        // FAILURE is not a success: no reset window opens.
        assert_eq!(b.dev.reset_pending(), None);
        assert_eq!(b.snap().counters.nvm_failures, 3);
        assert_eq!(b.snap().counters.failure, 3);
        assert!(b
            .take()
            .iter()
            .any(|o| matches!(o, Output::NvmWrite(w) if w.outcome == roverhat_firmware::WriteOutcome::Failed)));
        // The device still works.
        assert_eq!(b.cmd(Command::SetMotor1(t(5))), ResponseCode::Success);
        // And the next boot still sees the defaults.
        let b = b.power_cycle(Default::default());
        assert_eq!(b.snap().settings, Settings::DEFAULT);
    }
}

#[test]
fn response_frames_are_well_formed() {
    let mut b = Bench::new();
    let frame = CommandFrame::from(Command::Nop).to_bytes();
    b.input(roverhat_firmware::Input::Uart(&frame));
    let raw = b
        .take()
        .into_iter()
        .find_map(|o| match o {
            Output::Uart(bytes) => Some(bytes),
            _ => None,
        })
        .unwrap();
    assert_eq!(raw.len(), 39);
    assert_eq!(raw[..4], [0xEF, 0xBE, 0xAD, 0xDE]);
    assert_eq!(raw[4..8], [0x16, 0x00, 0x00, 0x00]);
    // D1: CRC over bytes 4..=37.
    assert_eq!(raw[38], xor8(&raw[4..38]));
    assert_eq!(
        ResponseFrame::parse(&raw).unwrap().code,
        ResponseCode::Success
    );
}

#[test]
fn d23_response_is_queued_by_the_same_call() {
    let mut b = Bench::new();
    b.run_to_ms(1234);
    b.take();
    let frame = CommandFrame::from(Command::SetMotor2(t(3))).to_bytes();
    b.input(roverhat_firmware::Input::Uart(&frame));
    // Bench records outputs with the time of the call that made them.
    let (at, _) = b
        .log
        .iter()
        .find(|(_, o)| matches!(o, Output::Uart(_)))
        .copied()
        .unwrap();
    assert_eq!(at, Instant::from_millis(1234));
}

// ---- framing -------------------------------------------------------------

#[test]
fn d3_bad_crc_is_dropped_silently() {
    let mut b = Bench::new();
    let mut bad = CommandFrame::from(Command::SetMotor1(t(100))).to_bytes();
    bad[26] ^= 0x01;
    assert!(b.uart(&bad).is_empty());
    assert_eq!(b.motors(), [0; 4]);
    assert_eq!(b.snap().counters.crc_drops, 1);
    // The next good frame is taken.
    assert_eq!(b.cmd(Command::SetMotor1(t(1))), ResponseCode::Success);
}

#[test]
fn d3_resync_finds_a_frame_inside_a_false_candidate() {
    let mut b = Bench::new();
    // A false preamble, 5 bytes of junk, then a real frame: the real frame
    // starts inside the 27-byte false candidate.
    let good = CommandFrame::from(Command::SetMotor4(t(-60))).to_bytes();
    let mut stream = vec![0xEF, 0xBE, 0xAD, 0xDE, 1, 2, 3, 4, 5];
    stream.extend_from_slice(&good);
    let rsp = b.uart(&stream);
    assert_eq!(rsp.len(), 1);
    assert_eq!(rsp[0].command_id, CommandId::SetMotor4);
    assert_eq!(b.motors(), [0, 0, 0, -60]);
    assert_eq!(b.snap().counters.crc_drops, 1);
}

#[test]
fn frames_split_across_reads() {
    let mut b = Bench::new();
    let frame = CommandFrame::from(Command::SetMotor3(t(77))).to_bytes();
    for (i, byte) in frame.iter().enumerate() {
        b.run_for_ms(1);
        let rsp = b.uart(&[*byte]);
        assert_eq!(rsp.len(), usize::from(i == 26));
    }
    assert_eq!(b.motors(), [0, 0, 77, 0]);
}

#[test]
fn d4_partial_frame_is_discarded_after_10_ms() {
    let mut b = Bench::new();
    let frame = CommandFrame::from(Command::SetMotor1(t(50))).to_bytes();
    b.uart(&frame[..10]);
    assert_eq!(b.dev.poll_timeout(), Some(Instant::from_millis(10)));
    b.run_to_ms(10);
    assert_eq!(b.snap().counters.uart_timeouts, 1);
    assert_eq!(b.dev.poll_timeout(), None);
    // The rest of the old frame is now junk; no response, no effect.
    assert!(b.uart(&frame[10..]).is_empty());
    assert_eq!(b.motors(), [0; 4]);
    // A whole new frame works.
    assert_eq!(b.cmd(Command::SetMotor1(t(50))), ResponseCode::Success);
}

#[test]
fn d4_gap_just_under_10_ms_keeps_the_frame() {
    let mut b = Bench::new();
    let frame = CommandFrame::from(Command::SetMotor1(t(50))).to_bytes();
    b.uart(&frame[..10]);
    b.run_to(Instant::from_micros(9_999));
    assert_eq!(b.uart(&frame[10..]).len(), 1);
    assert_eq!(b.motors(), [50, 0, 0, 0]);
    assert_eq!(b.snap().counters.uart_timeouts, 0);
}

#[test]
fn d4_late_bytes_without_a_wakeup_still_expire_the_partial_frame() {
    // The caller skipped handle_timeout: handle() applies it first.
    let mut b = Bench::new();
    let frame = CommandFrame::from(Command::SetMotor1(t(50))).to_bytes();
    b.uart(&frame[..10]);
    b.now = Instant::from_millis(50);
    assert!(b.uart(&frame[10..]).is_empty());
    assert_eq!(b.snap().counters.uart_timeouts, 1);
    assert_eq!(b.motors(), [0; 4]);
}

#[test]
fn noise_never_produces_a_response() {
    let mut b = Bench::new();
    let mut x: u32 = 0x1234_5678;
    let noise: Vec<u8> = (0..5000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as u8
        })
        .collect();
    for chunk in noise.chunks(37) {
        b.uart(chunk);
    }
    // Whatever came through must be a consequence of a valid frame.
    let c = b.snap().counters;
    assert_eq!(c.uart_bytes, 5000);
    assert_eq!(
        u64::from(c.success + c.inv_cmd + c.inv_param + c.busy + c.failure),
        c.frames_accepted
    );
}

#[test]
fn a_flood_beyond_the_queue_is_dropped_not_half_done() {
    let mut b = Bench::new();
    let one = CommandFrame::from(Command::Nop).to_bytes();
    let flood: Vec<u8> = one.iter().copied().cycle().take(27 * 100).collect();
    b.dev.handle(b.now, roverhat_firmware::Input::Uart(&flood));
    let mut n = 0;
    while let Some(o) = b.dev.poll_output() {
        if matches!(o, Output::Uart(_)) {
            n += 1;
        }
    }
    let c = b.dev.counters();
    assert_eq!(c.frames_accepted, 100);
    assert_eq!(u64::from(c.success), n);
    assert_eq!(u64::from(c.commands_dropped), 100 - n);
    assert!(n >= 25, "{n}");
    assert_eq!(c.outputs_dropped, 0);
}
