//! Conformance suite for [`Verifier`]: one property function per statement of the trait's contract
//! (see `topomap_traits::two_view::Verifier`), the [`VerifierBounds`] a verifier is held to, and the
//! [`verifier_conformance!`](crate::verifier_conformance) macro that turns them into tests.
//!
//! Every property takes the verifier as `&dyn Verifier` (except [`works_through_box`], which needs
//! the concrete type) and returns `Result<(), TestCaseError>`, so it can be called from a
//! hand-written `proptest!` block with other scenes. Calls to the verifier are wrapped in
//! [`std::panic::catch_unwind`]: a panic is a failed property, not an aborted test run.
//!
//! How an estimate is judged ([`model_error`]):
//! - [`ModelKind::Essential`] / [`ModelKind::PlanarEssential`]: the model must carry a pose; rotation
//!   and translation-direction errors against the ground truth, degrees. The translation sign
//!   counts (the verifier chooses the pose by cheirality).
//! - [`ModelKind::Fundamental`]: mean Sampson distance of the clean (noise-free) true
//!   correspondences under the estimated F, pixels.
//! - [`ModelKind::Homography`]: mean symmetric transfer distance of the clean true correspondences,
//!   pixels.
//!
//! ```
//! use topomap_conformance::scene::{generate, SceneKind, SceneParams};
//! use topomap_conformance::verifier::{precision_recall_of, VerifierBounds};
//!
//! let bounds = VerifierBounds::five_point();
//! assert_eq!(bounds.scene, SceneKind::General);
//! let scene = generate(&bounds.scene_params(), 1);
//! // A "verifier" that marks exactly the true inliers has precision and recall 1.
//! assert_eq!(precision_recall_of(&scene.is_inlier, &scene), (1.0, 1.0));
//! ```

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};

use proptest::test_runner::TestCaseError;
use topomap_traits::{
    Correspondences, ErrorKind, HasErrorKind, ModelKind, Outcome, Space, TwoViewModel,
    Verification, Verifier,
};

use crate::scene::{
    Scene, SceneKind, SceneParams, collinear_3d, collinear_in_a, identical_points,
    precision_recall, sampson_px, transfer_px,
};

/// Noise-free recovery: largest rotation and translation-direction error, radians.
pub const NOISE_FREE_ANGLE_RAD: f64 = 1e-6;

/// Noise-free recovery: largest mean Sampson (F) or transfer (H) error of the clean true
/// correspondences, pixels.
pub const NOISE_FREE_MODEL_PX: f64 = 1e-6;

/// The seed of the scenes of the deterministic (non-proptest) properties in
/// [`verifier_conformance!`](crate::verifier_conformance).
pub const FIXED_SEED: u64 = 0x7090_2024;

/// What a verifier promises: the scene it is tested on and the accuracy it reaches there.
///
/// The constructors hold the targets of the standard verifiers; change a field with struct-update
/// syntax, e.g. `VerifierBounds { detects_planar: false, ..VerifierBounds::eight_point() }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerifierBounds {
    /// The scene kind the verifier is tested on.
    pub scene: SceneKind,
    /// Number of correspondences per scene.
    pub n: usize,
    /// Fraction of outliers the verifier must cope with.
    pub outlier_rate: f64,
    /// Pixel noise (standard deviation per coordinate) of `accurate_under_noise` and
    /// `inlier_precision_recall`.
    pub noise_px: f64,
    /// Largest rotation error under noise, degrees (essential models).
    pub max_rotation_deg: f64,
    /// Largest translation-direction error under noise, degrees (essential models; for planar motion
    /// this is the heading error).
    pub max_translation_deg: f64,
    /// Largest model error under noise, pixels: the mean Sampson distance for F, the mean symmetric
    /// transfer distance for H, of the clean true correspondences under the estimate.
    pub max_model_error_px: f64,
    /// Smallest precision of the inlier mask (fraction of marked correspondences that are true).
    pub min_precision: f64,
    /// Smallest recall of the inlier mask (fraction of true correspondences that are marked).
    pub min_recall: f64,
    /// Whether the verifier names a pure rotation ([`Outcome::PureRotation`]; a verifier on pixels
    /// may say [`Outcome::Planar`] instead, which its model cannot tell apart).
    pub detects_pure_rotation: bool,
    /// Whether the verifier names a planar scene ([`Outcome::Planar`]).
    pub detects_planar: bool,
    /// The model kind a verified scene must get (`None`: any kind); a five-point verifier must
    /// return an essential matrix, not a fundamental matrix that fits the same pixels.
    pub model_kind: Option<ModelKind>,
}

impl VerifierBounds {
    /// Bounds of the normalized eight-point fundamental-matrix verifier (`"eight-point"`):
    /// [`SceneKind::General`], N = 200, 50 % outliers, 0.5 px noise; mean Sampson distance of the
    /// clean true correspondences ≤ 0.5 px; precision and recall ≥ 0.95; names planar scenes and
    /// pure rotations (as [`Outcome::Planar`]). No pose, so the angle bounds are infinite.
    pub fn eight_point() -> Self {
        VerifierBounds {
            scene: SceneKind::General,
            n: 200,
            outlier_rate: 0.5,
            noise_px: 0.5,
            max_rotation_deg: f64::INFINITY,
            max_translation_deg: f64::INFINITY,
            max_model_error_px: 0.5,
            min_precision: 0.95,
            min_recall: 0.95,
            detects_pure_rotation: true,
            detects_planar: true,
            model_kind: Some(ModelKind::Fundamental),
        }
    }

    /// Bounds of the five-point essential-matrix verifier (`"five-point"`, Nistér/Stewénius):
    /// [`SceneKind::General`], N = 200, 50 % outliers, 0.5 px noise; rotation ≤ 0.75°, translation
    /// direction ≤ 2.5°; precision and recall ≥ 0.95; names pure rotations and planar scenes.
    ///
    /// The angle bounds sit above the statistical limit of these scenes, not at a typical error:
    /// the maximum-likelihood pose (Levenberg–Marquardt on the true inliers, started at the truth)
    /// has a median rotation error near 0.03° but reaches 0.52° / 1.36° on hard sideways-motion
    /// seeds (for example seed 17660896805661350595), so a bound of 0.5° would fail a perfect
    /// estimator.
    pub fn five_point() -> Self {
        VerifierBounds {
            scene: SceneKind::General,
            n: 200,
            outlier_rate: 0.5,
            noise_px: 0.5,
            max_rotation_deg: 0.75,
            max_translation_deg: 2.5,
            max_model_error_px: f64::INFINITY,
            min_precision: 0.95,
            min_recall: 0.95,
            detects_pure_rotation: true,
            detects_planar: true,
            model_kind: Some(ModelKind::Essential),
        }
    }

    /// Bounds of the eight-point essential-matrix verifier on bearings
    /// (`"eight-point-essential"`): the same as [`five_point`](Self::five_point).
    pub fn eight_point_essential() -> Self {
        Self::five_point()
    }

    /// Bounds of the planar-motion verifier (`"planar"`, the planar 4-point essential matrix of
    /// the seed papers): [`SceneKind::PanoramicPlanarMotion`], N = 200, 70 % outliers, 0.5 px noise;
    /// rotation (yaw) ≤ 0.5°, translation direction (heading) ≤ 2°; precision and recall ≥ 0.95;
    /// names pure rotations (yaw only); planar scenes are not its concern.
    pub fn planar() -> Self {
        VerifierBounds {
            scene: SceneKind::PanoramicPlanarMotion,
            n: 200,
            outlier_rate: 0.7,
            noise_px: 0.5,
            max_rotation_deg: 0.5,
            max_translation_deg: 2.0,
            max_model_error_px: f64::INFINITY,
            min_precision: 0.95,
            min_recall: 0.95,
            detects_pure_rotation: true,
            detects_planar: false,
            model_kind: Some(ModelKind::PlanarEssential),
        }
    }

    /// Bounds of the homography verifier (`"homography"`, normalized 4-point DLT):
    /// [`SceneKind::Planar`], N = 200, 50 % outliers, 0.5 px noise; mean symmetric transfer
    /// distance of the clean true correspondences ≤ 0.5 px; precision and recall ≥ 0.95; names
    /// nothing (a homography is the right model of both degeneracies).
    pub fn homography() -> Self {
        VerifierBounds {
            scene: SceneKind::Planar,
            n: 200,
            outlier_rate: 0.5,
            noise_px: 0.5,
            max_rotation_deg: f64::INFINITY,
            max_translation_deg: f64::INFINITY,
            max_model_error_px: 0.5,
            min_precision: 0.95,
            min_recall: 0.95,
            detects_pure_rotation: false,
            detects_planar: false,
            model_kind: Some(ModelKind::Homography),
        }
    }

    /// The bounds of a standard verifier by its registry name (`"eight-point"`,
    /// `"eight-point-essential"`, `"five-point"`, `"planar"`, `"homography"`).
    pub fn for_name(name: &str) -> Option<Self> {
        match name {
            "eight-point" => Some(Self::eight_point()),
            "eight-point-essential" => Some(Self::eight_point_essential()),
            "five-point" => Some(Self::five_point()),
            "planar" => Some(Self::planar()),
            "homography" => Some(Self::homography()),
            _ => None,
        }
    }

    /// The noisy scene with outliers of `accurate_under_noise` and `inlier_precision_recall`.
    pub fn scene_params(&self) -> SceneParams {
        SceneParams::new(self.scene, self.n, self.outlier_rate, self.noise_px)
    }

    /// The noise-free scene (with outliers) of `recovers_planted_model`.
    pub fn noise_free_params(&self) -> SceneParams {
        SceneParams::new(self.scene, self.n, self.outlier_rate, 0.0)
    }

    /// The pure-rotation scene of `names_pure_rotation` (same cameras, noise and outliers).
    pub fn pure_rotation_params(&self) -> SceneParams {
        SceneParams::new(
            self.scene.pure_rotation_counterpart(),
            self.n,
            self.outlier_rate,
            self.noise_px,
        )
    }

    /// The planar scene of `names_planar_scene` (pinhole, same noise and outliers).
    pub fn planar_params(&self) -> SceneParams {
        SceneParams::new(SceneKind::Planar, self.n, self.outlier_rate, self.noise_px)
    }
}

