//! Gaussian scale space and difference of Gaussians (Lowe 2004, §3), as OpenCV builds it.
//!
//! Every operation is position-independent in x: each output pixel of a row is computed with the same
//! sequence of floating-point operations, the column border only chooses *which* input samples are
//! read (reflect-101 for ordinary images, modulo the width for panoramas). A circular column shift of
//! the input therefore shifts every plane exactly.

use rayon::prelude::*;

/// One single-channel `f32` plane, row-major.
#[derive(Debug, Clone, Default)]
pub(crate) struct Plane {
    /// Width in pixels.
    pub w: usize,
    /// Height in pixels.
    pub h: usize,
    /// Row-major samples, `w·h` long.
    pub data: Vec<f32>,
}

impl Plane {
    /// Row `y` (caller guarantees `y < h`).
    #[inline]
    pub fn row(&self, y: usize) -> &[f32] {
        &self.data[y * self.w..(y + 1) * self.w]
    }
}

/// Buffers kept between extractions so that the large planes are neither re-zeroed nor re-faulted.
///
/// Every plane taken from the pool is completely overwritten before it is read, so stale contents
/// never influence results.
#[derive(Debug, Default)]
pub(crate) struct Pool {
    bufs: std::sync::Mutex<Vec<Vec<f32>>>,
}

/// At most this many `f32` are retained by a [`Pool`] (128 MiB).
const POOL_LIMIT: usize = 32 << 20;

impl Pool {
    /// A buffer of length `n` with unspecified contents (best-fitting retained buffer, or new).
    pub fn take(&self, n: usize) -> Vec<f32> {
        let mut g = self.bufs.lock().unwrap_or_else(|e| e.into_inner());
        let best = g
            .iter()
            .enumerate()
            .filter(|(_, b)| b.capacity() >= n)
            .min_by_key(|(_, b)| b.capacity())
            .map(|(i, _)| i);
        let Some(i) = best else {
            drop(g);
            return vec![0.0; n];
        };
        let mut v = g.swap_remove(i);
        drop(g);
        if v.len() >= n {
            v.truncate(n);
        } else {
            v.resize(n, 0.0);
        }
        v
    }

    /// A plane of `w × h` with unspecified contents.
    pub fn plane(&self, w: usize, h: usize) -> Plane {
        Plane {
            w,
            h,
            data: self.take(w * h),
        }
    }

    /// Returns a buffer for reuse (dropped when the pool is full).
    pub fn give(&self, v: Vec<f32>) {
        let mut g = self.bufs.lock().unwrap_or_else(|e| e.into_inner());
        let held: usize = g.iter().map(Vec::capacity).sum();
        if held + v.capacity() <= POOL_LIMIT {
            g.push(v);
        }
    }
}

/// Reflect-101 (`gfedcb|abcdefgh|gfedcba`, OpenCV's `BORDER_DEFAULT`) of index `p` into `[0, n)`.
#[inline]
pub(crate) fn reflect101(p: isize, n: usize) -> usize {
    if n <= 1 {
        return 0;
    }
    let n = n as isize;
    let period = 2 * n - 2;
    let mut q = p.rem_euclid(period);
    if q >= n {
        q = period - q;
    }
    q as usize
}

/// Column index `p` mapped into `[0, n)`: modulo `n` when `wrap`, reflect-101 otherwise.
#[inline]
pub(crate) fn map_col(p: isize, n: usize, wrap: bool) -> usize {
    if wrap {
        p.rem_euclid(n.max(1) as isize) as usize
    } else {
        reflect101(p, n)
    }
}

/// Half of a normalized symmetric Gaussian kernel `k[0..=R]` (`k[0]` is the centre), with OpenCV's
/// size rule for floating-point images: `ksize = round(8σ + 1) | 1`, computed in `f64`.
pub(crate) fn gaussian_half_kernel(sigma: f64) -> Vec<f32> {
    let ksize = ((sigma * 8.0 + 1.0).round() as usize) | 1;
    let r = ksize / 2;
    let scale = -0.5 / (sigma * sigma);
    let full: Vec<f64> = (0..ksize)
        .map(|i| {
            let x = i as f64 - r as f64;
            (scale * x * x).exp()
        })
        .collect();
    let sum: f64 = full.iter().sum();
    (0..=r).map(|i| (full[r + i] / sum) as f32).collect()
}

