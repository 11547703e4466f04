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
//! - `--online`: also the online table: a tour through each world mapped by the online builder
//!   (`topomap_eval::online`).
//! - `--online-only`: only the online table (no batch rows, real sets or unrelated pairs).
//! - `--out DIR`: also write `DIR/fidelity.md` and `DIR/fidelity.json` (and
//!   `DIR/fidelity-online.md`, `DIR/fidelity-online.json` with the online table).
#![allow(clippy::print_stdout)]

use std::path::PathBuf;
use std::process::ExitCode;

use topomap_eval::online::{OnlineRow, online_markdown, run_online};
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
    online: bool,
    batch: bool,
}

fn parse() -> Result<Args, String> {
    let mut args = Args {
        worlds: 24,
        real: true,
        unrelated: 2000,
        only: None,
        config: BuildConfig::default(),
        out: None,
        online: false,
        batch: true,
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
            "--online" => args.online = true,
            "--online-only" => {
                args.online = true;
                args.batch = false;
                args.real = false;
                args.unrelated = 0;
            }
            "--unrelated" => {
                let v = value()?;
                args.unrelated = v
                    .parse()
                    .map_err(|_| format!("--unrelated {v:?} is not a number"))?;
            }
            "--out" => args.out = Some(PathBuf::from(value()?)),
            "--config" => {
                let v = value()?;
                args.config = topomap_eval::patch_config(&args.config, &v)?;
            }
            "-h" | "--help" => {
                return Err("usage: fidelity [--worlds N] [--no-real] [--unrelated N] [--only TEXT] [--config JSON] [--online | --online-only] [--out DIR]".into());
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
    let mut online_rows: Vec<OnlineRow> = Vec::new();
    for (k, spec) in world_specs(args.worlds).into_iter().enumerate() {
        if !keep(&spec.name()) {
            continue;
        }
        if args.online {
            let t = std::time::Instant::now();
            match run_online(&spec, &args.config) {
                Ok(r) => {
                    eprintln!(
                        "online {}  [{:.0} s]",
                        r.markdown(),
                        t.elapsed().as_secs_f64()
                    );
                    online_rows.push(r);
                }
                Err(e) => {
                    eprintln!("fidelity: online {spec:?}: {e}");
                    return ExitCode::FAILURE;
                }
            }
        }
        if !args.batch {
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
    let online_table = online_markdown(&online_rows);
    if args.batch {
        println!("{table}");
    }
    if args.online {
        println!("{online_table}");
    }
    if let Some(dir) = &args.out {
        let write = || -> std::io::Result<()> {
            std::fs::create_dir_all(dir)?;
            if args.batch {
                std::fs::write(dir.join("fidelity.md"), &table)?;
                std::fs::write(
                    dir.join("fidelity.json"),
                    serde_json::to_string_pretty(&rows).unwrap_or_default(),
                )?;
            }
            if args.online {
                std::fs::write(dir.join("fidelity-online.md"), &online_table)?;
                std::fs::write(
                    dir.join("fidelity-online.json"),
                    serde_json::to_string_pretty(&online_rows).unwrap_or_default(),
                )?;
            }
            Ok(())
        };
        if let Err(e) = write() {
            eprintln!("fidelity: cannot write {}: {e}", dir.display());
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
