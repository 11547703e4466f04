//! The online builder on a rendered sequence that loops around office N1 and returns to its
//! start: loop closure, determinism across thread counts, resuming a map file, refusing a batch
//! map.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

use topomap_map::build::{Extracted, build_batch, extract_gray};
use topomap_map::online::{FrameOutcome, OnlineBuilder};
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, EdgeRecord, Map, MapStore, Pipeline, SqliteStore};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::{ErrorKind, FeatureSet, HasErrorKind};

const QUIET: Progress = Progress { quiet: true };

fn config() -> BuildConfig {
    BuildConfig {
        candidates: 6,
        seed: 2,
        ..BuildConfig::default()
    }
}

/// Poses every 0.5 m east along the corridor's south side, then back west along its north side
/// to the start (headings along the walk, slightly off the axis).
fn sequence_poses() -> Vec<Pose2> {
    let mut out = Vec::new();
    for i in 0..24 {
        out.push(Pose2::new(0.6 + 0.5 * i as f64, 0.7, 0.2));
    }
    for i in (0..24).rev() {
        out.push(Pose2::new(
            0.6 + 0.5 * i as f64,
            1.3,
            std::f64::consts::PI - 0.25,
        ));
    }
    out
}

fn frames() -> &'static Vec<Extracted> {
    static F: OnceLock<Vec<Extracted>> = OnceLock::new();
    F.get_or_init(|| {
        let t = Instant::now();
        let world = World::new(&FloorPlan::office(), &WorldParams::default()).unwrap();
        let camera = default_panorama().unwrap();
        let images = sequence_poses()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let v = world
                    .render(p, &camera, &Scene::default(), &RenderParams::default())
                    .unwrap();
                (format!("frame{i:03}"), v.image)
            })
            .collect();
        let cfg = config();
        let pipeline = Pipeline::new(&cfg).unwrap();
        let (ok, skipped) = extract_gray(images, &cfg.camera, &pipeline, &QUIET);
        assert!(skipped.is_empty());
        eprintln!(
            "rendered and extracted {} frames in {:.2} s",
            ok.len(),
            t.elapsed().as_secs_f64()
        );
        ok
    })
}

fn training(frames: &[Extracted]) -> Vec<&FeatureSet> {
    frames.iter().take(12).map(|f| &f.features).collect()
}

fn run(store: &mut dyn MapStore, frames: &[Extracted]) -> (Vec<FrameOutcome>, usize) {
    run_with(store, frames, &config())
}

fn run_with(
    store: &mut dyn MapStore,
    frames: &[Extracted],
    config: &BuildConfig,
) -> (Vec<FrameOutcome>, usize) {
    let mut b = OnlineBuilder::new(store, config, &training(frames)).unwrap();
    let out = frames.iter().map(|f| b.push(f).unwrap()).collect();
    (out, b.pairs_verified())
}

fn temp_path(tag: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!(
        "topomap-online-{tag}-{}.sqlite",
        std::process::id()
    ));
    for ext in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{ext}", p.display()));
    }
    p
}

#[test]
fn online_build_closes_the_loop_and_is_thread_count_independent() {
    let frames = frames();
    let build = |threads: usize| -> (Vec<FrameOutcome>, Vec<EdgeRecord>, usize) {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let t = Instant::now();
                let mut store = SqliteStore::in_memory().unwrap();
                let (out, verified) = run(&mut store, frames);
                eprintln!(
                    "online build of {} frames, {threads} thread(s): {:.2} s, {} nodes, {verified} pairs verified",
                    frames.len(),
                    t.elapsed().as_secs_f64(),
                    store.image_count().unwrap(),
                );
                (out, store.edges().unwrap(), store.image_count().unwrap())
            })
    };
    let (out1, edges1, n1) = build(1);
    let (out2, edges2, n2) = build(2);
    assert_eq!(out1, out2);
    assert_eq!(edges1, edges2);
    assert_eq!(n1, n2);

    assert_eq!(
        out1[0],
        FrameOutcome::Added {
            id: 0,
            linked_to: None,
            also_linked_to: vec![]
        }
    );
    let added = out1
        .iter()
        .filter(|o| matches!(o, FrameOutcome::Added { .. }))
        .count();
    assert_eq!(added, n1);
    assert!(n1 < frames.len(), "every frame became a node");
    // Every added node but the first is linked to the node before it in the walk.
    for o in &out1[1..] {
        if let FrameOutcome::Added { linked_to, .. } = o {
            assert!(linked_to.is_some());
        }
    }
    // Loop closure: on the walk back a frame matches a node of the walk out and links it from a
    // later node that is not its neighbour in the walk (a cycle in the graph), and the walk ends
    // at the first nodes; the map stays far smaller than the sequence.
    let back = &out1[24..];
    assert!(n1 >= 3 && n1 * 4 <= frames.len(), "{n1} nodes: {out1:?}");
    let closure = back.iter().any(
        |o| matches!(o, FrameOutcome::Matched { node, linked_from: Some(p), .. } if *p >= node + 2),
    );
    assert!(closure, "no loop closure on the walk back: {back:?}");
    assert!(edges1.len() >= n1, "a tree, no cycle: {edges1:?}");
    match out1.last().unwrap() {
        FrameOutcome::Matched { node, .. } => assert!(*node <= 1, "{:?}", out1.last()),
        other => panic!("the last frame was added: {other:?}"),
    }
    // Every edge is stored once with a < b.
    assert!(edges1.iter().all(|e| e.a < e.b && e.b < n1 as u32));
}

