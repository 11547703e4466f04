//! Seeded RANSAC with MSAC scoring, adaptive iteration count, early bail-out and local optimization.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Correspondences, MinimalSolver, Space};

use crate::RobustError;

/// Default confidence of finding an all-inlier sample.
pub const DEFAULT_CONFIDENCE: f64 = 0.999;
/// Default cap on the number of RANSAC iterations.
pub const DEFAULT_MAX_ITERATIONS: usize = 10_000;
/// Default number of local-optimization refits per new best model.
pub const DEFAULT_LO_STEPS: usize = 4;
/// Score difference (per correspondence) below which a local-optimization refit counts as a tie.
const LO_SCORE_TIE: f64 = 1e-12;
/// Default cap on the inliers a local optimization inside the loop refits on.
pub const DEFAULT_LO_MAX_POINTS: usize = 400;

/// Parameters of [`ransac`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Inlier threshold in pixels. Solvers on bearings convert it to radians with the
    /// correspondences' angular resolution.
    pub threshold_px: f64,
    /// Probability of having drawn at least one all-inlier sample when stopping (adaptive stop).
    pub confidence: f64,
    /// Hard cap on iterations (samples drawn).
    pub max_iterations: usize,
    /// Iterations always run, even when the adaptive criterion would stop earlier.
    pub min_iterations: usize,
    /// Local optimization: non-minimal refits on the inliers each time a new best model is found
    /// (0 = plain MSAC).
    pub lo_steps: usize,
    /// Inside the sampling loop a local optimization refits on at most this many inliers (an
    /// evenly spaced subset, as LO-RANSAC's inner samples); when it did, one final local
    /// optimization on all inliers follows the loop. 0 = always all inliers.
    pub lo_max_points: usize,
    /// Wald's sequential probability ratio test (Matas & Chum): stop evaluating a hypothesis as
    /// soon as its run of outliers makes it unlikely to be good. Much faster at high outlier rates;
    /// it rejects a good hypothesis with a small probability, which the stopping rule accounts for.
    pub sprt: bool,
    /// The fewest inliers of a model the caller accepts (the verifiers set their
    /// `min_inliers`). Wald's SPRT takes `least_inliers / n` (at most 0.1) as the inlier ratio of
    /// a good model until a better model is found: a test that assumed a higher one rejects
    /// every model of a weaker true link — a 360° pair whose 40 inliers are 2 % of its 2000
    /// matches — as bad. Default [`SPRT_LEAST_INLIERS`].
    pub least_inliers: usize,
}

/// Default [`RansacParams::least_inliers`]: the papers' edge rule, at least 9 inliers.
pub const SPRT_LEAST_INLIERS: usize = 9;

impl Default for RansacParams {
    fn default() -> Self {
        RansacParams {
            threshold_px: 1.5,
            confidence: DEFAULT_CONFIDENCE,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            min_iterations: 0,
            lo_steps: DEFAULT_LO_STEPS,
            lo_max_points: DEFAULT_LO_MAX_POINTS,
            sprt: true,
            least_inliers: SPRT_LEAST_INLIERS,
        }
    }
}

