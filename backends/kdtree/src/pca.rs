//! Principal component analysis of SIFT descriptors (the projection the kd-trees search in).

use nalgebra::{DMatrix, SymmetricEigen};
use topomap_traits::{Error, Result, Sift};

/// Largest number of projected dimensions supported by the kd-trees.
pub const MAX_DIMS: usize = 32;

/// Projected dimensions the kd-trees are compiled for (kiddo needs them as constants).
pub const SUPPORTED_DIMS: [usize; 6] = [8, 12, 16, 20, 24, 32];

/// A PCA basis of 128-d SIFT descriptors: the mean and the `dims` leading eigenvectors of the
/// covariance.
///
/// Method: sample covariance `Σ = (1/n) Σᵢ (xᵢ − μ)(xᵢ − μ)ᵀ` (accumulated with a GEMM in `f32`,
/// then symmetrised in `f64`), eigen-decomposition with nalgebra's [`SymmetricEigen`], eigenvectors
/// sorted by descending eigenvalue (ties by original index) and signed so that their largest-magnitude
/// component is positive. Everything is deterministic: the same sample gives a bit-identical basis
/// on any machine thread count.
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    mean: [f32; 128],
    /// Row-major `dims × 128` projection matrix.
    rows: Vec<[f32; 128]>,
    /// Eigenvalues of the kept components (descending).
    eigenvalues: Vec<f64>,
    /// Sum of all 128 eigenvalues (total variance).
    total_variance: f64,
}

impl Pca {
    /// Fits a basis of `dims` components on `sample`.
    ///
    /// When `sample` holds more than [`Pca::MAX_SAMPLE`] descriptors, an evenly strided subset of
    /// that many is used (deterministic, no RNG).
    ///
    /// Errors: `dims` not one of [`SUPPORTED_DIMS`] → `InvalidParameter`; fewer than 2 sample
    /// descriptors → `TooFewSamples`; an eigen-decomposition producing non-finite values →
    /// `Degenerate`.
    ///
    /// Complexity: `O(min(n, MAX_SAMPLE) · 128²)` for the covariance plus `O(128³)` for the
    /// eigen-decomposition (about 2–4 ms on one core).
    ///
    /// ```
    /// use topomap_kdtree::Pca;
    /// use topomap_traits::Sift;
    /// let sample: Vec<Sift> = (0..64u8)
    ///     .map(|i| { let mut d = [0u8; 128]; d[0] = i; d[1] = i / 2; d[5] = 63 - i; Sift(d) })
    ///     .collect();
    /// let pca = Pca::fit(&sample, 8).unwrap();
    /// assert_eq!(pca.dims(), 8);
    /// assert!(pca.explained_variance() > 0.99);
    /// ```
    pub fn fit(sample: &[Sift], dims: usize) -> Result<Pca> {
        let (mean, cov) = Self::mean_and_covariance(sample, dims)?;
        let eig = SymmetricEigen::new(cov);
        if eig.eigenvalues.iter().any(|v| !v.is_finite())
            || eig.eigenvectors.iter().any(|v| !v.is_finite())
        {
            return Err(Error::degenerate("PCA eigen-decomposition is not finite"));
        }
        let mut order: Vec<usize> = (0..128).collect();
        order.sort_by(|&a, &b| {
            eig.eigenvalues[b]
                .total_cmp(&eig.eigenvalues[a])
                .then(a.cmp(&b))
        });
        let total_variance: f64 = eig.eigenvalues.iter().map(|v| v.max(0.0)).sum();
        Ok(Self::from_components(
            mean,
            total_variance,
            &eig.eigenvectors,
            &eig.eigenvalues,
            &order[..dims],
        ))
    }

    /// Largest number of descriptors [`Pca::fit`] uses (a strided subset beyond that).
    pub const MAX_SAMPLE: usize = 4096;

    /// Number of projected dimensions.
    pub fn dims(&self) -> usize {
        self.rows.len()
    }

    /// The projection rows (`dims × 128`).
    pub(crate) fn rows(&self) -> &[[f32; 128]] {
        &self.rows
    }

    /// The mean descriptor.
    pub fn mean(&self) -> &[f32; 128] {
        &self.mean
    }

    /// Eigenvalues of the kept components, descending (units: squared descriptor units).
    pub fn eigenvalues(&self) -> &[f64] {
        &self.eigenvalues
    }

