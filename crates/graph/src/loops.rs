//! Loop constraints on the relative poses of an appearance graph: a pose that the triangles of
//! the graph contradict is corrected or withdrawn.
//!
//! Two views cannot always tell a repeated pattern from the scene. On a floor or ceiling of
//! identical tiles a camera that moved along the tiles' axis sees, at its new place, the same
//! picture it saw before: the best matches pair each tile with the one that sits where it sat
//! relative to the camera, a whole number of tiles on. Those matches are consistent with the true
//! rotation and a translation along the true axis, and their small left-over parallax (the
//! remainder of the move after the whole tiles, of either sign) decides the sign of the
//! translation by cheirality: the heading comes out reversed (≈ π off), with hundreds of inliers
//! and a significance no threshold separates from a true link. A scene symmetric under a half
//! turn (a tiled corridor with the same doors on both sides) can also give the rotation off by π.
//! The fidelity harness found both on the generated buildings (benches/README.md, "Heading
//! reversals").
//!
//! The graph holds what two views cannot: the other images. For a triangle of posed edges
//! `(a, b, c)`, the rotations must compose (`R_ab ≈ R_cb R_ac`), and the direction from `a` to `b`
//! must lie between the directions from `a` to `c` and from `c` to `b` (all in `a`'s frame: `b`'s
//! centre is a positive combination of the two legs). On the unit sphere that is the condition
//! that `w` lies on the shorter great-circle arc from `u` to `v`, measured by the excess
//! `∠(u, w) + ∠(w, v) − ∠(u, v) ≥ 0` (zero on the arc). Disambiguation by loop constraints is
//! the standard answer to duplicate structure in structure from motion (Zach, Klopschitz and
//! Pollefeys, CVPR 2010).
//!
//! Loops alone do not settle it: along a tiled corridor every link whose length is close to a
//! whole number of tiles is reversed, and the triangles of reversed links close among themselves
//! (a configuration and its mirror image have the same angles). What tells the two apart is the
//! parallax of the support ([`Verification::parallax`](topomap_traits::Verification::parallax)):
//! the tile-shifted matches behave as points at infinity (a few pixels once the rotation is
//! taken out), true near points do not. So a link is judged only by triangles whose other two
//! legs are better determined than it is. What no loop can see is a mirror image that is
//! consistent in every triangle (links across a symmetric corridor all off by the same half turn:
//! two of them compose to the truth).
//!
//! The rule ([`check_poses`]), for every posed edge, over the triangles whose other two edges are
//! posed and have more than [`LOOP_PARALLAX_RATIO`] times its parallax, all read from the poses
//! as the verifier gave them (one pass, so the result does not depend on the order of the edges):
//! - a triangle's rotation loop closes when its error is at most [`LOOP_ROTATION_TOLERANCE`];
//! - among the triangles whose rotation closes, a triangle votes for the edge's direction when its
//!   excess is at most [`LOOP_DIRECTION_TOLERANCE`] and the reversed direction's excess exceeds
//!   [`LOOP_DIRECTION_MARGIN`], and against it in the opposite case (a triangle whose third image
//!   lies beyond one end has both excesses small, and does not vote);
//! - an edge whose rotation fails in more triangles than it closes (and in at least
//!   [`LOOP_MIN_VOTES`]) loses its pose (outcome unchanged: the images are related, the pose is not
//!   known);
//! - otherwise an edge with at least [`LOOP_MIN_VOTES`] votes against its direction and more than
//!   twice as many against as for gets the reversed translation (`t → −t`: the other sign of the
//!   same essential matrix, which the cheirality of its inliers had rejected).

use petgraph::graph::{EdgeIndex, NodeIndex};
use petgraph::visit::EdgeRef;
use topomap_traits::{Outcome, RelativePose, angle_between as angle};

use crate::build::{AppearanceGraph, invert_pose};

