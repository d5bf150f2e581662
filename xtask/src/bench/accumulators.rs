//! Frame accumulator throughput (divan, `crates/protocol/benches/accumulators.rs`).

use super::divan;
use super::md::{self, code, f, Align, Table};
use super::{Ctx, Measured};
use anyhow::Result;

/// The section's heading.
pub const TITLE: &str = "Frame accumulator throughput";

/// The input kinds, as the bench names them, with what each feeds.
pub const KINDS: [(&str, &str); 4] = [
    ("noise_input", "random bytes"),
    ("valid_frames", "valid frames back to back"),
    (
        "preambles_back_to_back",
        "`EF BE AD DE` repeated: a false candidate every 4 bytes, rejected, the next one starting inside it (D3)",
    ),
    (
        "near_valid_overlapped",
        "a preamble and a body with a wrong checksum, each overlapped by a real frame that begins inside it",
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

/// The figures: one divan run.
pub type Figures = divan::Figures;

impl Figures {
    /// Median bytes a second of one kind, accumulator and size.
    pub fn rate(&self, kind: &str, acc: &str, size: u64) -> Option<f64> {
        divan::find(&self.rows, &format!("{kind}/{acc}/{size}"))
            .and_then(|r| r.median_rate)
            .map(|(v, _)| v)
    }

    /// The slowest kind against noise at 1 MiB: (ratio, kind, accumulator).
    pub fn slowest(&self) -> Option<(f64, &'static str, &'static str)> {
        let mut worst: Option<(f64, &str, &str)> = None;
        for acc in ACCUMULATORS {
            let Some(noise) = self.rate("noise_input", acc, BIG) else {
                continue;
            };
            for (kind, _) in KINDS {
                if let Some(b) = self.rate(kind, acc, BIG) {
                    let r = b / noise;
                    if worst.is_none_or(|w| r < w.0) {
                        worst = Some((r, kind, acc));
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
            for (kind, _) in KINDS {
                if let (Some(s), Some(b)) = (self.rate(kind, acc, SMALL), self.rate(kind, acc, BIG))
                {
                    let d = (b / s - 1.0).abs();
                    if widest.is_none_or(|w| d > w.0) {
                        widest = Some((d, kind, acc));
                    }
                }
            }
        }
        widest
    }
}

/// Runs the bench.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    divan::run(ctx, "roverhat-protocol", "accumulators").map(Measured::Measured)
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(&format!(
        "Bytes per second through `CommandAccumulator` and `ResponseAccumulator` \
         (fed the whole input, frames drained), median of {} samples, MB = 10^6 bytes. \
         The inputs are seeded, the same bytes every run:",
        fig.samples
    ));
    for (kind, what) in KINDS {
        s.push_str(&format!("- {}: {what};\n", code(kind)));
    }
    s.push('\n');
    s.push_str(&md::commands(&[format!(
        "cargo bench -p roverhat-protocol --bench accumulators -- {}",
        divan::args(fig.samples).join(" ")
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
        for (kind, _) in KINDS {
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
    let mut t = Table::aligned(
        &["figure", "input", "value", "goal"],
        vec![Align::Left, Align::Left, Align::Right, Align::Left],
    );
    if let Some((r, kind, acc)) = fig.slowest() {
        t.row([
            "slowest input against `noise_input` (1 MiB): throughput, time per byte".to_string(),
            format!("{} ({})", code(kind), code(acc)),
            format!("{} and {}x", f(r, 2), f(1.0 / r, 1)),
            String::new(),
        ]);
    }
    if let Some((d, kind, acc)) = fig.widest_spread() {
        t.row([
            "largest change of throughput from 64 KiB to 1 MiB (16x the input)".to_string(),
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
    s.push_str(&md::details("divan output", &fig.raw));
    s
}
