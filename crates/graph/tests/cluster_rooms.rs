//! Automatic number of clusters on planted "rooms" graphs (`topomap_conformance::rooms`): over a
//! grid of room counts `k = 2..=12`, sizes `n ∈ {1000, 2000, 5000}` and seeds, the fraction of
//! graphs where `ClusterCount::Auto` finds exactly `k` clusters with adjusted Rand index ≥ 0.9
//! against the rooms must be ≥ 0.9, for both normalized-cut clusterers, and for the recursive one
//! also with the Ncut-threshold stopping rule (`NcutParams::split_threshold`) instead of the
//! eigengap.

#![allow(clippy::expect_used)] // test helper: failing loudly is intended

use topomap_conformance::rooms::{RoomsParams, rooms};
use topomap_graph::cluster::{
    DEFAULT_SPLIT_THRESHOLD, NcutMode, NcutParams, NormalizedCut, adjusted_rand_index,
};
use topomap_traits::{ClusterCount, Clusterer};

fn success_rate(clusterer: NormalizedCut) -> f64 {
    let params = RoomsParams::default();
    let (mut ok, mut total) = (0usize, 0usize);
    for k in 2..=12usize {
        for (i, &n) in [1000usize, 2000, 5000].iter().enumerate() {
            let seed = (k * 10 + i) as u64;
            let (g, truth) = rooms(k, n, seed, &params);
            let c = clusterer
                .cluster(&g, ClusterCount::Auto, seed)
                .expect("clustering a rooms graph");
            let ari = adjusted_rand_index(&c.labels, &truth).expect("same lengths");
            let good = c.k == k && ari >= 0.9;
            if !good {
                println!(
                    "miss: {:?} k={k} n={n} found k={} ari={ari:.3}",
                    clusterer.mode, c.k
                );
            }
            ok += usize::from(good);
            total += 1;
        }
    }
    ok as f64 / total as f64
}

#[test]
fn kway_auto_k_recovers_the_rooms() {
    let r = success_rate(NormalizedCut::kway());
    assert!(r >= 0.9, "success rate {r}");
}

#[test]
fn recursive_auto_k_recovers_the_rooms() {
    let r = success_rate(NormalizedCut::recursive());
    assert!(r >= 0.9, "success rate {r}");
}

fn recursive_with_threshold(t: f64) -> NormalizedCut {
    NormalizedCut {
        mode: NcutMode::Recursive,
        params: NcutParams {
            split_threshold: Some(t),
            ..NcutParams::default()
        },
    }
}

#[test]
fn recursive_threshold_rule_recovers_the_rooms() {
    let r = success_rate(recursive_with_threshold(DEFAULT_SPLIT_THRESHOLD));
    assert!(r >= 0.9, "success rate {r}");
}

#[test]
fn recursive_threshold_rule_with_a_loose_threshold_splits_rooms() {
    // Cuts through a room score about 0.02–0.1 here: a threshold of 0.3 must over-split.
    let r = success_rate(recursive_with_threshold(0.3));
    assert!(r < 0.5, "success rate {r}");
}
