//! A map loaded for queries: images, features, cameras, edges, config, pipeline and image index.
#![allow(unused_variables)]

use std::sync::Arc;

use petgraph::graph::UnGraph;
use topomap_geometry::camera::AnyCamera;
use topomap_traits::{FeatureSet, ImageIndex, Result};

use crate::config::{BuildConfig, Pipeline};
use crate::store::{EdgeRecord, ImageRecord, MapStore, NodeId};
use crate::todo_err;

/// A map in memory. Node `i` of its graphs is image `i`.
#[derive(Clone)]
pub struct Map {
    /// Images by id.
    pub images: Vec<ImageRecord>,
    /// Features by id.
    pub features: Vec<FeatureSet>,
    /// Camera of each image (its spec at its size).
    pub cameras: Vec<AnyCamera>,
    /// Edges, sorted by `(a, b)`.
    pub edges: Vec<EdgeRecord>,
    /// The config the map was built with.
    pub config: BuildConfig,
    /// The components the config names.
    pub pipeline: Pipeline,
    /// The image index holding every image under its id.
    pub index: Arc<dyn ImageIndex>,
}

impl std::fmt::Debug for Map {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Map")
            .field("images", &self.images.len())
            .field("edges", &self.edges.len())
            .field("config", &self.config)
            .finish()
    }
}

impl Map {
    /// Loads everything from `store` (the index from its blob, or rebuilt from the features).
    ///
    /// Errors: a store without a build config or with undecodable data (`CorruptData`), store
    /// errors.
    pub fn load(store: &dyn MapStore) -> Result<Map> {
        Err(todo_err("Map::load"))
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.images.len()
    }

    /// `true` without images.
    pub fn is_empty(&self) -> bool {
        self.images.is_empty()
    }

    /// The id of the image called `name`.
    pub fn node(&self, name: &str) -> Option<NodeId> {
        self.images.iter().find(|i| i.name == name).map(|i| i.id)
    }

    /// The name of image `id` (`""` when out of range).
    pub fn name(&self, id: NodeId) -> &str {
        self.images.get(id as usize).map_or("", |i| i.name.as_str())
    }

    /// The graph of all edges with `S > 0`, weight `S` (what reducers, clusterers and planners
    /// read).
    pub fn similarity_graph(&self) -> UnGraph<u32, f64> {
        UnGraph::new_undirected()
    }

    /// The graph of the edges a robot can steer along: verified, with a relative pose.
    pub fn posed_similarity_graph(&self) -> UnGraph<u32, f64> {
        UnGraph::new_undirected()
    }
}
