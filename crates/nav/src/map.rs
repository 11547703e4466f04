//! The map, the perception bundle, view-to-node comparisons and the stop rule.

use std::sync::Arc;

use petgraph::graph::{NodeIndex, UnGraph};
use petgraph::visit::EdgeRef;
use rayon::prelude::*;
use topomap_graph::build::{ImageInput, evaluate_pair};
use topomap_traits::{
    CameraModel, Error, FeatureSet, HasErrorKind, ImageIndex, MatchParams, Matcher, Motion,
    Outcome, Result, Sift, Similarity, Verifier,
};

/// The navigation paper's link threshold on the inlier ratio: a view matches a node when
/// `S > 0.05`.
pub const LINK_THRESHOLD: f64 = 0.05;
/// Default of [`StopRule::SimilarityPeak::patience`]: steps without a new maximum of the goal
/// similarity before stopping.
pub const DEFAULT_STOP_PATIENCE: usize = 3;
/// Default of [`StopRule::SimilarityPeak::stop_similarity`]: a goal similarity at which the robot
/// is taken to stand at the goal image's position.
pub const DEFAULT_STOP_SIMILARITY: f64 = 0.9;

/// A map for navigation: the feature sets of the map images, the camera shared by the map and the
/// robot, and the similarity graph (node `i` = image `i`, edge weight = similarity `S > 0`).
#[derive(Debug, Clone)]
pub struct NavMap {
    features: Vec<FeatureSet<Sift>>,
    camera: Arc<dyn CameraModel>,
    graph: UnGraph<u32, f64>,
}

impl NavMap {
    /// A map from the feature sets of its images, the camera that took them (and that the robot
    /// drives with) and the similarity graph, e.g.
    /// `topomap_graph::build::AppearanceGraph::posed_similarity_graph()` (drivable edges only; the
    /// full `similarity_graph()` also works, but pure-rotation look-alikes then shorten the field).
    ///
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): a graph whose
    /// node count differs from the number of feature sets, an edge weight that is not finite and
    /// positive; ([`NonFinite`](topomap_traits::ErrorKind::NonFinite)) a map image with a
    /// non-finite keypoint. Messages name the image or edge.
    pub fn new(
        features: Vec<FeatureSet<Sift>>,
        camera: Arc<dyn CameraModel>,
        graph: UnGraph<u32, f64>,
    ) -> Result<NavMap> {
        if graph.node_count() != features.len() {
            return Err(Error::invalid(format!(
                "map: the similarity graph has {} nodes but there are {} feature sets (node i must \
                 be image i)",
                graph.node_count(),
                features.len()
            )));
        }
        for e in graph.edge_references() {
            let s = *e.weight();
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::invalid(format!(
                    "map: edge ({}, {}) has similarity {s}; weights must be finite and > 0",
                    e.source().index(),
                    e.target().index()
                )));
            }
        }
        for (i, f) in features.iter().enumerate() {
            f.check_finite(&format!("map image {i}"))?;
        }
        Ok(NavMap {
            features,
            camera,
            graph,
        })
    }

    /// Number of map images (nodes).
    pub fn len(&self) -> usize {
        self.features.len()
    }

    /// Whether the map has no image.
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }

    /// The similarity graph.
    pub fn graph(&self) -> &UnGraph<u32, f64> {
        &self.graph
    }

    /// The camera of the map and the robot.
    pub fn camera(&self) -> &dyn CameraModel {
        &*self.camera
    }

    /// The features of map image `i`.
    pub fn features(&self, i: usize) -> Option<&FeatureSet<Sift>> {
        self.features.get(i)
    }

    /// The nodes within `hops` edges of `node` (including `node`), sorted. O(V + E) worst case.
    pub fn neighbourhood(&self, node: usize, hops: usize) -> Vec<usize> {
        graph_neighbourhood(&self.graph, node, hops)
    }
}

/// Checks an odometry reading: finite numbers, distance ≥ 0.
pub(crate) fn check_odometry(o: Option<&Motion>) -> Result<()> {
    if let Some(m) = o
        && !m.is_valid()
    {
        return Err(Error::non_finite(format!(
            "odometry: {m:?} is not finite or has a negative distance"
        )));
    }
    Ok(())
}

