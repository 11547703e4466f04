//! The one-writer rule of a map file: an exclusive advisory lock (`flock`) on the map file, held by
//! the [`SqliteStore`](crate::SqliteStore) that opened it for writing, released when it closes or
//! its process dies (the kernel drops the lock of a killed process, so a crash leaves no stale
//! lock).
//!
//! Why a lock and not many writers: the builders keep state between their transactions (a batch
//! build numbers its images before it stores them, an online build knows the previous frame's
//! node), so a second writer would put edges on the wrong images. One writer at a time, any
//! number of readers (SQLite's WAL lets them read while the writer writes); a second writer is
//! refused at once with [`ErrorKind::Busy`], naming the process that holds the map. Maps for many
//! writers at once are the server store's job.
//!
//! The lock is taken on a descriptor of the map file that stays open while any store of this
//! process has the file open: closing any descriptor of a file drops the process's POSIX record
//! locks on it, and SQLite's own locks are POSIX locks — a lock descriptor closed while another
//! connection of the same process reads the map would silently unlock that connection. So every
//! file-backed store registers a [`FileGuard`] (declared after its connection, so dropped after
//! it), and the descriptor is closed with the last guard of its file.

use std::collections::HashMap;
use std::fs::{File, TryLockError};
use std::path::Path;
use std::sync::{Mutex, OnceLock};

use topomap_traits::{Error, ErrorKind, Result};

/// The identity of a file (device and inode on Unix; the canonical path elsewhere).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct FileKey(String);

#[derive(Debug, Default)]
struct Slot {
    /// A descriptor of the file, opened by the first writer or probe, closed with the last guard.
    file: Option<File>,
    /// A store of this process holds the exclusive writer lock.
    held: bool,
    /// Shared writers of this process (they hold one shared lock between them).
    shared: usize,
    /// Stores of this process that have the file open.
    users: usize,
}

fn slots() -> std::sync::MutexGuard<'static, HashMap<FileKey, Slot>> {
    static SLOTS: OnceLock<Mutex<HashMap<FileKey, Slot>>> = OnceLock::new();
    SLOTS
        .get_or_init(|| Mutex::new(HashMap::new()))
        .lock()
        .unwrap_or_else(|p| p.into_inner())
}

fn key_of(path: &Path) -> Result<FileKey> {
    let meta = std::fs::metadata(path).map_err(|e| io(path, e))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        Ok(FileKey(format!("{}:{}", meta.dev(), meta.ino())))
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        let canonical = std::fs::canonicalize(path).map_err(|e| io(path, e))?;
        Ok(FileKey(canonical.display().to_string()))
    }
}

fn io(path: &Path, e: std::io::Error) -> Error {
    Error::new(
        ErrorKind::Io,
        format!("map {}: cannot lock for writing: {e}", path.display()),
    )
    .with_input(path.display().to_string())
}

/// A file-backed store's registration with its file: the writer lock for a writer. Drop it after
/// the store's connection.
#[derive(Debug)]
pub(crate) struct FileGuard {
    key: FileKey,
    role: Role,
}

/// What a guard holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Reader,
    Exclusive,
    Shared,
}

impl FileGuard {
    /// Registers a reader of the existing file `path`.
    ///
    /// Errors: `Io` if the file cannot be read.
    pub(crate) fn reader(path: &Path) -> Result<FileGuard> {
        let key = key_of(path)?;
        slots().entry(key.clone()).or_default().users += 1;
        Ok(FileGuard {
            key,
            role: Role::Reader,
        })
    }

    /// Takes the writer lock of the existing file `path` without waiting.
    ///
    /// Errors: [`ErrorKind::Busy`] when another writer (another process, or another store of
    /// this one) holds it, naming that process where the system says; `Io` if the file cannot be
    /// opened or locked.
    pub(crate) fn writer(path: &Path) -> Result<FileGuard> {
        Self::locked(path, Role::Exclusive)
    }

    /// Takes a shared writer lock of the existing file `path` without waiting: shared writers
    /// (stores whose every call is its own transaction, with no state between calls) write side
    /// by side; an exclusive writer excludes them all.
    ///
    /// Errors: [`ErrorKind::Busy`] when an exclusive writer holds the file; `Io` as
    /// [`FileGuard::writer`].
    pub(crate) fn shared_writer(path: &Path) -> Result<FileGuard> {
        Self::locked(path, Role::Shared)
    }

    /// Registers a store of `path` and takes the lock of `role` (a writer role).
    fn locked(path: &Path, role: Role) -> Result<FileGuard> {
        let key = key_of(path)?;
        let mut slots = slots();
        let slot = slots.entry(key.clone()).or_default();
        slot.users += 1;
        let locked = lock_slot(slot, path, role);
        drop(slots);
        // Registered above: on an error the guard releases the registration like any guard.
        let guard = FileGuard {
            key,
            role: if locked.is_ok() { role } else { Role::Reader },
        };
        locked.map(|()| guard)
    }
}

