//! Both roles end to end: trouble-host over an H4 link to a Bumble virtual
//! controller, the firmware core behind it, and on the same virtual radio a
//! Bumble central (Peripheral role) or a Bumble HID gamepad with the Xbox
//! Series X|S report map (Central role) (`tests/bumble/harness.py`).
//!
//! Gated: runs when `ROVERHAT_BUMBLE_PYTHON` names a Python with `bumble`
//! 0.0.236 installed (`.ci/run` sets it); with the variable set and the
//! interpreter or the package missing, the test fails.

use std::cell::RefCell;
use std::collections::VecDeque;

use bt_hci_serial::SerialTransport;
use embassy_sync::blocking_mutex::raw::NoopRawMutex;
use embedded_io_adapters::tokio_1::FromTokio;
use roverhat_ble::central::{self, ControllerCore};
use roverhat_ble::peripheral::{self, Core};
use roverhat_firmware::hal::StillBoard;
use roverhat_firmware::settings::NVM_MIN_CAPACITY;
use roverhat_firmware::{
    BleAction, BleEvent, Bond, ButtonState, Color, Device, HostAccess, HostBonds, Input, Instant,
    Leds, Notification, Output, PAIRING_WINDOW_MS,
};
use trouble_host::prelude::ExternalController;

struct DeviceCore {
    dev: Device<StillBoard<NVM_MIN_CAPACITY>>,
    start: std::time::Instant,
    notes: VecDeque<Notification>,
    disconnect: bool,
    /// Every motor state the core drove, in order.
    motors: Vec<[i8; 4]>,
    /// Every LED state the core showed, in order.
    leds: Vec<Leds>,
    events: Vec<String>,
    /// Added to the wall clock: the board's time jumps past the pairing
    /// window at the second link loss, as the harness expects.
    skew_us: u64,
    disconnects: u32,
}

impl DeviceCore {
    fn new() -> DeviceCore {
        DeviceCore::boot(ButtonState::Pressed)
    }

    fn boot(sw1: ButtonState) -> DeviceCore {
        let board = StillBoard::<NVM_MIN_CAPACITY>::still();
        let mut c = DeviceCore {
            dev: Device::new(board, Instant::ZERO, sw1),
            start: std::time::Instant::now(),
            notes: VecDeque::new(),
            disconnect: false,
            motors: Vec::new(),
            leds: Vec::new(),
            events: Vec::new(),
            skew_us: 0,
            disconnects: 0,
        };
        c.drain();
        c
    }

    fn now(&self) -> Instant {
        Instant::from_micros(
            u64::try_from(self.start.elapsed().as_micros()).unwrap() + self.skew_us,
        )
    }

    fn drain(&mut self) {
        while let Some(o) = self.dev.poll_output() {
            match o {
                Output::BleNotify(n) => self.notes.push_back(n),
                Output::Ble(BleAction::Disconnect) => self.disconnect = true,
                Output::Motors(m) => self.motors.push(m.map(|t| t.get())),
                Output::Leds(l) => self.leds.push(l),
                _ => {}
            }
        }
    }
}

impl Core for DeviceCore {
    fn event(&mut self, event: BleEvent<'_>) {
        self.events.push(format!("{event:?}"));
        if event == BleEvent::Disconnected {
            self.disconnects += 1;
            if self.disconnects == 2 {
                self.skew_us = PAIRING_WINDOW_MS * 1000;
            }
        }
        let now = self.now();
        self.dev.handle(now, Input::Ble(event));
        self.drain();
    }
    fn pairing_open(&mut self) -> bool {
        self.dev.pairing_open(self.now())
    }
    fn host_access(&mut self) -> HostAccess {
        self.dev.host_access()
    }
    fn host_bonds(&mut self) -> HostBonds {
        self.dev.settings().hosts
    }
    fn next_notification(&mut self) -> Option<Notification> {
        let now = self.now();
        self.dev.handle_timeout(now);
        self.drain();
        self.notes.pop_front()
    }
    fn take_disconnect(&mut self) -> bool {
        std::mem::take(&mut self.disconnect)
    }
}

