//! Criterion benchmarks of the verifiers (group `verifier`).
//!
//! Tasks (`topomap_benches::Task`): `five-point` and `eight-point-f` on General pinhole scenes,
//! `homography` on Planar scenes, `planar` and `five-point-panoramic` on the same
//! PanoramicPlanarMotion scenes; N = 500 and 2000 correspondences, 50 % outliers, 0.5 px noise,
//! one thread. Each bench cycles over a few fixed-seed scenes (one `verify` per iteration, the scene
//! chosen round-robin) and declares `Throughput::Elements(N)`, so criterion reports correspondences
//! per second; the time per iteration is the time of one `verify` call averaged over the scenes.
//!
//! Run: `cargo bench -p topomap-benches --bench verifiers`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{
    BenchmarkGroup, BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group,
    criterion_main, measurement::WallTime,
};
use topomap_benches::{SIZES, Task, task_scene, verify_seed};

/// Scenes cycled through per bench.
const SCENES: usize = 4;

/// Benches one verifier task (`backend`) at size `n`.
fn bench_verifier(group: &mut BenchmarkGroup<'_, WallTime>, task: Task, n: usize) {
    let scenes: Vec<_> = (0..SCENES).map(|i| task_scene(task, n, i)).collect();
    let verifier = task.verifier();
    group.throughput(Throughput::Elements(n as u64));
    group.bench_with_input(BenchmarkId::new(task.name(), n), &scenes, |b, scenes| {
        let mut k = 0;
        b.iter(|| {
            let s = &scenes[k % scenes.len()];
            k += 1;
            black_box(
                verifier
                    .verify(black_box(&s.correspondences), verify_seed(s))
                    .is_ok(),
            )
        })
    });
}

fn verifiers(c: &mut Criterion) {
    let mut group = c.benchmark_group("verifier");
    // Verifications take milliseconds: the same number of iterations in every sample.
    group.sampling_mode(SamplingMode::Flat);
    for task in Task::ALL {
        for n in SIZES {
            bench_verifier(&mut group, task, n);
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    targets = verifiers
}
criterion_main!(benches);
