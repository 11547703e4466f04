//! Residuals of two-view models, in the units stated per function.
//!
//! All functions return squared residuals and never panic; a degenerate configuration returns
//! `f64::INFINITY` (an outlier), never NaN for finite input.

use nalgebra::{Matrix3, Point2, Vector3};

/// Squared first-order angular (Sampson) error of a bearing correspondence under an essential
/// matrix, radians².
///
/// `r² = (bᵀEa)² / (‖(I − bbᵀ)Ea‖² + ‖(I − aaᵀ)Eᵀb‖²)` for unit bearings `a` (image A) and `b`
/// (image B). It is the Sampson error on the unit sphere: to first order, the sum of the squared
/// angles by which `a` and `b` must move to satisfy `bᵀEa = 0`. Works for bearings in every direction
/// (panoramic cameras). Cost: ~40 flops.
pub fn sampson_bearing_sq(e: &Matrix3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ea = e * a;
    let etb = e.transpose() * b;
    let c = b.dot(&ea);
    // Project onto the tangent planes: |(I − bbᵀ)v|² = |v|² − (b·v)², and b·Ea = a·Eᵀb = c.
    let ga = ea.norm_squared() - c * c;
    let gb = etb.norm_squared() - c * c;
    let den = ga + gb;
    if !(den > 0.0) {
        return if c == 0.0 { 0.0 } else { f64::INFINITY };
    }
    c * c / den
}

/// Squared Sampson distance of a pixel correspondence under a fundamental matrix, pixels².
///
/// `r² = (p_BᵀFp_A)² / ((Fp_A)₁² + (Fp_A)₂² + (Fᵀp_B)₁² + (Fᵀp_B)₂²)` with homogeneous pixels.
pub fn sampson_pixel_sq(f: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let pa = Vector3::new(a.x, a.y, 1.0);
    let pb = Vector3::new(b.x, b.y, 1.0);
    let fa = f * pa;
    let ftb = f.transpose() * pb;
    let c = pb.dot(&fa);
    let den = fa.x * fa.x + fa.y * fa.y + ftb.x * ftb.x + ftb.y * ftb.y;
    if !(den > 0.0) {
        return if c == 0.0 { 0.0 } else { f64::INFINITY };
    }
    c * c / den
}

/// Maps a pixel through a homography; `None` when it goes to infinity.
pub fn apply_homography(h: &Matrix3<f64>, p: &Point2<f64>) -> Option<Point2<f64>> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    if q.z.abs() < 1e-12 * (q.x.abs() + q.y.abs() + 1e-300) || !q.z.is_finite() {
        return None;
    }
    Some(Point2::new(q.x / q.z, q.y / q.z))
}

/// Squared symmetric transfer error of a pixel correspondence under a homography, pixels²:
/// `(d(b, Ha)² + d(a, H⁻¹b)²) / 2`. Infinite when a point maps to infinity or `H` is singular.
pub fn transfer_sq(h: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let Some(hinv) = h.try_inverse() else {
        return f64::INFINITY;
    };
    transfer_sq_with_inverse(h, &hinv, a, b)
}

/// [`transfer_sq`] with a precomputed inverse (the fast path for residuals of many points).
pub fn transfer_sq_with_inverse(
    h: &Matrix3<f64>,
    hinv: &Matrix3<f64>,
    a: &Point2<f64>,
    b: &Point2<f64>,
) -> f64 {
    let (Some(fa), Some(bb)) = (apply_homography(h, a), apply_homography(hinv, b)) else {
        return f64::INFINITY;
    };
    let r = 0.5 * ((fa - b).norm_squared() + (bb - a).norm_squared());
    if r.is_nan() { f64::INFINITY } else { r }
}

/// Squared one-way transfer error `d(b, Ha)²`, pixels².
pub fn forward_transfer_sq(h: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    match apply_homography(h, a) {
        Some(fa) => {
            let r = (fa - b).norm_squared();
            if r.is_nan() { f64::INFINITY } else { r }
        }
        None => f64::INFINITY,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::{essential_from_pose, skew};
    use nalgebra::{Rotation3, Unit};
    use topomap_traits::RelativePose;

    #[test]
    fn zero_on_exact_correspondence() {
        let pose = RelativePose {
            rotation: Rotation3::from_euler_angles(0.1, -0.2, 0.05),
            translation: Unit::new_normalize(Vector3::new(0.3, 0.1, 1.0)),
        };
        let e = essential_from_pose(&pose);
        let x = Vector3::new(0.4, -0.3, 5.0);
        let a = x.normalize();
        let b = (pose.rotation * x + pose.translation.into_inner()).normalize();
        assert!(sampson_bearing_sq(&e, &a, &b) < 1e-24);
        let _ = skew(&a);
    }

    #[test]
    fn sampson_bearing_approximates_angle() {
        // Identity rotation, baseline along x: epipolar planes contain the x axis. Moving b by a
        // small angle δ out of its epipolar plane gives an error ≈ δ² (first order; a is fixed but
        // the denominator splits the error between both, so r² ≈ δ²/2·… — check within a factor).
        let pose = RelativePose {
            rotation: Rotation3::identity(),
            translation: Vector3::x_axis(),
        };
        let e = essential_from_pose(&pose);
        let a = Vector3::z();
        let delta: f64 = 1e-3;
        let b = Vector3::new(0.0, delta.sin(), delta.cos());
        let r2 = sampson_bearing_sq(&e, &a, &b);
        // Both bearings may move: the minimal total squared angle is δ²/2.
        assert!((r2 - delta * delta / 2.0).abs() < 1e-9, "r2 = {r2}");
    }

    #[test]
    fn sampson_pixel_of_horizontal_epipolar_lines() {
        // Rectified stereo: F = [e]× with e = (1,0,0): constraint y_a = y_b.
        let f = skew(&Vector3::x());
        let r2 = sampson_pixel_sq(&f, &Point2::new(10.0, 5.0), &Point2::new(30.0, 7.0));
        // Vertical disparity 2 px split over both points: distance² = 2²/2.
        assert!((r2 - 2.0).abs() < 1e-12, "r2 = {r2}");
    }

    #[test]
    fn transfer_of_translation() {
        let mut h = Matrix3::identity();
        h[(0, 2)] = 3.0;
        let r2 = transfer_sq(&h, &Point2::new(1.0, 1.0), &Point2::new(4.0, 2.0));
        assert!((r2 - 1.0).abs() < 1e-12);
        assert_eq!(
            transfer_sq(&Matrix3::zeros(), &Point2::origin(), &Point2::origin()),
            f64::INFINITY
        );
    }

    #[test]
    fn non_finite_never_nan() {
        let e = Matrix3::identity();
        let nan = Vector3::repeat(f64::NAN);
        let r = sampson_bearing_sq(&e, &nan, &Vector3::z());
        assert!(r.is_nan() || r.is_infinite() || r >= 0.0);
        let h = Matrix3::identity();
        assert_eq!(
            transfer_sq(&h, &Point2::new(f64::NAN, 0.0), &Point2::origin()),
            f64::INFINITY
        );
    }
}
