//! # topomap-postgres
//!
//! The [`MapStore`] on a PostgreSQL server: one map that several robots (or mapping processes)
//! write and read at once. SQLite (`topomap_map::SqliteStore`) stays the embedded default; this
//! store is for a fleet's shared map.
//!
//! ## Where a map lives
//! A map is a PostgreSQL **schema** `topomap_<name>` in a database, so one server (and one
//! database) holds many maps. [`PostgresStore::connect`] takes a URL
//! `postgresql://user[:password]@host[:port]/database[?options][&map=NAME]`; `map` (default
//! `default`; letters, digits and `_`, at most 40) selects the map, every other option goes to the
//! client (`host=/run/postgresql` for a Unix socket, `connect_timeout=…`, …).
//!
//! ## Schema
//! Tables `marker` (one row: the application `topomap` and the schema version, so another
//! application's schema of the same name is refused), `meta`, `images` (features as `bytea` in the
//! checksummed encoding of `topomap_features::serialize`), `edges` (poses as the 96-byte encoding
//! of [`codec::encode_pose`], outcome and kind as text: the same bytes as the SQLite file), `frames`,
//! `place_sets`/`places`, `reduction_sets`/`reductions`, `blobs`; an index on `edges (b)` for the
//! neighbour queries. The schema version is the map-store schema version
//! ([`SCHEMA_VERSION`], as the SQLite file's `user_version`); a map of a newer version is refused
//! with `Unsupported`.
//!
//! ## Migrations
//! The first server schema is version 3 (the SQLite file's versions 1–3 in one step); every later
//! version is one step of `MIGRATIONS`, applied to a new map at once and to an older map when a
//! writer opens it (all steps in one transaction holding the map's lock; a reader reads an older
//! map as it is). Version 4 adds `frames.track` (the robot a frame came from) and an index on
//! `frames (track, seq)`.
//!
//! ## Many writers
//! Every mutating call is one transaction that first takes the map's transaction-level advisory
//! lock (`pg_advisory_xact_lock` on a key derived from the schema name): writers of one map take
//! turns call by call, ids are allocated inside the transaction (dense, never guessed), and no
//! transaction can fail with a serialization conflict. Readers are never blocked (each read sees
//! the committed state at its start). A writer names its new image [`NEW_NODE`] in the links it
//! gives with it. Which writer keeps state between calls (an online builder) is the caller's
//! business; the store holds none.
//!
//! ## Faults
//! A call that finds the connection gone (a server restart, a network cut) reconnects and runs its
//! transaction again, up to [`RETRIES`] times; an image or frame whose transaction committed just
//! before the connection broke is recognized by its name and identical content and not stored
//! twice. Serialization failures and deadlocks (from other clients of the database) are retried
//! the same way.
//!
//! ## Errors
//! As the [`MapStore`] contract: `NotFound` (unknown id or name, a database that does not exist),
//! `InvalidParameter` (a duplicate name, a link to a missing node, a bad URL or map name),
//! `CorruptData` (a schema that is not a topomap map, undecodable features), `Unsupported` (a
//! newer schema), `Io` (the server cannot be reached, or refuses).
#![deny(missing_docs)]

pub mod testing;

use std::fmt;
use std::time::Duration;

use postgres::error::SqlState;
use postgres::{Client, Config, GenericClient, NoTls, Transaction};
use topomap_features::serialize;
use topomap_traits::store::codec::{
    conflict, decode_pose, encode_pose, kind_from, kind_text, outcome_from, outcome_text,
    validate_edge, validate_image, with_new_node,
};
pub use topomap_traits::store::{
    EdgeRecord, FrameRecord, ImageRecord, MapStore, NEW_NODE, Named, NewFrame, NewImage, NodeId,
};
use topomap_traits::{Error, ErrorKind, FeatureSet, HasErrorKind, Result};

/// The map-store schema version this store writes (the SQLite store's `SCHEMA_VERSION`).
pub const SCHEMA_VERSION: u32 = 4;

/// The version [`SCHEMA`] creates; `MIGRATIONS` go on from there.
const BASE_VERSION: u32 = 3;

/// `MIGRATIONS[i]` upgrades version `BASE_VERSION + i` to the next.
const MIGRATIONS: &[&str] = &[
    // 3 → 4: frames of several robots (tracks) in one map.
    "ALTER TABLE frames ADD COLUMN track TEXT NOT NULL DEFAULT '';
     CREATE INDEX frames_track ON frames (track, seq);",
];

// Every version after the base has exactly one step.
const _: () = assert!(BASE_VERSION + MIGRATIONS.len() as u32 == SCHEMA_VERSION);

/// The first version with `frames.track`.
const TRACKS_VERSION: u32 = 4;

/// The application name in every map's `marker` table.
pub const APPLICATION: &str = "topomap";

/// The map name when the URL gives none.
pub const DEFAULT_MAP: &str = "default";

/// How many times a call runs its transaction again after a lost connection or a serialization
/// failure before it fails with `Io`.
pub const RETRIES: u32 = 8;

/// The whole schema of a new map, in the map's schema (created by [`PostgresStore::create`]).
const SCHEMA: &str = "
    CREATE TABLE marker (
        application    TEXT NOT NULL,
        schema_version INTEGER NOT NULL
    );
    CREATE TABLE meta (
        key   TEXT PRIMARY KEY,
        value TEXT NOT NULL
    );
    CREATE TABLE images (
        id         BIGINT PRIMARY KEY CHECK (id >= 0),
        name       TEXT NOT NULL UNIQUE,
        camera     TEXT NOT NULL,
        width      BIGINT NOT NULL CHECK (width >= 0),
        height     BIGINT NOT NULL CHECK (height >= 0),
        n_features BIGINT NOT NULL CHECK (n_features >= 0),
        features   BYTEA NOT NULL
    );
    CREATE TABLE edges (
        a          BIGINT NOT NULL REFERENCES images(id),
        b          BIGINT NOT NULL REFERENCES images(id),
        similarity DOUBLE PRECISION NOT NULL,
        tentative  BIGINT NOT NULL CHECK (tentative >= 0),
        inliers    BIGINT NOT NULL CHECK (inliers >= 0),
        outcome    TEXT CHECK (outcome IN
                       ('verified', 'planar', 'pure_rotation', 'too_few_inliers', 'degenerate')),
        pose       BYTEA CHECK (pose IS NULL OR length(pose) = 96),
        kind       TEXT NOT NULL CHECK (kind IN ('pair', 'sequence')),
        PRIMARY KEY (a, b),
        CHECK (a < b)
    );
    CREATE INDEX edges_b ON edges (b);
    -- Descriptors do not compress: store them out of line without trying.
    ALTER TABLE images ALTER COLUMN features SET STORAGE EXTERNAL;
    CREATE TABLE place_sets (name TEXT PRIMARY KEY);
    CREATE TABLE places (
        name  TEXT NOT NULL REFERENCES place_sets(name),
        node  BIGINT NOT NULL REFERENCES images(id),
        label BIGINT NOT NULL CHECK (label >= 0),
        PRIMARY KEY (name, node)
    );
    CREATE TABLE reduction_sets (name TEXT PRIMARY KEY);
    CREATE TABLE reductions (
        name TEXT NOT NULL REFERENCES reduction_sets(name),
        node BIGINT NOT NULL REFERENCES images(id),
        PRIMARY KEY (name, node)
    );
    CREATE TABLE blobs (
        name TEXT PRIMARY KEY,
        data BYTEA NOT NULL
    );
    CREATE TABLE frames (
        seq      BIGINT PRIMARY KEY CHECK (seq >= 0),
        name     TEXT NOT NULL UNIQUE,
        node     BIGINT NOT NULL REFERENCES images(id),
        added    BOOLEAN NOT NULL,
        camera   TEXT NOT NULL,
        width    BIGINT NOT NULL CHECK (width >= 0),
        height   BIGINT NOT NULL CHECK (height >= 0),
        features BYTEA,
        parallax BYTEA NOT NULL
    );
