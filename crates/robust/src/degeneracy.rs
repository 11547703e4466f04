//! Degeneracy tests that name what a two-view estimate cannot determine: pure rotation, planar
//! scenes, and inliers on one line.
//!
//! Each test runs on the inliers of the epipolar model. The epipolar model of a degenerate scene
//! is under-determined, so RANSAC picks the member of its family that also takes in some outliers
//! by chance; the tests therefore fit the simpler model robustly (a short seeded RANSAC) and ask
//! whether it explains a large fraction of the inliers, instead of least squares on all of them.

use nalgebra::{Matrix2, Matrix3, Point2, Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use topomap_geometry::homography::Homography4;
use topomap_traits::{Correspondences, MinimalSolver, ModelKind, Space, TwoViewModel};

use crate::ransac::draw_sample;

/// Hypotheses drawn by [`explains_fraction`]. At a fraction of 0.75 an all-inlier 4-point sample
/// has probability 0.32, so 60 draws miss it with probability 1e-10.
pub const DEGENERACY_ITERATIONS: usize = 60;
/// The degeneracy tests look at most at this many inliers (an evenly spaced subset).
pub const DEGENERACY_MAX_POINTS: usize = 400;

/// At most `max` of `indices`, evenly spaced (all of them when there are no more than `max`).
pub(crate) fn evenly_spaced(indices: &[usize], max: usize) -> std::borrow::Cow<'_, [usize]> {
    let m = indices.len();
    if m <= max {
        return std::borrow::Cow::Borrowed(indices);
    }
    std::borrow::Cow::Owned((0..max).map(|j| indices[j * m / max]).collect())
}

/// The rotation `R` that best maps bearings `a[i]` to `b[i]` (`b ≈ R a`) over `indices`, by the
/// Kabsch/Procrustes SVD. `None` with fewer than 2 indices or a degenerate configuration.
pub fn fit_rotation(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
) -> Option<Rotation3<f64>> {
    if indices.len() < 2 {
        return None;
    }
    let mut m = Matrix3::zeros();
    for &i in indices {
        m += b.get(i)? * a.get(i)?.transpose();
    }
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    // Two parallel pairs leave the rotation undetermined.
    if svd.singular_values[1] < 1e-9 * svd.singular_values[0].max(f64::MIN_POSITIVE) {
        return None;
    }
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    r.iter()
        .all(|v| v.is_finite())
        .then(|| Rotation3::from_matrix_unchecked(r))
}

/// The pure-rotation model `b ≈ R a` on bearings as a kernel: 2-point Kabsch, residual = squared
/// chord `|R a − b|²`, which is the squared angle (radians²) to within 0.4 % below 0.2 rad.
#[derive(Debug, Clone, Copy, Default)]
pub struct RotationOnly;

impl MinimalSolver for RotationOnly {
    type Model = Rotation3<f64>;
    const SAMPLE_SIZE: usize = 2;
    const MAX_MODELS: usize = 1;

    fn space(&self) -> Space {
        Space::Bearings
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<Rotation3<f64>>) {
        if let Some(r) = data
            .bearings()
            .and_then(|(a, b)| fit_rotation(a, b, sample))
        {
            out.push(r);
        }
    }

    fn residual(&self, model: &Rotation3<f64>, data: &Correspondences, i: usize) -> f64 {
        let Some((a, b)) = data.bearing_pair(i) else {
            return f64::INFINITY;
        };
        // Squared chord |R a − b|² = 4 sin²(θ/2) ≈ θ² (relative error < 0.4 % below 0.2 rad):
        // no trigonometry in the inner loop.
        let d = (model * a - b).norm_squared();
        if d.is_nan() { f64::INFINITY } else { d }
    }

    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        _weights: Option<&[f64]>,
        _start: &Rotation3<f64>,
        out: &mut Vec<Rotation3<f64>>,
    ) {
        self.solve(data, indices, out);
    }

    fn to_two_view(
        &self,
        model: &Rotation3<f64>,
        _: &Correspondences,
        _: &[usize],
    ) -> TwoViewModel {
        TwoViewModel {
            kind: ModelKind::Essential,
            matrix: Matrix3::zeros(),
            pose: Some(topomap_traits::RelativePose {
                rotation: *model,
                translation: Vector3::z_axis(),
            }),
        }
    }
}

