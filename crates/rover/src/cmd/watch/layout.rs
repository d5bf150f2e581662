//! The table's width: `watch` (and `rover shell`'s background watch) fit
//! their rows to the terminal.
//!
//! The wide table ([`super::TABLE_HEADER`], 108 columns with the sequence
//! number and three decimals of current) is kept when it fits, and always
//! when stdout is not a terminal, so logs and pipes see one stable format.
//! A narrower terminal gets the compact table: no sequence number, whole
//! milli-g, a tenth of a degree per second and 10 mA, 76 columns in all,
//! which fits the 80-column console of a Raspberry Pi. Below that the
//! compact table loses columns from the right (currents first) rather than
//! wrap. A line never reaches the terminal's last column, where some
//! terminals wrap at once.
//!
//! ```
//! use std::time::Duration;
//! use roverhat::{Reading, Source};
//! use roverhat::protocol::frame::SensorBlock;
//! use roverhat_cli::watch::layout::Table;
//!
//! let r = Reading::new(SensorBlock::default(), Source::Uart);
//! let table = Table::for_width(Some(80));
//! assert!(table.header().lines().all(|l| l.chars().count() < 80));
//! assert!(table.row(7, Duration::from_secs(1), &r).chars().count() < 80);
//! assert_eq!(Table::for_width(None), Table::Wide);
//! ```

use std::time::Duration;

use roverhat::Reading;
use roverhat_protocol::units;

/// How a table row is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Table {
    /// Every column at full precision ([`super::TABLE_HEADER`]).
    Wide,
    /// The compact columns, as many as fit (at least one).
    Compact {
        /// How many of the [`COMPACT`] columns are shown.
        columns: usize,
    },
}

/// One column of the compact table.
struct Column {
    name: &'static str,
    unit: &'static str,
    /// Width of the cell, the separating space not included.
    width: usize,
}

const fn col(name: &'static str, unit: &'static str, width: usize) -> Column {
    Column { name, unit, width }
}

/// The compact table's columns, left to right.
const COMPACT: [Column; 12] = [
    col("t", "(s)", 7),
    col("ax", "(mg)", 5),
    col("ay", "(mg)", 5),
    col("az", "(mg)", 5),
    col("gx", "(dps)", 6),
    col("gy", "(dps)", 6),
    col("gz", "(dps)", 6),
    col("tof", "(mm)", 5),
    col("I1", "(A)", 5),
    col("I2", "(A)", 5),
    col("I3", "(A)", 5),
    col("I4", "(A)", 5),
];

/// Columns taken by `n` compact columns (one space between cells).
fn compact_width(n: usize) -> usize {
    let cells: usize = COMPACT.iter().take(n).map(|c| c.width).sum();
    cells + n.saturating_sub(1)
}

impl Table {
    /// The widest table that fits `cols` columns without touching the
    /// last one; `None` (not a terminal, width unknown) is the wide table.
    #[must_use]
    pub fn for_width(cols: Option<u16>) -> Table {
        let Some(cols) = cols.filter(|c| *c > 0).map(usize::from) else {
            return Table::Wide;
        };
        // Room: everything but the last column.
        let room = cols - 1;
        if room >= wide_width() {
            return Table::Wide;
        }
        let columns = (1..=COMPACT.len())
            .rev()
            .find(|n| compact_width(*n) <= room)
            .unwrap_or(1);
        Table::Compact { columns }
    }

    /// The header: one line for the wide table, names over units for the
    /// compact one. No trailing newline.
    #[must_use]
    pub fn header(self) -> String {
        match self {
            Table::Wide => super::TABLE_HEADER.to_owned(),
            Table::Compact { columns } => {
                let cols = COMPACT.iter().take(columns);
                let names: Vec<String> = cols
                    .clone()
                    .map(|c| format!("{:>w$}", c.name, w = c.width))
                    .collect();
                let units: Vec<String> = cols
                    .map(|c| format!("{:>w$}", c.unit, w = c.width))
                    .collect();
                format!("{}\n{}", names.join(" "), units.join(" "))
            }
        }
    }

