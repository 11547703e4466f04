//! # topomap-sim
//!
//! Synthetic worlds for topomap: a building described as data, rendered into panoramas and pinhole
//! views with ground truth, a robot that drives in it, and a landmark-level scene generator for scale
//! tests where rendering would be too slow.
//!
//! ```text
//! FloorPlan (rooms, doors; JSON or FloorPlan::office())
//!    ├─▶ World (textures, posters, people, lighting) ──render(pose, camera)──▶ GrayImage + truth
//!    ├─▶ Robot (pose, odometry noise, collisions) ◀── motion commands from a navigator
//!    ├─▶ shortest collision-free path through the doors (for path-length ratios)
//!    └─▶ LandmarkScene (3-D points with synthetic descriptors) ──observe(pose)──▶ FeatureSet
//! ```
//!
//! ## Conventions
//! - World frame: x east, y north, z up; metres; the floor is `z = 0`, the ceiling
//!   `z = wall_height`.
//! - A robot pose ([`pose::Pose2`]) is `(x, y, θ)` with θ in radians counter-clockwise from +x.
//! - The camera frame is the project's: x right, y down, z forward (forward = θ). Cylindrical
//!   panoramas use the same frame: column azimuth grows to the right (clockwise from above) and
//!   azimuth 0 is forward, matching `topomap_geometry::camera::Cylindrical`.
//! - Ground-truth relative poses follow `topomap_traits::RelativePose`: `X_B = R·X_A + t`.
//! - Every random choice takes a seed; the same plan, parameters and seed render bit-identical
//!   images with any thread count.
#![deny(missing_docs)]

pub mod covis;
pub mod drive;
pub mod floorplan;
pub mod generate;
pub mod landmarks;
pub mod paths;
pub mod pose;
pub mod render;
pub mod robot;
pub mod survey;
pub mod texture;
pub mod world;
