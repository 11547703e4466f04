//! Conformance suite for [`Matcher`]: one property function per statement of the trait's contract
//! (oracle: [`knn2_oracle`]), the [`MatcherBounds`] a backend is held to, and the
//! [`matcher_conformance!`](crate::matcher_conformance) macro that turns them into tests.
//!
//! Exact backends must return exactly the oracle's neighbours (ties by the lower train index);
//! approximate backends must reach their stated recall of both nearest neighbours and stay under
//! their stated ratio-test false-accept rate on clustered SIFT-like data ([`MatcherBounds::train`] ×
//! [`MatcherBounds::query`] descriptors, see [`crate::descriptors::recall`]). Every backend must
//! return well-formed neighbours (in range, true distances, first ≤ second, first ≠ second), in
//! query order, deterministically with any thread count, and handle empty and single-descriptor
//! sets. Backends generic over the descriptor type are also checked on a float descriptor, where a
//! non-finite component must be an error.
//!
//! Calls are wrapped in [`catch_unwind`]: a panic is a failed property.

use std::panic::{AssertUnwindSafe, catch_unwind};

use proptest::test_runner::TestCaseError;
use topomap_traits::{Descriptor, MatchParams, Matcher, Neighbors2, Sift};

use crate::descriptors::{
    FloatDescriptor, distance_sq_f64, float_descriptors, knn2_oracle, matching_pair, recall,
    uniform,
};

/// What a matcher promises.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatcherBounds {
    /// Whether the backend is exact (must equal the oracle).
    pub exact: bool,
    /// Smallest recall of both nearest neighbours on the recall set (approximate backends).
    pub min_recall_both: f64,
    /// Largest ratio-test (0.8) false-accept rate on the recall set (approximate backends).
    pub max_false_accepts: f64,
    /// Train descriptors of the recall set.
    pub train: usize,
    /// Query descriptors of the recall set.
    pub query: usize,
}

impl MatcherBounds {
    /// An exact backend.
    pub fn exact() -> Self {
        MatcherBounds {
            exact: true,
            min_recall_both: 1.0,
            max_false_accepts: 0.0,
            train: 2000,
            query: 300,
        }
    }

    /// An approximate backend with the issue's targets: recall of both neighbours ≥ 0.95 and false
    /// accepts ≤ 1 %, measured at 20 000 train descriptors.
    pub fn approximate() -> Self {
        MatcherBounds {
            exact: false,
            min_recall_both: 0.95,
            max_false_accepts: 0.01,
            train: 20_000,
            query: 1000,
        }
    }
}

/// The proptest configuration of the suite ([`crate::config`]).
pub fn config() -> proptest::test_runner::Config {
    crate::config()
}

fn call<D: Descriptor>(
    m: &dyn Matcher<D>,
    query: &[D],
    train: &[D],
) -> Result<Vec<Neighbors2>, TestCaseError> {
    match catch_unwind(AssertUnwindSafe(|| m.knn2(query, train))) {
        Ok(Ok(n)) => Ok(n),
        Ok(Err(e)) => Err(TestCaseError::fail(format!(
            "{}: knn2 failed on valid input ({}×{}): {e}",
            m.name(),
            query.len(),
            train.len()
        ))),
        Err(_) => Err(TestCaseError::fail(format!("{}: knn2 panicked", m.name()))),
    }
}

fn fail(msg: String) -> Result<(), TestCaseError> {
    Err(TestCaseError::fail(msg))
}

