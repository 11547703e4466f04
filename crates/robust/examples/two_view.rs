//! The four verifiers on planted synthetic scenes: what each recovers, how accurately, how fast.
//!
//! `cargo run --release -p topomap-robust --example two_view [-- --seed N]`
//!
//! Scenes come from `topomap-conformance`'s generators (the same ones the conformance suite uses):
//! pinhole general and planar scenes, and cylindrical panoramas of a robot moving on a flat floor.
//! Each row is one verifier on one scene: 50 % outliers (70 % for the planar verifier's own scene),
//! 0.5 px Gaussian noise.

use std::time::Instant;

use topomap_conformance::scene::{SceneKind, SceneParams, generate, precision_recall};
use topomap_traits::{ModelKind, Verifier};

fn main() {
    let seed = std::env::args()
        .skip_while(|a| a != "--seed")
        .nth(1)
        .map(|s| match s.parse::<u64>() {
            Ok(v) => v,
            Err(_) => {
                eprintln!("--seed: '{s}' is not a non-negative integer");
                std::process::exit(2);
            }
        })
        .unwrap_or(1);

    let rows: [(&str, SceneKind, f64); 7] = [
        ("five-point", SceneKind::General, 0.5),
        ("eight-point-essential", SceneKind::General, 0.5),
        ("eight-point", SceneKind::General, 0.5),
        ("homography", SceneKind::Planar, 0.5),
        ("eight-point", SceneKind::Planar, 0.5),
        ("planar", SceneKind::PanoramicPlanarMotion, 0.7),
        ("five-point", SceneKind::PanoramicPlanarMotion, 0.5),
    ];
    println!("topomap two-view verifiers, seed {seed}, 500 correspondences, 0.5 px noise\n");
    println!(
        "| verifier | scene | outliers | outcome | inliers | precision | recall | rot err (°) | dir err (°) | heading err (°) | model err (px) | ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, kind, outliers) in rows {
        let scene = generate(&SceneParams::new(kind, 500, outliers, 0.5), seed);
        let verifier = match topomap_robust::verifier_by_name(name) {
            Ok(v) => v,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        let start = Instant::now();
        let result = verifier.verify(&scene.correspondences, seed);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let v = match result {
            Ok(v) => v,
            Err(e) => {
                println!("| {name} | {kind:?} | {outliers} | error: {e} | | | | | | | | {ms:.2} |");
                continue;
            }
        };
        let (precision, recall) = precision_recall(&v.inliers, &scene.is_inlier);
        let fmt = |x: Option<f64>| x.map_or("–".to_string(), |x| format!("{x:.3}"));
        let model = v.model.as_ref();
        let pose = model.and_then(|m| m.pose);
        let rot = pose.map(|p| p.rotation_error(&scene.pose).to_degrees());
        let dir = pose.map(|p| p.translation_error(&scene.pose).to_degrees());
        let heading = pose.map(|p| {
            let d = p.ground_heading() - scene.pose.ground_heading();
            d.sin().atan2(d.cos()).abs().to_degrees()
        });
        // Mean error of the noise-free true correspondences under the estimate.
        let model_err = model.and_then(|m| {
            let inl = scene.inlier_indices();
            let f = |i: &usize| match m.kind {
                ModelKind::Fundamental => topomap_geometry::residual::sampson_pixel_sq(
                    &m.matrix,
                    &scene.clean_a[*i],
                    &scene.clean_b[*i],
                )
                .sqrt(),
                ModelKind::Homography => topomap_geometry::residual::transfer_sq(
                    &m.matrix,
                    &scene.clean_a[*i],
                    &scene.clean_b[*i],
                )
                .sqrt(),
                _ => f64::NAN,
            };
            let errs: Vec<f64> = inl.iter().map(f).collect();
            let mean = errs.iter().sum::<f64>() / errs.len().max(1) as f64;
            mean.is_finite().then_some(mean)
        });
        let heading = if kind == SceneKind::PanoramicPlanarMotion {
            heading
        } else {
            None
        };
        println!(
            "| {name} | {kind:?} | {outliers} | {:?} | {}/{} | {precision:.3} | {recall:.3} | {} | {} | {} | {} | {ms:.2} |",
            v.outcome,
            v.n_inliers(),
            scene.len() - scene.n_outliers(),
            fmt(rot),
            fmt(dir),
            fmt(heading),
            fmt(model_err),
        );
    }
    println!(
        "\nThe eight-point verifier on the planar scene should say Planar: F is not determined there."
    );
}
