//! # topomap
//!
//! Appearance-based topological mapping, localization and navigation from image collections. A map
//! is a graph: each node is an image taken somewhere, each edge says "these two images are related
//! by two-view geometry", weighted by a similarity `S > 0`. On that graph topomap prunes redundant
//! images (connected dominating sets), groups images into places (normalized cut), localizes new
//! images, plans routes and drives a robot from image to image. It reproduces the pruning,
//! hierarchical-map, navigation and image-collections papers (see `DESIGN.md`).
//!
//! This crate is the facade: it re-exports every part of the workspace under a short name and
//! gathers the traits and the most used types in [`prelude`].
//!
//! ## Data flow
//!
//! ```text
//! image ──FeatureExtractor (features::sift)──▶ FeatureSet (keypoints in pixels, SIFT bytes)
//!            CameraModel (geometry::camera): pixel ⇄ bearing (unit vector)
//! FeatureSet × FeatureSet ──Matcher (brute | kdtree)──▶ tentative matches (Lowe's ratio 0.8)
//! matches ──Verifier (robust: eight-point | planar | homography | five-point)──▶ Verification
//! Verification ──Similarity (graph::similarity)──▶ S_ij ──▶ AppearanceGraph (graph::build)
//! AppearanceGraph ──GraphReducer (graph::cds)──▶ kept images (a connected dominating set)
//!                 ──Clusterer (graph::cluster)──▶ places
//!                 ──Planner (graph::plan, graph::hier)──▶ route, cost-to-go
//! query image ──ImageIndex (vocabtree | kdtree | brute::ExhaustiveIndex)──▶ shortlist ──Verifier──▶ node
//! current view ──Navigator (nav)──▶ subgoal, heading, motion command
//! map::MapStore (SQLite file) keeps images, features, edges, places, reductions and the index
//! ```
//!
//! ## Which crate does what
//!
//! | re-export | crate | contents |
//! |---|---|---|
//! | [`traits`] | `topomap-traits` | value types ([`GrayImage`](traits::GrayImage), [`FeatureSet`](traits::FeatureSet), [`Correspondences`](traits::Correspondences), [`Verification`](traits::Verification), …), every trait, [`Error`](traits::Error) / [`ErrorKind`](traits::ErrorKind) |
//! | [`geometry`] | `topomap-geometry` | camera models (pinhole with distortion, cylindrical panorama, equirectangular), camera specs, minimal solvers (8-point, 5-point, planar 4-point, homography), pose decomposition |
//! | [`robust`] | `topomap-robust` | seeded RANSAC (MSAC, LO), Huber IRLS, σ_global, degeneracy tests, [`RansacVerifier`](robust::RansacVerifier) and the verifiers by name |
//! | [`features`] | `topomap-features` | SIFT extraction, image loading, the self-similar filter, feature serialization |
//! | [`brute`] | `topomap-brute` | exact brute-force matcher (GEMM + top-2) and the exhaustive image index |
//! | [`kdtree`] | `topomap-kdtree` | approximate PCA kd-tree matcher and a kd-tree image index |
//! | [`vocabtree`] | `topomap-vocabtree` | vocabulary tree with inverted file (Nistér–Stewénius) |
//! | [`graph`] | `topomap-graph` | appearance-graph building, similarity measures, CDS reducers, normalized cut, Dijkstra / BFS / hierarchical planners |
//! | [`map`] | `topomap-map` | the map store (SQLite), batch and online building, localization, evaluations |
//! | [`nav`] | `topomap-nav` | the subgoal navigator and the waypoint follower |
//! | [`sim`] | `topomap-sim` | the simulated office: floor plans, rendering, survey poses, a robot |
//!
//! ## Conventions (everywhere in topomap)
//!
//! - **Camera frame**: x right, y down, z forward. A bearing is a unit `Vector3<f64>` in this
//!   frame; panoramas use the same frame, so a yaw is a rotation about −y. Cylindrical panoramas:
//!   column azimuth grows to the right (clockwise seen from above), column 0 looks forward unless
//!   an offset says otherwise.
//! - **Pixels** are `(column, row)` with the centre of the top-left pixel at `(0, 0)`; intensities
//!   are `f32` in `[0, 1]`.
//! - **Relative pose** `(R, t)` of image A to image B: `X_B = R·X_A + t`, `|t| = 1`; the direction
//!   from A towards B in A's frame is `C = −Rᵀt`. Ground-plane angles (heading, yaw) are radians
//!   from A's forward axis, counter-clockwise seen from above (left is positive), in `(−π, π]`.
//! - **World frame** (simulation, truth files): x east, y north, z up, metres; robot headings are
//!   radians counter-clockwise from +x.
//! - **Units**: verifier thresholds and residuals in pixels (verifiers on bearings convert with
//!   the camera's angular resolution), distances in metres, angles in radians.
//! - **Ids**: node `i` of an appearance graph is input image `i`; an [`ImageIndex`](traits::ImageIndex)
//!   holds images under [`ImageId`](traits::ImageId)s (`u64`) chosen by the caller; pairs are
//!   stored with `a < b`, their pose mapping `a`'s frame to `b`'s.
//! - **Determinism**: every random choice takes an explicit seed; the same input and seed give
//!   bit-identical output for any rayon thread count.
//! - **Errors**: [`Error`](traits::Error) with an [`ErrorKind`](traits::ErrorKind) (too few samples,
//!   degenerate, non-finite, invalid parameter, I/O, corrupt data, unsupported, not found); library
//!   code does not panic on input.
//!
//! ## The library in 20 lines
//!
//! Render nine panoramas of the simulated office (corridor, office N1, office N2), extract SIFT,
//! build the appearance graph (all pairs, the planar 4-point verifier on bearings, the navigation
//! paper's inlier ratio), keep a connected dominating set, split the graph into three places and plan
//! a route from office N1 to office N2:
//!
//! ```
//! use topomap::prelude::*;
//! use topomap::sim::{floorplan::FloorPlan, pose::Pose2, render::{default_panorama, RenderParams}};
//! use topomap::sim::world::{Scene, World, WorldParams};
//!
//! // Nine panoramas: office N1 (x = 3), along the corridor (y = 1), office N2 (x = 9).
//! let spots = [(3.0, 4.0), (3.0, 3.0), (3.0, 1.0), (4.5, 1.0), (6.0, 1.0), (7.5, 1.0),
//!              (9.0, 1.0), (9.0, 3.0), (9.0, 4.0)];
//! let world = World::new(&FloorPlan::office(), &WorldParams::default())?;
//! let camera = default_panorama()?;
//! let sift = SiftExtractor::new(SiftParams::default())?;
//! let mut features = Vec::new();
//! for (x, y) in spots {
//!     let pose = Pose2::new(x, y, 0.0);
//!     let view = world.render(&pose, &camera, &Scene::default(), &RenderParams::default())?;
//!     features.push(sift.extract(&view.image)?);
//! }
//! let images: Vec<ImageInput> = features.iter().map(|f| ImageInput::with_camera(f, &camera)).collect();
//! let built = build_appearance_graph(&images, &BruteForce::default(), &robust::planar(),
//!                                    &InlierRatio::default(), &BuildParams::default())?;
//! let graph = built.similarity_graph(); // node i = image i, edge weight = similarity S > 0
//! let kept = GreedyPruned::default().reduce(&graph)?; // a connected dominating set
//! let places = NormalizedCut::recursive().cluster(&graph, ClusterCount::Fixed(3), 7)?;
//! let route = Dijkstra::new().plan(&graph, 0.into(), 8.into())?; // edge cost 1/S
//! println!("{} edges, kept {kept:?}, places {:?}, route {:?}",
//!          graph.edge_count(), places.labels, route.as_ref().map(|r| &r.nodes));
//! # assert!(kept.len() < spots.len() && places.k == 3);
//! # assert!(route.is_some_and(|r| r.nodes.len() >= 3 && r.nodes[0].index() == 0));
//! # Ok::<(), Error>(())
//! ```
//!
//! For a shortlist instead of all pairs, fill a [`VocabTreeIndex`](vocabtree::VocabTreeIndex) (or
//! any [`ImageIndex`](traits::ImageIndex)) with [`fill_index`](graph::build::fill_index) and pass
//! [`CandidatePairs::Shortlist`](graph::build::CandidatePairs) to
//! [`build_appearance_graph_with`](graph::build::build_appearance_graph_with). Components chosen
//! at run time by name: [`robust::verifier_by_name`], [`graph::similarity::similarity_by_name`].
//! The workspace's `examples/` show a localization pipeline composed from `Box<dyn …>` traits
//! (`custom_pipeline`), perspective vs panoramic verification (`swap_verifier`) and a new verifier
//! checked with the conformance suite (`custom_verifier`).
#![deny(missing_docs)]

