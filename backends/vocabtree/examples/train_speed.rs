//! Times `Vocabulary::train` on clustered synthetic descriptors. Usage: `train_speed [descriptors]`
//! (default 1 000 000, 200 per image). Not a test.
#![allow(clippy::unwrap_used)] // a measuring tool: failing loudly is intended

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::Sift;
use topomap_vocabtree::{VocabParams, Vocabulary};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let centres: Vec<[u8; 128]> = (0..n / 20)
        .map(|_| {
            let mut c = [0u8; 128];
            c.iter_mut().for_each(|x| *x = rng.random_range(10..246));
            c
        })
        .collect();
    let images: Vec<Vec<Sift>> = (0..n / 200)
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
    let voc = Vocabulary::train(&refs, &VocabParams::default(), &mut |_| {}).unwrap();
    println!(
        "{n} descriptors, branching 10, depth 6: {:.2} s, {} words, {} threads",
        t.elapsed().as_secs_f64(),
        voc.n_words(),
        rayon::current_num_threads()
    );
}
