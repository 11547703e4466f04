//! # topomap-robust
//!
//! Robust estimation for two-view geometry: seeded RANSAC with MSAC scoring, adaptive stopping,
//! early bail-out and local optimization; Huber M-estimation (IRLS); the median-absolute-deviation
//! scale and the dataset-wide σ_global; degeneracy tests; and [`RansacVerifier`], which turns any
//! [`MinimalSolver`](topomap_traits::MinimalSolver) into a [`Verifier`](topomap_traits::Verifier).
//!
//! ```text
//! Correspondences ──ransac(solver, seed)──▶ best model ──irls_huber (8-point)──▶ model
//!     ──residuals, inliers──▶ degeneracy tests (rotation? homography?) ──▶ Verification { outcome }
//! all pairs' Verifications ──sigma_global (MAD)──▶ σ ──survivors(2.5 σ) > 8──▶ edge
//! ```
//!
//! ## Units
//! Thresholds are given in pixels. Solvers on bearings convert them to radians with the
//! correspondences' angular resolution; verifications report residuals in pixels either way.
//!
//! ## Determinism
//! Every random choice comes from a ChaCha8 stream seeded by the caller's seed; the same input and
//! seed give bit-identical output.
//!
//! ```
//! use nalgebra::{Point2, Rotation3, Vector3};
//! use topomap_traits::{Correspondences, Outcome, Verifier};
//!
//! // A planted rotation + translation seen by two ideal cameras (bearings only).
//! let r = Rotation3::from_euler_angles(0.0, 0.2, 0.0);
//! let t = Vector3::new(1.0, 0.0, 0.2);
//! let mut a = Vec::new();
//! let mut b = Vec::new();
//! for i in 0..60 {
//!     let x = Vector3::new((i as f64 * 0.37).sin() * 3.0, (i as f64 * 0.91).cos(), 4.0 + (i % 7) as f64);
//!     a.push(x.normalize());
//!     b.push((r * x + t).normalize());
//! }
//! let data = Correspondences::from_bearings(a, b, 1.0 / 500.0).unwrap();
//! let v = topomap_robust::verifier_by_name("five-point").unwrap();
//! let found = v.verify(&data, 42).unwrap();
//! assert_eq!(found.outcome, Outcome::Verified);
//! assert_eq!(found.n_inliers(), 60);
//! ```
#![deny(missing_docs)]

pub mod acontrario;
pub mod degeneracy;
mod error;
pub mod mestimator;
pub mod ransac;
pub mod sigma;
pub mod structure;
pub mod verifier;

pub use error::RobustError;
pub use mestimator::{HuberParams, irls_huber};
pub use ransac::{RansacOutput, RansacParams, SPRT_LEAST_INLIERS, ransac};
pub use sigma::{sigma_global, sigma_mad, survivors};
pub use verifier::{
    RansacVerifier, ScoreKind, VERIFIER_NAMES, VerifierParams, eight_point, eight_point_essential,
    five_point, homography, planar, verifier_by_name, verifier_by_name_with,
};