impl RansacParams {
    /// Rejects nonsense: non-positive or non-finite threshold, confidence outside (0, 1), zero
    /// iterations.
    pub fn check(&self) -> Result<(), RobustError> {
        if !(self.threshold_px.is_finite() && self.threshold_px > 0.0) {
            return Err(RobustError::InvalidParameter(format!(
                "threshold must be positive and finite, got {}",
                self.threshold_px
            )));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(RobustError::InvalidParameter(format!(
                "confidence must be in (0, 1), got {}",
                self.confidence
            )));
        }
        if self.max_iterations == 0 {
            return Err(RobustError::InvalidParameter(
                "max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// The result of [`ransac`].
#[derive(Debug, Clone)]
pub struct RansacOutput<M> {
    /// The best model, `None` when no sample gave a valid model.
    pub model: Option<M>,
    /// Inlier mask under the best model (`r² < t²`).
    pub inliers: Vec<bool>,
    /// Squared residuals in solver units under the best model (empty without a model).
    pub residuals_sq: Vec<f64>,
    /// MSAC score `Σ max(0, 1 − r²/t²)` (in `[0, n]`, higher is better).
    pub score: f64,
    /// Samples drawn.
    pub iterations: usize,
    /// Hypotheses that passed the sample and model checks.
    pub hypotheses: usize,
    /// The squared threshold in solver units that was used.
    pub threshold_sq: f64,
}

/// The inlier threshold of `solver` in its own units (pixels or radians).
pub fn threshold_in_solver_units<S: MinimalSolver>(
    solver: &S,
    data: &Correspondences,
    threshold_px: f64,
) -> Result<f64, RobustError> {
    match solver.space() {
        Space::Pixels => Ok(threshold_px),
        Space::Bearings => data
            .angular_resolution()
            .map(|r| threshold_px * r)
            .ok_or_else(|| RobustError::MissingResolution("the solver".into())),
    }
}

/// Checks that `data` can be given to `solver`: enough correspondences, the right space, finite.
pub fn check_data<S: MinimalSolver>(
    solver: &S,
    data: &Correspondences,
    what: &str,
) -> Result<(), RobustError> {
    let space = solver.space();
    let space_name = match space {
        Space::Pixels => "pixel",
        Space::Bearings => "bearing",
    };
    if !data.has(space) || (data.is_empty() && S::SAMPLE_SIZE > 0 && !data.has(space)) {
        return Err(RobustError::MissingSpace {
            what: what.into(),
            space: space_name,
        });
    }
    if data.len() < S::SAMPLE_SIZE {
        return Err(RobustError::TooFew {
            what: what.into(),
            got: data.len(),
            need: S::SAMPLE_SIZE,
        });
    }
    if let Some(index) = data.first_non_finite(space) {
        return Err(RobustError::NonFinite {
            index,
            space: space_name,
        });
    }
    Ok(())
}

/// Cost of solving one sample, in residual evaluations (Matas & Chum's `t_M`).
const SPRT_MODEL_COST: f64 = 200.0;
/// The highest initial inlier ratio the SPRT assumes (the initial ratio is the caller's least
/// interesting one, [`RansacParams::least_inliers`] / n, up to this).
const SPRT_EPSILON0: f64 = 0.1;
/// Initial probability that a point is consistent with a bad model.
const SPRT_DELTA0: f64 = 0.05;
/// Mixed into the seed of the SPRT's order of evaluation.
const SPRT_ORDER_SEED: u64 = 0x7370_7274_6f72_6472;

/// State of Wald's sequential probability ratio test inside RANSAC (Matas & Chum, "Randomized
/// RANSAC with sequential probability ratio test", ICCV 2005).
#[derive(Debug, Clone)]
struct Sprt {
    /// Probability that a point is an inlier of a good model (the best model's inlier ratio).
    epsilon: f64,
    /// Probability that a point is consistent with a bad model (estimated from rejected models).
    delta: f64,
    /// Decision threshold on the likelihood ratio.
    a: f64,
    /// Likelihood-ratio factors for an inlier and an outlier.
    up_inlier: f64,
    up_outlier: f64,
    /// Running estimate of δ: consistent points and tested points of rejected models.
    rejected_consistent: f64,
    rejected_tested: f64,
    models_per_sample: f64,
}

impl Sprt {
    /// A test assuming good models have inlier ratio `epsilon0` (clamped to [1e-3, 0.1]) until
    /// a better model is found, and bad ones `min(0.05, ε/2)` until rejections tell.
    fn new(models_per_sample: f64, epsilon0: f64) -> Self {
        let epsilon = epsilon0.clamp(1e-3, SPRT_EPSILON0);
        let mut s = Sprt {
            epsilon,
            delta: SPRT_DELTA0.min(0.5 * epsilon),
            a: 0.0,
            up_inlier: 0.0,
            up_outlier: 0.0,
            rejected_consistent: 0.0,
            rejected_tested: 0.0,
            models_per_sample,
        };
        s.update();
        s
    }

    /// Recomputes the threshold `A` (the fixed point of `A = t_M·C/m_S + 1 + ln A`) and the factors.
    fn update(&mut self) {
        let (e, d) = (self.epsilon, self.delta);
        let c = (1.0 - d) * ((1.0 - d) / (1.0 - e)).ln() + d * (d / e).ln();
        let k = SPRT_MODEL_COST * c / self.models_per_sample.max(1.0);
        let mut a = k + 1.0;
        for _ in 0..10 {
            a = k + 1.0 + a.ln();
        }
        self.a = a.max(1.0 + 1e-9);
        self.up_inlier = d / e;
        self.up_outlier = (1.0 - d) / (1.0 - e);
    }

    /// Probability that a good model survives the test.
    fn acceptance(&self) -> f64 {
        1.0 - 1.0 / self.a
    }

    fn set_epsilon(&mut self, epsilon: f64) {
        // Keep δ < ε so that the test stays meaningful.
        let e = epsilon.clamp(1e-3, 1.0 - 1e-3);
        if e > self.epsilon {
            self.epsilon = e;
            self.delta = self.delta.min(0.5 * e);
            self.update();
        }
    }

    fn record_rejection(&mut self, consistent: usize, tested: usize) {
        self.rejected_consistent += consistent as f64;
        self.rejected_tested += tested as f64;
        if self.rejected_tested >= 50.0 {
            let d =
                (self.rejected_consistent / self.rejected_tested).clamp(1e-3, 0.5 * self.epsilon);
            if (d - self.delta).abs() > 0.05 * self.delta {
                self.delta = d;
                self.update();
            }
        }
    }
}

/// MSAC score of `model`, or `None` as soon as it cannot beat `best` (early bail-out) or the SPRT
/// rejects it.
///
/// With the SPRT, points are evaluated in a random order (`order`, from `start` on, cyclically):
/// the test assumes the points it has seen are a random sample of all of them. In the input's
/// order a good model would be rejected whenever its first points are outliers — and a matcher's
/// outliers come in runs (its matches are ordered by keypoint, and keypoints by scale and place).
fn score_bounded<S: MinimalSolver>(
    solver: &S,
    model: &S::Model,
    data: &Correspondences,
    t2: f64,
    best: f64,
    mut sprt: Option<(&mut Sprt, &[usize], usize)>,
) -> Option<f64> {
    let n = data.len();
    let inv = 1.0 / t2;
    let mut score = 0.0;
    let mut lambda = 1.0;
    let mut consistent = 0usize;
    for j in 0..n {
        let i = match &sprt {
            Some((_, order, start)) => order[(start + j) % n],
            None => j,
        };
        let r2 = solver.residual(model, data, i);
        let inlier = r2 < t2;
        if inlier {
            score += 1.0 - r2 * inv;
            consistent += 1;
        }
        if let Some((t, _, _)) = sprt.as_mut() {
            lambda *= if inlier { t.up_inlier } else { t.up_outlier };
            if lambda > t.a {
                t.record_rejection(consistent, j + 1);
                return None;
            }
        }
        // Even if every remaining point were a perfect inlier the model would lose.
        if score + ((n - j - 1) as f64) <= best {
            return None;
        }
    }
    Some(score)
}

/// MSAC score and residuals of `model` over all points.
pub fn score_all<S: MinimalSolver>(
    solver: &S,
    model: &S::Model,
    data: &Correspondences,
    t2: f64,
    residuals: &mut [f64],
) -> f64 {
    solver.residuals(model, data, residuals);
    msac_of_residuals(residuals, t2)
}

/// MSAC score `Σ max(0, 1 − r²/t²)` of squared residuals already computed.
pub fn msac_of_residuals(residuals_sq: &[f64], t2: f64) -> f64 {
    let inv = 1.0 / t2;
    residuals_sq
        .iter()
        .filter(|&&r2| r2 < t2)
        .map(|&r2| 1.0 - r2 * inv)
        .sum()
}

/// Number of iterations after which an all-inlier sample of size `k` has been drawn with probability
/// `confidence`, at inlier ratio `w`.
pub fn adaptive_iterations(confidence: f64, w: f64, k: usize, max: usize) -> usize {
    if w >= 1.0 {
        return 1;
    }
    if w <= 0.0 {
        return max;
    }
    let p_good = w.powi(k as i32);
    if p_good <= f64::MIN_POSITIVE {
        return max;
    }
    let denom = (-p_good).ln_1p();
    if denom >= 0.0 {
        return max;
    }
    let it = ((1.0 - confidence).ln() / denom).ceil();
    if it.is_finite() && it < max as f64 {
        (it as usize).max(1)
    } else {
        max
    }
}

/// Local optimization: repeated non-minimal refits on the inliers while the score improves.
/// Returns the improved model and score when one is better than `score`.
/// How a local optimization runs: squared threshold, refit steps, and the cap on refit points
/// (0 = all inliers).
#[derive(Debug, Clone, Copy)]
struct LoConfig {
    t2: f64,
    steps: usize,
    max_points: usize,
}

fn local_optimize<S: MinimalSolver>(
    solver: &S,
    model: &S::Model,
    score: f64,
    data: &Correspondences,
    lo: LoConfig,
    scratch: &mut [f64],
) -> Option<(S::Model, f64)> {
    let LoConfig {
        t2,
        steps,
        max_points,
    } = lo;
    let mut current: Option<(S::Model, f64)> = None;
    let mut best_score = score;
    let mut refits = Vec::new();
    solver.residuals(model, data, scratch);
    for _ in 0..steps {
        let mut indices: Vec<usize> = (0..data.len()).filter(|&i| scratch[i] < t2).collect();
        if indices.len() <= S::SAMPLE_SIZE {
            break;
        }
        if max_points > S::SAMPLE_SIZE && indices.len() > max_points {
            // An evenly spaced subset: deterministic, and spread over the data order.
            let m = indices.len();
            indices = (0..max_points)
                .map(|j| indices[j * m / max_points])
                .collect();
        }
        refits.clear();
        let start = current.as_ref().map_or(model, |(m, _)| m);
        solver.refit(data, &indices, None, start, &mut refits);
        let mut improved = false;
        let mut accepted = false;
        for m in refits.drain(..) {
            let s = score_all(solver, &m, data, t2, scratch);
            // A refit that scores as well (within rounding of the score sum) is kept: it is the
            // least-squares fit of the inliers, more accurate than a minimal-sample model whose
            // residuals are already far below the threshold (noise-free data).
            let tie = LO_SCORE_TIE * (data.len() as f64).max(1.0);
            if s > best_score + tie || (!accepted && s >= best_score - tie) {
                improved |= s > best_score + tie;
                accepted = true;
                best_score = best_score.max(s);
                current = Some((m, s));
            }
        }
        if !improved {
            break;
        }
        // Residuals of the current best for the next round.
        if let Some((m, _)) = &current {
            solver.residuals(m, data, scratch);
        }
    }
    current
}

/// Draws `sample.len()` distinct entries of `pool` uniformly (a partial Fisher–Yates shuffle of
/// `pool`, O(k)), writing them to `sample`. `pool` must be at least as long as `sample`.
pub(crate) fn draw_sample(rng: &mut ChaCha8Rng, pool: &mut [usize], sample: &mut [usize]) {
    let n = pool.len();
    for j in 0..sample.len() {
        let r = rng.random_range(j..n);
        pool.swap(j, r);
        sample[j] = pool[j];
    }
}

/// Seeded RANSAC (Fischler–Bolles) with MSAC scoring (Torr–Zisserman), the adaptive stopping rule,
/// early bail-out of losing hypotheses, and LO-RANSAC style local optimization (Chum et al.).
///
/// Samples are drawn uniformly without replacement from a ChaCha8 stream seeded by `seed`, so the
/// same data and seed always give the same output. Errors: too few correspondences, missing space,
/// non-finite data, invalid parameters.
///
/// Cost: O(iterations · (solve + n)) time with early bail-out, O(n) memory.
pub fn ransac<S: MinimalSolver>(
    solver: &S,
    data: &Correspondences,
    params: &RansacParams,
    seed: u64,
) -> Result<RansacOutput<S::Model>, RobustError> {
    params.check()?;
    check_data(solver, data, "RANSAC")?;
    let n = data.len();
    let k = S::SAMPLE_SIZE;
    let t = threshold_in_solver_units(solver, data, params.threshold_px)?;
    let t2 = t * t;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pool: Vec<usize> = (0..n).collect();
    let mut sample = vec![0usize; k];
    let mut models: Vec<S::Model> = Vec::with_capacity(S::MAX_MODELS);
    let mut scratch = vec![0.0; n];
    let mut best: Option<S::Model> = None;
    let mut best_score = f64::NEG_INFINITY;
    let mut needed = params.max_iterations;
    let mut iterations = 0;
    let mut hypotheses = 0;
    let mut sprt = params
        .sprt
        .then(|| Sprt::new(S::MAX_MODELS as f64, params.least_inliers as f64 / n as f64));
    // The SPRT's random order of evaluation: a permutation and a start per hypothesis, from a
    // stream of their own (the samples drawn do not change).
    let mut order_rng = ChaCha8Rng::seed_from_u64(seed ^ SPRT_ORDER_SEED);
    let mut order: Vec<usize> = (0..n).collect();
    if sprt.is_some() {
        for i in (1..n).rev() {
            order.swap(i, order_rng.random_range(0..=i));
        }
    }

    while iterations < params.max_iterations
        && (iterations < needed || iterations < params.min_iterations)
    {
        iterations += 1;
        draw_sample(&mut rng, &mut pool, &mut sample);
        if !solver.sample_ok(data, &sample) {
            continue;
        }
        models.clear();
        solver.solve(data, &sample, &mut models);
        for m in models.drain(..) {
            if !solver.model_ok(&m, data, &sample) {
                continue;
            }
            hypotheses += 1;
            let bound = best_score.max(0.0);
            let test = sprt
                .as_mut()
                .map(|t| (t, &order[..], order_rng.random_range(0..n)));
            let Some(score) = score_bounded(solver, &m, data, t2, bound, test) else {
                continue;
            };
            if score <= best_score {
                continue;
            }
            let lo = LoConfig {
                t2,
                steps: params.lo_steps,
                max_points: params.lo_max_points,
            };
            let (m, score) = match local_optimize(solver, &m, score, data, lo, &mut scratch) {
                Some(better) => better,
                None => (m, score),
            };
            best_score = score;
            solver.residuals(&m, data, &mut scratch);
            let n_in = scratch.iter().filter(|&&r2| r2 < t2).count();
            let w = n_in as f64 / n as f64;
            // With the SPRT a good sample is accepted with probability 1 − 1/A: the stopping rule
            // uses the probability of drawing *and keeping* an all-inlier sample.
            let keep = match sprt.as_mut() {
                Some(t) => {
                    t.set_epsilon(w);
                    t.acceptance()
                }
                None => 1.0,
            };
            needed = adaptive_iterations(
                params.confidence,
                w * keep.powf(1.0 / k as f64),
                k,
                params.max_iterations,
            );
            best = Some(m);
        }
    }

    // Final local optimization on all inliers of the best model, when the loop's used subsets.
    let n_best_inliers = match &best {
        Some(m) => {
            solver.residuals(m, data, &mut scratch);
            scratch.iter().filter(|&&r2| r2 < t2).count()
        }
        None => 0,
    };
    // `scratch` holds the best model's residuals unless the final local optimization replaces it.
    let mut scratch_is_current = true;
    if params.lo_steps > 0
        && params.lo_max_points > 0
        && n_best_inliers > params.lo_max_points
        && let Some(m) = best.take()
    {
        scratch_is_current = false;
        let full = LoConfig {
            t2,
            steps: params.lo_steps,
            max_points: 0,
        };
        best = Some(
            match local_optimize(solver, &m, best_score, data, full, &mut scratch) {
                Some((better, _)) => better,
                None => m,
            },
        );
    }
    let Some(model) = best else {
        return Ok(RansacOutput {
            model: None,
            inliers: vec![false; n],
            residuals_sq: Vec::new(),
            score: 0.0,
            iterations,
            hypotheses,
            threshold_sq: t2,
        });
    };
    let score = if scratch_is_current {
        msac_of_residuals(&scratch, t2)
    } else {
        score_all(solver, &model, data, t2, &mut scratch)
    };
    let inliers = scratch.iter().map(|&r2| r2 < t2).collect();
    Ok(RansacOutput {
        model: Some(model),
        inliers,
        residuals_sq: scratch,
        score,
        iterations,
        hypotheses,
        threshold_sq: t2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Point2};
    use topomap_traits::{ModelKind, TwoViewModel};

    /// A 2-point line solver on pixels (y = a x + b as a model), for testing the loop alone.
    struct Line;

    impl MinimalSolver for Line {
        type Model = (f64, f64);
        const SAMPLE_SIZE: usize = 2;
        const MAX_MODELS: usize = 1;
        fn space(&self) -> Space {
            Space::Pixels
        }
        fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<(f64, f64)>) {
            let Some((a, _)) = data.pixels() else { return };
            let (p, q) = (a[sample[0]], a[sample[1]]);
            if (q.x - p.x).abs() < 1e-9 {
                return;
            }
            let s = (q.y - p.y) / (q.x - p.x);
            out.push((s, p.y - s * p.x));
        }
        fn residual(&self, m: &(f64, f64), data: &Correspondences, i: usize) -> f64 {
            let Some((a, _)) = data.pixels() else {
                return f64::INFINITY;
            };
            let r = a[i].y - (m.0 * a[i].x + m.1);
            r * r
        }
        fn refit(
            &self,
            data: &Correspondences,
            idx: &[usize],
            _w: Option<&[f64]>,
            _start: &(f64, f64),
            out: &mut Vec<(f64, f64)>,
        ) {
            let Some((a, _)) = data.pixels() else { return };
            let n = idx.len() as f64;
            let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
            for &i in idx {
                sx += a[i].x;
                sy += a[i].y;
                sxx += a[i].x * a[i].x;
                sxy += a[i].x * a[i].y;
            }
            let d = n * sxx - sx * sx;
            if d.abs() > 1e-12 {
                let s = (n * sxy - sx * sy) / d;
                out.push((s, (sy - s * sx) / n));
            }
        }
        fn to_two_view(&self, _: &(f64, f64), _: &Correspondences, _: &[usize]) -> TwoViewModel {
            TwoViewModel {
                kind: ModelKind::Homography,
                matrix: Matrix3::identity(),
                pose: None,
            }
        }
    }

    fn line_data(n: usize, outliers: usize) -> Correspondences {
        let mut a = Vec::new();
        for i in 0..n {
            let x = i as f64;
            let y = if i % (n / outliers.max(1)).max(1) == 0 && outliers > 0 {
                (i * 7919 % 101) as f64 + 50.0
            } else {
                2.0 * x + 1.0 + 0.01 * ((i * 31 % 7) as f64 - 3.0)
            };
            a.push(Point2::new(x, y));
        }
        Correspondences::from_pixels(a.clone(), a).unwrap()
    }

    #[test]
    fn recovers_planted_line_under_outliers() {
        let data = line_data(200, 60);
        let out = ransac(&Line, &data, &RansacParams::default(), 1).unwrap();
        let (s, b) = out.model.unwrap();
        assert!((s - 2.0).abs() < 1e-3 && (b - 1.0).abs() < 0.1, "{s} {b}");
        // 67 of the 200 points (every third) are outliers.
        assert!(out.inliers.iter().filter(|&&x| x).count() >= 133);
    }

    /// 10 points on `y = 2x + 1` among 590 uniform ones: a model with 1.7 % inliers, above the
    /// caller's least (9 of 600). An SPRT that took a good model's inlier ratio to be 0.1 until it
    /// had seen one rejected every such model (found with 0 of 20 seeds).
    #[test]
    fn a_weak_model_above_the_least_inliers_is_found() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut a = Vec::new();
        for i in 0..600 {
            let x: f64 = rng.random_range(0.0..100.0);
            let y = if i % 60 == 7 {
                2.0 * x + 1.0
            } else {
                rng.random_range(0.0..201.0)
            };
            a.push(Point2::new(x, y));
        }
        let data = Correspondences::from_pixels(a.clone(), a).unwrap();
        let found = (0..20)
            .filter(|&seed| {
                let out = ransac(&Line, &data, &RansacParams::default(), seed).unwrap();
                let n_in = out.inliers.iter().filter(|&&x| x).count();
                out.model.is_some_and(|(s, _)| (s - 2.0).abs() < 0.02) && n_in >= 10
            })
            .count();
        assert!(found >= 18, "the 1.7 % line found with {found} of 20 seeds");
    }

    #[test]
    fn same_seed_same_output() {
        let data = line_data(100, 30);
        let p = RansacParams {
            lo_steps: 0,
            ..Default::default()
        };
        let a = ransac(&Line, &data, &p, 9).unwrap();
        let b = ransac(&Line, &data, &p, 9).unwrap();
        assert_eq!(a.model, b.model);
        assert_eq!(a.iterations, b.iterations);
        assert_eq!(a.inliers, b.inliers);
    }

    #[test]
    fn too_few_and_non_finite_are_errors() {
        let one =
            Correspondences::from_pixels(vec![Point2::origin()], vec![Point2::origin()]).unwrap();
        assert!(matches!(
            ransac(&Line, &one, &RansacParams::default(), 0),
            Err(RobustError::TooFew { .. })
        ));
        let bad = Correspondences::from_pixels(
            vec![Point2::origin(), Point2::new(f64::NAN, 0.0)],
            vec![Point2::origin(); 2],
        )
        .unwrap();
        assert!(matches!(
            ransac(&Line, &bad, &RansacParams::default(), 0),
            Err(RobustError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn degenerate_data_gives_no_model() {
        // All points on a vertical line: the line solver never produces a model.
        let a: Vec<_> = (0..20).map(|i| Point2::new(3.0, i as f64)).collect();
        let data = Correspondences::from_pixels(a.clone(), a).unwrap();
        let p = RansacParams {
            max_iterations: 50,
            ..Default::default()
        };
        let out = ransac(&Line, &data, &p, 0).unwrap();
        assert!(out.model.is_none());
        assert_eq!(out.iterations, 50);
    }

    #[test]
    fn adaptive_iterations_match_formula() {
        // w = 0.5, k = 5, p = 0.999: log(0.001)/log(1 − 1/32) = 217.6 → 218.
        assert_eq!(adaptive_iterations(0.999, 0.5, 5, 10_000), 218);
        assert_eq!(adaptive_iterations(0.999, 1.0, 5, 10_000), 1);
        assert_eq!(adaptive_iterations(0.999, 0.0, 5, 10_000), 10_000);
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let p = RansacParams {
            threshold_px: -1.0,
            ..Default::default()
        };
        assert!(p.check().is_err());
        let p = RansacParams {
            confidence: 1.0,
            ..Default::default()
        };
        assert!(p.check().is_err());
    }
}
