//! Clusterers: normalized cut (Shi & Malik 2000, "Normalized cuts and image segmentation"),
//! recursive two-way and k-way spectral, as the hierarchical-map paper groups images into places.
//!
//! # Conventions
//! - The graph is read as **undirected** from its edge list (`IntoEdgeReferences`): the weight
//!   matrix `W` has `w_ij = w_ji = Σ` of the weights of all edges/arcs between `i` and `j` (parallel
//!   edges add up; a directed graph counts as its symmetrization). Self loops and zero weights are
//!   ignored. The weight is a **similarity** (larger = closer), given by a closure on the edge
//!   reference ([`normalized_cut`]) or, for [`NormalizedCut`], the edge weight itself
//!   (`Copy + Into<f64>`). A negative weight is an
//!   [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter) error, a non-finite one
//!   [`NonFinite`](topomap_traits::ErrorKind::NonFinite).
//! - Labels are indexed by `NodeIndexable::to_index` (length `node_bound`); they are `0..k`, every
//!   label is used, and they are numbered in order of each cluster's lowest node index. Unused
//!   indices (holes of a `StableGraph`) get `u32::MAX`.
//! - `Ncut(A₁..A_k) = Σ_c cut(A_c, V∖A_c) / assoc(A_c, V)` with `assoc(A, V) = Σ_{i∈A} d_i`
//!   ([`ncut_value`]); a cluster with `assoc = 0` (isolated nodes) contributes 0.
//! - Disconnected graphs: every connected component gets its own clusters first (their cut is 0).
//!   With `c` components and `k < c` clusters, the `k − 1` largest components (ties: lowest node)
//!   are clusters and the rest form the last one; with `k ≥ c` the `k − c` extra clusters go where
//!   the spectrum says (k-way: the components owning the smallest non-zero eigenvalues of the whole
//!   `L_sym`, which is the union of the components' spectra; recursive: the cheapest splits).
//!
//! # Methods
//! - **k-way** ([`NcutMode::KWay`], name `"ncut-kway"`): the `k` smallest eigenvectors `Y` of
//!   `L_sym = I − D^-½ W D^-½`, rows normalized to unit length (Ng, Jordan & Weiss 2001), k-means
//!   with k-means++ seeding (on a seeded sample of 2048 rows for larger graphs, then every row
//!   assigned to the nearest centre), [`NcutParams::restarts`] seeded runs, the partition of least
//!   Ncut kept.
//! - **recursive** ([`NcutMode::Recursive`], name `"ncut-recursive"`): Shi–Malik bisection. For a
//!   cluster, the second generalized eigenvector `x = D^-½ y₂` of its induced subgraph is sorted and
//!   the split point minimizing the two-way Ncut of the subgraph is taken (an exact sweep over all
//!   `n − 1` thresholds). Starting from the components, the cluster whose split increases the total
//!   Ncut of the graph least is split, until `k` clusters.
//! - **Eigenvectors**: never a dense `n × n` decomposition above a few hundred nodes. The solver
//!   (`multilevel`) is multiscale in the manner of ACE (Koren, Carmel & Harel 2002): heavy-edge
//!   matching with the normalized-cut weight (Graclus) coarsens the graph to ≤ 300 nodes, the
//!   coarsest pencil `(L, M)` is solved densely, and every finer level is refined by Chebyshev-
//!   filtered subspace iteration (Zhou & Saad 2007, degree 8; 1 sweep per level for k-way blocks,
//!   2 per coarse level for the Fiedler vectors of the recursive mode) with `M`-orthonormal
//!   Rayleigh–Ritz. Graphs that do not coarsen (e.g. stars) fall back to
//!   shift-invert block Krylov on faer's sparse Cholesky of `L_sym + σI` (`eigen`). The clustering
//!   quality does not need converged eigenvectors: the k-way labels are polished by a greedy
//!   Ncut refinement (below), and the solver reaches residuals ≤ 1e-9 when asked (tests).
//! - **Refinement** (k-way): after k-means, nodes are moved greedily to the neighbouring cluster
//!   that lowers the Ncut most (never emptying a cluster), up to 8 passes over the nodes.
//! - **Automatic k** ([`ClusterCount::Auto`], both modes): the eigengap rule [`eigengap_k`] on the
//!   `max_k + 1` smallest eigenvalues of the whole graph's `L_sym`. The recursive mode can instead
//!   stop by Shi & Malik's Ncut threshold ([`NcutParams::split_threshold`]).
//! - New images: [`assign_by_vote`].
//!
//! Deterministic: the same graph and seed give bit-identical labels for any rayon thread count.
//!
//! ```
//! use petgraph::graph::UnGraph;
//! use topomap_graph::cluster::NormalizedCut;
//! use topomap_traits::{ClusterCount, Clusterer};
//! // Two triangles joined by a weak edge.
//! let g = UnGraph::<(), f64>::from_edges([
//!     (0u32, 1, 1.0), (1, 2, 1.0), (0, 2, 1.0),
//!     (3, 4, 1.0), (4, 5, 1.0), (3, 5, 1.0),
//!     (2, 3, 0.01),
//! ]);
//! let c = NormalizedCut::kway().cluster(&g, ClusterCount::Fixed(2), 7).unwrap();
//! assert_eq!(c.labels, vec![0, 0, 0, 1, 1, 1]);
//! let auto = NormalizedCut::recursive().cluster(&g, ClusterCount::Auto, 7).unwrap();
//! assert_eq!(auto.k, 2);
//! ```

mod eigen;
mod kmeans;
mod multilevel;
mod wgraph;

use petgraph::visit::{Data, EdgeRef, IntoEdgeReferences, IntoNodeIdentifiers, NodeIndexable};
use topomap_traits::{ClusterCount, Clusterer, Clustering, Error, Result};

use wgraph::{WGraph, read_graph};

/// Which normalized-cut algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NcutMode {
    /// Shi–Malik recursive two-way cuts.
    Recursive,
    /// k-way spectral clustering (k eigenvectors, k-means).
    KWay,
}

