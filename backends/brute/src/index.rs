//! The exhaustive image index: every query is matched against every stored image.

use std::collections::BTreeMap;
use std::sync::{Arc, RwLock};

use rayon::prelude::*;
use topomap_traits::{
    Candidate, Descriptor, Error, FeatureSet, ImageId, ImageIndex, MatchParams, Matcher, Result,
    Sift,
};

use crate::BruteForce;

/// An [`ImageIndex`] that stores every image's features and scores a query against all of them.
///
/// Score of a stored image = the number of ratio-test matches ([`Matcher::match_descriptors`] with
/// the index's [`MatchParams`], default ratio 0.8, not mutual) from the query's descriptors to the
/// image's descriptors; its correspondences are those matches as `(query feature, stored feature)`
/// in query order. Images with score 0 are omitted (so fewer than `k` candidates may be returned).
/// Results are sorted by descending score, ties by ascending id, at most `k` long.
///
/// Synchronization: the images live in an `RwLock<BTreeMap<ImageId, Arc<FeatureSet>>>`; a query
/// clones the `Arc`s under the read lock and matches without holding it, so queries on several
/// threads run concurrently with a writer. Complexity of a query: one matcher call per stored image.
///
/// A stored image queried with its own features scores its number of distinct descriptors (each finds
/// itself at distance 0 and passes the ratio test unless it has a duplicate); no other image can score
/// more (each query descriptor yields at most one match), and one containing all of them too ties and
/// is ordered by id.
///
/// This is the oracle index of `topomap-conformance::index` for small maps.
///
/// ```
/// use topomap_brute::ExhaustiveIndex;
/// use topomap_traits::{FeatureSet, ImageIndex, Keypoint, Sift};
/// let kp = Keypoint { x: 0.0, y: 0.0, scale: 1.0, orientation: 0.0, response: 1.0, octave: 0 };
/// let mut d = [0u8; 128];
/// d[0] = 200;
/// let set = FeatureSet::new(vec![kp, kp], vec![Sift(d), Sift([7; 128])]).unwrap();
/// let index = ExhaustiveIndex::<Sift>::new();
/// index.insert(42, &set).unwrap();
/// let found = index.query(&set, 5).unwrap();
/// assert_eq!(found[0].image, 42);
/// assert_eq!(found[0].correspondences, vec![(0, 0), (1, 1)]);
/// ```
pub struct ExhaustiveIndex<D: Descriptor = Sift> {
    images: RwLock<BTreeMap<ImageId, Arc<FeatureSet<D>>>>,
    matcher: Box<dyn Matcher<D>>,
    params: MatchParams,
}

impl<D: Descriptor> std::fmt::Debug for ExhaustiveIndex<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExhaustiveIndex")
            .field("matcher", &self.matcher.name())
            .field("params", &self.params)
            .field("len", &self.len())
            .finish()
    }
}

impl<D: Descriptor> Default for ExhaustiveIndex<D>
where
    BruteForce: Matcher<D>,
{
    fn default() -> Self {
        ExhaustiveIndex {
            images: RwLock::new(BTreeMap::new()),
            matcher: Box::new(BruteForce::new()),
            params: MatchParams::default(),
        }
    }
}

impl<D: Descriptor> ExhaustiveIndex<D>
where
    BruteForce: Matcher<D>,
{
    /// An empty index matching with [`BruteForce`] and default [`MatchParams`].
    pub fn new() -> Self {
        Self::default()
    }
}

impl<D: Descriptor> ExhaustiveIndex<D> {
    /// An empty index matching with `matcher` and `params`.
    ///
    /// Errors: invalid `params` (ratio outside `(0, 1]`) → `InvalidParameter`.
    pub fn with_matcher(matcher: Box<dyn Matcher<D>>, params: MatchParams) -> Result<Self> {
        params.check()?;
        Ok(ExhaustiveIndex {
            images: RwLock::new(BTreeMap::new()),
            matcher,
            params,
        })
    }

    /// The matching parameters.
    pub fn params(&self) -> &MatchParams {
        &self.params
    }

