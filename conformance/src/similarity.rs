//! Conformance suite for [`Similarity`] measures.
//!
//! ## Properties
//!
//! Every check takes a `&dyn Similarity`, draws its evidence from a seed ([`random_case`]) and
//! returns `Err(message)` with the evidence when a property fails. "Valid evidence" is what a
//! pipeline produces: `tentative ≤ min(features_a, features_b)`, one inlier flag per tentative
//! match, a model for every outcome but [`Outcome::Degenerate`], one finite non-negative residual
//! per match when there is a model (none without), and a finite positive σ_global whenever the
//! measure [needs it](Similarity::needs_sigma_global).
//!
//! 1. **Finite and non-negative** ([`finite_non_negative`]): on valid evidence `Ok(S)` with `S`
//!    finite and `≥ 0`, the same bits on a second call.
//! 2. **Symmetric** ([`symmetric`]): swapping the roles of A and B (the feature counts; the
//!    tentative count, inlier mask and residuals of a symmetric verification stay the same) gives
//!    the same `S`.
//! 3. **Zero without verification** ([`zero_without_verification`], [`SimilarityKind::Geometric`]
//!    only): `S = 0` when there is no verification, when it found no model, and when it ended
//!    [`Outcome::Degenerate`] or [`Outcome::TooFewInliers`] (the suite reads "without
//!    verification" as "without a successful verification").
//! 4. **Monotone** ([`monotone`]): for fixed feature counts, tentative count, residuals and outcome,
//!    turning correspondences into inliers one at a time never lowers `S`; for
//!    [`SimilarityKind::Appearance`] measures also: for fixed feature counts and no verification,
//!    more tentative matches never lower `S`.
//! 5. **σ_global honoured** ([`sigma_global_honoured`]): a measure that needs σ_global errors with
//!    [`ErrorKind::InvalidParameter`] when it is `None` (the choice of the existing `binary`
//!    measure); a measure that does not need it gives `Ok` without it and the same value with any
//!    finite non-negative σ.
//! 6. **Bad input never panics** ([`bad_input_never_panics`]): NaN, ±∞ and negative residuals or
//!    σ_global, zero feature counts, more inliers than features, residuals of the wrong length:
//!    `Err` or a finite non-negative `S`, never a panic.
//! 7. **Edge ⇔ S > 0** ([`edge_iff_positive`]): "no edge" is exactly `S = 0` — overwhelming
//!    evidence (1000 features each, 600 matches, 500 verified inliers at 0.1 px, σ = 1) is an edge
//!    (`S > 0`) and no matches at all (no verification) is not (`S = 0`); together with 1 and 3,
//!    `S` never signals "no edge" by a negative or non-finite value.
//! 8. **Count bounds are conservative** ([`may_link_is_conservative`]): whenever valid evidence
//!    gives `S > 0`, [`Similarity::may_link`] of the same counts (without the verification) is
//!    `true` and [`Similarity::min_inliers`] of them is at most the verification's inlier count —
//!    a builder that skips or shortens verifications with them never loses an edge.
//!
//! The [`similarity_conformance!`](crate::similarity_conformance) macro turns them into tests.

use std::panic::{AssertUnwindSafe, catch_unwind};

use nalgebra::Matrix3;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{
    ErrorKind, HasErrorKind, ModelKind, Outcome, PairEvidence, Result, Similarity, TwoViewModel,
    Verification,
};

/// What a measure reads, which decides the properties that apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimilarityKind {
    /// Reads the geometric verification (`binary`, `inlier-ratio`, `inlier-count`): zero without a
    /// successful verification, monotone in the inlier count.
    Geometric,
    /// Reads the tentative matches only (`appearance`): monotone in the inlier count (trivially)
    /// and in the number of tentative matches.
    Appearance,
}

/// Owned evidence about one image pair; [`EvidenceCase::evidence`] borrows it as [`PairEvidence`].
#[derive(Debug, Clone, PartialEq)]
pub struct EvidenceCase {
    /// Features in image A.
    pub features_a: usize,
    /// Features in image B.
    pub features_b: usize,
    /// Tentative matches.
    pub tentative: usize,
    /// The verification, if one ran.
    pub verification: Option<Verification>,
    /// σ_global in pixels.
    pub sigma_global: Option<f64>,
}

