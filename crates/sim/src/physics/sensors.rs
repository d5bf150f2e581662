//! Sensor models: LSM6DSOX IMU, VL53L1-class TOF ranger, current-sense ADC.
//!
//! Each model turns the true physical quantity into what the firmware would
//! read from the part, with the part's scale, saturation, bias and noise.
//! Noise comes from a seeded [`SimRng`], one stream per sensor.

use roverhat_protocol::command::CsaGain;
use roverhat_protocol::units;

use crate::physics::vehicle::GRAVITY;
use crate::rng::{SimRng, Stream};

/// One raw IMU sample, as the LSM6DSOX output registers hold it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ImuRaw {
    /// Accelerometer X, Y, Z at +/-8 g (0.244 mg per LSB, D17).
    pub accel: [i16; 3],
    /// Gyroscope X, Y, Z at +/-500 dps (17.5 mdps per LSB, D17).
    pub gyro: [i16; 3],
}

/// What the IMU would measure without bias or noise, in the body frame
/// (`x` forward, `y` left, `z` up).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuTruth {
    /// Specific force (acceleration minus gravity), m/s². At rest it is
    /// `[0, 0, +g]`: the accelerometer feels the floor pushing up.
    pub specific_force: [f64; 3],
    /// Angular rate, rad/s, counter-clockwise positive about each axis.
    pub angular_rate: [f64; 3],
}

impl ImuTruth {
    /// The reading of a level rover at rest.
    pub const AT_REST: ImuTruth = ImuTruth {
        specific_force: [0.0, 0.0, GRAVITY],
        angular_rate: [0.0; 3],
    };
}

/// Bias and noise of the IMU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuParams {
    /// Each accelerometer axis gets a constant bias drawn uniformly in
    /// `+/-` this, at power-up, mg.
    pub accel_bias_max_mg: f64,
    /// Each gyroscope axis gets a constant bias drawn uniformly in `+/-`
    /// this, mdps.
    pub gyro_bias_max_mdps: f64,
    /// Accelerometer white noise per sample (standard deviation), mg.
    pub accel_noise_mg: f64,
    /// Gyroscope white noise per sample (standard deviation), mdps.
    pub gyro_noise_mdps: f64,
}

impl ImuParams {
    /// Figures in line with the LSM6DSOX datasheet: noise densities of
    /// about 70 ug/sqrt(Hz) and 3.8 mdps/sqrt(Hz) over the 52 Hz bandwidth
    /// of a 104 Hz output rate give 0.5 mg and 27 mdps RMS; the biases are
    /// a part after board-level trimming (the datasheet's untrimmed typicals
    /// are +/-20 mg and +/-1 dps).
    pub const LSM6DSOX: ImuParams = ImuParams {
        accel_bias_max_mg: 10.0,
        gyro_bias_max_mdps: 500.0,
        accel_noise_mg: 0.6,
        gyro_noise_mdps: 30.0,
    };

    /// No bias and no noise: the raw values are the truth, rounded.
    pub const IDEAL: ImuParams = ImuParams {
        accel_bias_max_mg: 0.0,
        gyro_bias_max_mdps: 0.0,
        accel_noise_mg: 0.0,
        gyro_noise_mdps: 0.0,
    };
}

impl Default for ImuParams {
    fn default() -> ImuParams {
        ImuParams::LSM6DSOX
    }
}

/// The LSM6DSOX model: scale, saturation, per-unit bias, white noise.
#[derive(Debug, Clone)]
pub struct Imu {
    params: ImuParams,
    accel_bias_mg: [f64; 3],
    gyro_bias_mdps: [f64; 3],
    rng: SimRng,
}

impl Imu {
    /// A part with biases drawn from `seed` (so the same seed gives the same
    /// unit).
    #[must_use]
    pub fn new(params: ImuParams, seed: u64) -> Imu {
        let mut b = SimRng::new(seed, Stream::ImuBias);
        let accel_bias_mg = [(); 3].map(|()| b.symmetric() * params.accel_bias_max_mg);
        let gyro_bias_mdps = [(); 3].map(|()| b.symmetric() * params.gyro_bias_max_mdps);
        Imu {
            params,
            accel_bias_mg,
            gyro_bias_mdps,
            rng: SimRng::new(seed, Stream::Imu),
        }
    }

    /// This unit's accelerometer bias, mg.
    #[must_use]
    pub fn accel_bias_mg(&self) -> [f64; 3] {
        self.accel_bias_mg
    }

