//! Maps: opened from a file or a `postgresql://` URL (as one snapshot) or built from images, and
//! the queries on them (localize, plan, reduce, cluster, edges, networkx).

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use petgraph::graph::NodeIndex;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use topomap_graph::registry::{clusterer_by_name, planner_by_name, reducer_by_name};
use topomap_map::build::{
    Extracted, Skipped, build_batch, extract_gray, extract_images, list_images,
};
use topomap_map::localize::{LocalizeParams, localize};
use topomap_map::map::{similarity_graph_of, store_clusters, store_reduction};
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, EdgeRecord, MapStore, NodeId, SqliteStore};
use topomap_postgres::PostgresStore;
use topomap_traits::store::codec::{kind_text, outcome_text};
use topomap_traits::{ClusterCount, Error, ErrorKind, GrayImage, HasErrorKind, Result};

use crate::camera::Camera;
use crate::errors::{invalid, py_err};
use crate::features::{Features, gray_of};
use crate::{fspath, is_pathlike};

/// A store a map keeps open: an in-memory map's only copy.
type HeldStore = Mutex<Box<dyn MapStore + Send>>;

/// A map: images, features, cameras and edges, loaded for queries. `Map.open(path_or_url)` reads
/// a map file (SQLite) or a `postgresql://…?map=NAME` map as one snapshot; `topomap.build(…)`
/// makes one. Reductions and clusterings are computed on the loaded graph; `save=True` stores
/// them in the map as `topomap reduce` / `topomap cluster` do.
#[pyclass(module = "topomap", frozen)]
pub(crate) struct Map {
    map: topomap_map::Map,
    edges: Vec<EdgeRecord>,
    /// The file or URL; `None` for a map built in memory.
    location: Option<String>,
    /// The store of a map built in memory (where `save=True` writes).
    held: Option<HeldStore>,
    skipped: Vec<Skipped>,
}

/// `e` with its message prefixed by `map {location}: `.
fn in_map(location: &str, e: Error) -> Error {
    Error::new(e.kind(), format!("map {location}: {}", e.message()))
}

impl Map {
    fn from_store(
        store: &dyn MapStore,
        location: Option<String>,
        held: Option<HeldStore>,
        skipped: Vec<Skipped>,
    ) -> Result<Map> {
        Ok(Map {
            map: topomap_map::Map::load(store)?,
            edges: store.edges()?,
            location,
            held,
            skipped,
        })
    }

    fn label(&self) -> String {
        self.location
            .clone()
            .unwrap_or_else(|| "(in memory)".to_string())
    }

    /// The node id of `x`: an image name or a node id.
    fn node_of(&self, x: &Bound<'_, PyAny>) -> PyResult<NodeId> {
        if let Ok(name) = x.extract::<String>() {
            return self.map.node(&name).ok_or_else(|| {
                py_err(Error::new(
                    ErrorKind::NotFound,
                    format!("no image named '{name}' in map {}", self.label()),
                ))
            });
        }
        let id: i64 = x
            .extract()
            .map_err(|_| invalid("expected an image name (str) or a node id (int)"))?;
        if id < 0 || id as usize >= self.map.len() {
            return Err(py_err(Error::new(
                ErrorKind::NotFound,
                format!(
                    "no node {id} in map {} (it has {} images)",
                    self.label(),
                    self.map.len()
                ),
            )));
        }
        Ok(id as NodeId)
    }

    fn names_of(&self, ids: &[NodeId]) -> Vec<String> {
        ids.iter().map(|&i| self.map.name(i).to_string()).collect()
    }

    /// Runs `write` on the map's store opened for writing: the held store of an in-memory map,
    /// else the file (its exclusive writer) or the server map.
    fn write(&self, write: impl FnOnce(&mut dyn MapStore) -> Result<()>) -> Result<()> {
        if let Some(held) = &self.held {
            let mut store = held
                .lock()
                .map_err(|_| Error::new(ErrorKind::Io, "the map's store was poisoned"))?;
            return write(&mut **store);
        }
        let location = self.location.clone().unwrap_or_default();
        let r = if topomap_postgres::is_url(&location) {
            PostgresStore::open(&location).and_then(|mut s| write(&mut s))
        } else {
            SqliteStore::open(Path::new(&location)).and_then(|mut s| write(&mut s))
        };
        r.map_err(|e| in_map(&location, e))
    }

