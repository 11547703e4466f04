//! Linear eight-point solvers: the fundamental matrix on pixels and the essential matrix on bearings.
//!
//! Both follow the linear eight-point algorithm (Longuet-Higgins 1981) with Hartley's normalization
//! for pixels (R. Hartley, "In defense of the eight-point algorithm", PAMI 1997): every
//! correspondence gives one row `b ⊗ a` of a linear system `A f = 0` in the nine entries of the
//! matrix (row-major), the solution is the right singular vector of the smallest singular value, and
//! the result is projected onto the model's manifold (rank 2 for F; singular values `(1, 1, 0)` for
//! E).
//!
//! - [`fundamental_8pt`] / [`essential_8pt`]: `n ≥ 8` correspondences, optional weights (weighted
//!   least squares: row `i` is scaled by `√wᵢ`), an SVD of the `n × 9` system — O(n) time and memory.
//! - [`fundamental_8pt_minimal`]: exactly eight correspondences, no heap allocation: the null vector of
//!   the `8 × 9` system is the last column of `Q` in a column-pivoted Householder QR of `Aᵀ`.
//! - [`EightPointF`] and [`EightPointE`]: the two as [`MinimalSolver`] kernels for a robust estimator.
//!
//! All functions return `None` instead of panicking on bad input (too few points, non-finite values,
//! negative weights, a rank-deficient system).

use nalgebra::{DMatrix, Matrix3, Point2, Vector3};
use topomap_traits::{Correspondences, MinimalSolver, ModelKind, Space, TwoViewModel};

use crate::{pose, residual};

/// Relative size, to the largest, below which a singular value (or a pivot of the QR) counts as zero:
/// a linear system whose second-smallest singular value is below this has no unique solution.
pub(crate) const RANK_TOL: f64 = 1e-10;

/// A point set whose spread (mean distance to the centroid) is below this fraction of its distance to
/// the origin is treated as a single point.
const SPREAD_TOL: f64 = 1e-10;

/// Two points of a sample closer than this fraction of the sample's RMS spread are "repeated".
const REPEAT_TOL: f64 = 1e-6;

/// A sample subset whose 2-D scatter matrix has `det / trace² ` below this (≈ the ratio of its
/// eigenvalues, the squared ratio of the thin to the long axis) is "collinear".
const COLLINEAR_VAR_TOL: f64 = 1e-10;

/// Hartley's isotropic normalization of one image: `p ↦ s (p − c)`, centroid `c`, mean distance from
/// the centroid `√2 / s`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Normalization {
    cx: f64,
    cy: f64,
    s: f64,
}

impl Normalization {
    /// Weighted Hartley normalization of `points` (weights must be validated by the caller; `None`
    /// means all 1). `None` when the total weight is zero, the points (numerically) coincide or a
    /// value is non-finite.
    pub(crate) fn new(points: &[Point2<f64>], weights: Option<&[f64]>) -> Option<Self> {
        let w = |i: usize| weights.and_then(|w| w.get(i)).copied().unwrap_or(1.0);
        let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for (i, p) in points.iter().enumerate() {
            let wi = w(i);
            sw += wi;
            sx += wi * p.x;
            sy += wi * p.y;
        }
        if !(sw > 0.0 && sw.is_finite()) {
            return None;
        }
        let (cx, cy) = (sx / sw, sy / sw);
        let mut sd = 0.0;
        for (i, p) in points.iter().enumerate() {
            // sqrt of the sum, not hypot: pixel coordinates cannot overflow, and hypot is 5× slower.
            sd += w(i) * ((p.x - cx) * (p.x - cx) + (p.y - cy) * (p.y - cy)).sqrt();
        }
        let d = sd / sw;
        let scale = cx.abs().max(cy.abs());
        if !(d.is_finite() && scale.is_finite() && d > 0.0 && d > SPREAD_TOL * scale) {
            return None;
        }
        Some(Normalization {
            cx,
            cy,
            s: std::f64::consts::SQRT_2 / d,
        })
    }

    /// The normalized coordinates of `p`.
    #[inline]
    pub(crate) fn apply(&self, p: &Point2<f64>) -> (f64, f64) {
        (self.s * (p.x - self.cx), self.s * (p.y - self.cy))
    }

    /// The normalizing similarity `T` as a homogeneous matrix.
    pub(crate) fn matrix(&self) -> Matrix3<f64> {
        let s = self.s;
        Matrix3::new(s, 0.0, -s * self.cx, 0.0, s, -s * self.cy, 0.0, 0.0, 1.0)
    }

    /// `T⁻¹` as a homogeneous matrix.
    pub(crate) fn inverse_matrix(&self) -> Matrix3<f64> {
        let r = 1.0 / self.s;
        Matrix3::new(r, 0.0, self.cx, 0.0, r, self.cy, 0.0, 0.0, 1.0)
    }
}

/// Checks optional weights: same length as the data, finite and non-negative. Returns the number of
/// strictly positive weights (`n` without weights), or `None` when the weights are invalid.
pub(crate) fn positive_weight_count(n: usize, weights: Option<&[f64]>) -> Option<usize> {
    match weights {
        None => Some(n),
        Some(w) => {
            if w.len() != n || w.iter().any(|&x| !(x.is_finite() && x >= 0.0)) {
                None
            } else {
                Some(w.iter().filter(|&&x| x > 0.0).count())
            }
        }
    }
}

/// Whether every coordinate is finite.
pub(crate) fn all_finite_2(points: &[Point2<f64>]) -> bool {
    points.iter().all(|p| p.x.is_finite() && p.y.is_finite())
}

/// The unit right singular vector of the smallest singular value of an `m × 9` system (`m ≥ 1`; rows
/// of zeros are added up to nine rows so that all nine singular vectors exist). `None` when the
/// null space is not one-dimensional (the second-smallest singular value is below [`RANK_TOL`]
/// relative to the largest) or the SVD does not converge.
///
/// Complexity: O(m) (Householder bidiagonalization of an `m × 9` matrix).
pub(crate) fn smallest_right_singular_vector(a: DMatrix<f64>) -> Option<[f64; 9]> {
    if a.ncols() != 9 || a.nrows() == 0 || a.iter().any(|v| !v.is_finite()) {
        return None;
    }
    if a.nrows() >= NORMAL_EQUATIONS_MIN_ROWS {
        return smallest_eigenvector_of_normal_equations(&a);
    }
    let a = if a.nrows() < 9 {
        a.resize_vertically(9, 0.0)
    } else {
        a
    };
    let svd = a.try_svd(false, true, f64::EPSILON, 10_000)?;
    let v_t = svd.v_t?;
    let s = &svd.singular_values;
    if s.len() != 9 {
        return None;
    }
    let imin = s.imin();
    let smax = s.max();
    let second = s
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != imin)
        .map(|(_, &v)| v)
        .fold(f64::INFINITY, f64::min);
    if !(smax > 0.0 && second > RANK_TOL * smax) {
        return None;
    }
    let mut out = [0.0; 9];
    for (o, v) in out.iter_mut().zip(v_t.row(imin).iter()) {
        *o = *v;
    }
    Some(out)
}

/// From this many rows on, [`smallest_right_singular_vector`] solves the 9 × 9 normal equations
/// instead of a thin SVD of the whole system (O(m) multiply-adds and one fixed-size eigensolve
/// instead of a Householder bidiagonalization of `m × 9`: several times faster for the refits of
/// robust estimation). The inputs are Hartley-normalized, so squaring the condition number costs
/// no accuracy that matters (the tests hold noise-free fits to 1e-8 px).
const NORMAL_EQUATIONS_MIN_ROWS: usize = 32;

/// The eigenvector of the smallest eigenvalue of `AᵀA` (the smallest right singular vector of
/// `A`), with the same rank check as [`smallest_right_singular_vector`] on `σ = √λ`.
fn smallest_eigenvector_of_normal_equations(a: &DMatrix<f64>) -> Option<[f64; 9]> {
    let ata = a.tr_mul(a);
    let m = nalgebra::SMatrix::<f64, 9, 9>::from_fn(|r, c| ata[(r, c)]);
    let eig = nalgebra::SymmetricEigen::try_new(m, f64::EPSILON, 10_000)?;
    let ev = &eig.eigenvalues;
    let imin = ev.imin();
    let lmax = ev.max();
    let second = ev
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != imin)
        .map(|(_, &v)| v)
        .fold(f64::INFINITY, f64::min);
    if !(lmax > 0.0 && second.max(0.0).sqrt() > RANK_TOL * lmax.sqrt()) {
        return None;
    }
    let v = eig.eigenvectors.column(imin);
    let norm = v.norm();
    if !(norm > 0.0 && norm.is_finite()) {
        return None;
    }
    let mut out = [0.0; 9];
    for (o, x) in out.iter_mut().zip(v.iter()) {
        *o = x / norm;
    }
    Some(out)
}

