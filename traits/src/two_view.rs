//! Two-view geometry: correspondences, relative poses, models, minimal solvers and verifiers.

use nalgebra::{Matrix3, Point2, Rotation3, Unit, Vector3};

use crate::{CameraModel, Error, Result};

/// The space a solver or verifier works in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Space {
    /// Pixel coordinates, uncalibrated (fundamental matrix, homography).
    Pixels,
    /// Unit bearings in the camera frames, calibrated (essential matrices).
    Bearings,
}

/// Pixels of image A and image B, index-aligned.
pub type PixelPairs<'a> = (&'a [Point2<f64>], &'a [Point2<f64>]);
/// Bearings of image A and image B, index-aligned.
pub type BearingPairs<'a> = (&'a [Vector3<f64>], &'a [Vector3<f64>]);

/// Point correspondences between image A and image B, as pixels, as bearings, or both.
///
/// Index `i` refers to the same correspondence in every array. Pixels are `(column, row)`; bearings are
/// unit vectors in the camera frame (x right, y down, z forward).
///
/// `angular_resolution` (radians per pixel) converts pixel thresholds into angles for verifiers that
/// work on bearings; constructors from cameras fill it in, [`Correspondences::from_bearings`] takes it.
#[derive(Debug, Clone, Default)]
pub struct Correspondences {
    pixels_a: Vec<Point2<f64>>,
    pixels_b: Vec<Point2<f64>>,
    bearings_a: Vec<Vector3<f64>>,
    bearings_b: Vec<Vector3<f64>>,
    angular_resolution: Option<f64>,
}

fn check_len(a: usize, b: usize) -> Result<()> {
    if a != b {
        return Err(Error::invalid(format!(
            "correspondence arrays differ in length: {a} in A, {b} in B"
        )));
    }
    Ok(())
}

impl Correspondences {
    /// Pixel correspondences only (uncalibrated images).
    ///
    /// Errors: arrays of different lengths. Non-finite values are accepted here and reported by the
    /// verifier, so that the caller sees which correspondence is bad.
    pub fn from_pixels(pixels_a: Vec<Point2<f64>>, pixels_b: Vec<Point2<f64>>) -> Result<Self> {
        check_len(pixels_a.len(), pixels_b.len())?;
        Ok(Correspondences {
            pixels_a,
            pixels_b,
            ..Default::default()
        })
    }

    /// Bearing correspondences only. The bearings are normalized here; a zero-length bearing becomes
    /// NaN, which verifiers reject with [`NonFinite`](crate::ErrorKind::NonFinite).
    /// `angular_resolution` is radians per pixel (used to convert pixel thresholds).
    pub fn from_bearings(
        bearings_a: Vec<Vector3<f64>>,
        bearings_b: Vec<Vector3<f64>>,
        angular_resolution: f64,
    ) -> Result<Self> {
        check_len(bearings_a.len(), bearings_b.len())?;
        if !(angular_resolution.is_finite() && angular_resolution > 0.0) {
            return Err(Error::invalid(format!(
                "angular resolution must be positive and finite, got {angular_resolution}"
            )));
        }
        let norm = |v: Vec<Vector3<f64>>| -> Vec<Vector3<f64>> {
            v.into_iter()
                .map(|b| {
                    let n = b.norm();
                    if n > 0.0 {
                        b / n
                    } else {
                        Vector3::repeat(f64::NAN)
                    }
                })
                .collect()
        };
        Ok(Correspondences {
            bearings_a: norm(bearings_a),
            bearings_b: norm(bearings_b),
            angular_resolution: Some(angular_resolution),
            ..Default::default()
        })
    }

