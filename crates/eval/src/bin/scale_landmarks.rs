//! Scale run of the whole mapping pipeline on landmark-level observations of the office
//! (`FloorPlan::office()`), with ground-truth checks — the 10⁵-image version of
//! `crates/eval/tests/scale.rs`.
//!
//! Usage: `scale_landmarks` with environment variables `TOPOMAP_SCALE_N` (images, default
//! 100 000), `TOPOMAP_SCALE_FEATURES` (features per view, default 150), `TOPOMAP_SCALE_K`
//! (shortlist length, default 8), `TOPOMAP_SCALE_SPACING` (metres between tour poses, default
//! `max(0.02, 0.15·√(1500/N))`: 0.15 m at 1 500 images as in the CI test, 0.058 m at 10⁴, 0.02 m
//! at 10⁵ — a 2 km tour), `TOPOMAP_SCALE_WINDOW` (default 8: the shortlist skips images within
//! ±8 tour steps, whose place the odometry sequence already gives, and the sequential pairs
//! `(i, i+1)` are added instead; 0 = the plain top-k shortlist of the CI test — on a dense tour
//! its k slots fill up with the same pass, and separate passes through the corridor stay
//! unlinked), `RAYON_NUM_THREADS`.
//!
//! Streaming: the poses (24 B each) are kept; the observations are not. Pass 1 observes every
//! image once, quantizes it and inserts its words into the vocabulary-tree index (the words, 4 B
//! per feature, are kept for the shortlist queries). Pass 2 re-creates observations on demand
//! (the generator is deterministic in its seed) block by block of the pair list sorted by the
//! lower image, evaluates the pairs (ratio-test matching, planar verifier on bearings,
//! inlier-ratio gate) with `topomap_graph::build::evaluate_pair`, scores them with `InlierRatio`
//! and keeps only the edge (similarity) and the ground-truth numbers of each pair — not the
//! matches, so `build_appearance_graph_with` (which keeps every record) is not called.

#![allow(clippy::expect_used, clippy::unwrap_used)] // a command-line tool: failing loudly is intended

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::time::Instant;

use petgraph::graph::{NodeIndex, UnGraph};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use topomap_brute::BruteForce;
use topomap_geometry::camera::{Cylindrical, CylindricalParams};
use topomap_graph::build::{ImageInput, evaluate_pair, pair_seed};
use topomap_graph::cds::{greedy_cds, is_connected_dominating_set};
use topomap_graph::cluster::NormalizedCut;
use topomap_graph::hier::{HierParams, HierarchicalPlanner};
use topomap_graph::similarity::InlierRatio;
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::landmarks::{
    LandmarkParams, LandmarkScene, Observation, ObserveParams, tour_poses,
};
use topomap_sim::pose::{Pose2, wrap_angle};
use topomap_traits::{ClusterCount, Clusterer, MatchParams, Sift, Similarity};
use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary, WordId};

const HEIGHT: f64 = 1.2;
const N1: usize = 1;
const S3: usize = 6;
const BLOCK: usize = 4096;

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn vm_hwm_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// What is kept of one evaluated pair.
struct PairResult {
    a: u32,
    b: u32,
    similarity: f64,
    tentative: u32,
    inliers: u32,
    correct_inliers: u32,
    shared: u32,
    yaw_error_deg: Option<f64>,
}

struct Ctx {
    scene: LandmarkScene,
    camera: Cylindrical,
    poses: Vec<Pose2>,
    params: ObserveParams,
}

impl Ctx {
    fn observe(&self, i: usize) -> Observation {
        self.scene
            .observe(
                &self.poses[i],
                &self.camera,
                HEIGHT,
                &self.params,
                1000 + i as u64,
            )
            .expect("observation")
    }

