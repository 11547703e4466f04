//! Closed-loop navigation runs: render the robot's view, let a [`Navigator`] decide, move the
//! simulated robot, repeat.
//!
//! ```text
//! Robot pose ──World::render──▶ image ──FeatureExtractor──▶ FeatureSet ──Navigator::step──▶ Motion
//!      ▲                                                                                   │
//!      └──────────────── Robot::execute (noise, collisions, odometry) ◀──────────────────────┘
//! ```
//!
//! People can stand still in the building ([`DriveParams::people`]) or walk along with the robot
//! at fixed offsets in its frame ([`DriveParams::companions`]), so that they occlude the view the
//! whole way, as in the navigation paper's experiment with people around the robot.

use topomap_traits::{
    CameraModel, Error, FeatureExtractor, HasErrorKind, Motion, NavStatus, NavStep, Navigator,
    Result,
};

use crate::floorplan::WallSegment;
use crate::paths::clearance_to;
use crate::pose::Pose2;
use crate::render::RenderParams;
use crate::robot::Robot;
use crate::world::{Lighting, Person, Scene, World};

/// A person walking with the robot: `offset` is `[forward, left]` metres in the robot's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Companion {
    /// `[forward, left]`, metres, robot frame.
    pub offset: [f64; 2],
    /// Seed of the person's clothing texture.
    pub seed: u64,
}

/// Offsets of up to four companions, about a metre from the robot: front-left, back-right,
/// front-right, back-left.
pub const COMPANION_OFFSETS: [[f64; 2]; 4] = [[0.8, 0.7], [-0.8, -0.7], [0.8, -0.8], [-0.7, 0.8]];

/// The first `n` (at most 4) standard companions of [`COMPANION_OFFSETS`].
pub fn companions(n: usize) -> Vec<Companion> {
    COMPANION_OFFSETS
        .iter()
        .take(n)
        .enumerate()
        .map(|(i, &offset)| Companion {
            offset,
            seed: 1000 + i as u64,
        })
        .collect()
}

/// Parameters of [`drive`].
#[derive(Debug, Clone, PartialEq)]
pub struct DriveParams {
    /// Give up after this many navigator steps. Default 400.
    pub max_steps: usize,
    /// How each view is rendered.
    pub render: RenderParams,
    /// Lighting of every view.
    pub lighting: Lighting,
    /// People standing still in the building.
    pub people: Vec<Person>,
    /// People walking along with the robot.
    pub companions: Vec<Companion>,
    /// A companion is left out of a view when it would come closer than this to a wall, the robot
    /// or another person (metres, added to the person's radius). Default 0.05.
    pub person_margin: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            max_steps: 400,
            render: RenderParams::default(),
            lighting: Lighting::default(),
            people: Vec::new(),
            companions: Vec::new(),
            person_margin: 0.05,
        }
    }
}

/// What happened in a run.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveReport {
    /// Whether the navigator reported [`NavStatus::Arrived`].
    pub arrived: bool,
    /// Navigator steps taken.
    pub steps: usize,
    /// True distance driven (including pushes back after collisions), metres.
    pub path_length: f64,
    /// Collisions with walls.
    pub collisions: usize,
    /// Steps in which the navigator relocalized globally.
    pub relocalizations: usize,
    /// Steps with [`NavStatus::Lost`].
    pub lost_steps: usize,
    /// Steps without a measured heading.
    pub failed_headings: usize,
    /// Companions left out of a view because they did not fit (summed over views).
    pub companions_skipped: usize,
    /// True poses, start first.
    pub trajectory: Vec<Pose2>,
    /// Every navigator step.
    pub nav: Vec<NavStep>,
}

impl DriveReport {
    /// The final true pose.
    pub fn end(&self) -> Option<Pose2> {
        self.trajectory.last().copied()
    }
}

