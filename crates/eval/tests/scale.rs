//! Moderate-size scale test: the whole mapping pipeline on landmark observations of the office,
//! checked against the ground truth of the simulation.
//!
//! 1 500 panoramas along a robot tour of `FloorPlan::office()` (`tour_poses`, 0.15 m apart,
//! through the doors) → a vocabulary tree trained on a quarter of them → top-8 shortlist per
//! image → ratio-test matching (exact brute force) and the planar-motion verifier on bearings →
//! inlier-ratio similarity (the navigation paper's measure) → appearance graph, greedy CDS, normalized cut, hierarchical planner. The ground truth: which
//! landmarks every observation saw, the room of every pose and the true relative poses.
//! The 10⁵-image version is `crates/eval/src/bin/scale_landmarks.rs`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test fixtures fail loudly

use std::collections::HashSet;
use std::sync::{Arc, OnceLock};

use petgraph::graph::{NodeIndex, UnGraph};
use petgraph::visit::EdgeRef;
use topomap_brute::BruteForce;
use topomap_geometry::camera::{Cylindrical, CylindricalParams};
use topomap_graph::build::{
    AppearanceGraph, BuildParams, CandidatePairs, ImageInput, build_appearance_graph_with,
    fill_index,
};
use topomap_graph::cds::{greedy_cds, is_connected_dominating_set};
use topomap_graph::cluster::NormalizedCut;
use topomap_graph::cluster::adjusted_rand_index;
use topomap_graph::hier::{HierParams, HierarchicalPlanner};
use topomap_graph::similarity::{Appearance, InlierRatio};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::landmarks::{
    LandmarkParams, LandmarkScene, Observation, ObserveParams, tour_poses,
};
use topomap_sim::pose::{Pose2, wrap_angle};
use topomap_traits::{ClusterCount, Clusterer, Sift};
use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};

const N: usize = 1500;
const HEIGHT: f64 = 1.2;
const SHORTLIST: usize = 8;
/// Room indices of `FloorPlan::office()` that share a poster set.
const N1: usize = 1;
const S3: usize = 6;

struct Fixture {
    plan: FloorPlan,
    poses: Vec<Pose2>,
    rooms: Vec<usize>,
    obs: Vec<Observation>,
    graph: AppearanceGraph,
    /// Evaluated N1–S3 pairs (all scored geometrically and appearance-only).
    alias_geometric: AppearanceGraph,
    alias_appearance: AppearanceGraph,
}

fn observe_params() -> ObserveParams {
    ObserveParams {
        max_features: 250,
        ..Default::default()
    }
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let plan = FloorPlan::office();
        let scene = LandmarkScene::generate(&plan, &LandmarkParams::default(), 11).unwrap();
        let camera = Cylindrical::new(CylindricalParams::default()).unwrap();
        let poses = tour_poses(&plan, N, 0.15, 0.25, 5).unwrap();
        let rooms: Vec<usize> = poses
            .iter()
            .map(|p| plan.room_at(p.position()).unwrap())
            .collect();
        let params = observe_params();
        let obs: Vec<Observation> = poses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                scene
                    .observe(p, &camera, HEIGHT, &params, 1000 + i as u64)
                    .unwrap()
            })
            .collect();
        // Vocabulary on every 4th image: 8^4 = 4096 words.
        let train: Vec<&[Sift]> = obs
            .iter()
            .step_by(4)
            .map(|o| o.features.descriptors())
            .collect();
        let vp = VocabParams {
            branching: 8,
            depth: 4,
            seed: 3,
            ..Default::default()
        };
        let vocab = Arc::new(Vocabulary::train(&train, &vp, &mut |_| {}).unwrap());
        let index = VocabTreeIndex::new(vocab, IndexParams::default());
        let images: Vec<ImageInput<'_>> = obs
            .iter()
            .map(|o| ImageInput::with_camera(&o.features, &camera))
            .collect();
        fill_index(&index, &images).unwrap();
        let verifier = topomap_robust::verifier::planar();
        let matcher = BruteForce::default();
        let graph = build_appearance_graph_with(
            &images,
            &CandidatePairs::Shortlist {
                index: &index,
                k: SHORTLIST,
            },
            &matcher,
            &verifier,
            &InlierRatio::default(),
            &BuildParams::default(),
        )
        .unwrap();
        // The aliasing pairs, evaluated whether or not the shortlist proposed them: every
        // N1 pose against S3 poses, fully verified so both measures can be compared.
        let n1: Vec<usize> = (0..N).filter(|&i| rooms[i] == N1).collect();
        let s3: Vec<usize> = (0..N).filter(|&i| rooms[i] == S3).collect();
        let alias_pairs: Vec<(usize, usize)> = n1
            .iter()
            .take(60)
            .flat_map(|&i| s3.iter().take(5).map(move |&j| (i, j)))
            .collect();
        let full = BuildParams {
            skip_hopeless: false,
            ..Default::default()
        };
        let alias_geometric = build_appearance_graph_with(
            &images,
            &CandidatePairs::Given(&alias_pairs),
            &matcher,
            &verifier,
            &InlierRatio::default(),
            &full,
        )
        .unwrap();
        let alias_appearance = alias_geometric
            .rescore(&Appearance::default(), None)
            .unwrap();
        drop(images);
        Fixture {
            plan,
            poses,
            rooms,
            obs,
            graph,
            alias_geometric,
            alias_appearance,
        }
    })
}

