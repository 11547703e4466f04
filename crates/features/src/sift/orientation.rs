//! Dominant orientations (Lowe 2004, §5; OpenCV's `calcOrientationHist`) and the shared fast
//! `atan2`.

use super::scale_space::Plane;

/// Bins of the orientation histogram.
pub(crate) const ORI_HIST_BINS: usize = 36;
/// Gaussian σ of the orientation window, in units of the keypoint scale.
const ORI_SIG_FCTR: f32 = 1.5;
/// Radius of the orientation window, in units of the keypoint scale.
const ORI_RADIUS: f32 = 3.0 * ORI_SIG_FCTR;
/// Peaks at least this fraction of the maximum give a keypoint.
const ORI_PEAK_RATIO: f32 = 0.8;

/// `atan2(y, x)` in degrees, `[0, 360]`, with OpenCV's `fastAtan2` polynomial (error ≈ 0.01°).
/// Branch-free so that loops over it vectorize.
#[inline(always)]
pub(crate) fn fast_atan2_deg(y: f32, x: f32) -> f32 {
    const P1: f32 = 57.283_627;
    const P3: f32 = -18.667_446;
    const P5: f32 = 8.914_001;
    const P7: f32 = -2.539_725;
    let ax = x.abs();
    let ay = y.abs();
    let mn = ax.min(ay);
    let mx = ax.max(ay);
    let c = mn / (mx + f32::EPSILON * 1e-9);
    let c2 = c * c;
    let mut a = (((P7 * c2 + P5) * c2 + P3) * c2 + P1) * c;
    a = if ax >= ay { a } else { 90.0 - a };
    a = if x < 0.0 { 180.0 - a } else { a };
    if y < 0.0 { 360.0 - a } else { a }
}

/// Reusable per-thread buffers.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// Gathered rows `y − 1, y, y + 1` when a window crosses the wrap seam.
    pub rows: [Vec<f32>; 3],
    /// Per-sample values of one window row.
    pub v: [Vec<f32>; 8],
    /// Per-sample inputs of one window row (gradients, weights), padded to whole 8-lane blocks.
    pub g: [Vec<f32>; 3],
    /// Per-sample histogram index of one window row.
    pub idx: Vec<u32>,
    /// Row Gaussian weight factors.
    pub wr: Vec<f32>,
    /// Column Gaussian weight factors.
    pub wc: Vec<f32>,
}

/// Rows `y − 1`, `y`, `y + 1` of `img` over columns `x0 .. x0 + len` (wrapping modulo the width when
/// the range leaves the image; callers guarantee the range is inside otherwise).
pub(crate) fn row_segments<'a>(
    img: &'a Plane,
    y: usize,
    x0: isize,
    len: usize,
    rows: &'a mut [Vec<f32>; 3],
) -> [&'a [f32]; 3] {
    let w = img.w;
    if x0 >= 0 && x0 as usize + len <= w {
        let x0 = x0 as usize;
        let at = |yy: usize| &img.data[yy * w + x0..yy * w + x0 + len];
        return [at(y - 1), at(y), at(y + 1)];
    }
    for (buf, yy) in rows.iter_mut().zip([y - 1, y, y + 1]) {
        let row = img.row(yy);
        buf.clear();
        buf.extend((0..len as isize).map(|t| row[(x0 + t).rem_euclid(w as isize) as usize]));
    }
    let [a, b, c] = &*rows;
    [&a[..], &b[..], &c[..]]
}

/// Central-difference gradients `(gx, gy)` of row `y` at columns `x0 .. x0 + len` (wrapping like
/// [`row_segments`]) and the sample weights `wi · wj[t]`, written to `g = [gx, gy, weight]` and
/// padded with zeros to a whole number of 8-lane blocks; returns the padded length. The buffers
/// must hold that many elements ([`reserve`]).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn weighted_gradients(
    img: &Plane,
    y: usize,
    x0: isize,
    len: usize,
    wi: f32,
    wj: &[f32],
    rows: &mut [Vec<f32>; 3],
    g: &mut [Vec<f32>; 3],
) -> usize {
    let [up, mid, down] = row_segments(img, y, x0 - 1, len + 2, rows);
    let (mid_l, mid_r, up_c, down_c) = (
        &mid[..len],
        &mid[2..len + 2],
        &up[1..len + 1],
        &down[1..len + 1],
    );
    let len8 = (len + 7) & !7;
    let [gxb, gyb, wtb] = g;
    let (gxb, gyb, wtb) = (&mut gxb[..len8], &mut gyb[..len8], &mut wtb[..len8]);
    for t in 0..len {
        gxb[t] = mid_r[t] - mid_l[t];
        gyb[t] = up_c[t] - down_c[t];
        wtb[t] = wi * wj[t];
    }
    for t in len..len8 {
        gxb[t] = 0.0;
        gyb[t] = 0.0;
        wtb[t] = 0.0;
    }
    len8
}

/// Ensures every buffer of `s.v` and `s.idx` holds at least `n` elements.
pub(crate) fn reserve(s: &mut Scratch, n: usize) {
    for v in s.v.iter_mut().chain(s.g.iter_mut()) {
        if v.len() < n {
            v.resize(n, 0.0);
        }
    }
    if s.idx.len() < n {
        s.idx.resize(n, 0);
    }
}

