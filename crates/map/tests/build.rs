//! Batch building on rendered panoramas of the simulated office: extraction (with bad files),
//! the progress-ticking build against `build_appearance_graph_with`, the store round trip, and
//! the evaluations on the small map.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

use topomap_graph::build::{BuildParams, CandidatePairs, ImageInput, build_appearance_graph_with};
use topomap_map::build::{
    Extracted, build_batch, edge_records, extract_gray, extract_images, list_images,
};
use topomap_map::evaluate::{EvalParams, Truth, TruthPose, evaluate};
use topomap_map::index::{fill, prepare_index};
use topomap_map::map::cameras_of;
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, Map, MapStore, Pipeline, SqliteStore};
use topomap_sim::covis::{DEFAULT_CELL, PatchSet};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::survey::{SurveyPose, survey_poses};
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::{ErrorKind, FeatureSet, GrayImage, HasErrorKind};

const QUIET: Progress = Progress { quiet: true };

/// Survey poses of the west half of the corridor and office N1 (about 25).
fn poses() -> Vec<SurveyPose> {
    let plan = FloorPlan::office();
    survey_poses(&plan, 1.0, 0.4, Some(3))
        .unwrap()
        .into_iter()
        .filter(|p| (p.room == 0 && p.pose.x < 7.0) || (p.room == 1 && p.pose.y < 5.5))
        .collect()
}

struct Scene1 {
    poses: Vec<SurveyPose>,
    images: Vec<(String, GrayImage)>,
    extracted: Vec<Extracted>,
    /// The surface patches each panorama sees (the renderer's ground truth).
    patches: Vec<PatchSet>,
}

fn scene() -> &'static Scene1 {
    static S: OnceLock<Scene1> = OnceLock::new();
    S.get_or_init(|| {
        let t = Instant::now();
        let world = World::new(&FloorPlan::office(), &WorldParams::default()).unwrap();
        let camera = default_panorama().unwrap();
        let poses = poses();
        let truth = RenderParams {
            ground_truth: true,
            ..RenderParams::default()
        };
        let (images, patches): (Vec<(String, GrayImage)>, Vec<PatchSet>) = poses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let v = world
                    .render(&p.pose, &camera, &Scene::default(), &truth)
                    .unwrap();
                let patches = PatchSet::from_view(&v, DEFAULT_CELL, 2).unwrap();
                ((format!("pano{i:03}.png"), v.image), patches)
            })
            .unzip();
        let pipeline = Pipeline::new(&config()).unwrap();
        let (extracted, skipped) =
            extract_gray(images.clone(), &config().camera, &pipeline, &QUIET);
        assert!(skipped.is_empty(), "{skipped:?}");
        eprintln!(
            "rendered and extracted {} panoramas in {:.2} s",
            images.len(),
            t.elapsed().as_secs_f64()
        );
        Scene1 {
            poses,
            images,
            extracted,
            patches,
        }
    })
}

fn config() -> BuildConfig {
    BuildConfig {
        candidates: 8,
        seed: 11,
        ..BuildConfig::default()
    }
}

fn truth(s: &Scene1) -> Truth {
    let mut t = Truth::default();
    for (i, p) in s.poses.iter().enumerate() {
        t.images.insert(
            format!("pano{i:03}.png"),
            TruthPose {
                x: p.pose.x,
                y: p.pose.y,
                theta: p.pose.theta,
                room: Some(p.room.to_string()),
            },
        );
    }
    t
}

