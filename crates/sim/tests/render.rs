//! Integration tests of the renderer: determinism across thread counts, geometry against analytic
//! values and SIFT richness in every room (two-view matching on rendered pairs is in
//! `topomap-eval`'s `tests/rendered_pairs.rs`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::OnceLock;
use std::time::Instant;

use nalgebra::Point3;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, Surface, View, default_panorama};
use topomap_sim::world::{Lighting, Person, Scene, World, WorldParams};
use topomap_traits::{CameraModel, ErrorKind, FeatureExtractor, FeatureSet, HasErrorKind};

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
