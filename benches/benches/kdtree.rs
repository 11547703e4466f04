//! Benchmarks of the approximate kd-tree matcher (`topomap-kdtree`) against the exact brute-force
//! matcher (`topomap-brute`), one thread.
//!
//! Data: when `TOPOMAP_KD_DESC=dir` is set, `dir/train.u8` and `dir/query.u8` (raw `n·128` bytes,
//! e.g. OpenCV SIFT descriptors); otherwise seeded synthetic clustered descriptors (Gaussian
//! clusters, σ = 12, around 400 random centres, clamped to bytes) of 20 000 train and 2 000
//! queries, half of them noisy copies (σ = 6) of train descriptors.
//!
//! Before criterion runs, a manual table is printed (`KD_RESULT` lines): for the default
//! parameters and a sweep over `(dims, candidates, checks)`, the min and median over
//! `KD_REPEATS` (default 7) calls of build, query and build+query times, the brute-force time, and
//! - recall@both: fraction of queries whose first and second returned train indices are the exact
//!   first and second (exact: `topomap_brute::BruteForce`, ties by lower index);
//! - recall@1: fraction whose first is the exact first;
//! - false accepts: queries accepted by the ratio test (0.8) on our result but not on the exact
//!   one, or accepted by both with a different train index, as a fraction of the exact accepts.
//!
//! Criterion groups (`kdtree/…`): `kd_build`, `kd_query` (prebuilt `KdTrainIndex`), `kd_knn2`
//! (build + query, the `Matcher` call) and `brute_knn2`, all in a 1-thread rayon pool.
//! `TOPOMAP_KD_SKIP_CRITERION=1` prints only the table. Run:
//! `TOPOMAP_KD_DESC=/tmp/kd_desc/overlap cargo bench -p topomap-benches --bench kdtree`.

#![allow(clippy::expect_used)] // bench setup: failing loudly is intended

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_brute::BruteForce;
use topomap_kdtree::{Algorithm, KdTreeMatcher, KdTreeParams};
use topomap_traits::{Matcher, Neighbors2, Sift};

const N_TRAIN: usize = 20_000;
const N_QUERY: usize = 2_000;

fn load(path: &std::path::Path) -> Vec<Sift> {
    let b = match std::fs::read(path) {
        Ok(b) if b.len() % 128 == 0 && !b.is_empty() => b,
        other => {
            eprintln!(
                "cannot use {}: {:?}",
                path.display(),
                other.map(|b| b.len())
            );
            std::process::exit(2);
        }
    };
    b.chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            d.copy_from_slice(c);
            Sift(d)
        })
        .collect()
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn synthetic() -> (Vec<Sift>, Vec<Sift>) {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let centres: Vec<[f64; 128]> = (0..400)
        .map(|_| {
            let mut c = [0f64; 128];
            for v in c.iter_mut() {
                let u: f64 = rng.random();
                *v = 140.0 * u * u * u;
            }
            c
        })
        .collect();
    let draw = |rng: &mut ChaCha8Rng| {
        let c = &centres[rng.random_range(0..centres.len())];
        let mut d = [0u8; 128];
        for (v, m) in d.iter_mut().zip(c.iter()) {
            *v = (m + 12.0 * gauss(rng)).round().clamp(0.0, 255.0) as u8;
        }
        Sift(d)
    };
    let train: Vec<Sift> = (0..N_TRAIN).map(|_| draw(&mut rng)).collect();
    let mut query: Vec<Sift> = (0..N_QUERY / 2).map(|_| draw(&mut rng)).collect();
    for i in 0..N_QUERY / 2 {
        let mut d = train[i * 7].0;
        for v in d.iter_mut() {
            *v = (*v as f64 + 6.0 * gauss(&mut rng))
                .round()
                .clamp(0.0, 255.0) as u8;
        }
        query.push(Sift(d));
    }
    (train, query)
}

struct Quality {
    both: f64,
    first: f64,
    false_accepts: f64,
    exact_accepts: usize,
}

fn quality(got: &[Neighbors2], exact: &[Neighbors2]) -> Quality {
    let r2 = 0.8f32 * 0.8;
    let accept = |n: &Neighbors2| match (n.first, n.second) {
        (Some((_, d1)), Some((_, d2))) => d1 < r2 * d2,
        (Some(_), None) => true,
        _ => false,
    };
    let (mut both, mut first, mut fa, mut acc) = (0usize, 0usize, 0usize, 0usize);
    for (g, e) in got.iter().zip(exact) {
        let f = g.first.map(|x| x.0) == e.first.map(|x| x.0);
        first += f as usize;
        both += (f && g.second.map(|x| x.0) == e.second.map(|x| x.0)) as usize;
        let ea = accept(e);
        acc += ea as usize;
        fa += (accept(g) && (!ea || !f)) as usize;
    }
    let n = exact.len().max(1) as f64;
    Quality {
        both: both as f64 / n,
        first: first as f64 / n,
        false_accepts: fa as f64 / acc.max(1) as f64,
        exact_accepts: acc,
    }
}

fn min_med(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2])
}

