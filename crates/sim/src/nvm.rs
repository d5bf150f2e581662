//! The board's settings memory: a byte store that survives restarts.
//!
//! [`FileNvm`] keeps the bytes in a file, so settings written by one run of
//! the twin are there at the next, as they would be in the board's flash.
//! Every write goes to the file and is flushed to the disk (`fdatasync`)
//! before [`FileNvm::write`] returns: a twin killed by SIGKILL right after a
//! write keeps it. [`MemNvm`] is the same store in memory, for tests and
//! throw-away runs. [`Nvm`] is either, behind one type.
//!
//! Erased memory reads `0xFF`. A new (or empty) file becomes an erased
//! store. An existing file is used only if it is a settings image: exactly
//! the store's size, and either holding a settings record the firmware
//! reads (D18) or blank (erased, or a first save cut short). Anything else
//! (a text file given to `--nvm` by mistake, a file of another size) is
//! refused with [`NvmError::NotAnImage`] and left as it was, unless
//! [`FileNvm::open_overwrite`] is asked to replace it. The directory the
//! file lives in must exist: only [`FileNvm::open_default`] creates its
//! own (`roverhat/` under the data directory).
//!
//! The store is byte-addressed and rewritable (EEPROM semantics): any byte
//! can be written again without an erase. Accesses past the end fail with
//! [`NvmError::OutOfRange`] and change nothing.
//!
//! ```
//! use roverhat_sim::nvm::MemNvm;
//!
//! # fn main() -> Result<(), roverhat_sim::nvm::NvmError> {
//! let mut nvm = MemNvm::new(64);
//! nvm.write(4, &[1, 2, 3])?;
//! let mut buf = [0; 5];
//! nvm.read(3, &mut buf)?;
//! assert_eq!(buf, [0xFF, 1, 2, 3, 0xFF]);
//! # Ok(())
//! # }
//! ```

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Default size of the store, bytes: one 4 KiB flash page.
pub const DEFAULT_CAPACITY: usize = 4096;

/// The value of an erased byte.
pub const ERASED: u8 = 0xFF;

/// File name of the default store, under the user's data directory.
pub const DEFAULT_FILE: &str = "sim-nvm.bin";

/// Why an NVM access failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NvmError {
    /// The access reaches past the end of the store.
    #[error("NVM access of {len} bytes at offset {offset} is past the end ({capacity} bytes)")]
    OutOfRange {
        /// First byte asked for.
        offset: usize,
        /// Number of bytes.
        len: usize,
        /// Size of the store.
        capacity: usize,
    },
    /// The backing file could not be read, written or flushed.
    #[error("NVM file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: io::Error,
    },
    /// The file's directory does not exist (it is never created).
    #[error("NVM file {path}: the directory {dir} does not exist (create it, or name a file in an existing directory)")]
    NoDirectory {
        /// The file.
        path: PathBuf,
        /// Its missing directory.
        dir: PathBuf,
    },
    /// The file exists but is not a settings image; it was left unchanged.
    #[error("NVM file {path} is not a settings image of the twin ({why}); it was left unchanged: name another file, or pass --nvm-overwrite to replace it")]
    NotAnImage {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
    /// No default location: neither `$XDG_DATA_HOME` nor a home directory.
    #[error(
        "no data directory for the NVM file (set $XDG_DATA_HOME or $HOME, or pass --nvm PATH)"
    )]
    NoDataDir,
}

fn check(offset: usize, len: usize, capacity: usize) -> Result<(), NvmError> {
    match offset.checked_add(len) {
        Some(end) if end <= capacity => Ok(()),
        _ => Err(NvmError::OutOfRange {
            offset,
            len,
            capacity,
        }),
    }
}

/// The default store path: `$XDG_DATA_HOME/roverhat/sim-nvm.bin`, else
/// the platform's data directory (`~/.local/share/roverhat/sim-nvm.bin` on
/// Linux).
///
/// # Errors
/// [`NvmError::NoDataDir`] when neither is known.
pub fn default_path() -> Result<PathBuf, NvmError> {
    let from_env = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute());
    let base = from_env
        .or_else(dirs::data_dir)
        .ok_or(NvmError::NoDataDir)?;
    Ok(base.join("roverhat").join(DEFAULT_FILE))
}

