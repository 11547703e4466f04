//! The vocabulary: a hierarchical k-means tree over SIFT descriptors (Nistér & Stewénius 2006).

use std::io::Write;
use std::path::Path;

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use topomap_traits::{Error, Result, Sift};

use crate::util::{Hash64, corrupt, mix64, rd_f32, rd_u32, rd_u64};

/// Identifier of a visual word (a leaf of the vocabulary tree), `0 … n_words − 1`.
pub type WordId = u32;

const DIM: usize = 128;
const VOCAB_MAGIC: &[u8; 8] = b"TMVOCAB\0";
const VOCAB_VERSION: u32 = 1;
const VOCAB_HEADER: usize = 64;
/// Largest `branching^depth` accepted by [`Vocabulary::train`].
const MAX_LEAVES_TRAIN: u64 = 1 << 30;
/// Largest `branching^depth` accepted by [`Vocabulary::random`] (memory: 128 bytes per node).
const MAX_LEAVES_RANDOM: u64 = 1 << 22;

/// Parameters of vocabulary training.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VocabParams {
    /// Children per node, `2 … 256`. Default 10.
    pub branching: u32,
    /// Levels below the root, `1 … 12`; up to `branching^depth` leaves. Default 6.
    pub depth: u32,
    /// Maximum Lloyd iterations per node (stops earlier when the assignment is stable). Default 10.
    pub iterations: u32,
    /// Seed of the k-means++ initializations.
    pub seed: u64,
    /// Stop list: words that occur in more than this fraction of the training images get idf 0
    /// (they neither score nor take posting space). `(0, 1]`; `1.0` disables it. Default 0.25.
    pub stop_fraction: f32,
}

impl Default for VocabParams {
    fn default() -> Self {
        VocabParams {
            branching: 10,
            depth: 6,
            iterations: 10,
            seed: 0,
            stop_fraction: 0.25,
        }
    }
}

impl VocabParams {
    /// Errors (`InvalidParameter`): branching outside `2…256`, depth outside `1…12`,
    /// `branching^depth > 2^30`, stop fraction outside `(0, 1]`.
    pub fn check(&self) -> Result<()> {
        self.check_with(MAX_LEAVES_TRAIN)
    }

    fn check_with(&self, max_leaves: u64) -> Result<()> {
        if !(2..=256).contains(&self.branching) {
            return Err(Error::invalid(format!(
                "branching must be in 2…256, got {}",
                self.branching
            )));
        }
        if !(1..=12).contains(&self.depth) {
            return Err(Error::invalid(format!(
                "depth must be in 1…12, got {}",
                self.depth
            )));
        }
        let leaves = (self.branching as u64).checked_pow(self.depth);
        if leaves.is_none_or(|l| l > max_leaves) {
            return Err(Error::invalid(format!(
                "branching^depth = {}^{} exceeds {max_leaves} leaves",
                self.branching, self.depth
            )));
        }
        check_stop(self.stop_fraction)
    }
}

fn check_stop(stop_fraction: f32) -> Result<()> {
    if !(stop_fraction > 0.0 && stop_fraction <= 1.0) {
        return Err(Error::invalid(format!(
            "stop_fraction must be in (0, 1], got {stop_fraction}"
        )));
    }
    Ok(())
}

/// Progress of [`Vocabulary::train`], reported after each batch of nodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Level being built (0 = splitting the root).
    pub level: u32,
    /// Total levels (`depth`).
    pub levels: u32,
    /// Work done: descriptor assignments processed so far (one unit per descriptor per level).
    pub done: u64,
    /// Upper bound of the total work, `descriptors × depth` (subtrees that stop early finish sooner;
    /// the last report has `done == total`).
    pub total: u64,
}

impl Progress {
    /// `done / total` in `[0, 1]`.
    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            1.0
        } else {
            (self.done as f64 / self.total as f64) as f32
        }
    }
}

