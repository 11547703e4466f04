//! Calibrated relative pose from five bearing correspondences (Nistér's five-point method), its
//! non-linear refinement on the manifold of relative poses, and the [`FivePoint`] kernel.
//!
//! - [`five_point`]: Nistér (2004), "An efficient solution to the five-point relative pose problem",
//!   with Stewénius' Gauss–Jordan formulation: the 4-dimensional null space of the 5×9 epipolar
//!   constraint matrix, the ten cubic constraints `det E = 0`, `2EEᵀE − tr(EEᵀ)E = 0` as a 10×20
//!   matrix, elimination to a 10th-degree polynomial in one unknown, real roots by a Sturm sequence
//!   with bisection and safeguarded Newton polishing. It works on unit bearings in any direction
//!   (panoramic cameras), never dividing by `z`.
//! - [`refine_pose`]: Levenberg–Marquardt on the weighted sum of squared Sampson errors on the
//!   sphere ([`sampson_bearing_sq`]), with `R ← R·exp([ω]×)` and `t` moving on the unit sphere.
//! - [`FivePoint`]: the [`MinimalSolver`] wrapping both (sample size 5, up to 10 models).

use nalgebra::{Matrix3, Matrix5, SMatrix, SymmetricEigen, Unit, Vector3, Vector5};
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
    polys: [[f64; MAX_DEG + 1]; MAX_DEG + 1],
    degs: [usize; MAX_DEG + 1],
    len: usize,
}

