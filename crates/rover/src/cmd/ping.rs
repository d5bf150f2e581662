//! `rover ping`: how fast the link answers.
//!
//! Sends `--count` NOPs one after another, each waiting for its answer as
//! the guide recommends, and reports the round-trip times (min, p50, p99,
//! max, nearest rank), the commands per second achieved, and the wire's
//! own limit for comparison (D23): a 27-byte command and a 39-byte answer
//! at 10 bits a byte (8N1) occupy a 115200-baud line for 5.73 ms, so no
//! host can do better than 174.5 commands a second there.
//!
//! Over TCP the wire limit applies only when the far end is a UART (a
//! serial-to-TCP bridge, or a simulator pacing bytes at a baud rate); give
//! `--baud` with `--tcp` to have it computed at that rate.
//!
//! Each NOP is sent once: a lost answer counts as lost rather than being
//! retried. If every answer is lost the exit status is 3; some lost is
//! still a success, with the loss reported. A link that answers nothing
//! for [`DEAD_AFTER`] (a bridge that hangs, a board that lost power) ends
//! the run early, with the figures so far and exit status 3. Ctrl-C stops
//! early and prints the figures so far.
//!
//! ```
//! use roverhat_cli::ping::wire_limit_per_s;
//! assert_eq!(format!("{:.1}", wire_limit_per_s(115_200)), "174.5");
//! ```

use std::time::{Duration, Instant};

use clap::Args;
use roverhat::{Error, LinkKind};
use roverhat_protocol::frame::{COMMAND_FRAME_LEN, RESPONSE_FRAME_LEN};
use serde_json::Value;

use crate::link::LinkArgs;
use crate::output::{millis_text, millis_value};
use crate::{interrupt, Console, Exit, Failure};

/// Arguments of `rover ping`.
#[derive(Debug, Clone, Args)]
pub struct PingArgs {
    /// How many NOPs to send
    #[arg(long, value_name = "N", default_value_t = 100,
          value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub count: u32,
}

/// How long a run goes on without any answer before it reports the link
/// dead.
pub const DEAD_AFTER: Duration = Duration::from_secs(3);

/// Bits a byte takes on an 8N1 line: start, eight data, stop.
pub const BITS_PER_BYTE: u32 = 10;

/// Commands a second a UART at `baud` can carry when each command waits
/// for its answer (D23).
#[must_use]
pub fn wire_limit_per_s(baud: u32) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let bytes = (COMMAND_FRAME_LEN + RESPONSE_FRAME_LEN) as f64;
    f64::from(baud) / (bytes * f64::from(BITS_PER_BYTE))
}

/// The figures of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct PingSummary {
    /// NOPs sent.
    pub sent: u32,
    /// Answers received.
    pub answered: u32,
    /// Round-trip times of the answered NOPs, sorted.
    pub latencies: Vec<Duration>,
    /// Wall time of the whole run.
    pub elapsed: Duration,
}

impl PingSummary {
    /// The `q`-quantile (nearest rank) of the round-trip times.
    #[must_use]
    pub fn percentile(&self, q: f64) -> Option<Duration> {
        if self.latencies.is_empty() {
            return None;
        }
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let rank = ((q.clamp(0.0, 1.0) * self.latencies.len() as f64).ceil() as usize).max(1);
        self.latencies.get(rank - 1).copied()
    }

    /// Answered commands a second over the whole run.
    #[must_use]
    pub fn rate(&self) -> f64 {
        let secs = self.elapsed.as_secs_f64();
        if secs > 0.0 {
            f64::from(self.answered) / secs
        } else {
            0.0
        }
    }
}

