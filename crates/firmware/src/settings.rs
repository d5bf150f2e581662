//! The settings kept in NVM, and their power-loss-safe store (D18).
//!
//! # What is stored
//!
//! [`Settings`]: the MODI peripheral state, the four stick dead zones, the
//! four CSA gains, the BLE bond of the Central role and up to
//! [`HOST_BONDS`] bonds of the Peripheral role (D25). With no valid record
//! the device runs on [`Settings::DEFAULT`] (MODI off, dead zones 20, gains
//! code 3, no bonds). Telemetry is never stored (D13).
//!
//! A [`Bond`] holds what a BLE host stack needs to reconnect and re-encrypt
//! without pairing again: the peer's identity address and its type, the
//! long-term key, the peer's identity resolving key (IRK) when it sent one,
//! and the security level the pairing reached.
//!
//! # Layout
//!
//! Two slots of [`SLOT_LEN`] bytes at offsets 0 and [`SLOT_LEN`]; the NVM
//! must hold at least [`NVM_MIN_CAPACITY`] bytes. A slot holds one record of
//! [`RECORD_LEN`] bytes, all little-endian:
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic `RHS2` |
//! | 4..8 | sequence number, u32 |
//! | 8 | MODI state, 0 or 1 |
//! | 9..17 | dead zones LX, LY, RX, RY, u16 each |
//! | 17..21 | CSA gain codes of motors 1..=4, 0..=3 each |
//! | 21..24 | reserved, zero |
//! | 24..68 | the Central role's controller bond (a bond entry) |
//! | 68..244 | the Peripheral role's host bonds, 4 bond entries, most recently used first |
//! | 244..248 | CRC-32 of bytes 4..244 |
//!
//! A bond entry is 44 bytes:
//!
//! | bytes | field |
//! |---|---|
//! | 0 | flags: bit 0 a bond is here, bit 1 random (else public) address, bit 2 an IRK follows; other bits zero |
//! | 1 | security level: 1 encrypted, 2 encrypted and authenticated |
//! | 2..8 | peer identity address |
//! | 8..24 | long-term key |
//! | 24..40 | peer IRK (zero without one) |
//! | 40..44 | reserved, zero |
//!
//! An empty entry is 44 zero bytes, and host bonds sit at the front of their
//! table with the empty entries after them.
//!
//! A slot is valid when its magic, CRC and every field check out. Boot takes
//! the valid slot with the newer sequence number (compared with wrapping
//! serial-number arithmetic), else the defaults.
//!
//! # The earlier layout
//!
//! Boards that stored settings before the host bonds existed hold `RHS1`
//! records of 52 bytes in slots of 64 bytes (no host bonds; a controller
//! bond of address and key only, taken as a public address at level
//! "encrypted"). When neither slot holds an `RHS2` record, [`load`] reads
//! the newest valid `RHS1` record and reports it as slot 0, so the first
//! [`save`] writes slot 1 (offset [`SLOT_LEN`]), which lies past both old
//! slots: the old record stays intact until the new one is complete.
//!
//! # Why a power cut cannot tear a record
//!
//! [`save`] writes the slot that does *not* hold the newest record, in
//! [`NVM_WRITE_MAX`]-byte calls: first it overwrites the magic with zeros
//! (the slot is now invalid), then the body and CRC, and last the magic.
//! Until that last call the slot is invalid and the other slot still holds
//! the old record; after it, the new record is complete. Each call is taken
//! to happen whole or not at all, so a cut between any two calls leaves the
//! old settings or the new ones. The record is then read back; a mismatch is
//! a [`SaveError::Verify`] and the command answers `FAILURE` (D11).
//!
//! ```
//! use roverhat_firmware::hal::RamNvm;
//! use roverhat_firmware::settings::{self, Settings};
//!
//! # fn main() -> Result<(), settings::SaveError> {
//! let mut nvm = RamNvm::<512>::new();
//! let boot = settings::load(&mut nvm);
//! assert_eq!(boot.settings, Settings::DEFAULT);
//!
//! let mut s = boot.settings;
//! s.dead_zones.left_y = 500;
//! let slot = settings::save(&mut nvm, boot.slot, &s)?;
//! assert_eq!(slot.sequence, 1);
//! assert_eq!(settings::load(&mut nvm).settings, s);
//! # Ok(())
//! # }
//! ```

