//! AVX-512 VNNI micro-kernel for byte descriptors (the only module with `unsafe`).
//!
//! Method: a blocked integer GEMM fused with per-lane top-2 selection. Each train descriptor `t`
//! (bytes, unsigned) and each query `q` (stored as `q − 128`, signed bytes) are laid out so that one
//! `vpdpbusd` multiplies 4 consecutive components of 16 train descriptors by the same 4 components of
//! one query and adds them to 16 `i32` lanes. With `dot = Σ (q−128)·t`,
//!
//! `d²(q, t) = |q|² + (|t|² − 256·Σt) − 2·dot = |q|² + c_t − 2·dot`,
//!
//! all in exact `i32` arithmetic (|values| < 2^25 for up to 258 components). A micro-tile of
//! `R` queries × `C·16` train descriptors is accumulated in registers, then folded immediately into a
//! per-query, per-lane running top-2 (`(value, index)` pairs kept in memory; lane `l` sees train
//! indices `≡ l (mod 16)` in increasing order, so a strict `<` keeps the lower index on ties). The full
//! distance matrix is never stored. The per-lane lists are merged by the caller.
//!
//! The safe scalar [`block_scalar`] computes exactly the same per-lane state and is used when the CPU
//! lacks AVX-512 VNNI; a test checks that both give identical state.
#![allow(unsafe_code)]

/// Lanes of one vector (train descriptors per panel).
pub(crate) const LANES: usize = 16;
/// Query rows of the micro-tile.
pub(crate) const R: usize = 6;
/// Train panels (of 16) of the micro-tile.
pub(crate) const C: usize = 4;
/// `i32` values of the per-query state: b1, i1, b2, i2 (16 lanes each).
pub(crate) const STATE: usize = 4 * LANES;
/// Value of an empty state slot / padding train descriptor.
pub(crate) const EMPTY: i32 = i32::MAX;

/// Train descriptors packed in panels of 16 for the kernel.
#[derive(Debug, Clone)]
pub(crate) struct PackedU8 {
    /// Number of 4-component groups (`ceil(dim / 4)`).
    pub kg: usize,
    /// Number of real train descriptors.
    pub n: usize,
    /// Number of panels (a multiple of `C`; padding panels have `c_t = EMPTY`).
    pub panels: usize,
    /// `panels · kg · 64` bytes: panel `p`, group `g`, lane `l`, byte `b` at `((p·kg + g)·16 + l)·4 + b`.
    pub data: Vec<u8>,
    /// `panels · 16` values `c_t = |t|² − 256·Σt` (`EMPTY` for padding).
    pub ct: Vec<i32>,
}

impl PackedU8 {
    /// Packs `n` descriptors of `dim` bytes stored row by row in `rows` (`n·dim` bytes).
    pub fn pack(n: usize, dim: usize, rows: &[u8]) -> Self {
        let kg = dim.div_ceil(4);
        let panels = n.div_ceil(LANES).div_ceil(C) * C;
        let mut data = vec![0u8; panels * kg * 64];
        let mut ct = vec![EMPTY; panels * LANES];
        for (i, r) in rows.chunks_exact(dim.max(1)).take(n).enumerate() {
            let (p, l) = (i / LANES, i % LANES);
            for (g, quad) in r.chunks(4).enumerate() {
                let base = ((p * kg + g) * LANES + l) * 4;
                data[base..base + quad.len()].copy_from_slice(quad);
            }
            let norm: u32 = r.iter().map(|&v| v as u32 * v as u32).sum();
            let sum: u32 = r.iter().map(|&v| v as u32).sum();
            ct[i] = norm as i32 - 256 * sum as i32;
        }
        if dim == 0 {
            ct[..n].fill(0);
        }
        PackedU8 {
            kg,
            n,
            panels,
            data,
            ct,
        }
    }
}

/// Packs `rows` query rows (`rows·dim` bytes in `src`) as signed `q − 128` bytes, `kg·4` bytes a
/// row, padded to a multiple of `R` rows with zero rows; returns the bytes and the norms `|q|²`.
pub(crate) fn pack_queries(rows: usize, dim: usize, kg: usize, src: &[u8]) -> (Vec<u8>, Vec<i32>) {
    let padded = rows.div_ceil(R) * R;
    let stride = kg * 4;
    // 0x80 is −128 as i8: the padding component q = 0 (its train component is 0 too).
    let mut out = vec![0x80u8; padded * stride];
    out[rows * stride..].fill(0);
    let mut norms = vec![0i32; rows];
    if dim == 0 {
        return (out, norms);
    }
    for ((dst, r), norm) in out
        .chunks_exact_mut(stride)
        .zip(src.chunks_exact(dim))
        .zip(norms.iter_mut())
    {
        for (d, &v) in dst.iter_mut().zip(r) {
            *d = v ^ 0x80; // (v − 128) as i8
        }
        *norm = r.iter().map(|&v| v as u32 * v as u32).sum::<u32>() as i32;
    }
    (out, norms)
}

