//! Firmware flash and RAM on a Cortex-M4F, measured as `cargo xtask
//! footprint` does ([`crate::footprint`]) for both of its images: the core
//! on stub hardware (the minimal board of `examples/footprint`) and the
//! board image that QEMU runs (`boards/qemu-mps2-an386`), each beside its
//! budgets; and as `cargo xtask nrf` does, the nRF52840 image
//! (`boards/nrf52840`).

use super::md::{self, f, Align, Table};
use super::{proc, Ctx, Measured};
use crate::footprint as fp;
use crate::{nrf, qemu, util};
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The figures of both images.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// The core on stub hardware (`examples/footprint`).
    pub minimal: fp::Figures,
    /// The board image of `boards/qemu-mps2-an386`.
    pub board: fp::Figures,
    /// The nRF52840 image of `boards/nrf52840` (absent from figures of
    /// before it existed).
    #[serde(default)]
    pub nrf: Option<fp::Figures>,
}

/// The section's heading.
pub const TITLE: &str = "Firmware footprint";

/// Builds the images and sizes them; a budget overrun is a figure here,
/// not a failure (`cargo xtask footprint` fails on it).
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
    let mut minimal = fp::measure(
        &size,
        &elf,
        "core on stub hardware (examples/footprint)",
        15,
    )?;
    minimal.flash_budget = fp::FLASH_BUDGET;
    minimal.ram_budget = fp::RAM_BUDGET;
    let board_elf = qemu::build_with(|cmd| proc::run(cmd, Duration::from_secs(45 * 60)))?;
    let board = qemu::footprint_of(&size, &board_elf, 15)?;
    let nrf = match ctx.need(nrf::tools())? {
        Ok(()) => {
            let elf = nrf::build_with(|cmd| proc::run(cmd, Duration::from_secs(45 * 60)))?;
            Some(nrf::footprint_of(&size, &elf, 15)?)
        }
        Err(_) => None,
    };
    Ok(Measured::Measured(Figures {
        minimal,
        board,
        nrf,
    }))
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(&format!(
        "Three images built for a Cortex-M4F (`{}`), sized by `llvm-size`: flash = text + \
         data, RAM = data + bss (without the stack). The minimal board is the firmware \
         core with stub hardware (`crates/firmware/examples/footprint.rs`, the \
         workspace's `{}` profile); the board image is the core with its drivers as \
         QEMU runs it (`{}`, release); the nRF52840 image is the core with its \
         drivers, embassy and the BLE stack on the SoftDevice Controller (`{}`, release, \
         `cargo xtask nrf`).",
        fp::TARGET,
        fp::PROFILE,
        qemu::BOARD_DIR,
        nrf::BOARD_DIR
    ));
    s.push_str(&md::commands(&["cargo xtask footprint", "cargo xtask nrf"]));
    let kib = |b: u64| f(b as f64 / 1024.0, 1);
    let mut t = Table::aligned(
        &[
            "image",
            "",
            "bytes",
            "KiB",
            "budget, KiB",
            "used of budget",
            "goal",
        ],
        vec![
            Align::Left,
            Align::Left,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Left,
        ],
    );
    let images = [
        Some(("minimal board", &fig.minimal)),
        Some(("QEMU board image", &fig.board)),
        fig.nrf.as_ref().map(|n| ("nRF52840 image", n)),
    ];
    for (label, img) in images.into_iter().flatten() {
        for (name, bytes, budget) in [
            ("flash", img.flash, img.flash_budget),
            ("RAM", img.ram, img.ram_budget),
        ] {
            let used = if budget > 0 {
                format!("{} %", f(bytes as f64 / budget as f64 * 100.0, 0))
            } else {
                String::new()
            };
            t.row([
                label.to_string(),
                name.to_string(),
                bytes.to_string(),
                kib(bytes),
                kib(budget),
                used,
                format!("within budget: {}", md::verdict(bytes < budget)),
            ]);
        }
    }
    s.push_str(&t.render());
    s.push_str(&md::details(
        "cargo xtask footprint output, minimal board",
        &fp::text(&fig.minimal),
    ));
    s.push_str(&md::details(
        "cargo xtask footprint output, QEMU board image",
        &fp::text(&fig.board),
    ));
    if let Some(n) = &fig.nrf {
        s.push_str(&md::details(
            "cargo xtask nrf output, nRF52840 image",
            &fp::text(n),
        ));
    }
    s
}
