//! The navigation paper's controller: greedy subgoals on a Dijkstra cost-to-go field.

use std::sync::Arc;

use petgraph::graph::{NodeIndex, UnGraph};
use topomap_graph::plan::dijkstra_cost_to_go;
use topomap_traits::{Error, FeatureSet, Motion, NavStatus, NavStep, Navigator, Result, Sift};

use crate::filter::{HeadingFilter, clamp_abs};
use crate::map::{
    Approach, Comparison, NavMap, Perception, StopRule, best_match, check_odometry, drivable_links,
    graph_neighbourhood,
};

/// Forward step per control cycle, metres.
pub const DEFAULT_STEP_DISTANCE: f64 = 0.25;
/// Consecutive failed headings before a global relocalization (the navigation paper's 10).
pub const MAX_FAILED_HEADINGS: usize = 10;
/// Measurements kept by the heading filter.
pub const DEFAULT_FILTER_LENGTH: usize = 5;
/// Weight ratio between consecutive measurements of the heading filter (newest weight 1).
pub const DEFAULT_FILTER_DECAY: f64 = 0.5;

/// Parameters of the [`SubgoalNavigator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubgoalParams {
    /// Base seed of the comparisons ([`comparison_seed`](crate::comparison_seed)).
    pub seed: u64,
    /// Candidates each step: the nodes within `hops` edges of the location and of the last
    /// subgoal (≥ 1; default 1, the paper's neighbours).
    pub hops: usize,
    /// Forward distance per step, metres (> 0; default [`DEFAULT_STEP_DISTANCE`]).
    pub step_distance: f64,
    /// Largest turn per step, radians (> 0; default π, i.e. unlimited).
    pub max_turn: f64,
    /// Heading measurements kept by the filter (≥ 1).
    pub filter_length: usize,
    /// Recency weighting of the filter, weight `decay^age`, in `(0, 1]`.
    pub filter_decay: f64,
    /// Consecutive failed headings (no matching candidate or no relative pose) before a global
    /// relocalization (≥ 1; default [`MAX_FAILED_HEADINGS`]).
    pub max_failed_headings: usize,
    /// When to stop.
    pub stop: StopRule,
    /// Command while lost (global localization failed); default [`Motion::STOP`].
    pub lost_motion: Motion,
    /// How the subgoal is chosen among the matching candidates.
    pub selection: Selection,
    /// Map edges weaker than this are left out of the cost-to-go field, and views matching a
    /// candidate more weakly do not make it a subgoal (≥ 0; default
    /// [`DEFAULT_PLAN_MIN_SIMILARITY`]; 0 keeps every edge, the paper). Weak edges link far images:
    /// `1/S` grows slower than the distance along a corridor, so the cheapest field follows long
    /// weak jumps whose relative poses have little parallax and unreliable headings.
    pub plan_min_similarity: f64,
    /// The cost-to-go field and the candidates use only the links that no chain of at most this
    /// many stronger links bypasses ([`drivable_links`](crate::drivable_links)); 0: every link
    /// above `plan_min_similarity` (the paper, with 0). Default [`DEFAULT_BYPASS_HOPS`].
    pub plan_bypass_hops: usize,
}

/// Default of [`SubgoalParams::plan_bypass_hops`] (and of the waypoint follower's): along the
/// office corridor an image links to one 8 m away (`S ≈ 0.12`) about half as strongly as to its
/// neighbour 1 m away (`S ≈ 0.22`), and `1/S` makes the far link cheaper than the eight near
/// ones; a chain of a few stronger links joins the two ends and removes it.
pub const DEFAULT_BYPASS_HOPS: usize = 6;

/// Default of [`SubgoalParams::plan_min_similarity`]: twice the link threshold. In the simulated
/// office, images 1 m apart score 0.3–0.5 and the links through doors up to 0.27, while the far
/// corridor links that mislead the heading score 0.05–0.1.
pub const DEFAULT_PLAN_MIN_SIMILARITY: f64 = 0.1;

/// How [`SubgoalNavigator`] picks the subgoal among the candidates the view matches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Selection {
    /// The navigation paper's rule: the lowest cost-to-go `D_j`. It takes any matching node with
    /// a lower `D`, however weak the match: in the crate's synthetic room it steered at the goal
    /// itself from 2.5 m away on a match of `S = 0.10`, whose headings swung by ±1.5 rad.
    CostToGo,
    /// The first hop of the cheapest path from the view itself: the lowest `1/S(view, j) + D_j`,
    /// as if the view were a node of the map linked to its matches with the same `1/S` costs, so
    /// a far, weak match costs what its weak link costs. The default.
    #[default]
    ViaView,
}

