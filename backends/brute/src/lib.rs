//! Exact descriptor matching by brute force, and the exhaustive image index built on it.
//!
//! * [`BruteForce`] — an exact [`Matcher`]: the true two nearest train descriptors of every query
//!   descriptor under squared Euclidean distance, ties broken by the lower train index. Method: a
//!   blocked GEMM fused with top-2 selection, `d²(q, t) = |q|² + |t|² − 2 q·t`, computed tile by tile
//!   (a block of queries × a block of train descriptors, kept in cache) and folded into per-query
//!   top-2 lists at once, never materializing the `n × m` distance matrix. Query blocks run in
//!   parallel with rayon; the result does not depend on the thread count.
//!   - [`Sift`] (bytes) on CPUs with AVX-512 VNNI: an integer micro-kernel (`vpdpbusd`, 64
//!     byte-products per instruction) in exact `i32` arithmetic.
//!   - every other case (any [`Descriptor`], or SIFT without VNNI): `f32` tiles multiplied with
//!     `faer::linalg::matmul` (single-threaded inside a tile). For SIFT this is exact too: every
//!     product, norm and partial sum is an integer below 2^24.
//! * [`PreparedTrain`] — a train set converted once to the kernel's layout, for matching many query
//!   sets against it ([`BruteForce::knn2_prepared`]).
//! * [`ExhaustiveIndex`] — an [`ImageIndex`](topomap_traits::ImageIndex) that matches a query against every stored image; the
//!   oracle index for small maps.
//!
//! Exactness: for SIFT both kernels are bit-identical to the conformance suite's oracle
//! (`topomap_conformance::descriptors::knn2_oracle`: plain loops, `f64` sums; tested). For
//! non-integer float descriptors the candidates are ranked by the expanded formula in `f32`, so two
//! train descriptors whose distances differ by less than its rounding error (≈ 1e-7 · (|q|² + |t|²))
//! may swap places; the reported distances of the two winners are summed directly.
//!
//! Conventions: distances are squared Euclidean distances of the descriptor components converted to
//! `f32` (the [`Descriptor::distance_sq`] contract); indices are positions in the given slices.
//!
//! ```
//! use topomap_brute::BruteForce;
//! use topomap_traits::{Matcher, Sift};
//! let a = Sift([10; 128]);
//! let b = Sift([12; 128]);
//! let c = Sift([200; 128]);
//! let nn = BruteForce::new().knn2(&[a], &[c, b, a]).unwrap();
//! assert_eq!(nn[0].first, Some((2, 0.0)));
//! assert_eq!(nn[0].second, Some((1, 4.0 * 128.0)));
//! ```
#![deny(missing_docs)]

mod index;
mod simd;

pub use index::ExhaustiveIndex;

use std::any::TypeId;
use std::marker::PhantomData;

use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;
use topomap_traits::{Descriptor, Error, Matcher, Neighbors2, Result, Sift};

/// Block sizes and kernel choice of [`BruteForce`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BruteForceParams {
    /// Queries per block (one rayon task each). Default 128.
    pub query_block: usize,
    /// Train descriptors per tile of the `f32` path. Default 512.
    pub train_block: usize,
    /// Use the AVX-512 VNNI kernel for [`Sift`] when the CPU has it. Default `true`; `false` forces the
    /// `f32` (faer) path, which gives identical results for SIFT.
    pub simd: bool,
}

impl Default for BruteForceParams {
    fn default() -> Self {
        BruteForceParams {
            query_block: 128,
            train_block: 512,
            simd: true,
        }
    }
}

/// Exact brute-force matcher (blocked GEMM fused with top-2 selection); see the crate docs.
#[derive(Debug, Clone, Default)]
pub struct BruteForce {
    params: BruteForceParams,
}

/// A train set converted once to the layout of [`BruteForce`]'s kernel: packed bytes and integer
/// norms (SIFT on VNNI CPUs) or `f32` rows and their squared norms.
#[derive(Debug, Clone)]
pub struct PreparedTrain<D: Descriptor = Sift> {
    len: usize,
    repr: Repr,
    _marker: PhantomData<fn() -> D>,
}

#[derive(Debug, Clone)]
enum Repr {
    Bytes(simd::PackedU8),
    F32 { data: Vec<f32>, norms: Vec<f32> },
}

