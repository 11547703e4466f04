//! Integration tests of the landmark-level scene generator in the office plan.
#![allow(clippy::unwrap_used)] // test fixtures fail loudly

use nalgebra::{Point3, Vector3};
use topomap_geometry::camera::{Cylindrical, CylindricalParams, Pinhole, PinholeParams};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::landmarks::{LandmarkParams, LandmarkScene, ObserveParams, sample_poses};
use topomap_sim::paths::segments_intersect;
use topomap_sim::pose::Pose2;
use topomap_traits::{CameraModel, ErrorKind, HasErrorKind};

const HEIGHT: f64 = 1.2;

fn scene() -> LandmarkScene {
    LandmarkScene::generate(&FloorPlan::office(), &LandmarkParams::default(), 7).unwrap()
}

fn panorama() -> Cylindrical {
    Cylindrical::new(CylindricalParams::default()).unwrap()
}

fn exact() -> ObserveParams {
    ObserveParams {
        pixel_sigma: 0.0,
        descriptor_sigma: 0.0,
        dropout: 0.0,
        max_features: usize::MAX,
        ..Default::default()
    }
}

fn camera_dir(pose: &Pose2, p: [f64; 3]) -> Vector3<f64> {
    pose.world_to_camera(&Point3::new(p[0], p[1], p[2]), HEIGHT)
}

#[test]
fn keypoints_are_where_the_camera_projects_the_landmark() {
    let scene = scene();
    let pin = Pinhole::new(PinholeParams::default()).unwrap();
    let pano = panorama();
    let cams: [&dyn CameraModel; 2] = [&pano, &pin];
    for camera in cams {
        for pose in [Pose2::new(3.0, 4.5, 0.3), Pose2::new(9.0, 1.0, -2.0)] {
            let obs = scene.observe(&pose, camera, HEIGHT, &exact(), 0).unwrap();
            assert!(obs.features.len() > 30, "{} features", obs.features.len());
            assert!(obs.landmarks.windows(2).all(|w| w[0] < w[1]));
            for (k, (kp, d)) in obs
                .features
                .keypoints()
                .iter()
                .zip(obs.features.descriptors())
                .enumerate()
            {
                let l = &scene.landmarks()[obs.landmarks[k] as usize];
                let px = camera.project(&camera_dir(&pose, l.position)).unwrap();
                assert!(
                    (f64::from(kp.x) - px.x).abs() < 1e-3 && (f64::from(kp.y) - px.y).abs() < 1e-3
                );
                assert!(camera.contains(px));
                assert_eq!(*d, l.descriptor, "no descriptor noise configured");
            }
        }
    }
}

/// Oracle: every observed landmark has a free line of sight (no wall crossed, by brute force
/// over all walls), and every landmark that passes the oracle's tests is observed.
#[test]
fn occluded_landmarks_are_never_observed_and_visible_ones_always_are() {
    let plan = FloorPlan::office();
    let walls = plan.walls();
    let scene = scene();
    let camera = panorama();
    let params = exact();
    let poses = sample_poses(&plan, 60, 0.2, 3).unwrap();
    let mut through_doors = 0;
    for pose in poses
        .iter()
        .chain([Pose2::new(9.0, 2.0, 0.0), Pose2::new(3.0, 0.0, 1.0)].iter())
    {
        let obs = scene.observe(pose, &camera, HEIGHT, &params, 1).unwrap();
        let room = plan.room_at(pose.position()).unwrap();
        let mut expected = Vec::new();
        for (id, l) in scene.landmarks().iter().enumerate() {
            let q = [l.position[0], l.position[1]];
            let v = [q[0] - pose.x, q[1] - pose.y];
            let dist = (v[0] * v[0] + v[1] * v[1] + (l.position[2] - HEIGHT).powi(2)).sqrt();
            let facing = -(v[0] * l.normal[0] + v[1] * l.normal[1]) / dist;
            let blocked = walls
                .iter()
                .any(|w| segments_intersect(pose.position(), q, w.a, w.b));
            let scale = scene.params().feature_size / dist / camera.angular_resolution();
            let inside = camera
                .project(&camera_dir(pose, l.position))
                .is_some_and(|p| camera.contains(p));
            if dist <= params.max_range
                && facing >= params.min_cos_incidence
                && scale >= params.min_scale
                && !blocked
                && inside
            {
                expected.push(id as u32);
            }
        }
        for &id in &obs.landmarks {
            let l = &scene.landmarks()[id as usize];
            let q = [l.position[0], l.position[1]];
            assert!(
                !walls
                    .iter()
                    .any(|w| segments_intersect(pose.position(), q, w.a, w.b)),
                "landmark {id} seen through a wall from {pose:?}"
            );
            if l.room != room {
                through_doors += 1;
            }
        }
        assert_eq!(obs.landmarks, expected, "from {pose:?}");
    }
    assert!(
        through_doors > 100,
        "{through_doors} landmarks seen through doors"
    );
    // From office N3 nothing of office N1 (same side of the corridor) is ever visible.
    let n3 = sample_poses(&plan, 400, 0.2, 9).unwrap();
    for pose in n3.iter().filter(|p| plan.room_at(p.position()) == Some(3)) {
        let obs = scene.observe(pose, &camera, HEIGHT, &params, 1).unwrap();
        assert!(
            obs.landmarks
                .iter()
                .all(|&id| scene.landmarks()[id as usize].room != 1)
        );
    }
}

