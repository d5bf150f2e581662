//! A one-entry memo of `sin_cos`, which the plant asks for the same angle
//! step after step whenever the rover does not turn (driving straight, at
//! rest, pushing a wall): the heading does not change, so neither does its
//! sine. Same argument, same bits: the memo changes no result.

/// The last argument of `sin_cos` (by its bits) and the answer.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SinCosMemo {
    bits: u64,
    sin_cos: (f64, f64),
}

impl SinCosMemo {
    pub(crate) fn new() -> SinCosMemo {
        SinCosMemo {
            bits: 0.0_f64.to_bits(),
            sin_cos: 0.0_f64.sin_cos(),
        }
    }

    /// `x.sin_cos()`, computed only when `x` differs from the last one.
    #[inline]
    pub(crate) fn sin_cos(&mut self, x: f64) -> (f64, f64) {
        if x.to_bits() != self.bits {
            self.bits = x.to_bits();
            self.sin_cos = x.sin_cos();
        }
        self.sin_cos
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_bits_as_sin_cos() {
        let mut m = SinCosMemo::new();
        for x in [
            0.0,
            -0.0,
            1.0,
            1.0,
            -2.5,
            f64::NAN,
            3.0,
            3.0,
            0.0,
            f64::INFINITY,
        ] {
            let (s, c) = m.sin_cos(x);
            let (s2, c2) = x.sin_cos();
            assert_eq!(
                (s.to_bits(), c.to_bits()),
                (s2.to_bits(), c2.to_bits()),
                "{x}"
            );
        }
    }
}
