//! The whole physical rover: motors, body, arena and sensors, stepped
//! together on a fixed integration step.
//!
//! [`Plant::step`] (or [`Plant::advance_to`]) holds the four throttles
//! constant over the interval it is given and integrates in whole steps of
//! [`PlantConfig::step_us`]; a remainder shorter than one step is carried to
//! the next call, so the plant's clock never drifts from the caller's.
//!
//! The sensor reads ([`Plant::imu_raw`], [`Plant::tof_mm`],
//! [`Plant::adc_code`]) sample the state at the end of the last whole step
//! and draw fresh noise; they are what the firmware's hardware traits will
//! return.
//!
//! ```
//! use core::time::Duration;
//! use roverhat_sim::physics::{Plant, PlantConfig};
//!
//! # fn main() -> Result<(), roverhat_sim::physics::PlantError> {
//! let mut plant = Plant::new(PlantConfig::default())?;
//! let x0 = plant.pose().x_m;
//! plant.step(Duration::from_secs(1), [50, 50, 50, 50]);
//! assert!(plant.pose().x_m > x0 + 0.1);
//! # Ok(())
//! # }
//! ```

use core::time::Duration;

use roverhat_protocol::command::{CsaGain, Motor};

use crate::physics::motor::{bridge_voltage, DcMotor, FourWheels, MotorParams, MotorStep};
use crate::physics::sensors::{CurrentSense, Imu, ImuParams, ImuRaw, ImuTruth, Tof, TofParams};
use crate::physics::trig::SinCosMemo;
use crate::physics::vehicle::{wrap_angle, Arena, Pose, VehicleParams, GRAVITY};

/// Which side each motor drives (D20): motors 1 and 3 left, 2 and 4 right.
pub const MOTOR_SIDE: [Side; 4] = [Side::Left, Side::Right, Side::Left, Side::Right];

/// A side of the rover.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// Motors 1 and 3.
    Left,
    /// Motors 2 and 4.
    Right,
}

/// Why a [`PlantConfig`] was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// The arena is not a positive, finite rectangle.
    #[error(
        "arena must be a positive, finite width x height in metres, got {width_m} x {height_m}"
    )]
    BadArena {
        /// Width given, metres.
        width_m: f64,
        /// Height given, metres.
        height_m: f64,
    },
    /// The rover does not fit inside the arena at the start pose.
    #[error(
        "the rover ({length_m} m x {width_m} m) does not fit in the arena at \
         x={x_m} m, y={y_m} m, heading {heading_deg} deg"
    )]
    StartOutside {
        /// Start x, metres.
        x_m: f64,
        /// Start y, metres.
        y_m: f64,
        /// Start heading, degrees.
        heading_deg: f64,
        /// Body length, metres.
        length_m: f64,
        /// Body width, metres.
        width_m: f64,
    },
    /// The battery voltage is not a finite value in the accepted range.
    #[error("battery voltage must be between {min} V and {max} V, got {volts}")]
    BadBattery {
        /// Voltage given.
        volts: f64,
        /// Smallest accepted.
        min: f64,
        /// Largest accepted.
        max: f64,
    },
    /// The integration step is zero or longer than 10 ms.
    #[error("integration step must be 1..=10000 us, got {0}")]
    BadStep(u32),
    /// A motor or vehicle parameter is not positive and finite.
    #[error("parameter `{0}` must be positive and finite")]
    BadParameter(&'static str),
}

/// Everything that defines a plant.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantConfig {
    /// The motor on each of the four channels.
    pub motor: MotorParams,
    /// The rover body.
    pub vehicle: VehicleParams,
    /// The arena.
    pub arena: Arena,
    /// Start pose; `None` is the arena's centre, facing `+x`.
    pub start: Option<Pose>,
    /// Battery voltage, volts (a 2S Li-ion pack: 7.4 V nominal).
    pub battery_v: f64,
    /// IMU bias and noise.
    pub imu: ImuParams,
    /// TOF range and noise.
    pub tof: TofParams,
    /// Current-sense ADC noise, codes (standard deviation).
    pub adc_noise_codes: f64,
    /// Seed of every random stream of the plant.
    pub seed: u64,
    /// Fixed integration step, microseconds.
    pub step_us: u32,
}

impl PlantConfig {
    /// Nominal voltage of a 2S Li-ion pack.
    pub const NOMINAL_BATTERY_V: f64 = 7.4;
    /// Accepted battery voltages (a flat 1S cell up to a full 6S pack).
    pub const BATTERY_RANGE_V: (f64, f64) = (1.0, 25.2);
    /// Default integration step, microseconds.
    pub const DEFAULT_STEP_US: u32 = 500;

    /// The rover's start pose: [`PlantConfig::start`] or the centre.
    #[must_use]
    pub fn start_pose(&self) -> Pose {
        self.start.unwrap_or_else(|| self.arena.centre())
    }

