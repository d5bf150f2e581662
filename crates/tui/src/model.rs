//! What the dashboard displays, as the caller hands it over.
//!
//! Values arrive already in engineering units: the caller converts raw
//! sensor values (for example with [`Sample::from_sensors`], which applies
//! D17). The [`History`] keeps the last [`WINDOW`] of samples for the
//! rolling charts and never grows past [`MAX_SAMPLES`].

use std::collections::VecDeque;
use std::time::Duration;

use roverhat_protocol::command::{CsaGain, Throttle};
use roverhat_protocol::frame::SensorBlock;
use roverhat_protocol::units;

/// How far back the charts reach.
pub const WINDOW: Duration = Duration::from_secs(30);

/// The most samples the history keeps (30 s at about 270 samples a second,
/// well above the 174.5 commands a second a 115200-baud link carries, D23).
pub const MAX_SAMPLES: usize = 8192;

/// One set of sensor readings with the state they were taken in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Acceleration X, Y, Z in g.
    pub accel_g: [f32; 3],
    /// Angular rate X, Y, Z in degrees per second.
    pub gyro_dps: [f32; 3],
    /// TOF distance in millimetres; `None` while the MODI peripheral (which
    /// carries the sensor) is off (D14).
    pub tof_mm: Option<u16>,
    /// Motor 1..=4 currents in amperes, signed with the drive direction.
    pub current_a: [f32; 4],
    /// The CSA gain of each channel, which sets its full scale (D16).
    pub csa_gains: [CsaGain; 4],
    /// The throttle last commanded to each motor.
    pub throttle: [Throttle; 4],
}

impl Default for Sample {
    fn default() -> Self {
        Sample {
            accel_g: [0.0; 3],
            gyro_dps: [0.0; 3],
            tof_mm: None,
            current_a: [0.0; 4],
            csa_gains: [CsaGain::default(); 4],
            throttle: [Throttle::ZERO; 4],
        }
    }
}

impl Sample {
    /// A sample from a response frame's sensor block, converted per D17.
    ///
    /// A TOF distance of zero reads as `None` (MODI off, D14).
    ///
    /// ```
    /// use roverhat_protocol::command::{CsaGain, Throttle};
    /// use roverhat_protocol::frame::SensorBlock;
    /// use roverhat_tui::Sample;
    ///
    /// let block = SensorBlock { accel: [0, 0, 4098], gyro: [1000, 0, 0], tof_mm: 0, currents: [0.5; 4] };
    /// let s = Sample::from_sensors(&block, [CsaGain::G2; 4], [Throttle::ZERO; 4]);
    /// assert!((s.accel_g[2] - 1.0).abs() < 1e-3);
    /// assert_eq!(s.gyro_dps[0], 17.5);
    /// assert_eq!(s.tof_mm, None);
    /// ```
    #[must_use]
    pub fn from_sensors(
        block: &SensorBlock,
        csa_gains: [CsaGain; 4],
        throttle: [Throttle; 4],
    ) -> Sample {
        Sample {
            accel_g: block.accel.map(|raw| units::accel_mg(raw) / 1000.0),
            gyro_dps: block.gyro.map(|raw| units::gyro_mdps(raw) / 1000.0),
            tof_mm: (block.tof_mm != 0).then_some(block.tof_mm),
            current_a: block.currents,
            csa_gains,
            throttle,
        }
    }

    /// The full scale of each channel in amperes.
    #[must_use]
    pub fn full_scale_a(&self) -> [f32; 4] {
        self.csa_gains.map(CsaGain::full_scale_amps)
    }
}

/// How the link to the board is doing, as the caller measures it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkHealth {
    /// Commands answered per second, recently.
    pub commands_per_sec: f64,
    /// Median round-trip time of a command, if any was measured.
    pub latency_p50: Option<Duration>,
    /// 99th-percentile round-trip time.
    pub latency_p99: Option<Duration>,
    /// Commands that got no response in time.
    pub timeouts: u64,
    /// Response frames dropped for a bad CRC (D3).
    pub crc_drops: u64,
    /// Device resets seen (D10, D12).
    pub resets: u64,
}

/// The BLE role the board booted in (D19), as the firmware defines it.
pub use roverhat_protocol::ble::Role;

/// The colour of one RGB LED, 0..=255 a channel (0 is off).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Rgb {
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
}

