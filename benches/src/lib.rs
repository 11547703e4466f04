//! Shared fixtures of the topomap benchmarks and of the side-by-side anchor comparison.
//!
//! Everything here is a plain function of fixed seeds, so every run (criterion benches, the
//! `anchor_export` / `anchor_topomap` binaries, and `anchors/compare.py` through the exported
//! JSON) sees exactly the same data:
//!
//! - [`Task`]: the verifier tasks of the issue (five-point on pinhole scenes, eight-point F,
//!   homography, planar on panoramas, and five-point on the same panoramas for the planar ratio),
//!   with their scene kind and registry name.
//! - [`task_scene`]: the fixed-seed scene of a task, size `N` and index (50 % outliers, 0.5 px noise,
//!   [`OUTLIER_RATE`], [`NOISE_PX`]). Tasks on the same scene kind share scenes.
//! - Minimal samples drawn from noise-free inliers for the solver benches: [`five_point_samples`],
//!   [`eight_point_samples`], [`homography_samples`], [`planar_samples`].
//! - [`evaluate`]: the accuracy of a [`Verification`] against the scene's ground truth (rotation and
//!   translation errors, precision and recall, Sampson / transfer error of the clean points), and
//!   [`oracle_pose_errors`], the accuracy reference of a calibrated scene.
//! - [`SceneRecord`], [`RunRecord`], [`SolverRecord`]: the JSON records the anchor scripts exchange.
//! - [`median_duration`]: the timing rule of the anchor comparison (median of repeats).
//!
//! ```
//! use topomap_benches::{task_scene, Task};
//! let s = task_scene(Task::FivePoint, 100, 0);
//! assert_eq!(s.len(), 100);
//! assert_eq!(s.n_outliers(), 50);
//! ```
#![deny(missing_docs)]

pub mod graphs;

use std::time::{Duration, Instant};

use nalgebra::{Matrix3, Point2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use topomap_conformance::scene::{
    Scene, SceneKind, SceneParams, SyntheticCamera, generate, precision_recall, sampson_px,
    transfer_px,
};
use topomap_traits::{Verification, Verifier};

/// Fraction of outliers of the verifier scenes (the issue's 50 %).
pub const OUTLIER_RATE: f64 = 0.5;
/// Standard deviation of the pixel noise of the verifier scenes, pixels.
pub const NOISE_PX: f64 = 0.5;
/// Numbers of correspondences benchmarked.
pub const SIZES: [usize; 2] = [500, 2000];
/// Number of minimal samples in one solver batch (criterion reports per-sample throughput).
pub const SAMPLE_BATCH: usize = 256;

/// A verifier benchmark task: a verifier on a scene kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Task {
    /// `five-point` verifier on [`SceneKind::General`] pinhole scenes.
    FivePoint,
    /// `eight-point` (fundamental matrix, pixels) verifier on [`SceneKind::General`].
    EightPoint,
    /// `homography` verifier on [`SceneKind::Planar`].
    Homography,
    /// `planar` verifier on [`SceneKind::PanoramicPlanarMotion`].
    Planar,
    /// `five-point` verifier on the same [`SceneKind::PanoramicPlanarMotion`] scenes as
    /// [`Task::Planar`] (for the planar speed-up ratio).
    FivePointPanoramic,
}

impl Task {
    /// Every task, in the order of the tables.
    pub const ALL: [Task; 5] = [
        Task::FivePoint,
        Task::EightPoint,
        Task::Homography,
        Task::Planar,
        Task::FivePointPanoramic,
    ];

