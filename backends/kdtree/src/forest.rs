//! Bucket kd-tree in PCA space: a median-split kd-tree (Friedman, Bentley & Finkel 1977) whose
//! leaves are big buckets stored as 16-point structure-of-arrays blocks, searched best-bin-first
//! (Arya & Mount 1993; Beis & Lowe 1997) by increasing distance from the query to each leaf's
//! bounding box, with a vectorized scan of the buckets for the `K` projected nearest neighbours.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use topomap_traits::Sift;

use crate::pca::Pca;

/// Points per SIMD block.
pub(crate) const LANES: usize = 16;
/// Dimensions summed between two threshold checks of a block.
const PARTIAL: usize = 8;
/// Padding coordinate: its squared difference overflows to +∞, so padding is never selected.
const PAD: f32 = 1.0e30;

#[derive(Debug, Clone, Copy)]
struct Node {
    /// Children (`u32::MAX` for a leaf).
    left: u32,
    right: u32,
    /// For a leaf: index of its first block and number of blocks.
    first_block: u32,
    blocks: u32,
}

/// The tree over projected train points, monomorphized on the projected dimension `D`.
#[derive(Debug, Clone)]
pub(crate) struct BucketTree<const D: usize> {
    nodes: Vec<Node>,
    /// Per node, the bounding box of its points (minima, maxima).
    boxes: Vec<([f32; D], [f32; D])>,
    /// Blocks of `LANES` points: `D × LANES` coordinates, dimension-major.
    coords: Vec<[[f32; LANES]; D]>,
    /// Train index of each block lane (`u32::MAX` for padding).
    ids: Vec<[u32; LANES]>,
}

/// Per-query scratch of the search.
#[derive(Default)]
pub(crate) struct Scratch {
    heap: BinaryHeap<Reverse<(u32, u32)>>,
    /// Candidates `(projected distance bits, train index)` below the running threshold.
    best: Vec<(u32, u32)>,
}

/// Keeps the `k` smallest of `v` (by distance, then index) and returns the new threshold (the
/// `k`-th distance), or `+∞` while fewer than `k` are held.
#[inline(always)]
fn shrink(v: &mut Vec<(u32, u32)>, k: usize) -> f32 {
    if v.len() < k {
        return f32::INFINITY;
    }
    if v.len() > k {
        v.select_nth_unstable(k - 1);
        v.truncate(k);
    }
    v.iter()
        .map(|x| x.0)
        .max()
        .map_or(f32::INFINITY, f32::from_bits)
}

impl<const D: usize> BucketTree<D> {
    /// Builds the tree: projection with `pca`, median splits along the widest dimension until a
    /// node holds at most `leaf` points. Deterministic. `O(n · 128 · D + n log n)`.
    #[inline(always)]
    pub(crate) fn build(pca: &Pca, train: &[Sift], leaf: usize) -> BucketTree<D> {
        let proj: Vec<[f32; D]> = pca.project_all::<D>(train);
        let mut perm: Vec<u32> = (0..train.len() as u32).collect();
        let mut t = BucketTree {
            nodes: Vec::new(),
            boxes: Vec::new(),
            coords: Vec::new(),
            ids: Vec::new(),
        };
        t.split(&proj, &mut perm, leaf.max(1));
        t
    }

    #[inline(always)]
    fn split(&mut self, proj: &[[f32; D]], perm: &mut [u32], leaf: usize) -> u32 {
        let me = self.nodes.len() as u32;
        let mut lo = [f32::INFINITY; D];
        let mut hi = [f32::NEG_INFINITY; D];
        for &p in perm.iter() {
            let row = &proj[p as usize];
            for d in 0..D {
                lo[d] = lo[d].min(row[d]);
                hi[d] = hi[d].max(row[d]);
            }
        }
        self.boxes.push((lo, hi));
        self.nodes.push(Node {
            left: u32::MAX,
            right: u32::MAX,
            first_block: 0,
            blocks: 0,
        });
        let mut dim = 0;
        for d in 1..D {
            if hi[d] - lo[d] > hi[dim] - lo[dim] {
                dim = d;
            }
        }
        if perm.len() <= leaf || !(hi[dim] > lo[dim]) {
            // Leaf: store the points as blocks.
            let first = self.coords.len() as u32;
            for chunk in perm.chunks(LANES) {
                let mut c = [[PAD; LANES]; D];
                let mut ids = [u32::MAX; LANES];
                for (l, &p) in chunk.iter().enumerate() {
                    ids[l] = p;
                    for d in 0..D {
                        c[d][l] = proj[p as usize][d];
                    }
                }
                self.coords.push(c);
                self.ids.push(ids);
            }
            let n = &mut self.nodes[me as usize];
            n.first_block = first;
            n.blocks = self.coords.len() as u32 - first;
            return me;
        }
        let mid = perm.len() / 2;
        perm.select_nth_unstable_by(mid, |&x, &y| {
            proj[x as usize][dim]
                .total_cmp(&proj[y as usize][dim])
                .then(x.cmp(&y))
        });
        let (a, b) = perm.split_at_mut(mid);
        let l = self.split(proj, a, leaf);
        let r = self.split(proj, b, leaf);
        let n = &mut self.nodes[me as usize];
        n.left = l;
        n.right = r;
        me
    }

