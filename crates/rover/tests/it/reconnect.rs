//! `dashboard` and `teleop` when the link drops: the session opens it
//! again with backoff, drives nothing meanwhile, and says on leaving
//! whether Kill All Motors reached the board. Against the SDK's fake board
//! behind a transport whose cable the test pulls, and end to end against
//! the fake board served on TCP.

use std::io::{self, BufRead, BufReader};
use std::process::{Command as Process, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use roverhat::testing::{FakeDevice, FakeTransport};
use roverhat::transport::Transport;
use roverhat::{Command, CommandId, CsaGain, Rover};
use roverhat_protocol::frame::SensorBlock;
use roverhat_tui::{App, Event, Key, Teleop, View};

use roverhat_cli::drive::render_text;
use roverhat_cli::keys::NoInput;
use roverhat_cli::session::{Flow, Session, SessionConfig};
use roverhat_cli::{Exit, Failure};

use crate::common::FakeServer;

/// A link to the fake board whose cable can be pulled: once `alive` is
/// false every read and write fails as a vanished port does.
struct Cable {
    inner: FakeTransport,
    alive: Arc<AtomicBool>,
}

fn pulled() -> io::Error {
    io::Error::new(io::ErrorKind::BrokenPipe, "cable pulled")
}

impl Transport for Cable {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        if !self.alive.load(Ordering::SeqCst) {
            return Err(pulled());
        }
        self.inner.write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        if !self.alive.load(Ordering::SeqCst) {
            return Err(pulled());
        }
        self.inner.read(buf, deadline)
    }
    fn discard_input(&mut self) -> io::Result<usize> {
        self.inner.discard_input()
    }
    fn describe(&self) -> String {
        String::from("fake cable")
    }
}

/// The board, the cable in use, whether plugging in works, and how often
/// the session tried.
struct Bench {
    device: FakeDevice,
    cable: Arc<Mutex<Arc<AtomicBool>>>,
    refuse: Arc<AtomicBool>,
    attempts: Arc<AtomicU32>,
}

impl Bench {
    fn new() -> Bench {
        Bench {
            device: FakeDevice::new(),
            cable: Arc::new(Mutex::new(Arc::new(AtomicBool::new(true)))),
            refuse: Arc::new(AtomicBool::new(false)),
            attempts: Arc::new(AtomicU32::new(0)),
        }
    }

    fn plug(&self) -> Rover {
        let alive = Arc::new(AtomicBool::new(true));
        *self.cable.lock().unwrap() = Arc::clone(&alive);
        Rover::new(Cable {
            inner: self.device.transport(),
            alive,
        })
    }

    /// Pulls the cable and makes plugging in fail until `allow`.
    fn pull(&self) {
        self.refuse.store(true, Ordering::SeqCst);
        self.cable.lock().unwrap().store(false, Ordering::SeqCst);
    }

    fn allow(&self) {
        self.refuse.store(false, Ordering::SeqCst);
    }

    fn session(&self, app: App, config: SessionConfig) -> Session {
        let device = self.device.clone();
        let cable = Arc::clone(&self.cable);
        let refuse = Arc::clone(&self.refuse);
        let attempts = Arc::clone(&self.attempts);
        let s = Session::new(self.plug(), None, app, config).with_reconnect(move || {
            attempts.fetch_add(1, Ordering::SeqCst);
            if refuse.load(Ordering::SeqCst) {
                return Err(Failure::Usage(String::from("no such port (test)")));
            }
            let alive = Arc::new(AtomicBool::new(true));
            *cable.lock().unwrap() = Arc::clone(&alive);
            let inner = device.transport();
            Ok((Rover::new(Cable { inner, alive }), None))
        });
        s
    }
}

fn drives(commands: &[Command]) -> Vec<[i8; 4]> {
    commands
        .iter()
        .filter_map(|c| match c {
            Command::SetAllFinite(m) => Some(m.map(|x| x.throttle.get())),
            _ => None,
        })
        .collect()
}

fn received(device: &FakeDevice) -> Vec<Command> {
    device
        .received()
        .iter()
        .map(|f| Command::decode(f.command_id, &f.mailbox).unwrap())
        .collect()
}

