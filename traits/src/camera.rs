//! The camera model trait: pixel ⇄ bearing.

use nalgebra::{Point2, Unit, Vector3};

use crate::Result;

/// A central camera: maps pixels to unit bearings in the camera frame and back.
///
/// Conventions (see the crate docs): the camera frame has x right, y down, z forward; pixel
/// coordinates are `(column, row)` with the centre of the top-left pixel at `(0, 0)`, so the image
/// covers `[-0.5, width - 0.5] × [-0.5, height - 0.5]`.
///
/// Contract (each statement is a conformance property in `topomap-conformance::camera`):
/// - `round_trip`: for every pixel `p` inside the image (more than 0.001 px from its border, where an
///   equirectangular image has its poles), `project(bearing(p)?)` is `Some(q)` with `|q − p| ≤ 1e-6`
///   px (columns compared modulo the width when the image wraps).
/// - `bearings_are_unit`: `bearing(p)` has norm 1 within 1e-12.
/// - `non_finite_is_error`: a NaN or infinite pixel returns an error of kind
///   [`NonFinite`](crate::ErrorKind::NonFinite), never a panic.
/// - `zero_bearing_projects_to_none`: `project` of a zero or non-finite vector is `None`.
/// - `behind_is_none`: a model with a limited field of view (pinhole) returns `None` for directions it
///   cannot see (`z ≤ 0` for a pinhole).
/// - `angular_resolution_positive`: [`angular_resolution`](CameraModel::angular_resolution) is finite
///   and positive.
pub trait CameraModel: Send + Sync + std::fmt::Debug {
    /// A short name of the model (`"pinhole"`, `"cylindrical"`, `"equirectangular"`).
    fn name(&self) -> &str;

    /// Image width in pixels.
    fn width(&self) -> u32;

    /// Image height in pixels.
    fn height(&self) -> u32;

    /// The unit bearing of the ray through `pixel`, in the camera frame.
    ///
    /// Errors: non-finite pixel ([`NonFinite`](crate::ErrorKind::NonFinite)); a pixel for which the
    /// model has no ray, such as an undistortion that does not converge
    /// ([`Degenerate`](crate::ErrorKind::Degenerate)). Pixels slightly outside the image are allowed.
    fn bearing(&self, pixel: Point2<f64>) -> Result<Unit<Vector3<f64>>>;

    /// The pixel where the ray along `direction` (any non-zero length) meets the image plane or
    /// surface, or `None` when the camera cannot see that direction (behind a pinhole camera, zero or
    /// non-finite vector). The result may lie outside the image bounds.
    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>>;

    /// Radians per pixel near the image centre: converts pixel thresholds into angular thresholds for
    /// verifiers that work on bearings.
    fn angular_resolution(&self) -> f64;

    /// Whether the image wraps around horizontally (a 360° panorama: column `width` is column 0).
    fn wraps_horizontally(&self) -> bool {
        false
    }

    /// Whether `pixel` lies inside the image rectangle.
    fn contains(&self, pixel: Point2<f64>) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x <= self.width() as f64 - 0.5
            && pixel.y <= self.height() as f64 - 0.5
    }
}
