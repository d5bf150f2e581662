//! How fast the whole twin runs (firmware, plant, BLE stack) with a host
//! sending a command every 10 ms of virtual time:
//! `cargo run --release -p roverhat-sim --example twin_speed [SECONDS [RUNS]]`
//! (default 60 s of virtual time, one run). Prints virtual seconds per real
//! second; with several runs, each on a fresh twin, a line per run and the
//! median last.

use std::time::Instant;

use roverhat_protocol::command::{Command, Switch, Throttle};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
use roverhat_protocol::ResponseCode;
use roverhat_sim::twin::{Twin, TwinConfig, TwinError};

/// One run: the factor, and how many of the commands were answered SUCCESS.
fn run(virtual_s: u64) -> Result<(f64, u64, u64), TwinError> {
    let mut twin = Twin::new(TwinConfig::default().with_seed(1))?;
    // A scripted host: telemetry on, then a throttle change or a NOP every
    // 10 ms, so every response carries fresh sensor samples.
    let telemetry = CommandFrame::from(Command::ControlTelemetry(Switch::On)).to_bytes();
    twin.uart_input(0, &telemetry);
    let _ = twin.take_uart_output();

    let start = Instant::now();
    let steps = virtual_s * 100;
    let mut ok = 0u64;
    let nop = CommandFrame::from(Command::Nop).to_bytes();
    let mut out = Vec::new();
    for k in 1..=steps {
        let t_us = k * 10_000;
        if k % 10 == 0 {
            let p = i64::try_from((k / 10) % 201).unwrap_or(0) - 100;
            let cmd = Command::SetAll([Throttle::saturating(p); 4]);
            twin.uart_input(t_us, &CommandFrame::from(cmd).to_bytes());
        } else {
            twin.uart_input(t_us, &nop);
        }
        out.clear();
        twin.drain_uart_output(&mut out);
        if ResponseFrame::parse(&out).is_ok_and(|r| r.code == ResponseCode::Success) {
            ok += 1;
        }
    }
    let real = start.elapsed().as_secs_f64();
    #[allow(clippy::cast_precision_loss)]
    let factor = virtual_s as f64 / real;
    Ok((factor, steps, ok))
}

fn main() -> Result<(), TwinError> {
    let mut args = std::env::args().skip(1);
    let virtual_s: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(60);
    let runs: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(1).max(1);
    let mut factors = Vec::with_capacity(runs);
    for i in 1..=runs {
        let (factor, steps, ok) = run(virtual_s)?;
        #[allow(clippy::cast_precision_loss)]
        let real = virtual_s as f64 / factor;
        let tag = if runs > 1 {
            format!("run {i} of {runs}: ")
        } else {
            String::new()
        };
        println!(
            "{tag}{virtual_s} virtual s, {steps} commands ({ok} answered SUCCESS) in {real:.3} \
             real s: speed factor {factor:.0}x"
        );
        factors.push(factor);
    }
    if runs > 1 {
        factors.sort_by(f64::total_cmp);
        let median = factors.get(runs / 2).copied().unwrap_or(0.0);
        let lo = factors.first().copied().unwrap_or(0.0);
        let hi = factors.last().copied().unwrap_or(0.0);
        println!("median of {runs} runs ({lo:.0}x to {hi:.0}x): speed factor {median:.0}x");
    }
    Ok(())
}
