//! Integration tests of the SQLite map store: round trips, validation, refusal of foreign,
//! newer, corrupt and truncated files, migration, and a reader beside a writer.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)] // test fixtures fail loudly

use std::path::PathBuf;

use nalgebra::{Rotation3, Unit, Vector3};
use topomap_conformance::descriptors::uniform;
use topomap_features::serialize;
use topomap_map::sqlite::APPLICATION_ID;
use topomap_map::store::SCHEMA_VERSION;
use topomap_map::{EdgeKind, EdgeRecord, MapStore, NewImage, SqliteStore};
use topomap_traits::{ErrorKind, FeatureSet, HasErrorKind, Keypoint, Outcome, RelativePose};

/// A fresh path for test `name` (the file and its WAL side files removed).
fn temp_path(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("topomap-map-sqlite");
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(format!("{name}-{}.sqlite", std::process::id()));
    for suffix in ["", "-wal", "-shm", "-journal"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(PathBuf::from(p));
    }
    path
}

/// `n` features with varied keypoints (including `-0.0` and subnormals, to check bit identity)
/// and uniform random descriptors.
fn features(n: usize, seed: u64) -> FeatureSet {
    let keypoints = (0..n)
        .map(|i| {
            let f = i as f32;
            Keypoint {
                x: f * 1.37 + seed as f32,
                y: if i == 0 { -0.0 } else { f * 0.91 },
                scale: 1.6 + f * 1e-3,
                orientation: if i == 1 { f32::from_bits(1) } else { -f * 0.01 },
                response: 0.02 + f * 1e-5,
                octave: (i % 5) as i32 - 1,
            }
        })
        .collect();
    FeatureSet::new(keypoints, uniform(n, seed)).expect("same lengths")
}

fn image<'a>(name: &'a str, features: &'a FeatureSet) -> NewImage<'a> {
    NewImage {
        name,
        camera: "cylindrical:f=163",
        width: 1024,
        height: 256,
        features,
    }
}

fn pose(angle: f64) -> RelativePose {
    RelativePose {
        rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), angle),
        translation: Unit::new_normalize(Vector3::new(0.1, -0.2 * angle, 0.97)),
    }
}

fn pair(a: u32, b: u32, similarity: f64) -> EdgeRecord {
    EdgeRecord {
        a,
        b,
        similarity,
        tentative: 120 + a,
        inliers: 40 + b,
        outcome: Some(Outcome::Verified),
        pose: Some(pose(0.1 * f64::from(b))),
        kind: EdgeKind::Pair,
    }
}

fn sequence(a: u32, b: u32) -> EdgeRecord {
    EdgeRecord {
        a,
        b,
        similarity: 0.0,
        tentative: 0,
        inliers: 0,
        outcome: None,
        pose: None,
        kind: EdgeKind::Sequence,
    }
}

/// Asserts that the file at `path` holds exactly `expected` (reporting the first difference, not
/// the bytes).
fn assert_unchanged(path: &std::path::Path, expected: &[u8]) {
    let now = std::fs::read(path).expect("read file");
    let first_diff = now.iter().zip(expected).position(|(a, b)| a != b);
    assert!(
        now == expected,
        "{} changed: {} bytes, expected {}; first difference at {first_diff:?}",
        path.display(),
        now.len(),
        expected.len()
    );
}

fn assert_bits_equal(a: &FeatureSet, b: &FeatureSet) {
    assert_eq!(serialize::encode(a), serialize::encode(b));
}

fn assert_pose_bits_equal(a: &RelativePose, b: &RelativePose) {
    let bits = |p: &RelativePose| {
        p.rotation
            .matrix()
            .iter()
            .chain(p.translation.iter())
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(a), bits(b));
}

/// Fills a store with three images, edges of every shape, places, a reduction, blobs and meta.
fn fill(store: &mut SqliteStore, sets: &[FeatureSet]) -> Vec<EdgeRecord> {
    let names = ["a.png", "b.png", "c.png"];
    let ids = store
        .add_images(&[image(names[0], &sets[0]), image(names[1], &sets[1])])
        .expect("add_images");
    assert_eq!(ids, vec![0, 1]);
    let mut odd = pair(0, 2, 0.25);
    odd.outcome = Some(Outcome::Planar);
    odd.pose = None;
    let id = store
        .add_image(&image(names[2], &sets[2]), &[sequence(1, 2), odd.clone()])
        .expect("add_image");
    assert_eq!(id, 2);
    let mut degenerate = pair(0, 1, 0.0);
    degenerate.outcome = Some(Outcome::Degenerate);
    store.put_edges(&[degenerate.clone()]).expect("put_edges");
    store
        .set_places("ncut", &[(2, 1), (0, 0), (1, 0)])
        .expect("places");
    store.set_places("empty", &[]).expect("empty places");
    store.set_reduction("cds", &[2, 0]).expect("reduction");
    store.set_reduction("none", &[]).expect("empty reduction");
    store.put_blob("index", &[0, 1, 2, 255]).expect("blob");
    store.put_blob("empty", &[]).expect("empty blob");
    store
        .set_meta("build_config", "{\"seed\":7}")
        .expect("meta");
    vec![degenerate, odd, sequence(1, 2)]
}

