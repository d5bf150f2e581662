//! The twin's BLE stack: what the radio of a real board would report.
//!
//! The firmware core does not run a BLE stack; it asks one to scan,
//! advertise or drop the link ([`BleAction`]) and hears back what happened
//! ([`BleEvent`]). [`Radio`] plays that stack inside the twin, in virtual
//! time, with the small delays a real radio has:
//!
//! | firmware asks / host does | the stack reports | after |
//! |---|---|---|
//! | `StartScanning` | `ScanStarted` | [`RADIO_START_MS`] |
//! | `StartAdvertising` | `AdvertisingStarted` | [`RADIO_START_MS`] |
//! | `Disconnect` | the link drops; `Disconnected` if the core still has it | at once |
//! | host connects (Peripheral role, advertising) | `Connected` | [`HOST_CONNECT_MS`] |
//! | controller on (Central role, scanning) | `Connected` | [`CONTROLLER_CONNECT_MS`] |
//! | ... first pairing | `BondStored` ([`CONTROLLER_BOND`]) | [`BOND_MS`] more |
//! | ... then | `EncryptionUp` | [`ENCRYPT_MS`] more |
//! | ... the host pairs (D25) | `BondStored` ([`VIRTUAL_HOST`]) in the pairing window, then `HostEncrypted` | at once |
//! | host or controller goes away | `Disconnected` | at once |
//!
//! So the Central role's LEDs go Idle, Scanning, Paired, Bond Saved,
//! Encrypted Pair on the first pairing, and Idle, Scanning, Paired,
//! Encrypted Pair when the controller comes back with the bond already
//! stored (D19).
//!
//! A controller that is switched on stays on: when its link drops because
//! the board resets, it reconnects as soon as the board scans again, as a
//! bonded controller does. A Peripheral-role host connects once per
//! [`Radio::host_connect`]; after a link loss it must connect again, as a
//! real host must.
//!
//! A power-on reset of the board ([`Radio::reset`]) switches the radio off:
//! the link drops and everything scheduled is forgotten.

use std::collections::BTreeMap;

use roverhat_firmware::{BleAction, BleEvent, Bond};

/// Delay from a request to scan or advertise to the stack's confirmation.
pub const RADIO_START_MS: u64 = 5;
/// Delay from advertising (with a host waiting) to the host's connection.
pub const HOST_CONNECT_MS: u64 = 15;
/// Delay from scanning (with the controller on) to its connection.
pub const CONTROLLER_CONNECT_MS: u64 = 40;
/// Delay from a new controller's connection to the stored bond.
pub const BOND_MS: u64 = 60;
/// Delay from the bond (or, with a known bond, the connection) to
/// encryption.
pub const ENCRYPT_MS: u64 = 40;

/// The bond the virtual game controller pairs with: a fixed, obviously
/// fake address and key.
pub const CONTROLLER_BOND: Bond = Bond::new(
    [0x02, 0x5E, 0x1F, 0xC0, 0xDE, 0x01],
    [
        0x52, 0x6F, 0x76, 0x65, 0x72, 0x48, 0x61, 0x74, 0x54, 0x77, 0x69, 0x6E, 0x4B, 0x65, 0x79,
        0x21,
    ],
);

/// The bond of the in-process Peripheral-role host: a phone with a fixed,
/// obviously fake random static address. It pairs on connecting while the
/// pairing window is open and encrypts with its bond (D25).
pub const VIRTUAL_HOST: Bond = Bond {
    peer: [0x01, 0x5E, 0x1F, 0xC0, 0xDE, 0xC2],
    kind: roverhat_firmware::AddressKind::Random,
    key: [0x48; 16],
    irk: Some([0x49; 16]),
    security: roverhat_firmware::Security::Encrypted,
};

/// Which GATT characteristic a notification came from (D22).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Characteristic {
    /// Command Response: command id and response code, 4 bytes.
    CommandResponse,
    /// Unsolicited Data: a telemetry packet, 20 bytes (D15).
    UnsolicitedData,
}

