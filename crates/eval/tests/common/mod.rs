//! A map of the simulated office built from rendered panoramas, shared by the end-to-end tests
//! (`tests/navigation.rs`) and the experiment runner (`examples/building.rs`).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;
use std::time::Instant;

use topomap_brute::BruteForce;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_geometry::camera::Cylindrical;
use topomap_graph::build::{
    AppearanceGraph, BuildParams, CandidatePairs, ImageInput, build_appearance_graph_with,
    fill_index,
};
use topomap_graph::similarity::InlierRatio;
use topomap_nav::{NavMap, Perception};
use topomap_robust::verifier::planar;
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::survey::{SurveyPose, survey_poses};
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::{CameraModel, FeatureExtractor, FeatureSet, Result};
use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};

/// How the survey map is made.
#[derive(Debug, Clone, Copy)]
pub struct MapParams {
    /// Grid spacing of the capture poses, metres.
    pub spacing: f64,
    /// Distance of the capture poses from the walls, metres.
    pub margin: f64,
    /// Vocabulary-tree shortlist length per image (0: all pairs).
    pub candidates: usize,
    /// Seed of headings, vocabulary and verification.
    pub seed: u64,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            spacing: 1.0,
            margin: 0.4,
            candidates: 12,
            seed: 5,
        }
    }
}

/// Seconds per stage of the map build.
#[derive(Debug, Clone, Copy, Default)]
pub struct Timings {
    /// World textures.
    pub world: f64,
    /// Rendering all panoramas.
    pub render: f64,
    /// SIFT on all panoramas.
    pub sift: f64,
    /// Vocabulary training and index filling.
    pub index: f64,
    /// Matching and verification of the shortlisted pairs.
    pub graph: f64,
}

/// The office, its survey panoramas' features and their appearance graph.
pub struct SurveyMap {
    pub world: World,
    pub camera: Arc<Cylindrical>,
    pub poses: Vec<SurveyPose>,
    pub features: Vec<FeatureSet>,
    pub graph: AppearanceGraph,
    pub index: Arc<VocabTreeIndex>,
    pub timings: Timings,
}

/// The SIFT extractor used for map images and views.
pub fn extractor() -> SiftExtractor {
    SiftExtractor::new(SiftParams::default()).expect("default SIFT params")
}

/// Renders the survey of `FloorPlan::office()` and builds its appearance graph: vocabulary-tree
/// shortlist, brute-force ratio-test matching, the planar 4-point verifier on bearings, inlier
/// ratio similarity (the navigation paper's measure).
pub fn survey_map(params: &MapParams) -> Result<SurveyMap> {
    let plan = FloorPlan::office();
    let t = Instant::now();
    let world = World::new(&plan, &WorldParams::default())?;
    let mut timings = Timings {
        world: t.elapsed().as_secs_f64(),
        ..Timings::default()
    };
    let camera = Arc::new(default_panorama()?);
    let poses = survey_poses(&plan, params.spacing, params.margin, Some(params.seed))?;
    let sift = extractor();
    let mut features = Vec::with_capacity(poses.len());
    for p in &poses {
        let t = Instant::now();
        let view = world.render(
            &p.pose,
            &*camera,
            &Scene::default(),
            &RenderParams::default(),
        )?;
        timings.render += t.elapsed().as_secs_f64();
        let t = Instant::now();
        features.push(sift.extract(&view.image)?);
        timings.sift += t.elapsed().as_secs_f64();
    }
    let t = Instant::now();
    let descriptors: Vec<&[topomap_traits::Sift]> =
        features.iter().map(|f| f.descriptors()).collect();
    let vocab = Vocabulary::train(
        &descriptors,
        &VocabParams {
            branching: 10,
            depth: 4,
            seed: params.seed,
            ..VocabParams::default()
        },
        &mut |_| {},
    )?;
    let index = Arc::new(VocabTreeIndex::new(Arc::new(vocab), IndexParams::default()));
    let cam: &dyn CameraModel = &*camera;
    let images: Vec<ImageInput<'_>> = features
        .iter()
        .map(|f| ImageInput::with_camera(f, cam))
        .collect();
    fill_index(&*index, &images)?;
    timings.index = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let graph = build_appearance_graph_with(
        &images,
        &if params.candidates == 0 {
            CandidatePairs::All
        } else {
            CandidatePairs::Shortlist {
                index: &*index,
                k: params.candidates,
            }
        },
        &BruteForce::default(),
        &planar(),
        &InlierRatio::default(),
        &BuildParams {
            seed: params.seed,
            ..BuildParams::default()
        },
    )?;
    timings.graph = t.elapsed().as_secs_f64();
    Ok(SurveyMap {
        world,
        camera,
        poses,
        features,
        graph,
        index,
        timings,
    })
}

