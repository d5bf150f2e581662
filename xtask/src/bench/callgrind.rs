//! Instructions per operation under `valgrind --tool=callgrind`: each
//! example runs its operation N times, once with N = 0 and once with
//! N = 1000; the difference over 1000 cancels start-up.

use super::md::{self, code, f, Table, SHOWN_EXAMPLES};
use super::{proc, Ctx, Measured};
use crate::util;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::process::Command;
use std::time::Duration;

/// The section's heading.
pub const TITLE: &str = "Instruction counts (callgrind)";

/// Operations a run counts.
pub const N: u64 = 1000;

/// An example, its package and what one operation is.
struct Example {
    name: &'static str,
    package: &'static str,
    operation: &'static str,
    /// Its inputs: name and what it exercises.
    inputs: &'static [(&'static str, &'static str)],
}

const DECODE: Example = Example {
    name: "callgrind_decode",
    package: "roverhat-protocol",
    operation: "`CommandFrame::parse` + `Command::decode`",
    inputs: &[
        ("nop", "no mailbox"),
        ("set_motor1", "one throttle"),
        ("set_all_finite", "four throttles and timeouts (0x0014)"),
    ],
};

const FIRMWARE: Example = Example {
    name: "callgrind_command",
    package: "roverhat-firmware",
    operation: "firmware: 27 bytes in, 39-byte response out",
    inputs: &[
        (
            "set_motor1",
            "alternates +50 % and -50 %: the motors change every command",
        ),
        ("nop", "nothing to do"),
        ("nop_telemetry", "the sensors sampled into every response"),
    ],
};

const ACCUMULATOR: Example = Example {
    name: "callgrind_accumulator",
    package: "roverhat-protocol",
    operation: "accumulator: 1 KiB fed, events drained",
    inputs: &[
        ("noise_command", "`CommandAccumulator`, random bytes"),
        (
            "preambles_command",
            "`CommandAccumulator`, `EF BE AD DE` repeated: a rejected candidate every 4 bytes (D3)",
        ),
        (
            "near_valid_command",
            "`CommandAccumulator`, a false candidate overlapped by a real frame that starts inside it (D3)",
        ),
        (
            "valid_command",
            "`CommandAccumulator`, valid frames back to back",
        ),
        ("noise_response", "`ResponseAccumulator`, random bytes"),
        (
            "preambles_response",
            "`ResponseAccumulator`, `EF BE AD DE` repeated",
        ),
        (
            "near_valid_response",
            "`ResponseAccumulator`, a false candidate overlapped by a real frame",
        ),
        (
            "valid_response",
            "`ResponseAccumulator`, valid frames back to back",
        ),
    ],
};

const EXAMPLES: [&Example; 3] = [&DECODE, &FIRMWARE, &ACCUMULATOR];

impl Figures {
    /// Instructions per operation of one example's input.
    pub fn per_op(&self, example: &str, input: &str) -> Option<f64> {
        self.rows
            .iter()
            .find(|r| r.example == example && r.input == input)
            .map(|r| r.per_op(self.n))
    }

    /// Of each accumulator, noise's instructions over those of its
    /// costliest adversarial input (back-to-back preambles or near-valid
    /// candidates, whichever were measured): the throughput ratio the
    /// machine's load cannot touch, and that input.
    pub fn accumulator_ratios(&self) -> Vec<(&'static str, f64, &'static str)> {
        [
            ("command", "CommandAccumulator"),
            ("response", "ResponseAccumulator"),
        ]
        .into_iter()
        .filter_map(|(acc, name)| {
            let noise = self.per_op(ACCUMULATOR.name, &format!("noise_{acc}"))?;
            let (kind, worst) = ["preambles", "near_valid"]
                .into_iter()
                .filter_map(|kind| {
                    let ir = self.per_op(ACCUMULATOR.name, &format!("{kind}_{acc}"))?;
                    Some((kind, ir))
                })
                .max_by(|a, b| a.1.total_cmp(&b.1))?;
            (worst > 0.0).then(|| (name, noise / worst, kind))
        })
        .collect()
    }
}

/// The inputs a run measures, by example.
fn inputs(quick: bool, ex: &Example) -> Vec<&'static str> {
    let all: Vec<&str> = ex.inputs.iter().map(|(n, _)| *n).collect();
    if !quick {
        return all;
    }
    // The headline runs: the largest decode, the motor command, the
    // accumulator's worst case and its denominator.
    let keep: &[&str] = if ex.name == DECODE.name {
        &["set_all_finite"]
    } else if ex.name == ACCUMULATOR.name {
        &[
            "noise_response",
            "preambles_response",
            "near_valid_response",
        ]
    } else {
        &["set_motor1"]
    };
    all.into_iter().filter(|n| keep.contains(n)).collect()
}

/// One measured operation.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Row {
    /// The example binary.
    pub example: String,
    /// Its input.
    pub input: String,
    /// Total Ir with N = 0.
    pub ir0: u64,
    /// Total Ir with N = [`N`].
    pub ir1: u64,
}

impl Row {
    /// Instructions per operation.
    pub fn per_op(&self, n: u64) -> f64 {
        (self.ir1 as f64 - self.ir0 as f64) / n as f64
    }
}

/// The figures.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// Operations of the second run.
    pub n: u64,
    /// `valgrind --version`.
    pub valgrind: String,
    /// Every operation measured.
    pub rows: Vec<Row>,
}

