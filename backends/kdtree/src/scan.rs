//! Leaf scan ("partition, then scan exactly"): a median-split kd-tree in PCA space cut into
//! leaves of at most `leaf_size` train descriptors (a multiple of 64), each leaf packed for the
//! exact integer brute-force kernel of `topomap-brute`. A query visits the leaves nearest to it
//! (by the distance from its projection to each leaf's bounding box, ties by the distance to the
//! leaf's centroid, then leaf index) until `checks` train descriptors are covered, and the visited
//! leaves are scanned exactly in 128-d. Queries visiting the same leaf are batched into one
//! integer GEMM (queries × leaf points), the way an inverted-file (IVF) index scans its lists.

use topomap_traits::{Error, Result, Sift};

use crate::vnni::{self, LANES, PANEL, R, STATE};

use crate::dist::Top2;
use crate::pca::{MAX_DIMS, Pca};

/// Points per panel group of the brute kernel (leaf sizes are multiples of this).
const GRAIN: usize = 64;

/// One leaf: its train indices (ascending) and where its panels are.
struct Leaf {
    ids: Vec<u32>,
    /// Range of `ct` (positions) of its panels; `data` range is this times `PANEL / LANES`.
    start: usize,
    end: usize,
}

/// The partition of a train set into scanned leaves.
pub(crate) struct LeafScan {
    dims: usize,
    leaves: Vec<Leaf>,
    /// Number of train descriptors.
    len: usize,
    /// Quantized projection (dims ≤ 16), else `Pca::project_fast`.
    projq: Option<crate::vnni::ProjQ>,
    /// Leaf bounding boxes and centroids in the projected space, dimension-major (`dims × L`).
    lo: Vec<f32>,
    hi: Vec<f32>,
    centre: Vec<f32>,
    /// Packed train descriptors of all leaves ([`vnni::pack_into`]).
    data: Vec<u8>,
    ct: Vec<i32>,
}

impl LeafScan {
    /// Projects `train` with `pca` and splits it into leaves of at most `leaf` points.
    /// `O(n · 128 · dims + n log n)`.
    pub(crate) fn build(pca: &Pca, train: &[Sift], leaf: usize) -> Result<LeafScan> {
        let dims = pca.dims().min(MAX_DIMS);
        let projq = crate::vnni::ProjQ::new(pca);
        let proj = match &projq {
            Some(p) => p.project(train),
            None => pca.project_fast(train),
        };
        let leaf = leaf.max(GRAIN).div_ceil(GRAIN) * GRAIN;
        let mut perm: Vec<u32> = (0..train.len() as u32).collect();
        let mut ranges = Vec::new();
        split(&proj, dims, &mut perm, 0, leaf, 0, &mut ranges);
        let mut data = Vec::with_capacity(train.len() * 130);
        let mut ct = Vec::with_capacity(train.len() + 64 * ranges.len());
        let nl = ranges.len();
        let mut lo = vec![0f32; dims * nl];
        let mut hi = vec![0f32; dims * nl];
        let mut centre = vec![0f32; dims * nl];
        let mut leaves = Vec::with_capacity(nl);
        for (li, &(a, b)) in ranges.iter().enumerate() {
            let Some(ids) = perm.get(a..b) else {
                return Err(Error::invalid("internal: leaf range out of bounds"));
            };
            let mut ids = ids.to_vec();
            ids.sort_unstable();
            let mut l = [f32::INFINITY; MAX_DIMS];
            let mut h = [f32::NEG_INFINITY; MAX_DIMS];
            let mut s = [0f64; MAX_DIMS];
            for &i in &ids {
                let Some(p) = proj.get(i as usize) else {
                    return Err(Error::invalid("internal: leaf index out of bounds"));
                };
                for k in 0..dims {
                    l[k] = l[k].min(p[k]);
                    h[k] = h[k].max(p[k]);
                    s[k] += p[k] as f64;
                }
            }
            for k in 0..dims {
                lo[k * nl + li] = l[k];
                hi[k * nl + li] = h[k];
                centre[k * nl + li] = (s[k] / ids.len().max(1) as f64) as f32;
            }
            let start = ct.len();
            let descs: Vec<&[u8; 128]> = ids
                .iter()
                .filter_map(|&i| train.get(i as usize))
                .map(|d| {
                    crate::dist::prefetch(d);
                    &d.0
                })
                .collect();
            vnni::pack_into(descs.into_iter(), &mut data, &mut ct);
            leaves.push(Leaf {
                ids,
                start,
                end: ct.len(),
            });
        }
        Ok(LeafScan {
            projq,
            len: train.len(),
            dims,
            leaves,
            lo,
            hi,
            centre,
            data,
            ct,
        })
    }