impl Default for SubgoalParams {
    fn default() -> Self {
        SubgoalParams {
            seed: 0,
            hops: 1,
            step_distance: DEFAULT_STEP_DISTANCE,
            max_turn: std::f64::consts::PI,
            filter_length: DEFAULT_FILTER_LENGTH,
            filter_decay: DEFAULT_FILTER_DECAY,
            max_failed_headings: MAX_FAILED_HEADINGS,
            stop: StopRule::default(),
            lost_motion: Motion::STOP,
            selection: Selection::default(),
            plan_min_similarity: DEFAULT_PLAN_MIN_SIMILARITY,
            plan_bypass_hops: DEFAULT_BYPASS_HOPS,
        }
    }
}

impl SubgoalParams {
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)) naming the field:
    /// `hops`, `filter_length` or `max_failed_headings` of 0; `step_distance` or `max_turn` not
    /// finite and positive; `filter_decay` outside `(0, 1]`; an invalid stop rule or lost motion.
    pub fn check(&self) -> Result<()> {
        if self.hops == 0 {
            return Err(Error::invalid("subgoal params: hops must be >= 1"));
        }
        if !(self.step_distance.is_finite() && self.step_distance > 0.0) {
            return Err(Error::invalid(format!(
                "subgoal params: step_distance must be finite and > 0, got {}",
                self.step_distance
            )));
        }
        if !(self.max_turn.is_finite() && self.max_turn > 0.0) {
            return Err(Error::invalid(format!(
                "subgoal params: max_turn must be finite and > 0, got {}",
                self.max_turn
            )));
        }
        if self.filter_length == 0 {
            return Err(Error::invalid("subgoal params: filter_length must be >= 1"));
        }
        if !(self.filter_decay > 0.0 && self.filter_decay <= 1.0) {
            return Err(Error::invalid(format!(
                "subgoal params: filter_decay must be in (0, 1], got {}",
                self.filter_decay
            )));
        }
        if self.max_failed_headings == 0 {
            return Err(Error::invalid(
                "subgoal params: max_failed_headings must be >= 1",
            ));
        }
        if !(self.plan_min_similarity.is_finite() && self.plan_min_similarity >= 0.0) {
            return Err(Error::invalid(format!(
                "subgoal params: plan_min_similarity {} must be finite and ≥ 0",
                self.plan_min_similarity
            )));
        }
        if !self.lost_motion.is_valid() {
            return Err(Error::invalid(format!(
                "subgoal params: lost_motion {:?} is not a valid motion",
                self.lost_motion
            )));
        }
        self.stop.check()
    }
}

/// The navigation paper's controller (Booij, Terwijn, Zivkovic, Kröse).
///
/// Construction computes the cost-to-go `D_i` of every node to the goal (Dijkstra, edge cost
/// `1/S`) on the planning graph: the map's links of similarity ≥
/// [`plan_min_similarity`](SubgoalParams::plan_min_similarity) that no short chain of stronger
/// links bypasses ([`drivable_links`](crate::drivable_links); every link with `0, 0`: the paper). Each [`step`](Navigator::step):
///
/// 1. The stored headings are rotated by the robot's turn since the last step (odometry, or the
///    commanded turn when `None`).
/// 2. Localization: globally (best-similarity node over all nodes or the index shortlist) at the
///    start and after [`max_failed_headings`](SubgoalParams::max_failed_headings) consecutive
///    failed headings; otherwise the view is compared with the nodes within `hops` of the
///    location and of the last subgoal in the planning graph (the drivable links,
///    [`drivable_links`](crate::drivable_links)), plus the goal during the final approach, and
///    the best match becomes the location.
/// 3. Subgoal: among the candidates closer to the goal than the location (or the goal itself)
///    that the view matches with a relative pose and a similarity of at least
///    [`plan_min_similarity`](SubgoalParams::plan_min_similarity), the one with the lowest
///    cost-to-go ([`Selection::CostToGo`], the paper; ties: higher similarity, then lower index)
///    or the lowest `1/S + D` ([`Selection::ViaView`]). No such candidate: a failed heading.
/// 4. The heading to the subgoal ([`ground_heading`](topomap_traits::RelativePose::ground_heading))
///    enters the recency-weighted [`HeadingFilter`]; the command turns by the filtered heading
///    (limited to `max_turn`) and drives `step_distance` forward. Without any heading: stand still.
/// 5. Stop by the [`StopRule`] once the subgoal is the goal (the peak search of
///    [`StopRule::SimilarityPeak`] starts when the goal is the best match; the robot stops where
///    it is).
///
/// `NavStep`: `location` = believed node, `subgoal` = node steered to (`None` on a failed heading),
/// `similarity` = view-to-subgoal similarity (0 without subgoal), `measured_heading` = this step's
/// heading to the subgoal, `heading` = the direction of travel commanded (`turn + direction`),
/// `relocalized` = a global localization ran in this step other than the one of the first step.
///
/// Complexity per step: one match + verification per candidate (the neighbourhood), or per node
/// when localizing globally.
///
/// ```
/// use std::sync::Arc;
/// use petgraph::graph::UnGraph;
/// use topomap_geometry::camera::{Cylindrical, CylindricalParams};
/// use topomap_nav::{NavMap, Perception, SubgoalNavigator, SubgoalParams};
/// use topomap_traits::{FeatureSet, NavStatus, Navigator};
///
/// // A two-node map (the feature sets would come from the map's panoramas).
/// let camera = Arc::new(Cylindrical::new(CylindricalParams::default())?);
/// let features = FeatureSet::new(vec![], vec![])?;
/// let mut graph = UnGraph::<u32, f64>::new_undirected();
/// let (a, b) = (graph.add_node(0), graph.add_node(1));
/// graph.add_edge(a, b, 0.4);
/// let map = Arc::new(NavMap::new(vec![features.clone(), features.clone()], camera, graph)?);
/// let perception = Perception::new(
///     Arc::new(topomap_brute::BruteForce::default()),
///     Arc::new(topomap_robust::verifier::planar()),
///     Arc::new(topomap_graph::similarity::InlierRatio::default()),
/// );
/// assert!(SubgoalNavigator::new(map.clone(), perception.clone(), 2, SubgoalParams::default()).is_err());
/// let mut nav = SubgoalNavigator::new(map, perception, 1, SubgoalParams::default())?;
/// // A view without features matches no node: lost, standing still.
/// let step = nav.step(&features, None)?;
/// assert_eq!(step.status, NavStatus::Lost);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct SubgoalNavigator {
    map: Arc<NavMap>,
    perception: Perception,
    goal: usize,
    params: SubgoalParams,
    plan: UnGraph<u32, f64>,
    cost: Vec<f64>,
    location: Option<usize>,
    subgoal: Option<usize>,
    step: u64,
    failed: usize,
    filter: HeadingFilter,
    approach: Approach,
    arrived: bool,
    last_motion: Motion,
}

