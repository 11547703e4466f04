//! Global localization of a new image: index shortlist → verification → best node and
//! similarity, in the whole map or among a subset (a reduced map); its place by majority vote.
//!
//! Method: the map's image index proposes a shortlist (filtered by `among` / `exclude` before the
//! top `candidates` are taken; `exclude` through [`ImageIndex::query_excluding`](topomap_traits::ImageIndex::query_excluding)), each candidate is matched and verified with the map's pipeline
//! ([`evaluate_pair`](topomap_graph::build::evaluate_pair) with the query as image `a`, seed [`pair_seed`]`(seed, n, node)` where `n`
//! is the number of map images — the id the query would get), scored with the map's similarity
//! and stored σ_global; the best node is the highest `S > 0`, ties to the lower id. The place is
//! the majority vote ([`assign_by_vote`], weight 1) of the candidates with `S > 0`.

use rayon::prelude::*;
use serde::Serialize;
use topomap_graph::build::{ImageInput, pair_seed};
use topomap_graph::cluster::assign_by_vote;
use topomap_traits::{CameraModel, Error, FeatureSet, Outcome, Result};

use crate::map::Map;
use crate::store::NodeId;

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
///
/// A query without features, or no candidate left after filtering, gives a localization without
/// a node (not an error).
///
/// Errors: `labels` whose length is not the number of images, `among` naming a node outside the
/// map (`InvalidParameter`); a non-finite keypoint (`NonFinite`); index, matcher, verifier and
/// similarity errors (e.g. a measure that needs σ_global on a map without one).
///
/// Complexity: one index query plus `candidates` matchings and verifications (in parallel).
///
/// ```no_run
/// use topomap_map::{Map, SqliteStore, localize::{localize, LocalizeParams}};
/// # fn demo(query: &topomap_traits::FeatureSet) -> topomap_traits::Result<()> {
/// let store = SqliteStore::open_read_only(std::path::Path::new("map.sqlite"))?;
/// let map = Map::load(&store)?;
/// let camera = map.camera(0).unwrap(); // the query's camera: here the same as image 0's
/// let found = localize(&map, query, camera, None, None, None, &LocalizeParams::default())?;
/// println!("{:?} S = {}", found.node.map(|n| map.name(n)), found.similarity);
/// # Ok(()) }
/// ```
pub fn localize(
    map: &Map,
    features: &FeatureSet,
    camera: &dyn CameraModel,
    among: Option<&[NodeId]>,
    exclude: Option<NodeId>,
    labels: Option<&[u32]>,
    params: &LocalizeParams,
) -> Result<Localization> {
    let n = map.len();
    if let Some(l) = labels
        && l.len() != n
    {
        return Err(Error::invalid(format!(
            "labels hold {} entries, the map has {n} images",
            l.len()
        )));
    }
    if let Some(bad) = among.and_then(|a| a.iter().find(|&&id| id as usize >= n)) {
        return Err(Error::invalid(format!(
            "node {bad} is outside the map's 0..{n}"
        )));
    }
    features.check_finite("query")?;
    let empty = Localization {
        node: None,
        similarity: 0.0,
        inliers: 0,
        cluster: None,
        candidates: Vec::new(),
    };
    if n == 0 || features.is_empty() {
        return Ok(empty);
    }
    let want = if params.candidates == 0 {
        n
    } else {
        params.candidates.min(n)
    };
    let mut allowed: Option<Vec<bool>> = None;
    if let Some(a) = among {
        let mut mask = vec![false; n];
        for &id in a {
            if let Some(m) = mask.get_mut(id as usize) {
                *m = true;
            }
        }
        allowed = Some(mask);
    }
    let keep = |id: u64| -> bool {
        id < n as u64
            && exclude.is_none_or(|x| u64::from(x) != id)
            && allowed
                .as_ref()
                .is_none_or(|m| m.get(id as usize).copied().unwrap_or(false))
    };
    // Restricted to a subset: rank the whole index, so the subset's best are not cut off. An
    // excluded node is excluded by the index itself (`query_excluding`), so that indexes voting
    // with nearest descriptors are not swamped by its stored copy of the query.
    let k = if among.is_some() { n } else { want };
    let ranked = match exclude {
        Some(x) => map.index.query_excluding(features, k, u64::from(x))?,
        None => map.index.query(features, k)?,
    };
    let shortlist: Vec<(NodeId, f32)> = ranked
        .into_iter()
        .filter(|c| keep(c.image))
        .take(want)
        .map(|c| (c.image as NodeId, c.score))
        .collect();
    if shortlist.is_empty() {
        return Ok(empty);
    }

    let matching = map.config.match_params();
    let similarity = &*map.pipeline.similarity;
    let sigma = map.config.sigma_global;
    if similarity.needs_sigma_global() && sigma.is_none() {
        return Err(Error::invalid(format!(
            "the similarity {:?} needs the map's σ_global, which the map does not hold",
            similarity.name()
        )));
    }
    let query = ImageInput::with_camera(features, camera);
    let verified: Vec<Result<CandidateMatch>> = shortlist
        .par_iter()
        .map(|&(node, score)| {
            let (Some(f), Some(c)) = (map.features.get(node as usize), map.camera(node)) else {
                return Err(Error::invalid(format!("node {node} outside the map")));
            };
            let target = ImageInput::with_camera(f, c);
            let (record, s) = map.pipeline.score_pair(
                (n, &query),
                (node as usize, &target),
                &matching,
                sigma,
                pair_seed(params.seed, n, node as usize),
            )?;
            Ok(CandidateMatch {
                node,
                score,
                similarity: s,
                inliers: record.n_inliers() as u32,
                outcome: record.verification.as_ref().map(|v| v.outcome),
            })
        })
        .collect();
    let mut candidates = verified.into_iter().collect::<Result<Vec<_>>>()?;
    candidates.sort_by(|x, y| {
        y.similarity
            .total_cmp(&x.similarity)
            .then(x.node.cmp(&y.node))
    });
    let best = candidates.first().filter(|c| c.similarity > 0.0);
    let cluster = labels.and_then(|l| {
        let links: Vec<(usize, f64)> = candidates
            .iter()
            .filter(|c| c.similarity > 0.0)
            .map(|c| (c.node as usize, 1.0))
            .collect();
        assign_by_vote(l, &links)
    });
    Ok(Localization {
        node: best.map(|c| c.node),
        similarity: best.map_or(0.0, |c| c.similarity),
        inliers: best.map_or(0, |c| c.inliers),
        cluster,
        candidates,
    })
}
