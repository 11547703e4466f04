//! Conformance suite for [`FeatureExtractor`]: one property function per statement of the trait's
//! contract, seeded procedural test images ([`textured_image`]), and the
//! [`extractor_conformance!`](crate::extractor_conformance) macro that turns them into tests.
//!
//! Properties: deterministic (same image twice, and in rayon pools of 1 and 2 threads: identical
//! sets); every keypoint inside the image with finite fields and a positive scale; a constant image
//! yields no features; a textured image yields features; tiny images are handled (no panic); and on
//! an image marked [`wraps_horizontally`](GrayImage::wraps_horizontally), a circular column shift
//! by a multiple of the extractor's shift quantum shifts the keypoints by the same amount (modulo
//! the width) with the same descriptors.
//!
//! Calls are wrapped in [`catch_unwind`]: a panic is a failed property.

use std::f64::consts::TAU;
use std::panic::{AssertUnwindSafe, catch_unwind};

use proptest::test_runner::TestCaseError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Descriptor, FeatureExtractor, FeatureSet, GrayImage, Keypoint};

/// A seeded procedural image with texture at many scales: Gaussian blobs of radius 1.5–14 px, bright
/// and dark, plus oriented bars, on a mid-grey background. With `wraps`, the texture is periodic in
/// x (blobs wrap around the left/right edge) and the image is marked as a panorama. Sizes below 1
/// are raised to 1.
pub fn textured_image(width: u32, height: u32, seed: u64, wraps: bool) -> GrayImage {
    let (w, h) = (width.max(1) as usize, height.max(1) as usize);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut px = vec![0.5f32; w * h];
    let area = (w * h) as f64;
    let n_blobs = (area / 180.0) as usize + 4;
    for b in 0..n_blobs {
        let cx = rng.random_range(0.0..w as f64);
        let cy = rng.random_range(0.0..h as f64);
        let r: f64 = 1.5 * (14.0f64 / 1.5).powf(rng.random::<f64>());
        let amp = rng.random_range(0.15..0.45) * if rng.random::<bool>() { 1.0 } else { -1.0 };
        // Every fourth feature is an elongated bar at a random angle.
        let (elong, angle) = if b % 4 == 0 {
            (rng.random_range(2.0..4.0), rng.random_range(0.0..TAU))
        } else {
            (1.0, 0.0)
        };
        let (ca, sa) = (angle.cos(), angle.sin());
        let reach = (3.0 * r * elong).ceil() as i64;
        for dy in -reach..=reach {
            let y = cy.floor() as i64 + dy;
            if y < 0 || y >= h as i64 {
                continue;
            }
            for dx in -reach..=reach {
                let mut x = cx.floor() as i64 + dx;
                if wraps {
                    x = x.rem_euclid(w as i64);
                } else if x < 0 || x >= w as i64 {
                    continue;
                }
                let ox = (cx.floor() as i64 + dx) as f64 - cx;
                let oy = y as f64 - cy;
                let u = (ca * ox + sa * oy) / elong;
                let v = -sa * ox + ca * oy;
                let g = (-(u * u + v * v) / (2.0 * r * r)).exp();
                px[y as usize * w + x as usize] += (amp * g) as f32;
            }
        }
    }
    for p in px.iter_mut() {
        *p = p.clamp(0.0, 1.0);
    }
    // The only constructor errors are a size mismatch, a zero size and non-finite pixels, none of
    // which can happen here.
    #[allow(clippy::expect_used)]
    GrayImage::new(w as u32, h as u32, px)
        .expect("a non-empty image of finite pixels")
        .with_horizontal_wrap(wraps)
}

/// `image` shifted circularly by `shift` columns to the right (pixel x moves to x + shift mod w).
pub fn shift_columns(image: &GrayImage, shift: u32) -> GrayImage {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let s = shift as usize % w;
    let src = image.pixels();
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + (x + s) % w] = src[y * w + x];
        }
    }
    GrayImage::new(w as u32, h as u32, out)
        .map(|g| g.with_horizontal_wrap(image.wraps_horizontally()))
        .unwrap_or_else(|_| image.clone())
}

