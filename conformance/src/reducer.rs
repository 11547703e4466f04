//! Conformance suite for [`GraphReducer`]: the kept set dominates, is connected within every
//! connected component, is a valid ascending subset, is deterministic, is empty on the empty graph,
//! and on small graphs is at most `ratio(Δ)` times the exact minimum
//! ([`min_cds_size`]); the [`reducer_conformance!`](crate::reducer_conformance) macro turns the
//! properties into tests for a reducer over [`TestGraph`].

use std::panic::{AssertUnwindSafe, catch_unwind};

use petgraph::graph::NodeIndex;
use proptest::test_runner::TestCaseError;
use topomap_traits::GraphReducer;

use crate::graphs::{
    TestGraph, geometric, harmonic, is_connected_dominating, max_degree, min_cds_size, small_graph,
};

/// The approximation bound a reducer promises, as a function of the maximum degree Δ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SizeBound {
    /// `H(Δ) + 2` (Guha–Khuller's second algorithm).
    HarmonicPlus2,
    /// `2 H(Δ) + 2` (Guha–Khuller's first algorithm).
    TwiceHarmonicPlus2,
    /// Exactly the minimum (an exact reducer).
    Exact,
    /// No proven bound (the pruning paper's basic greedy): only validity is tested.
    None,
}

impl SizeBound {
    /// The largest allowed ratio for maximum degree `delta`, or `None` for no bound.
    pub fn ratio(&self, delta: usize) -> Option<f64> {
        match self {
            SizeBound::HarmonicPlus2 => Some(harmonic(delta) + 2.0),
            SizeBound::TwiceHarmonicPlus2 => Some(2.0 * harmonic(delta) + 2.0),
            SizeBound::Exact => Some(1.0),
            SizeBound::None => None,
        }
    }
}

fn reduce(
    r: &dyn for<'a> GraphReducer<&'a TestGraph>,
    g: &TestGraph,
) -> Result<Vec<usize>, TestCaseError> {
    match catch_unwind(AssertUnwindSafe(|| r.reduce(g))) {
        Ok(Ok(v)) => Ok(v.iter().map(|n: &NodeIndex| n.index()).collect()),
        Ok(Err(e)) => Err(TestCaseError::fail(format!(
            "{}: reduce failed on a valid graph ({} nodes, {} edges): {e}",
            r.name(),
            g.node_count(),
            g.edge_count()
        ))),
        Err(_) => Err(TestCaseError::fail(format!(
            "{}: reduce panicked",
            r.name()
        ))),
    }
}

/// On the small graph of `seed` (≤ `max_n` nodes): a valid connected dominating set in ascending
/// order without duplicates, deterministic, within the size bound of the exact minimum.
pub fn valid_and_bounded(
    r: &dyn for<'a> GraphReducer<&'a TestGraph>,
    bound: SizeBound,
    seed: u64,
    max_n: usize,
) -> Result<(), TestCaseError> {
    let g = small_graph(seed, max_n);
    let kept = reduce(r, &g)?;
    if kept.windows(2).any(|w| w[0] >= w[1]) {
        return Err(TestCaseError::fail(format!(
            "{}: kept nodes not strictly ascending: {kept:?}",
            r.name()
        )));
    }
    if !is_connected_dominating(&g, &kept) {
        return Err(TestCaseError::fail(format!(
            "{}: {kept:?} is not a connected dominating set of the seed-{seed} graph ({} nodes, {} edges)",
            r.name(),
            g.node_count(),
            g.edge_count()
        )));
    }
    if reduce(r, &g)? != kept {
        return Err(TestCaseError::fail(format!(
            "{}: two calls differ",
            r.name()
        )));
    }
    if let Some(ratio) = bound.ratio(max_degree(&g))
        && let Some(opt) = min_cds_size(&g)
        && kept.len() as f64 > ratio * opt as f64 + 1e-9
    {
        return Err(TestCaseError::fail(format!(
            "{}: {} kept, minimum {opt}, bound {ratio:.3}× ({bound:?}, seed {seed})",
            r.name(),
            kept.len()
        )));
    }
    Ok(())
}

/// The empty graph gives the empty set; a single node gives itself; unless `bound` is
/// [`SizeBound::Exact`] (exact reducers are for small graphs), a larger random geometric graph
/// (2000 nodes, mean degree ≈ 24) gives a valid set smaller than half the graph.
pub fn empty_single_and_large(
    r: &dyn for<'a> GraphReducer<&'a TestGraph>,
    bound: SizeBound,
) -> Result<(), TestCaseError> {
    if !reduce(r, &TestGraph::default())?.is_empty() {
        return Err(TestCaseError::fail(format!(
            "{}: non-empty set for the empty graph",
            r.name()
        )));
    }
    let mut one = TestGraph::default();
    one.add_node(());
    if reduce(r, &one)? != vec![0] {
        return Err(TestCaseError::fail(format!(
            "{}: a single node is not kept",
            r.name()
        )));
    }
    if bound == SizeBound::Exact {
        return Ok(());
    }
    let g = geometric(2000, (24.0 / (std::f64::consts::PI * 2000.0)).sqrt(), 17);
    let kept = reduce(r, &g)?;
    if !is_connected_dominating(&g, &kept) || kept.len() >= g.node_count() / 2 {
        return Err(TestCaseError::fail(format!(
            "{}: {} kept of {} on a geometric graph (valid: {})",
            r.name(),
            kept.len(),
            g.node_count(),
            is_connected_dominating(&g, &kept)
        )));
    }
    Ok(())
}

