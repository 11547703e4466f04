//! The image-collections paper's controller: follow a BFS route waypoint by waypoint.

use std::sync::Arc;

use petgraph::graph::{NodeIndex, UnGraph};
use topomap_graph::plan::Bfs;
use topomap_traits::{
    Error, FeatureSet, Motion, NavStatus, NavStep, Navigator, Planner, Result, Sift,
};

use crate::filter::{limit_direction_and_turn, wrap_angle};
use crate::map::{Approach, Comparison, NavMap, Perception, StopRule, best_match, check_odometry};
use crate::subgoal::DEFAULT_STEP_DISTANCE;

/// Largest change of the travel direction per step, degrees (the image-collections paper).
pub const MAX_DIRECTION_CHANGE_DEG: f64 = 10.0;
/// Largest turn of the robot per step, degrees (the image-collections paper).
pub const MAX_TURN_DEG: f64 = 5.0;
/// Consecutive steps with the waypoint more than 90° off the travel direction that count as
/// having passed it (one noisy heading is not enough).
pub const PASSED_STEPS: usize = 2;
/// Steps without a usable view of the waypoint before relocalizing and re-planning.
pub const MAX_LOST_STEPS: usize = 10;

/// Parameters of the [`WaypointFollower`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointParams {
    /// Base seed of the comparisons ([`comparison_seed`](crate::comparison_seed)).
    pub seed: u64,
    /// Distance travelled per step, metres (> 0).
    pub step_distance: f64,
    /// Largest change of the travel direction per step, radians (> 0; default 10°).
    pub max_direction_change: f64,
    /// Largest turn of the robot per step, radians (> 0; default 5°).
    pub max_turn: f64,
    /// Steps in a row without a relative pose to the waypoint before relocalizing globally and
    /// re-planning (≥ 1; default [`MAX_LOST_STEPS`]).
    pub max_lost_steps: usize,
    /// BFS routes only use edges with similarity `≥ min_route_similarity` (default
    /// [`DEFAULT_PLAN_MIN_SIMILARITY`](crate::DEFAULT_PLAN_MIN_SIMILARITY); 0: every edge, the
    /// paper). The hop count ignores how weak an edge is, and the relative pose over a weak,
    /// long edge is unreliable.
    pub min_route_similarity: f64,
    /// ... that no chain of at most this many stronger links bypasses
    /// ([`drivable_links`](crate::drivable_links); 0: every link above the threshold). Default
    /// [`DEFAULT_BYPASS_HOPS`](crate::DEFAULT_BYPASS_HOPS).
    pub route_bypass_hops: usize,
    /// The next waypoint counts as matched (the current one is reached) when the view's similarity
    /// to it exceeds the link threshold and `reach_fraction × S(current, next)`, the map edge's
    /// similarity (≥ 0; default 0: any match, the paper). At 1 the robot must see the next
    /// waypoint as well as the current waypoint's image does, i.e. it must have come about as
    /// close; this matters when far images still match weakly.
    pub reach_fraction: f64,
    /// When to stop.
    pub stop: StopRule,
    /// Command while lost (global localization failed); default [`Motion::STOP`].
    pub lost_motion: Motion,
}

impl Default for WaypointParams {
    fn default() -> Self {
        WaypointParams {
            seed: 0,
            step_distance: DEFAULT_STEP_DISTANCE,
            max_direction_change: MAX_DIRECTION_CHANGE_DEG.to_radians(),
            max_turn: MAX_TURN_DEG.to_radians(),
            max_lost_steps: MAX_LOST_STEPS,
            min_route_similarity: crate::DEFAULT_PLAN_MIN_SIMILARITY,
            route_bypass_hops: crate::DEFAULT_BYPASS_HOPS,
            reach_fraction: 0.0,
            stop: StopRule::default(),
            lost_motion: Motion::STOP,
        }
    }
}

