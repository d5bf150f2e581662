//! The twin: the firmware core running on the physics plant, in virtual
//! time.
//!
//! A [`Twin`] owns a firmware [`Device`] over a [`SimBoard`] (the plant and
//! the NVM) and the simulated BLE stack ([`Radio`]). It has no clock of
//! its own: the host of the twin (the serve loop, the SDK's in-process
//! transport, a test) says what time it is.
//!
//! # Stepping
//!
//! [`Twin::advance_to`] moves virtual time forward to `t_us`. On the way it
//! stops at every deadline: the firmware's timers (motor timeouts, the
//! reset, telemetry, the inter-byte timeout), the BLE stack's scheduled
//! reports. At each one the plant is first integrated up to that instant
//! with the throttles in force, then the firmware's `handle_timeout` runs,
//! then its outputs are drained and carried out. A motor output changes the
//! throttles the plant integrates with from then on. Between deadlines the
//! plant runs on its own fixed step.
//!
//! Inputs happen at a time: [`Twin::uart_input`] first advances to that
//! time, then feeds the bytes. BLE calls ([`Twin::host_connect`],
//! [`Twin::write_command`], [`Twin::controller_report`], ...) act at the
//! twin's current time, so advance first.
//!
//! # What comes out
//!
//! - UART bytes (39-byte response frames) queue up for
//!   [`Twin::take_uart_output`].
//! - Notifications for a Peripheral-role host queue up for
//!   [`Twin::take_notifications`]; without a connected host they are lost.
//! - [`Twin::view`] is a read-only picture for hosts: pose, throttles,
//!   currents, LEDs, role, BLE state, telemetry, settings, counters.
//! - With a trace configured, every event worth seeing goes to the
//!   [`TraceWriter`]: frames received (id, or why
//!   dropped: an observer accumulator sees the same bytes at the same times
//!   as the firmware's), responses, motor changes, resets, LED changes, NVM
//!   writes, BLE link changes and notifications, stick reports; the serve
//!   loop adds link faults and hosts coming and going.
//!
//! # Determinism
//!
//! Nothing in the twin reads the wall clock or an unseeded random source.
//! The same [`TwinConfig`] (and seed) with the same inputs at the same
//! virtual times gives the same outputs and a byte-identical trace.
//!
//! ```
//! use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
//! use roverhat_protocol::command::{Command, Throttle};
//! use roverhat_protocol::ResponseCode;
//! use roverhat_sim::twin::{Twin, TwinConfig};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut twin = Twin::new(TwinConfig::default().with_seed(7))?;
//! let frame = CommandFrame::from(Command::SetAll([Throttle::new(60)?; 4])).to_bytes();
//! twin.uart_input(1_000, &frame);
//! let answer = ResponseFrame::parse(&twin.take_uart_output())?;
//! assert_eq!(answer.code, ResponseCode::Success);
//!
//! twin.advance_to(2_000_000); // two seconds of driving
//! let view = twin.view();
//! assert_eq!(view.throttles, [60; 4]);
//! assert!(view.pose.x_m > 1.6); // it started in the middle, facing +x
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::io::{self, Write};

use roverhat_firmware::settings::{self, Settings, NVM_MIN_CAPACITY};
use roverhat_firmware::{
    BleEvent, BleState, ButtonState, Color, Counters, Device, Input, Instant, Leds, Notification,
    Output, ResetCause, Role, Snapshot, StickReport, WriteOutcome,
};
use roverhat_protocol::accumulator::{CommandAccumulator, Feed};
use roverhat_protocol::ble::Telemetry;
use roverhat_protocol::command::Switch;
use roverhat_protocol::frame::ResponseFrame;

use crate::ble::{BleApiError, BleNotification, Characteristic, LinkPeer, Radio};
use crate::board::SimBoard;
use crate::link::fault::FaultEvent;
use crate::nvm::{self, MemNvm, Nvm, NvmError};
use crate::physics::{Plant, PlantConfig, PlantError, Pose};
#[cfg(feature = "serve")]
use crate::trace;
use crate::trace::{TraceEvent, TraceWriter};

