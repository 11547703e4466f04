//! `topomap copy`: a whole map from a file to a server or back (or file to file, server to
//! server), every record identical.

use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_map::SqliteStore;
use topomap_map::copy::copy_map;
use topomap_postgres::PostgresStore;
use topomap_traits::{Error, Result};

use crate::commands::common::{context, is_server, map_name, open_read, open_server};
use crate::output::{Ctx, check_folder_of};

/// Options of `topomap copy`.
#[derive(Debug, Args)]
pub struct CopyArgs {
    /// The map to copy: a file or `postgresql://…?map=NAME` (read only).
    #[arg(long)]
    pub from: PathBuf,
    /// The copy: a new file, or a new (or empty) map on a server.
    #[arg(long)]
    pub to: PathBuf,
}

/// Runs `topomap copy`: every record of `--from` into the new map `--to`, then a record-by-record
/// comparison of the two. A copy that fails leaves no new map behind.
pub fn run(args: &CopyArgs, ctx: &Ctx) -> Result<Value> {
    let (from_name, to_name) = (map_name(&args.from), map_name(&args.to));
    if from_name == to_name {
        return Err(Error::invalid(format!("copy {from_name} onto itself")).with_input(to_name));
    }
    let from = open_read(&args.from)?;
    let ctx_to = |e| context(e, &format!("map {to_name}"), &to_name);
    let t = std::time::Instant::now();
    let summary = if is_server(&args.to) {
        let url = args.to.to_str().unwrap_or_default();
        let (mut to, created) = open_server(&args.to, &to_name, None)?;
        let r = copy_map(&*from, &mut to);
        if r.is_err() && created {
            drop(to);
            let _ = PostgresStore::drop_map(url);
        }
        r.map_err(ctx_to)?
    } else {
        if args.to.exists() {
            return Err(Error::invalid(format!(
                "{to_name} exists; a copy goes into a new file (never over one)"
            ))
            .with_input(to_name));
        }
        check_folder_of(&format!("map {to_name}"), &args.to)?;
        let mut to = SqliteStore::create(&args.to).map_err(ctx_to)?;
        match copy_map(&*from, &mut to) {
            Ok(s) => {
                to.close().map_err(ctx_to)?;
                s
            }
            Err(e) => {
                let files = SqliteStore::files_of(&args.to);
                drop(to);
                for f in files {
                    let _ = std::fs::remove_file(f);
                }
                return Err(ctx_to(e));
            }
        }
    };
    let seconds = t.elapsed().as_secs_f64();
    ctx.say(format!(
        "copied {from_name} to {to_name}: {} images, {} edges, {} frames, {} named records; \
         every record compared equal ({seconds:.1} s)",
        summary.images, summary.edges, summary.frames, summary.named
    ));
    Ok(json!({
        "from": from_name,
        "to": to_name,
        "images": summary.images,
        "edges": summary.edges,
        "frames": summary.frames,
        "named": summary.named,
        "seconds": seconds,
    }))
}