";

/// Where a map lives: the client configuration and the map's schema.
#[derive(Clone)]
pub struct Location {
    config: Config,
    map: String,
    /// The URL without its password, for messages.
    label: String,
}

impl fmt::Debug for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Location({})", self.label)
    }
}

impl Location {
    /// Parses `postgresql://…[?…][&map=NAME]` (also `postgres://`).
    ///
    /// Errors (`InvalidParameter`): not a PostgreSQL URL, a bad option, a bad map name.
    pub fn parse(url: &str) -> Result<Location> {
        let bad = |why: String| Error::invalid(format!("map URL {}: {why}", redact(url)));
        if !is_url(url) {
            return Err(bad("not a postgresql:// URL".into()));
        }
        let (base, query) = url.split_once('?').unwrap_or((url, ""));
        let mut map = DEFAULT_MAP.to_string();
        let mut rest = Vec::new();
        for part in query.split('&').filter(|p| !p.is_empty()) {
            match part.split_once('=') {
                Some(("map", name)) => map = name.to_string(),
                _ => rest.push(part),
            }
        }
        check_map_name(&map).map_err(|e| bad(e.message().to_string()))?;
        let client = if rest.is_empty() {
            base.to_string()
        } else {
            format!("{base}?{}", rest.join("&"))
        };
        let config: Config = client.parse().map_err(|e| bad(format!("{e}")))?;
        let label = format!("{}?map={map}", redact(base));
        Ok(Location { config, map, label })
    }

    /// The map's name.
    pub fn map(&self) -> &str {
        &self.map
    }

    /// The map's schema (`topomap_<name>`).
    pub fn schema(&self) -> String {
        format!("topomap_{}", self.map)
    }

    /// The URL without its password, for messages.
    pub fn label(&self) -> &str {
        &self.label
    }

    fn connect(&self) -> Result<Client> {
        let mut config = self.config.clone();
        if config.get_connect_timeout().is_none() {
            config.connect_timeout(Duration::from_secs(10));
        }
        config.application_name("topomap");
        config
            .connect(NoTls)
            .map_err(|e| pg_err(&self.label, "cannot connect", &e))
    }
}

/// Whether `s` is a PostgreSQL URL (`postgresql://` or `postgres://`), i.e. a map on a server
/// rather than a file path.
pub fn is_url(s: &str) -> bool {
    s.starts_with("postgresql://") || s.starts_with("postgres://")
}

/// `url` with its password replaced by `***`.
fn redact(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_string();
    };
    match rest.split_once('@') {
        Some((user, host)) if user.contains(':') => {
            let name = user.split(':').next().unwrap_or("");
            format!("{scheme}://{name}:***@{host}")
        }
        _ => url.to_string(),
    }
}

/// A map name: 1–40 ASCII letters, digits or `_`, starting with a letter.
fn check_map_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= 40
        && name.starts_with(|c: char| c.is_ascii_alphabetic())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(format!(
            "map name `{name}`: use 1–40 letters, digits or _, starting with a letter"
        )))
    }
}

/// Whether the schema `schema` exists in the database of `client`.
fn schema_exists(client: &mut impl GenericClient, schema: &str, label: &str) -> Result<bool> {
    Ok(client
        .query_opt(
            "SELECT 1 FROM information_schema.schemata WHERE schema_name = $1",
            &[&schema],
        )
        .map_err(|e| pg_err(label, "cannot list the maps", &e))?
        .is_some())
}

/// What a failure of the server or the connection means for a call.
fn kind_of(e: &postgres::Error) -> ErrorKind {
    match e.code() {
        Some(c)
            if *c == SqlState::UNIQUE_VIOLATION
                || *c == SqlState::FOREIGN_KEY_VIOLATION
                || *c == SqlState::CHECK_VIOLATION
                || *c == SqlState::NOT_NULL_VIOLATION =>
        {
            ErrorKind::InvalidParameter
        }
        Some(c) if *c == SqlState::INVALID_CATALOG_NAME => ErrorKind::NotFound,
        Some(c) if *c == SqlState::UNDEFINED_TABLE || *c == SqlState::UNDEFINED_COLUMN => {
            ErrorKind::CorruptData
        }
        _ => ErrorKind::Io,
    }
}

/// Whether running the transaction again may succeed: the connection was lost (or never made),
/// the server is shutting down or starting, or the transaction lost a serialization conflict.
fn retryable(e: &postgres::Error) -> bool {
    if e.is_closed() {
        return true;
    }
    match e.code() {
        Some(c) => {
            *c == SqlState::T_R_SERIALIZATION_FAILURE
                || *c == SqlState::T_R_DEADLOCK_DETECTED
                || *c == SqlState::ADMIN_SHUTDOWN
                || *c == SqlState::CRASH_SHUTDOWN
                || *c == SqlState::CANNOT_CONNECT_NOW
                || *c == SqlState::CONNECTION_FAILURE
                || *c == SqlState::CONNECTION_EXCEPTION
        }
        // No SQLSTATE: an I/O error of the connection.
        None => true,
    }
}

fn pg_err(label: &str, what: &str, e: &postgres::Error) -> Error {
    let detail = e
        .as_db_error()
        .map(|d| d.message().to_string())
        .unwrap_or_else(|| e.to_string());
    Error::new(kind_of(e), format!("map {label}: {what}: {detail}"))
}

/// An error of a transaction body: the server's (maybe worth a retry) or the store's own.
enum TxError {
    Pg(postgres::Error, &'static str),
    Own(Error),
}

impl From<Error> for TxError {
    fn from(e: Error) -> Self {
        TxError::Own(e)
    }
}

/// `?` on a server call inside a transaction body, naming what failed.
trait Ctx<T> {
    fn what(self, what: &'static str) -> std::result::Result<T, TxError>;
}

impl<T> Ctx<T> for std::result::Result<T, postgres::Error> {
    fn what(self, what: &'static str) -> std::result::Result<T, TxError> {
        self.map_err(|e| TxError::Pg(e, what))
    }
}

type TxResult<T> = std::result::Result<T, TxError>;

/// A map on a PostgreSQL server (see the crate docs).
pub struct PostgresStore {
    location: Location,
    /// The connection (reads take `&self`; a `postgres::Client` needs `&mut`).
    client: std::cell::RefCell<Client>,
    read_only: bool,
    /// Transactions and reads run again after a lost connection or a conflict.
    retries: std::cell::Cell<u64>,
    /// Whether this store holds the map's exclusive-writer lock ([`PostgresStore::lock_exclusive`]).
    exclusive: bool,
    /// The tracks this store holds ([`PostgresStore::lock_track`]).
    tracks: Vec<String>,
    /// The schema version of the open map (read at open, set by a migration).
    version: std::cell::Cell<u32>,
    /// A read reconnected: the session locks (exclusive writer, tracks) are to be taken again
    /// before the next write.
    relock: std::cell::Cell<bool>,
    /// Whether the session holds a snapshot transaction ([`PostgresStore::open_snapshot`]).
    snapshot: std::cell::Cell<bool>,
    /// The advisory-lock key of the map (from its schema name).
    lock_key: i64,
}

impl fmt::Debug for PostgresStore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PostgresStore")
            .field("map", &self.location.label)
            .field("read_only", &self.read_only)
            .finish()
    }
}

/// The advisory-lock key of a schema: FNV-1a of its name.
fn lock_key(schema: &str) -> i64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in schema.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    i64::from_ne_bytes(h.to_ne_bytes())
}

/// The advisory-lock key of `track` within a map (xor-ed with the map's key; never 0 or 1, the
/// map's write lock and exclusive-writer lock).
fn track_key(track: &str) -> i64 {
    let mut h: u64 = 0x6b72_6163_7472_6f62;
    for b in track.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    i64::from_ne_bytes((h | 2).to_ne_bytes())
}

