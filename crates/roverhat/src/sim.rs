//! The digital twin in-process: a [`Transport`] and a [`BleLink`] to a
//! simulated board in the same program.
//!
//! A [`SimHandle`] holds one [`Twin`] (the real firmware core on the
//! physics model, from `roverhat-sim`) and runs it in step with the wall
//! clock: virtual time is the speed factor times the real time elapsed
//! since the handle was made (1.0 is real time; 10.0 runs ten times as
//! fast, for demos). Nothing runs in the background. Every call first
//! brings the twin up to the virtual time the wall clock has reached; the
//! twin is deterministic and only these calls feed it, so catching up on
//! demand is the same as running it all along.
//!
//! The links behave as a board behind a serial port or a radio would,
//! against the client's real-time deadlines (as the SDK's `testing` fake
//! does): a read or receive keeps advancing the twin until something
//! arrives or its deadline has passed, and returns nothing only then.
//!
//! - [`SimHandle::transport`]: the board's UART ([`SimTransport`]).
//! - [`SimHandle::ble_link`]: a BLE host connected to a board in the
//!   Peripheral role ([`SimBleLink`]).
//! - [`SimHandle::controller`]: the Central role's game controller
//!   ([`SimController`]).
//! - [`SimHandle::view`]: what the twin is doing: pose, throttles,
//!   currents, LEDs, role, BLE state, counters.
//!
//! Handles are cheap clones of one twin. Keep one to look inside while a
//! [`Rover`](crate::Rover) owns a link. A client talking to a twin that
//! runs faster (or slower) than real time waits out resets in virtual time
//! too: [`SimHandle::client_config`] gives it timings scaled by the speed.
//!
//! ```
//! use roverhat::sim::SimHandle;
//! use roverhat::{Rover, Switch, Throttle};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let sim = SimHandle::default().with_speed(10.0);
//! let mut rover = Rover::new(sim.transport()).with_config(sim.client_config());
//! rover.set_all([Throttle::new(50)?; 4])?;
//! rover.set_telemetry(Switch::On)?;
//! let reading = rover.read_sensors()?;
//! assert!((reading.accel_mps2()[2] - 9.8).abs() < 0.5); // at rest, level
//! assert_eq!(sim.view().throttles, [50; 4]);
//! rover.kill()?;
//! # Ok(())
//! # }
//! ```
//!
//! One UART host and one BLE host at a time: two transports on one handle
//! share the board's single UART output, as two programs on one serial
//! port would.

use std::collections::VecDeque;
use std::io;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread;
use std::time::{Duration, Instant};

use roverhat_protocol::command::Mailbox;
use roverhat_sim::ble::Characteristic as TwinCharacteristic;

use crate::ble::{BleError, BleLink, Characteristic, LinkState, Notification};
use crate::client::Config;
use crate::transport::Transport;

pub use roverhat_sim::ble::{BleApiError, BleNotification};
pub use roverhat_sim::firmware::{BleState, Color, Leds, Role};
pub use roverhat_sim::twin::{Twin, TwinConfig, TwinError, TwinView};

/// Longest sleep inside a read or receive, so the twin is looked at often.
const SLICE: Duration = Duration::from_millis(2);

/// The slowest and fastest speed factors accepted.
pub const SPEED_RANGE: (f64, f64) = (1e-3, 1e6);

/// How long [`SimHandle::ble_link`] waits for the host to connect, in
/// virtual time (the board advertises and accepts within about 20 ms).
const CONNECT_WAIT_US: u64 = 1_000_000;

/// The longest real time [`SimHandle::ble_link`] waits.
const CONNECT_WAIT_REAL: Duration = Duration::from_secs(10);

fn clamp_speed(speed: f64) -> f64 {
    if speed.is_finite() {
        speed.clamp(SPEED_RANGE.0, SPEED_RANGE.1)
    } else {
        1.0
    }
}

struct Shared {
    twin: Twin,
    epoch: Instant,
    base_us: u64,
    speed: f64,
}

impl Shared {
    /// Virtual time at real instant `at`, µs.
    fn virtual_at(&self, at: Instant) -> u64 {
        let real = at.saturating_duration_since(self.epoch).as_secs_f64();
        // Non-negative and finite; saturates for absurd spans.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let us = (real * self.speed * 1e6) as u64;
        self.base_us.saturating_add(us)
    }

    /// The real instant at which virtual time `t_us` is reached.
    fn real_at(&self, t_us: u64) -> Option<Instant> {
        #[allow(clippy::cast_precision_loss)]
        let secs = t_us.saturating_sub(self.base_us) as f64 / 1e6 / self.speed;
        let d = Duration::try_from_secs_f64(secs).ok()?;
        self.epoch.checked_add(d)
    }

