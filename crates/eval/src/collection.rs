//! One image collection with its ground truth through the default pipeline: the map is built
//! with a [`BuildConfig`] (the defaults unless a comparison asks otherwise), then every measure of
//! the fidelity table is taken against the truth.

use std::time::Instant;

use petgraph::graph::UnGraph;
use petgraph::unionfind::UnionFind;
use petgraph::visit::EdgeRef;
use topomap_graph::build::AppearanceGraph;
use topomap_graph::cluster::{NormalizedCut, adjusted_rand_index};
use topomap_map::build::{Extracted, build_batch};
use topomap_map::evaluate::{
    EvalParams, Evaluation, GROSS_HEADING_ERROR, Truth, TruthPose, evaluate,
};
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, Map, SqliteStore};
use topomap_traits::{ClusterCount, Clusterer, Outcome, RelativePose, Result, wrap_angle};

use crate::row::{Count, Row};

/// The true relative pose from image `i` to image `j` and their distance in metres.
pub type RelativeTruth<'a> = Box<dyn Fn(usize, usize) -> Option<(RelativePose, f64)> + Sync + 'a>;

/// Ground truth of a collection, one entry per image (in the order of the images).
pub struct CollectionTruth<'a> {
    /// Position, heading and room name of each image (`None`: unknown).
    pub poses: Vec<Option<TruthPose>>,
    /// Room index of each image (`None`: unknown).
    pub rooms: Vec<Option<u32>>,
    /// Pairs of different rooms that look alike (same posters).
    pub look_alike: Vec<(u32, u32)>,
    /// Number of surface patches images `i` and `j` share (`None`: no covisibility truth).
    pub covisible: Option<Box<dyn Fn(usize, usize) -> usize + Sync + 'a>>,
    /// The true relative pose from image `i` to image `j` and their distance in metres.
    pub relative: RelativeTruth<'a>,
}

impl CollectionTruth<'_> {
    /// Whether images `a` and `b` lie in two different rooms that look alike.
    pub fn look_alike(&self, a: usize, b: usize) -> bool {
        match (
            self.rooms.get(a).copied().flatten(),
            self.rooms.get(b).copied().flatten(),
        ) {
            (Some(ra), Some(rb)) => self
                .look_alike
                .iter()
                .any(|&(p, q)| (p, q) == (ra, rb) || (q, p) == (ra, rb)),
            _ => false,
        }
    }
}

/// Patches two images must share to count as seeing the same place in the near-pair recall.
pub const NEAR_PAIR_MIN_PATCHES: usize = 10;
/// Distance (metres) below which two images of one room are a near pair.
pub const NEAR_PAIR_DISTANCE: f64 = 1.5;
/// Smallest baseline (metres) at which a pose is expected (pose failures are counted above it).
pub const MIN_POSE_BASELINE: f64 = 0.2;
/// A pose is wrong when its rotation is off by more than this (radians, 5°).
pub const POSE_ROTATION_TOLERANCE: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// A pose is wrong when its translation direction is off by more than this (radians, 10°).
pub const POSE_DIRECTION_TOLERANCE: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// Whether an estimated pose misses the truth by more than the tolerances.
pub fn pose_is_wrong(estimate: &RelativePose, truth: &RelativePose) -> bool {
    !(estimate.rotation_error(truth) <= POSE_ROTATION_TOLERANCE
        && estimate.translation_error(truth) <= POSE_DIRECTION_TOLERANCE)
}

/// The map of a collection and what was measured on it.
pub struct CollectionRun {
    /// The table row (name, camera and the set's own columns are for the caller to fill).
    pub row: Row,
    /// The appearance graph of the build.
    pub graph: AppearanceGraph,
}