use crate::crc32::crc32;
use crate::hal::{Error as _, ErrorKind, Nvm, NVM_WRITE_MAX};
use roverhat_protocol::command::{CsaGain, DeadZones, Switch};

/// Bytes between the starts of the two slots.
pub const SLOT_LEN: usize = 256;
/// Bytes of one record.
pub const RECORD_LEN: usize = 248;
/// The smallest NVM the store works on.
pub const NVM_MIN_CAPACITY: usize = 2 * SLOT_LEN;
/// The first four bytes of a valid record.
pub const MAGIC: [u8; 4] = *b"RHS2";
/// Bonds the Peripheral role keeps (D25).
pub const HOST_BONDS: usize = 4;
/// Bytes of one bond entry.
pub const BOND_LEN: usize = 44;

mod field {
    use core::ops::Range;
    pub const MAGIC: Range<usize> = 0..4;
    pub const SEQUENCE: Range<usize> = 4..8;
    pub const MODI: usize = 8;
    pub const DEAD_ZONES: usize = 9;
    pub const GAINS: usize = 17;
    pub const RESERVED: Range<usize> = 21..24;
    pub const CONTROLLER: usize = 24;
    pub const HOSTS: usize = 68;
    pub const CRC: Range<usize> = 244..248;
    pub const CHECKED: Range<usize> = 4..244;
}

/// Offsets inside a bond entry.
mod entry {
    use core::ops::Range;
    pub const FLAGS: usize = 0;
    pub const SECURITY: usize = 1;
    pub const PEER: Range<usize> = 2..8;
    pub const KEY: Range<usize> = 8..24;
    pub const IRK: Range<usize> = 24..40;
    pub const PRESENT: u8 = 1;
    pub const RANDOM: u8 = 2;
    pub const HAS_IRK: u8 = 4;
}

/// The type of a BLE address.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum AddressKind {
    /// A public (IEEE-assigned) address.
    #[default]
    Public,
    /// A random static address (the identity address of most phones and
    /// controllers).
    Random,
}

/// The security level a pairing reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub enum Security {
    /// Encrypted, not authenticated ("Just Works", D25).
    #[default]
    Encrypted,
    /// Encrypted and authenticated (passkey or numeric comparison).
    Authenticated,
}

/// A BLE bond: what a host stack needs to reconnect to a peer and encrypt
/// the link with the key agreed when bonding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Bond {
    /// The peer's identity address.
    pub peer: [u8; 6],
    /// The type of that address.
    pub kind: AddressKind,
    /// The long-term key agreed when bonding.
    pub key: [u8; 16],
    /// The peer's identity resolving key, if it sent one.
    pub irk: Option<[u8; 16]>,
    /// The security level of the pairing.
    pub security: Security,
}

impl Bond {
    /// A bond with a public address, no IRK, at level "encrypted".
    #[must_use]
    pub const fn new(peer: [u8; 6], key: [u8; 16]) -> Bond {
        Bond {
            peer,
            kind: AddressKind::Public,
            key,
            irk: None,
            security: Security::Encrypted,
        }
    }

    /// `true` if this bond is with the peer at `peer` of type `kind`.
    #[must_use]
    pub fn is_for(&self, kind: AddressKind, peer: [u8; 6]) -> bool {
        self.kind == kind && self.peer == peer
    }
}

/// The Peripheral role's bonds, most recently used first (D25).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct HostBonds([Option<Bond>; HOST_BONDS]);

impl HostBonds {
    /// No bonds.
    pub const EMPTY: HostBonds = HostBonds([None; HOST_BONDS]);

