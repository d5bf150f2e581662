//! CRC-32 (IEEE 802.3, reflected, as zlib and Ethernet use) for the NVM
//! records (D18).
//!
//! A bitwise loop: eight shifts a byte, no table, so it costs a few dozen
//! bytes of flash. Settings records are a few dozen bytes and are checked at
//! boot and after each write, so speed does not matter.

const POLY: u32 = 0xEDB8_8320;

/// The CRC-32 of `data`.
///
/// ```
/// assert_eq!(roverhat_firmware::crc32::crc32(b"123456789"), 0xCBF4_3926);
/// ```
#[must_use]
pub fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (POLY & mask);
        }
    }
    !crc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_values() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b"a"), 0xE8B7_BE43);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }
}
