//! Virtual over real time of the twin stepped as fast as it goes
//! (`crates/sim/examples/twin_speed.rs`).

use super::md::{self, f};
use super::{proc, Ctx, Measured};
use crate::util;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The section's heading.
pub const TITLE: &str = "Simulator speed factor";

/// The figures.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// Virtual seconds simulated.
    pub virtual_s: u64,
    /// Runs, each on a fresh twin; `factor` is their median.
    #[serde(default = "one")]
    pub runs: u32,
    /// Virtual over real seconds.
    pub factor: f64,
    /// The example's output.
    pub printed: String,
}

fn one() -> u32 {
    1
}

/// Runs of the example in one measurement: a run lasts a tenth of a second,
/// so one preemption moves a single run's figure, and the host's load
/// moves runs by a third for seconds at a time; the median of many moves
/// less.
pub const RUNS: u32 = 21;

/// The factor in the example's last line (`... speed factor 7146x`).
pub fn parse(printed: &str) -> Option<f64> {
    let last = printed.lines().rev().find(|l| !l.trim().is_empty())?;
    let (_, rest) = last.rsplit_once("speed factor ")?;
    rest.trim().strip_suffix('x')?.parse().ok()
}

/// Runs the example.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    let virtual_s: u64 = if ctx.quick { 60 } else { 600 };
    let printed = proc::output(
        util::cargo().args([
            "run",
            "-q",
            "--release",
            "-p",
            "roverhat-sim",
            "--example",
            "twin_speed",
            "--",
            &virtual_s.to_string(),
            &RUNS.to_string(),
        ]),
        Duration::from_secs(45 * 60),
    )?;
    let factor = parse(&printed)
        .with_context(|| format!("no speed factor in the output of twin_speed:\n{printed}"))?;
    Ok(Measured::Measured(Figures {
        virtual_s,
        runs: RUNS,
        factor,
        printed,
    }))
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(
        "Virtual seconds per real second of the whole twin (firmware core, plant physics, \
         BLE stack) stepped as fast as it goes, with a scripted host sending a command \
         every 10 ms of virtual time, telemetry on. The example drives `Twin` directly, \
         without the serve loop or a pseudo-terminal.",
    );
    s.push_str(&md::commands(&[format!(
        "cargo run --release -p roverhat-sim --example twin_speed -- {} {}",
        fig.virtual_s, fig.runs
    )]));
    let what = if fig.runs > 1 {
        format!(
            "the median of {} runs, each on a fresh twin (a run lasts about a tenth of a \
             second, so one preemption moves a single run's figure)",
            fig.runs
        )
    } else {
        "one run".to_string()
    };
    s.push_str(&md::para(&format!(
        "Speed factor: **{}x** real time, {what}. The example printed:",
        f(fig.factor, 0)
    )));
    s.push_str(&format!("```text\n{}\n```\n\n", fig.printed.trim_end()));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_from_the_last_line() {
        let out = "600 virtual s, 60000 commands (60000 answered SUCCESS) in 0.084 real s: speed factor 7146x\n";
        assert_eq!(parse(out), Some(7146.0));
        assert_eq!(
            parse("warming up\n60 virtual s ...: speed factor 12.5x\n\n"),
            Some(12.5)
        );
        let runs = "run 1 of 3: 600 virtual s ... speed factor 9000x\n\
                    run 2 of 3: 600 virtual s ... speed factor 11000x\n\
                    run 3 of 3: 600 virtual s ... speed factor 10000x\n\
                    median of 3 runs (9000x to 11000x): speed factor 10000x\n";
        assert_eq!(parse(runs), Some(10000.0));
        assert_eq!(parse("speed factor fast"), None);
        assert_eq!(parse(""), None);
    }
}