    /// Short name used in bench ids, JSON and tables.
    pub fn name(self) -> &'static str {
        match self {
            Task::FivePoint => "five-point",
            Task::EightPoint => "eight-point-f",
            Task::Homography => "homography",
            Task::Planar => "planar",
            Task::FivePointPanoramic => "five-point-panoramic",
        }
    }

    /// The task with [`name`](Self::name) `name`.
    pub fn from_name(name: &str) -> Option<Task> {
        Task::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The registry name of the verifier (`topomap_robust::verifier_by_name`).
    pub fn verifier_name(self) -> &'static str {
        match self {
            Task::FivePoint | Task::FivePointPanoramic => "five-point",
            Task::EightPoint => "eight-point",
            Task::Homography => "homography",
            Task::Planar => "planar",
        }
    }

    /// The scene kind the task runs on.
    pub fn scene_kind(self) -> SceneKind {
        match self {
            Task::FivePoint | Task::EightPoint => SceneKind::General,
            Task::Homography => SceneKind::Planar,
            Task::Planar | Task::FivePointPanoramic => SceneKind::PanoramicPlanarMotion,
        }
    }

    /// The verifier of the task, with its default parameters.
    pub fn verifier(self) -> Box<dyn Verifier> {
        match self {
            Task::FivePoint | Task::FivePointPanoramic => Box::new(topomap_robust::five_point()),
            Task::EightPoint => Box::new(topomap_robust::eight_point()),
            Task::Homography => Box::new(topomap_robust::homography()),
            Task::Planar => Box::new(topomap_robust::planar()),
        }
    }

    /// The inlier threshold of the verifier, pixels (what the anchors are given).
    pub fn threshold_px(self) -> f64 {
        match self {
            Task::Homography => topomap_robust::verifier::HOMOGRAPHY_THRESHOLD_PX,
            _ => topomap_robust::verifier::EPIPOLAR_THRESHOLD_PX,
        }
    }

    /// Whether OpenCV and PoseLib can run the task (pinhole pixels; not the panoramas).
    pub fn has_anchors(self) -> bool {
        !self.scene_kind().is_panoramic()
    }
}

/// The seed of scene `index` of kind `kind` and size `n`. Tasks on the same kind share scenes.
pub fn scene_seed(kind: SceneKind, n: usize, index: usize) -> u64 {
    let k = match kind {
        SceneKind::General => 1,
        SceneKind::Planar => 2,
        SceneKind::PanoramicPlanarMotion => 3,
        SceneKind::PanoramicGeneral => 4,
        SceneKind::PureRotation => 5,
        SceneKind::PanoramicPureRotation => 6,
    };
    0x7090_0000_0000 + k * 0x1_0000_0000 + (n as u64) * 0x1_0000 + index as u64
}

/// Scene `index` of `task` with `n` correspondences, [`OUTLIER_RATE`] outliers and [`NOISE_PX`]
/// noise. Deterministic.
pub fn task_scene(task: Task, n: usize, index: usize) -> Scene {
    let kind = task.scene_kind();
    generate(
        &SceneParams::new(kind, n, OUTLIER_RATE, NOISE_PX),
        scene_seed(kind, n, index),
    )
}

/// The RANSAC seed given to `verify` for a scene (fixed, so repeats do identical work).
pub fn verify_seed(scene: &Scene) -> u64 {
    scene.seed ^ 0x5EED
}

/// A minimal sample: `K` correspondences as the observations in A and in B.
pub type Sample<T, const K: usize> = ([T; K], [T; K]);

/// `count` minimal samples of `K` distinct noise-free inlier correspondences of kind `kind`, from
/// several scenes, read by `pick` from a scene and an index. Deterministic in `seed`.
fn samples<T: Copy, const K: usize>(
    kind: SceneKind,
    count: usize,
    seed: u64,
    pick: impl Fn(&Scene, usize) -> (T, T),
) -> Vec<Sample<T, K>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let per_scene = 8;
    let mut out = Vec::with_capacity(count);
    let mut scene_index = 0u64;
    while out.len() < count {
        let scene = generate(
            &SceneParams::new(kind, 64, 0.0, 0.0),
            seed.wrapping_add(scene_index),
        );
        scene_index += 1;
        let n = scene.len();
        if n < K {
            continue;
        }
        let mut pool: Vec<usize> = (0..n).collect();
        for _ in 0..per_scene {
            if out.len() == count {
                break;
            }
            for j in 0..K {
                let r = rng.random_range(j..n);
                pool.swap(j, r);
            }
            let first = pick(&scene, pool[0]);
            let mut a = [first.0; K];
            let mut b = [first.1; K];
            for j in 1..K {
                let (x, y) = pick(&scene, pool[j]);
                a[j] = x;
                b[j] = y;
            }
            out.push((a, b));
        }
    }
    out
}

