//! Camera models: pixel ⇄ unit bearing.
//!
//! - [`Pinhole`]: perspective camera with Brown–Conrady radial and tangential distortion (the OpenCV
//!   model, coefficients `k1, k2, k3, p1, p2`).
//! - [`Cylindrical`]: an unwarped 360° omnidirectional image (the panoramas of the seed papers):
//!   columns are azimuth, rows are a perspective projection onto a vertical cylinder.
//! - [`Equirectangular`]: a full-sphere longitude/latitude image.
//! - [`AnyCamera`]: one of the above, parsed from a command-line spec such as
//!   `pinhole:640,480,500,500,319.5,239.5`.
//!
//! All models follow the crate conventions (x right, y down, z forward; pixel `(column, row)` with
//! the centre of the top-left pixel at `(0, 0)`) and the contract of
//! [`CameraModel`].

use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::fmt;
use std::str::FromStr;

use nalgebra::{Point2, Unit, Vector3};
use topomap_traits::CameraModel;

use crate::GeometryError;

/// Maximum number of Newton iterations of [`Pinhole::undistort`].
pub const UNDISTORT_MAX_ITERATIONS: usize = 100;

/// Largest accepted residual `|distort(x) − x_d|` (normalized image units) after undistortion; a
/// larger residual makes [`Pinhole::undistort`] fail with [`GeometryError::Degenerate`].
pub const UNDISTORT_TOLERANCE: f64 = 1e-10;

/// The unit vector along `v`, scaled first so that huge or tiny (but finite, non-zero) vectors do
/// not overflow or underflow; `None` for zero or non-finite vectors.
fn unit_from(v: Vector3<f64>) -> Option<Unit<Vector3<f64>>> {
    if !v.iter().all(|c| c.is_finite()) {
        return None;
    }
    let m = v.amax();
    if m <= 0.0 {
        return None;
    }
    let u = Unit::new_normalize(v / m);
    u.iter().all(|c| c.is_finite()).then_some(u)
}

fn finite_pixel(pixel: &Point2<f64>) -> Result<(), GeometryError> {
    if pixel.x.is_finite() && pixel.y.is_finite() {
        Ok(())
    } else {
        Err(GeometryError::NonFinite(format!(
            "pixel ({}, {})",
            pixel.x, pixel.y
        )))
    }
}

/// `x > 0`, false for NaN.
fn is_positive(x: f64) -> bool {
    x > 0.0
}

fn finite_direction(d: &Vector3<f64>) -> bool {
    d.iter().all(|c| c.is_finite())
}

/// Wraps a column into `[−0.5, width − 0.5)`.
fn wrap_column(u: f64, width: f64) -> f64 {
    let mut t = (u + 0.5).rem_euclid(width);
    if t >= width {
        t -= width;
    }
    t - 0.5
}

fn check_size(width: u32, height: u32) -> Result<(), GeometryError> {
    if width == 0 || height == 0 {
        return Err(GeometryError::InvalidParameter(format!(
            "width and height must be nonzero, got {width}×{height}"
        )));
    }
    Ok(())
}

fn check_positive(name: &str, value: f64) -> Result<(), GeometryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::InvalidParameter(format!(
            "{name} must be positive and finite, got {value}"
        )))
    }
}

fn check_finite(name: &str, value: f64) -> Result<(), GeometryError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(GeometryError::InvalidParameter(format!(
            "{name} must be finite, got {value}"
        )))
    }
}

// ---------------------------------------------------------------------------------------------
// Pinhole
// ---------------------------------------------------------------------------------------------

/// Parameters of a [`Pinhole`] camera: intrinsics in pixels and Brown–Conrady distortion
/// coefficients (OpenCV's model and names; note the field order `k1, k2, k3, p1, p2`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeParams {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal focal length in pixels.
    pub fx: f64,
    /// Vertical focal length in pixels.
    pub fy: f64,
    /// Principal point column.
    pub cx: f64,
    /// Principal point row.
    pub cy: f64,
    /// Radial coefficient of r².
    pub k1: f64,
    /// Radial coefficient of r⁴.
    pub k2: f64,
    /// Radial coefficient of r⁶.
    pub k3: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
}

impl Default for PinholeParams {
    /// A 640×480 camera with `fx = fy = 500`, the principal point at the image centre
    /// `(319.5, 239.5)` and zero distortion. Meant for struct update syntax:
    /// `PinholeParams { k1: -0.2, ..Default::default() }`.
    fn default() -> Self {
        PinholeParams {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
            k1: 0.0,
            k2: 0.0,
            k3: 0.0,
            p1: 0.0,
            p2: 0.0,
        }
    }
}

/// A perspective camera with Brown–Conrady distortion (Brown 1966; OpenCV's `k1, k2, k3, p1, p2`).
///
/// On normalized coordinates `(x, y) = (X/Z, Y/Z)`, with `r² = x² + y²`:
/// `x_d = x(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
/// `y_d = y(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`, and the pixel is
/// `(fx x_d + cx, fy y_d + cy)`.
///
/// [`bearing`](CameraModel::bearing) inverts the distortion by damped Newton iteration with the
/// analytic Jacobian (at most [`UNDISTORT_MAX_ITERATIONS`], typically 3–6). A radial model stops
/// being one-to-one beyond the radius where `d(r·radial(r))/dr` first vanishes
/// ([`max_radius`](Pinhole::max_radius)); directions beyond it are not visible
/// ([`project`](CameraModel::project) returns `None`) and pixels whose only preimages lie beyond it
/// have no bearing (error [`Degenerate`](topomap_traits::ErrorKind::Degenerate)).
///
/// ```
/// use nalgebra::{Point2, Vector3};
/// use topomap_geometry::camera::{Pinhole, PinholeParams};
/// use topomap_traits::CameraModel;
///
/// let camera = Pinhole::new(PinholeParams { k1: -0.3, k2: 0.1, ..Default::default() })?;
/// let b = camera.bearing(Point2::new(319.5, 239.5))?;
/// assert!((b.into_inner() - Vector3::z()).norm() < 1e-12);
/// let p = camera.project(&Vector3::new(0.2, -0.1, 1.0)).unwrap();
/// let back = camera.bearing(p)?;
/// assert!((back.into_inner() - Vector3::new(0.2, -0.1, 1.0).normalize()).norm() < 1e-12);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Pinhole {
    params: PinholeParams,
    distorted: bool,
    max_r2: f64,
}