impl WaypointParams {
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)) naming the field:
    /// `step_distance`, `max_direction_change` or `max_turn` not finite and positive;
    /// `max_lost_steps = 0`; `min_route_similarity` or `reach_fraction` negative or not finite; an invalid stop rule or lost motion.
    pub fn check(&self) -> Result<()> {
        if !(self.reach_fraction.is_finite() && self.reach_fraction >= 0.0) {
            return Err(Error::invalid(format!(
                "waypoint params: reach_fraction must be finite and >= 0, got {}",
                self.reach_fraction
            )));
        }
        for (name, v) in [
            ("step_distance", self.step_distance),
            ("max_direction_change", self.max_direction_change),
            ("max_turn", self.max_turn),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(format!(
                    "waypoint params: {name} must be finite and > 0, got {v}"
                )));
            }
        }
        if !(self.min_route_similarity.is_finite() && self.min_route_similarity >= 0.0) {
            return Err(Error::invalid(format!(
                "waypoint params: min_route_similarity must be finite and >= 0, got {}",
                self.min_route_similarity
            )));
        }
        if self.max_lost_steps == 0 {
            return Err(Error::invalid(
                "waypoint params: max_lost_steps must be >= 1",
            ));
        }
        if !self.lost_motion.is_valid() {
            return Err(Error::invalid(format!(
                "waypoint params: lost_motion {:?} is not a valid motion",
                self.lost_motion
            )));
        }
        self.stop.check()
    }
}

/// The image-collections paper's controller (Fraundorfer, Engels, Nistér).
///
/// Each [`step`](Navigator::step):
///
/// 1. The previous travel direction is rotated into the current robot frame (odometry turn, or
///    the commanded one when `None`).
/// 2. At the start, and after [`max_lost_steps`](WaypointParams::max_lost_steps) steps in a row
///    without a relative pose to the waypoint: global localization (best-similarity node) and a
///    BFS route ([`Bfs`]) from there to the goal; the first waypoint is the route's first node
///    (the localized one), passed at once in the same step when the view matches the second.
/// 3. The view is compared with the previous, the current and the next waypoint; when it matches
///    the next one, that becomes the current waypoint (the waypoint is reached) — with
///    [`reach_fraction`](WaypointParams::reach_fraction) > 0, only if the match is that strong
///    or the current waypoint has been behind the travel direction (more than 90° off) for
///    [`PASSED_STEPS`] steps in a row: it was passed.
///    The location is the best match among them.
/// 4. The desired travel direction is the ground heading of `C = −Rᵀt` of the relative pose to the
///    waypoint. **Limits, combined** ([`limit_direction_and_turn`]): the travel direction moves from
///    the previous one towards the desired one by at most `max_direction_change` (10°); the robot
///    then turns towards the new travel direction by at most `max_turn` (5°), and travels along it
///    ([`Motion::direction`] = travel direction − turn: a holonomic robot moves in a direction it
///    does not face, and its body follows the travel direction 5° per step). At the first step
///    (no previous direction) the desired direction is taken as is. Without a pose this step, the
///    previous travel direction is kept (the robot stands still if there is none).
/// 5. Stop by the [`StopRule`] once the waypoint is the goal (the peak search of
///    [`StopRule::SimilarityPeak`] starts when the goal matches better than the previous
///    waypoint, and with `reach_fraction` > 0 at least `reach_fraction ×` the map similarity of
///    the previous waypoint to the goal). Under `SimilarityPeak` the follower also stops when, with the goal the best
///    match and its similarity is below its maximum, the direction to the goal is more than 90°
///    from the travel direction for [`PASSED_STEPS`] steps in a row: the goal was
///    just passed, and with 10° per step the follower cannot turn back and circle it. On such a
///    stop one last `Driving` step moves back (holonomically, `turn = 0`, exempt from the limits)
///    to where the goal similarity peaked, then `Arrived`.
///
/// `NavStep`: `location` = best-matching compared node, `subgoal` = current waypoint,
/// `similarity` = view-to-waypoint similarity, `measured_heading` = desired travel direction this
/// step, `heading` = the commanded travel direction `turn + direction`, `relocalized` = a global
/// localization ran in this step other than the first step's.
///
/// Complexity per step: three comparisons, or one per node when localizing globally, plus O(V + E)
/// for a re-plan.
///
/// ```
/// use std::sync::Arc;
/// use petgraph::graph::UnGraph;
/// use topomap_geometry::camera::{Cylindrical, CylindricalParams};
/// use topomap_nav::{NavMap, Perception, WaypointFollower, WaypointParams};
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
/// assert!(WaypointFollower::new(map.clone(), perception.clone(), 2, WaypointParams::default()).is_err());
/// let mut nav = WaypointFollower::new(map, perception, 1, WaypointParams::default())?;
/// // A view without features matches no node: lost, standing still.
/// let step = nav.step(&features, None)?;
/// assert_eq!(step.status, NavStatus::Lost);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct WaypointFollower {
    map: Arc<NavMap>,
    perception: Perception,
    goal: usize,
    params: WaypointParams,
    route_graph: UnGraph<u32, f64>,
    route: Vec<usize>,
    target: usize,
    location: Option<usize>,
    travel: Option<f64>,
    behind_steps: usize,
    lost: usize,
    step: u64,
    approach: Approach,
    arrived: bool,
    last_motion: Motion,
}