mod ble;
mod config;
mod inspect;
mod pose;

pub use config::TwinConfig;
pub use pose::POSE_PERIOD_US;

/// A trace sink the twin can own (a file, standard output, a buffer).
pub type Trace = TraceWriter<Box<dyn Write + Send>>;

/// Why a twin could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TwinError {
    /// The plant configuration was refused.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The NVM could not be opened.
    #[error(transparent)]
    Nvm(#[from] NvmError),
    /// The NVM is too small for the settings store.
    #[error("the NVM holds {capacity} bytes; the settings store needs at least {needed}")]
    NvmTooSmall {
        /// Its size.
        capacity: usize,
        /// The least the firmware needs.
        needed: usize,
    },
    /// The trace file could not be created.
    #[error("trace file {path}: {source}")]
    Trace {
        /// The path given.
        path: String,
        /// What the system said.
        #[source]
        source: io::Error,
    },
}

/// A read-only picture of the twin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwinView {
    /// Virtual time, µs.
    pub t_us: u64,
    /// Where the rover is.
    pub pose: Pose,
    /// Forward speed, m/s.
    pub speed_mps: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub yaw_rate_rps: f64,
    /// Whether the rover is against a wall.
    pub at_wall: bool,
    /// The throttles the firmware applies, motors 1..=4, percent.
    pub throttles: [i8; 4],
    /// The true winding currents, amperes, signed with the drive.
    pub currents_a: [f64; 4],
    /// True distance from the TOF sensor to the wall ahead, metres.
    pub tof_distance_m: f64,
    /// The status LEDs RGB1..=RGB4.
    pub leds: Leds,
    /// The BLE role.
    pub role: Role,
    /// The BLE state.
    pub ble: BleState,
    /// Telemetry on or off.
    pub telemetry: Switch,
    /// The settings in force.
    pub settings: Settings,
    /// Whether a Peripheral-role host is connected over BLE.
    pub host_connected: bool,
    /// Whether the virtual game controller is connected.
    pub controller_connected: bool,
    /// The firmware's counters.
    pub counters: Counters,
}

/// The digital twin. See the [module docs](self).
pub struct Twin {
    dev: Device<SimBoard>,
    now: u64,
    throttles: [i8; 4],
    leds: Leds,
    observer: CommandAccumulator,
    radio: Radio,
    uart_out: Vec<u8>,
    notifications: VecDeque<BleNotification>,
    trace: Option<Trace>,
    trace_error: Option<io::Error>,
    seed: u64,
    /// BLE events come from a real host stack (`rover sim --hci`), not
    /// from the in-process model: no virtual host pairs, notifications are
    /// kept whenever the core sends them.
    external_ble: bool,
    /// Pose events in the trace ([`Twin::trace_pose_every`]).
    pose_trace: Option<pose::PoseTrace>,
}

impl std::fmt::Debug for Twin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Twin")
            .field("now_us", &self.now)
            .field("throttles", &self.throttles)
            .field("role", &self.dev.role())
            .field("ble", &self.dev.ble_state())
            .field("trace", &self.trace.is_some())
            .finish_non_exhaustive()
    }
}

/// Most notifications kept for a host that does not collect them.
pub const MAX_NOTIFICATIONS: usize = 1024;

/// Most UART output bytes kept for a host that does not collect them.
pub const MAX_UART_OUTPUT: usize = 64 * 1024;

fn color_name(c: Color) -> &'static str {
    match c {
        Color::Off => "off",
        Color::Blue => "blue",
        Color::Green => "green",
        Color::Cyan => "cyan",
    }
}

fn cause_name(c: ResetCause) -> &'static str {
    match c {
        ResetCause::PowerOn => "power_on",
        ResetCause::External => "external",
        ResetCause::SystemReset => "system_reset",
        ResetCause::SettingsChanged => "settings_changed",
    }
}

fn peer_role(p: LinkPeer) -> Role {
    match p {
        LinkPeer::Host(_) => Role::Peripheral,
        LinkPeer::Controller => Role::Central,
    }
}

