//! Several TCP clients on one twin (`rover sim --tcp`): they take turns at
//! the UART, one command in flight at a time, each answer going to the
//! client that sent the command; telemetry is board state (P6); clients
//! coming and going are traced.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use roverhat_protocol::accumulator::ResponseAccumulator;
use roverhat_protocol::frame::ResponseFrame;
use roverhat_protocol::{CommandId, ResponseCode};
use roverhat_sim::trace::TraceEvent;

use crate::common::{args, frame, read_response, temp_dir, Running};

const NOP: u16 = 0x0016;
const SET_MOTOR1: u16 = 0x0003;
const SET_MOTOR2: u16 = 0x0004;
const TELEMETRY: u16 = 0x0019;

fn connect(addr: std::net::SocketAddr) -> TcpStream {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    s
}

fn answer(s: &mut TcpStream, acc: &mut ResponseAccumulator) -> ResponseFrame {
    read_response(s, acc, Duration::from_secs(3))
        .expect("no answer over TCP")
        .1
}

/// The next `n` answers on `s` (several may come in one read).
fn answers(s: &mut TcpStream, n: usize) -> Vec<CommandId> {
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    let mut raw = Vec::new();
    let mut buf = [0u8; 512];
    while raw.len() < n * 39 && std::time::Instant::now() < deadline {
        if let Ok(k) = s.read(&mut buf) {
            raw.extend_from_slice(&buf[..k]);
        }
    }
    // Whole answers only, and nothing past them.
    std::thread::sleep(Duration::from_millis(50));
    if let Ok(k) = s.read(&mut buf) {
        raw.extend_from_slice(&buf[..k]);
    }
    assert_eq!(raw.len(), n * 39, "{raw:02X?}");
    raw.chunks(39)
        .map(|c| ResponseFrame::parse(c).unwrap().command_id)
        .collect()
}

