//! Brushed DC gear motors behind H-bridges.
//!
//! # Electrical model
//!
//! Each channel is an H-bridge driven by PWM in slow-decay (drive/brake)
//! mode: during the off part of each PWM period both low-side switches
//! conduct, so the winding sees the battery for a fraction `duty` of the time
//! and a short otherwise. Averaged over a period (the PWM runs at tens of
//! kHz, far faster than anything modelled here) the winding sees
//!
//! ```text
//! V = duty * V_batt,   duty = throttle / 100   (signed: negative reverses)
//! ```
//!
//! Throttle 0 is therefore a brake (winding shorted), and current can flow
//! back into the supply when the wheel turns faster than the duty asks
//! (regenerative braking).
//!
//! The winding obeys `L di/dt = V - R i - ke * w_m`, where `w_m` is the motor
//! shaft speed. Over one integration step the shaft speed is held constant
//! and the equation is solved exactly:
//!
//! ```text
//! i(t + h) = i_ss + (i(t) - i_ss) * exp(-h R / L),   i_ss = (V - ke w_m) / R
//! ```
//!
//! which is stable for every step length (the electrical time constant,
//! `L / R` = 0.4 ms for the default motor, may be shorter than the step).
//!
//! # Mechanical model
//!
//! The motor shaft drives the wheel through a gearbox of ratio `N`
//! (`w_m = N * w_wheel`) and efficiency `eta`. The torque delivered at the
//! wheel is
//!
//! ```text
//! tau_wheel = eta * N * (kt * i - b * w_m - tau_c * sign(w_m))
//! ```
//!
//! with viscous friction `b` and Coulomb friction `tau_c` at the motor shaft
//! (together they stand for brush, bearing and gear-mesh losses). The rotor
//! inertia appears at the wheel as `N^2 * J_m`; the vehicle model adds it to
//! the rover's mass. Currents are signed with the direction of drive:
//! positive throttle drives the wheel forward and draws positive current.

/// Parameters of one DC gear motor.
///
/// All constants are at the motor shaft unless named otherwise; SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorParams {
    /// Winding resistance `R`, ohms.
    pub resistance_ohm: f64,
    /// Winding inductance `L`, henries.
    pub inductance_h: f64,
    /// Back-EMF constant `ke`, volts per rad/s of the motor shaft. In SI
    /// units it equals the torque constant `kt` in N·m/A, which the model
    /// uses for both.
    pub ke_v_s_per_rad: f64,
    /// Gear ratio `N` (motor turns per wheel turn).
    pub gear_ratio: f64,
    /// Gearbox efficiency `eta`, 0..=1, applied to the torque that reaches
    /// the wheel.
    pub gear_efficiency: f64,
    /// Rotor inertia `J_m`, kg·m².
    pub rotor_inertia_kg_m2: f64,
    /// Coulomb (constant) friction torque `tau_c` at the motor shaft, N·m.
    pub coulomb_friction_nm: f64,
    /// Viscous friction `b` at the motor shaft, N·m per rad/s.
    pub viscous_friction_nm_s: f64,
}

