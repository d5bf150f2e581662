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
        let sys = set
            .and_then(|s| s.stats(Client::Sdk))
            .and_then(|st| st.sys_us);
        if let (Some(a), Some(b), None) = (sys, cpu(Client::Pyserial), set.and_then(|s| s.baud)) {
            if b > 0.0 {
                t.row([
                    "the same, the SDK's system time alone".to_string(),
                    format!("{} µs: {}", f(a, 1), f(a / b, 2)),
                    "(the kernel's part of a blocking request/response)".to_string(),
                    String::new(),
                ]);
            }
        }
        for (floor, what) in [
            (
                Client::Floor,
                "the floor: write, poll, read and nothing else (`floor_ping`)",
            ),
            (
                Client::FloorVmin,
                "the floor without a timeout (`floor_ping --wait vmin`)",
            ),
        ] {
            if let (Some(a), Some(b)) = (cpu(floor), cpu(Client::Pyserial)) {
                if b > 0.0 {
                    t.row([
                        format!("{what}, of pyserial's"),
                        format!("{} µs: {}", f(a, 1), f(a / b, 2)),
                        "(what any blocking client pays on this port)".to_string(),
                        String::new(),
                    ]);
                }
            }
        }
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
            if sp.runs > 1 {
                format!(
                    "twin speed, `twin_speed {}` (median of {} runs)",
                    sp.virtual_s, sp.runs
                )
            } else {
                format!("twin speed, `twin_speed {}`", sp.virtual_s)
            },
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

    let acc_fig = measured(r.accumulators.as_ref());
    let from = match acc_fig.and_then(|a| a.rounds.as_ref()) {
        Some(_) => ", interleaved rounds",
        None => "",
    };
    match acc_fig.and_then(accumulators::Figures::slowest) {
        Some((ratio, kind, acc)) => t.row([
            format!("accumulator, slowest input against noise (1 MiB{from})"),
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
        for (acc, ratio, kind) in cg.accumulator_ratios() {
            t.row([
                format!("the same by instructions (callgrind), `{acc}`"),
                format!("{} (`{kind}`)", f(ratio, 2)),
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
    s.push_str(&md::para(
        "What each change of this round bought, measured when it was made, before and \
         after in one session (instruction counts where they apply, since other builds \
         shared the machine):",
    ));
    for note in NOTES {
        s.push_str(&format!("- {note}\n"));
    }
    s.push('\n');
    s
}

/// What each change bought, as measured when it was made (before and after
/// in one session, the command given).
const NOTES: [&str; 14] = [
    "Accumulators: a rejected candidate is not rescanned. Where each preamble ends \
     inside a candidate (a bit per offset) and the running XOR there are noted as the \
     bytes arrive, so the next candidate is found by `trailing_zeros` and checked by one \
     XOR, and the buffer (two frames long) moves by an offset, not by copying; frame \
     bodies are XORed and searched eight bytes at a time; the typed accumulators do \
     not check a checked frame again. Instructions a byte (`callgrind_accumulator`, \
     `CommandAccumulator` / `ResponseAccumulator`): back-to-back preambles 51.0 / 82.0 \
     to 38.8 / 38.7, noise 21.0 / 20.0 to 11.0 / 11.0, valid frames 21.4 / 19.2 to \
     17.0 / 12.4. Divan, same session, 1 MiB, fastest sample: back-to-back preambles \
     208 / 158 MB/s to 536 / 512 MB/s, noise 1.16 / 1.24 GB/s to 1.95 / 1.95 GB/s. The \
     growth from 64 KiB to 1 MiB fell from 49 % to under 10 %. The ratio to noise moved \
     less than the throughput because the noise path (the preamble hunt, now a loop \
     over the slice with the state in registers) sped up too. D3 is unchanged: \
     `crates/protocol/tests/it/d3_previous.rs` checks every event, rest, counter and \
     partial frame against the previous implementation.",
    "Twin: a one-entry memo of `sin_cos` (the heading does not change while the rover \
     drives straight, stands or pushes a wall) and, at rest, a step that changes no bit \
     of the state ends the run of steps (every later step would be the same). \
     `valgrind --tool=callgrind twin_speed 60`: 69.2 million instructions before, 59.6 \
     after the memo, 50.6 after the skip, 47.6 with the accumulator and trace-parse \
     changes: 0.69 of before. `twin_speed 600`, best of 8 alternating runs, one session: \
     6945x before, 9075x after. Every bit is kept: `crates/sim/tests/it/golden.rs` holds \
     a digest of every response byte and the plant's pose, speed and yaw rate every \
     10 ms of two seeded two-minute runs, taken before the change, and a seeded trace \
     (`rover sim --trace`) compared equal byte for byte.",
    "Accumulators, second step: the four bytes that complete a candidate are taken as \
     one word (stored, XORed and searched for a preamble's end at once); a rejected \
     candidate moves back by a constant-size copy of one frame, not `memmove`; the \
     skipped count follows from the other counters instead of being counted at every \
     byte; a candidate that its last word ends is checked with the state in registers. \
     Instructions a byte, same session, command / response: back-to-back preambles \
     36.6 / 36.6 to 18.6 / 17.6, noise 11.1 / 11.1 to 11.1 / 11.1, valid frames \
     15.4 / 11.1 to 13.8 / 10.1: the preambles at 0.60 / 0.63 of noise (0.30 before). \
     Divan medians, 1 MiB: preambles 5.93 / 5.67 ms to 2.09 / 2.11 ms. The noise \
     loop's code is the same, but its time follows where the linker puts it (a \
     32-byte boundary on this CPU): 1.17 to 1.84 ms for the response accumulator in \
     that session, at an unchanged instruction count. The property tests against the \
     reference model and the previous implementation are unchanged and pass.",
    "Accumulators, third step: a long chunk is copied, XORed and searched for `DE` a \
     word at a time without a call to `memcpy`, and its preambles are found from the \
     `DE` bytes with the four bytes before each in registers (no window shifted a byte \
     at a time, which made a chain of dependent shifts); a candidate one word short is \
     known by its length; a candidate dropped at its last word is counted once (four \
     skipped bytes and a checksum error follow from one counter); the buffer holds four \
     frames, so a rejected candidate's bytes move back a third as often. Instructions \
     a byte, command / response, same session: back-to-back preambles 18.13 / 17.62 to \
     15.36 / 15.09, noise 11.09 / 11.10 to 11.12 / 11.13, valid frames 13.84 / 10.12 to \
     12.51 / 9.93 (preambles at 0.72 / 0.74 of noise). Divan medians, 1 MiB, alternating \
     runs: preambles 439 / 458 to 500 / 611 MB/s, near-valid 350 / 421 to 450 / 551 MB/s. \
     The noise loop's machine code is the same in every build, but its time follows \
     where it lands against 32-byte boundaries (this CPU slows a compare-and-jump that \
     crosses or ends on one): 578 MB/s in some builds and 900 in others, which moves a \
     ratio to noise by up to half while the instruction counts stay put. Minimal board \
     image 20,140 to 20,812 B of flash, 2,952 to 3,064 B of RAM. `d3_previous.rs` and \
     `prop.rs` are unchanged and pass; 30 s of each accumulator fuzz target, no crash.",
    "Twin, second step (`valgrind --tool=callgrind twin_speed 60`, 47.7 million \
     instructions before): the plant steps four motors with the same inputs once \
     (46.9); the firmware stops feeding UART input once it is used up (46.2); without \
     a trace the twin lets the firmware split its input at frames instead of running \
     a second accumulator for the observer (42.7); XOR eight bytes at a time and \
     response fields at constant offsets (40.4, 37.7 with the timer table's mask of \
     armed slots and the ADC rounding without `round`); a loop of its own for \
     driving straight, checked bit for bit against the general step by a test, with \
     friction's change of speed taken once per direction (32.8): 0.69 of before. \
     `twin_speed 600`, 8 alternating runs on a loaded machine: median 4812x before, \
     6300x after (1.31). What is left is a chain of three dependent divisions a step \
     and the sensor noise's `ln` and `sin_cos` (about 14 % of the samples), which no \
     exact rewrite shortens. The goldens (`golden.rs`, `determinism.rs`) are unchanged \
     and pass.",
    "Twin, third step, changing bits on purpose: the motors' step takes its constants \
     folded in once (`MotorStep`: the current's decay and drive, back-EMF, torque over \
     the wheel radius and viscous drag as multiplications, no division a step), and four \
     motors in step are one recurrence of speed and current (`FourWheels`: the new speed \
     from the old speed and current, so a step is two short chains side by side); the \
     sensor noise draws its normal deviates by `rand_distr`'s ziggurat instead of \
     Box-Muller (a logarithm, a root and a sine a pair); a plant whose last step changed \
     no bit takes none until its throttles, battery or pose change; the example sends a \
     prebuilt NOP frame and drains each answer into one buffer \
     (`Twin::drain_uart_output`). `valgrind --tool=callgrind twin_speed 60`: 34.30 \
     million instructions before, 32.09 after the motor step, 27.80 after the ziggurat, \
     26.50 after the buffer, 26.44 with the accumulators' third step, 25.67 after the \
     settled plant, 25.51 with four motors in step: 0.74 of before. `twin_speed 600`, 21 \
     alternating runs of the two builds, one session: median 4592x before (3618x to \
     6188x), 9793x after (6626x to 12405x), 2.13 times. The host runs this machine in \
     two states for seconds at a time, which puts a run near 7000x or near 12000x, so \
     the section's median says which state its runs met. The pose, speed, yaw rate and \
     currents move by rounding alone (over the golden run's two minutes at most 2e-14 \
     of a metre, radian or ampere from before), and every noisy sample is a different \
     draw from the same distribution; the golden digest \
     (`crates/sim/tests/it/golden.rs`) was retaken with that said beside it, and \
     `straight_steps_change_no_bit` still holds the straight loop to the general step \
     bit for bit.",
    "UART, the twin's turnaround: after an answer's last byte a paced twin keeps \
     polling for 2 ms instead of blocking until the next command wakes it \
     (`PACED_TURNAROUND` in `crates/sim/src/serve.rs`), so a command's 27 byte times \
     start without a scheduler wake-up. 3 alternating rounds of 1000 NOPs each, one \
     client build, quiet machine: median round trip 5.778 / 5.792 / 5.789 ms before, \
     5.760 / 5.768 / 5.768 ms after; 171.6 to 172.6 commands/s before, 172.7 to 173.0 \
     after (0.990 of the wire limit). The twin polls without pause between paced bytes already, so \
     its CPU per wall second is unchanged while a host drives it; idle, it blocks in `poll` \
     as before.",
    "Tried and dropped: stepping the second motor of a side only when it differs from \
     the first (the divisions halve) bought nothing measurable; a bounding-box test at \
     the heading before the corners' (exact: its margin is far above their rounding) \
     bought nothing either, as only about 2,600 of the 107,000 straight steps of \
     `twin_speed 60` come near enough to a wall to need the corners.",
    "SDK serial transport: after a command the client announces the reply's length \
     (`Transport::expect_reply`); the port waits for its first byte, lets the wire \
     time of the rest go by less a byte and a half and the timer's slack, then reads what has \
     come, so a reply paced a byte at a time costs three wake-ups, not 39; bytes that \
     come at once are read at once. Writes no longer `tcdrain`, and input is cleared \
     only when there is some. `strace -f -c`, per command: paced 35.2 to 8.2 system \
     calls (strace itself slows the old per-byte loop, which makes about 80 without \
     it), unpaced 7.0 to 5.0. CPU per command over the paced twin, same session: 220 to \
     460 µs before, 60 to 90 µs after, pyserial 310 to 470 µs; the median round trip \
     unchanged (5.835 to 5.855 ms before, 5.830 to 6.005 ms after, load-dependent).",
    "SDK serial transport, second step: on Unix the port's descriptor is written and \
     read directly, non-blocking (the port's own `write` and `read` each `poll` first), \
     so a frame goes out in one call and, once a paced reply's wire time has gone by, \
     what has come is read without waiting first; and a client asks the link for stale \
     input only when the line is not quiet (P7: after a timeout, whose answer may still \
     come, stray bytes or an answer that was not the last byte read, until every frame \
     written has had its answer). `strace -f -c`, per command: unpaced 5.0 to 3.0 (one \
     write, one `ppoll`, one read), paced 8.5 to 6.8. One twin of each kind, the two \
     builds alternating, 3 rounds, same session: unpaced CPU per command 18.5 to 15.1 \
     µs (pyserial 41.3 µs), median round trip 51 to 44 µs; paced median round trip \
     5.766 to 5.758 ms, 0 of 3000 answers lost on either link.",
    "Unpaced, the SDK makes the fewest calls a request/response needs, and most of its \
     CPU is system time: the write to the pty, the blocking wait with its two context \
     switches, the read. The floor rows measure that cost directly: `floor_ping` (an \
     example of `roverhat-sim`) makes those three calls on the raw descriptor and nothing \
     else, and without a timeout (`--wait vmin`, a `read` that blocks until the 39 bytes \
     are there) two. A client that blocks for its answer pays the floor whatever it does \
     around it, and one that polls without blocking spends the whole round trip on a \
     CPU. `perf record` of the SDK's unpaced run puts a quarter of its samples in \
     `queue_work_on` (the pty write handing the bytes to the kernel's worker thread) and \
     a sixth in `finish_task_switch` (the wait's context switches). Where the floor is \
     over a fifth of pyserial's CPU, as in this run, the goal of 0.2 is out of reach of \
     any blocking client on this port; the SDK's distance from the floor is what the \
     code controls.",
    "P8 (`docs/decisions.md`): x86-64 builds keep every jump inside a 32-byte block \
     (LLVM's `-x86-branches-within-32B-boundaries`, in `.cargo/config.toml`), so a hot \
     loop's speed no longer follows where the linker puts it. Divan, 1 MiB, one session, \
     the same source built both ways (command / response): noise 571 / 891 MB/s in one \
     build and 909 / 579 in the next without it, 758 / 758 with it; near-valid 494 / 594 \
     MB/s (0.65 / 0.79 of noise), preambles 668 / 687 (0.88 / 0.91). `twin_speed 600`, 25 \
     alternating runs of each: median 7362x without, 8821x with (the host's two states \
     make either figure move by half). Instructions a byte grow by the padding: noise \
     11.1 to 12.1. The firmware images (Cortex-M) are built as before.",
    "Accumulator ratios from interleaved rounds (`accumulator_rounds`, an example of \
     `roverhat-protocol`, on the inputs the divan benchmark feeds, now shared in \
     `crates/protocol/benches/inputs/mod.rs`): divan times one input after another, and \
     in one full run the machine's slow state set in between them, so noise read 754 \
     MB/s and back-to-back preambles 348 (0.46), while their fastest samples were 765 \
     and 592. Timed in rounds, every input once a round in a shifting order, two runs \
     of 101 rounds, one in the slow state throughout (noise 389 MB/s) and one in the \
     fast (745 MB/s), gave `CommandAccumulator` near-valid at 0.61 and 0.65 of noise \
     and `ResponseAccumulator` preambles at 0.78 and 0.77; 1 MiB over 64 KiB stayed \
     within 3 % for every input in both. The instruction counts now include the \
     near-valid input: 16.5 instructions a byte against noise's 12.1 for the command \
     accumulator, its costliest.",
    "UART gap that is left, per round trip over the 66-byte wire time (untraced, the \
     figures above): the unpaced median round trip (two pty hops, the serve loop, the \
     firmware, the client's wake-up) is what a paced command adds to its wire time, \
     less the twin's turnaround that the change above removed. The client's share is \
     one wake-up at the last byte; the pty hops are the kernel's (each write to a pty \
     is handed to the reader by a worker thread); the rest of the mean over the median \
     is runs the scheduler delays.",
];
