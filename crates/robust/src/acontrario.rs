//! A-contrario significance of a two-view model: the number of false alarms (NFA) of its inliers.
//!
//! A fixed inlier count or inlier ratio changes meaning with the number of features, the image size
//! and the camera: 40 inliers out of 2000 features is a certain match between two panoramas of a
//! real tour (ratio 0.02), and 12 inliers among 15 tentative matches in a 64 × 64 crop can be chance.
//! The a-contrario test of Moisan & Stival (ORSA, 2004) asks instead how often a model this good would
//! arise from unrelated images. Under the background hypothesis the tentative matches of image B
//! fall uniformly in the region their points cover, so a given model puts a point within residual `r`
//! with probability `α(r)`. For a model from a sample of `s` correspondences among `n`, whose `k`
//! best residuals are at most `r`,
//!
//! ```text
//! NFA(k) = m · (n − s) · C(n, k) · C(k, s) · α(r)^(k − s)
//! ```
//!
//! with `m` the models one sample gives: the expected number of such models among all samples and
//! all inlier counts under the background. The model is *significant* when `min_k NFA(k) < ε`
//! (`ε = 1`: fewer than one such model expected from unrelated images); [`log10_nfa`] returns that
//! minimum over the model's inliers.
//!
//! `α(r)` follows the model's codimension and the space of the residuals
//! ([`Background::from_data`]), from the bounding box of B's points (pixels) or of B's bearings in
//! azimuth and elevation (radians, around the camera's `y` axis, the vertical axis of the crate's
//! panoramas):
//!
//! | model | residual | `α(r)` |
//! |---|---|---|
//! | F, E, planar E (an epipolar curve) | distance to a line, 1-D | `2 r D / A` (`D` the region's diagonal, `A` its area) |
//! | H, rotation (a point) | transfer distance, 2-D | `π r² / A` |
//!
//! (`A` in pixels² or steradians, `D` in pixels or radians.) The region is the tentative points' own
//! extent, not the image's, so the test reads the same on a 64 × 64 crop, a 2048 × 1024 panorama
//! and a fisheye.

use topomap_traits::{Correspondences, ModelKind, Space};

/// Smallest region side used by the background (pixels, or radians / 100): keeps `α` finite when
/// every point of B lies on one row or column.
const MIN_SIDE_PX: f64 = 1.0;

/// Where the background hypothesis puts B's points: `α(r) = min(1, coefficient · r^codim)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Background {
    /// `2D/A` (codimension 1) or `π/A` (codimension 2), in the residual's units.
    pub coefficient: f64,
    /// 1 for epipolar models, 2 for homographies and rotations.
    pub codim: i32,
}