/// A notification the board sent to the connected Peripheral-role host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BleNotification {
    /// Virtual time it was sent, µs.
    pub t_us: u64,
    /// The characteristic.
    pub characteristic: Characteristic,
    /// Its value.
    pub value: Vec<u8>,
}

/// Why a call of the in-process BLE API was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BleApiError {
    /// The board booted in the other role (SW1 picks it at power-on, D19).
    #[error(
        "the twin is in the {actual} role, this needs the {needed} role \
         (the Peripheral role needs SW1 held at power-on: --peripheral)"
    )]
    WrongRole {
        /// The role this call needs.
        needed: &'static str,
        /// The role the board is in.
        actual: &'static str,
    },
    /// No link is up.
    #[error("no BLE link is up")]
    NotConnected,
}

/// What the stack has scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Pending {
    RadioUp,
    HostConnect,
    ControllerConnect,
    BondStored,
    EncryptionUp,
}

impl Pending {
    fn is_link_setup(self) -> bool {
        !matches!(self, Pending::RadioUp)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Off,
    StartingScan,
    StartingAdvertising,
    Scanning,
    Advertising,
}

/// Which link is up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LinkPeer {
    /// A Peripheral-role host, with the number of its connection.
    Host(u64),
    /// The virtual game controller (Central role).
    Controller,
}

/// The simulated BLE stack. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct Radio {
    scheduled: BTreeMap<(u64, u64), Pending>,
    seq: u64,
    mode: Mode,
    link: Option<LinkPeer>,
    host_wanted: bool,
    controller_on: bool,
    known_bond: Option<Bond>,
    connections: u64,
}

impl Default for Radio {
    fn default() -> Self {
        Radio::new()
    }
}

fn ms(t_us: u64, ms: u64) -> u64 {
    t_us.saturating_add(ms.saturating_mul(1000))
}

impl Radio {
    /// A radio that is off, with nothing connected.
    #[must_use]
    pub fn new() -> Radio {
        Radio {
            scheduled: BTreeMap::new(),
            seq: 0,
            mode: Mode::Off,
            link: None,
            host_wanted: false,
            controller_on: false,
            known_bond: None,
            connections: 0,
        }
    }

    fn schedule(&mut self, at_us: u64, what: Pending) {
        self.seq += 1;
        self.scheduled.insert((at_us, self.seq), what);
    }

    fn cancel(&mut self, what: impl Fn(Pending) -> bool) {
        self.scheduled.retain(|_, p| !what(*p));
    }

    fn is_scheduled(&self, what: Pending) -> bool {
        self.scheduled.values().any(|p| *p == what)
    }

    /// The link that is up.
    #[must_use]
    pub fn link(&self) -> Option<LinkPeer> {
        self.link
    }

    /// Whether the virtual controller is switched on.
    #[must_use]
    pub fn controller_on(&self) -> bool {
        self.controller_on
    }

    /// Whether a Peripheral-role host is waiting to connect.
    #[must_use]
    pub fn host_waiting(&self) -> bool {
        self.host_wanted
    }

    /// Links made so far (the number of the latest host connection).
    #[must_use]
    pub fn connections(&self) -> u64 {
        self.connections
    }

    /// When the stack next has something to report.
    #[must_use]
    pub fn next_deadline(&self) -> Option<u64> {
        self.scheduled.keys().next().map(|(t, _)| *t)
    }

    /// Takes the earliest scheduled item due by `t_us`.
    pub(crate) fn pop_due(&mut self, t_us: u64) -> Option<(u64, Pending)> {
        let (&key, _) = self
            .scheduled
            .iter()
            .next()
            .filter(|((t, _), _)| *t <= t_us)?;
        self.scheduled.remove(&key).map(|p| (key.0, p))
    }