fn to_id(v: i64, what: &str) -> Result<NodeId> {
    NodeId::try_from(v).map_err(|_| Error::new(ErrorKind::CorruptData, format!("{what} {v}")))
}

fn to_u32(v: i64, what: &str) -> Result<u32> {
    u32::try_from(v).map_err(|_| Error::new(ErrorKind::CorruptData, format!("{what} {v}")))
}

impl PostgresStore {
    /// Creates the map at `url` (its schema and tables, one transaction) and returns a writer.
    ///
    /// Errors: `InvalidParameter` if the map exists already; the errors of [`open`](Self::open).
    pub fn create(url: &str) -> Result<PostgresStore> {
        let location = Location::parse(url)?;
        let mut client = location.connect()?;
        let schema = location.schema();
        let label = location.label.clone();
        let mut tx = client
            .transaction()
            .map_err(|e| pg_err(&label, "cannot begin", &e))?;
        tx.execute("SELECT pg_advisory_xact_lock($1)", &[&lock_key(&schema)])
            .map_err(|e| pg_err(&label, "cannot lock the map", &e))?;
        if schema_exists(&mut tx, &schema, &label)? {
            return Err(Error::invalid(format!(
                "map {label} exists already (schema {schema}); open it, or choose another map= name"
            )));
        }
        tx.batch_execute(&format!(
            "CREATE SCHEMA {schema}; SET LOCAL search_path TO {schema}; {SCHEMA}; {}",
            MIGRATIONS.join(";")
        ))
        .map_err(|e| pg_err(&label, "cannot create the map", &e))?;
        tx.execute(
            &format!("INSERT INTO {schema}.marker (application, schema_version) VALUES ($1, $2)"),
            &[&APPLICATION, &(SCHEMA_VERSION as i32)],
        )
        .map_err(|e| pg_err(&label, "cannot create the map", &e))?;
        tx.commit()
            .map_err(|e| pg_err(&label, "cannot commit the new map", &e))?;
        Self::with_client(location, client, false)
    }

    /// Opens the map at `url` for reading and writing (beside any other writers).
    ///
    /// Errors: `NotFound` (no such map, no such database), `CorruptData` (the schema is not a
    /// topomap map), `Unsupported` (a newer schema), `Io` (the server cannot be reached).
    pub fn open(url: &str) -> Result<PostgresStore> {
        let location = Location::parse(url)?;
        let client = location.connect()?;
        Self::with_client(location, client, false)
    }

    /// Opens the map at `url` for reading only (the session refuses writes). Errors: as
    /// [`open`](Self::open).
    pub fn open_read_only(url: &str) -> Result<PostgresStore> {
        let location = Location::parse(url)?;
        let client = location.connect()?;
        Self::with_client(location, client, true)
    }

    /// Opens the map at `url` for reading only, as one **snapshot**: every read of this store sees
    /// the map as it was when it was opened (one `REPEATABLE READ READ ONLY` transaction, held
    /// until the store is dropped), while writers go on. For a reader whose reads must agree
    /// (loading a whole map while robots add frames). A snapshot cannot survive a lost
    /// connection: reads then fail with `Io` (open the map again).
    ///
    /// Errors: as [`open`](Self::open).
    pub fn open_snapshot(url: &str) -> Result<PostgresStore> {
        let location = Location::parse(url)?;
        let client = location.connect()?;
        let store = Self::with_client(location, client, true)?;
        store
            .client
            .borrow_mut()
            .batch_execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
            .map_err(|e| pg_err(&store.location.label, "cannot begin a snapshot", &e))?;
        store.snapshot.set(true);
        Ok(store)
    }

    /// Opens the map at `url`, creating it when it does not exist; returns the store and whether
    /// this call created the map. Errors: as [`open`](Self::open) and [`create`](Self::create).
    pub fn open_or_create(url: &str) -> Result<(PostgresStore, bool)> {
        match Self::create(url) {
            Ok(s) => Ok((s, true)),
            // The map exists (or the URL is bad, which `open` reports the same way).
            Err(e) if e.kind() == ErrorKind::InvalidParameter => Ok((Self::open(url)?, false)),
            Err(e) => Err(e),
        }
    }

    /// Removes the map at `url` (its schema and everything in it). Errors: `NotFound` if there
    /// is no such map; `CorruptData` if the schema is not a topomap map (it is left alone).
    pub fn drop_map(url: &str) -> Result<()> {
        let store = Self::open(url)?;
        let (location, mut client) = (store.location, store.client.into_inner());
        let schema = location.schema();
        client
            .batch_execute(&format!("DROP SCHEMA {schema} CASCADE"))
            .map_err(|e| pg_err(&location.label, "cannot remove the map", &e))
    }

    /// The names of the topomap maps in the database of `url` (its `map=` is ignored).
    pub fn list_maps(url: &str) -> Result<Vec<String>> {
        let location = Location::parse(url)?;
        let mut client = location.connect()?;
        let rows = client
            .query(
                "SELECT substr(table_schema, 9) FROM information_schema.tables
                 WHERE table_name = 'marker' AND table_schema LIKE 'topomap\\_%'
                 ORDER BY 1",
                &[],
            )
            .map_err(|e| pg_err(&location.label, "cannot list the maps", &e))?;
        Ok(rows.iter().map(|r| r.get(0)).collect())
    }

    fn with_client(location: Location, client: Client, read_only: bool) -> Result<PostgresStore> {
        let mut store = PostgresStore {
            lock_key: lock_key(&location.schema()),
            location,
            client: std::cell::RefCell::new(client),
            read_only,
            retries: std::cell::Cell::new(0),
            exclusive: false,
            tracks: Vec::new(),
            version: std::cell::Cell::new(0),
            relock: std::cell::Cell::new(false),
            snapshot: std::cell::Cell::new(false),
        };
        store.prepare_session()?;
        let version = store.check_marker()?;
        store.version.set(version);
        if !read_only && version < SCHEMA_VERSION {
            store.migrate()?;
        }
        Ok(store)
    }

