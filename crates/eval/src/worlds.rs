//! Rendered worlds: the built-in office and the generated buildings of
//! [`topomap_sim::generate`], surveyed with a panoramic or a pinhole camera, rendered with
//! ground truth (covisibility from the renderer), mapped with the default pipeline.

use rayon::prelude::*;
use topomap_geometry::camera::{AnyCamera, Equirectangular, Pinhole, PinholeParams};
use topomap_map::build::{Extracted, extract_gray};
use topomap_map::evaluate::TruthPose;
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, Pipeline};
use topomap_sim::covis::{DEFAULT_CELL, PatchSet};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::generate::{GenParams, Layout, generate};
use topomap_sim::landmarks::tour_poses;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::survey::survey_poses;
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::{CameraModel, Error, ErrorKind, Result};

use crate::collection::{CollectionRun, CollectionTruth, run_collection};

/// The camera a world is surveyed with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraKind {
    /// Cylindrical panorama, 1024 × 256 (the demo's).
    Cylindrical,
    /// Equirectangular panorama, 1024 × 512.
    Equirect,
    /// Pinhole, 640 × 480, 77° horizontal field of view, looking along a driven tour.
    Pinhole,
}

impl CameraKind {
    /// The camera and its spec text.
    pub fn camera(self) -> Result<(AnyCamera, String)> {
        Ok(match self {
            CameraKind::Cylindrical => {
                let camera = default_panorama()?;
                let spec = topomap_sim::render::cylindrical_spec(&camera);
                (AnyCamera::Cylindrical(camera), spec.to_string())
            }
            CameraKind::Equirect => (
                AnyCamera::Equirectangular(Equirectangular::new(1024, 512)?),
                "equirect".to_string(),
            ),
            CameraKind::Pinhole => {
                let p = PinholeParams {
                    width: 640,
                    height: 480,
                    fx: 400.0,
                    fy: 400.0,
                    cx: 319.5,
                    cy: 239.5,
                    ..PinholeParams::default()
                };
                (
                    AnyCamera::Pinhole(Pinhole::new(p)?),
                    format!("pinhole:fx={},fy={},cx={},cy={}", p.fx, p.fy, p.cx, p.cy),
                )
            }
        })
    }

    /// Short name for the table.
    pub fn name(self) -> &'static str {
        match self {
            CameraKind::Cylindrical => "cylindrical",
            CameraKind::Equirect => "equirect",
            CameraKind::Pinhole => "pinhole",
        }
    }
}

/// Which world.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorldSource {
    /// `FloorPlan::office()`, rendered as in the demo (one session, no noise, no people).
    Office,
    /// The generated building of this seed ([`generate`] with default parameters).
    Generated(u64),
}

/// A world of the harness: the building and the camera it is surveyed with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorldSpec {
    /// The building.
    pub source: WorldSource,
    /// The camera.
    pub camera: CameraKind,
    /// Seed of the survey headings and of the map's random choices.
    pub seed: u64,
}

/// The harness's worlds: the office, then `n` generated buildings (seeds 1000, 1001, …) with
/// cameras in turn cylindrical, equirectangular, pinhole.
pub fn world_specs(n: usize) -> Vec<WorldSpec> {
    let cams = [
        CameraKind::Cylindrical,
        CameraKind::Equirect,
        CameraKind::Pinhole,
    ];
    let mut out = vec![WorldSpec {
        source: WorldSource::Office,
        camera: CameraKind::Cylindrical,
        seed: 0,
    }];
    for i in 0..n {
        out.push(WorldSpec {
            source: WorldSource::Generated(1000 + i as u64),
            camera: cams[i % 3],
            seed: i as u64,
        });
    }
    out
}

impl WorldSpec {
    /// The row name of the world (cheap: generates the plan only).
    pub fn name(&self) -> String {
        match self.source {
            WorldSource::Office => "office (demo)".into(),
            WorldSource::Generated(seed) => match generate(seed, &GenParams::default()) {
                Ok(g) => {
                    let layout = match g.layout {
                        Layout::Corridor { sides } => format!("corridor/{sides}"),
                        Layout::Hall { rows, columns } => format!("hall {rows}×{columns}"),
                    };
                    format!("world {seed} ({} rooms, {layout})", g.plan.rooms.len())
                }
                Err(_) => format!("world {seed}"),
            },
        }
    }
}