/// Checks that `found` is well formed for `query` × `train`: one entry per query, indices in range,
/// reported distances equal the true distances (relative 1e-5), first ≤ second, first ≠ second, a
/// first neighbour whenever `train` is non-empty, and — for exact backends — a second whenever
/// `train` has two or more.
pub fn check_well_formed<D: Descriptor>(
    found: &[Neighbors2],
    query: &[D],
    train: &[D],
    exact: bool,
) -> Result<(), TestCaseError> {
    if found.len() != query.len() {
        return fail(format!(
            "{} results for {} queries",
            found.len(),
            query.len()
        ));
    }
    for (i, (n, q)) in found.iter().zip(query).enumerate() {
        let check = |which: &str, e: Option<(u32, f32)>| -> Result<(), TestCaseError> {
            if let Some((t, d)) = e {
                let Some(td) = train.get(t as usize) else {
                    return fail(format!("query {i}: {which} index {t} out of range"));
                };
                let truth = distance_sq_f64(q, td);
                if !((d as f64 - truth).abs() <= 1e-5 * truth.max(1.0)) {
                    return fail(format!("query {i}: {which} distance {d}, true {truth}"));
                }
            }
            Ok(())
        };
        check("first", n.first)?;
        check("second", n.second)?;
        if !train.is_empty() && n.first.is_none() {
            return fail(format!("query {i}: no neighbour in a non-empty train set"));
        }
        if n.first.is_none() && n.second.is_some() {
            return fail(format!("query {i}: a second neighbour without a first"));
        }
        if exact && train.len() >= 2 && n.second.is_none() {
            return fail(format!("query {i}: no second neighbour"));
        }
        if let (Some(a), Some(b)) = (n.first, n.second) {
            if a.0 == b.0 {
                return fail(format!("query {i}: first and second are both {}", a.0));
            }
            if !(a.1 <= b.1) {
                return fail(format!("query {i}: first {} > second {}", a.1, b.1));
            }
        }
    }
    Ok(())
}

/// Random sizes and data from `seed`: exact backends equal the oracle; every backend is well formed.
pub fn agrees_with_oracle(
    m: &dyn Matcher<Sift>,
    bounds: &MatcherBounds,
    seed: u64,
) -> Result<(), TestCaseError> {
    let n_train = (seed % 700) as usize;
    let n_query = ((seed / 700) % 200) as usize;
    let data = if seed.is_multiple_of(3) {
        // Uniform bytes, and duplicated train descriptors to exercise ties.
        let mut t = uniform(n_train, seed);
        if n_train > 4 {
            let dup = t[1];
            t[n_train / 2] = dup;
            t[n_train - 1] = dup;
        }
        let mut q = uniform(n_query, seed ^ 77);
        if let (Some(q0), Some(&t1)) = (q.first_mut(), t.get(1)) {
            *q0 = t1;
        }
        (q, t)
    } else {
        let p = matching_pair(n_train, n_query, 0.5, seed);
        (p.query, p.train)
    };
    let (query, train) = data;
    let found = call(m, &query, &train)?;
    check_well_formed(&found, &query, &train, bounds.exact)?;
    if bounds.exact {
        let exact = knn2_oracle(&query, &train);
        for (i, (f, e)) in found.iter().zip(&exact).enumerate() {
            if f != e {
                return fail(format!(
                    "{}: query {i} of {}×{}: got {f:?}, exact {e:?}",
                    m.name(),
                    query.len(),
                    train.len()
                ));
            }
        }
    }
    Ok(())
}

/// On clustered SIFT-like data of the bounds' size (half of the queries noisy copies of train
/// descriptors, half fresh): recall of both neighbours on the queries that have a planted match,
/// and ratio-test false accepts over all queries, within the bounds (exact backends: recall 1, no
/// false accepts). The fresh queries are excluded from the recall because synthetic distractors are
/// isotropic in 128-d — the worst case for any projection — whereas real SIFT has low intrinsic
/// dimension; they still count for false accepts, which is what a distractor can cause.
pub fn meets_recall(m: &dyn Matcher<Sift>, bounds: &MatcherBounds) -> Result<(), TestCaseError> {
    let p = matching_pair(bounds.train, bounds.query, 0.5, 0x5EED_0001);
    let found = call(m, &p.query, &p.train)?;
    check_well_formed(&found, &p.query, &p.train, bounds.exact)?;
    let exact = knn2_oracle(&p.query, &p.train);
    // Recall on the queries with a planted match; false accepts over all queries.
    let (mut found_m, mut exact_m) = (Vec::new(), Vec::new());
    for ((f, e), t) in found.iter().zip(&exact).zip(&p.truth) {
        if t.is_some() {
            found_m.push(*f);
            exact_m.push(*e);
        }
    }
    let r = recall(&found_m, &exact_m, topomap_traits::DEFAULT_RATIO);
    let all = recall(&found, &exact, topomap_traits::DEFAULT_RATIO);
    if !(r.both >= bounds.min_recall_both && all.false_accepts <= bounds.max_false_accepts) {
        return fail(format!(
            "{}: recall on matched queries {r:?}, false accepts over all queries {} — outside the bounds {bounds:?}",
            m.name(),
            all.false_accepts
        ));
    }
    Ok(())
}

