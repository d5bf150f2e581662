//! What calls return: [`Reply`], [`Reading`], [`Stats`]. Plain frozen
//! values, made once and read from Python.

use pyo3::prelude::*;

/// A successful answer: the command id, the round trip and how many times
/// the command was sent; over UART also the sensor block it carried.
#[pyclass(frozen, module = "roverhat", get_all)]
#[derive(Clone, Debug)]
pub struct Reply {
    /// The command id answered (0x0003 for Set Motor 1, ...).
    pub command: u16,
    /// Round-trip time of the answered attempt, seconds.
    pub latency_s: f64,
    /// How many times the command was sent.
    pub attempts: u32,
    /// The sensors of the answer (all zero while telemetry is off, D14).
    pub reading: Option<Reading>,
}

impl From<roverhat::Reply> for Reply {
    fn from(r: roverhat::Reply) -> Self {
        Reply {
            command: r.command.value(),
            latency_s: r.latency.as_secs_f64(),
            attempts: r.attempts,
            reading: r.reading.map(Reading::from),
        }
    }
}

#[pymethods]
impl Reply {
    fn __repr__(&self) -> String {
        format!(
            "Reply(command=0x{:04X}, latency_s={:.6}, attempts={})",
            self.command, self.latency_s, self.attempts
        )
    }
}

/// One sample of the board's sensors, in SI units, with the raw values.
#[pyclass(frozen, module = "roverhat", get_all)]
#[derive(Clone, Debug)]
pub struct Reading {
    /// Acceleration X, Y, Z, m/s^2.
    pub accel_mps2: (f32, f32, f32),
    /// Angular rate X, Y, Z, rad/s.
    pub gyro_rad_s: (f32, f32, f32),
    /// TOF distance, metres; `None` while the sensor reports nothing.
    pub tof_m: Option<f32>,
    /// Motor 1..4 currents, amperes, signed with the drive (D16).
    pub currents_a: (f32, f32, f32, f32),
    /// The integers of the frame: accel X, Y, Z, gyro X, Y, Z (LSB), TOF (mm).
    pub raw: (i16, i16, i16, i16, i16, i16, u16),
    /// `"uart"`, or `"ble"` for a pair of notifications.
    pub source: &'static str,
}

impl From<roverhat::Reading> for Reading {
    fn from(r: roverhat::Reading) -> Self {
        let [ax, ay, az] = r.accel_mps2();
        let [gx, gy, gz] = r.gyro_rad_s();
        let [c1, c2, c3, c4] = r.currents_a();
        let [rax, ray, raz] = r.raw.accel;
        let [rgx, rgy, rgz] = r.raw.gyro;
        Reading {
            accel_mps2: (ax, ay, az),
            gyro_rad_s: (gx, gy, gz),
            tof_m: r.tof_m(),
            currents_a: (c1, c2, c3, c4),
            raw: (rax, ray, raz, rgx, rgy, rgz, r.raw.tof_mm),
            source: match r.source {
                roverhat::Source::Uart => "uart",
                roverhat::Source::Ble { .. } => "ble",
            },
        }
    }
}

#[pymethods]
impl Reading {
    /// Whether every value is zero: what the board sends while telemetry is
    /// off (D14).
    #[getter]
    fn is_blank(&self) -> bool {
        self.raw == (0, 0, 0, 0, 0, 0, 0) && self.currents_a == (0.0, 0.0, 0.0, 0.0)
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<Reading>().is_ok_and(|o| {
            let o = o.get();
            o.raw == self.raw
                && o.source == self.source
                && bits(o.currents_a) == bits(self.currents_a)
        })
    }

    fn __hash__(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        (self.raw, bits(self.currents_a), self.source).hash(&mut h);
        h.finish()
    }

    fn __repr__(&self) -> String {
        format!(
            "Reading(accel_mps2={:?}, gyro_rad_s={:?}, tof_m={}, currents_a={:?}, source={:?})",
            self.accel_mps2,
            self.gyro_rad_s,
            self.tof_m
                .map_or_else(|| String::from("None"), |m| format!("{m:?}")),
            self.currents_a,
            self.source
        )
    }
}

fn bits(c: (f32, f32, f32, f32)) -> [u32; 4] {
    [c.0.to_bits(), c.1.to_bits(), c.2.to_bits(), c.3.to_bits()]
}

/// The link's counters since the rover was opened (or
/// `reset_stats()`), and latency percentiles of the recent answers.
#[pyclass(frozen, module = "roverhat", get_all)]
#[derive(Clone, Debug)]
pub struct Stats {
    /// Commands sent, retries included.
    pub commands: u64,
    /// Responses that matched their command.
    pub responses: u64,
    /// Attempts that got no answer in time.
    pub timeouts: u64,
    /// Attempts after the first of a command.
    pub retries: u64,
    /// `BUSY` answers (a reset was pending, D10).
    pub busy: u64,
    /// Response frames dropped for a bad checksum (D3).
    pub crc_drops: u64,
    /// Valid responses to another command, thrown away.
    pub stale_responses: u64,
    /// Bytes thrown away outside any answer.
    pub stale_bytes: u64,
    /// Board resets the client knows of.
    pub resets_seen: u64,
    /// Share of attempts that got no answer, 0..1.
    pub loss: f64,
    /// Median round trip, seconds (`None` before the first answer).
    pub latency_p50_s: Option<f64>,
    /// 90th percentile round trip, seconds.
    pub latency_p90_s: Option<f64>,
    /// 99th percentile round trip, seconds.
    pub latency_p99_s: Option<f64>,
    /// Longest round trip, seconds.
    pub latency_max_s: Option<f64>,
}

impl From<&roverhat::LinkStats> for Stats {
    fn from(s: &roverhat::LinkStats) -> Self {
        let secs = |d: Option<std::time::Duration>| d.map(|d| d.as_secs_f64());
        Stats {
            commands: s.commands_sent,
            responses: s.responses,
            timeouts: s.timeouts,
            retries: s.retries,
            busy: s.busy,
            crc_drops: s.crc_drops,
            stale_responses: s.stale_responses,
            stale_bytes: s.stale_bytes,
            resets_seen: s.resets_seen,
            loss: s.loss(),
            latency_p50_s: secs(s.latency.p50()),
            latency_p90_s: secs(s.latency.percentile(0.9)),
            latency_p99_s: secs(s.latency.p99()),
            latency_max_s: secs(s.latency.max()),
        }
    }
}

#[pymethods]
impl Stats {
    fn __repr__(&self) -> String {
        format!(
            "Stats(commands={}, responses={}, timeouts={}, retries={}, latency_p50_s={})",
            self.commands,
            self.responses,
            self.timeouts,
            self.retries,
            self.latency_p50_s
                .map_or_else(|| String::from("None"), |s| format!("{s:.6}"))
        )
    }
}
