//! How a model's support is spread over the scene: its largest planar structure, and whether the
//! support stays significant without it.
//!
//! A single planar structure can be matched between two places that share nothing else: one
//! poster hung in two rooms, a ceiling of identical tiles, a brick wall, a row of identical
//! windows. Its matches are right as descriptors and consistent as geometry (a homography, which an
//! epipolar model of either place absorbs), so neither the ratio test nor an a-contrario count of
//! the inliers tells them from a true link. What tells them apart is the rest of the scene: between
//! views of one place, structures off that plane agree with the same motion; between look-alikes,
//! only chance does. [`largest_plane`] finds the structure (a homography on bearings, which holds for
//! any central camera, pinhole or panoramic), and [`log10_nfa_off_plane`] asks whether the inliers
//! off it are still significant a contrario ([`crate::acontrario`]). A pure rotation explains every
//! point by one homography, near or far; its largest structure is the densest cap of
//! [`STRUCTURE_CAP_RAD`] ([`largest_cap`]): one poster seen from two places is a rotation within
//! it, one place seen turning around is not.

use nalgebra::{Matrix3, SMatrix, SymmetricEigen, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Correspondences, MinimalSolver, ModelKind, Space, TwoViewModel};

use crate::acontrario::{Background, log10_nfa};
use crate::degeneracy::{DEGENERACY_MAX_POINTS, evenly_spaced};
use crate::ransac::draw_sample;

/// Hypotheses drawn by [`largest_plane`]. A plane holding a quarter of the inliers is sampled
/// all-in with probability 0.0039 per draw; 300 draws find it with probability 0.69, one holding
/// 40 % with probability 0.9995. A plane found late is one that does not dominate the support,
/// which is the case where missing it matters least.
pub const STRUCTURE_ITERATIONS: usize = 300;

/// The homography `b ∝ H a` between bearings (a plane not through either centre), as a 4-point
/// kernel: the direct linear transform on `b × (H a) = 0` (three rows per correspondence), residual
/// the squared sine of the angle between `H a` and `b` (≈ the squared angle, radians², either
/// sign of `H a`: DLT's sign is arbitrary).
#[derive(Debug, Clone, Copy, Default)]
pub struct BearingHomography;

/// `H` from bearings `a[i] → b[i]` over `indices` by DLT; `None` with fewer than 4 indices or a
/// non-finite system.
pub fn bearing_homography_dlt(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
) -> Option<Matrix3<f64>> {
    if indices.len() < 4 {
        return None;
    }
    // Normal equations AᵀA of the 3k × 9 system; its eigenvector of the smallest eigenvalue.
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for &i in indices {
        let (x, y) = (a.get(i)?, b.get(i)?);
        let rows: [[f64; 9]; 3] = [
            [
                0.0,
                0.0,
                0.0,
                -y.z * x.x,
                -y.z * x.y,
                -y.z * x.z,
                y.y * x.x,
                y.y * x.y,
                y.y * x.z,
            ],
            [
                y.z * x.x,
                y.z * x.y,
                y.z * x.z,
                0.0,
                0.0,
                0.0,
                -y.x * x.x,
                -y.x * x.y,
                -y.x * x.z,
            ],
            [
                -y.y * x.x,
                -y.y * x.y,
                -y.y * x.z,
                y.x * x.x,
                y.x * x.y,
                y.x * x.z,
                0.0,
                0.0,
                0.0,
            ],
        ];
        for r in &rows {
            for p in 0..9 {
                if r[p] == 0.0 {
                    continue;
                }
                for q in 0..9 {
                    ata[(p, q)] += r[p] * r[q];
                }
            }
        }
    }
    if !ata.iter().all(|v| v.is_finite()) {
        return None;
    }
    let eig = SymmetricEigen::new(ata);
    let (mut best, mut arg) = (f64::INFINITY, 0);
    for (j, &l) in eig.eigenvalues.iter().enumerate() {
        if l < best {
            best = l;
            arg = j;
        }
    }
    let h = eig.eigenvectors.column(arg);
    let m = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    (m.iter().all(|v| v.is_finite()) && m.norm() > 0.0).then_some(m)
}

