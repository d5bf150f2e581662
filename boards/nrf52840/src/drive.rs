//! Throttle to H-bridge PWM, in slow-decay (drive/brake) mode.
//!
//! Each motor has a dual-input H-bridge (DRV8833, TB6612 in its IN/IN
//! mode, or one half of an L298-style driver with a PWM on each input).
//! Its two inputs take, in each PWM period:
//!
//! | throttle | IN1 | IN2 | winding |
//! |---|---|---|---|
//! | `t > 0` | high all period | high for `1 - t/100` of it | supply for `t/100`, shorted (brake) the rest |
//! | `t < 0` | high for `1 - |t|/100` | high all period | reversed supply for `|t|/100`, brake the rest |
//! | `0` | high | high | shorted: brake |
//!
//! so the winding's average voltage is `t/100` of the supply and throttle 0
//! brakes, the model the twin integrates (`roverhat-sim`'s `bridge_voltage`).
//! The PWM runs at [`PWM_HZ`], above hearing.

use roverhat_protocol::command::Throttle;

/// The PWM counter's clock, Hz (16 MHz, prescaler 1).
pub const PWM_CLOCK_HZ: u32 = 16_000_000;
/// PWM frequency, Hz.
pub const PWM_HZ: u32 = 20_000;
/// Counter top: ticks of one PWM period.
pub const TOP: u16 = 800;

const _: () = assert!(PWM_CLOCK_HZ / TOP as u32 == PWM_HZ);

/// How many ticks of each period the two inputs of one bridge are high.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BridgeDuty {
    /// Ticks IN1 is high (0..=[`TOP`]).
    pub in1: u16,
    /// Ticks IN2 is high (0..=[`TOP`]).
    pub in2: u16,
}

impl BridgeDuty {
    /// Both inputs high: the winding is shorted.
    pub const BRAKE: BridgeDuty = BridgeDuty { in1: TOP, in2: TOP };

    /// The duty of a bridge driven at `throttle`.
    #[must_use]
    pub fn for_throttle(throttle: Throttle) -> BridgeDuty {
        let t = throttle.get();
        // |t| <= 100, so the product is at most 80_000 and the quotient at
        // most TOP.
        let on = u16::try_from(u32::from(t.unsigned_abs()) * u32::from(TOP) / 100).unwrap_or(TOP);
        let off = TOP.saturating_sub(on);
        match t {
            0 => BridgeDuty::BRAKE,
            1.. => BridgeDuty { in1: TOP, in2: off },
            _ => BridgeDuty { in1: off, in2: TOP },
        }
    }

    /// The winding's average voltage as a fraction of the supply, signed
    /// (IN1 high and IN2 low drives forward).
    #[must_use]
    pub fn average(self) -> f32 {
        (f32::from(self.in1) - f32::from(self.in2)) / f32::from(TOP)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(v: i8) -> Throttle {
        Throttle::new(i64::from(v)).unwrap()
    }

    #[test]
    fn zero_brakes() {
        assert_eq!(BridgeDuty::for_throttle(t(0)), BridgeDuty::BRAKE);
        assert_eq!(BridgeDuty::BRAKE.average(), 0.0);
    }

    #[test]
    fn full_throttle_drives_all_period() {
        assert_eq!(
            BridgeDuty::for_throttle(t(100)),
            BridgeDuty { in1: TOP, in2: 0 }
        );
        assert_eq!(
            BridgeDuty::for_throttle(t(-100)),
            BridgeDuty { in1: 0, in2: TOP }
        );
    }

    #[test]
    fn average_voltage_is_the_throttle_fraction() {
        // The twin's bridge: V = throttle / 100 * V_batt.
        for v in -100..=100i8 {
            let d = BridgeDuty::for_throttle(t(v));
            assert!(d.in1 <= TOP && d.in2 <= TOP);
            // One input is always high: slow decay, never coasting.
            assert!(d.in1 == TOP || d.in2 == TOP, "{v}");
            assert!((d.average() - f32::from(v) / 100.0).abs() < 1e-6, "{v}");
        }
    }

    #[test]
    fn frequency() {
        assert_eq!(PWM_CLOCK_HZ / u32::from(TOP), 20_000);
    }
}