    /// The stored features of `id`, if present.
    pub fn get(&self, id: ImageId) -> Option<Arc<FeatureSet<D>>> {
        self.read().get(&id).cloned()
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<ImageId, Arc<FeatureSet<D>>>> {
        // A panic while holding the lock cannot leave the map half-updated (every write is one map
        // operation), so a poisoned lock is still consistent.
        self.images.read().unwrap_or_else(|e| e.into_inner())
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, BTreeMap<ImageId, Arc<FeatureSet<D>>>> {
        self.images.write().unwrap_or_else(|e| e.into_inner())
    }
}

impl<D: Descriptor> ImageIndex<D> for ExhaustiveIndex<D> {
    fn name(&self) -> &str {
        "exhaustive"
    }

    /// Stores a copy of `features`. Errors: `id` already present → `InvalidParameter`; a non-finite
    /// descriptor component → `NonFinite`.
    fn insert(&self, id: ImageId, features: &FeatureSet<D>) -> Result<()> {
        for (i, d) in features.descriptors().iter().enumerate() {
            if d.components()
                .iter()
                .any(|&v| !Into::<f32>::into(v).is_finite())
            {
                return Err(Error::non_finite(format!(
                    "image {id}: descriptor {i} has a non-finite component"
                )));
            }
        }
        let set = Arc::new(features.clone());
        let mut map = self.write();
        if map.contains_key(&id) {
            return Err(Error::invalid(format!(
                "image {id} is already in the index"
            )));
        }
        map.insert(id, set);
        Ok(())
    }

    fn remove(&self, id: ImageId) -> Result<bool> {
        Ok(self.write().remove(&id).is_some())
    }

    /// Matches `features` against every stored image; see the type docs for the score.
    ///
    /// Errors: those of the matcher (e.g. a non-finite query component → `NonFinite`).
    fn query(&self, features: &FeatureSet<D>, k: usize) -> Result<Vec<Candidate>> {
        if k == 0 || features.is_empty() {
            return Ok(Vec::new());
        }
        let snapshot: Vec<(ImageId, Arc<FeatureSet<D>>)> = self
            .read()
            .iter()
            .map(|(&id, set)| (id, Arc::clone(set)))
            .collect();
        let query = features.descriptors();
        let scored: Result<Vec<Option<Candidate>>> = snapshot
            .par_iter()
            .map(|(id, set)| {
                let matches =
                    self.matcher
                        .match_descriptors(query, set.descriptors(), &self.params)?;
                if matches.is_empty() {
                    return Ok(None);
                }
                Ok(Some(Candidate {
                    image: *id,
                    score: matches.len() as f32,
                    correspondences: matches.iter().map(|m| (m.query, m.train)).collect(),
                }))
            })
            .collect();
        let mut out: Vec<Candidate> = scored?.into_iter().flatten().collect();
        out.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.image.cmp(&b.image)));
        out.truncate(k);
        Ok(out)
    }

    fn len(&self) -> usize {
        self.read().len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use topomap_traits::{ErrorKind, HasErrorKind, Keypoint};

    fn image(rng: &mut ChaCha8Rng, n: usize) -> FeatureSet<Sift> {
        let kp = Keypoint {
            x: 1.0,
            y: 2.0,
            scale: 1.5,
            orientation: 0.0,
            response: 1.0,
            octave: 0,
        };
        let ds = (0..n)
            .map(|_| Sift(std::array::from_fn(|_| rng.random::<u8>())))
            .collect();
        FeatureSet::new(vec![kp; n], ds).unwrap()
    }

    /// A copy of `base` with the first `keep` descriptors kept and the rest replaced by new random ones.
    fn partial_copy(
        rng: &mut ChaCha8Rng,
        base: &FeatureSet<Sift>,
        keep: usize,
    ) -> FeatureSet<Sift> {
        let fresh = image(rng, base.len());
        let ds = base.descriptors()[..keep]
            .iter()
            .chain(&fresh.descriptors()[keep..])
            .copied()
            .collect();
        FeatureSet::new(base.keypoints().to_vec(), ds).unwrap()
    }

    #[test]
    fn self_query_ranks_first_and_results_are_sorted() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let index = ExhaustiveIndex::<Sift>::new();
        let base = image(&mut rng, 60);
        // Images sharing 0, 10, 20, … of base's descriptors, inserted in scrambled id order.
        for (id, keep) in [(5u64, 10usize), (3, 30), (9, 20), (1, 40), (7, 0), (4, 20)] {
            index
                .insert(id, &partial_copy(&mut rng, &base, keep))
                .unwrap();
        }
        index.insert(100, &base).unwrap();
        let found = index.query(&base, 10).unwrap();
        assert_eq!(found[0].image, 100);
        assert_eq!(found[0].score, 60.0);
        assert_eq!(
            found[0].correspondences,
            (0..60).map(|i| (i, i)).collect::<Vec<_>>()
        );
        for w in found.windows(2) {
            assert!(
                w[0].score > w[1].score || (w[0].score == w[1].score && w[0].image < w[1].image),
                "{:?} before {:?}",
                w[0].image,
                w[1].image
            );
        }
        assert!(
            found
                .iter()
                .all(|c| c.score > 0.0 && c.score as usize == c.correspondences.len())
        );
        // Ties at score 20 (ids 4 and 9) come by ascending id.
        let ids: Vec<_> = found.iter().map(|c| c.image).collect();
        assert_eq!(&ids[..6], &[100, 1, 3, 4, 9, 5]);
        assert_eq!(index.query(&base, 2).unwrap().len(), 2);
        assert!(index.query(&base, 0).unwrap().is_empty());
    }