    /// Checks every value.
    ///
    /// # Errors
    /// The first value found wrong.
    pub fn validate(&self) -> Result<(), PlantError> {
        let a = &self.arena;
        if !(a.width_m.is_finite() && a.height_m.is_finite() && a.width_m > 0.0 && a.height_m > 0.0)
        {
            return Err(PlantError::BadArena {
                width_m: a.width_m,
                height_m: a.height_m,
            });
        }
        let (min, max) = Self::BATTERY_RANGE_V;
        if !(self.battery_v.is_finite() && (min..=max).contains(&self.battery_v)) {
            return Err(PlantError::BadBattery {
                volts: self.battery_v,
                min,
                max,
            });
        }
        if self.step_us == 0 || self.step_us > 10_000 {
            return Err(PlantError::BadStep(self.step_us));
        }
        let m = &self.motor;
        let v = &self.vehicle;
        let positive = [
            ("motor.resistance_ohm", m.resistance_ohm),
            ("motor.inductance_h", m.inductance_h),
            ("motor.ke_v_s_per_rad", m.ke_v_s_per_rad),
            ("motor.gear_ratio", m.gear_ratio),
            ("motor.gear_efficiency", m.gear_efficiency),
            ("vehicle.mass_kg", v.mass_kg),
            ("vehicle.yaw_inertia_kg_m2", v.yaw_inertia_kg_m2),
            ("vehicle.wheel_radius_m", v.wheel_radius_m),
            ("vehicle.track_m", v.track_m),
            ("vehicle.length_m", v.length_m),
            ("vehicle.width_m", v.width_m),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(PlantError::BadParameter(name));
            }
        }
        let non_negative = [
            ("motor.rotor_inertia_kg_m2", m.rotor_inertia_kg_m2),
            ("motor.coulomb_friction_nm", m.coulomb_friction_nm),
            ("motor.viscous_friction_nm_s", m.viscous_friction_nm_s),
            ("vehicle.wheel_inertia_kg_m2", v.wheel_inertia_kg_m2),
            ("vehicle.rolling_resistance", v.rolling_resistance),
            ("vehicle.scrub_torque_nm", v.scrub_torque_nm),
            ("adc_noise_codes", self.adc_noise_codes),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(PlantError::BadParameter(name));
            }
        }
        if !v.tof_offset_m.is_finite() {
            return Err(PlantError::BadParameter("vehicle.tof_offset_m"));
        }
        let start = self.start_pose();
        if !(start.x_m.is_finite() && start.y_m.is_finite() && v.fits(a, &start)) {
            return Err(PlantError::StartOutside {
                x_m: start.x_m,
                y_m: start.y_m,
                heading_deg: start.heading_deg(),
                length_m: v.length_m,
                width_m: v.width_m,
            });
        }
        Ok(())
    }
}

impl Default for PlantConfig {
    fn default() -> PlantConfig {
        PlantConfig {
            motor: MotorParams::TT_GEAR_MOTOR,
            vehicle: VehicleParams::SMALL_ROVER,
            arena: Arena::DEFAULT,
            start: None,
            battery_v: Self::NOMINAL_BATTERY_V,
            imu: ImuParams::LSM6DSOX,
            tof: TofParams::VL53L1X,
            adc_noise_codes: CurrentSense::DEFAULT_NOISE_CODES,
            seed: 0,
            step_us: Self::DEFAULT_STEP_US,
        }
    }
}

/// Constants derived once from the configuration.
#[derive(Debug, Clone, Copy)]
struct Derived {
    h: f64,
    /// The motors' step with its constants folded in.
    motor: MotorStep,
    /// The same for four motors in step, worked into the body's speed.
    four: FourWheels,
    /// Change of forward speed a step per newton of drive force.
    dv_per_n: f64,
    /// Change of yaw rate a step per newton of difference between sides.
    dw_per_n: f64,
    inv_mass: f64,
    inv_yaw: f64,
    half_track: f64,
    side_impulse: f64,
    yaw_impulse: f64,
    inv_k_side: f64,
    yaw_mass: f64,
    radius: f64,
}

/// The physical rover in its arena.
#[derive(Debug, Clone)]
pub struct Plant {
    cfg: PlantConfig,
    d: Derived,
    time_us: u64,
    carry_us: u64,
    pose: Pose,
    speed: f64,
    yaw_rate: f64,
    accel: f64,
    contact: bool,
    throttles: [i8; 4],
    /// [`MotorStep::drive`] of each motor's bridge voltage at `throttles`.
    drive: [f64; 4],
    /// [`FourWheels::push`] of the first motor's drive (the drive of all
    /// four when they are in step).
    push: f64,
    /// The throttles and the battery voltage (by its bits) that `drive`
    /// was worked out for; `None` when it must be worked out again.
    drive_for: Option<([i8; 4], u64)>,
    /// The last step changed no bit of the state, and neither the
    /// throttles nor anything else the step reads has changed since: every
    /// step until then is that same step, so none need be taken.
    settled: bool,
    motors: [DcMotor; 4],
    imu: Imu,
    tof: Tof,
    current_sense: CurrentSense,
    trig: SinCosMemo,
}

impl Plant {
    /// A plant at rest at its start pose, time 0.
    ///
    /// # Errors
    /// [`PlantConfig::validate`]'s.
    pub fn new(cfg: PlantConfig) -> Result<Plant, PlantError> {
        cfg.validate()?;
        let h = f64::from(cfg.step_us) * 1e-6;
        let m = &cfg.motor;
        let v = &cfg.vehicle;
        let inv_mass = 1.0 / v.linear_mass(m);
        let inv_yaw = 1.0 / v.yaw_mass(m);
        let half_track = v.track_m / 2.0;
        let decay = (-h * m.resistance_ohm / m.inductance_h).exp();
        let dv_per_n = h * inv_mass;
        let motor = MotorStep::new(m, v.wheel_radius_m, decay);
        let d = Derived {
            h,
            motor,
            four: motor.four_wheels(4.0 * dv_per_n),
            dv_per_n,
            dw_per_n: h * half_track * inv_yaw,
            inv_mass,
            inv_yaw,
            half_track,
            side_impulse: v.side_coulomb_force(m) * h,
            yaw_impulse: v.scrub_torque_nm * h,
            inv_k_side: 1.0 / (inv_mass + half_track * half_track * inv_yaw),
            yaw_mass: 1.0 / inv_yaw,
            radius: v.bounding_radius(),
        };
        Ok(Plant {
            pose: cfg.start_pose(),
            imu: Imu::new(cfg.imu, cfg.seed),
            tof: Tof::new(cfg.tof, cfg.seed),
            current_sense: CurrentSense::new(cfg.adc_noise_codes, cfg.seed),
            cfg,
            d,
            time_us: 0,
            carry_us: 0,
            speed: 0.0,
            yaw_rate: 0.0,
            accel: 0.0,
            contact: false,
            throttles: [0; 4],
            drive: [0.0; 4],
            push: 0.0,
            drive_for: None,
            settled: false,
            motors: [DcMotor::new(); 4],
            trig: SinCosMemo::new(),
        })
    }

