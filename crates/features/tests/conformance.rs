//! The shared conformance suite (`topomap-conformance`) for the SIFT extractor: plain, capped and
//! RootSIFT. The pyramid of a 128-row panorama has 6 octaves (the first up-sampled), so shifts by
//! multiples of 32 columns are exact.

use topomap_features::sift::{SiftExtractor, SiftParams};

#[allow(clippy::unwrap_used)]
fn sift(params: SiftParams) -> SiftExtractor {
    SiftExtractor::new(params).unwrap()
}

topomap_conformance::extractor_conformance!(
    sift_default,
    sift(SiftParams::default()),
    quantum = 32,
    min_features = 50,
);

topomap_conformance::extractor_conformance!(
    sift_root_capped,
    sift(SiftParams {
        root_sift: true,
        max_features: Some(300),
        ..SiftParams::default()
    }),
    quantum = 32,
    min_features = 50,
);
