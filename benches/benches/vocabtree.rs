//! Criterion benchmarks of the vocabulary-tree image index (group `vocabtree`).
//!
//! Scale test (defaults: 1 000 000 images × 200 words; override with `VOCABTREE_IMAGES`,
//! `VOCABTREE_WORDS`):
//! - vocabulary: a full depth-6, branching-10 tree (10^6 words) from `Vocabulary::random` (training
//!   a real 10^6-leaf tree would need ≥ 10^6 training descriptors and minutes; the random tree is
//!   hierarchical like a trained one, so greedy descent does the same work). Its idf is fitted with
//!   `Vocabulary::fit_idf` on 20 000 synthetic images of the same word distribution (default stop list:
//!   words in > 25 % of the images get idf 0).
//! - database: images inserted with `insert_words` (no quantization), words drawn either uniformly
//!   or Zipf-like (`rank = ⌊(N+1)^u⌋`, u uniform: a discretized log-uniform law, P(rank) ≈ 1/(rank·ln N),
//!   exponent ≈ 1; ranks mapped to words by a random permutation). Built once per run, saved to
//!   `CARGO_TARGET_TMPDIR` (deleted at the end), dropped, and re-opened with `VocabTreeIndex::open` (mmap).
//! - `query_uniform` / `query_zipf`: `ImageIndex::query` (k = 10) with 200 query descriptors
//!   **including their quantization** (descriptor = leaf centre of a word drawn from the same law,
//!   plus ±1 noise), against the memory-mapped 1M-image index.
//! - `open`: mapping + full CRC verification + structural checks of the index file.
//! - `train_100k`: one-shot timing (printed, not a criterion bench) of `Vocabulary::train` on
//!   100 000 clustered descriptors (500 images) with branching 10, depth 6.
//!
//! Memory per feature (file bytes / features) and build times are printed to stderr.
//!
//! `VOCABTREE_LAWS=zipf` (or `uniform`) runs one distribution only.
//!
//! Run on one core: `RAYON_NUM_THREADS=1 cargo bench -p topomap-benches --bench vocabtree`.

#![allow(clippy::expect_used)] // bench setup: failing loudly is intended

use std::hint::black_box;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{FeatureSet, ImageIndex, Keypoint, Sift};
use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary, WordId};

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Law {
    Uniform,
    Zipf,
}

struct WordGen {
    law: Law,
    n: usize,
    perm: Vec<WordId>,
    ln_n1: f64,
}

impl WordGen {
    fn new(law: Law, n: usize, seed: u64) -> Self {
        let mut perm: Vec<WordId> = (0..n as WordId).collect();
        perm.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        WordGen {
            law,
            n,
            perm,
            ln_n1: ((n + 1) as f64).ln(),
        }
    }

    #[inline]
    fn draw(&self, rng: &mut ChaCha8Rng) -> WordId {
        match self.law {
            Law::Uniform => rng.random_range(0..self.n as WordId),
            Law::Zipf => {
                let u: f64 = rng.random();
                let r = ((u * self.ln_n1).exp() as usize).clamp(1, self.n);
                self.perm[r - 1]
            }
        }
    }
}

fn kp() -> Keypoint {
    Keypoint {
        x: 0.0,
        y: 0.0,
        scale: 1.0,
        orientation: 0.0,
        response: 1.0,
        octave: 0,
    }
}

struct Setup {
    index: VocabTreeIndex,
    queries: Vec<FeatureSet<Sift>>,
    voc: Arc<Vocabulary>,
    path: std::path::PathBuf,
}

fn setup(base: &Vocabulary, law: Law, n_images: usize, n_words: usize) -> Setup {
    let name = if law == Law::Uniform {
        "uniform"
    } else {
        "zipf"
    };
    let wg = WordGen::new(law, base.n_words(), 7);
    // idf from 20 000 synthetic images of the same law.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let train: Vec<Vec<WordId>> = (0..20_000)
        .map(|_| (0..n_words).map(|_| wg.draw(&mut rng)).collect())
        .collect();
    let refs: Vec<&[WordId]> = train.iter().map(|v| v.as_slice()).collect();
    let mut voc = base.clone();
    voc.fit_idf(&refs, 0.25).expect("fit_idf");
    drop(train);
    let stop = voc.idf().iter().filter(|&&x| x == 0.0).count();
    let voc = Arc::new(voc);
    let path =
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("vocabtree-{name}.idx"));
    {
        let index = VocabTreeIndex::new(voc.clone(), IndexParams::default());
        let t = Instant::now();
        let mut words = Vec::with_capacity(n_words);
        for id in 0..n_images as u64 {
            words.clear();
            words.extend((0..n_words).map(|_| wg.draw(&mut rng)));
            index.insert_words(id, &words).expect("insert");
        }
        let build = t.elapsed();
        let st = index.stats();
        eprintln!(
            "[{name}] in-memory (uncompacted) heap {:.1} MB = {:.2} bytes/feature",
            st.delta_heap_bytes as f64 / 1e6,
            st.delta_heap_bytes as f64 / st.features as f64
        );
        let t = Instant::now();
        index.save(&path).expect("save");
        let save = t.elapsed();
        let file = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        eprintln!(
            "[{name}] {} images, {} features, {} postings ({:.3}/feature), {stop} stop words; \
             build {:.1} s, save {:.1} s",
            st.images,
            st.features,
            st.postings,
            st.postings as f64 / st.features as f64,
            build.as_secs_f64(),
            save.as_secs_f64()
        );
        eprintln!(
            "[{name}] file {:.1} MB = {:.2} bytes/feature (postings {:.2} + direct {:.2} + per-image {:.3} + per-word {:.3})",
            file as f64 / 1e6,
            file as f64 / st.features as f64,
            st.posting_bytes as f64 / st.features as f64,
            st.direct_bytes as f64 / st.features as f64,
            (st.per_image_bytes * st.images as u64) as f64 / st.features as f64,
            (st.per_word_bytes * voc.n_words() as u64) as f64 / st.features as f64,
        );
    }
    let t = Instant::now();
    let index = VocabTreeIndex::open(&path, &voc).expect("open");
    eprintln!("[{name}] first open {:.3} s", t.elapsed().as_secs_f64());
    let mut qrng = ChaCha8Rng::seed_from_u64(99);
    let queries = (0..64)
        .map(|_| {
            let d: Vec<Sift> = (0..n_words)
                .map(|_| {
                    let mut c = voc.word_centre(wg.draw(&mut qrng)).expect("centre").0;
                    for x in c.iter_mut() {
                        *x = (*x as i32 + qrng.random_range(-1..=1)).clamp(0, 255) as u8;
                    }
                    Sift(c)
                })
                .collect();
            FeatureSet::new(vec![kp(); d.len()], d).expect("set")
        })
        .collect();
    Setup {
        index,
        queries,
        voc,
        path,
    }
}