impl<D: Descriptor> PreparedTrain<D> {
    /// Number of train descriptors.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the train set is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether the integer (VNNI) kernel will be used.
    pub fn uses_integer_kernel(&self) -> bool {
        matches!(self.repr, Repr::Bytes(_))
    }
}

/// Whether `D` is [`Sift`] (the byte fast path applies).
fn is_sift<D: Descriptor>() -> bool {
    TypeId::of::<D>() == TypeId::of::<Sift>()
}

/// The components of `ds` as bytes, row by row (for `D = Sift`, where `u8 → f32 → u8` is exact).
fn to_bytes<D: Descriptor>(ds: &[D]) -> Vec<u8> {
    let mut out = Vec::with_capacity(ds.len() * D::DIM);
    for d in ds {
        if let Some(s) = (d as &dyn std::any::Any).downcast_ref::<Sift>() {
            out.extend_from_slice(&s.0);
            continue;
        }
        let c = d.components();
        out.extend((0..D::DIM).map(|k| c.get(k).map_or(0, |&v| Into::<f32>::into(v) as u8)));
    }
    out
}

/// Checks that every component is finite. Errors: [`ErrorKind::NonFinite`](topomap_traits::ErrorKind).
fn check_finite<D: Descriptor>(ds: &[D], what: &str) -> Result<()> {
    for (i, d) in ds.iter().enumerate() {
        if d.components()
            .iter()
            .any(|&v| !Into::<f32>::into(v).is_finite())
        {
            return Err(Error::non_finite(format!(
                "{what} descriptor {i} has a non-finite component"
            )));
        }
    }
    Ok(())
}

/// `f32` rows (length `DIM` each, zero-padded) and squared norms.
fn to_f32<D: Descriptor>(ds: &[D]) -> (Vec<f32>, Vec<f32>) {
    let dim = D::DIM;
    let mut data = Vec::with_capacity(ds.len() * dim);
    let mut norms = Vec::with_capacity(ds.len());
    for d in ds {
        let c = d.components();
        let start = data.len();
        data.extend((0..dim).map(|k| c.get(k).map_or(0.0, |&v| Into::<f32>::into(v))));
        norms.push(data[start..].iter().map(|v| v * v).sum());
    }
    (data, norms)
}

impl BruteForce {
    /// A matcher with default parameters.
    pub fn new() -> Self {
        Self::default()
    }

    /// A matcher with the given block sizes. Errors: a block size of 0 → `InvalidParameter`.
    pub fn with_params(params: BruteForceParams) -> Result<Self> {
        if params.query_block == 0 || params.train_block == 0 {
            return Err(Error::invalid(format!(
                "block sizes must be positive, got {params:?}"
            )));
        }
        Ok(BruteForce { params })
    }

    /// The parameters.
    pub fn params(&self) -> &BruteForceParams {
        &self.params
    }

    /// Converts a train set once for [`knn2_prepared`](Self::knn2_prepared).
    ///
    /// Errors: a non-finite component → `NonFinite`. Complexity `O(m · DIM)`.
    pub fn prepare<D: Descriptor>(&self, train: &[D]) -> Result<PreparedTrain<D>> {
        let repr = if is_sift::<D>() && self.params.simd && simd::vnni_available() {
            Repr::Bytes(simd::PackedU8::pack(train.len(), D::DIM, &to_bytes(train)))
        } else {
            if !is_sift::<D>() {
                check_finite(train, "train")?;
            }
            let (data, norms) = to_f32(train);
            Repr::F32 { data, norms }
        };
        Ok(PreparedTrain {
            len: train.len(),
            repr,
            _marker: PhantomData,
        })
    }

