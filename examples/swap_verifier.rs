//! # Swapping the verifier: perspective vs panoramic cameras
//!
//! The same places of the simulated office are photographed twice — by a perspective (pinhole)
//! camera and by the default 360° cylindrical panorama — from pairs of robot poses with known
//! ground truth. Each pair's SIFT matches are verified by the four standard verifiers:
//!
//! | verifier | space | model | pose? |
//! |---|---|---|---|
//! | `eight-point` | pixels | fundamental matrix F (+ Huber IRLS) | only with the intrinsics: `E = Kᵀ F K` (pinhole) |
//! | `homography` | pixels | homography H, loose 6 px threshold | no |
//! | `five-point` | bearings | essential matrix E, general 6-DoF motion | yes |
//! | `planar` | bearings | planar-motion essential matrix (4 points, 2 DoF) | yes |
//!
//! and the example prints, per pair, camera and verifier, the inliers, the [`Outcome`] and the
//! error of the estimated heading (direction from A towards B in A's ground plane) and yaw against
//! the truth from `topomap_sim::pose::Pose2::relative_pose_to`; then a summary per camera and
//! verifier. One pair is a pure rotation (no baseline) and one looks at a single wall (a planar
//! scene for the pinhole camera): the verifiers that detect it say so instead of returning a
//! silently wrong pose.
//!
//! ## When to pick which
//!
//! - **`planar`** — a robot on a flat floor with an upright camera (the navigation paper's
//!   setting). Two degrees of freedom (yaw, heading) from 4 points: the fewest RANSAC samples,
//!   the most robust at high outlier rates, the heading comes straight out. Works on bearings, so
//!   on any calibrated camera; it is the right choice for panoramas, whose wide field of view
//!   makes the 2-DoF problem well conditioned. Wrong when the camera tilts or the motion is not
//!   planar (hand-held cameras, drones).
//! - **`five-point`** — a calibrated camera with general motion. Works on bearings (pinhole or
//!   panorama), gives the full rotation and translation direction, names pure rotations and (on
//!   perspective views) planar scenes. The image-collections paper's pose solver. With a narrow
//!   field of view and small baselines rotation and translation are hard to tell apart, so its
//!   heading is noisier there than the planar solver's.
//! - **`eight-point`** — uncalibrated perspective images (intrinsics unknown): the pruning and
//!   hierarchical-map papers' edge test. F says "these views are related by a rigid motion" but
//!   gives a pose only when the intrinsics are known. It does not apply to panoramas: their pixels
//!   are not a perspective projection and epipolar curves are not lines, so F fits only part of
//!   the true matches (here roughly 55–90 % of what the bearing verifiers find) and still says
//!   `Verified` — a count, not a pose.
//! - **`homography`** — the image-collections paper's loose place test, and the right model when
//!   F/E are not determined (a single plane, or a rotation without baseline). Perspective pixels
//!   only; no pose here.
//!
//! In short: bearings verifiers for calibrated cameras (always for panoramas), `planar` when the
//! motion is planar, pixel verifiers only for perspective images without calibration.
//!
//! Run: `cargo run --release -p topomap --example swap_verifier [-- --seed N]` (a few seconds).

use std::f64::consts::FRAC_PI_2;
use std::process::ExitCode;

use nalgebra::{Matrix3, Point2};
use topomap::geometry::pose::pose_from_essential;
use topomap::prelude::*;
use topomap::sim::floorplan::FloorPlan;
use topomap::sim::pose::Pose2;
use topomap::sim::render::{RenderParams, default_panorama};
use topomap::sim::world::{Scene, World, WorldParams};
use topomap::traits::wrap_angle;

/// The verifiers compared, by registry name.
const VERIFIERS: [&str; 4] = ["eight-point", "homography", "five-point", "planar"];

/// A pair of robot poses and what it shows.
struct Place {
    what: &'static str,
    a: Pose2,
    b: Pose2,
}