/// Two clients on one paced twin send commands at the same time, each
/// waiting for its answer before the next: every answer reaches the
/// client that asked, and the frames reach the device interleaved.
#[test]
fn two_tcp_clients_on_one_twin_both_get_their_answers() {
    let dir = temp_dir("tcp-clients");
    let trace = dir.join("trace.jsonl");
    let a = args(&[
        "--nvm",
        ":memory:",
        "--tcp",
        "127.0.0.1:0",
        "--baud",
        "115200",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    let server = Running::start(&a);
    let addr = server.tcp.unwrap();
    const ROUNDS: usize = 40;
    let client = |id: u16, mailbox: fn(usize) -> Vec<u8>| {
        std::thread::spawn(move || {
            let mut s = connect(addr);
            let mut acc = ResponseAccumulator::new();
            let mut got = Vec::new();
            for k in 0..ROUNDS {
                s.write_all(&frame(id, &mailbox(k))).unwrap();
                let r = answer(&mut s, &mut acc);
                got.push((r.command_id, r.code));
            }
            // Nothing more comes: no one else's answers.
            let extra = read_response(&mut s, &mut acc, Duration::from_millis(100));
            (got, extra.map(|(_, r)| r.command_id))
        })
    };
    let one = client(SET_MOTOR1, |k| vec![(k % 50) as u8]);
    let two = client(SET_MOTOR2, |k| vec![(k % 30) as u8 + 1]);
    let (got1, extra1) = one.join().unwrap();
    let (got2, extra2) = two.join().unwrap();
    // Time for the twin to see them leave.
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(extra1, None);
    assert_eq!(extra2, None);
    assert_eq!(
        got1,
        vec![(CommandId::from(SET_MOTOR1), ResponseCode::Success); ROUNDS]
    );
    assert_eq!(
        got2,
        vec![(CommandId::from(SET_MOTOR2), ResponseCode::Success); ROUNDS]
    );
    let server = server.stop();
    // The last value each client set is in force.
    assert_eq!(server.twin().view().throttles[..2], [39, 10]);
    drop(server);

    let records: Vec<_> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| roverhat_sim::trace::parse_line(l).unwrap())
        .collect();
    let frames: Vec<u16> = records
        .iter()
        .filter_map(|r| match r.event {
            TraceEvent::Frame { command_id } => Some(command_id),
            _ => None,
        })
        .collect();
    assert_eq!(frames.len(), 2 * ROUNDS);
    // Interleaved: the device saw the clients' frames alternate, not one
    // client's forty and then the other's.
    let switches = frames.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(switches >= ROUNDS / 2, "{switches} switches: {frames:?}");
    // Every frame answered before the next came in: one in flight.
    let mut open = 0i32;
    for r in &records {
        match r.event {
            TraceEvent::Frame { .. } => {
                open += 1;
                assert_eq!(open, 1, "two frames in flight at {} ms", r.t_ms);
            }
            TraceEvent::Response { .. } => open -= 1,
            _ => {}
        }
    }
    // Both clients were seen coming and going.
    let clients: Vec<(bool, usize)> = records
        .iter()
        .filter_map(|r| match &r.event {
            TraceEvent::Client {
                connected, clients, ..
            } => Some((*connected, *clients)),
            _ => None,
        })
        .collect();
    assert_eq!(clients.iter().filter(|c| c.0).count(), 2, "{clients:?}");
    assert_eq!(clients.iter().filter(|c| !c.0).count(), 2, "{clients:?}");
    assert!(clients.contains(&(true, 2)), "{clients:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Clients that write several frames without waiting still get their own
/// answers, all of them.
#[test]
fn pipelined_frames_from_two_clients_are_answered_to_each() {
    let a = args(&[
        "--nvm",
        ":memory:",
        "--tcp",
        "127.0.0.1:0",
        "--baud",
        "115200",
    ]);
    let server = Running::start(&a);
    let addr = server.tcp.unwrap();
    let mut one = connect(addr);
    let mut two = connect(addr);
    let burst = |id: u16| -> Vec<u8> { (0..8).flat_map(|_| frame(id, &[])).collect() };
    one.write_all(&burst(NOP)).unwrap();
    two.write_all(&burst(SET_MOTOR1)).unwrap();
    assert_eq!(answers(&mut one, 8), vec![CommandId::from(NOP); 8]);
    assert_eq!(answers(&mut two, 8), vec![CommandId::from(SET_MOTOR1); 8]);
    drop(server);
}

/// P6: telemetry is the board's. One client turns it on; the other's
/// answers carry the sensors too, and its turning it off is for both.
#[test]
fn telemetry_turned_on_by_one_client_shows_in_the_others_answers() {
    let a = args(&["--nvm", ":memory:", "--tcp", "127.0.0.1:0"]);
    let server = Running::start(&a);
    let addr = server.tcp.unwrap();
    let mut one = connect(addr);
    let mut two = connect(addr);
    let mut acc1 = ResponseAccumulator::new();
    let mut acc2 = ResponseAccumulator::new();
    two.write_all(&frame(NOP, &[])).unwrap();
    assert_eq!(
        answer(&mut two, &mut acc2).sensors.accel,
        [0; 3],
        "D13: off"
    );
    one.write_all(&frame(TELEMETRY, &[1])).unwrap();
    assert_eq!(answer(&mut one, &mut acc1).code, ResponseCode::Success);
    two.write_all(&frame(NOP, &[])).unwrap();
    let z = answer(&mut two, &mut acc2).sensors.accel[2];
    assert!(f64::from(z) * 0.244 > 800.0, "accel Z {z}");
    two.write_all(&frame(TELEMETRY, &[0])).unwrap();
    assert_eq!(answer(&mut two, &mut acc2).code, ResponseCode::Success);
    one.write_all(&frame(NOP, &[])).unwrap();
    assert_eq!(answer(&mut one, &mut acc1).sensors.accel, [0; 3]);
    drop(server);
}
