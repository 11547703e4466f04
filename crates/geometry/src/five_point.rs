//! Calibrated relative pose from five bearing correspondences (Nistér's five-point method), its
//! non-linear refinement on the manifold of relative poses, and the [`FivePoint`] kernel.
//!
//! - [`five_point`]: Nistér (2004), "An efficient solution to the five-point relative pose problem",
//!   with Stewénius' Gauss–Jordan formulation: the 4-dimensional null space of the 5×9 epipolar
//!   constraint matrix, the ten cubic constraints `det E = 0`, `2EEᵀE − tr(EEᵀ)E = 0` as a 10×20
//!   matrix, elimination to a 10th-degree polynomial in one unknown, real roots by a Sturm sequence
//!   with bisection and safeguarded Halley/Newton polishing. Solutions that the polynomial resolves
//!   poorly (clustered roots) are polished by Gauss–Newton on the original cubics, and an
//!   ill-conditioned Sturm chain (a near-double root) falls back to companion-matrix eigenvalues.
//!   It works on unit bearings in any direction (panoramic cameras), never dividing by `z`.
//! - [`refine_pose`]: Levenberg–Marquardt on the weighted sum of squared Sampson errors on the
//!   sphere ([`sampson_bearing_sq`]), with `R ← R·exp([ω]×)` and `t` moving on the unit sphere.
//! - [`FivePoint`]: the [`MinimalSolver`] wrapping both (sample size 5, up to 10 models).

// `!(x > t)` is deliberate throughout: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Matrix5, SMatrix, Schur, SymmetricEigen, Unit, Vector3, Vector5};
use topomap_traits::{
    Correspondences, MinimalSolver, ModelKind, RelativePose, Space, TwoViewModel,
};

use crate::pose::{essential_from_pose, pose_from_essential, skew};
use crate::residual::sampson_bearing_sq;

// ---------------------------------------------------------------------------------------------
// Monomial bookkeeping for the cubic constraints.
//
// The essential matrix is E = x·X + y·Y + z·Z + w·W (w = 1) with X, Y, Z, W a basis of the null
// space. Polynomials are homogeneous in (x, y, z, w): degree 1 has 4 coefficients, degree 2 has 10,
// degree 3 has 20. The degree-3 order is Nistér's: the first ten columns are eliminated and the
// last ten are [xz², xz, x, yz², yz, y, z³, z², z, 1].
// ---------------------------------------------------------------------------------------------

/// Exponents of (x, y, z, w) of the degree-2 monomials.
const DEG2: [[u8; 4]; 10] = [
    [2, 0, 0, 0],
    [1, 1, 0, 0],
    [1, 0, 1, 0],
    [1, 0, 0, 1],
    [0, 2, 0, 0],
    [0, 1, 1, 0],
    [0, 1, 0, 1],
    [0, 0, 2, 0],
    [0, 0, 1, 1],
    [0, 0, 0, 2],
];

/// Exponents of (x, y, z, w) of the degree-3 monomials, in Nistér's column order:
/// x³ y³ x²y xy² x²z x² y²z y² xyz xy | xz² xz x yz² yz y z³ z² z 1.
const DEG3: [[u8; 4]; 20] = [
    [3, 0, 0, 0],
    [0, 3, 0, 0],
    [2, 1, 0, 0],
    [1, 2, 0, 0],
    [2, 0, 1, 0],
    [2, 0, 0, 1],
    [0, 2, 1, 0],
    [0, 2, 0, 1],
    [1, 1, 1, 0],
    [1, 1, 0, 1],
    [1, 0, 2, 0],
    [1, 0, 1, 1],
    [1, 0, 0, 2],
    [0, 1, 2, 0],
    [0, 1, 1, 1],
    [0, 1, 0, 2],
    [0, 0, 3, 0],
    [0, 0, 2, 1],
    [0, 0, 1, 2],
    [0, 0, 0, 3],
];

const fn same(a: [u8; 4], b: [u8; 4]) -> bool {
    a[0] == b[0] && a[1] == b[1] && a[2] == b[2] && a[3] == b[3]
}

const fn find<const N: usize>(list: &[[u8; 4]; N], e: [u8; 4]) -> usize {
    let mut i = 0;
    while i < N {
        if same(list[i], e) {
            return i;
        }
        i += 1;
    }
    N
}

/// `MUL11[i][j]`: the degree-2 index of variable i times variable j.
const MUL11: [[usize; 4]; 4] = {
    let mut t = [[0usize; 4]; 4];
    let mut i = 0;
    while i < 4 {
        let mut j = 0;
        while j < 4 {
            let mut e = [0u8; 4];
            e[i] += 1;
            e[j] += 1;
            t[i][j] = find(&DEG2, e);
            j += 1;
        }
        i += 1;
    }
    t
};

/// `MUL21[m][v]`: the degree-3 index of degree-2 monomial m times variable v.
const MUL21: [[usize; 4]; 10] = {
    let mut t = [[0usize; 4]; 10];
    let mut m = 0;
    while m < 10 {
        let mut v = 0;
        while v < 4 {
            let mut e = DEG2[m];
            e[v] += 1;
            t[m][v] = find(&DEG3, e);
            v += 1;
        }
        m += 1;
    }
    t
};

// Every product lands on a listed monomial (checked at compile time).
const _: () = {
    let mut i = 0;
    while i < 4 {
        let mut j = 0;
        while j < 4 {
            assert!(MUL11[i][j] < 10);
            j += 1;
        }
        let mut m = 0;
        while m < 10 {
            assert!(MUL21[m][i] < 20);
            m += 1;
        }
        i += 1;
    }
};

type P1 = [f64; 4];
type P2 = [f64; 10];
type P3 = [f64; 20];

#[inline(always)]
fn mul11(p: &P1, q: &P1) -> P2 {
    let mut o = [0.0; 10];
    for i in 0..4 {
        for j in 0..4 {
            o[MUL11[i][j]] += p[i] * q[j];
        }
    }
    o
}

#[inline(always)]
fn mul21_add(p: &P2, q: &P1, o: &mut P3) {
    for m in 0..10 {
        for v in 0..4 {
            o[MUL21[m][v]] += p[m] * q[v];
        }
    }
}

#[inline(always)]
fn sub2(a: &P2, b: &P2) -> P2 {
    let mut o = *a;
    for (oi, bi) in o.iter_mut().zip(b) {
        *oi -= bi;
    }
    o
}

/// Product of univariate polynomials (coefficients lowest degree first), truncated to `K` terms.
#[inline(always)]
fn pmul<const N: usize, const M: usize, const K: usize>(a: &[f64; N], b: &[f64; M]) -> [f64; K] {
    let mut o = [0.0; K];
    for i in 0..N {
        for j in 0..M {
            if i + j < K {
                o[i + j] += a[i] * b[j];
            }
        }
    }
    o
}

#[inline(always)]
fn psub<const K: usize>(a: &[f64; K], b: &[f64; K]) -> [f64; K] {
    let mut o = *a;
    for (oi, bi) in o.iter_mut().zip(b) {
        *oi -= bi;
    }
    o
}

/// Horner evaluation, coefficients lowest degree first.
#[inline(always)]
fn horner(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
}

// ---------------------------------------------------------------------------------------------
// Real roots of a polynomial of degree ≤ 10 by Sturm sequences.
// ---------------------------------------------------------------------------------------------

/// Largest degree handled by the root finder.
const MAX_DEG: usize = 10;

/// A Sturm chain `p₀ = p, p₁ = p′, p_{k+1} = −rem(p_{k−1}, p_k)` (each scaled by a positive
/// constant), stored with the degree of every member.
struct Sturm {
    /// Smallest relative size of a remainder, `max|rem| / max|dividend|`; tiny values mean p and
    /// p′ nearly share a root (a near-double root), where floating-point sign counts may fail.
    min_ratio: f64,
    polys: [[f64; MAX_DEG + 1]; MAX_DEG + 1],
    degs: [usize; MAX_DEG + 1],
    len: usize,
}

/// Largest absolute value (plain comparisons: NaN is ignored, which only shortens a chain).
#[inline(always)]
fn max_abs(v: &[f64]) -> f64 {
    let mut m = 0.0f64;
    for x in v {
        let a = x.abs();
        if a > m {
            m = a;
        }
    }
    m
}

