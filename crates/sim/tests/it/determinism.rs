//! Same seed, same host script: the same trace, byte for byte, from two
//! runs of the server at `--speed max` (with baud pacing and faults on the
//! way to the host, so the seeded streams are exercised too).

use crate::common;

use std::path::Path;
use std::time::Duration;

use common::*;
use roverhat_protocol::ResponseCode;
use roverhat_sim::serve::MAX_SPEED_HOLD;
use roverhat_sim::trace::TraceEvent;

/// Long enough for the twin to run its own deadlines (it waits
/// `MAX_SPEED_HOLD` of host silence first).
fn let_time_pass() {
    std::thread::sleep(MAX_SPEED_HOLD * 10);
}

/// A host that waits for each answer (or gives up on it), as the guide
/// recommends.
fn script(trace: &Path, seed: &str) -> Vec<Option<ResponseCode>> {
    let a = args(&[
        "--speed",
        "max",
        "--seed",
        seed,
        "--nvm",
        ":memory:",
        "--baud",
        "115200",
        "--fault",
        "bit-error-rate=3e-4,direction=to-host",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    let server = Running::start(&a);
    let mut host = PtyHost::open(server.pty.as_ref().unwrap());
    let mut codes = Vec::new();
    let mut ask = |host: &mut PtyHost, f: &[u8]| {
        host.discard();
        host.send(f);
        let got = host
            .response(Duration::from_millis(300))
            .map(|(_, r)| r.code);
        codes.push(got);
    };
    let_time_pass(); // boot: the radio starts scanning
    ask(&mut host, &frame(0x0019, &[1]));
    for (id, _) in GUIDE_FRAMES {
        ask(&mut host, &guide(id));
        if id == 0x0014 || id == 0x0015 {
            // The 5 s and 10 s motor timeouts; the reset 1 s after 0x0015.
            let_time_pass();
        }
        ask(&mut host, &frame(0x0016, &[]));
    }
    ask(&mut host, &frame(0x0017, &[50, 0, 50, 0, 50, 0, 50, 0]));
    // A garbled frame and a half frame (dropped by the inter-byte timeout).
    ask(&mut host, &frame(0x0013, &[7])[..26]);
    let_time_pass();
    ask(&mut host, &frame(0x0016, &[]));
    drop(host);
    server.stop();
    codes
}

#[test]
fn two_runs_same_trace() {
    let dir = temp_dir("det");
    let (a, b, c) = (
        dir.join("a.jsonl"),
        dir.join("b.jsonl"),
        dir.join("c.jsonl"),
    );
    let codes_a = script(&a, "21");
    let codes_b = script(&b, "21");
    let ta = std::fs::read(&a).unwrap();
    let tb = std::fs::read(&b).unwrap();
    assert_eq!(codes_a, codes_b);
    assert!(
        ta == tb,
        "traces differ:\n{}\n---\n{}",
        String::from_utf8_lossy(&ta),
        String::from_utf8_lossy(&tb)
    );

    // The run did what the script says, in virtual time.
    let records = read_trace(&a);
    let t_of = |pred: &dyn Fn(&TraceEvent) -> bool| {
        records
            .iter()
            .find(|r| pred(&r.event))
            .map(|r| r.t_ms)
            .unwrap()
    };
    let t14 = t_of(&|e| {
        matches!(
            e,
            TraceEvent::Response {
                command_id: 0x14,
                ..
            }
        )
    });
    let t5 =
        t_of(&|e| matches!(e, TraceEvent::Motors { throttle } if *throttle == [100, 0, 50, -25]));
    let t10 =
        t_of(&|e| matches!(e, TraceEvent::Motors { throttle } if *throttle == [100, 0, 50, 0]));
    // The response leaves as the frame's last byte lands; the timeouts run
    // from the same instant (D8, D23).
    assert!((t5 - t14 - 5000.0).abs() < 1e-6, "{t14} {t5}");
    assert!((t10 - t14 - 10_000.0).abs() < 1e-6, "{t14} {t10}");
    assert!(records
        .iter()
        .any(|r| matches!(&r.event, TraceEvent::Reset { cause } if cause == "system_reset")));
    assert!(records.iter().any(|r| matches!(
        r.event,
        TraceEvent::FrameDropped {
            reason: roverhat_sim::trace::FrameDropReason::Timeout
        }
    )));
    assert!(records.iter().any(|r| matches!(
        r.event,
        TraceEvent::NvmWrite {
            verified: Some(true),
            ..
        }
    )));
    // Most answers got through the noisy wire.
    let answered = codes_a.iter().filter(|c| c.is_some()).count();
    assert!(answered >= codes_a.len() / 2, "{codes_a:?}");

    // Another seed, another run (different noise).
    script(&c, "22");
    assert_ne!(std::fs::read(&c).unwrap(), ta);
    std::fs::remove_dir_all(&dir).unwrap();
}