/// Turns (with `w` pressed every 50 ms when `press`) for `d`.
fn run_for(s: &mut Session, d: Duration, press: bool) {
    let end = Instant::now() + d;
    let mut next_press = Instant::now();
    while Instant::now() < end {
        if press && Instant::now() >= next_press {
            assert_eq!(
                s.handle(Event::Key(Key::char('w'))).unwrap(),
                Flow::Continue
            );
            next_press += Duration::from_millis(50);
        }
        let flow = s.turn(&mut NoInput, Duration::from_millis(10)).unwrap();
        assert_eq!(flow, Flow::Continue);
    }
}

#[test]
fn teleop_reconnects_with_backoff_and_drives_nothing_until_a_new_key() {
    let bench = Bench::new();
    let app = App::new()
        .with_view(View::Teleop)
        .with_teleop(Teleop::default());
    let mut s = bench.session(app, SessionConfig::teleop());
    s.begin().unwrap();
    s.handle(Event::Key(Key::char('w'))).unwrap();
    assert_eq!(bench.device.motors(), [50, 0, 50, 0]);

    bench.pull();
    let before = bench.device.received().len();
    // The operator keeps pressing W through the outage: nothing goes out,
    // the session does not end, and the board's motor timeout (250 ms)
    // stops the rover by itself.
    run_for(&mut s, Duration::from_millis(800), true);
    assert!(s.is_reconnecting());
    assert_eq!(
        bench.device.received().len(),
        before,
        "nothing reached the board"
    );
    assert_eq!(
        bench.device.motors(),
        [0; 4],
        "the motor timeout stopped it (D8)"
    );
    // Backoff: attempts at about 0.1, 0.3, 0.7 s, not one every turn.
    let tries = bench.attempts.load(Ordering::SeqCst);
    assert!((2..=4).contains(&tries), "{tries} attempts in 0.8 s");
    let screen = render_text(s.app(), 100, 20, false);
    assert!(screen.contains("LINK DOWN"), "{screen}");
    assert!(screen.contains("reconnecting (attempt"), "{screen}");

    // The port is back; keys held before the drop are forgotten.
    bench.allow();
    let t0 = Instant::now();
    while s.is_reconnecting() {
        assert!(t0.elapsed() < Duration::from_secs(4), "never reconnected");
        s.turn(&mut NoInput, Duration::from_millis(10)).unwrap();
    }
    run_for(&mut s, Duration::from_millis(300), false);
    let after: Vec<Command> = received(&bench.device).split_off(before);
    assert_eq!(after.first(), Some(&Command::Nop), "{after:?}");
    assert_eq!(after.get(1), Some(&Command::KillAll), "{after:?}");
    assert!(!drives(&after).is_empty(), "the refresh runs again");
    assert!(drives(&after).iter().all(|t| *t == [0; 4]), "{after:?}");
    assert!(!render_text(s.app(), 100, 20, false).contains("LINK DOWN"));
    // The operator acts again: now it drives.
    s.handle(Event::Key(Key::char('w'))).unwrap();
    assert_eq!(bench.device.motors(), [50, 0, 50, 0]);
    s.finish().unwrap();
    assert!(s.motors_stopped());
    assert_eq!(bench.device.motors(), [0; 4]);
}

#[test]
fn leaving_while_the_link_is_down_says_kill_was_not_sent() {
    let bench = Bench::new();
    let app = App::new().with_teleop(Teleop::default());
    let mut s = bench.session(app, SessionConfig::dashboard());
    s.begin().unwrap();
    run_for(&mut s, Duration::from_millis(100), true);
    bench.pull();
    run_for(&mut s, Duration::from_millis(150), false);
    assert!(s.is_reconnecting());
    // q while down: the session ends; the kill has no link to go on.
    assert_eq!(
        s.handle(Event::Key(Key::char('q'))).unwrap(),
        Flow::End(roverhat_cli::session::Ended::Quit)
    );
    let finish = s.finish();
    let err = finish.as_ref().unwrap_err();
    assert_eq!(err.exit(), Exit::Transport);
    assert!(!s.motors_stopped());
    let text = roverhat_cli::dashboard::stop_text(s.motors_stopped(), Some(err));
    assert!(text.contains("Kill All Motors could not be sent"), "{text}");
    assert!(text.contains("rover kill"), "{text}");
    assert!(!text.contains("motors stopped"), "{text}");
}

