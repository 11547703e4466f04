//! The shared conformance suites (`topomap-conformance`) for the planners and reducers.

use topomap_graph::plan::{Bfs, Dijkstra};

fn inverse(s: f64) -> f64 {
    1.0 / s
}

fn unit(_: f64) -> f64 {
    1.0
}

topomap_conformance::planner_conformance!(dijkstra, Dijkstra::new(), inverse);
topomap_conformance::planner_conformance!(bfs, Bfs, unit);
