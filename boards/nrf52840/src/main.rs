//! The `RoverHatGen2` firmware core on an nRF52840, with embassy.
//!
//! The unchanged [`roverhat_firmware::Device`] runs in one `RefCell`
//! ([`Shared`]) that every task borrows between awaits, never across one:
//!
//! - `uart_rx` feeds each chunk UARTE0 received (115200 8N1, a byte's
//!   wake-up per RXDRDY) to the core with the time it was read, so the
//!   inter-byte timeout (D4) measures real gaps; `uart_tx` sends the
//!   responses.
//! - `core` sleeps until the core's next deadline (at most
//!   [`WATCHDOG_PET_MS`]), runs it, and pets the watchdog: a core that stops
//!   running resets the chip within [`WATCHDOG_MS`], and a reset releases
//!   every bridge input (the drivers' pull-downs coast the motors).
//! - `sensors` reads the LSM6DSOX and the VL53L1X over TWIM0, `currents`
//!   the four shunt amplifiers through the SAADC; the core reads their
//!   latest values (the `hal` traits are synchronous).
//! - `storage` commits the settings' write-back image to flash through the
//!   radio scheduler (`nrf_mpsl::Flash`, `sequential-storage`, D18).
//! - `ble` runs the BLE application of `roverhat-ble` on the SoftDevice
//!   Controller: the Peripheral role when SW1 is held at power-on, else the
//!   Central role (D19).
//!
//! Motors and LEDs are driven from the core's outputs at once, in the task
//! that fed the input. A power-on reset of the core other than the first
//! (System Reset, a settings change: D10, D12) restarts the chip.
#![no_std]
#![no_main]

use core::cell::RefCell;

use embassy_executor::Spawner;
use embassy_futures::select::select;
use embassy_nrf::buffered_uarte::{self, BufferedUarte, BufferedUarteRx, BufferedUarteTx};
use embassy_nrf::gpio::{Input, Level, Output, OutputDrive, Pull};
use embassy_nrf::interrupt::{self, InterruptExt, Priority};
use embassy_nrf::pwm::{DutyCycle, Prescaler, SimpleConfig, SimplePwm};
use embassy_nrf::saadc::{self, ChannelConfig, Gain, Reference, Saadc};
use embassy_nrf::twim::{self, Twim};
use embassy_nrf::wdt::{self, Watchdog, WatchdogHandle};
use embassy_nrf::{bind_interrupts, peripherals, rng, uarte, Peri};
use embassy_sync::blocking_mutex::raw::CriticalSectionRawMutex;
use embassy_sync::channel::Channel;
use embassy_sync::signal::Signal;
use embassy_time::{Delay, Duration, Instant as Now, Timer};
use embedded_io_async::Write as _;
use nrf_mpsl::{Flash, MultiprotocolServiceLayer, SessionMem};
use nrf_sdc::{self as sdc, SoftdeviceController};
use panic_reset as _;
use sequential_storage::cache::{Cache, Uncached};
use sequential_storage::map::{MapConfig, MapStorage};
use static_cell::StaticCell;

use roverhat_ble::{central, peripheral};
use roverhat_firmware::hal::{self, Board, ErrorKind, ImuSample};
use roverhat_firmware::{
    BleEvent, Bond, ButtonState, Device, HostAccess, HostBonds, Instant, Leds, Notification,
    Output as CoreOutput, ResetCause, Role,
};
use roverhat_nrf52840::drive::{BridgeDuty, TOP};
use roverhat_nrf52840::lsm6dsox::{self, Lsm6dsox};
use roverhat_nrf52840::sense::{self, Pga};
use roverhat_nrf52840::store::{WriteBack, FLASH_RANGE, IMAGE_KEY, IMAGE_LEN};
use roverhat_protocol::command::{CsaGain, Motor, Throttle};
use roverhat_protocol::frame::RESPONSE_FRAME_LEN;

