//! Helpers shared by the commands: opening maps, the similarity graph, names, single-image
//! feature extraction.

use std::path::Path;

use topomap_features::image_io::{ImageLimits, load_gray_with};
use topomap_features::sift::SiftExtractor;
use topomap_geometry::camera::AnyCamera;
use topomap_geometry::camera_spec::CameraSpec;
use topomap_map::{ImageRecord, MapStore, NodeId, SqliteStore};
use topomap_traits::{Error, ErrorKind, FeatureExtractor, FeatureSet, HasErrorKind, Result};

use crate::registry::SimGraph;

/// `e` with `prefix: ` in front of its message (kind kept), unless the message already names
/// `prefix`'s subject (`subject` is looked for in the message); `subject` becomes the error's
/// [input](Error::input) unless it names one already.
pub fn context(e: Error, prefix: &str, subject: &str) -> Error {
    let out = if !subject.is_empty() && e.message().contains(subject) {
        e
    } else {
        let inner = e.input().map(str::to_owned);
        let out = Error::new(e.kind(), format!("{prefix}: {}", e.message()));
        match inner {
            Some(i) => out.with_input(i),
            None => out,
        }
    };
    if subject.is_empty() {
        out
    } else {
        out.with_input(subject)
    }
}

fn check_exists(path: &Path) -> Result<()> {
    if !path.exists() {
        return Err(Error::new(
            ErrorKind::NotFound,
            format!("map file {} does not exist", path.display()),
        )
        .with_input(path.display().to_string()));
    }
    Ok(())
}

/// Whether a `--map` argument is a map on a PostgreSQL server (`postgresql://…`) rather than a
/// file.
pub fn is_server(map: &Path) -> bool {
    map.to_str().is_some_and(topomap_postgres::is_url)
}

/// The name of a `--map` argument in messages: the path, or the URL without its password.
pub fn map_name(map: &Path) -> String {
    match map.to_str() {
        Some(url) if topomap_postgres::is_url(url) => topomap_postgres::Location::parse(url)
            .map(|l| l.label().to_string())
            .unwrap_or_else(|_| url.to_string()),
        _ => map.display().to_string(),
    }
}

/// `map` as a URL (it is one: [`is_server`]).
fn url_of(map: &Path) -> &str {
    map.to_str().unwrap_or_default()
}

/// Opens the map at `path` (a file or a `postgresql://` URL) for reading, as one snapshot (a
/// command's reads agree while builders write). Errors name the map (missing, not a map, newer
/// schema, server unreachable).
pub fn open_read(path: &Path) -> Result<Box<dyn MapStore>> {
    let name = map_name(path);
    let ctx = |e| context(e, &format!("map {name}"), &name);
    if is_server(path) {
        return Ok(Box::new(
            topomap_postgres::PostgresStore::open_snapshot(url_of(path)).map_err(ctx)?,
        ));
    }
    check_exists(path)?;
    Ok(Box::new(SqliteStore::open_snapshot(path).map_err(ctx)?))
}

/// The map of `store` (read from `path`) loaded for queries; errors name the map.
pub fn load_map(store: &dyn MapStore, path: &Path) -> Result<topomap_map::Map> {
    let name = map_name(path);
    topomap_map::Map::load(store).map_err(|e| context(e, &format!("map {name}"), &name))
}

/// Opens the map at `path` for reading and writing (a file's exclusive writer; on a server, a
/// writer beside others). Errors as [`open_read`].
pub fn open_write(path: &Path) -> Result<Box<dyn MapStore>> {
    let name = map_name(path);
    let ctx = |e| context(e, &format!("map {name}"), &name);
    if is_server(path) {
        return Ok(Box::new(
            topomap_postgres::PostgresStore::open(url_of(path)).map_err(ctx)?,
        ));
    }
    check_exists(path)?;
    Ok(Box::new(SqliteStore::open(path).map_err(ctx)?))
}

/// Opens (or creates) the map at a `postgresql://` URL as its exclusive builder (the map's
/// exclusive-writer lock); returns whether this run created it. Errors name the map.
pub fn open_server(
    map: &Path,
    map_name: &str,
    track: Option<&str>,
) -> Result<(topomap_postgres::PostgresStore, bool)> {
    let ctx = |e| context(e, &format!("map {map_name}"), map_name);
    let (mut store, created) =
        topomap_postgres::PostgresStore::open_or_create(url_of(map)).map_err(ctx)?;
    match track {
        None => store.lock_exclusive(),
        Some(t) => store.lock_track(t),
    }
    .map_err(ctx)?;
    Ok((store, created))
}

/// The images of `store` and its similarity graph (`topomap_map::map::similarity_graph_of`: node
/// `i` is image `i`, an edge for every stored edge with `S > 0`, weight `S` — the graph
/// `Map::similarity_graph` gives, without loading features).
pub fn similarity_graph(store: &dyn MapStore) -> Result<(Vec<ImageRecord>, SimGraph)> {
    let images = store.images()?;
    let graph = topomap_map::map::similarity_graph_of(images.len(), &store.edges()?);
    Ok((images, graph))
}

/// The node called `name` among `images`. Errors: `NotFound` naming it and the map.
pub fn node_named(images: &[ImageRecord], name: &str, map: &Path) -> Result<NodeId> {
    images
        .iter()
        .find(|i| i.name == name)
        .map(|i| i.id)
        .ok_or_else(|| {
            Error::new(
                ErrorKind::NotFound,
                format!("no image named '{name}' in map {}", map.display()),
            )
            .with_input(name)
        })
}

/// The name of node `id` (`"#id"` when out of range).
pub fn name_of(images: &[ImageRecord], id: NodeId) -> String {
    images
        .get(id as usize)
        .map_or_else(|| format!("#{id}"), |i| i.name.clone())
}

/// One label per node from a stored labeling, if it labels exactly the nodes `0..n`.
pub fn full_labels(places: Option<Vec<(NodeId, u32)>>, n: usize) -> Option<Vec<u32>> {
    let places = places?;
    if places.len() != n
        || places
            .iter()
            .enumerate()
            .any(|(i, &(id, _))| id as usize != i)
    {
        return None;
    }
    Some(places.into_iter().map(|(_, l)| l).collect())
}

/// Loads the image at `path`, makes its camera from `spec` at its size, and extracts its SIFT
/// features. Errors name the image (unreadable, empty, a camera that does not fit the size).
pub fn extract_one(
    path: &Path,
    spec: &CameraSpec,
    extractor: &SiftExtractor,
) -> Result<(FeatureSet, AnyCamera)> {
    let name = path.display().to_string();
    let image = load_gray_with(path, &ImageLimits::default())
        .map_err(|e| context(e, &format!("image {name}"), &name))?
        .with_horizontal_wrap(spec.wraps_horizontally());
    let camera = spec
        .check_fits(image.width(), image.height())
        .and_then(|()| spec.for_size(image.width(), image.height()))
        .map_err(|e| {
            let e = crate::camera_arg::geometry_error(e);
            Error::new(
                e.kind(),
                format!(
                    "image {name}: camera {spec} does not fit its size: {}",
                    e.message()
                ),
            )
        })?;
    let features = extractor
        .extract(&image)
        .map_err(|e| context(e, &format!("image {name}"), &name))?;
    Ok((features, camera))
}
