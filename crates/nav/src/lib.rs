//! # topomap-nav
//!
//! Navigation controllers on an appearance graph, both implementing
//! [`topomap_traits::Navigator`]:
//!
//! - [`SubgoalNavigator`]: the controller of Booij, Terwijn, Zivkovic and Kröse, *Navigation using
//!   an appearance based topological map* — Dijkstra cost-to-go with `d = 1/S`, greedy subgoal
//!   selection among the matching nodes of the neighbourhood, heading from the verifier's relative
//!   pose, a recency-weighted heading filter, relocalization after 10 failed headings.
//! - [`WaypointFollower`]: the controller of Fraundorfer, Engels and Nistér, *Topological mapping,
//!   localization and navigation using image collections* — a BFS route, steering by the direction
//!   `C = −Rᵀt` to the current waypoint with at most 10° of change of the travel direction and 5° of
//!   turn per step, a waypoint is passed when the view matches the next one.
//!
//! **The map** ([`NavMap`]): node `i` of the similarity graph is map image `i` (its feature set is
//! `features[i]`); edge weight = similarity `S > 0` (as
//! `topomap_graph::build::AppearanceGraph::posed_similarity_graph` returns: the edges with a relative
//! pose, the only ones a robot can steer along). **One camera model** is
//! shared by the map images and the robot's views (the robot drives with the camera that recorded
//! the map; keypoints of views and map images are pixels of that camera).
//!
//! **Perception** ([`Perception`]): matcher, verifier (the planar 4-point verifier on bearings for
//! panoramas, the 5-point one for pinhole views), similarity measure, matching parameters, optional
//! σ_global and an optional [`ImageIndex`] shortlist for global localization. The view is compared
//! with map node `j` by [`topomap_graph::build::evaluate_pair`] with the view as image A and the node
//! as image B, so the relative pose's [`ground_heading`](topomap_traits::RelativePose::ground_heading)
//! is the heading from the robot towards node `j`. The view *matches* node `j` when
//! `S > link_threshold` (0.05, the navigation paper's value for the inlier ratio). Every comparison
//! uses its own seed, a hash of `(seed, step number, node)`, so runs are deterministic.
//!
//! **Conventions and units.** Robot frame as in [`topomap_traits::nav`]: forward is the camera's
//! `+z`, angles in radians, counter-clockwise (left) positive, wrapped into `(−π, π]`; distances in
//! metres. A [`Motion`] is "turn, then travel `distance` in `direction` from the new forward axis".
//!
//! **Stopping** ([`StopRule`]): the paper stops when the subgoal is the goal, which leaves the robot
//! where the goal image first matches well — metres before its position. The default rule
//! ([`StopRule::SimilarityPeak`]) keeps driving towards the goal image until the similarity to it
//! stops improving for a few steps (it peaked: the robot passed the goal position, turned back and
//! oscillates around it) or exceeds a high threshold; see [`StopRule`].
//!
//! ```
//! use topomap_nav::{SubgoalParams, WaypointParams, StopRule};
//! let p = SubgoalParams::default();
//! assert_eq!(p.max_failed_headings, 10);
//! assert!(p.check().is_ok());
//! let w = WaypointParams::default();
//! assert!((w.max_direction_change - 10f64.to_radians()).abs() < 1e-12);
//! assert!(matches!(w.stop, StopRule::SimilarityPeak { .. }));
//! ```
#![deny(missing_docs)]

mod filter;
mod map;
mod subgoal;
mod waypoint;

pub use filter::{HeadingFilter, clamp_abs, limit_direction_and_turn, wrap_angle};
pub use map::{
    Comparison, DEFAULT_STOP_PATIENCE, DEFAULT_STOP_SIMILARITY, LINK_THRESHOLD, NavMap, Perception,
    StopRule, comparison_seed, drivable_links, graph_neighbourhood,
};
pub use subgoal::{
    DEFAULT_BYPASS_HOPS, DEFAULT_FILTER_DECAY, DEFAULT_FILTER_LENGTH, DEFAULT_PLAN_MIN_SIMILARITY,
    DEFAULT_STEP_DISTANCE, MAX_FAILED_HEADINGS, Selection, SubgoalNavigator, SubgoalParams,
};
pub use waypoint::{
    MAX_DIRECTION_CHANGE_DEG, MAX_LOST_STEPS, MAX_TURN_DEG, PASSED_STEPS, WaypointFollower,
    WaypointParams,
};

pub use topomap_traits::{ImageIndex, Motion, NavStatus, NavStep, Navigator};
