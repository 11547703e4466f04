//! The SQLite map store (rusqlite, bundled SQLite, WAL mode).
//!
//! # File format
//!
//! One SQLite database file, identified by `PRAGMA application_id` = [`APPLICATION_ID`]
//! (`b"TMAP"`) and `PRAGMA user_version` = the schema version ([`SCHEMA_VERSION`]).
//!
//! Schema version 1 (the first schema):
//!
//! | table            | columns                                                                       |
//! |------------------|-------------------------------------------------------------------------------|
//! | `meta`           | `key TEXT PK, value TEXT`                                                     |
//! | `images`         | `id INTEGER PK, name TEXT UNIQUE, camera TEXT, width, height, n_features, features BLOB` |
//! | `edges`          | `a, b` (PK, `CHECK(a < b)`, foreign keys to `images`), `similarity REAL, tentative, inliers, outcome TEXT NULL, pose BLOB NULL, kind TEXT` |
//! | `place_sets`     | `name TEXT PK` (a labeling exists even when it labels no node)               |
//! | `places`         | `name` (→ `place_sets`), `node` (→ `images`), `label`; PK `(name, node)`      |
//! | `reduction_sets` | `name TEXT PK`                                                                |
//! | `reductions`     | `name` (→ `reduction_sets`), `node` (→ `images`); PK `(name, node)`           |
//! | `blobs`          | `name TEXT PK, data BLOB`                                                     |
//!
//! Version 2 adds the index `edges_b ON edges(b)`, so that the edges of a node
//! ([`SqliteStore::neighbours`]) are found in `O(log E + degree)` from either end.
//!
//! Version 3 adds `frames` (the online builder's frames, [`MapStore::add_frame`]): `seq INTEGER
//! PK` (0, 1, … in sequence order), `name TEXT UNIQUE`, `node` (→ `images`: the node the frame
//! became or matched), `added` (0/1), `camera TEXT, width, height`, `features BLOB NULL` (a
//! [`topomap_features::serialize`] blob, kept only on the latest frame when it matched — the
//! next frame's reference), `parallax BLOB` (the links the frame stored, 16 bytes each: `a`, `b`
//! as little-endian `u32`, the parallax as `f64`).
//!
//! Version 4 adds `frames.track TEXT NOT NULL DEFAULT ''` (the robot or camera stream a frame
//! belongs to, [`NewFrame::track`]) and the index `frames_track ON frames (track, seq)`: the
//! latest frame of *each* track keeps its features.
//!
//! - `features` is a [`topomap_features::serialize`] blob (versioned, CRC-checked).
//! - `outcome` is `verified`, `planar`, `pure_rotation`, `too_few_inliers`, `degenerate` or NULL;
//!   `kind` is `pair` or `sequence`.
//! - `pose` is 96 bytes: the rotation matrix row-major (9 × f64) then the translation (3 × f64),
//!   little-endian IEEE-754 — an exact round trip.
//!
//! # Migrations
//!
//! `MIGRATIONS[i]` upgrades version `i` to `i + 1` (step 0 creates the first schema). A new file
//! applies them all; an older file is migrated when opened read-write, all steps in one
//! transaction; a file from a newer schema is refused with `Unsupported` and left untouched.
//!
//! # Durability and concurrency
//!
//! WAL journal, `synchronous=NORMAL` (a killed process loses nothing that was committed; a power
//! loss may lose the last transactions, never consistency), foreign keys on, and a busy timeout
//! ([`BUSY_TIMEOUT`]) so that readers and a writer in other connections or processes wait instead
//! of failing. Every mutating call is one `BEGIN IMMEDIATE` transaction, validated before anything
//! is written: a failed call leaves the file exactly as it was.
//!
//! Writers: [`SqliteStore::open`] / [`create`](SqliteStore::create) make the store the map's
//! **exclusive writer** (an advisory `flock` on the map file, dropped by the kernel when the
//! process dies, so a crash leaves no stale lock): the map builders keep state between their
//! transactions (a batch build numbers its images before storing them, an online build knows the
//! previous frame), so a second writer is refused at once with `Busy`, naming the process that
//! holds the map. [`SqliteStore::open_shared`] opens a **shared writer** for writers without such
//! state: they write side by side (ids allocated inside each transaction) and exclude the
//! exclusive writer. Readers take no lock. Maps for many stateful writers at once are the server
//! store's job.
//!
//! # Errors
//!
//! Every message names the file (`:memory:` for in-memory maps) and the image or edge at fault.
//! Not an SQLite file, an SQLite file that is not a topomap map, a truncated or damaged file, an
//! undecodable feature blob → `CorruptData`; a missing file for [`SqliteStore::open`] → `NotFound`;
//! [`SqliteStore::create`] on an existing path → `InvalidParameter`; a newer schema →
//! `Unsupported`; a mutating call on a read-only store → `Unsupported`; SQLite I/O → `Io`.
//! A file that failed to open is never written to, repaired or rebuilt.
//!
//! ```
//! use topomap_map::{EdgeKind, EdgeRecord, MapStore, NewImage, SqliteStore};
//! use topomap_traits::FeatureSet;
//!
//! let mut store = SqliteStore::in_memory()?;
//! let empty = FeatureSet::new(Vec::new(), Vec::new())?;
//! let image = |name| NewImage { name, camera: "equirect", width: 64, height: 32, features: &empty };
//! let ids = store.add_images(&[image("a.png"), image("b.png")])?;
//! assert_eq!(ids, vec![0, 1]);
//! let link = EdgeRecord {
//!     a: 1, b: 2, similarity: 0.0, tentative: 0, inliers: 0,
//!     outcome: None, pose: None, kind: EdgeKind::Sequence,
//! };
//! assert_eq!(store.add_image(&image("c.png"), &[link.clone()])?, 2);
//! assert_eq!(store.edges()?, vec![link]);
//! # Ok::<(), topomap_traits::Error>(())
//! ```

use std::collections::HashSet;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use rusqlite::config::DbConfig;
use rusqlite::{Connection, ErrorCode, OpenFlags, OptionalExtension, TransactionBehavior, params};
use topomap_features::serialize;
use topomap_traits::{Error, ErrorKind, FeatureSet, HasErrorKind, Result};

use crate::writer_lock::FileGuard;

use crate::store::codec::{
    conflict, decode_pose, encode_pose, kind_from, kind_text, outcome_from, outcome_text,
    validate_edge, validate_image, with_new_node,
};
use crate::store::{
    EdgeRecord, FrameRecord, ImageRecord, MapStore, Named, NewFrame, NewImage, NodeId,
    SCHEMA_VERSION,
};

/// The `PRAGMA application_id` of every topomap map file: the bytes `b"TMAP"` as a big-endian
/// 32-bit integer.
pub const APPLICATION_ID: i32 = i32::from_be_bytes(*b"TMAP");

/// How long a connection waits for a lock held by another connection before it fails with `Io`.
pub const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// The oldest schema version a read-only store can query without migrating it (later steps add
/// indexes, and the `frames` table, read as empty when absent).
const OLDEST_READABLE: u32 = 1;

/// `MIGRATIONS[i]` upgrades schema version `i` to `i + 1`; its length is [`SCHEMA_VERSION`].
const MIGRATIONS: &[&str] = &[
    // 0 → 1: the first schema.
    "CREATE TABLE meta (
        key   TEXT PRIMARY KEY NOT NULL,
        value TEXT NOT NULL
    );
    CREATE TABLE images (
        id         INTEGER PRIMARY KEY,
        name       TEXT NOT NULL UNIQUE,
        camera     TEXT NOT NULL,
        width      INTEGER NOT NULL CHECK (width >= 0),
        height     INTEGER NOT NULL CHECK (height >= 0),
        n_features INTEGER NOT NULL CHECK (n_features >= 0),
        features   BLOB NOT NULL
    );
    CREATE TABLE edges (
        a          INTEGER NOT NULL REFERENCES images(id),
        b          INTEGER NOT NULL REFERENCES images(id),
        similarity REAL NOT NULL,
        tentative  INTEGER NOT NULL CHECK (tentative >= 0),
        inliers    INTEGER NOT NULL CHECK (inliers >= 0),
        outcome    TEXT CHECK (outcome IN
                       ('verified', 'planar', 'pure_rotation', 'too_few_inliers', 'degenerate')),
        pose       BLOB CHECK (pose IS NULL OR length(pose) = 96),
        kind       TEXT NOT NULL CHECK (kind IN ('pair', 'sequence')),
        PRIMARY KEY (a, b),
        CHECK (a < b)
    );
    CREATE TABLE place_sets (
        name TEXT PRIMARY KEY NOT NULL
    );
    CREATE TABLE places (
        name  TEXT NOT NULL REFERENCES place_sets(name),
        node  INTEGER NOT NULL REFERENCES images(id),
        label INTEGER NOT NULL CHECK (label >= 0),
        PRIMARY KEY (name, node)
    );
    CREATE TABLE reduction_sets (
        name TEXT PRIMARY KEY NOT NULL
    );
    CREATE TABLE reductions (
        name TEXT NOT NULL REFERENCES reduction_sets(name),
        node INTEGER NOT NULL REFERENCES images(id),
        PRIMARY KEY (name, node)
    );
    CREATE TABLE blobs (
        name TEXT PRIMARY KEY NOT NULL,
        data BLOB NOT NULL
    );",
    // 1 → 2: neighbour queries from the higher end of an edge.
    "CREATE INDEX edges_b ON edges (b);",
    // 2 → 3: the online builder's frames with their decisions, so that a resumed build goes on
    // exactly where it stopped.
    "CREATE TABLE frames (
        seq      INTEGER PRIMARY KEY CHECK (seq >= 0),
        name     TEXT NOT NULL UNIQUE,
        node     INTEGER NOT NULL REFERENCES images(id),
        added    INTEGER NOT NULL CHECK (added IN (0, 1)),
        camera   TEXT NOT NULL,
        width    INTEGER NOT NULL CHECK (width >= 0),
        height   INTEGER NOT NULL CHECK (height >= 0),
        features BLOB,
        parallax BLOB NOT NULL CHECK (length(parallax) % 16 = 0)
    );",
    // 3 → 4: frames of several robots (tracks) in one map.
    "ALTER TABLE frames ADD COLUMN track TEXT NOT NULL DEFAULT '';
    CREATE INDEX frames_track ON frames (track, seq);",
];