    fn evaluate(
        &self,
        (a, oa): (usize, &Observation),
        (b, ob): (usize, &Observation),
        gate: Option<&dyn Similarity>,
    ) -> PairResult {
        let ia = ImageInput::with_camera(&oa.features, &self.camera);
        let ib = ImageInput::with_camera(&ob.features, &self.camera);
        let verifier = topomap_robust::verifier::planar();
        let rec = evaluate_pair(
            (a, &ia),
            (b, &ib),
            &BruteForce::default(),
            &verifier,
            &MatchParams::default(),
            gate,
            pair_seed(0, a, b),
        )
        .expect("pair");
        let similarity = InlierRatio::default()
            .similarity(&rec.evidence(None))
            .expect("similarity");
        let correct_inliers = rec
            .inlier_matches()
            .iter()
            .filter(|&&(qa, qb)| oa.landmarks[qa as usize] == ob.landmarks[qb as usize])
            .count() as u32;
        let set: HashSet<u32> = oa.landmarks.iter().copied().collect();
        let shared = ob.landmarks.iter().filter(|l| set.contains(l)).count() as u32;
        let yaw_error_deg = rec
            .verification
            .as_ref()
            .and_then(|v| v.model.as_ref())
            .and_then(|m| m.pose)
            .zip(self.poses[a].relative_pose_to(&self.poses[b]))
            .map(|(est, truth)| {
                wrap_angle(est.ground_yaw() - truth.ground_yaw())
                    .abs()
                    .to_degrees()
            });
        PairResult {
            a: a as u32,
            b: b as u32,
            similarity,
            tentative: rec.matches.len() as u32,
            inliers: rec.n_inliers() as u32,
            correct_inliers,
            shared,
            yaw_error_deg,
        }
    }
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let n: usize = env("TOPOMAP_SCALE_N", 100_000);
    let features: usize = env("TOPOMAP_SCALE_FEATURES", 150);
    let k: usize = env("TOPOMAP_SCALE_K", 8);
    let window: usize = env("TOPOMAP_SCALE_WINDOW", 8);
    // 0.15 m spacing at 1 500 images (as the CI test), denser with more images (module docs).
    let spacing: f64 = env(
        "TOPOMAP_SCALE_SPACING",
        (0.15 * (1500.0 / n as f64).sqrt()).max(0.02),
    );
    let threads = rayon::current_num_threads();
    println!(
        "scale_landmarks: N = {n}, ≤ {features} features per view, shortlist k = {k} outside a tour window of ±{window}, tour spacing {spacing:.3} m, {threads} rayon threads"
    );
    let mut table: Vec<(String, f64, String)> = Vec::new();
    let t_all = Instant::now();

    let t = Instant::now();
    let plan = FloorPlan::office();
    let scene = LandmarkScene::generate(&plan, &LandmarkParams::default(), 11).expect("scene");
    let poses = tour_poses(&plan, n, spacing, 0.25, 5).expect("tour");
    let rooms: Vec<usize> = poses
        .iter()
        .map(|p| plan.room_at(p.position()).expect("in a room"))
        .collect();
    table.push((
        "scene + tour poses".into(),
        t.elapsed().as_secs_f64(),
        format!("{} landmarks", scene.len()),
    ));
    let ctx = Ctx {
        scene,
        camera: Cylindrical::new(CylindricalParams::default()).expect("camera"),
        poses,
        params: ObserveParams {
            max_features: features,
            ..Default::default()
        },
    };

    // Vocabulary: 2 000 images spread over the tour, 10^4 words.
    let t = Instant::now();
    let n_train = n.min(2000);
    let train_obs: Vec<Observation> = (0..n_train)
        .into_par_iter()
        .map(|j| ctx.observe(j * n / n_train))
        .collect();
    let train: Vec<&[Sift]> = train_obs.iter().map(|o| o.features.descriptors()).collect();
    let vp = VocabParams {
        branching: 10,
        depth: 4,
        seed: 3,
        ..Default::default()
    };
    let vocab = Arc::new(Vocabulary::train(&train, &vp, &mut |_| {}).expect("vocabulary"));
    drop(train);
    drop(train_obs);
    table.push((
        "vocabulary training".into(),
        t.elapsed().as_secs_f64(),
        format!("{n_train} images, {} words", vocab.n_words()),
    ));

    // Pass 1: observe, quantize, insert (streaming; only the words are kept).
    let index = VocabTreeIndex::new(Arc::clone(&vocab), IndexParams::default());
    let mut words: Vec<Vec<WordId>> = Vec::with_capacity(n);
    let (mut t_obs, mut t_ins, mut n_feat) = (0.0, 0.0, 0usize);
    for lo in (0..n).step_by(BLOCK) {
        let hi = (lo + BLOCK).min(n);
        let t = Instant::now();
        let block: Vec<Vec<WordId>> = (lo..hi)
            .into_par_iter()
            .map(|i| {
                let o = ctx.observe(i);
                vocab.quantize_all(o.features.descriptors())
            })
            .collect();
        t_obs += t.elapsed().as_secs_f64();
        let t = Instant::now();
        for (j, w) in block.into_iter().enumerate() {
            n_feat += w.len();
            index.insert_words((lo + j) as u64, &w).expect("insert");
            words.push(w);
        }
        t_ins += t.elapsed().as_secs_f64();
    }
    table.push((
        "observe + quantize".into(),
        t_obs,
        format!(
            "{:.0} µs·thread per image, {:.0} features/image",
            t_obs * 1e6 / n as f64 * threads as f64,
            n_feat as f64 / n as f64
        ),
    ));
    table.push(("index insert".into(), t_ins, format!("{n} images")));

