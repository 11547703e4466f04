//! Conformance suite for [`Navigator`]: a synthetic room the robot drives in, the map images taken
//! in it, one property function per statement of the trait's contract, and the
//! [`navigator_conformance!`](crate::navigator_conformance) macro.
//!
//! The room ([`Room`]) is 10 m × 4 m with textured walls: landmarks with random SIFT-like
//! descriptors, visible at apparent sizes of 3–6 px and within 60° of the wall normal, whose
//! descriptors drift with the viewing direction (so, as with a real detector, the features seen
//! change with the position). The robot carries a 1024×256 cylindrical panorama
//! ([`SyntheticPanorama::STANDARD`]) 1.2 m above the floor. The map ([`NavWorld`]) has 27 images
//! on a 1 m grid (x = 1…9 m, y = 1…3 m, heading 0); node `(y − 1)·9 + (x − 1)` is the image at
//! `(x, y)`. How a navigator turns those images into its map (which graph, which matcher) is the
//! implementation's business: the macro hands the world to a closure that builds the navigator.
//!
//! Motions are executed exactly ([`Pose::apply`]; the robot stops 0.1 m before a wall), and the
//! navigator gets no odometry (`None`: the command was executed).
//!
//! ```no_run
//! use topomap_conformance::navigator::{NavWorld, NavigatorBounds};
//! use topomap_conformance::topomap_traits::Navigator;
//! # fn my_navigator(world: &NavWorld, goal: usize) -> Box<dyn Navigator> { unimplemented!() }
//! // `my_navigator(world, goal)` builds your navigator to map node `goal` from the world's
//! // map images (`world.features`, `world.camera`).
//! topomap_conformance::navigator_conformance!(
//!     my_navigator_suite,
//!     |world: &NavWorld, goal: usize| my_navigator(world, goal),
//!     NavigatorBounds::standard(5f64.to_radians())
//! );
//! # fn main() {}
//! ```

use std::sync::Arc;

use nalgebra::{Matrix3, Rotation3, Vector3};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{
    CameraModel, ErrorKind, FeatureSet, HasErrorKind, Keypoint, Motion, NavStatus, NavStep,
    Navigator, Sift, wrap_angle,
};

use crate::scene::SyntheticPanorama;

/// Items the [`navigator_conformance!`](crate::navigator_conformance) macro refers to; not a public
/// API.
#[doc(hidden)]
pub mod __private {
    pub use topomap_traits::Navigator;
}

/// Camera height above the floor, metres.
pub const CAMERA_HEIGHT: f64 = 1.2;
/// Room size (x, y), metres.
pub const ROOM: [f64; 2] = [10.0, 4.0];
/// Wall height, metres.
pub const WALL_HEIGHT: f64 = 2.5;
/// Landmarks per square metre of wall.
pub const LANDMARK_DENSITY: f64 = 30.0;
/// Clutter features (random descriptors) added to every view.
pub const CLUTTER: usize = 30;
/// Amplitude of the descriptor drift with the viewing direction (descriptor units).
const VIEW_DRIFT: f64 = 80.0;
/// Base frequency of the drift, per radian of viewing direction.
const VIEW_FREQ: f64 = 4.0;
/// Seed of the standard room.
pub const ROOM_SEED: u64 = 7;

/// A pose on the floor: x east, y north (metres), heading `theta` counter-clockwise from +x
/// (radians). The camera looks along the heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// East, metres.
    pub x: f64,
    /// North, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from +x.
    pub theta: f64,
}

impl Pose {
    /// A pose.
    pub fn new(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    /// The camera's axes (x right, y down, z forward) in the world (x east, y north, z up).
    fn camera_to_world(&self) -> Rotation3<f64> {
        let (s, c) = self.theta.sin_cos();
        Rotation3::from_matrix_unchecked(Matrix3::new(s, 0.0, c, -c, 0.0, s, 0.0, -1.0, 0.0))
    }

    /// Distance on the floor to `o`, metres.
    pub fn distance(&self, o: &Pose) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }

