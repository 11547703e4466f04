//! The map-store conformance suite on the SQLite store, in memory and in a file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use topomap_map::SqliteStore;

/// A new map file in the system's temporary folder (a fresh name per call).
fn file_store() -> SqliteStore {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let path = std::env::temp_dir().join(format!(
        "topomap-store-conformance-{}-{}.sqlite",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    for ext in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{ext}", path.display()));
    }
    SqliteStore::create(&path).unwrap()
}

topomap_conformance::map_store_conformance!(sqlite_in_memory, SqliteStore::in_memory().unwrap());
topomap_conformance::map_store_conformance!(sqlite_file, file_store());