    /// The two nearest neighbours in `train` of every query (the [`Matcher::knn2`] contract).
    ///
    /// The kernel (integer or `f32`) was fixed by [`prepare`](Self::prepare); this matcher's
    /// `query_block` and `train_block` apply. Errors: a non-finite query component → `NonFinite`.
    /// Complexity `O(n · m · DIM)` time, `O(query_block · (DIM + train_block))` extra memory per
    /// thread.
    pub fn knn2_prepared<D: Descriptor>(
        &self,
        query: &[D],
        train: &PreparedTrain<D>,
    ) -> Result<Vec<Neighbors2>> {
        let none = Neighbors2 {
            first: None,
            second: None,
        };
        if query.is_empty() {
            return Ok(Vec::new());
        }
        if !is_sift::<D>() {
            check_finite(query, "query")?;
        }
        let mut out = vec![none; query.len()];
        if train.len == 0 {
            return Ok(out);
        }
        let qb = self.params.query_block.max(1);
        match &train.repr {
            Repr::Bytes(packed) => {
                out.par_chunks_mut(qb)
                    .zip(query.par_chunks(qb))
                    .for_each(|(o, q)| bytes_block(q, packed, o));
            }
            Repr::F32 { data, norms } => {
                let tb = self.params.train_block.max(1);
                out.par_chunks_mut(qb)
                    .zip(query.par_chunks(qb))
                    .for_each(|(o, q)| f32_block(q, data, norms, D::DIM, tb, o));
            }
        }
        Ok(out)
    }
}

/// Top-2 by `(value, index)` of candidate pairs (ties: lower index first).
fn top2<T: PartialOrd + Copy>(cands: impl Iterator<Item = (T, u32)>) -> [Option<(T, u32)>; 2] {
    let mut best: [Option<(T, u32)>; 2] = [None, None];
    let less = |a: (T, u32), b: (T, u32)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    for c in cands {
        match best {
            [None, _] => best[0] = Some(c),
            [Some(b1), _] if less(c, b1) => {
                best[1] = best[0];
                best[0] = Some(c);
            }
            [_, None] => best[1] = Some(c),
            [_, Some(b2)] if less(c, b2) => best[1] = Some(c),
            _ => {}
        }
    }
    best
}

/// One query block on the integer kernel.
fn bytes_block<D: Descriptor>(query: &[D], packed: &simd::PackedU8, out: &mut [Neighbors2]) {
    let rows = query.len();
    let (q, qnorms) = simd::pack_queries(rows, D::DIM, packed.kg, &to_bytes(query));
    let mut state = simd::new_state(rows);
    simd::block(&q, rows, packed, &mut state, true);
    let n = packed.n as u32;
    for ((o, st), &qn) in out
        .iter_mut()
        .zip(state.chunks_exact(simd::STATE))
        .zip(&qnorms)
    {
        // Order-preserving 64-bit keys (value, index): the top-2 are the two smallest keys (branch-free
        // minima; indices are unique, empty slots have value EMPTY and are dropped below).
        let (lo, hi) = st.split_at(2 * simd::LANES);
        let mut keys = [0u64; 2 * simd::LANES];
        let (b1, i1) = lo.split_at(simd::LANES);
        let (b2, i2) = hi.split_at(simd::LANES);
        // State layout: b1, i1, b2, i2.
        for (l, k) in keys.iter_mut().enumerate() {
            let (v, i) = if l < simd::LANES {
                (b1[l], i1[l])
            } else {
                (b2[l - simd::LANES], i2[l - simd::LANES])
            };
            *k = ((((v as u32) ^ 0x8000_0000) as u64) << 32) | (i as u32 as u64);
        }
        let k1 = keys.iter().copied().min().unwrap_or(u64::MAX);
        let k2 = keys
            .iter()
            .map(|&k| if k == k1 { u64::MAX } else { k })
            .min()
            .unwrap_or(u64::MAX);
        let decode = |k: u64| {
            let v = (((k >> 32) as u32) ^ 0x8000_0000) as i32;
            let i = k as u32;
            (v != simd::EMPTY && i < n).then_some((v, i))
        };
        let (f, s) = (decode(k1), decode(k2));
        let conv = |c: Option<(i32, u32)>| c.map(|(v, i)| (i, (qn as i64 + v as i64) as f32));
        *o = Neighbors2 {
            first: conv(f),
            second: conv(s),
        };
    }
}

/// Train descriptors scanned per vectorized chunk of the `f32` path.
const SCAN: usize = 32;