impl EvidenceCase {
    /// The evidence as the trait takes it.
    pub fn evidence(&self) -> PairEvidence<'_> {
        PairEvidence {
            features_a: self.features_a,
            features_b: self.features_b,
            tentative: self.tentative,
            verification: self.verification.as_ref(),
            sigma_global: self.sigma_global,
        }
    }

    /// The same pair seen from B: feature counts swapped.
    pub fn swapped(&self) -> EvidenceCase {
        EvidenceCase {
            features_a: self.features_b,
            features_b: self.features_a,
            ..self.clone()
        }
    }
}

/// A placeholder fundamental-matrix model (the measures look only at its presence).
pub fn model() -> TwoViewModel {
    TwoViewModel {
        kind: ModelKind::Fundamental,
        matrix: Matrix3::identity(),
        pose: None,
    }
}

/// A verification with the given inlier mask, residuals and outcome (no model for
/// [`Outcome::Degenerate`], score = number of inliers, significance from
/// [`fixture_log10_nfa`]; half the inliers, rounded down, on the support's largest plane, so the
/// significance off it is that of the other half among the matches off it).
pub fn verification(inliers: Vec<bool>, residuals: Vec<f64>, outcome: Outcome) -> Verification {
    let k = inliers.iter().filter(|&&b| b).count();
    let has_model = outcome != Outcome::Degenerate;
    Verification {
        model: has_model.then(model),
        log10_nfa: has_model.then(|| fixture_log10_nfa(inliers.len(), k)),
        log10_nfa_off_plane: has_model.then(|| fixture_log10_nfa(inliers.len() - k / 2, k - k / 2)),
        parallax: None,
        inliers,
        residuals,
        score: k as f64,
        iterations: 100,
        outcome,
    }
}

/// The a-contrario significance a 7-point fundamental matrix with `k` of `n` matches within 1 px
/// would have in a 1000 × 1000 image (`α = 2 · 1414 / 10⁶`): `min_{8 ≤ j ≤ k} log10 (n − 7) ·
/// C(n, j) · C(j, 7) · α^(j − 7)`, the number of false alarms of `topomap_robust::acontrario`
/// (non-increasing in `k`; `+∞` for `k ≤ 7`).
pub fn fixture_log10_nfa(n: usize, k: usize) -> f64 {
    const S: usize = 7;
    if k <= S || n <= S {
        return f64::INFINITY;
    }
    let alpha = (2.0 * 1414.0 / 1e6f64).log10();
    let lf: Vec<f64> = std::iter::once(0.0)
        .chain((1..=n).scan(0.0, |acc, i| {
            *acc += (i as f64).log10();
            Some(*acc)
        }))
        .collect();
    let choose = |a: usize, b: usize| lf[a] - lf[b] - lf[a - b];
    let tests = ((n - S) as f64).log10();
    (S + 1..=k.min(n))
        .map(|j| tests + choose(n, j) + choose(j, S) + (j - S) as f64 * alpha)
        .fold(f64::INFINITY, f64::min)
}

const OUTCOMES: [Outcome; 5] = [
    Outcome::Verified,
    Outcome::Planar,
    Outcome::PureRotation,
    Outcome::TooFewInliers,
    Outcome::Degenerate,
];