    /// Applies the migrations from the map's version on, in one transaction holding the map's
    /// lock (another writer may have migrated it meanwhile: the version is read again inside).
    fn migrate(&mut self) -> Result<()> {
        let label = self.location.label.clone();
        let version = self.write("migrate the map", |tx, _| {
            let now: i32 = tx
                .query_one("SELECT schema_version FROM marker", &[])
                .what("cannot read the schema version")?
                .get(0);
            let now = u32::try_from(now).unwrap_or(0);
            if now < BASE_VERSION {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!("map {label}: schema version {now} (the first server schema is {BASE_VERSION})"),
                )
                .into());
            }
            let steps = MIGRATIONS
                .get((now - BASE_VERSION) as usize..)
                .unwrap_or(&[]);
            for step in steps {
                tx.batch_execute(step).what("cannot migrate the map")?;
            }
            tx.execute(
                "UPDATE marker SET schema_version = $1",
                &[&(SCHEMA_VERSION as i32)],
            )
            .what("cannot migrate the map")?;
            Ok(SCHEMA_VERSION)
        })?;
        self.version.set(version);
        Ok(())
    }

    /// Sets the session's search path to the map's schema (and read-only mode for readers).
    fn prepare_session(&self) -> Result<()> {
        let schema = self.location.schema();
        let ro = if self.read_only {
            "SET default_transaction_read_only = on;"
        } else {
            ""
        };
        self.client
            .borrow_mut()
            .batch_execute(&format!("SET search_path TO {schema}; {ro}"))
            .map_err(|e| pg_err(&self.location.label, "cannot open the map", &e))
    }

    /// Refuses a schema that is not a topomap map, or of a newer version; returns the version.
    fn check_marker(&self) -> Result<u32> {
        let label = self.location.label.clone();
        let schema = self.location.schema();
        let mut client = self.client.borrow_mut();
        if !schema_exists(&mut *client, &schema, &label)? {
            return Err(Error::new(
                ErrorKind::NotFound,
                format!(
                    "map {label}: no map `{}` in this database (create it with `topomap build --map …`)",
                    self.location.map
                ),
            ));
        }
        let row = match client.query_opt("SELECT application, schema_version FROM marker", &[]) {
            Ok(r) => r,
            Err(e) if e.code() == Some(&SqlState::UNDEFINED_TABLE) => None,
            Err(e) => return Err(pg_err(&label, "cannot read the map's marker", &e)),
        };
        let not_a_map = || {
            Error::new(
                ErrorKind::CorruptData,
                format!(
                    "map {label}: schema {schema} is not a topomap map (no `{APPLICATION}` marker); \
                     it belongs to another application"
                ),
            )
        };
        let Some(row) = row else {
            return Err(not_a_map());
        };
        let (app, version): (String, i32) = (row.get(0), row.get(1));
        if app != APPLICATION {
            return Err(not_a_map());
        }
        if version > SCHEMA_VERSION as i32 {
            return Err(Error::new(
                ErrorKind::Unsupported,
                format!(
                    "map {label} has schema version {version}, newer than this build's \
                     {SCHEMA_VERSION}: use a newer topomap"
                ),
            ));
        }
        Ok(u32::try_from(version).unwrap_or(0))
    }

    /// The map's location.
    pub fn location(&self) -> &Location {
        &self.location
    }

    /// How many times a call of this store ran its transaction or read again (after a lost
    /// connection or a serialization conflict).
    pub fn retries(&self) -> u64 {
        self.retries.get()
    }

    /// Reconnects after a lost connection (taking the exclusive-writer lock again if this store
    /// held it: the server drops a session's locks with its connection).
    fn reconnect(&mut self) -> Result<()> {
        *self.client.get_mut() = self.location.connect()?;
        self.prepare_session()?;
        self.take_locks_again()
    }

    /// Takes the session locks this store held again (on a new connection).
    /// When one cannot be taken, the store still wants them all (`relock` stays set).
    fn take_locks_again(&mut self) -> Result<()> {
        self.relock.set(false);
        let exclusive = std::mem::replace(&mut self.exclusive, false);
        let tracks = std::mem::take(&mut self.tracks);
        let mut result = if exclusive {
            self.lock_exclusive()
        } else {
            Ok(())
        };
        for t in &tracks {
            if result.is_ok() {
                result = self.lock_track(t);
            }
        }
        if result.is_err() {
            self.exclusive = exclusive;
            self.tracks = tracks;
            self.relock.set(true);
        }
        result
    }

    /// Makes this store the map's **exclusive writer** until it is dropped (a session-level
    /// advisory lock, which the server releases when the connection ends, also when the process
    /// is killed): for writers that keep state between calls, such as an online builder or a
    /// batch build, which another such writer must not interleave with. Shared writers
    /// ([`open`](Self::open)) and readers are not affected.
    ///
    /// Errors: `Busy` naming the holder (its client address, application and backend pid) when
    /// another store holds the lock; `Io` for server failures.
    pub fn lock_exclusive(&mut self) -> Result<()> {
        if self.exclusive {
            return Ok(());
        }
        self.lock_session(
            self.lock_key ^ 1,
            false,
            "another writer (an exclusive writer, or an online builder)",
        )?;
        self.exclusive = true;
        Ok(())
    }

    /// Makes this store the only writer of the frames of `track` (one robot's sequence, see
    /// [`NewFrame::track`]) until it is dropped, beside the writers of other tracks: a
    /// session-level advisory lock on the map and the track, released by the server when the
    /// connection ends (also when the process is killed), and taken again after a reconnect.
    /// Two online builders of one robot would both follow its previous frame; builders of
    /// different robots share the map (their frames are checked against each other by
    /// [`NewFrame::expected_seq`]).
    ///
    /// The exclusive writer ([`lock_exclusive`](Self::lock_exclusive), a batch build) and the
    /// tracks' writers exclude each other: a track's lock includes a shared hold of the
    /// exclusive writer's.
    ///
    /// Errors: `Busy` naming the holder when another store holds the track or the map
    /// exclusively; `Io`.
    pub fn lock_track(&mut self, track: &str) -> Result<()> {
        if self.tracks.iter().any(|t| t == track) {
            return Ok(());
        }
        self.lock_session(self.lock_key ^ 1, true, "another exclusive writer")?;
        let key = self.lock_key ^ track_key(track);
        let who = if track.is_empty() {
            "another online builder (without a robot name)".to_string()
        } else {
            format!("another online builder of robot `{track}`")
        };
        if let Err(e) = self.lock_session(key, false, &who) {
            let _ = self.client.get_mut().execute(
                "SELECT pg_advisory_unlock_shared($1)",
                &[&(self.lock_key ^ 1)],
            );
            return Err(e);
        }
        self.tracks.push(track.to_string());
        Ok(())
    }

    /// Takes the session-level advisory lock `key` (`shared` or exclusive), or fails with `Busy`
    /// naming `who` holds it.
    fn lock_session(&mut self, key: i64, shared: bool, who: &str) -> Result<()> {
        let label = self.location.label.clone();
        let client = self.client.get_mut();
        let take = if shared {
            "SELECT pg_try_advisory_lock_shared($1)"
        } else {
            "SELECT pg_try_advisory_lock($1)"
        };
        let got: bool = client
            .query_one(take, &[&key])
            .map_err(|e| pg_err(&label, "cannot take the writer lock", &e))?
            .get(0);
        if got {
            return Ok(());
        }
        let (hi, lo) = ((key >> 32) as i32, key as i32);
        let holder = client
            .query_opt(
                "SELECT a.pid, coalesce(a.application_name, ''), coalesce(host(a.client_addr), 'local')
                 FROM pg_locks l JOIN pg_stat_activity a ON a.pid = l.pid
                 WHERE l.locktype = 'advisory' AND l.granted
                   AND l.classid::bigint = ($1::bigint & 4294967295)
                   AND l.objid::bigint = ($2::bigint & 4294967295)
                 LIMIT 1",
                &[&i64::from(hi), &i64::from(lo)],
            )
            .ok()
            .flatten()
            .map(|r| {
                let (pid, app, host): (i32, String, String) = (r.get(0), r.get(1), r.get(2));
                format!("server backend {pid}, application `{app}` from {host}")
            })
            .unwrap_or_else(|| "another client".into());
        Err(Error::new(
            ErrorKind::Busy,
            format!("map {label}: in use by {who} ({holder})"),
        ))
    }

    fn check_writable(&self, what: &str) -> Result<()> {
        if self.read_only {
            return Err(Error::invalid(format!(
                "map {}: {what}: the map is open read-only",
                self.location.label
            )));
        }
        Ok(())
    }

    /// Runs `body` in a transaction holding the map's write lock, again after a lost connection
    /// or a serialization failure (up to [`RETRIES`] times, waiting 0.1 s, 0.2 s, … up to 2 s).
    /// `body` gets whether this is a retry (its previous attempt may have committed).
    fn write<T>(
        &mut self,
        what: &str,
        mut body: impl FnMut(&mut Transaction<'_>, bool) -> TxResult<T>,
    ) -> Result<T> {
        self.check_writable(what)?;
        let label = self.location.label.clone();
        let key = self.lock_key;
        let mut attempt = 0u32;
        loop {
            // After a reconnect: this session's locks first (another holder is an error; a
            // server still away fails the attempt below, which is retried).
            if self.relock.get()
                && let Err(e) = self.take_locks_again()
                && e.kind() == ErrorKind::Busy
            {
                return Err(e);
            }
            let retry = attempt > 0;
            let result = (|| -> TxResult<T> {
                let mut tx = self.client.get_mut().transaction().what("cannot begin")?;
                tx.execute("SELECT pg_advisory_xact_lock($1)", &[&key])
                    .what("cannot lock the map")?;
                let value = body(&mut tx, retry)?;
                tx.commit().what("cannot commit")?;
                Ok(value)
            })();
            match result {
                Ok(v) => return Ok(v),
                Err(TxError::Own(e)) => return Err(e),
                Err(TxError::Pg(e, stage)) => {
                    if !retryable(&e) || attempt >= RETRIES {
                        return Err(pg_err(&label, &gave_up(what, stage, attempt), &e));
                    }
                    attempt += 1;
                    self.retries.set(self.retries.get() + 1);
                    std::thread::sleep(backoff(attempt));
                    if e.is_closed() || e.code().is_none() || self.client.get_mut().is_closed() {
                        // Reconnect errors are retried too, until the attempts run out.
                        let _ = self.reconnect();
                    }
                }
            }
        }
    }

    /// Runs a read, again after a lost connection (up to [`RETRIES`] times).
    fn read<T>(
        &self,
        what: &str,
        body: impl Fn(&mut Client) -> std::result::Result<T, postgres::Error>,
    ) -> Result<T> {
        let label = &self.location.label;
        let mut attempt = 0u32;
        loop {
            let outcome = {
                let mut client = self.client.borrow_mut();
                body(&mut client)
            };
            match outcome {
                Ok(v) => return Ok(v),
                // A new connection would read a newer map: not the snapshot this store promised.
                Err(e) if self.snapshot.get() => {
                    return Err(pg_err(
                        label,
                        &format!("{what} (the snapshot was lost; open the map again)"),
                        &e,
                    ));
                }
                Err(e) if retryable(&e) && attempt < RETRIES => {
                    attempt += 1;
                    self.retries.set(self.retries.get() + 1);
                    std::thread::sleep(backoff(attempt));
                    if (e.is_closed() || e.code().is_none())
                        && let Ok(c) = self.location.connect()
                    {
                        *self.client.borrow_mut() = c;
                        let _ = self.prepare_session();
                        // The new session holds none of this store's locks yet.
                        self.relock.set(self.exclusive || !self.tracks.is_empty());
                    }
                }
                Err(e) => return Err(pg_err(label, &gave_up(what, "", attempt), &e)),
            }
        }
    }
}

