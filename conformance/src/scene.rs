//! Seeded synthetic two-view scenes with ground truth, their proptest strategies, and the error
//! measures the verifier suite judges estimates with.
//!
//! A scene is a plain function of [`SceneParams`] and a `u64` seed ([`generate`], ChaCha8 inside, so
//! the same seed gives the same scene on every machine); [`scene_strategy`] wraps it for proptest
//! (a strategy over the seed, not shrunk: a smaller seed is not a simpler scene).
//!
//! The cameras are implemented here ([`SyntheticPinhole`], [`SyntheticPanorama`]) so that the suite
//! needs nothing but `topomap-traits`. Pixels and bearings of every correspondence come through
//! [`Correspondences::from_cameras`], so a verifier may read either.
//!
//! ```
//! use topomap_conformance::scene::{generate, precision_recall, sampson_px, SceneKind, SceneParams};
//!
//! let scene = generate(&SceneParams::new(SceneKind::General, 100, 0.3, 0.0), 7);
//! assert_eq!(scene.correspondences.len(), 100);
//! assert_eq!(scene.is_inlier.iter().filter(|&&t| !t).count(), 30);
//! // Noise-free true correspondences lie on the planted fundamental matrix.
//! let (pa, pb) = scene.correspondences.pixels().unwrap();
//! for i in (0..100).filter(|&i| scene.is_inlier[i]) {
//!     assert!(sampson_px(&scene.fundamental, &pa[i], &pb[i]) < 1e-9);
//! }
//! assert_eq!(precision_recall(&scene.is_inlier, &scene.is_inlier), (1.0, 1.0));
//! ```

use std::f64::consts::{PI, TAU};
use std::fmt;

use nalgebra::{Matrix3, Point2, Point3, Rotation3, Unit, Vector3};
use proptest::arbitrary::any;
use proptest::strategy::Strategy;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{CameraModel, Correspondences, Error, RelativePose, Result};

/// Outliers are drawn again until they lie farther than this from the planted model, pixels
/// (Sampson distance to the epipolar geometry with the clean A pixel, or transfer distance for a
/// pure rotation).
///
/// 10 px rather than a bare 5 px: with outliers allowed at 5–10 px, a model a fraction of a pixel
/// off the planted one can take in a near-miss outlier at a lower robust cost, so a correct verifier
/// would fail noise-free exact recovery on some seeds (measured with the suite's reference
/// verifiers: 1 seed in ~6 for F and E).
pub const OUTLIER_MIN_DISTANCE_PX: f64 = 10.0;

/// Length of the baseline of the pinhole scenes, metres (points lie at depths 2–10 m).
pub const PINHOLE_BASELINE_M: f64 = 1.0;

/// Largest rotation angle of the pinhole scenes, radians (30°).
pub const PINHOLE_MAX_ROTATION: f64 = 30.0 * PI / 180.0;

/// Largest tilt (rotation about a horizontal axis) of [`SceneKind::PanoramicGeneral`], radians (5°).
pub const PANORAMIC_MAX_TILT: f64 = 5.0 * PI / 180.0;

// ---------------------------------------------------------------------------------------------
// Cameras
// ---------------------------------------------------------------------------------------------

/// The synthetic pinhole camera of the suite: `bearing = normalize((u − cx)/f, (v − cy)/f, 1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticPinhole {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Focal length in pixels.
    pub focal: f64,
    /// Principal point column.
    pub cx: f64,
    /// Principal point row.
    pub cy: f64,
}

impl SyntheticPinhole {
    /// The standard camera: 640×480, f = 500 px, principal point (319.5, 239.5).
    pub const STANDARD: SyntheticPinhole = SyntheticPinhole {
        width: 640,
        height: 480,
        focal: 500.0,
        cx: 319.5,
        cy: 239.5,
    };

    /// The calibration matrix `K`.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.focal, 0.0, self.cx, 0.0, self.focal, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// The inverse calibration matrix `K⁻¹` (closed form).
    pub fn k_inv(&self) -> Matrix3<f64> {
        let f = self.focal;
        Matrix3::new(
            1.0 / f,
            0.0,
            -self.cx / f,
            0.0,
            1.0 / f,
            -self.cy / f,
            0.0,
            0.0,
            1.0,
        )
    }
}

impl CameraModel for SyntheticPinhole {
    fn name(&self) -> &str {
        "pinhole"
    }

    fn width(&self) -> u32 {
        self.width
    }

    fn height(&self) -> u32 {
        self.height
    }

    fn bearing(&self, pixel: Point2<f64>) -> Result<Unit<Vector3<f64>>> {
        if !(pixel.x.is_finite() && pixel.y.is_finite()) {
            return Err(Error::non_finite(format!("pixel {pixel:?}")));
        }
        let v = Vector3::new(
            (pixel.x - self.cx) / self.focal,
            (pixel.y - self.cy) / self.focal,
            1.0,
        );
        Unit::try_new(v, 0.0).ok_or_else(|| Error::degenerate(format!("pixel {pixel:?}")))
    }

    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>> {
        if !(direction.iter().all(|v| v.is_finite()) && direction.z > 0.0) {
            return None;
        }
        let p = Point2::new(
            self.cx + self.focal * direction.x / direction.z,
            self.cy + self.focal * direction.y / direction.z,
        );
        (p.x.is_finite() && p.y.is_finite()).then_some(p)
    }

    fn angular_resolution(&self) -> f64 {
        1.0 / self.focal
    }
}

/// The synthetic cylindrical panorama of the suite: column `u` has azimuth `ψ = 2π·u/width`
/// (0 forward, increasing towards +x), and `bearing = normalize(sin ψ, (v − cy)/f_v, cos ψ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticPanorama {
    /// Width in pixels (360° of azimuth).
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Vertical focal length in pixels.
    pub focal_v: f64,
    /// Row of the horizon.
    pub cy: f64,
}

impl SyntheticPanorama {
    /// The standard panorama: 1024×256, f_v = 163 px, horizon at row 127.5.
    pub const STANDARD: SyntheticPanorama = SyntheticPanorama {
        width: 1024,
        height: 256,
        focal_v: 163.0,
        cy: 127.5,
    };
}

impl CameraModel for SyntheticPanorama {
    fn name(&self) -> &str {
        "cylindrical"
    }

    fn width(&self) -> u32 {
        self.width
    }

    fn height(&self) -> u32 {
        self.height
    }

