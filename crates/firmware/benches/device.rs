//! Commands per second through the firmware core, on a host CPU.
//!
//! One iteration is one command end to end: a complete 27-byte frame in
//! through [`Device::handle`] and every output drained with
//! [`Device::poll_output`], the 39-byte response among them. The figure is
//! the core's own cost, to set against the wire's limit of about 174.5
//! commands per second at 115200 baud (D23). `cargo xtask bench` runs this and
//! writes the figures to `BENCHMARKS.md`; on its own:
//!
//! ```text
//! cargo bench -p roverhat-firmware --bench device
//! ```
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use divan::counter::ItemsCount;
use divan::Bencher;
use roverhat_firmware::hal::{Parts, StillBoard};
use roverhat_firmware::settings::NVM_MIN_CAPACITY;
use roverhat_firmware::{ButtonState, Device, Input, Instant, Output};
use roverhat_protocol::command::{Command, Switch, Throttle};
use roverhat_protocol::frame::{CommandFrame, COMMAND_FRAME_LEN};

fn main() {
    divan::main();
}

type Board = StillBoard<NVM_MIN_CAPACITY>;

/// A booted device with its boot outputs drained.
fn device() -> Device<Board> {
    let mut dev = Device::new(Parts::still(), Instant::ZERO, ButtonState::Released);
    while dev.poll_output().is_some() {}
    dev
}

fn frame(cmd: Command) -> [u8; COMMAND_FRAME_LEN] {
    CommandFrame::from(cmd).to_bytes()
}

/// Sends `frames` in turn, one a millisecond, and drains; checks once that
/// each frame is answered.
fn bench_frames(bencher: Bencher, mut dev: Device<Board>, frames: &[[u8; COMMAND_FRAME_LEN]]) {
    let mut now = Instant::from_millis(1);
    let mut i = 0usize;
    let mut send = move |dev: &mut Device<Board>| {
        let f = &frames[i % frames.len()];
        i += 1;
        now = now.saturating_add_micros(1000);
        dev.handle(now, Input::Uart(black_box(f)));
        let mut responses = 0u32;
        while let Some(out) = dev.poll_output() {
            if let Output::Uart(bytes) = black_box(out) {
                black_box(bytes);
                responses += 1;
            }
        }
        responses
    };
    for _ in 0..frames.len() {
        assert_eq!(send(&mut dev), 1, "one response per command");
    }
    bencher
        .counter(ItemsCount::new(1usize))
        .bench_local(move || send(&mut dev));
}

/// NOP: framing, response building, nothing else.
#[divan::bench(sample_size = 1000)]
fn nop(bencher: Bencher) {
    bench_frames(bencher, device(), &[frame(Command::Nop)]);
}

/// Set Motor 1, alternating +50 % and -50 %, so the motors change each time.
#[divan::bench(sample_size = 1000)]
fn set_motor1(bencher: Bencher) {
    let frames = [50, -50].map(|p| frame(Command::SetMotor1(Throttle::saturating(p))));
    bench_frames(bencher, device(), &frames);
}

/// NOP with telemetry on: every response samples the IMU, TOF and currents.
#[divan::bench(sample_size = 1000)]
fn nop_with_telemetry(bencher: Bencher) {
    let mut dev = device();
    dev.handle(
        Instant::from_millis(1),
        Input::Uart(&frame(Command::ControlTelemetry(Switch::On))),
    );
    while dev.poll_output().is_some() {}
    bench_frames(bencher, dev, &[frame(Command::Nop)]);
}
