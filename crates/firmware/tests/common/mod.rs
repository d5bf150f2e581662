//! A test board with scripted sensors and an NVM that can fail or lose power,
//! and a bench that drives a device on a virtual clock.
#![allow(dead_code)]

use roverhat_firmware::hal::{self, CurrentSense, ErrorKind, ImuSample, Nvm, RamNvm, ADC_MID};
use roverhat_firmware::{
    AddressKind, BleEvent, Bond, ButtonState, Device, Input, Instant, Output, PeerAddress,
    Security, Snapshot,
};
use roverhat_protocol::ble::{CommandResponse, Telemetry};
use roverhat_protocol::command::{Command, CsaGain, Mailbox, Motor, Throttle};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
use roverhat_protocol::{CommandId, ResponseCode};

pub const NVM_LEN: usize = 1024;

#[derive(Debug, Default)]
pub struct FakeImu {
    pub sample: ImuSample,
    pub fail: bool,
    pub reads: u32,
}

impl hal::ErrorType for FakeImu {
    type Error = ErrorKind;
}

impl hal::Imu for FakeImu {
    fn read(&mut self) -> Result<ImuSample, ErrorKind> {
        self.reads += 1;
        if self.fail {
            Err(ErrorKind::Bus)
        } else {
            Ok(self.sample)
        }
    }
}

#[derive(Debug, Default)]
pub struct FakeTof {
    pub mm: u16,
    pub reads: u32,
}

impl hal::ErrorType for FakeTof {
    type Error = ErrorKind;
}

impl hal::Tof for FakeTof {
    fn read_mm(&mut self) -> Result<u16, ErrorKind> {
        self.reads += 1;
        Ok(self.mm)
    }
}

#[derive(Debug)]
pub struct FakeCsa {
    pub codes: [u16; 4],
    pub gains: [Option<CsaGain>; 4],
    pub gain_sets: u32,
}

impl Default for FakeCsa {
    fn default() -> Self {
        FakeCsa {
            codes: [ADC_MID; 4],
            gains: [None; 4],
            gain_sets: 0,
        }
    }
}

impl hal::ErrorType for FakeCsa {
    type Error = ErrorKind;
}

impl CurrentSense for FakeCsa {
    fn set_gain(&mut self, motor: Motor, gain: CsaGain) -> Result<(), ErrorKind> {
        self.gains[motor.index()] = Some(gain);
        self.gain_sets += 1;
        Ok(())
    }

    fn read_code(&mut self, motor: Motor) -> Result<u16, ErrorKind> {
        Ok(self.codes[motor.index()])
    }
}

/// How the test NVM misbehaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NvmFault {
    /// Works.
    #[default]
    None,
    /// Power is lost after this many write calls: later calls return Ok but
    /// change nothing (the device does not live to see the difference).
    PowerCutAfter(usize),
    /// Every write call fails.
    WriteError,
    /// Writes succeed but flip a bit of what they store.
    Corrupting,
}

#[derive(Debug)]
pub struct TestNvm {
    pub mem: RamNvm<NVM_LEN>,
    pub fault: NvmFault,
    pub writes: usize,
    pub max_chunk: usize,
}

impl TestNvm {
    pub fn new(mem: RamNvm<NVM_LEN>) -> Self {
        TestNvm {
            mem,
            fault: NvmFault::None,
            writes: 0,
            max_chunk: 0,
        }
    }
}

impl hal::ErrorType for TestNvm {
    type Error = ErrorKind;
}

impl Nvm for TestNvm {
    fn capacity(&self) -> usize {
        NVM_LEN
    }

    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), ErrorKind> {
        self.mem.read(offset, buf)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), ErrorKind> {
        self.writes += 1;
        self.max_chunk = self.max_chunk.max(data.len());
        match self.fault {
            NvmFault::None => self.mem.write(offset, data),
            NvmFault::PowerCutAfter(k) if self.writes > k => Ok(()),
            NvmFault::PowerCutAfter(_) => self.mem.write(offset, data),
            NvmFault::WriteError => Err(ErrorKind::Bus),
            NvmFault::Corrupting => {
                let mut d = data.to_vec();
                d[0] ^= 0x10;
                self.mem.write(offset, &d)
            }
        }
    }
}

pub type TestBoard = hal::Parts<FakeImu, FakeTof, FakeCsa, TestNvm>;

pub fn board(mem: RamNvm<NVM_LEN>) -> TestBoard {
    hal::Parts {
        imu: FakeImu::default(),
        tof: FakeTof::default(),
        current: FakeCsa::default(),
        nvm: TestNvm::new(mem),
    }
}

pub fn t(p: i64) -> Throttle {
    Throttle::new(p).unwrap()
}

pub fn throttles(m: [Throttle; 4]) -> [i8; 4] {
    m.map(Throttle::get)
}

pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|t| u8::from_str_radix(t.trim_start_matches("0x"), 16).unwrap())
        .collect()
}

/// The host of the Peripheral-role tests: a phone with a random static
/// address.
pub const HOST: Bond = Bond {
    peer: [0x11, 0x22, 0x33, 0x44, 0x55, 0xC6],
    kind: AddressKind::Random,
    key: [0x3C; 16],
    irk: Some([0x1B; 16]),
    security: Security::Encrypted,
};

/// A device on a virtual clock, with every output recorded.
pub struct Bench {
    pub dev: Device<TestBoard>,
    pub now: Instant,
    pub log: Vec<(Instant, Output)>,
    pub taken: usize,
}

impl Bench {
    pub fn new() -> Bench {
        Bench::boot(RamNvm::new(), ButtonState::Released)
    }

