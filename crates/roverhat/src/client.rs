//! The [`Rover`] client: typed commands with request/response discipline.
//!
//! # How a command is carried out
//!
//! One command is in flight at a time. For each attempt the client
//!
//! 1. throws away whatever input is waiting (stale bytes from an earlier,
//!    timed-out exchange, or line noise) and any partial frame;
//! 2. sends the command (a 27-byte frame, or over BLE a mailbox write and a
//!    command write);
//! 3. reads until a response with the **same command id** arrives or the
//!    attempt's timeout runs out: over a serial port [`Config::timeout`],
//!    50 ms by default (about nine times the 5.73 ms a command and its
//!    response occupy a 115200-baud wire, D23); over a link that asks for
//!    it (TCP, [`Transport::adaptive_timeout`]) a timeout that follows the
//!    measured round trip ([`crate::rto`]), unless [`Config::timeout`] was
//!    set explicitly. Frames with a bad checksum are dropped (D3);
//!    valid responses to another id are stale and skipped.
//!
//! # Retries
//!
//! A command whose response does not arrive may or may not have been
//! carried out: the command may have been lost, or only its response. The
//! client therefore repeats only commands for which running twice is the
//! same as running once ([`safe_to_repeat`]): NOP, Kill All Motors, the
//! absolute throttle sets, Set All Motor Throttles (Finite) (a repeat
//! restarts the timers, so a motor may run up to one attempt timeout
//! longer), Set Stick Dead Zones and Control Telemetry.
//!
//! System Reset, Set Peripheral State and Set Motor CSA Gains are sent
//! once. Each schedules a power-on reset when it succeeds (D10). If the
//! first copy ran and only its answer was lost, a repeat lands in the reset
//! window and is answered `BUSY`; waiting that out and sending again would
//! reset the board a second time (and write its NVM twice). The client
//! cannot tell the two cases apart, so it reports
//! [`Error::NoResponse`] and leaves the decision to the caller.
//!
//! # Reset windows
//!
//! `BUSY` means the device did not take the command because a reset is
//! pending (D10). That is always safe to repeat, so the client waits out
//! the window (at most [`Config::busy_wait`], 1.2 s by default, enough for
//! the 1 s of System Reset) and sends again. When the client itself caused
//! the reset it knows when it is due; after that time it checks with NOP
//! that the device answers again, counts the reset in
//! [`LinkStats::resets_seen`](crate::LinkStats::resets_seen), and, if
//! telemetry was on, turns it back on (a reset disables it, D12).
//!
//! Over BLE a reset also ends the link (the board reboots); the next
//! command reports [`Error::LinkLost`] and the host reconnects.
//!
//! # Timing
//!
//! Deadlines are `std::time::Instant`s on the host's clock, and waits are
//! real sleeps. A link to an in-process device should run that device in
//! step with the wall clock: its `read` advances the device to the
//! deadline (or its next wake-up) and returns `Ok(0)` only once the
//! deadline has passed.
//!
//! ```
//! use roverhat::{Rover, Motor, Throttle};
//! use roverhat::testing::FakeDevice;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let device = FakeDevice::new();
//! let mut rover = Rover::new(device.transport());
//! rover.set_motor(Motor::M1, Throttle::new(50)?)?;
//! assert_eq!(device.motors(), [50, 0, 0, 0]);
//! rover.kill()?;
//! assert_eq!(device.motors(), [0; 4]);
//! assert_eq!(rover.stats().responses, 2);
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::thread;
use std::time::{Duration, Instant};

use roverhat_protocol::accumulator::{self, Feed, ResponseAccumulator};
use roverhat_protocol::ble::{self as wire, CommandResponse, Telemetry};
use roverhat_protocol::command::{
    Command, CsaGain, DeadZones, Mailbox, Motor, Peripheral, Switch, Throttle, TimedThrottle,
};
use roverhat_protocol::frame::{CommandFrame, SensorBlock};
use roverhat_protocol::{CommandId, ResponseCode};

