//! Robot poses on the floor and the camera frames they carry, with ground-truth relative poses.
//!
//! World frame: x east, y north, z up, metres. A [`Pose2`] is a position on the floor and a
//! heading `theta` (radians, counter-clockwise from +x seen from above). The camera on the robot sits
//! at height `h` above the floor and uses the project's camera frame: x right, y down, z forward
//! (forward = the robot's heading). For a panorama the same frame holds: azimuth 0 is forward.

use nalgebra::{Matrix3, Point3, Rotation3, Unit, Vector3};
use serde::{Deserialize, Serialize};
use topomap_traits::RelativePose;

/// A pose on the floor: position `(x, y)` in metres and heading `theta` in radians
/// (counter-clockwise from +x, seen from above).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// East, metres.
    pub x: f64,
    /// North, metres.
    pub y: f64,
    /// Heading, radians, counter-clockwise from +x.
    pub theta: f64,
}

impl Pose2 {
    /// A pose.
    pub fn new(x: f64, y: f64, theta: f64) -> Pose2 {
        Pose2 { x, y, theta }
    }

    /// The position `[x, y]`.
    pub fn position(&self) -> [f64; 2] {
        [self.x, self.y]
    }

    /// Whether all three numbers are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }

    /// Euclidean distance between the positions, metres.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (other.x - self.x).hypot(other.y - self.y)
    }

    /// Rotation taking camera-frame vectors (x right, y down, z forward) to world vectors.
    pub fn camera_to_world(&self) -> Rotation3<f64> {
        let (s, c) = self.theta.sin_cos();
        // Columns: camera x (right), y (down), z (forward) expressed in the world.
        let m = Matrix3::new(s, 0.0, c, -c, 0.0, s, 0.0, -1.0, 0.0);
        Rotation3::from_matrix_unchecked(m)
    }

    /// The camera centre in the world for a camera `height` metres above the floor.
    pub fn camera_centre(&self, height: f64) -> Point3<f64> {
        Point3::new(self.x, self.y, height)
    }

    /// A world point in this pose's camera frame (camera `height` above the floor).
    pub fn world_to_camera(&self, point: &Point3<f64>, height: f64) -> Vector3<f64> {
        self.camera_to_world().inverse() * (point - self.camera_centre(height))
    }

    /// The ground-truth relative pose from camera A (this pose) to camera B (`other`), both at the
    /// same height: `X_B = R·X_A + t` with `t` scaled to unit length, so that
    /// [`RelativePose::ground_heading`] is the direction from A to B in A's frame and
    /// [`RelativePose::ground_yaw`] is `other.theta − self.theta` (wrapped). `None` when the two
    /// positions coincide (no direction) or a value is not finite.
    pub fn relative_pose_to(&self, other: &Pose2) -> Option<RelativePose> {
        if !(self.is_finite() && other.is_finite()) {
            return None;
        }
        let ra = self.camera_to_world();
        let rb = other.camera_to_world();
        let rotation = rb.inverse() * ra;
        let ca = Vector3::new(self.x, self.y, 0.0);
        let cb = Vector3::new(other.x, other.y, 0.0);
        let t = rb.inverse() * (ca - cb);
        let n = t.norm();
        if !(n > 1e-12) {
            return None;
        }
        Some(RelativePose {
            rotation,
            translation: Unit::new_unchecked(t / n),
        })
    }

    /// The direction (radians, counter-clockwise, relative to this pose's heading, in (−π, π])
    /// towards `p`.
    pub fn bearing_to(&self, p: [f64; 2]) -> f64 {
        wrap_angle((p[1] - self.y).atan2(p[0] - self.x) - self.theta)
    }
}

pub use topomap_traits::wrap_angle;

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn camera_axes_follow_the_heading() {
        let p = Pose2::new(1.0, 2.0, FRAC_PI_2); // facing north
        let r = p.camera_to_world();
        assert!((r * Vector3::z() - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((r * Vector3::x() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12); // right = east
        assert!((r * Vector3::y() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12); // down
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn relative_pose_heading_and_yaw_match_the_world() {
        let a = Pose2::new(0.0, 0.0, 0.3);
        let b = Pose2::new(2.0, 1.0, -0.4);
        let rel = a.relative_pose_to(&b).unwrap();
        let heading = wrap_angle(1.0f64.atan2(2.0) - 0.3);
        assert!((rel.ground_heading() - heading).abs() < 1e-12);
        assert!((rel.ground_yaw() - wrap_angle(-0.4 - 0.3)).abs() < 1e-12);
        assert!((a.bearing_to(b.position()) - heading).abs() < 1e-12);
        // A point seen by both satisfies X_B = R X_A + s t for the true scale s = |C_A − C_B|.
        let x = Point3::new(3.0, -1.0, 2.0);
        let xa = a.world_to_camera(&x, 1.2);
        let xb = b.world_to_camera(&x, 1.2);
        let s = a.distance(&b);
        let pred = rel.rotation * xa + rel.translation.into_inner() * s;
        assert!((pred - xb).norm() < 1e-9);
        assert!(a.relative_pose_to(&a).is_none());
    }
}
