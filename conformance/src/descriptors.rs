//! Seeded synthetic descriptors, the exact nearest-neighbour oracle, and the recall measures of
//! approximate matchers.
//!
//! Synthetic SIFT-like descriptors: random sparse non-negative "centres" scaled to the norm that
//! SIFT quantization gives (512, saturated to 255), and noisy copies of them (Gaussian per component,
//! rounded and clamped to `0…255`). Uniform random bytes have no structure and are the worst case
//! for approximate search; clustered descriptors resemble real SIFT, whose intrinsic dimension is low.
//!
//! ```
//! use topomap_conformance::descriptors::{knn2_oracle, matching_pair};
//!
//! let pair = matching_pair(200, 50, 0.5, 7);
//! let exact = knn2_oracle(&pair.query, &pair.train);
//! assert_eq!(exact.len(), 50);
//! assert!(exact.iter().all(|n| n.first.is_some() && n.second.is_some()));
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Descriptor, Neighbors2, Sift};

use crate::scene::normal;

/// The norm of a quantized SIFT descriptor before saturation (OpenCV's convention: unit vector × 512).
pub const SIFT_NORM: f64 = 512.0;

/// `n` descriptors of independent uniform random bytes.
pub fn uniform(n: usize, seed: u64) -> Vec<Sift> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut d = [0u8; 128];
            rng.fill(&mut d[..]);
            Sift(d)
        })
        .collect()
}

/// `n` random SIFT-like centres: about a third of the components non-zero, scaled to
/// [`SIFT_NORM`], saturated to 255.
pub fn centres(n: usize, seed: u64) -> Vec<Sift> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let raw: Vec<f64> = (0..128)
                .map(|_| {
                    if rng.random::<f64>() < 0.35 {
                        rng.random::<f64>()
                    } else {
                        0.0
                    }
                })
                .collect();
            let norm = raw.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
            let mut d = [0u8; 128];
            for (o, v) in d.iter_mut().zip(&raw) {
                *o = (v / norm * SIFT_NORM).round().clamp(0.0, 255.0) as u8;
            }
            Sift(d)
        })
        .collect()
}

/// A noisy copy of `d`: independent Gaussian noise of standard deviation `sigma` per component,
/// rounded and clamped to `0…255`.
pub fn perturb(d: &Sift, sigma: f64, rng: &mut ChaCha8Rng) -> Sift {
    let mut out = [0u8; 128];
    for (o, &v) in out.iter_mut().zip(d.0.iter()) {
        *o = (v as f64 + sigma * normal(rng)).round().clamp(0.0, 255.0) as u8;
    }
    Sift(out)
}

