//! Similarity measures between two images (the edge weights of the appearance graph).
//!
//! Four measures of the seed papers, each a [`Similarity`]: `S ≥ 0`, finite, and an edge exists when
//! `S > 0`.
//!
//! | name | measure | paper |
//! |---|---|---|
//! | `"binary"` | 1 if more than 8 inliers lie within 2.5 σ_global, else 0 | pruning / hierarchical map |
//! | `"inlier-ratio"` | `r = inliers / min(features_a, features_b)` when `r > 0.05` | navigation |
//! | `"inlier-count"` | number of inliers when at least `min_inliers` | image collections |
//! | `"appearance"` | number of ratio-test matches when at least `min_matches` | hierarchical map, step 1 |
//! | `"a-contrario"` | `r = inliers / min(features_a, features_b)` when the model is significant (`log10 NFA < 0`) and has more than 8 inliers | the navigation paper's `r`, the acceptance of ORSA (Moisan & Stival 2004) |
//! | `"a-contrario-spread"` | as `"a-contrario"`, and the inliers off their largest structure (a plane; a pure rotation's densest cap), each observation counted once, are significant too | a support that one repeated structure cannot explain; the default for panoramas (`"auto"` of the map's build config) |
//!
//! **`"a-contrario"`** ([`Significant`]) keeps the navigation paper's weight `r` (so
//! `1/S` routes as there) but accepts a link by the a-contrario test of
//! [`topomap_robust::acontrario`] instead of `r > 0.05`: 77 inliers among 2080 features of two real
//! panoramas (`r = 0.037`) are certain, 12 among 15 of two small crops may be chance. The fixed ratio
//! changes meaning with the number of features, the image size and the camera; the number of false
//! alarms does not.
//!
//! **`"a-contrario-spread"`** (`Significant::spread`) also asks where the support lies. One plane
//! can be matched between places that share nothing else: a poster hung in two rooms, a ceiling
//! of identical tiles, a brick wall (`topomap_robust::structure`). A verified link must then stay
//! significant without its largest planar structure
//! ([`Verification::log10_nfa_off_plane`]; for a pure rotation, whose points one homography
//! explains near or far, the structure is the densest cap of 22.5°: one poster seen from two
//! places is a rotation within it). A planar outcome is one plane by what it says, so it is no
//! spread link. Off the structure each observation counts once: SIFT gives a keypoint one
//! descriptor per dominant orientation, so one observation can be several matches, which the
//! chance model takes as independent (`topomap_robust::structure::repeated_observations`; with
//! them counted, 4 of the demo's 1024 pairs of look-alike rooms passed). The price is true links
//! whose support is one wall or a couple of small
//! clusters: between the weakly textured panoramas of the real 360° home tour most neighbour
//! links are such (benches/README.md).
//!
//! **Outcomes.** The geometric measures (`binary`, `inlier-ratio`, `inlier-count`) count inliers
//! only when the verification ended [`Outcome::Verified`], [`Outcome::Planar`] or
//! [`Outcome::PureRotation`]: a planar scene or a pure rotation still means that the two images
//! see the same place (a panorama, a wall), which is what an appearance-graph edge records; only the
//! pose is undetermined. [`Outcome::TooFewInliers`], [`Outcome::Degenerate`], a missing model and a
//! missing verification give 0.
//!
//! ```
//! use topomap_graph::similarity::similarity_by_name;
//! use topomap_traits::PairEvidence;
//! let s = similarity_by_name("appearance").unwrap();
//! let e = PairEvidence { features_a: 500, features_b: 400, tentative: 30, verification: None,
//!                        sigma_global: None };
//! assert_eq!(s.similarity(&e).unwrap(), 30.0);
//! ```

use topomap_robust::sigma::is_edge_under_global_cut;
use topomap_traits::{Error, Outcome, PairEvidence, Result, Similarity, Verification};

/// Registry names of the measures, in the order of [`similarity_by_name`].
pub const SIMILARITY_NAMES: [&str; 6] = [
    "binary",
    "inlier-ratio",
    "inlier-count",
    "appearance",
    "a-contrario",
    "a-contrario-spread",
];

