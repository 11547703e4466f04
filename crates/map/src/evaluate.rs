//! The seed papers' experiments on any map: leave-one-out localization against a CDS computed
//! without the left-out node, leave-one-out cluster vote, and ground-truth statistics.
//!
//! - **LOO CDS** (pruning paper, 226/234): for every node `i`, the similarity graph *without*
//!   node `i` (the node is removed, not just its edges: an isolated node would be in every
//!   dominating set), its reduction (`params.reducer`, [`reducer_by_name`]) mapped back to map
//!   ids, then [`localize`] of image `i`'s features among the kept nodes, excluding `i`;
//!   localized when a node is found; with truth, correct when that node lies within 2 m.
//!   Parallel over `i`; every step is deterministic, so the result does not depend on the thread
//!   count.
//! - **LOO cluster** (hierarchical-map paper, 235/240): for every node with links (`S > 0`),
//!   [`assign_by_vote`] over its neighbours (weight 1) equals its own label.
//! - **Headings** (navigation paper, σ = 0.31 rad): for every posed edge (verified, with a
//!   pose, `S > 0`) with truth at both ends, the predicted heading
//!   [`RelativePose::ground_heading`](topomap_traits::RelativePose::ground_heading) from `a` to
//!   `b` against the true bearing from `a` to `b` minus `θ_a`, wrapped to `(−π, π]`.
//! - **Edges against truth**: every edge with `S > 0` and truth at both ends; rooms and distances.

use std::collections::BTreeMap;
use std::path::Path;

use petgraph::graph::UnGraph;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use topomap_graph::cluster::assign_by_vote;
use topomap_graph::registry::reducer_by_name;
use topomap_robust::sigma::{MAD_TO_SIGMA, median_in_place};
use topomap_traits::{Error, ErrorKind, Outcome, Result, wrap_angle};

use crate::localize::{LocalizeParams, localize};
use crate::map::Map;
use crate::progress::Progress;
use crate::store::NodeId;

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
        let text = std::fs::read_to_string(path).map_err(|e| {
            Error::new(
                ErrorKind::Io,
                format!("cannot read truth file {}: {e}", path.display()),
            )
        })?;
        Truth::from_json(&text).map_err(|e| {
            Error::new(
                ErrorKind::CorruptData,
                format!("truth file {}: {}", path.display(), e.message()),
            )
        })
    }

    /// Parses the JSON of a truth file. Errors: `CorruptData` for bad JSON or a non-finite value.
    pub fn from_json(text: &str) -> Result<Truth> {
        let t: Truth = serde_json::from_str(text)
            .map_err(|e| Error::new(ErrorKind::CorruptData, format!("not a truth file: {e}")))?;
        if let Some((name, _)) = t
            .images
            .iter()
            .find(|(_, p)| !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()))
        {
            return Err(Error::new(
                ErrorKind::CorruptData,
                format!("truth of {name:?} is not finite"),
            ));
        }
        Ok(t)
    }

    /// JSON text of the truth (the format [`Truth::load`] reads).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The truth of every map image by id (`None` where the file has none).
    pub fn by_node(&self, map: &Map) -> Vec<Option<&TruthPose>> {
        map.images
            .iter()
            .map(|im| self.images.get(&im.name))
            .collect()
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
    /// Edges whose absolute error exceeds [`GROSS_HEADING_ERROR`].
    pub gross: usize,
}