/// Whether `bytes` (a whole file) is a settings image for a store of
/// `capacity` bytes: exactly that long, and either holding a settings
/// record the firmware reads (either layout, D18) or blank: past the two
/// settings slots every byte erased, and each slot starting with an erased
/// or zeroed magic (a first save cut short by a power cut).
///
/// # Errors
/// What is wrong with the image, in words.
pub fn check_image(bytes: &[u8], capacity: usize) -> Result<(), String> {
    use roverhat_firmware::settings;
    if bytes.len() != capacity {
        let found = if bytes.len() > capacity {
            format!("more than {capacity}")
        } else {
            bytes.len().to_string()
        };
        return Err(format!("it holds {found} bytes, an image {capacity}"));
    }
    let mut store = Nvm::Memory(MemNvm::from_bytes(bytes.to_vec()));
    if settings::load(&mut store).slot.is_some() {
        return Ok(());
    }
    let tail_erased = bytes
        .get(settings::NVM_MIN_CAPACITY..)
        .is_some_and(|t| t.iter().all(|&b| b == ERASED));
    let magic_blank = |at: usize| {
        bytes
            .get(at..at + 4)
            .is_some_and(|m| m == [ERASED; 4] || m == [0; 4])
    };
    if tail_erased && magic_blank(0) && magic_blank(settings::SLOT_LEN) {
        Ok(())
    } else {
        Err("no settings record, and not blank".into())
    }
}

/// An NVM store in memory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MemNvm {
    bytes: Vec<u8>,
}

impl MemNvm {
    /// An erased store of `capacity` bytes.
    #[must_use]
    pub fn new(capacity: usize) -> MemNvm {
        MemNvm {
            bytes: vec![ERASED; capacity],
        }
    }

    /// A store holding `bytes`.
    #[must_use]
    pub fn from_bytes(bytes: Vec<u8>) -> MemNvm {
        MemNvm { bytes }
    }

    /// Size in bytes.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.bytes.len()
    }

    /// The whole contents.
    #[must_use]
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Fills `buf` from `offset`.
    ///
    /// # Errors
    /// [`NvmError::OutOfRange`] past the end.
    pub fn read(&self, offset: usize, buf: &mut [u8]) -> Result<(), NvmError> {
        check(offset, buf.len(), self.bytes.len())?;
        if let Some(src) = self.bytes.get(offset..offset + buf.len()) {
            buf.copy_from_slice(src);
        }
        Ok(())
    }

    /// Writes `data` at `offset`.
    ///
    /// # Errors
    /// [`NvmError::OutOfRange`] past the end.
    pub fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), NvmError> {
        check(offset, data.len(), self.bytes.len())?;
        if let Some(dst) = self.bytes.get_mut(offset..offset + data.len()) {
            dst.copy_from_slice(data);
        }
        Ok(())
    }

    /// Sets every byte to [`ERASED`].
    pub fn erase(&mut self) {
        self.bytes.fill(ERASED);
    }
}

/// An NVM store backed by a file, flushed to disk on every write.
#[derive(Debug)]
pub struct FileNvm {
    path: PathBuf,
    file: File,
    cache: MemNvm,
}

impl FileNvm {
    /// Opens the store at `path` with `capacity` bytes, creating the file
    /// (erased) if it does not exist or is empty. An existing file must be
    /// a settings image ([`check_image`]).
    ///
    /// # Errors
    /// [`NvmError::NoDirectory`] if the file's directory does not exist,
    /// [`NvmError::NotAnImage`] for a file that is not a settings image
    /// (left unchanged), [`NvmError::Io`] if the file cannot be created,
    /// read or written.
    pub fn open(path: impl AsRef<Path>, capacity: usize) -> Result<FileNvm, NvmError> {
        FileNvm::open_with(path.as_ref(), capacity, false)
    }