impl Sturm {
    /// Builds the chain of the monic polynomial `p` of degree `n` (1 ≤ n ≤ 10).
    fn new(p: &[f64; MAX_DEG + 1], n: usize) -> Sturm {
        let mut s = Sturm {
            min_ratio: f64::INFINITY,
            polys: [[0.0; MAX_DEG + 1]; MAX_DEG + 1],
            degs: [0; MAX_DEG + 1],
            len: 2,
        };
        s.polys[0] = *p;
        s.degs[0] = n;
        // p′ / n is monic of degree n − 1.
        let inv_n = 1.0 / n as f64;
        for (i, pi) in p.iter().enumerate().take(n + 1).skip(1) {
            s.polys[1][i - 1] = pi * (i as f64) * inv_n;
        }
        s.degs[1] = n - 1;
        while s.len <= MAX_DEG && s.degs[s.len - 1] > 0 {
            let k = s.len - 1;
            let (da, db) = (s.degs[k - 1], s.degs[k]);
            let a = &s.polys[k - 1];
            let b = &s.polys[k];
            let mut r = [0.0f64; MAX_DEG + 1];
            let inv_lead = 1.0 / b[db];
            if da == db + 1 {
                // The generic step: a linear quotient q1·x + q0.
                let q1 = a[da] * inv_lead;
                let q0 = (a[db] - q1 * b[db - 1]) * inv_lead;
                r[0] = a[0] - q0 * b[0];
                for i in 1..db {
                    r[i] = a[i] - q0 * b[i] - q1 * b[i - 1];
                }
            } else {
                // Long division: eliminate the terms of degree ≥ db.
                r = *a;
                for i in (db..=da).rev() {
                    let q = r[i] * inv_lead;
                    for j in 0..=db {
                        r[i - db + j] -= q * b[j];
                    }
                }
                for ri in r[db..].iter_mut() {
                    *ri = 0.0;
                }
            }
            let scale_a = max_abs(&a[..=da]);
            let rmax = max_abs(&r[..db]);
            // A (numerically) zero remainder: p_k is the gcd, the chain ends here.
            if !(rmax > 1e-14 * scale_a) || !rmax.is_finite() {
                s.min_ratio = 0.0;
                break;
            }
            s.min_ratio = s.min_ratio.min(rmax / scale_a);
            let inv = -1.0 / rmax;
            let mut deg = 0;
            for (i, ri) in r[..db].iter_mut().enumerate() {
                *ri *= inv;
                if ri.abs() > 1e-13 {
                    deg = i;
                }
            }
            for ri in r[deg + 1..].iter_mut() {
                *ri = 0.0;
            }
            s.polys[s.len] = r;
            s.degs[s.len] = deg;
            s.len += 1;
        }
        s
    }

    /// Number of sign changes of the chain at `x` (an exact zero counts as positive).
    #[inline]
    fn sign_changes(&self, x: f64) -> i32 {
        let mut negative = 0u32;
        for k in 0..self.len {
            let v = horner(&self.polys[k][..=self.degs[k]], x);
            negative |= ((v < 0.0) as u32) << k;
        }
        let pairs = (1u32 << (self.len - 1)) - 1;
        ((negative ^ (negative >> 1)) & pairs).count_ones() as i32
    }
}

/// Sturm chains with a remainder smaller than this (relative) are not trusted.
const ILL_CONDITIONED_CHAIN: f64 = 1e-6;

/// The real roots of `c[0] + c[1] z + … + c[10] z¹⁰` into `roots`, returning how many and whether
/// the Sturm chain was well conditioned (otherwise a near-double root may have been missed).
///
/// Leading coefficients below 1e-14 of the largest are dropped (roots at infinity). Roots are
/// isolated by bisection on Sturm sign counts inside Fujiwara's bound, then polished by Halley's
/// (or Newton's) method safeguarded by bisection. Allocation-free; never panics.
fn real_roots(c: &[f64; MAX_DEG + 1], roots: &mut [f64; MAX_DEG]) -> (usize, bool) {
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale > 0.0) || !scale.is_finite() {
        return (0, true);
    }
    let mut n = MAX_DEG;
    while n > 0 && c[n].abs() <= 1e-14 * scale {
        n -= 1;
    }
    if n == 0 {
        return (0, true);
    }
    let mut p = [0.0; MAX_DEG + 1];
    let inv = 1.0 / c[n];
    for i in 0..n {
        p[i] = c[i] * inv;
    }
    p[n] = 1.0;
    // Fujiwara's bound on the moduli of the roots, 2·max_k |p_{n−k}|^{1/k} (the last term halved),
    // rounded up to a power of two per term from the exponent bits (no pow calls).
    let mut log2_bound = i32::MIN;
    for k in 1..=n {
        let a = p[n - k].abs() * if k == n { 0.5 } else { 1.0 };
        if a > 0.0 {
            // a < 2^(e+1), so a^(1/k) < 2^ceil((e+1)/k).
            let e = ((a.to_bits() >> 52) & 0x7ff) as i32 - 1022;
            let k = k as i32;
            let q = if e >= 0 { (e + k - 1) / k } else { -((-e) / k) };
            log2_bound = log2_bound.max(q);
        }
    }
    let log2_bound = log2_bound.clamp(-60, 1000) + 1;
    let bound = f64::from_bits(((log2_bound + 1023) as u64) << 52);
    if !bound.is_finite() {
        return (0, true);
    }
    let sturm = Sturm::new(&p, n);
    let mut iso = Isolation {
        sturm: &sturm,
        p: &p,
        roots,
        found: 0,
        budget: 400,
    };
    let (va, vb) = (sturm.sign_changes(-bound), sturm.sign_changes(bound));
    iso.isolate(-bound, bound, va, vb, 0);
    (iso.found, sturm.min_ratio > ILL_CONDITIONED_CHAIN)
}

/// Candidate real roots of `c[0] + … + c[10] z¹⁰` from the eigenvalues of its companion matrix
/// (Schur decomposition; backward stable, so a near-double real pair is not lost). Eigenvalues
/// with an imaginary part up to `1e-4·(1 + |z|)` count as real. Slower than [`real_roots`]; used
/// only when its Sturm chain is ill conditioned. Roots at infinity (tiny leading coefficients)
/// appear as zeros; callers verify every candidate.
fn companion_roots(c: &[f64; MAX_DEG + 1], roots: &mut [f64; MAX_DEG]) -> usize {
    let scale = max_abs(c);
    if !(scale > 0.0) || !scale.is_finite() {
        return 0;
    }
    let mut n = MAX_DEG;
    while n > 0 && c[n].abs() <= 1e-14 * scale {
        n -= 1;
    }
    if n == 0 {
        return 0;
    }
    // z^(10−n)·p(z) / c_n: monic of degree 10 (the extra roots are zeros).
    let shift = MAX_DEG - n;
    let mut companion = SMatrix::<f64, MAX_DEG, MAX_DEG>::zeros();
    for i in 1..MAX_DEG {
        companion[(i, i - 1)] = 1.0;
    }
    for i in 0..=n {
        if i + shift < MAX_DEG {
            companion[(i + shift, MAX_DEG - 1)] = -c[i] / c[n];
        }
    }
    let Some(schur) = Schur::try_new(companion, f64::EPSILON, 1000) else {
        return 0;
    };
    let mut found = 0;
    for z in schur.complex_eigenvalues().iter() {
        // A near-real conjugate pair (a real pair perturbed off the axis) gives re ± |im|.
        if z.re.is_finite() && z.im.abs() <= 1e-4 * (1.0 + z.re.abs()) && found < MAX_DEG {
            roots[found] = z.re + z.im;
            found += 1;
        }
    }
    found
}

/// Recursive bisection on Sturm sign counts.
struct Isolation<'s> {
    sturm: &'s Sturm,
    p: &'s [f64; MAX_DEG + 1],
    roots: &'s mut [f64; MAX_DEG],
    found: usize,
    budget: usize,
}

impl Isolation<'_> {
    /// Finds the `va − vb` distinct roots in `(a, b]`.
    fn isolate(&mut self, a: f64, b: f64, va: i32, vb: i32, depth: usize) {
        let count = va - vb;
        if count <= 0 || self.found >= MAX_DEG || self.budget == 0 || depth > 100 {
            return;
        }
        self.budget -= 1;
        if count == 1 {
            self.roots[self.found] = polish(self.p, a, b);
            self.found += 1;
            return;
        }
        let mid = 0.5 * (a + b);
        if !(b - a > 1e-13 * a.abs().max(b.abs()).max(1.0)) {
            // A cluster of roots closer than the resolution: report it once.
            self.roots[self.found] = mid;
            self.found += 1;
            return;
        }
        let vm = self.sturm.sign_changes(mid);
        self.isolate(a, mid, va, vm, depth + 1);
        self.isolate(mid, b, vm, vb, depth + 1);
    }
}