    /// The bonds, most recently used first.
    pub fn iter(&self) -> impl Iterator<Item = &Bond> + '_ {
        self.0.iter().flatten()
    }

    /// How many bonds there are.
    #[must_use]
    pub fn len(&self) -> usize {
        self.iter().count()
    }

    /// `true` without bonds.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The bond with the peer at `peer` of type `kind`.
    #[must_use]
    pub fn find(&self, kind: AddressKind, peer: [u8; 6]) -> Option<&Bond> {
        self.iter().find(|b| b.is_for(kind, peer))
    }

    /// Puts `bond` first, replacing an older bond with the same peer; with
    /// [`HOST_BONDS`] others already kept, the least recently used one goes.
    /// Returns the bond that went, if one did.
    pub fn touch(&mut self, bond: Bond) -> Option<Bond> {
        let old = self.0;
        let mut rest = old
            .iter()
            .flatten()
            .filter(|b| !b.is_for(bond.kind, bond.peer));
        let mut next = [None; HOST_BONDS];
        let mut evicted = None;
        for (i, slot) in next.iter_mut().enumerate() {
            *slot = if i == 0 {
                Some(bond)
            } else {
                rest.next().copied()
            };
        }
        if let Some(b) = rest.next() {
            evicted = Some(*b);
        }
        self.0 = next;
        evicted
    }

    /// Forgets the bond with the peer at `peer` of type `kind`; `true` if
    /// there was one.
    pub fn remove(&mut self, kind: AddressKind, peer: [u8; 6]) -> bool {
        let had = self.find(kind, peer).is_some();
        let old = self.0;
        let mut rest = old.iter().flatten().filter(|b| !b.is_for(kind, peer));
        let mut next = [None; HOST_BONDS];
        for slot in &mut next {
            *slot = rest.next().copied();
        }
        self.0 = next;
        had
    }
}

/// The persisted settings (D18).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Settings {
    /// The MODI peripheral (carries the TOF sensor).
    pub modi: Switch,
    /// Stick dead zones for the Central role.
    pub dead_zones: DeadZones,
    /// CSA gains of motors 1..=4.
    pub gains: [CsaGain; 4],
    /// The bonded game controller, if any (Central role).
    pub bond: Option<Bond>,
    /// The bonded hosts (Peripheral role, D25).
    pub hosts: HostBonds,
}

impl Settings {
    /// The factory settings: MODI off, dead zones 20, gains code 3, no bond.
    pub const DEFAULT: Settings = Settings {
        modi: Switch::Off,
        dead_zones: DeadZones::DEFAULT,
        gains: [CsaGain::G2; 4],
        bond: None,
        hosts: HostBonds::EMPTY,
    };
}

impl Default for Settings {
    fn default() -> Self {
        Settings::DEFAULT
    }
}

/// Where the newest record sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SlotInfo {
    /// Slot 0 or 1.
    pub slot: u8,
    /// Its sequence number.
    pub sequence: u32,
}

/// The result of [`load`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Loaded {
    /// The settings in force: the newest valid record's, else the defaults.
    pub settings: Settings,
    /// The record they came from; `None` for defaults.
    pub slot: Option<SlotInfo>,
}

/// Why [`save`] did not store the settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SaveError {
    /// The NVM is smaller than [`NVM_MIN_CAPACITY`].
    TooSmall,
    /// A write call failed.
    Write(ErrorKind),
    /// Reading the record back failed.
    Read(ErrorKind),
    /// The record read back differs from what was written.
    Verify,
}

impl core::fmt::Display for SaveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SaveError::TooSmall => write!(f, "NVM smaller than {NVM_MIN_CAPACITY} bytes"),
            SaveError::Write(k) => write!(f, "NVM write failed: {k}"),
            SaveError::Read(k) => write!(f, "NVM read-back failed: {k}"),
            SaveError::Verify => f.write_str("NVM record did not read back as written"),
        }
    }
}

impl core::error::Error for SaveError {}

fn put(out: &mut [u8], at: usize, bytes: &[u8]) {
    if let Some(dst) = out.get_mut(at..at + bytes.len()) {
        dst.copy_from_slice(bytes);
    }
}

fn byte(buf: &[u8], i: usize) -> u8 {
    buf.get(i).copied().unwrap_or(0)
}

fn u16_at(buf: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([byte(buf, i), byte(buf, i + 1)])
}

