//! Round trips and CPU per command through `rover sim` without pacing:
//! what the host adds to a command (figures from [`link`]).

use super::link::{Client, Set};
use super::md::{self, f, opt, Table};
use super::wire;

/// The section's heading.
pub const TITLE: &str = "Host overhead (no baud pacing)";

/// The section's body.
pub fn render(set: &Set) -> String {
    let mut s = md::para(&format!(
        "The same twin without `--baud`: bytes cross the pseudo-terminal at once, so a \
         round trip is what the host adds (two pty hops, the twin's serve loop, the \
         firmware core, the client). {} round(s) of {} NOPs a client, the clients taking \
         turns (a round lasts under a second, so the figures pool the rounds). The floor \
         client makes a request/response's system calls and nothing else: its CPU is what \
         any blocking client pays on this port, and without a timeout (`vmin`) what the \
         kernel's least is:",
        set.rounds, set.count
    ));
    s.push_str(&md::commands(&set.commands()));
    let us = |ms: Option<f64>| opt(ms.map(|v| v * 1e3), 0);
    let mut t = Table::new(&[
        "client",
        "p50, µs",
        "p99, µs",
        "max, µs",
        "commands/s",
        "client CPU per command, µs",
        "twin CPU per command, µs",
    ]);
    for c in [
        Client::Sdk,
        Client::Pyserial,
        Client::Floor,
        Client::FloorVmin,
    ] {
        match set.stats(c) {
            Some(st) => t.row([
                c.label().to_string(),
                us(st.med_p50),
                us(st.med_p99),
                us(st.med_max),
                f(st.rate, 0),
                opt(st.cpu_us, 1),
                f(st.twin_us, 1),
            ]),
            None if c == Client::Pyserial => t.row([
                c.label().to_string(),
                format!(
                    "not measured (`--skip`): {}",
                    set.peer_missing.as_deref().unwrap_or("did not run")
                ),
            ]),
            None => continue,
        };
    }
    s.push_str(&t.render());
    if let Some(p50) = set.stats(Client::Sdk).and_then(|st| st.med_p50) {
        s.push_str(&md::para(&format!(
            "SDK median round trip over the wire time of a command at {} baud ({} µs, D23): \
             {} %. Twin CPU per command: the twin's CPU during the client's runs over the \
             answers.",
            wire::BAUD,
            f(wire::us(), 2),
            f(p50 * 1e3 / wire::us() * 100.0, 2)
        )));
    }
    s.push_str(&set.rounds_table());
    s
}
