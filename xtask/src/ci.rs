//! What CI checks, in order, each step timed. `.ci/run` installs the
//! system packages and toolchain parts, then runs this task.
//!
//! Every step must run: a tool that cannot be had fails the run rather
//! than being skipped.

use crate::{footprint, fuzz, tidy, util};
use anyhow::Result;
use std::time::Instant;

/// The optional features CI builds and tests, all at once.
pub const FEATURES: &str =
    "roverhat/ble,roverhat-tui/gamepad,roverhat-cli/ble,roverhat-cli/gamepad,roverhat-cli/tls";

/// libFuzzer's seed for CI's short runs (any fixed value: what matters is
/// that a failing run can be repeated with `cargo xtask fuzz --seed`).
pub const FUZZ_SEED: u64 = 1215;

/// Options of `cargo xtask ci`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Seconds per fuzz target.
    #[arg(long, default_value_t = 30)]
    pub fuzz_seconds: u64,
}

/// Runs every step.
pub fn run(args: &Args) -> Result<()> {
    let start = Instant::now();
    let step = |name: &str| println!("\n=== {name} ({}s)", start.elapsed().as_secs());

    step("cargo fmt --check");
    util::run(util::cargo().args(["fmt", "--all", "--", "--check"]))?;

    step("tidy");
    tidy::run()?;

    step("cargo clippy");
    util::run(util::cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))?;

    step("tests (the README's test command)");
    util::run(util::cargo().args(["test", "--workspace"]))?;

    step("roverhat without default features (no simulator, no terminal code)");
    util::run(util::cargo().args([
        "clippy",
        "-p",
        "roverhat",
        "--no-default-features",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))?;
    util::run(util::cargo().args(["test", "-p", "roverhat", "--no-default-features", "--lib"]))?;

    step(&format!("clippy with features {FEATURES}"));
    util::run(util::cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--features",
        FEATURES,
        "--",
        "-D",
        "warnings",
    ]))?;
    step(&format!("tests with features {FEATURES}"));
    util::run(util::cargo().args(["test", "--workspace", "--features", FEATURES]))?;

    step("thumbv7em-none-eabihf build of the no_std crates");
    util::ensure_target(footprint::TARGET)?;
    util::run(util::cargo().args([
        "build",
        "-p",
        "roverhat-protocol",
        "-p",
        "roverhat-firmware",
        "-p",
        "roverhat-ble",
        "--features",
        "roverhat-ble/stack",
        "--target",
        footprint::TARGET,
    ]))?;

    step("footprint");
    footprint::run(&footprint::Args {
        top: 15,
        json: None,
        skip: false,
    })?;

    step("fuzz seeds match their scripts (stable)");
    util::run(
        util::cargo()
            .current_dir(util::root().join("fuzz"))
            .arg("test"),
    )?;

    step("fuzz (short runs)");
    fuzz::run(&fuzz::Args {
        seconds: args.fuzz_seconds,
        // Repeatable in CI; exploration with fresh seeds is `cargo xtask fuzz`.
        seed: FUZZ_SEED,
        skip: false,
        targets: vec![],
    })?;

    step("done");
    Ok(())
}
