//! Measures how many simulated seconds the physics plant covers per real
//! second: `cargo run --release -p roverhat-sim --example plant_speed [SECONDS]`.

use std::time::{Duration, Instant};

use roverhat_protocol::command::{CsaGain, Motor};
use roverhat_sim::physics::{Plant, PlantConfig, PlantError};

fn main() -> Result<(), PlantError> {
    let sim_s: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(600);
    let mut plant = Plant::new(PlantConfig::default())?;
    let start = Instant::now();
    for k in 0..sim_s * 100 {
        // A kernel that wakes every 10 ms, changes the throttles now and
        // then, and reads every sensor as a telemetry response would.
        let t = i8::try_from(i64::from((k / 50) % 200) - 100).unwrap_or(0);
        plant.step(Duration::from_millis(10), [t, -t, t, t / 2]);
        std::hint::black_box(plant.imu_raw());
        std::hint::black_box(plant.tof_mm());
        for m in Motor::ALL {
            std::hint::black_box(plant.adc_code(m, CsaGain::G2));
        }
    }
    let real = start.elapsed().as_secs_f64();
    let steps = f64::from(sim_s) * 1e6 / f64::from(plant.config().step_us);
    println!(
        "{sim_s} simulated s in {real:.3} real s: {:.0}x real time, {:.1} ns per {} us step",
        f64::from(sim_s) / real,
        real / steps * 1e9,
        plant.config().step_us
    );
    Ok(())
}