    fn bearing(&self, pixel: Point2<f64>) -> Result<Unit<Vector3<f64>>> {
        if !(pixel.x.is_finite() && pixel.y.is_finite()) {
            return Err(Error::non_finite(format!("pixel {pixel:?}")));
        }
        let psi = TAU * pixel.x / f64::from(self.width);
        let v = Vector3::new(psi.sin(), (pixel.y - self.cy) / self.focal_v, psi.cos());
        Unit::try_new(v, 0.0).ok_or_else(|| Error::degenerate(format!("pixel {pixel:?}")))
    }

    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>> {
        if !direction.iter().all(|v| v.is_finite()) {
            return None;
        }
        let h = direction.x.hypot(direction.z);
        if h.is_nan() || h <= 0.0 {
            return None;
        }
        let w = f64::from(self.width);
        let u = wrap_column(direction.x.atan2(direction.z) * w / TAU, w);
        let v = self.cy + self.focal_v * direction.y / h;
        (u.is_finite() && v.is_finite()).then_some(Point2::new(u, v))
    }

    fn angular_resolution(&self) -> f64 {
        TAU / f64::from(self.width)
    }

    fn wraps_horizontally(&self) -> bool {
        true
    }
}

/// Wraps a column into `[−0.5, width − 0.5)`.
fn wrap_column(u: f64, width: f64) -> f64 {
    let w = (u + 0.5).rem_euclid(width) - 0.5;
    if w >= width - 0.5 { w - width } else { w }
}

/// The camera of a scene (both views use the same one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SyntheticCamera {
    /// A pinhole camera.
    Pinhole(SyntheticPinhole),
    /// A cylindrical panorama.
    Panorama(SyntheticPanorama),
}

impl SyntheticCamera {
    fn inner(&self) -> &dyn CameraModel {
        match self {
            SyntheticCamera::Pinhole(c) => c,
            SyntheticCamera::Panorama(c) => c,
        }
    }
}

impl CameraModel for SyntheticCamera {
    fn name(&self) -> &str {
        self.inner().name()
    }
    fn width(&self) -> u32 {
        self.inner().width()
    }
    fn height(&self) -> u32 {
        self.inner().height()
    }
    fn bearing(&self, pixel: Point2<f64>) -> Result<Unit<Vector3<f64>>> {
        self.inner().bearing(pixel)
    }
    fn project(&self, direction: &Vector3<f64>) -> Option<Point2<f64>> {
        self.inner().project(direction)
    }
    fn angular_resolution(&self) -> f64 {
        self.inner().angular_resolution()
    }
    fn wraps_horizontally(&self) -> bool {
        self.inner().wraps_horizontally()
    }
}

// ---------------------------------------------------------------------------------------------
// Scene kinds and parameters
// ---------------------------------------------------------------------------------------------

/// The kind of synthetic scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SceneKind {
    /// Pinhole cameras; random 3-D points at depths 2–10 m; rotation up to 30° about a random
    /// axis; baseline of 1 m in a random direction.
    General,
    /// Pinhole cameras and the motion of [`General`](SceneKind::General); all points on one random
    /// plane (tilted up to 50°, 3–6 m from A) in front of both cameras. Has a homography.
    Planar,
    /// Cylindrical panoramas on a robot on a flat floor: yaw about −y in (−π, π], baseline of
    /// 0.5–1 m in the x–z plane; points on walls 1–8 m away all around, −1…1.5 m above the camera.
    PanoramicPlanarMotion,
    /// Cylindrical panoramas, the points of
    /// [`PanoramicPlanarMotion`](SceneKind::PanoramicPlanarMotion), yaw plus a tilt of up to 5°,
    /// a baseline of 0.5–1 m in a random 3-D direction.
    PanoramicGeneral,
    /// Pinhole cameras, rotation as in [`General`](SceneKind::General), zero baseline. Has the
    /// infinite homography `K R K⁻¹`.
    PureRotation,
    /// Cylindrical panoramas, points as in
    /// [`PanoramicPlanarMotion`](SceneKind::PanoramicPlanarMotion), a yaw only, zero baseline.
    PanoramicPureRotation,
}

impl SceneKind {
    /// Whether the scene uses the cylindrical panorama.
    pub fn is_panoramic(self) -> bool {
        matches!(
            self,
            SceneKind::PanoramicPlanarMotion
                | SceneKind::PanoramicGeneral
                | SceneKind::PanoramicPureRotation
        )
    }

    /// Whether the cameras have a baseline (false for the pure rotations).
    pub fn has_baseline(self) -> bool {
        !matches!(
            self,
            SceneKind::PureRotation | SceneKind::PanoramicPureRotation
        )
    }

    /// The pure-rotation scene with the same cameras: [`PanoramicPureRotation`] for panoramic
    /// kinds, [`PureRotation`] otherwise.
    ///
    /// [`PanoramicPureRotation`]: SceneKind::PanoramicPureRotation
    /// [`PureRotation`]: SceneKind::PureRotation
    pub fn pure_rotation_counterpart(self) -> SceneKind {
        if self.is_panoramic() {
            SceneKind::PanoramicPureRotation
        } else {
            SceneKind::PureRotation
        }
    }

    /// The camera both views use.
    pub fn camera(self) -> SyntheticCamera {
        if self.is_panoramic() {
            SyntheticCamera::Panorama(SyntheticPanorama::STANDARD)
        } else {
            SyntheticCamera::Pinhole(SyntheticPinhole::STANDARD)
        }
    }
}

/// What to generate: the kind, the number of correspondences, the outlier fraction and the pixel
/// noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneParams {
    /// The kind of scene.
    pub kind: SceneKind,
    /// Number of correspondences (true ones plus outliers).
    pub n: usize,
    /// Fraction of outliers in `[0, 1]` (clamped; non-finite means 0). The count is
    /// `round(outlier_rate · n)`.
    pub outlier_rate: f64,
    /// Standard deviation of the Gaussian pixel noise per coordinate (negative or non-finite
    /// means 0).
    pub noise_px: f64,
}

impl SceneParams {
    /// Parameters from their parts.
    pub fn new(kind: SceneKind, n: usize, outlier_rate: f64, noise_px: f64) -> Self {
        SceneParams {
            kind,
            n,
            outlier_rate,
            noise_px,
        }
    }

