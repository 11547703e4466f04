//! The appearance-graph builder on a synthetic corridor with known overlaps, and on real images
//! (TUM fr3 frames with mocap poses, the Oxford boat sequence) when `../shared/data` is present.

#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)] // test fixtures fail loudly

use std::path::PathBuf;

use petgraph::graph::NodeIndex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_brute::{BruteForce, ExhaustiveIndex};
use topomap_conformance::corridor::{HEIGHT, STEP, WIDTH, corridor, kp, shared};
use topomap_graph::build::{
    AppearanceGraph, BuildParams, CandidatePairs, ImageInput, build_appearance_graph,
    build_appearance_graph_with, candidate_pairs, fill_index, invert_pose, pair_seed,
};
use topomap_graph::similarity::{Appearance, Binary, InlierCount, InlierRatio};
use topomap_traits::{ErrorKind, FeatureSet, HasErrorKind, ImageIndex, Keypoint, Sift, Verifier};

fn edges(g: &AppearanceGraph) -> Vec<(usize, usize)> {
    let mut e: Vec<(usize, usize)> = g
        .graph
        .edge_indices()
        .filter_map(|e| g.graph.edge_endpoints(e))
        .map(|(a, b)| (a.index().min(b.index()), a.index().max(b.index())))
        .collect();
    e.sort_unstable();
    e
}

/// The graph of `images` over all pairs with brute-force matching and default parameters.
fn all_pairs(
    images: &[ImageInput<'_>],
    verifier: &dyn Verifier,
    similarity: &dyn topomap_traits::Similarity,
) -> topomap_traits::Result<AppearanceGraph> {
    build_appearance_graph(
        images,
        &BruteForce::default(),
        verifier,
        similarity,
        &BuildParams::default(),
    )
}

fn homography() -> Box<dyn Verifier> {
    topomap_robust::verifier_by_name("homography").expect("verifier")
}

#[test]
fn corridor_edges_are_exactly_the_overlapping_pairs() {
    let (sets, seen) = corridor(12, 1);
    let images: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let g = all_pairs(&images, &*homography(), &InlierCount::default()).expect("graph");
    assert_eq!(g.records.len(), 12 * 11 / 2);
    let mut expected = Vec::new();
    for i in 0..12 {
        for j in i + 1..12 {
            if shared(&seen, i, j) >= 40 {
                expected.push((i, j));
            }
            if shared(&seen, i, j) == 0 {
                assert!(
                    g.graph
                        .find_edge(NodeIndex::new(i), NodeIndex::new(j))
                        .is_none(),
                    "edge between non-overlapping images {i} and {j}"
                );
            }
        }
    }
    let found = edges(&g);
    for e in &expected {
        assert!(found.contains(e), "missing edge {e:?}; found {found:?}");
    }
    // Every edge's inliers are (nearly) the shared landmarks, and its model is the 150 px shift.
    for e in g.graph.edge_references_sorted() {
        let (i, j, w) = e;
        let s = shared(&seen, i, j) as f64;
        assert!(
            (w.inliers as f64) >= 0.9 * s && (w.inliers as f64) <= s + 3.0,
            "pair ({i}, {j}): {} inliers, {s} shared",
            w.inliers
        );
        // The model moves the centre of the overlap by the 150 px-per-view shift (a fit on a
        // narrow overlap may trade a little scale for translation, so test where the data are).
        let h = w.model.as_ref().expect("model").matrix;
        let shift = STEP * (j - i) as f64;
        let centre = nalgebra::Vector3::new(shift + (WIDTH - shift) / 2.0, HEIGHT / 2.0, 1.0);
        let m = h * centre;
        let (mx, my) = (m.x / m.z, m.y / m.z);
        assert!(
            (mx - (centre.x - shift)).abs() < 2.0 && (my - centre.y).abs() < 2.0,
            "pair ({i}, {j}): overlap centre maps to ({mx}, {my}), H = {h}"
        );
        assert_eq!(w.similarity, w.inliers as f64);
    }
}

/// Sorted `(a, b, weight)` triples of the edges.
trait SortedEdges {
    fn edge_references_sorted(&self) -> Vec<(usize, usize, &topomap_graph::build::PairEdge)>;
}

impl SortedEdges for petgraph::graph::UnGraph<u32, topomap_graph::build::PairEdge> {
    fn edge_references_sorted(&self) -> Vec<(usize, usize, &topomap_graph::build::PairEdge)> {
        use petgraph::visit::EdgeRef;
        let mut v: Vec<_> = self
            .edge_references()
            .map(|e| {
                let (a, b) = (e.source().index(), e.target().index());
                (a.min(b), a.max(b), e.weight())
            })
            .collect();
        v.sort_by_key(|e| (e.0, e.1));
        v
    }
}

#[test]
fn result_does_not_depend_on_thread_count_or_candidate_order() {
    let (sets, _) = corridor(8, 2);
    let images: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let build = |threads: usize, pairs: &[(usize, usize)]| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| {
                build_appearance_graph_with(
                    &images,
                    &CandidatePairs::Given(pairs),
                    &BruteForce::default(),
                    &*homography(),
                    &Binary,
                    &BuildParams {
                        seed: 7,
                        ..BuildParams::default()
                    },
                )
                .expect("graph")
            })
    };
    let mut forward = Vec::new();
    for i in 0..8 {
        for j in i + 1..8 {
            forward.push((i, j));
        }
    }
    let backward: Vec<(usize, usize)> = forward.iter().rev().map(|&(i, j)| (j, i)).collect();
    let one = build(1, &forward);
    let two = build(2, &backward);
    assert_eq!(one.records, two.records);
    assert_eq!(one.sigma_global, two.sigma_global);
    assert_eq!(edges(&one), edges(&two));
    assert!(one.graph.edge_count() > 0);
}

