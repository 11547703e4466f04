//! Integration tests of the robot simulator in the office plan.

use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::paths::clearance_to;
use topomap_sim::pose::Pose2;
use topomap_sim::robot::{Robot, RobotParams};
use topomap_traits::{ErrorKind, HasErrorKind, Motion};

fn forward(distance: f64) -> Motion {
    Motion {
        turn: 0.0,
        direction: 0.0,
        distance,
    }
}

#[test]
fn free_straight_move_ends_where_expected() {
    let plan = FloorPlan::office();
    let mut robot =
        Robot::new(&plan, Pose2::new(1.0, 3.0, 0.0), RobotParams::default(), 3).unwrap();
    let out = robot
        .execute(&Motion {
            turn: FRAC_PI_2 / 2.0,
            direction: 0.0,
            distance: 2.0,
        })
        .unwrap();
    let s = 2.0 / 2f64.sqrt();
    assert!(!out.collided);
    assert!((out.pose.x - (1.0 + s)).abs() < 1e-12 && (out.pose.y - (3.0 + s)).abs() < 1e-12);
    assert!((out.pose.theta - FRAC_PI_2 / 2.0).abs() < 1e-12);
    assert_eq!(out.travelled, 2.0);
    assert_eq!(
        out.odometry,
        Motion {
            turn: FRAC_PI_2 / 2.0,
            direction: 0.0,
            distance: 2.0
        }
    );
    assert_eq!(robot.trajectory().len(), 2);
    assert!((robot.path_length() - 2.0).abs() < 1e-12);
    assert_eq!(robot.collisions(), 0);
}

#[test]
fn driving_into_a_wall_stops_at_the_radius_and_counts_a_collision() {
    let plan = FloorPlan::office();
    let walls = plan.walls();
    let params = RobotParams::default();
    // In office N2 ([6, 12] × [2, 7]) facing north, 1 m from the north wall.
    let mut robot = Robot::new(&plan, Pose2::new(9.0, 6.0, FRAC_PI_2), params, 0).unwrap();
    let no_push = RobotParams {
        push_back: 0.0,
        ..params
    };
    let mut still = Robot::new(&plan, Pose2::new(9.0, 6.0, FRAC_PI_2), no_push, 0).unwrap();
    let out = still.execute(&forward(2.0)).unwrap();
    assert!(out.collided);
    assert!((out.pose.y - (7.0 - 0.2)).abs() < 1e-6, "{:?}", out.pose);
    assert!(clearance_to(&walls, out.pose.position()) >= 0.2);
    assert!((out.travelled - 0.8).abs() < 1e-6);
    assert!(
        (out.odometry.distance - 0.8).abs() < 1e-6,
        "odometry is cut short"
    );
    assert_eq!(still.collisions(), 1);

    let out = robot.execute(&forward(2.0)).unwrap();
    assert!(out.collided);
    assert!((out.pushed - 0.15).abs() < 1e-9);
    assert!(
        (out.pose.y - (7.0 - 0.2 - 0.15)).abs() < 1e-6,
        "{:?}",
        out.pose
    );
    assert_eq!(robot.collisions(), 1);
    // Driving along the wall afterwards is free.
    let out = robot
        .execute(&Motion {
            turn: -FRAC_PI_2,
            direction: 0.0,
            distance: 1.0,
        })
        .unwrap();
    assert!(!out.collided);
    assert_eq!(robot.collisions(), 1);
    // Hitting a door jamb's end from the side: from the corridor drive north-west at x = 8.3 into
    // the jamb at (8.5, 2).
    let mut r2 = Robot::new(&plan, Pose2::new(8.3, 1.0, FRAC_PI_2), no_push, 0).unwrap();
    let out = r2.execute(&forward(2.0)).unwrap();
    assert!(out.collided);
    let c = clearance_to(&walls, out.pose.position());
    assert!((c - 0.2).abs() < 1e-6, "{c}");
}

#[test]
fn invalid_commands_and_starts_are_errors() {
    let plan = FloorPlan::office();
    let p = RobotParams::default();
    let mut robot = Robot::new(&plan, Pose2::new(9.0, 4.0, 0.0), p, 0).unwrap();
    for bad in [
        Motion {
            turn: f64::NAN,
            direction: 0.0,
            distance: 1.0,
        },
        Motion {
            turn: 0.0,
            direction: f64::INFINITY,
            distance: 1.0,
        },
        Motion {
            turn: 0.0,
            direction: 0.0,
            distance: -1.0,
        },
    ] {
        assert_eq!(
            robot.execute(&bad).unwrap_err().kind(),
            ErrorKind::InvalidParameter
        );
    }
    assert_eq!(
        robot.trajectory().len(),
        1,
        "failed commands do not move the robot"
    );
    let e = Robot::new(&plan, Pose2::new(f64::NAN, 4.0, 0.0), p, 0).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NonFinite);
    let e = Robot::new(&plan, Pose2::new(30.0, 4.0, 0.0), p, 0).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    let e = Robot::new(&plan, Pose2::new(9.0, 6.9, 0.0), p, 0).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
}

fn noisy() -> RobotParams {
    RobotParams {
        sigma_distance_per_m: 0.05,
        sigma_turn_per_rad: 0.1,
        sigma_turn_per_m: 0.05,
        ..Default::default()
    }
}

