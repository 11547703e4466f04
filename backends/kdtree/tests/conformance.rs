//! The shared conformance suites (`topomap-conformance`) for the approximate kd-tree matcher and
//! the kd-tree image index.

use topomap_conformance::index::Collection;
use topomap_conformance::matcher::MatcherBounds;
use topomap_kdtree::{KdIndexParams, KdTreeIndex, KdTreeMatcher, KdTreeParams, Pca};

#[allow(clippy::unwrap_used)]
fn matcher() -> KdTreeMatcher {
    KdTreeMatcher::new(KdTreeParams::default()).unwrap()
}

topomap_conformance::matcher_conformance!(kdtree, matcher(), MatcherBounds::approximate());

#[allow(clippy::unwrap_used)]
fn make(collection: &Collection) -> KdTreeIndex {
    let basis = Pca::fit(&collection.sample, 24).unwrap();
    KdTreeIndex::new(KdIndexParams::default(), basis).unwrap()
}

topomap_conformance::index_conformance!(kdtree_index, make);