/// Rows per parallel task of the row-wise kernels.
const ROWS_PER_TASK: usize = 16;

/// Columns per register block of the blur (accumulators stay in registers over all taps).
const BLK: usize = 32;

/// Separable Gaussian blur of `src` into `dst` (same size) with the half kernel `k`; rows use
/// reflect-101, columns reflect-101 or wrap.
///
/// Vertical pass first (row-wise accumulation into a padded row buffer), then the horizontal pass;
/// both loops run over contiguous slices and auto-vectorize. Complexity `O(w·h·R)`.
pub(crate) fn blur(src: &Plane, dst: &mut Plane, k: &[f32], wrap: bool, pool: &Pool) {
    let (w, h) = (src.w, src.h);
    dst.w = w;
    dst.h = h;
    if dst.data.len() != w * h {
        dst.data = pool.take(w * h);
    }
    if w == 0 || h == 0 || k.is_empty() {
        return;
    }
    dst.data
        .par_chunks_mut(w * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(chunk, out_rows)| {
            super::simd::blur_rows(src, chunk * ROWS_PER_TASK, out_rows, k, wrap);
        });
}

/// Blurs the rows `y0 ..` of `src` that fill `out_rows` (whole rows of width `src.w`).
#[inline(always)]
pub(crate) fn blur_rows_impl(src: &Plane, y0: usize, out_rows: &mut [f32], k: &[f32], wrap: bool) {
    let w = src.w;
    if w == 0 {
        return;
    }
    let r = k.len() - 1;
    let mut ta = vec![0.0f32; w + 2 * r];
    let mut tb = vec![0.0f32; w + 2 * r];
    let mut rows = out_rows.chunks_exact_mut(w);
    let mut y = y0;
    loop {
        match (rows.next(), rows.next()) {
            (Some(oa), Some(ob)) => {
                vertical_pair(src, y, k, &mut ta[r..r + w], &mut tb[r..r + w]);
                horizontal(&mut ta, oa, k, wrap);
                horizontal(&mut tb, ob, k, wrap);
                y += 2;
            }
            (Some(oa), None) => {
                vertical_single(src, y, k, &mut ta[r..r + w]);
                horizontal(&mut ta, oa, k, wrap);
                break;
            }
            _ => break,
        }
    }
}

/// Columns per register block of the two-row vertical pass.
const VBLK: usize = 16;

/// Vertical pass for one output row `y` into `out` (length `w`):
/// `out = k0·s(y) + Σᵢ kᵢ·(s(y − i) + s(y + i))`, rows reflect-101.
#[inline(always)]
fn vertical_single(src: &Plane, y: usize, k: &[f32], out: &mut [f32]) {
    let (w, h) = (src.w, src.h);
    let k0 = k[0];
    let rows_up: Vec<&[f32]> = (1..k.len())
        .map(|i| src.row(reflect101(y as isize - i as isize, h)))
        .collect();
    let rows_dn: Vec<&[f32]> = (1..k.len())
        .map(|i| src.row(reflect101(y as isize + i as isize, h)))
        .collect();
    let centre_row = src.row(y);
    let mut x = 0;
    while x + BLK <= w {
        let mut acc = [0.0f32; BLK];
        let c = &centre_row[x..x + BLK];
        for l in 0..BLK {
            acc[l] = c[l] * k0;
        }
        for ((&ki, a), b) in k[1..].iter().zip(&rows_up).zip(&rows_dn) {
            let (a, b) = (&a[x..x + BLK], &b[x..x + BLK]);
            for l in 0..BLK {
                acc[l] += ki * (a[l] + b[l]);
            }
        }
        out[x..x + BLK].copy_from_slice(&acc);
        x += BLK;
    }
    for xx in x..w {
        let mut acc = centre_row[xx] * k0;
        for ((&ki, a), b) in k[1..].iter().zip(&rows_up).zip(&rows_dn) {
            acc += ki * (a[xx] + b[xx]);
        }
        out[xx] = acc;
    }
}