impl MotorParams {
    /// A "TT" yellow plastic gear motor (130-size can motor, 1:48 gearbox),
    /// the usual motor of small four-wheel rover kits.
    ///
    /// Derivation from the figures commonly published for it (rated 3-6 V;
    /// no-load 90 rpm at 3 V and 200 rpm at 6 V; about 150 mA no-load;
    /// stall torque 0.4 kg·cm at 3 V and 0.8 kg·cm at 6 V):
    ///
    /// - `ke`: the no-load speed grows by 110 rpm (11.5 rad/s at the wheel)
    ///   for 3 V, so `ke` is about 0.26 V·s/rad at the wheel, 0.26 / 48 =
    ///   5.42 mV·s/rad at the motor shaft.
    /// - `R` = 5 ohm: a stall current of 1.2 A at 6 V (1.48 A at 7.4 V),
    ///   typical of 130-size motors; it makes the no-load speed at 6 V
    ///   (6 V - 0.15 A * 5 ohm) / 0.26 = 20.2 rad/s = 193 rpm.
    /// - Friction: the 150 mA no-load current is split into 100 mA of
    ///   Coulomb friction (`tau_c` = 0.1 A * kt) and 50 mA of viscous
    ///   friction at the 6 V no-load shaft speed of about 970 rad/s.
    /// - `eta` = 0.28: the stall torque, 0.8 kg·cm = 0.078 N·m at 6 V, is
    ///   `eta * N * kt * (I_stall - 0.1 A)`, which gives 0.28 for a cheap
    ///   plastic spur-gear train under load.
    /// - `L` = 2 mH: usual for small ferrite can motors (electrical time
    ///   constant 0.4 ms).
    /// - `J_m` = 1.0e-7 kg·m²: a 130-size armature, about 8 g of copper and
    ///   iron within a 7.5 mm radius.
    pub const TT_GEAR_MOTOR: MotorParams = MotorParams {
        resistance_ohm: 5.0,
        inductance_h: 2.0e-3,
        ke_v_s_per_rad: 0.26 / 48.0,
        gear_ratio: 48.0,
        gear_efficiency: 0.28,
        rotor_inertia_kg_m2: 1.0e-7,
        coulomb_friction_nm: 0.10 * (0.26 / 48.0),
        viscous_friction_nm_s: 0.05 * (0.26 / 48.0) / 970.0,
    };

    /// Back-EMF / torque constant referred to the wheel, `N * ke`.
    #[must_use]
    pub fn wheel_ke(&self) -> f64 {
        self.gear_ratio * self.ke_v_s_per_rad
    }

    /// Current with the shaft held still at winding voltage `volts`.
    #[must_use]
    pub fn stall_current(&self, volts: f64) -> f64 {
        volts / self.resistance_ohm
    }

    /// Torque at a stalled wheel for winding voltage `volts` (>= 0), N·m.
    #[must_use]
    pub fn stall_torque(&self, volts: f64) -> f64 {
        let motor = self.ke_v_s_per_rad * self.stall_current(volts) - self.coulomb_friction_nm;
        self.gear_efficiency * self.gear_ratio * motor.max(0.0)
    }

    /// Wheel speed (rad/s) at which the motor, driven at `volts` (>= 0),
    /// balances an extra load torque `load_nm` at the wheel plus its own
    /// friction, in steady state. Solves
    /// `kt (V - ke w_m) / R = b w_m + tau_c + load / (eta N)` for `w_m`.
    #[must_use]
    pub fn steady_wheel_speed(&self, volts: f64, load_nm: f64) -> f64 {
        let k = self.ke_v_s_per_rad;
        let r = self.resistance_ohm;
        let tau_load =
            self.coulomb_friction_nm + load_nm / (self.gear_efficiency * self.gear_ratio);
        let w_m = (k * volts / r - tau_load) / (k * k / r + self.viscous_friction_nm_s);
        w_m.max(0.0) / self.gear_ratio
    }

    /// Speed-proportional retarding torque at the wheel per rad/s of wheel
    /// speed, from back-EMF and viscous friction together:
    /// `eta N^2 (kt ke / R + b)`.
    #[must_use]
    pub fn wheel_damping(&self) -> f64 {
        let k = self.ke_v_s_per_rad;
        self.gear_efficiency
            * self.gear_ratio
            * self.gear_ratio
            * (k * k / self.resistance_ohm + self.viscous_friction_nm_s)
    }
}

impl Default for MotorParams {
    fn default() -> MotorParams {
        MotorParams::TT_GEAR_MOTOR
    }
}

