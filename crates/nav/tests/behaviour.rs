//! Relocalization, the heading filter in the loop, losing the way, and input errors.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)] // test fixtures fail loudly

mod common;

use std::sync::Arc;

use common::{Fixture, Pose, foreign_view, perception};
use topomap_nav::{
    NavMap, StopRule, SubgoalNavigator, SubgoalParams, WaypointFollower, WaypointParams, wrap_angle,
};
use topomap_traits::{
    ErrorKind, FeatureSet, HasErrorKind, Keypoint, Motion, NavStatus, Navigator, Sift,
};

fn empty() -> FeatureSet<Sift> {
    FeatureSet::new(vec![], vec![]).unwrap()
}

fn subgoal(fx: &Fixture, goal: usize) -> SubgoalNavigator {
    SubgoalNavigator::new(fx.map.clone(), perception(), goal, SubgoalParams::default()).unwrap()
}

fn waypoint(fx: &Fixture, goal: usize) -> WaypointFollower {
    WaypointFollower::new(
        fx.map.clone(),
        perception(),
        goal,
        WaypointParams::default(),
    )
    .unwrap()
}

/// Localizes at `pose`, then feeds `failures` bad views (alternating empty and foreign), then a
/// good view again; returns the steps.
fn fail_then_recover(
    fx: &Fixture,
    nav: &mut dyn Navigator,
    failures: usize,
) -> Vec<topomap_traits::NavStep> {
    let pose = Pose::new(3.0, 2.0, 0.0);
    let mut steps = vec![nav.step(&fx.world.room.view(&pose, 1, 30), None).unwrap()];
    for k in 0..failures {
        let v = if k % 2 == 0 {
            empty()
        } else {
            foreign_view(k as u64, 200)
        };
        // Standing still (odometry 0) so the good view at the end is from the same place.
        steps.push(nav.step(&v, Some(&Motion::STOP)).unwrap());
    }
    steps.push(
        nav.step(&fx.world.room.view(&pose, 2, 30), Some(&Motion::STOP))
            .unwrap(),
    );
    steps
}

#[test]
fn ten_failed_headings_trigger_a_relocalization() {
    let fx = Fixture::new();
    let goal = Fixture::node(8, 2);
    for (name, mut nav) in [
        (
            "subgoal",
            Box::new(subgoal(&fx, goal)) as Box<dyn Navigator>,
        ),
        ("waypoint", Box::new(waypoint(&fx, goal))),
    ] {
        let steps = fail_then_recover(&fx, &mut *nav, 10);
        assert_eq!(steps[0].status, NavStatus::Driving, "{name}");
        assert!(
            !steps[0].relocalized && steps[0].location.is_some(),
            "{name}"
        );
        for s in &steps[1..11] {
            assert_eq!(s.measured_heading, None, "{name}");
            assert!(!s.relocalized, "{name}");
            assert_eq!(
                s.status,
                NavStatus::Driving,
                "{name}: a failed heading is not Lost"
            );
        }
        let last = steps.last().unwrap();
        assert!(
            last.relocalized,
            "{name}: no relocalization after 10 failures"
        );
        assert_eq!(last.location, Some(Fixture::node(3, 2)), "{name}");
        assert!(last.measured_heading.is_some(), "{name}");

        // Nine failures are not enough.
        nav.reset();
        let steps = fail_then_recover(&fx, &mut *nav, 9);
        assert!(
            steps.iter().all(|s| !s.relocalized),
            "{name}: relocalized after 9"
        );
    }
}

#[test]
fn lost_without_any_match_and_found_again() {
    let fx = Fixture::new();
    for (name, mut nav) in [
        ("subgoal", Box::new(subgoal(&fx, 5)) as Box<dyn Navigator>),
        ("waypoint", Box::new(waypoint(&fx, 5))),
    ] {
        for v in [foreign_view(9, 300), empty()] {
            let s = nav.step(&v, None).unwrap();
            assert_eq!(s.status, NavStatus::Lost, "{name}");
            assert_eq!(s.location, None);
            assert_eq!(s.motion, Motion::STOP);
        }
        let s = nav
            .step(&fx.world.room.view(&Pose::new(2.0, 1.0, 0.3), 4, 30), None)
            .unwrap();
        assert_eq!(s.status, NavStatus::Driving, "{name}");
        assert_eq!(s.location, Some(Fixture::node(2, 1)), "{name}");
    }
}

#[test]
fn heading_filter_follows_the_robot_turning_in_place() {
    // The robot stands at (3, 2) and turns 0.3 rad per step (reported by odometry). The filtered
    // heading, corrected for the rotation, must stay on the true direction to the subgoal; without
    // the correction it would lag by about 0.3 rad · (weights of the older measurements).
    let fx = Fixture::new();
    let mut nav = subgoal(&fx, Fixture::node(5, 2));
    let mut pose = Pose::new(3.0, 2.0, 0.0);
    let turn = Motion {
        turn: 0.3,
        direction: 0.0,
        distance: 0.0,
    };
    let mut worst: f64 = 0.0;
    for k in 0..12 {
        let odo = (k > 0).then_some(&turn);
        let s = nav
            .step(&fx.world.room.view(&pose, 100 + k, 30), odo)
            .unwrap();
        let sub = s.subgoal.expect("a subgoal");
        let truth = pose.bearing_to(&fx.poses[sub]);
        assert_eq!(s.status, NavStatus::Driving);
        let filtered = s.heading.unwrap();
        if k >= 1 {
            worst = worst.max(wrap_angle(filtered - truth).abs());
        }
        pose.theta = wrap_angle(pose.theta + turn.turn);
    }
    println!("worst filtered-heading error while turning: {worst:.4} rad");
    assert!(worst < 0.05, "{worst}");
}

