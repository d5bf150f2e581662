//! The device: one state machine for UART, BLE, motors, telemetry and NVM.

use crate::hal::{code_to_amps, Board, CurrentSense, Imu, ImuSample, Tof};
use crate::io::{
    BleAction, BleEvent, BleState, ButtonState, Deadlines, HostAccess, Input, Leds, Notification,
    NvmWrite, Output, PeerAddress, ResetCause, Role, StickReport, WriteOutcome,
};
use crate::queue::Ring;
use crate::settings::{self, Bond, Settings, SlotInfo};
use crate::time::{Duration, Instant};
use crate::timers::{Timer, Timers};
use crate::timing::Timing;
use roverhat_protocol::accumulator::{CommandAccumulator, Feed};
use roverhat_protocol::ble::{
    parse_command_write, parse_mailbox_write, CommandResponse, Telemetry,
};
use roverhat_protocol::command::{Command, Mailbox, Motor, Switch, Throttle, MAILBOX_LEN};
use roverhat_protocol::effect::motor_effect;
use roverhat_protocol::frame::{ResponseFrame, SensorBlock};
use roverhat_protocol::{CommandId, Error as WireError, ResponseCode};

/// Outputs the queue holds before it refuses more.
pub const OUTPUT_CAPACITY: usize = 32;
/// Free queue slots a command needs to be accepted (response, motors, NVM).
const COMMAND_HEADROOM: usize = 3;
mod ble;
mod sensing;

pub use crate::timing::{TELEMETRY_GAP_MS, TELEMETRY_PERIOD_MS};
pub use roverhat_protocol::effect::{SETTINGS_RESET_MS, SYSTEM_RESET_MS};
/// Delay before the radio is started again after it stopped without a link.
pub const RADIO_RETRY_MS: u64 = 1000;
/// How long after each power-on reset new Peripheral-role bonds are
/// accepted (D25).
pub const PAIRING_WINDOW_MS: u64 = 60_000;
/// How often a power-on reset that waits for the NVM to commit looks again.
pub const NVM_COMMIT_POLL_MS: u64 = 10;
/// The longest a power-on reset waits for the NVM to commit (D18): past it
/// the reset goes ahead, and the record is durable only if the store still
/// commits it (a power cut before that leaves the previous settings).
pub const NVM_COMMIT_WAIT_MS: u64 = 2000;

/// Where a command came from, and so where its response goes (D24).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Origin {
    /// The UART: a 39-byte response frame.
    Uart,
    /// The BLE GATT profile: a Command Response notification.
    Ble,
}

/// Counts of what the device saw and did since it was created (they survive
/// power-on resets; they are diagnostics of the twin, not device state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Bytes received on the UART.
    pub uart_bytes: u64,
    /// UART command frames with a valid checksum.
    pub frames_accepted: u64,
    /// UART candidates dropped for a bad checksum (D3).
    pub crc_drops: u64,
    /// Partial UART frames discarded by the inter-byte timeout (D4).
    pub uart_timeouts: u64,
    /// UART bytes outside any frame.
    pub bytes_skipped: u64,
    /// Commands received over BLE (Command characteristic writes).
    pub ble_commands: u32,
    /// Responses with code SUCCESS.
    pub success: u32,
    /// Responses with code BUSY (D10).
    pub busy: u32,
    /// Responses with code INV_PARAM (D6).
    pub inv_param: u32,
    /// Responses with code INV_CMD (D5).
    pub inv_cmd: u32,
    /// Responses with code FAILURE (D11).
    pub failure: u32,
    /// Commands dropped unanswered because the output queue was nearly full.
    pub commands_dropped: u32,
    /// Game-controller reports that drove the motors (D20).
    pub stick_reports: u32,
    /// Motors stopped by their finite timeout (D8).
    pub motor_timeouts: u32,
    /// Telemetry notifications sent (D15).
    pub telemetry_packets: u32,
    /// Settings records written and verified.
    pub nvm_writes: u32,
    /// Settings writes that failed (D11).
    pub nvm_failures: u32,
    /// Sensor reads or gain settings that a driver refused.
    pub hal_errors: u32,
    /// Power-on resets, including the first.
    pub resets: u32,
    /// BLE events that did not fit the role or state.
    pub ble_ignored: u32,
    /// Mailbox or Command writes refused for want of an encrypted link with
    /// a bonded host (D25).
    pub ble_refused: u32,
    /// Host bonds refused because the pairing window had closed (D25).
    pub bonds_refused: u32,
    /// Outputs lost because the queue was full (not reached in normal use).
    pub outputs_dropped: u32,
}

