//! # Writing a new `Verifier` and checking it with the conformance suite
//!
//! The example adds a verifier that topomap does not have — planar motion from **two** points —
//! and holds it to the same contract as the built-in ones.
//!
//! 1. **A minimal solver** ([`PlanarTwoPoint`], a [`MinimalSolver`]): a robot on a flat floor moves
//!    with two degrees of freedom (yaw θ, heading φ), so two correspondences determine the
//!    planar-motion essential matrix `E = [[0,e2,0],[e4,0,e6],[0,e8,0]]` (Ortín & Montiel, 2001).
//!    Each correspondence gives one linear equation in `e = (e2, e4, e6, e8)`; two leave a 2-D null
//!    space `e = cos α·n₁ + sin α·n₂`, and the condition every planar essential matrix meets,
//!    `e2² + e8² = e4² + e6²`, is `m + R cos(2α − δ) = 0`: at most two solutions, in closed form.
//!    Residuals, refit, cheirality and the pose are those of topomap's 4-point kernel
//!    ([`PlanarFourPoint`]), so only the sampling changes.
//! 2. **A verifier** ([`TwoPointPlanar`], implementing [`Verifier`] by hand): the solver inside
//!    topomap-robust's [`RansacVerifier`] (seeded RANSAC with MSAC scoring and local optimization,
//!    then the pure-rotation test). A RANSAC sample of 2 instead of 4 needs far fewer iterations at
//!    the paper's outlier rates: at 70 % outliers and 99 % confidence, `log 0.01 / log(1 − 0.3²) ≈ 49`
//!    instead of `log 0.01 / log(1 − 0.3⁴) ≈ 567`.
//! 3. **The conformance suite** (`topomap-conformance`): the kernel properties of
//!    [`topomap_conformance::solver`] and every property of [`topomap_conformance::verifier`]
//!    with the planar verifier's bounds ([`VerifierBounds::planar`]: panoramic planar-motion
//!    scenes, 200 correspondences, 70 % outliers, 0.5 px noise, yaw ≤ 0.5°, heading ≤ 2°,
//!    precision and recall ≥ 0.95, pure rotations named). Each property runs on `--cases` seeded
//!    scenes (default 32, the suite's default); the example prints what passed, compares the new
//!    verifier with the built-in `planar` one, and **exits with status 1 if any property fails**.
//!
//! In a crate of your own the same suite is one line in `tests/conformance.rs`:
//! `topomap_conformance::verifier_conformance!(two_point, TwoPointPlanar::new()?, VerifierBounds::planar());`
//! (see the conformance crate's docs); this example calls the property functions directly so that
//! it can print a report.
//!
//! Run: `cargo run --release -p topomap --example custom_verifier [-- --cases N]` (a few seconds).

use std::process::ExitCode;
use std::time::Instant;