/// A vocabulary tree: hierarchical k-means centres, leaves = visual words, and one idf weight per
/// word fixed at training time.
///
/// Layout: nodes in breadth-first order, node 0 the root; node `i` has `child_count[i]` children
/// `child_start[i] …` (consecutive); a node without children is a leaf; words are numbered by leaf
/// node order. Centres are stored as **bytes** (`u8 × 128`, the rounded cluster mean), so descent
/// uses exact integer squared distances.
///
/// idf: `idf_i = ln(N / n_i)` with `N` the number of training images and `n_i` the number of training
/// images with a descriptor in word `i` (`n_i = 0` → `ln N`); words with `n_i / N > stop_fraction`
/// get `idf = 0` (stop list). Fixing idf with the vocabulary is what lets the index insert an image in
/// `O(features)` without re-normalizing the others.
#[derive(Debug, Clone, PartialEq)]
pub struct Vocabulary {
    branching: u32,
    depth: u32,
    child_start: Vec<u32>,
    child_count: Vec<u32>,
    /// Word of each node (`u32::MAX` for inner nodes).
    node_word: Vec<u32>,
    /// Node of each word.
    word_node: Vec<u32>,
    centres: Vec<[u8; DIM]>,
    idf: Vec<f32>,
    n_train_images: u64,
    stop_fraction: f32,
    hash: u64,
}

#[inline]
fn dist_sq(a: &[u8; DIM], b: &[u8; DIM]) -> u32 {
    crate::simd::dist(a, b)
}

#[inline]
fn nearest(d: &[u8; DIM], centres: &[[u8; DIM]]) -> usize {
    crate::simd::nearest(d, centres).0
}

/// Loads one byte of every cache line of `block` so the misses of a node's children overlap (the
/// tree is far larger than the caches; sequential per-centre misses dominate otherwise).
#[inline]
fn touch(block: &[[u8; DIM]]) {
    let mut t = 0u8;
    for c in block {
        t ^= c[0] ^ c[DIM / 2];
    }
    std::hint::black_box(t);
}

/// One node's k-means: returns the children (centre, member indices), or `None` for a leaf.
fn kmeans_node(
    samples: &[&[u8; DIM]],
    members: &[u32],
    k: usize,
    iterations: u32,
    seed: u64,
) -> Split {
    let n = members.len();
    if n < k || n < 2 {
        return None;
    }
    let sample = |m: u32| samples[m as usize];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // k-means++ initialization with integer D² weights.
    let first = members[rng.random_range(0..n)];
    let mut centres: Vec<[u8; DIM]> = vec![*sample(first)];
    let mut d2: Vec<u32> = members
        .par_iter()
        .with_min_len(2048)
        .map(|&m| dist_sq(sample(m), &centres[0]))
        .collect();
    while centres.len() < k {
        let total: u64 = d2.iter().map(|&x| x as u64).sum();
        if total == 0 {
            break;
        }
        let r = rng.random_range(0..total);
        let mut acc = 0u64;
        let mut pick = n - 1;
        for (i, &x) in d2.iter().enumerate() {
            acc += x as u64;
            if acc > r {
                pick = i;
                break;
            }
        }
        let c = *sample(members[pick]);
        centres.push(c);
        d2.par_iter_mut()
            .with_min_len(2048)
            .zip(members.par_iter().with_min_len(2048))
            .for_each(|(d, &m)| *d = (*d).min(dist_sq(sample(m), &c)));
    }
    drop(d2);
    if centres.len() < 2 {
        return None;
    }
    let kc = centres.len();
    // Lloyd iterations; the final assignment uses the final centres, so the partition is exactly
    // what greedy descent (`quantize`) gives at this node.
    let assign = |centres: &[[u8; DIM]]| -> Vec<u16> {
        members
            .par_iter()
            .with_min_len(1024)
            .map(|&m| nearest(sample(m), centres) as u16)
            .collect()
    };
    let mut labels = assign(&centres);
    for _ in 0..iterations {
        // Integer sums: exact, so the reduction order (thread count) does not matter.
        let (sums, counts) = labels
            .par_iter()
            .with_min_len(4096)
            .zip(members.par_iter().with_min_len(4096))
            .fold(
                || (vec![[0u64; DIM]; kc], vec![0u64; kc]),
                |(mut s, mut c), (&l, &m)| {
                    let x = sample(m);
                    let row = &mut s[l as usize];
                    for j in 0..DIM {
                        row[j] += x[j] as u64;
                    }
                    c[l as usize] += 1;
                    (s, c)
                },
            )
            .reduce(
                || (vec![[0u64; DIM]; kc], vec![0u64; kc]),
                |(mut s1, mut c1), (s2, c2)| {
                    for (a, b) in s1.iter_mut().zip(s2.iter()) {
                        for j in 0..DIM {
                            a[j] += b[j];
                        }
                    }
                    for (a, b) in c1.iter_mut().zip(c2.iter()) {
                        *a += b;
                    }
                    (s1, c1)
                },
            );
        let mut moved = false;
        for ((c, s), &cnt) in centres.iter_mut().zip(sums.iter()).zip(counts.iter()) {
            if let Some(half) = cnt.checked_div(2).filter(|_| cnt > 0) {
                for j in 0..DIM {
                    let v = ((s[j] + half) / cnt).min(255) as u8;
                    moved |= v != c[j];
                    c[j] = v;
                }
            }
        }
        if !moved {
            break;
        }
        let next = assign(&centres);
        if next == labels {
            break;
        }
        labels = next;
    }
    let mut parts: Vec<Vec<u32>> = vec![Vec::new(); kc];
    for (&l, &m) in labels.iter().zip(members.iter()) {
        parts[l as usize].push(m);
    }
    let children: Vec<([u8; DIM], Vec<u32>)> = centres
        .into_iter()
        .zip(parts)
        .filter(|(_, p)| !p.is_empty())
        .collect();
    if children.len() < 2 {
        return None;
    }
    Some(children)
}

