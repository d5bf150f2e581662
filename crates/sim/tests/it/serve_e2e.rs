//! End to end over the pseudo-terminal and TCP, at real speed, with a plain
//! serial host: the guide's six example frames get their answers, the
//! motors do what the frames say (currents with telemetry on, `motors`
//! events in the trace), hosts come and go.

use crate::common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use common::*;
use roverhat_protocol::accumulator::ResponseAccumulator;
use roverhat_protocol::frame::ResponseFrame;
use roverhat_protocol::{CommandId, ResponseCode};
use roverhat_sim::trace::TraceEvent;

/// Lets the motors settle, then samples the currents with a NOP.
fn currents_after(host: &mut PtyHost, settle_ms: u64) -> [f32; 4] {
    std::thread::sleep(Duration::from_millis(settle_ms));
    let (_, r) = host.command(&frame(0x0016, &[]));
    assert_eq!(r.code, ResponseCode::Success);
    r.sensors.currents
}

fn check_answer(raw: &[u8; 39], r: &ResponseFrame, id: u16) {
    assert_eq!(&raw[..4], &[0xEF, 0xBE, 0xAD, 0xDE]);
    assert_eq!(u16::from_le_bytes([raw[4], raw[5]]), id, "echoed id");
    assert_eq!(u16::from_le_bytes([raw[6], raw[7]]), 0x0000, "SUCCESS");
    // D1: XOR of bytes 4..=37.
    assert_eq!(raw[38], raw[4..38].iter().fold(0, |a, b| a ^ b));
    assert_eq!(r.command_id, CommandId::from(id));
    assert_eq!(r.code, ResponseCode::Success);
}

