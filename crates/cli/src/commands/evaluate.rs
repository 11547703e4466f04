//! `topomap evaluate`: the seed papers' experiments on a map — leave-one-out localization against
//! a CDS computed without the left-out image, leave-one-out cluster vote (with `"clusters"`), and
//! with `--truth FILE` heading errors and edges against ground truth.

use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_map::evaluate::{EvalParams, Truth, evaluate};
use topomap_map::localize::LocalizeParams;
use topomap_map::progress::Progress;
use topomap_traits::Result;

use crate::commands::cluster::CLUSTERS_KEY;
use crate::commands::common::{full_labels, name_of, open_read};
use crate::output::Ctx;
use crate::registry::reducer_by_name;

/// Options of `topomap evaluate`.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// The map: a file, or a map on a PostgreSQL server (`postgresql://user@host/db?map=NAME`).
    #[arg(long)]
    pub map: PathBuf,
    /// Ground truth: `{"images": {"name": {"x": …, "y": …, "theta": …, "room": …}}}` (metres,
    /// radians counter-clockwise from +x).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Reducer of the leave-one-out CDS.
    #[arg(long, default_value = "greedy-pruned")]
    pub reducer: String,
    /// Shortlist length of the leave-one-out localizations.
    #[arg(long, default_value_t = LocalizeParams::default().candidates)]
    pub candidates: usize,
    /// Seed of the verifications.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs `topomap evaluate`.
pub fn run(args: &EvaluateArgs, ctx: &Ctx) -> Result<Value> {
    reducer_by_name(&args.reducer)?;
    let truth = args.truth.as_deref().map(Truth::load).transpose()?;
    let store = open_read(&args.map)?;
    let map = crate::commands::common::load_map(&*store, &args.map)?;
    let labels = full_labels(store.places(CLUSTERS_KEY)?, map.len());
    let params = EvalParams {
        reducer: args.reducer.clone(),
        localize: LocalizeParams {
            candidates: args.candidates,
            seed: args.seed,
        },
    };
    let eval = evaluate(
        &map,
        labels.as_deref(),
        truth.as_ref(),
        &params,
        &Progress::new(ctx.quiet),
    )?;
    let mut value = serde_json::to_value(&eval)
        .map_err(|e| topomap_traits::Error::invalid(format!("evaluation is not JSON: {e}")))?;
    // Failures by name.
    let failures: Vec<String> = eval
        .loo_cds
        .failures
        .iter()
        .map(|&f| name_of(&map.images, f))
        .collect();
    if let Some(l) = value.get_mut("loo_cds").and_then(Value::as_object_mut) {
        l.insert("failures".into(), json!(failures));
    }
    let c = &eval.loo_cds;
    ctx.say(format!(
        "leave-one-out localization against a CDS ({}): {}/{} localized{}",
        args.reducer,
        c.localized,
        c.total,
        c.correct_within_2m
            .map_or(String::new(), |k| format!(", {k} within 2 m"))
    ));
    match &eval.loo_cluster {
        Some(l) => ctx.say(format!(
            "leave-one-out cluster vote: {}/{} correct",
            l.correct, l.total
        )),
        None => ctx
            .say("leave-one-out cluster vote: no \"clusters\" in the map (run `topomap cluster`)"),
    }
    if let Some(h) = &eval.headings {
        ctx.say(format!(
            "heading errors over {} posed edges: median {:.3} rad, σ {:.3} rad, rms {:.3} rad, max {:.3} rad",
            h.count, h.median, h.sigma, h.rms, h.max
        ));
    }
    if let Some(e) = &eval.edges_truth {
        ctx.say(format!(
            "edges against truth: {} edges, {} across rooms, median length {:.2} m, max {:.2} m",
            e.count, e.cross_room, e.median_distance, e.max_distance
        ));
    }
    Ok(value)
}