/// Children of a split node: (centre, member descriptor indices); `None` for a leaf.
type Split = Option<Vec<([u8; DIM], Vec<u32>)>>;

struct Job {
    node: u32,
    members: Vec<u32>,
}

/// ln(N / n) with the stop list; `n = 0` → `ln N`.
fn idf_value(n_images: u64, df: u64, stop_fraction: f32) -> f32 {
    if n_images == 0 {
        return 0.0;
    }
    if df as f64 > stop_fraction as f64 * n_images as f64 {
        return 0.0;
    }
    let df = df.max(1);
    ((n_images as f64) / (df as f64)).ln().max(0.0) as f32
}

impl Vocabulary {
    /// Trains a vocabulary tree by hierarchical k-means (Nistér & Stewénius, CVPR 2006).
    ///
    /// `images` holds the training descriptors grouped by image (the grouping defines the idf, see
    /// the type docs). Level by level, every node's descriptors are split into `branching` clusters
    /// by k-means (k-means++ initialization seeded from `params.seed` and the node number, then at
    /// most `params.iterations` Lloyd iterations, stopping when the assignment is stable; byte
    /// centres = rounded means; empty clusters are dropped). A node with fewer than `branching`
    /// descriptors, or whose descriptors are all equal, becomes a leaf early. Nodes of a level run in
    /// parallel with rayon and large nodes parallelize their assignment step; all arithmetic is
    /// integer, so the result is bit-identical for any thread count.
    ///
    /// `progress` is called on the calling thread after each batch of nodes.
    ///
    /// Errors: invalid `params` (`InvalidParameter`); fewer than 2 images or fewer than `branching`
    /// descriptors (`TooFewSamples`); more than `2^32 − 1` descriptors (`InvalidParameter`).
    ///
    /// Complexity: `O(descriptors · depth · branching · iterations · 128)`.
    ///
    /// ```
    /// use topomap_traits::Sift;
    /// use topomap_vocabtree::{VocabParams, Vocabulary};
    /// let imgs: Vec<Vec<Sift>> = (0..4u8)
    ///     .map(|i| (0..8u8).map(|j| Sift([i * 60 + j; 128])).collect())
    ///     .collect();
    /// let refs: Vec<&[Sift]> = imgs.iter().map(|v| v.as_slice()).collect();
    /// let params = VocabParams { branching: 4, depth: 2, ..VocabParams::default() };
    /// let voc = Vocabulary::train(&refs, &params, &mut |_| {}).unwrap();
    /// assert!(voc.n_words() >= 4);
    /// assert_eq!(voc.quantize(&Sift([60; 128])), voc.quantize(&Sift([61; 128])));
    /// ```
    pub fn train(
        images: &[&[Sift]],
        params: &VocabParams,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<Vocabulary> {
        params.check()?;
        if images.len() < 2 {
            return Err(Error::too_few(format!(
                "idf needs at least 2 training images, got {}",
                images.len()
            )));
        }
        let total_desc: usize = images.iter().map(|i| i.len()).sum();
        if total_desc > u32::MAX as usize {
            return Err(Error::invalid("more than 2^32 − 1 training descriptors"));
        }
        let k = params.branching as usize;
        if total_desc < k {
            return Err(Error::too_few(format!(
                "{total_desc} training descriptors, need at least branching = {k}"
            )));
        }
        let mut samples: Vec<&[u8; DIM]> = Vec::with_capacity(total_desc);
        let mut image_of: Vec<u32> = Vec::with_capacity(total_desc);
        for (i, img) in images.iter().enumerate() {
            for d in img.iter() {
                samples.push(&d.0);
                image_of.push(i as u32);
            }
        }
        let total_work = total_desc as u64 * params.depth as u64;
        let mut done = 0u64;
        let mut child_start: Vec<u32> = vec![0];
        let mut child_count: Vec<u32> = vec![0];
        let mut centres: Vec<[u8; DIM]> = vec![[0u8; DIM]];
        // Document frequency of each leaf node (set when it becomes a leaf).
        let mut leaf_df: Vec<u64> = vec![0];
        let df_of = |members: &[u32]| -> u64 {
            let mut last = u32::MAX;
            let mut n = 0u64;
            for &m in members {
                let im = image_of[m as usize];
                if im != last {
                    n += 1;
                    last = im;
                }
            }
            n
        };
        let mut frontier = vec![Job {
            node: 0,
            members: (0..total_desc as u32).collect(),
        }];
        const BATCH: usize = 256;
        for level in 0..params.depth {
            let mut next = Vec::new();
            let mut rest = frontier;
            while !rest.is_empty() {
                let tail = rest.split_off(rest.len().min(BATCH));
                let batch = std::mem::replace(&mut rest, tail);
                let results: Vec<Split> = batch
                    .par_iter()
                    .map(|job| {
                        let seed = mix64(params.seed ^ mix64(job.node as u64 ^ 0xA5A5_0000));
                        kmeans_node(&samples, &job.members, k, params.iterations, seed)
                    })
                    .collect();
                for (job, res) in batch.into_iter().zip(results) {
                    done += job.members.len() as u64;
                    match res {
                        None => {
                            leaf_df[job.node as usize] = df_of(&job.members);
                            // A leaf above the last level: its descriptors skip the remaining levels.
                            done += job.members.len() as u64 * (params.depth - level - 1) as u64;
                        }
                        Some(children) => {
                            child_start[job.node as usize] = child_start.len() as u32;
                            child_count[job.node as usize] = children.len() as u32;
                            for (c, m) in children {
                                let id = child_start.len() as u32;
                                child_start.push(0);
                                child_count.push(0);
                                centres.push(c);
                                leaf_df.push(0);
                                next.push(Job {
                                    node: id,
                                    members: m,
                                });
                            }
                        }
                    }
                }
                progress(Progress {
                    level,
                    levels: params.depth,
                    done: done.min(total_work),
                    total: total_work,
                });
            }
            frontier = next;
        }
        for job in frontier {
            leaf_df[job.node as usize] = df_of(&job.members);
        }
        let n_images = images.len() as u64;
        let mut voc = Vocabulary::assemble(
            params.branching,
            params.depth,
            child_start,
            child_count,
            centres,
            Vec::new(),
            n_images,
            params.stop_fraction,
        )?;
        voc.idf = voc
            .word_node
            .iter()
            .map(|&node| idf_value(n_images, leaf_df[node as usize], params.stop_fraction))
            .collect();
        voc.hash = voc.compute_hash();
        progress(Progress {
            level: params.depth,
            levels: params.depth,
            done: total_work,
            total: total_work,
        });
        Ok(voc)
    }

    /// A full synthetic tree (`branching^depth` leaves) with random centres, for benchmarks and tests
    /// at a scale where training is too slow.
    ///
    /// The root centre is 128 in every component; the children of a node at level `l` are its centre
    /// plus independent uniform offsets in `±max(1, 96 / 2^l)` per component (clamped to bytes), so
    /// the tree is hierarchical like a trained one and greedy descent does real work. Every idf is
    /// `1.0` (no training images) until [`fit_idf`](Vocabulary::fit_idf) is called. Uses
    /// `branching`, `depth` and `seed` of `params`.
    ///
    /// Errors: invalid `params`, or `branching^depth > 2^22` (`InvalidParameter`).
    pub fn random(params: &VocabParams) -> Result<Vocabulary> {
        params.check_with(MAX_LEAVES_RANDOM)?;
        let b = params.branching as usize;
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let mut child_start = vec![0u32];
        let mut child_count = vec![0u32];
        let mut centres = vec![[128u8; DIM]];
        let mut level_nodes: Vec<u32> = vec![0];
        let mut noise = [0u8; DIM];
        for level in 0..params.depth {
            let s = (96i32 >> level.min(30)).max(1);
            let mut next = Vec::with_capacity(level_nodes.len() * b);
            for &p in &level_nodes {
                child_start[p as usize] = centres.len() as u32;
                child_count[p as usize] = b as u32;
                let parent = centres[p as usize];
                for _ in 0..b {
                    rng.fill_bytes(&mut noise);
                    let mut c = [0u8; DIM];
                    for j in 0..DIM {
                        let off = (noise[j] as i32 % (2 * s + 1)) - s;
                        c[j] = (parent[j] as i32 + off).clamp(0, 255) as u8;
                    }
                    next.push(centres.len() as u32);
                    centres.push(c);
                    child_start.push(0);
                    child_count.push(0);
                }
            }
            level_nodes = next;
        }
        let mut voc = Vocabulary::assemble(
            params.branching,
            params.depth,
            child_start,
            child_count,
            centres,
            Vec::new(),
            0,
            1.0,
        )?;
        voc.idf = vec![1.0; voc.n_words()];
        voc.hash = voc.compute_hash();
        Ok(voc)
    }

    /// Validates the tree structure and derives the word numbering. `idf` may be empty (filled later).
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        branching: u32,
        depth: u32,
        child_start: Vec<u32>,
        child_count: Vec<u32>,
        centres: Vec<[u8; DIM]>,
        idf: Vec<f32>,
        n_train_images: u64,
        stop_fraction: f32,
    ) -> Result<Vocabulary> {
        let n = child_start.len();
        if n == 0 || child_count.len() != n || centres.len() != n || n > u32::MAX as usize {
            return Err(corrupt("vocabulary node arrays have inconsistent lengths"));
        }
        // Breadth-first layout: the children of the nodes, in node order, are exactly 1, 2, …, n−1.
        let mut next = 1u64;
        let mut level = vec![0u32; n];
        for i in 0..n {
            let c = child_count[i] as u64;
            if c == 0 {
                continue;
            }
            if c > branching as u64 || child_start[i] as u64 != next {
                return Err(corrupt(format!(
                    "vocabulary node {i} has a bad child range"
                )));
            }
            let lv = level[i] + 1;
            if lv > depth {
                return Err(corrupt(format!(
                    "vocabulary node {i} is deeper than depth {depth}"
                )));
            }
            for j in next..next + c {
                if let Some(l) = level.get_mut(j as usize) {
                    *l = lv;
                }
            }
            next += c;
        }
        if next != n as u64 {
            return Err(corrupt("vocabulary children do not cover the nodes"));
        }
        let mut node_word = vec![u32::MAX; n];
        let mut word_node = Vec::new();
        for i in 0..n {
            if child_count[i] == 0 {
                node_word[i] = word_node.len() as u32;
                word_node.push(i as u32);
            }
        }
        if !idf.is_empty() && idf.len() != word_node.len() {
            return Err(corrupt("vocabulary idf length differs from the word count"));
        }
        Ok(Vocabulary {
            branching,
            depth,
            child_start,
            child_count,
            node_word,
            word_node,
            centres,
            idf,
            n_train_images,
            stop_fraction,
            hash: 0,
        })
    }