    /// The number of outliers [`generate`] plants.
    pub fn n_outliers(&self) -> usize {
        let rate = if self.outlier_rate.is_finite() {
            self.outlier_rate.clamp(0.0, 1.0)
        } else {
            0.0
        };
        ((rate * self.n as f64).round() as usize).min(self.n)
    }

    fn noise(&self) -> f64 {
        if self.noise_px.is_finite() && self.noise_px > 0.0 {
            self.noise_px
        } else {
            0.0
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Scene
// ---------------------------------------------------------------------------------------------

/// A synthetic two-view scene with its ground truth.
///
/// Every per-correspondence vector has one entry per correspondence, in the order of
/// `correspondences`.
#[derive(Clone)]
pub struct Scene {
    /// The parameters it was generated from.
    pub params: SceneParams,
    /// The seed it was generated from.
    pub seed: u64,
    /// The camera of both views.
    pub camera: SyntheticCamera,
    /// The correspondences, with pixels (noisy) and their bearings.
    pub correspondences: Correspondences,
    /// Whether each correspondence is a true one (false: an outlier).
    pub is_inlier: Vec<bool>,
    /// Ground-truth relative pose. For the pure rotations the translation is undefined and set
    /// to +z.
    pub pose: RelativePose,
    /// The metric translation: `X_B = R·X_A + translation_m` (zero for the pure rotations).
    pub translation_m: Vector3<f64>,
    /// The 3-D point of each correspondence in A's frame, metres (for an outlier, the point whose
    /// B observation was replaced).
    pub points: Vec<Point3<f64>>,
    /// The planted homography in pixels (`p_B ∝ H p_A`, `H[2][2] = 1`): for
    /// [`SceneKind::Planar`] the plane's, for [`SceneKind::PureRotation`] `K R K⁻¹`; otherwise
    /// `None`.
    pub homography: Option<Matrix3<f64>>,
    /// The planted fundamental matrix in pixels, unit Frobenius norm. For panoramic scenes it is
    /// the essential matrix `[t]× R` (bearings); for the pure rotations it is zero (undefined).
    pub fundamental: Matrix3<f64>,
    /// The pixel noise the scene was generated with.
    pub noise_px: f64,
    /// Noise-free pixels in A of each correspondence.
    pub clean_a: Vec<Point2<f64>>,
    /// Noise-free pixels in B of each correspondence (for an outlier, where the true point
    /// projects, not the replaced observation).
    pub clean_b: Vec<Point2<f64>>,
}

impl fmt::Debug for Scene {
    /// A summary that is enough to regenerate the scene (parameters and seed), not the data.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Scene")
            .field("params", &self.params)
            .field("seed", &self.seed)
            .field("len", &self.correspondences.len())
            .field("n_outliers", &self.n_outliers())
            .field("rotation_deg", &self.pose.rotation.angle().to_degrees())
            .field("translation", &self.pose.translation.into_inner())
            .finish_non_exhaustive()
    }
}

impl Scene {
    /// Number of correspondences.
    pub fn len(&self) -> usize {
        self.is_inlier.len()
    }

    /// Whether the scene has no correspondences.
    pub fn is_empty(&self) -> bool {
        self.is_inlier.is_empty()
    }

    /// Number of planted outliers.
    pub fn n_outliers(&self) -> usize {
        self.is_inlier.iter().filter(|&&t| !t).count()
    }

    /// The planted essential matrix `[t]× R` (bearings; zero for the pure rotations).
    pub fn essential(&self) -> Matrix3<f64> {
        if self.params.kind.has_baseline() {
            skew(self.pose.translation.as_ref()) * self.pose.rotation.matrix()
        } else {
            Matrix3::zeros()
        }
    }

    /// Indices of the true correspondences.
    pub fn inlier_indices(&self) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.is_inlier[i]).collect()
    }
}

/// The cross-product matrix `[v]×`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

// ---------------------------------------------------------------------------------------------
// Generation
// ---------------------------------------------------------------------------------------------

/// One standard normal deviate (Box–Muller).
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

/// A uniformly distributed unit vector.
fn unit_sphere(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let z: f64 = rng.random_range(-1.0..=1.0);
    let phi: f64 = rng.random_range(0.0..TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vector3::new(r * phi.cos(), r * phi.sin(), z)
}

/// A yaw in (−π, π].
fn yaw(rng: &mut ChaCha8Rng) -> f64 {
    PI - rng.random_range(0.0..TAU)
}

/// The rotation `R` (A → B) of a camera B whose axes are A's turned by `yaw` about −y.
fn yaw_rotation(yaw: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&-Vector3::y_axis(), yaw).inverse()
}

/// The motion of one scene: rotation A → B, B's centre in A's frame, and a plane for Planar.
struct Motion {
    rotation: Rotation3<f64>,
    centre_b: Vector3<f64>,
    /// `(n, d)`: the plane `nᵀ X_A = d`.
    plane: Option<(Vector3<f64>, f64)>,
}

impl Motion {
    fn translation_m(&self) -> Vector3<f64> {
        -(self.rotation * self.centre_b)
    }
}

fn draw_motion(kind: SceneKind, rng: &mut ChaCha8Rng) -> Motion {
    let pinhole_rotation = |rng: &mut ChaCha8Rng| {
        let axis = Unit::new_normalize(unit_sphere(rng));
        Rotation3::from_axis_angle(&axis, rng.random_range(0.0..=PINHOLE_MAX_ROTATION))
    };
    match kind {
        SceneKind::General | SceneKind::Planar => {
            let rotation = pinhole_rotation(rng);
            let centre_b = unit_sphere(rng) * PINHOLE_BASELINE_M;
            let plane = (kind == SceneKind::Planar).then(|| {
                let tilt = rng.random_range(0.0..=50.0_f64.to_radians());
                let az = rng.random_range(0.0..TAU);
                let n = Vector3::new(tilt.sin() * az.cos(), tilt.sin() * az.sin(), tilt.cos());
                (n, rng.random_range(3.0..=6.0))
            });
            Motion {
                rotation,
                centre_b,
                plane,
            }
        }
        SceneKind::PureRotation => Motion {
            rotation: pinhole_rotation(rng),
            centre_b: Vector3::zeros(),
            plane: None,
        },
        SceneKind::PanoramicPlanarMotion => {
            let rotation = yaw_rotation(yaw(rng));
            let heading = yaw(rng);
            let length = rng.random_range(0.5..=1.0);
            Motion {
                rotation,
                centre_b: Vector3::new(-heading.sin(), 0.0, heading.cos()) * length,
                plane: None,
            }
        }
        SceneKind::PanoramicGeneral => {
            let turn = Rotation3::from_axis_angle(&-Vector3::y_axis(), yaw(rng));
            let az = rng.random_range(0.0..TAU);
            let tilt_axis = Vector3::x_axis();
            let tilt_axis = Rotation3::from_axis_angle(&Vector3::y_axis(), az) * tilt_axis;
            let tilt =
                Rotation3::from_axis_angle(&tilt_axis, rng.random_range(0.0..=PANORAMIC_MAX_TILT));
            // B's orientation in A's frame is tilt · turn; R maps A's frame to B's.
            let rotation = (tilt * turn).inverse();
            let length = rng.random_range(0.5..=1.0);
            Motion {
                rotation,
                centre_b: unit_sphere(rng) * length,
                plane: None,
            }
        }
        SceneKind::PanoramicPureRotation => Motion {
            rotation: yaw_rotation(yaw(rng)),
            centre_b: Vector3::zeros(),
            plane: None,
        },
    }
}

