//! The RoverHatGen2 firmware core (in progress).
#![no_std]
#![forbid(unsafe_code)]