/// What failed, and after how many retries.
fn gave_up(what: &str, stage: &str, attempts: u32) -> String {
    let what = if stage.is_empty() {
        what.to_string()
    } else {
        format!("{what}: {stage}")
    };
    if attempts == 0 {
        what
    } else {
        format!("{what} (gave up after {attempts} retries)")
    }
}

/// The wait before retry `attempt` (1, 2, …): 0.1 s, 0.2 s, 0.4 s, … up to 2 s.
fn backoff(attempt: u32) -> Duration {
    Duration::from_millis((100u64 << attempt.saturating_sub(1).min(4)).min(2000))
}

/// An image row as read: the record and its feature bytes.
fn image_row(row: &postgres::Row) -> Result<ImageRecord> {
    Ok(ImageRecord {
        id: to_id(row.get(0), "image id")?,
        name: row.get(1),
        camera: row.get(2),
        width: to_u32(row.get(3), "image width")?,
        height: to_u32(row.get(4), "image height")?,
        n_features: to_u32(row.get(5), "feature count")?,
    })
}

fn edge_row(label: &str, row: &postgres::Row) -> Result<EdgeRecord> {
    let (a, b) = (
        to_id(row.get(0), "edge node")?,
        to_id(row.get(1), "edge node")?,
    );
    let corrupt = |what: &str| {
        Error::new(
            ErrorKind::CorruptData,
            format!("map {label}: edge ({a}, {b}): {what}"),
        )
    };
    let outcome: Option<String> = row.get(5);
    let outcome = match outcome {
        None => None,
        Some(t) => Some(outcome_from(&t).ok_or_else(|| corrupt("unknown outcome"))?),
    };
    let pose: Option<Vec<u8>> = row.get(6);
    let pose = match pose {
        None => None,
        Some(p) => Some(decode_pose(&p).ok_or_else(|| corrupt("undecodable pose"))?),
    };
    let kind: String = row.get(7);
    Ok(EdgeRecord {
        a,
        b,
        similarity: row.get(2),
        tentative: to_u32(row.get(3), "tentative count")?,
        inliers: to_u32(row.get(4), "inlier count")?,
        outcome,
        pose,
        kind: kind_from(&kind).ok_or_else(|| corrupt("unknown kind"))?,
    })
}

const EDGE_COLUMNS: &str = "a, b, similarity, tentative, inliers, outcome, pose, kind";
const IMAGE_COLUMNS: &str = "id, name, camera, width, height, n_features";

/// The next image id inside a write transaction.
fn next_id(tx: &mut Transaction<'_>) -> TxResult<NodeId> {
    let n: i64 = tx
        .query_one("SELECT coalesce(max(id) + 1, 0) FROM images", &[])
        .what("cannot count the images")?
        .get(0);
    Ok(NodeId::try_from(n).map_err(|_| Error::invalid("too many images"))?)
}

fn insert_image(tx: &mut Transaction<'_>, id: NodeId, im: &NewImage<'_>, n: u32) -> TxResult<()> {
    let bytes = serialize::encode(im.features);
    tx.execute(
        "INSERT INTO images (id, name, camera, width, height, n_features, features)
         VALUES ($1, $2, $3, $4, $5, $6, $7)",
        &[
            &i64::from(id),
            &im.name,
            &im.camera,
            &i64::from(im.width),
            &i64::from(im.height),
            &i64::from(n),
            &bytes,
        ],
    )
    .what("cannot store an image")?;
    Ok(())
}

fn insert_edges(tx: &mut Transaction<'_>, edges: &[EdgeRecord]) -> TxResult<()> {
    if edges.is_empty() {
        return Ok(());
    }
    // One statement per call (arrays unnested server-side), not one round trip per edge.
    let a: Vec<i64> = edges.iter().map(|e| i64::from(e.a)).collect();
    let b: Vec<i64> = edges.iter().map(|e| i64::from(e.b)).collect();
    let s: Vec<f64> = edges.iter().map(|e| e.similarity).collect();
    let t: Vec<i64> = edges.iter().map(|e| i64::from(e.tentative)).collect();
    let n: Vec<i64> = edges.iter().map(|e| i64::from(e.inliers)).collect();
    let o: Vec<Option<&str>> = edges.iter().map(|e| e.outcome.map(outcome_text)).collect();
    let p: Vec<Option<Vec<u8>>> = edges
        .iter()
        .map(|e| e.pose.as_ref().map(encode_pose))
        .collect();
    let k: Vec<&str> = edges.iter().map(|e| kind_text(e.kind)).collect();
    // A pair given twice in one call: the last record wins, as with one upsert after another.
    let mut last = std::collections::HashMap::new();
    for (i, e) in edges.iter().enumerate() {
        last.insert((e.a, e.b), i);
    }
    let keep: Vec<i64> = {
        let mut v: Vec<i64> = last.values().map(|&i| i as i64).collect();
        v.sort_unstable();
        v
    };
    tx.execute(
        "INSERT INTO edges (a, b, similarity, tentative, inliers, outcome, pose, kind)
         SELECT a, b, s, t, n, o, p, k
         FROM unnest($1::bigint[], $2::bigint[], $3::float8[], $4::bigint[], $5::bigint[],
                     $6::text[], $7::bytea[], $8::text[])
              WITH ORDINALITY AS x(a, b, s, t, n, o, p, k, i)
         WHERE i - 1 = ANY($9::bigint[])
         ON CONFLICT (a, b) DO UPDATE SET similarity = excluded.similarity,
             tentative = excluded.tentative, inliers = excluded.inliers,
             outcome = excluded.outcome, pose = excluded.pose, kind = excluded.kind",
        &[&a, &b, &s, &t, &n, &o, &p, &k, &keep],
    )
    .what("cannot store edges")?;
    Ok(())
}