/// One candidate 3-D point in A's frame (not yet checked for visibility in B).
fn draw_point(
    kind: SceneKind,
    motion: &Motion,
    camera: &SyntheticCamera,
    rng: &mut ChaCha8Rng,
) -> Option<Point3<f64>> {
    match camera {
        SyntheticCamera::Pinhole(c) => {
            let u = rng.random_range(-0.5..f64::from(c.width) - 0.5);
            let v = rng.random_range(-0.5..f64::from(c.height) - 0.5);
            let ray = c.k_inv() * Vector3::new(u, v, 1.0); // z = 1
            let depth = match motion.plane {
                Some((n, d)) => {
                    let s = n.dot(&ray);
                    if s.is_nan() || s <= 1e-3 {
                        return None;
                    }
                    d / s
                }
                None => rng.random_range(2.0..=10.0),
            };
            (kind != SceneKind::Planar || (1.0..=30.0).contains(&depth))
                .then(|| Point3::from(ray * depth))
        }
        SyntheticCamera::Panorama(c) => {
            let psi = rng.random_range(0.0..TAU);
            let rho = rng.random_range(1.0..=8.0);
            let height = rng.random_range(-1.0..=1.5);
            let x = Point3::new(rho * psi.sin(), -height, rho * psi.cos());
            // Visible in A: inside the panorama's rows.
            let p = c.project(&x.coords)?;
            c.contains(p).then_some(x)
        }
    }
}

/// Whether `x` (A's frame) is seen by camera B, and where.
fn project_b(motion: &Motion, camera: &SyntheticCamera, x: &Point3<f64>) -> Option<Point2<f64>> {
    let xb = motion.rotation * x.coords + motion.translation_m();
    let near = match camera {
        SyntheticCamera::Pinhole(_) => xb.z > 0.5,
        SyntheticCamera::Panorama(_) => xb.x.hypot(xb.z) > 0.5,
    };
    if !near {
        return None;
    }
    let p = camera.project(&xb)?;
    camera.contains(p).then_some(p)
}

/// Planted models of a motion (unnormalized F or E, and H).
struct Models {
    essential: Matrix3<f64>,
    fundamental: Matrix3<f64>,
    homography: Option<Matrix3<f64>>,
}

fn models(kind: SceneKind, motion: &Motion, camera: &SyntheticCamera) -> Models {
    let t = motion.translation_m();
    let r = *motion.rotation.matrix();
    let essential = match Unit::try_new(t, 1e-12) {
        Some(t) if kind.has_baseline() => skew(t.as_ref()) * r,
        _ => Matrix3::zeros(),
    };
    match camera {
        SyntheticCamera::Pinhole(c) => {
            let fundamental = c.k_inv().transpose() * essential * c.k_inv();
            let homography = match (kind, motion.plane) {
                (SceneKind::Planar, Some((n, d))) => {
                    Some(c.k() * (r + t * n.transpose() / d) * c.k_inv())
                }
                (SceneKind::PureRotation, _) => Some(c.k() * r * c.k_inv()),
                _ => None,
            };
            Models {
                essential,
                fundamental,
                homography,
            }
        }
        SyntheticCamera::Panorama(_) => Models {
            essential,
            fundamental: essential,
            homography: None,
        },
    }
}

fn unit_frobenius(m: Matrix3<f64>) -> Matrix3<f64> {
    let n = m.norm();
    if n > 0.0 { m / n } else { m }
}

fn unit_h22(h: Matrix3<f64>) -> Matrix3<f64> {
    let s = h[(2, 2)];
    if s.abs() > 1e-12 {
        h / s
    } else {
        unit_frobenius(h)
    }
}

/// How far `b` (pixel in B) is from the planted model given the true pixel `a` in A, pixels.
fn off_model_px(
    kind: SceneKind,
    motion: &Motion,
    models: &Models,
    camera: &SyntheticCamera,
    a: &Point2<f64>,
    b: &Point2<f64>,
) -> f64 {
    match camera {
        SyntheticCamera::Pinhole(_) => match &models.homography {
            Some(h) if !kind.has_baseline() => transfer_px(h, a, b),
            _ => sampson_px(&models.fundamental, a, b),
        },
        SyntheticCamera::Panorama(_) => {
            let (Ok(ba), Ok(bb)) = (camera.bearing(*a), camera.bearing(*b)) else {
                return f64::INFINITY;
            };
            let res = camera.angular_resolution();
            if kind.has_baseline() {
                sampson_bearing(&models.essential, &ba, &bb) / res
            } else {
                let ra = motion.rotation * ba.into_inner();
                ra.cross(&bb).norm().atan2(ra.dot(&bb)) / res
            }
        }
    }
}

fn add_noise(
    camera: &SyntheticCamera,
    p: &Point2<f64>,
    sigma: f64,
    rng: &mut ChaCha8Rng,
) -> Point2<f64> {
    if sigma == 0.0 {
        return *p;
    }
    let q = Point2::new(p.x + sigma * normal(rng), p.y + sigma * normal(rng));
    if camera.wraps_horizontally() {
        Point2::new(wrap_column(q.x, f64::from(camera.width())), q.y)
    } else {
        q
    }
}

