//! Exact 128-d distances of a few queries to one leaf with the AVX-512 VNNI integer kernel
//! (the only module besides `dist` with `unsafe`), following `topomap-brute`'s kernel.
//!
//! Train descriptors `t` (unsigned bytes) are packed in panels of 16: one `vpdpbusd` multiplies 4
//! components of 16 train descriptors by the same 4 components of one query stored as `q − 128`
//! (signed bytes). With `dot = Σ (q − 128)·t`, `d²(q, t) − |q|² = c_t − 2·dot` where
//! `c_t = |t|² − 256·Σt`, exact in `i32`. A tile of [`R`] queries × 64 train descriptors is
//! accumulated in registers and folded into a per-query, per-lane top-2 of `(value, position)`;
//! lane `l` sees positions `≡ l (mod 16)` in increasing order and a strict `<` keeps the lower
//! position on ties. [`group_scalar`] is the safe reference, identical state (tested).
#![allow(unsafe_code)]

/// Lanes of a panel.
pub(crate) const LANES: usize = 16;
/// Panels per tile (leaves are padded to a multiple of `C · LANES` positions).
pub(crate) const C: usize = 4;
/// Queries per tile.
pub(crate) const R: usize = 6;
/// `i32` values of one query's state: b1, i1, b2, i2 (16 lanes each).
pub(crate) const STATE: usize = 4 * LANES;
/// Empty slot / padding value.
pub(crate) const EMPTY: i32 = i32::MAX;
/// Bytes per panel (32 groups of 4 components × 16 lanes).
pub(crate) const PANEL: usize = 128 * LANES;

/// Appends `ds` to `data`/`ct` in panel layout, padded to a multiple of `C · LANES` positions.
pub(crate) fn pack_into<'a>(
    ds: impl ExactSizeIterator<Item = &'a [u8; 128]>,
    data: &mut Vec<u8>,
    ct: &mut Vec<i32>,
) {
    let n = ds.len().div_ceil(C * LANES) * C * LANES;
    let base = data.len();
    data.resize(base + n / LANES * PANEL, 0);
    let c0 = ct.len();
    ct.resize(c0 + n, EMPTY);
    let panels = data[base..].chunks_exact_mut(PANEL);
    let cts = ct[c0..].chunks_exact_mut(LANES);
    let mut ds = ds;
    for (panel, cp) in panels.zip(cts) {
        for (l, (d, c)) in ds.by_ref().take(LANES).zip(cp.iter_mut()).enumerate() {
            for (g, (dst, quad)) in panel
                .chunks_exact_mut(4 * LANES)
                .zip(d.chunks_exact(4))
                .enumerate()
            {
                let _ = g;
                dst[l * 4..l * 4 + 4].copy_from_slice(quad);
            }
            let mut norm = 0i32;
            let mut sum = 0i32;
            for &v in d.iter() {
                norm += v as i32 * v as i32;
                sum += v as i32;
            }
            *c = norm - 256 * sum;
        }
    }
}

/// A PCA projection of at most 16 dimensions quantized to `i8` weights (per-row scale), for
/// the `vpdpbusd` projection kernel: `y_k = (Σ_j x_j·w_kj − Σ_j μ_j·w_kj) / s_k`. The integer
/// sums are exact, so every path gives identical values.
pub(crate) struct ProjQ {
    /// Group `g` (components `4g … 4g+3`), lane `k` (output), byte `b`: `w[(g·16 + k)·4 + b]`.
    w: Vec<u8>,
    inv: [f32; LANES],
    off: [f32; LANES],
    dims: usize,
}

