//! An in-memory fake RoverHat, for testing programs built on the SDK.
//!
//! [`FakeDevice`] answers like the board as `docs/decisions.md` describes it,
//! on the real wall clock: it reassembles command frames with the
//! protocol crate's `CommandAccumulator` (resync D3, inter-byte timeout
//! D4), decodes them with `Command::decode`, and answers `SUCCESS`,
//! `INV_PARAM` (D6-D9) or `INV_CMD` (D5). Set Peripheral State and Set
//! Motor CSA Gains open a 500 ms reset window, System Reset a 1 s one;
//! inside it Kill All Motors still runs, NOP succeeds, everything else is
//! `BUSY` (D10), and at its end the device resets (D12). 0x0014 timeouts
//! run per motor (D8). With telemetry on, UART responses carry a sensor
//! block (D14) and a connected BLE host gets packet pairs (D15).
//!
//! The same device has a UART side ([`FakeDevice::transport`]) and a BLE
//! side ([`FakeDevice::ble_link`]) acting on one state (D24). Handles are
//! cheap clones: keep one to look inside and to inject faults (dropped,
//! delayed or corrupted responses, stray bytes, stale responses, forced
//! response codes, a lost BLE link) while a [`Rover`](crate::Rover) owns
//! the transport.
//!
//! ```
//! use roverhat::{Rover, Error, testing::FakeDevice};
//! use std::time::Duration;
//!
//! let device = FakeDevice::new();
//! let mut rover = Rover::new(device.transport());
//! device.drop_responses(1);
//! // NOP is safe to repeat: the second attempt gets through.
//! let reply = rover.nop().unwrap();
//! assert_eq!(reply.attempts, 2);
//! device.set_silent(true);
//! assert!(matches!(rover.nop(), Err(Error::NoResponse { attempts: 3, .. })));
//! ```
//!
//! Nothing here panics on input; every wait ends at the caller's deadline.

use std::collections::VecDeque;
use std::io;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread;
use std::time::{Duration, Instant};

use roverhat_protocol::accumulator::{CommandAccumulator, Feed};
use roverhat_protocol::ble::{self as wire, CommandResponse, Telemetry};
use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Mailbox, Switch, Timeout, MAILBOX_LEN,
};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock};
use roverhat_protocol::{CommandId, Error as WireError, ResponseCode};

use crate::ble::{BleError, BleLink, LinkState, Notification};
use crate::transport::Transport;

/// The fake's clock settings; [`Default`] gives the board's (D10, D15).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timing {
    /// Set Peripheral State / Set Motor CSA Gains to reset (500 ms).
    pub settings_reset_delay: Duration,
    /// System Reset to reset (1 s).
    pub system_reset_delay: Duration,
    /// BLE telemetry interval (1 s).
    pub telemetry_period: Duration,
    /// Packet 1 to packet 2 within an interval (100 ms).
    pub pair_gap: Duration,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            settings_reset_delay: Duration::from_millis(500),
            system_reset_delay: Duration::from_millis(1000),
            telemetry_period: Duration::from_millis(1000),
            pair_gap: Duration::from_millis(100),
        }
    }
}

/// Something sent just before the next response.
#[derive(Debug, Clone)]
enum Extra {
    Noise(Vec<u8>),
    Stale(CommandId),
}

#[derive(Debug, Clone, Copy, Default)]
struct MotorState {
    throttle: i8,
    until: Option<Instant>,
}

#[derive(Debug)]
struct State {
    epoch: Instant,
    timing: Timing,
    motors: [MotorState; 4],
    telemetry: bool,
    modi: Switch,
    dead_zones: DeadZones,
    gains: [CsaGain; 4],
    reset_at: Option<Instant>,
    resets: u32,
    base: SensorBlock,
    received: Vec<CommandFrame>,
    // Faults.
    drop: u32,
    corrupt: u32,
    delay: Duration,
    forced: VecDeque<ResponseCode>,
    silent: bool,
    unplugged: bool,
    extras: Vec<Extra>,
    // UART side.
    acc: CommandAccumulator,
    uart_out: VecDeque<(Instant, Vec<u8>)>,
    // BLE side.
    ble_connected: bool,
    ble_mailbox: Mailbox,
    ble_out: Vec<(Instant, Notification)>,
    next_telemetry: Option<Instant>,
    index: u8,
}