#[test]
fn batch_build_links_only_images_that_share_a_surface_and_the_store_round_trips() {
    let s = scene();
    let n = s.extracted.len();
    assert!((20..=40).contains(&n), "{n} panoramas");
    let mut store = SqliteStore::in_memory().unwrap();
    let t = Instant::now();
    let (summary, graph) = build_batch(&mut store, s.extracted.clone(), &config(), &QUIET).unwrap();
    eprintln!(
        "batch build of {n}: {:.2} s, {summary:?}",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(summary.images, n);
    assert!(summary.edges >= n, "only {} edges", summary.edges);
    assert!(summary.pairs_verified >= summary.edges);
    assert_eq!(summary.edges, graph.graph.edge_count());
    // Every link joins two panoramas that see a common surface patch (the renderer's truth;
    // links may be long where a corridor is seen end to end).
    for e in edge_records(&graph) {
        let (a, b) = (e.a as usize, e.b as usize);
        let (pa, pb) = (&s.poses[a].pose, &s.poses[b].pose);
        let d = (pa.x - pb.x).hypot(pa.y - pb.y);
        let shared = s.patches[a].shared(&s.patches[b], 1);
        assert!(
            shared > 0,
            "edge {a}–{b} ({d:.1} m) joins views that share no surface"
        );
    }

    let map = Map::load(&store).unwrap();
    assert_eq!(map.len(), n);
    assert_eq!(map.edges, edge_records(&graph));
    assert_eq!(map.config.sigma_global, graph.sigma_global);
    assert!(!map.config.online);
    assert_eq!(map.name(3), "pano003.png");
    assert_eq!(map.features[5], s.extracted[5].features);
    let g = map.similarity_graph();
    assert_eq!((g.node_count(), g.edge_count()), (n, summary.edges));
    assert!(map.posed_similarity_graph().edge_count() <= summary.edges);
    assert_eq!(map.index.len(), n);
    // The index answers like the build's: a stored image ranks itself first.
    assert_eq!(map.index.query(&map.features[7], 3).unwrap()[0].image, 7);

    // A second batch build into the same store is refused.
    let err = build_batch(&mut store, s.extracted.clone(), &config(), &QUIET).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidParameter);

    // Evaluations on the small map: sane numbers.
    let labels: Vec<u32> = s.poses.iter().map(|p| p.room as u32).collect();
    let truth = truth(s);
    let t = Instant::now();
    let ev = evaluate(
        &map,
        Some(&labels),
        Some(&truth),
        &EvalParams::default(),
        &QUIET,
    )
    .unwrap();
    eprintln!(
        "evaluate on {n}: {:.2} s, {ev:?}",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(ev.loo_cds.total, n);
    assert!(ev.loo_cds.localized * 10 >= n * 7, "{:?}", ev.loo_cds);
    let within = ev.loo_cds.correct_within_2m.unwrap();
    assert!(within * 10 >= ev.loo_cds.localized * 7, "{:?}", ev.loo_cds);
    let c = ev.loo_cluster.unwrap();
    assert!(c.total > 0 && c.correct * 10 >= c.total * 7, "{c:?}");
    let h = ev.headings.expect("posed edges");
    assert!(h.count > 5 && h.median < 0.1, "{h:?}");
    let et = ev.edges_truth.unwrap();
    assert_eq!(et.count, summary.edges);
    assert!(et.median_distance < 3.0, "{et:?}");
}

#[test]
fn progress_build_equals_build_appearance_graph_with() {
    let s = scene();
    let cfg = config();
    let mut store = SqliteStore::in_memory().unwrap();
    let (_, graph) = build_batch(&mut store, s.extracted.clone(), &cfg, &QUIET).unwrap();

    let pipeline = Pipeline::new(&cfg).unwrap();
    let mut scratch = SqliteStore::in_memory().unwrap();
    let feats: Vec<&FeatureSet> = s.extracted.iter().map(|e| &e.features).collect();
    let index = prepare_index(&cfg, &feats, &mut scratch).unwrap();
    let owned: Vec<FeatureSet> = s.extracted.iter().map(|e| e.features.clone()).collect();
    fill(&*index, &owned).unwrap();
    let map_images = store.images().unwrap();
    let cameras = cameras_of(&map_images).unwrap();
    let inputs: Vec<ImageInput<'_>> = owned
        .iter()
        .zip(&cameras)
        .map(|(f, c)| ImageInput::with_camera(f, c.as_dyn()))
        .collect();
    let reference = build_appearance_graph_with(
        &inputs,
        &CandidatePairs::Shortlist {
            index: &*index,
            k: cfg.candidates,
        },
        &*pipeline.matcher,
        &*pipeline.verifier,
        &*pipeline.similarity,
        &BuildParams {
            matching: cfg.match_params(),
            seed: cfg.seed,
            sigma_global: cfg.sigma_global,
            skip_hopeless: true,
        },
    )
    .unwrap();
    assert_eq!(graph.records, reference.records);
    assert_eq!(graph.sigma_global, reference.sigma_global);
    assert_eq!(edge_records(&graph), edge_records(&reference));
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("topomap-map-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn extract_images_skips_garbage_and_empty_files_and_goes_on() {
    let s = scene();
    let dir = temp_dir("extract");
    topomap_features::image_io::save_gray_png(&s.images[0].1, &dir.join("b_good.png")).unwrap();
    std::fs::write(dir.join("a_garbage.png"), b"this is not a png at all").unwrap();
    std::fs::write(dir.join("c_empty.jpg"), b"").unwrap();
    std::fs::write(dir.join("notes.txt"), b"not an image").unwrap();
    let paths = list_images(&dir).unwrap();
    let names: Vec<String> = paths
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["a_garbage.png", "b_good.png", "c_empty.jpg"]);
    let pipeline = Pipeline::new(&config()).unwrap();
    let (ok, skipped) = extract_images(&paths, &config().camera, &pipeline, &QUIET);
    assert_eq!(ok.len(), 1);
    assert_eq!(ok[0].name, "b_good.png");
    assert_eq!((ok[0].width, ok[0].height), (1024, 256));
    let skipped_names: Vec<&str> = skipped.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(skipped_names, ["a_garbage.png", "c_empty.jpg"]);
    assert!(skipped.iter().all(|s| !s.reason.is_empty()));
    std::fs::remove_dir_all(&dir).unwrap();

    let missing = dir.join("nope");
    let err = list_images(&missing).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::NotFound);
    assert!(err.to_string().contains("nope"), "{err}");
}