fn main() {
    let (train, query, source) = match std::env::var_os("TOPOMAP_KD_DESC") {
        Some(dir) => {
            let dir = std::path::PathBuf::from(dir);
            (
                load(&dir.join("train.u8")),
                load(&dir.join("query.u8")),
                dir.display().to_string(),
            )
        }
        None => {
            let (t, q) = synthetic();
            (t, q, "synthetic clustered (seed 2026)".to_string())
        }
    };
    let reps: usize = std::env::var("KD_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(7)
        .max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("rayon pool");
    let brute = BruteForce::new();
    println!(
        "KD_DATA {source}: train {} query {} (one thread, {reps} repeats, times in ms: min/median)",
        train.len(),
        query.len()
    );
    let exact = pool.install(|| brute.knn2(&query, &train).expect("brute"));
    let bt: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            black_box(pool.install(|| brute.knn2(&query, &train).expect("brute")));
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let (bmin, bmed) = min_med(bt);
    println!("KD_BRUTE knn2 {bmin:.1}/{bmed:.1}");
    let mut configs = vec![("default", KdTreeParams::default())];
    // `KD_CONFIGS="alg:dims:candidates:checks:leaf,…"` (alg: scan, bucket or kiddo) replaces the
    // built-in sweep.
    if let Ok(spec) = std::env::var("KD_CONFIGS") {
        for c in spec.split(',').filter(|c| !c.is_empty()) {
            let f: Vec<&str> = c.split(':').collect();
            let num = |i: usize, d: usize| f.get(i).and_then(|v| v.parse().ok()).unwrap_or(d);
            let d = KdTreeParams::default();
            let algorithm = match f.first().copied() {
                Some("bucket") => Algorithm::BucketTree,
                Some("kiddo") => Algorithm::KiddoKnn,
                _ => Algorithm::LeafScan,
            };
            configs.push((
                "config",
                KdTreeParams {
                    algorithm,
                    dims: num(1, d.dims),
                    candidates: num(2, d.candidates),
                    checks: num(3, d.checks),
                    leaf_size: num(4, d.leaf_size),
                    // An explicit budget is used as given (no growth with the train size).
                    checks_fraction: 0.0,
                    ..d
                },
            ));
        }
    } else {
        for dims in [8usize, 16, 24] {
            for checks in [2048usize, 3072, 4096] {
                configs.push((
                    "sweep",
                    KdTreeParams {
                        dims,
                        checks,
                        checks_fraction: 0.0,
                        ..KdTreeParams::default()
                    },
                ));
            }
        }
        configs.push((
            "bucket",
            KdTreeParams {
                algorithm: Algorithm::BucketTree,
                dims: 24,
                candidates: 48,
                checks: 3584,
                ..KdTreeParams::default()
            },
        ));
    }
    println!(
        "KD_HEADER label dims cand checks leaf | rec@both rec@1 fa% (exact accepts) | build query total | total/brute(min)"
    );
    for (label, p) in &configs {
        let m = KdTreeMatcher::new(*p).expect("params");
        let mut tb = Vec::new();
        let mut tq = Vec::new();
        let mut tt = Vec::new();
        let mut got = Vec::new();
        for _ in 0..reps {
            let t0 = Instant::now();
            let idx = pool.install(|| m.build(&train).expect("build"));
            let t1 = Instant::now();
            got = pool.install(|| idx.knn2(&query).expect("query"));
            let t2 = Instant::now();
            tb.push((t1 - t0).as_secs_f64() * 1e3);
            tq.push((t2 - t1).as_secs_f64() * 1e3);
            tt.push((t2 - t0).as_secs_f64() * 1e3);
        }
        let q = quality(&got, &exact);
        let ((b0, b1), (q0, q1), (t0, t1)) = (min_med(tb), min_med(tq), min_med(tt));
        println!(
            "KD_RESULT {label:7} {:?} {:2} {:3} {:5} {:3} | {:.3} {:.3} {:.2} ({}) | {b0:.1}/{b1:.1} {q0:.1}/{q1:.1} {t0:.1}/{t1:.1} | {:.2} (median {:.2})",
            p.algorithm,
            p.dims,
            p.candidates,
            p.checks,
            p.leaf_size,
            q.both,
            q.first,
            100.0 * q.false_accepts,
            q.exact_accepts,
            t0 / bmin,
            t1 / bmed
        );
    }
    if std::env::var_os("TOPOMAP_KD_SKIP_CRITERION").is_some() {
        return;
    }
    let mut c = Criterion::default().configure_from_args().sample_size(20);
    let mut g = c.benchmark_group("kdtree");
    let m = KdTreeMatcher::default();
    g.bench_function("kd_build", |b| {
        b.iter(|| pool.install(|| black_box(m.build(&train).expect("build"))))
    });
    let idx = pool.install(|| m.build(&train).expect("build"));
    g.bench_function("kd_query", |b| {
        b.iter(|| pool.install(|| black_box(idx.knn2(&query).expect("query"))))
    });
    g.bench_function("kd_knn2", |b| {
        b.iter(|| pool.install(|| black_box(m.knn2(&query, &train).expect("knn2"))))
    });
    g.bench_function("brute_knn2", |b| {
        b.iter(|| pool.install(|| black_box(brute.knn2(&query, &train).expect("brute"))))
    });
    g.finish();
    c.final_summary();
}
