//! `cargo xtask bench`: measures the project's performance figures, writes
//! them as JSON (`target/bench/figures.json`) and renders them into
//! `BENCHMARKS.md`.
//!
//! Each section of the report is a module with a `measure` that returns
//! typed figures and a `render` that turns them into Markdown: headings,
//! the commands that reproduce each figure, tables of the figures, ratios
//! computed from them and each goal beside its figure. The renderer says
//! nothing the figures do not show.
//!
//! | section | what it measures |
//! |---|---|
//! | `machine` | nproc, CPU, rustc, load, git revision |
//! | `goals` | each figure of the performance goals beside its goal (from the other sections' figures) |
//! | `accumulators` | frame accumulator MB/s on four inputs at 64 KiB and 1 MiB (divan) |
//! | `firmware_core` | commands per second through the firmware core (divan) |
//! | `callgrind` | instructions per decode and per firmware command (valgrind) |
//! | `uart_sim` | commands per second through `rover sim --baud 115200` on a pty, SDK and pyserial clients, against the D23 wire limit |
//! | `pyserial_peer` | `bench/pyserial_ping.py` (venv from `bench/requirements.txt`) beside the SDK, same run |
//! | `host_overhead` | round trips and CPU per command without pacing |
//! | `syscalls` | system calls per command of the SDK and pyserial, paced and unpaced (`strace -c`) |
//! | `sim_speed` | virtual over real time of the twin unpaced (`twin_speed`) |
//! | `footprint` | flash and RAM on `thumbv7em-none-eabihf` of the minimal board and the QEMU board image (as `cargo xtask footprint`), and of the nRF52840 image (as `cargo xtask nrf`) |
//! | `qemu` | `rover ping` against the board image on QEMU `mps2-an386` beside the twin, unpaced and at 115200 baud |
//! | `network` | `rover ping` and `bench/tcp_ping.py` through socat and ser2net in front of the paced twin (as `cargo xtask bench-network`) |
//! | `fleet` | 100 twins, each with its MQTT bridge, through one local mosquitto, beside one bridge alone (as `cargo xtask bench-fleet`) |
//! | `python` | `bench/python_ping.py` (the `roverhat` package, `pip install .`) beside `bench/pyserial_ping.py`, one paced twin |
//!
//! `--only NAME,... --from FIGURES.json` measures those sections and keeps
//! the others' figures from the earlier run ([`merge`]).
//!
//! The link sections (`uart_sim`, `pyserial_peer`, `host_overhead`) build
//! the release `rover` once and run `rover sim` in the background; a guard
//! stops it however the task ends, and Ctrl-C stops every child. Every
//! child runs under a time limit.
//!
//! A missing tool (valgrind, python3-venv, the thumb target, llvm-size,
//! qemu-system-arm, socat, ser2net, mosquitto; maturin comes from PyPI) is
//! installed when possible (apt as root) and otherwise fails the run;
//! `--skip` reports that section as not measured instead.
//!
//! To add a section: a module with `TITLE`, `measure` and `render`, its
//! name in [`SECTIONS`], a field in [`Report`], and a line in `measure_one`
//! and `render`.

mod accumulators;
mod callgrind;
mod divan;
mod firmware_core;
mod fleet;
mod footprint;
mod goals;
mod host_overhead;
mod link;
mod machine;
mod md;
mod network;
mod proc;
mod pyserial_peer;
mod python;
mod qemu;
mod sim_speed;
mod syscalls;
mod twin;
mod uart_sim;

use crate::util;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// The sections, in report order.
pub const SECTIONS: [&str; 15] = [
    "machine",
    "goals",
    "accumulators",
    "firmware_core",
    "callgrind",
    "uart_sim",
    "pyserial_peer",
    "host_overhead",
    "syscalls",
    "sim_speed",
    "footprint",
    "qemu",
    "network",
    "fleet",
    "python",
];

/// Options of `cargo xtask bench`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Fewer divan samples, only the headline callgrind runs, short link
    /// runs (200 paced commands a client, one round), 100 NOPs through each
    /// bridge, 3 s a fleet run
    #[arg(long)]
    pub quick: bool,
    /// Where to write the report [default: BENCHMARKS.md at the root]
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Run only these sections (machine is always included); with
    /// `--from FIGURES.json`, keep every other section's figures from that
    /// earlier run
    #[arg(long, value_name = "NAME,...", value_delimiter = ',')]
    pub only: Vec<String>,
    /// Print the section names and exit
    #[arg(long)]
    pub list: bool,
    /// Report a section whose tool is missing as not measured instead of
    /// failing
    #[arg(long)]
    pub skip: bool,
    /// The figures of an earlier run (its `target/bench/figures.json`).
    /// Alone: render them, measuring nothing. With `--only`: measure those
    /// sections and keep every other section's figures from the file (the
    /// merge is written to `target/bench/figures.json`)
    #[arg(long, value_name = "FIGURES.json")]
    pub from: Option<PathBuf>,
}