fn shared_landmarks(a: &Observation, b: &Observation) -> usize {
    let set: HashSet<u32> = a.landmarks.iter().copied().collect();
    b.landmarks.iter().filter(|l| set.contains(l)).count()
}

fn room_pair(f: &Fixture, a: usize, b: usize) -> (usize, usize) {
    let (x, y) = (f.rooms[a], f.rooms[b]);
    (x.min(y), x.max(y))
}

#[test]
fn every_edge_joins_poses_that_share_landmarks_and_its_inliers_are_true_matches() {
    let f = fixture();
    let g = &f.graph.graph;
    assert!(g.edge_count() > 3 * N, "{} edges", g.edge_count());
    let (mut inliers, mut correct) = (0usize, 0usize);
    for e in g.edge_references() {
        let (a, b) = (e.source().index(), e.target().index());
        let shared = shared_landmarks(&f.obs[a], &f.obs[b]);
        assert!(
            shared >= e.weight().inliers as usize / 2,
            "edge {a}–{b} (rooms {:?}): {} inliers, {shared} shared landmarks",
            room_pair(f, a, b),
            e.weight().inliers
        );
        let rec = &f.graph.records[e.weight().record];
        for (qa, qb) in rec.inlier_matches() {
            inliers += 1;
            correct +=
                usize::from(f.obs[a].landmarks[qa as usize] == f.obs[b].landmarks[qb as usize]);
        }
    }
    let rate = correct as f64 / inliers as f64;
    println!(
        "{} edges, {inliers} inliers, {:.4} correct",
        g.edge_count(),
        rate
    );
    assert!(
        rate > 0.98,
        "only {rate} of the inliers match the same landmark"
    );
}

#[test]
fn aliased_rooms_are_not_shortlisted_and_a_20_percent_inlier_ratio_rejects_them_when_forced() {
    let f = fixture();
    let across = f
        .graph
        .graph
        .edge_references()
        .filter(|e| room_pair(f, e.source().index(), e.target().index()) == (N1, S3))
        .count();
    assert_eq!(across, 0, "the shortlist graph links N1 and S3");
    let pairs = f.alias_geometric.records.len();
    let appearance = f.alias_appearance.graph.edge_count();
    let geometric = f.alias_geometric.graph.edge_count();
    let max_tentative = f
        .alias_geometric
        .records
        .iter()
        .map(|r| r.matches.len())
        .max()
        .unwrap();
    let ratio = |g: &AppearanceGraph| {
        let mut r: Vec<f64> = g
            .records
            .iter()
            .map(|r| r.n_inliers() as f64 / r.features_a.min(r.features_b) as f64)
            .collect();
        r.sort_by(f64::total_cmp);
        r
    };
    let (ra, rt) = (ratio(&f.alias_geometric), ratio(&f.graph));
    println!(
        "inlier ratio: aliasing pairs median {:.3} max {:.3}; shortlist pairs p1 {:.3} p5 {:.3} median {:.3}",
        ra[ra.len() / 2],
        ra[ra.len() - 1],
        rt[rt.len() / 100],
        rt[rt.len() / 20],
        rt[rt.len() / 2]
    );
    println!(
        "N1–S3: {pairs} pairs; appearance-only links {appearance}, planar + inlier ratio {geometric}; \
         most tentative matches {max_tentative}"
    );
    assert!(pairs >= 200);
    assert!(
        appearance * 2 > pairs,
        "the shared posters should fool appearance-only matching ({appearance}/{pairs})"
    );
    // Measured: the planar epipolar constraint alone does not remove the aliasing at the paper's
    // 5 % — one shared poster is a planar patch seen from two places, which some planar motion
    // explains (about half the pairs keep ~5–11 % inliers). Every aliasing pair stays far below
    // the true overlaps, so a 20 % inlier ratio removes all of them and keeps the true edges.
    assert!(geometric < appearance, "verification removes some aliasing");
    assert!(ra[ra.len() - 1] < 0.2 && rt[rt.len() / 100] > 0.2);
    let strict = InlierRatio { threshold: 0.2 };
    let alias_strict = f.alias_geometric.rescore(&strict, None).unwrap();
    assert_eq!(alias_strict.graph.edge_count(), 0);
    let kept = f.graph.rescore(&strict, None).unwrap().graph.edge_count();
    println!(
        "inlier ratio > 0.2: 0 aliasing links, {kept} of {} shortlist edges kept",
        f.graph.graph.edge_count()
    );
    assert!(kept * 100 > f.graph.graph.edge_count() * 98);
}

