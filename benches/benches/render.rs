//! Renderer speed: panoramas per second of `topomap_sim` with the default panorama camera
//! (`default_panorama()`, 1024×256 cylindrical) and the default `RenderParams`, in the built-in
//! office, on a one-thread and a two-thread rayon pool.
//!
//! First a manual table (`RENDER_RESULT` lines): for each thread count and sampling mode (the
//! default adaptive 2×2, centre rays only, full 2×2 on every pixel) the min and median over
//! `TOPOMAP_RENDER_REPEATS` (default 9) renders at poses cycling through the seven rooms, as ms per panorama and panoramas
//! per second; then `RENDER_SIFT` lines: SIFT features (default `SiftParams`) on one panorama per
//! room (min / median / max) and the SIFT time on one thread (median), for context. Then
//! criterion, one panorama per iteration, `Throughput::Elements(1)`.
//!
//! Env: `TOPOMAP_RENDER_SKIP_CRITERION=1` prints only the tables. Run:
//! `cargo bench -p topomap-benches --bench render`.

#![allow(clippy::expect_used)] // bench setup: failing loudly is intended

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, Throughput};
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::FeatureExtractor;

fn poses(plan: &FloorPlan) -> Vec<Pose2> {
    plan.rooms
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let c = r.centre();
            Pose2::new(c[0] + 0.3, c[1] - 0.2, 0.5 * i as f64)
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2])
}

fn main() {
    let repeats: usize = std::env::var("TOPOMAP_RENDER_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(9);
    let plan = FloorPlan::office();
    let t = Instant::now();
    let world = World::new(&plan, &WorldParams::default()).expect("world");
    println!(
        "RENDER_WORLD rooms={} posters={} build={:.0}ms (default threads)",
        plan.rooms.len(),
        world.posters().len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    let cam = default_panorama().expect("camera");
    let scene = Scene::default();
    let poses = poses(&plan);
    let default = RenderParams::default();
    // (supersample, adaptive): the default, centre rays only, full 2×2.
    let mut modes = vec![
        (default.supersample, default.adaptive),
        (1, true),
        (2, false),
    ];
    modes.dedup();
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("rayon pool");
        for &(ss, adaptive) in &modes {
            let params = RenderParams {
                supersample: ss,
                adaptive,
                ..default
            };
            let mut times = Vec::new();
            for k in 0..repeats {
                let pose = poses[k % poses.len()];
                let t = Instant::now();
                let v = pool
                    .install(|| world.render(black_box(&pose), &cam, &scene, &params))
                    .expect("render");
                times.push(t.elapsed().as_secs_f64() * 1e3);
                black_box(v);
            }
            let (min, med) = median(times);
            println!(
                "RENDER_RESULT threads={threads} supersample={ss} adaptive={adaptive}{} {}x{} min={min:.1}ms median={med:.1}ms panoramas_per_s={:.1}",
                if (ss, adaptive) == (default.supersample, default.adaptive) {
                    " (default)"
                } else {
                    ""
                },
                cam.params().width,
                cam.params().height,
                1e3 / med
            );
        }
    }
    // SIFT on the panoramas, for context.
    let sift = SiftExtractor::new(SiftParams::default()).expect("sift");
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("rayon pool");
    let mut counts = Vec::new();
    let mut times = Vec::new();
    for pose in &poses {
        let v = world.render(pose, &cam, &scene, &default).expect("render");
        let t = Instant::now();
        let f = one.install(|| sift.extract(&v.image)).expect("sift");
        times.push(t.elapsed().as_secs_f64() * 1e3);
        counts.push(f.len() as f64);
    }
    let (_, sift_med) = median(times);
    let mut c = counts.clone();
    c.sort_by(f64::total_cmp);
    println!(
        "RENDER_SIFT panoramas={} features min={} median={} max={} sift_1thread_median={sift_med:.1}ms",
        c.len(),
        c[0],
        c[c.len() / 2],
        c[c.len() - 1]
    );
    if std::env::var_os("TOPOMAP_RENDER_SKIP_CRITERION").is_some() {
        return;
    }
    let mut crit = Criterion::default().configure_from_args().sample_size(10);
    let mut g = crit.benchmark_group("render_panorama");
    g.throughput(Throughput::Elements(1));
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("rayon pool");
        let mut k = 0;
        g.bench_function(format!("office_1024x256_threads{threads}"), |b| {
            b.iter(|| {
                k += 1;
                let pose = poses[k % poses.len()];
                pool.install(|| world.render(&pose, &cam, &scene, &default))
                    .expect("render")
            })
        });
    }
    g.finish();
    crit.final_summary();
}