    fn edge_dict<'py>(&self, py: Python<'py>, e: &EdgeRecord) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("a", e.a)?;
        d.set_item("b", e.b)?;
        d.set_item("similarity", e.similarity)?;
        d.set_item("tentative", e.tentative)?;
        d.set_item("inliers", e.inliers)?;
        d.set_item("outcome", e.outcome.map(outcome_text))?;
        d.set_item("kind", kind_text(e.kind))?;
        if let Some(p) = &e.pose {
            let m = p.rotation.matrix();
            d.set_item(
                "R",
                Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]).into_pyarray(py),
            )?;
            d.set_item(
                "t",
                PyArray1::from_vec(py, vec![p.translation.x, p.translation.y, p.translation.z]),
            )?;
        }
        Ok(d)
    }
}

#[pymethods]
impl Map {
    /// Opens and loads the map at `path_or_url` (str or os.PathLike: a map file, or
    /// `postgresql://user@host/db?map=NAME`), read as one snapshot.
    #[staticmethod]
    fn open(py: Python<'_>, path_or_url: &Bound<'_, PyAny>) -> PyResult<Map> {
        let location = fspath(py, path_or_url)?;
        py.detach(|| -> Result<Map> {
            let store: Box<dyn MapStore> = if topomap_postgres::is_url(&location) {
                Box::new(PostgresStore::open_snapshot(&location)?)
            } else {
                let path = Path::new(&location);
                if !path.exists() {
                    return Err(Error::new(ErrorKind::NotFound, "no such file"));
                }
                Box::new(SqliteStore::open_snapshot(path)?)
            };
            Map::from_store(&*store, Some(location.clone()), None, Vec::new())
        })
        .map_err(|e| py_err(in_map(&location, e)))
    }

    fn __len__(&self) -> usize {
        self.map.len()
    }

    /// Where the map is stored (file or URL); None for a map built in memory.
    #[getter]
    fn location(&self) -> Option<String> {
        self.location.clone()
    }

    /// The images a build skipped: `(name, reason)` pairs (empty for an opened map).
    #[getter]
    fn skipped(&self) -> Vec<(String, String)> {
        self.skipped
            .iter()
            .map(|s| (s.name.clone(), s.reason.clone()))
            .collect()
    }

    /// The images' names, by node id.
    fn names(&self) -> Vec<String> {
        (0..self.map.len() as u32)
            .map(|i| self.map.name(i).to_string())
            .collect()
    }

    /// The node id of the image called `name`. Raises NotFound.
    fn node(&self, name: &Bound<'_, PyAny>) -> PyResult<u32> {
        self.node_of(name)
    }

