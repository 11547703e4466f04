//! The landmark-level scene generator's observations through a real matcher: nearby poses match to
//! the right landmark ids, and rooms with the same poster set alias (moved here from `topomap-sim`,
//! which does not depend on the backends).
#![allow(clippy::unwrap_used)] // test fixtures fail loudly

use topomap_brute::BruteForce;
use topomap_geometry::camera::{Cylindrical, CylindricalParams};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::landmarks::{LandmarkParams, LandmarkScene, ObserveParams};
use topomap_sim::pose::Pose2;
use topomap_traits::{MatchParams, Matcher};

const HEIGHT: f64 = 1.2;

fn scene() -> LandmarkScene {
    LandmarkScene::generate(&FloorPlan::office(), &LandmarkParams::default(), 7).unwrap()
}

fn panorama() -> Cylindrical {
    Cylindrical::new(CylindricalParams::default()).unwrap()
}

#[test]
fn nearby_poses_share_landmarks_and_match_to_the_right_ids() {
    let scene = scene();
    let camera = panorama();
    let params = ObserveParams::default();
    let a = Pose2::new(8.0, 4.0, 0.2);
    let b = Pose2::new(8.4, 4.3, 0.5);
    let oa = scene.observe(&a, &camera, HEIGHT, &params, 1).unwrap();
    let ob = scene.observe(&b, &camera, HEIGHT, &params, 2).unwrap();
    let shared = oa
        .landmarks
        .iter()
        .filter(|id| ob.landmarks.binary_search(id).is_ok())
        .count();
    assert!(
        shared > 150,
        "{shared} of {} / {}",
        oa.landmarks.len(),
        ob.landmarks.len()
    );
    let matches = BruteForce::new()
        .match_descriptors(
            oa.features.descriptors(),
            ob.features.descriptors(),
            &MatchParams::default(),
        )
        .unwrap();
    let correct = matches
        .iter()
        .filter(|m| oa.landmarks[m.query as usize] == ob.landmarks[m.train as usize])
        .count();
    println!(
        "{} features, {shared} shared, {} matches, {correct} correct",
        oa.landmarks.len(),
        matches.len()
    );
    assert!(
        correct as f64 >= 0.8 * shared as f64,
        "{correct} of {shared}"
    );
    assert!(
        correct as f64 >= 0.97 * matches.len() as f64,
        "{correct} of {}",
        matches.len()
    );
}

#[test]
fn rooms_with_the_same_poster_set_alias() {
    let scene = scene();
    let camera = panorama();
    let params = ObserveParams::default();
    // N1 (room 1) and S3 (room 6) share poster set 1; N2 (room 2) has its own.
    let lm = scene.landmarks();
    let n1: Vec<_> = lm
        .iter()
        .filter(|l| l.room == 1 && l.poster.is_some())
        .collect();
    let s3: Vec<_> = lm
        .iter()
        .filter(|l| l.room == 6 && l.poster.is_some())
        .collect();
    assert_eq!(n1.len(), s3.len());
    assert!(
        n1.iter()
            .zip(&s3)
            .all(|(a, b)| a.descriptor == b.descriptor && a.poster == b.poster)
    );
    assert!(n1.iter().zip(&s3).all(|(a, b)| a.position != b.position));
    let matches = |p: Pose2, q: Pose2| {
        let oa = scene.observe(&p, &camera, HEIGHT, &params, 1).unwrap();
        let ob = scene.observe(&q, &camera, HEIGHT, &params, 2).unwrap();
        BruteForce::new()
            .match_descriptors(
                oa.features.descriptors(),
                ob.features.descriptors(),
                &MatchParams::default(),
            )
            .unwrap()
            .len()
    };
    let alias = matches(Pose2::new(3.0, 4.5, 0.0), Pose2::new(15.0, -2.5, 0.0));
    let other = matches(Pose2::new(3.0, 4.5, 0.0), Pose2::new(9.0, 4.5, 0.0));
    println!("N1–S3 matches {alias}, N1–N2 matches {other}");
    assert!(alias > 40 && alias > 5 * other.max(1), "{alias} vs {other}");
}