    /// Fraction of the sample's total variance the kept components explain (0…1; 1 when the
    /// sample has no variance).
    pub fn explained_variance(&self) -> f64 {
        if self.total_variance > 0.0 {
            self.eigenvalues.iter().sum::<f64>() / self.total_variance
        } else {
            1.0
        }
    }

    /// Projects one descriptor: `out[k] = rowₖ · (x − μ)` for `k < dims` (the rest of `out` is
    /// left untouched). `O(128 · dims)`.
    #[inline(always)]
    pub fn project_into(&self, d: &Sift, out: &mut [f32]) {
        let mut c = [0f32; 128];
        for ((c, &v), m) in c.iter_mut().zip(d.0.iter()).zip(self.mean.iter()) {
            *c = v as f32 - m;
        }
        for (o, row) in out.iter_mut().zip(self.rows.iter()) {
            *o = dot128(row, &c);
        }
    }

    /// Projects many descriptors into `n` arrays of `D` values (`D` should equal
    /// [`dims`](Pca::dims); missing dimensions are zero, extra ones dropped), with one GEMM
    /// (nalgebra / matrixmultiply, single-threaded, so deterministic on a given CPU). The values
    /// can differ from [`project_into`](Pca::project_into) in the last bits (different summation
    /// order and fused multiply-adds). `O(n · 128 · D)`.
    pub fn project_all<const D: usize>(&self, ds: &[Sift]) -> Vec<[f32; D]> {
        let mut out = vec![[0f32; D]; ds.len()];
        let k = D.min(self.rows.len());
        if k == 0 || ds.is_empty() {
            return out;
        }
        let p = DMatrix::<f32>::from_fn(k, 128, |r, c| self.rows[r][c]);
        const CHUNK: usize = 4096;
        for (dc, oc) in ds.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
            let mut x = DMatrix::<f32>::zeros(128, dc.len());
            for (j, d) in dc.iter().enumerate() {
                for (r, (&v, m)) in d.0.iter().zip(self.mean.iter()).enumerate() {
                    x[(r, j)] = v as f32 - m;
                }
            }
            let y = &p * &x;
            for (j, o) in oc.iter_mut().enumerate() {
                for (r, v) in o.iter_mut().take(k).enumerate() {
                    *v = y[(r, j)];
                }
            }
        }
        out
    }
}

impl Pca {
    /// The model from 128-d component vectors (`columns`, one per column) and their variances:
    /// rows in the given `order`, each signed so that its largest-magnitude entry is positive
    /// (a deterministic choice of the eigenvector sign), variances clamped at 0.
    fn from_components(
        mean: [f32; 128],
        total_variance: f64,
        columns: &DMatrix<f64>,
        variances: &nalgebra::DVector<f64>,
        order: &[usize],
    ) -> Pca {
        let mut rows = Vec::with_capacity(order.len());
        let mut eigenvalues = Vec::with_capacity(order.len());
        for &j in order {
            let col = columns.column(j);
            let mut big = 0usize;
            for r in 0..128 {
                if col[r].abs() > col[big].abs() {
                    big = r;
                }
            }
            let sign = if col[big] < 0.0 { -1.0 } else { 1.0 };
            let mut row = [0f32; 128];
            for (r, v) in row.iter_mut().enumerate() {
                *v = (sign * col[r]) as f32;
            }
            rows.push(row);
            eigenvalues.push(variances[j].max(0.0));
        }
        Pca {
            mean,
            rows,
            eigenvalues,
            total_variance,
        }
    }

    /// The checks shared by [`Pca::fit`] and [`Pca::fit_leading`] (`dims` supported, at least 2
    /// descriptors), then the mean (exact in integers) and the 128×128 covariance of an evenly
    /// strided subset of at most [`Pca::MAX_SAMPLE`] descriptors (centred data matrix times its
    /// transpose as one GEMM, symmetrized).
    fn mean_and_covariance(sample: &[Sift], dims: usize) -> Result<([f32; 128], DMatrix<f64>)> {
        if !SUPPORTED_DIMS.contains(&dims) {
            return Err(Error::invalid(format!(
                "PCA dims must be one of {SUPPORTED_DIMS:?}, got {dims}"
            )));
        }
        if sample.len() < 2 {
            return Err(Error::too_few(format!(
                "PCA needs at least 2 descriptors, got {}",
                sample.len()
            )));
        }
        let n = sample.len().min(Self::MAX_SAMPLE);
        let pick = |i: usize| &sample[(i * sample.len()) / n];
        let mut sum = [0u64; 128];
        for i in 0..n {
            for (s, &v) in sum.iter_mut().zip(pick(i).0.iter()) {
                *s += v as u64;
            }
        }
        let mut mean = [0f32; 128];
        for (m, s) in mean.iter_mut().zip(sum.iter()) {
            *m = (*s as f64 / n as f64) as f32;
        }
        let x = DMatrix::<f32>::from_fn(128, n, |r, c| pick(c).0[r] as f32 - mean[r]);
        let gram = &x * x.transpose();
        let cov = DMatrix::<f64>::from_fn(128, 128, |r, c| {
            0.5 * (gram[(r, c)] as f64 + gram[(c, r)] as f64) / n as f64
        });
        Ok((mean, cov))
    }
}