impl State {
    fn new(timing: Timing) -> State {
        State {
            epoch: Instant::now(),
            timing,
            motors: [MotorState::default(); 4],
            telemetry: false,
            modi: Switch::Off,
            dead_zones: DeadZones::DEFAULT,
            gains: [CsaGain::G2; 4],
            reset_at: None,
            resets: 0,
            // Level and still: 1 g on Z.
            base: SensorBlock {
                accel: [0, 0, 4098],
                ..SensorBlock::default()
            },
            received: Vec::new(),
            drop: 0,
            corrupt: 0,
            delay: Duration::ZERO,
            forced: VecDeque::new(),
            silent: false,
            unplugged: false,
            extras: Vec::new(),
            acc: CommandAccumulator::new(),
            uart_out: VecDeque::new(),
            ble_connected: false,
            ble_mailbox: [0; MAILBOX_LEN],
            ble_out: Vec::new(),
            next_telemetry: None,
            index: 0,
        }
    }

    fn micros(&self, now: Instant) -> u64 {
        u64::try_from(now.saturating_duration_since(self.epoch).as_micros()).unwrap_or(u64::MAX)
    }

    /// Brings the state up to `now`: motor timeouts, the reset, telemetry.
    fn poll(&mut self, now: Instant) {
        if let Some(at) = self.reset_at {
            if at <= now {
                self.power_on_reset();
            }
        }
        for m in &mut self.motors {
            if m.until.is_some_and(|t| t <= now) {
                *m = MotorState::default();
            }
        }
        if self.telemetry && self.ble_connected {
            let period = self.timing.telemetry_period.max(Duration::from_millis(1));
            while let Some(at) = self.next_telemetry.filter(|t| *t <= now) {
                let block = self.sensors();
                let imu = Telemetry::Imu {
                    index: self.index,
                    accel: block.accel,
                    gyro: block.gyro,
                    tof_mm: block.tof_mm,
                };
                let cur = Telemetry::Currents {
                    index: self.index,
                    currents: block.currents,
                };
                self.ble_out
                    .push((at, Notification::unsolicited(&imu.to_bytes())));
                self.ble_out.push((
                    at + self.timing.pair_gap,
                    Notification::unsolicited(&cur.to_bytes()),
                ));
                self.index = self.index.wrapping_add(1);
                self.next_telemetry = Some(at + period);
            }
        }
    }

    /// D12: motors stop, timeouts clear, telemetry off, index 0; a BLE
    /// host loses its link.
    fn power_on_reset(&mut self) {
        self.motors = [MotorState::default(); 4];
        self.telemetry = false;
        self.next_telemetry = None;
        self.index = 0;
        self.reset_at = None;
        self.resets += 1;
        self.acc.clear();
        self.lose_ble();
    }

    fn lose_ble(&mut self) {
        if self.ble_connected {
            self.ble_connected = false;
            self.ble_out.clear();
            // D21: link loss stops the motors; the guide: telemetry off.
            self.motors = [MotorState::default(); 4];
            self.telemetry = false;
            self.next_telemetry = None;
        }
    }

    fn sensors(&self) -> SensorBlock {
        if !self.telemetry {
            return SensorBlock::default();
        }
        let mut block = self.base;
        if self.modi == Switch::Off {
            block.tof_mm = 0;
        }
        for ((c, m), g) in block.currents.iter_mut().zip(&self.motors).zip(&self.gains) {
            let full = g.full_scale_amps();
            *c = (f32::from(m.throttle) / 100.0 * 0.6).clamp(-full, full);
        }
        block
    }

    fn set(&mut self, i: usize, throttle: i8, until: Option<Instant>) {
        if let Some(m) = self.motors.get_mut(i) {
            *m = MotorState { throttle, until };
        }
    }

