//! The pure parts of the nRF52840 image: what can be checked on a host.
//!
//! - [`board`]: the pin map, one list the image and the tests share.
//! - [`drive`]: throttle to H-bridge PWM (slow decay, drive/brake).
//! - [`sense`]: shunt amplifier and SAADC to the core's current code (D16).
//! - [`lsm6dsox`]: the IMU's register driver (D17 ranges).
//! - [`store`]: the write-back settings image on flash (D18).
//!
//! The image itself (`main.rs`, embassy on the chip) is built only for
//! `thumbv7em-none-eabihf`; this library also builds for the host, where
//! `cargo test --target x86_64-unknown-linux-gnu --lib` runs its tests.
#![no_std]

#[cfg(test)]
extern crate std;

pub mod board;
pub mod drive;
pub mod lsm6dsox;
pub mod sense;
pub mod store;