    /// Pixel correspondences with their bearings through two cameras.
    ///
    /// Errors: arrays of different lengths; a pixel the camera cannot turn into a bearing (the error
    /// names the correspondence).
    pub fn from_cameras(
        camera_a: &dyn CameraModel,
        camera_b: &dyn CameraModel,
        pixels_a: Vec<Point2<f64>>,
        pixels_b: Vec<Point2<f64>>,
    ) -> Result<Self> {
        check_len(pixels_a.len(), pixels_b.len())?;
        let mut bearings_a = Vec::with_capacity(pixels_a.len());
        let mut bearings_b = Vec::with_capacity(pixels_b.len());
        for (i, (pa, pb)) in pixels_a.iter().zip(&pixels_b).enumerate() {
            let ba = camera_a.bearing(*pa).map_err(|e| {
                Error::new(
                    crate::HasErrorKind::kind(&e),
                    format!("correspondence {i}, pixel A {pa:?}: {e}"),
                )
            })?;
            let bb = camera_b.bearing(*pb).map_err(|e| {
                Error::new(
                    crate::HasErrorKind::kind(&e),
                    format!("correspondence {i}, pixel B {pb:?}: {e}"),
                )
            })?;
            bearings_a.push(ba.into_inner());
            bearings_b.push(bb.into_inner());
        }
        let res = 0.5 * (camera_a.angular_resolution() + camera_b.angular_resolution());
        Ok(Correspondences {
            pixels_a,
            pixels_b,
            bearings_a,
            bearings_b,
            angular_resolution: Some(res),
        })
    }

    /// Number of correspondences.
    pub fn len(&self) -> usize {
        self.pixels_a.len().max(self.bearings_a.len())
    }

    /// Whether there are no correspondences.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pixels in A and B, if present.
    pub fn pixels(&self) -> Option<PixelPairs<'_>> {
        (!self.pixels_a.is_empty() || self.bearings_a.is_empty())
            .then_some((&self.pixels_a[..], &self.pixels_b[..]))
    }

    /// Bearings in A and B, if present.
    pub fn bearings(&self) -> Option<BearingPairs<'_>> {
        (!self.bearings_a.is_empty() || self.pixels_a.is_empty())
            .then_some((&self.bearings_a[..], &self.bearings_b[..]))
    }

    /// Pixels of correspondence `i` in A and B, if present.
    #[inline]
    pub fn pixel_pair(&self, i: usize) -> Option<(&Point2<f64>, &Point2<f64>)> {
        Some((self.pixels_a.get(i)?, self.pixels_b.get(i)?))
    }

    /// Bearings of correspondence `i` in A and B, if present.
    #[inline]
    pub fn bearing_pair(&self, i: usize) -> Option<(&Vector3<f64>, &Vector3<f64>)> {
        Some((self.bearings_a.get(i)?, self.bearings_b.get(i)?))
    }

    /// Radians per pixel, when known.
    pub fn angular_resolution(&self) -> Option<f64> {
        self.angular_resolution
    }

    /// Whether the data for `space` is present.
    pub fn has(&self, space: Space) -> bool {
        match space {
            Space::Pixels => self.pixels().is_some(),
            Space::Bearings => self.bearings().is_some(),
        }
    }

    /// The index of the first correspondence with a non-finite coordinate in `space`, if any.
    pub fn first_non_finite(&self, space: Space) -> Option<usize> {
        match space {
            Space::Pixels => self.pixels_a.iter().zip(&self.pixels_b).position(|(a, b)| {
                !(a.coords
                    .iter()
                    .chain(b.coords.iter())
                    .all(|v| v.is_finite()))
            }),
            Space::Bearings => self
                .bearings_a
                .iter()
                .zip(&self.bearings_b)
                .position(|(a, b)| !(a.iter().chain(b.iter()).all(|v| v.is_finite()))),
        }
    }

    /// The subset at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Correspondences {
        let pick2 = |v: &[Point2<f64>]| -> Vec<Point2<f64>> {
            if v.is_empty() {
                Vec::new()
            } else {
                indices.iter().map(|&i| v[i]).collect()
            }
        };
        let pick3 = |v: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
            if v.is_empty() {
                Vec::new()
            } else {
                indices.iter().map(|&i| v[i]).collect()
            }
        };
        Correspondences {
            pixels_a: pick2(&self.pixels_a),
            pixels_b: pick2(&self.pixels_b),
            bearings_a: pick3(&self.bearings_a),
            bearings_b: pick3(&self.bearings_b),
            angular_resolution: self.angular_resolution,
        }
    }
}

