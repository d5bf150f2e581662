//! HID report maps of BLE game controllers: where the sticks are (D20).
//!
//! A HID-over-GATT controller publishes a report map (a USB HID report
//! descriptor) and notifies input reports on Report characteristics. In
//! HID over GATT an input report's value carries no report id byte: the
//! id is the Report Reference descriptor of its characteristic. So the
//! offsets found here count from the first byte of the value.
//!
//! [`StickLayout::parse`] walks the descriptor's short items once, keeping
//! the global state (usage page, logical range, report size, count and id,
//! with Push/Pop) and the local usages, and records every Input field of the
//! Generic Desktop page with usage X, Y, Z, Rx, Ry or Rz in the first input
//! report that has X and Y. The left stick is X/Y; the right stick is Rx/Ry
//! when the report has both, else Z/Rz (the two conventions controllers
//! use: Rx/Ry with Z/Rz as triggers, or Z/Rz with the triggers on the
//! Simulation page).
//!
//! [`StickLayout::sticks`] reads one report: each axis is scaled from its
//! logical range onto int16 and Y is negated, so that pushing a stick
//! forward gives a positive value as the core expects ([`StickReport`]).
//!
//! Nothing here panics or indexes unchecked: a short report reads `None`,
//! a malformed descriptor is an [`Error`].

use roverhat_firmware::StickReport;

/// Usage page of Generic Desktop controls.
const PAGE_GENERIC_DESKTOP: u16 = 0x01;
/// Generic Desktop usages of the axes.
const X: u16 = 0x30;
const Y: u16 = 0x31;
const Z: u16 = 0x32;
const RX: u16 = 0x33;
const RY: u16 = 0x34;
const RZ: u16 = 0x35;

/// Local usages kept per main item (descriptors list at most a few).
const MAX_USAGES: usize = 16;
/// Report ids whose bit offsets are tracked at once.
const MAX_REPORTS: usize = 16;
/// Depth of the Push/Pop stack of global items.
const MAX_PUSH: usize = 4;

/// Why a report map was not understood.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Error {
    /// An item runs past the end of the descriptor.
    Truncated,
    /// No input report holds both X and Y of the Generic Desktop page.
    NoSticks,
    /// The input report with X and Y lacks a right stick (Rx/Ry or Z/Rz).
    NoRightStick,
    /// An axis field is wider than 32 bits or has no bits.
    BadField,
    /// Push/Pop nested deeper than the parser keeps, or Pop without Push.
    PushPop,
    /// More report ids than the parser tracks.
    TooManyReports,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Error::Truncated => "report map item runs past its end",
            Error::NoSticks => "no input report with X and Y axes",
            Error::NoRightStick => "no right stick (Rx/Ry or Z/Rz) beside X/Y",
            Error::BadField => "an axis field has 0 or more than 32 bits",
            Error::PushPop => "unbalanced or too deep Push/Pop",
            Error::TooManyReports => "too many report ids",
        })
    }
}

impl core::error::Error for Error {}

/// One axis inside an input report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Axis {
    /// Offset of its first bit from the start of the report value.
    pub bit_offset: u32,
    /// Its width in bits (1..=32).
    pub bits: u8,
    /// Logical minimum.
    pub min: i32,
    /// Logical maximum.
    pub max: i32,
}

impl Axis {
    /// The raw field, sign-extended when the logical range is signed.
    #[must_use]
    pub fn raw(&self, report: &[u8]) -> Option<i64> {
        let mut v: u64 = 0;
        for i in 0..u32::from(self.bits) {
            let bit = self.bit_offset.checked_add(i)?;
            let byte = *report.get(usize::try_from(bit / 8).ok()?)?;
            if byte >> (bit % 8) & 1 == 1 {
                v |= 1 << i;
            }
        }
        let bits = u32::from(self.bits);
        if self.min < 0 && bits < 64 && v >> (bits - 1) & 1 == 1 {
            // Sign-extend a negative value.
            Some(i64::try_from(v).ok()? - (1i64 << bits))
        } else {
            i64::try_from(v).ok()
        }
    }

