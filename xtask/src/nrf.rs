//! `cargo xtask nrf`: the nRF52840 image (`boards/nrf52840`) as CI checks
//! it: formatted, built in release for `thumbv7em-none-eabihf` (also in
//! the UF2 bootloader's layout), clippy on the image and on the host tests
//! of its pure parts, those tests run on the host, and its footprint
//! against the budgets (384 KiB flash, 96 KiB RAM of the chip's 1 MiB and
//! 256 KiB).
//!
//! The board is a workspace of its own with its own lock file (its crate
//! set needs a newer Rust than the host workspace's `rust-version`, and its
//! target is not the host's). nrf-sdc generates its bindings with bindgen,
//! which needs `clang` and `libclang-dev`: installed with apt when root and
//! missing, a failure otherwise.

use crate::{footprint, util};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The board crate's directory.
pub const BOARD_DIR: &str = "boards/nrf52840";
/// Its binary.
const BOARD_BIN: &str = "roverhat-nrf52840";
/// Flash budget, bytes.
pub const FLASH_BUDGET: u64 = 384 * 1024;
/// RAM budget, bytes (stack not included).
pub const RAM_BUDGET: u64 = 96 * 1024;

/// Options of `cargo xtask nrf`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// How many of the largest symbols to list.
    #[arg(long, default_value_t = 15)]
    pub top: usize,
    /// Write the footprint figures as JSON to this file too.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Runs the task.
pub fn run(args: &Args) -> Result<()> {
    let start = Instant::now();
    tools()?;
    util::run(
        util::cargo()
            .current_dir(util::root().join(BOARD_DIR))
            .args(["fmt", "--", "--check"]),
    )?;
    let elf = build_with(util::run)?;
    let built = start.elapsed();
    let dir = util::root().join(BOARD_DIR);
    let target_dir = board_target_dir();
    // Clippy on the image (lib and bin, for the chip) ...
    util::run(
        util::cargo()
            .current_dir(&dir)
            .args(["clippy", "-q", "--release", "--locked", "--target-dir"])
            .arg(&target_dir)
            .args(["--", "-D", "warnings"]),
    )?;
    // ... and on the host tests of the pure parts, which then run.
    let host = host_triple()?;
    util::run(
        util::cargo()
            .current_dir(&dir)
            .args(["clippy", "-q", "--locked", "--lib", "--tests", "--target"])
            .arg(&host)
            .arg("--target-dir")
            .arg(&target_dir)
            .args(["--", "-D", "warnings"]),
    )?;
    util::run(
        util::cargo()
            .current_dir(&dir)
            .args(["test", "-q", "--locked", "--lib", "--target"])
            .arg(&host)
            .arg("--target-dir")
            .arg(&target_dir),
    )?;
    let size = footprint::tools()?;
    let f = footprint_of(&size, &elf, args.top)?;
    footprint::print(&f);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&f)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    footprint::check(&f)?;
    // The UF2 layout links above the bootloader's area.
    let uf2 = build_variant(&["--features", "uf2"])?;
    let at = vector_table_at(&size, &uf2)?;
    anyhow::ensure!(
        at == UF2_ORIGIN,
        "the uf2 image starts at {at:#x}, not {UF2_ORIGIN:#x}"
    );
    println!("uf2 layout: vector table at {at:#x}");
    println!(
        "nrf52840: build {:.0} s, all checks {:.0} s",
        built.as_secs_f64(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Makes sure the target, clang and libclang are there (apt when root).
pub fn tools() -> Result<()> {
    util::ensure_target(footprint::TARGET)?;
    if !util::have("clang") || !libclang_present() {
        util::apt_install(&["clang", "libclang-dev"])
            .context("nrf-sdc's bindgen needs clang and libclang-dev")?;
    }
    Ok(())
}

fn libclang_present() -> bool {
    let dirs = [
        "/usr/lib",
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
    ];
    let found = |d: &Path| {
        std::fs::read_dir(d).is_ok_and(|rd| {
            rd.flatten().any(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.starts_with("libclang") && n.contains(".so")
                    || n.starts_with("llvm-")
                        && std::fs::read_dir(e.path().join("lib")).is_ok_and(|l| {
                            l.flatten()
                                .any(|f| f.file_name().to_string_lossy().starts_with("libclang.so"))
                        })
            })
        })
    };
    std::env::var_os("LIBCLANG_PATH").is_some() || dirs.iter().any(|d| found(Path::new(d)))
}

fn host_triple() -> Result<String> {
    let out = util::output(Command::new("rustc").arg("-vV"))?;
    out.lines()
        .find_map(|l| l.strip_prefix("host: "))
        .map(str::to_string)
        .context("rustc -vV names no host")
}

fn board_target_dir() -> PathBuf {
    util::target_dir().join("boards")
}

/// Where the image of the `uf2` feature starts (`memory-uf2.x`).
const UF2_ORIGIN: u64 = 0x26000;

/// Builds the image (release, locked) with `run` and returns its path.
pub fn build_with(run: impl FnOnce(&mut Command) -> Result<()>) -> Result<PathBuf> {
    build_variant_with(&[], run)
}

fn build_variant(extra: &[&str]) -> Result<PathBuf> {
    build_variant_with(extra, util::run)
}

fn build_variant_with(
    extra: &[&str],
    run: impl FnOnce(&mut Command) -> Result<()>,
) -> Result<PathBuf> {
    // The board's `.cargo/config.toml` (target, linker script) applies
    // only when cargo runs inside its directory.
    let target_dir = board_target_dir();
    run(util::cargo()
        .current_dir(util::root().join(BOARD_DIR))
        .args(["build", "-q", "--release", "--locked"])
        .args(extra)
        .arg("--target-dir")
        .arg(&target_dir))?;
    let elf = target_dir
        .join(footprint::TARGET)
        .join("release")
        .join(BOARD_BIN);
    anyhow::ensure!(elf.is_file(), "{} was not built", elf.display());
    Ok(elf)
}

/// The address of the image's vector table (`llvm-size -A`).
fn vector_table_at(size: &str, elf: &Path) -> Result<u64> {
    let out = util::output(Command::new(size).arg("-A").arg(elf))?;
    out.lines()
        .find_map(|l| {
            let mut f = l.split_whitespace();
            (f.next()? == ".vector_table").then_some(())?;
            f.nth(1)?.parse().ok()
        })
        .context("llvm-size -A shows no .vector_table")
}

/// The figures of the image at `elf`, against its budgets.
pub fn footprint_of(size: &str, elf: &Path, top: usize) -> Result<footprint::Figures> {
    let mut f = footprint::measure(size, elf, "the nRF52840 image (boards/nrf52840)", top)?;
    f.flash_budget = FLASH_BUDGET;
    f.ram_budget = RAM_BUDGET;
    Ok(f)
}