/// The nodes within `hops` edges of `node` in `graph` (including `node`), sorted; empty for a
/// node out of range. O(V + E) worst case.
pub fn graph_neighbourhood(graph: &UnGraph<u32, f64>, node: usize, hops: usize) -> Vec<usize> {
    let n = graph.node_count();
    if node >= n {
        return Vec::new();
    }
    let mut seen = vec![false; n];
    let mut frontier = vec![node];
    if let Some(s) = seen.get_mut(node) {
        *s = true;
    }
    for _ in 0..hops {
        let mut next = Vec::new();
        for &u in &frontier {
            for v in graph.neighbors(NodeIndex::new(u)) {
                if let Some(s) = seen.get_mut(v.index())
                    && !*s
                {
                    *s = true;
                    next.push(v.index());
                }
            }
        }
        frontier = next;
    }
    seen.iter()
        .enumerate()
        .filter(|(_, s)| **s)
        .map(|(i, _)| i)
        .collect()
}

/// The links a robot can drive along: the edges of `graph` with similarity `≥ min_similarity`
/// that no chain of at most `bypass_hops` strictly stronger links bypasses — edge `(i, j)` is
/// dropped when such a chain joins `i` to `j` (with 2 hops this is Toussaint's relative
/// neighbourhood graph with `1/S` as the distance; `bypass_hops < 2`: only the threshold).
/// Node `i` stays node `i`; a connected graph stays connected (the maximum spanning tree of `S`
/// survives: its edges are never bypassed by stronger ones).
///
/// A panorama matches images far down a corridor, and `1/S` grows slower than the distance, so
/// the cheapest path of a dense map jumps along such far links, whose relative poses have little
/// parallax and which the robot loses as soon as it moves; the images in between link both ends
/// more strongly, so the rule drops those links without a tuned threshold.
///
/// Complexity: O(E · Δ^h) for maximum degree Δ and `h = bypass_hops` (stronger links only, so
/// far less in practice).
pub fn drivable_links(
    graph: &UnGraph<u32, f64>,
    min_similarity: f64,
    bypass_hops: usize,
) -> UnGraph<u32, f64> {
    let n = graph.node_count();
    let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for e in graph.edge_references() {
        let s = *e.weight();
        if !(s >= min_similarity) {
            continue;
        }
        let (a, b) = (e.source().index(), e.target().index());
        if let Some(v) = adj.get_mut(a) {
            v.push((b, s));
        }
        if let Some(v) = adj.get_mut(b) {
            v.push((a, s));
        }
    }
    for v in &mut adj {
        v.sort_by_key(|x| x.0);
    }
    graph.filter_map(
        |_, &w| Some(w),
        |id, &s| {
            let (a, b) = graph.edge_endpoints(id)?;
            let (a, b) = (a.index(), b.index());
            if !(s >= min_similarity) {
                return None;
            }
            if bypass_hops >= 2 {
                // Breadth-first over strictly stronger links, at most `bypass_hops` deep.
                let mut frontier = vec![a];
                let mut seen = vec![a];
                for _ in 0..bypass_hops {
                    let mut next = Vec::new();
                    for &u in &frontier {
                        for &(k, suk) in adj.get(u).map_or(&[][..], |v| v.as_slice()) {
                            if suk > s && !seen.contains(&k) {
                                if k == b {
                                    return None;
                                }
                                seen.push(k);
                                next.push(k);
                            }
                        }
                    }
                    frontier = next;
                    if frontier.is_empty() {
                        break;
                    }
                }
            }
            Some(s)
        },
    )
}

/// How the robot perceives: matcher, verifier, similarity measure and their parameters.
#[derive(Clone)]
pub struct Perception {
    /// Descriptor matcher (view = query, map image = train).
    pub matcher: Arc<dyn Matcher<Sift>>,
    /// Two-view verifier: `planar` on bearings for panoramas, `five-point` for pinhole views.
    pub verifier: Arc<dyn Verifier>,
    /// Similarity of the view to a node (the navigation paper's inlier ratio).
    pub similarity: Arc<dyn Similarity>,
    /// Ratio test of the matching.
    pub matching: MatchParams,
    /// σ_global in pixels for measures that need it (e.g. the map's, from the graph build).
    pub sigma_global: Option<f64>,
    /// A view matches a node when `S > link_threshold` (default [`LINK_THRESHOLD`]).
    pub link_threshold: f64,
    /// Shortlist for global localization: only its `index_k` best images are compared (all nodes
    /// when `None`). It must hold map image `i` under id `i`.
    pub index: Option<Arc<dyn ImageIndex<Sift>>>,
    /// Shortlist length for global localization with an index.
    pub index_k: usize,
}

