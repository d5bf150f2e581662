//! A seeded run of the twin, summed up in one digest that must not move:
//! every response byte (sensor samples included) and the plant's pose,
//! speed and yaw rate to the bit, every 10 ms of virtual time for two
//! minutes of driving straight, turning, spinning, stopping and pushing
//! against the walls, and with the two motors of a side at different
//! throttles. A change to the plant or its stepping that alters a
//! single bit of what the twin computes changes the digest; a change that
//! only makes it faster does not.

use roverhat_protocol::command::{Command, Switch, Throttle};
use roverhat_protocol::frame::CommandFrame;
use roverhat_sim::twin::{Twin, TwinConfig};

/// FNV-1a, 64 bits: enough to notice any change, no dependency.
struct Fnv(u64);

impl Fnv {
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn f64(&mut self, x: f64) {
        self.bytes(&x.to_bits().to_le_bytes());
    }
}

/// The throttles of the `k`th half second: a fixed tour of straight runs
/// (long enough to reach a wall), turns, spins on the spot and stops.
fn throttles(k: u64) -> [i8; 4] {
    let t = |p: i64| i8::try_from(p).unwrap();
    match k % 16 {
        0..=3 => [t(100); 4],
        4 | 5 => [t(60), t(-20), t(60), t(-20)],
        6 => [0; 4],
        7 | 8 => [t(-80), t(80), t(-80), t(80)],
        9..=11 => [t(-100); 4],
        12 => [t(5); 4],
        13 => [t(30), t(90), t(30), t(90)],
        14 => [t(-45), t(-45), t(-45), t(-45)],
        // Partners on one side at different throttles.
        15 if k % 32 == 15 => [t(70), t(0), t(30), t(-10)],
        _ => [0; 4],
    }
}

/// The digest, and how many samples found the rover at a wall, turning,
/// and at rest (so that the run is known to cover each).
fn digest(seed: u64) -> (u64, [u32; 3]) {
    let mut seen = [0u32; 3];
    let mut twin = Twin::new(TwinConfig::default().with_seed(seed)).unwrap();
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    twin.uart_input(
        0,
        &CommandFrame::from(Command::ControlTelemetry(Switch::On)).to_bytes(),
    );
    h.bytes(&twin.take_uart_output());
    for step in 1..=12_000u64 {
        let t_us = step * 10_000;
        let cmd = if step % 50 == 0 {
            Command::SetAll(throttles(step / 50).map(|p| Throttle::saturating(i64::from(p))))
        } else {
            Command::Nop
        };
        twin.uart_input(t_us, &CommandFrame::from(cmd).to_bytes());
        h.bytes(&twin.take_uart_output());
        let plant = twin.plant();
        let pose = plant.pose();
        h.f64(pose.x_m);
        h.f64(pose.y_m);
        h.f64(pose.heading_rad);
        h.f64(plant.speed());
        h.f64(plant.yaw_rate());
        h.bytes(&[u8::from(plant.at_wall())]);
        seen[0] += u32::from(plant.at_wall());
        seen[1] += u32::from(plant.yaw_rate() != 0.0);
        seen[2] += u32::from(plant.speed() == 0.0 && plant.yaw_rate() == 0.0);
    }
    (h.0, seen)
}

/// The digests of this run, as the plant computed them when they were
/// taken; seed 3 adds a run on other noise.
///
/// Last taken when two things changed on purpose: the motors' step folds
/// its constants into multiplications (`MotorStep`: no division a step;
/// `FourWheels` for four motors in step), which moves the pose, speed,
/// yaw rate and currents by rounding alone (over these two minutes at
/// most 2e-14 m, 2e-14 rad and 2e-14 A from the previous digest's run);
/// and the sensor noise draws its normal deviates by `rand_distr`'s
/// ziggurat instead of Box-Muller, the same distribution from other
/// draws, so every noisy sample differs.
#[test]
fn seeded_run_digest_is_unchanged() {
    let (a, seen) = digest(1);
    assert!(
        seen.iter().all(|&n| n > 100),
        "walls, turns, rest: {seen:?}"
    );
    let (b, _) = digest(3);
    assert_eq!(
        [a, b],
        [3422483153286324533, 11243073011427364769],
        "the twin computes something else than it did: if that is meant, say why and update"
    );
}