use crate::ble::{BleLink, Characteristic};
use crate::pairer::Pairer;
use crate::reading::{Reading, Source};
use crate::rto::RtoEstimator;
use crate::stats::LinkStats;
use crate::transport::{SerialTransport, TcpTransport, Transport};
use crate::Error;

/// Timing and retry settings of a [`Rover`].
///
/// ```
/// use roverhat::Config;
/// use std::time::Duration;
///
/// let config = Config::default()
///     .timeout(Duration::from_millis(100))
///     .attempts(5);
/// assert_eq!(config.attempts, 5);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Config {
    /// How long one attempt waits for its response (default 50 ms), over
    /// links with a fixed timeout, and over every link once `adaptive` is
    /// off.
    pub timeout: Duration,
    /// Over links that ask for it (TCP), time attempts from the measured
    /// round trip instead of `timeout` (default `true`; the `timeout`
    /// setter turns it off, so an explicit timeout always holds).
    pub adaptive: bool,
    /// Attempts for commands that are safe to repeat (default 3; others
    /// get one).
    pub attempts: u32,
    /// The longest the client waits out `BUSY` answers (default 1.2 s).
    pub busy_wait: Duration,
    /// Pause between attempts while `BUSY` with no known reset time
    /// (default 25 ms).
    pub busy_poll: Duration,
    /// After a reset is due, how long the device may take to answer again
    /// (default 500 ms).
    pub boot_grace: Duration,
    /// Delay from a successful Set Peripheral State or Set Motor CSA Gains
    /// to the reset (500 ms, D10).
    pub settings_reset_delay: Duration,
    /// Delay from a successful System Reset to the reset (1 s, D10).
    pub system_reset_delay: Duration,
    /// Turn telemetry back on after a reset if it was on (default `true`).
    pub restore_telemetry: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            timeout: Duration::from_millis(50),
            adaptive: true,
            attempts: 3,
            busy_wait: Duration::from_millis(1200),
            busy_poll: Duration::from_millis(25),
            boot_grace: Duration::from_millis(500),
            settings_reset_delay: Duration::from_millis(500),
            system_reset_delay: Duration::from_millis(1000),
            restore_telemetry: true,
        }
    }
}

macro_rules! setter {
    ($(#[$doc:meta])* $name:ident: $ty:ty) => {
        $(#[$doc])*
        #[must_use]
        pub fn $name(mut self, value: $ty) -> Self {
            self.$name = value;
            self
        }
    };
}

impl Config {
    /// Sets [`Config::timeout`] and turns [`Config::adaptive`] off: the
    /// timeout given holds over every link.
    #[must_use]
    pub fn timeout(mut self, value: Duration) -> Self {
        self.timeout = value;
        self.adaptive = false;
        self
    }
    setter!(
        /// Sets [`Config::adaptive`].
        adaptive: bool
    );
    setter!(
        /// Sets [`Config::attempts`] (0 counts as 1).
        attempts: u32
    );
    setter!(
        /// Sets [`Config::busy_wait`].
        busy_wait: Duration
    );
    setter!(
        /// Sets [`Config::busy_poll`].
        busy_poll: Duration
    );
    setter!(
        /// Sets [`Config::boot_grace`].
        boot_grace: Duration
    );
    setter!(
        /// Sets [`Config::settings_reset_delay`].
        settings_reset_delay: Duration
    );
    setter!(
        /// Sets [`Config::system_reset_delay`].
        system_reset_delay: Duration
    );
    setter!(
        /// Sets [`Config::restore_telemetry`].
        restore_telemetry: bool
    );
}

/// Whether a command may be sent again after its response went missing:
/// running it twice must be the same as running it once. See the module
/// docs for the reasoning.
///
/// ```
/// use roverhat::{safe_to_repeat, CommandId};
/// assert!(safe_to_repeat(CommandId::Nop));
/// assert!(safe_to_repeat(CommandId::SetAll));
/// assert!(!safe_to_repeat(CommandId::SystemReset));
/// assert!(!safe_to_repeat(CommandId::Unknown(0x42)));
/// ```
#[must_use]
pub fn safe_to_repeat(id: CommandId) -> bool {
    match id {
        CommandId::SetMotor1
        | CommandId::SetMotor2
        | CommandId::SetMotors12
        | CommandId::KillAll
        | CommandId::SetMotor3
        | CommandId::SetMotor4
        | CommandId::SetMotors34
        | CommandId::SetAll
        | CommandId::SetAllFinite
        | CommandId::Nop
        | CommandId::SetDeadZones
        | CommandId::ControlTelemetry => true,
        // Each schedules a power-on reset when it succeeds (D10).
        CommandId::SetPeripheralState | CommandId::SystemReset | CommandId::SetCsaGains => false,
        // What an unknown command does is unknown.
        CommandId::Unknown(_) => false,
    }
}

/// A successful answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply {
    /// The command answered.
    pub command: CommandId,
    /// The response's sensor block (UART only; all zero while telemetry is
    /// off, D14). `None` over BLE, whose responses carry no sensors.
    pub reading: Option<Reading>,
    /// Round-trip time of the answered attempt.
    pub latency: Duration,
    /// How many times the command was sent.
    pub attempts: u32,
}

/// Which kind of link a [`Rover`] talks over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LinkKind {
    /// A UART byte stream (serial, TCP, in-memory).
    Stream,
    /// BLE GATT (Peripheral role).
    Ble,
}