/// The first schema version with the `frames` table.
const FRAMES_VERSION: u32 = 3;

/// The first schema version with `frames.track`.
const TRACKS_VERSION: u32 = 4;

/// The tables every map file holds (checked on open).
const TABLES: &[&str] = &[
    "meta",
    "images",
    "edges",
    "place_sets",
    "places",
    "reduction_sets",
    "reductions",
    "blobs",
];

const EDGE_COLUMNS: &str = "a, b, similarity, tentative, inliers, outcome, pose, kind";

/// The columns of an [`ImageRecord`], in [`image_row`]'s order.
const IMAGE_COLUMNS: &str = "id, name, camera, width, height, n_features";

/// An [`ImageRecord`] from a row of [`IMAGE_COLUMNS`].
fn image_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<ImageRecord> {
    Ok(ImageRecord {
        id: r.get(0)?,
        name: r.get(1)?,
        camera: r.get(2)?,
        width: r.get(3)?,
        height: r.get(4)?,
        n_features: r.get(5)?,
    })
}

const UPSERT_EDGE: &str =
    "INSERT INTO edges (a, b, similarity, tentative, inliers, outcome, pose, kind)
     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)
     ON CONFLICT (a, b) DO UPDATE SET similarity = excluded.similarity,
        tentative = excluded.tentative, inliers = excluded.inliers, outcome = excluded.outcome,
        pose = excluded.pose, kind = excluded.kind";

const INSERT_IMAGE: &str =
    "INSERT INTO images (id, name, camera, width, height, n_features, features)
     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)";

/// An SQLite failure with the kind it maps to and the context it happened in (the source of the
/// [`Error`] the store returns).
#[derive(Debug)]
struct SqliteFailure {
    kind: ErrorKind,
    message: String,
    source: rusqlite::Error,
}

impl fmt::Display for SqliteFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for SqliteFailure {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

impl HasErrorKind for SqliteFailure {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// The [`ErrorKind`] of a rusqlite error, by its SQLite error code.
fn kind_of(e: &rusqlite::Error) -> ErrorKind {
    use rusqlite::Error as E;
    match e {
        E::SqliteFailure(f, _) => match f.code {
            ErrorCode::DatabaseCorrupt | ErrorCode::NotADatabase | ErrorCode::TypeMismatch => {
                ErrorKind::CorruptData
            }
            ErrorCode::ConstraintViolation | ErrorCode::TooBig | ErrorCode::ParameterOutOfRange => {
                ErrorKind::InvalidParameter
            }
            _ => ErrorKind::Io,
        },
        E::FromSqlConversionFailure(..)
        | E::IntegralValueOutOfRange(..)
        | E::Utf8Error(..)
        | E::InvalidColumnType(..) => ErrorKind::CorruptData,
        E::NulError(_) | E::InvalidPath(_) | E::ToSqlConversionFailure(_) => {
            ErrorKind::InvalidParameter
        }
        _ => ErrorKind::Io,
    }
}

/// A map in an SQLite file (or in memory).
///
/// One connection; the store is `Send` (move it to a writer thread) but not shared between
/// threads — open another [`SqliteStore`] (e.g. [`open_read_only`](SqliteStore::open_read_only))
/// per reader.
#[derive(Debug)]
pub struct SqliteStore {
    conn: rusqlite::Connection,
    /// The file, for messages (`:memory:` for in-memory maps).
    label: String,
    read_only: bool,
    /// The store's registration with its file (the writer lock when writable); `None` in memory.
    /// Declared after `conn`, so dropped after the connection is closed.
    _file: Option<FileGuard>,
}

/// How [`SqliteStore::open_with`] treats the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    ReadWrite,
    SharedWrite,
    ReadOnly,
}

impl SqliteStore {
    /// Creates a new map file at `path` with the current schema, in one transaction.
    ///
    /// Errors: `InvalidParameter` if `path` exists (an existing file is never overwritten);
    /// `Io` if the file cannot be created.
    pub fn create(path: &Path) -> Result<SqliteStore> {
        let label = path.display().to_string();
        // `create_new` is atomic: two processes cannot both create the same map.
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
        {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                return Err(Error::invalid(format!(
                    "map {label}: file exists; open it or choose a new path"
                )));
            }
            Err(e) => {
                return Err(Error::new(
                    ErrorKind::Io,
                    format!("map {label}: cannot create: {e}"),
                ));
            }
        }
        match Self::open_with(path, Mode::ReadWrite) {
            Ok(store) => Ok(store),
            // Another writer (`open_or_create` of another process) took the new file first: it
            // is theirs now.
            Err(e) if e.kind() == ErrorKind::Busy => Err(e),
            Err(e) => {
                // The file is ours and holds nothing committed: do not leave an empty map behind.
                let _ = std::fs::remove_file(path);
                Err(e)
            }
        }
    }

    /// Opens an existing map for reading and writing, migrating an older schema (one
    /// transaction).
    ///
    /// An empty SQLite file (no tables, e.g. a `create` killed before its transaction committed)
    /// is initialized. Checks the file's integrity (`PRAGMA quick_check`, `O(file size)`) before
    /// anything is written.
    ///
    /// The store is the map's **exclusive writer** until it is closed (the builders keep state
    /// between their transactions): another exclusive or shared writer, in this process or
    /// another, is refused with `Busy` naming the holder; readers
    /// ([`open_read_only`](Self::open_read_only)) are not affected.
    ///
    /// Errors: `NotFound` if there is no file; `Busy` if another writer holds the map;
    /// `CorruptData` if it is not an SQLite file, not a topomap map, or damaged; `Unsupported`
    /// for a newer schema; `Io` for SQLite I/O failures.
    pub fn open(path: &Path) -> Result<SqliteStore> {
        Self::open_with(path, Mode::ReadWrite)
    }

    /// Opens an existing map as a **shared writer**: any number of shared writers (threads or
    /// processes) write side by side, each call its own transaction with ids allocated inside it
    /// (so ids stay dense and nothing is misattributed), for writers that keep no state between
    /// calls. An exclusive writer ([`open`](Self::open)) excludes them, and they exclude it.
    ///
    /// Errors: as [`open`](Self::open).
    pub fn open_shared(path: &Path) -> Result<SqliteStore> {
        Self::open_with(path, Mode::SharedWrite)
    }

    /// Opens an existing map read-only (`SQLITE_OPEN_READ_ONLY`), for queries while a writer
    /// adds images in another connection or process. Older schemas are read without migrating;
    /// mutating calls fail with `Unsupported`.
    ///
    /// Errors: as [`open`](Self::open); an empty SQLite file is `CorruptData`.
    pub fn open_read_only(path: &Path) -> Result<SqliteStore> {
        Self::open_with(path, Mode::ReadOnly)
    }

    /// Opens an existing map read-only as one **snapshot**: every read of this store sees the map
    /// as it was when it was opened (one read transaction, held until the store is dropped),
    /// while writers go on in other connections. For a reader that makes several reads that must
    /// agree (loading a [`Map`](crate::Map) while robots add frames). Keep it short-lived: the
    /// file's write-ahead log cannot be checkpointed past an open snapshot.
    ///
    /// Errors: as [`open_read_only`](Self::open_read_only).
    pub fn open_snapshot(path: &Path) -> Result<SqliteStore> {
        let store = Self::open_with(path, Mode::ReadOnly)?;
        // The snapshot starts at the first read inside the transaction.
        store
            .conn
            .execute_batch("BEGIN DEFERRED; SELECT count(*) FROM sqlite_master;")
            .map_err(|e| sql_err(&store.label, "cannot begin a snapshot", e))?;
        Ok(store)
    }

