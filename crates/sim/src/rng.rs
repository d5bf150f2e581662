//! Seeded random numbers for sensor noise and fault injection.
//!
//! Every source of randomness in the twin draws from its own [`SimRng`],
//! derived from the one user seed and a [`Stream`] name. Streams are
//! independent: reading the IMU more often does not change the TOF noise or
//! which bytes the fault injector corrupts, so a run stays reproducible even
//! when the firmware's sampling pattern changes in one place.
//!
//! ```
//! use roverhat_sim::rng::{SimRng, Stream};
//!
//! let mut a = SimRng::new(7, Stream::Imu);
//! let mut b = SimRng::new(7, Stream::Imu);
//! assert_eq!(a.uniform(), b.uniform());
//! assert_ne!(SimRng::new(7, Stream::Tof).uniform(), SimRng::new(7, Stream::Imu).uniform());
//! ```

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

/// The independent random streams of the twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Stream {
    /// IMU bias drawn once at power-up.
    ImuBias,
    /// IMU white noise, per sample.
    Imu,
    /// TOF ranging noise, per measurement.
    Tof,
    /// Current-sense ADC noise, per conversion.
    Adc,
    /// Fault injection on bytes from the host to the device.
    FaultToDevice,
    /// Fault injection on bytes from the device to the host.
    FaultToHost,
    /// Any other consumer, told apart by number.
    Other(u32),
}

impl Stream {
    fn id(self) -> u64 {
        match self {
            Stream::ImuBias => 1,
            Stream::Imu => 2,
            Stream::Tof => 3,
            Stream::Adc => 4,
            Stream::FaultToDevice => 5,
            Stream::FaultToHost => 6,
            Stream::Other(n) => 0x1_0000_0000 | u64::from(n),
        }
    }
}

/// SplitMix64 finaliser: spreads nearby seeds over the whole state space.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A small, fast, seeded generator (PCG 128/64 MCG) with the few
/// distributions the models need.
#[derive(Debug, Clone)]
pub struct SimRng {
    inner: Pcg64Mcg,
}

impl SimRng {
    /// The generator of `stream` under the user seed `seed`.
    #[must_use]
    pub fn new(seed: u64, stream: Stream) -> SimRng {
        SimRng {
            inner: Pcg64Mcg::seed_from_u64(mix(seed ^ mix(stream.id()))),
        }
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        self.inner.random::<f64>()
    }

    /// Uniform in `[-1, 1)`.
    pub fn symmetric(&mut self) -> f64 {
        2.0 * self.uniform() - 1.0
    }

    /// `true` with probability `p` (clamped to `[0, 1]`; NaN counts as 0).
    pub fn chance(&mut self, p: f64) -> bool {
        if p.is_nan() || p <= 0.0 {
            return false;
        }
        if p >= 1.0 {
            return true;
        }
        self.uniform() < p
    }

    /// A uniformly random byte.
    pub fn byte(&mut self) -> u8 {
        self.inner.random::<u8>()
    }

    /// A uniformly random integer in `0..n` (`0` when `n` is 0).
    pub fn below(&mut self, n: u32) -> u32 {
        if n == 0 {
            return 0;
        }
        self.inner.random_range(0..n)
    }

    /// A standard normal deviate (mean 0, standard deviation 1), by
    /// `rand_distr`'s ziggurat: most draws cost one 64-bit number and a
    /// table look-up, no logarithm or sine.
    pub fn gaussian(&mut self) -> f64 {
        StandardNormal.sample(&mut self.inner)
    }

    /// A normal deviate with standard deviation `sigma` (0 when `sigma` is
    /// 0, without drawing).
    pub fn normal(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            0.0
        } else {
            sigma * self.gaussian()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_sequence() {
        let mut a = SimRng::new(42, Stream::Adc);
        let mut b = SimRng::new(42, Stream::Adc);
        for _ in 0..100 {
            assert_eq!(a.gaussian().to_bits(), b.gaussian().to_bits());
            assert_eq!(a.byte(), b.byte());
        }
    }

    #[test]
    fn seeds_and_streams_differ() {
        let first = |seed, stream| SimRng::new(seed, stream).uniform();
        assert_ne!(first(1, Stream::Imu), first(2, Stream::Imu));
        assert_ne!(first(1, Stream::Imu), first(1, Stream::ImuBias));
        assert_ne!(first(0, Stream::Other(0)), first(0, Stream::Other(1)));
    }

    #[test]
    fn gaussian_moments() {
        let mut r = SimRng::new(3, Stream::Other(9));
        let n = 20_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.gaussian();
            sum += z;
            sq += z * z;
        }
        let mean = sum / f64::from(n);
        let var = sq / f64::from(n) - mean * mean;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
    }

    #[test]
    fn chance_edges() {
        let mut r = SimRng::new(0, Stream::Other(1));
        assert!((0..1000).all(|_| !r.chance(0.0)));
        assert!((0..1000).all(|_| r.chance(1.0)));
        assert!(!r.chance(f64::NAN));
        assert_eq!(r.below(0), 0);
        assert!((0..1000).all(|_| r.below(5) < 5));
    }
}