/// The measure called `name` (see [`SIMILARITY_NAMES`]) with its default parameters.
///
/// Errors: [`ErrorKind::InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter) for an
/// unknown name.
pub fn similarity_by_name(name: &str) -> Result<Box<dyn Similarity>> {
    match name {
        "binary" => Ok(Box::new(Binary)),
        "inlier-ratio" => Ok(Box::new(InlierRatio::default())),
        "inlier-count" => Ok(Box::new(InlierCount::default())),
        "appearance" => Ok(Box::new(Appearance::default())),
        "a-contrario" => Ok(Box::new(Significant::default())),
        "a-contrario-spread" => Ok(Box::new(Significant::spread())),
        _ => Err(crate::registry::unknown_name(
            "similarity",
            name,
            &SIMILARITY_NAMES,
        )),
    }
}

/// The verification of `e` if it counts as geometric evidence (see the module docs on outcomes).
fn usable<'a>(e: &PairEvidence<'a>) -> Option<&'a Verification> {
    let v = e.verification?;
    v.model.as_ref()?;
    match v.outcome {
        Outcome::Verified | Outcome::Planar | Outcome::PureRotation => Some(v),
        Outcome::TooFewInliers | Outcome::Degenerate => None,
    }
}

/// Binary similarity of Booij et al. (pruning) and Zivkovic et al. (hierarchical map): `S = 1` when
/// more than 8 inliers have a residual within 2.5 σ_global
/// ([`topomap_robust::sigma::is_edge_under_global_cut`]), else 0.
///
/// Needs [`PairEvidence::sigma_global`]; errors with [`ErrorKind::InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter) when it is
/// missing, negative or not finite (checked even without a verification, so a misconfigured pipeline
/// fails on the first pair).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Binary;

impl Similarity for Binary {
    fn name(&self) -> &str {
        "binary"
    }
    fn needs_sigma_global(&self) -> bool {
        true
    }
    fn similarity(&self, e: &PairEvidence<'_>) -> Result<f64> {
        let sigma = e
            .sigma_global
            .ok_or_else(|| Error::invalid("binary similarity needs sigma_global"))?;
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(Error::invalid(format!(
                "sigma_global must be finite and non-negative, got {sigma}"
            )));
        }
        Ok(match usable(e) {
            Some(v) if is_edge_under_global_cut(v, sigma) => 1.0,
            _ => 0.0,
        })
    }
    /// More than 8 tentative matches (each surviving match is a tentative one).
    fn may_link(&self, e: &PairEvidence<'_>) -> bool {
        e.tentative > topomap_robust::sigma::MIN_SURVIVORS_EXCLUSIVE
    }
    /// 9: more than 8 surviving inliers.
    fn min_inliers(&self, _: &PairEvidence<'_>) -> usize {
        topomap_robust::sigma::MIN_SURVIVORS_EXCLUSIVE + 1
    }
}

/// Inlier ratio of the navigation paper: `r = inliers / min(features_a, features_b)`, `S = r` when
/// `r > threshold`, else 0. Zero features give 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InlierRatio {
    /// Minimum ratio (exclusive); the paper uses 0.05. Must be finite and non-negative.
    pub threshold: f64,
}

impl Default for InlierRatio {
    /// `threshold = 0.05`, the navigation paper's value.
    fn default() -> Self {
        InlierRatio { threshold: 0.05 }
    }
}

