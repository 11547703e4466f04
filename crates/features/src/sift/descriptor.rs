//! The 4×4×8 SIFT descriptor (Lowe 2004, §6; OpenCV's `calcSIFTDescriptor`): rotated sampling
//! window, Gaussian weight, trilinear interpolation into the spatial × orientation histogram,
//! normalize → clip 0.2 → renormalize, ×512 and saturate to bytes; optional RootSIFT.

use super::orientation::{Scratch, fast_atan2_deg, reserve, weighted_gradients};
use super::scale_space::Plane;

/// Spatial cells per side.
const D: usize = 4;
/// Orientation bins per cell.
const N: usize = 8;
/// Cell width in units of the keypoint scale.
const DESCR_SCL_FCTR: f32 = 3.0;
/// Clipping threshold relative to the norm.
const DESCR_MAG_THR: f32 = 0.2;
/// Scale to bytes.
const INT_DESCR_FCTR: f32 = 512.0;

/// Computes the descriptor of the keypoint at integer `(r, c)` of Gaussian plane `img`, orientation
/// `ori_deg` (counter-clockwise as displayed), octave scale `scl`; the rotated sampling grid and its
/// Gaussian weight are centred on the sub-pixel position `(c + sub.0, r + sub.1)`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn describe_impl(
    img: &Plane,
    r: usize,
    c: usize,
    ori_deg: f32,
    scl: f32,
    sub: (f32, f32),
    wrap: bool,
    root_sift: bool,
    s: &mut Scratch,
) -> [u8; 128] {
    let (xc, xr) = sub;
    let (w, h) = (img.w, img.h);
    let ori_rad = ori_deg.to_radians();
    let bins_per_deg = N as f32 / 360.0;
    let hist_width = DESCR_SCL_FCTR * scl;
    let mut radius =
        (hist_width * std::f32::consts::SQRT_2 * (D as f32 + 1.0) * 0.5).round_ties_even() as isize;
    let diag = ((w as f64) * (w as f64) + (h as f64) * (h as f64)).sqrt() as isize;
    radius = radius.min(diag).max(0);
    let cos_t = ori_rad.cos() / hist_width;
    let sin_t = ori_rad.sin() / hist_width;
    // Gaussian weight exp(−(c_rot² + r_rot²)/(2·(d/2)²)); the rotation preserves the norm, so the
    // weight is separable in the unrotated offsets.
    let exp_scale = -1.0 / (D as f32 * D as f32 * 0.5) / (hist_width * hist_width);
    s.wr.clear();
    s.wr.extend((-radius..=radius).map(|i| {
        let f = i as f32 - xr;
        (f * f * exp_scale).exp()
    }));
    s.wc.clear();
    s.wc.extend((-radius..=radius).map(|j| {
        let f = j as f32 - xc;
        (f * f * exp_scale).exp()
    }));
    let half = D as f32 / 2.0 - 0.5;
    const HL: usize = (D + 2) * (D + 2) * (N + 2);
    const MAX_IDX: i32 = (HL - (D + 3) * (N + 2) - 2) as i32;
    // four interleaved histograms break the store-to-load dependency chains of consecutive samples
    let mut hists = [[0.0f32; HL]; 4];
    reserve(s, ((2 * radius + 1) as usize + 7) & !7);
    let inside = |fj: f32, fi: f32| -> bool {
        let c_rot = fj * cos_t - fi * sin_t;
        let r_rot = fj * sin_t + fi * cos_t;
        let rbin = r_rot + half;
        let cbin = c_rot + half;
        rbin > -1.0 && rbin < D as f32 && cbin > -1.0 && cbin < D as f32
    };
    for i in -radius..=radius {
        let y = r as isize + i;
        if y <= 0 || y >= h as isize - 1 {
            continue;
        }
        let fi = i as f32 - xr;
        let wi = s.wr[(i + radius) as usize];
        // conservative j range where both bins can be inside (-1, D) …
        let rb0 = fi * cos_t + half;
        let cb0 = -fi * sin_t + half;
        let (mut lo, mut hi) = (-radius as f32, radius as f32);
        for (a, b) in [(sin_t, rb0), (cos_t, cb0)] {
            if a.abs() > 1e-12 {
                let (p, q) = ((-1.0 - b) / a, (D as f32 - b) / a);
                let (l, u) = if p < q { (p, q) } else { (q, p) };
                lo = lo.max((l + xc).floor() - 1.0);
                hi = hi.min((u + xc).ceil() + 1.0);
            } else if !(b > -1.0 && b < D as f32) {
                hi = lo - 1.0;
            }
        }
        if !(lo <= hi) {
            continue;
        }
        // … then exact: every rounded operation of the test is monotone in j, so the samples that
        // pass form one interval
        let (mut jlo, mut jhi) = (lo as isize, hi as isize);
        while jlo <= jhi && !inside(jlo as f32 - xc, fi) {
            jlo += 1;
        }
        while jhi >= jlo && !inside(jhi as f32 - xc, fi) {
            jhi -= 1;
        }
        if !wrap {
            jlo = jlo.max(1 - c as isize);
            jhi = jhi.min(w as isize - 2 - c as isize);
        }
        if jlo > jhi {
            continue;
        }
        let len = (jhi - jlo + 1) as usize;
        let wj = &s.wc[(jlo + radius) as usize..(jlo + radius) as usize + len];
        // gradients and weights into buffers padded to a multiple of 8 (padding has zero weight and
        // is never scattered), so that the main loop runs in whole 8-lane blocks
        let len8 = weighted_gradients(
            img,
            y as usize,
            c as isize + jlo,
            len,
            wi,
            wj,
            &mut s.rows,
            &mut s.g,
        );
        let [gxb, gyb, wtb] = &mut s.g;
        let (gxb, gyb, wtb) = (&mut gxb[..len8], &mut gyb[..len8], &mut wtb[..len8]);
        let [v0, v1, v2, v3, v4, v5, v6, v7] = &mut s.v;
        let (v0, v1, v2, v3) = (
            &mut v0[..len8],
            &mut v1[..len8],
            &mut v2[..len8],
            &mut v3[..len8],
        );
        let (v4, v5, v6, v7) = (
            &mut v4[..len8],
            &mut v5[..len8],
            &mut v6[..len8],
            &mut v7[..len8],
        );
        let idxs = &mut s.idx[..len8];
        let j0 = jlo as i32;
        for blk in 0..len8 / 8 {
            let base = blk * 8;
            let gx: &[f32; 8] = gxb[base..base + 8].try_into().unwrap_or(&[0.0; 8]);
            let gy: &[f32; 8] = gyb[base..base + 8].try_into().unwrap_or(&[0.0; 8]);
            let wt: &[f32; 8] = wtb[base..base + 8].try_into().unwrap_or(&[0.0; 8]);
            let mut o = [[0.0f32; 8]; 8];
            let mut ix = [0u32; 8];
            for l in 0..8 {
                let fj = (j0 + (base + l) as i32) as f32 - xc;
                let c_rot = fj * cos_t - fi * sin_t;
                let r_rot = fj * sin_t + fi * cos_t;
                let rbin = r_rot + half;
                let cbin = c_rot + half;
                let ori = fast_atan2_deg(gy[l], gx[l]);
                let mag = (gx[l] * gx[l] + gy[l] * gy[l]).sqrt() * wt[l];
                let obin = (ori - ori_deg) * bins_per_deg;
                let r0 = floor_i(rbin);
                let c0 = floor_i(cbin);
                let o0 = floor_i(obin);
                let (rb, cb, ob) = (rbin - r0 as f32, cbin - c0 as f32, obin - o0 as f32);
                let o0 = if o0 < 0 { o0 + N as i32 } else { o0 };
                let o0 = if o0 >= N as i32 { o0 - N as i32 } else { o0 };
                let v_r1 = mag * rb;
                let v_r0 = mag - v_r1;
                let v_rc11 = v_r1 * cb;
                let v_rc10 = v_r1 - v_rc11;
                let v_rc01 = v_r0 * cb;
                let v_rc00 = v_r0 - v_rc01;
                let v_rco111 = v_rc11 * ob;
                o[6][l] = v_rc11 - v_rco111;
                o[7][l] = v_rco111;
                let v_rco101 = v_rc10 * ob;
                o[4][l] = v_rc10 - v_rco101;
                o[5][l] = v_rco101;
                let v_rco011 = v_rc01 * ob;
                o[2][l] = v_rc01 - v_rco011;
                o[3][l] = v_rco011;
                let v_rco001 = v_rc00 * ob;
                o[0][l] = v_rc00 - v_rco001;
                o[1][l] = v_rco001;
                let idx = ((r0 + 1) * (D as i32 + 2) + c0 + 1) * (N as i32 + 2) + o0;
                ix[l] = idx.clamp(0, MAX_IDX) as u32;
            }
            for (dst, src) in [
                &mut *v0, &mut *v1, &mut *v2, &mut *v3, &mut *v4, &mut *v5, &mut *v6, &mut *v7,
            ]
            .into_iter()
            .zip(o.iter())
            {
                dst[base..base + 8].copy_from_slice(src);
            }
            idxs[base..base + 8].copy_from_slice(&ix);
        }
        let idxs = &idxs[..len];
        for (t, &idx) in idxs.iter().enumerate() {
            let idx = idx as usize;
            let cell = &mut hists[t & 3][idx..idx + (D + 3) * (N + 2) + 2];
            cell[0] += v0[t];
            cell[1] += v1[t];
            cell[N + 2] += v2[t];
            cell[N + 3] += v3[t];
            cell[(D + 2) * (N + 2)] += v4[t];
            cell[(D + 2) * (N + 2) + 1] += v5[t];
            cell[(D + 3) * (N + 2)] += v6[t];
            cell[(D + 3) * (N + 2) + 1] += v7[t];
        }
    }
    let mut hist = [0.0f32; HL];
    for (k, hv) in hist.iter_mut().enumerate() {
        *hv = (hists[0][k] + hists[1][k]) + (hists[2][k] + hists[3][k]);
    }
    let mut raw = [0.0f32; 128];
    for i in 0..D {
        for j in 0..D {
            let idx = ((i + 1) * (D + 2) + (j + 1)) * (N + 2);
            hist[idx] += hist[idx + N];
            hist[idx + 1] += hist[idx + N + 1];
            raw[(i * D + j) * N..(i * D + j + 1) * N].copy_from_slice(&hist[idx..idx + N]);
        }
    }
    finalize(&mut raw, root_sift)
}