/// A distorted point and the Jacobian `∂(x_d, y_d)/∂(x, y)` as `[[a, b], [c, d]]`.
struct Distorted {
    x: f64,
    y: f64,
    j: [[f64; 2]; 2],
}

impl Distorted {
    fn det(&self) -> f64 {
        self.j[0][0] * self.j[1][1] - self.j[0][1] * self.j[1][0]
    }
}

/// The squared normalized radius up to which the radial part `r ↦ r(1 + k1 r² + k2 r⁴ + k3 r⁶)` is
/// strictly increasing, i.e. the first positive root `s = r²` of
/// `g(s) = 1 + 3 k1 s + 5 k2 s² + 7 k3 s³`; `∞` when there is none.
fn monotonic_limit_r2(k1: f64, k2: f64, k3: f64) -> f64 {
    if k1 == 0.0 && k2 == 0.0 && k3 == 0.0 {
        return f64::INFINITY;
    }
    let g = |s: f64| 1.0 + s * (3.0 * k1 + s * (5.0 * k2 + s * 7.0 * k3));
    let bisect = |mut lo: f64, mut hi: f64| {
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if g(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    // Scan s = r² ∈ (0, 1e4] on a grid that is finer near 0 (r up to 100, i.e. 89.4° off-axis).
    const SCAN_MAX: f64 = 1e4;
    const STEPS: u32 = 4096;
    let mut prev = 0.0;
    for i in 1..=STEPS {
        let f = f64::from(i) / f64::from(STEPS);
        let s = SCAN_MAX * f * f;
        if !is_positive(g(s)) {
            return bisect(prev, s);
        }
        prev = s;
    }
    // Beyond the scan the highest-order non-zero coefficient decides the sign of g.
    let lead = if k3 != 0.0 {
        k3
    } else if k2 != 0.0 {
        k2
    } else {
        k1
    };
    if lead >= 0.0 {
        return f64::INFINITY;
    }
    let mut s = SCAN_MAX;
    while s.is_finite() {
        let next = 2.0 * s;
        if !is_positive(g(next)) {
            return bisect(s, next);
        }
        s = next;
    }
    f64::INFINITY
}

impl Pinhole {
    /// A pinhole camera with the given intrinsics and distortion.
    ///
    /// Errors ([`GeometryError::InvalidParameter`]): zero width or height, a focal length that is
    /// not positive and finite, a non-finite principal point or distortion coefficient.
    pub fn new(params: PinholeParams) -> Result<Pinhole, GeometryError> {
        check_size(params.width, params.height)?;
        check_positive("fx", params.fx)?;
        check_positive("fy", params.fy)?;
        check_finite("cx", params.cx)?;
        check_finite("cy", params.cy)?;
        check_finite("k1", params.k1)?;
        check_finite("k2", params.k2)?;
        check_finite("k3", params.k3)?;
        check_finite("p1", params.p1)?;
        check_finite("p2", params.p2)?;
        let distorted = [params.k1, params.k2, params.k3, params.p1, params.p2]
            .iter()
            .any(|&c| c != 0.0);
        Ok(Pinhole {
            params,
            distorted,
            max_r2: monotonic_limit_r2(params.k1, params.k2, params.k3),
        })
    }

    /// The parameters this camera was built from.
    pub fn params(&self) -> &PinholeParams {
        &self.params
    }

    /// The normalized radius `r = |(X/Z, Y/Z)|` up to which the radial distortion is one-to-one
    /// (`∞` without radial distortion or when it is monotonic everywhere).
    pub fn max_radius(&self) -> f64 {
        self.max_r2.sqrt()
    }

    fn distort_with_jacobian(&self, x: f64, y: f64) -> Distorted {
        let PinholeParams {
            k1, k2, k3, p1, p2, ..
        } = self.params;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial = k1 + r2 * (2.0 * k2 + r2 * 3.0 * k3); // ∂radial/∂(r²)
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
        let b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
        let d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
        Distorted {
            x: xd,
            y: yd,
            j: [[a, b], [b, d]],
        }
    }

    /// Applies the distortion to a normalized point `(X/Z, Y/Z)`; returns normalized distorted
    /// coordinates (multiply by the focal lengths and add the principal point to get pixels).
    /// Non-finite input gives non-finite output. Cost: O(1).
    pub fn distort(&self, normalized: Point2<f64>) -> Point2<f64> {
        if !self.distorted {
            return normalized;
        }
        let d = self.distort_with_jacobian(normalized.x, normalized.y);
        Point2::new(d.x, d.y)
    }

    /// Inverts [`distort`](Pinhole::distort) by damped Newton iteration with the analytic
    /// Jacobian, starting at the distorted point.
    ///
    /// Errors: non-finite input ([`GeometryError::NonFinite`]); a residual above
    /// [`UNDISTORT_TOLERANCE`] after [`UNDISTORT_MAX_ITERATIONS`], a solution beyond
    /// [`max_radius`](Pinhole::max_radius) or where the distortion folds over (Jacobian determinant
    /// ≤ 0) ([`GeometryError::Degenerate`]). Cost: O(iterations), typically 3–6.
    pub fn undistort(&self, distorted: Point2<f64>) -> Result<Point2<f64>, GeometryError> {
        if !(distorted.x.is_finite() && distorted.y.is_finite()) {
            return Err(GeometryError::NonFinite(format!(
                "normalized point ({}, {})",
                distorted.x, distorted.y
            )));
        }
        if !self.distorted {
            return Ok(distorted);
        }
        let (tx, ty) = (distorted.x, distorted.y);
        let residual = |x: f64, y: f64| {
            let d = self.distort_with_jacobian(x, y);
            (d.x - tx).hypot(d.y - ty)
        };
        let (mut x, mut y) = (tx, ty);
        let mut err = residual(x, y);
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            if err.is_nan() || err <= 1e-16 {
                break;
            }
            let d = self.distort_with_jacobian(x, y);
            let det = d.det();
            if !(det.is_finite() && det != 0.0) {
                break;
            }
            let (ex, ey) = (d.x - tx, d.y - ty);
            let [[a, b], [c, e]] = d.j;
            let dx = -(e * ex - b * ey) / det;
            let dy = -(a * ey - c * ex) / det;
            let mut step = 1.0;
            let mut improved = false;
            for _ in 0..30 {
                let (nx, ny) = (x + step * dx, y + step * dy);
                let ne = residual(nx, ny);
                if ne < err {
                    (x, y, err) = (nx, ny, ne);
                    improved = true;
                    break;
                }
                step *= 0.5;
            }
            if !improved {
                break;
            }
        }
        if err.is_nan() || err > UNDISTORT_TOLERANCE {
            return Err(GeometryError::Degenerate(format!(
                "undistortion of normalized point ({tx}, {ty}) did not converge: residual {err:e} \
                 after at most {UNDISTORT_MAX_ITERATIONS} iterations"
            )));
        }
        if x * x + y * y > self.max_r2 {
            return Err(GeometryError::Degenerate(format!(
                "normalized point ({tx}, {ty}) undistorts to radius {} beyond the one-to-one radius \
                 {} of the distortion model",
                x.hypot(y),
                self.max_radius()
            )));
        }
        if !is_positive(self.distort_with_jacobian(x, y).det()) {
            return Err(GeometryError::Degenerate(format!(
                "normalized point ({tx}, {ty}) lies where the distortion model folds over"
            )));
        }
        Ok(Point2::new(x, y))
    }
}

impl CameraModel for Pinhole {
    fn name(&self) -> &str {
        "pinhole"
    }

    fn width(&self) -> u32 {
        self.params.width
    }

    fn height(&self) -> u32 {
        self.params.height
    }

    fn bearing(&self, pixel: Point2<f64>) -> topomap_traits::Result<Unit<Vector3<f64>>> {
        finite_pixel(&pixel)?;
        let p = &self.params;
        let d = Point2::new((pixel.x - p.cx) / p.fx, (pixel.y - p.cy) / p.fy);
        let n = self.undistort(d)?;
        unit_from(Vector3::new(n.x, n.y, 1.0)).ok_or_else(|| {
            GeometryError::Degenerate(format!("pixel ({}, {}) has no ray", pixel.x, pixel.y)).into()
        })
    }

    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>> {
        if !finite_direction(direction) || direction.z <= 0.0 {
            return None;
        }
        let (x, y) = (direction.x / direction.z, direction.y / direction.z);
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let (xd, yd) = if self.distorted {
            let r2 = x * x + y * y;
            if r2.is_nan() || r2 > self.max_r2 {
                return None;
            }
            let d = self.distort_with_jacobian(x, y);
            if !is_positive(d.det()) {
                return None;
            }
            (d.x, d.y)
        } else {
            (x, y)
        };
        let p = &self.params;
        let q = Point2::new(p.fx * xd + p.cx, p.fy * yd + p.cy);
        (q.x.is_finite() && q.y.is_finite()).then_some(q)
    }

    /// `1 / ((fx + fy) / 2)` radians per pixel.
    fn angular_resolution(&self) -> f64 {
        2.0 / (self.params.fx + self.params.fy)
    }
}

// ---------------------------------------------------------------------------------------------
// Cylindrical
// ---------------------------------------------------------------------------------------------

/// Parameters of a [`Cylindrical`] panorama.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CylindricalParams {
    /// Image width in pixels (covers 360° of azimuth).
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Vertical focal length in pixels: row offset `v − cy = focal_v · Y / √(X² + Z²)`.
    pub focal_v: f64,
    /// Row of the horizon (elevation 0).
    pub cy: f64,
    /// Azimuth (radians) of the centre of column 0; 0 makes column 0 look forward (+z).
    pub azimuth_offset: f64,
}

