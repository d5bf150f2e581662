//! The firmware core under a script of arbitrary events.
//!
//! The input is decoded with [`arbitrary`] into a list of [`Op`]s: UART
//! chunks (raw bytes, or a frame built with a valid checksum around
//! arbitrary content), every BLE event the core takes (mailbox and command
//! writes with arbitrary bytes, game-controller reports, connect and
//! disconnect, bond stored, encryption up, radio started and stopped), SW1,
//! external resets, time steps (forward, to the next deadline, or a stale
//! timestamp), and failure modes of the stub board's NVM and sensors.
//!
//! # Input layout
//!
//! One op after another until the input ends, each a tag byte (taken
//! modulo the number of ops) and its fields, so a seed can be written by
//! hand (see [`Op::encode`]):
//!
//! | tag | op | fields |
//! |---|---|---|
//! | 0 | `Uart` | length byte `n`, then `n` bytes |
//! | 1 | `UartFrame` | command id (2 bytes LE), length byte `n` (at most 20), `n` mailbox bytes |
//! | 2 | `MailboxWrite` | length byte `n`, then `n` bytes |
//! | 3 | `CommandWrite` | length byte `n`, then `n` bytes |
//! | 4 | `Controller` | lx, ly, rx, ry (2 bytes LE each) |
//! | 5..=11 | `Connected`, `Disconnected`, `BondStored` (6 + 16 bytes), `EncryptionUp`, `ScanStarted`, `AdvertisingStarted`, `RadioStopped` | |
//! | 12 | `Sw1` | one byte, odd is pressed |
//! | 13 | `Advance` | µs, 4 bytes LE |
//! | 14 | `ToDeadline` | |
//! | 15 | `Reset` | |
//! | 16 | `NvmMode` | one byte (see [`NvmMode`]) |
//! | 17 | `Stale` | µs, 2 bytes LE: later inputs carry a timestamp this much in the past |
//! | 18 | `Sensors` | one byte, odd makes every sensor read fail |
//! | 19 | `HostEncrypted` | one byte `i`: the link is encrypted with the key of host bond `i` modulo (bonds + 1); the last index, a host the board holds no bond with |
//!
//! Missing bytes at the end read as zero.
//!
//! # Invariants checked after every op
//!
//! - Nothing panics.
//! - Every throttle in an `Output::Motors` and in `Device::motors` is
//!   within -100..=100, and the last `Output::Motors` equals
//!   `Device::motors` after each drain (the board drives what the core
//!   believes).
//! - UART responses: a protocol `CommandAccumulator` observes the same
//!   UART bytes at the same (effective) times as the core. Every response
//!   frame parses, comes out of a UART op only, and answers a frame the
//!   observer accepted, in order; frames without a response are exactly the
//!   ones the core counted as dropped for a full queue. The core's own
//!   counts of accepted frames and checksum drops equal the observer's.
//! - BLE Command Response notifications come only out of a Command write,
//!   at most one, carrying the written command id.
//! - D25: a Mailbox or Command write acts only when the core granted the
//!   host access before it (encrypted link, bonded host); a refused write
//!   changes neither the motors nor the answers and is counted in
//!   `ble_refused`. A Peripheral-role bond outside the pairing window
//!   leaves the host bonds as they were. At most four host bonds are kept.
//!   A telemetry notification goes out only while access is granted.
//! - After a BLE link loss (`Disconnected` while connected) and after a
//!   power-on reset (`Output::Reset`), every motor is at zero.
//! - Time: the core's `now` is the latest time given, never earlier; after
//!   an op every armed deadline lies after `now` (nothing due is left
//!   unhandled), and `poll_timeout` is their minimum.

use std::collections::VecDeque;

use arbitrary::{Arbitrary, Result, Unstructured};
use roverhat_firmware::hal::{self, ErrorKind, ImuSample, Nvm, Parts, RamNvm};
use roverhat_firmware::{
    AddressKind, BleEvent, Bond, ButtonState, Counters, Device, HostAccess, Input, Instant,
    Notification, Output, PeerAddress,
};
use roverhat_protocol::accumulator::{CommandAccumulator, Feed};
use roverhat_protocol::ble::parse_command_write;
use roverhat_protocol::command::{CsaGain, Motor, MAILBOX_LEN};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
use roverhat_protocol::CommandId;

/// How the stub board's NVM misbehaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NvmMode {
    /// Works.
    Ok,
    /// Every write call returns an error.
    FailWrites,
    /// Writes report success but change nothing (the read-back differs).
    LoseWrites,
    /// Every read call returns an error.
    FailReads,
    /// Writes land with the lowest bit of their first byte flipped.
    FlipBit,
}

