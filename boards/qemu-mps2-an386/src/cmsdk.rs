//! Register drivers for the two ARM CMSDK peripherals the board uses: the
//! APB UART and the APB timer (as QEMU's `mps2-an386` emulates them).
//!
//! Every access is a volatile read or write of a 32-bit register at a fixed
//! address of the MPS2 memory map. That is the only `unsafe` of the drivers:
//! each block is a device register, always mapped, with no Rust object
//! aliasing it, and a register read or write has no effect on memory that
//! Rust sees.

use core::ptr;

/// One 32-bit register at `base + offset`.
#[derive(Clone, Copy)]
struct Reg(usize);

impl Reg {
    fn read(self) -> u32 {
        // SAFETY: `self.0` is a CMSDK register address of the MPS2 memory
        // map (see the constructors' callers), aligned and always mapped.
        unsafe { ptr::read_volatile(self.0 as *const u32) }
    }

    fn write(self, value: u32) {
        // SAFETY: as in `read`; writing a device register touches no memory
        // that Rust owns.
        unsafe { ptr::write_volatile(self.0 as *mut u32, value) }
    }
}

/// The APB clock of the MPS2 FPGA images, Hz.
pub const SYSCLK_HZ: u32 = 25_000_000;

/// A CMSDK APB UART.
///
/// Registers: DATA (0x00), STATE (0x04: bit 0 TX full, bit 1 RX full),
/// CTRL (0x08: bit 0 TX enable, bit 1 RX enable, bit 3 RX interrupt enable),
/// INTSTATUS / INTCLEAR (0x0C: bit 1 RX), BAUDDIV (0x10, at least 16).
#[derive(Clone, Copy)]
pub struct Uart {
    base: usize,
}

const STATE_TXFULL: u32 = 1 << 0;
const STATE_RXFULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;

impl Uart {
    /// UART0: the board's protocol link (RX interrupt 0).
    pub const UART0: Uart = Uart { base: 0x4000_4000 };
    /// UART1: the trace (RX interrupt 2, not used).
    pub const UART1: Uart = Uart { base: 0x4000_5000 };

    fn reg(self, offset: usize) -> Reg {
        Reg(self.base + offset)
    }

    /// Enables the transmitter (and the receiver with its interrupt when
    /// `rx_interrupt`) at `baud`.
    pub fn init(self, baud: u32, rx_interrupt: bool) {
        self.reg(0x08).write(0);
        self.reg(0x10).write((SYSCLK_HZ / baud).max(16));
        self.reg(0x0C).write(0xF);
        let ctrl = if rx_interrupt {
            CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN
        } else {
            CTRL_TX_EN
        };
        self.reg(0x08).write(ctrl);
    }

    /// Sends `bytes`, waiting while the one-byte TX buffer is full.
    pub fn write_all(self, bytes: &[u8]) {
        for &b in bytes {
            while self.reg(0x04).read() & STATE_TXFULL != 0 {}
            self.reg(0x00).write(u32::from(b));
        }
    }

    /// The received byte, if there is one.
    pub fn read_byte(self) -> Option<u8> {
        if self.reg(0x04).read() & STATE_RXFULL == 0 {
            return None;
        }
        // DATA holds one byte in its low 8 bits.
        Some((self.reg(0x00).read() & 0xFF) as u8)
    }

    /// Acknowledges the RX interrupt.
    pub fn clear_rx_interrupt(self) {
        self.reg(0x0C).write(INT_RX);
    }
}

/// A CMSDK APB timer: a 32-bit down-counter at [`SYSCLK_HZ`].
///
/// Registers: CTRL (0x00: bit 0 enable, bit 3 interrupt enable), VALUE
/// (0x04), RELOAD (0x08), INTSTATUS / INTCLEAR (0x0C).
#[derive(Clone, Copy)]
pub struct Timer {
    base: usize,
}

const TIMER_EN: u32 = 1 << 0;
const TIMER_INT_EN: u32 = 1 << 3;

impl Timer {
    /// Timer 0 (interrupt 8): the free-running clock.
    pub const TIMER0: Timer = Timer { base: 0x4000_0000 };
    /// Timer 1 (interrupt 9): the wake-up alarm.
    pub const TIMER1: Timer = Timer { base: 0x4000_1000 };

    fn reg(self, offset: usize) -> Reg {
        Reg(self.base + offset)
    }

    /// Counts down from `u32::MAX` forever, without interrupts.
    pub fn start_free_running(self) {
        self.reg(0x00).write(0);
        self.reg(0x08).write(u32::MAX);
        self.reg(0x04).write(u32::MAX);
        self.reg(0x00).write(TIMER_EN);
    }

    /// The counter.
    pub fn value(self) -> u32 {
        self.reg(0x04).read()
    }

    /// Raises its interrupt once after `ticks` (at least 1).
    pub fn alarm(self, ticks: u32) {
        let ticks = ticks.max(1);
        self.reg(0x00).write(0);
        self.reg(0x0C).write(1);
        self.reg(0x08).write(ticks);
        self.reg(0x04).write(ticks);
        self.reg(0x00).write(TIMER_EN | TIMER_INT_EN);
    }

    /// Stops it and acknowledges its interrupt.
    pub fn stop(self) {
        self.reg(0x00).write(0);
        self.reg(0x0C).write(1);
    }
}
