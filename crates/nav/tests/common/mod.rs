//! A tiny synthetic world for the navigation tests: textured walls of a rectangular room seen by a
//! cylindrical panorama, with SIFT-like descriptors and scale/angle-limited detectability (so the
//! set of features seen changes with the position, as with a real detector).
#![allow(dead_code)]
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)] // test fixtures fail loudly

use std::sync::Arc;

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_brute::BruteForce;
use topomap_geometry::camera::{Cylindrical, CylindricalParams};
use topomap_graph::build::{BuildParams, ImageInput, build_appearance_graph};
use topomap_graph::similarity::InlierRatio;
use topomap_nav::{NavMap, Perception};
use topomap_traits::{
    CameraModel, FeatureSet, Keypoint, Motion, NavStatus, NavStep, Navigator, Sift,
};

/// Camera height above the floor, metres.
pub const CAMERA_HEIGHT: f64 = 1.2;
/// Room size, metres.
pub const ROOM: [f64; 2] = [10.0, 4.0];
const WALL_HEIGHT: f64 = 2.5;
const VIEW_DRIFT: f64 = 80.0;
const VIEW_FREQ: f64 = 4.0;

/// A pose on the floor (x east, y north, heading counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose {
    pub fn new(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }
    /// Camera x right, y down, z forward, expressed in the world (as topomap-sim's Pose2).
    fn camera_to_world(&self) -> Rotation3<f64> {
        let (s, c) = self.theta.sin_cos();
        Rotation3::from_matrix_unchecked(Matrix3::new(s, 0.0, c, -c, 0.0, s, 0.0, -1.0, 0.0))
    }
    pub fn distance(&self, o: &Pose) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }
    /// Direction towards `o`, robot frame (counter-clockwise from the heading), wrapped.
    pub fn bearing_to(&self, o: &Pose) -> f64 {
        topomap_nav::wrap_angle((o.y - self.y).atan2(o.x - self.x) - self.theta)
    }
    /// Applies a motion command (turn, then travel), stopping 0.1 m before the walls.
    pub fn apply(&self, m: &Motion) -> Pose {
        let theta = topomap_nav::wrap_angle(self.theta + m.turn);
        let a = theta + m.direction;
        let x = (self.x + m.distance * a.cos()).clamp(0.1, ROOM[0] - 0.1);
        let y = (self.y + m.distance * a.sin()).clamp(0.1, ROOM[1] - 0.1);
        Pose { x, y, theta }
    }
}

struct Landmark {
    p: Vector3<f64>,
    normal: Vector3<f64>,
    size: f64,
    desc: [u8; 128],
}

/// The world: landmarks on the four walls of the room.
pub struct World {
    landmarks: Vec<Landmark>,
    pub camera: Arc<Cylindrical>,
}

impl World {
    /// `density` landmarks per square metre of wall.
    pub fn new(seed: u64, density: f64) -> World {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (ROOM[0], ROOM[1]);
        // (start, direction along the wall, inward normal, length)
        let walls = [
            (Vector3::new(0.0, 0.0, 0.0), Vector3::x(), Vector3::y(), w),
            (Vector3::new(0.0, h, 0.0), Vector3::x(), -Vector3::y(), w),
            (Vector3::new(0.0, 0.0, 0.0), Vector3::y(), Vector3::x(), h),
            (Vector3::new(w, 0.0, 0.0), Vector3::y(), -Vector3::x(), h),
        ];
        let mut landmarks = Vec::new();
        for (start, along, normal, len) in walls {
            let n = (density * len * WALL_HEIGHT).round() as usize;
            for _ in 0..n {
                let p = start
                    + along * rng.random_range(0.0..len)
                    + Vector3::z() * rng.random_range(0.0..WALL_HEIGHT);
                let mut desc = [0u8; 128];
                for d in desc.iter_mut() {
                    *d = rng.random_range(0..=255u8);
                }
                landmarks.push(Landmark {
                    p,
                    normal,
                    size: rng.random_range(0.02..0.12),
                    desc,
                });
            }
        }
        let camera = Arc::new(Cylindrical::new(CylindricalParams::new(1024, 256, 163.0)).unwrap());
        World { landmarks, camera }
    }

