//! Similarity measures and the graph traits: reducers, clusterers, planners.
//!
//! The graph algorithms themselves are free functions over petgraph's visit traits (in
//! `topomap-graph`); these traits are thin object-safe wrappers, generic over the graph reference type
//! `G` so that `Box<dyn GraphReducer<&MyGraph>>` works for any petgraph graph.

use petgraph::visit::GraphBase;

use crate::{Result, Verification};

/// Everything known about one image pair when its similarity is computed.
#[derive(Debug, Clone, Copy)]
pub struct PairEvidence<'a> {
    /// Number of features in image A.
    pub features_a: usize,
    /// Number of features in image B.
    pub features_b: usize,
    /// Number of tentative (ratio-test) matches.
    pub tentative: usize,
    /// The geometric verification, if one ran.
    pub verification: Option<&'a Verification>,
    /// The dataset-wide robust residual scale σ_global in pixels, when the measure needs it.
    pub sigma_global: Option<f64>,
}

/// A similarity measure between two images: `S ≥ 0`, and an edge exists when `S > 0`.
///
/// Contract (`topomap-conformance::similarity`): finite and non-negative; symmetric in A and B when the
/// evidence is; zero without verification for geometric measures; monotone in the inlier count for
/// fixed feature counts; [`may_link`](Similarity::may_link) is conservative.
pub trait Similarity: Send + Sync + std::fmt::Debug {
    /// Registry name (`"binary"`, `"inlier-ratio"`, `"inlier-count"`, `"appearance"`).
    fn name(&self) -> &str;
    /// Whether the measure needs [`PairEvidence::sigma_global`].
    fn needs_sigma_global(&self) -> bool {
        false
    }
    /// Whether the measure reads [`Verification::log10_nfa_off_plane`](crate::Verification::log10_nfa_off_plane),
    /// the result of the verifier's structure test. Builders run that test (a few hundred
    /// homography draws per verified pair) only for measures that say so. Default: `false`.
    fn needs_structure(&self) -> bool {
        false
    }
    /// The similarity; 0 means no edge.
    fn similarity(&self, evidence: &PairEvidence<'_>) -> Result<f64>;
    /// Whether some verification of a pair with these counts (`evidence.verification` is ignored)
    /// could give `S > 0`. Graph builders skip the (costly) verification of pairs for which this is
    /// `false`. It must never be `false` when a verification with at most `tentative` inliers could
    /// give `S > 0`. Default: `true` (always verify).
    fn may_link(&self, evidence: &PairEvidence<'_>) -> bool {
        let _ = evidence;
        true
    }
    /// The fewest verified inliers with which a pair with these counts (`evidence.verification`
    /// is ignored) can have `S > 0`; builders pass it to
    /// [`Verifier::verify_at_least`](crate::Verifier::verify_at_least). It must never exceed the
    /// inlier count of a verification that gives `S > 0`. Default: 0 (no bound).
    fn min_inliers(&self, evidence: &PairEvidence<'_>) -> usize {
        let _ = evidence;
        0
    }
}

/// Chooses a subset of nodes that keeps the graph's coverage (e.g. a connected dominating set).
///
/// Contract (`topomap-conformance::reducer`, oracle: exact minimum CDS on small graphs): the kept set
/// dominates every node; it induces a connected subgraph in every connected component; deterministic;
/// the empty graph gives the empty set.
pub trait GraphReducer<G: GraphBase>: Send + Sync {
    /// Name of the reducer.
    fn name(&self) -> &str;
    /// The kept nodes, in ascending node order.
    fn reduce(&self, graph: G) -> Result<Vec<G::NodeId>>;
}

/// How many clusters to make.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClusterCount {
    /// Exactly this many (at most the number of nodes).
    Fixed(usize),
    /// Chosen by the clusterer (eigengap or Ncut threshold; the clusterer documents which).
    Auto,
}

/// A partition of the nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    /// Label of each node, indexed by petgraph's `NodeIndexable::to_index`; labels are `0..k`.
    pub labels: Vec<u32>,
    /// Number of clusters.
    pub k: usize,
    /// Normalized-cut value of the partition (sum over clusters of cut / assoc).
    pub ncut: f64,
}

/// Groups nodes into places.
///
/// Contract (`topomap-conformance::clusterer`): labels are `0..k` and every label is used; a graph
/// made of `k` disconnected cliques is split into exactly those cliques; deterministic under the seed.
pub trait Clusterer<G: GraphBase>: Send + Sync {
    /// Name of the clusterer.
    fn name(&self) -> &str;
    /// Partitions `graph`; random choices are drawn from `seed`.
    fn cluster(&self, graph: G, count: ClusterCount, seed: u64) -> Result<Clustering>;
}

/// A route through the graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Route<N> {
    /// Nodes from start to goal, both included.
    pub nodes: Vec<N>,
    /// Total cost under the planner's edge cost.
    pub cost: f64,
}

/// Plans routes between nodes.
///
/// Contract (`topomap-conformance::planner`, oracle: petgraph's Dijkstra / BFS): the route starts at
/// `start`, ends at `goal`, follows edges, and has minimal cost; `None` when the goal is unreachable.
pub trait Planner<G: GraphBase>: Send + Sync {
    /// Name of the planner.
    fn name(&self) -> &str;
    /// A cheapest route, or `None` when `goal` is unreachable.
    fn plan(&self, graph: G, start: G::NodeId, goal: G::NodeId)
    -> Result<Option<Route<G::NodeId>>>;
    /// Cost to go from every node to `goal` (infinite where unreachable), indexed by
    /// `NodeIndexable::to_index`.
    fn cost_to_go(&self, graph: G, goal: G::NodeId) -> Result<Vec<f64>>;
}
