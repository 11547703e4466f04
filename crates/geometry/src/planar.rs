//! Planar-motion essential matrix: the linear 4-point solver, a weighted non-minimal linear refit, a
//! Levenberg–Marquardt refinement over (yaw, heading), the decomposition into yaw and heading, and the
//! [`PlanarFourPoint`] kernel for robust estimators.
//!
//! Method: Booij, Terwijn, Zivkovic, Kröse, "Navigation using an appearance based topological map"
//! (ICRA 2007). A robot drives on a flat floor; its cameras' y axis is vertical (pointing down). The
//! motion between views A and B is a yaw θ about −y (counter-clockwise seen from above) and a
//! translation in the x–z plane, `t = (t_x, 0, t_z)`. With `X_B = R·X_A + t` the rotation is
//! `R = R_y(θ) = [[c,0,s],[0,1,0],[−s,0,c]]` (`c = cos θ`, `s = sin θ`): B's axes are A's turned by θ
//! about −y, and `R` maps A's coordinates to B's, which is the inverse of that turn, i.e. `R_y(+θ)`.
//! Then
//!
//! ```text
//!             ┌ 0   e2  0  ┐   ┌ 0              −t_z   0             ┐
//! E = [t]×R = │ e4  0   e6 │ = │ t_z·c + t_x·s   0     t_z·s − t_x·c │
//!             └ 0   e8  0  ┘   └ 0               t_x   0             ┘
//! ```
//!
//! so `t ∝ (e8, 0, −e2)` and `(e4, e6)` is `(c, s)` rotated by the direction of `(t_z, t_x)`. A
//! valid planar essential matrix has `e2² + e8² = e4² + e6²` (its two non-zero singular values are
//! `|(e2, e8)|` and `|(e4, e6)|`).
//!
//! Each correspondence gives one linear equation `b_Bᵀ E b_A = 0` in `(e2, e4, e6, e8)`:
//! `b_x·a_y·e2 + b_y·a_x·e4 + b_y·a_z·e6 + b_z·a_y·e8 = 0`. Nothing is divided by `z`, so bearings in
//! every direction (panoramic cameras) work. A point at camera height (`a_y = b_y = 0`) gives no
//! information.

use nalgebra::{Matrix3, Matrix4, Rotation3, SymmetricEigen, Unit, Vector3, Vector4};
use topomap_traits::{
    Correspondences, MinimalSolver, ModelKind, RelativePose, Space, TwoViewModel,
};

use crate::pose::depths;
use crate::residual::sampson_bearing_sq;

/// A decomposed planar motion: yaw, heading and the full relative pose.
///
/// Both angles are radians in (−π, π], measured from A's forward direction (+z), counter-clockwise
/// seen from above (towards −x, A's left); they equal `pose.ground_yaw()` and
/// `pose.ground_heading()`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    /// Yaw θ of B relative to A: the angle of B's forward axis in A's ground plane (rotation about −y).
    pub yaw: f64,
    /// Heading φ towards B's centre in A's ground plane: `φ = atan2(t_y, t_x)` in the robot frame of A
    /// (x forward, y left), i.e. `atan2(−C_x, C_z)` of `C = −Rᵀt` in camera coordinates.
    pub heading: f64,
    /// The relative pose (`X_B = R·X_A + t`, `|t| = 1`, `R = R_y(yaw)`, `t_y = 0`).
    pub pose: RelativePose,
}

/// The yaw of a rotation `R` (A → B): the angle of B's forward axis `Rᵀ·z` in A's ground plane,
/// counter-clockwise seen from above, radians in (−π, π]. Same as [`RelativePose::ground_yaw`].
///
/// For `R = R_y(θ)` this is θ. For a non-planar rotation it is the yaw of the projected forward axis.
pub fn yaw_from_rotation(r: &Rotation3<f64>) -> f64 {
    let f = r.inverse() * Vector3::z();
    (-f.x).atan2(f.z)
}

/// The row of the linear system for one correspondence, in the unknowns `(e2, e4, e6, e8)`.
#[inline]
fn row(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector4<f64> {
    Vector4::new(b.x * a.y, b.y * a.x, b.y * a.z, b.z * a.y)
}

/// The planar essential matrix with entries `(e2, e4, e6, e8)`.
#[inline]
fn matrix_from(e: &Vector4<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, e.x, 0.0, e.y, 0.0, e.z, 0.0, e.w, 0.0)
}

/// The adjugate (transposed cofactor matrix) of a 4×4 matrix, `adj(M)·M = M·adj(M) = det(M)·I`, by
/// the 2×2-minor (Laplace) expansion, about 100 flops.
#[inline]
fn adjugate4(m: &Matrix4<f64>) -> Matrix4<f64> {
    let a = |i: usize, j: usize| m[(i, j)];
    let s0 = a(0, 0) * a(1, 1) - a(1, 0) * a(0, 1);
    let s1 = a(0, 0) * a(1, 2) - a(1, 0) * a(0, 2);
    let s2 = a(0, 0) * a(1, 3) - a(1, 0) * a(0, 3);
    let s3 = a(0, 1) * a(1, 2) - a(1, 1) * a(0, 2);
    let s4 = a(0, 1) * a(1, 3) - a(1, 1) * a(0, 3);
    let s5 = a(0, 2) * a(1, 3) - a(1, 2) * a(0, 3);
    let c5 = a(2, 2) * a(3, 3) - a(3, 2) * a(2, 3);
    let c4 = a(2, 1) * a(3, 3) - a(3, 1) * a(2, 3);
    let c3 = a(2, 1) * a(3, 2) - a(3, 1) * a(2, 2);
    let c2 = a(2, 0) * a(3, 3) - a(3, 0) * a(2, 3);
    let c1 = a(2, 0) * a(3, 2) - a(3, 0) * a(2, 2);
    let c0 = a(2, 0) * a(3, 1) - a(3, 0) * a(2, 1);
    Matrix4::new(
        a(1, 1) * c5 - a(1, 2) * c4 + a(1, 3) * c3,
        -a(0, 1) * c5 + a(0, 2) * c4 - a(0, 3) * c3,
        a(3, 1) * s5 - a(3, 2) * s4 + a(3, 3) * s3,
        -a(2, 1) * s5 + a(2, 2) * s4 - a(2, 3) * s3,
        -a(1, 0) * c5 + a(1, 2) * c2 - a(1, 3) * c1,
        a(0, 0) * c5 - a(0, 2) * c2 + a(0, 3) * c1,
        -a(3, 0) * s5 + a(3, 2) * s2 - a(3, 3) * s1,
        a(2, 0) * s5 - a(2, 2) * s2 + a(2, 3) * s1,
        a(1, 0) * c4 - a(1, 1) * c2 + a(1, 3) * c0,
        -a(0, 0) * c4 + a(0, 1) * c2 - a(0, 3) * c0,
        a(3, 0) * s4 - a(3, 1) * s2 + a(3, 3) * s0,
        -a(2, 0) * s4 + a(2, 1) * s2 - a(2, 3) * s0,
        -a(1, 0) * c3 + a(1, 1) * c1 - a(1, 2) * c0,
        a(0, 0) * c3 - a(0, 1) * c1 + a(0, 2) * c0,
        -a(3, 0) * s3 + a(3, 1) * s1 - a(3, 2) * s0,
        a(2, 0) * s3 - a(2, 1) * s1 + a(2, 2) * s0,
    )
}

/// Relative size (to `‖A‖_F³`) below which the adjugate of the 4-point system counts as zero, i.e. the
/// system has a null space of dimension ≥ 2 (identical points, points on the horizon, …).
const ADJ_DEGENERATE: f64 = 1e-12;

/// Most refinement steps of inverse iteration (`x ← adj(A)·adj(A)ᵀ·x`) after the adjugate column;
/// the loop stops earlier once a step moves `x` by less than [`REFINE_TOL`].
const REFINE_STEPS: usize = 12;

/// Convergence threshold of the refinement (change of the unit vector `x` in one step).
const REFINE_TOL: f64 = 1e-13;

