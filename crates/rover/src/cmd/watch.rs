//! `rover watch`: telemetry, live.
//!
//! Over UART the board speaks only when spoken to, so `watch` polls with
//! NOP at `--rate` and shows each answer's sensor block (D14); over BLE it
//! shows the notification pairs as they come, about once a second (D15).
//!
//! Formats (`--format`):
//!
//! - `table` (the default): a header and one row a reading, with units in
//!   the header. On a terminal the row is rewritten in place and fitted to
//!   the terminal's width ([`layout`]: a compact table under 109 columns,
//!   76 columns wide, for the 80-column Raspberry Pi console); otherwise
//!   every reading is a line of its own in the wide table.
//! - `json`: JSON Lines, one object a reading (`seq`, `t_s`, `sensors`
//!   with raw and converted values). `--json` picks this format too.
//! - `csv`: a header line, then one row a reading, the same columns as the
//!   JSON.
//!
//! If telemetry is off, `watch` turns it on (and says so on stderr) and
//! turns it off again when it stops. It stops after `--count` readings,
//! after `--duration`, at Ctrl-C, or when its reader goes away
//! (`rover watch --format csv | head`), in each case putting telemetry back
//! and exiting 0. A link failure exits 3, after trying to put telemetry
//! back all the same.

use std::time::{Duration, Instant, UNIX_EPOCH};

use clap::{Args, ValueEnum};
use roverhat::{LinkKind, Reading, Rover, Source, Switch};
use roverhat_protocol::units;
use serde_json::Value;

use crate::link::LinkArgs;
use crate::output::{f32_value, sensor_json};
use crate::{interrupt, Console, Exit, Failure};

pub mod layout;

/// How `watch` prints readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// A table for people (refreshed in place on a terminal).
    Table,
    /// JSON Lines.
    Json,
    /// Comma-separated values with a header line.
    Csv,
}

/// Arguments of `rover watch`.
#[derive(Debug, Clone, Args)]
pub struct WatchArgs {
    /// Output format [default: table, or json with --json]
    #[arg(long, value_enum, ignore_case = true)]
    pub format: Option<Format>,

    /// Polls per second over UART (BLE notifies at its own 1 Hz)
    #[arg(long, value_name = "HZ", default_value_t = 10.0, value_parser = parse_rate)]
    pub rate: f64,

    /// Stop after N readings
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,

    /// Stop after this long (e.g. 10s, 2min)
    #[arg(long, value_name = "DURATION", value_parser = crate::link::parse_timeout)]
    pub duration: Option<Duration>,
}

/// Parses `--rate`: 0.1..=1000 polls a second.
///
/// # Errors
/// A message naming the allowed range.
pub fn parse_rate(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(hz) if (0.1..=1000.0).contains(&hz) => Ok(hz),
        _ => Err(format!(
            "'{text}' is not a rate in 0.1 to 1000 Hz (the wire limit at 115200 baud is about 174 Hz, D23)"
        )),
    }
}

/// The CSV header, also the order of the table's columns.
pub const CSV_HEADER: &str = "seq,t_s,accel_x_mg,accel_y_mg,accel_z_mg,gyro_x_mdps,gyro_y_mdps,gyro_z_mdps,tof_mm,motor1_current_a,motor2_current_a,motor3_current_a,motor4_current_a";

/// The table header, with units.
pub const TABLE_HEADER: &str = "    seq     t(s)  ax(mg)  ay(mg)  az(mg)  gx(dps)  gy(dps)  gz(dps)  tof(mm)  I1(A)   I2(A)   I3(A)   I4(A)";

/// One reading as a CSV row (no newline).
#[must_use]
pub fn csv_row(seq: u64, t: Duration, r: &Reading) -> String {
    let s = &r.raw;
    let mut cells = vec![seq.to_string(), format!("{:.3}", t.as_secs_f64())];
    cells.extend(
        s.accel
            .iter()
            .map(|&a| format!("{:.3}", units::accel_mg(a))),
    );
    cells.extend(
        s.gyro
            .iter()
            .map(|&g| format!("{:.1}", units::gyro_mdps(g))),
    );
    cells.push(s.tof_mm.to_string());
    cells.extend(s.currents.iter().map(f32::to_string));
    cells.join(",")
}