    #[inline(always)]
    fn box_dist(&self, node: u32, q: &[f32; D]) -> f32 {
        let Some((lo, hi)) = self.boxes.get(node as usize) else {
            return f32::INFINITY;
        };
        // Eight independent partial sums (fixed order, vectorizes; no serial dependency chain).
        let mut acc = [0f32; 8];
        for d in 0..D {
            let a = lo[d] - q[d];
            let b = q[d] - hi[d];
            let e = if a > b { a } else { b };
            let e = if e > 0.0 { e } else { 0.0 };
            acc[d % 8] += e * e;
        }
        ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
    }

    /// The (up to) `k` train points nearest to `q` in the projected space among the leaves
    /// visited, appended to `out` as train indices (unordered). Leaves are visited by increasing
    /// box distance until the next box is farther than the current `k`-th distance (then the
    /// result is the exact projected top-`k`) or `checks` points have been scanned.
    #[inline(always)]
    pub(crate) fn search(
        &self,
        q: &[f32; D],
        k: usize,
        checks: usize,
        s: &mut Scratch,
        out: &mut Vec<u32>,
    ) {
        s.heap.clear();
        s.best.clear();
        if self.nodes.is_empty() || k == 0 {
            return;
        }
        s.heap.push(Reverse((0f32.to_bits(), 0)));
        let mut scanned = 0usize;
        let mut thr = f32::INFINITY;
        while let Some(Reverse((bound, node))) = s.heap.pop() {
            if f32::from_bits(bound) > thr || scanned >= checks {
                break;
            }
            let mut node = node;
            // Descend to the nearer leaf, queueing the farther children.
            while let Some(n) = self.nodes.get(node as usize) {
                if n.left == u32::MAX {
                    let start = n.first_block as usize;
                    let end = start + n.blocks as usize;
                    let (Some(cs), Some(is)) =
                        (self.coords.get(start..end), self.ids.get(start..end))
                    else {
                        break;
                    };
                    for (c, ids) in cs.iter().zip(is) {
                        // Partial sums over the leading (highest-variance) dimensions are
                        // lower bounds of the projected distance: a block none of whose points
                        // can beat the threshold is dropped without reading the rest of it.
                        let mut acc = [0f32; LANES];
                        let mut d0 = 0;
                        let mut any = true;
                        while d0 < D && any {
                            let d1 = (d0 + PARTIAL).min(D);
                            for d in d0..d1 {
                                let qd = q[d];
                                for l in 0..LANES {
                                    let e = c[d][l] - qd;
                                    acc[l] += e * e;
                                }
                            }
                            d0 = d1;
                            any = acc.iter().fold(false, |a, &x| a | (x < thr));
                        }
                        if any {
                            for l in 0..LANES {
                                if acc[l] < thr {
                                    s.best.push((acc[l].to_bits(), ids[l]));
                                }
                            }
                            if s.best.len() >= 2 * k.max(LANES) {
                                thr = shrink(&mut s.best, k);
                            }
                        }
                    }
                    scanned += n.blocks as usize * LANES;
                    break;
                }
                let bl = self.box_dist(n.left, q);
                let br = self.box_dist(n.right, q);
                let (near, far, bf) = if bl <= br {
                    (n.left, n.right, br)
                } else {
                    (n.right, n.left, bl)
                };
                if bf <= thr {
                    s.heap.push(Reverse((bf.to_bits(), far)));
                }
                node = near;
            }
        }
        shrink(&mut s.best, k);
        out.extend(s.best.iter().map(|b| b.1));
    }
}