    /// Opens the map at `path`, creating it when the file does not exist.
    ///
    /// Errors: as [`open`](Self::open) and [`create`](Self::create).
    pub fn open_or_create(path: &Path) -> Result<SqliteStore> {
        if path.exists() {
            return Self::open(path);
        }
        match Self::create(path) {
            // Lost a race with another process creating the same file.
            Err(e) if e.kind() == ErrorKind::InvalidParameter && path.exists() => Self::open(path),
            other => other,
        }
    }

    /// A map in memory (tests, scratch work); gone when dropped.
    ///
    /// Errors: `Io` if SQLite cannot allocate it.
    pub fn in_memory() -> Result<SqliteStore> {
        let label = ":memory:".to_string();
        let conn = Connection::open_in_memory()
            .map_err(|e| sql_err(&label, "cannot open an in-memory map", e))?;
        let mut store = SqliteStore {
            conn,
            label,
            read_only: false,
            _file: None,
        };
        store.configure(false)?;
        store.migrate(0)?;
        Ok(store)
    }

    /// The full `PRAGMA integrity_check` (every page, every index against its table, `O(file
    /// size · log)`), then a decode of every feature blob; opening runs only the quicker
    /// structural check.
    ///
    /// Errors: `CorruptData` naming the first problems found; `Io` for SQLite failures.
    pub fn verify_integrity(&self) -> Result<()> {
        self.run_check(
            "PRAGMA integrity_check(5)",
            "integrity check failed",
            "damaged",
        )?;
        for image in self.images()? {
            self.features(image.id)?;
        }
        self.edges()?;
        Ok(())
    }

    /// The file this store reads (`:memory:` for in-memory maps), as shown in messages.
    pub fn path_label(&self) -> &str {
        &self.label
    }

    /// Whether mutating calls are refused.
    pub fn is_read_only(&self) -> bool {
        self.read_only
    }

    /// The edges touching node `id` (either end), sorted by `(a, b)`; uses the primary key for
    /// `a = id` and the schema-2 index for `b = id`, `O(log E + degree)`.
    ///
    /// Errors: `CorruptData` for undecodable rows; `Io` for SQLite failures.
    pub fn neighbours(&self, id: NodeId) -> Result<Vec<EdgeRecord>> {
        let sql = format!(
            "SELECT {EDGE_COLUMNS} FROM edges WHERE a = ?1
             UNION ALL SELECT {EDGE_COLUMNS} FROM edges WHERE b = ?1 ORDER BY a, b"
        );
        self.query_edges(&sql, params![id], &format!("edges of image {id}"))
    }

    /// Runs `f` inside one read transaction, so that all its queries see the same snapshot of the
    /// map even while another connection writes (e.g. `image_count` and `edges` agree). `f` must
    /// not call `snapshot` again (SQLite transactions do not nest).
    ///
    /// ```
    /// use topomap_map::{MapStore, SqliteStore};
    ///
    /// let store = SqliteStore::in_memory()?;
    /// let (n, e) = store.snapshot(|s| Ok((s.image_count()?, s.edges()?.len())))?;
    /// assert_eq!((n, e), (0, 0));
    /// # Ok::<(), topomap_traits::Error>(())
    /// ```
    ///
    /// Errors: those of `f`; `Io` if the transaction cannot start or end.
    pub fn snapshot<T>(&self, f: impl FnOnce(&SqliteStore) -> Result<T>) -> Result<T> {
        let tx = self
            .conn
            .unchecked_transaction()
            .map_err(|e| sql_err(&self.label, "cannot begin a read transaction", e))?;
        let out = f(self)?;
        // A read transaction has nothing to commit; ending it cannot lose data.
        tx.commit()
            .map_err(|e| sql_err(&self.label, "cannot end a read transaction", e))?;
        Ok(out)
    }

    /// Closes the connection, reporting what dropping it would ignore (the final WAL checkpoint
    /// of the last connection to a file).
    ///
    /// Errors: `Io` if SQLite cannot close the file cleanly (committed data is safe either way).
    pub fn close(self) -> Result<()> {
        let SqliteStore {
            conn, label, _file, ..
        } = self;
        let closed = conn
            .close()
            .map_err(|(_, e)| sql_err(&label, "cannot close", e));
        // The writer lock goes after the connection.
        drop(_file);
        closed
    }

    /// Caps the map file at about `max_bytes` for this connection (SQLite's `max_page_count`):
    /// a write that would grow it further fails with `Io` ("… is full"), as on a full disk, and
    /// changes nothing. For quotas, and for testing what a full disk does to a build. Returns the
    /// limit in bytes as set (whole pages, at least the current size).
    ///
    /// Errors: `Io` for SQLite failures.
    pub fn set_size_limit(&mut self, max_bytes: u64) -> Result<u64> {
        let label = &self.label;
        let page: i64 = self
            .conn
            .query_row("PRAGMA page_size", [], |r| r.get(0))
            .map_err(|e| sql_err(label, "cannot read the page size", e))?;
        let pages = i64::try_from(max_bytes).unwrap_or(i64::MAX) / page.max(1);
        let set: i64 = self
            .conn
            .query_row(
                &format!("PRAGMA max_page_count = {}", pages.max(1)),
                [],
                |r| r.get(0),
            )
            .map_err(|e| sql_err(label, "cannot set the size limit", e))?;
        Ok(u64::try_from(set.saturating_mul(page)).unwrap_or(0))
    }

    /// A consistent copy of the map as one self-contained file at `to` (SQLite's `VACUUM INTO`:
    /// the committed state at the start of the copy, whatever a writer does meanwhile, and no
    /// `-wal` file to carry along). Works on a read-only store, so a live map can be backed up
    /// while it is built. The copy is written beside `to` and renamed into place, so `to` is
    /// never a partial file.
    ///
    /// Errors: `InvalidParameter` if `to` exists (never overwritten) or is this map; `Io` for
    /// SQLite or file-system failures (a partial copy is removed).
    pub fn backup_to(&self, to: &Path) -> Result<()> {
        let shown = to.display().to_string();
        if to.exists() {
            return Err(Error::invalid(format!(
                "backup {shown}: file exists; a backup never overwrites a file"
            ))
            .with_input(shown));
        }
        let name = to.file_name().ok_or_else(|| {
            Error::invalid(format!("backup {shown}: not a file name")).with_input(shown.clone())
        })?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp-{}", std::process::id()));
        let tmp = to.with_file_name(tmp_name);
        let _ = std::fs::remove_file(&tmp);
        let tmp_text = tmp.to_str().ok_or_else(|| {
            Error::invalid(format!("backup {shown}: the path is not UTF-8"))
                .with_input(shown.clone())
        })?;
        let copied = self
            .conn
            .execute("VACUUM INTO ?1", [tmp_text])
            .map_err(|e| sql_err(&self.label, &format!("cannot back up to {shown}"), e))
            .and_then(|_| {
                // `rename` would replace a file made meanwhile: link refuses one.
                std::fs::hard_link(&tmp, to).map_err(|e| {
                    Error::new(ErrorKind::Io, format!("backup {shown}: {e}"))
                        .with_input(shown.clone())
                })
            });
        let _ = std::fs::remove_file(&tmp);
        copied
    }

    /// The files a map at `path` may occupy: the map file and SQLite's `-wal` and `-shm`
    /// sidecars (for removing or replacing a map whole).
    pub fn files_of(path: &Path) -> [PathBuf; 3] {
        let with = |suffix: &str| {
            let mut p = path.as_os_str().to_owned();
            p.push(suffix);
            PathBuf::from(p)
        };
        [path.to_path_buf(), with("-wal"), with("-shm")]
    }

    /// Whether another process (or another store of this one) is writing the map file `path`
    /// now, described for a message (`process 1234 (topomap build …)`); `None` when nobody holds
    /// its writer lock. Readers use it to tell a map under construction from a damaged one.
    pub fn writer_of(path: &Path) -> Option<String> {
        crate::writer_lock::writer_of(path).map(crate::writer_lock::describe_writer)
    }