#[test]
fn a_watching_dashboard_reconnects_and_turns_telemetry_on_again() {
    let bench = Bench::new();
    let mut s = bench.session(App::new(), SessionConfig::dashboard());
    s.begin().unwrap();
    assert!(bench.device.telemetry_enabled());
    run_for(&mut s, Duration::from_millis(100), false);
    bench.pull();
    // The board rebooted meanwhile: telemetry is off (D12).
    bench.device.schedule_reset(Duration::from_millis(1));
    run_for(&mut s, Duration::from_millis(300), false);
    assert!(s.is_reconnecting());
    bench.allow();
    let t0 = Instant::now();
    while s.is_reconnecting() || !bench.device.telemetry_enabled() {
        assert!(t0.elapsed() < Duration::from_secs(5), "never back");
        s.turn(&mut NoInput, Duration::from_millis(10)).unwrap();
    }
    // Watching only: no Kill was sent on the way back.
    let ids = bench.device.received_ids();
    assert!(!ids.contains(&CommandId::KillAll), "{ids:?}");
    s.finish().unwrap();
    assert!(!bench.device.telemetry_enabled(), "put back as found");
}

#[test]
fn the_current_chart_takes_the_gains_given() {
    // The board was set to csa-gains 1 1 3 3: full scales 3.3 A and 0.825 A.
    let device = FakeDevice::new();
    device.set_sensors(SensorBlock {
        accel: [0, 0, 4098],
        gyro: [0; 3],
        tof_mm: 0,
        currents: [2.5, -3.0, 0.5, 0.1],
    });
    let gains = [CsaGain::G0_5, CsaGain::G0_5, CsaGain::G2, CsaGain::G2];
    let mut s = Session::new(
        Rover::new(device.transport()),
        None,
        App::new(),
        SessionConfig::dashboard(),
    )
    .with_gains(gains);
    s.begin().unwrap();
    run_for(&mut s, Duration::from_millis(120), false);
    let latest = s.app().history().latest().unwrap().1;
    assert_eq!(latest.full_scale_a(), [3.3, 3.3, 0.825, 0.825]);
    let screen = render_text(s.app(), 120, 30, false);
    assert!(screen.contains("FS ±0.825/3.3"), "{screen}");
    s.finish().unwrap();
}

#[test]
fn dashboard_frames_show_the_outage_and_the_truth_about_the_kill() {
    let server = FakeServer::start();
    let mut child = Process::new(assert_cmd::cargo::cargo_bin("rover"))
        .args(["--tcp", &server.addr, "dashboard", "--frames", "3"])
        .args(["--interval", "700ms", "--size", "120x24"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    // The first frame comes over a live link; then the board goes away.
    let t0 = Instant::now();
    loop {
        let line = rx.recv_timeout(Duration::from_secs(10)).unwrap();
        if line.contains("roverhat dashboard") {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(10));
    }
    drop(server);
    let mut rest = String::new();
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(10)) {
        rest.push_str(&line);
        rest.push('\n');
    }
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(rest.contains("LINK DOWN"), "{rest}");
    assert_eq!(status.code(), Some(3), "{err}");
    assert!(err.contains("Kill All Motors could not be sent"), "{err}");
    assert!(!err.contains("motors stopped"), "{err}");
}

#[test]
fn dashboard_csa_gains_flag_sets_the_full_scale() {
    let server = FakeServer::start();
    let args = [
        "--tcp",
        &server.addr,
        "dashboard",
        "--once",
        "--interval",
        "200ms",
    ];
    let r = roverhat_cli::run(std::iter::once("rover").chain(args.iter().copied()).chain([
        "--size",
        "140x30",
        "--csa-gains",
        "1",
        "1",
        "3",
        "3",
    ]));
    assert_eq!(r.exit, Exit::Success, "{}", r.stderr);
    assert!(r.stdout.contains("FS ±0.825/3.3"), "{}", r.stdout);
    // Without the flag: the default gain's full scale only.
    let r = roverhat_cli::run(
        std::iter::once("rover")
            .chain(args.iter().copied())
            .chain(["--size", "140x30"]),
    );
    assert!(r.stdout.contains("FS ±0.825 "), "{}", r.stdout);
    // A gain the board would refuse is refused before anything is sent.
    let before = server.connections();
    let r = roverhat_cli::run(std::iter::once("rover").chain(args.iter().copied()).chain([
        "--csa-gains",
        "1",
        "1",
        "3",
        "9",
    ]));
    assert_eq!(r.exit, Exit::Usage, "{}", r.stderr);
    assert!(r.stderr.contains("--csa-gains"), "{}", r.stderr);
    assert_eq!(server.connections(), before);
}