/// Average winding voltage of an H-bridge in slow-decay PWM at `throttle`
/// percent (clamped to -100..=100) from a supply of `battery_v` volts.
#[must_use]
pub fn bridge_voltage(throttle: i8, battery_v: f64) -> f64 {
    let duty = f64::from(throttle.clamp(-100, 100)) / 100.0;
    duty * battery_v
}

/// [`DcMotor::step_current`] and [`DcMotor::wheel_torque`] for one step
/// length and one wheel radius, with every constant folded in once: a step
/// of the plant is then a few multiplications and additions, no division.
///
/// The arithmetic is the same model written the other way round: the
/// current's exact decay towards its steady value as
/// `keep * i + (1 - keep) * steady`, and the torque over the wheel radius
/// as a force. Its results agree with the two methods to rounding, not to
/// the bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorStep {
    /// `exp(-h R / L)`: the share of the current that a step keeps.
    keep: f64,
    /// `(1 - keep) / R`: steady current per volt, times the share it fills.
    amps_per_volt: f64,
    /// Back-EMF current per m/s of ground speed, times the same share.
    back_amps: f64,
    /// Ground force per ampere of winding current, N/A.
    force_per_amp: f64,
    /// Viscous drag at the ground per m/s, N·s/m.
    drag: f64,
}

impl MotorStep {
    /// The folded constants of motor `p` on wheels of `wheel_radius_m`, for
    /// a step whose current decay is `decay` (`exp(-h R / L)`).
    #[must_use]
    pub fn new(p: &MotorParams, wheel_radius_m: f64, decay: f64) -> MotorStep {
        let fill = 1.0 - decay;
        let inv_radius = 1.0 / wheel_radius_m;
        let inv_res = 1.0 / p.resistance_ohm;
        let geared = p.gear_efficiency * p.gear_ratio;
        MotorStep {
            keep: decay,
            amps_per_volt: fill * inv_res,
            back_amps: fill * p.ke_v_s_per_rad * p.gear_ratio * inv_radius * inv_res,
            force_per_amp: geared * p.ke_v_s_per_rad * inv_radius,
            drag: geared * p.viscous_friction_nm_s * p.gear_ratio * inv_radius * inv_radius,
        }
    }

    /// What a bridge voltage contributes to the next current: computed
    /// once for as long as the throttle holds.
    #[must_use]
    pub fn drive(&self, volts: f64) -> f64 {
        self.amps_per_volt * volts
    }

    /// The step of a body driven by four such motors that share one
    /// current and one ground speed, whose speed changes by `dv4_per_n`
    /// times one motor's force in a step (four motors' force over its
    /// mass, times the step).
    #[must_use]
    pub fn four_wheels(&self, dv4_per_n: f64) -> FourWheels {
        FourWheels {
            glide: 1.0 - dv4_per_n * (self.force_per_amp * self.back_amps + self.drag),
            pull: dv4_per_n * self.force_per_amp * self.keep,
            push_per_drive: dv4_per_n * self.force_per_amp,
        }
    }
}

/// [`DcMotor::step_force`] of four motors in step, worked into the body's
/// speed: `v' = glide * v + pull * i + push` with `push` the drive's share
/// ([`FourWheels::push`]). The new speed depends on the old current and
/// speed alone, so a step is two short chains side by side, not one long
/// one. Same model, so the same results to rounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FourWheels {
    glide: f64,
    pull: f64,
    push_per_drive: f64,
}

impl FourWheels {
    /// What [`MotorStep::drive`]'s `drive` adds to the speed a step.
    #[must_use]
    pub fn push(&self, drive: f64) -> f64 {
        self.push_per_drive * drive
    }
}

/// The electrical and torque state of one motor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DcMotor {
    current_a: f64,
}

impl DcMotor {
    /// A motor at rest with no current.
    #[must_use]
    pub fn new() -> DcMotor {
        DcMotor { current_a: 0.0 }
    }

    /// Winding current, amperes, signed with the direction of drive.
    #[must_use]
    pub fn current(&self) -> f64 {
        self.current_a
    }