/// Fresh per-query state for `rows` (padded) queries.
pub(crate) fn new_state(rows: usize) -> Vec<i32> {
    let mut s = vec![0i32; rows.div_ceil(R) * R * STATE];
    for row in s.chunks_exact_mut(STATE) {
        row[..LANES].fill(EMPTY);
        row[LANES..2 * LANES].fill(-1);
        row[2 * LANES..3 * LANES].fill(EMPTY);
        row[3 * LANES..].fill(-1);
    }
    s
}

/// Whether the VNNI kernel can run on this CPU.
pub(crate) fn vnni_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vnni")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Folds one candidate `(v, idx)` into a lane's top-2 (strict `<`: earlier index wins ties).
#[inline(always)]
fn fold(st: &mut [i32], lane: usize, v: i32, idx: i32) {
    if v < st[2 * LANES + lane] {
        if v < st[lane] {
            st[2 * LANES + lane] = st[lane];
            st[3 * LANES + lane] = st[LANES + lane];
            st[lane] = v;
            st[LANES + lane] = idx;
        } else {
            st[2 * LANES + lane] = v;
            st[3 * LANES + lane] = idx;
        }
    }
}

/// Safe scalar reference of [`block`]: the same per-lane state, plain loops.
pub(crate) fn block_scalar(q: &[u8], rows: usize, train: &PackedU8, state: &mut [i32]) {
    let kg = train.kg;
    let stride = kg * 4;
    for p in 0..train.panels {
        for r in 0..rows {
            let qr = &q[r * stride..(r + 1) * stride];
            let st = &mut state[r * STATE..(r + 1) * STATE];
            for l in 0..LANES {
                let mut dot = 0i32;
                for g in 0..kg {
                    let base = ((p * kg + g) * LANES + l) * 4;
                    for b in 0..4 {
                        dot += train.data[base + b] as i32 * (qr[g * 4 + b] as i8) as i32;
                    }
                }
                let v = train.ct[p * LANES + l].wrapping_sub(dot.wrapping_mul(2));
                fold(st, l, v, (p * LANES + l) as i32);
            }
        }
    }
}

