//! Criterion benchmarks of the minimal solvers (group `minimal_solver`).
//!
//! Each bench iterates over a fixed batch of [`SAMPLE_BATCH`] minimal samples drawn from
//! noise-free inliers (`topomap_benches::*_samples`) and declares `Throughput::Elements(batch)`, so
//! criterion reports solves per second; the per-solve time is the reported time divided by the batch.
//!
//! Run: `cargo bench -p topomap-benches --bench solvers`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{
    BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main, measurement::WallTime,
};
use topomap_benches::{
    SAMPLE_BATCH, eight_point_samples, five_point_samples, homography_samples, planar_samples,
};
use topomap_geometry::{
    eight_point::fundamental_8pt_minimal, five_point::five_point, homography::homography_4pt,
    planar::planar_4pt,
};

/// Benches one solver (`backend`) over a batch of samples.
fn bench_solver<T>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    backend: &str,
    samples: &[T],
    mut solve: impl FnMut(&T),
) {
    group.throughput(Throughput::Elements(samples.len() as u64));
    group.bench_function(backend, |b| {
        b.iter(|| {
            for s in samples {
                solve(black_box(s));
            }
        })
    });
}

fn minimal_solvers(c: &mut Criterion) {
    let s5 = five_point_samples(SAMPLE_BATCH);
    let s8 = eight_point_samples(SAMPLE_BATCH);
    let sh = homography_samples(SAMPLE_BATCH);
    let sp = planar_samples(SAMPLE_BATCH);
    let mut group = c.benchmark_group("minimal_solver");
    let mut out = Vec::with_capacity(10);
    bench_solver(&mut group, "five_point", &s5, |(a, b)| {
        out.clear();
        five_point(a, b, &mut out);
        black_box(out.len());
    });
    bench_solver(&mut group, "eight_point_f", &s8, |(a, b)| {
        black_box(fundamental_8pt_minimal(a, b));
    });
    bench_solver(&mut group, "homography_4pt", &sh, |(a, b)| {
        black_box(homography_4pt(a, b));
    });
    bench_solver(&mut group, "planar_4pt", &sp, |(a, b)| {
        black_box(planar_4pt(a, b));
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = minimal_solvers
}
criterion_main!(benches);