/// The total instructions of a callgrind out file: its `summary:` line,
/// else its last `totals:` line.
pub fn total_ir(out_file: &str) -> Option<u64> {
    let field = |l: &str, key: &str| {
        l.strip_prefix(key)
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
    };
    out_file
        .lines()
        .find_map(|l| field(l, "summary:"))
        .or_else(|| out_file.lines().rev().find_map(|l| field(l, "totals:")))
}

/// valgrind, installed with apt when missing and root.
fn valgrind() -> Result<String> {
    if !util::have("valgrind") {
        util::apt_install(&["valgrind"]).context("valgrind is needed")?;
    }
    let v = proc::output(
        Command::new("valgrind").arg("--version"),
        Duration::from_secs(30),
    )?;
    Ok(v.trim().to_string())
}

fn run_once(ctx: &Ctx, bin: &std::path::Path, n: u64, input: &str) -> Result<u64> {
    let out = ctx.work.join(format!("callgrind.{input}.{n}.out"));
    let c = proc::capture(
        Command::new("valgrind")
            .args(["-q", "--tool=callgrind"])
            .arg(format!("--callgrind-out-file={}", out.display()))
            .arg(bin)
            .arg(n.to_string())
            .arg(input),
        Duration::from_secs(10 * 60),
    )?;
    if !c.status.success() {
        bail!(
            "valgrind {} {n} {input} failed ({}): {}",
            bin.display(),
            c.status,
            c.stderr.trim()
        );
    }
    let text =
        std::fs::read_to_string(&out).with_context(|| format!("cannot read {}", out.display()))?;
    total_ir(&text).with_context(|| format!("no summary: line in {}", out.display()))
}

/// Builds the examples and counts.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    let valgrind = match ctx.need(valgrind())? {
        Ok(v) => v,
        Err(why) => return Ok(Measured::NotMeasured { why }),
    };
    let examples = util::target_dir().join("release/examples");
    let mut rows = Vec::new();
    for ex in EXAMPLES {
        proc::build_example(ex.package, ex.name)?;
        let bin = examples.join(ex.name);
        for input in inputs(ctx.quick, ex) {
            rows.push(Row {
                example: ex.name.into(),
                input: input.into(),
                ir0: run_once(ctx, &bin, 0, input)?,
                ir1: run_once(ctx, &bin, N, input)?,
            });
        }
    }
    Ok(Measured::Measured(Figures {
        n: N,
        valgrind,
        rows,
    }))
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let n = fig.n;
    let mut s = md::para(&format!(
        "Instructions executed (callgrind's total `Ir`, {}), which do not depend on the \
         machine's load. Each example runs its operation N times; it is run with N = 0 \
         and N = {n}, and the difference divided by {n}, so start-up (and the device's \
         boot) cancels out. Built with the release profile.",
        fig.valgrind
    ));
    let mut t = Table::aligned(
        &[
            "operation",
            "input",
            "what it exercises",
            "Ir, N = 0",
            &format!("Ir, N = {n}"),
            "Ir per operation",
        ],
        vec![
            md::Align::Left,
            md::Align::Left,
            md::Align::Left,
            md::Align::Right,
            md::Align::Right,
            md::Align::Right,
        ],
    );
    let mut cmds: Vec<String> = Vec::new();
    for ex in EXAMPLES {
        cmds.push(format!(
            "cargo build --release -p {} --example {}",
            ex.package, ex.name
        ));
    }
    for r in &fig.rows {
        let Some(ex) = EXAMPLES.iter().find(|e| e.name == r.example) else {
            continue;
        };
        let what = ex
            .inputs
            .iter()
            .find(|(i, _)| *i == r.input)
            .map_or("", |(_, w)| *w);
        t.row([
            ex.operation.to_string(),
            code(&r.input),
            what.to_string(),
            r.ir0.to_string(),
            r.ir1.to_string(),
            f(r.per_op(n), 1),
        ]);
        for k in [0, n] {
            cmds.push(format!(
                "valgrind --tool=callgrind --callgrind-out-file=cg.out {SHOWN_EXAMPLES}/{} {k} {}",
                r.example, r.input
            ));
        }
    }
    s.push_str(&t.render());
    s.push_str(&md::para(
        "Each row comes from two of these runs, the total read from the `summary:` line \
         of the out file (`grep '^summary:' cg.out`):",
    ));
    s.push_str(&md::commands(&cmds));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn totals_from_out_files() {
        let file = "# callgrind format\nversion: 1\ncmd: x 0 nop\nevents: Ir\nfl=(1) a.rs\nfn=(1) main\n3 12\ntotals: 299411\nsummary: 299411\n";
        assert_eq!(total_ir(file), Some(299_411));
        // Older files carry only totals.
        assert_eq!(total_ir("events: Ir\ntotals: 17\n"), Some(17));
        assert_eq!(total_ir("events: Ir\nsummary: lots\n"), None);
        assert_eq!(total_ir(""), None);
    }

    #[test]
    fn quick_runs_only_the_headline_inputs() {
        assert_eq!(inputs(true, &DECODE), ["set_all_finite"]);
        assert_eq!(inputs(true, &FIRMWARE), ["set_motor1"]);
        assert_eq!(inputs(false, &FIRMWARE).len(), 3);
        let r = Row {
            example: "x".into(),
            input: "y".into(),
            ir0: 300,
            ir1: 1300,
        };
        assert_eq!(r.per_op(1000), 1.0);
    }
}
