//! Current sensing: shunt amplifiers into the SAADC, and the CSA gains.
//!
//! Each motor's supply runs through a 5 mΩ shunt read by a bidirectional
//! current-sense amplifier of gain 50 (INA181A2 or alike) whose reference
//! pin sits at half the supply, so the front end gives
//! [`FRONT_END_V_PER_A`] around that reference. The SAADC reads the
//! amplifier's output against its reference differentially (so the
//! reference's exact voltage drops out), with the internal 0.6 V
//! reference (so the supply's exact voltage drops out too).
//!
//! The guide's CSA gain (D16) picks the current range: code 0 ±6.6 A, 1
//! ±3.3 A, 2 ±1.65 A, 3 ±0.825 A. Here it picks the SAADC's programmable
//! gain ([`pga`]), the smallest input range that holds the code's full
//! scale, so a finer range is also a finer resolution. A sample is then
//! turned into the 12-bit code the firmware core expects for that gain
//! ([`core_code`]): mid-scale 2048 for 0 A and `3.3 V / 4096` per step at
//! the gain's volts per ampere (`roverhat_firmware::hal::code_to_amps`).

use roverhat_firmware::hal::{ADC_MAX, ADC_MID, ADC_VREF};
use roverhat_protocol::command::CsaGain;

/// Volts out of the shunt amplifier per ampere (5 mΩ × 50).
pub const FRONT_END_V_PER_A: f32 = 0.25;
/// The SAADC's internal reference, volts.
pub const SAADC_REF_V: f32 = 0.6;
/// Full scale of a 12-bit differential sample: results are in
/// `-2048..=2047`.
pub const SAADC_HALF: i16 = 2048;

/// The SAADC programmable gains this board uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pga {
    /// 1/3: ±1.8 V.
    Third,
    /// 1/2: ±1.2 V.
    Half,
    /// 1: ±0.6 V.
    One,
    /// 2: ±0.3 V.
    Two,
}

impl Pga {
    /// The gain as a number.
    #[must_use]
    pub fn value(self) -> f32 {
        match self {
            Pga::Third => 1.0 / 3.0,
            Pga::Half => 0.5,
            Pga::One => 1.0,
            Pga::Two => 2.0,
        }
    }

    /// The differential input at full scale, volts.
    #[must_use]
    pub fn range_v(self) -> f32 {
        SAADC_REF_V / self.value()
    }
}

/// The SAADC gain for CSA gain `gain`: the smallest range that holds the
/// gain's full-scale current.
#[must_use]
pub fn pga(gain: CsaGain) -> Pga {
    match gain {
        CsaGain::G0_25 => Pga::Third,
        CsaGain::G0_5 => Pga::Half,
        CsaGain::G1 => Pga::One,
        CsaGain::G2 => Pga::Two,
    }
}

/// Amperes measured by a differential SAADC sample at the gain for `gain`.
#[must_use]
pub fn sample_amps(sample: i16, gain: CsaGain) -> f32 {
    let volts = f32::from(sample) / f32::from(SAADC_HALF) * pga(gain).range_v();
    volts / FRONT_END_V_PER_A
}

/// The core's 12-bit code for a differential SAADC `sample` taken at the
/// gain for `gain`: nearest code, saturating at 0 and 4095.
#[must_use]
pub fn core_code(sample: i16, gain: CsaGain) -> u16 {
    let amps = sample_amps(sample, gain);
    let code = f32::from(ADC_MID) + amps * gain.volts_per_amp() * 4096.0 / ADC_VREF;
    let code = code.clamp(0.0, f32::from(ADC_MAX));
    // In 0..=4095 after the clamp.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let c = (code + 0.5) as u16;
    c.min(ADC_MAX)
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_firmware::hal::code_to_amps;

    #[test]
    fn every_range_holds_its_full_scale() {
        let mut last = f32::INFINITY;
        for gain in CsaGain::ALL {
            let fs_v = gain.full_scale_amps() * FRONT_END_V_PER_A;
            let range = pga(gain).range_v();
            assert!(range >= fs_v, "{gain:?}: {range} V < {fs_v} V");
            // Not more than twice the need: the finest PGA that fits.
            assert!(range < 2.2 * fs_v, "{gain:?}");
            assert!(range <= last);
            last = range;
        }
    }

    #[test]
    fn zero_current_is_mid_scale() {
        for gain in CsaGain::ALL {
            assert_eq!(core_code(0, gain), ADC_MID);
        }
    }

    #[test]
    fn the_core_reads_the_measured_current() {
        for gain in CsaGain::ALL {
            let fs = gain.full_scale_amps();
            // One core step, in amperes, bounds the rounding.
            let step = ADC_VREF / 4096.0 / gain.volts_per_amp();
            for amps in [-fs, -0.5 * fs, -0.1, 0.0, 0.01, 0.3 * fs, 0.99 * fs] {
                let volts = amps * FRONT_END_V_PER_A;
                let s = (volts / pga(gain).range_v() * 2048.0).round() as i16;
                let measured = sample_amps(s, gain);
                let back = code_to_amps(core_code(s, gain), gain);
                assert!(
                    (back - measured).abs() <= step,
                    "{gain:?} {amps}: {back} vs {measured}"
                );
                assert!(
                    (measured - amps).abs() < 0.01 * fs + 0.002,
                    "{gain:?} {amps}"
                );
            }
        }
    }

    #[test]
    fn beyond_full_scale_saturates_as_d16_clamps() {
        for gain in CsaGain::ALL {
            assert_eq!(core_code(2047, gain), ADC_MAX, "{gain:?}");
            assert_eq!(core_code(-2048, gain), 0, "{gain:?}");
            let top = code_to_amps(core_code(2047, gain), gain);
            assert!(top > 0.999 * gain.full_scale_amps(), "{gain:?}");
        }
    }

    #[test]
    fn worked_example() {
        // 0.5 A at code 3 (2 V/A): the front end gives 0.125 V, which at
        // PGA 2 (±0.3 V) is 853 of 2048; the core wants 2048 + 0.5 * 2 *
        // 4096 / 3.3 = 3289.
        assert_eq!(pga(CsaGain::G2), Pga::Two);
        assert_eq!(core_code(853, CsaGain::G2), 3289);
    }
}
