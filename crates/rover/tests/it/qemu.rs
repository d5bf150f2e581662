//! End to end against the firmware on an emulated microcontroller: the
//! board image of `boards/qemu-mps2-an386` running in QEMU, reached through
//! its UART0 pseudo-terminal with the `rover` binary and the SDK's serial
//! transport, its motors seen in the UART1 trace.
//!
//! Run by `cargo xtask qemu-test`, which builds the image, starts QEMU and
//! runs this file with `ROVERHAT_QEMU=1`, `ROVERHAT_QEMU_PORT` (the
//! pty link) and `ROVERHAT_QEMU_TRACE` (the trace file). Without
//! `ROVERHAT_QEMU=1` every test returns at once (a plain `cargo test` on a
//! machine without QEMU); with it set, a board that cannot be reached fails
//! the test.
//!
//! # Stalls
//!
//! A loaded machine can stall QEMU for tens of milliseconds, longer than the
//! 10 ms inter-byte timeout (D4): the board then discards the frame it was
//! receiving, exactly as a real board would after such a gap. Each frame is
//! written in one `write`, and a frame that goes unanswered is sent again
//! (at most [`ATTEMPTS`] times) only when the board's own trace shows a D4
//! discard (`frame_dropped`, `timeout`) since it was written. An answer
//! missing without that discard in the trace is a real loss and fails the
//! test; so does a stall on every attempt. `rover ping` is checked the same
//! way: every NOP it lost must be a D4 discard in the trace or an answer
//! the trace shows the board sent late.

use crate::common;

use std::io::{BufRead, BufReader, Seek, SeekFrom};
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use roverhat::transport::{SerialTransport, Transport};
use roverhat_protocol::accumulator::{Feed, ResponseAccumulator};
use roverhat_protocol::command::{
    Command, Peripheral, Switch, Throttle, TimedThrottle, Timeout, MAILBOX_LEN,
};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
use roverhat_protocol::{CommandId, ResponseCode};
use serde_json::Value;

use common::run;

/// Sends of one frame before a test gives up on stalls.
const ATTEMPTS: usize = 3;
/// How long an answer may take, host stalls included.
const ANSWER_WITHIN: Duration = Duration::from_millis(1000);

/// One test at a time talks to the one board.
static BOARD: Mutex<()> = Mutex::new(());

/// The running board, or `None` when the suite is not enabled.
struct Board {
    port: String,
    trace: PathBuf,
}

fn board() -> Option<Board> {
    if std::env::var("ROVERHAT_QEMU").ok().as_deref() != Some("1") {
        return None;
    }
    let var = |name: &str| {
        std::env::var(name).unwrap_or_else(|_| {
            panic!("ROVERHAT_QEMU=1 but {name} is not set: run `cargo xtask qemu-test`")
        })
    };
    let port = var("ROVERHAT_QEMU_PORT");
    let trace = PathBuf::from(var("ROVERHAT_QEMU_TRACE"));
    assert!(
        std::path::Path::new(&port).exists(),
        "ROVERHAT_QEMU=1 but the emulated board's port {port} does not exist"
    );
    assert!(trace.is_file(), "no trace file {}", trace.display());
    Some(Board { port, trace })
}

/// Trace lines from a point on.
struct Trace {
    path: PathBuf,
}

impl Trace {
    /// Where the trace ends now.
    fn mark(&self) -> u64 {
        std::fs::metadata(&self.path).map(|m| m.len()).unwrap()
    }

    /// The complete lines written since `mark`, parsed.
    fn since(&self, mark: u64) -> Vec<Value> {
        let mut f = std::fs::File::open(&self.path).unwrap();
        f.seek(SeekFrom::Start(mark)).unwrap();
        BufReader::new(f)
            .lines()
            .map_while(Result::ok)
            .filter_map(|l| serde_json::from_str(&l).ok())
            .collect()
    }

    /// Events named `event` since `mark`.
    fn events(&self, mark: u64, event: &str) -> Vec<Value> {
        self.since(mark)
            .into_iter()
            .filter(|v| v["event"] == event)
            .collect()
    }