fn check(store: &SqliteStore, sets: &[FeatureSet], edges: &[EdgeRecord]) {
    assert_eq!(store.backend(), "sqlite");
    assert_eq!(store.schema_version().expect("version"), SCHEMA_VERSION);
    assert_eq!(store.image_count().expect("count"), 3);
    let images = store.images().expect("images");
    assert_eq!(
        images.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(),
        ["a.png", "b.png", "c.png"]
    );
    for (i, r) in images.iter().enumerate() {
        assert_eq!(r.id as usize, i);
        assert_eq!(r.camera, "cylindrical:f=163");
        assert_eq!((r.width, r.height), (1024, 256));
        assert_eq!(r.n_features as usize, sets[i].len());
        assert_bits_equal(&store.features(r.id).expect("features"), &sets[i]);
    }
    assert_eq!(
        store.image_by_name("b.png").expect("by name"),
        Some(images[1].clone())
    );
    assert_eq!(store.image_by_name("nope.png").expect("by name"), None);
    let got = store.edges().expect("edges");
    assert_eq!(got, edges);
    for (g, e) in got.iter().zip(edges) {
        match (&g.pose, &e.pose) {
            (Some(p), Some(q)) => assert_pose_bits_equal(p, q),
            (None, None) => {}
            _ => panic!("pose presence differs"),
        }
    }
    assert_eq!(
        store.places("ncut").expect("places"),
        Some(vec![(0, 0), (1, 0), (2, 1)])
    );
    assert_eq!(store.places("empty").expect("places"), Some(vec![]));
    assert_eq!(store.places("missing").expect("places"), None);
    assert_eq!(store.reduction("cds").expect("reduction"), Some(vec![0, 2]));
    assert_eq!(store.reduction("none").expect("reduction"), Some(vec![]));
    assert_eq!(store.reduction("missing").expect("reduction"), None);
    assert_eq!(store.blob("index").expect("blob"), Some(vec![0, 1, 2, 255]));
    assert_eq!(store.blob("empty").expect("blob"), Some(vec![]));
    assert_eq!(store.blob("missing").expect("blob"), None);
    assert_eq!(
        store.meta("build_config").expect("meta").as_deref(),
        Some("{\"seed\":7}")
    );
    assert_eq!(store.meta("missing").expect("meta"), None);
}

#[test]
fn every_table_round_trips_through_a_file() {
    let path = temp_path("round_trip");
    let sets = [features(50, 1), features(0, 2), features(300, 3)];
    let edges = {
        let mut store = SqliteStore::create(&path).expect("create");
        let edges = fill(&mut store, &sets);
        check(&store, &sets, &edges);
        edges
    };
    let store = SqliteStore::open(&path).expect("reopen");
    check(&store, &sets, &edges);
    store.verify_integrity().expect("healthy map");
    store.close().expect("close");
    let ro = SqliteStore::open_read_only(&path).expect("read-only");
    check(&ro, &sets, &edges);
}

#[test]
fn in_memory_store_round_trips() {
    let sets = [features(10, 4), features(20, 5), features(1, 6)];
    let mut store = SqliteStore::in_memory().expect("in memory");
    let edges = fill(&mut store, &sets);
    check(&store, &sets, &edges);
}

#[test]
fn replacing_an_edge_keeps_one_row() {
    let mut store = SqliteStore::in_memory().expect("in memory");
    let f = features(3, 7);
    store
        .add_images(&[image("a", &f), image("b", &f)])
        .expect("images");
    store.put_edges(&[pair(0, 1, 0.5)]).expect("first");
    store.put_edges(&[sequence(0, 1)]).expect("replace");
    assert_eq!(store.edges().expect("edges"), vec![sequence(0, 1)]);
}

#[test]
fn ids_are_dense_in_insertion_order() {
    let mut store = SqliteStore::in_memory().expect("in memory");
    let f = features(2, 8);
    let names: Vec<String> = (0..10).map(|i| format!("img{i:02}.png")).collect();
    let first: Vec<NewImage<'_>> = names[..4].iter().map(|n| image(n, &f)).collect();
    assert_eq!(store.add_images(&first).expect("batch"), vec![0, 1, 2, 3]);
    assert_eq!(
        store.add_images(&[]).expect("empty batch"),
        Vec::<u32>::new()
    );
    for (i, n) in names[4..].iter().enumerate() {
        assert_eq!(store.image_count().expect("count"), 4 + i);
        assert_eq!(
            store.add_image(&image(n, &f), &[]).expect("add"),
            4 + i as u32
        );
    }
    let ids: Vec<u32> = store
        .images()
        .expect("images")
        .iter()
        .map(|r| r.id)
        .collect();
    assert_eq!(ids, (0..10).collect::<Vec<_>>());
}

