//! Times topomap's verifiers on the scenes written by `anchor_export` and writes
//! `<outdir>/topomap_results.json` for `anchors/compare.py`.
//!
//! Usage: `anchor_topomap <outdir> [--repeats R] [--task NAME] [--n N] [--results FILE]
//! [--no-extras]`. Single thread. `--task` / `--n` restrict the run to some scenes (`compare.py`
//! uses them to time topomap right before the anchors on the same scenes); `--no-extras` skips the
//! solver and attribution timings; `--results` names the output file (default
//! `topomap_results.json`). For every exported scene the
//! scene is regenerated from its seed (and checked against the file), `verify` is called once to
//! warm up and then `R` times; the median wall time is recorded with the accuracy of the result
//! (`topomap_benches::evaluate`). The minimal solvers are timed in the same binary: per solver,
//! 21 rounds over a fixed batch of samples, the median round's mean time per solve.
//!
//! For attribution only (not the benchmark result), the verifiers are also timed with their
//! degeneracy tests (pure rotation, planar scene) switched off, on the first scenes of each task:
//! `attribution` in the JSON.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use serde::Serialize;
use serde_json::Value;
use topomap_benches::{
    RunRecord, SAMPLE_BATCH, SIZES, SceneRecord, SolverRecord, Task, eight_point_samples, evaluate,
    five_point_samples, homography_samples, median, median_duration, oracle_pose_errors,
    planar_samples, task_scene, verify_seed,
};
use topomap_geometry::{
    eight_point::{EightPointF, fundamental_8pt_minimal},
    five_point::{FivePoint, five_point},
    homography::{Homography4, homography_4pt},
    planar::{PlanarFourPoint, planar_4pt},
};
use topomap_traits::Verifier;

/// Default number of timed repeats per scene.
const DEFAULT_REPEATS: usize = 9;
/// Rounds of the minimal-solver timing.
const SOLVER_ROUNDS: usize = 21;

#[derive(Serialize)]
struct Results {
    repeats: usize,
    loadavg_start: String,
    loadavg_end: String,
    runs: Vec<RunRecord>,
    solvers: Vec<SolverRecord>,
    attribution: Vec<Attribution>,
}

/// Median time of a verifier with its degeneracy tests off (attribution of the default's time).
#[derive(Serialize)]
struct Attribution {
    task: String,
    n: usize,
    scenes: usize,
    /// Median over the scenes of the median of the repeats, default verifier.
    default_ms: f64,
    /// The same with `detect_degeneracy = false`.
    no_degeneracy_test_ms: f64,
}

/// Scenes per task and size of the attribution timing.
const ATTRIBUTION_SCENES: usize = 4;

fn without_degeneracy(task: Task) -> Result<Box<dyn Verifier>, String> {
    use topomap_robust::verifier::{
        RansacVerifier, VerifierParams, eight_point_params, homography_params,
    };
    let off = |p: VerifierParams| VerifierParams {
        detect_degeneracy: false,
        ..p
    };
    let e = |e: topomap_robust::RobustError| e.to_string();
    Ok(match task {
        Task::FivePoint | Task::FivePointPanoramic => Box::new(
            RansacVerifier::new("five-point", FivePoint, off(VerifierParams::default()))
                .map_err(e)?,
        ),
        Task::EightPoint => Box::new(
            RansacVerifier::new("eight-point", EightPointF, off(eight_point_params()))
                .map_err(e)?,
        ),
        Task::Homography => Box::new(
            RansacVerifier::new("homography", Homography4, off(homography_params())).map_err(e)?,
        ),
        Task::Planar => Box::new(
            RansacVerifier::new("planar", PlanarFourPoint, off(VerifierParams::default()))
                .map_err(e)?,
        ),
    })
}

