//! Connected dominating sets (CDS): greedy reducers after Guha & Khuller (1998), "Approximation
//! algorithms for connected dominating sets", a redundancy-removal pass, an exact branch-and-bound
//! oracle for small graphs and a checker.
//!
//! Conventions, shared by every function here:
//! - The graph is read as **undirected** from its edge list (`IntoEdgeReferences`): every edge or
//!   arc `u → v` is used in both directions, so directed graphs count as their underlying
//!   undirected graph. Self loops and parallel edges are ignored.
//! - Node order is petgraph's `NodeIndexable::to_index`; results are in ascending node order, and
//!   every tie is broken towards the lowest node index, so results are deterministic.
//! - Disconnected graphs get one CDS per connected component (an isolated node is its own set);
//!   the returned set is their union. The empty graph gives the empty set.
//!
//! ```
//! use petgraph::graph::UnGraph;
//! use topomap_graph::cds::{greedy_cds, is_connected_dominating_set};
//! let g = UnGraph::<(), f64>::from_edges([(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0)]);
//! let set = greedy_cds(&g).unwrap();
//! assert!(is_connected_dominating_set(&g, &set));
//! assert_eq!(set.len(), 2);
//! ```

use std::collections::BinaryHeap;

use petgraph::visit::{EdgeRef, IntoEdgeReferences, IntoNodeIdentifiers, NodeIndexable};
use topomap_traits::{Error, GraphReducer, Result};

/// Compressed adjacency (CSR) of the graph read as undirected, deduplicated, without self loops.
struct Csr {
    /// `node_bound` of the graph.
    n: usize,
    /// Whether index `i` is a node of the graph.
    present: Vec<bool>,
    /// Offsets into `adj`, length `n + 1`.
    off: Vec<usize>,
    /// Neighbour indices.
    adj: Vec<u32>,
}

impl Csr {
    fn nbrs(&self, u: usize) -> &[u32] {
        match (self.off.get(u), self.off.get(u + 1)) {
            (Some(&a), Some(&b)) => self.adj.get(a..b).unwrap_or(&[]),
            _ => &[],
        }
    }

    fn deg(&self, u: usize) -> usize {
        self.nbrs(u).len()
    }

    fn build<G>(g: G) -> Result<Csr>
    where
        G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
    {
        let n = g.node_bound();
        if n >= u32::MAX as usize {
            return Err(Error::invalid(format!(
                "cds: node bound {n} does not fit in 32-bit indices"
            )));
        }
        let mut present = vec![false; n];
        for id in g.node_identifiers() {
            if let Some(p) = present.get_mut(g.to_index(id)) {
                *p = true;
            }
        }
        // Every edge reference is used in both directions (symmetrisation); counting sort by
        // source, then deduplication with a stamp array.
        let mut count = vec![0usize; n + 1];
        for e in g.edge_references() {
            let (a, b) = (g.to_index(e.source()), g.to_index(e.target()));
            if a != b && a < n && b < n {
                count[a + 1] += 1;
                count[b + 1] += 1;
            }
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut sorted = vec![0u32; count[n]];
        let mut pos = count.clone();
        for e in g.edge_references() {
            let (a, b) = (g.to_index(e.source()), g.to_index(e.target()));
            if a != b && a < n && b < n {
                sorted[pos[a]] = b as u32;
                pos[a] += 1;
                sorted[pos[b]] = a as u32;
                pos[b] += 1;
            }
        }
        let mut stamp = vec![u32::MAX; n];
        let mut off = Vec::with_capacity(n + 1);
        off.push(0usize);
        let mut w = 0usize;
        for u in 0..n {
            for r in count[u]..count[u + 1] {
                let v = sorted[r];
                if stamp[v as usize] != u as u32 {
                    stamp[v as usize] = u as u32;
                    sorted[w] = v;
                    w += 1;
                }
            }
            off.push(w);
        }
        sorted.truncate(w);
        Ok(Csr {
            n,
            present,
            off,
            adj: sorted,
        })
    }

    /// Component label of every present node (labels in order of lowest member), `u32::MAX` for
    /// absent indices; and the number of components.
    fn components(&self) -> (Vec<u32>, usize) {
        let mut comp = vec![u32::MAX; self.n];
        let mut k = 0u32;
        let mut stack = Vec::new();
        for s in 0..self.n {
            if !self.present[s] || comp[s] != u32::MAX {
                continue;
            }
            comp[s] = k;
            stack.push(s as u32);
            while let Some(u) = stack.pop() {
                for &v in self.nbrs(u as usize) {
                    if comp[v as usize] == u32::MAX {
                        comp[v as usize] = k;
                        stack.push(v);
                    }
                }
            }
            k += 1;
        }
        (comp, k as usize)
    }

    /// Present nodes ordered by degree descending, then index ascending (counting sort).
    fn by_degree_desc(&self) -> Vec<u32> {
        let maxd = (0..self.n).map(|u| self.deg(u)).max().unwrap_or(0);
        let mut count = vec![0usize; maxd + 2];
        for u in 0..self.n {
            if self.present[u] {
                count[maxd - self.deg(u) + 1] += 1;
            }
        }
        for i in 0..=maxd {
            count[i + 1] += count[i];
        }
        let mut out = vec![0u32; count[maxd + 1]];
        for u in 0..self.n {
            if self.present[u] {
                let slot = &mut count[maxd - self.deg(u)];
                out[*slot] = u as u32;
                *slot += 1;
            }
        }
        out
    }
}

fn to_ids<G: NodeIndexable>(g: G, mut set: Vec<u32>) -> Vec<G::NodeId> {
    set.sort_unstable();
    set.into_iter().map(|i| g.from_index(i as usize)).collect()
}

fn ids_to_mask<G: NodeIndexable>(g: G, csr: &Csr, set: &[G::NodeId]) -> Result<Vec<bool>> {
    let mut kept = vec![false; csr.n];
    for &id in set {
        let i = g.to_index(id);
        if i >= csr.n || !csr.present[i] {
            return Err(Error::invalid(format!(
                "cds: node index {i} is not in the graph"
            )));
        }
        kept[i] = true;
    }
    Ok(kept)
}

const WHITE: u8 = 0;
const GRAY: u8 = 1;
const BLACK: u8 = 2;

/// Colouring state shared by the greedy variants.
struct State<'a> {
    csr: &'a Csr,
    colour: Vec<u8>,
    /// Number of white neighbours.
    wc: Vec<u32>,
    black: Vec<u32>,
    /// Gray nodes that just turned gray (to be pushed to the queue by the caller).
    new_gray: Vec<u32>,
}