/// A read-only picture of the device for hosts of the twin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// The latest time the device was given.
    pub now: Instant,
    /// The applied throttles of motors 1..=4.
    pub motors: [Throttle; 4],
    /// Telemetry on or off (D13).
    pub telemetry: Switch,
    /// The packet index of the next telemetry interval (D15).
    pub telemetry_index: u8,
    /// The BLE role chosen at the last power-on reset.
    pub role: Role,
    /// The BLE state.
    pub ble: BleState,
    /// The status LEDs.
    pub leds: Leds,
    /// The settings in force. MODI and CSA gains change only at a reset;
    /// dead zones and bond change at once.
    pub settings: Settings,
    /// The newest settings in NVM (ahead of `settings` while a reset is
    /// pending after Set Peripheral State or Set CSA Gains).
    pub stored_settings: Settings,
    /// The NVM slot holding `stored_settings`; `None` when on defaults.
    pub nvm_slot: Option<SlotInfo>,
    /// When the pending power-on reset happens (D10).
    pub reset_pending: Option<Instant>,
    /// Every armed deadline.
    pub deadlines: Deadlines,
    /// The level of SW1.
    pub sw1: ButtonState,
    /// The last game-controller report after the dead zones (D20).
    pub sticks: StickReport,
    /// Counters.
    pub counters: Counters,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Imu,
    Currents,
}

fn bump(c: &mut u32) {
    *c = c.saturating_add(1);
}

pub use roverhat_protocol::command::stick_throttle;

fn dead_zone(v: i16, dz: u16) -> i16 {
    if i32::from(v).unsigned_abs() <= u32::from(dz) {
        0
    } else {
        v
    }
}

/// The RoverHatGen2, as a sans-IO state machine over a [`Board`].
///
/// See the [crate docs](crate) for the calling rule.
#[derive(Debug)]
pub struct Device<B: Board> {
    board: B,
    now: Instant,
    sw1: ButtonState,
    role: Role,
    ble: BleState,
    leds: Leds,
    motors: [Throttle; 4],
    telemetry: Switch,
    telemetry_index: u8,
    phase: Phase,
    active: Settings,
    stored: Settings,
    slot: Option<SlotInfo>,
    reset_cause: ResetCause,
    reset_hold_until: Instant,
    uart: CommandAccumulator,
    mailbox: Mailbox,
    sticks: StickReport,
    timers: Timers,
    queue: Ring<Output, OUTPUT_CAPACITY>,
    motors_dirty: bool,
    leds_dirty: bool,
    counters: Counters,
    timing: Timing,
    boot: Instant,
    host: Option<PeerAddress>,
}

impl<B: Board> Device<B> {
    /// Powers the device on at `now` with SW1 at level `sw1`: a power-on
    /// reset (D12) that loads the settings from NVM and picks the role.
    ///
    /// The first outputs are `Reset(PowerOn)`, the LEDs, and the radio start.
    pub fn new(board: B, now: Instant, sw1: ButtonState) -> Device<B> {
        let mut dev = Device {
            board,
            now,
            sw1,
            role: Role::Central,
            ble: BleState::Idle,
            leds: Leds::default(),
            motors: [Throttle::ZERO; 4],
            telemetry: Switch::Off,
            telemetry_index: 0,
            phase: Phase::Imu,
            active: Settings::DEFAULT,
            stored: Settings::DEFAULT,
            slot: None,
            reset_cause: ResetCause::SystemReset,
            reset_hold_until: now,
            uart: CommandAccumulator::new(),
            mailbox: [0; MAILBOX_LEN],
            sticks: StickReport::default(),
            timers: Timers::default(),
            queue: Ring::new(),
            motors_dirty: false,
            leds_dirty: false,
            counters: Counters::default(),
            timing: Timing::BOARD,
            boot: now,
            host: None,
        };
        dev.power_on_reset(ResetCause::PowerOn);
        dev
    }