impl CylindricalParams {
    /// Parameters with the horizon at the middle row `cy = (height − 1)/2` and zero azimuth offset.
    pub fn new(width: u32, height: u32, focal_v: f64) -> Self {
        CylindricalParams {
            width,
            height,
            focal_v,
            cy: (f64::from(height) - 1.0) / 2.0,
            azimuth_offset: 0.0,
        }
    }
}

impl Default for CylindricalParams {
    /// A 1024×256 panorama with square pixels at the horizon (`focal_v = 1024/2π`), horizon at the
    /// middle row, zero azimuth offset.
    fn default() -> Self {
        CylindricalParams::new(1024, 256, 1024.0 / TAU)
    }
}

/// A 360° cylindrical panorama (an unwarped omnidirectional image).
///
/// Column `u` has azimuth `ψ(u) = azimuth_offset + 2π u / width`, increasing to the right
/// (clockwise seen from above, towards +x); the bearing of pixel `(u, v)` is
/// `(sin ψ, (v − cy)/focal_v, cos ψ)` normalized, so `ψ = 0` is forward (+z) and `ψ = π/2` is right
/// (+x). [`project`](CameraModel::project) wraps columns into `[−0.5, width − 0.5)` and returns
/// `None` only for the vertical directions (`x = z = 0`) and non-finite input.
///
/// ```
/// use nalgebra::{Point2, Vector3};
/// use topomap_geometry::camera::{Cylindrical, CylindricalParams};
/// use topomap_traits::CameraModel;
///
/// let camera = Cylindrical::new(CylindricalParams::new(1024, 256, 163.0))?;
/// let right = camera.bearing(Point2::new(256.0, 127.5))?; // a quarter turn to the right
/// assert!((right.into_inner() - Vector3::x()).norm() < 1e-12);
/// let behind = camera.project(&Vector3::new(0.0, 0.0, -1.0)).unwrap();
/// assert!((behind.x - 512.0).abs() < 1e-9);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Cylindrical {
    params: CylindricalParams,
}

impl Cylindrical {
    /// A cylindrical panorama.
    ///
    /// Errors ([`GeometryError::InvalidParameter`]): zero width or height, `focal_v` not positive
    /// and finite, non-finite `cy` or `azimuth_offset`.
    pub fn new(params: CylindricalParams) -> Result<Cylindrical, GeometryError> {
        check_size(params.width, params.height)?;
        check_positive("focal_v", params.focal_v)?;
        check_finite("cy", params.cy)?;
        check_finite("azimuth_offset", params.azimuth_offset)?;
        Ok(Cylindrical { params })
    }

    /// The parameters this camera was built from.
    pub fn params(&self) -> &CylindricalParams {
        &self.params
    }
}

impl CameraModel for Cylindrical {
    fn name(&self) -> &str {
        "cylindrical"
    }

    fn width(&self) -> u32 {
        self.params.width
    }

    fn height(&self) -> u32 {
        self.params.height
    }