    /// How many frames the board discarded for `reason` since `mark`.
    fn drops(&self, mark: u64, reason: &str) -> usize {
        self.events(mark, "frame_dropped")
            .iter()
            .filter(|v| v["reason"] == reason)
            .count()
    }

    /// Waits up to `within` for an event named `event` since `mark`.
    fn wait_for(&self, mark: u64, event: &str, within: Duration) -> Option<Value> {
        let end = Instant::now() + within;
        loop {
            if let Some(v) = self.events(mark, event).into_iter().next() {
                return Some(v);
            }
            if Instant::now() > end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// The board's UART through the SDK's serial transport, and its trace.
struct BoardPort {
    port: SerialTransport,
    trace: Trace,
    acc: ResponseAccumulator,
}

impl BoardPort {
    fn open(b: &Board) -> BoardPort {
        let mut port = SerialTransport::open(b.port.clone()).unwrap();
        port.discard_input().unwrap();
        BoardPort {
            port,
            trace: Trace {
                path: b.trace.clone(),
            },
            acc: ResponseAccumulator::new(),
        }
    }

    /// The next response frame within `within`, if any.
    fn response(&mut self, within: Duration) -> Option<ResponseFrame> {
        let end = Instant::now() + within;
        let mut buf = [0u8; 64];
        loop {
            let n = self.port.read(&mut buf, end).unwrap();
            if n == 0 {
                return None;
            }
            let mut rest = &buf[..n];
            while !rest.is_empty() {
                match self.acc.feed(rest) {
                    Feed::Consumed => rest = &[],
                    Feed::Frame { frame, rest: r } => {
                        assert!(r.is_empty(), "bytes after a response: {r:02x?}");
                        return Some(frame);
                    }
                    Feed::Dropped { reason, .. } => {
                        panic!("a garbled response from the board: {reason:?}")
                    }
                }
            }
        }
    }

    /// Writes `frame` in one write and returns its answer; sends it again
    /// only when the trace shows the board discarded it for a stall (D4).
    fn ask_bytes(&mut self, frame: &[u8]) -> ResponseFrame {
        for attempt in 1..=ATTEMPTS {
            let mark = self.trace.mark();
            self.port.write_all(frame).unwrap();
            if let Some(r) = self.response(ANSWER_WITHIN) {
                return r;
            }
            let stalls = self.trace.drops(mark, "timeout");
            assert!(
                stalls > 0,
                "frame {frame:02x?} unanswered and the board reported no D4 discard: a loss"
            );
            eprintln!("attempt {attempt}: a stall cut the frame (D4 discard in the trace)");
        }
        panic!("{ATTEMPTS} attempts of {frame:02x?} all cut by stalls");
    }

    fn ask(&mut self, command: Command) -> ResponseFrame {
        self.ask_bytes(&CommandFrame::from(command).to_bytes())
    }

    /// Asks and checks the code and that the id is echoed.
    fn expect(&mut self, command: Command, code: ResponseCode) -> ResponseFrame {
        let id = command.id();
        let r = self.ask(command);
        assert_eq!((r.command_id, r.code), (id, code), "{command:?}");
        r
    }

    /// Waits for the board's power-on reset after `mark` and for it to
    /// answer again.
    fn wait_reset(&mut self, mark: u64, cause: &str) {
        let v = self
            .trace
            .wait_for(mark, "reset", Duration::from_secs(5))
            .expect("the board did not reset");
        assert_eq!(v["cause"], cause, "{v}");
        self.expect(Command::Nop, ResponseCode::Success);
    }
}

fn t(p: i64) -> Throttle {
    Throttle::new(p).unwrap()
}

/// Holds the board for one test.
fn take() -> Option<(std::sync::MutexGuard<'static, ()>, Board)> {
    let b = board()?;
    let guard = BOARD
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    Some((guard, b))
}

#[test]
fn rover_ping_and_throttle() {
    let Some((_g, b)) = take() else { return };
    let trace = Trace {
        path: b.trace.clone(),
    };
    let mark = trace.mark();
    let count = 200;
    let (out, err, code) = run(&[
        "--port",
        &b.port,
        "--json",
        "ping",
        "--count",
        &count.to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    eprintln!("rover ping against the emulated board: {v}");
    let answered = v["answered"].as_u64().unwrap();
    let lost = v["lost"].as_u64().unwrap();
    assert_eq!(answered + lost, count, "{v}");
    // Every NOP the board did not answer must be a D4 discard it reported;
    // every other loss an answer it sent that came after ping's 50 ms.
    let sent_by_board = trace
        .events(mark, "response")
        .iter()
        .filter(|r| r["command_id"] == 0x16)
        .count() as u64;
    let cut = trace.drops(mark, "timeout") as u64;
    assert_eq!(
        count.saturating_sub(sent_by_board),
        cut,
        "NOPs unanswered by the board without a D4 discard: {v}"
    );
    assert!(
        lost <= count / 20,
        "stalls cost more than 5 % of the NOPs: {v}"
    );
    if lost > 0 {
        eprintln!(
            "{lost} lost to stalls: {cut} cut (D4), {} answered late",
            lost - cut
        );
    }

    // The README's first commands: throttle and kill, seen in the trace.
    let mark = trace.mark();
    let (_, err, code) = run(&["--port", &b.port, "throttle", "1=50"]);
    assert_eq!(code, 0, "{err}");
    let (_, err, code) = run(&["--port", &b.port, "kill"]);
    assert_eq!(code, 0, "{err}");
    let motors: Vec<Value> = trace
        .events(mark, "motors")
        .into_iter()
        .map(|m| m["throttle"].clone())
        .collect();
    assert_eq!(
        motors,
        vec![
            serde_json::json!([50, 0, 0, 0]),
            serde_json::json!([0, 0, 0, 0])
        ]
    );
}

#[test]
fn every_guide_example_frame_answers_success() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    // The six example frames of the vendor guide (docs/protocol.md, whose
    // bytes crates/protocol/tests/doc_frames.rs checks).
    let un = TimedThrottle::UNCHANGED;
    let timed = |p, ms| TimedThrottle::new(t(p), Timeout::millis(ms).unwrap());
    let examples = [
        Command::SetMotors12([t(50), t(-100)]),
        Command::SetAll([t(100); 4]),
        Command::KillAll,
        Command::SetMotor1(t(100)),
        Command::SetAllFinite([
            un,
            timed(100, 5000),
            TimedThrottle::new(t(50), Timeout::Forever),
            timed(-25, 10_000),
        ]),
        Command::SystemReset,
    ];
    for c in examples {
        let mark = link.trace.mark();
        link.expect(c, ResponseCode::Success);
        if c == Command::SystemReset {
            link.wait_reset(mark, "system_reset");
        }
    }
    link.expect(Command::KillAll, ResponseCode::Success);
}

#[test]
fn unknown_id_is_inv_cmd_and_throttle_101_is_inv_param_with_no_motor_moved() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    // The trace comes over the board's second UART, a little after the
    // answers: marked before the first command, it holds exactly the three
    // answers below once they are all in.
    let mark = link.trace.mark();
    let r =
        link.ask_bytes(&CommandFrame::new(CommandId::from(0x0042), [0; MAILBOX_LEN]).to_bytes());
    assert_eq!(
        (r.command_id, r.code),
        (CommandId::from(0x0042), ResponseCode::InvCmd)
    );

    // D6: 101 % is refused whole; no motor moves.
    let mut mailbox = [0u8; MAILBOX_LEN];
    mailbox[0] = 101;
    let r = link.ask_bytes(&CommandFrame::new(CommandId::SetMotor1, mailbox).to_bytes());
    assert_eq!(
        (r.command_id, r.code),
        (CommandId::SetMotor1, ResponseCode::InvParam)
    );
    let mut mailbox = [0u8; MAILBOX_LEN];
    mailbox[..4].copy_from_slice(&[10, 20, 101, 30]);
    let r = link.ask_bytes(&CommandFrame::new(CommandId::SetAll, mailbox).to_bytes());
    assert_eq!(r.code, ResponseCode::InvParam);
    let end = Instant::now() + Duration::from_secs(2);
    while link.trace.events(mark, "response").len() < 3 && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(link.trace.events(mark, "motors"), Vec::<Value>::new());
    let responses: Vec<(Value, Value)> = link
        .trace
        .events(mark, "response")
        .iter()
        .map(|r| (r["command_id"].clone(), r["code"].clone()))
        .collect();
    assert_eq!(
        responses,
        [(0x42, 0xFE), (0x03, 0xFD), (0x13, 0xFD)]
            .map(|(id, code)| (Value::from(id), Value::from(code)))
            .to_vec()
    );
}

#[test]
fn bad_crc_is_dropped_and_the_next_frame_answered() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    let mut bad = CommandFrame::from(Command::SetMotor1(t(30))).to_bytes();
    bad[26] ^= 0x55;
    let mut checked = false;
    for _ in 0..ATTEMPTS {
        let mark = link.trace.mark();
        link.port.write_all(&bad).unwrap();
        // D3: no answer to a bad checksum.
        assert_eq!(link.response(Duration::from_millis(300)), None);
        if link.trace.drops(mark, "bad_crc") == 1 {
            assert_eq!(link.trace.events(mark, "motors"), Vec::<Value>::new());
            checked = true;
            break;
        }
        assert!(
            link.trace.drops(mark, "timeout") > 0,
            "a bad frame neither dropped for its checksum nor cut by a stall"
        );
    }
    assert!(checked, "every attempt cut by a stall");
    link.expect(Command::Nop, ResponseCode::Success);
}

#[test]
fn a_partial_frame_is_discarded_after_the_inter_byte_timeout() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    let mark = link.trace.mark();
    let frame = CommandFrame::from(Command::SetMotor1(t(20))).to_bytes();
    link.port.write_all(&frame[..13]).unwrap();
    // D4: 10 ms without a byte ends the candidate.
    std::thread::sleep(Duration::from_millis(60));
    assert!(link.trace.drops(mark, "timeout") >= 1, "no D4 discard");
    let r = link.expect(Command::Nop, ResponseCode::Success);
    assert_eq!(r.command_id, CommandId::Nop);
    assert_eq!(
        link.response(Duration::from_millis(100)),
        None,
        "one answer only"
    );
    assert_eq!(link.trace.events(mark, "motors"), Vec::<Value>::new());
}

#[test]
fn a_finite_throttle_stops_its_motor_on_time() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    let mark = link.trace.mark();
    let forever = |p| TimedThrottle::new(t(p), Timeout::Forever);
    link.expect(
        Command::SetAllFinite([
            TimedThrottle::new(t(40), Timeout::millis(300).unwrap()),
            forever(0),
            forever(-20),
            forever(0),
        ]),
        ResponseCode::Success,
    );
    std::thread::sleep(Duration::from_millis(600));
    let motors = link.trace.events(mark, "motors");
    assert_eq!(motors.len(), 2, "{motors:?}");
    assert_eq!(motors[0]["throttle"], serde_json::json!([40, 0, -20, 0]));
    assert_eq!(motors[1]["throttle"], serde_json::json!([0, 0, -20, 0]));
    // On the board's clock: 300 ms, late by at most a QEMU stall (D8).
    let ms = motors[1]["t_ms"].as_f64().unwrap() - motors[0]["t_ms"].as_f64().unwrap();
    assert!((300.0..350.0).contains(&ms), "stopped after {ms} ms");
    eprintln!("0x0014 timeout of 300 ms stopped motor 1 after {ms:.3} ms");
    link.expect(Command::KillAll, ResponseCode::Success);
}

