//! A fake RoverHat in memory, for testing programs built on the SDK.
//!
//! [`FakeDevice`] is the real firmware: the digital twin of
//! [`crate::sim`] ([`SimHandle`], the firmware core from
//! `roverhat-firmware` on the simulator's board) run in step with the wall
//! clock, so every answer, reset window (D10), motor timeout (D8) and
//! telemetry interval (D15) is the firmware's own. Around it sits a thin
//! wrapper at the level of responses, in the manner of smoltcp's
//! `phy/fault_injector.rs`: it sees each command go in and each response
//! come out, and can drop, delay or corrupt a response, put stray bytes
//! or a stale response before it, or answer a command itself.
//!
//! The same device has a UART side ([`FakeDevice::transport`]) and a BLE
//! side ([`FakeDevice::ble_link`]) acting on one state (D24); the twin
//! boots in the Peripheral role so that a BLE host can connect. Handles
//! are cheap clones: keep one to look inside and to inject faults while a
//! [`Rover`](crate::Rover) owns the transport.
//!
//! What the wrapper adds, because the twin does not offer it:
//!
//! - Fixed sensors ([`FakeDevice::set_sensors`], [`FakeDevice::set_tof_mm`]):
//!   readings in responses and telemetry packets are replaced by a still,
//!   level world (1 g on Z, or what was set), currents of 0.6 A at full
//!   throttle from the motors' throttles, clamped by the CSA gain (D16),
//!   and TOF zero unless MODI is on (D14). Tests can then compare exact
//!   values; the twin's physics is for [`crate::sim`].
//! - [`FakeDevice::set_modi`]: MODI taken as on (or off) for the TOF of
//!   those readings, as if stored before power-on, without a reset.
//! - [`FakeDevice::force_codes`]: the next commands are answered with
//!   given codes and never reach the firmware.
//! - [`FakeDevice::schedule_reset`]: a System Reset injected as another
//!   host would send it (D24), with a window of the given length.
//! - Short windows ([`FakeDevice::with_timing`]): the firmware's reset and
//!   telemetry delays set to other values; the rules stay the firmware's.
//! - [`FakeDevice::received`]: every command frame the device took.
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
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread;
use std::time::{Duration, Instant};

use roverhat_protocol::accumulator::{CommandAccumulator, Feed};
use roverhat_protocol::ble::{self as wire, CommandResponse, Telemetry};
use roverhat_protocol::command::{CsaGain, DeadZones, Mailbox, Switch, MAILBOX_LEN};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame, SensorBlock, RESPONSE_FRAME_LEN};
use roverhat_protocol::{CommandId, ResponseCode};
use roverhat_sim::firmware::Timing as FirmwareTiming;

use crate::ble::{BleError, BleLink, Characteristic, LinkState, Notification};
use crate::sim::{Role, SimBleLink, SimHandle, Twin, TwinConfig};
use crate::transport::Transport;

/// The fake's delays; [`Default`] gives the board's (D10, D15).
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
        let b = FirmwareTiming::BOARD;
        Timing {
            settings_reset_delay: Duration::from_millis(b.settings_reset_ms),
            system_reset_delay: Duration::from_millis(b.system_reset_ms),
            telemetry_period: Duration::from_millis(b.telemetry_period_ms),
            pair_gap: Duration::from_millis(b.telemetry_gap_ms),
        }
    }
}