    fn open_with(path: &Path, mode: Mode) -> Result<SqliteStore> {
        let label = path.display().to_string();
        match std::fs::metadata(path) {
            Ok(m) if m.is_dir() => {
                return Err(Error::invalid(format!(
                    "map {label}: is a directory, not a map file"
                )));
            }
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(Error::new(
                    ErrorKind::NotFound,
                    format!("map {label}: no such file"),
                ));
            }
            Err(e) => return Err(Error::new(ErrorKind::Io, format!("map {label}: {e}"))),
        }
        // One writer at a time: refused before the file is touched.
        let guard = match mode {
            Mode::ReadWrite => FileGuard::writer(path)?,
            Mode::SharedWrite => FileGuard::shared_writer(path)?,
            Mode::ReadOnly => FileGuard::reader(path)?,
        };
        // No SQLITE_OPEN_CREATE (the file exists) and no SQLITE_OPEN_URI (a path is a path).
        let flags = match mode {
            Mode::ReadWrite | Mode::SharedWrite => OpenFlags::SQLITE_OPEN_READ_WRITE,
            Mode::ReadOnly => OpenFlags::SQLITE_OPEN_READ_ONLY,
        } | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let conn = Connection::open_with_flags(path, flags)
            .map_err(|e| sql_err(&label, "cannot open", e))?;
        let mut store = SqliteStore {
            conn,
            label,
            read_only: mode == Mode::ReadOnly,
            _file: Some(guard),
        };
        store
            .conn
            .busy_timeout(BUSY_TIMEOUT)
            .map_err(|e| sql_err(&store.label, "cannot set the busy timeout", e))?;
        // Identify and check the file with reads only; nothing is written before this passes —
        // not even the checkpoint SQLite runs when the last connection closes, which would move
        // a crashed writer's WAL into a file this build refuses.
        store
            .conn
            .set_db_config(DbConfig::SQLITE_DBCONFIG_NO_CKPT_ON_CLOSE, true)
            .map_err(|e| sql_err(&store.label, "cannot configure the connection", e))?;
        let version = store.identify(mode)?;
        store
            .conn
            .set_db_config(DbConfig::SQLITE_DBCONFIG_NO_CKPT_ON_CLOSE, false)
            .map_err(|e| sql_err(&store.label, "cannot configure the connection", e))?;
        if mode != Mode::ReadOnly {
            // SQLite silently opens a write-protected file read-only.
            let ro = store
                .conn
                .is_readonly(rusqlite::MAIN_DB)
                .map_err(|e| sql_err(&store.label, "cannot open", e))?;
            if ro {
                return Err(Error::new(
                    ErrorKind::Io,
                    format!(
                        "map {}: the file is not writable; open it read-only to query it",
                        store.label
                    ),
                ));
            }
        }
        store.configure(mode != Mode::ReadOnly)?;
        if mode != Mode::ReadOnly && version < SCHEMA_VERSION {
            store.migrate(version)?;
        }
        Ok(store)
    }

    /// Reads the file's identity and checks it: returns its schema version (0 for an empty
    /// database that may be initialized).
    fn identify(&self, mode: Mode) -> Result<u32> {
        let label = &self.label;
        let not_sqlite = |e: rusqlite::Error| {
            let kind = kind_of(&e);
            let what = if kind == ErrorKind::CorruptData {
                "not an SQLite database, or a damaged one"
            } else {
                "cannot read"
            };
            sql_err(label, what, e)
        };
        let app_id: i32 = self
            .conn
            .query_row("PRAGMA application_id", [], |r| r.get(0))
            .map_err(not_sqlite)?;
        let version: i64 = self
            .conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(not_sqlite)?;
        let n_objects: i64 = self
            .conn
            .query_row("SELECT count(*) FROM sqlite_schema", [], |r| r.get(0))
            .map_err(not_sqlite)?;
        if app_id != APPLICATION_ID {
            if app_id == 0 && version == 0 && n_objects == 0 {
                if mode == Mode::ReadOnly {
                    if let Some(writer) = Self::writer_of(Path::new(label)) {
                        return Err(Error::new(
                            ErrorKind::Busy,
                            format!(
                                "map {label}: a build in progress ({writer}) has not stored \
                                 anything yet; try again when it has"
                            ),
                        ));
                    }
                    return Err(Error::new(
                        ErrorKind::CorruptData,
                        format!("map {label}: an empty SQLite database, not a topomap map"),
                    ));
                }
                return Ok(0);
            }
            return Err(Error::new(
                ErrorKind::CorruptData,
                format!(
                    "map {label}: an SQLite database but not a topomap map \
                     (application_id {app_id:#010x}, expected {APPLICATION_ID:#010x}; \
                     {n_objects} schema objects)"
                ),
            ));
        }
        let version = u32::try_from(version).unwrap_or(0);
        if version == 0 {
            return Err(Error::new(
                ErrorKind::CorruptData,
                format!("map {label}: a topomap map without a schema version"),
            ));
        }
        if version > SCHEMA_VERSION {
            return Err(Error::new(
                ErrorKind::Unsupported,
                format!(
                    "map {label}: schema version {version} is newer than this build's \
                     {SCHEMA_VERSION}; use a newer topomap"
                ),
            ));
        }
        if mode == Mode::ReadOnly && version < OLDEST_READABLE {
            return Err(Error::new(
                ErrorKind::Unsupported,
                format!(
                    "map {label}: schema version {version} must be migrated to {SCHEMA_VERSION} \
                     before it can be read; open it read-write once"
                ),
            ));
        }
        self.check_integrity()?;
        let frames: &[&str] = if version >= FRAMES_VERSION {
            &["frames"]
        } else {
            &[]
        };
        for table in TABLES.iter().chain(frames) {
            let found: Option<i64> = self
                .conn
                .query_row(
                    "SELECT 1 FROM sqlite_schema WHERE type = 'table' AND name = ?1",
                    [table],
                    |r| r.get(0),
                )
                .optional()
                .map_err(not_sqlite)?;
            if found.is_none() {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!("map {label}: table `{table}` is missing (schema version {version})"),
                ));
            }
        }
        Ok(version)
    }

    /// `PRAGMA quick_check`: every page readable, b-trees well formed (`O(file size)`).
    fn check_integrity(&self) -> Result<()> {
        self.run_check(
            "PRAGMA quick_check(5)",
            "damaged (integrity check failed)",
            "damaged or truncated",
        )
    }

    /// Runs a check pragma that answers `ok` or its problems: those are `CorruptData`
    /// (`"map {label}: {damaged}: {problems}"`); a failing pragma is reported with `failed`.
    fn run_check(&self, pragma: &str, failed: &str, damaged: &str) -> Result<()> {
        let label = &self.label;
        let rows: Vec<String> = self
            .conn
            .prepare(pragma)
            .and_then(|mut stmt| {
                stmt.query_map([], |r| r.get::<_, String>(0))
                    .and_then(|rows| rows.collect())
            })
            .map_err(|e| sql_err(label, failed, e))?;
        if rows == ["ok"] {
            return Ok(());
        }
        Err(Error::new(
            ErrorKind::CorruptData,
            format!("map {label}: {damaged}: {}", rows.join("; ")),
        ))
    }

    /// Per-connection settings; with `wal` (read-write files only: it is persistent, a write)
    /// WAL mode.
    fn configure(&mut self, wal: bool) -> Result<()> {
        let label = &self.label;
        if wal {
            let jm: String = self
                .conn
                .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
                .map_err(|e| sql_err(label, "cannot switch to WAL mode", e))?;
            if !jm.eq_ignore_ascii_case("wal") {
                return Err(Error::new(
                    ErrorKind::Io,
                    format!("map {label}: cannot switch to WAL mode (journal mode is {jm})"),
                ));
            }
        }
        self.conn
            .execute_batch("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;")
            .map_err(|e| sql_err(label, "cannot configure the connection", e))?;
        Ok(())
    }

    /// Applies `MIGRATIONS[from..]` in one transaction and sets the version (and, for a new
    /// file, the application id).
    fn migrate(&mut self, from: u32) -> Result<()> {
        let label = self.label.clone();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(&label, "cannot begin the migration", e))?;
        // Another connection may have migrated the file since it was identified.
        let now: i64 = tx
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|e| sql_err(&label, "cannot read the schema version", e))?;
        let now = u32::try_from(now).unwrap_or(u32::MAX);
        if now != from && now >= SCHEMA_VERSION {
            return if now == SCHEMA_VERSION {
                Ok(())
            } else {
                Err(Error::new(
                    ErrorKind::Unsupported,
                    format!(
                        "map {label}: schema version {now} is newer than this build's {SCHEMA_VERSION}"
                    ),
                ))
            };
        }
        let steps = MIGRATIONS.get(now as usize..).unwrap_or(&[]);
        for (i, step) in steps.iter().enumerate() {
            tx.execute_batch(step).map_err(|e| {
                let v = now as usize + i;
                sql_err(
                    &label,
                    &format!("migration from schema {v} to {} failed", v + 1),
                    e,
                )
            })?;
        }
        if now == 0 {
            tx.pragma_update(None, "application_id", APPLICATION_ID)
                .map_err(|e| sql_err(&label, "cannot set the application id", e))?;
        }
        tx.pragma_update(None, "user_version", SCHEMA_VERSION)
            .map_err(|e| sql_err(&label, "cannot set the schema version", e))?;
        tx.commit()
            .map_err(|e| sql_err(&label, "cannot commit the migration", e))?;
        Ok(())
    }

    fn check_writable(&self, what: &str) -> Result<()> {
        if self.read_only {
            return Err(Error::new(
                ErrorKind::Unsupported,
                format!("map {}: opened read-only; cannot {what}", self.label),
            ));
        }
        Ok(())
    }

    /// `max(id) + 1`, i.e. the number of images (ids are dense), in `O(log n)`.
    fn next_id(conn: &Connection, label: &str) -> Result<u32> {
        let n: i64 = conn
            .query_row("SELECT coalesce(max(id) + 1, 0) FROM images", [], |r| {
                r.get(0)
            })
            .map_err(|e| sql_err(label, "cannot count images", e))?;
        u32::try_from(n).map_err(|_| {
            Error::new(
                ErrorKind::CorruptData,
                format!("map {label}: image id {n} out of range"),
            )
        })
    }

    fn query_edges(
        &self,
        sql: &str,
        p: impl rusqlite::Params,
        what: &str,
    ) -> Result<Vec<EdgeRecord>> {
        let label = &self.label;
        let mut stmt = self
            .conn
            .prepare_cached(sql)
            .map_err(|e| sql_err(label, &format!("cannot read {what}"), e))?;
        let rows = stmt
            .query_map(p, |r| {
                Ok(RawEdge {
                    a: r.get(0)?,
                    b: r.get(1)?,
                    similarity: r.get(2)?,
                    tentative: r.get(3)?,
                    inliers: r.get(4)?,
                    outcome: r.get(5)?,
                    pose: r.get(6)?,
                    kind: r.get(7)?,
                })
            })
            .map_err(|e| sql_err(label, &format!("cannot read {what}"), e))?;
        let mut out = Vec::new();
        for row in rows {
            let raw = row.map_err(|e| sql_err(label, &format!("cannot read {what}"), e))?;
            out.push(raw.decode(label)?);
        }
        Ok(out)
    }

    /// The set `name` of `table` as (node, label) rows by node (label 0 for kept sets), or
    /// `None` when no such set was written.
    fn read_set(&self, table: SetTable, name: &str) -> Result<Option<Vec<(NodeId, u32)>>> {
        let label = &self.label;
        let sql = table.sql();
        let ctx = format!("cannot read {} `{name}`", sql.what);
        let exists: Option<i64> = self
            .conn
            .query_row(sql.exists, [name], |r| r.get(0))
            .optional()
            .map_err(|e| sql_err(label, &ctx, e))?;
        if exists.is_none() {
            return Ok(None);
        }
        let mut stmt = self
            .conn
            .prepare_cached(sql.select)
            .map_err(|e| sql_err(label, &ctx, e))?;
        let rows: Vec<(NodeId, u32)> = stmt
            .query_map([name], |r| Ok((r.get(0)?, r.get(1)?)))
            .and_then(|rows| rows.collect())
            .map_err(|e| sql_err(label, &ctx, e))?;
        Ok(Some(rows))
    }
}