    /// This unit's gyroscope bias, mdps.
    #[must_use]
    pub fn gyro_bias_mdps(&self) -> [f64; 3] {
        self.gyro_bias_mdps
    }

    /// One sample of `truth`, with bias and fresh noise, in raw counts
    /// (saturating at full scale).
    pub fn sample(&mut self, truth: &ImuTruth) -> ImuRaw {
        let mut raw = ImuRaw::default();
        for ((out, &f), bias) in raw
            .accel
            .iter_mut()
            .zip(&truth.specific_force)
            .zip(self.accel_bias_mg)
        {
            let mg = f / GRAVITY * 1000.0 + bias + self.rng.normal(self.params.accel_noise_mg);
            // Narrowing to f32 loses nothing at a resolution of 0.244 mg.
            #[allow(clippy::cast_possible_truncation)]
            let mg = mg as f32;
            *out = units::accel_raw_from_mg(mg);
        }
        for ((out, &w), bias) in raw
            .gyro
            .iter_mut()
            .zip(&truth.angular_rate)
            .zip(self.gyro_bias_mdps)
        {
            let mdps =
                w.to_degrees() * 1000.0 + bias + self.rng.normal(self.params.gyro_noise_mdps);
            #[allow(clippy::cast_possible_truncation)]
            let mdps = mdps as f32;
            *out = units::gyro_raw_from_mdps(mdps);
        }
        raw
    }
}

/// Range, out-of-range value and noise of the TOF sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TofParams {
    /// Longest distance the sensor measures, mm.
    pub max_range_mm: u16,
    /// What a measurement reads when the nearest wall is beyond
    /// `max_range_mm` (or the measurement lands past it).
    pub out_of_range_mm: u16,
    /// Noise standard deviation at zero distance, mm.
    pub noise_floor_mm: f64,
    /// Extra noise standard deviation per mm of distance.
    pub noise_per_mm: f64,
}

impl TofParams {
    /// A VL53L1X in long-distance mode: 4 m reach, a few mm of noise that
    /// grows with distance. Beyond its reach it reads its maximum, 4000 mm,
    /// so a host can treat ">= 4000" as "nothing in range". The smallest
    /// reading is 1 mm: 0 stays free to mean "no TOF" (D14).
    pub const VL53L1X: TofParams = TofParams {
        max_range_mm: 4000,
        out_of_range_mm: 4000,
        noise_floor_mm: 2.0,
        noise_per_mm: 0.003,
    };

    /// No noise: readings are the true distance, rounded.
    pub const IDEAL: TofParams = TofParams {
        noise_floor_mm: 0.0,
        noise_per_mm: 0.0,
        ..TofParams::VL53L1X
    };
}

impl Default for TofParams {
    fn default() -> TofParams {
        TofParams::VL53L1X
    }
}

/// The TOF ranger model.
#[derive(Debug, Clone)]
pub struct Tof {
    params: TofParams,
    rng: SimRng,
}

impl Tof {
    /// A sensor whose noise follows `seed`.
    #[must_use]
    pub fn new(params: TofParams, seed: u64) -> Tof {
        Tof {
            params,
            rng: SimRng::new(seed, Stream::Tof),
        }
    }

    /// One measurement of a true distance of `metres`, in mm.
    pub fn measure(&mut self, metres: f64) -> u16 {
        let p = &self.params;
        let mm = metres * 1000.0;
        if !mm.is_finite() || mm > f64::from(p.max_range_mm) {
            return p.out_of_range_mm;
        }
        let sigma = p.noise_floor_mm + p.noise_per_mm * mm.max(0.0);
        let noisy = (mm + self.rng.normal(sigma)).round();
        if noisy > f64::from(p.max_range_mm) {
            return p.out_of_range_mm;
        }
        // Clamped to 1..=max_range_mm, so the cast is exact.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let v = noisy.max(1.0) as u16;
        v
    }
}

/// ADC reference voltage of the current-sense chain, volts.
pub const ADC_VREF: f64 = 3.3;
/// Amplifier output at zero current (mid-rail), volts.
pub const ADC_ZERO_V: f64 = 1.65;
/// Largest 12-bit ADC code.
pub const ADC_MAX: u16 = 4095;

/// The ADC code for `amps` at `gain`, without noise:
/// `clamp(round((1.65 V + I * gain) / 3.3 V * 4096), 0, 4095)`. It
/// saturates at the gain's full scale (D16): 2 V/A reaches the rails at
/// +/-0.825 A.
#[must_use]
pub fn ideal_adc_code(amps: f64, gain: CsaGain) -> u16 {
    code_from_volts(ADC_ZERO_V + amps * f64::from(gain.volts_per_amp()))
}