fn ms(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

impl Timing {
    fn firmware(self) -> FirmwareTiming {
        FirmwareTiming {
            settings_reset_ms: ms(self.settings_reset_delay),
            system_reset_ms: ms(self.system_reset_delay),
            telemetry_period_ms: ms(self.telemetry_period).max(1),
            telemetry_gap_ms: ms(self.pair_gap),
        }
    }
}

/// Something sent just before the next response.
#[derive(Debug, Clone)]
enum Extra {
    Noise(Vec<u8>),
    Stale(CommandId),
}

/// What a response meets on its way out.
enum Fate {
    Send,
    Corrupt,
    Drop,
}

/// The wrapper: the world the readings come from, the faults, and what
/// is on its way to the host.
#[derive(Debug)]
struct Wrap {
    base: SensorBlock,
    modi: Option<Switch>,
    received: Vec<CommandFrame>,
    tap: CommandAccumulator,
    drop: u32,
    corrupt: u32,
    delay: Duration,
    forced: VecDeque<ResponseCode>,
    silent: bool,
    unplugged: bool,
    extras: Vec<Extra>,
    uart_out: VecDeque<(Instant, Vec<u8>)>,
    ble_out: Vec<(Instant, Notification)>,
}

impl Wrap {
    fn new() -> Wrap {
        Wrap {
            // Level and still: 1 g on Z.
            base: SensorBlock {
                accel: [0, 0, 4098],
                ..SensorBlock::default()
            },
            modi: None,
            received: Vec::new(),
            tap: CommandAccumulator::new(),
            drop: 0,
            corrupt: 0,
            delay: Duration::ZERO,
            forced: VecDeque::new(),
            silent: false,
            unplugged: false,
            extras: Vec::new(),
            uart_out: VecDeque::new(),
            ble_out: Vec::new(),
        }
    }

    /// The readings of the fixed world, for the twin as it is now: all
    /// zero while telemetry is off (D14).
    fn sensors(&self, twin: &Twin) -> SensorBlock {
        let view = twin.view();
        if !view.telemetry.is_on() {
            return SensorBlock::default();
        }
        let mut block = self.base;
        if !self.modi.unwrap_or(view.settings.modi).is_on() {
            block.tof_mm = 0;
        }
        for ((c, t), g) in block
            .currents
            .iter_mut()
            .zip(view.throttles)
            .zip(view.settings.gains)
        {
            let full = g.full_scale_amps();
            *c = (f32::from(t) / 100.0 * 0.6).clamp(-full, full);
        }
        block
    }

    fn fate(&mut self) -> Fate {
        if self.silent {
            return Fate::Drop;
        }
        if self.drop > 0 {
            self.drop -= 1;
            return Fate::Drop;
        }
        if self.corrupt > 0 {
            self.corrupt -= 1;
            return Fate::Corrupt;
        }
        Fate::Send
    }

    /// Sends a UART response for `id` with `code`, through the faults.
    fn respond_uart(
        &mut self,
        now: Instant,
        id: CommandId,
        code: ResponseCode,
        block: SensorBlock,
    ) {
        let at = now + self.delay;
        for extra in std::mem::take(&mut self.extras) {
            let bytes = match extra {
                Extra::Noise(b) => b,
                Extra::Stale(other) => ResponseFrame::new(other, ResponseCode::Success, block)
                    .to_bytes()
                    .to_vec(),
            };
            self.uart_out.push_back((at, bytes));
        }
        let mut bytes = ResponseFrame::new(id, code, block).to_bytes();
        match self.fate() {
            Fate::Drop => return,
            Fate::Corrupt => {
                if let Some(b) = bytes.get_mut(12) {
                    *b ^= 0x5A;
                }
            }
            Fate::Send => {}
        }
        self.uart_out.push_back((at, bytes.to_vec()));
    }

    /// Sends a Command Response notification, through the faults.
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
        let value = match self.fate() {
            Fate::Drop => return,
            // A mangled notification: one byte short.
            Fate::Corrupt => bytes.get(..3).unwrap_or(&[]).to_vec(),
            Fate::Send => bytes.to_vec(),
        };
        self.ble_out
            .push((at, Notification::command_response(&value)));
    }

    /// Takes what the twin sent on its UART and passes each response on
    /// with the world's readings.
    fn pump_uart(&mut self, now: Instant, twin: &mut Twin) {
        let out = twin.take_uart_output();
        let block = self.sensors(twin);
        for chunk in out.chunks(RESPONSE_FRAME_LEN) {
            match ResponseFrame::parse(chunk) {
                Ok(f) => self.respond_uart(now, f.command_id, f.code, block),
                // Not a response frame: passed on as it is.
                Err(_) => self.uart_out.push_back((now, chunk.to_vec())),
            }
        }
    }

    /// Takes one notification from the twin's BLE side on its way out.
    fn pass_ble(&mut self, now: Instant, n: Notification, twin: &Twin) {
        match n.characteristic {
            Characteristic::CommandResponse => match CommandResponse::parse(&n.value) {
                Ok(r) => self.respond_ble(now, r.command_id, r.code),
                Err(_) => self.ble_out.push((now, n)),
            },
            Characteristic::UnsolicitedData => {
                let block = self.sensors(twin);
                let value = match Telemetry::parse(&n.value) {
                    Ok(Telemetry::Imu { index, .. }) => Telemetry::Imu {
                        index,
                        accel: block.accel,
                        gyro: block.gyro,
                        tof_mm: block.tof_mm,
                    }
                    .to_bytes()
                    .to_vec(),
                    Ok(Telemetry::Currents { index, .. }) => Telemetry::Currents {
                        index,
                        currents: block.currents,
                    }
                    .to_bytes()
                    .to_vec(),
                    Err(_) => n.value,
                };
                self.ble_out.push((now, Notification::unsolicited(&value)));
            }
        }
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
    sim: SimHandle,
    wrap: Arc<Mutex<Wrap>>,
}

impl Default for FakeDevice {
    fn default() -> Self {
        FakeDevice::new()
    }
}

impl FakeDevice {
    /// A device fresh from power-on, with the board's timing.
    #[must_use]
    pub fn new() -> FakeDevice {
        FakeDevice::with_timing(Timing::default())
    }

    /// A device with other reset and telemetry delays (short windows keep
    /// tests fast).
    #[must_use]
    pub fn with_timing(timing: Timing) -> FakeDevice {
        let config = TwinConfig::default().with_role(Role::Peripheral);
        // The default plant and a fresh in-memory NVM always build.
        let mut twin = Twin::new(config).unwrap_or_default();
        twin.set_firmware_timing(timing.firmware());
        FakeDevice {
            sim: SimHandle::from_twin(twin, 1.0),
            wrap: Arc::new(Mutex::new(Wrap::new())),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Wrap> {
        self.wrap.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Runs `f` on the wrapper and the twin, both brought up to now (lock
    /// order: the wrapper, then the twin).
    fn with<R>(&self, f: impl FnOnce(&mut Wrap, &mut Twin) -> R) -> R {
        let mut w = self.lock();
        let now = Instant::now();
        self.sim.with_twin(|t| {
            w.pump_uart(now, t);
            f(&mut w, t)
        })
    }

    /// The UART side, as a [`Transport`].
    #[must_use]
    pub fn transport(&self) -> FakeTransport {
        FakeTransport {
            device: self.clone(),
            pending: VecDeque::new(),
        }
    }

    /// The BLE side, as a connected [`BleLink`] (a host connected to the
    /// device in the Peripheral role).
    #[must_use]
    pub fn ble_link(&self) -> FakeBleLink {
        FakeBleLink {
            device: self.clone(),
            link: self.sim.ble_link(),
            mailbox: [0; MAILBOX_LEN],
        }
    }

    /// The twin inside, to look at anything the methods here do not show
    /// (its view, snapshot, counters). Its own links bypass the wrapper:
    /// use this device's.
    #[must_use]
    pub fn sim(&self) -> &SimHandle {
        &self.sim
    }

    // ---- looking inside --------------------------------------------------

    /// The four motor throttles now (a finished 0x0014 timeout reads 0).
    #[must_use]
    pub fn motors(&self) -> [i8; 4] {
        self.with(|_, t| t.view().throttles)
    }

    /// Whether telemetry is on.
    #[must_use]
    pub fn telemetry_enabled(&self) -> bool {
        self.with(|_, t| t.view().telemetry.is_on())
    }

    /// The stored MODI state (what [`FakeDevice::set_modi`] set, else the
    /// firmware's newest stored settings).
    #[must_use]
    pub fn modi(&self) -> Switch {
        self.with(|w, t| w.modi.unwrap_or(t.snapshot().stored_settings.modi))
    }

    /// The stored dead zones.
    #[must_use]
    pub fn dead_zones(&self) -> DeadZones {
        self.with(|_, t| t.snapshot().stored_settings.dead_zones)
    }

    /// The stored CSA gains.
    #[must_use]
    pub fn csa_gains(&self) -> [CsaGain; 4] {
        self.with(|_, t| t.snapshot().stored_settings.gains)
    }

    /// Power-on resets so far, not counting the first power-on.
    #[must_use]
    pub fn resets(&self) -> u32 {
        self.with(|_, t| t.snapshot().counters.resets.saturating_sub(1))
    }

    /// Whether a reset is pending (the D10 window).
    #[must_use]
    pub fn in_reset_window(&self) -> bool {
        self.with(|_, t| t.snapshot().reset_pending.is_some())
    }

    /// Whether a BLE host is connected.
    #[must_use]
    pub fn ble_connected(&self) -> bool {
        self.with(|_, t| t.host_connected())
    }

    /// Every command the device took, from either side, in order.
    #[must_use]
    pub fn received(&self) -> Vec<CommandFrame> {
        self.lock().received.clone()
    }

    /// The ids of [`FakeDevice::received`].
    #[must_use]
    pub fn received_ids(&self) -> Vec<CommandId> {
        self.lock().received.iter().map(|f| f.command_id).collect()
    }

    // ---- the world -----------------------------------------------------

    /// The sensor values reported while telemetry is on (currents are
    /// computed from the throttles; TOF reads zero unless MODI is on).
    pub fn set_sensors(&self, block: SensorBlock) {
        self.lock().base = block;
    }

    /// The TOF distance reported while MODI and telemetry are on.
    pub fn set_tof_mm(&self, mm: u16) {
        self.lock().base.tof_mm = mm;
    }

    /// Takes MODI as `state` for the readings, as if stored before
    /// power-on (until a Set Peripheral State command stores another).
    pub fn set_modi(&self, state: Switch) {
        self.lock().modi = Some(state);
    }

    /// Opens a reset window as if another host had sent System Reset
    /// (D24): the reset happens `after` from now. Its answer goes to that
    /// other host, not to this device's links.
    pub fn schedule_reset(&self, after: Duration) {
        self.with(|_, t| {
            let timing = t.device().timing();
            t.set_firmware_timing(roverhat_sim::firmware::Timing {
                system_reset_ms: ms(after),
                ..timing
            });
            let frame = CommandFrame::new(CommandId::SystemReset, [0; MAILBOX_LEN]);
            t.uart_input(t.now(), &frame.to_bytes());
            let _ = t.take_uart_output();
            t.set_firmware_timing(timing);
        });
    }

    // ---- faults ----------------------------------------------------------

    /// The next `n` responses are not sent (the commands still run).
    pub fn drop_responses(&self, n: u32) {
        self.lock().drop = n;
    }

    /// The next `n` responses are corrupted (UART: a flipped byte, so the
    /// checksum fails; BLE: a short payload).
    pub fn corrupt_responses(&self, n: u32) {
        self.lock().corrupt = n;
    }

    /// Every later response is held back by `delay`.
    pub fn delay_responses(&self, delay: Duration) {
        self.lock().delay = delay;
    }

    /// The next commands are answered with these codes and never reach
    /// the firmware.
    pub fn force_codes(&self, codes: impl IntoIterator<Item = ResponseCode>) {
        self.lock().forced.extend(codes);
    }

    /// Stops answering altogether (`true`) or starts again (`false`).
    pub fn set_silent(&self, silent: bool) {
        self.lock().silent = silent;
    }

    /// Puts raw bytes on the UART towards the host now (noise, half
    /// frames).
    pub fn inject_uart(&self, bytes: &[u8]) {
        self.lock()
            .uart_out
            .push_back((Instant::now(), bytes.to_vec()));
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
        self.lock().extras.push(Extra::Noise(bytes.to_vec()));
    }

    /// Sends a valid `SUCCESS` response for `other` just before the next
    /// response, as a late answer to an earlier command would arrive.
    pub fn stale_response_before_next(&self, other: CommandId) {
        self.lock().extras.push(Extra::Stale(other));
    }

    /// Sends a notification to the BLE host now.
    pub fn inject_notification(&self, notification: Notification) {
        self.lock().ble_out.push((Instant::now(), notification));
    }

    /// Drops the BLE link (the firmware stops the motors, D21).
    pub fn lose_ble_link(&self) {
        self.with(|w, t| {
            t.host_disconnect();
            w.ble_out.clear();
        });
    }

    /// Pulls the UART cable: reads and writes of the transport fail.
    pub fn unplug(&self) {
        self.lock().unplugged = true;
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
        let now = Instant::now();
        self.device.with(|w, twin| {
            if w.unplugged {
                return Err(gone());
            }
            let us = twin.now();
            let mut rest = bytes;
            let mut first = true;
            loop {
                // Time is given once per write; later pieces are the same
                // burst.
                let event = if first {
                    w.tap.feed_at(us, rest)
                } else {
                    w.tap.feed(rest)
                };
                first = false;
                match event {
                    Feed::Consumed => return Ok(()),
                    Feed::Dropped { rest: r, .. } => rest = r,
                    Feed::Frame { frame, rest: r } => {
                        let frame = CommandFrame::new(frame.command_id, frame.mailbox);
                        w.received.push(frame);
                        if let Some(code) = w.forced.pop_front() {
                            let block = w.sensors(twin);
                            w.respond_uart(now, frame.command_id, code, block);
                        } else {
                            if frame.command_id == CommandId::SetPeripheralState {
                                w.modi = None;
                            }
                            twin.uart_input(us, &frame.to_bytes());
                            w.pump_uart(now, twin);
                        }
                        rest = r;
                    }
                }
            }
        })
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        let device = &self.device;
        crate::transport::read_polled(&mut self.pending, buf, deadline, SLICE, |now, pending| {
            device.with(|w, _| {
                if w.unplugged {
                    return Err(gone());
                }
                while let Some((t, _)) = w.uart_out.front() {
                    if *t > now {
                        break;
                    }
                    if let Some((_, bytes)) = w.uart_out.pop_front() {
                        pending.extend(bytes);
                    }
                }
                Ok(w.next_uart_release())
            })
        })
    }

    fn discard_input(&mut self) -> io::Result<usize> {
        let now = Instant::now();
        let pending = &mut self.pending;
        self.device.with(|w, _| {
            if w.unplugged {
                return Err(gone());
            }
            let mut n = pending.len();
            pending.clear();
            while let Some((t, _)) = w.uart_out.front() {
                if *t > now {
                    break;
                }
                if let Some((_, bytes)) = w.uart_out.pop_front() {
                    n += bytes.len();
                }
            }
            Ok(n)
        })
    }

    fn describe(&self) -> String {
        String::from("fake device (UART)")
    }
}

/// The BLE side of a [`FakeDevice`]: the twin's host link behind the
/// response wrapper.
#[derive(Debug)]
pub struct FakeBleLink {
    device: FakeDevice,
    link: SimBleLink,
    mailbox: Mailbox,
}

impl FakeBleLink {
    /// Moves what the twin notified into the wrapper's queue; `Err` once
    /// the link is down and nothing is left.
    fn pump(&mut self, w: &mut Wrap) -> Result<(), BleError> {
        loop {
            let now = Instant::now();
            match self.link.recv(now)? {
                Some(n) => {
                    let device = &self.device;
                    device.sim.with_twin(|t| w.pass_ble(now, n, t));
                }
                None => return Ok(()),
            }
        }
    }
}

impl BleLink for FakeBleLink {
    fn write_mailbox(&mut self, mailbox: &Mailbox) -> Result<(), BleError> {
        let device = self.device.clone();
        let _w = device.lock();
        self.link.write_mailbox(mailbox)?;
        self.mailbox = *mailbox;
        Ok(())
    }

    fn write_command(&mut self, command: [u8; 2]) -> Result<(), BleError> {
        let device = self.device.clone();
        let mut w = device.lock();
        if self.link.state() != LinkState::Connected {
            return Err(BleError::LinkLost);
        }
        let id =
            wire::parse_command_write(&command).map_err(|e| BleError::Backend(e.to_string()))?;
        w.received.push(CommandFrame::new(id, self.mailbox));
        if let Some(code) = w.forced.pop_front() {
            w.respond_ble(Instant::now(), id, code);
            return Ok(());
        }
        if id == CommandId::SetPeripheralState {
            w.modi = None;
        }
        self.link.write_command(command)?;
        // The answer is queued at once (D23): pass it on now.
        let _ = self.pump(&mut w);
        Ok(())
    }

    fn recv(&mut self, deadline: Instant) -> Result<Option<Notification>, BleError> {
        let device = self.device.clone();
        loop {
            let now = Instant::now();
            let next = {
                let mut w = device.lock();
                let up = self.pump(&mut w);
                if let Some(n) = w.pop_ble(now) {
                    return Ok(Some(n));
                }
                up?;
                w.next_ble_release()
            };
            if now >= deadline {
                return Ok(None);
            }
            let wake = next.map_or(deadline, |t| t.min(deadline)).min(now + SLICE);
            thread::sleep(wake.saturating_duration_since(now));
        }
    }

    fn state(&self) -> LinkState {
        self.link.state()
    }

    fn describe(&self) -> String {
        String::from("fake device (BLE)")
    }
}