    // Shortlist queries.
    let t = Instant::now();
    let lists: Vec<Vec<u64>> = (0..n)
        .into_par_iter()
        .map(|i| {
            index
                .query_words(&words[i], k + 1 + 2 * window)
                .expect("query")
                .into_iter()
                .map(|c| c.image)
                .filter(|&j| j != i as u64 && (j as usize).abs_diff(i) > window)
                .take(k)
                .collect()
        })
        .collect();
    let mut pairs: Vec<(u32, u32)> = lists
        .iter()
        .enumerate()
        .flat_map(|(i, l)| {
            l.iter()
                .map(move |&j| ((i as u32).min(j as u32), (i as u32).max(j as u32)))
        })
        .collect();
    if window > 0 {
        // The tour's own sequence (odometry neighbours).
        pairs.extend((1..n as u32).map(|i| (i - 1, i)));
    }
    pairs.sort_unstable();
    pairs.dedup();
    drop(lists);
    drop(words);
    eprintln!("shortlist done: {:.1} s", t_all.elapsed().as_secs_f64());
    table.push((
        "shortlist queries".into(),
        t.elapsed().as_secs_f64(),
        format!("{} candidate pairs", pairs.len()),
    ));
    let hwm_index = vm_hwm_mb();
    drop(index);

    // Pass 2: pair verification, block by block of the lower image.
    let t = Instant::now();
    let gate = InlierRatio::default();
    let mut results: Vec<PairResult> = Vec::with_capacity(pairs.len());
    let mut reobserved = 0usize;
    let mut start = 0;
    while start < pairs.len() {
        let lo = pairs[start].0 as usize;
        let mut end = start;
        while end < pairs.len() && (pairs[end].0 as usize) < lo + BLOCK {
            end += 1;
        }
        let chunk = &pairs[start..end];
        let mut need: Vec<usize> = chunk
            .iter()
            .flat_map(|&(a, b)| [a as usize, b as usize])
            .collect();
        need.sort_unstable();
        need.dedup();
        reobserved += need.len();
        let obs: HashMap<usize, Observation> =
            need.par_iter().map(|&i| (i, ctx.observe(i))).collect();
        let part: Vec<PairResult> = chunk
            .par_iter()
            .map(|&(a, b)| {
                let (a, b) = (a as usize, b as usize);
                ctx.evaluate((a, &obs[&a]), (b, &obs[&b]), Some(&gate))
            })
            .collect();
        results.extend(part);
        start = end;
        eprintln!(
            "verified {} of {} pairs: {:.1} s",
            results.len(),
            pairs.len(),
            t_all.elapsed().as_secs_f64()
        );
    }
    let edges: Vec<&PairResult> = results.iter().filter(|r| r.similarity > 0.0).collect();
    table.push((
        "pair verification".into(),
        t.elapsed().as_secs_f64(),
        format!(
            "{} pairs, {} edges, {} observations re-made ({:.2}×N)",
            results.len(),
            edges.len(),
            reobserved,
            reobserved as f64 / n as f64
        ),
    ));

    let mut graph = UnGraph::<u32, f64>::with_capacity(n, edges.len());
    for i in 0..n {
        graph.add_node(i as u32);
    }
    for e in &edges {
        graph.add_edge(
            NodeIndex::new(e.a as usize),
            NodeIndex::new(e.b as usize),
            e.similarity,
        );
    }

    let t = Instant::now();
    let cds = greedy_cds(&graph).expect("cds");
    let t_cds = t.elapsed().as_secs_f64();
    let valid = is_connected_dominating_set(&graph, &cds);
    table.push((
        "greedy CDS".into(),
        t_cds,
        format!("{} nodes, valid {valid}", cds.len()),
    ));

    let t = Instant::now();
    let nk = plan.rooms.len();
    let clusters = NormalizedCut::recursive()
        .cluster(&graph, ClusterCount::Fixed(nk), 9)
        .expect("ncut");
    let t_ncut = t.elapsed().as_secs_f64();
    let truth: Vec<u32> = rooms.iter().map(|&r| r as u32).collect();
    let ari = topomap_graph::cluster::adjusted_rand_index(&clusters.labels, &truth)
        .expect("same lengths");
    table.push((
        "normalized cut (recursive, k = 7)".into(),
        t_ncut,
        format!("ARI vs rooms {ari:.3}"),
    ));

    let t = Instant::now();
    let planner =
        HierarchicalPlanner::build_with_regions(&graph, |s: &f64| *s, HierParams::default())
            .expect("planner");
    let t_build = t.elapsed().as_secs_f64();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let t = Instant::now();
    let (mut found, queries) = (0, 100);
    for _ in 0..queries {
        let (s, g) = (rng.random_range(0..n), rng.random_range(0..n));
        found += usize::from(planner.plan(s, g).expect("plan").is_some());
    }
    let t_q = t.elapsed().as_secs_f64();
    table.push(("hierarchical planner build".into(), t_build, String::new()));
    table.push((
        format!("{queries} planner queries"),
        t_q,
        format!("{:.2} ms/query, {found} routes", t_q * 1e3 / queries as f64),
    ));

