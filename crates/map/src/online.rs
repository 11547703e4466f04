//! The image-collections paper's online builder: per frame, query the index, verify the top
//! candidates, link on a match (loop closure) or add the frame as a new node.
#![allow(unused_variables, dead_code)]

use serde::Serialize;
use topomap_traits::{FeatureSet, Result};

use crate::build::Extracted;
use crate::config::BuildConfig;
use crate::store::{MapStore, NodeId};
use crate::todo_err;

/// What happened to one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum FrameOutcome {
    /// The frame became node `id`, linked to the previous frame's node (if any).
    Added {
        /// The new node.
        id: NodeId,
        /// The previous frame's node it was linked to.
        linked_to: Option<NodeId>,
    },
    /// The frame matched node `node` (similarity `similarity`); only a link from the previous
    /// frame's node to `node` was added (a loop closure), and `node` is now the current node.
    Matched {
        /// The matched node.
        node: NodeId,
        /// Its similarity.
        similarity: f64,
        /// The previous frame's node that was linked to it.
        linked_from: Option<NodeId>,
    },
}

/// The online builder over a store (see the module docs). Every frame is one transaction.
pub struct OnlineBuilder<'s> {
    store: &'s mut dyn MapStore,
    config: BuildConfig,
}

impl<'s> OnlineBuilder<'s> {
    /// Starts (or continues) an online build into `store`. A new map stores `config`; an existing
    /// one must have been built online and its stored config is used. `training` feeds the index
    /// training when the store has none (e.g. the first frames of the sequence).
    pub fn new(
        store: &'s mut dyn MapStore,
        config: &BuildConfig,
        training: &[&FeatureSet],
    ) -> Result<OnlineBuilder<'s>> {
        Err(todo_err("OnlineBuilder::new"))
    }

    /// Processes the next frame of the sequence.
    pub fn push(&mut self, frame: &Extracted) -> Result<FrameOutcome> {
        Err(todo_err("OnlineBuilder::push"))
    }

    /// Image pairs verified so far.
    pub fn pairs_verified(&self) -> usize {
        0
    }
}