    fn execute(&mut self, now: Instant, id: CommandId, mailbox: &Mailbox) -> ResponseCode {
        self.poll(now);
        self.received.push(CommandFrame::new(id, *mailbox));
        if let Some(code) = self.forced.pop_front() {
            return code;
        }
        if self.reset_at.is_some() {
            // D10: inside the reset window only Kill runs and NOP succeeds.
            return match id {
                CommandId::KillAll => {
                    self.motors = [MotorState::default(); 4];
                    ResponseCode::Success
                }
                CommandId::Nop => ResponseCode::Success,
                _ => ResponseCode::Busy,
            };
        }
        let cmd = match Command::decode(id, mailbox) {
            Ok(cmd) => cmd,
            Err(WireError::UnknownCommand(_)) => return ResponseCode::InvCmd,
            Err(_) => return ResponseCode::InvParam,
        };
        match cmd {
            Command::SetMotor1(t) => self.set(0, t.get(), None),
            Command::SetMotor2(t) => self.set(1, t.get(), None),
            Command::SetMotor3(t) => self.set(2, t.get(), None),
            Command::SetMotor4(t) => self.set(3, t.get(), None),
            Command::SetMotors12([a, b]) => {
                self.set(0, a.get(), None);
                self.set(1, b.get(), None);
            }
            Command::SetMotors34([a, b]) => {
                self.set(2, a.get(), None);
                self.set(3, b.get(), None);
            }
            Command::SetAll(ts) => {
                for (i, t) in ts.iter().enumerate() {
                    self.set(i, t.get(), None);
                }
            }
            Command::SetAllFinite(ms) => {
                for (i, m) in ms.iter().enumerate() {
                    match m.timeout {
                        Timeout::Unchanged => {}
                        Timeout::Forever => self.set(i, m.throttle.get(), None),
                        Timeout::After(ms) => self.set(
                            i,
                            m.throttle.get(),
                            Some(now + Duration::from_millis(u64::from(ms.get()))),
                        ),
                    }
                }
            }
            Command::KillAll => self.motors = [MotorState::default(); 4],
            Command::SetPeripheralState { state, .. } => {
                self.modi = state;
                self.reset_at = Some(now + self.timing.settings_reset_delay);
            }
            Command::SetCsaGains(g) => {
                self.gains = g;
                self.reset_at = Some(now + self.timing.settings_reset_delay);
            }
            Command::SystemReset => self.reset_at = Some(now + self.timing.system_reset_delay),
            Command::Nop => {}
            Command::SetDeadZones(dz) => self.dead_zones = dz,
            Command::ControlTelemetry(s) => {
                let was = self.telemetry;
                self.telemetry = s.is_on();
                if !s.is_on() {
                    self.next_telemetry = None;
                } else if !was {
                    self.next_telemetry = Some(now + self.timing.telemetry_period);
                }
            }
        }
        ResponseCode::Success
    }

    /// Applies the response faults; `None` when the response is dropped,
    /// `Some(true)` when it is to be corrupted.
    fn fault(&mut self) -> Option<bool> {
        if self.silent {
            return None;
        }
        if self.drop > 0 {
            self.drop -= 1;
            return None;
        }
        if self.corrupt > 0 {
            self.corrupt -= 1;
            return Some(true);
        }
        Some(false)
    }

    fn respond_uart(&mut self, now: Instant, id: CommandId, code: ResponseCode) {
        let at = now + self.delay;
        for extra in std::mem::take(&mut self.extras) {
            let bytes = match extra {
                Extra::Noise(b) => b,
                Extra::Stale(other) => {
                    ResponseFrame::new(other, ResponseCode::Success, self.sensors())
                        .to_bytes()
                        .to_vec()
                }
            };
            self.uart_out.push_back((at, bytes));
        }
        let mut bytes = ResponseFrame::new(id, code, self.sensors()).to_bytes();
        match self.fault() {
            None => return,
            Some(true) => {
                if let Some(b) = bytes.get_mut(12) {
                    *b ^= 0x5A;
                }
            }
            Some(false) => {}
        }
        self.uart_out.push_back((at, bytes.to_vec()));
    }