impl Sturm {
    /// Builds the chain of the monic polynomial `p` of degree `n` (1 ≤ n ≤ 10).
    fn new(p: &[f64; MAX_DEG + 1], n: usize) -> Sturm {
        let mut s = Sturm {
            polys: [[0.0; MAX_DEG + 1]; MAX_DEG + 1],
            degs: [0; MAX_DEG + 1],
            len: 2,
        };
        s.polys[0] = *p;
        s.degs[0] = n;
        // p′ / n is monic of degree n − 1.
        let inv_n = 1.0 / n as f64;
        for i in 1..=n {
            s.polys[1][i - 1] = p[i] * (i as f64) * inv_n;
        }
        s.degs[1] = n - 1;
        while s.len <= MAX_DEG && s.degs[s.len - 1] > 0 {
            let k = s.len - 1;
            let (da, db) = (s.degs[k - 1], s.degs[k]);
            let mut r = s.polys[k - 1];
            let b = s.polys[k];
            let lead = b[db];
            // Long division: eliminate the terms of degree ≥ db.
            for i in (db..=da).rev() {
                let q = r[i] / lead;
                for j in 0..=db {
                    r[i - db + j] -= q * b[j];
                }
                r[i] = 0.0;
            }
            let scale_a = s.polys[k - 1][..=da]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            let rmax = r[..db].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            // A (numerically) zero remainder: p_k is the gcd, the chain ends here.
            if !(rmax > 1e-14 * scale_a) || !rmax.is_finite() {
                break;
            }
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

    /// Number of sign changes of the chain at `x` (zeros skipped).
    #[inline]
    fn sign_changes(&self, x: f64) -> i32 {
        let mut count = 0;
        let mut last = 0.0f64;
        for k in 0..self.len {
            let v = horner(&self.polys[k][..=self.degs[k]], x);
            if v != 0.0 {
                if last != 0.0 && (v < 0.0) != (last < 0.0) {
                    count += 1;
                }
                last = v;
            }
        }
        count
    }
}

/// The real roots of `c[0] + c[1] z + … + c[10] z¹⁰` into `roots`, returning how many.
///
/// Leading coefficients below 1e-14 of the largest are dropped (roots at infinity). Roots are
/// isolated by bisection on Sturm sign counts inside Fujiwara's bound, then polished by Newton's
/// method safeguarded by bisection. Allocation-free; never panics.
fn real_roots(c: &[f64; MAX_DEG + 1], roots: &mut [f64; MAX_DEG]) -> usize {
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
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
    let mut p = [0.0; MAX_DEG + 1];
    let inv = 1.0 / c[n];
    for i in 0..n {
        p[i] = c[i] * inv;
    }
    p[n] = 1.0;
    // Fujiwara's bound on the moduli of the roots (and Cauchy's, whichever is smaller).
    let mut fuji = 0.0f64;
    let mut cauchy = 0.0f64;
    for k in 1..=n {
        let a = p[n - k].abs();
        cauchy = cauchy.max(a);
        let a = if k == n { 0.5 * a } else { a };
        if a > 0.0 {
            fuji = fuji.max(a.powf(1.0 / k as f64));
        }
    }
    let bound = (2.0 * fuji).min(1.0 + cauchy) * 1.000_001 + 1e-12;
    if !bound.is_finite() {
        return 0;
    }
    let sturm = Sturm::new(&p, n);
    let poly = &p[..=n];

    let mut found = 0;
    // Depth-first bisection over (a, b] intervals with their sign counts.
    let mut stack = [(0.0f64, 0.0f64, 0i32, 0i32); 128];
    let mut top = 0;
    stack[0] = (-bound, bound, sturm.sign_changes(-bound), sturm.sign_changes(bound));
    top += 1;
    let mut budget = 4000;
    while top > 0 && budget > 0 && found < MAX_DEG {
        budget -= 1;
        top -= 1;
        let (a, b, va, vb) = stack[top];
        let count = va - vb;
        if count <= 0 {
            continue;
        }
        if count == 1 {
            roots[found] = polish(poly, a, b);
            found += 1;
            continue;
        }
        let mid = 0.5 * (a + b);
        if !(b - a > 1e-13 * a.abs().max(b.abs()).max(1.0)) {
            // A cluster of roots closer than the resolution: report it once.
            roots[found] = mid;
            found += 1;
            continue;
        }
        let vm = sturm.sign_changes(mid);
        if top + 2 > stack.len() {
            break;
        }
        stack[top] = (mid, b, vm, vb);
        stack[top + 1] = (a, mid, va, vm);
        top += 2;
    }
    found
}

/// The root of `p` in `(a, b]` where it is the only one: Newton's method safeguarded by bisection
/// (rtsafe). Falls back to Newton from the midpoint, clamped to the interval, when `p` does not
/// change sign (a root of even multiplicity).
fn polish(p: &[f64], a: f64, b: f64) -> f64 {
    let deriv = |x: f64| -> (f64, f64) {
        let mut f = 0.0;
        let mut df = 0.0;
        for &ci in p.iter().rev() {
            df = df * x + f;
            f = f * x + ci;
        }
        (f, df)
    };
    let (fa, _) = deriv(a);
    let (fb, _) = deriv(b);
    if fb == 0.0 {
        return b;
    }
    let (mut lo, mut hi) = (a, b);
    let bracketed = (fa < 0.0) != (fb < 0.0);
    let lo_negative = fa < 0.0;
    let mut x = 0.5 * (a + b);
    for _ in 0..100 {
        let (f, df) = deriv(x);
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
        let mut xn = x - f / df;
        if !(xn > lo && xn < hi) {
            if !bracketed {
                return x;
            }
            xn = 0.5 * (lo + hi);
        }
        let done = (xn - x).abs() <= 1e-15 * x.abs().max(1.0) || !(hi - lo > 0.0);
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
    let mut vs = [[0.0f64; 9]; 5];
    let mut betas = [0.0f64; 5];
    for k in 0..5 {
        let norm = m[k][k..].iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0) {
            continue; // identity reflector
        }
        let alpha = if m[k][k] > 0.0 { -norm } else { norm };
        let mut v = [0.0f64; 9];
        v[k..].copy_from_slice(&m[k][k..]);
        v[k] -= alpha;
        let vnorm2: f64 = v[k..].iter().map(|x| x * x).sum();
        if !(vnorm2 > 0.0) {
            continue;
        }
        let beta = 2.0 / vnorm2;
        for col in m.iter_mut().skip(k + 1) {
            let d: f64 = (k..9).map(|i| v[i] * col[i]).sum();
            let f = beta * d;
            for i in k..9 {
                col[i] -= f * v[i];
            }
        }
        vs[k] = v;
        betas[k] = beta;
    }
    let mut out = [[0.0f64; 9]; 4];
    for (j, y) in out.iter_mut().enumerate() {
        y[5 + j] = 1.0;
        for k in (0..5).rev() {
            if betas[k] == 0.0 {
                continue;
            }
            let d: f64 = (k..9).map(|i| vs[k][i] * y[i]).sum();
            let f = betas[k] * d;
            for i in k..9 {
                y[i] -= f * vs[k][i];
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
            for k in 0..3 {
                let p = mul11(&e[i][k], &e[j][k]);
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
fn eliminate(mut m: [[f64; 20]; 10]) -> Option<[[f64; 10]; 6]> {
    let scale = m
        .iter()
        .flat_map(|r| r[..10].iter())
        .fold(0.0f64, |s, v| s.max(v.abs()));
    if !(scale > 0.0) || !scale.is_finite() {
        return None;
    }
    let tiny = 1e-13 * scale;
    // Forward elimination to upper-triangular form.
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
        m.swap(c, piv);
        let pivot_row = m[c];
        let inv = 1.0 / pivot_row[c];
        for row in m.iter_mut().skip(c + 1) {
            let f = row[c] * inv;
            if f != 0.0 {
                for k in c + 1..20 {
                    row[k] -= f * pivot_row[k];
                }
                row[c] = 0.0;
            }
        }
    }
    // Back substitution, only for rows 4..10 (they depend only on each other).
    let mut out = [[0.0f64; 10]; 6];
    for r in (4..10).rev() {
        let mut row = [0.0f64; 10];
        let inv = 1.0 / m[r][r];
        for k in 0..10 {
            let mut v = m[r][10 + k];
            for s in r + 1..10 {
                v -= m[r][s] * out[s - 4][k];
            }
            row[k] = v * inv;
        }
        out[r - 4] = row;
    }
    Some(out)
}

/// Nistér's five-point solver: appends every real essential matrix `E` with `b_iᵀ E a_i = 0` for
/// the five correspondences, each scaled to unit Frobenius norm.
///
/// Method: Nistér (2004) in Stewénius' formulation. `E = xX + yY + zZ + W` over the null space of
/// the epipolar constraints (Householder QR); the ten cubic constraints (`det E = 0`,
/// `2EEᵀE − tr(EEᵀ)E = 0`) form a 10×20 matrix reduced by Gauss–Jordan elimination; three
/// differences of its rows give a 3×3 matrix `B(z)` polynomial in `z` with `B(z)·(x, y, 1)ᵀ = 0`,
/// whose determinant is a polynomial of degree 10. Its real roots come from Sturm sequences with
/// bisection and Newton polishing; `x`, `y` from the null vector of `B(z)`.
///
/// Arguments: `a`, `b` — unit bearings in cameras A and B (any direction; `z` may be negative).
/// Appends at most 10 matrices to `out` and nothing for non-finite or degenerate input (a sample
/// with a rank-deficient constraint matrix may still append finite matrices that satisfy the
/// epipolar constraints). Allocation-free apart from the pushes; a few microseconds per call.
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
    let Some(g) = eliminate(cubic_constraints(&basis)) else {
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
    let n = real_roots(&poly, &mut roots);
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
        let (x, y) = (v.x / v.z, v.y / v.z);
        let mut e = Matrix3::zeros();
        for r in 0..3 {
            for c in 0..3 {
                let i = 3 * r + c;
                e[(r, c)] = x * basis[0][i] + y * basis[1][i] + z * basis[2][i] + basis[3][i];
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
                let mut j = Vector5::zeros();
                for (jm, dm) in j.iter_mut().zip(&de) {
                    *jm = p.dot(&(dm * ai)) - beta * bi.dot(&(dm * v));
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
            if rel < 1e-15 || step.norm() < 1e-14 {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    // Re-orthonormalize the rotation against drift.
    RelativePose {
        rotation: nalgebra::Rotation3::from_matrix_eps(current.rotation.matrix(), 1e-15, 10, current.rotation),
        translation: current.translation,
    }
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

    fn residuals(&self, model: &Matrix3<f64>, data: &Correspondences, out: &mut [f64]) {
        let Some((a, b)) = data.bearings() else {
            out.fill(f64::INFINITY);
            return;
        };
        for (o, (ai, bi)) in out.iter_mut().zip(a.iter().zip(b)) {
            let r = sampson_bearing_sq(model, ai, bi);
            *o = if r.is_nan() { f64::INFINITY } else { r };
        }
    }

    /// Starts from the weighted linear 8-point estimate on the bearings (or, with 5–7 points, the
    /// five-point solution of lowest cost), takes its pose by cheirality and refines it with
    /// [`refine_pose`]; appends one unit-Frobenius essential matrix.
    fn refit(
        &self,
        data: &Correspondences,
        indices: &[usize],
        weights: Option<&[f64]>,
        out: &mut Vec<Matrix3<f64>>,
    ) {
        let Some((a, b)) = data.bearings() else {
            return;
        };
        if weights.is_some_and(|w| w.len() != indices.len()) {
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