impl Rgb {
    /// Dark.
    pub const OFF: Rgb = Rgb { r: 0, g: 0, b: 0 };
    /// Blue (Central role states).
    pub const BLUE: Rgb = Rgb { r: 0, g: 0, b: 255 };
    /// Green (Peripheral role states).
    pub const GREEN: Rgb = Rgb { r: 0, g: 255, b: 0 };
    /// Blue and green together: "Bond Saved" on RGB4 (D19).
    pub const CYAN: Rgb = Rgb {
        r: 0,
        g: 255,
        b: 255,
    };
    /// Red.
    pub const RED: Rgb = Rgb { r: 255, g: 0, b: 0 };

    /// `true` when any channel is lit.
    #[must_use]
    pub fn is_lit(self) -> bool {
        self != Rgb::OFF
    }

    /// A short name of the colour ("off", "blue", "cyan", ...), from which
    /// channels are lit.
    #[must_use]
    pub fn name(self) -> &'static str {
        match (self.r > 0, self.g > 0, self.b > 0) {
            (false, false, false) => "off",
            (true, false, false) => "red",
            (false, true, false) => "green",
            (false, false, true) => "blue",
            (false, true, true) => "cyan",
            (true, false, true) => "magenta",
            (true, true, false) => "yellow",
            (true, true, true) => "white",
        }
    }
}

/// Facts about the board and the link that change rarely.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DeviceInfo {
    /// How the board is reached, for example `/dev/ttyAMA0 @ 115200` or
    /// `sim (tcp 127.0.0.1:7000)`.
    pub transport: String,
    /// Whether telemetry is on (D13: off at boot).
    pub telemetry: bool,
    /// The BLE role, where known (the simulator reports it; a real board
    /// only shows it on its LEDs).
    pub role: Option<Role>,
    /// RGB1..RGB4, where known.
    pub leds: Option<[Rgb; 4]>,
}

/// The state the LEDs show, by the tables of the guide (D19), if they match
/// one.
///
/// ```
/// use roverhat_tui::model::{led_state, Role, Rgb};
/// let leds = [Rgb::BLUE, Rgb::BLUE, Rgb::OFF, Rgb::OFF];
/// assert_eq!(led_state(Role::Central, &leds), Some("Scanning"));
/// ```
#[must_use]
pub fn led_state(role: Role, leds: &[Rgb; 4]) -> Option<&'static str> {
    let (on, names): (Rgb, &[&'static str]) = match role {
        Role::Central => (Rgb::BLUE, &["Idle", "Scanning", "Paired"]),
        Role::Peripheral => (Rgb::GREEN, &["Idle", "Advertising", "Paired"]),
    };
    let [l1, l2, l3, l4] = *leds;
    let same = |l: Rgb| l.name() == on.name();
    let off = |l: Rgb| !l.is_lit();
    let first3 = [same(l1), same(l2), same(l3)];
    let lit = first3.iter().take_while(|x| **x).count();
    let rest_off = [l1, l2, l3].iter().skip(lit).all(|l| off(*l));
    if lit == 0 || !rest_off {
        return None;
    }
    if off(l4) {
        return names.get(lit - 1).copied();
    }
    match (role, lit, l4.name()) {
        (Role::Central, 3, "cyan") => Some("Bond Saved"),
        (Role::Central, 3, "blue") => Some("Encrypted Pair"),
        _ => None,
    }
}

/// The samples of the last [`WINDOW`], oldest first.
#[derive(Debug, Clone, Default)]
pub struct History {
    samples: VecDeque<(Duration, Sample)>,
}

impl History {
    /// An empty history.
    #[must_use]
    pub fn new() -> History {
        History::default()
    }

    /// Adds a sample taken at `t`. A sample older than the newest one is
    /// dropped (the charts need time order).
    pub fn push(&mut self, t: Duration, sample: Sample) {
        if self.samples.back().is_some_and(|(last, _)| t < *last) {
            return;
        }
        self.samples.push_back((t, sample));
        while self.samples.len() > MAX_SAMPLES {
            self.samples.pop_front();
        }
        self.trim(t);
    }

    /// Drops samples more than [`WINDOW`] older than `now`.
    pub fn trim(&mut self, now: Duration) {
        let oldest = now.saturating_sub(WINDOW);
        while self.samples.front().is_some_and(|(t, _)| *t < oldest) {
            self.samples.pop_front();
        }
    }

    /// The newest sample and its time.
    #[must_use]
    pub fn latest(&self) -> Option<&(Duration, Sample)> {
        self.samples.back()
    }