    fn respond_ble(&mut self, now: Instant, id: CommandId, code: ResponseCode) {
        let at = now + self.delay;
        for extra in std::mem::take(&mut self.extras) {
            let value = match extra {
                Extra::Noise(b) => b,
                Extra::Stale(other) => CommandResponse {
                    command_id: other,
                    code: ResponseCode::Success,
                }
                .to_bytes()
                .to_vec(),
            };
            self.ble_out
                .push((at, Notification::command_response(&value)));
        }
        let bytes = CommandResponse {
            command_id: id,
            code,
        }
        .to_bytes();
        let value = match self.fault() {
            None => return,
            // A mangled notification: one byte short.
            Some(true) => bytes.get(..3).unwrap_or(&[]).to_vec(),
            Some(false) => bytes.to_vec(),
        };
        self.ble_out
            .push((at, Notification::command_response(&value)));
    }

    fn next_uart_release(&self) -> Option<Instant> {
        self.uart_out.iter().map(|(t, _)| *t).min()
    }

    fn next_ble_release(&self) -> Option<Instant> {
        self.ble_out.iter().map(|(t, _)| *t).min()
    }

    /// Removes and returns the earliest notification due by `now`.
    fn pop_ble(&mut self, now: Instant) -> Option<Notification> {
        let (i, _) = self
            .ble_out
            .iter()
            .enumerate()
            .filter(|(_, (t, _))| *t <= now)
            .min_by_key(|(_, (t, _))| *t)?;
        Some(self.ble_out.remove(i).1)
    }
}

/// A fake RoverHat; clones share one device. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct FakeDevice {
    state: Arc<Mutex<State>>,
}

impl Default for FakeDevice {
    fn default() -> Self {
        FakeDevice::new()
    }
}

