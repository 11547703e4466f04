//! Builds a Zipf-like synthetic index in memory and times `query_words` (for profiling; not a test).
//! Usage: `zipf_profile [images]` (default 300 000).
#![allow(clippy::unwrap_used)] // a measuring tool: failing loudly is intended

use std::sync::Arc;
use std::time::Instant;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary, WordId};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(300_000);
    let mut voc = Vocabulary::random(&VocabParams::default()).unwrap();
    let nw = voc.n_words();
    let mut perm: Vec<WordId> = (0..nw as WordId).collect();
    perm.shuffle(&mut ChaCha8Rng::seed_from_u64(7));
    let ln = ((nw + 1) as f64).ln();
    let draw = |rng: &mut ChaCha8Rng| -> WordId {
        let u: f64 = rng.random();
        perm[((u * ln).exp() as usize).clamp(1, nw) - 1]
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let train: Vec<Vec<WordId>> = (0..20_000)
        .map(|_| (0..200).map(|_| draw(&mut rng)).collect())
        .collect();
    let refs: Vec<&[WordId]> = train.iter().map(|v| v.as_slice()).collect();
    voc.fit_idf(&refs, 0.25).unwrap();
    let index = VocabTreeIndex::new(Arc::new(voc), IndexParams::default());
    for id in 0..n as u64 {
        let w: Vec<WordId> = (0..200).map(|_| draw(&mut rng)).collect();
        index.insert_words(id, &w).unwrap();
    }
    index.compact().unwrap();
    let qs: Vec<Vec<WordId>> = (0..64)
        .map(|_| (0..200).map(|_| draw(&mut rng)).collect())
        .collect();
    let voc = index.vocabulary().clone();
    let sets: Vec<topomap_traits::FeatureSet> = qs
        .iter()
        .map(|q| {
            let d: Vec<topomap_traits::Sift> =
                q.iter().map(|&w| voc.word_centre(w).unwrap()).collect();
            let kp = topomap_traits::Keypoint {
                x: 0.0,
                y: 0.0,
                scale: 1.0,
                orientation: 0.0,
                response: 1.0,
                octave: 0,
            };
            topomap_traits::FeatureSet::new(vec![kp; d.len()], d).unwrap()
        })
        .collect();
    for round in 0..3 {
        let t = Instant::now();
        for _ in 0..4 {
            for f in &sets {
                let w: Vec<WordId> = f.descriptors().iter().map(|d| voc.quantize(d)).collect();
                std::hint::black_box(index.query_words(&w, 10).unwrap());
            }
        }
        println!(
            "seq quantize + query_words {round}: {:.3} ms",
            t.elapsed().as_secs_f64() * 1e3 / (4 * qs.len()) as f64
        );
        let t = Instant::now();
        for _ in 0..4 {
            for f in &sets {
                std::hint::black_box(topomap_traits::ImageIndex::query(&index, f, 10).unwrap());
            }
        }
        println!(
            "ImageIndex::query {round}: {:.3} ms",
            t.elapsed().as_secs_f64() * 1e3 / (4 * qs.len()) as f64
        );
    }
    for round in 0..3 {
        let t = Instant::now();
        let mut s = 0.0;
        for _ in 0..4 {
            for q in &qs {
                s += index.query_words(q, 10).unwrap()[0].score;
            }
        }
        println!(
            "round {round}: {:.3} ms per query ({s})",
            t.elapsed().as_secs_f64() * 1e3 / (4 * qs.len()) as f64
        );
    }
}
