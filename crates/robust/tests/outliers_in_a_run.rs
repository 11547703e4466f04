//! Outliers that come in a run (a matcher's matches are ordered by keypoint, and keypoints by
//! scale and place, so a wrong region's matches sit together): the five-point verifier still finds
//! the exact pose of noise-free points. With Wald's SPRT evaluating points in the input's order, a
//! good hypothesis whose first points are the run of outliers was rejected, and 135 of these 200
//! verifications returned a pose 5–20° off, still called `verified`.
#![allow(clippy::unwrap_used)]

use nalgebra::{Point2, Point3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_geometry::camera::{Pinhole, PinholeParams};
use topomap_robust::{eight_point_essential, five_point};
use topomap_traits::{CameraModel, Correspondences, Outcome, Verifier};

/// 200 points 4–10 m in front of two 640×480 pinhole cameras (B 1 m right, 0.2 m forward, turned
/// 0.1 rad), the first 30 matches replaced by random pixels.
fn scene(seed: u64) -> (Correspondences, Rotation3<f64>) {
    let cam = Pinhole::new(PinholeParams {
        width: 640,
        height: 480,
        fx: 500.0,
        fy: 500.0,
        cx: 320.0,
        cy: 240.0,
        ..Default::default()
    })
    .unwrap();
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.1);
    let t = -(r * Vector3::new(1.0, 0.0, 0.2));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut pa, mut pb) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        let p = Point3::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(4.0..10.0),
        );
        pa.push(cam.project(&p.coords).unwrap());
        pb.push(cam.project(&(r * p.coords + t)).unwrap());
    }
    for b in pb.iter_mut().take(30) {
        *b = Point2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..480.0));
    }
    (
        Correspondences::from_cameras(&cam, &cam, pa, pb).unwrap(),
        r,
    )
}

#[test]
fn a_run_of_outliers_first_does_not_throw_the_pose_off() {
    for (name, verifier) in [
        ("five-point", Box::new(five_point()) as Box<dyn Verifier>),
        ("eight-point-essential", Box::new(eight_point_essential())),
    ] {
        let mut off = Vec::new();
        for scene_seed in 0..5 {
            let (data, r) = scene(scene_seed);
            for seed in 0..40 {
                let v = verifier.verify(&data, seed).unwrap();
                assert_eq!(v.outcome, Outcome::Verified, "{name}");
                let pose = v.model.unwrap().pose.unwrap();
                let angle = (pose.rotation.inverse() * r).angle();
                // The 30 outliers are not inliers.
                assert!(
                    v.inliers[..30].iter().filter(|&&i| i).count() <= 2,
                    "{name}"
                );
                if angle > 1e-3 {
                    off.push((scene_seed, seed, angle));
                }
            }
        }
        assert!(
            off.is_empty(),
            "{name}: poses off in (scene, seed, rad) {off:?}"
        );
    }
}