impl WaypointFollower {
    /// A follower to map node `goal`.
    ///
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): `goal` not a
    /// node of the map; invalid parameters or perception.
    pub fn new(
        map: Arc<NavMap>,
        perception: Perception,
        goal: usize,
        params: WaypointParams,
    ) -> Result<Self> {
        params.check()?;
        perception.check()?;
        if goal >= map.len() {
            return Err(Error::invalid(format!(
                "goal node {goal} is out of range: the map has {} nodes",
                map.len()
            )));
        }
        let route_graph = crate::drivable_links(
            map.graph(),
            params.min_route_similarity,
            params.route_bypass_hops,
        );
        Ok(WaypointFollower {
            route_graph,
            map,
            perception,
            goal,
            params,
            route: Vec::new(),
            target: 0,
            location: None,
            travel: None,
            behind_steps: 0,
            lost: 0,
            step: 0,
            approach: Approach::default(),
            arrived: false,
            last_motion: Motion::STOP,
        })
    }

    /// The goal node.
    pub fn goal(&self) -> usize {
        self.goal
    }

    /// The current route (start to goal; empty before localization).
    pub fn route(&self) -> &[usize] {
        &self.route
    }

    /// The current waypoint, when a route exists.
    pub fn waypoint(&self) -> Option<usize> {
        self.route.get(self.target).copied()
    }

    /// The parameters.
    pub fn params(&self) -> &WaypointParams {
        &self.params
    }

    fn lost_step(&mut self, relocalized: bool) -> NavStep {
        self.route.clear();
        self.location = None;
        self.last_motion = self.params.lost_motion;
        NavStep {
            status: NavStatus::Lost,
            location: None,
            subgoal: None,
            similarity: 0.0,
            measured_heading: None,
            heading: None,
            relocalized,
            motion: self.params.lost_motion,
        }
    }
}

impl Navigator for WaypointFollower {
    fn name(&self) -> &str {
        "waypoint"
    }

