//! Exact squared distances between byte descriptors (AVX2 kernel with a scalar fallback).
#![allow(unsafe_code)]

/// Exact squared Euclidean distance of two 128-byte descriptors, in integers (never overflows:
/// at most `128 · 255² < 2³²`).
///
/// Uses an AVX2 `vpmaddwd` kernel when the CPU has AVX2 (runtime detection), otherwise
/// [`dist_sq_u8_scalar`]; both give the identical (exact integer) result.
#[inline]
pub fn dist_sq_u8(a: &[u8; 128], b: &[u8; 128]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: `has_avx2` checked at run time that the CPU supports AVX2, the only target
            // feature `dist_sq_u8_avx2` enables.
            return unsafe { x86::dist_sq_u8_avx2(a, b) };
        }
    }
    dist_sq_u8_scalar(a, b)
}

/// Portable reference of [`dist_sq_u8`].
#[inline]
pub fn dist_sq_u8_scalar(a: &[u8; 128], b: &[u8; 128]) -> u32 {
    let mut acc = [0u32; 16];
    for (ca, cb) in a.chunks_exact(16).zip(b.chunks_exact(16)) {
        for k in 0..16 {
            let d = ca[k] as i32 - cb[k] as i32;
            acc[k] += (d * d) as u32;
        }
    }
    acc.iter().sum()
}

#[cfg(target_arch = "x86_64")]
#[inline]
fn has_avx2() -> bool {
    // std caches the detection itself.
    std::is_x86_feature_detected!("avx2")
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// AVX2 kernel: widen to i16, subtract, `vpmaddwd` (pairs of squares into i32), add.
    #[target_feature(enable = "avx2")]
    pub(super) fn dist_sq_u8_avx2(a: &[u8; 128], b: &[u8; 128]) -> u32 {
        let mut acc = _mm256_setzero_si256();
        for k in 0..8 {
            let o = k * 16;
            // SAFETY: `o + 16 ≤ 128`, so both 16-byte unaligned loads stay inside the arrays.
            let (va, vb) = unsafe {
                (
                    _mm_loadu_si128(a.as_ptr().add(o) as *const __m128i),
                    _mm_loadu_si128(b.as_ptr().add(o) as *const __m128i),
                )
            };
            let d = _mm256_sub_epi16(_mm256_cvtepu8_epi16(va), _mm256_cvtepu8_epi16(vb));
            acc = _mm256_add_epi32(acc, _mm256_madd_epi16(d, d));
        }
        let lo = _mm256_castsi256_si128(acc);
        let hi = _mm256_extracti128_si256::<1>(acc);
        let s = _mm_add_epi32(lo, hi);
        let s = _mm_add_epi32(s, _mm_shuffle_epi32::<0b01_00_11_10>(s));
        let s = _mm_add_epi32(s, _mm_shuffle_epi32::<0b10_11_00_01>(s));
        _mm_cvtsi128_si32(s) as u32
    }
}

/// The two best `(distance, index)` pairs seen so far, ordered by distance then index.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Top2 {
    pub first: (u32, u32),
    pub second: (u32, u32),
}

impl Top2 {
    pub const EMPTY: Top2 = Top2 {
        first: (u32::MAX, u32::MAX),
        second: (u32::MAX, u32::MAX),
    };

    /// Offers candidate `idx` at distance `d`; ties go to the lower index, whatever the order of
    /// the offers. An index must be offered at most once.
    #[inline]
    pub fn offer(&mut self, d: u32, idx: u32) {
        let c = (d, idx);
        if c < self.first {
            self.second = self.first;
            self.first = c;
        } else if c < self.second {
            self.second = c;
        }
    }

    /// As `Neighbors2` (entries with index `u32::MAX` are absent).
    pub fn to_neighbors(self) -> topomap_traits::Neighbors2 {
        let conv = |(d, i): (u32, u32)| (i != u32::MAX).then_some((i, d as f32));
        topomap_traits::Neighbors2 {
            first: conv(self.first),
            second: conv(self.second),
        }
    }
}