impl Default for Twin {
    /// A twin from [`TwinConfig::default`].
    fn default() -> Self {
        // The default configuration is valid (see the tests); building it
        // cannot fail.
        #[allow(clippy::expect_used)]
        Twin::new(TwinConfig::default()).expect("the default twin configuration is valid")
    }
}

impl Twin {
    /// Powers the twin on at virtual time 0: the plant at its start pose,
    /// the firmware through its power-on reset (settings from the NVM, role
    /// from SW1), the radio asked to scan or advertise.
    ///
    /// # Errors
    /// [`TwinError::Plant`] for a bad plant configuration,
    /// [`TwinError::NvmTooSmall`] for an NVM below the store's minimum.
    pub fn new(config: TwinConfig) -> Result<Twin, TwinError> {
        let TwinConfig {
            plant,
            nvm,
            sw1,
            trace,
        } = config;
        let capacity = nvm.capacity();
        if capacity < NVM_MIN_CAPACITY {
            return Err(TwinError::NvmTooSmall {
                capacity,
                needed: NVM_MIN_CAPACITY,
            });
        }
        let seed = plant.seed;
        let plant = Plant::new(plant)?;
        let board = SimBoard::new(plant, nvm);
        let dev = Device::new(board, Instant::ZERO, sw1);
        let mut twin = Twin {
            dev,
            now: 0,
            throttles: [0; 4],
            leds: Leds::default(),
            observer: CommandAccumulator::new(),
            radio: Radio::new(),
            uart_out: Vec::new(),
            notifications: VecDeque::new(),
            trace,
            trace_error: None,
            seed,
            external_ble: false,
            pose_trace: None,
        };
        twin.trace_event(
            0,
            &TraceEvent::Start {
                seed,
                endpoint: None,
            },
        );
        twin.drain();
        Ok(twin)
    }

    // ---- time ------------------------------------------------------------

    /// The current virtual time, µs.
    #[must_use]
    pub fn now(&self) -> u64 {
        self.now
    }

    /// The seed of the twin's random streams.
    #[must_use]
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// When the twin next has something to do on its own (a firmware timer,
    /// a BLE stack report, the inter-byte timeout); `None` when nothing is
    /// pending and only an input can change anything.
    #[must_use]
    pub fn next_deadline(&self) -> Option<u64> {
        [
            self.dev.poll_timeout().map(Instant::as_micros),
            self.observer.deadline_us(),
            self.radio.next_deadline(),
        ]
        .into_iter()
        .flatten()
        .min()
    }

    /// Runs plant and firmware together up to virtual time `t_us` (a time
    /// in the past does nothing). See the [module docs](self).
    pub fn advance_to(&mut self, t_us: u64) {
        let target = t_us.max(self.now);
        let mut last = None;
        let mut same = 0u32;
        while let Some(at) = self.next_deadline().filter(|&at| at <= target) {
            let at = at.max(self.now);
            // Every firing clears or moves its deadline; this only guards
            // against a deadline that would not move.
            if last == Some(at) {
                same += 1;
                if same > 64 {
                    break;
                }
            } else {
                last = Some(at);
                same = 0;
            }
            self.move_to(at);
            self.fire(at);
        }
        self.move_to(target);
    }

    fn move_to(&mut self, t_us: u64) {
        if self.pose_trace.is_some() {
            self.move_sampling_pose(t_us);
            return;
        }
        self.dev.board_mut().plant.advance_to(t_us, self.throttles);
        self.now = self.now.max(t_us);
    }

    fn fire(&mut self, at: u64) {
        if self.observer.deadline_us().is_some_and(|d| d <= at) {
            if let Some(reason) = self.observer.poll_timeout(at) {
                self.trace_event(
                    at,
                    &TraceEvent::FrameDropped {
                        reason: reason.into(),
                    },
                );
            }
        }
        if self.dev.poll_timeout().is_some_and(|d| d.as_micros() <= at) {
            self.dev.handle_timeout(Instant::from_micros(at));
            self.drain();
        }
        while let Some((t, what)) = self.radio.pop_due(at) {
            if let Some(event) = self.radio.fire(t, what) {
                self.deliver(event);
            }
        }
    }

