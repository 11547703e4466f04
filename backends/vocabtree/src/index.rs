//! The inverted-file image index over a vocabulary tree.

use std::cell::RefCell;
use std::collections::{BinaryHeap, HashMap};
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::{Arc, RwLock, RwLockReadGuard, RwLockWriteGuard};

use topomap_traits::{Candidate, Error, FeatureSet, ImageId, ImageIndex, Result, Sift};

use crate::format::{self, Base, MAX_SLOTS, NSEC, Storage};
use crate::util::{CrcWriter, corrupt};
use crate::vocab::{Vocabulary, WordId};

/// Parameters of a [`VocabTreeIndex`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexParams {
    /// Cap on the candidate correspondences emitted per shared word: a word with `a` query features
    /// and `b` stored features yields the first `min(a·b, cap)` pairs in lexicographic
    /// `(query feature, stored feature)` order. Default 4; 0 disables correspondences.
    pub max_pairs_per_word: u32,
}

impl Default for IndexParams {
    fn default() -> Self {
        IndexParams {
            max_pairs_per_word: 4,
        }
    }
}

/// Sizes of an index (logical bytes of its arrays, not allocator capacity).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IndexStats {
    /// Stored (live) images.
    pub images: usize,
    /// Slots in use, including removed images not yet compacted away.
    pub slots: usize,
    /// Features in the direct index (including those of removed, not yet compacted images).
    pub features: u64,
    /// Postings (one per distinct non-stop word per image).
    pub postings: u64,
    /// Bytes of postings (4 per posting).
    pub posting_bytes: u64,
    /// Bytes of the direct index (8 per feature).
    pub direct_bytes: u64,
    /// Bytes per slot: id 8, inverse norm 4, direct offset 8, id order 4 (file) or hash-map entry
    /// (in memory).
    pub per_image_bytes: u64,
    /// Bytes per vocabulary word (posting offsets, 8 per word in the file).
    pub per_word_bytes: u64,
    /// Heap bytes held by the in-memory (not yet compacted) part, by allocated capacity: per-word
    /// posting vectors (24-byte headers + capacity), direct entries, per-image arrays and the id map.
    pub delta_heap_bytes: u64,
}

/// An image prepared for insertion or a query: direct entries, weighted words, inverse norm.
struct Prepared {
    /// `word << 32 | feature`, sorted.
    direct: Vec<u64>,
    /// `(word, tf)` of the distinct words with non-zero idf, ascending.
    words: Vec<(u32, u32)>,
    /// `1 / Σ tf·idf` (0 for an empty vector).
    inv_norm: f32,
}

#[derive(Default)]
struct State {
    base: Option<Base>,
    base_dead: Vec<bool>,
    /// Per word, postings `slot << 8 | tf` of images inserted since the last compaction (empty Vec
    /// until the first insertion).
    delta_postings: Vec<Vec<u32>>,
    delta_ids: Vec<u64>,
    delta_inv: Vec<f32>,
    /// Start of each delta image's direct entries (`len = images + 1`).
    delta_dstart: Vec<u64>,
    delta_direct: Vec<u64>,
    delta_dead: Vec<bool>,
    delta_map: HashMap<u64, u32>,
    live: usize,
}

impl State {
    fn n_base(&self) -> usize {
        self.base.as_ref().map_or(0, |b| b.n_images)
    }

    fn n_slots(&self) -> usize {
        self.n_base() + self.delta_ids.len()
    }

    /// The live slot of `id`.
    fn lookup(&self, id: u64) -> Option<usize> {
        if let Some(b) = &self.base
            && let Some(s) = b.find(id)
            && !self.base_dead.get(s).copied().unwrap_or(true)
        {
            return Some(s);
        }
        self.delta_map.get(&id).map(|&d| self.n_base() + d as usize)
    }

    fn is_dead(&self, slot: usize) -> bool {
        let nb = self.n_base();
        if slot < nb {
            self.base_dead.get(slot).copied().unwrap_or(true)
        } else {
            self.delta_dead.get(slot - nb).copied().unwrap_or(true)
        }
    }

    fn id(&self, slot: usize) -> Option<u64> {
        let nb = self.n_base();
        if slot < nb {
            self.base.as_ref()?.id(slot)
        } else {
            self.delta_ids.get(slot - nb).copied()
        }
    }

    fn inv_norm(&self, slot: usize) -> Option<f32> {
        let nb = self.n_base();
        if slot < nb {
            self.base.as_ref()?.inv_norm(slot)
        } else {
            self.delta_inv.get(slot - nb).copied()
        }
    }