/// A heading error above this many radians counts as gross in [`HeadingStats::gross`].
pub const GROSS_HEADING_ERROR: f64 = 0.5;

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
/// ground-truth statistics (see the module docs).
///
/// Errors: an unknown reducer (`NotFound`), labels whose length is not the number of images
/// (`InvalidParameter`); reducer and localization errors.
///
/// Complexity: `n` reductions of the graph and `n` localizations (each an index query and up to
/// `params.localize.candidates` verifications).
///
/// ```no_run
/// use std::path::Path;
/// use topomap_map::evaluate::{EvalParams, Truth, evaluate};
/// use topomap_map::{Map, MapStore, SqliteStore, progress::Progress};
/// let store = SqliteStore::open_read_only(Path::new("map.sqlite"))?;
/// let map = Map::load(&store)?;
/// let truth = Truth::load(Path::new("truth.json"))?;
/// let labels: Option<Vec<u32>> = store
///     .places("ncut")?
///     .map(|l| l.into_iter().map(|(_, label)| label).collect());
/// let ev = evaluate(&map, labels.as_deref(), Some(&truth), &EvalParams::default(),
///                   &Progress::new(false))?;
/// println!("LOO CDS {}/{}", ev.loo_cds.localized, ev.loo_cds.total);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
pub fn evaluate(
    map: &Map,
    labels: Option<&[u32]>,
    truth: Option<&Truth>,
    params: &EvalParams,
    progress: &Progress,
) -> Result<Evaluation> {
    if let Some(l) = labels
        && l.len() != map.len()
    {
        return Err(Error::invalid(format!(
            "labels hold {} entries, the map has {} images",
            l.len(),
            map.len()
        )));
    }
    let truth_nodes = truth.map(|t| t.by_node(map));
    let loo_cds = loo_cds(map, truth_nodes.as_deref(), params, progress)?;
    let loo_cluster = labels.map(|l| loo_cluster(map, l));
    let headings = truth_nodes.as_deref().and_then(|t| headings(map, t));
    let edges_truth = truth_nodes.as_deref().and_then(|t| edges_truth(map, t));
    Ok(Evaluation {
        loo_cds,
        loo_cluster,
        headings,
        edges_truth,
    })
}

/// The similarity graph of `map` ([`Map::similarity_graph`]) without node `left_out`: node `j`
/// of the result is map node `j` for `j < left_out` and `j + 1` above (its weight is the map id).
pub fn graph_without(map: &Map, left_out: NodeId) -> UnGraph<u32, f64> {
    without(&map.similarity_graph(), left_out)
}

/// `full` without the node whose weight is `left_out` (node and edge order kept).
fn without(full: &UnGraph<u32, f64>, left_out: NodeId) -> UnGraph<u32, f64> {
    full.filter_map(|_, &id| (id != left_out).then_some(id), |_, &s| Some(s))
}

/// Leave-one-out localization against a CDS computed without the left-out node (see the module
/// docs); `truth` (one entry per node) enables the 2 m check.
///
/// Errors: an unknown reducer (`NotFound`); reducer and localization errors.
pub fn loo_cds(
    map: &Map,
    truth: Option<&[Option<&TruthPose>]>,
    params: &EvalParams,
    progress: &Progress,
) -> Result<LooCds> {
    let reducer = reducer_by_name(&params.reducer)?;
    let n = map.len();
    let bar = progress.bar(n as u64, "leave-one-out");
    let full = map.similarity_graph();
    let results: Vec<Result<Option<NodeId>>> = (0..n as u32)
        .into_par_iter()
        .map(|i| {
            let g = without(&full, i);
            let kept: Vec<NodeId> = reducer
                .reduce(&g)?
                .into_iter()
                .filter_map(|v| g.node_weight(v).copied())
                .collect();
            let (Some(f), Some(c)) = (map.features.get(i as usize), map.camera(i)) else {
                return Ok(None);
            };
            let found = localize(map, f, c, Some(&kept), Some(i), None, &params.localize)?;
            bar.inc(1);
            Ok(found.node)
        })
        .collect();
    bar.finish_and_clear();
    let found = results.into_iter().collect::<Result<Vec<_>>>()?;
    let mut out = LooCds {
        localized: 0,
        total: n,
        correct_within_2m: truth.map(|_| 0),
        failures: Vec::new(),
    };
    for (i, node) in found.iter().enumerate() {
        let Some(node) = node else {
            out.failures.push(i as NodeId);
            continue;
        };
        out.localized += 1;
        if let (Some(t), Some(count)) = (truth, out.correct_within_2m.as_mut())
            && let (Some(Some(p)), Some(Some(q))) = (t.get(i), t.get(*node as usize))
            && (p.x - q.x).hypot(p.y - q.y) <= 2.0
        {
            *count += 1;
        }
    }
    Ok(out)
}

/// Leave-one-out cluster vote: for every node with links (`S > 0`), whether the majority label
/// of its neighbours (weight 1, ties to the lowest label) is its own. `labels` has one entry per
/// node (entries beyond the map are ignored; missing ones count as wrong).
pub fn loo_cluster(map: &Map, labels: &[u32]) -> LooCluster {
    let mut out = LooCluster {
        correct: 0,
        total: 0,
    };
    for i in 0..map.len() as NodeId {
        let links: Vec<(usize, f64)> = map
            .neighbours(i)
            .into_iter()
            .map(|(j, _)| (j as usize, 1.0))
            .collect();
        if links.is_empty() {
            continue;
        }
        out.total += 1;
        if let Some(&own) = labels.get(i as usize)
            && assign_by_vote(labels, &links) == Some(own)
        {
            out.correct += 1;
        }
    }
    out
}