fn extract<D: Descriptor>(
    e: &dyn FeatureExtractor<D>,
    image: &GrayImage,
) -> Result<FeatureSet<D>, TestCaseError> {
    match catch_unwind(AssertUnwindSafe(|| e.extract(image))) {
        Ok(Ok(f)) => Ok(f),
        Ok(Err(err)) => Err(TestCaseError::fail(format!(
            "{}: extract failed on a valid {}×{} image: {err}",
            e.name(),
            image.width(),
            image.height()
        ))),
        Err(_) => Err(TestCaseError::fail(format!(
            "{}: extract panicked",
            e.name()
        ))),
    }
}

fn fail(msg: String) -> Result<(), TestCaseError> {
    Err(TestCaseError::fail(msg))
}

fn same_keypoint(a: &Keypoint, b: &Keypoint) -> bool {
    // Bit-identical, NaN-free fields.
    a.x.to_bits() == b.x.to_bits()
        && a.y.to_bits() == b.y.to_bits()
        && a.scale.to_bits() == b.scale.to_bits()
        && a.orientation.to_bits() == b.orientation.to_bits()
        && a.response.to_bits() == b.response.to_bits()
        && a.octave == b.octave
}

fn same_sets<D: Descriptor>(a: &FeatureSet<D>, b: &FeatureSet<D>) -> bool {
    a.len() == b.len()
        && a.keypoints()
            .iter()
            .zip(b.keypoints())
            .all(|(x, y)| same_keypoint(x, y))
        && a.descriptors() == b.descriptors()
}

/// Same image twice and in rayon pools of 1 and 2 threads: bit-identical feature sets.
pub fn deterministic<D: Descriptor>(
    e: &dyn FeatureExtractor<D>,
    seed: u64,
) -> Result<(), TestCaseError> {
    let img = textured_image(200, 150, seed, seed % 2 == 1);
    let a = extract(e, &img)?;
    let b = extract(e, &img)?;
    if !same_sets(&a, &b) {
        return fail(format!("{}: two extractions differ", e.name()));
    }
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|err| TestCaseError::fail(format!("thread pool: {err}")))?;
        let c = pool.install(|| extract(e, &img))?;
        if !same_sets(&a, &c) {
            return fail(format!(
                "{}: features differ with {threads} thread(s)",
                e.name()
            ));
        }
    }
    Ok(())
}

/// Every keypoint lies inside the image (`0 ≤ x < width`, `0 ≤ y < height` — for a panorama x is
/// reduced modulo the width), its fields are finite and its scale is positive; there is one
/// descriptor per keypoint (the [`FeatureSet`] type guarantees it) and, for a textured image of
/// this size, at least `min_features` features.
pub fn keypoints_inside_and_finite<D: Descriptor>(
    e: &dyn FeatureExtractor<D>,
    seed: u64,
    min_features: usize,
) -> Result<(), TestCaseError> {
    let wraps = seed.is_multiple_of(2);
    let (w, h) = (256 + (seed % 3) as u32 * 37, 160 + (seed % 5) as u32 * 11);
    let img = textured_image(w, h, seed, wraps);
    let f = extract(e, &img)?;
    if f.len() < min_features {
        return fail(format!(
            "{}: {} features on a textured {w}×{h} image, expected ≥ {min_features}",
            e.name(),
            f.len()
        ));
    }
    for (i, k) in f.keypoints().iter().enumerate() {
        let finite = k.x.is_finite()
            && k.y.is_finite()
            && k.scale.is_finite()
            && k.orientation.is_finite()
            && k.response.is_finite();
        let inside = k.x >= 0.0 && k.x < w as f32 && k.y >= 0.0 && k.y < h as f32;
        if !finite || !inside || !(k.scale > 0.0) {
            return fail(format!(
                "{}: keypoint {i} {k:?} outside {w}×{h} or not finite",
                e.name()
            ));
        }
    }
    Ok(())
}

