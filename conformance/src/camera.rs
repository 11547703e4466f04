//! Conformance suite for [`CameraModel`]: one property function per statement of the trait's
//! contract (see `topomap_traits::camera`), input strategies, and the [`camera_conformance!`](crate::camera_conformance)
//! macro that turns them into tests for any camera.
//!
//! ```no_run
//! // tests/conformance_camera.rs of a crate that implements CameraModel (here the suite's own
//! // synthetic pinhole stands in for yours):
//! use topomap_conformance::scene::SyntheticPinhole;
//! topomap_conformance::camera_conformance!(my_camera, SyntheticPinhole::STANDARD);
//! // A camera with a limited field of view can also check that it sees nothing where it is blind:
//! topomap_conformance::camera_conformance!(my_pinhole, SyntheticPinhole::STANDARD, blind = |d| d.z <= 0.0);
//! // And that it looks where its calibration says (here 640×480, f = 500, centre (319.5, 239.5)):
//! use topomap_conformance::camera::Reference;
//! topomap_conformance::camera_conformance!(
//!     my_calibrated_pinhole,
//!     SyntheticPinhole::STANDARD,
//!     reference = Reference::pinhole((640, 480), (500.0, 500.0), (319.5, 239.5), [0.0; 5])
//! );
//! # fn main() {}
//! ```
//!
//! The property functions take the camera as `&dyn CameraModel` and return
//! `Result<(), TestCaseError>` (failing through `prop_assert!`), so they can also be called from
//! hand-written `proptest!` blocks with other strategies.

use nalgebra::{Point2, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, TestCaseError};
use topomap_traits::{CameraModel, ErrorKind, HasErrorKind};

/// Items the [`camera_conformance!`](crate::camera_conformance) macro refers to; not a public API.
#[doc(hidden)]
pub mod __private {
    pub use nalgebra::Vector3;
    pub use topomap_traits::CameraModel;
}

/// Largest accepted round-trip error in pixels (contract statement `round_trip`).
pub const ROUND_TRIP_TOLERANCE_PX: f64 = 1e-6;

/// Largest accepted deviation of a bearing's norm from 1 (contract statement `bearings_are_unit`).
pub const UNIT_TOLERANCE: f64 = 1e-12;

/// Pixels this close (in pixels) to the image border are left out of [`round_trip`]: the border of
/// an equirectangular image is a pole, where every column maps to the same direction, so the column
/// cannot be recovered there.
pub const EDGE_MARGIN_PX: f64 = 1e-3;

/// The proptest configuration of the generated tests: proptest's defaults with 64 cases unless the
/// `PROPTEST_CASES` environment variable says otherwise.
pub fn config() -> ProptestConfig {
    crate::config_with_default_cases(CAMERA_DEFAULT_CASES)
}

/// Cases per camera property when `PROPTEST_CASES` is not set (camera properties are cheap).
pub const CAMERA_DEFAULT_CASES: u32 = 64;

/// The pixel at fractions `(u, v)` ∈ [0, 1]² of the image rectangle
/// `[−0.5 + margin, width − 0.5 − margin] × [−0.5 + margin, height − 0.5 − margin]`.
pub fn pixel_at(camera: &dyn CameraModel, u: f64, v: f64, margin: f64) -> Point2<f64> {
    let span = |size: u32, f: f64| {
        let lo = -0.5 + margin;
        let hi = f64::from(size) - 0.5 - margin;
        lo + (hi - lo) * f.clamp(0.0, 1.0)
    };
    Point2::new(span(camera.width(), u), span(camera.height(), v))
}

/// The unit vector along `v` without overflow or underflow for huge or tiny vectors.
fn unit(v: &Vector3<f64>) -> Vector3<f64> {
    (v / v.amax()).normalize()
}

/// The distance between two pixels, columns compared modulo the width when the camera wraps.
fn pixel_distance(camera: &dyn CameraModel, p: &Point2<f64>, q: &Point2<f64>) -> f64 {
    let mut dx = q.x - p.x;
    if camera.wraps_horizontally() {
        let w = f64::from(camera.width());
        dx = (dx + 0.5 * w).rem_euclid(w) - 0.5 * w;
    }
    dx.hypot(q.y - p.y)
}

