//! The project's tasks, run as `cargo xtask <task>` (the alias lives in
//! `.cargo/config.toml`).
//!
//! Each task is a module with one entry point. A task that needs a tool
//! (a rustup target, `llvm-size`, nightly, `cargo-fuzz`, ...) installs it
//! when it can and fails when it cannot; `--skip` turns that failure into a
//! printed notice for the one run where a missing tool is expected.
#![forbid(unsafe_code)]

mod bench;
mod campaigns;
mod ci;
mod fleet;
mod footprint;
mod fuzz;
mod network;
mod nrf;
mod qemu;
mod tidy;
mod util;

use clap::{Parser, Subcommand};

/// Project tasks for roverhat.
#[derive(Parser, Debug)]
#[command(name = "cargo xtask", bin_name = "cargo xtask")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand, Debug)]
enum Task {
    /// Measures the performance figures and writes BENCHMARKS.md (and
    /// target/bench/figures.json).
    Bench(bench::Args),
    /// Everything CI checks: fmt, clippy, tests (also with features), the
    /// Cortex-M build and footprint, tidy, the fuzz seeds and short fuzz runs.
    Ci(ci::Args),
    /// Firmware flash and RAM on thumbv7em-none-eabihf, against budgets.
    Footprint(footprint::Args),
    /// Every cargo-fuzz target for a short time (nightly, cargo-fuzz).
    Fuzz(fuzz::Args),
    /// `rover ping` and a Python socket client through socat and ser2net
    /// (target/bench/network.json and a Markdown table).
    BenchNetwork(network::Args),
    /// The fault campaigns and their counts.
    Campaigns(campaigns::Args),
    /// Checks that docs and code agree (decision ids, command grammar).
    Tidy,
    /// The firmware on QEMU's mps2-an386 board, UART0 on a pty linked at
    /// --pty-link, until Ctrl-C.
    Qemu(qemu::Args),
    /// The end-to-end suite (crates/rover/tests/qemu.rs) against the
    /// emulated board.
    QemuTest(qemu::TestArgs),
    /// The nRF52840 image: release build, clippy, host tests of its pure
    /// parts, footprint against its budgets (needs clang, libclang-dev).
    Nrf(nrf::Args),
    /// Twins through one local mosquitto: loss, latency, CPU per rover;
    /// writes target/bench/fleet.json.
    BenchFleet(fleet::Args),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    util::cd_root()?;
    match cli.task {
        Task::Bench(args) => bench::run(&args),
        Task::Ci(args) => ci::run(&args),
        Task::Footprint(args) => footprint::run(&args).map(|_| ()),
        Task::Fuzz(args) => fuzz::run(&args),
        Task::Campaigns(args) => campaigns::run(&args),
        Task::BenchNetwork(args) => network::run(&args),
        Task::Tidy => tidy::run(),
        Task::Qemu(args) => qemu::run(&args),
        Task::QemuTest(args) => qemu::test(&args),
        Task::BenchFleet(args) => fleet::run(&args),
        Task::Nrf(args) => nrf::run(&args),
    }
}