/// Largest rotation error (radians, 0.1 ≈ 5.7°) of a triangle's composed rotations that counts as
/// closing the loop.
pub const LOOP_ROTATION_TOLERANCE: f64 = 0.1;
/// Largest excess (radians, ≈ 14°) at which a triangle accepts a direction.
pub const LOOP_DIRECTION_TOLERANCE: f64 = 0.25;
/// Smallest excess (radians, ≈ 29°) of the other direction for a triangle to vote.
pub const LOOP_DIRECTION_MARGIN: f64 = 0.5;
/// Votes (triangles) an edge needs before its pose is changed. One is enough: a vote comes only
/// from a triangle of two better-determined legs that closes the rotation loop and leaves the
/// other direction at least [`LOOP_DIRECTION_MARGIN`] off (a link of two corridor steps has one
/// image between its ends).
pub const LOOP_MIN_VOTES: usize = 1;
/// A triangle judges an edge only when both of its other legs have more than this multiple of
/// the edge's parallax ([`PairEdge::parallax`](crate::build::PairEdge::parallax)): the better
/// determined links judge the worse, never the other way round.
pub const LOOP_PARALLAX_RATIO: f64 = 2.0;

/// What [`check_poses`] changed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoopReport {
    /// Posed edges judged by at least one triangle (of two better-determined posed legs).
    pub checked: usize,
    /// Edges whose translation was reversed, as `(a, b)` with `a < b`.
    pub reversed: Vec<(u32, u32)>,
    /// Edges whose pose was withdrawn (rotation contradicted), as `(a, b)` with `a < b`.
    pub withdrawn: Vec<(u32, u32)>,
}

impl LoopReport {
    /// Adds another report's counts and links (kept sorted).
    pub fn add(&mut self, other: LoopReport) {
        self.checked += other.checked;
        self.reversed.extend(other.reversed);
        self.withdrawn.extend(other.withdrawn);
        self.reversed.sort_unstable();
        self.withdrawn.sort_unstable();
    }
}

/// The posed links a loop check reads: the appearance graph of a batch build, or the links an
/// online builder made (`topomap_map::online`).
pub trait PosedLinks {
    /// The images linked to image `a` (any order: the votes are counts).
    fn neighbours(&self, a: usize) -> Vec<usize>;
    /// The link between `from` and `to`, when there is one: its verified pose from `from`'s
    /// camera to `to`'s (`None` when the link has no verified pose) and its parallax in pixels
    /// (0 when unknown: such a link judges no other).
    fn link(&self, from: usize, to: usize) -> Option<(Option<RelativePose>, f64)>;
}

/// What the triangles of one link say ([`link_votes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Votes {
    /// Triangles whose rotation loop closes.
    pub close: usize,
    /// Triangles whose rotation loop fails.
    pub fail: usize,
    /// Closing triangles that vote for the link's direction.
    pub pro: usize,
    /// Closing triangles that vote against it.
    pub against: usize,
}

/// What the loop constraints do to a link ([`decide`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopDecision {
    /// No triangle of better-determined legs judged the link.
    Unjudged,
    /// The pose stands.
    Keep,
    /// The translation is reversed (`t → −t`).
    Reverse,
    /// The pose is withdrawn (the link stays).
    Withdraw,
}

/// The rule of the [module](self) on a link's votes.
pub fn decide(v: &Votes) -> LoopDecision {
    if v.close + v.fail == 0 {
        LoopDecision::Unjudged
    } else if v.fail >= LOOP_MIN_VOTES && v.fail > v.close {
        LoopDecision::Withdraw
    } else if v.against >= LOOP_MIN_VOTES && v.against > 2 * v.pro {
        LoopDecision::Reverse
    } else {
        LoopDecision::Keep
    }
}

/// The votes of link `(a, b)`'s triangles among `links` (see the [module](self)); `None` when the
/// link does not exist or has no verified pose.
pub fn link_votes(links: &impl PosedLinks, a: usize, b: usize) -> Option<Votes> {
    let (ab, parallax_ab) = links.link(a, b)?;
    let ab = ab?;
    let w = ab.direction_to_other();
    let judged = LOOP_PARALLAX_RATIO * parallax_ab;
    let mut v = Votes::default();
    for c in links.neighbours(a) {
        if c == b || c == a {
            continue;
        }
        let (Some((ac, pac)), Some((cb, pcb))) = (links.link(a, c), links.link(c, b)) else {
            continue;
        };
        if pac <= judged || pcb <= judged {
            continue;
        }
        let (Some(ac), Some(cb)) = (ac, cb) else {
            continue;
        };
        let composed = cb.rotation * ac.rotation;
        if composed.angle_to(&ab.rotation) > LOOP_ROTATION_TOLERANCE {
            v.fail += 1;
            continue;
        }
        v.close += 1;
        let u = ac.direction_to_other();
        let vv = ac.rotation.inverse() * cb.direction_to_other();
        let uv = angle(&u, &vv);
        let excess = angle(&u, &w) + angle(&w, &vv) - uv;
        let reversed = angle(&u, &-w) + angle(&-w, &vv) - uv;
        if excess <= LOOP_DIRECTION_TOLERANCE && reversed > LOOP_DIRECTION_MARGIN {
            v.pro += 1;
        } else if reversed <= LOOP_DIRECTION_TOLERANCE && excess > LOOP_DIRECTION_MARGIN {
            v.against += 1;
        }
    }
    Some(v)
}