impl NvmMode {
    fn from_byte(b: u8) -> NvmMode {
        match b % 5 {
            0 => NvmMode::Ok,
            1 => NvmMode::FailWrites,
            2 => NvmMode::LoseWrites,
            3 => NvmMode::FailReads,
            _ => NvmMode::FlipBit,
        }
    }

    fn to_byte(self) -> u8 {
        match self {
            NvmMode::Ok => 0,
            NvmMode::FailWrites => 1,
            NvmMode::LoseWrites => 2,
            NvmMode::FailReads => 3,
            NvmMode::FlipBit => 4,
        }
    }
}

/// One step of a script.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Op {
    /// Raw UART bytes.
    Uart(Vec<u8>),
    /// A checksum-valid command frame with this id and mailbox prefix.
    UartFrame(u16, Vec<u8>),
    /// A GATT Mailbox write.
    MailboxWrite(Vec<u8>),
    /// A GATT Command write.
    CommandWrite(Vec<u8>),
    /// A game-controller report.
    Controller([i16; 4]),
    /// The BLE link came up.
    Connected,
    /// The BLE link went down.
    Disconnected,
    /// Bonding finished.
    BondStored(Bond),
    /// The link is encrypted.
    EncryptionUp,
    /// Scanning began.
    ScanStarted,
    /// Advertising began.
    AdvertisingStarted,
    /// Scanning or advertising ended.
    RadioStopped,
    /// SW1's level.
    Sw1(bool),
    /// Time moves forward by this many µs.
    Advance(u32),
    /// Time moves to the core's next deadline.
    ToDeadline,
    /// An external power-on reset.
    Reset,
    /// The NVM's behaviour from now on.
    NvmMode(NvmMode),
    /// Later inputs carry a timestamp this many µs in the past.
    Stale(u16),
    /// Sensors fail (true) or work.
    SensorsFail(bool),
    /// The link is encrypted with the key of host bond `i` (modulo the
    /// bonds + 1; the last index is an unknown host).
    HostEncrypted(u8),
}

const OP_COUNT: u8 = 20;

fn chunk<'a>(u: &mut Unstructured<'a>) -> Result<&'a [u8]> {
    let n = usize::from(u8::arbitrary(u)?).min(u.len());
    u.bytes(n)
}

fn le_u16(u: &mut Unstructured<'_>) -> Result<u16> {
    Ok(u16::from_le_bytes([u8::arbitrary(u)?, u8::arbitrary(u)?]))
}

impl<'a> Arbitrary<'a> for Op {
    fn arbitrary(u: &mut Unstructured<'a>) -> Result<Op> {
        let tag = u8::arbitrary(u)? % OP_COUNT;
        Ok(match tag {
            0 => Op::Uart(chunk(u)?.to_vec()),
            1 => {
                let id = le_u16(u)?;
                let n = usize::from(u8::arbitrary(u)?).min(MAILBOX_LEN).min(u.len());
                Op::UartFrame(id, u.bytes(n)?.to_vec())
            }
            2 => Op::MailboxWrite(chunk(u)?.to_vec()),
            3 => Op::CommandWrite(chunk(u)?.to_vec()),
            4 => {
                let mut s = [0i16; 4];
                for v in &mut s {
                    *v = le_u16(u)? as i16;
                }
                Op::Controller(s)
            }
            5 => Op::Connected,
            6 => Op::Disconnected,
            7 => {
                let mut peer = [0u8; 6];
                let mut key = [0u8; 16];
                for b in peer.iter_mut().chain(key.iter_mut()) {
                    *b = u8::arbitrary(u)?;
                }
                Op::BondStored(Bond::new(peer, key))
            }
            8 => Op::EncryptionUp,
            9 => Op::ScanStarted,
            10 => Op::AdvertisingStarted,
            11 => Op::RadioStopped,
            12 => Op::Sw1(u8::arbitrary(u)? & 1 == 1),
            13 => {
                let b = [
                    u8::arbitrary(u)?,
                    u8::arbitrary(u)?,
                    u8::arbitrary(u)?,
                    u8::arbitrary(u)?,
                ];
                Op::Advance(u32::from_le_bytes(b))
            }
            14 => Op::ToDeadline,
            15 => Op::Reset,
            16 => Op::NvmMode(NvmMode::from_byte(u8::arbitrary(u)?)),
            17 => Op::Stale(le_u16(u)?),
            18 => Op::SensorsFail(u8::arbitrary(u)? & 1 == 1),
            _ => Op::HostEncrypted(u8::arbitrary(u)?),
        })
    }
}

fn push_chunk(out: &mut Vec<u8>, bytes: &[u8]) {
    let n = bytes.len().min(255);
    out.push(n as u8);
    out.extend_from_slice(&bytes[..n]);
}