/// The angle between two non-zero vectors, accurate also for tiny angles.
fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let (a, b) = (unit(a), unit(b));
    a.cross(&b).norm().atan2(a.dot(&b))
}

/// Contract statement `round_trip`: for every pixel `p` inside the image, `project(bearing(p)?)` is
/// `Some(q)` with `|q − p| ≤ 1e-6` px (columns compared modulo the width when the camera
/// [wraps horizontally](CameraModel::wraps_horizontally)).
///
/// `u, v` ∈ [0, 1] are mapped to a pixel by [`pixel_at`] with margin [`EDGE_MARGIN_PX`].
pub fn round_trip(camera: &dyn CameraModel, u: f64, v: f64) -> Result<(), TestCaseError> {
    let p = pixel_at(camera, u, v, EDGE_MARGIN_PX);
    let b = camera.bearing(p);
    prop_assert!(b.is_ok(), "bearing({p:?}) failed: {:?}", b.err());
    let Ok(b) = b else { return Ok(()) };
    let q = camera.project(&b);
    prop_assert!(q.is_some(), "project(bearing({p:?}) = {b:?}) is None");
    let Some(q) = q else { return Ok(()) };
    let err = pixel_distance(camera, &p, &q);
    prop_assert!(
        err <= ROUND_TRIP_TOLERANCE_PX,
        "round trip {p:?} → {b:?} → {q:?}: error {err:e} px > {ROUND_TRIP_TOLERANCE_PX:e}"
    );
    Ok(())
}

/// Contract statement `image_axes_follow_the_frame`: the camera frame is x right, y down, z
/// forward, so a step right in the image (u + δ) turns the bearing `b` to the right (towards
/// `ŷ × b`) and a step down (v + δ) turns it down (towards `ŷ`'s part across `b`), δ = 0.5 px.
/// A mirrored or upside-down camera is consistent with itself (it round-trips) and fails here.
/// Bearings within 10° of the vertical axis are skipped (right and down are not defined there).
pub fn image_axes_follow_the_frame(
    camera: &dyn CameraModel,
    u: f64,
    v: f64,
) -> Result<(), TestCaseError> {
    let p = pixel_at(camera, u, v, EDGE_MARGIN_PX + 1.0);
    let (Ok(b), Ok(br), Ok(bd)) = (
        camera.bearing(p),
        camera.bearing(Point2::new(p.x + 0.5, p.y)),
        camera.bearing(Point2::new(p.x, p.y + 0.5)),
    ) else {
        return Err(TestCaseError::fail(format!("no bearing near {p:?}")));
    };
    let down = Vector3::y();
    if b.dot(&down).abs() > 10f64.to_radians().cos() {
        return Ok(());
    }
    let right = down.cross(&b);
    let across = down - b.into_inner() * b.dot(&down);
    let (dr, dd) = (
        (br.into_inner() - *b).dot(&right),
        (bd.into_inner() - *b).dot(&across),
    );
    prop_assert!(
        dr > 0.0,
        "a step right of {p:?} turns the bearing {b:?} left ({dr:e}): image x must be camera right"
    );
    prop_assert!(
        dd > 0.0,
        "a step down from {p:?} turns the bearing {b:?} up ({dd:e}): image y must be camera down"
    );
    Ok(())
}

/// Contract statement `bearings_are_unit`: `bearing(p)` has norm 1 within 1e-12.
///
/// `u, v` ∈ [0, 1] are mapped by [`pixel_at`] onto the whole image rectangle (no margin); the
/// bearing of a pixel inside the image must exist.
pub fn bearings_are_unit(camera: &dyn CameraModel, u: f64, v: f64) -> Result<(), TestCaseError> {
    let p = pixel_at(camera, u, v, 0.0);
    let b = camera.bearing(p);
    prop_assert!(b.is_ok(), "bearing({p:?}) failed: {:?}", b.err());
    let Ok(b) = b else { return Ok(()) };
    let dev = (b.norm() - 1.0).abs();
    prop_assert!(
        dev <= UNIT_TOLERANCE,
        "bearing({p:?}) = {b:?} has norm 1 {dev:+e}"
    );
    Ok(())
}