/// Vertical pass for output rows `y` and `y + 1` at once, bit-identical to two
/// [`vertical_single`] calls (same operands, same order) but loading each input row once: at tap
/// `i`, row `y + 1 − i` of the second output is row `y − (i − 1)` of the first, and row `y + i` of
/// the first is row `y + 1 + (i − 1)` of the second.
#[inline(always)]
fn vertical_pair(src: &Plane, y: usize, k: &[f32], out_a: &mut [f32], out_b: &mut [f32]) {
    let (w, h) = (src.w, src.h);
    let k0 = k[0];
    // up[i] = s(y − i), dn[i] = s(y + 1 + i) for i = 0..=R
    let up: Vec<&[f32]> = (0..k.len())
        .map(|i| src.row(reflect101(y as isize - i as isize, h)))
        .collect();
    let dn: Vec<&[f32]> = (0..k.len())
        .map(|i| src.row(reflect101(y as isize + 1 + i as isize, h)))
        .collect();
    let mut x = 0;
    while x + VBLK <= w {
        let mut acc_a = [0.0f32; VBLK];
        let mut acc_b = [0.0f32; VBLK];
        let mut up_prev = [0.0f32; VBLK];
        let mut dn_prev = [0.0f32; VBLK];
        up_prev.copy_from_slice(&up[0][x..x + VBLK]);
        dn_prev.copy_from_slice(&dn[0][x..x + VBLK]);
        for l in 0..VBLK {
            acc_a[l] = up_prev[l] * k0;
            acc_b[l] = dn_prev[l] * k0;
        }
        for ((&ki, u), d) in k[1..].iter().zip(&up[1..]).zip(&dn[1..]) {
            let mut up_new = [0.0f32; VBLK];
            let mut dn_new = [0.0f32; VBLK];
            up_new.copy_from_slice(&u[x..x + VBLK]);
            dn_new.copy_from_slice(&d[x..x + VBLK]);
            for l in 0..VBLK {
                // first: s(y − i) + s(y + i); second: s(y + 1 − i) + s(y + 1 + i)
                acc_a[l] += ki * (up_new[l] + dn_prev[l]);
                acc_b[l] += ki * (up_prev[l] + dn_new[l]);
            }
            up_prev = up_new;
            dn_prev = dn_new;
        }
        out_a[x..x + VBLK].copy_from_slice(&acc_a);
        out_b[x..x + VBLK].copy_from_slice(&acc_b);
        x += VBLK;
    }
    for xx in x..w {
        let (mut up_prev, mut dn_prev) = (up[0][xx], dn[0][xx]);
        let mut acc_a = up_prev * k0;
        let mut acc_b = dn_prev * k0;
        for ((&ki, u), d) in k[1..].iter().zip(&up[1..]).zip(&dn[1..]) {
            let (un, dnn) = (u[xx], d[xx]);
            acc_a += ki * (un + dn_prev);
            acc_b += ki * (up_prev + dnn);
            up_prev = un;
            dn_prev = dnn;
        }
        out_a[xx] = acc_a;
        out_b[xx] = acc_b;
    }
}