    /// Advances the winding current over one step with the wheel turning at
    /// `wheel_speed` rad/s. `decay` is `exp(-h R / L)` for step `h`
    /// (see [`MotorParams`]; the plant computes it once).
    pub fn step_current(&mut self, p: &MotorParams, volts: f64, wheel_speed: f64, decay: f64) {
        let w_m = p.gear_ratio * wheel_speed;
        let steady = (volts - p.ke_v_s_per_rad * w_m) / p.resistance_ohm;
        self.current_a = steady + (self.current_a - steady) * decay;
    }

    /// One step of [`MotorStep`] `c` with the wheel's ground speed at
    /// `ground_speed` m/s and `drive` from [`MotorStep::drive`]: advances
    /// the current and returns the force the wheel puts on the ground
    /// (current and viscous friction, no Coulomb part), newtons.
    #[inline(always)]
    pub fn step_force(&mut self, c: &MotorStep, drive: f64, ground_speed: f64) -> f64 {
        let i = (drive + c.keep * self.current_a) - c.back_amps * ground_speed;
        self.current_a = i;
        c.force_per_amp * i - c.drag * ground_speed
    }

    /// One step of four motors like this one, in step at ground speed
    /// `speed` ([`MotorStep::four_wheels`]): advances the current and
    /// returns the body's speed after the drive force (before Coulomb
    /// friction), m/s.
    #[inline(always)]
    pub fn step_four(
        &mut self,
        c: &MotorStep,
        w: &FourWheels,
        drive: f64,
        push: f64,
        speed: f64,
    ) -> f64 {
        let i = self.current_a;
        self.current_a = (drive + c.keep * i) - c.back_amps * speed;
        (w.glide * speed + w.pull * i) + push
    }

