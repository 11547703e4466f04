//! [`KdTreeIndex`]: an image index voting with the nearest stored descriptors (kiddo mutable tree
//! in PCA space, exact re-rank in 128-d).

use std::collections::{BTreeMap, HashMap};
use std::num::NonZeroUsize;
use std::sync::RwLock;

use kiddo::{MutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use topomap_traits::{Candidate, Error, FeatureSet, ImageId, ImageIndex, Result, Sift};

use crate::dist::dist_sq_u8;
use crate::pca::{MAX_DIMS, Pca};

/// Parameters of [`KdTreeIndex`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KdIndexParams {
    /// Nearest stored descriptors (in the projected space, by kiddo's exact k-nearest search)
    /// re-ranked exactly in 128-d per query descriptor (≥ 1). Default 32.
    pub candidates: usize,
    /// Lowe's ratio of the vote test (distances, not squared; in `(0, 1]`). Default 0.8.
    pub ratio: f32,
}

impl Default for KdIndexParams {
    fn default() -> Self {
        KdIndexParams {
            candidates: 32,
            ratio: topomap_traits::DEFAULT_RATIO,
        }
    }
}

impl KdIndexParams {
    /// Errors (`InvalidParameter`): `candidates == 0`, ratio outside `(0, 1]`.
    pub fn check(&self) -> Result<()> {
        if self.candidates == 0 {
            return Err(Error::invalid("candidates must be at least 1"));
        }
        if !(self.ratio > 0.0 && self.ratio <= 1.0) {
            return Err(Error::invalid(format!(
                "ratio must be in (0, 1], got {}",
                self.ratio
            )));
        }
        Ok(())
    }
}

macro_rules! trees {
    ($($v:ident = $d:literal),*) => {
        enum ITree { $($v(MutableKdTree<f32, $d>)),* }

        impl ITree {
            fn new(dims: usize) -> Result<ITree> {
                match dims {
                    $($d => Ok(ITree::$v(MutableKdTree::<f32, $d>::default())),)*
                    d => Err(Error::invalid(format!("unsupported dims {d}"))),
                }
            }

            /// Adds `p` (its first `dims` values); false when kiddo cannot split a full bucket
            /// (too many identical points).
            fn add(&mut self, p: &[f32; MAX_DIMS], item: u32) -> bool {
                match self {
                    $(ITree::$v(t) => {
                        let mut q = [0f32; $d];
                        q.copy_from_slice(&p[..$d]);
                        t.add(&q, item).is_ok()
                    })*
                }
            }

            fn remove(&mut self, p: &[f32; MAX_DIMS], item: u32) {
                match self {
                    $(ITree::$v(t) => {
                        let mut q = [0f32; $d];
                        q.copy_from_slice(&p[..$d]);
                        t.remove(&q, item);
                    })*
                }
            }

            fn nearest(&self, p: &[f32; MAX_DIMS], k: NonZeroUsize, out: &mut Vec<u32>) {
                match self {
                    $(ITree::$v(t) => {
                        if t.size() == 0 {
                            return;
                        }
                        let mut q = [0f32; $d];
                        q.copy_from_slice(&p[..$d]);
                        let res = t.query(&q).nearest_n::<SquaredEuclidean<f32>>(k).execute();
                        out.extend(res.iter().map(|r| r.item));
                    })*
                }
            }
        }
    };
}

trees!(D8 = 8, D12 = 12, D16 = 16, D20 = 20, D24 = 24, D32 = 32);

/// One stored descriptor.
#[derive(Clone, Copy)]
struct Slot {
    image: ImageId,
    feature: u32,
    desc: Sift,
    proj: [f32; MAX_DIMS],
    alive: bool,
}

struct Inner {
    tree: ITree,
    slots: Vec<Slot>,
    /// Slots kiddo refused (duplicate points filling a bucket); scanned exhaustively.
    overflow: Vec<u32>,
    images: BTreeMap<ImageId, Vec<u32>>,
}

