//! The rover body: differential drive in a walled rectangular arena.
//!
//! # Frames
//!
//! The arena is the rectangle `0 <= x <= width`, `0 <= y <= height` (metres)
//! with walls on all four sides; `z` points up. A [`Pose`] is the position of
//! the rover's centre and its heading, the angle from the `+x` axis to the
//! rover's forward direction, counter-clockwise positive. The body frame has
//! `x` forward, `y` to the left and `z` up, so a positive yaw rate turns the
//! rover to the left (right-handed about `z`).
//!
//! # Drive
//!
//! Motors 1 and 3 drive the left wheels, motors 2 and 4 the right (D20).
//! The wheels do not slip along their rolling direction, so each side moves
//! at one speed, `v_l = v - w * track / 2` and `v_r = v + w * track / 2`,
//! where `v` is the forward speed and `w` the yaw rate. In the coordinates
//! `(v, w)` the kinetic energy is diagonal:
//!
//! ```text
//! T = 1/2 (m + 4 J_eq / r^2) v^2 + 1/2 (I_z + J_eq track^2 / r^2) w^2
//! J_eq = J_wheel + N^2 J_rotor            (per wheel, reflected rotor)
//! ```
//!
//! Wheel forces are `tau_wheel / r`; they push `v` by their sum and `w` by
//! `track / 2` times the right-minus-left difference. Coulomb friction (the
//! motors' own, rolling resistance of the tyres, and the sideways scrub of a
//! four-wheel skid-steer turning) is applied as a bounded impulse each step:
//! it can stop a side but never reverse it, so a rover at rest stays at rest
//! until the drive overcomes friction.
//!
//! # Walls
//!
//! The body is a rectangle. After each step the four corners must lie in
//! the arena; a step that would put one outside is cut back to the last
//! point that fits (by bisection) and the rover stops there, wheels held:
//! the motors then see a stalled shaft and draw stall current. Walls are
//! half-planes and the check is made at the end of every step, so nothing
//! can tunnel through one. The twin does not model sliding along a wall:
//! a rover touching a wall moves only in directions that take it away.

use crate::physics::motor::MotorParams;

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.806_65;

/// Position and heading of the rover in the arena.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Centre, metres from the left (`x = 0`) wall.
    pub x_m: f64,
    /// Centre, metres from the bottom (`y = 0`) wall.
    pub y_m: f64,
    /// Heading, radians counter-clockwise from `+x`, kept in `(-pi, pi]`.
    pub heading_rad: f64,
}

impl Pose {
    /// A pose from metres and a heading in degrees.
    #[must_use]
    pub fn new(x_m: f64, y_m: f64, heading_deg: f64) -> Pose {
        Pose {
            x_m,
            y_m,
            heading_rad: wrap_angle(heading_deg.to_radians()),
        }
    }

    /// Heading in degrees.
    #[must_use]
    pub fn heading_deg(&self) -> f64 {
        self.heading_rad.to_degrees()
    }

    /// The point `forward` metres ahead of and `left` metres to the left of
    /// the centre, in arena coordinates.
    #[must_use]
    pub fn body_point(&self, forward: f64, left: f64) -> (f64, f64) {
        let (s, c) = self.heading_rad.sin_cos();
        (
            self.x_m + forward * c - left * s,
            self.y_m + forward * s + left * c,
        )
    }
}

/// Wraps an angle to `(-pi, pi]`.
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    // Fast paths for the usual case of a small step past the boundary.
    if a > -PI && a <= PI {
        return a;
    }
    if a > PI && a <= 3.0 * PI {
        return a - TAU;
    }
    if a > -3.0 * PI && a <= -PI {
        return a + TAU;
    }
    if !a.is_finite() {
        return 0.0;
    }
    let mut r = a % TAU;
    if r <= -PI {
        r += TAU;
    } else if r > PI {
        r -= TAU;
    }
    r
}

/// The walled rectangle the rover drives in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arena {
    /// Extent along `x`, metres.
    pub width_m: f64,
    /// Extent along `y`, metres.
    pub height_m: f64,
}

impl Arena {
    /// The default arena: 3 m by 2 m.
    pub const DEFAULT: Arena = Arena {
        width_m: 3.0,
        height_m: 2.0,
    };

    /// Whether the point lies inside the arena (walls included).
    #[must_use]
    pub fn contains(&self, (x, y): (f64, f64)) -> bool {
        (0.0..=self.width_m).contains(&x) && (0.0..=self.height_m).contains(&y)
    }