fn bearing_pair(scene: &Scene, i: usize) -> (Vector3<f64>, Vector3<f64>) {
    scene
        .correspondences
        .bearings()
        .map_or((Vector3::z(), Vector3::z()), |(a, b)| (a[i], b[i]))
}

fn pixel_pair(scene: &Scene, i: usize) -> (Point2<f64>, Point2<f64>) {
    (scene.clean_a[i], scene.clean_b[i])
}

/// Five-point samples: bearings of noise-free inliers of [`SceneKind::General`] scenes.
pub fn five_point_samples(count: usize) -> Vec<Sample<Vector3<f64>, 5>> {
    samples(SceneKind::General, count, 0x5_0000, bearing_pair)
}

/// Eight-point samples: noise-free pixels of [`SceneKind::General`] scenes.
pub fn eight_point_samples(count: usize) -> Vec<Sample<Point2<f64>, 8>> {
    samples(SceneKind::General, count, 0x8_0000, pixel_pair)
}

/// Homography samples: noise-free pixels of [`SceneKind::Planar`] scenes.
pub fn homography_samples(count: usize) -> Vec<Sample<Point2<f64>, 4>> {
    samples(SceneKind::Planar, count, 0x4_0000, pixel_pair)
}

/// Planar-motion samples: bearings of noise-free inliers of [`SceneKind::PanoramicPlanarMotion`].
pub fn planar_samples(count: usize) -> Vec<Sample<Vector3<f64>, 4>> {
    samples(
        SceneKind::PanoramicPlanarMotion,
        count,
        0xB_0000,
        bearing_pair,
    )
}

/// Median of `repeats` wall-clock durations of `f` (at least one run).
pub fn median_duration(repeats: usize, mut f: impl FnMut()) -> Duration {
    let mut times: Vec<Duration> = (0..repeats.max(1))
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed()
        })
        .collect();
    times.sort();
    times[times.len() / 2]
}

/// Median of a list of finite values; `None` when there is none.
pub fn median(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

/// Accuracy of one verification against the scene's ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    /// Rotation error of the estimated pose, degrees (calibrated models with a pose).
    pub rotation_err_deg: Option<f64>,
    /// Angle between estimated and true translation directions, degrees.
    pub translation_err_deg: Option<f64>,
    /// Fraction of the true inliers marked inlier.
    pub recall: f64,
    /// Fraction of the marked inliers that are true inliers.
    pub precision: f64,
    /// Mean Sampson distance (pixels) of the noise-free true correspondences under the estimated
    /// fundamental matrix (F task only).
    pub sampson_clean_px: Option<f64>,
    /// Mean symmetric transfer distance (pixels) of the noise-free true correspondences under the
    /// estimated homography (H task only).
    pub transfer_clean_px: Option<f64>,
    /// Number of inliers found.
    pub n_inliers: usize,
}

/// Mean of `f(clean_a, clean_b)` over the true inliers of `scene`.
fn mean_over_clean_inliers(scene: &Scene, f: impl Fn(&Point2<f64>, &Point2<f64>) -> f64) -> f64 {
    let idx = scene.inlier_indices();
    if idx.is_empty() {
        return f64::NAN;
    }
    idx.iter()
        .map(|&i| f(&scene.clean_a[i], &scene.clean_b[i]))
        .sum::<f64>()
        / idx.len() as f64
}

/// The accuracy of `v` on `scene` for `task` (see [`Accuracy`]).
pub fn evaluate(task: Task, scene: &Scene, v: &Verification) -> Accuracy {
    let (precision, recall) = precision_recall(&v.inliers, &scene.is_inlier);
    let pose = v.model.as_ref().and_then(|m| m.pose);
    let deg = |x: f64| Some(x.to_degrees()).filter(|d| d.is_finite());
    let matrix = v.model.as_ref().map(|m| m.matrix);
    let (sampson_clean_px, transfer_clean_px) = match (task, matrix) {
        (Task::EightPoint, Some(f)) => (
            Some(mean_over_clean_inliers(scene, |a, b| sampson_px(&f, a, b)))
                .filter(|x| x.is_finite()),
            None,
        ),
        (Task::Homography, Some(h)) => (
            None,
            Some(mean_over_clean_inliers(scene, |a, b| transfer_px(&h, a, b)))
                .filter(|x| x.is_finite()),
        ),
        _ => (None, None),
    };
    let calibrated = matches!(
        task,
        Task::FivePoint | Task::Planar | Task::FivePointPanoramic
    );
    Accuracy {
        rotation_err_deg: pose
            .filter(|_| calibrated)
            .and_then(|p| deg(p.rotation_error(&scene.pose))),
        translation_err_deg: pose
            .filter(|_| calibrated)
            .and_then(|p| deg(p.translation_error(&scene.pose))),
        recall,
        precision,
        sampson_clean_px,
        transfer_clean_px,
        n_inliers: v.n_inliers(),
    }
}