    /// The direction towards `o` in the robot frame (counter-clockwise from the heading), wrapped
    /// into `(−π, π]`.
    pub fn bearing_to(&self, o: &Pose) -> f64 {
        wrap_angle((o.y - self.y).atan2(o.x - self.x) - self.theta)
    }

    /// Executes a motion command exactly (turn, then travel), stopping 0.1 m before the walls.
    pub fn apply(&self, m: &Motion) -> Pose {
        let theta = wrap_angle(self.theta + m.turn);
        let a = theta + m.direction;
        let x = (self.x + m.distance * a.cos()).clamp(0.1, ROOM[0] - 0.1);
        let y = (self.y + m.distance * a.sin()).clamp(0.1, ROOM[1] - 0.1);
        Pose { x, y, theta }
    }
}

#[derive(Debug, Clone)]
struct Landmark {
    p: Vector3<f64>,
    normal: Vector3<f64>,
    size: f64,
    desc: [u8; 128],
}

/// The room: landmarks on its four walls and the robot's camera.
#[derive(Debug, Clone)]
pub struct Room {
    landmarks: Vec<Landmark>,
    /// The robot's camera (and the map's).
    pub camera: Arc<SyntheticPanorama>,
}

impl Room {
    /// A room with `density` landmarks per square metre of wall, placed by `seed`.
    pub fn new(seed: u64, density: f64) -> Room {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (ROOM[0], ROOM[1]);
        // (start, direction along the wall, inward normal, length)
        let walls = [
            (Vector3::zeros(), Vector3::x(), Vector3::y(), w),
            (Vector3::new(0.0, h, 0.0), Vector3::x(), -Vector3::y(), w),
            (Vector3::zeros(), Vector3::y(), Vector3::x(), h),
            (Vector3::new(w, 0.0, 0.0), Vector3::y(), -Vector3::x(), h),
        ];
        let mut landmarks = Vec::new();
        for (start, along, normal, len) in walls {
            let n = (density * len * WALL_HEIGHT).round() as usize;
            for _ in 0..n {
                let p = start
                    + along * rng.random_range(0.0..len)
                    + Vector3::z() * rng.random_range(0.0..WALL_HEIGHT);
                let desc = random_sift(&mut rng).0;
                landmarks.push(Landmark {
                    p,
                    normal,
                    size: rng.random_range(0.02..0.12),
                    desc,
                });
            }
        }
        Room {
            landmarks,
            camera: Arc::new(SyntheticPanorama::STANDARD),
        }
    }

    /// The features of the panorama at `pose`: landmarks whose apparent size is 3–6 px, seen at
    /// less than 60° from the wall normal, inside the image; pixel noise ±0.3 px, descriptor noise
    /// ±3 per component (drawn from `seed`); `clutter` extra features with random descriptors.
    pub fn view(&self, pose: &Pose, seed: u64, clutter: usize) -> FeatureSet<Sift> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED);
        let r = pose.camera_to_world().inverse();
        let c = Vector3::new(pose.x, pose.y, CAMERA_HEIGHT);
        let cam = &*self.camera;
        let (w, h) = (f64::from(cam.width), f64::from(cam.height));
        let (mut kps, mut descs) = (Vec::new(), Vec::new());
        for l in &self.landmarks {
            let d = l.p - c;
            let dist = d.norm();
            let size_px = cam.focal_v * l.size / dist;
            if !(3.0..=6.0).contains(&size_px) || (-d).dot(&l.normal) / dist < 0.5 {
                continue;
            }
            let Some(px) = cam.project(&(r * d)) else {
                continue;
            };
            if !(px.y >= 0.0 && px.y < h) {
                continue;
            }
            let x = (px.x + rng.random_range(-0.3..0.3)).rem_euclid(w);
            let y = px.y + rng.random_range(-0.3..0.3);
            kps.push(keypoint(x, y, size_px));
            // The descriptor drifts with the viewing direction (an affine change of the patch), so
            // views more than ~25° apart do not match.
            let alpha = d.cross(&l.normal).z.atan2(-d.dot(&l.normal));
            let mut desc = l.desc;
            for (i, v) in desc.iter_mut().enumerate() {
                // Per-component frequencies in [VIEW_FREQ, 2 VIEW_FREQ): the drift is not periodic.
                let f = VIEW_FREQ * (1.0 + (i as f64 * 0.618_034).fract());
                let drift = VIEW_DRIFT * (f * alpha + i as f64).sin();
                let noise = rng.random_range(-3.0..=3.0);
                *v = (f64::from(*v) + drift + noise).round().clamp(0.0, 255.0) as u8;
            }
            descs.push(Sift(desc));
        }
        let (k, d) = random_features(&mut rng, clutter, w, h);
        kps.extend(k);
        descs.extend(d);
        features(kps, descs)
    }
}

