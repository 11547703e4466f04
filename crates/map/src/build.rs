//! Batch map building from an unordered image collection: list, extract, shortlist or all pairs,
//! verify, store.
#![allow(unused_variables)]

use std::path::{Path, PathBuf};

use serde::Serialize;
use topomap_graph::build::AppearanceGraph;
use topomap_traits::{FeatureSet, Result};

use crate::config::{BuildConfig, Pipeline};
use crate::progress::Progress;
use crate::store::MapStore;
use crate::todo_err;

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
/// file name. Errors: a missing or unreadable directory (`Io`, naming it).
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    Err(todo_err("list_images"))
}

/// Loads and extracts `paths` in parallel (order kept), with the camera spec `camera`;
/// unreadable, empty or featureless images are returned as skipped, not errors.
pub fn extract_images(
    paths: &[PathBuf],
    camera: &str,
    pipeline: &Pipeline,
    progress: &Progress,
) -> (Vec<Extracted>, Vec<Skipped>) {
    (Vec::new(), Vec::new())
}

/// Builds the map of `images` into the empty `store`: index, candidate pairs (shortlist of
/// `config.candidates`, or all pairs for 0), matching, verification, scoring; stores the images,
/// the edges, the index and the config (with σ_global). Returns the summary and the appearance
/// graph (node `i` = `images[i]`), e.g. to re-score it with another measure.
///
/// Errors: a store that already holds images (`InvalidParameter`), an invalid config, duplicate
/// names, store errors.
pub fn build_batch(
    store: &mut dyn MapStore,
    images: Vec<Extracted>,
    config: &BuildConfig,
    progress: &Progress,
) -> Result<(BuildSummary, AppearanceGraph)> {
    Err(todo_err("build_batch"))
}
