//! The performance goals, each figure beside its goal, computed from the
//! other sections' figures (nothing is measured here). Every ratio is
//! between two figures of one section, so of one run.

use super::link::Client;
use super::md::{self, f, verdict, Table};
use super::{accumulators, uart_sim, wire, Measured, Report};

/// The section's heading.
pub const TITLE: &str = "Goals";

/// The SDK's CPU per command against pyserial's, at most.
pub const CPU_GOAL: f64 = 0.2;
/// The slowest accumulator input against noise, at least.
pub const ACCUMULATOR_GOAL: f64 = 0.5;
/// The twin's speed factor, at least.
pub const SPEED_GOAL: f64 = 10_000.0;

fn measured<T>(m: Option<&Measured<T>>) -> Option<&T> {
    match m {
        Some(Measured::Measured(t)) => Some(t),
        _ => None,
    }
}

/// The section.
pub fn render(r: &Report) -> String {
    let mut s = md::heading(TITLE);
    s.push_str(&md::para(
        "Each figure beside its goal, from the sections below (a ratio is always between \
         two figures of one section, measured in one run; \"not measured\" when that \
         section did not run).",
    ));
    let mut t = Table::new(&["figure", "value", "goal", ""]);
    let none = || "not measured".to_string();

    for (name, set) in [
        ("paced pty at 115200", measured(r.paced.as_ref())),
        ("unpaced", measured(r.unpaced.as_ref())),
    ] {
        let cpu = |c| set.and_then(|s| s.stats(c)).and_then(|st| st.cpu_us);
        let row = match (cpu(Client::Sdk), cpu(Client::Pyserial)) {
            (Some(a), Some(b)) if b > 0.0 => [
                format!("{} µs ({} µs pyserial): {}", f(a, 1), f(b, 1), f(a / b, 2)),
                verdict(a / b <= CPU_GOAL).to_string(),
            ],
            _ => [none(), String::new()],
        };
        t.row([
            format!("SDK CPU per command, {name}, of pyserial's"),
            row[0].clone(),
            format!("<= {CPU_GOAL}"),
            row[1].clone(),
        ]);
    }

    if let Some(sys) = measured(r.syscalls.as_ref()) {
        for baud in [Some(wire::BAUD), None] {
            let get = |c: Client| {
                sys.counts
                    .iter()
                    .find(|x| x.client == c && x.baud == baud)
                    .map(|x| x.per_command)
            };
            if let (Some(a), Some(b)) = (get(Client::Sdk), get(Client::Pyserial)) {
                t.row([
                    format!(
                        "system calls per command, {}",
                        if baud.is_some() { "paced" } else { "unpaced" }
                    ),
                    format!("SDK {}, pyserial {}", f(a, 1), f(b, 1)),
                    "the fewest a request/response needs".to_string(),
                    String::new(),
                ]);
            }
        }
    } else {
        t.row([
            "system calls per command".to_string(),
            none(),
            String::new(),
            String::new(),
        ]);
    }

    match measured(r.sim_speed.as_ref()) {
        Some(sp) => t.row([
            format!("twin speed, `twin_speed {}`", sp.virtual_s),
            format!("{}x", f(sp.factor, 0)),
            format!(">= {}x", f(SPEED_GOAL, 0)),
            verdict(sp.factor >= SPEED_GOAL).to_string(),
        ]),
        None => t.row([
            "twin speed".to_string(),
            none(),
            String::new(),
            String::new(),
        ]),
    };

    match measured(r.accumulators.as_ref()).and_then(accumulators::Figures::slowest) {
        Some((ratio, kind, acc)) => t.row([
            "accumulator, slowest input against noise (1 MiB)".to_string(),
            format!("{} (`{kind}`, `{acc}`)", f(ratio, 2)),
            format!(">= {ACCUMULATOR_GOAL}"),
            verdict(ratio >= ACCUMULATOR_GOAL).to_string(),
        ]),
        None => t.row([
            "accumulator, slowest input against noise".to_string(),
            none(),
            String::new(),
            String::new(),
        ]),
    };

    if let Some(cg) = measured(r.callgrind.as_ref()) {
        for (acc, ratio) in cg.accumulator_ratios() {
            t.row([
                format!("the same by instructions (callgrind), `{acc}`"),
                f(ratio, 2),
                format!(">= {ACCUMULATOR_GOAL}"),
                verdict(ratio >= ACCUMULATOR_GOAL).to_string(),
            ]);
        }
    }

    match measured(r.paced.as_ref()).and_then(|s| s.stats(Client::Sdk)) {
        Some(st) => {
            let frac = st.rate / wire::rate();
            t.row([
                "UART fraction of the wire limit (SDK)".to_string(),
                f(frac, 3),
                format!(">= {}", uart_sim::GOAL),
                verdict(frac >= uart_sim::GOAL).to_string(),
            ]);
            if let Some(p50) = st.med_p50 {
                let p50_frac = wire::us() / (p50 * 1e3);
                t.row([
                    "the same, by the median round trip".to_string(),
                    format!(
                        "{} ({} µs over the wire)",
                        f(p50_frac, 3),
                        f(p50 * 1e3 - wire::us(), 1)
                    ),
                    format!(">= {}", uart_sim::GOAL),
                    verdict(p50_frac >= uart_sim::GOAL).to_string(),
                ]);
            }
        }
        None => {
            t.row([
                "UART fraction of the wire limit".to_string(),
                none(),
                String::new(),
                String::new(),
            ]);
        }
    }
    s.push_str(&t.render());
    s
}
