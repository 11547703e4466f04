//! # topomap-kdtree
//!
//! Approximate two-nearest-neighbour matching of SIFT descriptors with a kd-tree in a PCA
//! subspace, and an image index voting with nearest descriptors.
//!
//! ## Conventions and units
//!
//! Descriptors are [`Sift`](topomap_traits::Sift) bytes (0…255); distances are squared
//! Euclidean distances in those units, computed exactly in integers ([`dist_sq_u8`]) and returned
//! as `f32` (exactly: at most `128·255² < 2²⁴`). Train indices are `u32`.
//! Ties are broken by the lower train index. Everything is deterministic: there is no random
//! choice, and results are bit-identical with any rayon thread count.
//!
//! ## [`KdTreeMatcher`] — method (default [`Algorithm::LeafScan`])
//!
//! 1. **PCA** ([`Pca::fit_leading`]): mean and the `dims` leading principal axes of the
//!    covariance of an evenly strided subset (`pca_sample`, default 1024) of the train
//!    descriptors, by subspace iteration and a Rayleigh–Ritz step.
//! 2. **Partition** (a PCA tree): median splits of the projected train points, along principal
//!    axis `depth mod dims`, at multiples of 64 points, down to leaves of at most `leaf_size`
//!    points; each leaf's descriptors are packed for an AVX-512 VNNI integer kernel (the layout
//!    of `topomap-brute`'s exact kernel), with its projected bounding box and centroid.
//! 3. **Leaf choice** per query: the `⌈checks · leaves / n⌉` leaves with the smallest key
//!    `box² + ¼·centroid²` (squared distances from the projected query to the leaf's bounding
//!    box and centroid; ties by leaf index), i.e. about `checks` points.
//! 4. **Exact scan**: the queries visiting a leaf are batched (6 at a time against 64 points per
//!    tile, `vpdpbusd`, exact `i32`), so every visited point's 128-d distance is exact; the two
//!    nearest over the visited leaves are returned (ties by lower train index). This is an
//!    inverted-file (IVF) search with kd-tree cells. Without VNNI a scalar kernel gives the
//!    identical result (tested).
//!
//! When `checks ≥` the train size every leaf is scanned and the result equals the exact brute
//! force (tested, with duplicates). [`Algorithm::BucketTree`] (the previous default) searches
//! the same kind of tree best-bin-first in the projected space for `candidates` neighbours and
//! re-ranks them exactly; [`Algorithm::KiddoKnn`] uses kiddo's exact projected k-nearest search.
//! [`KdTreeMatcher::build`] returns a reusable [`KdTrainIndex`];
//! [`Matcher::knn2`](topomap_traits::Matcher::knn2) builds and queries (its time includes the
//! build).
//!
//! ## Measured quality (defaults: `LeafScan, dims 12, checks 3072, leaf_size 128`)
//!
//! Definitions (benches/benches/kdtree.rs): *recall@both* = fraction of queries whose returned
//! first and second train indices are the exact first and second (ties by lower index);
//! *recall@1* = same for the first only; *false accepts* = queries accepted by Lowe's ratio test
//! (0.8) on our result but not on the exact result, or accepted by both with a different train
//! index, as a fraction of the exact accepts.
//!
//! OpenCV SIFT descriptors, 20 000 train (boat img1+img3, graf1+graf3), 2 000 queries of boat
//! img2 (not in train): recall@both ≈ 0.96, recall@1 ≈ 0.98, no false accepts of 680 exact
//! accepts, build + query ≈ 13–15 ms on one thread, about half of the exact VNNI brute force
//! (≈ 26 ms). With ~49 000 train a fixed budget of 3072 gives recall@both ≈ 0.91; the default
//! `checks_fraction` (0.125) grows the budget to ≈ 6170 there: recall@both 0.969, recall@1
//! 0.986, 0.15 % false accepts, 32 ms = 0.49× the brute force (66 ms). Synthetic isotropic Gaussian clusters are the worst
//! case for the projection; queries with a true match find both neighbours nearly always
//! (tested, ≥ 0.97).
//!
//! ## [`KdTreeIndex`]
//!
//! An [`ImageIndex`](topomap_traits::ImageIndex) over a kiddo `MutableKdTree` in the fixed PCA
//! space given at construction (see its docs for insertion, removal and the vote rule).
//!
//! ```
//! use topomap_kdtree::{KdTreeMatcher, KdTreeParams};
//! use topomap_traits::{Matcher, Sift};
//! let train: Vec<Sift> = (0..500u32)
//!     .map(|i| { let mut d = [0u8; 128]; for (j, v) in d.iter_mut().enumerate() { *v = ((i * 31 + j as u32 * 17) % 256) as u8; } Sift(d) })
//!     .collect();
//! let query = vec![train[42], train[7]];
//! let m = KdTreeMatcher::new(KdTreeParams::default()).unwrap();
//! let nn = m.knn2(&query, &train).unwrap();
//! assert_eq!(nn[0].first, Some((42, 0.0)));
//! // Many queries against one train set: build once.
//! let index = m.build(&train).unwrap();
//! assert_eq!(index.knn2(&query).unwrap(), nn);
//! ```
#![deny(missing_docs)]

mod dist;
mod forest;
mod index;
mod matcher;
mod pca;
mod scan;
mod vnni;

pub use dist::{dist_sq_u8, dist_sq_u8_scalar};
pub use index::{KdIndexParams, KdTreeIndex};
pub use matcher::{Algorithm, KdTrainIndex, KdTreeMatcher, KdTreeParams};
pub use pca::{MAX_DIMS, Pca, SUPPORTED_DIMS};
