//! Scale-space extrema of the DoG, sub-pixel/sub-scale refinement, contrast and edge rejection
//! (Lowe 2004, §3–4; OpenCV's `findScaleSpaceExtrema` / `adjustLocalExtrema`).

use super::scale_space::Octave;

/// Width of the border (octave pixels) in which no keypoint is detected (columns only when the image
/// does not wrap).
pub(crate) const IMG_BORDER: usize = 5;
/// Maximum refinement steps.
const MAX_INTERP_STEPS: usize = 5;

/// A refined extremum, in octave coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Extremum {
    /// Octave index (0 = the first, possibly up-sampled, octave).
    pub octave: usize,
    /// Integer DoG layer `1..=S` after refinement.
    pub layer: usize,
    /// Integer row after refinement.
    pub r: usize,
    /// Integer column after refinement.
    pub c: usize,
    /// Sub-pixel row offset, `|xr| < 0.5`.
    pub xr: f32,
    /// Sub-pixel column offset.
    pub xc: f32,
    /// Sub-layer offset.
    pub xi: f32,
    /// `|D|` at the refined extremum.
    pub response: f32,
}

/// Detection thresholds.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DetectConfig {
    /// Layers per octave `S`.
    pub layers: usize,
    /// First test on `|D|` at the integer extremum: `0.5·contrast/S`.
    pub pre_threshold: f32,
    /// Contrast threshold applied as `|D̂|·S < contrast`.
    pub contrast: f32,
    /// Edge ratio `r`.
    pub edge: f32,
    /// Columns wrap.
    pub wrap: bool,
}

/// Whether `v` is ≥ (maximum) or ≤ (minimum) all values of `row` at columns `cm, c, cp`.
#[inline(always)]
fn ge3(v: f32, row: &[f32], cm: usize, c: usize, cp: usize) -> bool {
    v >= row[cm] && v >= row[c] && v >= row[cp]
}

#[inline(always)]
fn le3(v: f32, row: &[f32], cm: usize, c: usize, cp: usize) -> bool {
    v <= row[cm] && v <= row[c] && v <= row[cp]
}

/// Scans rows `rows` of every DoG layer `1..=S` of octave `o` for 3×3×3 extrema and refines them.
/// The DoG rows are computed on the fly (`gauss[l + 1] − gauss[l]`, the same subtraction the
/// refinement uses). Output order: row, then layer, then column (deterministic).
#[inline(always)]
pub(crate) fn scan_rows_impl(
    oct: &Octave,
    o: usize,
    rows: std::ops::Range<usize>,
    cfg: &DetectConfig,
    out: &mut Vec<Extremum>,
) {
    let s = cfg.layers;
    let nd = s + 2;
    if oct.gauss.len() < nd + 1 {
        return;
    }
    let (w, h) = (oct.gauss[0].w, oct.gauss[0].h);
    if h < 2 * IMG_BORDER + 1 || w < 3 || (!cfg.wrap && w < 2 * IMG_BORDER + 1) {
        return;
    }
    let (c0, c1) = if cfg.wrap {
        (0, w)
    } else {
        (IMG_BORDER, w - IMG_BORDER)
    };
    let thr = cfg.pre_threshold;
    let mut mask = vec![0u8; w];
    // ring of DoG rows: ring[l][y % 3] holds DoG layer l at row y
    let mut ring: Vec<[Vec<f32>; 3]> = (0..nd)
        .map(|_| [vec![0.0; w], vec![0.0; w], vec![0.0; w]])
        .collect();
    let mut have: Option<usize> = None; // last row computed into the ring
    let r_lo = rows.start.max(IMG_BORDER);
    let r_hi = rows.end.min(h - IMG_BORDER);
    for r in r_lo..r_hi {
        let first = match have {
            Some(last) if last + 1 >= r => last + 1,
            _ => r - 1,
        };
        for y in first..=r + 1 {
            for (l, slot) in ring.iter_mut().enumerate() {
                let (a, b) = (oct.gauss[l].row(y), oct.gauss[l + 1].row(y));
                for ((d, &p), &q) in slot[y % 3].iter_mut().zip(b).zip(a) {
                    *d = p - q;
                }
            }
        }
        have = Some(r + 1);
        for layer in 1..=s {
            let (pv, cv, nv) = (&ring[layer - 1], &ring[layer], &ring[layer + 1]);
            let (im, i0, ip) = ((r - 1) % 3, r % 3, (r + 1) % 3);
            let cu = &cv[i0][..];
            let cu_m = &cv[im][..];
            let cu_p = &cv[ip][..];
            let pr = &pv[i0][..];
            let pr_m = &pv[im][..];
            let pr_p = &pv[ip][..];
            let nx = &nv[i0][..];
            let nx_m = &nv[im][..];
            let nx_p = &nv[ip][..];
            // vectorizable pre-filter on columns 1 .. w−1: above threshold and extremal among the
            // four in-plane direct neighbours and the two scale neighbours (a necessary condition)
            prefilter(cu, cu_m, cu_p, pr, nx, thr, &mut mask);
            let mut c = c0;
            while c < c1 {
                let interior = c >= 1 && c + 1 < w;
                if interior {
                    // skip eight rejected interior columns at a time
                    if c + 8 < w
                        && let Some(m8) = mask.get(c..c + 8)
                        && m8.iter().fold(0u8, |a, &b| a | b) == 0
                    {
                        c += 8;
                        continue;
                    }
                    if mask[c] == 0 {
                        c += 1;
                        continue;
                    }
                }
                let cc = c;
                c += 1;
                let c = cc;
                let v = cu[c];
                if !(v.abs() > thr) {
                    continue;
                }
                let cm = if c == 0 { w - 1 } else { c - 1 };
                let cp = if c + 1 == w { 0 } else { c + 1 };
                let is_ext = if v > 0.0 {
                    v >= cu[cm]
                        && v >= cu[cp]
                        && ge3(v, cu_m, cm, c, cp)
                        && ge3(v, cu_p, cm, c, cp)
                        && ge3(v, nx, cm, c, cp)
                        && ge3(v, nx_m, cm, c, cp)
                        && ge3(v, nx_p, cm, c, cp)
                        && ge3(v, pr, cm, c, cp)
                        && ge3(v, pr_m, cm, c, cp)
                        && ge3(v, pr_p, cm, c, cp)
                } else {
                    v <= cu[cm]
                        && v <= cu[cp]
                        && le3(v, cu_m, cm, c, cp)
                        && le3(v, cu_p, cm, c, cp)
                        && le3(v, nx, cm, c, cp)
                        && le3(v, nx_m, cm, c, cp)
                        && le3(v, nx_p, cm, c, cp)
                        && le3(v, pr, cm, c, cp)
                        && le3(v, pr_m, cm, c, cp)
                        && le3(v, pr_p, cm, c, cp)
                };
                if is_ext && let Some(e) = refine(oct, o, layer, r, c, cfg) {
                    out.push(e);
                }
            }
        }
    }
}