/// One query block on the `f32` (faer) path.
fn f32_block<D: Descriptor>(
    query: &[D],
    tdata: &[f32],
    tnorms: &[f32],
    dim: usize,
    tb: usize,
    out: &mut [Neighbors2],
) {
    let rows = query.len();
    let (qdata, _) = to_f32(query);
    let m = tnorms.len();
    // Per query: the two best `(|t|² − 2 q·t, index)`; `|q|²` is constant per query and not needed to
    // rank its train descriptors.
    let mut best = vec![[(f32::INFINITY, u32::MAX); 2]; rows];
    let mut tile = vec![0f32; rows * tb.min(m)];
    let mut e = [0f32; SCAN];
    let mut j0 = 0;
    while j0 < m {
        let w = tb.min(m - j0);
        // Tile Gᵀ (w × rows, column-major): column r holds q_r · t_j for j in j0..j0 + w.
        let g = &mut tile[..rows * w];
        if dim == 0 {
            g.fill(0.0);
        } else {
            let lhs = MatRef::from_row_major_slice(&tdata[j0 * dim..(j0 + w) * dim], w, dim);
            let rhs = MatRef::from_column_major_slice(&qdata, dim, rows);
            let dst = MatMut::from_column_major_slice_mut(g, w, rows);
            faer::linalg::matmul::matmul(dst, Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
        }
        let tn = &tnorms[j0..j0 + w];
        for (b, col) in best.iter_mut().zip(g.chunks_exact(w)) {
            // Vectorizable scan in chunks of SCAN; the (rare) chunk holding a candidate better than the
            // current second is folded in order (strict `<`: the lower index wins ties).
            for (c, (dots, norms)) in col.chunks(SCAN).zip(tn.chunks(SCAN)).enumerate() {
                let e = &mut e[..dots.len()];
                let thr = b[1].0;
                let mut hit = false;
                for ((x, &dot), &n) in e.iter_mut().zip(dots).zip(norms) {
                    *x = n - 2.0 * dot;
                    hit |= *x < thr;
                }
                if !hit {
                    continue;
                }
                for (k, &x) in e.iter().enumerate() {
                    if x < b[1].0 {
                        let idx = (j0 + c * SCAN + k) as u32;
                        if x < b[0].0 {
                            b[1] = b[0];
                            b[0] = (x, idx);
                        } else {
                            b[1] = (x, idx);
                        }
                    }
                }
            }
        }
        j0 += w;
    }
    // Report the directly summed distances of the two winners (and order them by those), so rounding of
    // the expanded formula never shows in the output.
    for (r, (o, b)) in out.iter_mut().zip(&best).enumerate() {
        let q = &qdata[r * dim..(r + 1) * dim];
        let direct = |i: u32| -> f32 {
            let t = &tdata[i as usize * dim..(i as usize + 1) * dim];
            q.iter().zip(t).map(|(a, b)| (a - b) * (a - b)).sum()
        };
        let cands = b
            .iter()
            .filter(|c| c.1 != u32::MAX)
            .map(|c| (direct(c.1), c.1));
        let [f, s] = top2(cands);
        *o = Neighbors2 {
            first: f.map(|(d, i)| (i, d)),
            second: s.map(|(d, i)| (i, d)),
        };
    }
}

impl<D: Descriptor> Matcher<D> for BruteForce {
    fn name(&self) -> &str {
        "brute"
    }

    /// Exact two nearest neighbours; see [`BruteForce::knn2_prepared`]. Empty query → empty output;
    /// empty train → one `Neighbors2 { first: None, second: None }` per query; one train descriptor →
    /// `second = None`. Errors: a non-finite component (query or train) → `NonFinite`.
    fn knn2(&self, query: &[D], train: &[D]) -> Result<Vec<Neighbors2>> {
        if query.is_empty() {
            return Ok(Vec::new());
        }
        if !is_sift::<D>() {
            check_finite(query, "query")?;
        }
        let prepared = self.prepare(train)?;
        self.knn2_prepared(query, &prepared)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use topomap_conformance::descriptors::knn2_oracle;
    use topomap_traits::{ErrorKind, HasErrorKind, MatchParams};

    /// A small float descriptor for the generic path.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct F8([f32; 8]);

    impl Descriptor for F8 {
        const DIM: usize = 8;
        type Elem = f32;
        fn components(&self) -> &[f32] {
            &self.0
        }
        fn distance_sq(&self, other: &Self) -> f32 {
            self.0
                .iter()
                .zip(&other.0)
                .map(|(a, b)| (a - b) * (a - b))
                .sum()
        }
    }

    /// Random SIFT descriptors; `levels` > 0 draws from `levels` values only (many ties).
    fn sifts(rng: &mut ChaCha8Rng, n: usize, levels: u8) -> Vec<Sift> {
        (0..n)
            .map(|_| {
                let mut d = [0u8; 128];
                for v in d.iter_mut() {
                    *v = if levels == 0 {
                        rng.random()
                    } else {
                        rng.random_range(0..levels) * (255 / levels.max(2))
                    };
                }
                Sift(d)
            })
            .collect()
    }

    fn matchers() -> Vec<BruteForce> {
        let mut out = vec![BruteForce::new()];
        for (qb, tb, simd) in [
            (128, 512, false),
            (7, 5, true),
            (7, 5, false),
            (1, 1, true),
            (1, 1, false),
        ] {
            out.push(
                BruteForce::with_params(BruteForceParams {
                    query_block: qb,
                    train_block: tb,
                    simd,
                })
                .unwrap(),
            );
        }
        out
    }

    #[test]
    fn sift_agrees_exactly_with_scalar_oracle_on_many_shapes() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let ns = [0, 1, 2, 5, 95, 96, 97, 130];
        let ms = [0, 1, 2, 3, 15, 16, 17, 63, 64, 65, 257];
        for &n in &ns {
            for &m in &ms {
                for levels in [0u8, 3] {
                    let q = sifts(&mut rng, n, levels);
                    let t = sifts(&mut rng, m, levels);
                    let want = knn2_oracle(&q, &t);
                    for b in matchers() {
                        let got = b.knn2(&q, &t).unwrap();
                        assert_eq!(got, want, "n={n} m={m} levels={levels} {:?}", b.params());
                    }
                }
            }
        }
    }

    #[test]
    fn both_kernels_used_and_equal_on_sift() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let q = sifts(&mut rng, 300, 0);
        let t = sifts(&mut rng, 500, 0);
        let int = BruteForce::new();
        let flt = BruteForce::with_params(BruteForceParams {
            simd: false,
            ..Default::default()
        })
        .unwrap();
        assert!(!flt.prepare(&t).unwrap().uses_integer_kernel());
        if simd::vnni_available() {
            assert!(int.prepare(&t).unwrap().uses_integer_kernel());
        } else {
            eprintln!("no AVX-512 VNNI: the integer kernel is not exercised here");
        }
        let a = int.knn2(&q, &t).unwrap();
        let b = flt.knn2(&q, &t).unwrap();
        assert_eq!(a, b);
        assert_eq!(a, knn2_oracle(&q, &t));
        // The distances are the exact integers of `Sift::distance_sq`.
        for (i, nb) in a.iter().enumerate() {
            let (j, d) = nb.first.unwrap();
            assert_eq!(d, q[i].distance_sq(&t[j as usize]));
            let (j, d) = nb.second.unwrap();
            assert_eq!(d, q[i].distance_sq(&t[j as usize]));
        }
    }

    #[test]
    fn ties_go_to_the_lower_train_index() {
        let a = Sift([9; 128]);
        let b = Sift([10; 128]);
        let train = vec![b, a, b, a, a];
        let oracle = knn2_oracle(&[a, b], &train);
        assert_eq!(oracle[0].first, Some((1, 0.0)));
        assert_eq!(oracle[0].second, Some((3, 0.0)));
        for m in matchers() {
            assert_eq!(m.knn2(&[a, b], &train).unwrap(), oracle);
            let nn = m.knn2(&[a, b], &train).unwrap();
            assert_eq!(nn[0].first, Some((1, 0.0)));
            assert_eq!(nn[0].second, Some((3, 0.0)));
            assert_eq!(nn[1].first, Some((0, 0.0)));
            assert_eq!(nn[1].second, Some((2, 0.0)));
        }
    }

    #[test]
    fn all_zero_descriptors_match_index_zero_and_one() {
        let z = Sift([0; 128]);
        for m in matchers() {
            let nn = m.knn2(&[z; 40], &[z; 33]).unwrap();
            for x in nn {
                assert_eq!(x.first, Some((0, 0.0)));
                assert_eq!(x.second, Some((1, 0.0)));
            }
        }
    }

    #[test]
    fn empty_and_single_train_edge_cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let q = sifts(&mut rng, 4, 0);
        let b = BruteForce::new();
        assert!(b.knn2(&[], &q).unwrap().is_empty());
        let none = b.knn2(&q, &[]).unwrap();
        assert_eq!(none.len(), 4);
        assert!(none.iter().all(|n| n.first.is_none() && n.second.is_none()));
        let one = b.knn2(&q, &q[..1]).unwrap();
        assert!(
            one.iter()
                .all(|n| n.first.is_some_and(|f| f.0 == 0) && n.second.is_none())
        );
        assert!(
            b.match_descriptors(&q, &[], &MatchParams::default())
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn generic_float_path_agrees_with_oracle_on_integer_values() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for &(n, m) in &[(0, 5), (5, 0), (1, 1), (3, 2), (50, 77), (200, 300)] {
            let mk = |rng: &mut ChaCha8Rng, k: usize| -> Vec<F8> {
                (0..k)
                    .map(|_| F8(std::array::from_fn(|_| rng.random_range(-20..20) as f32)))
                    .collect()
            };
            let q = mk(&mut rng, n);
            let t = mk(&mut rng, m);
            let want = knn2_oracle(&q, &t);
            for b in matchers() {
                assert_eq!(b.knn2(&q, &t).unwrap(), want, "n={n} m={m}");
            }
        }
    }

    #[test]
    fn generic_float_path_finds_true_neighbours_on_real_values() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mk = |rng: &mut ChaCha8Rng, k: usize| -> Vec<F8> {
            (0..k)
                .map(|_| F8(std::array::from_fn(|_| rng.random::<f32>())))
                .collect()
        };
        let q = mk(&mut rng, 100);
        let t = mk(&mut rng, 400);
        let want = knn2_oracle(&q, &t);
        let got = BruteForce::new().knn2(&q, &t).unwrap();
        for (g, w) in got.iter().zip(&want) {
            let (gf, wf) = (g.first.unwrap(), w.first.unwrap());
            let (gs, ws) = (g.second.unwrap(), w.second.unwrap());
            assert!((gf.1 - wf.1).abs() <= 1e-5 * wf.1.max(1.0), "{g:?} {w:?}");
            assert!((gs.1 - ws.1).abs() <= 1e-5 * ws.1.max(1.0), "{g:?} {w:?}");
        }
    }

    #[test]
    fn non_finite_component_is_non_finite_error() {
        let good = F8([1.0; 8]);
        let mut bad = F8([1.0; 8]);
        bad.0[3] = f32::NAN;
        let mut inf = F8([1.0; 8]);
        inf.0[0] = f32::INFINITY;
        let b = BruteForce::new();
        for (q, t) in [
            (vec![good, bad], vec![good]),
            (vec![good], vec![good, bad]),
            (vec![inf], vec![good]),
            (vec![good], vec![inf]),
        ] {
            let e = b.knn2(&q, &t).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::NonFinite);
        }
        assert_eq!(b.prepare(&[bad]).unwrap_err().kind(), ErrorKind::NonFinite);
    }

    #[test]
    fn result_is_independent_of_thread_count() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let q = sifts(&mut rng, 700, 0);
        let t = sifts(&mut rng, 450, 0);
        let qf: Vec<F8> = (0..500)
            .map(|_| F8(std::array::from_fn(|_| rng.random::<f32>())))
            .collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut all = Vec::new();
                for b in matchers() {
                    all.push(b.knn2(&q, &t).unwrap());
                    all.push(b.knn2(&qf, &qf[..300]).unwrap());
                }
                all
            })
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn prepared_train_reuse_equals_knn2() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let t = sifts(&mut rng, 100, 0);
        let b = BruteForce::new();
        let prep = b.prepare(&t).unwrap();
        assert_eq!(prep.len(), 100);
        for _ in 0..3 {
            let q = sifts(&mut rng, 37, 0);
            assert_eq!(b.knn2_prepared(&q, &prep).unwrap(), b.knn2(&q, &t).unwrap());
        }
    }

    #[test]
    fn zero_block_size_is_invalid() {
        let p = BruteForceParams {
            query_block: 0,
            ..Default::default()
        };
        assert_eq!(
            BruteForce::with_params(p).unwrap_err().kind(),
            ErrorKind::InvalidParameter
        );
    }
}
