//! Conformance suite for [`MinimalSolver`] kernels: the statements of the trait's contract
//! (`recovers_planted_model`, `appends_at_most_max_models`, `degenerate_sample_no_panic`) plus
//! `refit_recovers_planted_model` and `residual_matches_residuals`, and the
//! [`solver_conformance!`](crate::solver_conformance) macro.
//!
//! Kernels are generic (associated types and consts), so the properties are generic functions
//! rather than `&dyn` ones. Residual tolerances are stated in pixels; a kernel on bearings has its
//! residuals converted with the scene's angular resolution.
//!
//! ```
//! use topomap_conformance::solver::sample_of_inliers;
//! use topomap_conformance::scene::{generate, SceneKind, SceneParams};
//!
//! let scene = generate(&SceneParams::new(SceneKind::General, 50, 0.0, 0.0), 3);
//! let sample = sample_of_inliers(&scene, 5, 11);
//! assert_eq!(sample.len(), 5);
//! assert!(sample.iter().all(|&i| scene.is_inlier[i]));
//! ```

use std::panic::{AssertUnwindSafe, catch_unwind};

use proptest::prelude::*;
use proptest::test_runner::TestCaseError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Correspondences, MinimalSolver, Space};

use crate::scene::Scene;

/// Noise-free: the best model's largest residual over all true correspondences, pixels.
pub const NOISE_FREE_RESIDUAL_PX: f64 = 1e-5;

/// `k` distinct indices of true correspondences of `scene`, drawn from `seed`.
///
/// Returns fewer than `k` when the scene has fewer true correspondences.
pub fn sample_of_inliers(scene: &Scene, k: usize, seed: u64) -> Vec<usize> {
    let mut pool = scene.inlier_indices();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let k = k.min(pool.len());
    for j in 0..k {
        let r = rng.random_range(j..pool.len());
        pool.swap(j, r);
    }
    pool.truncate(k);
    pool
}

/// Pixels per solver unit: 1 for pixel kernels, `1 / angular_resolution` for bearing kernels.
fn to_px<S: MinimalSolver>(solver: &S, data: &Correspondences) -> f64 {
    match solver.space() {
        Space::Pixels => 1.0,
        Space::Bearings => 1.0 / data.angular_resolution().unwrap_or(1.0),
    }
}

/// Largest residual (pixels) of `model` over the true correspondences of `scene`.
fn max_inlier_residual_px<S: MinimalSolver>(solver: &S, model: &S::Model, scene: &Scene) -> f64 {
    let data = &scene.correspondences;
    let mut r = vec![0.0; data.len()];
    solver.residuals(model, data, &mut r);
    let scale = to_px(solver, data);
    scene
        .inlier_indices()
        .iter()
        .map(|&i| r[i].sqrt() * scale)
        .fold(
            0.0,
            |m, x| if x.is_nan() { f64::INFINITY } else { m.max(x) },
        )
}

fn no_panic<T>(what: &str, f: impl FnOnce() -> T) -> Result<T, TestCaseError> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|_| TestCaseError::fail(format!("{what} panicked")))
}

/// `recovers_planted_model`: on a noise-free scene, one of the models [`MinimalSolver::solve`]
/// appends for a sample of true correspondences has residual below [`NOISE_FREE_RESIDUAL_PX`] on
/// every true correspondence.
pub fn recovers_planted_model<S: MinimalSolver>(
    solver: &S,
    scene: &Scene,
    sample_seed: u64,
) -> Result<(), TestCaseError> {
    let sample = sample_of_inliers(scene, S::SAMPLE_SIZE, sample_seed);
    prop_assert_eq!(sample.len(), S::SAMPLE_SIZE, "scene has too few inliers");
    let data = &scene.correspondences;
    if !solver.sample_ok(data, &sample) {
        // A valid-but-rejected sample (near-collinear by chance) is allowed; nothing to check.
        return Ok(());
    }
    let mut models = Vec::new();
    no_panic("solve", || solver.solve(data, &sample, &mut models))?;
    prop_assert!(
        !models.is_empty(),
        "no model for an all-inlier sample {:?}",
        sample
    );
    let best = models
        .iter()
        .map(|m| max_inlier_residual_px(solver, m, scene))
        .fold(f64::INFINITY, f64::min);
    prop_assert!(
        best < NOISE_FREE_RESIDUAL_PX,
        "best model's largest inlier residual {best:e} px ≥ {NOISE_FREE_RESIDUAL_PX:e} px"
    );
    Ok(())
}