#[test]
fn same_seed_gives_the_same_trajectory() {
    let plan = FloorPlan::office();
    let run = |seed| {
        let mut robot = Robot::new(&plan, Pose2::new(3.0, 1.0, 0.0), noisy(), seed).unwrap();
        for k in 0..50 {
            let cmd = Motion {
                turn: 0.3 * ((k % 7) as f64 - 3.0),
                direction: 0.0,
                distance: 0.7,
            };
            robot.execute(&cmd).unwrap();
        }
        (robot.trajectory().to_vec(), robot.collisions())
    };
    let (a, ca) = run(11);
    let (b, cb) = run(11);
    assert_eq!(a, b);
    assert_eq!(ca, cb);
    let (c, _) = run(12);
    assert_ne!(a, c);
}

#[test]
fn noise_of_configured_sigma_produces_that_spread() {
    let plan = FloorPlan::office();
    let params = noisy();
    let n = 2000;
    let (mut d_sum, mut d_sq, mut t_sum, mut t_sq, mut h_sq) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for seed in 0..n {
        // Turn by 1 rad, then drive 2 m in the middle of office N2: no wall is reached.
        let start = Pose2::new(7.5, 3.0, 0.0);
        let mut robot = Robot::new(&plan, start, params, seed).unwrap();
        let out = robot
            .execute(&Motion {
                turn: 1.0,
                direction: 0.0,
                distance: 2.0,
            })
            .unwrap();
        assert!(!out.collided);
        let d = out.pose.distance(&start);
        d_sum += d;
        d_sq += d * d;
        // The chord direction is θ₀ + turn + drift/2, the final heading θ₀ + turn + drift.
        let chord = (out.pose.y - start.y).atan2(out.pose.x - start.x);
        let drift = 2.0 * (out.pose.theta - chord);
        let turn = out.pose.theta - drift;
        t_sum += turn;
        t_sq += turn * turn;
        h_sq += drift * drift;
        assert_eq!(out.odometry.distance, 2.0, "odometry has no hidden slip");
    }
    let nf = n as f64;
    let sd = |s: f64, s2: f64| (s2 / nf - (s / nf).powi(2)).sqrt();
    let d_sd = sd(d_sum, d_sq);
    let t_sd = sd(t_sum, t_sq);
    let h_sd = (h_sq / nf).sqrt();
    // Expected: distance σ = 0.05·2 = 0.1 m; turn σ = 0.1·1 = 0.1 rad; drift σ = 0.05·2 = 0.1 rad.
    // With 2000 samples the standard error of a σ estimate is about 1.6 %.
    for (name, got) in [("distance", d_sd), ("turn", t_sd), ("drift", h_sd)] {
        assert!((got - 0.1).abs() < 0.01, "{name}: σ = {got}");
    }
    assert!((d_sum / nf - 2.0).abs() < 0.01);
    assert!((t_sum / nf - 1.0).abs() < 0.01);
}

fn office_free_pose() -> impl Strategy<Value = Pose2> {
    (0.0..18.0f64, -5.0..7.0f64, -PI..PI).prop_filter_map("free start", |(x, y, t)| {
        let plan = FloorPlan::office();
        let p = Pose2::new(x, y, t);
        (plan.room_at([x, y]).is_some() && clearance_to(&plan.walls(), [x, y]) >= 0.25).then_some(p)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn robot_never_ends_inside_a_wall_or_outside_the_building(
        start in office_free_pose(),
        cmds in proptest::collection::vec((-4.0..4.0f64, -PI..PI, 0.0..3.0f64), 1..40),
        seed in 0u64..1000,
    ) {
        let plan = FloorPlan::office();
        let walls = plan.walls();
        let mut robot = Robot::new(&plan, start, noisy(), seed).unwrap();
        for (turn, direction, distance) in cmds {
            let out = robot.execute(&Motion { turn, direction, distance }).unwrap();
            let p = out.pose.position();
            prop_assert!(plan.room_at(p).is_some(), "outside at {:?}", p);
            let c = clearance_to(&walls, p);
            prop_assert!(c >= 0.2, "clearance {} at {:?}", c, p);
            prop_assert!(out.travelled <= distance.min(2.0) * 1.5 + 1e-9);
        }
    }
}

/// Not a test of speed (no assertion): prints the cost of building the office's free space and
/// of one shortest-path query. Run with
/// `cargo test --release -p topomap-sim --test robot -- --ignored --nocapture`.
#[test]
#[ignore]
fn report_shortest_path_time() {
    use topomap_sim::paths::FreeSpace;
    let plan = FloorPlan::office();
    let mut build = Vec::new();
    let mut query = Vec::new();
    for _ in 0..7 {
        let t = std::time::Instant::now();
        let space = FreeSpace::new(&plan, 0.2).unwrap();
        build.push(t.elapsed().as_secs_f64() * 1e3);
        let t = std::time::Instant::now();
        for _ in 0..100 {
            space
                .shortest_path([3.0, -3.0], [15.0, 4.0])
                .unwrap()
                .unwrap();
        }
        query.push(t.elapsed().as_secs_f64() * 1e3 / 100.0);
        if build.len() == 1 {
            println!("{} graph nodes", space.node_count());
        }
    }
    build.sort_by(f64::total_cmp);
    query.sort_by(f64::total_cmp);
    println!(
        "FreeSpace::new median {:.2} ms; shortest_path median {:.3} ms",
        build[3], query[3]
    );
}
