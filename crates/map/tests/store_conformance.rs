//! The map-store conformance suite on the SQLite store: in memory, and in a file with the
//! properties that need a site (several writers, readers during writes, a killed writer process,
//! damage detection).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use topomap_conformance::map_store::StoreSite;
use topomap_map::SqliteStore;
use topomap_map::store::{MapStore, NodeId, SCHEMA_VERSION};
use topomap_traits::{Error, ErrorKind, Result};

/// A fresh map path in the system's temporary folder (a new name per call), with no file there.
fn fresh_path() -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let path = std::env::temp_dir().join(format!(
        "topomap-store-conformance-{}-{}.sqlite",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    remove_map(&path);
    path
}

fn remove_map(path: &Path) {
    for ext in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{ext}", path.display()));
    }
}

/// A new map file.
fn file_store() -> SqliteStore {
    SqliteStore::create(&fresh_path()).unwrap()
}

/// A map file, opened behind the store's back (as another program or a damaged disk would).
fn raw(path: &Path) -> Result<rusqlite::Connection> {
    rusqlite::Connection::open(path)
        .map_err(|e| Error::new(ErrorKind::Io, format!("{}: {e}", path.display())))
}

fn sql(e: rusqlite::Error) -> Error {
    Error::new(ErrorKind::Io, e.to_string())
}

/// A map file as the suite's site.
struct SqliteSite {
    path: PathBuf,
}

impl StoreSite for SqliteSite {
    fn new_site() -> Result<Self> {
        Ok(SqliteSite { path: fresh_path() })
    }
    fn at(location: &str) -> Result<Self> {
        Ok(SqliteSite {
            path: PathBuf::from(location),
        })
    }
    fn location(&self) -> String {
        self.path.display().to_string()
    }
    fn create(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(SqliteStore::create(&self.path)?))
    }
    fn open_shared(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(SqliteStore::open_shared(&self.path)?))
    }
    fn open_reader(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(SqliteStore::open_read_only(&self.path)?))
    }
    fn open_snapshot(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(SqliteStore::open_snapshot(&self.path)?))
    }
    fn damage_features(&self, id: NodeId) -> Result<()> {
        let conn = raw(&self.path)?;
        let mut blob: Vec<u8> = conn
            .query_row("SELECT features FROM images WHERE id = ?1", [id], |r| {
                r.get(0)
            })
            .map_err(sql)?;
        let mid = blob.len() / 2;
        blob[mid] ^= 0x5A;
        conn.execute(
            "UPDATE images SET features = ?1 WHERE id = ?2",
            rusqlite::params![blob, id],
        )
        .map_err(sql)?;
        Ok(())
    }
    fn make_newer(&self) -> Result<()> {
        raw(&self.path)?
            .pragma_update(None, "user_version", SCHEMA_VERSION + 1)
            .map_err(sql)
    }
    fn make_foreign(&self) -> Result<()> {
        remove_map(&self.path);
        raw(&self.path)?
            .execute_batch("CREATE TABLE photos (id INTEGER PRIMARY KEY, caption TEXT);")
            .map_err(sql)
    }
    fn remove(&self) {
        remove_map(&self.path);
    }
}

topomap_conformance::map_store_conformance!(sqlite_in_memory, SqliteStore::in_memory().unwrap());
topomap_conformance::map_store_conformance!(sqlite_file, file_store(), site = SqliteSite);