/// A rusqlite error with its kind and a message naming the file and the context.
fn sql_err(label: &str, context: &str, e: rusqlite::Error) -> Error {
    let kind = kind_of(&e);
    let full = matches!(&e, rusqlite::Error::SqliteFailure(f, _) if f.code == ErrorCode::DiskFull);
    let hint = if full {
        " — the disk (or the map's size limit) is full; everything committed before is kept"
    } else {
        ""
    };
    Error::wrap(SqliteFailure {
        kind,
        message: format!("map {label}: {context}: {e}{hint}"),
        source: e,
    })
}

/// An edge row as stored.
struct RawEdge {
    a: i64,
    b: i64,
    similarity: f64,
    tentative: i64,
    inliers: i64,
    outcome: Option<String>,
    pose: Option<Vec<u8>>,
    kind: String,
}

impl RawEdge {
    fn decode(self, label: &str) -> Result<EdgeRecord> {
        let (a, b) = (self.a, self.b);
        let bad = |what: &str| {
            Error::new(
                ErrorKind::CorruptData,
                format!("map {label}: edge ({a}, {b}): {what}"),
            )
        };
        let id = |x: i64| u32::try_from(x).map_err(|_| bad("node id out of range"));
        let count = |x: i64, what: &str| u32::try_from(x).map_err(|_| bad(what));
        let outcome = match self.outcome {
            None => None,
            Some(s) => {
                Some(outcome_from(&s).ok_or_else(|| bad(&format!("unknown outcome `{s}`")))?)
            }
        };
        let pose = match self.pose {
            None => None,
            Some(p) => Some(decode_pose(&p).ok_or_else(|| bad("undecodable pose"))?),
        };
        Ok(EdgeRecord {
            a: id(a)?,
            b: id(b)?,
            similarity: self.similarity,
            tentative: count(self.tentative, "tentative count out of range")?,
            inliers: count(self.inliers, "inlier count out of range")?,
            outcome,
            pose,
            kind: kind_from(&self.kind)
                .ok_or_else(|| bad(&format!("unknown kind `{}`", self.kind)))?,
        })
    }
}

/// The two kinds of named node sets: labelings (places) and kept sets (reductions).
#[derive(Clone, Copy)]
enum SetTable {
    Places,
    Reductions,
}

/// The statements of one kind of named node set.
struct SetSql {
    /// What the set is called in messages.
    what: &'static str,
    /// Whether a set of that name was written (an empty set exists, a missing one does not).
    exists: &'static str,
    /// Its (node, label) rows by node.
    select: &'static str,
    delete: &'static str,
    register: &'static str,
    insert: &'static str,
}

impl SetTable {
    fn sql(self) -> SetSql {
        match self {
            SetTable::Places => SetSql {
                what: "labeling",
                exists: "SELECT 1 FROM place_sets WHERE name = ?1",
                select: "SELECT node, label FROM places WHERE name = ?1 ORDER BY node",
                delete: "DELETE FROM places WHERE name = ?1",
                register: "INSERT OR IGNORE INTO place_sets (name) VALUES (?1)",
                insert: "INSERT INTO places (name, node, label) VALUES (?1, ?2, ?3)",
            },
            SetTable::Reductions => SetSql {
                what: "kept set",
                exists: "SELECT 1 FROM reduction_sets WHERE name = ?1",
                select: "SELECT node, 0 FROM reductions WHERE name = ?1 ORDER BY node",
                delete: "DELETE FROM reductions WHERE name = ?1",
                register: "INSERT OR IGNORE INTO reduction_sets (name) VALUES (?1)",
                insert: "INSERT INTO reductions (name, node) VALUES (?1, ?2)",
            },
        }
    }
}

/// Replaces the set `name` by `rows` (node, label; the label is not stored for kept sets) inside
/// `tx`, registering the name so that an empty set reads back as empty, not absent.
fn replace_set(
    tx: &rusqlite::Transaction<'_>,
    table: SetTable,
    name: &str,
    rows: impl Iterator<Item = (NodeId, u32)>,
) -> rusqlite::Result<()> {
    let sql = table.sql();
    tx.execute(sql.delete, [name])?;
    tx.execute(sql.register, [name])?;
    let mut stmt = tx.prepare_cached(sql.insert)?;
    for (node, l) in rows {
        match table {
            SetTable::Places => stmt.execute(params![name, node, l])?,
            SetTable::Reductions => stmt.execute(params![name, node])?,
        };
    }
    Ok(())
}

/// Sets the meta value `key` (inserted or replaced) on `conn` (a connection or a transaction).
fn set_meta_in(conn: &Connection, label: &str, key: &str, value: &str) -> Result<()> {
    conn.execute(
        "INSERT INTO meta (key, value) VALUES (?1, ?2)
         ON CONFLICT (key) DO UPDATE SET value = excluded.value",
        params![key, value],
    )
    .map_err(|e| sql_err(label, &format!("cannot set `{key}`"), e))?;
    Ok(())
}

fn insert_edges(tx: &rusqlite::Transaction<'_>, label: &str, edges: &[EdgeRecord]) -> Result<()> {
    let mut stmt = tx
        .prepare_cached(UPSERT_EDGE)
        .map_err(|e| sql_err(label, "cannot write edges", e))?;
    for e in edges {
        let pose = e.pose.as_ref().map(encode_pose);
        stmt.execute(params![
            e.a,
            e.b,
            e.similarity,
            e.tentative,
            e.inliers,
            e.outcome.map(outcome_text),
            pose,
            kind_text(e.kind),
        ])
        .map_err(|err| sql_err(label, &format!("cannot write edge ({}, {})", e.a, e.b), err))?;
    }
    Ok(())
}