    /// Number of samples held.
    #[must_use]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// `true` when no sample is held.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The samples, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &(Duration, Sample)> {
        self.samples.iter()
    }

    /// One value of every sample as chart points: x is seconds relative to
    /// `now` (so -30..=0), y is what `value` picks (skipped when `None`).
    #[must_use]
    pub fn series(&self, now: Duration, value: impl Fn(&Sample) -> Option<f64>) -> Vec<(f64, f64)> {
        self.samples
            .iter()
            .filter_map(|(t, s)| {
                let x = t.as_secs_f64() - now.as_secs_f64();
                value(s).filter(|y| y.is_finite()).map(|y| (x, y))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(ms: u64) -> Duration {
        Duration::from_millis(ms)
    }

    #[test]
    fn history_keeps_thirty_seconds() {
        let mut h = History::new();
        for i in 0..=40 {
            h.push(s(i * 1000), Sample::default());
        }
        assert_eq!(h.len(), 31);
        assert_eq!(h.iter().next().map(|(t, _)| *t), Some(s(10_000)));
        h.trim(s(100_000));
        assert!(h.is_empty());
    }

    #[test]
    fn history_is_bounded_and_ordered() {
        let mut h = History::new();
        for i in 0..(MAX_SAMPLES as u64 + 100) {
            h.push(s(i), Sample::default());
        }
        assert_eq!(h.len(), MAX_SAMPLES);
        h.push(s(5), Sample::default());
        assert_eq!(h.len(), MAX_SAMPLES);
        assert_eq!(
            h.latest().map(|(t, _)| *t),
            Some(s(MAX_SAMPLES as u64 + 99))
        );
    }

    #[test]
    fn series_is_relative_to_now_and_skips_gaps() {
        let mut h = History::new();
        h.push(
            s(1000),
            Sample {
                tof_mm: Some(120),
                ..Sample::default()
            },
        );
        h.push(s(2000), Sample::default());
        h.push(
            s(3000),
            Sample {
                tof_mm: Some(80),
                ..Sample::default()
            },
        );
        let pts = h.series(s(4000), |x| x.tof_mm.map(f64::from));
        assert_eq!(pts, vec![(-3.0, 120.0), (-1.0, 80.0)]);
        let nan = h.series(s(4000), |_| Some(f64::NAN));
        assert!(nan.is_empty());
    }

    #[test]
    fn from_sensors_applies_d17_and_d14() {
        let block = SensorBlock {
            accel: [-4098, 0, 1000],
            gyro: [0, -2, 2000],
            tof_mm: 250,
            currents: [0.1, -0.2, 0.3, -0.4],
        };
        let x = Sample::from_sensors(&block, [CsaGain::G1; 4], [Throttle::MAX; 4]);
        assert!((x.accel_g[0] + 0.999_912).abs() < 1e-5);
        assert!((x.accel_g[2] - 0.244).abs() < 1e-6);
        assert!((x.gyro_dps[1] + 0.035).abs() < 1e-6);
        assert!((x.gyro_dps[2] - 35.0).abs() < 1e-4);
        assert_eq!(x.tof_mm, Some(250));
        assert_eq!(x.full_scale_a(), [1.65; 4]);
    }

    #[test]
    fn led_states_follow_the_guide_tables() {
        use Role::{Central, Peripheral};
        let (b, g, c, o) = (Rgb::BLUE, Rgb::GREEN, Rgb::CYAN, Rgb::OFF);
        assert_eq!(led_state(Central, &[b, o, o, o]), Some("Idle"));
        assert_eq!(led_state(Central, &[b, b, o, o]), Some("Scanning"));
        assert_eq!(led_state(Central, &[b, b, b, o]), Some("Paired"));
        assert_eq!(led_state(Central, &[b, b, b, c]), Some("Bond Saved"));
        assert_eq!(led_state(Central, &[b, b, b, b]), Some("Encrypted Pair"));
        assert_eq!(led_state(Peripheral, &[g, o, o, o]), Some("Idle"));
        assert_eq!(led_state(Peripheral, &[g, g, o, o]), Some("Advertising"));
        assert_eq!(led_state(Peripheral, &[g, g, g, o]), Some("Paired"));
        assert_eq!(led_state(Peripheral, &[g, g, g, g]), None);
        assert_eq!(led_state(Central, &[o, o, o, o]), None);
        assert_eq!(led_state(Central, &[b, o, b, o]), None);
        assert_eq!(led_state(Central, &[g, o, o, o]), None);
    }

    #[test]
    fn colour_names() {
        assert_eq!(Rgb::CYAN.name(), "cyan");
        assert_eq!(Rgb::OFF.name(), "off");
        assert_eq!(
            Rgb {
                r: 10,
                g: 10,
                b: 10
            }
            .name(),
            "white"
        );
        assert!(!Rgb::OFF.is_lit());
    }
}