impl Op {
    /// Appends this op's encoding in the input layout of the module docs
    /// (chunks longer than 255 bytes are cut).
    pub fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Op::Uart(b) => {
                out.push(0);
                push_chunk(out, b);
            }
            Op::UartFrame(id, mb) => {
                out.push(1);
                out.extend_from_slice(&id.to_le_bytes());
                let n = mb.len().min(MAILBOX_LEN);
                out.push(n as u8);
                out.extend_from_slice(&mb[..n]);
            }
            Op::MailboxWrite(b) => {
                out.push(2);
                push_chunk(out, b);
            }
            Op::CommandWrite(b) => {
                out.push(3);
                push_chunk(out, b);
            }
            Op::Controller(s) => {
                out.push(4);
                for v in s {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            Op::Connected => out.push(5),
            Op::Disconnected => out.push(6),
            Op::BondStored(b) => {
                out.push(7);
                out.extend_from_slice(&b.peer);
                out.extend_from_slice(&b.key);
            }
            Op::EncryptionUp => out.push(8),
            Op::ScanStarted => out.push(9),
            Op::AdvertisingStarted => out.push(10),
            Op::RadioStopped => out.push(11),
            Op::Sw1(p) => out.extend_from_slice(&[12, u8::from(*p)]),
            Op::Advance(us) => {
                out.push(13);
                out.extend_from_slice(&us.to_le_bytes());
            }
            Op::ToDeadline => out.push(14),
            Op::Reset => out.push(15),
            Op::NvmMode(m) => out.extend_from_slice(&[16, m.to_byte()]),
            Op::Stale(us) => {
                out.push(17);
                out.extend_from_slice(&us.to_le_bytes());
            }
            Op::SensorsFail(f) => out.extend_from_slice(&[18, u8::from(*f)]),
            Op::HostEncrypted(i) => out.extend_from_slice(&[19, *i]),
        }
    }
}

/// A whole script: ops until the input ends.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Script(pub Vec<Op>);

impl<'a> Arbitrary<'a> for Script {
    fn arbitrary(u: &mut Unstructured<'a>) -> Result<Script> {
        let mut ops = Vec::new();
        while !u.is_empty() {
            ops.push(Op::arbitrary(u)?);
        }
        Ok(Script(ops))
    }

    fn arbitrary_take_rest(mut u: Unstructured<'a>) -> Result<Script> {
        Script::arbitrary(&mut u)
    }
}

impl Script {
    /// Decodes `data` (never fails: missing bytes read as zero).
    #[must_use]
    pub fn decode(data: &[u8]) -> Script {
        Script::arbitrary_take_rest(Unstructured::new(data)).unwrap_or(Script(Vec::new()))
    }

    /// The input bytes that decode to this script.
    #[must_use]
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for op in &self.0 {
            op.encode(&mut out);
        }
        out
    }
}

// ---- the stub board -------------------------------------------------------

/// Sensors that read fixed values, or fail on demand.
#[derive(Debug, Default)]
pub struct Stub {
    fail: bool,
}

impl hal::ErrorType for Stub {
    type Error = ErrorKind;
}

impl hal::Imu for Stub {
    fn read(&mut self) -> core::result::Result<ImuSample, ErrorKind> {
        if self.fail {
            return Err(ErrorKind::Bus);
        }
        Ok(ImuSample {
            accel: [12, -34, 4096],
            gyro: [-1, 2, i16::MIN],
        })
    }
}

impl hal::Tof for Stub {
    fn read_mm(&mut self) -> core::result::Result<u16, ErrorKind> {
        if self.fail {
            return Err(ErrorKind::NotReady);
        }
        Ok(1234)
    }
}

impl hal::CurrentSense for Stub {
    fn set_gain(&mut self, _: Motor, _: CsaGain) -> core::result::Result<(), ErrorKind> {
        if self.fail {
            return Err(ErrorKind::Bus);
        }
        Ok(())
    }

    fn read_code(&mut self, motor: Motor) -> core::result::Result<u16, ErrorKind> {
        if self.fail {
            return Err(ErrorKind::Bus);
        }
        // Out of the 12-bit range on motor 4 on purpose.
        Ok([0, 2048, 4095, u16::MAX][motor.index()])
    }
}

/// RAM NVM with a failure mode.
#[derive(Debug)]
pub struct FlakyNvm {
    ram: RamNvm<{ roverhat_firmware::settings::NVM_MIN_CAPACITY }>,
    mode: NvmMode,
}

impl hal::ErrorType for FlakyNvm {
    type Error = ErrorKind;
}