#[test]
fn the_reset_window_answers_busy_and_nop_and_telemetry_is_off_after_it() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    // Telemetry on: responses carry the model's sensors (+1 g on Z).
    let r = link.expect(Command::ControlTelemetry(Switch::On), ResponseCode::Success);
    let z_mg = f64::from(r.sensors.accel[2]) * 0.244;
    assert!((900.0..1100.0).contains(&z_mg), "{:?}", r.sensors);
    let r = link.expect(Command::SetMotor1(t(60)), ResponseCode::Success);
    assert_ne!(r.sensors, Default::default());
    // The current follows the throttle with a lag of about 50 ms.
    std::thread::sleep(Duration::from_millis(300));
    let r = link.expect(Command::Nop, ResponseCode::Success);
    assert!(r.sensors.currents[0] > 0.1, "{:?}", r.sensors);
    assert_eq!(r.sensors.currents[1], 0.0, "{:?}", r.sensors);

    // System Reset: 1 s of BUSY for commands, NOP still SUCCESS (D10).
    let mark = link.trace.mark();
    link.expect(Command::SystemReset, ResponseCode::Success);
    link.expect(Command::SetMotor2(t(10)), ResponseCode::Busy);
    link.expect(Command::ControlTelemetry(Switch::On), ResponseCode::Busy);
    link.expect(Command::Nop, ResponseCode::Success);
    assert_eq!(link.trace.events(mark, "reset"), Vec::<Value>::new());
    link.wait_reset(mark, "system_reset");

    // After the power-on reset (D12): motors stopped, telemetry off.
    let r = link.expect(Command::Nop, ResponseCode::Success);
    assert_eq!(
        r.sensors,
        Default::default(),
        "telemetry is off after a reset"
    );
    let motors = link.trace.events(mark, "motors");
    assert!(
        motors
            .iter()
            .all(|m| m["throttle"] == serde_json::json!([0, 0, 0, 0])),
        "{motors:?}"
    );
    link.expect(Command::SetMotor2(t(10)), ResponseCode::Success);
    link.expect(Command::KillAll, ResponseCode::Success);
}