/// Linear planar-motion 4-point solver (Booij et al. 2007): the essential matrix
/// `[[0,e2,0],[e4,0,e6],[0,e8,0]]` from four bearing correspondences `b_Bᵀ E b_A = 0`.
///
/// Each correspondence gives one equation in `(e2, e4, e6, e8)`; the answer is the least-squares null
/// vector of the 4×4 system `A` (its smallest right singular vector), scaled to unit Frobenius norm.
/// It is computed without an SVD: a column of the adjugate `adj(A)` (which spans the null space of a
/// rank-3 `A`), refined by inverse iteration on `AᵀA` written as `x ← adj(A)·adj(A)ᵀ·x` (well
/// defined even when `A` is singular; each step shrinks the error by `(σ₄/σ₃)²`) until it moves by
/// less than 1e-13, at most 12 steps. Noise-free data converge after one step to the exact null
/// vector; with noise the result is the least-squares one.
///
/// The matrix is not projected onto the essential manifold (`e2² + e8² = e4² + e6²`); see
/// [`planar_refit`] for that. The overall sign is arbitrary.
///
/// Arguments: `a`, `b`: bearings in camera A and B (any direction, need not be unit; not divided by
/// `z`). Returns `None` for non-finite input or a degenerate system (null space of dimension ≥ 2:
/// identical correspondences, points at camera height, …).
///
/// Complexity: O(1): about 250 flops plus 60 per refinement step (measured median ≈ 60 ns noise-free,
/// ≈ 150 ns on noisy samples, release build).
///
/// ```
/// use nalgebra::{Rotation3, Vector3};
/// use topomap_geometry::planar::planar_4pt;
/// // B turned by 0.2 rad to the left and moved 1 m forward: X_B = R X_A + t, t = −R C.
/// let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.2);
/// let t = -(r * Vector3::new(0.0, 0.0, 1.0));
/// let points = [
///     Vector3::new(3.0, 1.0, 4.0),
///     Vector3::new(-2.0, -1.0, 5.0),
///     Vector3::new(4.0, 0.5, -3.0),
///     Vector3::new(-5.0, 1.5, -2.0),
/// ];
/// let a = points.map(|x| x.normalize());
/// let b = points.map(|x| (r * x + t).normalize());
/// let e = planar_4pt(&a, &b).unwrap();
/// for (pa, pb) in a.iter().zip(&b) {
///     assert!((pb.transpose() * e * pa)[0].abs() < 1e-12);
/// }
/// ```
pub fn planar_4pt(a: &[Vector3<f64>; 4], b: &[Vector3<f64>; 4]) -> Option<Matrix3<f64>> {
    let m = Matrix4::from_rows(&[
        row(&a[0], &b[0]).transpose(),
        row(&a[1], &b[1]).transpose(),
        row(&a[2], &b[2]).transpose(),
        row(&a[3], &b[3]).transpose(),
    ]);
    let scale = m.norm();
    if !scale.is_finite() || scale <= 0.0 {
        return None;
    }
    let m = m / scale;
    let adj = adjugate4(&m);
    // The column of adj(A) with the largest norm: ∝ the null vector, up to (σ₄/σ₃) contamination.
    let mut best = 0;
    let mut best_norm = 0.0;
    for j in 0..4 {
        let n = adj.column(j).norm_squared();
        if n > best_norm {
            best_norm = n;
            best = j;
        }
    }
    // ‖A‖_F = 1 now, so ‖adj(A)‖ ≈ σ₁σ₂σ₃ measures how far A is from rank ≤ 2.
    if !best_norm.is_finite() || best_norm.sqrt() <= ADJ_DEGENERATE {
        return None;
    }
    let mut x: Vector4<f64> = adj.column(best) / best_norm.sqrt();
    for _ in 0..REFINE_STEPS {
        let y = adj * (adj.transpose() * x);
        let n = y.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        let y = y / n;
        let step = (y - x).norm_squared();
        x = y;
        if step < REFINE_TOL * REFINE_TOL {
            break;
        }
    }
    x.iter().all(|v| v.is_finite()).then(|| matrix_from(&x))
}

/// Relative size (to the largest eigenvalue of the normal matrix) below which the second-smallest
/// eigenvalue counts as zero: the refit's null space is not unique.
const EIG_DEGENERATE: f64 = 1e-14;

/// Projects `(e2, e4, e6, e8)` onto the planar essential manifold `|(e2, e8)| = |(e4, e6)|` (the
/// nearest point in Frobenius norm: both norms set to their mean, directions kept) and scales the
/// result to unit Frobenius norm. `None` if either pair is (numerically) zero.
fn project(e: &Vector4<f64>) -> Option<Vector4<f64>> {
    let p = (e.x * e.x + e.w * e.w).sqrt();
    let q = (e.y * e.y + e.z * e.z).sqrt();
    let big = p.max(q);
    if !(big.is_finite() && big > 0.0) || p <= 1e-12 * big || q <= 1e-12 * big {
        return None;
    }
    // Target norm of each pair is (p + q)/2; the unit-Frobenius result has both pairs at 1/√2.
    let k = std::f64::consts::FRAC_1_SQRT_2;
    Some(Vector4::new(
        e.x * k / p,
        e.y * k / q,
        e.z * k / q,
        e.w * k / p,
    ))
}

/// Weighted non-minimal planar-motion refit (Booij et al. 2007, least squares over many points).
///
/// Minimises `Σ wᵢ (b_iᵀ E a_i)²` over `(e2, e4, e6, e8)` with unit norm: the eigenvector of the
/// smallest eigenvalue of the 4×4 normal matrix `Σ wᵢ rᵢ rᵢᵀ`. The result is then projected onto the
/// planar essential manifold (`e2² + e8² = e4² + e6²`, i.e. a valid `[t]×R`, the nearest such matrix
/// in Frobenius norm) and scaled to unit Frobenius norm. Sign arbitrary.
///
/// Arguments: bearings `a`, `b` (same indexing), the correspondences to use `indices`, and optional
/// `weights` (one per entry of `indices`, finite and ≥ 0; `None` = all 1).
///
/// Returns `None` when an index is out of range, the weights have the wrong length or a bad value,
/// a used bearing is non-finite, or the system is degenerate (fewer than 3 independent equations, or
/// the solution has a zero translation or rotation part).
///
/// Complexity: O(n) for n = `indices.len()`, plus a constant 4×4 symmetric eigen-decomposition.
pub fn planar_refit(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
) -> Option<Matrix3<f64>> {
    if let Some(w) = weights
        && w.len() != indices.len()
    {
        return None;
    }
    let mut m = Matrix4::<f64>::zeros();
    for (k, &i) in indices.iter().enumerate() {
        let w = match weights {
            Some(ws) => *ws.get(k)?,
            None => 1.0,
        };
        if !(w.is_finite() && w >= 0.0) {
            return None;
        }
        let (pa, pb) = (a.get(i)?, b.get(i)?);
        let r = row(pa, pb);
        if !r.iter().all(|v| v.is_finite()) {
            return None;
        }
        m += (r * w) * r.transpose();
    }
    let scale = m.norm();
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let eig = SymmetricEigen::try_new(m / scale, f64::EPSILON, 1000)?;
    let mut order = [0usize, 1, 2, 3];
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let [smallest, second, _, largest] = order;
    let (l2, l4) = (eig.eigenvalues[second], eig.eigenvalues[largest]);
    if !(l2.is_finite() && l4.is_finite()) || l2 <= EIG_DEGENERATE * l4 {
        return None;
    }
    let v: Vector4<f64> = eig.eigenvectors.column(smallest).into_owned();
    project(&v).map(|e| matrix_from(&e))
}

/// The planar rotation `R_y(θ)` from `(cos θ, sin θ)` (normalised here).
fn rotation_y(c: f64, s: f64) -> Option<Rotation3<f64>> {
    let n = c.hypot(s);
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let (c, s) = (c / n, s / n);
    Some(Rotation3::from_matrix_unchecked(Matrix3::new(
        c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c,
    )))
}