/// Takes the exclusive lock of `slot`'s file, or takes or joins its shared lock (`role`),
/// opening the slot's descriptor on first use.
fn lock_slot(slot: &mut Slot, path: &Path, role: Role) -> Result<()> {
    let exclusive = role == Role::Exclusive;
    if slot.held || (exclusive && slot.shared > 0) {
        return Err(busy(path, Some(std::process::id())));
    }
    if !exclusive && slot.shared > 0 {
        slot.shared += 1;
        return Ok(());
    }
    if slot.file.is_none() {
        slot.file = Some(File::open(path).map_err(|e| io(path, e))?);
    }
    let Some(file) = slot.file.as_ref() else {
        return Err(io(path, std::io::Error::other("no descriptor")));
    };
    let taken = if exclusive {
        file.try_lock()
    } else {
        file.try_lock_shared()
    };
    match taken {
        Ok(()) => {
            if exclusive {
                slot.held = true;
            } else {
                slot.shared = 1;
            }
            Ok(())
        }
        Err(TryLockError::WouldBlock) => Err(busy(path, holder_pid(file))),
        Err(TryLockError::Error(e)) => Err(io(path, e)),
    }
}

impl Drop for FileGuard {
    fn drop(&mut self) {
        let mut slots = slots();
        let Some(slot) = slots.get_mut(&self.key) else {
            return;
        };
        let unlock = match self.role {
            Role::Reader => false,
            Role::Exclusive => {
                slot.held = false;
                true
            }
            Role::Shared => {
                slot.shared = slot.shared.saturating_sub(1);
                slot.shared == 0
            }
        };
        if unlock && let Some(f) = &slot.file {
            // An unlock error leaves the lock to the descriptor's close or the process's exit.
            let _ = f.unlock();
        }
        slot.users = slot.users.saturating_sub(1);
        if slot.users == 0 {
            // The last store of this file in this process is closed: the descriptor may go.
            slots.remove(&self.key);
        }
    }
}

/// Whether a writer holds the map file `path` now, and which process when the system says
/// (`Some(None)`: a writer whose process is not known). For messages to readers of a map under
/// construction; `None` also when the file cannot be opened.
pub(crate) fn writer_of(path: &Path) -> Option<Option<u32>> {
    let key = key_of(path).ok()?;
    let mut slots = slots();
    if let Some(slot) = slots.get(&key)
        && (slot.held || slot.shared > 0)
    {
        return Some(Some(std::process::id()));
    }
    // Probe with the slot's descriptor when stores of this process use the file (closing another
    // would drop their locks), with a descriptor of its own otherwise.
    match slots.get_mut(&key) {
        Some(slot) if slot.users > 0 => {
            if slot.file.is_none() {
                slot.file = Some(File::open(path).ok()?);
            }
            probe(slot.file.as_ref()?)
        }
        _ => probe(&File::open(path).ok()?),
    }
}

fn probe(file: &File) -> Option<Option<u32>> {
    match file.try_lock_shared() {
        Ok(()) => {
            let _ = file.unlock();
            None
        }
        Err(TryLockError::WouldBlock) => Some(holder_pid(file)),
        Err(TryLockError::Error(_)) => None,
    }
}

/// The process that holds an exclusive `flock` on `file`, from `/proc/locks` (Linux).
fn holder_pid(file: &File) -> Option<u32> {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::MetadataExt;
        let meta = file.metadata().ok()?;
        let (dev, ino) = (meta.dev(), meta.ino());
        // Device as major:minor in hex, as /proc/locks prints it.
        let major = ((dev >> 8) & 0xfff) | ((dev >> 32) & !0xfff);
        let minor = (dev & 0xff) | ((dev >> 12) & !0xff);
        let want = format!("{major:02x}:{minor:02x}:{ino}");
        let locks = std::fs::read_to_string("/proc/locks").ok()?;
        locks.lines().find_map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            // "1: FLOCK  ADVISORY  WRITE 1234 08:01:5678 0 EOF"
            let (kind, mode, pid, id) = (f.get(1)?, f.get(3)?, f.get(4)?, f.get(5)?);
            (*kind == "FLOCK" && *mode == "WRITE" && *id == want)
                .then(|| pid.parse().ok())
                .flatten()
        })
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = file;
        None
    }
}

/// The command line of process `pid`, where the system says (Linux).
fn command_of(pid: u32) -> Option<String> {
    let raw = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let words: Vec<String> = raw
        .split(|&b| b == 0)
        .filter(|w| !w.is_empty())
        .map(|w| String::from_utf8_lossy(w).into_owned())
        .collect();
    (!words.is_empty()).then(|| words.join(" "))
}

/// The description of a writer for messages: `process 1234 (topomap build …)`.
pub(crate) fn describe_writer(pid: Option<u32>) -> String {
    match pid {
        Some(p) if p == std::process::id() => "this process (another store of the map)".into(),
        Some(p) => match command_of(p) {
            Some(cmd) => format!("process {p} ({cmd})"),
            None => format!("process {p}"),
        },
        None => "another process".into(),
    }
}

fn busy(path: &Path, pid: Option<u32>) -> Error {
    Error::new(
        ErrorKind::Busy,
        format!(
            "map {}: in use by another writer, {}; a map has one writer at a time — wait for it \
             to finish, or write to another map file (readers may open it read-only meanwhile)",
            path.display(),
            describe_writer(pid)
        ),
    )
    .with_input(path.display().to_string())
}