#[test]
fn duplicate_name_is_rejected_and_nothing_written() {
    let path = temp_path("duplicate");
    let f = features(5, 9);
    let mut store = SqliteStore::create(&path).expect("create");
    store
        .add_images(&[image("a", &f), image("b", &f)])
        .expect("images");
    store.put_edges(&[pair(0, 1, 0.3)]).expect("edge");

    let e = store
        .add_image(&image("a", &f), &[sequence(1, 2)])
        .expect_err("duplicate");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    assert!(e.message().contains("`a`"), "{e}");
    let e = store
        .add_images(&[image("c", &f), image("b", &f)])
        .expect_err("duplicate with stored");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    let e = store
        .add_images(&[image("d", &f), image("d", &f)])
        .expect_err("duplicate within batch");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    let e = store
        .add_image(&image("", &f), &[])
        .expect_err("empty name");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);

    drop(store);
    let store = SqliteStore::open(&path).expect("reopen");
    assert_eq!(store.image_count().expect("count"), 2);
    assert_eq!(store.image_by_name("c").expect("c"), None);
    assert_eq!(store.image_by_name("d").expect("d"), None);
    assert_eq!(store.edges().expect("edges"), vec![pair(0, 1, 0.3)]);
}

#[test]
fn a_bad_link_rejects_the_whole_add_image() {
    let mut store = SqliteStore::in_memory().expect("in memory");
    let f = features(4, 10);
    store
        .add_images(&[image("a", &f), image("b", &f)])
        .expect("images");
    let mut nan = pair(1, 2, f64::NAN);
    nan.pose = None;
    let mut inf_pose = pair(0, 2, 0.5);
    inf_pose.pose = Some(RelativePose {
        rotation: Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_element(f64::INFINITY)),
        translation: Unit::new_unchecked(Vector3::new(0.0, 0.0, 1.0)),
    });
    let cases = [
        (sequence(2, 1), ErrorKind::InvalidParameter),
        (sequence(2, 2), ErrorKind::InvalidParameter),
        (sequence(1, 3), ErrorKind::InvalidParameter),
        (nan, ErrorKind::NonFinite),
        (pair(1, 2, -0.5), ErrorKind::InvalidParameter),
        (inf_pose, ErrorKind::NonFinite),
    ];
    for (bad, kind) in cases {
        let e = store
            .add_image(&image("c", &f), &[sequence(1, 2), bad.clone()])
            .expect_err("bad link");
        assert_eq!(e.kind(), kind, "{bad:?}: {e}");
        assert!(e.message().contains("`c`"), "{e}");
        assert_eq!(store.image_count().expect("count"), 2);
        assert_eq!(store.image_by_name("c").expect("c"), None);
        assert!(store.edges().expect("edges").is_empty());
    }
    // The same image with good links goes in afterwards, with the id it would have had.
    assert_eq!(
        store
            .add_image(&image("c", &f), &[sequence(1, 2)])
            .expect("ok"),
        2
    );
}

#[test]
fn a_bad_edge_rejects_the_whole_batch_and_sets_validate_nodes() {
    let mut store = SqliteStore::in_memory().expect("in memory");
    let f = features(4, 11);
    store
        .add_images(&[image("a", &f), image("b", &f), image("c", &f)])
        .expect("images");
    let e = store
        .put_edges(&[pair(0, 1, 0.2), pair(1, 5, 0.2)])
        .expect_err("missing node");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    assert!(e.message().contains("(1, 5)"), "{e}");
    assert!(store.edges().expect("edges").is_empty());

    store.set_places("k", &[(0, 1)]).expect("places");
    let e = store
        .set_places("k", &[(0, 2), (3, 0)])
        .expect_err("node 3");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    let e = store.set_places("k", &[(0, 2), (0, 3)]).expect_err("twice");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    assert_eq!(store.places("k").expect("places"), Some(vec![(0, 1)]));
    let e = store.set_reduction("r", &[0, 9]).expect_err("node 9");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    assert_eq!(store.reduction("r").expect("reduction"), None);
    store.set_reduction("r", &[2, 0, 2]).expect("dedup");
    assert_eq!(store.reduction("r").expect("reduction"), Some(vec![0, 2]));
}

#[test]
fn open_missing_file_is_not_found_and_create_refuses_existing() {
    let path = temp_path("missing");
    let e = SqliteStore::open(&path).expect_err("missing");
    assert_eq!(e.kind(), ErrorKind::NotFound);
    assert!(e.message().contains(&path.display().to_string()), "{e}");
    let e = SqliteStore::open_read_only(&path).expect_err("missing");
    assert_eq!(e.kind(), ErrorKind::NotFound);
    assert!(!path.exists(), "open must not create the file");

    let f = features(3, 12);
    {
        let mut store = SqliteStore::open_or_create(&path).expect("create");
        store.add_image(&image("a", &f), &[]).expect("add");
    }
    let e = SqliteStore::create(&path).expect_err("exists");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    let store = SqliteStore::open_or_create(&path).expect("open");
    assert_eq!(store.image_count().expect("count"), 1);
}

