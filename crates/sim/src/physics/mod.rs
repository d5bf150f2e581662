//! Physics of the twin: what the firmware's hardware would feel and measure.
//!
//! - [`motor`]: brushed DC gear motors behind slow-decay PWM H-bridges.
//! - [`vehicle`]: differential drive of a four-wheel rover in a walled
//!   rectangular arena.
//! - [`sensors`]: LSM6DSOX IMU, VL53L1-class TOF, current-sense ADC.
//! - [`plant`]: [`Plant`], which steps all of it on a fixed integration step
//!   and answers the sensor reads.
//!
//! Everything is deterministic: the dynamics have no randomness at all, and
//! sensor noise comes from streams seeded by [`PlantConfig::seed`].

pub mod motor;
pub mod plant;
pub mod sensors;
mod trig;
pub mod vehicle;

pub use motor::MotorParams;
pub use plant::{Plant, PlantConfig, PlantError, Side, MOTOR_SIDE};
pub use sensors::{ImuParams, ImuRaw, ImuTruth, TofParams};
pub use vehicle::{Arena, Pose, VehicleParams};