/// Validates names (non-empty, unique in the batch and not already stored) and inserts the
/// images with ids from `first`.
fn insert_images(
    tx: &rusqlite::Transaction<'_>,
    label: &str,
    first: u32,
    images: &[NewImage<'_>],
) -> Result<Vec<NodeId>> {
    let mut seen = HashSet::with_capacity(images.len());
    let mut counts = Vec::with_capacity(images.len());
    {
        let mut lookup = tx
            .prepare_cached("SELECT id FROM images WHERE name = ?1")
            .map_err(|e| sql_err(label, "cannot look up image names", e))?;
        for image in images {
            counts.push(validate_image(label, image)?);
            if !seen.insert(image.name) {
                return Err(Error::invalid(format!(
                    "map {label}: image name `{}` appears twice in the batch",
                    image.name
                )));
            }
            let old: Option<i64> = lookup
                .query_row([image.name], |r| r.get(0))
                .optional()
                .map_err(|e| sql_err(label, "cannot look up image names", e))?;
            if let Some(old) = old {
                return Err(Error::invalid(format!(
                    "map {label}: an image named `{}` already exists (id {old})",
                    image.name
                )));
            }
        }
    }
    let n = u32::try_from(images.len())
        .ok()
        .and_then(|n| first.checked_add(n))
        .ok_or_else(|| Error::invalid(format!("map {label}: too many images")))?;
    let mut stmt = tx
        .prepare_cached(INSERT_IMAGE)
        .map_err(|e| sql_err(label, "cannot write images", e))?;
    let ids: Vec<NodeId> = (first..n).collect();
    for ((image, &id), &nf) in images.iter().zip(&ids).zip(&counts) {
        let blob = serialize::encode(image.features);
        stmt.execute(params![
            id,
            image.name,
            image.camera,
            image.width,
            image.height,
            nf,
            blob
        ])
        .map_err(|e| sql_err(label, &format!("cannot write image `{}`", image.name), e))?;
    }
    Ok(ids)
}

impl MapStore for SqliteStore {
    fn backend(&self) -> &str {
        "sqlite"
    }

    fn writer(&self) -> Option<String> {
        if self._file.is_none() || !self.read_only {
            // In memory, or this store is the writer.
            return None;
        }
        Self::writer_of(Path::new(&self.label))
    }

    fn schema_version(&self) -> Result<u32> {
        let v: i64 = self
            .conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|e| sql_err(&self.label, "cannot read the schema version", e))?;
        u32::try_from(v).map_err(|_| {
            Error::new(
                ErrorKind::CorruptData,
                format!("map {}: schema version {v}", self.label),
            )
        })
    }

    fn add_image(&mut self, image: &NewImage<'_>, links: &[EdgeRecord]) -> Result<NodeId> {
        self.check_writable(&format!("add image `{}`", image.name))?;
        let label = self.label.as_str();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, "cannot begin a transaction", e))?;
        let id = Self::next_id(&tx, label)?;
        let n_after = id
            .checked_add(1)
            .ok_or_else(|| Error::invalid(format!("map {label}: too many images")))?;
        validate_image(label, image)?;
        let links = &with_new_node(links, id);
        for link in links {
            validate_edge(label, link, n_after).map_err(|e| {
                Error::new(
                    e.kind(),
                    format!(
                        "{} (link of new image `{}`, id {id})",
                        e.message(),
                        image.name
                    ),
                )
            })?;
        }
        let ids = insert_images(&tx, label, id, std::slice::from_ref(image))?;
        insert_edges(&tx, label, links)?;
        tx.commit()
            .map_err(|e| sql_err(label, &format!("cannot commit image `{}`", image.name), e))?;
        Ok(ids.first().copied().unwrap_or(id))
    }

    fn add_images(&mut self, images: &[NewImage<'_>]) -> Result<Vec<NodeId>> {
        self.check_writable("add images")?;
        let label = self.label.as_str();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, "cannot begin a transaction", e))?;
        let first = Self::next_id(&tx, label)?;
        let ids = insert_images(&tx, label, first, images)?;
        tx.commit()
            .map_err(|e| sql_err(label, "cannot commit images", e))?;
        Ok(ids)
    }

    fn add_map(
        &mut self,
        images: &[NewImage<'_>],
        edges: &[EdgeRecord],
        meta: &[(&str, &str)],
    ) -> Result<Vec<NodeId>> {
        self.check_writable("add a map")?;
        let label = self.label.as_str();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, "cannot begin a transaction", e))?;
        let first = Self::next_id(&tx, label)?;
        if first > 0 {
            return Err(Error::invalid(format!(
                "map {label}: already holds {first} images; a batch map goes into an empty one"
            )));
        }
        let n = u32::try_from(images.len())
            .map_err(|_| Error::invalid(format!("map {label}: too many images")))?;
        for e in edges {
            validate_edge(label, e, n)?;
        }
        let ids = insert_images(&tx, label, 0, images)?;
        insert_edges(&tx, label, edges)?;
        for (key, value) in meta {
            set_meta_in(&tx, label, key, value)?;
        }
        tx.commit()
            .map_err(|e| sql_err(label, "cannot commit the map", e))?;
        Ok(ids)
    }

    fn add_frame(
        &mut self,
        frame: &NewFrame<'_>,
        image: Option<&NewImage<'_>>,
        links: &[EdgeRecord],
    ) -> Result<NodeId> {
        self.check_writable(&format!("add frame `{}`", frame.name))?;
        let label = self.label.as_str();
        if self.schema_version()? < FRAMES_VERSION {
            return Err(Error::new(
                ErrorKind::Unsupported,
                format!("map {label}: schema too old for frames (open it read-write to migrate)"),
            ));
        }
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, "cannot begin a transaction", e))?;
        let next_seq: i64 = tx
            .query_row("SELECT coalesce(max(seq) + 1, 0) FROM frames", [], |r| {
                r.get(0)
            })
            .map_err(|e| sql_err(label, "cannot count the frames", e))?;
        if let Some(after) = frame.expected_seq {
            let changed: i64 = tx
                .query_row(
                    "SELECT count(*) FROM frames
                     WHERE seq >= ?1 AND (added = 1 OR length(parallax) > 0)",
                    [i64::try_from(after).unwrap_or(i64::MAX)],
                    |r| r.get(0),
                )
                .map_err(|e| sql_err(label, "cannot count the frames", e))?;
            if changed > 0 {
                return Err(conflict(label, frame.name, after, changed));
            }
        }
        let next = Self::next_id(&tx, label)?;
        let (node, n_after) = match image {
            Some(im) => {
                if im.name != frame.name {
                    return Err(Error::invalid(format!(
                        "map {label}: frame `{}` stored as image `{}`",
                        frame.name, im.name
                    )));
                }
                validate_image(label, im)?;
                let n_after = next
                    .checked_add(1)
                    .ok_or_else(|| Error::invalid(format!("map {label}: too many images")))?;
                (next, n_after)
            }
            None => {
                if frame.node >= next {
                    return Err(Error::invalid(format!(
                        "map {label}: frame `{}` matched node {}, but the map has {next} images",
                        frame.name, frame.node
                    )));
                }
                (frame.node, next)
            }
        };
        let resolved;
        let links = if image.is_some() {
            resolved = with_new_node(links, next);
            &resolved[..]
        } else {
            links
        };
        for link in links {
            validate_edge(label, link, n_after).map_err(|e| {
                Error::new(
                    e.kind(),
                    format!("{} (link of frame `{}`)", e.message(), frame.name),
                )
            })?;
        }
        if let Some(im) = image {
            insert_images(&tx, label, next, std::slice::from_ref(im))?;
        }
        insert_edges(&tx, label, links)?;
        let features = frame.features.map(serialize::encode);
        let mut parallax = Vec::with_capacity(frame.parallax.len() * 16);
        for &(a, b, p) in frame.parallax {
            parallax.extend_from_slice(&a.to_le_bytes());
            parallax.extend_from_slice(&b.to_le_bytes());
            parallax.extend_from_slice(&p.to_le_bytes());
        }
        let err = |e| sql_err(label, &format!("cannot record frame `{}`", frame.name), e);
        // Only the latest frame of each track keeps its features: only the track's previous one
        // can hold any (a lookup in the index on (track, seq), not a scan of every frame).
        tx.execute(
            "UPDATE frames SET features = NULL
             WHERE seq = (SELECT max(seq) FROM frames WHERE track = ?1) AND features IS NOT NULL",
            [frame.track],
        )
        .map_err(err)?;
        tx.execute(
            "INSERT INTO frames (seq, name, node, added, camera, width, height, features, parallax,
                                 track)
             VALUES (?9, ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?10)",
            params![
                frame.name,
                node,
                image.is_some(),
                frame.camera,
                frame.width,
                frame.height,
                features,
                parallax,
                next_seq,
                frame.track
            ],
        )
        .map_err(|e| match kind_of(&e) {
            ErrorKind::InvalidParameter | ErrorKind::CorruptData => Error::invalid(format!(
                "map {label}: frame `{}` is already recorded",
                frame.name
            )),
            _ => err(e),
        })?;
        tx.commit()
            .map_err(|e| sql_err(label, &format!("cannot commit frame `{}`", frame.name), e))?;
        Ok(node)
    }

    fn frames(&self) -> Result<Vec<FrameRecord>> {
        self.frames_from(0)
    }

    fn frames_from(&self, from: u64) -> Result<Vec<FrameRecord>> {
        let label = &self.label;
        let version = self.schema_version()?;
        if version < FRAMES_VERSION {
            return Ok(Vec::new());
        }
        // A read-only store reads a version-3 file without migrating it: its frames have no track.
        let track = if version >= TRACKS_VERSION {
            "track"
        } else {
            "''"
        };
        let mut stmt = self
            .conn
            .prepare_cached(&format!(
                "SELECT seq, name, node, added, camera, width, height, parallax, {track}
                 FROM frames WHERE seq >= ?1 ORDER BY seq"
            ))
            .map_err(|e| sql_err(label, "cannot read frames", e))?;
        let rows = stmt
            .query_map([i64::try_from(from).unwrap_or(i64::MAX)], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, NodeId>(2)?,
                    r.get::<_, bool>(3)?,
                    r.get::<_, String>(4)?,
                    r.get::<_, u32>(5)?,
                    r.get::<_, u32>(6)?,
                    r.get::<_, Vec<u8>>(7)?,
                    r.get::<_, String>(8)?,
                ))
            })
            .and_then(|rows| rows.collect::<rusqlite::Result<Vec<_>>>())
            .map_err(|e| sql_err(label, "cannot read frames", e))?;
        rows.into_iter()
            .map(
                |(seq, name, node, added, camera, width, height, blob, track)| {
                    let seq = u64::try_from(seq).map_err(|_| {
                        Error::new(
                            ErrorKind::CorruptData,
                            format!("map {label}: frame `{name}` has sequence number {seq}"),
                        )
                    })?;
                    if blob.len() % 16 != 0 {
                        return Err(Error::new(
                            ErrorKind::CorruptData,
                            format!(
                                "map {label}: frame `{name}`: parallax of {} bytes",
                                blob.len()
                            ),
                        ));
                    }
                    let parallax = blob
                        .chunks_exact(16)
                        .map(|c| {
                            let u =
                                |i: usize| u32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                            let mut f = [0u8; 8];
                            f.copy_from_slice(&c[8..16]);
                            (u(0), u(4), f64::from_le_bytes(f))
                        })
                        .collect();
                    Ok(FrameRecord {
                        seq,
                        name,
                        node,
                        added,
                        camera,
                        width,
                        height,
                        parallax,
                        track,
                    })
                },
            )
            .collect()
    }

    fn frame_features(&self, seq: u64) -> Result<Option<FeatureSet>> {
        let label = &self.label;
        if self.schema_version()? < FRAMES_VERSION {
            return Ok(None);
        }
        let blob: Option<Option<Vec<u8>>> = self
            .conn
            .query_row(
                "SELECT features FROM frames WHERE seq = ?1",
                [i64::try_from(seq).unwrap_or(i64::MAX)],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| sql_err(label, &format!("cannot read frame {seq}"), e))?;
        match blob.flatten() {
            None => Ok(None),
            Some(b) => serialize::decode(&b).map(Some).map_err(|e| {
                Error::new(
                    ErrorKind::CorruptData,
                    format!("map {label}: features of frame {seq}: {e}"),
                )
            }),
        }
    }

    fn put_edges(&mut self, edges: &[EdgeRecord]) -> Result<()> {
        self.check_writable("write edges")?;
        let label = self.label.as_str();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, "cannot begin a transaction", e))?;
        let n = Self::next_id(&tx, label)?;
        for e in edges {
            validate_edge(label, e, n)?;
        }
        insert_edges(&tx, label, edges)?;
        tx.commit()
            .map_err(|e| sql_err(label, "cannot commit edges", e))?;
        Ok(())
    }

    fn image_count(&self) -> Result<usize> {
        Ok(Self::next_id(&self.conn, &self.label)? as usize)
    }

    fn images(&self) -> Result<Vec<ImageRecord>> {
        let label = &self.label;
        let mut stmt = self
            .conn
            .prepare_cached(&format!("SELECT {IMAGE_COLUMNS} FROM images ORDER BY id"))
            .map_err(|e| sql_err(label, "cannot read images", e))?;
        let rows = stmt
            .query_map([], image_row)
            .and_then(|rows| rows.collect::<rusqlite::Result<Vec<_>>>())
            .map_err(|e| sql_err(label, "cannot read images", e))?;
        Ok(rows)
    }

    fn image_by_name(&self, name: &str) -> Result<Option<ImageRecord>> {
        let label = &self.label;
        self.conn
            .prepare_cached(&format!(
                "SELECT {IMAGE_COLUMNS} FROM images WHERE name = ?1"
            ))
            .and_then(|mut stmt| stmt.query_row([name], image_row).optional())
            .map_err(|e| sql_err(label, &format!("cannot read image `{name}`"), e))
    }

    fn features(&self, id: NodeId) -> Result<FeatureSet> {
        let label = &self.label;
        let row: Option<(String, u32, Vec<u8>)> = self
            .conn
            .prepare_cached("SELECT name, n_features, features FROM images WHERE id = ?1")
            .and_then(|mut stmt| {
                stmt.query_row([id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
                    .optional()
            })
            .map_err(|e| sql_err(label, &format!("cannot read the features of image {id}"), e))?;
        let Some((name, n, blob)) = row else {
            return Err(Error::new(
                ErrorKind::NotFound,
                format!("map {label}: no image with id {id}"),
            ));
        };
        let set = serialize::decode(&blob).map_err(|e| {
            Error::new(
                ErrorKind::CorruptData,
                format!("map {label}: features of image {id} `{name}`: {e}"),
            )
        })?;
        if set.len() != n as usize {
            return Err(Error::new(
                ErrorKind::CorruptData,
                format!(
                    "map {label}: features of image {id} `{name}`: {} features stored, {n} recorded",
                    set.len()
                ),
            ));
        }
        Ok(set)
    }

    fn edges(&self) -> Result<Vec<EdgeRecord>> {
        self.query_edges(
            &format!("SELECT {EDGE_COLUMNS} FROM edges ORDER BY a, b"),
            [],
            "edges",
        )
    }

    fn images_from(&self, first: NodeId) -> Result<Vec<ImageRecord>> {
        let label = &self.label;
        let mut stmt = self
            .conn
            .prepare_cached(&format!(
                "SELECT {IMAGE_COLUMNS} FROM images WHERE id >= ?1 ORDER BY id"
            ))
            .map_err(|e| sql_err(label, "cannot read images", e))?;
        let rows = stmt
            .query_map([first], image_row)
            .and_then(|rows| rows.collect::<rusqlite::Result<Vec<_>>>())
            .map_err(|e| sql_err(label, "cannot read images", e))?;
        Ok(rows)
    }

    fn edges_of(&self, pairs: &[(NodeId, NodeId)]) -> Result<Vec<EdgeRecord>> {
        let mut sorted = pairs.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        let mut out = Vec::with_capacity(sorted.len());
        for (a, b) in sorted {
            out.extend(self.query_edges(
                &format!("SELECT {EDGE_COLUMNS} FROM edges WHERE a = ?1 AND b = ?2"),
                [a, b],
                "edges",
            )?);
        }
        Ok(out)
    }

    fn set_places(&mut self, name: &str, labels: &[(NodeId, u32)]) -> Result<()> {
        self.check_writable(&format!("write labeling `{name}`"))?;
        let label = self.label.as_str();
        let ctx = format!("cannot write labeling `{name}`");
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, &ctx, e))?;
        let n = Self::next_id(&tx, label)?;
        let mut seen = HashSet::with_capacity(labels.len());
        for &(node, _) in labels {
            if node >= n {
                return Err(Error::invalid(format!(
                    "map {label}: labeling `{name}`: node {node} does not exist (the map has {n} images)"
                )));
            }
            if !seen.insert(node) {
                return Err(Error::invalid(format!(
                    "map {label}: labeling `{name}`: node {node} is labeled twice"
                )));
            }
        }
        replace_set(&tx, SetTable::Places, name, labels.iter().copied())
            .and_then(|()| tx.commit())
            .map_err(|e| sql_err(label, &ctx, e))
    }

    fn places(&self, name: &str) -> Result<Option<Vec<(NodeId, u32)>>> {
        self.read_set(SetTable::Places, name)
    }

    fn set_reduction(&mut self, name: &str, kept: &[NodeId]) -> Result<()> {
        self.check_writable(&format!("write kept set `{name}`"))?;
        let label = self.label.as_str();
        let ctx = format!("cannot write kept set `{name}`");
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, &ctx, e))?;
        let n = Self::next_id(&tx, label)?;
        if let Some(&bad) = kept.iter().find(|&&k| k >= n) {
            return Err(Error::invalid(format!(
                "map {label}: kept set `{name}`: node {bad} does not exist (the map has {n} images)"
            )));
        }
        let mut sorted = kept.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        replace_set(
            &tx,
            SetTable::Reductions,
            name,
            sorted.iter().map(|&node| (node, 0)),
        )
        .and_then(|()| tx.commit())
        .map_err(|e| sql_err(label, &ctx, e))
    }

    fn reduction(&self, name: &str) -> Result<Option<Vec<NodeId>>> {
        Ok(self
            .read_set(SetTable::Reductions, name)?
            .map(|v| v.into_iter().map(|(n, _)| n).collect()))
    }

    fn put_blob(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        self.check_writable(&format!("write blob `{name}`"))?;
        let label = self.label.as_str();
        self.conn
            .execute(
                "INSERT INTO blobs (name, data) VALUES (?1, ?2)
                 ON CONFLICT (name) DO UPDATE SET data = excluded.data",
                params![name, bytes],
            )
            .map_err(|e| sql_err(label, &format!("cannot write blob `{name}`"), e))?;
        Ok(())
    }

    fn put_blob_if_absent(&mut self, name: &str, bytes: &[u8]) -> Result<Vec<u8>> {
        self.check_writable(&format!("write blob `{name}`"))?;
        let label = self.label.as_str();
        let ctx = format!("cannot write blob `{name}`");
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, &ctx, e))?;
        tx.execute(
            "INSERT INTO blobs (name, data) VALUES (?1, ?2) ON CONFLICT (name) DO NOTHING",
            params![name, bytes],
        )
        .map_err(|e| sql_err(label, &ctx, e))?;
        let stored: Vec<u8> = tx
            .query_row("SELECT data FROM blobs WHERE name = ?1", [name], |r| {
                r.get(0)
            })
            .map_err(|e| sql_err(label, &ctx, e))?;
        tx.commit().map_err(|e| sql_err(label, &ctx, e))?;
        Ok(stored)
    }

    fn blob(&self, name: &str) -> Result<Option<Vec<u8>>> {
        self.conn
            .query_row("SELECT data FROM blobs WHERE name = ?1", [name], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| sql_err(&self.label, &format!("cannot read blob `{name}`"), e))
    }

    fn set_meta(&mut self, key: &str, value: &str) -> Result<()> {
        self.check_writable(&format!("set `{key}`"))?;
        let label = self.label.as_str();
        set_meta_in(&self.conn, label, key, value)
    }

    fn set_meta_if_absent(&mut self, key: &str, value: &str) -> Result<String> {
        self.check_writable(&format!("set `{key}`"))?;
        let label = self.label.as_str();
        let ctx = format!("cannot set `{key}`");
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| sql_err(label, &ctx, e))?;
        tx.execute(
            "INSERT INTO meta (key, value) VALUES (?1, ?2) ON CONFLICT (key) DO NOTHING",
            params![key, value],
        )
        .map_err(|e| sql_err(label, &ctx, e))?;
        let stored: String = tx
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .map_err(|e| sql_err(label, &ctx, e))?;
        tx.commit().map_err(|e| sql_err(label, &ctx, e))?;
        Ok(stored)
    }

    fn meta(&self, key: &str) -> Result<Option<String>> {
        self.conn
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()
            .map_err(|e| sql_err(&self.label, &format!("cannot read `{key}`"), e))
    }

    fn names(&self, kind: Named) -> Result<Vec<String>> {
        let (table, column) = kind.table_and_column();
        let err = |e| sql_err(&self.label, &format!("cannot list the {table}"), e);
        let mut stmt = self
            .conn
            .prepare(&format!("SELECT {column} FROM {table} ORDER BY {column}"))
            .map_err(err)?;
        let rows = stmt.query_map([], |r| r.get(0)).map_err(err)?;
        rows.collect::<std::result::Result<Vec<String>, _>>()
            .map_err(err)
    }
}

