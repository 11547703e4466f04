//! Motion commands, navigation steps and the [`Navigator`] trait: a controller that turns the robot's
//! current view into a motion command towards a goal node of the map.
//!
//! Robot frame: forward is the camera's +z, left is −x; angles are radians, counter-clockwise seen
//! from above (left positive), matching [`RelativePose::ground_heading`](crate::RelativePose).

use crate::{FeatureSet, Result, Sift};

/// Wraps an angle into `(−π, π]` radians; non-finite angles are returned unchanged.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if !a.is_finite() {
        return a;
    }
    let mut r = a.rem_euclid(TAU);
    if r > PI {
        r -= TAU;
    }
    r
}

/// A motion command (or an odometry reading) in the robot frame: first rotate in place by `turn`,
/// then translate `distance` metres in the direction `direction` measured from the new forward
/// axis. A differential-drive robot uses `direction = 0`; a holonomic one may move sideways.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Rotation in place, radians, counter-clockwise (left) positive.
    pub turn: f64,
    /// Direction of travel after the turn, radians from forward, counter-clockwise positive.
    pub direction: f64,
    /// Distance to travel, metres (≥ 0).
    pub distance: f64,
}

impl Motion {
    /// Standing still.
    pub const STOP: Motion = Motion {
        turn: 0.0,
        direction: 0.0,
        distance: 0.0,
    };

    /// Whether all three numbers are finite and the distance is not negative.
    pub fn is_valid(&self) -> bool {
        self.turn.is_finite()
            && self.direction.is_finite()
            && self.distance.is_finite()
            && self.distance >= 0.0
    }
}

/// What a navigator decided in one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NavStatus {
    /// On the way: follow the motion command.
    Driving,
    /// The goal is reached; the motion command is [`Motion::STOP`].
    Arrived,
    /// The view matches no map image (global localization failed); the command is a search motion
    /// or [`Motion::STOP`].
    Lost,
}

/// One step of a navigator: the decision, the nodes and headings behind it, and the command.
#[derive(Debug, Clone, PartialEq)]
pub struct NavStep {
    /// What the navigator decided.
    pub status: NavStatus,
    /// The map node the robot is believed to be at (the best-matching node), when known.
    pub location: Option<usize>,
    /// The node steered towards in this step (subgoal or waypoint).
    pub subgoal: Option<usize>,
    /// Similarity of the current view to the subgoal.
    pub similarity: f64,
    /// The heading towards the subgoal measured in this step (radians, robot frame), when the
    /// relative pose could be estimated.
    pub measured_heading: Option<f64>,
    /// The heading actually steered by (after filtering and limits), radians, robot frame.
    pub heading: Option<f64>,
    /// Whether the navigator relocalized globally in this step.
    pub relocalized: bool,
    /// The motion command to execute.
    pub motion: Motion,
}

/// A navigation controller: given the current view, decides where to go next.
///
/// Contract:
/// - `step` never panics on input; a view with too few features is not an error (the navigator
///   reports a failed heading and carries on), a feature set with non-finite keypoints is.
/// - Once a step returns [`NavStatus::Arrived`], later steps return `Arrived` with
///   [`Motion::STOP`] until [`reset`](Navigator::reset).
/// - The same map, parameters, seed and sequence of views give the same steps.
pub trait Navigator: Send {
    /// A short name ("subgoal", "waypoint").
    fn name(&self) -> &str;

    /// One control step. `view` are the features of the current image (in the pixels of the
    /// navigator's camera); `odometry` is the motion the robot measured since the previous step
    /// (`None`: assume the previous command was executed exactly).
    fn step(&mut self, view: &FeatureSet<Sift>, odometry: Option<&Motion>) -> Result<NavStep>;

    /// Forgets the robot's location and filters, keeping the map and the goal.
    fn reset(&mut self);
}

/// A boxed navigator is a navigator (so factories may return `Box<dyn Navigator>`).
impl<N: Navigator + ?Sized> Navigator for Box<N> {
    fn name(&self) -> &str {
        (**self).name()
    }

    fn step(&mut self, view: &FeatureSet<Sift>, odometry: Option<&Motion>) -> Result<NavStep> {
        (**self).step(view, odometry)
    }

    fn reset(&mut self) {
        (**self).reset()
    }
}