    /// Recomputes the idf weights from word lists grouped by image (`images[i]` = the words of image
    /// `i`'s features), with the same formula and stop list as [`train`](Vocabulary::train). This
    /// changes [`hash`](Vocabulary::hash): indexes built with the old weights no longer open.
    ///
    /// Errors: no image, a word out of range, or `stop_fraction` outside `(0, 1]`
    /// (`InvalidParameter` / `TooFewSamples`).
    pub fn fit_idf(&mut self, images: &[&[WordId]], stop_fraction: f32) -> Result<()> {
        check_stop(stop_fraction)?;
        if images.is_empty() {
            return Err(Error::too_few("fit_idf needs at least one image"));
        }
        let nw = self.n_words();
        let mut last = vec![u32::MAX; nw];
        let mut df = vec![0u64; nw];
        for (i, img) in images.iter().enumerate() {
            for &w in img.iter() {
                let Some(l) = last.get_mut(w as usize) else {
                    return Err(Error::invalid(format!("word {w} out of range (< {nw})")));
                };
                if *l != i as u32 {
                    *l = i as u32;
                    df[w as usize] += 1;
                }
            }
        }
        let n = images.len() as u64;
        self.idf = df.iter().map(|&d| idf_value(n, d, stop_fraction)).collect();
        self.n_train_images = n;
        self.stop_fraction = stop_fraction;
        self.hash = self.compute_hash();
        Ok(())
    }