/// `mask[c] = 1` for `1 ≤ c < w − 1` when `cu[c]` passes the threshold and is ≥ (or ≤) its left,
/// right, upper, lower, previous-scale and next-scale neighbours; branch-free so that it vectorizes.
#[inline(always)]
fn prefilter(
    cu: &[f32],
    up: &[f32],
    down: &[f32],
    pr: &[f32],
    nx: &[f32],
    thr: f32,
    mask: &mut [u8],
) {
    let w = cu.len();
    if w < 3 {
        return;
    }
    let n = w - 2;
    let (l, c, r) = (&cu[..n], &cu[1..n + 1], &cu[2..n + 2]);
    let (u, d, p, q) = (&up[1..n + 1], &down[1..n + 1], &pr[1..n + 1], &nx[1..n + 1]);
    let m = &mut mask[1..n + 1];
    for i in 0..n {
        let v = c[i];
        let mx = (v > thr)
            & (v >= l[i])
            & (v >= r[i])
            & (v >= u[i])
            & (v >= d[i])
            & (v >= p[i])
            & (v >= q[i]);
        let mn = (v < -thr)
            & (v <= l[i])
            & (v <= r[i])
            & (v <= u[i])
            & (v <= d[i])
            & (v <= p[i])
            & (v <= q[i]);
        m[i] = u8::from(mx | mn);
    }
}