    /// Feeds one input that arrived at `now`.
    ///
    /// Deadlines that fell at or before `now` are handled first, as
    /// [`Device::handle_timeout`] would. A command's response is queued
    /// before this returns (D23). Time never goes backwards: an earlier
    /// `now` than the last one is taken as the last one.
    pub fn handle(&mut self, now: Instant, input: Input<'_>) {
        self.handle_timeout(now);
        match input {
            Input::Uart(bytes) => self.on_uart(bytes),
            Input::Ble(event) => self.on_ble(event),
            Input::Sw1(level) => self.sw1 = level,
        }
    }

    /// Handles every deadline at or before `now`, earliest first.
    pub fn handle_timeout(&mut self, now: Instant) {
        self.now = self.now.max(now);
        // Each firing disarms its timer or re-arms it after `now`, so this
        // ends; the bound is a second guard.
        for _ in 0..32 {
            let Some((timer, at)) = self.timers.next_due(self.now) else {
                return;
            };
            self.timers.clear(timer);
            self.fire(timer, at);
        }
    }

    /// When [`Device::handle_timeout`] next has work; `None` if nothing is
    /// pending.
    #[must_use]
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.timers.next()
    }

    /// The next output, oldest first; `None` when there is none.
    ///
    /// When the queue was full, motor and LED changes are not lost: the
    /// latest state is delivered once the queue has drained.
    pub fn poll_output(&mut self) -> Option<Output> {
        if let Some(out) = self.queue.pop() {
            return Some(out);
        }
        if self.motors_dirty {
            self.motors_dirty = false;
            return Some(Output::Motors(self.motors));
        }
        if self.leds_dirty {
            self.leds_dirty = false;
            return Some(Output::Leds(self.leds));
        }
        None
    }

    /// An external power-on reset at `now` (reset pin, power cycle with the
    /// NVM kept). SW1's level as last reported picks the role.
    pub fn reset(&mut self, now: Instant) {
        self.now = self.now.max(now);
        self.power_on_reset(ResetCause::External);
    }

    /// Changes the reset and telemetry delays from now on (the board's are
    /// [`Timing::BOARD`]); windows already open keep their end.
    pub fn set_timing(&mut self, timing: Timing) {
        self.timing = timing;
    }

    /// The reset and telemetry delays.
    #[must_use]
    pub fn timing(&self) -> Timing {
        self.timing
    }

    /// The board.
    pub fn board(&self) -> &B {
        &self.board
    }

    /// The board, writable (to update models behind the drivers).
    pub fn board_mut(&mut self) -> &mut B {
        &mut self.board
    }

    /// Gives the board back.
    pub fn into_board(self) -> B {
        self.board
    }

    /// The applied throttles of motors 1..=4.
    #[must_use]
    pub fn motors(&self) -> [Throttle; 4] {
        self.motors
    }

    /// The BLE role.
    #[must_use]
    pub fn role(&self) -> Role {
        self.role
    }

    /// The BLE state.
    #[must_use]
    pub fn ble_state(&self) -> BleState {
        self.ble
    }

    /// The status LEDs.
    #[must_use]
    pub fn leds(&self) -> Leds {
        self.leds
    }

    /// Telemetry on or off.
    #[must_use]
    pub fn telemetry(&self) -> Switch {
        self.telemetry
    }

    /// The settings in force.
    #[must_use]
    pub fn settings(&self) -> Settings {
        self.active
    }

    /// `true` while new Peripheral-role bonds are accepted: in that role,
    /// during the first [`PAIRING_WINDOW_MS`] after the last power-on reset,
    /// at `now` (or the latest time the device was given, if later) (D25).
    /// A BLE stack asks this when a host connects and lets the host bond
    /// only if it is `true`.
    #[must_use]
    pub fn pairing_open(&self, now: Instant) -> bool {
        self.role == Role::Peripheral && now.max(self.now) < self.pairing_window_end()
    }

    /// When the pairing window of the last power-on reset closes (D25).
    #[must_use]
    pub fn pairing_window_end(&self) -> Instant {
        self.boot + Duration::from_millis(PAIRING_WINDOW_MS)
    }

    /// Whether the connected host may write Mailbox and Command now (D25):
    /// the answer a BLE stack gives a write (an ATT error "insufficient
    /// authentication" unless [`HostAccess::Granted`]). The core applies the
    /// same rule to the writes it is given.
    #[must_use]
    pub fn host_access(&self) -> HostAccess {
        let bonded = self
            .host
            .is_some_and(|h| self.active.hosts.find(h.kind, h.addr).is_some());
        if self.role == Role::Peripheral && self.ble.is_connected() && bonded {
            HostAccess::Granted
        } else {
            HostAccess::InsufficientAuthentication
        }
    }

    /// When the pending power-on reset happens, if one is pending (D10).
    #[must_use]
    pub fn reset_pending(&self) -> Option<Instant> {
        self.timers.get(Timer::Reset)
    }

    /// The counters.
    #[must_use]
    pub fn counters(&self) -> Counters {
        let mut c = self.counters;
        let s = self.uart.stats();
        c.uart_bytes = s.bytes;
        c.frames_accepted = s.frames;
        c.crc_drops = s.crc_errors;
        c.uart_timeouts = s.timeouts;
        c.bytes_skipped = s.skipped;
        c
    }

    /// Everything at once.
    #[must_use]
    pub fn snapshot(&self) -> Snapshot {
        let t = |timer| self.timers.get(timer);
        Snapshot {
            now: self.now,
            motors: self.motors,
            telemetry: self.telemetry,
            telemetry_index: self.telemetry_index,
            role: self.role,
            ble: self.ble,
            leds: self.leds,
            settings: self.active,
            stored_settings: self.stored,
            nvm_slot: self.slot,
            reset_pending: t(Timer::Reset),
            deadlines: Deadlines {
                motors: [
                    t(Timer::Motor(0)),
                    t(Timer::Motor(1)),
                    t(Timer::Motor(2)),
                    t(Timer::Motor(3)),
                ],
                reset: t(Timer::Reset),
                inter_byte: t(Timer::InterByte),
                telemetry: t(Timer::Telemetry),
                radio_retry: t(Timer::RadioRetry),
            },
            sw1: self.sw1,
            sticks: self.sticks,
            counters: self.counters(),
        }
    }

    /// Runs command `id` with parameters `mailbox` as if it had arrived on
    /// `link`, queues its response there and returns the code.
    ///
    /// This is what a UART frame or a BLE Command write does; it is public
    /// for hosts that inject commands without framing them.
    pub fn command(
        &mut self,
        now: Instant,
        link: Origin,
        id: CommandId,
        mailbox: &Mailbox,
    ) -> Option<ResponseCode> {
        self.handle_timeout(now);
        self.run_and_respond(link, id, mailbox)
    }

    // ---- outputs -------------------------------------------------------

    fn emit(&mut self, out: Output) {
        if let Err(out) = self.queue.push(out) {
            match out {
                Output::Motors(_) => self.motors_dirty = true,
                Output::Leds(_) => self.leds_dirty = true,
                _ => bump(&mut self.counters.outputs_dropped),
            }
        }
    }

    fn set_motors(&mut self, motors: [Throttle; 4]) {
        if motors != self.motors {
            self.motors = motors;
            self.emit(Output::Motors(motors));
        }
    }

    fn set_ble(&mut self, state: BleState) {
        self.ble = state;
        let leds = Leds::show(self.role, state);
        if leds != self.leds {
            self.leds = leds;
            self.emit(Output::Leds(leds));
        }
    }

    fn start_radio(&mut self) {
        self.timers.clear(Timer::RadioRetry);
        let action = match self.role {
            Role::Central => BleAction::StartScanning {
                bond: self.active.bond,
            },
            Role::Peripheral => BleAction::StartAdvertising,
        };
        self.emit(Output::Ble(action));
    }

    // ---- timers --------------------------------------------------------

    fn after(&self, base: Instant, ms: u64) -> Instant {
        let at = base + Duration::from_millis(ms);
        if at <= self.now {
            self.now + Duration::from_millis(ms)
        } else {
            at
        }
    }

    fn fire(&mut self, timer: Timer, at: Instant) {
        match timer {
            Timer::Motor(i) => {
                let mut m = self.motors;
                if let Some(slot) = m.get_mut(usize::from(i)) {
                    *slot = Throttle::ZERO;
                }
                bump(&mut self.counters.motor_timeouts);
                self.set_motors(m);
            }
            Timer::InterByte => {
                self.uart.poll_timeout(self.now.as_micros());
                self.sync_inter_byte();
            }
            Timer::Reset => {
                // A record the NVM has not made durable yet would be lost
                // by the restart: wait for the commit (D18).
                if crate::hal::Nvm::pending(self.board.nvm()) && self.now < self.reset_hold_until {
                    let again = self.now + Duration::from_millis(NVM_COMMIT_POLL_MS);
                    self.timers.arm(Timer::Reset, again);
                } else {
                    self.power_on_reset(self.reset_cause);
                }
            }
            Timer::Telemetry => self.telemetry_tick(at),
            Timer::RadioRetry => {
                if self.ble == BleState::Idle {
                    self.start_radio();
                }
            }
        }
    }

    fn sync_inter_byte(&mut self) {
        let at = self.uart.deadline_us().map(Instant::from_micros);
        self.timers.set(Timer::InterByte, at);
    }

    // ---- power-on reset (D12) -------------------------------------------

    fn power_on_reset(&mut self, cause: ResetCause) {
        if self.ble.is_connected() {
            self.emit(Output::Ble(BleAction::Disconnect));
        }
        self.emit(Output::Reset(cause));
        bump(&mut self.counters.resets);
        self.timers.clear_all();
        self.uart.clear();
        self.mailbox = [0; MAILBOX_LEN];
        self.sticks = StickReport::default();
        self.set_motors([Throttle::ZERO; 4]);
        self.telemetry = Switch::Off;
        self.telemetry_index = 0;
        self.phase = Phase::Imu;
        self.boot = self.now;
        self.host = None;

        let loaded = settings::load(self.board.nvm());
        self.active = loaded.settings;
        self.stored = loaded.settings;
        self.slot = loaded.slot;
        for (motor, gain) in Motor::ALL.into_iter().zip(self.active.gains) {
            if self.board.current().set_gain(motor, gain).is_err() {
                bump(&mut self.counters.hal_errors);
            }
        }

        self.role = match self.sw1 {
            ButtonState::Pressed => Role::Peripheral,
            ButtonState::Released => Role::Central,
        };
        self.set_ble(BleState::Idle);
        self.start_radio();
    }

    // ---- UART ----------------------------------------------------------

    fn on_uart(&mut self, bytes: &[u8]) {
        let now_us = self.now.as_micros();
        let mut rest = bytes;
        loop {
            match self.uart.feed_at(now_us, rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest: r } => {
                    self.run_and_respond(Origin::Uart, frame.command_id, &frame.mailbox);
                    rest = r;
                }
                Feed::Dropped { rest: r, .. } => rest = r,
            }
            // Nothing left: feeding no bytes would change nothing.
            if rest.is_empty() {
                break;
            }
        }
        self.sync_inter_byte();
    }

    /// Feeds UART bytes that arrived at `now` up to the end of the first
    /// frame or dropped candidate among them, and returns the bytes not
    /// fed yet. It does what [`Device::handle`] with [`Input::Uart`] of the
    /// bytes fed does; a host that takes the outputs between calls gets
    /// each response before the next frame is run (as when the bytes come
    /// one frame at a time).
    pub fn handle_uart_frame<'a>(&mut self, now: Instant, bytes: &'a [u8]) -> &'a [u8] {
        self.handle_timeout(now);
        let now_us = self.now.as_micros();
        let rest = match self.uart.feed_at(now_us, bytes) {
            Feed::Consumed => &[],
            Feed::Frame { frame, rest } => {
                self.run_and_respond(Origin::Uart, frame.command_id, &frame.mailbox);
                rest
            }
            Feed::Dropped { rest, .. } => rest,
        };
        self.sync_inter_byte();
        rest
    }

    // ---- commands --------------------------------------------------------

    fn run_and_respond(
        &mut self,
        link: Origin,
        id: CommandId,
        mailbox: &Mailbox,
    ) -> Option<ResponseCode> {
        if self.queue.free() < COMMAND_HEADROOM {
            bump(&mut self.counters.commands_dropped);
            return None;
        }
        let code = self.execute(id, mailbox);
        let c = &mut self.counters;
        bump(match code {
            ResponseCode::Success => &mut c.success,
            ResponseCode::Busy => &mut c.busy,
            ResponseCode::InvParam => &mut c.inv_param,
            ResponseCode::InvCmd => &mut c.inv_cmd,
            ResponseCode::Failure | ResponseCode::Unknown(_) => &mut c.failure,
        });
        match link {
            Origin::Uart => {
                let sensors = if self.telemetry.is_on() {
                    self.sample()
                } else {
                    SensorBlock::default()
                };
                let frame = ResponseFrame::new(id, code, sensors);
                self.emit(Output::Uart(frame.to_bytes()));
            }
            Origin::Ble => {
                let rsp = CommandResponse {
                    command_id: id,
                    code,
                };
                self.emit(Output::BleNotify(Notification::CommandResponse(rsp)));
            }
        }
        Some(code)
    }

    fn execute(&mut self, id: CommandId, mailbox: &Mailbox) -> ResponseCode {
        if !id.is_known() {
            return ResponseCode::InvCmd; // D5
        }
        // D10: during the reset window only Kill and NOP get through.
        if self.timers.get(Timer::Reset).is_some()
            && !matches!(id, CommandId::KillAll | CommandId::Nop)
        {
            return ResponseCode::Busy;
        }
        let cmd = match Command::decode(id, mailbox) {
            Ok(cmd) => cmd,
            Err(WireError::UnknownCommand(_)) => return ResponseCode::InvCmd,
            // D6: nothing has changed yet.
            Err(_) => return ResponseCode::InvParam,
        };
        // The motors first (D8); `set_motors` reports only a change.
        let mut m = self.motors;
        for ((i, slot), effect) in (0u8..).zip(&mut m).zip(motor_effect(&cmd)) {
            let Some(t) = effect.throttle() else { continue };
            // D8: a new throttle replaces a pending timeout.
            *slot = t;
            self.timers.clear(Timer::Motor(i));
            if let Some(ms) = effect.timeout() {
                let at = self.now + Duration::from_millis(u64::from(ms.get()));
                self.timers.arm(Timer::Motor(i), at);
            }
        }
        self.set_motors(m);
        match cmd {
            Command::SystemReset => {
                self.schedule_reset(ResetCause::SystemReset, self.timing.system_reset_ms);
                ResponseCode::Success
            }
            // Carried out above.
            Command::SetMotor1(_)
            | Command::SetMotor2(_)
            | Command::SetMotor3(_)
            | Command::SetMotor4(_)
            | Command::SetMotors12(_)
            | Command::SetMotors34(_)
            | Command::SetAll(_)
            | Command::SetAllFinite(_)
            | Command::KillAll
            | Command::Nop => ResponseCode::Success,
            Command::ControlTelemetry(s) => {
                self.telemetry = s;
                self.update_telemetry_schedule();
                ResponseCode::Success
            }
            Command::SetDeadZones(dz) => {
                let mut new = self.stored;
                new.dead_zones = dz;
                match self.store(new) {
                    Ok(()) => {
                        self.active.dead_zones = dz;
                        ResponseCode::Success
                    }
                    Err(()) => ResponseCode::Failure,
                }
            }
            Command::SetPeripheralState { state, .. } => {
                let mut new = self.stored;
                new.modi = state;
                self.store_and_reset(new)
            }
            Command::SetCsaGains(gains) => {
                let mut new = self.stored;
                new.gains = gains;
                self.store_and_reset(new)
            }
        }
    }

    fn schedule_reset(&mut self, cause: ResetCause, ms: u64) {
        self.reset_cause = cause;
        let at = self.now + Duration::from_millis(ms);
        self.reset_hold_until = at + Duration::from_millis(NVM_COMMIT_WAIT_MS);
        self.timers.arm(Timer::Reset, at);
    }

    fn store_and_reset(&mut self, new: Settings) -> ResponseCode {
        match self.store(new) {
            Ok(()) => {
                self.schedule_reset(ResetCause::SettingsChanged, self.timing.settings_reset_ms);
                ResponseCode::Success
            }
            Err(()) => ResponseCode::Failure,
        }
    }

    /// Writes `new` to NVM; on success it is the newest stored record.
    fn store(&mut self, new: Settings) -> Result<(), ()> {
        let result = settings::save(self.board.nvm(), self.slot, &new);
        let SlotInfo { slot, sequence } = settings::next_slot(self.slot);
        let outcome = match result {
            Ok(info) => {
                self.slot = Some(info);
                self.stored = new;
                bump(&mut self.counters.nvm_writes);
                WriteOutcome::Verified
            }
            Err(_) => {
                bump(&mut self.counters.nvm_failures);
                WriteOutcome::Failed
            }
        };
        self.emit(Output::NvmWrite(NvmWrite {
            slot,
            sequence,
            outcome,
        }));
        match outcome {
            WriteOutcome::Verified => Ok(()),
            WriteOutcome::Failed => Err(()),
        }
    }
}