/// Parameters of [`normalized_cut`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NcutParams {
    /// Largest `k` considered by [`ClusterCount::Auto`] (default 16).
    pub max_k: usize,
    /// Seeded k-means runs of the k-way mode; the one of least Ncut is kept (default 2).
    pub restarts: usize,
    /// Stopping rule of the recursive mode for [`ClusterCount::Auto`] instead of the eigengap
    /// (default `None` = eigengap). With `Some(t)`, the stopping rule of Shi & Malik's (2000) grouping
    /// algorithm (recursively split while the Ncut is below a prespecified value):
    /// starting from the connected components, the cluster whose best two-way cut has the least
    /// Ncut *of its own subgraph* (`cut/assoc(A) + cut/assoc(B)` within the cluster, in `[0, 2]`)
    /// is split while that value is below `t`, up to [`NcutParams::max_k`] clusters (more
    /// components than `max_k` are merged as for `Fixed(max_k)`). No eigenvalues of the whole
    /// graph are computed. Ignored by the k-way mode and by [`ClusterCount::Fixed`].
    /// `t` must be finite and positive
    /// ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)). See
    /// [`DEFAULT_SPLIT_THRESHOLD`] for a starting value.
    pub split_threshold: Option<f64>,
}

/// A starting value for [`NcutParams::split_threshold`]: splits whose two-way Ncut within the
/// cluster is below 0.005 are accepted. Tuned on the planted rooms graphs of
/// `topomap_conformance::rooms` (default parameters, 1000–5000 nodes, 2–12 rooms): cuts along
/// room boundaries score about 1e-4, cuts through a room 0.02–0.1, and every threshold in
/// `[0.003, 0.01]` recovered all rooms. The within-cluster Ncut of a cut through a homogeneous
/// region shrinks with its size (≈ 1/√n for geometric graphs), so very large uniform clusters may
/// need a smaller value.
pub const DEFAULT_SPLIT_THRESHOLD: f64 = 0.005;

impl Default for NcutParams {
    fn default() -> Self {
        NcutParams {
            max_k: 16,
            restarts: 2,
            split_threshold: None,
        }
    }
}

/// Relative floor of the eigengap rule (see [`eigengap_k`]).
pub const EIGENGAP_FLOOR: f64 = 1e-2;

/// Eigenvalues at or below this are treated as zero (one per connected component).
const ZERO_EIGENVALUE: f64 = 1e-12;

/// The number of clusters by the eigengap rule.
///
/// `values` are the smallest eigenvalues `λ₁ ≤ … ≤ λ_m` of `L_sym` (for the default clusterers,
/// `m = min(max_k + 1, n)`). The rule returns the `k ∈ 1..=min(max_k, m − 1)` maximizing the
/// *relative* gap `λ_{k+1} / max(λ_k, ρ λ_m)` with `ρ =` [`EIGENGAP_FLOOR`] (the floor keeps the
/// ratio finite for the zero eigenvalues and stops tiny eigenvalues, which are pure noise next to
/// the bulk of the spectrum, from producing huge ratios). Ties go to the smaller `k`. Returns 1 for
/// `m ≤ 1`, and the number of zero eigenvalues when all `m` are zero.
pub fn eigengap_k(values: &[f64], max_k: usize) -> usize {
    let m = values.len();
    if m <= 1 || max_k <= 1 {
        return 1;
    }
    let top = values[m - 1];
    if !(top > ZERO_EIGENVALUE) {
        return m.min(max_k);
    }
    let floor = (EIGENGAP_FLOOR * top).max(ZERO_EIGENVALUE);
    let mut best = (1usize, f64::NEG_INFINITY);
    for k in 1..=max_k.min(m - 1) {
        let r = values[k] / values[k - 1].max(floor);
        if r > best.1 {
            best = (k, r);
        }
    }
    best.0
}

/// The normalized cut `Σ_c cut(A_c, V∖A_c) / assoc(A_c, V)` of the partition `labels` (indexed by
/// `to_index`, length `node_bound`; `u32::MAX` marks a skipped node, which lies outside every
/// cluster: its edges to clustered nodes count as cut), with the graph read as in the
/// module conventions and the edge weight `weight(e)`.
///
/// Errors: `labels.len() != node_bound` or a label `≥ node_bound` other than `u32::MAX`
/// ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)); negative or non-finite
/// weights. O(m + n).
pub fn ncut_value<G, F>(graph: G, weight: F, labels: &[u32]) -> Result<f64>
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
    F: FnMut(G::EdgeRef) -> f64,
{
    let (g, _) = read_graph(graph, weight)?;
    if labels.len() != g.n {
        return Err(Error::invalid(format!(
            "ncut_value: {} labels for node bound {}",
            labels.len(),
            g.n
        )));
    }
    if let Some(&l) = labels.iter().find(|&&l| l != u32::MAX && l as usize >= g.n) {
        return Err(Error::invalid(format!(
            "ncut_value: label {l} is not below the node bound {}",
            g.n
        )));
    }
    Ok(ncut_of(&g, labels))
}

/// Ncut of `labels` on `g` (labels `u32::MAX` skipped).
fn ncut_of(g: &WGraph, labels: &[u32]) -> f64 {
    let k = labels
        .iter()
        .filter(|&&l| l != u32::MAX)
        .map(|&l| l as usize + 1)
        .max()
        .unwrap_or(0);
    let mut cut = vec![0.0f64; k];
    let mut vol = vec![0.0f64; k];
    for u in 0..g.n {
        let l = labels[u];
        if l == u32::MAX {
            continue;
        }
        vol[l as usize] += g.deg[u];
        let (nb, ws) = g.row(u);
        for (&v, &w) in nb.iter().zip(ws) {
            if labels[v as usize] != l {
                cut[l as usize] += w;
            }
        }
    }
    cut.iter()
        .zip(&vol)
        .map(|(&c, &v)| if v > 0.0 { c / v } else { 0.0 })
        .sum()
}

/// Cluster of a new image by majority vote of the clusters of the images it links to.
///
/// `links` are `(node index, weight)` pairs (node index as in `labels`); each link votes for the
/// label of its node with its weight (pass weight 1 for an unweighted vote). Links to indices out
/// of range, to nodes labelled `u32::MAX`, and with non-finite or non-positive weights are
/// ignored. Ties go to the lowest label. `None` when no link counts.
///
/// ```
/// use topomap_graph::cluster::assign_by_vote;
/// let labels = [0, 0, 1, 1, 2];
/// assert_eq!(assign_by_vote(&labels, &[(0, 1.0), (2, 1.0), (3, 1.0)]), Some(1));
/// assert_eq!(assign_by_vote(&labels, &[(0, 1.0), (2, 1.0)]), Some(0)); // tie → lowest
/// assert_eq!(assign_by_vote(&labels, &[]), None);
/// ```
pub fn assign_by_vote(labels: &[u32], links: &[(usize, f64)]) -> Option<u32> {
    let mut votes: Vec<(u32, f64)> = Vec::new();
    for &(i, w) in links {
        let Some(&l) = labels.get(i) else { continue };
        if l == u32::MAX || !(w > 0.0) || !w.is_finite() {
            continue;
        }
        match votes.iter_mut().find(|v| v.0 == l) {
            Some(v) => v.1 += w,
            None => votes.push((l, w)),
        }
    }
    let mut best: Option<(u32, f64)> = None;
    for (l, w) in votes {
        best = match best {
            Some((bl, bw)) if bw > w || (bw == w && bl < l) => Some((bl, bw)),
            _ => Some((l, w)),
        };
    }
    best.map(|b| b.0)
}