    /// [`FileNvm::open`], but a file that is not a settings image is
    /// replaced by an erased store instead of being refused.
    ///
    /// # Errors
    /// [`NvmError::NoDirectory`] or [`NvmError::Io`].
    pub fn open_overwrite(path: impl AsRef<Path>, capacity: usize) -> Result<FileNvm, NvmError> {
        FileNvm::open_with(path.as_ref(), capacity, true)
    }

    fn open_with(path: &Path, capacity: usize, overwrite: bool) -> Result<FileNvm, NvmError> {
        let path = path.to_path_buf();
        let io = |source| NvmError::Io {
            path: path.clone(),
            source,
        };
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            if !dir.is_dir() {
                return Err(NvmError::NoDirectory {
                    path: path.clone(),
                    dir: dir.to_path_buf(),
                });
            }
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        let limit = u64::try_from(capacity)
            .unwrap_or(u64::MAX)
            .saturating_add(1);
        let mut bytes = Vec::with_capacity(capacity);
        (&mut file)
            .take(limit)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        let fresh = bytes.is_empty();
        if !fresh {
            if let Err(why) = check_image(&bytes, capacity) {
                if !overwrite {
                    return Err(NvmError::NotAnImage { path, why });
                }
                bytes.clear();
            }
        }
        if bytes.is_empty() {
            bytes = vec![ERASED; capacity];
            file.set_len(0)
                .and_then(|()| file.seek(SeekFrom::Start(0)))
                .and_then(|_| file.write_all(&bytes))
                .and_then(|()| file.sync_all())
                .map_err(io)?;
        }
        Ok(FileNvm {
            path,
            file,
            cache: MemNvm::from_bytes(bytes),
        })
    }

    /// Opens the store at [`default_path`].
    ///
    /// # Errors
    /// [`NvmError::NoDataDir`] or [`FileNvm::open`]'s.
    pub fn open_default(capacity: usize) -> Result<FileNvm, NvmError> {
        let path = default_path()?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|source| NvmError::Io {
                path: path.clone(),
                source,
            })?;
        }
        FileNvm::open(path, capacity)
    }

    /// The backing file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Size in bytes.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.cache.capacity()
    }

    /// The whole contents.
    #[must_use]
    pub fn as_bytes(&self) -> &[u8] {
        self.cache.as_bytes()
    }

    /// Fills `buf` from `offset` (served from memory: the file always holds
    /// the same bytes).
    ///
    /// # Errors
    /// [`NvmError::OutOfRange`] past the end.
    pub fn read(&self, offset: usize, buf: &mut [u8]) -> Result<(), NvmError> {
        self.cache.read(offset, buf)
    }

    /// Writes `data` at `offset` to the file and flushes it to disk before
    /// returning. On an I/O error the in-memory copy is left as it was.
    ///
    /// # Errors
    /// [`NvmError::OutOfRange`] past the end, [`NvmError::Io`] if the file
    /// write or flush fails.
    pub fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), NvmError> {
        check(offset, data.len(), self.cache.capacity())?;
        let at = u64::try_from(offset).unwrap_or(u64::MAX);
        self.file
            .seek(SeekFrom::Start(at))
            .and_then(|_| self.file.write_all(data))
            .and_then(|()| self.file.sync_data())
            .map_err(|source| NvmError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.cache.write(offset, data)
    }

    /// Sets every byte to [`ERASED`], in the file too.
    ///
    /// # Errors
    /// [`NvmError::Io`] if the file write fails.
    pub fn erase(&mut self) -> Result<(), NvmError> {
        let erased = vec![ERASED; self.capacity()];
        self.write(0, &erased)
    }
}

/// A file-backed or in-memory store, behind one type.
#[derive(Debug)]
pub enum Nvm {
    /// Persisted in a file.
    File(FileNvm),
    /// In memory only.
    Memory(MemNvm),
}

impl Nvm {
    /// Size in bytes.
    #[must_use]
    pub fn capacity(&self) -> usize {
        match self {
            Nvm::File(f) => f.capacity(),
            Nvm::Memory(m) => m.capacity(),
        }
    }

