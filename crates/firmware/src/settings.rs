//! The settings kept in NVM, and their power-loss-safe store (D18).
//!
//! # What is stored
//!
//! [`Settings`]: the MODI peripheral state, the four stick dead zones, the
//! four CSA gains and the BLE bond of the Central role. With no valid record
//! the device runs on [`Settings::DEFAULT`] (MODI off, dead zones 20, gains
//! code 3, no bond). Telemetry is never stored (D13).
//!
//! # Layout
//!
//! Two slots of [`SLOT_LEN`] bytes at offsets 0 and [`SLOT_LEN`]; the NVM
//! must hold at least [`NVM_MIN_CAPACITY`] bytes. A slot holds one record of
//! [`RECORD_LEN`] bytes, all little-endian:
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic `RHS1` |
//! | 4..8 | sequence number, u32 |
//! | 8 | MODI state, 0 or 1 |
//! | 9..17 | dead zones LX, LY, RX, RY, u16 each |
//! | 17..21 | CSA gain codes of motors 1..=4, 0..=3 each |
//! | 21 | 1 if a bond follows, else 0 |
//! | 22..28 | bonded peer address |
//! | 28..44 | bond key |
//! | 44..48 | reserved, zero |
//! | 48..52 | CRC-32 of bytes 4..48 |
//!
//! A slot is valid when its magic, CRC and every field check out. Boot takes
//! the valid slot with the newer sequence number (compared with wrapping
//! serial-number arithmetic), else the defaults.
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
//! let mut nvm = RamNvm::<128>::new();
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
pub const SLOT_LEN: usize = 64;
/// Bytes of one record.
pub const RECORD_LEN: usize = 52;
/// The smallest NVM the store works on.
pub const NVM_MIN_CAPACITY: usize = 2 * SLOT_LEN;
/// The first four bytes of a valid record.
pub const MAGIC: [u8; 4] = *b"RHS1";

mod field {
    use core::ops::Range;
    pub const MAGIC: Range<usize> = 0..4;
    pub const SEQUENCE: Range<usize> = 4..8;
    pub const MODI: usize = 8;
    pub const DEAD_ZONES: usize = 9;
    pub const GAINS: usize = 17;
    pub const BOND_FLAG: usize = 21;
    pub const BOND_PEER: Range<usize> = 22..28;
    pub const BOND_KEY: Range<usize> = 28..44;
    pub const CRC: Range<usize> = 48..52;
    pub const CHECKED: Range<usize> = 4..48;
}

/// A BLE bond with a game controller (Central role).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Bond {
    /// The controller's address.
    pub peer: [u8; 6],
    /// The long-term key agreed when bonding.
    pub key: [u8; 16],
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
    /// The bonded game controller, if any.
    pub bond: Option<Bond>,
}

impl Settings {
    /// The factory settings: MODI off, dead zones 20, gains code 3, no bond.
    pub const DEFAULT: Settings = Settings {
        modi: Switch::Off,
        dead_zones: DeadZones::DEFAULT,
        gains: [CsaGain::G2; 4],
        bond: None,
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
    if let Some(bond) = settings.bond {
        put(&mut r, field::BOND_FLAG, &[1]);
        put(&mut r, field::BOND_PEER.start, &bond.peer);
        put(&mut r, field::BOND_KEY.start, &bond.key);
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
    let bond = match byte(record, field::BOND_FLAG) {
        0 => None,
        1 => {
            let mut peer = [0u8; 6];
            let mut key = [0u8; 16];
            peer.copy_from_slice(record.get(field::BOND_PEER)?);
            key.copy_from_slice(record.get(field::BOND_KEY)?);
            Some(Bond { peer, key })
        }
        _ => return None,
    };
    let settings = Settings {
        modi,
        dead_zones,
        gains,
        bond,
    };
    Some((settings, u32_at(record, field::SEQUENCE.start)))
}

/// `true` if sequence `a` is newer than `b` (wrapping comparison).
#[must_use]
pub fn is_newer(a: u32, b: u32) -> bool {
    // Reinterpreting the wrapped difference as signed is the point.
    #[allow(clippy::cast_possible_wrap)]
    let d = a.wrapping_sub(b) as i32;
    d > 0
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
        (None, None) => None,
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
            bond: Some(Bond {
                peer: [1, 2, 3, 4, 5, 6],
                key: [0xA5; 16],
            }),
        }
    }

    #[test]
    fn record_round_trip() {
        for s in [Settings::DEFAULT, sample()] {
            let r = encode(&s, 77);
            assert_eq!(r[..4], *b"RHS1");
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
            (field::BOND_FLAG, 9),
        ] {
            let mut r = encode(&Settings::DEFAULT, 1);
            r[at] = v;
            let crc = crc32(&r[field::CHECKED]);
            r[field::CRC].copy_from_slice(&crc.to_le_bytes());
            assert_eq!(decode(&r), None);
        }
    }

    #[test]
    fn defaults_on_blank_or_small_nvm() {
        let mut nvm = RamNvm::<128>::new();
        assert_eq!(
            load(&mut nvm),
            Loaded {
                settings: Settings::DEFAULT,
                slot: None
            }
        );
        let mut small = RamNvm::<100>::new();
        assert_eq!(load(&mut small).settings, Settings::DEFAULT);
        assert_eq!(save(&mut small, None, &sample()), Err(SaveError::TooSmall));
    }

    #[test]
    fn saves_alternate_slots() {
        let mut nvm = RamNvm::<128>::new();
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
        let mut nvm = RamNvm::<128>::new();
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
        assert_eq!(WRITES_PER_SAVE, 14);
    }
}
