//! The self-similar descriptor filter of the pruning paper: a descriptor that has many *other*
//! descriptors of the same image close to it (repetitive texture: windows, tiles, foliage) is
//! ambiguous for matching and is discarded before the image enters the map.
//!
//! # Rule
//!
//! Descriptor `i` is *self-similar* when at least [`min_neighbors`](SelfSimilarFilter::min_neighbors)
//! (default 6) descriptors `j ≠ i` of the same set satisfy
//!
//! ```text
//! ‖d_i − d_j‖² ≤ ⌊(radius_fraction · dynamic_range)²⌋        (computed in f64)
//! ```
//!
//! i.e. they lie within (inclusive, `≤`) `radius_fraction` (default 10 %) of the descriptor dynamic
//! range, Euclidean. Because `‖d_i − d_j‖²` is an integer for byte descriptors, the inclusive test
//! on squared distances is exactly `‖d_i − d_j‖ ≤ radius_fraction · dynamic_range`. Identical
//! descriptors at different indices count as neighbours (distance 0).
//!
//! # Dynamic range
//!
//! The *dynamic range* is the largest distance two descriptors can have. SIFT quantized as OpenCV
//! does it (unit vector × 512, saturated to `u8`, so every component is non-negative and the norm is
//! ≤ 512) has a largest distance of `512·√2 ≈ 724.1`, reached by two orthogonal descriptors
//! ([`SIFT_DYNAMIC_RANGE`]); the default radius is thus `72.4`. Another quantization (e.g. the raw
//! byte range `255·√128`) is a parameter away.
//!
//! # Complexity
//!
//! Exact: every pair is compared, `O(n²·128)` integer operations in the worst case, parallel over
//! rows with rayon. Each row stops as soon as it has found `min_neighbors` neighbours. Before the
//! full 128-byte distance a 16-dimensional lower bound (sums over the 16 groups of 8 consecutive
//! components; by Cauchy–Schwarz `Σ_k (S_k(a) − S_k(b))² ≤ 8·‖a − b‖²`) rejects most far pairs at
//! an eighth of the cost; it never changes the result. Memory `O(n)`. The result is a pure function
//! of the input (independent of the thread count).
//!
//! Measured (release, one thread, OpenCV 5 SIFT descriptors of `oxford_affine_boat/img1.pgm`,
//! median of 11 runs on a shared 2-core Sapphire-Rapids machine): 2000 descriptors ≈ 8 ms,
//! 5000 ≈ 47 ms; without the lower bound ≈ 34 ms and ≈ 220–250 ms. On real SIFT the bound lets
//! ≈ 3 % of the pairs through to the full distance; the worst case (every pair passes the bound and
//! no row exits early) is about the unbounded time plus the bound's, ≈ 0.3 s for 5000.

use rayon::prelude::*;
use topomap_traits::{Error, FeatureSet, Result, Sift};

/// Largest Euclidean distance between two SIFT descriptors quantized like OpenCV (unit vector × 512,
/// saturated to `u8`): `512·√2`.
pub const SIFT_DYNAMIC_RANGE: f32 = 512.0 * std::f32::consts::SQRT_2;

/// Parameters of the self-similar filter (see the [module docs](self) for the rule).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfSimilarFilter {
    /// A descriptor with at least this many other descriptors within the radius is discarded.
    /// Default 6 (the paper's "6 or more").
    pub min_neighbors: usize,
    /// Radius as a fraction of [`dynamic_range`](Self::dynamic_range). Default 0.10.
    pub radius_fraction: f32,
    /// Largest possible distance between two descriptors. Default [`SIFT_DYNAMIC_RANGE`] (`512·√2`).
    pub dynamic_range: f32,
}

impl Default for SelfSimilarFilter {
    /// `min_neighbors = 6`, `radius_fraction = 0.10`, `dynamic_range = 512·√2` (radius ≈ 72.4).
    fn default() -> Self {
        SelfSimilarFilter {
            min_neighbors: 6,
            radius_fraction: 0.10,
            dynamic_range: SIFT_DYNAMIC_RANGE,
        }
    }
}

/// Number of 8-component groups in the lower-bound projection.
const GROUPS: usize = 16;

