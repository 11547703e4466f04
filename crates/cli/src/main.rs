//! The `topomap` command line: build topological maps from image folders, reduce, cluster,
//! localize, plan, evaluate and export them, and run the seed papers' experiments (`demo`).
//!
//! Every command prints human text, or one JSON object on stdout with `--json`. Errors go to
//! stderr as `topomap: error: <message>` (naming the bad input) with exit code 1; usage errors
//! (clap's: an unknown flag or name, a bad value) exit with 2. With `--json` an error is also one
//! JSON object on stdout, `{"error": {"kind": …, "message": …, "input": …}}` (`kind` is
//! `"usage"` for usage errors). Maps are SQLite files (`topomap_map::SqliteStore`); node names are image
//! file names. Angles are radians, positions metres.

pub mod camera_arg;
pub mod commands;
mod demo;
pub mod output;
pub mod plot;
pub mod registry;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use serde_json::Value;
use topomap_traits::Result;

use crate::output::{Ctx, error_json, print_error, print_json};

/// Topological maps from images: build, reduce, cluster, localize, plan, evaluate, export.
#[derive(Debug, Parser)]
#[command(name = "topomap", version, about, long_about = None)]
pub struct Cli {
    /// Print one JSON object on stdout instead of human text.
    #[arg(long, global = true)]
    pub json: bool,
    /// No progress bars.
    #[arg(long, global = true)]
    pub quiet: bool,
    /// Worker threads (the global rayon pool) [default: all cores].
    #[arg(long, global = true, value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Options of `topomap demo`.
#[derive(Debug, Args)]
pub struct DemoCliArgs {
    /// Output directory (created if missing).
    #[arg(long, default_value = "topomap-demo")]
    pub out: PathBuf,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render the built-in building, build, reduce and cluster its map, run the papers'
    /// evaluations and navigation, and write a report with pictures.
    Demo(DemoCliArgs),
    /// Build a map from a folder of images (batch, or --online for a sequence).
    Build(commands::build::BuildArgs),
    /// Reduce the map to a connected dominating set (stored as "cds").
    Reduce(commands::reduce::ReduceArgs),
    /// Cluster the map into places by normalized cut (stored as "clusters").
    Cluster(commands::cluster::ClusterArgs),
    /// Localize a new image in the map.
    Localize(commands::localize::LocalizeArgs),
    /// Plan a route between two images of the map.
    Plan(commands::plan::PlanArgs),
    /// Relative pose of two images (no map).
    Relpose(commands::relpose::RelposeArgs),
    /// List the map's edges.
    Edges(commands::edges::EdgesArgs),
    /// Leave-one-out localization and cluster vote, and ground-truth statistics.
    Evaluate(commands::evaluate::EvaluateArgs),
    /// Draw the map's graph as SVG.
    Export(commands::export::ExportArgs),
    /// Copy a map (also one being built) into one consistent new file.
    Backup(commands::backup::BackupArgs),
    /// Copy a whole map between a file and a server (either way), record for record.
    Copy(commands::copy::CopyArgs),
}

fn run(cli: &Cli) -> Result<Value> {
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
            .map_err(|e| topomap_traits::Error::invalid(format!("--threads {n}: {e}")))?;
    }
    let ctx = Ctx {
        json: cli.json,
        quiet: cli.quiet,
    };
    match &cli.command {
        Command::Demo(a) => demo::run(
            &demo::DemoArgs {
                out: a.out.clone(),
                seed: a.seed,
                quiet: cli.quiet,
            },
            cli.json,
        ),
        Command::Build(a) => commands::build::run(a, &ctx),
        Command::Reduce(a) => commands::reduce::run(a, &ctx),
        Command::Cluster(a) => commands::cluster::run(a, &ctx),
        Command::Localize(a) => commands::localize::run(a, &ctx),
        Command::Plan(a) => commands::plan::run(a, &ctx),
        Command::Relpose(a) => commands::relpose::run(a, &ctx),
        Command::Edges(a) => commands::edges::run(a, &ctx),
        Command::Evaluate(a) => commands::evaluate::run(a, &ctx),
        Command::Export(a) => commands::export::run(a, &ctx),
        Command::Backup(a) => commands::backup::run(a, &ctx),
        Command::Copy(a) => commands::copy::run(a, &ctx),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind as K;
            let usage = !matches!(
                e.kind(),
                K::DisplayHelp | K::DisplayVersion | K::DisplayHelpOnMissingArgumentOrSubcommand
            );
            // `--json` anywhere before a `--` (the parse failed, so the flag is read by hand).
            let json = std::env::args()
                .skip(1)
                .take_while(|a| a != "--")
                .any(|a| a == "--json");
            if usage && json {
                let text = e.render().to_string();
                let message = text
                    .lines()
                    .find(|l| !l.trim().is_empty())
                    .unwrap_or("usage error")
                    .trim_start_matches("error: ")
                    .to_string();
                print_json(&error_json("usage", &message, None));
            }
            e.exit();
        }
    };
    match run(&cli) {
        Ok(value) => {
            if cli.json {
                print_json(&value);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            print_error(&e);
            if cli.json {
                print_json(&error_json(
                    topomap_traits::HasErrorKind::kind(&e).name(),
                    e.message(),
                    e.input(),
                ));
            }
            ExitCode::from(1)
        }
    }
}
