//! The six example frames of the guide's "UART Interface Debug" section, fed
//! over the UART one after another, with the motor state and timing each
//! one must produce.

use crate::common;

use common::{hex, Bench};
use roverhat_firmware::{Instant, Output, ResetCause};
use roverhat_protocol::{CommandId, ResponseCode};

const SET_12: &str = "0xEF 0xBE 0xAD 0xDE 0x05 0x00 0x32 0x9C 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0xAB";
const SET_ALL: &str = "0xEF 0xBE 0xAD 0xDE 0x13 0x00 0x64 0x64 0x64 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x13";
const KILL: &str = "0xEF 0xBE 0xAD 0xDE 0x07 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x07";
const SET_1: &str = "0xEF 0xBE 0xAD 0xDE 0x03 0x00 0x64 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x67";
const FINITE: &str = "0xEF 0xBE 0xAD 0xDE 0x14 0x00 0x00 0xFF 0xFF 0xFF 0xFF 0x64 0x88 0x13 0x00 0x00 0x32 0x00 0x00 0x00 0x00 0xE7 0x10 0x27 0x00 0x00 0x09";
const RESET: &str = "0xEF 0xBE 0xAD 0xDE 0x15 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x00 0x15";

/// Sends one guide frame at `ms` and checks that its SUCCESS response came
/// out of the same call (D23) for the right command.
fn send(b: &mut Bench, ms: u64, frame: &str, id: CommandId) {
    b.run_to_ms(ms);
    let rsp = b.uart(&hex(frame));
    assert_eq!(rsp.len(), 1, "{id}");
    assert_eq!(rsp[0].command_id, id);
    assert_eq!(rsp[0].code, ResponseCode::Success, "{id}");
    // Telemetry is off at boot (D13): the sensor block is zero.
    assert_eq!(rsp[0].sensors, Default::default());
}

#[test]
fn guide_examples_drive_the_motors_as_described() {
    let mut b = Bench::new();

    send(&mut b, 100, SET_12, CommandId::SetMotors12);
    assert_eq!(b.motors(), [50, -100, 0, 0]);

    send(&mut b, 200, SET_ALL, CommandId::SetAll);
    assert_eq!(b.motors(), [100, 100, 100, 100]);

    send(&mut b, 300, KILL, CommandId::KillAll);
    assert_eq!(b.motors(), [0, 0, 0, 0]);

    send(&mut b, 400, SET_1, CommandId::SetMotor1);
    assert_eq!(b.motors(), [100, 0, 0, 0]);

    // D8: motor 1 unchanged (-1), motor 2 100 % for 5 s, motor 3 50 %
    // indefinitely, motor 4 -25 % for 10 s.
    send(&mut b, 500, FINITE, CommandId::SetAllFinite);
    assert_eq!(b.motors(), [100, 100, 50, -25]);
    assert_eq!(b.dev.poll_timeout(), Some(Instant::from_millis(5500)));

    // One microsecond before the deadline nothing has changed.
    b.run_to(Instant::from_micros(5_499_999));
    assert_eq!(b.motors(), [100, 100, 50, -25]);
    b.run_to_ms(20_000);
    assert_eq!(b.motors(), [100, 0, 50, 0]);

    let log = b.motor_log();
    let after_finite: Vec<_> = log
        .iter()
        .filter(|(at, _)| *at > Instant::from_millis(500))
        .copied()
        .collect();
    assert_eq!(
        after_finite,
        [
            (Instant::from_millis(5500), [100, 0, 50, -25]),
            (Instant::from_millis(10_500), [100, 0, 50, 0]),
        ]
    );
    assert_eq!(b.snap().counters.motor_timeouts, 2);

    // System Reset: SUCCESS now, power-on reset exactly 1 s later (D10).
    send(&mut b, 20_000, RESET, CommandId::SystemReset);
    assert_eq!(b.dev.reset_pending(), Some(Instant::from_millis(21_000)));
    b.take();
    b.run_to_ms(20_999);
    assert!(b.take().is_empty());
    assert_eq!(b.motors(), [100, 0, 50, 0]);
    b.run_to_ms(21_000);
    let outs = b.take();
    assert!(outs.contains(&Output::Reset(ResetCause::SystemReset)));
    assert_eq!(b.motors(), [0, 0, 0, 0]);
    assert_eq!(
        b.motor_log().last(),
        Some(&(Instant::from_millis(21_000), [0, 0, 0, 0]))
    );
    assert_eq!(b.dev.reset_pending(), None);
    assert_eq!(b.snap().counters.frames_accepted, 6);
}

#[test]
fn guide_examples_in_one_burst() {
    // All six frames in a single UART read: six responses, in order.
    let mut b = Bench::new();
    let mut bytes = Vec::new();
    for f in [SET_12, SET_ALL, KILL, SET_1, FINITE, RESET] {
        bytes.extend(hex(f));
    }
    let rsp = b.uart(&bytes);
    let ids: Vec<u16> = rsp.iter().map(|r| r.command_id.value()).collect();
    assert_eq!(ids, [0x05, 0x13, 0x07, 0x03, 0x14, 0x15]);
    assert!(rsp.iter().all(|r| r.code == ResponseCode::Success));
    assert_eq!(b.motors(), [100, 100, 50, -25]);
    // The reset at +1 s comes before the 5 s timeout and cancels it (D12).
    b.run_to_ms(1000);
    assert_eq!(b.motors(), [0, 0, 0, 0]);
    assert_eq!(b.dev.poll_timeout(), None);
}