    pub fn peripheral() -> Bench {
        Bench::boot(RamNvm::new(), ButtonState::Pressed)
    }

    pub fn boot(mem: RamNvm<NVM_LEN>, sw1: ButtonState) -> Bench {
        let dev = Device::new(board(mem), Instant::ZERO, sw1);
        let mut b = Bench {
            dev,
            now: Instant::ZERO,
            log: Vec::new(),
            taken: 0,
        };
        b.drain();
        b
    }

    pub fn snap(&self) -> Snapshot {
        self.dev.snapshot()
    }

    pub fn motors(&self) -> [i8; 4] {
        throttles(self.dev.motors())
    }

    fn drain(&mut self) {
        while let Some(o) = self.dev.poll_output() {
            self.log.push((self.now, o));
        }
    }

    /// Outputs since the last call.
    pub fn take(&mut self) -> Vec<Output> {
        let out = self.log[self.taken..].iter().map(|(_, o)| *o).collect();
        self.taken = self.log.len();
        out
    }

    /// Runs the clock to `ms`, waking at every deadline on the way.
    pub fn run_to_ms(&mut self, ms: u64) {
        self.run_to(Instant::from_millis(ms));
    }

    pub fn run_to(&mut self, target: Instant) {
        while let Some(at) = self.dev.poll_timeout() {
            if at > target {
                break;
            }
            self.now = self.now.max(at);
            self.dev.handle_timeout(self.now);
            self.drain();
        }
        self.now = self.now.max(target);
    }

    pub fn run_for_ms(&mut self, ms: u64) {
        let to = self.now.saturating_add_micros(ms * 1000);
        self.run_to(to);
    }

    pub fn input(&mut self, input: Input<'_>) {
        self.dev.handle(self.now, input);
        self.drain();
    }

    pub fn ble(&mut self, e: BleEvent<'_>) {
        self.input(Input::Ble(e));
    }

    /// Sends UART bytes; returns the response frames they produced.
    pub fn uart(&mut self, bytes: &[u8]) -> Vec<ResponseFrame> {
        let from = self.log.len();
        self.input(Input::Uart(bytes));
        self.log[from..]
            .iter()
            .filter_map(|(_, o)| match o {
                Output::Uart(b) => Some(ResponseFrame::parse(b).unwrap()),
                _ => None,
            })
            .collect()
    }

    pub fn uart_raw(&mut self, id: u16, mailbox: Mailbox) -> ResponseCode {
        let frame = CommandFrame::new(CommandId::from(id), mailbox).to_bytes();
        let rsp = self.uart(&frame);
        assert_eq!(rsp.len(), 1, "one response per frame");
        assert_eq!(rsp[0].command_id.value(), id);
        rsp[0].code
    }

    pub fn cmd(&mut self, cmd: Command) -> ResponseCode {
        self.uart_full(cmd).code
    }

    pub fn uart_full(&mut self, cmd: Command) -> ResponseFrame {
        let rsp = self.uart(&CommandFrame::from(cmd).to_bytes());
        assert_eq!(rsp.len(), 1, "one response per frame");
        rsp[0]
    }

    /// Writes the mailbox and the command id over GATT; returns the
    /// Command Response notifications.
    pub fn gatt(&mut self, cmd: Command) -> Vec<CommandResponse> {
        let mb = cmd.encode_mailbox();
        self.ble(BleEvent::MailboxWrite(&mb));
        let from = self.log.len();
        let id = cmd.id().value().to_le_bytes();
        self.ble(BleEvent::CommandWrite(&id));
        self.notifications_from(from)
    }

    pub fn notifications_from(&self, from: usize) -> Vec<CommandResponse> {
        self.log[from..]
            .iter()
            .filter_map(|(_, o)| match o {
                Output::BleNotify(roverhat_firmware::Notification::CommandResponse(r)) => Some(*r),
                _ => None,
            })
            .collect()
    }

    pub fn telemetry_log(&self) -> Vec<(Instant, Telemetry)> {
        self.log
            .iter()
            .filter_map(|(at, o)| match o {
                Output::BleNotify(roverhat_firmware::Notification::Telemetry(p)) => Some((*at, *p)),
                _ => None,
            })
            .collect()
    }

    /// The motor outputs with their times.
    pub fn motor_log(&self) -> Vec<(Instant, [i8; 4])> {
        self.log
            .iter()
            .filter_map(|(at, o)| match o {
                Output::Motors(m) => Some((*at, throttles(*m))),
                _ => None,
            })
            .collect()
    }

    /// Connects a Peripheral-role device to a host.
    /// A host connects, bonds if it has no bond yet and encrypts the link
    /// (D25), as a phone does on its first write.
    pub fn connect_host(&mut self) {
        self.connect_unpaired();
        self.pair_host(HOST);
    }

    /// A host connects and neither pairs nor encrypts.
    pub fn connect_unpaired(&mut self) {
        self.ble(BleEvent::AdvertisingStarted);
        self.ble(BleEvent::Connected);
    }

    /// `host` bonds (unless bonded already) and encrypts the link.
    pub fn pair_host(&mut self, host: Bond) {
        if self
            .dev
            .settings()
            .hosts
            .find(host.kind, host.peer)
            .is_none()
        {
            // Bonding happens only while the window is open (D25).
            self.ble(BleEvent::BondStored(host));
        }
        self.ble(BleEvent::HostEncrypted(PeerAddress {
            kind: host.kind,
            addr: host.peer,
        }));
    }

    /// Powers the device off and on again with the same NVM contents.
    pub fn power_cycle(self, sw1: ButtonState) -> Bench {
        let mem = self.dev.into_board().nvm.mem;
        Bench::boot(mem, sw1)
    }
}