    /// Distance from `(x, y)` along the direction `heading_rad` to the first
    /// wall, metres. A point outside the arena gives 0.
    #[must_use]
    pub fn ray_distance(&self, (x, y): (f64, f64), heading_rad: f64) -> f64 {
        if !self.contains((x, y)) {
            return 0.0;
        }
        let (dy, dx) = heading_rad.sin_cos();
        let along = |p: f64, d: f64, hi: f64| -> f64 {
            if d > 1e-12 {
                (hi - p) / d
            } else if d < -1e-12 {
                -p / d
            } else {
                f64::INFINITY
            }
        };
        along(x, dx, self.width_m).min(along(y, dy, self.height_m))
    }

    /// The pose in the middle of the arena, facing `+x`.
    #[must_use]
    pub fn centre(&self) -> Pose {
        Pose::new(self.width_m / 2.0, self.height_m / 2.0, 0.0)
    }
}

impl Default for Arena {
    fn default() -> Arena {
        Arena::DEFAULT
    }
}

/// Mass, geometry and resistances of the rover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Moment of inertia about the vertical axis through the centre, kg·m².
    pub yaw_inertia_kg_m2: f64,
    /// Wheel radius, metres.
    pub wheel_radius_m: f64,
    /// Inertia of one wheel about its axle, kg·m².
    pub wheel_inertia_kg_m2: f64,
    /// Distance between the left and right wheel contact lines, metres.
    pub track_m: f64,
    /// Body length (front to back, bumper to bumper), metres.
    pub length_m: f64,
    /// Body width (including the wheels), metres.
    pub width_m: f64,
    /// Rolling-resistance coefficient of the tyres (force / weight).
    pub rolling_resistance: f64,
    /// Coulomb torque resisting yaw, from the tyres scrubbing sideways when
    /// a four-wheel skid-steer turns, N·m.
    pub scrub_torque_nm: f64,
    /// Distance of the TOF sensor ahead of the centre, metres (it looks
    /// straight ahead from the front bumper).
    pub tof_offset_m: f64,
}

impl VehicleParams {
    /// A small four-wheel rover: Raspberry Pi with the HAT, four TT motors
    /// with 65 mm wheels, a 2S 18650 pack, on an acrylic chassis.
    ///
    /// - mass 0.9 kg: Pi 46 g, HAT 30 g, motors 4 x 31 g, wheels 4 x 27 g,
    ///   battery and holder 110 g, chassis, standoffs and wiring about 480 g;
    /// - 65 mm wheels (radius 32.5 mm), 27 g each: a rubber tyre on a
    ///   plastic hub, `J` about half of `m r^2`, 1.4e-5 kg·m²;
    /// - 0.2 m x 0.17 m footprint, 0.135 m track; the yaw inertia is that of
    ///   a uniform plate, `m (l^2 + w^2) / 12`, 5.2e-3 kg·m²;
    /// - rolling resistance 0.02 (rubber on a hard floor);
    /// - scrub torque 0.05 N·m: side friction `mu = 0.3` over a 0.12 m
    ///   wheelbase gives `mu m g wheelbase / 4` = 0.08 N·m on a hard
    ///   floor; a little less for the tyres' compliance.
    pub const SMALL_ROVER: VehicleParams = VehicleParams {
        mass_kg: 0.9,
        yaw_inertia_kg_m2: 0.9 * (0.2 * 0.2 + 0.17 * 0.17) / 12.0,
        wheel_radius_m: 0.0325,
        wheel_inertia_kg_m2: 1.4e-5,
        track_m: 0.135,
        length_m: 0.2,
        width_m: 0.17,
        rolling_resistance: 0.02,
        scrub_torque_nm: 0.05,
        tof_offset_m: 0.1,
    };

    /// The four body corners as (forward, left) offsets from the centre.
    #[must_use]
    pub fn corners(&self) -> [(f64, f64); 4] {
        let (a, b) = (self.length_m / 2.0, self.width_m / 2.0);
        [(a, b), (a, -b), (-a, -b), (-a, b)]
    }

    /// Radius of the circle around the centre that holds the whole body.
    #[must_use]
    pub fn bounding_radius(&self) -> f64 {
        (self.length_m * self.length_m + self.width_m * self.width_m).sqrt() / 2.0
    }

    /// Whether the whole body fits in `arena` at `pose`.
    #[must_use]
    pub fn fits(&self, arena: &Arena, pose: &Pose) -> bool {
        self.fits_within(arena, pose, self.bounding_radius())
    }