/// Sums of the 16 groups of 8 consecutive components (each ≤ 2040, so differences fit in `i16`).
fn group_sums(d: &Sift) -> [i16; GROUPS] {
    let mut s = [0i16; GROUPS];
    for (slot, chunk) in s.iter_mut().zip(d.0.chunks_exact(128 / GROUPS)) {
        *slot = chunk.iter().map(|&v| v as i16).sum();
    }
    s
}

/// Squared distance of the group sums; `≤ 8·‖a − b‖²` (Cauchy–Schwarz). At most 16·2040² < 2³¹.
#[inline]
fn group_dist_sq(a: &[i16; GROUPS], b: &[i16; GROUPS]) -> u32 {
    let mut acc = [0i32; 8];
    for (ca, cb) in a.chunks_exact(8).zip(b.chunks_exact(8)) {
        for k in 0..8 {
            let d = (ca[k] - cb[k]) as i32;
            acc[k] += d * d;
        }
    }
    acc.iter().sum::<i32>() as u32
}

/// Exact squared Euclidean distance of two byte descriptors (at most 128·255² < 2³¹).
///
/// Written in 16-byte chunks with eight `i32` lanes because that is the shape LLVM turns into
/// SSE2 widening multiply-adds (`pmaddwd`) on the baseline x86-64 target: about 9 ns per pair here,
/// against about 35 ns for the plain one-accumulator loop (which it does not vectorize well).
#[inline]
fn dist_sq(a: &[u8; 128], b: &[u8; 128]) -> u32 {
    let mut acc = [0i32; 8];
    for (ca, cb) in a.chunks_exact(16).zip(b.chunks_exact(16)) {
        for k in 0..16 {
            let d = (ca[k] as i16 - cb[k] as i16) as i32;
            acc[k % 8] += d * d;
        }
    }
    acc.iter().sum::<i32>() as u32
}