/// An [`ImageIndex`] for SIFT that scores stored images by votes of nearest descriptors.
///
/// Storage: every stored descriptor is projected with the PCA basis given at construction (fixed
/// for the index's life, so insertion needs no re-finalize) and added to one kiddo
/// `MutableKdTree` with its slot number as item; the 128-byte descriptor is kept for the exact
/// re-rank. Removal deletes the image's points from the kiddo tree (kiddo does not rebalance; the
/// slot table keeps a dead entry of the removed descriptors until the index is dropped). Points kiddo
/// cannot place (more than a bucket of identical projections) go to a small overflow list that
/// queries scan exhaustively.
///
/// Voting: for each query descriptor, the `candidates` nearest stored descriptors in the projected
/// space (kiddo exact k-nearest) are re-ranked by exact 128-d distance (ties by lower slot, i.e.
/// earlier insertion). The nearest one, of image `I`, votes for `I` when it passes Lowe's ratio
/// test against the nearest candidate of a *different* image (`d₁ < ratio² · d₂` in squared
/// distances; always when no other image is among the candidates). Score of an image = its number
/// of votes (f32); its correspondences are the `(query feature, stored feature)` pairs of those
/// votes, in query order. Results: descending score, ties by ascending id, at most `k`, only images
/// with at least one vote.
///
/// Concurrency: an internal `RwLock`; projection and re-rank work run outside the write lock, so
/// queries (read lock, rayon-parallel over query descriptors) proceed while a writer waits for its
/// short critical section. Output is deterministic for a given sequence of inserts and removes.
pub struct KdTreeIndex {
    params: KdIndexParams,
    basis: Pca,
    inner: RwLock<Inner>,
}

impl std::fmt::Debug for KdTreeIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdTreeIndex")
            .field("params", &self.params)
            .field("dims", &self.basis.dims())
            .finish()
    }
}

impl KdTreeIndex {
    /// The query of [`ImageIndex::query`], skipping the descriptors of `exclude`.
    fn query_impl(
        &self,
        features: &FeatureSet<Sift>,
        k: usize,
        exclude: Option<ImageId>,
    ) -> Result<Vec<Candidate>> {
        if k == 0 || features.is_empty() {
            return Ok(Vec::new());
        }
        let projected: Vec<[f32; MAX_DIMS]> = features
            .descriptors()
            .par_iter()
            .map(|d| self.project(d))
            .collect();
        let g = self.read()?;
        if g.images.is_empty() {
            return Ok(Vec::new());
        }
        let kk = NonZeroUsize::new(self.params.candidates).unwrap_or(NonZeroUsize::MIN);
        let r2 = self.params.ratio * self.params.ratio;
        let votes: Vec<Option<(ImageId, u32)>> = features
            .descriptors()
            .par_iter()
            .zip(projected.par_iter())
            .map_init(Vec::new, |cands, (d, p)| {
                cands.clear();
                g.tree.nearest(p, kk, cands);
                cands.extend_from_slice(&g.overflow);
                let mut scored: Vec<(u32, u32)> = cands
                    .iter()
                    .filter_map(|&s| {
                        let slot = g.slots.get(s as usize)?;
                        (slot.alive && Some(slot.image) != exclude)
                            .then(|| (dist_sq_u8(&d.0, &slot.desc.0), s))
                    })
                    .collect();
                scored.sort_unstable();
                scored.dedup();
                let (d1, s1) = *scored.first()?;
                let best = g.slots.get(s1 as usize)?;
                let other = scored.iter().find(|(_, s)| {
                    g.slots
                        .get(*s as usize)
                        .is_some_and(|x| x.image != best.image)
                });
                let pass = match other {
                    Some(&(d2, _)) => (d1 as f32) < r2 * d2 as f32,
                    None => true,
                };
                pass.then_some((best.image, best.feature))
            })
            .collect();
        drop(g);
        let mut per: HashMap<ImageId, Vec<(u32, u32)>> = HashMap::new();
        for (q, v) in votes.iter().enumerate() {
            if let Some((img, f)) = v {
                per.entry(*img).or_default().push((q as u32, *f));
            }
        }
        let mut out: Vec<Candidate> = per
            .into_iter()
            .map(|(image, correspondences)| Candidate {
                image,
                score: correspondences.len() as f32,
                correspondences,
            })
            .collect();
        out.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.image.cmp(&b.image)));
        out.truncate(k);
        Ok(out)
    }

    /// An empty index with `params` and the fixed projection `basis` (from [`Pca::fit`] on a
    /// representative sample).
    ///
    /// Errors: see [`KdIndexParams::check`].
    ///
    /// ```
    /// use topomap_kdtree::{KdIndexParams, KdTreeIndex, Pca};
    /// use topomap_traits::{FeatureSet, ImageIndex, Keypoint, Sift};
    /// let descs: Vec<Sift> = (0..40u32)
    ///     .map(|i| { let mut d = [0u8; 128]; for (j, v) in d.iter_mut().enumerate() { *v = ((i * 37 + j as u32 * 11) % 251) as u8; } Sift(d) })
    ///     .collect();
    /// let kp = Keypoint { x: 0.0, y: 0.0, scale: 1.0, orientation: 0.0, response: 1.0, octave: 0 };
    /// let fs = FeatureSet::new(vec![kp; descs.len()], descs.clone()).unwrap();
    /// let index = KdTreeIndex::new(KdIndexParams::default(), Pca::fit(&descs, 8).unwrap()).unwrap();
    /// index.insert(7, &fs).unwrap();
    /// assert_eq!(index.query(&fs, 5).unwrap()[0].image, 7);
    /// ```
    pub fn new(params: KdIndexParams, basis: Pca) -> Result<Self> {
        params.check()?;
        let tree = ITree::new(basis.dims())?;
        Ok(KdTreeIndex {
            params,
            basis,
            inner: RwLock::new(Inner {
                tree,
                slots: Vec::new(),
                overflow: Vec::new(),
                images: BTreeMap::new(),
            }),
        })
    }

    /// The projection basis.
    pub fn basis(&self) -> &Pca {
        &self.basis
    }

    /// Number of stored (live) descriptors.
    pub fn descriptor_count(&self) -> usize {
        self.read()
            .map_or(0, |g| g.images.values().map(Vec::len).sum())
    }

    fn read(&self) -> Result<std::sync::RwLockReadGuard<'_, Inner>> {
        self.inner
            .read()
            .map_err(|_| Error::invalid("index lock poisoned by a panicking writer"))
    }

    fn write(&self) -> Result<std::sync::RwLockWriteGuard<'_, Inner>> {
        self.inner
            .write()
            .map_err(|_| Error::invalid("index lock poisoned by a panicking writer"))
    }

    fn project(&self, d: &Sift) -> [f32; MAX_DIMS] {
        let mut p = [0f32; MAX_DIMS];
        self.basis.project_into(d, &mut p);
        p
    }
}

