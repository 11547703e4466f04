//! Global localization of a new image: index shortlist → verification → best node and
//! similarity, in the whole map or among a subset (a reduced map); its place by majority vote.
#![allow(unused_variables)]

use serde::Serialize;
use topomap_traits::{CameraModel, FeatureSet, Outcome, Result};

use crate::map::Map;
use crate::store::NodeId;
use crate::todo_err;

/// Parameters of [`localize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalizeParams {
    /// Shortlist length (index candidates verified). Default 12.
    pub candidates: usize,
    /// Seed of the verifications.
    pub seed: u64,
}

impl Default for LocalizeParams {
    fn default() -> Self {
        LocalizeParams {
            candidates: 12,
            seed: 0,
        }
    }
}

/// One verified candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateMatch {
    /// The map node.
    pub node: NodeId,
    /// Its index score.
    pub score: f32,
    /// Similarity of the query to it (0 when it did not verify).
    pub similarity: f64,
    /// Verified inliers.
    pub inliers: u32,
    /// How the verification ended (`None`: too few matches to verify).
    #[serde(skip)]
    pub outcome: Option<Outcome>,
}

/// The result of [`localize`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Localization {
    /// The best node (highest similarity > 0), if any candidate verified.
    pub node: Option<NodeId>,
    /// Its similarity (0 without a node).
    pub similarity: f64,
    /// Its inliers.
    pub inliers: u32,
    /// Place label by majority vote of the verified candidates (with `labels`).
    pub cluster: Option<u32>,
    /// Every verified candidate, best first.
    pub candidates: Vec<CandidateMatch>,
}

/// Localizes `features` (seen by `camera`) in `map`: the index shortlist restricted to `among`
/// (all nodes when `None`) and without `exclude`, each candidate verified with the map's
/// pipeline; `labels` (one per node) gives the place vote.
pub fn localize(
    map: &Map,
    features: &FeatureSet,
    camera: &dyn CameraModel,
    among: Option<&[NodeId]>,
    exclude: Option<NodeId>,
    labels: Option<&[u32]>,
    params: &LocalizeParams,
) -> Result<Localization> {
    Err(todo_err("localize"))
}
