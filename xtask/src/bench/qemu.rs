//! `rover ping` against the firmware image on QEMU's `mps2-an386` board
//! beside the same client against the twin (`rover sim --pty-link`),
//! unpaced and at 115200 baud, in one run.
//!
//! The image is built as `cargo xtask qemu` builds it and QEMU is started
//! through [`crate::qemu::Emulator`], UART0 on a pseudo-terminal and UART1
//! (the board's JSON trace) in a file of the run, so a lost answer can be
//! set beside the D4 discards the board reports. The three links are
//! measured one after another: QEMU is stopped before the first twin
//! starts, and each twin before the next, so that none takes CPU from
//! another. QEMU is on the bench's list of children from the moment it
//! runs: a signal stops it, and so does every other way out (the
//! emulator's `Drop`).

use super::link::{self, parse_sdk};
use super::md::{self, f, opt, Align, Table, SHOWN_ROVER};
use super::proc::{self, Live};
use super::twin::Twin;
use super::{wire, Ctx, Measured};
use crate::{qemu, util};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// The section's heading.
pub const TITLE: &str = "The firmware on an emulated board (QEMU mps2-an386)";

/// What a client talked to.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// The board image in QEMU, UART0 on a pty.
    Qemu,
    /// `rover sim --pty-link`, with `--baud` when given.
    Sim {
        /// The twin's `--baud`, if any.
        baud: Option<u32>,
    },
}

impl Target {
    /// The name the report gives it.
    pub fn label(self) -> String {
        match self {
            Target::Qemu => format!("board image on QEMU `{}`", qemu::BOARD),
            Target::Sim { baud: None } => "twin (`rover sim`), unpaced".into(),
            Target::Sim { baud: Some(b) } => format!("twin (`rover sim --baud {b}`)"),
        }
    }

    /// How its UART is paced, as the report says it.
    pub fn pacing(self) -> String {
        match self {
            Target::Qemu => "none: QEMU does not pace its UART".into(),
            Target::Sim { baud: None } => "none (no `--baud`)".into(),
            Target::Sim { baud: Some(b) } => format!("{b} baud"),
        }
    }

    /// The commands that reproduce its row, `n` NOPs.
    pub fn commands(self, n: u32) -> Vec<String> {
        let ping = |link: &str| format!("{SHOWN_ROVER} --port {link} ping --count {n} --json");
        match self {
            Target::Qemu => vec![
                "cargo xtask qemu --pty-link /tmp/qemu-uart0 &".into(),
                ping("/tmp/qemu-uart0"),
            ],
            Target::Sim { baud } => {
                let baud = baud.map(|b| format!("--baud {b} ")).unwrap_or_default();
                vec![
                    format!("{SHOWN_ROVER} sim {baud}--pty-link /tmp/rover-pty --nvm :memory: &"),
                    ping("/tmp/rover-pty"),
                ]
            }
        }
    }
}

/// One `rover ping` run.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Row {
    /// What it talked to.
    pub target: Target,
    /// NOPs sent.
    pub sent: u32,
    /// Answers received.
    pub answered: u32,
    /// Wall time of the command loop, s.
    pub elapsed_s: f64,
    /// Round-trip times, ms (nearest rank).
    pub min_ms: Option<f64>,
    /// Median.
    pub p50_ms: Option<f64>,
    /// 99th percentile.
    pub p99_ms: Option<f64>,
    /// Slowest.
    pub max_ms: Option<f64>,
    /// Frames the board discarded on the inter-byte timeout (D4) during
    /// the run, from its trace (QEMU only).
    pub d4_discards: Option<u64>,
    /// 1-minute load average after the run.
    pub load1: Option<f64>,
}

impl Row {
    /// NOPs that got no answer.
    pub fn lost(&self) -> u32 {
        self.sent.saturating_sub(self.answered)
    }

    /// Answers over elapsed time.
    pub fn rate(&self) -> Option<f64> {
        (self.elapsed_s > 0.0).then(|| f64::from(self.answered) / self.elapsed_s)
    }
}

/// The section's figures.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Figures {
    /// NOPs a run.
    pub count: u32,
    /// First line of `qemu-system-arm --version`.
    pub qemu_version: String,
    /// QEMU, the twin unpaced, the twin paced, in the order run.
    pub rows: Vec<Row>,
}

/// D4 discards (`frame_dropped`, reason `timeout`) in trace lines.
pub fn d4_discards(trace: &str) -> u64 {
    let n = trace
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["event"] == "frame_dropped" && v["reason"] == "timeout")
        .count();
    u64::try_from(n).unwrap_or(u64::MAX)
}

