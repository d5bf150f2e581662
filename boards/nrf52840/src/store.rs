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
//! A host test stores the image through `sequential-storage` on a model of
//! NOR flash cut after every byte of a store (erases included) and finds
//! the old image or the new one each time.
//!
//! The storage task's round: [`WriteBack::snapshot`] takes the image and
//! its generation, the task stores the copy, and [`WriteBack::committed`]
//! clears `pending` unless the core wrote again meanwhile (then the next
//! round stores the newer image).

use roverhat_firmware::hal::{ErrorKind, ErrorType, Nvm, RamNvm};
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
    image: RamNvm<IMAGE_LEN>,
    generation: u32,
    committed: u32,
}

impl WriteBack {
    /// An image with `bytes` as they are on flash (or erased, `0xFF`, when
    /// flash holds none), nothing pending.
    #[must_use]
    pub const fn new(bytes: [u8; IMAGE_LEN]) -> WriteBack {
        WriteBack {
            image: RamNvm::from_bytes(bytes),
            generation: 0,
            committed: 0,
        }
    }

    /// The image to store and its generation.
    #[must_use]
    pub fn snapshot(&self) -> Option<([u8; IMAGE_LEN], u32)> {
        self.pending()
            .then_some((*self.image.as_bytes(), self.generation))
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
        self.image.as_bytes()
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
        self.image.read(offset, buf)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), ErrorKind> {
        self.image.write(offset, data)?;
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

/// The image through `sequential-storage` on a flash that loses power
/// part-way through a store, at every byte.
#[cfg(test)]
mod power_cut {
    use super::*;
    use embedded_storage_async::nor_flash::{
        ErrorType as FlashErrorType, NorFlash, NorFlashErrorKind, ReadNorFlash,
    };
    use sequential_storage::cache::{Cache, Uncached};
    use sequential_storage::map::{MapConfig, MapStorage};
    use std::vec;
    use std::vec::Vec;

    const LEN: usize = (FLASH_RANGE.end - FLASH_RANGE.start) as usize;

    /// NOR flash (writes clear bits, erases set them) of the settings
    /// pages, which dies after `budget` more bytes written (an erase counts
    /// one): the write in progress lands only in part.
    struct Flash {
        mem: Vec<u8>,
        budget: Option<usize>,
        cut_in_erase: bool,
    }

    impl Flash {
        fn at(&self, offset: u32, len: usize) -> Result<usize, NorFlashErrorKind> {
            let i = offset
                .checked_sub(FLASH_RANGE.start)
                .ok_or(NorFlashErrorKind::OutOfBounds)? as usize;
            (i + len <= LEN)
                .then_some(i)
                .ok_or(NorFlashErrorKind::OutOfBounds)
        }

        /// Takes `n` bytes of the budget; how many may still happen.
        fn spend(&mut self, n: usize) -> usize {
            match self.budget.as_mut() {
                None => n,
                Some(b) => {
                    let k = n.min(*b);
                    *b -= k;
                    k
                }
            }
        }

        fn dead(&self) -> bool {
            self.budget == Some(0)
        }
    }

    impl FlashErrorType for Flash {
        type Error = NorFlashErrorKind;
    }

    impl ReadNorFlash for Flash {
        const READ_SIZE: usize = 1;
        async fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
            let i = self.at(offset, bytes.len())?;
            bytes.copy_from_slice(&self.mem[i..i + bytes.len()]);
            Ok(())
        }
        fn capacity(&self) -> usize {
            FLASH_RANGE.end as usize
        }
    }

    impl NorFlash for Flash {
        const WRITE_SIZE: usize = 4;
        const ERASE_SIZE: usize = PAGE as usize;

        async fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
            let i = self.at(from, (to - from) as usize)?;
            for page in (i..i + (to - from) as usize).step_by(PAGE as usize) {
                if self.dead() || self.spend(1) == 0 {
                    // Cut while erasing: half the page erased.
                    self.mem[page..page + PAGE as usize / 2].fill(0xFF);
                    self.cut_in_erase = true;
                    return Err(NorFlashErrorKind::Other);
                }
                self.mem[page..page + PAGE as usize].fill(0xFF);
            }
            Ok(())
        }

        async fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
            let i = self.at(offset, bytes.len())?;
            let n = self.spend(bytes.len());
            for (m, b) in self.mem[i..i + n].iter_mut().zip(bytes) {
                *m &= *b;
            }
            if n < bytes.len() || (self.dead() && n == 0) {
                return Err(NorFlashErrorKind::Other);
            }
            Ok(())
        }
    }

    type Map = MapStorage<u8, Flash, Cache<Uncached, Uncached, Uncached, u8>>;

    fn map(flash: Flash) -> Map {
        MapStorage::new(flash, MapConfig::new(FLASH_RANGE), Cache::new_uncached())
    }

    fn image(n: u8) -> [u8; IMAGE_LEN] {
        let mut i = [0u8; IMAGE_LEN];
        for (k, b) in i.iter_mut().enumerate() {
            *b = n.wrapping_mul(31).wrapping_add(k as u8);
        }
        i
    }

    fn store(m: &mut Map, img: &[u8; IMAGE_LEN]) -> bool {
        let mut buf = [0u8; IMAGE_LEN + 32];
        embassy_futures::block_on(m.store_item(&mut buf, &IMAGE_KEY, img)).is_ok()
    }

    fn fetch(mem: Vec<u8>) -> Option<[u8; IMAGE_LEN]> {
        let mut m = map(Flash {
            mem,
            budget: None,
            cut_in_erase: false,
        });
        let mut buf = [0u8; IMAGE_LEN + 32];
        embassy_futures::block_on(m.fetch_item::<[u8; IMAGE_LEN]>(&mut buf, &IMAGE_KEY))
            .ok()
            .flatten()
    }

    #[test]
    fn a_cut_anywhere_in_a_store_leaves_the_old_image_or_the_new() {
        // Enough stores before the cut that the map wraps its pages, so
        // that the cut store also erases and moves.
        let mut erasing_cuts = 0;
        for before in 1u8..40 {
            let mut m = map(Flash {
                mem: vec![0xFF; LEN],
                budget: None,
                cut_in_erase: false,
            });
            for n in 0..before {
                assert!(store(&mut m, &image(n)));
            }
            let old = image(before - 1);
            let (flash, _) = m.destroy();
            let base = flash.mem;
            let mut cut_points = 0;
            let mut completed = false;
            for budget in 0..20_000 {
                let mut m = map(Flash {
                    mem: base.clone(),
                    budget: Some(budget),
                    cut_in_erase: false,
                });
                let done = store(&mut m, &image(200));
                let (flash, _) = m.destroy();
                erasing_cuts += usize::from(flash.cut_in_erase);
                let back = fetch(flash.mem);
                if done {
                    assert_eq!(back, Some(image(200)), "before {before}, budget {budget}");
                    completed = true;
                    break;
                }
                cut_points += 1;
                assert!(
                    back == Some(old) || back == Some(image(200)),
                    "before {before}, cut after {budget} bytes: neither image"
                );
            }
            assert!(
                completed && cut_points > IMAGE_LEN,
                "before {before}: {cut_points}"
            );
        }
        // Some stores had to make room: cuts hit their erases.
        assert!(erasing_cuts > 0);
    }
}