use nalgebra::{Matrix3, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap::geometry::planar::{PlanarFourPoint, PlanarModel, decompose_planar};
use topomap::prelude::*;
use topomap::robust::{VerifierParams, planar};
use topomap_conformance::proptest::test_runner::TestCaseError;
use topomap_conformance::scene::{Scene, SceneKind, SceneParams, generate};
use topomap_conformance::verifier::{self as suite, FIXED_SEED, VerifierBounds};
use topomap_conformance::{DEFAULT_CASES, DEFAULT_RNG_SEED, solver as kernel_suite};

// ---------------------------------------------------------------------------------------------
// 1. The minimal solver
// ---------------------------------------------------------------------------------------------

/// The planar-motion essential matrix from two bearing correspondences (closed form, ≤ 2
/// solutions); residuals, refit and pose as [`PlanarFourPoint`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlanarTwoPoint;

/// The row of `b_Bᵀ E b_A = 0` in the unknowns `(e2, e4, e6, e8)`.
fn row(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector4<f64> {
    Vector4::new(b.x * a.y, b.y * a.x, b.y * a.z, b.z * a.y)
}

/// An orthonormal basis `(n₁, n₂)` of the vectors orthogonal to `r0` and `r1` (Gram–Schmidt with
/// one re-orthogonalization), or `None` when the rows are (nearly) dependent or not finite.
fn null_space(r0: &Vector4<f64>, r1: &Vector4<f64>) -> Option<[Vector4<f64>; 2]> {
    fn orthogonalize(v: &mut Vector4<f64>, basis: &[Vector4<f64>]) {
        for _ in 0..2 {
            for q in basis {
                *v -= q * q.dot(v);
            }
        }
    }
    let mut basis: Vec<Vector4<f64>> = Vec::with_capacity(4);
    for r in [r0, r1] {
        let scale = r.norm();
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        let mut v = r / scale;
        orthogonalize(&mut v, &basis);
        let n = v.norm();
        if !(n > 1e-9) {
            return None; // the two equations are (nearly) the same
        }
        basis.push(v / n);
    }
    // Complete the basis with the coordinate axes that stick out most.
    while basis.len() < 4 {
        let mut best: Option<Vector4<f64>> = None;
        for k in 0..4 {
            let mut v = Vector4::zeros();
            v[k] = 1.0;
            orthogonalize(&mut v, &basis);
            if best.is_none_or(|b| v.norm() > b.norm()) {
                best = Some(v);
            }
        }
        let v = best?;
        let n = v.norm();
        if !(n > 1e-6) {
            return None;
        }
        basis.push(v / n);
    }
    Some([basis[2], basis[3]])
}

/// The unit vectors `e = cos α·n₁ + sin α·n₂` with `e2² + e8² = e4² + e6²` (0, 1 or 2 of them).
fn planar_solutions(n: &[Vector4<f64>; 2]) -> Vec<Vector4<f64>> {
    let d = |u: &Vector4<f64>, v: &Vector4<f64>| u.x * v.x - u.y * v.y - u.z * v.z + u.w * v.w;
    let (a, b, c) = (d(&n[0], &n[0]), d(&n[0], &n[1]), d(&n[1], &n[1]));
    // a cos²α + 2b cosα sinα + c sin²α = m + r cos(2α − δ)
    let (m, h) = (0.5 * (a + c), 0.5 * (a - c));
    let r = h.hypot(b);
    if !(r.is_finite() && r > 1e-12) {
        return Vec::new();
    }
    let ratio = -m / r;
    if !(ratio.abs() <= 1.0 + 1e-12) {
        return Vec::new();
    }
    let delta = b.atan2(h);
    let spread = ratio.clamp(-1.0, 1.0).acos();
    let mut out =
        vec![n[0] * (0.5 * (delta + spread)).cos() + n[1] * (0.5 * (delta + spread)).sin()];
    if spread > 1e-12 {
        let alpha = 0.5 * (delta - spread);
        out.push(n[0] * alpha.cos() + n[1] * alpha.sin());
    }
    out
}

impl MinimalSolver for PlanarTwoPoint {
    type Model = PlanarModel;
    const SAMPLE_SIZE: usize = 2;
    const MAX_MODELS: usize = 2;

    fn space(&self) -> Space {
        Space::Bearings
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<PlanarModel>) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        let &[i, j] = sample else {
            return;
        };
        let (Some(ai), Some(bi), Some(aj), Some(bj)) = (a.get(i), b.get(i), a.get(j), b.get(j))
        else {
            return;
        };
        let Some(n) = null_space(&row(ai, bi), &row(aj, bj)) else {
            return;
        };
        for e in planar_solutions(&n) {
            let matrix = Matrix3::new(0.0, e.x, 0.0, e.y, 0.0, e.z, 0.0, e.w, 0.0);
            if let Some((pose, _)) = decompose_planar(&matrix, a, b, sample) {
                out.push(PlanarModel { matrix, pose });
            }
        }
    }

    fn residual(&self, model: &PlanarModel, data: &Correspondences, i: usize) -> f64 {
        PlanarFourPoint.residual(model, data, i)
    }

    fn residuals(&self, model: &PlanarModel, data: &Correspondences, out: &mut [f64]) {
        PlanarFourPoint.residuals(model, data, out);
    }

    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        start: &PlanarModel,
        out: &mut Vec<PlanarModel>,
    ) {
        PlanarFourPoint.refit(data, indices, weights, start, out);
    }

    fn model_ok(&self, model: &PlanarModel, data: &Correspondences, sample: &[usize]) -> bool {
        PlanarFourPoint.model_ok(model, data, sample)
    }

    fn to_two_view(
        &self,
        model: &PlanarModel,
        data: &Correspondences,
        inliers: &[usize],
    ) -> TwoViewModel {
        PlanarFourPoint.to_two_view(model, data, inliers)
    }
}

// ---------------------------------------------------------------------------------------------
// 2. The verifier
// ---------------------------------------------------------------------------------------------

/// Planar motion from 2-point samples: [`PlanarTwoPoint`] in a [`RansacVerifier`] with the
/// default parameters (1.5 px threshold, at least 9 inliers, pure-rotation test).
#[derive(Debug, Clone)]
pub struct TwoPointPlanar {
    inner: RansacVerifier<PlanarTwoPoint>,
}

