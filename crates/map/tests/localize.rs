//! Global localization on a small map of rendered panoramas: held-out views, a reduced (CDS)
//! map, the place vote, and the leave-one-out evaluation.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::OnceLock;
use std::time::Instant;

use topomap_graph::registry::reducer_by_name;
use topomap_map::build::{Extracted, build_batch, extract_gray};
use topomap_map::evaluate::{EvalParams, loo_cds};
use topomap_map::localize::{LocalizeParams, localize};
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, Map, Pipeline, SqliteStore};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::survey::{SurveyPose, survey_poses};
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::{ErrorKind, FeatureExtractor, FeatureSet, HasErrorKind};

const QUIET: Progress = Progress { quiet: true };

struct Fixture {
    world: World,
    poses: Vec<SurveyPose>,
    map: Map,
}

fn config() -> BuildConfig {
    BuildConfig {
        candidates: 8,
        seed: 4,
        ..BuildConfig::default()
    }
}

/// The west half of the corridor and the south half of office N1 (about 33 panoramas).
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let plan = FloorPlan::office();
        let world = World::new(&plan, &WorldParams::default()).unwrap();
        let camera = default_panorama().unwrap();
        let poses: Vec<SurveyPose> = survey_poses(&plan, 1.0, 0.4, Some(9))
            .unwrap()
            .into_iter()
            .filter(|p| (p.room == 0 && p.pose.x < 7.0) || (p.room == 1 && p.pose.y < 4.5))
            .collect();
        let images = poses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let v = world
                    .render(
                        &p.pose,
                        &camera,
                        &Scene::default(),
                        &RenderParams::default(),
                    )
                    .unwrap();
                (format!("n{i:02}"), v.image)
            })
            .collect();
        let cfg = config();
        let pipeline = Pipeline::new(&cfg).unwrap();
        let (extracted, skipped): (Vec<Extracted>, _) =
            extract_gray(images, &cfg.camera, &pipeline, &QUIET);
        assert!(skipped.is_empty());
        let mut store = SqliteStore::in_memory().unwrap();
        build_batch(&mut store, extracted, &cfg, &QUIET).unwrap();
        let map = Map::load(&store).unwrap();
        Fixture { world, poses, map }
    })
}

fn view(f: &Fixture, pose: Pose2) -> FeatureSet {
    let camera = default_panorama().unwrap();
    let v = f
        .world
        .render(&pose, &camera, &Scene::default(), &RenderParams::default())
        .unwrap();
    f.map.pipeline.extractor.extract(&v.image).unwrap()
}

fn distance(f: &Fixture, node: u32, p: &Pose2) -> f64 {
    let q = &f.poses[node as usize].pose;
    (q.x - p.x).hypot(q.y - p.y)
}

#[test]
fn held_out_views_localize_at_a_nearby_node() {
    let f = fixture();
    assert!((20..=40).contains(&f.map.len()), "{} nodes", f.map.len());
    let camera = f.map.camera(0).unwrap();
    let labels: Vec<u32> = f.poses.iter().map(|p| p.room as u32).collect();
    for pose in [
        Pose2::new(2.9, 1.1, 0.7),
        Pose2::new(5.3, 0.9, -2.0),
        Pose2::new(3.4, 3.1, 1.9),
    ] {
        let features = view(f, pose);
        let found = localize(
            &f.map,
            &features,
            camera,
            None,
            None,
            Some(&labels),
            &LocalizeParams::default(),
        )
        .unwrap();
        let node = found.node.expect("localized");
        let d = distance(f, node, &pose);
        assert!(
            d < 1.5,
            "view at {pose:?} localized at node {node}, {d:.2} m away"
        );
        assert!(found.similarity > 0.0 && found.inliers > 0);
        let room = FloorPlan::office().room_at([pose.x, pose.y]).unwrap() as u32;
        assert_eq!(found.cluster, Some(room));
        // Best first, ties to the lower id.
        for w in found.candidates.windows(2) {
            assert!(
                w[0].similarity > w[1].similarity
                    || (w[0].similarity == w[1].similarity && w[0].node < w[1].node)
            );
        }
        assert_eq!(found.candidates[0].node, node);
    }
}

#[test]
fn reduced_localization_uses_only_kept_nodes_and_exclude_is_honoured() {
    let f = fixture();
    let g = f.map.similarity_graph();
    let kept: Vec<u32> = reducer_by_name("greedy-pruned")
        .unwrap()
        .reduce(&g)
        .unwrap()
        .into_iter()
        .map(|v| g[v])
        .collect();
    assert!(!kept.is_empty() && kept.len() < f.map.len(), "{kept:?}");
    let camera = f.map.camera(0).unwrap();
    let pose = Pose2::new(1.7, 1.2, 0.3);
    let features = view(f, pose);
    let found = localize(
        &f.map,
        &features,
        camera,
        Some(&kept),
        None,
        None,
        &LocalizeParams::default(),
    )
    .unwrap();
    let node = found.node.expect("localized in the reduced map");
    assert!(kept.contains(&node));
    assert!(found.candidates.iter().all(|c| kept.contains(&c.node)));
    assert!(distance(f, node, &pose) < 2.5);

    // A stored image, excluded, localizes elsewhere.
    let own = &f.map.features[4];
    let found = localize(
        &f.map,
        own,
        camera,
        None,
        Some(4),
        None,
        &LocalizeParams::default(),
    )
    .unwrap();
    assert!(found.node.is_some_and(|n| n != 4));
    assert!(found.candidates.iter().all(|c| c.node != 4));

    // Bad labels are refused.
    let err = localize(
        &f.map,
        own,
        camera,
        None,
        None,
        Some(&[0, 1]),
        &LocalizeParams::default(),
    )
    .unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidParameter);
}

#[test]
fn loo_cds_localizes_most_left_out_images_and_is_thread_count_independent() {
    let f = fixture();
    let params = EvalParams::default();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let t = Instant::now();
                let r = loo_cds(&f.map, None, &params, &QUIET).unwrap();
                eprintln!(
                    "LOO CDS on {} nodes, {threads} thread(s): {:.3} s",
                    f.map.len(),
                    t.elapsed().as_secs_f64()
                );
                r
            })
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one, two);
    assert_eq!(one.total, f.map.len());
    assert!(one.localized * 10 >= one.total * 8, "{one:?}");
    assert_eq!(one.localized + one.failures.len(), one.total);
}
