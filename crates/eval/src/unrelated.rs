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
    let linked: Vec<(bool, Option<(f64, usize)>)> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let (r, s) = pipeline.score_pair(
                (a, &inputs[a]),
                (b, &inputs[b]),
                &matching,
                None,
                pair_seed(seed, a, b),
            )?;
            let nfa = r
                .verification
                .as_ref()
                .and_then(|v| v.log10_nfa.map(|x| (x, v.n_inliers())));
            Ok((s > 0.0, nfa))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut sig: Vec<(f64, usize)> = linked.iter().filter(|l| l.0).filter_map(|l| l.1).collect();
    eprintln!(
        "significance (log10 NFA, inliers) of linked unrelated pairs: {}",
        quantiles(&mut sig)
    );
    let linked: Vec<bool> = linked.iter().map(|l| l.0).collect();
    Ok(Count {
        hits: linked.iter().filter(|&&l| l).count(),
        total: pairs.len(),
    })
}

/// `"n; log10 NFA min/median/max; inliers median/max"` of `(log10 NFA, inliers)` pairs (sorted in
/// place), for the harness's diagnostics.
pub fn quantiles(v: &mut [(f64, usize)]) -> String {
    if v.is_empty() {
        return "none".into();
    }
    v.sort_by(|x, y| x.0.total_cmp(&y.0));
    let n = v.len();
    let mut inl: Vec<usize> = v.iter().map(|x| x.1).collect();
    inl.sort_unstable();
    format!(
        "{n}: log10 NFA min {:.1} / 5 % {:.1} / median {:.1} / 95 % {:.1} / max {:.1}; inliers median {} max {}",
        v[0].0,
        v[n / 20].0,
        v[n / 2].0,
        v[(n * 19 / 20).min(n - 1)].0,
        v[n - 1].0,
        inl[n / 2],
        inl[n - 1]
    )
}