/// Empty query → empty output; empty train → one empty entry per query; one train descriptor → no
/// second neighbour; one query → one entry.
pub fn empty_and_single_sets(m: &dyn Matcher<Sift>) -> Result<(), TestCaseError> {
    let d = uniform(3, 11);
    if !call(m, &[], &d)?.is_empty() {
        return fail(format!("{}: non-empty output for an empty query", m.name()));
    }
    if !call(m, &[], &[])?.is_empty() {
        return fail(format!("{}: non-empty output for empty sets", m.name()));
    }
    let none = call(m, &d, &[])?;
    if none.len() != 3 || none.iter().any(|n| n.first.is_some() || n.second.is_some()) {
        return fail(format!("{}: empty train gave {none:?}", m.name()));
    }
    let one = call(m, &d, &d[..1])?;
    check_well_formed(&one, &d, &d[..1], true)?;
    if one
        .iter()
        .any(|n| n.first.map(|f| f.0) != Some(0) || n.second.is_some())
    {
        return fail(format!(
            "{}: single train descriptor gave {one:?}",
            m.name()
        ));
    }
    let single = call(m, &d[..1], &d)?;
    check_well_formed(&single, &d[..1], &d, true)?;
    if single[0].first != Some((0, 0.0)) {
        return fail(format!("{}: a descriptor is not its own nearest", m.name()));
    }
    Ok(())
}

/// Same input twice, and in rayon pools of 1 and 2 threads: identical output.
pub fn deterministic(m: &dyn Matcher<Sift>, seed: u64) -> Result<(), TestCaseError> {
    let p = matching_pair(1000, 250, 0.5, seed);
    let a = call(m, &p.query, &p.train)?;
    let b = call(m, &p.query, &p.train)?;
    if a != b {
        return fail(format!("{}: two calls differ", m.name()));
    }
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| TestCaseError::fail(format!("thread pool: {e}")))?;
        let c = pool.install(|| call(m, &p.query, &p.train))?;
        if c != a {
            return fail(format!(
                "{}: output differs with {threads} thread(s)",
                m.name()
            ));
        }
    }
    Ok(())
}

/// `match_descriptors`: strictly ascending query order, every match passes the ratio test with the
/// reported distances, a match exists for every query the knn2 output accepts, and mutual matches
/// are a subset whose train descriptor's nearest query is the query. An invalid ratio is an error.
pub fn ratio_and_mutual_matches(m: &dyn Matcher<Sift>, seed: u64) -> Result<(), TestCaseError> {
    let p = matching_pair(800, 300, 0.6, seed);
    let params = MatchParams::default();
    let run = |params: &MatchParams, q: &[Sift], t: &[Sift]| {
        catch_unwind(AssertUnwindSafe(|| m.match_descriptors(q, t, params)))
            .map_err(|_| TestCaseError::fail(format!("{}: match_descriptors panicked", m.name())))
    };
    let plain = run(&params, &p.query, &p.train)?
        .map_err(|e| TestCaseError::fail(format!("{}: {e}", m.name())))?;
    let knn = call(m, &p.query, &p.train)?;
    let r2 = params.ratio * params.ratio;
    let expected = knn
        .iter()
        .filter(|n| {
            n.first
                .is_some_and(|f| f.1 < r2 * n.second.map_or(f32::INFINITY, |s| s.1))
        })
        .count();
    if plain.len() != expected {
        return fail(format!(
            "{}: {} matches, knn2 accepts {expected}",
            m.name(),
            plain.len()
        ));
    }
    if plain.windows(2).any(|w| w[0].query >= w[1].query) {
        return fail(format!(
            "{}: matches not in ascending query order",
            m.name()
        ));
    }
    if plain
        .iter()
        .any(|x| !(x.distance_sq < r2 * x.second_distance_sq))
    {
        return fail(format!("{}: a match fails the ratio test", m.name()));
    }
    let mutual = run(
        &MatchParams {
            mutual: true,
            ..params
        },
        &p.query,
        &p.train,
    )?
    .map_err(|e| TestCaseError::fail(format!("{}: {e}", m.name())))?;
    let back = call(m, &p.train, &p.query)?;
    for x in &mutual {
        if !plain.contains(x) {
            return fail(format!(
                "{}: mutual match {x:?} is not a ratio match",
                m.name()
            ));
        }
        if back
            .get(x.train as usize)
            .and_then(|n| n.first)
            .map(|f| f.0)
            != Some(x.query)
        {
            return fail(format!("{}: mutual match {x:?} is not mutual", m.name()));
        }
    }
    for bad in [0.0, -1.0, 1.5, f32::NAN] {
        let r = run(
            &MatchParams {
                ratio: bad,
                mutual: false,
            },
            &p.query,
            &p.train,
        )?;
        if r.is_ok() {
            return fail(format!("{}: ratio {bad} accepted", m.name()));
        }
    }
    Ok(())
}