/// A rendered image and its name.
pub type NamedImage = (String, topomap_traits::GrayImage);

/// A world ready to be rendered: its building, the rooms that look alike, the two capture
/// sessions and the camera.
pub struct WorldScene {
    /// The floor plan.
    pub plan: FloorPlan,
    /// Pairs of room indices that hang the same posters.
    pub look_alike: Vec<(u32, u32)>,
    /// The two capture sessions (people, lighting).
    pub sessions: [Scene; 2],
    /// The row name.
    pub name: String,
    /// The rendered world.
    pub world: World,
    /// The camera.
    pub camera: AnyCamera,
    /// The camera's spec text.
    pub spec_text: String,
}

impl WorldScene {
    /// Generates (or loads) `spec`'s building and camera.
    ///
    /// Errors: world generation and camera construction.
    pub fn new(spec: &WorldSpec) -> Result<WorldScene> {
        let (plan, look_alike, sessions, name) = match spec.source {
            WorldSource::Office => (
                FloorPlan::office(),
                vec![(1u32, 6u32)],
                [Scene::default(), Scene::default()],
                "office (demo)".to_string(),
            ),
            WorldSource::Generated(seed) => {
                let g = generate(seed, &GenParams::default())?;
                let alike = g
                    .look_alike
                    .iter()
                    .map(|&(a, b)| (a as u32, b as u32))
                    .collect();
                (g.plan, alike, g.sessions, spec.name())
            }
        };
        let world = World::new(&plan, &WorldParams::default())?;
        let (camera, spec_text) = spec.camera.camera()?;
        Ok(WorldScene {
            plan,
            look_alike,
            sessions,
            name,
            world,
            camera,
            spec_text,
        })
    }

    /// The harness's survey of the world, `spec`'s seed and camera: a driven tour looking ahead
    /// for pinhole cameras, a grid of panoramas otherwise; (pose, room, session), sessions
    /// alternating, poses too close to that session's people dropped.
    ///
    /// Errors: the survey's (a plan without free space).
    pub fn survey(&self, spec: &WorldSpec) -> Result<Vec<(Pose2, usize, usize)>> {
        let plan = &self.plan;
        let area: f64 = plan.rooms.iter().map(|r| r.area()).sum();
        let poses: Vec<(Pose2, usize)> = match spec.camera {
            CameraKind::Pinhole => {
                let n = ((area / 1.2) as usize).clamp(100, 240);
                let tour = tour_poses(plan, n, 0.4, 0.35, spec.seed)?;
                tour.iter()
                    .map(|&p| (p, plan.room_at(p.position()).unwrap_or(0)))
                    .collect()
            }
            _ => {
                let spacing = (area / 220.0).sqrt().max(1.0);
                survey_poses(plan, spacing, 0.4, Some(spec.seed))?
                    .into_iter()
                    .map(|p| (p.pose, p.room))
                    .collect()
            }
        };
        Ok(self.free_poses(poses, false))
    }

    /// Keeps the poses (with their room) farther than 0.35 m from the people of their session
    /// (session `i % 2` for the `i`-th pose, or session 0 for all when `one_session`).
    pub fn free_poses(
        &self,
        poses: Vec<(Pose2, usize)>,
        one_session: bool,
    ) -> Vec<(Pose2, usize, usize)> {
        poses
            .into_iter()
            .enumerate()
            .map(|(i, (p, r))| (p, r, if one_session { 0 } else { i % 2 }))
            .filter(|(p, _, s)| {
                self.sessions[*s]
                    .people
                    .iter()
                    .all(|q| (q.position[0] - p.x).hypot(q.position[1] - p.y) > q.radius + 0.35)
            })
            .collect()
    }

    /// Renders `poses` (pose, room, session) with ground truth: the images, named `v0000.png`, …,
    /// and the surface patches each one sees.
    ///
    /// Errors: rendering.
    pub fn render(
        &self,
        poses: &[(Pose2, usize, usize)],
    ) -> Result<(Vec<NamedImage>, Vec<PatchSet>)> {
        let render = RenderParams {
            ground_truth: true,
            ..RenderParams::default()
        };
        let cam: &dyn CameraModel = self.camera.as_dyn();
        let rendered: Vec<(String, topomap_traits::GrayImage, PatchSet)> = poses
            .par_iter()
            .enumerate()
            .map(|(i, (p, _, s))| {
                let view = self.world.render(p, cam, &self.sessions[*s], &render)?;
                let patches = PatchSet::from_view(&view, DEFAULT_CELL, 2)?;
                Ok((format!("v{i:04}.png"), view.image, patches))
            })
            .collect::<Result<_>>()?;
        let mut patches = Vec::with_capacity(rendered.len());
        let mut images = Vec::with_capacity(rendered.len());
        for (name, image, p) in rendered {
            images.push((name, image));
            patches.push(p);
        }
        Ok((images, patches))
    }

