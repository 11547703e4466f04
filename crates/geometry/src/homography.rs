//! Homography estimation: a fast four-point minimal solver, the normalized DLT, and the sample check.
//!
//! A homography `H` maps homogeneous pixels of image A to image B, `p_B ∝ H p_A` (a plane seen by
//! two cameras, or any scene under pure rotation).
//!
//! - [`homography_4pt`]: exactly four correspondences, no heap allocation. Both point sets are
//!   Hartley-normalized, then `H` is composed from the two projective bases: the map from the
//!   canonical frame `(e₁, e₂, e₃, (1,1,1))` to the four points of each image is `M diag(λ)` with
//!   `M = [p₁ p₂ p₃]`, `λ ∝ adj(M) p₄`, so `H ∝ N diag(ν) diag(λ)⁻¹ adj(M)` — division-free apart
//!   from the normalization (Hartley & Zisserman, *Multiple View Geometry*, 2nd ed., §2.3 and §4.1).
//! - [`homography_dlt`]: `n ≥ 4` correspondences, weighted, the normalized Direct Linear Transform
//!   (Hartley & Zisserman, Algorithm 4.2): two rows per correspondence, smallest right singular
//!   vector.
//! - [`sample_is_valid`]: the cheap USAC/OpenCV-style sample test (no three collinear, same
//!   orientation of every point triple in both images).
//! - [`Homography4`]: the four-point solver as a [`MinimalSolver`] kernel.
//!
//! Output scaling: `H[2][2] = 1` when `|H[2][2]|` is not tiny (above `1e-8` of the Frobenius norm),
//! otherwise unit Frobenius norm.

use nalgebra::{DMatrix, Matrix3, Point2, Vector3};
use topomap_traits::{Correspondences, MinimalSolver, ModelKind, Space, TwoViewModel};

use crate::eight_point::{
    Normalization, all_finite_2, mat_from_row_major, positive_weight_count,
    smallest_right_singular_vector, unit_frobenius,
};
use crate::residual;

/// Three points count as collinear when the height of their triangle is below this fraction of its
/// longest side (`|cross| / longest side² < COLLINEAR_TOL`).
pub const COLLINEAR_TOL: f64 = 1e-6;

/// `|H[2][2]|` below this fraction of `‖H‖_F` is "tiny": `H` is then left at unit Frobenius norm.
const H22_TOL: f64 = 1e-8;

/// A normalized homography whose `|det| / ‖H‖_F³` is below this is singular (degenerate input).
const SINGULAR_TOL: f64 = 1e-10;

/// The triples of a four-point sample, in a fixed order.
const TRIPLES: [(usize, usize, usize); 4] = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)];

/// Signed, scale-free collinearity measure of every triple `(i, j, k)` of [`TRIPLES`]:
/// `cross(p_j − p_i, p_k − p_i) / (longest side)²` (0 when the points coincide). Its magnitude is the
/// triangle's height over its longest side (up to a factor ≤ 2); its sign is the orientation.
fn triple_orientations(p: &[Point2<f64>; 4]) -> [f64; 4] {
    let mut out = [0.0; 4];
    for (o, &(i, j, k)) in out.iter_mut().zip(TRIPLES.iter()) {
        let (Some(pi), Some(pj), Some(pk)) = (p.get(i), p.get(j), p.get(k)) else {
            continue;
        };
        let (u, v, w) = (pj - pi, pk - pi, pk - pj);
        let cross = u.x * v.y - u.y * v.x;
        let longest = u.norm_squared().max(v.norm_squared()).max(w.norm_squared());
        *o = if longest > 0.0 { cross / longest } else { 0.0 };
    }
    out
}

/// Whether no three of the four points are collinear (within [`COLLINEAR_TOL`]); false on
/// non-finite input.
fn no_three_collinear(p: &[Point2<f64>; 4]) -> bool {
    all_finite_2(p)
        && triple_orientations(p)
            .iter()
            .all(|m| m.abs() >= COLLINEAR_TOL)
}

