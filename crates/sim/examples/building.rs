//! Builds the map of the simulated office from rendered panoramas and reports it.
//!
//! `cargo run --release -p topomap-sim --example building`
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::collections::BTreeMap;
use topomap_traits::ImageIndex;

fn main() {
    let mut params = common::MapParams::default();
    if let Ok(k) = std::env::var("TOPOMAP_K") {
        params.candidates = k.parse().expect("TOPOMAP_K");
    }
    if std::env::var("TOPOMAP_MAP_ONLY").is_ok() {
        let map = common::survey_map(&params).expect("survey map");
        report(&map);
        if let Ok(pair) = std::env::var("TOPOMAP_PAIR") {
            let v: Vec<f64> = pair.split(',').map(|x| x.parse().unwrap()).collect();
            let (a, b) = (map.node_near([v[0], v[1]]), map.node_near([v[2], v[3]]));
            let (a, b) = (a.min(b), a.max(b));
            println!(
                "pair {a} {:?} – {b} {:?}: features {} {}",
                map.poses[a],
                map.poses[b],
                map.features[a].len(),
                map.features[b].len()
            );
            match map.graph.record(a, b) {
                Some(r) => println!(
                    "  in records: {} matches, verification {:?}",
                    r.matches.len(),
                    r.verification
                        .as_ref()
                        .map(|v| (v.outcome, v.inliers.iter().filter(|&&x| x).count()))
                ),
                None => println!("  not shortlisted"),
            }
            let cam: &dyn topomap_traits::CameraModel = &*map.camera;
            let ia = topomap_graph::build::ImageInput::with_camera(&map.features[a], cam);
            let ib = topomap_graph::build::ImageInput::with_camera(&map.features[b], cam);
            let r = topomap_graph::build::evaluate_pair(
                (a, &ia),
                (b, &ib),
                &topomap_brute::BruteForce::default(),
                &topomap_robust::verifier::planar(),
                &Default::default(),
                None,
                1,
            )
            .unwrap();
            println!(
                "  direct: {} matches, verification {:?}",
                r.matches.len(),
                r.verification.as_ref().map(|v| (
                    v.outcome,
                    v.inliers.iter().filter(|&&x| x).count(),
                    v.iterations
                ))
            );
            let q = map.index.query(&map.features[a], 30).unwrap();
            println!(
                "  index rank of b for a: {:?}",
                q.iter().position(|c| c.image as usize == b)
            );
            for c in q.iter().take(12) {
                let j = c.image as usize;
                println!(
                    "    {j} room {} ({:.1},{:.1}) score {:.4} corr {}",
                    map.poses[j].room,
                    map.poses[j].pose.x,
                    map.poses[j].pose.y,
                    c.score,
                    c.correspondences.len()
                );
            }
            println!(
                "  score of b: {:?}",
                map.index.score_of(
                    b as u64,
                    &map.index
                        .vocabulary()
                        .quantize_all(map.features[a].descriptors())
                )
            );
        }
        return;
    }
    let map = common::survey_map(&params).expect("survey map");
    report(&map);
    runs(&map);
}

fn report(map: &common::SurveyMap) {
    let t = map.timings;
    println!(
        "{} panoramas; world {:.2} s, render {:.2} s, SIFT {:.2} s, index {:.2} s, graph {:.2} s",
        map.poses.len(),
        t.world,
        t.render,
        t.sift,
        t.index,
        t.graph
    );
    let n_feat: Vec<usize> = map.features.iter().map(|f| f.len()).collect();
    println!(
        "features min {} max {}; pairs verified {}; edges {}",
        n_feat.iter().min().unwrap(),
        n_feat.iter().max().unwrap(),
        map.graph.records.len(),
        map.graph.graph.edge_count()
    );
    let mut cross: BTreeMap<(usize, usize), (usize, f64)> = BTreeMap::new();
    for (a, b, s) in map.cross_room_edges() {
        let e = cross.entry((a, b)).or_insert((0, 0.0));
        e.0 += 1;
        e.1 = e.1.max(s);
    }
    let names: Vec<&str> = map
        .world
        .plan()
        .rooms
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    for ((a, b), (n, s)) in cross {
        println!("  {} – {}: {n} edges, max S {s:.3}", names[a], names[b]);
    }
}

/// Navigation runs: printed as a table.
#[allow(dead_code)]
fn runs(map: &common::SurveyMap) {
    use topomap_sim::pose::Pose2;
    let nav_map = map.nav_map();
    let names: Vec<String> = map
        .world
        .plan()
        .rooms
        .iter()
        .map(|r| r.name.clone())
        .collect();
    let routes = [
        (Pose2::new(1.5, 5.5, 0.0), [15.0, -3.5]),
        (Pose2::new(16.5, 5.0, 3.0), [3.0, -3.0]),
        (Pose2::new(9.0, -4.0, 1.0), [10.0, 5.5]),
    ];
    println!(
        "| controller | people | route | arrived | steps | driven m | shortest m | ratio | end error m | collisions | relocalizations |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for controller in [common::Controller::Subgoal, common::Controller::Waypoint] {
        for people in 0..=4 {
            for (k, (start, goal_p)) in routes.iter().enumerate() {
                let goal = map.node_near(*goal_p);
                let t = std::time::Instant::now();
                let r = common::navigate(map, &nav_map, controller, *start, goal, people, k as u64)
                    .expect("run");
                let from = map.world.plan().room_at(start.position()).unwrap();
                println!(
                    "| {controller:?} | {people} | {} → {} | {} | {} | {:.2} | {:.2} | {:.3} | {:.2} | {} | {} | ({:.1} s)",
                    names[from],
                    names[map.poses[goal].room],
                    r.report.arrived,
                    r.report.steps,
                    r.report.path_length,
                    r.shortest_to_goal,
                    r.ratio(),
                    r.end_error,
                    r.report.collisions,
                    r.report.relocalizations,
                    t.elapsed().as_secs_f64()
                );
            }
        }
    }
}