pub use topomap_brute as brute;
pub use topomap_features as features;
pub use topomap_geometry as geometry;
pub use topomap_graph as graph;
pub use topomap_kdtree as kdtree;
pub use topomap_map as map;
pub use topomap_nav as nav;
pub use topomap_robust as robust;
pub use topomap_sim as sim;
pub use topomap_traits as traits;
pub use topomap_vocabtree as vocabtree;

pub mod prelude {
    //! The traits of the pipeline and the most used types, for `use topomap::prelude::*`.
    //!
    //! Traits: [`CameraModel`], [`FeatureExtractor`], [`Matcher`], [`ImageIndex`], [`Verifier`],
    //! [`MinimalSolver`], [`Similarity`], [`GraphReducer`], [`Clusterer`], [`Planner`], [`Navigator`].
    //! Types: images, features, correspondences and verifications from [`traits`]; the
    //! standard cameras; SIFT; the brute-force matcher; the vocabulary tree; the graph builder, the
    //! inlier-ratio similarity, the pruned greedy CDS, the normalized cut and the Dijkstra planner; the
    //! map store. The crate re-exports themselves (`robust`, `graph`, …) are in scope as well.

    pub use crate::{
        brute, features, geometry, graph, kdtree, map, nav, robust, sim, traits, vocabtree,
    };
    pub use topomap_brute::{BruteForce, ExhaustiveIndex};
    pub use topomap_features::sift::{SiftExtractor, SiftParams};
    pub use topomap_geometry::camera::{
        AnyCamera, Cylindrical, CylindricalParams, Equirectangular, Pinhole, PinholeParams,
    };
    pub use topomap_graph::build::{
        AppearanceGraph, BuildParams, CandidatePairs, ImageInput, build_appearance_graph,
        build_appearance_graph_with, fill_index,
    };
    pub use topomap_graph::cds::GreedyPruned;
    pub use topomap_graph::cluster::{NormalizedCut, assign_by_vote};
    pub use topomap_graph::plan::{Bfs, Dijkstra};
    pub use topomap_graph::similarity::InlierRatio;
    pub use topomap_map::{Map, MapStore, SqliteStore};
    pub use topomap_robust::{RansacVerifier, verifier_by_name};
    pub use topomap_traits::{
        CameraModel, Candidate, ClusterCount, Clusterer, Clustering, Correspondences, Error,
        ErrorKind, FeatureExtractor, FeatureSet, GraphReducer, GrayImage, HasErrorKind, ImageId,
        ImageIndex, Keypoint, Match, MatchParams, Matcher, MinimalSolver, ModelKind, Navigator,
        Outcome, PairEvidence, Planner, RelativePose, Result, Route, Sift, Similarity, Space,
        TwoViewModel, Verification, Verifier,
    };
    pub use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};
}

/// The README's code examples, compiled and run as doc tests of the facade (which reaches every
/// crate of the workspace, so snippets written against `topomap::…` work here).
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;

#[cfg(test)]
mod tests {
    use crate::prelude::*;

    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn prelude_pipeline_objects_are_send_sync() {
        assert_send_sync::<Box<dyn Verifier>>();
        assert_send_sync::<Box<dyn Matcher>>();
        assert_send_sync::<Box<dyn ImageIndex>>();
        assert_send_sync::<Box<dyn FeatureExtractor>>();
        assert_send_sync::<Box<dyn Similarity>>();
        assert_send_sync::<BruteForce>();
        assert_send_sync::<SiftExtractor>();
    }

    #[test]
    fn verifiers_by_name_are_reachable_through_the_facade() {
        for name in robust::VERIFIER_NAMES {
            let v = verifier_by_name(name);
            assert!(v.is_ok_and(|v| v.name() == name), "{name}");
        }
        assert!(verifier_by_name("seven-point").is_err());
    }
}