fn train_once() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let centres: Vec<[u8; 128]> = (0..5000)
        .map(|_| {
            let mut c = [0u8; 128];
            c.iter_mut().for_each(|x| *x = rng.random_range(10..246));
            c
        })
        .collect();
    let images: Vec<Vec<Sift>> = (0..500)
        .map(|_| {
            (0..200)
                .map(|_| {
                    let mut c = centres[rng.random_range(0..centres.len())];
                    c.iter_mut().for_each(|x| {
                        *x = (*x as i32 + rng.random_range(-8..=8)).clamp(0, 255) as u8
                    });
                    Sift(c)
                })
                .collect()
        })
        .collect();
    let refs: Vec<&[Sift]> = images.iter().map(|v| v.as_slice()).collect();
    let t = Instant::now();
    let voc = Vocabulary::train(&refs, &VocabParams::default(), &mut |_| {}).expect("train");
    eprintln!(
        "[train] 100 000 descriptors, branching 10, depth 6: {:.2} s, {} words ({} threads)",
        t.elapsed().as_secs_f64(),
        voc.n_words(),
        rayon::current_num_threads()
    );
}

fn vocabtree(c: &mut Criterion) {
    let n_images = env_usize("VOCABTREE_IMAGES", 1_000_000);
    let n_words = env_usize("VOCABTREE_WORDS", 200);
    train_once();
    let t = Instant::now();
    let base = Vocabulary::random(&VocabParams::default()).expect("random vocabulary");
    eprintln!(
        "[vocab] random tree: {} nodes, {} words, {:.2} s",
        base.n_nodes(),
        base.n_words(),
        t.elapsed().as_secs_f64()
    );
    let mut group = c.benchmark_group("vocabtree");
    group
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    let laws = std::env::var("VOCABTREE_LAWS").unwrap_or_else(|_| "uniform,zipf".into());
    for law in [Law::Uniform, Law::Zipf] {
        let lname = if law == Law::Uniform {
            "uniform"
        } else {
            "zipf"
        };
        if !laws.split(',').any(|l| l.trim() == lname) {
            continue;
        }
        let s = setup(&base, law, n_images, n_words);
        let name = if law == Law::Uniform {
            "uniform"
        } else {
            "zipf"
        };
        let mut i = 0;
        group.bench_function(format!("query_{name}_{n_images}"), |b| {
            b.iter(|| {
                i = (i + 1) % s.queries.len();
                black_box(s.index.query(&s.queries[i], 10).expect("query"))
            })
        });
        let mut j = 0;
        let words: Vec<Vec<WordId>> = s
            .queries
            .iter()
            .map(|q| s.voc.quantize_all(q.descriptors()))
            .collect();
        group.bench_function(format!("quantize_200_{name}"), |b| {
            b.iter(|| {
                j = (j + 1) % s.queries.len();
                black_box(s.voc.quantize_all(s.queries[j].descriptors()))
            })
        });
        let mut j = 0;
        group.bench_function(format!("query_words_{name}_{n_images}"), |b| {
            b.iter(|| {
                j = (j + 1) % words.len();
                black_box(s.index.query_words(&words[j], 10).expect("query"))
            })
        });
        if law == Law::Uniform {
            group.sample_size(10);
            group.bench_function(format!("open_{n_images}"), |b| {
                b.iter(|| black_box(VocabTreeIndex::open(&s.path, &s.voc).expect("open").len()))
            });
            group.sample_size(20);
        }
        let path = s.path.clone();
        drop(s);
        // Several GB at full scale: do not leave them behind.
        let _ = std::fs::remove_file(path);
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default();
    targets = vocabtree
}
criterion_main!(benches);