    /// The field scaled from its logical range onto -32768..=32767 (the
    /// range's middle near 0); values outside the range are clamped.
    #[must_use]
    pub fn read(&self, report: &[u8]) -> Option<i16> {
        let raw = self.raw(report)?;
        let (min, max) = (i64::from(self.min), i64::from(self.max));
        if max <= min {
            return Some(0);
        }
        let v = raw.clamp(min, max) - min;
        let scaled = v * 65535 / (max - min) - 32768;
        i16::try_from(scaled.clamp(-32768, 32767)).ok()
    }
}

/// Where the four stick axes sit in a controller's input report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StickLayout {
    /// The report id of the input report (`None`: the map declares none).
    pub report_id: Option<u8>,
    /// Left stick X.
    pub lx: Axis,
    /// Left stick Y (HID: positive is pulled back).
    pub ly: Axis,
    /// Right stick X.
    pub rx: Axis,
    /// Right stick Y (HID: positive is pulled back).
    pub ry: Axis,
}

#[derive(Debug, Clone, Copy, Default)]
struct Globals {
    page: u16,
    min: i32,
    max: i32,
    size: u32,
    count: u32,
    id: u8,
}

#[derive(Debug, Clone, Copy, Default)]
struct Found {
    x: Option<Axis>,
    y: Option<Axis>,
    z: Option<Axis>,
    rx: Option<Axis>,
    ry: Option<Axis>,
    rz: Option<Axis>,
}

impl Found {
    fn slot(&mut self, usage: u16) -> Option<&mut Option<Axis>> {
        match usage {
            X => Some(&mut self.x),
            Y => Some(&mut self.y),
            Z => Some(&mut self.z),
            RX => Some(&mut self.rx),
            RY => Some(&mut self.ry),
            RZ => Some(&mut self.rz),
            _ => None,
        }
    }
}

fn unsigned(data: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    for (d, s) in b.iter_mut().zip(data) {
        *d = *s;
    }
    u32::from_le_bytes(b)
}

fn signed(data: &[u8]) -> i32 {
    let u = unsigned(data);
    match data.len() {
        1 => i32::from(u as u8 as i8),
        2 => i32::from(u as u16 as i16),
        _ => u as i32,
    }
}