/// The unit null vector of an `8 × 9` matrix given by its rows, without heap allocation.
///
/// Method: Householder QR with column pivoting of `M = Aᵀ` (9 × 8; its columns are the rows of `A`);
/// the null space of `A` is the orthogonal complement of the column space of `M`, i.e. the last
/// column of `Q = H₀ H₁ ⋯ H₇`, computed as `Q e₈`. `None` when a pivot falls below [`RANK_TOL`] times
/// the first (rank < 8: the null space is not one-dimensional) or on non-finite values.
///
/// Complexity: about 1.2k flops.
#[allow(clippy::needless_range_loop)] // triangular index ranges read clearer than iterator chains
pub(crate) fn null_vector_8x9(rows: &[[f64; 9]; 8]) -> Option<[f64; 9]> {
    null_vector_8x9_lu(rows).or_else(|| null_vector_8x9_qr(rows))
}

/// A row pivot smaller than this fraction of the first pivot triggers a complete pivot search.
const PARTIAL_PIVOT_FRACTION: f64 = 1e-3;

/// Null vector of an 8 × 9 system by Gaussian elimination (row pivoting, complete pivoting where a
/// column has no usable pivot) and back substitution (about 500 flops, a third of the QR path). `None` when a pivot falls below
/// [`RANK_TOL`] times the first, where the caller falls back to the QR path.
#[allow(clippy::needless_range_loop)] // triangular index ranges read clearer than iterator chains
fn null_vector_8x9_lu(rows: &[[f64; 9]; 8]) -> Option<[f64; 9]> {
    let mut m = *rows;
    // perm[j] = original column now at position j.
    let mut perm = [0usize, 1, 2, 3, 4, 5, 6, 7, 8];
    let mut first = 0.0;
    for k in 0..8 {
        // Partial (row) pivoting in column k; the complete search over the remaining block only
        // when column k has no usable pivot.
        let (mut pr, mut pc, mut best) = (k, k, -1.0);
        for r in k..8 {
            let v = m[r][k].abs();
            if v > best {
                best = v;
                pr = r;
            }
        }
        if k == 0 || !(best > PARTIAL_PIVOT_FRACTION * first) {
            best = -1.0;
            for r in k..8 {
                for c in k..9 {
                    let v = m[r][c].abs();
                    if v > best {
                        best = v;
                        pr = r;
                        pc = c;
                    }
                }
            }
        }
        if k == 0 {
            first = best;
            if !(first > 0.0 && first.is_finite()) {
                return None;
            }
        }
        if !(best > RANK_TOL * first) {
            return None;
        }
        m.swap(k, pr);
        if pc != k {
            for row in m.iter_mut() {
                row.swap(k, pc);
            }
            perm.swap(k, pc);
        }
        let inv = 1.0 / m[k][k];
        for r in k + 1..8 {
            let f = m[r][k] * inv;
            if f != 0.0 {
                for c in k..9 {
                    m[r][c] -= f * m[k][c];
                }
            }
        }
    }
    // Free variable: the column at position 8 = 1; back substitution for positions 7..0.
    let mut x = [0.0f64; 9];
    x[8] = 1.0;
    for k in (0..8).rev() {
        let mut s = 0.0;
        for c in k + 1..9 {
            s += m[k][c] * x[c];
        }
        x[k] = -s / m[k][k];
    }
    let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let mut out = [0.0f64; 9];
    for (j, &orig) in perm.iter().enumerate() {
        out[orig] = x[j] / norm;
    }
    Some(out)
}

/// Null vector of an 8 × 9 system by Householder QR with column pivoting (see
/// [`null_vector_8x9`]).
#[allow(clippy::needless_range_loop)] // triangular index ranges read clearer than iterator chains
fn null_vector_8x9_qr(rows: &[[f64; 9]; 8]) -> Option<[f64; 9]> {
    let mut cols = *rows;
    let mut vs = [[0.0f64; 9]; 8];
    let mut vtv = [0.0f64; 8];
    let mut r00 = 0.0;
    for k in 0..8 {
        // Pivot: the remaining column with the largest norm below row k.
        let mut p = k;
        let mut best = -1.0;
        for j in k..8 {
            let mut s = 0.0;
            for i in k..9 {
                s += cols[j][i] * cols[j][i];
            }
            if s > best {
                best = s;
                p = j;
            }
        }
        cols.swap(k, p);
        let alpha = best.sqrt();
        if k == 0 {
            r00 = alpha;
            if !(r00 > 0.0 && r00.is_finite()) {
                return None;
            }
        }
        if alpha.is_nan() || alpha <= RANK_TOL * r00 {
            return None;
        }
        // Householder vector v = x + sign(x₀)·|x|·e₀ on rows k..9.
        let x0 = cols[k][k];
        let mut v = [0.0f64; 9];
        v[k] = x0 + if x0 >= 0.0 { alpha } else { -alpha };
        v[k + 1..].copy_from_slice(&cols[k][k + 1..]);
        let mut n2 = 0.0;
        for i in k..9 {
            n2 += v[i] * v[i];
        }
        if n2.is_nan() || n2 <= 0.0 {
            return None;
        }
        for j in k + 1..8 {
            let mut d = 0.0;
            for i in k..9 {
                d += v[i] * cols[j][i];
            }
            let f = 2.0 * d / n2;
            for i in k..9 {
                cols[j][i] -= f * v[i];
            }
        }
        vs[k] = v;
        vtv[k] = n2;
    }
    let mut q = [0.0f64; 9];
    q[8] = 1.0;
    for k in (0..8).rev() {
        let mut d = 0.0;
        for i in k..9 {
            d += vs[k][i] * q[i];
        }
        let f = 2.0 * d / vtv[k];
        for i in k..9 {
            q[i] -= f * vs[k][i];
        }
    }
    q.iter().all(|v| v.is_finite()).then_some(q)
}

/// The row `b ⊗ a` of the epipolar system `bᵀ M a = 0` in the row-major entries of `M`.
#[inline]
fn epipolar_row(a: [f64; 3], b: [f64; 3]) -> [f64; 9] {
    [
        b[0] * a[0],
        b[0] * a[1],
        b[0] * a[2],
        b[1] * a[0],
        b[1] * a[1],
        b[1] * a[2],
        b[2] * a[0],
        b[2] * a[1],
        b[2] * a[2],
    ]
}

/// `m / ‖m‖_F`, or `None` if the norm is zero or non-finite.
pub(crate) fn unit_frobenius(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let n = m.norm();
    (n > 0.0 && n.is_finite()).then(|| m / n)
}

/// The closest rank-2 matrix (Frobenius): the smallest singular value set to zero.
fn enforce_rank2(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.try_svd(true, true, f64::EPSILON, 1_000)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut s = svd.singular_values;
    let imin = s.imin();
    s[imin] = 0.0;
    Some(u * Matrix3::from_diagonal(&s) * v_t)
}

/// The closest essential matrix (Frobenius) up to scale: singular values replaced by `(1, 1, 0)`,
/// then scaled to unit Frobenius norm (singular values `(1/√2, 1/√2, 0)`).
fn project_essential(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.try_svd(true, true, f64::EPSILON, 1_000)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    let imin = svd.singular_values.imin();
    let mut s = Vector3::repeat(std::f64::consts::FRAC_1_SQRT_2);
    s[imin] = 0.0;
    let e = u * Matrix3::from_diagonal(&s) * v_t;
    e.iter().all(|v| v.is_finite()).then_some(e)
}

/// Row-major nine-vector to a matrix.
#[inline]
pub(crate) fn mat_from_row_major(f: &[f64; 9]) -> Matrix3<f64> {
    Matrix3::new(f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8])
}

/// From the normalized-coordinate null vector to the final F: rank 2, denormalize, unit Frobenius.
fn finish_fundamental(
    f: &[f64; 9],
    na: &Normalization,
    nb: &Normalization,
) -> Option<Matrix3<f64>> {
    let fn_ = enforce_rank2(&mat_from_row_major(f))?;
    let f = nb.matrix().transpose() * fn_ * na.matrix();
    unit_frobenius(&f)
}

