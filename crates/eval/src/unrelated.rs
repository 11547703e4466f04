//! Unrelated pairs: images of different worlds and real sets, which see no common place, through
//! the default pair scoring. A pair with `S > 0` is a link between unrelated images.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use topomap_graph::build::{ImageInput, pair_seed};
use topomap_map::build::Extracted;
use topomap_map::map::camera_for;
use topomap_map::{BuildConfig, Pipeline};
use topomap_traits::Result;

use crate::row::Count;

/// Scores up to `max_pairs` pairs `(i, j)` of `images` from different sources (`images[i].0`
/// names the source), chosen by a seeded shuffle of all such pairs, with `config`'s pipeline and
/// no σ_global; counts the pairs with `S > 0`.
///
/// Errors: an image whose camera spec does not fit its size, matcher or verifier errors.
pub fn unrelated_links(
    images: &[(usize, Extracted)],
    config: &BuildConfig,
    max_pairs: usize,
    seed: u64,
) -> Result<Count> {
    let pipeline = Pipeline::new(config)?;
    let cameras = images
        .iter()
        .map(|(_, e)| camera_for(&e.camera, e.width, e.height))
        .collect::<Result<Vec<_>>>()?;
    let inputs: Vec<ImageInput<'_>> = images
        .iter()
        .zip(&cameras)
        .map(|((_, e), c)| ImageInput::with_camera(&e.features, c.as_dyn()))
        .collect();
    let mut pairs = Vec::new();
    for i in 0..images.len() {
        for j in i + 1..images.len() {
            if images[i].0 != images[j].0 {
                pairs.push((i, j));
            }
        }
    }
    pairs.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    pairs.truncate(max_pairs);
    let matching = config.match_params();
    let linked: Vec<bool> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let (_, s) = pipeline.score_pair(
                (a, &inputs[a]),
                (b, &inputs[b]),
                &matching,
                None,
                pair_seed(seed, a, b),
            )?;
            Ok(s > 0.0)
        })
        .collect::<Result<_>>()?;
    Ok(Count {
        hits: linked.iter().filter(|&&l| l).count(),
        total: pairs.len(),
    })
}
