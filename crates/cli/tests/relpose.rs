//! `topomap relpose` on two rendered panoramas 1 m apart: the pose, heading and yaw follow the
//! issue's conventions (checked against the truth from the two poses).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::*;
use topomap_sim::pose::{Pose2, wrap_angle};

#[test]
fn relpose_matches_the_truth_of_two_rendered_poses() {
    let tmp = TempDir::new("relpose");
    let world = office();
    // B is 1 m from A, ahead-left of A's heading.
    let a = Pose2::new(4.0, 0.8, 0.3);
    let b = Pose2::new(4.0 + 0.8, 0.8 + 0.6, -0.5);
    assert!((a.distance(&b) - 1.0).abs() < 1e-12);
    let (pa, pb) = (tmp.path().join("a.png"), tmp.path().join("b.png"));
    render_to(&world, &a, &pa);
    render_to(&world, &b, &pb);
    let truth = a.relative_pose_to(&b).unwrap();
    let heading = wrap_angle(0.6f64.atan2(0.8) - 0.3);
    assert!((truth.ground_heading() - heading).abs() < 1e-12);
    assert!(heading > 0.0, "B is to A's left: positive heading");

    let spec = panorama_spec();
    let v = topomap_json(&["relpose", "--camera", &spec, s(&pa), s(&pb)]);
    for k in [
        "outcome",
        "inliers",
        "rotation",
        "translation",
        "yaw_rad",
        "heading_rad",
    ] {
        assert!(v.get(k).is_some(), "relpose lacks {k}: {v}");
    }
    assert_eq!(v["outcome"], "verified", "{v}");
    assert!(v["inliers"].as_u64().unwrap() >= 30, "{v}");
    let h = v["heading_rad"].as_f64().unwrap();
    let y = v["yaw_rad"].as_f64().unwrap();
    assert!(
        wrap_angle(h - heading).abs() < 0.05,
        "heading {h} vs truth {heading}"
    );
    assert!(wrap_angle(y - (-0.8)).abs() < 0.02, "yaw {y} vs truth -0.8");
    let r = truth.rotation.matrix();
    let rows = v["rotation"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (i, row) in rows.iter().enumerate() {
        let row = row.as_array().unwrap();
        assert_eq!(row.len(), 3);
        for (j, x) in row.iter().enumerate() {
            assert!(
                (x.as_f64().unwrap() - r[(i, j)]).abs() < 0.03,
                "R[{i}][{j}]: {v}"
            );
        }
    }
    let t: Vec<f64> = v["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let tt = truth.translation.into_inner();
    let dot = t[0] * tt.x + t[1] * tt.y + t[2] * tt.z;
    assert!(dot > 0.995, "translation {t:?} vs truth {tt:?}");
    assert!(((t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt() - 1.0).abs() < 1e-9);

    // Swapping the images reverses the yaw.
    let w = topomap_json(&["relpose", "--camera", &spec, s(&pb), s(&pa)]);
    assert!((w["yaw_rad"].as_f64().unwrap() + y).abs() < 0.02, "{w}");

    // A pixel verifier has no pose: null, not made up.
    let hmg = topomap_json(&[
        "relpose",
        "--camera",
        &spec,
        "--verifier",
        "homography",
        s(&pa),
        s(&pb),
    ]);
    for k in ["rotation", "translation", "yaw_rad", "heading_rad"] {
        assert!(hmg[k].is_null(), "{k} should be null: {hmg}");
    }

    // The camera as a JSON file gives the same answer; human text mentions the heading.
    let cam = tmp.path().join("camera.json");
    std::fs::write(
        &cam,
        format!(
            "{{\"model\": \"cylindrical\", \"f\": {}}}",
            1024.0 / std::f64::consts::TAU
        ),
    )
    .unwrap();
    let u = topomap_json(&["relpose", "--camera", s(&cam), s(&pa), s(&pb)]);
    assert_eq!(u["heading_rad"], v["heading_rad"]);
    let out = topomap(&["relpose", "--camera", s(&cam), s(&pa), s(&pb)]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("verified") && text.contains("heading"),
        "{text}"
    );
}