#[test]
fn guide_frames_over_the_pty() {
    let dir = temp_dir("e2e");
    let trace = dir.join("trace.jsonl");
    let a = args(&[
        "--nvm",
        ":memory:",
        "--seed",
        "3",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    let server = Running::start(&a);
    let mut host = PtyHost::open(server.pty.as_ref().unwrap());

    // Telemetry on, so answers carry sensor values (D14).
    let (raw, r) = host.command(&frame(0x0019, &[1]));
    check_answer(&raw, &r, 0x0019);
    // Level and at rest: accel Z about +1 g (0.244 mg per LSB), TOF 0
    // with MODI off.
    let z = f64::from(r.sensors.accel[2]) * 0.244;
    assert!((950.0..1050.0).contains(&z), "accel z {z} mg");
    assert_eq!(r.sensors.tof_mm, 0);

    // 0x0005: motor 1 at 50 %, motor 2 at -100 %.
    let (raw, r) = host.command(&guide(0x0005));
    check_answer(&raw, &r, 0x0005);
    let c = currents_after(&mut host, 300);
    assert!(c[0] > 0.02, "{c:?}");
    assert!(c[1] < -0.02, "{c:?}");
    assert!(c[1].abs() >= c[0], "{c:?}");
    assert!(c[2].abs() < c[0] && c[3].abs() < c[1].abs(), "{c:?}");

    // 0x0013: all four at 100 %.
    let (raw, r) = host.command(&guide(0x0013));
    check_answer(&raw, &r, 0x0013);
    let c = currents_after(&mut host, 300);
    assert!(c.iter().all(|&a| a > 0.02), "{c:?}");

    // 0x0007: everything stops; once the rover is still, no current.
    let (raw, r) = host.command(&guide(0x0007));
    check_answer(&raw, &r, 0x0007);
    let c = currents_after(&mut host, 800);
    assert!(c.iter().all(|&a| a.abs() < 0.02), "{c:?}");

    // 0x0003: motor 1 alone at 100 %: its current dominates.
    let (raw, r) = host.command(&guide(0x0003));
    check_answer(&raw, &r, 0x0003);
    let c = currents_after(&mut host, 300);
    assert!(c[0] > 0.05, "{c:?}");
    assert!(c[1..].iter().all(|a| a.abs() < c[0]), "{c:?}");

    // 0x0014: M1 unchanged, M2 100 % for 5 s, M3 50 %, M4 -25 % for 10 s.
    let (raw, r) = host.command(&guide(0x0014));
    check_answer(&raw, &r, 0x0014);
    // On each side the wheels turn together, so the motor with less
    // throttle is dragged along: M3 (50 %) draws less than M1 (100 %), and
    // M4 (-25 %) is driven backwards against M2 (100 %).
    let c = currents_after(&mut host, 300);
    assert!(c[0] > 0.05 && c[1] > 0.05, "{c:?}");
    assert!(c[2] < c[0], "{c:?}");
    assert!(c[3] < -0.05, "{c:?}");

    // 0x0015: SUCCESS, then the 1 s reset window (D10).
    let (raw, r) = host.command(&guide(0x0015));
    check_answer(&raw, &r, 0x0015);
    let (_, busy) = host.command(&guide(0x0003));
    assert_eq!(busy.code, ResponseCode::Busy);
    let (_, nop) = host.command(&frame(0x0016, &[]));
    assert_eq!(nop.code, ResponseCode::Success);
    std::thread::sleep(Duration::from_millis(1200));
    // After the reset: telemetry is off again (D12), so the fields are zero.
    let (_, r) = host.command(&frame(0x0016, &[]));
    assert_eq!(r.code, ResponseCode::Success);
    assert_eq!(r.sensors.accel, [0; 3]);

    // A host that goes away does not end the server; the next is served.
    drop(host);
    let mut again = PtyHost::open(server.pty.as_ref().unwrap());
    let (raw, r) = again.command(&guide(0x0007));
    check_answer(&raw, &r, 0x0007);

    server.stop();
    let records = read_trace(&trace);
    let motors: Vec<[i8; 4]> = records
        .iter()
        .filter_map(|r| match r.event {
            TraceEvent::Motors { throttle } => Some(throttle),
            _ => None,
        })
        .collect();
    assert_eq!(
        motors,
        [
            [50, -100, 0, 0],
            [100, 100, 100, 100],
            [0, 0, 0, 0],
            [100, 0, 0, 0],
            [100, 100, 50, -25],
            [0, 0, 0, 0], // the System Reset
        ]
    );
    // Every frame and every answer is in the trace, in order.
    let answered: Vec<(u16, u16)> = records
        .iter()
        .filter_map(|r| match r.event {
            TraceEvent::Response { command_id, code } => Some((command_id, code)),
            _ => None,
        })
        .collect();
    let ids: Vec<u16> = answered.iter().map(|a| a.0).collect();
    let want_ids = [
        0x19, 0x05, 0x16, 0x13, 0x16, 0x07, 0x16, 0x03, 0x16, 0x14, 0x16, 0x15, 0x03, 0x16, 0x16,
        0x07,
    ];
    assert_eq!(ids, want_ids);
    assert!(answered.iter().any(|&(id, code)| id == 0x03 && code == 1));
    let frames = records
        .iter()
        .filter(|r| matches!(r.event, TraceEvent::Frame { .. }))
        .count();
    assert_eq!(frames, want_ids.len());
    // The reset came 1 s after its command.
    let t_cmd = records
        .iter()
        .find(|r| {
            matches!(
                r.event,
                TraceEvent::Response {
                    command_id: 0x15,
                    ..
                }
            )
        })
        .unwrap()
        .t_ms;
    let t_reset = records
        .iter()
        .find(|r| matches!(&r.event, TraceEvent::Reset { cause } if cause == "system_reset"))
        .unwrap()
        .t_ms;
    assert!((t_reset - t_cmd - 1000.0).abs() < 1e-6, "{t_cmd} {t_reset}");
    assert!(matches!(
        records.last().unwrap().event,
        TraceEvent::Stop { .. }
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn tcp_command(s: &mut TcpStream, bytes: &[u8]) -> ([u8; 39], ResponseFrame) {
    s.write_all(bytes).unwrap();
    let mut acc = ResponseAccumulator::new();
    read_response(s, &mut acc, Duration::from_secs(2)).expect("no answer over TCP")
}

fn connect(addr: std::net::SocketAddr) -> TcpStream {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    s
}

#[test]
fn guide_frame_over_tcp_and_clients_come_and_go() {
    let a = args(&["--nvm", ":memory:", "--tcp", "127.0.0.1:0"]);
    let server = Running::start(&a);
    assert!(
        server.pty.is_none(),
        "--tcp alone serves TCP instead of the pty"
    );
    let addr = server.tcp.unwrap();
    assert_ne!(addr.port(), 0);

    let mut c = connect(addr);
    let (raw, r) = tcp_command(&mut c, &guide(0x0013));
    check_answer(&raw, &r, 0x0013);
    drop(c);

    // The next client is served; the motors kept running meanwhile.
    std::thread::sleep(Duration::from_millis(50));
    let mut c = connect(addr);
    let (raw, r) = tcp_command(&mut c, &frame(0x0019, &[1]));
    check_answer(&raw, &r, 0x0019);
    assert!(r.sensors.currents.iter().all(|&a| a > 0.02), "{r:?}");
    let (raw, r) = tcp_command(&mut c, &guide(0x0007));
    check_answer(&raw, &r, 0x0007);
    let mut rest = Vec::new();
    let _ = c.read_to_end(&mut rest);
    assert!(rest.is_empty(), "nothing unasked for: {rest:?}");
    let server = server.stop();
    assert_eq!(server.twin().view().throttles, [0; 4]);
}

#[test]
fn tcp_and_pty_together_answer_where_asked() {
    let dir = temp_dir("both");
    let link = dir.join("rover");
    let a = args(&[
        "--nvm",
        ":memory:",
        "--tcp",
        "0",
        "--pty-link",
        link.to_str().unwrap(),
        "--baud",
        "115200",
    ]);
    let server = Running::start(&a);
    assert_eq!(
        std::fs::read_link(&link).unwrap(),
        *server.pty.as_ref().unwrap()
    );
    let mut pty = PtyHost::open(&link);
    let mut tcp = connect(server.tcp.unwrap());
    for _ in 0..2 {
        let (raw, r) = pty.command(&guide(0x0005));
        check_answer(&raw, &r, 0x0005);
        let (raw, r) = tcp_command(&mut tcp, &guide(0x0007));
        check_answer(&raw, &r, 0x0007);
    }
    // Neither host got the other's answers.
    assert!(pty.response(Duration::from_millis(50)).is_none());
    let server = server.stop();
    drop(server);
    assert!(
        std::fs::symlink_metadata(&link).is_err(),
        "the pty link is removed on exit"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_serves_until_the_flag() {
    // `serve::run` returns once the shutdown flag is set, removing its link.
    let dir = temp_dir("run");
    let link = dir.join("rover");
    let a = args(&["--nvm", ":memory:", "--pty-link", link.to_str().unwrap()]);
    let shutdown = roverhat_sim::signal::Shutdown::new();
    let stop = shutdown.clone();
    let t = std::thread::spawn(move || roverhat_sim::serve::run(&a, &stop));
    let start = std::time::Instant::now();
    while std::fs::symlink_metadata(&link).is_err() {
        assert!(start.elapsed() < Duration::from_secs(5), "no pty link");
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut host = PtyHost::open(&link);
    let (raw, r) = host.command(&guide(0x0007));
    check_answer(&raw, &r, 0x0007);
    shutdown.request();
    t.join().unwrap().unwrap();
    assert!(std::fs::symlink_metadata(&link).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn max_speed_runs_ahead_at_most_a_minute_past_the_host() {
    use roverhat_sim::serve::{Server, MAX_IDLE_RUN_US};
    // A connected BLE host with telemetry on: a deadline every second,
    // forever. At --speed max a quiet UART host lets the twin run only up
    // to a minute past its last activity (here: the start).
    let a = args(&["--speed", "max", "--nvm", ":memory:", "--peripheral"]);
    let mut s = Server::new(&a).unwrap();
    s.twin_mut().host_connect().unwrap();
    let start = std::time::Instant::now();
    while !s.twin().host_connected() {
        assert!(start.elapsed() < Duration::from_secs(5));
        s.step().unwrap();
    }
    s.twin_mut().write_mailbox(&[1]).unwrap();
    s.twin_mut().write_command(&[0x19, 0x00]).unwrap();
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_millis(300) {
        s.step().unwrap();
    }
    let now = s.twin().now();
    assert!(now <= MAX_IDLE_RUN_US, "{now}");
    assert!(now > MAX_IDLE_RUN_US - 1_100_000, "{now}");
    let packets = s.twin().view().counters.telemetry_packets;
    assert!((115..=120).contains(&packets), "{packets}");

    // A UART command moves the limit on.
    let pty = s.pty_path().unwrap();
    let mut host = PtyHost::open(&pty);
    host.discard();
    host.send(&frame(0x0016, &[]));
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_millis(300) {
        s.step().unwrap();
    }
    let (_, r) = host.response(Duration::from_millis(10)).unwrap();
    assert_eq!(r.code, ResponseCode::Success);
    assert!(
        s.twin().now() > now + MAX_IDLE_RUN_US / 2,
        "{}",
        s.twin().now()
    );
}