/// The adjugate (transposed cofactor matrix) of a 3 × 3 matrix: `adj(M) M = det(M) I`.
fn adjugate(m: &Matrix3<f64>) -> Matrix3<f64> {
    let c0 = m.column(0);
    let c1 = m.column(1);
    let c2 = m.column(2);
    // Rows of the adjugate are the cross products of pairs of columns.
    let r0 = c1.cross(&c2);
    let r1 = c2.cross(&c0);
    let r2 = c0.cross(&c1);
    Matrix3::new(r0.x, r0.y, r0.z, r1.x, r1.y, r1.z, r2.x, r2.y, r2.z)
}

/// Final scaling: `H[2][2] = 1` when it is not tiny, else unit Frobenius; `None` if non-finite or
/// zero.
fn scale_homography(h: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let h = unit_frobenius(h)?;
    let h22 = h[(2, 2)];
    let h = if h22.abs() > H22_TOL { h / h22 } else { h };
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// Homography from exactly four correspondences, `p_B ∝ H p_A`, without heap allocation.
///
/// Method: Hartley normalization of both point sets, then the composition of the two projective
/// bases (see the module documentation), then denormalization `H = T_B⁻¹ Ĥ T_A`. Exact for any four
/// correspondences in general position.
///
/// Returns `H` scaled so that `H[2][2] = 1` (unit Frobenius norm if `|H[2][2]|` is tiny), or `None`
/// when three of the four points are collinear (within [`COLLINEAR_TOL`]) in either image, two
/// coincide, or the input is non-finite. Orientation is not checked here (see [`sample_is_valid`]).
///
/// Complexity: constant, about a hundred flops.
///
/// ```
/// use nalgebra::Point2;
/// use topomap_geometry::homography::homography_4pt;
/// let a = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), Point2::new(1.0, 1.0), Point2::new(0.0, 1.0)];
/// let b = [Point2::new(10.0, 20.0), Point2::new(12.0, 20.0), Point2::new(12.0, 22.0), Point2::new(10.0, 22.0)];
/// let h = homography_4pt(&a, &b).unwrap();
/// let q = h * Point2::new(0.5, 0.5).to_homogeneous();
/// assert!((q.x / q.z - 11.0).abs() < 1e-12 && (q.y / q.z - 21.0).abs() < 1e-12);
/// assert!((h[(2, 2)] - 1.0).abs() < 1e-15);
/// ```
pub fn homography_4pt(a: &[Point2<f64>; 4], b: &[Point2<f64>; 4]) -> Option<Matrix3<f64>> {
    if !(no_three_collinear(a) && no_three_collinear(b)) {
        return None;
    }
    let na = Normalization::new(a, None)?;
    let nb = Normalization::new(b, None)?;
    let hom = |n: &Normalization, p: &Point2<f64>| {
        let (x, y) = n.apply(p);
        Vector3::new(x, y, 1.0)
    };
    let [a0, a1, a2, a3] = a;
    let [b0, b1, b2, b3] = b;
    let m = Matrix3::from_columns(&[hom(&na, a0), hom(&na, a1), hom(&na, a2)]);
    let n = Matrix3::from_columns(&[hom(&nb, b0), hom(&nb, b1), hom(&nb, b2)]);
    let adj_m = adjugate(&m);
    let mu = adj_m * hom(&na, a3);
    let nu = adjugate(&n) * hom(&nb, b3);
    let d = Vector3::new(nu.x * mu.y * mu.z, nu.y * mu.x * mu.z, nu.z * mu.x * mu.y);
    let hn = n * Matrix3::from_diagonal(&d) * adj_m;
    scale_homography(&(nb.inverse_matrix() * hn * na.matrix()))
}

/// Homography from `n ≥ 4` correspondences by the normalized, weighted Direct Linear Transform.
///
/// Method (Hartley & Zisserman, Algorithm 4.2): both point sets are normalized (weighted centroid to
/// the origin, weighted mean distance √2); each correspondence `(x, y) ↦ (u, v)` gives the rows
/// `[0ᵀ, −p̂ᵀ, v p̂ᵀ]` and `[p̂ᵀ, 0ᵀ, −u p̂ᵀ]` scaled by `√wᵢ`; the row-major `Ĥ` is the right
/// singular vector of the smallest singular value; `H = T_B⁻¹ Ĥ T_A`.
///
/// Arguments: `a`, `b` — pixels in A and B (same length); `weights` — optional weights `≥ 0`.
///
/// Returns `H` with `H[2][2] = 1` (unit Frobenius if tiny), or `None` with fewer than 4 positively
/// weighted correspondences, mismatched lengths, non-finite input, invalid weights, a rank-deficient
/// system or a (numerically) singular `Ĥ` (collinear configurations).
///
/// Complexity: O(n) (one SVD of a `2n × 9` matrix).
///
/// ```
/// use nalgebra::{Matrix3, Point2};
/// use topomap_geometry::homography::homography_dlt;
/// let h = Matrix3::new(1.1, 0.05, 30.0, -0.02, 0.95, -12.0, 1e-4, -2e-4, 1.0);
/// let a: Vec<Point2<f64>> = (0..20).map(|i| Point2::new((i % 5) as f64 * 90.0, (i / 5) as f64 * 70.0)).collect();
/// let b: Vec<Point2<f64>> = a.iter().map(|p| Point2::from_homogeneous(h * p.to_homogeneous()).unwrap()).collect();
/// let est = homography_dlt(&a, &b, None).unwrap();
/// assert!((est - h).norm() < 1e-9);
/// ```
pub fn homography_dlt(
    a: &[Point2<f64>],
    b: &[Point2<f64>],
    weights: Option<&[f64]>,
) -> Option<Matrix3<f64>> {
    let n = a.len();
    if b.len() != n || positive_weight_count(n, weights)? < 4 {
        return None;
    }
    if !(all_finite_2(a) && all_finite_2(b)) {
        return None;
    }
    let na = Normalization::new(a, weights)?;
    let nb = Normalization::new(b, weights)?;
    let rows: Vec<(usize, f64)> = (0..n)
        .map(|i| (i, weights.and_then(|w| w.get(i)).copied().unwrap_or(1.0)))
        .filter(|&(_, w)| w > 0.0)
        .collect();
    let mut m = DMatrix::<f64>::zeros(2 * rows.len(), 9);
    for (r, &(i, w)) in rows.iter().enumerate() {
        let (x, y) = na.apply(a.get(i)?);
        let (u, v) = nb.apply(b.get(i)?);
        let s = w.sqrt();
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        let r2 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        for c in 0..9 {
            m[(2 * r, c)] = s * r1[c];
            m[(2 * r + 1, c)] = s * r2[c];
        }
    }
    let hn = mat_from_row_major(&smallest_right_singular_vector(m)?);
    let det = hn.determinant().abs();
    if det.is_nan() || det <= SINGULAR_TOL * hn.norm().powi(3) {
        return None;
    }
    scale_homography(&(nb.inverse_matrix() * hn * na.matrix()))
}

/// Whether four correspondences form a usable homography sample (the cheap check of USAC / OpenCV's
/// `HomographyDegeneracy::isSampleGood`).
///
/// Accepts when, in both images, no three points are collinear (triangle height below
/// [`COLLINEAR_TOL`] times its longest side) and every point triple has the same orientation (sign of
/// `cross(p_j − p_i, p_k − p_i)`) in A and in B. A plane seen from its front side by both cameras
/// keeps the orientation of every triangle; mirror configurations, and quads whose points would
/// cross the line at infinity, change some sign and are rejected. False on non-finite input.
///
/// Complexity: constant (8 cross products).
pub fn sample_is_valid(a: &[Point2<f64>; 4], b: &[Point2<f64>; 4]) -> bool {
    if !(all_finite_2(a) && all_finite_2(b)) {
        return false;
    }
    let oa = triple_orientations(a);
    let ob = triple_orientations(b);
    oa.iter().zip(&ob).all(|(&x, &y)| {
        x.abs() >= COLLINEAR_TOL && y.abs() >= COLLINEAR_TOL && (x > 0.0) == (y > 0.0)
    })
}

/// Four pixels of a sample.
type Quad = [Point2<f64>; 4];

/// Gathers four samples; `None` if `sample` does not have four entries or an index is out of range.
fn gather4(a: &[Point2<f64>], b: &[Point2<f64>], sample: &[usize]) -> Option<(Quad, Quad)> {
    let &[i0, i1, i2, i3] = sample else {
        return None;
    };
    Some((
        [*a.get(i0)?, *a.get(i1)?, *a.get(i2)?, *a.get(i3)?],
        [*b.get(i0)?, *b.get(i1)?, *b.get(i2)?, *b.get(i3)?],
    ))
}

/// The four-point homography as a [`MinimalSolver`] kernel on pixels.
///
/// - Model: `H` (`Matrix3<f64>`, `H[2][2] = 1` when possible) with `p_B ∝ H p_A`.
/// - [`solve`](MinimalSolver::solve): [`homography_4pt`] (at most one model).
/// - [`residuals`](MinimalSolver::residuals): squared symmetric transfer error in pixels²
///   ([`residual::transfer_sq`]).
/// - [`refit`](MinimalSolver::refit): weighted [`homography_dlt`] on the given indices.
/// - [`sample_ok`](MinimalSolver::sample_ok): [`sample_is_valid`].
/// - [`to_two_view`](MinimalSolver::to_two_view): kind [`ModelKind::Homography`], no pose.
#[derive(Debug, Clone, Copy, Default)]
pub struct Homography4;

impl MinimalSolver for Homography4 {
    type Model = Matrix3<f64>;
    const SAMPLE_SIZE: usize = 4;
    const MAX_MODELS: usize = 1;

    fn space(&self) -> Space {
        Space::Pixels
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<Self::Model>) {
        let Some((a, b)) = data.pixels() else {
            return;
        };
        let Some((sa, sb)) = gather4(a, b, sample) else {
            return;
        };
        if let Some(h) = homography_4pt(&sa, &sb) {
            out.push(h);
        }
    }

    fn residual(&self, model: &Self::Model, data: &Correspondences, i: usize) -> f64 {
        match data.pixel_pair(i) {
            Some((pa, pb)) => residual::transfer_sq(model, pa, pb),
            None => f64::INFINITY,
        }
    }

    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        _start: &Self::Model,
        out: &mut Vec<Self::Model>,
    ) {
        let Some((a, b)) = data.pixels() else {
            return;
        };
        if weights.is_some_and(|w| w.len() != indices.len()) {
            return;
        }
        let mut sa = Vec::with_capacity(indices.len());
        let mut sb = Vec::with_capacity(indices.len());
        for &i in indices {
            let (Some(pa), Some(pb)) = (a.get(i), b.get(i)) else {
                return;
            };
            sa.push(*pa);
            sb.push(*pb);
        }
        if let Some(h) = homography_dlt(&sa, &sb, weights) {
            out.push(h);
        }
    }

    fn sample_ok(&self, data: &Correspondences, sample: &[usize]) -> bool {
        data.pixels()
            .and_then(|(a, b)| gather4(a, b, sample))
            .is_some_and(|(sa, sb)| sample_is_valid(&sa, &sb))
    }

    fn to_two_view(
        &self,
        model: &Self::Model,
        _data: &Correspondences,
        _inliers: &[usize],
    ) -> TwoViewModel {
        TwoViewModel {
            kind: ModelKind::Homography,
            matrix: *model,
            pose: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = rng.random_range(f64::EPSILON..1.0);
        let u2: f64 = rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn intrinsics(f: f64, cx: f64, cy: f64) -> Matrix3<f64> {
        Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0)
    }

    fn project(k: &Matrix3<f64>, x: &Vector3<f64>) -> Point2<f64> {
        let p = k * x;
        Point2::new(p.x / p.z, p.y / p.z)
    }

    fn map(h: &Matrix3<f64>, p: &Point2<f64>) -> Point2<f64> {
        let q = h * p.to_homogeneous();
        Point2::new(q.x / q.z, q.y / q.z)
    }

    /// Symmetric transfer distance (pixels), written out so the tests do not depend on
    /// `crate::residual`.
    fn transfer(h: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
        let hi = h.try_inverse().unwrap();
        (0.5 * ((map(h, a) - b).norm_squared() + (map(&hi, b) - a).norm_squared())).sqrt()
    }

    fn max_transfer(h: &Matrix3<f64>, a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| transfer(h, p, q))
            .fold(0.0, f64::max)
    }

    fn mean_transfer(h: &Matrix3<f64>, a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
        a.iter().zip(b).map(|(p, q)| transfer(h, p, q)).sum::<f64>() / a.len() as f64
    }

    struct PlaneScene {
        a: Vec<Point2<f64>>,
        b: Vec<Point2<f64>>,
        h: Matrix3<f64>,
    }

    /// A plane in front of both cameras: `H = K_B (R + t nᵀ / d) K_A⁻¹` for the plane `nᵀX = d` in
    /// A's frame; points are sampled on the plane inside a window of A's image.
    fn plane_scene(
        rng: &mut ChaCha8Rng,
        n: usize,
        k: &Matrix3<f64>,
        half_width: f64,
    ) -> PlaneScene {
        let axis = Unit::new_normalize(Vector3::new(gauss(rng), gauss(rng), gauss(rng)));
        let r = Rotation3::from_axis_angle(&axis, rng.random_range(-0.3..0.3));
        let t = Vector3::new(gauss(rng), gauss(rng), gauss(rng)).normalize() * 0.8;
        let normal = Vector3::new(
            rng.random_range(-0.4..0.4),
            rng.random_range(-0.4..0.4),
            1.0,
        )
        .normalize();
        let dist = rng.random_range(4.0..8.0);
        let ki = k.try_inverse().unwrap();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        while a.len() < n {
            let px = Point2::new(
                k[(0, 2)] + rng.random_range(-half_width..half_width),
                k[(1, 2)] + rng.random_range(-half_width..half_width),
            );
            let ray = ki * px.to_homogeneous();
            let lambda = dist / normal.dot(&ray);
            let x = ray * lambda;
            let xb = r * x + t;
            if lambda <= 0.0 || xb.z < 1.0 {
                continue;
            }
            a.push(project(k, &x));
            b.push(project(k, &xb));
        }
        let h = k * (r.matrix() + t * normal.transpose() / dist) * ki;
        PlaneScene {
            a,
            b,
            h: h / h[(2, 2)],
        }
    }

    fn first4(v: &[Point2<f64>]) -> [Point2<f64>; 4] {
        [v[0], v[1], v[2], v[3]]
    }

    fn add_noise(rng: &mut ChaCha8Rng, p: &[Point2<f64>], sigma: f64) -> Vec<Point2<f64>> {
        p.iter()
            .map(|q| Point2::new(q.x + sigma * gauss(rng), q.y + sigma * gauss(rng)))
            .collect()
    }

    /// Plain DLT on raw pixel coordinates, for comparison.
    fn unnormalized_dlt(a: &[Point2<f64>], b: &[Point2<f64>]) -> Matrix3<f64> {
        let mut m = DMatrix::<f64>::zeros(2 * a.len(), 9);
        for (r, (p, q)) in a.iter().zip(b).enumerate() {
            let (x, y, u, v) = (p.x, p.y, q.x, q.y);
            let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
            let r2 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
            for c in 0..9 {
                m[(2 * r, c)] = r1[c];
                m[(2 * r + 1, c)] = r2[c];
            }
        }
        mat_from_row_major(&smallest_right_singular_vector(m).unwrap())
    }

    #[test]
    fn homography_4pt_recovers_planted_model_noise_free() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let k = intrinsics(800.0, 320.0, 240.0);
        let mut solved = 0;
        for _ in 0..200 {
            let s = plane_scene(&mut rng, 100, &k, 300.0);
            let (a4, b4) = (first4(&s.a), first4(&s.b));
            let Some(h) = homography_4pt(&a4, &b4) else {
                assert!(!no_three_collinear(&a4) || !no_three_collinear(&b4));
                continue;
            };
            solved += 1;
            assert!(
                sample_is_valid(&a4, &b4),
                "planted plane sample flagged invalid"
            );
            assert_eq!(h[(2, 2)], 1.0);
            let e = max_transfer(&h, &s.a, &s.b);
            assert!(e < 1e-8, "max transfer {e} px");
            assert!((h - s.h).norm() < 1e-6 * s.h.norm());
        }
        assert!(solved >= 195);
    }

    #[test]
    fn homography_dlt_recovers_planted_model_noise_free() {
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        let k = intrinsics(800.0, 320.0, 240.0);
        for _ in 0..50 {
            let s = plane_scene(&mut rng, 100, &k, 300.0);
            let h = homography_dlt(&s.a, &s.b, None).unwrap();
            assert!(max_transfer(&h, &s.a, &s.b) < 1e-8);
            let h4 = homography_dlt(&s.a[..4], &s.b[..4], None).unwrap();
            assert!(max_transfer(&h4, &s.a, &s.b) < 1e-8);
            assert_eq!(h[(2, 2)], 1.0);
        }
    }

    #[test]
    fn homography_dlt_accurate_under_half_pixel_noise() {
        // Bound asserted: mean symmetric transfer error of the noise-free ground-truth points under
        // the estimate from 100 points with σ = 0.5 px < 0.5 px, each of 20 scenes.
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let k = intrinsics(800.0, 320.0, 240.0);
        for _ in 0..20 {
            let s = plane_scene(&mut rng, 100, &k, 300.0);
            let na = add_noise(&mut rng, &s.a, 0.5);
            let nb = add_noise(&mut rng, &s.b, 0.5);
            let h = homography_dlt(&na, &nb, None).unwrap();
            let m = mean_transfer(&h, &s.a, &s.b);
            assert!(m < 0.5, "mean transfer of GT points {m} px");
        }
    }

    #[test]
    fn homography_normalization_matters_at_large_pixel_coordinates() {
        // Pixels in a ±100 px window around (2000, 1500) of a 4000 × 3000 image (f = 3000 px),
        // σ = 0.5 px: the normalized DLT keeps the mean transfer error of the GT points below 1 px in
        // every scene; the unnormalized DLT exceeds 1 px in at least 7 of 10 (measured: 8 of 10,
        // 0.4–12 px, against 0.11–0.24 px normalized).
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let k = intrinsics(3000.0, 2000.0, 1500.0);
        let mut unnormalized_failures = 0;
        for _ in 0..10 {
            let s = plane_scene(&mut rng, 100, &k, 100.0);
            let na = add_noise(&mut rng, &s.a, 0.5);
            let nb = add_noise(&mut rng, &s.b, 0.5);
            let h = homography_dlt(&na, &nb, None).unwrap();
            let m = mean_transfer(&h, &s.a, &s.b);
            assert!(m < 1.0, "normalized: mean transfer {m} px");
            let hu = unnormalized_dlt(&na, &nb);
            let mu = mean_transfer(&hu, &s.a, &s.b);
            if mu >= 1.0 {
                unnormalized_failures += 1;
            }
        }
        assert!(
            unnormalized_failures >= 8,
            "unnormalized failed only {unnormalized_failures}/10"
        );
    }

    #[test]
    fn weighted_dlt_ignores_zero_weight_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(25);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = plane_scene(&mut rng, 50, &k, 300.0);
        let (mut a, mut b) = (s.a.clone(), s.b.clone());
        let mut w = vec![1.0; a.len()];
        for _ in 0..25 {
            a.push(Point2::new(
                rng.random_range(0.0..640.0),
                rng.random_range(0.0..480.0),
            ));
            b.push(Point2::new(
                rng.random_range(0.0..640.0),
                rng.random_range(0.0..480.0),
            ));
            w.push(0.0);
        }
        let h = homography_dlt(&a, &b, Some(&w)).unwrap();
        assert!(max_transfer(&h, &s.a, &s.b) < 1e-8);
        let hu = homography_dlt(&a, &b, None).unwrap();
        assert!(max_transfer(&hu, &s.a, &s.b) > 1e-2);
    }

    #[test]
    fn degenerate_samples_are_none() {
        let mut rng = ChaCha8Rng::seed_from_u64(26);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = plane_scene(&mut rng, 8, &k, 300.0);
        let (a4, b4) = (first4(&s.a), first4(&s.b));
        assert!(homography_4pt(&a4, &b4).is_some());
        // Three collinear in A, then in B.
        let mut c = a4;
        c[2] = Point2::new(0.3 * c[0].x + 0.7 * c[1].x, 0.3 * c[0].y + 0.7 * c[1].y);
        assert!(homography_4pt(&c, &b4).is_none());
        assert!(homography_4pt(&b4, &c).is_none());
        assert!(!sample_is_valid(&c, &b4));
        assert!(homography_dlt(&c, &b4, None).is_none());
        // All four collinear.
        let line = [0.0, 1.0, 2.5, 4.0].map(|t| Point2::new(100.0 + 10.0 * t, 50.0 + 3.0 * t));
        assert!(homography_4pt(&line, &b4).is_none());
        assert!(homography_dlt(&line, &b4, None).is_none());
        // Identical points.
        let same = [Point2::new(5.0, 5.0); 4];
        assert!(homography_4pt(&same, &b4).is_none());
        assert!(homography_4pt(&same, &same).is_none());
        assert!(homography_dlt(&same, &same, None).is_none());
        let mut d = a4;
        d[3] = d[1];
        assert!(homography_4pt(&d, &b4).is_none());
        assert!(!sample_is_valid(&d, &b4));
        // Non-finite.
        for bad in [f64::NAN, f64::INFINITY] {
            let mut n = a4;
            n[1].y = bad;
            assert!(homography_4pt(&n, &b4).is_none());
            assert!(homography_4pt(&b4, &n).is_none());
            assert!(!sample_is_valid(&n, &b4));
            assert!(homography_dlt(&n, &b4, None).is_none());
        }
        // Too few, mismatched, bad weights.
        assert!(homography_dlt(&s.a[..3], &s.b[..3], None).is_none());
        assert!(homography_dlt(&s.a, &s.b[..5], None).is_none());
        assert!(homography_dlt(&s.a, &s.b, Some(&[1.0, 1.0])).is_none());
        assert!(
            homography_dlt(&s.a, &s.b, Some(&[1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])).is_none()
        );
        assert!(homography_dlt(&s.a, &s.b, Some(&[-1.0; 8])).is_none());
    }

    #[test]
    fn sample_is_valid_rejects_mirror_configurations() {
        let a = [
            Point2::new(0.0, 0.0),
            Point2::new(100.0, 0.0),
            Point2::new(100.0, 80.0),
            Point2::new(0.0, 80.0),
        ];
        let shifted = a.map(|p| Point2::new(p.x * 1.1 + 20.0, p.y * 0.9 + 5.0));
        assert!(sample_is_valid(&a, &shifted));
        // Mirror image (x ↦ −x): a valid homography, but not of a plane seen from the front.
        let mirrored = a.map(|p| Point2::new(500.0 - p.x, p.y));
        assert!(homography_4pt(&a, &mirrored).is_some());
        assert!(!sample_is_valid(&a, &mirrored));
        // A "bow tie": two points swapped changes the orientation of some triples only.
        let bow = [shifted[0], shifted[1], shifted[3], shifted[2]];
        assert!(!sample_is_valid(&a, &bow));
        // Nearly collinear (height 1e-8 of the side) is rejected, clearly non-collinear accepted.
        let mut near = a;
        near[2] = Point2::new(50.0, 1e-6);
        assert!(!sample_is_valid(&near, &shifted));
        assert!(homography_4pt(&near, &shifted).is_none());
    }

    #[test]
    fn output_scaling_sets_h22_or_unit_frobenius() {
        let mut rng = ChaCha8Rng::seed_from_u64(27);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = plane_scene(&mut rng, 10, &k, 300.0);
        let h = homography_4pt(&first4(&s.a), &first4(&s.b)).unwrap();
        assert_eq!(h[(2, 2)], 1.0);
        // A homography with H22 = 0 (pixel (0,0) of A maps to infinity).
        let g = Matrix3::new(1.0, 0.2, 5.0, -0.1, 1.0, 3.0, 0.01, 0.002, 0.0);
        let a: Vec<Point2<f64>> = [
            (100.0, 50.0),
            (300.0, 60.0),
            (280.0, 240.0),
            (90.0, 200.0),
            (200.0, 120.0),
        ]
        .iter()
        .map(|&(x, y)| Point2::new(x, y))
        .collect();
        let b: Vec<Point2<f64>> = a.iter().map(|p| map(&g, p)).collect();
        for h in [
            homography_4pt(&first4(&a), &first4(&b)).unwrap(),
            homography_dlt(&a, &b, None).unwrap(),
        ] {
            assert!((h.norm() - 1.0).abs() < 1e-12);
            let gn = g / g.norm();
            assert!((h - gn).norm().min((h + gn).norm()) < 1e-9);
        }
    }

    #[test]
    fn homography4_solver_recovers_planted_model() {
        let mut rng = ChaCha8Rng::seed_from_u64(28);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = plane_scene(&mut rng, 30, &k, 300.0);
        let data = Correspondences::from_pixels(s.a.clone(), s.b.clone()).unwrap();
        let solver = Homography4;
        assert_eq!(solver.space(), Space::Pixels);
        let sample = [2, 7, 11, 19];
        assert!(solver.sample_ok(&data, &sample));
        let mut models = Vec::new();
        solver.solve(&data, &sample, &mut models);
        assert_eq!(models.len(), 1);
        let mut res = vec![0.0; data.len()];
        solver.residuals(&models[0], &data, &mut res);
        assert!(res.iter().all(|r| *r < 1e-12), "residuals {res:?}");
        let all: Vec<usize> = (0..30).collect();
        let mut refit = Vec::new();
        solver.refit(
            &data,
            &all,
            Some(&vec![0.7; 30]),
            &Matrix3::zeros(),
            &mut refit,
        );
        assert_eq!(refit.len(), 1);
        assert!(max_transfer(&refit[0], &s.a, &s.b) < 1e-8);
        let tv = solver.to_two_view(&models[0], &data, &all);
        assert_eq!(tv.kind, ModelKind::Homography);
        assert!(tv.pose.is_none());
        // Bad samples append nothing and do not panic.
        let mut none = Vec::new();
        solver.solve(&data, &[0, 1, 2], &mut none);
        solver.solve(&data, &[0, 1, 2, 30], &mut none);
        solver.solve(&data, &[0, 0, 0, 0], &mut none);
        solver.refit(&data, &[0, 1, 2, 99], None, &Matrix3::zeros(), &mut none);
        solver.refit(&data, &all, Some(&[1.0]), &Matrix3::zeros(), &mut none);
        assert!(none.is_empty());
        assert!(!solver.sample_ok(&data, &[0, 1, 2, 30]));
        assert!(!solver.sample_ok(&data, &[0, 0, 1, 2]));
    }
}
