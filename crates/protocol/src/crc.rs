//! The 8-bit XOR checksum of the UART frames (D1).
//!
//! The checksum covers everything after the 4-byte preamble and before the
//! checksum byte itself: bytes 4..=25 of a command frame, bytes 4..=37 of a
//! response frame.

/// XOR of all bytes of `data`.
///
/// ```
/// assert_eq!(roverhat_protocol::crc::xor8(&[0x05, 0x00, 0x32, 0x9C]), 0xAB);
/// ```
#[must_use]
pub fn xor8(data: &[u8]) -> u8 {
    data.iter().fold(0, |acc, b| acc ^ b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_is_zero() {
        assert_eq!(xor8(&[]), 0);
    }

    #[test]
    fn self_cancelling() {
        assert_eq!(xor8(&[0x5A, 0x5A]), 0);
        assert_eq!(xor8(&[0x13, 0x64, 0x64, 0x64, 0x64]), 0x13);
    }
}