impl TwoPointPlanar {
    /// The verifier, registry name `"planar-2pt"`.
    pub fn new() -> Result<Self> {
        Ok(TwoPointPlanar {
            inner: RansacVerifier::new("planar-2pt", PlanarTwoPoint, VerifierParams::default())?,
        })
    }
}

impl Verifier for TwoPointPlanar {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn space(&self) -> Space {
        Space::Bearings
    }
    fn min_correspondences(&self) -> usize {
        PlanarTwoPoint::SAMPLE_SIZE
    }
    fn verify(&self, data: &Correspondences, seed: u64) -> Result<Verification> {
        self.inner.verify(data, seed)
    }
    fn verify_at_least(
        &self,
        data: &Correspondences,
        seed: u64,
        min_inliers: usize,
    ) -> Result<Verification> {
        self.inner.verify_at_least(data, seed, min_inliers)
    }
}

// ---------------------------------------------------------------------------------------------
// 3. The conformance suite
// ---------------------------------------------------------------------------------------------

/// The report of one property: name, cases run, failures (with the first message).
struct Report {
    name: &'static str,
    cases: usize,
    failed: usize,
    first_failure: Option<String>,
}

/// Runs `property` on `cases` scenes from `params`, with seeds drawn from the suite's fixed RNG
/// seed (so runs are reproducible).
fn check_on_scenes(
    name: &'static str,
    params: SceneParams,
    cases: usize,
    property: impl Fn(&Scene) -> std::result::Result<(), TestCaseError>,
) -> Report {
    let mut rng = ChaCha8Rng::seed_from_u64(DEFAULT_RNG_SEED);
    let mut report = Report {
        name,
        cases,
        failed: 0,
        first_failure: None,
    };
    for _ in 0..cases {
        let scene = generate(&params, rng.random());
        if let Err(e) = property(&scene) {
            report.failed += 1;
            report.first_failure.get_or_insert_with(|| e.to_string());
        }
    }
    report
}

/// Runs a property on the suite's fixed scene once.
fn check_once(name: &'static str, result: std::result::Result<(), TestCaseError>) -> Report {
    Report {
        name,
        cases: 1,
        failed: usize::from(result.is_err()),
        first_failure: result.err().map(|e| e.to_string()),
    }
}

fn run_suite(verifier: &TwoPointPlanar, cases: usize) -> Result<Vec<Report>> {
    let bounds = VerifierBounds::planar();
    let solver = PlanarTwoPoint;
    let kind = SceneKind::PanoramicPlanarMotion;
    let sample_seed = |scene: &Scene| scene.seed.rotate_left(17) ^ 0xA5A5;
    let clean = SceneParams::new(kind, 60, 0.0, 0.0);
    let mut reports = vec![
        // The kernel (MinimalSolver) properties.
        check_on_scenes("solver: recovers_planted_model", clean, cases, |s| {
            kernel_suite::recovers_planted_model(&solver, s, sample_seed(s))
        }),
        check_on_scenes("solver: refit_recovers_planted_model", clean, cases, |s| {
            kernel_suite::refit_recovers_planted_model(&solver, s, sample_seed(s))
        }),
        check_on_scenes(
            "solver: appends_at_most_max_models",
            SceneParams::new(kind, 60, 0.5, 0.5),
            cases,
            |s| kernel_suite::appends_at_most_max_models(&solver, s, sample_seed(s)),
        ),
        check_on_scenes(
            "solver: residual_matches_residuals",
            SceneParams::new(kind, 60, 0.3, 0.5),
            cases,
            |s| kernel_suite::residual_matches_residuals(&solver, s, sample_seed(s)),
        ),
        check_once(
            "solver: degenerate_sample_no_panic",
            kernel_suite::degenerate_sample_no_panic(&solver, &generate(&clean, 1)),
        ),
    ];
    // The Verifier properties, with the planar verifier's bounds.
    let v: &dyn Verifier = verifier;
    reports.extend([
        check_on_scenes(
            "recovers_planted_model",
            bounds.noise_free_params(),
            cases,
            |s| suite::recovers_planted_model(v, s, &bounds),
        ),
        check_on_scenes("accurate_under_noise", bounds.scene_params(), cases, |s| {
            suite::accurate_under_noise(v, s, &bounds)
        }),
        check_on_scenes(
            "inlier_precision_recall",
            bounds.scene_params(),
            cases,
            |s| suite::inlier_precision_recall(v, s, &bounds),
        ),
        check_on_scenes("deterministic", bounds.scene_params(), cases, |s| {
            suite::deterministic(v, s)
        }),
        check_on_scenes("inlier_mask_len", bounds.scene_params(), cases, |s| {
            suite::inlier_mask_len(v, s)
        }),
        check_on_scenes("works_through_box", bounds.scene_params(), cases, |s| {
            suite::works_through_box(verifier, Box::new(verifier.clone()), s)
        }),
        check_on_scenes(
            "names_pure_rotation",
            bounds.pure_rotation_params(),
            cases,
            |s| suite::names_pure_rotation(v, s, &bounds),
        ),
        check_on_scenes("names_planar_scene", bounds.planar_params(), cases, |s| {
            suite::names_planar_scene(v, s, &bounds)
        }),
    ]);
    let fixed = generate(&bounds.scene_params(), FIXED_SEED);
    reports.extend([
        check_once("too_few_is_error", suite::too_few_is_error(v, &fixed)),
        check_once("non_finite_is_error", suite::non_finite_is_error(v, &fixed)),
        check_once(
            "degenerate_no_panic",
            suite::degenerate_no_panic(v, &fixed, FIXED_SEED),
        ),
    ]);
    Ok(reports)
}