/// Valid evidence from `seed` (see the module docs): feature counts 0 to 2000 (0 one time in 20),
/// up to 400 tentative matches, no verification one time in five, otherwise a random outcome, a
/// random number of inliers with residuals uniform in [0, 4σ] (outliers in [0, 100] px), σ in
/// [0.3, 3] px; σ_global present when `needs_sigma` (else half of the time).
pub fn random_case(seed: u64, needs_sigma: bool) -> EvidenceCase {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut features = || {
        if rng.random_range(0..20) == 0 {
            0
        } else {
            rng.random_range(1..=2000usize)
        }
    };
    let (features_a, features_b) = (features(), features());
    let tentative = rng.random_range(0..=features_a.min(features_b).min(400));
    let sigma: f64 = rng.random_range(0.3..=3.0);
    let verification = if rng.random_range(0..5) == 0 {
        None
    } else {
        let outcome = OUTCOMES[rng.random_range(0..OUTCOMES.len())];
        if outcome == Outcome::Degenerate {
            Some(Verification::degenerate(tentative, 100))
        } else {
            let k = rng.random_range(0..=tentative);
            let mut inliers: Vec<bool> = (0..tentative).map(|i| i < k).collect();
            inliers.shuffle(&mut rng);
            let residuals = inliers
                .iter()
                .map(|&b| {
                    if b {
                        rng.random_range(0.0..=4.0 * sigma)
                    } else {
                        rng.random_range(0.0..=100.0)
                    }
                })
                .collect();
            Some(verification(inliers, residuals, outcome))
        }
    };
    let sigma_global = (needs_sigma || rng.random::<bool>()).then_some(sigma);
    EvidenceCase {
        features_a,
        features_b,
        tentative,
        verification,
        sigma_global,
    }
}

fn short(c: &EvidenceCase) -> String {
    match &c.verification {
        None => format!(
            "features {}/{}, tentative {}, no verification, σ {:?}",
            c.features_a, c.features_b, c.tentative, c.sigma_global
        ),
        Some(v) => format!(
            "features {}/{}, tentative {}, {:?} with {} inliers (model: {}), σ {:?}, residuals {:?}",
            c.features_a,
            c.features_b,
            c.tentative,
            v.outcome,
            v.n_inliers(),
            v.model.is_some(),
            c.sigma_global,
            v.residuals
        ),
    }
}

/// Runs the measure, turning a panic into `Err(msg)`.
fn run(s: &dyn Similarity, c: &EvidenceCase) -> std::result::Result<Result<f64>, String> {
    catch_unwind(AssertUnwindSafe(|| s.similarity(&c.evidence())))
        .map_err(|_| format!("{}: panicked on {}", s.name(), short(c)))
}

/// Runs the measure and requires a finite non-negative `Ok`.
fn value(s: &dyn Similarity, c: &EvidenceCase) -> std::result::Result<f64, String> {
    match run(s, c)? {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!("{}: S = {v} on {}", s.name(), short(c))),
        Err(e) => Err(format!(
            "{}: failed on valid evidence ({}): {e}",
            s.name(),
            short(c)
        )),
    }
}

/// Property 1: finite, non-negative and reproducible on the valid evidence of `seed`.
///
/// Errors: a message naming the violated property and the evidence.
pub fn finite_non_negative(s: &dyn Similarity, seed: u64) -> std::result::Result<(), String> {
    let c = random_case(seed, s.needs_sigma_global());
    let v = value(s, &c)?;
    let again = value(s, &c)?;
    if v.to_bits() != again.to_bits() {
        return Err(format!(
            "{}: two calls give {v} and {again} on {}",
            s.name(),
            short(&c)
        ));
    }
    Ok(())
}

/// Property 2: the same `S` for the evidence of `seed` and its [swap](EvidenceCase::swapped).
///
/// Errors: a message naming the violated property and the evidence.
pub fn symmetric(s: &dyn Similarity, seed: u64) -> std::result::Result<(), String> {
    let c = random_case(seed, s.needs_sigma_global());
    let (ab, ba) = (value(s, &c)?, value(s, &c.swapped())?);
    if (ab - ba).abs() > 1e-12 * ab.abs().max(ba.abs()).max(1.0) {
        return Err(format!(
            "{}: S(A, B) = {ab} but S(B, A) = {ba} on {}",
            s.name(),
            short(&c)
        ));
    }
    Ok(())
}