    /// Hands a BLE stack event to the firmware now, tracing it.
    fn deliver(&mut self, event: BleEvent<'_>) {
        let role = self.dev.role();
        let state = match event {
            BleEvent::ScanStarted => Some("scanning"),
            BleEvent::AdvertisingStarted => Some("advertising"),
            BleEvent::Connected => Some("connected"),
            BleEvent::Disconnected => Some("disconnected"),
            BleEvent::BondStored(_) => Some("bonded"),
            BleEvent::EncryptionUp | BleEvent::HostEncrypted(_) => Some("encrypted"),
            _ => None,
        };
        if let Some(state) = state {
            self.trace_event(
                self.now,
                &TraceEvent::Ble {
                    role,
                    state: state.into(),
                },
            );
        }
        if matches!(event, BleEvent::Connected) && self.dev.role() == Role::Peripheral {
            self.notifications.clear();
        }
        self.dev
            .handle(Instant::from_micros(self.now), Input::Ble(event));
        self.drain();
        if matches!(event, BleEvent::Connected)
            && self.dev.role() == Role::Peripheral
            && !self.external_ble
        {
            self.pair_virtual_host();
        }
    }

    /// The in-process host pairs as a phone does (D25): it bonds if it has
    /// no bond and the pairing window is open, then encrypts the link.
    fn pair_virtual_host(&mut self) {
        let host = crate::ble::VIRTUAL_HOST;
        let now = Instant::from_micros(self.now);
        let bonded = self
            .dev
            .settings()
            .hosts
            .find(host.kind, host.peer)
            .is_some();
        if !bonded && self.dev.pairing_open(now) {
            self.deliver(BleEvent::BondStored(host));
        }
        self.deliver(BleEvent::HostEncrypted(roverhat_firmware::PeerAddress {
            kind: host.kind,
            addr: host.peer,
        }));
    }

    /// The firmware's outputs, carried out.
    fn drain(&mut self) {
        while let Some(out) = self.dev.poll_output() {
            let now = self.now;
            match out {
                Output::Uart(bytes) => {
                    // Parsed for the trace alone: not without one.
                    if let Some(r) = self
                        .tracing()
                        .then(|| ResponseFrame::parse(&bytes).ok())
                        .flatten()
                    {
                        self.trace_event(
                            now,
                            &TraceEvent::Response {
                                command_id: r.command_id.value(),
                                code: r.code.value(),
                            },
                        );
                    }
                    let over = (self.uart_out.len() + bytes.len()).saturating_sub(MAX_UART_OUTPUT);
                    if over > 0 {
                        self.uart_out.drain(..over.min(self.uart_out.len()));
                    }
                    if self.uart_out.capacity() == 0 {
                        // Taken by `take_uart_output`: a buffer of the
                        // frame's size at once, not grown to it.
                        self.uart_out = bytes.to_vec();
                    } else {
                        self.uart_out.extend_from_slice(&bytes);
                    }
                }
                Output::BleNotify(n) => self.notify(n),
                Output::Ble(action) => {
                    let peer = self.radio.link();
                    if self.radio.on_action(now, action) {
                        self.link_dropped(peer);
                    }
                }
                Output::Motors(m) => {
                    self.throttles = m.map(|t| t.get());
                    self.trace_event(
                        now,
                        &TraceEvent::Motors {
                            throttle: self.throttles,
                        },
                    );
                }
                Output::Leds(l) => {
                    for (i, (new, old)) in l.0.iter().zip(self.leds.0).enumerate() {
                        if *new != old {
                            self.trace_event(
                                now,
                                &TraceEvent::Led {
                                    led: u8::try_from(i + 1).unwrap_or(u8::MAX),
                                    color: color_name(*new).into(),
                                },
                            );
                        }
                    }
                    self.leds = l;
                }
                Output::NvmWrite(w) => self.trace_event(
                    now,
                    &TraceEvent::NvmWrite {
                        offset: usize::from(w.slot) * settings::SLOT_LEN,
                        len: settings::RECORD_LEN,
                        sequence: Some(w.sequence),
                        verified: Some(w.outcome == WriteOutcome::Verified),
                    },
                ),
                Output::Reset(cause) => {
                    self.trace_event(
                        now,
                        &TraceEvent::Reset {
                            cause: cause_name(cause).into(),
                        },
                    );
                    self.observer.clear();
                    let peer = self.radio.link();
                    if self.radio.reset() {
                        self.link_dropped(peer);
                    }
                }
            }
        }
    }