impl Nvm for FlakyNvm {
    fn capacity(&self) -> usize {
        self.ram.capacity()
    }

    fn read(&mut self, offset: usize, buf: &mut [u8]) -> core::result::Result<(), ErrorKind> {
        if self.mode == NvmMode::FailReads {
            return Err(ErrorKind::Bus);
        }
        self.ram.read(offset, buf)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> core::result::Result<(), ErrorKind> {
        match self.mode {
            NvmMode::FailWrites => Err(ErrorKind::Bus),
            NvmMode::LoseWrites => Ok(()),
            NvmMode::FlipBit => {
                let mut d = data.to_vec();
                if let Some(b) = d.first_mut() {
                    *b ^= 1;
                }
                self.ram.write(offset, &d)
            }
            NvmMode::Ok | NvmMode::FailReads => self.ram.write(offset, data),
        }
    }
}

/// The board the core runs on here.
pub type StubBoard = Parts<Stub, Stub, Stub, FlakyNvm>;

// ---- the run --------------------------------------------------------------

struct Harness {
    dev: Device<StubBoard>,
    /// The latest time given to the core (the core's own clock).
    now: u64,
    /// How far in the past inputs are stamped.
    stale: u64,
    observer: CommandAccumulator,
    /// Frames the observer accepted that were not answered yet.
    unanswered: VecDeque<CommandId>,
    /// What the board drives, from the `Motors` outputs.
    applied: [i8; 4],
    dropped_before: u32,
    /// Host access just before the latest input: what a telemetry
    /// notification emitted ahead of a reset in the same drain was sent
    /// under (a catch-up over several deadlines can fire telemetry, then
    /// the reset that ends the link).
    access_before: HostAccess,
}

/// What one drain of the outputs held.
#[derive(Default)]
struct Drained {
    uart: Vec<ResponseFrame>,
    ble_responses: Vec<CommandId>,
    reset: bool,
}

impl Harness {
    fn new() -> Harness {
        let board = Parts {
            imu: Stub::default(),
            tof: Stub::default(),
            current: Stub::default(),
            nvm: FlakyNvm {
                ram: RamNvm::new(),
                mode: NvmMode::Ok,
            },
        };
        let mut h = Harness {
            dev: Device::new(board, Instant::ZERO, ButtonState::Released),
            now: 0,
            stale: 0,
            observer: CommandAccumulator::new(),
            unanswered: VecDeque::new(),
            applied: [0; 4],
            dropped_before: 0,
            access_before: HostAccess::InsufficientAuthentication,
        };
        let d = h.drain();
        assert!(d.reset, "power-on gives Output::Reset");
        assert!(d.uart.is_empty());
        h.check_time();
        h
    }

    /// The timestamp of the next input.
    fn stamp(&self) -> Instant {
        Instant::from_micros(self.now.saturating_sub(self.stale))
    }

    fn drain(&mut self) -> Drained {
        let mut d = Drained::default();
        // Telemetry notifications seen before any reset in this drain.
        let mut ahead = 0u32;
        while let Some(out) = self.dev.poll_output() {
            match out {
                Output::Uart(bytes) => {
                    let r = ResponseFrame::parse(&bytes).expect("a response frame parses");
                    d.uart.push(r);
                }
                Output::BleNotify(Notification::CommandResponse(r)) => {
                    d.ble_responses.push(r.command_id)
                }
                Output::BleNotify(Notification::Telemetry(_)) => {
                    if d.reset {
                        assert_eq!(
                            self.dev.host_access(),
                            HostAccess::Granted,
                            "telemetry after a reset to a host without access (D25)"
                        );
                    } else {
                        ahead += 1;
                    }
                }
                Output::Motors(m) => {
                    for t in m {
                        assert!((-100..=100).contains(&t.get()), "throttle {}", t.get());
                    }
                    self.applied = m.map(|t| t.get());
                }
                Output::Reset(_) => {
                    d.reset = true;
                    // The core forgets a partial frame at a reset; so does
                    // the observer.
                    self.observer.clear();
                }
                Output::Leds(_) | Output::NvmWrite(_) | Output::Ble(_) => {}
            }
        }
        if ahead > 0 {
            // Ahead of a reset, a notification went out under the access
            // held before the input; without a reset, under the one now.
            let access = if d.reset {
                self.access_before
            } else {
                self.dev.host_access()
            };
            assert_eq!(
                access,
                HostAccess::Granted,
                "telemetry to a host without access (D25)"
            );
        }
        assert_eq!(
            self.applied,
            self.dev.motors().map(|t| t.get()),
            "the board drives what the core believes"
        );
        for t in self.dev.motors() {
            assert!((-100..=100).contains(&t.get()));
        }
        if d.reset {
            assert_eq!(self.applied, [0; 4], "motors run after a power-on reset");
        }
        d
    }