impl ProjQ {
    /// Quantizes `pca` (`None` when it has more than 16 dimensions).
    pub(crate) fn new(pca: &crate::pca::Pca) -> Option<ProjQ> {
        let rows = pca.rows();
        if rows.len() > LANES {
            return None;
        }
        let mut w = vec![0u8; 32 * 64];
        let mut inv = [0f32; LANES];
        let mut off = [0f32; LANES];
        for (k, row) in rows.iter().enumerate() {
            let m = row.iter().fold(0f32, |a, &v| a.max(v.abs()));
            let s = if m > 0.0 { 127.0 / m } else { 1.0 };
            inv[k] = 1.0 / s;
            let mut o = 0f64;
            for (j, &v) in row.iter().enumerate() {
                let q = (v * s).round().clamp(-127.0, 127.0) as i8;
                w[((j / 4) * LANES + k) * 4 + j % 4] = q as u8;
                o += q as f64 * pca.mean()[j] as f64;
            }
            off[k] = o as f32;
        }
        Some(ProjQ {
            w,
            inv,
            off,
            dims: rows.len(),
        })
    }

    /// Projects `ds` (first `dims` values of each output set, the rest zero).
    pub(crate) fn project(&self, ds: &[topomap_traits::Sift]) -> Vec<[f32; crate::pca::MAX_DIMS]> {
        let mut acc = vec![[0i32; LANES]; ds.len()];
        #[cfg(target_arch = "x86_64")]
        let done = if vnni_available() && self.w.len() == 32 * 64 {
            // SAFETY: avx512f/bw/vnni checked; `w` holds 32 groups of 64 bytes.
            unsafe { x86::project_vnni(ds, &self.w, &mut acc) };
            true
        } else {
            false
        };
        #[cfg(not(target_arch = "x86_64"))]
        let done = false;
        if !done {
            project_scalar(ds, &self.w, &mut acc);
        }
        acc.iter()
            .map(|a| {
                let mut o = [0f32; crate::pca::MAX_DIMS];
                for k in 0..self.dims {
                    o[k] = (a[k] as f32 - self.off[k]) * self.inv[k];
                }
                o
            })
            .collect()
    }
}

/// Safe reference of the projection kernel (exact integer sums).
pub(crate) fn project_scalar(ds: &[topomap_traits::Sift], w: &[u8], acc: &mut [[i32; LANES]]) {
    for (a, d) in acc.iter_mut().zip(ds) {
        *a = [0; LANES];
        for (j, &x) in d.0.iter().enumerate() {
            for (k, ak) in a.iter_mut().enumerate() {
                let wv = w
                    .get(((j / 4) * LANES + k) * 4 + j % 4)
                    .copied()
                    .unwrap_or(0) as i8;
                *ak += x as i32 * wv as i32;
            }
        }
    }
}

/// A query as signed `q − 128` bytes.
pub(crate) fn pack_query(q: &[u8; 128]) -> [u8; 128] {
    let mut o = [0u8; 128];
    for (o, &v) in o.iter_mut().zip(q) {
        *o = v ^ 0x80;
    }
    o
}

/// Resets `R` query states.
pub(crate) fn reset(state: &mut [i32; R * STATE]) {
    for row in state.chunks_exact_mut(STATE) {
        row[..LANES].fill(EMPTY);
        row[LANES..2 * LANES].fill(-1);
        row[2 * LANES..3 * LANES].fill(EMPTY);
        row[3 * LANES..].fill(-1);
    }
}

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

/// Safe reference of [`group`]: folds every position of the leaf (`data`, `ct`) into the states
/// of the `R` queries `q` (signed bytes).
pub(crate) fn group_scalar(
    q: &[[u8; 128]; R],
    data: &[u8],
    ct: &[i32],
    state: &mut [i32; R * STATE],
) {
    let panels = (data.len() / PANEL).min(ct.len() / LANES);
    for p in 0..panels {
        for (r, qr) in q.iter().enumerate() {
            let st = &mut state[r * STATE..(r + 1) * STATE];
            for l in 0..LANES {
                let mut dot = 0i32;
                for g in 0..32 {
                    let base = p * PANEL + (g * LANES + l) * 4;
                    for b in 0..4 {
                        dot += data[base + b] as i32 * (qr[g * 4 + b] as i8) as i32;
                    }
                }
                let v = ct[p * LANES + l].wrapping_sub(dot.wrapping_mul(2));
                fold(st, l, v, (p * LANES + l) as i32);
            }
        }
    }
}

