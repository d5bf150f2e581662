//! Frame accumulator throughput: divan (`crates/protocol/benches/accumulators.rs`)
//! and interleaved rounds (`crates/protocol/examples/accumulator_rounds.rs`),
//! from which the ratios are taken.

use super::divan;
use super::md::{self, code, f, Align, Table};
use super::{proc, Ctx, Measured};
use crate::util;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The section's heading.
pub const TITLE: &str = "Frame accumulator throughput";

/// The input kinds, as the bench names them, with what each feeds and the
/// name the interleaved rounds give it.
pub const KINDS: [(&str, &str, &str); 4] = [
    ("noise_input", "random bytes", "noise"),
    ("valid_frames", "valid frames back to back", "valid"),
    (
        "preambles_back_to_back",
        "`EF BE AD DE` repeated: a false candidate every 4 bytes, rejected, the next one starting inside it (D3)",
        "preambles",
    ),
    (
        "near_valid_overlapped",
        "a preamble and a body with a wrong checksum, each overlapped by a real frame that begins inside it",
        "near_valid",
    ),
];
/// The accumulators.
pub const ACCUMULATORS: [&str; 2] = ["CommandAccumulator", "ResponseAccumulator"];
/// The two input sizes, bytes.
pub const SMALL: u64 = 64 * 1024;
/// The large input, bytes.
pub const BIG: u64 = 1024 * 1024;
/// Most the throughput of one input kind may change from 64 KiB to 1 MiB
/// for the time per byte to count as constant.
pub const SCALING_GOAL: f64 = 0.10;
/// The interleaved rounds' example.
pub const ROUNDS_EXAMPLE: &str = "accumulator_rounds";

/// The figures: one divan run and, when they ran, the interleaved rounds.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// The divan run.
    #[serde(flatten)]
    pub divan: divan::Figures,
    /// The interleaved rounds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rounds: Option<Rounds>,
}

/// What `accumulator_rounds` printed: every input timed once a round.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Rounds {
    /// Rounds run.
    pub rounds: u32,
    /// One input of one accumulator each.
    pub series: Vec<Series>,
}

/// One input of one accumulator over the rounds.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Series {
    /// `CommandAccumulator` or `ResponseAccumulator`.
    pub accumulator: String,
    /// The kind (the third name in [`KINDS`]).
    pub input: String,
    /// Its length.
    pub bytes: u64,
    /// Frames one feeding yields.
    pub frames: u64,
    /// Candidates it drops.
    pub drops: u64,
    /// Its time in each round, ns.
    pub ns: Vec<u64>,
}

impl Rounds {
    fn series(&self, acc: &str, kind: &str, size: u64) -> Option<&Series> {
        self.series
            .iter()
            .find(|s| s.accumulator == acc && s.input == kind && s.bytes == size)
    }

    /// The median over rounds of `f(a, b)`, `a` and `b` the two series'
    /// times of one round.
    fn paired(a: &Series, b: &Series, f: impl Fn(f64, f64) -> f64) -> Option<f64> {
        let v =
            a.ns.iter()
                .zip(&b.ns)
                .filter(|(x, y)| **x > 0 && **y > 0)
                .map(|(x, y)| f(*x as f64, *y as f64))
                .collect();
        super::link::median(v)
    }

    /// Bytes a second of one kind, accumulator and size: the median time.
    pub fn rate(&self, kind: &str, acc: &str, size: u64) -> Option<f64> {
        let s = self.series(acc, kind, size)?;
        let ns = super::link::median(s.ns.iter().map(|n| *n as f64).collect())?;
        (ns > 0.0).then(|| size as f64 / ns * 1e9)
    }

    /// Throughput of `kind` over noise's at 1 MiB: the median over rounds
    /// of noise's time over the kind's.
    pub fn ratio(&self, kind: &str, acc: &str) -> Option<f64> {
        let noise = self.series(acc, "noise", BIG)?;
        let this = self.series(acc, kind, BIG)?;
        Self::paired(noise, this, |n, t| n / t)
    }