/// Runs [`crate::matcher::bucket_block`] compiled for the best available x86 SIMD level
/// (AVX-512F, else AVX2, else the baseline). The code is the same on every path and no
/// floating-point contraction happens (Rust never fuses `a * b + c`; lanes are independent
/// points), so results are bit-identical on every path.
#[inline]
pub(crate) fn bucket_block<const D: usize>(
    t: &crate::forest::BucketTree<D>,
    pca: &crate::pca::Pca,
    train: &[topomap_traits::Sift],
    q: &[topomap_traits::Sift],
    p: &crate::matcher::KdTreeParams,
    out: &mut Vec<topomap_traits::Neighbors2>,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx512f() {
            // SAFETY: `has_avx512f` checked at run time that the CPU supports AVX-512F.
            return unsafe { simd_levels::bucket_block_avx512(t, pca, train, q, p, out) };
        }
        if has_avx2() {
            // SAFETY: `has_avx2` checked at run time that the CPU supports AVX2.
            return unsafe { simd_levels::bucket_block_avx2(t, pca, train, q, p, out) };
        }
    }
    crate::matcher::bucket_block(t, pca, train, q, p, out)
}

/// [`crate::Pca::project_fast`] with `W` lanes, compiled for the best SIMD level (identical
/// results on every path: fixed order, no contraction).
#[inline]
pub(crate) fn project_lanes<const W: usize>(
    pca: &crate::pca::Pca,
    ds: &[topomap_traits::Sift],
) -> Vec<[f32; crate::pca::MAX_DIMS]> {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx512f() {
            // SAFETY: `has_avx512f` checked at run time that the CPU supports AVX-512F.
            return unsafe { simd_levels::project_avx512::<W>(pca, ds) };
        }
        if has_avx2() {
            // SAFETY: `has_avx2` checked at run time that the CPU supports AVX2.
            return unsafe { simd_levels::project_avx2::<W>(pca, ds) };
        }
    }
    pca.project_lanes_body::<W>(ds)
}

/// [`crate::scan::leaf_keys_body`] compiled for the best SIMD level (identical results).
#[inline]
pub(crate) fn leaf_keys(
    lo: &[f32],
    hi: &[f32],
    centre: &[f32],
    dims: usize,
    q: &[f32; crate::pca::MAX_DIMS],
    key: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx512f() {
            // SAFETY: `has_avx512f` checked at run time that the CPU supports AVX-512F.
            return unsafe { simd_levels::leaf_keys_avx512(lo, hi, centre, dims, q, key) };
        }
        if has_avx2() {
            // SAFETY: `has_avx2` checked at run time that the CPU supports AVX2.
            return unsafe { simd_levels::leaf_keys_avx2(lo, hi, centre, dims, q, key) };
        }
    }
    crate::scan::leaf_keys_body(lo, hi, centre, dims, q, key)
}

/// Builds a [`crate::forest::BucketTree`] (projection included) compiled for the best SIMD level;
/// bit-identical on every path (see [`bucket_block`]).
#[inline]
pub(crate) fn build_bucket<const D: usize>(
    pca: &crate::pca::Pca,
    train: &[topomap_traits::Sift],
    leaf: usize,
) -> crate::forest::BucketTree<D> {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx512f() {
            // SAFETY: `has_avx512f` checked at run time that the CPU supports AVX-512F.
            return unsafe { simd_levels::build_avx512(pca, train, leaf) };
        }
        if has_avx2() {
            // SAFETY: `has_avx2` checked at run time that the CPU supports AVX2.
            return unsafe { simd_levels::build_avx2(pca, train, leaf) };
        }
    }
    crate::forest::BucketTree::build(pca, train, leaf)
}

/// Whether the CPU has AVX-512F (run-time detection, cached by std).
#[cfg(target_arch = "x86_64")]
#[inline]
fn has_avx512f() -> bool {
    // std caches the detection itself.
    std::is_x86_feature_detected!("avx512f")
}

#[cfg(target_arch = "x86_64")]
mod simd_levels {
    use crate::forest::BucketTree;
    use crate::matcher::{KdTreeParams, bucket_block};
    use crate::pca::Pca;
    use topomap_traits::{Neighbors2, Sift};