/// Property 3 (geometric measures; nothing to check for [`SimilarityKind::Appearance`]): the
/// evidence of `seed` without verification, with a degenerate one, with its outcome replaced by
/// [`Outcome::TooFewInliers`], and with its model removed, gives `S = 0`.
///
/// Errors: a message naming the violated property and the evidence.
pub fn zero_without_verification(
    s: &dyn Similarity,
    kind: SimilarityKind,
    seed: u64,
) -> std::result::Result<(), String> {
    if kind == SimilarityKind::Appearance {
        return Ok(());
    }
    let mut c = random_case(seed, s.needs_sigma_global());
    // Plenty of inliers with small residuals, so that only the missing verification makes S = 0.
    let strong = verification(
        vec![true; c.tentative],
        vec![0.0; c.tentative],
        Outcome::Verified,
    );
    let mut variants = Vec::new();
    c.verification = None;
    variants.push(c.clone());
    c.verification = Some(Verification::degenerate(c.tentative, 100));
    variants.push(c.clone());
    let mut v = strong.clone();
    v.outcome = Outcome::TooFewInliers;
    c.verification = Some(v);
    variants.push(c.clone());
    let mut v = strong;
    v.model = None;
    c.verification = Some(v);
    variants.push(c);
    for c in &variants {
        let got = value(s, c)?;
        if got != 0.0 {
            return Err(format!(
                "{}: S = {got} without a successful verification ({})",
                s.name(),
                short(c)
            ));
        }
    }
    Ok(())
}

/// Property 4: for the evidence of `seed` (any outcome with a model), turning its tentative
/// matches into inliers one at a time in random order (residuals fixed) never lowers `S`; for
/// [`SimilarityKind::Appearance`], raising the tentative count from 0 to `min(features)` (at most
/// 300, no verification) never lowers `S`.
///
/// Errors: a message naming the violated property and the evidence.
pub fn monotone(
    s: &dyn Similarity,
    kind: SimilarityKind,
    seed: u64,
) -> std::result::Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x40D0);
    let mut c = random_case(seed, s.needs_sigma_global());
    let n = c.tentative;
    let sigma = c.sigma_global.unwrap_or(1.0);
    let residuals: Vec<f64> = (0..n)
        .map(|_| rng.random_range(0.0..=4.0 * sigma))
        .collect();
    let outcome = OUTCOMES[rng.random_range(0..OUTCOMES.len() - 1)]; // all but Degenerate
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng);
    let mut inliers = vec![false; n];
    c.verification = Some(verification(inliers.clone(), residuals.clone(), outcome));
    let mut prev = value(s, &c)?;
    for &i in &order {
        inliers[i] = true;
        c.verification = Some(verification(inliers.clone(), residuals.clone(), outcome));
        let got = value(s, &c)?;
        if got < prev {
            return Err(format!(
                "{}: one more inlier lowered S from {prev} to {got} ({})",
                s.name(),
                short(&c)
            ));
        }
        prev = got;
    }
    if kind == SimilarityKind::Appearance {
        c.verification = None;
        let mut prev = 0.0;
        for t in 0..=c.features_a.min(c.features_b).min(300) {
            c.tentative = t;
            let got = value(s, &c)?;
            if got < prev {
                return Err(format!(
                    "{}: one more tentative match lowered S from {prev} to {got} ({})",
                    s.name(),
                    short(&c)
                ));
            }
            prev = got;
        }
    }
    Ok(())
}

/// Property 5 on the evidence of `seed`: needing σ_global, `None` is an
/// [`ErrorKind::InvalidParameter`] error; not needing it, `None` and σ ∈ {0, 0.5, 1, 7.3, 1e6}
/// all give the same `Ok`.
///
/// Errors: a message naming the violated property and the evidence.
pub fn sigma_global_honoured(s: &dyn Similarity, seed: u64) -> std::result::Result<(), String> {
    let mut c = random_case(seed, true);
    if s.needs_sigma_global() {
        c.sigma_global = None;
        return match run(s, &c)? {
            Err(e) if e.kind() == ErrorKind::InvalidParameter => Ok(()),
            Err(e) => Err(format!(
                "{}: needs σ_global, None gave {:?} error, expected InvalidParameter: {e}",
                s.name(),
                e.kind()
            )),
            Ok(v) => Err(format!(
                "{}: needs σ_global but gave S = {v} without it ({})",
                s.name(),
                short(&c)
            )),
        };
    }
    c.sigma_global = None;
    let base = value(s, &c)?;
    for sigma in [0.0, 0.5, 1.0, 7.3, 1e6] {
        c.sigma_global = Some(sigma);
        let got = value(s, &c)?;
        if got.to_bits() != base.to_bits() {
            return Err(format!(
                "{}: does not need σ_global but S = {base} without it and {got} with σ = {sigma} ({})",
                s.name(),
                short(&c)
            ));
        }
    }
    Ok(())
}