impl Pca {
    /// Like [`Pca::fit`], but finds only the leading `dims` components, by subspace iteration
    /// (Golub & Van Loan, §8.2.4: `Q ← qr(Σ·Q)`, `ITER` steps from the coordinate axes of the
    /// largest variances, `dims + 8` columns) and a Rayleigh–Ritz step, instead of the full
    /// 128×128 eigen-decomposition: about 4× faster, with components that approximate the
    /// leading eigenvectors (orthonormal to rounding). Deterministic. Errors: as [`Pca::fit`].
    pub fn fit_leading(sample: &[Sift], dims: usize) -> Result<Pca> {
        const ITER: usize = 6;
        let (mean, cov) = Self::mean_and_covariance(sample, dims)?;
        let total_variance: f64 = (0..128).map(|i| cov[(i, i)].max(0.0)).sum();
        let p = (dims + 8).min(128);
        let mut axes: Vec<usize> = (0..128).collect();
        axes.sort_by(|&a, &b| cov[(b, b)].total_cmp(&cov[(a, a)]).then(a.cmp(&b)));
        let mut q = DMatrix::<f64>::zeros(128, p);
        for (j, &a) in axes.iter().take(p).enumerate() {
            q[(a, j)] = 1.0;
        }
        for _ in 0..ITER {
            let z = &cov * &q;
            q = z.qr().q();
        }
        let t = q.transpose() * &cov * &q;
        let t = DMatrix::<f64>::from_fn(p, p, |r, c| 0.5 * (t[(r, c)] + t[(c, r)]));
        let eig = SymmetricEigen::new(t);
        let u = &q * &eig.eigenvectors;
        if eig.eigenvalues.iter().any(|v| !v.is_finite()) || u.iter().any(|v| !v.is_finite()) {
            return Err(Error::degenerate("PCA subspace iteration is not finite"));
        }
        let mut order: Vec<usize> = (0..p).collect();
        order.sort_by(|&a, &b| {
            eig.eigenvalues[b]
                .total_cmp(&eig.eigenvalues[a])
                .then(a.cmp(&b))
        });
        Ok(Self::from_components(
            mean,
            total_variance,
            &u,
            &eig.eigenvalues,
            &order[..dims],
        ))
    }
}

impl Pca {
    /// Projects many descriptors into arrays of [`MAX_DIMS`] values (the first
    /// [`dims`](Pca::dims) set, the rest zero) with a direct loop: `y = R·x − R·μ`, four
    /// independent accumulators of `W ≥ dims` lanes (vectorizes). Fixed operation order, no
    /// contraction, so identical on every SIMD level; the values can differ from
    /// [`project_into`](Pca::project_into) in the last bits. `O(n · 128 · W)`.
    pub(crate) fn project_fast(&self, ds: &[Sift]) -> Vec<[f32; MAX_DIMS]> {
        match self.rows.len() {
            0..=8 => crate::dist::project_lanes::<8>(self, ds),
            9..=16 => crate::dist::project_lanes::<16>(self, ds),
            _ => crate::dist::project_lanes::<32>(self, ds),
        }
    }

