//! `-v`, `-vv` and `RUST_LOG`: the SDK's events about every frame on
//! stderr, through `tracing`.
//!
//! The SDK (`roverhat`) emits a `debug` event for each command sent and
//! each answer (or its absence) with the round-trip time, and a `trace`
//! event with the bytes of every write and read. `-v` shows the first,
//! `-vv` both; without `-v`, `RUST_LOG` is read as a list of
//! `target=level` directives (`RUST_LOG=roverhat=trace`). Each line starts
//! with the seconds since `rover` started.
//!
//! ```text
//! $ rover --sim -v nop
//!   0.001843s DEBUG roverhat::client::discipline: send command=0x0016 (NOP) attempt=1 link=twin (in-process)
//!   0.002311s DEBUG roverhat::client::discipline: answer command=0x0016 (NOP) code=SUCCESS round_trip_us=447
//! ```

use tracing_subscriber::filter::{LevelFilter, Targets};
use tracing_subscriber::prelude::*;

/// The filter for `verbose` (the count of `-v`) or `rust_log`; `None` logs
/// nothing.
#[must_use]
pub fn filter(verbose: u8, rust_log: Option<&str>) -> Option<Targets> {
    let level = match verbose {
        0 => None,
        1 => Some(LevelFilter::DEBUG),
        _ => Some(LevelFilter::TRACE),
    };
    if let Some(level) = level {
        return Some(
            Targets::new()
                .with_target("roverhat", level)
                .with_target("roverhat_cli", level)
                .with_default(LevelFilter::WARN),
        );
    }
    let text = rust_log?.trim();
    if text.is_empty() {
        return None;
    }
    // A malformed RUST_LOG is not worth refusing a command over: the
    // directives that parse are kept, as `env_logger` does.
    text.parse::<Targets>().ok().or_else(|| {
        text.split(',')
            .filter_map(|d| d.parse::<Targets>().ok())
            .reduce(|a, b| a.with_targets(b))
    })
}

/// Installs the stderr logger for `verbose` (or `RUST_LOG`), once.
pub fn init(verbose: u8) {
    let rust_log = std::env::var("RUST_LOG").ok();
    let Some(targets) = filter(verbose, rust_log.as_deref()) else {
        return;
    };
    let layer = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_timer(tracing_subscriber::fmt::time::Uptime::default());
    // A second call (tests run many commands in one process) keeps the first.
    let _ = tracing_subscriber::registry()
        .with(layer)
        .with(targets)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing::Level;

    #[test]
    fn verbosity_picks_the_level() {
        assert!(filter(0, None).is_none());
        let v = filter(1, None).unwrap();
        assert!(v.would_enable("roverhat::client", &Level::DEBUG));
        assert!(!v.would_enable("roverhat::client", &Level::TRACE));
        assert!(!v.would_enable("hyper", &Level::DEBUG));
        let vv = filter(2, Some("off")).unwrap();
        assert!(vv.would_enable("roverhat::client::backend", &Level::TRACE));
        let env = filter(0, Some("roverhat=trace")).unwrap();
        assert!(env.would_enable("roverhat::x", &Level::TRACE));
        assert!(filter(0, Some("")).is_none());
    }
}