    // Aliasing: random N1 × S3 pairs, fully verified.
    let t = Instant::now();
    let n1: Vec<usize> = (0..n).filter(|&i| rooms[i] == N1).collect();
    let s3: Vec<usize> = (0..n).filter(|&i| rooms[i] == S3).collect();
    let alias: Vec<(usize, usize)> = (0..1000)
        .map(|_| {
            (
                n1[rng.random_range(0..n1.len())],
                s3[rng.random_range(0..s3.len())],
            )
        })
        .collect();
    let alias_results: Vec<PairResult> = alias
        .par_iter()
        .map(|&(a, b)| ctx.evaluate((a, &ctx.observe(a)), (b, &ctx.observe(b)), None))
        .collect();
    let appearance_links = alias_results.iter().filter(|r| r.tentative >= 9).count();
    let geometric_links = alias_results.iter().filter(|r| r.similarity > 0.0).count();
    let strict_links = alias_results.iter().filter(|r| r.similarity > 0.2).count();
    let alias_max_ratio = alias_results
        .iter()
        .map(|r| r.inliers as f64 / features as f64)
        .fold(0.0, f64::max);
    table.push((
        "aliasing check (1000 N1×S3 pairs)".into(),
        t.elapsed().as_secs_f64(),
        String::new(),
    ));

    println!("\n{:<36} {:>10}  notes", "stage", "wall s");
    for (name, secs, note) in &table {
        println!("{name:<36} {secs:>10.2}  {note}");
    }
    println!("{:<36} {:>10.2}", "total", t_all.elapsed().as_secs_f64());
    println!(
        "peak RSS (VmHWM): {:.0} MB (after the shortlist: {:.0} MB)",
        vm_hwm_mb(),
        hwm_index
    );

    // Ground truth.
    let false_links = edges.iter().filter(|e| e.shared == 0).count();
    let inl: u64 = edges.iter().map(|e| u64::from(e.inliers)).sum();
    let cor: u64 = edges.iter().map(|e| u64::from(e.correct_inliers)).sum();
    let aliased_edges = edges
        .iter()
        .filter(|e| {
            let (x, y) = (rooms[e.a as usize], rooms[e.b as usize]);
            (x.min(y), x.max(y)) == (N1, S3)
        })
        .count();
    let mut yaw: Vec<f64> = edges.iter().filter_map(|e| e.yaw_error_deg).collect();
    yaw.sort_by(f64::total_cmp);
    let mut ratio: Vec<f64> = edges.iter().map(|e| e.similarity).collect();
    ratio.sort_by(f64::total_cmp);
    // Components per room (edges with both ends in the room).
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for e in &edges {
        let (a, b) = (e.a as usize, e.b as usize);
        if rooms[a] == rooms[b] {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            parent[ra] = rb;
        }
    }
    let mut comps = vec![HashSet::new(); nk];
    for i in 0..n {
        let r = find(&mut parent, i);
        comps[rooms[i]].insert(r);
    }
    println!("\nground truth:");
    println!(
        "  false links (edge, no shared landmark): {false_links} of {} edges ({:.2e})",
        edges.len(),
        false_links as f64 / edges.len().max(1) as f64
    );
    println!(
        "  inliers matching the same landmark: {cor} of {inl} ({:.5})",
        cor as f64 / inl.max(1) as f64
    );
    println!("  N1–S3 edges in the shortlist graph: {aliased_edges}");
    println!(
        "  N1×S3 random pairs: appearance-only (≥ 9 ratio-test matches) links {appearance_links}/1000, \
         planar + inlier ratio > 0.05 links {geometric_links}, > 0.2 links {strict_links}; \
         max inlier ratio {alias_max_ratio:.3}"
    );
    println!(
        "  edge inlier ratio: p1 {:.3}, p5 {:.3}, median {:.3}",
        quantile(&ratio, 0.01),
        quantile(&ratio, 0.05),
        quantile(&ratio, 0.5)
    );
    println!(
        "  yaw error: median {:.4}°, p95 {:.4}°, p99 {:.3}°, max {:.2}° ({} edges with a pose)",
        quantile(&yaw, 0.5),
        quantile(&yaw, 0.95),
        quantile(&yaw, 0.99),
        quantile(&yaw, 1.0),
        yaw.len()
    );
    println!(
        "  components within each room: {:?}",
        comps.iter().map(HashSet::len).collect::<Vec<_>>()
    );
    println!("  CDS valid: {valid}; ncut ARI vs rooms: {ari:.3}");
}