/// A relative pose between camera A and camera B: a point `X_A` in A's frame is `X_B = R·X_A + t` in
/// B's frame, with `|t| = 1` (scale is unobservable from two views).
///
/// Ground-plane angles (for a robot whose cameras' y axis points down along gravity) are measured from
/// A's forward direction (+z), counter-clockwise seen from above (towards −x, A's left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativePose {
    /// Rotation from A's frame to B's frame.
    pub rotation: Rotation3<f64>,
    /// Translation in B's frame, unit length.
    pub translation: Unit<Vector3<f64>>,
}

impl RelativePose {
    /// The unit direction from A's centre to B's centre, in A's frame: `C = −Rᵀ t`.
    pub fn direction_to_other(&self) -> Vector3<f64> {
        -(self.rotation.inverse() * self.translation.into_inner())
    }

    /// Heading towards B in A's ground plane, radians in (−π, π]: `φ = atan2(left, forward)` of
    /// [`direction_to_other`](Self::direction_to_other), i.e. the robot-frame `atan2(t_y, t_x)` with the
    /// robot's x forward and y left.
    pub fn ground_heading(&self) -> f64 {
        let c = self.direction_to_other();
        (-c.x).atan2(c.z)
    }

    /// Yaw of B relative to A, radians in (−π, π]: the angle of B's forward axis in A's ground plane,
    /// counter-clockwise seen from above (a rotation about −y).
    pub fn ground_yaw(&self) -> f64 {
        let f = self.rotation.inverse() * Vector3::z();
        (-f.x).atan2(f.z)
    }

    /// Angle between two rotations, radians (accurate for tiny angles:
    /// `θ = 2·asin(‖R₁ − R₂‖_F / 2√2)`).
    pub fn rotation_error(&self, other: &RelativePose) -> f64 {
        let d = (self.rotation.matrix() - other.rotation.matrix()).norm();
        2.0 * (d / (2.0 * std::f64::consts::SQRT_2)).min(1.0).asin()
    }

    /// Angle between the two translation directions, radians ([`angle_between`]).
    pub fn translation_error(&self, other: &RelativePose) -> f64 {
        angle_between(self.translation.as_ref(), other.translation.as_ref())
    }
}

/// The angle between two vectors, radians in `[0, π]`, accurate also for tiny angles (unlike the
/// arc cosine): `atan2(|a × b|, a · b)`. 0 when either vector is zero.
///
/// ```
/// use nalgebra::Vector3;
/// let a = Vector3::new(1.0, 0.0, 0.0);
/// let b = Vector3::new(1.0, 1e-9, 0.0);
/// assert!((topomap_traits::angle_between(&a, &b) - 1e-9).abs() < 1e-20);
/// assert!((topomap_traits::angle_between(&a, &-a) - std::f64::consts::PI).abs() < 1e-15);
/// ```
pub fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Which kind of model a verifier estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModelKind {
    /// Fundamental matrix on pixels: `p_Bᵀ F p_A = 0` (homogeneous pixels).
    Fundamental,
    /// Essential matrix on bearings: `b_Bᵀ E b_A = 0`.
    Essential,
    /// Planar-motion essential matrix `[[0,e2,0],[e4,0,e6],[0,e8,0]]` on bearings.
    PlanarEssential,
    /// Homography on pixels: `p_B ∝ H p_A`.
    Homography,
    /// A rotation of bearings, `b_B = R b_A` (the matrix is `R`): the model of a pure rotation,
    /// with no baseline, so no translation and no pose. Verifiers on bearings report it (with
    /// [`Outcome::PureRotation`]) when no sample gives an epipolar model because a rotation
    /// explains the correspondences exactly.
    Rotation,
}