impl<'a> State<'a> {
    fn new(csr: &'a Csr) -> Self {
        let wc = (0..csr.n).map(|u| csr.deg(u) as u32).collect();
        State {
            csr,
            colour: vec![WHITE; csr.n],
            wc,
            black: Vec::new(),
            new_gray: Vec::new(),
        }
    }

    fn leave_white(&mut self, u: usize) {
        for &w in self.csr.nbrs(u) {
            self.wc[w as usize] -= 1;
        }
    }

    /// Colours `u` (white or gray) black and its white neighbours gray.
    fn make_black(&mut self, u: usize) {
        if self.colour[u] == WHITE {
            self.leave_white(u);
        }
        self.colour[u] = BLACK;
        self.black.push(u as u32);
        let csr = self.csr;
        for &v in csr.nbrs(u) {
            let v = v as usize;
            if self.colour[v] == WHITE {
                self.colour[v] = GRAY;
                self.leave_white(v);
                self.new_gray.push(v as u32);
            }
        }
    }
}

/// Heap key: score in the high 32 bits, inverted index in the low bits (max-heap → lowest index on
/// ties).
fn key(score: u32, u: usize) -> u64 {
    ((score as u64) << 32) | (u32::MAX - u as u32) as u64
}

fn unkey(k: u64) -> (u32, usize) {
    ((k >> 32) as u32, (u32::MAX - (k as u32)) as usize)
}

fn greedy_core(csr: &Csr) -> Vec<u32> {
    let seeds = csr.by_degree_desc();
    let mut st = State::new(csr);
    let mut heap: BinaryHeap<u64> = BinaryHeap::new();
    let mut next_seed = 0usize;
    loop {
        for g in st.new_gray.drain(..) {
            let w = st.wc[g as usize];
            if w > 0 {
                heap.push(key(w, g as usize));
            }
        }
        if let Some(k) = heap.pop() {
            let (s, u) = unkey(k);
            if st.colour[u] != GRAY {
                continue;
            }
            let w = st.wc[u];
            if w < s {
                if w > 0 {
                    heap.push(key(w, u));
                }
                continue;
            }
            st.make_black(u);
        } else {
            while next_seed < seeds.len() && st.colour[seeds[next_seed] as usize] != WHITE {
                next_seed += 1;
            }
            match seeds.get(next_seed) {
                Some(&s) => st.make_black(s as usize),
                None => break,
            }
        }
    }
    st.black
}

/// Doubled score of the best step at gray node `u`: `max(2·|W(u)|, |W(u) ∪ W(v)|)` over white
/// neighbours `v`, with the chosen partner (`None`: colour `u` alone). `mark` is a scratch stamp
/// array.
fn pair_score(st: &State<'_>, u: usize, mark: &mut [u32], maxnb: u32) -> (u32, Option<usize>) {
    let csr = st.csr;
    let wu = st.wc[u];
    let single = 2 * wu;
    if wu == 0 || wu + maxnb <= single {
        return (single, None);
    }
    for &x in csr.nbrs(u) {
        mark[x as usize] = u as u32;
    }
    mark[u] = u as u32;
    let mut best = single;
    let mut partner = None;
    for &v in csr.nbrs(u) {
        let v = v as usize;
        if st.colour[v] != WHITE || wu + st.wc[v] < best {
            continue;
        }
        let extra = csr
            .nbrs(v)
            .iter()
            .filter(|&&y| st.colour[y as usize] == WHITE && mark[y as usize] != u as u32)
            .count() as u32;
        let sc = wu + extra;
        let better = match partner {
            _ if sc > best => true,
            Some(p) if sc == best && v < p => true,
            _ => false,
        };
        if better {
            best = sc;
            partner = Some(v);
        }
    }
    (best, partner)
}

