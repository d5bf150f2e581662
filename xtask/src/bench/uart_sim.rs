//! Commands per second through `rover sim --baud 115200` on a pty, both
//! clients, against the wire limit of D23 (figures from [`link`]).

use super::link::{Client, Set};
use super::md::{self, f, opt, Align, Table};
use super::wire;

/// The section's heading.
pub const TITLE: &str = "UART throughput through the simulator at 115200 baud";

/// The fraction of the wire limit the SDK is to reach.
pub const GOAL: f64 = 0.99;

/// The section's body.
pub fn render(set: &Set) -> String {
    let limit = wire::rate();
    let wire_us = wire::us();
    let mut s = md::para(&format!(
        "Commands per second through `rover sim --baud {}`, which paces both directions \
         of its pseudo-terminal at that baud rate (8N1), with each client waiting for every \
         answer: the SDK (`rover ping`, one NOP at a time, no retries) and the pyserial \
         peer (next section), taking turns on one twin. {} round(s) of {} NOPs a client, \
         after a 1-command run of each. Wire limit of D23: {}.",
        set.baud.unwrap_or(wire::BAUD),
        set.rounds,
        set.count,
        wire::formula()
    ));
    s.push_str(&md::commands(&set.commands()));
    let Some(sdk) = set.stats(Client::Sdk) else {
        s.push_str(&md::para("No SDK round ran."));
        return s;
    };
    let mut t = Table::aligned(
        &[
            "client",
            "commands/s (all rounds)",
            &format!("fraction of the {}/s wire limit", f(limit, 1)),
            "goal",
            "median round trip (median over rounds), ms",
            "CPU per command, µs",
        ],
        vec![
            Align::Left,
            Align::Right,
            Align::Right,
            Align::Left,
            Align::Right,
            Align::Right,
        ],
    );
    for c in [Client::Sdk, Client::Pyserial] {
        let Some(st) = set.stats(c) else { continue };
        let frac = st.rate / limit;
        let goal = match c {
            Client::Sdk => format!("at least {GOAL}: {}", md::verdict(frac >= GOAL)),
            _ => String::new(),
        };
        t.row([
            c.label().to_string(),
            f(st.rate, 1),
            format!("**{}**", f(frac, 3)),
            goal,
            opt(st.med_p50, 3),
            opt(st.cpu_us, 1),
        ]);
    }
    s.push_str(&t.render());
    s.push_str(&md::para(
        "Commands/s: answers over elapsed time, all rounds pooled. CPU per command: the \
         client's CPU in the rounds less that of its 1-command run, over the commands \
         after the first. Every run:",
    ));
    s.push_str(&set.rounds_table());

    s.push_str("### SDK command time against the wire\n\n");
    let mut t = Table::new(&["command", "µs", "over the wire, µs", "wire time / this"]);
    let mut time_row = |name: &str, us: Option<f64>| {
        if let Some(us) = us {
            t.row([
                name.to_string(),
                f(us, 1),
                f(us - wire_us, 1),
                f(wire_us / us, 3),
            ]);
        }
    };
    time_row("wire time (D23)", Some(wire_us));
    time_row(
        "fastest (median over rounds of each round's fastest)",
        sdk.med_min.map(|ms| ms * 1e3),
    );
    time_row(
        "median (median over rounds)",
        sdk.med_p50.map(|ms| ms * 1e3),
    );
    time_row(
        "mean (elapsed / answers)",
        (sdk.rate > 0.0).then(|| 1e6 / sdk.rate),
    );
    s.push_str(&t.render());

    s.push_str("### The twin and the host during the rounds\n\n");
    let mut t = Table::new(&["figure", "value"]);
    for c in [Client::Sdk, Client::Pyserial] {
        if let Some(st) = set.stats(c) {
            t.row([
                format!("answers lost, {}", c.label()),
                format!("{} of {}", st.sent - st.answered, st.sent),
            ]);
        }
    }
    t.row([
        "twin CPU per wall second, SDK rounds, s".to_string(),
        f(sdk.twin_per_s, 2),
    ]);
    t.row([
        "twin preempted, SDK rounds".to_string(),
        sdk.preempted.to_string(),
    ]);
    if let Some((lo, hi)) = set.load_range() {
        t.row([
            "load average (1 min) after each round".to_string(),
            format!("{} to {}", f(lo, 2), f(hi, 2)),
        ]);
    }
    s.push_str(&t.render());
    s
}