/// Constant images (0, 0.5, 1, and a tiny-amplitude constant) yield no features; images from 1×1 to
/// 16×16 are handled without error.
pub fn constant_and_tiny_images<D: Descriptor>(
    e: &dyn FeatureExtractor<D>,
) -> Result<(), TestCaseError> {
    for v in [0.0f32, 0.5, 1.0, 0.123] {
        for (w, h, wraps) in [(128u32, 96u32, false), (256, 64, true)] {
            let img = GrayImage::new(w, h, vec![v; (w * h) as usize])
                .map_err(|err| TestCaseError::fail(err.to_string()))?
                .with_horizontal_wrap(wraps);
            let f = extract(e, &img)?;
            if !f.is_empty() {
                return fail(format!(
                    "{}: {} features on a constant {v} image",
                    e.name(),
                    f.len()
                ));
            }
        }
    }
    for s in [1u32, 2, 3, 5, 8, 16] {
        for wraps in [false, true] {
            let img = textured_image(s, s, s as u64, wraps);
            extract(e, &img)?;
        }
    }
    Ok(())
}

/// On a panorama (width `width`, a multiple of `quantum`), shifting the image circularly by
/// `k · quantum` columns shifts every keypoint's x by the same amount modulo the width (within
/// 1e-3 px) and leaves its other fields and its descriptor unchanged: the same number of features,
/// matched one to one.
pub fn wrap_shift_equivariant<D: Descriptor>(
    e: &dyn FeatureExtractor<D>,
    quantum: u32,
    seed: u64,
) -> Result<(), TestCaseError> {
    let q = quantum.max(1);
    let width = (512 / q).max(2) * q;
    let img = textured_image(width, 128, seed, true);
    let k = 1 + (seed % ((width / q).max(2) as u64 - 1)) as u32;
    let shift = k * q;
    let a = extract(e, &img)?;
    let b = extract(e, &shift_columns(&img, shift))?;
    if a.len() != b.len() {
        return fail(format!(
            "{}: {} features before a shift of {shift} columns, {} after",
            e.name(),
            a.len(),
            b.len()
        ));
    }
    let wf = width as f32;
    let mut used = vec![false; b.len()];
    for (i, ka) in a.keypoints().iter().enumerate() {
        let x_expected = (ka.x + shift as f32).rem_euclid(wf);
        let found = b.keypoints().iter().enumerate().position(|(j, kb)| {
            let dx = (kb.x - x_expected).abs();
            !used[j]
                && dx.min(wf - dx) <= 1e-3
                && (kb.y - ka.y).abs() <= 1e-3
                && (kb.scale - ka.scale).abs() <= 1e-3 * ka.scale
                && kb.octave == ka.octave
                && b.descriptors()[j] == a.descriptors()[i]
        });
        match found {
            Some(j) => used[j] = true,
            None => {
                return fail(format!(
                    "{}: keypoint {i} {ka:?} has no shifted twin (shift {shift}, width {width})",
                    e.name()
                ));
            }
        }
    }
    Ok(())
}

