//! Decodes one command frame N times (`CommandFrame::parse` then
//! `Command::decode`), for counting instructions under callgrind.
//!
//! `cargo xtask bench` runs it under `valgrind --tool=callgrind` with N = 0 and
//! N = 1000 and divides the difference of the totals by 1000, so start-up
//! cost cancels out:
//!
//! ```text
//! cargo build --release -p roverhat-protocol --example callgrind_decode
//! valgrind --tool=callgrind target/release/examples/callgrind_decode 1000 set_all_finite
//! ```
//!
//! Arguments: `N [nop | set_motor1 | set_all_finite]` (default
//! `set_all_finite`, the largest mailbox).

use std::hint::black_box;
use std::process::ExitCode;

use roverhat_protocol::command::{Command, Throttle, TimedThrottle, Timeout};
use roverhat_protocol::frame::CommandFrame;

fn frame(name: &str) -> Option<[u8; 27]> {
    let cmd = match name {
        "nop" => Command::Nop,
        "set_motor1" => Command::SetMotor1(Throttle::saturating(-75)),
        "set_all_finite" => {
            let t = |p, ms| {
                TimedThrottle::new(
                    Throttle::saturating(p),
                    Timeout::millis(ms).unwrap_or(Timeout::Unchanged),
                )
            };
            Command::SetAllFinite([
                t(50, 250),
                t(-50, 250),
                t(100, 1000),
                TimedThrottle::UNCHANGED,
            ])
        }
        _ => return None,
    };
    Some(CommandFrame::from(cmd).to_bytes())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n = args.first().and_then(|a| a.parse::<u64>().ok());
    let name = args.get(1).map_or("set_all_finite", String::as_str);
    let (Some(n), Some(bytes)) = (n, frame(name)) else {
        eprintln!("usage: callgrind_decode N [nop | set_motor1 | set_all_finite]");
        return ExitCode::from(2);
    };
    let mut ok = 0u64;
    for _ in 0..n {
        let decoded = CommandFrame::parse(black_box(&bytes[..]))
            .and_then(|f| Command::decode(f.command_id, &f.mailbox));
        ok += u64::from(black_box(decoded).is_ok());
    }
    if ok != n {
        eprintln!("{} of {n} decodes failed", n - ok);
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}