    /// Handles deadlines due now and drains, checking what comes out.
    fn timeouts(&mut self) {
        self.access_before = self.dev.host_access();
        self.dev.handle_timeout(self.stamp());
        let d = self.drain();
        assert!(d.uart.is_empty(), "a UART response without a frame");
        assert!(d.ble_responses.is_empty(), "a BLE response without a write");
        self.check_time();
    }

    fn check_time(&self) {
        let snap = self.dev.snapshot();
        assert_eq!(snap.now.as_micros(), self.now, "the core's clock");
        let dl = snap.deadlines;
        let armed: Vec<Instant> = dl
            .motors
            .iter()
            .chain([&dl.reset, &dl.inter_byte, &dl.telemetry, &dl.radio_retry])
            .flatten()
            .copied()
            .collect();
        for at in &armed {
            assert!(at.as_micros() > self.now, "a deadline left in the past");
        }
        assert_eq!(self.dev.poll_timeout(), armed.iter().min().copied());
    }

    fn uart(&mut self, bytes: &[u8]) {
        // Deadlines first (a reset may clear a partial frame), so the
        // observer sees the same state as the core's accumulator.
        self.timeouts();
        let now_us = self.now;
        let mut rest = bytes;
        loop {
            match self.observer.feed_at(now_us, rest) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest: r } => {
                    self.unanswered.push_back(frame.command_id);
                    rest = r;
                }
                Feed::Dropped { rest: r, .. } => rest = r,
            }
        }
        self.access_before = self.dev.host_access();
        self.dev.handle(self.stamp(), Input::Uart(bytes));
        let d = self.drain();
        assert!(d.ble_responses.is_empty());
        assert!(!d.reset, "a UART frame reset the board at once");
        let mut skipped = 0u32;
        for r in &d.uart {
            loop {
                let id = self
                    .unanswered
                    .pop_front()
                    .expect("a UART response for a frame that was never accepted");
                if id == r.command_id {
                    break;
                }
                skipped += 1;
            }
        }
        skipped += u32::try_from(self.unanswered.len()).unwrap_or(u32::MAX);
        self.unanswered.clear();
        let c = self.dev.counters();
        assert_eq!(
            skipped,
            c.commands_dropped - self.dropped_before,
            "frames without a response are the dropped ones"
        );
        self.dropped_before = c.commands_dropped;
        let s = self.observer.stats();
        assert_eq!(c.frames_accepted, s.frames, "core and observer frames");
        assert_eq!(c.crc_drops, s.crc_errors, "core and observer CRC drops");
    }

    fn ble(&mut self, event: BleEvent<'_>) {
        self.timeouts();
        let was_connected = self.dev.ble_state().is_connected();
        let dropped = self.dev.counters().commands_dropped;
        let before = self.dev.counters();
        let access = self.dev.host_access();
        let hosts = self.dev.settings().hosts;
        let window = self.dev.pairing_open(self.stamp());
        let motors = self.applied;
        self.access_before = self.dev.host_access();
        self.dev.handle(self.stamp(), Input::Ble(event));
        let d = self.drain();
        let after = self.dev.counters();
        assert!(
            self.dev.settings().hosts.len() <= 4,
            "more than four host bonds"
        );
        let peripheral = self.dev.role() == roverhat_firmware::Role::Peripheral;
        if matches!(event, BleEvent::MailboxWrite(_) | BleEvent::CommandWrite(_))
            && peripheral
            && was_connected
            && access != HostAccess::Granted
        {
            assert!(d.ble_responses.is_empty(), "a refused write answered (D25)");
            assert_eq!(self.applied, motors, "a refused write moved a motor (D25)");
            assert_eq!(after.ble_refused, before.ble_refused + 1);
        }
        if matches!(event, BleEvent::BondStored(_)) && peripheral && !window {
            assert_eq!(
                self.dev.settings().hosts,
                hosts,
                "a bond outside the window (D25)"
            );
        }
        assert!(d.uart.is_empty(), "a UART response to a BLE event");
        match event {
            BleEvent::CommandWrite(bytes) => {
                assert!(d.ble_responses.len() <= 1);
                if let Some(id) = d.ble_responses.first() {
                    assert_eq!(Ok(*id), parse_command_write(bytes));
                } else {
                    // Not answered: ignored (wrong role, no link, bad
                    // length) or dropped for a full queue.
                    let c = self.dev.counters();
                    let answered_nothing = parse_command_write(bytes).is_err()
                        || !was_connected
                        || access != HostAccess::Granted
                        || c.commands_dropped > dropped
                        || self.dev.role() == roverhat_firmware::Role::Central;
                    assert!(answered_nothing, "a BLE command went unanswered");
                }
            }
            _ => assert!(d.ble_responses.is_empty(), "a BLE response without a write"),
        }
        self.dropped_before = self.dev.counters().commands_dropped;
        if matches!(event, BleEvent::Disconnected) && was_connected {
            assert_eq!(self.applied, [0; 4], "motors run after a link loss (D21)");
            assert!(self
                .dev
                .snapshot()
                .deadlines
                .motors
                .iter()
                .all(Option::is_none));
        }
        self.check_time();
    }

    fn advance(&mut self, to: u64) {
        self.now = self.now.max(to);
        self.timeouts();
    }

    fn step(&mut self, op: &Op) {
        match op {
            Op::Uart(b) => self.uart(b),
            Op::UartFrame(id, mb) => {
                let mut mailbox = [0u8; MAILBOX_LEN];
                for (d, s) in mailbox.iter_mut().zip(mb) {
                    *d = *s;
                }
                let f = CommandFrame::new(CommandId::from(*id), mailbox).to_bytes();
                self.uart(&f);
            }
            Op::MailboxWrite(b) => self.ble(BleEvent::MailboxWrite(b)),
            Op::CommandWrite(b) => self.ble(BleEvent::CommandWrite(b)),
            Op::Controller([lx, ly, rx, ry]) => {
                self.ble(BleEvent::Controller(roverhat_firmware::StickReport {
                    lx: *lx,
                    ly: *ly,
                    rx: *rx,
                    ry: *ry,
                }))
            }
            Op::Connected => self.ble(BleEvent::Connected),
            Op::Disconnected => self.ble(BleEvent::Disconnected),
            Op::BondStored(b) => self.ble(BleEvent::BondStored(*b)),
            Op::EncryptionUp => self.ble(BleEvent::EncryptionUp),
            Op::ScanStarted => self.ble(BleEvent::ScanStarted),
            Op::AdvertisingStarted => self.ble(BleEvent::AdvertisingStarted),
            Op::RadioStopped => self.ble(BleEvent::RadioStopped),
            Op::Sw1(pressed) => {
                self.timeouts();
                let level = if *pressed {
                    ButtonState::Pressed
                } else {
                    ButtonState::Released
                };
                self.access_before = self.dev.host_access();
                self.dev.handle(self.stamp(), Input::Sw1(level));
                let d = self.drain();
                assert!(d.uart.is_empty() && d.ble_responses.is_empty() && !d.reset);
                self.check_time();
            }
            Op::Advance(us) => {
                self.stale = 0;
                self.advance(self.now.saturating_add(u64::from(*us)));
            }
            Op::ToDeadline => {
                self.stale = 0;
                if let Some(at) = self.dev.poll_timeout() {
                    self.advance(at.as_micros());
                }
            }
            Op::Reset => {
                self.timeouts();
                self.access_before = self.dev.host_access();
                self.dev.reset(self.stamp());
                let d = self.drain();
                assert!(d.reset);
                assert!(d.uart.is_empty() && d.ble_responses.is_empty());
                self.check_time();
            }
            Op::NvmMode(m) => self.dev.board_mut().nvm.mode = *m,
            Op::Stale(us) => self.stale = u64::from(*us),
            Op::HostEncrypted(i) => {
                let hosts = self.dev.settings().hosts;
                let n = hosts.len() + 1;
                let peer = match hosts.iter().nth(usize::from(*i) % n) {
                    Some(b) => PeerAddress {
                        kind: b.kind,
                        addr: b.peer,
                    },
                    None => PeerAddress {
                        kind: AddressKind::Random,
                        addr: [0xEE, 0, 0, 0, 0, 0xC0],
                    },
                };
                self.ble(BleEvent::HostEncrypted(peer));
            }
            Op::SensorsFail(f) => {
                let b = self.dev.board_mut();
                b.imu.fail = *f;
                b.tof.fail = *f;
                b.current.fail = *f;
            }
        }
    }
}

