//! Degeneracy tests that name what a two-view estimate cannot determine: pure rotation and planar
//! scenes.

use nalgebra::{Matrix3, Rotation3, Vector3};
use topomap_geometry::homography::Homography4;
use topomap_traits::Correspondences;

use crate::ransac::{RansacParams, ransac};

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
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    r.iter()
        .all(|v| v.is_finite())
        .then(|| Rotation3::from_matrix_unchecked(r))
}

/// Fraction of `indices` whose bearings a single rotation explains within `threshold_rad`
/// (angle between `b` and `R a`).
pub fn rotation_fraction(data: &Correspondences, indices: &[usize], threshold_rad: f64) -> f64 {
    let Some((a, b)) = data.bearings() else {
        return 0.0;
    };
    if indices.is_empty() {
        return 0.0;
    }
    let Some(r) = fit_rotation(a, b, indices) else {
        return 0.0;
    };
    let ok = indices
        .iter()
        .filter(|&&i| {
            let ra = r * a[i];
            ra.cross(&b[i]).norm().atan2(ra.dot(&b[i])) < threshold_rad
        })
        .count();
    ok as f64 / indices.len() as f64
}

/// Fraction of `indices` that one homography explains within `threshold_px` (pixels; a short
/// seeded RANSAC on the subset). 0 without pixels or with fewer than 4 indices.
pub fn homography_fraction(
    data: &Correspondences,
    indices: &[usize],
    threshold_px: f64,
    seed: u64,
) -> f64 {
    if indices.len() < 4 || data.pixels().is_none() {
        return 0.0;
    }
    let sub = data.select(indices);
    let params = RansacParams {
        threshold_px,
        max_iterations: 500,
        ..Default::default()
    };
    match ransac(&Homography4, &sub, &params, seed) {
        Ok(out) if out.model.is_some() => {
            out.inliers.iter().filter(|&&x| x).count() as f64 / indices.len() as f64
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kabsch_recovers_rotation() {
        let r = Rotation3::from_euler_angles(0.2, -0.4, 0.1);
        let a: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new((i as f64).sin(), (i as f64 * 0.7).cos(), 1.0).normalize())
            .collect();
        let b: Vec<Vector3<f64>> = a.iter().map(|x| r * x).collect();
        let idx: Vec<usize> = (0..10).collect();
        let f = fit_rotation(&a, &b, &idx).unwrap();
        assert!((f.matrix() - r.matrix()).norm() < 1e-12);
        let c = Correspondences::from_bearings(a, b, 1e-3).unwrap();
        assert_eq!(rotation_fraction(&c, &idx, 1e-6), 1.0);
    }
}