    /// The two nearest train descriptors (exact distances) among the leaves each query visits,
    /// in query order.
    pub(crate) fn knn2_block(
        &self,
        pca: &Pca,
        queries: &[Sift],
        checks: usize,
        out: &mut Vec<Top2>,
    ) -> Result<()> {
        let nl = self.leaves.len();
        let dims = self.dims;
        let proj = match &self.projq {
            Some(p) => p.project(queries),
            None => pca.project_fast(queries),
        };
        // Per leaf, the queries visiting it.
        let mut visits: Vec<Vec<u32>> = vec![Vec::new(); nl];
        let mut key = vec![0f32; nl];
        let mut order: Vec<u64> = Vec::with_capacity(nl);
        // Leaves per query: `checks` points at the mean leaf size (all leaves when
        // `checks ≥` the train size).
        let visit = (checks.saturating_mul(nl))
            .div_ceil(self.len.max(1))
            .clamp(1, nl.max(1));
        for (qi, q) in proj.iter().enumerate() {
            crate::dist::leaf_keys(&self.lo, &self.hi, &self.centre, dims, q, &mut key);
            order.clear();
            order.extend(
                key.iter()
                    .enumerate()
                    .map(|(l, k)| ((k.to_bits() as u64) << 32) | l as u64),
            );
            // The `visit` smallest keys (unique: the leaf index is in the low bits).
            if visit < order.len() {
                order.select_nth_unstable(visit - 1);
            }
            for &o in order.iter().take(visit) {
                if let Some(v) = visits.get_mut(o as u32 as usize) {
                    v.push(qi as u32);
                }
            }
        }
        let start = out.len();
        out.resize(start + queries.len(), Top2::EMPTY);
        let res = &mut out[start..];
        let packed: Vec<[u8; 128]> = queries.iter().map(|q| vnni::pack_query(&q.0)).collect();
        let norms: Vec<i32> = queries
            .iter()
            .map(|q| q.0.iter().map(|&v| v as i32 * v as i32).sum())
            .collect();
        let mut state = [0i32; R * STATE];
        for (leaf, qs) in self.leaves.iter().zip(&visits) {
            let (Some(data), Some(ct)) = (
                self.data
                    .get(leaf.start / LANES * PANEL..leaf.end / LANES * PANEL),
                self.ct.get(leaf.start..leaf.end),
            ) else {
                continue;
            };
            for group in qs.chunks(R) {
                let mut q = [[0u8; 128]; R];
                for (k, row) in q.iter_mut().enumerate() {
                    let qi = group.get(k).or(group.last()).copied().unwrap_or(0);
                    if let Some(p) = packed.get(qi as usize) {
                        *row = *p;
                    }
                }
                vnni::reset(&mut state);
                vnni::group(&q, data, ct, &mut state);
                for (&qi, st) in group.iter().zip(state.chunks_exact(STATE)) {
                    let (Some(t), Some(&qn)) = (res.get_mut(qi as usize), norms.get(qi as usize))
                    else {
                        continue;
                    };
                    merge(t, qn, st, &leaf.ids);
                }
            }
        }
        Ok(())
    }
}