    /// The stack dropped a link: trace it, and tell the firmware if it
    /// still has the link (it does not after its own reset).
    fn link_dropped(&mut self, peer: Option<LinkPeer>) {
        let role = peer.map_or(self.dev.role(), peer_role);
        self.trace_event(
            self.now,
            &TraceEvent::Ble {
                role,
                state: "disconnected".into(),
            },
        );
        if self.dev.ble_state().is_connected() {
            self.dev.handle(
                Instant::from_micros(self.now),
                Input::Ble(BleEvent::Disconnected),
            );
        }
    }

    fn notify(&mut self, n: Notification) {
        let (event, characteristic) = match n {
            Notification::CommandResponse(r) => (
                TraceEvent::BleResponse {
                    command_id: r.command_id.value(),
                    code: r.code.value(),
                },
                Characteristic::CommandResponse,
            ),
            Notification::Telemetry(t) => (
                TraceEvent::Telemetry {
                    packet_id: t.packet_id(),
                    index: match t {
                        Telemetry::Imu { index, .. } | Telemetry::Currents { index, .. } => index,
                    },
                },
                Characteristic::UnsolicitedData,
            ),
        };
        self.trace_event(self.now, &event);
        if !self.external_ble && !matches!(self.radio.link(), Some(LinkPeer::Host(_))) {
            return;
        }
        let (bytes, len) = n.to_bytes();
        if self.notifications.len() >= MAX_NOTIFICATIONS {
            self.notifications.pop_front();
        }
        self.notifications.push_back(BleNotification {
            t_us: self.now,
            characteristic,
            value: bytes.get(..len).unwrap_or(&bytes).to_vec(),
        });
    }

    // ---- UART ------------------------------------------------------------

    /// Bytes from the host arrive on the UART at virtual time `t_us` (a
    /// time before [`Twin::now`] counts as now). Advances to `t_us` first.
    pub fn uart_input(&mut self, t_us: u64, bytes: &[u8]) {
        self.advance_to(t_us);
        let now = self.now;
        let at = Instant::from_micros(now);
        let mut rest = bytes;
        if !self.tracing() {
            // No trace to write the frames to: the firmware splits the
            // bytes at frame boundaries itself, as the observer would.
            while !rest.is_empty() {
                rest = self.dev.handle_uart_frame(at, rest);
                self.drain();
            }
            return;
        }
        while !rest.is_empty() {
            // The observer sees the bytes as the firmware will; each piece
            // up to a frame boundary goes in on its own so the trace puts
            // each frame before its response.
            let (event, after) = match self.observer.feed_at(now, rest) {
                Feed::Consumed => (None, &[][..]),
                Feed::Frame { frame, rest: r } => (
                    Some(TraceEvent::Frame {
                        command_id: frame.command_id.value(),
                    }),
                    r,
                ),
                Feed::Dropped { reason, rest: r } => (
                    Some(TraceEvent::FrameDropped {
                        reason: reason.into(),
                    }),
                    r,
                ),
            };
            let used = rest.len() - after.len();
            let piece = rest.get(..used).unwrap_or_default();
            if let Some(e) = event {
                self.trace_event(now, &e);
            }
            if !piece.is_empty() {
                self.dev.handle(at, Input::Uart(piece));
                self.drain();
            }
            rest = after;
        }
    }