#[test]
fn shortlist_of_the_whole_collection_equals_all_pairs_and_short_lists_give_a_subset() {
    let (sets, seen) = corridor(10, 3);
    let images: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let index = ExhaustiveIndex::<Sift>::new();
    fill_index(&index, &images).expect("fill");
    let run = |c: &CandidatePairs<'_>| {
        build_appearance_graph_with(
            &images,
            c,
            &BruteForce::default(),
            &*homography(),
            &InlierCount::default(),
            &BuildParams::default(),
        )
        .expect("graph")
    };
    let all = run(&CandidatePairs::All);
    let full = run(&CandidatePairs::Shortlist {
        index: &index,
        k: 9,
    });
    // The index leaves out pairs without a single shared match; every shortlisted pair is evaluated
    // exactly as with all pairs, and the edges are the same.
    assert!(full.records.len() < all.records.len());
    for r in &full.records {
        assert_eq!(Some(r), all.record(r.a as usize, r.b as usize));
    }
    assert_eq!(edges(&all), edges(&full));
    // k = 2: each image shortlists its two best neighbours (the adjacent views overlap most), so
    // every adjacent pair is still a candidate and an edge.
    let short = run(&CandidatePairs::Shortlist {
        index: &index,
        k: 2,
    });
    assert!(short.records.len() < all.records.len());
    let short_edges = edges(&short);
    for e in &short_edges {
        assert!(edges(&all).contains(e));
    }
    for i in 0..9 {
        assert!(shared(&seen, i, i + 1) > 100);
        assert!(short_edges.contains(&(i, i + 1)), "adjacent pair {i} lost");
    }
}

