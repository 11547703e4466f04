//! `topomap cluster`: places by normalized cut of the similarity graph (the hierarchical-map
//! paper), stored as the labeling `"clusters"`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_traits::{ClusterCount, Error, Result};

use crate::commands::common::{open_write, similarity_graph};
use crate::output::Ctx;
use crate::registry::clusterer_by_name;

/// Name of the stored labeling (what `localize` and `evaluate` read).
pub use topomap_map::map::CLUSTERS_KEY;

/// Options of `topomap cluster`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("count").required(true).args(["k", "auto"])))]
pub struct ClusterArgs {
    /// The map: a file, or a map on a PostgreSQL server (`postgresql://user@host/db?map=NAME`).
    #[arg(long)]
    pub map: PathBuf,
    /// Number of clusters.
    #[arg(short = 'k', value_name = "N")]
    pub k: Option<usize>,
    /// Let the clusterer choose the number of clusters.
    #[arg(long)]
    pub auto: bool,
    /// Clusterer: ncut-recursive, ncut-kway.
    #[arg(long, default_value = "ncut-recursive",
        value_parser = clap::builder::PossibleValuesParser::new(crate::registry::CLUSTERER_NAMES))]
    pub clusterer: String,
    /// Seed of the clustering.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs `topomap cluster`.
pub fn run(args: &ClusterArgs, ctx: &Ctx) -> Result<Value> {
    let clusterer = clusterer_by_name(&args.clusterer)?;
    let count = match args.k {
        Some(0) => return Err(Error::invalid("-k must be at least 1")),
        Some(k) => ClusterCount::Fixed(k),
        None => ClusterCount::Auto,
    };
    let mut store = open_write(&args.map)?;
    let (images, graph) = similarity_graph(&*store)?;
    if let Some(k) = args.k
        && k > images.len()
    {
        return Err(Error::invalid(format!(
            "-k {k} is more than the {} images of map {}",
            images.len(),
            crate::commands::common::map_name(&args.map)
        )));
    }
    let clustering = clusterer.cluster(&graph, count, args.seed)?;
    topomap_map::map::store_clusters(&mut *store, &clustering.labels)?;
    let mut by_name = serde_json::Map::new();
    let mut sizes: BTreeMap<u32, usize> = BTreeMap::new();
    for (img, &l) in images.iter().zip(&clustering.labels) {
        by_name.insert(img.name.clone(), json!(l));
        *sizes.entry(l).or_default() += 1;
    }
    ctx.say(format!(
        "{}: {} clusters, Ncut {:.4} (stored as \"{CLUSTERS_KEY}\")",
        clusterer.name(),
        clustering.k,
        clustering.ncut
    ));
    for (l, n) in &sizes {
        ctx.say(format!("  cluster {l}: {n} images"));
    }
    Ok(json!({
        "k": clustering.k,
        "ncut": clustering.ncut,
        "labels": by_name,
        "clusterer": clusterer.name(),
    }))
}