/// The adjusted Rand index (Hubert & Arabie 1985) of two labellings of the same nodes: 1 for
/// identical partitions (whatever the label names), ≈ 0 in expectation for independent random
/// ones, negative when worse than chance; two partitions that are both all-in-one (or both all
/// singletons) score 1. Used to compare clusters with ground-truth rooms.
///
/// Errors: labellings of different lengths ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
///
/// ```
/// use topomap_graph::cluster::adjusted_rand_index;
/// assert_eq!(adjusted_rand_index(&[0, 0, 1, 1], &[5, 5, 2, 2]).unwrap(), 1.0);
/// assert!(adjusted_rand_index(&[0, 0, 1, 1], &[0, 1, 0, 1]).unwrap() < 0.0);
/// assert!(adjusted_rand_index(&[0, 1], &[0]).is_err());
/// ```
pub fn adjusted_rand_index(a: &[u32], b: &[u32]) -> Result<f64> {
    if a.len() != b.len() {
        return Err(Error::invalid(format!(
            "adjusted_rand_index: labellings of {} and {} nodes",
            a.len(),
            b.len()
        )));
    }
    let n = a.len();
    if n < 2 {
        return Ok(1.0);
    }
    let c2 = |x: usize| (x * x.saturating_sub(1) / 2) as f64;
    // Sum of C(count, 2) over the runs of equal values of a sorted list.
    fn runs<T: Ord + Copy>(mut v: Vec<T>, c2: impl Fn(usize) -> f64) -> f64 {
        v.sort_unstable();
        v.chunk_by(|x, y| x == y).map(|r| c2(r.len())).sum()
    }
    let sum_ij = runs(a.iter().copied().zip(b.iter().copied()).collect(), c2);
    let (sa, sb) = (runs(a.to_vec(), c2), runs(b.to_vec(), c2));
    let expected = sa * sb / c2(n);
    let max = 0.5 * (sa + sb);
    if (max - expected).abs() < 1e-12 {
        return Ok(1.0);
    }
    Ok((sum_ij - expected) / (max - expected))
}

/// Normalized-cut clustering of `graph` with edge similarity `weight(e)` (see the module docs for
/// conventions, the two modes and the automatic `k`).
///
/// Errors: `Fixed(k)` with `k = 0` on a non-empty graph or `k` > number of nodes
/// ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)); negative / non-finite
/// weights; `params.restarts == 0`, `params.max_k == 0`, or a `split_threshold` that is not
/// finite and positive; eigen-solver failure
/// ([`Degenerate`](topomap_traits::ErrorKind::Degenerate)). The empty graph gives `k = 0`.
///
/// Complexity: O(m · (k + 2)) per sparse product, 9 products per level (8 fused Chebyshev steps
/// and one Rayleigh–Ritz product) on the finest and on each coarser (halving) level; k-means `O(restarts · iters · n k²)`; refinement
/// `O(passes · m)`. About 0.4 s single-threaded for k-way with k = 8 on a 100 000-node random
/// geometric graph of mean degree 24.
pub fn normalized_cut<G, F>(
    graph: G,
    weight: F,
    mode: NcutMode,
    count: ClusterCount,
    params: &NcutParams,
    seed: u64,
) -> Result<Clustering>
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
    F: FnMut(G::EdgeRef) -> f64,
{
    if params.restarts == 0 || params.max_k == 0 {
        return Err(Error::invalid(
            "ncut: restarts and max_k must be at least 1",
        ));
    }
    if let Some(t) = params.split_threshold
        && !(t > 0.0 && t.is_finite())
    {
        return Err(Error::invalid(format!(
            "ncut: split_threshold must be finite and positive, got {t}"
        )));
    }
    let (g, present) = read_graph(graph, weight)?;
    let nodes: Vec<u32> = (0..g.n as u32).filter(|&u| present[u as usize]).collect();
    let np = nodes.len();
    if let ClusterCount::Fixed(k) = count
        && (k > np || (k == 0 && np > 0))
    {
        return Err(Error::invalid(format!(
            "ncut: {k} clusters requested of a graph with {np} nodes"
        )));
    }
    if np == 0 {
        return Ok(Clustering {
            labels: vec![u32::MAX; g.n],
            k: 0,
            ncut: 0.0,
        });
    }
    let comps = Components::new(&g, &nodes);
    let mut spectra: Vec<Option<eigen::Eigs>> = vec![None; comps.list.len()];
    let threshold = match (mode, count, params.split_threshold) {
        (NcutMode::Recursive, ClusterCount::Auto, Some(t)) => Some(t),
        _ => None,
    };
    let k = match count {
        ClusterCount::Fixed(k) => k,
        ClusterCount::Auto if threshold.is_some() => params.max_k.min(np),
        ClusterCount::Auto => {
            let want = (params.max_k + 1).min(np);
            let mut all: Vec<f64> = Vec::new();
            for (c, members) in comps.list.iter().enumerate() {
                if all.len() >= want && members.len() == 1 {
                    all.push(0.0);
                    continue;
                }
                let p = want.min(members.len());
                let e = comps.eigs(&g, c, p, seed)?;
                all.extend_from_slice(&e.values);
                spectra[c] = Some(e);
            }
            all.sort_by(f64::total_cmp);
            all.truncate(want);
            eigengap_k(&all, params.max_k).max(1).min(np)
        }
    };
    let mut labels = vec![u32::MAX; g.n];
    let c = comps.list.len();
    let mut k = k;
    if k <= c {
        // Whole components: the k − 1 largest, the rest together.
        for (rank, &ci) in comps.by_size.iter().enumerate() {
            let l = rank.min(k - 1) as u32;
            for &u in &comps.list[ci] {
                labels[u as usize] = l;
            }
        }
    } else {
        match mode {
            NcutMode::KWay => kway(&g, &comps, &mut spectra, k, params, seed, &mut labels)?,
            NcutMode::Recursive => {
                let stop = match threshold {
                    Some(t) => Stop::Threshold { max_k: k, t },
                    None => Stop::Count(k),
                };
                k = recursive(&g, &comps, stop, seed, &mut labels)?;
            }
        }
    }
    canonical_labels(&mut labels);
    let ncut = ncut_of(&g, &labels);
    Ok(Clustering { labels, k, ncut })
}