#[test]
fn binary_similarity_uses_the_collection_sigma_and_rescoring_keeps_the_records() {
    let (sets, _) = corridor(8, 4);
    let images: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let g = all_pairs(&images, &*homography(), &Binary).expect("graph");
    // Keypoint noise is 0.5 px per coordinate in both images; the transfer residual of an inlier
    // is then about 1 px, and its MAD scale lies well inside (0.2, 2) px.
    let sigma = g.sigma_global.expect("sigma_global");
    assert!((0.2..2.0).contains(&sigma), "sigma_global {sigma}");
    assert!(g.graph.edge_weights().all(|e| e.similarity == 1.0));
    // A fixed, tiny σ_global leaves (almost) no match within 2.5 σ: no edge.
    let tight = g.rescore(&Binary, Some(1e-6)).expect("rescore");
    assert_eq!(tight.graph.edge_count(), 0);
    assert_eq!(tight.records, g.records);
    let ratio = g.rescore(&InlierRatio::default(), None).expect("rescore");
    assert!(ratio.sigma_global.is_none());
    assert_eq!(edges(&ratio), edges(&g));
    let weights = ratio.similarity_graph();
    assert!(weights.edge_weights().all(|&s| s > 0.05 && s <= 1.0));
}

#[test]
fn appearance_only_links_aliased_images_that_geometry_rejects() {
    // Image 2 re-uses image 0's descriptors at shuffled positions (a repeated texture elsewhere in
    // the building): appearance says "same place", the homography check does not.
    let (mut sets, _) = corridor(2, 5);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let aliased: Vec<Keypoint> = sets[0]
        .keypoints()
        .iter()
        .map(|_| kp(rng.random::<f64>() * WIDTH, rng.random::<f64>() * HEIGHT))
        .collect();
    sets.push(FeatureSet::new(aliased, sets[0].descriptors().to_vec()).expect("set"));
    let images: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let g = all_pairs(&images, &*homography(), &InlierCount::default()).expect("graph");
    assert!(g.graph.find_edge(0.into(), 2.into()).is_none());
    assert!(g.graph.find_edge(0.into(), 1.into()).is_some());
    let a = g.rescore(&Appearance::default(), None).expect("rescore");
    assert!(a.graph.find_edge(0.into(), 2.into()).is_some());
    let rec = g.record(2, 0).expect("record");
    assert!(rec.matches.len() > 200);
    assert!(rec.n_inliers() < 20);
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let (sets, _) = corridor(3, 6);
    let mut kps = sets[1].keypoints().to_vec();
    kps[5].y = f32::NAN;
    let bad = FeatureSet::new(kps, sets[1].descriptors().to_vec()).expect("set");
    let images = [
        ImageInput::new(&sets[0]),
        ImageInput::new(&bad),
        ImageInput::new(&sets[2]),
    ];
    let run = |images: &[ImageInput<'_>], c: &CandidatePairs<'_>, v: &dyn Verifier| {
        build_appearance_graph_with(
            images,
            c,
            &BruteForce::default(),
            v,
            &InlierCount::default(),
            &BuildParams::default(),
        )
    };
    let e = run(&images, &CandidatePairs::All, &*homography()).expect_err("NaN keypoint");
    assert_eq!(e.kind(), ErrorKind::NonFinite);
    assert!(e.message().contains("image 1"), "{}", e.message());

    let good: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let five = topomap_robust::verifier_by_name("five-point").expect("verifier");
    let e = run(&good, &CandidatePairs::All, &*five).expect_err("no camera");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    assert!(e.message().contains("camera"), "{}", e.message());

    let e = run(&good, &CandidatePairs::Given(&[(0, 3)]), &*homography()).expect_err("range");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);

    let index = ExhaustiveIndex::<Sift>::new();
    index.insert(0, &sets[0]).expect("insert");
    let e = run(
        &good,
        &CandidatePairs::Shortlist {
            index: &index,
            k: 2,
        },
        &*homography(),
    )
    .expect_err("index size");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);

    let e = build_appearance_graph(
        &good,
        &BruteForce::default(),
        &*homography(),
        &InlierCount::default(),
        &BuildParams {
            sigma_global: Some(f64::NAN),
            ..BuildParams::default()
        },
    )
    .expect_err("NaN sigma");
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    // The empty collection is an empty graph.
    let g = build_appearance_graph::<Sift>(
        &[],
        &BruteForce::default(),
        &*homography(),
        &InlierCount::default(),
        &BuildParams::default(),
    )
    .expect("empty");
    assert_eq!(g.graph.node_count(), 0);
}

