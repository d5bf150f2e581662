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
    // Eight bytes at a time, folded at the end (XOR is associative).
    let words = data.chunks_exact(8);
    let rest = words.remainder();
    let wide = words.fold(0u64, |acc, w| {
        acc ^ u64::from_le_bytes(<[u8; 8]>::try_from(w).unwrap_or([0; 8]))
    });
    let wide = wide ^ (wide >> 32);
    let wide = wide ^ (wide >> 16);
    let wide = wide ^ (wide >> 8);
    #[allow(clippy::cast_possible_truncation)]
    let folded = wide as u8;
    rest.iter().fold(folded, |acc, b| acc ^ b)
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