fn pairs_core(csr: &Csr) -> Vec<u32> {
    let seeds = csr.by_degree_desc();
    // Upper bound for the pair score: wc(u) + max neighbour degree.
    let maxnbdeg: Vec<u32> = (0..csr.n)
        .map(|u| {
            csr.nbrs(u)
                .iter()
                .map(|&v| csr.deg(v as usize) as u32)
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut st = State::new(csr);
    let mut mark = vec![u32::MAX; csr.n];
    let mut heap: BinaryHeap<u64> = BinaryHeap::new();
    let mut next_seed = 0usize;
    loop {
        for g in st.new_gray.drain(..) {
            let gi = g as usize;
            let w = st.wc[gi];
            if w > 0 {
                heap.push(key((2 * w).max(w + maxnbdeg[gi]), gi));
            }
        }
        if let Some(k) = heap.pop() {
            let (s, u) = unkey(k);
            if st.colour[u] != GRAY || st.wc[u] == 0 {
                continue;
            }
            let (sc, partner) = pair_score(&st, u, &mut mark, maxnbdeg[u]);
            if sc < s {
                heap.push(key(sc, u));
                continue;
            }
            st.make_black(u);
            if let Some(v) = partner {
                st.make_black(v);
            }
        } else {
            while next_seed < seeds.len() && st.colour[seeds[next_seed] as usize] != WHITE {
                next_seed += 1;
            }
            match seeds.get(next_seed) {
                Some(&s) => st.make_black(s as usize),
                None => break,
            }
        }
    }
    st.black
}

/// Removes redundant nodes from `kept` (highest index first): a node is dropped when the rest still
/// dominates its closed neighbourhood and its kept neighbours stay connected through kept nodes
/// within distance 2 of it (a local, sufficient test of global connectivity).
fn redundancy_core(csr: &Csr, kept: &mut [bool]) {
    let n = csr.n;
    let mut cov = vec![0u32; n];
    for u in 0..n {
        if kept[u] {
            cov[u] += 1;
            for &v in csr.nbrs(u) {
                cov[v as usize] += 1;
            }
        }
    }
    let mut seen = vec![u32::MAX; n];
    let mut near = vec![u32::MAX; n];
    let mut queue: Vec<u32> = Vec::new();
    let mut kn: Vec<u32> = Vec::new();
    for u in (0..n).rev() {
        if !kept[u] || cov[u] < 2 || csr.nbrs(u).iter().any(|&x| cov[x as usize] < 2) {
            continue;
        }
        kn.clear();
        kn.extend(csr.nbrs(u).iter().copied().filter(|&x| kept[x as usize]));
        if kn.len() > 1 {
            // Local region: nodes within distance 2 of u.
            for &x in csr.nbrs(u) {
                near[x as usize] = u as u32;
                for &y in csr.nbrs(x as usize) {
                    near[y as usize] = u as u32;
                }
            }
            // BFS in kept \ {u} from the first kept neighbour until all are reached.
            let tag = u as u32;
            let mut remaining = kn.len() - 1;
            seen[u] = tag;
            for &x in &kn {
                seen[x as usize] = u32::MAX - 1; // "target" marker
            }
            queue.clear();
            queue.push(kn[0]);
            seen[kn[0] as usize] = tag;
            let mut head = 0;
            while head < queue.len() && remaining > 0 {
                let a = queue[head] as usize;
                head += 1;
                for &b in csr.nbrs(a) {
                    let bi = b as usize;
                    if kept[bi] && seen[bi] != tag && near[bi] == tag {
                        if seen[bi] == u32::MAX - 1 {
                            remaining -= 1;
                        }
                        seen[bi] = tag;
                        queue.push(b);
                    }
                }
            }
            // Reset target markers not reached so later rounds are not confused.
            for &x in &kn {
                if seen[x as usize] == u32::MAX - 1 {
                    seen[x as usize] = u32::MAX;
                }
            }
            if remaining > 0 {
                continue;
            }
        }
        kept[u] = false;
        cov[u] -= 1;
        for &v in csr.nbrs(u) {
            cov[v as usize] -= 1;
        }
    }
}

fn mask_to_ids<G: NodeIndexable>(g: G, kept: &[bool]) -> Vec<G::NodeId> {
    kept.iter()
        .enumerate()
        .filter(|&(_, &k)| k)
        .map(|(i, _)| g.from_index(i))
        .collect()
}

/// Basic greedy CDS (Guha & Khuller 1998, the algorithm analysed in the pruning papers): all nodes
/// white; the white node of maximum degree turns black and its white neighbours gray; then
/// repeatedly the gray node with the most white neighbours turns black (its white neighbours gray)
/// until no white node remains. The black nodes are returned, ascending.
///
/// Each connected component gets its own CDS (a new component starts from its maximum-degree
/// node; an isolated node is its own set). Ties go to the lowest node index.
///
/// Errors: `InvalidParameter` when the node bound does not fit in 32 bits.
/// Complexity: O((n + m) log n) with a lazily updated max-heap keyed by white-neighbour count.
pub fn greedy_cds<G>(graph: G) -> Result<Vec<G::NodeId>>
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    let csr = Csr::build(graph)?;
    Ok(to_ids(graph, greedy_core(&csr)))
}

/// Greedy CDS with one-step lookahead (Guha & Khuller 1998, first algorithm, ratio `2H(Δ) + 2`):
/// at each step either a gray node `u` (colouring its white neighbours gray) or a pair of a gray
/// node `u` and a white neighbour `v` (both black, all their white neighbours gray) is chosen,
/// whichever colours the most white nodes per black node added (ties: single node first, then
/// lowest index). Components, seeds and output are as in [`greedy_cds`].
///
/// Errors: `InvalidParameter` when the node bound does not fit in 32 bits.
/// Complexity: lazy evaluation of exact step scores; one evaluation of `u` costs
/// O(Σ_{v ∈ N(u)} deg v), typically a few evaluations per node.
pub fn guha_khuller_pairs<G>(graph: G) -> Result<Vec<G::NodeId>>
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    let csr = Csr::build(graph)?;
    Ok(to_ids(graph, pairs_core(&csr)))
}