    /// Takes the bytes the device sent on the UART so far.
    pub fn take_uart_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.uart_out)
    }

    /// Moves the bytes the device sent on the UART so far to the end of
    /// `out`. Unlike [`Twin::take_uart_output`] both buffers keep their
    /// room, so a host that calls it every command allocates nothing once
    /// they have grown.
    pub fn drain_uart_output(&mut self, out: &mut Vec<u8>) {
        out.append(&mut self.uart_out);
    }

    /// Bytes waiting in the UART output.
    #[must_use]
    pub fn uart_output_len(&self) -> usize {
        self.uart_out.len()
    }

    // ---- the board -------------------------------------------------------

    /// Sets SW1's level; it picks the role at the next power-on reset.
    pub fn set_sw1(&mut self, level: ButtonState) {
        self.dev
            .handle(Instant::from_micros(self.now), Input::Sw1(level));
        self.drain();
    }

    /// An external power-on reset now (the reset pin): settings reload
    /// from the NVM, SW1 picks the role, any BLE link drops (D12).
    pub fn reset(&mut self) {
        self.dev.reset(Instant::from_micros(self.now));
        self.drain();
    }

    /// Gives the firmware other reset and telemetry delays from now on
    /// (tests that cannot wait out the board's; see
    /// [`Device::set_timing`]).
    pub fn set_firmware_timing(&mut self, timing: roverhat_firmware::Timing) {
        self.dev.set_timing(timing);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_firmware::Color::{Blue, Cyan, Green, Off};
    use roverhat_protocol::command::{Command, Throttle};
    use roverhat_protocol::frame::CommandFrame;
    use roverhat_protocol::ResponseCode;

    #[test]
    fn default_twin_boots_central_and_scans() {
        let mut t = Twin::default();
        assert_eq!(t.view().leds.0, [Blue, Off, Off, Off]);
        t.advance_to(10_000);
        let v = t.view();
        assert_eq!(v.ble, BleState::Scanning);
        assert_eq!(v.leds.0, [Blue, Blue, Off, Off]);
        assert_eq!(t.next_deadline(), None);
    }

    #[test]
    fn peripheral_boot() {
        let mut t = Twin::new(TwinConfig::default().with_role(Role::Peripheral)).unwrap();
        t.advance_to(10_000);
        assert_eq!(t.view().leds.0, [Green, Green, Off, Off]);
        assert!(t.controller_connect().is_err());
        t.host_connect().unwrap();
        t.advance_to(30_000);
        assert!(t.host_connected());
        assert_eq!(t.view().leds.0, [Green, Green, Green, Off]);
    }

    #[test]
    fn commands_drive_the_plant() {
        let mut t = Twin::default();
        let f = CommandFrame::from(Command::SetMotor1(Throttle::new(100).unwrap())).to_bytes();
        // Split anywhere: the response comes once the frame is whole.
        t.uart_input(100, &f[..10]);
        assert!(t.take_uart_output().is_empty());
        t.uart_input(200, &f[10..]);
        let r = ResponseFrame::parse(&t.take_uart_output()).unwrap();
        assert_eq!(r.code, ResponseCode::Success);
        t.advance_to(500_000);
        let v = t.view();
        assert_eq!(v.throttles, [100, 0, 0, 0]);
        assert!(v.currents_a[0] > 0.05, "{:?}", v.currents_a);
        assert!(v.currents_a[1].abs() < 0.01, "{:?}", v.currents_a);
    }

    #[test]
    fn controller_leds_in_order() {
        let mut t = Twin::default();
        t.controller_connect().unwrap();
        let mut seen = vec![t.view().leds];
        for ms in 1..400 {
            t.advance_to(ms * 1000);
            let l = t.view().leds;
            if seen.last() != Some(&l) {
                seen.push(l);
            }
        }
        let want = [
            [Blue, Off, Off, Off],
            [Blue, Blue, Off, Off],
            [Blue, Blue, Blue, Off],
            [Blue, Blue, Blue, Cyan],
            [Blue, Blue, Blue, Blue],
        ];
        assert_eq!(seen.iter().map(|l| l.0).collect::<Vec<_>>(), want);
    }

    #[test]
    fn tiny_nvm_refused() {
        let cfg = TwinConfig::default().with_nvm(Nvm::Memory(MemNvm::new(16)));
        assert!(matches!(
            Twin::new(cfg),
            Err(TwinError::NvmTooSmall { capacity: 16, .. })
        ));
    }
}