/// One reading as a table row (no newline).
#[must_use]
pub fn table_row(seq: u64, t: Duration, r: &Reading) -> String {
    let s = &r.raw;
    let mut row = format!("{seq:>7} {:>8.2}", t.as_secs_f64());
    for a in s.accel {
        row.push_str(&format!(" {:>7.1}", units::accel_mg(a)));
    }
    for g in s.gyro {
        row.push_str(&format!(" {:>8.2}", units::gyro_mdps(g) / 1000.0));
    }
    row.push_str(&format!(" {:>8}", s.tof_mm));
    for c in s.currents {
        row.push_str(&format!(" {c:>7.3}"));
    }
    row
}

/// One reading as a JSON object.
#[must_use]
pub fn json_row(seq: u64, t: Duration, r: &Reading) -> Value {
    let unix_ms = r
        .time
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX));
    let ble_index = match r.source {
        Source::Uart => Value::Null,
        Source::Ble { index } => index.into(),
    };
    serde_json::to_value(RowJson {
        seq,
        t_s: f32_value(t.as_secs_f32()),
        time_unix_ms: unix_ms,
        source: match r.source {
            Source::Uart => "uart",
            Source::Ble { .. } => "ble",
        },
        ble_index,
        sensors: sensor_json(&r.raw),
    })
    .unwrap_or(Value::Null)
}

/// One line of `rover watch --format json`.
#[derive(serde::Serialize)]
struct RowJson {
    seq: u64,
    t_s: Value,
    time_unix_ms: u64,
    source: &'static str,
    ble_index: Value,
    sensors: serde_json::Map<String, Value>,
}

