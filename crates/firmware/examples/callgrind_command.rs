//! Runs one command through the firmware core N times, for counting
//! instructions under callgrind: a complete 27-byte frame in through
//! `Device::handle(now, Input::Uart(..))`, then every output drained with
//! `poll_output`, the 39-byte response among them.
//!
//! `cargo xtask bench` runs it under `valgrind --tool=callgrind` with N = 0 and
//! N = 1000 and divides the difference of the totals by 1000, so boot and
//! start-up cost cancel out:
//!
//! ```text
//! cargo build --release -p roverhat-firmware --example callgrind_command
//! valgrind --tool=callgrind target/release/examples/callgrind_command 1000 set_motor1
//! ```
//!
//! Arguments: `N [set_motor1 | nop | nop_telemetry]` (default `set_motor1`,
//! which alternates +50 % and -50 % so the motors change every time;
//! `nop_telemetry` turns telemetry on first, so each response samples the
//! sensors). Host only: it uses `std` for its arguments.

use std::hint::black_box;
use std::process::ExitCode;

use roverhat_firmware::hal::{Parts, StillBoard};
use roverhat_firmware::settings::NVM_MIN_CAPACITY;
use roverhat_firmware::{ButtonState, Device, Input, Instant, Output};
use roverhat_protocol::command::{Command, Switch, Throttle};
use roverhat_protocol::frame::{CommandFrame, COMMAND_FRAME_LEN, RESPONSE_FRAME_LEN};

type Board = StillBoard<NVM_MIN_CAPACITY>;

fn frame(cmd: Command) -> [u8; COMMAND_FRAME_LEN] {
    CommandFrame::from(cmd).to_bytes()
}

/// Feeds `bytes` at `now`, drains; returns the number of UART responses.
fn send(dev: &mut Device<Board>, now: Instant, bytes: &[u8]) -> u64 {
    dev.handle(now, Input::Uart(black_box(bytes)));
    let mut responses = 0;
    while let Some(out) = dev.poll_output() {
        if let Output::Uart(rsp) = black_box(out) {
            let rsp: [u8; RESPONSE_FRAME_LEN] = black_box(rsp);
            responses += u64::from(rsp.len() == RESPONSE_FRAME_LEN);
        }
    }
    responses
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n = args.first().and_then(|a| a.parse::<u64>().ok());
    let name = args.get(1).map_or("set_motor1", String::as_str);
    let (frames, telemetry) = match name {
        "set_motor1" => (
            vec![
                frame(Command::SetMotor1(Throttle::saturating(50))),
                frame(Command::SetMotor1(Throttle::saturating(-50))),
            ],
            false,
        ),
        "nop" => (vec![frame(Command::Nop)], false),
        "nop_telemetry" => (vec![frame(Command::Nop)], true),
        _ => (Vec::new(), false),
    };
    let Some(n) = n.filter(|_| !frames.is_empty()) else {
        eprintln!("usage: callgrind_command N [set_motor1 | nop | nop_telemetry]");
        return ExitCode::from(2);
    };

    let mut dev = Device::new(Parts::still(), Instant::ZERO, ButtonState::Released);
    while dev.poll_output().is_some() {}
    let mut now = Instant::from_millis(1);
    if telemetry {
        send(&mut dev, now, &frame(Command::ControlTelemetry(Switch::On)));
    }

    let mut responses = 0;
    for i in 0..n {
        now = now.saturating_add_micros(1000);
        let bytes = frames
            .get(i as usize % frames.len())
            .map_or(&[][..], |f| &f[..]);
        responses += send(&mut dev, now, bytes);
    }
    if responses != n {
        eprintln!("{responses} responses to {n} commands");
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}