/// Turns the extractor properties into `#[test]`s.
///
/// `extractor_conformance!(name, expr, quantum = Q, min_features = M)`: `expr` makes the extractor;
/// `Q` is the column shift under which the extractor promises exact equivariance on panoramas
/// (e.g. 2^(octaves−1) for a pyramid that halves the image per octave); `M` the least number of
/// features on a 256×160 textured image.
#[macro_export]
macro_rules! extractor_conformance {
    ($name:ident, $extractor:expr, quantum = $quantum:expr, min_features = $min:expr $(,)?) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            #[test]
            fn constant_and_tiny_images()
            -> ::core::result::Result<(), $crate::proptest::test_runner::TestCaseError> {
                $crate::features::constant_and_tiny_images(&$extractor)
            }

            $crate::proptest::proptest! {
                #![proptest_config($crate::config_with_default_cases(6))]

                #[test]
                fn deterministic(seed in 0u64..1_000_000) {
                    $crate::features::deterministic(&$extractor, seed)?;
                }

                #[test]
                fn keypoints_inside_and_finite(seed in 0u64..1_000_000) {
                    $crate::features::keypoints_inside_and_finite(&$extractor, seed, $min)?;
                }

                #[test]
                fn wrap_shift_equivariant(seed in 0u64..1_000_000) {
                    $crate::features::wrap_shift_equivariant(&$extractor, $quantum, seed)?;
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use topomap_traits::{Result, Sift};

    use super::*;

    /// Local maxima of a 5×5 neighbourhood above the mean by 0.1, descriptor = the 8×16 patch
    /// around it (wrapping in x on panoramas): a tiny honest extractor.
    struct Peaks {
        /// Breaks determinism with a global counter.
        counter: Option<std::sync::atomic::AtomicU32>,
        /// Ignores the wrap (treats the panorama as a plain image).
        ignore_wrap: bool,
    }

    impl FeatureExtractor<Sift> for Peaks {
        fn name(&self) -> &str {
            "peaks"
        }
        fn extract(&self, img: &GrayImage) -> Result<FeatureSet<Sift>> {
            let (w, h) = (img.width() as i64, img.height() as i64);
            let p = img.pixels();
            let wraps = img.wraps_horizontally() && !self.ignore_wrap;
            let at = |x: i64, y: i64| -> Option<f32> {
                let x = if wraps { x.rem_euclid(w) } else { x };
                if x < 0 || x >= w || y < 0 || y >= h {
                    return None;
                }
                p.get((y * w + x) as usize).copied()
            };
            let bump = self.counter.as_ref().map_or(0.0, |c| {
                c.fetch_add(1, std::sync::atomic::Ordering::Relaxed) as f32 * 1e-3
            });
            let (mut kps, mut ds) = (vec![], vec![]);
            for y in 0..h {
                for x in 0..w {
                    let Some(v) = at(x, y) else { continue };
                    let mut ok = v > 0.6;
                    let mut d = [0u8; 128];
                    for dy in -2..=2i64 {
                        for dx in -2..=2i64 {
                            match at(x + dx, y + dy) {
                                Some(u) if (dx, dy) == (0, 0) || u < v => {}
                                _ => ok = false,
                            }
                        }
                    }
                    if !ok {
                        continue;
                    }
                    for (i, o) in d.iter_mut().enumerate() {
                        let (dx, dy) = (i as i64 % 16 - 8, i as i64 / 16 - 4);
                        *o = (at(x + dx, y + dy).unwrap_or(0.0) * 255.0) as u8;
                    }
                    kps.push(Keypoint {
                        x: x as f32 + bump,
                        y: y as f32,
                        scale: 2.0,
                        orientation: 0.0,
                        response: v,
                        octave: 0,
                    });
                    ds.push(Sift(d));
                }
            }
            FeatureSet::new(kps, ds)
        }
    }

    const HONEST: Peaks = Peaks {
        counter: None,
        ignore_wrap: false,
    };

    crate::extractor_conformance!(honest, HONEST, quantum = 1, min_features = 5);

    #[test]
    fn textured_panorama_is_periodic() {
        let img = textured_image(64, 32, 3, true);
        let p = img.pixels();
        // Columns 0 and 63 are neighbours: their difference is as small as any neighbouring pair's.
        let max_step = (0..32)
            .flat_map(|y| (0..63).map(move |x| (y, x)))
            .map(|(y, x)| (p[y * 64 + x] - p[y * 64 + x + 1]).abs())
            .fold(0f32, f32::max);
        let seam = (0..32)
            .map(|y| (p[y * 64] - p[y * 64 + 63]).abs())
            .fold(0f32, f32::max);
        assert!(
            seam <= max_step * 1.5 + 1e-6,
            "seam {seam}, steps {max_step}"
        );
    }

    #[test]
    fn suite_rejects_non_determinism() {
        let broken = Peaks {
            counter: Some(std::sync::atomic::AtomicU32::new(0)),
            ignore_wrap: false,
        };
        assert!(deterministic(&broken, 1).is_err());
    }

    #[test]
    fn suite_rejects_an_extractor_that_ignores_the_wrap() {
        let broken = Peaks {
            counter: None,
            ignore_wrap: true,
        };
        assert!((0..6).any(|s| wrap_shift_equivariant(&broken, 1, s).is_err()));
        assert!((0..6).all(|s| wrap_shift_equivariant(&HONEST, 1, s).is_ok()));
    }
}