impl Similarity for InlierRatio {
    fn name(&self) -> &str {
        "inlier-ratio"
    }
    /// Errors: a negative or non-finite threshold ([`ErrorKind::InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
    fn similarity(&self, e: &PairEvidence<'_>) -> Result<f64> {
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return Err(Error::invalid(format!(
                "inlier-ratio threshold must be finite and non-negative, got {}",
                self.threshold
            )));
        }
        let Some(v) = usable(e) else { return Ok(0.0) };
        let denom = e.features_a.min(e.features_b);
        if denom == 0 {
            return Ok(0.0);
        }
        let r = v.n_inliers() as f64 / denom as f64;
        Ok(if r > self.threshold { r } else { 0.0 })
    }
    /// `tentative / min(features_a, features_b) > threshold` (inliers are a subset of the
    /// tentative matches); `true` for an invalid threshold, so that `similarity` reports it.
    fn may_link(&self, e: &PairEvidence<'_>) -> bool {
        let denom = e.features_a.min(e.features_b);
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return true;
        }
        denom > 0 && e.tentative as f64 / denom as f64 > self.threshold
    }
    /// The fewest inliers `k` with `k / min(features_a, features_b) > threshold` (0 for an invalid
    /// threshold or no features).
    fn min_inliers(&self, e: &PairEvidence<'_>) -> usize {
        let denom = e.features_a.min(e.features_b);
        if !(self.threshold.is_finite() && self.threshold >= 0.0) || denom == 0 {
            return 0;
        }
        let mut k = (self.threshold * denom as f64).floor() as usize;
        while k > 0 && (k - 1) as f64 / denom as f64 > self.threshold {
            k -= 1;
        }
        while (k as f64 / denom as f64) <= self.threshold {
            k += 1;
        }
        k.max(1)
    }
}

/// Inlier count of the image-collections paper: `S = inliers` when `inliers ≥ min_inliers`, else 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InlierCount {
    /// Fewest inliers for an edge. Default 20: Snavely et al.'s Photo Tourism pipeline, which the
    /// image-collections work builds on, drops a pair whose fundamental-matrix inliers number fewer
    /// than twenty; below that an F fit on outlier-heavy matches is often accidental.
    pub min_inliers: usize,
}

impl Default for InlierCount {
    /// `min_inliers = 20` (see the field).
    fn default() -> Self {
        InlierCount { min_inliers: 20 }
    }
}

impl Similarity for InlierCount {
    fn name(&self) -> &str {
        "inlier-count"
    }
    fn similarity(&self, e: &PairEvidence<'_>) -> Result<f64> {
        let n = usable(e).map_or(0, Verification::n_inliers);
        Ok(if n > 0 && n >= self.min_inliers {
            n as f64
        } else {
            0.0
        })
    }
    /// At least `max(1, min_inliers)` tentative matches.
    fn may_link(&self, e: &PairEvidence<'_>) -> bool {
        e.tentative >= self.min_inliers.max(1)
    }
    /// `max(1, min_inliers)`.
    fn min_inliers(&self, _: &PairEvidence<'_>) -> usize {
        self.min_inliers.max(1)
    }
}

/// The a-contrario measure: the navigation paper's inlier ratio `r = inliers / min(features_a,
/// features_b)` on links whose model is significant a contrario (see the module docs):
/// `S = r` when the verification is usable, has at least
/// [`MIN_INLIERS`](topomap_robust::verifier::MIN_INLIERS) inliers (the papers' "more than 8") and
/// `log10 NFA < max_log10_nfa`, else 0. A verification
/// without a significance ([`Verification::log10_nfa`] `None`, a verifier that does not compute one)
/// gives 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Significant {
    /// Largest `log10` of the number of false alarms of a link. Default
    /// [`DEFAULT_MAX_LOG10_NFA`]. Must not be NaN.
    pub max_log10_nfa: f64,
    /// Whether a link must also be significant without its largest structure
    /// ([`Verification::log10_nfa_off_plane`] below `max_log10_nfa`; a verification without that
    /// significance gives 0). `"a-contrario-spread"` when set, `"a-contrario"` otherwise.
    pub require_spread: bool,
}

/// The default acceptance of [`Significant`]: `log10 NFA < 0`, ORSA's ε = 1 (fewer than one model
/// as good expected from unrelated images, per pair). Chosen on the fidelity harness
/// (benches/README.md): on the real 360° tour ε = 1 links 6 of 6 near pairs into 2 components
/// (leave-one-out 26/32), ε = 10⁻⁵ 4 of 6 into 13 (20/32). The price is chance links: 113 of 1296
/// pairs of images of different worlds and sets were linked at ε = 1, with a median `log10 NFA`
/// of −5.5; a collection-level ε (one chance link per map) needs the number of candidate pairs,
/// which a [`Similarity`] does not see.
pub const DEFAULT_MAX_LOG10_NFA: f64 = 0.0;

