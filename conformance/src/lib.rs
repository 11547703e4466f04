//! # topomap-conformance
//!
//! Property-test conformance suites for topomap's traits: seeded synthetic scenes with ground
//! truth, oracles (error measures), one property function per statement of a trait's contract, and
//! a macro per trait that turns the properties into `#[test]`s for any implementation.
//!
//! The suite depends only on `topomap-traits` (plus nalgebra, proptest and rand), so a third party
//! can hold their own implementation to the same contract as topomap's.
//!
//! - [`scene`]: synthetic two-view scenes (pinhole and cylindrical-panorama cameras; general,
//!   planar, planar-motion and pure-rotation motions; noise; outliers) and their error measures.
//! - [`verifier`]: the [`Verifier`](topomap_traits::Verifier) suite,
//!   [`VerifierBounds`](verifier::VerifierBounds) and [`verifier_conformance!`].
//! - [`camera`]: the [`CameraModel`](topomap_traits::CameraModel) suite.
//! - [`solver`]: the [`MinimalSolver`](topomap_traits::MinimalSolver) kernel suite and
//!   [`solver_conformance!`].
//! - [`map_store`]: the [`MapStore`](topomap_traits::store::MapStore) suite and
//!   [`map_store_conformance!`] (round trips, dense ids, failed calls change nothing, frames,
//!   `NEW_NODE` links; with a [`StoreSite`](map_store::StoreSite): concurrent writers, readers
//!   during writes, a writer process killed with SIGKILL, damage detection).
//! - [`navigator`]: the [`Navigator`](topomap_traits::Navigator) suite in a synthetic room and
//!   [`navigator_conformance!`].
//!
//! ## Using it for your verifier
//!
//! Add `topomap-conformance` to your `[dev-dependencies]` and write one file,
//! `tests/conformance.rs`:
//!
//! ```no_run
//! use topomap_conformance::topomap_traits::{Correspondences, Result, Space, Verification, Verifier};
//! use topomap_conformance::verifier::VerifierBounds;
//!
//! /// Your verifier (here a stand-in that finds nothing).
//! #[derive(Debug)]
//! struct MyFivePoint;
//!
//! impl Verifier for MyFivePoint {
//!     fn name(&self) -> &str { "my-five-point" }
//!     fn space(&self) -> Space { Space::Bearings }
//!     fn min_correspondences(&self) -> usize { 5 }
//!     fn verify(&self, data: &Correspondences, _seed: u64) -> Result<Verification> {
//!         Ok(Verification::degenerate(data.len(), 0))
//!     }
//! }
//!
//! // One module of tests per verifier: the expression makes the verifier, the bounds say which
//! // scene it is tested on and how accurate it must be there.
//! topomap_conformance::verifier_conformance!(my_five_point, MyFivePoint, VerifierBounds::five_point());
//! # fn main() {}
//! ```
//!
//! `cargo test --release` then runs every property. Proptest cases default to 32 per property
//! (verifier properties are expensive); set `PROPTEST_CASES` to change it. Scenes are generated from
//! seeds drawn by a fixed proptest RNG seed, so runs are reproducible (set `PROPTEST_RNG_SEED` to
//! explore others); a failure prints the scene's parameters and seed, and
//! [`scene::generate`] rebuilds it.
#![deny(missing_docs)]

pub use proptest;
pub use topomap_traits;

pub mod camera;
pub mod clusterer;
pub mod corridor;
pub mod data;
pub mod descriptors;
pub mod features;
pub mod graphs;
pub mod index;
pub mod map_store;
pub mod matcher;
pub mod navigator;
pub mod planner;
pub mod reducer;
pub mod rooms;
pub mod scene;
pub mod similarity;
pub mod solver;
pub mod verifier;

/// Proptest cases per property when `PROPTEST_CASES` is not set.
pub const DEFAULT_CASES: u32 = 32;

/// Seed of proptest's RNG when `PROPTEST_RNG_SEED` is not set (runs are reproducible).
pub const DEFAULT_RNG_SEED: u64 = 0x7090_3A9C_0FF1_CE00;

/// The proptest configuration of the suites: `cases` from the `PROPTEST_CASES` environment
/// variable or [`DEFAULT_CASES`], a fixed RNG seed ([`DEFAULT_RNG_SEED`], overridden by
/// `PROPTEST_RNG_SEED`), and no failure-persistence files (a failing case prints the seed of its
/// scene instead).
pub fn config() -> proptest::test_runner::Config {
    config_with_default_cases(DEFAULT_CASES)
}

/// [`config`] with another number of cases when `PROPTEST_CASES` is not set.
pub fn config_with_default_cases(default_cases: u32) -> proptest::test_runner::Config {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(default_cases);
    let seed = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(DEFAULT_RNG_SEED);
    proptest::test_runner::Config {
        cases,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(seed),
        ..proptest::test_runner::Config::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_has_moderate_cases_and_a_fixed_seed() {
        let c = config();
        if std::env::var("PROPTEST_CASES").is_err() {
            assert_eq!(c.cases, DEFAULT_CASES);
        }
        assert!(c.failure_persistence.is_none());
        assert!(matches!(
            c.rng_seed,
            proptest::test_runner::RngSeed::Fixed(_)
        ));
    }
}
