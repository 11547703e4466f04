//! Registry names of the graph algorithms the commands run (reducers, clusterers, planners):
//! `topomap_graph::registry`, with the graph type the commands build.

pub use topomap_graph::registry::{
    CLUSTERER_NAMES, PLANNER_NAMES, REDUCER_NAMES, clusterer_by_name, planner_by_name,
    reducer_by_name,
};

/// The similarity graph every command reads: node `i` is image `i`, edge weight `S > 0`.
pub type SimGraph = topomap_graph::registry::SimilarityGraph;
