//! Conformance suite for [`ImageIndex`]: one property function per statement of the trait's
//! contract, a seeded synthetic image [`Collection`], and the
//! [`index_conformance!`](crate::index_conformance) macro that turns them into tests.
//!
//! Properties: a stored image queried with its own features ranks first, and queried while
//! excluded it finds its neighbours; insertion order does not
//! change the results (scores equal within 1e-5 relative); removed images never come back; results
//! are sorted by descending score, ties by ascending id, at most `k` long; inserting an existing id
//! is an error; correspondences index real features; queries running on other threads while one
//! thread inserts see well-formed results; and, for indexes with a file format
//! ([`Persistence`]), save → load gives identical results while every truncation and corruption of
//! the file is an error.
//!
//! Calls are wrapped in [`catch_unwind`]: a panic is a failed property.

use std::panic::{AssertUnwindSafe, catch_unwind};

use proptest::test_runner::TestCaseError;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Candidate, FeatureSet, ImageId, ImageIndex, Keypoint, Result, Sift};

use crate::descriptors::{centres, perturb};

/// A synthetic image collection: images along a path, each seeing a window of shared landmarks
/// (noisy copies of SIFT-like descriptors) plus its own clutter, so neighbouring images overlap and
/// distant ones do not.
#[derive(Debug, Clone)]
pub struct Collection {
    /// `(id, features)` per image; ids are not contiguous (they start at 1000 and step by 7).
    pub images: Vec<(ImageId, FeatureSet<Sift>)>,
    /// Descriptors of all images together (a training sample for vocabularies or projections).
    pub sample: Vec<Sift>,
}

/// A [`Collection`] of `n_images` images with about `features` features each.
pub fn collection(n_images: usize, features: usize, seed: u64) -> Collection {
    let step = (features / 4).max(1);
    let window = (features * 2 / 3).max(1);
    let n_landmarks = step * n_images + window;
    let landmarks = centres(n_landmarks, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1D3A);
    let mut images = Vec::with_capacity(n_images);
    let mut sample = Vec::new();
    for i in 0..n_images {
        let mut keypoints = Vec::with_capacity(features);
        let mut descriptors = Vec::with_capacity(features);
        let clutter = centres(features - window.min(features), seed ^ (i as u64 + 1) << 20);
        let seen = landmarks[i * step..i * step + window.min(features)].iter();
        for d in seen.chain(clutter.iter()) {
            descriptors.push(perturb(d, 5.0, &mut rng));
            keypoints.push(Keypoint {
                x: rng.random_range(0.0..640.0),
                y: rng.random_range(0.0..480.0),
                scale: rng.random_range(1.6..12.0),
                orientation: rng.random_range(-3.1..3.1),
                response: rng.random_range(0.01..0.1),
                octave: 0,
            });
        }
        sample.extend_from_slice(&descriptors);
        // The constructor's only error is a length mismatch, which cannot happen here.
        if let Ok(set) = FeatureSet::new(keypoints, descriptors) {
            images.push((1000 + 7 * i as ImageId, set));
        }
    }
    Collection { images, sample }
}

/// The collection of the deterministic properties: 40 images of 150 features.
pub fn standard_collection() -> Collection {
    collection(40, 150, 0x1DE8_0001)
}

/// Save and load functions of an index with a file format.
pub struct Persistence<I> {
    /// Serializes the index.
    pub save: fn(&I) -> Result<Vec<u8>>,
    /// Loads an index saved by `save`; the collection is the one the index was made from (for
    /// indexes bound to a vocabulary trained on it).
    pub load: fn(&[u8], &Collection) -> Result<I>,
}

fn fail<T>(msg: String) -> Result<T, TestCaseError> {
    Err(TestCaseError::fail(msg))
}

fn guard<T>(name: &str, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T, TestCaseError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => fail(format!("{name}: {what} failed: {e}")),
        Err(_) => fail(format!("{name}: {what} panicked")),
    }
}

fn insert_all(
    index: &dyn ImageIndex<Sift>,
    images: &[(ImageId, FeatureSet<Sift>)],
) -> Result<(), TestCaseError> {
    for (id, f) in images {
        guard(index.name(), &format!("insert {id}"), || {
            index.insert(*id, f)
        })?;
    }
    Ok(())
}

