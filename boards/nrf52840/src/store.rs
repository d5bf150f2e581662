//! The settings on flash: a write-back image the core writes, committed
//! whole by a storage task.
//!
//! The core's settings store (D18, two CRC-checked slots) wants an NVM it
//! can write a few bytes at a time and read back at once. The nRF52840's
//! flash is erase-before-write, and with the radio running every erase and
//! write waits for a timeslot of the radio scheduler (`nrf_mpsl::Flash`,
//! async). So the board gives the core a [`WriteBack`] image of
//! [`IMAGE_LEN`] bytes in RAM: the core's writes land in it and read back
//! at once, and [`WriteBack::pending`] stays `true` until the storage task
//! has stored the image in flash, as one item of a `sequential-storage`
//! map (whose items survive a power cut whole or not at all: the old image
//! or the new one). The core holds the power-on reset that applies new
//! settings until the commit (`hal::Nvm::pending`), so a settings change
//! is on flash before it takes effect.
//!
//! The storage task's round: [`WriteBack::snapshot`] takes the image and
//! its generation, the task stores the copy, and [`WriteBack::committed`]
//! clears `pending` unless the core wrote again meanwhile (then the next
//! round stores the newer image).

use roverhat_firmware::hal::{ErrorKind, ErrorType, Nvm};
use roverhat_firmware::settings::NVM_MIN_CAPACITY;

/// Bytes of the image: the settings store's two slots.
pub const IMAGE_LEN: usize = NVM_MIN_CAPACITY;
/// The map key of the image.
pub const IMAGE_KEY: u8 = 1;
/// Flash page size, bytes.
pub const PAGE: u32 = 4096;
/// The flash range of the settings map: four pages below 0xF4000, where
/// neither the image (linked below it, `memory-probe.x`) nor a UF2 bootloader
/// (from 0xF4000 up) lies.
pub const FLASH_RANGE: core::ops::Range<u32> = 0x000F_0000..0x000F_4000;

/// The write-back image.
#[derive(Debug, Clone)]
pub struct WriteBack {
    image: [u8; IMAGE_LEN],
    generation: u32,
    committed: u32,
}

impl WriteBack {
    /// An image with `bytes` as they are on flash (or erased, `0xFF`, when
    /// flash holds none), nothing pending.
    #[must_use]
    pub const fn new(bytes: [u8; IMAGE_LEN]) -> WriteBack {
        WriteBack {
            image: bytes,
            generation: 0,
            committed: 0,
        }
    }

    /// The image to store and its generation.
    #[must_use]
    pub fn snapshot(&self) -> Option<([u8; IMAGE_LEN], u32)> {
        self.pending().then_some((self.image, self.generation))
    }

    /// The storage task stored the snapshot of `generation`.
    pub fn committed(&mut self, generation: u32) {
        // Generations only grow: an older commit never hides a newer write.
        if generation.wrapping_sub(self.committed) <= self.generation.wrapping_sub(self.committed) {
            self.committed = generation;
        }
    }

    /// The image as it is now.
    #[must_use]
    pub fn image(&self) -> &[u8; IMAGE_LEN] {
        &self.image
    }
}

impl ErrorType for WriteBack {
    type Error = ErrorKind;
}

impl Nvm for WriteBack {
    fn capacity(&self) -> usize {
        IMAGE_LEN
    }

    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), ErrorKind> {
        let end = offset.checked_add(buf.len()).ok_or(ErrorKind::OutOfRange)?;
        let src = self.image.get(offset..end).ok_or(ErrorKind::OutOfRange)?;
        buf.copy_from_slice(src);
        Ok(())
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), ErrorKind> {
        let end = offset
            .checked_add(data.len())
            .ok_or(ErrorKind::OutOfRange)?;
        let dst = self
            .image
            .get_mut(offset..end)
            .ok_or(ErrorKind::OutOfRange)?;
        dst.copy_from_slice(data);
        self.generation = self.generation.wrapping_add(1);
        Ok(())
    }

    fn pending(&self) -> bool {
        self.generation != self.committed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat_firmware::settings::{self, Settings};

    #[test]
    fn writes_read_back_at_once_and_pend_until_committed() {
        let mut wb = WriteBack::new([0xFF; IMAGE_LEN]);
        assert!(!wb.pending());
        assert_eq!(wb.snapshot(), None);
        let mut s = Settings::DEFAULT;
        s.dead_zones.left_x = 321;
        let slot = settings::save(&mut wb, None, &s).unwrap();
        assert!(wb.pending());
        assert_eq!(settings::load(&mut wb).settings, s);
        let (image, generation) = wb.snapshot().unwrap();
        // A write after the snapshot: its commit does not clear pending.
        s.dead_zones.left_x = 322;
        settings::save(&mut wb, Some(slot), &s).unwrap();
        wb.committed(generation);
        assert!(wb.pending());
        // The flash copy holds the first record whole.
        let mut flash = WriteBack::new(image);
        assert_eq!(settings::load(&mut flash).settings.dead_zones.left_x, 321);
        let (_, g2) = wb.snapshot().unwrap();
        wb.committed(g2);
        assert!(!wb.pending());
        // A late report of the old commit changes nothing.
        wb.committed(generation);
        assert!(!wb.pending());
    }

    #[test]
    fn bounds() {
        let mut wb = WriteBack::new([0xFF; IMAGE_LEN]);
        assert_eq!(wb.write(IMAGE_LEN - 2, &[0; 4]), Err(ErrorKind::OutOfRange));
        assert_eq!(wb.read(usize::MAX, &mut [0; 2]), Err(ErrorKind::OutOfRange));
        assert!(!wb.pending());
    }

    #[test]
    fn flash_range_is_whole_pages_below_the_bootloader() {
        const {
            assert!(FLASH_RANGE.start.is_multiple_of(PAGE));
            assert!(FLASH_RANGE.end.is_multiple_of(PAGE));
            assert!(FLASH_RANGE.end <= 0xF4000);
        }
        // sequential-storage needs two pages at least; four leave room for
        // many images before an erase.
        assert_eq!((FLASH_RANGE.end - FLASH_RANGE.start) / PAGE, 4);
        // The image and its map header fit a page many times over.
        assert!(IMAGE_LEN * 4 < PAGE as usize);
    }
}