/// Relabels clusters in order of their lowest node index.
fn canonical_labels(labels: &mut [u32]) {
    let mut map: Vec<u32> = Vec::new();
    let mut next = 0u32;
    for l in labels.iter_mut() {
        if *l == u32::MAX {
            continue;
        }
        let i = *l as usize;
        if map.len() <= i {
            map.resize(i + 1, u32::MAX);
        }
        if map[i] == u32::MAX {
            map[i] = next;
            next += 1;
        }
        *l = map[i];
    }
}

/// Connected components of the present nodes.
struct Components {
    /// Members of each component (ascending), components in order of lowest member.
    list: Vec<Vec<u32>>,
    /// Component indices by decreasing size (ties: lowest member first).
    by_size: Vec<usize>,
}

impl Components {
    fn new(g: &WGraph, nodes: &[u32]) -> Components {
        let (comp, _) = g.components();
        let mut id = vec![u32::MAX; comp.len().max(1)];
        let mut list: Vec<Vec<u32>> = Vec::new();
        for &u in nodes {
            let c = comp[u as usize] as usize;
            if id[c] == u32::MAX {
                id[c] = list.len() as u32;
                list.push(Vec::new());
            }
            list[id[c] as usize].push(u);
        }
        let mut by_size: Vec<usize> = (0..list.len()).collect();
        by_size.sort_by_key(|&c| std::cmp::Reverse(list[c].len()));
        Components { list, by_size }
    }

    /// The `p` smallest eigenpairs of component `c`'s `L_sym` (`p ≤` its size).
    fn eigs(&self, g: &WGraph, c: usize, p: usize, seed: u64) -> Result<eigen::Eigs> {
        let members = &self.list[c];
        if members.len() == 1 {
            return Ok(eigen::Eigs {
                values: vec![0.0],
                vectors: faer::Mat::from_fn(1, 1, |_, _| 1.0),
            });
        }
        if members.len() == g.n {
            return multilevel::smallest(g, p, seed, None);
        }
        let mut local = vec![u32::MAX; g.n];
        let sub = g.induced(members, &mut local);
        multilevel::smallest(&sub, p, seed, None)
    }
}

/// k-way spectral clustering with `k > c` clusters (module docs).
fn kway(
    g: &WGraph,
    comps: &Components,
    spectra: &mut [Option<eigen::Eigs>],
    k: usize,
    params: &NcutParams,
    seed: u64,
    labels: &mut [u32],
) -> Result<()> {
    let c = comps.list.len();
    let extra = k - c;
    // Spectra with at least min(extra + 1, size) eigenpairs.
    for (ci, spectrum) in spectra.iter_mut().enumerate() {
        let p = (extra + 1).min(comps.list[ci].len());
        let enough = spectrum.as_ref().is_some_and(|e| e.values.len() >= p);
        if !enough {
            *spectrum = Some(comps.eigs(g, ci, p, seed)?);
        }
    }
    // The `extra` smallest non-trivial eigenvalues over all components.
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    for (ci, e) in spectra.iter().enumerate() {
        if let Some(e) = e {
            let p = (extra + 1).min(comps.list[ci].len());
            for j in 1..p.min(e.values.len()) {
                cand.push((e.values[j], ci, j));
            }
        }
    }
    cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut kc = vec![1usize; c];
    for &(_, ci, _) in cand.iter().take(extra) {
        kc[ci] += 1;
    }
    let mut next = 0u32;
    let mut local = vec![u32::MAX; g.n];
    for ci in 0..c {
        let members = &comps.list[ci];
        if kc[ci] == 1 {
            for &u in members {
                labels[u as usize] = next;
            }
            next += 1;
            continue;
        }
        let kk = kc[ci];
        let e = spectra[ci]
            .as_ref()
            .ok_or_else(|| Error::degenerate("ncut: missing spectrum"))?;
        let owned;
        let sub = if members.len() == g.n {
            g
        } else {
            owned = g.induced(members, &mut local);
            &owned
        };
        let sub_labels = kway_component(sub, e, kk, params, seed ^ ((ci as u64) << 32));
        for (i, &u) in members.iter().enumerate() {
            labels[u as usize] = next + sub_labels[i];
        }
        next += kk as u32;
    }
    Ok(())
}

/// k-means on the row-normalized first `kk` eigenvectors of a connected component.
fn kway_component(
    sub: &WGraph,
    e: &eigen::Eigs,
    kk: usize,
    params: &NcutParams,
    seed: u64,
) -> Vec<u32> {
    let n = sub.n;
    let mut pts = vec![0.0f64; n * kk];
    for j in 0..kk {
        let col = e.vectors.col_as_slice(j);
        for i in 0..n {
            pts[i * kk + j] = col[i];
        }
    }
    for row in pts.chunks_mut(kk) {
        let norm = row.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 0.0 {
            row.iter_mut().for_each(|x| *x /= norm);
        }
    }
    let mut best: Option<(f64, Vec<u32>)> = None;
    for r in 0..params.restarts {
        let l = kmeans::kmeans_sampled(
            &pts,
            kk,
            kk,
            seed.wrapping_add(0x9E37_79B9 * (r as u64 + 1)),
        );
        let v = ncut_of(sub, &l);
        if best.as_ref().is_none_or(|b| v < b.0) {
            best = Some((v, l));
        }
    }
    let mut labels = best.map(|b| b.1).unwrap_or_else(|| vec![0; n]);
    refine(sub, &mut labels, kk, REFINE_PASSES);
    labels
}

/// Passes of the greedy Ncut refinement after k-means.
const REFINE_PASSES: usize = 8;

