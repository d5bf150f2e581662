//! The whole firmware core on stub hardware, as a Cortex-M image: what
//! `cargo xtask footprint` measures.
//!
//! The loop feeds UART frames, BLE events and stick reports, drives the
//! timers and drains every output into `black_box`, so no part of the core
//! can be optimised away. Built for `thumbv7em-none-eabihf` it is a bare-metal
//! binary (cortex-m-rt, panic-halt, `memory.x` of a 1 MiB / 256 KiB part,
//! the device in a `static_cell`); on
//! the host it runs a bounded number of rounds and prints the counters.
#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

use core::convert::Infallible;
use core::hint::black_box;

use roverhat_firmware::hal::{self, CurrentSense, ImuSample, Parts, RamNvm};
use roverhat_firmware::settings::NVM_MIN_CAPACITY;
use roverhat_firmware::{
    BleEvent, Bond, ButtonState, Counters, Device, Input, Instant, StickReport,
};
use roverhat_protocol::command::{CsaGain, Motor};
use roverhat_protocol::frame::CommandFrame;
use roverhat_protocol::CommandId;

#[cfg(target_os = "none")]
use panic_halt as _;

/// A xorshift generator standing in for sensor noise.
struct Noise(u32);

impl Noise {
    fn next(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }
}

struct StubImu(Noise);
struct StubTof(Noise);
struct StubCurrent(Noise);

impl hal::ErrorType for StubImu {
    type Error = Infallible;
}
impl hal::ErrorType for StubTof {
    type Error = Infallible;
}
impl hal::ErrorType for StubCurrent {
    type Error = Infallible;
}

impl hal::Imu for StubImu {
    fn read(&mut self) -> Result<ImuSample, Infallible> {
        let mut v = || (self.0.next() >> 16) as i16;
        Ok(ImuSample {
            accel: [v(), v(), v()],
            gyro: [v(), v(), v()],
        })
    }
}

impl hal::Tof for StubTof {
    fn read_mm(&mut self) -> Result<u16, Infallible> {
        Ok((self.0.next() & 0x1FFF) as u16)
    }
}

impl CurrentSense for StubCurrent {
    fn set_gain(&mut self, motor: Motor, gain: CsaGain) -> Result<(), Infallible> {
        black_box((motor, gain));
        Ok(())
    }

    fn read_code(&mut self, _motor: Motor) -> Result<u16, Infallible> {
        Ok((self.0.next() & 0x0FFF) as u16)
    }
}

type Board = Parts<StubImu, StubTof, StubCurrent, RamNvm<NVM_MIN_CAPACITY>>;

fn new_device() -> Device<Board> {
    let seed = black_box(0x2545_F491);
    let board: Board = Parts {
        imu: StubImu(Noise(seed)),
        tof: StubTof(Noise(seed ^ 0x55)),
        current: StubCurrent(Noise(seed ^ 0xAA)),
        nvm: RamNvm::new(),
    };
    let sw1 = if black_box(seed) & 1 == 0 {
        ButtonState::Pressed
    } else {
        ButtonState::Released
    };
    Device::new(board, Instant::ZERO, sw1)
}

fn run(dev: &mut Device<Board>, rounds: u32) -> Counters {
    let seed = black_box(0x2545_F491u32);
    let sw1 = dev.snapshot().sw1;
    let mut noise = Noise(seed ^ 0x1234);
    let mut now = Instant::ZERO;
    for round in 0..rounds {
        now = now.saturating_add_micros(u64::from(noise.next() % 20_000));
        let r = noise.next();
        let mut mailbox = [0u8; 20];
        for (i, b) in mailbox.iter_mut().enumerate() {
            *b = (r >> (i % 4 * 8)) as u8 % 101;
        }
        // Every known command id comes round, and the odd unknown one.
        let id = CommandId::from(0x0003 + (noise.next() % 0x18) as u16);
        let frame = CommandFrame::new(id, mailbox).to_bytes();
        let input = match round % 12 {
            0 => Input::Ble(BleEvent::ScanStarted),
            1 => Input::Ble(BleEvent::AdvertisingStarted),
            2 => Input::Ble(BleEvent::Connected),
            3 => Input::Ble(BleEvent::BondStored(Bond::new(
                [r as u8; 6],
                [(r >> 8) as u8; 16],
            ))),
            4 => Input::Ble(BleEvent::EncryptionUp),
            5 => Input::Ble(BleEvent::MailboxWrite(&mailbox)),
            6 => Input::Ble(BleEvent::CommandWrite(&frame[4..6])),
            7 => Input::Ble(BleEvent::Controller(StickReport {
                lx: r as i16,
                ly: (r >> 16) as i16,
                rx: (r >> 8) as i16,
                ry: (r >> 4) as i16,
            })),
            8 => Input::Ble(BleEvent::Disconnected),
            9 => Input::Ble(BleEvent::RadioStopped),
            10 => Input::Sw1(sw1),
            _ => Input::Uart(&frame),
        };
        dev.handle(now, black_box(input));
        dev.handle(now, Input::Uart(black_box(&frame[..])));
        while let Some(out) = dev.poll_output() {
            black_box(out);
        }
        if let Some(at) = dev.poll_timeout() {
            now = now.max(at);
            dev.handle_timeout(now);
            while let Some(out) = dev.poll_output() {
                black_box(out);
            }
        }
        black_box(dev.snapshot());
    }
    dev.counters()
}

#[cfg(target_os = "none")]
#[cortex_m_rt::entry]
fn main() -> ! {
    // A runtime-initialised static: the device lives in .bss, so the RAM
    // figure counts it, and it costs no flash for an initial image.
    static DEVICE: static_cell::StaticCell<Device<Board>> = static_cell::StaticCell::new();
    let dev = DEVICE.init(new_device());
    loop {
        black_box(run(dev, u32::MAX));
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    let mut dev = new_device();
    println!(
        "Device<Board> is {} bytes on this host",
        core::mem::size_of::<Device<Board>>()
    );
    let c = run(&mut dev, 20_000);
    println!(
        "{} UART frames, {} successes, {} BUSY, {} INV_PARAM, {} INV_CMD, {} resets, {} stick reports, {} NVM writes",
        c.frames_accepted, c.success, c.busy, c.inv_param, c.inv_cmd, c.resets, c.stick_reports, c.nvm_writes
    );
}
