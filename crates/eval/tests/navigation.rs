//! End-to-end in the simulated office: a map built from rendered panoramas (vocabulary-tree
//! shortlist, planar 4-point verification on bearings, inlier-ratio similarity), then closed-loop
//! navigation from one room to another with the subgoal controller, without and with people
//! walking along. One map is shared by all tests of this file.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::sync::OnceLock;

use common::{Controller, MapParams, SurveyMap, navigate, survey_map};
use topomap_sim::pose::Pose2;

fn map() -> &'static SurveyMap {
    static MAP: OnceLock<SurveyMap> = OnceLock::new();
    MAP.get_or_init(|| survey_map(&MapParams::default()).expect("survey map"))
}

#[test]
fn map_links_rooms_only_through_their_doors_without_the_aliased_pair() {
    let map = map();
    let plan = map.world.plan();
    let n1 = plan
        .rooms
        .iter()
        .position(|r| r.name == "office N1")
        .unwrap();
    let s3 = plan
        .rooms
        .iter()
        .position(|r| r.name == "office S3")
        .unwrap();
    assert_eq!(plan.rooms[n1].poster_set, plan.rooms[s3].poster_set);
    let cross = map.cross_room_edges();
    // Every edge between rooms joins the corridor (room 0) to an office through its door.
    for &(a, b, s) in &cross {
        assert_eq!(a, 0, "edge between offices {a} and {b} (S = {s})");
    }
    // Every office is linked to the corridor, so the map is one piece.
    for r in 1..plan.rooms.len() {
        assert!(
            cross.iter().any(|&(_, b, _)| b == r),
            "office {r} is not linked to the corridor"
        );
    }
    assert!(
        !cross
            .iter()
            .any(|&(a, b, _)| (a, b) == (n1.min(s3), n1.max(s3)))
    );
    // Within a room, images 1 m apart are linked.
    let g = &map.graph;
    let mut near = 0;
    let mut linked = 0;
    for i in 0..map.poses.len() {
        for j in i + 1..map.poses.len() {
            let (p, q) = (&map.poses[i], &map.poses[j]);
            if p.room == q.room && p.pose.distance(&q.pose) < 1.01 {
                near += 1;
                linked += usize::from(
                    g.graph
                        .find_edge((i as u32).into(), (j as u32).into())
                        .is_some(),
                );
            }
        }
    }
    assert!(
        linked * 100 >= near * 95,
        "{linked} of {near} neighbouring pairs linked"
    );
}

fn room_to_room(start: Pose2, goal: [f64; 2], people: usize, seed: u64) {
    let map = map();
    let nav_map = map.nav_map();
    let goal = map.node_near(goal);
    let r = navigate(
        map,
        &nav_map,
        Controller::Subgoal,
        start,
        goal,
        people,
        seed,
    )
    .unwrap();
    println!(
        "people {people}: arrived {}, {} steps, driven {:.2} m, shortest {:.2} m, ratio {:.3}, end \
         {:.2} m from the goal image, {} collisions",
        r.report.arrived,
        r.report.steps,
        r.report.path_length,
        r.shortest_to_goal,
        r.ratio(),
        r.end_error,
        r.report.collisions
    );
    assert!(r.report.arrived, "did not arrive: {:?}", r.report.end());
    assert_eq!(r.end_room, Some(map.poses[goal].room));
    assert!(
        r.end_error < 0.5,
        "stopped {:.2} m from the goal",
        r.end_error
    );
    assert!(
        r.ratio() <= 1.3,
        "driven {:.2} m for {:.2} m",
        r.report.path_length,
        r.shortest_to_goal
    );
}

#[test]
fn subgoal_controller_drives_from_room_to_room() {
    // From office S2 through the corridor into office N2.
    room_to_room(Pose2::new(9.0, -4.0, 1.0), [10.0, 5.5], 0, 2);
}

#[test]
fn subgoal_controller_drives_down_the_corridor_to_a_far_room() {
    // From office N3 (north-east) along the corridor into office S1 (south-west), 18.8 m.
    room_to_room(Pose2::new(16.5, 5.0, 3.0), [3.0, -3.0], 0, 1);
}

#[test]
fn subgoal_controller_still_arrives_with_four_people_walking_along() {
    room_to_room(Pose2::new(9.0, -4.0, 1.0), [10.0, 5.5], 4, 2);
}