    #[test]
    fn removed_images_never_returned() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let index = ExhaustiveIndex::<Sift>::new();
        let sets: Vec<_> = (0..6).map(|_| image(&mut rng, 30)).collect();
        for (i, s) in sets.iter().enumerate() {
            index.insert(i as u64, s).unwrap();
        }
        assert!(index.remove(2).unwrap());
        assert!(!index.remove(2).unwrap());
        assert!(!index.remove(77).unwrap());
        assert_eq!(index.len(), 5);
        for s in &sets {
            assert!(index.query(s, 10).unwrap().iter().all(|c| c.image != 2));
        }
        assert!(index.get(2).is_none());
        index.insert(2, &sets[2]).unwrap();
        assert_eq!(index.query(&sets[2], 1).unwrap()[0].image, 2);
    }

    #[test]
    fn duplicate_insert_is_invalid_parameter() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let index = ExhaustiveIndex::<Sift>::new();
        let s = image(&mut rng, 5);
        index.insert(1, &s).unwrap();
        let e = index.insert(1, &s).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        assert_eq!(index.len(), 1);
    }

    #[test]
    fn invalid_ratio_is_rejected() {
        let p = MatchParams {
            ratio: 1.5,
            mutual: false,
        };
        let e = ExhaustiveIndex::<Sift>::with_matcher(Box::new(BruteForce::new()), p).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    }

    #[test]
    fn empty_index_and_empty_query_give_no_candidates() {
        let mut rng = ChaCha8Rng::seed_from_u64(14);
        let index = ExhaustiveIndex::<Sift>::new();
        assert!(index.is_empty());
        let s = image(&mut rng, 8);
        assert!(index.query(&s, 3).unwrap().is_empty());
        index.insert(0, &s).unwrap();
        assert!(index.query(&image(&mut rng, 0), 3).unwrap().is_empty());
    }

    #[test]
    fn concurrent_queries_during_inserts_do_not_deadlock() {
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let sets: Vec<_> = (0..40).map(|_| image(&mut rng, 40)).collect();
        let index = ExhaustiveIndex::<Sift>::new();
        std::thread::scope(|s| {
            s.spawn(|| {
                for (i, set) in sets.iter().enumerate() {
                    index.insert(i as u64, set).unwrap();
                    if i % 5 == 4 {
                        assert!(index.remove(i as u64 - 2).unwrap());
                    }
                }
            });
            for t in 0..2 {
                let (index, sets) = (&index, &sets);
                s.spawn(move || {
                    for r in 0..30 {
                        let q = &sets[(r * 7 + t) % sets.len()];
                        let found = index.query(q, 5).unwrap();
                        assert!(found.len() <= 5);
                        for w in found.windows(2) {
                            assert!(w[0].score >= w[1].score);
                        }
                    }
                });
            }
        });
        assert_eq!(index.len(), 40 - 8);
        // Every image still stored finds itself first.
        for (i, set) in sets.iter().enumerate() {
            let found = index.query(set, 1).unwrap();
            if index.get(i as u64).is_some() {
                assert_eq!(found[0].image, i as u64);
            } else {
                assert!(found.iter().all(|c| c.image != i as u64));
            }
        }
    }

    #[test]
    fn custom_matcher_is_used() {
        /// A matcher that never finds anything.
        struct Blind;
        impl Matcher<Sift> for Blind {
            fn name(&self) -> &str {
                "blind"
            }
            fn knn2(&self, q: &[Sift], _t: &[Sift]) -> Result<Vec<topomap_traits::Neighbors2>> {
                Ok(vec![
                    topomap_traits::Neighbors2 {
                        first: None,
                        second: None
                    };
                    q.len()
                ])
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        let index = ExhaustiveIndex::with_matcher(Box::new(Blind), MatchParams::default()).unwrap();
        let s = image(&mut rng, 10);
        index.insert(3, &s).unwrap();
        assert!(index.query(&s, 3).unwrap().is_empty());
    }
}