impl SurveyMap {
    /// The navigation map (features, camera, similarity graph).
    pub fn nav_map(&self) -> Arc<NavMap> {
        let camera: Arc<dyn CameraModel> = self.camera.clone();
        Arc::new(
            NavMap::new(
                self.features.clone(),
                camera,
                self.graph.posed_similarity_graph(),
            )
            .expect("survey map is a valid navigation map"),
        )
    }

    /// The perception the map was built with, with the vocabulary tree for global localization.
    pub fn perception(&self) -> Perception {
        let mut p = Perception::new(
            Arc::new(BruteForce::default()),
            Arc::new(planar()),
            Arc::new(InlierRatio::default()),
        );
        p.sigma_global = self.graph.sigma_global;
        p.index = Some(self.index.clone());
        p.index_k = 12;
        p
    }

    /// The survey node nearest to `p` (ties: the lower index).
    pub fn node_near(&self, p: [f64; 2]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, s) in self.poses.iter().enumerate() {
            let d = (s.pose.x - p[0]).hypot(s.pose.y - p[1]);
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// Edges whose images lie in different rooms, as `(room a, room b)` per edge.
    pub fn cross_room_edges(&self) -> Vec<(usize, usize, f64)> {
        use petgraph::visit::EdgeRef;
        self.graph
            .graph
            .edge_references()
            .filter_map(|e| {
                let (a, b) = (e.source().index(), e.target().index());
                let (ra, rb) = (self.poses[a].room, self.poses[b].room);
                (ra != rb).then_some((ra.min(rb), ra.max(rb), e.weight().similarity))
            })
            .collect()
    }
}

/// One navigation run's measurements.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub report: topomap_sim::drive::DriveReport,
    /// Shortest collision-free path from the start to the goal image's position, metres.
    pub shortest_to_goal: f64,
    /// Shortest collision-free path from the start to where the robot stopped, metres.
    pub shortest_to_end: f64,
    /// Distance from the end to the goal image's position, metres.
    pub end_error: f64,
    /// Room the robot ended in.
    pub end_room: Option<usize>,
}

impl RunResult {
    /// Driven length over the shortest path to the goal position.
    pub fn ratio(&self) -> f64 {
        self.report.path_length / self.shortest_to_goal
    }
}

/// Which controller drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// The navigation paper's greedy subgoal controller.
    Subgoal,
    /// The image-collections paper's waypoint follower.
    Waypoint,
}

/// Drives from `start` to map node `goal` with `people` companions walking along.
pub fn navigate(
    map: &SurveyMap,
    nav_map: &Arc<NavMap>,
    controller: Controller,
    start: topomap_sim::pose::Pose2,
    goal: usize,
    people: usize,
    seed: u64,
) -> Result<RunResult> {
    use topomap_nav::{SubgoalNavigator, SubgoalParams, WaypointFollower, WaypointParams};
    use topomap_sim::drive::{DriveParams, companions, drive};
    use topomap_sim::paths::FreeSpace;
    use topomap_sim::robot::{Robot, RobotParams};
    let robot_params = RobotParams::default();
    let plan = map.world.plan();
    let mut robot = Robot::new(plan, start, robot_params, seed)?;
    let mut nav: Box<dyn topomap_traits::Navigator> = match controller {
        Controller::Subgoal => Box::new(SubgoalNavigator::new(
            nav_map.clone(),
            map.perception(),
            goal,
            SubgoalParams {
                seed,
                ..SubgoalParams::default()
            },
        )?),
        Controller::Waypoint => Box::new(WaypointFollower::new(
            nav_map.clone(),
            map.perception(),
            goal,
            WaypointParams {
                seed,
                ..WaypointParams::default()
            },
        )?),
    };
    let params = DriveParams {
        companions: companions(people),
        ..DriveParams::default()
    };
    let report = drive(
        &map.world,
        &mut robot,
        &*map.camera,
        &extractor(),
        &mut *nav,
        &params,
    )?;
    let space = FreeSpace::new(plan, robot_params.radius)?;
    let goal_p = map.poses[goal].pose.position();
    let end = report.end().unwrap_or(start);
    let len = |to: [f64; 2]| -> Result<f64> {
        Ok(space
            .shortest_path(start.position(), to)?
            .map_or(f64::NAN, |p| p.length))
    };
    Ok(RunResult {
        shortest_to_goal: len(goal_p)?,
        shortest_to_end: len(end.position())?,
        end_error: (end.x - goal_p[0]).hypot(end.y - goal_p[1]),
        end_room: plan.room_at(end.position()),
        report,
    })
}