/// Whether some model of `solver`, fitted on a sample of `indices`, explains at least
/// `fraction · |indices|` of them within `threshold` (solver units, not squared).
///
/// A short seeded RANSAC ([`DEGENERACY_ITERATIONS`] draws) that stops at the first model reaching
/// the target and abandons a hypothesis as soon as it cannot reach it, so a non-degenerate pair
/// costs about `iterations · (1 − fraction) · |indices|` residuals.
pub fn explains_fraction<S: MinimalSolver>(
    solver: &S,
    data: &Correspondences,
    indices: &[usize],
    threshold: f64,
    fraction: f64,
    seed: u64,
) -> bool {
    model_explaining_fraction(solver, data, indices, threshold, fraction, seed).is_some()
}

/// [`explains_fraction`]'s model: the first model of `solver` that explains at least
/// `fraction · |indices|` of `indices` within `threshold`, refitted on the indices it explains
/// ([`MinimalSolver::refit`], when the solver has one), or `None`.
pub fn model_explaining_fraction<S: MinimalSolver>(
    solver: &S,
    data: &Correspondences,
    indices: &[usize],
    threshold: f64,
    fraction: f64,
    seed: u64,
) -> Option<S::Model> {
    // A fraction is estimated as well from an evenly spaced subset of a few hundred.
    let subset = evenly_spaced(indices, DEGENERACY_MAX_POINTS);
    let indices = &subset[..];
    let n = indices.len();
    let k = S::SAMPLE_SIZE;
    if n < k || n == 0 || !data.has(solver.space()) {
        return None;
    }
    let target = (fraction * n as f64).ceil() as usize;
    let max_misses = n - target.min(n);
    let t2 = threshold * threshold;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pool = indices.to_vec();
    let mut sample = vec![0usize; k];
    let mut models = Vec::with_capacity(S::MAX_MODELS);
    for _ in 0..DEGENERACY_ITERATIONS {
        draw_sample(&mut rng, &mut pool, &mut sample);
        if !solver.sample_ok(data, &sample) {
            continue;
        }
        models.clear();
        solver.solve(data, &sample, &mut models);
        for m in &models {
            let mut misses = 0;
            let mut ok = true;
            for &i in indices {
                if !(solver.residual(m, data, i) < t2) {
                    misses += 1;
                    if misses > max_misses {
                        ok = false;
                        break;
                    }
                }
            }
            if ok {
                // A minimal sample's model carries its points' noise: refit on what it explains.
                let inside: Vec<usize> = indices
                    .iter()
                    .copied()
                    .filter(|&i| solver.residual(m, data, i) < t2)
                    .collect();
                let mut refit = Vec::with_capacity(1);
                solver.refit(data, &inside, None, m, &mut refit);
                return Some(refit.into_iter().next().unwrap_or_else(|| m.clone()));
            }
        }
    }
    None
}

/// Whether one rotation explains at least `fraction` of `indices` within `threshold_rad`.
pub fn is_pure_rotation(
    data: &Correspondences,
    indices: &[usize],
    threshold_rad: f64,
    fraction: f64,
    seed: u64,
) -> bool {
    explains_fraction(&RotationOnly, data, indices, threshold_rad, fraction, seed)
}

/// Whether one homography explains at least `fraction` of `indices` within `threshold_px`
/// (symmetric transfer error, pixels). False without pixels.
pub fn is_planar(
    data: &Correspondences,
    indices: &[usize],
    threshold_px: f64,
    fraction: f64,
    seed: u64,
) -> bool {
    explains_fraction(&Homography4, data, indices, threshold_px, fraction, seed)
}

/// Root-mean-square distance of points from their best-fitting line, pixels (the smaller
/// eigenvalue of the scatter matrix).
fn line_rms_px(p: &[Point2<f64>], indices: &[usize]) -> f64 {
    let n = indices.len() as f64;
    let mean = indices
        .iter()
        .fold(Point2::origin().coords, |m, &i| m + p[i].coords)
        / n;
    let mut s = Matrix2::zeros();
    for &i in indices {
        let d = p[i].coords - mean;
        s += d * d.transpose();
    }
    let s = s / n;
    let (tr, det) = (s.trace(), s.determinant());
    let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
    (0.5 * tr - disc).max(0.0).sqrt()
}