/// Property 6: the evidence of `seed` corrupted (non-finite or negative residuals and σ_global,
/// zero feature counts, more inliers than features, residuals of the wrong length) gives `Err` or a
/// finite non-negative `S`, never a panic.
///
/// Errors: a message naming the violated property and the evidence.
pub fn bad_input_never_panics(s: &dyn Similarity, seed: u64) -> std::result::Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xBAD);
    let base = random_case(seed, s.needs_sigma_global());
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, -0.0];
    let mut cases = Vec::new();
    for &x in &bad {
        let mut c = base.clone();
        c.sigma_global = Some(x);
        cases.push(c);
        let mut c = base.clone();
        if let Some(v) = &mut c.verification
            && !v.residuals.is_empty()
        {
            let i = rng.random_range(0..v.residuals.len());
            v.residuals[i] = x;
            if let Some(flag) = v.inliers.get_mut(i) {
                *flag = true;
            }
        }
        cases.push(c);
    }
    let mut c = base.clone();
    c.features_a = 0;
    c.features_b = 0;
    cases.push(c);
    let mut c = base.clone();
    c.features_a = 1;
    c.tentative = 50;
    c.verification = Some(verification(
        vec![true; 50],
        vec![0.1; 50],
        Outcome::Verified,
    ));
    cases.push(c);
    let mut c = base.clone();
    c.verification = Some(verification(
        vec![true; 30],
        vec![0.1; 7],
        Outcome::Verified,
    ));
    cases.push(c);
    let mut c = base;
    c.verification = Some(verification(vec![true; 5], vec![0.1; 40], Outcome::Planar));
    cases.push(c);
    for c in &cases {
        if let Ok(v) = run(s, c)?
            && !(v.is_finite() && v >= 0.0)
        {
            return Err(format!("{}: S = {v} on bad input {}", s.name(), short(c)));
        }
    }
    Ok(())
}

/// Property 7: overwhelming evidence is an edge (`S > 0`), no matches is none (`S = 0`).
///
/// Errors: a message naming the violated property and the evidence.
pub fn edge_iff_positive(s: &dyn Similarity) -> std::result::Result<(), String> {
    let inliers: Vec<bool> = (0..600).map(|i| i < 500).collect();
    let residuals: Vec<f64> = (0..600).map(|i| if i < 500 { 0.1 } else { 50.0 }).collect();
    let strong = EvidenceCase {
        features_a: 1000,
        features_b: 1000,
        tentative: 600,
        verification: Some(verification(inliers, residuals, Outcome::Verified)),
        sigma_global: Some(1.0),
    };
    let v = value(s, &strong)?;
    if v <= 0.0 {
        return Err(format!(
            "{}: S = {v}, no edge, on overwhelming evidence ({})",
            s.name(),
            short(&strong)
        ));
    }
    let none = EvidenceCase {
        tentative: 0,
        verification: None,
        ..strong
    };
    let v = value(s, &none)?;
    if v != 0.0 {
        return Err(format!(
            "{}: S = {v} for a pair without any match ({})",
            s.name(),
            short(&none)
        ));
    }
    Ok(())
}