/// The error of an estimated model against a scene's ground truth (see [`model_error`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModelError {
    /// Pose errors, degrees.
    Pose {
        /// Rotation error (angle of `R̂ Rᵀ`).
        rotation_deg: f64,
        /// Angle between the estimated and the true translation direction.
        translation_deg: f64,
    },
    /// Mean pixel error of the clean true correspondences (Sampson for F, transfer for H).
    Pixels(f64),
}

/// The error of `model` against `scene` (see the module docs for the measure of each model kind).
///
/// Errors (as a message): an essential model without a pose; a scene without true
/// correspondences.
pub fn model_error(model: &TwoViewModel, scene: &Scene) -> Result<ModelError, String> {
    match model.kind {
        ModelKind::Rotation => Err(
            "a rotation model (pure rotation) has no translation to compare with the scene's pose"
                .to_string(),
        ),
        ModelKind::Essential | ModelKind::PlanarEssential => {
            let pose = model.pose.as_ref().ok_or_else(|| {
                format!(
                    "{:?} model without a pose (the pose must be chosen by cheirality)",
                    model.kind
                )
            })?;
            Ok(ModelError::Pose {
                rotation_deg: pose.rotation_error(&scene.pose).to_degrees(),
                translation_deg: pose.translation_error(&scene.pose).to_degrees(),
            })
        }
        ModelKind::Fundamental | ModelKind::Homography => {
            let idx = scene.inlier_indices();
            if idx.is_empty() {
                return Err("scene has no true correspondences".into());
            }
            let sum: f64 = idx
                .iter()
                .map(|&i| {
                    let (a, b) = (&scene.clean_a[i], &scene.clean_b[i]);
                    if model.kind == ModelKind::Fundamental {
                        sampson_px(&model.matrix, a, b)
                    } else {
                        transfer_px(&model.matrix, a, b)
                    }
                })
                .sum();
            let mean = sum / idx.len() as f64;
            Ok(ModelError::Pixels(if mean.is_nan() {
                f64::INFINITY
            } else {
                mean
            }))
        }
    }
}

/// Precision and recall of `found` against the scene's truth (see
/// [`precision_recall`]).
pub fn precision_recall_of(found: &[bool], scene: &Scene) -> (f64, f64) {
    precision_recall(found, &scene.is_inlier)
}

// ---------------------------------------------------------------------------------------------
// Calling the verifier
// ---------------------------------------------------------------------------------------------

fn fail(msg: impl Into<String>) -> TestCaseError {
    TestCaseError::fail(msg.into())
}

fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "<non-string panic payload>".to_string()
    }
}

fn name_of(verifier: &dyn Verifier) -> String {
    catch_unwind(AssertUnwindSafe(|| verifier.name().to_string()))
        .unwrap_or_else(|_| "<name() panicked>".to_string())
}

/// Runs `verifier.verify(data, seed)`, turning a panic into a failed test case.
pub fn call(
    verifier: &dyn Verifier,
    data: &Correspondences,
    seed: u64,
) -> Result<topomap_traits::Result<Verification>, TestCaseError> {
    catch_unwind(AssertUnwindSafe(|| verifier.verify(data, seed))).map_err(|payload| {
        fail(format!(
            "verifier `{}` panicked on {} correspondences: {}",
            name_of(verifier),
            data.len(),
            panic_message(payload.as_ref())
        ))
    })
}

/// Like [`call`], but an `Err` from the verifier is a failure too.
fn call_ok(
    verifier: &dyn Verifier,
    data: &Correspondences,
    seed: u64,
    what: &str,
) -> Result<Verification, TestCaseError> {
    call(verifier, data, seed)?.map_err(|e| {
        fail(format!(
            "verifier `{}` returned an error on {what}: {e}",
            name_of(verifier)
        ))
    })
}

/// The documented shape of a [`Verification`] of `n` correspondences: `inliers.len() == n`;
/// `residuals.len() == n` with a model, empty without; a model unless the outcome is
/// [`Outcome::Degenerate`].
pub fn check_shape(v: &Verification, n: usize) -> Result<(), TestCaseError> {
    if v.inliers.len() != n {
        return Err(fail(format!(
            "inlier mask has {} entries for {n} correspondences",
            v.inliers.len()
        )));
    }
    match &v.model {
        Some(_) if v.residuals.len() != n => Err(fail(format!(
            "{} residuals for {n} correspondences with a model",
            v.residuals.len()
        ))),
        None if !v.residuals.is_empty() => Err(fail(format!(
            "{} residuals without a model (must be empty)",
            v.residuals.len()
        ))),
        None if v.outcome != Outcome::Degenerate => Err(fail(format!(
            "outcome {:?} without a model (only Degenerate may lack one)",
            v.outcome
        ))),
        _ => Ok(()),
    }
}

fn check_error(
    err: ModelError,
    max_rotation_deg: f64,
    max_translation_deg: f64,
    max_px: f64,
    scene: &Scene,
) -> Result<(), TestCaseError> {
    match err {
        ModelError::Pose {
            rotation_deg,
            translation_deg,
        } => {
            if rotation_deg.is_nan() || rotation_deg > max_rotation_deg {
                return Err(fail(format!(
                    "rotation error {rotation_deg:.3e}° > {max_rotation_deg:.3e}° on {scene:?}"
                )));
            }
            if translation_deg.is_nan() || translation_deg > max_translation_deg {
                return Err(fail(format!(
                    "translation error {translation_deg:.3e}° > {max_translation_deg:.3e}° on \
                     {scene:?}"
                )));
            }
        }
        ModelError::Pixels(px) => {
            if px.is_nan() || px > max_px {
                return Err(fail(format!(
                    "mean model error of the clean true correspondences {px:.3e} px > \
                     {max_px:.3e} px on {scene:?}"
                )));
            }
        }
    }
    Ok(())
}

fn expect_outcome(
    v: &Verification,
    allowed: &[Outcome],
    scene: &Scene,
) -> Result<(), TestCaseError> {
    if allowed.contains(&v.outcome) {
        Ok(())
    } else {
        Err(fail(format!(
            "outcome {:?} ({} inliers), expected one of {allowed:?} on {scene:?}",
            v.outcome,
            v.n_inliers()
        )))
    }
}

fn model_of<'a>(v: &'a Verification, scene: &Scene) -> Result<&'a TwoViewModel, TestCaseError> {
    let model = v
        .model
        .as_ref()
        .ok_or_else(|| fail(format!("no model on {scene:?}")))?;
    check_model(model).map_err(|m| fail(format!("{m} on {scene:?}")))?;
    Ok(model)
}

/// The model itself, apart from how well it fits: finite and not zero (a zero F has Sampson
/// error 0 on every pair), rank 2 for F and E, an invertible H, and for an essential matrix with a
/// pose, the matrix of that pose (`E ∝ [t]ₓ R`, up to sign, within [`MODEL_POSE_TOLERANCE`]).
///
/// Errors: a message naming what is wrong.
pub fn check_model(model: &TwoViewModel) -> Result<(), String> {
    let m = &model.matrix;
    if m.iter().any(|x| !x.is_finite()) {
        return Err(format!("{:?} model with non-finite entries", model.kind));
    }
    let norm = m.norm();
    if norm < 1e-9 {
        return Err(format!("{:?} model is the zero matrix", model.kind));
    }
    let sv = m.singular_values();
    let (hi, lo) = (sv.max(), sv.min());
    match model.kind {
        ModelKind::Fundamental | ModelKind::Essential | ModelKind::PlanarEssential => {
            if lo > 1e-6 * hi {
                return Err(format!(
                    "{:?} model is not of rank 2 (singular values {sv:?})",
                    model.kind
                ));
            }
            // Two zero singular values: rank 1, no epipolar geometry.
            let mid = sv.sum() - hi - lo;
            if mid < 1e-6 * hi {
                return Err(format!("{:?} model has rank 1 ({sv:?})", model.kind));
            }
        }
        ModelKind::Homography => {
            if lo < 1e-9 * hi {
                return Err(format!("singular homography ({sv:?})"));
            }
        }
        ModelKind::Rotation => {}
    }
    Ok(())
}

/// Largest Frobenius distance between an essential matrix and the matrix of its pose (both
/// scaled to unit norm, sign chosen), on noise-free scenes.
pub const MODEL_POSE_TOLERANCE: f64 = 1e-3;

/// The Frobenius distance between `model`'s unit-norm matrix and `[t]ₓ R` of its pose (unit
/// norm, the nearer sign); `None` without a pose or for other kinds.
pub fn model_pose_mismatch(model: &TwoViewModel) -> Option<f64> {
    if !matches!(
        model.kind,
        ModelKind::Essential | ModelKind::PlanarEssential
    ) {
        return None;
    }
    let pose = model.pose.as_ref()?;
    let t = pose.translation.into_inner();
    let tx = nalgebra::Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    let e = tx * pose.rotation.matrix();
    let (a, b) = (model.matrix / model.matrix.norm(), e / e.norm());
    Some((a - b).norm().min((a + b).norm()))
}

// ---------------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------------

/// `recovers_planted_model`: on a noise-free scene (outliers allowed) the outcome is
/// [`Outcome::Verified`], every true correspondence is marked an inlier, and the model error is
/// below [`NOISE_FREE_ANGLE_RAD`] (rotation and translation) or [`NOISE_FREE_MODEL_PX`].
///
/// `scene` must be noise-free (e.g. from [`VerifierBounds::noise_free_params`]); the verifier runs
/// with `scene.seed`.
pub fn recovers_planted_model(
    verifier: &dyn Verifier,
    scene: &Scene,
    bounds: &VerifierBounds,
) -> Result<(), TestCaseError> {
    if scene.noise_px != 0.0 {
        return Err(fail(format!(
            "recovers_planted_model needs a noise-free scene, got {scene:?}"
        )));
    }
    let v = call_ok(
        verifier,
        &scene.correspondences,
        scene.seed,
        "a noise-free scene",
    )?;
    check_shape(&v, scene.len())?;
    expect_outcome(&v, &[Outcome::Verified], scene)?;
    let missed = scene
        .is_inlier
        .iter()
        .zip(&v.inliers)
        .filter(|&(&t, &f)| t && !f)
        .count();
    if missed > 0 {
        return Err(fail(format!(
            "{missed} of {} true correspondences not marked inliers on {scene:?}",
            scene.len() - scene.n_outliers()
        )));
    }
    let model = model_of(&v, scene)?;
    if let Some(kind) = bounds.model_kind
        && model.kind != kind
    {
        return Err(fail(format!(
            "{:?} model where the bounds expect {kind:?} on {scene:?}",
            model.kind
        )));
    }
    if let Some(d) = model_pose_mismatch(model)
        && (d.is_nan() || d > MODEL_POSE_TOLERANCE)
    {
        {
            return Err(fail(format!(
                "the essential matrix is not the matrix of its pose ([t]x R, distance {d:.2e}) on \
                 {scene:?}"
            )));
        }
    }
    let err = model_error(model, scene).map_err(fail)?;
    let deg = NOISE_FREE_ANGLE_RAD.to_degrees();
    check_error(err, deg, deg, NOISE_FREE_MODEL_PX, scene)
}