/// `n_centres · per_centre` clustered descriptors (noise σ = `sigma` around each centre), centre by
/// centre.
pub fn clustered(n_centres: usize, per_centre: usize, sigma: f64, seed: u64) -> Vec<Sift> {
    let c = centres(n_centres, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x00c1_u64.rotate_left(40));
    c.iter()
        .flat_map(|c| {
            (0..per_centre)
                .map(|_| perturb(c, sigma, &mut rng))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// A query set and a train set in which a known part of the queries has a true match.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchingPair {
    /// Query descriptors.
    pub query: Vec<Sift>,
    /// Train descriptors.
    pub train: Vec<Sift>,
    /// For each query, the train descriptor it is a noisy copy of (`None` for distractors).
    pub truth: Vec<Option<u32>>,
}

/// A [`MatchingPair`]: `n_train` train descriptors (noisy copies of SIFT-like centres, several per
/// centre so that near neighbours exist), and `n_query` queries of which a fraction `inliers` are
/// noisy copies (σ = 6) of random train descriptors and the rest fresh descriptors.
pub fn matching_pair(n_train: usize, n_query: usize, inliers: f64, seed: u64) -> MatchingPair {
    let n_centres = n_train.div_ceil(4).max(1);
    let mut train = clustered(n_centres, 4, 10.0, seed);
    train.truncate(n_train);
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 1);
    let fresh = centres(n_query, seed ^ 0xF5E5);
    let mut query = Vec::with_capacity(n_query);
    let mut truth = Vec::with_capacity(n_query);
    for f in fresh.iter() {
        if !train.is_empty() && rng.random::<f64>() < inliers {
            let t = rng.random_range(0..train.len());
            query.push(perturb(&train[t], 6.0, &mut rng));
            truth.push(Some(t as u32));
        } else {
            query.push(perturb(f, 10.0, &mut rng));
            truth.push(None);
        }
    }
    MatchingPair {
        query,
        train,
        truth,
    }
}

/// Squared Euclidean distance of the components, accumulated in `f64` (exact for byte descriptors).
pub fn distance_sq_f64<D: Descriptor>(a: &D, b: &D) -> f64 {
    a.components()
        .iter()
        .zip(b.components())
        .map(|(&x, &y)| {
            let d = x.into() as f64 - y.into() as f64;
            d * d
        })
        .sum()
}

/// The exact two nearest train descriptors of every query (plain loops, distances in `f64`), ties
/// broken by the lower train index: the oracle of the matcher suite.
pub fn knn2_oracle<D: Descriptor>(query: &[D], train: &[D]) -> Vec<Neighbors2> {
    query
        .iter()
        .map(|q| {
            let mut best: Option<(u32, f64)> = None;
            let mut second: Option<(u32, f64)> = None;
            for (j, t) in train.iter().enumerate() {
                let d = distance_sq_f64(q, t);
                let j = j as u32;
                if best.is_none_or(|(_, b)| d < b) {
                    second = best;
                    best = Some((j, d));
                } else if second.is_none_or(|(_, s)| d < s) {
                    second = Some((j, d));
                }
            }
            Neighbors2 {
                first: best.map(|(j, d)| (j, d as f32)),
                second: second.map(|(j, d)| (j, d as f32)),
            }
        })
        .collect()
}

/// How an approximate result compares with the exact one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recall {
    /// Fraction of queries whose nearest neighbour was found (same distance as the exact nearest).
    pub first: f64,
    /// Fraction of queries whose nearest and second-nearest neighbours were both found.
    pub both: f64,
    /// Ratio-test false accepts: queries accepted by the approximate result whose match is not the
    /// exact result's accepted match (rejected by the exact ratio test, or another train
    /// descriptor), as a fraction of the exact accepts (0 when there are none).
    pub false_accepts: f64,
    /// Number of exact ratio-test accepts.
    pub exact_accepts: usize,
}

fn accepted(n: &Neighbors2, ratio: f32) -> Option<u32> {
    let (t, d1) = n.first?;
    let d2 = n.second.map_or(f32::INFINITY, |s| s.1);
    (d1 < ratio * ratio * d2).then_some(t)
}

/// Compares `found` with `exact` (same queries). Neighbours count as found when their distances
/// equal the exact ones (so equally distant train descriptors are interchangeable).
pub fn recall(found: &[Neighbors2], exact: &[Neighbors2], ratio: f32) -> Recall {
    let n = exact.len().max(1) as f64;
    let same = |a: Option<(u32, f32)>, b: Option<(u32, f32)>| match (a, b) {
        (Some(a), Some(b)) => a.1 == b.1,
        (None, None) => true,
        _ => false,
    };
    let mut first = 0usize;
    let mut both = 0usize;
    let mut exact_accepts = 0usize;
    let mut false_accepts = 0usize;
    for (f, e) in found.iter().zip(exact) {
        let f1 = same(f.first, e.first);
        first += f1 as usize;
        both += (f1 && same(f.second, e.second)) as usize;
        let ea = accepted(e, ratio);
        exact_accepts += ea.is_some() as usize;
        if let Some(t) = accepted(f, ratio)
            && ea.is_none_or(|et| et != t && f.first.map(|x| x.1) != e.first.map(|x| x.1))
        {
            false_accepts += 1;
        }
    }
    Recall {
        first: first as f64 / n,
        both: both as f64 / n,
        false_accepts: if exact_accepts == 0 {
            0.0
        } else {
            false_accepts as f64 / exact_accepts as f64
        },
        exact_accepts,
    }
}

