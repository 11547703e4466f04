//! The seed papers' experiments on any map: leave-one-out localization against a CDS computed
//! without the left-out node, leave-one-out cluster vote, and ground-truth statistics.
#![allow(unused_variables)]

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use topomap_traits::Result;

use crate::localize::LocalizeParams;
use crate::map::Map;
use crate::progress::Progress;
use crate::store::NodeId;
use crate::todo_err;

/// Ground truth of one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthPose {
    /// Position east, metres.
    pub x: f64,
    /// Position north, metres.
    pub y: f64,
    /// Direction of the camera's forward axis, radians counter-clockwise from +x.
    pub theta: f64,
    /// Room or place name, if known.
    #[serde(default)]
    pub room: Option<String>,
}

/// A ground-truth file: `{"images": {"name": {"x": …, "y": …, "theta": …, "room": …}}}`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Truth {
    /// Truth by image name.
    pub images: BTreeMap<String, TruthPose>,
}

impl Truth {
    /// Reads a truth file. Errors: `Io` (naming the file), `CorruptData` for bad JSON.
    pub fn load(path: &Path) -> Result<Truth> {
        Err(todo_err("Truth::load"))
    }
}

/// Parameters of [`evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct EvalParams {
    /// Reducer registry name for the leave-one-out CDS.
    pub reducer: String,
    /// Localization of the left-out images.
    pub localize: LocalizeParams,
}

impl Default for EvalParams {
    fn default() -> Self {
        EvalParams {
            reducer: "greedy-pruned".into(),
            localize: LocalizeParams::default(),
        }
    }
}

/// Leave-one-out localization against a CDS computed without the left-out node.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LooCds {
    /// Left-out images localized at a kept node.
    pub localized: usize,
    /// Images tried.
    pub total: usize,
    /// Left-out images whose best kept node is within 2 m of it (with truth).
    pub correct_within_2m: Option<usize>,
    /// Images that were not localized.
    pub failures: Vec<NodeId>,
}

/// Leave-one-out cluster vote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LooCluster {
    /// Images whose linked images' majority label is their own.
    pub correct: usize,
    /// Images with at least one link.
    pub total: usize,
}

/// Heading errors of the map's posed edges against the truth, radians.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeadingStats {
    /// Edges with a pose and truth at both ends.
    pub count: usize,
    /// Median absolute error.
    pub median: f64,
    /// Root mean square error.
    pub rms: f64,
    /// Robust standard deviation (1.4826 × median absolute deviation).
    pub sigma: f64,
    /// Largest absolute error.
    pub max: f64,
}

/// Edges against the truth positions and rooms.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EdgeTruth {
    /// Edges with truth at both ends.
    pub count: usize,
    /// Edges whose images lie in different rooms.
    pub cross_room: usize,
    /// Median distance between linked images, metres.
    pub median_distance: f64,
    /// Largest distance between linked images, metres.
    pub max_distance: f64,
}

/// Everything [`evaluate`] measured (the keys of `topomap evaluate --json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// Leave-one-out localization against a CDS.
    pub loo_cds: LooCds,
    /// Leave-one-out cluster vote (with labels).
    pub loo_cluster: Option<LooCluster>,
    /// Heading errors (with truth).
    pub headings: Option<HeadingStats>,
    /// Edges against the truth (with truth).
    pub edges_truth: Option<EdgeTruth>,
}

/// Runs the evaluations on `map`; `labels` (one per node) enables the cluster vote, `truth` the
/// ground-truth statistics.
pub fn evaluate(
    map: &Map,
    labels: Option<&[u32]>,
    truth: Option<&Truth>,
    params: &EvalParams,
    progress: &Progress,
) -> Result<Evaluation> {
    Err(todo_err("evaluate"))
}
