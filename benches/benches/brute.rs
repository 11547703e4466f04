//! Benchmarks of the exact brute-force matcher (`topomap-brute`) against the machine's SGEMM peak.
//!
//! Groups:
//! * `sgemm_peak/faer_f32_1024` — faer `f32` matmul 1024×1024×1024, `Par::Seq` (one core); the
//!   throughput is in flops (`2·1024³` "elements"), so criterion's `Gelem/s` is GFLOP/s.
//! * `brute_knn2/{n}x{n}/threads{1,default}` — `BruteForce::knn2` of `n` random byte SIFT queries
//!   against `n` train descriptors (`n` = 1000, 2000), in a rayon pool of 1 thread and of the default
//!   size; throughput is the effective flops `2·n·m·128` of the distance GEMM. `f32_path_threads1`
//!   forces the faer `f32` tile path (`BruteForceParams::simd = false`, the path of CPUs without
//!   AVX-512 VNNI and of non-byte descriptors).
//!
//! Before criterion runs, a manual timing (median and mean of `BRUTE_REPEATS` calls, default 15;
//! gflops and peak_frac use the median) is printed
//! for the same cases as `BRUTE_RESULT ...` lines, including the fraction of the measured SGEMM peak;
//! `benches/anchors/brute_faiss.py` parses those lines. Environment:
//! * `TOPOMAP_BRUTE_DATA=dir` — read the descriptors from `dir/q{n}.u8` and `dir/t{n}.u8` (raw
//!   `n·128` bytes, written by the script) instead of generating them (ChaCha8, seed 2024);
//! * `TOPOMAP_BRUTE_SKIP_CRITERION=1` — only the manual timings.
//!
//! Run: `cargo bench -p topomap-benches --bench brute`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput};
use faer::{Accum, Mat, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_brute::{BruteForce, BruteForceParams};
use topomap_traits::{Matcher, Sift};

const SIZES: [usize; 2] = [1000, 2000];
const GEMM_N: usize = 1024;

/// `n` descriptors: from `TOPOMAP_BRUTE_DATA/{prefix}{n}.u8` when set, else seeded random bytes.
fn descriptors(prefix: &str, n: usize, seed: u64) -> Vec<Sift> {
    let bytes = match std::env::var_os("TOPOMAP_BRUTE_DATA") {
        Some(dir) => {
            let path = std::path::Path::new(&dir).join(format!("{prefix}{n}.u8"));
            match std::fs::read(&path) {
                Ok(b) if b.len() == n * 128 => b,
                other => {
                    eprintln!(
                        "cannot use {}: {:?}",
                        path.display(),
                        other.map(|b| b.len())
                    );
                    std::process::exit(2);
                }
            }
        }
        None => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..n * 128).map(|_| rng.random::<u8>()).collect()
        }
    };
    bytes
        .chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            d.copy_from_slice(c);
            Sift(d)
        })
        .collect()
}

fn gemm_operands() -> (Mat<f32>, Mat<f32>, Mat<f32>) {
    let a = Mat::<f32>::from_fn(GEMM_N, GEMM_N, |i, j| ((i * 7 + j * 3) % 17) as f32 * 0.1);
    let b = Mat::<f32>::from_fn(GEMM_N, GEMM_N, |i, j| ((i * 5 + j * 11) % 13) as f32 * 0.1);
    (a, b, Mat::<f32>::zeros(GEMM_N, GEMM_N))
}

fn gemm(a: &Mat<f32>, b: &Mat<f32>, c: &mut Mat<f32>) {
    faer::linalg::matmul::matmul(
        c.as_mut(),
        Accum::Replace,
        a.as_ref(),
        b.as_ref(),
        1.0f32,
        Par::Seq,
    );
}

/// Median and mean wall time in seconds of `repeats` calls of `f` (after one warm-up call).
fn time_secs(repeats: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let mut t: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t.iter().sum::<f64>() / t.len() as f64)
}

/// The matcher forced onto its `f32` (faer tile) path, as on CPUs without AVX-512 VNNI.
fn f32_path() -> BruteForce {
    match BruteForce::with_params(BruteForceParams {
        simd: false,
        ..Default::default()
    }) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    }
}

fn pool(threads: usize) -> rayon::ThreadPool {
    let mut b = rayon::ThreadPoolBuilder::new();
    if threads > 0 {
        b = b.num_threads(threads);
    }
    match b.build() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("rayon pool: {e}");
            std::process::exit(2);
        }
    }
}

/// The manual medians (`BRUTE_RESULT` lines).
fn manual() {
    let repeats: usize = std::env::var("BRUTE_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(15);
    let (a, b, mut c) = gemm_operands();
    let flops = 2.0 * (GEMM_N as f64).powi(3);
    let peak = flops / time_secs(repeats.min(9), || gemm(&a, &b, &mut c)).0 / 1e9;
    println!("BRUTE_RESULT kind=sgemm n={GEMM_N} gflops={peak:.1}");
    for n in SIZES {
        let q = descriptors("q", n, 2024);
        let t = descriptors("t", n, 2025);
        let eff = 2.0 * (n * n * 128) as f64;
        for (kind, m) in [("knn2", BruteForce::new()), ("knn2_f32", f32_path())] {
            for threads in [1, 0] {
                let p = pool(threads);
                let (secs, mean) = p.install(|| {
                    time_secs(repeats, || {
                        black_box(m.knn2(black_box(&q), black_box(&t)).ok());
                    })
                });
                let g = eff / secs / 1e9;
                println!(
                    "BRUTE_RESULT kind={kind} n={n} threads={} median_ms={:.3} mean_ms={:.3} gflops={g:.1} peak_frac={:.3}",
                    p.current_num_threads(),
                    secs * 1e3,
                    mean * 1e3,
                    g / peak
                );
            }
        }
    }
}

fn criterion_benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("sgemm_peak");
    g.measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(20)
        .throughput(Throughput::Elements(2 * (GEMM_N as u64).pow(3)));
    let (a, b, mut cm) = gemm_operands();
    g.bench_function("faer_f32_1024", |bch| bch.iter(|| gemm(&a, &b, &mut cm)));
    g.finish();

    let m = BruteForce::new();
    let mut g = c.benchmark_group("brute_knn2");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(30);
    for n in SIZES {
        let q = descriptors("q", n, 2024);
        let t = descriptors("t", n, 2025);
        g.throughput(Throughput::Elements(2 * (n * n * 128) as u64));
        for (threads, label) in [(1, "threads1"), (0, "threads_default")] {
            let p = pool(threads);
            g.bench_function(format!("{n}x{n}/{label}"), |bch| {
                p.install(|| bch.iter(|| m.knn2(black_box(&q), black_box(&t)).ok()))
            });
        }
        let (p, f) = (pool(1), f32_path());
        g.bench_function(format!("{n}x{n}/f32_path_threads1"), |bch| {
            p.install(|| bch.iter(|| f.knn2(black_box(&q), black_box(&t)).ok()))
        });
    }
    g.finish();
}

fn main() {
    manual();
    if std::env::var_os("TOPOMAP_BRUTE_SKIP_CRITERION").is_some() {
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    criterion_benches(&mut c);
    c.final_summary();
}
