//! What survives a system reset: the settings NVM (D18) and the cause of
//! the last software reset, in a RAM region that the runtime neither zeroes
//! nor initialises (cortex-m-rt's `.uninit` section).
//!
//! SYSRESETREQ restarts the CPU and the peripherals but leaves RAM as it
//! was, so the region keeps its bytes across the resets of D10 and D12.
//! A restart of QEMU starts with zeroed RAM: the magic word is then wrong,
//! the NVM is erased (`0xFF`) and the settings are the defaults.

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use roverhat_firmware::hal::{ErrorKind, ErrorType, Nvm};
use roverhat_firmware::settings::NVM_MIN_CAPACITY;
use roverhat_firmware::ResetCause;

/// Bytes of NVM: what the settings store needs.
pub const NVM_LEN: usize = NVM_MIN_CAPACITY;
const MAGIC: u32 = 0x524F_5652; // "ROVR"

/// The region's layout. Only integers and bytes: every bit pattern is a
/// value, so whatever a cold start leaves there is safe to read.
#[repr(C)]
struct Region {
    magic: u32,
    /// A [`ResetCause`] code, or 0 for none.
    cause: u32,
    nvm: [u8; NVM_LEN],
}

#[link_section = ".uninit.roverhat"]
static mut REGION: MaybeUninit<Region> = MaybeUninit::uninit();

/// The region, taken once at boot.
pub struct Persistent {
    region: &'static mut Region,
}

impl Persistent {
    /// Takes the region; erases it when its magic word says it holds
    /// nothing of ours (a cold start). Returns it and the cause of the
    /// software reset that led here, if there was one.
    ///
    /// # Safety
    /// Call once, before anything else touches the region.
    pub unsafe fn take() -> (Persistent, Option<ResetCause>) {
        // SAFETY: called once (the caller's contract), so this is the only
        // reference to REGION. Region is plain integers, for which any bits
        // the RAM holds are valid; the volatile read keeps the compiler from
        // assuming the memory is uninitialised.
        let region = unsafe {
            let p = addr_of_mut!(REGION).cast::<Region>();
            let magic = core::ptr::read_volatile(addr_of_mut!((*p).magic));
            if magic != MAGIC {
                p.write(Region {
                    magic: MAGIC,
                    cause: 0,
                    nvm: [0xFF; NVM_LEN],
                });
            }
            &mut *p
        };
        let cause = decode(region.cause);
        region.cause = 0;
        (Persistent { region }, cause)
    }

    /// Records why the next boot happens (read back by [`Persistent::take`]).
    pub fn set_cause(&mut self, cause: ResetCause) {
        self.region.cause = encode(cause);
    }
}

fn encode(cause: ResetCause) -> u32 {
    match cause {
        ResetCause::PowerOn => 1,
        ResetCause::External => 2,
        ResetCause::SystemReset => 3,
        ResetCause::SettingsChanged => 4,
    }
}

fn decode(code: u32) -> Option<ResetCause> {
    Some(match code {
        1 => ResetCause::PowerOn,
        2 => ResetCause::External,
        3 => ResetCause::SystemReset,
        4 => ResetCause::SettingsChanged,
        _ => return None,
    })
}

impl ErrorType for Persistent {
    type Error = ErrorKind;
}

impl Nvm for Persistent {
    fn capacity(&self) -> usize {
        NVM_LEN
    }

    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), ErrorKind> {
        let end = offset.checked_add(buf.len()).ok_or(ErrorKind::OutOfRange)?;
        let src = self
            .region
            .nvm
            .get(offset..end)
            .ok_or(ErrorKind::OutOfRange)?;
        buf.copy_from_slice(src);
        Ok(())
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), ErrorKind> {
        let end = offset
            .checked_add(data.len())
            .ok_or(ErrorKind::OutOfRange)?;
        let dst = self
            .region
            .nvm
            .get_mut(offset..end)
            .ok_or(ErrorKind::OutOfRange)?;
        dst.copy_from_slice(data);
        Ok(())
    }
}
