//! Pose events in the trace (`rover sim --trace`): a square driven by
//! commands shows up in the trace as a square, at 10 Hz while the rover
//! moves and silent while it stands.

use roverhat_protocol::command::{Command, Throttle};
use roverhat_protocol::frame::CommandFrame;
use roverhat_sim::serve::Server;
use roverhat_sim::trace::{TraceEvent, TraceRecord};
use roverhat_sim::twin::{Twin, TwinConfig, POSE_PERIOD_US};

use crate::common::{args, temp_dir, SharedBuf};

const MS: u64 = 1000;

fn set_all(t: &mut Twin, throttles: [i8; 4]) {
    let f = CommandFrame::from(Command::SetAll(
        throttles.map(|v| Throttle::new(v.into()).unwrap()),
    ));
    let at = t.now();
    t.uart_input(at, &f.to_bytes());
    let _ = t.take_uart_output();
}

fn poses(records: &[TraceRecord]) -> Vec<(f64, f64, f64, f64)> {
    records
        .iter()
        .filter_map(|r| match r.event {
            TraceEvent::Pose {
                x_m,
                y_m,
                heading_deg,
            } => Some((r.t_ms, x_m, y_m, heading_deg)),
            _ => None,
        })
        .collect()
}

/// Heading difference a - b in (-180, 180].
fn turn(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    if d > 180.0 {
        d - 360.0
    } else {
        d
    }
}

#[test]
fn a_square_driven_shows_in_the_pose_events() {
    let buf = SharedBuf::default();
    let mut t = Twin::new(TwinConfig::default().with_seed(3).with_trace(buf.trace())).unwrap();
    t.trace_pose_every(POSE_PERIOD_US);
    // The ground truth at every sample time, to compare with the trace.
    let mut truth = Vec::new();
    let mut run_to = |t: &mut Twin, until: &mut dyn FnMut(&Twin) -> bool, limit_ms: u64| {
        let end = t.now() + limit_ms * MS;
        while t.now() < end && !until(t) {
            let next = t.now() + 10 * MS;
            t.advance_to(next);
            if next.is_multiple_of(POSE_PERIOD_US) {
                let p = t.view().pose;
                truth.push((next, p.x_m, p.y_m, p.heading_deg()));
            }
        }
    };
    let start = t.view().pose;
    let side = 0.5;
    let mut corners = vec![(start.x_m, start.y_m)];
    for _ in 0..4 {
        let from = t.view().pose;
        set_all(&mut t, [60; 4]);
        run_to(
            &mut t,
            &mut |t| {
                let p = t.view().pose;
                (p.x_m - from.x_m).hypot(p.y_m - from.y_m) >= side
            },
            5000,
        );
        set_all(&mut t, [0; 4]);
        run_to(&mut t, &mut |_| false, 500);
        let at = t.view().pose;
        corners.push((at.x_m, at.y_m));
        // A quarter turn clockwise on the spot, steered by the true
        // heading as a careful driver would (the rover coasts after a
        // stop, so it creeps up on the last degrees).
        let aim = at.heading_deg() - 90.0;
        for _ in 0..8 {
            let err = turn(aim, t.view().pose.heading_deg());
            if err.abs() < 1.5 {
                break;
            }
            let pct = if err.abs() > 30.0 { 40 } else { 20 };
            let spin = if err < 0.0 { pct } else { -pct };
            set_all(&mut t, [spin, -spin, spin, -spin]);
            run_to(
                &mut t,
                &mut |t| {
                    let e = turn(aim, t.view().pose.heading_deg());
                    e.abs() < err.abs() * 0.6 || e.signum() != err.signum()
                },
                5000,
            );
            set_all(&mut t, [0; 4]);
            run_to(&mut t, &mut |_| false, 400);
        }
    }
    // Standing still for 3 s: no pose events.
    let still_from = t.now();
    run_to(&mut t, &mut |_| false, 3000);

    let records = buf.records();
    let p = poses(&records);
    assert!(p.len() > 40, "{} pose events", p.len());
    // The first sample is the start pose.
    assert_eq!(p[0].0, 0.0);
    assert!((p[0].1 - start.x_m).abs() < 1e-3 && (p[0].2 - start.y_m).abs() < 1e-3);
    // On the 10 Hz grid, never more often.
    for w in p.windows(2) {
        let dt = w[1].0 - w[0].0;
        assert!(dt >= 100.0 - 1e-9, "{w:?}");
        assert!(
            ((w[1].0 * 1000.0) as u64).is_multiple_of(POSE_PERIOD_US),
            "{w:?}"
        );
    }
    // Each event is the true pose at its time, to the millimetre.
    for &(t_ms, x, y, h) in &p[1..] {
        let at = (t_ms * 1000.0).round() as u64;
        if let Some(&(_, tx, ty, th)) = truth.iter().find(|s| s.0 == at) {
            assert!(
                (x - tx).abs() <= 6e-4 && (y - ty).abs() <= 6e-4,
                "{t_ms}: {x},{y}"
            );
            assert!(turn(h, th).abs() <= 0.06, "{t_ms}: {h} vs {th}");
        }
    }
    // Silent once the rover stands still (the last pose settles first).
    let late: Vec<_> = p
        .iter()
        .filter(|e| e.0 > (still_from as f64 / 1000.0) + 500.0)
        .collect();
    assert!(late.is_empty(), "pose events while still: {late:?}");

    // The shape: the resting poses between the moves are corners of a
    // square of `side`, each is in the trace, and the last traced pose
    // closes the square.
    let resting: Vec<(f64, f64)> = corners.clone();
    for w in resting.windows(2) {
        let d = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
        assert!((d - side).abs() < 0.05, "a side of {d:.3} m: {resting:?}");
    }
    let traced_corner = |c: &(f64, f64)| {
        p.iter()
            .any(|e| (e.1 - c.0).abs() < 0.01 && (e.2 - c.1).abs() < 0.01)
    };
    assert!(
        resting.iter().all(traced_corner),
        "corners not in the trace"
    );
    let (x0, y0) = resting[0];
    let last = p.last().unwrap();
    assert!(
        (last.1 - x0).hypot(last.2 - y0) < 0.1,
        "the square does not close: ends at {last:?}, began at ({x0}, {y0})"
    );
    // From the trace alone: four headings of travel, each a quarter turn
    // clockwise from the one before.
    let headings: Vec<f64> = p
        .windows(2)
        .filter(|w| (w[1].1 - w[0].1).hypot(w[1].2 - w[0].2) > 0.02)
        .map(|w| w[1].3)
        .collect();
    let mut legs = vec![headings[0]];
    for h in headings {
        if turn(h, *legs.last().unwrap()).abs() > 45.0 {
            legs.push(h);
        }
    }
    assert_eq!(legs.len(), 4, "{legs:?}");
    for w in legs.windows(2) {
        let d = turn(w[1], w[0]);
        assert!(
            (d + 90.0).abs() < 12.0,
            "a turn of {d:.1} degrees: {legs:?}"
        );
    }
}