/// Runs the fastest available kernel on one query block: `q` from [`pack_queries`] (`rows` real rows),
/// `state` from [`new_state`].
pub(crate) fn block(q: &[u8], rows: usize, train: &PackedU8, state: &mut [i32], use_vnni: bool) {
    #[cfg(target_arch = "x86_64")]
    if use_vnni && vnni_available() {
        let padded = rows.div_ceil(R) * R;
        if q.len() >= padded * train.kg * 4
            && state.len() >= padded * STATE
            && train.data.len() >= train.panels * train.kg * 64
            && train.ct.len() >= train.panels * LANES
            && train.panels.is_multiple_of(C)
        {
            // SAFETY: the CPU supports avx512f/bw/vnni (checked just above), and the buffer sizes
            // the kernel reads and writes were checked against `padded`, `kg` and `panels`.
            unsafe { x86::block_vnni(q, padded, train, state) };
            return;
        }
    }
    let _ = use_vnni;
    block_scalar(q, rows, train, state);
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{C, LANES, PackedU8, R, STATE};
    use std::arch::x86_64::*;

    /// VNNI kernel over one padded query block (`rows` a multiple of `R`).
    ///
    /// # Safety
    /// The CPU must support avx512f, avx512bw and avx512vnni; `q.len() ≥ rows·kg·4`,
    /// `state.len() ≥ rows·STATE`, `train.data.len() ≥ panels·kg·64`, `train.ct.len() ≥ panels·16`,
    /// `panels % C == 0`, `rows % R == 0`.
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    pub(super) unsafe fn block_vnni(q: &[u8], rows: usize, train: &PackedU8, state: &mut [i32]) {
        let kg = train.kg;
        let stride = kg * 4;
        let qp = q.as_ptr();
        let tp = train.data.as_ptr();
        let sp = state.as_mut_ptr();
        let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let mut jc = 0;
        while jc < train.panels {
            let mut ct = [_mm512_setzero_si512(); C];
            let mut idx = [_mm512_setzero_si512(); C];
            for c in 0..C {
                // SAFETY: (jc + c + 1)·16 ≤ panels·16 ≤ ct.len().
                ct[c] =
                    unsafe { _mm512_loadu_si512(train.ct.as_ptr().add((jc + c) * LANES).cast()) };
                idx[c] = _mm512_add_epi32(iota, _mm512_set1_epi32(((jc + c) * LANES) as i32));
            }
            // SAFETY: panel jc starts at jc·kg·64 < data.len().
            let panel = unsafe { tp.add(jc * kg * 64) };
            let mut ir = 0;
            while ir < rows {
                let mut acc = [[_mm512_setzero_si512(); C]; R];
                // SAFETY: row ir + R − 1 ends at (ir + R)·stride ≤ q.len().
                let qrow = unsafe { qp.add(ir * stride) };
                for g in 0..kg {
                    let mut b = [_mm512_setzero_si512(); C];
                    for (c, bc) in b.iter_mut().enumerate() {
                        // SAFETY: panel jc + c, group g: offset ((c·kg + g)·64) + 64 ≤ remaining
                        // C·kg·64 bytes of the C panels starting at `panel`.
                        *bc = unsafe { _mm512_loadu_si512(panel.add((c * kg + g) * 64).cast()) };
                    }
                    for (r, accr) in acc.iter_mut().enumerate() {
                        // SAFETY: byte offset r·stride + 4g + 4 ≤ R·stride within the R rows.
                        let a = unsafe {
                            _mm512_set1_epi32(
                                qrow.add(r * stride + g * 4).cast::<i32>().read_unaligned(),
                            )
                        };
                        for c in 0..C {
                            accr[c] = _mm512_dpbusd_epi32(accr[c], b[c], a);
                        }
                    }
                }
                for (r, accr) in acc.iter().enumerate() {
                    // SAFETY: state row ir + r < rows; STATE i32 values from its start.
                    let st = unsafe { sp.add((ir + r) * STATE) };
                    let mut v = [_mm512_setzero_si512(); C];
                    // SAFETY: b2 is at offset 2·16 within the state row.
                    let b2 = unsafe { _mm512_loadu_si512(st.add(2 * LANES).cast()) };
                    let mut any: u16 = 0;
                    for c in 0..C {
                        v[c] = _mm512_sub_epi32(ct[c], _mm512_add_epi32(accr[c], accr[c]));
                        any |= _mm512_cmplt_epi32_mask(v[c], b2);
                    }
                    if any == 0 {
                        continue;
                    }
                    // SAFETY: the four 16-lane vectors of the state row.
                    unsafe {
                        let mut b1 = _mm512_loadu_si512(st.cast());
                        let mut i1 = _mm512_loadu_si512(st.add(LANES).cast());
                        let mut b2 = b2;
                        let mut i2 = _mm512_loadu_si512(st.add(3 * LANES).cast());
                        for c in 0..C {
                            let lt1 = _mm512_cmplt_epi32_mask(v[c], b1);
                            let lt2 = _mm512_cmplt_epi32_mask(v[c], b2);
                            b2 = _mm512_mask_mov_epi32(b2, lt2, v[c]);
                            i2 = _mm512_mask_mov_epi32(i2, lt2, idx[c]);
                            b2 = _mm512_mask_mov_epi32(b2, lt1, b1);
                            i2 = _mm512_mask_mov_epi32(i2, lt1, i1);
                            b1 = _mm512_mask_mov_epi32(b1, lt1, v[c]);
                            i1 = _mm512_mask_mov_epi32(i1, lt1, idx[c]);
                        }
                        _mm512_storeu_si512(st.cast(), b1);
                        _mm512_storeu_si512(st.add(LANES).cast(), i1);
                        _mm512_storeu_si512(st.add(2 * LANES).cast(), b2);
                        _mm512_storeu_si512(st.add(3 * LANES).cast(), i2);
                    }
                }
                ir += R;
            }
            jc += C;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn vnni_and_scalar_kernels_give_identical_state() {
        if !vnni_available() {
            eprintln!("no AVX-512 VNNI on this CPU: only the scalar kernel runs");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for &(n, m, dim) in &[
            (1, 1, 128),
            (7, 70, 128),
            (13, 129, 5),
            (25, 200, 130),
            (6, 64, 1),
        ] {
            let q: Vec<u8> = (0..n * dim).map(|_| rng.random()).collect();
            let t: Vec<u8> = (0..m * dim)
                .map(|_| rng.random_range(0..4u8) * 60)
                .collect();
            let packed = PackedU8::pack(m, dim, &t);
            let (qp, _) = pack_queries(n, dim, packed.kg, &q);
            let mut s1 = new_state(n);
            let mut s2 = new_state(n);
            block(&qp, n, &packed, &mut s1, true);
            block_scalar(&qp, n, &packed, &mut s2);
            assert_eq!(s1[..n * STATE], s2[..n * STATE], "n={n} m={m} dim={dim}");
        }
    }
}