fn lock(state: &Mutex<State>) -> MutexGuard<'_, State> {
    state
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl FakeDevice {
    /// A device fresh from power-on, with the board's timing.
    #[must_use]
    pub fn new() -> FakeDevice {
        FakeDevice::with_timing(Timing::default())
    }

    /// A device with other reset and telemetry timing (short windows keep
    /// tests fast).
    #[must_use]
    pub fn with_timing(timing: Timing) -> FakeDevice {
        FakeDevice {
            state: Arc::new(Mutex::new(State::new(timing))),
        }
    }

    fn with<R>(&self, f: impl FnOnce(&mut State) -> R) -> R {
        let mut s = lock(&self.state);
        s.poll(Instant::now());
        f(&mut s)
    }

    /// The UART side, as a [`Transport`].
    #[must_use]
    pub fn transport(&self) -> FakeTransport {
        FakeTransport {
            device: self.clone(),
            pending: VecDeque::new(),
        }
    }

    /// The BLE side, as a connected [`BleLink`] (the device in the
    /// Peripheral role with a host connected).
    #[must_use]
    pub fn ble_link(&self) -> FakeBleLink {
        self.with(|s| {
            s.ble_connected = true;
            s.ble_mailbox = [0; MAILBOX_LEN];
        });
        FakeBleLink {
            device: self.clone(),
        }
    }

    // ---- looking inside --------------------------------------------------

    /// The four motor throttles now (a finished 0x0014 timeout reads 0).
    #[must_use]
    pub fn motors(&self) -> [i8; 4] {
        self.with(|s| s.motors.map(|m| m.throttle))
    }

    /// Whether telemetry is on.
    #[must_use]
    pub fn telemetry_enabled(&self) -> bool {
        self.with(|s| s.telemetry)
    }

    /// The stored MODI state.
    #[must_use]
    pub fn modi(&self) -> Switch {
        self.with(|s| s.modi)
    }

    /// The stored dead zones.
    #[must_use]
    pub fn dead_zones(&self) -> DeadZones {
        self.with(|s| s.dead_zones)
    }

    /// The stored CSA gains.
    #[must_use]
    pub fn csa_gains(&self) -> [CsaGain; 4] {
        self.with(|s| s.gains)
    }

    /// Power-on resets so far.
    #[must_use]
    pub fn resets(&self) -> u32 {
        self.with(|s| s.resets)
    }

    /// Whether a reset is pending (the D10 window).
    #[must_use]
    pub fn in_reset_window(&self) -> bool {
        self.with(|s| s.reset_at.is_some())
    }

    /// Whether a BLE host is connected.
    #[must_use]
    pub fn ble_connected(&self) -> bool {
        self.with(|s| s.ble_connected)
    }

    /// Every command the device took, from either side, in order.
    #[must_use]
    pub fn received(&self) -> Vec<CommandFrame> {
        self.with(|s| s.received.clone())
    }

    /// The ids of [`FakeDevice::received`].
    #[must_use]
    pub fn received_ids(&self) -> Vec<CommandId> {
        self.with(|s| s.received.iter().map(|f| f.command_id).collect())
    }

    // ---- the world -----------------------------------------------------

    /// The sensor values reported while telemetry is on (currents are
    /// computed from the throttles; TOF reads zero unless MODI is on).
    pub fn set_sensors(&self, block: SensorBlock) {
        self.with(|s| s.base = block);
    }

    /// The TOF distance reported while MODI and telemetry are on.
    pub fn set_tof_mm(&self, mm: u16) {
        self.with(|s| s.base.tof_mm = mm);
    }

    /// Stores a MODI state as if written before power-on.
    pub fn set_modi(&self, state: Switch) {
        self.with(|s| s.modi = state);
    }

    /// Opens a reset window as if another host had sent System Reset
    /// (D24): the reset happens `after` from now.
    pub fn schedule_reset(&self, after: Duration) {
        self.with(|s| s.reset_at = Some(Instant::now() + after));
    }

    // ---- faults ----------------------------------------------------------

    /// The next `n` responses are not sent (the commands still run).
    pub fn drop_responses(&self, n: u32) {
        self.with(|s| s.drop = n);
    }

    /// The next `n` responses are corrupted (UART: a flipped byte, so the
    /// checksum fails; BLE: a short payload).
    pub fn corrupt_responses(&self, n: u32) {
        self.with(|s| s.corrupt = n);
    }

    /// Every later response is held back by `delay`.
    pub fn delay_responses(&self, delay: Duration) {
        self.with(|s| s.delay = delay);
    }

    /// The next commands are answered with these codes, without running.
    pub fn force_codes(&self, codes: impl IntoIterator<Item = ResponseCode>) {
        let codes: Vec<ResponseCode> = codes.into_iter().collect();
        self.with(|s| s.forced.extend(codes));
    }

    /// Stops answering altogether (`true`) or starts again (`false`).
    pub fn set_silent(&self, silent: bool) {
        self.with(|s| s.silent = silent);
    }

    /// Puts raw bytes on the UART towards the host now (noise, half
    /// frames).
    pub fn inject_uart(&self, bytes: &[u8]) {
        self.with(|s| s.uart_out.push_back((Instant::now(), bytes.to_vec())));
    }

    /// Puts a whole response frame on the UART now, as if it were a late
    /// answer to something else.
    pub fn inject_response(&self, frame: ResponseFrame) {
        self.inject_uart(&frame.to_bytes());
    }

    /// Sends `bytes` just before the next response (UART: raw bytes on the
    /// line; BLE: a Command Response notification with this payload), after
    /// the host has sent its command.
    pub fn noise_before_next_response(&self, bytes: &[u8]) {
        self.with(|s| s.extras.push(Extra::Noise(bytes.to_vec())));
    }

    /// Sends a valid `SUCCESS` response for `other` just before the next
    /// response, as a late answer to an earlier command would arrive.
    pub fn stale_response_before_next(&self, other: CommandId) {
        self.with(|s| s.extras.push(Extra::Stale(other)));
    }

    /// Sends a notification to the BLE host now.
    pub fn inject_notification(&self, notification: Notification) {
        self.with(|s| s.ble_out.push((Instant::now(), notification)));
    }

    /// Drops the BLE link (the motors stop, D21).
    pub fn lose_ble_link(&self) {
        self.with(State::lose_ble);
    }

    /// Pulls the UART cable: reads and writes of the transport fail.
    pub fn unplug(&self) {
        self.with(|s| s.unplugged = true);
    }
}

fn gone() -> io::Error {
    io::Error::new(io::ErrorKind::BrokenPipe, "the fake device was unplugged")
}