fn attribution(repeats: usize) -> Result<Vec<Attribution>, String> {
    let mut out = Vec::new();
    for task in Task::ALL {
        let plain = without_degeneracy(task)?;
        let default = task.verifier();
        for n in SIZES {
            let scenes: Vec<_> = (0..ATTRIBUTION_SCENES)
                .map(|i| task_scene(task, n, i))
                .collect();
            let time = |v: &dyn Verifier| {
                median(scenes.iter().map(|s| {
                    let seed = verify_seed(s);
                    let _ = v.verify(&s.correspondences, seed);
                    median_duration(repeats, || {
                        black_box(v.verify(black_box(&s.correspondences), seed).is_ok());
                    })
                    .as_secs_f64()
                        * 1e3
                }))
                .unwrap_or(f64::NAN)
            };
            out.push(Attribution {
                task: task.name().into(),
                n,
                scenes: scenes.len(),
                default_ms: time(default.as_ref()),
                no_degeneracy_test_ms: time(plain.as_ref()),
            });
        }
    }
    Ok(out)
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// Command-line options.
struct Options {
    out: PathBuf,
    repeats: usize,
    /// Only the scenes of this task.
    task: Option<Task>,
    /// Only the scenes of this size.
    n: Option<usize>,
    /// Results file name inside `out`.
    results: String,
    /// Whether to time the minimal solvers and the attribution.
    extras: bool,
}

const USAGE: &str = "usage: anchor_topomap <outdir> [--repeats R] [--task NAME] [--n N] \
                     [--results FILE] [--no-extras]";

fn parse_args() -> Result<Options, String> {
    let mut args = std::env::args().skip(1);
    let mut out = None;
    let mut o = Options {
        out: PathBuf::new(),
        repeats: DEFAULT_REPEATS,
        task: None,
        n: None,
        results: "topomap_results.json".into(),
        extras: true,
    };
    while let Some(a) = args.next() {
        match a.as_str() {
            "--repeats" => {
                o.repeats = args
                    .next()
                    .and_then(|s| s.parse().ok())
                    .filter(|&s| s > 0)
                    .ok_or("--repeats needs a positive integer")?;
            }
            "--task" => {
                o.task = Some(
                    args.next()
                        .as_deref()
                        .and_then(Task::from_name)
                        .ok_or("--task needs a task name")?,
                );
            }
            "--n" => {
                o.n = Some(
                    args.next()
                        .and_then(|s| s.parse().ok())
                        .ok_or("--n needs an integer")?,
                );
            }
            "--results" => o.results = args.next().ok_or("--results needs a file name")?,
            "--no-extras" => o.extras = false,
            _ if out.is_none() => out = Some(PathBuf::from(a)),
            _ => return Err(format!("unexpected argument {a}")),
        }
    }
    o.out = out.ok_or(USAGE)?;
    Ok(o)
}

fn read_json(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Largest coordinate difference between two point lists (∞ when the lengths differ).
fn max_diff(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| [(p[0] - q[0]).abs(), (p[1] - q[1]).abs()])
        .fold(0.0, f64::max)
}

fn run_scene(
    task: Task,
    n: usize,
    index: usize,
    file: &Path,
    repeats: usize,
) -> Result<RunRecord, String> {
    let exported: SceneRecord =
        serde_json::from_str(&read_json(file)?).map_err(|e| format!("{}: {e}", file.display()))?;
    let scene = task_scene(task, n, index);
    let fresh = SceneRecord::new(task, &scene, index);
    let d = max_diff(&exported.pixels_a, &fresh.pixels_a)
        .max(max_diff(&exported.pixels_b, &fresh.pixels_b));
    let same_pixels = d < 1e-9; // false for NaN too
    if !same_pixels || exported.is_inlier != fresh.is_inlier {
        return Err(format!(
            "{}: the exported scene differs from the regenerated one (max pixel difference {d})",
            file.display()
        ));
    }
    let verifier = task.verifier();
    let data = &scene.correspondences;
    let seed = verify_seed(&scene);
    // Warm-up (and the result whose accuracy is reported: every repeat is identical).
    let first = verifier.verify(data, seed);
    let mut times_ms = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let t0 = Instant::now();
        let r = verifier.verify(black_box(data), black_box(seed));
        let dt = t0.elapsed();
        black_box(r.is_ok());
        times_ms.push(dt.as_secs_f64() * 1e3);
    }
    let median_ms = median(times_ms.iter().copied()).unwrap_or(f64::NAN);
    let (iterations, outcome, accuracy) = match &first {
        Ok(v) => (
            v.iterations,
            format!("{:?}", v.outcome),
            Some(evaluate(task, &scene, v)),
        ),
        Err(e) => (0, format!("error: {e}"), None),
    };
    let oracle = match task {
        Task::FivePoint | Task::FivePointPanoramic | Task::Planar => oracle_pose_errors(&scene),
        Task::EightPoint | Task::Homography => None,
    };
    Ok(RunRecord {
        oracle_rotation_err_deg: oracle.map(|o| o.0),
        oracle_translation_err_deg: oracle.map(|o| o.1),
        task: task.name().into(),
        n,
        index,
        times_ms,
        median_ms,
        iterations,
        outcome,
        accuracy,
    })
}

