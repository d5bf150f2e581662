//! Reads divan's tree output: the median time of every leaf and, when the
//! bench has a counter, the median rate on the line below it.
//!
//! ```text
//! device                 fastest       │ slowest       │ median        │ mean          │ samples │ iters
//! ├─ nop                 108.1 ns      │ 212.9 ns      │ 109.7 ns      │ 113.7 ns      │ 200     │ 200000
//! │                      9.246 Mitem/s │ 4.694 Mitem/s │ 9.115 Mitem/s │ 8.792 Mitem/s │         │
//! ```

use serde::{Deserialize, Serialize};

/// What a rate counts.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// Bytes a second.
    Bytes,
    /// Items a second.
    Items,
}

/// One benchmark: its path below the root (`group/type/arg`) and medians.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Row {
    /// Names from the first level down, joined with `/`.
    pub path: String,
    /// Median time of one iteration, ns.
    pub median_ns: f64,
    /// Median rate, per second, and what it counts.
    pub median_rate: Option<(f64, Unit)>,
}

/// Finds the row of `path`.
pub fn find<'a>(rows: &'a [Row], path: &str) -> Option<&'a Row> {
    rows.iter().find(|r| r.path == path)
}

fn is_tree(c: char) -> bool {
    matches!(c, '│' | '├' | '╰' | '─' | ' ')
}

/// A time such as `125.3 µs`, in ns.
fn time_ns(s: &str) -> Option<f64> {
    let (v, unit) = s.trim().split_once(' ')?;
    let v: f64 = v.parse().ok()?;
    let scale = match unit.trim() {
        "ps" => 1e-3,
        "ns" => 1.0,
        "µs" | "μs" | "us" => 1e3,
        "ms" => 1e6,
        "s" => 1e9,
        _ => return None,
    };
    Some(v * scale)
}

/// A rate such as `520.2 MB/s` or `9.115 Mitem/s`, per second.
fn rate(s: &str) -> Option<(f64, Unit)> {
    let (v, unit) = s.trim().split_once(' ')?;
    let v: f64 = v.parse().ok()?;
    let per = unit.trim().strip_suffix("/s")?;
    let (prefix, what) = if let Some(p) = per.strip_suffix("item") {
        (p, Unit::Items)
    } else if let Some(p) = per.strip_suffix("B") {
        (p, Unit::Bytes)
    } else {
        return None;
    };
    let scale = match prefix {
        "" => 1.0,
        "K" => 1e3,
        "M" => 1e6,
        "G" => 1e9,
        "T" => 1e12,
        "Ki" => 1024.0,
        "Mi" => 1024.0 * 1024.0,
        "Gi" => 1024.0 * 1024.0 * 1024.0,
        _ => return None,
    };
    Some((v * scale, what))
}

