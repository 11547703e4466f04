//! `topomap relpose`: the relative pose of two images (no map): SIFT on both with the camera
//! spec, brute-force ratio-test matching, the verifier on bearings or pixels as it needs.
//!
//! Conventions (the issue's): camera frame x right, y down, z forward; a point `X_A` in A's
//! frame is `X_B = R·X_A + t` in B's; `heading_rad` = [`RelativePose::ground_heading`] (the
//! direction from A towards B's centre `C = −Rᵀt` in A's ground plane, counter-clockwise from A's
//! forward axis seen from above, left positive), `yaw_rad` = [`RelativePose::ground_yaw`] (B's
//! forward axis in A's ground plane, same sense). Without a pose (pixel verifiers, degenerate
//! outcomes) they are `null`.

use std::path::PathBuf;

use clap::Args;
use serde_json::{Value, json};
use topomap_brute::BruteForce;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_graph::build::{ImageInput, evaluate_pair};
use topomap_traits::{Error, HasErrorKind, MatchParams, ModelKind, Outcome, RelativePose, Result};

use crate::camera_arg::parse_camera;
use crate::commands::common::extract_one;
use crate::output::Ctx;

/// Options of `topomap relpose`.
#[derive(Debug, Args)]
pub struct RelposeArgs {
    /// Camera SPEC of both images (`cylindrical:f=163`, `pinhole:fx=…,fy=…,cx=…,cy=…`,
    /// `equirect`) or a JSON file with the same fields.
    #[arg(long)]
    pub camera: String,
    /// Image A.
    pub image_a: PathBuf,
    /// Image B.
    pub image_b: PathBuf,
    /// Verifier: auto (five-point for a pinhole camera, planar for panoramas, as `build`),
    /// eight-point, eight-point-essential, planar, homography, five-point.
    #[arg(long, default_value = "auto")]
    pub verifier: String,
    /// Lowe's ratio of the matching.
    #[arg(long, default_value_t = topomap_traits::DEFAULT_RATIO)]
    pub ratio: f32,
    /// Seed of the verification.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The JSON name of an outcome.
pub fn outcome_name(outcome: Option<Outcome>) -> &'static str {
    match outcome {
        Some(Outcome::Verified) => "verified",
        Some(Outcome::Planar) => "planar",
        Some(Outcome::PureRotation) => "pure-rotation",
        Some(Outcome::TooFewInliers) => "too-few-inliers",
        Some(Outcome::Degenerate) => "degenerate",
        None => "too-few-matches",
    }
}

/// The JSON name of a model kind.
pub fn model_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Fundamental => "fundamental",
        ModelKind::Essential => "essential",
        ModelKind::PlanarEssential => "planar-essential",
        ModelKind::Homography => "homography",
        ModelKind::Rotation => "rotation",
    }
}

/// The pose keys of the JSON (`null` without a pose).
pub fn pose_json(pose: Option<&RelativePose>) -> (Value, Value, Value, Value) {
    match pose {
        Some(p) => {
            let m = p.rotation.matrix();
            let rows: Vec<Vec<f64>> = (0..3)
                .map(|r| (0..3).map(|c| m[(r, c)]).collect())
                .collect();
            let t = p.translation.into_inner();
            (
                json!(rows),
                json!([t.x, t.y, t.z]),
                json!(p.ground_yaw()),
                json!(p.ground_heading()),
            )
        }
        None => (Value::Null, Value::Null, Value::Null, Value::Null),
    }
}

/// Runs `topomap relpose`.
pub fn run(args: &RelposeArgs, ctx: &Ctx) -> Result<Value> {
    let spec = parse_camera(&args.camera)?;
    let resolved = topomap_map::config::BuildConfig {
        camera: spec.to_string(),
        verifier: args.verifier.clone(),
        ..Default::default()
    };
    let verifier = topomap_robust::verifier_by_name(resolved.verifier_name()?).map_err(|e| {
        Error::new(
            e.kind(),
            format!(
                "--verifier: {e}; known: auto, {}",
                topomap_robust::VERIFIER_NAMES.join(", ")
            ),
        )
    })?;
    let params = MatchParams {
        ratio: args.ratio,
        ..MatchParams::default()
    };
    params
        .check()
        .map_err(|e| Error::new(e.kind(), format!("--ratio: {}", e.message())))?;
    let sift = SiftExtractor::new(SiftParams::default())?;
    let (fa, ca) = extract_one(&args.image_a, &spec, &sift)?;
    let (fb, cb) = extract_one(&args.image_b, &spec, &sift)?;
    // The map's own pair evaluation (matching, then the verifier on bearings or pixels; too few
    // matches or samples give no verification), without a similarity gate.
    let record = evaluate_pair(
        (0, &ImageInput::with_camera(&fa, ca.as_dyn())),
        (1, &ImageInput::with_camera(&fb, cb.as_dyn())),
        &BruteForce::default(),
        &*verifier,
        &params,
        None,
        args.seed,
    )
    .map_err(|e| {
        Error::new(
            e.kind(),
            format!(
                "verifying {} against {}: {}",
                args.image_a.display(),
                args.image_b.display(),
                e.message()
            ),
        )
    })?;
    let matches = &record.matches;
    let verification = record.verification.as_ref();
    let outcome = verification.map(|v| v.outcome);
    let inliers = verification.map_or(0, |v| v.n_inliers());
    let model = verification.and_then(|v| v.model.as_ref());
    let pose = model.and_then(|m| m.pose.as_ref());
    let (rotation, translation, yaw, heading) = pose_json(pose);
    let value = json!({
        "outcome": outcome_name(outcome),
        "inliers": inliers,
        "rotation": rotation,
        "translation": translation,
        "yaw_rad": yaw,
        "heading_rad": heading,
        "matches": matches.len(),
        "features": [fa.len(), fb.len()],
        "verifier": verifier.name(),
        "model": model.map(|m| model_name(m.kind)),
    });
    ctx.say(format!(
        "{}: {} of {} matches are inliers ({} and {} features)",
        outcome_name(outcome),
        inliers,
        matches.len(),
        fa.len(),
        fb.len()
    ));
    match pose {
        Some(p) => {
            ctx.say(format!(
                "heading to B {:+.4} rad ({:+.1}°, left positive), yaw of B {:+.4} rad ({:+.1}°)",
                p.ground_heading(),
                p.ground_heading().to_degrees(),
                p.ground_yaw(),
                p.ground_yaw().to_degrees()
            ));
            let t = p.translation.into_inner();
            ctx.say(format!(
                "t = [{:+.4}, {:+.4}, {:+.4}] (unit, in B's frame)",
                t.x, t.y, t.z
            ));
        }
        None => ctx.say("no relative pose"),
    }
    Ok(value)
}
