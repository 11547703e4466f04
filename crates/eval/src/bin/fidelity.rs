//! The fidelity table: every world and real set through the default pipeline.
//!
//! `cargo run --release -p topomap-eval --bin fidelity -- [--worlds N] [--only TEXT]
//! [--config JSON] [--out DIR]`
//!
//! - `--worlds N`: generated worlds besides the office (default 24).
//! - `--no-real`: leave out the real sets of `../shared/data`.
//! - `--unrelated N`: unrelated pairs to score (images of different worlds and sets; default
//!   2000, 0 = none).
//! - `--only TEXT`: only the rows whose name contains TEXT.
//! - `--config JSON`: fields of the `BuildConfig` to change from the defaults (e.g.
//!   `{"similarity": "inlier-ratio"}`), to compare a default with another.
//! - `--out DIR`: also write `DIR/fidelity.md` and `DIR/fidelity.json`.
#![allow(clippy::print_stdout)]

use std::path::PathBuf;
use std::process::ExitCode;

use topomap_eval::real::{real_sets, run_real};
use topomap_eval::row::{Row, markdown};
use topomap_eval::unrelated::unrelated_links;
use topomap_eval::worlds::{run_world, world_specs};
use topomap_map::BuildConfig;

struct Args {
    worlds: usize,
    real: bool,
    unrelated: usize,
    only: Option<String>,
    config: BuildConfig,
    out: Option<PathBuf>,
}

fn parse() -> Result<Args, String> {
    let mut args = Args {
        worlds: 24,
        real: true,
        unrelated: 2000,
        only: None,
        config: BuildConfig::default(),
        out: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--worlds" => {
                let v = value()?;
                args.worlds = v
                    .parse()
                    .map_err(|_| format!("--worlds {v:?} is not a number"))?;
            }
            "--only" => args.only = Some(value()?),
            "--no-real" => args.real = false,
            "--unrelated" => {
                let v = value()?;
                args.unrelated = v
                    .parse()
                    .map_err(|_| format!("--unrelated {v:?} is not a number"))?;
            }
            "--out" => args.out = Some(PathBuf::from(value()?)),
            "--config" => {
                let v = value()?;
                let patch: serde_json::Value = serde_json::from_str(&v)
                    .map_err(|e| format!("--config {v:?} is not JSON: {e}"))?;
                let mut base = serde_json::to_value(&args.config).map_err(|e| e.to_string())?;
                if let (Some(b), Some(p)) = (base.as_object_mut(), patch.as_object()) {
                    for (k, v) in p {
                        b.insert(k.clone(), v.clone());
                    }
                } else {
                    return Err(format!("--config {v:?} must be a JSON object"));
                }
                args.config =
                    serde_json::from_value(base).map_err(|e| format!("--config {v:?}: {e}"))?;
                args.config
                    .check()
                    .map_err(|e| format!("--config {v:?}: {e}"))?;
            }
            "-h" | "--help" => {
                return Err("usage: fidelity [--worlds N] [--no-real] [--unrelated N] [--only TEXT] [--config JSON] [--out DIR]".into());
            }
            other => return Err(format!("unknown argument {other:?} (see --help)")),
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("fidelity: {e}");
            return ExitCode::from(2);
        }
    };
    eprintln!("config: {}", args.config.to_json());
    let mut rows: Vec<Row> = Vec::new();
    let mut samples = Vec::new();
    let keep = |name: &str| args.only.as_deref().is_none_or(|o| name.contains(o));
    for (k, spec) in world_specs(args.worlds).into_iter().enumerate() {
        if !keep(&spec.name()) {
            continue;
        }
        let t = std::time::Instant::now();
        match run_world(&spec, &args.config) {
            Ok(w) => {
                eprintln!(
                    "{}  [{:.0} s]",
                    w.run.row.markdown(),
                    t.elapsed().as_secs_f64()
                );
                rows.push(w.run.row);
                samples.extend(w.samples.into_iter().take(6).map(|e| (k, e)));
            }
            Err(e) => {
                eprintln!("fidelity: world {spec:?}: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    if args.real {
        let (sets, missing) = real_sets();
        for m in missing {
            eprintln!("fidelity: ../shared/data/{m} is absent: its rows are skipped");
        }
        for (k, set) in sets.into_iter().enumerate() {
            let set = match set {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("fidelity: {e}");
                    return ExitCode::FAILURE;
                }
            };
            if !keep(&set.name) {
                continue;
            }
            let t = std::time::Instant::now();
            match run_real(&set, &args.config) {
                Ok((r, note)) => {
                    if let Some(n) = note {
                        eprintln!("fidelity: {n}");
                    }
                    eprintln!("{}  [{:.0} s]", r.row.markdown(), t.elapsed().as_secs_f64());
                    rows.push(r.row);
                    samples.extend(r.samples.into_iter().take(6).map(|e| (10_000 + k, e)));
                }
                Err(e) => {
                    eprintln!("fidelity: {}: {e}", set.name);
                    return ExitCode::FAILURE;
                }
            }
        }
    }
    let unrelated = if args.unrelated > 0 && samples.len() > 1 {
        match unrelated_links(&samples, &args.config, args.unrelated, 7) {
            Ok(c) => Some(c),
            Err(e) => {
                eprintln!("fidelity: unrelated pairs: {e}");
                return ExitCode::FAILURE;
            }
        }
    } else {
        None
    };
    let table = markdown(&rows, unrelated);
    println!("{table}");
    if let Some(dir) = &args.out {
        let write = || -> std::io::Result<()> {
            std::fs::create_dir_all(dir)?;
            std::fs::write(dir.join("fidelity.md"), &table)?;
            std::fs::write(
                dir.join("fidelity.json"),
                serde_json::to_string_pretty(&rows).unwrap_or_default(),
            )
        };
        if let Err(e) = write() {
            eprintln!("fidelity: cannot write {}: {e}", dir.display());
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
