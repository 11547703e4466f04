//! Integration tests of the renderer: determinism across thread counts, geometry against analytic
//! values, SIFT richness in every room and two-view matching as the papers need it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::OnceLock;
use std::time::Instant;

use nalgebra::{Point2, Point3};
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::{Pose2, wrap_angle};
use topomap_sim::render::{RenderParams, Surface, View, default_panorama};
use topomap_sim::world::{Lighting, Person, Scene, World, WorldParams};
use topomap_traits::{
    CameraModel, Correspondences, ErrorKind, FeatureExtractor, FeatureSet, HasErrorKind,
    MatchParams, Matcher, Verifier,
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

fn truth() -> RenderParams {
    RenderParams {
        ground_truth: true,
        ..RenderParams::default()
    }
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

fn write_pgm(path: &str, v: &View) {
    let img = &v.image;
    let mut bytes = format!("P5\n{} {}\n255\n", img.width(), img.height()).into_bytes();
    bytes.extend(img.pixels().iter().map(|&p| (p * 255.0).round() as u8));
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn same_seed_and_pose_render_bit_identical_images_with_any_thread_count() {
    let pose = Pose2::new(9.0, 1.0, 0.4);
    let scene = Scene {
        people: vec![Person::new([10.0, 1.2], 3)],
        lighting: Lighting {
            noise_sigma: 0.02,
            noise_seed: 5,
            ..Lighting::default()
        },
    };
    let run = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| render(pose, &scene, &RenderParams::default()))
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.image.pixels(), two.image.pixels());
    assert_eq!(one, run(1));
    // A second world from the same plan renders the same image.
    let w2 = World::new(&FloorPlan::office(), &WorldParams::default()).unwrap();
    let again = w2
        .render(
            &pose,
            &default_panorama().unwrap(),
            &scene,
            &RenderParams::default(),
        )
        .unwrap();
    assert_eq!(again.image.pixels(), one.image.pixels());
    // A different plan seed renders different pictures.
    let mut plan = FloorPlan::office();
    plan.seed += 1;
    let w3 = World::new(&plan, &WorldParams::default()).unwrap();
    let other = w3
        .render(
            &pose,
            &default_panorama().unwrap(),
            &scene,
            &RenderParams::default(),
        )
        .unwrap();
    assert_ne!(other.image.pixels(), one.image.pixels());
    assert!(one.image.wraps_horizontally());
}

#[test]
fn depth_at_the_horizon_matches_the_distance_to_known_walls_and_through_doors() {
    // Office N1 is [0, 6] × [2, 7]; a door at x = 3 in its south wall, and one below it in the
    // corridor's south wall into S1 (y = −5).
    let v = render(Pose2::new(3.0, 4.5, 0.0), &Scene::default(), &truth());
    let cam = default_panorama().unwrap();
    let w = cam.width() as usize;
    let depth = v.depth.as_ref().unwrap();
    let surf = v.surfaces.as_ref().unwrap();
    let cy = cam.params().cy;
    // Azimuth 0 is forward (east), 256 right (south), 512 behind (west), 768 left (north).
    let row_near_horizon = cy.round() as usize; // 128: elevation −0.5 px ≈ 0 for the depth
    let el = (row_near_horizon as f64 - cy) / cam.params().focal_v;
    for (col, horizontal) in [(0usize, 3.0), (256, 9.5), (512, 3.0), (768, 2.5)] {
        let want = horizontal * (1.0 + el * el).sqrt();
        let got = f64::from(depth[row_near_horizon * w + col]);
        assert!((got - want).abs() < 1e-3, "column {col}: {got} vs {want}");
    }
    assert!(matches!(
        surf[row_near_horizon * w + 256],
        Surface::Wall { room: 4, .. } | Surface::Poster { .. }
    ));
    // The wall/floor boundary of the east wall (3 m ahead): z = 0 at elevation 1.2/3.
    let boundary = cy + cam.params().focal_v * 1.2 / 3.0;
    let above = surf[(boundary.floor() as usize - 1) * w];
    let below = surf[(boundary.ceil() as usize + 1) * w];
    assert!(matches!(above, Surface::Wall { room: 1, .. }), "{above:?}");
    assert_eq!(below, Surface::Floor { room: 1 });
    // Ceiling boundary: z = 2.6 at elevation −1.4/3.
    let top = cy - cam.params().focal_v * 1.4 / 3.0;
    assert!(matches!(
        surf[(top.ceil() as usize + 1) * w],
        Surface::Wall { room: 1, .. }
    ));
    assert_eq!(
        surf[(top.floor() as usize - 1) * w],
        Surface::Ceiling { room: 1 }
    );
}

#[test]
fn posters_appear_where_the_camera_projects_them() {
    let world = office();
    let pose = Pose2::new(3.2, 4.3, 0.7);
    let v = render(pose, &Scene::default(), &truth());
    let cam = default_panorama().unwrap();
    let surf = v.surfaces.as_ref().unwrap();
    let mut checked = 0;
    for (i, p) in world
        .posters()
        .iter()
        .enumerate()
        .filter(|(_, p)| p.room == 1)
    {
        let c = p.centre(world.plan()).unwrap();
        let x = pose.world_to_camera(&Point3::new(c[0], c[1], c[2]), 1.2);
        let q = cam.project(&x).unwrap();
        let (col, row) = (q.x.round() as usize % 1024, q.y.round() as usize);
        assert!(row < 256);
        assert_eq!(
            surf[row * 1024 + col],
            Surface::Poster { index: i },
            "poster {i}"
        );
        checked += 1;
    }
    assert!(checked >= 6, "{checked}");
}

#[test]
fn a_person_in_front_hides_what_is_behind_and_nothing_else() {
    let pose = Pose2::new(3.0, 4.5, 0.0);
    let person = Person::new([4.0, 4.5], 11);
    let scene = Scene {
        people: vec![person],
        ..Scene::default()
    };
    let with = render(pose, &scene, &truth());
    let without = render(pose, &Scene::default(), &truth());
    let (d, s) = (
        with.depth.as_ref().unwrap(),
        with.surfaces.as_ref().unwrap(),
    );
    assert_eq!(s[128 * 1024], Surface::Person { index: 0 });
    let el = (128.0 - 127.5) / (1024.0 / std::f64::consts::TAU);
    assert!((f64::from(d[128 * 1024]) - 0.75 * (1.0f64 + el * el).sqrt()).abs() < 1e-3);
    // The person covers ±asin(0.25) ≈ ±14.5° ≈ ±41 columns around column 0; the rest is unchanged.
    for row in 0..256 {
        for col in 50..974 {
            let k = row * 1024 + col;
            assert_eq!(
                with.image.pixels()[k],
                without.image.pixels()[k],
                "({col}, {row})"
            );
        }
    }
    let changed = (0..256)
        .flat_map(|r| (0..30).map(move |c| r * 1024 + c))
        .filter(|&k| with.image.pixels()[k] != without.image.pixels()[k])
        .count();
    assert!(changed > 256 * 25, "{changed}");
}

#[test]
fn sift_finds_hundreds_of_features_in_every_room_of_the_office() {
    let plan = FloorPlan::office();
    let mut counts = Vec::new();
    for (i, r) in plan.rooms.iter().enumerate() {
        let c = r.centre();
        let t = Instant::now();
        let v = render_default(Pose2::new(c[0] + 0.3, c[1] - 0.2, 0.5 * i as f64));
        let render_ms = t.elapsed().as_secs_f64() * 1e3;
        let f = sift(&v);
        println!(
            "room {i} ({}): {} SIFT features (render {render_ms:.0} ms)",
            r.name,
            f.len()
        );
        counts.push(f.len());
        if std::env::var_os("TOPOMAP_SIM_DUMP").is_some() {
            write_pgm(&format!("/tmp/topomap_room{i}.pgm"), &v);
        }
    }
    let mut s = counts.clone();
    s.sort_unstable();
    println!(
        "SIFT features per panorama: min {} median {} max {}",
        s[0],
        s[s.len() / 2],
        s[s.len() - 1]
    );
    assert!(s[0] >= 300, "{counts:?}");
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
fn bad_input_is_an_error_naming_it_never_a_panic() {
    let w = office();
    let cam = default_panorama().unwrap();
    let s = Scene::default();
    let p = RenderParams::default();
    let kind = |pose: Pose2, scene: &Scene, params: &RenderParams| {
        w.render(&pose, &cam, scene, params).unwrap_err()
    };
    assert_eq!(
        kind(Pose2::new(f64::NAN, 1.0, 0.0), &s, &p).kind(),
        ErrorKind::NonFinite
    );
    assert_eq!(
        kind(Pose2::new(1.0, 1.0, f64::INFINITY), &s, &p).kind(),
        ErrorKind::NonFinite
    );
    let e = kind(Pose2::new(30.0, 0.0, 0.0), &s, &p);
    assert!(e.to_string().contains("outside"), "{e}");
    let e = kind(Pose2::new(1.0, 2.0, 0.0), &s, &p);
    assert!(e.to_string().contains("on a wall"), "{e}");
    let e = kind(Pose2::new(0.0, 1.0, 0.0), &s, &p);
    assert!(e.to_string().contains("on a wall"), "{e}");
    let zero = RenderParams {
        supersample: 0,
        ..p
    };
    let e = kind(Pose2::new(1.0, 1.0, 0.0), &s, &zero);
    assert!(e.to_string().contains("supersample"), "{e}");
    let high = RenderParams {
        camera_height: 3.0,
        ..p
    };
    assert!(
        kind(Pose2::new(1.0, 1.0, 0.0), &s, &high)
            .to_string()
            .contains("height")
    );
    let crowd = Scene {
        people: vec![Person::new([1.1, 1.0], 0)],
        ..Scene::default()
    };
    let e = kind(Pose2::new(1.0, 1.0, 0.0), &crowd, &p);
    assert!(e.to_string().contains("person 0"), "{e}");
    let dark = Scene {
        lighting: Lighting {
            gamma: 0.0,
            ..Lighting::default()
        },
        ..Scene::default()
    };
    assert_eq!(
        kind(Pose2::new(1.0, 1.0, 0.0), &dark, &p).kind(),
        ErrorKind::InvalidParameter
    );
    // Standing in a door opening is fine.
    assert!(w.render(&Pose2::new(3.0, 2.0, 0.0), &cam, &s, &p).is_ok());
    // Trace: zero and NaN directions.
    assert!(w.trace([1.0, 1.0, 1.2], [0.0; 3], &s).is_err());
    assert!(w.trace([1.0, 1.0, 1.2], [f64::NAN, 0.0, 1.0], &s).is_err());
    assert!(w.trace([1.0, 1.0, 1.2], [1.0, 0.0, 0.0], &s).is_ok());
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
