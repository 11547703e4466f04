//! Relative poses from essential matrices: decomposition, cheirality, depths.
//!
//! `E = [t]× R` with `X_B = R·X_A + t` (see the crate docs). A point is *in front* of both cameras
//! when its depths along both bearings are positive; for panoramic cameras this is the only
//! meaningful notion of "in front".

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use topomap_traits::RelativePose;

/// The cross-product matrix: `skew(v) · w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `E = [t]× R` of a relative pose (unit Frobenius norm up to `|t| = 1`: ‖E‖_F = √2).
pub fn essential_from_pose(pose: &RelativePose) -> Matrix3<f64> {
    skew(&pose.translation) * pose.rotation.matrix()
}

/// The four `(R, t)` candidates of an essential matrix (Hartley & Zisserman, §9.6.2).
///
/// With `E = U diag(1,1,0) Vᵀ` (U, V proper rotations), `R ∈ {U W Vᵀ, U Wᵀ Vᵀ}` and `t = ±u₃`.
/// A non-finite or zero `E` gives four identity rotations with `t = z` (callers count points in
/// front, which then fails). Cost: one 3×3 SVD.
pub fn decompose_essential(e: &Matrix3<f64>) -> [(Rotation3<f64>, Unit<Vector3<f64>>); 4] {
    let fallback = [(Rotation3::identity(), Vector3::z_axis()); 4];
    if !e.iter().all(|v| v.is_finite()) || e.norm() == 0.0 {
        return fallback;
    }
    let svd = e.svd(true, true);
    let (Some(mut u), Some(mut v_t)) = (svd.u, svd.v_t) else {
        return fallback;
    };
    // nalgebra sorts singular values in descending order; the null direction is the third.
    if u.determinant() < 0.0 {
        u.column_mut(2).neg_mut();
    }
    if v_t.determinant() < 0.0 {
        v_t.row_mut(2).neg_mut();
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let r1 = Rotation3::from_matrix_unchecked(u * w * v_t);
    let r2 = Rotation3::from_matrix_unchecked(u * w.transpose() * v_t);
    let t = Unit::new_normalize(u.column(2).into_owned());
    let tn = -t;
    [(r1, t), (r1, tn), (r2, t), (r2, tn)]
}

/// Depths `(λ_a, λ_b)` with `λ_b b ≈ R (λ_a a) + t`, by least squares (midpoint triangulation).
///
/// `a`, `b` are unit bearings. `None` when the rays are (nearly) parallel, where depth is undefined.
pub fn depths(
    rotation: &Rotation3<f64>,
    t: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> Option<(f64, f64)> {
    depths_of_rays(&(rotation * a), t, b)
}

/// Midpoint depths `(λ_a, λ_b)` with `λ_b b ≈ λ_a u + t`, for unit rays `u` (A's bearing rotated into
/// B's frame) and `b`. `None` when the rays are (nearly) parallel.
fn depths_of_rays(u: &Vector3<f64>, t: &Vector3<f64>, b: &Vector3<f64>) -> Option<(f64, f64)> {
    let uw = u.dot(b);
    let det = 1.0 - uw * uw;
    if !(det > 1e-12) {
        return None;
    }
    // Minimize |λa u − λb b + t|²: [1, −uw; −uw, 1] [λa; λb] = [−u·t; b·t].
    let ru = -u.dot(t);
    let rb = b.dot(t);
    Some(((ru + uw * rb) / det, (rb + uw * ru) / det))
}

/// Whether the correspondence lies in front of both cameras under `(R, t)`.
pub fn in_front(
    rotation: &Rotation3<f64>,
    t: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> bool {
    matches!(depths(rotation, t, a, b), Some((la, lb)) if la > 0.0 && lb > 0.0)
}

/// The four `(R, t)` candidates of an essential matrix in closed form, without an SVD (Horn 1990):
/// with `E` scaled to `‖E‖_F = √2` and `t` its unit left null vector (`tᵀE = 0`, the longest cross
/// product of two columns), `R = cof(E) ∓ [t]× E` and `t → ±t`. Exact for an exact essential
/// matrix; for a merely near-essential one the rotations are close to orthonormal, which is enough
/// for cheirality counting. `None` for a zero, non-finite or rank-1 matrix.
///
/// Cost: ~100 flops (an SVD is ~20× more).
pub fn decompose_essential_closed_form(
    e: &Matrix3<f64>,
) -> Option<[(Matrix3<f64>, Vector3<f64>); 4]> {
    let norm = e.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let e = e * (std::f64::consts::SQRT_2 / norm);
    let (c0, c1, c2) = (e.column(0), e.column(1), e.column(2));
    let crosses = [c0.cross(&c1), c0.cross(&c2), c1.cross(&c2)];
    let t = crosses
        .into_iter()
        .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
    let tn = t.norm();
    if !(tn > 1e-12) {
        return None;
    }
    let t = t / tn;
    // cof(E)ᵢⱼ: for a 3×3 matrix the cofactor matrix is built from cross products of columns.
    let cof = Matrix3::from_columns(&[c1.cross(&c2), c2.cross(&c0), c0.cross(&c1)]);
    let tx_e = skew(&t) * e;
    let r1 = cof - tx_e;
    let r2 = cof + tx_e;
    Some([(r1, t), (r1, -t), (r2, t), (r2, -t)])
}

/// The rotation nearest a near-orthonormal matrix, by Gram–Schmidt on its columns (exact to
/// rounding when `m` is orthonormal to ~1e-8, which the callers guarantee). `None` when the columns
/// are degenerate.
fn orthonormalize(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    let c0 = m.column(0).into_owned();
    let c1 = m.column(1).into_owned();
    let n0 = c0.norm();
    if !(n0 > 1e-12) {
        return None;
    }
    let x = c0 / n0;
    let y = c1 - x * x.dot(&c1);
    let ny = y.norm();
    if !(ny > 1e-12) {
        return None;
    }
    let y = y / ny;
    let z = x.cross(&y);
    let r = Matrix3::from_columns(&[x, y, z]);
    r.iter()
        .all(|v| v.is_finite())
        .then(|| Rotation3::from_matrix_unchecked(r))
}

/// Depths with a rotation given as a (near-orthonormal) matrix, whose image of `a` is renormalized;
/// see [`depths`].
fn depths_m(
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let u = r * a;
    depths_of_rays(&(u / u.norm()), t, b)
}

/// The decomposition of `e` with the most of `indices` in front of both cameras, and that count.
///
/// Ties go to the first candidate in [`decompose_essential`]'s order. `None` when `e` is not finite
/// or zero, or no candidate has a point in front. The candidates come from the closed form
/// ([`decompose_essential_closed_form`]) when `e` is (numerically) essential, else from the SVD; the
/// returned rotation is orthonormal either way. Cost: 4·|indices| depth solves.
pub fn pose_from_essential(
    e: &Matrix3<f64>,
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
) -> Option<(RelativePose, usize)> {
    if !e.iter().all(|v| v.is_finite()) || e.norm() == 0.0 {
        return None;
    }
    // Essential test: 2 E Eᵀ E − tr(E Eᵀ) E = 0 (relative to ‖E‖³).
    let n = e.norm();
    let eet = e * e.transpose();
    let essential_residual = (2.0 * eet * e - eet.trace() * e).norm() / (n * n * n);
    let candidates: [(Matrix3<f64>, Vector3<f64>); 4] = match (essential_residual < 1e-6)
        .then(|| decompose_essential_closed_form(e))
        .flatten()
    {
        Some(c) => c,
        None => decompose_essential(e).map(|(r, t)| (*r.matrix(), t.into_inner())),
    };
    let mut best: Option<(usize, usize)> = None;
    for (k, (r, t)) in candidates.iter().enumerate() {
        let count = indices
            .iter()
            .filter(|&&i| match (a.get(i), b.get(i)) {
                (Some(ai), Some(bi)) => {
                    matches!(depths_m(r, t, ai, bi), Some((la, lb)) if la > 0.0 && lb > 0.0)
                }
                _ => false,
            })
            .count();
        if count > 0 && best.is_none_or(|(_, c)| count > c) {
            best = Some((k, count));
        }
    }
    let (k, count) = best?;
    let (r, t) = candidates[k];
    let rotation = orthonormalize(&r)?;
    Some((
        RelativePose {
            rotation,
            translation: Unit::new_normalize(t),
        },
        count,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_pose(rng: &mut ChaCha8Rng) -> RelativePose {
        let axis = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        RelativePose {
            rotation: Rotation3::new(axis.normalize() * rng.random_range(0.0..1.0)),
            translation: Unit::new_normalize(Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )),
        }
    }

    #[test]
    fn decomposition_contains_planted_pose_and_cheirality_picks_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let pose = random_pose(&mut rng);
            let e = essential_from_pose(&pose);
            let mut a = Vec::new();
            let mut b = Vec::new();
            while a.len() < 20 {
                // Points all around A (panoramic), in front of both along their bearings.
                let x = Vector3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                );
                let xb = pose.rotation * x + pose.translation.into_inner();
                if x.norm() < 0.5 || xb.norm() < 0.5 {
                    continue;
                }
                a.push(x.normalize());
                b.push(xb.normalize());
            }
            let idx: Vec<usize> = (0..a.len()).collect();
            let (found, count) = pose_from_essential(&e, &a, &b, &idx).unwrap();
            assert_eq!(count, 20);
            assert!(found.rotation_error(&pose) < 1e-9);
            assert!(found.translation_error(&pose) < 1e-9);
        }
    }

    #[test]
    fn closed_form_decomposition_matches_svd() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let pose = random_pose(&mut rng);
            let e = essential_from_pose(&pose) * rng.random_range(-3.0..3.0);
            let cands = decompose_essential_closed_form(&e).unwrap();
            // The planted rotation and translation are among the four candidates.
            let found = cands.iter().any(|(r, t)| {
                (r - pose.rotation.matrix()).norm() < 1e-9
                    && (t - pose.translation.into_inner()).norm() < 1e-9
            });
            assert!(found);
            for (r, _) in &cands {
                assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-9);
                assert!((r.determinant() - 1.0).abs() < 1e-9);
            }
        }
        assert!(decompose_essential_closed_form(&Matrix3::zeros()).is_none());
    }

    #[test]
    fn depths_recover_triangulated_point() {
        let pose = RelativePose {
            rotation: Rotation3::from_euler_angles(0.0, 0.3, 0.0),
            translation: Vector3::x_axis(),
        };
        let x = Vector3::new(1.0, 2.0, 4.0);
        let xb = pose.rotation * x + pose.translation.into_inner();
        let (la, lb) = depths(
            &pose.rotation,
            &pose.translation,
            &x.normalize(),
            &xb.normalize(),
        )
        .unwrap();
        assert!((la - x.norm()).abs() < 1e-9 && (lb - xb.norm()).abs() < 1e-9);
    }

    #[test]
    fn parallel_rays_have_no_depth() {
        let r = Rotation3::identity();
        assert!(depths(&r, &Vector3::x(), &Vector3::z(), &Vector3::z()).is_none());
    }

    #[test]
    fn non_finite_essential_gives_none() {
        let e = Matrix3::repeat(f64::NAN);
        assert!(pose_from_essential(&e, &[Vector3::z()], &[Vector3::z()], &[0]).is_none());
        let _ = decompose_essential(&e);
    }
}