    /// The whole contents.
    #[must_use]
    pub fn as_bytes(&self) -> &[u8] {
        match self {
            Nvm::File(f) => f.as_bytes(),
            Nvm::Memory(m) => m.as_bytes(),
        }
    }

    /// Fills `buf` from `offset`.
    ///
    /// # Errors
    /// [`NvmError::OutOfRange`] past the end.
    pub fn read(&self, offset: usize, buf: &mut [u8]) -> Result<(), NvmError> {
        match self {
            Nvm::File(f) => f.read(offset, buf),
            Nvm::Memory(m) => m.read(offset, buf),
        }
    }

    /// Writes `data` at `offset` (durably, for a file).
    ///
    /// # Errors
    /// [`NvmError::OutOfRange`] past the end, [`NvmError::Io`] for a file.
    pub fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), NvmError> {
        match self {
            Nvm::File(f) => f.write(offset, data),
            Nvm::Memory(m) => m.write(offset, data),
        }
    }
}

impl From<FileNvm> for Nvm {
    fn from(f: FileNvm) -> Nvm {
        Nvm::File(f)
    }
}

impl From<MemNvm> for Nvm {
    fn from(m: MemNvm) -> Nvm {
        Nvm::Memory(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("roverhat-sim-nvm-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn memory_bounds_and_erased_state() {
        let mut m = MemNvm::new(16);
        let mut buf = [0u8; 16];
        m.read(0, &mut buf).unwrap();
        assert_eq!(buf, [ERASED; 16]);
        m.write(14, &[1, 2]).unwrap();
        assert!(matches!(
            m.write(15, &[1, 2]),
            Err(NvmError::OutOfRange {
                offset: 15,
                len: 2,
                capacity: 16
            })
        ));
        assert!(m.read(usize::MAX, &mut [0]).is_err());
        assert!(m.write(16, &[]).is_ok());
        assert_eq!(&m.as_bytes()[14..], &[1, 2]);
        m.erase();
        assert_eq!(m.as_bytes(), &[ERASED; 16]);
    }

    #[test]
    fn file_survives_reopen() {
        let dir = temp_dir("reopen");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("nvm.bin");
        {
            let mut f = FileNvm::open(&path, DEFAULT_CAPACITY).unwrap();
            assert_eq!(f.as_bytes(), &[ERASED; DEFAULT_CAPACITY][..]);
            f.write(8, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap();
            assert!(f.write(DEFAULT_CAPACITY - 1, &[0, 0]).is_err());
        }
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 4096);
        let f = FileNvm::open(&path, DEFAULT_CAPACITY).unwrap();
        let mut buf = [0u8; 6];
        f.read(7, &mut buf).unwrap();
        assert_eq!(buf, [0xFF, 0xDE, 0xAD, 0xBE, 0xEF, 0xFF]);
        // A store of another size is not this file's.
        drop(f);
        let e = FileNvm::open(&path, 8192).unwrap_err();
        assert!(
            e.to_string().contains("holds 4096 bytes, an image 8192"),
            "{e}"
        );
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 4096);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A file that is not a settings image is refused and left as it was;
    /// told to overwrite, the store replaces it.
    #[test]
    fn a_text_file_is_refused_unchanged_unless_overwritten() {
        let dir = temp_dir("text");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("notes.txt");
        let text = b"shopping: milk, eggs\n".repeat(10);
        std::fs::write(&path, &text).unwrap();
        let e = FileNvm::open(&path, DEFAULT_CAPACITY).unwrap_err();
        assert!(matches!(e, NvmError::NotAnImage { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("notes.txt") && msg.contains("--nvm-overwrite"),
            "{msg}"
        );
        assert!(msg.contains("left unchanged"), "{msg}");
        assert_eq!(std::fs::read(&path).unwrap(), text);
        // Of the right size but text all the same.
        let page: Vec<u8> = text
            .iter()
            .copied()
            .cycle()
            .take(DEFAULT_CAPACITY)
            .collect();
        std::fs::write(&path, &page).unwrap();
        let e = FileNvm::open(&path, DEFAULT_CAPACITY).unwrap_err();
        assert!(e.to_string().contains("no settings record"), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), page);
        // Overwritten on request: an erased store.
        let f = FileNvm::open_overwrite(&path, DEFAULT_CAPACITY).unwrap();
        assert_eq!(f.as_bytes(), &[ERASED; DEFAULT_CAPACITY][..]);
        assert_eq!(
            std::fs::read(&path).unwrap(),
            vec![ERASED; DEFAULT_CAPACITY]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_directory_is_an_error_and_not_created() {
        let dir = temp_dir("nodir");
        let path = dir.join("sub").join("nvm.bin");
        let e = FileNvm::open(&path, DEFAULT_CAPACITY).unwrap_err();
        assert!(matches!(e, NvmError::NoDirectory { .. }), "{e}");
        assert!(e.to_string().contains("does not exist"), "{e}");
        let e = FileNvm::open_overwrite(&path, DEFAULT_CAPACITY).unwrap_err();
        assert!(matches!(e, NvmError::NoDirectory { .. }), "{e}");
        assert!(!dir.exists(), "no directory was made");
    }

    /// An image with a settings record, an empty file (as `mktemp` makes)
    /// and a first save cut short after its magic was zeroed are all
    /// settings images.
    #[test]
    fn what_counts_as_an_image() {
        use roverhat_firmware::settings::{self, Settings, SLOT_LEN};
        let mut image = vec![ERASED; DEFAULT_CAPACITY];
        let mut s = Settings::DEFAULT;
        s.dead_zones.left_y = 500;
        let record = settings::encode(&s, 3);
        image[SLOT_LEN..SLOT_LEN + record.len()].copy_from_slice(&record);
        assert_eq!(check_image(&image, DEFAULT_CAPACITY), Ok(()));
        // The record's checksum broken, the magic still there: not blank.
        image[SLOT_LEN + 10] ^= 1;
        assert!(check_image(&image, DEFAULT_CAPACITY).is_err());
        // A first save cut short: magic zeroed, part of the body written.
        image[SLOT_LEN..SLOT_LEN + 4].fill(0);
        assert_eq!(check_image(&image, DEFAULT_CAPACITY), Ok(()));
        // Past the slots the firmware never writes.
        image[settings::NVM_MIN_CAPACITY + 7] = 0;
        assert!(check_image(&image, DEFAULT_CAPACITY).is_err());
        assert!(check_image(&[], DEFAULT_CAPACITY).is_err());

        let dir = temp_dir("empty");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("nvm.bin");
        std::fs::write(&path, b"").unwrap();
        let f = FileNvm::open(&path, DEFAULT_CAPACITY).unwrap();
        assert_eq!(f.as_bytes(), &[ERASED; DEFAULT_CAPACITY][..]);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 4096);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn write_reaches_the_file_before_returning() {
        let dir = temp_dir("durable");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("nvm.bin");
        let mut f = FileNvm::open(&path, 64).unwrap();
        f.write(1, &[7, 7]).unwrap();
        // Read the file behind the store's back while it is still open.
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(&on_disk[..4], &[0xFF, 7, 7, 0xFF]);
        f.erase().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), vec![ERASED; 64]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn enum_dispatch() {
        let mut n = Nvm::from(MemNvm::new(8));
        n.write(0, &[1]).unwrap();
        let mut b = [0];
        n.read(0, &mut b).unwrap();
        assert_eq!((b[0], n.capacity(), n.as_bytes()[1]), (1, 8, ERASED));
    }

    #[test]
    fn unopenable_file_is_an_io_error() {
        let dir = temp_dir("bad");
        std::fs::create_dir_all(dir.join("is-a-dir")).unwrap();
        let e = FileNvm::open(dir.join("is-a-dir"), 8).unwrap_err();
        assert!(matches!(e, NvmError::Io { .. }), "{e}");
        assert!(e.to_string().contains("is-a-dir"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn default_path_is_under_a_data_dir() {
        if let Ok(p) = default_path() {
            assert!(p.ends_with("roverhat/sim-nvm.bin"), "{}", p.display());
        }
    }
}