    /// Carries out a firmware request at `now_us`. Returns `true` when the
    /// link was dropped by it (the caller tells the firmware, if it still
    /// thinks it is connected).
    pub fn on_action(&mut self, now_us: u64, action: BleAction) -> bool {
        match action {
            BleAction::StartScanning { bond } => {
                self.known_bond = bond;
                self.mode = Mode::StartingScan;
                self.cancel(|p| p == Pending::RadioUp);
                self.schedule(ms(now_us, RADIO_START_MS), Pending::RadioUp);
                false
            }
            BleAction::StartAdvertising => {
                self.mode = Mode::StartingAdvertising;
                self.cancel(|p| p == Pending::RadioUp);
                self.schedule(ms(now_us, RADIO_START_MS), Pending::RadioUp);
                false
            }
            BleAction::Disconnect => self.drop_link(),
        }
    }

    /// A power-on reset of the board: radio off, link dropped, nothing
    /// scheduled. Returns whether a link was up.
    pub fn reset(&mut self) -> bool {
        self.scheduled.clear();
        self.mode = Mode::Off;
        self.link.take().is_some()
    }

    fn drop_link(&mut self) -> bool {
        self.cancel(Pending::is_link_setup);
        self.link.take().is_some()
    }

    /// Handles a due item; returns the event for the firmware, if any.
    pub(crate) fn fire(&mut self, at_us: u64, what: Pending) -> Option<BleEvent<'static>> {
        match what {
            Pending::RadioUp => match self.mode {
                Mode::StartingScan => {
                    self.mode = Mode::Scanning;
                    self.maybe_connect_controller(at_us);
                    Some(BleEvent::ScanStarted)
                }
                Mode::StartingAdvertising => {
                    self.mode = Mode::Advertising;
                    self.maybe_connect_host(at_us);
                    Some(BleEvent::AdvertisingStarted)
                }
                _ => None,
            },
            Pending::HostConnect => {
                if self.mode == Mode::Advertising && self.host_wanted && self.link.is_none() {
                    self.mode = Mode::Off;
                    self.host_wanted = false;
                    self.connections += 1;
                    self.link = Some(LinkPeer::Host(self.connections));
                    Some(BleEvent::Connected)
                } else {
                    None
                }
            }
            Pending::ControllerConnect => {
                if self.mode == Mode::Scanning && self.controller_on && self.link.is_none() {
                    self.mode = Mode::Off;
                    self.connections += 1;
                    self.link = Some(LinkPeer::Controller);
                    if self.known_bond == Some(CONTROLLER_BOND) {
                        self.schedule(ms(at_us, ENCRYPT_MS), Pending::EncryptionUp);
                    } else {
                        self.schedule(ms(at_us, BOND_MS), Pending::BondStored);
                    }
                    Some(BleEvent::Connected)
                } else {
                    None
                }
            }
            Pending::BondStored => {
                if self.link == Some(LinkPeer::Controller) {
                    self.known_bond = Some(CONTROLLER_BOND);
                    self.schedule(ms(at_us, ENCRYPT_MS), Pending::EncryptionUp);
                    Some(BleEvent::BondStored(CONTROLLER_BOND))
                } else {
                    None
                }
            }
            Pending::EncryptionUp => {
                (self.link == Some(LinkPeer::Controller)).then_some(BleEvent::EncryptionUp)
            }
        }
    }

    fn maybe_connect_controller(&mut self, now_us: u64) {
        if self.mode == Mode::Scanning
            && self.controller_on
            && self.link.is_none()
            && !self.is_scheduled(Pending::ControllerConnect)
        {
            self.schedule(
                ms(now_us, CONTROLLER_CONNECT_MS),
                Pending::ControllerConnect,
            );
        }
    }

    fn maybe_connect_host(&mut self, now_us: u64) {
        if self.mode == Mode::Advertising
            && self.host_wanted
            && self.link.is_none()
            && !self.is_scheduled(Pending::HostConnect)
        {
            self.schedule(ms(now_us, HOST_CONNECT_MS), Pending::HostConnect);
        }
    }

    /// A Peripheral-role host asks to connect: it does once the board
    /// advertises. Nothing happens if a host is connected already.
    pub fn host_connect(&mut self, now_us: u64) {
        if matches!(self.link, Some(LinkPeer::Host(_))) {
            return;
        }
        self.host_wanted = true;
        self.maybe_connect_host(now_us);
    }

    /// The host goes away. Returns whether its link was up.
    pub fn host_disconnect(&mut self) -> bool {
        self.host_wanted = false;
        self.cancel(|p| p == Pending::HostConnect);
        if matches!(self.link, Some(LinkPeer::Host(_))) {
            self.link = None;
            true
        } else {
            false
        }
    }

    /// The controller is switched on: it connects whenever the board scans.
    pub fn controller_connect(&mut self, now_us: u64) {
        self.controller_on = true;
        self.maybe_connect_controller(now_us);
    }

    /// The controller is switched off. Returns whether its link was up.
    pub fn controller_disconnect(&mut self) -> bool {
        self.controller_on = false;
        self.cancel(|p| {
            matches!(
                p,
                Pending::ControllerConnect | Pending::BondStored | Pending::EncryptionUp
            )
        });
        if self.link == Some(LinkPeer::Controller) {
            self.link = None;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(r: &mut Radio, until: u64) -> Vec<(u64, BleEvent<'static>)> {
        let mut out = Vec::new();
        while let Some((t, p)) = r.pop_due(until) {
            if let Some(e) = r.fire(t, p) {
                out.push((t, e));
            }
        }
        out
    }

    #[test]
    fn first_pairing_then_reconnect_with_bond() {
        let mut r = Radio::new();
        r.on_action(0, BleAction::StartScanning { bond: None });
        r.controller_connect(0);
        let ev = run(&mut r, 1_000_000);
        assert_eq!(
            ev,
            [
                (5_000, BleEvent::ScanStarted),
                (45_000, BleEvent::Connected),
                (105_000, BleEvent::BondStored(CONTROLLER_BOND)),
                (145_000, BleEvent::EncryptionUp),
            ]
        );
        // A reset drops the link; the controller comes back with its bond.
        assert!(r.reset());
        r.on_action(
            2_000_000,
            BleAction::StartScanning {
                bond: Some(CONTROLLER_BOND),
            },
        );
        let ev = run(&mut r, 3_000_000);
        assert_eq!(
            ev,
            [
                (2_005_000, BleEvent::ScanStarted),
                (2_045_000, BleEvent::Connected),
                (2_085_000, BleEvent::EncryptionUp),
            ]
        );
        assert!(r.controller_disconnect());
        assert_eq!(r.link(), None);
    }

    #[test]
    fn host_connects_once_per_request() {
        let mut r = Radio::new();
        r.host_connect(0);
        r.on_action(0, BleAction::StartAdvertising);
        let ev = run(&mut r, 100_000);
        assert_eq!(
            ev,
            [
                (5_000, BleEvent::AdvertisingStarted),
                (20_000, BleEvent::Connected)
            ]
        );
        assert_eq!(r.link(), Some(LinkPeer::Host(1)));
        assert!(r.on_action(200_000, BleAction::Disconnect));
        r.on_action(200_000, BleAction::StartAdvertising);
        assert_eq!(
            run(&mut r, 1_000_000),
            [(205_000, BleEvent::AdvertisingStarted)]
        );
        assert_eq!(r.link(), None);
        r.host_connect(1_000_000);
        assert_eq!(run(&mut r, 2_000_000), [(1_015_000, BleEvent::Connected)]);
        assert_eq!(r.link(), Some(LinkPeer::Host(2)));
        assert!(r.host_disconnect());
        assert!(!r.host_disconnect());
    }
}