#[test]
fn read_only_store_refuses_mutation() {
    let path = temp_path("read_only");
    let f = features(3, 13);
    {
        let mut store = SqliteStore::create(&path).expect("create");
        store.add_image(&image("a", &f), &[]).expect("add");
    }
    let mut ro = SqliteStore::open_read_only(&path).expect("read-only");
    assert!(ro.is_read_only());
    let errs = [
        ro.add_image(&image("b", &f), &[]).expect_err("add"),
        ro.add_images(&[image("b", &f)]).expect_err("add"),
        ro.put_edges(&[]).expect_err("edges"),
        ro.set_places("p", &[]).expect_err("places"),
        ro.set_reduction("r", &[]).expect_err("reduction"),
        ro.put_blob("b", &[1]).expect_err("blob"),
        ro.set_meta("k", "v").expect_err("meta"),
    ];
    for e in errs {
        assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
        assert!(e.message().contains("read-only"), "{e}");
    }
    assert_eq!(ro.image_count().expect("count"), 1);
}

/// A map file with one image, closed (so that its WAL is checkpointed into the file).
fn small_map(name: &str, n_images: usize) -> PathBuf {
    let path = temp_path(name);
    let sets: Vec<FeatureSet> = (0..n_images)
        .map(|i| features(200, 100 + i as u64))
        .collect();
    let names: Vec<String> = (0..n_images).map(|i| format!("{i}.png")).collect();
    let mut store = SqliteStore::create(&path).expect("create");
    let images: Vec<NewImage<'_>> = names.iter().zip(&sets).map(|(n, f)| image(n, f)).collect();
    store.add_images(&images).expect("images");
    drop(store);
    path
}

#[test]
fn newer_schema_is_refused_and_the_file_is_unchanged() {
    let path = small_map("newer", 2);
    {
        let conn = rusqlite::Connection::open(&path).expect("raw");
        conn.pragma_update(None, "user_version", 99).expect("bump");
    }
    let before = std::fs::read(&path).expect("bytes");
    for e in [
        SqliteStore::open(&path).expect_err("newer"),
        SqliteStore::open_read_only(&path).expect_err("newer"),
        SqliteStore::open_or_create(&path).expect_err("newer"),
    ] {
        assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
        let m = e.message();
        assert!(m.contains(&path.display().to_string()), "{m}");
        assert!(
            m.contains("99") && m.contains(&SCHEMA_VERSION.to_string()),
            "{m}"
        );
    }
    assert_unchanged(&path, &before);
}

#[test]
fn a_newer_file_left_by_a_killed_writer_is_refused_without_touching_its_wal() {
    let path = temp_path("newer_wal");
    let f = features(100, 80);
    let mut store = SqliteStore::create(&path).expect("create");
    store.add_image(&image("a", &f), &[]).expect("add");
    let raw = rusqlite::Connection::open(&path).expect("raw");
    raw.pragma_update(None, "user_version", 7).expect("bump");
    store.add_image(&image("b", &f), &[]).expect("add");
    // The files as a killed newer writer would leave them: committed transactions in the WAL.
    let copy = temp_path("newer_wal_copy");
    copy_like_a_crash(&path, &copy, true);
    drop((store, raw));
    let wal = {
        let mut s = copy.clone().into_os_string();
        s.push("-wal");
        PathBuf::from(s)
    };
    let (before, wal_before) = (
        std::fs::read(&copy).expect("bytes"),
        std::fs::read(&wal).expect("wal bytes"),
    );
    assert!(!wal_before.is_empty());
    for e in [
        SqliteStore::open(&copy).expect_err("newer"),
        SqliteStore::open_read_only(&copy).expect_err("newer"),
    ] {
        assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
        assert!(e.message().contains("schema version 7"), "{e}");
    }
    assert_unchanged(&copy, &before);
    assert_unchanged(&wal, &wal_before);
}

