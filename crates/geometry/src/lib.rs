//! # topomap-geometry
//!
//! Camera models (pixel ⇄ bearing), two-view minimal and non-minimal solvers, residuals, essential
//! matrix decomposition with cheirality, and ground-plane headings.
//!
//! ```text
//! pixels ──CameraModel::bearing──▶ bearings ──solvers──▶ E (5-point, 8-point, planar 4-point)
//! pixels ─────────────────────────────────────solvers──▶ F (8-point), H (4-point DLT)
//! E ──pose::decompose_essential + cheirality──▶ RelativePose ──▶ heading, yaw, C = −Rᵀt
//! ```
//!
//! ## Conventions (used everywhere in topomap)
//! - Camera frame: x right, y down, z forward. A bearing is a unit vector in this frame. Panoramic
//!   models use the same frame, so yaw is a rotation about −y.
//! - Pixels are `(column, row)`, the centre of the top-left pixel at `(0, 0)`.
//! - Epipolar constraint: `b_Bᵀ E b_A = 0` (bearings), `p_Bᵀ F p_A = 0` (homogeneous pixels);
//!   homography: `p_B ∝ H p_A`.
//! - Relative pose `(R, t)` maps a point in A's frame to B's frame, `X_B = R·X_A + t`, `|t| = 1`, and
//!   `E = [t]× R`. The direction from A towards B, in A's frame, is `C = −Rᵀt`.
//! - Ground plane (robot on a flat floor, cameras' y axis along gravity): angles are measured from A's
//!   forward direction (+z), counter-clockwise seen from above. The heading towards B is
//!   `φ = atan2(−C_x, C_z)`, which is the robot-frame `atan2(t_y, t_x)` with the robot's x forward and
//!   y left.
//! - Residual units: solvers on pixels return pixel residuals (Sampson distance for F, symmetric
//!   transfer distance for H); solvers on bearings return angles in radians (a first-order angular
//!   Sampson error on the sphere).
#![deny(missing_docs)]

pub mod camera;
pub mod camera_spec;
pub mod eight_point;
pub mod five_point;
pub mod homography;
pub mod planar;
pub mod pose;
pub mod residual;

mod error;
pub use error::GeometryError;