/// The people in the view from `pose`: the standing ones, plus every companion that fits.
/// Returns the scene and how many companions were left out.
pub fn scene_around(
    pose: &Pose2,
    walls: &[WallSegment],
    params: &DriveParams,
) -> (Vec<Person>, usize) {
    let mut people = params.people.clone();
    let (s, c) = pose.theta.sin_cos();
    let mut skipped = 0;
    for comp in &params.companions {
        let [f, l] = comp.offset;
        let p = [pose.x + f * c - l * s, pose.y + f * s + l * c];
        let person = Person::new(p, comp.seed);
        let need = person.radius + params.person_margin;
        let fits = p[0].is_finite()
            && p[1].is_finite()
            && clearance_to(walls, p) >= need
            && pose.distance(&Pose2::new(p[0], p[1], 0.0)) >= need
            && people
                .iter()
                .all(|q| (q.position[0] - p[0]).hypot(q.position[1] - p[1]) >= need + q.radius);
        if fits {
            people.push(person);
        } else {
            skipped += 1;
        }
    }
    (people, skipped)
}

/// Drives `robot` with `navigator` until it arrives or `params.max_steps` steps are taken.
///
/// Each step renders the view from the robot's true pose through `camera` (with the standing
/// people, the companions that fit and the lighting), extracts features, asks the navigator for a
/// command and executes it; the robot's odometry reading is passed to the next step. A run that
/// does not arrive is not an error: the report says so.
///
/// Errors: render, extraction, navigator and robot errors (a navigator command the robot rejects
/// names the step); `params.max_steps` 0.
pub fn drive(
    world: &World,
    robot: &mut Robot,
    camera: &dyn CameraModel,
    extractor: &dyn FeatureExtractor,
    navigator: &mut dyn Navigator,
    params: &DriveParams,
) -> Result<DriveReport> {
    if params.max_steps == 0 {
        return Err(Error::invalid("a drive needs max_steps ≥ 1"));
    }
    let walls = world.plan().walls();
    let mut report = DriveReport {
        arrived: false,
        steps: 0,
        path_length: 0.0,
        collisions: 0,
        relocalizations: 0,
        lost_steps: 0,
        failed_headings: 0,
        companions_skipped: 0,
        trajectory: vec![robot.pose()],
        nav: Vec::new(),
    };
    let mut odometry: Option<Motion> = None;
    let start_length = robot.path_length();
    let start_collisions = robot.collisions();
    for step in 0..params.max_steps {
        let pose = robot.pose();
        let (people, skipped) = scene_around(&pose, &walls, params);
        report.companions_skipped += skipped;
        let scene = Scene {
            people,
            lighting: params.lighting,
        };
        let view = world.render(&pose, camera, &scene, &params.render)?;
        let features = extractor.extract(&view.image)?;
        let decision = navigator.step(&features, odometry.as_ref())?;
        report.steps += 1;
        report.relocalizations += usize::from(decision.relocalized);
        report.lost_steps += usize::from(decision.status == NavStatus::Lost);
        report.failed_headings += usize::from(decision.measured_heading.is_none());
        let status = decision.status;
        let motion = decision.motion;
        report.nav.push(decision);
        if status == NavStatus::Arrived {
            report.arrived = true;
            break;
        }
        let outcome = robot.execute(&motion).map_err(|e| {
            Error::new(
                e.kind(),
                format!(
                    "step {step}: the navigator's command {motion:?}: {}",
                    e.message()
                ),
            )
        })?;
        odometry = Some(outcome.odometry);
        report.trajectory.push(outcome.pose);
    }
    report.path_length = robot.path_length() - start_length;
    report.collisions = robot.collisions() - start_collisions;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::floorplan::FloorPlan;
    use crate::pose::wrap_angle;
    use crate::render::default_panorama;
    use crate::robot::RobotParams;
    use crate::world::WorldParams;
    use topomap_traits::{FeatureSet, GrayImage, Keypoint, Sift};

    /// Counts the bright pixels as its "features" (no descriptors) so the test needs no SIFT.
    struct CountExtractor;
    impl FeatureExtractor for CountExtractor {
        fn name(&self) -> &str {
            "count"
        }
        fn extract(&self, image: &GrayImage) -> Result<FeatureSet> {
            let n = image.pixels().iter().filter(|&&v| v > 0.99).count().min(3);
            let kp = vec![
                Keypoint {
                    x: 1.0,
                    y: 1.0,
                    scale: 1.0,
                    orientation: 0.0,
                    response: 1.0,
                    octave: 0,
                };
                n
            ];
            FeatureSet::new(kp, vec![Sift([0; 128]); n])
        }
    }

    /// Drives towards a fixed point by dead reckoning from a known start; arrives within 0.2 m.
    struct DeadReckoning {
        pose: Pose2,
        goal: [f64; 2],
        views: usize,
    }
    impl Navigator for DeadReckoning {
        fn name(&self) -> &str {
            "dead-reckoning"
        }
        fn step(&mut self, _view: &FeatureSet<Sift>, odometry: Option<&Motion>) -> Result<NavStep> {
            if let Some(m) = odometry {
                self.pose.theta = wrap_angle(self.pose.theta + m.turn);
                let a = self.pose.theta + m.direction;
                self.pose.x += m.distance * a.cos();
                self.pose.y += m.distance * a.sin();
            }
            self.views += 1;
            let d = self
                .pose
                .distance(&Pose2::new(self.goal[0], self.goal[1], 0.0));
            let heading = self.pose.bearing_to(self.goal);
            let arrived = d < 0.2;
            Ok(NavStep {
                status: if arrived {
                    NavStatus::Arrived
                } else {
                    NavStatus::Driving
                },
                location: None,
                subgoal: None,
                similarity: 0.0,
                measured_heading: Some(heading),
                heading: Some(heading),
                relocalized: false,
                motion: if arrived {
                    Motion::STOP
                } else {
                    Motion {
                        turn: heading,
                        direction: 0.0,
                        distance: d.min(0.5),
                    }
                },
            })
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn a_run_ends_at_the_goal_and_reports_its_length() {
        let plan = FloorPlan::office();
        let world = World::new(&plan, &WorldParams::default()).unwrap();
        let start = Pose2::new(2.0, 1.0, 0.0);
        let mut robot = Robot::new(&plan, start, RobotParams::default(), 1).unwrap();
        let mut nav = DeadReckoning {
            pose: start,
            goal: [6.0, 1.0],
            views: 0,
        };
        let camera = default_panorama().unwrap();
        let params = DriveParams {
            companions: companions(2),
            render: RenderParams {
                supersample: 1,
                ..RenderParams::default()
            },
            ..DriveParams::default()
        };
        let report = drive(
            &world,
            &mut robot,
            &camera,
            &CountExtractor,
            &mut nav,
            &params,
        )
        .unwrap();
        assert!(report.arrived);
        assert_eq!(report.steps, nav.views);
        assert_eq!(report.trajectory.len(), report.steps);
        let end = report.end().unwrap();
        assert!(
            (end.x - 6.0).abs() < 0.2 && (end.y - 1.0).abs() < 1e-9,
            "{end:?}"
        );
        assert!((report.path_length - (end.x - 2.0)).abs() < 1e-9);
        assert_eq!(report.collisions, 0);
        // At y = 1 facing east, both companions (0.7 m to either side) are 0.3 m from the corridor
        // walls, enough for radius 0.25 + margin 0.05.
        assert_eq!(report.companions_skipped, 0);
    }

    #[test]
    fn companions_that_do_not_fit_are_left_out() {
        let plan = FloorPlan::office();
        let walls = plan.walls();
        // Facing east in the corridor at y = 0.5: the right-hand companions (y ≈ −0.2) are outside.
        let pose = Pose2::new(5.0, 0.5, 0.0);
        let params = DriveParams {
            companions: companions(4),
            ..DriveParams::default()
        };
        let (people, skipped) = scene_around(&pose, &walls, &params);
        assert_eq!(people.len() + skipped, 4);
        assert_eq!(skipped, 2);
        for p in &people {
            assert!(p.position[1] > 0.5);
        }
    }

    #[test]
    fn zero_steps_is_an_error() {
        let plan = FloorPlan::office();
        let world = World::new(&plan, &WorldParams::default()).unwrap();
        let mut robot =
            Robot::new(&plan, Pose2::new(2.0, 1.0, 0.0), RobotParams::default(), 1).unwrap();
        let mut nav = DeadReckoning {
            pose: Pose2::new(2.0, 1.0, 0.0),
            goal: [6.0, 1.0],
            views: 0,
        };
        let params = DriveParams {
            max_steps: 0,
            ..DriveParams::default()
        };
        let e = drive(
            &world,
            &mut robot,
            &default_panorama().unwrap(),
            &CountExtractor,
            &mut nav,
            &params,
        )
        .unwrap_err();
        assert_eq!(e.kind(), topomap_traits::ErrorKind::InvalidParameter);
    }
}
