//! `topomap backup`: a consistent one-file copy of a map, also of a map being built.

use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_map::SqliteStore;
use topomap_traits::{Error, ErrorKind, Result};

use crate::commands::common::{context, is_server, map_name, open_read};
use crate::output::Ctx;

/// Options of `topomap backup`.
#[derive(Debug, Args)]
pub struct BackupArgs {
    /// The map file (read only; it may be under construction by another process).
    #[arg(long)]
    pub map: PathBuf,
    /// The copy to write: a new file (an existing one is never overwritten).
    #[arg(long)]
    pub to: PathBuf,
}

/// Runs `topomap backup`: the map's committed state at the start of the copy, as one file
/// without `-wal`, written beside `--to` and linked into place.
pub fn run(args: &BackupArgs, ctx: &Ctx) -> Result<Value> {
    if is_server(&args.map) {
        return Err(Error::new(
            ErrorKind::Unsupported,
            format!(
                "backup copies a map file; a map on a server ({}) is backed up by the server \
                 (pg_dump of its schema topomap_<name>)",
                map_name(&args.map)
            ),
        )
        .with_input(map_name(&args.map)));
    }
    let name = args.map.display().to_string();
    if !args.map.exists() {
        return Err(Error::new(
            ErrorKind::NotFound,
            format!("map file {name} does not exist"),
        )
        .with_input(name));
    }
    let store = SqliteStore::open_read_only(&args.map)
        .map_err(|e| context(e, &format!("map {name}"), &name))?;
    let to = args.to.display().to_string();
    store
        .backup_to(&args.to)
        .map_err(|e| context(e, &format!("backup {to}"), &to))?;
    let copy = open_read(&args.to)?;
    let (images, edges) = (copy.image_count()?, copy.edges()?.len());
    ctx.say(format!(
        "backed up {} to {to}: {images} images, {edges} edges",
        args.map.display()
    ));
    Ok(json!({"map": args.map.display().to_string(), "to": to, "images": images, "edges": edges}))
}