/// The wire of D23: a 27-byte command and its 39-byte response at 115200
/// baud, 10 bits a byte (8N1).
pub mod wire {
    /// Baud rate of the UART.
    pub const BAUD: u32 = 115_200;
    /// Bytes of a command frame.
    pub const COMMAND: u32 = 27;
    /// Bytes of a response frame.
    pub const RESPONSE: u32 = 39;
    /// Bits a byte takes on the line.
    pub const BITS: u32 = 10;

    /// Microseconds a command and its response occupy the wire.
    pub fn us() -> f64 {
        f64::from((COMMAND + RESPONSE) * BITS) / f64::from(BAUD) * 1e6
    }

    /// Commands a second a host that waits for each response can do.
    pub fn rate() -> f64 {
        f64::from(BAUD) / f64::from((COMMAND + RESPONSE) * BITS)
    }

    /// The calculation, as the report shows it.
    pub fn formula() -> String {
        format!(
            "({COMMAND} + {RESPONSE}) bytes x {BITS} bits / {BAUD} baud = {:.2} µs a command, {:.1} commands/s",
            us(),
            rate()
        )
    }
}

/// A section's figures, or why it was not measured (`--skip`).
#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(rename_all = "snake_case")]
pub enum Measured<T> {
    /// The figures.
    Measured(T),
    /// A tool was missing and `--skip` was given.
    NotMeasured {
        /// What was missing.
        why: String,
    },
}

/// Everything one run measured.
#[derive(Serialize, Deserialize, Debug, Clone)]
pub struct Report {
    /// `--quick` was given.
    pub quick: bool,
    /// The sections run, in report order.
    pub sections: Vec<String>,
    /// The machine and revision.
    pub machine: machine::Figures,
    /// Accumulator throughput.
    pub accumulators: Option<Measured<accumulators::Figures>>,
    /// Firmware core on the host.
    pub firmware_core: Option<Measured<firmware_core::Figures>>,
    /// Instruction counts.
    pub callgrind: Option<Measured<callgrind::Figures>>,
    /// The twin at 115200 baud (uart_sim and pyserial_peer).
    pub paced: Option<Measured<link::Set>>,
    /// The twin without pacing (host_overhead).
    pub unpaced: Option<Measured<link::Set>>,
    /// System calls per command.
    #[serde(default)]
    pub syscalls: Option<Measured<syscalls::Figures>>,
    /// The twin's speed factor.
    pub sim_speed: Option<Measured<sim_speed::Figures>>,
    /// Firmware flash and RAM, both images.
    pub footprint: Option<Measured<footprint::Figures>>,
    /// `rover ping` against QEMU and the twin.
    pub qemu: Option<Measured<qemu::Figures>>,
    /// Bridges in front of the paced twin.
    #[serde(default)]
    pub network: Option<Measured<crate::network::Report>>,
    /// Twins through mosquitto.
    #[serde(default)]
    pub fleet: Option<Measured<crate::fleet::Report>>,
    /// The Python package beside pyserial.
    #[serde(default)]
    pub python: Option<Measured<link::Set>>,
    /// Wall time of the whole run, s.
    pub run_time_s: u64,
}

/// What the sections share during a run.
#[derive(Debug)]
pub struct Ctx {
    /// `--quick`.
    pub quick: bool,
    skip: bool,
    /// Scratch files of this run (`target/bench/work`).
    pub work: PathBuf,
    rover: Option<PathBuf>,
    peer: Option<Result<link::Peer, String>>,
}

impl Ctx {
    /// A tool a section needs: `Ok(Ok(tool))`, `Ok(Err(why))` when it is
    /// missing and `--skip` was given, an error otherwise.
    pub fn need<T>(&self, tool: Result<T>) -> Result<Result<T, String>> {
        match tool {
            Ok(t) => Ok(Ok(t)),
            Err(e) if self.skip => {
                eprintln!("bench: not measured (--skip): {e:#}");
                Ok(Err(format!("{e:#}")))
            }
            Err(e) => {
                Err(e.context("a tool is missing (--skip reports the section as not measured)"))
            }
        }
    }
}