/// Heading errors of the posed edges with truth at both ends (see the module docs); `None`
/// without any such edge.
pub fn headings(map: &Map, truth: &[Option<&TruthPose>]) -> Option<HeadingStats> {
    let errors: Vec<f64> = map
        .edges
        .iter()
        .filter(|e| e.similarity > 0.0 && e.outcome == Some(Outcome::Verified))
        .filter_map(|e| {
            let pose = e.pose.as_ref()?;
            let (Some(Some(pa)), Some(Some(pb))) =
                (truth.get(e.a as usize), truth.get(e.b as usize))
            else {
                return None;
            };
            let bearing = (pb.y - pa.y).atan2(pb.x - pa.x);
            let err = wrap_angle(pose.ground_heading() - wrap_angle(bearing - pa.theta));
            err.is_finite().then_some(err)
        })
        .collect();
    if errors.is_empty() {
        return None;
    }
    let abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    let med = median(&errors);
    let dev: Vec<f64> = errors.iter().map(|e| (e - med).abs()).collect();
    Some(HeadingStats {
        count: errors.len(),
        median: median(&abs),
        rms: (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt(),
        sigma: MAD_TO_SIGMA * median(&dev),
        max: abs.iter().copied().fold(0.0, f64::max),
        gross: abs.iter().filter(|&&e| e > GROSS_HEADING_ERROR).count(),
    })
}

/// The edges with `S > 0` and truth at both ends against the truth: rooms and distances; `None`
/// without any such edge.
pub fn edges_truth(map: &Map, truth: &[Option<&TruthPose>]) -> Option<EdgeTruth> {
    let mut dists = Vec::new();
    let mut cross_room = 0;
    for e in map.edges.iter().filter(|e| e.similarity > 0.0) {
        let (Some(Some(pa)), Some(Some(pb))) = (truth.get(e.a as usize), truth.get(e.b as usize))
        else {
            continue;
        };
        dists.push((pb.x - pa.x).hypot(pb.y - pa.y));
        if let (Some(ra), Some(rb)) = (&pa.room, &pb.room)
            && ra != rb
        {
            cross_room += 1;
        }
    }
    if dists.is_empty() {
        return None;
    }
    Some(EdgeTruth {
        count: dists.len(),
        cross_room,
        median_distance: median(&dists),
        max_distance: dists.iter().copied().fold(0.0, f64::max),
    })
}

/// Median (mean of the two middle values for an even count; 0 for none).
fn median(values: &[f64]) -> f64 {
    median_in_place(&mut values.to_vec()).unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    use nalgebra::{Rotation3, Unit, Vector3};
    use topomap_traits::{FeatureSet, Keypoint, RelativePose, Sift};

    use crate::config::{BuildConfig, Pipeline};
    use crate::map::camera_for;
    use crate::store::{EdgeKind, EdgeRecord, ImageRecord};

    fn edge(a: u32, b: u32, s: f64, pose: Option<RelativePose>) -> EdgeRecord {
        EdgeRecord {
            a,
            b,
            similarity: s,
            tentative: 50,
            inliers: 40,
            outcome: Some(Outcome::Verified),
            pose,
            kind: if s > 0.0 {
                EdgeKind::Pair
            } else {
                EdgeKind::Sequence
            },
        }
    }

    /// A map of `n` one-feature images with the given edges (exhaustive index, empty).
    fn tiny_map(n: u32, edges: Vec<EdgeRecord>) -> Map {
        let config = BuildConfig {
            index: "exhaustive".into(),
            ..BuildConfig::default()
        };
        let kp = Keypoint {
            x: 1.0,
            y: 1.0,
            scale: 2.0,
            orientation: 0.0,
            response: 1.0,
            octave: 0,
        };
        let images: Vec<ImageRecord> = (0..n)
            .map(|i| ImageRecord {
                id: i,
                name: format!("i{i}"),
                camera: config.camera.clone(),
                width: 64,
                height: 16,
                n_features: 1,
            })
            .collect();
        let cameras = images
            .iter()
            .map(|im| camera_for(&im.camera, im.width, im.height).unwrap())
            .collect();
        Map {
            features: (0..n)
                .map(|i| FeatureSet::new(vec![kp], vec![Sift([i as u8; 128])]).unwrap())
                .collect(),
            images,
            cameras,
            edges,
            pipeline: Pipeline::new(&config).unwrap(),
            index: Arc::new(topomap_brute::ExhaustiveIndex::<Sift>::new()),
            config,
        }
    }

    fn pose_with_heading(phi: f64) -> RelativePose {
        // Identity rotation; the direction to B in A's frame is c = (−sin φ, 0, cos φ) = −t.
        RelativePose {
            rotation: Rotation3::identity(),
            translation: Unit::new_normalize(Vector3::new(phi.sin(), 0.0, -phi.cos())),
        }
    }

    #[test]
    fn graph_without_removes_the_node_and_keeps_map_ids_as_weights() {
        let map = tiny_map(
            4,
            vec![
                edge(0, 1, 1.0, None),
                edge(1, 2, 1.0, None),
                edge(2, 3, 0.5, None),
                edge(0, 3, 0.0, None),
            ],
        );
        let g = graph_without(&map, 1);
        assert_eq!(g.node_count(), 3);
        let weights: Vec<u32> = g.node_weights().copied().collect();
        assert_eq!(weights, [0, 2, 3]);
        // Only 2–3 survives (edges of node 1 go, the S = 0 link never counts).
        assert_eq!(g.edge_count(), 1);
        let e = g.edge_indices().next().unwrap();
        let (a, b) = g.edge_endpoints(e).unwrap();
        assert_eq!((g[a], g[b]), (2, 3));
    }

    #[test]
    fn loo_cluster_counts_nodes_whose_neighbours_vote_their_label() {
        let map = tiny_map(
            5,
            vec![
                edge(0, 1, 1.0, None),
                edge(1, 2, 1.0, None),
                edge(0, 2, 1.0, None),
                edge(2, 3, 1.0, None),
            ],
        );
        // Node 4 has no link; node 3's only neighbour is in the other cluster.
        let c = loo_cluster(&map, &[0, 0, 0, 1, 1]);
        assert_eq!((c.correct, c.total), (3, 4));
    }

    #[test]
    fn headings_compare_predicted_and_true_bearings() {
        let truth = [
            TruthPose {
                x: 0.0,
                y: 0.0,
                theta: 0.5,
                room: Some("a".into()),
            },
            TruthPose {
                x: 1.0,
                y: 1.0,
                theta: 0.0,
                room: Some("b".into()),
            },
            TruthPose {
                x: 0.0,
                y: 2.0,
                theta: -1.0,
                room: Some("b".into()),
            },
        ];
        // a→b bearing π/4 in the world, seen from θ_a = 0.5; a→c bearing π/2 from 0.5, predicted
        // 0.1 rad off.
        let map = tiny_map(
            3,
            vec![
                edge(
                    0,
                    1,
                    1.0,
                    Some(pose_with_heading(std::f64::consts::FRAC_PI_4 - 0.5)),
                ),
                edge(
                    0,
                    2,
                    1.0,
                    Some(pose_with_heading(std::f64::consts::FRAC_PI_2 - 0.4)),
                ),
                edge(1, 2, 1.0, None),
            ],
        );
        let t: Vec<Option<&TruthPose>> = truth.iter().map(Some).collect();
        let h = headings(&map, &t).unwrap();
        assert_eq!(h.count, 2);
        assert!((h.max - 0.1).abs() < 1e-9, "{h:?}");
        assert!((h.median - 0.05).abs() < 1e-9, "{h:?}");
        let e = edges_truth(&map, &t).unwrap();
        assert_eq!((e.count, e.cross_room), (3, 2));
        assert!((e.max_distance - 2.0).abs() < 1e-12);
        assert!(headings(&map, &[None, None, None]).is_none());
    }

    #[test]
    fn truth_files_parse_and_bad_ones_are_reported() {
        let t =
            Truth::from_json(r#"{"images": {"a.png": {"x": 1, "y": 2, "theta": 0.5}}}"#).unwrap();
        assert_eq!(t.images["a.png"].room, None);
        assert_eq!(Truth::from_json(&t.to_json()).unwrap(), t);
        use topomap_traits::HasErrorKind;
        assert_eq!(
            Truth::from_json("{").unwrap_err().kind(),
            ErrorKind::CorruptData
        );
        let e = Truth::load(Path::new("/nonexistent/truth.json")).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Io);
        assert!(e.to_string().contains("/nonexistent/truth.json"));
    }

    #[test]
    fn median_of_even_and_odd_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }
}
