//! # topomap-graph
//!
//! Graph algorithms of the seed papers as free functions over petgraph's visit traits, with thin
//! wrappers implementing the traits of `topomap-traits`: the appearance graph ([`build`]), reducers
//! ([`cds`]: connected dominating sets), clusterers ([`cluster`]: normalized cut), planners
//! ([`plan`]: Dijkstra cost-to-go on `1/S`, BFS; [`hier`]: hierarchical) and similarity measures
//! ([`similarity`]).
#![deny(missing_docs)]

pub mod build;
pub mod cds;
pub mod cluster;
pub mod hier;
pub mod loops;
pub mod plan;
pub mod registry;
pub mod similarity;