/// `rover ping`.
pub fn run(args: &PingArgs, link: &LinkArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let mut rover = match link.open() {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    // One attempt a NOP: a lost answer is what ping measures.
    let config = rover.config().clone().attempts(1);
    rover.set_config(config);
    interrupt::install();
    let mut latencies = Vec::new();
    let mut sent = 0u32;
    let mut last_loss: Option<Error> = None;
    let start = Instant::now();
    let mut last_answer = start;
    let mut dead = false;
    while sent < args.count && !interrupt::requested() {
        sent += 1;
        match rover.nop() {
            Ok(reply) => {
                latencies.push(reply.latency);
                last_answer = Instant::now();
            }
            Err(e @ Error::NoResponse { .. }) => {
                last_loss = Some(e);
                if last_answer.elapsed() >= DEAD_AFTER {
                    dead = true;
                    break;
                }
            }
            Err(e) => return con.fail(&Failure::Sdk(e)),
        }
    }
    let elapsed = start.elapsed();
    latencies.sort_unstable();
    let answered = u32::try_from(latencies.len()).unwrap_or(u32::MAX);
    let summary = PingSummary {
        sent,
        answered,
        latencies,
        elapsed,
    };
    let baud = match rover.link_kind() {
        LinkKind::Stream => link.wire_baud(),
        LinkKind::Ble => None,
    };
    let is_ble = rover.link_kind() == LinkKind::Ble;
    let text = if json {
        format!(
            "{}\n",
            summary_json(&summary, &rover.link_name(), baud, is_ble)
        )
    } else {
        summary_text(&summary, &rover.link_name(), baud, is_ble)
    };
    con.print(&text);
    match last_loss {
        Some(e) if summary.answered == 0 || dead => con.fail(&Failure::Sdk(e)),
        _ => Exit::Success,
    }
}

fn wire_note(baud: Option<u32>, is_ble: bool) -> String {
    match baud {
        Some(b) => format!(
            "{COMMAND_FRAME_LEN}+{RESPONSE_FRAME_LEN} bytes at {BITS_PER_BYTE} bits a byte at {b} baud (D23)"
        ),
        None if is_ble => String::from(
            "does not apply: over BLE a command is two GATT writes and a notification",
        ),
        None => String::from(
            "does not apply: the link is not a UART at a known baud rate (a TCP link, or the \
             in-process twin unless it paces bytes); give --baud for a serial bridge",
        ),
    }
}

fn summary_json(s: &PingSummary, link: &str, baud: Option<u32>, is_ble: bool) -> Value {
    let ms = |d: Option<Duration>| d.map_or(Value::Null, millis_value);
    let limit = baud.map(wire_limit_per_s);
    serde_json::to_value(PingJson {
        link,
        sent: s.sent,
        answered: s.answered,
        lost: s.sent - s.answered,
        min_ms: ms(s.latencies.first().copied()),
        p50_ms: ms(s.percentile(0.5)),
        p99_ms: ms(s.percentile(0.99)),
        max_ms: ms(s.latencies.last().copied()),
        elapsed_ms: millis_value(s.elapsed),
        commands_per_s: round1(s.rate()),
        wire_baud: baud,
        wire_limit_per_s: limit.map(round1),
        wire_limit: wire_note(baud, is_ble),
    })
    .unwrap_or(Value::Null)
}

/// `rover ping --json`: the summary line.
#[derive(serde::Serialize)]
struct PingJson<'a> {
    link: &'a str,
    sent: u32,
    answered: u32,
    lost: u32,
    min_ms: Value,
    p50_ms: Value,
    p99_ms: Value,
    max_ms: Value,
    elapsed_ms: Value,
    commands_per_s: Value,
    wire_baud: Option<u32>,
    wire_limit_per_s: Option<Value>,
    wire_limit: String,
}

fn round1(v: f64) -> Value {
    crate::output::decimal_value(&format!("{v:.1}"))
}

/// A run more than this much faster than the wire limit was not paced.
const UNPACED_MARGIN: f64 = 1.05;