    /// Throughput at 1 MiB over throughput at 64 KiB: the median over
    /// rounds.
    pub fn scaling(&self, kind: &str, acc: &str) -> Option<f64> {
        let small = self.series(acc, kind, SMALL)?;
        let big = self.series(acc, kind, BIG)?;
        Self::paired(small, big, |s, b| (s / SMALL as f64) / (b / BIG as f64))
    }
}

impl Figures {
    /// Median bytes a second of one kind, accumulator and size (divan).
    pub fn rate(&self, kind: &str, acc: &str, size: u64) -> Option<f64> {
        divan::find(&self.divan.rows, &format!("{kind}/{acc}/{size}"))
            .and_then(|r| r.median_rate)
            .map(|(v, _)| v)
    }

    /// Throughput of `kind` over noise's at 1 MiB: from the interleaved
    /// rounds when they ran, else from divan's medians.
    fn ratio(&self, (kind, _, short): (&str, &str, &str), acc: &str) -> Option<f64> {
        match &self.rounds {
            Some(r) => r.ratio(short, acc),
            None => Some(self.rate(kind, acc, BIG)? / self.rate("noise_input", acc, BIG)?),
        }
    }

    /// Throughput at 1 MiB over 64 KiB, from the rounds when they ran.
    fn scaling(&self, (kind, _, short): (&str, &str, &str), acc: &str) -> Option<f64> {
        match &self.rounds {
            Some(r) => r.scaling(short, acc),
            None => Some(self.rate(kind, acc, BIG)? / self.rate(kind, acc, SMALL)?),
        }
    }

    /// The slowest kind against noise at 1 MiB: (ratio, kind, accumulator).
    pub fn slowest(&self) -> Option<(f64, &'static str, &'static str)> {
        let mut worst: Option<(f64, &str, &str)> = None;
        for acc in ACCUMULATORS {
            for k in KINDS {
                if let Some(r) = self.ratio(k, acc) {
                    if worst.is_none_or(|w| r < w.0) {
                        worst = Some((r, k.0, acc));
                    }
                }
            }
        }
        worst
    }

    /// The largest change of throughput from 64 KiB to 1 MiB:
    /// (|1 MiB / 64 KiB - 1|, kind, accumulator).
    pub fn widest_spread(&self) -> Option<(f64, &'static str, &'static str)> {
        let mut widest: Option<(f64, &str, &str)> = None;
        for acc in ACCUMULATORS {
            for k in KINDS {
                if let Some(x) = self.scaling(k, acc) {
                    let d = (x - 1.0).abs();
                    if widest.is_none_or(|w| d > w.0) {
                        widest = Some((d, k.0, acc));
                    }
                }
            }
        }
        widest
    }
}

/// Runs the divan bench, then the interleaved rounds.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    let divan = divan::run(ctx, "roverhat-protocol", "accumulators")?;
    let n: u32 = if ctx.quick { 21 } else { 101 };
    let out = proc::output(
        util::cargo()
            .args(["run", "-q", "--release", "-p", "roverhat-protocol"])
            .args(["--example", ROUNDS_EXAMPLE, "--"])
            .arg(n.to_string()),
        Duration::from_secs(30 * 60),
    )?;
    let rounds = parse_rounds(&out)?;
    if rounds.rounds != n || rounds.series.iter().any(|s| s.ns.len() != n as usize) {
        bail!("{ROUNDS_EXAMPLE} printed other than {n} rounds of every input");
    }
    Ok(Measured::Measured(Figures {
        divan,
        rounds: Some(rounds),
    }))
}

