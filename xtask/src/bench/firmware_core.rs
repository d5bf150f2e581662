//! Commands per second through the firmware core on the host (divan,
//! `crates/firmware/benches/device.rs`).

use super::divan;
use super::md::{self, code, f, Table};
use super::{wire, Ctx, Measured};
use anyhow::Result;

/// The section's heading.
pub const TITLE: &str = "Firmware core on the host";

/// The benchmarks, as the bench names them.
pub const COMMANDS: [&str; 3] = ["set_motor1", "nop", "nop_with_telemetry"];

/// The figures: one divan run.
pub type Figures = divan::Figures;

/// Runs the bench.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    divan::run(ctx, "roverhat-firmware", "device").map(Measured::Measured)
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(&format!(
        "One command end to end through `Device` on a stub board: the 27-byte frame in \
         via `Device::handle(now, Input::Uart(..))`, every output drained with \
         `poll_output`, the 39-byte response among them. Median of {} samples, on this \
         host's CPU (not a Cortex-M).",
        fig.samples
    ));
    s.push_str(&md::commands(&[format!(
        "cargo bench -p roverhat-firmware --bench device -- {}",
        divan::args(fig.samples).join(" ")
    )]));
    let limit = wire::rate();
    let mut t = Table::new(&[
        "command",
        "ns per command",
        "commands/s",
        &format!("times the wire limit of D23 ({}/s)", f(limit, 1)),
    ]);
    for name in COMMANDS {
        match divan::find(&fig.rows, name) {
            Some(r) => {
                let rate = r.median_rate.map(|(v, _)| v);
                t.row([
                    code(name),
                    f(r.median_ns, 0),
                    rate.map(|v| format!("{} million", f(v / 1e6, 2)))
                        .unwrap_or_default(),
                    md::opt(rate.map(|v| v / limit), 0),
                ])
            }
            None => t.row([code(name), "missing".into()]),
        };
    }
    s.push_str(&t.render());
    s.push_str(&md::para(&format!(
        "Wire limit of D23 (a calculation): {}.",
        wire::formula()
    )));
    s.push_str(&md::details("divan output", &fig.raw));
    s
}