/// A two-view model estimated by a verifier: the 3×3 matrix, its kind and, for calibrated models, the
/// relative pose chosen by cheirality.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoViewModel {
    /// What the matrix means.
    pub kind: ModelKind,
    /// The matrix, scaled to unit Frobenius norm (F, E) or with `H[2][2] = 1` when possible (H).
    pub matrix: Matrix3<f64>,
    /// The relative pose, for essential matrices when cheirality selected one.
    pub pose: Option<RelativePose>,
}

impl TwoViewModel {
    /// Heading towards the other camera in A's ground plane (see [`RelativePose::ground_heading`]).
    pub fn ground_heading(&self) -> Option<f64> {
        self.pose.as_ref().map(RelativePose::ground_heading)
    }
}

/// How a verification ended. A verifier names degeneracy instead of returning a silently wrong model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Outcome {
    /// A model with enough inliers that is not degenerate.
    Verified,
    /// A homography explains (nearly) all inliers of an F/E model: the scene is planar (or the motion
    /// a pure rotation with an uncalibrated model), so F/E and the pose are not determined.
    Planar,
    /// The bearings are explained by a rotation alone: no baseline, no translation direction.
    PureRotation,
    /// The best model has fewer inliers than the verifier's minimum.
    TooFewInliers,
    /// No sample gave a valid model (collinear or identical points and the like).
    Degenerate,
}

/// What a verifier found, with named fields.
#[derive(Debug, Clone, PartialEq)]
pub struct Verification {
    /// The best model (present for every outcome except [`Outcome::Degenerate`]).
    pub model: Option<TwoViewModel>,
    /// Inlier mask, one entry per input correspondence.
    pub inliers: Vec<bool>,
    /// Residual of every correspondence under `model`, in pixels (bearing verifiers convert angles with
    /// the angular resolution); empty without a model. Used for the dataset-wide σ_global.
    pub residuals: Vec<f64>,
    /// Robust score of the model (higher is better; the verifier documents its definition).
    pub score: f64,
    /// Number of hypotheses (RANSAC iterations) evaluated.
    pub iterations: usize,
    /// How it ended.
    pub outcome: Outcome,
    /// A-contrario significance of the model's inliers: `log10` of the number of false alarms, the
    /// number of models this good expected from unrelated images (below 0: fewer than one). `None`
    /// when the verifier does not compute it or found no model. See `topomap_robust::acontrario`.
    pub log10_nfa: Option<f64>,
    /// The same significance for the inliers off the support's largest structure, that structure
    /// and its tentative matches taken away: how much of the support one plane (one poster seen
    /// in two rooms, a ceiling of identical tiles, a brick wall) cannot account for. The structure
    /// is the largest plane (one homography on bearings within the inlier threshold), or for a
    /// pure rotation, which explains every point by one homography, the densest cap of the
    /// inliers. `+∞` when every inlier is on it, `None` when the verifier does not compute it.
    /// See `topomap_robust::structure`.
    pub log10_nfa_off_plane: Option<f64>,
    /// How well the support determines the translation: the median, over the inliers, of the
    /// angle between `R a` and `b` (the parallax left once the model's rotation is taken out),
    /// converted to pixels with the angular resolution. A few pixels mean the inliers behave as
    /// points at infinity and the translation (its sign above all) rests on little; see
    /// `topomap_graph::loops`, which lets better-determined links overrule such a pose. `None`
    /// without a pose or without bearings.
    pub parallax: Option<f64>,
}

impl Verification {
    /// Number of inliers.
    pub fn n_inliers(&self) -> usize {
        self.inliers.iter().filter(|&&b| b).count()
    }

    /// A verification that found no model.
    pub fn degenerate(n: usize, iterations: usize) -> Self {
        Verification {
            model: None,
            inliers: vec![false; n],
            residuals: Vec::new(),
            score: 0.0,
            iterations,
            outcome: Outcome::Degenerate,
            log10_nfa: None,
            log10_nfa_off_plane: None,
            parallax: None,
        }
    }
}