impl std::fmt::Debug for Perception {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Perception")
            .field("matcher", &self.matcher.name())
            .field("verifier", &self.verifier.name())
            .field("similarity", &self.similarity.name())
            .field("matching", &self.matching)
            .field("sigma_global", &self.sigma_global)
            .field("link_threshold", &self.link_threshold)
            .field("index", &self.index.as_ref().map(|i| i.name().to_string()))
            .field("index_k", &self.index_k)
            .finish()
    }
}

/// The comparison of the current view with one map node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// The node.
    pub node: usize,
    /// Similarity of the view to the node.
    pub similarity: f64,
    /// Whether `similarity > link_threshold`.
    pub matched: bool,
    /// Heading from the robot towards the node (robot frame, radians), when the verifier gave a
    /// relative pose with outcome `Verified`.
    pub heading: Option<f64>,
}

impl Perception {
    /// A perception bundle with Lowe's ratio 0.8, no σ_global, the paper's link threshold and
    /// exhaustive global localization.
    pub fn new(
        matcher: Arc<dyn Matcher<Sift>>,
        verifier: Arc<dyn Verifier>,
        similarity: Arc<dyn Similarity>,
    ) -> Self {
        Perception {
            matcher,
            verifier,
            similarity,
            matching: MatchParams::default(),
            sigma_global: None,
            link_threshold: LINK_THRESHOLD,
            index: None,
            index_k: 10,
        }
    }

    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): invalid match
    /// parameters, a negative or non-finite σ_global or link threshold, `index_k = 0` with an
    /// index.
    pub fn check(&self) -> Result<()> {
        self.matching
            .check()
            .map_err(|e| Error::new(e.kind(), format!("perception.matching: {}", e.message())))?;
        if let Some(s) = self.sigma_global
            && !(s.is_finite() && s >= 0.0)
        {
            return Err(Error::invalid(format!(
                "perception.sigma_global must be finite and >= 0, got {s}"
            )));
        }
        if !(self.link_threshold.is_finite() && self.link_threshold >= 0.0) {
            return Err(Error::invalid(format!(
                "perception.link_threshold must be finite and >= 0, got {}",
                self.link_threshold
            )));
        }
        if self.index.is_some() && self.index_k == 0 {
            return Err(Error::invalid("perception.index_k must be > 0"));
        }
        Ok(())
    }

    /// Compares `view` with map node `node` (match, verify, score), with the given seed.
    ///
    /// Errors: `node` out of range; matcher, camera or verifier errors; a similarity that is not
    /// finite. Messages name the node.
    pub fn compare(
        &self,
        map: &NavMap,
        view: &FeatureSet<Sift>,
        node: usize,
        seed: u64,
    ) -> Result<Comparison> {
        let Some(f) = map.features(node) else {
            return Err(Error::invalid(format!(
                "node {node} is not in the map (0..{})",
                map.len()
            )));
        };
        let cam = map.camera();
        let a = ImageInput::with_camera(view, cam);
        let b = ImageInput::with_camera(f, cam);
        let rename = |e: Error| {
            Error::new(
                e.kind(),
                format!("comparing the view with node {node}: {}", e.message()),
            )
        };
        let rec = evaluate_pair(
            (map.len(), &a),
            (node, &b),
            &*self.matcher,
            &*self.verifier,
            &self.matching,
            Some(&*self.similarity),
            seed,
        )
        .map_err(rename)?;
        let s = self
            .similarity
            .similarity(&rec.evidence(self.sigma_global))
            .map_err(rename)?;
        if !s.is_finite() {
            return Err(Error::non_finite(format!(
                "comparing the view with node {node}: similarity {s}"
            )));
        }
        let heading = rec
            .verification
            .as_ref()
            .filter(|v| v.outcome == Outcome::Verified)
            .and_then(|v| v.model.as_ref())
            .and_then(|m| m.ground_heading())
            .filter(|h| h.is_finite());
        Ok(Comparison {
            node,
            similarity: s,
            matched: s > self.link_threshold,
            heading,
        })
    }

    /// Compares `view` with every node of `nodes` (each with [`comparison_seed`]`(seed, step,
    /// node)`), in order; in parallel with rayon (the result does not depend on the thread
    /// count, every comparison has its own seed).
    pub fn compare_all(
        &self,
        map: &NavMap,
        view: &FeatureSet<Sift>,
        nodes: &[usize],
        seed: u64,
        step: u64,
    ) -> Result<Vec<Comparison>> {
        nodes
            .par_iter()
            .map(|&j| self.compare(map, view, j, comparison_seed(seed, step, j)))
            .collect()
    }

    /// Global localization: the best-similarity node among all nodes (or the index's shortlist),
    /// `None` when none matches. Ties: the lower node index. Also returns all comparisons made.
    ///
    /// Complexity: one comparison per node (or per shortlisted node).
    pub fn localize(
        &self,
        map: &NavMap,
        view: &FeatureSet<Sift>,
        seed: u64,
        step: u64,
    ) -> Result<(Option<Comparison>, Vec<Comparison>)> {
        let nodes: Vec<usize> = match &self.index {
            None => (0..map.len()).collect(),
            Some(index) => {
                let mut v: Vec<usize> = index
                    .query(view, self.index_k)
                    .map_err(|e| {
                        Error::new(
                            e.kind(),
                            format!("global localization, index query: {}", e.message()),
                        )
                    })?
                    .into_iter()
                    .filter_map(|c| usize::try_from(c.image).ok())
                    .filter(|&i| i < map.len())
                    .collect();
                v.sort_unstable();
                v.dedup();
                v
            }
        };
        let all = self.compare_all(map, view, &nodes, seed, step)?;
        Ok((best_match(&all), all))
    }
}

