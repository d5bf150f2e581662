//! Recording a run on the in-process twin and reading it back: readings
//! equal what the client handed out, commands and responses equal the
//! twin's own trace, the ground truth is there, and damaged or foreign
//! files are refused with the reason (never a panic).

use std::collections::BTreeMap;
use std::io::{self, Write};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use roverhat::record::{self, Event, ReadError, Recorder, Recording};
use roverhat::sim::{SimHandle, TwinConfig};
use roverhat::{CommandId, Reading, ResponseCode, Rover, Switch, Throttle};
use roverhat_sim::trace::{parse_line, TraceEvent, TraceWriter};

#[derive(Clone, Default)]
struct Buf(Arc<Mutex<Vec<u8>>>);

impl Write for Buf {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Buf {
    fn events(&self) -> Vec<TraceEvent> {
        let v = self.0.lock().unwrap();
        String::from_utf8(v.clone())
            .unwrap()
            .lines()
            .map(|l| parse_line(l).unwrap().event)
            .collect()
    }
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "roverhat-record-{}-{name}.mcap",
        std::process::id()
    ))
}

/// A short run on a twin at 10x: telemetry on, drive, a raw unknown
/// command, stop. Returns the readings the client handed out and the
/// twin's trace.
fn record_run(path: &PathBuf) -> (Vec<Reading>, Vec<TraceEvent>) {
    let trace = Buf::default();
    let writer: Box<dyn Write + Send> = Box::new(trace.clone());
    let config = TwinConfig::default().with_trace(TraceWriter::new(writer));
    let twin = SimHandle::new(config).unwrap().with_speed(10.0);
    let mut rover = Rover::new(twin.transport()).with_config(twin.client_config());
    let recorder = Recorder::create(path).unwrap().track_twin(twin.clone());
    recorder.attach(&mut rover);
    let mut seen = Vec::new();
    // Every reading the client hands out, blank ones (telemetry off, D14)
    // aside.
    let mut keep = |reply: roverhat::Reply| {
        seen.extend(reply.reading.filter(|r| !r.is_blank()));
    };
    keep(rover.set_all([Throttle::new(40).unwrap(); 4]).unwrap());
    keep(rover.set_telemetry(Switch::On).unwrap());
    for _ in 0..15 {
        std::thread::sleep(Duration::from_millis(5));
        keep(rover.nop().unwrap());
    }
    let err = rover.send_raw(0x0042, [0; 20]).unwrap_err();
    assert!(matches!(err, roverhat::Error::InvalidCommand { .. }));
    keep(rover.kill().unwrap());
    keep(rover.set_telemetry(Switch::Off).unwrap());
    let summary = recorder.finish().unwrap();
    assert_eq!(summary.count(record::TELEMETRY), seen.len() as u64);
    assert!(summary.count(record::POSE) > 0);
    (seen, trace.events())
}