/// `accurate_under_noise`: on a noisy scene with outliers (from
/// [`VerifierBounds::scene_params`]) the outcome is [`Outcome::Verified`] and the model error is
/// within `bounds` (`max_rotation_deg` and `max_translation_deg` for essential models,
/// `max_model_error_px` for F and H).
pub fn accurate_under_noise(
    verifier: &dyn Verifier,
    scene: &Scene,
    bounds: &VerifierBounds,
) -> Result<(), TestCaseError> {
    let v = call_ok(
        verifier,
        &scene.correspondences,
        scene.seed,
        "a noisy scene",
    )?;
    check_shape(&v, scene.len())?;
    expect_outcome(&v, &[Outcome::Verified], scene)?;
    let err = model_error(model_of(&v, scene)?, scene).map_err(fail)?;
    check_error(
        err,
        bounds.max_rotation_deg,
        bounds.max_translation_deg,
        bounds.max_model_error_px,
        scene,
    )
}

/// `inlier_precision_recall`: on a noisy scene with outliers the inlier mask has precision
/// ≥ `bounds.min_precision` and recall ≥ `bounds.min_recall` against the planted truth.
pub fn inlier_precision_recall(
    verifier: &dyn Verifier,
    scene: &Scene,
    bounds: &VerifierBounds,
) -> Result<(), TestCaseError> {
    let v = call_ok(
        verifier,
        &scene.correspondences,
        scene.seed,
        "a noisy scene",
    )?;
    check_shape(&v, scene.len())?;
    let (p, r) = precision_recall_of(&v.inliers, scene);
    if !(p >= bounds.min_precision && r >= bounds.min_recall) {
        return Err(fail(format!(
            "precision {p:.3} (≥ {}), recall {r:.3} (≥ {}), outcome {:?} on {scene:?}",
            bounds.min_precision, bounds.min_recall, v.outcome
        )));
    }
    Ok(())
}

fn same_result(
    a: &topomap_traits::Result<Verification>,
    b: &topomap_traits::Result<Verification>,
) -> bool {
    match (a, b) {
        (Ok(x), Ok(y)) => x == y,
        (Err(x), Err(y)) => x.kind() == y.kind() && x.message() == y.message(),
        _ => false,
    }
}

/// `deterministic`: two runs on the same data with the same seed give the identical result
/// (the whole [`Verification`] compared with `==`, or errors of the same kind and message).
pub fn deterministic(verifier: &dyn Verifier, scene: &Scene) -> Result<(), TestCaseError> {
    let first = call(verifier, &scene.correspondences, scene.seed)?;
    let second = call(verifier, &scene.correspondences, scene.seed)?;
    if same_result(&first, &second) {
        Ok(())
    } else {
        Err(fail(format!(
            "two runs with seed {} differ on {scene:?}: {:?} vs {:?}",
            scene.seed,
            first
                .as_ref()
                .map(|v| (v.outcome, v.n_inliers(), v.iterations, v.score)),
            second
                .as_ref()
                .map(|v| (v.outcome, v.n_inliers(), v.iterations, v.score)),
        )))
    }
}

fn expect_error(
    verifier: &dyn Verifier,
    data: &Correspondences,
    seed: u64,
    kind: ErrorKind,
    what: &str,
) -> Result<(), TestCaseError> {
    match call(verifier, data, seed)? {
        Err(e) if e.kind() == kind => Ok(()),
        Err(e) => Err(fail(format!(
            "{what}: error of kind {:?} ({e}), expected {kind:?}",
            e.kind()
        ))),
        Ok(v) => Err(fail(format!(
            "{what}: Ok with outcome {:?}, expected an error of kind {kind:?}",
            v.outcome
        ))),
    }
}

/// `too_few_is_error`: 0 and `min_correspondences() − 1` correspondences (the first ones of
/// `scene`) give an error of kind [`ErrorKind::TooFewSamples`].
pub fn too_few_is_error(verifier: &dyn Verifier, scene: &Scene) -> Result<(), TestCaseError> {
    let min = catch_unwind(AssertUnwindSafe(|| verifier.min_correspondences()))
        .map_err(|_| fail("min_correspondences() panicked"))?;
    let mut counts = vec![0];
    if min > 1 {
        counts.push(min - 1);
    }
    for k in counts.into_iter().filter(|&k| k < min) {
        if k > scene.len() {
            return Err(fail(format!(
                "scene has {} correspondences, needs {k}",
                scene.len()
            )));
        }
        let idx: Vec<usize> = (0..k).collect();
        let data = scene.correspondences.select(&idx);
        expect_error(
            verifier,
            &data,
            scene.seed,
            ErrorKind::TooFewSamples,
            &format!("{k} correspondences (minimum {min})"),
        )?;
    }
    Ok(())
}

/// The data sets of [`non_finite_is_error`]: the scene's data in the verifier's space with one NaN
/// in the middle, and with one infinity at the end.
pub fn non_finite_inputs(space: Space, scene: &Scene) -> Vec<(String, Correspondences)> {
    let n = scene.len();
    if n == 0 {
        return Vec::new();
    }
    let (mid, last) = (n / 2, n - 1);
    let mut out = Vec::new();
    match space {
        Space::Pixels => {
            let Some((a, b)) = scene.correspondences.pixels() else {
                return out;
            };
            let (mut a1, b1) = (a.to_vec(), b.to_vec());
            a1[mid].x = f64::NAN;
            let (a2, mut b2) = (a.to_vec(), b.to_vec());
            b2[last].y = f64::INFINITY;
            for (what, a, b) in [
                (format!("NaN in pixel A of correspondence {mid}"), a1, b1),
                (format!("+inf in pixel B of correspondence {last}"), a2, b2),
            ] {
                if let Ok(c) = Correspondences::from_pixels(a, b) {
                    out.push((what, c));
                }
            }
        }
        Space::Bearings => {
            let Some((a, b)) = scene.correspondences.bearings() else {
                return out;
            };
            let res = scene.correspondences.angular_resolution().unwrap_or(1e-3);
            let (mut a1, b1) = (a.to_vec(), b.to_vec());
            a1[mid].x = f64::NAN;
            let (a2, mut b2) = (a.to_vec(), b.to_vec());
            b2[last].x = f64::INFINITY;
            for (what, a, b) in [
                (format!("NaN in bearing A of correspondence {mid}"), a1, b1),
                (format!("inf in bearing B of correspondence {last}"), a2, b2),
            ] {
                if let Ok(c) = Correspondences::from_bearings(a, b, res) {
                    out.push((what, c));
                }
            }
        }
    }
    out
}

/// `non_finite_is_error`: a NaN or an infinity in the data the verifier reads (its
/// [`space`](Verifier::space)) gives an error of kind [`ErrorKind::NonFinite`], never a panic.
pub fn non_finite_is_error(verifier: &dyn Verifier, scene: &Scene) -> Result<(), TestCaseError> {
    let space = catch_unwind(AssertUnwindSafe(|| verifier.space()))
        .map_err(|_| fail("space() panicked"))?;
    let inputs = non_finite_inputs(space, scene);
    if inputs.is_empty() {
        return Err(fail(format!(
            "scene has no {space:?} data to corrupt: {scene:?}"
        )));
    }
    for (what, data) in inputs {
        expect_error(verifier, &data, scene.seed, ErrorKind::NonFinite, &what)?;
    }
    Ok(())
}

/// The data sets of [`degenerate_no_panic`], built with the scene's cameras, with whether the
/// contract's outcome applies (`true`) or only "no panic" (`false`):
/// - all points identical (`true`);
/// - all A observations on one image line (a great circle of bearings), B unchanged (`true`);
/// - noise-free points on one 3-D segment, collinear in both images (`false`: a planar-motion
///   model is determined by them).
pub fn degenerate_inputs(scene: &Scene, seed: u64) -> Vec<(&'static str, Correspondences, bool)> {
    let n = scene.len().max(20);
    vec![
        ("all points identical", identical_points(scene, n), true),
        (
            "all points collinear in image A",
            collinear_in_a(scene, seed),
            true,
        ),
        (
            "all points on one 3-D line (collinear in both images)",
            collinear_3d(scene, n, seed),
            false,
        ),
    ]
}

/// `degenerate_no_panic`: on identical points and on points collinear in image A the verifier
/// returns `Ok` with outcome [`Outcome::Degenerate`], [`Outcome::TooFewInliers`],
/// [`Outcome::Planar`] or [`Outcome::PureRotation`] (identical points have no parallax), or an error of kind [`ErrorKind::Degenerate`]; on points on a 3-D line it
/// may return any outcome. Never a panic, and an `Ok` has the documented shape
/// ([`check_shape`]).
pub fn degenerate_no_panic(
    verifier: &dyn Verifier,
    scene: &Scene,
    seed: u64,
) -> Result<(), TestCaseError> {
    const ALLOWED: [Outcome; 4] = [
        Outcome::Degenerate,
        Outcome::TooFewInliers,
        Outcome::Planar,
        Outcome::PureRotation,
    ];
    for (what, data, strict) in degenerate_inputs(scene, seed) {
        if data.is_empty() {
            return Err(fail(format!("could not build `{what}` from {scene:?}")));
        }
        match call(verifier, &data, seed).map_err(|e| fail(format!("{what}: {e}")))? {
            Ok(v) => {
                check_shape(&v, data.len()).map_err(|e| fail(format!("{what}: {e}")))?;
                if strict && !ALLOWED.contains(&v.outcome) {
                    return Err(fail(format!(
                        "{what}: outcome {:?} with {} inliers, expected one of {ALLOWED:?}",
                        v.outcome,
                        v.n_inliers()
                    )));
                }
            }
            Err(e) if e.kind() == ErrorKind::Degenerate => {}
            Err(e) => {
                return Err(fail(format!(
                    "{what}: error of kind {:?} ({e}), expected Ok or a Degenerate error",
                    e.kind()
                )));
            }
        }
    }
    Ok(())
}