/// Pads the vertically filtered row `tmp[r..r + w]` (reflect-101 or wrap) and writes its horizontal
/// convolution into `out`, register-blocked: `BLK` outputs accumulate over all taps.
#[inline(always)]
fn horizontal(tmp: &mut [f32], out: &mut [f32], k: &[f32], wrap: bool) {
    let w = out.len();
    let r = k.len() - 1;
    let k0 = k[0];
    for j in 1..=r {
        tmp[r - j] = tmp[r + map_col(-(j as isize), w, wrap)];
        tmp[r + w - 1 + j] = tmp[r + map_col((w - 1 + j) as isize, w, wrap)];
    }
    let mut blocks = out.chunks_exact_mut(BLK);
    let mut x = 0;
    for blk in &mut blocks {
        let mut acc = [0.0f32; BLK];
        let c = &tmp[r + x..r + x + BLK];
        for l in 0..BLK {
            acc[l] = c[l] * k0;
        }
        for (i, &ki) in k.iter().enumerate().skip(1) {
            let a = &tmp[r + x - i..r + x - i + BLK];
            let b = &tmp[r + x + i..r + x + i + BLK];
            for l in 0..BLK {
                acc[l] += ki * (a[l] + b[l]);
            }
        }
        blk.copy_from_slice(&acc);
        x += BLK;
    }
    for (xx, o) in blocks.into_remainder().iter_mut().enumerate() {
        let x = x + xx;
        let mut acc = tmp[r + x] * k0;
        for (i, &ki) in k.iter().enumerate().skip(1) {
            acc += ki * (tmp[r + x - i] + tmp[r + x + i]);
        }
        *o = acc;
    }
}

/// Bilinear ×2 up-sampling with OpenCV's `INTER_LINEAR` pixel mapping (output pixel `u` samples the
/// input at `u/2 − 0.25`); rows clamp at the border, columns clamp or wrap.
pub(crate) fn upsample2(src: &Plane, wrap: bool, pool: &Pool) -> Plane {
    let (w, h) = (src.w, src.h);
    let (w2, h2) = (2 * w, 2 * h);
    let mut dst = pool.plane(w2, h2);
    if w == 0 || h == 0 {
        return dst;
    }
    let clampc = |p: isize| -> usize {
        if wrap {
            p.rem_euclid(w as isize) as usize
        } else {
            p.clamp(0, w as isize - 1) as usize
        }
    };
    // horizontally up-sampled rows
    let mut hrows = pool.take(w2 * h);
    hrows.par_chunks_mut(w2).enumerate().for_each(|(y, out)| {
        let s = src.row(y);
        for (i, pair) in out.chunks_exact_mut(2).enumerate() {
            let l = s[clampc(i as isize - 1)];
            let c = s[i];
            let rr = s[clampc(i as isize + 1)];
            pair[0] = 0.25 * l + 0.75 * c;
            pair[1] = 0.75 * c + 0.25 * rr;
        }
    });
    dst.data
        .par_chunks_mut(w2 * 2)
        .enumerate()
        .for_each(|(j, out)| {
            let up = j.saturating_sub(1);
            let down = (j + 1).min(h - 1);
            let c = &hrows[j * w2..(j + 1) * w2];
            let a = &hrows[up * w2..(up + 1) * w2];
            let b = &hrows[down * w2..(down + 1) * w2];
            let (r0, r1) = out.split_at_mut(w2);
            for ((o, &x), &z) in r0.iter_mut().zip(a).zip(c) {
                *o = 0.25 * x + 0.75 * z;
            }
            for ((o, &z), &x) in r1.iter_mut().zip(c).zip(b) {
                *o = 0.75 * z + 0.25 * x;
            }
        });
    pool.give(hrows);
    dst
}

/// Nearest-neighbour ×½ down-sampling (every second pixel, `w/2 × h/2`), OpenCV's `INTER_NEAREST`.
pub(crate) fn downsample2(src: &Plane, pool: &Pool) -> Plane {
    let (w, h) = (src.w / 2, src.h / 2);
    let mut dst = pool.plane(w, h);
    for (y, out) in dst.data.chunks_exact_mut(w.max(1)).enumerate().take(h) {
        let s = src.row(2 * y);
        for (o, p) in out.iter_mut().zip(s.chunks_exact(2)) {
            *o = p[0];
        }
    }
    dst
}

/// One octave: `S + 3` Gaussian planes (the DoG `gauss[i + 1] − gauss[i]` is formed on the fly).
#[derive(Debug, Clone, Default)]
pub(crate) struct Octave {
    /// Gaussian planes, layer 0 is the octave's base.
    pub gauss: Vec<Plane>,
}