/// Median of RANSAC iterations, heading and yaw errors (degrees) and time of `verifier` on the
/// suite's noisy scenes.
fn benchmark(verifier: &dyn Verifier, cases: usize) -> Result<(f64, f64, f64, f64)> {
    let params = VerifierBounds::planar().scene_params();
    let mut rng = ChaCha8Rng::seed_from_u64(DEFAULT_RNG_SEED ^ 1);
    let (mut iterations, mut heading, mut yaw, mut seconds) = (vec![], vec![], vec![], vec![]);
    for _ in 0..cases {
        let scene = generate(&params, rng.random());
        let t = Instant::now();
        let v = verifier.verify(&scene.correspondences, scene.seed)?;
        seconds.push(t.elapsed().as_secs_f64());
        iterations.push(v.iterations as f64);
        if let Some(pose) = v.model.and_then(|m| m.pose) {
            heading.push(
                wrap(pose.ground_heading() - scene.pose.ground_heading())
                    .abs()
                    .to_degrees(),
            );
            yaw.push(
                wrap(pose.ground_yaw() - scene.pose.ground_yaw())
                    .abs()
                    .to_degrees(),
            );
        }
    }
    Ok((
        median(iterations),
        median(heading),
        median(yaw),
        median(seconds),
    ))
}

fn wrap(x: f64) -> f64 {
    topomap::traits::wrap_angle(x)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn run(cases: usize) -> Result<bool> {
    let verifier = TwoPointPlanar::new()?;
    println!(
        "conformance of `{}` ({:?}, {} correspondences at least), {cases} cases per property:",
        verifier.name(),
        verifier.space(),
        verifier.min_correspondences()
    );
    let reports = run_suite(&verifier, cases)?;
    for r in &reports {
        let status = if r.failed == 0 { "pass" } else { "FAIL" };
        println!(
            "  {status}  {:<40} {}/{} cases",
            r.name,
            r.cases - r.failed,
            r.cases
        );
        if let Some(msg) = &r.first_failure {
            println!("        first failure: {msg}");
        }
    }
    let failed = reports.iter().filter(|r| r.failed > 0).count();
    println!(
        "{} of {} properties passed",
        reports.len() - failed,
        reports.len()
    );

    println!(
        "\nagainst the built-in planar 4-point verifier on the suite's noisy scenes (medians of {cases}):"
    );
    println!("  verifier      iterations  heading err  yaw err   time");
    let builtin = planar();
    for v in [&verifier as &dyn Verifier, &builtin] {
        let (it, h, y, s) = benchmark(v, cases)?;
        println!(
            "  {:<12}  {it:>10.0}  {h:>10.3}°  {y:>6.3}°  {:>5.2} ms",
            v.name(),
            s * 1e3
        );
    }
    Ok(failed == 0)
}

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let mut cases = DEFAULT_CASES as usize;
    while let Some(flag) = args.next() {
        match (flag.as_str(), args.next()) {
            ("--cases", Some(v)) => match v.parse::<usize>() {
                Ok(n) if n > 0 => cases = n,
                _ => {
                    eprintln!("error: --cases: `{v}` is not a positive integer");
                    return ExitCode::from(2);
                }
            },
            _ => {
                eprintln!(
                    "error: unknown or incomplete flag `{flag}`\nusage: custom_verifier [--cases N]"
                );
                return ExitCode::from(2);
            }
        }
    }
    match run(cases) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => {
            eprintln!("the conformance suite failed");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