/// Root-mean-square angle of bearings from their best-fitting great circle, radians (the smallest
/// eigenvalue of `Σ a aᵀ / n` is the mean squared sine).
fn great_circle_rms_rad(v: &[Vector3<f64>], indices: &[usize]) -> f64 {
    let n = indices.len() as f64;
    let mut s = Matrix3::zeros();
    for &i in indices {
        s += v[i] * v[i].transpose();
    }
    let eig = (s / n).symmetric_eigenvalues();
    eig.min().max(0.0).sqrt().asin()
}

/// Whether the correspondences at `indices` lie on one line in either image (within
/// `threshold_px`; on bearings, one great circle within `threshold_px` converted by the angular
/// resolution): then the epipolar geometry is not determined. True for fewer than 3 indices.
pub fn on_one_line(data: &Correspondences, indices: &[usize], threshold_px: f64) -> bool {
    if indices.len() < 3 {
        return true;
    }
    if let (Some((a, b)), Some(res)) = (data.bearings(), data.angular_resolution())
        && !a.is_empty()
    {
        let t = threshold_px * res;
        return great_circle_rms_rad(a, indices) < t || great_circle_rms_rad(b, indices) < t;
    }
    match data.pixels() {
        Some((a, b)) if !a.is_empty() => {
            line_rms_px(a, indices) < threshold_px || line_rms_px(b, indices) < threshold_px
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bearings(n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|i| {
                let f = i as f64;
                Vector3::new((f * 0.7).sin(), (f * 1.3).cos() * 0.5, 1.0).normalize()
            })
            .collect()
    }

    #[test]
    fn kabsch_recovers_rotation() {
        let r = Rotation3::from_euler_angles(0.2, -0.4, 0.1);
        let a = bearings(10);
        let b: Vec<Vector3<f64>> = a.iter().map(|x| r * x).collect();
        let idx: Vec<usize> = (0..10).collect();
        let f = fit_rotation(&a, &b, &idx).unwrap();
        assert!((f.matrix() - r.matrix()).norm() < 1e-12);
    }

    #[test]
    fn rotation_is_found_despite_outliers_among_the_inliers() {
        let r = Rotation3::from_euler_angles(0.0, 0.5, 0.0);
        let a = bearings(40);
        let mut b: Vec<Vector3<f64>> = a.iter().map(|x| r * x).collect();
        // 8 of 40 are gross outliers: a least-squares rotation would be pulled away.
        for x in b.iter_mut().take(8) {
            *x = Vector3::new(x.z, -x.x, x.y);
        }
        let c = Correspondences::from_bearings(a, b, 1e-3).unwrap();
        let idx: Vec<usize> = (0..40).collect();
        assert!(is_pure_rotation(&c, &idx, 1e-6, 0.75, 1));
        assert!(!is_pure_rotation(&c, &idx, 1e-6, 0.9, 1));
    }

    #[test]
    fn translation_is_not_a_rotation() {
        let a = bearings(40);
        let b: Vec<Vector3<f64>> = a
            .iter()
            .map(|x| (x * 4.0 + Vector3::new(1.0, 0.0, 0.0)).normalize())
            .collect();
        let c = Correspondences::from_bearings(a, b, 1e-3).unwrap();
        let idx: Vec<usize> = (0..40).collect();
        assert!(!is_pure_rotation(&c, &idx, 1e-3, 0.75, 1));
    }

    #[test]
    fn collinear_points_are_on_one_line() {
        let a: Vec<Point2<f64>> = (0..20)
            .map(|i| Point2::new(i as f64, 2.0 * i as f64))
            .collect();
        let b: Vec<Point2<f64>> = (0..20)
            .map(|i| Point2::new((i * 7 % 13) as f64 * 10.0, (i * 5 % 11) as f64 * 10.0))
            .collect();
        let idx: Vec<usize> = (0..20).collect();
        let c = Correspondences::from_pixels(a.clone(), b.clone()).unwrap();
        assert!(on_one_line(&c, &idx, 1.0));
        let c = Correspondences::from_pixels(b.clone(), b).unwrap();
        assert!(!on_one_line(&c, &idx, 1.0));
    }
}