/// Whether correspondence `(a, b)` is in front of both cameras (both depths > 0) under `(R, t)`.
/// `None` when the depths are undetermined (parallel rays).
#[inline]
fn in_front(
    r: &Rotation3<f64>,
    t: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> Option<bool> {
    depths(r, t, a, b).map(|(la, lb)| la > 0.0 && lb > 0.0)
}

/// Decomposes a planar essential matrix into yaw, heading and relative pose, choosing the candidate by
/// cheirality (Booij et al. 2007).
///
/// From `(e2, e4, e6, e8)`: `t = ±(e8, 0, −e2)/|(e2, e8)|` and `(c, s) = (t_z e4 − t_x e6,
/// t_x e4 + t_z e6)/|(e4, e6)|`, `R = R_y(atan2(s, c))` (the input need not lie exactly on the
/// manifold; each pair is normalised on its own). Flipping the sign of `E` flips `t` and leaves `R`
/// unchanged, so the planar candidates are `(R, t)` and `(R, −t)`; the other two of the general four
/// (`R_t(π)·R`, the "twisted pair") turn the floor upside down and are not planar motions. The
/// candidate with the most of `indices` in front of both cameras ([`crate::pose::depths`] both > 0;
/// undetermined depths count as not in front) is returned with that count (ties: the first,
/// `t ∝ (e8, 0, −e2)`).
///
/// The returned angles (radians, (−π, π], from A's forward, counter-clockwise seen from above) are
/// `yaw = pose.ground_yaw()` and `heading = pose.ground_heading()`; the heading is
/// `φ = atan2(t_y, t_x)` in A's robot frame (x forward, y left), the direction towards B's centre.
///
/// Arguments: `e` (any scale or sign), unit bearings `a`, `b` (same indexing; the depth test assumes
/// unit length) and the correspondences to count, `indices`.
///
/// Returns `None` for a non-finite matrix, a matrix with zero translation `(e2, e8)` or rotation
/// `(e4, e6)` part, or an index out of range of `a` or `b`.
///
/// Complexity: O(n) for n = `indices.len()` (two depth tests per point).
pub fn decompose_planar(
    e: &Matrix3<f64>,
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
) -> Option<(PlanarPose, usize)> {
    if !e.iter().all(|v| v.is_finite()) {
        return None;
    }
    let (e2, e4, e6, e8) = (e[(0, 1)], e[(1, 0)], e[(1, 2)], e[(2, 1)]);
    let p = e2.hypot(e8);
    let q = e4.hypot(e6);
    let big = p.max(q);
    if big <= 0.0 || p <= 1e-12 * big || q <= 1e-12 * big {
        return None;
    }
    let (tx, tz) = (e8 / p, -e2 / p);
    let (e4, e6) = (e4 / q, e6 / q);
    let rotation = rotation_y(tz * e4 - tx * e6, tx * e4 + tz * e6)?;
    let t = Vector3::new(tx, 0.0, tz);
    // Depths under (R, −t) are the negatives of those under (R, t), so one pass counts both.
    let (mut plus, mut minus) = (0usize, 0usize);
    for &i in indices {
        let (pa, pb) = (a.get(i)?, b.get(i)?);
        if let Some((la, lb)) = depths(&rotation, &t, pa, pb) {
            if la > 0.0 && lb > 0.0 {
                plus += 1;
            } else if la < 0.0 && lb < 0.0 {
                minus += 1;
            }
        }
    }
    let (t, count) = if minus > plus { (-t, minus) } else { (t, plus) };
    let pose = RelativePose {
        rotation,
        translation: Unit::new_unchecked(t),
    };
    Some((
        PlanarPose {
            yaw: pose.ground_yaw(),
            heading: pose.ground_heading(),
            pose,
        },
        count,
    ))
}

impl PlanarPose {
    /// The planar motion with yaw θ and heading φ (radians, any value; the stored angles are wrapped
    /// to (−π, π]).
    ///
    /// `R = R_y(θ)` and `t = −R·C` with the unit direction towards B `C = (−sin φ, 0, cos φ)` in A's
    /// frame, so `t = (sin(φ−θ), 0, −cos(φ−θ))`. The stored `yaw` and `heading` are
    /// `pose.ground_yaw()` and `pose.ground_heading()` (equal to θ and φ up to rounding and wrapping).
    ///
    /// Returns `None` for a non-finite angle.
    ///
    /// ```
    /// use topomap_geometry::planar::PlanarPose;
    /// let p = PlanarPose::from_angles(0.3, -1.2).unwrap();
    /// assert!((p.pose.ground_yaw() - 0.3).abs() < 1e-12);
    /// assert!((p.pose.ground_heading() + 1.2).abs() < 1e-12);
    /// ```
    pub fn from_angles(yaw: f64, heading: f64) -> Option<PlanarPose> {
        if !(yaw.is_finite() && heading.is_finite()) {
            return None;
        }
        let rotation = rotation_y(yaw.cos(), yaw.sin())?;
        let c = Vector3::new(-heading.sin(), 0.0, heading.cos());
        let t = -(rotation * c);
        let n = t.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        let pose = RelativePose {
            rotation,
            translation: Unit::new_unchecked(t / n),
        };
        Some(PlanarPose {
            yaw: pose.ground_yaw(),
            heading: pose.ground_heading(),
            pose,
        })
    }
}

/// `E(θ, φ) = [t(φ)]× R(θ)` of the planar motion with yaw θ and heading φ (see
/// [`PlanarPose::from_angles`]): `e2 = cos(φ−θ)`, `e4 = −cos φ`, `e6 = −sin φ`, `e8 = sin(φ−θ)`,
/// Frobenius norm √2.
#[inline]
fn essential_of_angles(yaw: f64, heading: f64) -> Matrix3<f64> {
    let (sp, cp) = (heading - yaw).sin_cos();
    let (sh, ch) = heading.sin_cos();
    matrix_from(&Vector4::new(cp, -ch, -sh, sp))
}

/// The partial derivatives `(∂E/∂θ, ∂E/∂φ)` of [`essential_of_angles`].
#[inline]
fn essential_derivatives(yaw: f64, heading: f64) -> (Matrix3<f64>, Matrix3<f64>) {
    let (sp, cp) = (heading - yaw).sin_cos();
    let (sh, ch) = heading.sin_cos();
    (
        matrix_from(&Vector4::new(sp, 0.0, 0.0, -cp)),
        matrix_from(&Vector4::new(-sp, sh, -ch, cp)),
    )
}

/// The signed Sampson residual `r = bᵀEa / √D` (so `r² =` [`sampson_bearing_sq`]) and its gradient
/// with respect to `(θ, φ)`, given `E` and its two partial derivatives. `None` when `D ≤ 0` (the
/// residual has no derivative there).
#[inline]
fn residual_and_gradient(
    e: &Matrix3<f64>,
    de: &(Matrix3<f64>, Matrix3<f64>),
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> Option<(f64, [f64; 2])> {
    let ea = e * a;
    let etb = e.transpose() * b;
    let c = b.dot(&ea);
    let d = ea.norm_squared() + etb.norm_squared() - 2.0 * c * c;
    if !(d > 0.0 && d.is_finite()) {
        return None;
    }
    let s = d.sqrt();
    let grad = |m: &Matrix3<f64>| {
        let ma = m * a;
        let mtb = m.transpose() * b;
        let dc = b.dot(&ma);
        let dd = 2.0 * ea.dot(&ma) + 2.0 * etb.dot(&mtb) - 4.0 * c * dc;
        (dc - 0.5 * c * dd / d) / s
    };
    Some((c / s, [grad(&de.0), grad(&de.1)]))
}

/// Relative size (to the squared trace) below which the determinant of the 2×2 Gauss–Newton matrix
/// counts as zero at the start of [`refine_planar`]: yaw and heading are not both determined.
const LM_DEGENERATE: f64 = 1e-12;

/// Initial Levenberg–Marquardt damping (relative to the diagonal of `JᵀWJ`).
const LM_LAMBDA0: f64 = 1e-3;

/// Damping beyond which [`refine_planar`] gives up (no step lowers the cost).
const LM_LAMBDA_MAX: f64 = 1e10;

/// Steps shorter than this (radians) end [`refine_planar`]: converged.
const LM_STEP_TOL: f64 = 1e-12;

/// Most Levenberg–Marquardt trial steps of the refinement in [`PlanarFourPoint::refit`].
const REFIT_ITERATIONS: usize = 20;

/// The correspondences `(a, b, w)` a refinement uses (positive weights only).
type Weighted = Vec<(Vector3<f64>, Vector3<f64>, f64)>;

/// The correspondences of `indices` with positive weight, or `None` for bad input (weights of the
/// wrong length or negative/NaN, an index out of range, a non-finite bearing).
fn gather_weighted(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
) -> Option<Weighted> {
    if let Some(w) = weights
        && w.len() != indices.len()
    {
        return None;
    }
    let mut out = Vec::with_capacity(indices.len());
    for (k, &i) in indices.iter().enumerate() {
        let w = match weights {
            Some(ws) => *ws.get(k)?,
            None => 1.0,
        };
        if !(w.is_finite() && w >= 0.0) {
            return None;
        }
        let (pa, pb) = (a.get(i)?, b.get(i)?);
        if !pa.iter().chain(pb.iter()).all(|v| v.is_finite()) {
            return None;
        }
        if w > 0.0 {
            out.push((*pa, *pb, w));
        }
    }
    Some(out)
}

/// `Σ wᵢ r²ᵢ` (radians²) of [`sampson_bearing_sq`] under `E(θ, φ)`; NaN terms make it infinite.
fn weighted_cost(points: &Weighted, yaw: f64, heading: f64) -> f64 {
    let e = essential_of_angles(yaw, heading);
    let sum: f64 = points
        .iter()
        .map(|(a, b, w)| w * sampson_bearing_sq(&e, a, b))
        .sum();
    if sum.is_nan() { f64::INFINITY } else { sum }
}

/// `(JᵀWJ, JᵀWr)` of the signed Sampson residuals at `(θ, φ)`; points without a derivative are
/// skipped.
fn normal_equations(points: &Weighted, yaw: f64, heading: f64) -> ([f64; 3], [f64; 2]) {
    let e = essential_of_angles(yaw, heading);
    let de = essential_derivatives(yaw, heading);
    let (mut h, mut g) = ([0.0; 3], [0.0; 2]);
    for (a, b, w) in points {
        if let Some((r, j)) = residual_and_gradient(&e, &de, a, b) {
            h[0] += w * j[0] * j[0];
            h[1] += w * j[0] * j[1];
            h[2] += w * j[1] * j[1];
            g[0] += w * j[0] * r;
            g[1] += w * j[1] * r;
        }
    }
    (h, g)
}

/// [`refine_planar`], with `None` when no refinement is possible (bad input, degenerate system).
fn try_refine_planar(
    pose: &PlanarPose,
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
    iterations: usize,
) -> Option<PlanarPose> {
    let points = gather_weighted(a, b, indices, weights)?;
    let (mut yaw, mut heading) = (pose.yaw, pose.heading);
    if points.len() < 2 || !(yaw.is_finite() && heading.is_finite()) {
        return None;
    }
    let mut cost = weighted_cost(&points, yaw, heading);
    let (mut h, mut g) = normal_equations(&points, yaw, heading);
    let trace = h[0] + h[2];
    let det = h[0] * h[2] - h[1] * h[1];
    if !(trace.is_finite() && trace > 0.0 && det > LM_DEGENERATE * trace * trace) {
        return None;
    }
    let mut lambda = LM_LAMBDA0;
    let mut moved = false;
    for _ in 0..iterations {
        // Marquardt's scaling of the damping, floored so a vanishing diagonal still damps.
        let floor = 1e-12 * (h[0] + h[2]);
        let d0 = h[0] + lambda * h[0].max(floor);
        let d2 = h[2] + lambda * h[2].max(floor);
        let det = d0 * d2 - h[1] * h[1];
        let step = [
            -(d2 * g[0] - h[1] * g[1]) / det,
            -(d0 * g[1] - h[1] * g[0]) / det,
        ];
        if !(det > 0.0 && step.iter().all(|s| s.is_finite())) {
            break;
        }
        let (ny, nh) = (yaw + step[0], heading + step[1]);
        let new_cost = weighted_cost(&points, ny, nh);
        if new_cost < cost {
            (yaw, heading, cost) = (ny, nh, new_cost);
            moved = true;
            lambda = (lambda * 0.1).max(1e-12);
            if step[0].hypot(step[1]) < LM_STEP_TOL {
                break;
            }
            (h, g) = normal_equations(&points, yaw, heading);
        } else {
            if step[0].hypot(step[1]) < LM_STEP_TOL {
                break;
            }
            lambda *= 10.0;
            if lambda > LM_LAMBDA_MAX {
                break;
            }
        }
    }
    if moved {
        PlanarPose::from_angles(yaw, heading)
    } else {
        Some(*pose)
    }
}

/// Levenberg–Marquardt refinement of a planar motion over its two parameters, yaw θ and heading φ,
/// minimising the weighted sum of squared spherical Sampson errors.
///
/// Minimises `Σ wᵢ r²ᵢ(θ, φ)` with `r²ᵢ =` [`sampson_bearing_sq`]`(E(θ, φ), aᵢ, bᵢ)` over
/// `indices`, where `E(θ, φ) = [t(φ)]× R_y(θ)` is the planar essential matrix of
/// [`PlanarPose::from_angles`] (a 2-DoF parametrisation of the planar essential manifold, unlike the
/// 4-parameter algebraic fit of [`planar_refit`]). Levenberg–Marquardt (Marquardt 1963) with
/// analytic Jacobians of the signed residuals `bᵀEa/√D`, Marquardt's diagonal damping, and a step
/// accepted only when the cost drops. Starts from `pose.yaw`, `pose.heading` (which must equal
/// `pose.pose.ground_yaw()` / `ground_heading()`); the heading parametrisation keeps the sign of `t`,
/// so the result stays on the start's cheirality branch.
///
/// Arguments: a start `pose`; unit bearings `a`, `b` (same indexing); the correspondences to use
/// `indices`; optional `weights` (one per entry of `indices`, finite and ≥ 0, `None` = all 1; zero
/// weights drop points); `iterations`: the most trial steps (accepted or rejected), 10–20 suffice.
///
/// Returns the refined pose with `yaw = pose.ground_yaw()`, `heading = pose.ground_heading()` in
/// (−π, π]. The input `pose` is returned unchanged when no step lowers the cost, and for bad or
/// degenerate input: weights of the wrong length or a negative/NaN weight, an index out of range, a
/// non-finite bearing or angle, fewer than two weighted points, or yaw and heading not both
/// determined (identical correspondences, all points at camera height, …). Never NaN.
///
/// Complexity: O(iterations · n) for n = `indices.len()` (≈ 100 flops per point and step).
///
/// ```
/// use nalgebra::Vector3;
/// use topomap_geometry::planar::{PlanarPose, refine_planar};
/// let truth = PlanarPose::from_angles(0.4, 1.0).unwrap();
/// let (r, t) = (truth.pose.rotation, truth.pose.translation.into_inner());
/// let points: Vec<Vector3<f64>> = (0..20)
///     .map(|k| {
///         let az = k as f64 * 0.7;
///         Vector3::new(5.0 * az.sin(), if k % 2 == 0 { 1.0 } else { -0.8 }, 5.0 * az.cos())
///     })
///     .collect();
/// let a: Vec<_> = points.iter().map(|x| x.normalize()).collect();
/// let b: Vec<_> = points.iter().map(|x| (r * x + t).normalize()).collect();
/// let start = PlanarPose::from_angles(0.45, 1.1).unwrap();
/// let all: Vec<usize> = (0..20).collect();
/// let p = refine_planar(&start, &a, &b, &all, None, 20);
/// assert!((p.yaw - 0.4).abs() < 1e-9 && (p.heading - 1.0).abs() < 1e-9);
/// ```
pub fn refine_planar(
    pose: &PlanarPose,
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
    iterations: usize,
) -> PlanarPose {
    try_refine_planar(pose, a, b, indices, weights, iterations).unwrap_or(*pose)
}

/// The model of [`PlanarFourPoint`]: the planar essential matrix and the planar pose chosen by
/// cheirality when the model was made (on the minimal sample in `solve`, on the refit set in
/// `refit`). The residuals use this cached pose to tell points behind the cameras.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarModel {
    /// `[[0,e2,0],[e4,0,e6],[0,e8,0]]`, unit Frobenius norm, `b_Bᵀ E b_A = 0`.
    pub matrix: Matrix3<f64>,
    /// The decomposition of `matrix` chosen by cheirality.
    pub pose: PlanarPose,
}

/// The planar-motion 4-point kernel (Booij et al. 2007) for robust estimators, on bearings.
///
/// - `solve`: [`planar_4pt`] on the sample, decomposed by [`decompose_planar`] on the sample; one
///   model.
/// - `residuals`: [`sampson_bearing_sq`] (radians²), except that a point behind either camera under
///   the model's cached pose gets `f64::INFINITY` (the paper counts inliers only among points in
///   front). Points whose depths are undetermined (parallel rays, e.g. at infinity) keep their Sampson
///   residual; non-finite bearings get `f64::INFINITY`.
/// - `model_ok`: the oriented epipolar constraint: all sample points in front of both cameras.
/// - `refit`: one model, decomposed by cheirality on the refit indices: [`refine_planar`]
///   (Levenberg–Marquardt on the Sampson errors) started from the current model's pose, or the
///   linear [`planar_refit`] when the refinement is impossible.
/// - `to_two_view`: kind [`ModelKind::PlanarEssential`], the matrix, and the pose of
///   [`decompose_planar`] over the inliers (the cached pose if no inlier is in front).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlanarFourPoint;

impl MinimalSolver for PlanarFourPoint {
    type Model = PlanarModel;
    const SAMPLE_SIZE: usize = 4;
    const MAX_MODELS: usize = 1;

    fn space(&self) -> Space {
        Space::Bearings
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<PlanarModel>) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        let &[i0, i1, i2, i3] = sample else {
            return;
        };
        let gather = |v: &[Vector3<f64>]| -> Option<[Vector3<f64>; 4]> {
            Some([*v.get(i0)?, *v.get(i1)?, *v.get(i2)?, *v.get(i3)?])
        };
        let (Some(sa), Some(sb)) = (gather(a), gather(b)) else {
            return;
        };
        let Some(matrix) = planar_4pt(&sa, &sb) else {
            return;
        };
        if let Some((pose, _)) = decompose_planar(&matrix, a, b, sample) {
            out.push(PlanarModel { matrix, pose });
        }
    }

    fn residual(&self, model: &PlanarModel, data: &Correspondences, i: usize) -> f64 {
        let Some((pa, pb)) = data.bearing_pair(i) else {
            return f64::INFINITY;
        };
        if !pa.iter().chain(pb.iter()).all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        let r = &model.pose.pose.rotation;
        let t = model.pose.pose.translation.into_inner();
        if in_front(r, &t, pa, pb) == Some(false) {
            return f64::INFINITY;
        }
        let s = sampson_bearing_sq(&model.matrix, pa, pb);
        if s.is_nan() { f64::INFINITY } else { s }
    }

    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        start: &Self::Model,
        out: &mut Vec<PlanarModel>,
    ) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        let appended_before = out.len();
        if let Some(refined) =
            try_refine_planar(&start.pose, a, b, indices, weights, REFIT_ITERATIONS)
        {
            let e = crate::pose::essential_from_pose(&refined.pose);
            let n = e.norm();
            if n.is_finite() && n > 0.0 {
                let matrix = e / n;
                if let Some((pose, _)) = decompose_planar(&matrix, a, b, indices) {
                    out.push(PlanarModel { matrix, pose });
                }
            }
        }
        // The linear fit only when the refinement gave nothing: every candidate costs the robust
        // estimator a residual pass over all correspondences, and from a RANSAC start the
        // 2-parameter refinement is not worse than the linear fit (its cost is never higher).
        if out.len() > appended_before {
            return;
        }
        if let Some(matrix) = planar_refit(a, b, indices, weights)
            && let Some((pose, _)) = decompose_planar(&matrix, a, b, indices)
        {
            out.push(PlanarModel { matrix, pose });
        }
    }

    fn model_ok(&self, model: &PlanarModel, data: &Correspondences, sample: &[usize]) -> bool {
        let Some((a, b)) = data.bearings() else {
            return false;
        };
        let r = &model.pose.pose.rotation;
        let t = model.pose.pose.translation.into_inner();
        sample.iter().all(|&i| match (a.get(i), b.get(i)) {
            (Some(pa), Some(pb)) => in_front(r, &t, pa, pb) == Some(true),
            _ => false,
        })
    }

    fn to_two_view(
        &self,
        model: &PlanarModel,
        data: &Correspondences,
        inliers: &[usize],
    ) -> TwoViewModel {
        let pose = data
            .bearings()
            .and_then(|(a, b)| decompose_planar(&model.matrix, a, b, inliers))
            .filter(|&(_, count)| count > 0)
            .map_or(model.pose.pose, |(p, _)| p.pose);
        let n = model.matrix.norm();
        let matrix = if n.is_finite() && n > 0.0 {
            model.matrix / n
        } else {
            model.matrix
        };
        TwoViewModel {
            kind: ModelKind::PlanarEssential,
            matrix,
            pose: Some(pose),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// Angle difference wrapped to (−π, π].
    fn wrap(x: f64) -> f64 {
        let y = (x + PI).rem_euclid(2.0 * PI) - PI;
        if y <= -PI { y + 2.0 * PI } else { y }
    }

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let u: f64 = rng.random::<f64>().max(1e-300);
        let v: f64 = rng.random();
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }

    fn noisy(rng: &mut ChaCha8Rng, v: Vector3<f64>, sigma: f64) -> Vector3<f64> {
        if sigma == 0.0 {
            return v;
        }
        // Isotropic perturbation of the direction; its tangential part has σ per axis.
        let d = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * sigma;
        (v + (d - v * v.dot(&d))).normalize()
    }

    /// A planted planar motion with yaw and heading, and `n` points all around A (a cylindrical
    /// panorama's view: every azimuth, above and below the horizon, many with z < 0).
    struct Scene {
        pose: RelativePose,
        a: Vec<Vector3<f64>>,
        b: Vec<Vector3<f64>>,
    }

    fn planted_pose(yaw: f64, heading: f64) -> RelativePose {
        let rotation = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw);
        let c = Vector3::new(-heading.sin(), 0.0, heading.cos());
        RelativePose {
            rotation,
            translation: Unit::new_normalize(-(rotation * c)),
        }
    }

    fn scene(rng: &mut ChaCha8Rng, pose: RelativePose, n: usize, sigma: f64) -> Scene {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        while a.len() < n {
            let az = rng.random_range(0.0..2.0 * PI);
            let r = rng.random_range(2.0..10.0);
            let h = rng.random_range(0.3..2.0) * if rng.random::<bool>() { 1.0 } else { -1.0 };
            let x = Vector3::new(r * az.sin(), h, r * az.cos());
            let xb = pose.rotation * x + pose.translation.into_inner();
            a.push(noisy(rng, x.normalize(), sigma));
            b.push(noisy(rng, xb.normalize(), sigma));
        }
        Scene { pose, a, b }
    }

    fn random_pose(rng: &mut ChaCha8Rng) -> (f64, f64, RelativePose) {
        let yaw = PI - rng.random_range(0.0..2.0 * PI); // (−π, π]
        let heading = PI - rng.random_range(0.0..2.0 * PI);
        (yaw, heading, planted_pose(yaw, heading))
    }

    fn sample4(v: &[Vector3<f64>], s: &[usize; 4]) -> [Vector3<f64>; 4] {
        s.map(|i| v[i])
    }

    fn distinct4(rng: &mut ChaCha8Rng, n: usize) -> [usize; 4] {
        loop {
            let s = [(); 4].map(|_| rng.random_range(0..n));
            if (0..4).all(|i| (0..i).all(|j| s[i] != s[j])) {
                return s;
            }
        }
    }

    fn sign_free_distance(e: &Matrix3<f64>, f: &Matrix3<f64>) -> f64 {
        let (e, f) = (e / e.norm(), f / f.norm());
        (e - f).norm().min((e + f).norm())
    }

    #[test]
    fn planted_pose_follows_trait_conventions() {
        // The test scenes themselves: R = R_y(yaw) has ground_yaw = yaw, and C has the heading.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..100 {
            let (yaw, heading, pose) = random_pose(&mut rng);
            assert!(wrap(pose.ground_yaw() - yaw).abs() < 1e-12);
            assert!(wrap(pose.ground_heading() - heading).abs() < 1e-12);
            assert!(wrap(yaw_from_rotation(&pose.rotation) - yaw).abs() < 1e-12);
            // E has the planar form with the documented entries.
            let t = pose.translation.into_inner();
            let (c, s) = (yaw.cos(), yaw.sin());
            let e = crate::pose::skew(&t) * pose.rotation.matrix();
            let expect = Matrix3::new(
                0.0,
                -t.z,
                0.0,
                t.z * c + t.x * s,
                0.0,
                t.z * s - t.x * c,
                0.0,
                t.x,
                0.0,
            );
            assert!((e - expect).norm() < 1e-12);
        }
    }

    #[test]
    fn adjugate_times_matrix_is_determinant() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..20 {
            let m = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let adj = adjugate4(&m);
            let det = m.determinant();
            assert!((adj * m - Matrix4::identity() * det).norm() < 1e-12);
            assert!((m * adj - Matrix4::identity() * det).norm() < 1e-12);
        }
    }

    #[test]
    fn recovers_planted_pose_noise_free() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut z_negative = 0;
        for _ in 0..200 {
            let (yaw, heading, pose) = random_pose(&mut rng);
            let sc = scene(&mut rng, pose, 30, 0.0);
            z_negative += sc.a.iter().filter(|v| v.z < 0.0).count();
            let e_true = crate::pose::essential_from_pose(&sc.pose);
            let s = distinct4(&mut rng, sc.a.len());
            let e = planar_4pt(&sample4(&sc.a, &s), &sample4(&sc.b, &s)).expect("solution");
            assert!((e.norm() - 1.0).abs() < 1e-12);
            assert!(
                sign_free_distance(&e, &e_true) < 1e-9,
                "E off by {}",
                sign_free_distance(&e, &e_true)
            );
            let all: Vec<usize> = (0..sc.a.len()).collect();
            let (pp, count) = decompose_planar(&e, &sc.a, &sc.b, &all).expect("decomposition");
            assert_eq!(count, sc.a.len());
            assert!(wrap(pp.yaw - yaw).abs() < 1e-9, "yaw {} vs {}", pp.yaw, yaw);
            assert!(
                wrap(pp.heading - heading).abs() < 1e-9,
                "heading {} vs {}",
                pp.heading,
                heading
            );
            assert_eq!(pp.yaw, pp.pose.ground_yaw());
            assert_eq!(pp.heading, pp.pose.ground_heading());
            assert!(pp.pose.rotation_error(&pose) < 1e-9);
            assert!(pp.pose.translation_error(&pose) < 1e-9);
            // The sign of E does not matter.
            let (pm, _) = decompose_planar(&-e, &sc.a, &sc.b, &all).expect("decomposition");
            assert!(wrap(pm.heading - heading).abs() < 1e-9);
            assert!(wrap(pm.yaw - yaw).abs() < 1e-9);
        }
        assert!(
            z_negative > 1000,
            "the scenes must include points behind the image plane"
        );
    }

    #[test]
    fn matches_svd_least_squares_null_vector_under_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..200 {
            let (_, _, pose) = random_pose(&mut rng);
            let sc = scene(&mut rng, pose, 4, 0.01);
            let s = [0, 1, 2, 3];
            let Some(e) = planar_4pt(&sample4(&sc.a, &s), &sample4(&sc.b, &s)) else {
                continue;
            };
            let m = Matrix4::from_rows(&s.map(|i| row(&sc.a[i], &sc.b[i]).transpose()));
            let svd = m.svd(false, true);
            let v_t = svd.v_t.unwrap();
            let (k, _) = svd.singular_values.argmin();
            let v = v_t.row(k).transpose();
            let sv = &svd.singular_values;
            let mut sorted = [sv[0], sv[1], sv[2], sv[3]];
            sorted.sort_by(f64::total_cmp);
            if sorted[0] > 0.5 * sorted[1] {
                continue; // near-repeated smallest singular value: the null vector is ill-defined
            }
            let d = sign_free_distance(&e, &matrix_from(&v));
            assert!(d < 1e-6, "differs from the SVD null vector by {d}");
        }
    }

    #[test]
    fn heading_of_goal_ahead_and_left_is_in_first_quadrant() {
        // B is 1 m in front of A and 1 m to its left (−x), turned 0.3 rad to the left.
        let c = Vector3::new(-1.0, 0.0, 1.0);
        let rotation = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.3);
        let pose = RelativePose {
            rotation,
            translation: Unit::new_normalize(-(rotation * c)),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let sc = scene(&mut rng, pose, 20, 0.0);
        let all: Vec<usize> = (0..20).collect();
        let e = planar_refit(&sc.a, &sc.b, &all, None).expect("solution");
        let (pp, count) = decompose_planar(&e, &sc.a, &sc.b, &all).expect("decomposition");
        assert_eq!(count, 20);
        assert!(
            pp.heading > 0.0 && pp.heading < FRAC_PI_2,
            "heading {}",
            pp.heading
        );
        assert!((pp.heading - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        assert!((pp.yaw - 0.3).abs() < 1e-9, "yaw {}", pp.yaw);
    }

    #[test]
    fn refit_heading_error_below_0_01_rad_with_0_001_rad_noise() {
        // Asserted bound: heading and yaw errors < 0.01 rad on 200 points with σ = 0.001 rad.
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut worst: f64 = 0.0;
        for _ in 0..20 {
            let (yaw, heading, pose) = random_pose(&mut rng);
            let sc = scene(&mut rng, pose, 200, 0.001);
            let all: Vec<usize> = (0..200).collect();
            let e = planar_refit(&sc.a, &sc.b, &all, None).expect("solution");
            // On the manifold: e2² + e8² = e4² + e6², unit norm.
            let p = e[(0, 1)].hypot(e[(2, 1)]);
            let q = e[(1, 0)].hypot(e[(1, 2)]);
            assert!((p - q).abs() < 1e-12 && (e.norm() - 1.0).abs() < 1e-12);
            let (pp, count) = decompose_planar(&e, &sc.a, &sc.b, &all).expect("decomposition");
            assert!(count > 190);
            let err = wrap(pp.heading - heading).abs();
            worst = worst.max(err);
            assert!(err < 0.01, "heading error {err}");
            assert!(
                wrap(pp.yaw - yaw).abs() < 0.01,
                "yaw error {}",
                wrap(pp.yaw - yaw)
            );
        }
        eprintln!("worst heading error {worst:.2e} rad");
    }

    #[test]
    fn refit_weights_select_points() {
        // Zero weights switch off gross outliers completely.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (_, heading, pose) = random_pose(&mut rng);
        let mut sc = scene(&mut rng, pose, 40, 0.0);
        let mut w = vec![1.0; 40];
        for (b, w) in sc.b.iter_mut().zip(w.iter_mut()).take(10) {
            *b = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)).normalize();
            *w = 0.0;
        }
        let all: Vec<usize> = (0..40).collect();
        let spoiled = planar_refit(&sc.a, &sc.b, &all, None).expect("solution");
        let (ps, _) = decompose_planar(&spoiled, &sc.a, &sc.b, &all[10..]).expect("decomposition");
        assert!(
            wrap(ps.heading - heading).abs() > 1e-6,
            "outliers must matter unweighted"
        );
        let e = planar_refit(&sc.a, &sc.b, &all, Some(&w)).expect("solution");
        let (pp, _) = decompose_planar(&e, &sc.a, &sc.b, &all[10..]).expect("decomposition");
        assert!(wrap(pp.heading - heading).abs() < 1e-9);
        // Wrong weight length, negative or NaN weight, index out of range: None.
        assert!(planar_refit(&sc.a, &sc.b, &all, Some(&w[1..])).is_none());
        w[20] = -1.0;
        assert!(planar_refit(&sc.a, &sc.b, &all, Some(&w)).is_none());
        w[20] = f64::NAN;
        assert!(planar_refit(&sc.a, &sc.b, &all, Some(&w)).is_none());
        assert!(planar_refit(&sc.a, &sc.b, &[0, 1, 2, 40], None).is_none());
    }

    #[test]
    fn degenerate_or_non_finite_input_gives_none() {
        let p = Vector3::new(0.3, 0.4, 0.5).normalize();
        let q = Vector3::new(-0.2, 0.5, 0.6).normalize();
        // Identical correspondences.
        assert!(planar_4pt(&[p; 4], &[q; 4]).is_none());
        assert!(planar_refit(&[p; 10], &[q; 10], &[0, 1, 2, 3, 4, 5], None).is_none());
        // Two distinct correspondences, each twice: null space of dimension 2.
        assert!(planar_4pt(&[p, q, p, q], &[q, p, q, p]).is_none());
        // Points at camera height (y = 0) give no equations.
        let h = [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(0.6, 0.0, -0.8),
        ];
        assert!(planar_4pt(&h, &h).is_none());
        // Zero bearings.
        assert!(planar_4pt(&[Vector3::zeros(); 4], &[Vector3::zeros(); 4]).is_none());
        // Non-finite values.
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let (_, _, pose) = random_pose(&mut rng);
        let sc = scene(&mut rng, pose, 10, 0.0);
        let all: Vec<usize> = (0..10).collect();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut a = sample4(&sc.a, &[0, 1, 2, 3]);
            a[2].y = bad;
            assert!(planar_4pt(&a, &sample4(&sc.b, &[0, 1, 2, 3])).is_none());
            let mut av = sc.a.clone();
            av[5].x = bad;
            assert!(planar_refit(&av, &sc.b, &all, None).is_none());
            let mut e = crate::pose::essential_from_pose(&pose);
            e[(1, 0)] = bad;
            assert!(decompose_planar(&e, &sc.a, &sc.b, &all).is_none());
        }
        // A matrix without translation or rotation part, and indices out of range.
        assert!(decompose_planar(&Matrix3::zeros(), &sc.a, &sc.b, &all).is_none());
        let e = crate::pose::essential_from_pose(&pose);
        assert!(decompose_planar(&e, &sc.a, &sc.b, &[0, 11]).is_none());
        // Too few points for the refit.
        assert!(planar_refit(&sc.a, &sc.b, &[0, 1], None).is_none());
        assert!(planar_refit(&sc.a, &sc.b, &[], None).is_none());
    }

    fn correspondences(sc: &Scene) -> Correspondences {
        Correspondences::from_bearings(sc.a.clone(), sc.b.clone(), 1e-3).expect("valid")
    }

    #[test]
    fn solver_recovers_planted_model_with_finite_residuals() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let solver = PlanarFourPoint;
        assert_eq!(solver.space(), Space::Bearings);
        for _ in 0..50 {
            let (yaw, heading, pose) = random_pose(&mut rng);
            let sc = scene(&mut rng, pose, 50, 0.0);
            let data = correspondences(&sc);
            let s = distinct4(&mut rng, 50);
            let mut models = Vec::new();
            solver.solve(&data, &s, &mut models);
            assert_eq!(models.len(), 1);
            let m = &models[0];
            assert!(solver.model_ok(m, &data, &s));
            assert!(wrap(m.pose.yaw - yaw).abs() < 1e-9);
            let mut res = vec![0.0; 50];
            solver.residuals(m, &data, &mut res);
            assert!(
                res.iter().all(|&r| r < 1e-18),
                "max residual {:?}",
                res.iter().cloned().fold(0.0, f64::max)
            );
            let all: Vec<usize> = (0..50).collect();
            let mut refits = Vec::new();
            solver.refit(&data, &all, None, m, &mut refits);
            // The refined model only (the linear one is the fallback).
            assert_eq!(refits.len(), 1);
            for r in &refits {
                let tv = solver.to_two_view(r, &data, &all);
                assert_eq!(tv.kind, ModelKind::PlanarEssential);
                assert!((tv.matrix.norm() - 1.0).abs() < 1e-12);
                let h = tv.ground_heading().expect("pose");
                assert!(wrap(h - heading).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn model_ok_rejects_sample_behind_cameras() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let solver = PlanarFourPoint;
        let (_, _, pose) = random_pose(&mut rng);
        let mut sc = scene(&mut rng, pose, 20, 0.0);
        let s = [0, 1, 2, 3];
        let data = correspondences(&sc);
        let mut models = Vec::new();
        solver.solve(&data, &s, &mut models);
        let good = models[0];
        assert!(solver.model_ok(&good, &data, &s));
        // The same matrix with the other candidate (t → −t): the whole sample is behind.
        let mut flipped = good;
        flipped.pose.pose.translation = -flipped.pose.pose.translation;
        assert!(!solver.model_ok(&flipped, &data, &s));
        // Two of the four sample points mirrored through both centres (a → −a, b → −b): the
        // epipolar equations still hold, but no candidate has all four in front.
        for i in [1, 3] {
            sc.a[i] = -sc.a[i];
            sc.b[i] = -sc.b[i];
        }
        let data = correspondences(&sc);
        let mut models = Vec::new();
        solver.solve(&data, &s, &mut models);
        assert!(models.iter().all(|m| !solver.model_ok(m, &data, &s)));
        assert!(!solver.model_ok(&good, &data, &s));
        // Out-of-range sample index: rejected, no panic.
        assert!(!solver.model_ok(&good, &data, &[0, 1, 2, 99]));
    }

    #[test]
    fn residual_is_infinite_behind_cameras() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let solver = PlanarFourPoint;
        let (_, _, pose) = random_pose(&mut rng);
        let mut sc = scene(&mut rng, pose, 30, 0.0);
        for i in 20..30 {
            sc.a[i] = -sc.a[i];
            sc.b[i] = -sc.b[i];
        }
        sc.a[19].z = f64::NAN;
        let data = correspondences(&sc);
        let mut models = Vec::new();
        solver.solve(&data, &[0, 1, 2, 3], &mut models);
        let mut res = vec![0.0; 30];
        solver.residuals(&models[0], &data, &mut res);
        assert!(res[..19].iter().all(|&r| r < 1e-18));
        assert!(res[19..].iter().all(|&r| r == f64::INFINITY));
        // An output shorter or longer than the data does not panic.
        let mut short = vec![0.0; 5];
        solver.residuals(&models[0], &data, &mut short);
        let mut long = vec![0.0; 35];
        solver.residuals(&models[0], &data, &mut long);
        assert!(long[30..].iter().all(|&r| r == f64::INFINITY));
    }

    #[test]
    fn solver_degenerate_sample_appends_nothing() {
        let p = Vector3::new(0.3, 0.4, 0.5);
        let q = Vector3::new(-0.2, 0.5, 0.6);
        let data = Correspondences::from_bearings(vec![p; 6], vec![q; 6], 1e-3).expect("valid");
        let mut models = Vec::new();
        let start = PlanarModel {
            matrix: Matrix3::zeros(),
            pose: PlanarPose {
                yaw: 0.0,
                heading: 0.0,
                pose: RelativePose {
                    rotation: Rotation3::identity(),
                    translation: Vector3::z_axis(),
                },
            },
        };
        PlanarFourPoint.solve(&data, &[0, 1, 2, 3], &mut models);
        PlanarFourPoint.solve(&data, &[0, 1, 2], &mut models);
        PlanarFourPoint.solve(&data, &[0, 1, 2, 60], &mut models);
        PlanarFourPoint.refit(&data, &[0, 1, 2, 3, 4, 5], None, &start, &mut models);
        assert!(models.is_empty());
    }

    /// Absolute yaw and heading errors (radians) of `pp` against the truth.
    fn angle_errors(pp: &PlanarPose, yaw: f64, heading: f64) -> (f64, f64) {
        (wrap(pp.yaw - yaw).abs(), wrap(pp.heading - heading).abs())
    }

    fn median(v: &[f64]) -> f64 {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    }

    /// The linear refit over all points of `sc`, decomposed by cheirality.
    fn linear(sc: &Scene) -> PlanarPose {
        let all: Vec<usize> = (0..sc.a.len()).collect();
        let e = planar_refit(&sc.a, &sc.b, &all, None).expect("solution");
        decompose_planar(&e, &sc.a, &sc.b, &all)
            .expect("decomposition")
            .0
    }

    #[test]
    fn from_angles_follows_ground_yaw_and_heading() {
        let mut rng = ChaCha8Rng::seed_from_u64(20);
        for k in 0..200 {
            let (yaw, heading, planted) = random_pose(&mut rng);
            // Angles outside (−π, π] are wrapped.
            let shift = 2.0 * PI * (k % 3) as f64 - 2.0 * PI;
            let pp = PlanarPose::from_angles(yaw + shift, heading - shift).expect("pose");
            assert_eq!(pp.yaw, pp.pose.ground_yaw());
            assert_eq!(pp.heading, pp.pose.ground_heading());
            assert!(pp.yaw > -PI && pp.yaw <= PI && pp.heading > -PI && pp.heading <= PI);
            assert!(wrap(pp.yaw - yaw).abs() < 1e-12, "yaw {} vs {yaw}", pp.yaw);
            assert!(wrap(pp.heading - heading).abs() < 1e-12);
            assert!(pp.pose.rotation_error(&planted) < 1e-12);
            assert!(pp.pose.translation_error(&planted) < 1e-12);
            assert!(pp.pose.translation.y.abs() < 1e-15);
            assert!((yaw_from_rotation(&pp.pose.rotation) - pp.yaw).abs() < 1e-15);
            // E(θ, φ) is [t]×R of that pose.
            let e = crate::pose::essential_from_pose(&pp.pose);
            assert!((essential_of_angles(yaw, heading) - e).norm() < 1e-12);
        }
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(PlanarPose::from_angles(bad, 0.0).is_none());
            assert!(PlanarPose::from_angles(0.0, bad).is_none());
        }
    }

    #[test]
    fn analytic_jacobian_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let signed = |y: f64, h: f64, a: &Vector3<f64>, b: &Vector3<f64>| {
            let e = essential_of_angles(y, h);
            let de = essential_derivatives(y, h);
            residual_and_gradient(&e, &de, a, b).expect("residual").0
        };
        let mut checked = 0;
        for _ in 0..20 {
            let (yaw, heading, pose) = random_pose(&mut rng);
            let sc = scene(&mut rng, pose, 30, 0.02);
            let (y, h) = (yaw + 0.05, heading - 0.1);
            let e = essential_of_angles(y, h);
            let de = essential_derivatives(y, h);
            for (a, b) in sc.a.iter().zip(&sc.b) {
                let (r, j) = residual_and_gradient(&e, &de, a, b).expect("residual");
                let s = sampson_bearing_sq(&e, a, b);
                assert!((r * r - s).abs() <= 1e-12 * s.max(1e-12));
                let d = 1e-6;
                let jy = (signed(y + d, h, a, b) - signed(y - d, h, a, b)) / (2.0 * d);
                let jh = (signed(y, h + d, a, b) - signed(y, h - d, a, b)) / (2.0 * d);
                assert!((jy - j[0]).abs() < 1e-7, "∂r/∂θ {} vs {jy}", j[0]);
                assert!((jh - j[1]).abs() < 1e-7, "∂r/∂φ {} vs {jh}", j[1]);
                checked += 1;
            }
        }
        assert_eq!(checked, 600);
    }

    #[test]
    fn refine_noise_free_recovers_truth_from_far_start() {
        // Start 10° off in yaw and 20° in heading: converges to the planted motion.
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        for _ in 0..100 {
            let (yaw, heading, pose) = random_pose(&mut rng);
            let sc = scene(&mut rng, pose, 50, 0.0);
            let all: Vec<usize> = (0..50).collect();
            let start =
                PlanarPose::from_angles(yaw + 10f64.to_radians(), heading - 20f64.to_radians())
                    .expect("pose");
            let p = refine_planar(&start, &sc.a, &sc.b, &all, None, 30);
            let (ey, eh) = angle_errors(&p, yaw, heading);
            assert!(ey < 1e-9 && eh < 1e-9, "errors {ey:e}, {eh:e}");
            assert_eq!(p.yaw, p.pose.ground_yaw());
            assert_eq!(p.heading, p.pose.ground_heading());
        }
    }

    /// A scene like the verifier's cylindrical panoramas: points at horizontal distance 1–8 m and
    /// 1.5 m below to 1 m above the camera (many near the horizon, where the linear fit's algebraic
    /// error is small), a baseline of 0.75 m.
    fn panorama_scene(rng: &mut ChaCha8Rng, pose: RelativePose, n: usize, sigma: f64) -> Scene {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        while a.len() < n {
            let az = rng.random_range(0.0..2.0 * PI);
            let r = rng.random_range(1.0..8.0);
            let x = Vector3::new(r * az.sin(), rng.random_range(-1.5..1.0), r * az.cos());
            let xb = pose.rotation * x + pose.translation.into_inner() * 0.75;
            a.push(noisy(rng, x.normalize(), sigma));
            b.push(noisy(rng, xb.normalize(), sigma));
        }
        Scene { pose, a, b }
    }

    type SceneFn = fn(&mut ChaCha8Rng, RelativePose, usize, f64) -> Scene;

    /// Per seed: (refined yaw error, refined heading error, linear yaw error, linear heading error,
    /// refined cost, linear cost) on 200 points with σ = 0.001 rad. The refinement starts from
    /// `start(yaw, heading, linear)`.
    fn compare_with_linear(
        make: SceneFn,
        seeds: std::ops::Range<u64>,
        start: impl Fn(f64, f64, &PlanarPose) -> PlanarPose,
    ) -> Vec<[f64; 6]> {
        seeds
            .map(|seed| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let (yaw, heading, pose) = random_pose(&mut rng);
                let sc = make(&mut rng, pose, 200, 0.001);
                let all: Vec<usize> = (0..200).collect();
                let lin = linear(&sc);
                let p = refine_planar(&start(yaw, heading, &lin), &sc.a, &sc.b, &all, None, 20);
                let (ey, eh) = angle_errors(&p, yaw, heading);
                let (fy, fh) = angle_errors(&lin, yaw, heading);
                let points = gather_weighted(&sc.a, &sc.b, &all, None).expect("points");
                let cost = |q: &PlanarPose| weighted_cost(&points, q.yaw, q.heading);
                [ey, eh, fy, fh, cost(&p), cost(&lin)]
            })
            .collect()
    }

    fn column_median(rows: &[[f64; 6]], k: usize) -> f64 {
        median(&rows.iter().map(|r| r[k]).collect::<Vec<_>>())
    }

    #[test]
    fn refine_from_perturbed_start_lowers_cost_and_median_yaw_error() {
        // 200 points, bearing noise σ = 0.001 rad, start 2° off in yaw and 5° in heading, 50 seeds.
        // Measured (both scenes): worst refined error 1.9e-3 rad; the refined pose at least as close
        // to the truth as planar_refit (in max(yaw error, heading error)) on 31/50 (wide scene) and
        // 32/50 (panorama scene) seeds; lower Sampson cost on 50/50.
        // Asserted: errors < 3e-3 rad, at least as close on ≥ 25/50, cost never higher, median
        // yaw error lower.
        let scenes: [(&str, SceneFn); 2] = [("wide", scene), ("panorama", panorama_scene)];
        for (name, make) in scenes {
            let rows = compare_with_linear(make, 1000..1050, |yaw, heading, _| {
                PlanarPose::from_angles(yaw + 2f64.to_radians(), heading + 5f64.to_radians())
                    .expect("pose")
            });
            let closer = rows
                .iter()
                .filter(|r| r[0].max(r[1]) <= r[2].max(r[3]))
                .count();
            let worst = rows.iter().map(|r| r[0].max(r[1])).fold(0.0, f64::max);
            eprintln!(
                "{name}, 50 seeds: refine_planar median yaw {:.2e} heading {:.2e}, planar_refit \
                 median yaw {:.2e} heading {:.2e} rad; refined at least as close on {closer}/50; \
                 worst refined {worst:.2e}",
                column_median(&rows, 0),
                column_median(&rows, 1),
                column_median(&rows, 2),
                column_median(&rows, 3),
            );
            assert!(worst < 3e-3, "{name}: worst refined error {worst:e}");
            assert!(
                closer >= 25,
                "{name}: at least as close on only {closer}/50 seeds"
            );
            for r in &rows {
                assert!(
                    r[4] <= r[5],
                    "{name}: refined cost {} > linear {}",
                    r[4],
                    r[5]
                );
            }
            assert!(column_median(&rows, 0) < column_median(&rows, 2));
        }
    }

    #[test]
    fn refine_median_errors_below_linear_refit_over_100_seeds() {
        // Measurement over 100 seeds (200 points, σ = 0.001 rad), started from the linear refit
        // itself, as in the robust estimator's refit. Asserted: median yaw and heading errors not
        // above the linear ones.
        let scenes: [(&str, SceneFn); 2] = [("wide", scene), ("panorama", panorama_scene)];
        for (name, make) in scenes {
            let rows = compare_with_linear(make, 2000..2100, |_, _, lin| *lin);
            let m = [0, 1, 2, 3].map(|k| column_median(&rows, k));
            eprintln!(
                "{name}, 100 seeds: refine_planar median yaw {:.2e} heading {:.2e}, planar_refit \
                 median yaw {:.2e} heading {:.2e} rad",
                m[0], m[1], m[2], m[3]
            );
            assert!(m[0] <= m[2] && m[1] <= m[3], "{name}: medians {m:?}");
        }
    }
    #[test]
    fn refine_ignores_zero_weight_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let (yaw, heading, pose) = random_pose(&mut rng);
        let mut sc = scene(&mut rng, pose, 40, 0.0);
        let mut w = vec![1.0; 40];
        for (b, w) in sc.b.iter_mut().zip(w.iter_mut()).take(10) {
            *b = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)).normalize();
            *w = 0.0;
        }
        let all: Vec<usize> = (0..40).collect();
        let start = PlanarPose::from_angles(yaw - 0.03, heading + 0.08).expect("pose");
        let spoiled = refine_planar(&start, &sc.a, &sc.b, &all, None, 30);
        let (ey, eh) = angle_errors(&spoiled, yaw, heading);
        assert!(ey.max(eh) > 1e-6, "outliers must matter unweighted");
        let p = refine_planar(&start, &sc.a, &sc.b, &all, Some(&w), 30);
        let (ey, eh) = angle_errors(&p, yaw, heading);
        assert!(ey < 1e-9 && eh < 1e-9, "errors {ey:e}, {eh:e}");
        // The same as leaving the outliers out.
        let q = refine_planar(&start, &sc.a, &sc.b, &all[10..], None, 30);
        assert!((p.yaw - q.yaw).abs() < 1e-12 && (p.heading - q.heading).abs() < 1e-12);
    }

    #[test]
    fn refine_bad_or_degenerate_input_leaves_pose_unchanged() {
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let (yaw, heading, pose) = random_pose(&mut rng);
        let sc = scene(&mut rng, pose, 30, 0.001);
        let all: Vec<usize> = (0..30).collect();
        let start = PlanarPose::from_angles(yaw + 0.02, heading - 0.05).expect("pose");
        let w = vec![1.0; 30];
        let unchanged = |p: PlanarPose| assert_eq!(p, start);
        // Wrong-length, negative or NaN weights; indices out of range; too few points; no steps.
        unchanged(refine_planar(&start, &sc.a, &sc.b, &all, Some(&w[1..]), 20));
        let mut bad_w = w.clone();
        bad_w[3] = -1.0;
        unchanged(refine_planar(&start, &sc.a, &sc.b, &all, Some(&bad_w), 20));
        bad_w[3] = f64::NAN;
        unchanged(refine_planar(&start, &sc.a, &sc.b, &all, Some(&bad_w), 20));
        unchanged(refine_planar(
            &start,
            &sc.a,
            &sc.b,
            &[0, 1, 2, 30],
            None,
            20,
        ));
        unchanged(refine_planar(&start, &sc.a, &sc.b, &[], None, 20));
        unchanged(refine_planar(&start, &sc.a, &sc.b, &[7], None, 20));
        unchanged(refine_planar(
            &start,
            &sc.a,
            &sc.b,
            &all,
            Some(&[0.0; 30]),
            20,
        ));
        unchanged(refine_planar(&start, &sc.a, &sc.b, &all, None, 0));
        // Non-finite bearings or start angles.
        for bad in [f64::NAN, f64::INFINITY] {
            let mut a = sc.a.clone();
            a[4].y = bad;
            unchanged(refine_planar(&start, &a, &sc.b, &all, None, 20));
            let mut s = start;
            s.heading = bad;
            let p = refine_planar(&s, &sc.a, &sc.b, &all, None, 20);
            assert_eq!((p.yaw, p.pose), (s.yaw, s.pose));
            assert_eq!(p.heading.to_bits(), bad.to_bits());
        }
        // Identical correspondences, and points at camera height (no equation): degenerate.
        let p = Vector3::new(0.3, 0.4, 0.5).normalize();
        let q = Vector3::new(-0.2, 0.5, 0.6).normalize();
        unchanged(refine_planar(
            &start,
            &[p; 10],
            &[q; 10],
            &all[..10],
            None,
            20,
        ));
        let h: Vec<Vector3<f64>> = (0..10)
            .map(|k| {
                let az = k as f64;
                Vector3::new(az.sin(), 0.0, az.cos())
            })
            .collect();
        unchanged(refine_planar(&start, &h, &h, &all[..10], None, 20));
        // At the optimum already: no step lowers the cost, the pose stays.
        let opt = refine_planar(&start, &sc.a, &sc.b, &all, None, 50);
        assert_ne!(opt, start);
        let again = refine_planar(&opt, &sc.a, &sc.b, &all, None, 50);
        assert!((again.yaw - opt.yaw).abs() < 1e-12 && (again.heading - opt.heading).abs() < 1e-12);
    }

    #[test]
    fn refine_never_nan_on_random_bearings() {
        // Pure outliers and random starts: the result is finite, with consistent angles.
        let mut rng = ChaCha8Rng::seed_from_u64(25);
        let rand_unit =
            |rng: &mut ChaCha8Rng| Vector3::new(gauss(rng), gauss(rng), gauss(rng)).normalize();
        for _ in 0..100 {
            let a: Vec<_> = (0..20).map(|_| rand_unit(&mut rng)).collect();
            let b: Vec<_> = (0..20).map(|_| rand_unit(&mut rng)).collect();
            let (yaw, heading, _) = random_pose(&mut rng);
            let start = PlanarPose::from_angles(yaw, heading).expect("pose");
            let idx: Vec<usize> = (0..20).collect();
            let p = refine_planar(&start, &a, &b, &idx, None, 30);
            assert!(p.yaw.is_finite() && p.heading.is_finite());
            assert!(p.pose.rotation.matrix().iter().all(|v| v.is_finite()));
            assert_eq!(p.yaw, p.pose.ground_yaw());
            assert_eq!(p.heading, p.pose.ground_heading());
        }
    }

    #[test]
    fn refit_pushes_refined_model_or_falls_back_to_linear() {
        let mut rng = ChaCha8Rng::seed_from_u64(26);
        let solver = PlanarFourPoint;
        for _ in 0..20 {
            let (_, _, pose) = random_pose(&mut rng);
            let sc = scene(&mut rng, pose, 100, 0.001);
            let data = correspondences(&sc);
            let all: Vec<usize> = (0..100).collect();
            let mut models = Vec::new();
            solver.solve(&data, &distinct4(&mut rng, 100), &mut models);
            let Some(start) = models.first().copied() else {
                continue;
            };
            let mut refits = Vec::new();
            solver.refit(&data, &all, None, &start, &mut refits);
            assert_eq!(refits.len(), 1);
            let (da, db) = data.bearings().expect("bearings");
            let linear_matrix = planar_refit(da, db, &all, None).expect("linear fit");
            let (linear_pose, _) = decompose_planar(&linear_matrix, da, db, &all).expect("pose");
            let linear = PlanarModel {
                matrix: linear_matrix,
                pose: linear_pose,
            };
            let cost = |m: &PlanarModel| -> f64 {
                let mut r = vec![0.0; 100];
                solver.residuals(m, &data, &mut r);
                r.iter().map(|x| x.min(1e-4)).sum()
            };
            let m = &refits[0];
            assert!((m.matrix.norm() - 1.0).abs() < 1e-12);
            assert_eq!(m.pose.yaw, m.pose.pose.ground_yaw());
            assert_eq!(m.pose.heading, m.pose.pose.ground_heading());
            let e = crate::pose::essential_from_pose(&m.pose.pose);
            assert!(sign_free_distance(&m.matrix, &e) < 1e-12);
            // Cheirality: the cached pose has (nearly) every point in front.
            let (_, count) = decompose_planar(&m.matrix, &sc.a, &sc.b, &all).expect("pose");
            assert!(count > 95);
            assert!(solver.model_ok(m, &data, &all[..50]) || count < 100);
            // Why the linear candidate is not offered too: the refined model fits at least as
            // well as the linear fit.
            assert!(cost(m) <= cost(&linear) * (1.0 + 1e-9));
            // Bad start: the linear refit alone (fallback).
            let mut bad = start;
            bad.pose.yaw = f64::NAN;
            let mut fallback = Vec::new();
            solver.refit(&data, &all, None, &bad, &mut fallback);
            assert_eq!(fallback, vec![linear]);
            // Wrong-length weights: neither refit is possible.
            let mut none = Vec::new();
            solver.refit(&data, &all, Some(&[1.0; 3]), &start, &mut none);
            assert!(none.is_empty());
        }
    }
}
