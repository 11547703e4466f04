//! A map loaded for queries: images, features, cameras, edges, config, pipeline and image index.

use std::sync::Arc;

use petgraph::graph::{NodeIndex, UnGraph};
use topomap_geometry::camera::AnyCamera;
use topomap_graph::build::ImageInput;
use topomap_traits::{CameraModel, Error, ErrorKind, FeatureSet, ImageIndex, Outcome, Result};

use crate::config::{BuildConfig, CONFIG_KEY, Pipeline};
use crate::index::load_index;
use crate::store::{EdgeRecord, ImageRecord, MapStore, NodeId};

/// The name under which `topomap reduce` (and [`Map`] users that store a reduction) keep the
/// latest connected dominating set, beside the reducer's own name; `localize --reduced` and the
/// SVG export read it.
pub const CDS_KEY: &str = "cds";

/// The name of the stored place labeling (`topomap cluster`); `localize`, `evaluate` and the
/// export read it.
pub const CLUSTERS_KEY: &str = "clusters";

/// Stores a reduction (the node ids a reducer kept) as the map's current one: under the
/// reducer's name and under [`CDS_KEY`], as `topomap reduce` does.
///
/// Errors: the store's.
pub fn store_reduction(store: &mut dyn MapStore, reducer: &str, kept: &[NodeId]) -> Result<()> {
    store.set_reduction(reducer, kept)?;
    store.set_reduction(CDS_KEY, kept)
}

/// Stores one cluster label per node (`labels[i]` is node `i`'s) as the map's places,
/// [`CLUSTERS_KEY`], as `topomap cluster` does.
///
/// Errors: the store's.
pub fn store_clusters(store: &mut dyn MapStore, labels: &[u32]) -> Result<()> {
    let places: Vec<(NodeId, u32)> = labels
        .iter()
        .enumerate()
        .map(|(i, &l)| (i as NodeId, l))
        .collect();
    store.set_places(CLUSTERS_KEY, &places)
}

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
    /// Errors: a store without a build config (`Busy` while a writer is building it,
    /// `CorruptData` otherwise) or with undecodable data (`CorruptData`), store errors.
    ///
    /// Complexity: decoding every feature set and refilling the index (one quantization per
    /// stored descriptor).
    pub fn load(store: &dyn MapStore) -> Result<Map> {
        let corrupt = |m: String| Error::new(ErrorKind::CorruptData, m);
        let text = match store.meta(CONFIG_KEY)? {
            Some(text) => text,
            None => {
                return Err(match store.writer() {
                    Some(w) => Error::new(
                        ErrorKind::Busy,
                        format!(
                            "the map is being built ({w}) and holds no build config yet; try \
                             again when the build has finished"
                        ),
                    ),
                    None => corrupt(
                        "the map has no build config (a build that was stopped before it \
                         finished?)"
                            .into(),
                    ),
                });
            }
        };
        let config = BuildConfig::from_json(&text)?;
        let pipeline = Pipeline::new(&config).map_err(|e| {
            corrupt(format!(
                "the map's build config is invalid: {}",
                e.message()
            ))
        })?;
        let images = store.images()?;
        if let Some((i, im)) = images
            .iter()
            .enumerate()
            .find(|(i, im)| im.id as usize != *i)
        {
            return Err(corrupt(format!(
                "image ids are not dense: position {i} holds id {}",
                im.id
            )));
        }
        let ids: Vec<NodeId> = images.iter().map(|im| im.id).collect();
        let features = store.features_of(&ids)?;
        let cameras = cameras_of(&images)?;
        let edges = store.edges()?;
        let n = images.len() as u32;
        if let Some(e) = edges.iter().find(|e| e.a >= e.b || e.b >= n) {
            return Err(corrupt(format!(
                "edge ({}, {}) is not a pair a < b of images in 0..{n}",
                e.a, e.b
            )));
        }
        let index = load_index(&config, &features, store)?;
        Ok(Map {
            images,
            features,
            cameras,
            edges,
            config,
            pipeline,
            index,
        })
    }

    /// The camera of image `id`, if it exists.
    pub fn camera(&self, id: NodeId) -> Option<&dyn CameraModel> {
        self.cameras.get(id as usize).map(AnyCamera::as_dyn)
    }

    /// The images as inputs of [`topomap_graph::build`] (features with their cameras), by id.
    pub fn image_inputs(&self) -> Vec<ImageInput<'_>> {
        self.features
            .iter()
            .zip(&self.cameras)
            .map(|(f, c)| ImageInput::with_camera(f, c.as_dyn()))
            .collect()
    }

    /// The nodes linked to `id` by an edge with `S > 0`, with their similarities, by id.
    pub fn neighbours(&self, id: NodeId) -> Vec<(NodeId, f64)> {
        let mut out: Vec<(NodeId, f64)> = self
            .edges
            .iter()
            .filter(|e| e.similarity > 0.0 && (e.a == id || e.b == id))
            .map(|e| (if e.a == id { e.b } else { e.a }, e.similarity))
            .collect();
        out.sort_by_key(|p| p.0);
        out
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
        self.graph_of(|e| e.similarity > 0.0)
    }

    /// The graph of the edges a robot can steer along: verified, with a relative pose.
    pub fn posed_similarity_graph(&self) -> UnGraph<u32, f64> {
        self.graph_of(|e| {
            e.similarity > 0.0 && e.outcome == Some(Outcome::Verified) && e.pose.is_some()
        })
    }

    fn graph_of(&self, keep: impl Fn(&EdgeRecord) -> bool) -> UnGraph<u32, f64> {
        graph_of(self.images.len(), &self.edges, keep)
    }
}

