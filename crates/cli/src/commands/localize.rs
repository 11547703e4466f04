//! `topomap localize`: global localization of a new image in a map (index shortlist →
//! verification → best node), in the whole map or in its reduced map (`--reduced`: the kept set
//! `"cds"` of `topomap reduce`); its place by majority vote when the map has `"clusters"`.

use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_map::localize::{LocalizeParams, localize};
use topomap_traits::{Error, ErrorKind, Result};

use crate::camera_arg::parse_camera;
use crate::commands::cluster::CLUSTERS_KEY;
use crate::commands::common::{extract_one, full_labels, name_of, open_read};
use crate::commands::reduce::CDS_KEY;
use crate::output::Ctx;

/// Options of `topomap localize`.
#[derive(Debug, Args)]
pub struct LocalizeArgs {
    /// The map: a file, or a map on a PostgreSQL server (`postgresql://user@host/db?map=NAME`).
    #[arg(long)]
    pub map: PathBuf,
    /// The image to localize.
    #[arg(long)]
    pub image: PathBuf,
    /// Localize among the reduced map's images only (the set `"cds"` of `topomap reduce`).
    #[arg(long)]
    pub reduced: bool,
    /// Camera SPEC of the image [default: the map's].
    #[arg(long)]
    pub camera: Option<String>,
    /// Shortlist length (candidates verified).
    #[arg(long, default_value_t = LocalizeParams::default().candidates)]
    pub candidates: usize,
    /// Seed of the verifications.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs `topomap localize`.
pub fn run(args: &LocalizeArgs, ctx: &Ctx) -> Result<Value> {
    let store = open_read(&args.map)?;
    let map_name = crate::commands::common::map_name(&args.map);
    let among = if args.reduced {
        Some(store.reduction(CDS_KEY)?.ok_or_else(|| {
            Error::new(
                ErrorKind::NotFound,
                format!("map {map_name} has no reduced map \"{CDS_KEY}\"; run `topomap reduce --map {map_name}` first"),
            )
        })?)
    } else {
        None
    };
    let map = crate::commands::common::load_map(&*store, &args.map)?;
    let labels = full_labels(store.places(CLUSTERS_KEY)?, map.len());
    let spec = match &args.camera {
        Some(c) => parse_camera(c)?,
        None => map.config.camera_spec()?,
    };
    let (features, camera) = extract_one(&args.image, &spec, &map.pipeline.extractor)?;
    let params = LocalizeParams {
        candidates: args.candidates,
        seed: args.seed,
    };
    let loc = localize(
        &map,
        &features,
        &camera,
        among.as_deref(),
        None,
        labels.as_deref(),
        &params,
    )?;
    let images = &map.images;
    let node = loc.node.map(|n| name_of(images, n));
    let candidates: Vec<Value> = loc
        .candidates
        .iter()
        .map(|c| {
            json!({
                "node": name_of(images, c.node),
                "score": c.score,
                "similarity": c.similarity,
                "inliers": c.inliers,
            })
        })
        .collect();
    match &node {
        Some(n) => ctx.say(format!(
            "{} is at {n} (S = {:.4}, {} inliers){}",
            args.image.display(),
            loc.similarity,
            loc.inliers,
            loc.cluster
                .map_or(String::new(), |c| format!(", cluster {c}"))
        )),
        None => ctx.say(format!(
            "{} was not localized: no candidate verified",
            args.image.display()
        )),
    }
    for c in &loc.candidates {
        ctx.say(format!(
            "  {:<24} score {:.4}  S {:.4}  {} inliers",
            name_of(images, c.node),
            c.score,
            c.similarity,
            c.inliers
        ));
    }
    Ok(json!({
        "node": node,
        "similarity": loc.similarity,
        "inliers": loc.inliers,
        "cluster": loc.cluster,
        "candidates": candidates,
        "reduced": args.reduced,
    }))
}