/// Fundamental matrix from `n ≥ 8` pixel correspondences by the normalized eight-point algorithm.
///
/// Method (Hartley 1997): each image is normalized (translate to the weighted centroid, scale the
/// weighted mean distance to √2); the weighted least-squares solution of `p_Bᵀ F p_A = 0`
/// (minimize `Σ wᵢ (p_Bᵢᵀ F p_Aᵢ)²` with `‖F‖ = 1`) is the right singular vector of the smallest
/// singular value; its smallest singular value is then zeroed (rank 2), and the result is
/// denormalized `F = T_Bᵀ F̂ T_A` and scaled to unit Frobenius norm.
///
/// Arguments: `a`, `b` — pixels `(column, row)` in images A and B (same length); `weights` — optional
/// per-correspondence weights `≥ 0` (e.g. IRLS weights in `[0, 1]`); zero-weight correspondences are
/// ignored.
///
/// Returns `None` with fewer than 8 positively weighted correspondences, mismatched lengths,
/// non-finite input or invalid weights, or a degenerate system (null space of dimension > 1: e.g.
/// coincident points, all points of one image on a line, a planar scene without noise).
///
/// Complexity: O(n) time and memory (one SVD of an `n × 9` matrix).
///
/// ```
/// use nalgebra::{Matrix3, Point2, Vector3};
/// use topomap_geometry::eight_point::fundamental_8pt;
/// // Pure sideways motion with identical cameras: F ∝ [e]×, epipolar lines are the rows.
/// let mut a = Vec::new();
/// let mut b = Vec::new();
/// for i in 0..12 {
///     let x = Vector3::new((i % 4) as f64 - 1.5, (i / 4) as f64 - 1.0, 4.0 + (i % 3) as f64);
///     let xb = x + Vector3::new(-1.0, 0.0, 0.0);
///     a.push(Point2::new(500.0 * x.x / x.z + 320.0, 500.0 * x.y / x.z + 240.0));
///     b.push(Point2::new(500.0 * xb.x / xb.z + 320.0, 500.0 * xb.y / xb.z + 240.0));
/// }
/// let f = fundamental_8pt(&a, &b, None).unwrap();
/// for (pa, pb) in a.iter().zip(&b) {
///     let r = pb.to_homogeneous().dot(&(f * pa.to_homogeneous()));
///     assert!(r.abs() < 1e-9);
/// }
/// assert!((f.norm() - 1.0).abs() < 1e-12);
/// ```
pub fn fundamental_8pt(
    a: &[Point2<f64>],
    b: &[Point2<f64>],
    weights: Option<&[f64]>,
) -> Option<Matrix3<f64>> {
    let n = a.len();
    if b.len() != n || positive_weight_count(n, weights)? < 8 {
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
    let mut m = DMatrix::<f64>::zeros(rows.len(), 9);
    for (r, &(i, w)) in rows.iter().enumerate() {
        let (pa, pb) = (a.get(i)?, b.get(i)?);
        let (xa, ya) = na.apply(pa);
        let (xb, yb) = nb.apply(pb);
        let sw = w.sqrt();
        let row = epipolar_row([xa, ya, 1.0], [xb, yb, 1.0]);
        for (c, v) in row.iter().enumerate() {
            m[(r, c)] = sw * v;
        }
    }
    let f = smallest_right_singular_vector(m)?;
    finish_fundamental(&f, &na, &nb)
}

/// Fundamental matrix from exactly eight pixel correspondences, without heap allocation.
///
/// Same method and result (up to sign and rounding) as [`fundamental_8pt`] without weights, but the
/// null vector of the normalized `8 × 9` system comes from a column-pivoted Householder QR of its
/// transpose (stack arrays only), and rank 2 is enforced with a 3 × 3 SVD.
///
/// Returns `None` on non-finite input or a rank-deficient system (repeated correspondences, seven or
/// more points of one image on a line, …).
///
/// Complexity: constant; about 1.2 µs per solve in release on the development machine.
///
/// ```
/// use nalgebra::{Point2, Vector3};
/// use topomap_geometry::eight_point::fundamental_8pt_minimal;
/// let xs = [(-1.0, -0.5, 4.0), (1.0, -0.7, 5.0), (0.3, 0.8, 6.0), (-0.8, 0.6, 4.5),
///           (0.1, -0.1, 7.0), (1.2, 0.9, 5.5), (-1.3, 0.2, 6.5), (0.6, -0.9, 4.2)];
/// let (mut a, mut b) = ([Point2::origin(); 8], [Point2::origin(); 8]);
/// for (i, &(x, y, z)) in xs.iter().enumerate() {
///     let xb = Vector3::new(x - 0.5, y + 0.1, z - 0.3);
///     a[i] = Point2::new(600.0 * x / z + 320.0, 600.0 * y / z + 240.0);
///     b[i] = Point2::new(600.0 * xb.x / xb.z + 320.0, 600.0 * xb.y / xb.z + 240.0);
/// }
/// let f = fundamental_8pt_minimal(&a, &b).unwrap();
/// for (pa, pb) in a.iter().zip(&b) {
///     assert!(pb.to_homogeneous().dot(&(f * pa.to_homogeneous())).abs() < 1e-9);
/// }
/// ```
pub fn fundamental_8pt_minimal(a: &[Point2<f64>; 8], b: &[Point2<f64>; 8]) -> Option<Matrix3<f64>> {
    if !(all_finite_2(a) && all_finite_2(b)) {
        return None;
    }
    let na = Normalization::new(a, None)?;
    let nb = Normalization::new(b, None)?;
    let mut rows = [[0.0f64; 9]; 8];
    for ((row, pa), pb) in rows.iter_mut().zip(a).zip(b) {
        let (xa, ya) = na.apply(pa);
        let (xb, yb) = nb.apply(pb);
        *row = epipolar_row([xa, ya, 1.0], [xb, yb, 1.0]);
    }
    let f = null_vector_8x9(&rows)?;
    finish_fundamental(&f, &na, &nb)
}

/// A fundamental matrix whose relative determinant `|det F| / ‖F‖³` is below this is taken as
/// rank 2.
const RANK2_DET_TOL: f64 = 1e-14;

/// [`fundamental_8pt_minimal`] without the rank-2 projection: a RANSAC hypothesis. Scoring does
/// not need rank 2 and the 3×3 SVD of the projection is a third of the minimal solver's time; the
/// non-minimal refits and [`MinimalSolver::to_two_view`] enforce it.
fn fundamental_8pt_hypothesis(a: &[Point2<f64>; 8], b: &[Point2<f64>; 8]) -> Option<Matrix3<f64>> {
    if !(all_finite_2(a) && all_finite_2(b)) {
        return None;
    }
    let na = Normalization::new(a, None)?;
    let nb = Normalization::new(b, None)?;
    let mut rows = [[0.0f64; 9]; 8];
    for ((row, pa), pb) in rows.iter_mut().zip(a).zip(b) {
        let (xa, ya) = na.apply(pa);
        let (xb, yb) = nb.apply(pb);
        *row = epipolar_row([xa, ya, 1.0], [xb, yb, 1.0]);
    }
    let f = null_vector_8x9(&rows)?;
    unit_frobenius(&(nb.matrix().transpose() * mat_from_row_major(&f) * na.matrix()))
}

/// The unit vector along `v`, as an array, or `None` for a zero or non-finite vector.
#[inline]
fn unit3(v: &Vector3<f64>) -> Option<[f64; 3]> {
    let n = v.norm();
    (n > 0.0 && n.is_finite()).then(|| [v.x / n, v.y / n, v.z / n])
}

/// Essential matrix from `n ≥ 8` bearing correspondences by the linear eight-point algorithm.
///
/// Method (Longuet-Higgins 1981): the weighted least-squares solution of `b_Bᵀ E b_A = 0` on the unit
/// bearings (each is normalized to unit length; no division by `z`, so panoramic bearings with
/// `z ≤ 0` work), the right singular vector of the smallest singular value of the `n × 9` system, is
/// projected onto the essential manifold (singular values `(1, 1, 0)`) and scaled to unit Frobenius
/// norm. The sign of E is arbitrary.
///
/// Arguments: `a`, `b` — bearings in A's and B's camera frames (same length, any non-zero length);
/// `weights` — optional per-correspondence weights `≥ 0`.
///
/// Returns `None` with fewer than 8 positively weighted correspondences, mismatched lengths,
/// non-finite or zero bearings, invalid weights, or a degenerate system (e.g. pure rotation without
/// noise, coincident bearings).
///
/// Complexity: O(n).
///
/// ```
/// use nalgebra::Vector3;
/// use topomap_geometry::eight_point::essential_8pt;
/// // B is A moved 1 m to the right (t = (−1, 0, 0)); points all around, some behind (z < 0).
/// let (mut a, mut b) = (Vec::new(), Vec::new());
/// for i in 0..20 {
///     let th = i as f64 * 0.7;
///     let x = Vector3::new(5.0 * th.cos(), (i % 5) as f64 - 2.0, 5.0 * th.sin());
///     a.push(x.normalize());
///     b.push((x - Vector3::new(1.0, 0.0, 0.0)).normalize());
/// }
/// let e = essential_8pt(&a, &b, None).unwrap();
/// for (ba, bb) in a.iter().zip(&b) {
///     assert!(bb.dot(&(e * ba)).abs() < 1e-10);
/// }
/// ```
pub fn essential_8pt(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    weights: Option<&[f64]>,
) -> Option<Matrix3<f64>> {
    let n = a.len();
    if b.len() != n || positive_weight_count(n, weights)? < 8 {
        return None;
    }
    if !a.iter().chain(b).all(|v| v.iter().all(|x| x.is_finite())) {
        return None;
    }
    let rows: Vec<(usize, f64)> = (0..n)
        .map(|i| (i, weights.and_then(|w| w.get(i)).copied().unwrap_or(1.0)))
        .filter(|&(_, w)| w > 0.0)
        .collect();
    let mut ua = Vec::with_capacity(rows.len());
    let mut ub = Vec::with_capacity(rows.len());
    for &(i, _) in &rows {
        ua.push(unit3(a.get(i)?)?);
        ub.push(unit3(b.get(i)?)?);
    }
    let ca = bearing_conditioner(&ua);
    let cb = bearing_conditioner(&ub);
    let mut m = DMatrix::<f64>::zeros(rows.len(), 9);
    for (r, &(_, w)) in rows.iter().enumerate() {
        let sw = w.sqrt();
        for (c, v) in epipolar_row(apply3(&ca, ua[r]), apply3(&cb, ub[r]))
            .iter()
            .enumerate()
        {
            m[(r, c)] = sw * v;
        }
    }
    let e = smallest_right_singular_vector(m)?;
    project_essential(&(cb.transpose() * mat_from_row_major(&e) * ca))
}

/// Hartley-style conditioning of unit bearings: rotate the mean bearing onto +z, then scale x and y
/// so that their RMS is 1 (the tangent-plane analogue of Hartley's normalization). Without it, the
/// linear 8-point system of a narrow-field camera is badly conditioned (x, y ≪ z). Bearings spread
/// over the sphere (panoramas: mean bearing shorter than 1/2) are already well conditioned and get
/// the identity.
fn bearing_conditioner(v: &[[f64; 3]]) -> Matrix3<f64> {
    let n = v.len().max(1) as f64;
    let mean = v.iter().fold(Vector3::zeros(), |acc, u| {
        acc + Vector3::new(u[0], u[1], u[2])
    }) / n;
    let len = mean.norm();
    if !(len > 0.5) {
        return Matrix3::identity();
    }
    let Some(q) = nalgebra::Rotation3::rotation_between(&(mean / len), &Vector3::z()) else {
        return Matrix3::identity();
    };
    let q = *q.matrix();
    let mut sq = 0.0;
    for u in v {
        let r = q * Vector3::new(u[0], u[1], u[2]);
        sq += r.x * r.x + r.y * r.y;
    }
    let rms = (sq / (2.0 * n)).sqrt();
    if !(rms > 1e-12 && rms.is_finite()) {
        return Matrix3::identity();
    }
    Matrix3::from_diagonal(&Vector3::new(1.0 / rms, 1.0 / rms, 1.0)) * q
}

#[inline]
fn apply3(c: &Matrix3<f64>, u: [f64; 3]) -> [f64; 3] {
    let r = c * Vector3::new(u[0], u[1], u[2]);
    [r.x, r.y, r.z]
}

/// Essential matrix from exactly eight bearing correspondences without heap allocation (the
/// minimal path of [`EightPointE`]).
fn essential_8pt_minimal(a: &[Vector3<f64>; 8], b: &[Vector3<f64>; 8]) -> Option<Matrix3<f64>> {
    let mut ua = [[0.0f64; 3]; 8];
    let mut ub = [[0.0f64; 3]; 8];
    for k in 0..8 {
        ua[k] = unit3(&a[k])?;
        ub[k] = unit3(&b[k])?;
    }
    let ca = bearing_conditioner(&ua);
    let cb = bearing_conditioner(&ub);
    let mut rows = [[0.0f64; 9]; 8];
    for (k, row) in rows.iter_mut().enumerate() {
        *row = epipolar_row(apply3(&ca, ua[k]), apply3(&cb, ub[k]));
    }
    let e = null_vector_8x9(&rows)?;
    project_essential(&(cb.transpose() * mat_from_row_major(&e) * ca))
}

/// Gathers the eight samples at `sample` from `a` and `b`; `None` if `sample` does not have eight
/// entries or an index is out of range.
fn gather8<T: Copy>(a: &[T], b: &[T], sample: &[usize], zero: T) -> Option<([T; 8], [T; 8])> {
    if sample.len() != 8 {
        return None;
    }
    let (mut sa, mut sb) = ([zero; 8], [zero; 8]);
    for (k, &i) in sample.iter().enumerate() {
        sa[k] = *a.get(i)?;
        sb[k] = *b.get(i)?;
    }
    Some((sa, sb))
}

/// Gathers `indices` (and their weights) for a refit; `None` on an out-of-range index or weights of
/// the wrong length.
fn gather_refit<T: Copy>(
    a: &[T],
    b: &[T],
    indices: &[usize],
    weights: Option<&[f64]>,
) -> Option<(Vec<T>, Vec<T>)> {
    if weights.is_some_and(|w| w.len() != indices.len()) {
        return None;
    }
    let mut sa = Vec::with_capacity(indices.len());
    let mut sb = Vec::with_capacity(indices.len());
    for &i in indices {
        sa.push(*a.get(i)?);
        sb.push(*b.get(i)?);
    }
    Some((sa, sb))
}

/// Whether eight pixels are usable for the eight-point system: finite, no two (nearly) coincident
/// (closer than [`REPEAT_TOL`] times the RMS spread), and no seven of them (nearly) collinear (seven
/// collinear points contribute at most six independent rows, so the system would have rank < 8).
///
/// Complexity: 28 distance tests and 8 closed-form 2 × 2 scatter tests.
fn eight_pixels_ok(p: &[Point2<f64>; 8]) -> bool {
    if !all_finite_2(p) {
        return false;
    }
    let (mut mx, mut my) = (0.0, 0.0);
    for q in p {
        mx += q.x;
        my += q.y;
    }
    mx /= 8.0;
    my /= 8.0;
    let mut c = [(0.0f64, 0.0f64); 8];
    let (mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (ci, q) in c.iter_mut().zip(p) {
        let (x, y) = (q.x - mx, q.y - my);
        *ci = (x, y);
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
    }
    let spread2 = (sxx + syy) / 8.0;
    if !(spread2 > 0.0 && spread2.is_finite()) {
        return false;
    }
    let min_d2 = REPEAT_TOL * REPEAT_TOL * spread2;
    for i in 0..8 {
        for j in i + 1..8 {
            let (Some(&(xi, yi)), Some(&(xj, yj))) = (c.get(i), c.get(j)) else {
                return false;
            };
            let d2 = (xi - xj) * (xi - xj) + (yi - yj) * (yi - yj);
            if d2 <= min_d2 {
                return false;
            }
        }
    }
    // Leave-one-out scatter of seven points: collinear iff det ≪ trace².
    for &(x, y) in &c {
        let n = 7.0;
        let (ax, ay) = ((sx - x) / n, (sy - y) / n);
        let cxx = (sxx - x * x) / n - ax * ax;
        let cyy = (syy - y * y) / n - ay * ay;
        let cxy = (sxy - x * y) / n - ax * ay;
        let tr = cxx + cyy;
        let det = cxx * cyy - cxy * cxy;
        if !(tr > 0.0 && det > COLLINEAR_VAR_TOL * tr * tr) {
            return false;
        }
    }
    true
}

/// The normalized eight-point algorithm for the fundamental matrix as a [`MinimalSolver`] kernel.
///
/// - Model: `F` (`Matrix3<f64>`, unit Frobenius norm, rank 2) with `p_Bᵀ F p_A = 0`.
/// - [`solve`](MinimalSolver::solve) (for `EightPointF`: the minimal system without the rank-2
///   projection, which [`to_two_view`](MinimalSolver::to_two_view) and the refits apply): [`fundamental_8pt_minimal`] on the eight sample pixels (at most
///   one model).
/// - [`residuals`](MinimalSolver::residuals): squared Sampson distance in pixels²
///   ([`residual::sampson_pixel_sq`]).
/// - [`refit`](MinimalSolver::refit): weighted [`fundamental_8pt`] on the given indices.
/// - [`sample_ok`](MinimalSolver::sample_ok): rejects non-finite, repeated, or (seven or more)
///   collinear points in either image.
/// - [`to_two_view`](MinimalSolver::to_two_view): kind [`ModelKind::Fundamental`], no pose.
#[derive(Debug, Clone, Copy, Default)]
pub struct EightPointF;

impl MinimalSolver for EightPointF {
    type Model = Matrix3<f64>;
    const SAMPLE_SIZE: usize = 8;
    const MAX_MODELS: usize = 1;

    fn space(&self) -> Space {
        Space::Pixels
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<Self::Model>) {
        let Some((a, b)) = data.pixels() else {
            return;
        };
        let Some((sa, sb)) = gather8(a, b, sample, Point2::origin()) else {
            return;
        };
        if let Some(f) = fundamental_8pt_hypothesis(&sa, &sb) {
            out.push(f);
        }
    }

    fn residual(&self, model: &Self::Model, data: &Correspondences, i: usize) -> f64 {
        match data.pixel_pair(i) {
            Some((pa, pb)) => residual::sampson_pixel_sq(model, pa, pb),
            None => f64::INFINITY,
        }
    }

    /// Weighted 8-point on `indices`, with each row also divided by its Sampson gradient under
    /// `start` (when `start` is a valid F), so that the linear fit minimizes the Sampson distance
    /// to first order instead of the algebraic error.
    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        start: &Self::Model,
        out: &mut Vec<Self::Model>,
    ) {
        let Some((a, b)) = data.pixels() else {
            return;
        };
        let Some((sa, sb)) = gather_refit(a, b, indices, weights) else {
            return;
        };
        let w = sampson_weights(weights, sa.len(), |k| {
            let pa = Vector3::new(sa[k].x, sa[k].y, 1.0);
            let pb = Vector3::new(sb[k].x, sb[k].y, 1.0);
            let fa = start * pa;
            let ftb = start.transpose() * pb;
            fa.x * fa.x + fa.y * fa.y + ftb.x * ftb.x + ftb.y * ftb.y
        });
        if let Some(f) = fundamental_8pt(&sa, &sb, w.as_deref().or(weights)) {
            out.push(f);
        }
    }

    fn sample_ok(&self, data: &Correspondences, sample: &[usize]) -> bool {
        let Some((a, b)) = data.pixels() else {
            return false;
        };
        gather8(a, b, sample, Point2::origin())
            .is_some_and(|(sa, sb)| eight_pixels_ok(&sa) && eight_pixels_ok(&sb))
    }

    fn to_two_view(
        &self,
        model: &Self::Model,
        _data: &Correspondences,
        _inliers: &[usize],
    ) -> TwoViewModel {
        // Hypotheses are scored without the rank-2 projection; the reported F has rank 2. A model
        // from a refit is rank 2 already: projecting it again through nalgebra's 3×3 SVD of the
        // pixel-scaled F (entries spanning ~8 orders of magnitude) would only add rounding error.
        let n = model.norm();
        let matrix = if n > 0.0 && (model.determinant() / (n * n * n)).abs() > RANK2_DET_TOL {
            enforce_rank2(model)
                .and_then(|f| unit_frobenius(&f))
                .unwrap_or(*model)
        } else {
            *model
        };
        TwoViewModel {
            kind: ModelKind::Fundamental,
            matrix,
            pose: None,
        }
    }
}

/// The linear eight-point algorithm for the essential matrix on bearings as a [`MinimalSolver`].
///
/// - Model: `E` (`Matrix3<f64>`, singular values `(1/√2, 1/√2, 0)`) with `b_Bᵀ E b_A = 0`.
/// - [`solve`](MinimalSolver::solve): the eight-point system on the sample bearings (no heap
///   allocation), projected onto the essential manifold (at most one model).
/// - [`residuals`](MinimalSolver::residuals): squared angular Sampson error in radians²
///   ([`residual::sampson_bearing_sq`]).
/// - [`refit`](MinimalSolver::refit): weighted [`essential_8pt`] on the given indices.
/// - [`sample_ok`](MinimalSolver::sample_ok): rejects non-finite, zero or repeated bearings.
/// - [`model_ok`](MinimalSolver::model_ok): cheirality — the best of the four poses
///   ([`pose::pose_from_essential`]) has at least 7 of the 8 sample points in front of both cameras.
/// - [`to_two_view`](MinimalSolver::to_two_view): kind [`ModelKind::Essential`] with the pose chosen
///   by cheirality over the inliers.
#[derive(Debug, Clone, Copy, Default)]
pub struct EightPointE;

impl MinimalSolver for EightPointE {
    type Model = Matrix3<f64>;
    const SAMPLE_SIZE: usize = 8;
    const MAX_MODELS: usize = 1;

    fn space(&self) -> Space {
        Space::Bearings
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<Self::Model>) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        let Some((sa, sb)) = gather8(a, b, sample, Vector3::zeros()) else {
            return;
        };
        if let Some(e) = essential_8pt_minimal(&sa, &sb) {
            out.push(e);
        }
    }

    fn residual(&self, model: &Self::Model, data: &Correspondences, i: usize) -> f64 {
        match data.bearing_pair(i) {
            Some((va, vb)) => residual::sampson_bearing_sq(model, va, vb),
            None => f64::INFINITY,
        }
    }

    /// Appends two candidates: the weighted 8-point on `indices`, with each row also divided by its
    /// spherical Sampson gradient under `start` (when `start` is a valid E), so that the linear fit
    /// minimizes the angular Sampson error to first order instead of the algebraic error; and the
    /// Levenberg–Marquardt pose refinement of `start` ([`FivePoint::refine_essential`](crate::five_point::FivePoint::refine_essential)).
    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        start: &Self::Model,
        out: &mut Vec<Self::Model>,
    ) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        let Some((sa, sb)) = gather_refit(a, b, indices, weights) else {
            return;
        };
        let w = sampson_weights(weights, sa.len(), |k| {
            let (va, vb) = (sa[k].normalize(), sb[k].normalize());
            let ea = start * va;
            let etb = start.transpose() * vb;
            let c = vb.dot(&ea);
            ea.norm_squared() + etb.norm_squared() - 2.0 * c * c
        });
        if let Some(e) = essential_8pt(&sa, &sb, w.as_deref().or(weights)) {
            out.push(e);
        }
        // The linear fit is rank deficient on (near-)planar scenes; a pose refinement from the
        // current model is not, so offer it too and let the robust estimator keep the better one.
        if let Some(e) =
            crate::five_point::FivePoint.refine_essential(start, data, indices, weights)
        {
            out.push(e);
        }
    }

    fn sample_ok(&self, data: &Correspondences, sample: &[usize]) -> bool {
        let Some((a, b)) = data.bearings() else {
            return false;
        };
        let Some((sa, sb)) = gather8(a, b, sample, Vector3::zeros()) else {
            return false;
        };
        let distinct = |v: &[Vector3<f64>; 8]| {
            let mut u = [[0.0f64; 3]; 8];
            for (ui, vi) in u.iter_mut().zip(v) {
                match unit3(vi) {
                    Some(x) => *ui = x,
                    None => return false,
                }
            }
            u.iter().enumerate().all(|(i, ui)| {
                u.iter().skip(i + 1).all(|uj| {
                    let d2: f64 = ui.iter().zip(uj).map(|(x, y)| (x - y) * (x - y)).sum();
                    d2 > REPEAT_TOL * REPEAT_TOL
                })
            })
        };
        distinct(&sa) && distinct(&sb)
    }

    fn model_ok(&self, model: &Self::Model, data: &Correspondences, sample: &[usize]) -> bool {
        let Some((a, b)) = data.bearings() else {
            return false;
        };
        if sample.iter().any(|&i| i >= a.len() || i >= b.len()) {
            return false;
        }
        pose::pose_from_essential(model, a, b, sample)
            .is_some_and(|(_, n)| n + 1 >= Self::SAMPLE_SIZE)
    }

    fn to_two_view(
        &self,
        model: &Self::Model,
        data: &Correspondences,
        inliers: &[usize],
    ) -> TwoViewModel {
        let pose = data.bearings().and_then(|(a, b)| {
            if inliers.iter().any(|&i| i >= a.len() || i >= b.len()) {
                return None;
            }
            pose::pose_from_essential(model, a, b, inliers).map(|(p, _)| p)
        });
        TwoViewModel {
            kind: ModelKind::Essential,
            matrix: *model,
            pose,
        }
    }
}

