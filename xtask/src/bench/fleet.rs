//! Twins through one local mosquitto, each with its MQTT bridge, beside
//! one bridge alone: the measurement of `cargo xtask bench-fleet`
//! ([`crate::fleet`]), run with the bench's release `rover`.

use super::md;
use super::{link, Ctx, Measured};
use crate::fleet::{self, Args, Report};
use anyhow::Result;

/// The section's heading.
pub const TITLE: &str = "Fleet over MQTT (mosquitto)";

/// Twins in the fleet run.
pub const TWINS: u32 = 100;

/// The options the section runs the task with.
pub fn args(quick: bool) -> Args {
    Args {
        n: TWINS,
        rate: 10.0,
        seconds: if quick { 3 } else { 10 },
        largest: false,
        max_n: 3200,
    }
}

/// Measures one bridge alone, then the fleet.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Report>> {
    if let Err(why) = ctx.need(fleet::tools())? {
        return Ok(Measured::NotMeasured { why });
    }
    let rover = link::rover(ctx)?;
    Ok(Measured::Measured(fleet::measure(
        &args(ctx.quick),
        &rover,
    )?))
}

/// The section's body.
pub fn render(r: &Report) -> String {
    let n = r.runs.iter().map(|r| r.n).max().unwrap_or(0);
    let mut s = md::para(&format!(
        "A mosquitto of its own on a loopback port; first `rover --sim bridge` (one \
         twin, one bridge), then `rover sim --fleet {n}` ({n} twins in one process, each \
         with its bridge), each publishing telemetry at {} Hz. A subscriber in the task \
         takes every `roverhat/+/telemetry` message for {} s after a warm-up: loss from \
         gaps in each rover's `seq`, latency from the reading's `t` to the subscriber.",
        r.rate_hz, r.seconds
    ));
    s.push_str(&md::commands(&[
        format!(
            "cargo xtask bench-fleet --n {n} --rate {} --seconds {}",
            r.rate_hz, r.seconds
        ),
        "# target/bench/fleet.json holds the figures".into(),
    ]));
    s.push_str(&fleet::table(&r.runs));
    s.push('\n');
    let mut bar = md::Table::new(&["run", &format!("bar: {}", r.bar)]);
    for run in &r.runs {
        bar.row([run.label.clone(), md::verdict(run.passes()).to_string()]);
    }
    s.push_str(&bar.render());
    let broker = if r.broker.is_empty() {
        "mosquitto (version unknown)"
    } else {
        &r.broker
    };
    s.push_str(&md::para(&format!("{broker}; {} cores.", r.cores)));
    s
}
