//! The shared conformance suite (`topomap-conformance`) for the vocabulary-tree index, with its
//! file format.

use std::sync::{Arc, OnceLock};

use topomap_conformance::index::{Collection, Persistence};
use topomap_traits::Sift;

use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};

/// One vocabulary trained on the (always standard) conformance collection, grouped by image.
#[allow(clippy::unwrap_used)]
fn vocab(c: &Collection) -> Arc<Vocabulary> {
    static V: OnceLock<Arc<Vocabulary>> = OnceLock::new();
    V.get_or_init(|| {
        let groups: Vec<&[Sift]> = c.images.iter().map(|(_, f)| f.descriptors()).collect();
        let params = VocabParams {
            branching: 8,
            depth: 3,
            iterations: 8,
            seed: 1,
            stop_fraction: 0.5,
        };
        Arc::new(Vocabulary::train(&groups, &params, &mut |_| {}).unwrap())
    })
    .clone()
}

fn make(c: &Collection) -> VocabTreeIndex {
    VocabTreeIndex::new(vocab(c), IndexParams::default())
}

topomap_conformance::index_conformance!(
    vocabtree,
    make,
    persistence = Persistence {
        save: |i: &VocabTreeIndex| i.to_bytes(),
        load: |b: &[u8], c: &Collection| VocabTreeIndex::from_bytes(b, &vocab(c)),
    }
);
