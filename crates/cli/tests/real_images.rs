//! The command line on real images: the TUM RGB-D fr3 sparse sequence (17 hand-held frames,
//! ~1 s apart, pinhole, motion-capture poses) from `../shared/data`. Skipped, with a message,
//! when the folder is absent (a user's clone).
//!
//! Batch build with the five-point verifier, the stored relative poses and `relpose` against the
//! mocap poses, leave-one-out evaluation, localization of a frame left out of the map, and an
//! online build of the same sequence.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::collections::HashMap;

use common::*;
use nalgebra::{Matrix3, Vector3};
use topomap_conformance::data::{TUM_FR3_CAMERA, TumFrame, shared_data, tum_frames};

const DATASET: &str = "tum_fr3_long_office_household_sparse";

fn spec() -> String {
    let (_, _, fx, fy, cx, cy) = TUM_FR3_CAMERA;
    format!("pinhole:fx={fx},fy={fy},cx={cx},cy={cy}")
}

fn frames() -> Option<Vec<TumFrame>> {
    let Some(dir) = shared_data(DATASET) else {
        println!("real_images: skipped, ../shared/data/{DATASET} is absent");
        return None;
    };
    let frames = tum_frames(&dir).unwrap();
    assert!(frames.len() >= 10, "{} frames", frames.len());
    Some(frames)
}

fn name(f: &TumFrame) -> String {
    f.image.file_name().unwrap().to_string_lossy().into_owned()
}

/// Mocap relative pose a → b in the convention (X_b = R·X_a + t): R = R_bᵀ R_a,
/// t = R_bᵀ (c_a − c_b), as a unit direction.
fn truth(a: &TumFrame, b: &TumFrame) -> (Matrix3<f64>, Vector3<f64>) {
    let rb = b.rotation.to_rotation_matrix();
    let r = (rb.inverse() * a.rotation.to_rotation_matrix()).into_inner();
    let t = rb.inverse() * (a.centre - b.centre);
    (r, t.normalize())
}

/// Angle between two rotations, degrees (stable near zero).
fn rotation_error(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let d = (a - b).norm();
    (2.0 * (d / (2.0 * std::f64::consts::SQRT_2)).min(1.0).asin()).to_degrees()
}

fn matrix(v: &serde_json::Value) -> Matrix3<f64> {
    let r: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    Matrix3::from_fn(|i, j| r[i][j])
}

#[test]
fn relpose_of_consecutive_frames_agrees_with_mocap() {
    let Some(frames) = frames() else { return };
    let spec = spec();
    let mut rot = Vec::new();
    let mut dir = Vec::new();
    for w in frames.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let out = topomap_json(&[
            "relpose",
            "--camera",
            &spec,
            "--verifier",
            "five-point",
            a.image.to_str().unwrap(),
            b.image.to_str().unwrap(),
        ]);
        // The five-point verifier reports "planar" when a plane (the desk) carries the inliers;
        // either way the pose is given.
        assert!(
            out["outcome"] == "verified" || out["outcome"] == "planar",
            "{} → {}: {out}",
            name(a),
            name(b)
        );
        let (r, t) = truth(a, b);
        let re = rotation_error(&matrix(&out["rotation"]), &r);
        let te: Vec<f64> = serde_json::from_value(out["translation"].clone()).unwrap();
        let te = Vector3::new(te[0], te[1], te[2]);
        assert!((te.norm() - 1.0).abs() < 1e-9, "{out}");
        let de = te.angle(&t).to_degrees();
        let baseline = (a.centre - b.centre).norm();
        eprintln!(
            "{} → {}: {} inliers, rotation error {re:.2}°, direction error {de:.1}° (baseline {baseline:.3} m)",
            name(a),
            name(b),
            out["inliers"]
        );
        rot.push(re);
        dir.push(de);
    }
    rot.sort_by(f64::total_cmp);
    dir.sort_by(f64::total_cmp);
    let median = |v: &[f64]| v[v.len() / 2];
    eprintln!(
        "rotation error median {:.2}°, max {:.2}°; direction error median {:.1}°, max {:.1}°",
        median(&rot),
        rot[rot.len() - 1],
        median(&dir),
        dir[dir.len() - 1]
    );
    // Measured (2026-12-15): rotation median 0.36°, max 0.67°; direction median 1.2°, max 4.7°.
    assert!(rot[rot.len() - 1] < 2.0, "{rot:?}");
    assert!(median(&dir) < 5.0 && dir[dir.len() - 1] < 15.0, "{dir:?}");
}