#[test]
fn a_rover_standing_still_gives_one_pose_event() {
    let buf = SharedBuf::default();
    let mut t = Twin::new(TwinConfig::default().with_trace(buf.trace())).unwrap();
    t.trace_pose_every(POSE_PERIOD_US);
    t.advance_to(10_000 * MS);
    assert_eq!(poses(&buf.records()).len(), 1);
    // Off: no more.
    t.trace_pose_every(0);
    set_all(&mut t, [50; 4]);
    t.advance_to(11_000 * MS);
    assert_eq!(poses(&buf.records()).len(), 1);
}

#[test]
fn rover_sim_trace_has_pose_events() {
    let dir = temp_dir("pose-trace");
    let path = dir.join("trace.jsonl");
    let mut server = Server::new(&args(&[
        "--tcp",
        "127.0.0.1:0",
        "--nvm",
        ":memory:",
        "--speed",
        "max",
        "--trace",
        path.to_str().unwrap(),
    ]))
    .unwrap();
    set_all(server.twin_mut(), [50; 4]);
    let end = server.twin().now() + 1000 * MS;
    server.twin_mut().advance_to(end);
    server.finish("end_of_script");
    drop(server);
    let text = std::fs::read_to_string(&path).unwrap();
    let records: Vec<TraceRecord> = text
        .lines()
        .map(|l| roverhat_sim::trace::parse_line(l).unwrap())
        .collect();
    let p = poses(&records);
    assert!(p.len() >= 9, "{text}");
    assert!(
        p.windows(2).all(|w| w[1].1 > w[0].1 || w[1].0 <= 100.0),
        "{p:?}"
    );
    assert!(text.contains(r#""event":"pose","x_m":"#), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}