/// Checks sorting (descending score, ties by ascending id), length ≤ k, finite scores, known ids,
/// and correspondence indices in range.
pub fn check_well_formed(
    out: &[Candidate],
    k: usize,
    query: &FeatureSet<Sift>,
    collection: &Collection,
) -> Result<(), TestCaseError> {
    if out.len() > k {
        return fail(format!("{} candidates for k = {k}", out.len()));
    }
    for w in out.windows(2) {
        let ordered =
            w[0].score > w[1].score || (w[0].score == w[1].score && w[0].image < w[1].image);
        if !ordered {
            return fail(format!(
                "not sorted: ({}, {}) before ({}, {})",
                w[0].image, w[0].score, w[1].image, w[1].score
            ));
        }
    }
    for c in out {
        if !c.score.is_finite() {
            return fail(format!("image {}: score {}", c.image, c.score));
        }
        let Some((_, stored)) = collection.images.iter().find(|(id, _)| *id == c.image) else {
            return fail(format!("unknown image id {}", c.image));
        };
        if let Some(&(q, s)) = c
            .correspondences
            .iter()
            .find(|&&(q, s)| q as usize >= query.len() || s as usize >= stored.len())
        {
            return fail(format!(
                "image {}: correspondence ({q}, {s}) out of range",
                c.image
            ));
        }
    }
    Ok(())
}

/// Every stored image, queried with its own features, ranks first.
pub fn self_query_ranks_first(
    index: &dyn ImageIndex<Sift>,
    collection: &Collection,
) -> Result<(), TestCaseError> {
    insert_all(index, &collection.images)?;
    if index.len() != collection.images.len() {
        return fail(format!(
            "{}: len {} after {} inserts",
            index.name(),
            index.len(),
            collection.images.len()
        ));
    }
    for (id, f) in &collection.images {
        let out = guard(index.name(), "query", || index.query(f, 5))?;
        check_well_formed(&out, 5, f, collection)?;
        if out.first().map(|c| c.image) != Some(*id) {
            return fail(format!(
                "{}: image {id} queried with itself ranks {:?}",
                index.name(),
                out.iter().map(|c| (c.image, c.score)).collect::<Vec<_>>()
            ));
        }
    }
    Ok(())
}