/// A keypoint at `(x, y)` of scale `s`, orientation 0.
fn keypoint(x: f64, y: f64, s: f64) -> Keypoint {
    Keypoint {
        x: x as f32,
        y: y as f32,
        scale: s as f32,
        orientation: 0.0,
        response: 1.0,
        octave: 0,
    }
}

/// A descriptor with uniformly random components.
fn random_sift(rng: &mut ChaCha8Rng) -> Sift {
    let mut d = [0u8; 128];
    for v in d.iter_mut() {
        *v = rng.random_range(0..=255u8);
    }
    Sift(d)
}

/// `n` features at random places of a `w × h` image with random descriptors (each keypoint drawn
/// before its descriptor).
fn random_features(rng: &mut ChaCha8Rng, n: usize, w: f64, h: f64) -> (Vec<Keypoint>, Vec<Sift>) {
    (0..n)
        .map(|_| {
            let k = keypoint(rng.random_range(0.0..w), rng.random_range(0.0..h), 3.0);
            (k, random_sift(rng))
        })
        .unzip()
}

/// Keypoints and descriptors pushed in pairs make a feature set.
#[allow(clippy::expect_used)] // equal lengths by construction
fn features(kps: Vec<Keypoint>, descs: Vec<Sift>) -> FeatureSet<Sift> {
    FeatureSet::new(kps, descs).expect("one descriptor per keypoint")
}

/// A view of an unrelated place: `n` features with random descriptors (a failed localization).
pub fn foreign_view(seed: u64, n: usize) -> FeatureSet<Sift> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kps = (0..n)
        .map(|_| {
            keypoint(
                rng.random_range(0.0..1024.0),
                rng.random_range(0.0..256.0),
                3.0,
            )
        })
        .collect();
    let descs = (0..n).map(|_| random_sift(&mut rng)).collect();
    features(kps, descs)
}

/// A view without features.
pub fn empty_view() -> FeatureSet<Sift> {
    features(Vec::new(), Vec::new())
}

/// The room and the map images taken in it.
#[derive(Debug, Clone)]
pub struct NavWorld {
    /// The room.
    pub room: Room,
    /// The map images' poses (node `i` was taken at `poses[i]`).
    pub poses: Vec<Pose>,
    /// The map images' features (in the pixels of `camera`).
    pub features: Vec<FeatureSet<Sift>>,
    /// The camera of the map and the robot.
    pub camera: Arc<dyn CameraModel>,
}

impl NavWorld {
    /// The standard world: room seed [`ROOM_SEED`], [`LANDMARK_DENSITY`], 27 map images on a 1 m
    /// grid, heading 0, each with [`CLUTTER`] clutter features.
    pub fn standard() -> NavWorld {
        let room = Room::new(ROOM_SEED, LANDMARK_DENSITY);
        let mut poses = Vec::new();
        for y in 1..=3 {
            for x in 1..=9 {
                poses.push(Pose::new(f64::from(x), f64::from(y), 0.0));
            }
        }
        let features = poses
            .iter()
            .enumerate()
            .map(|(i, p)| room.view(p, 1000 + i as u64, CLUTTER))
            .collect();
        let camera: Arc<dyn CameraModel> = room.camera.clone();
        NavWorld {
            room,
            poses,
            features,
            camera,
        }
    }