impl ImageIndex<Sift> for KdTreeIndex {
    fn name(&self) -> &str {
        "kdtree-votes"
    }

    /// Errors: `id` already stored → `InvalidParameter`; more than `u32::MAX` stored descriptors
    /// in total → `InvalidParameter`. A removed id may be inserted again (as a new image).
    fn insert(&self, id: ImageId, features: &FeatureSet<Sift>) -> Result<()> {
        let projected: Vec<[f32; MAX_DIMS]> = features
            .descriptors()
            .par_iter()
            .map(|d| self.project(d))
            .collect();
        let mut g = self.write()?;
        if g.images.contains_key(&id) {
            return Err(Error::invalid(format!("image {id} is already stored")));
        }
        let base = g.slots.len();
        if base + projected.len() > u32::MAX as usize {
            return Err(Error::invalid("too many stored descriptors (u32 slots)"));
        }
        let inner = &mut *g;
        let mut ids = Vec::with_capacity(projected.len());
        for (f, (d, p)) in features.descriptors().iter().zip(projected).enumerate() {
            let slot = inner.slots.len() as u32;
            inner.slots.push(Slot {
                image: id,
                feature: f as u32,
                desc: *d,
                proj: p,
                alive: true,
            });
            if !inner.tree.add(&p, slot) {
                inner.overflow.push(slot);
            }
            ids.push(slot);
        }
        inner.images.insert(id, ids);
        Ok(())
    }

    fn remove(&self, id: ImageId) -> Result<bool> {
        let mut g = self.write()?;
        let inner = &mut *g;
        let Some(ids) = inner.images.remove(&id) else {
            return Ok(false);
        };
        for &s in &ids {
            if let Some(slot) = inner.slots.get_mut(s as usize) {
                slot.alive = false;
                let p = slot.proj;
                inner.tree.remove(&p, s);
            }
        }
        inner
            .overflow
            .retain(|s| inner.slots.get(*s as usize).is_some_and(|x| x.alive));
        Ok(true)
    }