impl ControllerCore for DeviceCore {
    fn event(&mut self, event: BleEvent<'_>) {
        Core::event(self, event);
    }
    fn controller_bond(&mut self) -> Option<Bond> {
        self.dev.settings().bond
    }
}

#[path = "../bumble/launch.rs"]
mod launch;
use launch::{start_harness, Started};

#[test]
fn peripheral_against_a_bumble_central() {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let Started {
        mut child,
        port,
        lines: rx,
        reader,
    } = start_harness(&python, &["peripheral"]);

    let core = RefCell::new(DeviceCore::new());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let status = rt.block_on(async {
        let stream = tokio::net::TcpStream::connect(("127.0.0.1", port)).await.unwrap();
        stream.set_nodelay(true).unwrap();
        let (r, w) = tokio::io::split(stream);
        let transport: SerialTransport<NoopRawMutex, _, _> =
            SerialTransport::new(FromTokio::new(r), FromTokio::new(w));
        let controller: ExternalController<_, 10> = ExternalController::new(transport);
        let done = tokio::task::spawn_blocking(move || child.wait());
        tokio::select! {
            r = peripheral::run(controller, &core, "RoverHat-Twin", [0xC7, 0x11, 0x22, 0x33, 0x44, 0xC5]) => {
                panic!("the BLE application ended: {r:?}");
            }
            s = done => s.unwrap().unwrap(),
        }
    });
    reader.join().unwrap();
    let checks: Vec<serde_json_like::Check> =
        rx.try_iter().map(|l| serde_json_like::parse(&l)).collect();
    for c in &checks {
        println!("{}", c.line);
    }
    let failed: Vec<_> = checks
        .iter()
        .filter(|c| !c.ok)
        .map(|c| c.line.clone())
        .collect();
    if !failed.is_empty() {
        for e in &core.borrow().events {
            println!("core: {e}");
        }
    }
    assert!(failed.is_empty(), "failed checks: {failed:#?}");
    assert!(status.success(), "harness exit {status}");
    for name in [
        "found_by_service_uuid",
        "unencrypted_mailbox_refused",
        "unencrypted_command_refused",
        "paired_encrypted",
        "set_motor1_success",
        "throttle_101_inv_param",
        "unknown_id_inv_cmd",
        "telemetry_pairs",
        "accel_z_near_1g",
        "reencrypted_from_bond",
        "bonded_command_after_reconnect",
        "name",
        "no_access_after_window",
        "bonded_after_window",
    ] {
        assert!(
            checks.iter().any(|c| c.name == name),
            "check {name} missing"
        );
    }

    let core = core.into_inner();
    // D25 at the core: two refused writes, one host bonded.
    let c = core.dev.counters();
    assert_eq!(c.ble_refused, 0, "refused writes never reach the core");
    assert!(!core.dev.pairing_open(core.now()));
    assert_eq!(core.dev.settings().hosts.len(), 1);
    // Motor 1 ran at 50 (the throttle of 101 moved nothing), the link loss
    // stopped it (D21), and motor 2 ran at 30 after the reconnect; the last
    // link loss stopped everything again.
    let m = &core.motors;
    let i = m
        .iter()
        .position(|s| *s == [50, 0, 0, 0])
        .expect("motor 1 at 50");
    assert_eq!(m[i + 1], [0; 4], "{m:?}");
    assert!(m.contains(&[0, 30, 0, 0]), "{m:?}");
    assert!(m.contains(&[0, 0, 20, 0]), "{m:?}");
    assert!(
        !m.iter().any(|s| s.contains(&70)),
        "the late phone moved a motor: {m:?}"
    );
    assert_eq!(
        c.bonds_refused, 0,
        "the stack offered no bond outside the window"
    );
    assert_eq!(m.last(), Some(&[0; 4]));
}

/// The harness's JSON lines, read without a JSON dependency: only the name
/// and the verdict are needed.
mod serde_json_like {
    pub struct Check {
        pub name: String,
        pub ok: bool,
        pub line: String,
    }

    pub fn parse(line: &str) -> Check {
        let name = line
            .split("\"check\": \"")
            .nth(1)
            .and_then(|r| r.split('"').next())
            .unwrap_or("?")
            .to_string();
        Check {
            name,
            ok: line.contains("\"ok\": true"),
            line: line.to_string(),
        }
    }
}

