//! SIFT keypoints and descriptors (Lowe, "Distinctive image features from scale-invariant
//! keypoints", IJCV 2004), following OpenCV's `cv::SIFT` step by step so that results are comparable.
//!
//! Pipeline: optional ×2 bilinear up-sampling, Gaussian scale space (`S + 3` images per octave built
//! incrementally), DoG, 3×3×3 extrema above `0.5·contrast/S`, quadratic refinement (≤ 5 steps),
//! contrast (`|D̂|·S ≥ contrast`) and edge (`tr²/det < (r+1)²/r`) rejection, 36-bin orientation
//! histogram (one keypoint per peak ≥ 0.8·max), 4×4×8 descriptor, normalize → clip 0.2 →
//! renormalize → ×512 → saturate to bytes.
//!
//! One deliberate difference from OpenCV: the Gaussian weighting and the rotated sampling grid of
//! the orientation histogram and of the descriptor are centred on the refined sub-pixel position
//! (OpenCV centres them on the integer pixel). On graf1→3 and boat 1→2/3/4 this gives 4–7 % more
//! correct matches at the same repeatability.
//!
//! # Conventions
//! - `x, y`: input-image pixels, centre of the top-left pixel at `(0, 0)`. Pixel `u` of the
//!   up-sampled base is the input position `u/2 − 0.25` (the bilinear ×2 mapping) and pixel `c` of
//!   octave `o ≥ 0` of the base is base pixel `c·2^o`. OpenCV reports `u/2`, so with up-sampling
//!   (its default) OpenCV's `KeyPoint::pt` = ours + (0.25, 0.25) px for every octave (checked on
//!   graf1: median offset exactly 0.25).
//!   Coordinates are quantized to `2^(⌈log2 max(w, h)⌉ − 24)` px (exact in `f32`).
//! - `scale`: Gaussian σ of the detection in input pixels (OpenCV's `KeyPoint::size / 2`).
//! - `orientation`: radians in `[0, 2π)`, counter-clockwise as the image is displayed (x right,
//!   y down), i.e. the angle of the vector `(dx, −dy)`. OpenCV's `KeyPoint::angle` is in degrees and
//!   measured the other way round (clockwise as displayed, from +x towards +y):
//!   `orientation = ((360° − angle) mod 360°)·π/180` (checked on graf1: median difference 0.004 rad,
//!   the fast-atan2 and sub-pixel-window differences).
//! - `response`: `|D|` at the refined extremum, intensities in `[0, 1]`.
//! - `octave`: `−1` for the up-sampled first octave, then `0, 1, …`.
//! - Output order: response descending, then `y`, `x`, `scale`, `orientation` ascending; exact
//!   duplicates removed; capped to `max_features` after sorting. Identical for any rayon thread
//!   count.
//!
//! # Panoramas
//! When [`GrayImage::wraps_horizontally`], every column access (blur, up-sampling, extrema search,
//! refinement, orientation and descriptor sampling) wraps modulo the width, there is no border
//! exclusion in x, and `x ∈ [0, width)`. Rows keep reflect-101 and the 5-px border. Each pixel is
//! computed with the same operation sequence, so a circular column shift by a multiple of
//! `2^(octaves − 1)` columns shifts the keypoints exactly (x modulo width; coordinates are quantized
//! to `2^(⌈log2 max(w, h)⌉ − 24)` px, a grid `f32` represents exactly) and leaves descriptors,
//! scales, orientations and responses bit-identical.
//!
//! ```
//! use topomap_features::sift::{SiftExtractor, SiftParams};
//! use topomap_traits::{FeatureExtractor, GrayImage};
//! let (w, h) = (96u32, 96u32);
//! let px: Vec<f32> = (0..w * h)
//!     .map(|i| {
//!         let (x, y) = ((i % w) as f32, (i / w) as f32);
//!         0.5 + 0.4 * ((x * 0.31).sin() * (y * 0.23).cos())
//!     })
//!     .collect();
//! let img = GrayImage::new(w, h, px).unwrap();
//! let sift = SiftExtractor::new(SiftParams::default()).unwrap();
//! let feats = sift.extract(&img).unwrap();
//! assert_eq!(feats.keypoints().len(), feats.descriptors().len());
//! ```

mod descriptor;
mod detect;
mod orientation;
mod scale_space;
mod simd;

use rayon::prelude::*;
use topomap_traits::{Error, FeatureExtractor, FeatureSet, GrayImage, Keypoint, Result, Sift};

use detect::{DetectConfig, Extremum};
use scale_space::{Plane, Pool, blur, build_pyramid, gaussian_half_kernel, upsample2};

/// Centre the orientation and descriptor windows on the refined sub-pixel position (OpenCV uses the
/// integer pixel); improves the correct-match counts by 1–2 %.
const SUBPIXEL_DESCRIPTOR: bool = true;

