//! Batch map building from an unordered image collection (the pruning and hierarchical-map
//! papers): list, extract, shortlist or all pairs, verify, store.
//!
//! [`build_batch`] runs the stages of [`topomap_graph::build::build_appearance_graph_with`]:
//! candidate pairs ([`candidate_pairs`]: all pairs, or each image's top `config.candidates` of
//! the index by [`ImageIndex::query_excluding`](topomap_traits::ImageIndex::query_excluding),
//! symmetrized), then
//! [`evaluate_pair`] per pair with seed [`pair_seed`]`(config.seed, a, b)` and the similarity as
//! gate, then [`score_pairs`] — in rayon with a progress bar, so its graph equals that function's
//! for the same pairs. It then stores images, edges, the index training state and the config
//! (with σ_global filled in).

use std::path::{Path, PathBuf};
use std::time::Instant;

use petgraph::visit::EdgeRef;
use rayon::prelude::*;
use serde::Serialize;
use topomap_features::image_io::{ImageLimits, load_gray_with};
use topomap_geometry::camera_spec::CameraSpec;
use topomap_graph::build::{
    AppearanceGraph, CandidatePairs, ImageInput, PairRecord, candidate_pairs, evaluate_pair,
    pair_seed, score_pairs, transitive_pairs,
};
use topomap_traits::{Error, ErrorKind, FeatureExtractor, FeatureSet, GrayImage, Result};

use crate::config::{BuildConfig, CONFIG_KEY, Pipeline};
use crate::index::prepare_index_with;
use crate::map::cameras_of;
use crate::progress::Progress;
use crate::store::{EdgeKind, EdgeRecord, ImageRecord, MapStore, NewImage};

/// File extensions (lower case) [`list_images`] takes as images.
pub const IMAGE_EXTENSIONS: [&str; 8] = ["png", "jpg", "jpeg", "pgm", "ppm", "pnm", "tif", "tiff"];

/// The node name of the image file `path`: its file name (the whole path when it has none).
pub fn image_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// An image that was not added, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Skipped {
    /// The image's name (file name).
    pub name: String,
    /// Why (unreadable, empty, no features …).
    pub reason: String,
}

/// An image with its features, ready to be stored.
#[derive(Debug, Clone)]
pub struct Extracted {
    /// Unique name (the file name).
    pub name: String,
    /// Camera spec text.
    pub camera: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// SIFT features.
    pub features: FeatureSet,
}

/// What a build did.
#[derive(Debug, Clone, Serialize)]
pub struct BuildSummary {
    /// Images in the map after the build.
    pub images: usize,
    /// Edges in the map after the build.
    pub edges: usize,
    /// Image pairs matched and verified (or checked) by this build.
    pub pairs_verified: usize,
    /// Images that were not added.
    pub skipped: Vec<Skipped>,
    /// Wall-clock seconds of the build.
    pub seconds: f64,
}

/// The image files of `dir` (by extension: png, jpg, jpeg, pgm, ppm, pnm, tif, tiff), sorted by
/// file name. Errors: a missing directory (`NotFound`) or an unreadable one (`Io`), naming it.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let io = |e: std::io::Error| {
        Error::new(
            ErrorKind::of_io(&e),
            format!("cannot read image folder {}: {e}", dir.display()),
        )
        .with_input(dir.display().to_string())
    };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let is_image = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
        if is_image && path.is_file() {
            out.push(path);
        }
    }
    out.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    Ok(out)
}