fn summary_text(s: &PingSummary, link: &str, baud: Option<u32>, is_ble: bool) -> String {
    let mut t = format!(
        "ping {link}: {} NOPs sent, {} answered, {} lost\n",
        s.sent,
        s.answered,
        s.sent - s.answered
    );
    if let (Some(min), Some(p50), Some(p99), Some(max)) = (
        s.latencies.first(),
        s.percentile(0.5),
        s.percentile(0.99),
        s.latencies.last(),
    ) {
        t.push_str(&format!(
            "round trip  min {}  p50 {}  p99 {}  max {}\n",
            millis_text(*min),
            millis_text(p50),
            millis_text(p99),
            millis_text(*max)
        ));
    }
    t.push_str(&format!(
        "rate        {:.1} commands/s over {:.2} s\n",
        s.rate(),
        s.elapsed.as_secs_f64()
    ));
    match baud {
        // Faster than the wire allows: whatever is at the other end (an
        // unpaced twin, a USB adapter looped back) is not a UART at this
        // baud rate, so the fraction would mean nothing.
        Some(b) if s.rate() > UNPACED_MARGIN * wire_limit_per_s(b) => {
            t.push_str(&format!(
                "wire limit  {:.1} commands/s at {b} baud (D23), but this run went faster: the \
                 other end is not paced like a UART (an unpaced twin? start it with \
                 `rover sim --baud {b}`), so no fraction of the limit is given\n",
                wire_limit_per_s(b)
            ));
        }
        Some(b) => {
            let limit = wire_limit_per_s(b);
            t.push_str(&format!(
                "wire limit  {limit:.1} commands/s: {}; this run reached {:.0}% of it\n",
                wire_note(baud, is_ble),
                100.0 * s.rate() / limit
            ));
        }
        None => t.push_str(&format!("wire limit  {}\n", wire_note(baud, is_ble))),
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_limit_per_d23() {
        // 66 bytes * 10 bits / 115200 baud = 5.729 ms a command.
        let per_s = wire_limit_per_s(115_200);
        assert!((per_s - 174.545).abs() < 0.001, "{per_s}");
        assert!((wire_limit_per_s(9600) - 14.545).abs() < 0.001);
    }

    #[test]
    fn percentiles_and_text() {
        let s = PingSummary {
            sent: 101,
            answered: 100,
            latencies: (1..=100).map(Duration::from_millis).collect(),
            elapsed: Duration::from_secs(1),
        };
        assert_eq!(s.percentile(0.5), Some(Duration::from_millis(50)));
        assert_eq!(s.percentile(0.99), Some(Duration::from_millis(99)));
        assert_eq!(s.rate(), 100.0);
        let t = summary_text(&s, "serial /dev/x @115200", Some(115_200), false);
        assert!(t.contains("1 lost"), "{t}");
        assert!(t.contains("p99 99.000 ms"), "{t}");
        assert!(t.contains("174.5 commands/s"), "{t}");
        assert!(t.contains("57% of it"), "{t}");
        let j = summary_json(&s, "tcp x", None, false);
        assert_eq!(j["wire_limit_per_s"], Value::Null);
        assert!(j["wire_limit"]
            .as_str()
            .unwrap()
            .starts_with("does not apply"));
        assert_eq!(j["commands_per_s"].to_string(), "100.0");
        let empty = PingSummary {
            sent: 3,
            answered: 0,
            latencies: vec![],
            elapsed: Duration::ZERO,
        };
        assert_eq!(empty.percentile(0.5), None);
        assert!(summary_json(&empty, "l", None, true)["p50_ms"].is_null());
    }

    #[test]
    fn a_run_faster_than_the_wire_gives_no_fraction_and_says_how_to_pace() {
        // 1000 NOPs in a second on a "115200-baud" port: an unpaced twin.
        let s = PingSummary {
            sent: 1000,
            answered: 1000,
            latencies: vec![Duration::from_micros(900); 1000],
            elapsed: Duration::from_secs(1),
        };
        let t = summary_text(&s, "serial ./r.pty @115200", Some(115_200), false);
        assert!(!t.contains('%'), "{t}");
        assert!(t.contains("not paced like a UART"), "{t}");
        assert!(t.contains("rover sim --baud 115200"), "{t}");
    }
}