    fn direct(&self, slot: usize) -> Result<Vec<u64>> {
        let nb = self.n_base();
        if slot < nb {
            match &self.base {
                Some(b) => b.direct(slot),
                None => Err(corrupt("no base")),
            }
        } else {
            let d = slot - nb;
            let (Some(&s), Some(&e)) = (self.delta_dstart.get(d), self.delta_dstart.get(d + 1))
            else {
                return Err(corrupt("delta slot out of range"));
            };
            self.delta_direct
                .get(s as usize..e as usize)
                .map(|x| x.to_vec())
                .ok_or_else(|| corrupt("delta direct range out of bounds"))
        }
    }
}

/// A vocabulary-tree image index (Nistér & Stewénius, CVPR 2006): an inverted file over the
/// vocabulary's words plus a direct file for candidate correspondences.
///
/// **Scoring.** An image is the vector `v_i = tf_i · idf_i` over words `i` (`tf` = number of its
/// features quantized to word `i`, saturating at 255; `idf` fixed by the [`Vocabulary`]), normalized
/// to unit L1 norm. With query `q` and stored `d`, Nistér's trick evaluates
/// `‖q − d‖₁ = 2 + Σ_{i: qᵢ≠0, dᵢ≠0} (|qᵢ − dᵢ| − qᵢ − dᵢ)` over shared words only, and the index
/// reports **`score = 2 − ‖q − d‖₁ = Σ_shared 2·min(qᵢ, dᵢ)`** in `[0, 2]` (2 = identical word
/// histograms), computed in `f32` in ascending word order (so it is bit-identical whatever the
/// insertion order). Only images with `score > 0` are returned.
///
/// **Memory.** One 4-byte posting per (image, distinct non-stop word): `slot << 8 | tf`, i.e. at most
/// 2^24 = 16 777 216 slots per index (removed images keep their slot until [`compact`]) and tf
/// saturating at 255. The direct index stores 8 bytes per feature (`word: u32`, `feature: u32`),
/// sorted by word. Per image: id (8), inverse L1 norm (`f32`, 4), direct offset (8), id order (4).
/// Per vocabulary word: an 8-byte posting offset in the file.
///
/// **Updates.** The index is a read-only base (a parsed file image, owned or memory-mapped) plus an
/// in-memory delta of images inserted since; removals are tombstones. Insertion is `O(features)`
/// (idf is fixed, no re-normalization of others). [`compact`] merges both and drops tombstones.
///
/// **Concurrency.** Internally an `RwLock`: queries share the read lock; an insertion prepares the
/// image (quantization, sorting, norm) without the lock and holds the write lock only to append, so
/// queries interleave with a long batch of insertions. [`compact`] holds the write lock throughout.
///
/// [`compact`]: VocabTreeIndex::compact
pub struct VocabTreeIndex {
    vocab: Arc<Vocabulary>,
    params: IndexParams,
    state: RwLock<State>,
}