/// The camera of an exported scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraRecord {
    /// `"pinhole"` or `"cylindrical"`.
    pub model: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The calibration matrix, row-major (pinhole only).
    pub k: Option<[[f64; 3]; 3]>,
    /// Focal length in pixels (pinhole) or vertical focal length (cylindrical).
    pub focal: f64,
    /// Principal point column (pinhole; `None` for the cylinder, whose column is the azimuth).
    pub cx: Option<f64>,
    /// Principal point row (pinhole) or horizon row (cylindrical).
    pub cy: f64,
}

impl CameraRecord {
    /// The record of a synthetic camera.
    pub fn from_camera(camera: &SyntheticCamera) -> Self {
        match camera {
            SyntheticCamera::Pinhole(p) => CameraRecord {
                model: "pinhole".into(),
                width: p.width,
                height: p.height,
                k: Some(matrix_rows(&p.k())),
                focal: p.focal,
                cx: Some(p.cx),
                cy: p.cy,
            },
            SyntheticCamera::Panorama(c) => CameraRecord {
                model: "cylindrical".into(),
                width: c.width,
                height: c.height,
                k: None,
                focal: c.focal_v,
                cx: None,
                cy: c.cy,
            },
        }
    }
}

/// A 3×3 matrix as rows.
pub fn matrix_rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

fn points(v: &[Point2<f64>]) -> Vec<[f64; 2]> {
    v.iter().map(|p| [p.x, p.y]).collect()
}

fn vectors(v: &[Vector3<f64>]) -> Vec<[f64; 3]> {
    v.iter().map(|p| [p.x, p.y, p.z]).collect()
}

/// One exported scene, as `anchor_export` writes it and `compare.py` reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneRecord {
    /// The task name ([`Task::name`]).
    pub task: String,
    /// The verifier registry name.
    pub verifier: String,
    /// Number of correspondences.
    pub n: usize,
    /// Index of the scene among the task's scenes of this size.
    pub index: usize,
    /// The scene seed.
    pub seed: u64,
    /// The seed given to topomap's `verify`.
    pub verify_seed: u64,
    /// Scene kind (`Debug` of [`SceneKind`]).
    pub kind: String,
    /// Outlier fraction.
    pub outlier_rate: f64,
    /// Pixel noise standard deviation.
    pub noise_px: f64,
    /// Inlier threshold of topomap's verifier, pixels (given to the anchors).
    pub threshold_px: f64,
    /// The camera of both views.
    pub camera: CameraRecord,
    /// Noisy pixels in A, `(column, row)`.
    pub pixels_a: Vec<[f64; 2]>,
    /// Noisy (or outlier) pixels in B.
    pub pixels_b: Vec<[f64; 2]>,
    /// Unit bearings of `pixels_a`.
    pub bearings_a: Vec<[f64; 3]>,
    /// Unit bearings of `pixels_b`.
    pub bearings_b: Vec<[f64; 3]>,
    /// Whether each correspondence is a true one.
    pub is_inlier: Vec<bool>,
    /// Noise-free pixels in A.
    pub clean_a: Vec<[f64; 2]>,
    /// Noise-free pixels in B (for outliers, where the true point projects).
    pub clean_b: Vec<[f64; 2]>,
    /// Ground-truth rotation, row-major: `X_B = R X_A + t`.
    pub rotation: [[f64; 3]; 3],
    /// Ground-truth unit translation.
    pub translation: [f64; 3],
    /// Planted homography (`p_B ∝ H p_A`), when the scene has one.
    pub homography: Option<[[f64; 3]; 3]>,
    /// Planted fundamental matrix (pixels; the essential matrix for panoramas).
    pub fundamental: [[f64; 3]; 3],
}