/// Two indexes filled in different orders (a seeded permutation) give the same results: the same
/// ids with scores equal within 1e-5 relative (ids may swap only between such equal scores).
pub fn insertion_order_irrelevant(
    a: &dyn ImageIndex<Sift>,
    b: &dyn ImageIndex<Sift>,
    collection: &Collection,
    seed: u64,
) -> Result<(), TestCaseError> {
    insert_all(a, &collection.images)?;
    let mut shuffled = collection.images.clone();
    shuffled.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    insert_all(b, &shuffled)?;
    let close = |x: f32, y: f32| (x - y).abs() <= 1e-5 * x.abs().max(y.abs()).max(1.0);
    for (id, f) in collection.images.iter().step_by(3) {
        let ra = guard(a.name(), "query", || a.query(f, 8))?;
        let rb = guard(b.name(), "query", || b.query(f, 8))?;
        if ra.len() != rb.len() {
            return fail(format!(
                "{}: query {id}: {} vs {} results",
                a.name(),
                ra.len(),
                rb.len()
            ));
        }
        for (x, y) in ra.iter().zip(&rb) {
            if !close(x.score, y.score) {
                return fail(format!(
                    "{}: query {id}: score {} vs {} at the same rank (ids {} / {})",
                    a.name(),
                    x.score,
                    y.score,
                    x.image,
                    y.image
                ));
            }
            if x.image != y.image {
                let other = rb.iter().find(|c| c.image == x.image);
                if other.is_some_and(|o| !close(o.score, x.score))
                    || (other.is_none() && !close(rb.last().map_or(f32::NAN, |c| c.score), x.score))
                {
                    return fail(format!(
                        "{}: query {id}: image {} ranks differently",
                        a.name(),
                        x.image
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Removed images never appear (and `len`, `remove`'s return value and re-insertion behave); the
/// survivors still find themselves.
pub fn removed_never_return(
    index: &dyn ImageIndex<Sift>,
    collection: &Collection,
    seed: u64,
) -> Result<(), TestCaseError> {
    insert_all(index, &collection.images)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let removed: Vec<ImageId> = collection
        .images
        .iter()
        .filter(|_| rng.random::<f64>() < 0.4)
        .map(|(id, _)| *id)
        .collect();
    for id in &removed {
        if !guard(index.name(), "remove", || index.remove(*id))? {
            return fail(format!(
                "{}: remove({id}) of a stored image returned false",
                index.name()
            ));
        }
        if guard(index.name(), "remove", || index.remove(*id))? {
            return fail(format!(
                "{}: second remove({id}) returned true",
                index.name()
            ));
        }
    }
    if guard(index.name(), "remove", || index.remove(7))? {
        return fail(format!(
            "{}: remove of an unknown id returned true",
            index.name()
        ));
    }
    if index.len() != collection.images.len() - removed.len() {
        return fail(format!(
            "{}: len {} after removals",
            index.name(),
            index.len()
        ));
    }
    for (id, f) in &collection.images {
        let out = guard(index.name(), "query", || {
            index.query(f, collection.images.len())
        })?;
        check_well_formed(&out, collection.images.len(), f, collection)?;
        if let Some(c) = out.iter().find(|c| removed.contains(&c.image)) {
            return fail(format!(
                "{}: removed image {} returned",
                index.name(),
                c.image
            ));
        }
        if !removed.contains(id) && out.first().map(|c| c.image) != Some(*id) {
            return fail(format!(
                "{}: surviving image {id} does not find itself",
                index.name()
            ));
        }
    }
    // A removed id may be inserted again and is then found again.
    if let Some(id) = removed.first()
        && let Some((_, f)) = collection.images.iter().find(|(i, _)| i == id)
    {
        guard(index.name(), "re-insert", || index.insert(*id, f))?;
        let out = guard(index.name(), "query", || index.query(f, 3))?;
        if out.first().map(|c| c.image) != Some(*id) {
            return fail(format!(
                "{}: re-inserted image {id} not found",
                index.name()
            ));
        }
    }
    Ok(())
}

/// [`ImageIndex::query_excluding`]: a stored image queried with its own features and excluded
/// never comes back, the result is well formed, and its best candidate is one of the image's
/// neighbours along the collection's path (within two steps) — an index whose stored copy of the
/// query absorbs the votes finds nothing else.
pub fn excluding_finds_neighbours_not_itself(
    index: &dyn ImageIndex<Sift>,
    collection: &Collection,
) -> Result<(), TestCaseError> {
    insert_all(index, &collection.images)?;
    let ids: Vec<ImageId> = collection.images.iter().map(|(id, _)| *id).collect();
    for (i, (id, f)) in collection.images.iter().enumerate() {
        let out = guard(index.name(), "query_excluding", || {
            index.query_excluding(f, 3, *id)
        })?;
        check_well_formed(&out, 3, f, collection)?;
        if out.iter().any(|c| c.image == *id) {
            return fail(format!(
                "{}: query_excluding({id}) returned {id}",
                index.name()
            ));
        }
        let Some(best) = out.first() else {
            return fail(format!(
                "{}: query_excluding({id}) found no other image; its neighbours share most of its \
                 features",
                index.name()
            ));
        };
        let j = ids
            .iter()
            .position(|x| *x == best.image)
            .unwrap_or(usize::MAX);
        if j.abs_diff(i) > 2 {
            return fail(format!(
                "{}: query_excluding({id}) ranks image {} ({} steps away) first",
                index.name(),
                best.image,
                j.abs_diff(i)
            ));
        }
    }
    Ok(())
}

/// Results are sorted and at most `k` long for k = 0, 1, 3 and more than stored; an empty query
/// gives a well-formed (possibly empty) result, not a panic.
pub fn sorted_and_bounded(
    index: &dyn ImageIndex<Sift>,
    collection: &Collection,
) -> Result<(), TestCaseError> {
    insert_all(index, &collection.images)?;
    let n = collection.images.len();
    for (_, f) in collection.images.iter().step_by(5) {
        for k in [0, 1, 3, n + 5] {
            let out = guard(index.name(), "query", || index.query(f, k))?;
            check_well_formed(&out, k, f, collection)?;
        }
    }
    let empty = FeatureSet::new(vec![], vec![])
        .map_err(|e| TestCaseError::fail(format!("empty set: {e}")))?;
    let out = guard(index.name(), "empty query", || index.query(&empty, 5))?;
    check_well_formed(&out, 5, &empty, collection)?;
    Ok(())
}

/// Inserting an id that is already stored is an error and leaves the index unchanged.
pub fn duplicate_insert_is_error(
    index: &dyn ImageIndex<Sift>,
    collection: &Collection,
) -> Result<(), TestCaseError> {
    insert_all(index, &collection.images[..3.min(collection.images.len())])?;
    let Some((id, f)) = collection.images.first() else {
        return Ok(());
    };
    let other = &collection.images[collection.images.len() - 1].1;
    match catch_unwind(AssertUnwindSafe(|| index.insert(*id, other))) {
        Err(_) => return fail(format!("{}: duplicate insert panicked", index.name())),
        Ok(Ok(())) => return fail(format!("{}: duplicate id {id} accepted", index.name())),
        Ok(Err(_)) => {}
    }
    let out = guard(index.name(), "query", || index.query(f, 3))?;
    if out.first().map(|c| c.image) != Some(*id) || index.len() != 3.min(collection.images.len()) {
        return fail(format!(
            "{}: a rejected duplicate changed the index",
            index.name()
        ));
    }
    Ok(())
}

/// Queries on two threads while a third inserts the second half of the collection: every result is
/// well formed and contains only inserted images; afterwards everything is found.
pub fn concurrent_queries_during_inserts(
    index: &dyn ImageIndex<Sift>,
    collection: &Collection,
) -> Result<(), TestCaseError> {
    let half = collection.images.len() / 2;
    insert_all(index, &collection.images[..half])?;
    let outcome = std::thread::scope(|s| {
        let writer = s.spawn(|| insert_all(index, &collection.images[half..]));
        let readers: Vec<_> = (0..2)
            .map(|r| {
                s.spawn(move || -> Result<(), TestCaseError> {
                    for (_, f) in collection.images.iter().skip(r).step_by(2) {
                        let out = guard(index.name(), "query", || index.query(f, 4))?;
                        check_well_formed(&out, 4, f, collection)?;
                    }
                    Ok(())
                })
            })
            .collect();
        let mut result = writer
            .join()
            .unwrap_or_else(|_| fail("writer thread panicked".into()));
        for r in readers {
            let r = r
                .join()
                .unwrap_or_else(|_| fail("reader thread panicked".into()));
            result = result.and(r);
        }
        result
    });
    outcome?;
    for (id, f) in &collection.images {
        let out = guard(index.name(), "query", || index.query(f, 1))?;
        if out.first().map(|c| c.image) != Some(*id) {
            return fail(format!(
                "{}: image {id} not found after concurrent inserts",
                index.name()
            ));
        }
    }
    Ok(())
}

/// Save → load gives identical results (ids, scores bit-identical, correspondences); removed images
/// stay removed.
pub fn save_load_round_trip<I: ImageIndex<Sift>>(
    index: &I,
    persistence: &Persistence<I>,
    collection: &Collection,
) -> Result<(), TestCaseError> {
    insert_all(index, &collection.images)?;
    let gone = collection.images[1].0;
    guard(index.name(), "remove", || index.remove(gone))?;
    let bytes = guard(index.name(), "save", || (persistence.save)(index))?;
    let loaded = guard(index.name(), "load", || {
        (persistence.load)(&bytes, collection)
    })?;
    if loaded.len() != index.len() {
        return fail(format!(
            "{}: {} images after load, {} before",
            index.name(),
            loaded.len(),
            index.len()
        ));
    }
    for (id, f) in &collection.images {
        let a = guard(index.name(), "query", || index.query(f, 6))?;
        let b = guard(index.name(), "query loaded", || loaded.query(f, 6))?;
        if a != b {
            return fail(format!(
                "{}: query {id} differs after save → load",
                index.name()
            ));
        }
        if b.iter().any(|c| c.image == gone) {
            return fail(format!(
                "{}: removed image {gone} back after load",
                index.name()
            ));
        }
    }
    // Saving the loaded index gives a file that loads to the same results again.
    let again = guard(index.name(), "save loaded", || (persistence.save)(&loaded))?;
    let reloaded = guard(index.name(), "reload", || {
        (persistence.load)(&again, collection)
    })?;
    let (id, f) = &collection.images[0];
    if guard(index.name(), "query", || reloaded.query(f, 6))?
        != guard(index.name(), "query", || index.query(f, 6))?
    {
        return fail(format!(
            "{}: query {id} differs after a second round trip",
            index.name()
        ));
    }
    Ok(())
}

/// Every truncation (at ~200 lengths including 0 and all of the last 64 bytes) and a byte flip at
/// ~400 positions spread over the file (including the first and last 64 bytes) is an error, never a
/// panic and never an index that loads.
pub fn corrupted_file_is_error<I: ImageIndex<Sift>>(
    index: &I,
    persistence: &Persistence<I>,
    collection: &Collection,
    seed: u64,
) -> Result<(), TestCaseError> {
    insert_all(index, &collection.images[..10.min(collection.images.len())])?;
    let bytes = guard(index.name(), "save", || (persistence.save)(index))?;
    let n = bytes.len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let load = |b: &[u8]| {
        catch_unwind(AssertUnwindSafe(|| {
            (persistence.load)(b, collection).map(|_| ())
        }))
    };
    let mut cuts: Vec<usize> = (0..200).map(|_| rng.random_range(0..n.max(1))).collect();
    cuts.extend(n.saturating_sub(64)..n);
    cuts.push(0);
    for cut in cuts {
        match load(&bytes[..cut]) {
            Err(_) => {
                return fail(format!(
                    "{}: load panicked on a file cut to {cut}/{n}",
                    index.name()
                ));
            }
            Ok(Ok(())) => {
                return fail(format!(
                    "{}: a file cut to {cut}/{n} bytes loaded",
                    index.name()
                ));
            }
            Ok(Err(_)) => {}
        }
    }
    let mut positions: Vec<usize> = (0..400).map(|_| rng.random_range(0..n.max(1))).collect();
    positions.extend((0..64.min(n)).chain(n.saturating_sub(64)..n));
    for pos in positions {
        let mut b = bytes.clone();
        b[pos] ^= 1 << rng.random_range(0..8);
        match load(&b) {
            Err(_) => {
                return fail(format!(
                    "{}: load panicked on a flip at {pos}/{n}",
                    index.name()
                ));
            }
            Ok(Ok(())) => {
                return fail(format!(
                    "{}: a file with a flipped bit at {pos}/{n} loaded",
                    index.name()
                ));
            }
            Ok(Err(_)) => {}
        }
    }
    Ok(())
}

/// Turns the index properties into `#[test]`s for one index type.
///
/// `index_conformance!(name, make)` where `make: fn(&Collection) -> I` builds an empty index
/// (it may train a vocabulary on `collection.sample`); add `, persistence = expr` with a
/// [`Persistence<I>`] for indexes with a file format.
///
/// ```no_run
/// use topomap_conformance::index::Collection;
/// # use topomap_conformance::topomap_traits::{Candidate, FeatureSet, ImageId, ImageIndex, Result, Sift};
/// # struct Mine;
/// # impl ImageIndex<Sift> for Mine {
/// #     fn name(&self) -> &str { "mine" }
/// #     fn insert(&self, _: ImageId, _: &FeatureSet<Sift>) -> Result<()> { Ok(()) }
/// #     fn remove(&self, _: ImageId) -> Result<bool> { Ok(false) }
/// #     fn query(&self, _: &FeatureSet<Sift>, _: usize) -> Result<Vec<Candidate>> { Ok(vec![]) }
/// #     fn len(&self) -> usize { 0 }
/// # }
/// fn make(_collection: &Collection) -> Mine { Mine }
/// topomap_conformance::index_conformance!(mine, make);
/// # fn main() {}
/// ```
#[macro_export]
macro_rules! index_conformance {
    (@common $name:ident, $make:expr, { $($extra:tt)* }) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;
            use $crate::index::{Collection, standard_collection};

            fn collection() -> &'static Collection {
                static C: ::std::sync::LazyLock<Collection> = ::std::sync::LazyLock::new(standard_collection);
                &C
            }

            #[test]
            fn self_query_ranks_first() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::index::self_query_ranks_first(&($make)(collection()), collection())
            }

            #[test]
            fn excluding_finds_neighbours_not_itself() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::index::excluding_finds_neighbours_not_itself(&($make)(collection()), collection())
            }

            #[test]
            fn sorted_and_bounded() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::index::sorted_and_bounded(&($make)(collection()), collection())
            }

            #[test]
            fn duplicate_insert_is_error() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::index::duplicate_insert_is_error(&($make)(collection()), collection())
            }

            #[test]
            fn concurrent_queries_during_inserts() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::index::concurrent_queries_during_inserts(&($make)(collection()), collection())
            }

            $crate::proptest::proptest! {
                #![proptest_config($crate::config_with_default_cases(4))]

                #[test]
                fn insertion_order_irrelevant(seed in 0u64..1_000_000) {
                    $crate::index::insertion_order_irrelevant(
                        &($make)(collection()), &($make)(collection()), collection(), seed)?;
                }

                #[test]
                fn removed_never_return(seed in 0u64..1_000_000) {
                    $crate::index::removed_never_return(&($make)(collection()), collection(), seed)?;
                }
            }

            $($extra)*
        }
    };
    ($name:ident, $make:expr, persistence = $persist:expr $(,)?) => {
        $crate::index_conformance!(@common $name, $make, {
            #[test]
            fn save_load_round_trip() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::index::save_load_round_trip(&($make)(collection()), &$persist, collection())
            }

            #[test]
            fn corrupted_file_is_error() -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::index::corrupted_file_is_error(&($make)(collection()), &$persist, collection(), 0xC0FFEE)
            }
        });
    };
    ($name:ident, $make:expr $(,)?) => {
        $crate::index_conformance!(@common $name, $make, {});
    };
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::sync::RwLock;

    use topomap_traits::{Descriptor, Error};

    use super::*;
    use crate::descriptors::knn2_oracle;

    /// A simple honest index: ratio-test match counts against every stored image.
    #[derive(Default)]
    struct Honest {
        images: RwLock<BTreeMap<ImageId, FeatureSet<Sift>>>,
        /// Forgets removals (a broken variant).
        keep_removed: bool,
        /// Caps scores (a broken variant: ties everywhere, insertion order decides).
        by_insertion: bool,
        order: RwLock<Vec<ImageId>>,
    }

    impl ImageIndex<Sift> for Honest {
        fn name(&self) -> &str {
            "honest"
        }
        fn insert(&self, id: ImageId, f: &FeatureSet<Sift>) -> Result<()> {
            let mut m = self
                .images
                .write()
                .map_err(|_| Error::invalid("poisoned"))?;
            if m.contains_key(&id) {
                return Err(Error::invalid(format!("duplicate {id}")));
            }
            m.insert(id, f.clone());
            self.order
                .write()
                .map_err(|_| Error::invalid("poisoned"))?
                .push(id);
            Ok(())
        }
        fn remove(&self, id: ImageId) -> Result<bool> {
            let mut m = self
                .images
                .write()
                .map_err(|_| Error::invalid("poisoned"))?;
            if self.keep_removed {
                return Ok(m.contains_key(&id));
            }
            Ok(m.remove(&id).is_some())
        }
        fn query(&self, f: &FeatureSet<Sift>, k: usize) -> Result<Vec<Candidate>> {
            let m = self.images.read().map_err(|_| Error::invalid("poisoned"))?;
            let order = self.order.read().map_err(|_| Error::invalid("poisoned"))?;
            let mut out: Vec<Candidate> = m
                .iter()
                .map(|(id, s)| {
                    let n = fast_knn2(f.descriptors(), s.descriptors());
                    let corr: Vec<(u32, u32)> = n
                        .iter()
                        .enumerate()
                        .filter_map(|(q, n)| {
                            let (t, d1) = n.first?;
                            (d1 < 0.64 * n.second.map_or(f32::INFINITY, |s| s.1))
                                .then_some((q as u32, t))
                        })
                        .collect();
                    let score = if self.by_insertion {
                        let pos = order.iter().position(|x| x == id).unwrap_or(0);
                        (!corr.is_empty()) as u32 as f32 + pos as f32
                    } else {
                        corr.len() as f32
                    };
                    Candidate {
                        image: *id,
                        score,
                        correspondences: corr,
                    }
                })
                .filter(|c| c.score > 0.0)
                .collect();
            out.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.image.cmp(&b.image)));
            out.truncate(k);
            Ok(out)
        }
        fn len(&self) -> usize {
            self.images.read().map(|m| m.len()).unwrap_or(0)
        }
    }

    /// Exact two nearest neighbours with the descriptor's own integer distance (faster than the
    /// `f64` oracle; ties by lower index).
    fn fast_knn2(q: &[Sift], t: &[Sift]) -> Vec<topomap_traits::Neighbors2> {
        q.iter()
            .map(|q| {
                let mut best: [Option<(u32, f32)>; 2] = [None, None];
                for (j, t) in t.iter().enumerate() {
                    let d = q.distance_sq(t);
                    if best[0].is_none_or(|b| d < b.1) {
                        best = [Some((j as u32, d)), best[0]];
                    } else if best[1].is_none_or(|b| d < b.1) {
                        best[1] = Some((j as u32, d));
                    }
                }
                topomap_traits::Neighbors2 {
                    first: best[0],
                    second: best[1],
                }
            })
            .collect()
    }

    fn honest(_: &Collection) -> Honest {
        Honest::default()
    }

    crate::index_conformance!(honest_suite, honest);

    #[test]
    fn collection_images_overlap_with_neighbours_only() {
        let c = collection(10, 100, 1);
        let a = c.images[3].1.descriptors();
        let near = knn2_oracle(a, c.images[4].1.descriptors());
        let far = knn2_oracle(a, c.images[9].1.descriptors());
        let close = |n: &[topomap_traits::Neighbors2]| {
            n.iter()
                .filter(|n| n.first.is_some_and(|f| f.1 < 5000.0))
                .count()
        };
        assert!(close(&near) > 20, "{}", close(&near));
        assert_eq!(close(&far), 0);
        assert_eq!(Sift::DIM, 128);
    }

    #[test]
    fn suite_rejects_an_index_that_keeps_removed_images() {
        let c = standard_collection();
        let broken = Honest {
            keep_removed: true,
            ..Honest::default()
        };
        assert!(removed_never_return(&broken, &c, 3).is_err());
    }

    #[test]
    fn suite_rejects_insertion_order_dependent_scores() {
        let c = standard_collection();
        let a = Honest {
            by_insertion: true,
            ..Honest::default()
        };
        let b = Honest {
            by_insertion: true,
            ..Honest::default()
        };
        assert!(insertion_order_irrelevant(&a, &b, &c, 5).is_err());
    }

    fn save(i: &Honest) -> Result<Vec<u8>> {
        // A deliberately unchecked format: ids only, no checksum.
        let m = i.images.read().map_err(|_| Error::invalid("poisoned"))?;
        Ok(m.keys().flat_map(|k| k.to_le_bytes()).collect())
    }
    fn load(b: &[u8], c: &Collection) -> Result<Honest> {
        let i = Honest::default();
        for chunk in b.chunks(8) {
            let mut a = [0u8; 8];
            a[..chunk.len()].copy_from_slice(chunk);
            let id = u64::from_le_bytes(a);
            if let Some((_, f)) = c.images.iter().find(|(x, _)| *x == id) {
                i.insert(id, f)?;
            }
        }
        Ok(i)
    }

    #[test]
    fn suite_rejects_an_unchecked_file_format() {
        let c = standard_collection();
        let p = Persistence { save, load };
        assert!(save_load_round_trip(&Honest::default(), &p, &c).is_ok());
        assert!(corrupted_file_is_error(&Honest::default(), &p, &c, 1).is_err());
    }
}