/// The matched comparison with the highest similarity (ties: lower node), if any.
pub(crate) fn best_match(all: &[Comparison]) -> Option<Comparison> {
    all.iter()
        .filter(|c| c.matched)
        .fold(None, |best: Option<Comparison>, c| match best {
            Some(b) if b.similarity > c.similarity => Some(b),
            Some(b) if b.similarity == c.similarity && b.node < c.node => Some(b),
            _ => Some(*c),
        })
}

/// The seed of the comparison of the view of step `step` with node `node`: SplitMix64 of the three.
pub fn comparison_seed(seed: u64, step: u64, node: usize) -> u64 {
    let mut z = seed
        ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (node as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// When a controller declares [`Arrived`](topomap_traits::NavStatus::Arrived).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopRule {
    /// The navigation paper's rule: stop as soon as the subgoal (waypoint) is the goal. The robot
    /// then stands where the goal image first matches best among the neighbourhood — typically
    /// one map spacing or more before the goal image's position.
    SubgoalIsGoal,
    /// The default: once the subgoal is the goal, keep driving towards the goal image, tracking the
    /// similarity of the view to it; stop when it has not exceeded its maximum for `patience`
    /// consecutive steps after the goal became the best-matching node (it peaked: the robot passed
    /// the goal position, and since the heading
    /// to the goal then points back, it turns and oscillates around it), or when it exceeds
    /// `stop_similarity`. On a peak stop the [`WaypointFollower`](crate::WaypointFollower) first
    /// moves back to where the similarity peaked (dead reckoning over the odometry or the commands
    /// since then, one step reported as `Driving`, exempt from the turn limits), because with 10°
    /// per step it cannot circle the goal; the [`SubgoalNavigator`](crate::SubgoalNavigator)
    /// stops where it is. Chosen because the
    /// similarity is the only distance cue the map offers
    /// (the relative pose has no scale) and it is largest at the image's position.
    SimilarityPeak {
        /// Steps without a new maximum before stopping (≥ 1).
        patience: usize,
        /// Stop at once when the goal similarity exceeds this (in `(0, ∞]`).
        stop_similarity: f64,
    },
}

impl Default for StopRule {
    /// [`StopRule::SimilarityPeak`] with [`DEFAULT_STOP_PATIENCE`] and [`DEFAULT_STOP_SIMILARITY`].
    fn default() -> Self {
        StopRule::SimilarityPeak {
            patience: DEFAULT_STOP_PATIENCE,
            stop_similarity: DEFAULT_STOP_SIMILARITY,
        }
    }
}

impl StopRule {
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): `patience = 0`,
    /// `stop_similarity` NaN or not positive.
    pub fn check(&self) -> Result<()> {
        if let StopRule::SimilarityPeak {
            patience,
            stop_similarity,
        } = *self
        {
            if patience == 0 {
                return Err(Error::invalid("stop rule: patience must be >= 1"));
            }
            if !(stop_similarity > 0.0) {
                return Err(Error::invalid(format!(
                    "stop rule: stop_similarity must be > 0, got {stop_similarity}"
                )));
            }
        }
        Ok(())
    }
}

