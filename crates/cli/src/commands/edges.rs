//! `topomap edges`: the map's edges with their similarity and inliers.

use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_map::EdgeKind;
use topomap_traits::Result;

use crate::commands::common::{name_of, open_read};
use crate::commands::relpose::outcome_name;
use crate::output::Ctx;

/// Options of `topomap edges`.
#[derive(Debug, Args)]
pub struct EdgesArgs {
    /// The map: a file, or a map on a PostgreSQL server (`postgresql://user@host/db?map=NAME`).
    #[arg(long)]
    pub map: PathBuf,
}

/// Runs `topomap edges`.
pub fn run(args: &EdgesArgs, ctx: &Ctx) -> Result<Value> {
    let store = open_read(&args.map)?;
    let images = store.images()?;
    let edges = store.edges()?;
    let mut out = Vec::with_capacity(edges.len());
    ctx.say(format!(
        "{:<24} {:<24} {:>10} {:>8} {:>8}  kind",
        "a", "b", "S", "inliers", "matches"
    ));
    for e in &edges {
        let (a, b) = (name_of(&images, e.a), name_of(&images, e.b));
        let kind = match e.kind {
            EdgeKind::Pair => "pair",
            EdgeKind::Sequence => "sequence",
        };
        ctx.say(format!(
            "{a:<24} {b:<24} {:>10.4} {:>8} {:>8}  {kind}",
            e.similarity, e.inliers, e.tentative
        ));
        out.push(json!({
            "a": a,
            "b": b,
            "similarity": e.similarity,
            "inliers": e.inliers,
            "tentative": e.tentative,
            "outcome": e.outcome.map(|o| outcome_name(Some(o))),
            "kind": kind,
            "heading_rad": e.pose.map(|p| p.ground_heading()),
        }));
    }
    ctx.say(format!(
        "{} edges among {} images",
        edges.len(),
        images.len()
    ));
    Ok(json!({"edges": out}))
}
