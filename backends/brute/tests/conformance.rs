//! The shared conformance suites (`topomap-conformance`) for the brute-force matcher (exact, also
//! on float descriptors, on both kernels) and the exhaustive index.

use topomap_brute::{BruteForce, BruteForceParams, ExhaustiveIndex};
use topomap_conformance::index::Collection;
use topomap_conformance::matcher::MatcherBounds;
use topomap_traits::Sift;

/// The matcher forced onto the `f32` (faer) path.
#[allow(clippy::unwrap_used)]
fn f32_path() -> BruteForce {
    BruteForce::with_params(BruteForceParams {
        simd: false,
        ..Default::default()
    })
    .unwrap()
}

topomap_conformance::matcher_conformance!(brute, BruteForce::new(), MatcherBounds::exact(), float);
topomap_conformance::matcher_conformance!(brute_f32, f32_path(), MatcherBounds::exact(), float);

fn make(_collection: &Collection) -> ExhaustiveIndex<Sift> {
    ExhaustiveIndex::new()
}

topomap_conformance::index_conformance!(exhaustive, make);