/// The similarity graph of `n` images and their stored `edges` without loading a [`Map`]: node
/// `i` is image `i` (every image present), an edge for every edge with a finite `S > 0`, weight
/// `S` — the same graph as [`Map::similarity_graph`]. Edges naming an image `≥ n` are skipped.
pub fn similarity_graph_of(n: usize, edges: &[EdgeRecord]) -> UnGraph<u32, f64> {
    graph_of(n, edges, |e| e.similarity > 0.0)
}

fn graph_of(
    n: usize,
    edges: &[EdgeRecord],
    keep: impl Fn(&EdgeRecord) -> bool,
) -> UnGraph<u32, f64> {
    let mut g = UnGraph::with_capacity(n, edges.len());
    for i in 0..n {
        g.add_node(i as u32);
    }
    for e in edges.iter().filter(|e| keep(e) && e.similarity.is_finite()) {
        if (e.a as usize) < n && (e.b as usize) < n && e.a != e.b {
            g.add_edge(
                NodeIndex::new(e.a as usize),
                NodeIndex::new(e.b as usize),
                e.similarity,
            );
        }
    }
    g
}

/// The camera of every image: its spec at its size (specs parsed once per distinct text).
///
/// Errors: a spec that does not parse or does not fit the image size (`CorruptData`, naming the
/// image).
pub fn cameras_of(images: &[ImageRecord]) -> Result<Vec<AnyCamera>> {
    let mut out: Vec<AnyCamera> = Vec::with_capacity(images.len());
    let mut last: Option<(String, u32, u32, AnyCamera)> = None;
    for im in images {
        if let Some((spec, w, h, cam)) = &last
            && *spec == im.camera
            && (*w, *h) == (im.width, im.height)
        {
            out.push(cam.clone());
            continue;
        }
        let cam = camera_for(&im.camera, im.width, im.height).map_err(|e| {
            Error::new(
                ErrorKind::CorruptData,
                format!("image {:?}: {}", im.name, e.message()),
            )
        })?;
        last = Some((im.camera.clone(), im.width, im.height, cam.clone()));
        out.push(cam);
    }
    Ok(out)
}

/// The camera of spec text `spec` for an image of `width × height` pixels.
///
/// Errors: `InvalidParameter` for a spec that does not parse or a size it does not accept.
pub fn camera_for(spec: &str, width: u32, height: u32) -> Result<AnyCamera> {
    let parsed = spec
        .parse::<topomap_geometry::camera_spec::CameraSpec>()
        .map_err(|e| Error::invalid(format!("camera spec {spec:?}: {e}")))?;
    parsed
        .for_size(width, height)
        .map_err(|e| Error::invalid(format!("camera spec {spec:?} at {width}×{height}: {e}")))
}