thread_local! {
    /// Per-thread score accumulator (all zero between queries) and touched-slot list.
    static SCRATCH: RefCell<(Vec<f32>, Vec<u32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Heap entry ordered by "worse": lower score, then higher id.
#[derive(Clone, Copy)]
struct Ranked {
    score: f32,
    id: u64,
    slot: u32,
}

impl PartialEq for Ranked {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Ranked {}
impl PartialOrd for Ranked {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Ranked {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.score.total_cmp(&self.score).then(self.id.cmp(&o.id))
    }
}

#[inline]
fn weight(tf: u32, idf: f32, inv_norm: f32) -> f32 {
    (tf as f32 * idf) * inv_norm
}

impl VocabTreeIndex {
    /// An empty index over `vocabulary`.
    ///
    /// ```
    /// use std::sync::Arc;
    /// use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};
    /// let voc = Arc::new(Vocabulary::random(&VocabParams { depth: 2, ..Default::default() }).unwrap());
    /// let index = VocabTreeIndex::new(voc, IndexParams::default());
    /// index.insert_words(7, &[1, 2, 3, 3]).unwrap();
    /// index.insert_words(8, &[4, 5, 6]).unwrap();
    /// let hits = index.query_words(&[1, 2, 3], 10).unwrap();
    /// assert_eq!(hits[0].image, 7);
    /// assert_eq!(hits.len(), 1);
    /// ```
    pub fn new(vocabulary: Arc<Vocabulary>, params: IndexParams) -> Self {
        VocabTreeIndex {
            vocab: vocabulary,
            params,
            state: RwLock::new(State::default()),
        }
    }

    fn with_base(vocabulary: &Arc<Vocabulary>, base: Base) -> Self {
        let n = base.n_images;
        let st = State {
            base: Some(base),
            base_dead: vec![false; n],
            delta_dstart: vec![0],
            live: n,
            ..State::default()
        };
        VocabTreeIndex {
            vocab: Arc::clone(vocabulary),
            params: IndexParams::default(),
            state: RwLock::new(st),
        }
    }

    /// Changes the query parameters.
    pub fn set_params(&mut self, params: IndexParams) {
        self.params = params;
    }

    /// The vocabulary.
    pub fn vocabulary(&self) -> &Arc<Vocabulary> {
        &self.vocab
    }

    fn read(&self) -> RwLockReadGuard<'_, State> {
        self.state.read().unwrap_or_else(|e| e.into_inner())
    }

    fn write(&self) -> RwLockWriteGuard<'_, State> {
        self.state.write().unwrap_or_else(|e| e.into_inner())
    }

    fn prepare(&self, words: &[WordId]) -> Result<Prepared> {
        let nw = self.vocab.n_words();
        if words.len() > u32::MAX as usize {
            return Err(Error::invalid("more than 2^32 − 1 features"));
        }
        let mut direct = Vec::with_capacity(words.len());
        for (f, &w) in words.iter().enumerate() {
            if w as usize >= nw {
                return Err(Error::invalid(format!(
                    "word {w} of feature {f} out of range (vocabulary has {nw})"
                )));
            }
            direct.push(((w as u64) << 32) | f as u64);
        }
        direct.sort_unstable();
        let idf = self.vocab.idf();
        let mut out = Vec::new();
        let mut norm = 0f64;
        let mut i = 0;
        while i < direct.len() {
            let w = (direct[i] >> 32) as u32;
            let mut j = i + 1;
            while j < direct.len() && (direct[j] >> 32) as u32 == w {
                j += 1;
            }
            let tf = ((j - i) as u32).min(255);
            let x = weight(tf, idf.get(w as usize).copied().unwrap_or(0.0), 1.0);
            if x > 0.0 {
                out.push((w, tf));
                norm += x as f64;
            }
            i = j;
        }
        let inv_norm = if norm > 0.0 { (1.0 / norm) as f32 } else { 0.0 };
        Ok(Prepared {
            direct,
            words: out,
            inv_norm,
        })
    }

    /// Adds an image given the word of each of its features (`words[f]` = word of feature `f`),
    /// bypassing quantization (used by [`insert`](ImageIndex::insert), and directly for synthetic
    /// large-scale tests). An image whose words all have idf 0 is stored but never returned.
    ///
    /// Errors (`InvalidParameter`): `id` already stored, a word out of range, more than 2^24 slots
    /// (call [`compact`](VocabTreeIndex::compact)). Complexity: `O(f log f)` for `f` features,
    /// of which only the final append holds the write lock.
    pub fn insert_words(&self, id: ImageId, words: &[WordId]) -> Result<()> {
        let p = self.prepare(words)?;
        let mut st = self.write();
        if st.lookup(id).is_some() {
            return Err(Error::invalid(format!(
                "image {id} is already in the index"
            )));
        }
        let slot = st.n_slots();
        if slot >= MAX_SLOTS {
            return Err(Error::invalid(format!(
                "index full: {MAX_SLOTS} slots (24-bit postings); compact() to reclaim removed ones"
            )));
        }
        if st.delta_postings.is_empty() {
            st.delta_postings = vec![Vec::new(); self.vocab.n_words()];
        }
        if st.delta_dstart.is_empty() {
            st.delta_dstart.push(0);
        }
        let packed = (slot as u32) << 8;
        for &(w, tf) in &p.words {
            if let Some(list) = st.delta_postings.get_mut(w as usize) {
                list.push(packed | tf);
            }
        }
        let d = st.delta_ids.len() as u32;
        st.delta_ids.push(id);
        st.delta_inv.push(p.inv_norm);
        st.delta_direct.extend_from_slice(&p.direct);
        let end = st.delta_direct.len() as u64;
        st.delta_dstart.push(end);
        st.delta_dead.push(false);
        st.delta_map.insert(id, d);
        st.live += 1;
        Ok(())
    }

    /// The `k` best stored images for a query given as words (`words[f]` = word of query feature
    /// `f`), with scores and candidate correspondences as documented on the type.
    ///
    /// Errors: a word out of range (`InvalidParameter`); a corrupt posting found in a mapped file
    /// (`CorruptData`). Complexity: `O(Σ posting lengths of the query's words + k · features)`.
    pub fn query_words(&self, words: &[WordId], k: usize) -> Result<Vec<Candidate>> {
        let q = self.prepare(words)?;
        if k == 0 || q.words.is_empty() {
            return Ok(Vec::new());
        }
        let st = self.read();
        let ranked = SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut s) => {
                let (acc, touched) = &mut *s;
                self.score(&st, &q, k, acc, touched)
            }
            Err(_) => self.score(&st, &q, k, &mut Vec::new(), &mut Vec::new()),
        })?;
        let cap = self.params.max_pairs_per_word as usize;
        let mut out = Vec::with_capacity(ranked.len());
        for r in ranked {
            let correspondences = if cap > 0 {
                pairs(&q.direct, &st.direct(r.slot as usize)?, cap)
            } else {
                Vec::new()
            };
            out.push(Candidate {
                image: r.id,
                score: r.score,
                correspondences,
            });
        }
        Ok(out)
    }

    /// Accumulates `Σ min(qᵢ, dᵢ)` per slot and selects the top `k`. Leaves `acc` all zero.
    fn score(
        &self,
        st: &State,
        q: &Prepared,
        k: usize,
        acc: &mut Vec<f32>,
        touched: &mut Vec<u32>,
    ) -> Result<Vec<Ranked>> {
        let n = st.n_slots();
        acc.resize(n, 0.0);
        touched.clear();
        let nb = st.n_base();
        let idf = self.vocab.idf();
        let mut total = 0u64;
        for &(w, _) in &q.words {
            if let Some(b) = &st.base {
                total += b.posting_len(w as usize);
            }
            total += st
                .delta_postings
                .get(w as usize)
                .map_or(0, |l| l.len() as u64);
        }
        // Dense mode (scan every slot at the end) when the lists touch a large share of the slots.
        let dense = total.saturating_mul(8) >= n as u64;
        // Cache blocking: slots are processed in blocks of `BLOCK` (accumulator + norms of a block
        // fit in L2); within a block, words in ascending order (so every slot receives its terms in
        // the same order as without blocking: scores are bit-identical). Lists are sorted by slot,
        // so each list keeps a cursor.
        const BLOCK: usize = 1 << 16;
        struct List<'a> {
            qv: f32,
            idf: f32,
            base: &'a [u8],
            delta: &'a [u32],
        }
        let mut lists: Vec<List<'_>> = Vec::with_capacity(q.words.len());
        for &(w, tf) in &q.words {
            let wi = idf.get(w as usize).copied().unwrap_or(0.0);
            let base = match &st.base {
                Some(b) => b.postings(w as usize)?,
                None => &[],
            };
            let delta = st
                .delta_postings
                .get(w as usize)
                .map_or(&[][..], |l| l.as_slice());
            if !base.is_empty() || !delta.is_empty() {
                lists.push(List {
                    qv: weight(tf, wi, q.inv_norm),
                    idf: wi,
                    base,
                    delta,
                });
            }
        }
        let inv = st.base.as_ref().map_or(&[][..], |b| b.inv_norms());
        let res = (|| -> Result<()> {
            let mut block_end = 0usize;
            while block_end < n {
                block_end = (block_end + BLOCK).min(n);
                for l in lists.iter_mut() {
                    let used = if dense {
                        accumulate_base::<true>(l.base, block_end, l.qv, l.idf, inv, acc, touched)
                    } else {
                        accumulate_base::<false>(l.base, block_end, l.qv, l.idf, inv, acc, touched)
                    };
                    l.base = l.base.get(used..).unwrap_or(&[]);
                    if block_end <= nb {
                        continue;
                    }
                    let mut used = 0usize;
                    for &p in l.delta {
                        let slot = (p >> 8) as usize;
                        if slot >= block_end {
                            break;
                        }
                        used += 1;
                        let invn = st
                            .delta_inv
                            .get(slot.wrapping_sub(nb))
                            .copied()
                            .unwrap_or(0.0);
                        let d = weight(p & 0xFF, l.idf, invn);
                        if let Some(a) = acc.get_mut(slot) {
                            if !dense && *a == 0.0 {
                                touched.push(slot as u32);
                            }
                            *a += if d < l.qv { d } else { l.qv };
                        }
                    }
                    l.delta = l.delta.get(used..).unwrap_or(&[]);
                }
            }
            // Anything left names a slot ≥ n: corrupt.
            if lists
                .iter()
                .any(|l| !l.base.is_empty() || !l.delta.is_empty())
            {
                return Err(corrupt(format!("posting names a slot ≥ {n}")));
            }
            Ok(())
        })();
        if let Err(e) = res {
            acc.iter_mut().for_each(|a| *a = 0.0);
            return Err(e);
        }
        let mut heap: BinaryHeap<Ranked> = BinaryHeap::with_capacity(k + 1);
        // Score of the current k-th candidate: slots below it are skipped before any lookup.
        let mut bar = 0.0f32;
        let mut consider = |slot: usize, a: f32| {
            if a > 0.0 && 2.0 * a >= bar && !st.is_dead(slot) {
                let r = Ranked {
                    score: 2.0 * a,
                    id: st.id(slot).unwrap_or(u64::MAX),
                    slot: slot as u32,
                };
                if heap.len() < k {
                    heap.push(r);
                } else if let Some(worst) = heap.peek()
                    && r < *worst
                {
                    heap.pop();
                    heap.push(r);
                }
                if heap.len() == k {
                    bar = heap.peek().map_or(0.0, |w| w.score);
                }
            }
        };
        if dense {
            for (slot, a) in acc.iter_mut().enumerate() {
                if *a != 0.0 {
                    consider(slot, *a);
                    *a = 0.0;
                }
            }
        } else {
            for &slot in touched.iter() {
                if let Some(a) = acc.get_mut(slot as usize) {
                    consider(slot as usize, *a);
                    *a = 0.0;
                }
            }
        }
        Ok(heap.into_sorted_vec())
    }

    /// The score of stored image `id` against a query given as words (the value `query_words` would
    /// report), or `None` if `id` is not stored. For tests and diagnostics: `O(query + image)`.
    ///
    /// Errors: as [`query_words`](VocabTreeIndex::query_words).
    pub fn score_of(&self, id: ImageId, words: &[WordId]) -> Result<Option<f32>> {
        let q = self.prepare(words)?;
        let st = self.read();
        let Some(slot) = st.lookup(id) else {
            return Ok(None);
        };
        let d = st.direct(slot)?;
        let invn = st.inv_norm(slot).unwrap_or(0.0);
        let idf = self.vocab.idf();
        let mut acc = 0f32;
        let mut j = 0;
        for &(w, tf) in &q.words {
            let wi = idf.get(w as usize).copied().unwrap_or(0.0);
            while j < d.len() && ((d[j] >> 32) as u32) < w {
                j += 1;
            }
            let mut e = j;
            while e < d.len() && (d[e] >> 32) as u32 == w {
                e += 1;
            }
            if e > j {
                let dtf = ((e - j) as u32).min(255);
                acc += weight(tf, wi, q.inv_norm).min(weight(dtf, wi, invn));
            }
            j = e;
        }
        Ok(Some(2.0 * acc))
    }

    /// Sizes of the index arrays.
    pub fn stats(&self) -> IndexStats {
        let st = self.read();
        let (mut postings, mut features) = (0u64, 0u64);
        if let Some(b) = &st.base {
            postings += b.n_postings;
            features += b.n_direct;
        }
        postings += st
            .delta_postings
            .iter()
            .map(|l| l.len() as u64)
            .sum::<u64>();
        features += st.delta_direct.len() as u64;
        IndexStats {
            images: st.live,
            slots: st.n_slots(),
            features,
            postings,
            posting_bytes: 4 * postings,
            direct_bytes: 8 * features,
            per_image_bytes: 24,
            per_word_bytes: 8,
            delta_heap_bytes: st
                .delta_postings
                .iter()
                .map(|l| 4 * l.capacity() as u64)
                .sum::<u64>()
                + 24 * st.delta_postings.capacity() as u64
                + 8 * st.delta_direct.capacity() as u64
                + (8 + 4 + 8 + 1) * st.delta_ids.capacity() as u64
                + 16 * st.delta_map.capacity() as u64
                + st.base_dead.capacity() as u64,
        }
    }

    /// Rewrites the index without removed images: merges the base and the in-memory delta into a
    /// new in-memory base (same layout as the file format) and frees all tombstoned slots. Scores
    /// are unchanged. Holds the write lock (queries wait) for `O(postings + features)`.
    ///
    /// Errors: only internal corruption of a mapped base (`CorruptData`).
    pub fn compact(&self) -> Result<()> {
        let mut st = self.write();
        let mut cur = std::io::Cursor::new(Vec::new());
        write_state(&st, self.vocab.hash(), self.vocab.n_words(), &mut cur)?;
        let base = Base::parse(
            Storage::Owned(cur.into_inner()),
            self.vocab.hash(),
            self.vocab.n_words(),
            false,
        )?;
        let n = base.n_images;
        *st = State {
            base: Some(base),
            base_dead: vec![false; n],
            delta_dstart: vec![0],
            live: n,
            ..State::default()
        };
        Ok(())
    }

    /// Serializes the index (compacted: removed images are not written) in the file format
    /// described in the crate docs; the result opens with [`from_bytes`](VocabTreeIndex::from_bytes).
    ///
    /// Errors: only internal corruption of a mapped base (`CorruptData`).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let st = self.read();
        let mut cur = std::io::Cursor::new(Vec::new());
        write_state(&st, self.vocab.hash(), self.vocab.n_words(), &mut cur)?;
        Ok(cur.into_inner())
    }

    /// Parses [`to_bytes`](VocabTreeIndex::to_bytes) output (copied; fully verified).
    ///
    /// Errors: `InvalidParameter` if the bytes were written with another vocabulary (hash or word
    /// count differ); `CorruptData` on any truncation, checksum mismatch or inconsistent structure.
    pub fn from_bytes(bytes: &[u8], vocabulary: &Arc<Vocabulary>) -> Result<Self> {
        let base = Base::parse(
            Storage::Owned(bytes.to_vec()),
            vocabulary.hash(),
            vocabulary.n_words(),
            true,
        )?;
        Ok(Self::with_base(vocabulary, base))
    }

    /// Writes the index to `path` (compacted), through a temporary file `path.tmp-index` renamed over
    /// `path`, so an index that currently maps the old file keeps valid bytes.
    ///
    /// Errors: I/O (`Io`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let tmp = path.with_extension("tmp-index");
        {
            let st = self.read();
            let f = std::fs::File::create(&tmp)?;
            let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
            write_state(&st, self.vocab.hash(), self.vocab.n_words(), &mut w)?;
            w.flush()?;
            w.get_ref().sync_all()?;
        }
        std::fs::rename(&tmp, path)?;
        Ok(())
    }

    /// Opens an index file by memory-mapping it (memmap2), verifying the header, every section's
    /// CRC-32 (full, not lazy verification) and the structure; postings are bounds-checked when
    /// read. `O(file size)` for the checksums.
    ///
    /// **Requirement:** the file must not be modified or truncated by anyone while the index is
    /// open (see the crate docs); use [`open_in_memory`](VocabTreeIndex::open_in_memory) otherwise.
    ///
    /// Errors: `Io`; `InvalidParameter` if the file was written with another vocabulary;
    /// `CorruptData` on any truncation, checksum mismatch or inconsistent structure.
    pub fn open(path: impl AsRef<Path>, vocabulary: &Arc<Vocabulary>) -> Result<Self> {
        let f = std::fs::File::open(path)?;
        let map = crate::mmap::map_readonly(&f)?;
        let base = Base::parse(
            Storage::Mapped(map),
            vocabulary.hash(),
            vocabulary.n_words(),
            true,
        )?;
        Ok(Self::with_base(vocabulary, base))
    }

    /// As [`open`](VocabTreeIndex::open) but reads the file into memory (no mapping, no
    /// requirement on the file afterwards).
    ///
    /// Errors: as [`open`](VocabTreeIndex::open).
    pub fn open_in_memory(path: impl AsRef<Path>, vocabulary: &Arc<Vocabulary>) -> Result<Self> {
        let bytes = std::fs::read(path)?;
        let base = Base::parse(
            Storage::Owned(bytes),
            vocabulary.hash(),
            vocabulary.n_words(),
            true,
        )?;
        Ok(Self::with_base(vocabulary, base))
    }

    /// Whether the base of this index is a memory map (vs owned bytes or none).
    pub fn is_mapped(&self) -> bool {
        self.read().base.as_ref().is_some_and(Base::is_mapped)
    }
}

