//! Sensors as a small model, so that a host sees the board act.
//!
//! - IMU: at rest, level: about +1 g on Z ([`Still::SAMPLE`]).
//! - TOF: a fixed distance, [`TOF_MM`]. The core reads it only while MODI
//!   is enabled and reports 0 otherwise (D14).
//! - Currents: each motor's current follows `throttle / 100 * 0.8 * full
//!   scale` of its CSA gain (D16) through a first-order lag with time
//!   constant [`TAU_US`], signed with the throttle, and reads exactly 0 once
//!   a stopped motor's current has decayed below 1 mA.

use core::convert::Infallible;

use roverhat_firmware::hal::{self, amps_to_code, ImuSample, Still};
use roverhat_firmware::Instant;
use roverhat_protocol::command::{CsaGain, Motor, Throttle};

/// The distance the TOF reads, mm.
pub const TOF_MM: u16 = 420;
/// Time constant of the current lag, microseconds.
pub const TAU_US: f32 = 50_000.0;
/// The share of the CSA full scale a motor at 100 % draws.
const LOAD: f32 = 0.8;

/// The state of the model: throttles, gains, currents.
pub struct Model {
    now: Instant,
    throttle: [Throttle; 4],
    gain: [CsaGain; 4],
    amps: [f32; 4],
}

impl Model {
    /// Motors stopped at `now`, gains at their default.
    pub fn new(now: Instant) -> Model {
        Model {
            now,
            throttle: [Throttle::ZERO; 4],
            gain: [CsaGain::default(); 4],
            amps: [0.0; 4],
        }
    }

    /// Moves the currents on to `now`.
    pub fn advance(&mut self, now: Instant) {
        // Steps are at most the 10 s sleep; f32 is exact far beyond that.
        #[allow(clippy::cast_precision_loss)]
        let dt = now.saturating_duration_since(self.now).as_micros() as f32;
        if dt <= 0.0 {
            return;
        }
        self.now = now;
        // The exact step of di/dt = (target - i) / tau, for any dt.
        let k = 1.0 - libm::expf(-dt / TAU_US);
        for ((amps, throttle), gain) in self.amps.iter_mut().zip(self.throttle).zip(self.gain) {
            let target = f32::from(throttle.get()) / 100.0 * LOAD * gain.full_scale_amps();
            *amps += (target - *amps) * k;
            if throttle.get() == 0 && *amps > -1e-3 && *amps < 1e-3 {
                *amps = 0.0;
            }
        }
    }

    /// The motors were driven to `throttle` at `now`.
    pub fn drive(&mut self, now: Instant, throttle: [Throttle; 4]) {
        self.advance(now);
        self.throttle = throttle;
    }
}

impl hal::ErrorType for Model {
    type Error = Infallible;
}

impl hal::Imu for Model {
    fn read(&mut self) -> Result<ImuSample, Infallible> {
        Ok(Still::SAMPLE)
    }
}

impl hal::Tof for Model {
    fn read_mm(&mut self) -> Result<u16, Infallible> {
        Ok(TOF_MM)
    }
}

impl hal::CurrentSense for Model {
    fn set_gain(&mut self, motor: Motor, gain: CsaGain) -> Result<(), Infallible> {
        if let Some(g) = self.gain.get_mut(motor.index()) {
            *g = gain;
        }
        Ok(())
    }

    fn read_code(&mut self, motor: Motor) -> Result<u16, Infallible> {
        let i = motor.index();
        let amps = self.amps.get(i).copied().unwrap_or(0.0);
        let gain = self.gain.get(i).copied().unwrap_or_default();
        Ok(amps_to_code(amps, gain))
    }
}