    fn step(&mut self, view: &FeatureSet<Sift>, odometry: Option<&Motion>) -> Result<NavStep> {
        view.check_finite("view")?;
        check_odometry(odometry)?;
        if self.arrived {
            return Ok(NavStep {
                status: NavStatus::Arrived,
                location: self.location,
                subgoal: self.waypoint(),
                similarity: 0.0,
                measured_heading: None,
                heading: None,
                relocalized: false,
                motion: Motion::STOP,
            });
        }
        let executed = odometry.copied().unwrap_or(self.last_motion);
        self.travel = self.travel.map(|d| wrap_angle(d - executed.turn));
        self.approach.moved(&executed);
        let step = self.step;
        self.step += 1;
        let (map, perception, seed) = (&*self.map, &self.perception, self.params.seed);

        let mut relocalized = false;
        let mut comps: Vec<Comparison> = Vec::new();
        if self.route.is_empty() || self.lost >= self.params.max_lost_steps {
            relocalized = step > 0;
            self.lost = 0;
            self.travel = None;
            self.behind_steps = 0;
            let (best, all) = perception.localize(map, view, seed, step)?;
            let Some(b) = best else {
                return Ok(self.lost_step(relocalized));
            };
            let route = Bfs
                .plan(
                    &self.route_graph,
                    NodeIndex::new(b.node),
                    NodeIndex::new(self.goal),
                )?
                .map(|r| r.nodes.iter().map(|n| n.index()).collect::<Vec<_>>());
            let Some(route) = route.filter(|r| !r.is_empty()) else {
                return Ok(self.lost_step(relocalized));
            };
            self.location = Some(b.node);
            self.target = 0;
            self.route = route;
            comps = all;
        }
        // Compare with the previous waypoint, the waypoint and the next one (reuse the global
        // comparisons if any); the previous one tells whether the robot is nearer the waypoint.
        let mut nodes = vec![];
        if let Some(p) = self.target.checked_sub(1) {
            nodes.extend(self.route.get(p).copied());
        }
        nodes.extend(self.route.get(self.target).copied());
        nodes.extend(self.route.get(self.target + 1).copied());
        let missing: Vec<usize> = nodes
            .iter()
            .copied()
            .filter(|n| !comps.iter().any(|c| c.node == *n))
            .collect();
        comps.extend(perception.compare_all(map, view, &missing, seed, step)?);
        let find = |n: Option<usize>| n.and_then(|n| comps.iter().find(|c| c.node == n).copied());
        let edge = |a: usize, b: usize| {
            self.route_graph
                .find_edge(NodeIndex::new(a), NodeIndex::new(b))
                .and_then(|e| self.route_graph.edge_weight(e).copied())
                .unwrap_or(0.0)
        };
        let travel = self.travel;
        let behind = |c: Option<Comparison>| {
            matches!((c.filter(|c| c.matched).and_then(|c| c.heading), travel), (Some(h), Some(t))
                if wrap_angle(h - t).abs() > std::f64::consts::FRAC_PI_2)
        };
        self.behind_steps = if behind(find(self.waypoint())) {
            self.behind_steps + 1
        } else {
            0
        };
        if let (Some(cur), Some(next)) = (
            self.waypoint(),
            find(self.route.get(self.target + 1).copied()),
        ) && next.matched
            && (next.similarity > self.params.reach_fraction * edge(cur, next.node)
                || self.behind_steps >= PASSED_STEPS)
        {
            self.target += 1;
            self.behind_steps = 0;
        }
        if let Some(b) = best_match(&comps) {
            self.location = Some(b.node);
        }
        let current = find(self.waypoint());
        let desired = current.filter(|c| c.matched).and_then(|c| c.heading);
        if desired.is_some() {
            self.lost = 0;
        } else {
            self.lost += 1;
        }
        let similarity = current.map_or(0.0, |c| c.similarity);
        // The travel direction turns at most 10° per step, so the follower cannot turn back and
        // circle the goal: once the goal is the best match, a goal behind the travel direction
        // means it was just passed.
        // "At the goal": the goal is the best match, and (with `reach_fraction`) it is seen as
        // well as from the previous waypoint's image.
        let at_goal = self.location == Some(self.goal)
            && self
                .target
                .checked_sub(1)
                .and_then(|p| self.route.get(p))
                .is_none_or(|&p| similarity >= self.params.reach_fraction * edge(p, self.goal));
        if self.waypoint() == Some(self.goal)
            && (self.approach.update(&self.params.stop, similarity, at_goal)
                || (matches!(self.params.stop, StopRule::SimilarityPeak { .. })
                    && at_goal
                    && self.approach.past_peak()
                    && self.behind_steps >= PASSED_STEPS))
        {
            self.arrived = true;
            let mut s = NavStep {
                status: NavStatus::Arrived,
                location: self.location,
                subgoal: self.waypoint(),
                similarity,
                measured_heading: desired,
                heading: None,
                relocalized,
                motion: Motion::STOP,
            };
            if let Some((dir, dist)) = self.approach.way_back() {
                // Move back to where the goal similarity peaked; Arrived from the next step.
                s.status = NavStatus::Driving;
                s.motion = Motion {
                    turn: 0.0,
                    direction: dir,
                    distance: dist,
                };
                s.heading = Some(dir);
            }
            self.last_motion = s.motion;
            return Ok(s);
        }
        let target_dir = desired.or(self.travel);
        let motion = match target_dir {
            Some(d) => {
                let (turn, direction) = limit_direction_and_turn(
                    self.travel,
                    d,
                    self.params.max_direction_change,
                    self.params.max_turn,
                );
                self.travel = Some(wrap_angle(turn + direction));
                Motion {
                    turn,
                    direction,
                    distance: self.params.step_distance,
                }
            }
            None => Motion::STOP,
        };
        self.last_motion = motion;
        Ok(NavStep {
            status: NavStatus::Driving,
            location: self.location,
            subgoal: self.waypoint(),
            similarity,
            measured_heading: desired,
            heading: target_dir.map(|_| motion.turn + motion.direction),
            relocalized,
            motion,
        })
    }

    fn reset(&mut self) {
        self.route.clear();
        self.target = 0;
        self.location = None;
        self.travel = None;
        self.behind_steps = 0;
        self.lost = 0;
        self.step = 0;
        self.approach = Approach::default();
        self.arrived = false;
        self.last_motion = Motion::STOP;
    }
}