impl Background {
    /// The background of `kind` on `data` in the solver space `space` (residuals in pixels for
    /// [`Space::Pixels`], radians for [`Space::Bearings`]). `None` without the points the space needs
    /// or with fewer than two of them.
    pub fn from_data(data: &Correspondences, space: Space, kind: ModelKind) -> Option<Self> {
        let codim = match kind {
            ModelKind::Fundamental | ModelKind::Essential | ModelKind::PlanarEssential => 1,
            ModelKind::Homography | ModelKind::Rotation => 2,
        };
        let (diagonal, area) = match space {
            Space::Pixels => {
                let (_, pb) = data.pixels()?;
                if pb.len() < 2 {
                    return None;
                }
                let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
                for p in pb.iter().filter(|p| p.x.is_finite() && p.y.is_finite()) {
                    x0 = x0.min(p.x);
                    x1 = x1.max(p.x);
                    y0 = y0.min(p.y);
                    y1 = y1.max(p.y);
                }
                let w = (x1 - x0).max(MIN_SIDE_PX);
                let h = (y1 - y0).max(MIN_SIDE_PX);
                (w.hypot(h), w * h)
            }
            Space::Bearings => {
                let (_, vb) = data.bearings()?;
                if vb.len() < 2 {
                    return None;
                }
                let min_side = MIN_SIDE_PX * data.angular_resolution().unwrap_or(0.01);
                let mut az: Vec<f64> = Vec::with_capacity(vb.len());
                let (mut e0, mut e1) = (f64::MAX, f64::MIN);
                for v in vb.iter().filter(|v| v.iter().all(|c| c.is_finite())) {
                    let n = v.norm();
                    if n == 0.0 {
                        continue;
                    }
                    az.push(v.x.atan2(v.z));
                    let el = (-v.y / n).clamp(-1.0, 1.0).asin();
                    e0 = e0.min(el);
                    e1 = e1.max(el);
                }
                if az.len() < 2 {
                    return None;
                }
                let span = azimuth_span(&mut az).max(min_side);
                let (e0, e1) = if e1 - e0 < min_side {
                    let m = 0.5 * (e0 + e1);
                    (m - 0.5 * min_side, m + 0.5 * min_side)
                } else {
                    (e0, e1)
                };
                // The widest row of the band: the elevation closest to the horizon.
                let widest = if e0 <= 0.0 && e1 >= 0.0 {
                    1.0
                } else {
                    e0.cos().max(e1.cos())
                };
                let area = span * (e1.sin() - e0.sin());
                let diagonal = (span * widest)
                    .hypot(e1 - e0)
                    .min(2.0 * std::f64::consts::PI);
                (diagonal, area.max(min_side * min_side))
            }
        };
        let coefficient = if codim == 1 {
            2.0 * diagonal / area
        } else {
            std::f64::consts::PI / area
        };
        Some(Background { coefficient, codim })
    }

    /// `log10 α(r)` (at most 0), for a residual `r ≥ 0` in the background's units.
    pub fn log10_alpha(&self, r: f64) -> f64 {
        (self.coefficient.log10() + f64::from(self.codim) * r.max(1e-300).log10()).min(0.0)
    }
}

/// The smallest arc (radians) that covers every azimuth of `az` (sorted in place).
fn azimuth_span(az: &mut [f64]) -> f64 {
    az.sort_by(f64::total_cmp);
    let n = az.len();
    let mut largest_gap = az[0] + 2.0 * std::f64::consts::PI - az[n - 1];
    for w in az.windows(2) {
        largest_gap = largest_gap.max(w[1] - w[0]);
    }
    2.0 * std::f64::consts::PI - largest_gap
}

/// `log10 n!` for `n = 0..=max`.
fn log10_factorials(max: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(max + 1);
    let mut acc = 0.0;
    out.push(0.0);
    for i in 1..=max {
        acc += (i as f64).log10();
        out.push(acc);
    }
    out
}

