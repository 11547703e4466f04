//! The map store and the map's queries: SQLite insertion and read rates
//! (`topomap_map::SqliteStore`), global localization and the leave-one-out CDS evaluation on a
//! rendered map of the office's corridor and two offices.
//!
//! Store: 100 images of 1000 features each (a 152 KB blob per image) in one `add_images`
//! transaction into a new file; one image plus its link per transaction (the online builder's
//! unit); 10 000 edges in one `put_edges`; reading them back. Map: 80 survey panoramas
//! (vocabulary-tree shortlist of 12, planar verifier, inlier ratio), then `localize` of a new
//! view and `evaluate::loo_cds` over all 80 images. The store group runs again as
//! `store_postgres` on a throwaway PostgreSQL server (Unix socket, fsync on, asynchronous commit:
//! the guarantee of SQLite's WAL with `synchronous=NORMAL`) when the machine
//! has the server binaries. `localize_10k`: what `topomap localize` does on a map of 10 000
//! images (200 features each, a vocabulary tree, a chain of links) — open a snapshot, load the
//! map, localize one view — from an SQLite file and from the same map copied onto the server.
//! Run:
//! `cargo bench -p topomap-benches --bench map`.

#![allow(clippy::expect_used)] // bench setup: failing loudly is intended

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{BatchSize, Criterion, Throughput};
use nalgebra::{Rotation3, Unit, Vector3};
use topomap_conformance::descriptors::uniform;
use topomap_map::build::{build_batch, extract_gray};
use topomap_map::evaluate::{EvalParams, loo_cds};
use topomap_map::localize::{LocalizeParams, localize};
use topomap_map::progress::Progress;
use topomap_map::store::NEW_NODE;
use topomap_map::{
    BuildConfig, EdgeKind, EdgeRecord, Map, MapStore, NewImage, Pipeline, SqliteStore,
};
use topomap_postgres::PostgresStore;
use topomap_postgres::testing::{MISSING, TempServer};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::survey::survey_poses;
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::{FeatureExtractor, FeatureSet, Keypoint, Outcome, RelativePose};

fn features(n: usize, seed: u64) -> FeatureSet {
    let kp = (0..n)
        .map(|i| Keypoint {
            x: i as f32 * 0.7,
            y: (i % 256) as f32,
            scale: 1.6,
            orientation: 0.1,
            response: 0.03,
            octave: 0,
        })
        .collect();
    FeatureSet::new(kp, uniform(n, seed)).expect("feature set")
}

fn temp(tag: &str, i: usize) -> PathBuf {
    let p = std::env::temp_dir().join(format!(
        "topomap-bench-{tag}-{}-{i}.sqlite",
        std::process::id()
    ));
    for s in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{s}", p.display()));
    }
    p
}

fn edge(a: u32, b: u32) -> EdgeRecord {
    EdgeRecord {
        a,
        b,
        similarity: 0.3,
        tentative: 200,
        inliers: 120,
        outcome: Some(Outcome::Verified),
        pose: Some(RelativePose {
            rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), 0.3),
            translation: Unit::new_normalize(Vector3::new(0.2, 0.0, 1.0)),
        }),
        kind: EdgeKind::Pair,
    }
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

