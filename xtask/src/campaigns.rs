//! The fault campaigns (`crates/sim/tests/campaign_*.rs`,
//! `crates/roverhat/tests/campaign_*.rs`) in a release build, with their
//! counts. Every line a campaign prints starts with "campaign ";
//! `docs/reliability.md` describes each campaign and records a long run.

use crate::util;
use anyhow::{bail, Context, Result};
use std::time::Instant;

/// Options of `cargo xtask campaigns`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The long variants (the `#[ignore]`d tests) instead of the short ones.
    #[arg(long)]
    pub long: bool,
    /// Keep the whole test output in this file.
    #[arg(long)]
    pub log: Option<std::path::PathBuf>,
}

/// Runs the task.
pub fn run(args: &Args) -> Result<()> {
    let start = Instant::now();
    let mut cmd = util::cargo();
    cmd.args([
        "test",
        "--release",
        "-p",
        "roverhat-sim",
        "-p",
        "roverhat",
        "--test",
        "campaign_*",
        "--",
        "--nocapture",
        "--test-threads=1",
    ]);
    if args.long {
        cmd.arg("--ignored");
    }
    eprintln!("$ {}", util::show(&cmd));
    let out = cmd.output().context("cannot start cargo test")?;
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    if let Some(path) = &args.log {
        std::fs::write(path, &log).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let (mut passed, mut failed, mut ignored) = (0u64, 0u64, 0u64);
    for line in log.lines() {
        let line = line
            .strip_prefix("test ")
            .and_then(|l| l.split_once(" ... ").map(|x| x.1))
            .unwrap_or(line);
        if line.starts_with("campaign ") {
            println!("{line}");
        }
        if let Some(rest) = line.strip_prefix("test result: ") {
            let n = |word: &str| -> u64 {
                rest.split(';')
                    .find_map(|p| {
                        p.trim()
                            .strip_suffix(word)
                            .and_then(|v| v.trim().rsplit(' ').next()?.parse().ok())
                    })
                    .unwrap_or(0)
            };
            passed += n(" passed");
            failed += n(" failed");
            ignored += n(" ignored");
        }
    }
    println!("campaign tests: {passed} passed, {failed} failed, {ignored} ignored");
    println!(
        "campaigns ({}): {} s wall",
        if args.long { "long" } else { "short" },
        start.elapsed().as_secs()
    );
    if !out.status.success() {
        for l in log
            .lines()
            .filter(|l| l.contains("panicked") || l.contains("FAILED"))
            .take(40)
        {
            println!("{l}");
        }
        bail!("campaigns failed ({})", out.status);
    }
    Ok(())
}