/// A minimal (or non-minimal) solver: the kernel inside a robust estimator.
///
/// Kernels are generic and write into caller-owned buffers; they are not object safe. A
/// [`Verifier`] wraps one (see `topomap-robust`).
///
/// Contract (conformance properties in `topomap-conformance::solver`):
/// - `recovers_planted_model`: on noise-free data from a planted model, one of the models appended by
///   [`solve`](MinimalSolver::solve) on any valid sample has residual < 1e-6 px on every point.
/// - `appends_at_most_max_models`: `solve` appends at most [`MAX_MODELS`](MinimalSolver::MAX_MODELS).
/// - `degenerate_sample_no_panic`: identical or collinear samples append nothing or finite models,
///   never panic.
pub trait MinimalSolver: Send + Sync {
    /// The solver's model type.
    type Model: Clone + Send + Sync + std::fmt::Debug;
    /// Number of correspondences in a minimal sample.
    const SAMPLE_SIZE: usize;
    /// Most models one sample can produce.
    const MAX_MODELS: usize;

    /// The space the solver reads.
    fn space(&self) -> Space;

    /// Solves from the correspondences at `sample` (length `SAMPLE_SIZE`), appending models to `out`.
    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<Self::Model>);

    /// Squared residual of correspondence `i` under `model`, in the solver's units (pixels² or
    /// radians²); `f64::INFINITY` (never NaN) for a missing or non-finite correspondence. Robust
    /// estimators call it point by point to stop scoring a hypothesis early.
    fn residual(&self, model: &Self::Model, data: &Correspondences, i: usize) -> f64;

    /// Squared residual of every correspondence into `out` (length `data.len()`). The default
    /// calls [`residual`](Self::residual) for each; override it when a batch is cheaper.
    fn residuals(&self, model: &Self::Model, data: &Correspondences, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.residual(model, data, i);
        }
    }

    /// Weighted non-minimal refit on `indices` (weights in `[0, 1]`, same length, or `None` for all 1),
    /// appending models to `out`. `start` is the current model (the RANSAC or IRLS estimate that
    /// selected `indices`): iterative refits start from it, linear ones may ignore it. Default: no
    /// refit.
    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        start: &Self::Model,
        out: &mut Vec<Self::Model>,
    ) {
        let _ = (data, indices, weights, start, out);
    }

    /// Cheap rejection of a sample before solving (collinearity, orientation). Default: accept.
    fn sample_ok(&self, data: &Correspondences, sample: &[usize]) -> bool {
        let _ = (data, sample);
        true
    }

    /// Rejection of a model given its sample (cheirality, orientation). Default: accept.
    fn model_ok(&self, model: &Self::Model, data: &Correspondences, sample: &[usize]) -> bool {
        let _ = (model, data, sample);
        true
    }

    /// Converts a model into the pipeline's [`TwoViewModel`], choosing a pose by cheirality on
    /// `inliers` where the model is calibrated.
    fn to_two_view(
        &self,
        model: &Self::Model,
        data: &Correspondences,
        inliers: &[usize],
    ) -> TwoViewModel;
}

