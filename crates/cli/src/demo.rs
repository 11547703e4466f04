//! `topomap demo`: the seed papers' experiments on the built-in simulated building.
#![allow(unused_variables)]

use std::path::PathBuf;

use topomap_traits::{Error, ErrorKind, Result};

/// Options of `topomap demo`.
#[derive(Debug, Clone)]
pub struct DemoArgs {
    /// Output directory (created if missing).
    pub out: PathBuf,
    /// Seed of every random choice.
    pub seed: u64,
    /// No progress bars.
    pub quiet: bool,
}

/// Runs the demo; returns the report as JSON (also written to `out/report.json`). Human-readable
/// text goes to stdout unless `json` is set.
pub fn run(args: &DemoArgs, json: bool) -> Result<serde_json::Value> {
    Err(Error::new(ErrorKind::Unsupported, "demo: not built yet"))
}