/// Every leaf of divan's output, in the order printed.
pub fn parse(text: &str) -> Vec<Row> {
    let mut rows: Vec<Row> = Vec::new();
    let mut path: Vec<String> = Vec::new();
    // Index in `rows` of the leaf whose rate line may come next.
    let mut open: Option<usize> = None;
    for line in text.lines() {
        if line.starts_with("Timer precision") || line.trim().is_empty() {
            continue;
        }
        let prefix_chars = line.chars().take_while(|&c| is_tree(c)).count();
        let prefix_bytes: usize = line.chars().take(prefix_chars).map(char::len_utf8).sum();
        let rest = &line[prefix_bytes..];
        let cols: Vec<&str> = rest.split('│').map(str::trim).collect();
        let first = cols.first().copied().unwrap_or("");
        if let Some(r) = rate(first) {
            // The rate line of the leaf above: its median is the third column.
            if let (Some(i), Some(m)) = (open.take(), cols.get(2).and_then(|c| rate(c))) {
                if m.1 == r.1 {
                    rows[i].median_rate = Some(m);
                }
            }
            continue;
        }
        open = None;
        let depth = prefix_chars / 3;
        let name = first.split("  ").next().unwrap_or("").trim().to_string();
        if name.is_empty() {
            continue;
        }
        path.truncate(depth);
        while path.len() < depth {
            path.push(String::new());
        }
        path.push(name);
        if depth == 0 {
            continue; // the root line with the column names
        }
        if let Some(ns) = cols.get(2).and_then(|c| time_ns(c)) {
            rows.push(Row {
                path: path[1..].join("/"),
                median_ns: ns,
                median_rate: None,
            });
            open = Some(rows.len() - 1);
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEVICE: &str = "\
device                 fastest       │ slowest       │ median        │ mean          │ samples │ iters
├─ nop                 108.1 ns      │ 212.9 ns      │ 109.7 ns      │ 113.7 ns      │ 200     │ 200000
│                      9.246 Mitem/s │ 4.694 Mitem/s │ 9.115 Mitem/s │ 8.792 Mitem/s │         │
├─ nop_with_telemetry  123.2 ns      │ 208.8 ns      │ 123.4 ns      │ 125.7 ns      │ 200     │ 200000
│                      8.115 Mitem/s │ 4.788 Mitem/s │ 8.097 Mitem/s │ 7.952 Mitem/s │         │
╰─ set_motor1          122.2 ns      │ 176.4 ns      │ 123.8 ns      │ 124.9 ns      │ 200     │ 200000
                       8.18 Mitem/s  │ 5.665 Mitem/s │ 8.074 Mitem/s │ 8.001 Mitem/s │         │

";

    const ACCUMULATORS: &str = "\
Timer precision: 20 ns
accumulators               fastest       │ slowest       │ median        │ mean          │ samples │ iters
├─ near_valid_overlapped                 │               │               │               │         │
│  ├─ CommandAccumulator                 │               │               │               │         │
│  │  ├─ 65536             125.3 µs      │ 279.2 µs      │ 125.9 µs      │ 128.6 µs      │ 200     │ 200
│  │  │                    522.7 MB/s    │ 234.7 MB/s    │ 520.2 MB/s    │ 509.5 MB/s    │         │
│  │  ╰─ 1048576           2.013 ms      │ 2.277 ms      │ 2.045 ms      │ 2.053 ms      │ 200     │ 200
│  │                       520.8 MB/s    │ 460.3 MB/s    │ 512.7 MB/s    │ 510.5 MB/s    │         │
│  ╰─ ResponseAccumulator                │               │               │               │         │
│     ├─ 65536             133.5 µs      │ 202.5 µs      │ 134.5 µs      │ 136.7 µs      │ 200     │ 200
│     │                    490.6 MB/s    │ 323.5 MB/s    │ 487.2 MB/s    │ 479.4 MB/s    │         │
│     ╰─ 1048576           2.14 ms       │ 2.292 ms      │ 2.183 ms      │ 2.191 ms      │ 200     │ 200
│                          489.9 MB/s    │ 457.4 MB/s    │ 480.2 MB/s    │ 478.4 MB/s    │         │
╰─ noise_input                           │               │               │               │         │
   ╰─ CommandAccumulator                 │               │               │               │         │
      ╰─ 65536             56.53 µs      │ 130.1 µs      │ 56.58 µs      │ 57.62 µs      │ 200     │ 200
                           1.159 GB/s    │ 503.4 MB/s    │ 1.158 GB/s    │ 1.137 GB/s    │         │
";

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn flat_tree_with_item_rates() {
        let rows = parse(DEVICE);
        let names: Vec<&str> = rows.iter().map(|r| r.path.as_str()).collect();
        assert_eq!(names, ["nop", "nop_with_telemetry", "set_motor1"]);
        let nop = find(&rows, "nop").unwrap();
        assert!(close(nop.median_ns, 109.7));
        let (r, u) = nop.median_rate.unwrap();
        assert!(close(r, 9.115e6));
        assert_eq!(u, Unit::Items);
        assert!(close(
            find(&rows, "set_motor1").unwrap().median_rate.unwrap().0,
            8.074e6
        ));
    }

    #[test]
    fn nested_tree_with_byte_rates_and_units() {
        let rows = parse(ACCUMULATORS);
        assert_eq!(rows.len(), 5);
        let r = find(&rows, "near_valid_overlapped/CommandAccumulator/1048576").unwrap();
        assert!(close(r.median_ns, 2.045e6));
        let (v, u) = r.median_rate.unwrap();
        assert!(close(v, 512.7e6));
        assert_eq!(u, Unit::Bytes);
        let r = find(&rows, "near_valid_overlapped/ResponseAccumulator/65536").unwrap();
        assert!(close(r.median_ns, 134.5e3));
        let r = find(&rows, "noise_input/CommandAccumulator/65536").unwrap();
        assert!(close(r.median_rate.unwrap().0, 1.158e9));
    }

    #[test]
    fn garbage_gives_no_rows_and_no_panic() {
        assert!(parse("").is_empty());
        assert!(parse("error: could not compile\n│││\n├─ x │ │\n  1.0 MB/s").is_empty());
        assert_eq!(time_ns("3 fortnights"), None);
        assert_eq!(rate("3 MB/h"), None);
        // A leaf without a counter keeps its time and has no rate.
        let rows = parse("root   fastest │ slowest │ median │ mean\n╰─ a  1 ns │ 2 ns │ 1.5 ns │ 1.5 ns │ 1 │ 1\n");
        assert_eq!(rows.len(), 1);
        assert!(close(rows[0].median_ns, 1.5));
        assert_eq!(rows[0].median_rate, None);
    }
}

/// The figures of one divan bench run.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// divan samples per benchmark.
    pub samples: u32,
    /// Every benchmark's medians.
    pub rows: Vec<Row>,
    /// divan's output.
    pub raw: String,
}

/// The divan options of a run of `samples` samples.
pub fn args(samples: u32) -> Vec<String> {
    vec!["--sample-count".into(), samples.to_string()]
}

/// Runs `cargo bench -p PACKAGE --bench BENCH` with 200 samples (20 with
/// `--quick`) and parses what divan prints.
///
/// # Errors
/// The bench fails, takes over 45 minutes, or prints no figures.
pub fn run(ctx: &super::Ctx, package: &str, bench: &str) -> anyhow::Result<Figures> {
    let samples: u32 = if ctx.quick { 20 } else { 200 };
    let raw = super::proc::output(
        crate::util::cargo()
            .args(["bench", "-q", "-p", package, "--bench", bench, "--"])
            .args(args(samples)),
        std::time::Duration::from_secs(45 * 60),
    )?;
    let rows = parse(&raw);
    if rows.is_empty() {
        anyhow::bail!("no figures in the output of the {bench} bench:\n{raw}");
    }
    Ok(Figures { samples, rows, raw })
}