/// A float descriptor (32 components) for the suite's non-finite-input property; its
/// `distance_sq` is NaN when a component is not finite (a test type, outside the trait's contract
/// by design).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloatDescriptor(pub [f32; 32]);

impl Descriptor for FloatDescriptor {
    const DIM: usize = 32;
    type Elem = f32;
    fn components(&self) -> &[f32] {
        &self.0
    }
    fn distance_sq(&self, other: &Self) -> f32 {
        self.0
            .iter()
            .zip(other.0.iter())
            .map(|(a, b)| (a - b) * (a - b))
            .sum()
    }
}

/// `n` float descriptors with components uniform in `[0, 1)`, on a grid of 1/64 so that distances
/// are exact in `f32` and ties are possible.
pub fn float_descriptors(n: usize, seed: u64) -> Vec<FloatDescriptor> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut d = [0f32; 32];
            for v in d.iter_mut() {
                *v = rng.random_range(0..64u32) as f32 / 64.0;
            }
            FloatDescriptor(d)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oracle_breaks_ties_by_lower_index() {
        let a = Sift([1; 128]);
        let train = vec![Sift([9; 128]), a, a, a];
        let n = knn2_oracle(&[a], &train);
        assert_eq!(n[0].first, Some((1, 0.0)));
        assert_eq!(n[0].second, Some((2, 0.0)));
    }

    #[test]
    fn oracle_handles_empty_and_single() {
        let a = Sift([1; 128]);
        assert!(knn2_oracle::<Sift>(&[], &[a]).is_empty());
        let n = knn2_oracle(&[a], &[]);
        assert_eq!(
            n[0],
            Neighbors2 {
                first: None,
                second: None
            }
        );
        let n = knn2_oracle(&[a], &[a]);
        assert_eq!(n[0].second, None);
    }

    #[test]
    fn matching_pair_queries_are_closest_to_their_truth() {
        let p = matching_pair(400, 100, 0.6, 3);
        let exact = knn2_oracle(&p.query, &p.train);
        let (mut hit, mut total) = (0, 0);
        for (t, e) in p.truth.iter().zip(&exact) {
            if let Some(t) = t {
                total += 1;
                hit += (e.first.map(|f| f.0) == Some(*t)) as usize;
            }
        }
        assert!(
            total > 40 && hit as f64 >= 0.9 * total as f64,
            "{hit}/{total}"
        );
    }

    #[test]
    fn recall_of_exact_is_one_and_of_nothing_is_zero() {
        let p = matching_pair(300, 80, 0.5, 5);
        let exact = knn2_oracle(&p.query, &p.train);
        let r = recall(&exact, &exact, 0.8);
        assert_eq!((r.first, r.both, r.false_accepts), (1.0, 1.0, 0.0));
        let none = vec![
            Neighbors2 {
                first: None,
                second: None
            };
            exact.len()
        ];
        let r = recall(&none, &exact, 0.8);
        assert_eq!((r.first, r.both), (0.0, 0.0));
    }

    #[test]
    fn recall_counts_a_wrong_accept_as_false() {
        let p = matching_pair(300, 80, 0.9, 5);
        let exact = knn2_oracle(&p.query, &p.train);
        // Report a far train descriptor as the nearest with a huge second distance: accepted, wrong.
        let wrong: Vec<Neighbors2> = exact
            .iter()
            .map(|e| {
                let f = e.first.map(|(t, d)| ((t + 1) % 300, d + 1.0));
                Neighbors2 {
                    first: f,
                    second: Some((0, f32::MAX)),
                }
            })
            .collect();
        let r = recall(&wrong, &exact, 0.8);
        assert!(r.exact_accepts > 0);
        assert!(r.false_accepts > 0.9, "{r:?}");
    }
}