/// The state of the final approach under a [`StopRule`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Approach {
    /// Whether the subgoal has been the goal (sticky until reset).
    pub active: bool,
    tracking: bool,
    /// Pose `(x, y, yaw)` of the robot relative to where the goal similarity was best, in that
    /// pose's frame (x forward, y left), from the executed motions.
    offset: (f64, f64, f64),
    best: f64,
    since_best: usize,
}

impl Approach {
    /// Accounts for the motion executed since the last step (while the peak search runs).
    pub fn moved(&mut self, m: &Motion) {
        if !self.tracking || !m.is_valid() {
            return;
        }
        let (x, y, yaw) = self.offset;
        let yaw = yaw + m.turn;
        let a = yaw + m.direction;
        self.offset = (x + m.distance * a.cos(), y + m.distance * a.sin(), yaw);
    }

    /// Whether the peak search runs and the last goal similarity was below its maximum.
    pub fn past_peak(&self) -> bool {
        self.tracking && self.since_best > 0
    }

    /// The way back to where the goal similarity peaked, in the current robot frame:
    /// `(direction, distance)`; `None` when not searching a peak or already there.
    pub fn way_back(&self) -> Option<(f64, f64)> {
        let (x, y, yaw) = self.offset;
        let (s, c) = (-yaw).sin_cos();
        let (bx, by) = (c * -x - s * -y, s * -x + c * -y);
        let d = bx.hypot(by);
        (self.tracking && d > 1e-9 && d.is_finite()).then(|| (by.atan2(bx), d))
    }