/// The id of an image called `name` whose stored row equals `im` (a retried call whose first
/// attempt committed), if any.
fn same_image(tx: &mut Transaction<'_>, im: &NewImage<'_>) -> TxResult<Option<NodeId>> {
    let row = tx
        .query_opt(
            "SELECT id, camera, width, height, features FROM images WHERE name = $1",
            &[&im.name],
        )
        .what("cannot look up an image")?;
    let Some(row) = row else { return Ok(None) };
    let bytes: Vec<u8> = row.get(4);
    let same = row.get::<_, String>(1) == im.camera
        && row.get::<_, i64>(2) == i64::from(im.width)
        && row.get::<_, i64>(3) == i64::from(im.height)
        && bytes == serialize::encode(im.features);
    Ok(if same {
        Some(to_id(row.get(0), "image id")?)
    } else {
        None
    })
}

fn encode_parallax(parallax: &[(NodeId, NodeId, f64)]) -> Vec<u8> {
    let mut out = Vec::with_capacity(parallax.len() * 16);
    for &(a, b, p) in parallax {
        out.extend_from_slice(&a.to_le_bytes());
        out.extend_from_slice(&b.to_le_bytes());
        out.extend_from_slice(&p.to_le_bytes());
    }
    out
}

fn decode_parallax(label: &str, bytes: &[u8]) -> Result<Vec<(NodeId, NodeId, f64)>> {
    if !bytes.len().is_multiple_of(16) {
        return Err(Error::new(
            ErrorKind::CorruptData,
            format!(
                "map {label}: a frame's parallax list has {} bytes",
                bytes.len()
            ),
        ));
    }
    Ok(bytes
        .chunks_exact(16)
        .map(|c| {
            let a = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            let b = u32::from_le_bytes([c[4], c[5], c[6], c[7]]);
            let mut p = [0u8; 8];
            p.copy_from_slice(&c[8..16]);
            (a, b, f64::from_le_bytes(p))
        })
        .collect())
}

fn decode_features(label: &str, what: &str, bytes: &[u8]) -> Result<FeatureSet> {
    serialize::decode(bytes).map_err(|e| {
        Error::new(
            e.kind(),
            format!("map {label}: the features of {what}: {}", e.message()),
        )
    })
}

impl PostgresStore {
    /// Replaces a named node set (`places` with labels, `reductions` without).
    fn set_node_set(
        &mut self,
        sets: &'static str,
        rows: &'static str,
        name: &str,
        nodes: &[(NodeId, Option<u32>)],
    ) -> Result<()> {
        let label = self.location.label.clone();
        let what = if rows == "places" {
            "labeling"
        } else {
            "kept set"
        };
        self.write(&format!("store {what} `{name}`"), |tx, _| {
            let n = i64::from(next_id(tx)?);
            if let Some(&(bad, _)) = nodes.iter().find(|(v, _)| i64::from(*v) >= n) {
                return Err(Error::invalid(format!(
                    "map {label}: {what} `{name}`: node {bad} does not exist (the map has {n} images)"
                ))
                .into());
            }
            let mut seen = std::collections::HashSet::new();
            if let Some(&(dup, _)) = nodes.iter().find(|(v, _)| !seen.insert(*v)) {
                return Err(Error::invalid(format!(
                    "map {label}: {what} `{name}`: node {dup} is listed twice"
                ))
                .into());
            }
            tx.execute(&format!("DELETE FROM {rows} WHERE name = $1"), &[&name])
                .what("cannot replace a set")?;
            tx.execute(
                &format!("INSERT INTO {sets} (name) VALUES ($1) ON CONFLICT DO NOTHING"),
                &[&name],
            )
            .what("cannot store a set")?;
            for &(v, l) in nodes {
                match l {
                    Some(l) => tx.execute(
                        "INSERT INTO places (name, node, label) VALUES ($1, $2, $3)",
                        &[&name, &i64::from(v), &i64::from(l)],
                    ),
                    None => tx.execute(
                        "INSERT INTO reductions (name, node) VALUES ($1, $2)",
                        &[&name, &i64::from(v)],
                    ),
                }
                .what("cannot store a set member")?;
            }
            Ok(())
        })
    }

    /// The rows of a named node set, sorted by node, if it exists.
    fn node_set(
        &self,
        sets: &'static str,
        rows: &'static str,
        name: &str,
    ) -> Result<Option<Vec<(NodeId, u32)>>> {
        let label = &self.location.label;
        let found = self.read("read a set", |c| {
            let exists = c
                .query_opt(&format!("SELECT 1 FROM {sets} WHERE name = $1"), &[&name])?
                .is_some();
            if !exists {
                return Ok(None);
            }
            let sql = if rows == "places" {
                "SELECT node, label FROM places WHERE name = $1 ORDER BY node"
            } else {
                "SELECT node, 0::BIGINT FROM reductions WHERE name = $1 ORDER BY node"
            };
            let rows = c.query(sql, &[&name])?;
            Ok(Some(
                rows.iter()
                    .map(|r| (r.get::<_, i64>(0), r.get::<_, i64>(1)))
                    .collect::<Vec<_>>(),
            ))
        })?;
        match found {
            None => Ok(None),
            Some(v) => v
                .into_iter()
                .map(|(n, l)| Ok((to_id(n, "set node")?, to_u32(l, "label")?)))
                .collect::<Result<Vec<_>>>()
                .map(Some)
                .map_err(|e| Error::new(e.kind(), format!("map {label}: {}", e.message()))),
        }
    }
}

impl MapStore for PostgresStore {
    fn backend(&self) -> &str {
        "postgres"
    }

    fn schema_version(&self) -> Result<u32> {
        let v: i32 = self.read("read the schema version", |c| {
            Ok(c.query_one("SELECT schema_version FROM marker", &[])?
                .get(0))
        })?;
        to_u32(i64::from(v), "schema version")
    }