/// Drops redundant nodes from `kept`, highest node index first: a node `u` is removed when the
/// remaining set still dominates every node and the kept neighbours of `u` stay connected through
/// remaining kept nodes within distance 2 of `u` (a local test: sufficient for connectivity, so a
/// node whose removal would keep the set connected only through a long detour is kept). If `kept` is a CDS (per component), so is the result, and it is a subset.
/// Duplicates in `kept` are ignored; the result is ascending.
///
/// Errors: `InvalidParameter` when a node of `kept` is not in the graph.
/// Complexity: O(Σ deg) for the domination tests plus, for each kept node passing them, a BFS
/// over the kept nodes of its 2-hop neighbourhood (O(Σ_{x ∈ N(u)} deg x)).
pub fn remove_redundant<G>(graph: G, kept: &[G::NodeId]) -> Result<Vec<G::NodeId>>
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    let csr = Csr::build(graph)?;
    let mut mask = ids_to_mask(graph, &csr, kept)?;
    redundancy_core(&csr, &mut mask);
    Ok(mask_to_ids(graph, &mask))
}

/// Whether `set` is a connected dominating set of `graph` read as undirected, per connected
/// component: every node is in `set` or adjacent to it, and within every component the nodes of
/// `set` induce a connected subgraph. The empty set is a CDS of the empty graph only. Nodes not in
/// the graph make the answer `false`.
pub fn is_connected_dominating_set<G>(graph: G, set: &[G::NodeId]) -> bool
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    let Ok(csr) = Csr::build(graph) else {
        return false;
    };
    let Ok(kept) = ids_to_mask(graph, &csr, set) else {
        return false;
    };
    mask_is_cds(&csr, &kept)
}

fn mask_is_cds(csr: &Csr, kept: &[bool]) -> bool {
    let n = csr.n;
    for u in 0..n {
        if csr.present[u] && !kept[u] && !csr.nbrs(u).iter().any(|&v| kept[v as usize]) {
            return false;
        }
    }
    let (comp, k) = csr.components();
    let mut started = vec![false; k];
    let mut seen = vec![false; n];
    let mut stack = Vec::new();
    for s in 0..n {
        if !kept[s] || seen[s] {
            continue;
        }
        let c = comp[s] as usize;
        if started[c] {
            return false; // a second piece of the set in the same component
        }
        started[c] = true;
        seen[s] = true;
        stack.push(s);
        while let Some(u) = stack.pop() {
            for &v in csr.nbrs(u) {
                let v = v as usize;
                if kept[v] && !seen[v] {
                    seen[v] = true;
                    stack.push(v);
                }
            }
        }
    }
    true
}

/// Exact minimum CDS of one component given as local closed/open neighbourhood bit masks.
struct Exact<'a> {
    nbr: &'a [u64],
    closed: &'a [u64],
    all: u64,
    maxcov: u32,
    best: u64,
    best_size: u32,
}

