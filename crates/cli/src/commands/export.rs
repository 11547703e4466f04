//! `topomap export --svg OUT`: a picture of the map's graph — nodes at their true positions (with
//! `--truth FILE`) or at a force-directed layout, edges, clusters (`"clusters"`) as colours and
//! the reduced map (`"cds"`) outlined.

use std::path::PathBuf;

use clap::Args;
use petgraph::visit::EdgeRef;
use serde_json::{Value, json};
use topomap_map::evaluate::Truth;
use topomap_sim::floorplan::FloorPlan;
use topomap_traits::{Error, ErrorKind, HasErrorKind, Result};

use crate::commands::cluster::CLUSTERS_KEY;
use crate::commands::common::{full_labels, open_read, similarity_graph};
use crate::commands::reduce::CDS_KEY;
use crate::output::{Ctx, OutputKind, check_output};
use crate::plot::{Picture, spring_layout, write_svg};

/// Options of `topomap export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The map: a file, or a map on a PostgreSQL server (`postgresql://user@host/db?map=NAME`).
    #[arg(long)]
    pub map: PathBuf,
    /// Output SVG file.
    #[arg(long)]
    pub svg: PathBuf,
    /// Ground truth positions (as for `evaluate`); every image needs one.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// A floor plan (the JSON of `topomap_sim::floorplan::FloorPlan`) whose walls are drawn under
    /// the graph (with `--truth`, in the same frame).
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// Seed of the layout (without truth).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Overwrite an existing `--svg` file even when it is not an SVG picture (never the map or
    /// another input).
    #[arg(long)]
    pub force: bool,
}

/// Runs `topomap export`.
pub fn run(args: &ExportArgs, ctx: &Ctx) -> Result<Value> {
    let mut inputs = vec![("map", args.map.as_path())];
    if let Some(t) = &args.truth {
        inputs.push(("truth file", t.as_path()));
    }
    if let Some(p) = &args.plan {
        inputs.push(("floor plan", p.as_path()));
    }
    check_output("--svg", &args.svg, OutputKind::Svg, &inputs, args.force)?;
    let truth = args.truth.as_deref().map(Truth::load).transpose()?;
    let walls: Vec<[[f64; 2]; 2]> = match &args.plan {
        Some(file) => {
            let name = file.display().to_string();
            let text = std::fs::read_to_string(file).map_err(|e| {
                Error::new(ErrorKind::Io, format!("cannot read floor plan {name}: {e}"))
            })?;
            FloorPlan::from_json(&text)
                .map_err(|e| Error::new(e.kind(), format!("floor plan {name}: {}", e.message())))?
                .walls()
                .iter()
                .map(|w| [w.a, w.b])
                .collect()
        }
        None => Vec::new(),
    };
    let store = open_read(&args.map)?;
    let (images, graph) = similarity_graph(&*store)?;
    let edges: Vec<(usize, usize)> = graph
        .edge_references()
        .map(|e| (e.source().index(), e.target().index()))
        .collect();
    let (positions, source) = match (&truth, &args.truth) {
        (Some(t), Some(file)) => {
            let mut p = Vec::with_capacity(images.len());
            for img in &images {
                let Some(pose) = t.images.get(&img.name) else {
                    return Err(Error::new(
                        ErrorKind::NotFound,
                        format!(
                            "truth file {} has no position for image '{}'",
                            file.display(),
                            img.name
                        ),
                    ));
                };
                p.push([pose.x, pose.y]);
            }
            (p, "truth")
        }
        _ => (spring_layout(images.len(), &edges, args.seed), "layout"),
    };
    let labels = full_labels(store.places(CLUSTERS_KEY)?, images.len());
    let highlight: Option<Vec<usize>> = store
        .reduction(CDS_KEY)?
        .map(|k| k.into_iter().map(|i| i as usize).collect());
    let title = format!(
        "{}: {} images, {} edges",
        if crate::commands::common::is_server(&args.map) {
            crate::commands::common::map_name(&args.map)
        } else {
            args.map.file_name().map_or_else(
                || args.map.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            )
        },
        images.len(),
        edges.len()
    );
    write_svg(
        &args.svg,
        &Picture {
            title: &title,
            positions: &positions,
            edges: &edges,
            labels: labels.as_deref(),
            highlight: highlight.as_deref(),
            walls: &walls,
            paths: &[],
        },
    )?;
    ctx.say(format!(
        "wrote {} ({} images at {} positions, {} edges)",
        args.svg.display(),
        images.len(),
        source,
        edges.len()
    ));
    Ok(json!({
        "svg": args.svg.display().to_string(),
        "nodes": images.len(),
        "edges": edges.len(),
        "positions": source,
        "clusters": labels.is_some(),
        "reduced": highlight.is_some(),
    }))
}