/// Row weights for a Sampson-weighted linear refit: `w_k / g_k` with `g_k` the squared Sampson
/// gradient of row `k` under the start model (`gradient(k)`), rescaled to a maximum of 1. `None`
/// (use the plain weights) when the start model gives no usable gradient, e.g. a zero matrix.
fn sampson_weights(
    weights: Option<&[f64]>,
    n: usize,
    gradient: impl Fn(usize) -> f64,
) -> Option<Vec<f64>> {
    let mut w = Vec::with_capacity(n);
    for k in 0..n {
        let g = gradient(k);
        let base = weights.and_then(|w| w.get(k)).copied().unwrap_or(1.0);
        if !(g.is_finite() && g > 0.0) {
            return None;
        }
        w.push(base / g);
    }
    let max = w.iter().copied().fold(0.0, f64::max);
    if !(max.is_finite() && max > 0.0) {
        return None;
    }
    w.iter_mut().for_each(|x| *x /= max);
    Some(w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A standard normal sample (Box–Muller; rand_distr is not a dependency).
    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = rng.random_range(f64::EPSILON..1.0);
        let u2: f64 = rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
    }

    fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
        loop {
            let v = Vector3::new(gauss(rng), gauss(rng), gauss(rng));
            if v.norm() > 1e-3 {
                return v.normalize();
            }
        }
    }

    fn random_rotation(rng: &mut ChaCha8Rng, max_angle: f64) -> Rotation3<f64> {
        let axis = Unit::new_normalize(random_unit(rng));
        Rotation3::from_axis_angle(&axis, rng.random_range(-max_angle..max_angle))
    }

    fn intrinsics(f: f64, cx: f64, cy: f64) -> Matrix3<f64> {
        Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0)
    }

    /// A planted two-view scene on pixels: points in front of both cameras.
    struct PixelScene {
        a: Vec<Point2<f64>>,
        b: Vec<Point2<f64>>,
        f: Matrix3<f64>,
    }

    fn project(k: &Matrix3<f64>, x: &Vector3<f64>) -> Point2<f64> {
        let p = k * x;
        Point2::new(p.x / p.z, p.y / p.z)
    }

    fn pixel_scene(
        rng: &mut ChaCha8Rng,
        n: usize,
        ka: &Matrix3<f64>,
        kb: &Matrix3<f64>,
    ) -> PixelScene {
        pixel_scene_extent(rng, n, ka, kb, 3.0)
    }

    /// Like [`pixel_scene`], with points within `±extent × ±2/3 extent` laterally.
    fn pixel_scene_extent(
        rng: &mut ChaCha8Rng,
        n: usize,
        ka: &Matrix3<f64>,
        kb: &Matrix3<f64>,
        extent: f64,
    ) -> PixelScene {
        let r = random_rotation(rng, 0.3);
        let t = random_unit(rng);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        while a.len() < n {
            let x = Vector3::new(
                rng.random_range(-extent..extent),
                rng.random_range(-extent * 2.0 / 3.0..extent * 2.0 / 3.0),
                rng.random_range(4.0..12.0),
            );
            let xb = r * x + t;
            if xb.z < 1.0 {
                continue;
            }
            a.push(project(ka, &x));
            b.push(project(kb, &xb));
        }
        let e = skew(&t) * r.matrix();
        let kai = ka.try_inverse().unwrap();
        let kbi = kb.try_inverse().unwrap();
        let f = kbi.transpose() * e * kai;
        PixelScene {
            a,
            b,
            f: f / f.norm(),
        }
    }

    /// Squared Sampson distance (pixels²), written out here so the tests do not depend on
    /// `crate::residual`.
    fn sampson_sq(f: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
        let (ha, hb) = (a.to_homogeneous(), b.to_homogeneous());
        let fa = f * ha;
        let ftb = f.transpose() * hb;
        let r = hb.dot(&fa);
        r * r / (fa.x * fa.x + fa.y * fa.y + ftb.x * ftb.x + ftb.y * ftb.y)
    }

    fn max_sampson(f: &Matrix3<f64>, a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(pa, pb)| sampson_sq(f, pa, pb).sqrt())
            .fold(0.0, f64::max)
    }

    fn mean_sampson(f: &Matrix3<f64>, a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(pa, pb)| sampson_sq(f, pa, pb).sqrt())
            .sum::<f64>()
            / a.len() as f64
    }

    fn rank2_ratio(f: &Matrix3<f64>) -> f64 {
        let s = f.svd(false, false).singular_values;
        s.min() / s.max()
    }

    fn first8(v: &[Point2<f64>]) -> [Point2<f64>; 8] {
        let mut out = [Point2::origin(); 8];
        out.copy_from_slice(&v[..8]);
        out
    }

    fn add_noise(rng: &mut ChaCha8Rng, p: &[Point2<f64>], sigma: f64) -> Vec<Point2<f64>> {
        p.iter()
            .map(|q| Point2::new(q.x + sigma * gauss(rng), q.y + sigma * gauss(rng)))
            .collect()
    }

    /// Plain (unnormalized) eight-point DLT on raw pixels, for comparison.
    fn unnormalized_8pt(a: &[Point2<f64>], b: &[Point2<f64>]) -> Matrix3<f64> {
        let mut m = DMatrix::<f64>::zeros(a.len(), 9);
        for (r, (pa, pb)) in a.iter().zip(b).enumerate() {
            let row = epipolar_row([pa.x, pa.y, 1.0], [pb.x, pb.y, 1.0]);
            for (c, v) in row.iter().enumerate() {
                m[(r, c)] = *v;
            }
        }
        let f = smallest_right_singular_vector(m).unwrap();
        let f = enforce_rank2(&mat_from_row_major(&f)).unwrap();
        f / f.norm()
    }

    #[test]
    fn fundamental_recovers_planted_model_noise_free() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let ka = intrinsics(800.0, 320.0, 240.0);
        let kb = intrinsics(700.0, 300.0, 250.0);
        for _ in 0..50 {
            let s = pixel_scene(&mut rng, 100, &ka, &kb);
            let f = fundamental_8pt(&s.a, &s.b, None).unwrap();
            assert!(max_sampson(&f, &s.a, &s.b) < 1e-8);
            assert!(rank2_ratio(&f) < 1e-10, "rank ratio {}", rank2_ratio(&f));
            assert!((f.norm() - 1.0).abs() < 1e-12);
            let d = (f - s.f).norm().min((f + s.f).norm());
            assert!(d < 1e-6, "distance to planted F {d}");

            let fm = fundamental_8pt_minimal(&first8(&s.a), &first8(&s.b)).unwrap();
            assert!(max_sampson(&fm, &s.a, &s.b) < 1e-8);
            assert!(rank2_ratio(&fm) < 1e-10);
            assert!((fm.norm() - 1.0).abs() < 1e-12);
            let f8 = fundamental_8pt(&s.a[..8], &s.b[..8], None).unwrap();
            assert!((fm - f8).norm().min((fm + f8).norm()) < 1e-6);
        }
    }

    #[test]
    fn fundamental_accurate_under_half_pixel_noise() {
        // Bound asserted: mean Sampson distance of the noise-free ground-truth points under the
        // estimate from 100 points with σ = 0.5 px Gaussian noise < 0.5 px, for each of 20 scenes.
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let k = intrinsics(800.0, 320.0, 240.0);
        for _ in 0..20 {
            let s = pixel_scene(&mut rng, 100, &k, &k);
            let na = add_noise(&mut rng, &s.a, 0.5);
            let nb = add_noise(&mut rng, &s.b, 0.5);
            let f = fundamental_8pt(&na, &nb, None).unwrap();
            let m = mean_sampson(&f, &s.a, &s.b);
            assert!(m < 0.5, "mean Sampson of GT points {m} px");
            assert!(rank2_ratio(&f) < 1e-10);
        }
    }

    #[test]
    fn fundamental_normalization_matters_at_large_pixel_coordinates() {
        // A 4000 × 3000 camera (f = 3000 px), points within about ±400 px of (2000, 1500), σ = 0.5 px:
        // the normalized estimate keeps the mean Sampson error of the ground-truth points below 1 px
        // in every scene; the unnormalized DLT exceeds 1 px in at least 8 of 10 (measured: 9 of 10,
        // 0.9–250 px, against 0.08–0.16 px normalized).
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let k = intrinsics(3000.0, 2000.0, 1500.0);
        let mut unnormalized_failures = 0;
        for _ in 0..10 {
            let s = pixel_scene_extent(&mut rng, 100, &k, &k, 0.5);
            let na = add_noise(&mut rng, &s.a, 0.5);
            let nb = add_noise(&mut rng, &s.b, 0.5);
            let f = fundamental_8pt(&na, &nb, None).unwrap();
            let m = mean_sampson(&f, &s.a, &s.b);
            assert!(m < 1.0, "normalized: mean Sampson {m} px");
            let fu = unnormalized_8pt(&na, &nb);
            if mean_sampson(&fu, &s.a, &s.b) >= 1.0 {
                unnormalized_failures += 1;
            }
        }
        assert!(
            unnormalized_failures >= 8,
            "unnormalized failed only {unnormalized_failures}/10"
        );
    }

    #[test]
    fn weighted_fundamental_ignores_zero_weight_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = pixel_scene(&mut rng, 60, &k, &k);
        let (mut a, mut b) = (s.a.clone(), s.b.clone());
        let mut w = vec![1.0; a.len()];
        for _ in 0..30 {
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
        let f = fundamental_8pt(&a, &b, Some(&w)).unwrap();
        assert!(max_sampson(&f, &s.a, &s.b) < 1e-8);
        let unweighted = fundamental_8pt(&a, &b, None).unwrap();
        assert!(max_sampson(&unweighted, &s.a, &s.b) > 1e-3);
        // Scaling all weights does not change the solution.
        let w2: Vec<f64> = w.iter().map(|x| 0.25 * x).collect();
        let f2 = fundamental_8pt(&a, &b, Some(&w2)).unwrap();
        assert!((f - f2).norm().min((f + f2).norm()) < 1e-9);
    }

    #[test]
    fn fundamental_degenerate_input_is_none() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = pixel_scene(&mut rng, 20, &k, &k);
        // Too few points.
        assert!(fundamental_8pt(&s.a[..7], &s.b[..7], None).is_none());
        assert!(fundamental_8pt(&[], &[], None).is_none());
        // Mismatched lengths, bad weights.
        assert!(fundamental_8pt(&s.a, &s.b[..19], None).is_none());
        assert!(fundamental_8pt(&s.a, &s.b, Some(&[1.0; 3])).is_none());
        let mut w = vec![1.0; 20];
        w[3] = -1.0;
        assert!(fundamental_8pt(&s.a, &s.b, Some(&w)).is_none());
        w[3] = f64::NAN;
        assert!(fundamental_8pt(&s.a, &s.b, Some(&w)).is_none());
        let mut w = vec![0.0; 20];
        w[..7].fill(1.0);
        assert!(fundamental_8pt(&s.a, &s.b, Some(&w)).is_none());
        // Non-finite input.
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut a = s.a.clone();
            a[4].y = bad;
            assert!(fundamental_8pt(&a, &s.b, None).is_none());
            let mut a8 = first8(&s.a);
            a8[2].x = bad;
            assert!(fundamental_8pt_minimal(&a8, &first8(&s.b)).is_none());
            assert!(fundamental_8pt_minimal(&first8(&s.b), &a8).is_none());
        }
        // All points identical.
        let same = [Point2::new(100.0, 200.0); 8];
        assert!(fundamental_8pt_minimal(&same, &first8(&s.b)).is_none());
        assert!(fundamental_8pt(&same, &s.b[..8], None).is_none());
        // A repeated correspondence among eight.
        let (mut a8, mut b8) = (first8(&s.a), first8(&s.b));
        a8[7] = a8[0];
        b8[7] = b8[0];
        assert!(fundamental_8pt_minimal(&a8, &b8).is_none());
        assert!(fundamental_8pt(&a8, &b8, None).is_none());
        // All points of A on a line.
        let line: Vec<Point2<f64>> = (0..12)
            .map(|i| Point2::new(10.0 + 13.0 * i as f64, 20.0 + 7.0 * i as f64))
            .collect();
        assert!(fundamental_8pt(&line, &s.b[..12], None).is_none());
        assert!(fundamental_8pt_minimal(&first8(&line), &first8(&s.b)).is_none());
        // Seven of eight on a line.
        let mut a8 = first8(&line);
        a8[7] = s.a[0];
        assert!(fundamental_8pt_minimal(&a8, &first8(&s.b)).is_none());
    }

    #[test]
    fn null_vector_8x9_is_exact_null_vector() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for _ in 0..100 {
            let mut rows = [[0.0; 9]; 8];
            for r in rows.iter_mut() {
                for v in r.iter_mut() {
                    *v = gauss(&mut rng);
                }
            }
            let q = null_vector_8x9(&rows).unwrap();
            let n: f64 = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!((n - 1.0).abs() < 1e-12);
            for r in &rows {
                let d: f64 = r.iter().zip(&q).map(|(x, y)| x * y).sum();
                assert!(d.abs() < 1e-12, "row·q = {d}");
            }
        }
        // A zero matrix and a rank-7 matrix have no unique null vector.
        assert!(null_vector_8x9(&[[0.0; 9]; 8]).is_none());
        let mut rows = [[0.0; 9]; 8];
        for (i, r) in rows.iter_mut().enumerate() {
            for (j, v) in r.iter_mut().enumerate() {
                *v = ((i + 1) * (j + 2)) as f64 + if i < 7 { (i * j) as f64 } else { 0.0 };
            }
        }
        rows[7] = rows[0];
        assert!(null_vector_8x9(&rows).is_none());
    }

    /// Bearings in A, bearings in B, planted R and t.
    type BearingScene = (
        Vec<Vector3<f64>>,
        Vec<Vector3<f64>>,
        Rotation3<f64>,
        Vector3<f64>,
    );

    /// Bearings of a planted calibrated scene; `panoramic` puts points all around A (z < 0 too).
    fn bearing_scene(rng: &mut ChaCha8Rng, n: usize, panoramic: bool) -> BearingScene {
        let r = random_rotation(rng, if panoramic { 3.0 } else { 0.3 });
        let t = random_unit(rng);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        while a.len() < n {
            let x = if panoramic {
                random_unit(rng) * rng.random_range(3.0..15.0)
            } else {
                Vector3::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(4.0..12.0),
                )
            };
            let xb = r * x + t;
            if !panoramic && xb.z < 1.0 {
                continue;
            }
            a.push(x.normalize());
            b.push(xb.normalize());
        }
        (a, b, r, t)
    }

    fn essential_singular_values_ok(e: &Matrix3<f64>) -> bool {
        let s = e.svd(false, false).singular_values;
        let mut v = [s[0], s[1], s[2]];
        v.sort_by(|x, y| y.total_cmp(x));
        let h = std::f64::consts::FRAC_1_SQRT_2;
        (v[0] - h).abs() < 1e-10 && (v[1] - h).abs() < 1e-10 && v[2].abs() < 1e-10
    }

    #[test]
    fn essential_recovers_planted_model_noise_free() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for panoramic in [false, true] {
            for _ in 0..30 {
                let (a, b, r, t) = bearing_scene(&mut rng, 50, panoramic);
                let gt = skew(&t) * r.matrix();
                let gt = gt / gt.norm();
                for e in [
                    essential_8pt(&a, &b, None).unwrap(),
                    essential_8pt(&a[..8], &b[..8], None).unwrap(),
                ] {
                    assert!(essential_singular_values_ok(&e));
                    let d = (e - gt).norm().min((e + gt).norm());
                    assert!(d < 1e-9, "distance to planted E {d}");
                    for (va, vb) in a.iter().zip(&b) {
                        assert!(vb.dot(&(e * va)).abs() < 1e-10);
                    }
                }
            }
        }
    }

    #[test]
    fn essential_works_for_panoramic_bearings_behind_the_camera() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let (a, b, r, t) = bearing_scene(&mut rng, 200, true);
        // Keep only bearings behind camera A (z < 0).
        let idx: Vec<usize> = (0..a.len()).filter(|&i| a[i].z < 0.0).collect();
        assert!(idx.len() >= 20);
        let a2: Vec<_> = idx.iter().map(|&i| a[i]).collect();
        let b2: Vec<_> = idx.iter().map(|&i| b[i]).collect();
        let e = essential_8pt(&a2, &b2, None).unwrap();
        let gt = skew(&t) * r.matrix();
        let gt = gt / gt.norm();
        assert!((e - gt).norm().min((e + gt).norm()) < 1e-9);
        // Non-unit bearings (scaled, e.g. unnormalized rays) give the same E.
        let a3: Vec<_> = a2
            .iter()
            .enumerate()
            .map(|(i, v)| v * (1.0 + i as f64))
            .collect();
        let e3 = essential_8pt(&a3, &b2, None).unwrap();
        assert!((e - e3).norm().min((e + e3).norm()) < 1e-9);
    }

    #[test]
    fn essential_accurate_under_noise() {
        // Bearings perturbed by ~0.5 px at 1 mrad/px (σ = 5e-4 rad per axis): the estimate is within
        // 0.05 (Frobenius, unit norm, up to sign) of the planted E on 100 points.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..20 {
            let (a, b, r, t) = bearing_scene(&mut rng, 100, false);
            let noisy = |rng: &mut ChaCha8Rng, v: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
                v.iter()
                    .map(|x| {
                        (x + 5e-4 * Vector3::new(gauss(rng), gauss(rng), gauss(rng))).normalize()
                    })
                    .collect()
            };
            let (na, nb) = (noisy(&mut rng, &a), noisy(&mut rng, &b));
            let e = essential_8pt(&na, &nb, None).unwrap();
            assert!(essential_singular_values_ok(&e));
            let gt = skew(&t) * r.matrix();
            let gt = gt / gt.norm();
            let d = (e - gt).norm().min((e + gt).norm());
            assert!(d < 0.05, "distance {d}");
        }
    }

    #[test]
    fn essential_degenerate_input_is_none() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let (a, b, r, _) = bearing_scene(&mut rng, 20, false);
        assert!(essential_8pt(&a[..7], &b[..7], None).is_none());
        assert!(essential_8pt(&a, &b[..10], None).is_none());
        let mut a2 = a.clone();
        a2[3] = Vector3::new(f64::NAN, 0.0, 1.0);
        assert!(essential_8pt(&a2, &b, None).is_none());
        a2[3] = Vector3::zeros();
        assert!(essential_8pt(&a2, &b, None).is_none());
        // Pure rotation: E = [t]×R for every t, no unique solution.
        let rotated: Vec<_> = a.iter().map(|v| r * v).collect();
        assert!(essential_8pt(&a, &rotated, None).is_none());
        // Identical bearings.
        let same = vec![Vector3::z(); 10];
        assert!(essential_8pt(&same, &b[..10], None).is_none());
        let mut a8 = [Vector3::zeros(); 8];
        a8.copy_from_slice(&a[..8]);
        assert!(essential_8pt_minimal(&[Vector3::z(); 8], &a8).is_none());
    }

    #[test]
    fn eight_point_f_solver_recovers_planted_model() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = pixel_scene(&mut rng, 40, &k, &k);
        let data = Correspondences::from_pixels(s.a.clone(), s.b.clone()).unwrap();
        let solver = EightPointF;
        assert_eq!(solver.space(), Space::Pixels);
        let sample = [0, 3, 5, 8, 13, 21, 34, 2];
        assert!(solver.sample_ok(&data, &sample));
        let mut models = Vec::new();
        solver.solve(&data, &sample, &mut models);
        assert_eq!(models.len(), 1);
        assert!(max_sampson(&models[0], &s.a, &s.b) < 1e-8);
        let mut res = vec![0.0; data.len()];
        solver.residuals(&models[0], &data, &mut res);
        assert!(res.iter().all(|r| *r < 1e-12), "residuals {res:?}");
        let all: Vec<usize> = (0..40).collect();
        let mut refit = Vec::new();
        solver.refit(
            &data,
            &all,
            Some(&vec![0.5; 40]),
            &Matrix3::zeros(),
            &mut refit,
        );
        assert_eq!(refit.len(), 1);
        assert!(max_sampson(&refit[0], &s.a, &s.b) < 1e-8);
        let tv = solver.to_two_view(&models[0], &data, &all);
        assert_eq!(tv.kind, ModelKind::Fundamental);
        assert!(tv.pose.is_none());
        // Bad samples: wrong size, out of range — nothing appended, no panic.
        let mut none = Vec::new();
        solver.solve(&data, &sample[..7], &mut none);
        solver.solve(&data, &[0, 1, 2, 3, 4, 5, 6, 99], &mut none);
        solver.refit(
            &data,
            &[0, 1, 2, 3, 4, 5, 6, 99],
            None,
            &Matrix3::zeros(),
            &mut none,
        );
        solver.refit(&data, &all, Some(&[1.0; 3]), &Matrix3::zeros(), &mut none);
        assert!(none.is_empty());
        assert!(!solver.sample_ok(&data, &[0, 1, 2, 3, 4, 5, 6, 99]));
    }

    #[test]
    fn eight_point_f_sample_ok_rejects_repeated_and_collinear() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let k = intrinsics(800.0, 320.0, 240.0);
        let s = pixel_scene(&mut rng, 8, &k, &k);
        let solver = EightPointF;
        let sample: Vec<usize> = (0..8).collect();
        let ok = Correspondences::from_pixels(s.a.clone(), s.b.clone()).unwrap();
        assert!(solver.sample_ok(&ok, &sample));
        // Repeated point in A only.
        let mut a = s.a.clone();
        a[5] = a[1];
        let d = Correspondences::from_pixels(a, s.b.clone()).unwrap();
        assert!(!solver.sample_ok(&d, &sample));
        // Seven collinear points in B.
        let mut b: Vec<Point2<f64>> = (0..7)
            .map(|i| Point2::new(50.0 + 31.0 * i as f64, 400.0 - 17.0 * i as f64))
            .collect();
        b.push(Point2::new(300.0, 300.0));
        let d = Correspondences::from_pixels(s.a.clone(), b).unwrap();
        assert!(!solver.sample_ok(&d, &sample));
        // All identical; non-finite.
        let d = Correspondences::from_pixels(vec![Point2::new(1.0, 2.0); 8], s.b.clone()).unwrap();
        assert!(!solver.sample_ok(&d, &sample));
        let mut models = Vec::new();
        solver.solve(&d, &sample, &mut models);
        assert!(models.is_empty());
        let mut a = s.a.clone();
        a[0].x = f64::NAN;
        let d = Correspondences::from_pixels(a, s.b.clone()).unwrap();
        assert!(!solver.sample_ok(&d, &sample));
        solver.solve(&d, &sample, &mut models);
        assert!(models.is_empty());
    }

    #[test]
    fn eight_point_e_solver_recovers_planted_pose() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for panoramic in [false, true] {
            let (a, b, r, t) = bearing_scene(&mut rng, 40, panoramic);
            let data = Correspondences::from_bearings(a.clone(), b.clone(), 1e-3).unwrap();
            let solver = EightPointE;
            assert_eq!(solver.space(), Space::Bearings);
            let sample = [1, 4, 9, 16, 25, 36, 7, 30];
            assert!(solver.sample_ok(&data, &sample));
            let mut models = Vec::new();
            solver.solve(&data, &sample, &mut models);
            assert_eq!(models.len(), 1);
            let e = models[0];
            assert!(essential_singular_values_ok(&e));
            assert!(solver.model_ok(&e, &data, &sample));
            let mut res = vec![0.0; data.len()];
            solver.residuals(&e, &data, &mut res);
            assert!(res.iter().all(|r| *r < 1e-18), "residuals {res:?}");
            let all: Vec<usize> = (0..40).collect();
            let mut refit = Vec::new();
            solver.refit(&data, &all, None, &Matrix3::zeros(), &mut refit);
            assert_eq!(refit.len(), 1);
            let tv = solver.to_two_view(&e, &data, &all);
            assert_eq!(tv.kind, ModelKind::Essential);
            let pose = tv.pose.unwrap();
            assert!((pose.rotation.matrix() - r.matrix()).norm() < 1e-8);
            assert!(pose.translation.angle(&Unit::new_normalize(t)) < 1e-8);
        }
    }

    #[test]
    fn eight_point_e_model_ok_rejects_points_behind() {
        let mut rng = ChaCha8Rng::seed_from_u64(14);
        let (mut a, b, _, _) = bearing_scene(&mut rng, 8, false);
        // Flipping half of A's bearings keeps the epipolar constraint but breaks cheirality.
        for v in a.iter_mut().take(4) {
            *v = -*v;
        }
        let data = Correspondences::from_bearings(a, b, 1e-3).unwrap();
        let solver = EightPointE;
        let sample: Vec<usize> = (0..8).collect();
        let mut models = Vec::new();
        solver.solve(&data, &sample, &mut models);
        assert_eq!(models.len(), 1);
        assert!(!solver.model_ok(&models[0], &data, &sample));
        // Repeated bearings are rejected before solving.
        let (a, b, _, _) = bearing_scene(&mut rng, 8, false);
        let mut a2 = a.clone();
        a2[6] = a2[2];
        let data = Correspondences::from_bearings(a2, b, 1e-3).unwrap();
        assert!(!solver.sample_ok(&data, &sample));
    }
}