    /// The node of the map image at grid position `(x, y)`, x in 1…9, y in 1…3.
    pub fn node(x: usize, y: usize) -> usize {
        (y - 1) * 9 + (x - 1)
    }

    /// The view at `pose` at step `k` of a run (the noise depends on `k`).
    pub fn view_at(&self, pose: &Pose, k: usize) -> FeatureSet<Sift> {
        self.room.view(pose, 50_000 + k as u64, CLUTTER)
    }
}

/// What a navigator promises, and the runs it is held to.
#[derive(Debug, Clone, PartialEq)]
pub struct NavigatorBounds {
    /// Largest `|turn|` of a command, radians.
    pub max_turn: f64,
    /// Largest distance of a command, metres.
    pub max_distance: f64,
    /// Steps a run may take before it must have arrived.
    pub max_steps: usize,
    /// How close to the goal image's position a run must end, metres.
    pub goal_tolerance: f64,
    /// The driven path may be at most `path_factor × straight + 1 m`.
    pub path_factor: f64,
    /// Start poses and goal nodes of the runs.
    pub runs: Vec<(Pose, usize)>,
}

impl NavigatorBounds {
    /// The standard runs (four start poses across the room, facing four ways, to goals 3–7 m away),
    /// 200 steps, 0.5 m at the goal, paths at most twice the straight line plus 1 m, commands of at
    /// most 0.5 m and `max_turn` radians.
    pub fn standard(max_turn: f64) -> NavigatorBounds {
        NavigatorBounds {
            max_turn,
            max_distance: 0.5,
            max_steps: 200,
            goal_tolerance: 0.5,
            path_factor: 2.0,
            runs: vec![
                (Pose::new(1.2, 1.1, 0.0), NavWorld::node(8, 3)),
                (Pose::new(8.7, 2.9, 2.5), NavWorld::node(2, 1)),
                (Pose::new(5.3, 1.4, -1.5), NavWorld::node(9, 2)),
                (
                    Pose::new(2.4, 2.6, std::f64::consts::PI),
                    NavWorld::node(6, 1),
                ),
            ],
        }
    }
}

/// A run of a navigator in the room.
#[derive(Debug, Clone)]
pub struct Run {
    /// The navigator's steps.
    pub steps: Vec<NavStep>,
    /// The robot's poses: the start, then one per step.
    pub poses: Vec<Pose>,
    /// Whether a step reported [`NavStatus::Arrived`] (the run stops there).
    pub arrived: bool,
}

impl Run {
    /// Length of the driven path, metres.
    pub fn path_length(&self) -> f64 {
        self.poses.windows(2).map(|w| w[0].distance(&w[1])).sum()
    }

    /// The last pose.
    pub fn end(&self) -> Pose {
        self.poses
            .last()
            .copied()
            .unwrap_or(Pose::new(0.0, 0.0, 0.0))
    }
}

/// Drives `nav` from `start` until it arrives or for `max_steps` steps, executing every command
/// exactly; `first_step` numbers the first view (its noise). A step that fails is a test failure.
pub fn drive(
    world: &NavWorld,
    nav: &mut dyn Navigator,
    start: Pose,
    first_step: usize,
    max_steps: usize,
) -> Result<Run, TestCaseError> {
    let mut pose = start;
    let mut run = Run {
        steps: Vec::new(),
        poses: vec![start],
        arrived: false,
    };
    for k in 0..max_steps {
        let view = world.view_at(&pose, first_step + k);
        let s = nav
            .step(&view, None)
            .map_err(|e| TestCaseError::fail(format!("{}: step {k} failed: {e}", nav.name())))?;
        pose = pose.apply(&s.motion);
        run.poses.push(pose);
        let done = s.status == NavStatus::Arrived;
        run.steps.push(s);
        if done {
            run.arrived = true;
            break;
        }
    }
    Ok(run)
}