#[test]
fn garbage_file_is_corrupt_and_unchanged() {
    let path = temp_path("garbage");
    let garbage: Vec<u8> = (0..8192u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    std::fs::write(&path, &garbage).expect("write");
    for e in [
        SqliteStore::open(&path).expect_err("garbage"),
        SqliteStore::open_read_only(&path).expect_err("garbage"),
    ] {
        assert_eq!(e.kind(), ErrorKind::CorruptData, "{e}");
        assert!(e.message().contains(&path.display().to_string()), "{e}");
    }
    assert_unchanged(&path, &garbage);

    std::fs::write(&path, b"name,x,y\n").expect("write");
    let e = SqliteStore::open(&path).expect_err("text file");
    assert_eq!(e.kind(), ErrorKind::CorruptData, "{e}");
    assert_unchanged(&path, b"name,x,y\n");
}

#[test]
fn truncated_map_is_corrupt_and_unchanged() {
    let path = small_map("truncated", 6);
    let full = std::fs::read(&path).expect("bytes");
    assert!(full.len() > 100_000, "{} bytes", full.len());
    for cut in [full.len() / 2, full.len() - 4096, 4096 + 100] {
        std::fs::write(&path, &full[..cut]).expect("truncate");
        let e = SqliteStore::open(&path).expect_err("truncated");
        assert_eq!(e.kind(), ErrorKind::CorruptData, "cut {cut}: {e}");
        let e = SqliteStore::open_read_only(&path).expect_err("truncated");
        assert_eq!(e.kind(), ErrorKind::CorruptData, "cut {cut}: {e}");
        assert_unchanged(&path, &full[..cut]);
    }
}

#[test]
fn a_damaged_table_page_is_reported_on_open_and_the_file_is_unchanged() {
    let path = small_map("damaged_page", 6);
    let mut bytes = std::fs::read(&path).expect("bytes");
    let page: usize = {
        let conn = rusqlite::Connection::open(&path).expect("raw");
        let size: i64 = conn
            .query_row("PRAGMA page_size", [], |r| r.get(0))
            .expect("page size");
        let root: i64 = conn
            .query_row(
                "SELECT rootpage FROM sqlite_schema WHERE name = 'images'",
                [],
                |r| r.get(0),
            )
            .expect("root page");
        usize::try_from((root - 1) * size).expect("offset")
    };
    // Smash the b-tree page header of the images table (page 1 and the schema stay intact).
    bytes[page..page + 12].fill(0xff);
    std::fs::write(&path, &bytes).expect("damage");
    for e in [
        SqliteStore::open(&path).expect_err("damaged"),
        SqliteStore::open_read_only(&path).expect_err("damaged"),
    ] {
        assert_eq!(e.kind(), ErrorKind::CorruptData, "{e}");
        assert!(e.message().contains(&path.display().to_string()), "{e}");
    }
    assert_unchanged(&path, &bytes);
}

#[test]
fn a_foreign_sqlite_database_is_refused_and_unchanged() {
    let path = temp_path("foreign");
    {
        let conn = rusqlite::Connection::open(&path).expect("raw");
        conn.execute_batch(
            "CREATE TABLE images (id INTEGER PRIMARY KEY, name TEXT);
                            INSERT INTO images VALUES (1, 'holiday.jpg');",
        )
        .expect("foreign");
    }
    let before = std::fs::read(&path).expect("bytes");
    for e in [
        SqliteStore::open(&path).expect_err("foreign"),
        SqliteStore::open_read_only(&path).expect_err("foreign"),
        SqliteStore::open_or_create(&path).expect_err("foreign"),
    ] {
        assert_eq!(e.kind(), ErrorKind::CorruptData, "{e}");
        assert!(e.message().contains("not a topomap map"), "{e}");
    }
    assert_unchanged(&path, &before);
}

#[test]
fn an_empty_file_is_initialized_by_open_but_not_by_read_only() {
    let path = temp_path("empty");
    std::fs::write(&path, b"").expect("touch");
    let e = SqliteStore::open_read_only(&path).expect_err("empty");
    assert_eq!(e.kind(), ErrorKind::CorruptData);
    assert!(std::fs::read(&path).expect("bytes").is_empty());
    let store = SqliteStore::open(&path).expect("initialize");
    assert_eq!(store.schema_version().expect("version"), SCHEMA_VERSION);
    assert_eq!(store.image_count().expect("count"), 0);
}

#[test]
fn an_undecodable_feature_blob_is_corrupt_naming_the_image() {
    let path = small_map("bad_blob", 3);
    {
        let conn = rusqlite::Connection::open(&path).expect("raw");
        let mut blob: Vec<u8> = conn
            .query_row("SELECT features FROM images WHERE id = 1", [], |r| r.get(0))
            .expect("blob");
        blob[100] ^= 0x40;
        conn.execute("UPDATE images SET features = ?1 WHERE id = 1", [blob])
            .expect("damage");
    }
    let store = SqliteStore::open(&path).expect("open (SQLite structure is intact)");
    let e = store
        .verify_integrity()
        .expect_err("full check decodes blobs");
    assert_eq!(e.kind(), ErrorKind::CorruptData);
    assert!(e.message().contains("`1.png`"), "{e}");
    let e = store.features(1).expect_err("bad blob");
    assert_eq!(e.kind(), ErrorKind::CorruptData);
    assert!(e.message().contains("`1.png`"), "{e}");
    assert!(store.features(0).is_ok() && store.features(2).is_ok());
    assert_eq!(
        store.features(3).expect_err("missing").kind(),
        ErrorKind::NotFound
    );
}

/// The first schema exactly as version 1 of this crate wrote it (frozen: do not edit).
const SCHEMA_V1: &str = "
    CREATE TABLE meta (key TEXT PRIMARY KEY NOT NULL, value TEXT NOT NULL);
    CREATE TABLE images (
        id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, camera TEXT NOT NULL,
        width INTEGER NOT NULL CHECK (width >= 0), height INTEGER NOT NULL CHECK (height >= 0),
        n_features INTEGER NOT NULL CHECK (n_features >= 0), features BLOB NOT NULL);
    CREATE TABLE edges (
        a INTEGER NOT NULL REFERENCES images(id), b INTEGER NOT NULL REFERENCES images(id),
        similarity REAL NOT NULL, tentative INTEGER NOT NULL CHECK (tentative >= 0),
        inliers INTEGER NOT NULL CHECK (inliers >= 0),
        outcome TEXT CHECK (outcome IN
            ('verified', 'planar', 'pure_rotation', 'too_few_inliers', 'degenerate')),
        pose BLOB CHECK (pose IS NULL OR length(pose) = 96),
        kind TEXT NOT NULL CHECK (kind IN ('pair', 'sequence')),
        PRIMARY KEY (a, b), CHECK (a < b));
    CREATE TABLE place_sets (name TEXT PRIMARY KEY NOT NULL);
    CREATE TABLE places (
        name TEXT NOT NULL REFERENCES place_sets(name), node INTEGER NOT NULL REFERENCES images(id),
        label INTEGER NOT NULL CHECK (label >= 0), PRIMARY KEY (name, node));
    CREATE TABLE reduction_sets (name TEXT PRIMARY KEY NOT NULL);
    CREATE TABLE reductions (
        name TEXT NOT NULL REFERENCES reduction_sets(name), node INTEGER NOT NULL REFERENCES images(id),
        PRIMARY KEY (name, node));
    CREATE TABLE blobs (name TEXT PRIMARY KEY NOT NULL, data BLOB NOT NULL);";

#[test]
fn a_version_1_file_is_migrated_on_open() {
    let path = temp_path("v1");
    let f0 = features(30, 20);
    let f1 = features(7, 21);
    {
        let conn = rusqlite::Connection::open(&path).expect("raw");
        conn.execute_batch(SCHEMA_V1).expect("v1 schema");
        conn.pragma_update(None, "application_id", APPLICATION_ID)
            .expect("id");
        conn.pragma_update(None, "user_version", 1)
            .expect("version");
        for (id, f) in [(0, &f0), (1, &f1)] {
            conn.execute(
                "INSERT INTO images VALUES (?1, ?2, 'equirect', 640, 320, ?3, ?4)",
                rusqlite::params![
                    id,
                    format!("v1-{id}.png"),
                    f.len() as i64,
                    serialize::encode(f)
                ],
            )
            .expect("image");
        }
        conn.execute(
            "INSERT INTO edges VALUES (0, 1, 0.5, 20, 12, 'pure_rotation', NULL, 'pair')",
            [],
        )
        .expect("edge");
        conn.execute_batch("INSERT INTO meta VALUES ('build_config', '{}');")
            .expect("meta");
    }
    // Read-only readers can query an older file without migrating it.
    {
        let ro = SqliteStore::open_read_only(&path).expect("read-only v1");
        assert_eq!(ro.schema_version().expect("version"), 1);
        assert_eq!(ro.image_count().expect("count"), 2);
        assert_eq!(ro.neighbours(1).expect("neighbours").len(), 1);
    }
    let mut store = SqliteStore::open(&path).expect("migrate");
    assert_eq!(store.schema_version().expect("version"), SCHEMA_VERSION);
    assert_bits_equal(&store.features(0).expect("features"), &f0);
    assert_bits_equal(&store.features(1).expect("features"), &f1);
    let expected = EdgeRecord {
        a: 0,
        b: 1,
        similarity: 0.5,
        tentative: 20,
        inliers: 12,
        outcome: Some(Outcome::PureRotation),
        pose: None,
        kind: EdgeKind::Pair,
    };
    assert_eq!(store.edges().expect("edges"), vec![expected.clone()]);
    assert_eq!(store.neighbours(1).expect("neighbours"), vec![expected]);
    assert_eq!(
        store.meta("build_config").expect("meta").as_deref(),
        Some("{}")
    );
    store
        .add_image(&image("new.png", &f1), &[sequence(1, 2)])
        .expect("write after migrate");
    drop(store);

    let conn = rusqlite::Connection::open(&path).expect("raw");
    let index: i64 = conn
        .query_row(
            "SELECT count(*) FROM sqlite_schema WHERE type = 'index' AND name = 'edges_b'",
            [],
            |r| r.get(0),
        )
        .expect("index");
    assert_eq!(index, 1);
    let store = SqliteStore::open(&path).expect("reopen migrated");
    assert_eq!(store.image_count().expect("count"), 3);
}

#[test]
fn a_reader_never_sees_an_image_without_its_links() {
    const N: u32 = 400;
    let path = temp_path("reader_writer");
    let f = features(40, 30);
    {
        let mut store = SqliteStore::create(&path).expect("create");
        store.add_image(&image("0", &f), &[]).expect("first");
    }
    let writer_path = path.clone();
    let writer = std::thread::spawn(move || {
        let f = features(40, 31);
        let mut store = SqliteStore::open(&writer_path).expect("writer");
        for i in 1..N {
            let name = i.to_string();
            let mut links = vec![sequence(i - 1, i)];
            if i >= 5 {
                links.push(pair(i - 5, i, 0.4));
            }
            store.add_image(&image(&name, &f), &links).expect("add");
        }
    });
    let reader = SqliteStore::open_read_only(&path).expect("reader");
    let mut seen = Vec::new();
    loop {
        // Separate statements: edges only grow, so the edges read after the count hold every link
        // of the counted images, and the count read after the edges covers every edge's nodes.
        let n = reader.image_count().expect("count") as u32;
        let edges = reader.edges().expect("edges");
        let m = reader.image_count().expect("count") as u32;
        for i in 1..n {
            assert!(
                edges.iter().any(|e| (e.a, e.b) == (i - 1, i)),
                "image {i} without its link"
            );
        }
        assert!(
            edges.iter().all(|e| e.b < m),
            "an edge to an image not yet visible"
        );
        // One snapshot: count and edges agree exactly.
        let (count, n_edges) = reader
            .snapshot(|s| Ok((s.image_count()? as u32, s.edges()?.len() as u32)))
            .expect("snapshot");
        let expected = (count.saturating_sub(1)) + count.saturating_sub(5);
        assert_eq!(n_edges, expected, "snapshot of {count} images");
        seen.push(count);
        if count == N {
            break;
        }
        std::thread::yield_now();
    }
    writer.join().expect("writer thread");
    assert!(seen.windows(2).all(|w| w[0] <= w[1]));
    println!("reader saw {} distinct counts", {
        let mut s = seen.clone();
        s.dedup();
        s.len()
    });
}

/// Copies `path`, its WAL and (`with_shm`) its shared-memory index to `copy`: the files a killed
/// writer leaves on disk.
fn copy_like_a_crash(path: &std::path::Path, copy: &std::path::Path, with_shm: bool) {
    let side = |p: &std::path::Path, suffix: &str| {
        let mut s = p.to_path_buf().into_os_string();
        s.push(suffix);
        PathBuf::from(s)
    };
    std::fs::copy(path, copy).expect("copy map");
    for suffix in ["-wal", "-shm"] {
        let from = side(path, suffix);
        if from.exists() && (suffix == "-wal" || with_shm) {
            std::fs::copy(&from, side(copy, suffix)).expect("copy side file");
        }
    }
}

#[test]
fn the_files_of_a_killed_writer_hold_every_completed_image() {
    let path = temp_path("crash");
    let f = features(300, 50);
    let mut store = SqliteStore::create(&path).expect("create");
    store.add_image(&image("0", &f), &[]).expect("first");
    for i in 1..40u32 {
        store
            .add_image(&image(&i.to_string(), &f), &[sequence(i - 1, i)])
            .expect("add");
        if [1, 9, 25, 39].contains(&i) {
            let copy = temp_path(&format!("crash-copy-{i}"));
            copy_like_a_crash(&path, &copy, i % 2 == 1);
            {
                let ro = SqliteStore::open_read_only(&copy).expect("read-only after crash");
                assert_eq!(ro.image_count().expect("count"), i as usize + 1);
                assert_eq!(ro.edges().expect("edges").len(), i as usize);
                assert_eq!(ro.features(i).expect("last features").len(), 300);
            }
            let mut rw = SqliteStore::open(&copy).expect("open after crash");
            assert_eq!(rw.image_count().expect("count"), i as usize + 1);
            assert_eq!(
                rw.add_image(&image("next", &f), &[]).expect("continue"),
                i + 1
            );
        }
    }
}

/// The environment variable that turns [`killed_child_writer`] on (it names the map file).
const CHILD_MAP: &str = "TOPOMAP_SQLITE_TEST_CHILD_MAP";

/// The child of [`a_map_survives_sigkill_of_its_writer`]: adds images with a link to the previous
/// one and prints `added N` after each commit, until killed.
#[test]
#[ignore = "run as a child process by a_map_survives_sigkill_of_its_writer"]
fn killed_child_writer() {
    let Some(path) = std::env::var_os(CHILD_MAP) else {
        return;
    };
    let f = features(500, 70);
    let mut store = SqliteStore::open(std::path::Path::new(&path)).expect("child open");
    let first = store.image_count().expect("count") as u32;
    for i in first..first + 20_000 {
        let links = if i == 0 {
            vec![]
        } else {
            vec![sequence(i - 1, i)]
        };
        store
            .add_image(&image(&i.to_string(), &f), &links)
            .expect("child add");
        println!("added {i}");
    }
}

#[test]
fn a_map_survives_sigkill_of_its_writer() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let path = temp_path("sigkill");
    SqliteStore::create(&path)
        .expect("create")
        .close()
        .expect("close");
    let mut child = Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "--exact",
            "killed_child_writer",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_MAP, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn child");
    let stdout = child.stdout.take().expect("child stdout");
    let mut reported = 0u32;
    for line in BufReader::new(stdout).lines() {
        let line = line.expect("line");
        if let Some(n) = line.strip_prefix("added ") {
            reported = n.parse::<u32>().expect("id") + 1;
            if reported == 30 {
                break;
            }
        }
    }
    child.kill().expect("kill");
    child.wait().expect("wait");
    assert_eq!(
        reported, 30,
        "the child reported 30 images before it was killed"
    );

    let ro = SqliteStore::open_read_only(&path).expect("read-only after SIGKILL");
    let n = ro.image_count().expect("count") as u32;
    assert!(n >= reported, "{n} images, {reported} reported");
    let edges = ro.edges().expect("edges");
    assert_eq!(edges.len() as u32, n - 1, "every image has its link");
    assert!(ro.features(n - 1).is_ok());
    drop(ro);
    let mut rw = SqliteStore::open(&path).expect("open after SIGKILL");
    let f = features(5, 71);
    assert_eq!(
        rw.add_image(&image("after", &f), &[sequence(n - 1, n)])
            .expect("continue"),
        n
    );
    rw.verify_integrity().expect("intact");
}