/// Median over rounds of the mean time per sample of `solve`, microseconds.
fn time_solver<T>(name: &str, samples: &[T], mut solve: impl FnMut(&T)) -> SolverRecord {
    // Enough passes over the batch that one round takes about 2 ms.
    let t0 = Instant::now();
    for s in samples {
        solve(s);
    }
    let once = t0.elapsed().as_secs_f64().max(1e-7);
    let passes = ((2e-3 / once).ceil() as usize).clamp(1, 10_000);
    let per_round: Vec<f64> = (0..SOLVER_ROUNDS)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..passes {
                for s in samples {
                    solve(s);
                }
            }
            t.elapsed().as_secs_f64() * 1e6 / (passes * samples.len()) as f64
        })
        .collect();
    SolverRecord {
        solver: name.into(),
        us_per_solve: median(per_round).unwrap_or(f64::NAN),
        batch: samples.len(),
        rounds: SOLVER_ROUNDS,
    }
}

fn solver_timings() -> Vec<SolverRecord> {
    let s5 = five_point_samples(SAMPLE_BATCH);
    let s8 = eight_point_samples(SAMPLE_BATCH);
    let sh = homography_samples(SAMPLE_BATCH);
    let sp = planar_samples(SAMPLE_BATCH);
    let mut out = Vec::with_capacity(10);
    vec![
        time_solver("five_point", &s5, |(a, b)| {
            out.clear();
            five_point(black_box(a), black_box(b), &mut out);
            black_box(out.len());
        }),
        time_solver("eight_point_f", &s8, |(a, b)| {
            black_box(fundamental_8pt_minimal(black_box(a), black_box(b)));
        }),
        time_solver("homography_4pt", &sh, |(a, b)| {
            black_box(homography_4pt(black_box(a), black_box(b)));
        }),
        time_solver("planar_4pt", &sp, |(a, b)| {
            black_box(planar_4pt(black_box(a), black_box(b)));
        }),
    ]
}

fn run() -> Result<(), String> {
    let opts = parse_args()?;
    let (out, repeats) = (&opts.out, opts.repeats);
    let manifest: Value = serde_json::from_str(&read_json(&out.join("manifest.json"))?)
        .map_err(|e| format!("manifest.json: {e}"))?;
    let entries = manifest
        .get("entries")
        .and_then(Value::as_array)
        .ok_or("manifest.json has no entries")?;
    let loadavg_start = loadavg();
    let mut runs = Vec::with_capacity(entries.len());
    for e in entries {
        let task = e
            .get("task")
            .and_then(Value::as_str)
            .and_then(Task::from_name)
            .ok_or_else(|| format!("bad manifest entry {e}"))?;
        let n = e
            .get("n")
            .and_then(Value::as_u64)
            .ok_or("entry without n")? as usize;
        let index = e
            .get("index")
            .and_then(Value::as_u64)
            .ok_or("entry without index")? as usize;
        let file = e
            .get("file")
            .and_then(Value::as_str)
            .ok_or("entry without file")?;
        if opts.task.is_some_and(|t| t != task) || opts.n.is_some_and(|m| m != n) {
            continue;
        }
        let r = run_scene(task, n, index, &out.join(file), repeats)?;
        eprintln!(
            "anchor_topomap: {:<22} n={:<5} #{index}: {:8.3} ms  {}",
            task.name(),
            n,
            r.median_ms,
            r.outcome
        );
        runs.push(r);
    }
    let solvers = if opts.extras {
        solver_timings()
    } else {
        Vec::new()
    };
    for s in &solvers {
        eprintln!(
            "anchor_topomap: {:<16} {:8.3} µs/solve",
            s.solver, s.us_per_solve
        );
    }
    let attribution = if opts.extras {
        attribution(repeats)?
    } else {
        Vec::new()
    };
    for a in &attribution {
        eprintln!(
            "anchor_topomap: {:<22} n={:<5} default {:8.3} ms, degeneracy tests off {:8.3} ms",
            a.task, a.n, a.default_ms, a.no_degeneracy_test_ms
        );
    }
    let results = Results {
        repeats,
        loadavg_start,
        loadavg_end: loadavg(),
        runs,
        solvers,
        attribution,
    };
    let path = out.join(&opts.results);
    let text = serde_json::to_string_pretty(&results).map_err(|e| e.to_string())?;
    std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    println!("anchor_topomap: wrote {}", path.display());
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("anchor_topomap: {e}");
            ExitCode::FAILURE
        }
    }
}