    /// The word of a descriptor by greedy descent: at each node, the child with the smallest integer
    /// squared distance (ties → lower child). Complexity `O(depth · branching · 128)`.
    pub fn quantize(&self, d: &Sift) -> WordId {
        let mut node = 0usize;
        // Terminates: children have larger indices than their parent (checked in `assemble`).
        loop {
            let (Some(&start), Some(&cnt)) =
                (self.child_start.get(node), self.child_count.get(node))
            else {
                return 0;
            };
            if cnt == 0 {
                return self.node_word.get(node).copied().unwrap_or(0);
            }
            let start = start as usize;
            let Some(children) = self.centres.get(start..start + cnt as usize) else {
                return 0;
            };
            touch(children);
            node = start + nearest(&d.0, children);
        }
    }

    /// Quantizes many descriptors (in parallel with rayon for large inputs; same result as
    /// [`quantize`](Vocabulary::quantize) one by one).
    pub fn quantize_all(&self, ds: &[Sift]) -> Vec<WordId> {
        ds.par_iter()
            .with_min_len(64)
            .map(|d| self.quantize(d))
            .collect()
    }

    /// Number of words (leaves).
    pub fn n_words(&self) -> usize {
        self.word_node.len()
    }

    /// Number of nodes including the root.
    pub fn n_nodes(&self) -> usize {
        self.child_start.len()
    }