struct Answer {
    code: ResponseCode,
    sensors: Option<SensorBlock>,
    at: Instant,
}

struct StreamLink {
    transport: Box<dyn Transport>,
    acc: ResponseAccumulator,
    seen: accumulator::Stats,
    buf: Vec<u8>,
}

impl StreamLink {
    fn sync_stats(&mut self, stats: &mut LinkStats) {
        let now = self.acc.stats();
        stats.crc_drops += now.crc_errors.saturating_sub(self.seen.crc_errors);
        stats.stale_bytes += now.skipped.saturating_sub(self.seen.skipped);
        self.seen = now;
    }

    fn attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        deadline: Instant,
        stats: &mut LinkStats,
    ) -> Result<Option<Answer>, Error> {
        let name = self.transport.describe();
        let io = |e| Error::from_io(&name, e);
        stats.stale_bytes += self.acc.pending() as u64;
        self.acc.clear();
        stats.stale_bytes += self.transport.discard_input().map_err(io)? as u64;
        self.transport
            .write_all(&CommandFrame::new(id, *mailbox).to_bytes())
            .map_err(io)?;
        loop {
            let n = self.transport.read(&mut self.buf, deadline).map_err(io)?;
            if n == 0 {
                self.sync_stats(stats);
                return Ok(None);
            }
            let at = Instant::now();
            let mut rest = self.buf.get(..n).unwrap_or(&[]);
            while !rest.is_empty() {
                match self.acc.feed(rest) {
                    Feed::Consumed => rest = &[],
                    Feed::Dropped { rest: r, .. } => rest = r,
                    Feed::Frame { frame, rest: r } => {
                        if frame.command_id == id {
                            // Whatever follows the answer is not ours.
                            stats.stale_bytes += r.len() as u64;
                            self.sync_stats(stats);
                            return Ok(Some(Answer {
                                code: frame.code,
                                sensors: Some(frame.sensors),
                                at,
                            }));
                        }
                        stats.stale_responses += 1;
                        rest = r;
                    }
                }
            }
            self.sync_stats(stats);
        }
    }
}

/// Telemetry packets kept while a command is in flight over BLE (32 s of
/// notifications at the rate of D15).
const TELEMETRY_QUEUE: usize = 64;

struct BleSide {
    link: Box<dyn BleLink>,
    /// Unsolicited Data packets taken off the link and not yet paired, with
    /// the instant each arrived.
    telemetry: VecDeque<(Telemetry, Instant)>,
    /// One pairer for the link, shared by every way of reading telemetry,
    /// so a packet 1 taken by one and its packet 2 by another still pair.
    pairer: Pairer,
}