/// Adds `min(q, d)` of the base postings in `list` with slots below `block_end` to `acc`; returns
/// the number of bytes consumed. A slot without a norm stops the loop early (the caller then
/// reports the leftover postings as corruption).
#[inline(always)]
fn accumulate_base<const DENSE: bool>(
    list: &[u8],
    block_end: usize,
    qv: f32,
    idf: f32,
    inv: &[u8],
    acc: &mut [f32],
    touched: &mut Vec<u32>,
) -> usize {
    let mut used = 0usize;
    for c in list.chunks_exact(4) {
        let p = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        let slot = (p >> 8) as usize;
        if slot >= block_end {
            break;
        }
        let (Some(ib), Some(a)) = (inv.get(4 * slot..4 * slot + 4), acc.get_mut(slot)) else {
            break;
        };
        used += 4;
        let invn = f32::from_le_bytes([ib[0], ib[1], ib[2], ib[3]]);
        let d = weight(p & 0xFF, idf, invn);
        if !DENSE && *a == 0.0 {
            touched.push(slot as u32);
        }
        *a += if d < qv { d } else { qv };
    }
    used
}

/// Candidate correspondences between two direct lists sorted by `(word, feature)`.
fn pairs(q: &[u64], d: &[u64], cap: usize) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < q.len() && j < d.len() {
        let (wq, wd) = (q[i] >> 32, d[j] >> 32);
        if wq < wd {
            i += 1;
        } else if wd < wq {
            j += 1;
        } else {
            let mut i2 = i;
            while i2 < q.len() && q[i2] >> 32 == wq {
                i2 += 1;
            }
            let mut j2 = j;
            while j2 < d.len() && d[j2] >> 32 == wd {
                j2 += 1;
            }
            let mut n = 0;
            'outer: for a in &q[i..i2] {
                for b in &d[j..j2] {
                    if n == cap {
                        break 'outer;
                    }
                    out.push((*a as u32, *b as u32));
                    n += 1;
                }
            }
            i = i2;
            j = j2;
        }
    }
    out
}