/// Solves the 3×3 system `H·x = b` by Gaussian elimination with partial pivoting; `None` when
/// singular or non-finite.
fn solve3(mut a: [[f32; 3]; 3], mut b: [f32; 3]) -> Option<[f32; 3]> {
    for col in 0..3 {
        let mut piv = col;
        for row in col + 1..3 {
            if a[row][col].abs() > a[piv][col].abs() {
                piv = row;
            }
        }
        if !(a[piv][col].abs() > f32::MIN_POSITIVE) {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..3 {
            let f = a[row][col] / a[col][col];
            let pivot_row = a[col];
            for (v, &p) in a[row].iter_mut().zip(&pivot_row).skip(col) {
                *v -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let x2 = b[2] / a[2][2];
    let x1 = (b[1] - a[1][2] * x2) / a[1][1];
    let x0 = (b[0] - a[0][1] * x1 - a[0][2] * x2) / a[0][0];
    let x = [x0, x1, x2];
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Quadratic interpolation of the extremum at `(layer, r, c)` (≤ 5 steps), then the contrast and edge
/// tests; `None` when rejected.
fn refine(
    oct: &Octave,
    o: usize,
    layer0: usize,
    r0: usize,
    c0: usize,
    cfg: &DetectConfig,
) -> Option<Extremum> {
    let s = cfg.layers as isize;
    let g0 = oct.gauss.first()?;
    let (w, h) = (g0.w, g0.h);
    let (mut layer, mut r, mut c) = (layer0 as isize, r0 as isize, c0 as isize);
    let (mut xi, mut xr, mut xc);
    let mut step = 0;
    // derivatives at the current sample
    let derivs = |layer: isize, r: isize, c: isize| -> Option<([f32; 3], [[f32; 3]; 3], f32)> {
        let l = layer as usize;
        let g = &oct.gauss;
        let (gp0, gp1, gp2, gp3) = (g.get(l - 1)?, g.get(l)?, g.get(l + 1)?, g.get(l + 2)?);
        // DoG planes l − 1, l, l + 1 as (upper, lower) Gaussian pairs
        let (prev, img, next) = ((gp1, gp0), (gp2, gp1), (gp3, gp2));
        let (ru, cu) = (r as usize, c as usize);
        let cm = if cu == 0 { w - 1 } else { cu - 1 };
        let cp = if cu + 1 == w { 0 } else { cu + 1 };
        let at = |p: (&super::scale_space::Plane, &super::scale_space::Plane),
                  rr: usize,
                  cc: usize| { p.0.data[rr * w + cc] - p.1.data[rr * w + cc] };
        let v = at(img, ru, cu);
        let d = [
            (at(img, ru, cp) - at(img, ru, cm)) * 0.5,
            (at(img, ru + 1, cu) - at(img, ru - 1, cu)) * 0.5,
            (at(next, ru, cu) - at(prev, ru, cu)) * 0.5,
        ];
        let v2 = v * 2.0;
        let dxx = at(img, ru, cp) + at(img, ru, cm) - v2;
        let dyy = at(img, ru + 1, cu) + at(img, ru - 1, cu) - v2;
        let dss = at(next, ru, cu) + at(prev, ru, cu) - v2;
        let dxy = (at(img, ru + 1, cp) - at(img, ru + 1, cm) - at(img, ru - 1, cp)
            + at(img, ru - 1, cm))
            * 0.25;
        let dxs =
            (at(next, ru, cp) - at(next, ru, cm) - at(prev, ru, cp) + at(prev, ru, cm)) * 0.25;
        let dys = (at(next, ru + 1, cu) - at(next, ru - 1, cu) - at(prev, ru + 1, cu)
            + at(prev, ru - 1, cu))
            * 0.25;
        Some((d, [[dxx, dxy, dxs], [dxy, dyy, dys], [dxs, dys, dss]], v))
    };
    loop {
        let (d, hm, _) = derivs(layer, r, c)?;
        let x = solve3(hm, d)?;
        xi = -x[2];
        xr = -x[1];
        xc = -x[0];
        if xi.abs() < 0.5 && xr.abs() < 0.5 && xc.abs() < 0.5 {
            break;
        }
        let lim = (i32::MAX / 3) as f32;
        if xi.abs() > lim || xr.abs() > lim || xc.abs() > lim {
            return None;
        }
        c += xc.round_ties_even() as isize;
        r += xr.round_ties_even() as isize;
        layer += xi.round_ties_even() as isize;
        let b = IMG_BORDER as isize;
        if layer < 1 || layer > s || r < b || r >= h as isize - b {
            return None;
        }
        if cfg.wrap {
            c = c.rem_euclid(w as isize);
        } else if c < b || c >= w as isize - b {
            return None;
        }
        step += 1;
        if step >= MAX_INTERP_STEPS {
            return None;
        }
    }
    let (d, hm, v) = derivs(layer, r, c)?;
    let t = d[0] * xc + d[1] * xr + d[2] * xi;
    let contr = v + t * 0.5;
    if contr.abs() * (cfg.layers as f32) < cfg.contrast {
        return None;
    }
    let (dxx, dyy, dxy) = (hm[0][0], hm[1][1], hm[0][1]);
    let tr = dxx + dyy;
    let det = dxx * dyy - dxy * dxy;
    let e = cfg.edge;
    if det <= 0.0 || tr * tr * e >= (e + 1.0) * (e + 1.0) * det {
        return None;
    }
    Some(Extremum {
        octave: o,
        layer: layer as usize,
        r: r as usize,
        c: c as usize,
        xr,
        xc,
        xi,
        response: contr.abs(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve3_solves_a_regular_system() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let x = [0.3f32, -0.7, 1.1];
        let b = [
            a[0][0] * x[0] + a[0][1] * x[1] + a[0][2] * x[2],
            a[1][0] * x[0] + a[1][1] * x[1] + a[1][2] * x[2],
            a[2][0] * x[0] + a[2][1] * x[1] + a[2][2] * x[2],
        ];
        let got = solve3(a, b).unwrap();
        for i in 0..3 {
            assert!((got[i] - x[i]).abs() < 1e-5);
        }
        assert!(solve3([[0.0; 3]; 3], b).is_none());
    }
}