    /// The truth of rendered `poses` (pose, room, session) whose views see `patches`; the
    /// covisibility of every pair is computed here, once.
    pub fn truth(
        &self,
        poses: &[(Pose2, usize, usize)],
        patches: &[PatchSet],
    ) -> CollectionTruth<'static> {
        let n = patches.len();
        let shared: Vec<Vec<u32>> = (0..n)
            .into_par_iter()
            .map(|a| {
                (a + 1..n)
                    .map(|b| patches[a].shared(&patches[b], 1) as u32)
                    .collect()
            })
            .collect();
        let pose_list: Vec<Pose2> = poses.iter().map(|p| p.0).collect();
        CollectionTruth {
            poses: poses
                .iter()
                .map(|(p, r, _)| {
                    Some(TruthPose {
                        x: p.x,
                        y: p.y,
                        theta: p.theta,
                        room: self.plan.rooms.get(*r).map(|r| r.name.clone()),
                    })
                })
                .collect(),
            rooms: poses.iter().map(|p| Some(p.1 as u32)).collect(),
            look_alike: self.look_alike.clone(),
            covisible: Some(Box::new(move |a: usize, b: usize| {
                let (a, b) = (a.min(b), a.max(b));
                if a == b {
                    return usize::MAX;
                }
                shared
                    .get(a)
                    .and_then(|r| r.get(b - a - 1))
                    .map_or(0, |&s| s as usize)
            })),
            relative: Box::new(move |a: usize, b: usize| {
                let (pa, pb) = (pose_list.get(a)?, pose_list.get(b)?);
                Some((pa.relative_pose_to(pb)?, pa.distance(pb)))
            }),
        }
    }
}

/// Extracts the features of rendered images with `pipeline`; a rendered image without features
/// is an error (a world the harness cannot measure).
///
/// Errors: [`ErrorKind::Degenerate`] naming the image.
pub fn extract_rendered(
    name: &str,
    images: Vec<NamedImage>,
    spec_text: &str,
    pipeline: &Pipeline,
) -> Result<Vec<Extracted>> {
    let (extracted, skipped) = extract_gray(images, spec_text, pipeline, &Progress::new(true));
    if let Some(s) = skipped.first() {
        return Err(Error::new(
            ErrorKind::Degenerate,
            format!(
                "{name}: rendered image {} gave no features: {}",
                s.name, s.reason
            ),
        ));
    }
    Ok(extracted)
}

/// A world's run: its map's row, and a few of its images (for the unrelated pairs).
pub struct WorldRun {
    /// Row and graph.
    pub run: CollectionRun,
    /// Every eighth image, with the camera spec of the world.
    pub samples: Vec<Extracted>,
}

/// Renders, maps and measures `spec`'s world with `config` (whose camera is replaced by the
/// world's; seed and everything else as given).
///
/// Errors: world generation, rendering, extraction (a rendered image without features) and the
/// errors of [`run_collection`].
pub fn run_world(spec: &WorldSpec, config: &BuildConfig) -> Result<WorldRun> {
    let scene = WorldScene::new(spec)?;
    let poses = scene.survey(spec)?;
    let (images, patches) = scene.render(&poses)?;
    let config = BuildConfig {
        camera: scene.spec_text.clone(),
        seed: spec.seed,
        ..config.clone()
    };
    let pipeline = Pipeline::new(&config)?;
    let extracted = extract_rendered(&scene.name, images, &scene.spec_text, &pipeline)?;
    let samples: Vec<Extracted> = extracted.iter().step_by(8).cloned().collect();
    let truth = scene.truth(&poses, &patches);
    let mut run = run_collection(extracted, &config, &truth)?;
    run.row.name = scene.name.clone();
    run.row.camera = spec.camera.name().to_string();
    Ok(WorldRun { run, samples })
}
