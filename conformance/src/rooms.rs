//! Planted "rooms" graphs and the adjusted Rand index, for judging clusterers against a known
//! partition.
//!
//! A rooms graph models an indoor image collection: `k` rooms laid out on a grid of
//! `⌈√k⌉` columns, each a random geometric graph (RGG) of about `n / k` nodes uniform in its own
//! unit square, joined by a few weak "door" links between rooms that are neighbours on the grid.
//!
//! - Inside a room: an edge between points closer than `r = sqrt(mean_degree / (π n_room))`
//!   (mean degree ≈ [`RoomsParams::mean_degree`]) with Gaussian weight `exp(−d² / (2σ²))`,
//!   `σ = r / 2` (weights in `(e^{-2}, 1]`). Each room is made connected: every smaller component
//!   of its RGG is joined to the largest one by the closest pair of points, with the Gaussian
//!   weight of that distance floored at `e^{-2}`.
//! - Between grid-neighbour rooms: [`RoomsParams::links`] edges of weight
//!   [`RoomsParams::link_weight`] between uniformly chosen nodes of the two rooms.
//!
//! The graph is connected, nodes are numbered room by room, and `truth[i]` is the room of node `i`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::graphs::TestGraph;

/// Parameters of [`rooms`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomsParams {
    /// Mean degree inside a room (default 16).
    pub mean_degree: f64,
    /// Links between two neighbouring rooms (default 3).
    pub links: usize,
    /// Weight of a link (default 0.1; room edges weigh `(e^{-2}, 1]`).
    pub link_weight: f64,
}

impl Default for RoomsParams {
    fn default() -> Self {
        RoomsParams {
            mean_degree: 16.0,
            links: 3,
            link_weight: 0.1,
        }
    }
}

/// A seeded rooms graph of `k ≥ 1` rooms and `n ≥ k` nodes in total (room sizes differ by at most
/// one) and the room of every node (see the module docs).
///
/// # Panics
/// When `k == 0` or `n < k` (test-suite code).
pub fn rooms(k: usize, n: usize, seed: u64, params: &RoomsParams) -> (TestGraph, Vec<u32>) {
    assert!(k >= 1 && n >= k, "rooms: need 1 ≤ k ≤ n");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = TestGraph::with_capacity(n, (n as f64 * params.mean_degree * 0.55) as usize);
    let mut truth = Vec::with_capacity(n);
    let mut start = Vec::with_capacity(k + 1);
    for room in 0..k {
        start.push(truth.len());
        let size = n / k + usize::from(room < n % k);
        let base = truth.len();
        for _ in 0..size {
            g.add_node(());
            truth.push(room as u32);
        }
        room_edges(&mut g, base, size, params.mean_degree, &mut rng);
    }
    start.push(n);
    let cols = (k as f64).sqrt().ceil() as usize;
    for a in 0..k {
        for b in [a + 1, a + cols] {
            let neighbour = b < k && (b == a + cols || b % cols != 0);
            if !neighbour {
                continue;
            }
            for _ in 0..params.links {
                let u = rng.random_range(start[a]..start[a + 1]);
                let v = rng.random_range(start[b]..start[b + 1]);
                g.add_edge((u as u32).into(), (v as u32).into(), params.link_weight);
            }
        }
    }
    (g, truth)
}

/// Adds one connected room RGG on nodes `base..base + size`.
fn room_edges(g: &mut TestGraph, base: usize, size: usize, mean_deg: f64, rng: &mut ChaCha8Rng) {
    let pts: Vec<(f64, f64)> = (0..size).map(|_| (rng.random(), rng.random())).collect();
    let r = (mean_deg / (std::f64::consts::PI * size as f64))
        .sqrt()
        .min(1.5);
    let sigma2 = 2.0 * (r / 2.0) * (r / 2.0);
    let weight = |d: f64| (-(d * d) / sigma2).exp().max((-2.0f64).exp());
    let mut parent: Vec<usize> = (0..size).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for (i, j, d) in crate::graphs::close_pairs(&pts, r) {
        let (i, j) = (i as usize, j as usize);
        g.add_edge(
            ((base + i) as u32).into(),
            ((base + j) as u32).into(),
            weight(d),
        );
        let (a, b) = (find(&mut parent, i), find(&mut parent, j));
        parent[a] = b;
    }
    // Join every smaller component to the largest by the closest pair.
    let roots: Vec<usize> = (0..size).map(|i| find(&mut parent, i)).collect();
    let mut count = vec![0usize; size];
    for &r in &roots {
        count[r] += 1;
    }
    let main = (0..size)
        .max_by_key(|&r| (count[r], std::cmp::Reverse(r)))
        .unwrap_or(0);
    let in_main: Vec<usize> = (0..size).filter(|&i| roots[i] == main).collect();
    let mut done = vec![false; size];
    for i in 0..size {
        let ri = roots[i];
        if ri == main || done[ri] {
            continue;
        }
        done[ri] = true;
        let mut best = (f64::INFINITY, 0, 0);
        for a in (i..size).filter(|&a| roots[a] == ri) {
            for &b in &in_main {
                let d = (pts[a].0 - pts[b].0).hypot(pts[a].1 - pts[b].1);
                if d < best.0 {
                    best = (d, a, b);
                }
            }
        }
        g.add_edge(
            ((base + best.1) as u32).into(),
            ((base + best.2) as u32).into(),
            weight(best.0),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rooms_are_connected_sized_and_linked_as_documented() {
        let p = RoomsParams::default();
        let (g, truth) = rooms(5, 1003, 3, &p);
        assert_eq!(g.node_count(), 1003);
        let mut sizes = [0usize; 5];
        for &t in &truth {
            sizes[t as usize] += 1;
        }
        assert!(sizes.iter().all(|&s| s == 200 || s == 201), "{sizes:?}");
        assert_eq!(petgraph::algo::connected_components(&g), 1);
        // 5 rooms on a 3-column grid: neighbours 0-1, 1-2, 3-4, 0-3, 1-4.
        let cross = g
            .edge_indices()
            .filter(|&e| {
                let (a, b) = g.edge_endpoints(e).unwrap_or_default();
                truth[a.index()] != truth[b.index()]
            })
            .count();
        assert_eq!(cross, 5 * p.links);
        let mean = 2.0 * g.edge_count() as f64 / 1003.0;
        assert!((10.0..18.0).contains(&mean), "{mean}");
    }

    #[test]
    fn same_seed_same_rooms() {
        let p = RoomsParams::default();
        let (a, ta) = rooms(3, 500, 8, &p);
        let (b, tb) = rooms(3, 500, 8, &p);
        assert_eq!(ta, tb);
        assert_eq!(a.edge_count(), b.edge_count());
        assert!(a.edge_weights().zip(b.edge_weights()).all(|(x, y)| x == y));
    }
}