    /// Errors: none beyond a poisoned lock; an empty query or index gives an empty result.
    fn query(&self, features: &FeatureSet<Sift>, k: usize) -> Result<Vec<Candidate>> {
        self.query_impl(features, k, None)
    }

    /// Votes as if `exclude` were not stored: its descriptors are skipped before the ratio test,
    /// so a stored image queried with its own features votes for its neighbours.
    fn query_excluding(
        &self,
        features: &FeatureSet<Sift>,
        k: usize,
        exclude: ImageId,
    ) -> Result<Vec<Candidate>> {
        self.query_impl(features, k, Some(exclude))
    }

    fn len(&self) -> usize {
        self.read().map_or(0, |g| g.images.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matcher::tests::{clustered, perturbed};
    use std::sync::Arc;
    use topomap_traits::{HasErrorKind, Keypoint};

    fn fs(d: Vec<Sift>) -> FeatureSet<Sift> {
        let kp = Keypoint {
            x: 0.0,
            y: 0.0,
            scale: 1.0,
            orientation: 0.0,
            response: 1.0,
            octave: 0,
        };
        FeatureSet::new(vec![kp; d.len()], d).unwrap()
    }

    /// `n` images of 150 descriptors each, from disjoint cluster sets.
    fn images(n: usize) -> Vec<FeatureSet<Sift>> {
        (0..n)
            .map(|i| fs(clustered(150, 6, 10.0, 1000 + i as u64)))
            .collect()
    }

    fn index_for(imgs: &[FeatureSet<Sift>], dims: usize) -> KdTreeIndex {
        let sample: Vec<Sift> = imgs
            .iter()
            .flat_map(|f| f.descriptors().iter().copied())
            .collect();
        KdTreeIndex::new(KdIndexParams::default(), Pca::fit(&sample, dims).unwrap()).unwrap()
    }

    #[test]
    fn self_query_ranks_first_with_sorted_output() {
        let imgs = images(12);
        let idx = index_for(&imgs, 16);
        for (i, f) in imgs.iter().enumerate() {
            idx.insert(i as u64 * 10, f).unwrap();
        }
        assert_eq!(idx.len(), 12);
        for (i, f) in imgs.iter().enumerate() {
            let r = idx.query(f, 5).unwrap();
            assert_eq!(r[0].image, i as u64 * 10);
            assert!(r.len() <= 5);
            assert!(r.windows(2).all(|w| w[0].score > w[1].score
                || (w[0].score == w[1].score && w[0].image < w[1].image)));
            assert_eq!(r[0].score as usize, r[0].correspondences.len());
            // A self query matches every feature to itself.
            assert!(r[0].correspondences.iter().all(|&(q, s)| q == s));
            // A noisy copy still ranks its source first.
            let noisy = fs(perturbed(f.descriptors(), 3.0, 9));
            assert_eq!(idx.query(&noisy, 3).unwrap()[0].image, i as u64 * 10);
        }
    }

    #[test]
    fn removed_images_never_appear_and_duplicates_are_errors() {
        let imgs = images(6);
        let idx = index_for(&imgs, 8);
        for (i, f) in imgs.iter().enumerate() {
            idx.insert(i as u64, f).unwrap();
        }
        let e = idx.insert(3, &imgs[0]).unwrap_err();
        assert_eq!(e.kind(), topomap_traits::ErrorKind::InvalidParameter);
        assert!(idx.remove(3).unwrap());
        assert!(!idx.remove(3).unwrap());
        assert!(!idx.remove(77).unwrap());
        assert_eq!(idx.len(), 5);
        for f in &imgs {
            let r = idx.query(f, 10).unwrap();
            assert!(r.iter().all(|c| c.image != 3));
        }
        // The removed image's own features now vote for other images, never for 3.
        assert!(
            idx.query(&imgs[3], 10)
                .unwrap()
                .iter()
                .all(|c| c.image != 3)
        );
        // Re-inserting a removed id stores a new image.
        idx.insert(3, &imgs[3]).unwrap();
        assert_eq!(idx.query(&imgs[3], 2).unwrap()[0].image, 3);
        assert_eq!(idx.len(), 6);
    }

    #[test]
    fn same_features_under_two_ids_and_many_identical_descriptors() {
        let imgs = images(3);
        let idx = index_for(&imgs, 12);
        let flat = fs(vec![imgs[0].descriptors()[0]; 400]);
        idx.insert(1, &flat).unwrap();
        idx.insert(2, &imgs[1]).unwrap();
        idx.insert(4, &imgs[1]).unwrap();
        assert_eq!(idx.descriptor_count(), 700);
        let r = idx.query(&flat, 3).unwrap();
        assert_eq!(r[0].image, 1);
        assert!(idx.remove(1).unwrap());
        assert!(idx.query(&flat, 3).unwrap().iter().all(|c| c.image != 1));
        // Identical images tie; with `ratio ≤ 1` neither wins a vote over the other.
        let r = idx.query(&imgs[1], 3).unwrap();
        assert!(r.iter().all(|c| c.image != 1));
    }

    #[test]
    fn empty_inputs() {
        let imgs = images(2);
        let idx = index_for(&imgs, 8);
        assert!(idx.is_empty());
        assert!(idx.query(&imgs[0], 5).unwrap().is_empty());
        idx.insert(0, &imgs[0]).unwrap();
        assert!(idx.query(&fs(vec![]), 5).unwrap().is_empty());
        assert!(idx.query(&imgs[0], 0).unwrap().is_empty());
        idx.insert(9, &fs(vec![])).unwrap();
        assert_eq!(idx.len(), 2);
        assert!(
            KdTreeIndex::new(
                KdIndexParams {
                    candidates: 0,
                    ..Default::default()
                },
                idx.basis().clone()
            )
            .is_err()
        );
        assert!(
            KdTreeIndex::new(
                KdIndexParams {
                    ratio: 1.5,
                    ..Default::default()
                },
                idx.basis().clone()
            )
            .is_err()
        );
    }

    #[test]
    fn query_excluding_a_stored_image_finds_its_neighbours() {
        // Image 1 is a perturbed copy of image 0; with 0 stored, a plain query of 0 gives every vote
        // to 0 itself (distance 0), so only the excluding query can find 1.
        let mut imgs = images(6);
        imgs[1] = fs(perturbed(imgs[0].descriptors(), 6.0, 3));
        let idx = index_for(&imgs, 16);
        for (i, f) in imgs.iter().enumerate() {
            idx.insert(i as u64, f).unwrap();
        }
        let plain = idx.query(&imgs[0], 3).unwrap();
        assert_eq!(plain[0].image, 0);
        let without = idx.query_excluding(&imgs[0], 3, 0).unwrap();
        assert!(without.iter().all(|c| c.image != 0));
        assert_eq!(without[0].image, 1, "{without:?}");
        assert!(without[0].score > plain.get(1).map_or(0.0, |c| c.score));
    }

    #[test]
    fn queries_run_during_inserts() {
        let imgs = images(24);
        let idx = Arc::new(index_for(&imgs, 16));
        idx.insert(0, &imgs[0]).unwrap();
        let writer = {
            let idx = Arc::clone(&idx);
            let imgs = imgs.clone();
            std::thread::spawn(move || {
                for (i, f) in imgs.iter().enumerate().skip(1) {
                    idx.insert(i as u64, f).unwrap();
                }
            })
        };
        let mut queries = 0;
        while queries < 40 {
            let r = idx.query(&imgs[0], 3).unwrap();
            assert_eq!(r[0].image, 0);
            queries += 1;
        }
        writer.join().unwrap();
        assert_eq!(idx.len(), 24);
        for (i, f) in imgs.iter().enumerate() {
            assert_eq!(idx.query(f, 1).unwrap()[0].image, i as u64);
        }
    }

    #[test]
    fn query_is_deterministic_across_thread_counts() {
        let imgs = images(8);
        let idx = index_for(&imgs, 16);
        for (i, f) in imgs.iter().enumerate() {
            idx.insert(i as u64, f).unwrap();
        }
        let q = fs(perturbed(imgs[2].descriptors(), 8.0, 1));
        let run = |t: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
                .install(|| idx.query(&q, 8).unwrap())
        };
        let a = run(1);
        assert_eq!(a, run(2));
        assert_eq!(a, run(4));
    }
}