    #[target_feature(enable = "avx512f")]
    pub(super) fn bucket_block_avx512<const D: usize>(
        t: &BucketTree<D>,
        pca: &Pca,
        train: &[Sift],
        q: &[Sift],
        p: &KdTreeParams,
        out: &mut Vec<Neighbors2>,
    ) {
        bucket_block(t, pca, train, q, p, out)
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn bucket_block_avx2<const D: usize>(
        t: &BucketTree<D>,
        pca: &Pca,
        train: &[Sift],
        q: &[Sift],
        p: &KdTreeParams,
        out: &mut Vec<Neighbors2>,
    ) {
        bucket_block(t, pca, train, q, p, out)
    }

    #[target_feature(enable = "avx512f")]
    pub(super) fn project_avx512<const W: usize>(
        pca: &Pca,
        ds: &[Sift],
    ) -> Vec<[f32; crate::pca::MAX_DIMS]> {
        pca.project_lanes_body::<W>(ds)
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn project_avx2<const W: usize>(
        pca: &Pca,
        ds: &[Sift],
    ) -> Vec<[f32; crate::pca::MAX_DIMS]> {
        pca.project_lanes_body::<W>(ds)
    }

    #[target_feature(enable = "avx512f")]
    pub(super) fn leaf_keys_avx512(
        lo: &[f32],
        hi: &[f32],
        centre: &[f32],
        dims: usize,
        q: &[f32; crate::pca::MAX_DIMS],
        key: &mut [f32],
    ) {
        crate::scan::leaf_keys_body(lo, hi, centre, dims, q, key)
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn leaf_keys_avx2(
        lo: &[f32],
        hi: &[f32],
        centre: &[f32],
        dims: usize,
        q: &[f32; crate::pca::MAX_DIMS],
        key: &mut [f32],
    ) {
        crate::scan::leaf_keys_body(lo, hi, centre, dims, q, key)
    }

    #[target_feature(enable = "avx512f")]
    pub(super) fn build_avx512<const D: usize>(
        pca: &Pca,
        train: &[Sift],
        leaf: usize,
    ) -> BucketTree<D> {
        BucketTree::build(pca, train, leaf)
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn build_avx2<const D: usize>(
        pca: &Pca,
        train: &[Sift],
        leaf: usize,
    ) -> BucketTree<D> {
        BucketTree::build(pca, train, leaf)
    }
}

/// Hints the CPU to fetch `d` into the cache (no effect on results).
#[inline(always)]
pub(crate) fn prefetch(d: &topomap_traits::Sift) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = d.0.as_ptr() as *const i8;
        // SAFETY: prefetching never faults and `p`, `p + 64` and `p + 127` point into the
        // 128-byte array `d.0`.
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>(p);
            _mm_prefetch::<_MM_HINT_T0>(p.add(64));
            _mm_prefetch::<_MM_HINT_T0>(p.add(127));
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = d;
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn simd_and_scalar_distances_are_identical() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut cases = vec![([0u8; 128], [255u8; 128]), ([255u8; 128], [0u8; 128])];
        for _ in 0..2000 {
            let mut a = [0u8; 128];
            let mut b = [0u8; 128];
            rng.fill(&mut a[..]);
            rng.fill(&mut b[..]);
            cases.push((a, b));
        }
        for (a, b) in &cases {
            let s = dist_sq_u8_scalar(a, b);
            assert_eq!(dist_sq_u8(a, b), s);
            #[cfg(target_arch = "x86_64")]
            if has_avx2() {
                // SAFETY: AVX2 detected just above.
                assert_eq!(unsafe { x86::dist_sq_u8_avx2(a, b) }, s);
            }
            let ta = topomap_traits::Sift(*a);
            let tb = topomap_traits::Sift(*b);
            use topomap_traits::Descriptor;
            assert_eq!(s as f32, ta.distance_sq(&tb));
        }
        assert_eq!(dist_sq_u8_scalar(&[0; 128], &[255; 128]), 128 * 255 * 255);
    }

    #[test]
    fn simd_levels_give_identical_matches() {
        use crate::matcher::tests::{clustered, perturbed};
        let train = clustered(3000, 20, 10.0, 3);
        let query = perturbed(&train[..100], 4.0, 4);
        let pca = crate::Pca::fit(&train, 16).unwrap();
        let params = crate::KdTreeParams {
            dims: 16,
            ..Default::default()
        };
        let base = crate::forest::BucketTree::<16>::build(&pca, &train, params.leaf_size);
        let mut a = Vec::new();
        crate::matcher::bucket_block(&base, &pca, &train, &query, &params, &mut a);
        let fast = build_bucket::<16>(&pca, &train, params.leaf_size);
        let mut b = Vec::new();
        bucket_block(&fast, &pca, &train, &query, &params, &mut b);
        assert_eq!(a, b);
    }
}