/// Builds the map of `images` with `config` and measures it against `truth`.
///
/// Errors: those of the build, the clustering and the evaluations.
pub fn run_collection(
    images: Vec<Extracted>,
    config: &BuildConfig,
    truth: &CollectionTruth<'_>,
) -> Result<CollectionRun> {
    let names: Vec<String> = images.iter().map(|e| e.name.clone()).collect();
    let n = images.len();
    let quiet = Progress::new(true);
    let mut store = SqliteStore::in_memory()?;
    let t = Instant::now();
    let (summary, graph) = build_batch(&mut store, images, config, &quiet)?;
    let build_seconds = t.elapsed().as_secs_f64();
    let g = &graph.graph;
    eprintln!(
        "loop constraints: {} posed links judged, {} reversed, {} withdrawn",
        graph.loops.checked,
        graph.loops.reversed.len(),
        graph.loops.withdrawn.len()
    );

    let mut row = Row {
        images: n,
        edges: g.edge_count(),
        build_seconds,
        pairs_verified: summary.pairs_verified,
        ..Row::default()
    };

    // Links against covisibility and rooms.
    let edges: Vec<(usize, usize)> = g
        .edge_references()
        .map(|e| {
            let (a, b) = (e.source().index(), e.target().index());
            (a.min(b), a.max(b))
        })
        .collect();
    if let Some(covis) = &truth.covisible {
        row.false_links = Some(edges.iter().filter(|&&(a, b)| covis(a, b) == 0).count());
        // The significance of false and true links, to choose the acceptance on.
        let nfa_of = |a: usize, b: usize| {
            graph
                .record(a, b)
                .and_then(|r| r.verification.as_ref())
                .and_then(|v| v.log10_nfa.map(|x| (x, v.n_inliers())))
        };
        let mut bad: Vec<(f64, usize)> = Vec::new();
        let mut good: Vec<(f64, usize)> = Vec::new();
        for &(a, b) in &edges {
            if let Some(x) = nfa_of(a, b) {
                if covis(a, b) == 0 {
                    bad.push(x)
                } else {
                    good.push(x)
                }
            }
        }
        eprintln!(
            "significance (log10 NFA, inliers): false links {}; true links {}",
            crate::unrelated::quantiles(&mut bad),
            crate::unrelated::quantiles(&mut good)
        );
    }
    if !truth.look_alike.is_empty() {
        row.look_alike_links = Some(
            edges
                .iter()
                .filter(|&&(a, b)| truth.look_alike(a, b))
                .count(),
        );
    }

    // Near pairs: one room, under 1.5 m apart, seeing the same surfaces.
    let linked: std::collections::HashSet<(usize, usize)> = edges.iter().copied().collect();
    let mut near = Count::default();
    for a in 0..n {
        for b in a + 1..n {
            let same_room = truth.rooms[a].is_some() && truth.rooms[a] == truth.rooms[b];
            let close = (truth.relative)(a, b).is_some_and(|(_, d)| d < NEAR_PAIR_DISTANCE);
            let seen = truth
                .covisible
                .as_ref()
                .is_none_or(|c| c(a, b) >= NEAR_PAIR_MIN_PATCHES);
            if same_room && close && seen {
                near.total += 1;
                if linked.contains(&(a, b)) {
                    near.hits += 1;
                }
            }
        }
    }
    row.near_pairs = Some(near);
    row.components = Some(components(n, &edges));

    // Poses and headings of the edges.
    let links = g.edge_references().map(|e| {
        let w = e.weight();
        let pose = w.pose().filter(|_| w.outcome == Some(Outcome::Verified));
        let (a, b) = (e.source().index(), e.target().index());
        // A pair edge's pose is from the lower index to the higher.
        (a.min(b), a.max(b), pose)
    });
    let pm = pose_measures(links, &truth.relative);
    row.posed_edges = pm.posed;
    row.heading_gross = Some(pm.heading_gross);
    row.heading_median = pm.heading_median;
    row.edge_pose_failures = Some(pm.failures);

    // Clusters against rooms, leave-one-out.
    let sim: UnGraph<u32, f64> = graph.similarity_graph();
    let clustering = NormalizedCut::recursive().cluster(&sim, ClusterCount::Auto, config.seed)?;
    if truth.rooms.iter().all(Option::is_some) && n > 1 {
        let rooms: Vec<u32> = truth.rooms.iter().map(|r| r.unwrap_or(0)).collect();
        row.ari = Some(adjusted_rand_index(&clustering.labels, &rooms)?);
        row.clusters = Some(clustering.k);
    }
    let map = Map::load(&store)?;
    let eval_truth = Truth {
        images: names
            .iter()
            .zip(&truth.poses)
            .filter_map(|(name, p)| p.clone().map(|p| (name.clone(), p)))
            .collect(),
    };
    let ev = evaluate_map(&map, Some(&clustering.labels), &eval_truth, config.seed)?;
    row.loo_localization = Some(Count {
        hits: ev.loo_cds.localized,
        total: ev.loo_cds.total,
    });
    row.loo_cluster = ev.loo_cluster.map(|c| Count {
        hits: c.correct,
        total: c.total,
    });
    Ok(CollectionRun { row, graph })
}