/// Smallest share of all-inlier samples of a noise-free scene that [`MinimalSolver::sample_ok`]
/// must accept (and [`MinimalSolver::solve`] solve): near-degenerate random samples are rare, so a
/// kernel that rejects more of them does not work.
pub const MIN_ACCEPTED_SAMPLES: f64 = 0.5;

/// `accepts_inlier_samples`: of `tries` all-inlier samples of a noise-free scene, at least
/// [`MIN_ACCEPTED_SAMPLES`] pass [`MinimalSolver::sample_ok`] and give at least one model (a
/// kernel whose `sample_ok` rejects everything, or that returns no models, fails).
pub fn accepts_inlier_samples<S: MinimalSolver>(
    solver: &S,
    scene: &Scene,
    seed: u64,
    tries: usize,
) -> Result<(), TestCaseError> {
    let data = &scene.correspondences;
    let mut solved = 0;
    for k in 0..tries {
        let sample = sample_of_inliers(scene, S::SAMPLE_SIZE, seed.wrapping_add(k as u64));
        prop_assert_eq!(sample.len(), S::SAMPLE_SIZE, "scene has too few inliers");
        if !no_panic("sample_ok", || solver.sample_ok(data, &sample))? {
            continue;
        }
        let mut models = Vec::new();
        no_panic("solve", || solver.solve(data, &sample, &mut models))?;
        if !models.is_empty() {
            solved += 1;
        }
    }
    prop_assert!(
        solved as f64 >= MIN_ACCEPTED_SAMPLES * tries as f64,
        "only {solved} of {tries} all-inlier samples accepted and solved"
    );
    Ok(())
}

/// `appends_at_most_max_models`: `solve` appends at most [`MinimalSolver::MAX_MODELS`] models and
/// keeps what was in `out` before.
pub fn appends_at_most_max_models<S: MinimalSolver>(
    solver: &S,
    scene: &Scene,
    sample_seed: u64,
) -> Result<(), TestCaseError> {
    let data = &scene.correspondences;
    let mut rng = ChaCha8Rng::seed_from_u64(sample_seed);
    let n = data.len();
    prop_assert!(n >= S::SAMPLE_SIZE);
    let mut pool: Vec<usize> = (0..n).collect();
    for j in 0..S::SAMPLE_SIZE {
        let r = rng.random_range(j..n);
        pool.swap(j, r);
    }
    let sample = &pool[..S::SAMPLE_SIZE];
    let mut out = Vec::new();
    no_panic("solve", || solver.solve(data, sample, &mut out))?;
    let first = out.len();
    prop_assert!(
        first <= S::MAX_MODELS,
        "{first} models > MAX_MODELS {}",
        S::MAX_MODELS
    );
    no_panic("solve", || solver.solve(data, sample, &mut out))?;
    prop_assert_eq!(out.len(), 2 * first, "solve must append, not replace");
    Ok(())
}

/// `degenerate_sample_no_panic`: a sample of one correspondence repeated, and a sample whose
/// indices are out of range, append nothing or models with finite residuals, and never panic.
pub fn degenerate_sample_no_panic<S: MinimalSolver>(
    solver: &S,
    scene: &Scene,
) -> Result<(), TestCaseError> {
    let data = &scene.correspondences;
    let repeated = vec![0usize; S::SAMPLE_SIZE];
    let mut out = Vec::new();
    let _ = no_panic("sample_ok", || solver.sample_ok(data, &repeated))?;
    no_panic("solve on a repeated sample", || {
        solver.solve(data, &repeated, &mut out)
    })?;
    let mut r = vec![0.0; data.len()];
    for m in &out {
        no_panic("residuals", || solver.residuals(m, data, &mut r))?;
        prop_assert!(
            r.iter().all(|x| !x.is_nan()),
            "NaN residual of a degenerate model"
        );
    }
    let beyond: Vec<usize> = (0..S::SAMPLE_SIZE).map(|k| data.len() + k).collect();
    let mut out2 = Vec::new();
    no_panic("solve on out-of-range indices", || {
        solver.solve(data, &beyond, &mut out2)
    })?;
    prop_assert!(out2.is_empty(), "models from out-of-range indices");
    Ok(())
}