fn u32_at(buf: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([
        byte(buf, i),
        byte(buf, i + 1),
        byte(buf, i + 2),
        byte(buf, i + 3),
    ])
}

/// The record for `settings` with sequence number `sequence`.
#[must_use]
pub fn encode(settings: &Settings, sequence: u32) -> [u8; RECORD_LEN] {
    let mut r = [0u8; RECORD_LEN];
    put(&mut r, field::MAGIC.start, &MAGIC);
    put(&mut r, field::SEQUENCE.start, &sequence.to_le_bytes());
    put(&mut r, field::MODI, &[u8::from(settings.modi.is_on())]);
    let dz = settings.dead_zones;
    for (i, v) in [dz.left_x, dz.left_y, dz.right_x, dz.right_y]
        .iter()
        .enumerate()
    {
        put(&mut r, field::DEAD_ZONES + 2 * i, &v.to_le_bytes());
    }
    for (i, g) in settings.gains.iter().enumerate() {
        put(&mut r, field::GAINS + i, &[g.code()]);
    }
    if let Some(bond) = &settings.bond {
        put(&mut r, field::CONTROLLER, &encode_bond(bond));
    }
    for (i, bond) in settings.hosts.iter().enumerate() {
        put(&mut r, field::HOSTS + i * BOND_LEN, &encode_bond(bond));
    }
    let crc = crc32(r.get(field::CHECKED).unwrap_or(&[]));
    put(&mut r, field::CRC.start, &crc.to_le_bytes());
    r
}

/// The settings and sequence number of a valid record; `None` if the magic,
/// the CRC or any field is wrong.
#[must_use]
pub fn decode(record: &[u8]) -> Option<(Settings, u32)> {
    if record.len() < RECORD_LEN || record.get(field::MAGIC)? != MAGIC {
        return None;
    }
    if crc32(record.get(field::CHECKED)?) != u32_at(record, field::CRC.start) {
        return None;
    }
    let modi = match byte(record, field::MODI) {
        0 => Switch::Off,
        1 => Switch::On,
        _ => return None,
    };
    let dz = |i: usize| u16_at(record, field::DEAD_ZONES + 2 * i);
    let dead_zones = DeadZones {
        left_x: dz(0),
        left_y: dz(1),
        right_x: dz(2),
        right_y: dz(3),
    };
    let mut gains = [CsaGain::G2; 4];
    for (i, g) in gains.iter_mut().enumerate() {
        *g = CsaGain::from_code(byte(record, field::GAINS + i)).ok()?;
    }
    if record.get(field::RESERVED)? != [0; 3] {
        return None;
    }
    let bond = decode_bond(record.get(field::CONTROLLER..field::CONTROLLER + BOND_LEN)?)?;
    let mut hosts = HostBonds::EMPTY;
    let mut ended = false;
    for (i, slot) in hosts.0.iter_mut().enumerate() {
        let at = field::HOSTS + i * BOND_LEN;
        *slot = decode_bond(record.get(at..at + BOND_LEN)?)?;
        // Host bonds are packed at the front of their table.
        if slot.is_some() && ended {
            return None;
        }
        ended |= slot.is_none();
    }
    let settings = Settings {
        modi,
        dead_zones,
        gains,
        bond,
        hosts,
    };
    Some((settings, u32_at(record, field::SEQUENCE.start)))
}

fn encode_bond(bond: &Bond) -> [u8; BOND_LEN] {
    let mut e = [0u8; BOND_LEN];
    let mut flags = entry::PRESENT;
    if bond.kind == AddressKind::Random {
        flags |= entry::RANDOM;
    }
    if let Some(irk) = &bond.irk {
        flags |= entry::HAS_IRK;
        put(&mut e, entry::IRK.start, irk);
    }
    put(&mut e, entry::FLAGS, &[flags]);
    let level = match bond.security {
        Security::Encrypted => 1,
        Security::Authenticated => 2,
    };
    put(&mut e, entry::SECURITY, &[level]);
    put(&mut e, entry::PEER.start, &bond.peer);
    put(&mut e, entry::KEY.start, &bond.key);
    e
}