impl StickLayout {
    /// Finds the sticks in report map `map`.
    ///
    /// # Errors
    /// [`Error`] when the map is cut short, nests Push/Pop too deep, or has
    /// no input report with both sticks.
    #[allow(clippy::cast_possible_truncation, clippy::cast_possible_wrap)]
    pub fn parse(map: &[u8]) -> Result<StickLayout, Error> {
        let mut g = Globals::default();
        let mut stack = [Globals::default(); MAX_PUSH];
        let mut depth = 0usize;
        let mut usages = [0u32; MAX_USAGES];
        let mut n_usages = 0usize;
        let mut usage_min: Option<u32> = None;
        let mut usage_max: Option<u32> = None;
        // Bit offsets per report id.
        let mut offsets = [(0u8, 0u32); MAX_REPORTS];
        let mut n_reports = 0usize;
        let mut has_ids = false;
        // The first report with X and Y wins; fields are gathered per id.
        let mut chosen: Option<(u8, Found)> = None;
        let mut candidates = [(0u8, Found::default()); MAX_REPORTS];

        let mut rest = map;
        while let Some((&prefix, tail)) = rest.split_first() {
            if prefix == 0xFE {
                // Long item: size byte, tag byte, data.
                let len = usize::from(*tail.first().ok_or(Error::Truncated)?);
                rest = tail.get(2 + len..).ok_or(Error::Truncated)?;
                continue;
            }
            let len = match prefix & 3 {
                3 => 4,
                n => usize::from(n),
            };
            let data = tail.get(..len).ok_or(Error::Truncated)?;
            rest = tail.get(len..).ok_or(Error::Truncated)?;
            let kind = (prefix >> 2) & 3;
            let tag = prefix >> 4;
            match (kind, tag) {
                // Main items.
                (0, _) => {
                    if tag == 0x8 {
                        // Input.
                        let flags = unsigned(data);
                        let constant = flags & 1 != 0;
                        let variable = flags & 2 != 0;
                        let idx = match offsets
                            .get(..n_reports)
                            .and_then(|o| o.iter().position(|(id, _)| *id == g.id))
                        {
                            Some(i) => i,
                            None => {
                                let slot =
                                    offsets.get_mut(n_reports).ok_or(Error::TooManyReports)?;
                                *slot = (g.id, 0);
                                if let Some(c) = candidates.get_mut(n_reports) {
                                    *c = (g.id, Found::default());
                                }
                                n_reports += 1;
                                n_reports - 1
                            }
                        };
                        let start = offsets.get(idx).map_or(0, |o| o.1);
                        if !constant && variable && g.page == PAGE_GENERIC_DESKTOP {
                            for i in 0..g.count {
                                let usage = match (usage_min, usage_max) {
                                    (Some(lo), Some(hi)) => lo.saturating_add(i).min(hi),
                                    _ => {
                                        let k = (i as usize).min(n_usages.saturating_sub(1));
                                        if n_usages == 0 {
                                            break;
                                        }
                                        usages.get(k).copied().unwrap_or(0)
                                    }
                                };
                                // A 32-bit usage names its own page.
                                let (page, id) = if usage > 0xFFFF {
                                    ((usage >> 16) as u16, usage as u16)
                                } else {
                                    (g.page, usage as u16)
                                };
                                if page != PAGE_GENERIC_DESKTOP {
                                    continue;
                                }
                                let axis = Axis {
                                    bit_offset: start.saturating_add(i.saturating_mul(g.size)),
                                    bits: u8::try_from(g.size).unwrap_or(0),
                                    min: g.min,
                                    max: g.max,
                                };
                                if let Some((_, found)) = candidates.get_mut(idx) {
                                    if let Some(slot) = found.slot(id) {
                                        if slot.is_none() {
                                            *slot = Some(axis);
                                        }
                                    }
                                }
                            }
                        }
                        let bits = g.size.saturating_mul(g.count);
                        if let Some(o) = offsets.get_mut(idx) {
                            o.1 = o.1.saturating_add(bits);
                        }
                        if chosen.is_none() {
                            if let Some((id, found)) = candidates.get(idx) {
                                if found.x.is_some() && found.y.is_some() {
                                    chosen = Some((*id, *found));
                                }
                            }
                        } else if let (Some((cid, cf)), Some((id, found))) =
                            (chosen.as_mut(), candidates.get(idx))
                        {
                            if cid == id {
                                *cf = *found;
                            }
                        }
                    }
                    // Every main item ends the local items.
                    n_usages = 0;
                    usage_min = None;
                    usage_max = None;
                }
                // Global items.
                (1, 0x0) => g.page = unsigned(data) as u16,
                (1, 0x1) => g.min = signed(data),
                (1, 0x2) => {
                    // A maximum is signed only when the minimum is.
                    g.max = if g.min < 0 {
                        signed(data)
                    } else {
                        unsigned(data).min(i32::MAX as u32) as i32
                    };
                }
                (1, 0x7) => g.size = unsigned(data),
                (1, 0x8) => {
                    g.id = unsigned(data) as u8;
                    has_ids = true;
                }
                (1, 0x9) => g.count = unsigned(data),
                (1, 0xA) => {
                    *stack.get_mut(depth).ok_or(Error::PushPop)? = g;
                    depth += 1;
                }
                (1, 0xB) => {
                    depth = depth.checked_sub(1).ok_or(Error::PushPop)?;
                    g = *stack.get(depth).ok_or(Error::PushPop)?;
                }
                // Local items.
                (2, 0x0) => {
                    if let Some(slot) = usages.get_mut(n_usages) {
                        *slot = unsigned(data);
                        n_usages += 1;
                    }
                }
                (2, 0x1) => usage_min = Some(unsigned(data)),
                (2, 0x2) => usage_max = Some(unsigned(data)),
                _ => {}
            }
        }

        let (id, f) = chosen.ok_or(Error::NoSticks)?;
        let (lx, ly) = match (f.x, f.y) {
            (Some(x), Some(y)) => (x, y),
            _ => return Err(Error::NoSticks),
        };
        let (rx, ry) = match (f.rx, f.ry, f.z, f.rz) {
            (Some(rx), Some(ry), _, _) => (rx, ry),
            (_, _, Some(z), Some(rz)) => (z, rz),
            _ => return Err(Error::NoRightStick),
        };
        for a in [lx, ly, rx, ry] {
            if a.bits == 0 || a.bits > 32 {
                return Err(Error::BadField);
            }
        }
        Ok(StickLayout {
            report_id: has_ids.then_some(id),
            lx,
            ly,
            rx,
            ry,
        })
    }