    /// Brings the twin up to the wall clock; returns the virtual time.
    fn catch_up(&mut self, now: Instant) -> u64 {
        let t = self.virtual_at(now);
        self.twin.advance_to(t);
        self.twin.now()
    }

    /// When the twin next acts on its own, on the wall clock.
    fn next_wake(&self) -> Option<Instant> {
        self.twin.next_deadline().and_then(|t| self.real_at(t))
    }
}

/// The SDK settings for a twin running `speed` times as fast as the wall
/// clock: the default [`Config`] with the reset windows (D10), busy waits
/// and boot grace divided by `speed`, so the client waits them out in the
/// twin's time. The busy poll keeps at least 1 ms and the boot grace at
/// least 20 ms of wall time, so a fast twin is not polled in a spin. A
/// speed that is not a positive number counts as 1.
///
/// ```
/// use std::time::Duration;
/// let c = roverhat::sim::client_config(10.0);
/// assert_eq!(c.system_reset_delay, roverhat::Config::default().system_reset_delay / 10);
/// assert_eq!(c.timeout, roverhat::Config::default().timeout);
/// assert!(roverhat::sim::client_config(1e9).boot_grace >= Duration::from_millis(20));
/// ```
#[must_use]
pub fn client_config(speed: f64) -> Config {
    let speed = if speed.is_finite() && speed > 0.0 {
        speed
    } else {
        1.0
    };
    let d = Config::default();
    let scale = |x: Duration| Duration::try_from_secs_f64(x.as_secs_f64() / speed).unwrap_or(x);
    Config {
        busy_wait: scale(d.busy_wait),
        busy_poll: scale(d.busy_poll).max(Duration::from_millis(1)),
        boot_grace: scale(d.boot_grace).max(Duration::from_millis(20)),
        settings_reset_delay: scale(d.settings_reset_delay),
        system_reset_delay: scale(d.system_reset_delay),
        ..d
    }
}

/// One twin, shared by its links; see the [module docs](self).
#[derive(Clone)]
pub struct SimHandle {
    shared: Arc<Mutex<Shared>>,
}

impl std::fmt::Debug for SimHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self.lock();
        f.debug_struct("SimHandle")
            .field("speed", &s.speed)
            .field("twin", &s.twin)
            .finish()
    }
}

impl Default for SimHandle {
    /// A twin from [`TwinConfig::default`] (Central role, in-memory NVM),
    /// at real time.
    fn default() -> Self {
        SimHandle::from_twin(Twin::default(), 1.0)
    }
}

impl SimHandle {
    /// A fresh twin from `config`, at real time.
    ///
    /// # Errors
    /// [`TwinError`] if the twin cannot be built.
    pub fn new(config: TwinConfig) -> Result<SimHandle, TwinError> {
        Ok(SimHandle::from_twin(Twin::new(config)?, 1.0))
    }

    /// Runs `twin` from its current virtual time, `speed` times as fast as
    /// the wall clock (clamped to [`SPEED_RANGE`]; not finite counts as 1).
    #[must_use]
    pub fn from_twin(twin: Twin, speed: f64) -> SimHandle {
        let base_us = twin.now();
        SimHandle {
            shared: Arc::new(Mutex::new(Shared {
                twin,
                epoch: Instant::now(),
                base_us,
                speed: clamp_speed(speed),
            })),
        }
    }