/// Property 8: `S > 0` on the valid evidence of `seed` implies `may_link` on its counts and
/// `min_inliers` of them at most its inlier count.
///
/// Errors: a message naming the violated property and the evidence.
pub fn may_link_is_conservative(s: &dyn Similarity, seed: u64) -> std::result::Result<(), String> {
    let c = random_case(seed, s.needs_sigma_global());
    let v = value(s, &c)?;
    let counts = EvidenceCase {
        verification: None,
        ..c.clone()
    };
    let may = catch_unwind(AssertUnwindSafe(|| s.may_link(&counts.evidence())))
        .map_err(|_| format!("{}: may_link panicked on {}", s.name(), short(&counts)))?;
    if v > 0.0 && !may {
        return Err(format!(
            "{}: S = {v} but may_link says no edge is possible for {}",
            s.name(),
            short(&c)
        ));
    }
    let need = catch_unwind(AssertUnwindSafe(|| s.min_inliers(&counts.evidence())))
        .map_err(|_| format!("{}: min_inliers panicked on {}", s.name(), short(&counts)))?;
    let have = c.verification.as_ref().map_or(0, Verification::n_inliers);
    if v > 0.0 && need > have {
        return Err(format!(
            "{}: S = {v} with {have} inliers, but min_inliers says {need} are needed, for {}",
            s.name(),
            short(&c)
        ));
    }
    Ok(())
}