/// Runs one fuzz input; panics when an invariant of the module docs fails.
/// Returns the core's counters at the end.
pub fn run(data: &[u8]) -> Counters {
    let script = Script::decode(data);
    let mut h = Harness::new();
    for op in &script.0 {
        h.step(op);
    }
    h.dev.counters()
}

/// The six example frames of the guide's "UART Interface Debug" section.
pub const GUIDE_FRAMES: [[u8; 27]; 6] = [
    // 0x0005: motor 1 50 %, motor 2 -100 %.
    [
        0xEF, 0xBE, 0xAD, 0xDE, 0x05, 0x00, 0x32, 0x9C, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0, 0, 0xAB,
    ],
    // 0x0013: all motors 100 %.
    [
        0xEF, 0xBE, 0xAD, 0xDE, 0x13, 0x00, 0x64, 0x64, 0x64, 0x64, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0, 0, 0, 0, 0x13,
    ],
    // 0x0007: kill all motors.
    [
        0xEF, 0xBE, 0xAD, 0xDE, 0x07, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0x07,
    ],
    // 0x0003: motor 1 100 %.
    [
        0xEF, 0xBE, 0xAD, 0xDE, 0x03, 0x00, 0x64, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0, 0x67,
    ],
    // 0x0014: motor 1 unchanged, 2 at 100 % for 5 s, 3 at 50 % forever,
    // 4 at -25 % for 10 s.
    [
        0xEF, 0xBE, 0xAD, 0xDE, 0x14, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0x64, 0x88, 0x13, 0x00,
        0x00, 0x32, 0x00, 0x00, 0x00, 0x00, 0xE7, 0x10, 0x27, 0x00, 0x00, 0x09,
    ],
    // 0x0015: system reset.
    [
        0xEF, 0xBE, 0xAD, 0xDE, 0x15, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0x15,
    ],
];