/// Contract statement `non_finite_is_error`: a NaN or infinite pixel returns an error of kind
/// [`ErrorKind::NonFinite`], never a panic. `pixel` must have a non-finite coordinate (see
/// [`non_finite_pixel`]).
pub fn non_finite_is_error(
    camera: &dyn CameraModel,
    pixel: Point2<f64>,
) -> Result<(), TestCaseError> {
    prop_assume!(!(pixel.x.is_finite() && pixel.y.is_finite()));
    match camera.bearing(pixel) {
        Ok(b) => prop_assert!(false, "bearing({pixel:?}) = {b:?}, expected an error"),
        Err(e) => prop_assert_eq!(
            e.kind(),
            ErrorKind::NonFinite,
            "bearing({:?}) failed with the wrong kind: {}",
            pixel,
            e
        ),
    }
    Ok(())
}

/// Contract statement `zero_bearing_projects_to_none`: `project` of a zero or non-finite vector is
/// `None`. `direction` must be zero or non-finite (see [`zero_or_non_finite_direction`]).
pub fn zero_bearing_projects_to_none(
    camera: &dyn CameraModel,
    direction: Vector3<f64>,
) -> Result<(), TestCaseError> {
    prop_assume!(direction.iter().any(|c| !c.is_finite()) || direction.iter().all(|&c| c == 0.0));
    let q = camera.project(&direction);
    prop_assert!(q.is_none(), "project({direction:?}) = {q:?}, expected None");
    Ok(())
}

/// Contract statement `angular_resolution_positive`: `angular_resolution()` is finite and positive.
pub fn angular_resolution_positive(camera: &dyn CameraModel) -> Result<(), TestCaseError> {
    let r = camera.angular_resolution();
    prop_assert!(
        r.is_finite() && r > 0.0,
        "angular_resolution() = {r}, expected finite and positive"
    );
    Ok(())
}

/// Consequence of the contract statements `round_trip` and `bearings_are_unit` for directions the
/// camera sees: when `project(direction)` is `Some(p)` with `p` inside the image, `bearing(p)`
/// succeeds and points along `direction` within `1e-6 px × angular_resolution()` radians.
/// `direction` may have any non-zero length; directions projecting outside the image (or not at
/// all) pass without checks.
pub fn project_then_bearing_is_same_direction(
    camera: &dyn CameraModel,
    direction: Vector3<f64>,
) -> Result<(), TestCaseError> {
    prop_assume!(direction.iter().all(|c| c.is_finite()) && direction.amax() > 0.0);
    let Some(p) = camera.project(&direction) else {
        return Ok(());
    };
    prop_assert!(
        p.x.is_finite() && p.y.is_finite(),
        "project({direction:?}) = {p:?} is not finite"
    );
    if !camera.contains(p) {
        return Ok(());
    }
    let b = camera.bearing(p);
    prop_assert!(
        b.is_ok(),
        "bearing(project({direction:?}) = {p:?}) failed: {:?}",
        b.err()
    );
    let Ok(b) = b else { return Ok(()) };
    let tol = ROUND_TRIP_TOLERANCE_PX * camera.angular_resolution();
    let a = angle(&b, &direction);
    prop_assert!(
        a <= tol,
        "bearing(project({direction:?}) = {p:?}) = {b:?} is {a:e} rad off (tolerance {tol:e})"
    );
    Ok(())
}

/// Contract statement `behind_is_none`: a model with a limited field of view returns `None` for
/// directions it cannot see. `direction` must be such a direction (for a pinhole: `z ≤ 0`); the
/// caller knows the field of view, see [`blind_direction`].
pub fn behind_is_none(
    camera: &dyn CameraModel,
    direction: Vector3<f64>,
) -> Result<(), TestCaseError> {
    let q = camera.project(&direction);
    prop_assert!(
        q.is_none(),
        "project({direction:?}) = {q:?} for a direction the camera cannot see"
    );
    Ok(())
}

/// Calibration points a camera must agree with: pixels and the directions they see, stated
/// independently of the implementation (from a calibration target, or from the documented formula
/// of a standard model by the constructors below). A camera can be consistent with itself (it
/// round-trips, its axes point the right way) and still be wrong about where it looks: a wrong
/// principal point, focal length or azimuth offset. [`agrees_with_reference`] catches those.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Pixels and the directions (any non-zero length, camera frame) they see.
    pub points: Vec<(Point2<f64>, Vector3<f64>)>,
    /// Largest accepted distance between `project(direction)` and the pixel, pixels.
    pub tolerance_px: f64,
    /// Largest accepted angle between `bearing(pixel)` and the direction, radians.
    pub tolerance_rad: f64,
}