/// The root of `p` in `(a, b]` where it is the only one: Newton's method safeguarded by bisection
/// (rtsafe). Falls back to Newton from the midpoint, clamped to the interval, when `p` does not
/// change sign (a root of even multiplicity).
fn polish(p: &[f64; MAX_DEG + 1], a: f64, b: f64) -> f64 {
    // p′ and p″, zero-padded.
    let mut dp = [0.0f64; MAX_DEG];
    for i in 0..MAX_DEG {
        dp[i] = (i + 1) as f64 * p[i + 1];
    }
    let mut ddp = [0.0f64; MAX_DEG - 1];
    for i in 0..MAX_DEG - 1 {
        ddp[i] = (i + 1) as f64 * dp[i + 1];
    }
    // Estrin's scheme (shorter dependency chains than Horner) for p, p′, p″ at once.
    let deriv = |x: f64| -> (f64, f64, f64) {
        let x2 = x * x;
        let x4 = x2 * x2;
        let x8 = x4 * x4;
        let f = ((p[0] + p[1] * x) + (p[2] + p[3] * x) * x2)
            + ((p[4] + p[5] * x) + (p[6] + p[7] * x) * x2) * x4
            + ((p[8] + p[9] * x) + p[10] * x2) * x8;
        let df = ((dp[0] + dp[1] * x) + (dp[2] + dp[3] * x) * x2)
            + ((dp[4] + dp[5] * x) + (dp[6] + dp[7] * x) * x2) * x4
            + (dp[8] + dp[9] * x) * x8;
        let ddf = ((ddp[0] + ddp[1] * x) + (ddp[2] + ddp[3] * x) * x2)
            + ((ddp[4] + ddp[5] * x) + (ddp[6] + ddp[7] * x) * x2) * x4
            + ddp[8] * x8;
        (f, df, ddf)
    };
    let (fa, _, _) = deriv(a);
    let (fb, _, _) = deriv(b);
    if fb == 0.0 {
        return b;
    }
    let (mut lo, mut hi) = (a, b);
    let bracketed = (fa < 0.0) != (fb < 0.0);
    let lo_negative = fa < 0.0;
    let mut x = 0.5 * (a + b);
    for _ in 0..100 {
        let (f, df, ddf) = deriv(x);
        if f == 0.0 {
            return x;
        }
        if bracketed {
            if (f < 0.0) == lo_negative {
                lo = x;
            } else {
                hi = x;
            }
        }
        // Halley's step 2ff′/(2f′² − ff″) (cubic convergence) when its correction to Newton's
        // step is mild (a factor within (1/2, 2)), Newton's step otherwise; one division.
        let df2 = df * df;
        let den = 2.0 * df2 - f * ddf;
        let halley = den > df2 && den < 4.0 * df2;
        let dx = if halley { 2.0 * f * df / den } else { f / df };
        let tol = if halley { 1e-6 } else { 1e-12 };
        if dx.abs() <= tol * x.abs().max(1.0) {
            // Converged: cubic (Halley) or quadratic (Newton) convergence makes the next step
            // negligible.
            return x - dx;
        }
        let mut xn = x - dx;
        if !(xn > lo && xn < hi) {
            if !bracketed {
                return x;
            }
            xn = 0.5 * (lo + hi);
        }
        let done = !(hi - lo > 1e-15 * x.abs().max(1.0));
        x = xn;
        if done {
            break;
        }
    }
    x
}

// ---------------------------------------------------------------------------------------------
// The five-point solver.
// ---------------------------------------------------------------------------------------------

/// Orthonormal basis of the null space of the 5×9 epipolar constraint matrix, by Householder QR of
/// its transpose (the last four columns of Q). Rows are the flattened (row-major) basis vectors.
fn null_space(a: &[Vector3<f64>; 5], b: &[Vector3<f64>; 5]) -> [[f64; 9]; 4] {
    // Columns of the 9×5 matrix: the coefficients b_r a_c of E_rc in b_iᵀ E a_i.
    let mut m = [[0.0f64; 9]; 5];
    for i in 0..5 {
        for r in 0..3 {
            for c in 0..3 {
                m[i][3 * r + c] = b[i][r] * a[i][c];
            }
        }
    }
    // Householder vectors (zero above the diagonal, so full-length loops are exact).
    let mut vs = [[0.0f64; 9]; 5];
    let mut betas = [0.0f64; 5];
    for k in 0..5 {
        let mut v = [0.0f64; 9];
        v[k..].copy_from_slice(&m[k][k..]);
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(norm > 0.0) {
            continue; // identity reflector
        }
        let alpha = if v[k] > 0.0 { -norm } else { norm };
        v[k] -= alpha;
        let vnorm2: f64 = v.iter().map(|x| x * x).sum();
        if !(vnorm2 > 0.0) {
            continue;
        }
        let beta = 2.0 / vnorm2;
        for col in m.iter_mut().skip(k + 1) {
            let d: f64 = v.iter().zip(col.iter()).map(|(x, y)| x * y).sum();
            let f = beta * d;
            for (ci, vi) in col.iter_mut().zip(&v) {
                *ci -= f * vi;
            }
        }
        vs[k] = v;
        betas[k] = beta;
    }
    let mut out = [[0.0f64; 9]; 4];
    for (j, y) in out.iter_mut().enumerate() {
        y[5 + j] = 1.0;
        for k in (0..5).rev() {
            let d: f64 = vs[k].iter().zip(y.iter()).map(|(x, y)| x * y).sum();
            let f = betas[k] * d;
            for (yi, vi) in y.iter_mut().zip(&vs[k]) {
                *yi -= f * vi;
            }
        }
    }
    out
}

/// The 10×20 coefficient matrix of `det E = 0` and `(EEᵀ − ½tr(EEᵀ)I) E = 0`.
fn cubic_constraints(basis: &[[f64; 9]; 4]) -> [[f64; 20]; 10] {
    let mut e = [[[0.0f64; 4]; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            for (v, bv) in basis.iter().enumerate() {
                e[r][c][v] = bv[3 * r + c];
            }
        }
    }
    let mut rows = [[0.0f64; 20]; 10];
    // det E by cofactors along the first row.
    let c0 = sub2(&mul11(&e[1][1], &e[2][2]), &mul11(&e[1][2], &e[2][1]));
    let c1 = sub2(&mul11(&e[1][2], &e[2][0]), &mul11(&e[1][0], &e[2][2]));
    let c2 = sub2(&mul11(&e[1][0], &e[2][1]), &mul11(&e[1][1], &e[2][0]));
    mul21_add(&c0, &e[0][0], &mut rows[0]);
    mul21_add(&c1, &e[0][1], &mut rows[0]);
    mul21_add(&c2, &e[0][2], &mut rows[0]);
    // EEᵀ (symmetric) and Λ = EEᵀ − ½ tr(EEᵀ) I.
    let mut eet = [[[0.0f64; 10]; 3]; 3];
    for i in 0..3 {
        for j in i..3 {
            let mut s = [0.0f64; 10];
            for (eik, ejk) in e[i].iter().zip(&e[j]) {
                let p = mul11(eik, ejk);
                for (si, pi) in s.iter_mut().zip(&p) {
                    *si += pi;
                }
            }
            eet[i][j] = s;
            eet[j][i] = s;
        }
    }
    let mut half_trace = [0.0f64; 10];
    for (m, h) in half_trace.iter_mut().enumerate() {
        *h = 0.5 * (eet[0][0][m] + eet[1][1][m] + eet[2][2][m]);
    }
    for (i, row) in eet.iter_mut().enumerate() {
        row[i] = sub2(&row[i], &half_trace);
    }
    for i in 0..3 {
        for j in 0..3 {
            let row = &mut rows[1 + 3 * i + j];
            for k in 0..3 {
                mul21_add(&eet[i][k], &e[k][j], row);
            }
        }
    }
    rows
}

/// Reduces the left 10×10 block to the identity (partial pivoting) and returns the right halves
/// of rows 4..10 (the rows of x²z, x², y²z, y², xyz, xy), or `None` when the block is singular.
fn eliminate(m: &[[f64; 20]; 10]) -> Option<[[f64; 10]; 6]> {
    let mut m = *m;
    let mut sum2 = 0.0f64;
    for row in &m {
        for v in &row[..10] {
            sum2 += v * v;
        }
    }
    if !(sum2 > 0.0) || !sum2.is_finite() {
        return None;
    }
    let tiny = 1e-13 * sum2.sqrt();
    // Forward elimination to upper-triangular form (full-row updates: fixed trip counts).
    for c in 0..10 {
        let mut piv = c;
        let mut best = m[c][c].abs();
        for (r, row) in m.iter().enumerate().skip(c + 1) {
            if row[c].abs() > best {
                best = row[c].abs();
                piv = r;
            }
        }
        if !(best > tiny) {
            return None;
        }
        if piv != c {
            m.swap(c, piv);
        }
        let (top, bottom) = m.split_at_mut(c + 1);
        let pivot_row = &top[c];
        let inv = 1.0 / pivot_row[c];
        for row in bottom.iter_mut() {
            let f = row[c] * inv;
            for (x, p) in row.iter_mut().zip(pivot_row) {
                *x -= f * p;
            }
        }
    }
    // Back substitution, only for rows 4..10 (they depend only on each other).
    let mut out = [[0.0f64; 10]; 6];
    for r in (4..10).rev() {
        let inv = 1.0 / m[r][r];
        let mut row = [0.0f64; 10];
        row.copy_from_slice(&m[r][10..]);
        for s in r + 1..10 {
            let f = m[r][s];
            for (x, o) in row.iter_mut().zip(&out[s - 4]) {
                *x -= f * o;
            }
        }
        for x in row.iter_mut() {
            *x *= inv;
        }
        out[r - 4] = row;
    }
    Some(out)
}