impl SubgoalNavigator {
    /// A navigator to map node `goal`.
    ///
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): `goal` not a
    /// node of the map; invalid parameters or perception.
    ///
    /// Complexity: O((V + E) log V) for the cost-to-go field.
    pub fn new(
        map: Arc<NavMap>,
        perception: Perception,
        goal: usize,
        params: SubgoalParams,
    ) -> Result<Self> {
        params.check()?;
        perception.check()?;
        if goal >= map.len() {
            return Err(Error::invalid(format!(
                "goal node {goal} is out of range: the map has {} nodes",
                map.len()
            )));
        }
        let plan = drivable_links(
            map.graph(),
            params.plan_min_similarity,
            params.plan_bypass_hops,
        );
        let cost = dijkstra_cost_to_go(&plan, NodeIndex::new(goal), |e| {
            let s = *e.weight();
            if s.is_finite() && s > 0.0 {
                1.0 / s
            } else {
                f64::NAN
            }
        })?;
        Ok(SubgoalNavigator {
            filter: HeadingFilter::new(params.filter_length, params.filter_decay),
            map,
            perception,
            goal,
            params,
            plan,
            cost,
            location: None,
            subgoal: None,
            step: 0,
            failed: 0,
            approach: Approach::default(),
            arrived: false,
            last_motion: Motion::STOP,
        })
    }

    /// The goal node.
    pub fn goal(&self) -> usize {
        self.goal
    }

    /// The cost-to-go `D_i` of every node (`1/S` summed along the cheapest path; ∞ unreachable).
    pub fn cost_to_go(&self) -> &[f64] {
        &self.cost
    }

    /// The parameters.
    pub fn params(&self) -> &SubgoalParams {
        &self.params
    }

    /// Consecutive failed headings so far.
    pub fn failed_headings(&self) -> usize {
        self.failed
    }

    fn cost_of(&self, node: usize) -> f64 {
        self.cost.get(node).copied().unwrap_or(f64::INFINITY)
    }

    /// The subgoal among `comps`: matched, with a heading and a finite cost-to-go, lowest by
    /// [`SubgoalParams::selection`].
    fn choose(&self, comps: &[Comparison]) -> Option<Comparison> {
        let key = |c: &Comparison| match self.params.selection {
            Selection::CostToGo => self.cost_of(c.node),
            Selection::ViaView => self.cost_of(c.node) + 1.0 / c.similarity,
        };
        comps
            .iter()
            .filter(|c| {
                // Closer to the goal than the location (the paper's "neighbours closer to the
                // goal"): steering at the image the robot stands on only circles it.
                let closer = c.node == self.goal
                    || self
                        .location
                        .is_none_or(|l| self.cost_of(c.node) < self.cost_of(l));
                closer
                    && c.matched
                    && c.heading.is_some()
                    && c.similarity > 0.0
                    && c.similarity >= self.params.plan_min_similarity
                    && key(c).is_finite()
            })
            .fold(None, |best: Option<Comparison>, c| {
                let Some(b) = best else { return Some(*c) };
                let (cb, cc) = (key(&b), key(c));
                let better = cc < cb
                    || (cc == cb
                        && (c.similarity > b.similarity
                            || (c.similarity == b.similarity && c.node < b.node)));
                Some(if better { *c } else { b })
            })
    }

    fn arrived_step(&self) -> NavStep {
        NavStep {
            status: NavStatus::Arrived,
            location: self.location,
            subgoal: self.subgoal,
            similarity: 0.0,
            measured_heading: None,
            heading: None,
            relocalized: false,
            motion: Motion::STOP,
        }
    }
}