#[test]
fn map_without_config_is_reported_as_corrupt() {
    let store = SqliteStore::in_memory().unwrap();
    let err = Map::load(&store).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::CorruptData);
    assert!(err.to_string().contains("build config"), "{err}");
}

#[test]
fn every_index_builds_and_reloads_from_the_store() {
    let s = scene();
    let few: Vec<Extracted> = s.extracted[..12].to_vec();
    for index in ["vocabtree", "kdtree", "exhaustive"] {
        let cfg = BuildConfig {
            index: index.into(),
            candidates: 4,
            ..config()
        };
        let mut store = SqliteStore::in_memory().unwrap();
        let (summary, _) = build_batch(&mut store, few.clone(), &cfg, &QUIET).unwrap();
        assert!(summary.edges > 0, "{index}: no edge");
        let map = Map::load(&store).unwrap();
        assert!(!map.index.name().is_empty());
        assert_eq!(map.index.len(), 12, "{index}");
        let top = map.index.query(&map.features[6], 2).unwrap();
        assert_eq!(top[0].image, 6, "{index}");
        let others = map.index.query_excluding(&map.features[6], 3, 6).unwrap();
        assert!(
            !others.is_empty() && others.iter().all(|c| c.image != 6),
            "{index}"
        );
        // The reloaded index ranks like the one the build used (same training state).
        let mut again = SqliteStore::in_memory().unwrap();
        let feats: Vec<&FeatureSet> = few.iter().map(|e| &e.features).collect();
        let fresh = prepare_index(&cfg, &feats, &mut again).unwrap();
        fill(&*fresh, &map.features).unwrap();
        assert_eq!(
            fresh.query(&map.features[3], 5).unwrap(),
            map.index.query(&map.features[3], 5).unwrap(),
            "{index}"
        );
    }
    // A vocabulary-tree map whose vocabulary blob is gone is corrupt, not silently retrained.
    let cfg = config();
    let owned: Vec<FeatureSet> = few.iter().map(|e| e.features.clone()).collect();
    let empty = SqliteStore::in_memory().unwrap();
    let err = topomap_map::index::load_index(&cfg, &owned, &empty)
        .err()
        .unwrap();
    assert_eq!(err.kind(), ErrorKind::CorruptData);
}