/// Runs the task.
pub fn run(args: &Args) -> Result<()> {
    if args.list {
        for s in SECTIONS {
            println!("{s}");
        }
        return Ok(());
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| util::root().join("BENCHMARKS.md"));
    let earlier = match &args.from {
        Some(path) => Some(read_figures(path)?),
        None => None,
    };
    let report = match earlier {
        Some(earlier) if args.only.is_empty() => {
            if args.quick || args.skip {
                bail!("--from without --only measures nothing: --quick and --skip need --only");
            }
            earlier
        }
        earlier => {
            let sections = select(&args.only)?;
            proc::stop_children_on_interrupt()?;
            let fresh = measure(args, sections)?;
            let report = match earlier {
                Some(e) => merge(e, fresh),
                None => fresh,
            };
            let json = util::target_dir().join("bench/figures.json");
            std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
                .with_context(|| format!("cannot write {}", json.display()))?;
            eprintln!("bench: wrote {}", json.display());
            report
        }
    };
    std::fs::write(&out, render(&report))
        .with_context(|| format!("cannot write {}", out.display()))?;
    eprintln!("bench: wrote {} ({} s)", out.display(), report.run_time_s);
    Ok(())
}

fn read_figures(path: &std::path::Path) -> Result<Report> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a figures file", path.display()))
}

/// The figures of `fresh` for the sections it ran, those of `earlier` for
/// every other section; the sections of both, in report order. The machine
/// and run time are `fresh`'s; `quick` if either was.
pub fn merge(earlier: Report, fresh: Report) -> Report {
    let ran = |names: &[&str]| names.iter().any(|n| fresh.sections.iter().any(|s| s == n));
    fn pick<T>(take: bool, fresh: Option<T>, earlier: Option<T>) -> Option<T> {
        if take {
            fresh
        } else {
            earlier
        }
    }
    let sections = SECTIONS
        .iter()
        .filter(|s| {
            fresh
                .sections
                .iter()
                .chain(&earlier.sections)
                .any(|x| x == *s)
        })
        .map(|s| (*s).to_string())
        .collect();
    Report {
        quick: fresh.quick || earlier.quick,
        sections,
        accumulators: pick(
            ran(&["accumulators"]),
            fresh.accumulators,
            earlier.accumulators,
        ),
        firmware_core: pick(
            ran(&["firmware_core"]),
            fresh.firmware_core,
            earlier.firmware_core,
        ),
        callgrind: pick(ran(&["callgrind"]), fresh.callgrind, earlier.callgrind),
        paced: pick(
            ran(&["uart_sim", "pyserial_peer"]),
            fresh.paced,
            earlier.paced,
        ),
        unpaced: pick(ran(&["host_overhead"]), fresh.unpaced, earlier.unpaced),
        syscalls: pick(ran(&["syscalls"]), fresh.syscalls, earlier.syscalls),
        sim_speed: pick(ran(&["sim_speed"]), fresh.sim_speed, earlier.sim_speed),
        footprint: pick(ran(&["footprint"]), fresh.footprint, earlier.footprint),
        qemu: pick(ran(&["qemu"]), fresh.qemu, earlier.qemu),
        network: pick(ran(&["network"]), fresh.network, earlier.network),
        fleet: pick(ran(&["fleet"]), fresh.fleet, earlier.fleet),
        python: pick(ran(&["python"]), fresh.python, earlier.python),
        machine: fresh.machine,
        run_time_s: fresh.run_time_s,
    }
}

/// The sections to run: `machine` and those of `--only` in report order,
/// or all.
fn select(only: &[String]) -> Result<Vec<String>> {
    for name in only {
        if !SECTIONS.contains(&name.as_str()) {
            bail!(
                "no such section: {name} (the sections: {})",
                SECTIONS.join(", ")
            );
        }
    }
    Ok(SECTIONS
        .iter()
        .filter(|s| {
            only.is_empty() || ["machine", "goals"].contains(*s) || only.iter().any(|o| o == *s)
        })
        .map(|s| (*s).to_string())
        .collect())
}

fn measure(args: &Args, sections: Vec<String>) -> Result<Report> {
    let start = Instant::now();
    let work = util::target_dir().join("bench/work");
    if work.exists() {
        std::fs::remove_dir_all(&work)
            .with_context(|| format!("cannot empty {}", work.display()))?;
    }
    std::fs::create_dir_all(&work).with_context(|| format!("cannot make {}", work.display()))?;
    let mut ctx = Ctx {
        quick: args.quick,
        skip: args.skip,
        work,
        rover: None,
        peer: None,
    };
    let mut r = Report {
        quick: args.quick,
        sections: sections.clone(),
        machine: machine::measure(args.quick)?,
        accumulators: None,
        firmware_core: None,
        callgrind: None,
        paced: None,
        unpaced: None,
        syscalls: None,
        sim_speed: None,
        footprint: None,
        qemu: None,
        network: None,
        fleet: None,
        python: None,
        run_time_s: 0,
    };
    for s in &sections {
        eprintln!("bench: section {s} ({} s)", start.elapsed().as_secs());
        measure_one(&mut ctx, &mut r, s).with_context(|| format!("section {s}"))?;
    }
    r.run_time_s = start.elapsed().as_secs();
    Ok(r)
}

