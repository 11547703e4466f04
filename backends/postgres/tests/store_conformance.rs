//! The map-store conformance suite on PostgreSQL: a throwaway server for this test binary
//! (`topomap_postgres::testing::TempServer`), a fresh map (schema) per test. Skipped with a
//! message when the machine has no PostgreSQL server binaries.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::LazyLock;
use std::sync::atomic::{AtomicU32, Ordering};

use ::postgres::{Client, NoTls};
use topomap_conformance::map_store::StoreSite;
use topomap_postgres::testing::{MISSING, REQUIRE, TempServer};
use topomap_postgres::{Location, MapStore, NodeId, PostgresStore, SCHEMA_VERSION};
use topomap_traits::{Error, ErrorKind, Result};

/// The server of this test binary (started on first use; `None` without server binaries).
static SERVER: LazyLock<Option<TempServer>> =
    LazyLock::new(|| TempServer::start("conformance").expect("start the test server"));

/// A fresh map URL on the server.
fn fresh_url() -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let server = SERVER.as_ref().expect("a server");
    server.url(&format!("m{}", N.fetch_add(1, Ordering::Relaxed)))
}

fn new_store() -> PostgresStore {
    PostgresStore::create(&fresh_url()).unwrap()
}

/// A map on the test server as the suite's site.
struct PgSite {
    url: String,
}

fn raw(url: &str) -> Result<(Client, String)> {
    let loc = Location::parse(url)?;
    let base = url.split('?').next().unwrap_or(url);
    let client =
        Client::connect(base, NoTls).map_err(|e| Error::new(ErrorKind::Io, e.to_string()))?;
    Ok((client, loc.schema()))
}

fn pg(e: ::postgres::Error) -> Error {
    Error::new(ErrorKind::Io, e.to_string())
}

impl StoreSite for PgSite {
    fn available() -> std::result::Result<(), String> {
        if SERVER.is_some() {
            Ok(())
        } else if std::env::var_os(REQUIRE).is_some() {
            panic!("{REQUIRE} is set (CI) but: {MISSING}");
        } else {
            Err(MISSING.into())
        }
    }
    fn new_site() -> Result<Self> {
        Ok(PgSite { url: fresh_url() })
    }
    fn at(location: &str) -> Result<Self> {
        Ok(PgSite {
            url: location.to_string(),
        })
    }
    fn location(&self) -> String {
        self.url.clone()
    }
    fn create(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(PostgresStore::create(&self.url)?))
    }
    fn open_shared(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(PostgresStore::open(&self.url)?))
    }
    fn open_reader(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(PostgresStore::open_read_only(&self.url)?))
    }
    fn open_snapshot(&self) -> Result<Box<dyn MapStore>> {
        Ok(Box::new(PostgresStore::open_snapshot(&self.url)?))
    }
    fn damage_features(&self, id: NodeId) -> Result<()> {
        let (mut c, schema) = raw(&self.url)?;
        let row = c
            .query_one(
                &format!("SELECT features FROM {schema}.images WHERE id = $1"),
                &[&i64::from(id)],
            )
            .map_err(pg)?;
        let mut bytes: Vec<u8> = row.get(0);
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x5A;
        c.execute(
            &format!("UPDATE {schema}.images SET features = $1 WHERE id = $2"),
            &[&bytes, &i64::from(id)],
        )
        .map_err(pg)?;
        Ok(())
    }
    fn make_newer(&self) -> Result<()> {
        let (mut c, schema) = raw(&self.url)?;
        c.execute(
            &format!("UPDATE {schema}.marker SET schema_version = $1"),
            &[&(SCHEMA_VERSION as i32 + 1)],
        )
        .map_err(pg)?;
        Ok(())
    }
    fn make_foreign(&self) -> Result<()> {
        let (mut c, schema) = raw(&self.url)?;
        c.batch_execute(&format!(
            "DROP SCHEMA {schema} CASCADE; CREATE SCHEMA {schema};
             CREATE TABLE {schema}.photos (id BIGINT PRIMARY KEY, caption TEXT);"
        ))
        .map_err(pg)
    }
    fn remove(&self) {
        if let Ok((mut c, schema)) = raw(&self.url) {
            let _ = c.batch_execute(&format!("DROP SCHEMA IF EXISTS {schema} CASCADE"));
        }
    }
}

topomap_conformance::map_store_conformance!(postgres_store, new_store(), site = PgSite);

/// A map of schema version 3 (before tracks): a reader reads it as it is, a writer migrates it
/// (the frames keep their decisions, with the track `""`) and can add frames of a track.
#[test]
fn a_version_3_map_is_read_as_it_is_and_migrated_by_a_writer() {
    if PgSite::available().is_err() {
        return;
    }
    use topomap_postgres::{NewFrame, NewImage};
    let url = fresh_url();
    let f = topomap_conformance::map_store::features(12, 3);
    let frame = |name, track| NewFrame {
        name,
        node: 0,
        camera: "equirect",
        width: 64,
        height: 32,
        features: None,
        parallax: &[],
        track,
        expected_seq: None,
    };
    let image = |name| NewImage {
        name,
        camera: "equirect",
        width: 64,
        height: 32,
        features: &f,
    };
    let mut store = PostgresStore::create(&url).unwrap();
    store
        .add_frame(&frame("f0", ""), Some(&image("f0")), &[])
        .unwrap();
    drop(store);
    let (mut c, schema) = raw(&url).unwrap();
    c.batch_execute(&format!(
        "DROP INDEX {schema}.frames_track; ALTER TABLE {schema}.frames DROP COLUMN track;
         UPDATE {schema}.marker SET schema_version = 3"
    ))
    .unwrap();
    let reader = PostgresStore::open_read_only(&url).unwrap();
    assert_eq!(reader.schema_version().unwrap(), 3);
    let old = reader.frames().unwrap();
    assert_eq!((old.len(), old[0].track.as_str()), (1, ""));
    drop(reader);
    let mut writer = PostgresStore::open(&url).unwrap();
    assert_eq!(writer.schema_version().unwrap(), SCHEMA_VERSION);
    assert_eq!(writer.frames().unwrap(), old);
    writer
        .add_frame(&frame("f1", "robot"), Some(&image("f1")), &[])
        .unwrap();
    let tracks: Vec<String> = writer
        .frames()
        .unwrap()
        .into_iter()
        .map(|f| f.track)
        .collect();
    assert_eq!(tracks, ["", "robot"]);
}