impl Exact<'_> {
    fn search(&mut self, s: u64, dom: u64, cand: u64, excl: u64, allowed: u64) {
        let size = s.count_ones();
        if dom == self.all {
            if size < self.best_size {
                self.best_size = size;
                self.best = s;
            }
            return;
        }
        let undom = self.all & !dom;
        let lb = undom.count_ones().div_ceil(self.maxcov);
        if size + lb >= self.best_size || cand == 0 {
            return;
        }
        let avail = self.all & !excl & !s;
        let mut bits = undom;
        while bits != 0 {
            let x = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if self.closed[x] & avail == 0 {
                return;
            }
        }
        // Branch on the candidate dominating the most undominated nodes (lowest index on ties).
        let mut bestv = 0usize;
        let mut bestc = 0u32;
        let mut c = cand;
        while c != 0 {
            let v = c.trailing_zeros() as usize;
            c &= c - 1;
            let g = (self.closed[v] & undom).count_ones();
            if g > bestc || bestc == 0 {
                bestc = g;
                bestv = v;
            }
        }
        let vb = 1u64 << bestv;
        let s2 = s | vb;
        let cand2 = (cand | (self.nbr[bestv] & allowed)) & !s2 & !excl;
        self.search(s2, dom | self.closed[bestv], cand2, excl, allowed);
        self.search(s, dom, cand & !vb, excl | vb, allowed);
    }
}

fn exact_core(csr: &Csr, max_nodes: usize) -> Result<Vec<u32>> {
    if max_nodes > 64 {
        return Err(Error::invalid(format!(
            "exact_min_cds: max_nodes = {max_nodes} exceeds 64"
        )));
    }
    let (comp, k) = csr.components();
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); k];
    for (u, &c) in comp.iter().enumerate() {
        if let Some(m) = members.get_mut(c as usize) {
            m.push(u as u32);
        }
    }
    if let Some(m) = members.iter().find(|m| m.len() > max_nodes) {
        return Err(Error::invalid(format!(
            "exact_min_cds: a component has {} nodes, more than max_nodes = {max_nodes}",
            m.len()
        )));
    }
    // Upper bound: greedy + redundancy removal.
    let mut upper = vec![false; csr.n];
    for b in greedy_core(csr) {
        upper[b as usize] = true;
    }
    redundancy_core(csr, &mut upper);
    let mut local = vec![usize::MAX; csr.n];
    let mut out = Vec::new();
    for m in &members {
        if m.len() == 1 {
            out.extend_from_slice(m);
            continue;
        }
        for (i, &u) in m.iter().enumerate() {
            local[u as usize] = i;
        }
        let nbr: Vec<u64> = m
            .iter()
            .map(|&u| {
                csr.nbrs(u as usize)
                    .iter()
                    .fold(0u64, |a, &v| a | (1u64 << local[v as usize]))
            })
            .collect();
        let closed: Vec<u64> = nbr.iter().enumerate().map(|(i, &b)| b | (1 << i)).collect();
        let all = if m.len() == 64 {
            u64::MAX
        } else {
            (1u64 << m.len()) - 1
        };
        let best = m
            .iter()
            .enumerate()
            .filter(|&(_, &u)| upper[u as usize])
            .fold(0u64, |a, (i, _)| a | (1 << i));
        let maxcov = closed.iter().map(|c| c.count_ones()).max().unwrap_or(1);
        let mut ex = Exact {
            nbr: &nbr,
            closed: &closed,
            all,
            maxcov,
            best,
            best_size: best.count_ones(),
        };
        for r in 0..m.len() {
            let excl = (1u64 << r) - 1;
            let allowed = all & !excl & !(1u64 << r);
            ex.search(1 << r, closed[r], nbr[r] & allowed, excl, allowed);
        }
        let mut b = ex.best;
        while b != 0 {
            let i = b.trailing_zeros() as usize;
            b &= b - 1;
            out.push(m[i]);
        }
    }
    Ok(out)
}

/// Exact minimum connected dominating set, per connected component, by branch and bound over
/// connected node sets (each enumerated once from its lowest node; bound: greedy + redundancy
/// removal; pruning by a covering lower bound and by undominated nodes left without candidate
/// dominators). Meant as an oracle for small graphs.
///
/// Errors: `InvalidParameter` when a component has more than `max_nodes` nodes, or `max_nodes > 64`.
/// Complexity: exponential; fine up to ~30 nodes per component.
pub fn exact_min_cds<G>(graph: G, max_nodes: usize) -> Result<Vec<G::NodeId>>
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    let csr = Csr::build(graph)?;
    Ok(to_ids(graph, exact_core(&csr, max_nodes)?))
}

/// [`GraphReducer`] running [`greedy_cds`], optionally followed by [`remove_redundant`]
/// (name `"greedy"`).
#[derive(Debug, Clone, Copy, Default)]
pub struct GreedyCds {
    /// Run the redundancy-removal pass on the result.
    pub redundancy_removal: bool,
}