/// `residual_matches_residuals`: the per-point [`MinimalSolver::residual`] equals the batch
/// [`MinimalSolver::residuals`] (bit for bit, or both non-finite).
pub fn residual_matches_residuals<S: MinimalSolver>(
    solver: &S,
    scene: &Scene,
    sample_seed: u64,
) -> Result<(), TestCaseError> {
    let data = &scene.correspondences;
    let sample = sample_of_inliers(scene, S::SAMPLE_SIZE, sample_seed);
    let mut models = Vec::new();
    solver.solve(data, &sample, &mut models);
    let mut r = vec![0.0; data.len()];
    for m in &models {
        solver.residuals(m, data, &mut r);
        for (i, &ri) in r.iter().enumerate() {
            let one = solver.residual(m, data, i);
            prop_assert!(
                one == ri
                    || (!one.is_finite() && !ri.is_finite())
                    || (one - ri).abs() <= 1e-12 * ri.abs(),
                "residual({i}) = {one} but residuals[{i}] = {ri}"
            );
        }
    }
    Ok(())
}

/// `refit_recovers_planted_model`: a refit on all true correspondences of a noise-free scene,
/// started from a model solved on a sample of them, fits every true correspondence within
/// [`NOISE_FREE_RESIDUAL_PX`]. Kernels without a refit (the default) pass trivially.
pub fn refit_recovers_planted_model<S: MinimalSolver>(
    solver: &S,
    scene: &Scene,
    sample_seed: u64,
) -> Result<(), TestCaseError> {
    let data = &scene.correspondences;
    let sample = sample_of_inliers(scene, S::SAMPLE_SIZE, sample_seed);
    let mut models = Vec::new();
    solver.solve(data, &sample, &mut models);
    let Some(start) = models
        .iter()
        .min_by(|a, b| {
            max_inlier_residual_px(solver, a, scene)
                .total_cmp(&max_inlier_residual_px(solver, b, scene))
        })
        .cloned()
    else {
        return Ok(());
    };
    let inliers = scene.inlier_indices();
    let mut refits = Vec::new();
    no_panic("refit", || {
        solver.refit(data, &inliers, None, &start, &mut refits)
    })?;
    for m in &refits {
        let e = max_inlier_residual_px(solver, m, scene);
        prop_assert!(
            e < NOISE_FREE_RESIDUAL_PX,
            "refit's largest inlier residual {e:e} px"
        );
    }
    Ok(())
}