/// Loads and extracts `paths` in parallel (order kept), with the camera spec `camera`;
/// unreadable, empty or featureless images are returned as skipped, not errors.
///
/// Images are loaded as grey ([`load_gray_with`], default limits); with a cylindrical or
/// equirectangular spec they wrap horizontally (SIFT sees across the seam). An invalid spec
/// skips every image with that reason.
pub fn extract_images(
    paths: &[PathBuf],
    camera: &str,
    pipeline: &Pipeline,
    progress: &Progress,
) -> (Vec<Extracted>, Vec<Skipped>) {
    let bar = progress.bar(paths.len() as u64, "extracting");
    let limits = ImageLimits::default();
    let results: Vec<std::result::Result<Extracted, Skipped>> = paths
        .par_iter()
        .map(|path| {
            let name = image_name(path);
            let r = load_gray_with(path, &limits)
                .map_err(|e| Skipped {
                    name: name.clone(),
                    reason: e.message().to_string(),
                })
                .and_then(|img| extract_one(name.clone(), img, camera, pipeline));
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    split(results)
}

/// Like [`extract_images`] for images already in memory (`(name, image)` pairs, e.g. rendered
/// panoramas), in parallel, order kept.
pub fn extract_gray(
    items: Vec<(String, GrayImage)>,
    camera: &str,
    pipeline: &Pipeline,
    progress: &Progress,
) -> (Vec<Extracted>, Vec<Skipped>) {
    let bar = progress.bar(items.len() as u64, "extracting");
    let results: Vec<std::result::Result<Extracted, Skipped>> = items
        .into_par_iter()
        .map(|(name, img)| {
            let r = extract_one(name, img, camera, pipeline);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    split(results)
}

fn split(results: Vec<std::result::Result<Extracted, Skipped>>) -> (Vec<Extracted>, Vec<Skipped>) {
    let mut ok = Vec::with_capacity(results.len());
    let mut skipped = Vec::new();
    for r in results {
        match r {
            Ok(e) => ok.push(e),
            Err(s) => skipped.push(s),
        }
    }
    (ok, skipped)
}

fn extract_one(
    name: String,
    img: GrayImage,
    camera: &str,
    pipeline: &Pipeline,
) -> std::result::Result<Extracted, Skipped> {
    let skip = |reason: String| Skipped {
        name: name.clone(),
        reason,
    };
    let spec = camera
        .parse::<CameraSpec>()
        .map_err(|e| skip(format!("invalid camera spec {camera:?}: {e}")))?;
    let (width, height) = (img.width(), img.height());
    if width == 0 || height == 0 {
        return Err(skip("empty image".into()));
    }
    spec.check_fits(width, height)
        .map_err(|e| skip(e.to_string()))?;
    spec.for_size(width, height).map_err(|e| {
        skip(format!(
            "camera {camera:?} does not fit {width}×{height}: {e}"
        ))
    })?;
    let img = img.with_horizontal_wrap(spec.wraps_horizontally());
    let features = pipeline
        .extractor
        .extract(&img)
        .map_err(|e| skip(format!("feature extraction failed: {}", e.message())))?;
    if features.is_empty() {
        return Err(skip("no features found".into()));
    }
    Ok(Extracted {
        name,
        camera: camera.to_string(),
        width,
        height,
        features,
    })
}

/// Lists, extracts and batch-builds the images of `dir` into the empty `store`
/// ([`list_images`], [`extract_images`] with `config.camera`, [`build_batch`]); the summary lists
/// the skipped images and the seconds of the whole run.
///
/// Errors: those of [`list_images`] and [`build_batch`]; a folder without any usable image
/// (`InvalidParameter`).
pub fn build_folder(
    store: &mut dyn MapStore,
    dir: &Path,
    config: &BuildConfig,
    progress: &Progress,
) -> Result<(BuildSummary, AppearanceGraph)> {
    let t = Instant::now();
    let pipeline = config.pipeline()?;
    let paths = list_images(dir)?;
    let (images, skipped) = extract_images(&paths, &config.camera, &pipeline, progress);
    if images.is_empty() {
        return Err(Error::invalid(format!(
            "no usable image in {} ({} image files, {} skipped)",
            dir.display(),
            paths.len(),
            skipped.len()
        )));
    }
    let (mut summary, graph) = build_batch(store, images, config, progress)?;
    summary.skipped = skipped;
    summary.seconds = t.elapsed().as_secs_f64();
    Ok((summary, graph))
}

/// Builds the map of `images` into the empty `store`: index, candidate pairs (shortlist of
/// `config.candidates`, or all pairs for 0), matching, verification, scoring; stores the images,
/// the edges, the index and the config (with σ_global). Returns the summary and the appearance
/// graph (node `i` = `images[i]`), e.g. to re-score it with another measure.
///
/// The stored order is: images (one transaction), edges (one), the index training state, and
/// the config last, so an interrupted build leaves a map without a config, which
/// [`Map::load`](crate::map::Map::load) reports as unfinished. `summary.skipped` is empty (the
/// caller knows what extraction skipped; [`build_folder`] fills it in).
///
/// Errors: a store that already holds images (`InvalidParameter`), an invalid config, duplicate
/// names (`InvalidParameter`), a camera spec that does not fit an image, a non-finite keypoint
/// (`NonFinite`), the errors of index training, matching and verification, store errors.
///
/// Complexity: one matching per candidate pair (`n·k` at most with a shortlist, `n(n−1)/2`
/// without) plus a verification per pair that may link.
///
/// ```
/// use topomap_map::build::{build_batch, extract_gray};
/// use topomap_map::localize::{localize, LocalizeParams};
/// use topomap_map::progress::Progress;
/// use topomap_map::{BuildConfig, Map, Pipeline, SqliteStore};
/// use topomap_sim::{floorplan::FloorPlan, pose::Pose2, render::*, world::*};
///
/// // Six panoramas 1 m apart along the simulated office's corridor.
/// let world = World::new(&FloorPlan::office(), &WorldParams::default())?;
/// let camera = default_panorama()?;
/// let mut images = Vec::new();
/// for i in 0..6 {
///     let pose = Pose2::new(1.0 + i as f64, 1.0, 0.3 * i as f64);
///     let view = world.render(&pose, &camera, &Scene::default(), &RenderParams::default())?;
///     images.push((format!("p{i}.png"), view.image));
/// }
/// let config = BuildConfig { candidates: 3, ..BuildConfig::default() }; // cylindrical:f=163
/// let pipeline = Pipeline::new(&config)?;
/// let quiet = Progress::new(true);
/// let (extracted, skipped) = extract_gray(images, &config.camera, &pipeline, &quiet);
/// assert!(skipped.is_empty());
/// let query = extracted[2].features.clone();
///
/// let mut store = SqliteStore::in_memory()?;
/// let (summary, _graph) = build_batch(&mut store, extracted, &config, &quiet)?;
/// assert_eq!(summary.images, 6);
/// assert!(summary.edges >= 5);
///
/// let map = Map::load(&store)?;
/// let cam = map.camera(0).unwrap();
/// let found = localize(&map, &query, cam, None, Some(2), None, &LocalizeParams::default())?;
/// assert!(matches!(found.node, Some(1 | 3))); // a neighbour of the excluded image 2
/// # Ok::<(), topomap_traits::Error>(())
/// ```
pub fn build_batch(
    store: &mut dyn MapStore,
    images: Vec<Extracted>,
    config: &BuildConfig,
    progress: &Progress,
) -> Result<(BuildSummary, AppearanceGraph)> {
    let t = Instant::now();
    let pipeline = config.pipeline()?;
    let existing = store.image_count()?;
    if existing > 0 {
        return Err(Error::invalid(format!(
            "the map already holds {existing} images; batch builds need an empty map"
        )));
    }
    let mut names: Vec<&str> = images.iter().map(|e| e.name.as_str()).collect();
    names.sort_unstable();
    if let Some(w) = names.windows(2).find(|w| w.first() == w.get(1)) {
        return Err(Error::invalid(format!(
            "image name {:?} occurs twice",
            w.first().copied().unwrap_or_default()
        )));
    }
    let records: Vec<ImageRecord> = images
        .iter()
        .enumerate()
        .map(|(i, e)| ImageRecord {
            id: i as u32,
            name: e.name.clone(),
            camera: e.camera.clone(),
            width: e.width,
            height: e.height,
            n_features: e.features.len() as u32,
        })
        .collect();
    let cameras = cameras_of(&records).map_err(|e| Error::invalid(e.message().to_string()))?;
    for (e, im) in images.iter().enumerate() {
        im.features
            .check_finite(&format!("image {:?} ({e})", im.name))?;
    }
    let inputs: Vec<ImageInput<'_>> = images
        .iter()
        .zip(&cameras)
        .map(|(e, c)| ImageInput::with_camera(&e.features, c.as_dyn()))
        .collect();

    let training: Vec<&FeatureSet> = images.iter().map(|e| &e.features).collect();
    let index = prepare_index_with(config, &training, store, progress)?;
    for (i, e) in images.iter().enumerate() {
        index.insert(i as u64, &e.features)?;
    }
    let pairs = if config.candidates == 0 {
        candidate_pairs(&inputs, &CandidatePairs::All)?
    } else {
        candidate_pairs(
            &inputs,
            &CandidatePairs::Shortlist {
                index: &*index,
                k: config.candidates,
            },
        )?
    };

    let matching = config.match_params();
    let similarity = &*pipeline.similarity;
    let evaluate_all = |pairs: &[(u32, u32)], what: &str| -> Result<Vec<PairRecord>> {
        let bar = progress.bar(pairs.len() as u64, what);
        let evaluated: Vec<Result<_>> = pairs
            .par_iter()
            .map(|&(a, b)| {
                let (a, b) = (a as usize, b as usize);
                let (Some(ia), Some(ib)) = (inputs.get(a), inputs.get(b)) else {
                    return Err(Error::invalid(format!(
                        "pair ({a}, {b}) outside the collection"
                    )));
                };
                let r = evaluate_pair(
                    (a, ia),
                    (b, ib),
                    &*pipeline.matcher,
                    &*pipeline.verifier,
                    &matching,
                    Some(similarity),
                    pair_seed(config.seed, a, b),
                );
                bar.inc(1);
                r
            })
            .collect();
        bar.finish_and_clear();
        evaluated.into_iter().collect()
    };
    let mut evaluated = evaluate_all(&pairs, "verifying")?;
    let mut pairs_verified = pairs.len();
    if config.transitive > 0 && config.candidates > 0 {
        let first = score_pairs(
            images.len(),
            evaluated.clone(),
            similarity,
            config.sigma_global,
        )?;
        let extra = transitive_pairs(&first.similarity_graph(), &pairs, config.transitive);
        evaluated.extend(evaluate_all(&extra, "verifying neighbours of neighbours")?);
        pairs_verified += extra.len();
    }
    let graph = score_pairs(images.len(), evaluated, similarity, config.sigma_global)?;

    let edges = edge_records(&graph);
    let new: Vec<NewImage<'_>> = images
        .iter()
        .map(|e| NewImage {
            name: &e.name,
            camera: &e.camera,
            width: e.width,
            height: e.height,
            features: &e.features,
        })
        .collect();
    let stored = BuildConfig {
        sigma_global: graph.sigma_global,
        online: false,
        ..config.clone()
    };
    // One transaction: a reader or a crash sees no images or the finished map.
    store.add_map(&new, &edges, &[(CONFIG_KEY, &stored.to_json())])?;
    let summary = BuildSummary {
        images: store.image_count()?,
        edges: edges.len(),
        pairs_verified,
        skipped: Vec::new(),
        seconds: t.elapsed().as_secs_f64(),
    };
    Ok((summary, graph))
}

/// The stored edges of an appearance graph: one [`EdgeKind::Pair`] record per edge, `a < b`,
/// the pose mapping `a`'s camera frame to `b`'s, sorted by `(a, b)`.
pub fn edge_records(graph: &AppearanceGraph) -> Vec<EdgeRecord> {
    let mut out: Vec<EdgeRecord> = graph
        .graph
        .edge_references()
        .map(|e| {
            let (s, t) = (e.source().index() as u32, e.target().index() as u32);
            let w = e.weight();
            let (a, b) = (s.min(t), s.max(t));
            EdgeRecord {
                a,
                b,
                similarity: w.similarity,
                tentative: w.tentative,
                inliers: w.inliers,
                outcome: w.outcome,
                pose: w.pose(),
                kind: EdgeKind::Pair,
            }
        })
        .collect();
    out.sort_by_key(|e| (e.a, e.b));
    out
}