/// `inlier_mask_len`: on the scene, `inliers.len() == data.len()` (and the rest of the documented
/// shape, see [`check_shape`]). An error from the verifier is a failure.
pub fn inlier_mask_len(verifier: &dyn Verifier, scene: &Scene) -> Result<(), TestCaseError> {
    let v = call_ok(verifier, &scene.correspondences, scene.seed, "a scene")?;
    check_shape(&v, scene.len()).map_err(|e| fail(format!("{e} on {scene:?}")))
}

/// `works_through_box`: `boxed` (a `Box<dyn Verifier>` of the same verifier) reports the same
/// name, space and minimum, and gives the same result as the concrete `verifier` (called by static
/// dispatch), also through `&dyn Verifier` of the box.
pub fn works_through_box<V: Verifier + 'static>(
    verifier: &V,
    boxed: Box<dyn Verifier>,
    scene: &Scene,
) -> Result<(), TestCaseError> {
    let (data, seed) = (&scene.correspondences, scene.seed);
    let direct = catch_unwind(AssertUnwindSafe(|| {
        (
            verifier.name().to_string(),
            verifier.space(),
            verifier.min_correspondences(),
            verifier.verify(data, seed),
        )
    }))
    .map_err(|p| fail(format!("verifier panicked: {}", panic_message(p.as_ref()))))?;
    let through = catch_unwind(AssertUnwindSafe(|| {
        (
            boxed.name().to_string(),
            boxed.space(),
            boxed.min_correspondences(),
            boxed.verify(data, seed),
        )
    }))
    .map_err(|p| {
        fail(format!(
            "boxed verifier panicked: {}",
            panic_message(p.as_ref())
        ))
    })?;
    if (&direct.0, direct.1, direct.2) != (&through.0, through.1, through.2) {
        return Err(fail(format!(
            "boxed verifier reports (name, space, min) {:?}, concrete {:?}",
            (&through.0, through.1, through.2),
            (&direct.0, direct.1, direct.2)
        )));
    }
    let as_dyn: &dyn Verifier = &boxed;
    let twice = call(as_dyn, data, seed)?;
    if !same_result(&direct.3, &through.3) || !same_result(&direct.3, &twice) {
        return Err(fail(format!(
            "Box<dyn Verifier> gives a different result from the concrete verifier on {scene:?}"
        )));
    }
    Ok(())
}

/// `names_pure_rotation` (only when `bounds.detects_pure_rotation`; otherwise it passes
/// trivially): on a pure-rotation scene (from [`VerifierBounds::pure_rotation_params`]) the
/// outcome is [`Outcome::PureRotation`] — or [`Outcome::Planar`] for a verifier on pixels, whose
/// uncalibrated model cannot tell the two apart.
pub fn names_pure_rotation(
    verifier: &dyn Verifier,
    scene: &Scene,
    bounds: &VerifierBounds,
) -> Result<(), TestCaseError> {
    if !bounds.detects_pure_rotation {
        return Ok(());
    }
    if scene.params.kind.has_baseline() {
        return Err(fail(format!(
            "names_pure_rotation needs a pure-rotation scene, got {scene:?}"
        )));
    }
    let v = call_ok(
        verifier,
        &scene.correspondences,
        scene.seed,
        "a pure rotation",
    )?;
    check_shape(&v, scene.len())?;
    let allowed: &[Outcome] = if verifier.space() == Space::Pixels {
        &[Outcome::PureRotation, Outcome::Planar]
    } else {
        &[Outcome::PureRotation]
    };
    expect_outcome(&v, allowed, scene)
}

/// `names_planar_scene` (only when `bounds.detects_planar`; otherwise it passes trivially): on a
/// planar scene (from [`VerifierBounds::planar_params`]) the outcome is [`Outcome::Planar`].
pub fn names_planar_scene(
    verifier: &dyn Verifier,
    scene: &Scene,
    bounds: &VerifierBounds,
) -> Result<(), TestCaseError> {
    if !bounds.detects_planar {
        return Ok(());
    }
    if scene.params.kind != SceneKind::Planar {
        return Err(fail(format!(
            "names_planar_scene needs a planar scene, got {scene:?}"
        )));
    }
    let v = call_ok(
        verifier,
        &scene.correspondences,
        scene.seed,
        "a planar scene",
    )?;
    check_shape(&v, scene.len())?;
    expect_outcome(&v, &[Outcome::Planar], scene)
}

// ---------------------------------------------------------------------------------------------
// The macro
// ---------------------------------------------------------------------------------------------

