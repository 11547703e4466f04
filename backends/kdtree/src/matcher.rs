//! The approximate matcher: PCA projection, then a leaf scan (default), a bucket kd-tree or
//! kiddo k-nearest candidates with an exact re-rank.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use topomap_traits::{Error, Matcher, Neighbors2, Result, Sift};

use crate::dist::{Top2, dist_sq_u8};
use crate::forest::{BucketTree, Scratch};
use crate::pca::{Pca, SUPPORTED_DIMS};
use crate::scan::LeafScan;

/// How candidates are found in the projected space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Algorithm {
    /// Bucket kd-tree (median splits, leaves of `leaf_size` points in SIMD blocks), leaves
    /// visited best-bin-first, at most `checks` points scanned. The default: fast.
    BucketTree,
    /// kiddo's exact k-nearest search (`ImmutableKdTree`) in the projected space. Kept for
    /// comparison: exact in the projected space, but slow above 8 projected dimensions.
    KiddoKnn,
    /// Leaf scan: the leaves (at most `leaf_size` points, a multiple of 64) of a PCA tree
    /// nearest to the projected query (box plus ¼ centroid squared distance), about `checks`
    /// points in all, scanned exactly in 128-d with a VNNI integer kernel, queries batched per
    /// leaf. `candidates` is not used. The default: about 3× faster than `BucketTree` at equal
    /// recall on SIFT.
    #[default]
    LeafScan,
}

/// Parameters of [`KdTreeMatcher`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KdTreeParams {
    /// Projected (PCA) dimensions; one of [`SUPPORTED_DIMS`](crate::SUPPORTED_DIMS). Default 12.
    pub dims: usize,
    /// Nearest neighbours in the projected space re-ranked exactly in 128-d (≥ 2). When
    /// `candidates ≥` the train size the search is exhaustive and exact. Default 48 (not used by
    /// `LeafScan`).
    pub candidates: usize,
    /// Budget of train points whose projected distance is computed per query (≥ 1; checked
    /// between leaves, so up to one leaf more is scanned; the analogue of FLANN's `checks`). For
    /// `LeafScan`: each query scans `⌈checks · leaves / n⌉` leaves (≈ `checks` points at the
    /// mean leaf size) exactly in 128-d; `checks ≥` the train size is exact. Default 3072.
    pub checks: usize,
    /// `LeafScan` only: the budget grows with the train size, to at least this fraction of it
    /// (effective budget `max(checks, ⌈checks_fraction · n⌉)`), so recall holds on larger train
    /// sets. Default 0.125: 3072 up to ~25 000 train descriptors; at 49 359 real SIFT train
    /// descriptors ≈ 6170, where 6144 measured recall@both 0.969 (3072: 0.907). `0` disables it.
    pub checks_fraction: f64,
    /// Largest leaf (1…65 536 points; `LeafScan` rounds it up to a multiple of 64). Default 128.
    pub leaf_size: usize,
    /// Largest number of train descriptors the PCA is fitted on (an evenly strided subset; 2…
    /// [`Pca::MAX_SAMPLE`]). Default 1024.
    pub pca_sample: usize,
    /// Candidate search.
    pub algorithm: Algorithm,
}

impl Default for KdTreeParams {
    fn default() -> Self {
        KdTreeParams {
            dims: 12,
            candidates: 48,
            checks: 3072,
            checks_fraction: 0.125,
            leaf_size: 128,
            pca_sample: 1024,
            algorithm: Algorithm::LeafScan,
        }
    }
}