/// Exact `floor` as an integer for `|v| < 2³¹` (a cast truncates towards zero; baseline x86-64 has no
/// `roundps`, and `f32::floor` would be a library call).
#[inline(always)]
pub(crate) fn floor_i(v: f32) -> i32 {
    let t = v as i32;
    t - i32::from(v < t as f32)
}

/// Normalize → clip at 0.2·norm → renormalize → ×512 → round and saturate to bytes (OpenCV); with
/// `root_sift`, the clipped vector is L1-normalized and square-rooted before the ×512 quantization.
pub(crate) fn finalize(raw: &mut [f32; 128], root_sift: bool) -> [u8; 128] {
    let nrm2: f32 = raw.iter().map(|v| v * v).sum();
    let thr = nrm2.sqrt() * DESCR_MAG_THR;
    let mut nrm2 = 0.0f32;
    for v in raw.iter_mut() {
        *v = v.min(thr);
        nrm2 += *v * *v;
    }
    let scale = INT_DESCR_FCTR / nrm2.sqrt().max(f32::EPSILON);
    let mut out = [0u8; 128];
    if root_sift {
        let mut nrm1 = 0.0f32;
        for v in raw.iter_mut() {
            *v *= scale;
            nrm1 += *v;
        }
        let inv = 1.0 / nrm1.max(f32::EPSILON);
        for (o, &v) in out.iter_mut().zip(raw.iter()) {
            *o = ((v * inv).max(0.0).sqrt() * INT_DESCR_FCTR)
                .round_ties_even()
                .clamp(0.0, 255.0) as u8;
        }
    } else {
        for (o, &v) in out.iter_mut().zip(raw.iter()) {
            *o = (v * scale).round_ties_even().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finalize_clips_and_saturates() {
        let mut raw = [0.0f32; 128];
        raw[0] = 10.0;
        raw[1] = 1.0;
        let d = finalize(&mut raw, false);
        // after clipping at 0.2·|v|, component 0 dominates; 512·(0.2·|v|)/|clipped| saturates
        assert_eq!(d[0], 255);
        assert!(d[1] > 0 && d[1] < 255);
        assert!(d[2..].iter().all(|&v| v == 0));
    }

    #[test]
    fn root_sift_has_unit_l2_norm_before_quantization() {
        let mut raw = [0.0f32; 128];
        for (i, v) in raw.iter_mut().enumerate() {
            *v = (i % 7) as f32 + 1.0;
        }
        let d = finalize(&mut raw, true);
        let n: f32 = d.iter().map(|&v| (v as f32 / 512.0).powi(2)).sum();
        assert!((n - 1.0).abs() < 0.02, "{n}");
    }
}