impl Default for Significant {
    /// `max_log10_nfa =` [`DEFAULT_MAX_LOG10_NFA`].
    fn default() -> Self {
        Significant {
            max_log10_nfa: DEFAULT_MAX_LOG10_NFA,
            require_spread: false,
        }
    }
}

impl Significant {
    /// The `"a-contrario-spread"` measure: the default acceptance level, and support that stays
    /// significant without its largest plane.
    pub fn spread() -> Self {
        Significant {
            require_spread: true,
            ..Significant::default()
        }
    }
}

impl Similarity for Significant {
    fn name(&self) -> &str {
        if self.require_spread {
            "a-contrario-spread"
        } else {
            "a-contrario"
        }
    }
    fn needs_structure(&self) -> bool {
        self.require_spread
    }
    /// Errors: a NaN `max_log10_nfa` ([`ErrorKind::InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
    fn similarity(&self, e: &PairEvidence<'_>) -> Result<f64> {
        if self.max_log10_nfa.is_nan() {
            return Err(Error::invalid("a-contrario max_log10_nfa must not be NaN"));
        }
        let Some(v) = usable(e) else { return Ok(0.0) };
        let denom = e.features_a.min(e.features_b);
        let k = v.n_inliers();
        let eps = self.max_log10_nfa;
        // The support must stay significant without its largest structure.
        let spread = !self.require_spread || v.log10_nfa_off_plane.is_some_and(|x| x < eps);
        let significant = v.log10_nfa.is_some_and(|x| x < eps) && spread;
        if denom == 0 || k < topomap_robust::verifier::MIN_INLIERS || !significant {
            return Ok(0.0);
        }
        Ok(k as f64 / denom as f64)
    }
    /// At least [`MIN_INLIERS`](topomap_robust::verifier::MIN_INLIERS) tentative matches.
    fn may_link(&self, e: &PairEvidence<'_>) -> bool {
        e.tentative >= topomap_robust::verifier::MIN_INLIERS
    }
    /// [`MIN_INLIERS`](topomap_robust::verifier::MIN_INLIERS).
    fn min_inliers(&self, _: &PairEvidence<'_>) -> usize {
        topomap_robust::verifier::MIN_INLIERS
    }
}

/// Appearance-only similarity (hierarchical-map paper, step 1): `S = tentative` ratio-test matches
/// when `tentative ≥ min_matches`, else 0; the verification is ignored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Appearance {
    /// Fewest tentative matches for an edge. Default 9, mirroring the papers' "more than 8 matches"
    /// edge rule, applied before geometry.
    pub min_matches: usize,
}

impl Default for Appearance {
    /// `min_matches = 9` (see the field).
    fn default() -> Self {
        Appearance { min_matches: 9 }
    }
}

impl Similarity for Appearance {
    fn name(&self) -> &str {
        "appearance"
    }
    fn similarity(&self, e: &PairEvidence<'_>) -> Result<f64> {
        let n = e.tentative;
        Ok(if n > 0 && n >= self.min_matches {
            n as f64
        } else {
            0.0
        })
    }
    /// At least `max(1, min_matches)` tentative matches (the verification only adds the pose).
    fn may_link(&self, e: &PairEvidence<'_>) -> bool {
        e.tentative >= self.min_matches.max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra_free::model;
    use topomap_traits::ErrorKind;

    mod nalgebra_free {
        use topomap_traits::{ModelKind, TwoViewModel};
        /// A placeholder model (the measures only look at its presence).
        pub fn model() -> TwoViewModel {
            TwoViewModel {
                kind: ModelKind::Fundamental,
                matrix: Default::default(),
                pose: None,
            }
        }
    }

    /// `n` correspondences, the first `k` inliers with residual `r_in`, the rest outliers.
    fn verification(n: usize, k: usize, r_in: f64, outcome: Outcome) -> Verification {
        Verification {
            model: Some(model()),
            inliers: (0..n).map(|i| i < k).collect(),
            residuals: (0..n).map(|i| if i < k { r_in } else { 50.0 }).collect(),
            score: k as f64,
            iterations: 10,
            outcome,
            // What a verifier reports for 60 inliers at 0.5 px among 100 (significant), half of
            // them off their largest plane.
            log10_nfa: Some(-10.0),
            log10_nfa_off_plane: Some(-4.0),
            parallax: None,
        }
    }

    fn evidence(v: Option<&Verification>, sigma: Option<f64>) -> PairEvidence<'_> {
        PairEvidence {
            features_a: 200,
            features_b: 300,
            tentative: v.map_or(0, |v| v.inliers.len()),
            verification: v,
            sigma_global: sigma,
        }
    }

