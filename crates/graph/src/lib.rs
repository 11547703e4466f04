//! # topomap-graph
//!
//! Graph algorithms of the seed papers as free functions over petgraph's visit traits, with thin
//! wrappers implementing the traits of `topomap-traits`: reducers ([`cds`]: connected dominating
//! sets), planners ([`plan`]: Dijkstra cost-to-go on `1/S`, BFS) and similarity measures
//! ([`similarity`]).
#![deny(missing_docs)]

pub mod cds;
pub mod plan;
pub mod similarity;