/// `rover watch`.
pub fn run(args: &WatchArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let format = args
        .format
        .unwrap_or(if json { Format::Json } else { Format::Table });
    if args.count == Some(0) {
        return con.fail(&Failure::Usage(String::from(
            "--count 0 would show nothing; give 1 or more",
        )));
    }
    let mut rover = match link.open() {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    interrupt::install();
    let was_on = match telemetry_state(&mut rover) {
        Ok(on) => on,
        Err(e) => return con.fail(&Failure::Sdk(e)),
    };
    if !was_on {
        con.note(
            "telemetry was off: turning it on for watching (it is turned off again on exit)\n",
        );
    }
    let outcome = stream(&mut rover, args, format, con);
    if !was_on {
        if let Err(e) = rover.set_telemetry(Switch::Off) {
            con.note(&format!("error: could not turn telemetry off again: {e}\n"));
            if outcome.is_ok() {
                return Failure::Sdk(e).exit();
            }
        }
    }
    match outcome {
        Ok(_) => Exit::Success,
        Err(f) => con.fail(&f),
    }
}

/// Whether telemetry is on now. Over UART a NOP's answer tells (its
/// sensor block is all zero while telemetry is off, D14); over BLE a fresh
/// link always starts with telemetry off (the board turns it off when a
/// link ends).
fn telemetry_state(rover: &mut Rover) -> Result<bool, roverhat::Error> {
    if rover.link_kind() == LinkKind::Ble {
        return Ok(false);
    }
    Ok(!rover.read_sensors()?.is_blank())
}

/// Prints readings until a stop condition; returns how many were shown.
fn stream(
    rover: &mut Rover,
    args: &WatchArgs,
    format: Format,
    con: &mut Console<'_>,
) -> Result<u64, Failure> {
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let start = Instant::now();
    let end = args.duration.map(|d| start + d);
    let tty = con.is_tty();
    let width = || if tty { layout::terminal_width() } else { None };
    let mut table = layout::Table::for_width(width());
    let header = match format {
        Format::Table => Some(table.header()),
        Format::Csv => Some(CSV_HEADER.to_owned()),
        Format::Json => None,
    };
    if let Some(h) = header {
        if !con.print(&format!("{h}\n")) {
            return Ok(0);
        }
    }
    let mut seq = 0u64;
    // The first and the last reading: n readings span n - 1 intervals.
    let mut span = Spanned::default();
    let mut telemetry = rover.telemetry(period)?;
    let result = loop {
        if args.count.is_some_and(|n| seq >= n)
            || end.is_some_and(|e| Instant::now() >= e)
            || interrupt::requested()
        {
            break Ok(seq);
        }
        let reading = match telemetry.next() {
            Some(Ok(r)) => r,
            Some(Err(e)) => break Err(Failure::Sdk(e)),
            None => break Ok(seq),
        };
        if interrupt::requested() {
            break Ok(seq);
        }
        span.add(reading.at);
        let t = reading.at.saturating_duration_since(start);
        let line = match format {
            Format::Json => format!("{}\n", json_row(seq, t, &reading)),
            Format::Csv => format!("{}\n", csv_row(seq, t, &reading)),
            Format::Table if tty => {
                // A resized terminal gets the table that fits it now.
                let fits = layout::Table::for_width(width());
                let mut line = String::new();
                if fits != table {
                    table = fits;
                    line = format!("\n{}\n", table.header());
                }
                line.push_str(&format!("\r\x1b[K{}", table.row(seq, t, &reading)));
                line
            }
            Format::Table => format!("{}\n", table.row(seq, t, &reading)),
        };
        if !con.print(&line) {
            // The reader went away (EPIPE): that is how `| head` says enough.
            break Ok(seq);
        }
        seq += 1;
    };
    if format == Format::Table && tty && seq > 0 {
        con.print("\n");
    }
    let elapsed = start.elapsed();
    if let Ok(n) = &result {
        if format == Format::Table || tty {
            let secs = elapsed.as_secs_f64();
            let hz = span.rate(*n);
            con.note(&format!(
                "{n} readings in {secs:.2} s ({hz:.1} per second) on {}\n",
                rover.link_name()
            ));
        }
    }
    result
}

/// The instants of the first and the last reading, for the rate.
#[derive(Debug, Default)]
struct Spanned(Option<(Instant, Instant)>);

impl Spanned {
    fn add(&mut self, at: Instant) {
        let first = self.0.map_or(at, |(first, _)| first);
        self.0 = Some((first, at));
    }

    /// Readings a second: `n` readings are `n - 1` intervals between the
    /// first and the last.
    fn rate(&self, n: u64) -> f64 {
        let secs = self.0.map_or(0.0, |(first, last)| {
            last.saturating_duration_since(first).as_secs_f64()
        });
        #[allow(clippy::cast_precision_loss)]
        if n >= 2 && secs > 0.0 {
            (n - 1) as f64 / secs
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_protocol::frame::SensorBlock;

    fn reading() -> Reading {
        Reading::new(
            SensorBlock {
                accel: [0, -41, 4098],
                gyro: [1000, 0, -2],
                tof_mm: 301,
                currents: [0.3, -0.6, 0.0, 0.825],
            },
            Source::Uart,
        )
    }

    #[test]
    fn rows_have_the_header_columns() {
        let r = reading();
        let t = Duration::from_millis(1500);
        let row = csv_row(7, t, &r);
        assert_eq!(
            row,
            "7,1.500,0.000,-10.004,999.912,17500.0,0.0,-35.0,301,0.3,-0.6,0,0.825"
        );
        assert_eq!(row.split(',').count(), CSV_HEADER.split(',').count());
        let table = table_row(7, t, &r);
        assert_eq!(
            table.split_whitespace().count(),
            TABLE_HEADER.split_whitespace().count()
        );
        assert!(
            table.contains(" 17.50 ") && table.contains(" 301 "),
            "{table}"
        );
        let j = json_row(7, t, &r);
        assert_eq!(j["seq"], 7);
        assert_eq!(j["t_s"].to_string(), "1.5");
        assert_eq!(j["source"], "uart");
        assert_eq!(j["sensors"]["tof_mm"], 301);
    }

    #[test]
    fn the_rate_counts_intervals_between_readings() {
        let t0 = Instant::now();
        let mut span = Spanned::default();
        for i in 0..11 {
            span.add(t0 + Duration::from_millis(100 * i));
        }
        // 11 readings 100 ms apart: 10 intervals in 1 s.
        assert!((span.rate(11) - 10.0).abs() < 1e-9, "{}", span.rate(11));
        assert!(Spanned::default().rate(0).abs() < f64::EPSILON);
    }

    #[test]
    fn rates() {
        assert_eq!(parse_rate("10"), Ok(10.0));
        assert_eq!(parse_rate("0.5"), Ok(0.5));
        for bad in ["0", "-1", "1001", "fast", "NaN"] {
            assert!(parse_rate(bad).is_err(), "{bad}");
        }
    }
}