    fn all() -> Vec<Box<dyn Similarity>> {
        SIMILARITY_NAMES
            .iter()
            .map(|n| similarity_by_name(n).unwrap())
            .collect()
    }

    #[test]
    fn registry_names_round_trip_and_unknown_is_not_found() {
        for (s, n) in all().iter().zip(SIMILARITY_NAMES) {
            assert_eq!(s.name(), n);
        }
        let e = similarity_by_name("nope").unwrap_err();
        assert_eq!(
            topomap_traits::HasErrorKind::kind(&e),
            ErrorKind::InvalidParameter
        );
        assert!(similarity_by_name("binary").unwrap().needs_sigma_global());
        assert!(
            !similarity_by_name("inlier-ratio")
                .unwrap()
                .needs_sigma_global()
        );
    }

    #[test]
    fn binary_needs_more_than_eight_survivors() {
        let b = Binary;
        let v8 = verification(40, 8, 0.5, Outcome::Verified);
        let v9 = verification(40, 9, 0.5, Outcome::Verified);
        assert_eq!(b.similarity(&evidence(Some(&v8), Some(1.0))).unwrap(), 0.0);
        assert_eq!(b.similarity(&evidence(Some(&v9), Some(1.0))).unwrap(), 1.0);
        // Inliers beyond 2.5 σ do not count.
        let far = verification(40, 20, 3.0, Outcome::Verified);
        assert_eq!(b.similarity(&evidence(Some(&far), Some(1.0))).unwrap(), 0.0);
        assert_eq!(b.similarity(&evidence(Some(&far), Some(2.0))).unwrap(), 1.0);
    }

    #[test]
    fn binary_without_sigma_is_invalid_parameter() {
        let v = verification(40, 20, 0.5, Outcome::Verified);
        for s in [None, Some(f64::NAN), Some(-1.0), Some(f64::INFINITY)] {
            let e = Binary.similarity(&evidence(Some(&v), s)).unwrap_err();
            assert_eq!(
                topomap_traits::HasErrorKind::kind(&e),
                ErrorKind::InvalidParameter
            );
        }
    }

    #[test]
    fn geometric_measures_are_zero_without_verification() {
        for s in all().iter().filter(|s| s.name() != "appearance") {
            let mut e = evidence(None, Some(1.0));
            e.tentative = 100;
            assert_eq!(s.similarity(&e).unwrap(), 0.0, "{}", s.name());
        }
    }

    #[test]
    fn geometric_measures_are_zero_unless_verified_planar_or_rotation() {
        for s in all().iter().filter(|s| s.name() != "appearance") {
            for (o, edge) in [
                (Outcome::Verified, true),
                (Outcome::Planar, true),
                (Outcome::PureRotation, true),
                (Outcome::TooFewInliers, false),
                (Outcome::Degenerate, false),
            ] {
                let v = verification(100, 60, 0.5, o);
                let got = s.similarity(&evidence(Some(&v), Some(1.0))).unwrap();
                assert_eq!(got > 0.0, edge, "{} {o:?}", s.name());
            }
            // A verification without a model is no evidence either.
            let mut v = verification(100, 60, 0.5, Outcome::Verified);
            v.model = None;
            assert_eq!(s.similarity(&evidence(Some(&v), Some(1.0))).unwrap(), 0.0);
        }
    }