/// Writes the live content of `st` in the file format.
fn write_state<W: Write + Seek>(st: &State, hash: u64, n_words: usize, w: &mut W) -> Result<()> {
    let n_slots = st.n_slots();
    let nb = st.n_base();
    const DEAD: u32 = u32::MAX;
    let mut new_slot = vec![DEAD; n_slots];
    let mut n_live = 0u32;
    for (s, ns) in new_slot.iter_mut().enumerate() {
        if !st.is_dead(s) {
            *ns = n_live;
            n_live += 1;
        }
    }
    let remap = |p: u32| -> Result<Option<u32>> {
        let s = (p >> 8) as usize;
        match new_slot.get(s) {
            None => Err(corrupt(format!("posting names slot {s} ≥ {n_slots}"))),
            Some(&DEAD) => Ok(None),
            Some(&ns) => Ok(Some((ns << 8) | (p & 0xFF))),
        }
    };
    let base_list = |wd: usize| -> Result<&[u8]> {
        match &st.base {
            Some(b) => b.postings(wd),
            None => Ok(&[]),
        }
    };
    let delta_list =
        |wd: usize| -> &[u32] { st.delta_postings.get(wd).map_or(&[], |l| l.as_slice()) };
    // Pass 1: live postings per word.
    let mut counts = vec![0u64; n_words];
    for (wd, c) in counts.iter_mut().enumerate() {
        for ch in base_list(wd)?.chunks_exact(4) {
            if remap(u32::from_le_bytes([ch[0], ch[1], ch[2], ch[3]]))?.is_some() {
                *c += 1;
            }
        }
        for &p in delta_list(wd) {
            if remap(p)?.is_some() {
                *c += 1;
            }
        }
    }
    let n_postings: u64 = counts.iter().sum();
    // Live slots' direct entries.
    let mut n_direct = 0u64;
    let mut live_slots = Vec::with_capacity(n_live as usize);
    for (s, &ns) in new_slot.iter().enumerate() {
        if ns != DEAD {
            live_slots.push(s);
            let len = if s < nb {
                st.base
                    .as_ref()
                    .map_or(Ok(0), |b| b.direct(s).map(|d| d.len()))?
            } else {
                let d = s - nb;
                match (st.delta_dstart.get(d), st.delta_dstart.get(d + 1)) {
                    (Some(&a), Some(&b)) => (b - a) as usize,
                    _ => return Err(corrupt("delta slot out of range")),
                }
            };
            n_direct += len as u64;
        }
    }
    let n_images = n_live as u64;
    let counts4 = [n_words as u64, n_images, n_postings, n_direct];
    let Some((secs, file_len)) = format::layout(n_words as u64, n_images, n_postings, n_direct)
    else {
        return Err(Error::invalid("index too large for the file format"));
    };
    let zero = [0u8; format::HEADER];
    w.write_all(&zero)?;
    let mut pos = format::HEADER as u64;
    let mut crcs = [0u32; NSEC];
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 16);
    macro_rules! section {
        ($i:expr, $body:expr) => {{
            let (off, len) = secs[$i];
            let pad = (off - pos) as usize;
            w.write_all(&zero[..pad])?;
            let mut cw = CrcWriter::new(w);
            #[allow(clippy::redundant_closure_call)]
            ($body)(&mut cw, &mut buf)?;
            if cw.written != len {
                return Err(corrupt(format!(
                    "section {} wrote {} bytes, expected {len}",
                    $i, cw.written
                )));
            }
            crcs[$i] = cw.crc.clone().finalize();
            pos = off + len;
        }};
    }
    fn flush_if<W: Write>(cw: &mut CrcWriter<'_, W>, buf: &mut Vec<u8>, force: bool) -> Result<()> {
        if force || buf.len() >= (1 << 16) {
            cw.write_all(buf)?;
            buf.clear();
        }
        Ok(())
    }
    section!(0, |cw: &mut CrcWriter<'_, W>,
                 buf: &mut Vec<u8>|
     -> Result<()> {
        let mut acc = 0u64;
        buf.extend_from_slice(&0u64.to_le_bytes());
        for &c in &counts {
            acc += c;
            buf.extend_from_slice(&acc.to_le_bytes());
            flush_if(cw, buf, false)?;
        }
        flush_if(cw, buf, true)
    });
    section!(1, |cw: &mut CrcWriter<'_, W>,
                 buf: &mut Vec<u8>|
     -> Result<()> {
        for wd in 0..n_words {
            for ch in base_list(wd)?.chunks_exact(4) {
                if let Some(p) = remap(u32::from_le_bytes([ch[0], ch[1], ch[2], ch[3]]))? {
                    buf.extend_from_slice(&p.to_le_bytes());
                }
            }
            for &p in delta_list(wd) {
                if let Some(p) = remap(p)? {
                    buf.extend_from_slice(&p.to_le_bytes());
                }
            }
            flush_if(cw, buf, false)?;
        }
        flush_if(cw, buf, true)
    });
    let mut ids = Vec::with_capacity(live_slots.len());
    for &s in &live_slots {
        ids.push(st.id(s).ok_or_else(|| corrupt("slot without id"))?);
    }
    section!(2, |cw: &mut CrcWriter<'_, W>,
                 buf: &mut Vec<u8>|
     -> Result<()> {
        for &id in &ids {
            buf.extend_from_slice(&id.to_le_bytes());
            flush_if(cw, buf, false)?;
        }
        flush_if(cw, buf, true)
    });
    section!(3, |cw: &mut CrcWriter<'_, W>,
                 buf: &mut Vec<u8>|
     -> Result<()> {
        for &s in &live_slots {
            let v = st.inv_norm(s).ok_or_else(|| corrupt("slot without norm"))?;
            buf.extend_from_slice(&v.to_le_bytes());
            flush_if(cw, buf, false)?;
        }
        flush_if(cw, buf, true)
    });
    section!(4, |cw: &mut CrcWriter<'_, W>,
                 buf: &mut Vec<u8>|
     -> Result<()> {
        let mut acc = 0u64;
        buf.extend_from_slice(&0u64.to_le_bytes());
        for &s in &live_slots {
            acc += st.direct(s)?.len() as u64;
            buf.extend_from_slice(&acc.to_le_bytes());
            flush_if(cw, buf, false)?;
        }
        flush_if(cw, buf, true)
    });
    section!(5, |cw: &mut CrcWriter<'_, W>,
                 buf: &mut Vec<u8>|
     -> Result<()> {
        for &s in &live_slots {
            for e in st.direct(s)? {
                buf.extend_from_slice(&e.to_le_bytes());
            }
            flush_if(cw, buf, false)?;
        }
        flush_if(cw, buf, true)
    });
    let mut order: Vec<u32> = (0..n_live).collect();
    order.sort_unstable_by_key(|&s| ids.get(s as usize).copied().unwrap_or(u64::MAX));
    section!(6, |cw: &mut CrcWriter<'_, W>,
                 buf: &mut Vec<u8>|
     -> Result<()> {
        for &s in &order {
            buf.extend_from_slice(&s.to_le_bytes());
            flush_if(cw, buf, false)?;
        }
        flush_if(cw, buf, true)
    });
    if pos != file_len {
        return Err(corrupt("serialized length mismatch"));
    }
    let header = format::header_bytes(hash, counts4, &secs, &crcs, file_len);
    w.seek(SeekFrom::Start(0))?;
    w.write_all(&header)?;
    w.seek(SeekFrom::Start(file_len))?;
    Ok(())
}

impl ImageIndex<Sift> for VocabTreeIndex {
    fn name(&self) -> &str {
        "vocabtree"
    }

    fn insert(&self, id: ImageId, features: &FeatureSet<Sift>) -> Result<()> {
        let words = self.vocab.quantize_all(features.descriptors());
        self.insert_words(id, &words)
    }

    fn remove(&self, id: ImageId) -> Result<bool> {
        let mut st = self.write();
        let Some(slot) = st.lookup(id) else {
            return Ok(false);
        };
        let nb = st.n_base();
        if slot < nb {
            if let Some(d) = st.base_dead.get_mut(slot) {
                *d = true;
            }
        } else {
            if let Some(d) = st.delta_dead.get_mut(slot - nb) {
                *d = true;
            }
            st.delta_map.remove(&id);
        }
        st.live -= 1;
        Ok(true)
    }

    fn query(&self, features: &FeatureSet<Sift>, k: usize) -> Result<Vec<Candidate>> {
        let words = self.vocab.quantize_all(features.descriptors());
        self.query_words(&words, k)
    }

    fn len(&self) -> usize {
        self.read().live
    }
}