/// Greedy local refinement of the Ncut of `labels` (labels `0..k`, all used): sweeps over the
/// nodes in index order, moving a node to the neighbouring cluster that lowers
/// `Σ cut/assoc` most (never emptying a cluster), until a pass moves nothing or `passes` ran.
/// Deterministic; O(passes · m).
fn refine(g: &WGraph, labels: &mut [u32], k: usize, passes: usize) {
    let mut cut = vec![0.0f64; k];
    let mut vol = vec![0.0f64; k];
    let mut size = vec![0usize; k];
    for u in 0..g.n {
        let l = labels[u] as usize;
        vol[l] += g.deg[u];
        size[l] += 1;
        let (nb, ws) = g.row(u);
        for (&v, &w) in nb.iter().zip(ws) {
            if labels[v as usize] as usize != l {
                cut[l] += w;
            }
        }
    }
    let mut to: Vec<(usize, f64)> = Vec::new();
    // `open[u]` is false only when every neighbour of `u` is known to share its label (then `u`
    // has no move and is skipped without scanning its row; moves reopen the mover and its
    // neighbours, so the result is the same as scanning every node).
    let mut open = vec![true; g.n];
    for _ in 0..passes {
        let mut moved = 0usize;
        for u in 0..g.n {
            if !open[u] {
                continue;
            }
            let l = labels[u] as usize;
            if size[l] <= 1 {
                continue;
            }
            to.clear();
            let (nb, ws) = g.row(u);
            for (&v, &w) in nb.iter().zip(ws) {
                let c = labels[v as usize] as usize;
                match to.iter_mut().find(|t| t.0 == c) {
                    Some(t) => t.1 += w,
                    None => to.push((c, w)),
                }
            }
            if to.len() < 2 && to.first().is_none_or(|t| t.0 == l) {
                open[u] = false;
                continue;
            }
            let d = g.deg[u];
            let wl = to.iter().find(|t| t.0 == l).map_or(0.0, |t| t.1);
            if !(vol[l] - d > 0.0) {
                continue;
            }
            let old_l = cut[l] / vol[l];
            let new_l = (cut[l] - d + 2.0 * wl) / (vol[l] - d);
            let mut best = (-1e-14 * (old_l + 1e-300), usize::MAX);
            for &(c, wc) in &to {
                if c == l {
                    continue;
                }
                let old_c = if vol[c] > 0.0 { cut[c] / vol[c] } else { 0.0 };
                let new_c = (cut[c] + d - 2.0 * wc) / (vol[c] + d);
                let delta = new_l - old_l + new_c - old_c;
                if delta < best.0 {
                    best = (delta, c);
                }
            }
            if best.1 != usize::MAX {
                let c = best.1;
                let wc = to.iter().find(|t| t.0 == c).map_or(0.0, |t| t.1);
                cut[l] += 2.0 * wl - d;
                vol[l] -= d;
                size[l] -= 1;
                cut[c] += d - 2.0 * wc;
                vol[c] += d;
                size[c] += 1;
                labels[u] = c as u32;
                for &v in nb {
                    open[v as usize] = true;
                }
                moved += 1;
            }
        }
        if moved == 0 {
            break;
        }
    }
}

/// A leaf of the recursive bisection and its best split.
struct Leaf {
    /// Members (ascending global indices).
    members: Vec<u32>,
    /// Best split (`None` for a single node).
    split: Option<Split>,
}

/// A Shi–Malik two-way split of a cluster.
struct Split {
    /// Members going to the first side.
    side: Vec<bool>,
    /// Increase of the total Ncut of the graph.
    delta: f64,
    /// Two-way Ncut of the split within the cluster's induced subgraph (0 when disconnected).
    within: f64,
}

/// When the recursive bisection stops.
#[derive(Debug, Clone, Copy)]
enum Stop {
    /// Exactly this many clusters (more than the components); the cheapest split by the
    /// increase of the total Ncut first.
    Count(usize),
    /// The split of least within-cluster two-way Ncut first, while it is below `t`, at most
    /// `max_k` clusters.
    Threshold { max_k: usize, t: f64 },
}

/// Shi–Malik recursive bisection (module docs) from the components; returns the number of
/// clusters.
fn recursive(
    g: &WGraph,
    comps: &Components,
    stop: Stop,
    seed: u64,
    labels: &mut [u32],
) -> Result<usize> {
    let mut local = vec![u32::MAX; g.n];
    let mut leaves: Vec<Leaf> = Vec::new();
    for members in &comps.list {
        leaves.push(Leaf {
            members: members.clone(),
            split: None,
        });
    }
    for leaf in leaves.iter_mut() {
        leaf.split = best_split(g, &leaf.members, &mut local, seed)?;
    }
    let limit = match stop {
        Stop::Count(k) => k,
        Stop::Threshold { max_k, .. } => max_k,
    };
    while leaves.len() < limit {
        // Count: the leaf whose split increases the total Ncut least; threshold: the leaf whose
        // split has the least within-cluster Ncut (ties: first leaf).
        let mut pick: Option<(usize, f64)> = None;
        for (i, leaf) in leaves.iter().enumerate() {
            if let Some(sp) = &leaf.split {
                let key = match stop {
                    Stop::Count(_) => sp.delta,
                    Stop::Threshold { .. } => sp.within,
                };
                if pick.is_none_or(|p| key < p.1) {
                    pick = Some((i, key));
                }
            }
        }
        let i = match (pick, stop) {
            (Some((i, v)), Stop::Threshold { t, .. }) if v < t => i,
            (Some(_), Stop::Threshold { .. }) | (None, Stop::Threshold { .. }) => break,
            (Some((i, _)), Stop::Count(_)) => i,
            (None, Stop::Count(_)) => {
                return Err(Error::degenerate("ncut: no cluster left to split"));
            }
        };
        let leaf = leaves.swap_remove(i);
        let Some(Split { side, .. }) = leaf.split else {
            return Err(Error::degenerate("ncut: missing split"));
        };
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (j, &u) in leaf.members.iter().enumerate() {
            if side[j] { a.push(u) } else { b.push(u) }
        }
        for members in [a, b] {
            let split = best_split(g, &members, &mut local, seed)?;
            leaves.push(Leaf { members, split });
        }
    }
    for (l, leaf) in leaves.iter().enumerate() {
        for &u in &leaf.members {
            labels[u as usize] = l as u32;
        }
    }
    Ok(leaves.len())
}