fn code_from_volts(v: f64) -> u16 {
    let code = v / ADC_VREF * 4096.0;
    if code.is_nan() {
        return 2048;
    }
    // Rounding (half away from zero) then clamping to 0..=4095 is clamping
    // then rounding: the bounds are whole numbers. In that range the
    // rounding is the truncation plus one when the fraction (exact) is a
    // half or more, without a call to `round`.
    let code = code.clamp(0.0, f64::from(ADC_MAX));
    // In 0..=4095, so the cast truncates exactly.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let whole = code as u16;
    if code - f64::from(whole) >= 0.5 {
        whole.saturating_add(1)
    } else {
        whole
    }
}

/// The current an ADC code stands for at `gain`, amperes (the inverse of
/// [`ideal_adc_code`], without the firmware's clamping).
#[must_use]
pub fn amps_from_adc_code(code: u16, gain: CsaGain) -> f64 {
    (f64::from(code) / 4096.0 * ADC_VREF - ADC_ZERO_V) / f64::from(gain.volts_per_amp())
}

/// The four current-sense channels: amplifier gains and a noisy ADC.
#[derive(Debug, Clone)]
pub struct CurrentSense {
    gains: [CsaGain; 4],
    noise_codes: f64,
    rng: SimRng,
}

impl CurrentSense {
    /// Default noise: one ADC code (0.8 mV) standard deviation, what a
    /// 12-bit SAR converter on a busy board shows.
    pub const DEFAULT_NOISE_CODES: f64 = 1.0;

    /// Channels at the default gain (code 3, D16) with noise of
    /// `noise_codes` standard deviation, seeded.
    #[must_use]
    pub fn new(noise_codes: f64, seed: u64) -> CurrentSense {
        CurrentSense {
            gains: [CsaGain::default(); 4],
            noise_codes,
            rng: SimRng::new(seed, Stream::Adc),
        }
    }

    /// Sets channel `index`'s (0..=3) gain; other indices are ignored.
    pub fn set_gain(&mut self, index: usize, gain: CsaGain) {
        if let Some(g) = self.gains.get_mut(index) {
            *g = gain;
        }
    }

    /// Channel `index`'s gain (the default for an index out of range).
    #[must_use]
    pub fn gain(&self, index: usize) -> CsaGain {
        self.gains.get(index).copied().unwrap_or_default()
    }

    /// One conversion of `amps` at `gain`, with noise.
    pub fn convert(&mut self, amps: f64, gain: CsaGain) -> u16 {
        let volts = ADC_ZERO_V
            + amps * f64::from(gain.volts_per_amp())
            + self.rng.normal(self.noise_codes) * ADC_VREF / 4096.0;
        code_from_volts(volts)
    }

