//! Drives forward and slows to a stop as the TOF sensor sees an obstacle come near, backing off if it is too close.
//!
//! ```text
//! cargo run -p roverhat --example tof_react -- --sim [--stop-mm 150] [--slow-mm 600] [--seconds 20]
//! ```
//!
//! The TOF sensor sits on the MODI module: if MODI is off the example turns
//! it on (the board stores that and resets, D10; the SDK waits the reset
//! out and turns telemetry back on).

mod common;

use std::thread;
use std::time::{Duration, Instant};

use roverhat::{DeadMan, Peripheral, Switch, Throttle};

const USAGE: &str =
    "usage: tof_react (--tcp ADDR | --port PATH | --sim) [--stop-mm MM] [--slow-mm MM] [--seconds S]";

/// Throttle for a distance: full speed beyond `slow`, zero at `stop`,
/// a gentle reverse closer than that; no reading means stand still.
fn throttle_for(mm: u16, stop: f64, slow: f64) -> i64 {
    let d = f64::from(mm);
    if mm == 0 {
        0
    } else if d < stop * 0.7 {
        -30
    } else if d < stop {
        0
    } else if d < slow {
        (20.0 + 60.0 * (d - stop) / (slow - stop)) as i64
    } else {
        80
    }
}

fn main() {
    let args = common::Args::parse(USAGE);
    common::run(|| {
        let stop = args.number("stop-mm", 150.0);
        let slow = args.number("slow-mm", 600.0).max(stop + 1.0);
        let run_for = Duration::from_secs_f64(args.number("seconds", 20.0));
        let mut rover = args.connect()?;
        rover.set_telemetry(Switch::On)?;
        if rover.read_sensors()?.tof_mm() == 0 {
            println!("turning MODI on (the board resets)");
            rover.set_peripheral(Peripheral::Modi, Switch::On)?;
        }
        let mut guard = DeadMan::new(&mut rover, roverhat::deadman::DEFAULT_TIMEOUT)?;
        let end = Instant::now() + run_for;
        let mut last = i64::MIN;
        while Instant::now() < end {
            let mm = guard.rover().read_sensors()?.tof_mm();
            let p = throttle_for(mm, stop, slow);
            if p != last {
                println!("{mm:>5} mm -> throttle {p:>4} %");
                last = p;
            }
            guard.drive([Throttle::saturating(p); 4])?;
            thread::sleep(Duration::from_millis(50));
        }
        Ok(())
    });
}