    /// The edges. As records (the default): a list of dicts with `a`, `b` (node ids, a < b),
    /// `similarity`, `inliers`, `tentative`, `outcome`, `kind` and, for a posed edge, `R` (3×3)
    /// and `t` (unit). With `arrays=True`: a dict of numpy arrays, one entry per edge — `a`, `b`
    /// (uint32), `similarity` (float64), `inliers`, `tentative` (uint32), `posed` (bool) — and
    /// `outcome`, a list of str or None.
    #[pyo3(signature = (arrays=false))]
    fn edges<'py>(&self, py: Python<'py>, arrays: bool) -> PyResult<Bound<'py, PyAny>> {
        if !arrays {
            let records = self
                .edges
                .iter()
                .map(|e| self.edge_dict(py, e))
                .collect::<PyResult<Vec<_>>>()?;
            return Ok(PyList::new(py, records)?.into_any());
        }
        let e = &self.edges;
        let d = PyDict::new(py);
        d.set_item("a", PyArray1::from_iter(py, e.iter().map(|e| e.a)))?;
        d.set_item("b", PyArray1::from_iter(py, e.iter().map(|e| e.b)))?;
        d.set_item(
            "similarity",
            PyArray1::from_iter(py, e.iter().map(|e| e.similarity)),
        )?;
        d.set_item(
            "inliers",
            PyArray1::from_iter(py, e.iter().map(|e| e.inliers)),
        )?;
        d.set_item(
            "tentative",
            PyArray1::from_iter(py, e.iter().map(|e| e.tentative)),
        )?;
        d.set_item(
            "posed",
            PyArray1::from_iter(py, e.iter().map(|e| e.pose.is_some())),
        )?;
        let outcomes: Vec<Option<&str>> = e.iter().map(|e| e.outcome.map(outcome_text)).collect();
        d.set_item("outcome", outcomes)?;
        Ok(d.into_any())
    }

    /// The map as a `networkx.Graph`: node `i` with attribute `name`, an edge per stored edge
    /// with the record's fields as attributes and `weight` = similarity. Needs networkx.
    fn to_networkx<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let nx = py.import("networkx").map_err(|e| {
            pyo3::exceptions::PyImportError::new_err(format!(
                "Map.to_networkx needs networkx (pip install networkx): {e}"
            ))
        })?;
        let g = nx.getattr("Graph")?.call0()?;
        for i in 0..self.map.len() as u32 {
            let attrs = PyDict::new(py);
            attrs.set_item("name", self.map.name(i))?;
            g.call_method("add_node", (i,), Some(&attrs))?;
        }
        for e in &self.edges {
            let attrs = self.edge_dict(py, e)?;
            attrs.del_item("a")?;
            attrs.del_item("b")?;
            attrs.set_item("weight", e.similarity)?;
            g.call_method("add_edge", (e.a, e.b), Some(&attrs))?;
        }
        Ok(g)
    }

    /// Localizes `features` (seen by `camera`) in the map, leaving out node `exclude` (a name
    /// or id) if given: a dict with `node` (id or None), `name`, `similarity` and `inliers`.
    #[pyo3(signature = (features, camera, exclude=None))]
    fn localize<'py>(
        &self,
        py: Python<'py>,
        features: &Features,
        camera: &Camera,
        exclude: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let exclude = exclude.map(|x| self.node_of(x)).transpose()?;
        let found = py
            .detach(|| {
                localize(
                    &self.map,
                    &features.inner,
                    camera.camera.as_dyn(),
                    None,
                    exclude,
                    None,
                    &LocalizeParams::default(),
                )
            })
            .map_err(py_err)?;
        let d = PyDict::new(py);
        d.set_item("node", found.node)?;
        d.set_item("name", found.node.map(|n| self.map.name(n).to_string()))?;
        d.set_item("similarity", found.similarity)?;
        d.set_item("inliers", found.inliers)?;
        Ok(d)
    }

    /// A route from `start` to `goal` (image names or node ids) with the planner called
    /// `planner` (see `planners()`): a dict with `route` (names), `nodes` (ids), `cost` and
    /// `planner`. Raises NotFound when the goal cannot be reached.
    #[pyo3(signature = (start, goal, planner="dijkstra"))]
    fn plan<'py>(
        &self,
        py: Python<'py>,
        start: &Bound<'py, PyAny>,
        goal: &Bound<'py, PyAny>,
        planner: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (from, to) = (self.node_of(start)?, self.node_of(goal)?);
        let planner = planner_by_name(planner).map_err(py_err)?;
        let graph = similarity_graph_of(self.map.len(), &self.edges);
        let route = py
            .detach(|| {
                planner.plan(
                    &graph,
                    NodeIndex::new(from as usize),
                    NodeIndex::new(to as usize),
                )
            })
            .map_err(py_err)?
            .ok_or_else(|| {
                py_err(Error::new(
                    ErrorKind::NotFound,
                    format!(
                        "no route from '{}' to '{}' in map {}: they are not connected",
                        self.map.name(from),
                        self.map.name(to),
                        self.label()
                    ),
                ))
            })?;
        let nodes: Vec<NodeId> = route.nodes.iter().map(|n| n.index() as NodeId).collect();
        let d = PyDict::new(py);
        d.set_item("route", self.names_of(&nodes))?;
        d.set_item("nodes", nodes)?;
        d.set_item("cost", route.cost)?;
        d.set_item("planner", planner.name())?;
        Ok(d)
    }

    /// A connected dominating set of the similarity graph with the reducer called `reducer`
    /// (see `reducers()`): a dict with `kept` (names), `nodes` (ids) and `reducer`. With
    /// `save=True` it is stored in the map under the reducer's name and `"cds"`, as
    /// `topomap reduce` does.
    #[pyo3(signature = (reducer="greedy-pruned", save=false))]
    fn reduce<'py>(
        &self,
        py: Python<'py>,
        reducer: &str,
        save: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let reducer = reducer_by_name(reducer).map_err(py_err)?;
        let graph = similarity_graph_of(self.map.len(), &self.edges);
        let kept: Vec<NodeId> = py
            .detach(|| reducer.reduce(&graph))
            .map_err(py_err)?
            .into_iter()
            .map(|n| n.index() as NodeId)
            .collect();
        if save {
            py.detach(|| self.write(|s| store_reduction(s, reducer.name(), &kept)))
                .map_err(py_err)?;
        }
        let d = PyDict::new(py);
        d.set_item("kept", self.names_of(&kept))?;
        d.set_item("nodes", kept)?;
        d.set_item("reducer", reducer.name())?;
        Ok(d)
    }

    /// Places by normalized cut with the clusterer called `clusterer` (see `clusterers()`):
    /// `k` clusters, or the clusterer's choice when `k` is None. A dict with `k`, `ncut`,
    /// `labels` (uint32, one per node) and `clusterer`. With `save=True` the labels are stored
    /// in the map as `"clusters"`, as `topomap cluster` does.
    #[pyo3(signature = (k=None, clusterer="ncut-recursive", seed=0, save=false))]
    fn cluster<'py>(
        &self,
        py: Python<'py>,
        k: Option<usize>,
        clusterer: &str,
        seed: u64,
        save: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let clusterer = clusterer_by_name(clusterer).map_err(py_err)?;
        let count = match k {
            Some(0) => return Err(invalid("k must be at least 1")),
            Some(k) if k > self.map.len() => {
                return Err(invalid(format!(
                    "k = {k} is more than the {} images of map {}",
                    self.map.len(),
                    self.label()
                )));
            }
            Some(k) => ClusterCount::Fixed(k),
            None => ClusterCount::Auto,
        };
        let graph = similarity_graph_of(self.map.len(), &self.edges);
        let clustering = py
            .detach(|| clusterer.cluster(&graph, count, seed))
            .map_err(py_err)?;
        if save {
            py.detach(|| self.write(|s| store_clusters(s, &clustering.labels)))
                .map_err(py_err)?;
        }
        let d = PyDict::new(py);
        d.set_item("k", clustering.k)?;
        d.set_item("ncut", clustering.ncut)?;
        d.set_item("labels", PyArray1::from_slice(py, &clustering.labels))?;
        d.set_item("clusterer", clusterer.name())?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Map({} images, {} edges, {})",
            self.map.len(),
            self.edges.len(),
            self.label()
        )
    }
}