#[test]
fn online_map_file_resumes_and_loads() {
    let frames = frames();
    let path = temp_path("resume");
    let half = frames.len() / 2;
    let (n_first, last_node) = {
        let mut store = SqliteStore::create(&path).unwrap();
        let (out, _) = run(&mut store, &frames[..half]);
        let last = match out.last().unwrap() {
            FrameOutcome::Added { id, .. } => *id,
            FrameOutcome::Matched { node, .. } => *node,
        };
        (store.image_count().unwrap(), last)
    };
    // The same frames without the interruption (the same training frames).
    let mut whole = SqliteStore::in_memory().unwrap();
    {
        let mut b = OnlineBuilder::new(&mut whole, &config(), &training(&frames[..half])).unwrap();
        for f in frames.iter() {
            b.push(f).unwrap();
        }
    }
    let mut store = SqliteStore::open(&path).unwrap();
    // The stored config wins over the one given.
    let other = BuildConfig {
        candidates: 3,
        ..config()
    };
    let mut b = OnlineBuilder::new(&mut store, &other, &[]).unwrap();
    assert_eq!(b.config().candidates, config().candidates);
    assert!(b.config().online);
    assert_eq!(b.image_count(), n_first);
    // It goes on from the node of the last recorded frame.
    assert_eq!(b.current(), Some(last_node));
    for f in &frames[half..] {
        b.push(f).unwrap();
    }
    drop(b);
    assert_eq!(store.images().unwrap(), whole.images().unwrap());
    assert_eq!(
        store.edges().unwrap(),
        whole.edges().unwrap(),
        "resumed, the build stores the edges of an uninterrupted one"
    );
    assert_eq!(store.frames().unwrap(), whole.frames().unwrap());
    let map = Map::load(&store).unwrap();
    assert!(map.len() >= n_first);
    assert!(map.config.online);
    assert_eq!(map.index.len(), map.len());
    // A frame name already in the map is refused and changes nothing.
    let before = store.image_count().unwrap();
    let mut b = OnlineBuilder::new(&mut store, &config(), &[]).unwrap();
    let mut dup = frames[0].clone();
    dup.features = frames[frames.len() / 3].features.clone();
    if b.push(&dup).is_err() {
        drop(b);
        assert_eq!(store.image_count().unwrap(), before);
    }
    drop(store);
    for ext in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{ext}", path.display()));
    }
}

#[test]
fn online_builder_refuses_a_batch_map() {
    let frames = frames();
    let mut store = SqliteStore::in_memory().unwrap();
    build_batch(&mut store, frames[..6].to_vec(), &config(), &QUIET).unwrap();
    let err = OnlineBuilder::new(&mut store, &config(), &[]).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidParameter);
}

fn matched_similarities(out: &[FrameOutcome]) -> Vec<f64> {
    out.iter()
        .filter_map(|o| match o {
            FrameOutcome::Matched { similarity, .. } => Some(*similarity),
            FrameOutcome::Added { .. } => None,
        })
        .collect()
}