/// Turns the similarity properties into tests: `similarity_conformance!(name, expr, kind)` with
/// `expr: impl Similarity` (evaluated once per check) and `kind` a [`SimilarityKind`].
///
/// Expands to a module `name` with an `edge_iff_positive` test and proptest properties
/// `finite_non_negative`, `symmetric`, `zero_without_verification`, `monotone`,
/// `sigma_global_honoured`, `bad_input_never_panics` and `may_link_is_conservative` over a seed, with
/// [`config_with_default_cases`](crate::config_with_default_cases)`(128)` (the checks are cheap;
/// `PROPTEST_CASES` overrides).
#[macro_export]
macro_rules! similarity_conformance {
    ($name:ident, $measure:expr, $kind:expr $(,)?) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            #[test]
            fn edge_iff_positive() -> ::core::result::Result<(), ::std::string::String> {
                $crate::similarity::edge_iff_positive(&$measure)
            }

            $crate::proptest::proptest! {
                #![proptest_config($crate::config_with_default_cases(128))]

                #[test]
                fn finite_non_negative(seed in 0u64..1_000_000) {
                    $crate::similarity::finite_non_negative(&$measure, seed)
                        .map_err($crate::proptest::test_runner::TestCaseError::fail)?;
                }

                #[test]
                fn symmetric(seed in 0u64..1_000_000) {
                    $crate::similarity::symmetric(&$measure, seed)
                        .map_err($crate::proptest::test_runner::TestCaseError::fail)?;
                }

                #[test]
                fn zero_without_verification(seed in 0u64..1_000_000) {
                    $crate::similarity::zero_without_verification(&$measure, $kind, seed)
                        .map_err($crate::proptest::test_runner::TestCaseError::fail)?;
                }

                #[test]
                fn monotone(seed in 0u64..1_000_000) {
                    $crate::similarity::monotone(&$measure, $kind, seed)
                        .map_err($crate::proptest::test_runner::TestCaseError::fail)?;
                }

                #[test]
                fn sigma_global_honoured(seed in 0u64..1_000_000) {
                    $crate::similarity::sigma_global_honoured(&$measure, seed)
                        .map_err($crate::proptest::test_runner::TestCaseError::fail)?;
                }

                #[test]
                fn bad_input_never_panics(seed in 0u64..1_000_000) {
                    $crate::similarity::bad_input_never_panics(&$measure, seed)
                        .map_err($crate::proptest::test_runner::TestCaseError::fail)?;
                }

                #[test]
                fn may_link_is_conservative(seed in 0u64..1_000_000) {
                    $crate::similarity::may_link_is_conservative(&$measure, seed)
                        .map_err($crate::proptest::test_runner::TestCaseError::fail)?;
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use topomap_traits::Error;

    use super::*;

    fn usable<'a>(e: &PairEvidence<'a>) -> Option<&'a Verification> {
        let v = e.verification?;
        v.model.as_ref()?;
        matches!(
            v.outcome,
            Outcome::Verified | Outcome::Planar | Outcome::PureRotation
        )
        .then_some(v)
    }

    /// How a [`Measure`] behaves.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum M {
        /// Honest: inliers of a usable verification, ≥ 10.
        Count,
        /// Honest: tentative matches.
        Tentative,
        /// Honest: 1 when more than 8 inliers lie within 2.5 σ_global, which it needs.
        Binary,
        /// −1 for an odd number of tentative matches.
        Negative,
        /// inliers / features_a.
        Asymmetric,
        /// 1 / (1 + inliers) when there are inliers.
        NonMonotone,
        /// inliers / min(features) without the zero check (NaN or ∞ on zero features).
        Nan,
        /// Geometric but counts tentative matches without a verification.
        NotZeroWithout,
        /// Honest count, but `may_link` rules out pairs with fewer than 100 tentative matches.
        SkipsTooMuch,
        /// Honest count, but `min_inliers` claims 50 are needed.
        DemandsTooMuch,
        /// Needs σ_global but defaults it to 1.
        DefaultsSigma,
        /// Says it does not need σ_global but scales by it.
        UsesSigmaSecretly,
        /// Sorts residuals with `partial_cmp().unwrap()`.
        PanicsOnNan,
    }

    #[derive(Debug)]
    struct Measure(M);

    impl Similarity for Measure {
        fn name(&self) -> &str {
            "test-measure"
        }
        fn needs_sigma_global(&self) -> bool {
            matches!(self.0, M::Binary | M::DefaultsSigma)
        }
        fn may_link(&self, e: &PairEvidence<'_>) -> bool {
            match self.0 {
                M::Count => e.tentative >= 10,
                M::SkipsTooMuch => e.tentative >= 100,
                _ => true,
            }
        }
        fn min_inliers(&self, _: &PairEvidence<'_>) -> usize {
            match self.0 {
                M::Count => 10,
                M::DemandsTooMuch => 50,
                _ => 0,
            }
        }
        fn similarity(&self, e: &PairEvidence<'_>) -> Result<f64> {
            let inl = usable(e).map_or(0, Verification::n_inliers) as f64;
            Ok(match self.0 {
                M::Count | M::SkipsTooMuch | M::DemandsTooMuch => {
                    if inl >= 10.0 {
                        inl
                    } else {
                        0.0
                    }
                }
                M::Tentative => e.tentative as f64,
                M::Binary | M::DefaultsSigma => {
                    let sigma = match (self.0, e.sigma_global) {
                        (_, Some(s)) if s.is_finite() && s >= 0.0 => s,
                        (M::DefaultsSigma, _) => 1.0,
                        _ => return Err(Error::invalid("needs a valid sigma_global")),
                    };
                    let n = usable(e).map_or(0, |v| {
                        v.inliers
                            .iter()
                            .zip(&v.residuals)
                            .filter(|(b, r)| **b && r.abs() <= 2.5 * sigma)
                            .count()
                    });
                    if n > 8 { 1.0 } else { 0.0 }
                }
                M::Negative => {
                    if e.tentative % 2 == 1 {
                        -1.0
                    } else {
                        0.0
                    }
                }
                M::Asymmetric => {
                    if e.features_a == 0 {
                        0.0
                    } else {
                        inl / e.features_a as f64
                    }
                }
                M::NonMonotone => {
                    if inl > 0.0 {
                        1.0 / (1.0 + inl)
                    } else {
                        0.0
                    }
                }
                M::Nan => inl / e.features_a.min(e.features_b) as f64,
                M::NotZeroWithout => match usable(e) {
                    Some(v) => v.n_inliers() as f64,
                    None => e.tentative as f64,
                },
                M::UsesSigmaSecretly => inl * e.sigma_global.map_or(1.0, |s| s.abs().min(2.0)),
                M::PanicsOnNan => {
                    if let Some(v) = usable(e) {
                        let mut r = v.residuals.clone();
                        r.sort_by(|a, b| a.partial_cmp(b).unwrap());
                    }
                    inl
                }
            })
        }
    }

    crate::similarity_conformance!(count, Measure(M::Count), SimilarityKind::Geometric);
    crate::similarity_conformance!(tentative, Measure(M::Tentative), SimilarityKind::Appearance);
    crate::similarity_conformance!(binary, Measure(M::Binary), SimilarityKind::Geometric);

    fn fails(m: M, kind: SimilarityKind) -> bool {
        let s = Measure(m);
        edge_iff_positive(&s).is_err()
            || (0..200u64).any(|seed| {
                finite_non_negative(&s, seed).is_err()
                    || symmetric(&s, seed).is_err()
                    || zero_without_verification(&s, kind, seed).is_err()
                    || monotone(&s, kind, seed).is_err()
                    || sigma_global_honoured(&s, seed).is_err()
                    || bad_input_never_panics(&s, seed).is_err()
                    || may_link_is_conservative(&s, seed).is_err()
            })
    }

    #[test]
    fn random_cases_are_valid_evidence() {
        for seed in 0..300 {
            let c = random_case(seed, true);
            assert!(c.tentative <= c.features_a.min(c.features_b));
            assert!(c.sigma_global.is_some_and(|s| s > 0.0));
            if let Some(v) = &c.verification {
                assert_eq!(v.inliers.len(), c.tentative);
                assert_eq!(v.model.is_some(), v.outcome != Outcome::Degenerate);
                assert!(v.model.is_none() || v.residuals.len() == c.tentative);
                assert!(v.residuals.iter().all(|r| r.is_finite() && *r >= 0.0));
            }
        }
    }

    #[test]
    fn suite_rejects_negative_values() {
        let e = (0..50u64)
            .find_map(|s| finite_non_negative(&Measure(M::Negative), s).err())
            .unwrap();
        assert!(e.contains("S = -1"), "{e}");
    }

    #[test]
    fn suite_rejects_asymmetry() {
        assert!((0..50u64).any(|s| symmetric(&Measure(M::Asymmetric), s).is_err()));
    }

    #[test]
    fn suite_rejects_non_monotone() {
        let s = Measure(M::NonMonotone);
        assert!((0..50u64).any(|seed| monotone(&s, SimilarityKind::Geometric, seed).is_err()));
    }

    #[test]
    fn suite_rejects_nan() {
        let s = Measure(M::Nan);
        assert!((0..200u64).any(|seed| finite_non_negative(&s, seed).is_err()));
        assert!((0..20u64).all(|seed| bad_input_never_panics(&s, seed).is_err()));
    }

    #[test]
    fn suite_rejects_non_zero_without_verification() {
        let s = Measure(M::NotZeroWithout);
        assert!((0..50u64).any(|seed| {
            zero_without_verification(&s, SimilarityKind::Geometric, seed).is_err()
        }));
        // The same measure passes as an appearance measure there.
        assert!((0..50u64).all(|seed| {
            zero_without_verification(&s, SimilarityKind::Appearance, seed).is_ok()
        }));
    }

    #[test]
    fn suite_rejects_sigma_mishandling() {
        for m in [M::DefaultsSigma, M::UsesSigmaSecretly] {
            assert!(
                (0..50u64).any(|seed| sigma_global_honoured(&Measure(m), seed).is_err()),
                "{m:?}"
            );
        }
    }

    #[test]
    fn suite_rejects_a_panic() {
        let e = (0..50u64)
            .find_map(|s| bad_input_never_panics(&Measure(M::PanicsOnNan), s).err())
            .unwrap();
        assert!(e.contains("panicked"), "{e}");
    }

    #[test]
    fn kind_decides_whether_zero_without_verification_applies() {
        // A tentative-count measure is not geometric; as geometric it is caught.
        assert!(fails(M::Tentative, SimilarityKind::Geometric));
        assert!(!fails(M::Tentative, SimilarityKind::Appearance));
    }

    #[test]
    fn every_broken_measure_is_caught() {
        for m in [
            M::Negative,
            M::Asymmetric,
            M::NonMonotone,
            M::Nan,
            M::NotZeroWithout,
            M::DefaultsSigma,
            M::UsesSigmaSecretly,
            M::PanicsOnNan,
            M::SkipsTooMuch,
            M::DemandsTooMuch,
        ] {
            assert!(
                fails(m, SimilarityKind::Geometric),
                "{m:?} passes the suite"
            );
        }
        for m in [M::Count, M::Binary] {
            assert!(
                !fails(m, SimilarityKind::Geometric),
                "{m:?} fails the suite"
            );
        }
    }
}