// Every schema version has exactly one migration step leading to it.
const _: () = assert!(MIGRATIONS.len() == SCHEMA_VERSION as usize);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::EdgeKind;
    use crate::store::codec::POSE_BYTES;
    use nalgebra::{Rotation3, Unit, Vector3};
    use topomap_traits::{Outcome, RelativePose};

    fn schema_of(conn: &Connection) -> Vec<(String, String)> {
        let mut stmt = conn
            .prepare("SELECT name, sql FROM sqlite_schema WHERE sql IS NOT NULL ORDER BY name")
            .expect("prepare");
        stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .and_then(|rows| rows.collect())
            .expect("schema")
    }

    #[test]
    fn pose_encoding_round_trips_bit_exactly() {
        let p = RelativePose {
            rotation: Rotation3::from_euler_angles(0.1, -2.9, 1e-300),
            translation: Unit::new_normalize(Vector3::new(-0.0, 3.0, f64::MIN_POSITIVE)),
        };
        let bytes = encode_pose(&p);
        assert_eq!(bytes.len(), POSE_BYTES);
        let q = decode_pose(&bytes).expect("decode");
        let bits = |p: &RelativePose| {
            p.rotation
                .matrix()
                .iter()
                .chain(p.translation.iter())
                .map(|x| x.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&p), bits(&q));
    }

    #[test]
    fn damaged_pose_bytes_are_rejected() {
        let p = RelativePose {
            rotation: Rotation3::identity(),
            translation: Vector3::z_axis(),
        };
        let bytes = encode_pose(&p);
        assert!(decode_pose(&bytes[..95]).is_none());
        let mut nan = bytes.clone();
        nan[..8].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(decode_pose(&nan).is_none());
    }

    #[test]
    fn outcome_and_kind_texts_round_trip() {
        for o in [
            Outcome::Verified,
            Outcome::Planar,
            Outcome::PureRotation,
            Outcome::TooFewInliers,
            Outcome::Degenerate,
        ] {
            assert_eq!(outcome_from(outcome_text(o)), Some(o));
        }
        for k in [EdgeKind::Pair, EdgeKind::Sequence] {
            assert_eq!(kind_from(kind_text(k)), Some(k));
        }
        assert_eq!(outcome_from("Verified"), None);
        assert_eq!(kind_from(""), None);
    }

    #[test]
    fn migrating_from_every_version_gives_the_fresh_schema() {
        let fresh = SqliteStore::in_memory().expect("fresh");
        let want = schema_of(&fresh.conn);
        for from in 1..SCHEMA_VERSION {
            let conn = Connection::open_in_memory().expect("conn");
            for step in &MIGRATIONS[..from as usize] {
                conn.execute_batch(step).expect("step");
            }
            conn.pragma_update(None, "application_id", APPLICATION_ID)
                .expect("id");
            conn.pragma_update(None, "user_version", from)
                .expect("version");
            let mut store = SqliteStore {
                conn,
                label: format!("v{from}"),
                read_only: false,
                _file: None,
            };
            assert_eq!(store.identify(Mode::ReadWrite).expect("identify"), from);
            store.migrate(from).expect("migrate");
            assert_eq!(store.schema_version().expect("version"), SCHEMA_VERSION);
            assert_eq!(schema_of(&store.conn), want, "from version {from}");
        }
    }

    #[test]
    fn neighbour_query_uses_the_index_on_b() {
        let store = SqliteStore::in_memory().expect("store");
        let mut stmt = store
            .conn
            .prepare("EXPLAIN QUERY PLAN SELECT a FROM edges WHERE b = 3")
            .expect("plan");
        let plan: Vec<String> = stmt
            .query_map([], |r| r.get::<_, String>(3))
            .and_then(|rows| rows.collect())
            .expect("plan rows");
        assert!(plan.iter().any(|p| p.contains("edges_b")), "{plan:?}");
    }

    #[test]
    fn sqlite_codes_map_to_error_kinds() {
        let failure =
            |code: i32| rusqlite::Error::SqliteFailure(rusqlite::ffi::Error::new(code), None);
        assert_eq!(
            kind_of(&failure(rusqlite::ffi::SQLITE_CORRUPT)),
            ErrorKind::CorruptData
        );
        assert_eq!(
            kind_of(&failure(rusqlite::ffi::SQLITE_NOTADB)),
            ErrorKind::CorruptData
        );
        assert_eq!(
            kind_of(&failure(rusqlite::ffi::SQLITE_IOERR)),
            ErrorKind::Io
        );
        assert_eq!(kind_of(&failure(rusqlite::ffi::SQLITE_BUSY)), ErrorKind::Io);
        assert_eq!(kind_of(&failure(rusqlite::ffi::SQLITE_FULL)), ErrorKind::Io);
        assert_eq!(
            kind_of(&failure(rusqlite::ffi::SQLITE_CONSTRAINT)),
            ErrorKind::InvalidParameter
        );
    }

    #[test]
    fn sqlite_store_is_send() {
        fn send<T: Send>() {}
        send::<SqliteStore>();
    }
}
