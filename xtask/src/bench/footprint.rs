//! Firmware flash and RAM on a Cortex-M4F, measured as `cargo xtask
//! footprint` does ([`crate::footprint`]), reported beside the budgets.

use super::md::{self, f, Align, Table};
use super::{proc, Ctx, Measured};
use crate::footprint::{self as fp, Figures};
use crate::util;
use anyhow::Result;
use std::time::Duration;

/// The section's heading.
pub const TITLE: &str = "Firmware footprint";

/// Builds the image and sizes it; a budget overrun is a figure here, not
/// a failure (`cargo xtask footprint` fails on it).
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    let size = match ctx.need(fp::tools())? {
        Ok(s) => s,
        Err(why) => return Ok(Measured::NotMeasured { why }),
    };
    proc::run(
        util::cargo().args([
            "build",
            "-q",
            "-p",
            "roverhat-firmware",
            "--example",
            "footprint",
            "--target",
            fp::TARGET,
            "--profile",
            fp::PROFILE,
        ]),
        Duration::from_secs(45 * 60),
    )?;
    let elf = util::target_dir()
        .join(fp::TARGET)
        .join(fp::PROFILE)
        .join("examples/footprint");
    let mut figures = fp::measure(
        &size,
        &elf,
        "core on stub hardware (examples/footprint)",
        15,
    )?;
    figures.flash_budget = fp::FLASH_BUDGET;
    figures.ram_budget = fp::RAM_BUDGET;
    Ok(Measured::Measured(figures))
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(&format!(
        "The firmware core with stub hardware, built for a Cortex-M4F (`{}`) with the \
         workspace's `{}` profile, sized by `llvm-size`: flash = text + data, RAM = data + \
         bss (without the stack).",
        fp::TARGET,
        fp::PROFILE
    ));
    s.push_str(&md::commands(&["cargo xtask footprint"]));
    let kib = |b: u64| f(b as f64 / 1024.0, 1);
    let mut t = Table::aligned(
        &["", "bytes", "KiB", "budget, KiB", "used of budget", "goal"],
        vec![
            Align::Left,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Left,
        ],
    );
    for (name, bytes, budget) in [
        ("flash", fig.flash, fig.flash_budget),
        ("RAM", fig.ram, fig.ram_budget),
    ] {
        let used = if budget > 0 {
            format!("{} %", f(bytes as f64 / budget as f64 * 100.0, 0))
        } else {
            String::new()
        };
        t.row([
            name.to_string(),
            bytes.to_string(),
            kib(bytes),
            kib(budget),
            used,
            format!("within budget: {}", md::verdict(bytes < budget)),
        ]);
    }
    s.push_str(&t.render());
    s.push_str(&md::details("cargo xtask footprint output", &fp::text(fig)));
    s
}