impl BleSide {
    /// Takes one notification; returns a Command Response if it is one.
    fn take(
        &mut self,
        value: &[u8],
        ch: Characteristic,
        stats: &mut LinkStats,
    ) -> Option<CommandResponse> {
        match ch {
            Characteristic::CommandResponse => match CommandResponse::parse(value) {
                Ok(r) => Some(r),
                Err(_) => {
                    stats.crc_drops += 1;
                    None
                }
            },
            Characteristic::UnsolicitedData => {
                match Telemetry::parse(value) {
                    Ok(t) => {
                        if self.telemetry.len() == TELEMETRY_QUEUE {
                            self.telemetry.pop_front();
                            stats.telemetry_unpaired += 1;
                        }
                        self.telemetry.push_back((t, Instant::now()));
                    }
                    Err(_) => stats.crc_drops += 1,
                }
                None
            }
        }
    }

    fn attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        deadline: Instant,
        stats: &mut LinkStats,
    ) -> Result<Option<Answer>, Error> {
        // Answers to earlier attempts still queued are stale.
        while let Some(n) = self.link.recv(Instant::now())? {
            if self.take(&n.value, n.characteristic, stats).is_some() {
                stats.stale_responses += 1;
            }
        }
        self.link.write_mailbox(mailbox)?;
        self.link.write_command(wire::command_write(id))?;
        loop {
            let Some(n) = self.link.recv(deadline)? else {
                return Ok(None);
            };
            if let Some(r) = self.take(&n.value, n.characteristic, stats) {
                if r.command_id == id {
                    return Ok(Some(Answer {
                        code: r.code,
                        sensors: None,
                        at: Instant::now(),
                    }));
                }
                stats.stale_responses += 1;
            }
        }
    }
}

enum Backend {
    Stream(StreamLink),
    Ble(BleSide),
}

impl Backend {
    fn attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        deadline: Instant,
        stats: &mut LinkStats,
    ) -> Result<Option<Answer>, Error> {
        match self {
            Backend::Stream(s) => s.attempt(id, mailbox, deadline, stats),
            Backend::Ble(b) => b.attempt(id, mailbox, deadline, stats),
        }
    }

    fn describe(&self) -> String {
        match self {
            Backend::Stream(s) => s.transport.describe(),
            Backend::Ble(b) => b.link.describe(),
        }
    }
}

/// A reset the client expects or has seen announced by `BUSY`.
#[derive(Debug, Clone, Copy)]
struct PendingReset {
    /// When it happens, if the client caused it.
    due: Option<Instant>,
}

/// A client for one RoverHat over one link.
///
/// Make one with [`Rover::new`] over any [`Transport`], with
/// [`Rover::over_ble`] over a [`BleLink`], or with [`Rover::open_serial`] /
/// [`Rover::connect_tcp`]. Every command of the board has a typed method;
/// all of them block until the answer arrives or the retry policy gives up
/// (see the [module docs](crate::client)).
pub struct Rover {
    backend: Backend,
    config: Config,
    stats: LinkStats,
    reset: Option<PendingReset>,
    telemetry_wanted: bool,
    /// The round-trip estimate, over links that ask for adaptive timeouts.
    rto: Option<RtoEstimator>,
    /// Sees every attempt, answer and reading (`observe`).
    pub(crate) observer: Option<Box<dyn crate::observe::Observer>>,
}