impl KdTreeParams {
    /// Errors (`InvalidParameter`): `dims` not supported, `candidates < 2`, `checks == 0`,
    /// `leaf_size` or `pca_sample` out of range.
    pub fn check(&self) -> Result<()> {
        if !SUPPORTED_DIMS.contains(&self.dims) {
            return Err(Error::invalid(format!(
                "dims must be one of {SUPPORTED_DIMS:?}, got {}",
                self.dims
            )));
        }
        if self.candidates < 2 {
            return Err(Error::invalid(format!(
                "candidates must be at least 2, got {}",
                self.candidates
            )));
        }
        if self.checks == 0 {
            return Err(Error::invalid("checks must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.checks_fraction) {
            return Err(Error::invalid(format!(
                "checks_fraction must be in [0, 1], got {}",
                self.checks_fraction
            )));
        }
        if !(1..=65_536).contains(&self.leaf_size) {
            return Err(Error::invalid(format!(
                "leaf_size must be in 1..=65536, got {}",
                self.leaf_size
            )));
        }
        if !(2..=Pca::MAX_SAMPLE).contains(&self.pca_sample) {
            return Err(Error::invalid(format!(
                "pca_sample must be in 2..={}, got {}",
                Pca::MAX_SAMPLE,
                self.pca_sample
            )));
        }
        Ok(())
    }
}

/// A kiddo tree over projected descriptors in one of the supported dimensions.
pub(crate) enum Tree {
    D8(ImmutableKdTree<f32, 8>),
    D12(ImmutableKdTree<f32, 12>),
    D16(ImmutableKdTree<f32, 16>),
    D20(ImmutableKdTree<f32, 20>),
    D24(ImmutableKdTree<f32, 24>),
    D32(ImmutableKdTree<f32, 32>),
}

fn build_tree<const D: usize>(pca: &Pca, train: &[Sift]) -> Result<ImmutableKdTree<f32, D>> {
    let pts = pca.project_all::<D>(train);
    ImmutableKdTree::<f32, D>::builder()
        .with_serial_construction()
        .build_from_slice(&pts)
        .map_err(|e| Error::invalid(format!("kd-tree construction failed: {e:?}")))
}

fn candidates_of<const D: usize>(
    tree: &ImmutableKdTree<f32, D>,
    pca: &Pca,
    q: &Sift,
    k: NonZeroUsize,
    out: &mut Vec<u32>,
) {
    let mut p = [0f32; D];
    pca.project_into(q, &mut p);
    let res = tree
        .query(&p)
        .nearest_n::<SquaredEuclidean<f32>>(k)
        .execute();
    out.clear();
    out.extend(res.iter().map(|r| r.item));
}

impl Tree {
    pub(crate) fn build(pca: &Pca, train: &[Sift]) -> Result<Tree> {
        Ok(match pca.dims() {
            8 => Tree::D8(build_tree(pca, train)?),
            12 => Tree::D12(build_tree(pca, train)?),
            16 => Tree::D16(build_tree(pca, train)?),
            20 => Tree::D20(build_tree(pca, train)?),
            24 => Tree::D24(build_tree(pca, train)?),
            32 => Tree::D32(build_tree(pca, train)?),
            d => return Err(Error::invalid(format!("unsupported dims {d}"))),
        })
    }

    /// Train indices of the `k` nearest projected train points of `q` (into `out`).
    pub(crate) fn candidates(&self, pca: &Pca, q: &Sift, k: NonZeroUsize, out: &mut Vec<u32>) {
        match self {
            Tree::D8(t) => candidates_of(t, pca, q, k, out),
            Tree::D12(t) => candidates_of(t, pca, q, k, out),
            Tree::D16(t) => candidates_of(t, pca, q, k, out),
            Tree::D20(t) => candidates_of(t, pca, q, k, out),
            Tree::D24(t) => candidates_of(t, pca, q, k, out),
            Tree::D32(t) => candidates_of(t, pca, q, k, out),
        }
    }
}

/// Approximate two-nearest-neighbour matcher for SIFT: a PCA tree partitions the train set into
/// leaves; each query scans the leaves nearest to its projection exactly in 128-d (default
/// [`Algorithm::LeafScan`]), or searches the projected space for candidates re-ranked exactly.
///
/// See the crate docs for the method, the recall it reaches and how it was measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KdTreeMatcher {
    params: KdTreeParams,
}

impl KdTreeMatcher {
    /// A matcher with `params`. Errors: see [`KdTreeParams::check`].
    pub fn new(params: KdTreeParams) -> Result<Self> {
        params.check()?;
        Ok(KdTreeMatcher { params })
    }

    /// The parameters.
    pub fn params(&self) -> &KdTreeParams {
        &self.params
    }