/// Contract statement `commands_within_limits`: every command is valid ([`Motion::is_valid`]),
/// turns at most `max_turn` and travels at most `max_distance`; an `Arrived` step commands
/// [`Motion::STOP`].
pub fn commands_within_limits(
    name: &str,
    steps: &[NavStep],
    bounds: &NavigatorBounds,
) -> Result<(), TestCaseError> {
    for (k, s) in steps.iter().enumerate() {
        let m = &s.motion;
        prop_assert!(m.is_valid(), "{name}: step {k} commands {m:?}");
        prop_assert!(
            m.turn.abs() <= bounds.max_turn + 1e-12,
            "{name}: step {k} turns {:.4} rad, limit {:.4}",
            m.turn,
            bounds.max_turn
        );
        prop_assert!(
            m.distance <= bounds.max_distance + 1e-12,
            "{name}: step {k} travels {:.3} m, limit {:.3}",
            m.distance,
            bounds.max_distance
        );
        if s.status == NavStatus::Arrived {
            prop_assert_eq!(
                *m,
                Motion::STOP,
                "{}: arrived at step {} but moves",
                name,
                k
            );
        }
    }
    Ok(())
}

/// Checks that a run arrived near `goal` on a path not much longer than the straight line.
fn check_arrival(
    name: &str,
    run: &Run,
    start: &Pose,
    goal: &Pose,
    bounds: &NavigatorBounds,
) -> Result<(), TestCaseError> {
    let straight = start.distance(goal);
    let (end, path) = (run.end().distance(goal), run.path_length());
    prop_assert!(
        run.arrived,
        "{name}: did not arrive in {} steps (ended {end:.2} m from the goal)",
        bounds.max_steps
    );
    prop_assert!(
        end <= bounds.goal_tolerance,
        "{name}: arrived {end:.2} m from the goal (tolerance {:.2} m)",
        bounds.goal_tolerance
    );
    prop_assert!(
        path <= bounds.path_factor * straight + 1.0,
        "{name}: drove {path:.2} m for a straight line of {straight:.2} m"
    );
    commands_within_limits(name, &run.steps, bounds)
}

/// Builds the navigator of a run: the goal must be a map node.
fn goal_pose(world: &NavWorld, goal: usize) -> Result<Pose, TestCaseError> {
    world
        .poses
        .get(goal)
        .copied()
        .ok_or_else(|| TestCaseError::fail(format!("goal node {goal} is not in the map")))
}

/// Run `k` of the bounds (the first when there are fewer): its start and goal.
fn run_of(bounds: &NavigatorBounds, k: usize) -> Result<(Pose, usize), TestCaseError> {
    bounds
        .runs
        .get(k)
        .or(bounds.runs.first())
        .copied()
        .ok_or_else(|| TestCaseError::fail("no runs to test"))
}

/// Contract statement `reaches_the_goal`: from each start of `bounds.runs` the navigator reports
/// [`NavStatus::Arrived`] within `max_steps`, ending within `goal_tolerance` of the goal image's
/// position on a path of at most `path_factor × straight + 1 m`, with every command within limits.
pub fn reaches_the_goal(
    world: &NavWorld,
    make: &dyn Fn(&NavWorld, usize) -> Box<dyn Navigator>,
    bounds: &NavigatorBounds,
) -> Result<(), TestCaseError> {
    prop_assert!(!bounds.runs.is_empty(), "no runs to test");
    for (i, &(start, goal)) in bounds.runs.iter().enumerate() {
        let mut nav = make(world, goal);
        let run = drive(world, &mut *nav, start, 0, bounds.max_steps)?;
        let name = format!("{} run {i} to node {goal}", nav.name());
        check_arrival(&name, &run, &start, &goal_pose(world, goal)?, bounds)?;
    }
    Ok(())
}

