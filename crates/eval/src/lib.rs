//! # topomap-eval
//!
//! The fidelity harness: many generated worlds and every real image set with ground truth, run
//! through topomap's default pipeline, measured against the truth, printed as one table
//! (`cargo run --release -p topomap-eval --bin fidelity`). The closed-loop navigation runs in the
//! simulator and the landmark-level scale runs live here too, so that `topomap-sim` stays the
//! world and the robot only.
//!
//! ```text
//! generated worlds (topomap_sim::generate) ─render + covisibility─┐
//! real sets (../shared/data: ZInD, TUM, Strecha, ScanNet) ─load────┤
//!                                     BuildConfig::default() ──────┼─▶ map ─▶ Row ─▶ table
//!               OpenCV's essential-matrix pipeline (anchors venv) ─┘   (false links, recall,
//!                                                                       headings, poses, ARI, LOO)
//! ```
//!
//! Conventions: truth poses are the simulator's (`Pose2`, world x east, y north, θ counter-clockwise)
//! or each set's own, turned into [`RelativePose`](topomap_traits::RelativePose)s `X_B = R·X_A + t`;
//! angles in radians (the table prints degrees for pose errors), distances in metres.
#![deny(missing_docs)]

pub mod anchor;
pub mod collection;
pub mod online;
pub mod real;
pub mod row;
pub mod unrelated;
pub mod worlds;

/// `base` with the fields of the JSON object `patch` replaced (the harness's `--config`), checked.
///
/// Errors: a message naming `patch` when it is not a JSON object of `BuildConfig` fields or the
/// result fails [`BuildConfig::check`](topomap_map::BuildConfig::check).
pub fn patch_config(
    base: &topomap_map::BuildConfig,
    patch: &str,
) -> std::result::Result<topomap_map::BuildConfig, String> {
    let value: serde_json::Value =
        serde_json::from_str(patch).map_err(|e| format!("--config {patch:?} is not JSON: {e}"))?;
    let mut merged = serde_json::to_value(base).map_err(|e| e.to_string())?;
    match (merged.as_object_mut(), value.as_object()) {
        (Some(b), Some(p)) => {
            for (k, v) in p {
                b.insert(k.clone(), v.clone());
            }
        }
        _ => return Err(format!("--config {patch:?} must be a JSON object")),
    }
    let config: topomap_map::BuildConfig =
        serde_json::from_value(merged).map_err(|e| format!("--config {patch:?}: {e}"))?;
    config
        .check()
        .map_err(|e| format!("--config {patch:?}: {e}"))?;
    Ok(config)
}