impl SceneRecord {
    /// The record of scene `index` of `task` and size `n`.
    pub fn new(task: Task, scene: &Scene, index: usize) -> Self {
        let (pa, pb) = scene
            .correspondences
            .pixels()
            .map_or((Vec::new(), Vec::new()), |(a, b)| (points(a), points(b)));
        let (ba, bb) = scene
            .correspondences
            .bearings()
            .map_or((Vec::new(), Vec::new()), |(a, b)| (vectors(a), vectors(b)));
        let t = scene.pose.translation.into_inner();
        SceneRecord {
            task: task.name().into(),
            verifier: task.verifier_name().into(),
            n: scene.len(),
            index,
            seed: scene.seed,
            verify_seed: verify_seed(scene),
            kind: format!("{:?}", scene.params.kind),
            outlier_rate: scene.params.outlier_rate,
            noise_px: scene.noise_px,
            threshold_px: task.threshold_px(),
            camera: CameraRecord::from_camera(&scene.camera),
            pixels_a: pa,
            pixels_b: pb,
            bearings_a: ba,
            bearings_b: bb,
            is_inlier: scene.is_inlier.clone(),
            clean_a: points(&scene.clean_a),
            clean_b: points(&scene.clean_b),
            rotation: matrix_rows(scene.pose.rotation.matrix()),
            translation: [t.x, t.y, t.z],
            homography: scene.homography.as_ref().map(matrix_rows),
            fundamental: matrix_rows(&scene.fundamental),
        }
    }
}

/// topomap's result on one exported scene, as `anchor_topomap` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The task name.
    pub task: String,
    /// Number of correspondences.
    pub n: usize,
    /// Index of the scene.
    pub index: usize,
    /// Wall time of every repeat of `verify`, milliseconds.
    pub times_ms: Vec<f64>,
    /// Median of `times_ms`.
    pub median_ms: f64,
    /// RANSAC iterations of the verification.
    pub iterations: usize,
    /// The outcome (`Debug` of `Outcome`), or the error message.
    pub outcome: String,
    /// Accuracy against the ground truth (`None` when `verify` returned an error).
    pub accuracy: Option<Accuracy>,
    /// The accuracy floor of the scene (calibrated tasks): [`oracle_pose_errors`], degrees.
    pub oracle_rotation_err_deg: Option<f64>,
    /// Translation-direction error of the oracle, degrees.
    pub oracle_translation_err_deg: Option<f64>,
}

/// Rotation and translation errors (degrees) of the oracle estimate of a calibrated scene: the
/// Sampson-error Levenberg–Marquardt refinement (`topomap_geometry::five_point::refine_pose`, 50
/// iterations) started at the true pose and run on exactly the true inliers (noisy bearings). No
/// verifier that uses the same cost can expect to do better, so it is the accuracy floor the
/// rotation / translation targets are compared with. `None` for scenes without bearings.
pub fn oracle_pose_errors(scene: &Scene) -> Option<(f64, f64)> {
    let (a, b) = scene.correspondences.bearings()?;
    let idx = scene.inlier_indices();
    let p = topomap_geometry::five_point::refine_pose(&scene.pose, a, b, &idx, None, 50);
    Some((
        p.rotation_error(&scene.pose).to_degrees(),
        p.translation_error(&scene.pose).to_degrees(),
    ))
}