/// `Some(None)` for an empty entry, `None` for an invalid one.
fn decode_bond(e: &[u8]) -> Option<Option<Bond>> {
    let flags = byte(e, entry::FLAGS);
    if flags & !(entry::PRESENT | entry::RANDOM | entry::HAS_IRK) != 0 {
        return None;
    }
    if flags & entry::PRESENT == 0 {
        return e.iter().all(|&b| b == 0).then_some(None);
    }
    let security = match byte(e, entry::SECURITY) {
        1 => Security::Encrypted,
        2 => Security::Authenticated,
        _ => return None,
    };
    if e.get(entry::IRK.end..BOND_LEN)?.iter().any(|&b| b != 0) {
        return None;
    }
    let irk = if flags & entry::HAS_IRK != 0 {
        Some(array16(e.get(entry::IRK)?)?)
    } else if e.get(entry::IRK)?.iter().any(|&b| b != 0) {
        return None;
    } else {
        None
    };
    let mut peer = [0u8; 6];
    peer.copy_from_slice(e.get(entry::PEER)?);
    Some(Some(Bond {
        peer,
        kind: if flags & entry::RANDOM != 0 {
            AddressKind::Random
        } else {
            AddressKind::Public
        },
        key: array16(e.get(entry::KEY)?)?,
        irk,
        security,
    }))
}

fn array16(s: &[u8]) -> Option<[u8; 16]> {
    s.try_into().ok()
}

/// The earlier layout (`RHS1`, 52-byte records in 64-byte slots).
mod v1 {
    use super::{byte, crc32, u16_at, u32_at, Bond, HostBonds, Settings};
    use roverhat_protocol::command::{CsaGain, DeadZones, Switch};

    pub const SLOT_LEN: usize = 64;
    pub const RECORD_LEN: usize = 52;
    pub const MAGIC: [u8; 4] = *b"RHS1";

    pub fn decode(r: &[u8]) -> Option<(Settings, u32)> {
        if r.len() < RECORD_LEN || r.get(0..4)? != MAGIC {
            return None;
        }
        if crc32(r.get(4..48)?) != u32_at(r, 48) {
            return None;
        }
        let modi = match byte(r, 8) {
            0 => Switch::Off,
            1 => Switch::On,
            _ => return None,
        };
        let dead_zones = DeadZones {
            left_x: u16_at(r, 9),
            left_y: u16_at(r, 11),
            right_x: u16_at(r, 13),
            right_y: u16_at(r, 15),
        };
        let mut gains = [CsaGain::G2; 4];
        for (i, g) in gains.iter_mut().enumerate() {
            *g = CsaGain::from_code(byte(r, 17 + i)).ok()?;
        }
        let bond = match byte(r, 21) {
            0 => None,
            1 => Some(Bond::new(
                r.get(22..28)?.try_into().ok()?,
                r.get(28..44)?.try_into().ok()?,
            )),
            _ => return None,
        };
        let settings = Settings {
            modi,
            dead_zones,
            gains,
            bond,
            hosts: HostBonds::EMPTY,
        };
        Some((settings, u32_at(r, 4)))
    }
}

/// `true` if sequence `a` is newer than `b` (wrapping comparison).
#[must_use]
pub fn is_newer(a: u32, b: u32) -> bool {
    // Reinterpreting the wrapped difference as signed is the point.
    #[allow(clippy::cast_possible_wrap)]
    let d = a.wrapping_sub(b) as i32;
    d > 0
}

/// The newest valid record of the earlier layout, if any.
fn load_v1<N: Nvm>(nvm: &mut N) -> Option<(Settings, u32)> {
    let mut read = |slot: usize| {
        let mut buf = [0u8; v1::RECORD_LEN];
        nvm.read(slot * v1::SLOT_LEN, &mut buf).ok()?;
        v1::decode(&buf)
    };
    match (read(0), read(1)) {
        (Some(a), Some(b)) if is_newer(b.1, a.1) => Some(b),
        (Some(a), _) => Some(a),
        (None, b) => b,
    }
}