#[test]
fn edge_yaw_agrees_with_the_true_relative_heading() {
    let f = fixture();
    let mut err: Vec<f64> = f
        .graph
        .graph
        .edge_references()
        .filter_map(|e| {
            let (a, b) = (e.source().index(), e.target().index());
            let est = e.weight().pose()?.ground_yaw();
            let truth = f.poses[a].relative_pose_to(&f.poses[b])?.ground_yaw();
            Some(wrap_angle(est - truth).abs().to_degrees())
        })
        .collect();
    assert!(
        err.len() * 10 > f.graph.graph.edge_count() * 9,
        "edges without a pose"
    );
    err.sort_by(f64::total_cmp);
    let median = err[err.len() / 2];
    let p95 = err[err.len() * 95 / 100];
    println!(
        "yaw error: median {median:.3}°, p95 {p95:.3}°, max {:.3}°",
        err[err.len() - 1]
    );
    assert!(median < 0.5 && p95 < 2.0, "median {median}°, p95 {p95}°");
}

/// Union–find over the edges whose two ends are both in `room`.
fn components_in_room(f: &Fixture, room: usize) -> usize {
    let mut parent: Vec<usize> = (0..N).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for e in f.graph.graph.edge_references() {
        let (a, b) = (e.source().index(), e.target().index());
        if f.rooms[a] == room && f.rooms[b] == room {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            parent[ra] = rb;
        }
    }
    let roots: HashSet<usize> = (0..N)
        .filter(|&i| f.rooms[i] == room)
        .map(|i| find(&mut parent, i))
        .collect();
    roots.len()
}

#[test]
fn the_graph_is_connected_within_every_room_and_a_greedy_cds_is_valid() {
    let f = fixture();
    for room in 0..f.plan.rooms.len() {
        assert_eq!(
            components_in_room(f, room),
            1,
            "room {} falls apart",
            f.plan.rooms[room].name
        );
    }
    let g = f.graph.similarity_graph();
    let cds = greedy_cds(&g).unwrap();
    assert!(is_connected_dominating_set(&g, &cds));
    assert!(cds.len() < N / 5, "CDS of {} nodes", cds.len());
    println!("greedy CDS: {} of {N} nodes", cds.len());
}

#[test]
fn normalized_cut_places_agree_with_the_rooms() {
    let f = fixture();
    let g: UnGraph<u32, f64> = f.graph.similarity_graph();
    let k = f.plan.rooms.len();
    // Recursive two-way cuts: the k-way variant splits the long, densely visited corridor and
    // merges a sparsely visited office into it instead (ARI ≈ 0.5, printed below).
    let c = NormalizedCut::recursive()
        .cluster(&g, ClusterCount::Fixed(k), 9)
        .unwrap();
    let truth: Vec<u32> = f.rooms.iter().map(|&r| r as u32).collect();
    let mut table = vec![vec![0usize; c.k]; k];
    for (i, &l) in c.labels.iter().enumerate() {
        table[f.rooms[i]][l as usize] += 1;
    }
    // Most disagreements are tour poses just inside an office door, grouped with the corridor.
    println!("rooms × clusters: {table:?}");
    let kway = NormalizedCut::kway()
        .cluster(&g, ClusterCount::Fixed(k), 9)
        .unwrap();
    println!(
        "k-way ARI {:.3}",
        adjusted_rand_index(&kway.labels, &truth).unwrap()
    );
    let ari = adjusted_rand_index(&c.labels, &truth).unwrap();
    println!("normalized cut, k = {k}: ARI {ari:.3} against the rooms");
    assert!(ari > 0.8, "ARI {ari}");
}

#[test]
fn the_hierarchical_planner_routes_between_the_aliased_rooms_through_the_corridor() {
    let f = fixture();
    let g = f.graph.similarity_graph();
    let planner =
        HierarchicalPlanner::build_with_regions(&g, |s: &f64| *s, HierParams::default()).unwrap();
    let start = (0..N).find(|&i| f.rooms[i] == N1).unwrap();
    let goal = (0..N).find(|&i| f.rooms[i] == S3).unwrap();
    let route = planner.plan(start, goal).unwrap().expect("a route");
    assert_eq!(route.nodes.first(), Some(&start));
    assert_eq!(route.nodes.last(), Some(&goal));
    let visited: HashSet<usize> = route.nodes.iter().map(|&v| f.rooms[v]).collect();
    assert!(visited.contains(&0), "the route must pass the corridor");
    for w in route.nodes.windows(2) {
        assert!(
            g.find_edge(NodeIndex::new(w[0]), NodeIndex::new(w[1]))
                .is_some(),
            "route leaves the graph"
        );
    }
}