/// The best Shi–Malik split of the cluster `members`; `None` for a single node.
fn best_split(g: &WGraph, members: &[u32], local: &mut [u32], seed: u64) -> Result<Option<Split>> {
    let n = members.len();
    if n < 2 {
        return Ok(None);
    }
    let sub = g.induced(members, local);
    let (comp, nc) = sub.components();
    let (side, within): (Vec<bool>, f64) = if nc > 1 {
        // Disconnected: the largest component (ties: lowest) against the rest (cut 0).
        let mut size = vec![0usize; nc];
        for &c in &comp {
            size[c as usize] += 1;
        }
        let mut big = 0;
        for c in 1..nc {
            if size[c] > size[big] {
                big = c;
            }
        }
        (comp.iter().map(|&c| c as usize == big).collect(), 0.0)
    } else {
        let e = multilevel::smallest(&sub, 2, seed, None)?;
        let y = e.vectors.col_as_slice(1);
        let x: Vec<f64> = y.iter().zip(&sub.deg).map(|(v, d)| v / d.sqrt()).collect();
        sweep(&sub, &x)
    };
    // Increase of the global Ncut: terms of the two halves minus the term of the whole.
    for (j, &u) in members.iter().enumerate() {
        local[u as usize] = if side[j] { 0 } else { 1 };
    }
    let (mut cut, mut vol) = ([0.0f64; 3], [0.0f64; 3]);
    for &u in members {
        let s = local[u as usize] as usize;
        vol[s] += g.deg[u as usize];
        let (nb, ws) = g.row(u as usize);
        for (&v, &w) in nb.iter().zip(ws) {
            let t = local[v as usize];
            if t != s as u32 {
                cut[s] += w;
                if t == u32::MAX {
                    cut[2] += w;
                }
            }
        }
    }
    for &u in members {
        local[u as usize] = u32::MAX;
    }
    let term = |c: f64, v: f64| if v > 0.0 { c / v } else { 0.0 };
    let delta = term(cut[0], vol[0]) + term(cut[1], vol[1]) - term(cut[2], vol[0] + vol[1]);
    Ok(Some(Split {
        side,
        delta,
        within,
    }))
}

/// Shi–Malik split point: sort by `x`, take the prefix minimizing the two-way Ncut of `sub`
/// (`cut/vol(A) + cut/vol(B)`), ties at the first; both sides non-empty. Returns the sides and
/// that Ncut.
fn sweep(sub: &WGraph, x: &[f64]) -> (Vec<bool>, f64) {
    let n = sub.n;
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by(|&a, &b| x[a as usize].total_cmp(&x[b as usize]).then(a.cmp(&b)));
    let total: f64 = sub.deg.iter().sum();
    let mut in_a = vec![false; n];
    let (mut cut, mut vol) = (0.0f64, 0.0f64);
    let mut best = (f64::INFINITY, 1usize);
    for (i, &u) in order.iter().enumerate().take(n - 1) {
        let (nb, ws) = sub.row(u as usize);
        for (&v, &w) in nb.iter().zip(ws) {
            if in_a[v as usize] { cut -= w } else { cut += w }
        }
        in_a[u as usize] = true;
        vol += sub.deg[u as usize];
        let rest = total - vol;
        let val = if vol > 0.0 && rest > 0.0 {
            cut / vol + cut / rest
        } else {
            f64::INFINITY
        };
        if val < best.0 {
            best = (val, i + 1);
        }
    }
    let mut side = vec![false; n];
    for &u in order.iter().take(best.1) {
        side[u as usize] = true;
    }
    (side, best.0)
}

/// The normalized-cut clusterer ([`Clusterer`]) over graphs whose edge weight is the similarity
/// (`Copy + Into<f64>`); see [`normalized_cut`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalizedCut {
    /// Recursive or k-way.
    pub mode: NcutMode,
    /// Automatic-k range and k-means restarts.
    pub params: NcutParams,
}

impl NormalizedCut {
    /// Recursive Shi–Malik cuts (`"ncut-recursive"`), default parameters.
    pub fn recursive() -> Self {
        NormalizedCut {
            mode: NcutMode::Recursive,
            params: NcutParams::default(),
        }
    }

    /// k-way spectral clustering (`"ncut-kway"`), default parameters.
    pub fn kway() -> Self {
        NormalizedCut {
            mode: NcutMode::KWay,
            params: NcutParams::default(),
        }
    }
}