/// Tolerance of the standard references, pixels (their angular tolerance is this over the focal
/// length): far below any calibration error that matters, far above floating-point noise.
pub const REFERENCE_TOLERANCE_PX: f64 = 1e-5;

/// Fractions of the image's width and height where the standard references put their points.
const REFERENCE_GRID: [f64; 7] = [0.02, 0.15, 0.3, 0.5, 0.65, 0.8, 0.97];

impl Reference {
    /// A perspective camera with OpenCV's Brown–Conrady distortion `[k1, k2, k3, p1, p2]` (all
    /// zero: none): a normalized point `(x, y)` is distorted to
    /// `x_d = x(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
    /// `y_d = y(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y` and seen at pixel
    /// `(cx + fx x_d, cy + fy y_d)`; the direction is `(x, y, 1)`. Points on a grid over the image
    /// (undistorted positions), those that land inside the image.
    pub fn pinhole(
        size: (u32, u32),
        focal: (f64, f64),
        principal_point: (f64, f64),
        distortion: [f64; 5],
    ) -> Reference {
        let ((w, h), (fx, fy), (cx, cy)) = (size, focal, principal_point);
        let [k1, k2, k3, p1, p2] = distortion;
        let mut points = Vec::new();
        for &fu in &REFERENCE_GRID {
            for &fv in &REFERENCE_GRID {
                let x = (fu * (f64::from(w) - 1.0) - cx) / fx;
                let y = (fv * (f64::from(h) - 1.0) - cy) / fy;
                let r2 = x * x + y * y;
                let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
                let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
                let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
                let p = Point2::new(cx + fx * xd, cy + fy * yd);
                if inside(p, w, h) {
                    points.push((p, Vector3::new(x, y, 1.0)));
                }
            }
        }
        Reference {
            points,
            tolerance_px: REFERENCE_TOLERANCE_PX,
            tolerance_rad: REFERENCE_TOLERANCE_PX / fx.min(fy),
        }
    }

    /// A 360° cylindrical panorama: column `u` has azimuth `ψ = azimuth_offset + 2π u / width`
    /// (0 forward, π/2 right), row `v` sees `(sin ψ, (v − cy)/focal_v, cos ψ)`.
    pub fn cylindrical(size: (u32, u32), focal_v: f64, cy: f64, azimuth_offset: f64) -> Reference {
        let (w, h) = size;
        let mut points = Vec::new();
        for &fu in &REFERENCE_GRID {
            for &fv in &REFERENCE_GRID {
                let (u, v) = (fu * (f64::from(w) - 1.0), fv * (f64::from(h) - 1.0));
                let psi = azimuth_offset + std::f64::consts::TAU * u / f64::from(w);
                let d = Vector3::new(psi.sin(), (v - cy) / focal_v, psi.cos());
                points.push((Point2::new(u, v), d));
            }
        }
        Reference {
            points,
            tolerance_px: REFERENCE_TOLERANCE_PX,
            tolerance_rad: REFERENCE_TOLERANCE_PX / focal_v,
        }
    }

    /// A full-sphere equirectangular image: longitude `λ = 2π(u + 0.5)/width − π` (0 forward,
    /// positive to the right), latitude `φ = π(v + 0.5)/height − π/2` (positive down), direction
    /// `(cos φ sin λ, sin φ, cos φ cos λ)`. Rows near the poles are left out.
    pub fn equirectangular(size: (u32, u32)) -> Reference {
        use std::f64::consts::{FRAC_PI_2, PI, TAU};
        let (w, h) = size;
        let mut points = Vec::new();
        for &fu in &REFERENCE_GRID {
            for &fv in &REFERENCE_GRID[1..REFERENCE_GRID.len() - 1] {
                let (u, v) = (fu * (f64::from(w) - 1.0), fv * (f64::from(h) - 1.0));
                let lambda = TAU * (u + 0.5) / f64::from(w) - PI;
                let phi = PI * (v + 0.5) / f64::from(h) - FRAC_PI_2;
                let d = Vector3::new(
                    phi.cos() * lambda.sin(),
                    phi.sin(),
                    phi.cos() * lambda.cos(),
                );
                points.push((Point2::new(u, v), d));
            }
        }
        Reference {
            points,
            tolerance_px: REFERENCE_TOLERANCE_PX,
            tolerance_rad: REFERENCE_TOLERANCE_PX * TAU / f64::from(w),
        }
    }
}

