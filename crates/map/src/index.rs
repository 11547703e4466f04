//! The image index of a map, by registry name: training (vocabulary, PCA basis), filling, and
//! keeping it in the store.
#![allow(unused_variables)]

use std::sync::Arc;

use topomap_traits::{FeatureSet, ImageIndex, Result};

use crate::config::BuildConfig;
use crate::store::MapStore;
use crate::todo_err;

/// An empty index of `config.index` trained on `training` (the vocabulary tree's vocabulary, the
/// kd-tree's PCA basis; the exhaustive index needs none), deterministic under `config.seed`.
/// The training state is stored in `store` as a blob so that later opens and online additions
/// reuse it; when `store` already holds one, it is used and `training` is ignored.
pub fn prepare_index(
    config: &BuildConfig,
    training: &[&FeatureSet],
    store: &mut dyn MapStore,
) -> Result<Arc<dyn ImageIndex>> {
    Err(todo_err("prepare_index"))
}

/// The index of a stored map: its stored training state, filled with `features` (image `i` under
/// id `i`). Errors: `CorruptData` when the store lacks the training state its index needs.
pub fn load_index(
    config: &BuildConfig,
    features: &[FeatureSet],
    store: &dyn MapStore,
) -> Result<Arc<dyn ImageIndex>> {
    Err(todo_err("load_index"))
}
