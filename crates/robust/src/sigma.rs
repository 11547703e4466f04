//! Robust scale: the median absolute deviation and the dataset-wide σ_global of the pruning and
//! hierarchical-map papers.
//!
//! Booij et al. (pruning) and Zivkovic et al. (hierarchical map) estimate one residual scale over the
//! whole image collection and discard matches further than 2.5 σ_global; a pair is an edge if more
//! than 8 matches remain. [`sigma_global`] computes the scale from the verifications of all pairs and
//! [`survivors`] applies the cut to one pair.

use topomap_traits::Verification;

/// Consistency factor of the MAD for a Gaussian: σ = 1.4826 · MAD.
pub const MAD_TO_SIGMA: f64 = 1.482_602_218_505_602;

/// Outlier cut of the papers, in multiples of σ_global.
pub const GLOBAL_CUT_SIGMAS: f64 = 2.5;

/// A pair is an edge when more than this many matches survive the global cut.
pub const MIN_SURVIVORS_EXCLUSIVE: usize = 8;

/// Robust scale `1.4826 · median(|r|)` of residuals that are centred on zero (signed residuals, or
/// distances such as Sampson errors). Non-finite values are ignored. `None` without finite values.
///
/// Cost: O(n) (selection, not sorting), one copy of the residuals.
pub fn sigma_mad(residuals: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = residuals
        .into_iter()
        .filter(|r| r.is_finite())
        .map(f64::abs)
        .collect();
    median_in_place(&mut v).map(|m| MAD_TO_SIGMA * m)
}

/// Median of `v` (mean of the two middle values for an even count), reordering `v`. `None` if empty.
/// `v` must hold no NaN.
pub fn median_in_place(v: &mut [f64]) -> Option<f64> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    let mid = n / 2;
    let (_, m, upper) = v.select_nth_unstable_by(mid, f64::total_cmp);
    let m = *m;
    if n % 2 == 1 {
        Some(m)
    } else {
        // The lower middle is the maximum of the lower half.
        let _ = upper;
        let lower = v[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Some(0.5 * (lower + m))
    }
}

/// σ_global over a whole dataset: the MAD scale of the residuals (pixels) of the inliers of every
/// verification that has a model. `None` when no verification has inliers.
///
/// Inlier residuals are used (not all residuals) because most pairs of a large collection do not
/// overlap: their outliers would swamp the median.
pub fn sigma_global<'a>(verifications: impl IntoIterator<Item = &'a Verification>) -> Option<f64> {
    let mut all = Vec::new();
    for v in verifications {
        if v.model.is_none() {
            continue;
        }
        all.extend(
            v.residuals
                .iter()
                .zip(&v.inliers)
                .filter(|(r, inl)| **inl && r.is_finite())
                .map(|(r, _)| r.abs()),
        );
    }
    median_in_place(&mut all).map(|m| MAD_TO_SIGMA * m)
}

/// Number of inliers of `v` whose residual is at most `k · sigma` (the papers use k = 2.5).
pub fn survivors(v: &Verification, sigma: f64, k: f64) -> usize {
    let cut = k * sigma;
    v.residuals
        .iter()
        .zip(&v.inliers)
        .filter(|(r, inl)| **inl && r.abs() <= cut)
        .count()
}

/// Whether `v` is an edge under the papers' rule: more than 8 inliers within 2.5 σ_global.
pub fn is_edge_under_global_cut(v: &Verification, sigma_global: f64) -> bool {
    survivors(v, sigma_global, GLOBAL_CUT_SIGMAS) > MIN_SURVIVORS_EXCLUSIVE
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr_free::normal;

    mod rand_distr_free {
        use rand::Rng;
        /// Box–Muller standard normal.
        pub fn normal(rng: &mut impl Rng) -> f64 {
            let u1: f64 = rng.random_range(f64::EPSILON..1.0);
            let u2: f64 = rng.random();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        }
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median_in_place(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median_in_place(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median_in_place(&mut []), None);
    }

    #[test]
    fn mad_estimates_gaussian_sigma_despite_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut r: Vec<f64> = (0..20_000).map(|_| 0.7 * normal(&mut rng)).collect();
        // 20 % gross outliers.
        r.extend((0..5_000).map(|i| 100.0 + i as f64));
        let s = sigma_mad(r.iter().copied()).unwrap();
        // With 20 % outliers the MAD is biased upwards by a factor ≈ 1.33 at most; pure inliers
        // give 0.7 within 2 %.
        assert!(s > 0.7 && s < 0.7 * 1.4, "sigma {s}");
        let s0 = sigma_mad(r[..20_000].iter().copied()).unwrap();
        assert!((s0 - 0.7).abs() < 0.014, "sigma {s0}");
    }

    #[test]
    fn global_cut_counts_only_close_inliers() {
        let v = Verification {
            model: None,
            inliers: vec![true, true, false, true],
            residuals: vec![0.1, 3.0, 0.0, 0.2],
            score: 0.0,
            iterations: 1,
            outcome: topomap_traits::Outcome::Verified,
            log10_nfa: None,
            log10_nfa_off_plane: None,
            parallax: None,
        };
        assert_eq!(survivors(&v, 1.0, 2.5), 2);
        assert!(!is_edge_under_global_cut(&v, 1.0));
        // Without a model a verification does not contribute to σ_global.
        assert_eq!(sigma_global([&v]), None);
    }
}