/// Whether the VNNI kernel can run (run-time detection, cached by std).
pub(crate) fn vnni_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        // std caches the detection itself.
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vnni")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs the fastest kernel: same state as [`group_scalar`].
#[inline]
pub(crate) fn group(q: &[[u8; 128]; R], data: &[u8], ct: &[i32], state: &mut [i32; R * STATE]) {
    #[cfg(target_arch = "x86_64")]
    {
        let panels = data.len() / PANEL;
        if vnni_available() && ct.len() == panels * LANES && panels.is_multiple_of(C) {
            // SAFETY: the CPU supports avx512f/bw/vnni (checked above); `data` holds `panels`
            // panels, `ct` `panels · 16` values and `panels` is a multiple of `C`.
            unsafe { x86::group_vnni(q, data, ct, panels, state) };
            return;
        }
    }
    group_scalar(q, data, ct, state);
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{C, LANES, PANEL, R, STATE};
    use std::arch::x86_64::*;

    /// `acc[i][k] = Σ_j ds[i]_j · (w_kj as i8)`, 16 outputs per `vpdpbusd` step.
    ///
    /// # Safety
    /// avx512f/bw/vnni available; `w.len() ≥ 32 · 64`.
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    pub(super) unsafe fn project_vnni(
        ds: &[topomap_traits::Sift],
        w: &[u8],
        acc: &mut [[i32; LANES]],
    ) {
        let mut wv = [_mm512_setzero_si512(); 32];
        for (g, v) in wv.iter_mut().enumerate() {
            // SAFETY: g · 64 + 64 ≤ 32 · 64 ≤ w.len().
            *v = unsafe { _mm512_loadu_si512(w.as_ptr().add(g * 64).cast()) };
        }
        for (a, d) in acc.iter_mut().zip(ds) {
            let mut s0 = _mm512_setzero_si512();
            let mut s1 = _mm512_setzero_si512();
            for g in (0..32).step_by(2) {
                // SAFETY: bytes 4g … 4g + 7 of the 128-byte descriptor.
                let (x0, x1) = unsafe {
                    let p = d.0.as_ptr().add(g * 4).cast::<i32>();
                    (p.read_unaligned(), p.add(1).read_unaligned())
                };
                s0 = _mm512_dpbusd_epi32(s0, _mm512_set1_epi32(x0), wv[g]);
                s1 = _mm512_dpbusd_epi32(s1, _mm512_set1_epi32(x1), wv[g + 1]);
            }
            // SAFETY: `a` is 16 i32 values.
            unsafe { _mm512_storeu_si512(a.as_mut_ptr().cast(), _mm512_add_epi32(s0, s1)) };
        }
    }

    /// # Safety
    /// avx512f/bw/vnni available; `data.len() ≥ panels · PANEL`, `ct.len() ≥ panels · 16`,
    /// `panels % C == 0`.
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    pub(super) unsafe fn group_vnni(
        q: &[[u8; 128]; R],
        data: &[u8],
        ct: &[i32],
        panels: usize,
        state: &mut [i32; R * STATE],
    ) {
        let tp = data.as_ptr();
        let sp = state.as_mut_ptr();
        let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let mut jc = 0;
        while jc < panels {
            let mut ctv = [_mm512_setzero_si512(); C];
            let mut idx = [_mm512_setzero_si512(); C];
            for c in 0..C {
                // SAFETY: (jc + c + 1) · 16 ≤ panels · 16 ≤ ct.len().
                ctv[c] = unsafe { _mm512_loadu_si512(ct.as_ptr().add((jc + c) * LANES).cast()) };
                idx[c] = _mm512_add_epi32(iota, _mm512_set1_epi32(((jc + c) * LANES) as i32));
            }
            // SAFETY: panel jc starts at jc · PANEL < data.len().
            let panel = unsafe { tp.add(jc * PANEL) };
            let mut acc = [[_mm512_setzero_si512(); C]; R];
            for g in 0..32 {
                let mut b = [_mm512_setzero_si512(); C];
                for (c, bc) in b.iter_mut().enumerate() {
                    // SAFETY: panel jc + c, group g: c · PANEL + g · 64 + 64 ≤ C · PANEL bytes
                    // from `panel`, inside `data`.
                    *bc = unsafe { _mm512_loadu_si512(panel.add(c * PANEL + g * 64).cast()) };
                }
                for (accr, qr) in acc.iter_mut().zip(q.iter()) {
                    // SAFETY: bytes 4g … 4g + 3 of a 128-byte row.
                    let a = _mm512_set1_epi32(unsafe {
                        qr.as_ptr().add(g * 4).cast::<i32>().read_unaligned()
                    });
                    for c in 0..C {
                        accr[c] = _mm512_dpbusd_epi32(accr[c], b[c], a);
                    }
                }
            }
            for (r, accr) in acc.iter().enumerate() {
                // SAFETY: state row r < R: STATE values from r · STATE.
                let st = unsafe { sp.add(r * STATE) };
                let mut v = [_mm512_setzero_si512(); C];
                // SAFETY: b2 at offset 2 · 16 of the row.
                let b2 = unsafe { _mm512_loadu_si512(st.add(2 * LANES).cast()) };
                let mut any: u16 = 0;
                for c in 0..C {
                    v[c] = _mm512_sub_epi32(ctv[c], _mm512_add_epi32(accr[c], accr[c]));
                    any |= _mm512_cmplt_epi32_mask(v[c], b2);
                }
                if any == 0 {
                    continue;
                }
                // SAFETY: the four 16-lane vectors of state row r.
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
    fn vnni_and_scalar_projections_are_identical() {
        let train = crate::matcher::tests::clustered(500, 5, 20.0, 9);
        let pca = crate::Pca::fit(&train, 12).unwrap();
        let pq = ProjQ::new(&pca).unwrap();
        let mut a = vec![[0i32; LANES]; train.len()];
        project_scalar(&train, &pq.w, &mut a);
        let b = pq.project(&train);
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            for k in 0..12 {
                assert_eq!(y[k], (x[k] as f32 - pq.off[k]) * pq.inv[k], "{i} {k}");
            }
            // Close to the float projection.
            let mut f = [0f32; 12];
            pca.project_into(&train[i], &mut f);
            for k in 0..12 {
                assert!((f[k] - y[k]).abs() < 0.02 * 255.0, "{} {}", f[k], y[k]);
            }
        }
    }

    #[test]
    fn vnni_and_scalar_leaf_kernels_give_identical_state() {
        if !vnni_available() {
            eprintln!("no AVX-512 VNNI on this CPU: only the scalar kernel runs");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for n in [1usize, 63, 64, 100, 200] {
            let ds: Vec<[u8; 128]> = (0..n)
                .map(|_| {
                    let mut d = [0u8; 128];
                    for v in d.iter_mut() {
                        *v = rng.random_range(0..4u8) * 85;
                    }
                    d
                })
                .collect();
            let (mut data, mut ct) = (Vec::new(), Vec::new());
            pack_into(ds.iter(), &mut data, &mut ct);
            let mut q = [[0u8; 128]; R];
            for r in q.iter_mut() {
                let mut d = [0u8; 128];
                rng.fill(&mut d[..]);
                *r = pack_query(&d);
            }
            q[1] = pack_query(&ds[0]);
            let mut a = [0i32; R * STATE];
            let mut b = [0i32; R * STATE];
            reset(&mut a);
            reset(&mut b);
            group(&q, &data, &ct, &mut a);
            group_scalar(&q, &data, &ct, &mut b);
            assert_eq!(a, b, "n={n}");
            // Row 1 is train descriptor 0: its value is −|t|² (distance 0).
            let norm: i32 = ds[0].iter().map(|&v| v as i32 * v as i32).sum();
            assert_eq!(a[STATE], -norm);
        }
    }
}