#[test]
fn two_shared_writers_wait_for_each_other_and_keep_ids_dense() {
    let path = temp_path("two_writers");
    SqliteStore::create(&path)
        .expect("create")
        .close()
        .expect("close");
    let writers: Vec<_> = (0..2)
        .map(|w| {
            let path = path.clone();
            std::thread::spawn(move || {
                let f = features(100, 60 + w);
                let mut store = SqliteStore::open_shared(&path).expect("writer");
                (0..40)
                    .map(|i| {
                        store
                            .add_image(&image(&format!("w{w}-{i}"), &f), &[])
                            .expect("add")
                    })
                    .collect::<Vec<u32>>()
            })
        })
        .collect();
    let mut ids: Vec<u32> = writers
        .into_iter()
        .flat_map(|h| h.join().expect("writer thread"))
        .collect();
    ids.sort_unstable();
    assert_eq!(ids, (0..80).collect::<Vec<_>>());
    let store = SqliteStore::open_read_only(&path).expect("read");
    let images = store.images().expect("images");
    assert_eq!(images.len(), 80);
    assert!(images.iter().enumerate().all(|(i, r)| r.id as usize == i));
}

#[test]
fn exclusive_and_shared_writers_exclude_each_other_and_readers_are_free() {
    let path = temp_path("lock_roles");
    let exclusive = SqliteStore::create(&path).expect("create");
    for e in [
        SqliteStore::open(&path).expect_err("a second exclusive writer"),
        SqliteStore::open_shared(&path).expect_err("a shared writer"),
        SqliteStore::open_or_create(&path).expect_err("open_or_create"),
    ] {
        assert_eq!(e.kind(), ErrorKind::Busy, "{e}");
        assert!(e.to_string().contains("in use by another writer"), "{e}");
    }
    let reader = SqliteStore::open_read_only(&path).expect("a reader");
    assert_eq!(reader.image_count().expect("count"), 0);
    assert!(SqliteStore::writer_of(&path).is_some());
    exclusive.close().expect("close");
    assert_eq!(SqliteStore::writer_of(&path), None);
    // The reader still reads; shared writers come in together and keep the exclusive one out.
    let s1 = SqliteStore::open_shared(&path).expect("shared 1");
    let s2 = SqliteStore::open_shared(&path).expect("shared 2");
    let e = SqliteStore::open(&path).expect_err("exclusive while shared");
    assert_eq!(e.kind(), ErrorKind::Busy, "{e}");
    drop(s1);
    assert!(SqliteStore::open(&path).is_err(), "one shared writer left");
    drop(s2);
    let again = SqliteStore::open(&path).expect("free again");
    assert_eq!(reader.image_count().expect("count"), 0);
    drop(again);
    drop(reader);
}

