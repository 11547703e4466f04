//! [`RansacVerifier`]: any [`MinimalSolver`] turned into a [`Verifier`], and the four standard
//! verifiers of the seed papers, selectable by name.

use topomap_geometry::{
    eight_point::{EightPointE, EightPointF},
    five_point::FivePoint,
    homography::Homography4,
    planar::PlanarFourPoint,
};
use topomap_traits::{
    Correspondences, MinimalSolver, ModelKind, Outcome, Space, TwoViewModel, Verification, Verifier,
};

use crate::{
    RobustError,
    acontrario::Background,
    degeneracy::{RotationOnly, model_explaining_fraction, on_one_line},
    mestimator::{HuberParams, irls_huber},
    ransac::{RansacParams, adaptive_iterations, check_data, ransac, score_all},
    structure,
};

/// Whether a homography between the pixel coordinates describes a plane: always for verifiers on
/// pixels; for verifiers on bearings only when every bearing looks forward (`z > 0`, a pinhole-like
/// view). The pixels of a panorama are not related by a homography, so there the test is skipped.
fn pixel_homography_applies(data: &Correspondences, space: Space) -> bool {
    match (space, data.pixels(), data.bearings()) {
        (_, None, _) => false,
        (Space::Pixels, Some(_), _) => true,
        (Space::Bearings, Some((pa, _)), Some((a, b))) => {
            !pa.is_empty() && a.iter().chain(b).all(|v| v.z > 0.0)
        }
        (Space::Bearings, Some(_), None) => false,
    }
}

/// The papers' edge rule: more than 8 matches → at least 9 inliers.
pub const MIN_INLIERS: usize = 9;
/// Fraction of the inliers a rotation or a homography must explain to call the pair degenerate.
///
/// Not close to 1: when the scene is degenerate the epipolar model is under-determined, and RANSAC
/// picks the member of its family that also takes in some outliers by chance (at 50–70 % outliers,
/// 10–25 % extra), which the rotation or homography then does not explain.
pub const DEGENERACY_FRACTION: f64 = 0.75;
/// The degeneracy tests use this multiple of the verifier's threshold: a rotation or homography
/// residual is a 2-D transfer error with noise from both images, where the epipolar residual is a
/// 1-D distance, so the same threshold would miss ~10 % of the true inliers at 3σ.
pub const DEGENERACY_THRESHOLD_FACTOR: f64 = 2.0;
/// Default inlier threshold of the epipolar verifiers, pixels (3σ at 0.5 px noise).
pub const EPIPOLAR_THRESHOLD_PX: f64 = 1.5;
/// The loose homography threshold of the image-collections paper's verification, pixels.
pub const HOMOGRAPHY_THRESHOLD_PX: f64 = 6.0;
/// Salt mixed into the seed of the degeneracy tests so they do not replay the main RANSAC's samples.
const DEGENERACY_SEED_SALT: u64 = 0x9E37_79B9_7F4A_7C15;

/// Names accepted by [`verifier_by_name`].
pub const VERIFIER_NAMES: [&str; 5] = [
    "eight-point",
    "eight-point-essential",
    "planar",
    "homography",
    "five-point",
];

/// What [`Verification::score`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScoreKind {
    /// The MSAC score `Σ max(0, 1 − r²/t²)` of the final model (in `[0, n]`).
    Msac,
    /// The number of inliers (the image-collections paper's geometric score).
    InlierCount,
}

/// Parameters of a [`RansacVerifier`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerifierParams {
    /// What the verification's score is.
    pub score: ScoreKind,
    /// The RANSAC stage.
    pub ransac: RansacParams,
    /// Huber IRLS after RANSAC (`None` = off).
    pub huber: Option<HuberParams>,
    /// Fewer inliers than this → [`Outcome::TooFewInliers`].
    pub min_inliers: usize,
    /// Whether to test for pure rotation and planar scenes (epipolar models only).
    pub detect_degeneracy: bool,
    /// Fraction of inliers a rotation or homography must explain to name the degeneracy.
    pub degeneracy_fraction: f64,
    /// Whether to run the structure test behind [`Verification::log10_nfa_off_plane`] (up to
    /// [`structure::STRUCTURE_ITERATIONS`] homography draws, or the cap search, per verification). On by
    /// default; the map builders turn it off when their similarity does not read it
    /// (`Similarity::needs_structure`, [`verifier_by_name_with`]), and the field is then `None`.
    pub structure: bool,
}

impl Default for VerifierParams {
    fn default() -> Self {
        VerifierParams {
            score: ScoreKind::Msac,
            ransac: RansacParams {
                threshold_px: EPIPOLAR_THRESHOLD_PX,
                ..Default::default()
            },
            huber: None,
            min_inliers: MIN_INLIERS,
            detect_degeneracy: true,
            degeneracy_fraction: DEGENERACY_FRACTION,
            structure: true,
        }
    }
}

impl VerifierParams {
    /// Rejects nonsense parameters.
    pub fn check(&self) -> Result<(), RobustError> {
        self.ransac.check()?;
        if let Some(h) = &self.huber {
            h.check()?;
        }
        if !(self.degeneracy_fraction > 0.0 && self.degeneracy_fraction <= 1.0) {
            return Err(RobustError::InvalidParameter(format!(
                "degeneracy fraction must be in (0, 1], got {}",
                self.degeneracy_fraction
            )));
        }
        Ok(())
    }
}