fn guide(id: u8) -> Vec<u8> {
    GUIDE_FRAMES
        .iter()
        .find(|f| f[4] == id)
        .map(|f| f.to_vec())
        .unwrap_or_default()
}

/// The committed seeds of `fuzz/seeds/firmware_core/`: name and script.
#[must_use]
pub fn seeds() -> Vec<(&'static str, Script)> {
    use Op::*;
    let ms = |n: u32| Advance(n * 1000);
    let mut all_guide = Vec::new();
    for f in GUIDE_FRAMES {
        all_guide.push(Uart(f.to_vec()));
        all_guide.push(ms(2));
    }
    all_guide.extend([ToDeadline, ToDeadline, ToDeadline, ms(6000), ToDeadline]);

    let g5 = guide(0x05);
    let mut split = Vec::new();
    for c in g5.chunks(5) {
        split.push(Uart(c.to_vec()));
        split.push(ms(1));
    }
    // A partial frame that times out (D4), then the frame whole.
    split.extend([Uart(g5[..13].to_vec()), ms(10), Uart(g5.clone())]);

    let mut garbage = vec![0x00, 0xEF, 0xBE, 0xAD, 0xDE, 1, 2, 3, 4, 5];
    garbage.extend(guide(0x03));
    garbage.extend([0xEF, 0xBE]);
    garbage.extend(guide(0x07));
    let mut corrupted = guide(0x13);
    corrupted[8] ^= 0x01;

    let g3 = guide(0x03);
    vec![
        ("guide_frames", Script(all_guide)),
        ("guide_split_and_timeout", Script(split)),
        (
            "garbage_and_bad_crc",
            Script(vec![Uart(garbage), ms(1), Uart(corrupted), ms(1)]),
        ),
        (
            "central_drive_and_link_loss",
            Script(vec![
                ms(5),
                ScanStarted,
                ms(40),
                Connected,
                BondStored(Bond::new([2, 0x5E, 0x1F, 0xC0, 0xDE, 1], [0x42; 16])),
                EncryptionUp,
                Controller([0, 16384, 0, -32768]),
                ms(10),
                Uart(guide(0x14)),
                ms(10),
                Controller([0, 20, 0, 21]),
                Controller([0, 32767, 0, 32767]),
                Disconnected,
                ms(5),
                ScanStarted,
                ToDeadline,
            ]),
        ),
        (
            "peripheral_gatt",
            Script(vec![
                Sw1(true),
                Reset,
                Sw1(false),
                ms(5),
                AdvertisingStarted,
                ms(15),
                Connected,
                // Refused before pairing (D25), then bonded and encrypted.
                MailboxWrite(vec![0x32, 0x9C]),
                CommandWrite(vec![0x05, 0x00]),
                BondStored(Bond::new([0x11, 0x22, 0x33, 0x44, 0x55, 0xC6], [0x3C; 16])),
                HostEncrypted(0),
                MailboxWrite(vec![0x32, 0x9C]),
                CommandWrite(vec![0x05, 0x00]),
                MailboxWrite(vec![1]),
                CommandWrite(vec![0x19, 0x00]),
                Uart(guide(0x13)),
                ms(1100),
                CommandWrite(vec![0x42]),
                MailboxWrite(vec![0; 21]),
                Disconnected,
                ms(1000),
            ]),
        ),
        (
            "peripheral_pairing_window",
            Script(vec![
                Sw1(true),
                Reset,
                ms(5),
                AdvertisingStarted,
                Connected,
                BondStored(Bond::new([1, 2, 3, 4, 5, 6], [1; 16])),
                HostEncrypted(0),
                CommandWrite(vec![0x03, 0x00]),
                Disconnected,
                // The window closes 60 s after the reset: a new host's bond
                // is refused, the known host still commands (D25).
                Advance(60_000_000),
                Connected,
                BondStored(Bond::new([9, 9, 9, 9, 9, 9], [9; 16])),
                HostEncrypted(1),
                CommandWrite(vec![0x03, 0x00]),
                HostEncrypted(0),
                CommandWrite(vec![0x03, 0x00]),
                Disconnected,
            ]),
        ),
        (
            "nvm_failures",
            Script(vec![
                NvmMode(self::NvmMode::FailWrites),
                UartFrame(0x0017, vec![100, 0, 200, 0, 44, 1, 144, 1]),
                NvmMode(self::NvmMode::Ok),
                UartFrame(0x0017, vec![1, 0, 2, 0, 3, 0, 4, 0]),
                NvmMode(self::NvmMode::FlipBit),
                UartFrame(0x0018, vec![0, 1, 2, 3]),
                NvmMode(self::NvmMode::LoseWrites),
                UartFrame(0x000D, vec![0, 1]),
                NvmMode(self::NvmMode::Ok),
                UartFrame(0x0018, vec![0, 1, 2, 3]),
                ms(600),
                NvmMode(self::NvmMode::FailReads),
                Reset,
                NvmMode(self::NvmMode::Ok),
                Reset,
            ]),
        ),
        (
            "reset_window_and_telemetry",
            Script(vec![
                UartFrame(0x0019, vec![1]),
                SensorsFail(true),
                UartFrame(0x0016, vec![]),
                SensorsFail(false),
                UartFrame(0x000D, vec![0, 1]),
                Uart(guide(0x13)),
                Uart(guide(0x07)),
                UartFrame(0x0016, vec![]),
                UartFrame(0x0042, vec![]),
                ms(600),
                UartFrame(0x0016, vec![]),
            ]),
        ),
        (
            // Telemetry to a bonded host, then a CSA gain change: one late
            // step fires telemetry notifications and the reset that ends
            // the link; the notifications went out before the reset.
            "telemetry_then_reset_in_one_catch_up",
            Script(vec![
                Sw1(true),
                Reset,
                Sw1(false),
                Connected,
                BondStored(Bond::new([0x11, 0x22, 0x33, 0x44, 0x55, 0xC6], [0x3C; 16])),
                HostEncrypted(0),
                MailboxWrite(vec![1]),
                CommandWrite(vec![0x19, 0x00]),
                ms(900),
                UartFrame(0x0018, vec![2, 0]),
                Advance(15_000_000),
            ]),
        ),
        (
            "stale_time",
            Script(vec![
                ms(50),
                Stale(40_000),
                Uart(g3[..10].to_vec()),
                Uart(g3[10..].to_vec()),
                Advance(1),
                Stale(u16::MAX),
                Uart(guide(0x14)),
                ToDeadline,
            ]),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_decode_round_trip() {
        let s = Script(vec![
            Op::Uart(vec![1, 2, 3]),
            Op::UartFrame(0x0013, vec![100; 4]),
            Op::Controller([1, -1, i16::MAX, i16::MIN]),
            Op::Advance(123_456),
            Op::NvmMode(NvmMode::FlipBit),
            Op::Stale(999),
            Op::Sw1(true),
            Op::SensorsFail(true),
        ]);
        assert_eq!(Script::decode(&s.encode()), s);
    }

    #[test]
    fn guide_frames_are_valid() {
        for f in GUIDE_FRAMES {
            assert!(CommandFrame::parse(&f).is_ok());
        }
    }

    /// The committed seeds are the encodings of [`seeds`] and pass; with
    /// `ROVERHAT_WRITE_SEEDS=1` they are written first.
    #[test]
    fn seeds_match_and_pass() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("seeds/firmware_core");
        let write = std::env::var_os("ROVERHAT_WRITE_SEEDS").is_some();
        if write {
            std::fs::create_dir_all(&dir).unwrap();
        }
        for (name, script) in seeds() {
            let bytes = script.encode();
            assert_eq!(Script::decode(&bytes), script, "{name}");
            let path = dir.join(name);
            if write {
                std::fs::write(&path, &bytes).unwrap();
            }
            assert_eq!(std::fs::read(&path).unwrap(), bytes, "{name} is stale");
            let c = run(&bytes);
            assert!(c.success > 0, "{name}: {c:?}");
        }
    }
}
