//! Runs one verifier many times on one synthetic scene, for profilers (`perf record`, callgrind).
//!
//! `cargo run --release -p topomap-robust --example profile_verify -- five-point 500 200 [panoramic]`
//! (verifier name, correspondences, repetitions, and `panoramic` to use the panoramic planar-motion
//! scene whatever the verifier).

use topomap_conformance::scene::{SceneKind, SceneParams, generate};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("five-point", String::as_str);
    let parse = |i: usize, default: usize| -> usize {
        match args.get(i) {
            None => default,
            Some(s) => s.parse().unwrap_or_else(|_| {
                eprintln!("argument {}: '{s}' is not a count", i + 1);
                std::process::exit(2)
            }),
        }
    };
    let (n, reps) = (parse(1, 500), parse(2, 200));
    let kind = match (name, args.get(3).map(String::as_str)) {
        (_, Some("panoramic")) | ("planar", _) => SceneKind::PanoramicPlanarMotion,
        ("homography", _) => SceneKind::Planar,
        _ => SceneKind::General,
    };
    let verifier = topomap_robust::verifier_by_name(name).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let scene = generate(&SceneParams::new(kind, n, 0.5, 0.5), 1);
    let mut inliers = 0;
    let mut iterations = 0;
    for r in 0..reps {
        match verifier.verify(&scene.correspondences, r as u64) {
            Ok(v) => {
                inliers += v.n_inliers();
                iterations += v.iterations;
            }
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1)
            }
        }
    }
    println!(
        "{name}: {reps} runs on {n} correspondences, mean inliers {:.1}, mean iterations {:.1}",
        inliers as f64 / reps as f64,
        iterations as f64 / reps as f64
    );
}