/// Turns the reducer properties into tests: `reducer_conformance!(name, expr, bound)` with
/// `expr: impl for<'a> GraphReducer<&'a TestGraph>` and a [`SizeBound`]; an optional fourth argument
/// is the largest small-graph size (default 12; the exact oracle is exponential).
#[macro_export]
macro_rules! reducer_conformance {
    ($name:ident, $reducer:expr, $bound:expr $(,)?) => {
        $crate::reducer_conformance!($name, $reducer, $bound, 12);
    };
    ($name:ident, $reducer:expr, $bound:expr, $max_n:expr $(,)?) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            #[test]
            fn empty_single_and_large()
            -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::reducer::empty_single_and_large(&$reducer, $bound)
            }

            $crate::proptest::proptest! {
                #![proptest_config($crate::config_with_default_cases(64))]

                #[test]
                fn valid_and_bounded(seed in 0u64..1_000_000) {
                    $crate::reducer::valid_and_bounded(&$reducer, $bound, seed, $max_n)?;
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use petgraph::visit::EdgeRef;
    use topomap_traits::Result;

    use super::*;

    /// Keeps every node: always a connected dominating set, but not a small one.
    struct All;
    impl<'a> GraphReducer<&'a TestGraph> for All {
        fn name(&self) -> &str {
            "all"
        }
        fn reduce(&self, g: &'a TestGraph) -> Result<Vec<NodeIndex>> {
            Ok(g.node_indices().collect())
        }
    }

    /// Keeps one endpoint of every edge: dominating, usually not connected.
    struct Endpoints;
    impl<'a> GraphReducer<&'a TestGraph> for Endpoints {
        fn name(&self) -> &str {
            "endpoints"
        }
        fn reduce(&self, g: &'a TestGraph) -> Result<Vec<NodeIndex>> {
            let mut v: Vec<NodeIndex> = g
                .edge_references()
                .map(|e| e.source().min(e.target()))
                .collect();
            v.extend(
                g.node_indices()
                    .filter(|&n| g.neighbors(n).next().is_none()),
            );
            v.sort();
            v.dedup();
            Ok(v)
        }
    }

    /// The internal nodes of a BFS spanning forest (one node for components of one or two nodes): a
    /// valid connected dominating set without a size guarantee.
    struct BfsInternal;
    impl<'a> GraphReducer<&'a TestGraph> for BfsInternal {
        fn name(&self) -> &str {
            "bfs-internal"
        }
        fn reduce(&self, g: &'a TestGraph) -> Result<Vec<NodeIndex>> {
            let adj = crate::graphs::adjacency(g);
            let n = adj.len();
            let mut parent = vec![usize::MAX; n];
            let mut seen = vec![false; n];
            let mut keep = vec![false; n];
            for s in 0..n {
                if seen[s] {
                    continue;
                }
                seen[s] = true;
                let mut queue = std::collections::VecDeque::from([s]);
                let mut members = vec![s];
                while let Some(u) = queue.pop_front() {
                    for &v in &adj[u] {
                        if !seen[v] {
                            seen[v] = true;
                            parent[v] = u;
                            queue.push_back(v);
                            members.push(v);
                        }
                    }
                }
                for &m in &members {
                    if parent[m] != usize::MAX {
                        keep[parent[m]] = true;
                    }
                }
                if members.len() <= 2 {
                    keep[s] = true;
                }
            }
            Ok((0..n).filter(|&i| keep[i]).map(NodeIndex::new).collect())
        }
    }

    crate::reducer_conformance!(bfs_internal_unbounded, BfsInternal, SizeBound::None);

    #[test]
    fn keeping_everything_is_valid_but_rejected_on_the_large_graph() {
        assert!((0..200u64).all(|s| valid_and_bounded(&All, SizeBound::None, s, 12).is_ok()));
        assert!(empty_single_and_large(&All, SizeBound::None).is_err());
    }

    #[test]
    fn suite_rejects_an_unbounded_reducer_under_a_bound() {
        assert!(
            (0..200u64).any(|s| valid_and_bounded(&All, SizeBound::HarmonicPlus2, s, 12).is_err())
        );
    }

    #[test]
    fn suite_rejects_a_disconnected_set() {
        assert!(
            (0..200u64).any(|s| valid_and_bounded(&Endpoints, SizeBound::None, s, 12).is_err())
        );
    }
}