/// The incremental blur σ of each layer (`sig[0] = σ`, `sig[i] = σ·kⁱ⁻¹·√(k² − 1)`), in `f64` like
/// OpenCV.
pub(crate) fn layer_sigmas(layers: usize, sigma: f64) -> Vec<f64> {
    let k = 2f64.powf(1.0 / layers as f64);
    let mut sig = vec![sigma; layers + 3];
    for (i, s) in sig.iter_mut().enumerate().skip(1) {
        let prev = k.powi(i as i32 - 1) * sigma;
        let total = prev * k;
        *s = (total * total - prev * prev).sqrt();
    }
    sig
}

/// Builds the Gaussian pyramid from the (already blurred) `base`.
///
/// Octave `o > 0` starts from layer `S` of octave `o − 1` down-sampled by two; layer `i > 0` is
/// layer `i − 1` blurred by the incremental σ. Complexity `O(w·h·σ)` overall.
pub(crate) fn build_pyramid(
    base: Plane,
    octaves: usize,
    layers: usize,
    sigma: f64,
    wrap: bool,
    pool: &Pool,
) -> Vec<Octave> {
    let sig = layer_sigmas(layers, sigma);
    let kernels: Vec<Vec<f32>> = sig.iter().map(|&s| gaussian_half_kernel(s)).collect();
    let mut out: Vec<Octave> = Vec::with_capacity(octaves);
    let mut next_base = Some(base);
    for o in 0..octaves {
        let first = match next_base.take() {
            Some(b) => b,
            None => match out.last().and_then(|prev: &Octave| prev.gauss.get(layers)) {
                Some(p) => downsample2(p, pool),
                None => break,
            },
        };
        if o > 0 && (first.w == 0 || first.h == 0) {
            break;
        }
        let mut gauss = Vec::with_capacity(layers + 3);
        gauss.push(first);
        for kernel in kernels.iter().skip(1) {
            let mut dst = Plane::default();
            if let Some(src) = gauss.last() {
                blur(src, &mut dst, kernel, wrap, pool);
            }
            gauss.push(dst);
        }
        out.push(Octave { gauss });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect101_matches_opencv_border_default() {
        let n = 5;
        let got: Vec<usize> = (-4..9).map(|p| reflect101(p, n)).collect();
        assert_eq!(got, vec![4, 3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1, 0]);
    }

    #[test]
    fn gaussian_kernel_is_normalized_and_decreasing() {
        let k = gaussian_half_kernel(1.6);
        let s: f32 = k[0] + 2.0 * k[1..].iter().sum::<f32>();
        assert!((s - 1.0).abs() < 1e-5);
        assert!(k.windows(2).all(|p| p[0] > p[1]));
        assert_eq!(k.len(), 8); // ksize = round(13.8) | 1 = 15 taps, radius 7
    }

    #[test]
    fn two_row_vertical_pass_equals_single_rows() {
        let (w, h) = (37, 11);
        let p = Plane {
            w,
            h,
            data: (0..w * h)
                .map(|i| ((i * 7919) % 101) as f32 / 101.0)
                .collect(),
        };
        let k = gaussian_half_kernel(2.3);
        for y in 0..h - 1 {
            let (mut a, mut b) = (vec![0.0; w], vec![0.0; w]);
            vertical_pair(&p, y, &k, &mut a, &mut b);
            let (mut sa, mut sb) = (vec![0.0; w], vec![0.0; w]);
            vertical_single(&p, y, &k, &mut sa);
            vertical_single(&p, y + 1, &k, &mut sb);
            assert_eq!(a, sa);
            assert_eq!(b, sb);
        }
    }

    #[test]
    fn blur_preserves_constant() {
        let p = Plane {
            w: 7,
            h: 5,
            data: vec![0.3; 35],
        };
        let mut d = Plane::default();
        blur(
            &p,
            &mut d,
            &gaussian_half_kernel(2.0),
            false,
            &Pool::default(),
        );
        assert!(d.data.iter().all(|v| (v - 0.3).abs() < 1e-6));
    }
}
