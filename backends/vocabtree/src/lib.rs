//! A vocabulary-tree image index after Nistér & Stewénius, "Scalable Recognition with a Vocabulary
//! Tree" (CVPR 2006), implementing [`ImageIndex<Sift>`](topomap_traits::ImageIndex).
//!
//! * [`Vocabulary`] — hierarchical k-means over SIFT bytes ([`Vocabulary::train`], seeded
//!   k-means++, deterministic for any rayon thread count), default branching 10 × depth 6 (up to
//!   10^6 words). Centres are stored as **bytes** (`u8 × 128`, rounded means) and
//!   [`quantize`](Vocabulary::quantize) descends greedily with exact integer squared distances
//!   (an AVX2 build of the same integer kernel is used when the CPU has it). Each word carries an
//!   **idf fixed at training time**, `ln(N_train_images / n_i)` with a stop list (words in more
//!   than `stop_fraction` of the training images get 0). Fixing idf is what makes an insertion
//!   `O(features)`: no global re-weighting or re-normalization is ever needed. Versioned,
//!   checksummed serialization ([`Vocabulary::to_bytes`], [`save`](Vocabulary::save)) and a stable
//!   64-bit content hash ([`Vocabulary::hash`]). [`Vocabulary::random`] builds a full synthetic tree
//!   for large-scale benchmarks.
//! * [`VocabTreeIndex`] — an inverted file (4 bytes per posting: 24-bit slot + 8-bit saturating
//!   tf), a per-image inverse L1 norm, tombstones with [`compact`](VocabTreeIndex::compact), and a
//!   direct file (8 bytes per feature: word + feature index) for candidate correspondences.
//!
//! ## Scoring
//! Images are L1-normalized tf-idf vectors `v_i = tf_i · idf_i / Σ_j tf_j · idf_j`. The index
//! reports `score = 2 − ‖q − d‖₁`, evaluated over shared words only with Nistér's identity
//! `‖q − d‖₁ = 2 + Σ_{qᵢ≠0, dᵢ≠0} (|qᵢ − dᵢ| − qᵢ − dᵢ)`, i.e. `score = Σ_shared 2·min(qᵢ, dᵢ)` —
//! in `[0, 2]`, higher is more similar, 2 for identical word histograms. Results: descending score,
//! ties by ascending id, at most `k`, only `score > 0`, removed images never. Each candidate carries
//! correspondences `(query feature, stored feature)` of features quantized to the same word, at most
//! [`IndexParams::max_pairs_per_word`] per word (default 4), in lexicographic order.
//!
//! ## Limits
//! At most 2^24 = 16 777 216 slots per index (removed images hold their slot until
//! [`compact`](VocabTreeIndex::compact)); tf saturates at 255 per word and image (for the stored and
//! the query vector alike); at most 2^32 − 1 features per image.
//!
//! ## File format and memory mapping
//! Little-endian, version 1, a 256-byte header and seven 64-byte-aligned flat arrays (layout in the
//! `format` module source), bound to the vocabulary's hash: opening with another vocabulary fails with
//! [`ErrorKind::InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter); any truncation or
//! corruption fails with [`ErrorKind::CorruptData`](topomap_traits::ErrorKind::CorruptData).
//! [`VocabTreeIndex::open`] maps the file with memmap2 and verifies it **fully** (header and
//! every section's CRC-32, layout, offset monotonicity, id order, norms); posting slots are
//! bounds-checked as they are read. The one `unsafe` block of the crate (`Mmap::map`) lives in the
//! `mmap` module; it is sound under the documented requirement that **the file is not modified or
//! truncated while it is mapped** ([`save`](VocabTreeIndex::save) writes a temporary file and renames
//! it, so it never modifies a mapped file); [`VocabTreeIndex::open_in_memory`] copies the file
//! instead. [`to_bytes`](VocabTreeIndex::to_bytes) / [`from_bytes`](VocabTreeIndex::from_bytes)
//! give the same format in memory.
//!
//! ## Concurrency
//! Queries take a shared lock; an insertion quantizes and prepares the image without the lock and
//! holds the exclusive lock only to append it (`O(features)`), so queries interleave with long
//! insertion batches. [`compact`](VocabTreeIndex::compact) holds the exclusive lock throughout.
//!
//! ```
//! use std::sync::Arc;
//! use topomap_traits::{FeatureSet, ImageIndex, Keypoint, Sift};
//! use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};
//!
//! // Two "places" with distinct descriptors; train a tiny vocabulary on them.
//! let place = |base: u8| -> Vec<Sift> { (0..6u8).map(|j| Sift([base + 20 * j; 128])).collect() };
//! let (a, b) = (place(0), place(130));
//! let params = VocabParams { branching: 4, depth: 2, stop_fraction: 1.0, ..Default::default() };
//! let voc = Arc::new(Vocabulary::train(&[&a, &b], &params, &mut |_| {}).unwrap());
//! let index = VocabTreeIndex::new(voc, IndexParams::default());
//! let kp = Keypoint { x: 0.0, y: 0.0, scale: 1.0, orientation: 0.0, response: 1.0, octave: 0 };
//! let set = |d: Vec<Sift>| FeatureSet::new(vec![kp; d.len()], d).unwrap();
//! index.insert(1, &set(a.clone())).unwrap();
//! index.insert(2, &set(b)).unwrap();
//! let hits = index.query(&set(a), 5).unwrap();
//! assert_eq!(hits[0].image, 1);
//! assert!((hits[0].score - 2.0).abs() < 1e-5);
//! ```
#![deny(missing_docs)]

mod format;
mod index;
mod mmap;
mod simd;
mod util;
pub mod vocab;

pub use index::{IndexParams, IndexStats, VocabTreeIndex};
pub use vocab::{Progress, VocabParams, Vocabulary, WordId};

#[cfg(test)]
mod tests;