#[test]
fn batch_map_localize_and_evaluate_on_real_frames() {
    let Some(frames) = frames() else { return };
    let spec = spec();
    let tmp = TempDir::new("real");
    // The map holds every frame but one; the left-out frame is localized afterwards. The files
    // are linked, not copied.
    let held = frames.len() / 2;
    let images = tmp.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    for (i, f) in frames.iter().enumerate() {
        if i != held {
            std::os::unix::fs::symlink(&f.image, images.join(name(f))).unwrap();
        }
    }
    let map = tmp.path().join("tum.sqlite");
    let b = topomap_json(&[
        "build",
        "--images",
        s(&images),
        "--camera",
        &spec,
        "--map",
        s(&map),
        "--verifier",
        "five-point",
        "--candidates",
        "0",
    ]);
    let n = frames.len() - 1;
    assert_eq!(b["images"], n, "{b}");
    assert_eq!(b["pairs_verified"], n * (n - 1) / 2, "{b}");
    assert!(b["skipped"].as_array().unwrap().is_empty(), "{b}");

    // Consecutive frames of the map are linked (but for at most two gaps); every edge has a
    // positive similarity from more than 8 inliers.
    let kept: Vec<&TumFrame> = frames
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != held)
        .map(|(_, f)| f)
        .collect();
    let by_name: HashMap<String, &TumFrame> = kept.iter().map(|f| (name(f), *f)).collect();
    let edges = topomap_json(&["edges", "--map", s(&map)]);
    let edges = edges["edges"].as_array().unwrap();
    let linked = kept
        .windows(2)
        .filter(|w| {
            let (a, b) = (name(w[0]), name(w[1]));
            edges
                .iter()
                .any(|e| e["a"] == a.as_str() && e["b"] == b.as_str())
        })
        .count();
    assert!(linked + 2 >= kept.len() - 1, "{linked} consecutive links");
    for e in edges {
        assert!(e["similarity"].as_f64().unwrap() > 0.0, "{e}");
        assert!(e["inliers"].as_u64().unwrap() > 8, "{e}");
    }

    // Leave-one-out against a CDS without the node, on the real map.
    let ev = topomap_json(&["evaluate", "--map", s(&map)]);
    let loc = ev["loo_cds"]["localized"].as_u64().unwrap();
    assert_eq!(ev["loo_cds"]["total"], n, "{ev}");
    eprintln!("leave-one-out: {loc}/{n} localized; {ev}");
    assert!(loc as usize + 2 >= n, "{ev}");

    // The held-out frame localizes at a frame taken next to it in time (within two seconds).
    let out = topomap_json(&[
        "localize",
        "--map",
        s(&map),
        "--image",
        frames[held].image.to_str().unwrap(),
    ]);
    let node = out["node"].as_str().unwrap().to_string();
    let at = frames.iter().position(|f| name(f) == node).unwrap();
    eprintln!(
        "held-out frame {held} localized at frame {at} (S = {}, {} inliers)",
        out["similarity"], out["inliers"]
    );
    assert!(at != held && at.abs_diff(held) <= 2, "{out}");
    assert!(by_name.contains_key(&node));
    let dist = (frames[at].centre - frames[held].centre).norm();
    assert!(dist < 0.5, "{dist} m: {out}");
}

#[test]
fn online_build_of_the_real_sequence() {
    let Some(frames) = frames() else { return };
    let dir = shared_data(DATASET).unwrap().join("rgb");
    let tmp = TempDir::new("real-online");
    let map = tmp.path().join("online.sqlite");
    let out = topomap_json(&[
        "build",
        "--online",
        "--images",
        s(&dir),
        "--camera",
        &spec(),
        "--map",
        s(&map),
        "--verifier",
        "five-point",
        "--match-similarity",
        "0.2",
    ]);
    let f = out["frames"].as_array().unwrap();
    assert_eq!(f.len(), frames.len(), "{out}");
    let added = f.iter().filter(|x| x["outcome"] == "added").count();
    eprintln!(
        "online with S ≥ 0.2: {added} of {} frames added",
        frames.len()
    );
    // A hand-held walk along a desk keeps changing the view: more than a few nodes, fewer than
    // the frames (consecutive frames overlap), and every match clears the threshold.
    assert!(added >= 3 && added < frames.len(), "{out}");
    for x in f {
        if x["outcome"] == "matched" {
            assert!(x["similarity"].as_f64().unwrap() >= 0.2, "{x}");
        }
    }
    assert_eq!(out["images"], added, "{out}");
    // Every added node after the first is linked to the previous one: a connected map.
    let edges = topomap_json(&["edges", "--map", s(&map)]);
    assert!(
        edges["edges"].as_array().unwrap().len() + 1 >= added,
        "{edges}"
    );
}