    /// Feeds the goal similarity of this step (the subgoal is the goal; `at_goal`: the location,
    /// i.e. the best-matching node, is the goal); whether to stop now. The peak search starts at
    /// the first step with `at_goal`.
    pub fn update(&mut self, rule: &StopRule, goal_similarity: f64, at_goal: bool) -> bool {
        self.active = true;
        match *rule {
            StopRule::SubgoalIsGoal => true,
            StopRule::SimilarityPeak {
                patience,
                stop_similarity,
            } => {
                if goal_similarity > stop_similarity {
                    return true;
                }
                if !self.tracking && !at_goal {
                    return false;
                }
                let first = !self.tracking;
                self.tracking = true;
                if first || goal_similarity > self.best {
                    self.best = goal_similarity;
                    self.since_best = 0;
                    self.offset = (0.0, 0.0, 0.0);
                } else {
                    self.since_best += 1;
                }
                self.since_best >= patience
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A corridor of `n` images 1 m apart: neighbours S = 0.3, two apart 0.2, plus a far link
    /// 0–(n−1) of `far` and a weak link 1–3 below the threshold.
    fn corridor(n: usize, far: f64) -> UnGraph<u32, f64> {
        let mut g = UnGraph::<u32, f64>::new_undirected();
        let nodes: Vec<_> = (0..n as u32).map(|i| g.add_node(i)).collect();
        for i in 0..n - 1 {
            g.add_edge(nodes[i], nodes[i + 1], 0.3);
        }
        for i in 0..n - 2 {
            g.add_edge(nodes[i], nodes[i + 2], 0.2);
        }
        g.add_edge(nodes[0], nodes[n - 1], far);
        g
    }

    fn has(g: &UnGraph<u32, f64>, a: usize, b: usize) -> bool {
        g.find_edge(NodeIndex::new(a), NodeIndex::new(b)).is_some()
    }

    #[test]
    fn drivable_links_drop_far_links_bypassed_by_stronger_chains() {
        let g = corridor(6, 0.12);
        // 0–5 is bypassed by 0–1–2–3–4–5 (5 hops of 0.3) and by 0–2–4–5 (3 hops > 0.12).
        let d = drivable_links(&g, 0.1, 3);
        assert!(!has(&d, 0, 5));
        // Two-apart links are bypassed by the two 0.3 links between them (relative neighbourhood).
        assert!(!has(&d, 0, 2) && !has(&d, 3, 5));
        for i in 0..5 {
            assert!(has(&d, i, i + 1), "neighbour link {i}–{} kept", i + 1);
        }
        assert_eq!(d.node_count(), 6);
        assert_eq!(petgraph::algo::connected_components(&d), 1);
        // Fewer hops than the shortest stronger chain keep the far link: 0–2–4–5 needs 3.
        let d2 = drivable_links(&g, 0.1, 2);
        assert!(has(&d2, 0, 5) && !has(&d2, 0, 2));
        // A far link stronger than every link of the chain is never bypassed.
        assert!(has(&drivable_links(&corridor(6, 0.5), 0.1, 8), 0, 5));
        // Below 2 hops only the threshold applies.
        let t = drivable_links(&g, 0.25, 0);
        assert_eq!(t.edge_count(), 5);
        assert_eq!(drivable_links(&g, 0.0, 0).edge_count(), g.edge_count());
    }

    #[test]
    fn drivable_links_keep_the_maximum_spanning_tree() {
        // However deep the search, a connected graph stays connected.
        for n in 3..9 {
            for far in [0.05, 0.12, 0.25, 0.4] {
                let d = drivable_links(&corridor(n, far), 0.0, 16);
                assert_eq!(
                    petgraph::algo::connected_components(&d),
                    1,
                    "n {n} far {far}"
                );
            }
        }
    }

    #[test]
    fn comparison_seed_depends_on_every_input() {
        let s = comparison_seed(1, 2, 3);
        assert_eq!(s, comparison_seed(1, 2, 3));
        assert_ne!(s, comparison_seed(0, 2, 3));
        assert_ne!(s, comparison_seed(1, 3, 3));
        assert_ne!(s, comparison_seed(1, 2, 4));
        assert_ne!(comparison_seed(0, 1, 2), comparison_seed(0, 2, 1));
    }

    #[test]
    fn approach_stops_after_the_peak_or_above_the_threshold() {
        let rule = StopRule::SimilarityPeak {
            patience: 2,
            stop_similarity: 0.9,
        };
        let mut a = Approach::default();
        let seq = [0.2, 0.3, 0.5, 0.4, 0.45];
        let stops: Vec<bool> = seq.iter().map(|&s| a.update(&rule, s, true)).collect();
        assert_eq!(stops, [false, false, false, false, true]);
        let mut b = Approach::default();
        assert!(!b.update(&rule, 0.5, true));
        assert!(b.update(&rule, 0.95, false));
        let mut c = Approach::default();
        assert!(c.update(&StopRule::SubgoalIsGoal, 0.0, false));
        assert_eq!(c.way_back(), None);
        // The peak search waits until the goal is the best match.
        let mut d = Approach::default();
        for _ in 0..5 {
            assert!(!d.update(&rule, 0.1, false));
        }
        assert!(!d.update(&rule, 0.3, true));
        assert!(!d.update(&rule, 0.2, false));
        assert!(d.update(&rule, 0.2, false));
    }

    #[test]
    fn way_back_returns_to_the_peak() {
        let rule = StopRule::default();
        let mut a = Approach::default();
        assert!(!a.update(&rule, 0.5, true));
        // Turn left 90° and drive 1 m, then turn right 90° and drive 1 m: the peak is at
        // (-1, -1) in the body frame... i.e. behind-right, √2 away.
        let m = |turn: f64| Motion {
            turn,
            direction: 0.0,
            distance: 1.0,
        };
        a.moved(&m(std::f64::consts::FRAC_PI_2));
        a.moved(&m(-std::f64::consts::FRAC_PI_2));
        let (dir, d) = a.way_back().unwrap();
        assert!((d - 2f64.sqrt()).abs() < 1e-12);
        assert!((dir + 0.75 * std::f64::consts::PI).abs() < 1e-12, "{dir}");
        // A new maximum resets the way back.
        assert!(!a.update(&rule, 0.6, true));
        assert_eq!(a.way_back(), None);
    }

    #[test]
    fn stop_rule_check_rejects_nonsense() {
        assert!(StopRule::default().check().is_ok());
        let bad = StopRule::SimilarityPeak {
            patience: 0,
            stop_similarity: 0.9,
        };
        assert!(bad.check().is_err());
        let bad = StopRule::SimilarityPeak {
            patience: 1,
            stop_similarity: f64::NAN,
        };
        assert!(bad.check().is_err());
    }
}
