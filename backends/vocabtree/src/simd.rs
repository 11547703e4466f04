//! Nearest-centre search over byte descriptors, with an AVX2 build of the same integer code.
//!
//! The kernel is plain Rust (exact `i32` sums of squared byte differences; ties → lower index).
//! [`nearest`] runs it compiled with AVX2 when the CPU has it (runtime detection) and otherwise
//! the baseline build; both are the same integer arithmetic, so results are identical (tested).
#![allow(unsafe_code)]

const DIM: usize = 128;

/// Squared Euclidean distance of two byte vectors (exact).
#[inline(always)]
pub(crate) fn dist_body(a: &[u8; DIM], b: &[u8; DIM]) -> u32 {
    // 16 independent lanes so the compiler vectorizes with widening multiplies.
    let mut acc = [0i32; 16];
    for c in 0..DIM / 16 {
        for j in 0..16 {
            let d = a[c * 16 + j] as i16 - b[c * 16 + j] as i16;
            acc[j] += d as i32 * d as i32;
        }
    }
    acc.iter().sum::<i32>() as u32
}

#[inline(always)]
fn nearest_body(d: &[u8; DIM], centres: &[[u8; DIM]]) -> (usize, u32) {
    let mut best = 0usize;
    let mut bd = u32::MAX;
    for (i, c) in centres.iter().enumerate() {
        let dd = dist_body(d, c);
        if dd < bd {
            bd = dd;
            best = i;
        }
    }
    (best, bd)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn nearest_avx2(d: &[u8; DIM], centres: &[[u8; DIM]]) -> (usize, u32) {
    nearest_body(d, centres)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn dist_avx2(a: &[u8; DIM], b: &[u8; DIM]) -> u32 {
    dist_body(a, b)
}

#[cfg(target_arch = "x86_64")]
#[inline]
fn has_avx2() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// Index of the nearest centre (ties → lower index; 0 for an empty list) and its squared distance.
#[inline]
pub(crate) fn nearest(d: &[u8; DIM], centres: &[[u8; DIM]]) -> (usize, u32) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2 (checked at runtime just above); the function only
        // computes integer arithmetic on the given slices.
        return unsafe { nearest_avx2(d, centres) };
    }
    nearest_body(d, centres)
}

/// Squared distance (dispatching like [`nearest`]).
#[inline]
pub(crate) fn dist(a: &[u8; DIM], b: &[u8; DIM]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: AVX2 checked at runtime just above; integer arithmetic only.
        return unsafe { dist_avx2(a, b) };
    }
    dist_body(a, b)
}

/// The baseline build, for the equivalence test.
#[cfg(test)]
pub(crate) fn nearest_scalar(d: &[u8; DIM], centres: &[[u8; DIM]]) -> (usize, u32) {
    nearest_body(d, centres)
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn simd_and_scalar_paths_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut v = || {
            let mut a = [0u8; DIM];
            for x in a.iter_mut() {
                *x = if rng.random::<bool>() {
                    rng.random()
                } else {
                    255
                };
            }
            a
        };
        let centres: Vec<[u8; DIM]> = (0..37).map(|_| v()).collect();
        for _ in 0..500 {
            let d = v();
            assert_eq!(nearest(&d, &centres), nearest_scalar(&d, &centres));
            for c in &centres[..3] {
                let naive: u32 = d
                    .iter()
                    .zip(c.iter())
                    .map(|(a, b)| ((*a as i32 - *b as i32).pow(2)) as u32)
                    .sum();
                assert_eq!(dist(&d, c), naive);
                assert_eq!(dist_body(&d, c), naive);
            }
        }
        // Ties → lower index; extreme values.
        let z = [0u8; DIM];
        let f = [255u8; DIM];
        assert_eq!(nearest(&z, &[f, z, z]), (1, 0));
        assert_eq!(dist(&z, &f), 128 * 255 * 255);
        assert_eq!(nearest(&z, &[]), (0, u32::MAX));
    }
}