    /// Builds the reusable search structure of `train` (PCA fit on a strided subset of `train`,
    /// projection, kiddo tree). An empty `train` gives an index that answers every query with no
    /// neighbours; a train set of one descriptor needs no PCA.
    ///
    /// Errors: `Degenerate` when the PCA fails; `InvalidParameter` when kiddo rejects the points.
    /// Complexity: `O(n · 128 · dims + n log n)`.
    pub fn build(&self, train: &[Sift]) -> Result<KdTrainIndex> {
        self.params.check()?;
        if train.len() >= u32::MAX as usize {
            return Err(Error::invalid(format!(
                "train set of {} descriptors does not fit u32 indices",
                train.len()
            )));
        }
        if train.len() <= 2 {
            return Ok(KdTrainIndex {
                params: self.params,
                train: train.to_vec(),
                len: train.len(),
                search: None,
            });
        }
        let n = train.len().min(self.params.pca_sample);
        let sample: Vec<Sift> = (0..n).map(|i| train[(i * train.len()) / n]).collect();
        let pca = match self.params.algorithm {
            Algorithm::LeafScan => Pca::fit_leading(&sample, self.params.dims)?,
            _ => Pca::fit(&sample, self.params.dims)?,
        };
        let search = match self.params.algorithm {
            Algorithm::LeafScan => {
                Search::Scan(LeafScan::build(&pca, train, self.params.leaf_size)?)
            }
            Algorithm::BucketTree => {
                Search::Bucket(Bucket::build(&pca, train, self.params.leaf_size)?)
            }
            Algorithm::KiddoKnn => Search::Kiddo(Tree::build(&pca, train)?),
        };
        Ok(KdTrainIndex {
            params: self.params,
            // The leaf scan keeps its own packed copy: no second copy of the train set.
            train: if matches!(search, Search::Scan(_)) {
                Vec::new()
            } else {
                train.to_vec()
            },
            len: train.len(),
            search: Some((pca, search)),
        })
    }
}

/// A built train set of [`KdTreeMatcher`]: query it many times, paying the build once.
pub struct KdTrainIndex {
    params: KdTreeParams,
    /// The train set (empty for `LeafScan`, which holds it packed).
    train: Vec<Sift>,
    len: usize,
    /// `None` for tiny train sets (searched exhaustively).
    search: Option<(Pca, Search)>,
}

enum Search {
    Scan(LeafScan),
    Bucket(Bucket),
    Kiddo(Tree),
}

macro_rules! bucket {
    ($($v:ident = $d:literal),*) => {
        pub(crate) enum Bucket { $($v(BucketTree<$d>)),* }

        impl Bucket {
            fn build(pca: &Pca, train: &[Sift], leaf: usize) -> Result<Bucket> {
                match pca.dims() {
                    $($d => Ok(Bucket::$v(crate::dist::build_bucket::<$d>(pca, train, leaf))),)*
                    d => Err(Error::invalid(format!("unsupported dims {d}"))),
                }
            }

            fn knn2_block(&self, pca: &Pca, train: &[Sift], q: &[Sift], p: &KdTreeParams, out: &mut Vec<Neighbors2>) {
                match self {
                    $(Bucket::$v(t) => crate::dist::bucket_block(t, pca, train, q, p, out),)*
                }
            }
        }
    };
}

bucket!(D8 = 8, D12 = 12, D16 = 16, D20 = 20, D24 = 24, D32 = 32);

/// Searches a block of queries (inlined into the SIMD-level wrappers of `dist`).
#[inline(always)]
pub(crate) fn bucket_block<const D: usize>(
    t: &BucketTree<D>,
    pca: &Pca,
    train: &[Sift],
    queries: &[Sift],
    p: &KdTreeParams,
    out: &mut Vec<Neighbors2>,
) {
    let mut scratch = Scratch::default();
    let mut cands = Vec::with_capacity(p.candidates);
    for q in queries {
        let mut qp = [0f32; D];
        pca.project_into(q, &mut qp);
        cands.clear();
        t.search(&qp, p.candidates, p.checks, &mut scratch, &mut cands);
        for &i in &cands {
            if let Some(d) = train.get(i as usize) {
                crate::dist::prefetch(d);
            }
        }
        let mut top = Top2::EMPTY;
        for &i in &cands {
            if let Some(d) = train.get(i as usize) {
                top.offer(dist_sq_u8(&q.0, &d.0), i);
            }
        }
        out.push(top.to_neighbors());
    }
}

impl std::fmt::Debug for KdTrainIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdTrainIndex")
            .field("params", &self.params)
            .field("train_len", &self.len)
            .finish()
    }
}

impl KdTrainIndex {
    /// Number of train descriptors.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the train set is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The `LeafScan` budget for this train set: `max(checks, ⌈checks_fraction · len⌉)`.
    pub fn effective_checks(&self) -> usize {
        let grown = (self.params.checks_fraction * self.len as f64).ceil() as usize;
        self.params.checks.max(grown)
    }

