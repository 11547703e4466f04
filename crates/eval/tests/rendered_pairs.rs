//! Two-view matching on rendered panoramas of the office, as the papers need it: nearby panoramas
//! verify with the right heading, lighting changes and people leave a matching pair, heading errors
//! are small, and the rooms with the same posters do not verify (moved here from `topomap-sim`,
//! which does not depend on the matchers and verifiers).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::OnceLock;

use nalgebra::Point2;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::{Pose2, wrap_angle};
use topomap_sim::render::{RenderParams, View, default_panorama};
use topomap_sim::world::{Lighting, Person, Scene, World, WorldParams};
use topomap_traits::{
    Correspondences, FeatureExtractor, FeatureSet, MatchParams, Matcher, Verifier,
};

fn office() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| World::new(&FloorPlan::office(), &WorldParams::default()).unwrap())
}

fn render(pose: Pose2, scene: &Scene, params: &RenderParams) -> View {
    office()
        .render(&pose, &default_panorama().unwrap(), scene, params)
        .unwrap()
}

fn render_default(pose: Pose2) -> View {
    render(pose, &Scene::default(), &RenderParams::default())
}

fn sift(v: &View) -> FeatureSet {
    SiftExtractor::new(SiftParams::default())
        .unwrap()
        .extract(&v.image)
        .unwrap()
}

/// Raw ratio-test matches, planar-verifier inliers and the estimated heading.
fn match_pair(a: &FeatureSet, b: &FeatureSet) -> (usize, usize, Option<f64>) {
    let m = topomap_brute::BruteForce::new()
        .match_descriptors(a.descriptors(), b.descriptors(), &MatchParams::default())
        .unwrap();
    let cam = default_panorama().unwrap();
    let px = |f: &FeatureSet, i: u32| {
        let k = f.keypoints()[i as usize];
        Point2::new(f64::from(k.x), f64::from(k.y))
    };
    let pa: Vec<_> = m.iter().map(|m| px(a, m.query)).collect();
    let pb: Vec<_> = m.iter().map(|m| px(b, m.train)).collect();
    if m.len() < 8 {
        return (m.len(), 0, None);
    }
    let c = Correspondences::from_cameras(&cam, &cam, pa, pb).unwrap();
    let v = topomap_robust::verifier::planar().verify(&c, 7).unwrap();
    let heading = v.model.as_ref().and_then(|m| m.ground_heading());
    (m.len(), v.n_inliers(), heading)
}

#[test]
fn panoramas_one_metre_apart_match_with_the_right_heading_and_aliased_rooms_do_not_verify() {
    let a = Pose2::new(2.5, 4.0, 0.2);
    let b = Pose2::new(3.3, 4.6, -0.1);
    assert!((a.distance(&b) - 1.0).abs() < 1e-12);
    let (fa, fb) = (sift(&render_default(a)), sift(&render_default(b)));
    let (raw, inliers, heading) = match_pair(&fa, &fb);
    let want = a.relative_pose_to(&b).unwrap().ground_heading();
    let err = wrap_angle(heading.unwrap() - want).abs();
    println!(
        "same room 1 m: {raw} raw matches, {inliers} planar inliers, heading error {err:.4} rad"
    );
    assert!(inliers >= 60, "{inliers}");
    assert!(err < 0.1, "{err}");

    // N1 vs S3 (shared posters) and N1 vs N2 (different posters), similar spots in each room.
    let s3 = sift(&render_default(Pose2::new(15.0, -2.5, 1.0)));
    let n2 = sift(&render_default(Pose2::new(9.0, 4.5, 1.0)));
    let (raw13, in13, _) = match_pair(&fa, &s3);
    let (raw12, in12, _) = match_pair(&fa, &n2);
    println!("N1-S3: {raw13} raw, {in13} inliers; N1-N2: {raw12} raw, {in12} inliers");
    assert!(raw13 > 2 * raw12, "{raw13} vs {raw12}");
    assert!(in13 * 3 < inliers, "{in13} vs {inliers}");
}

#[test]
fn lighting_changes_and_people_still_leave_a_matching_pair() {
    let a = Pose2::new(8.0, 4.0, 0.0);
    let b = Pose2::new(8.9, 4.4, 0.3);
    let scene = Scene {
        people: vec![Person::new([9.5, 4.0], 1), Person::new([8.4, 5.1], 2)],
        lighting: Lighting {
            gain: 0.75,
            gamma: 1.3,
            contrast: 1.1,
            noise_sigma: 0.01,
            noise_seed: 9,
            ..Lighting::default()
        },
    };
    let fa = sift(&render_default(a));
    let fb = sift(&render(b, &scene, &RenderParams::default()));
    let (raw, inliers, heading) = match_pair(&fa, &fb);
    let want = a.relative_pose_to(&b).unwrap().ground_heading();
    let err = wrap_angle(heading.unwrap() - want).abs();
    println!("lighting + 2 people: {raw} raw, {inliers} inliers, heading error {err:.4} rad");
    assert!(inliers >= 30, "{inliers}");
    assert!(err < 0.15, "{err}");
}