    /// Branching factor the tree was built with.
    pub fn branching(&self) -> u32 {
        self.branching
    }

    /// Depth the tree was built with (leaves may be shallower).
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// idf weight of each word (see the type docs).
    pub fn idf(&self) -> &[f32] {
        &self.idf
    }

    /// Number of images the idf weights were computed from (0 for [`random`](Vocabulary::random)).
    pub fn n_train_images(&self) -> u64 {
        self.n_train_images
    }

    /// The centre of a word's leaf, `None` if the word is out of range.
    pub fn word_centre(&self, w: WordId) -> Option<Sift> {
        let node = *self.word_node.get(w as usize)?;
        self.centres.get(node as usize).map(|c| Sift(*c))
    }

    /// A stable 64-bit content hash of the vocabulary: a non-cryptographic hash of its serialized
    /// bytes ([`to_bytes`](Vocabulary::to_bytes)). Index files store it and refuse another vocabulary.
    pub fn hash(&self) -> u64 {
        self.hash
    }

    fn compute_hash(&self) -> u64 {
        let mut h = Hash64::new();
        // Writing to Hash64 cannot fail.
        let _ = self.write_to(&mut h);
        h.finish()
    }

    /// Serialized size in bytes.
    pub fn serialized_len(&self) -> usize {
        VOCAB_HEADER + self.n_nodes() * (8 + DIM) + self.n_words() * 4 + 4
    }