fn outcome_of(i: u8) -> Option<Outcome> {
    match i % 6 {
        0 => None,
        1 => Some(Outcome::Verified),
        2 => Some(Outcome::Planar),
        3 => Some(Outcome::PureRotation),
        4 => Some(Outcome::TooFewInliers),
        _ => Some(Outcome::Degenerate),
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

    #[test]
    fn any_valid_edge_round_trips_exactly(
        a in 0u32..4,
        gap in 1u32..4,
        similarity in 0.0f64..1e9,
        tentative: u32,
        inliers: u32,
        outcome in 0u8..6,
        sequence_kind: bool,
        angles in proptest::array::uniform3(-10.0f64..10.0),
        t in proptest::array::uniform3(-1.0f64..1.0),
        with_pose: bool,
        blob in proptest::collection::vec(proptest::num::u8::ANY, 0..300),
        text in "\\PC{0,40}",
    ) {
        let mut store = SqliteStore::in_memory().expect("store");
        let f = features(2, 90);
        let names: Vec<String> = (0..8).map(|i| i.to_string()).collect();
        let images: Vec<NewImage<'_>> = names.iter().map(|n| image(n, &f)).collect();
        store.add_images(&images).expect("images");
        let translation = Vector3::new(t[0], t[1], t[2] + 1.5);
        let edge = EdgeRecord {
            a,
            b: a + gap,
            similarity,
            tentative,
            inliers,
            outcome: outcome_of(outcome),
            pose: with_pose.then(|| RelativePose {
                rotation: Rotation3::from_euler_angles(angles[0], angles[1], angles[2]),
                translation: Unit::new_normalize(translation),
            }),
            kind: if sequence_kind { EdgeKind::Sequence } else { EdgeKind::Pair },
        };
        store.put_edges(std::slice::from_ref(&edge)).expect("put");
        let back = store.edges().expect("edges");
        proptest::prop_assert_eq!(back.len(), 1);
        proptest::prop_assert_eq!(&back[0], &edge);
        proptest::prop_assert_eq!(back[0].similarity.to_bits(), edge.similarity.to_bits());
        if let (Some(p), Some(q)) = (&back[0].pose, &edge.pose) {
            assert_pose_bits_equal(p, q);
        }
        store.put_blob(&text, &blob).expect("blob");
        proptest::prop_assert_eq!(store.blob(&text).expect("blob"), Some(blob));
        store.set_meta(&text, &text).expect("meta");
        proptest::prop_assert_eq!(store.meta(&text).expect("meta"), Some(text.clone()));
    }
}