impl PosedLinks for AppearanceGraph {
    fn neighbours(&self, a: usize) -> Vec<usize> {
        let a = NodeIndex::new(a);
        self.graph
            .edges(a)
            .map(|e| {
                if e.source() == a {
                    e.target().index()
                } else {
                    e.source().index()
                }
            })
            .collect()
    }

    fn link(&self, from: usize, to: usize) -> Option<(Option<RelativePose>, f64)> {
        let e = self
            .graph
            .find_edge(NodeIndex::new(from), NodeIndex::new(to))?;
        let w = self.graph.edge_weight(e)?;
        let pose = w
            .pose()
            .filter(|_| w.outcome == Some(Outcome::Verified))
            // The stored pose maps the lower image index to the higher.
            .map(|p| if from < to { p } else { invert_pose(&p) });
        let parallax = w.parallax.filter(|p| p.is_finite()).unwrap_or(0.0);
        Some((pose, parallax))
    }
}

/// Applies the loop constraints of the [module](self) to the poses of `graph`'s edges and says
/// what changed. Deterministic: every edge's votes are read from the poses before any change.
///
/// Complexity: O(Σ_edges deg(a)) triangle look-ups.
pub fn check_poses(graph: &mut AppearanceGraph) -> LoopReport {
    let mut report = LoopReport::default();
    let decisions: Vec<(EdgeIndex, LoopDecision)> = graph
        .graph
        .edge_indices()
        .filter_map(|e| {
            let (x, y) = graph.graph.edge_endpoints(e)?;
            let v = link_votes(&*graph, x.index(), y.index())?;
            Some((e, decide(&v)))
        })
        .collect();
    for (e, decision) in decisions {
        if decision == LoopDecision::Unjudged {
            continue;
        }
        report.checked += 1;
        let Some((x, y)) = graph.graph.edge_endpoints(e) else {
            continue;
        };
        let key = (
            x.index().min(y.index()) as u32,
            x.index().max(y.index()) as u32,
        );
        let Some(model) = graph
            .graph
            .edge_weight_mut(e)
            .and_then(|w| w.model.as_mut())
        else {
            continue;
        };
        match decision {
            LoopDecision::Withdraw => {
                model.pose = None;
                report.withdrawn.push(key);
            }
            LoopDecision::Reverse => {
                if let Some(p) = model.pose.as_mut() {
                    p.translation = -p.translation;
                    report.reversed.push(key);
                }
            }
            LoopDecision::Keep | LoopDecision::Unjudged => {}
        }
    }
    report.reversed.sort_unstable();
    report.withdrawn.sort_unstable();
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::build::PairEdge;
    use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
    use petgraph::graph::UnGraph;
    use topomap_traits::{ModelKind, TwoViewModel};

    /// A camera: ground position `(x, z)` and yaw `θ` about y.
    type Cam = (f64, f64, f64);

    /// The pose from camera `a` to camera `b` (`x_b = R x_a + t`).
    fn relative(a: Cam, b: Cam) -> RelativePose {
        let ra = Rotation3::from_axis_angle(&Vector3::y_axis(), a.2);
        let rb = Rotation3::from_axis_angle(&Vector3::y_axis(), b.2);
        let (ca, cb) = (Vector3::new(a.0, 0.0, a.1), Vector3::new(b.0, 0.0, b.1));
        RelativePose {
            rotation: rb.inverse() * ra,
            translation: Unit::new_normalize(rb.inverse() * (ca - cb)),
        }
    }

    /// Parallaxes (pixels) that vary from link to link, 5–95 px.
    fn parallax_of(a: usize, b: usize) -> f64 {
        5.0 + 9.0 * ((7 * a + 3 * b) % 11) as f64
    }

    /// The edge `(a, b)`.
    fn edge(g: &AppearanceGraph, a: usize, b: usize) -> EdgeIndex {
        g.graph
            .find_edge(NodeIndex::new(a), NodeIndex::new(b))
            .unwrap()
    }

    /// The votes of edge `e` as `(close, fail, pro, against)`.
    fn votes(g: &AppearanceGraph, e: EdgeIndex) -> Option<(usize, usize, usize, usize)> {
        let (x, y) = g.graph.edge_endpoints(e)?;
        let v = link_votes(g, x.index(), y.index())?;
        Some((v.close, v.fail, v.pro, v.against))
    }

    /// Reverses the translation of link `(a, b)`.
    fn reverse(g: &mut AppearanceGraph, a: usize, b: usize) {
        let e = edge(g, a, b);
        if let Some(p) = g.graph[e].model.as_mut().and_then(|m| m.pose.as_mut()) {
            p.translation = -p.translation;
        }
    }

    /// Makes the link `(a, b)` one whose support is as good as at infinity (1 px of parallax).
    fn weak(g: &mut AppearanceGraph, a: usize, b: usize) {
        let e = edge(g, a, b);
        g.graph[e].parallax = Some(1.0);
    }

    /// The graph of `cams` with an edge for every pair in `edges` (lower index first).
    fn graph(cams: &[Cam], edges: &[(usize, usize)]) -> AppearanceGraph {
        let mut g = UnGraph::new_undirected();
        for i in 0..cams.len() {
            g.add_node(i as u32);
        }
        for &(a, b) in edges {
            g.add_edge(
                NodeIndex::new(a),
                NodeIndex::new(b),
                PairEdge {
                    similarity: 1.0,
                    tentative: 100,
                    inliers: 50,
                    outcome: Some(Outcome::Verified),
                    model: Some(TwoViewModel {
                        kind: ModelKind::PlanarEssential,
                        matrix: Matrix3::identity(),
                        pose: Some(relative(cams[a], cams[b])),
                    }),
                    record: 0,
                    parallax: Some(parallax_of(a, b)),
                },
            );
        }
        AppearanceGraph {
            graph: g,
            records: Vec::new(),
            sigma_global: None,
            similarity: "test".into(),
            loops: LoopReport::default(),
        }
    }

    fn pose_of(g: &AppearanceGraph, a: usize, b: usize) -> Option<RelativePose> {
        let e = g.graph.find_edge(NodeIndex::new(a), NodeIndex::new(b))?;
        g.graph.edge_weight(e)?.pose()
    }

    /// A corridor: eight cameras on a line 1.25 m apart with random-looking yaws, and every pair
    /// within 5 m linked.
    fn corridor() -> (Vec<Cam>, Vec<(usize, usize)>) {
        let cams: Vec<Cam> = (0..8)
            .map(|i| (1.25 * i as f64, 0.05 * (i % 3) as f64, 0.7 * i as f64 - 2.0))
            .collect();
        let mut edges = Vec::new();
        for a in 0..8 {
            for b in a + 1..8 {
                if (b - a) as f64 * 1.25 <= 5.0 {
                    edges.push((a, b));
                }
            }
        }
        (cams, edges)
    }

    #[test]
    fn consistent_poses_are_left_alone() {
        let (cams, edges) = corridor();
        let mut g = graph(&cams, &edges);
        let before: Vec<_> = edges.iter().map(|&(a, b)| pose_of(&g, a, b)).collect();
        let report = check_poses(&mut g);
        assert!(report.checked > 0, "{report:?}");
        assert!(report.reversed.is_empty() && report.withdrawn.is_empty());
        let after: Vec<_> = edges.iter().map(|&(a, b)| pose_of(&g, a, b)).collect();
        assert_eq!(before, after);
    }

    #[test]
    fn a_reversed_translation_along_a_corridor_is_turned_back() {
        let (cams, edges) = corridor();
        let mut g = graph(&cams, &edges);
        let truth = pose_of(&g, 1, 5).unwrap();
        weak(&mut g, 1, 5);
        reverse(&mut g, 1, 5);
        let report = check_poses(&mut g);
        assert_eq!(report.reversed, vec![(1, 5)]);
        assert!(report.withdrawn.is_empty());
        let fixed = pose_of(&g, 1, 5).unwrap();
        assert!(fixed.translation_error(&truth) < 1e-12);
        assert!(fixed.rotation_error(&truth) < 1e-12);
    }

    #[test]
    fn the_tiled_corridor_every_even_link_reversed_is_mended_by_the_odd_ones() {
        // What the fidelity harness found: links whose length is close to a whole number of
        // tiles are reversed and weakly determined (they close triangles among themselves); the
        // others are right and well determined.
        let (cams, edges) = corridor();
        let mut g = graph(&cams, &edges);
        let mut truth = Vec::new();
        for &(a, b) in &edges {
            let e = edge(&g, a, b);
            truth.push(pose_of(&g, a, b).unwrap());
            let w = &mut g.graph[e];
            if (b - a) % 2 == 0 {
                w.parallax = Some(2.0);
                if let Some(p) = w.model.as_mut().and_then(|m| m.pose.as_mut()) {
                    p.translation = -p.translation;
                }
            } else {
                w.parallax = Some(30.0);
            }
        }
        let report = check_poses(&mut g);
        let even: Vec<(u32, u32)> = edges
            .iter()
            .filter(|(a, b)| (b - a) % 2 == 0)
            .map(|&(a, b)| (a as u32, b as u32))
            .collect();
        assert_eq!(report.reversed, even);
        for (&(a, b), t) in edges.iter().zip(&truth) {
            assert!(
                pose_of(&g, a, b).unwrap().translation_error(t) < 1e-9,
                "({a}, {b})"
            );
        }
    }

    #[test]
    fn a_rotation_off_by_a_half_turn_loses_its_pose_and_keeps_its_link() {
        let (cams, edges) = corridor();
        let mut g = graph(&cams, &edges);
        let e = edge(&g, 2, 4);
        weak(&mut g, 2, 4);
        if let Some(p) = g.graph[e].model.as_mut().and_then(|m| m.pose.as_mut()) {
            p.rotation =
                Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI) * p.rotation;
        }
        let report = check_poses(&mut g);
        assert_eq!(report.withdrawn, vec![(2, 4)]);
        assert!(report.reversed.is_empty());
        assert!(pose_of(&g, 2, 4).is_none());
        assert_eq!(g.graph[e].outcome, Some(Outcome::Verified));
        assert_eq!(g.graph.edge_count(), edges.len());
    }

    #[test]
    fn a_third_image_beyond_an_end_does_not_vote_and_one_between_does() {
        let cams = [(0.0, 0.0, 0.3), (1.0, 0.0, -0.4), (2.0, 0.0, 1.0)];
        // Seen from edge 0–1, image 2 lies beyond image 1: both directions close the triangle.
        let mut consistent = graph(&cams, &[(0, 1), (0, 2), (1, 2)]);
        weak(&mut consistent, 0, 1);
        let e01 = edge(&consistent, 0, 1);
        assert_eq!(votes(&consistent, e01), Some((1, 0, 0, 0)));
        // Seen from edge 0–2, image 1 lies between: the reversed direction is voted down.
        let mut g = graph(&cams, &[(0, 1), (0, 2), (1, 2)]);
        weak(&mut g, 0, 2);
        let truth = pose_of(&g, 0, 2).unwrap();
        reverse(&mut g, 0, 2);
        assert_eq!(votes(&g, edge(&g, 0, 2)), Some((1, 0, 0, 1)));
        let report = check_poses(&mut g);
        assert_eq!(report.reversed, vec![(0, 2)]);
        assert!(pose_of(&g, 0, 2).unwrap().translation_error(&truth) < 1e-9);
    }

    #[test]
    fn a_link_is_not_judged_by_legs_no_better_determined_than_itself() {
        let cams = [(0.0, 0.0, 0.3), (1.0, 0.0, -0.4), (2.0, 0.0, 1.0)];
        let mut g = graph(&cams, &[(0, 1), (0, 2), (1, 2)]);
        for w in g.graph.edge_weights_mut() {
            w.parallax = Some(10.0);
        }
        reverse(&mut g, 0, 2);
        let before = pose_of(&g, 0, 2);
        let report = check_poses(&mut g);
        assert_eq!(report, LoopReport::default());
        assert_eq!(pose_of(&g, 0, 2), before);
    }

    #[test]
    fn edges_without_a_verified_pose_neither_vote_nor_change() {
        let (cams, edges) = corridor();
        let mut g = graph(&cams, &edges);
        for w in g.graph.edge_weights_mut() {
            w.outcome = Some(Outcome::Planar);
        }
        let report = check_poses(&mut g);
        assert_eq!(report, LoopReport::default());
    }
}