/// Parameters of [`SiftExtractor`]; the defaults are OpenCV's `SIFT_create()` defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiftParams {
    /// Layers per octave `S` (OpenCV `nOctaveLayers`). Default 3.
    pub octave_layers: usize,
    /// σ of the first layer of each octave. Default 1.6.
    pub sigma: f32,
    /// Contrast threshold on `|D|` (intensities in `[0, 1]`), applied as OpenCV does:
    /// `0.5·threshold/S` on the integer extremum and `|D̂|·S ≥ threshold` on the refined value.
    /// Default 0.04.
    pub contrast_threshold: f32,
    /// Edge ratio `r`: rejects `tr(H)²/det(H) ≥ (r+1)²/r`. Default 10.
    pub edge_threshold: f32,
    /// Up-sample ×2 before the first octave (OpenCV's first octave −1). Default true.
    pub upsample: bool,
    /// Blur already present in the input image. Default 0.5.
    pub assumed_blur: f32,
    /// Keep at most this many keypoints (highest response). Default `None`.
    pub max_features: Option<usize>,
    /// Output RootSIFT (L1-normalize, square root, then the byte quantization). Default false.
    pub root_sift: bool,
}

impl Default for SiftParams {
    fn default() -> Self {
        SiftParams {
            octave_layers: 3,
            sigma: 1.6,
            contrast_threshold: 0.04,
            edge_threshold: 10.0,
            upsample: true,
            assumed_blur: 0.5,
            max_features: None,
            root_sift: false,
        }
    }
}

impl SiftParams {
    /// Checks the parameters.
    ///
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): `octave_layers`
    /// outside `1..=32`; `sigma` not finite or ≤ 0; `contrast_threshold` not finite or < 0;
    /// `edge_threshold` not finite or ≤ 0; `assumed_blur` not finite or < 0; `max_features == Some(0)`.
    pub fn check(&self) -> Result<()> {
        if !(1..=32).contains(&self.octave_layers) {
            return Err(Error::invalid(format!(
                "octave_layers must be in 1..=32, got {}",
                self.octave_layers
            )));
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(Error::invalid(format!(
                "sigma must be finite and > 0, got {}",
                self.sigma
            )));
        }
        if !(self.contrast_threshold.is_finite() && self.contrast_threshold >= 0.0) {
            return Err(Error::invalid(format!(
                "contrast_threshold must be finite and ≥ 0, got {}",
                self.contrast_threshold
            )));
        }
        if !(self.edge_threshold.is_finite() && self.edge_threshold > 0.0) {
            return Err(Error::invalid(format!(
                "edge_threshold must be finite and > 0, got {}",
                self.edge_threshold
            )));
        }
        if !(self.assumed_blur.is_finite() && self.assumed_blur >= 0.0) {
            return Err(Error::invalid(format!(
                "assumed_blur must be finite and ≥ 0, got {}",
                self.assumed_blur
            )));
        }
        if self.max_features == Some(0) {
            return Err(Error::invalid("max_features must be ≥ 1 (or None)"));
        }
        Ok(())
    }
}

/// SIFT feature extractor (see the [module documentation](self) for the method and conventions).
///
/// Keeps up to 128 MiB of scratch planes between calls (reused, never read before being
/// overwritten); `extract` may run on several threads at once.
#[derive(Debug)]
pub struct SiftExtractor {
    params: SiftParams,
    pool: Pool,
}

impl Clone for SiftExtractor {
    fn clone(&self) -> Self {
        SiftExtractor {
            params: self.params,
            pool: Pool::default(),
        }
    }
}