    /// Generic body of [`project_fast`](Pca::project_fast) (inlined into SIMD-level wrappers).
    #[inline(always)]
    pub(crate) fn project_lanes_body<const W: usize>(&self, ds: &[Sift]) -> Vec<[f32; MAX_DIMS]> {
        let mut rt = [[0f32; W]; 128];
        let mut off = [0f32; W];
        for (k, row) in self.rows.iter().enumerate().take(W) {
            for j in 0..128 {
                rt[j][k] = row[j];
            }
            off[k] = dot128(row, &self.mean);
        }
        let mut out = vec![[0f32; MAX_DIMS]; ds.len()];
        for (o, d) in out.iter_mut().zip(ds) {
            let mut xf = [0f32; 128];
            for (x, &v) in xf.iter_mut().zip(d.0.iter()) {
                *x = v as f32;
            }
            let mut acc = [[0f32; W]; 4];
            for (x4, r4) in xf.chunks_exact(4).zip(rt.chunks_exact(4)) {
                for a in 0..4 {
                    let x = x4[a];
                    for k in 0..W {
                        acc[a][k] += x * r4[a][k];
                    }
                }
            }
            for k in 0..W.min(MAX_DIMS).min(self.rows.len()) {
                o[k] = ((acc[0][k] + acc[1][k]) + (acc[2][k] + acc[3][k])) - off[k];
            }
        }
        out
    }
}

/// 128-term dot product with 8 independent accumulators (vectorizes; fixed summation order).
#[inline(always)]
fn dot128(a: &[f32; 128], b: &[f32; 128]) -> f32 {
    let mut acc = [0f32; 16];
    for (ca, cb) in a.chunks_exact(16).zip(b.chunks_exact(16)) {
        for k in 0..16 {
            acc[k] += ca[k] * cb[k];
        }
    }
    let mut s = [0f32; 8];
    for k in 0..8 {
        s[k] = acc[k] + acc[k + 8];
    }
    (s[0] + s[4]) + (s[1] + s[5]) + ((s[2] + s[6]) + (s[3] + s[7]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matcher::tests::clustered;

    #[test]
    fn fit_is_deterministic_and_orthonormal() {
        let s = clustered(3000, 10, 10.0, 1);
        let a = Pca::fit(&s, 16).unwrap();
        assert_eq!(a, Pca::fit(&s, 16).unwrap());
        for i in 0..16 {
            for j in 0..16 {
                let d: f64 = (0..128)
                    .map(|k| a.rows[i][k] as f64 * a.rows[j][k] as f64)
                    .sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-4, "{i} {j} {d}");
            }
        }
        assert!(a.eigenvalues().windows(2).all(|w| w[0] >= w[1]));
        assert!(a.explained_variance() > 0.0 && a.explained_variance() <= 1.0 + 1e-9);
    }

    #[test]
    fn projection_is_a_lower_bound_of_the_distance() {
        let s = clustered(500, 5, 20.0, 2);
        let p = Pca::fit(&s, 24).unwrap();
        let proj = p.project_all::<24>(&s);
        for i in 0..100 {
            let mut one = [0f32; 24];
            p.project_into(&s[i], &mut one);
            for j in 0..100 {
                let pd: f32 = (0..24).map(|k| (proj[i][k] - proj[j][k]).powi(2)).sum();
                let ed = crate::dist_sq_u8(&s[i].0, &s[j].0) as f32;
                assert!(pd <= ed * 1.001 + 1.0, "{pd} {ed}");
            }
            for k in 0..24 {
                assert!((one[k] - proj[i][k]).abs() < 1e-2);
            }
        }
    }

    #[test]
    fn leading_fit_spans_the_leading_subspace() {
        let s = clustered(3000, 10, 10.0, 4);
        let full = Pca::fit(&s[..1024], 16).unwrap();
        let fast = Pca::fit_leading(&s[..1024], 16).unwrap();
        assert_eq!(fast, Pca::fit_leading(&s[..1024], 16).unwrap());
        for i in 0..16 {
            for j in 0..16 {
                let d: f64 = (0..128)
                    .map(|k| fast.rows[i][k] as f64 * fast.rows[j][k] as f64)
                    .sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-4, "{i} {j} {d}");
            }
        }
        // Captured variance close to the exact leading components'.
        let (a, b) = (fast.explained_variance(), full.explained_variance());
        assert!(a <= b + 1e-6 && a >= 0.97 * b, "{a} {b}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let s = clustered(10, 2, 5.0, 3);
        assert!(Pca::fit(&s, 10).is_err());
        assert!(Pca::fit(&s[..1], 8).is_err());
        // Constant sample: zero variance, still a valid (arbitrary) orthonormal basis.
        let c = vec![s[0]; 20];
        let p = Pca::fit(&c, 8).unwrap();
        assert_eq!(p.explained_variance(), 1.0);
    }
}