#[test]
fn commanded_turn_is_used_without_odometry() {
    // Same as above without odometry: the navigator assumes its own (full) turn was executed, so
    // a robot that executes exactly the commands keeps an unbiased filter. The paper's selection
    // keeps one subgoal over these steps, so the filtered heading can be compared with it.
    let fx = Fixture::new();
    let goal = Fixture::node(7, 3);
    let params = SubgoalParams {
        selection: topomap_nav::Selection::CostToGo,
        ..SubgoalParams::default()
    };
    let mut nav = SubgoalNavigator::new(fx.map.clone(), perception(), goal, params).unwrap();
    let mut pose = Pose::new(5.0, 1.5, -2.0);
    for k in 0..6 {
        let s = nav
            .step(&fx.world.room.view(&pose, 200 + k, 30), None)
            .unwrap();
        let sub = s.subgoal.unwrap();
        if k >= 1 {
            let err = wrap_angle(s.heading.unwrap() - pose.bearing_to(&fx.poses[sub]));
            assert!(err.abs() < 0.1, "step {k}: {err}");
        }
        pose = pose.apply(&s.motion);
    }
}

#[test]
fn bad_inputs_are_errors_naming_the_input() {
    let fx = Fixture::new();
    let msg = |e: topomap_traits::Error| e.message().to_string();
    // Goal out of range.
    let e = SubgoalNavigator::new(fx.map.clone(), perception(), 27, SubgoalParams::default())
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    assert!(msg(e).contains("goal node 27"));
    let e = WaypointFollower::new(fx.map.clone(), perception(), 99, WaypointParams::default())
        .unwrap_err();
    assert!(msg(e).contains("goal node 99"));
    // Graph and feature sets disagree.
    let feats: Vec<FeatureSet<Sift>> = (0..3)
        .map(|i| fx.map.features(i).unwrap().clone())
        .collect();
    let e = NavMap::new(
        feats.clone(),
        fx.world.camera.clone(),
        fx.map.graph().clone(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    assert!(msg(e).contains("27 nodes but there are 3 feature sets"));
    // A bad edge weight.
    let mut g = petgraph::graph::UnGraph::<u32, f64>::new_undirected();
    let (a, b) = (g.add_node(0), g.add_node(1));
    g.add_node(2);
    g.add_edge(a, b, f64::NAN);
    let e = NavMap::new(feats, fx.world.camera.clone(), g).unwrap_err();
    assert!(msg(e).contains("edge (0, 1)"));
    // Non-finite odometry and keypoints.
    let mut nav = subgoal(&fx, 3);
    let view = fx.world.room.view(&Pose::new(2.0, 2.0, 0.0), 1, 30);
    let bad = Motion {
        turn: f64::NAN,
        direction: 0.0,
        distance: 0.1,
    };
    let e = nav.step(&view, Some(&bad)).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NonFinite);
    assert!(msg(e).contains("odometry"));
    let mut w = waypoint(&fx, 3);
    assert_eq!(
        w.step(&view, Some(&bad)).unwrap_err().kind(),
        ErrorKind::NonFinite
    );
    let kp = Keypoint {
        x: f32::NAN,
        y: 1.0,
        scale: 1.0,
        orientation: 0.0,
        response: 1.0,
        octave: 0,
    };
    let nan_view = FeatureSet::new(vec![kp], vec![Sift([0; 128])]).unwrap();
    let e = nav.step(&nan_view, None).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NonFinite);
    assert!(msg(e).contains("view: keypoint 0"));
    assert!(w.step(&nan_view, None).is_err());
    // The navigators still work after errors.
    assert!(nav.step(&view, None).is_ok());
    // Invalid parameters.
    for p in [
        SubgoalParams {
            hops: 0,
            ..Default::default()
        },
        SubgoalParams {
            step_distance: -1.0,
            ..Default::default()
        },
        SubgoalParams {
            max_turn: f64::NAN,
            ..Default::default()
        },
        SubgoalParams {
            filter_length: 0,
            ..Default::default()
        },
        SubgoalParams {
            filter_decay: 1.5,
            ..Default::default()
        },
        SubgoalParams {
            max_failed_headings: 0,
            ..Default::default()
        },
        SubgoalParams {
            stop: StopRule::SimilarityPeak {
                patience: 0,
                stop_similarity: 0.9,
            },
            ..Default::default()
        },
    ] {
        let e = SubgoalNavigator::new(fx.map.clone(), perception(), 0, p).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        assert!(msg(e).contains("subgoal params") || p.stop != StopRule::default());
    }
    for p in [
        WaypointParams {
            max_turn: 0.0,
            ..Default::default()
        },
        WaypointParams {
            max_direction_change: f64::INFINITY,
            ..Default::default()
        },
        WaypointParams {
            max_lost_steps: 0,
            ..Default::default()
        },
        WaypointParams {
            min_route_similarity: -0.1,
            ..Default::default()
        },
        WaypointParams {
            reach_fraction: f64::NAN,
            ..Default::default()
        },
        WaypointParams {
            step_distance: 0.0,
            ..Default::default()
        },
    ] {
        let e = WaypointFollower::new(fx.map.clone(), perception(), 0, p).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        assert!(msg(e).contains("waypoint params"));
    }
    let mut per = perception();
    per.link_threshold = f64::NAN;
    let e = SubgoalNavigator::new(fx.map.clone(), per, 0, SubgoalParams::default()).unwrap_err();
    assert!(msg(e).contains("link_threshold"));
    assert!(SubgoalParams::default().check().is_ok());
    assert!(WaypointParams::default().check().is_ok());
    let _ = Arc::clone(&fx.map);
}