impl<G, W> Clusterer<G> for NormalizedCut
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable + Data<EdgeWeight = W>,
    W: Copy + Into<f64>,
{
    fn name(&self) -> &str {
        match self.mode {
            NcutMode::Recursive => "ncut-recursive",
            NcutMode::KWay => "ncut-kway",
        }
    }

    fn cluster(&self, graph: G, count: ClusterCount, seed: u64) -> Result<Clustering> {
        normalized_cut(
            graph,
            |e: G::EdgeRef| (*e.weight()).into(),
            self.mode,
            count,
            &self.params,
            seed,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use petgraph::graph::UnGraph;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn ari_of_identical_and_permuted_partitions_is_one() {
        let a = [0, 0, 1, 1, 2, 2, 2];
        assert!((adjusted_rand_index(&a, &a).unwrap() - 1.0).abs() < 1e-12);
        let b = [5, 5, 0, 0, 1, 1, 1];
        assert!((adjusted_rand_index(&a, &b).unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ari_of_random_labellings_is_near_zero() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a: Vec<u32> = (0..5000).map(|_| rng.random_range(0..6)).collect();
        let b: Vec<u32> = (0..5000).map(|_| rng.random_range(0..6)).collect();
        let v = adjusted_rand_index(&a, &b).unwrap();
        assert!(v.abs() < 0.02, "{v}");
    }

    #[test]
    fn ari_of_a_coarser_partition_is_between() {
        let a = [0, 0, 1, 1, 2, 2, 3, 3];
        let b = [0, 0, 0, 0, 1, 1, 1, 1];
        let v = adjusted_rand_index(&a, &b).unwrap();
        assert!(v > 0.0 && v < 1.0, "{v}");
    }

    fn id(e: petgraph::graph::EdgeReference<'_, f64>) -> f64 {
        *e.weight()
    }

    /// `k` cliques of `size` nodes (weight 1), cliques `i` and `i + 1` joined by one edge of
    /// weight `bridge` (none when 0).
    fn cliques(k: usize, size: usize, bridge: f64) -> UnGraph<(), f64> {
        let mut edges = Vec::new();
        for c in 0..k {
            let base = (c * size) as u32;
            for i in 0..size as u32 {
                for j in i + 1..size as u32 {
                    edges.push((base + i, base + j, 1.0));
                }
            }
            if bridge > 0.0 && c + 1 < k {
                edges.push((base + size as u32 - 1, base + size as u32, bridge));
            }
        }
        let mut g = UnGraph::<(), f64>::from_edges(edges);
        while g.node_count() < k * size {
            g.add_node(());
        }
        g
    }

    /// Planted clusters: `k` random geometric blobs of `size` nodes (kept connected by a chain
    /// `i – i+1` inside each blob), three weak links between consecutive blobs.
    fn blobs(k: usize, size: usize, seed: u64) -> UnGraph<(), f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut g = UnGraph::<(), f64>::default();
        let mut pts = Vec::new();
        for _ in 0..k * size {
            g.add_node(());
            pts.push((rng.random::<f64>(), rng.random::<f64>()));
        }
        let r = (12.0 / (std::f64::consts::PI * size as f64)).sqrt();
        for c in 0..k {
            for i in c * size..(c + 1) * size {
                for j in i + 1..(c + 1) * size {
                    let d = (pts[i].0 - pts[j].0).hypot(pts[i].1 - pts[j].1);
                    if d < r || j == i + 1 {
                        let w = (-2.0 * d * d / (r * r)).exp().max(0.1);
                        g.add_edge((i as u32).into(), (j as u32).into(), w);
                    }
                }
            }
            if c + 1 < k {
                for t in 0..3 {
                    let a = c * size + rng.random_range(0..size);
                    let b = (c + 1) * size + rng.random_range(0..size);
                    let _ = t;
                    g.add_edge((a as u32).into(), (b as u32).into(), 0.05);
                }
            }
        }
        g
    }

    fn both() -> [NormalizedCut; 2] {
        [NormalizedCut::kway(), NormalizedCut::recursive()]
    }

    #[test]
    fn two_cliques_joined_by_a_weak_edge_are_split() {
        let g = cliques(2, 6, 0.01);
        for c in both() {
            let r = c.cluster(&g, ClusterCount::Fixed(2), 1).unwrap();
            assert_eq!(r.labels, [vec![0; 6], vec![1; 6]].concat(), "{:?}", c.mode);
            assert_eq!(r.k, 2);
            // One cut edge of weight 0.01; each clique has volume 6·5 + 0.01.
            let want = 2.0 * 0.01 / 30.01;
            assert!((r.ncut - want).abs() < 1e-12, "{}", r.ncut);
        }
    }

    #[test]
    fn disconnected_cliques_are_exactly_the_clusters() {
        let g = cliques(5, 4, 0.0);
        for c in both() {
            for count in [ClusterCount::Fixed(5), ClusterCount::Auto] {
                let r = c.cluster(&g, count, 3).unwrap();
                let want: Vec<u32> = (0..20).map(|i| i / 4).collect();
                assert_eq!(r.labels, want, "{:?} {count:?}", c.mode);
                assert_eq!(r.k, 5);
                assert_eq!(r.ncut, 0.0);
            }
        }
    }

    #[test]
    fn fewer_clusters_than_components_merges_the_smallest() {
        let mut g = cliques(3, 4, 0.0);
        g.add_node(()); // isolated node 12
        let r = NormalizedCut::kway()
            .cluster(&g, ClusterCount::Fixed(2), 0)
            .unwrap();
        assert_eq!(r.k, 2);
        assert_eq!(r.ncut, 0.0);
        assert_eq!(&r.labels[0..4], &[0; 4]);
        assert!(r.labels[4..].iter().all(|&l| l == 1));
    }

    #[test]
    fn more_clusters_than_components_splits_the_big_component() {
        // Two 4-cliques joined weakly (component 1) and an isolated node (component 2).
        let mut g = cliques(2, 4, 0.01);
        g.add_node(());
        for c in both() {
            let r = c.cluster(&g, ClusterCount::Fixed(3), 0).unwrap();
            assert_eq!(r.labels, vec![0, 0, 0, 0, 1, 1, 1, 1, 2], "{:?}", c.mode);
        }
    }

    #[test]
    fn planted_blobs_are_recovered_through_the_sparse_solver() {
        let g = blobs(4, 200, 11);
        let want: Vec<u32> = (0..800).map(|i| i / 200).collect();
        for c in both() {
            let r = c.cluster(&g, ClusterCount::Fixed(4), 5).unwrap();
            let bad: Vec<usize> = (0..800).filter(|&i| r.labels[i] != want[i]).collect();
            assert!(
                bad.is_empty(),
                "{:?} {bad:?} comps {}",
                c.mode,
                petgraph::algo::connected_components(&g)
            );
            let a = c.cluster(&g, ClusterCount::Auto, 5).unwrap();
            assert_eq!(a.k, 4, "{:?}", c.mode);
            assert_eq!(a.labels, want);
        }
    }

    #[test]
    fn same_seed_gives_identical_clusterings() {
        let g = blobs(3, 150, 2);
        for c in both() {
            let a = c.cluster(&g, ClusterCount::Fixed(5), 9).unwrap();
            let b = c.cluster(&g, ClusterCount::Fixed(5), 9).unwrap();
            assert_eq!(a, b);
            let used: std::collections::BTreeSet<u32> = a.labels.iter().copied().collect();
            assert_eq!(used.len(), 5);
        }
    }

    #[test]
    fn results_are_identical_for_any_thread_count() {
        // Large enough for the parallel sparse products.
        let g = blobs(4, 5000, 21);
        let run = |t: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap();
            both().map(|c| pool.install(|| c.cluster(&g, ClusterCount::Fixed(6), 4).unwrap()))
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn one_cluster_and_empty_graph() {
        let g = cliques(2, 3, 0.5);
        for c in both() {
            let r = c.cluster(&g, ClusterCount::Fixed(1), 0).unwrap();
            assert_eq!(r.labels, vec![0; 6]);
            assert_eq!(r.ncut, 0.0);
            let e = UnGraph::<(), f64>::default();
            let r = c.cluster(&e, ClusterCount::Auto, 0).unwrap();
            assert_eq!((r.k, r.labels.len()), (0, 0));
            assert!(c.cluster(&e, ClusterCount::Fixed(1), 0).is_err());
        }
    }

    #[test]
    fn bad_counts_and_weights_are_errors() {
        use topomap_traits::{ErrorKind, HasErrorKind};
        let g = cliques(2, 3, 0.5);
        for c in both() {
            let e = c.cluster(&g, ClusterCount::Fixed(7), 0).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::InvalidParameter);
            let e = c.cluster(&g, ClusterCount::Fixed(0), 0).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::InvalidParameter);
            for (w, kind) in [
                (-1.0, ErrorKind::InvalidParameter),
                (f64::NAN, ErrorKind::NonFinite),
                (f64::INFINITY, ErrorKind::NonFinite),
            ] {
                let mut h = g.clone();
                h.add_edge(0.into(), 5.into(), w);
                assert_eq!(
                    c.cluster(&h, ClusterCount::Fixed(2), 0).unwrap_err().kind(),
                    kind
                );
            }
        }
        let bad = NcutParams {
            restarts: 0,
            ..NcutParams::default()
        };
        assert!(normalized_cut(&g, id, NcutMode::KWay, ClusterCount::Fixed(2), &bad, 0).is_err());
    }

    fn with_threshold(t: f64) -> NormalizedCut {
        NormalizedCut {
            mode: NcutMode::Recursive,
            params: NcutParams {
                split_threshold: Some(t),
                ..NcutParams::default()
            },
        }
    }

    #[test]
    fn threshold_rule_splits_only_cheap_cuts() {
        // Three 6-cliques in a chain, joined by weight-0.01 edges: boundary cuts score ≈ 7e-4,
        // any cut through a clique more than 0.5.
        let g = cliques(3, 6, 0.01);
        let want: Vec<u32> = (0..18).map(|i| i / 6).collect();
        let r = with_threshold(0.01)
            .cluster(&g, ClusterCount::Auto, 1)
            .unwrap();
        assert_eq!((r.k, &r.labels), (3, &want));
        // A tiny threshold keeps the connected graph whole; a huge one splits up to max_k.
        let r = with_threshold(1e-6)
            .cluster(&g, ClusterCount::Auto, 1)
            .unwrap();
        assert_eq!(r.k, 1);
        let r = with_threshold(10.0)
            .cluster(&g, ClusterCount::Auto, 1)
            .unwrap();
        assert_eq!(r.k, 16);
        // Fixed counts ignore the rule.
        let r = with_threshold(1e-6)
            .cluster(&g, ClusterCount::Fixed(3), 1)
            .unwrap();
        assert_eq!(r.labels, want);
    }

    #[test]
    fn threshold_rule_keeps_components_and_merges_beyond_max_k() {
        let g = cliques(4, 3, 0.0);
        let r = with_threshold(1e-6)
            .cluster(&g, ClusterCount::Auto, 0)
            .unwrap();
        assert_eq!(r.k, 4);
        assert_eq!(r.ncut, 0.0);
        let mut c = with_threshold(1e-6);
        c.params.max_k = 2;
        let r = c.cluster(&g, ClusterCount::Auto, 0).unwrap();
        assert_eq!(r.k, 2);
    }

    #[test]
    fn bad_split_thresholds_are_errors() {
        use topomap_traits::{ErrorKind, HasErrorKind};
        let g = cliques(2, 3, 0.5);
        for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = with_threshold(t)
                .cluster(&g, ClusterCount::Auto, 0)
                .unwrap_err();
            assert_eq!(e.kind(), ErrorKind::InvalidParameter, "{t}");
        }
    }

    #[test]
    fn zero_weights_and_self_loops_are_ignored() {
        let mut g = cliques(2, 3, 0.0);
        g.add_edge(0.into(), 3.into(), 0.0);
        g.add_edge(1.into(), 1.into(), 5.0);
        let r = NormalizedCut::kway()
            .cluster(&g, ClusterCount::Auto, 0)
            .unwrap();
        assert_eq!(r.k, 2);
        assert_eq!(r.ncut, 0.0);
    }

    #[test]
    fn ncut_value_matches_hand_computation() {
        // Path 0 –1.0– 1 –0.5– 2: {0,1} | {2}: cut 0.5, vol 2.5 and 0.5.
        let g = UnGraph::<(), f64>::from_edges([(0u32, 1, 1.0), (1, 2, 0.5)]);
        let v = ncut_value(&g, id, &[0, 0, 1]).unwrap();
        assert!((v - (0.5 / 2.5 + 0.5 / 0.5)).abs() < 1e-15);
        assert!(ncut_value(&g, id, &[0, 0]).is_err());
        assert!(ncut_value(&g, id, &[0, 0, 7]).is_err());
        // A skipped node is outside every cluster: {0, 2} has cut 1.5 and volume 1.5.
        assert_eq!(ncut_value(&g, id, &[0, u32::MAX, 0]).unwrap(), 1.0);
    }

    #[test]
    fn vote_is_weighted_with_ties_to_the_lowest_label() {
        let labels = [2, 2, 1, 0, u32::MAX];
        assert_eq!(assign_by_vote(&labels, &[(0, 1.0), (2, 3.0)]), Some(1));
        assert_eq!(
            assign_by_vote(&labels, &[(0, 1.0), (1, 1.0), (2, 2.0)]),
            Some(1)
        );
        assert_eq!(
            assign_by_vote(&labels, &[(4, 1.0), (9, 1.0), (3, f64::NAN)]),
            None
        );
        assert_eq!(assign_by_vote(&labels, &[(3, 1.0), (0, 1.0)]), Some(0));
    }

    #[test]
    fn eigengap_picks_the_largest_relative_gap() {
        assert_eq!(eigengap_k(&[0.0, 1e-5, 2e-5, 0.1, 0.12, 0.2], 5), 3);
        assert_eq!(eigengap_k(&[0.0, 0.1, 0.11, 0.2], 3), 1);
        assert_eq!(eigengap_k(&[0.0, 0.0, 0.0], 2), 2);
        assert_eq!(eigengap_k(&[0.0], 4), 1);
    }

    #[test]
    fn stable_graph_holes_get_no_label() {
        let mut g = petgraph::stable_graph::StableUnGraph::<(), f64>::default();
        let n: Vec<_> = (0..7).map(|_| g.add_node(())).collect();
        for (a, b) in [(0, 1), (1, 2), (0, 2), (4, 5), (5, 6), (4, 6)] {
            g.add_edge(n[a], n[b], 1.0);
        }
        g.remove_node(n[3]);
        let r = NormalizedCut::recursive()
            .cluster(&g, ClusterCount::Auto, 0)
            .unwrap();
        assert_eq!(r.labels, vec![0, 0, 0, u32::MAX, 1, 1, 1]);
    }
}