    /// Sets the speed factor (see [`SimHandle::set_speed`]) and returns the
    /// handle.
    #[must_use]
    pub fn with_speed(self, speed: f64) -> SimHandle {
        self.set_speed(speed);
        self
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Changes the speed factor from now on: virtual seconds per real
    /// second (clamped to [`SPEED_RANGE`]; not finite counts as 1).
    pub fn set_speed(&self, speed: f64) {
        let mut s = self.lock();
        let now = Instant::now();
        let t = s.catch_up(now);
        s.epoch = now;
        s.base_us = t;
        s.speed = clamp_speed(speed);
    }

    /// The speed factor.
    #[must_use]
    pub fn speed(&self) -> f64 {
        self.lock().speed
    }

    /// The twin's virtual time now, µs (the twin is brought up to it).
    #[must_use]
    pub fn now_us(&self) -> u64 {
        self.lock().catch_up(Instant::now())
    }

    /// A client configuration for this twin ([`client_config`] at its
    /// speed).
    #[must_use]
    pub fn client_config(&self) -> Config {
        client_config(self.speed())
    }

    /// The board's UART.
    #[must_use]
    pub fn transport(&self) -> SimTransport {
        SimTransport {
            handle: self.clone(),
            pending: VecDeque::new(),
        }
    }

    /// A BLE host for a board in the Peripheral role: asks to connect and
    /// waits (at most 1 s of virtual time, 10 s real) until the board has
    /// accepted. On a board in the Central role, or if the connection does
    /// not come up, the link is down from the start and its calls report
    /// it.
    #[must_use]
    pub fn ble_link(&self) -> SimBleLink {
        let start = Instant::now();
        let mut s = self.lock();
        let t0 = s.catch_up(start);
        if let Err(e) = s.twin.host_connect() {
            return SimBleLink {
                handle: self.clone(),
                link: None,
                refused: Some(e),
            };
        }
        loop {
            let now = Instant::now();
            let t = s.catch_up(now);
            if let Some(link) = s.twin.host_link() {
                return SimBleLink {
                    handle: self.clone(),
                    link: Some(link),
                    refused: None,
                };
            }
            if t >= t0.saturating_add(CONNECT_WAIT_US)
                || now.saturating_duration_since(start) >= CONNECT_WAIT_REAL
            {
                return SimBleLink {
                    handle: self.clone(),
                    link: None,
                    refused: Some(BleApiError::NotConnected),
                };
            }
            let wake = s.next_wake().map_or(now + SLICE, |w| w.min(now + SLICE));
            drop(s);
            thread::sleep(wake.saturating_duration_since(now));
            s = self.lock();
        }
    }

    /// The game controller of the Central role.
    #[must_use]
    pub fn controller(&self) -> SimController {
        SimController {
            handle: self.clone(),
        }
    }

    /// What the twin is doing now.
    #[must_use]
    pub fn view(&self) -> TwinView {
        let mut s = self.lock();
        s.catch_up(Instant::now());
        s.twin.view()
    }

    /// Runs `f` on the twin, brought up to now first (for anything the
    /// links do not offer: the firmware snapshot, the plant, SW1, a reset
    /// pin, the trace).
    pub fn with_twin<R>(&self, f: impl FnOnce(&mut Twin) -> R) -> R {
        let mut s = self.lock();
        s.catch_up(Instant::now());
        f(&mut s.twin)
    }

    /// Waits, in real time, until `pred` holds for the twin's view or
    /// `timeout` passes; returns the view that satisfied it.
    pub fn wait_for(
        &self,
        timeout: Duration,
        pred: impl Fn(&TwinView) -> bool,
    ) -> Option<TwinView> {
        let deadline = Instant::now() + timeout;
        loop {
            let now = Instant::now();
            let (view, wake) = {
                let mut s = self.lock();
                s.catch_up(now);
                (s.twin.view(), s.next_wake())
            };
            if pred(&view) {
                return Some(view);
            }
            if now >= deadline {
                return None;
            }
            let wake = wake.map_or(deadline, |w| w.min(deadline)).min(now + SLICE);
            thread::sleep(wake.saturating_duration_since(now));
        }
    }
}

/// The UART of a [`SimHandle`]'s board.
#[derive(Debug)]
pub struct SimTransport {
    handle: SimHandle,
    pending: VecDeque<u8>,
}

impl Transport for SimTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut s = self.handle.lock();
        let t = s.catch_up(Instant::now());
        s.twin.uart_input(t, bytes);
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        let handle = &self.handle;
        crate::transport::read_polled(&mut self.pending, buf, deadline, SLICE, |now, pending| {
            let mut s = handle.lock();
            s.catch_up(now);
            pending.extend(s.twin.take_uart_output());
            Ok(s.next_wake())
        })
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        let mut s = self.handle.lock();
        s.catch_up(Instant::now());
        let n = self.pending.len() + s.twin.take_uart_output().len();
        self.pending.clear();
        Ok(n)
    }

    fn describe(&self) -> String {
        format!("twin (UART, {}x)", self.handle.speed())
    }
}

/// A BLE host connected to a [`SimHandle`]'s board in the Peripheral role.
///
/// The link is the one connection made when it was created: once it drops
/// (the host side calls [`SimBleLink::disconnect`], the board resets, D12)
/// it stays down; make a new link to reconnect.
#[derive(Debug)]
pub struct SimBleLink {
    handle: SimHandle,
    link: Option<u64>,
    refused: Option<BleApiError>,
}

impl SimBleLink {
    fn up(&self, s: &Shared) -> bool {
        self.link.is_some() && s.twin.host_link() == self.link
    }

