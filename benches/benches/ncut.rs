//! Benchmarks of the normalized-cut clusterers of `topomap-graph::cluster`.
//!
//! Data: seeded random geometric graphs (`topomap_benches::graphs::rgg`, seed 2026, mean degree
//! ≈ 24) with Gaussian similarities `exp(−d² / (2σ²))`, `σ = radius / 2`; `k = 8`.
//!
//! Before criterion runs, a manual table is printed (`NCUT_RESULT` lines): for each size, mode
//! (`kway`, `recursive`) and thread count the min and median over `TOPOMAP_NCUT_REPEATS`
//! (default 5) end-to-end calls (graph read + eigenvectors + assignment) and the Ncut value.
//!
//! With `TOPOMAP_NCUT_ROOMS` = comma-separated sizes (e.g. `20000,100000`; default none), the
//! automatic-k criterion of `crates/graph/tests/cluster_rooms.rs` is also run at those sizes on
//! planted rooms graphs (`topomap_conformance::rooms`, `k = 2..=12`): `NCUT_ROOMS` lines give,
//! per size and mode, the fraction with `k` exact and adjusted Rand index ≥ 0.9, and the median time.
//!
//! Env: `TOPOMAP_NCUT_N` = comma-separated sizes (default `10000,100000`);
//! `TOPOMAP_NCUT_THREADS` = comma-separated rayon thread counts (default `1`);
//! `TOPOMAP_NCUT_SKIP_CRITERION=1` prints only the table. Run:
//! `TOPOMAP_NCUT_SKIP_CRITERION=1 cargo bench -p topomap-benches --bench ncut`.

#![allow(clippy::expect_used)] // bench setup: failing loudly is intended

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use petgraph::graph::UnGraph;
use topomap_graph::cluster::NormalizedCut;
use topomap_traits::{ClusterCount, Clusterer};

fn env_list(name: &str, default: &str) -> Vec<usize> {
    std::env::var(name)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect()
}

/// The benchmark graph of `n` nodes.
pub fn graph(n: usize) -> UnGraph<(), f64> {
    let r = topomap_benches::graphs::rgg(n, 24.0, 2026);
    let sigma = r.radius / 2.0;
    r.with_weights(|d| (-d * d / (2.0 * sigma * sigma)).exp())
}

fn modes() -> [(&'static str, NormalizedCut); 2] {
    [
        ("kway", NormalizedCut::kway()),
        ("recursive", NormalizedCut::recursive()),
    ]
}

fn main() {
    let sizes = env_list("TOPOMAP_NCUT_N", "10000,100000");
    let threads = env_list("TOPOMAP_NCUT_THREADS", "1");
    let repeats = env_list("TOPOMAP_NCUT_REPEATS", "5")
        .first()
        .copied()
        .unwrap_or(5);
    let mut graphs = Vec::new();
    for &n in &sizes {
        let g = graph(n);
        println!(
            "NCUT_GRAPH n={} m={} mean_deg={:.2}",
            g.node_count(),
            g.edge_count(),
            2.0 * g.edge_count() as f64 / n as f64
        );
        for &t in &threads {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .expect("rayon pool");
            for (name, c) in modes() {
                let mut times = Vec::new();
                let mut ncut = 0.0;
                for _ in 0..repeats {
                    let t0 = Instant::now();
                    let r = pool
                        .install(|| c.cluster(black_box(&g), ClusterCount::Fixed(8), 1))
                        .expect("ncut");
                    times.push(t0.elapsed().as_secs_f64() * 1e3);
                    ncut = r.ncut;
                }
                times.sort_by(f64::total_cmp);
                println!(
                    "NCUT_RESULT n={n} mode={name} threads={t} ncut={ncut:.5} min={:.1}ms median={:.1}ms",
                    times[0],
                    times[times.len() / 2]
                );
            }
        }
        graphs.push((n, g));
    }
    let room_sizes = env_list("TOPOMAP_NCUT_ROOMS", "");
    for &n in &room_sizes {
        for (name, c) in modes() {
            let (mut ok, mut total, mut times) = (0usize, 0usize, Vec::new());
            for k in 2..=12usize {
                let seed = 1000 + k as u64;
                let (g, truth) = topomap_conformance::rooms::rooms(
                    k,
                    n,
                    seed,
                    &topomap_conformance::rooms::RoomsParams::default(),
                );
                let t0 = Instant::now();
                let r = c.cluster(&g, ClusterCount::Auto, seed).expect("ncut");
                times.push(t0.elapsed().as_secs_f64() * 1e3);
                let ari =
                    topomap_graph::cluster::adjusted_rand_index(&r.labels, &truth).expect("ari");
                let good = r.k == k && ari >= 0.9;
                if !good {
                    println!(
                        "NCUT_ROOMS_MISS n={n} mode={name} k={k} found={} ari={ari:.3}",
                        r.k
                    );
                }
                ok += usize::from(good);
                total += 1;
            }
            times.sort_by(f64::total_cmp);
            println!(
                "NCUT_ROOMS n={n} mode={name} success={ok}/{total} median={:.1}ms",
                times[times.len() / 2]
            );
        }
    }
    if std::env::var("TOPOMAP_NCUT_SKIP_CRITERION").is_ok_and(|v| v == "1") {
        return;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("rayon pool");
    let mut c = Criterion::default().configure_from_args().sample_size(10);
    let mut group = c.benchmark_group("ncut");
    for (n, g) in &graphs {
        for (name, cl) in modes() {
            group.bench_function(format!("{name}/{n}"), |b| {
                b.iter(|| {
                    pool.install(|| cl.cluster(black_box(g), ClusterCount::Fixed(8), 1))
                        .expect("ncut")
                })
            });
        }
    }
    group.finish();
    c.final_summary();
}
