//! The simulated-office experiment: renders the survey panoramas of `FloorPlan::office()`, builds
//! the appearance graph (vocabulary-tree shortlist, planar 4-point verification, inlier ratio),
//! drives room-to-room routes with both controllers and measures heading errors on rendered
//! pairs.
//!
//! `cargo run --release -p topomap-eval --example building`
//!
//! Environment: `TOPOMAP_PEOPLE=0,1,2,3,4` (people walking along; default 0),
//! `TOPOMAP_CONTROLLER=subgoal|waypoint`, `TOPOMAP_HEADINGS=pairs[,people]` (heading study only),
//! `TOPOMAP_K` (shortlist length, 0 = all pairs), `TOPOMAP_MAP_ONLY=1` (map report only, with
//! `TOPOMAP_PAIR=xa,ya,xb,yb` to inspect one pair), `TOPOMAP_TRACE=x,y,θ,gx,gy[,1]` (every step of
//! one run), `TOPOMAP_FIELD=gx,gy,x,y` (a node's planning links and cost-to-go).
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
            if let Some(v) = r.verification.as_ref() {
                let rp = topomap_sim::render::RenderParams {
                    ground_truth: true,
                    ..Default::default()
                };
                let view = map
                    .world
                    .render(&map.poses[a].pose, &*map.camera, &Default::default(), &rp)
                    .unwrap();
                let surf = view.surfaces.unwrap();
                let mut kinds: BTreeMap<String, usize> = BTreeMap::new();
                for (k, &(qa, _)) in r.matches.iter().enumerate() {
                    if !v.inliers[k] {
                        continue;
                    }
                    let kp = map.features[a].keypoints()[qa as usize];
                    let (x, y) = (
                        (kp.x.round() as usize).min(1023),
                        (kp.y.round() as usize).min(255),
                    );
                    let name = format!("{:?}", surf[y * 1024 + x]);
                    let name = name.split([' ', '{']).next().unwrap_or("").to_string();
                    *kinds.entry(name).or_default() += 1;
                }
                println!("  inliers by surface in a: {kinds:?}");
            }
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
    if let Ok(spec) = std::env::var("TOPOMAP_HEADINGS") {
        headings(&map, &spec);
        return;
    }
    if std::env::var("TOPOMAP_PEOPLE").is_err() && std::env::var("TOPOMAP_CONTROLLER").is_err() {
        headings(&map, "40");
    }
    if let Ok(spec) = std::env::var("TOPOMAP_FIELD") {
        field(&map, &spec);
        return;
    }
    if let Ok(spec) = std::env::var("TOPOMAP_TRACE") {
        trace(&map, &spec);
        return;
    }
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
    let people_list: Vec<usize> = std::env::var("TOPOMAP_PEOPLE")
        .map(|v| {
            v.split(',')
                .map(|x| x.parse().expect("TOPOMAP_PEOPLE"))
                .collect()
        })
        .unwrap_or_else(|_| vec![0]);
    let controllers = match std::env::var("TOPOMAP_CONTROLLER").as_deref() {
        Ok("subgoal") => vec![common::Controller::Subgoal],
        Ok("waypoint") => vec![common::Controller::Waypoint],
        _ => vec![common::Controller::Subgoal, common::Controller::Waypoint],
    };
    for &controller in &controllers {
        for &people in &people_list {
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

/// Prints every step of one run: `TOPOMAP_TRACE=x,y,theta,goal_x,goal_y[,waypoint]`.
fn trace(map: &common::SurveyMap, spec: &str) {
    use topomap_sim::pose::Pose2;
    let v: Vec<f64> = spec
        .split(',')
        .map(|x| x.parse().expect("TOPOMAP_TRACE"))
        .collect();
    let start = Pose2::new(v[0], v[1], v[2]);
    let goal = map.node_near([v[3], v[4]]);
    let controller = if v.get(5).is_some_and(|&w| w > 0.5) {
        common::Controller::Waypoint
    } else {
        common::Controller::Subgoal
    };
    let r = common::navigate(map, &map.nav_map(), controller, start, goal, 0, 0).expect("run");
    let at = |j: Option<usize>| j.map(|j| map.poses[j].pose.position());
    for (i, s) in r.report.nav.iter().enumerate() {
        let p = r.report.trajectory[i];
        let truth = at(s.subgoal).map(|q| p.bearing_to(q));
        println!(
            "{i:3} ({:.2}, {:.2}, {:.2}) {:?} at {:?} sub {:?} S {:.3} measured {:?} true {:?} steer {:?}",
            p.x,
            p.y,
            p.theta,
            s.status,
            at(s.location),
            at(s.subgoal),
            s.similarity,
            s.measured_heading.map(|h| (h * 100.0).round() / 100.0),
            truth.map(|h| (h * 100.0).round() / 100.0),
            s.heading.map(|h| (h * 100.0).round() / 100.0),
        );
    }
}

/// Prints a node's links in the planning graph with their cost-to-go:
/// `TOPOMAP_FIELD=goal_x,goal_y,node_x,node_y`.
fn field(map: &common::SurveyMap, spec: &str) {
    use petgraph::visit::EdgeRef;
    let v: Vec<f64> = spec
        .split(',')
        .map(|x| x.parse().expect("TOPOMAP_FIELD"))
        .collect();
    let goal = map.node_near([v[0], v[1]]);
    let nav_map = map.nav_map();
    let nav = topomap_nav::SubgoalNavigator::new(
        nav_map.clone(),
        map.perception(),
        goal,
        Default::default(),
    )
    .expect("navigator");
    let c = nav.cost_to_go();
    let p = nav.params();
    let plan =
        topomap_nav::drivable_links(nav_map.graph(), p.plan_min_similarity, p.plan_bypass_hops);
    let n = map.node_near([v[2], v[3]]);
    println!(
        "node {n} at {:?}: cost-to-go {:.2}",
        map.poses[n].pose.position(),
        c[n]
    );
    for e in plan.edges(petgraph::graph::NodeIndex::new(n)) {
        let j = if e.source().index() == n {
            e.target().index()
        } else {
            e.source().index()
        };
        println!(
            "  {j} at {:?}: S {:.3}, cost-to-go {:.2}, via {:.2}",
            map.poses[j].pose.position(),
            e.weight(),
            c[j],
            c[j] + 1.0 / e.weight()
        );
    }
}

/// Heading errors on rendered pairs 0.5–3 m apart in one room:
/// `TOPOMAP_HEADINGS=pairs[,people]` (people stand 0.8–1.5 m from camera B).
fn headings(map: &common::SurveyMap, spec: &str) {
    use rand::{Rng, SeedableRng};
    use topomap_features::sift::SiftExtractor;
    use topomap_sim::pose::{Pose2, wrap_angle};
    use topomap_sim::world::{Person, Scene};
    use topomap_traits::FeatureExtractor;
    let v: Vec<usize> = spec
        .split(',')
        .map(|x| x.parse().expect("TOPOMAP_HEADINGS"))
        .collect();
    let (n, people) = (v[0], v.get(1).copied().unwrap_or(0));
    let plan = map.world.plan();
    let walls = plan.walls();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let sift: SiftExtractor = common::extractor();
    let cam: &dyn topomap_traits::CameraModel = &*map.camera;
    let rp = topomap_sim::render::RenderParams::default();
    let (mut errors, mut failed) = (Vec::new(), 0usize);
    let mut by_distance: Vec<(f64, f64)> = Vec::new();
    while errors.len() + failed < n {
        let r = rng.random_range(0..plan.rooms.len());
        let room = &plan.rooms[r];
        let m = 0.4;
        let mut p = || {
            Pose2::new(
                rng.random_range(room.min[0] + m..room.max[0] - m),
                rng.random_range(room.min[1] + m..room.max[1] - m),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        };
        let (a, b) = (p(), p());
        let d = a.distance(&b);
        if !(0.5..=3.0).contains(&d) {
            continue;
        }
        let mut scene = Scene::default();
        for k in 0..people {
            let ang: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let dist = rng.random_range(0.8..1.5);
            let q = [b.x + dist * ang.cos(), b.y + dist * ang.sin()];
            if topomap_sim::paths::clearance_to(&walls, q) > 0.3
                && (q[0] - a.x).hypot(q[1] - a.y) > 0.4
                && plan.room_at(q) == Some(r)
            {
                scene.people.push(Person::new(q, 500 + k as u64));
            }
        }
        let va = map
            .world
            .render(&a, cam, &Scene::default(), &rp)
            .expect("render");
        let vb = map.world.render(&b, cam, &scene, &rp).expect("render");
        let (fa, fb) = (
            sift.extract(&va.image).unwrap(),
            sift.extract(&vb.image).unwrap(),
        );
        let ia = topomap_graph::build::ImageInput::with_camera(&fa, cam);
        let ib = topomap_graph::build::ImageInput::with_camera(&fb, cam);
        let rec = topomap_graph::build::evaluate_pair(
            (0, &ia),
            (1, &ib),
            &topomap_brute::BruteForce::default(),
            &topomap_robust::verifier::planar(),
            &Default::default(),
            None,
            errors.len() as u64,
        )
        .expect("pair");
        let truth = a.relative_pose_to(&b).expect("distinct").ground_heading();
        let est = rec
            .verification
            .as_ref()
            .filter(|v| v.outcome == topomap_traits::Outcome::Verified)
            .and_then(|v| v.model.as_ref())
            .and_then(|m| m.ground_heading());
        match est {
            Some(h) => {
                let e = wrap_angle(h - truth);
                if e.abs() > 0.1 && std::env::var("TOPOMAP_HEADINGS_VERBOSE").is_ok() {
                    let five = topomap_graph::build::evaluate_pair(
                        (0, &ia),
                        (1, &ib),
                        &topomap_brute::BruteForce::default(),
                        &topomap_robust::verifier::five_point(),
                        &Default::default(),
                        None,
                        errors.len() as u64,
                    )
                    .expect("pair");
                    let v = rec.verification.as_ref().expect("verified");
                    let h5 = five
                        .verification
                        .as_ref()
                        .and_then(|v| v.model.as_ref())
                        .and_then(|m| m.ground_heading());
                    let yaw = v
                        .model
                        .as_ref()
                        .and_then(|m| m.pose)
                        .map(|p| p.ground_yaw());
                    println!(
                        "  gross: {a:?} → {b:?} ({d:.2} m): {} matches, {} inliers, heading {h:.3} vs {truth:.3}, yaw {yaw:?} vs {:.3}; five-point {h5:?}",
                        rec.matches.len(),
                        v.n_inliers(),
                        wrap_angle(b.theta - a.theta)
                    );
                }
                errors.push(e);
                by_distance.push((d, e.abs()));
            }
            None => failed += 1,
        }
    }
    let mut abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let q = |f: f64| abs[((abs.len() - 1) as f64 * f).round() as usize];
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let robust_sigma = 1.4826 * q(0.5);
    println!(
        "heading error, {} pairs 0.5–3 m apart, {people} people near B: failed {failed}; |error| median {:.4} rad, p90 {:.4}, p99 {:.4}, max {:.4}; rms {:.4}; 1.4826·MAD {:.4}; > 0.1 rad: {}",
        errors.len() + failed,
        q(0.5),
        q(0.9),
        q(0.99),
        q(1.0),
        rms,
        robust_sigma,
        abs.iter().filter(|&&e| e > 0.1).count()
    );
    for (lo, hi) in [(0.5, 1.0), (1.0, 2.0), (2.0, 3.0)] {
        let mut s: Vec<f64> = by_distance
            .iter()
            .filter(|(d, _)| *d >= lo && *d < hi)
            .map(|x| x.1)
            .collect();
        s.sort_by(f64::total_cmp);
        if !s.is_empty() {
            println!(
                "  {lo}–{hi} m: {} pairs, median {:.4}, max {:.4}",
                s.len(),
                s[s.len() / 2],
                s[s.len() - 1]
            );
        }
    }
}
