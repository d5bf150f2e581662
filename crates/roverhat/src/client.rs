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

mod backend;
mod config;
mod discipline;

use backend::{Answer, Backend, BleSide, StreamLink};
pub use config::{safe_to_repeat, Config};
use discipline::PendingReset;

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
            acc: Box::new(ResponseAccumulator::new()),
            seen: accumulator::Stats::default(),
            buf: vec![0; 512],
            unanswered: 0,
            quiet: false,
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