fn inside(p: Point2<f64>, w: u32, h: u32) -> bool {
    p.x >= 0.0 && p.y >= 0.0 && p.x <= f64::from(w) - 1.0 && p.y <= f64::from(h) - 1.0
}

/// Optional property `agrees_with_reference`: every reference pixel's bearing points along its
/// direction, and every reference direction projects to its pixel (columns modulo the width when
/// the camera wraps), within the reference's tolerances. Catches a wrong principal point, focal
/// length or azimuth offset, which the self-consistency properties cannot see. A reference without
/// points fails (it would test nothing).
pub fn agrees_with_reference(
    camera: &dyn CameraModel,
    reference: &Reference,
) -> Result<(), TestCaseError> {
    prop_assert!(!reference.points.is_empty(), "the reference has no points");
    for (p, d) in &reference.points {
        let b = camera.bearing(*p);
        prop_assert!(b.is_ok(), "bearing({p:?}) failed: {:?}", b.err());
        let Ok(b) = b else { return Ok(()) };
        let a = angle(&b, d);
        prop_assert!(
            a <= reference.tolerance_rad,
            "bearing({p:?}) = {b:?} is {a:e} rad from the reference direction {d:?} (tolerance {:e})",
            reference.tolerance_rad
        );
        let q = camera.project(d);
        prop_assert!(
            q.is_some(),
            "project({d:?}) is None, the reference sees pixel {p:?}"
        );
        let Some(q) = q else { return Ok(()) };
        let err = pixel_distance(camera, p, &q);
        prop_assert!(
            err <= reference.tolerance_px,
            "project({d:?}) = {q:?} is {err:e} px from the reference pixel {p:?} (tolerance {:e})",
            reference.tolerance_px
        );
    }
    Ok(())
}

/// A fraction in `[0, 1]` for [`pixel_at`], with the ends and the middle drawn more often.
pub fn fraction() -> BoxedStrategy<f64> {
    prop_oneof![
        8 => 0.0..=1.0f64,
        1 => prop::sample::select(vec![0.0, 0.5, 1.0]),
    ]
    .boxed()
}

/// A pixel with at least one NaN or infinite coordinate.
pub fn non_finite_pixel() -> BoxedStrategy<Point2<f64>> {
    let bad = prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
    let any = prop_oneof![bad.clone(), -1e4..1e4f64];
    prop_oneof![
        (bad.clone(), any.clone()).prop_map(|(x, y)| Point2::new(x, y)),
        (any, bad).prop_map(|(x, y)| Point2::new(x, y)),
    ]
    .boxed()
}

/// A zero vector (with any signs of zero) or a vector with at least one NaN or infinite component.
pub fn zero_or_non_finite_direction() -> BoxedStrategy<Vector3<f64>> {
    let zero = prop::sample::select(vec![0.0, -0.0]);
    let bad = prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
    let any = prop_oneof![bad.clone(), -10.0..10.0f64];
    prop_oneof![
        [zero.clone(), zero.clone(), zero].prop_map(Vector3::from),
        (bad, any.clone(), any.clone(), 0..3usize).prop_map(|(b, a1, a2, i)| {
            let mut v = Vector3::new(a1, a2, a1);
            v[i] = b;
            v
        }),
    ]
    .boxed()
}

/// A non-zero finite direction of any length (scaled by 10^k, k ∈ [−200, 200]): mostly random,
/// sometimes along an axis or a diagonal.
pub fn direction() -> BoxedStrategy<Vector3<f64>> {
    let special = prop::sample::select(vec![
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
        Vector3::new(1.0, 0.0, 1.0),
        Vector3::new(-1.0, 1.0, 1.0),
        Vector3::new(1.0, -1.0, -1.0),
    ]);
    let random = [-1.0..=1.0f64, -1.0..=1.0f64, -1.0..=1.0f64]
        .prop_map(Vector3::from)
        .prop_filter("non-zero direction", |v| v.amax() > 1e-3);
    let base = prop_oneof![6 => random, 1 => special];
    (base, prop_oneof![3 => Just(0i32), 1 => -200..=200i32])
        .prop_map(|(v, k)| v * 10f64.powi(k))
        .boxed()
}