/// The pairs: sideways, diagonal, backward and forward motion (the pinhole camera facing a room
/// corner or along the corridor, so that it sees more than one plane), a pure rotation, a single
/// wall.
fn places() -> Vec<Place> {
    let p = Pose2::new;
    vec![
        Place {
            what: "office N2, sideways, facing the north-east corner",
            a: p(8.0, 4.0, 0.64),
            b: p(8.6, 3.4, 0.84),
        },
        Place {
            what: "office S1, diagonal step towards the south-west corner",
            a: p(4.5, -1.5, -2.3),
            b: p(3.8, -2.1, -2.55),
        },
        Place {
            what: "office N1, step back from the north-west corner",
            a: p(2.0, 5.0, 2.36),
            b: p(2.7, 4.4, 2.51),
        },
        Place {
            what: "corridor, forward along it",
            a: p(5.0, 1.0, 0.0),
            b: p(6.2, 1.2, 0.1),
        },
        Place {
            what: "office S2, turning on the spot (no baseline)",
            a: p(9.0, -2.0, -FRAC_PI_2),
            b: p(9.0, -2.0, -FRAC_PI_2 + 0.35),
        },
        Place {
            what: "office N2, 1.2 m in front of a wall (one plane)",
            a: p(8.7, 5.8, FRAC_PI_2),
            b: p(9.3, 5.8, FRAC_PI_2 + 0.05),
        },
    ]
}

/// What one verifier found on one pair.
struct Row {
    camera: &'static str,
    verifier: &'static str,
    inliers: usize,
    outcome: Option<Outcome>,
    /// (heading error, yaw error), radians, when a pose and the truth exist.
    errors: Option<(f64, f64)>,
    note: &'static str,
}

/// The pose of a verification: its own (essential models), or from F and the pinhole's
/// intrinsics (`E = Kᵀ F K`, decomposed by cheirality on the inliers).
fn pose_of(
    v: &Verification,
    data: &Correspondences,
    k: Option<&Matrix3<f64>>,
) -> Option<RelativePose> {
    let model = v.model.as_ref()?;
    match (model.kind, k) {
        (ModelKind::Essential | ModelKind::PlanarEssential, _) => model.pose,
        (ModelKind::Fundamental, Some(k)) => {
            let e = k.transpose() * model.matrix * k;
            let (a, b) = data.bearings()?;
            let inliers: Vec<usize> = (0..v.inliers.len()).filter(|&i| v.inliers[i]).collect();
            pose_from_essential(&e, a, b, &inliers).map(|(p, _)| p)
        }
        _ => None,
    }
}

/// Renders both views with `camera`, matches them and runs every verifier.
#[allow(clippy::too_many_arguments)]
fn compare(
    world: &World,
    sift: &SiftExtractor,
    camera: &dyn CameraModel,
    camera_name: &'static str,
    k: Option<&Matrix3<f64>>,
    place: &Place,
    seed: u64,
) -> Result<(usize, Vec<Row>)> {
    let params = RenderParams::default();
    let fa = sift.extract(
        &world
            .render(&place.a, camera, &Scene::default(), &params)?
            .image,
    )?;
    let fb = sift.extract(
        &world
            .render(&place.b, camera, &Scene::default(), &params)?
            .image,
    )?;
    let matches = BruteForce::default().match_descriptors(
        fa.descriptors(),
        fb.descriptors(),
        &MatchParams::default(),
    )?;
    let (mut pa, mut pb) = (Vec::new(), Vec::new());
    for m in &matches {
        if let (Some(a), Some(b)) = (
            fa.keypoints().get(m.query as usize),
            fb.keypoints().get(m.train as usize),
        ) {
            pa.push(Point2::new(f64::from(a.x), f64::from(a.y)));
            pb.push(Point2::new(f64::from(b.x), f64::from(b.y)));
        }
    }
    let data = Correspondences::from_cameras(camera, camera, pa, pb)?;
    let truth = place.a.relative_pose_to(&place.b);
    let mut rows = Vec::new();
    for name in VERIFIERS {
        let verifier = verifier_by_name(name)?;
        let mut row = Row {
            camera: camera_name,
            verifier: name,
            inliers: 0,
            outcome: None,
            errors: None,
            note: "",
        };
        match verifier.verify(&data, seed) {
            Ok(v) => {
                row.inliers = v.n_inliers();
                row.outcome = Some(v.outcome);
                match (pose_of(&v, &data, k), truth) {
                    (Some(p), Some(t)) => {
                        row.errors = Some((
                            wrap_angle(p.ground_heading() - t.ground_heading()).abs(),
                            wrap_angle(p.ground_yaw() - t.ground_yaw()).abs(),
                        ));
                        if v.model
                            .as_ref()
                            .is_some_and(|m| m.kind == ModelKind::Fundamental)
                        {
                            row.note = "pose from F with K";
                        }
                    }
                    (Some(_), None) => row.note = "no baseline: no true heading",
                    (None, _) => {
                        row.note = match v.model.as_ref().map(|m| m.kind) {
                            Some(ModelKind::Homography) => "H: no pose",
                            Some(ModelKind::Fundamental) => {
                                "F: no intrinsics matrix for a panorama"
                            }
                            _ => "no pose",
                        }
                    }
                }
            }
            Err(e) if e.kind() == ErrorKind::TooFewSamples => row.note = "too few matches",
            Err(e) => return Err(e),
        }
        rows.push(row);
    }
    Ok((matches.len(), rows))
}