impl std::fmt::Debug for Rover {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rover")
            .field("link", &self.backend.describe())
            .field("config", &self.config)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Rover {
    /// A client over a UART byte stream.
    #[must_use]
    pub fn new(transport: impl Transport + 'static) -> Rover {
        let rto = transport.adaptive_timeout().map(RtoEstimator::new);
        let mut rover = Rover::from_backend(Backend::Stream(StreamLink {
            transport: Box::new(transport),
            acc: ResponseAccumulator::new(),
            seen: accumulator::Stats::default(),
            buf: vec![0; 512],
        }));
        rover.rto = rto;
        rover
    }

    /// A client over a BLE link to a board in the Peripheral role.
    #[must_use]
    pub fn over_ble(link: impl BleLink + 'static) -> Rover {
        Rover::from_backend(Backend::Ble(BleSide {
            link: Box::new(link),
            telemetry: VecDeque::new(),
            pairer: Pairer::default(),
        }))
    }

    fn from_backend(backend: Backend) -> Rover {
        Rover {
            backend,
            config: Config::default(),
            stats: LinkStats::default(),
            reset: None,
            telemetry_wanted: false,
            rto: None,
            observer: None,
        }
    }

    /// Opens the serial port `path` at 115200 8N1.
    ///
    /// # Errors
    /// As [`SerialBuilder::open`](crate::transport::SerialBuilder::open).
    pub fn open_serial(path: &str) -> Result<Rover, Error> {
        Ok(Rover::new(SerialTransport::open(path)?))
    }

    /// Connects over TCP to `addr` (the simulator's `--tcp` address).
    ///
    /// # Errors
    /// [`Error::Connect`].
    pub fn connect_tcp(addr: &str) -> Result<Rover, Error> {
        Ok(Rover::new(TcpTransport::connect(addr)?))
    }

    /// The same client with `config`.
    #[must_use]
    pub fn with_config(mut self, config: Config) -> Rover {
        self.config = config;
        self
    }

    /// The settings in use.
    #[must_use]
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Changes the settings.
    pub fn set_config(&mut self, config: Config) {
        self.config = config;
    }

    /// How long the next attempt will wait for its answer: the adaptive
    /// timeout when the link asks for one and [`Config::adaptive`] is on,
    /// else [`Config::timeout`].
    #[must_use]
    pub fn attempt_timeout(&self) -> Duration {
        match &self.rto {
            Some(rto) if self.config.adaptive => rto.timeout(),
            _ => self.config.timeout,
        }
    }

    /// The round-trip estimate behind adaptive timeouts (`None` over links
    /// with a fixed timeout).
    #[must_use]
    pub fn rto(&self) -> Option<&RtoEstimator> {
        self.rto.as_ref()
    }

    /// The link statistics so far.
    #[must_use]
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Clears the link statistics.
    pub fn reset_stats(&mut self) {
        self.stats = LinkStats::default();
    }

    /// The kind of link.
    #[must_use]
    pub fn link_kind(&self) -> LinkKind {
        match self.backend {
            Backend::Stream(_) => LinkKind::Stream,
            Backend::Ble(_) => LinkKind::Ble,
        }
    }

    /// The link's description (`serial /dev/serial0 @115200`, `tcp ...`).
    #[must_use]
    pub fn link_name(&self) -> String {
        self.backend.describe()
    }

    /// Whether the client believes telemetry is on (it was last turned on
    /// through this client and no reset has been seen since).
    #[must_use]
    pub fn telemetry_wanted(&self) -> bool {
        self.telemetry_wanted
    }

    // ---- typed commands -------------------------------------------------

    /// Sets one motor's throttle (0x0003, 0x0004, 0x0010 or 0x0011).
    ///
    /// # Errors
    /// Device errors ([`Error::InvalidParam`], [`Error::Failure`], ...) or
    /// transport errors ([`Error::NoResponse`], ...).
    pub fn set_motor(&mut self, motor: Motor, throttle: Throttle) -> Result<Reply, Error> {
        self.send(match motor {
            Motor::M1 => Command::SetMotor1(throttle),
            Motor::M2 => Command::SetMotor2(throttle),
            Motor::M3 => Command::SetMotor3(throttle),
            Motor::M4 => Command::SetMotor4(throttle),
        })
    }

    /// Sets motors 1 and 2 (0x0005).
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_motors_12(&mut self, throttles: [Throttle; 2]) -> Result<Reply, Error> {
        self.send(Command::SetMotors12(throttles))
    }

    /// Sets motors 3 and 4 (0x0012).
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_motors_34(&mut self, throttles: [Throttle; 2]) -> Result<Reply, Error> {
        self.send(Command::SetMotors34(throttles))
    }

    /// Sets all four motors (0x0013).
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_all(&mut self, throttles: [Throttle; 4]) -> Result<Reply, Error> {
        self.send(Command::SetAll(throttles))
    }

    /// Sets all four motors, each with a timeout (0x0014, D8).
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_all_finite(&mut self, motors: [TimedThrottle; 4]) -> Result<Reply, Error> {
        self.send(Command::SetAllFinite(motors))
    }

    /// Stops every motor (0x0007). Works during a reset window too (D10).
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn kill(&mut self) -> Result<Reply, Error> {
        self.send(Command::KillAll)
    }

    /// Does nothing (0x0016); over UART the answer carries the sensors.
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn nop(&mut self) -> Result<Reply, Error> {
        self.send(Command::Nop)
    }

    /// Resets the board 1 s after answering (0x0015). Sent once, never
    /// repeated (see the module docs).
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn system_reset(&mut self) -> Result<Reply, Error> {
        self.send(Command::SystemReset)
    }

    /// Enables or disables a peripheral (0x000D); stored in NVM, and the
    /// board resets 500 ms after answering. Sent once.
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_peripheral(
        &mut self,
        peripheral: Peripheral,
        state: Switch,
    ) -> Result<Reply, Error> {
        self.send(Command::SetPeripheralState { peripheral, state })
    }

    /// Sets the game-controller stick dead zones (0x0017); stored in NVM.
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_dead_zones(&mut self, dead_zones: DeadZones) -> Result<Reply, Error> {
        self.send(Command::SetDeadZones(dead_zones))
    }

    /// Sets the current-sense amplifier gains (0x0018); stored in NVM, and
    /// the board resets 500 ms after answering. Sent once.
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_csa_gains(&mut self, gains: [CsaGain; 4]) -> Result<Reply, Error> {
        self.send(Command::SetCsaGains(gains))
    }

    /// Turns telemetry on or off (0x0019).
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn set_telemetry(&mut self, state: Switch) -> Result<Reply, Error> {
        self.send(Command::ControlTelemetry(state))
    }

    /// Sends NOP and returns the sensor block of its answer (UART only).
    ///
    /// # Errors
    /// [`Error::Usage`] over BLE (use [`Rover::poll_telemetry`] or
    /// [`Rover::telemetry`]); otherwise as
    /// [`Rover::nop`].
    pub fn read_sensors(&mut self) -> Result<Reading, Error> {
        if self.link_kind() == LinkKind::Ble {
            return Err(Error::Usage(String::from(
                "over BLE the sensors arrive as telemetry notifications: use Rover::poll_telemetry \
                 or Rover::telemetry",
            )));
        }
        self.nop()?
            .reading
            .ok_or_else(|| Error::Usage(String::from("the link gave a response without sensors")))
    }

    /// Sends any typed command.
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn send(&mut self, command: Command) -> Result<Reply, Error> {
        self.execute(command.id(), command.encode_mailbox())
    }

    /// Sends a command id with raw mailbox bytes, unchecked, so that any
    /// id and any parameters can be tried (the device answers `INV_CMD` or
    /// `INV_PARAM` as it sees fit). Unknown ids are sent once.
    ///
    /// # Errors
    /// As [`Rover::set_motor`].
    pub fn send_raw(&mut self, id: impl Into<CommandId>, mailbox: Mailbox) -> Result<Reply, Error> {
        self.execute(id.into(), mailbox)
    }

    // ---- the discipline ---------------------------------------------------

    fn execute(&mut self, id: CommandId, mailbox: Mailbox) -> Result<Reply, Error> {
        let max_tries = if safe_to_repeat(id) {
            self.config.attempts.max(1)
        } else {
            1
        };
        let mut busy_since: Option<Instant> = None;
        let mut attempts = 0u32;
        loop {
            self.settle_reset()?;
            let mut tries = 0u32;
            let (answer, sent) = loop {
                tries += 1;
                attempts += 1;
                if attempts > 1 {
                    self.stats.retries += 1;
                }
                self.stats.commands_sent += 1;
                let timeout = self.attempt_timeout();
                let sent = Instant::now();
                let got = self.observed_attempt(id, &mailbox, attempts, sent, timeout)?;
                match got {
                    Some(answer) => break (answer, sent),
                    None => {
                        self.stats.timeouts += 1;
                        if let Some(rto) = &mut self.rto {
                            rto.on_timeout();
                        }
                        if tries >= max_tries {
                            return Err(Error::NoResponse {
                                command: id,
                                link: self.backend.describe(),
                                attempts,
                                timeout,
                            });
                        }
                    }
                }
            };
            let latency = answer.at.saturating_duration_since(sent);
            if let Some(rto) = &mut self.rto {
                rto.on_round_trip(latency);
            }
            self.stats.responses += 1;
            self.stats.latency.record(latency);
            if answer.code == ResponseCode::Busy {
                self.stats.busy += 1;
                let now = Instant::now();
                let since = *busy_since.get_or_insert(sent);
                let waited = now.saturating_duration_since(since);
                if waited >= self.config.busy_wait {
                    return Err(Error::Busy {
                        command: id,
                        waited,
                    });
                }
                let reset = *self.reset.get_or_insert(PendingReset { due: None });
                let until = match reset.due {
                    Some(due) if due > now => due,
                    _ => now + self.config.busy_poll,
                };
                let until = until.min(since + self.config.busy_wait);
                thread::sleep(until.saturating_duration_since(now));
                continue;
            }
            // Anything but NOP and Kill answers BUSY in a reset window (D10),
            // so another answer means an announced reset is over.
            if matches!(self.reset, Some(PendingReset { due: None }))
                && !matches!(id, CommandId::Nop | CommandId::KillAll)
            {
                self.reset = None;
                self.after_reset();
            }
            return match answer.code {
                ResponseCode::Success => {
                    self.after_success(id, &mailbox, answer.at);
                    let reading = answer.sensors.map(|s| Reading {
                        at: answer.at,
                        ..Reading::new(s, Source::Uart)
                    });
                    if let Some(r) = &reading {
                        self.observe_reading(r);
                    }
                    Ok(Reply {
                        command: id,
                        reading,
                        latency,
                        attempts,
                    })
                }
                ResponseCode::InvParam => Err(Error::InvalidParam { command: id }),
                ResponseCode::InvCmd => Err(Error::InvalidCommand { command: id }),
                ResponseCode::Failure => Err(Error::Failure { command: id }),
                ResponseCode::Busy | ResponseCode::Unknown(_) => Err(Error::UnknownCode {
                    command: id,
                    code: answer.code.value(),
                }),
            };
        }
    }

    /// One attempt sent at `sent`, shown to the observer before and after.
    fn observed_attempt(
        &mut self,
        id: CommandId,
        mailbox: &Mailbox,
        attempt: u32,
        sent: Instant,
        timeout: Duration,
    ) -> Result<Option<Answer>, Error> {
        use crate::observe::{AnswerEvent, CommandEvent};
        if let Some(o) = &mut self.observer {
            o.command(&CommandEvent {
                id,
                mailbox,
                attempt,
                at: sent,
                time: std::time::SystemTime::now(),
            });
        }
        let got = self
            .backend
            .attempt(id, mailbox, sent + timeout, &mut self.stats);
        if let (Some(o), Ok(answer)) = (&mut self.observer, &got) {
            o.answer(&AnswerEvent {
                id,
                code: answer.as_ref().map(|a| a.code),
                attempt,
                latency: answer
                    .as_ref()
                    .map_or_else(|| sent.elapsed(), |a| a.at.saturating_duration_since(sent)),
                time: std::time::SystemTime::now(),
                stats: &self.stats,
            });
        }
        got
    }

    fn after_success(&mut self, id: CommandId, mailbox: &Mailbox, at: Instant) {
        let delay = match id {
            CommandId::SystemReset => Some(self.config.system_reset_delay),
            CommandId::SetPeripheralState | CommandId::SetCsaGains => {
                Some(self.config.settings_reset_delay)
            }
            CommandId::ControlTelemetry => {
                self.telemetry_wanted = mailbox.first() == Some(&1);
                None
            }
            _ => None,
        };
        if let Some(delay) = delay {
            self.reset = Some(PendingReset {
                due: Some(at + delay),
            });
        }
    }

    /// If a reset this client caused is due, waits until the device answers
    /// again, then counts it and restores telemetry.
    fn settle_reset(&mut self) -> Result<(), Error> {
        let Some(PendingReset { due: Some(due) }) = self.reset else {
            return Ok(());
        };
        if Instant::now() < due {
            return Ok(());
        }
        self.reset = None;
        let give_up = due + self.config.boot_grace;
        let mailbox = Command::Nop.encode_mailbox();
        let mut tries = 0;
        loop {
            self.stats.commands_sent += 1;
            tries += 1;
            let sent = Instant::now();
            let timeout = self.attempt_timeout();
            let got = self.observed_attempt(CommandId::Nop, &mailbox, tries, sent, timeout)?;
            if let Some(a) = got {
                self.stats.responses += 1;
                self.stats
                    .latency
                    .record(a.at.saturating_duration_since(sent));
                break;
            }
            self.stats.timeouts += 1;
            if Instant::now() >= give_up {
                break;
            }
        }
        self.after_reset();
        Ok(())
    }

    fn after_reset(&mut self) {
        self.stats.resets_seen += 1;
        // A power-on reset disables telemetry (D12).
        if self.telemetry_wanted {
            self.telemetry_wanted = false;
            if self.config.restore_telemetry {
                // Best effort: a failure shows in the statistics, and the
                // caller's own command reports the link's state.
                let _ = self.set_telemetry(Switch::On);
            }
        }
    }

    // ---- for the telemetry readers -----------------------------------------

    /// Over BLE: the next complete pair of telemetry packets (D15), paired
    /// by the link's [`Pairer`], waiting until `deadline`. Packets queued
    /// during commands come first, then what the link has received, then
    /// what arrives before the deadline. Returns the index, the combined
    /// block and when its last packet arrived; `None` over UART or when the
    /// deadline passed without a pair.
    pub(crate) fn next_ble_pair(
        &mut self,
        deadline: Instant,
    ) -> Result<Option<(u8, SensorBlock, Instant)>, Error> {
        let Backend::Ble(side) = &mut self.backend else {
            return Ok(None);
        };
        loop {
            while let Some((packet, at)) = side.telemetry.pop_front() {
                let before = side.pairer.unpaired();
                let paired = side.pairer.push(packet);
                self.stats.telemetry_unpaired += side.pairer.unpaired().saturating_sub(before);
                if let Some((index, block)) = paired {
                    return Ok(Some((index, block, at)));
                }
            }
            let Some(n) = side.link.recv(deadline)? else {
                return Ok(None);
            };
            if side
                .take(&n.value, n.characteristic, &mut self.stats)
                .is_some()
            {
                self.stats.stale_responses += 1;
            }
        }
    }

    /// Over BLE: packets the link's pairer has dropped for want of a
    /// partner (0 over UART).
    pub(crate) fn ble_unpaired(&self) -> u64 {
        match &self.backend {
            Backend::Ble(side) => side.pairer.unpaired(),
            Backend::Stream(_) => 0,
        }
    }

    pub(crate) fn stats_mut(&mut self) -> &mut LinkStats {
        &mut self.stats
    }
}