/// Relative violation of the essential-matrix constraints, `(‖EEᵀE − ½tr(EEᵀ)E‖ + |det E|) / ‖E‖³`
/// (zero exactly for essential matrices).
#[inline]
fn essential_residual(e: &Matrix3<f64>) -> f64 {
    let eet = e * e.transpose();
    let half_trace = 0.5 * eet.trace();
    let c = eet * e - e * half_trace;
    let n = e.norm();
    (c.norm() + e.determinant().abs()) / (n * n * n)
}

/// Residuals and Jacobian of the ten cubic constraints at `(x, y, z)` (with `w = 1`).
#[inline(always)]
fn constraint_jacobian(
    m: &[[f64; 20]; 10],
    s: &Vector3<f64>,
) -> (SMatrix<f64, 10, 1>, SMatrix<f64, 10, 3>) {
    let px = [1.0, s.x, s.x * s.x, s.x * s.x * s.x];
    let py = [1.0, s.y, s.y * s.y, s.y * s.y * s.y];
    let pz = [1.0, s.z, s.z * s.z, s.z * s.z * s.z];
    let mut mono = [0.0f64; 20];
    let mut dx = [0.0f64; 20];
    let mut dy = [0.0f64; 20];
    let mut dz = [0.0f64; 20];
    for (i, e) in DEG3.iter().enumerate() {
        let (ex, ey, ez) = (e[0] as usize, e[1] as usize, e[2] as usize);
        mono[i] = px[ex] * py[ey] * pz[ez];
        if ex > 0 {
            dx[i] = ex as f64 * px[ex - 1] * py[ey] * pz[ez];
        }
        if ey > 0 {
            dy[i] = ey as f64 * px[ex] * py[ey - 1] * pz[ez];
        }
        if ez > 0 {
            dz[i] = ez as f64 * px[ex] * py[ey] * pz[ez - 1];
        }
    }
    let mut r = SMatrix::<f64, 10, 1>::zeros();
    let mut j = SMatrix::<f64, 10, 3>::zeros();
    for (k, row) in m.iter().enumerate() {
        let (mut v, mut jx, mut jy, mut jz) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..20 {
            v += row[i] * mono[i];
            jx += row[i] * dx[i];
            jy += row[i] * dy[i];
            jz += row[i] * dz[i];
        }
        r[k] = v;
        j[(k, 0)] = jx;
        j[(k, 1)] = jy;
        j[(k, 2)] = jz;
    }
    (r, j)
}

/// Gauss–Newton polishing of a solution `(x, y, z)` on the original ten cubic constraints (the
/// degree-10 polynomial loses accuracy when roots cluster). A step is kept only when it lowers the
/// residual; the input is returned when no step does.
fn polish_solution(
    m: &[[f64; 20]; 10],
    mut s: Vector3<f64>,
    max_iterations: usize,
) -> Vector3<f64> {
    let (mut r, mut j) = constraint_jacobian(m, &s);
    let mut cost = r.norm_squared();
    for _ in 0..max_iterations {
        if !(cost > 0.0) {
            break;
        }
        let n = j.tr_mul(&j);
        let g = j.tr_mul(&r);
        let Some(inv) = n.try_inverse() else {
            break;
        };
        let step = -(inv * g);
        if !step.iter().all(|v| v.is_finite()) {
            break;
        }
        let candidate = s + step;
        // A small step from a regular solution: Newton's quadratic convergence makes the next
        // one negligible, no need to verify.
        if step.norm() <= 1e-9 * (1.0 + s.norm()) {
            return candidate;
        }
        let (r2, j2) = constraint_jacobian(m, &candidate);
        let cost2 = r2.norm_squared();
        if !(cost2 < cost) {
            break;
        }
        s = candidate;
        r = r2;
        j = j2;
        cost = cost2;
    }
    s
}

