//! Runtime dispatch of the hot kernels to an AVX2 build of the *same* Rust code.
//!
//! The kernels are written once (portable, `#[inline(always)]`) and instantiated twice: as is
//! (baseline SSE2 on x86-64) and inside `#[target_feature(enable = "avx2")]` wrappers, where the
//! auto-vectorizer uses 8-lane registers. No FMA is enabled and Rust never contracts or reassociates
//! floating-point operations, so both instantiations perform the same IEEE operations in the same
//! order and give bit-identical results (tested below).
#![allow(unsafe_code)]

use super::detect::{DetectConfig, Extremum, scan_rows_impl};
use super::scale_space::{Octave, Plane, blur_rows_impl};
use super::{
    descriptor::describe_impl, orientation::Scratch, orientation::dominant_orientations_impl,
};

#[cfg(test)]
static FORCE_PORTABLE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether the AVX2 instantiation may be used.
#[inline]
fn use_avx2() -> bool {
    #[cfg(test)]
    if FORCE_PORTABLE.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn blur_rows_avx2(src: &Plane, y0: usize, out: &mut [f32], k: &[f32], wrap: bool) {
    blur_rows_impl(src, y0, out, k, wrap)
}

/// Blurs rows `y0 ..` of `src` into `out` (see [`blur_rows_impl`]).
pub(crate) fn blur_rows(src: &Plane, y0: usize, out: &mut [f32], k: &[f32], wrap: bool) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (checked at run time by `use_avx2`).
        return unsafe { blur_rows_avx2(src, y0, out, k, wrap) };
    }
    blur_rows_impl(src, y0, out, k, wrap)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn describe_avx2(
    img: &Plane,
    r: usize,
    c: usize,
    ori: f32,
    scl: f32,
    sub: (f32, f32),
    wrap: bool,
    root: bool,
    s: &mut Scratch,
) -> [u8; 128] {
    describe_impl(img, r, c, ori, scl, sub, wrap, root, s)
}

/// The SIFT descriptor (see [`describe_impl`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn describe(
    img: &Plane,
    r: usize,
    c: usize,
    ori: f32,
    scl: f32,
    sub: (f32, f32),
    wrap: bool,
    root: bool,
    s: &mut Scratch,
) -> [u8; 128] {
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (checked at run time by `use_avx2`).
        return unsafe { describe_avx2(img, r, c, ori, scl, sub, wrap, root, s) };
    }
    describe_impl(img, r, c, ori, scl, sub, wrap, root, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn orientations_avx2(
    img: &Plane,
    r: usize,
    c: usize,
    scl: f32,
    sub: (f32, f32),
    wrap: bool,
    s: &mut Scratch,
    out: &mut Vec<f32>,
) {
    dominant_orientations_impl(img, r, c, scl, sub, wrap, s, out)
}

/// The dominant orientations (see [`dominant_orientations_impl`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn dominant_orientations(
    img: &Plane,
    r: usize,
    c: usize,
    scl: f32,
    sub: (f32, f32),
    wrap: bool,
    s: &mut Scratch,
    out: &mut Vec<f32>,
) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (checked at run time by `use_avx2`).
        return unsafe { orientations_avx2(img, r, c, scl, sub, wrap, s, out) };
    }
    dominant_orientations_impl(img, r, c, scl, sub, wrap, s, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scan_rows_avx2(
    oct: &Octave,
    o: usize,
    rows: std::ops::Range<usize>,
    cfg: &DetectConfig,
    out: &mut Vec<Extremum>,
) {
    scan_rows_impl(oct, o, rows, cfg, out)
}

/// Extrema of all DoG layers over `rows` (see [`scan_rows_impl`]).
pub(crate) fn scan_rows(
    oct: &Octave,
    o: usize,
    rows: std::ops::Range<usize>,
    cfg: &DetectConfig,
    out: &mut Vec<Extremum>,
) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (checked at run time by `use_avx2`).
        return unsafe { scan_rows_avx2(oct, o, rows, cfg, out) };
    }
    scan_rows_impl(oct, o, rows, cfg, out)
}

#[cfg(test)]
pub(crate) fn set_force_portable(v: bool) {
    FORCE_PORTABLE.store(v, std::sync::atomic::Ordering::Relaxed);
}