/// A robust verifier: seeded RANSAC (MSAC, LO) over a minimal solver, optional Huber IRLS, then the
/// outcome (degeneracy tests).
///
/// The score of a verification is the MSAC score `Σ max(0, 1 − r²/t²)` of the final model, or the
/// inlier count ([`ScoreKind`]; the homography verifier's default, as in the image-collections
/// paper).
#[derive(Debug, Clone)]
pub struct RansacVerifier<S> {
    name: String,
    solver: S,
    params: VerifierParams,
}

impl<S: MinimalSolver> RansacVerifier<S> {
    /// A verifier named `name` over `solver`. Errors: invalid parameters.
    pub fn new(
        name: impl Into<String>,
        solver: S,
        params: VerifierParams,
    ) -> Result<Self, RobustError> {
        params.check()?;
        Ok(RansacVerifier {
            name: name.into(),
            solver,
            params,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &VerifierParams {
        &self.params
    }

    /// The solver.
    pub fn solver(&self) -> &S {
        &self.solver
    }

    /// Runs the verification with the crate's error type.
    pub fn run(&self, data: &Correspondences, seed: u64) -> Result<Verification, RobustError> {
        self.run_with(data, seed, &self.params.ransac)
    }

    /// [`run`](Self::run) for a caller that needs at least `min_inliers` inliers: RANSAC stops
    /// after twice the adaptive iteration count of inlier ratio `min_inliers / n` (the factor 2
    /// covers the SPRT's rejection of good hypotheses), unless it stops earlier on its own. A model
    /// with that many inliers is then still found with the configured confidence; pairs without
    /// one end after few iterations. `min_inliers` of 0 (or above `n`, where no such model exists
    /// and the cap is the adaptive count for ratio 1) is [`run`](Self::run) with the cap applied.
    pub fn run_at_least(
        &self,
        data: &Correspondences,
        seed: u64,
        min_inliers: usize,
    ) -> Result<Verification, RobustError> {
        let n = data.len();
        if min_inliers == 0 || n == 0 {
            return self.run(data, seed);
        }
        let mut ransac_params = self.params.ransac;
        let w = (min_inliers as f64 / n as f64).min(1.0);
        let cap = adaptive_iterations(
            ransac_params.confidence,
            w,
            S::SAMPLE_SIZE,
            ransac_params.max_iterations,
        )
        .saturating_mul(2)
        .max(1);
        ransac_params.max_iterations = ransac_params.max_iterations.min(cap);
        ransac_params.min_iterations = ransac_params
            .min_iterations
            .min(ransac_params.max_iterations);
        self.run_with(data, seed, &ransac_params)
    }

    fn run_with(
        &self,
        data: &Correspondences,
        seed: u64,
        ransac_params: &RansacParams,
    ) -> Result<Verification, RobustError> {
        let solver = &self.solver;
        check_data(solver, data, &self.name)?;
        let n = data.len();
        // The SPRT's notion of a good model: one this verifier would accept.
        let ransac_params = &RansacParams {
            least_inliers: self.params.min_inliers.max(S::SAMPLE_SIZE + 1),
            ..*ransac_params
        };
        let out = ransac(solver, data, ransac_params, seed)?;
        let Some(mut model) = out.model else {
            return self.rotation_or_degenerate(data, ransac_params, seed, out.iterations);
        };
        let t2 = out.threshold_sq;
        // RANSAC's residuals and score stand unless the M-estimator moves the model.
        let (mut r2, mut msac, mut inliers) = (out.residuals_sq, out.score, out.inliers);
        if let Some(h) = &self.params.huber {
            model = irls_huber(solver, data, &model, t2.sqrt(), h);
            msac = score_all(solver, &model, data, t2, &mut r2);
            inliers = r2.iter().map(|&x| x < t2).collect();
        }
        let indices: Vec<usize> = (0..n).filter(|&i| inliers[i]).collect();
        let score = match self.params.score {
            ScoreKind::Msac => msac,
            ScoreKind::InlierCount => indices.len() as f64,
        };
        let two_view = solver.to_two_view(&model, data, &indices);
        let to_px = match solver.space() {
            Space::Pixels => 1.0,
            Space::Bearings => 1.0 / data.angular_resolution().unwrap_or(1.0),
        };
        let residuals = r2.iter().map(|x| x.sqrt() * to_px).collect();
        let calibrated = matches!(
            two_view.kind,
            ModelKind::Essential | ModelKind::PlanarEssential
        );
        let outcome = if indices.len() < self.params.min_inliers {
            Outcome::TooFewInliers
        } else if calibrated && two_view.pose.is_none() {
            Outcome::Degenerate
        } else if self.params.detect_degeneracy && two_view.kind != ModelKind::Homography {
            let frac = self.params.degeneracy_fraction;
            let threshold_px = DEGENERACY_THRESHOLD_FACTOR * self.params.ransac.threshold_px;
            let rot_threshold = data.angular_resolution().map(|r| r * threshold_px);
            let salted = seed ^ DEGENERACY_SEED_SALT;
            // The epipolar model's squared residuals on its inliers in pixels (Sampson: the 4-D
            // distance) and the noise.
            let e_px: Vec<f64> = indices.iter().map(|&i| r2[i] * to_px * to_px).collect();
            let sigma_sq = noise_sq(&e_px, self.params.ransac.threshold_px);
            // A simpler model (rotation, homography; manifold dimension 2 against the epipolar
            // model's 3) names the degeneracy when it explains the degeneracy fraction of the
            // inliers and, on the inliers it explains, shows no parallax beyond the noise. Its
            // squared 4-D distance exceeds the epipolar model's by one component, which is noise
            // (σ² χ²₁ per point) when the scene is degenerate and parallax when it is not: the
            // scene is degenerate unless `Σ (e²_simple − e²_epipolar) / σ²` over its `m` inliers
            // exceeds `2m + z √(2m)`: twice what noise gives, plus the test's margin at
            // p = 0.001 (see `PARALLAX_NOISE_FACTOR`). The inliers it does not explain are
            // left out: they are the epipolar model's chance inliers on a degenerate scene. A
            // transfer error in B carries the noise of both images, so the 4-D distance is
            // `transfer / √2`.
            let no_parallax = |e_simple: &[f64], t_px: f64| {
                let t_sq = t_px * t_px;
                let (mut m, mut excess) = (0usize, 0.0);
                for (&x, &y) in e_simple.iter().zip(&e_px) {
                    if 2.0 * x < t_sq {
                        m += 1;
                        excess += (x - y) / sigma_sq;
                    }
                }
                let m = m as f64;
                excess <= PARALLAX_NOISE_FACTOR * m + PARALLAX_Z * (2.0 * m).sqrt()
            };
            let rotation_wins = || {
                let t = rot_threshold?;
                let (a, b) = data.bearings()?;
                let r = model_explaining_fraction(&RotationOnly, data, &indices, t, frac, salted)?;
                let e: Vec<f64> = indices
                    .iter()
                    .map(|&i| 0.5 * (r * a[i] - b[i]).norm_squared() * to_px * to_px)
                    .collect();
                Some(no_parallax(&e, threshold_px))
            };
            let planar_wins = || {
                if !pixel_homography_applies(data, solver.space()) {
                    return None;
                }
                let h = model_explaining_fraction(
                    &Homography4,
                    data,
                    &indices,
                    threshold_px,
                    frac,
                    salted,
                )?;
                let e: Vec<f64> = indices
                    .iter()
                    .map(|&i| 0.5 * Homography4.residual(&h, data, i))
                    .collect();
                Some(no_parallax(&e, threshold_px))
            };
            if on_one_line(data, &indices, threshold_px) {
                Outcome::Degenerate
            } else if rotation_wins() == Some(true) {
                Outcome::PureRotation
            } else if planar_wins() == Some(true) {
                Outcome::Planar
            } else {
                Outcome::Verified
            }
        } else {
            Outcome::Verified
        };
        let (log10_nfa, log10_nfa_off_plane) = significances(
            data,
            (solver.space(), two_view.kind),
            outcome == Outcome::PureRotation,
            &r2,
            &inliers,
            t2.sqrt(),
            (S::SAMPLE_SIZE, S::MAX_MODELS),
            self.params.structure.then_some(seed ^ STRUCTURE_SEED_SALT),
        );
        let parallax = two_view
            .pose
            .as_ref()
            .and_then(|p| median_parallax_px(data, &p.rotation, &indices));
        Ok(Verification {
            model: Some(two_view),
            inliers,
            residuals,
            score,
            iterations: out.iterations,
            outcome,
            log10_nfa,
            log10_nfa_off_plane,
            parallax,
        })
    }
}

/// [`Verification::parallax`]: the median angle between `rotation · a` and `b` over (at most
/// [`crate::degeneracy::DEGENERACY_MAX_POINTS`] evenly spaced of) `indices`, in pixels of the
/// angular resolution. `None` without bearings, resolution or indices.
fn median_parallax_px(
    data: &Correspondences,
    rotation: &nalgebra::Rotation3<f64>,
    indices: &[usize],
) -> Option<f64> {
    let (a, b) = data.bearings()?;
    let resolution = data.angular_resolution()?;
    if !(resolution > 0.0) {
        return None;
    }
    let subset =
        crate::degeneracy::evenly_spaced(indices, crate::degeneracy::DEGENERACY_MAX_POINTS);
    let mut angles: Vec<f64> = subset
        .iter()
        .filter_map(|&i| {
            let (pa, pb) = (a.get(i)?, b.get(i)?);
            Some(topomap_traits::angle_between(&(rotation * pa), pb) / resolution)
        })
        .collect();
    crate::sigma::median_in_place(&mut angles)
}

impl<S: MinimalSolver> RansacVerifier<S> {
    /// No sample gave an epipolar model. On bearings that is what an exact pure rotation does (the
    /// epipolar constraint then holds for every translation, so the minimal systems lose rank):
    /// when degeneracy detection is on and one rotation explains at least the degeneracy fraction
    /// and the minimum number of correspondences, report it as [`Outcome::PureRotation`] with a
    /// [`ModelKind::Rotation`] model; otherwise [`Outcome::Degenerate`].
    fn rotation_or_degenerate(
        &self,
        data: &Correspondences,
        ransac_params: &RansacParams,
        seed: u64,
        iterations: usize,
    ) -> Result<Verification, RobustError> {
        let n = data.len();
        if !self.params.detect_degeneracy || data.bearings().is_none() || n < 2 {
            return Ok(Verification::degenerate(n, iterations));
        }
        let rot = ransac(
            &RotationOnly,
            data,
            ransac_params,
            seed ^ DEGENERACY_SEED_SALT,
        )?;
        let Some(r) = rot.model else {
            return Ok(Verification::degenerate(n, iterations));
        };
        let count = rot.inliers.iter().filter(|&&x| x).count();
        if count < self.params.min_inliers
            || (count as f64) < self.params.degeneracy_fraction * n as f64
        {
            return Ok(Verification::degenerate(n, iterations));
        }
        let to_px = 1.0 / data.angular_resolution().unwrap_or(1.0);
        let (log10_nfa, log10_nfa_off_plane) = significances(
            data,
            (Space::Bearings, ModelKind::Rotation),
            true,
            &rot.residuals_sq,
            &rot.inliers,
            rot.threshold_sq.sqrt(),
            (RotationOnly::SAMPLE_SIZE, RotationOnly::MAX_MODELS),
            self.params.structure.then_some(seed ^ STRUCTURE_SEED_SALT),
        );
        Ok(Verification {
            model: Some(TwoViewModel {
                kind: ModelKind::Rotation,
                matrix: *r.matrix(),
                pose: None,
            }),
            inliers: rot.inliers,
            residuals: rot.residuals_sq.iter().map(|x| x.sqrt() * to_px).collect(),
            score: count as f64,
            iterations: iterations + rot.iterations,
            outcome: Outcome::PureRotation,
            log10_nfa,
            log10_nfa_off_plane,
            parallax: None,
        })
    }
}

impl<S: MinimalSolver + std::fmt::Debug> Verifier for RansacVerifier<S> {
    fn name(&self) -> &str {
        &self.name
    }

    fn space(&self) -> Space {
        self.solver.space()
    }

    fn min_correspondences(&self) -> usize {
        S::SAMPLE_SIZE
    }

    fn verify(&self, data: &Correspondences, seed: u64) -> topomap_traits::Result<Verification> {
        self.run(data, seed).map_err(Into::into)
    }

    fn verify_at_least(
        &self,
        data: &Correspondences,
        seed: u64,
        min_inliers: usize,
    ) -> topomap_traits::Result<Verification> {
        self.run_at_least(data, seed, min_inliers)
            .map_err(Into::into)
    }
}

/// Noise variance per image coordinate (pixels²) from the squared Sampson residuals `e_px` of an
/// epipolar model's inliers: their median over that of χ²₁ (0.455), at least `(threshold / 3)²`,
/// the noise the threshold is set for (3σ). An epipolar model fitted to a degenerate scene is
/// under-determined and fits part of the noise, so its residuals alone underestimate σ; real
/// images noisier than the threshold assumes raise it.
fn noise_sq(e_px: &[f64], threshold_px: f64) -> f64 {
    let floor = (threshold_px / 3.0).powi(2);
    if e_px.is_empty() {
        return floor;
    }
    let mut v: Vec<f64> = e_px.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return floor;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    (*m / CHI2_1_MEDIAN).max(floor)
}

/// Multiple of the noise's expected excess (`σ²` per point) that the parallax test allows. The
/// simpler models are fitted by least squares on algebraic errors (DLT homography, Kabsch
/// rotation), not by maximum likelihood, and an epipolar model fitted to a degenerate scene fits
/// part of its noise: on the conformance suite's planted degenerate scenes the excess runs to
/// 1.45 σ² per point. Parallax of one noise σ in each coordinate adds 1 per point; a forward motion
/// with parallax of 1–3 px at σ = 0.5 px adds 8–18.
const PARALLAX_NOISE_FACTOR: f64 = 2.0;

/// One-sided normal quantile of the parallax test (p = 0.001).
const PARALLAX_Z: f64 = 3.09;

/// Median of the χ² distribution with one degree of freedom.
const CHI2_1_MEDIAN: f64 = 0.4549;

/// Salt of the seed of the largest-plane search (its draws independent of RANSAC's).
const STRUCTURE_SEED_SALT: u64 = 0xD1B5_4A32_D192_ED03;

/// The model's significances, `(log10 NFA, log10 NFA off its largest structure)`, from squared
/// residuals `r2` (solver units) and inlier mask `inliers`, with one background
/// ([`Background::from_data`]) for both ([`crate::acontrario::log10_nfa`],
/// [`structure::log10_nfa_off_plane`]). The structure is the inliers' largest plane within the
/// inlier `threshold` (solver units; converted to radians for the bearing homography), or for a
/// pure `rotation` their densest cap ([`structure::largest_cap`]). `(space, kind)` and
/// `(sample size, models per sample)` are the solver's. Both `None` when the data has no region
/// for the background; the second also without bearings, without a `structure_seed` (the
/// structure test is off, [`VerifierParams::structure`]), or when the model has no significance
/// of its own to begin with (not finite: the test cannot do better).
#[allow(clippy::too_many_arguments)]
fn significances(
    data: &Correspondences,
    (space, kind): (Space, ModelKind),
    rotation: bool,
    r2: &[f64],
    inliers: &[bool],
    threshold: f64,
    (sample_size, models_per_sample): (usize, usize),
    structure_seed: Option<u64>,
) -> (Option<f64>, Option<f64>) {
    let Some(background) = Background::from_data(data, space, kind) else {
        return (None, None);
    };
    let r: Vec<f64> = r2.iter().map(|x| x.sqrt()).collect();
    let full = structure::log10_nfa_off_plane(
        &background,
        &r,
        inliers,
        &[],
        sample_size,
        models_per_sample,
    );
    let off = || {
        let seed = structure_seed?;
        if !full.is_finite() {
            return None;
        }
        data.bearings()?;
        let threshold_rad = match space {
            Space::Bearings => threshold,
            Space::Pixels => threshold * data.angular_resolution()?,
        };
        let indices: Vec<usize> = (0..inliers.len()).filter(|&i| inliers[i]).collect();
        let mut plane = if rotation {
            structure::largest_cap(data, &indices, structure::STRUCTURE_CAP_RAD)
        } else {
            structure::largest_plane(data, &indices, threshold_rad, seed)
        };
        // Each observation counts once off the structure.
        plane.extend(structure::repeated_observations(data));
        plane.sort_unstable();
        plane.dedup();
        Some(structure::log10_nfa_off_plane(
            &background,
            &r,
            inliers,
            &plane,
            sample_size,
            models_per_sample,
        ))
    };
    (Some(full), off())
}

fn build<S: MinimalSolver>(name: &str, solver: S, params: VerifierParams) -> RansacVerifier<S> {
    // The default parameters are valid by construction (checked in tests).
    RansacVerifier {
        name: name.into(),
        solver,
        params,
    }
}

/// Default parameters of the 8-point verifiers: RANSAC + Huber IRLS, as in the pruning and
/// hierarchical-map papers.
pub fn eight_point_params() -> VerifierParams {
    VerifierParams {
        huber: Some(HuberParams::default()),
        ..Default::default()
    }
}

/// 8-point fundamental matrix on pixels with Huber IRLS (pruning / hierarchical-map papers).
pub fn eight_point() -> RansacVerifier<EightPointF> {
    build("eight-point", EightPointF, eight_point_params())
}

/// 8-point essential matrix on bearings with Huber IRLS.
pub fn eight_point_essential() -> RansacVerifier<EightPointE> {
    build("eight-point-essential", EightPointE, eight_point_params())
}

/// Planar-motion 4-point essential matrix on bearings (navigation paper), points-in-front check.
pub fn planar() -> RansacVerifier<PlanarFourPoint> {
    build("planar", PlanarFourPoint, VerifierParams::default())
}

/// Default parameters of the homography verifier: a loose threshold, score = inlier count.
pub fn homography_params() -> VerifierParams {
    VerifierParams {
        ransac: RansacParams {
            threshold_px: HOMOGRAPHY_THRESHOLD_PX,
            ..Default::default()
        },
        score: ScoreKind::InlierCount,
        detect_degeneracy: false,
        ..Default::default()
    }
}

/// 4-point homography with a loose threshold (image-collections paper).
pub fn homography() -> RansacVerifier<Homography4> {
    build("homography", Homography4, homography_params())
}

/// 5-point essential matrix on bearings with local optimization (image-collections paper).
pub fn five_point() -> RansacVerifier<FivePoint> {
    build("five-point", FivePoint, VerifierParams::default())
}

/// [`verifier_by_name`], with the structure test ([`VerifierParams::structure`]) on or off.
///
/// ```
/// let v = topomap_robust::verifier_by_name_with("planar", false).unwrap();
/// assert_eq!(v.name(), "planar");
/// ```
pub fn verifier_by_name_with(
    name: &str,
    structure: bool,
) -> Result<Box<dyn Verifier>, RobustError> {
    fn with<S: MinimalSolver + 'static>(
        mut v: RansacVerifier<S>,
        structure: bool,
    ) -> Box<dyn Verifier>
    where
        RansacVerifier<S>: Verifier,
    {
        v.params.structure = structure;
        Box::new(v)
    }
    Ok(match name {
        "eight-point" => with(eight_point(), structure),
        "eight-point-essential" => with(eight_point_essential(), structure),
        "planar" => with(planar(), structure),
        "homography" => with(homography(), structure),
        "five-point" => with(five_point(), structure),
        other => return Err(RobustError::UnknownVerifier(other.into())),
    })
}

/// A verifier by its registry name (see [`VERIFIER_NAMES`]).
///
/// ```
/// let v = topomap_robust::verifier_by_name("five-point").unwrap();
/// assert_eq!(v.name(), "five-point");
/// assert!(topomap_robust::verifier_by_name("seven-point").is_err());
/// ```
pub fn verifier_by_name(name: &str) -> Result<Box<dyn Verifier>, RobustError> {
    verifier_by_name_with(name, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planar motion of a panoramic camera (bearings, 1.5 px at 0.006 rad / px): the support is
    /// one poster (a plane), or the poster and points on three other walls. Both verify, with a
    /// significance of their own; off the largest plane only the room's support is significant.
    #[test]
    fn one_poster_is_no_support_off_its_plane_a_room_is() {
        use nalgebra::{Rotation3, Vector3};
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.4);
        let t = Vector3::new(0.9, 0.0, 0.4);
        let noise = 0.0015;
        let jitter = |v: Vector3<f64>, rng: &mut rand_chacha::ChaCha8Rng| {
            (v + Vector3::new(
                rng.random_range(-noise..noise),
                rng.random_range(-noise..noise),
                rng.random_range(-noise..noise),
            ))
            .normalize()
        };
        let poster = |rng: &mut rand_chacha::ChaCha8Rng| {
            // The wall z = 3, a poster of 0.8 m × 0.6 m.
            Vector3::new(
                rng.random_range(-0.4..0.4),
                rng.random_range(-0.3..0.3),
                3.0,
            )
        };
        let wall = |rng: &mut rand_chacha::ChaCha8Rng| match rng.random_range(0..3) {
            0 => Vector3::new(
                -2.5,
                rng.random_range(-1.0..1.0),
                rng.random_range(-2.0..2.5),
            ),
            1 => Vector3::new(
                2.5,
                rng.random_range(-1.0..1.0),
                rng.random_range(-2.0..2.5),
            ),
            _ => Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-1.0..1.0),
                -2.5,
            ),
        };
        for room in [false, true] {
            let mut x: Vec<Vector3<f64>> = (0..30).map(|_| poster(&mut rng)).collect();
            if room {
                x.extend((0..30).map(|_| wall(&mut rng)));
            }
            let mut a: Vec<Vector3<f64>> = Vec::new();
            let mut b: Vec<Vector3<f64>> = Vec::new();
            for p in &x {
                a.push(jitter(p.normalize(), &mut rng));
                b.push(jitter((r * p + t).normalize(), &mut rng));
            }
            // As many random matches again.
            for _ in 0..x.len() {
                let ra = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-1.0..1.0),
                );
                let rb = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-1.0..1.0),
                );
                a.push(ra.normalize());
                b.push(rb.normalize());
            }
            let data = Correspondences::from_bearings(a, b, 0.006).unwrap();
            let out = planar().verify(&data, 5).unwrap();
            assert!(
                out.n_inliers() >= x.len() - 2,
                "room {room}: {}",
                out.n_inliers()
            );
            let full = out.log10_nfa.unwrap();
            let off = out.log10_nfa_off_plane.unwrap();
            assert!(full < -5.0, "room {room}: log10 NFA {full}");
            if room {
                assert!(
                    off < -5.0,
                    "the room's other walls: off-plane log10 NFA {off}"
                );
            } else {
                assert!(off > 0.0, "one poster: off-plane log10 NFA {off}");
            }
        }
    }

    /// The structure test counts each observation once: four points off a wall, each matched
    /// five times (one keypoint, several orientations), are four observations, too few to be
    /// significant off the wall; twenty distinct points are significant.
    #[test]
    fn repeated_observations_are_one_observation_off_the_structure() {
        use nalgebra::{Rotation3, Vector3};
        let r = Rotation3::from_euler_angles(0.02, 0.3, -0.01);
        let t = Vector3::new(0.8, 0.1, 0.3);
        let point = |i: usize, on: bool| {
            let (u, v) = (
                (i as f64 * 0.731).sin() * 2.0,
                (i as f64 * 1.37).cos() * 1.5,
            );
            let z = if on {
                4.0
            } else {
                2.0 + (i as f64 * 0.53).sin().abs() * 5.0
            };
            Vector3::new(u, v, z)
        };
        let support = |off: usize, copies: usize| {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for i in 0..80 {
                let x = point(i, true);
                a.push(x.normalize());
                b.push((r * x + t).normalize());
            }
            for i in 0..off {
                let x = point(100 + i, false);
                for _ in 0..copies {
                    a.push(x.normalize());
                    b.push((r * x + t).normalize());
                }
            }
            Correspondences::from_bearings(a, b, 1.0 / 500.0).unwrap()
        };
        let repeated = support(4, 5);
        assert_eq!(
            structure::repeated_observations(&repeated),
            (80..100).filter(|i| (i - 80) % 5 != 0).collect::<Vec<_>>()
        );
        let out = five_point().verify(&repeated, 5).unwrap();
        assert_eq!(out.n_inliers(), 100);
        assert!(out.log10_nfa.is_some_and(|x| x < -10.0), "{out:?}");
        let off = out.log10_nfa_off_plane.unwrap();
        assert!(
            off >= 0.0,
            "four observations off the wall: log10 NFA {off}"
        );
        let distinct = five_point().verify(&support(20, 1), 5).unwrap();
        let off = distinct.log10_nfa_off_plane.unwrap();
        assert!(off < -5.0, "twenty points off the wall: log10 NFA {off}");
    }

    /// The parallax of a verified support is the planted one: the median angle between `R a`
    /// and `b` over the true correspondences, in pixels of the angular resolution. Near points
    /// give tens of pixels, far ones a few.
    #[test]
    fn the_parallax_of_a_support_is_its_median_angle_once_the_rotation_is_taken_out() {
        use nalgebra::{Rotation3, Vector3};
        use rand::{Rng, SeedableRng};
        let resolution = 0.006;
        for (near, far) in [(1.5, 4.0), (25.0, 50.0)] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
            let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.4);
            let t = Vector3::new(0.3, 0.0, -0.9);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let mut planted: Vec<f64> = Vec::new();
            for i in 0..300 {
                let dir = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-1.0..1.0),
                )
                .normalize();
                let x: Vector3<f64> = dir * rng.random_range(near..far);
                let xb = r * x + t;
                let (ua, ub) = (x.normalize(), xb.normalize());
                if i % 10 == 0 {
                    // Outliers.
                    a.push(ua);
                    b.push(Vector3::new(ub.z, ub.x, -ub.y));
                } else {
                    planted.push(topomap_traits::angle_between(&(r * ua), &ub) / resolution);
                    a.push(ua);
                    b.push(ub);
                }
            }
            planted.sort_by(f64::total_cmp);
            let want = planted[planted.len() / 2];
            let data = Correspondences::from_bearings(a, b, resolution).unwrap();
            let verifiers: [Box<dyn Verifier>; 2] = [Box::new(planar()), Box::new(five_point())];
            for v in &verifiers {
                let out = v.verify(&data, 3).unwrap();
                assert_eq!(
                    out.outcome,
                    Outcome::Verified,
                    "{} at {near}–{far} m",
                    v.name()
                );
                let got = out.parallax.expect("a verified pose has a parallax");
                assert!(
                    (got - want).abs() <= 0.05 * want,
                    "{} at {near}–{far} m: parallax {got:.2} px, planted {want:.2} px",
                    v.name()
                );
            }
            if near < 2.0 {
                assert!(want > 20.0, "near points: {want:.1} px");
            } else {
                assert!(want < 10.0, "far points: {want:.1} px");
            }
        }
    }

    #[test]
    fn an_exact_pure_rotation_is_named_with_its_rotation_not_degenerate() {
        use nalgebra::{Rotation3, Vector3};
        use rand::{Rng, SeedableRng};
        // Noise-free bearings rotated about the vertical axis (a panorama turned on the spot; at
        // exactly π the rendered image is a column shift, so the matches are exact): every
        // translation satisfies the epipolar constraint and the minimal systems lose rank.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let a: Vec<Vector3<f64>> = (0..200)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.4..0.4),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect();
        for angle in [std::f64::consts::PI, 1.0, -0.3] {
            let r = Rotation3::from_axis_angle(&Vector3::y_axis(), angle);
            let mut b: Vec<Vector3<f64>> = a.iter().map(|x| r * x).collect();
            // 10 % outliers.
            for x in b.iter_mut().step_by(10) {
                *x = Vector3::new(x.z, -x.y, x.x + 0.5);
            }
            let data = Correspondences::from_bearings(a.clone(), b, 0.006).unwrap();
            let verifiers: [Box<dyn Verifier>; 2] = [Box::new(planar()), Box::new(five_point())];
            for v in &verifiers {
                let out = v.verify(&data, 7).unwrap();
                assert_eq!(
                    out.outcome,
                    Outcome::PureRotation,
                    "{} at {angle}",
                    v.name()
                );
                let model = out.model.as_ref().unwrap();
                if model.kind == ModelKind::Rotation {
                    let err = (model.matrix - r.matrix()).norm(); // (angle_to is NaN near identity)
                    assert!(err < 1e-9, "{} at {angle}: rotation off by {err}", v.name());
                    assert!(model.pose.is_none());
                    assert!(out.parallax.is_none(), "no pose, no parallax");
                    assert_eq!(out.n_inliers(), 180, "{} at {angle}", v.name());
                }
            }
        }
    }

    /// A car's forward motion: pinhole 1226 × 370, f = 700 px, 0.2–1 m forward between frames,
    /// (the degeneracy test alone named 0.2 and 0.3 m pure rotations here),
    /// points ahead, four fifths of them 30–240 m away and a fifth 6–30 m, 0.5 px noise, 30 % outliers. Far points
    /// barely move, so a rotation or a homography explains most of the inliers within twice the
    /// threshold; the near ones show the parallax, and the pose is determined.
    #[test]
    fn a_forward_motion_with_small_baseline_is_verified_not_degenerate() {
        use nalgebra::{Point2, Rotation3, Vector3};
        use rand::{Rng, SeedableRng};
        use topomap_geometry::camera::{Pinhole, PinholeParams};
        let (f, cx, cy) = (700.0, 613.0, 185.0);
        let camera = Pinhole::new(PinholeParams {
            width: 1226,
            height: 370,
            fx: f,
            fy: f,
            cx,
            cy,
            ..Default::default()
        })
        .unwrap();
        let project = |x: &Vector3<f64>| Point2::new(f * x.x / x.z + cx, f * x.y / x.z + cy);
        let v = five_point();
        let mut wrong = Vec::new();
        for (trial, baseline) in [0.2, 0.3, 0.5, 1.0].into_iter().enumerate() {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(40 + trial as u64);
            // 0.5 px Gaussian noise (Box–Muller).
            let gauss = move |rng: &mut rand_chacha::ChaCha8Rng| {
                let (u, w): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
                0.5 * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * w).cos()
            };
            let r = Rotation3::from_euler_angles(0.0, 0.003, 0.0);
            let t = Vector3::new(0.0, 0.0, -baseline); // x_b = R x_a + t: moving forward
            let (mut pa, mut pb) = (Vec::new(), Vec::new());
            while pa.len() < 400 {
                // Mostly far points (buildings, trees ahead), a fifth near ones (parked cars, kerb).
                let z: f64 = if rng.random_bool(0.2) {
                    6.0 * (5.0f64).powf(rng.random_range(0.0..1.0))
                } else {
                    30.0 * (8.0f64).powf(rng.random_range(0.0..1.0))
                };
                let x = Vector3::new(
                    rng.random_range(-0.85..0.85) * z,
                    rng.random_range(-0.25..0.25) * z,
                    z,
                );
                let xb = r * x + t;
                if xb.z < 1.0 {
                    continue;
                }
                let (a, b) = (project(&x), project(&xb));
                if b.x < 0.0 || b.x > 1226.0 || b.y < 0.0 || b.y > 370.0 {
                    continue;
                }
                let jitter = |p: Point2<f64>, rng: &mut rand_chacha::ChaCha8Rng| {
                    Point2::new(p.x + gauss(rng), p.y + gauss(rng))
                };
                pa.push(jitter(a, &mut rng));
                if pa.len() % 10 < 3 {
                    pb.push(Point2::new(
                        rng.random_range(0.0..1226.0),
                        rng.random_range(0.0..370.0),
                    ));
                } else {
                    pb.push(jitter(b, &mut rng));
                }
            }
            let data = Correspondences::from_cameras(&camera, &camera, pa, pb).unwrap();
            let out = v.verify(&data, 5).unwrap();
            let dir = out.model.as_ref().and_then(|m| m.pose).map(|p| {
                p.translation
                    .angle(&Vector3::new(0.0, 0.0, -1.0))
                    .to_degrees()
            });
            // From 0.3 m on the near points' parallax is beyond the noise: Verified, and the
            // direction right. At 0.2 m it is not (the essential matrix's direction is off by
            // tens of degrees): a degeneracy may be named, but never a wrong verified pose.
            let verified = out.outcome == Outcome::Verified;
            if (verified && dir.is_none_or(|d| d > 5.0)) || (!verified && baseline >= 0.3) {
                wrong.push((baseline, out.outcome, dir));
            }
        }
        assert!(wrong.is_empty(), "forward motions misnamed: {wrong:?}");
    }

    #[test]
    fn at_least_finds_models_with_enough_inliers_and_cuts_hopeless_searches_short() {
        use topomap_conformance::scene::{SceneKind, SceneParams, generate};
        let v = five_point();
        // 40 % outliers of 200: a model with 120 inliers exists; asking for 60 finds it.
        let s = generate(&SceneParams::new(SceneKind::General, 200, 0.4, 0.5), 3);
        let full = v.run(&s.correspondences, 1).expect("verify");
        let short = v.run_at_least(&s.correspondences, 1, 60).expect("verify");
        assert_eq!(short.outcome, Outcome::Verified);
        assert!(short.n_inliers() + 3 >= full.n_inliers());
        assert!(short.iterations <= full.iterations.max(1) * 2);
        // 95 % outliers: no model with 100 inliers; the search stops after the cap for ratio
        // 100/200 (twice the adaptive count) instead of running to the iteration limit.
        let s = generate(&SceneParams::new(SceneKind::General, 200, 0.95, 0.5), 4);
        let full = v.run(&s.correspondences, 1).expect("verify");
        let short = v.run_at_least(&s.correspondences, 1, 100).expect("verify");
        let cap = 2 * adaptive_iterations(0.999, 0.5, 5, 10_000);
        assert!(
            full.iterations > cap,
            "full search {} iterations",
            full.iterations
        );
        assert!(short.iterations <= cap, "{} > {cap}", short.iterations);
        // 0 is the plain verification.
        assert_eq!(v.run_at_least(&s.correspondences, 1, 0).expect("v"), full);
    }

    #[test]
    fn public_types_are_send_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<RansacVerifier<FivePoint>>();
        assert_send_sync::<RansacVerifier<PlanarFourPoint>>();
        assert_send_sync::<RansacVerifier<EightPointF>>();
        assert_send_sync::<RansacVerifier<Homography4>>();
        assert_send_sync::<VerifierParams>();
        assert_send_sync::<RobustError>();
        assert_send_sync::<topomap_geometry::camera::AnyCamera>();
        assert_send_sync::<topomap_geometry::GeometryError>();
    }

    #[test]
    fn default_parameters_are_valid() {
        assert!(VerifierParams::default().check().is_ok());
        assert!(eight_point_params().check().is_ok());
        assert!(homography_params().check().is_ok());
    }

    #[test]
    fn homography_score_is_inlier_count() {
        use nalgebra::Point2;
        let a: Vec<Point2<f64>> = (0..30)
            .map(|i| Point2::new((i * 37 % 101) as f64 * 5.0, (i * 53 % 97) as f64 * 4.0))
            .collect();
        let b: Vec<Point2<f64>> = a
            .iter()
            .map(|p| Point2::new(p.x + 3.0, p.y - 2.0))
            .collect();
        let data = Correspondences::from_pixels(a, b).unwrap();
        let v = homography().run(&data, 5).unwrap();
        assert_eq!(v.score, v.n_inliers() as f64);
        assert_eq!(v.n_inliers(), 30);
    }

    #[test]
    fn registry_knows_every_name() {
        for name in VERIFIER_NAMES {
            assert_eq!(verifier_by_name(name).unwrap().name(), name);
        }
        let err = verifier_by_name("seven-point").unwrap_err();
        assert_eq!(
            topomap_traits::HasErrorKind::kind(&err),
            topomap_traits::ErrorKind::InvalidParameter
        );
    }
}