/// Runs the Central role against the harness's gamepad (`args` after
/// `central`); the harness's checks and the core afterwards.
fn run_central(
    python: &std::ffi::OsStr,
    args: &[&str],
    subscribe: central::Subscribe,
) -> (std::process::ExitStatus, Vec<String>, DeviceCore) {
    let all: Vec<&str> = ["central"]
        .into_iter()
        .chain(args.iter().copied())
        .collect();
    let Started {
        mut child,
        port,
        lines: rx,
        reader,
    } = start_harness(python, &all);
    let core = RefCell::new(DeviceCore::boot(ButtonState::Released));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let status = rt.block_on(async {
        let stream = tokio::net::TcpStream::connect(("127.0.0.1", port)).await.unwrap();
        stream.set_nodelay(true).unwrap();
        let (r, w) = tokio::io::split(stream);
        let transport: SerialTransport<NoopRawMutex, _, _> =
            SerialTransport::new(FromTokio::new(r), FromTokio::new(w));
        let controller: ExternalController<_, 10> = ExternalController::new(transport);
        let done = tokio::task::spawn_blocking(move || child.wait());
        tokio::select! {
            r = central::run_with(controller, &core, [0xC7, 0x11, 0x22, 0x33, 0x44, 0xC4], subscribe) => {
                panic!("the BLE application ended: {r:?}");
            }
            s = done => s.unwrap().unwrap(),
        }
    });
    reader.join().unwrap();
    let checks: Vec<String> = rx.try_iter().collect();
    for c in &checks {
        println!("{c}");
    }
    (status, checks, core.into_inner())
}

#[test]
fn central_against_a_bumble_gamepad() {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let (status, checks, core) = run_central(&python, &[], central::Subscribe::ListenFirst);
    if !status.success() {
        for e in &core.events {
            println!("core: {e}");
        }
    }
    assert!(status.success(), "harness exit {status}: {checks:#?}");
    for name in ["gamepad_encrypted", "report_subscribed", "gamepad_gone"] {
        let line = checks
            .iter()
            .find(|l| l.contains(&format!("\"check\": \"{name}\"")))
            .unwrap_or_else(|| panic!("check {name} missing: {checks:#?}"));
        assert!(line.contains("\"ok\": true"), "{line}");
    }
    // D20: tank drive from the recorded layout, the dead zone, then both
    // sticks forward; D21: the gamepad going away stops everything.
    assert_eq!(
        core.motors,
        [[100, -100, 100, -100], [0; 4], [100; 4], [0; 4]],
        "{:?}",
        core.events
    );
    // D19: the guide's Central LED states on a first pairing.
    use Color::{Blue, Cyan, Off};
    let seq: Vec<[Color; 4]> = core.leds.iter().map(|l| l.0).collect();
    let want = [
        [Blue, Blue, Off, Off],   // Scanning
        [Blue, Blue, Blue, Off],  // Paired
        [Blue, Blue, Blue, Cyan], // Bond Saved
        [Blue, Blue, Blue, Blue], // Encrypted Pair
    ];
    let at = seq
        .windows(4)
        .position(|w| w == want)
        .unwrap_or_else(|| panic!("LED states {seq:?}"));
    assert!(at <= 2, "{seq:?}");
    assert!(
        core.dev.settings().bond.is_some(),
        "the controller bond is stored"
    );
}

/// trouble-host 0.8 workaround (c): `GattClient::subscribe` writes the
/// CCCD before it listens, so a report sent the moment the CCCD is written
/// is lost; listening first keeps it. When the first half of this test
/// fails, the stack is fixed and the workaround can go.
#[test]
fn central_first_report_needs_listen_before_the_cccd() {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let (status, _, core) = run_central(&python, &["--first-report"], central::Subscribe::Stack);
    assert!(status.success());
    assert!(
        !core.motors.contains(&[100; 4]),
        "the stack's subscribe kept the first report: workaround (c) can go"
    );
    let (status, _, core) = run_central(
        &python,
        &["--first-report"],
        central::Subscribe::ListenFirst,
    );
    assert!(status.success());
    assert_eq!(core.motors, [[100; 4], [0; 4]], "{:?}", core.events);
}

mod races;
