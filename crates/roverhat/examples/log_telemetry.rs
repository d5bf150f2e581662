//! Logs telemetry as CSV: time, acceleration (m/s^2), angular rate (rad/s), TOF distance (mm) and motor currents (A).
//!
//! ```text
//! cargo run -p roverhat --example log_telemetry -- --sim [--period-ms 100] [--count 50]
//! ```
//!
//! Over UART the SDK polls with NOP at the chosen period; the answers carry
//! the sensor block while telemetry is on (D14).

mod common;

use std::time::{Duration, UNIX_EPOCH};

const USAGE: &str =
    "usage: log_telemetry (--tcp ADDR | --port PATH | --sim) [--period-ms MS] [--count N]";

fn main() {
    let args = common::Args::parse(USAGE);
    common::run(|| {
        let period = Duration::from_millis(args.number("period-ms", 100.0) as u64);
        let count = args.number("count", 50.0) as usize;
        let mut rover = args.connect()?;
        println!("time_s,ax,ay,az,gx,gy,gz,tof_mm,i1,i2,i3,i4");
        for reading in rover.telemetry(period)?.take(count) {
            let r = reading?;
            let t = r
                .time
                .duration_since(UNIX_EPOCH)
                .unwrap_or_default()
                .as_secs_f64();
            let [ax, ay, az] = r.accel_mps2();
            let [gx, gy, gz] = r.gyro_rad_s();
            let [i1, i2, i3, i4] = r.currents_a();
            println!(
                "{t:.3},{ax:.3},{ay:.3},{az:.3},{gx:.4},{gy:.4},{gz:.4},{},{i1:.3},{i2:.3},{i3:.3},{i4:.3}",
                r.tof_mm()
            );
        }
        rover.set_telemetry(roverhat::Switch::Off)?;
        eprintln!("{}", rover.stats());
        Ok(())
    });
}