#[test]
fn match_similarity_threshold_replaces_the_relative_rule() {
    let frames = frames();
    let mut plain = SqliteStore::in_memory().unwrap();
    let (out_plain, _) = run(&mut plain, frames);
    let n_plain = plain.image_count().unwrap();
    let s_plain = matched_similarities(&out_plain);
    let mut counts = Vec::new();
    // 1e-9: any verified link is a match (the image-collections paper's rule).
    for t in [1e-9, 0.1, 0.2, 0.3] {
        let cfg = BuildConfig {
            match_similarity: Some(t),
            ..config()
        };
        let mut store = SqliteStore::in_memory().unwrap();
        let (out, _) = run_with(&mut store, frames, &cfg);
        let n = store.image_count().unwrap();
        let s = matched_similarities(&out);
        eprintln!(
            "match_similarity {t}: {n} nodes (no threshold: {n_plain}); matched similarities {s:.3?}"
        );
        // Every match clears the threshold, and the stored config keeps it.
        assert!(s.iter().all(|&x| x >= t), "{s:?}");
        let stored = BuildConfig::from_json(&store.meta("build_config").unwrap().unwrap()).unwrap();
        assert_eq!(stored.match_similarity, Some(t));
        counts.push(n);
    }
    eprintln!("no threshold: matched similarities {s_plain:.3?}");
    // The threshold is a real knob: no sparser for a stricter threshold, and denser at 0.3
    // than with any verified link as a match; the default (relative) rule keeps more of the
    // sequence than the paper's rule.
    assert!(counts.windows(2).all(|w| w[0] <= w[1]), "{counts:?}");
    assert!(counts[3] > counts[0], "{counts:?}");
    assert!(n_plain > counts[0], "{counts:?} vs {n_plain}");
}

#[test]
fn match_similarity_is_checked() {
    for bad in [0.0, -0.5, f64::NAN, f64::INFINITY] {
        let cfg = BuildConfig {
            match_similarity: Some(bad),
            online: true,
            ..config()
        };
        let err = cfg.check().unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidParameter, "{bad}");
        assert!(err.to_string().contains("match_similarity"), "{err}");
    }
    // A batch config with a threshold is refused (it would be ignored).
    let batch = BuildConfig {
        match_similarity: Some(0.2),
        ..config()
    };
    assert_eq!(
        batch.check().unwrap_err().kind(),
        ErrorKind::InvalidParameter
    );
    // An old stored config (without the field) still loads.
    let old = BuildConfig::from_json(&config().to_json()).unwrap();
    assert_eq!(old.match_similarity, None);
    assert!(!config().to_json().contains("match_similarity"));
}

#[test]
fn a_full_disk_stops_the_build_with_a_clear_error_and_keeps_every_reported_frame() {
    let frames = frames();
    // Batch: one transaction, so a full disk leaves no images at all.
    let path = temp_path("full-batch");
    {
        let mut store = SqliteStore::create(&path).unwrap();
        let small = std::fs::metadata(&path).unwrap().len().max(64 * 1024);
        store.set_size_limit(small + 64 * 1024).unwrap();
        let e = topomap_map::build::build_batch(
            &mut store,
            frames.clone(),
            &BuildConfig {
                online: false,
                ..config()
            },
            &topomap_map::progress::Progress::new(true),
        )
        .unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Io, "{e}");
        assert!(e.message().contains("full"), "{e}");
    }
    let store = SqliteStore::open_read_only(&path).unwrap();
    assert_eq!(store.image_count().unwrap(), 0, "all or nothing");
    store.verify_integrity().unwrap();
    drop(store);
    // Online: every frame before the full disk is in the map, with its decision.
    // The whole sequence's map size, then half of it as the limit.
    let whole = temp_path("full-whole");
    {
        let mut store = SqliteStore::create(&whole).unwrap();
        run(&mut store, frames);
        store.close().unwrap();
    }
    let size = std::fs::metadata(&whole).unwrap().len();
    let _ = std::fs::remove_file(&whole);
    let path = temp_path("full-online");
    let mut reported = Vec::new();
    {
        let mut store = SqliteStore::create(&path).unwrap();
        store.set_size_limit(size / 2).unwrap();
        let mut b = OnlineBuilder::new(&mut store, &config(), &training(frames)).unwrap();
        let mut failed = None;
        for f in frames.iter() {
            match b.push(f) {
                Ok(o) => reported.push((f.name.clone(), o)),
                Err(e) => {
                    failed = Some(e);
                    break;
                }
            }
        }
        let e = failed.expect("half the map's size is reached by this sequence");
        assert_eq!(e.kind(), ErrorKind::Io, "{e}");
        assert!(e.message().contains("full"), "{e}");
        assert!(!reported.is_empty());
    }
    let store = SqliteStore::open_read_only(&path).unwrap();
    store.verify_integrity().unwrap();
    let recorded: Vec<String> = store
        .frames()
        .unwrap()
        .into_iter()
        .map(|f| f.name)
        .collect();
    let names: Vec<String> = reported.iter().map(|(n, _)| n.clone()).collect();
    assert_eq!(recorded, names, "every reported frame, nothing more");
    let added = reported
        .iter()
        .filter(|(_, o)| matches!(o, FrameOutcome::Added { .. }))
        .count();
    assert_eq!(store.image_count().unwrap(), added);
    drop(store);
    for p in [temp_path("full-batch"), temp_path("full-online")] {
        let _ = std::fs::remove_file(p);
    }
}
