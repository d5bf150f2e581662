//! The `RoverHatGen2` firmware core on QEMU's `mps2-an386` (Cortex-M4F).
//!
//! The unchanged [`roverhat_firmware::Device`] runs on emulated hardware:
//!
//! - UART0 (0x40004000) carries the board's protocol. Its RX interrupt puts
//!   each byte in a queue; the main loop feeds the queue to the core with
//!   the time it was taken and sends the core's responses (polled TX).
//! - Time is the core's `Instant`, from timer 0 free-running at 25 MHz
//!   ([`clock`]).
//! - The loop sleeps (`wfi`) until the core's next timeout, which timer 1
//!   raises as an interrupt, or until the next received byte.
//! - Sensors are a small model ([`model`]); the settings NVM lives in RAM
//!   that a reset does not clear ([`noinit`]).
//! - The core's power-on resets after System Reset and after a settings
//!   change (D10, D12) restart the whole chip (SYSRESETREQ); the settings
//!   survive it (D18).
//! - UART1 (0x40005000) carries a trace, JSON lines in the shapes of
//!   `rover sim --trace` ([`trace`]).
//!
//! `unsafe` is confined to the register accesses of [`cmsdk`], the NVIC
//! setup, the interrupt handler's signature and taking the no-init region
//! once; each place says why it holds.
#![no_std]
#![no_main]
#![deny(unsafe_op_in_unsafe_fn)]

mod clock;
mod cmsdk;
mod model;
mod noinit;
mod trace;

use core::cell::RefCell;

use cortex_m::peripheral::{NVIC, SCB};
use cortex_m_rt::{entry, exception};
use critical_section::Mutex;
use heapless::Deque;
use panic_halt as _;
use static_cell::StaticCell;

use roverhat_firmware::hal::Board;
use roverhat_firmware::{ButtonState, Device, Input, Instant, Output, ResetCause};
use roverhat_protocol::command::Throttle;
use roverhat_protocol::frame::ResponseFrame;

use crate::clock::{Clock, MAX_SLEEP_US, TICKS_PER_US};
use crate::cmsdk::{Timer, Uart};
use crate::model::Model;
use crate::noinit::Persistent;
use crate::trace::Trace;

/// The protocol's baud rate (QEMU does not pace by it, but the divider
/// must be valid for the UART to run).
const BAUD: u32 = 115_200;
/// Received bytes the queue holds between two turns of the main loop.
const RX_QUEUE: usize = 512;

/// Bytes from the UART0 RX interrupt to the main loop.
static RX: Mutex<RefCell<Deque<u8, RX_QUEUE>>> = Mutex::new(RefCell::new(Deque::new()));

/// The interrupt lines of the MPS2 images that the board uses.
#[derive(Clone, Copy)]
enum Irq {
    Uart0Rx = 0,
    Timer1 = 9,
}

// SAFETY: the numbers are interrupt lines the mps2-an386 NVIC has (UART0 RX
// is 0, timer 1 is 9), below its 64 external interrupts.
unsafe impl cortex_m::interrupt::InterruptNumber for Irq {
    fn number(self) -> u16 {
        self as u16
    }
}

/// The sensors and NVM the core reads.
struct Mps2 {
    model: Model,
    nvm: Persistent,
}

impl Board for Mps2 {
    type Imu = Model;
    type Tof = Model;
    type Current = Model;
    type Nvm = Persistent;

    fn imu(&mut self) -> &mut Model {
        &mut self.model
    }
    fn tof(&mut self) -> &mut Model {
        &mut self.model
    }
    fn current(&mut self) -> &mut Model {
        &mut self.model
    }
    fn nvm(&mut self) -> &mut Persistent {
        &mut self.nvm
    }
}