#[test]
fn candidate_pairs_are_sorted_unique_and_symmetric() {
    let (sets, _) = corridor(4, 8);
    let images: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let p = candidate_pairs(
        &images,
        &CandidatePairs::Given(&[(3, 1), (1, 3), (2, 2), (0, 1)]),
    )
    .expect("pairs");
    assert_eq!(p, vec![(0, 1), (1, 3)]);
    assert_eq!(pair_seed(5, 1, 3), pair_seed(5, 3, 1));
    assert_ne!(pair_seed(5, 1, 3), pair_seed(5, 1, 2));
    assert_ne!(pair_seed(5, 1, 3), pair_seed(6, 1, 3));
}

// ---------------------------------------------------------------------------------------------
// Real images

fn data_dir(sub: &str, test: &str) -> Option<PathBuf> {
    let d = topomap_conformance::data::shared_data(sub);
    if d.is_none() {
        println!("{test}: skipped, ../shared/data/{sub} is absent");
    }
    d
}

/// The pinhole camera of `(width, height, fx, fy, cx, cy)`.
pub fn tum_camera(
    (width, height, fx, fy, cx, cy): (u32, u32, f64, f64, f64, f64),
) -> topomap_geometry::camera::Pinhole {
    use topomap_geometry::camera::{Pinhole, PinholeParams};
    Pinhole::new(PinholeParams {
        width,
        height,
        fx,
        fy,
        cx,
        cy,
        ..PinholeParams::default()
    })
    .expect("camera")
}

fn sift(path: &std::path::Path) -> FeatureSet<Sift> {
    let img = topomap_features::image_io::load_gray(path).expect("image");
    let sift =
        topomap_features::sift::SiftExtractor::new(topomap_features::sift::SiftParams::default())
            .expect("sift");
    topomap_traits::FeatureExtractor::extract(&sift, &img).expect("features")
}

#[test]
fn boat_sequence_consecutive_views_are_linked_by_the_homography() {
    let Some(dir) = data_dir("oxford_affine_boat", "boat_sequence") else {
        return;
    };
    let sets: Vec<FeatureSet<Sift>> = (1..=6)
        .map(|i| sift(&dir.join(format!("img{i}.pgm"))))
        .collect();
    let images: Vec<ImageInput<'_>> = sets.iter().map(ImageInput::new).collect();
    let g = all_pairs(&images, &*homography(), &InlierCount::default()).expect("graph");
    for i in 0..5 {
        let e = g
            .graph
            .find_edge(NodeIndex::new(i), NodeIndex::new(i + 1))
            .unwrap_or_else(|| panic!("no edge img{} – img{}", i + 1, i + 2));
        let w = &g.graph[e];
        assert!(
            w.inliers >= 50,
            "img{}–img{}: {} inliers",
            i + 1,
            i + 2,
            w.inliers
        );
    }
    // Inliers fall off with the zoom: img1–img2 has more than img1–img6.
    let inl = |i: usize, j: usize| g.record(i, j).map_or(0, |r| r.n_inliers());
    assert!(inl(0, 1) > inl(0, 5), "{} vs {}", inl(0, 1), inl(0, 5));
}