#[test]
fn heading_errors_on_pairs_half_a_metre_to_three_metres_apart_are_small() {
    use rand::{Rng, SeedableRng};
    let plan = FloorPlan::office();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let mut errors = Vec::new();
    let mut by_distance: Vec<(f64, f64, usize)> = Vec::new();
    for room in 0..plan.rooms.len() {
        let r = &plan.rooms[room];
        for &dist in &[0.5, 1.0, 2.0, 3.0] {
            // A pair inside the room, 0.4 m from the walls, random headings.
            let (a, b) = loop {
                let pick = |rng: &mut rand_chacha::ChaCha8Rng| {
                    [
                        rng.random_range(r.min[0] + 0.4..r.max[0] - 0.4),
                        rng.random_range(r.min[1] + 0.4..r.max[1] - 0.4),
                    ]
                };
                let p = pick(&mut rng);
                let dir: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let q = [p[0] + dist * dir.cos(), p[1] + dist * dir.sin()];
                if r.contains_with_margin(q, 0.4) {
                    let ta: f64 = rng.random_range(-3.1..3.1);
                    let tb = ta + rng.random_range(-0.5..0.5);
                    break (Pose2::new(p[0], p[1], ta), Pose2::new(q[0], q[1], tb));
                }
            };
            let (_, inliers, heading) =
                match_pair(&sift(&render_default(a)), &sift(&render_default(b)));
            let want = a.relative_pose_to(&b).unwrap().ground_heading();
            let err = heading.map_or(std::f64::consts::PI, |h| wrap_angle(h - want).abs());
            errors.push(err);
            by_distance.push((dist, err, inliers));
        }
    }
    for (d, e, n) in &by_distance {
        println!("pair {d:.1} m: heading error {e:.4} rad, {n} inliers");
    }
    let mut s = errors.clone();
    s.sort_by(f64::total_cmp);
    let rms = (s.iter().map(|e| e * e).sum::<f64>() / s.len() as f64).sqrt();
    println!(
        "heading error over {} pairs 0.5–3 m: median {:.4} p90 {:.4} max {:.4} rms {:.4} rad",
        s.len(),
        s[s.len() / 2],
        s[s.len() * 9 / 10],
        s[s.len() - 1],
        rms
    );
    assert!(s[s.len() / 2] < 0.05, "{s:?}");
    assert!(s[s.len() * 9 / 10] < 0.1, "{s:?}");
}

#[test]
fn aliased_rooms_give_more_raw_matches_than_unrelated_rooms_but_far_fewer_inliers_than_one_room() {
    let n1 = [(2.0, 3.5, 0.0), (4.0, 5.5, 1.0), (3.0, 4.5, 2.0)];
    let s3 = [(14.0, -1.5, 0.5), (16.0, -3.5, -2.0), (15.0, -2.5, 3.0)];
    let n2 = [(8.0, 3.5, 0.0), (10.0, 5.5, 1.0), (9.0, 4.5, 2.0)];
    let f = |p: &(f64, f64, f64)| sift(&render_default(Pose2::new(p.0, p.1, p.2)));
    let fa: Vec<_> = n1.iter().map(f).collect();
    let fs: Vec<_> = s3.iter().map(f).collect();
    let fn2: Vec<_> = n2.iter().map(f).collect();
    let all = |xs: &[FeatureSet], same: bool| -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for (i, a) in fa.iter().enumerate() {
            for (j, b) in xs.iter().enumerate() {
                if !(same && j <= i) {
                    let (raw, inliers, _) = match_pair(a, b);
                    out.push((raw, inliers));
                }
            }
        }
        out
    };
    let (alias, other, same) = (all(&fs, false), all(&fn2, false), all(&fa, true));
    println!("N1-S3 (raw, inliers): {alias:?}\nN1-N2: {other:?}\nN1-N1: {same:?}");
    let mean = |v: &[(usize, usize)], k: usize| {
        v.iter()
            .map(|p| if k == 0 { p.0 } else { p.1 })
            .sum::<usize>() as f64
            / v.len() as f64
    };
    assert!(mean(&alias, 0) > 1.5 * mean(&other, 0));
    let worst_alias = alias.iter().map(|p| p.1).max().unwrap();
    let weakest_same = same.iter().map(|p| p.1).min().unwrap();
    assert!(
        2 * worst_alias < weakest_same,
        "{worst_alias} vs {weakest_same}"
    );
}
