//! Reducers, clusterers and planners by registry name, over the similarity graph
//! `UnGraph<u32, f64>` (node weight = image index, edge weight = similarity `S > 0`) — what the
//! map store and the command line hand around.
//!
//! | kind | names |
//! |---|---|
//! | reducers ([`reducer_by_name`]) | [`REDUCER_NAMES`]: `greedy`, `greedy-pruned`, `gk-pairs`, `gk-second`, `greedy-weighted`, `exact` |
//! | clusterers ([`clusterer_by_name`]) | [`CLUSTERER_NAMES`]: `ncut-recursive`, `ncut-kway` |
//! | planners ([`planner_by_name`]) | [`PLANNER_NAMES`]: `dijkstra` (cost `1/S`), `bfs` (hops), `hierarchical` (cost `1/S`) |
//!
//! Every component is built with its default parameters, and reports the registry name it was
//! made from ([`GraphReducer::name`] and friends).
//!
//! ```
//! use petgraph::graph::UnGraph;
//! use topomap_graph::registry::{planner_by_name, reducer_by_name};
//!
//! // A path 0 – 1 – 2 – 3.
//! let g = UnGraph::<u32, f64>::from_edges([(0, 1, 1.0), (1, 2, 1.0), (2, 3, 0.5)]);
//! let cds = reducer_by_name("greedy-pruned").unwrap();
//! assert_eq!(cds.name(), "greedy-pruned");
//! let kept: Vec<usize> = cds.reduce(&g).unwrap().iter().map(|n| n.index()).collect();
//! assert_eq!(kept, vec![1, 2]);
//! let route = planner_by_name("dijkstra").unwrap().plan(&g, 0.into(), 3.into()).unwrap().unwrap();
//! assert_eq!(route.cost, 4.0); // 1/1 + 1/1 + 1/0.5
//! assert!(reducer_by_name("nope").err().unwrap().to_string().contains("greedy-pruned"));
//! ```

use petgraph::graph::UnGraph;
use topomap_traits::{Clusterer, Error, ErrorKind, GraphReducer, Planner, Result};

use crate::cds::{
    ExactCds, GreedyCds, GreedyPruned, GreedyWeighted, GuhaKhullerPairs, GuhaKhullerSecond,
};
use crate::cluster::NormalizedCut;
use crate::hier::{HierParams, Hierarchical};
use crate::plan::{Bfs, Dijkstra};

/// The similarity graph the registry's components read.
pub type SimilarityGraph = UnGraph<u32, f64>;

/// A reducer over [`SimilarityGraph`] references.
pub type DynReducer = Box<dyn for<'a> GraphReducer<&'a SimilarityGraph>>;
/// A clusterer over [`SimilarityGraph`] references.
pub type DynClusterer = Box<dyn for<'a> Clusterer<&'a SimilarityGraph>>;
/// A planner over [`SimilarityGraph`] references.
pub type DynPlanner = Box<dyn for<'a> Planner<&'a SimilarityGraph>>;

/// Registry names of the reducers, in the order of [`reducer_by_name`].
pub const REDUCER_NAMES: [&str; 6] = [
    "greedy",
    "greedy-pruned",
    "gk-pairs",
    "gk-second",
    "greedy-weighted",
    "exact",
];

/// Registry names of the clusterers.
pub const CLUSTERER_NAMES: [&str; 2] = ["ncut-recursive", "ncut-kway"];

/// Registry names of the planners.
pub const PLANNER_NAMES: [&str; 3] = ["dijkstra", "bfs", "hierarchical"];

/// The error of an unknown registry name (`InvalidParameter`: a bad name is a bad parameter, as
/// for the verifiers), listing the known ones.
pub(crate) fn unknown_name(kind: &str, name: &str, known: &[&str]) -> Error {
    Error::new(
        ErrorKind::InvalidParameter,
        format!("unknown {kind} {name:?}; known: {known:?}"),
    )
}

/// The reducer called `name` with its default parameters: `greedy` ([`GreedyCds`], no
/// redundancy removal), `greedy-pruned` ([`GreedyPruned`]), `gk-pairs` ([`GuhaKhullerPairs`]),
/// `gk-second` ([`GuhaKhullerSecond`]), `greedy-weighted` ([`GreedyWeighted`]), `exact`
/// ([`ExactCds`], components of at most 30 nodes).
///
/// Errors: [`ErrorKind::InvalidParameter`] for an unknown name (the message lists [`REDUCER_NAMES`]).
pub fn reducer_by_name(name: &str) -> Result<DynReducer> {
    Ok(match name {
        "greedy" => Box::new(GreedyCds::default()),
        "greedy-pruned" => Box::new(GreedyPruned::default()),
        "gk-pairs" => Box::new(GuhaKhullerPairs::default()),
        "gk-second" => Box::new(GuhaKhullerSecond::default()),
        "greedy-weighted" => Box::new(GreedyWeighted::default()),
        "exact" => Box::new(ExactCds::default()),
        _ => return Err(unknown_name("reducer", name, &REDUCER_NAMES)),
    })
}