    fn bearing(&self, pixel: Point2<f64>) -> topomap_traits::Result<Unit<Vector3<f64>>> {
        finite_pixel(&pixel)?;
        let p = &self.params;
        let psi = p.azimuth_offset + TAU * pixel.x / f64::from(p.width);
        let (s, c) = psi.sin_cos();
        unit_from(Vector3::new(s, (pixel.y - p.cy) / p.focal_v, c)).ok_or_else(|| {
            GeometryError::Degenerate(format!("pixel ({}, {}) has no ray", pixel.x, pixel.y)).into()
        })
    }

    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>> {
        if !finite_direction(direction) {
            return None;
        }
        let h = direction.x.hypot(direction.z);
        if !is_positive(h) {
            return None;
        }
        let p = &self.params;
        let w = f64::from(p.width);
        let psi = direction.x.atan2(direction.z);
        let u = wrap_column((psi - p.azimuth_offset) * w / TAU, w);
        let v = p.cy + p.focal_v * (direction.y / h);
        (u.is_finite() && v.is_finite()).then(|| Point2::new(u, v))
    }

    /// `2π / width` radians per pixel (horizontal).
    fn angular_resolution(&self) -> f64 {
        TAU / f64::from(self.params.width)
    }

    fn wraps_horizontally(&self) -> bool {
        true
    }
}

// ---------------------------------------------------------------------------------------------
// Equirectangular
// ---------------------------------------------------------------------------------------------

/// A full-sphere equirectangular (longitude/latitude) image.
///
/// Longitude `λ = 2π(u + 0.5)/width − π` (0 forward, positive to the right), latitude
/// `φ = π(v + 0.5)/height − π/2` (positive downwards, like y); the bearing is
/// `(cos φ sin λ, sin φ, cos φ cos λ)`. The top and bottom image edges are the poles.
///
/// ```
/// use nalgebra::{Point2, Vector3};
/// use topomap_geometry::camera::Equirectangular;
/// use topomap_traits::CameraModel;
///
/// let camera = Equirectangular::new(1024, 512)?;
/// let forward = camera.bearing(Point2::new(511.5, 255.5))?;
/// assert!((forward.into_inner() - Vector3::z()).norm() < 1e-12);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Equirectangular {
    width: u32,
    height: u32,
}

impl Equirectangular {
    /// An equirectangular camera. Errors ([`GeometryError::InvalidParameter`]): zero width or height.
    pub fn new(width: u32, height: u32) -> Result<Equirectangular, GeometryError> {
        check_size(width, height)?;
        Ok(Equirectangular { width, height })
    }
}

impl CameraModel for Equirectangular {
    fn name(&self) -> &str {
        "equirectangular"
    }

    fn width(&self) -> u32 {
        self.width
    }

    fn height(&self) -> u32 {
        self.height
    }

    fn bearing(&self, pixel: Point2<f64>) -> topomap_traits::Result<Unit<Vector3<f64>>> {
        finite_pixel(&pixel)?;
        let lambda = TAU * (pixel.x + 0.5) / f64::from(self.width) - PI;
        let phi = PI * (pixel.y + 0.5) / f64::from(self.height) - FRAC_PI_2;
        let (sl, cl) = lambda.sin_cos();
        let (sp, cp) = phi.sin_cos();
        unit_from(Vector3::new(cp * sl, sp, cp * cl)).ok_or_else(|| {
            GeometryError::Degenerate(format!("pixel ({}, {}) has no ray", pixel.x, pixel.y)).into()
        })
    }

    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>> {
        if !finite_direction(direction) || direction.amax() == 0.0 {
            return None;
        }
        let h = direction.x.hypot(direction.z);
        let lambda = direction.x.atan2(direction.z);
        let phi = direction.y.atan2(h);
        let w = f64::from(self.width);
        let u = wrap_column((lambda + PI) * w / TAU - 0.5, w);
        let v = (phi + FRAC_PI_2) * f64::from(self.height) / PI - 0.5;
        (u.is_finite() && v.is_finite()).then(|| Point2::new(u, v))
    }

    /// `2π / width` radians per pixel.
    fn angular_resolution(&self) -> f64 {
        TAU / f64::from(self.width)
    }

    fn wraps_horizontally(&self) -> bool {
        true
    }
}

// ---------------------------------------------------------------------------------------------
// AnyCamera
// ---------------------------------------------------------------------------------------------

/// One of the camera models of this module, chosen at run time (for example from a command line).
///
/// Parsed by [`FromStr`] from a spec (whitespace around values is ignored):
/// - `pinhole:W,H,fx,fy,cx,cy[,k1,k2,k3,p1,p2]` (6 or 11 values),
/// - `cylindrical:W,H,focal_v[,cy[,offset]]` (`cy` defaults to `(H − 1)/2`, `offset` to 0),
/// - `equirectangular:W,H`.
///
/// [`Display`](fmt::Display) writes a spec that parses back to the same camera.
///
/// ```
/// use nalgebra::Point2;
/// use topomap_geometry::camera::AnyCamera;
/// use topomap_traits::CameraModel;
///
/// let camera: AnyCamera = "cylindrical:1024,256,163".parse()?;
/// assert_eq!(camera.name(), "cylindrical");
/// assert!(camera.wraps_horizontally());
/// let err = "pinhole:640,x".parse::<AnyCamera>().unwrap_err();
/// assert!(err.to_string().contains("'x' is not a number"));
/// # Ok::<(), topomap_geometry::GeometryError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum AnyCamera {
    /// A [`Pinhole`] camera.
    Pinhole(Pinhole),
    /// A [`Cylindrical`] panorama.
    Cylindrical(Cylindrical),
    /// An [`Equirectangular`] sphere.
    Equirectangular(Equirectangular),
}

impl AnyCamera {
    /// The wrapped model as a trait object.
    pub fn as_dyn(&self) -> &dyn CameraModel {
        match self {
            AnyCamera::Pinhole(c) => c,
            AnyCamera::Cylindrical(c) => c,
            AnyCamera::Equirectangular(c) => c,
        }
    }
}

impl From<Pinhole> for AnyCamera {
    fn from(c: Pinhole) -> Self {
        AnyCamera::Pinhole(c)
    }
}

impl From<Cylindrical> for AnyCamera {
    fn from(c: Cylindrical) -> Self {
        AnyCamera::Cylindrical(c)
    }
}

impl From<Equirectangular> for AnyCamera {
    fn from(c: Equirectangular) -> Self {
        AnyCamera::Equirectangular(c)
    }
}

impl CameraModel for AnyCamera {
    fn name(&self) -> &str {
        self.as_dyn().name()
    }