/// Directions from [`direction`] for which `blind` is true (the camera cannot see them).
pub fn blind_direction(blind: fn(&Vector3<f64>) -> bool) -> BoxedStrategy<Vector3<f64>> {
    direction()
        .prop_filter("a direction the camera cannot see", blind)
        .boxed()
}

/// Expands to `mod $name { … }` with one `#[test]` per [`CameraModel`] contract statement, run on
/// the camera built by the given expression (built once, lazily).
///
/// - `camera_conformance!(name, expr)`: `round_trip`, `bearings_are_unit`, `non_finite_is_error`,
///   `zero_bearing_projects_to_none`, `angular_resolution_positive`,
///   `project_then_bearing_is_same_direction`.
/// - `camera_conformance!(name, expr, blind = |d| d.z <= 0.0)`: also `behind_is_none` on random
///   directions for which the predicate (a non-capturing closure on `&Vector3<f64>`) is true.
/// - `…, reference = Reference::pinhole(…))` (after `blind`, when both are given): also
///   `agrees_with_reference` on the calibration points of a [`Reference`].
///
/// The expression is evaluated inside the generated module with `use super::*;`, so it may use the
/// names imported where the macro is called. It must have a `'static` type implementing
/// [`CameraModel`]. Users need only depend on `topomap-conformance`; the case count is
/// [`config`] (64 unless `PROPTEST_CASES` is set).
#[macro_export]
macro_rules! camera_conformance {
    (@impl $name:ident, $camera:expr, [$($blind:expr)?], [$($reference:expr)?]) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            // The camera expression is test code: it may unwrap its constructor's result.
            #[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
            fn camera() -> &'static dyn $crate::camera::__private::CameraModel {
                static CAMERA: ::std::sync::LazyLock<
                    ::std::boxed::Box<dyn $crate::camera::__private::CameraModel>,
                > = ::std::sync::LazyLock::new(|| {
                    let camera: ::std::boxed::Box<dyn $crate::camera::__private::CameraModel> =
                        ::std::boxed::Box::new($camera);
                    camera
                });
                &**CAMERA
            }

            #[test]
            fn angular_resolution_positive(
            ) -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::camera::angular_resolution_positive(camera())
            }

            $(
                #[test]
                #[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
                fn agrees_with_reference(
                ) -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                    let reference: $crate::camera::Reference = $reference;
                    $crate::camera::agrees_with_reference(camera(), &reference)
                }
            )?

            $crate::proptest::proptest! {
                #![proptest_config($crate::camera::config())]

                #[test]
                fn round_trip(u in $crate::camera::fraction(), v in $crate::camera::fraction()) {
                    $crate::camera::round_trip(camera(), u, v)?;
                }

                #[test]
                fn image_axes_follow_the_frame(
                    u in $crate::camera::fraction(),
                    v in $crate::camera::fraction(),
                ) {
                    $crate::camera::image_axes_follow_the_frame(camera(), u, v)?;
                }

                #[test]
                fn bearings_are_unit(
                    u in $crate::camera::fraction(),
                    v in $crate::camera::fraction(),
                ) {
                    $crate::camera::bearings_are_unit(camera(), u, v)?;
                }

                #[test]
                fn non_finite_is_error(pixel in $crate::camera::non_finite_pixel()) {
                    $crate::camera::non_finite_is_error(camera(), pixel)?;
                }

                #[test]
                fn zero_bearing_projects_to_none(
                    direction in $crate::camera::zero_or_non_finite_direction(),
                ) {
                    $crate::camera::zero_bearing_projects_to_none(camera(), direction)?;
                }

                #[test]
                fn project_then_bearing_is_same_direction(
                    direction in $crate::camera::direction(),
                ) {
                    $crate::camera::project_then_bearing_is_same_direction(camera(), direction)?;
                }

                $(
                    #[test]
                    fn behind_is_none(direction in $crate::camera::blind_direction($blind)) {
                        $crate::camera::behind_is_none(camera(), direction)?;
                    }
                )?
            }
        }
    };
    ($name:ident, $camera:expr, blind = $blind:expr, reference = $reference:expr $(,)?) => {
        $crate::camera_conformance!(@impl $name, $camera, [$blind], [$reference]);
    };
    ($name:ident, $camera:expr, reference = $reference:expr $(,)?) => {
        $crate::camera_conformance!(@impl $name, $camera, [], [$reference]);
    };
    ($name:ident, $camera:expr, blind = $blind:expr $(,)?) => {
        $crate::camera_conformance!(@impl $name, $camera, [$blind], []);
    };
    ($name:ident, $camera:expr $(,)?) => {
        $crate::camera_conformance!(@impl $name, $camera, [], []);
    };
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::scene::SyntheticPinhole;
    use nalgebra::Unit;

    /// A camera whose image is mirrored (`flip_x`) or upside down (`flip_y`): consistent with
    /// itself, wrong about the frame.
    #[derive(Debug)]
    struct Flipped {
        inner: SyntheticPinhole,
        flip_x: bool,
        flip_y: bool,
    }

    impl Flipped {
        fn flip(&self, d: &Vector3<f64>) -> Vector3<f64> {
            let sx = if self.flip_x { -1.0 } else { 1.0 };
            let sy = if self.flip_y { -1.0 } else { 1.0 };
            Vector3::new(sx * d.x, sy * d.y, d.z)
        }
    }

    impl CameraModel for Flipped {
        fn name(&self) -> &str {
            "flipped"
        }
        fn width(&self) -> u32 {
            self.inner.width()
        }
        fn height(&self) -> u32 {
            self.inner.height()
        }
        fn bearing(&self, p: Point2<f64>) -> topomap_traits::Result<Unit<Vector3<f64>>> {
            let b = self.inner.bearing(p)?;
            Ok(Unit::new_unchecked(self.flip(&b)))
        }
        fn project(&self, d: &Vector3<f64>) -> Option<Point2<f64>> {
            self.inner.project(&self.flip(d))
        }
        fn angular_resolution(&self) -> f64 {
            self.inner.angular_resolution()
        }
    }

    fn standard_reference() -> Reference {
        Reference::pinhole((640, 480), (500.0, 500.0), (319.5, 239.5), [0.0; 5])
    }

    #[test]
    fn a_wrong_principal_point_or_focal_length_fails_the_reference_only() {
        agrees_with_reference(&SyntheticPinhole::STANDARD, &standard_reference()).unwrap();
        for (dcx, dcy, df) in [(2.0, 0.0, 0.0), (0.0, -0.5, 0.0), (0.0, 0.0, 5.0)] {
            let cam = SyntheticPinhole {
                cx: 319.5 + dcx,
                cy: 239.5 + dcy,
                focal: 500.0 + df,
                ..SyntheticPinhole::STANDARD
            };
            round_trip(&cam, 0.3, 0.6).unwrap();
            image_axes_follow_the_frame(&cam, 0.3, 0.6).unwrap();
            assert!(
                agrees_with_reference(&cam, &standard_reference()).is_err(),
                "cx {dcx:+}, cy {dcy:+}, f {df:+} passed"
            );
        }
        // A reference with no points tests nothing and fails.
        let empty = Reference {
            points: vec![],
            ..standard_reference()
        };
        assert!(agrees_with_reference(&SyntheticPinhole::STANDARD, &empty).is_err());
    }

    #[test]
    fn mirrored_and_upside_down_cameras_fail_the_axes_and_pass_the_round_trip() {
        image_axes_follow_the_frame(&SyntheticPinhole::STANDARD, 0.3, 0.6).unwrap();
        for (flip_x, flip_y) in [(true, false), (false, true), (true, true)] {
            let cam = Flipped {
                inner: SyntheticPinhole::STANDARD,
                flip_x,
                flip_y,
            };
            round_trip(&cam, 0.3, 0.6).unwrap();
            assert!(
                image_axes_follow_the_frame(&cam, 0.3, 0.6).is_err(),
                "flip x {flip_x}, y {flip_y} passed"
            );
            assert!(agrees_with_reference(&cam, &standard_reference()).is_err());
        }
    }
}
