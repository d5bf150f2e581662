//! How sensor values and durations are printed, shared by every
//! subcommand so `frame decode`, device commands and `watch` name a field
//! the same way.
//!
//! Text is one field a line, a label padded to a fixed width and the value
//! with its unit (`accel Z                 999.912 mg (raw 4098)`). JSON
//! keys carry the unit in their name (`accel_z_mg`, `tof_mm`,
//! `motor1_current_a`) and the raw value beside the converted one, so
//! nothing is lost to rounding. Conversions are those of D17.
//!
//! ```
//! use roverhat_protocol::frame::SensorBlock;
//! use roverhat_cli::output::{sensor_json, sensor_lines};
//!
//! let s = SensorBlock { accel: [0, 0, 4098], tof_mm: 250, ..SensorBlock::default() };
//! assert!(sensor_lines(&s).contains("999.912 mg (raw 4098)"));
//! assert_eq!(sensor_json(&s)["tof_mm"], 250);
//! ```

use std::time::Duration;

use roverhat_protocol::command::Motor;
use roverhat_protocol::frame::SensorBlock;
use roverhat_protocol::units;
use serde_json::{Map, Value};

/// Width of the label column of text output.
pub const LABEL_WIDTH: usize = 24;

/// Appends one `  label  value` line.
pub fn line(out: &mut String, label: &str, text: &str) {
    out.push_str(&format!("  {label:<LABEL_WIDTH$}{text}\n"));
}

const AXES: [&str; 3] = ["X", "Y", "Z"];

/// The sensor block as text lines, one field each, with units.
#[must_use]
pub fn sensor_lines(s: &SensorBlock) -> String {
    let mut text = String::new();
    for (axis, raw) in AXES.iter().zip(s.accel) {
        let mg = units::accel_mg(raw);
        line(
            &mut text,
            &format!("accel {axis}"),
            &format!("{mg:.3} mg (raw {raw})"),
        );
    }
    for (axis, raw) in AXES.iter().zip(s.gyro) {
        let mdps = units::gyro_mdps(raw);
        line(
            &mut text,
            &format!("gyro {axis}"),
            &format!("{mdps:.1} mdps (raw {raw})"),
        );
    }
    line(&mut text, "TOF distance", &format!("{} mm", s.tof_mm));
    for (m, current) in Motor::ALL.iter().zip(s.currents) {
        line(
            &mut text,
            &format!("motor {} current", m.number()),
            &format!("{current:.3} A"),
        );
    }
    text
}

/// The sensor block as a JSON object: raw and converted values.
#[must_use]
pub fn sensor_json(s: &SensorBlock) -> Map<String, Value> {
    let mut map = Map::new();
    for (axis, raw) in AXES.iter().zip(s.accel) {
        let k = axis.to_ascii_lowercase();
        map.insert(format!("accel_{k}_raw"), raw.into());
        map.insert(
            format!("accel_{k}_mg"),
            decimal_value(&format!("{:.3}", units::accel_mg(raw))),
        );
    }
    for (axis, raw) in AXES.iter().zip(s.gyro) {
        let k = axis.to_ascii_lowercase();
        map.insert(format!("gyro_{k}_raw"), raw.into());
        map.insert(
            format!("gyro_{k}_mdps"),
            decimal_value(&format!("{:.1}", units::gyro_mdps(raw))),
        );
    }
    map.insert("tof_mm".into(), s.tof_mm.into());
    for (m, current) in Motor::ALL.iter().zip(s.currents) {
        map.insert(format!("motor{}_current_a", m.number()), f32_value(current));
    }
    map
}

/// An `f32` as a JSON number with the same shortest decimal form Rust
/// prints, so 0.825 stays 0.825; `null` for NaN and infinities.
#[must_use]
pub fn f32_value(v: f32) -> Value {
    decimal_value(&format!("{v}"))
}

/// One line of `--json` output: a value of one of the output types (each
/// `#[derive(Serialize)]`) as compact JSON.
#[must_use]
pub fn to_json<T: serde::Serialize>(value: &T) -> String {
    // Serializing these types cannot fail (string keys, finite numbers);
    // an empty object is printed if it ever did.
    serde_json::to_string(value).unwrap_or_else(|_| String::from("{}"))
}

/// A decimal written as text, as a JSON number (`null` if it is not one).
#[must_use]
pub fn decimal_value(text: &str) -> Value {
    text.parse::<f64>()
        .ok()
        .and_then(serde_json::Number::from_f64)
        .map_or(Value::Null, Value::Number)
}

/// Milliseconds with microsecond resolution, as a JSON number.
#[must_use]
pub fn millis_value(d: Duration) -> Value {
    decimal_value(&format!("{:.3}", d.as_secs_f64() * 1000.0))
}

/// Milliseconds with three decimals, for text (`1.234 ms`).
#[must_use]
pub fn millis_text(d: Duration) -> String {
    format!("{:.3} ms", d.as_secs_f64() * 1000.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_and_text_agree_on_units() {
        let s = SensorBlock {
            accel: [1000, -1000, 4098],
            gyro: [1000, 0, -2],
            tof_mm: 301,
            currents: [0.5, -0.25, 0.0, 0.825],
        };
        let j = sensor_json(&s);
        assert_eq!(j["accel_x_mg"].to_string(), "244.0");
        assert_eq!(j["accel_y_raw"], -1000);
        assert_eq!(j["gyro_x_mdps"].to_string(), "17500.0");
        assert_eq!(j["gyro_z_mdps"].to_string(), "-35.0");
        assert_eq!(j["motor4_current_a"].to_string(), "0.825");
        let t = sensor_lines(&s);
        assert!(t.contains("244.000 mg (raw 1000)"), "{t}");
        assert!(t.contains("-35.0 mdps (raw -2)"), "{t}");
        assert!(t.contains("301 mm"), "{t}");
        assert!(t.contains("0.825 A"), "{t}");
        assert_eq!(t.lines().count(), 11);
    }

    #[test]
    fn durations() {
        assert_eq!(
            millis_value(Duration::from_micros(1234)).to_string(),
            "1.234"
        );
        assert_eq!(millis_text(Duration::from_micros(50)), "0.050 ms");
        assert_eq!(f32_value(f32::NAN), Value::Null);
    }
}