/// The dominant orientations (degrees, counter-clockwise as displayed, i.e. `atan2(−dy, dx)` in the
/// y-down image) of the keypoint at `(r, c)` with octave scale `scl`; the Gaussian window (σ = 1.5·scl,
/// radius 4.5·scl) is centred on the sub-pixel position `(c + sub.0, r + sub.1)`. Every
/// smoothed-histogram peak ≥ 0.8·max gives one orientation, parabolically interpolated; appended
/// to `out`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn dominant_orientations_impl(
    img: &Plane,
    r: usize,
    c: usize,
    scl: f32,
    sub: (f32, f32),
    wrap: bool,
    s: &mut Scratch,
    out: &mut Vec<f32>,
) {
    let n = ORI_HIST_BINS;
    let rad = (ORI_RADIUS * scl).round_ties_even() as isize;
    let sigma = ORI_SIG_FCTR * scl;
    let (w, h) = (img.w, img.h);
    if w < 3 || h < 3 || rad < 0 {
        return;
    }
    let expf_scale = -1.0 / (2.0 * sigma * sigma);
    let (xc, xr) = sub;
    s.wr.clear();
    s.wr.extend((-rad..=rad).map(|i| {
        let f = i as f32 - xr;
        (f * f * expf_scale).exp()
    }));
    s.wc.clear();
    s.wc.extend((-rad..=rad).map(|j| {
        let f = j as f32 - xc;
        (f * f * expf_scale).exp()
    }));
    // column range (offsets j) whose central difference is defined
    let (jlo, jhi) = if wrap {
        (-rad, rad)
    } else {
        (
            (-rad).max(1 - c as isize),
            rad.min(w as isize - 2 - c as isize),
        )
    };
    if jlo > jhi {
        return;
    }
    let len = (jhi - jlo + 1) as usize;
    reserve(s, (len + 7) & !7);
    let scale = n as f32 / 360.0;
    let mut temp = [0.0f32; ORI_HIST_BINS + 4];
    for i in -rad..=rad {
        let y = r as isize + i;
        if y <= 0 || y >= h as isize - 1 {
            continue;
        }
        let wi = s.wr[(i + rad) as usize];
        let wj = &s.wc[(jlo + rad) as usize..(jlo + rad) as usize + len];
        // inputs padded to whole 8-lane blocks (padding has zero magnitude and is not binned)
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
        let [bins, mags, ..] = &mut s.v;
        let (bins, mags) = (&mut bins[..len8], &mut mags[..len8]);
        for blk in 0..len8 / 8 {
            let base = blk * 8;
            let gx: &[f32; 8] = gxb[base..base + 8].try_into().unwrap_or(&[0.0; 8]);
            let gy: &[f32; 8] = gyb[base..base + 8].try_into().unwrap_or(&[0.0; 8]);
            let wt: &[f32; 8] = wtb[base..base + 8].try_into().unwrap_or(&[0.0; 8]);
            let mut bo = [0.0f32; 8];
            let mut mo = [0.0f32; 8];
            for l in 0..8 {
                bo[l] = scale * fast_atan2_deg(gy[l], gx[l]) + 0.5;
                mo[l] = (gx[l] * gx[l] + gy[l] * gy[l]).sqrt() * wt[l];
            }
            bins[base..base + 8].copy_from_slice(&bo);
            mags[base..base + 8].copy_from_slice(&mo);
        }
        let (bins, mags) = (&bins[..len], &mags[..len]);
        for (&b, &m) in bins.iter().zip(mags.iter()) {
            // b ≥ 0.5, so the truncating cast rounds to nearest
            let mut bin = b as usize;
            if bin >= n {
                bin -= n;
            }
            temp[bin.min(n - 1) + 2] += m;
        }
    }
    temp[1] = temp[n + 1];
    temp[0] = temp[n];
    temp[n + 2] = temp[2];
    temp[n + 3] = temp[3];
    let mut hist = [0.0f32; ORI_HIST_BINS];
    for (i, hv) in hist.iter_mut().enumerate() {
        let t = &temp[i..i + 5];
        *hv = (t[0] + t[4]) * (1.0 / 16.0) + (t[1] + t[3]) * (4.0 / 16.0) + t[2] * (6.0 / 16.0);
    }
    let omax = hist.iter().copied().fold(hist[0], f32::max);
    let thr = omax * ORI_PEAK_RATIO;
    for j in 0..n {
        let l = if j > 0 { j - 1 } else { n - 1 };
        let r2 = if j < n - 1 { j + 1 } else { 0 };
        let (hl, hj, hr) = (hist[l], hist[j], hist[r2]);
        if hj > hl && hj > hr && hj >= thr {
            let mut bin = j as f32 + 0.5 * (hl - hr) / (hl - (hj + hj) + hr);
            if bin < 0.0 {
                bin += n as f32;
            } else if bin >= n as f32 {
                bin -= n as f32;
            }
            let mut ang = (360.0 / n as f32) * bin;
            if !(ang < 360.0) || !(ang >= 0.0) {
                ang = 0.0;
            }
            out.push(ang);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_is_accurate_in_all_quadrants() {
        for k in 0..720 {
            let t = (k as f32 * 0.5 + 0.1).to_radians();
            let (y, x) = (t.sin() * 3.0, t.cos() * 3.0);
            let mut want = y.atan2(x).to_degrees();
            if want < 0.0 {
                want += 360.0;
            }
            let got = fast_atan2_deg(y, x);
            assert!((got - want).abs() < 0.02, "{got} vs {want}");
        }
    }
}