    fn width(&self) -> u32 {
        self.as_dyn().width()
    }

    fn height(&self) -> u32 {
        self.as_dyn().height()
    }

    fn bearing(&self, pixel: Point2<f64>) -> topomap_traits::Result<Unit<Vector3<f64>>> {
        self.as_dyn().bearing(pixel)
    }

    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>> {
        self.as_dyn().project(direction)
    }

    fn angular_resolution(&self) -> f64 {
        self.as_dyn().angular_resolution()
    }

    fn wraps_horizontally(&self) -> bool {
        self.as_dyn().wraps_horizontally()
    }

    fn contains(&self, pixel: Point2<f64>) -> bool {
        self.as_dyn().contains(pixel)
    }
}

fn parse_number(part: &str) -> Result<f64, String> {
    part.parse::<f64>()
        .map_err(|_| format!("'{part}' is not a number"))
}

fn parse_size(part: &str) -> Result<u32, String> {
    match part.parse::<u32>() {
        Ok(n) => Ok(n),
        Err(_) => {
            parse_number(part)?;
            Err(format!("'{part}' is not a positive integer"))
        }
    }
}

impl FromStr for AnyCamera {
    type Err = GeometryError;

    /// Parses `pinhole:W,H,fx,fy,cx,cy[,k1,k2,k3,p1,p2]`, `cylindrical:W,H,focal_v[,cy[,offset]]`
    /// or `equirectangular:W,H`. Errors ([`GeometryError::InvalidParameter`]) quote the spec and
    /// name the bad part, e.g. `camera spec 'pinhole:640,x': 'x' is not a number`.
    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let fail =
            |msg: String| GeometryError::InvalidParameter(format!("camera spec '{spec}': {msg}"));
        let in_spec = |e: GeometryError| match e {
            GeometryError::InvalidParameter(m) => fail(m),
            other => other,
        };
        let Some((model, rest)) = spec.split_once(':') else {
            return Err(fail(
                "expected '<model>:<values>' with model pinhole, cylindrical or equirectangular"
                    .to_string(),
            ));
        };
        let model = model.trim();
        if !matches!(model, "pinhole" | "cylindrical" | "equirectangular") {
            return Err(fail(format!(
                "unknown model '{model}' (expected pinhole, cylindrical or equirectangular)"
            )));
        }
        let parts: Vec<&str> = rest.split(',').map(str::trim).collect();
        // Sizes first (the first two values), then the numbers, each error naming its part.
        let mut sizes = [0u32; 2];
        let mut values = Vec::with_capacity(parts.len());
        for (i, part) in parts.iter().enumerate() {
            if let Some(slot) = sizes.get_mut(i) {
                *slot = parse_size(part).map_err(fail)?;
            } else {
                values.push(parse_number(part).map_err(fail)?);
            }
        }
        let [width, height] = sizes;
        let n = parts.len();
        match model {
            "pinhole" => {
                let (fx, fy, cx, cy, distortion) = match *values.as_slice() {
                    [fx, fy, cx, cy] => (fx, fy, cx, cy, [0.0; 5]),
                    [fx, fy, cx, cy, k1, k2, k3, p1, p2] => (fx, fy, cx, cy, [k1, k2, k3, p1, p2]),
                    _ => {
                        return Err(fail(format!(
                            "pinhole takes 6 or 11 values (W,H,fx,fy,cx,cy[,k1,k2,k3,p1,p2]), \
                             got {n}"
                        )));
                    }
                };
                let [k1, k2, k3, p1, p2] = distortion;
                Pinhole::new(PinholeParams {
                    width,
                    height,
                    fx,
                    fy,
                    cx,
                    cy,
                    k1,
                    k2,
                    k3,
                    p1,
                    p2,
                })
                .map(AnyCamera::Pinhole)
                .map_err(in_spec)
            }
            "cylindrical" => {
                let mut params = CylindricalParams::new(width, height, 0.0);
                match *values.as_slice() {
                    [f] => params.focal_v = f,
                    [f, cy] => (params.focal_v, params.cy) = (f, cy),
                    [f, cy, offset] => {
                        (params.focal_v, params.cy, params.azimuth_offset) = (f, cy, offset)
                    }
                    _ => {
                        return Err(fail(format!(
                            "cylindrical takes 3 to 5 values (W,H,focal_v[,cy[,offset]]), got {n}"
                        )));
                    }
                }
                Cylindrical::new(params)
                    .map(AnyCamera::Cylindrical)
                    .map_err(in_spec)
            }
            _ => {
                if n != 2 {
                    return Err(fail(format!(
                        "equirectangular takes 2 values (W,H), got {n}"
                    )));
                }
                Equirectangular::new(width, height)
                    .map(AnyCamera::Equirectangular)
                    .map_err(in_spec)
            }
        }
    }
}

