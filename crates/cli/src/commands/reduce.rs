//! `topomap reduce`: a connected dominating set of the map's similarity graph (the pruning
//! paper's reduced map), stored under the reducer's name and under `"cds"`.

use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_map::NodeId;
use topomap_traits::Result;

use crate::commands::common::{name_of, open_write, similarity_graph};
use crate::output::Ctx;
use crate::registry::reducer_by_name;

/// Name under which the last reduction is stored (what `localize --reduced` reads).
pub use topomap_map::map::CDS_KEY;

/// Options of `topomap reduce`.
#[derive(Debug, Args)]
pub struct ReduceArgs {
    /// The map: a file, or a map on a PostgreSQL server (`postgresql://user@host/db?map=NAME`).
    #[arg(long)]
    pub map: PathBuf,
    /// Reducer: greedy, greedy-pruned, gk-pairs, gk-second, greedy-weighted, exact.
    #[arg(long, default_value = "greedy-pruned",
        value_parser = clap::builder::PossibleValuesParser::new(crate::registry::REDUCER_NAMES))]
    pub reducer: String,
}

/// Runs `topomap reduce`.
pub fn run(args: &ReduceArgs, ctx: &Ctx) -> Result<Value> {
    let reducer = reducer_by_name(&args.reducer)?;
    let mut store = open_write(&args.map)?;
    let (images, graph) = similarity_graph(&*store)?;
    let kept: Vec<NodeId> = reducer
        .reduce(&graph)?
        .into_iter()
        .map(|n| n.index() as NodeId)
        .collect();
    topomap_map::map::store_reduction(&mut *store, reducer.name(), &kept)?;
    let names: Vec<String> = kept.iter().map(|&k| name_of(&images, k)).collect();
    ctx.say(format!(
        "{}: kept {} of {} images (stored as \"{}\" and \"{CDS_KEY}\")",
        reducer.name(),
        kept.len(),
        images.len(),
        reducer.name()
    ));
    for n in &names {
        ctx.say(format!("  {n}"));
    }
    Ok(json!({
        "kept": names,
        "n_kept": kept.len(),
        "n_total": images.len(),
        "reducer": reducer.name(),
    }))
}