/// Folds one query's per-lane state (values relative to `-qn`, positions in the leaf) into `t`.
#[inline]
fn merge(t: &mut Top2, qn: i32, st: &[i32], ids: &[u32]) {
    let (Some(b1), Some(i1), Some(b2), Some(i2)) = (
        st.get(..LANES),
        st.get(LANES..2 * LANES),
        st.get(2 * LANES..3 * LANES),
        st.get(3 * LANES..4 * LANES),
    ) else {
        return;
    };
    // Lanes whose best value can enter the top-2 (values are relative to `-qn`).
    let thr =
        (t.second.0 as i64 - qn as i64).clamp(i32::MIN as i64, (vnni::EMPTY - 1) as i64) as i32;
    let mut mask = 0u32;
    for (l, &v) in b1.iter().enumerate() {
        mask |= ((v <= thr) as u32) << l;
    }
    while mask != 0 {
        let l = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        for (v, i) in [(b1[l], i1[l]), (b2[l], i2[l])] {
            if v == vnni::EMPTY {
                break;
            }
            let d = qn.wrapping_add(v) as u32;
            if d > t.second.0 {
                break;
            }
            if let Some(&g) = ids.get(i as usize) {
                t.offer(d, g);
            }
        }
    }
}

/// Weight of the centroid distance in a leaf's key (the box distance alone ties at 0 for the
/// leaves around the query and ignores how far inside a box the points are).
const CENTRE_WEIGHT: f32 = 0.25;

/// Leaf keys of query `q`: squared distance to each leaf's box plus [`CENTRE_WEIGHT`] times the
/// squared distance to its centroid. Vectorizes over leaves (fixed operation order per leaf, no
/// contraction, so identical on every SIMD level).
#[inline(always)]
pub(crate) fn leaf_keys_body(
    lo: &[f32],
    hi: &[f32],
    centre: &[f32],
    dims: usize,
    q: &[f32; MAX_DIMS],
    key: &mut [f32],
) {
    let nl = key.len();
    let mut bd = [0f32; 64];
    let mut cd = [0f32; 64];
    for c0 in (0..nl).step_by(64) {
        let w = (nl - c0).min(64);
        bd.fill(0.0);
        cd.fill(0.0);
        for (k, &qk) in q.iter().enumerate().take(dims) {
            let o = k * nl + c0;
            let (Some(l), Some(h), Some(c)) =
                (lo.get(o..o + w), hi.get(o..o + w), centre.get(o..o + w))
            else {
                return;
            };
            for ((((b, cc), &l), &h), &c) in bd.iter_mut().zip(cd.iter_mut()).zip(l).zip(h).zip(c) {
                let a = l - qk;
                let e = qk - h;
                let e = if a > e { a } else { e };
                let e = if e > 0.0 { e } else { 0.0 };
                *b += e * e;
                let f = c - qk;
                *cc += f * f;
            }
        }
        for ((k, b), c) in key[c0..c0 + w].iter_mut().zip(&bd).zip(&cd) {
            *k = b + CENTRE_WEIGHT * c;
        }
    }
}

/// Median splits at a multiple of [`GRAIN`] points, down to ranges of at most `leaf` points
/// (appended to `out` as `(start, end)` into `perm`). The split dimension cycles with the
/// depth through the principal axes (most variance first), as in a PCA tree: no bounding boxes
/// are needed during the build.
fn split(
    proj: &[[f32; MAX_DIMS]],
    dims: usize,
    perm: &mut [u32],
    offset: usize,
    leaf: usize,
    depth: usize,
    out: &mut Vec<(usize, usize)>,
) {
    let n = perm.len();
    if n <= leaf || dims == 0 {
        if n > 0 {
            out.push((offset, offset + n));
        }
        return;
    }
    let dim = depth % dims;
    let mid = ((n / 2 + GRAIN / 2) / GRAIN * GRAIN).clamp(GRAIN.min(n - 1), n - 1);
    // Partition (key, index) pairs, contiguous in memory, rather than indices into `proj`.
    let mut keyed: Vec<(f32, u32)> = perm
        .iter()
        .map(|&x| (proj.get(x as usize).map_or(0.0, |r| r[dim]), x))
        .collect();
    keyed.select_nth_unstable_by(mid, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    for (p, k) in perm.iter_mut().zip(&keyed) {
        *p = k.1;
    }
    let (a, b) = perm.split_at_mut(mid);
    split(proj, dims, a, offset, leaf, depth + 1, out);
    split(proj, dims, b, offset + mid, leaf, depth + 1, out);
}