    /// Writes the format of [`to_bytes`](Vocabulary::to_bytes).
    fn write_to<W: Write>(&self, w: &mut W) -> std::io::Result<()> {
        let mut cw = crate::util::CrcWriter::new(w);
        let mut head = [0u8; VOCAB_HEADER];
        head[0..8].copy_from_slice(VOCAB_MAGIC);
        head[8..12].copy_from_slice(&VOCAB_VERSION.to_le_bytes());
        head[12..16].copy_from_slice(&self.branching.to_le_bytes());
        head[16..20].copy_from_slice(&self.depth.to_le_bytes());
        head[20..24].copy_from_slice(&self.stop_fraction.to_le_bytes());
        head[24..32].copy_from_slice(&(self.n_nodes() as u64).to_le_bytes());
        head[32..40].copy_from_slice(&(self.n_words() as u64).to_le_bytes());
        head[40..48].copy_from_slice(&self.n_train_images.to_le_bytes());
        cw.write_all(&head)?;
        let mut buf = Vec::with_capacity(1 << 16);
        for chunk in self.child_start.chunks(4096) {
            buf.clear();
            for &x in chunk {
                buf.extend_from_slice(&x.to_le_bytes());
            }
            cw.write_all(&buf)?;
        }
        for chunk in self.child_count.chunks(4096) {
            buf.clear();
            for &x in chunk {
                buf.extend_from_slice(&x.to_le_bytes());
            }
            cw.write_all(&buf)?;
        }
        for chunk in self.centres.chunks(512) {
            buf.clear();
            for c in chunk {
                buf.extend_from_slice(c);
            }
            cw.write_all(&buf)?;
        }
        for chunk in self.idf.chunks(4096) {
            buf.clear();
            for &x in chunk {
                buf.extend_from_slice(&x.to_le_bytes());
            }
            cw.write_all(&buf)?;
        }
        let crc = cw.crc.clone().finalize();
        cw.write_all(&crc.to_le_bytes())?;
        Ok(())
    }