impl fmt::Display for AnyCamera {
    /// Writes the spec that [`FromStr`] parses back to this camera.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AnyCamera::Pinhole(c) => {
                let p = &c.params;
                write!(
                    f,
                    "pinhole:{},{},{},{},{},{}",
                    p.width, p.height, p.fx, p.fy, p.cx, p.cy
                )?;
                if c.distorted {
                    write!(f, ",{},{},{},{},{}", p.k1, p.k2, p.k3, p.p1, p.p2)?;
                }
                Ok(())
            }
            AnyCamera::Cylindrical(c) => {
                let p = &c.params;
                write!(
                    f,
                    "cylindrical:{},{},{},{},{}",
                    p.width, p.height, p.focal_v, p.cy, p.azimuth_offset
                )
            }
            AnyCamera::Equirectangular(c) => write!(f, "equirectangular:{},{}", c.width, c.height),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use topomap_traits::{ErrorKind, HasErrorKind};

    fn strong() -> Pinhole {
        Pinhole::new(PinholeParams {
            k1: -0.3,
            k2: 0.1,
            p1: 0.001,
            p2: 0.001,
            ..Default::default()
        })
        .unwrap()
    }

    fn plain() -> Pinhole {
        Pinhole::new(PinholeParams::default()).unwrap()
    }

    fn cylindrical() -> Cylindrical {
        Cylindrical::new(CylindricalParams::new(1024, 256, 163.0)).unwrap()
    }

    fn equirect() -> Equirectangular {
        Equirectangular::new(1024, 512).unwrap()
    }

    fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
        (a - b).norm() <= tol
    }

    /// Largest round-trip error (px) over every pixel centre and the four image corners.
    fn max_round_trip_error(camera: &dyn CameraModel) -> f64 {
        let (w, h) = (camera.width(), camera.height());
        let mut pixels: Vec<Point2<f64>> = (0..h)
            .flat_map(|v| (0..w).map(move |u| Point2::new(f64::from(u), f64::from(v))))
            .collect();
        let (wf, hf) = (f64::from(w) - 0.5, f64::from(h) - 0.5);
        pixels.extend([
            Point2::new(-0.5, -0.5),
            Point2::new(wf, -0.5),
            Point2::new(-0.5, hf),
            Point2::new(wf, hf),
        ]);
        let wrap = camera.wraps_horizontally();
        let mut worst: f64 = 0.0;
        for p in pixels {
            let b = camera.bearing(p).unwrap();
            let q = camera.project(&b).unwrap();
            let mut dx = q.x - p.x;
            if wrap {
                dx = (dx + 0.5 * f64::from(w)).rem_euclid(f64::from(w)) - 0.5 * f64::from(w);
            }
            worst = worst.max(dx.hypot(q.y - p.y));
        }
        worst
    }

    #[test]
    fn pinhole_centre_pixel_is_forward() {
        for camera in [plain(), strong()] {
            let b = camera.bearing(Point2::new(319.5, 239.5)).unwrap();
            assert!(close(&b, &Vector3::z(), 1e-15), "{b:?}");
        }
    }

    #[test]
    fn pinhole_known_pixels_without_distortion() {
        let camera = plain();
        let b = camera.bearing(Point2::new(819.5, 239.5)).unwrap();
        assert!(close(&b, &Vector3::new(1.0, 0.0, 1.0).normalize(), 1e-15));
        let b = camera.bearing(Point2::new(319.5, -260.5)).unwrap();
        assert!(close(&b, &Vector3::new(0.0, -1.0, 1.0).normalize(), 1e-15));
        let p = camera.project(&Vector3::new(0.1, 0.2, 2.0)).unwrap();
        assert!((p - Point2::new(344.5, 289.5)).norm() < 1e-12);
    }

    #[test]
    fn pinhole_distortion_matches_opencv_formula() {
        let camera = Pinhole::new(PinholeParams {
            k1: -0.3,
            k2: 0.1,
            k3: 0.02,
            p1: 0.001,
            p2: -0.002,
            ..Default::default()
        })
        .unwrap();
        let (x, y): (f64, f64) = (0.3, -0.2);
        let r2 = x * x + y * y;
        let radial = 1.0 - 0.3 * r2 + 0.1 * r2 * r2 + 0.02 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * 0.001 * x * y - 0.002 * (r2 + 2.0 * x * x);
        let yd = y * radial + 0.001 * (r2 + 2.0 * y * y) + 2.0 * -0.002 * x * y;
        let d = camera.distort(Point2::new(x, y));
        assert!((d - Point2::new(xd, yd)).norm() < 1e-15);
        let p = camera.project(&Vector3::new(x, y, 1.0)).unwrap();
        assert!((p - Point2::new(500.0 * xd + 319.5, 500.0 * yd + 239.5)).norm() < 1e-12);
    }

    #[test]
    fn pinhole_jacobian_matches_finite_differences() {
        let camera = strong();
        let h = 1e-6;
        for &(x, y) in &[(0.3, -0.2), (-0.7, 0.5), (0.9, 0.9)] {
            let d = camera.distort_with_jacobian(x, y);
            let px = camera.distort_with_jacobian(x + h, y);
            let mx = camera.distort_with_jacobian(x - h, y);
            let py = camera.distort_with_jacobian(x, y + h);
            let my = camera.distort_with_jacobian(x, y - h);
            let num = [
                [(px.x - mx.x) / (2.0 * h), (py.x - my.x) / (2.0 * h)],
                [(px.y - mx.y) / (2.0 * h), (py.y - my.y) / (2.0 * h)],
            ];
            let analytic = d.j.iter().flatten();
            for (k, (a, n)) in analytic.zip(num.iter().flatten()).enumerate() {
                assert!((a - n).abs() < 1e-8, "entry {k} at ({x},{y}): {a} vs {n}");
            }
        }
    }

    #[test]
    fn pinhole_round_trip_strong_distortion_all_pixels() {
        let worst = max_round_trip_error(&strong());
        assert!(worst <= 1e-6, "worst round-trip error {worst:e} px");
    }

    #[test]
    fn pinhole_round_trip_without_distortion_all_pixels() {
        let worst = max_round_trip_error(&plain());
        assert!(worst <= 1e-9, "worst round-trip error {worst:e} px");
    }

    #[test]
    fn pinhole_behind_is_none() {
        for camera in [plain(), strong()] {
            for d in [
                Vector3::new(0.0, 0.0, -1.0),
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.3, -0.2, -0.0),
                Vector3::new(0.3, -0.2, -1e-300),
            ] {
                assert_eq!(camera.project(&d), None, "{d:?}");
            }
        }
    }

    #[test]
    fn pinhole_beyond_fold_is_none_and_degenerate() {
        // k1 = −0.3 alone: r(1 − 0.3 r²) peaks at r = 1/√0.9 with distorted radius ≈ 0.70.
        let camera = Pinhole::new(PinholeParams {
            k1: -0.3,
            ..Default::default()
        })
        .unwrap();
        assert!((camera.max_radius() - 1.0 / 0.9f64.sqrt()).abs() < 1e-9);
        assert_eq!(camera.project(&Vector3::new(2.0, 0.0, 1.0)), None);
        assert!(camera.project(&Vector3::new(1.0, 0.0, 1.0)).is_some());
        // Distorted radius 1.0 has no preimage: the undistortion cannot converge.
        let err = camera.bearing(Point2::new(819.5, 239.5)).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Degenerate);
        // Monotonic models have no limit.
        assert_eq!(strong().max_radius(), f64::INFINITY);
        assert_eq!(plain().max_radius(), f64::INFINITY);
    }

    #[test]
    fn pinhole_rejects_bad_params() {
        let bad = [
            PinholeParams {
                width: 0,
                ..Default::default()
            },
            PinholeParams {
                fx: 0.0,
                ..Default::default()
            },
            PinholeParams {
                fy: -1.0,
                ..Default::default()
            },
            PinholeParams {
                fx: f64::INFINITY,
                ..Default::default()
            },
            PinholeParams {
                cx: f64::NAN,
                ..Default::default()
            },
            PinholeParams {
                k3: f64::NAN,
                ..Default::default()
            },
            PinholeParams {
                p2: f64::NEG_INFINITY,
                ..Default::default()
            },
        ];
        for p in bad {
            let err = Pinhole::new(p).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::InvalidParameter, "{p:?}");
        }
    }

    #[test]
    fn non_finite_pixel_is_error() {
        let cameras: Vec<Box<dyn CameraModel>> = vec![
            Box::new(plain()),
            Box::new(strong()),
            Box::new(cylindrical()),
            Box::new(equirect()),
        ];
        for camera in &cameras {
            for p in [
                Point2::new(f64::NAN, 1.0),
                Point2::new(1.0, f64::INFINITY),
                Point2::new(f64::NEG_INFINITY, f64::NAN),
            ] {
                let err = camera.bearing(p).unwrap_err();
                assert_eq!(err.kind(), ErrorKind::NonFinite, "{} {p:?}", camera.name());
            }
        }
    }

    #[test]
    fn zero_and_non_finite_directions_project_to_none() {
        let cameras: Vec<Box<dyn CameraModel>> = vec![
            Box::new(plain()),
            Box::new(strong()),
            Box::new(cylindrical()),
            Box::new(equirect()),
        ];
        for camera in &cameras {
            for d in [
                Vector3::zeros(),
                Vector3::new(-0.0, 0.0, -0.0),
                Vector3::new(f64::NAN, 0.0, 1.0),
                Vector3::new(0.0, f64::INFINITY, 1.0),
                Vector3::new(0.0, 0.0, f64::INFINITY),
            ] {
                assert_eq!(camera.project(&d), None, "{} {d:?}", camera.name());
            }
        }
    }

    #[test]
    fn huge_pixels_give_unit_bearings() {
        let cameras: Vec<Box<dyn CameraModel>> = vec![
            Box::new(plain()),
            Box::new(cylindrical()),
            Box::new(equirect()),
        ];
        for camera in &cameras {
            let b = camera.bearing(Point2::new(1e300, -1e300)).unwrap();
            assert!((b.norm() - 1.0).abs() < 1e-12, "{}", camera.name());
        }
        // With distortion a pixel that far out has no converging undistortion.
        let err = strong().bearing(Point2::new(1e300, -1e300)).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Degenerate);
    }

    #[test]
    fn cylindrical_known_columns() {
        let camera = cylindrical();
        let b = camera.bearing(Point2::new(0.0, 127.5)).unwrap();
        assert!(close(&b, &Vector3::z(), 1e-15));
        let b = camera.bearing(Point2::new(256.0, 127.5)).unwrap();
        assert!(close(&b, &Vector3::x(), 1e-15), "{b:?}");
        let b = camera.bearing(Point2::new(512.0, 127.5)).unwrap();
        assert!(close(&b, &-Vector3::z(), 1e-15));
        let b = camera.bearing(Point2::new(768.0, 127.5)).unwrap();
        assert!(close(&b, &-Vector3::x(), 1e-15));
        // One focal length below the horizon: 45° down.
        let b = camera.bearing(Point2::new(0.0, 127.5 + 163.0)).unwrap();
        assert!(close(&b, &Vector3::new(0.0, 1.0, 1.0).normalize(), 1e-15));
        let p = camera.project(&Vector3::new(-1.0, 0.0, 0.0)).unwrap();
        assert!((p - Point2::new(768.0, 127.5)).norm() < 1e-9);
        // Slightly left of forward wraps to the right edge.
        let p = camera.project(&Vector3::new(-1e-3, 0.0, 1.0)).unwrap();
        assert!(p.x < 0.0 && p.x > -0.5, "{p:?}");
        let p = camera.project(&Vector3::new(-1e-2, 0.0, 1.0)).unwrap();
        assert!(p.x > 1022.0 && p.x < 1022.5, "{p:?}");
    }

    #[test]
    fn cylindrical_offset_shifts_azimuth() {
        let camera = Cylindrical::new(CylindricalParams {
            azimuth_offset: -FRAC_PI_2,
            ..CylindricalParams::new(1024, 256, 163.0)
        })
        .unwrap();
        // Column 0 looks left, column 256 forward.
        let b = camera.bearing(Point2::new(0.0, 127.5)).unwrap();
        assert!(close(&b, &-Vector3::x(), 1e-15));
        let b = camera.bearing(Point2::new(256.0, 127.5)).unwrap();
        assert!(close(&b, &Vector3::z(), 1e-15));
        let p = camera.project(&Vector3::z()).unwrap();
        assert!((p - Point2::new(256.0, 127.5)).norm() < 1e-9);
    }

    #[test]
    fn cylindrical_vertical_is_none() {
        let camera = cylindrical();
        assert_eq!(camera.project(&Vector3::new(0.0, -1.0, 0.0)), None);
        assert_eq!(camera.project(&Vector3::new(0.0, 1.0, -0.0)), None);
    }

    #[test]
    fn cylindrical_round_trip_all_pixels() {
        let worst = max_round_trip_error(&cylindrical());
        assert!(worst <= 1e-9, "worst round-trip error {worst:e} px");
    }

    #[test]
    fn equirectangular_known_values() {
        let camera = equirect();
        let b = camera.bearing(Point2::new(511.5, 255.5)).unwrap();
        assert!(close(&b, &Vector3::z(), 1e-15));
        let b = camera.bearing(Point2::new(767.5, 255.5)).unwrap();
        assert!(close(&b, &Vector3::x(), 1e-15), "{b:?}");
        let b = camera.bearing(Point2::new(255.5, 255.5)).unwrap();
        assert!(close(&b, &-Vector3::x(), 1e-15));
        let b = camera.bearing(Point2::new(100.0, -0.5)).unwrap();
        assert!(
            close(&b, &-Vector3::y(), 1e-15),
            "top edge is straight up: {b:?}"
        );
        let b = camera.bearing(Point2::new(511.5, 383.5)).unwrap();
        assert!(close(&b, &Vector3::new(0.0, 1.0, 1.0).normalize(), 1e-15));
        let p = camera.project(&Vector3::new(0.0, 0.0, -1.0)).unwrap();
        assert!(
            (p.x - 1023.5).abs() < 1e-9 || (p.x + 0.5).abs() < 1e-9,
            "{p:?}"
        );
        let p = camera.project(&Vector3::new(0.0, 1.0, 0.0)).unwrap();
        assert!((p.y - 511.5).abs() < 1e-9);
    }

    #[test]
    fn equirectangular_round_trip_all_pixels() {
        let camera = equirect();
        // Every pixel centre (the corners are poles, where columns are not recoverable).
        let mut worst: f64 = 0.0;
        for v in 0..512 {
            for u in 0..1024 {
                let p = Point2::new(f64::from(u), f64::from(v));
                let q = camera.project(&camera.bearing(p).unwrap()).unwrap();
                worst = worst.max((q - p).norm());
            }
        }
        assert!(worst <= 1e-9, "worst round-trip error {worst:e} px");
    }

    #[test]
    fn flags_and_angular_resolution() {
        assert!(!plain().wraps_horizontally());
        assert!(cylindrical().wraps_horizontally());
        assert!(equirect().wraps_horizontally());
        let p = Pinhole::new(PinholeParams {
            fx: 400.0,
            fy: 600.0,
            ..Default::default()
        })
        .unwrap();
        assert!((p.angular_resolution() - 1.0 / 500.0).abs() < 1e-18);
        assert!((cylindrical().angular_resolution() - TAU / 1024.0).abs() < 1e-18);
        assert!((equirect().angular_resolution() - TAU / 1024.0).abs() < 1e-18);
    }

    #[test]
    fn any_camera_parses_good_specs() {
        let c: AnyCamera = "pinhole:640,480,500,500,319.5,239.5".parse().unwrap();
        assert_eq!(c, AnyCamera::Pinhole(plain()));
        let c: AnyCamera =
            " pinhole : 640, 480, 500, 500, 319.5, 239.5, -0.3, 0.1, 0, 0.001, 0.001"
                .parse()
                .unwrap();
        assert_eq!(c, AnyCamera::Pinhole(strong()));
        assert_eq!(c.name(), "pinhole");
        let c: AnyCamera = "cylindrical:1024,256,163".parse().unwrap();
        assert_eq!(c, AnyCamera::Cylindrical(cylindrical()));
        let c: AnyCamera = "cylindrical:1024,256,163,100".parse().unwrap();
        let AnyCamera::Cylindrical(cyl) = &c else {
            panic!("{c:?}")
        };
        assert_eq!(cyl.params().cy, 100.0);
        let c: AnyCamera = "cylindrical:1024,256,163,100,0.5".parse().unwrap();
        let AnyCamera::Cylindrical(cyl) = &c else {
            panic!("{c:?}")
        };
        assert_eq!(cyl.params().azimuth_offset, 0.5);
        let c: AnyCamera = "equirectangular:1024,512".parse().unwrap();
        assert_eq!(c, AnyCamera::Equirectangular(equirect()));
        assert!(c.wraps_horizontally());
        // Delegation.
        let p = Point2::new(300.0, 100.0);
        assert_eq!(c.bearing(p).unwrap(), equirect().bearing(p).unwrap());
        assert_eq!(c.angular_resolution(), equirect().angular_resolution());
    }

    #[test]
    fn any_camera_display_round_trips() {
        for spec in [
            "pinhole:640,480,500,500,319.5,239.5",
            "pinhole:640,480,500.25,499.75,320.1,240.2,-0.3,0.1,0.01,0.001,-0.002",
            "cylindrical:1024,256,163,127.5,0.3",
            "equirectangular:1024,512",
        ] {
            let c: AnyCamera = spec.parse().unwrap();
            assert_eq!(c.to_string(), spec);
            assert_eq!(c.to_string().parse::<AnyCamera>().unwrap(), c);
        }
        let c = AnyCamera::from(cylindrical());
        assert_eq!(c.to_string().parse::<AnyCamera>().unwrap(), c);
    }

    #[test]
    fn any_camera_rejects_bad_specs() {
        let cases = [
            (
                "pinhole:640,x",
                "camera spec 'pinhole:640,x': 'x' is not a number",
            ),
            (
                "pinhole:640,480,500,500,319.5",
                "camera spec 'pinhole:640,480,500,500,319.5': pinhole takes 6 or 11 values \
                 (W,H,fx,fy,cx,cy[,k1,k2,k3,p1,p2]), got 5",
            ),
            (
                "pinhole:640,480,500,500,319.5,239.5,0.1",
                "camera spec 'pinhole:640,480,500,500,319.5,239.5,0.1': pinhole takes 6 or 11 \
                 values (W,H,fx,fy,cx,cy[,k1,k2,k3,p1,p2]), got 7",
            ),
            (
                "pinhole:640.5,480,500,500,319.5,239.5",
                "camera spec 'pinhole:640.5,480,500,500,319.5,239.5': '640.5' is not a positive \
                 integer",
            ),
            (
                "pinhole:640,480,-500,500,319.5,239.5",
                "camera spec 'pinhole:640,480,-500,500,319.5,239.5': fx must be positive and \
                 finite, got -500",
            ),
            (
                "pinhole:640,480,500,500,nan,239.5",
                "camera spec 'pinhole:640,480,500,500,nan,239.5': cx must be finite, got NaN",
            ),
            (
                "cylindrical:0,256,163",
                "camera spec 'cylindrical:0,256,163': width and height must be nonzero, got 0×256",
            ),
            (
                "cylindrical:1024,256",
                "camera spec 'cylindrical:1024,256': cylindrical takes 3 to 5 values \
                 (W,H,focal_v[,cy[,offset]]), got 2",
            ),
            (
                "equirectangular:1024",
                "camera spec 'equirectangular:1024': equirectangular takes 2 values (W,H), got 1",
            ),
            (
                "equirectangular:",
                "camera spec 'equirectangular:': '' is not a number",
            ),
            (
                "fisheye:640,480",
                "camera spec 'fisheye:640,480': unknown model 'fisheye' (expected pinhole, \
                 cylindrical or equirectangular)",
            ),
            (
                "pinhole",
                "camera spec 'pinhole': expected '<model>:<values>' with model pinhole, \
                 cylindrical or equirectangular",
            ),
        ];
        for (spec, message) in cases {
            let err = spec.parse::<AnyCamera>().unwrap_err();
            assert_eq!(
                err,
                GeometryError::InvalidParameter(message.to_string()),
                "{spec}"
            );
            let err: topomap_traits::Error = err.into();
            assert_eq!(err.kind(), ErrorKind::InvalidParameter);
        }
    }
}