    /// The configuration the plant was built from.
    #[must_use]
    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    /// Virtual time integrated so far, microseconds (a multiple of the
    /// step; the caller's time may be up to one step ahead).
    #[must_use]
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// Runs for `dt` with the given throttles (percent, clamped to
    /// -100..=100) held throughout.
    pub fn step(&mut self, dt: Duration, throttles: [i8; 4]) {
        let us = u64::try_from(dt.as_micros()).unwrap_or(u64::MAX);
        self.run(us, throttles);
    }

    /// Runs until virtual time `t_us` (the caller's clock) with the given
    /// throttles held; a time in the past does nothing.
    pub fn advance_to(&mut self, t_us: u64, throttles: [i8; 4]) {
        let now = self.time_us + self.carry_us;
        self.run(t_us.saturating_sub(now), throttles);
    }

    fn run(&mut self, us: u64, throttles: [i8; 4]) {
        self.set_throttles(throttles);
        let step = u64::from(self.cfg.step_us);
        let total = self.carry_us.saturating_add(us);
        let n = total / step;
        self.carry_us = total % step;
        // Integration does not read the clock: it moves by the whole
        // interval at once (the sum of `n` saturating steps).
        self.time_us = self.time_us.saturating_add(step.saturating_mul(n));
        if self.settled {
            return;
        }
        let mut done = 0;
        while done < n {
            // Driving straight, the short step.
            if !self.at_rest() {
                done += self.straight_steps(n - done);
                if done >= n {
                    break;
                }
            }
            done += 1;
            // Moving, a step always changes something: the state is
            // compared only at rest.
            let rest = self.at_rest();
            let before = if rest { self.rest_state() } else { [0; 11] };
            self.integrate();
            if rest && self.rest_state() == before {
                // A step that changed no bit of the state at rest, with the
                // throttles held: every step after it is the same step.
                // Skip to the end (the noise streams are not touched by
                // stepping, only by sensor reads), and the steps of later
                // runs too while nothing changes.
                self.settled = true;
                break;
            }
        }
    }

    /// Holds `throttles` (clamped to -100..=100) and what they drive.
    fn set_throttles(&mut self, throttles: [i8; 4]) {
        let throttles = throttles.map(|t| t.clamp(-100, 100));
        let (motor, battery) = (self.d.motor, self.cfg.battery_v);
        let key = Some((throttles, battery.to_bits()));
        if self.drive_for != key {
            self.throttles = throttles;
            self.drive = throttles.map(|t| motor.drive(bridge_voltage(t, battery)));
            self.push = self.d.four.push(self.drive[0]);
            self.drive_for = key;
            self.settled = false;
        }
    }

    /// Up to `max` steps of a rover driving straight (yaw rate `+0.0`,
    /// speed finite and not zero) on four motors with the same throttle and
    /// current, sliding, and not reaching a wall: [`Plant::integrate`]'s
    /// arithmetic, operation for operation, with what it comes to there
    /// (both sides at `v`, one motor for four, [`coulomb_straight`], a
    /// step that fits) and the rest left out. A step that leaves that case
    /// is not taken (nothing is written): `integrate` does it. Returns the
    /// number of steps taken.
    #[inline(never)]
    fn straight_steps(&mut self, max: u64) -> u64 {
        let [t0, t1, t2, t3] = self.throttles;
        let [c0, c1, c2, c3] = self.motors.map(|m| m.current().to_bits());
        let mut v0 = self.speed;
        let w0 = self.yaw_rate;
        if !(t0 == t1 && t1 == t2 && t2 == t3 && c0 == c1 && c1 == c2 && c2 == c3)
            || w0.to_bits() != 0
            || !v0.is_finite()
            || v0 == 0.0
        {
            return 0;
        }
        let d = self.d;
        let (drive, push) = (self.drive[0], self.push);
        let mut motor = self.motors[0];
        let mut pose = self.pose;
        // The speed before the last step taken: the acceleration is that
        // step's, worked out once at the end.
        let mut before = v0;
        // `coulomb_straight`'s `(p + p) * inv_mass`, `p` being
        // `-v.signum() * side_impulse`, for a `v` above and below zero.
        let slowing = |sign: f64| {
            let p = -sign * d.side_impulse;
            (p + p) * d.inv_mass
        };
        let (slow_forward, slow_backward) = (slowing(1.0), slowing(-1.0));
        let mut taken = 0;
        // At the top of each pass: the yaw rate is +0.0 (`w0`), the speed
        // `v0` finite and not zero, the four currents `motor`'s.
        while taken < max {
            // Both sides at `v0 - w0 * half_track`, which is `v0` itself
            // (`w0` is +0.0, `half_track` finite, `v0` not zero).
            let mut m = motor;
            // `integrate`'s step of four motors in step, and its yaw rate
            // `w0 + 0.0`, `+0.0`.
            let v = m.step_four(&d.motor, &d.four, drive, push, v0);
            // `coulomb`'s first pass, `coulomb_straight`, with the change
            // of speed of each sign taken once: a yaw rate of +0.0 and a
            // speed of the sign of `v`, finite and smaller.
            if !v.is_finite() || v == 0.0 {
                break;
            }
            let v1 = v + if v > 0.0 { slow_forward } else { slow_backward };
            if !((v > 0.0 && v1 > 0.0) || (v < 0.0 && v1 < 0.0)) {
                break;
            }
            let w1 = 0.0;
            // `moved(v1, w1, 1.0)`.
            let h = d.h * 1.0;
            let mid = pose.heading_rad + 0.5 * w1 * h;
            let (sin, cos) = self.trig.sin_cos(mid);
            let next = Pose {
                x_m: pose.x_m + v1 * cos * h,
                y_m: pose.y_m + v1 * sin * h,
                heading_rad: wrap_angle(pose.heading_rad + w1 * h),
            };
            if !self.fits(&next) {
                break;
            }
            motor = m;
            pose = next;
            before = v0;
            v0 = v1;
            taken += 1;
        }
        if taken > 0 {
            self.motors = [motor; 4];
            self.pose = pose;
            self.contact = false;
            self.accel = (v0 - before) / d.h;
            self.speed = v0;
            self.yaw_rate = 0.0;
        }
        taken
    }