#[test]
fn settings_survive_the_reset_and_modi_gates_the_tof() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    let modi = |state| Command::SetPeripheralState {
        peripheral: Peripheral::Modi,
        state,
    };
    let tof = |link: &mut BoardPort| {
        let r = link.expect(Command::ControlTelemetry(Switch::On), ResponseCode::Success);
        assert_ne!(r.sensors.accel[2], 0, "telemetry on: {:?}", r.sensors);
        r.sensors.tof_mm
    };

    // MODI on: stored (D18), applied at the reset 500 ms later (D10); the
    // TOF then reads the model's fixed distance (D14).
    let mark = link.trace.mark();
    link.expect(modi(Switch::On), ResponseCode::Success);
    link.wait_reset(mark, "settings_changed");
    assert_eq!(tof(&mut link), 420);

    // A System Reset restarts the chip; the setting survives it.
    let mark = link.trace.mark();
    link.expect(Command::SystemReset, ResponseCode::Success);
    link.wait_reset(mark, "system_reset");
    assert_eq!(tof(&mut link), 420, "MODI survives the reset (D18)");

    // MODI off again: the TOF reads 0.
    let mark = link.trace.mark();
    link.expect(modi(Switch::Off), ResponseCode::Success);
    link.wait_reset(mark, "settings_changed");
    assert_eq!(tof(&mut link), 0);
    link.expect(
        Command::ControlTelemetry(Switch::Off),
        ResponseCode::Success,
    );
}