/// Contract statement `arrived_is_sticky`: once arrived, every later step (a view of elsewhere, a
/// foreign view, an empty view) returns `Arrived` and [`Motion::STOP`]; after
/// [`reset`](Navigator::reset), a view of the start is not `Arrived` any more.
pub fn arrived_is_sticky(
    world: &NavWorld,
    make: &dyn Fn(&NavWorld, usize) -> Box<dyn Navigator>,
    bounds: &NavigatorBounds,
) -> Result<(), TestCaseError> {
    let (start, goal) = run_of(bounds, 0)?;
    let mut nav = make(world, goal);
    let run = drive(world, &mut *nav, start, 0, bounds.max_steps)?;
    prop_assert!(run.arrived, "{}: did not arrive", nav.name());
    for view in [world.view_at(&start, 7), foreign_view(3, 100), empty_view()] {
        let s = nav.step(&view, None);
        prop_assert!(
            s.is_ok(),
            "{}: a step after arriving failed: {:?}",
            nav.name(),
            s.err()
        );
        let Ok(s) = s else { return Ok(()) };
        prop_assert_eq!(
            s.status,
            NavStatus::Arrived,
            "{}: arrival forgotten",
            nav.name()
        );
        prop_assert_eq!(
            s.motion,
            Motion::STOP,
            "{}: moves after arriving",
            nav.name()
        );
    }
    nav.reset();
    let s = nav.step(&world.view_at(&start, 1), None);
    prop_assert!(
        s.is_ok(),
        "{}: a step after reset failed: {:?}",
        nav.name(),
        s.err()
    );
    let Ok(s) = s else { return Ok(()) };
    prop_assert!(
        s.status != NavStatus::Arrived,
        "{}: still arrived after reset, at the start {:.1} m from the goal",
        nav.name(),
        start.distance(&goal_pose(world, goal)?)
    );
    Ok(())
}

/// Contract statement `recovers_after_a_failed_localization`: localized at the start, then given
/// `failures` views that match nothing (alternately empty and foreign), the navigator neither fails
/// nor claims to have arrived; given views of the room again it localizes (a step with a
/// `location`) and still reaches the goal within the bounds.
pub fn recovers_after_a_failed_localization(
    world: &NavWorld,
    make: &dyn Fn(&NavWorld, usize) -> Box<dyn Navigator>,
    bounds: &NavigatorBounds,
    failures: usize,
) -> Result<(), TestCaseError> {
    let (start, goal) = run_of(bounds, 1)?;
    let mut nav = make(world, goal);
    let name = nav.name().to_string();
    let first = drive(world, &mut *nav, start, 0, 1)?;
    let mut pose = first.end();
    let mut steps = first.steps;
    for k in 0..failures {
        let view = if k % 2 == 0 {
            empty_view()
        } else {
            foreign_view(k as u64, 200)
        };
        let s = nav.step(&view, None);
        prop_assert!(
            s.is_ok(),
            "{name}: failed view {k} is an error: {:?}",
            s.err()
        );
        let Ok(s) = s else { return Ok(()) };
        prop_assert!(
            s.status != NavStatus::Arrived,
            "{name}: arrived on a view that matches nothing"
        );
        pose = pose.apply(&s.motion);
        steps.push(s);
    }
    let rest = drive(world, &mut *nav, pose, 1000, bounds.max_steps)?;
    prop_assert!(
        rest.steps.iter().any(|s| s.location.is_some()),
        "{name}: never localized again after {failures} failed views"
    );
    let mut run = rest;
    run.poses.insert(0, start);
    steps.extend(run.steps);
    run.steps = steps;
    let what = format!("{name} after {failures} failed views");
    check_arrival(&what, &run, &start, &goal_pose(world, goal)?, bounds)
}

/// Contract statement `deterministic`: two navigators made alike, given the same views, take the
/// same steps; after [`reset`](Navigator::reset) a navigator replays them.
pub fn deterministic(
    world: &NavWorld,
    make: &dyn Fn(&NavWorld, usize) -> Box<dyn Navigator>,
    bounds: &NavigatorBounds,
    steps: usize,
) -> Result<(), TestCaseError> {
    let (start, goal) = run_of(bounds, 1)?;
    let (mut a, mut b) = (make(world, goal), make(world, goal));
    let ra = drive(world, &mut *a, start, 0, steps)?;
    let rb = drive(world, &mut *b, start, 0, steps)?;
    prop_assert_eq!(&ra.steps, &rb.steps, "{}: two navigators differ", a.name());
    a.reset();
    let rc = drive(world, &mut *a, start, 0, steps)?;
    prop_assert_eq!(&ra.steps, &rc.steps, "{}: reset does not replay", a.name());
    Ok(())
}

