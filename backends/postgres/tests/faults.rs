//! Faults of a shared map on PostgreSQL: the server restarts while three writers write. The
//! writers reconnect and retry; nothing is lost, nothing stored twice, nothing misattributed.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use topomap_conformance::map_store::{check_writers_map, write_images};
use topomap_postgres::testing::{MISSING, REQUIRE, TempServer};
use topomap_postgres::{MapStore, PostgresStore};
use topomap_traits::HasErrorKind;

fn server(tag: &str) -> Option<TempServer> {
    let s = TempServer::start(tag).expect("start the test server");
    if s.is_none() {
        assert!(
            std::env::var_os(REQUIRE).is_none(),
            "{REQUIRE} is set (CI) but: {MISSING}"
        );
        eprintln!("skipped: {MISSING}");
    }
    s
}

#[test]
fn writers_survive_a_server_restart() {
    let Some(server) = server("restart") else {
        return;
    };
    let url = server.url("fleet");
    drop(PostgresStore::create(&url).unwrap());
    let (writers, per) = (3usize, 80usize);
    let started = Instant::now();
    let restarted = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..writers)
            .map(|w| {
                let url = url.clone();
                scope.spawn(move || {
                    let mut store = PostgresStore::open(&url).unwrap();
                    let ids = write_images(&mut store, w, 0, per, None, |_, _| {
                        // Spread the writes over the restart.
                        std::thread::sleep(Duration::from_millis(10));
                    });
                    ids.map(|ids| (ids, store.retries()))
                })
            })
            .collect();
        std::thread::sleep(Duration::from_millis(300));
        let t = Instant::now();
        server.restart().unwrap();
        let restart = t.elapsed();
        let mut retries = 0;
        for h in handles {
            let (ids, r) = h
                .join()
                .expect("writer thread")
                .expect("every write succeeds");
            assert_eq!(ids.len(), per);
            retries += r;
        }
        (restart, retries)
    });
    let (restarted, retries) = restarted;
    assert!(
        retries > 0,
        "no writer met the restart: the test tested nothing"
    );
    let reader = PostgresStore::open_read_only(&url).unwrap();
    let n = reader.image_count().unwrap();
    check_writers_map(&reader, &vec![per; writers]).unwrap();
    eprintln!(
        "{writers} writers × {per} images through a server restart ({:.2} s, {retries} retried \
         calls): {n} images, every one once with its link; run {:.1} s",
        restarted.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn a_reader_waits_out_a_restart_and_a_stopped_server_is_an_io_error() {
    let Some(server) = server("stop") else {
        return;
    };
    let url = server.url("m");
    let mut store = PostgresStore::create(&url).unwrap();
    write_images(&mut store, 0, 0, 3, None, |_, _| ()).unwrap();
    let reader = PostgresStore::open_read_only(&url).unwrap();
    server.restart().unwrap();
    // The reader's connection was cut; the next read reconnects.
    assert_eq!(reader.image_count().unwrap(), 3);
    server.stop().unwrap();
    let t = Instant::now();
    let e = reader.image_count().unwrap_err();
    assert_eq!(e.kind(), topomap_traits::ErrorKind::Io, "{e}");
    assert!(e.message().contains("map postgresql://"), "{e}");
    assert!(e.message().contains("gave up after 8 retries"), "{e}");
    eprintln!(
        "with the server stopped: `{e}` after {:.1} s of retries",
        t.elapsed().as_secs_f64()
    );
    server.restart().unwrap();
    assert_eq!(reader.image_count().unwrap(), 3);
}

/// A transaction the server aborts with a serialization failure (SQLSTATE 40001, raised here by
/// a trigger for the first attempts, as a conflict with another client of the database would)
/// is run again: the image is stored once. One that keeps failing gives up with `Io` after
/// `RETRIES` attempts and stores nothing.
#[test]
fn a_serialization_failure_is_retried() {
    let Some(server) = server("serialize") else {
        return;
    };
    let url = server.url("serialize");
    let mut store = PostgresStore::create(&url).unwrap();
    let schema = topomap_postgres::Location::parse(&url).unwrap().schema();
    let base = url.split('?').next().unwrap();
    let mut admin = ::postgres::Client::connect(base, ::postgres::NoTls).unwrap();
    // A sequence is not rolled back with the aborted transaction: it counts the attempts.
    admin
        .batch_execute(&format!(
            "CREATE SEQUENCE {schema}.attempts;
             CREATE TABLE {schema}.inject (fail_first BIGINT NOT NULL);
             INSERT INTO {schema}.inject VALUES (2);
             CREATE FUNCTION {schema}.fail_first() RETURNS trigger LANGUAGE plpgsql AS $$
             BEGIN
                 IF nextval('{schema}.attempts') <= (SELECT fail_first FROM {schema}.inject) THEN
                     RAISE EXCEPTION 'injected conflict' USING ERRCODE = 'serialization_failure';
                 END IF;
                 RETURN NEW;
             END $$;
             CREATE TRIGGER fail_first BEFORE INSERT ON {schema}.images
                 FOR EACH ROW EXECUTE FUNCTION {schema}.fail_first();"
        ))
        .unwrap();
    let f = topomap_conformance::map_store::features(16, 4);
    let image = |name| topomap_postgres::NewImage {
        name,
        camera: "equirect",
        width: 64,
        height: 32,
        features: &f,
    };
    assert_eq!(store.add_image(&image("i0"), &[]).unwrap(), 0);
    assert_eq!(store.retries(), 2);
    assert_eq!(store.image_count().unwrap(), 1);
    // Always failing: gives up.
    admin
        .batch_execute(&format!(
            "UPDATE {schema}.inject SET fail_first = 1000000;
             ALTER SEQUENCE {schema}.attempts RESTART"
        ))
        .unwrap();
    let err = store.add_image(&image("i1"), &[]).unwrap_err();
    assert_eq!(err.kind(), topomap_traits::ErrorKind::Io, "{err}");
    assert!(err.message().contains("gave up after 8 retries"), "{err}");
    assert_eq!(store.image_count().unwrap(), 1);
}
