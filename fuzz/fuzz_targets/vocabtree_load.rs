//! Vocabulary-tree index and vocabulary loading on arbitrary bytes: an error, never a panic; an
//! index that loads answers a query without panicking.
#![no_main]

use std::sync::{Arc, LazyLock};

use libfuzzer_sys::fuzz_target;
use topomap_vocabtree::{VocabParams, VocabTreeIndex, Vocabulary};

static VOCAB: LazyLock<Option<Arc<Vocabulary>>> = LazyLock::new(|| {
    let params = VocabParams { branching: 4, depth: 2, ..VocabParams::default() };
    Vocabulary::random(&params).ok().map(Arc::new)
});

fuzz_target!(|data: &[u8]| {
    let _ = Vocabulary::from_bytes(data);
    if let Some(vocab) = VOCAB.as_ref()
        && let Ok(index) = VocabTreeIndex::from_bytes(data, vocab)
    {
        let _ = index.query_words(&[0, 1, 2, 3], 5);
    }
});