fn read_slot<N: Nvm>(nvm: &mut N, slot: u8) -> Option<(Settings, u32)> {
    let mut buf = [0u8; RECORD_LEN];
    nvm.read(usize::from(slot) * SLOT_LEN, &mut buf).ok()?;
    decode(&buf)
}

/// Reads both slots and returns the newest valid settings, else the defaults.
/// Never fails: an unreadable slot counts as invalid.
pub fn load<N: Nvm>(nvm: &mut N) -> Loaded {
    if nvm.capacity() < NVM_MIN_CAPACITY {
        return Loaded {
            settings: Settings::DEFAULT,
            slot: None,
        };
    }
    let a = read_slot(nvm, 0);
    let b = read_slot(nvm, 1);
    let pick = match (a, b) {
        (Some(a), Some(b)) if is_newer(b.1, a.1) => Some((b, 1)),
        (Some(a), _) => Some((a, 0)),
        (None, Some(b)) => Some((b, 1)),
        (None, None) => load_v1(nvm).map(|(s, seq)| ((s, seq), 0)),
    };
    match pick {
        Some(((settings, sequence), slot)) => Loaded {
            settings,
            slot: Some(SlotInfo { slot, sequence }),
        },
        None => Loaded {
            settings: Settings::DEFAULT,
            slot: None,
        },
    }
}

/// The slot and sequence number the next [`save`] after `current` uses.
#[must_use]
pub fn next_slot(current: Option<SlotInfo>) -> SlotInfo {
    match current {
        Some(c) => SlotInfo {
            slot: 1 - (c.slot & 1),
            sequence: c.sequence.wrapping_add(1),
        },
        None => SlotInfo {
            slot: 0,
            sequence: 1,
        },
    }
}

/// The number of [`Nvm::write`] calls one [`save`] makes.
pub const WRITES_PER_SAVE: usize = RECORD_LEN / NVM_WRITE_MAX + 1;