    #[test]
    fn inlier_ratio_uses_smaller_feature_count_and_threshold() {
        let m = InlierRatio::default();
        let v = verification(100, 20, 0.5, Outcome::Verified);
        // 20 / min(200, 300) = 0.1.
        assert!((m.similarity(&evidence(Some(&v), None)).unwrap() - 0.1).abs() < 1e-15);
        // 10 / 200 = 0.05 is not above the threshold.
        let v = verification(100, 10, 0.5, Outcome::Verified);
        assert_eq!(m.similarity(&evidence(Some(&v), None)).unwrap(), 0.0);
        let v = verification(100, 11, 0.5, Outcome::Verified);
        assert!(m.similarity(&evidence(Some(&v), None)).unwrap() > 0.05);
    }

    #[test]
    fn a_contrario_needs_significance_and_nine_inliers() {
        let m = Significant::default();
        let mut v = verification(100, 30, 0.5, Outcome::Verified);
        v.log10_nfa = None;
        // No significance computed: no edge.
        assert_eq!(m.similarity(&evidence(Some(&v), None)).unwrap(), 0.0);
        v.log10_nfa = Some(-8.0);
        // r = 30 / 200, below the navigation paper's 0.05 would not matter.
        assert_eq!(
            m.similarity(&evidence(Some(&v), None)).unwrap(),
            30.0 / 200.0
        );
        v.log10_nfa = Some(0.5);
        assert_eq!(m.similarity(&evidence(Some(&v), None)).unwrap(), 0.0);
        // A small ratio that the fixed 0.05 rejects is a link when significant.
        let mut w = verification(100, 9, 0.5, Outcome::Planar);
        w.log10_nfa = Some(-6.0);
        assert_eq!(
            m.similarity(&evidence(Some(&w), None)).unwrap(),
            9.0 / 200.0
        );
        assert_eq!(
            InlierRatio::default()
                .similarity(&evidence(Some(&w), None))
                .unwrap(),
            0.0
        );
        // Eight inliers are never a link; neither are degenerate outcomes.
        let mut few = verification(100, 8, 0.5, Outcome::Verified);
        few.log10_nfa = Some(-10.0);
        assert_eq!(m.similarity(&evidence(Some(&few), None)).unwrap(), 0.0);
        let mut deg = verification(100, 30, 0.5, Outcome::Degenerate);
        deg.log10_nfa = Some(-10.0);
        assert_eq!(m.similarity(&evidence(Some(&deg), None)).unwrap(), 0.0);
        let nan = Significant {
            max_log10_nfa: f64::NAN,
            ..Significant::default()
        };
        assert!(nan.similarity(&evidence(Some(&v), None)).is_err());
    }

    #[test]
    fn a_contrario_spread_needs_support_off_the_largest_plane() {
        let (plain, spread) = (Significant::default(), Significant::spread());
        assert_eq!(plain.name(), "a-contrario");
        assert_eq!(spread.name(), "a-contrario-spread");
        let mut v = verification(100, 30, 0.5, Outcome::Verified);
        v.log10_nfa = Some(-12.0);
        // All the support on one plane (a poster seen in two rooms): no spread link.
        v.log10_nfa_off_plane = Some(f64::INFINITY);
        let e = evidence(Some(&v), None);
        assert_eq!(plain.similarity(&e).unwrap(), 30.0 / 200.0);
        assert_eq!(spread.similarity(&e).unwrap(), 0.0);
        // Off-plane support that chance explains: still none.
        v.log10_nfa_off_plane = Some(2.0);
        assert_eq!(spread.similarity(&evidence(Some(&v), None)).unwrap(), 0.0);
        // Significant without the plane: the same weight as the plain measure.
        v.log10_nfa_off_plane = Some(-3.0);
        assert_eq!(
            spread.similarity(&evidence(Some(&v), None)).unwrap(),
            30.0 / 200.0
        );
        // Not computed: no spread link.
        v.log10_nfa_off_plane = None;
        assert_eq!(spread.similarity(&evidence(Some(&v), None)).unwrap(), 0.0);
        // Planar and pure-rotation outcomes too (a rotation's structure is its densest cap).
        for outcome in [Outcome::Planar, Outcome::PureRotation] {
            let mut w = verification(100, 30, 0.5, outcome);
            w.log10_nfa = Some(-12.0);
            w.log10_nfa_off_plane = Some(f64::INFINITY);
            assert_eq!(spread.similarity(&evidence(Some(&w), None)).unwrap(), 0.0);
            w.log10_nfa_off_plane = Some(-3.0);
            assert_eq!(
                spread.similarity(&evidence(Some(&w), None)).unwrap(),
                30.0 / 200.0
            );
        }
    }