/// The clusterer called `name`: `ncut-recursive` ([`NormalizedCut::recursive`]) or `ncut-kway`
/// ([`NormalizedCut::kway`]), default parameters.
///
/// Errors: [`ErrorKind::InvalidParameter`] for an unknown name (the message lists [`CLUSTERER_NAMES`]).
pub fn clusterer_by_name(name: &str) -> Result<DynClusterer> {
    Ok(match name {
        "ncut-recursive" => Box::new(NormalizedCut::recursive()),
        "ncut-kway" => Box::new(NormalizedCut::kway()),
        _ => return Err(unknown_name("clusterer", name, &CLUSTERER_NAMES)),
    })
}

/// The planner called `name`: `dijkstra` ([`Dijkstra::new`], the navigation paper's cost `1/S`),
/// `bfs` ([`Bfs`], the image-collections paper's hop count) or `hierarchical`
/// ([`Hierarchical::new`] with [`HierParams::default`], cost `1/S`).
///
/// Errors: [`ErrorKind::InvalidParameter`] for an unknown name (the message lists [`PLANNER_NAMES`]).
pub fn planner_by_name(name: &str) -> Result<DynPlanner> {
    Ok(match name {
        "dijkstra" => Box::new(Dijkstra::new()),
        "bfs" => Box::new(Bfs),
        "hierarchical" => Box::new(Hierarchical::new(HierParams::default())),
        _ => return Err(unknown_name("planner", name, &PLANNER_NAMES)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use topomap_traits::{ClusterCount, HasErrorKind};

    fn ladder() -> SimilarityGraph {
        // Two triangles joined by a bridge 2 – 3.
        UnGraph::from_edges([
            (0, 1, 1.0),
            (1, 2, 1.0),
            (0, 2, 1.0),
            (2, 3, 0.1),
            (3, 4, 1.0),
            (4, 5, 1.0),
            (3, 5, 1.0),
        ])
    }

    #[test]
    fn every_reducer_reports_its_registry_name_and_dominates() {
        let g = ladder();
        for name in REDUCER_NAMES {
            let r = reducer_by_name(name).unwrap();
            assert_eq!(r.name(), name);
            let kept: Vec<usize> = r.reduce(&g).unwrap().iter().map(|n| n.index()).collect();
            for v in 0..g.node_count() {
                let dominated = kept.contains(&v)
                    || g.neighbors(petgraph::graph::NodeIndex::new(v))
                        .any(|u| kept.contains(&u.index()));
                assert!(dominated, "{name}: node {v} not dominated by {kept:?}");
            }
        }
    }

    #[test]
    fn every_clusterer_reports_its_registry_name_and_splits_the_bridge() {
        let g = ladder();
        for name in CLUSTERER_NAMES {
            let c = clusterer_by_name(name).unwrap();
            assert_eq!(c.name(), name);
            let cl = c.cluster(&g, ClusterCount::Fixed(2), 0).unwrap();
            assert_eq!(cl.k, 2);
            assert_eq!(cl.labels[0], cl.labels[2]);
            assert_eq!(cl.labels[3], cl.labels[5]);
            assert_ne!(cl.labels[0], cl.labels[5]);
        }
    }

    #[test]
    fn every_planner_reports_its_registry_name_and_reaches_the_goal() {
        let g = ladder();
        for name in PLANNER_NAMES {
            let p = planner_by_name(name).unwrap();
            assert_eq!(p.name(), name);
            let r = p.plan(&g, 0.into(), 5.into()).unwrap().unwrap();
            assert_eq!(r.nodes.first().map(|n| n.index()), Some(0));
            assert_eq!(r.nodes.last().map(|n| n.index()), Some(5));
        }
    }

    #[test]
    fn unknown_names_are_invalid_and_list_the_known_ones() {
        let e = reducer_by_name("greedy2").err().unwrap();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        assert!(e.to_string().contains("gk-second"));
        let e = clusterer_by_name("kmeans").err().unwrap();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        assert!(e.to_string().contains("ncut-kway"));
        let e = planner_by_name("astar").err().unwrap();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        assert!(e.to_string().contains("hierarchical"));
    }
}