    /// One conversion of channel `index` carrying `amps`, at its set gain.
    pub fn read(&mut self, index: usize, amps: f64) -> u16 {
        let g = self.gain(index);
        self.convert(amps, g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_imu_at_rest_reads_one_g_on_z() {
        let mut imu = Imu::new(ImuParams::IDEAL, 0);
        let raw = imu.sample(&ImuTruth::AT_REST);
        assert_eq!(raw.accel, [0, 0, 4098]);
        assert_eq!(raw.gyro, [0, 0, 0]);
    }

    #[test]
    fn imu_scale_and_saturation() {
        let mut imu = Imu::new(ImuParams::IDEAL, 0);
        let t = ImuTruth {
            specific_force: [GRAVITY * 0.5, -GRAVITY * 20.0, GRAVITY],
            angular_rate: [0.0, 0.0, 90f64.to_radians()],
        };
        let raw = imu.sample(&t);
        assert_eq!(raw.accel[0], 2049); // 500 mg / 0.244
        assert_eq!(raw.accel[1], i16::MIN); // beyond -8 g
        assert_eq!(raw.gyro[2], 5143); // 90 dps / 17.5 mdps
        let back = units::gyro_mdps(raw.gyro[2]);
        assert!((back - 90_000.0).abs() < 17.5);
    }

    #[test]
    fn imu_bias_and_noise_follow_the_seed() {
        let mut a = Imu::new(ImuParams::LSM6DSOX, 5);
        let mut b = Imu::new(ImuParams::LSM6DSOX, 5);
        let c = Imu::new(ImuParams::LSM6DSOX, 6);
        assert_eq!(a.gyro_bias_mdps(), b.gyro_bias_mdps());
        assert_ne!(a.gyro_bias_mdps(), c.gyro_bias_mdps());
        for _ in 0..10 {
            assert_eq!(a.sample(&ImuTruth::AT_REST), b.sample(&ImuTruth::AT_REST));
        }
        for bias in a.accel_bias_mg() {
            assert!(bias.abs() <= 10.0);
        }
    }

    #[test]
    fn tof_range_limits() {
        let mut t = Tof::new(TofParams::IDEAL, 0);
        assert_eq!(t.measure(1.2345), 1235);
        assert_eq!(t.measure(4.0), 4000);
        assert_eq!(t.measure(4.2), 4000);
        assert_eq!(t.measure(f64::INFINITY), 4000);
        assert_eq!(t.measure(0.0), 1);
        assert_eq!(t.measure(-1.0), 1);
    }

    #[test]
    fn tof_noise_is_small_and_centred() {
        let mut t = Tof::new(TofParams::VL53L1X, 11);
        let n = 2000;
        let sum: f64 = (0..n).map(|_| f64::from(t.measure(1.0))).sum();
        let mean = sum / f64::from(n);
        assert!((mean - 1000.0).abs() < 0.5, "{mean}");
    }

    #[test]
    fn adc_code_model_and_full_scale() {
        // Zero current sits mid-scale.
        assert_eq!(ideal_adc_code(0.0, CsaGain::G2), 2048);
        // 0.5 A at 1 V/A: (1.65 + 0.5) / 3.3 * 4096 = 2668.6.
        assert_eq!(ideal_adc_code(0.5, CsaGain::G1), 2669);
        // D16 full scales: each gain reaches the rails at its full scale.
        for g in CsaGain::ALL {
            let fs = f64::from(g.full_scale_amps());
            assert_eq!(ideal_adc_code(fs, g), ADC_MAX, "{g:?}");
            assert_eq!(ideal_adc_code(-fs, g), 0, "{g:?}");
            assert_eq!(ideal_adc_code(2.0 * fs, g), ADC_MAX);
            assert!(ideal_adc_code(0.9 * fs, g) < ADC_MAX);
            let back = amps_from_adc_code(ideal_adc_code(0.5 * fs, g), g);
            assert!((back - 0.5 * fs).abs() < f64::from(g.full_scale_amps()) / 2000.0);
        }
        assert_eq!(ideal_adc_code(f64::NAN, CsaGain::G2), 2048);
    }

    #[test]
    fn adc_code_rounds_as_round_then_clamp() {
        let reference = |v: f64| {
            let code = (v / ADC_VREF * 4096.0).round();
            if code.is_nan() {
                return 2048;
            }
            code.clamp(0.0, f64::from(ADC_MAX)) as u16
        };
        let mut values = vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            -1e-300,
            1e300,
        ];
        // Every half code, its neighbours, and points between.
        for k in -20..=8210 {
            let v = f64::from(k) * 0.5 * ADC_VREF / 4096.0;
            values.extend([v, v.next_up(), v.next_down(), v + 1e-7, v - 1e-7]);
        }
        let mut rng = crate::rng::SimRng::new(5, crate::rng::Stream::Other(77));
        values.extend((0..20_000).map(|_| rng.symmetric() * 4.0));
        for v in values {
            assert_eq!(code_from_volts(v), reference(v), "{v:e}");
        }
    }

    #[test]
    fn adc_noise_is_a_code_or_so() {
        let mut cs = CurrentSense::new(CurrentSense::DEFAULT_NOISE_CODES, 1);
        let codes: Vec<u16> = (0..1000).map(|_| cs.read(0, 0.2)).collect();
        let ideal = i32::from(ideal_adc_code(0.2, CsaGain::G2));
        assert!(codes.iter().all(|&c| (i32::from(c) - ideal).abs() <= 6));
        assert!(codes.iter().any(|&c| i32::from(c) != ideal));
        // Saturated readings stay pinned despite the noise.
        assert!((0..100).all(|_| cs.read(1, 3.0) == ADC_MAX));
        cs.set_gain(2, CsaGain::G0_25);
        assert_eq!(cs.gain(2), CsaGain::G0_25);
        assert!(cs.read(2, 3.0) < ADC_MAX);
        cs.set_gain(9, CsaGain::G0_25);
        assert_eq!(cs.gain(9), CsaGain::G2);
    }
}