#[test]
fn currents_follow_the_throttle_signed_within_full_scale() {
    let Some((_g, b)) = take() else { return };
    let mut link = BoardPort::open(&b);
    link.expect(Command::ControlTelemetry(Switch::On), ResponseCode::Success);
    link.expect(
        Command::SetAll([t(100), t(-50), t(0), t(25)]),
        ResponseCode::Success,
    );
    std::thread::sleep(Duration::from_millis(400));
    let c = link
        .expect(Command::Nop, ResponseCode::Success)
        .sensors
        .currents;
    // The model draws 80 % of the CSA full scale at 100 % (D16; the
    // default gain's full scale is 0.825 A), settled after 8 time constants.
    assert!(
        c[0] > 0.0 && c[1] < 0.0 && c[2] == 0.0 && c[3] > 0.0,
        "{c:?}"
    );
    assert!((c[0] - 0.66).abs() < 0.02, "{c:?}");
    assert!((c[0] / c[1] + 2.0).abs() < 0.05, "proportional: {c:?}");
    assert!((c[0] / c[3] - 4.0).abs() < 0.1, "proportional: {c:?}");
    link.expect(Command::KillAll, ResponseCode::Success);
    std::thread::sleep(Duration::from_millis(600));
    let c = link
        .expect(Command::Nop, ResponseCode::Success)
        .sensors
        .currents;
    assert_eq!(c, [0.0; 4], "zero once stopped");
    link.expect(
        Command::ControlTelemetry(Switch::Off),
        ResponseCode::Success,
    );
}
