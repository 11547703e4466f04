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
//! ## [`KdTreeMatcher`] — method
//!
//! 1. **PCA** ([`Pca::fit`]): mean and the `dims` leading eigenvectors of the covariance of an
//!    evenly strided subset (`pca_sample`, default 1024) of the train descriptors (nalgebra
//!    `SymmetricEigen` on the 128×128 covariance). The projection is orthonormal, so projected
//!    distances are lower bounds of the exact ones.
//! 2. **Bucket kd-tree** in the projected space (Friedman, Bentley & Finkel 1977): median splits
//!    along the widest dimension down to leaves of at most `leaf_size` points, each leaf stored as
//!    16-point structure-of-arrays blocks.
//! 3. **Search** per query: leaves are visited best-bin-first (Arya & Mount 1993; Beis & Lowe
//!    1997) by increasing distance from the projected query to their bounding box, scanning their
//!    blocks (AVX-512/AVX2 when the CPU has them; identical results either way) for the
//!    `candidates` projected nearest neighbours. Partial sums over the leading dimensions drop a
//!    block early; the search stops when the next box is farther than the current
//!    `candidates`-th projected distance (then the projected top-`candidates` is exact) or after
//!    `checks` scanned points.
//! 4. **Exact re-rank** of the candidates in 128-d with integer distances → the two nearest.
//!
//! When `candidates ≥` the train size, the search is exhaustive and the result equals the exact
//! brute force (tested). [`Algorithm::KiddoKnn`] replaces steps 2–3 by kiddo's exact
//! `ImmutableKdTree` k-nearest search (exact in the projected space, but 5–20× slower at 16–32
//! dimensions: a kd-tree's exact search degenerates there). [`KdTreeMatcher::build`] returns a
//! reusable [`KdTrainIndex`]; [`Matcher::knn2`](topomap_traits::Matcher::knn2) builds and
//! queries (its time includes the build).
//!
//! ## Measured quality (defaults: `dims 24, candidates 48, checks 3584, leaf_size 128`)
//!
//! Definitions (benches/benches/kdtree.rs): *recall@both* = fraction of queries whose returned
//! first and second train indices are the exact first and second (ties by lower index);
//! *recall@1* = same for the first only; *false accepts* = queries accepted by Lowe's ratio test
//! (0.8) on our result but not on the exact result, or accepted by both with a different train
//! index, as a fraction of the exact accepts.
//!
//! OpenCV SIFT descriptors, 20 000 train (boat img1+img3, graf1+graf3), 2 000 queries of boat
//! img2 (not in train): recall@both 0.958, recall@1 0.985, false accepts 0 of 680 exact accepts.
//! Synthetic isotropic Gaussian clusters are the worst case for the projection: queries without
//! a true match there find both neighbours only rarely (≈ 0.02), queries with one nearly always
//! (≥ 0.99; tested with bound 0.97).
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

pub use dist::{dist_sq_u8, dist_sq_u8_scalar};
pub use index::{KdIndexParams, KdTreeIndex};
pub use matcher::{Algorithm, KdTrainIndex, KdTreeMatcher, KdTreeParams};
pub use pca::{MAX_DIMS, Pca, SUPPORTED_DIMS};
