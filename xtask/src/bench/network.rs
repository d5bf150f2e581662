//! `rover ping` and a Python socket client through socat and ser2net in
//! front of the paced twin: the measurement of `cargo xtask bench-network`
//! ([`crate::network`]), run with the bench's release `rover`.

use super::md;
use super::{link, Ctx, Measured};
use crate::network::{self, Args, Report};
use anyhow::Result;

/// The section's heading.
pub const TITLE: &str = "Network bridges (socat, ser2net)";

/// NOPs a client through each bridge.
fn count(quick: bool) -> u32 {
    if quick {
        100
    } else {
        500
    }
}

/// Measures every bridge once.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Report>> {
    if let Err(why) = ctx.need(network::tools())? {
        return Ok(Measured::NotMeasured { why });
    }
    let rover = link::rover(ctx)?;
    let args = Args {
        count: count(ctx.quick),
        debug: false,
        rover: None,
    };
    Ok(Measured::Measured(network::measure(&args, Some(&rover))?))
}

/// The section's body.
pub fn render(r: &Report) -> String {
    let mut s = md::para(
        "Each row puts a bridge on a free loopback port in front of the pty of the \
         paced twin; every client run gets a fresh bridge. The SDK is `rover --tcp \
         127.0.0.1:PORT ping --json` (`tls://` and `--tls-ca` behind the TLS accepter), \
         the Python client `bench/tcp_ping.py`; the bridge configurations are those of \
         `docs/network.md`.",
    );
    s.push_str(&md::commands(&[
        r.command.as_str(),
        "# target/bench/network.json holds the figures",
    ]));
    s.push_str(&network::markdown(r));
    s.push('\n');
    let v = |x: &Option<String>| x.clone().unwrap_or_else(|| "?".into());
    s.push_str(&md::para(&format!(
        "{}; {}; {} cores.",
        v(&r.versions.socat),
        v(&r.versions.ser2net),
        r.cores
    )));
    s
}