/// Float descriptors: (exact backends) equal to the oracle on grid data with ties; a NaN or infinite
/// component in the query or the train set is an error of kind `NonFinite` or `InvalidParameter`,
/// never a panic or a silent result.
pub fn float_descriptors_and_non_finite(
    m: &dyn Matcher<FloatDescriptor>,
    exact: bool,
    seed: u64,
) -> Result<(), TestCaseError> {
    let train = float_descriptors(300, seed);
    let query = float_descriptors(60, seed ^ 3);
    let found = call(m, &query, &train)?;
    check_well_formed(&found, &query, &train, exact)?;
    if exact {
        let e = knn2_oracle(&query, &train);
        if found != e {
            return fail(format!(
                "{}: float result differs from the oracle",
                m.name()
            ));
        }
    }
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for in_query in [true, false] {
            let (mut q, mut t) = (query.clone(), train.clone());
            if in_query {
                q[7].0[3] = bad;
            } else {
                t[100].0[31] = bad;
            }
            match catch_unwind(AssertUnwindSafe(|| m.knn2(&q, &t))) {
                Err(_) => return fail(format!("{}: panicked on {bad}", m.name())),
                Ok(Ok(_)) => {
                    return fail(format!(
                        "{}: accepted a {bad} component (in the {})",
                        m.name(),
                        if in_query { "query" } else { "train set" }
                    ));
                }
                Ok(Err(e)) => {
                    use topomap_traits::{ErrorKind, HasErrorKind};
                    if !matches!(e.kind(), ErrorKind::NonFinite | ErrorKind::InvalidParameter) {
                        return fail(format!(
                            "{}: {bad} gave error kind {:?}",
                            m.name(),
                            e.kind()
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}

/// Turns the matcher properties into `#[test]`s for one backend.
///
/// `matcher_conformance!(name, expr, bounds)` tests `expr: impl Matcher<Sift>` against the
/// [`MatcherBounds`] `bounds`; add `, float` when the backend also implements
/// `Matcher<FloatDescriptor>` (generic backends), to check float descriptors and non-finite input.
///
/// ```no_run
/// use topomap_conformance::topomap_traits::{Matcher, Neighbors2, Result, Sift};
/// use topomap_conformance::matcher::MatcherBounds;
///
/// struct Mine;
/// impl Matcher<Sift> for Mine {
///     fn name(&self) -> &str { "mine" }
///     fn knn2(&self, q: &[Sift], t: &[Sift]) -> Result<Vec<Neighbors2>> {
///         Ok(topomap_conformance::descriptors::knn2_oracle(q, t))
///     }
/// }
/// topomap_conformance::matcher_conformance!(mine, Mine, MatcherBounds::exact());
/// # fn main() {}
/// ```
#[macro_export]
macro_rules! matcher_conformance {
    (@common $name:ident, $matcher:expr, $bounds:expr, { $($extra:tt)* }) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            #[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
            fn bounds() -> $crate::matcher::MatcherBounds {
                $bounds
            }

            #[test]
            fn meets_recall() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::matcher::meets_recall(&$matcher, &bounds())
            }

            #[test]
            fn empty_and_single_sets() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::matcher::empty_and_single_sets(&$matcher)
            }

            $crate::proptest::proptest! {
                #![proptest_config($crate::matcher::config())]

                #[test]
                fn agrees_with_oracle(seed in ::core::primitive::u64::MIN..::core::primitive::u64::MAX) {
                    $crate::matcher::agrees_with_oracle(&$matcher, &bounds(), seed)?;
                }

                #[test]
                fn ratio_and_mutual_matches(seed in 0u64..1_000_000) {
                    $crate::matcher::ratio_and_mutual_matches(&$matcher, seed)?;
                }
            }

            $crate::proptest::proptest! {
                #![proptest_config($crate::config_with_default_cases(6))]

                #[test]
                fn deterministic(seed in 0u64..1_000_000) {
                    $crate::matcher::deterministic(&$matcher, seed)?;
                }
            }

            $($extra)*
        }
    };
    ($name:ident, $matcher:expr, $bounds:expr, float) => {
        $crate::matcher_conformance!(@common $name, $matcher, $bounds, {
            $crate::proptest::proptest! {
                #![proptest_config($crate::matcher::config())]

                #[test]
                fn float_descriptors_and_non_finite(seed in 0u64..1_000_000) {
                    $crate::matcher::float_descriptors_and_non_finite(&$matcher, bounds().exact, seed)?;
                }
            }
        });
    };
    ($name:ident, $matcher:expr, $bounds:expr $(,)?) => {
        $crate::matcher_conformance!(@common $name, $matcher, $bounds, {});
    };
}

#[cfg(test)]
mod tests {
    use topomap_traits::Result;

    use super::*;

    /// The oracle as a backend: passes everything.
    struct Honest;
    impl<D: Descriptor> Matcher<D> for Honest {
        fn name(&self) -> &str {
            "honest"
        }
        fn knn2(&self, q: &[D], t: &[D]) -> Result<Vec<Neighbors2>> {
            if q.iter().chain(t).any(|d| {
                d.components()
                    .iter()
                    .any(|&c| !Into::<f32>::into(c).is_finite())
            }) {
                return Err(topomap_traits::Error::non_finite("component"));
            }
            Ok(knn2_oracle(q, t))
        }
    }

    crate::matcher_conformance!(honest, Honest, MatcherBounds::exact(), float);

    /// Breaks ties by the higher train index.
    struct LastTie;
    impl Matcher<Sift> for LastTie {
        fn name(&self) -> &str {
            "last-tie"
        }
        fn knn2(&self, q: &[Sift], t: &[Sift]) -> Result<Vec<Neighbors2>> {
            let rev: Vec<Sift> = t.iter().rev().copied().collect();
            let n = t.len() as u32;
            Ok(knn2_oracle(q, &rev)
                .into_iter()
                .map(|x| Neighbors2 {
                    first: x.first.map(|(j, d)| (n - 1 - j, d)),
                    second: x.second.map(|(j, d)| (n - 1 - j, d)),
                })
                .collect())
        }
    }

    /// Never looks at the last train descriptor.
    struct SkipsLast;
    impl Matcher<Sift> for SkipsLast {
        fn name(&self) -> &str {
            "skips-last"
        }
        fn knn2(&self, q: &[Sift], t: &[Sift]) -> Result<Vec<Neighbors2>> {
            Ok(knn2_oracle(q, &t[..t.len().saturating_sub(1)]))
        }
    }

    /// Approximate: searches only the first half of the train set.
    struct HalfSearch;
    impl Matcher<Sift> for HalfSearch {
        fn name(&self) -> &str {
            "half"
        }
        fn knn2(&self, q: &[Sift], t: &[Sift]) -> Result<Vec<Neighbors2>> {
            Ok(knn2_oracle(q, &t[..t.len() / 2]))
        }
    }

    /// Accepts NaN silently (distances computed anyway).
    struct NanBlind;
    impl Matcher<FloatDescriptor> for NanBlind {
        fn name(&self) -> &str {
            "nan-blind"
        }
        fn knn2(&self, q: &[FloatDescriptor], t: &[FloatDescriptor]) -> Result<Vec<Neighbors2>> {
            Ok(knn2_oracle(q, t))
        }
    }

    #[test]
    fn suite_rejects_wrong_tie_breaking() {
        let failed = (0..30u64)
            .map(|s| s * 3 + 2100) // seed % 3 == 0: the data with ties
            .any(|s| agrees_with_oracle(&LastTie, &MatcherBounds::exact(), s).is_err());
        assert!(failed);
    }

    #[test]
    fn suite_rejects_a_skipped_descriptor() {
        let failed = (0..30u64).any(|s| {
            agrees_with_oracle(&SkipsLast, &MatcherBounds::exact(), s * 7919 + 5).is_err()
        });
        assert!(failed);
        assert!(empty_and_single_sets(&SkipsLast).is_err());
    }

    #[test]
    fn suite_rejects_low_recall() {
        let b = MatcherBounds {
            train: 2000,
            query: 200,
            ..MatcherBounds::approximate()
        };
        assert!(meets_recall(&HalfSearch, &b).is_err());
        assert!(meets_recall(&Honest, &b).is_ok());
    }

    #[test]
    fn suite_rejects_silent_nan() {
        assert!(float_descriptors_and_non_finite(&NanBlind, true, 1).is_err());
    }
}