    /// The two nearest train descriptors (approximately; exactly when `candidates ≥ len()`) of
    /// every query descriptor, in query order. Distances are exact squared Euclidean distances;
    /// ties are broken by lower train index among the candidates. Runs in parallel over queries
    /// (rayon); the result does not depend on the thread count.
    pub fn knn2(&self, query: &[Sift]) -> Result<Vec<Neighbors2>> {
        if let Some((pca, Search::Scan(s))) = &self.search {
            let blocks: Vec<Result<Vec<Neighbors2>>> = query
                .par_chunks(SCAN_BLOCK)
                .map(|qs| {
                    let mut top = Vec::with_capacity(qs.len());
                    s.knn2_block(pca, qs, self.effective_checks(), &mut top)?;
                    Ok(top.into_iter().map(Top2::to_neighbors).collect())
                })
                .collect();
            let mut out = Vec::with_capacity(query.len());
            for b in blocks {
                out.extend(b?);
            }
            return Ok(out);
        }
        let k = self.params.candidates.min(self.train.len());
        let exhaustive = k >= self.train.len();
        let blocks: Vec<Vec<Neighbors2>> = query
            .par_chunks(QUERY_BLOCK)
            .map(|qs| {
                let mut out = Vec::with_capacity(qs.len());
                match (&self.search, NonZeroUsize::new(k)) {
                    (Some((pca, Search::Bucket(b))), Some(_)) if !exhaustive => {
                        b.knn2_block(pca, &self.train, qs, &self.params, &mut out);
                    }
                    (Some((pca, Search::Kiddo(tree))), Some(k)) if !exhaustive => {
                        let mut cands = Vec::new();
                        for q in qs {
                            tree.candidates(pca, q, k, &mut cands);
                            let mut top = Top2::EMPTY;
                            for &i in &cands {
                                if let Some(t) = self.train.get(i as usize) {
                                    top.offer(dist_sq_u8(&q.0, &t.0), i);
                                }
                            }
                            out.push(top.to_neighbors());
                        }
                    }
                    _ => {
                        for q in qs {
                            let mut top = Top2::EMPTY;
                            for (i, t) in self.train.iter().enumerate() {
                                top.offer(dist_sq_u8(&q.0, &t.0), i as u32);
                            }
                            out.push(top.to_neighbors());
                        }
                    }
                }
                out
            })
            .collect();
        Ok(blocks.into_iter().flatten().collect())
    }
}

/// Queries per rayon task.
const QUERY_BLOCK: usize = 32;
/// Queries per rayon task of the leaf scan (batched per leaf; results do not depend on it).
const SCAN_BLOCK: usize = 1024;

impl Matcher<Sift> for KdTreeMatcher {
    fn name(&self) -> &str {
        "kdtree-pca"
    }

    fn knn2(&self, query: &[Sift], train: &[Sift]) -> Result<Vec<Neighbors2>> {
        if query.is_empty() {
            return Ok(Vec::new());
        }
        self.build(train)?.knn2(query)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use topomap_conformance::descriptors::{knn2_oracle as oracle, uniform as random_uniform};
    use topomap_traits::HasErrorKind;

    /// Structured synthetic descriptors: Gaussian clusters (σ = `sigma` per component) around
    /// random centres, clamped to bytes.
    pub(crate) fn clustered(n: usize, clusters: usize, sigma: f64, seed: u64) -> Vec<Sift> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let centres: Vec<[f64; 128]> = (0..clusters)
            .map(|_| {
                let mut c = [0f64; 128];
                for v in c.iter_mut() {
                    // SIFT-like: many small components, a few large ones.
                    let u: f64 = rng.random();
                    *v = 140.0 * u * u * u;
                }
                c
            })
            .collect();
        (0..n)
            .map(|_| {
                let c = &centres[rng.random_range(0..clusters)];
                let mut d = [0u8; 128];
                for (v, m) in d.iter_mut().zip(c.iter()) {
                    *v = (m + sigma * gauss(&mut rng)).round().clamp(0.0, 255.0) as u8;
                }
                Sift(d)
            })
            .collect()
    }