/// `qemu-system-arm`, installed with apt when missing and root; returns
/// its version line.
fn tool() -> Result<String> {
    if !util::have(qemu::PROGRAM) {
        util::apt_install(&["qemu-system-arm"])
            .with_context(|| format!("{} is needed", qemu::PROGRAM))?;
        if !util::have(qemu::PROGRAM) {
            bail!("{} not found after installing it", qemu::PROGRAM);
        }
    }
    let v = proc::output(
        Command::new(qemu::PROGRAM).arg("--version"),
        Duration::from_secs(60),
    )?;
    Ok(v.lines().next().unwrap_or_default().trim().to_string())
}

/// The length of a file, 0 when it is not there.
fn len(path: &Path) -> u64 {
    std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
}

/// One `rover ping` run against `port`.
fn ping(rover: &Path, port: &Path, target: Target, n: u32) -> Result<Row> {
    let mut cmd = Command::new(rover);
    cmd.arg("--port")
        .arg(port)
        .args(["ping", "--count", &n.to_string(), "--json"]);
    // The client gives up on an answer after 50 ms: 100 ms a command is
    // ample, plus start-up.
    let limit = Duration::from_secs(30) + Duration::from_millis(100) * n;
    let c = proc::capture(&mut cmd, limit)?;
    let p = parse_sdk(&c.stdout).with_context(|| {
        format!(
            "{} exited {}: {}",
            util::show(&cmd),
            c.status,
            c.stderr.trim()
        )
    })?;
    Ok(Row {
        target,
        sent: p.sent,
        answered: p.answered,
        elapsed_s: p.elapsed_s,
        min_ms: p.min_ms,
        p50_ms: p.p50_ms,
        p99_ms: p.p99_ms,
        max_ms: p.max_ms,
        d4_discards: None,
        load1: link::read("/proc/loadavg".into())
            .as_deref()
            .and_then(link::load1),
    })
}

/// The board image on QEMU: build, start, one run, stop.
fn on_qemu(ctx: &Ctx, rover: &Path, n: u32) -> Result<Row> {
    let elf = qemu::build_with(|cmd| proc::run(cmd, Duration::from_secs(45 * 60)))?;
    let port = ctx.work.join("qemu-uart0");
    let trace = ctx.work.join("qemu-trace.jsonl");
    let (mut emu, live) = qemu::Emulator::start_guarded(&elf, &port, Some(&trace), Live::new)?;
    let mark = len(&trace);
    eprintln!("bench: qemu: {n} commands");
    let row = ping(rover, &port, Target::Qemu, n);
    let alive = emu.check_alive();
    // The trace's last lines may lag the answers by a moment.
    std::thread::sleep(Duration::from_millis(200));
    let text = std::fs::read(&trace).unwrap_or_default();
    let since = usize::try_from(mark).unwrap_or(usize::MAX).min(text.len());
    let discards = d4_discards(&String::from_utf8_lossy(&text[since..]));
    drop(emu);
    drop(live);
    alive?;
    let mut row = row?;
    row.d4_discards = Some(discards);
    Ok(row)
}

/// A twin: start, one run, stop.
fn on_twin(ctx: &Ctx, rover: &Path, baud: Option<u32>, n: u32) -> Result<Row> {
    let name = match baud {
        Some(_) => "qemu-twin-paced",
        None => "qemu-twin-unpaced",
    };
    let mut twin = Twin::start(rover, baud, &ctx.work, name)?;
    eprintln!("bench: {name}: {n} commands");
    let row = ping(rover, &twin.pty, Target::Sim { baud }, n);
    if row.is_err() {
        twin.check_alive()?;
    }
    row
}

/// Measures the three links.
pub fn measure(ctx: &mut Ctx) -> Result<Measured<Figures>> {
    let qemu_version = match ctx.need(tool())? {
        Ok(v) => v,
        Err(why) => return Ok(Measured::NotMeasured { why }),
    };
    let count = if ctx.quick { 200 } else { 2000 };
    let rover = link::rover(ctx)?;
    let rows = vec![
        on_qemu(ctx, &rover, count).context("the board image on QEMU")?,
        on_twin(ctx, &rover, None, count).context("the twin, unpaced")?,
        on_twin(ctx, &rover, Some(wire::BAUD), count).context("the twin, paced")?,
    ];
    Ok(Measured::Measured(Figures {
        count,
        qemu_version,
        rows,
    }))
}