/// Stamps the [`MinimalSolver`] properties into `#[test]`s for one kernel.
///
/// `solver_conformance!(mod_name, solver_expr, scene_kind)`: the scene kind is a
/// [`SceneKind`](crate::scene::SceneKind) the kernel's model fits (e.g. `General` for epipolar
/// kernels, `Planar` for homographies, `PanoramicPlanarMotion` for planar motion).
#[macro_export]
macro_rules! solver_conformance {
    ($mod_name:ident, $make:expr, $kind:expr $(,)?) => {
        #[allow(unused_imports, dead_code)]
        mod $mod_name {
            use super::*;

            $crate::proptest::proptest! {
                #![proptest_config($crate::config())]

                #[test]
                fn recovers_planted_model(seed in 0u64..u64::MAX, sample_seed in 0u64..u64::MAX) {
                    let scene = $crate::scene::generate(
                        &$crate::scene::SceneParams::new($kind, 60, 0.0, 0.0), seed);
                    $crate::solver::recovers_planted_model(&$make, &scene, sample_seed)?;
                }

                #[test]
                fn refit_recovers_planted_model(seed in 0u64..u64::MAX, sample_seed in 0u64..u64::MAX) {
                    let scene = $crate::scene::generate(
                        &$crate::scene::SceneParams::new($kind, 60, 0.0, 0.0), seed);
                    $crate::solver::refit_recovers_planted_model(&$make, &scene, sample_seed)?;
                }

                #[test]
                fn accepts_inlier_samples(seed in 0u64..u64::MAX, sample_seed in 0u64..u64::MAX) {
                    let scene = $crate::scene::generate(
                        &$crate::scene::SceneParams::new($kind, 60, 0.0, 0.0), seed);
                    $crate::solver::accepts_inlier_samples(&$make, &scene, sample_seed, 20)?;
                }

                #[test]
                fn appends_at_most_max_models(seed in 0u64..u64::MAX, sample_seed in 0u64..u64::MAX) {
                    let scene = $crate::scene::generate(
                        &$crate::scene::SceneParams::new($kind, 60, 0.5, 0.5), seed);
                    $crate::solver::appends_at_most_max_models(&$make, &scene, sample_seed)?;
                }

                #[test]
                fn residual_matches_residuals(seed in 0u64..u64::MAX, sample_seed in 0u64..u64::MAX) {
                    let scene = $crate::scene::generate(
                        &$crate::scene::SceneParams::new($kind, 60, 0.3, 0.5), seed);
                    $crate::solver::residual_matches_residuals(&$make, &scene, sample_seed)?;
                }
            }

            #[test]
            fn degenerate_sample_no_panic() {
                let scene = $crate::scene::generate(
                    &$crate::scene::SceneParams::new($kind, 60, 0.0, 0.0), 1);
                if let ::core::result::Result::Err(e) =
                    $crate::solver::degenerate_sample_no_panic(&$make, &scene)
                {
                    ::core::panic!("{}", e);
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{SceneKind, SceneParams, generate};
    use nalgebra::Matrix3;
    use topomap_traits::{ModelKind, TwoViewModel};

    /// A kernel that returns the planted-looking but wrong model (identity E) and misreports its
    /// residual: it must fail `recovers_planted_model` and `residual_matches_residuals`.
    struct Broken {
        too_many: bool,
    }

    impl MinimalSolver for Broken {
        type Model = Matrix3<f64>;
        const SAMPLE_SIZE: usize = 5;
        const MAX_MODELS: usize = 1;
        fn space(&self) -> Space {
            Space::Bearings
        }
        fn solve(&self, _: &Correspondences, _: &[usize], out: &mut Vec<Matrix3<f64>>) {
            out.push(Matrix3::identity());
            if self.too_many {
                out.push(Matrix3::identity());
            }
        }
        fn residuals(&self, _: &Matrix3<f64>, _: &Correspondences, out: &mut [f64]) {
            out.fill(1.0);
        }
        fn residual(&self, _: &Matrix3<f64>, _: &Correspondences, _: usize) -> f64 {
            2.0
        }
        fn to_two_view(&self, m: &Matrix3<f64>, _: &Correspondences, _: &[usize]) -> TwoViewModel {
            TwoViewModel {
                kind: ModelKind::Essential,
                matrix: *m,
                pose: None,
            }
        }
    }

    #[test]
    fn broken_kernel_fails_the_suite() {
        let scene = generate(&SceneParams::new(SceneKind::General, 60, 0.0, 0.0), 4);
        let ok = Broken { too_many: false };
        assert!(recovers_planted_model(&ok, &scene, 1).is_err());
        assert!(residual_matches_residuals(&ok, &scene, 1).is_err());
        assert!(appends_at_most_max_models(&ok, &scene, 1).is_ok());
        assert!(appends_at_most_max_models(&Broken { too_many: true }, &scene, 1).is_err());
        // Out-of-range indices must give nothing; the broken kernel ignores its sample.
        assert!(degenerate_sample_no_panic(&ok, &scene).is_err());
    }

    /// A kernel whose `sample_ok` rejects every sample: `recovers_planted_model` has nothing to
    /// check, `accepts_inlier_samples` must fail it.
    struct Refusing;

    impl MinimalSolver for Refusing {
        type Model = Matrix3<f64>;
        const SAMPLE_SIZE: usize = 5;
        const MAX_MODELS: usize = 1;
        fn space(&self) -> Space {
            Space::Bearings
        }
        fn sample_ok(&self, _: &Correspondences, _: &[usize]) -> bool {
            false
        }
        fn solve(&self, _: &Correspondences, _: &[usize], _: &mut Vec<Matrix3<f64>>) {}
        fn residuals(&self, _: &Matrix3<f64>, _: &Correspondences, out: &mut [f64]) {
            out.fill(0.0);
        }
        fn residual(&self, _: &Matrix3<f64>, _: &Correspondences, _: usize) -> f64 {
            0.0
        }
        fn to_two_view(&self, m: &Matrix3<f64>, _: &Correspondences, _: &[usize]) -> TwoViewModel {
            TwoViewModel {
                kind: ModelKind::Essential,
                matrix: *m,
                pose: None,
            }
        }
    }

    #[test]
    fn a_kernel_that_refuses_every_sample_fails() {
        let scene = generate(&SceneParams::new(SceneKind::General, 60, 0.0, 0.0), 4);
        assert!(
            recovers_planted_model(&Refusing, &scene, 1).is_ok(),
            "the old hole"
        );
        assert!(accepts_inlier_samples(&Refusing, &scene, 1, 20).is_err());
    }
}