/// A robust two-view verifier: given tentative correspondences, finds the model that explains most of
/// them and says which are inliers.
///
/// Contract (conformance properties in `topomap-conformance::verifier`, same names):
/// - `recovers_planted_model`: noise-free planted scene → `Verified`, all true inliers found.
/// - `accurate_under_noise`: 0.5 px noise → model error within the verifier's stated bound.
/// - `inlier_precision_recall`: at the verifier's stated outlier rate, precision and recall ≥ 0.95.
/// - `deterministic`: same data and seed → identical `Verification`.
/// - `too_few_is_error`: fewer than [`min_correspondences`](Verifier::min_correspondences) →
///   [`TooFewSamples`](crate::ErrorKind::TooFewSamples) error.
/// - `non_finite_is_error`: NaN/inf in the data the verifier reads →
///   [`NonFinite`](crate::ErrorKind::NonFinite) error.
/// - `degenerate_no_panic`: identical or collinear points → `Ok` with outcome `Degenerate`,
///   `TooFewInliers`, `Planar` or `PureRotation` (identical points have no parallax), or a
///   `Degenerate` error; never a panic.
/// - `names_pure_rotation` / `names_planar_scene` (for verifiers that claim to): a zero-baseline
///   scene → `PureRotation` (or `Planar` on pixels); a planar scene → `Planar`.
/// - `inlier_mask_len`: `inliers.len() == data.len()`.
pub trait Verifier: Send + Sync + std::fmt::Debug {
    /// The verifier's registry name (`"eight-point"`, `"planar"`, `"homography"`, `"five-point"`).
    fn name(&self) -> &str;

    /// The space the verifier reads.
    fn space(&self) -> Space;

    /// The fewest correspondences it accepts.
    fn min_correspondences(&self) -> usize;

    /// Robustly estimates a model from `data`, all random choices drawn from `seed`.
    fn verify(&self, data: &Correspondences, seed: u64) -> Result<Verification>;

    /// Like [`verify`](Verifier::verify) for a caller that only cares about models with at least
    /// `min_inliers` inliers (a graph builder whose similarity needs that many): the verifier may
    /// stop searching once such a model is ruled out with its confidence, so a pair without one
    /// costs little. Models with at least `min_inliers` inliers are found as reliably as by
    /// `verify`; below that the result may differ from `verify`'s. Default: `verify`.
    fn verify_at_least(
        &self,
        data: &Correspondences,
        seed: u64,
        min_inliers: usize,
    ) -> Result<Verification> {
        let _ = min_inliers;
        self.verify(data, seed)
    }
}

impl<V: Verifier + ?Sized> Verifier for Box<V> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn space(&self) -> Space {
        (**self).space()
    }
    fn min_correspondences(&self) -> usize {
        (**self).min_correspondences()
    }
    fn verify(&self, data: &Correspondences, seed: u64) -> Result<Verification> {
        (**self).verify(data, seed)
    }
    fn verify_at_least(
        &self,
        data: &Correspondences,
        seed: u64,
        min_inliers: usize,
    ) -> Result<Verification> {
        (**self).verify_at_least(data, seed, min_inliers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn heading_of_camera_to_the_left_is_plus_quarter_turn() {
        // B sits 1 m to A's left (−x), same orientation: X_B = X_A − C, so t = −C = (1, 0, 0).
        let pose = RelativePose {
            rotation: Rotation3::identity(),
            translation: Unit::new_normalize(Vector3::new(1.0, 0.0, 0.0)),
        };
        assert!((pose.direction_to_other() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((pose.ground_heading() - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn yaw_about_minus_y_is_counter_clockwise() {
        let yaw = 0.3;
        // B's axes are A's rotated by `yaw` about −y; R maps A to B, so R = R_{−y}(yaw)ᵀ.
        let r_b_in_a = Rotation3::from_axis_angle(&-Vector3::y_axis(), yaw);
        let pose = RelativePose {
            rotation: r_b_in_a.inverse(),
            translation: Vector3::z_axis(),
        };
        assert!((pose.ground_yaw() - yaw).abs() < 1e-12);
    }

    #[test]
    fn mismatched_lengths_are_an_error() {
        let e = Correspondences::from_pixels(vec![Point2::origin()], vec![]).unwrap_err();
        assert_eq!(
            crate::HasErrorKind::kind(&e),
            crate::ErrorKind::InvalidParameter
        );
    }

    #[test]
    fn zero_bearing_becomes_non_finite() {
        let c = Correspondences::from_bearings(vec![Vector3::zeros()], vec![Vector3::z()], 1e-3)
            .unwrap();
        assert_eq!(c.first_non_finite(Space::Bearings), Some(0));
        assert!(!c.has(Space::Pixels));
    }
}