#[entry]
fn main() -> ! {
    // In a static, so the RAM figure of the image counts the device.
    static DEVICE: StaticCell<Device<Mps2>> = StaticCell::new();
    // SAFETY: the first and only call, before any other code runs.
    let (nvm, cause) = unsafe { Persistent::take() };
    let mut clock = Clock::start(Timer::TIMER0);
    Uart::UART0.init(BAUD, true);
    Uart::UART1.init(BAUD, false);
    let mut trace = Trace(Uart::UART1);
    let start = clock.now();
    trace.reset(start, cause.unwrap_or(ResetCause::PowerOn));
    // A reset leaves every motor output stopped.
    trace.motors(start, [Throttle::ZERO; 4]);

    let board = Mps2 {
        model: Model::new(start),
        nvm,
    };
    let dev = DEVICE.init(Device::new(board, start, ButtonState::Released));
    // SAFETY: the handler (DefaultHandler below) and the state it shares
    // (RX, behind a critical-section mutex) are ready before the lines are
    // unmasked.
    unsafe {
        NVIC::unmask(Irq::Uart0Rx);
        NVIC::unmask(Irq::Timer1);
    }

    let mut buf = [0u8; 64];
    loop {
        let now = clock.now();
        let n = take_rx(&mut buf);
        dev.board_mut().model.advance(now);
        let before = dev.counters();
        match buf.get(..n) {
            Some(bytes) if n > 0 => dev.handle(now, Input::Uart(bytes)),
            _ => dev.handle_timeout(now),
        }
        let after = dev.counters();
        for _ in before.crc_drops..after.crc_drops {
            trace.frame_dropped(now, "bad_crc");
        }
        for _ in before.uart_timeouts..after.uart_timeouts {
            trace.frame_dropped(now, "timeout");
        }
        while let Some(out) = dev.poll_output() {
            match out {
                Output::Uart(bytes) => {
                    Uart::UART0.write_all(&bytes);
                    if let Ok(r) = ResponseFrame::parse(&bytes) {
                        trace.response(now, r.command_id.into(), r.code.into());
                    }
                }
                Output::Motors(m) => {
                    dev.board_mut().model.drive(now, m);
                    trace.motors(now, m);
                }
                Output::Reset(cause) if cause != ResetCause::PowerOn => {
                    // The core has restarted itself; restart the chip with
                    // it, keeping the settings and the cause in no-init RAM.
                    dev.board_mut().nvm.set_cause(cause);
                    SCB::sys_reset();
                }
                _ => {}
            }
        }
        sleep(&mut clock, dev.poll_timeout());
    }
}

/// Moves received bytes into `buf`; returns how many.
fn take_rx(buf: &mut [u8]) -> usize {
    critical_section::with(|cs| {
        let mut q = RX.borrow_ref_mut(cs);
        let mut n = 0;
        for slot in buf.iter_mut() {
            let Some(b) = q.pop_front() else { break };
            *slot = b;
            n += 1;
        }
        n
    })
}

/// Sleeps until `wake` (at most [`MAX_SLEEP_US`]) or the next received byte.
fn sleep(clock: &mut Clock, wake: Option<Instant>) {
    let now = clock.now();
    let us = wake
        .map_or(MAX_SLEEP_US, |at| {
            at.saturating_duration_since(now).as_micros()
        })
        .min(MAX_SLEEP_US);
    if us == 0 {
        return;
    }
    // At most 10 s of 25 MHz ticks: 2.5e8 fits in u32.
    let ticks = u32::try_from(us * TICKS_PER_US).unwrap_or(u32::MAX);
    Timer::TIMER1.alarm(ticks);
    // With interrupts masked, a byte that arrives after the check still
    // wakes `wfi`; its handler runs when the critical section ends.
    critical_section::with(|cs| {
        if RX.borrow_ref(cs).is_empty() {
            cortex_m::asm::wfi();
        }
    });
    Timer::TIMER1.stop();
}

/// Every interrupt: UART0 RX queues its bytes, timer 1 ends a sleep.
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn == Irq::Uart0Rx as i16 {
        let uart = Uart::UART0;
        // Acknowledge first: a byte that lands while draining raises the
        // interrupt again.
        uart.clear_rx_interrupt();
        critical_section::with(|cs| {
            let mut q = RX.borrow_ref_mut(cs);
            while let Some(b) = uart.read_byte() {
                // A full queue drops the byte, as a UART overrun would.
                let _ = q.push_back(b);
            }
        });
    } else if irqn == Irq::Timer1 as i16 {
        Timer::TIMER1.stop();
    }
}