/// What `build` was given as images.
enum Images {
    Paths(Vec<PathBuf>),
    Arrays(Vec<(String, GrayImage)>),
}

/// The images of `build`'s `images` argument: a folder, or a list of paths, or a list of
/// `(name, array)` pairs.
fn images_of(py: Python<'_>, images: &Bound<'_, PyAny>) -> PyResult<Images> {
    if is_pathlike(images)? {
        let dir = PathBuf::from(fspath(py, images)?);
        if !dir.is_dir() {
            return Err(py_err(
                Error::new(
                    if dir.exists() {
                        ErrorKind::InvalidParameter
                    } else {
                        ErrorKind::NotFound
                    },
                    format!(
                        "images: {} is not a folder (give a folder, a list of paths or a list \
                         of (name, array) pairs)",
                        dir.display()
                    ),
                )
                .with_input(dir.display().to_string()),
            ));
        }
        return py
            .detach(|| list_images(&dir))
            .map(Images::Paths)
            .map_err(py_err);
    }
    let items: Vec<Bound<'_, PyAny>> = images
        .try_iter()
        .map_err(|_| invalid("images: expected a folder, a list of paths or (name, array) pairs"))?
        .collect::<PyResult<_>>()?;
    let mut paths = Vec::new();
    let mut arrays = Vec::new();
    for (i, item) in items.iter().enumerate() {
        if is_pathlike(item)? {
            paths.push(PathBuf::from(fspath(py, item)?));
        } else if let Ok(pair) = item.cast::<PyTuple>()
            && pair.len() == 2
        {
            let name: String = pair
                .get_item(0)?
                .extract()
                .map_err(|_| invalid(format!("images[{i}]: the name must be a str")))?;
            let gray = gray_of(&pair.get_item(1)?)
                .map_err(|e| invalid(format!("images[{i}] ({name}): {e}")))?;
            arrays.push((name, gray));
        } else {
            return Err(invalid(format!(
                "images[{i}]: expected a path or a (name, array) pair"
            )));
        }
    }
    match (paths.is_empty(), arrays.is_empty()) {
        (_, true) => Ok(Images::Paths(paths)),
        (true, false) => Ok(Images::Arrays(arrays)),
        (false, false) => Err(invalid(
            "images: give either paths or (name, array) pairs, not both",
        )),
    }
}

/// Where `build` writes.
enum Target {
    Memory,
    File(PathBuf),
    Server(String),
}

