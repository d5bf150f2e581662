//! Short runs of every cargo-fuzz target in `fuzz/` (nightly toolchain and
//! `cargo-fuzz`, installed when missing). New inputs go to `fuzz/corpus/`
//! (ignored by git); `fuzz/seeds/` stays as committed. A crash fails.

use crate::util;
use anyhow::{bail, Context, Result};
use std::process::Command;

/// Options of `cargo xtask fuzz`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Seconds per target.
    #[arg(long, default_value_t = 15)]
    pub seconds: u64,
    /// Print a notice instead of failing when nightly or cargo-fuzz cannot
    /// be had.
    #[arg(long)]
    pub skip: bool,
    /// libFuzzer's random seed. A fixed seed makes a run repeatable: the
    /// first N executions are the same on every machine, so a crash CI
    /// finds is found again here with the same seed (`-seed=0`, libFuzzer's
    /// default, draws one from the clock).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Targets to run (default: every target).
    pub targets: Vec<String>,
}

/// Runs the task.
pub fn run(args: &Args) -> Result<()> {
    if let Err(e) = tools() {
        return util::missing(args.skip, e);
    }
    let fuzz_dir = util::root().join("fuzz");
    let targets = if args.targets.is_empty() {
        util::output(
            Command::new("cargo")
                .current_dir(&fuzz_dir)
                .args(["+nightly", "fuzz", "list"]),
        )?
        .lines()
        .map(str::to_string)
        .filter(|l| !l.is_empty())
        .collect()
    } else {
        args.targets.clone()
    };
    if targets.is_empty() {
        bail!("cargo fuzz list found no targets");
    }
    for t in &targets {
        let corpus = fuzz_dir.join("corpus").join(t);
        std::fs::create_dir_all(&corpus)?;
        println!("fuzz target {t}: {}s", args.seconds);
        let out = Command::new("cargo")
            .current_dir(&fuzz_dir)
            .args(["+nightly", "fuzz", "run", t])
            .arg(&corpus)
            .arg(fuzz_dir.join("seeds").join(t))
            .args([
                "--",
                &format!("-max_total_time={}", args.seconds),
                &format!("-seed={}", args.seed),
                "-print_final_stats=1",
            ])
            .output()
            .context("cannot start cargo fuzz")?;
        let log = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        for line in log.lines().filter(|l| {
            l.starts_with("stat::number_of_executed_units")
                || l.starts_with("stat::peak_rss_mb")
                || l.contains("ERROR")
                || l.contains("SUMMARY")
                || l.contains("panicked at")
                || l.starts_with("assertion")
        }) {
            println!("{line}");
        }
        if !out.status.success() {
            let tail: Vec<&str> = log.lines().rev().take(40).collect();
            for l in tail.iter().rev() {
                println!("{l}");
            }
            bail!("fuzz target {t} failed ({})", out.status);
        }
    }
    Ok(())
}

fn tools() -> Result<()> {
    let toolchains = util::output(Command::new("rustup").args(["toolchain", "list"]))?;
    if !toolchains.lines().any(|l| l.starts_with("nightly")) {
        util::run(Command::new("rustup").args([
            "toolchain",
            "install",
            "nightly",
            "--profile",
            "minimal",
        ]))
        .context("fuzzing needs the nightly toolchain")?;
    }
    if !util::have("cargo-fuzz") {
        util::run(Command::new("cargo").args(["install", "cargo-fuzz", "--locked"]))
            .context("cannot install cargo-fuzz")?;
    }
    Ok(())
}