/// The watchdog's period, ms.
const WATCHDOG_MS: u32 = 1000;
/// The longest the core task sleeps, ms (it pets the watchdog each turn).
const WATCHDOG_PET_MS: u64 = 250;
/// How often the IMU and TOF are read, ms.
const SENSOR_PERIOD_MS: u64 = 10;
/// How often the currents are sampled, ms.
const CURRENT_PERIOD_MS: u64 = 2;
/// The advertised name (D22).
const NAME: &str = "RoverHat-nRF";
/// Bytes the SoftDevice Controller may use.
const SDC_MEM: usize = 12 * 1024;

bind_interrupts!(struct Irqs {
    EGU0_SWI0 => nrf_mpsl::LowPrioInterruptHandler;
    CLOCK_POWER => nrf_mpsl::ClockInterruptHandler;
    RADIO => nrf_mpsl::HighPrioInterruptHandler;
    TIMER0 => nrf_mpsl::HighPrioInterruptHandler;
    RTC0 => nrf_mpsl::HighPrioInterruptHandler;
    UARTE0 => buffered_uarte::InterruptHandler<peripherals::UARTE0>;
    TWISPI0 => twim::InterruptHandler<peripherals::TWISPI0>;
    SAADC => saadc::InterruptHandler;
});

/// The typed pins of the pin map (`roverhat_nrf52840::board`).
macro_rules! typed_pins {
    ($($name:ident: $periph:ident ($port:literal, $pin:literal) $($f:ident)::+ $(($n:literal))?,)*) => {
        /// Every pin of the map, taken from the chip's peripherals.
        struct Pins {
            $($name: Peri<'static, peripherals::$periph>,)*
        }

        macro_rules! take_pins {
            ($p:ident) => {
                Pins { $($name: $p.$periph,)* }
            };
        }
    };
}
roverhat_nrf52840::pin_map!(typed_pins);

// ---- the board the core reads ----------------------------------------------

/// The latest sensor readings and the settings image.
struct Nrf {
    imu: Option<ImuSample>,
    tof: Option<u16>,
    /// Differential samples and the gain each was taken at.
    currents: Option<[(i16, CsaGain); 4]>,
    gains: [CsaGain; 4],
    nvm: WriteBack,
}

/// The views of [`Nrf`] the `hal` traits take.
struct Imu(Option<ImuSample>);
struct Tof(Option<u16>);
struct Currents {
    samples: Option<[(i16, CsaGain); 4]>,
    gains: [CsaGain; 4],
}

impl hal::ErrorType for Imu {
    type Error = ErrorKind;
}
impl hal::Imu for Imu {
    fn read(&mut self) -> Result<ImuSample, ErrorKind> {
        self.0.ok_or(ErrorKind::NotReady)
    }
}
impl hal::ErrorType for Tof {
    type Error = ErrorKind;
}
impl hal::Tof for Tof {
    fn read_mm(&mut self) -> Result<u16, ErrorKind> {
        self.0.ok_or(ErrorKind::NotReady)
    }
}
impl hal::ErrorType for Currents {
    type Error = ErrorKind;
}
impl hal::CurrentSense for Currents {
    fn set_gain(&mut self, motor: Motor, gain: CsaGain) -> Result<(), ErrorKind> {
        let slot = self
            .gains
            .get_mut(motor.index())
            .ok_or(ErrorKind::OutOfRange)?;
        *slot = gain;
        Ok(())
    }

    fn read_code(&mut self, motor: Motor) -> Result<u16, ErrorKind> {
        let (sample, gain) = self
            .samples
            .ok_or(ErrorKind::NotReady)?
            .get(motor.index())
            .copied()
            .ok_or(ErrorKind::OutOfRange)?;
        Ok(sense::core_code(sample, gain))
    }
}

/// The board as the core sees it: views refreshed from [`Nrf`] before each
/// call into the core.
struct View {
    nrf: Nrf,
    imu: Imu,
    tof: Tof,
    currents: Currents,
}

impl View {
    fn refresh(&mut self) {
        self.imu.0 = self.nrf.imu;
        self.tof.0 = self.nrf.tof;
        self.currents.samples = self.nrf.currents;
    }

    fn keep_gains(&mut self) {
        self.nrf.gains = self.currents.gains;
    }
}

impl Board for View {
    type Imu = Imu;
    type Tof = Tof;
    type Current = Currents;
    type Nvm = WriteBack;

    fn imu(&mut self) -> &mut Imu {
        &mut self.imu
    }
    fn tof(&mut self) -> &mut Tof {
        &mut self.tof
    }
    fn current(&mut self) -> &mut Currents {
        &mut self.currents
    }
    fn nvm(&mut self) -> &mut WriteBack {
        &mut self.nrf.nvm
    }
}

// ---- outputs ---------------------------------------------------------------

/// The motors and LEDs the core drives.
struct Actuators {
    /// Motors 1 and 2 (channels: M1 IN1, M1 IN2, M2 IN1, M2 IN2).
    pwm_a: SimplePwm<'static>,
    /// Motors 3 and 4.
    pwm_b: SimplePwm<'static>,
    /// RGB1..=RGB4, red, green, blue each, lit low.
    leds: [[Output<'static>; 3]; 4],
}

impl Actuators {
    fn motors(&mut self, m: [Throttle; 4]) {
        for (i, t) in m.iter().enumerate() {
            let d = BridgeDuty::for_throttle(*t);
            let pwm = if i < 2 {
                &mut self.pwm_a
            } else {
                &mut self.pwm_b
            };
            let ch = (i % 2) * 2;
            // Inverted polarity: high while the counter is below the value,
            // so the value is the ticks the input is high.
            pwm.set_duty(ch, DutyCycle::inverted(d.in1));
            pwm.set_duty(ch + 1, DutyCycle::inverted(d.in2));
        }
    }

    fn leds(&mut self, leds: Leds) {
        for (pins, color) in self.leds.iter_mut().zip(leds.0) {
            for (pin, on) in pins.iter_mut().zip(color.rgb()) {
                pin.set_level(if on { Level::Low } else { Level::High });
            }
        }
    }
}

// ---- the core and what shares it -------------------------------------------

/// Wakes the core task after an input (its next deadline may have moved).
static WAKE: Signal<CriticalSectionRawMutex, ()> = Signal::new();
/// Wakes the storage task after a settings write.
static STORE: Signal<CriticalSectionRawMutex, ()> = Signal::new();
/// Response frames for the UART.
static TX: Channel<CriticalSectionRawMutex, [u8; RESPONSE_FRAME_LEN], 8> = Channel::new();

/// The core, its board, its actuators, and what the BLE application takes.
struct Shared {
    dev: Device<View>,
    out: Actuators,
    notes: heapless::Deque<Notification, 8>,
    disconnect: bool,
    restart: bool,
}

fn now() -> Instant {
    Instant::from_micros(Now::now().as_micros())
}

impl Shared {
    fn feed(&mut self, input: roverhat_firmware::Input<'_>) {
        self.dev.board_mut().refresh();
        self.dev.handle(now(), input);
        self.drain();
        // The core's next deadline may have moved.
        WAKE.signal(());
    }

    fn timeout(&mut self) {
        self.dev.board_mut().refresh();
        self.dev.handle_timeout(now());
        self.drain();
    }

    fn drain(&mut self) {
        while let Some(out) = self.dev.poll_output() {
            match out {
                CoreOutput::Uart(frame) => {
                    // A full queue drops the response, as a lost frame.
                    let _ = TX.try_send(frame);
                }
                CoreOutput::BleNotify(n) => {
                    if self.notes.push_back(n).is_err() {
                        // The oldest goes; a host sees a gap in the index.
                        let _ = self.notes.pop_front();
                        let _ = self.notes.push_back(n);
                    }
                }
                CoreOutput::Ble(roverhat_firmware::BleAction::Disconnect) => self.disconnect = true,
                CoreOutput::Ble(_) => {}
                CoreOutput::Motors(m) => self.out.motors(m),
                CoreOutput::Leds(l) => self.out.leds(l),
                CoreOutput::NvmWrite(_) => STORE.signal(()),
                CoreOutput::Reset(ResetCause::PowerOn) => {}
                // The core has restarted itself (after its NVM committed):
                // restart the chip with it.
                CoreOutput::Reset(_) => self.restart = true,
            }
        }
        self.dev.board_mut().keep_gains();
    }
}

impl peripheral::Core for Shared {
    fn event(&mut self, event: BleEvent<'_>) {
        self.feed(roverhat_firmware::Input::Ble(event));
    }
    fn pairing_open(&mut self) -> bool {
        self.dev.pairing_open(now())
    }
    fn host_access(&mut self) -> HostAccess {
        self.dev.host_access()
    }
    fn host_bonds(&mut self) -> HostBonds {
        self.dev.settings().hosts
    }
    fn next_notification(&mut self) -> Option<Notification> {
        self.notes.pop_front()
    }
    fn take_disconnect(&mut self) -> bool {
        core::mem::take(&mut self.disconnect)
    }
}

impl central::ControllerCore for Shared {
    fn event(&mut self, event: BleEvent<'_>) {
        self.feed(roverhat_firmware::Input::Ble(event));
    }
    fn controller_bond(&mut self) -> Option<Bond> {
        self.dev.settings().bond
    }
}

type SharedCell = RefCell<Shared>;
type Store = MapStorage<u8, Flash<'static>, Cache<Uncached, Uncached, Uncached, u8>>;

// ---- tasks -----------------------------------------------------------------

#[embassy_executor::task]
async fn core_task(shared: &'static SharedCell, mut dog: WatchdogHandle) {
    loop {
        let next = shared.borrow().dev.poll_timeout();
        let cap = Now::now() + Duration::from_millis(WATCHDOG_PET_MS);
        let at = next.map_or(cap, |t| Now::from_micros(t.as_micros()).min(cap));
        select(Timer::at(at), WAKE.wait()).await;
        dog.pet();
        let restart = {
            let mut s = shared.borrow_mut();
            s.timeout();
            s.restart
        };
        if restart {
            // Give the last response time to leave the UART.
            Timer::after_millis(5).await;
            cortex_m::peripheral::SCB::sys_reset();
        }
    }
}

#[embassy_executor::task]
async fn uart_rx_task(shared: &'static SharedCell, mut rx: BufferedUarteRx<'static>) {
    let mut buf = [0u8; 64];
    loop {
        // Bytes are handed over as soon as the UART has them. A framing or
        // overrun error loses bytes, as a bad line does; the accumulator
        // resynchronises (D3).
        if let Ok(n) = rx.read(&mut buf).await {
            if let Some(bytes) = buf.get(..n) {
                shared
                    .borrow_mut()
                    .feed(roverhat_firmware::Input::Uart(bytes));
            }
        }
    }
}

#[embassy_executor::task]
async fn uart_tx_task(mut tx: BufferedUarteTx<'static>) {
    loop {
        let frame = TX.receive().await;
        let _ = tx.write_all(&frame).await;
        let _ = tx.flush().await;
    }
}

#[embassy_executor::task]
async fn sensors_task(shared: &'static SharedCell, twim: Twim<'static>, xshut: Output<'static>) {
    let bus = embassy_sync::blocking_mutex::NoopMutex::new(RefCell::new(twim));
    let mut imu_bus = embassy_embedded_hal::shared_bus::blocking::i2c::I2cDevice::new(&bus);
    let tof_bus = embassy_embedded_hal::shared_bus::blocking::i2c::I2cDevice::new(&bus);
    let imu = Lsm6dsox::init(&mut imu_bus, lsm6dsox::ADDRESS)
        .or_else(|_| Lsm6dsox::init(&mut imu_bus, lsm6dsox::ADDRESS_ALT))
        .ok();
    // The TOF is powered up through XSHUT when MODI is on (D14).
    let modi = shared.borrow().dev.settings().modi.is_on();
    let mut tof = if modi {
        vl53l1x_simple::Vl53l1x::new(tof_bus, xshut, vl53l1x_simple::DEFAULT_ADDRESS, &mut Delay)
            .ok()
    } else {
        None
    };
    let mut last_mm = None;
    loop {
        Timer::after_millis(SENSOR_PERIOD_MS).await;
        let sample = imu.as_ref().and_then(|d| d.read(&mut imu_bus).ok());
        if let Some(t) = tof.as_mut() {
            match t.try_read() {
                Ok(Some(mm)) => last_mm = Some(mm),
                Ok(None) => {}
                Err(_) => last_mm = None,
            }
        }
        let mut s = shared.borrow_mut();
        let b = s.dev.board_mut();
        b.nrf.imu = sample;
        b.nrf.tof = last_mm;
    }
}

/// The SAADC inputs, in channel order: motor 1 sense and reference, ...
struct SensePins {
    saadc: Peri<'static, peripherals::SAADC>,
    m1: (
        Peri<'static, peripherals::P0_02>,
        Peri<'static, peripherals::P0_03>,
    ),
    m2: (
        Peri<'static, peripherals::P0_04>,
        Peri<'static, peripherals::P0_05>,
    ),
    m3: (
        Peri<'static, peripherals::P0_28>,
        Peri<'static, peripherals::P0_29>,
    ),
    m4: (
        Peri<'static, peripherals::P0_30>,
        Peri<'static, peripherals::P0_31>,
    ),
}

fn saadc_gain(p: Pga) -> Gain {
    match p {
        Pga::Third => Gain::Gain1_3,
        Pga::Half => Gain::Gain1_2,
        Pga::One => Gain::Gain1,
        Pga::Two => Gain::Gain2,
    }
}

fn channel<'d>(
    p: impl saadc::Input + 'd,
    n: impl saadc::Input + 'd,
    gain: CsaGain,
) -> ChannelConfig<'d> {
    let mut c = ChannelConfig::differential(p, n);
    c.reference = Reference::Internal;
    c.gain = saadc_gain(sense::pga(gain));
    c
}

#[embassy_executor::task]
async fn currents_task(shared: &'static SharedCell, pins: SensePins) {
    // The gains the core set at its power-on reset; a new gain takes
    // effect at the next one, which restarts the chip (D10).
    let gains = shared.borrow().dev.board().nrf.gains;
    let SensePins {
        saadc,
        m1,
        m2,
        m3,
        m4,
    } = pins;
    let [g1, g2, g3, g4] = gains;
    let mut config = saadc::Config::default();
    config.oversample = saadc::Oversample::Over4x;
    let mut adc = Saadc::new(
        saadc,
        Irqs,
        config,
        [
            channel(m1.0, m1.1, g1),
            channel(m2.0, m2.1, g2),
            channel(m3.0, m3.1, g3),
            channel(m4.0, m4.1, g4),
        ],
    );
    adc.calibrate().await;
    let mut buf = [0i16; 4];
    loop {
        adc.sample(&mut buf).await;
        let [s1, s2, s3, s4] = buf;
        let samples = [(s1, g1), (s2, g2), (s3, g3), (s4, g4)];
        shared.borrow_mut().dev.board_mut().nrf.currents = Some(samples);
        Timer::after_millis(CURRENT_PERIOD_MS).await;
    }
}

#[embassy_executor::task]
async fn storage_task(shared: &'static SharedCell, mut store: Store) {
    let mut buf = [0u8; IMAGE_LEN + 32];
    loop {
        let snap = shared.borrow().dev.board().nrf.nvm.snapshot();
        let Some((image, generation)) = snap else {
            STORE.wait().await;
            continue;
        };
        match store.store_item(&mut buf, &IMAGE_KEY, &image).await {
            Ok(()) => shared
                .borrow_mut()
                .dev
                .board_mut()
                .nrf
                .nvm
                .committed(generation),
            // Try again shortly; the core's reset waits meanwhile (D18).
            Err(_) => Timer::after_millis(50).await,
        }
    }
}

#[embassy_executor::task]
async fn mpsl_task(mpsl: &'static MultiprotocolServiceLayer<'static>) -> ! {
    mpsl.run().await
}

#[embassy_executor::task]
async fn ble_task(
    shared: &'static SharedCell,
    sdc: SoftdeviceController<'static>,
    role: Role,
    address: [u8; 6],
) {
    // Each run ends only when the controller fails; the core's radio retry
    // (D19) and the next boot start it again.
    match role {
        Role::Peripheral => {
            let _ = peripheral::run(sdc, shared, NAME, address).await;
        }
        Role::Central => {
            let _ = central::run(sdc, shared, address).await;
        }
    }
}

/// The board's random static BLE address, from the chip's device address.
fn ble_address() -> [u8; 6] {
    let ficr = embassy_nrf::pac::FICR;
    let lo = ficr.deviceaddr(0).read().to_le_bytes();
    let hi = ficr.deviceaddr(1).read().to_le_bytes();
    // Random static: the two top bits of the last byte set.
    [lo[0], lo[1], lo[2], lo[3], hi[0], hi[1] | 0xC0]
}

fn sdc_builder() -> Result<sdc::Builder, sdc::Error> {
    let mtu = u16::try_from(
        <trouble_host::prelude::DefaultPacketPool as trouble_host::prelude::PacketPool>::MTU,
    )
    .unwrap_or(251);
    sdc::Builder::new()?
        .support_adv()
        .support_peripheral()
        .support_scan()
        .support_central()
        .peripheral_count(1)?
        .central_count(1)?
        .buffer_cfg(mtu, mtu, 3, 3)
}

#[embassy_executor::main]
async fn main(spawner: Spawner) {
    let mut config = embassy_nrf::config::Config::default();
    // Priorities 0 and 1 belong to the radio (MPSL).
    config.time_interrupt_priority = Priority::P2;
    config.gpiote_interrupt_priority = Priority::P2;
    let p = embassy_nrf::init(config);
    for irq in [
        interrupt::UARTE0,
        interrupt::TWISPI0,
        interrupt::SAADC,
        interrupt::RNG,
    ] {
        irq.set_priority(Priority::P3);
    }
    let pins = take_pins!(p);

    // The watchdog first: from here a hang resets the chip. A watchdog
    // left running by the previous boot keeps its settings.
    let mut wdt_config = wdt::Config::try_new(&p.WDT).unwrap_or_default();
    wdt_config.timeout_ticks = 32_768 * WATCHDOG_MS / 1000;
    wdt_config.action_during_sleep = wdt::SleepConfig::Run;
    wdt_config.action_during_debug_halt = wdt::HaltConfig::Pause;
    let Ok((_wdt, [mut dog])) = Watchdog::try_new(p.WDT, wdt_config) else {
        cortex_m::peripheral::SCB::sys_reset();
    };

    // Bridges: both inputs high (brake) until the core says otherwise.
    let mut pwm_config = SimpleConfig::default();
    pwm_config.max_duty = TOP;
    pwm_config.prescaler = Prescaler::Div1;
    let pwm_a = SimplePwm::new_4ch(
        p.PWM0,
        pins.m1_in1,
        pins.m1_in2,
        pins.m2_in1,
        pins.m2_in2,
        &pwm_config,
    );
    let pwm_b = SimplePwm::new_4ch(
        p.PWM1,
        pins.m3_in1,
        pins.m3_in2,
        pins.m4_in1,
        pins.m4_in2,
        &pwm_config,
    );
    let led = |pin: Peri<'static, embassy_nrf::gpio::AnyPin>| {
        Output::new(pin, Level::High, OutputDrive::Standard)
    };
    let leds = [
        [
            led(pins.rgb1_r.into()),
            led(pins.rgb1_g.into()),
            led(pins.rgb1_b.into()),
        ],
        [
            led(pins.rgb2_r.into()),
            led(pins.rgb2_g.into()),
            led(pins.rgb2_b.into()),
        ],
        [
            led(pins.rgb3_r.into()),
            led(pins.rgb3_g.into()),
            led(pins.rgb3_b.into()),
        ],
        [
            led(pins.rgb4_r.into()),
            led(pins.rgb4_g.into()),
            led(pins.rgb4_b.into()),
        ],
    ];
    let mut out = Actuators { pwm_a, pwm_b, leds };
    out.motors([Throttle::ZERO; 4]);

    // SW1 held at power-on selects the Peripheral role (D19).
    let sw1 = Input::new(pins.sw1, Pull::Up);
    Timer::after_millis(5).await;
    let sw1 = if sw1.is_low() {
        ButtonState::Pressed
    } else {
        ButtonState::Released
    };

    // The radio's scheduler, with one timeslot session for flash.
    let lfclk = nrf_mpsl::raw::mpsl_clock_lfclk_cfg_t {
        source: nrf_mpsl::raw::MPSL_CLOCK_LF_SRC_RC as u8,
        rc_ctiv: nrf_mpsl::raw::MPSL_RECOMMENDED_RC_CTIV as u8,
        rc_temp_ctiv: nrf_mpsl::raw::MPSL_RECOMMENDED_RC_TEMP_CTIV as u8,
        accuracy_ppm: nrf_mpsl::raw::MPSL_DEFAULT_CLOCK_ACCURACY_PPM as u16,
        skip_wait_lfclk_started: nrf_mpsl::raw::MPSL_DEFAULT_SKIP_WAIT_LFCLK_STARTED != 0,
    };
    static MPSL: StaticCell<MultiprotocolServiceLayer> = StaticCell::new();
    static SESSIONS: StaticCell<SessionMem<1>> = StaticCell::new();
    let mpsl_p =
        nrf_mpsl::Peripherals::new(p.RTC0, p.TIMER0, p.TEMP, p.PPI_CH19, p.PPI_CH30, p.PPI_CH31);
    let Ok(mpsl) = MultiprotocolServiceLayer::with_timeslots(
        mpsl_p,
        Irqs,
        lfclk,
        SESSIONS.init(SessionMem::new()),
    ) else {
        cortex_m::peripheral::SCB::sys_reset();
    };
    let mpsl: &'static MultiprotocolServiceLayer<'static> = MPSL.init(mpsl);
    spawner.spawn(mpsl_task(mpsl).unwrap_or_else(|_| cortex_m::peripheral::SCB::sys_reset()));

    // The settings image from flash (erased when there is none).
    let flash = Flash::take(mpsl, p.NVMC);
    let mut store: Store =
        MapStorage::new(flash, MapConfig::new(FLASH_RANGE), Cache::new_uncached());
    let mut buf = [0u8; IMAGE_LEN + 32];
    let image = match store
        .fetch_item::<[u8; IMAGE_LEN]>(&mut buf, &IMAGE_KEY)
        .await
    {
        Ok(Some(image)) => image,
        Ok(None) => [0xFF; IMAGE_LEN],
        // Pages that are no map (never used, or left by other firmware):
        // start them afresh, on the defaults (D18).
        Err(_) => {
            let _ = store.erase_all().await;
            [0xFF; IMAGE_LEN]
        }
    };
    // Erasing takes up to a few hundred milliseconds: a fresh period for
    // what remains of the start.
    dog.pet();

    let view = View {
        nrf: Nrf {
            imu: None,
            tof: None,
            currents: None,
            gains: [CsaGain::G2; 4],
            nvm: WriteBack::new(image),
        },
        imu: Imu(None),
        tof: Tof(None),
        currents: Currents {
            samples: None,
            gains: [CsaGain::G2; 4],
        },
    };
    static SHARED: StaticCell<SharedCell> = StaticCell::new();
    let shared: &'static SharedCell = SHARED.init(RefCell::new(Shared {
        dev: Device::new(view, now(), sw1),
        out,
        notes: heapless::Deque::new(),
        disconnect: false,
        restart: false,
    }));
    let role = {
        let mut s = shared.borrow_mut();
        s.drain();
        s.dev.role()
    };

    // The protocol's UART.
    static RX_BUF: StaticCell<[u8; 256]> = StaticCell::new();
    static TX_BUF: StaticCell<[u8; 256]> = StaticCell::new();
    let mut uart_config = uarte::Config::default();
    uart_config.baudrate = uarte::Baudrate::Baud115200;
    uart_config.parity = uarte::Parity::Excluded;
    let uart = BufferedUarte::new(
        p.UARTE0,
        p.TIMER1,
        p.PPI_CH0,
        p.PPI_CH1,
        p.PPI_GROUP0,
        pins.uart_rx,
        pins.uart_tx,
        Irqs,
        uart_config,
        RX_BUF.init([0; 256]),
        TX_BUF.init([0; 256]),
    );
    let (rx, tx) = uart.split();

    // The I2C bus of the IMU and the TOF.
    let mut i2c_config = twim::Config::default();
    i2c_config.frequency = twim::Frequency::K400;
    static I2C_RAM: StaticCell<[u8; 32]> = StaticCell::new();
    let twim = Twim::new(
        p.TWISPI0,
        Irqs,
        pins.i2c_sda,
        pins.i2c_scl,
        i2c_config,
        I2C_RAM.init([0; 32]),
    );
    let xshut = Output::new(pins.tof_xshut, Level::Low, OutputDrive::Standard);

    let sense = SensePins {
        saadc: p.SAADC,
        m1: (pins.m1_sense, pins.m1_ref),
        m2: (pins.m2_sense, pins.m2_ref),
        m3: (pins.m3_sense, pins.m3_ref),
        m4: (pins.m4_sense, pins.m4_ref),
    };

    if let Ok(t) = core_task(shared, dog) {
        spawner.spawn(t);
    }
    if let Ok(t) = uart_rx_task(shared, rx) {
        spawner.spawn(t);
    }
    if let Ok(t) = uart_tx_task(tx) {
        spawner.spawn(t);
    }
    if let Ok(t) = sensors_task(shared, twim, xshut) {
        spawner.spawn(t);
    }
    if let Ok(t) = currents_task(shared, sense) {
        spawner.spawn(t);
    }
    if let Ok(t) = storage_task(shared, store) {
        spawner.spawn(t);
    }

    // The SoftDevice Controller, last: the UART core runs without it if it
    // cannot start.
    static RNG: StaticCell<rng::Rng<'static, embassy_nrf::mode::Blocking>> = StaticCell::new();
    static SDC_MEMORY: StaticCell<sdc::Mem<SDC_MEM>> = StaticCell::new();
    let sdc_p = sdc::Peripherals::new(
        p.PPI_CH17, p.PPI_CH18, p.PPI_CH20, p.PPI_CH21, p.PPI_CH22, p.PPI_CH23, p.PPI_CH24,
        p.PPI_CH25, p.PPI_CH26, p.PPI_CH27, p.PPI_CH28, p.PPI_CH29,
    );
    let rng = RNG.init(rng::Rng::new_blocking(p.RNG));
    let built = sdc_builder().and_then(|b| {
        if b.required_memory()? > SDC_MEM {
            return Err(sdc::Error::ENOMEM);
        }
        b.build(sdc_p, rng, mpsl, SDC_MEMORY.init(sdc::Mem::new()))
    });
    if let Ok(sdc) = built {
        if let Ok(t) = ble_task(shared, sdc, role, ble_address()) {
            spawner.spawn(t);
        }
    }
}