/// The store benchmarks on the stores `fresh` makes (each call a new, empty map).
fn store_group(c: &mut Criterion, group: &str, fresh: &mut dyn FnMut() -> Box<dyn MapStore>) {
    let f = features(1000, 7);
    let names: Vec<String> = (0..1000).map(|i| format!("{i:04}.png")).collect();
    let mut g = c.benchmark_group(group);
    g.sample_size(10);
    g.throughput(Throughput::Elements(100));
    g.bench_function("add_images_100_in_one_transaction", |b| {
        b.iter_batched(
            &mut *fresh,
            |mut store| {
                let imgs: Vec<NewImage<'_>> = names[..100].iter().map(|n| image(n, &f)).collect();
                store.add_images(&imgs).expect("add");
            },
            BatchSize::PerIteration,
        )
    });
    g.throughput(Throughput::Elements(1));
    let mut store = fresh();
    store.add_images(&[image("seed.png", &f)]).expect("first");
    let mut i = 0usize;
    let mut prev = 0u32;
    g.bench_function("add_image_with_link_one_transaction", |b| {
        b.iter(|| {
            i += 1;
            let link = EdgeRecord {
                b: NEW_NODE,
                ..edge(prev, prev + 1)
            };
            prev = store
                .add_image(&image(&format!("f{i}.png"), &f), &[link])
                .expect("add");
        })
    });
    drop(store);
    // The store's part of an online builder's added frame on a shared map: follow the frames
    // recorded since (none here), then the frame, its image and its link, checked against them.
    let mut store = fresh();
    let mut seq = 0u64;
    let mut prev: Option<u32> = None;
    g.bench_function("online_frame_followed_and_checked", |b| {
        b.iter(|| {
            let since = store.frames_from(seq).expect("frames_from");
            seq += since.len() as u64;
            let name = format!("g{seq}.png");
            let links: Vec<EdgeRecord> = prev
                .map(|p| EdgeRecord {
                    b: NEW_NODE,
                    ..edge(p, p + 1)
                })
                .into_iter()
                .collect();
            let parallax: Vec<(u32, u32, f64)> =
                prev.map(|p| (p, p + 1, 3.0)).into_iter().collect();
            let frame = topomap_map::NewFrame {
                name: &name,
                node: 0,
                camera: "cylindrical:f=163",
                width: 1024,
                height: 256,
                features: None,
                parallax: &parallax,
                track: "robot",
                expected_seq: Some(seq),
            };
            prev = Some(
                store
                    .add_frame(&frame, Some(&image(&name, &f)), &links)
                    .expect("add_frame"),
            );
            // The next sync reads this frame back, as the builder's does.
        })
    });
    drop(store);
    let edges: Vec<EdgeRecord> = (0..250u32)
        .flat_map(|a| (a + 1..a + 41).map(move |b| edge(a, b)))
        .collect();
    let mut store = fresh();
    let imgs: Vec<NewImage<'_>> = names[..290].iter().map(|n| image(n, &f)).collect();
    store.add_images(&imgs).expect("images");
    g.throughput(Throughput::Elements(edges.len() as u64));
    g.bench_function("put_edges_10000", |b| {
        b.iter(|| store.put_edges(black_box(&edges)).expect("edges"))
    });
    g.bench_function("edges_read_10000", |b| {
        b.iter(|| black_box(store.edges().expect("edges")).len())
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("features_read_one", |b| {
        b.iter(|| black_box(store.features(17).expect("features")).len())
    });
    g.finish();
}

fn store_benches(c: &mut Criterion) {
    // SQLite: new files in the temporary folder, removed at the end.
    let mut files = Vec::new();
    let mut k = 0;
    store_group(c, "store", &mut || {
        k += 1;
        let p = temp("store", k);
        files.push(p.clone());
        Box::new(SqliteStore::create(&p).expect("create"))
    });
    for q in files {
        for s in ["", "-wal", "-shm"] {
            let _ = std::fs::remove_file(format!("{}{s}", q.display()));
        }
    }
    // PostgreSQL: a throwaway server on a Unix socket with fsync on and asynchronous commit (a
    // commit survives a crash of the client, not a power loss: SQLite's WAL with
    // synchronous=NORMAL), new maps (schemas) in one database.
    match TempServer::start_with("bench", "-c synchronous_commit=off") {
        Ok(Some(server)) => {
            let mut k = 0;
            store_group(c, "store_postgres", &mut || {
                k += 1;
                Box::new(PostgresStore::create(&server.url(&format!("m{k}"))).expect("create"))
            });
        }
        Ok(None) => eprintln!("store_postgres skipped: {MISSING}"),
        Err(e) => eprintln!("store_postgres skipped: {e}"),
    }
}

fn map_benches(c: &mut Criterion) {
    let plan = FloorPlan::office();
    let world = World::new(&plan, &WorldParams::default()).expect("world");
    let camera = default_panorama().expect("camera");
    let poses: Vec<Pose2> = survey_poses(&plan, 1.0, 0.4, Some(3))
        .expect("survey")
        .into_iter()
        .map(|p| p.pose)
        .filter(|p| p.x < 12.0 && p.y > -0.5)
        .take(80)
        .collect();
    let render = |p: &Pose2| {
        world
            .render(p, &camera, &Scene::default(), &RenderParams::default())
            .expect("render")
            .image
    };
    let images = poses
        .iter()
        .enumerate()
        .map(|(i, p)| (format!("{i:03}.png"), render(p)))
        .collect();
    let config = BuildConfig {
        camera: "cylindrical:f=162.97466172610083".into(),
        seed: 1,
        ..BuildConfig::default()
    };
    let pipeline = Pipeline::new(&config).expect("pipeline");
    let quiet = Progress::new(true);
    let (extracted, _) = extract_gray(images, &config.camera, &pipeline, &quiet);
    let mut store = SqliteStore::in_memory().expect("store");
    build_batch(&mut store, extracted, &config, &quiet).expect("build");
    let map = Map::load(&store).expect("load");
    let query = pipeline
        .extractor
        .extract(&render(&Pose2::new(4.3, 1.2, 0.7)))
        .expect("sift");
    let mut g = c.benchmark_group("map");
    g.sample_size(10);
    g.bench_function(format!("localize_view_in_{}_images", map.len()), |b| {
        b.iter(|| {
            localize(
                &map,
                &query,
                map.cameras[0].as_dyn(),
                None,
                None,
                None,
                &LocalizeParams::default(),
            )
            .expect("localize")
            .node
        })
    });
    g.bench_function(format!("loo_cds_{}_images", map.len()), |b| {
        b.iter(|| {
            loo_cds(&map, None, &EvalParams::default(), &quiet)
                .expect("loo")
                .localized
        })
    });
    g.finish();
}

/// `topomap localize` on a 10 000-image map, from a file and from a server (see the crate docs).
fn localize_10k_benches(c: &mut Criterion) {
    const N: usize = 10_000;
    let config = BuildConfig {
        camera: "cylindrical:f=162.97466172610083".into(),
        seed: 1,
        ..BuildConfig::default()
    };
    let sets: Vec<FeatureSet> = (0..N).map(|i| features(200, 7_000 + i as u64)).collect();
    let names: Vec<String> = (0..N).map(|i| format!("{i:05}.png")).collect();
    let images: Vec<NewImage<'_>> = names.iter().zip(&sets).map(|(n, f)| image(n, f)).collect();
    let edges: Vec<EdgeRecord> = (0..N as u32 - 1).map(|i| edge(i, i + 1)).collect();
    let path = temp("localize10k", 0);
    {
        let mut store = SqliteStore::create(&path).expect("create");
        store
            .add_map(
                &images,
                &edges,
                &[(topomap_map::config::CONFIG_KEY, &config.to_json())],
            )
            .expect("add_map");
        let training: Vec<&FeatureSet> = sets.iter().take(200).collect();
        topomap_map::index::prepare_index(&config, &training, &mut store).expect("index");
        store.close().expect("close");
    }
    let query = &sets[N / 2];
    let run = |store: &dyn MapStore| {
        let map = Map::load(store).expect("load");
        localize(
            &map,
            query,
            map.cameras[0].as_dyn(),
            None,
            None,
            None,
            &LocalizeParams::default(),
        )
        .expect("localize")
        .node
    };
    let mut g = c.benchmark_group("localize_10k");
    g.sample_size(10);
    g.bench_function("sqlite", |b| {
        b.iter(|| run(&SqliteStore::open_snapshot(&path).expect("open")))
    });
    match TempServer::start_with("bench10k", "-c synchronous_commit=off") {
        Ok(Some(server)) => {
            let url = server.url("m10k");
            let from = SqliteStore::open_read_only(&path).expect("open");
            let mut to = PostgresStore::create(&url).expect("create");
            topomap_map::copy::copy_map(&from, &mut to).expect("copy");
            drop(to);
            assert_eq!(
                run(&PostgresStore::open_snapshot(&url).expect("open")),
                run(&from),
                "the server's map localizes as the file's"
            );
            g.bench_function("postgres", |b| {
                b.iter(|| run(&PostgresStore::open_snapshot(&url).expect("open")))
            });
        }
        Ok(None) => eprintln!("localize_10k postgres skipped: {MISSING}"),
        Err(e) => eprintln!("localize_10k postgres skipped: {e}"),
    }
    g.finish();
    for s in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{s}", path.display()));
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    store_benches(&mut c);
    map_benches(&mut c);
    localize_10k_benches(&mut c);
    c.final_summary();
}