/// Nistér's five-point solver: appends every real essential matrix `E` with `b_iᵀ E a_i = 0` for
/// the five correspondences, each scaled to unit Frobenius norm.
///
/// Method: Nistér (2004) in Stewénius' formulation. `E = xX + yY + zZ + W` over the null space of
/// the epipolar constraints (Householder QR); the ten cubic constraints (`det E = 0`,
/// `2EEᵀE − tr(EEᵀ)E = 0`) form a 10×20 matrix reduced by Gauss–Jordan elimination; three
/// differences of its rows give a 3×3 matrix `B(z)` polynomial in `z` with `B(z)·(x, y, 1)ᵀ = 0`,
/// whose determinant is a polynomial of degree 10. Its real roots come from Sturm sequences with
/// bisection and Halley/Newton polishing; `x`, `y` from the null vector of `B(z)`. A solution whose
/// `E` violates the essential constraints by more than 1e-13 (relative) is polished by Gauss–Newton
/// on the ten original cubics; when the Sturm chain is ill conditioned (near-double roots, which
/// floating-point sign counts can miss), the roots come from the companion matrix's eigenvalues
/// instead and every candidate is polished and verified.
///
/// Arguments: `a`, `b` — unit bearings in cameras A and B (any direction; `z` may be negative).
/// Appends at most 10 matrices to `out` and nothing for non-finite or degenerate input (a sample
/// with a rank-deficient constraint matrix may still append finite matrices that satisfy the
/// epipolar constraints). Allocation-free apart from the pushes. About 4 µs per call (release
/// build, median over random scenes; ~1% of samples take the slower companion-matrix path).
///
/// ```
/// use nalgebra::{Rotation3, Vector3};
/// use topomap_geometry::five_point::five_point;
/// let r = Rotation3::from_euler_angles(0.1, -0.2, 0.05);
/// let t = Vector3::new(0.3, 0.1, -1.0).normalize();
/// let pts = [
///     Vector3::new(0.5, 0.2, 4.0), Vector3::new(-1.0, 0.4, 5.0), Vector3::new(0.3, -0.8, 3.0),
///     Vector3::new(1.2, 1.0, 6.0), Vector3::new(-0.6, -0.5, 2.5),
/// ];
/// let a = pts.map(|x| x.normalize());
/// let b = pts.map(|x| (r * x + t).normalize());
/// let mut out = Vec::new();
/// five_point(&a, &b, &mut out);
/// let e_true = topomap_geometry::pose::skew(&t) * r.matrix() / 2f64.sqrt();
/// assert!(out.iter().any(|e| (e - e_true).norm() < 1e-6 || (e + e_true).norm() < 1e-6));
/// ```
pub fn five_point(a: &[Vector3<f64>; 5], b: &[Vector3<f64>; 5], out: &mut Vec<Matrix3<f64>>) {
    if !a
        .iter()
        .chain(b.iter())
        .all(|v| v.iter().all(|x| x.is_finite()))
    {
        return;
    }
    let basis = null_space(a, b);
    let constraints = cubic_constraints(&basis);
    let Some(g) = eliminate(&constraints) else {
        return;
    };
    // Rows of B(z): ⟨k⟩ = ⟨e⟩ − z⟨f⟩, ⟨l⟩ = ⟨g⟩ − z⟨h⟩, ⟨m⟩ = ⟨i⟩ − z⟨j⟩, each the coefficients of
    // x (cubic), y (cubic) and 1 (quartic) in z. Right-hand columns: xz² xz x yz² yz y z³ z² z 1.
    let row = |e: &[f64; 10], f: &[f64; 10]| -> ([f64; 4], [f64; 4], [f64; 5]) {
        (
            [e[2], e[1] - f[2], e[0] - f[1], -f[0]],
            [e[5], e[4] - f[5], e[3] - f[4], -f[3]],
            [e[9], e[8] - f[9], e[7] - f[8], e[6] - f[7], -f[6]],
        )
    };
    let (kx, ky, k1) = row(&g[0], &g[1]);
    let (lx, ly, l1) = row(&g[2], &g[3]);
    let (mx, my, m1) = row(&g[4], &g[5]);
    // det B(z), degree 10.
    let c0: [f64; 8] = psub(&pmul(&ly, &m1), &pmul(&l1, &my));
    let c1: [f64; 8] = psub(&pmul(&lx, &m1), &pmul(&l1, &mx));
    let c2: [f64; 7] = psub(&pmul(&lx, &my), &pmul(&ly, &mx));
    let t0: [f64; 11] = pmul(&kx, &c0);
    let t1: [f64; 11] = pmul(&ky, &c1);
    let t2: [f64; 11] = pmul(&k1, &c2);
    let mut poly = [0.0f64; 11];
    for i in 0..11 {
        poly[i] = t0[i] - t1[i] + t2[i];
    }
    let mut roots = [0.0f64; MAX_DEG];
    let (mut n, reliable) = real_roots(&poly, &mut roots);
    if !reliable {
        n = companion_roots(&poly, &mut roots);
    }
    for &z in &roots[..n] {
        let rk = Vector3::new(horner(&kx, z), horner(&ky, z), horner(&k1, z));
        let rl = Vector3::new(horner(&lx, z), horner(&ly, z), horner(&l1, z));
        let rm = Vector3::new(horner(&mx, z), horner(&my, z), horner(&m1, z));
        let mut v = rk.cross(&rl);
        for c in [rl.cross(&rm), rk.cross(&rm)] {
            if c.norm_squared() > v.norm_squared() {
                v = c;
            }
        }
        if !(v.z.abs() > 1e-14 * v.norm()) {
            continue;
        }
        let combine = |s: &Vector3<f64>| -> Matrix3<f64> {
            let mut e = Matrix3::zeros();
            for r in 0..3 {
                for c in 0..3 {
                    let i = 3 * r + c;
                    e[(r, c)] =
                        s.x * basis[0][i] + s.y * basis[1][i] + s.z * basis[2][i] + basis[3][i];
                }
            }
            e
        };
        let sol = Vector3::new(v.x / v.z, v.y / v.z, z);
        let mut e = combine(&sol);
        if !reliable || essential_residual(&e) > 1e-13 {
            // The degree-10 polynomial lost accuracy (clustered roots): polish on the cubics.
            e = combine(&polish_solution(
                &constraints,
                sol,
                if reliable { 6 } else { 30 },
            ));
            // Candidates from the companion matrix may be spurious (near-real complex roots,
            // roots at infinity): keep only actual solutions.
            if !reliable && !(essential_residual(&e) < 1e-9) {
                continue;
            }
        }
        let norm = e.norm();
        if norm > 0.0 && norm.is_finite() {
            out.push(e / norm);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Refinement.
// ---------------------------------------------------------------------------------------------

/// An orthonormal basis of the plane orthogonal to the unit vector `t`.
fn tangent_basis(t: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let axis = if t.x.abs() <= t.y.abs() && t.x.abs() <= t.z.abs() {
        Vector3::x()
    } else if t.y.abs() <= t.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let b1 = t.cross(&axis).normalize();
    let b2 = t.cross(&b1);
    (b1, b2)
}

/// The correspondence at position `k` of `indices` with its weight, if valid (in bounds, finite,
/// positive finite weight).
#[inline]
fn weighted_pair<'d>(
    a: &'d [Vector3<f64>],
    b: &'d [Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
    k: usize,
) -> Option<(&'d Vector3<f64>, &'d Vector3<f64>, f64)> {
    let i = *indices.get(k)?;
    let w = match weights {
        Some(ws) => *ws.get(k)?,
        None => 1.0,
    };
    if !(w > 0.0 && w.is_finite()) {
        return None;
    }
    let (ai, bi) = (a.get(i)?, b.get(i)?);
    if !(ai.iter().chain(bi.iter()).all(|v| v.is_finite())) {
        return None;
    }
    Some((ai, bi, w))
}

/// Sampson terms of one correspondence: `(C, D)` with `r² = C²/D`.
#[inline(always)]
fn sampson_terms(
    e: &Matrix3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, f64, f64) {
    let u = e * a;
    let v = e.tr_mul(b);
    let c = b.dot(&u);
    let d = u.norm_squared() + v.norm_squared() - 2.0 * c * c;
    (u, v, c, d)
}

/// Smallest Sampson denominator still used (points at an epipole carry no information).
const MIN_DEN: f64 = 1e-24;

/// Steps (radians) below which the refinement has converged: far below any pose accuracy that
/// noisy correspondences allow.
const CONVERGED_STEP: f64 = 1e-10;

/// Weighted sum of squared Sampson errors of `pose`.
fn pose_cost(
    e: &Matrix3<f64>,
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
) -> f64 {
    let mut cost = 0.0;
    for k in 0..indices.len() {
        let Some((ai, bi, w)) = weighted_pair(a, b, indices, weights, k) else {
            continue;
        };
        let (_, _, c, d) = sampson_terms(e, ai, bi);
        if d > MIN_DEN {
            cost += w * c * c / d;
        }
    }
    cost
}

/// Levenberg–Marquardt refinement of a relative pose on the weighted sum of squared Sampson errors
/// on the sphere, `Σ w_k (bᵀEa)² / (‖(I−bbᵀ)Ea‖² + ‖(I−aaᵀ)Eᵀb‖²)` over `indices` (the formula of
/// [`sampson_bearing_sq`]).
///
/// Parametrization on the manifold: `R ← R·exp([ω]×)` and `t ← normalize(t + δ₁b₁ + δ₂b₂)` with
/// `b₁, b₂` an orthonormal basis of `t`'s tangent plane (5 parameters). Analytic Jacobians;
/// damping `λ·diag(JᵀJ)`; a step is accepted only when it lowers the cost.
///
/// Arguments: `pose` — the starting pose; `a`, `b` — unit bearings of all correspondences;
/// `indices` — the correspondences to use; `weights` — one weight per entry of `indices` (`None`
/// for all 1; negative or non-finite weights and invalid entries are skipped; a weight slice of
/// another length leaves the pose unchanged); `iterations` — the most linear solves.
///
/// Returns the refined pose, or `pose` itself when no step lowered the cost. Never returns
/// non-finite values for a finite `pose`. Cost: O(|indices|) per iteration, allocation-free.
///
/// ```
/// use nalgebra::{Rotation3, Unit, Vector3};
/// use topomap_traits::RelativePose;
/// use topomap_geometry::five_point::refine_pose;
/// let truth = RelativePose {
///     rotation: Rotation3::from_euler_angles(0.1, 0.2, -0.1),
///     translation: Unit::new_normalize(Vector3::new(1.0, 0.2, 0.1)),
/// };
/// let pts: Vec<Vector3<f64>> = (0..50)
///     .map(|i| Vector3::new((i % 7) as f64 - 3.0, (i % 5) as f64 - 2.0, 6.0 + (i % 3) as f64))
///     .collect();
/// let a: Vec<_> = pts.iter().map(|x| x.normalize()).collect();
/// let b: Vec<_> = pts.iter().map(|x| (truth.rotation * x + truth.translation.into_inner()).normalize()).collect();
/// let start = RelativePose {
///     rotation: truth.rotation * Rotation3::from_euler_angles(0.01, -0.01, 0.0),
///     translation: Unit::new_normalize(truth.translation.into_inner() + Vector3::new(0.0, 0.05, 0.0)),
/// };
/// let idx: Vec<usize> = (0..50).collect();
/// let refined = refine_pose(&start, &a, &b, &idx, None, 20);
/// assert!(refined.rotation_error(&truth) < 1e-8 && refined.translation_error(&truth) < 1e-8);
/// ```
pub fn refine_pose(
    pose: &RelativePose,
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
    iterations: usize,
) -> RelativePose {
    if weights.is_some_and(|w| w.len() != indices.len()) {
        return *pose;
    }
    let finite_pose = pose.rotation.matrix().iter().all(|v| v.is_finite())
        && pose.translation.iter().all(|v| v.is_finite());
    if !finite_pose {
        return *pose;
    }
    let mut current = *pose;
    let mut e = essential_from_pose(&current);
    let mut cost = pose_cost(&e, a, b, indices, weights);
    if !cost.is_finite() {
        return *pose;
    }
    let mut lambda = 1e-4;
    let mut need_jacobian = true;
    let mut h = Matrix5::zeros();
    let mut g = Vector5::zeros();
    let mut basis = tangent_basis(&current.translation);
    for _ in 0..iterations {
        if cost <= 0.0 {
            break;
        }
        if need_jacobian {
            basis = tangent_basis(&current.translation);
            // dE/dω_k = E [e_k]×, dE/dδ_j = [b_j]× R.
            let r = current.rotation.matrix();
            let de = [
                e * skew(&Vector3::x()),
                e * skew(&Vector3::y()),
                e * skew(&Vector3::z()),
                skew(&basis.0) * r,
                skew(&basis.1) * r,
            ];
            h = Matrix5::zeros();
            g = Vector5::zeros();
            for k in 0..indices.len() {
                let Some((ai, bi, w)) = weighted_pair(a, b, indices, weights, k) else {
                    continue;
                };
                let (u, v, c, d) = sampson_terms(&e, ai, bi);
                if !(d > MIN_DEN) {
                    continue;
                }
                let s = 1.0 / d.sqrt();
                let res = c * s;
                // dr/dE = p aᵀ − β b vᵀ with β = C s³, p = (s + 2C²s³) b − β u.
                let beta = c * s * s * s;
                let p = bi * (s + 2.0 * c * beta) - u * beta;
                let grad = p * ai.transpose() - (bi * beta) * v.transpose();
                let mut j = Vector5::zeros();
                for (jm, dm) in j.iter_mut().zip(&de) {
                    *jm = grad.dot(dm);
                }
                h.syger(w, &j, &j, 1.0);
                g.axpy(w * res, &j, 1.0);
            }
            need_jacobian = false;
        }
        let mut damped = h;
        let max_diag = (0..5).fold(0.0f64, |m, i| m.max(h[(i, i)]));
        if !(max_diag > 0.0) || !max_diag.is_finite() {
            break;
        }
        for i in 0..5 {
            damped[(i, i)] += lambda * h[(i, i)].max(1e-9 * max_diag);
        }
        let Some(chol) = damped.cholesky() else {
            lambda *= 10.0;
            continue;
        };
        let step = -chol.solve(&g);
        if !step.iter().all(|v| v.is_finite()) {
            break;
        }
        let omega = Vector3::new(step[0], step[1], step[2]);
        let rotation = current.rotation * nalgebra::Rotation3::new(omega);
        let moved = current.translation.into_inner() + basis.0 * step[3] + basis.1 * step[4];
        let candidate = RelativePose {
            rotation,
            translation: Unit::new_normalize(moved),
        };
        let ok = candidate.rotation.matrix().iter().all(|v| v.is_finite())
            && candidate.translation.iter().all(|v| v.is_finite());
        let e_new = essential_from_pose(&candidate);
        let new_cost = if ok {
            pose_cost(&e_new, a, b, indices, weights)
        } else {
            f64::INFINITY
        };
        if new_cost < cost {
            let rel = (cost - new_cost) / cost;
            current = candidate;
            e = e_new;
            cost = new_cost;
            lambda = (lambda * 0.1).max(1e-12);
            need_jacobian = true;
            if rel < 1e-12 || step.norm() < CONVERGED_STEP {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 || step.norm() < CONVERGED_STEP {
                break;
            }
        }
    }
    current
}

// ---------------------------------------------------------------------------------------------
// The kernel.
// ---------------------------------------------------------------------------------------------

/// The calibrated five-point kernel on bearings ([`MinimalSolver`]): essential matrices from five
/// correspondences ([`five_point`]), Sampson residuals on the sphere, cheirality checks, and a
/// non-minimal refit by [`refine_pose`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FivePoint;

/// Levenberg–Marquardt iterations of [`FivePoint`]'s refit.
const REFIT_ITERATIONS: usize = 30;

/// Weighted linear (8-point) estimate of `E` on bearings: the eigenvector of the smallest
/// eigenvalue of `Σ w (b⊗a)(b⊗a)ᵀ`. `None` with fewer than 8 usable correspondences.
fn linear_essential(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    indices: &[usize],
    weights: Option<&[f64]>,
) -> Option<Matrix3<f64>> {
    let mut m = SMatrix::<f64, 9, 9>::zeros();
    let mut used = 0;
    for k in 0..indices.len() {
        let Some((ai, bi, w)) = weighted_pair(a, b, indices, weights, k) else {
            continue;
        };
        let mut q = SMatrix::<f64, 9, 1>::zeros();
        for r in 0..3 {
            for c in 0..3 {
                q[3 * r + c] = bi[r] * ai[c];
            }
        }
        m.syger(w, &q, &q, 1.0);
        used += 1;
    }
    if used < 8 || !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let eig = SymmetricEigen::try_new(m, f64::EPSILON, 1000)?;
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let v = eig.eigenvectors.column(imin);
    let e = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
    e.iter().all(|x| x.is_finite()).then_some(e)
}

impl FivePoint {
    /// Refines the essential matrix `model` on `indices` (weights as in [`refine_pose`]): the pose
    /// chosen by cheirality on `indices`, [`refine_pose`], and back to a unit-Frobenius `E`. `None`
    /// when bearings are missing or no decomposition has a point in front.
    pub fn refine_essential(
        &self,
        model: &Matrix3<f64>,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
    ) -> Option<Matrix3<f64>> {
        let (a, b) = data.bearings()?;
        let (pose, _) = pose_from_essential(model, a, b, indices)?;
        let refined = refine_pose(&pose, a, b, indices, weights, REFIT_ITERATIONS);
        let e = essential_from_pose(&refined);
        let norm = e.norm();
        (norm > 0.0 && e.iter().all(|v| v.is_finite())).then(|| e / norm)
    }
}

impl MinimalSolver for FivePoint {
    type Model = Matrix3<f64>;
    const SAMPLE_SIZE: usize = 5;
    const MAX_MODELS: usize = 10;

    fn space(&self) -> Space {
        Space::Bearings
    }

    fn solve(&self, data: &Correspondences, sample: &[usize], out: &mut Vec<Matrix3<f64>>) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        if sample.len() != 5 {
            return;
        }
        let mut sa = [Vector3::zeros(); 5];
        let mut sb = [Vector3::zeros(); 5];
        for (k, &i) in sample.iter().enumerate() {
            match (a.get(i), b.get(i)) {
                (Some(ai), Some(bi)) => {
                    sa[k] = *ai;
                    sb[k] = *bi;
                }
                _ => return,
            }
        }
        five_point(&sa, &sb, out);
    }

    /// Starts from the weighted linear 8-point estimate on the bearings (or, with 5–7 points, the
    /// five-point solution of lowest cost), takes its pose by cheirality and refines it with
    /// [`refine_pose`]; appends one unit-Frobenius essential matrix.
    fn residual(&self, model: &Matrix3<f64>, data: &Correspondences, i: usize) -> f64 {
        match data.bearing_pair(i) {
            Some((va, vb)) => sampson_bearing_sq(model, va, vb),
            None => f64::INFINITY,
        }
    }

    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        start: &Self::Model,
        out: &mut Vec<Matrix3<f64>>,
    ) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        if weights.is_some_and(|w| w.len() != indices.len()) {
            return;
        }
        // Refine the current model first: it is what selected `indices`, and unlike a linear
        // estimate it stays accurate on (near-)planar scenes, where the linear 8-point system is
        // rank deficient.
        if let Some(e) = self.refine_essential(start, data, indices, weights) {
            out.push(e);
            return;
        }
        let start = linear_essential(a, b, indices, weights).or_else(|| {
            // Fewer than eight points: the five-point solution of lowest cost on the first five.
            let valid: Vec<usize> = (0..indices.len())
                .filter(|&k| weighted_pair(a, b, indices, weights, k).is_some())
                .map(|k| indices[k])
                .collect();
            if valid.len() < 5 {
                return None;
            }
            let mut sols = Vec::new();
            self.solve(data, &valid[..5], &mut sols);
            sols.into_iter()
                .map(|e| (pose_cost(&e, a, b, indices, weights), e))
                .filter(|(c, _)| c.is_finite())
                .min_by(|x, y| x.0.total_cmp(&y.0))
                .map(|(_, e)| e)
        });
        if let Some(e) = start.and_then(|e| self.refine_essential(&e, data, indices, weights)) {
            out.push(e);
        }
    }

    fn model_ok(&self, model: &Matrix3<f64>, data: &Correspondences, sample: &[usize]) -> bool {
        let Some((a, b)) = data.bearings() else {
            return false;
        };
        matches!(pose_from_essential(model, a, b, sample), Some((_, n)) if n == sample.len())
    }

    fn to_two_view(
        &self,
        model: &Matrix3<f64>,
        data: &Correspondences,
        inliers: &[usize],
    ) -> TwoViewModel {
        let norm = model.norm();
        let matrix = if norm > 0.0 && norm.is_finite() {
            model / norm
        } else {
            *model
        };
        let pose = data
            .bearings()
            .and_then(|(a, b)| pose_from_essential(&matrix, a, b, inliers))
            .map(|(p, _)| p);
        TwoViewModel {
            kind: ModelKind::Essential,
            matrix,
            pose,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
        // Box–Muller.
        let u1: f64 = rng.random_range(f64::EPSILON..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }

    fn random_pose(rng: &mut ChaCha8Rng, max_angle: f64) -> RelativePose {
        RelativePose {
            rotation: Rotation3::new(random_unit(rng) * rng.random_range(0.0..max_angle)),
            translation: Unit::new_normalize(random_unit(rng)),
        }
    }

    /// A planted scene: `n` points in front of both cameras. Pinhole-like (points in A's 640×480,
    /// f = 500 field of view, depths 2–10, positive depth in B) or panoramic (all around A).
    struct Scene {
        pose: RelativePose,
        a: Vec<Vector3<f64>>,
        b: Vec<Vector3<f64>>,
    }

    fn scene(rng: &mut ChaCha8Rng, n: usize, panoramic: bool) -> Scene {
        let pose = random_pose(rng, if panoramic { 3.0 } else { 0.5 });
        let mut a = Vec::with_capacity(n);
        let mut b = Vec::with_capacity(n);
        while a.len() < n {
            let x = if panoramic {
                random_unit(rng) * rng.random_range(1.0..10.0)
            } else {
                let z = rng.random_range(2.0..10.0);
                Vector3::new(
                    rng.random_range(-0.64..0.64) * z,
                    rng.random_range(-0.48..0.48) * z,
                    z,
                )
            };
            let xb = pose.rotation * x + pose.translation.into_inner();
            if xb.norm() < 0.5 || (!panoramic && xb.z < 0.5) {
                continue;
            }
            a.push(x.normalize());
            b.push(xb.normalize());
        }
        Scene { pose, a, b }
    }

    fn perturb(rng: &mut ChaCha8Rng, v: &Vector3<f64>, sigma: f64) -> Vector3<f64> {
        let (e1, e2) = tangent_basis(v);
        (v + e1 * (sigma * gaussian(rng)) + e2 * (sigma * gaussian(rng))).normalize()
    }

    fn first5(v: &[Vector3<f64>]) -> [Vector3<f64>; 5] {
        [v[0], v[1], v[2], v[3], v[4]]
    }

    fn max_epipolar(e: &Matrix3<f64>, a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(ai, bi)| (bi.transpose() * e * ai)[0].abs())
            .fold(0.0, f64::max)
    }

    fn distance_to_truth(e: &Matrix3<f64>, pose: &RelativePose) -> f64 {
        let t = essential_from_pose(pose);
        let t = t / t.norm();
        (e - t).norm().min((e + t).norm())
    }

    #[test]
    fn recovers_planted_essential_noise_free() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut missed = 0;
        let trials = 2000;
        let mut worst = 0.0f64;
        for trial in 0..trials {
            let s = scene(&mut rng, 5, trial % 2 == 1);
            let (a, b) = (first5(&s.a), first5(&s.b));
            let mut out = Vec::new();
            five_point(&a, &b, &mut out);
            assert!(out.len() <= 10);
            for e in &out {
                assert!((e.norm() - 1.0).abs() < 1e-12);
                assert!(max_epipolar(e, &a, &b) < 1e-9);
            }
            let best = out
                .iter()
                .map(|e| distance_to_truth(e, &s.pose))
                .fold(f64::INFINITY, f64::min);
            if best > 1e-8 {
                missed += 1;
            } else {
                worst = worst.max(best);
            }
        }
        println!("missed {missed} of {trials}, worst recovered distance {worst:e}");
        assert!(
            missed == 0,
            "missed the planted E in {missed} of {trials} scenes"
        );
    }

    #[test]
    fn solutions_are_essential_matrices() {
        // Every returned E has two equal singular values and a zero one.
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for trial in 0..300 {
            let s = scene(&mut rng, 5, trial % 2 == 0);
            let mut out = Vec::new();
            five_point(&first5(&s.a), &first5(&s.b), &mut out);
            for e in &out {
                let sv = e.singular_values();
                let mut sv: Vec<f64> = sv.iter().copied().collect();
                sv.sort_by(|x, y| y.total_cmp(x));
                assert!((sv[0] - sv[1]).abs() < 1e-6 && sv[2] < 1e-6, "{sv:?}");
            }
        }
    }

    #[test]
    fn never_more_than_ten_solutions() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut out = Vec::new();
        for _ in 0..2000 {
            // Random unrelated bearings (no planted model).
            let a = [0; 5].map(|_| random_unit(&mut rng));
            let b = [0; 5].map(|_| random_unit(&mut rng));
            out.clear();
            five_point(&a, &b, &mut out);
            assert!(out.len() <= 10);
            assert!(out.iter().all(|e| e.iter().all(|v| v.is_finite())));
        }
    }

    #[test]
    fn degenerate_samples_do_not_panic() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut out = Vec::new();
        // Five identical correspondences.
        let a = [Vector3::z(); 5];
        let b = [Vector3::new(0.1, 0.0, 1.0).normalize(); 5];
        five_point(&a, &b, &mut out);
        assert!(out.len() <= 10 && out.iter().all(|e| e.iter().all(|v| v.is_finite())));
        // All points on one plane through both centres: one epipolar plane for all.
        for _ in 0..100 {
            let pose = random_pose(&mut rng, 0.5);
            let c = pose.direction_to_other();
            let n = c.cross(&random_unit(&mut rng)).normalize();
            let pts = [0; 5].map(|_| {
                let v = random_unit(&mut rng);
                (v - n * n.dot(&v)) * rng.random_range(1.0..5.0)
            });
            let a = pts.map(|x| x.normalize());
            let b = pts.map(|x| (pose.rotation * x + pose.translation.into_inner()).normalize());
            out.clear();
            five_point(&a, &b, &mut out);
            assert!(out.len() <= 10 && out.iter().all(|e| e.iter().all(|v| v.is_finite())));
        }
        // Zero bearings.
        out.clear();
        five_point(&[Vector3::zeros(); 5], &[Vector3::zeros(); 5], &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn non_finite_input_appends_nothing() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let s = scene(&mut rng, 5, false);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for k in 0..5 {
                let (mut a, mut b) = (first5(&s.a), first5(&s.b));
                a[k].x = bad;
                let mut out = Vec::new();
                five_point(&a, &b, &mut out);
                assert!(out.is_empty());
                a = first5(&s.a);
                b[k].z = bad;
                five_point(&a, &b, &mut out);
                assert!(out.is_empty());
            }
        }
    }

    #[test]
    fn real_roots_of_known_polynomial() {
        // (z − 1)(z + 2)(z − 0.5)(z² + 1) · 3: real roots −2, 0.5, 1.
        let roots_in = [1.0, -2.0, 0.5];
        let mut c = [0.0f64; 11];
        c[0] = 3.0;
        for r in roots_in {
            let mut n = [0.0f64; 11];
            for i in 0..10 {
                n[i + 1] += c[i];
                n[i] -= r * c[i];
            }
            c = n;
        }
        let mut n = [0.0f64; 11];
        for i in 0..9 {
            n[i + 2] += c[i];
            n[i] += c[i];
        }
        let mut roots = [0.0; 10];
        let (k, _) = real_roots(&n, &mut roots);
        let mut got: Vec<f64> = roots[..k].to_vec();
        got.sort_by(f64::total_cmp);
        assert_eq!(got.len(), 3, "{got:?}");
        for (g, w) in got.iter().zip([-2.0, 0.5, 1.0]) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
        assert_eq!(real_roots(&[0.0; 11], &mut roots).0, 0);
        assert_eq!(real_roots(&[f64::NAN; 11], &mut roots).0, 0);
    }

    /// A noisy planted scene (0.001 rad ≈ 0.5 px at f = 500 on every bearing).
    fn noisy_scene(
        seed: u64,
        n: usize,
        panoramic: bool,
    ) -> (Scene, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let s = scene(&mut rng, n, panoramic);
        let a: Vec<_> = s.a.iter().map(|v| perturb(&mut rng, v, 0.001)).collect();
        let b: Vec<_> = s.b.iter().map(|v| perturb(&mut rng, v, 0.001)).collect();
        (s, a, b)
    }

    fn median(v: &mut [f64]) -> f64 {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    #[test]
    fn refine_reduces_error_of_perturbed_pose_under_noise() {
        // (scene, median rotation °, median translation °, max rotation °, max translation °)
        for (panoramic, med_r, med_t, max_r, max_t) in [
            (false, 0.045, 0.10, 0.25, 0.5),
            (true, 0.02, 0.035, 0.06, 0.12),
        ] {
            let (mut rot, mut tra) = (Vec::new(), Vec::new());
            for seed in 0..100 {
                let (s, a, b) = noisy_scene(seed, 500, panoramic);
                let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
                // Start ≈1.7° (rotation) and ≈5.7° (translation) away.
                let start = RelativePose {
                    rotation: s.pose.rotation * Rotation3::new(random_unit(&mut rng) * 0.03),
                    translation: Unit::new_normalize(
                        s.pose.translation.into_inner() + random_unit(&mut rng) * 0.1,
                    ),
                };
                let idx: Vec<usize> = (0..500).collect();
                let refined = refine_pose(&start, &a, &b, &idx, None, 30);
                // Same minimum as when starting from the truth, and at least as good a fit.
                let reference = refine_pose(&s.pose, &a, &b, &idx, None, 30);
                assert!(refined.rotation_error(&reference) < 1e-7, "seed {seed}");
                assert!(refined.translation_error(&reference) < 1e-7, "seed {seed}");
                let cost =
                    |p: &RelativePose| pose_cost(&essential_from_pose(p), &a, &b, &idx, None);
                assert!(
                    cost(&refined) <= cost(&s.pose) * (1.0 + 1e-9),
                    "seed {seed}"
                );
                let (r, t) = (
                    refined.rotation_error(&s.pose).to_degrees(),
                    refined.translation_error(&s.pose).to_degrees(),
                );
                assert!(
                    r < start.rotation_error(&s.pose).to_degrees(),
                    "seed {seed}"
                );
                assert!(
                    t < start.translation_error(&s.pose).to_degrees(),
                    "seed {seed}"
                );
                assert!(
                    r < max_r && t < max_t,
                    "seed {seed} panoramic {panoramic}: {r}° {t}°"
                );
                rot.push(r);
                tra.push(t);
            }
            let (mr, mt) = (median(&mut rot), median(&mut tra));
            println!(
                "panoramic {panoramic}: median rotation error {mr:.4}° (max {:.4}°), translation \
                 {mt:.4}° (max {:.4}°)",
                rot[99], tra[99]
            );
            assert!(mr < med_r && mt < med_t, "medians {mr}° {mt}°");
        }
    }

    #[test]
    fn refine_ignores_zero_weight_outliers() {
        let (s, mut a, b) = noisy_scene(21, 300, false);
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        // Replace 100 correspondences by random bearings and give them weight 0.
        let mut weights = vec![1.0; 300];
        for k in 0..100 {
            a[3 * k] = random_unit(&mut rng);
            weights[3 * k] = 0.0;
        }
        let idx: Vec<usize> = (0..300).collect();
        let inliers: Vec<usize> = (0..300).filter(|k| k % 3 != 0).collect();
        let start = RelativePose {
            rotation: s.pose.rotation * Rotation3::new(Vector3::new(0.01, -0.02, 0.01)),
            translation: s.pose.translation,
        };
        let weighted = refine_pose(&start, &a, &b, &idx, Some(&weights), 30);
        let subset = refine_pose(&start, &a, &b, &inliers, None, 30);
        assert!(weighted.rotation_error(&subset) < 1e-9);
        assert!(weighted.translation_error(&subset) < 1e-9);
        assert!(weighted.rotation_error(&s.pose).to_degrees() < 0.2);
    }

    #[test]
    fn refine_leaves_pose_unchanged_on_bad_input() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let s = scene(&mut rng, 20, false);
        let idx: Vec<usize> = (0..20).collect();
        // Mismatched weights, empty indices, out-of-bounds indices, zero iterations.
        assert_eq!(
            refine_pose(&s.pose, &s.a, &s.b, &idx, Some(&[1.0; 3]), 10),
            s.pose
        );
        assert_eq!(refine_pose(&s.pose, &s.a, &s.b, &[], None, 10), s.pose);
        assert_eq!(
            refine_pose(&s.pose, &s.a, &s.b, &[100, 200], None, 10),
            s.pose
        );
        // Non-finite bearings and weights are skipped; never NaN.
        let mut a = s.a.clone();
        a[3] = Vector3::repeat(f64::NAN);
        let mut w = vec![1.0; 20];
        w[5] = f64::NAN;
        w[6] = f64::INFINITY;
        w[7] = -1.0;
        let start = RelativePose {
            rotation: s.pose.rotation * Rotation3::new(Vector3::new(0.01, 0.0, 0.0)),
            translation: s.pose.translation,
        };
        let r = refine_pose(&start, &a, &s.b, &idx, Some(&w), 20);
        assert!(r.rotation.matrix().iter().all(|v| v.is_finite()));
        assert!(r.rotation_error(&s.pose) < 1e-8);
        // A non-finite starting pose is returned as is, without panicking.
        let nan_pose = RelativePose {
            rotation: Rotation3::from_matrix_unchecked(Matrix3::repeat(f64::NAN)),
            translation: s.pose.translation,
        };
        let out = refine_pose(&nan_pose, &s.a, &s.b, &idx, None, 5);
        assert!(out.rotation.matrix().iter().all(|v| v.is_nan()));
        // All points identical: degenerate normal equations, finite result.
        let a = vec![Vector3::z(); 20];
        let b = vec![Vector3::z(); 20];
        let r = refine_pose(&s.pose, &a, &b, &idx, None, 10);
        assert!(r.rotation.matrix().iter().all(|v| v.is_finite()));
        assert!(r.translation.iter().all(|v| v.is_finite()));
    }

    fn correspondences(s: &Scene) -> Correspondences {
        Correspondences::from_bearings(s.a.clone(), s.b.clone(), 1.0 / 500.0).unwrap()
    }

    #[test]
    fn kernel_recovers_planted_model_and_checks_cheirality() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let solver = FivePoint;
        assert_eq!(solver.space(), Space::Bearings);
        for trial in 0..50 {
            let s = scene(&mut rng, 30, trial % 2 == 0);
            let data = correspondences(&s);
            let sample = [3, 7, 11, 19, 25];
            let mut models = Vec::new();
            solver.solve(&data, &sample, &mut models);
            assert!(models.len() <= FivePoint::MAX_MODELS);
            let mut res = vec![0.0; data.len()];
            let good: Vec<_> = models
                .iter()
                .filter(|m| {
                    solver.residuals(m, &data, &mut res);
                    res.iter().all(|&r| r < 1e-18)
                })
                .collect();
            assert!(!good.is_empty(), "trial {trial}");
            let m = good[0];
            assert!(solver.model_ok(m, &data, &sample));
            let all: Vec<usize> = (0..data.len()).collect();
            let tv = solver.to_two_view(m, &data, &all);
            assert_eq!(tv.kind, ModelKind::Essential);
            assert!((tv.matrix.norm() - 1.0).abs() < 1e-12);
            let pose = tv.pose.unwrap();
            assert!(pose.rotation_error(&s.pose) < 1e-6 && pose.translation_error(&s.pose) < 1e-6);
        }
    }

    #[test]
    fn kernel_rejects_models_failing_cheirality() {
        // Planted E with B's points mirrored behind: the sign-flipped pose has no decomposition with
        // all points in front... use antipodal bearings in B, which keep bᵀEa = 0.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let s = scene(&mut rng, 5, false);
        let mut b = s.b.clone();
        b[0] = -b[0];
        b[1] = -b[1];
        let data = Correspondences::from_bearings(s.a.clone(), b, 1e-3).unwrap();
        let e = essential_from_pose(&s.pose);
        assert!(!FivePoint.model_ok(&e, &data, &[0, 1, 2, 3, 4]));
    }

    #[test]
    fn kernel_without_bearings_appends_nothing() {
        let data = Correspondences::from_pixels(
            vec![nalgebra::Point2::new(1.0, 2.0); 6],
            vec![nalgebra::Point2::new(1.0, 2.0); 6],
        )
        .unwrap();
        let mut out = Vec::new();
        FivePoint.solve(&data, &[0, 1, 2, 3, 4], &mut out);
        FivePoint.refit(
            &data,
            &[0, 1, 2, 3, 4, 5],
            None,
            &Matrix3::zeros(),
            &mut out,
        );
        assert!(out.is_empty());
        let mut res = vec![0.0; 6];
        FivePoint.residuals(&Matrix3::identity(), &data, &mut res);
        assert!(res.iter().all(|r| r.is_infinite()));
        assert!(!FivePoint.model_ok(&Matrix3::identity(), &data, &[0, 1, 2, 3, 4]));
        // Out-of-bounds and short samples.
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let data = correspondences(&scene(&mut rng, 10, false));
        FivePoint.solve(&data, &[0, 1, 2, 3, 40], &mut out);
        FivePoint.solve(&data, &[0, 1, 2], &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn kernel_refit_is_accurate_under_noise() {
        let solver = FivePoint;
        for seed in 0..20 {
            let (s, a, b) = noisy_scene(100 + seed, 500, seed % 2 == 1);
            let idx: Vec<usize> = (0..500).collect();
            let reference = refine_pose(&s.pose, &a, &b, &idx, None, 30);
            let data = Correspondences::from_bearings(a, b, 0.002).unwrap();
            let weights = vec![0.8; 500];
            for w in [None, Some(&weights[..])] {
                let mut out = Vec::new();
                solver.refit(&data, &idx, w, &Matrix3::zeros(), &mut out);
                assert_eq!(out.len(), 1);
                assert!((out[0].norm() - 1.0).abs() < 1e-12);
                let tv = solver.to_two_view(&out[0], &data, &idx);
                let pose = tv.pose.unwrap();
                // From the linear start, the same Sampson minimum as from the truth.
                assert!(pose.rotation_error(&reference) < 1e-6, "seed {seed}");
                assert!(pose.translation_error(&reference) < 1e-6, "seed {seed}");
                let (r, t) = (
                    pose.rotation_error(&s.pose).to_degrees(),
                    pose.translation_error(&s.pose).to_degrees(),
                );
                assert!(r < 0.25 && t < 0.5, "seed {seed}: {r}° {t}°");
            }
            // Mismatched weights: no model.
            let mut out = Vec::new();
            solver.refit(&data, &idx, Some(&[1.0; 4]), &Matrix3::zeros(), &mut out);
            assert!(out.is_empty());
        }
    }

    #[test]
    fn kernel_refit_with_few_points_uses_five_point_start() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let s = scene(&mut rng, 6, false);
        let data = correspondences(&s);
        let mut out = Vec::new();
        FivePoint.refit(
            &data,
            &[0, 1, 2, 3, 4, 5],
            None,
            &Matrix3::zeros(),
            &mut out,
        );
        assert_eq!(out.len(), 1);
        assert!(distance_to_truth(&out[0], &s.pose) < 1e-6);
    }
}