fn random_pixel(camera: &SyntheticCamera, rng: &mut ChaCha8Rng) -> Point2<f64> {
    Point2::new(
        rng.random_range(-0.5..f64::from(camera.width()) - 0.5),
        rng.random_range(-0.5..f64::from(camera.height()) - 0.5),
    )
}

/// A 3-D point in A's frame with its clean pixels in A and B.
type Visible = (Point3<f64>, Point2<f64>, Point2<f64>);

/// Generates the scene of `params` from `seed` (deterministic: ChaCha8).
///
/// Steps: draw the motion of the kind; draw 3-D points until `n` are seen inside both images
/// (if a motion leaves too little overlap, a new motion is drawn); project them (the clean
/// pixels); add Gaussian noise of `noise_px` per pixel coordinate; replace the B pixel of
/// `round(outlier_rate · n)` correspondences by a uniformly random pixel of image B whose Sampson
/// distance to the planted model (with the clean A pixel) exceeds [`OUTLIER_MIN_DISTANCE_PX`]
/// (correspondences near an epipole, where no such pixel exists, stay true ones); shuffle; compute
/// the bearings from the noisy pixels with the scene's camera.
///
/// Never panics. In the (practically unreachable) cases that no motion with enough overlap is
/// found after many attempts, or that too few correspondences can be made far-off outliers, the
/// scene holds fewer correspondences or fewer outliers than asked.
///
/// Complexity: O(n) expected.
pub fn generate(params: &SceneParams, seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kind = params.kind;
    let camera = kind.camera();
    let n = params.n;

    // Motion and points visible in both views.
    let mut best: Option<(Motion, Vec<Visible>)> = None;
    for _ in 0..50 {
        let motion = draw_motion(kind, &mut rng);
        let mut pts = Vec::with_capacity(n);
        let mut attempts = 0usize;
        let max_attempts = 200 * n.max(1);
        while pts.len() < n && attempts < max_attempts {
            attempts += 1;
            let Some(x) = draw_point(kind, &motion, &camera, &mut rng) else {
                continue;
            };
            let Some(pa) = camera.project(&x.coords) else {
                continue;
            };
            let Some(pb) = project_b(&motion, &camera, &x) else {
                continue;
            };
            pts.push((x, pa, pb));
        }
        let enough = pts.len() == n;
        if best.as_ref().is_none_or(|(_, b)| pts.len() > b.len()) {
            best = Some((motion, pts));
        }
        if enough {
            break;
        }
    }
    let (motion, pts) = match best {
        Some(b) => b,
        None => (
            Motion {
                rotation: Rotation3::identity(),
                centre_b: Vector3::z(),
                plane: None,
            },
            Vec::new(),
        ),
    };
    let n = pts.len();
    let params_used = SceneParams { n, ..*params };
    let n_out = params_used.n_outliers();
    let sigma = params.noise();
    let models = models(kind, &motion, &camera);

    // A far-off replacement B pixel for every correspondence where one exists (none near an
    // epipole, where every B pixel is close to the epipolar geometry to first order); the first
    // `n_out` correspondences that have one become the outliers.
    let mut replacement: Vec<Option<Point2<f64>>> = Vec::with_capacity(n);
    for (_, pa, _) in &pts {
        let mut found = None;
        for _ in 0..200 {
            let q = random_pixel(&camera, &mut rng);
            if off_model_px(kind, &motion, &models, &camera, pa, &q) > OUTLIER_MIN_DISTANCE_PX {
                found = Some(q);
                break;
            }
        }
        replacement.push(found);
    }
    let mut n_made = 0usize;
    let mut pixels_a = Vec::with_capacity(n);
    let mut pixels_b = Vec::with_capacity(n);
    let mut is_inlier = Vec::with_capacity(n);
    for ((_, pa, pb), q) in pts.iter().zip(&replacement) {
        pixels_a.push(add_noise(&camera, pa, sigma, &mut rng));
        match q {
            Some(q) if n_made < n_out => {
                n_made += 1;
                pixels_b.push(*q);
                is_inlier.push(false);
            }
            _ => {
                pixels_b.push(add_noise(&camera, pb, sigma, &mut rng));
                is_inlier.push(true);
            }
        }
    }

    // Shuffle so the outliers are spread.
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng);
    let permute2 = |v: &[Point2<f64>]| order.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let pixels_a = permute2(&pixels_a);
    let pixels_b = permute2(&pixels_b);
    let clean_a: Vec<Point2<f64>> = order.iter().map(|&i| pts[i].1).collect();
    let clean_b: Vec<Point2<f64>> = order.iter().map(|&i| pts[i].2).collect();
    let points: Vec<Point3<f64>> = order.iter().map(|&i| pts[i].0).collect();
    let is_inlier: Vec<bool> = order.iter().map(|&i| is_inlier[i]).collect();

    let correspondences =
        Correspondences::from_cameras(&camera, &camera, pixels_a, pixels_b).unwrap_or_default();

    let translation_m = if kind.has_baseline() {
        motion.translation_m()
    } else {
        Vector3::zeros()
    };
    let translation = Unit::try_new(translation_m, 1e-12).unwrap_or(Vector3::z_axis());
    Scene {
        params: params_used,
        seed,
        camera,
        correspondences,
        is_inlier,
        pose: RelativePose {
            rotation: motion.rotation,
            translation,
        },
        translation_m,
        points,
        homography: models.homography.map(unit_h22),
        fundamental: unit_frobenius(models.fundamental),
        noise_px: sigma,
        clean_a,
        clean_b,
    }
}

/// A proptest strategy of scenes of one kind: [`generate`] over an unshrunk `u64` seed.
///
/// ```
/// use topomap_conformance::proptest::prelude::*;
/// use topomap_conformance::scene::{scene_strategy, SceneKind};
///
/// proptest!(|(scene in scene_strategy(SceneKind::Planar, 50, 0.2, 0.5))| {
///     prop_assert_eq!(scene.len(), 50);
///     prop_assert!(scene.homography.is_some());
/// });
/// ```
pub fn scene_strategy(
    kind: SceneKind,
    n: usize,
    outlier_rate: f64,
    noise_px: f64,
) -> impl Strategy<Value = Scene> {
    params_strategy(SceneParams::new(kind, n, outlier_rate, noise_px))
}

/// [`scene_strategy`] from a [`SceneParams`].
pub fn params_strategy(params: SceneParams) -> impl Strategy<Value = Scene> {
    any::<u64>()
        .no_shrink()
        .prop_map(move |seed| generate(&params, seed))
}