    /// Torque at the wheel from the current and viscous friction, without
    /// the Coulomb part (the vehicle model applies that as a bounded
    /// impulse so a stopped rover does not creep), N·m.
    #[must_use]
    pub fn wheel_torque(&self, p: &MotorParams, wheel_speed: f64) -> f64 {
        let w_m = p.gear_ratio * wheel_speed;
        p.gear_efficiency
            * p.gear_ratio
            * (p.ke_v_s_per_rad * self.current_a - p.viscous_friction_nm_s * w_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TT: MotorParams = MotorParams::TT_GEAR_MOTOR;

    #[test]
    fn tt_matches_its_published_figures() {
        // No-load speed at 6 V: about 200 rpm at the wheel.
        let rpm = TT.steady_wheel_speed(6.0, 0.0) * 60.0 / core::f64::consts::TAU;
        assert!((180.0..=210.0).contains(&rpm), "{rpm} rpm");
        // And about 90 rpm at 3 V.
        let rpm3 = TT.steady_wheel_speed(3.0, 0.0) * 60.0 / core::f64::consts::TAU;
        assert!((80.0..=100.0).contains(&rpm3), "{rpm3} rpm");
        // Stall torque 0.8 kg·cm at 6 V within 10 %.
        let kgcm = TT.stall_torque(6.0) / 9.806_65 * 100.0;
        assert!((kgcm - 0.8).abs() < 0.08, "{kgcm} kg·cm");
        // Stall current at the nominal 2S voltage exceeds the default CSA
        // full scale (0.825 A), as a stalled rover should show.
        assert!(TT.stall_current(7.4) > 0.825);
    }

    #[test]
    fn bridge_is_linear_in_throttle_and_clamped() {
        assert_eq!(bridge_voltage(0, 7.4), 0.0);
        assert!((bridge_voltage(50, 7.4) - 3.7).abs() < 1e-12);
        assert!((bridge_voltage(-100, 8.0) + 8.0).abs() < 1e-12);
        assert_eq!(bridge_voltage(127, 8.0), 8.0);
        assert_eq!(bridge_voltage(-128, 8.0), -8.0);
    }

    #[test]
    fn current_settles_to_ohms_law_when_stalled() {
        let mut m = DcMotor::new();
        let decay = (-1e-4 * TT.resistance_ohm / TT.inductance_h).exp();
        for _ in 0..100 {
            m.step_current(&TT, 7.4, 0.0, decay);
        }
        assert!((m.current() - 7.4 / 5.0).abs() < 1e-6);
        // Reverse drive: negative current.
        for _ in 0..100 {
            m.step_current(&TT, -3.7, 0.0, decay);
        }
        assert!((m.current() + 3.7 / 5.0).abs() < 1e-6);
    }

    #[test]
    fn exact_step_is_stable_for_long_steps() {
        let mut m = DcMotor::new();
        // A 10 ms step is 25 electrical time constants: still no overshoot.
        let decay = (-1e-2 * TT.resistance_ohm / TT.inductance_h).exp();
        m.step_current(&TT, 7.4, 0.0, decay);
        assert!(m.current() <= 7.4 / 5.0 + 1e-9);
        assert!(m.current() > 1.47);
    }

    #[test]
    fn folded_step_agrees_with_the_model_to_rounding() {
        let r = 0.033;
        for decay in [0.0, 0.286_504_796_860_190_1, 0.9] {
            let c = MotorStep::new(&TT, r, decay);
            for volts in [-7.4, -1.0, 0.0, 3.7, 7.4] {
                for speed in [-0.8, -0.01, 0.0, 0.2, 0.9] {
                    for i0 in [-1.5, 0.0, 0.3, 1.4] {
                        let mut slow = DcMotor { current_a: i0 };
                        let wheel = speed / r;
                        slow.step_current(&TT, volts, wheel, decay);
                        let force = slow.wheel_torque(&TT, wheel) / r;
                        let mut fast = DcMotor { current_a: i0 };
                        let f = fast.step_force(&c, c.drive(volts), speed);
                        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
                        assert!(
                            close(fast.current(), slow.current()),
                            "{volts} {speed} {i0}"
                        );
                        assert!(close(f, force), "{volts} {speed} {i0}: {f} {force}");
                    }
                }
            }
        }
    }

    #[test]
    fn four_in_step_agree_with_one_motor_to_rounding() {
        let r = 0.033;
        let dv4 = 4.0 * 5e-4 / 0.6;
        let c = MotorStep::new(&TT, r, 0.286_504_796_860_190_1);
        let four = c.four_wheels(dv4);
        for volts in [-7.4, 0.0, 3.7, 7.4] {
            for speed in [-0.8, -0.01, 0.2, 0.9] {
                for i0 in [-1.5, 0.0, 0.3, 1.4] {
                    let mut one = DcMotor { current_a: i0 };
                    let force = one.step_force(&c, c.drive(volts), speed);
                    let expected = speed + dv4 * force;
                    let mut fast = DcMotor { current_a: i0 };
                    let drive = c.drive(volts);
                    let v = fast.step_four(&c, &four, drive, four.push(drive), speed);
                    assert_eq!(fast.current().to_bits(), one.current().to_bits());
                    assert!(
                        (v - expected).abs() <= 1e-12,
                        "{volts} {speed} {i0}: {v} {expected}"
                    );
                }
            }
        }
    }

    #[test]
    fn back_emf_reduces_current_and_regenerates() {
        let mut m = DcMotor::new();
        let w_free = TT.steady_wheel_speed(3.7, 0.0);
        m.step_current(&TT, 3.7, w_free, 0.0);
        assert!(m.current() > 0.0 && m.current() < 0.2, "{}", m.current());
        // Turning faster than the drive asks: current reverses.
        m.step_current(&TT, 3.7, 2.0 * w_free, 0.0);
        assert!(m.current() < 0.0);
        assert!(m.wheel_torque(&TT, 2.0 * w_free) < 0.0);
    }
}