    /// Serializes the vocabulary.
    ///
    /// Format (little-endian, version 1): a 64-byte header (`"TMVOCAB\0"`, version `u32`, branching
    /// `u32`, depth `u32`, stop fraction `f32`, nodes `u64`, words `u64`, training images `u64`, zero
    /// padding), then `child_start: [u32; nodes]`, `child_count: [u32; nodes]`,
    /// `centres: [[u8; 128]; nodes]`, `idf: [f32; words]`, and a CRC-32 of all preceding bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(self.serialized_len());
        let _ = self.write_to(&mut v);
        v
    }

    /// Parses [`to_bytes`](Vocabulary::to_bytes) output.
    ///
    /// Errors (`CorruptData`): wrong magic or version, truncated or over-long data, checksum
    /// mismatch, inconsistent tree structure, non-finite or negative idf.
    pub fn from_bytes(bytes: &[u8]) -> Result<Vocabulary> {
        if bytes.len() < VOCAB_HEADER + 4 {
            return Err(corrupt("vocabulary data truncated"));
        }
        if bytes.get(0..8) != Some(VOCAB_MAGIC.as_slice()) {
            return Err(corrupt("not a vocabulary (bad magic)"));
        }
        let version = rd_u32(bytes, 8).unwrap_or(0);
        if version != VOCAB_VERSION {
            return Err(corrupt(format!("unsupported vocabulary version {version}")));
        }
        let body = bytes.len() - 4;
        let stored = rd_u32(bytes, body).unwrap_or(0);
        if crc32fast::hash(&bytes[..body]) != stored {
            return Err(corrupt("vocabulary checksum mismatch"));
        }
        let branching = rd_u32(bytes, 12).unwrap_or(0);
        let depth = rd_u32(bytes, 16).unwrap_or(0);
        let stop_fraction = rd_f32(bytes, 20).unwrap_or(f32::NAN);
        let n_nodes = rd_u64(bytes, 24).unwrap_or(u64::MAX);
        let n_words = rd_u64(bytes, 32).unwrap_or(u64::MAX);
        let n_train_images = rd_u64(bytes, 40).unwrap_or(0);
        if !(2..=256).contains(&branching) || !(1..=12).contains(&depth) {
            return Err(corrupt("vocabulary header has bad branching or depth"));
        }
        if !(stop_fraction > 0.0 && stop_fraction <= 1.0) {
            return Err(corrupt("vocabulary header has a bad stop fraction"));
        }
        let expect = n_nodes
            .checked_mul(8 + DIM as u64)
            .and_then(|x| x.checked_add(n_words.checked_mul(4)?))
            .and_then(|x| x.checked_add(VOCAB_HEADER as u64 + 4));
        if expect != Some(bytes.len() as u64) || n_words > n_nodes {
            return Err(corrupt("vocabulary length does not match its header"));
        }
        let n = n_nodes as usize;
        let nw = n_words as usize;
        let mut off = VOCAB_HEADER;
        let read_u32s = |off: usize, n: usize| -> Vec<u32> {
            bytes[off..off + 4 * n]
                .chunks_exact(4)
                .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        let child_start = read_u32s(off, n);
        off += 4 * n;
        let child_count = read_u32s(off, n);
        off += 4 * n;
        let centres: Vec<[u8; DIM]> = bytes[off..off + DIM * n]
            .chunks_exact(DIM)
            .map(|c| {
                let mut a = [0u8; DIM];
                a.copy_from_slice(c);
                a
            })
            .collect();
        off += DIM * n;
        let idf: Vec<f32> = read_u32s(off, nw).into_iter().map(f32::from_bits).collect();
        if idf.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(corrupt("vocabulary idf is negative or not finite"));
        }
        let mut voc = Vocabulary::assemble(
            branching,
            depth,
            child_start,
            child_count,
            centres,
            idf,
            n_train_images,
            stop_fraction,
        )?;
        if voc.n_words() != nw {
            return Err(corrupt("vocabulary word count does not match its tree"));
        }
        voc.hash = voc.compute_hash();
        Ok(voc)
    }

    /// Writes [`to_bytes`](Vocabulary::to_bytes) to a file (via a temporary file and a rename).
    ///
    /// Errors: I/O (`Io`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let tmp = path.with_extension("tmp-vocab");
        {
            let f = std::fs::File::create(&tmp)?;
            let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
            self.write_to(&mut w)?;
            w.flush()?;
        }
        std::fs::rename(&tmp, path)?;
        Ok(())
    }

    /// Reads a file written by [`save`](Vocabulary::save).
    ///
    /// Errors: I/O (`Io`), as [`from_bytes`](Vocabulary::from_bytes).
    pub fn load(path: impl AsRef<Path>) -> Result<Vocabulary> {
        let bytes = std::fs::read(path)?;
        Vocabulary::from_bytes(&bytes)
    }
}
