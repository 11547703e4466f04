//! Profiling driver: `kd_profile DIR [checks] [leaf] [dims] [reps]` runs build + query of the
//! default matcher on `DIR/train.u8`, `DIR/query.u8` and prints phase times (one thread).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Instant;
use topomap_kdtree::{KdTreeMatcher, KdTreeParams, Pca};
use topomap_traits::Sift;

fn load(p: &std::path::Path) -> Vec<Sift> {
    std::fs::read(p)
        .expect("read")
        .chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            d.copy_from_slice(c);
            Sift(d)
        })
        .collect()
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(a.get(1).cloned().unwrap_or("/tmp/kd_desc/overlap".into()));
    let arg = |i: usize, d: usize| a.get(i).and_then(|v| v.parse().ok()).unwrap_or(d);
    let train = load(&dir.join("train.u8"));
    let query = load(&dir.join("query.u8"));
    let d = KdTreeParams::default();
    let p = KdTreeParams {
        checks: arg(2, d.checks),
        leaf_size: arg(3, d.leaf_size),
        dims: arg(4, d.dims),
        algorithm: topomap_kdtree::Algorithm::LeafScan,
        ..d
    };
    let reps = arg(5, 20);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let m = KdTreeMatcher::new(p).unwrap();
    if std::env::var_os("KD_QUERY_ONLY").is_some() {
        let idx = m.build(&train).unwrap();
        pool.install(|| {
            for _ in 0..reps {
                std::hint::black_box(idx.knn2(&query).unwrap());
            }
        });
        return;
    }
    pool.install(|| {
        for _ in 0..reps {
            let t0 = Instant::now();
            let sample: Vec<Sift> = (0..1024).map(|i| train[i * train.len() / 1024]).collect();
            let _pca = Pca::fit(&sample, p.dims).unwrap();
            let t1 = Instant::now();
            let _pca = Pca::fit_leading(&sample, p.dims).unwrap();
            let t2 = Instant::now();
            let idx = m.build(&train).unwrap();
            let t3 = Instant::now();
            let r = idx.knn2(&query).unwrap();
            let t4 = Instant::now();
            std::hint::black_box(r);
            println!(
                "fit1024 {:.2} fit256 {:.2} build {:.2} query {:.2}",
                (t1 - t0).as_secs_f64() * 1e3,
                (t2 - t1).as_secs_f64() * 1e3,
                (t3 - t2).as_secs_f64() * 1e3,
                (t4 - t3).as_secs_f64() * 1e3
            );
        }
    });
}
