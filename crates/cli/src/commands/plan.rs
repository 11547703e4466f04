//! `topomap plan`: a route between two images of the map over its similarity graph.

use std::path::PathBuf;

use clap::Args;
use petgraph::graph::NodeIndex;
use serde_json::{Value, json};
use topomap_traits::{Error, ErrorKind, Result};

use crate::commands::common::{name_of, node_named, open_read, similarity_graph};
use crate::output::Ctx;
use crate::registry::planner_by_name;

/// Options of `topomap plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The map: a file, or a map on a PostgreSQL server (`postgresql://user@host/db?map=NAME`).
    #[arg(long)]
    pub map: PathBuf,
    /// Name of the start image.
    #[arg(long)]
    pub from: String,
    /// Name of the goal image.
    #[arg(long)]
    pub to: String,
    /// Planner: dijkstra (cost 1/S), bfs (hops), hierarchical.
    #[arg(long, default_value = "dijkstra",
        value_parser = clap::builder::PossibleValuesParser::new(crate::registry::PLANNER_NAMES))]
    pub planner: String,
}

/// Runs `topomap plan`. An unreachable goal is an error (`NotFound`) naming both images.
pub fn run(args: &PlanArgs, ctx: &Ctx) -> Result<Value> {
    let planner = planner_by_name(&args.planner)?;
    let store = open_read(&args.map)?;
    let (images, graph) = similarity_graph(&*store)?;
    let from = node_named(&images, &args.from, &args.map)?;
    let to = node_named(&images, &args.to, &args.map)?;
    let route = planner
        .plan(
            &graph,
            NodeIndex::new(from as usize),
            NodeIndex::new(to as usize),
        )?
        .ok_or_else(|| {
            Error::new(
                ErrorKind::NotFound,
                format!(
                    "no route from '{}' to '{}' in map {}: they are not connected",
                    args.from,
                    args.to,
                    crate::commands::common::map_name(&args.map)
                ),
            )
        })?;
    let names: Vec<String> = route
        .nodes
        .iter()
        .map(|n| name_of(&images, n.index() as u32))
        .collect();
    ctx.say(format!(
        "{}: {} images, cost {:.4}",
        planner.name(),
        names.len(),
        route.cost
    ));
    ctx.say(format!("  {}", names.join(" → ")));
    Ok(json!({"route": names, "cost": route.cost, "planner": planner.name()}))
}