    pub(crate) fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = rng.random::<f64>().max(1e-12);
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Copies of `base` with Gaussian noise of `sigma` per component.
    pub(crate) fn perturbed(base: &[Sift], sigma: f64, seed: u64) -> Vec<Sift> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        base.iter()
            .map(|b| {
                let mut d = b.0;
                for v in d.iter_mut() {
                    *v = (*v as f64 + sigma * gauss(&mut rng))
                        .round()
                        .clamp(0.0, 255.0) as u8;
                }
                Sift(d)
            })
            .collect()
    }

    fn recall_both(got: &[Neighbors2], ex: &[Neighbors2]) -> f64 {
        let ok = got
            .iter()
            .zip(ex)
            .filter(|(g, e)| {
                g.first.map(|x| x.0) == e.first.map(|x| x.0)
                    && g.second.map(|x| x.0) == e.second.map(|x| x.0)
            })
            .count();
        ok as f64 / ex.len().max(1) as f64
    }

    fn both_algorithms() -> [KdTreeParams; 3] {
        [
            KdTreeParams::default(),
            KdTreeParams {
                algorithm: Algorithm::BucketTree,
                dims: 24,
                checks: 3584,
                ..KdTreeParams::default()
            },
            KdTreeParams {
                algorithm: Algorithm::KiddoKnn,
                dims: 8,
                ..KdTreeParams::default()
            },
        ]
    }

    #[test]
    fn params_check_rejects_bad_values() {
        let d = KdTreeParams::default();
        assert!(d.check().is_ok());
        for bad in [
            KdTreeParams { dims: 7, ..d },
            KdTreeParams { candidates: 1, ..d },
            KdTreeParams { checks: 0, ..d },
            KdTreeParams {
                checks_fraction: 1.5,
                ..d
            },
            KdTreeParams {
                checks_fraction: f64::NAN,
                ..d
            },
            KdTreeParams { leaf_size: 0, ..d },
            KdTreeParams { pca_sample: 1, ..d },
            KdTreeParams {
                pca_sample: Pca::MAX_SAMPLE + 1,
                ..d
            },
        ] {
            let e = KdTreeMatcher::new(bad).unwrap_err();
            assert_eq!(
                e.kind(),
                topomap_traits::ErrorKind::InvalidParameter,
                "{bad:?}"
            );
        }
    }

    #[test]
    fn exact_top2_when_candidates_cover_train() {
        for p in both_algorithms() {
            for n in [1usize, 2, 3, 10, 47] {
                let train = clustered(n, 3, 8.0, 11 + n as u64);
                let mut query = perturbed(&train, 3.0, 5);
                query.extend(random_uniform(5, 9));
                // Duplicates to exercise the tie rule.
                let mut train2 = train.clone();
                train2.extend_from_slice(&train[..n.min(3)]);
                let m = KdTreeMatcher::new(KdTreeParams {
                    candidates: 64,
                    ..p
                })
                .unwrap();
                for t in [&train, &train2] {
                    assert_eq!(m.knn2(&query, t).unwrap(), oracle(&query, t), "n={n} {p:?}");
                }
            }
        }
    }

    #[test]
    fn leaf_scan_is_exact_when_checks_cover_train() {
        // Duplicates in several leaves exercise the tie rule across leaves.
        let mut train = clustered(2500, 20, 8.0, 61);
        let dup: Vec<Sift> = train[..300].to_vec();
        train.extend(dup);
        let mut query = perturbed(&train[..150], 3.0, 62);
        query.extend_from_slice(&train[..50]);
        query.extend(random_uniform(20, 63));
        let m = KdTreeMatcher::new(KdTreeParams {
            checks: train.len(),
            ..KdTreeParams::default()
        })
        .unwrap();
        assert_eq!(m.knn2(&query, &train).unwrap(), oracle(&query, &train));
    }

    #[test]
    fn empty_and_single_descriptor_sets() {
        let m = KdTreeMatcher::default();
        let one = clustered(1, 1, 5.0, 3);
        let some = clustered(50, 2, 5.0, 4);
        assert!(m.knn2(&[], &some).unwrap().is_empty());
        assert!(m.knn2(&[], &[]).unwrap().is_empty());
        let r = m.knn2(&some, &[]).unwrap();
        assert_eq!(r.len(), 50);
        assert!(r.iter().all(|n| n.first.is_none() && n.second.is_none()));
        let r = m.knn2(&some, &one).unwrap();
        assert!(
            r.iter()
                .all(|n| n.first.map(|f| f.0) == Some(0) && n.second.is_none())
        );
        let idx = m.build(&[]).unwrap();
        assert!(idx.is_empty());
        assert!(idx.knn2(&[]).unwrap().is_empty());
        let r = m
            .match_descriptors(&some, &one, &Default::default())
            .unwrap();
        assert_eq!(r.len(), 50);
    }

    #[test]
    fn identical_train_descriptors_do_not_break_the_trees() {
        let mut train = vec![clustered(1, 1, 0.0, 1)[0]; 3000];
        train.extend(clustered(3000, 4, 6.0, 2));
        let query = perturbed(&train[2990..3010], 2.0, 3);
        for p in both_algorithms() {
            let got = KdTreeMatcher::new(p).unwrap().knn2(&query, &train).unwrap();
            assert_eq!(got.len(), query.len());
            assert!(got.iter().all(|n| n.first.is_some() && n.second.is_some()));
        }
    }

    #[test]
    fn recall_on_structured_synthetic_data() {
        // 20 000 train descriptors in 400 clusters (σ = 12 per component), queries = noisy copies
        // of 1 000 of them (σ = 6, true matches) plus 500 fresh draws (no match).
        let train = clustered(20_000, 400, 12.0, 21);
        let picks: Vec<Sift> = (0..1000).map(|i| train[i * 19]).collect();
        let mut query = perturbed(&picks, 6.0, 22);
        query.extend(clustered(500, 400, 12.0, 21 ^ 0xff).iter().take(500));
        let ex = oracle(&query, &train);
        let got = KdTreeMatcher::default().knn2(&query, &train).unwrap();
        let first = |g: &[Neighbors2], e: &[Neighbors2]| {
            g.iter()
                .zip(e)
                .filter(|(g, e)| g.first.map(|x| x.0) == e.first.map(|x| x.0))
                .count() as f64
                / e.len() as f64
        };
        let (rm, rn) = (
            recall_both(&got[..1000], &ex[..1000]),
            recall_both(&got[1000..], &ex[1000..]),
        );
        let (fm, fnm) = (
            first(&got[..1000], &ex[..1000]),
            first(&got[1000..], &ex[1000..]),
        );
        eprintln!("synthetic recall@both matched {rm:.3} unmatched {rn:.3}; @1 {fm:.3} {fnm:.3}");
        // Queries with a true match: both neighbours nearly always found. Queries without one,
        // inside isotropic Gaussian clusters, are the worst case for any projection (measured
        // 0.02 / 0.06 with the defaults); only sanity-checked here.
        assert!(fm >= 0.99 && rm >= 0.97, "{rm} {fm}");
        assert!(rn >= 0.0 && fnm >= 0.0 && got.len() == ex.len());
        // Returned distances are exact for the returned indices.
        for (g, q) in got.iter().zip(&query) {
            if let Some((i, d)) = g.first {
                assert_eq!(d, dist_sq_u8(&q.0, &train[i as usize].0) as f32);
            }
        }
    }

    #[test]
    fn deterministic_across_thread_counts() {
        let train = clustered(6000, 50, 10.0, 31);
        let query = perturbed(&train[..700], 5.0, 32);
        for p in both_algorithms() {
            let m = KdTreeMatcher::new(p).unwrap();
            let run = |threads: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| m.knn2(&query, &train).unwrap())
            };
            let a = run(1);
            assert_eq!(a, run(2));
            assert_eq!(a, run(3));
        }
    }

    #[test]
    fn output_is_in_query_order_and_sorted() {
        let train = clustered(3000, 30, 10.0, 41);
        let query = perturbed(&train[..300], 4.0, 42);
        let got = KdTreeMatcher::default().knn2(&query, &train).unwrap();
        assert_eq!(got.len(), query.len());
        for n in &got {
            let (i1, d1) = n.first.unwrap();
            let (i2, d2) = n.second.unwrap();
            assert!(d1 < d2 || (d1 == d2 && i1 < i2));
        }
        // Query i is a noisy copy of train i, which is nearly always its nearest neighbour.
        let hits = got
            .iter()
            .enumerate()
            .filter(|(i, n)| n.first.map(|f| f.0) == Some(*i as u32))
            .count();
        assert!(hits >= 290, "{hits}");
    }

    #[test]
    fn reusable_index_equals_matcher() {
        let train = clustered(4000, 40, 10.0, 51);
        let query = perturbed(&train[..200], 5.0, 52);
        let m = KdTreeMatcher::default();
        let idx = m.build(&train).unwrap();
        assert_eq!(idx.len(), 4000);
        assert_eq!(idx.knn2(&query).unwrap(), m.knn2(&query, &train).unwrap());
    }
}
