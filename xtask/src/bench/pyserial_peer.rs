//! The pyserial peer (`bench/pyserial_ping.py`) beside the SDK, from the
//! same paced runs as `uart_sim` (figures from [`link`]).

use super::link::{Client, Set, PEER, REQUIREMENTS};
use super::md::{self, f, opt, Table};
use super::wire;

/// The section's heading.
pub const TITLE: &str = "pyserial peer client";

fn ratio(a: Option<f64>, b: Option<f64>, d: usize) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b != 0.0 => f(a / b, d),
        _ => String::new(),
    }
}

/// The section's body.
pub fn render(set: &Set) -> String {
    let (Some(peer), Some(sdk), Some(py)) = (
        set.peer.as_ref(),
        set.stats(Client::Sdk),
        set.stats(Client::Pyserial),
    ) else {
        let why = set
            .peer_missing
            .clone()
            .unwrap_or_else(|| "the pyserial client did not run".into());
        return md::para(&format!("Not measured (`--skip`): {why}."));
    };
    let mut s = md::para(&format!(
        "`{PEER}` talks to the twin with pyserial alone, nothing from this project: \
         write the 27-byte NOP frame, read 39 bytes, check preamble, command id and XOR \
         checksum (D1), repeat. pyserial {} (pinned in `{REQUIREMENTS}`) on {}, against \
         the same twin as the SDK, rounds taking turns (the runs of the section above):",
        peer.pyserial, peer.python
    ));
    s.push_str(&md::commands(&set.commands()));
    let limit = wire::rate();
    let mut t = Table::new(&[
        &format!("figure at {} baud", set.baud.unwrap_or(wire::BAUD)),
        Client::Sdk.label(),
        Client::Pyserial.label(),
        "pyserial / SDK",
    ]);
    t.row([
        "commands/s".to_string(),
        f(sdk.rate, 1),
        f(py.rate, 1),
        ratio(Some(py.rate), Some(sdk.rate), 3),
    ]);
    t.row([
        "fraction of the wire limit".to_string(),
        f(sdk.rate / limit, 3),
        f(py.rate / limit, 3),
        String::new(),
    ]);
    t.row([
        "median round trip (median over rounds), ms".to_string(),
        opt(sdk.med_p50, 3),
        opt(py.med_p50, 3),
        ratio(py.med_p50, sdk.med_p50, 3),
    ]);
    t.row([
        "p99 round trip (median over rounds), ms".to_string(),
        opt(sdk.med_p99, 3),
        opt(py.med_p99, 3),
        ratio(py.med_p99, sdk.med_p99, 3),
    ]);
    t.row([
        "CPU per command, µs".to_string(),
        opt(sdk.cpu_us, 1),
        opt(py.cpu_us, 1),
        ratio(py.cpu_us, sdk.cpu_us, 2),
    ]);
    t.row([
        "CPU of a 1-command run (start-up), ms".to_string(),
        opt(sdk.startup_ms, 1),
        opt(py.startup_ms, 1),
        ratio(py.startup_ms, sdk.startup_ms, 1),
    ]);
    s.push_str(&t.render());
    s.push_str(&md::para(
        "pyserial's own count of its command loop (`getrusage` inside the script, \
         start-up excluded):",
    ));
    let mut t = Table::new(&["round", "loop CPU, s (user + sys)", "µs per command"]);
    for r in set.rounds_of(Client::Pyserial) {
        if let (Some(u), Some(sy)) = (r.loop_user_s, r.loop_sys_s) {
            t.row([
                r.round.to_string(),
                format!("{} + {}", f(u, 3), f(sy, 3)),
                if r.sent > 0 {
                    f((u + sy) / f64::from(r.sent) * 1e6, 1)
                } else {
                    String::new()
                },
            ]);
        }
    }
    s.push_str(&t.render());
    s
}