    #[test]
    fn inlier_ratio_zero_features_is_zero_and_bad_threshold_is_error() {
        let v = verification(100, 50, 0.5, Outcome::Verified);
        let mut e = evidence(Some(&v), None);
        e.features_a = 0;
        assert_eq!(InlierRatio::default().similarity(&e).unwrap(), 0.0);
        for t in [f64::NAN, -0.1, f64::INFINITY] {
            let m = InlierRatio { threshold: t };
            assert!(m.similarity(&evidence(Some(&v), None)).is_err());
        }
    }

    #[test]
    fn inlier_count_needs_min_inliers() {
        let m = InlierCount::default();
        let v = verification(100, 19, 0.5, Outcome::Verified);
        assert_eq!(m.similarity(&evidence(Some(&v), None)).unwrap(), 0.0);
        let v = verification(100, 20, 0.5, Outcome::Verified);
        assert_eq!(m.similarity(&evidence(Some(&v), None)).unwrap(), 20.0);
        // min_inliers = 0 still gives no edge for zero inliers.
        let v = verification(100, 0, 0.5, Outcome::Verified);
        let m0 = InlierCount { min_inliers: 0 };
        assert_eq!(m0.similarity(&evidence(Some(&v), None)).unwrap(), 0.0);
    }

    #[test]
    fn appearance_counts_tentative_matches_without_geometry() {
        let m = Appearance::default();
        let mut e = evidence(None, None);
        e.tentative = 8;
        assert_eq!(m.similarity(&e).unwrap(), 0.0);
        e.tentative = 9;
        assert_eq!(m.similarity(&e).unwrap(), 9.0);
        let v = Verification::degenerate(9, 1);
        e.verification = Some(&v);
        assert_eq!(m.similarity(&e).unwrap(), 9.0);
    }

    #[test]
    fn all_measures_finite_non_negative_and_monotone_in_inliers() {
        for s in all() {
            for o in [Outcome::Verified, Outcome::Planar, Outcome::TooFewInliers] {
                let mut prev = 0.0;
                for k in 0..=150 {
                    let v = verification(150, k, 0.5, o);
                    let got = s.similarity(&evidence(Some(&v), Some(1.0))).unwrap();
                    assert!(got.is_finite() && got >= 0.0, "{} {k}", s.name());
                    assert!(
                        got >= prev,
                        "{} not monotone at {k}: {got} < {prev}",
                        s.name()
                    );
                    prev = got;
                }
            }
        }
    }

    #[test]
    fn all_measures_symmetric_in_feature_counts() {
        let v = verification(100, 40, 0.5, Outcome::Verified);
        for s in all() {
            let e = evidence(Some(&v), Some(1.0));
            let mut f = e;
            std::mem::swap(&mut f.features_a, &mut f.features_b);
            assert_eq!(s.similarity(&e).unwrap(), s.similarity(&f).unwrap());
        }
    }

    #[test]
    fn non_finite_residuals_do_not_panic() {
        let mut v = verification(50, 30, 0.5, Outcome::Verified);
        v.residuals[0] = f64::NAN;
        v.residuals[1] = f64::INFINITY;
        for s in all() {
            let got = s.similarity(&evidence(Some(&v), Some(1.0))).unwrap();
            assert!(got.is_finite() && got >= 0.0);
        }
    }
}