/// Stores `settings` in the slot that does not hold `current` (the newest
/// record, as returned by [`load`] or the previous `save`), with the next
/// sequence number, then reads it back.
///
/// # Errors
/// [`SaveError`] if the NVM is too small, a call fails or the read-back
/// differs. The slot named by `current` is never touched, so the previous
/// settings stay in force on the next boot.
pub fn save<N: Nvm>(
    nvm: &mut N,
    current: Option<SlotInfo>,
    settings: &Settings,
) -> Result<SlotInfo, SaveError> {
    if nvm.capacity() < NVM_MIN_CAPACITY {
        return Err(SaveError::TooSmall);
    }
    let SlotInfo { slot, sequence } = next_slot(current);
    let base = usize::from(slot) * SLOT_LEN;
    let record = encode(settings, sequence);
    let write = |nvm: &mut N, at: usize, data: &[u8]| {
        nvm.write(base + at, data)
            .map_err(|e| SaveError::Write(e.kind()))
    };
    // Invalidate, then body, then the magic that makes the record valid.
    write(nvm, field::MAGIC.start, &[0; 4])?;
    let body = record.get(field::SEQUENCE.start..).unwrap_or(&[]);
    for (i, chunk) in body.chunks(NVM_WRITE_MAX).enumerate() {
        write(nvm, field::SEQUENCE.start + i * NVM_WRITE_MAX, chunk)?;
    }
    write(nvm, field::MAGIC.start, &MAGIC)?;
    let mut back = [0u8; RECORD_LEN];
    nvm.read(base, &mut back)
        .map_err(|e| SaveError::Read(e.kind()))?;
    if back != record {
        return Err(SaveError::Verify);
    }
    Ok(SlotInfo { slot, sequence })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hal::RamNvm;

    fn sample() -> Settings {
        Settings {
            modi: Switch::On,
            dead_zones: DeadZones {
                left_x: 1,
                left_y: 2000,
                right_x: 65535,
                right_y: 0,
            },
            gains: [CsaGain::G0_25, CsaGain::G0_5, CsaGain::G1, CsaGain::G2],
            bond: Some(Bond::new([1, 2, 3, 4, 5, 6], [0xA5; 16])),
            hosts: hosts(3),
        }
    }

    fn host(n: u8) -> Bond {
        Bond {
            peer: [0xC0, n, 3, 4, 5, 6],
            kind: AddressKind::Random,
            key: [n; 16],
            irk: n.is_multiple_of(2).then_some([0x10 + n; 16]),
            security: if n.is_multiple_of(3) {
                Security::Authenticated
            } else {
                Security::Encrypted
            },
        }
    }

    fn hosts(n: u8) -> HostBonds {
        let mut h = HostBonds::EMPTY;
        for i in (1..=n).rev() {
            h.touch(host(i));
        }
        h
    }

    #[test]
    fn record_round_trip() {
        for s in [Settings::DEFAULT, sample()] {
            let r = encode(&s, 77);
            assert_eq!(r[..4], *b"RHS2");
            assert_eq!(decode(&r), Some((s, 77)));
        }
    }

    #[test]
    fn any_flipped_bit_invalidates() {
        let r = encode(&sample(), 3);
        for i in 0..RECORD_LEN {
            for bit in 0..8 {
                let mut bad = r;
                bad[i] ^= 1 << bit;
                assert_eq!(decode(&bad), None, "byte {i} bit {bit}");
            }
        }
        assert_eq!(decode(&r[..RECORD_LEN - 1]), None);
    }

    #[test]
    fn bad_fields_with_good_crc_are_rejected() {
        for (at, v) in [
            (field::MODI, 2u8),
            (field::GAINS + 2, 4),
            (field::RESERVED.start, 1),
            // Controller bond: unknown flag, bytes in an empty entry.
            (field::CONTROLLER, 8),
            (field::CONTROLLER + 5, 1),
            // A host bond with security level 0, an IRK without its flag,
            // reserved bytes set; a host bond after an empty entry.
            (field::HOSTS + entry::SECURITY, 0),
            (field::HOSTS + entry::IRK.start, 1),
            (field::HOSTS + entry::IRK.end, 1),
            (field::HOSTS + 3 * BOND_LEN, 1),
        ] {
            let mut s = Settings::DEFAULT;
            s.hosts = hosts(1);
            let mut r = encode(&s, 1);
            assert!(decode(&r).is_some());
            r[at] = v;
            let crc = crc32(&r[field::CHECKED]);
            r[field::CRC].copy_from_slice(&crc.to_le_bytes());
            assert_eq!(decode(&r), None);
        }
    }

    #[test]
    fn defaults_on_blank_or_small_nvm() {
        let mut nvm = RamNvm::<512>::new();
        assert_eq!(
            load(&mut nvm),
            Loaded {
                settings: Settings::DEFAULT,
                slot: None
            }
        );
        let mut small = RamNvm::<511>::new();
        assert_eq!(load(&mut small).settings, Settings::DEFAULT);
        assert_eq!(save(&mut small, None, &sample()), Err(SaveError::TooSmall));
    }

    #[test]
    fn saves_alternate_slots() {
        let mut nvm = RamNvm::<512>::new();
        let mut cur = None;
        for n in 1..=5u32 {
            let mut s = Settings::DEFAULT;
            s.dead_zones.left_x = u16::try_from(n).unwrap();
            let info = save(&mut nvm, cur, &s).unwrap();
            assert_eq!(info.sequence, n);
            assert_eq!(info.slot, u8::from(n % 2 == 0));
            let l = load(&mut nvm);
            assert_eq!(l.settings, s);
            assert_eq!(l.slot, Some(info));
            cur = Some(info);
        }
    }

    #[test]
    fn sequence_wraps() {
        assert!(is_newer(0, u32::MAX));
        assert!(!is_newer(u32::MAX, 0));
        assert!(is_newer(5, 4));
        let mut nvm = RamNvm::<512>::new();
        let old = SlotInfo {
            slot: 0,
            sequence: u32::MAX,
        };
        nvm.write(0, &encode(&Settings::DEFAULT, u32::MAX)[..])
            .unwrap();
        let info = save(&mut nvm, Some(old), &sample()).unwrap();
        assert_eq!(
            info,
            SlotInfo {
                slot: 1,
                sequence: 0
            }
        );
        assert_eq!(load(&mut nvm).settings, sample());
    }

    #[test]
    fn write_count() {
        assert_eq!(WRITES_PER_SAVE, 63);
    }

    #[test]
    fn host_bonds_are_least_recently_used_first_out() {
        let mut h = HostBonds::EMPTY;
        for n in 1..=4 {
            assert_eq!(h.touch(host(n)), None);
        }
        assert_eq!(h.len(), 4);
        // Using bond 1 again moves it first; the next new one evicts 2.
        assert_eq!(h.touch(host(1)), None);
        assert_eq!(h.touch(host(5)), Some(host(2)));
        let order: std::vec::Vec<u8> = h.iter().map(|b| b.key[0]).collect();
        assert_eq!(order, [5, 1, 4, 3]);
        // A new key for a known peer replaces it, evicting nothing.
        let mut again = host(4);
        again.key = [0xEE; 16];
        assert_eq!(h.touch(again), None);
        assert_eq!(h.find(AddressKind::Random, host(4).peer), Some(&again));
        assert!(h.remove(AddressKind::Random, host(1).peer));
        assert!(!h.remove(AddressKind::Random, host(1).peer));
        assert_eq!(h.len(), 3);
        // Same bytes, other address type: another peer.
        assert_eq!(h.find(AddressKind::Public, host(4).peer), None);
    }

    #[test]
    fn full_record_round_trip() {
        let mut s = sample();
        s.hosts = hosts(4);
        s.bond = Some(host(9));
        let r = encode(&s, 5);
        assert_eq!(decode(&r), Some((s, 5)));
        assert_eq!(r.len(), RECORD_LEN);
        const { assert!(RECORD_LEN <= SLOT_LEN) };
    }

    /// An `RHS1` record as the earlier layout wrote it.
    fn v1_record(seq: u32, left_y: u16, bond: bool) -> [u8; 52] {
        let mut r = [0u8; 52];
        r[..4].copy_from_slice(b"RHS1");
        r[4..8].copy_from_slice(&seq.to_le_bytes());
        r[8] = 1;
        for i in 0..4 {
            r[9 + 2 * i..11 + 2 * i].copy_from_slice(&20u16.to_le_bytes());
        }
        r[11..13].copy_from_slice(&left_y.to_le_bytes());
        r[17..21].copy_from_slice(&[3, 2, 1, 0]);
        if bond {
            r[21] = 1;
            r[22..28].copy_from_slice(&[1, 2, 3, 4, 5, 6]);
            r[28..44].copy_from_slice(&[0x5A; 16]);
        }
        let crc = crc32(&r[4..48]);
        r[48..52].copy_from_slice(&crc.to_le_bytes());
        r
    }

    #[test]
    fn earlier_layout_is_read_and_kept_until_replaced() {
        let mut nvm = RamNvm::<512>::new();
        nvm.write(0, &v1_record(7, 300, false)).unwrap();
        nvm.write(64, &v1_record(8, 400, true)).unwrap();
        let l = load(&mut nvm);
        assert_eq!(l.settings.modi, Switch::On);
        assert_eq!(l.settings.dead_zones.left_y, 400);
        assert_eq!(
            l.settings.gains,
            [CsaGain::G2, CsaGain::G1, CsaGain::G0_5, CsaGain::G0_25]
        );
        assert_eq!(
            l.settings.bond,
            Some(Bond::new([1, 2, 3, 4, 5, 6], [0x5A; 16]))
        );
        assert_eq!(
            l.slot,
            Some(SlotInfo {
                slot: 0,
                sequence: 8
            })
        );
        // The first save lands past both old slots.
        let before = nvm.as_bytes()[..128].to_vec();
        let info = save(&mut nvm, l.slot, &sample()).unwrap();
        assert_eq!(
            info,
            SlotInfo {
                slot: 1,
                sequence: 9
            }
        );
        assert_eq!(nvm.as_bytes()[..128], before[..]);
        assert_eq!(load(&mut nvm).settings, sample());
    }
}