/// The leave-one-out evaluations of `map` against `truth` (quietly), localization seeded by
/// `seed`.
///
/// Errors: those of [`evaluate`].
pub fn evaluate_map(
    map: &Map,
    labels: Option<&[u32]>,
    truth: &Truth,
    seed: u64,
) -> Result<Evaluation> {
    evaluate(
        map,
        labels,
        Some(truth),
        &EvalParams {
            localize: topomap_map::localize::LocalizeParams {
                seed,
                ..Default::default()
            },
            ..EvalParams::default()
        },
        &Progress::new(true),
    )
}

/// What the poses of a map's links are worth against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseMeasures {
    /// Links with a pose.
    pub posed: usize,
    /// Posed links whose heading is off by more than
    /// [`GROSS_HEADING_ERROR`](topomap_map::evaluate::GROSS_HEADING_ERROR).
    pub heading_gross: usize,
    /// Median heading error of the posed links, radians.
    pub heading_median: Option<f64>,
    /// Links with a true baseline of at least [`MIN_POSE_BASELINE`] without a pose or with a
    /// wrong one ([`pose_is_wrong`]).
    pub failures: Count,
}

/// Measures `links` (image `a`, image `b`, the link's pose from `a`'s camera to `b`'s when it
/// has a usable one) against the truth. Links without truth are left out.
pub fn pose_measures(
    links: impl Iterator<Item = (usize, usize, Option<RelativePose>)>,
    relative: &RelativeTruth<'_>,
) -> PoseMeasures {
    let mut heading_errors = Vec::new();
    let mut failures = Count::default();
    for (a, b, pose) in links {
        let Some((truth_pose, distance)) = relative(a, b) else {
            continue;
        };
        if let Some(p) = pose {
            heading_errors.push(wrap_angle(p.ground_heading() - truth_pose.ground_heading()).abs());
        }
        if distance >= MIN_POSE_BASELINE {
            failures.total += 1;
            if pose.is_none_or(|p| pose_is_wrong(&p, &truth_pose)) {
                failures.hits += 1;
            }
        }
    }
    PoseMeasures {
        posed: heading_errors.len(),
        heading_gross: heading_errors
            .iter()
            .filter(|&&e| e > GROSS_HEADING_ERROR)
            .count(),
        heading_median: topomap_robust::sigma::median_in_place(&mut heading_errors),
        failures,
    }
}

/// Number of connected components of the graph on `n` nodes with `edges`.
pub fn components(n: usize, edges: &[(usize, usize)]) -> usize {
    let mut uf = UnionFind::<usize>::new(n);
    for &(a, b) in edges {
        uf.union(a, b);
    }
    let mut roots: Vec<usize> = (0..n).map(|i| uf.find(i)).collect();
    roots.sort_unstable();
    roots.dedup();
    roots.len()
}