/// [`GraphReducer`] running [`guha_khuller_pairs`], optionally followed by [`remove_redundant`]
/// (name `"gk-pairs"`).
#[derive(Debug, Clone, Copy, Default)]
pub struct GuhaKhullerPairs {
    /// Run the redundancy-removal pass on the result.
    pub redundancy_removal: bool,
}

/// [`GraphReducer`] running [`exact_min_cds`] (name `"exact"`).
#[derive(Debug, Clone, Copy)]
pub struct ExactCds {
    /// Largest component size accepted (at most 64).
    pub max_nodes: usize,
}

impl Default for ExactCds {
    fn default() -> Self {
        ExactCds { max_nodes: 30 }
    }
}

fn finish<G: NodeIndexable>(graph: G, csr: &Csr, set: Vec<u32>, prune: bool) -> Vec<G::NodeId> {
    if prune {
        let mut mask = vec![false; csr.n];
        for b in set {
            mask[b as usize] = true;
        }
        redundancy_core(csr, &mut mask);
        mask_to_ids(graph, &mask)
    } else {
        to_ids(graph, set)
    }
}

impl<G> GraphReducer<G> for GreedyCds
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    fn name(&self) -> &str {
        "greedy"
    }
    fn reduce(&self, graph: G) -> Result<Vec<G::NodeId>> {
        let csr = Csr::build(graph)?;
        Ok(finish(
            graph,
            &csr,
            greedy_core(&csr),
            self.redundancy_removal,
        ))
    }
}

impl<G> GraphReducer<G> for GuhaKhullerPairs
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    fn name(&self) -> &str {
        "gk-pairs"
    }
    fn reduce(&self, graph: G) -> Result<Vec<G::NodeId>> {
        let csr = Csr::build(graph)?;
        Ok(finish(
            graph,
            &csr,
            pairs_core(&csr),
            self.redundancy_removal,
        ))
    }
}