/// Builds a map of `images` — a folder (its image files, by name), a list of paths, or a list of
/// `(name, array)` pairs (grey arrays as `extract` takes) — seen by `camera` (a `Camera` or a
/// spec string; default the simulator's panoramas, `cylindrical:f=163`), as `topomap build`
/// does: SIFT, an image-index shortlist of `candidates` per image (0: all pairs), matching with
/// `ratio`, verification, similarity; every name as in the CLI (`verifiers()`,
/// `similarities()`, `matchers()`, `indexes()`; `"auto"` chooses by the camera).
///
/// `map`: None keeps the map in memory; a path creates a new map file (never over an existing
/// one; removed again if the build fails); a `postgresql://…?map=NAME` URL builds on the server
/// as its exclusive builder. `progress=True` shows progress bars on a terminal's stderr. The GIL
/// is released while it runs. Returns the built `Map`; `Map.skipped` lists images not added.
#[pyfunction]
#[pyo3(signature = (images, camera=None, map=None, *, verifier="auto", similarity="auto",
    matcher="brute", index="vocabtree", candidates=12, transitive=0, ratio=0.8, seed=0,
    progress=true))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn build(
    py: Python<'_>,
    images: &Bound<'_, PyAny>,
    camera: Option<&Bound<'_, PyAny>>,
    map: Option<&Bound<'_, PyAny>>,
    verifier: &str,
    similarity: &str,
    matcher: &str,
    index: &str,
    candidates: usize,
    transitive: usize,
    ratio: f32,
    seed: u64,
    progress: bool,
) -> PyResult<Map> {
    let defaults = BuildConfig::default();
    let camera = match camera {
        None => defaults.camera.clone(),
        Some(c) => match c.cast::<Camera>() {
            Ok(c) => c.get().spec.to_string(),
            Err(_) => c
                .extract::<String>()
                .map_err(|_| invalid("camera: expected a Camera or a spec string"))?,
        },
    };
    let config = BuildConfig {
        camera,
        verifier: verifier.into(),
        matcher: matcher.into(),
        index: index.into(),
        similarity: similarity.into(),
        candidates,
        transitive,
        ratio,
        seed,
        ..defaults
    };
    let pipeline = config.pipeline().map_err(py_err)?;
    let target = match map {
        None => Target::Memory,
        Some(m) => {
            let location = fspath(py, m)?;
            if topomap_postgres::is_url(&location) {
                Target::Server(location)
            } else {
                Target::File(PathBuf::from(location))
            }
        }
    };
    let images = images_of(py, images)?;
    let progress = Progress::new(!progress);
    py.detach(move || -> Result<Map> {
        let (extracted, skipped) = match images {
            Images::Paths(paths) => extract_images(&paths, &config.camera, &pipeline, &progress),
            Images::Arrays(arrays) => extract_gray(arrays, &config.camera, &pipeline, &progress),
        };
        if extracted.is_empty() {
            let first = skipped
                .first()
                .map(|s| format!(" (first: {}: {})", s.name, s.reason))
                .unwrap_or_default();
            return Err(Error::new(
                ErrorKind::TooFewSamples,
                format!("no usable image among the {} given{first}", skipped.len()),
            ));
        }
        build_into(target, extracted, skipped, &config, &progress)
    })
    .map_err(py_err)
}

/// The batch build of `extracted` into `target`, loaded as a `Map`.
fn build_into(
    target: Target,
    extracted: Vec<Extracted>,
    skipped: Vec<Skipped>,
    config: &BuildConfig,
    progress: &Progress,
) -> Result<Map> {
    match target {
        Target::Memory => {
            let mut store = SqliteStore::in_memory()?;
            build_batch(&mut store, extracted, config, progress)?;
            let map = Map::from_store(&store, None, None, skipped)?;
            let held: Box<dyn MapStore + Send> = Box::new(store);
            Ok(Map {
                held: Some(Mutex::new(held)),
                ..map
            })
        }
        Target::File(path) => {
            let label = path.display().to_string();
            let mut store = SqliteStore::create(&path).map_err(|e| in_map(&label, e))?;
            let built = build_batch(&mut store, extracted, config, progress)
                .and_then(|_| Map::from_store(&store, Some(label.clone()), None, skipped));
            drop(store);
            if built.is_err() {
                // The file this call created holds no finished map: do not leave it behind.
                for f in SqliteStore::files_of(&path) {
                    let _ = std::fs::remove_file(f);
                }
            }
            built.map_err(|e| in_map(&label, e))
        }
        Target::Server(url) => {
            let (mut store, created) =
                PostgresStore::open_or_create(&url).map_err(|e| in_map(&url, e))?;
            let built = store.lock_exclusive().and_then(|()| {
                build_batch(&mut store, extracted, config, progress)?;
                Map::from_store(&store, Some(url.clone()), None, skipped)
            });
            drop(store);
            if built.is_err() && created {
                let _ = PostgresStore::drop_map(&url);
            }
            built.map_err(|e| in_map(&url, e))
        }
    }
}
