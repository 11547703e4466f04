//! Times quantization on a cached (depth 3) and a full (depth 6) random tree. Not a test.
#![allow(clippy::unwrap_used)] // a measuring tool: failing loudly is intended

use std::time::Instant;

use topomap_traits::Sift;
use topomap_vocabtree::{VocabParams, Vocabulary};

fn main() {
    for depth in [3, 6] {
        let voc = Vocabulary::random(&VocabParams {
            depth,
            ..Default::default()
        })
        .unwrap();
        let qs: Vec<Sift> = (0..20_000u32)
            .map(|i| {
                voc.word_centre(i.wrapping_mul(2_654_435_761) % voc.n_words() as u32)
                    .unwrap()
            })
            .collect();
        for _ in 0..3 {
            let t = Instant::now();
            let mut s = 0u64;
            for q in &qs {
                s += voc.quantize(q) as u64;
            }
            let dt = t.elapsed().as_secs_f64();
            println!(
                "depth {depth}: {:.2} µs per descriptor ({s})",
                dt / qs.len() as f64 * 1e6
            );
            let t = Instant::now();
            let w = voc.quantize_all(&qs);
            let dt = t.elapsed().as_secs_f64();
            let same = w.iter().zip(&qs).all(|(w, q)| *w == voc.quantize(q));
            println!(
                "  batch: {:.2} µs per descriptor (same: {same})",
                dt / qs.len() as f64 * 1e6
            );
        }
    }
}