/// The example's JSON.
pub fn parse_rounds(text: &str) -> Result<Rounds> {
    serde_json::from_str(text.trim())
        .with_context(|| format!("{ROUNDS_EXAMPLE} printed no figures"))
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(&format!(
        "Bytes per second through `CommandAccumulator` and `ResponseAccumulator` \
         (fed the whole input, frames drained), median of {} samples, MB = 10^6 bytes. \
         The inputs are seeded, the same bytes every run \
         (`crates/protocol/benches/inputs/mod.rs`):",
        fig.divan.samples
    ));
    for (kind, what, _) in KINDS {
        s.push_str(&format!("- {}: {what};\n", code(kind)));
    }
    s.push('\n');
    s.push_str(&md::commands(&[format!(
        "cargo bench -p roverhat-protocol --bench accumulators -- {}",
        divan::args(fig.divan.samples).join(" ")
    )]));
    for acc in ACCUMULATORS {
        s.push_str(&format!("### {acc}\n\n"));
        let mut t = Table::new(&[
            "input",
            "64 KiB, MB/s",
            "1 MiB, MB/s",
            "1 MiB / 64 KiB",
            "/ noise_input (1 MiB)",
        ]);
        let noise = fig.rate("noise_input", acc, BIG);
        for (kind, _, _) in KINDS {
            match (fig.rate(kind, acc, SMALL), fig.rate(kind, acc, BIG), noise) {
                (Some(a), Some(b), Some(n)) => t.row([
                    code(kind),
                    f(a / 1e6, 0),
                    f(b / 1e6, 0),
                    f(b / a, 2),
                    f(b / n, 2),
                ]),
                _ => t.row([code(kind), "missing".into()]),
            };
        }
        s.push_str(&t.render());
    }
    if let Some(r) = &fig.rounds {
        s.push_str(&rounds_table(r));
    }
    let mut t = Table::aligned(
        &["figure", "input", "value", "goal"],
        vec![Align::Left, Align::Left, Align::Right, Align::Left],
    );
    if let Some((r, kind, acc)) = fig.slowest() {
        t.row([
            format!(
                "slowest input against `noise_input` (1 MiB{}): throughput, time per byte",
                from(fig)
            ),
            format!("{} ({})", code(kind), code(acc)),
            format!("{} and {}x", f(r, 2), f(1.0 / r, 1)),
            String::new(),
        ]);
    }
    if let Some((d, kind, acc)) = fig.widest_spread() {
        t.row([
            format!(
                "largest change of throughput from 64 KiB to 1 MiB (16x the input{})",
                from(fig)
            ),
            format!("{} ({})", code(kind), code(acc)),
            format!("{} %", f(d * 100.0, 0)),
            format!(
                "at most {} % (constant time per byte): {}",
                f(SCALING_GOAL * 100.0, 0),
                md::verdict(d <= SCALING_GOAL)
            ),
        ]);
    }
    s.push_str(&t.render());
    s.push_str(&md::details("divan output", &fig.divan.raw));
    s
}

/// Where the summary's figures come from.
fn from(fig: &Figures) -> &'static str {
    if fig.rounds.is_some() {
        ", interleaved rounds"
    } else {
        ""
    }
}

/// The interleaved rounds' table.
fn rounds_table(r: &Rounds) -> String {
    let mut s = "### Interleaved rounds\n\n".to_string();
    s.push_str(&md::para(&format!(
        "The divan figures above time one input after another, seconds apart, and this \
         machine's speed changes for seconds at a time. So every ratio below is taken \
         from {} rounds that each time every input once (after one untimed pass, so \
         that the input is in the caches as in a benchmark that repeats it), in an order \
         that shifts by one each round: a ratio is the median over rounds of two times \
         taken milliseconds apart.",
        r.rounds
    )));
    s.push_str(&md::commands(&[format!(
        "cargo run --release -p roverhat-protocol --example {ROUNDS_EXAMPLE} -- {}",
        r.rounds
    )]));
    let mut t = Table::new(&[
        "accumulator",
        "input",
        "64 KiB, MB/s",
        "1 MiB, MB/s",
        "1 MiB / 64 KiB",
        "/ noise (1 MiB)",
    ]);
    for acc in ACCUMULATORS {
        for (_, _, kind) in KINDS {
            let mb = |size| r.rate(kind, acc, size).map(|v| f(v / 1e6, 0));
            t.row([
                code(acc),
                code(kind),
                mb(SMALL).unwrap_or_default(),
                mb(BIG).unwrap_or_default(),
                r.scaling(kind, acc).map(|v| f(v, 2)).unwrap_or_default(),
                r.ratio(kind, acc).map(|v| f(v, 2)).unwrap_or_default(),
            ]);
        }
    }
    s.push_str(&t.render());
    s
}
