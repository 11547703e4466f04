//! Writes the fixed-seed benchmark scenes as JSON for the anchor comparison (`anchors/compare.py`).
//!
//! Usage: `anchor_export <outdir> [--scenes S]`. Writes `<outdir>/scenes/<task>_<n>_<index>.json`
//! (one [`SceneRecord`] each) and `<outdir>/manifest.json` (the list of files with task, n, index).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde::Serialize;
use topomap_benches::{SIZES, SceneRecord, Task, task_scene};

/// Default number of scenes per task and size.
const DEFAULT_SCENES: usize = 8;

#[derive(Serialize)]
struct ManifestEntry {
    task: String,
    n: usize,
    index: usize,
    file: String,
}

#[derive(Serialize)]
struct Manifest {
    scenes_per_task: usize,
    sizes: Vec<usize>,
    entries: Vec<ManifestEntry>,
}

fn parse_args() -> Result<(PathBuf, usize), String> {
    let mut args = std::env::args().skip(1);
    let mut out = None;
    let mut scenes = DEFAULT_SCENES;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--scenes" => {
                scenes = args
                    .next()
                    .and_then(|s| s.parse().ok())
                    .filter(|&s| s > 0)
                    .ok_or("--scenes needs a positive integer")?;
            }
            _ if out.is_none() => out = Some(PathBuf::from(a)),
            _ => return Err(format!("unexpected argument {a}")),
        }
    }
    Ok((
        out.ok_or("usage: anchor_export <outdir> [--scenes S]")?,
        scenes,
    ))
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), String> {
    let text = serde_json::to_string(value).map_err(|e| e.to_string())?;
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

fn run() -> Result<(), String> {
    let (out, scenes) = parse_args()?;
    let dir = out.join("scenes");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut entries = Vec::new();
    for task in Task::ALL {
        for n in SIZES {
            for index in 0..scenes {
                let scene = task_scene(task, n, index);
                let record = SceneRecord::new(task, &scene, index);
                let file = format!("{}_{}_{}.json", task.name(), n, index);
                write_json(&dir.join(&file), &record)?;
                entries.push(ManifestEntry {
                    task: task.name().into(),
                    n,
                    index,
                    file: format!("scenes/{file}"),
                });
            }
        }
    }
    let count = entries.len();
    write_json(
        &out.join("manifest.json"),
        &Manifest {
            scenes_per_task: scenes,
            sizes: SIZES.to_vec(),
            entries,
        },
    )?;
    println!("anchor_export: wrote {count} scenes to {}", out.display());
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("anchor_export: {e}");
            ExitCode::FAILURE
        }
    }
}