fn deg(x: f64) -> f64 {
    x.to_degrees()
}

fn run(seed: u64) -> Result<()> {
    let world = World::new(&FloorPlan::office(), &WorldParams::default())?;
    let sift = SiftExtractor::new(SiftParams::default())?;
    // A 640×480 perspective camera with a 77° horizontal field of view, and its intrinsics.
    let pinhole = Pinhole::new(PinholeParams {
        fx: 400.0,
        fy: 400.0,
        ..PinholeParams::default()
    })?;
    let pp = pinhole.params();
    let k = Matrix3::new(pp.fx, 0.0, pp.cx, 0.0, pp.fy, pp.cy, 0.0, 0.0, 1.0);
    let panorama = default_panorama()?;
    let mut all = Vec::new();
    for (i, place) in places().iter().enumerate() {
        let (a, b) = (&place.a, &place.b);
        let truth = a.relative_pose_to(b);
        println!(
            "\npair {i}: {} — A ({:.1}, {:.1}, {:.0}°) → B ({:.1}, {:.1}, {:.0}°), {:.2} m; true heading {}, yaw {:.1}°",
            place.what,
            a.x,
            a.y,
            deg(a.theta),
            b.x,
            b.y,
            deg(b.theta),
            a.distance(b),
            truth.map_or("—".to_string(), |t| format!(
                "{:.1}°",
                deg(t.ground_heading())
            )),
            deg(wrap_angle(b.theta - a.theta)),
        );
        println!(
            "  camera     verifier     matches  inliers  outcome         heading err  yaw err"
        );
        for (camera, name, kk) in [
            (&pinhole as &dyn CameraModel, "pinhole", Some(&k)),
            (&panorama as &dyn CameraModel, "panorama", None),
        ] {
            let (n, rows) = compare(&world, &sift, camera, name, kk, place, seed)?;
            for r in rows {
                let outcome = r.outcome.map_or("—".to_string(), |o| format!("{o:?}"));
                let errors = r.errors.map_or(format!("{:>21}", "—"), |(h, y)| {
                    format!("{:>10.2}° {:>8.2}°", deg(h), deg(y))
                });
                println!(
                    "  {:<9}  {:<11}  {n:>7}  {:>7}  {outcome:<14}  {errors}  {}",
                    r.camera, r.verifier, r.inliers, r.note
                );
                all.push(r);
            }
        }
    }
    println!(
        "\nsummary: pairs Verified, and the median heading / yaw error over the Verified pairs with a pose"
    );
    for camera in ["pinhole", "panorama"] {
        for verifier in VERIFIERS {
            let rows: Vec<&Row> = all
                .iter()
                .filter(|r| r.camera == camera && r.verifier == verifier)
                .collect();
            let verified: Vec<&&Row> = rows
                .iter()
                .filter(|r| r.outcome == Some(Outcome::Verified))
                .collect();
            let mut h: Vec<f64> = verified
                .iter()
                .filter_map(|r| r.errors.map(|e| e.0))
                .collect();
            let mut y: Vec<f64> = verified
                .iter()
                .filter_map(|r| r.errors.map(|e| e.1))
                .collect();
            h.sort_by(f64::total_cmp);
            y.sort_by(f64::total_cmp);
            let median = |v: &[f64]| {
                v.get(v.len() / 2)
                    .map_or("—".to_string(), |x| format!("{:.2}°", deg(*x)))
            };
            println!(
                "  {camera:<9} {verifier:<11} {}/{} Verified  heading {:>7}  yaw {:>7}  ({} with a pose)",
                verified.len(),
                rows.len(),
                median(&h),
                median(&y),
                h.len()
            );
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let mut seed = 1u64;
    while let Some(flag) = args.next() {
        match (flag.as_str(), args.next()) {
            ("--seed", Some(v)) => match v.parse() {
                Ok(s) => seed = s,
                Err(_) => {
                    eprintln!("error: --seed: `{v}` is not a non-negative integer");
                    return ExitCode::from(2);
                }
            },
            _ => {
                eprintln!(
                    "error: unknown or incomplete flag `{flag}`\nusage: swap_verifier [--seed N]"
                );
                return ExitCode::from(2);
            }
        }
    }
    match run(seed) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