impl Navigator for SubgoalNavigator {
    fn name(&self) -> &str {
        "subgoal"
    }

    fn step(&mut self, view: &FeatureSet<Sift>, odometry: Option<&Motion>) -> Result<NavStep> {
        view.check_finite("view")?;
        check_odometry(odometry)?;
        if self.arrived {
            return Ok(self.arrived_step());
        }
        let executed = odometry.copied().unwrap_or(self.last_motion);
        self.filter.rotate(executed.turn);
        self.approach.moved(&executed);
        let step = self.step;
        self.step += 1;
        let (map, perception, seed) = (&*self.map, &self.perception, self.params.seed);

        let mut relocalized = false;
        let comps = if self.location.is_none() || self.failed >= self.params.max_failed_headings {
            relocalized = step > 0;
            let (best, all) = perception.localize(map, view, seed, step)?;
            self.filter.clear();
            self.subgoal = None;
            self.failed = 0;
            match best {
                None => {
                    self.location = None;
                    self.last_motion = self.params.lost_motion;
                    return Ok(NavStep {
                        status: NavStatus::Lost,
                        location: None,
                        subgoal: None,
                        similarity: 0.0,
                        measured_heading: None,
                        heading: None,
                        relocalized,
                        motion: self.params.lost_motion,
                    });
                }
                Some(b) => self.location = Some(b.node),
            }
            all
        } else {
            let mut nodes = Vec::new();
            if let Some(l) = self.location {
                nodes.extend(graph_neighbourhood(&self.plan, l, self.params.hops));
            }
            if let Some(s) = self.subgoal {
                nodes.extend(graph_neighbourhood(&self.plan, s, self.params.hops));
            }
            if self.approach.active {
                nodes.push(self.goal);
            }
            nodes.sort_unstable();
            nodes.dedup();
            let comps = perception.compare_all(map, view, &nodes, seed, step)?;
            if let Some(b) = best_match(&comps) {
                self.location = Some(b.node);
            }
            comps
        };

        let chosen = self.choose(&comps);
        let (measured, similarity) = match chosen {
            Some(c) => {
                self.failed = 0;
                self.subgoal = Some(c.node);
                (c.heading, c.similarity)
            }
            None => {
                self.failed += 1;
                (None, 0.0)
            }
        };
        if let Some(h) = measured {
            self.filter.push(h);
        }
        if self.approach.active || chosen.is_some_and(|c| c.node == self.goal) {
            let goal_sim = comps
                .iter()
                .find(|c| c.node == self.goal)
                .map_or(0.0, |c| c.similarity);
            if self.approach.update(
                &self.params.stop,
                goal_sim,
                self.location == Some(self.goal),
            ) {
                self.arrived = true;
                let mut s = self.arrived_step();
                s.similarity = similarity;
                s.measured_heading = measured;
                s.relocalized = relocalized;
                // No way back to the peak: this controller turns freely and circles the goal
                // within a step of it, and the first maximum of a noisy similarity can be
                // farther away than where the robot stands (measured: 0.1–0.4 m worse).
                self.last_motion = s.motion;
                return Ok(s);
            }
        }
        let heading = self.filter.estimate();
        let motion = match heading {
            Some(h) => Motion {
                turn: clamp_abs(h, self.params.max_turn),
                direction: 0.0,
                distance: self.params.step_distance,
            },
            None => Motion::STOP,
        };
        self.last_motion = motion;
        Ok(NavStep {
            status: NavStatus::Driving,
            location: self.location,
            subgoal: chosen.map(|c| c.node),
            similarity,
            measured_heading: measured,
            heading: heading.map(|_| motion.turn + motion.direction),
            relocalized,
            motion,
        })
    }

    fn reset(&mut self) {
        self.location = None;
        self.subgoal = None;
        self.step = 0;
        self.failed = 0;
        self.filter.clear();
        self.approach = Approach::default();
        self.arrived = false;
        self.last_motion = Motion::STOP;
    }
}