#[test]
fn tum_frames_graph_poses_agree_with_mocap() {
    use topomap_conformance::data::{TUM_FR3_CAMERA, tum_frames};
    let Some(dir) = data_dir("tum_fr3_long_office_household_sparse", "tum_frames") else {
        return;
    };
    let frames = tum_frames(&dir).expect("TUM frames");
    assert!(frames.len() >= 10, "{} frames", frames.len());
    let cam = tum_camera(TUM_FR3_CAMERA);
    let sets: Vec<FeatureSet<Sift>> = frames.iter().map(|f| sift(&f.image)).collect();
    let images: Vec<ImageInput<'_>> = sets
        .iter()
        .map(|s| ImageInput::with_camera(s, &cam))
        .collect();
    let five = topomap_robust::verifier_by_name("five-point").expect("verifier");
    // The navigation paper's measure: inliers / min(features) > 0.05 (here ≥ 45 inliers). With
    // the image-collections default of 20 inliers, 17 of 76 edges of this office scene had a
    // five-point fit on accidental inliers between unrelated frames (rotation off by 10°–180°).
    let g = all_pairs(&images, &*five, &InlierRatio::default()).expect("graph");
    // Consecutive frames (about 1 s apart) are linked, and the graph is connected.
    let linked = (0..frames.len() - 1)
        .filter(|&i| {
            g.graph
                .find_edge(NodeIndex::new(i), NodeIndex::new(i + 1))
                .is_some()
        })
        .count();
    assert!(linked + 2 >= frames.len() - 1, "{linked} consecutive links");
    assert_eq!(petgraph::algo::connected_components(&g.graph), 1);
    // Relative rotations of verified edges against mocap (camera-to-world q_i):
    // R_ab = q_bᵀ q_a maps camera a's frame into camera b's.
    let mut errors = Vec::new();
    let mut bad = Vec::new();
    for (a, b, w) in g.graph.edge_references_sorted() {
        let Some(pose) = w.pose() else { continue };
        let truth = (frames[b].rotation.inverse() * frames[a].rotation).to_rotation_matrix();
        // Angle between rotations, stable near zero (nalgebra's `angle` can give NaN there).
        let d = (pose.rotation.matrix() - truth.matrix()).norm();
        let err = (2.0 * (d / (2.0 * std::f64::consts::SQRT_2)).min(1.0).asin()).to_degrees();
        if err > 5.0 {
            bad.push((a, b, w.inliers, w.outcome, err.round()));
        }
        errors.push(err);
        // The inverse seen from b is consistent.
        let back = w.pose_from(false).expect("pose");
        let a = ((back.rotation * pose.rotation).matrix() - nalgebra::Matrix3::identity()).norm();
        assert!(
            a < 1e-9,
            "R_ba R_ab is {a} from identity; R = {}",
            pose.rotation
        );
        assert!(
            (invert_pose(&back).translation.into_inner() - pose.translation.into_inner()).norm()
                < 1e-9
        );
    }
    // The drivable graph holds exactly the verified edges with a pose, node for node.
    let posed = g.posed_similarity_graph();
    assert_eq!(posed.node_count(), g.graph.node_count());
    assert_eq!(posed.edge_count(), errors.len());
    for r in petgraph::visit::IntoEdgeReferences::edge_references(&posed) {
        use petgraph::visit::EdgeRef;
        let e = g
            .graph
            .find_edge(r.source(), r.target())
            .expect("edge of the graph");
        let w = &g.graph[e];
        assert_eq!(w.similarity, *r.weight());
        assert!(w.pose().is_some() && w.outcome == Some(topomap_traits::Outcome::Verified));
    }
    errors.sort_by(f64::total_cmp);
    assert!(errors.len() >= 30, "{} posed edges", errors.len());
    let median = errors[errors.len() / 2];
    println!(
        "TUM fr3: {} frames, {} edges ({} posed), {linked} consecutive links, rotation error vs \
         mocap median {median:.2}°, max {:.2}°, {} above 5°: {:?}",
        frames.len(),
        g.graph.edge_count(),
        errors.len(),
        errors.last().copied().unwrap_or(f64::NAN),
        errors.iter().filter(|&&e| e > 5.0).count(),
        bad
    );
    assert!(
        median < 2.0,
        "median rotation error {median}°, errors {errors:?}"
    );
}