/// The section's body.
pub fn render(fig: &Figures) -> String {
    let mut s = md::para(&format!(
        "`rover ping` ({} NOPs, each waiting for its answer) against the firmware image \
         of `{}` running in {} (`{}`, UART0 on a pseudo-terminal) and against the twin \
         on a pseudo-terminal, unpaced and at {} baud. The links run one after another \
         in one run, each alone: QEMU is stopped before the first twin starts. Build the \
         client first:",
        fig.count,
        qemu::BOARD_DIR,
        fig.qemu_version,
        qemu::BOARD,
        wire::BAUD
    ));
    s.push_str(&md::commands(&["cargo build --release -p roverhat-cli"]));
    let mut t = Table::aligned(
        &[
            "link",
            "UART pacing",
            "answered / sent",
            "lost",
            "p50, ms",
            "p99, ms",
            "commands/s",
            "D4 discards (board trace)",
            "load (1 min)",
            "reproduce",
        ],
        vec![
            Align::Left,
            Align::Left,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Left,
        ],
    );
    for r in &fig.rows {
        let reproduce: Vec<String> = r
            .target
            .commands(fig.count)
            .iter()
            .map(|c| md::code(c))
            .collect();
        t.row([
            r.target.label(),
            r.target.pacing(),
            format!("{} / {}", r.answered, r.sent),
            r.lost().to_string(),
            opt(r.p50_ms, 3),
            opt(r.p99_ms, 3),
            opt(r.rate(), 1),
            r.d4_discards.map(|d| d.to_string()).unwrap_or_default(),
            opt(r.load1, 2),
            reproduce.join(" then "),
        ]);
    }
    s.push_str(&t.render());
    s.push_str(&md::para(&format!(
        "Commands/s: answers over the client's elapsed time; the wire limit at {} baud \
         is {} commands/s (D23). D4 discards: frames the board dropped on its inter-byte \
         timeout during the run, counted in its UART1 trace (`frame_dropped`, reason \
         `timeout`).",
        wire::BAUD,
        f(wire::rate(), 1)
    )));
    s
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    fn row(target: Target, answered: u32, elapsed_s: f64, p50: f64) -> Row {
        Row {
            target,
            sent: 2000,
            answered,
            elapsed_s,
            min_ms: Some(p50 * 0.8),
            p50_ms: Some(p50),
            p99_ms: Some(p50 * 2.0),
            max_ms: Some(p50 * 10.0),
            d4_discards: (target == Target::Qemu).then_some(3),
            load1: Some(2.5),
        }
    }

    /// QEMU with three answers lost, then the twin unpaced and paced.
    pub fn figures() -> Figures {
        Figures {
            count: 2000,
            qemu_version: "QEMU emulator version 7.2.15".into(),
            rows: vec![
                row(Target::Qemu, 1997, 0.8, 0.25),
                row(Target::Sim { baud: None }, 2000, 0.4, 0.125),
                row(
                    Target::Sim {
                        baud: Some(115_200),
                    },
                    2000,
                    11.5,
                    5.75,
                ),
            ],
        }
    }

    #[test]
    fn trace_discards_are_counted() {
        let trace = concat!(
            r#"{"event":"frame_dropped","reason":"timeout"}"#,
            "\n",
            r#"{"event":"frame_dropped","reason":"checksum"}"#,
            "\n",
            "not json\n",
            r#"{"event":"motor","reason":"timeout"}"#,
            "\n",
            r#"{"event":"frame_dropped","reason":"timeout","t_ms":12}"#,
            "\n",
            r#"{"event":"frame_dropped","#,
        );
        assert_eq!(d4_discards(trace), 2);
        assert_eq!(d4_discards(""), 0);
    }

    #[test]
    fn rows_lose_and_rate() {
        let f = figures();
        assert_eq!(f.rows[0].lost(), 3);
        assert_eq!(f.rows[0].rate(), Some(1997.0 / 0.8));
        let mut empty = f.rows[1].clone();
        empty.elapsed_s = 0.0;
        assert_eq!(empty.rate(), None);
    }

    #[test]
    fn one_table_with_the_commands_of_each_row() {
        let md = render(&figures());
        let rows: Vec<&str> = md
            .lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| link"))
            .collect();
        assert_eq!(rows.len(), 3, "{md}");
        assert!(rows[0].starts_with(
            "| board image on QEMU `mps2-an386` | none: QEMU does not pace its UART | 1997 / 2000 | 3 | 0.250 | 0.500 | 2496.2 | 3 | 2.50 | `cargo xtask qemu --pty-link /tmp/qemu-uart0 &` then `\"${CARGO_TARGET_DIR:-target}\"/release/rover --port /tmp/qemu-uart0 ping --count 2000 --json` |"
        ), "{}", rows[0]);
        assert!(rows[1].starts_with(
            "| twin (`rover sim`), unpaced | none (no `--baud`) | 2000 / 2000 | 0 | 0.125 | 0.250 | 5000.0 |  | 2.50 | `\"${CARGO_TARGET_DIR:-target}\"/release/rover sim --pty-link /tmp/rover-pty --nvm :memory: &` then "
        ), "{}", rows[1]);
        assert!(rows[2].starts_with(
            "| twin (`rover sim --baud 115200`) | 115200 baud | 2000 / 2000 | 0 | 5.750 | 11.500 | 173.9 |"
        ), "{}", rows[2]);
        assert!(rows[2].contains("rover sim --baud 115200 --pty-link /tmp/rover-pty"));
        let words = md.split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(words.contains("QEMU emulator version 7.2.15 (`mps2-an386`"));
        assert!(words.contains("174.5 commands/s (D23)"));
    }
}