// ---------------------------------------------------------------------------------------------
// Error measures
// ---------------------------------------------------------------------------------------------

/// Sampson distance of the pixel pair `(a, b)` to the fundamental matrix `f`, pixels (not
/// squared): `|p_bᵀ F p_a| / √((Fp_a)₁² + (Fp_a)₂² + (Fᵀp_b)₁² + (Fᵀp_b)₂²)` (Hartley &
/// Zisserman, eq. 11.9). Invariant to the scale of `f`. `0` for an exact fit of a zero-gradient
/// pair, `∞` for a non-zero error with zero gradient; NaN for non-finite input.
pub fn sampson_px(f: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let pa = Vector3::new(a.x, a.y, 1.0);
    let pb = Vector3::new(b.x, b.y, 1.0);
    let fa = f * pa;
    let ftb = f.transpose() * pb;
    let e = pb.dot(&fa);
    let den = fa.x * fa.x + fa.y * fa.y + ftb.x * ftb.x + ftb.y * ftb.y;
    if den > 0.0 {
        e.abs() / den.sqrt()
    } else if e == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

/// Symmetric transfer distance of `(a, b)` under the homography `h`, pixels (not squared):
/// `√((d(b, H a)² + d(a, H⁻¹ b)²) / 2)`. `∞` when `h` is singular or a point maps to infinity;
/// NaN for non-finite input.
pub fn transfer_px(h: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let Some(hinv) = h.try_inverse() else {
        return f64::INFINITY;
    };
    let map = |m: &Matrix3<f64>, p: &Point2<f64>| -> Option<Point2<f64>> {
        let q = m * Vector3::new(p.x, p.y, 1.0);
        (q.z != 0.0).then(|| Point2::new(q.x / q.z, q.y / q.z))
    };
    match (map(h, a), map(&hinv, b)) {
        (Some(ha), Some(hb)) => {
            let d1 = (b - ha).norm_squared();
            let d2 = (a - hb).norm_squared();
            ((d1 + d2) / 2.0).sqrt()
        }
        _ => f64::INFINITY,
    }
}

/// First-order angular (Sampson) error of the bearing pair `(a, b)` under the essential matrix
/// `e`, radians: `|bᵀEa| / √(|(I − aaᵀ)Eᵀb|² + |(I − bbᵀ)Ea|²)`, the tangent-plane gradients of
/// `bᵀEa` on the two unit spheres. Invariant to the scale of `e`; `∞` for a non-zero error with
/// zero gradient.
pub fn sampson_bearing(e: &Matrix3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let (a, b) = (a.normalize(), b.normalize());
    let ea = e * a;
    let etb = e.transpose() * b;
    let r = b.dot(&ea);
    let ga = etb - a * a.dot(&etb);
    let gb = ea - b * b.dot(&ea);
    let den = ga.norm_squared() + gb.norm_squared();
    if den > 0.0 {
        r.abs() / den.sqrt()
    } else if r == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

/// Precision and recall of an inlier mask against the truth: `TP/(TP+FP)` and `TP/(TP+FN)`.
///
/// A mask that marks nothing has precision 1; a truth with no inliers gives recall 1. The masks
/// are compared over the shorter length (the suite checks lengths separately, in
/// `inlier_mask_len`).
pub fn precision_recall(found: &[bool], truth: &[bool]) -> (f64, f64) {
    let (mut tp, mut fp, mut fneg) = (0usize, 0usize, 0usize);
    for (&f, &t) in found.iter().zip(truth) {
        match (f, t) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fneg += 1,
            (false, false) => {}
        }
    }
    let precision = if tp + fp == 0 {
        1.0
    } else {
        tp as f64 / (tp + fp) as f64
    };
    let recall = if tp + fneg == 0 {
        1.0
    } else {
        tp as f64 / (tp + fneg) as f64
    };
    (precision, recall)
}

// ---------------------------------------------------------------------------------------------
// Degenerate inputs
// ---------------------------------------------------------------------------------------------

/// `n` copies of the first correspondence of `scene` (pixels and bearings): every point
/// identical.
pub fn identical_points(scene: &Scene, n: usize) -> Correspondences {
    if scene.correspondences.is_empty() {
        return Correspondences::default();
    }
    scene.correspondences.select(&vec![0; n])
}

/// The correspondences of `scene` with every A observation moved onto one line of image A (for a
/// pinhole a straight image line through the middle of the image, for a panorama the horizon row,
/// whose bearings lie on a great circle); the B observations stay. Both ways, the A bearings are
/// coplanar, which leaves F, E and H undetermined.
pub fn collinear_in_a(scene: &Scene, seed: u64) -> Correspondences {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let camera = scene.camera;
    let Some((_, pb)) = scene.correspondences.pixels() else {
        return Correspondences::default();
    };
    let (w, h) = (f64::from(camera.width()), f64::from(camera.height()));
    let angle = rng.random_range(0.0..PI);
    let (s, c) = angle.sin_cos();
    let pa: Vec<Point2<f64>> = (0..pb.len())
        .map(|_| match camera {
            SyntheticCamera::Pinhole(_) => {
                // Points on the line through the image centre with direction (c, s), inside.
                let half = 0.45 * (w.min(h));
                let r = rng.random_range(-half..=half);
                Point2::new(0.5 * (w - 1.0) + r * c, 0.5 * (h - 1.0) + r * s)
            }
            SyntheticCamera::Panorama(p) => Point2::new(rng.random_range(-0.5..w - 0.5), p.cy),
        })
        .collect();
    Correspondences::from_cameras(&camera, &camera, pa, pb.to_vec()).unwrap_or_default()
}

/// `n` noise-free correspondences of points on one 3-D segment between two of the scene's true
/// points, seen by both cameras of the scene (collinear in both pinhole images). Points of the
/// segment that a camera cannot see are skipped, so the result may hold fewer than `n`.
///
/// Unlike [`identical_points`] and [`collinear_in_a`] this is not degenerate for every model:
/// points on a line determine a planar-motion essential matrix (2 degrees of freedom).
pub fn collinear_3d(scene: &Scene, n: usize, seed: u64) -> Correspondences {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let camera = scene.camera;
    let inl = scene.inlier_indices();
    if inl.len() < 2 {
        return Correspondences::default();
    }
    // The two true points farthest apart in A's image among a few draws.
    let (p, q) = {
        let mut best = (scene.points[inl[0]], scene.points[inl[1]], -1.0);
        for _ in 0..20 {
            let i = inl[rng.random_range(0..inl.len())];
            let j = inl[rng.random_range(0..inl.len())];
            let d = (scene.clean_a[i] - scene.clean_a[j]).norm();
            if d > best.2 {
                best = (scene.points[i], scene.points[j], d);
            }
        }
        (best.0, best.1)
    };
    let r = *scene.pose.rotation.matrix();
    let mut pa = Vec::with_capacity(n);
    let mut pb = Vec::with_capacity(n);
    for k in 0..n {
        let s = (k as f64 + 0.5) / n as f64;
        let x = p.coords + (q - p) * s;
        let xb = r * x + scene.translation_m;
        if let (Some(a), Some(b)) = (camera.project(&x), camera.project(&xb))
            && camera.contains(a)
            && camera.contains(b)
        {
            pa.push(a);
            pb.push(b);
        }
    }
    Correspondences::from_cameras(&camera, &camera, pa, pb).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [SceneKind; 6] = [
        SceneKind::General,
        SceneKind::Planar,
        SceneKind::PanoramicPlanarMotion,
        SceneKind::PanoramicGeneral,
        SceneKind::PureRotation,
        SceneKind::PanoramicPureRotation,
    ];

    fn bearings(s: &Scene) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let (a, b) = s.correspondences.bearings().unwrap();
        (a.to_vec(), b.to_vec())
    }

    #[test]
    fn scenes_are_deterministic_under_a_seed() {
        for kind in ALL {
            let p = SceneParams::new(kind, 80, 0.4, 0.5);
            let (s1, s2) = (generate(&p, 11), generate(&p, 11));
            assert_eq!(s1.is_inlier, s2.is_inlier);
            assert_eq!(s1.pose, s2.pose);
            assert_eq!(s1.correspondences.pixels(), s2.correspondences.pixels());
            assert_eq!(s1.correspondences.bearings(), s2.correspondences.bearings());
            assert_eq!(s1.clean_a, s2.clean_a);
            let s3 = generate(&p, 12);
            assert_ne!(s1.correspondences.pixels(), s3.correspondences.pixels());
        }
    }

    #[test]
    fn scenes_have_requested_size_and_outlier_fraction() {
        for kind in ALL {
            for (n, rate) in [(200, 0.5), (200, 0.7), (37, 0.3), (10, 0.0), (5, 1.0)] {
                let s = generate(&SceneParams::new(kind, n, rate, 0.5), 3);
                assert_eq!(s.len(), n, "{kind:?}");
                assert_eq!(s.correspondences.len(), n);
                assert_eq!(s.clean_a.len(), n);
                assert_eq!(s.points.len(), n);
                let expect = (rate * n as f64).round() as usize;
                assert_eq!(s.n_outliers(), expect, "{kind:?} n={n} rate={rate}");
            }
        }
    }

    #[test]
    fn outliers_are_spread_by_the_shuffle() {
        let s = generate(&SceneParams::new(SceneKind::General, 200, 0.5, 0.0), 5);
        let first_half = s.is_inlier[..100].iter().filter(|&&t| !t).count();
        assert!((30..=70).contains(&first_half), "{first_half}");
    }

    #[test]
    fn inliers_satisfy_planted_essential_on_bearings_noise_free() {
        for kind in ALL.into_iter().filter(|k| k.has_baseline()) {
            for seed in 0..10 {
                let s = generate(&SceneParams::new(kind, 100, 0.3, 0.0), seed);
                let e = s.essential();
                let (a, b) = bearings(&s);
                for i in s.inlier_indices() {
                    let r = b[i].dot(&(e * a[i]));
                    assert!(r.abs() < 1e-12, "{kind:?} seed {seed}: bᵀEa = {r}");
                }
                // Outliers are off the model by more than the promised distance.
                let res = s.camera.angular_resolution();
                for i in (0..s.len()).filter(|&i| !s.is_inlier[i]) {
                    let d = sampson_bearing(&e, &a[i], &b[i]) / res;
                    if kind.is_panoramic() {
                        assert!(d > OUTLIER_MIN_DISTANCE_PX, "{kind:?} outlier at {d} px");
                    } else {
                        assert!(
                            d > 0.5 * OUTLIER_MIN_DISTANCE_PX,
                            "{kind:?} outlier at {d} px"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn points_are_in_front_of_both_cameras_and_inside_both_images() {
        for kind in ALL {
            let s = generate(&SceneParams::new(kind, 100, 0.0, 0.0), 9);
            let r = s.pose.rotation.matrix();
            for (i, x) in s.points.iter().enumerate() {
                let xb = r * x.coords + s.translation_m;
                if !kind.is_panoramic() {
                    assert!(x.z > 0.0 && xb.z > 0.0, "{kind:?}");
                } else if kind == SceneKind::PanoramicPlanarMotion {
                    let rho = x.x.hypot(x.z);
                    assert!((1.0..=8.0).contains(&rho));
                }
                assert!(
                    s.camera.contains(s.clean_a[i]),
                    "{kind:?} {:?}",
                    s.clean_a[i]
                );
                assert!(
                    s.camera.contains(s.clean_b[i]),
                    "{kind:?} {:?}",
                    s.clean_b[i]
                );
                let pb = s.camera.project(&xb).unwrap();
                assert!((pb - s.clean_b[i]).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn panoramic_points_lie_all_around() {
        let s = generate(
            &SceneParams::new(SceneKind::PanoramicPlanarMotion, 200, 0.0, 0.0),
            2,
        );
        let (a, _) = bearings(&s);
        assert!(a.iter().filter(|b| b.z < 0.0).count() > 50);
        assert!(a.iter().filter(|b| b.x < 0.0).count() > 50);
    }

    #[test]
    fn planar_motion_has_zero_y_translation_and_rotation_about_y() {
        for seed in 0..50 {
            let s = generate(
                &SceneParams::new(SceneKind::PanoramicPlanarMotion, 20, 0.0, 0.0),
                seed,
            );
            assert!(s.pose.translation.y.abs() < 1e-12);
            let axis = s.pose.rotation.axis().map(|a| a.into_inner());
            if let Some(axis) = axis {
                assert!(axis.x.abs() < 1e-9 && axis.z.abs() < 1e-9, "{axis:?}");
            }
            // Yaw and heading cover (−π, π]: the ground-plane helpers agree with the rotation.
            let yaw = s.pose.ground_yaw();
            let r = Rotation3::from_axis_angle(&-Vector3::y_axis(), yaw).inverse();
            assert!((r.matrix() - s.pose.rotation.matrix()).norm() < 1e-12);
        }
    }

    #[test]
    fn pixel_models_fit_noise_free_inliers() {
        for seed in 0..10 {
            for kind in [SceneKind::General, SceneKind::Planar] {
                let s = generate(&SceneParams::new(kind, 100, 0.5, 0.0), seed);
                let (pa, pb) = s.correspondences.pixels().unwrap();
                for i in 0..s.len() {
                    let d = sampson_px(&s.fundamental, &pa[i], &pb[i]);
                    if s.is_inlier[i] {
                        assert!(d < 1e-9, "{kind:?}: {d}");
                    } else {
                        assert!(d > OUTLIER_MIN_DISTANCE_PX, "{kind:?}: outlier at {d}");
                    }
                }
                if kind == SceneKind::Planar {
                    let h = s.homography.unwrap();
                    assert!((h[(2, 2)] - 1.0).abs() < 1e-12);
                    for i in s.inlier_indices() {
                        let d = transfer_px(&h, &pa[i], &pb[i]);
                        assert!(d < 1e-8, "transfer {d}");
                    }
                }
            }
            let s = generate(
                &SceneParams::new(SceneKind::PureRotation, 100, 0.5, 0.0),
                seed,
            );
            let (pa, pb) = s.correspondences.pixels().unwrap();
            let h = s.homography.unwrap();
            for i in 0..s.len() {
                let d = transfer_px(&h, &pa[i], &pb[i]);
                if s.is_inlier[i] {
                    assert!(d < 1e-8);
                } else {
                    assert!(d > OUTLIER_MIN_DISTANCE_PX);
                }
            }
        }
    }

    #[test]
    fn pure_rotation_bearings_are_rotated() {
        for kind in [SceneKind::PureRotation, SceneKind::PanoramicPureRotation] {
            let s = generate(&SceneParams::new(kind, 50, 0.0, 0.0), 4);
            let (a, b) = bearings(&s);
            for i in 0..s.len() {
                assert!((s.pose.rotation * a[i] - b[i]).norm() < 1e-12);
            }
            assert_eq!(s.translation_m, Vector3::zeros());
        }
    }

    #[test]
    fn noise_has_requested_standard_deviation() {
        let s = generate(&SceneParams::new(SceneKind::General, 2000, 0.0, 0.5), 1);
        let (pa, _) = s.correspondences.pixels().unwrap();
        let d: Vec<f64> = pa
            .iter()
            .zip(&s.clean_a)
            .flat_map(|(p, c)| [p.x - c.x, p.y - c.y])
            .collect();
        let sd = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
        assert!((sd - 0.5).abs() < 0.03, "{sd}");
    }

    #[test]
    fn ground_truth_is_consistent_with_rotation_bound() {
        for seed in 0..30 {
            let s = generate(&SceneParams::new(SceneKind::General, 30, 0.0, 0.0), seed);
            assert!(s.pose.rotation.angle() <= PINHOLE_MAX_ROTATION + 1e-12);
            assert!((s.translation_m.norm() - PINHOLE_BASELINE_M).abs() < 1e-12);
        }
    }

    #[test]
    fn panorama_round_trips_and_wraps() {
        let c = SyntheticPanorama::STANDARD;
        for &(u, v) in &[(0.0, 127.5), (1023.4, 3.0), (-0.4, 250.0), (512.0, 0.0)] {
            let p = Point2::new(u, v);
            let q = c.project(&c.bearing(p).unwrap()).unwrap();
            assert!((p - q).norm() < 1e-9, "{p:?} {q:?}");
        }
        let behind = c.project(&Vector3::new(0.0, 0.0, -1.0)).unwrap();
        assert!((behind.x - 512.0).abs() < 1e-9);
        assert!(c.bearing(Point2::new(f64::NAN, 0.0)).is_err());
    }

    #[test]
    fn precision_recall_counts() {
        let truth = [true, true, false, false];
        assert_eq!(
            precision_recall(&[true, false, true, false], &truth),
            (0.5, 0.5)
        );
        assert_eq!(precision_recall(&[false; 4], &truth), (1.0, 0.0));
        assert_eq!(precision_recall(&[true; 4], &truth), (0.5, 1.0));
    }

    #[test]
    fn degenerate_inputs_have_the_promised_shape() {
        let s = generate(&SceneParams::new(SceneKind::General, 50, 0.2, 0.0), 1);
        let id = identical_points(&s, 30);
        let (pa, _) = id.pixels().unwrap();
        assert!(pa.iter().all(|p| *p == pa[0]));
        assert_eq!(id.len(), 30);
        let col = collinear_in_a(&s, 2);
        let (ba, _) = col.bearings().unwrap();
        let normal = ba[0].cross(&ba[1]).normalize();
        assert!(ba.iter().all(|b| b.dot(&normal).abs() < 1e-12));
        let line = collinear_3d(&s, 40, 3);
        assert!(line.len() >= 30);
        let (ba, bb) = line.bearings().unwrap();
        let e = s.essential();
        assert!(
            ba.iter()
                .zip(bb)
                .all(|(a, b)| b.dot(&(e * a)).abs() < 1e-12)
        );
        let p = generate(
            &SceneParams::new(SceneKind::PanoramicPlanarMotion, 50, 0.2, 0.0),
            1,
        );
        let col = collinear_in_a(&p, 2);
        let (ba, _) = col.bearings().unwrap();
        assert!(ba.iter().all(|b| b.y.abs() < 1e-12));
    }

    #[test]
    fn odd_parameters_do_not_panic() {
        let s = generate(
            &SceneParams::new(SceneKind::General, 0, f64::NAN, f64::INFINITY),
            0,
        );
        assert!(s.is_empty());
        let s = generate(&SceneParams::new(SceneKind::Planar, 3, 7.0, -1.0), 0);
        assert_eq!(s.n_outliers(), 3);
        assert_eq!(s.noise_px, 0.0);
        assert!(
            identical_points(
                &generate(&SceneParams::new(SceneKind::General, 0, 0.0, 0.0), 0),
                5
            )
            .is_empty()
        );
    }
}