/// Contract statement `bad_views`: a view without features is not an error (the step reports no
/// heading and the navigator carries on); a view with a non-finite keypoint is an error of kind
/// [`ErrorKind::NonFinite`]; the navigator still works after it.
pub fn bad_views(
    world: &NavWorld,
    make: &dyn Fn(&NavWorld, usize) -> Box<dyn Navigator>,
    bounds: &NavigatorBounds,
) -> Result<(), TestCaseError> {
    let (start, goal) = run_of(bounds, 0)?;
    let mut nav = make(world, goal);
    let s = nav.step(&empty_view(), None);
    prop_assert!(
        s.is_ok(),
        "{}: an empty view is an error: {:?}",
        nav.name(),
        s.err()
    );
    if let Ok(s) = s {
        prop_assert!(
            s.status != NavStatus::Arrived && s.measured_heading.is_none(),
            "{}: an empty view gave {s:?}",
            nav.name()
        );
    }
    let mut kps = world.view_at(&start, 0);
    let descs = kps.descriptors().to_vec();
    let mut points = kps.keypoints().to_vec();
    if let Some(k) = points.get_mut(0) {
        k.x = f32::NAN;
    }
    kps = features(points, descs);
    match nav.step(&kps, None) {
        Ok(s) => prop_assert!(false, "{}: a NaN keypoint gave {s:?}", nav.name()),
        Err(e) => prop_assert_eq!(e.kind(), ErrorKind::NonFinite, "{}: {}", nav.name(), e),
    }
    let s = nav.step(&world.view_at(&start, 0), None);
    prop_assert!(
        s.is_ok(),
        "{}: fails after an error: {:?}",
        nav.name(),
        s.err()
    );
    Ok(())
}