    /// The sticks of one input report value (without a report id byte), Y
    /// negated so that forward is positive; `None` if the report is too
    /// short for any axis.
    #[must_use]
    pub fn sticks(&self, report: &[u8]) -> Option<StickReport> {
        let up = |a: &Axis| a.read(report).map(|v| v.saturating_neg());
        Some(StickReport {
            lx: self.lx.read(report)?,
            ly: up(&self.ly)?,
            rx: self.rx.read(report)?,
            ry: up(&self.ry)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal gamepad: report id 1, four signed 8-bit axes X, Y, Rx, Ry.
    const SMALL: [u8; 28] = [
        0x05, 0x01, 0x09, 0x05, 0xA1, 0x01, 0x85, 0x01, 0x09, 0x30, 0x09, 0x31, 0x09, 0x33, 0x09,
        0x34, 0x15, 0x81, 0x25, 0x7F, 0x75, 0x08, 0x95, 0x04, 0x81, 0x02, 0xC0, 0x00,
    ];

    #[test]
    fn signed_axes_and_y_up() {
        let l = StickLayout::parse(&SMALL).unwrap();
        assert_eq!(l.report_id, Some(1));
        assert_eq!(l.ry.bit_offset, 24);
        assert_eq!((l.lx.min, l.lx.max), (-127, 127));
        let s = l.sticks(&[0x7F, 0x81, 0x00, 0x7F]).unwrap();
        assert_eq!(s.lx, 32767);
        // Y pulled fully forward (HID -127) reads +32767 after negation.
        assert_eq!(s.ly, 32767);
        assert_eq!(s.ry, -32767);
        assert!(s.rx.abs() <= 129, "{}", s.rx);
        assert_eq!(l.sticks(&[0; 3]), None);
    }

    #[test]
    fn every_prefix_of_a_map_is_an_error_or_a_layout_never_a_panic() {
        for n in 0..SMALL.len() {
            let _ = StickLayout::parse(&SMALL[..n]);
        }
        assert_eq!(StickLayout::parse(&SMALL[..10]), Err(Error::NoSticks));
        assert_eq!(StickLayout::parse(&[0x27, 0xFF]), Err(Error::Truncated));
        assert_eq!(StickLayout::parse(&[0xB4]), Err(Error::PushPop));
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        let mut x: u32 = 0x1234_5678;
        for _ in 0..2000 {
            let mut buf = [0u8; 64];
            for b in &mut buf {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                *b = x as u8;
            }
            if let Ok(l) = StickLayout::parse(&buf) {
                let _ = l.sticks(&buf);
            }
        }
    }
}