    fn add_image(&mut self, image: &NewImage<'_>, links: &[EdgeRecord]) -> Result<NodeId> {
        let label = self.location.label.clone();
        let n = validate_image(&label, image)?;
        self.write(&format!("add image `{}`", image.name), |tx, retry| {
            if retry && let Some(id) = same_image(tx, image)? {
                return Ok(id);
            }
            let id = next_id(tx)?;
            let links = with_new_node(links, id);
            for link in &links {
                validate_edge(&label, link, id + 1).map_err(|e| {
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
            insert_image(tx, id, image, n).map_err(|e| duplicate(e, &label, image.name))?;
            insert_edges(tx, &links)?;
            Ok(id)
        })
    }

    fn add_images(&mut self, images: &[NewImage<'_>]) -> Result<Vec<NodeId>> {
        let label = self.location.label.clone();
        let counts = images
            .iter()
            .map(|im| validate_image(&label, im))
            .collect::<Result<Vec<u32>>>()?;
        self.write("add images", |tx, retry| {
            if retry
                && let Some(first) = images.first()
                && let Some(id0) = same_image(tx, first)?
            {
                // The first attempt committed: the images are stored from id0 on.
                return Ok((0..images.len() as NodeId).map(|k| id0 + k).collect());
            }
            let first = next_id(tx)?;
            let mut ids = Vec::with_capacity(images.len());
            for (k, (im, &n)) in images.iter().zip(&counts).enumerate() {
                let id = first + k as NodeId;
                insert_image(tx, id, im, n).map_err(|e| duplicate(e, &label, im.name))?;
                ids.push(id);
            }
            Ok(ids)
        })
    }

    fn put_edges(&mut self, edges: &[EdgeRecord]) -> Result<()> {
        let label = self.location.label.clone();
        self.write("store edges", |tx, _| {
            let n = next_id(tx)?;
            for e in edges {
                validate_edge(&label, e, n)?;
            }
            insert_edges(tx, edges)
        })
    }

    fn add_map(
        &mut self,
        images: &[NewImage<'_>],
        edges: &[EdgeRecord],
        meta: &[(&str, &str)],
    ) -> Result<Vec<NodeId>> {
        let label = self.location.label.clone();
        let counts = images
            .iter()
            .map(|im| validate_image(&label, im))
            .collect::<Result<Vec<u32>>>()?;
        let n_after = u32::try_from(images.len()).map_err(|_| Error::invalid("too many images"))?;
        for e in edges {
            validate_edge(&label, e, n_after)?;
        }
        self.write("store the map", |tx, retry| {
            let n = next_id(tx)?;
            if n > 0 {
                if retry
                    && let Some(first) = images.first()
                    && same_image(tx, first)? == Some(0)
                    && n as usize == images.len()
                {
                    return Ok((0..n).collect());
                }
                return Err(Error::invalid(format!(
                    "map {label}: the map already holds {n} images; a batch map goes into an empty one"
                ))
                .into());
            }
            for (k, (im, &c)) in images.iter().zip(&counts).enumerate() {
                insert_image(tx, k as NodeId, im, c).map_err(|e| duplicate(e, &label, im.name))?;
            }
            insert_edges(tx, edges)?;
            for (k, v) in meta {
                upsert_meta(tx, k, v)?;
            }
            Ok((0..n_after).collect())
        })
    }

    fn add_frame(
        &mut self,
        frame: &NewFrame<'_>,
        image: Option<&NewImage<'_>>,
        links: &[EdgeRecord],
    ) -> Result<NodeId> {
        let label = self.location.label.clone();
        let count = match image {
            Some(im) => {
                if im.name != frame.name {
                    return Err(Error::invalid(format!(
                        "map {label}: frame `{}` stored as image `{}`",
                        frame.name, im.name
                    )));
                }
                Some(validate_image(&label, im)?)
            }
            None => None,
        };
        let features = frame.features.map(serialize::encode);
        let parallax = encode_parallax(frame.parallax);
        self.write(&format!("add frame `{}`", frame.name), |tx, retry| {
            if retry {
                let done = tx
                    .query_opt("SELECT node FROM frames WHERE name = $1", &[&frame.name])
                    .what("cannot look up a frame")?;
                if let Some(row) = done {
                    // The first attempt committed (frame names are unique per map).
                    return Ok(to_id(row.get(0), "frame node")?);
                }
            }
            let next_seq: i64 = tx
                .query_one("SELECT coalesce(max(seq) + 1, 0) FROM frames", &[])
                .what("cannot count the frames")?
                .get(0);
            if let Some(after) = frame.expected_seq {
                let after = i64::try_from(after).unwrap_or(i64::MAX);
                let changed: i64 = tx
                    .query_one(
                        "SELECT count(*) FROM frames
                         WHERE seq >= $1 AND (added OR length(parallax) > 0)",
                        &[&after],
                    )
                    .what("cannot count the frames")?
                    .get(0);
                if changed > 0 {
                    return Err(conflict(&label, frame.name, after, changed).into());
                }
            }
            let next = next_id(tx)?;
            let (node, n_after, links) = match image {
                Some(_) => (next, next + 1, with_new_node(links, next)),
                None => {
                    if frame.node >= next {
                        return Err(Error::invalid(format!(
                            "map {label}: frame `{}` matched node {}, but the map has {next} images",
                            frame.name, frame.node
                        ))
                        .into());
                    }
                    (frame.node, next, links.to_vec())
                }
            };
            for link in &links {
                validate_edge(&label, link, n_after).map_err(|e| {
                    Error::new(
                        e.kind(),
                        format!("{} (link of frame `{}`)", e.message(), frame.name),
                    )
                })?;
            }
            if let (Some(im), Some(n)) = (image, count) {
                insert_image(tx, next, im, n).map_err(|e| duplicate(e, &label, im.name))?;
            }
            insert_edges(tx, &links)?;
            // Only the latest frame of each track keeps its features.
            tx.execute(
                "UPDATE frames SET features = NULL
                 WHERE seq = (SELECT max(seq) FROM frames WHERE track = $1)
                   AND features IS NOT NULL",
                &[&frame.track],
            )
            .what("cannot record a frame")?;
            tx.execute(
                "INSERT INTO frames (seq, name, node, added, camera, width, height, features,
                                     parallax, track)
                 VALUES ($9, $1, $2, $3, $4, $5, $6, $7, $8, $10)",
                &[
                    &frame.name,
                    &i64::from(node),
                    &image.is_some(),
                    &frame.camera,
                    &i64::from(frame.width),
                    &i64::from(frame.height),
                    &features,
                    &parallax,
                    &next_seq,
                    &frame.track,
                ],
            )
            .map_err(|e| {
                if e.code() == Some(&SqlState::UNIQUE_VIOLATION) {
                    TxError::Own(Error::invalid(format!(
                        "map {label}: frame `{}` is already recorded",
                        frame.name
                    )))
                } else {
                    TxError::Pg(e, "cannot record a frame")
                }
            })?;
            Ok(node)
        })
    }

    fn frames(&self) -> Result<Vec<FrameRecord>> {
        self.frames_from(0)
    }

    fn frames_from(&self, from: u64) -> Result<Vec<FrameRecord>> {
        let label = &self.location.label;
        // A reader reads an older map as it is: its frames have no track.
        let track = if self.version.get() >= TRACKS_VERSION {
            "track"
        } else {
            "''::text"
        };
        let from = i64::try_from(from).unwrap_or(i64::MAX);
        let sql = format!(
            "SELECT seq, name, node, added, camera, width, height, parallax, {track}
             FROM frames WHERE seq >= $1 ORDER BY seq"
        );
        let rows = self.read("read the frames", |c| c.query(&sql, &[&from]))?;
        rows.iter()
            .map(|r| {
                let parallax: Vec<u8> = r.get(7);
                Ok(FrameRecord {
                    seq: u64::try_from(r.get::<_, i64>(0)).unwrap_or(0),
                    name: r.get(1),
                    node: to_id(r.get(2), "frame node")?,
                    added: r.get(3),
                    camera: r.get(4),
                    width: to_u32(r.get(5), "frame width")?,
                    height: to_u32(r.get(6), "frame height")?,
                    parallax: decode_parallax(label, &parallax)?,
                    track: r.get(8),
                })
            })
            .collect()
    }

    fn frame_features(&self, seq: u64) -> Result<Option<FeatureSet>> {
        let label = &self.location.label;
        let seq = i64::try_from(seq).unwrap_or(i64::MAX);
        let bytes: Option<Option<Vec<u8>>> = self.read("read a frame", |c| {
            Ok(
                c.query_opt("SELECT features FROM frames WHERE seq = $1", &[&seq])?
                    .map(|r| r.get(0)),
            )
        })?;
        match bytes.flatten() {
            None => Ok(None),
            Some(b) => decode_features(label, &format!("frame {seq}"), &b).map(Some),
        }
    }

    fn image_count(&self) -> Result<usize> {
        let n: i64 = self.read("count the images", |c| {
            Ok(c.query_one("SELECT count(*) FROM images", &[])?.get(0))
        })?;
        Ok(usize::try_from(n).unwrap_or(0))
    }

    fn images(&self) -> Result<Vec<ImageRecord>> {
        let rows = self.read("read the images", |c| {
            c.query(
                &format!("SELECT {IMAGE_COLUMNS} FROM images ORDER BY id"),
                &[],
            )
        })?;
        rows.iter().map(image_row).collect()
    }

    fn image_by_name(&self, name: &str) -> Result<Option<ImageRecord>> {
        let row = self.read("look up an image", |c| {
            c.query_opt(
                &format!("SELECT {IMAGE_COLUMNS} FROM images WHERE name = $1"),
                &[&name],
            )
        })?;
        row.as_ref().map(image_row).transpose()
    }

    fn features(&self, id: NodeId) -> Result<FeatureSet> {
        let label = &self.location.label;
        let bytes: Option<Vec<u8>> = self.read("read features", |c| {
            Ok(c.query_opt(
                "SELECT features FROM images WHERE id = $1",
                &[&i64::from(id)],
            )?
            .map(|r| r.get(0)))
        })?;
        match bytes {
            None => Err(Error::new(
                ErrorKind::NotFound,
                format!("map {label}: no image {id}"),
            )),
            Some(b) => decode_features(label, &format!("image {id}"), &b),
        }
    }

    fn features_of(&self, ids: &[NodeId]) -> Result<Vec<FeatureSet>> {
        let label = &self.location.label;
        let mut out = Vec::with_capacity(ids.len());
        // A few hundred images per round trip (a bounded result in memory).
        for chunk in ids.chunks(256) {
            let want: Vec<i64> = chunk.iter().map(|&i| i64::from(i)).collect();
            let rows = self.read("read features", |c| {
                c.query(
                    "SELECT id, features FROM images WHERE id = ANY($1)",
                    &[&want],
                )
            })?;
            let by_id: std::collections::HashMap<i64, &[u8]> =
                rows.iter().map(|r| (r.get(0), r.get(1))).collect();
            for &id in chunk {
                let Some(&bytes) = by_id.get(&i64::from(id)) else {
                    return Err(Error::new(
                        ErrorKind::NotFound,
                        format!("map {label}: no image {id}"),
                    ));
                };
                out.push(decode_features(label, &format!("image {id}"), bytes)?);
            }
        }
        Ok(out)
    }

    fn edges(&self) -> Result<Vec<EdgeRecord>> {
        let label = &self.location.label;
        let rows = self.read("read the edges", |c| {
            c.query(
                &format!("SELECT {EDGE_COLUMNS} FROM edges ORDER BY a, b"),
                &[],
            )
        })?;
        rows.iter().map(|r| edge_row(label, r)).collect()
    }

    fn images_from(&self, first: NodeId) -> Result<Vec<ImageRecord>> {
        let rows = self.read("read the images", |c| {
            c.query(
                &format!("SELECT {IMAGE_COLUMNS} FROM images WHERE id >= $1 ORDER BY id"),
                &[&i64::from(first)],
            )
        })?;
        rows.iter().map(image_row).collect()
    }

    fn edges_of(&self, pairs: &[(NodeId, NodeId)]) -> Result<Vec<EdgeRecord>> {
        let label = &self.location.label;
        if pairs.is_empty() {
            return Ok(Vec::new());
        }
        let a: Vec<i64> = pairs.iter().map(|p| i64::from(p.0)).collect();
        let b: Vec<i64> = pairs.iter().map(|p| i64::from(p.1)).collect();
        let rows = self.read("read edges", |c| {
            c.query(
                &format!(
                    "SELECT {EDGE_COLUMNS} FROM edges
                     WHERE (a, b) IN (SELECT * FROM unnest($1::bigint[], $2::bigint[]))
                     ORDER BY a, b"
                ),
                &[&a, &b],
            )
        })?;
        rows.iter().map(|r| edge_row(label, r)).collect()
    }

    fn set_places(&mut self, name: &str, labels: &[(NodeId, u32)]) -> Result<()> {
        let nodes: Vec<(NodeId, Option<u32>)> = labels.iter().map(|&(v, l)| (v, Some(l))).collect();
        self.set_node_set("place_sets", "places", name, &nodes)
    }

    fn places(&self, name: &str) -> Result<Option<Vec<(NodeId, u32)>>> {
        self.node_set("place_sets", "places", name)
    }

    fn set_reduction(&mut self, name: &str, kept: &[NodeId]) -> Result<()> {
        let nodes: Vec<(NodeId, Option<u32>)> = kept.iter().map(|&v| (v, None)).collect();
        self.set_node_set("reduction_sets", "reductions", name, &nodes)
    }

    fn reduction(&self, name: &str) -> Result<Option<Vec<NodeId>>> {
        Ok(self
            .node_set("reduction_sets", "reductions", name)?
            .map(|v| v.into_iter().map(|(n, _)| n).collect()))
    }

    fn put_blob(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        self.write(&format!("store blob `{name}`"), |tx, _| {
            tx.execute(
                "INSERT INTO blobs (name, data) VALUES ($1, $2)
                 ON CONFLICT (name) DO UPDATE SET data = excluded.data",
                &[&name, &bytes],
            )
            .what("cannot store a blob")?;
            Ok(())
        })
    }

    fn put_blob_if_absent(&mut self, name: &str, bytes: &[u8]) -> Result<Vec<u8>> {
        self.write(&format!("store blob `{name}`"), |tx, _| {
            tx.execute(
                "INSERT INTO blobs (name, data) VALUES ($1, $2) ON CONFLICT (name) DO NOTHING",
                &[&name, &bytes],
            )
            .what("cannot store a blob")?;
            Ok(tx
                .query_one("SELECT data FROM blobs WHERE name = $1", &[&name])
                .what("cannot read a blob")?
                .get(0))
        })
    }

    fn blob(&self, name: &str) -> Result<Option<Vec<u8>>> {
        self.read("read a blob", |c| {
            Ok(
                c.query_opt("SELECT data FROM blobs WHERE name = $1", &[&name])?
                    .map(|r| r.get(0)),
            )
        })
    }

    fn set_meta(&mut self, key: &str, value: &str) -> Result<()> {
        self.write(&format!("set `{key}`"), |tx, _| upsert_meta(tx, key, value))
    }

    fn set_meta_if_absent(&mut self, key: &str, value: &str) -> Result<String> {
        self.write(&format!("set `{key}`"), |tx, _| {
            tx.execute(
                "INSERT INTO meta (key, value) VALUES ($1, $2) ON CONFLICT (key) DO NOTHING",
                &[&key, &value],
            )
            .what("cannot store a meta value")?;
            Ok(tx
                .query_one("SELECT value FROM meta WHERE key = $1", &[&key])
                .what("cannot read a meta value")?
                .get(0))
        })
    }

    fn meta(&self, key: &str) -> Result<Option<String>> {
        self.read("read meta", |c| {
            Ok(
                c.query_opt("SELECT value FROM meta WHERE key = $1", &[&key])?
                    .map(|r| r.get(0)),
            )
        })
    }

    fn names(&self, kind: Named) -> Result<Vec<String>> {
        let (table, column) = kind.table_and_column();
        let rows = self.read("list names", |c| {
            c.query(
                &format!("SELECT {column} FROM {table} ORDER BY {column} COLLATE \"C\""),
                &[],
            )
        })?;
        Ok(rows.iter().map(|r| r.get(0)).collect())
    }
}

fn upsert_meta(tx: &mut Transaction<'_>, key: &str, value: &str) -> TxResult<()> {
    tx.execute(
        "INSERT INTO meta (key, value) VALUES ($1, $2)
         ON CONFLICT (key) DO UPDATE SET value = excluded.value",
        &[&key, &value],
    )
    .what("cannot store a meta value")?;
    Ok(())
}

/// A unique violation on an image insert is a duplicate name.
fn duplicate(e: TxError, label: &str, name: &str) -> TxError {
    match e {
        TxError::Pg(pg, _) if pg.code() == Some(&SqlState::UNIQUE_VIOLATION) => {
            TxError::Own(Error::invalid(format!(
                "map {label}: an image called `{name}` exists already"
            )))
        }
        other => other,
    }
}
