//! The navigation tests' fixture: the conformance suite's synthetic room
//! (`topomap_conformance::navigator`) and a map of it built by topomap's own pipeline (brute-force
//! matcher, planar verifier, inlier ratio).
#![allow(dead_code)]
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)] // test fixtures fail loudly

use std::sync::Arc;

use topomap_brute::BruteForce;
#[allow(unused_imports)] // each test file uses some of them
pub use topomap_conformance::navigator::{NavWorld, Pose, Run, foreign_view};
use topomap_graph::build::{BuildParams, ImageInput, build_appearance_graph};
use topomap_graph::similarity::InlierRatio;
use topomap_nav::{NavMap, Perception};
use topomap_traits::Navigator;

/// The room, its map images and the map topomap builds of them.
pub struct Fixture {
    pub world: NavWorld,
    pub poses: Vec<Pose>,
    pub map: Arc<NavMap>,
}

/// The map of the world's images: their similarity graph (`build_appearance_graph` with the
/// brute-force matcher, the planar verifier and the inlier ratio, default parameters).
pub fn nav_map(world: &NavWorld) -> Arc<NavMap> {
    let images: Vec<ImageInput<'_>> = world
        .features
        .iter()
        .map(|f| ImageInput::with_camera(f, &*world.camera))
        .collect();
    let g = build_appearance_graph(
        &images,
        &BruteForce::default(),
        &topomap_robust::verifier::planar(),
        &InlierRatio::default(),
        &BuildParams::default(),
    )
    .unwrap();
    let graph = g.similarity_graph();
    Arc::new(NavMap::new(world.features.clone(), world.camera.clone(), graph).unwrap())
}

impl Fixture {
    pub fn new() -> Fixture {
        let world = NavWorld::standard();
        let map = nav_map(&world);
        Fixture {
            poses: world.poses.clone(),
            world,
            map,
        }
    }

    /// Node of the map image at grid position (x, y).
    pub fn node(x: usize, y: usize) -> usize {
        NavWorld::node(x, y)
    }
}

/// The paper's perception: brute-force matcher, planar verifier, inlier ratio.
pub fn perception() -> Perception {
    Perception::new(
        Arc::new(BruteForce::default()),
        Arc::new(topomap_robust::verifier::planar()),
        Arc::new(InlierRatio::default()),
    )
}

/// Drives `nav` from `start` for at most `max_steps` steps (exact odometry, `None`).
pub fn drive(world: &NavWorld, nav: &mut dyn Navigator, start: Pose, max_steps: usize) -> Run {
    topomap_conformance::navigator::drive(world, nav, start, 0, max_steps).unwrap()
}
