//! Drives a square: four legs forward, each followed by a quarter turn on the spot, under the dead-man helper.
//!
//! ```text
//! cargo run -p roverhat --example square -- --sim [--speed 60] [--leg-ms 1500] [--turn-ms 600]
//! ```
//!
//! Motors 1 and 3 are the left side, 2 and 4 the right (tank drive, D20).
//! If the program dies mid-leg, the board stops the motors within 250 ms.

mod common;

use std::thread;
use std::time::{Duration, Instant};

use roverhat::{DeadMan, Error, Throttle};

const USAGE: &str =
    "usage: square (--tcp ADDR | --port PATH | --sim) [--speed PERCENT] [--leg-ms MS] [--turn-ms MS]";

/// Holds `throttles` for `how_long`, refreshing the dead-man as it goes.
fn hold(
    guard: &mut DeadMan<'_>,
    throttles: [Throttle; 4],
    how_long: Duration,
) -> Result<(), Error> {
    guard.drive(throttles)?;
    let end = Instant::now() + how_long;
    while Instant::now() < end {
        guard.tick()?;
        thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

fn main() {
    let args = common::Args::parse(USAGE);
    common::run(|| {
        let speed = args.number("speed", 60.0) as i64;
        let leg = Duration::from_millis(args.number("leg-ms", 1500.0) as u64);
        let turn = Duration::from_millis(args.number("turn-ms", 600.0) as u64);
        let fwd = Throttle::new(speed)?;
        let back = Throttle::new(-speed)?;

        let mut rover = args.connect()?;
        rover.nop()?;
        println!("connected over {}", rover.link_name());
        let mut guard = DeadMan::new(&mut rover, roverhat::deadman::DEFAULT_TIMEOUT)?;
        for side in 1..=4 {
            println!("leg {side}: forward");
            hold(&mut guard, [fwd; 4], leg)?;
            println!("leg {side}: turn right");
            // Left side forward, right side back: spin clockwise.
            hold(&mut guard, [fwd, back, fwd, back], turn)?;
        }
        guard.stop()?;
        drop(guard);
        println!("done: {}", rover.stats());
        Ok(())
    });
}