/// Generates the whole verifier conformance suite as tests in a module.
///
/// `verifier_conformance!(mod_name, make_verifier_expr, bounds_expr)` expands to `mod mod_name`
/// holding one test per property of this module: proptests (cases from
/// [`config`](crate::config)) `recovers_planted_model`, `accurate_under_noise`,
/// `inlier_precision_recall`, `deterministic`, `inlier_mask_len`, `works_through_box`,
/// `names_pure_rotation`, `names_planar_scene`, and plain tests on fixed data
/// `too_few_is_error`, `non_finite_is_error`, `degenerate_no_panic`. The expressions are evaluated
/// inside the module (which imports `super::*`); `make_verifier_expr` is evaluated once per case
/// and must give a `Verifier + 'static` (a concrete verifier or a `Box<dyn Verifier>`).
///
/// An optional fourth argument `config = expr` replaces the proptest configuration.
///
/// ```no_run
/// // tests/conformance.rs of a crate with a verifier:
/// use topomap_conformance::verifier::VerifierBounds;
/// # use topomap_traits::{Correspondences, Result, Space, Verification, Verifier};
/// # #[derive(Debug)] struct MyFivePoint;
/// # impl Verifier for MyFivePoint {
/// #     fn name(&self) -> &str { "mine" }
/// #     fn space(&self) -> Space { Space::Bearings }
/// #     fn min_correspondences(&self) -> usize { 5 }
/// #     fn verify(&self, d: &Correspondences, _: u64) -> Result<Verification> {
/// #         Ok(Verification::degenerate(d.len(), 0))
/// #     }
/// # }
///
/// topomap_conformance::verifier_conformance!(five_point, MyFivePoint, VerifierBounds::five_point());
/// topomap_conformance::verifier_conformance!(
///     five_point_strict,
///     MyFivePoint,
///     VerifierBounds { max_translation_deg: 1.0, ..VerifierBounds::five_point() },
///     config = topomap_conformance::proptest::test_runner::Config::with_cases(8)
/// );
/// # fn main() {}
/// ```
#[macro_export]
macro_rules! verifier_conformance {
    ($mod_name:ident, $make:expr, $bounds:expr $(,)?) => {
        $crate::verifier_conformance!($mod_name, $make, $bounds, config = $crate::config());
    };
    ($mod_name:ident, $make:expr, $bounds:expr, config = $config:expr $(,)?) => {
        #[allow(unused_imports, dead_code, clippy::redundant_closure_call)]
        mod $mod_name {
            use super::*;

            fn make() -> impl $crate::topomap_traits::Verifier + 'static {
                $make
            }

            fn bounds() -> $crate::verifier::VerifierBounds {
                $bounds
            }

            fn fixed_scene() -> $crate::scene::Scene {
                $crate::scene::generate(&bounds().scene_params(), $crate::verifier::FIXED_SEED)
            }

            fn check(r: ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError>) {
                if let ::core::result::Result::Err(e) = r {
                    ::core::panic!("{}", e);
                }
            }

            $crate::proptest::proptest! {
                #![proptest_config($config)]

                #[test]
                fn recovers_planted_model(
                    scene in $crate::scene::params_strategy(bounds().noise_free_params())
                ) {
                    $crate::verifier::recovers_planted_model(&make(), &scene, &bounds())?;
                }

                #[test]
                fn accurate_under_noise(
                    scene in $crate::scene::params_strategy(bounds().scene_params())
                ) {
                    $crate::verifier::accurate_under_noise(&make(), &scene, &bounds())?;
                }

                #[test]
                fn inlier_precision_recall(
                    scene in $crate::scene::params_strategy(bounds().scene_params())
                ) {
                    $crate::verifier::inlier_precision_recall(&make(), &scene, &bounds())?;
                }

                #[test]
                fn deterministic(
                    scene in $crate::scene::params_strategy(bounds().scene_params())
                ) {
                    $crate::verifier::deterministic(&make(), &scene)?;
                }

                #[test]
                fn inlier_mask_len(
                    scene in $crate::scene::params_strategy(bounds().scene_params())
                ) {
                    $crate::verifier::inlier_mask_len(&make(), &scene)?;
                }

                #[test]
                fn works_through_box(
                    scene in $crate::scene::params_strategy(bounds().scene_params())
                ) {
                    $crate::verifier::works_through_box(
                        &make(),
                        ::std::boxed::Box::new(make()),
                        &scene,
                    )?;
                }

                #[test]
                fn names_pure_rotation(
                    scene in $crate::scene::params_strategy(bounds().pure_rotation_params())
                ) {
                    $crate::verifier::names_pure_rotation(&make(), &scene, &bounds())?;
                }

                #[test]
                fn names_planar_scene(
                    scene in $crate::scene::params_strategy(bounds().planar_params())
                ) {
                    $crate::verifier::names_planar_scene(&make(), &scene, &bounds())?;
                }
            }

            #[test]
            fn too_few_is_error() {
                check($crate::verifier::too_few_is_error(&make(), &fixed_scene()));
            }

            #[test]
            fn non_finite_is_error() {
                check($crate::verifier::non_finite_is_error(
                    &make(),
                    &fixed_scene(),
                ));
            }

            #[test]
            fn degenerate_no_panic() {
                check($crate::verifier::degenerate_no_panic(
                    &make(),
                    &fixed_scene(),
                    $crate::verifier::FIXED_SEED,
                ));
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use nalgebra::{DMatrix, Matrix3, Point2, Rotation3, Unit, Vector3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use topomap_traits::{Error, RelativePose, Result};

    use super::*;

    #[test]
    fn a_zero_or_rank_deficient_model_is_refused() {
        let m = |kind, matrix| TwoViewModel {
            kind,
            matrix,
            pose: None,
        };
        let zero = nalgebra::Matrix3::zeros();
        assert!(check_model(&m(ModelKind::Fundamental, zero)).is_err());
        assert!(check_model(&m(ModelKind::Fundamental, nalgebra::Matrix3::identity())).is_err());
        let rank1 = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(check_model(&m(ModelKind::Essential, rank1)).is_err());
        let rank2 = nalgebra::Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        check_model(&m(ModelKind::Essential, rank2)).unwrap();
        assert!(check_model(&m(ModelKind::Homography, rank2)).is_err());
        check_model(&m(ModelKind::Homography, nalgebra::Matrix3::identity())).unwrap();
        let nan = nalgebra::Matrix3::from_element(f64::NAN);
        assert!(check_model(&m(ModelKind::Homography, nan)).is_err());
    }

    use crate::scene::{generate, sampson_bearing};

    // -----------------------------------------------------------------------------------------
    // A small honest RANSAC verifier (linear solvers, Hartley normalization, local refits), used to
    // show that the suite passes on a correct implementation.
    // -----------------------------------------------------------------------------------------

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Kind {
        F,
        H,
        E,
        PlanarE,
    }

    #[derive(Debug, Clone)]
    struct Reference {
        kind: Kind,
        detect: bool,
    }

    const MIN_INLIERS: usize = 12;
    const MAX_ITER: usize = 3000;
    const SALT: u64 = 0x5151_5151;

    struct Data {
        a: Vec<Vector3<f64>>,
        b: Vec<Vector3<f64>>,
        res: f64,
    }

    fn p2(v: &Vector3<f64>) -> Point2<f64> {
        Point2::new(v.x, v.y)
    }

    fn normalizer(p: &[Vector3<f64>], idx: &[usize]) -> Matrix3<f64> {
        let n = idx.len() as f64;
        let (cx, cy) = idx
            .iter()
            .fold((0.0, 0.0), |(x, y), &i| (x + p[i].x / n, y + p[i].y / n));
        let d = idx
            .iter()
            .map(|&i| (p[i].x - cx).hypot(p[i].y - cy))
            .sum::<f64>()
            / n;
        let s = if d > 1e-12 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0)
    }

    /// The null vector of `rows` (row-major, `k` columns); `None` if the rank is below `k − 1`.
    fn null_vector(rows: &[f64], k: usize) -> Option<Vec<f64>> {
        let m = rows.len() / k;
        let mut a = DMatrix::zeros(m.max(k), k);
        for r in 0..m {
            for c in 0..k {
                a[(r, c)] = rows[r * k + c];
            }
        }
        let svd = a.svd(false, true);
        let s = &svd.singular_values;
        if !(s[0] > 0.0 && s[k - 2] > 1e-9 * s[0]) {
            return None;
        }
        let vt = svd.v_t?;
        Some((0..k).map(|c| vt[(k - 1, c)]).collect())
    }

    fn to_essential(e: &Matrix3<f64>) -> Option<Matrix3<f64>> {
        let svd = e.svd(true, true);
        let (u, vt) = (svd.u?, svd.v_t?);
        let e = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)) * vt;
        Some(e / e.norm())
    }

    fn depths_positive(
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
    ) -> bool {
        let ra = r * a;
        let (m11, m12, m22) = (ra.dot(&ra), -ra.dot(b), b.dot(b));
        let (r1, r2) = (-ra.dot(t), b.dot(t));
        let det = m11 * m22 - m12 * m12;
        if det.abs() < 1e-12 {
            return false;
        }
        let la = (r1 * m22 - m12 * r2) / det;
        let lb = (m11 * r2 - m12 * r1) / det;
        la > 0.0 && lb > 0.0
    }

    fn pose_from_e(e: &Matrix3<f64>, d: &Data, idx: &[usize]) -> Option<RelativePose> {
        let svd = e.svd(true, true);
        let (mut u, mut vt) = (svd.u?, svd.v_t?);
        if u.determinant() < 0.0 {
            u = -u;
        }
        if vt.determinant() < 0.0 {
            vt = -vt;
        }
        let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let t0: Vector3<f64> = u.column(2).into_owned();
        let mut best: Option<(usize, Matrix3<f64>, Vector3<f64>)> = None;
        for r in [u * w * vt, u * w.transpose() * vt] {
            for t in [t0, -t0] {
                let c = idx
                    .iter()
                    .filter(|&&i| depths_positive(&r, &t, &d.a[i], &d.b[i]))
                    .count();
                if best.as_ref().is_none_or(|b| c > b.0) {
                    best = Some((c, r, t));
                }
            }
        }
        let (_, r, t) = best?;
        Some(RelativePose {
            rotation: Rotation3::from_matrix_unchecked(r),
            translation: Unit::new_normalize(t),
        })
    }

    fn essential_of(p: &RelativePose) -> Matrix3<f64> {
        crate::scene::skew(p.translation.as_ref()) * p.rotation.matrix()
    }

    /// Levenberg–Marquardt on the pose (5 parameters, or yaw and heading for planar motion)
    /// minimizing the bearing Sampson errors of `idx`, with a numeric Jacobian.
    fn refine_pose(pose: RelativePose, d: &Data, idx: &[usize], planar: bool) -> RelativePose {
        let k = if planar { 2 } else { 5 };
        let apply = |p: &RelativePose, x: &[f64]| -> RelativePose {
            if planar {
                let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), x[0]);
                let head = Rotation3::from_axis_angle(&Vector3::y_axis(), x[1]);
                RelativePose {
                    rotation: turn * p.rotation,
                    translation: Unit::new_normalize(head * p.translation.into_inner()),
                }
            } else {
                let t = p.translation.into_inner();
                let u1 = t
                    .cross(&if t.x.abs() < 0.9 {
                        Vector3::x()
                    } else {
                        Vector3::y()
                    })
                    .normalize();
                let u2 = t.cross(&u1);
                RelativePose {
                    rotation: Rotation3::new(Vector3::new(x[0], x[1], x[2])) * p.rotation,
                    translation: Unit::new_normalize(t + u1 * x[3] + u2 * x[4]),
                }
            }
        };
        let resid = |p: &RelativePose| -> Vec<f64> {
            let e = essential_of(p);
            idx.iter()
                .map(|&i| {
                    let (a, b) = (d.a[i], d.b[i]);
                    let (ea, etb) = (e * a, e.transpose() * b);
                    let den = ((etb - a * a.dot(&etb)).norm_squared()
                        + (ea - b * b.dot(&ea)).norm_squared())
                    .sqrt();
                    if den > 0.0 { b.dot(&ea) / den } else { 0.0 }
                })
                .collect()
        };
        let (mut p, mut lambda) = (pose, 1e-3);
        let mut r = resid(&p);
        let mut cost: f64 = r.iter().map(|v| v * v).sum();
        for _ in 0..30 {
            let m = r.len();
            let mut j = DMatrix::zeros(m, k);
            for c in 0..k {
                let mut x = vec![0.0; k];
                x[c] = 1e-7;
                let rc = resid(&apply(&p, &x));
                for row in 0..m {
                    j[(row, c)] = (rc[row] - r[row]) / 1e-7;
                }
            }
            let rv = nalgebra::DVector::from_vec(r.clone());
            let jtj = j.transpose() * &j;
            let g = j.transpose() * rv;
            let mut improved = false;
            for _ in 0..10 {
                let mut a = jtj.clone();
                for c in 0..k {
                    a[(c, c)] *= 1.0 + lambda;
                    a[(c, c)] += 1e-12;
                }
                let Some(dx) = a.lu().solve(&(-&g)) else {
                    break;
                };
                let cand = apply(&p, dx.as_slice());
                let rc = resid(&cand);
                let cc: f64 = rc.iter().map(|v| v * v).sum();
                if cc < cost {
                    (p, r, cost) = (cand, rc, cc);
                    lambda = (lambda / 10.0).max(1e-12);
                    improved = true;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        p
    }

    fn fit_rotation(d: &Data, idx: &[usize]) -> Option<Matrix3<f64>> {
        if idx.len() == 2 && d.a[idx[0]].cross(&d.a[idx[1]]).norm() < 1e-6 {
            return None;
        }
        let m = idx
            .iter()
            .fold(Matrix3::zeros(), |m, &i| m + d.b[i] * d.a[i].transpose());
        let svd = m.svd(true, true);
        let (u, vt) = (svd.u?, svd.v_t?);
        let s = if (u * vt).determinant() < 0.0 {
            -1.0
        } else {
            1.0
        };
        Some(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, s)) * vt)
    }

    fn rotation_residual(r: &Matrix3<f64>, d: &Data, i: usize) -> f64 {
        let ra = r * d.a[i];
        ra.cross(&d.b[i]).norm().atan2(ra.dot(&d.b[i])) / d.res
    }

    type Found<M> = Option<(M, Vec<bool>, usize, f64)>;

    /// LO-MSAC: truncated quadratic cost, an adaptive number of iterations, and local optimization
    /// of every new best model.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn ransac<M: Clone>(
        n: usize,
        s: usize,
        seed: u64,
        thr: f64,
        fit: &dyn Fn(&[usize]) -> Option<M>,
        refit: &dyn Fn(&M, &[usize], bool) -> Option<M>,
        res: &dyn Fn(&M, usize) -> f64,
        switch: bool,
    ) -> (Found<M>, usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut best: Found<M> = None;
        let (mut needed, mut it) = (MAX_ITER, 0);
        let score = |m: &M| -> (Vec<bool>, usize, f64) {
            let r: Vec<f64> = (0..n).map(|i| res(m, i)).collect();
            let mask: Vec<bool> = r.iter().map(|&r| r < thr).collect();
            let c = mask.iter().filter(|&&b| b).count();
            let cost = r
                .iter()
                .map(|&r| if r < thr { r * r } else { thr * thr })
                .sum();
            (mask, c, cost)
        };
        // Local optimization of a new best model: Sampson-weighted refits on the
        // correspondences within a shrinking multiple of the threshold, kept while the cost drops.
        // Local optimization of a new best model: iterated Sampson-weighted refits on a
        // shrinking multiple of the threshold, every step taken, the best model seen kept. With
        // `switch` the last-stage refits change the model class (rank 2 → essential) and only
        // they compete.
        let local = |m: M, scored: (Vec<bool>, usize, f64)| -> (M, (Vec<bool>, usize, f64)) {
            let mut best = (!switch).then(|| (m.clone(), scored));
            let mut cur = m;
            for mult in [5.0, 4.0, 3.0, 2.5, 2.0, 1.5, 1.5, 1.0] {
                let last = mult <= 1.5;
                let idx: Vec<usize> = (0..n).filter(|&i| res(&cur, i) < mult * thr).collect();
                if idx.len() <= s {
                    break;
                }
                let Some(m2) = refit(&cur, &idx, last) else {
                    break;
                };
                let sc2 = score(&m2);
                if (last || !switch) && best.as_ref().is_none_or(|b| sc2.2 < b.1.2) {
                    best = Some((m2.clone(), sc2));
                }
                cur = m2;
            }
            best.unwrap_or_else(|| {
                let sc = score(&cur);
                (cur, sc)
            })
        };
        while it < needed {
            it += 1;
            let sample = rand::seq::index::sample(&mut rng, n, s).into_vec();
            let Some(m) = fit(&sample) else { continue };
            let scored = score(&m);
            if best.as_ref().is_none_or(|b| scored.2 < b.3) {
                let (m, (mask, c, cost)) = local(m, scored);
                best = Some((m, mask, c, cost));
                let w = c as f64 / n as f64;
                let denom = (1.0 - w.powi(s as i32)).ln();
                needed = if denom < 0.0 {
                    ((0.001f64).ln() / denom).ceil() as usize
                } else {
                    MAX_ITER
                }
                .clamp(1000, MAX_ITER);
            }
        }
        (best, it)
    }

    /// Rotates the mean bearing onto +z and scales the spread around it to about 1 (the bearing
    /// analogue of Hartley's normalization; only for bearings in one hemisphere).
    fn bearing_normalizer(p: &[Vector3<f64>], idx: &[usize]) -> Matrix3<f64> {
        let mean = idx.iter().fold(Vector3::zeros(), |m, &i| m + p[i]);
        let Some(r) = Rotation3::rotation_between(&mean, &Vector3::z()) else {
            return Matrix3::identity();
        };
        let spread = (idx
            .iter()
            .map(|&i| {
                let q = r * p[i];
                q.x * q.x + q.y * q.y
            })
            .sum::<f64>()
            / idx.len() as f64)
            .sqrt();
        let s = if spread > 1e-9 { 1.0 / spread } else { 1.0 };
        Matrix3::from_diagonal(&Vector3::new(s, s, 1.0)) * r.matrix()
    }

    impl Reference {
        fn new(kind: Kind) -> Self {
            Reference { kind, detect: true }
        }

        fn sample_size(&self) -> usize {
            match self.kind {
                Kind::F | Kind::E => 8,
                Kind::H => 4,
                Kind::PlanarE => 3,
            }
        }

        fn threshold_px(&self) -> f64 {
            if self.kind == Kind::H { 3.0 } else { 2.0 }
        }

        /// Sampson weights `1/|∇(bᵀMa)|` of `idx` under `m` (all 1 for H).
        fn weights(&self, m: &Matrix3<f64>, d: &Data, idx: &[usize]) -> Vec<f64> {
            idx.iter()
                .map(|&i| {
                    let (a, b) = (d.a[i], d.b[i]);
                    let (ma, mtb) = (m * a, m.transpose() * b);
                    let den = match self.kind {
                        Kind::F => ma.x * ma.x + ma.y * ma.y + mtb.x * mtb.x + mtb.y * mtb.y,
                        Kind::E | Kind::PlanarE => {
                            (mtb - a * a.dot(&mtb)).norm_squared()
                                + (ma - b * b.dot(&ma)).norm_squared()
                        }
                        Kind::H => 1.0,
                    };
                    if den > 1e-300 { 1.0 / den.sqrt() } else { 1.0 }
                })
                .collect()
        }

        /// Sampson-weighted refit; for E the result is projected onto the essential manifold only
        /// when `last` (earlier refits stay rank 2, which converges better).
        fn refit(
            &self,
            m: &Matrix3<f64>,
            d: &Data,
            idx: &[usize],
            last: bool,
        ) -> Option<Matrix3<f64>> {
            let w = self.weights(m, d, idx);
            self.fit_weighted(d, idx, Some(&w), last)
        }

        fn fit(&self, d: &Data, idx: &[usize]) -> Option<Matrix3<f64>> {
            self.fit_weighted(d, idx, None, false)
        }

        fn fit_weighted(
            &self,
            d: &Data,
            idx: &[usize],
            w: Option<&[f64]>,
            essential: bool,
        ) -> Option<Matrix3<f64>> {
            let wt = |k: usize| w.map_or(1.0, |w| w[k]);
            match self.kind {
                Kind::F => {
                    let (ta, tb) = (normalizer(&d.a, idx), normalizer(&d.b, idx));
                    let mut rows = Vec::with_capacity(idx.len() * 9);
                    for (k, &i) in idx.iter().enumerate() {
                        let (pa, pb) = (ta * d.a[i], tb * d.b[i]);
                        for r in 0..3 {
                            for c in 0..3 {
                                rows.push(wt(k) * pb[r] * pa[c]);
                            }
                        }
                    }
                    let f = Matrix3::from_row_slice(&null_vector(&rows, 9)?);
                    let svd = f.svd(true, true);
                    let (u, vt) = (svd.u?, svd.v_t?);
                    let mut s = svd.singular_values;
                    s[2] = 0.0;
                    let f = tb.transpose() * (u * Matrix3::from_diagonal(&s) * vt) * ta;
                    Some(f / f.norm())
                }
                Kind::H => {
                    let (ta, tb) = (normalizer(&d.a, idx), normalizer(&d.b, idx));
                    let mut rows = Vec::with_capacity(idx.len() * 18);
                    for &i in idx {
                        let (pa, pb) = (ta * d.a[i], tb * d.b[i]);
                        let (x, y, xp, yp) = (pa.x, pa.y, pb.x, pb.y);
                        rows.extend([0.0, 0.0, 0.0, -x, -y, -1.0, yp * x, yp * y, yp]);
                        rows.extend([x, y, 1.0, 0.0, 0.0, 0.0, -xp * x, -xp * y, -xp]);
                    }
                    let hh = Matrix3::from_row_slice(&null_vector(&rows, 9)?);
                    let s = hh.singular_values();
                    if s.min().is_nan() || s.min() <= 1e-8 * s.max() {
                        return None;
                    }
                    let h = tb.try_inverse()? * hh * ta;
                    Some(h / h[(2, 2)])
                }
                Kind::E => {
                    let (ta, tb) = (bearing_normalizer(&d.a, idx), bearing_normalizer(&d.b, idx));
                    let mut rows = Vec::with_capacity(idx.len() * 9);
                    for (k, &i) in idx.iter().enumerate() {
                        let (pa, pb) = (ta * d.a[i], tb * d.b[i]);
                        for r in 0..3 {
                            for c in 0..3 {
                                rows.push(wt(k) * pb[r] * pa[c]);
                            }
                        }
                    }
                    let e = tb.transpose() * Matrix3::from_row_slice(&null_vector(&rows, 9)?) * ta;
                    if essential {
                        to_essential(&e)
                    } else {
                        // Rank 2 only: projecting a noisy 8-point solution onto the essential
                        // manifold ruins it.
                        let svd = e.svd(true, true);
                        let (u, vt) = (svd.u?, svd.v_t?);
                        let mut sv = svd.singular_values;
                        sv[2] = 0.0;
                        let e = u * Matrix3::from_diagonal(&sv) * vt;
                        Some(e / e.norm())
                    }
                }
                Kind::PlanarE => {
                    let mut rows = Vec::with_capacity(idx.len() * 4);
                    for (k, &i) in idx.iter().enumerate() {
                        let (a, b, w) = (d.a[i], d.b[i], wt(k));
                        rows.extend([w * b.x * a.y, w * b.y * a.x, w * b.y * a.z, w * b.z * a.y]);
                    }
                    let e = null_vector(&rows, 4)?;
                    let m = Matrix3::new(0.0, e[0], 0.0, e[1], 0.0, e[2], 0.0, e[3], 0.0);
                    to_essential(&m)
                }
            }
        }

        fn residual(&self, m: &Matrix3<f64>, d: &Data, i: usize) -> f64 {
            match self.kind {
                Kind::F => sampson_px(m, &p2(&d.a[i]), &p2(&d.b[i])),
                Kind::H => transfer_px(m, &p2(&d.a[i]), &p2(&d.b[i])),
                Kind::E | Kind::PlanarE => sampson_bearing(m, &d.a[i], &d.b[i]) / d.res,
            }
        }

        fn model_kind(&self) -> ModelKind {
            match self.kind {
                Kind::F => ModelKind::Fundamental,
                Kind::H => ModelKind::Homography,
                Kind::E => ModelKind::Essential,
                Kind::PlanarE => ModelKind::PlanarEssential,
            }
        }
    }

    impl Verifier for Reference {
        fn name(&self) -> &str {
            "reference"
        }

        fn space(&self) -> Space {
            match self.kind {
                Kind::F | Kind::H => Space::Pixels,
                Kind::E | Kind::PlanarE => Space::Bearings,
            }
        }

        fn min_correspondences(&self) -> usize {
            self.sample_size()
        }

        fn verify(&self, data: &Correspondences, seed: u64) -> Result<Verification> {
            let n = data.len();
            if n < self.min_correspondences() {
                return Err(Error::too_few(format!("{n} correspondences")));
            }
            let space = self.space();
            if let Some(i) = data.first_non_finite(space) {
                return Err(Error::non_finite(format!("correspondence {i}")));
            }
            let d = match space {
                Space::Pixels => {
                    let (a, b) = data
                        .pixels()
                        .ok_or_else(|| Error::new(ErrorKind::Unsupported, "no pixels"))?;
                    let h = |p: &Point2<f64>| Vector3::new(p.x, p.y, 1.0);
                    Data {
                        a: a.iter().map(h).collect(),
                        b: b.iter().map(h).collect(),
                        res: 1.0,
                    }
                }
                Space::Bearings => {
                    let (a, b) = data
                        .bearings()
                        .ok_or_else(|| Error::new(ErrorKind::Unsupported, "no bearings"))?;
                    Data {
                        a: a.to_vec(),
                        b: b.to_vec(),
                        res: data
                            .angular_resolution()
                            .ok_or_else(|| Error::invalid("no angular resolution"))?,
                    }
                }
            };
            let thr = self.threshold_px();
            let (best, iterations) = ransac(
                n,
                self.sample_size(),
                seed,
                thr,
                &|idx| self.fit(&d, idx),
                &|m, idx, last| self.refit(m, &d, idx, last),
                &|m, i| self.residual(m, &d, i),
                self.kind == Kind::E,
            );
            let n_main = best.as_ref().map_or(0, |b| b.2);
            let main = best.map(|(m, mask, _, _)| {
                let (m, mask) = if self.kind == Kind::E {
                    let e = to_essential(&m).unwrap_or(m);
                    let mask = (0..n)
                        .map(|i| self.residual(&e, &d, i) < thr)
                        .collect::<Vec<_>>();
                    (e, mask)
                } else {
                    (m, mask)
                };
                let idx: Vec<usize> = (0..n).filter(|&i| mask[i]).collect();
                let mut pose = matches!(self.kind, Kind::E | Kind::PlanarE)
                    .then(|| pose_from_e(&m, &d, &idx))
                    .flatten();
                // Maximum-likelihood-style refinement of the pose on the inliers, twice.
                // Kept only if it lowers the truncated quadratic cost.
                let (mut m, mut mask) = (m, mask);
                let cost = |m: &Matrix3<f64>| -> f64 {
                    (0..n)
                        .map(|i| self.residual(m, &d, i).powi(2).min(thr * thr))
                        .sum()
                };
                if let Some(p0) = pose {
                    let mut p = p0;
                    let mut best_cost = cost(&m);
                    for _ in 0..3 {
                        let idx: Vec<usize> = (0..n).filter(|&i| mask[i]).collect();
                        let cand = refine_pose(p, &d, &idx, self.kind == Kind::PlanarE);
                        let mc = essential_of(&cand);
                        let c = cost(&mc);
                        if c.is_nan() || c >= best_cost {
                            break;
                        }
                        (p, m, best_cost) = (cand, mc, c);
                        mask = (0..n).map(|i| self.residual(&m, &d, i) < thr).collect();
                    }
                    pose = Some(p);
                }
                let residuals = (0..n).map(|i| self.residual(&m, &d, i)).collect::<Vec<_>>();
                let model = TwoViewModel {
                    kind: self.model_kind(),
                    matrix: m,
                    pose,
                };
                (model, mask, residuals)
            });
            let mut named = None;
            let mut alt = None;
            if self.detect {
                let explains = |c: usize| c >= MIN_INLIERS && c as f64 >= 0.75 * n_main as f64;
                match self.kind {
                    Kind::F => {
                        let h = Reference::new(Kind::H);
                        let (hb, _) = ransac(
                            n,
                            4,
                            seed ^ SALT,
                            h.threshold_px(),
                            &|idx| h.fit(&d, idx),
                            &|m, idx, last| h.refit(m, &d, idx, last),
                            &|m, i| h.residual(m, &d, i),
                            false,
                        );
                        if let Some((hm, mask, c, _)) = hb
                            && explains(c)
                        {
                            named = Some(Outcome::Planar);
                            let residuals = (0..n).map(|i| h.residual(&hm, &d, i)).collect();
                            let model = TwoViewModel {
                                kind: ModelKind::Homography,
                                matrix: hm,
                                pose: None,
                            };
                            alt = Some((model, mask, residuals));
                        }
                    }
                    Kind::E | Kind::PlanarE => {
                        let (rb, _) = ransac(
                            n,
                            2,
                            seed ^ SALT,
                            thr,
                            &|idx| fit_rotation(&d, idx),
                            &|_, idx, _| fit_rotation(&d, idx),
                            &|m, i| rotation_residual(m, &d, i),
                            false,
                        );
                        if let Some((rm, mask, c, _)) = rb
                            && explains(c)
                        {
                            named = Some(Outcome::PureRotation);
                            let residuals = (0..n).map(|i| rotation_residual(&rm, &d, i)).collect();
                            let model = TwoViewModel {
                                kind: self.model_kind(),
                                matrix: Matrix3::zeros(),
                                pose: Some(RelativePose {
                                    rotation: Rotation3::from_matrix_unchecked(rm),
                                    translation: Vector3::z_axis(),
                                }),
                            };
                            alt = Some((model, mask, residuals));
                        }
                    }
                    Kind::H => {}
                }
            }
            let Some((model, inliers, residuals)) = main.or(alt) else {
                return Ok(Verification::degenerate(n, iterations));
            };
            let count = inliers.iter().filter(|&&b| b).count();
            let outcome = named.unwrap_or(if count < MIN_INLIERS {
                Outcome::TooFewInliers
            } else {
                Outcome::Verified
            });
            Ok(Verification {
                model: Some(model),
                inliers,
                residuals,
                score: count as f64,
                iterations,
                outcome,
                log10_nfa: None,
                log10_nfa_off_plane: None,
                parallax: None,
            })
        }
    }

    // The macro, end to end, on the homography reference (plain and boxed). Its proptests take
    // their case count from PROPTEST_CASES like any user's.
    crate::verifier_conformance!(
        reference_homography,
        Reference::new(Kind::H),
        VerifierBounds::homography()
    );
    crate::verifier_conformance!(
        reference_boxed,
        Box::new(Reference::new(Kind::H)) as Box<dyn Verifier>,
        VerifierBounds::homography(),
        config = proptest::test_runner::Config {
            cases: 4,
            ..crate::config()
        }
    );

    /// Every property on fixed seeds (independent of PROPTEST_CASES).
    fn run_suite<V: Verifier + Clone + 'static>(
        v: &V,
        b: &VerifierBounds,
        seeds: std::ops::Range<u64>,
    ) {
        let fixed = generate(&b.scene_params(), FIXED_SEED);
        too_few_is_error(v, &fixed).unwrap();
        non_finite_is_error(v, &fixed).unwrap();
        degenerate_no_panic(v, &fixed, FIXED_SEED).unwrap();
        for seed in seeds {
            let noisy = generate(&b.scene_params(), seed);
            recovers_planted_model(v, &generate(&b.noise_free_params(), seed), b).unwrap();
            accurate_under_noise(v, &noisy, b).unwrap();
            inlier_precision_recall(v, &noisy, b).unwrap();
            deterministic(v, &noisy).unwrap();
            inlier_mask_len(v, &noisy).unwrap();
            works_through_box(v, Box::new(v.clone()), &noisy).unwrap();
            names_pure_rotation(v, &generate(&b.pure_rotation_params(), seed), b).unwrap();
            names_planar_scene(v, &generate(&b.planar_params(), seed), b).unwrap();
        }
    }

    /// The linear reference verifiers (no five-point or planar two-point solver, a simple LO)
    /// are held to looser accuracy than the standard bounds: twice the error, precision and
    /// recall 0.9. That the standard bounds themselves are attainable on these scenes is
    /// `standard_pose_bounds_are_achievable_on_the_true_inliers`.
    fn loosened(b: VerifierBounds) -> VerifierBounds {
        VerifierBounds {
            max_rotation_deg: 2.0 * b.max_rotation_deg,
            max_translation_deg: 2.0 * b.max_translation_deg,
            max_model_error_px: 2.0 * b.max_model_error_px,
            min_precision: 0.9,
            min_recall: 0.9,
            ..b
        }
    }

    #[test]
    fn reference_eight_point_passes_the_suite() {
        run_suite(
            &Reference::new(Kind::F),
            &loosened(VerifierBounds::eight_point()),
            0..8,
        );
    }

    #[test]
    fn reference_essential_passes_the_suite() {
        let b = VerifierBounds {
            detects_planar: false,
            ..VerifierBounds::five_point()
        };
        run_suite(&Reference::new(Kind::E), &loosened(b), 0..8);
    }

    #[test]
    fn reference_planar_passes_the_suite() {
        run_suite(
            &Reference::new(Kind::PlanarE),
            &loosened(VerifierBounds::planar()),
            0..8,
        );
    }

    #[test]
    fn reference_homography_passes_the_suite_at_the_standard_bounds() {
        run_suite(
            &Reference::new(Kind::H),
            &VerifierBounds::homography(),
            0..8,
        );
    }

    /// The scenes are not too hard for the standard bounds: a maximum-likelihood pose refined on
    /// the true inliers meets them on every one of 64 seeds with margin.
    #[test]
    fn standard_pose_bounds_are_achievable_on_the_true_inliers() {
        for (kind, b) in [
            (Kind::E, VerifierBounds::five_point()),
            (Kind::PlanarE, VerifierBounds::planar()),
        ] {
            let r = Reference::new(kind);
            let (mut worst_rot, mut worst_tr) = (0.0f64, 0.0f64);
            for seed in 0..64 {
                let s = generate(&b.scene_params(), seed);
                let (a, bb) = s.correspondences.bearings().unwrap();
                let res = s.correspondences.angular_resolution().unwrap();
                let d = Data {
                    a: a.to_vec(),
                    b: bb.to_vec(),
                    res,
                };
                let inl = s.inlier_indices();
                let mut m = r.fit(&d, &inl).unwrap();
                for _ in 0..4 {
                    m = r.refit(&m, &d, &inl, true).unwrap();
                }
                let p = refine_pose(
                    pose_from_e(&m, &d, &inl).unwrap(),
                    &d,
                    &inl,
                    kind == Kind::PlanarE,
                );
                worst_rot = worst_rot.max(p.rotation_error(&s.pose).to_degrees());
                worst_tr = worst_tr.max(p.translation_error(&s.pose).to_degrees());
            }
            assert!(
                worst_rot < 0.8 * b.max_rotation_deg,
                "{kind:?}: {worst_rot}°"
            );
            assert!(
                worst_tr < 0.8 * b.max_translation_deg,
                "{kind:?}: {worst_tr}°"
            );
        }
    }

    // -----------------------------------------------------------------------------------------
    // Broken verifiers: the suite must fail them.
    // -----------------------------------------------------------------------------------------

    /// Claims every correspondence is an inlier of an identity model, and never errs.
    #[derive(Debug)]
    struct AllInliersIdentity(ModelKind, Space);

    impl Verifier for AllInliersIdentity {
        fn name(&self) -> &str {
            "all-inliers-identity"
        }
        fn space(&self) -> Space {
            self.1
        }
        fn min_correspondences(&self) -> usize {
            8
        }
        fn verify(&self, data: &Correspondences, _seed: u64) -> Result<Verification> {
            let n = data.len();
            Ok(Verification {
                model: Some(TwoViewModel {
                    kind: self.0,
                    matrix: Matrix3::identity(),
                    pose: Some(RelativePose {
                        rotation: Rotation3::identity(),
                        translation: Vector3::z_axis(),
                    }),
                }),
                inliers: vec![true; n],
                residuals: vec![0.0; n],
                score: n as f64,
                iterations: 1,
                outcome: Outcome::Verified,
                log10_nfa: None,
                log10_nfa_off_plane: None,
                parallax: None,
            })
        }
    }

    /// Wraps the reference and changes one thing.
    #[derive(Debug)]
    struct Broken {
        inner: Reference,
        fault: Fault,
        calls: AtomicUsize,
    }

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Fault {
        PanicsOnNonFinite,
        PanicsOnIdentical,
        CountsCalls,
        ShortMask,
        FlippedTranslation,
        DependsOnAddress,
        WrongErrorKind,
    }

    impl Broken {
        fn new(kind: Kind, fault: Fault) -> Self {
            Broken {
                inner: Reference::new(kind),
                fault,
                calls: AtomicUsize::new(0),
            }
        }
    }

    impl Verifier for Broken {
        fn name(&self) -> &str {
            "broken"
        }
        fn space(&self) -> Space {
            self.inner.space()
        }
        fn min_correspondences(&self) -> usize {
            self.inner.min_correspondences()
        }
        fn verify(&self, data: &Correspondences, seed: u64) -> Result<Verification> {
            let call = self.calls.fetch_add(1, Ordering::SeqCst);
            match self.fault {
                Fault::PanicsOnNonFinite => {
                    assert!(
                        data.first_non_finite(self.space()).is_none(),
                        "cannot handle NaN"
                    );
                }
                Fault::PanicsOnIdentical => {
                    let (a, _) = data.pixels().unwrap();
                    assert!(
                        a.len() < 2 || a.iter().any(|p| *p != a[0]),
                        "identical points"
                    );
                }
                Fault::WrongErrorKind if data.len() < self.min_correspondences() => {
                    return Err(Error::degenerate("too few"));
                }
                _ => {}
            }
            let mut v = self.inner.verify(data, seed)?;
            match self.fault {
                Fault::CountsCalls => v.iterations += call,
                Fault::ShortMask => {
                    v.inliers.pop();
                }
                Fault::FlippedTranslation => {
                    if let Some(p) = v.model.as_mut().and_then(|m| m.pose.as_mut()) {
                        p.translation = -p.translation;
                    }
                }
                Fault::DependsOnAddress => v.iterations = self as *const Self as usize,
                _ => {}
            }
            Ok(v)
        }
    }

    fn fixed(bounds: &VerifierBounds) -> Scene {
        generate(&bounds.scene_params(), FIXED_SEED)
    }

    #[test]
    fn model_error_of_the_truth_is_zero() {
        let s = fixed(&VerifierBounds::homography());
        let f = TwoViewModel {
            kind: ModelKind::Fundamental,
            matrix: s.fundamental,
            pose: None,
        };
        let h = TwoViewModel {
            kind: ModelKind::Homography,
            matrix: s.homography.unwrap(),
            pose: None,
        };
        let e = TwoViewModel {
            kind: ModelKind::Essential,
            matrix: s.essential(),
            pose: Some(s.pose),
        };
        assert!(matches!(model_error(&f, &s), Ok(ModelError::Pixels(x)) if x < 1e-9));
        assert!(matches!(model_error(&h, &s), Ok(ModelError::Pixels(x)) if x < 1e-8));
        assert!(matches!(
            model_error(&e, &s),
            Ok(ModelError::Pose { rotation_deg, translation_deg })
                if rotation_deg == 0.0 && translation_deg == 0.0
        ));
        let no_pose = TwoViewModel { pose: None, ..e };
        assert!(model_error(&no_pose, &s).is_err());
    }

    #[test]
    fn all_inliers_identity_fails_accuracy_precision_errors_and_degeneracy() {
        for (kind, space, bounds) in [
            (
                ModelKind::Essential,
                Space::Bearings,
                VerifierBounds::five_point(),
            ),
            (
                ModelKind::PlanarEssential,
                Space::Bearings,
                VerifierBounds::planar(),
            ),
            (
                ModelKind::Fundamental,
                Space::Pixels,
                VerifierBounds::eight_point(),
            ),
            (
                ModelKind::Homography,
                Space::Pixels,
                VerifierBounds::homography(),
            ),
        ] {
            let v = AllInliersIdentity(kind, space);
            let s = fixed(&bounds);
            let clean = generate(&bounds.noise_free_params(), FIXED_SEED);
            assert!(
                recovers_planted_model(&v, &clean, &bounds).is_err(),
                "{kind:?}"
            );
            assert!(accurate_under_noise(&v, &s, &bounds).is_err(), "{kind:?}");
            assert!(
                inlier_precision_recall(&v, &s, &bounds).is_err(),
                "{kind:?}"
            );
            assert!(too_few_is_error(&v, &s).is_err(), "{kind:?}");
            assert!(non_finite_is_error(&v, &s).is_err(), "{kind:?}");
            assert!(degenerate_no_panic(&v, &s, 1).is_err(), "{kind:?}");
            // It does have the right shape, and is deterministic.
            assert!(inlier_mask_len(&v, &s).is_ok());
            assert!(deterministic(&v, &s).is_ok());
        }
    }

    #[test]
    fn panicking_verifier_fails_non_finite_is_error_without_aborting() {
        let b = VerifierBounds::eight_point();
        let v = Broken::new(Kind::F, Fault::PanicsOnNonFinite);
        let e = non_finite_is_error(&v, &fixed(&b)).unwrap_err();
        assert!(e.to_string().contains("panicked"), "{e}");
        // The honest reference passes.
        non_finite_is_error(&Reference::new(Kind::F), &fixed(&b)).unwrap();
    }

    #[test]
    fn panicking_verifier_fails_degenerate_no_panic() {
        let b = VerifierBounds::homography();
        let v = Broken::new(Kind::H, Fault::PanicsOnIdentical);
        let e = degenerate_no_panic(&v, &fixed(&b), 3).unwrap_err();
        assert!(e.to_string().contains("identical"), "{e}");
    }

    #[test]
    fn non_deterministic_verifier_fails_deterministic() {
        let b = VerifierBounds::homography();
        let v = Broken::new(Kind::H, Fault::CountsCalls);
        assert!(deterministic(&v, &fixed(&b)).is_err());
        deterministic(&Reference::new(Kind::H), &fixed(&b)).unwrap();
    }

    #[test]
    fn short_mask_fails_inlier_mask_len() {
        let b = VerifierBounds::homography();
        let v = Broken::new(Kind::H, Fault::ShortMask);
        assert!(inlier_mask_len(&v, &fixed(&b)).is_err());
        assert!(inlier_precision_recall(&v, &fixed(&b), &b).is_err());
    }

    #[test]
    fn flipped_translation_fails_accuracy() {
        for b in [
            VerifierBounds {
                detects_planar: false,
                ..VerifierBounds::five_point()
            },
            VerifierBounds::planar(),
        ] {
            let kind = if b.scene.is_panoramic() {
                Kind::PlanarE
            } else {
                Kind::E
            };
            let v = Broken::new(kind, Fault::FlippedTranslation);
            let e = accurate_under_noise(&v, &fixed(&b), &b).unwrap_err();
            assert!(e.to_string().contains("translation"), "{e}");
            let clean = generate(&b.noise_free_params(), FIXED_SEED);
            assert!(recovers_planted_model(&v, &clean, &b).is_err());
            accurate_under_noise(&Reference::new(kind), &fixed(&b), &b).unwrap();
        }
    }

    #[test]
    fn address_dependent_verifier_fails_works_through_box() {
        let b = VerifierBounds::homography();
        let s = fixed(&b);
        let v = Broken::new(Kind::H, Fault::DependsOnAddress);
        let boxed = Box::new(Broken::new(Kind::H, Fault::DependsOnAddress));
        assert!(works_through_box(&v, boxed, &s).is_err());
        let r = Reference::new(Kind::H);
        works_through_box(&r, Box::new(r.clone()), &s).unwrap();
    }

    #[test]
    fn wrong_error_kind_fails_too_few_is_error() {
        let b = VerifierBounds::homography();
        let v = Broken::new(Kind::H, Fault::WrongErrorKind);
        let e = too_few_is_error(&v, &fixed(&b)).unwrap_err();
        assert!(e.to_string().contains("TooFewSamples"), "{e}");
    }

    #[test]
    fn verifier_without_detection_fails_names_properties() {
        let b = VerifierBounds::eight_point();
        let quiet = Reference {
            kind: Kind::F,
            detect: false,
        };
        let planar = generate(&b.planar_params(), 1);
        assert!(names_planar_scene(&quiet, &planar, &b).is_err());
        names_planar_scene(&Reference::new(Kind::F), &planar, &b).unwrap();
        let rot = generate(&b.pure_rotation_params(), 1);
        assert!(names_pure_rotation(&quiet, &rot, &b).is_err());
        names_pure_rotation(&Reference::new(Kind::F), &rot, &b).unwrap();

        let b = VerifierBounds::planar();
        let quiet = Reference {
            kind: Kind::PlanarE,
            detect: false,
        };
        let rot = generate(&b.pure_rotation_params(), 1);
        assert_eq!(rot.params.kind, SceneKind::PanoramicPureRotation);
        assert!(names_pure_rotation(&quiet, &rot, &b).is_err());
        names_pure_rotation(&Reference::new(Kind::PlanarE), &rot, &b).unwrap();
        // When the bounds do not claim detection, the property does not apply.
        let off = VerifierBounds {
            detects_pure_rotation: false,
            ..b
        };
        names_pure_rotation(&quiet, &rot, &off).unwrap();
    }

    #[test]
    fn properties_reject_the_wrong_scene() {
        let b = VerifierBounds::eight_point();
        let v = Reference::new(Kind::F);
        assert!(recovers_planted_model(&v, &fixed(&b), &b).is_err());
        assert!(names_pure_rotation(&v, &fixed(&b), &b).is_err());
        assert!(names_planar_scene(&v, &fixed(&b), &b).is_err());
    }

    #[test]
    fn check_shape_rejects_inconsistent_verifications() {
        let mut v = Verification::degenerate(5, 0);
        check_shape(&v, 5).unwrap();
        assert!(check_shape(&v, 6).is_err());
        v.residuals = vec![0.0; 5];
        assert!(check_shape(&v, 5).is_err());
        v.residuals.clear();
        v.outcome = Outcome::Verified;
        assert!(check_shape(&v, 5).is_err());
    }

    #[test]
    fn bounds_for_names() {
        assert_eq!(
            VerifierBounds::for_name("planar"),
            Some(VerifierBounds::planar())
        );
        assert_eq!(VerifierBounds::planar().outlier_rate, 0.7);
        assert_eq!(VerifierBounds::five_point().outlier_rate, 0.5);
        assert!(VerifierBounds::for_name("nine-point").is_none());
    }
}