impl SelfSimilarFilter {
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)):
    /// `min_neighbors == 0` (would discard everything), `radius_fraction` not finite or negative,
    /// `dynamic_range` not finite or not positive.
    pub fn check(&self) -> Result<()> {
        if self.min_neighbors == 0 {
            return Err(Error::invalid(
                "self-similar filter: min_neighbors must be at least 1 (0 would discard every descriptor)",
            ));
        }
        if !(self.radius_fraction.is_finite() && self.radius_fraction >= 0.0) {
            return Err(Error::invalid(format!(
                "self-similar filter: radius_fraction must be finite and ≥ 0, got {}",
                self.radius_fraction
            )));
        }
        if !(self.dynamic_range.is_finite() && self.dynamic_range > 0.0) {
            return Err(Error::invalid(format!(
                "self-similar filter: dynamic_range must be finite and > 0, got {}",
                self.dynamic_range
            )));
        }
        Ok(())
    }

    /// The radius `radius_fraction · dynamic_range` (distance, not squared).
    pub fn radius(&self) -> f64 {
        self.radius_fraction as f64 * self.dynamic_range as f64
    }

    /// The inclusive integer threshold on squared distances, `⌊radius²⌋` (computed in f64, capped
    /// at `u32::MAX`). Two descriptors are neighbours when `‖a − b‖² ≤` this value.
    pub fn radius_sq_threshold(&self) -> u32 {
        let r = self.radius();
        let r2 = (r * r).floor();
        if r2.is_nan() || r2 < 0.0 {
            0
        } else if r2 >= u32::MAX as f64 {
            u32::MAX
        } else {
            r2 as u32
        }
    }

    /// For every descriptor, whether it is self-similar (`true` = discard), in input order.
    ///
    /// Errors: invalid parameters (see [`check`](Self::check)). An empty slice gives an empty mask.
    /// Complexity `O(n²·128)` worst case, parallel over rows, early exit per row (module docs).
    ///
    /// ```
    /// use topomap_features::self_similar::SelfSimilarFilter;
    /// use topomap_traits::Sift;
    /// let mut ds = vec![Sift([10; 128]); 7]; // 7 identical: each has 6 others at distance 0
    /// ds.push(Sift([200; 128]));             // far from all of them
    /// let mask = SelfSimilarFilter::default().self_similar_mask(&ds).unwrap();
    /// assert_eq!(mask, [true, true, true, true, true, true, true, false]);
    /// ```
    pub fn self_similar_mask(&self, descriptors: &[Sift]) -> Result<Vec<bool>> {
        self.check()?;
        let thr = self.radius_sq_threshold();
        // Lower bound: group ≤ 8·d², so group > 8·thr implies d² > thr.
        let group_thr = 8u64 * thr as u64;
        let need = self.min_neighbors;
        if descriptors.len() <= need {
            // Fewer than `need` others exist: nothing can be self-similar.
            return Ok(vec![false; descriptors.len()]);
        }
        let sums: Vec<[i16; GROUPS]> = descriptors.iter().map(group_sums).collect();
        let mask = descriptors
            .par_iter()
            .zip(sums.par_iter())
            .enumerate()
            .with_min_len(16)
            .map(|(i, (di, si))| {
                let mut count = 0usize;
                for (j, (dj, sj)) in descriptors.iter().zip(sums.iter()).enumerate() {
                    if j == i || group_dist_sq(si, sj) as u64 > group_thr {
                        continue;
                    }
                    if dist_sq(&di.0, &dj.0) <= thr {
                        count += 1;
                        if count >= need {
                            return true;
                        }
                    }
                }
                false
            })
            .collect();
        Ok(mask)
    }

    /// Indices of the descriptors that are kept (not self-similar), ascending.
    ///
    /// Errors and complexity as [`self_similar_mask`](Self::self_similar_mask).
    pub fn filter_indices(&self, descriptors: &[Sift]) -> Result<Vec<usize>> {
        let mask = self.self_similar_mask(descriptors)?;
        Ok(mask
            .iter()
            .enumerate()
            .filter_map(|(i, &discard)| (!discard).then_some(i))
            .collect())
    }

    /// The features of `set` whose descriptors are not self-similar, in their original order.
    ///
    /// Errors and complexity as [`self_similar_mask`](Self::self_similar_mask).
    pub fn filter(&self, set: &FeatureSet<Sift>) -> Result<FeatureSet<Sift>> {
        let mask = self.self_similar_mask(set.descriptors())?;
        let mut kps = Vec::new();
        let mut ds = Vec::new();
        for ((kp, d), &discard) in set
            .keypoints()
            .iter()
            .zip(set.descriptors().iter())
            .zip(mask.iter())
        {
            if !discard {
                kps.push(*kp);
                ds.push(*d);
            }
        }
        FeatureSet::new(kps, ds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use topomap_traits::{Descriptor, ErrorKind, HasErrorKind, Keypoint};

    /// Naive scalar oracle: counts all neighbours with f64 distances.
    fn oracle(f: &SelfSimilarFilter, ds: &[Sift]) -> Vec<bool> {
        let r = f.radius_fraction as f64 * f.dynamic_range as f64;
        let r2 = (r * r).floor();
        (0..ds.len())
            .map(|i| {
                let n = (0..ds.len())
                    .filter(|&j| {
                        j != i && {
                            let d2: f64 = ds[i]
                                .0
                                .iter()
                                .zip(ds[j].0.iter())
                                .map(|(&a, &b)| (a as f64 - b as f64).powi(2))
                                .sum();
                            d2 <= r2
                        }
                    })
                    .count();
                n >= f.min_neighbors
            })
            .collect()
    }

    fn random_desc(rng: &mut ChaCha8Rng) -> Sift {
        let mut d = [0u8; 128];
        for v in d.iter_mut() {
            *v = rng.random_range(0..=110);
        }
        Sift(d)
    }

    /// A copy of `d` moved by exactly `dist_sq` (spread over components, staying in range).
    fn at_distance_sq(d: &Sift, mut dist_sq: u32, rng: &mut ChaCha8Rng) -> Sift {
        let mut out = *d;
        let mut k = rng.random_range(0..128usize);
        while dist_sq > 0 {
            let step = ((dist_sq as f64).sqrt() as u32).clamp(1, 15);
            let up = out.0[k] as u32 + step <= 255;
            out.0[k] = if up {
                out.0[k] + step as u8
            } else {
                out.0[k] - step as u8
            };
            dist_sq -= step * step;
            k = (k + 1) % 128; // each component touched at most once for these sizes
        }
        out
    }

    #[test]
    fn default_radius_is_ten_percent_of_512_sqrt2() {
        let f = SelfSimilarFilter::default();
        assert!((f.radius() - 72.408).abs() < 1e-3);
        assert_eq!(f.radius_sq_threshold(), 5242); // ⌊72.4077²⌋ = ⌊5242.88⌋
    }

    #[test]
    fn planted_clusters_are_removed_and_isolated_kept() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ds = Vec::new();
        let mut planted = Vec::new();
        for _ in 0..4 {
            let c = random_desc(&mut rng);
            for _ in 0..7 {
                let mut d = c;
                for v in d.0.iter_mut().take(10) {
                    *v = v.saturating_add(rng.random_range(0..3));
                }
                planted.push(ds.len());
                ds.push(d);
            }
            for _ in 0..20 {
                ds.push(random_desc(&mut rng)); // random ones are ~700 apart
            }
        }
        let mask = SelfSimilarFilter::default().self_similar_mask(&ds).unwrap();
        for (i, &m) in mask.iter().enumerate() {
            assert_eq!(m, planted.contains(&i), "descriptor {i}");
        }
        assert_eq!(mask, oracle(&SelfSimilarFilter::default(), &ds));
    }

    #[test]
    fn five_neighbours_kept_six_removed() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let f = SelfSimilarFilter::default();
        let thr = f.radius_sq_threshold();
        for others in [5usize, 6] {
            let centre = random_desc(&mut rng);
            let mut ds = vec![centre];
            for _ in 0..others {
                // Neighbours of the centre but far (> radius) from each other: distinct components.
                let mut d = centre;
                let k = ds.len() * 2;
                d.0[k] = d.0[k].wrapping_add(60);
                d.0[k + 1] = d.0[k + 1].wrapping_add(20);
                assert!(d.distance_sq(&centre) as u32 <= thr);
                ds.push(d);
            }
            for a in 1..ds.len() {
                for b in 1..a {
                    assert!(ds[a].distance_sq(&ds[b]) as u32 > thr);
                }
            }
            let mask = f.self_similar_mask(&ds).unwrap();
            assert_eq!(mask[0], others >= 6, "{others} neighbours");
            assert!(mask[1..].iter().all(|&m| !m));
        }
    }

    #[test]
    fn threshold_is_inclusive_on_distance() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let f = SelfSimilarFilter {
            min_neighbors: 1,
            ..SelfSimilarFilter::default()
        };
        let thr = f.radius_sq_threshold();
        let a = random_desc(&mut rng);
        let exactly = at_distance_sq(&a, thr, &mut rng);
        assert_eq!(a.distance_sq(&exactly) as u32, thr);
        assert_eq!(f.self_similar_mask(&[a, exactly]).unwrap(), [true, true]);
        let beyond = at_distance_sq(&a, thr + 1, &mut rng);
        assert_eq!(a.distance_sq(&beyond) as u32, thr + 1);
        assert_eq!(f.self_similar_mask(&[a, beyond]).unwrap(), [false, false]);
        // Integer radius: distance exactly equal to the radius counts.
        let g = SelfSimilarFilter {
            min_neighbors: 1,
            radius_fraction: 0.5,
            dynamic_range: 20.0,
        };
        let mut b = a;
        b.0[0] = if a.0[0] >= 10 {
            a.0[0] - 10
        } else {
            a.0[0] + 10
        };
        assert_eq!(g.self_similar_mask(&[a, b]).unwrap(), [true, true]);
        b.0[1] = if a.0[1] >= 1 { a.0[1] - 1 } else { a.0[1] + 1 };
        assert_eq!(g.self_similar_mask(&[a, b]).unwrap(), [false, false]);
    }

    #[test]
    fn filter_keeps_order_and_keypoints() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let c = random_desc(&mut rng);
        let mut ds = Vec::new();
        let mut kps = Vec::new();
        for i in 0..30 {
            ds.push(if i % 4 == 0 { c } else { random_desc(&mut rng) });
            kps.push(Keypoint {
                x: i as f32,
                y: 0.0,
                scale: 1.0,
                orientation: 0.0,
                response: 0.0,
                octave: 0,
            });
        }
        let set = FeatureSet::new(kps, ds).unwrap();
        let f = SelfSimilarFilter::default();
        let out = f.filter(&set).unwrap();
        let idx = f.filter_indices(set.descriptors()).unwrap();
        let expect: Vec<usize> = (0..30).filter(|i| i % 4 != 0).collect();
        assert_eq!(idx, expect);
        assert_eq!(out.len(), expect.len());
        for (k, &i) in expect.iter().enumerate() {
            assert_eq!(out.keypoints()[k], set.keypoints()[i]);
            assert_eq!(out.descriptors()[k], set.descriptors()[i]);
        }
    }

    #[test]
    fn empty_and_tiny_sets_are_fine() {
        let f = SelfSimilarFilter::default();
        assert!(f.self_similar_mask(&[]).unwrap().is_empty());
        assert!(
            f.filter(&FeatureSet::new(vec![], vec![]).unwrap())
                .unwrap()
                .is_empty()
        );
        assert_eq!(
            f.self_similar_mask(&[Sift([0; 128]); 6]).unwrap(),
            [false; 6]
        );
        assert_eq!(
            f.self_similar_mask(&[Sift([0; 128]); 7]).unwrap(),
            [true; 7]
        );
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let bad = [
            SelfSimilarFilter {
                min_neighbors: 0,
                ..Default::default()
            },
            SelfSimilarFilter {
                radius_fraction: f32::NAN,
                ..Default::default()
            },
            SelfSimilarFilter {
                radius_fraction: -0.1,
                ..Default::default()
            },
            SelfSimilarFilter {
                dynamic_range: 0.0,
                ..Default::default()
            },
            SelfSimilarFilter {
                dynamic_range: f32::INFINITY,
                ..Default::default()
            },
        ];
        for f in bad {
            let err = f.self_similar_mask(&[Sift([0; 128])]).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::InvalidParameter, "{f:?}");
        }
        assert!(SelfSimilarFilter::default().check().is_ok());
    }

    #[test]
    fn matches_naive_oracle_on_random_clustered_data() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut discarded, mut kept) = (0, 0);
        for trial in 0..40 {
            let f = SelfSimilarFilter {
                min_neighbors: rng.random_range(1..8),
                radius_fraction: rng.random_range(0.0..0.2),
                dynamic_range: SIFT_DYNAMIC_RANGE,
            };
            let n = rng.random_range(0..120);
            let centres: Vec<Sift> = (0..rng.random_range(1..6))
                .map(|_| random_desc(&mut rng))
                .collect();
            let ds: Vec<Sift> = (0..n)
                .map(|_| {
                    let c = centres[rng.random_range(0..centres.len())];
                    let d2 = rng.random_range(0..12000);
                    at_distance_sq(&c, d2, &mut rng)
                })
                .collect();
            let got = f.self_similar_mask(&ds).unwrap();
            assert_eq!(got, oracle(&f, &ds), "trial {trial}: {f:?}");
            discarded += got.iter().filter(|&&m| m).count();
            kept += got.iter().filter(|&&m| !m).count();
        }
        // The data straddle the threshold: both outcomes occur often.
        assert!(
            discarded > 200 && kept > 200,
            "{discarded} discarded, {kept} kept"
        );
    }

    #[test]
    fn deterministic_across_thread_counts() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let c = random_desc(&mut rng);
        let ds: Vec<Sift> = (0..600)
            .map(|_| {
                let d2 = rng.random_range(0..9000);
                at_distance_sq(&c, d2, &mut rng)
            })
            .collect();
        let f = SelfSimilarFilter::default();
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| f.self_similar_mask(&ds).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one, oracle(&f, &ds));
    }

    #[test]
    fn group_bound_never_exceeds_eight_times_distance() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            let mut a = [0u8; 128];
            let mut b = [0u8; 128];
            rng.fill(&mut a[..]);
            if rng.random_bool(0.5) {
                b = a;
                for v in b.iter_mut().take(rng.random_range(0..128)) {
                    *v = rng.random();
                }
            } else {
                rng.fill(&mut b[..]);
            }
            let (a, b) = (Sift(a), Sift(b));
            let g = group_dist_sq(&group_sums(&a), &group_sums(&b)) as u64;
            let d = dist_sq(&a.0, &b.0) as u64;
            assert!(g <= 8 * d);
            assert_eq!(d as f32, a.distance_sq(&b));
        }
    }
}