    fn down_error(&self) -> BleError {
        match self.refused {
            Some(e @ BleApiError::WrongRole { .. }) => BleError::Backend(e.to_string()),
            _ => BleError::LinkLost,
        }
    }

    /// Drops the link from the host's side (the board stops the motors,
    /// D21, and advertises again). Returns whether it was up.
    pub fn disconnect(&mut self) -> bool {
        let mut s = self.handle.lock();
        s.catch_up(Instant::now());
        let was = self.up(&s);
        if was {
            s.twin.host_disconnect();
        }
        self.link = None;
        was
    }

    fn write(
        &mut self,
        f: impl FnOnce(&mut Twin) -> Result<(), BleApiError>,
    ) -> Result<(), BleError> {
        let mut s = self.handle.lock();
        s.catch_up(Instant::now());
        if !self.up(&s) {
            return Err(self.down_error());
        }
        f(&mut s.twin).map_err(|_| BleError::LinkLost)
    }
}

impl BleLink for SimBleLink {
    fn write_mailbox(&mut self, mailbox: &Mailbox) -> Result<(), BleError> {
        self.write(|t| t.write_mailbox(mailbox))
    }

    fn write_command(&mut self, command: [u8; 2]) -> Result<(), BleError> {
        self.write(|t| t.write_command(&command))
    }

    fn recv(&mut self, deadline: Instant) -> Result<Option<Notification>, BleError> {
        loop {
            let now = Instant::now();
            let wake = {
                let mut s = self.handle.lock();
                s.catch_up(now);
                if self.link.is_some() {
                    if let Some(n) = s.twin.pop_notification() {
                        let characteristic = match n.characteristic {
                            TwinCharacteristic::CommandResponse => Characteristic::CommandResponse,
                            TwinCharacteristic::UnsolicitedData => Characteristic::UnsolicitedData,
                        };
                        return Ok(Some(Notification {
                            characteristic,
                            value: n.value,
                        }));
                    }
                }
                if !self.up(&s) {
                    return Err(self.down_error());
                }
                s.next_wake()
            };
            if now >= deadline {
                return Ok(None);
            }
            let wake = wake.map_or(deadline, |w| w.min(deadline)).min(now + SLICE);
            thread::sleep(wake.saturating_duration_since(now));
        }
    }

    fn state(&self) -> LinkState {
        let mut s = self.handle.lock();
        s.catch_up(Instant::now());
        if self.up(&s) {
            LinkState::Connected
        } else {
            LinkState::Disconnected
        }
    }

    fn describe(&self) -> String {
        format!("twin (BLE, {}x)", self.handle.speed())
    }
}

/// The virtual game controller of a [`SimHandle`]'s board in the Central
/// role (D20): switch it on, move its sticks, switch it off.
#[derive(Debug, Clone)]
pub struct SimController {
    handle: SimHandle,
}

impl SimController {
    /// Switches the controller on: it connects when the board scans,
    /// pairs (the first time) and encrypts the link, taking about 150 ms
    /// of virtual time, and reconnects by itself after a board reset.
    ///
    /// # Errors
    /// [`BleApiError::WrongRole`] if the board is in the Peripheral role.
    pub fn connect(&self) -> Result<(), BleApiError> {
        self.handle.with_twin(Twin::controller_connect)
    }

    /// Switches it off; the board stops the motors (D21). Returns whether
    /// it was connected.
    pub fn disconnect(&self) -> bool {
        self.handle.with_twin(Twin::controller_disconnect)
    }

    /// Whether its link is up.
    #[must_use]
    pub fn is_connected(&self) -> bool {
        self.handle.with_twin(|t| t.controller_connected())
    }

    /// Waits (real time, at most `timeout`) until the link is up and
    /// encrypted; returns whether it is.
    pub fn wait_ready(&self, timeout: Duration) -> bool {
        self.handle
            .wait_for(timeout, |v| {
                v.controller_connected && v.ble == BleState::Encrypted
            })
            .is_some()
    }

    /// Sends a report: stick axes, raw int16 (-32768..=32767), positive Y
    /// forward. Left Y drives motors 1 and 3, right Y motors 2 and 4,
    /// through the stored dead zones (D20).
    ///
    /// # Errors
    /// [`BleApiError::NotConnected`] while the link is down,
    /// [`BleApiError::WrongRole`] in the Peripheral role.
    pub fn report(&self, lx: i16, ly: i16, rx: i16, ry: i16) -> Result<(), BleApiError> {
        self.handle
            .with_twin(|t| t.controller_report(lx, ly, rx, ry))
    }
}