    /// The features of the panorama at `pose`: landmarks whose apparent size is 3–6 px, seen at
    /// less than 60° from the wall normal and inside the image; pixel noise ±0.3 px, descriptor
    /// noise ±3 per component; `clutter` extra features with random descriptors.
    pub fn view(&self, pose: &Pose, seed: u64, clutter: usize) -> FeatureSet<Sift> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED);
        let r = pose.camera_to_world().inverse();
        let c = Vector3::new(pose.x, pose.y, CAMERA_HEIGHT);
        let f = self.camera.params().focal_v;
        let (mut kps, mut descs) = (Vec::new(), Vec::new());
        for l in &self.landmarks {
            let d = l.p - c;
            let dist = d.norm();
            let size_px = f * l.size / dist;
            if !(3.0..=6.0).contains(&size_px) || (-d).dot(&l.normal) / dist < 0.5 {
                continue;
            }
            let Some(px) = self.camera.project(&(r * d)) else {
                continue;
            };
            if !(px.y >= 0.0 && px.y < 256.0) {
                continue;
            }
            let x = (px.x + rng.random_range(-0.3..0.3)).rem_euclid(1024.0);
            let y = px.y + rng.random_range(-0.3..0.3);
            kps.push(kp(x, y, size_px));
            // The descriptor drifts with the viewing direction (affine change of the patch), so
            // views more than ~25° apart do not match.
            let alpha = d.cross(&l.normal).z.atan2(-d.dot(&l.normal));
            let mut desc = l.desc;
            for (i, v) in desc.iter_mut().enumerate() {
                // Per-component frequencies in [VIEW_FREQ, 2 VIEW_FREQ) so the drift is not periodic.
                let w = VIEW_FREQ * (1.0 + (i as f64 * 0.618_034).fract());
                let drift = VIEW_DRIFT * (w * alpha + i as f64).sin();
                let noise = rng.random_range(-3.0..=3.0);
                *v = (f64::from(*v) + drift + noise).round().clamp(0.0, 255.0) as u8;
            }
            descs.push(Sift(desc));
        }
        for _ in 0..clutter {
            kps.push(kp(
                rng.random_range(0.0..1024.0),
                rng.random_range(0.0..256.0),
                3.0,
            ));
            descs.push(random_sift(&mut rng));
        }
        FeatureSet::new(kps, descs).unwrap()
    }
}

fn kp(x: f64, y: f64, s: f64) -> Keypoint {
    Keypoint {
        x: x as f32,
        y: y as f32,
        scale: s as f32,
        orientation: 0.0,
        response: 1.0,
        octave: 0,
    }
}

/// A descriptor with random components.
pub fn random_sift(rng: &mut ChaCha8Rng) -> Sift {
    let mut d = [0u8; 128];
    for v in d.iter_mut() {
        *v = rng.random_range(0..=255u8);
    }
    Sift(d)
}

/// A view of an unrelated place: `n` features with random descriptors.
pub fn foreign_view(seed: u64, n: usize) -> FeatureSet<Sift> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kps = (0..n)
        .map(|_| {
            kp(
                rng.random_range(0.0..1024.0),
                rng.random_range(0.0..256.0),
                3.0,
            )
        })
        .collect();
    let descs = (0..n).map(|_| random_sift(&mut rng)).collect();
    FeatureSet::new(kps, descs).unwrap()
}

/// The map: images on a 1 m grid (x = 1..9, y = 1..3), heading 0; its similarity graph.
pub struct Fixture {
    pub world: World,
    pub poses: Vec<Pose>,
    pub map: Arc<NavMap>,
}

impl Fixture {
    pub fn new() -> Fixture {
        let world = World::new(7, 30.0);
        let mut poses = Vec::new();
        for y in 1..=3 {
            for x in 1..=9 {
                poses.push(Pose::new(x as f64, y as f64, 0.0));
            }
        }
        let feats: Vec<FeatureSet<Sift>> = poses
            .iter()
            .enumerate()
            .map(|(i, p)| world.view(p, 1000 + i as u64, 30))
            .collect();
        let cam: &dyn CameraModel = &*world.camera;
        let images: Vec<ImageInput<'_>> = feats
            .iter()
            .map(|f| ImageInput::with_camera(f, cam))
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
        let map = Arc::new(NavMap::new(feats, world.camera.clone(), graph).unwrap());
        Fixture { world, poses, map }
    }

    /// Node of the map image at grid position (x, y).
    pub fn node(x: usize, y: usize) -> usize {
        (y - 1) * 9 + (x - 1)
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

/// A run of a navigator in the world.
#[derive(Debug, Clone)]
pub struct Run {
    pub steps: Vec<NavStep>,
    pub poses: Vec<Pose>,
    pub arrived: bool,
}

impl Run {
    pub fn path_length(&self) -> f64 {
        self.poses.windows(2).map(|w| w[0].distance(&w[1])).sum()
    }
    pub fn end(&self) -> Pose {
        *self.poses.last().unwrap()
    }
}

/// Drives `nav` from `start` for at most `max_steps` steps (exact odometry, `None`).
pub fn drive(world: &World, nav: &mut dyn Navigator, start: Pose, max_steps: usize) -> Run {
    let mut pose = start;
    let mut run = Run {
        steps: Vec::new(),
        poses: vec![start],
        arrived: false,
    };
    for k in 0..max_steps {
        let view = world.view(&pose, 50_000 + k as u64, 30);
        let s = nav.step(&view, None).unwrap();
        pose = pose.apply(&s.motion);
        run.poses.push(pose);
        let done = s.status == NavStatus::Arrived;
        run.steps.push(s);
        if done {
            run.arrived = true;
            break;
        }
    }
    run
}