/// Expands to `mod $name { … }` with one `#[test]` per [`Navigator`] contract statement, run in
/// the standard [`NavWorld`] (built once) on navigators made by the closure
/// `|world: &NavWorld, goal: usize| -> Box<dyn Navigator>` (or anything that converts into one:
/// the macro boxes the result), held to the [`NavigatorBounds`] expression:
/// `reaches_the_goal`, `arrived_is_sticky`, `recovers_after_a_failed_localization` (12 failed
/// views), `deterministic` (60 steps) and `bad_views`.
#[macro_export]
macro_rules! navigator_conformance {
    ($name:ident, $make:expr, $bounds:expr $(,)?) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            fn world() -> &'static $crate::navigator::NavWorld {
                static WORLD: ::std::sync::LazyLock<$crate::navigator::NavWorld> =
                    ::std::sync::LazyLock::new($crate::navigator::NavWorld::standard);
                &WORLD
            }

            // The closure is test code: it may unwrap its constructor's result.
            #[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
            fn make(
                world: &$crate::navigator::NavWorld,
                goal: usize,
            ) -> ::std::boxed::Box<dyn $crate::navigator::__private::Navigator> {
                let make = $make;
                let nav = make(world, goal);
                ::std::boxed::Box::new(nav)
            }

            fn bounds() -> $crate::navigator::NavigatorBounds {
                $bounds
            }

            #[test]
            fn reaches_the_goal()
            -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::navigator::reaches_the_goal(world(), &make, &bounds())
            }

            #[test]
            fn arrived_is_sticky()
            -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::navigator::arrived_is_sticky(world(), &make, &bounds())
            }

            #[test]
            fn recovers_after_a_failed_localization()
            -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::navigator::recovers_after_a_failed_localization(
                    world(),
                    &make,
                    &bounds(),
                    12,
                )
            }

            #[test]
            fn deterministic()
            -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::navigator::deterministic(world(), &make, &bounds(), 60)
            }

            #[test]
            fn bad_views()
            -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::navigator::bad_views(world(), &make, &bounds())
            }
        }
    };
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use topomap_traits::{NavStep, Result};

    /// A navigator that knows where the robot is (it reads the pose from a shared cell) and drives
    /// straight to the goal: the suite must pass it, and fail its broken variants.
    #[derive(Debug)]
    struct Oracle {
        goal: Pose,
        start: Pose,
        pose: Pose,
        arrived: bool,
        broken: Broken,
    }

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Broken {
        No,
        /// Turns by more than its limit.
        TurnsTooFar,
        /// Forgets that it arrived.
        ForgetsArrival,
        /// Accepts NaN keypoints.
        AcceptsNan,
    }

    impl Navigator for Oracle {
        fn name(&self) -> &str {
            "oracle"
        }
        fn step(&mut self, view: &FeatureSet<Sift>, _: Option<&Motion>) -> Result<NavStep> {
            if self.broken != Broken::AcceptsNan {
                view.check_finite("view")?;
            }
            let d = self.pose.distance(&self.goal);
            let was = self.arrived;
            let arrived = was || d < 0.1;
            self.arrived = arrived;
            let status = if was && self.broken == Broken::ForgetsArrival {
                // Drives on after arriving.
                NavStatus::Driving
            } else if arrived {
                NavStatus::Arrived
            } else if view.is_empty() {
                NavStatus::Lost
            } else {
                NavStatus::Driving
            };
            let motion = if status != NavStatus::Driving {
                Motion::STOP
            } else {
                let limit = if self.broken == Broken::TurnsTooFar {
                    3.0
                } else {
                    0.5
                };
                let turn = self.pose.bearing_to(&self.goal).clamp(-limit, limit);
                Motion {
                    turn,
                    direction: 0.0,
                    distance: d.clamp(0.1, 0.3),
                }
            };
            self.pose = self.pose.apply(&motion);
            Ok(NavStep {
                status,
                location: (!view.is_empty()).then_some(0),
                subgoal: None,
                similarity: 0.0,
                measured_heading: None,
                heading: None,
                relocalized: false,
                motion,
            })
        }
        fn reset(&mut self) {
            // Every property restarts from the start after a reset.
            self.arrived = false;
            self.pose = self.start;
        }
    }

    fn oracle(world: &NavWorld, goal: usize, start: Pose, broken: Broken) -> Oracle {
        Oracle {
            goal: world.poses[goal],
            start,
            pose: start,
            arrived: false,
            broken,
        }
    }

    /// The oracle reads its start from the bounds' first run (every property starts there):
    /// facing away from the goal, so that it must turn.
    fn bounds() -> NavigatorBounds {
        let mut b = NavigatorBounds::standard(0.5);
        b.runs = vec![(
            Pose::new(1.2, 1.1, std::f64::consts::PI),
            NavWorld::node(8, 3),
        )];
        b
    }

    #[test]
    fn an_oracle_passes_and_its_broken_variants_fail() {
        let world = NavWorld::standard();
        let b = bounds();
        let start = b.runs[0].0;
        let make = |broken| {
            move |w: &NavWorld, g: usize| {
                Box::new(oracle(w, g, start, broken)) as Box<dyn Navigator>
            }
        };
        reaches_the_goal(&world, &make(Broken::No), &b).unwrap();
        arrived_is_sticky(&world, &make(Broken::No), &b).unwrap();
        bad_views(&world, &make(Broken::No), &b).unwrap();
        assert!(reaches_the_goal(&world, &make(Broken::TurnsTooFar), &b).is_err());
        assert!(arrived_is_sticky(&world, &make(Broken::ForgetsArrival), &b).is_err());
        assert!(bad_views(&world, &make(Broken::AcceptsNan), &b).is_err());
        // A goal the navigator never reaches in time.
        let far = NavigatorBounds {
            max_steps: 3,
            ..b.clone()
        };
        assert!(reaches_the_goal(&world, &make(Broken::No), &far).is_err());
    }

    #[test]
    fn the_map_images_see_the_walls() {
        let world = NavWorld::standard();
        assert_eq!(world.features.len(), 27);
        for (i, f) in world.features.iter().enumerate() {
            assert!(f.len() > CLUTTER + 100, "image {i}: {} features", f.len());
        }
        assert_eq!(NavWorld::node(9, 3), 26);
    }
}