fn measure_one(ctx: &mut Ctx, r: &mut Report, section: &str) -> Result<()> {
    match section {
        "machine" | "goals" => {}
        "accumulators" => r.accumulators = Some(accumulators::measure(ctx)?),
        "firmware_core" => r.firmware_core = Some(firmware_core::measure(ctx)?),
        "callgrind" => r.callgrind = Some(callgrind::measure(ctx)?),
        "uart_sim" | "pyserial_peer" => {
            if r.paced.is_none() {
                r.paced = Some(link::measure(ctx, link::Setting::Paced)?);
            }
        }
        "host_overhead" => r.unpaced = Some(link::measure(ctx, link::Setting::Unpaced)?),
        "syscalls" => r.syscalls = Some(syscalls::measure(ctx)?),
        "sim_speed" => r.sim_speed = Some(sim_speed::measure(ctx)?),
        "footprint" => r.footprint = Some(footprint::measure(ctx)?),
        "qemu" => r.qemu = Some(qemu::measure(ctx)?),
        "network" => r.network = Some(network::measure(ctx)?),
        "fleet" => r.fleet = Some(fleet::measure(ctx)?),
        "python" => r.python = Some(python::measure(ctx)?),
        other => bail!("no such section: {other}"),
    }
    Ok(())
}

/// A section: its heading, then its figures or why there are none.
fn section<T>(title: &str, m: Option<&Measured<T>>, body: impl FnOnce(&T) -> String) -> String {
    let mut s = md::heading(title);
    match m {
        Some(Measured::Measured(t)) => s.push_str(&body(t)),
        Some(Measured::NotMeasured { why }) => {
            s.push_str(&md::para(&format!("Not measured (`--skip`): {why}.")));
        }
        None => s.push_str(&md::para("Not measured in this run.")),
    }
    s
}

/// The report.
pub fn render(r: &Report) -> String {
    let mut s = String::from("# Benchmarks\n\n");
    s.push_str(&md::para(
        "Written by `cargo xtask bench` (figures in `target/bench/figures.json`; \
         those of this report are kept in `bench/figures.json`, so that \
         `cargo xtask bench --only SECTION --from bench/figures.json` remeasures \
         one section and keeps the rest); rerun it to refresh every figure. Each figure comes with the command \
         that reproduces it. Absolute numbers depend on the machine and its \
         load; ratios between figures of one run are what to compare.",
    ));
    for name in &r.sections {
        s.push_str(&match name.as_str() {
            "machine" => machine::render(&r.machine, r.quick),
            "goals" => goals::render(r),
            "accumulators" => section(
                accumulators::TITLE,
                r.accumulators.as_ref(),
                accumulators::render,
            ),
            "firmware_core" => section(
                firmware_core::TITLE,
                r.firmware_core.as_ref(),
                firmware_core::render,
            ),
            "callgrind" => section(callgrind::TITLE, r.callgrind.as_ref(), callgrind::render),
            "uart_sim" => section(uart_sim::TITLE, r.paced.as_ref(), uart_sim::render),
            "pyserial_peer" => section(
                pyserial_peer::TITLE,
                r.paced.as_ref(),
                pyserial_peer::render,
            ),
            "host_overhead" => section(
                host_overhead::TITLE,
                r.unpaced.as_ref(),
                host_overhead::render,
            ),
            "syscalls" => section(syscalls::TITLE, r.syscalls.as_ref(), syscalls::render),
            "sim_speed" => section(sim_speed::TITLE, r.sim_speed.as_ref(), sim_speed::render),
            "footprint" => section(footprint::TITLE, r.footprint.as_ref(), footprint::render),
            "qemu" => section(qemu::TITLE, r.qemu.as_ref(), qemu::render),
            "network" => section(network::TITLE, r.network.as_ref(), network::render),
            "fleet" => section(fleet::TITLE, r.fleet.as_ref(), fleet::render),
            "python" => section(python::TITLE, r.python.as_ref(), python::render),
            _ => String::new(),
        });
    }
    s.push_str(&format!("Run time: {} s.\n", r.run_time_s));
    s
}

#[cfg(test)]
mod tests;