/// A minimal-solver timing of `anchor_topomap`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverRecord {
    /// Solver name (`five_point`, `eight_point_f`, `homography_4pt`, `planar_4pt`).
    pub solver: String,
    /// Median over rounds of the mean time per solve, microseconds.
    pub us_per_solve: f64,
    /// Samples per round.
    pub batch: usize,
    /// Rounds timed.
    pub rounds: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_scenes_are_deterministic_and_sized() {
        for task in Task::ALL {
            let a = task_scene(task, 120, 3);
            let b = task_scene(task, 120, 3);
            assert_eq!(a.len(), 120, "{task:?}");
            assert_eq!(a.n_outliers(), 60);
            assert_eq!(a.correspondences.pixels(), b.correspondences.pixels());
            assert_ne!(
                task_scene(task, 120, 4).correspondences.pixels(),
                a.correspondences.pixels()
            );
        }
    }

    #[test]
    fn planar_and_panoramic_five_point_share_scenes() {
        let a = task_scene(Task::Planar, 80, 1);
        let b = task_scene(Task::FivePointPanoramic, 80, 1);
        assert_eq!(a.correspondences.bearings(), b.correspondences.bearings());
    }

    #[test]
    fn minimal_samples_fit_their_planted_models() {
        for (a, b) in five_point_samples(20) {
            let mut out = Vec::new();
            topomap_geometry::five_point::five_point(&a, &b, &mut out);
            assert!(!out.is_empty());
        }
        for (a, b) in eight_point_samples(20) {
            let f = topomap_geometry::eight_point::fundamental_8pt_minimal(&a, &b).unwrap();
            for (pa, pb) in a.iter().zip(&b) {
                assert!(sampson_px(&f, pa, pb) < 1e-6);
            }
        }
        for (a, b) in homography_samples(20) {
            let h = topomap_geometry::homography::homography_4pt(&a, &b).unwrap();
            for (pa, pb) in a.iter().zip(&b) {
                assert!(transfer_px(&h, pa, pb) < 1e-6);
            }
        }
        let mut solved = 0;
        for (a, b) in planar_samples(20) {
            if let Some(e) = topomap_geometry::planar::planar_4pt(&a, &b) {
                solved += 1;
                for (pa, pb) in a.iter().zip(&b) {
                    assert!(pb.dot(&(e * pa)).abs() < 1e-9);
                }
            }
        }
        assert!(solved >= 18, "{solved}");
        assert_eq!(five_point_samples(SAMPLE_BATCH).len(), SAMPLE_BATCH);
    }

    #[test]
    fn ground_truth_verification_is_perfectly_accurate() {
        let scene = task_scene(Task::FivePoint, 100, 0);
        let v = Verification {
            model: Some(topomap_traits::TwoViewModel {
                kind: topomap_traits::ModelKind::Essential,
                matrix: scene.essential(),
                pose: Some(scene.pose),
            }),
            inliers: scene.is_inlier.clone(),
            residuals: Vec::new(),
            score: 0.0,
            iterations: 1,
            outcome: topomap_traits::Outcome::Verified,
            log10_nfa: None,
            log10_nfa_off_plane: None,
            parallax: None,
        };
        let acc = evaluate(Task::FivePoint, &scene, &v);
        assert_eq!((acc.recall, acc.precision), (1.0, 1.0));
        assert!(acc.rotation_err_deg.unwrap() < 1e-6);
        assert!(acc.translation_err_deg.unwrap() < 1e-6);
        assert_eq!(acc.n_inliers, 50);
    }

    #[test]
    fn median_of_even_and_odd_lists() {
        assert_eq!(median([3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median([4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median([f64::NAN]), None);
        let d = median_duration(3, || {});
        assert!(d < Duration::from_secs(1));
    }

    #[test]
    fn scene_record_round_trips_through_json() {
        let scene = task_scene(Task::Homography, 30, 0);
        let rec = SceneRecord::new(Task::Homography, &scene, 0);
        let text = serde_json::to_string(&rec).unwrap();
        let back: SceneRecord = serde_json::from_str(&text).unwrap();
        // serde_json's float parsing may differ from the printed value in the last bit.
        let close = |x: &[[f64; 2]], y: &[[f64; 2]]| {
            x.len() == y.len()
                && x.iter()
                    .zip(y)
                    .all(|(p, q)| (p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9)
        };
        assert!(close(&back.pixels_a, &rec.pixels_a) && close(&back.pixels_b, &rec.pixels_b));
        assert_eq!(
            (back.seed, back.n, &back.is_inlier),
            (rec.seed, rec.n, &rec.is_inlier)
        );
        assert!(back.homography.is_some());
        assert_eq!(back.pixels_a.len(), 30);
        assert_eq!(Task::from_name(&back.task), Some(Task::Homography));
    }
}