    /// One reading as a row (no newline).
    #[must_use]
    pub fn row(self, seq: u64, t: Duration, r: &Reading) -> String {
        let columns = match self {
            Table::Wide => return super::table_row(seq, t, r),
            Table::Compact { columns } => columns,
        };
        let s = &r.raw;
        let mut cells: Vec<String> = Vec::with_capacity(COMPACT.len());
        cells.push(format!("{:.1}", t.as_secs_f64()));
        cells.extend(
            s.accel
                .iter()
                .map(|&a| format!("{:.0}", units::accel_mg(a))),
        );
        cells.extend(
            s.gyro
                .iter()
                .map(|&g| format!("{:.1}", units::gyro_mdps(g) / 1000.0)),
        );
        cells.push(s.tof_mm.to_string());
        cells.extend(s.currents.iter().map(|c| format!("{c:.2}")));
        cells
            .iter()
            .zip(COMPACT.iter())
            .take(columns)
            .map(|(v, c)| format!("{v:>w$}", w = c.width))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// Columns the wide table takes (its longest line, header or row).
fn wide_width() -> usize {
    // A row is one wider than the header: the sequence number's cell.
    super::TABLE_HEADER.chars().count() + 1
}

/// The width of the terminal on stdout, if stdout is one.
#[must_use]
pub fn terminal_width() -> Option<u16> {
    #[cfg(unix)]
    {
        rustix::termios::tcgetwinsize(std::io::stdout())
            .ok()
            .map(|w| w.ws_col)
            .filter(|c| *c > 0)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat::Source;
    use roverhat_protocol::frame::SensorBlock;

    /// The widest values each field can take.
    fn extreme() -> Reading {
        Reading::new(
            SensorBlock {
                accel: [i16::MIN, i16::MIN, i16::MIN],
                gyro: [i16::MIN, i16::MIN, i16::MIN],
                tof_mm: u16::MAX,
                currents: [-6.6; 4],
            },
            Source::Uart,
        )
    }

    fn widest(table: Table) -> usize {
        let row = table.row(9_999_999, Duration::from_secs(86_400), &extreme());
        table
            .header()
            .lines()
            .chain([row.as_str()])
            .map(|l| l.chars().count())
            .max()
            .unwrap_or(0)
    }

    #[test]
    fn the_wide_table_is_what_watch_always_printed() {
        let r = extreme();
        let t = Duration::from_millis(1500);
        assert_eq!(Table::Wide.row(3, t, &r), super::super::table_row(3, t, &r));
        assert_eq!(Table::Wide.header(), super::super::TABLE_HEADER);
        assert_eq!(Table::for_width(None), Table::Wide);
        assert_eq!(Table::for_width(Some(200)), Table::Wide);
        assert_eq!(Table::for_width(Some(109)), Table::Wide);
    }

    #[test]
    fn eighty_columns_get_every_field_without_wrapping() {
        // The Raspberry Pi console's default width.
        let t = Table::for_width(Some(80));
        assert_eq!(t, Table::Compact { columns: 12 });
        assert!(widest(t) < 80, "{}", widest(t));
        // Every field is there, aligned under its name.
        let header = t.header();
        let names = header.lines().next().unwrap_or_default();
        assert_eq!(names.split_whitespace().count(), 12, "{names}");
        let row = t.row(0, Duration::from_millis(2500), &extreme());
        assert_eq!(row.split_whitespace().count(), 12, "{row}");
        assert_eq!(row.chars().count(), names.chars().count());
        assert!(row.starts_with("    2.5 -7995 "), "{row}");
        assert!(row.ends_with("65535 -6.60 -6.60 -6.60 -6.60"), "{row}");
    }

    #[test]
    fn any_width_fits() {
        for cols in 1..=220u16 {
            let t = Table::for_width(Some(cols));
            let w = widest(t);
            if cols > 8 {
                assert!(w < usize::from(cols), "{cols} columns: {t:?} is {w}");
            }
        }
        // Narrow terminals lose the currents first.
        assert_eq!(Table::for_width(Some(58)), Table::Compact { columns: 8 });
        assert!(!Table::for_width(Some(58)).header().contains("I1"));
    }
}