impl<G> GraphReducer<G> for ExactCds
where
    G: IntoEdgeReferences + IntoNodeIdentifiers + NodeIndexable,
{
    fn name(&self) -> &str {
        "exact"
    }
    fn reduce(&self, graph: G) -> Result<Vec<G::NodeId>> {
        exact_min_cds(graph, self.max_nodes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use petgraph::graph::{NodeIndex, UnGraph};
    use petgraph::graphmap::UnGraphMap;
    use petgraph::stable_graph::StableUnGraph;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gnp(n: usize, p: f64, seed: u64) -> UnGraph<(), f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut g = UnGraph::<(), f64>::default();
        for _ in 0..n {
            g.add_node(());
        }
        for i in 0..n {
            for j in i + 1..n {
                if rng.random::<f64>() < p {
                    g.add_edge(NodeIndex::new(i), NodeIndex::new(j), 1.0);
                }
            }
        }
        g
    }

    fn rgg(n: usize, r: f64, seed: u64) -> UnGraph<(), f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pts: Vec<(f64, f64)> = (0..n).map(|_| (rng.random(), rng.random())).collect();
        let mut g = UnGraph::<(), f64>::default();
        for _ in 0..n {
            g.add_node(());
        }
        for i in 0..n {
            for j in i + 1..n {
                let d = (pts[i].0 - pts[j].0).hypot(pts[i].1 - pts[j].1);
                if d < r {
                    g.add_edge(NodeIndex::new(i), NodeIndex::new(j), d);
                }
            }
        }
        g
    }

    fn named(n: usize, kind: &str) -> UnGraph<(), f64> {
        let mut e: Vec<(u32, u32, f64)> = Vec::new();
        let n32 = n as u32;
        match kind {
            "path" => e.extend((1..n32).map(|i| (i - 1, i, 1.0))),
            "star" => e.extend((1..n32).map(|i| (0, i, 1.0))),
            "cycle" => e.extend((0..n32).map(|i| (i, (i + 1) % n32, 1.0))),
            "clique" => {
                for i in 0..n32 {
                    for j in i + 1..n32 {
                        e.push((i, j, 1.0));
                    }
                }
            }
            _ => {}
        }
        let mut g = UnGraph::<(), f64>::default();
        for _ in 0..n {
            g.add_node(());
        }
        for (a, b, w) in e {
            if a != b {
                g.add_edge(NodeIndex::new(a as usize), NodeIndex::new(b as usize), w);
            }
        }
        g
    }

    /// Disjoint union of two graphs.
    fn union(a: &UnGraph<(), f64>, b: &UnGraph<(), f64>) -> UnGraph<(), f64> {
        let mut g = a.clone();
        let off = g.node_count();
        for _ in 0..b.node_count() {
            g.add_node(());
        }
        for e in b.raw_edges() {
            g.add_edge(
                NodeIndex::new(e.source().index() + off),
                NodeIndex::new(e.target().index() + off),
                e.weight,
            );
        }
        g
    }

    fn corpus() -> Vec<UnGraph<(), f64>> {
        let mut v = Vec::new();
        for n in [1, 2, 3, 5, 8, 13] {
            for k in ["path", "star", "cycle", "clique", "empty"] {
                v.push(named(n, k));
            }
        }
        for s in 0..40u64 {
            let n = 4 + (s as usize % 13);
            v.push(gnp(n, 0.15 + 0.02 * (s % 10) as f64, s));
            v.push(rgg(n, 0.3 + 0.01 * (s % 10) as f64, 1000 + s));
        }
        for s in 0..10u64 {
            v.push(union(&gnp(7, 0.3, s), &rgg(8, 0.35, s + 50)));
        }
        v
    }

    type Algo = fn(&UnGraph<(), f64>) -> Result<Vec<NodeIndex>>;

    fn algos() -> Vec<(&'static str, Algo)> {
        vec![
            ("greedy", |g| greedy_cds(g)),
            ("gk-pairs", |g| guha_khuller_pairs(g)),
            ("greedy+rr", |g| {
                GreedyCds {
                    redundancy_removal: true,
                }
                .reduce(g)
            }),
            ("gk-pairs+rr", |g| {
                GuhaKhullerPairs {
                    redundancy_removal: true,
                }
                .reduce(g)
            }),
            ("exact", |g| exact_min_cds(g, 30)),
        ]
    }

    fn harmonic(d: usize) -> f64 {
        (1..=d).map(|i| 1.0 / i as f64).sum()
    }

    #[test]
    fn every_result_is_a_sorted_connected_dominating_set() {
        for g in corpus() {
            for (name, f) in algos() {
                let s = f(&g).unwrap();
                assert!(
                    is_connected_dominating_set(&g, &s),
                    "{name} on {g:?}: {s:?}"
                );
                assert!(s.windows(2).all(|w| w[0] < w[1]), "{name} not ascending");
            }
        }
    }

    #[test]
    fn larger_random_graphs_give_valid_sets() {
        for s in 0..6u64 {
            let g = union(&rgg(400, 0.09, s), &gnp(300, 0.02, s + 7));
            for (name, f) in algos().into_iter().take(4) {
                let set = f(&g).unwrap();
                assert!(is_connected_dominating_set(&g, &set), "{name} seed {s}");
            }
        }
    }

    #[test]
    fn checker_rejects_non_dominating_and_disconnected_sets() {
        let p = named(5, "path");
        let n = |i: usize| NodeIndex::new(i);
        assert!(is_connected_dominating_set(&p, &[n(1), n(2), n(3)]));
        assert!(!is_connected_dominating_set(&p, &[n(1), n(3)])); // disconnected
        assert!(!is_connected_dominating_set(&p, &[n(1), n(2)])); // 4 undominated
        assert!(!is_connected_dominating_set(&p, &[]));
        assert!(!is_connected_dominating_set(&p, &[n(9)]));
        let two = union(&p, &named(1, "empty"));
        assert!(!is_connected_dominating_set(&two, &[n(1), n(2), n(3)]));
        assert!(is_connected_dominating_set(&two, &[n(1), n(2), n(3), n(5)]));
    }

    #[test]
    fn sizes_against_exact_respect_guha_khuller_bounds() {
        let mut worst = [0.0f64; 4];
        for g in corpus() {
            let opt = exact_min_cds(&g, 30).unwrap().len();
            let delta = (0..g.node_count())
                .map(|i| g.neighbors(NodeIndex::new(i)).count())
                .max()
                .unwrap_or(0);
            for (k, (name, f)) in algos().into_iter().take(4).enumerate() {
                let got = f(&g).unwrap().len();
                assert!(got >= opt, "{name} below the exact optimum");
                if opt > 0 {
                    let ratio = got as f64 / opt as f64;
                    worst[k] = worst[k].max(ratio);
                    // Proven for gk-pairs; observed (not proven) for the basic greedy.
                    assert!(
                        ratio <= 2.0 * harmonic(delta) + 2.0,
                        "{name}: {got} vs {opt}"
                    );
                }
            }
        }
        println!("worst ratio vs exact [greedy, gk-pairs, greedy+rr, gk-pairs+rr] = {worst:?}");
        assert!(worst.iter().all(|&w| w >= 1.0));
    }

    #[test]
    fn exact_known_optima() {
        assert_eq!(exact_min_cds(&named(7, "path"), 30).unwrap().len(), 5);
        assert_eq!(exact_min_cds(&named(8, "cycle"), 30).unwrap().len(), 6);
        assert_eq!(exact_min_cds(&named(6, "star"), 30).unwrap().len(), 1);
        assert_eq!(exact_min_cds(&named(6, "clique"), 30).unwrap().len(), 1);
        assert_eq!(exact_min_cds(&named(4, "empty"), 30).unwrap().len(), 4);
    }

    #[test]
    fn exact_rejects_large_components() {
        let g = named(12, "path");
        let e = exact_min_cds(&g, 10).unwrap_err();
        assert_eq!(
            topomap_traits::HasErrorKind::kind(&e),
            topomap_traits::ErrorKind::InvalidParameter
        );
        assert!(exact_min_cds(&g, 65).is_err());
        assert!(ExactCds { max_nodes: 10 }.reduce(&g).is_err());
    }

    #[test]
    fn redundancy_removal_never_grows_and_stays_valid() {
        for g in corpus() {
            for f in [greedy_cds::<&UnGraph<(), f64>>, guha_khuller_pairs] {
                let s = f(&g).unwrap();
                let r = remove_redundant(&g, &s).unwrap();
                assert!(r.len() <= s.len());
                assert!(r.iter().all(|x| s.contains(x)));
                assert!(is_connected_dominating_set(&g, &r));
            }
            // Starting from all nodes also yields a CDS.
            let all: Vec<NodeIndex> = g.node_indices().collect();
            let r = remove_redundant(&g, &all).unwrap();
            assert!(is_connected_dominating_set(&g, &r));
        }
        let p = named(3, "path");
        assert!(remove_redundant(&p, &[NodeIndex::new(7)]).is_err());
    }

    #[test]
    fn deterministic_results() {
        let g = rgg(500, 0.08, 3);
        for (_, f) in algos().into_iter().take(4) {
            assert_eq!(f(&g).unwrap(), f(&g.clone()).unwrap());
        }
    }

    #[test]
    fn empty_graph_gives_empty_set() {
        let g = UnGraph::<(), f64>::default();
        for (_, f) in algos() {
            assert!(f(&g).unwrap().is_empty());
        }
        assert!(is_connected_dominating_set(&g, &[]));
    }

    #[test]
    fn known_small_answers() {
        let n = NodeIndex::new;
        assert_eq!(greedy_cds(&named(6, "star")).unwrap(), vec![n(0)]);
        assert_eq!(greedy_cds(&named(1, "empty")).unwrap(), vec![n(0)]);
        assert_eq!(
            greedy_cds(&named(3, "empty")).unwrap(),
            vec![n(0), n(1), n(2)]
        );
        assert_eq!(greedy_cds(&named(5, "clique")).unwrap(), vec![n(0)]);
        assert_eq!(guha_khuller_pairs(&named(5, "path")).unwrap().len(), 3);
    }

    #[test]
    fn works_with_stable_graph_graphmap_and_directed_graphs() {
        let base = rgg(120, 0.16, 9);
        let want = greedy_cds(&base).unwrap();
        // StableUnGraph with holes: remove a node, results must avoid it and stay valid.
        let mut sg: StableUnGraph<(), f64> = StableUnGraph::from(base.clone());
        sg.remove_node(NodeIndex::new(5));
        for (name, s) in [
            ("greedy", greedy_cds(&sg).unwrap()),
            ("pairs", guha_khuller_pairs(&sg).unwrap()),
            (
                "rr",
                GreedyCds {
                    redundancy_removal: true,
                }
                .reduce(&sg)
                .unwrap(),
            ),
        ] {
            assert!(is_connected_dominating_set(&sg, &s), "{name}");
            assert!(!s.contains(&NodeIndex::new(5)));
        }
        // GraphMap with the same edges gives the same indices.
        let mut gm = UnGraphMap::<u32, f64>::new();
        for i in 0..base.node_count() as u32 {
            gm.add_node(i);
        }
        for e in base.raw_edges() {
            gm.add_edge(
                e.source().index() as u32,
                e.target().index() as u32,
                e.weight,
            );
        }
        let s = greedy_cds(&gm).unwrap();
        assert!(is_connected_dominating_set(&gm, &s));
        let as_idx: Vec<usize> = s.iter().map(|&x| x as usize).collect();
        assert_eq!(as_idx, want.iter().map(|x| x.index()).collect::<Vec<_>>());
        // A directed graph is read as undirected.
        let mut dg = petgraph::graph::DiGraph::<(), f64>::default();
        for _ in 0..base.node_count() {
            dg.add_node(());
        }
        for e in base.raw_edges() {
            dg.add_edge(e.source(), e.target(), e.weight);
        }
        assert_eq!(greedy_cds(&dg).unwrap(), want);
        assert!(is_connected_dominating_set(&dg, &want));
    }

    #[test]
    fn random_seeds_proptest_like_sweep() {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        for _ in 0..200 {
            let n = rng.random_range(1..14);
            let p = rng.random_range(0.05..0.8);
            let g = gnp(n, p, rng.random());
            let opt = exact_min_cds(&g, 30).unwrap();
            assert!(is_connected_dominating_set(&g, &opt));
            for (name, f) in algos().into_iter().take(4) {
                let s = f(&g).unwrap();
                assert!(is_connected_dominating_set(&g, &s), "{name}");
                assert!(s.len() >= opt.len());
            }
        }
    }
}