impl MinimalSolver for BearingHomography {
    type Model = Matrix3<f64>;
    const SAMPLE_SIZE: usize = 4;
    const MAX_MODELS: usize = 1;

    fn space(&self) -> Space {
        Space::Bearings
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<Matrix3<f64>>) {
        if let Some(h) = data
            .bearings()
            .and_then(|(a, b)| bearing_homography_dlt(a, b, sample))
        {
            out.push(h);
        }
    }

    fn residual(&self, model: &Matrix3<f64>, data: &Correspondences, i: usize) -> f64 {
        let Some((a, b)) = data.bearing_pair(i) else {
            return f64::INFINITY;
        };
        let h = model * a;
        let n2 = h.norm_squared() * b.norm_squared();
        let s2 = h.cross(b).norm_squared() / n2;
        if s2.is_finite() { s2 } else { f64::INFINITY }
    }

    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        _weights: Option<&[f64]>,
        _start: &Matrix3<f64>,
        out: &mut Vec<Matrix3<f64>>,
    ) {
        self.solve(data, indices, out);
    }

    fn to_two_view(
        &self,
        model: &Matrix3<f64>,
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

/// The largest planar structure among `indices`: the indices that one homography on bearings
/// ([`BearingHomography`]) maps within `threshold_rad`, by a seeded RANSAC of
/// [`STRUCTURE_ITERATIONS`] draws that keeps the largest consensus (counted on an evenly spaced
/// subset of at most [`DEGENERACY_MAX_POINTS`]), refitted on all of it and recounted.
/// Empty without bearings or with fewer than 4 indices.
///
/// Complexity: O(STRUCTURE_ITERATIONS · |indices|).
pub fn largest_plane(
    data: &Correspondences,
    indices: &[usize],
    threshold_rad: f64,
    seed: u64,
) -> Vec<usize> {
    let k = BearingHomography::SAMPLE_SIZE;
    if indices.len() < k || data.bearings().is_none() || !(threshold_rad > 0.0) {
        return Vec::new();
    }
    let t2 = threshold_rad * threshold_rad;
    let solver = BearingHomography;
    let count_in = |h: &Matrix3<f64>, of: &[usize]| {
        of.iter()
            .filter(|&&i| solver.residual(h, data, i) < t2)
            .count()
    };
    let count = |h: &Matrix3<f64>| count_in(h, indices);
    // Hypotheses are scored on an evenly spaced subset of a few hundred, the winner on all.
    let subset = evenly_spaced(indices, DEGENERACY_MAX_POINTS);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pool = subset.to_vec();
    let mut sample = vec![0usize; k];
    let mut models = Vec::with_capacity(1);
    let mut best: Option<(usize, Matrix3<f64>)> = None;
    for _ in 0..STRUCTURE_ITERATIONS {
        draw_sample(&mut rng, &mut pool, &mut sample);
        models.clear();
        solver.solve(data, &sample, &mut models);
        for h in &models {
            let c = count_in(h, &subset);
            if best.as_ref().is_none_or(|(b, _)| c > *b) {
                best = Some((c, *h));
            }
        }
        if best.as_ref().is_some_and(|(b, _)| *b == subset.len()) {
            break;
        }
    }
    let Some((_, mut h)) = best else {
        return Vec::new();
    };
    // Refit on the consensus (a minimal sample carries its points' noise) while it grows.
    for _ in 0..3 {
        let inside: Vec<usize> = indices
            .iter()
            .copied()
            .filter(|&i| solver.residual(&h, data, i) < t2)
            .collect();
        models.clear();
        solver.refit(data, &inside, None, &h, &mut models);
        match models.first() {
            Some(g) if count(g) > inside.len() => h = *g,
            _ => return inside,
        }
    }
    indices
        .iter()
        .copied()
        .filter(|&i| solver.residual(&h, data, i) < t2)
        .collect()
}

/// Angular radius of the cap [`largest_cap`] takes for a pure rotation's largest structure: a
/// poster of 0.9 m subtends it from 1.1 m, so one object seen from elsewhere fits in it; the
/// support of one place seen turning around spreads far beyond.
pub const STRUCTURE_CAP_RAD: f64 = std::f64::consts::PI / 8.0;

/// The largest structure of a pure rotation's support, whose points one homography (the
/// rotation) explains whatever their depth: the most inliers among `indices` whose bearings in A
/// lie within `radius_rad` of one of them. Empty without bearings.
///
/// Complexity: O(m · |indices|), the centres an evenly spaced subset of `m ≤`
/// [`DEGENERACY_MAX_POINTS`] of them.
pub fn largest_cap(data: &Correspondences, indices: &[usize], radius_rad: f64) -> Vec<usize> {
    let Some((a, _)) = data.bearings() else {
        return Vec::new();
    };
    let unit = |i: usize| a.get(i).and_then(|v| v.try_normalize(0.0));
    let cos_r = radius_rad.cos();
    let centres = evenly_spaced(indices, DEGENERACY_MAX_POINTS);
    let inside = |c: &Vector3<f64>| -> Vec<usize> {
        indices
            .iter()
            .copied()
            .filter(|&i| unit(i).is_some_and(|v| v.dot(c) >= cos_r))
            .collect()
    };
    let mut best: Vec<usize> = Vec::new();
    for &c in centres.iter() {
        let Some(cv) = unit(c) else { continue };
        let cap = inside(&cv);
        if cap.len() > best.len() {
            best = cap;
        }
    }
    best
}

/// Correspondences that repeat an observation of an earlier one: the same bearing in image `a`
/// or in image `b`, bit for bit (ascending indices; empty without bearings). SIFT gives a
/// keypoint one descriptor per dominant orientation, so one observation can be two or three
/// tentative matches; the chance model of the structure test takes matches as independent, so
/// the test counts each observation once.
///
/// Complexity O(n log n).
pub fn repeated_observations(data: &Correspondences) -> Vec<usize> {
    let Some((a, b)) = data.bearings() else {
        return Vec::new();
    };
    let key = |v: &Vector3<f64>| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
    let mut seen_a = std::collections::HashSet::with_capacity(a.len());
    let mut seen_b = std::collections::HashSet::with_capacity(b.len());
    let mut out = Vec::new();
    for (i, (va, vb)) in a.iter().zip(b.iter()).enumerate() {
        let new_a = seen_a.insert(key(va));
        let new_b = seen_b.insert(key(vb));
        if !(new_a && new_b) {
            out.push(i);
        }
    }
    out
}

/// `log10 NFA` ([`crate::acontrario::log10_nfa`]) of a model's inliers that lie off its largest
/// planar structure `plane` (distinct indices into the correspondences): the significance the
/// support keeps when that structure is taken away. `background` is the model's
/// ([`Background::from_data`]), `residuals` its residuals in the solver's units (not squared;
/// radians on bearings), `inliers` its mask (one entry per correspondence), `sample_size` /
/// `models_per_sample` the solver's. The tentative matches of the test are the correspondences
/// off the plane; with an empty `plane` this is the model's own significance.
pub fn log10_nfa_off_plane(
    background: &Background,
    residuals: &[f64],
    inliers: &[bool],
    plane: &[usize],
    sample_size: usize,
    models_per_sample: usize,
) -> f64 {
    let mut keep = vec![true; inliers.len()];
    for &i in plane {
        if let Some(x) = keep.get_mut(i) {
            *x = false;
        }
    }
    let off: Vec<f64> = residuals
        .iter()
        .zip(inliers)
        .zip(&keep)
        .filter(|((_, inl), k)| **inl && **k)
        .map(|((r, _), _)| *r)
        .collect();
    let n = keep.iter().filter(|&&k| k).count();
    log10_nfa(&off, n, sample_size, models_per_sample, background)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// Bearings of points on the plane z = 4 and off it (a box), seen from two centres.
    fn scene(on: usize, off: usize) -> Correspondences {
        let r = Rotation3::from_euler_angles(0.02, 0.3, -0.01);
        let t = Vector3::new(0.8, 0.1, 0.3);
        let mut a = Vec::new();
        let mut b = Vec::new();
        for i in 0..on + off {
            let (u, v) = (
                (i as f64 * 0.731).sin() * 2.0,
                (i as f64 * 1.37).cos() * 1.5,
            );
            let x = if i < on {
                Vector3::new(u, v, 4.0)
            } else {
                Vector3::new(u, v, 2.0 + (i as f64 * 0.53).sin().abs() * 5.0)
            };
            a.push(x.normalize());
            b.push((r * x + t).normalize());
        }
        Correspondences::from_bearings(a, b, 1.0 / 500.0).unwrap()
    }

    #[test]
    fn finds_the_plane_and_only_it() {
        let data = scene(30, 20);
        let all: Vec<usize> = (0..50).collect();
        let plane = largest_plane(&data, &all, 1e-4, 7);
        assert_eq!(plane, (0..30).collect::<Vec<_>>());
    }

    #[test]
    fn a_whole_plane_is_one_structure() {
        let data = scene(40, 0);
        let all: Vec<usize> = (0..40).collect();
        assert_eq!(largest_plane(&data, &all, 1e-4, 1).len(), 40);
        assert!(largest_plane(&data, &all[..3], 1e-4, 1).is_empty());
    }

    #[test]
    fn off_plane_significance_drops_with_the_structure() {
        let data = scene(40, 12);
        let inliers = vec![true; 52];
        let residuals = vec![1e-4; 52];
        let all: Vec<usize> = (0..52).collect();
        let plane = largest_plane(&data, &all, 1e-4, 3);
        assert_eq!(plane.len(), 40);
        let background =
            Background::from_data(&data, Space::Bearings, ModelKind::Essential).unwrap();
        let sig = |p: &[usize]| log10_nfa_off_plane(&background, &residuals, &inliers, p, 5, 10);
        let (with, without) = (sig(&[]), sig(&plane));
        assert!(without > with, "{without} vs {with}");
        assert!(
            without < 0.0,
            "12 off-plane points at 1e-4 rad stay significant: {without}"
        );
        let only_plane = {
            let mut m = vec![false; 52];
            m[..40].fill(true);
            log10_nfa_off_plane(&background, &residuals, &m, &plane, 5, 10)
        };
        assert_eq!(only_plane, f64::INFINITY);
    }

    #[test]
    fn the_largest_cap_holds_one_object_not_a_room() {
        // 20 bearings within 10° of +z, 20 spread around the horizon.
        let mut a = Vec::new();
        for i in 0..20 {
            let t = i as f64 * 0.3;
            a.push(Vector3::new(0.15 * t.cos(), 0.1 * t.sin(), 1.0).normalize());
        }
        for i in 0..20 {
            let t = i as f64 * std::f64::consts::TAU / 20.0 + 0.1;
            a.push(Vector3::new(t.sin(), 0.0, t.cos()));
        }
        let data = Correspondences::from_bearings(a.clone(), a, 1e-3).unwrap();
        let all: Vec<usize> = (0..40).collect();
        let cap = largest_cap(&data, &all, STRUCTURE_CAP_RAD);
        // The object and the two or three horizon bearings near +z.
        assert!((20..=23).contains(&cap.len()), "{}", cap.len());
        assert!((0..20).all(|i| cap.contains(&i)));
        let horizon: Vec<usize> = (20..40).collect();
        assert!(largest_cap(&data, &horizon, STRUCTURE_CAP_RAD).len() <= 3);
    }
}