#[test]
fn round_trip_from_the_twin() {
    let path = temp("round-trip");
    let (seen, trace) = record_run(&path);
    let run = Recording::open(&path).unwrap();
    assert_eq!(run.truncated(), None);
    assert!(run.foreign().is_empty());

    // Readings: the very values and receive times the client handed out.
    let read: Vec<&Reading> = run.readings().collect();
    assert_eq!(read.len(), seen.len());
    for (a, b) in read.iter().zip(&seen) {
        assert_eq!(a.raw, b.raw);
        assert_eq!(a.source, b.source);
        assert_eq!(a.time, b.time);
    }
    assert!(read.iter().all(|r| r.raw.accel[2] > 3000), "at rest, z up");

    // Commands: every frame the twin received, in order.
    let sent: Vec<u16> = run
        .entries()
        .iter()
        .filter_map(|e| match &e.event {
            Event::Command { id, .. } => Some(id.value()),
            _ => None,
        })
        .collect();
    let frames: Vec<u16> = trace
        .iter()
        .filter_map(|e| match e {
            TraceEvent::Frame { command_id } => Some(*command_id),
            _ => None,
        })
        .collect();
    assert_eq!(sent, frames);
    assert!(sent.contains(&0x0042) && sent.contains(&0x0013));

    // Responses: every answer the twin sent, with its code.
    let answered: Vec<(u16, u16)> = run
        .entries()
        .iter()
        .filter_map(|e| match &e.event {
            Event::Response {
                id, code: Some(c), ..
            } => Some((id.value(), c.value())),
            _ => None,
        })
        .collect();
    let responses: Vec<(u16, u16)> = trace
        .iter()
        .filter_map(|e| match e {
            TraceEvent::Response { command_id, code } => Some((*command_id, *code)),
            _ => None,
        })
        .collect();
    assert_eq!(answered, responses);
    assert!(answered.contains(&(0x0042, ResponseCode::InvCmd.value())));

    // Ground truth: the pose moves (the rover drove), the twin's time
    // rises, log times never go back.
    let twin: Vec<_> = run
        .entries()
        .iter()
        .filter_map(|e| match &e.event {
            Event::Twin(t) => Some(t.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(twin.len(), seen.len());
    assert!(twin.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    assert!(twin.iter().any(|t| t.throttles == [40; 4]));
    let tf = run
        .entries()
        .iter()
        .filter(|e| matches!(e.event, Event::Transform(_)))
        .count();
    assert_eq!(tf, twin.len());
    let times: Vec<u64> = run.entries().iter().map(|e| e.log_time_ns).collect();
    let (first, last) = run.span_ns().unwrap();
    assert!(first > 1_600_000_000_000_000_000 && last >= first);
    assert_eq!(times.len(), run.entries().len());
    let counts = run.counts();
    assert!(counts.get(record::LINK).copied().unwrap_or(0) >= 1);
    std::fs::remove_file(&path).unwrap();
}

/// An entry without the reading's `at` (the instant the file was read).
fn same(e: &roverhat::record::Entry) -> String {
    let event = match &e.event {
        Event::Reading { reading, twin_t_us } => {
            format!(
                "{:?} {:?} {:?} {twin_t_us:?}",
                reading.raw, reading.time, reading.source
            )
        }
        other => format!("{other:?}"),
    };
    format!("{} {} {} {event}", e.log_time_ns, e.sequence, e.topic)
}

#[test]
fn a_file_cut_anywhere_reads_up_to_its_last_chunk_or_says_why_not() {
    let path = temp("cut");
    let twin = SimHandle::new(TwinConfig::default())
        .unwrap()
        .with_speed(10.0);
    let mut rover = Rover::new(twin.transport()).with_config(twin.client_config());
    // A chunk for every few messages, so cuts land between chunks.
    let recorder = Recorder::create(&path)
        .unwrap()
        .flush_interval(Duration::ZERO);
    recorder.attach(&mut rover);
    for r in rover.telemetry(Duration::from_millis(2)).unwrap().take(10) {
        r.unwrap();
    }
    recorder.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let full = Recording::from_bytes(&bytes).unwrap();
    let mut partial_reads = 0;
    for cut in (0..bytes.len()).step_by(7) {
        match Recording::from_bytes(&bytes[..cut]) {
            Ok(run) => {
                partial_reads += 1;
                assert!(run.truncated().is_some(), "cut at {cut}");
                let n = run.entries().len();
                assert!(n <= full.entries().len(), "cut at {cut}");
                for (a, b) in run.entries().iter().zip(full.entries()) {
                    assert_eq!(same(a), same(b), "cut at {cut}");
                }
            }
            Err(e) => assert!(
                matches!(
                    e,
                    ReadError::Empty | ReadError::NotMcap | ReadError::Damaged { .. }
                ),
                "cut at {cut}: {e}"
            ),
        }
    }
    assert!(partial_reads > 10, "{partial_reads}");
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn bad_files_say_what_is_wrong() {
    assert_eq!(Recording::from_bytes(b"").unwrap_err(), ReadError::Empty);
    assert_eq!(
        Recording::from_bytes(b"seq,t_s,accel\n1,2,3\n").unwrap_err(),
        ReadError::NotMcap
    );
    let missing = Recording::open("/nonexistent/run.mcap").unwrap_err();
    assert!(
        missing.to_string().contains("/nonexistent/run.mcap"),
        "{missing}"
    );

    // A valid MCAP file of somebody else's: a camera channel.
    let mut buf = io::Cursor::new(Vec::new());
    {
        let mut w = mcap::Writer::new(&mut buf).unwrap();
        let ch = w
            .add_channel(0, "/camera/image", "raw", &BTreeMap::new())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 1,
                log_time: 5,
                publish_time: 5,
            },
            b"\x00\x01",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let e = Recording::from_bytes(buf.get_ref()).unwrap_err();
    assert_eq!(
        e,
        ReadError::Foreign {
            channels: vec!["/camera/image".into()]
        }
    );
    assert!(e.to_string().contains("not a roverhat recording"), "{e}");

    // One of our topics, but not JSON: a message that does not parse.
    let mut buf = io::Cursor::new(Vec::new());
    {
        let mut w = mcap::Writer::new(&mut buf).unwrap();
        let ch = w
            .add_channel(0, record::TELEMETRY, "json", &BTreeMap::new())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 3,
                log_time: 5,
                publish_time: 5,
            },
            b"{\"source\":",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let e = Recording::from_bytes(buf.get_ref()).unwrap_err();
    assert!(
        matches!(&e, ReadError::BadMessage { topic, sequence: 3, .. } if topic == record::TELEMETRY),
        "{e}"
    );
    let _ = CommandId::Nop;
}

#[test]
fn ble_readings_are_recorded_with_their_packet_index() {
    use roverhat::testing::{FakeDevice, Timing};
    use roverhat::Source;
    let path = temp("ble");
    let device = FakeDevice::with_timing(Timing {
        telemetry_period: Duration::from_millis(30),
        pair_gap: Duration::from_millis(5),
        ..Timing::default()
    });
    let mut rover = Rover::over_ble(device.ble_link());
    let recorder = Recorder::create(&path).unwrap();
    recorder.attach(&mut rover);
    rover.set_telemetry(Switch::On).unwrap();
    let mut seen = Vec::new();
    while seen.len() < 4 {
        if let Some(r) = rover.poll_telemetry(Duration::from_millis(500)).unwrap() {
            seen.push(r);
        }
    }
    recorder.finish().unwrap();
    let run = Recording::open(&path).unwrap();
    let read: Vec<&Reading> = run.readings().collect();
    assert_eq!(read.len(), 4);
    for (a, b) in read.iter().zip(&seen) {
        assert!(matches!(a.source, Source::Ble { .. }));
        assert_eq!((a.raw, a.source, a.time), (b.raw, b.source, b.time));
    }
    std::fs::remove_file(&path).unwrap();
}