    /// Whether the rover stands still (then a step may change nothing).
    #[inline]
    fn at_rest(&self) -> bool {
        self.speed == 0.0 && self.yaw_rate == 0.0
    }

    /// Every bit `integrate` reads or writes, taken when the rover stands
    /// still (equal before and after a step only if it still does).
    #[inline]
    fn rest_state(&self) -> [u64; 11] {
        let [m0, m1, m2, m3] = self.motors.map(|m| m.current().to_bits());
        [
            self.pose.x_m.to_bits(),
            self.pose.y_m.to_bits(),
            self.pose.heading_rad.to_bits(),
            self.speed.to_bits(),
            self.yaw_rate.to_bits(),
            self.accel.to_bits(),
            u64::from(self.contact),
            m0,
            m1,
            m2,
            m3,
        ]
    }

    /// One fixed step: motor currents, body dynamics, friction, walls.
    fn integrate(&mut self) {
        let d = self.d;
        let v0 = self.speed;
        let w0 = self.yaw_rate;
        let side_speed = [v0 - w0 * d.half_track, v0 + w0 * d.half_track];

        // Electrical step and drive forces (viscous friction included).
        let (v, w) = if self.uniform_drive(side_speed) {
            // Four motors with the same inputs (throttle, ground speed,
            // current): one computation stands for all four, worked into
            // the speed; the sides pull alike, so the yaw rate stays.
            let mut motor = self.motors[0];
            let v = motor.step_four(&d.motor, &d.four, self.drive[0], self.push, side_speed[0]);
            self.motors = [motor; 4];
            (v, w0 + 0.0)
        } else {
            let mut force = [0.0_f64; 2];
            for ((motor, &drive), side) in self.motors.iter_mut().zip(&self.drive).zip(MOTOR_SIDE) {
                let (s, f) = match side {
                    Side::Left => (side_speed[0], &mut force[0]),
                    Side::Right => (side_speed[1], &mut force[1]),
                };
                *f += motor.step_force(&d.motor, drive, s);
            }
            let [fl, fr] = force;
            (v0 + d.dv_per_n * (fl + fr), w0 + d.dw_per_n * (fr - fl))
        };

        let (mut v, mut w) = coulomb(&d, v, w);

        // Pose, by the midpoint heading; walls cut the step short.
        let next = self.moved(v, w, 1.0);
        if self.fits(&next) {
            self.pose = next;
            self.contact = false;
        } else if self.contact {
            // Already touching (the gap is below a micrometre): stay put.
            v = 0.0;
            w = 0.0;
        } else {
            let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
            for _ in 0..12 {
                let mid = 0.5 * (lo + hi);
                let pose = self.moved(v, w, mid);
                if self.fits(&pose) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            self.pose = self.moved(v, w, lo);
            v = 0.0;
            w = 0.0;
            self.contact = true;
        }
        self.accel = (v - v0) / d.h;
        self.speed = v;
        self.yaw_rate = w;
    }

    /// Whether all four motors see the same inputs this step: one
    /// throttle, one wheel speed on both sides, one current (by their bits).
    #[inline]
    fn uniform_drive(&self, side_speed: [f64; 2]) -> bool {
        let [t0, t1, t2, t3] = self.throttles;
        let [c0, c1, c2, c3] = self.motors.map(|m| m.current().to_bits());
        t0 == t1
            && t1 == t2
            && t2 == t3
            && side_speed[0].to_bits() == side_speed[1].to_bits()
            && c0 == c1
            && c1 == c2
            && c2 == c3
    }

    #[inline(always)]
    fn fits(&mut self, pose: &Pose) -> bool {
        let trig = &mut self.trig;
        self.cfg
            .vehicle
            .fits_within_by(&self.cfg.arena, pose, self.d.radius, |x| trig.sin_cos(x))
    }

    fn moved(&mut self, v: f64, w: f64, fraction: f64) -> Pose {
        let h = self.d.h * fraction;
        let mid = self.pose.heading_rad + 0.5 * w * h;
        let (s, c) = self.trig.sin_cos(mid);
        Pose {
            x_m: self.pose.x_m + v * c * h,
            y_m: self.pose.y_m + v * s * h,
            heading_rad: wrap_angle(self.pose.heading_rad + w * h),
        }
    }

    /// Moves the rover to `pose` at rest (motor currents are kept).
    ///
    /// # Errors
    /// [`PlantError::StartOutside`] if the body does not fit there.
    pub fn place(&mut self, pose: Pose) -> Result<(), PlantError> {
        let v = &self.cfg.vehicle;
        if !(pose.x_m.is_finite() && pose.y_m.is_finite() && v.fits(&self.cfg.arena, &pose)) {
            return Err(PlantError::StartOutside {
                x_m: pose.x_m,
                y_m: pose.y_m,
                heading_deg: pose.heading_deg(),
                length_m: v.length_m,
                width_m: v.width_m,
            });
        }
        self.pose = Pose {
            heading_rad: wrap_angle(pose.heading_rad),
            ..pose
        };
        self.speed = 0.0;
        self.yaw_rate = 0.0;
        self.accel = 0.0;
        self.contact = false;
        self.settled = false;
        Ok(())
    }

    /// Changes the battery voltage from now on.
    ///
    /// # Errors
    /// [`PlantError::BadBattery`] outside [`PlantConfig::BATTERY_RANGE_V`].
    pub fn set_battery_voltage(&mut self, volts: f64) -> Result<(), PlantError> {
        let (min, max) = PlantConfig::BATTERY_RANGE_V;
        if !(volts.is_finite() && (min..=max).contains(&volts)) {
            return Err(PlantError::BadBattery { volts, min, max });
        }
        // The next run works the drive out again: its key holds the
        // battery voltage.
        self.cfg.battery_v = volts;
        Ok(())
    }

    /// Where the rover is.
    #[must_use]
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Forward speed of the centre, m/s.
    #[must_use]
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Yaw rate, rad/s, counter-clockwise (to the left) positive.
    #[must_use]
    pub fn yaw_rate(&self) -> f64 {
        self.yaw_rate
    }

    /// Forward acceleration over the last step, m/s².
    #[must_use]
    pub fn acceleration(&self) -> f64 {
        self.accel
    }

    /// Whether the last step ended against a wall.
    #[must_use]
    pub fn at_wall(&self) -> bool {
        self.contact
    }

    /// The throttles in force, percent, motors 1..=4.
    #[must_use]
    pub fn throttles(&self) -> [i8; 4] {
        self.throttles
    }

    /// Wheel speeds of motors 1..=4, rad/s, positive forward.
    #[must_use]
    pub fn wheel_speeds(&self) -> [f64; 4] {
        let r = self.cfg.vehicle.wheel_radius_m;
        let half = self.d.half_track;
        let l = (self.speed - self.yaw_rate * half) / r;
        let rt = (self.speed + self.yaw_rate * half) / r;
        MOTOR_SIDE.map(|s| match s {
            Side::Left => l,
            Side::Right => rt,
        })
    }

    /// Winding currents of motors 1..=4, amperes, signed with the direction
    /// of drive.
    #[must_use]
    pub fn motor_currents(&self) -> [f64; 4] {
        self.motors.map(|m| m.current())
    }

    /// What the IMU would read without bias or noise.
    #[must_use]
    pub fn imu_truth(&self) -> ImuTruth {
        ImuTruth {
            specific_force: [self.accel, self.speed * self.yaw_rate, GRAVITY],
            angular_rate: [0.0, 0.0, self.yaw_rate],
        }
    }

    /// One raw IMU sample (bias and fresh noise).
    pub fn imu_raw(&mut self) -> ImuRaw {
        let truth = self.imu_truth();
        self.imu.sample(&truth)
    }

    /// True distance from the TOF sensor straight ahead to the nearest
    /// wall, metres.
    #[must_use]
    pub fn tof_distance_m(&self) -> f64 {
        let origin = self.pose.body_point(self.cfg.vehicle.tof_offset_m, 0.0);
        self.cfg.arena.ray_distance(origin, self.pose.heading_rad)
    }

    /// One TOF measurement, mm (see [`TofParams`] for the range limits).
    pub fn tof_mm(&mut self) -> u16 {
        let d = self.tof_distance_m();
        self.tof.measure(d)
    }

    /// One current-sense conversion of `motor` at `gain` (noise included),
    /// 0..=4095; saturates at the gain's full scale (D16).
    pub fn adc_code(&mut self, motor: Motor, gain: CsaGain) -> u16 {
        let amps = self.motors.get(motor.index()).map_or(0.0, DcMotor::current);
        self.current_sense.convert(amps, gain)
    }

    /// Sets the amplifier gain of `motor`'s channel for [`Plant::read_csa_code`].
    pub fn set_csa_gain(&mut self, motor: Motor, gain: CsaGain) {
        self.current_sense.set_gain(motor.index(), gain);
    }

    /// The amplifier gain set on `motor`'s channel (default code 3).
    #[must_use]
    pub fn csa_gain(&self, motor: Motor) -> CsaGain {
        self.current_sense.gain(motor.index())
    }

    /// One conversion of `motor`'s channel at the gain set for it.
    pub fn read_csa_code(&mut self, motor: Motor) -> u16 {
        let gain = self.csa_gain(motor);
        self.adc_code(motor, gain)
    }
}

/// Coulomb friction as bounded impulses on three constraints: the left
/// side, the right side and the yaw scrub. Each can bring its velocity to
/// rest within the step but never push it past zero. Returns the forward
/// speed and yaw rate after friction.
fn coulomb(d: &Derived, v: f64, w: f64) -> (f64, f64) {
    if let Some(vw) = coulomb_straight(d, v, w) {
        return vw;
    }
    if let Some(vw) = coulomb_sliding(d, v, w) {
        return vw;
    }
    // Some constraint may stick: projected Gauss-Seidel.
    let (mut v, mut w) = (v, w);
    let (mut pl, mut pr, mut py) = (0.0_f64, 0.0_f64, 0.0_f64);
    for _ in 0..4 {
        let vl = v - w * d.half_track;
        let new = (pl - vl * d.inv_k_side).clamp(-d.side_impulse, d.side_impulse);
        let dp = new - pl;
        pl = new;
        v += dp * d.inv_mass;
        w -= dp * d.half_track * d.inv_yaw;

        let vr = v + w * d.half_track;
        let new = (pr - vr * d.inv_k_side).clamp(-d.side_impulse, d.side_impulse);
        let dp = new - pr;
        pr = new;
        v += dp * d.inv_mass;
        w += dp * d.half_track * d.inv_yaw;

        let new = (py - w * d.yaw_mass).clamp(-d.yaw_impulse, d.yaw_impulse);
        let dp = new - py;
        py = new;
        w += dp * d.inv_yaw;
    }
    // Constraints that ended inside their bounds are sticking: give
    // them exactly zero velocity (the iteration only gets close). Two
    // sticking constraints of the three hold the rover still.
    let sticks = |p: f64, bound: f64| p.abs() < bound * (1.0 - 1e-9);
    let (sl, sr, sy) = (
        sticks(pl, d.side_impulse),
        sticks(pr, d.side_impulse),
        sticks(py, d.yaw_impulse),
    );
    match (sl, sr, sy) {
        (true, true, _) | (true, _, true) | (_, true, true) => {
            v = 0.0;
            w = 0.0;
        }
        (true, false, false) => {
            let dp = -(v - w * d.half_track) * d.inv_k_side;
            v += dp * d.inv_mass;
            w -= dp * d.half_track * d.inv_yaw;
        }
        (false, true, false) => {
            let dp = -(v + w * d.half_track) * d.inv_k_side;
            v += dp * d.inv_mass;
            w += dp * d.half_track * d.inv_yaw;
        }
        (false, false, true) => w = 0.0,
        (false, false, false) => {}
    }

    (v, w)
}

/// [`coulomb_sliding`] for a rover going straight (`w` is `+0.0`, `v` is
/// finite and not zero), with what its arithmetic comes to there worked
/// out: both sides move at `v` (`v -/+ 0 * half_track` is `v`), take the
/// same impulse `p`, so `w1` is `+0.0 + (p - p) * ...`, `+0.0`, within the
/// yaw's stop: `w2` is `0.0`, and both sides end at `v1`. `None` where
/// [`coulomb_sliding`] gives `None` (a side would stop), and where the
/// shortcut does not apply.
#[inline]
fn coulomb_straight(d: &Derived, v: f64, w: f64) -> Option<(f64, f64)> {
    if w.to_bits() != 0 || !v.is_finite() || v == 0.0 {
        return None;
    }
    let p = -v.signum() * d.side_impulse;
    let v1 = v + (p + p) * d.inv_mass;
    let same = (v > 0.0 && v1 > 0.0) || (v < 0.0 && v1 < 0.0);
    same.then_some((v1, 0.0))
}

/// The common case in one pass: both sides keep sliding the way they go
/// (so their friction is the full bound) and the yaw either slides too or
/// sticks without making a side stick. `None` when that does not hold.
fn coulomb_sliding(d: &Derived, v: f64, w: f64) -> Option<(f64, f64)> {
    let side = |v: f64, w: f64| (v - w * d.half_track, v + w * d.half_track);
    let (vl, vr) = side(v, w);
    if vl == 0.0 || vr == 0.0 {
        return None;
    }
    let pl = -vl.signum() * d.side_impulse;
    let pr = -vr.signum() * d.side_impulse;
    let v1 = v + (pl + pr) * d.inv_mass;
    let w1 = w + (pr - pl) * d.half_track * d.inv_yaw;
    let stop = d.yaw_impulse * d.inv_yaw;
    let w2 = if w1.abs() <= stop {
        0.0
    } else {
        w1 - w1.signum() * stop
    };
    let (l2, r2) = side(v1, w2);
    let same = |a: f64, b: f64| (a > 0.0 && b > 0.0) || (a < 0.0 && b < 0.0);
    (same(vl, l2) && same(vr, r2)).then_some((v1, w2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::sensors::{amps_from_adc_code, ADC_MAX};
    use roverhat_protocol::units;

    fn plant() -> Plant {
        Plant::new(PlantConfig::default()).unwrap()
    }

    fn quiet() -> PlantConfig {
        PlantConfig {
            imu: ImuParams::IDEAL,
            tof: TofParams::IDEAL,
            adc_noise_codes: 0.0,
            ..PlantConfig::default()
        }
    }

    #[test]
    fn at_rest_imu_reads_one_g_and_no_rotation() {
        let mut p = plant();
        p.step(Duration::from_millis(100), [0; 4]);
        for _ in 0..50 {
            let raw = p.imu_raw();
            let z = units::accel_mg(raw.accel[2]);
            assert!((z - 1000.0).abs() < 15.0, "z {z} mg");
            for a in &raw.accel[..2] {
                assert!(units::accel_mg(*a).abs() < 15.0);
            }
            for g in raw.gyro {
                assert!(units::gyro_mdps(g).abs() < 700.0, "gyro {g}");
            }
        }
        assert_eq!(p.pose(), p.config().start_pose());
    }

    /// 50 % on all motors for 2 s: compare with the analytic solution of
    /// the linear model. In straight-line motion each motor's wheel torque
    /// is `eta N (kt i - b w_m - tau_c)` with `i` following the speed
    /// quasi-statically (`L / R` = 0.4 ms), so the speed obeys
    /// `M dv/dt = F_drive - c v` and rises as `v_ss (1 - exp(-t / tau))`.
    #[test]
    fn half_throttle_moves_the_predicted_distance() {
        let cfg = PlantConfig {
            arena: Arena {
                width_m: 5.0,
                height_m: 2.0,
            },
            start: Some(Pose::new(1.0, 1.0, 0.0)),
            ..quiet()
        };
        let m = cfg.motor;
        let veh = cfg.vehicle;
        let r = veh.wheel_radius_m;
        let volts = 0.5 * cfg.battery_v;
        // Each motor carries a quarter of the rolling resistance.
        let load = 0.25 * veh.rolling_resistance * veh.mass_kg * GRAVITY * r;
        let v_ss = m.steady_wheel_speed(volts, load) * r;
        // w = (V*duty - I*R)/ke holds at the steady state.
        let i_ss = (volts - m.ke_v_s_per_rad * m.gear_ratio * v_ss / r) / m.resistance_ohm;
        assert!(i_ss > 0.0 && i_ss < 0.3, "{i_ss}");
        let c = 4.0 * m.wheel_damping() / (r * r);
        let tau = veh.linear_mass(&m) / c;
        let t = 2.0;
        let predicted = v_ss * (t - tau * (1.0 - (-t / tau).exp()));

        let mut p = Plant::new(cfg).unwrap();
        let tof0 = p.tof_mm();
        p.step(Duration::from_secs(2), [50; 4]);
        let moved = p.pose().x_m - 1.0;
        assert!(
            (moved - predicted).abs() < 0.1 * predicted,
            "moved {moved} m, predicted {predicted} m (v_ss {v_ss} m/s, tau {tau} s)"
        );
        // The model is exact up to the integration error: far inside 10 %.
        assert!((moved - predicted).abs() < 0.01 * predicted);
        assert!((p.speed() - v_ss).abs() < 0.02 * v_ss);
        assert!(p.pose().y_m == 1.0 && p.pose().heading_rad == 0.0);
        // TOF drops by the distance moved.
        let tof1 = p.tof_mm();
        let dropped = f64::from(tof0 - tof1) / 1000.0;
        assert!((dropped - moved).abs() < 0.002, "{dropped} vs {moved}");
        // Wheel speeds agree with the body speed; currents are positive.
        for w in p.wheel_speeds() {
            assert!((w * r - p.speed()).abs() < 1e-9);
        }
        for i in p.motor_currents() {
            assert!((i - i_ss).abs() < 0.01, "{i} vs {i_ss}");
        }
    }

    #[test]
    fn spin_in_place_yaw_sign() {
        // Left forward, right back: clockwise, negative yaw rate.
        let mut p = plant();
        p.step(Duration::from_millis(500), [60, -60, 60, -60]);
        assert!(p.yaw_rate() < -1.0, "{}", p.yaw_rate());
        assert!(p.pose().heading_rad < -0.3);
        assert!(p.speed().abs() < 1e-9);
        let start = p.config().start_pose();
        assert!((p.pose().x_m - start.x_m).abs() < 1e-9);
        let raw = p.imu_raw();
        assert!(units::gyro_mdps(raw.gyro[2]) < -50_000.0);
        // And the other way round.
        let mut p = plant();
        p.step(Duration::from_millis(500), [-60, 60, -60, 60]);
        assert!(p.yaw_rate() > 1.0);
        let raw = p.imu_raw();
        assert!(units::gyro_mdps(raw.gyro[2]) > 50_000.0);
    }

    #[test]
    fn turning_forward_shows_centripetal_acceleration() {
        let mut p = Plant::new(quiet()).unwrap();
        p.step(Duration::from_millis(300), [40, 80, 40, 80]);
        assert!(p.yaw_rate() > 0.0 && p.speed() > 0.0);
        let raw = p.imu_raw();
        // Turning left: the acceleration points left, +y.
        assert!(raw.accel[1] > 0);
        let expected = p.speed() * p.yaw_rate() / GRAVITY * 1000.0;
        assert!((units::accel_mg(raw.accel[1]) - expected as f32).abs() < 1.0);
    }

    #[test]
    fn driving_into_a_wall_stops_at_the_wall_and_stalls() {
        let cfg = PlantConfig {
            start: Some(Pose::new(2.5, 1.0, 0.0)),
            ..quiet()
        };
        let mut p = Plant::new(cfg).unwrap();
        p.step(Duration::from_secs(3), [100; 4]);
        let half = p.config().vehicle.length_m / 2.0;
        let front = p.pose().x_m + half;
        assert!(front <= 3.0 + 1e-12, "front {front}");
        assert!(front > 3.0 - 0.001, "front {front}");
        assert!(p.at_wall());
        assert_eq!(p.speed(), 0.0);
        assert_eq!(p.wheel_speeds(), [0.0; 4]);
        // Stall current: V / R.
        let stall = p.config().battery_v / p.config().motor.resistance_ohm;
        for i in p.motor_currents() {
            assert!((i - stall).abs() < 1e-6);
        }
        // The TOF sees the wall right in front.
        assert!(p.tof_mm() <= 2);
        // And the rover can back away again.
        p.step(Duration::from_millis(500), [-100; 4]);
        assert!(!p.at_wall());
        assert!(p.pose().x_m < 3.0 - half - 0.05);
    }

    #[test]
    fn no_tunnelling_at_any_angle() {
        for heading in [0.0, 30.0, 45.0, 100.0, 180.0, -135.0, -90.0] {
            let mut p = plant();
            p.place(Pose::new(1.5, 1.0, heading)).unwrap();
            p.step(Duration::from_secs(8), [100; 4]);
            let cfg = p.config();
            assert!(cfg.vehicle.fits(&cfg.arena, &p.pose()), "{heading}");
            assert!(p.at_wall(), "{heading}");
        }
    }

    #[test]
    fn currents_grow_with_throttle_and_saturate_the_adc() {
        let mut last = 0.0;
        for t in [10, 20, 40, 60, 80, 100] {
            let cfg = PlantConfig {
                start: Some(Pose::new(2.899, 1.0, 0.0)),
                ..quiet()
            };
            let mut p = Plant::new(cfg).unwrap();
            p.step(Duration::from_millis(500), [t; 4]);
            assert!(p.at_wall());
            let i = p.motor_currents()[0];
            assert!(i > last, "{t}: {i} after {last}");
            last = i;
            let code = p.adc_code(Motor::M1, CsaGain::G2);
            let full_scale = f64::from(CsaGain::G2.full_scale_amps());
            if i >= full_scale {
                assert_eq!(code, ADC_MAX, "{t}");
            } else {
                assert!((amps_from_adc_code(code, CsaGain::G2) - i).abs() < 0.002);
            }
            // At the lowest gain nothing here saturates.
            let wide = p.adc_code(Motor::M1, CsaGain::G0_25);
            assert!((amps_from_adc_code(wide, CsaGain::G0_25) - i).abs() < 0.01);
        }
        // 100 % stalls at 1.48 A: beyond the default full scale.
        assert!(last > 0.825);
        // Reverse drive reads below mid-scale.
        let mut p = Plant::new(quiet()).unwrap();
        p.step(Duration::from_millis(20), [-100; 4]);
        assert!(p.adc_code(Motor::M3, CsaGain::G2) < 2048);
        p.set_csa_gain(Motor::M3, CsaGain::G0_25);
        assert_eq!(p.csa_gain(Motor::M3), CsaGain::G0_25);
        assert!(p.read_csa_code(Motor::M3) > 0);
    }

    #[test]
    fn free_running_currents_grow_with_throttle() {
        let mut last = 0.0;
        for t in [20, 40, 60, 80, 100] {
            let mut p = Plant::new(quiet()).unwrap();
            p.place(Pose::new(0.2, 1.0, 0.0)).unwrap();
            // Accelerating for 50 ms: current rises with throttle.
            p.step(Duration::from_millis(50), [t; 4]);
            let i = p.motor_currents()[1];
            assert!(i > last, "{t}: {i}");
            last = i;
        }
    }

    #[test]
    fn at_rest_stays_at_rest_and_small_throttles_do_not_creep() {
        let mut p = Plant::new(quiet()).unwrap();
        let start = p.pose();
        p.step(Duration::from_secs(2), [1, 1, 1, 1]);
        assert_eq!(p.pose(), start);
        assert_eq!(p.speed(), 0.0);
    }

    #[test]
    fn same_seed_same_run_different_seed_different_noise() {
        let run = |seed| {
            let mut p = Plant::new(PlantConfig {
                seed,
                ..PlantConfig::default()
            })
            .unwrap();
            let mut out = Vec::new();
            for k in 0..20 {
                p.step(Duration::from_millis(50), [k * 5, 50, -20, 70]);
                out.push((p.imu_raw(), p.tof_mm(), p.adc_code(Motor::M2, CsaGain::G1)));
            }
            (out, p.pose())
        };
        let (a, pa) = run(1);
        let (b, pb) = run(1);
        let (c, pc) = run(2);
        assert_eq!(a, b);
        assert_eq!(pa, pb);
        assert_ne!(a, c);
        // The physics itself is noise-free: only readings differ.
        assert_eq!(pa, pc);
    }

    /// [`Plant::run`] without [`Plant::straight_steps`]: every step by
    /// [`Plant::integrate`].
    fn run_general(p: &mut Plant, us: u64, throttles: [i8; 4]) {
        p.set_throttles(throttles);
        let step = u64::from(p.cfg.step_us);
        let total = p.carry_us.saturating_add(us);
        let n = total / step;
        p.carry_us = total % step;
        p.time_us = p.time_us.saturating_add(step.saturating_mul(n));
        for _ in 0..n {
            let rest = p.at_rest();
            let before = rest.then(|| p.rest_state());
            p.integrate();
            if before.is_some_and(|b| p.rest_state() == b) {
                break;
            }
        }
    }

    fn state_bits(p: &Plant) -> Vec<u64> {
        let mut v = vec![
            p.time_us,
            p.carry_us,
            p.pose.x_m.to_bits(),
            p.pose.y_m.to_bits(),
            p.pose.heading_rad.to_bits(),
            p.speed.to_bits(),
            p.yaw_rate.to_bits(),
            p.accel.to_bits(),
            u64::from(p.contact),
        ];
        v.extend(p.motors.iter().map(|m| m.current().to_bits()));
        v
    }

    #[test]
    fn straight_steps_change_no_bit() {
        for heading in [0.0, -0.0, 30.0, 90.0, 180.0, -135.0] {
            let cfg = PlantConfig {
                start: Some(Pose::new(1.5, 1.0, heading)),
                ..PlantConfig::default()
            };
            let mut fast = Plant::new(cfg.clone()).unwrap();
            let mut general = Plant::new(cfg).unwrap();
            for k in 0..3000i64 {
                // Sweeps of equal throttles (into the walls and back), with
                // turns and unequal sides now and then.
                let t = i8::try_from((k / 7) % 201 - 100).unwrap();
                let throttles = match (k / 300) % 4 {
                    0 | 2 => [t; 4],
                    1 => [t, t / 2, t, t / 2],
                    _ => [t, t, -t, t],
                };
                let us = 3_000 + u64::try_from(k % 17).unwrap() * 1_000;
                fast.run(us, throttles);
                run_general(&mut general, us, throttles);
                assert_eq!(state_bits(&fast), state_bits(&general), "{heading} {k}");
            }
        }
    }

    #[test]
    fn time_is_carried_exactly() {
        let mut p = plant();
        for _ in 0..7 {
            p.step(Duration::from_micros(300), [0; 4]);
        }
        assert_eq!(p.time_us(), 2000);
        p.advance_to(10_250, [0; 4]);
        assert_eq!(p.time_us(), 10_000);
        p.advance_to(10_500, [0; 4]);
        assert_eq!(p.time_us(), 10_500);
        p.advance_to(5, [0; 4]);
        assert_eq!(p.time_us(), 10_500);
    }

    /// How many simulated seconds `Plant::step` covers per real second.
    /// Run with `cargo test -p roverhat-sim --release -- --ignored
    /// --nocapture step_speed`.
    #[test]
    #[ignore = "measurement, not a check; run in release"]
    fn step_speed() {
        let mut p = plant();
        let sim_s = 1000u32;
        let t0 = std::time::Instant::now();
        for k in 0..sim_s * 100 {
            // 10 ms calls, like a kernel waking for a sensor read, with
            // the throttles changing now and then.
            let t = i8::try_from(i64::from((k / 50) % 200) - 100).unwrap();
            p.step(Duration::from_millis(10), [t, -t, t, t / 2]);
            std::hint::black_box(p.imu_raw());
        }
        let real = t0.elapsed().as_secs_f64();
        let steps = f64::from(sim_s) * 1e6 / f64::from(p.config().step_us);
        std::println!(
            "plant: {:.0} simulated s per real s ({:.1} ns per {} us step)",
            f64::from(sim_s) / real,
            real / steps * 1e9,
            p.config().step_us
        );
    }

    #[test]
    fn config_errors() {
        let bad = [
            PlantConfig {
                battery_v: 0.0,
                ..PlantConfig::default()
            },
            PlantConfig {
                battery_v: f64::NAN,
                ..PlantConfig::default()
            },
            PlantConfig {
                arena: Arena {
                    width_m: -1.0,
                    height_m: 1.0,
                },
                ..PlantConfig::default()
            },
            PlantConfig {
                arena: Arena {
                    width_m: 0.15,
                    height_m: 1.0,
                },
                ..PlantConfig::default()
            },
            PlantConfig {
                start: Some(Pose::new(0.0, 0.0, 0.0)),
                ..PlantConfig::default()
            },
            PlantConfig {
                step_us: 0,
                ..PlantConfig::default()
            },
            PlantConfig {
                motor: MotorParams {
                    resistance_ohm: 0.0,
                    ..MotorParams::TT_GEAR_MOTOR
                },
                ..PlantConfig::default()
            },
        ];
        for cfg in bad {
            let e = Plant::new(cfg.clone()).unwrap_err();
            assert!(!e.to_string().is_empty(), "{cfg:?}");
        }
        let mut p = plant();
        assert!(p.set_battery_voltage(100.0).is_err());
        assert!(p.set_battery_voltage(8.4).is_ok());
        assert!(p.place(Pose::new(-1.0, 0.0, 0.0)).is_err());
    }
}
