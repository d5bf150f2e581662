//! `rover sim --hci` in the Central role, end to end against a Bumble
//! gamepad (`crates/ble/tests/bumble/harness.py central --reset`): a reset
//! of the twin (System Reset, D10, or the reset input) drops the real BLE
//! link as a power-on reset does (D12), the stack scans again, and the
//! gamepad is back, re-encrypted from the stored bond without pairing
//! again, driving.
//!
//! Gated: runs when `ROVERHAT_BUMBLE_PYTHON` names a Python with `bumble`
//! 0.0.236 installed (`.ci/run` sets it); with the variable set and the
//! interpreter or the package missing, the test fails.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use roverhat_protocol::frame::ResponseFrame;
use roverhat_protocol::{CommandId, ResponseCode};
use roverhat_sim::serve::Server;
use roverhat_sim::trace::TraceEvent;

use crate::common::{args, frame, temp_dir};

#[path = "../../../ble/tests/bumble/launch.rs"]
mod launch;
use launch::{start_harness, Started};

/// How the test resets the twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Trigger {
    /// System Reset (0x0015) on the twin's UART: answered, the reset 1 s
    /// later (D10).
    SystemReset,
    /// The reset input (`Twin::reset`), at once.
    ResetInput,
}

#[test]
fn hci_central_system_reset_drops_the_link_and_reencrypts_from_the_bond() {
    central_through_a_reset(Trigger::SystemReset);
}

#[test]
fn hci_central_reset_input_drops_the_link_and_reencrypts_from_the_bond() {
    central_through_a_reset(Trigger::ResetInput);
}

fn central_through_a_reset(trigger: Trigger) {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let Started {
        child: mut bumble,
        port,
        lines: rx,
        reader,
    } = start_harness(&python, &["central", "--reset"]);

    let dir = temp_dir(&format!("hci-reset-{trigger:?}"));
    let trace = dir.join("trace.jsonl");
    let hci = format!("127.0.0.1:{port}");
    let mut server = Server::new(&args(&[
        "--nvm",
        ":memory:",
        "--tcp",
        "127.0.0.1:0",
        "--hci",
        &hci,
        "--trace",
        trace.to_str().unwrap(),
    ]))
    .unwrap();
    let mut uart = TcpStream::connect(server.tcp_addr().unwrap()).unwrap();
    uart.set_nonblocking(true).unwrap();

    // The serve loop runs here, so the test can reach the twin.
    let mut checks = Vec::new();
    let mut reset_sent = false;
    let mut answer = Vec::new();
    let give_up = Instant::now() + Duration::from_secs(90);
    loop {
        server.step().unwrap();
        let mut buf = [0u8; 64];
        if let Ok(n) = uart.read(&mut buf) {
            answer.extend_from_slice(&buf[..n]);
        }
        match rx.try_recv() {
            Ok(line) => {
                if line.contains("\"name\": \"ready_for_reset\"") {
                    match trigger {
                        Trigger::SystemReset => uart.write_all(&frame(0x0015, &[])).unwrap(),
                        Trigger::ResetInput => server.twin_mut().reset(),
                    }
                    reset_sent = true;
                }
                checks.push(line);
            }
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => break,
        }
        assert!(Instant::now() < give_up, "the harness hangs: {checks:#?}");
    }
    let status = bumble.wait().unwrap();
    reader.join().unwrap();
    server.finish("end_of_script");
    drop(server);
    for c in &checks {
        println!("{c}");
    }
    assert!(
        reset_sent,
        "the harness never got to the reset: {checks:#?}"
    );
    if trigger == Trigger::SystemReset {
        let r = ResponseFrame::parse(&answer).expect("System Reset answered");
        assert_eq!(r.command_id, CommandId::from(0x0015));
        assert_eq!(r.code, ResponseCode::Success);
    }
    assert!(status.success(), "harness exit {status}: {checks:#?}");
    for name in [
        "gamepad_encrypted",
        "link_dropped_by_reset",
        "reencrypted_after_reset",
        "gamepad_gone",
    ] {
        let line = checks
            .iter()
            .find(|l| l.contains(&format!("\"check\": \"{name}\"")))
            .unwrap_or_else(|| panic!("check {name} missing: {checks:#?}"));
        assert!(line.contains("\"ok\": true"), "{line}");
    }

    // The twin's side, from its trace.
    let records: Vec<_> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| roverhat_sim::trace::parse_line(l).unwrap())
        .collect();
    std::fs::remove_dir_all(&dir).unwrap();
    let reset_at = records
        .iter()
        .position(|r| {
            matches!(&r.event, TraceEvent::Reset { cause }
                if cause == if trigger == Trigger::SystemReset { "system_reset" } else { "external" })
        })
        .expect("the reset in the trace");
    let ble_after: Vec<&str> = records[reset_at..]
        .iter()
        .filter_map(|r| match &r.event {
            TraceEvent::Ble { state, .. } => Some(state.as_str()),
            _ => None,
        })
        .collect();
    // Scanning again, back, encrypted from the bond (no new bond), then the
    // gamepad leaves.
    let pos = |s: &str| ble_after.iter().position(|b| *b == s);
    let scanning = pos("scanning").unwrap_or_else(|| panic!("{ble_after:?}"));
    let connected = pos("connected").unwrap_or_else(|| panic!("{ble_after:?}"));
    let encrypted = pos("encrypted").unwrap_or_else(|| panic!("{ble_after:?}"));
    assert!(
        scanning < connected && connected < encrypted,
        "{ble_after:?}"
    );
    assert!(
        !ble_after.contains(&"bonded"),
        "paired again: {ble_after:?}"
    );
    // The sticks drive again after the reset: right stick forward alone.
    let motors_after: Vec<[i8; 4]> = records[reset_at..]
        .iter()
        .filter_map(|r| match r.event {
            TraceEvent::Motors { throttle } => Some(throttle),
            _ => None,
        })
        .collect();
    assert!(motors_after.contains(&[0, 100, 0, 100]), "{motors_after:?}");
    assert_eq!(motors_after.last(), Some(&[0; 4]), "{motors_after:?}");
}