impl SiftExtractor {
    /// A new extractor.
    ///
    /// Errors: the parameters fail [`SiftParams::check`].
    pub fn new(params: SiftParams) -> Result<Self> {
        params.check()?;
        Ok(SiftExtractor {
            params,
            pool: Pool::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SiftParams {
        &self.params
    }

    /// Number of octaves for a `w × h` input: `round(log2(min(w, h))) − 2`, plus one when
    /// up-sampling (≤ 0 means the image is too small).
    fn octave_count(&self, w: usize, h: usize) -> isize {
        let m = w.min(h).max(1) as f64;
        m.log2().round() as isize - 2 + isize::from(self.params.upsample)
    }

    /// The full pipeline; complexity `O(w·h)` for the pyramid plus `O(n·σ²)` for `n` keypoints.
    fn run(&self, image: &GrayImage) -> Vec<(Keypoint, Sift)> {
        let p = &self.params;
        let (w, h) = (image.width() as usize, image.height() as usize);
        let wrap = image.wraps_horizontally();
        let octaves = self.octave_count(w, h);
        if octaves < 1 {
            return Vec::new();
        }
        let octaves = octaves as usize;
        let pool = &self.pool;
        let mut input = pool.plane(w, h);
        input.data.copy_from_slice(image.pixels());
        let sigma = p.sigma as f64;
        let init = p.assumed_blur as f64;
        let (pre, sig_diff) = if p.upsample {
            (
                upsample2(&input, wrap, pool),
                (sigma * sigma - 4.0 * init * init).max(0.01).sqrt(),
            )
        } else {
            (input, (sigma * sigma - init * init).max(0.01).sqrt())
        };
        let mut base = Plane::default();
        blur(&pre, &mut base, &gaussian_half_kernel(sig_diff), wrap, pool);
        pool.give(pre.data);
        let pyr = build_pyramid(base, octaves, p.octave_layers, sigma, wrap, pool);

        // extrema: tasks of 32 rows of one octave (all layers)
        let cfg = DetectConfig {
            layers: p.octave_layers,
            pre_threshold: 0.5 * p.contrast_threshold / p.octave_layers as f32,
            contrast: p.contrast_threshold,
            edge: p.edge_threshold,
            wrap,
        };
        const ROWS: usize = 32;
        let mut tasks = Vec::new();
        for (o, oct) in pyr.iter().enumerate() {
            let oh = oct.gauss.first().map_or(0, |g| g.h);
            let mut r = 0;
            while r < oh {
                tasks.push((o, r..(r + ROWS).min(oh)));
                r += ROWS;
            }
        }
        let extrema: Vec<Extremum> = tasks
            .into_par_iter()
            .map(|(o, rows)| {
                let mut v = Vec::new();
                simd::scan_rows(&pyr[o], o, rows, &cfg, &mut v);
                v
            })
            .collect::<Vec<_>>()
            .into_iter()
            .flatten()
            .collect();

        // orientation + descriptor per extremum
        let up = p.upsample;
        let layers = p.octave_layers as f32;
        let out_w = w as f64;
        // 2^(E − 24) with 2^E ≥ max(w, h): every multiple below 2^E is an exact f32
        let coord_q = 2f64.powi((w.max(h) as f64).log2().ceil() as i32 - 24);
        let per_kp: Vec<Vec<(Keypoint, Sift)>> = extrema
            .par_iter()
            .map_init(orientation::Scratch::default, |scratch, e| {
                let Some(img) = pyr.get(e.octave).and_then(|oc| oc.gauss.get(e.layer)) else {
                    return Vec::new();
                };
                let scl = p.sigma * ((e.layer as f32 + e.xi) / layers).exp2();
                let sub = if SUBPIXEL_DESCRIPTOR {
                    (e.xc, e.xr)
                } else {
                    (0.0, 0.0)
                };
                let mut oris = Vec::new();
                simd::dominant_orientations(img, e.r, e.c, scl, sub, wrap, scratch, &mut oris);
                // octave pixel → input pixel, in f64 (exact), quantized to a power-of-two grid that
                // f32 represents exactly over the whole image so that a circular shift by an integer
                // number of columns shifts x exactly
                let f = (1u64 << e.octave) as f64 * if up { 0.5 } else { 1.0 };
                let off = if up { -0.25 } else { 0.0 };
                let quant = |v: f64| (v / coord_q).round() * coord_q;
                let mut x = quant((e.c as f64 + e.xc as f64) * f + off);
                let y = quant((e.r as f64 + e.xr as f64) * f + off);
                if wrap {
                    x = x.rem_euclid(out_w);
                    if !(x < out_w) {
                        x = 0.0;
                    }
                } else {
                    x = x.clamp(0.0, out_w - 1.0);
                }
                let (x, y) = (x as f32, y.clamp(0.0, h as f64 - 1.0) as f32);
                let scale = (scl as f64 * f) as f32;
                let octave = e.octave as i32 - i32::from(up);
                oris.into_iter()
                    .map(|ori| {
                        let d = simd::describe(
                            img,
                            e.r,
                            e.c,
                            ori,
                            scl,
                            sub,
                            wrap,
                            p.root_sift,
                            scratch,
                        );
                        let kp = Keypoint {
                            x,
                            y,
                            scale,
                            orientation: ori.to_radians(),
                            response: e.response,
                            octave,
                        };
                        (kp, Sift(d))
                    })
                    .collect()
            })
            .collect();
        for oct in pyr {
            for g in oct.gauss {
                pool.give(g.data);
            }
        }
        let mut feats: Vec<(Keypoint, Sift)> = per_kp.into_iter().flatten().collect();
        feats.sort_by(|a, b| {
            let (ka, kb) = (&a.0, &b.0);
            kb.response
                .total_cmp(&ka.response)
                .then(ka.y.total_cmp(&kb.y))
                .then(ka.x.total_cmp(&kb.x))
                .then(ka.scale.total_cmp(&kb.scale))
                .then(ka.orientation.total_cmp(&kb.orientation))
                .then(ka.octave.cmp(&kb.octave))
                .then(a.1.0.cmp(&b.1.0))
        });
        feats.dedup_by(|a, b| a.0 == b.0 && a.1 == b.1);
        if let Some(m) = p.max_features {
            feats.truncate(m);
        }
        feats
    }
}

impl FeatureExtractor<Sift> for SiftExtractor {
    fn name(&self) -> &str {
        "sift"
    }

    /// Extracts SIFT features; an image too small for one octave gives an empty set.
    fn extract(&self, image: &GrayImage) -> Result<FeatureSet<Sift>> {
        let feats = self.run(image);
        let (kps, descs): (Vec<Keypoint>, Vec<Sift>) = feats.into_iter().unzip();
        FeatureSet::new(kps, descs)
    }
}

#[cfg(test)]
mod tests;