/// Longest sleep inside a fake read, so injected output is seen promptly.
const SLICE: Duration = Duration::from_millis(2);

/// The UART side of a [`FakeDevice`].
#[derive(Debug)]
pub struct FakeTransport {
    device: FakeDevice,
    pending: VecDeque<u8>,
}

impl Transport for FakeTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut s = lock(&self.device.state);
        if s.unplugged {
            return Err(gone());
        }
        let now = Instant::now();
        let us = s.micros(now);
        let mut rest = bytes;
        let mut first = true;
        loop {
            // Time is given once per write; later pieces are the same burst.
            let event = if first {
                s.acc.feed_at(us, rest)
            } else {
                s.acc.feed(rest)
            };
            first = false;
            match event {
                Feed::Consumed => return Ok(()),
                Feed::Dropped { rest: r, .. } => rest = r,
                Feed::Frame { frame, rest: r } => {
                    let code = s.execute(now, frame.command_id, &frame.mailbox);
                    s.respond_uart(now, frame.command_id, code);
                    rest = r;
                }
            }
        }
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        let state = &self.device.state;
        crate::transport::read_polled(&mut self.pending, buf, deadline, SLICE, |now, pending| {
            let mut s = lock(state);
            if s.unplugged {
                return Err(gone());
            }
            s.poll(now);
            while let Some((t, _)) = s.uart_out.front() {
                if *t > now {
                    break;
                }
                if let Some((_, bytes)) = s.uart_out.pop_front() {
                    pending.extend(bytes);
                }
            }
            Ok(s.next_uart_release())
        })
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        let mut s = lock(&self.device.state);
        if s.unplugged {
            return Err(gone());
        }
        let now = Instant::now();
        s.poll(now);
        let mut n = self.pending.len();
        self.pending.clear();
        while let Some((t, _)) = s.uart_out.front() {
            if *t > now {
                break;
            }
            if let Some((_, bytes)) = s.uart_out.pop_front() {
                n += bytes.len();
            }
        }
        Ok(n)
    }

    fn describe(&self) -> String {
        String::from("fake device (UART)")
    }
}

/// The BLE side of a [`FakeDevice`].
#[derive(Debug)]
pub struct FakeBleLink {
    device: FakeDevice,
}

impl BleLink for FakeBleLink {
    fn write_mailbox(&mut self, mailbox: &Mailbox) -> Result<(), BleError> {
        let mut s = lock(&self.device.state);
        s.poll(Instant::now());
        if !s.ble_connected {
            return Err(BleError::LinkLost);
        }
        s.ble_mailbox = *mailbox;
        Ok(())
    }

    fn write_command(&mut self, command: [u8; 2]) -> Result<(), BleError> {
        let mut s = lock(&self.device.state);
        let now = Instant::now();
        s.poll(now);
        if !s.ble_connected {
            return Err(BleError::LinkLost);
        }
        let id =
            wire::parse_command_write(&command).map_err(|e| BleError::Backend(e.to_string()))?;
        let mailbox = s.ble_mailbox;
        let code = s.execute(now, id, &mailbox);
        s.respond_ble(now, id, code);
        Ok(())
    }

    fn recv(&mut self, deadline: Instant) -> Result<Option<Notification>, BleError> {
        loop {
            let now = Instant::now();
            let next = {
                let mut s = lock(&self.device.state);
                s.poll(now);
                if !s.ble_connected {
                    return Err(BleError::LinkLost);
                }
                if let Some(n) = s.pop_ble(now) {
                    return Ok(Some(n));
                }
                s.next_ble_release()
                    .into_iter()
                    .chain(s.next_telemetry)
                    .min()
            };
            if now >= deadline {
                return Ok(None);
            }
            let wake = next.map_or(deadline, |t| t.min(deadline)).min(now + SLICE);
            thread::sleep(wake.saturating_duration_since(now));
        }
    }

    fn state(&self) -> LinkState {
        if lock(&self.device.state).ble_connected {
            LinkState::Connected
        } else {
            LinkState::Disconnected
        }
    }

    fn describe(&self) -> String {
        String::from("fake device (BLE)")
    }
}