#[test]
fn same_seed_same_output() {
    let scene = scene();
    let again = scene_clone_check();
    assert_eq!(scene.landmarks(), again.landmarks());
    let camera = panorama();
    let p = Pose2::new(9.0, 1.0, 0.4);
    let params = ObserveParams::default();
    let a = scene.observe(&p, &camera, HEIGHT, &params, 5).unwrap();
    let b = again.observe(&p, &camera, HEIGHT, &params, 5).unwrap();
    assert_eq!(a, b);
    let c = scene.observe(&p, &camera, HEIGHT, &params, 6).unwrap();
    assert_ne!(a, c);
    let other =
        LandmarkScene::generate(&FloorPlan::office(), &LandmarkParams::default(), 8).unwrap();
    assert_ne!(scene.landmarks(), other.landmarks());
}

fn scene_clone_check() -> LandmarkScene {
    scene()
}

#[test]
fn max_features_keeps_the_strongest() {
    let scene = scene();
    let camera = panorama();
    let p = Pose2::new(9.0, 1.0, 0.0);
    let all = scene.observe(&p, &camera, HEIGHT, &exact(), 0).unwrap();
    let few = scene
        .observe(
            &p,
            &camera,
            HEIGHT,
            &ObserveParams {
                max_features: 50,
                ..exact()
            },
            0,
        )
        .unwrap();
    assert_eq!(few.features.len(), 50);
    let weakest_kept = few
        .features
        .keypoints()
        .iter()
        .map(|k| k.response)
        .fold(f32::INFINITY, f32::min);
    let dropped_max = all
        .landmarks
        .iter()
        .zip(all.features.keypoints())
        .filter(|(id, _)| few.landmarks.binary_search(id).is_err())
        .map(|(_, k)| k.response)
        .fold(0.0, f32::max);
    assert!(weakest_kept >= dropped_max);
}

#[test]
fn bad_input_is_an_error() {
    let scene = scene();
    let camera = panorama();
    let ok = ObserveParams::default();
    let kind = |pose: Pose2, h: f64, p: &ObserveParams| {
        scene.observe(&pose, &camera, h, p, 0).unwrap_err().kind()
    };
    assert_eq!(
        kind(Pose2::new(f64::NAN, 1.0, 0.0), HEIGHT, &ok),
        ErrorKind::NonFinite
    );
    assert_eq!(
        kind(Pose2::new(9.0, 1.0, f64::INFINITY), HEIGHT, &ok),
        ErrorKind::NonFinite
    );
    assert_eq!(
        kind(Pose2::new(9.0, 1.0, 0.0), f64::NAN, &ok),
        ErrorKind::NonFinite
    );
    assert_eq!(
        kind(Pose2::new(30.0, 1.0, 0.0), HEIGHT, &ok),
        ErrorKind::InvalidParameter
    );
    assert_eq!(
        kind(Pose2::new(1.0, 2.0, 0.0), HEIGHT, &ok),
        ErrorKind::InvalidParameter
    );
    assert_eq!(
        kind(Pose2::new(9.0, 1.0, 0.0), 3.0, &ok),
        ErrorKind::InvalidParameter
    );
    let bad = ObserveParams { dropout: 1.5, ..ok };
    assert_eq!(
        kind(Pose2::new(9.0, 1.0, 0.0), HEIGHT, &bad),
        ErrorKind::InvalidParameter
    );
    let bad = ObserveParams {
        pixel_sigma: -1.0,
        ..ok
    };
    assert_eq!(
        kind(Pose2::new(9.0, 1.0, 0.0), HEIGHT, &bad),
        ErrorKind::InvalidParameter
    );
    let bad = LandmarkParams {
        density: f64::NAN,
        ..Default::default()
    };
    assert!(LandmarkScene::generate(&FloorPlan::office(), &bad, 0).is_err());
    let mut plan = FloorPlan::office();
    plan.rooms.clear();
    assert!(LandmarkScene::generate(&plan, &LandmarkParams::default(), 0).is_err());
}

/// Not a test of speed (no assertion): prints the time per observation. Run with
/// `cargo test --release -p topomap-sim --test landmarks -- --ignored --nocapture`.
#[test]
#[ignore]
fn report_time_per_observation() {
    let plan = FloorPlan::office();
    let scene = scene();
    let camera = panorama();
    let params = ObserveParams::default();
    let poses = sample_poses(&plan, 20_000, 0.2, 1).unwrap();
    let mut runs = Vec::new();
    let mut features = 0usize;
    for _ in 0..5 {
        let t = std::time::Instant::now();
        for (k, p) in poses.iter().enumerate() {
            features += scene
                .observe(p, &camera, HEIGHT, &params, k as u64)
                .unwrap()
                .features
                .len();
        }
        runs.push(t.elapsed().as_secs_f64() / poses.len() as f64 * 1e6);
    }
    runs.sort_by(f64::total_cmp);
    println!(
        "{} landmarks; µs per observation (5 runs of {}): median {:.1}, min {:.1}, max {:.1}; mean {:.0} features",
        scene.len(),
        poses.len(),
        runs[2],
        runs[0],
        runs[4],
        features as f64 / (5 * poses.len()) as f64
    );
}
