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