/// `min_k log10 NFA(k)` of a model (see the module docs), over `k` from `sample_size + 1` to the
/// number of `inlier_residuals` (the residuals of the model's inliers, in the background's units,
/// any order); `n` is the number of tentative correspondences, `models_per_sample` the solver's
/// `MAX_MODELS`. `f64::INFINITY` when there are no more inliers than the sample size (no test can
/// be made).
pub fn log10_nfa(
    inlier_residuals: &[f64],
    n: usize,
    sample_size: usize,
    models_per_sample: usize,
    background: &Background,
) -> f64 {
    let mut r: Vec<f64> = inlier_residuals
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    if r.len() <= sample_size || n <= sample_size {
        return f64::INFINITY;
    }
    r.sort_by(f64::total_cmp);
    let lf = log10_factorials(n);
    let choose = |a: usize, b: usize| lf[a] - lf[b] - lf[a - b];
    let tests = ((models_per_sample.max(1) * (n - sample_size)) as f64).log10();
    let mut best = f64::INFINITY;
    for k in sample_size + 1..=r.len().min(n) {
        let v = tests
            + choose(n, k)
            + choose(k, sample_size)
            + (k - sample_size) as f64 * background.log10_alpha(r[k - 1]);
        best = best.min(v);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point2, Vector3};

    fn pixel_data(w: f64, h: f64, n: usize) -> Correspondences {
        // Two opposite corners, the rest inside.
        let mut p = vec![Point2::new(0.0, 0.0), Point2::new(w, h)];
        p.extend((2..n).map(|i| {
            Point2::new(
                (i * 37 % 101) as f64 / 101.0 * w,
                (i * 61 % 97) as f64 / 97.0 * h,
            )
        }));
        Correspondences::from_pixels(p.clone(), p).unwrap()
    }

    #[test]
    fn background_of_pixels_is_two_d_over_a_and_pi_over_a() {
        let d = pixel_data(400.0, 300.0, 50);
        let e = Background::from_data(&d, Space::Pixels, ModelKind::Fundamental).unwrap();
        assert_eq!(e.codim, 1);
        assert!(
            (e.coefficient - 2.0 * 500.0 / 120000.0).abs() < 1e-9,
            "{e:?}"
        );
        let h = Background::from_data(&d, Space::Pixels, ModelKind::Homography).unwrap();
        assert_eq!(h.codim, 2);
        assert!((h.coefficient - std::f64::consts::PI / 120000.0).abs() < 1e-12);
        // α grows with r and never exceeds 1.
        assert!(e.log10_alpha(1.0) < e.log10_alpha(2.0));
        assert_eq!(e.log10_alpha(1e6), 0.0);
    }

    #[test]
    fn background_of_a_full_panorama_covers_the_band() {
        // Bearings all around the vertical axis, elevations ±0.5 rad.
        let b: Vec<Vector3<f64>> = (0..360)
            .map(|i| {
                let az = i as f64 / 360.0 * std::f64::consts::TAU;
                let el = ((i * 7 % 11) as f64 / 10.0 - 0.5) * 1.0;
                Vector3::new(az.sin() * el.cos(), -el.sin(), az.cos() * el.cos())
            })
            .collect();
        let d = Correspondences::from_bearings(b.clone(), b, 1e-3).unwrap();
        let e = Background::from_data(&d, Space::Bearings, ModelKind::Essential).unwrap();
        let area = (std::f64::consts::TAU - std::f64::consts::TAU / 360.0) * 2.0 * 0.5f64.sin();
        let expected = 2.0 * std::f64::consts::TAU / area;
        assert!((e.coefficient - expected).abs() / expected < 0.01, "{e:?}");
    }

    #[test]
    fn azimuth_span_wraps_around() {
        let mut a = vec![3.0, -3.0, 3.1];
        assert!((azimuth_span(&mut a) - (2.0 * std::f64::consts::PI - 6.0)).abs() < 1e-9);
        let mut b = vec![-0.5, 0.5, 0.0];
        assert!((azimuth_span(&mut b) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn many_tight_inliers_are_significant_and_few_loose_ones_are_not() {
        let bg = Background {
            coefficient: 2.0 * 500.0 / 120000.0,
            codim: 1,
        };
        // 60 inliers within 0.5 px among 300 matches: certain.
        let tight = vec![0.5; 60];
        assert!(log10_nfa(&tight, 300, 5, 10, &bg) < -20.0);
        // 12 inliers at 1.5 px among 2000 matches: what chance gives.
        let loose = vec![1.5; 12];
        assert!(log10_nfa(&loose, 2000, 5, 10, &bg) > 0.0);
        // No more inliers than the sample: no test.
        assert_eq!(log10_nfa(&[0.1; 5], 100, 5, 10, &bg), f64::INFINITY);
    }

    #[test]
    fn nfa_falls_with_inliers_and_rises_with_matches() {
        let bg = Background {
            coefficient: 0.01,
            codim: 1,
        };
        let a = log10_nfa(&[1.0; 20], 200, 5, 10, &bg);
        let b = log10_nfa(&[1.0; 30], 200, 5, 10, &bg);
        let c = log10_nfa(&[1.0; 20], 2000, 5, 10, &bg);
        assert!(b < a && a < c, "{a} {b} {c}");
    }
}