    /// [`VehicleParams::fits`] with the bounding radius computed once.
    pub(crate) fn fits_within(&self, arena: &Arena, pose: &Pose, r: f64) -> bool {
        self.fits_within_by(arena, pose, r, f64::sin_cos)
    }

    /// [`VehicleParams::fits_within`] taking `sin_cos` from the caller
    /// (the plant's memo of it).
    #[inline(always)]
    pub(crate) fn fits_within_by(
        &self,
        arena: &Arena,
        pose: &Pose,
        r: f64,
        sin_cos: impl FnOnce(f64) -> (f64, f64),
    ) -> bool {
        let (x, y) = (pose.x_m, pose.y_m);
        if x - r >= 0.0 && x + r <= arena.width_m && y - r >= 0.0 && y + r <= arena.height_m {
            return true;
        }
        // Near a wall: check the corners (one sin_cos for all four).
        let (s, c) = sin_cos(pose.heading_rad);
        self.corners()
            .iter()
            .all(|&(f, l)| arena.contains((x + f * c - l * s, y + f * s + l * c)))
    }

    /// Inertia of one wheel plus its motor's rotor seen at the wheel.
    #[must_use]
    pub fn wheel_equivalent_inertia(&self, motor: &MotorParams) -> f64 {
        self.wheel_inertia_kg_m2 + motor.gear_ratio * motor.gear_ratio * motor.rotor_inertia_kg_m2
    }

    /// Effective mass for straight-line motion, `m + 4 J_eq / r^2`, kg.
    #[must_use]
    pub fn linear_mass(&self, motor: &MotorParams) -> f64 {
        let r = self.wheel_radius_m;
        self.mass_kg + 4.0 * self.wheel_equivalent_inertia(motor) / (r * r)
    }

    /// Effective yaw inertia, `I_z + J_eq track^2 / r^2`, kg·m².
    #[must_use]
    pub fn yaw_mass(&self, motor: &MotorParams) -> f64 {
        let r = self.wheel_radius_m;
        self.yaw_inertia_kg_m2
            + self.wheel_equivalent_inertia(motor) * self.track_m * self.track_m / (r * r)
    }

    /// Coulomb force resisting one side's motion (two motors' friction and
    /// half the rolling resistance), newtons.
    #[must_use]
    pub fn side_coulomb_force(&self, motor: &MotorParams) -> f64 {
        let motors = 2.0 * motor.gear_efficiency * motor.gear_ratio * motor.coulomb_friction_nm
            / self.wheel_radius_m;
        motors + 0.5 * self.rolling_resistance * self.mass_kg * GRAVITY
    }
}

impl Default for VehicleParams {
    fn default() -> VehicleParams {
        VehicleParams::SMALL_ROVER
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
        assert_eq!(wrap_angle(f64::NAN), 0.0);
    }

    #[test]
    fn body_points_follow_heading() {
        let p = Pose::new(1.0, 1.0, 90.0);
        let (x, y) = p.body_point(0.5, 0.0);
        assert!((x - 1.0).abs() < 1e-12 && (y - 1.5).abs() < 1e-12);
        // Left of a rover facing +y is -x.
        let (x, y) = p.body_point(0.0, 0.25);
        assert!((x - 0.75).abs() < 1e-12 && (y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rays_hit_the_nearest_wall() {
        let a = Arena {
            width_m: 4.0,
            height_m: 2.0,
        };
        assert!((a.ray_distance((1.0, 1.0), 0.0) - 3.0).abs() < 1e-12);
        assert!((a.ray_distance((1.0, 1.0), PI) - 1.0).abs() < 1e-12);
        assert!((a.ray_distance((1.0, 1.0), PI / 2.0) - 1.0).abs() < 1e-12);
        // 45 degrees from (1, 1): hits the top wall after sqrt(2).
        let d = a.ray_distance((1.0, 1.0), PI / 4.0);
        assert!((d - 2f64.sqrt()).abs() < 1e-12, "{d}");
        assert_eq!(a.ray_distance((5.0, 1.0), 0.0), 0.0);
    }

    #[test]
    fn fits_checks_all_corners() {
        let v = VehicleParams::SMALL_ROVER;
        let a = Arena::DEFAULT;
        assert!(v.fits(&a, &a.centre()));
        assert!(v.fits(&a, &Pose::new(0.11, 1.0, 0.0)));
        assert!(!v.fits(&a, &Pose::new(0.09, 1.0, 0.0)));
        // Turned 90 degrees, the half-width is what counts along x.
        assert!(v.fits(&a, &Pose::new(0.09, 1.0, 90.0)));
    }
}
