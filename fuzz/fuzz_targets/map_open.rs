//! Opening arbitrary bytes as a map file: `SqliteStore::open_read_only`, every read, `Map::load`
//! — errors (a kind and a message), never panics, and the file is never written.
#![no_main]

use libfuzzer_sys::fuzz_target;
use topomap_map::{Map, MapStore, SqliteStore};

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("topomap-fuzz-map-{}.sqlite", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(store) = SqliteStore::open_read_only(&path) {
        if let Ok(images) = store.images() {
            for i in images.iter().take(8) {
                let _ = store.features(i.id);
            }
        }
        let _ = store.edges();
        let _ = store.meta("build_config");
        let _ = Map::load(&store);
    }
    let after = std::fs::read(&path).unwrap_or_default();
    assert!(after == data, "a read-only open changed the file");
    let _ = std::fs::remove_file(&path);
});
