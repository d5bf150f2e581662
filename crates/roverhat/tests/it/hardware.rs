//! Against a real board: runs only when `ROVERHAT_TEST_PORT` names a serial
//! port with a RoverHat on it (as serialport-rs gates its hardware tests),
//! and is a no-op otherwise. It is safe to run with the motors connected:
//! every drive is a 0x0014 with a 200 ms timeout at 20 %, so the board stops
//! the motors by itself (D8) even if the test dies mid-way.
//!
//! ```text
//! ROVERHAT_TEST_PORT=/dev/serial0 cargo test -p roverhat --test it hardware -- --test-threads=1
//! ```
//!
//! `cargo xtask qemu-test` also runs it against the emulated board.

use std::thread;
use std::time::{Duration, Instant};

use roverhat::{Error, Millis, Rover, Switch, Throttle, TimedThrottle, Timeout};

fn board() -> Option<Rover> {
    let port = std::env::var("ROVERHAT_TEST_PORT").ok()?;
    eprintln!("hardware test on {port}");
    Some(Rover::open_serial(&port).unwrap_or_else(|e| {
        panic!(
            "ROVERHAT_TEST_PORT={port} but the port cannot be opened: {e} ({})",
            e.hint().unwrap_or("")
        )
    }))
}

#[test]
fn hardware_answers_reads_level_and_stops_by_itself() {
    let Some(mut rover) = board() else {
        return;
    };
    rover.kill().unwrap();
    rover.nop().unwrap();

    // Telemetry on: the board lies still, so the IMU reads about 1 g (D17).
    rover.set_telemetry(Switch::On).unwrap();
    let r = rover.read_sensors().unwrap();
    let g: f32 = r.accel_mps2().iter().map(|a| a * a).sum::<f32>().sqrt();
    assert!(
        (7.0..12.5).contains(&g),
        "|accel| {g} m/s^2 is not about 1 g: {r:?}"
    );
    // Every current within the default gain's full scale (D16).
    for c in r.currents_a() {
        assert!(c.abs() <= 0.83, "current {c} A beyond the CSA full scale");
    }

    // A bad throttle never leaves the host; a raw one is refused (D6, D7).
    assert!(Throttle::new(101).is_err());
    let mut mailbox = [0u8; 20];
    mailbox[0] = 101;
    let err = rover.send_raw(0x0003, mailbox).unwrap_err();
    assert!(matches!(err, Error::InvalidParam { .. }), "{err:?}");
    // An unknown id is INV_CMD (D5).
    let err = rover.send_raw(0x0042, [0; 20]).unwrap_err();
    assert!(matches!(err, Error::InvalidCommand { .. }), "{err:?}");

    // A short timed drive on motor 1; the board stops it on its own (D8).
    let t = TimedThrottle::new(
        Throttle::new(20).unwrap(),
        Timeout::After(Millis::new(200).unwrap()),
    );
    let start = Instant::now();
    rover
        .set_all_finite([
            t,
            TimedThrottle::UNCHANGED,
            TimedThrottle::UNCHANGED,
            TimedThrottle::UNCHANGED,
        ])
        .unwrap();
    thread::sleep(Duration::from_millis(450));
    let after = rover.read_sensors().unwrap();
    assert!(
        after.currents_a()[0].abs() < 0.1,
        "motor 1 still draws {} A {:?} after its 200 ms timeout",
        after.currents_a()[0],
        start.elapsed()
    );
    rover.set_telemetry(Switch::Off).unwrap();
    rover.kill().unwrap();
}
