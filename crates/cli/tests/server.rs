//! Maps on a PostgreSQL server through the command line: `--map postgresql://…?map=NAME` builds
//! (batch and online), and every reading command answers as on the same map built into a file.
//! A throwaway server (`topomap_postgres::testing::TempServer`); skipped with a message without
//! the server binaries, a failure in CI (`TOPOMAP_REQUIRE_POSTGRES`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::*;
use topomap_map::{MapStore, SqliteStore};
use topomap_postgres::PostgresStore;
use topomap_postgres::testing::{MISSING, REQUIRE, TempServer};
use topomap_sim::pose::Pose2;

fn server() -> Option<TempServer> {
    let s = TempServer::start("cli").expect("start the test server");
    if s.is_none() {
        assert!(
            std::env::var_os(REQUIRE).is_none(),
            "{REQUIRE} is set (CI) but: {MISSING}"
        );
        eprintln!("skipped: {MISSING}");
    }
    s
}

/// Every record a reader sees, from any store.
fn records(store: &dyn MapStore) -> (Vec<topomap_map::ImageRecord>, Vec<topomap_map::EdgeRecord>) {
    (store.images().unwrap(), store.edges().unwrap())
}

/// The JSON of a command, without its `seconds` (timings differ between runs).
fn answer(args: &[&str]) -> serde_json::Value {
    let mut v = topomap_json(args);
    if let Some(o) = v.as_object_mut() {
        o.remove("seconds");
        o.remove("map");
    }
    v
}

#[test]
fn a_map_on_a_server_answers_as_the_same_map_in_a_file() {
    let Some(server) = server() else {
        return;
    };
    let tmp = TempDir::new("server");
    let dir = tmp.path().join("images");
    let poses: Vec<_> = survey_poses().into_iter().step_by(2).collect();
    render_all(&office(), &poses, &dir);
    let file = tmp.path().join("map.sqlite");
    let url = server.url("floor1");
    for map in [s(&file), url.as_str()] {
        // topomap_json adds --json --quiet itself.
        let args = build_args(&dir, std::path::Path::new(map), false);
        let out = topomap_json(&strs(&args[1..]));
        assert_eq!(out["images"].as_u64(), Some(poses.len() as u64), "{out}");
    }
    let from_file = records(&SqliteStore::open_read_only(&file).unwrap());
    let from_server = records(&PostgresStore::open_read_only(&url).unwrap());
    assert_eq!(
        from_file, from_server,
        "the same images and edges, bit for bit"
    );
    let feats_equal = (0..poses.len() as u32).all(|i| {
        let a = SqliteStore::open_read_only(&file)
            .unwrap()
            .features(i)
            .unwrap();
        let b = PostgresStore::open_read_only(&url)
            .unwrap()
            .features(i)
            .unwrap();
        a.keypoints() == b.keypoints() && a.descriptors() == b.descriptors()
    });
    assert!(feats_equal, "features differ");

    let query = tmp.path().join("query.png");
    render_to(&office(), &Pose2::new(4.1, 1.15, 0.4), &query);
    let (from, to) = (&poses[0].0, &poses[poses.len() - 1].0);
    for args in [
        vec!["edges"],
        vec!["reduce"],
        vec!["cluster", "-k", "2"],
        vec!["plan", "--from", from, "--to", to],
        vec!["localize", "--image", s(&query)],
    ] {
        let with = |map: &str| {
            let mut a = vec![args[0], "--map", map];
            a.extend(&args[1..]);
            answer(&a)
        };
        assert_eq!(with(s(&file)), with(&url), "{}", args[0]);
    }
    // A batch build into a map that holds images is refused before any work; a second map in
    // the same database is independent.
    let again = build_args(&dir, std::path::Path::new(&url), false);
    topomap_fails(&strs(&again), &["already holds", "map postgresql://"]);
    assert_eq!(
        PostgresStore::list_maps(&url).unwrap(),
        vec!["floor1".to_string()]
    );
    // --max-map-size limits files only.
    let mut limited = build_args(&dir, std::path::Path::new(&server.url("floor2")), false);
    limited.extend(["--max-map-size".into(), "1M".into()]);
    topomap_fails(&strs(&limited), &["--max-map-size limits a map file"]);
    // `backup` copies files; a server map says how it is backed up.
    topomap_fails(
        &[
            "backup",
            "--map",
            &url,
            "--to",
            s(&tmp.path().join("b.sqlite")),
        ],
        &["pg_dump"],
    );
}

#[test]
fn two_online_builds_on_one_server_map_exclude_each_other_and_a_rerun_changes_nothing() {
    let Some(server) = server() else {
        return;
    };
    let tmp = TempDir::new("server-online");
    let dir = tmp.path().join("images");
    let poses: Vec<_> = survey_poses().into_iter().take(8).collect();
    render_all(&office(), &poses, &dir);
    let url = server.url("robots");
    let file = tmp.path().join("online.sqlite");
    let online = |map: &str| {
        strs(&build_args(&dir, std::path::Path::new(map), true))
            .into_iter()
            .map(String::from)
            .collect::<Vec<_>>()
    };
    for map in [url.as_str(), s(&file)] {
        let out = topomap(&online(map).iter().map(String::as_str).collect::<Vec<_>>());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let server_records = records(&PostgresStore::open_read_only(&url).unwrap());
    assert_eq!(
        server_records,
        records(&SqliteStore::open_read_only(&file).unwrap()),
        "an online map on the server equals the file's"
    );
    // A rerun on the finished map changes nothing.
    let out = topomap(&online(&url).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        records(&PostgresStore::open_read_only(&url).unwrap()),
        server_records
    );
    // While one builder holds the map, another is refused with Busy naming the holder.
    let mut holder = PostgresStore::open(&url).unwrap();
    holder.lock_exclusive().unwrap();
    let mut args = online(&url);
    args.push("--json".into());
    let out = topomap(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(v["error"]["kind"], "busy", "{v}");
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("in use by another exclusive writer"),
        "{v}"
    );
    drop(holder);
}

#[test]
fn two_robots_build_one_server_map_at_once_and_use_each_others_nodes() {
    let Some(server) = server() else {
        return;
    };
    let tmp = TempDir::new("server-robots");
    let world = office();
    // Robot a drives the corridor east, robot b west a little to the north of it.
    let routes: Vec<(&str, Vec<(String, Pose2)>)> = vec![
        (
            "a",
            (0..9)
                .map(|i| {
                    (
                        format!("a{i:03}.png"),
                        Pose2::new(0.8 + 0.8 * i as f64, 1.0, 0.0),
                    )
                })
                .collect(),
        ),
        (
            "b",
            (0..9)
                .map(|i| {
                    let x = 7.3 - 0.8 * i as f64;
                    (
                        format!("b{i:03}.png"),
                        Pose2::new(x, 1.2, std::f64::consts::PI),
                    )
                })
                .collect(),
        ),
    ];
    for (robot, poses) in &routes {
        render_all(&world, poses, &tmp.path().join(robot));
    }
    let url = server.url("two_robots");
    let args = |robot: &str| -> Vec<String> {
        let mut v = build_args(&tmp.path().join(robot), std::path::Path::new(&url), true);
        v.extend(["--robot".into(), robot.into(), "--json".into()]);
        v
    };
    let last_json = |out: &std::process::Output| -> serde_json::Value {
        let text = String::from_utf8_lossy(&out.stdout);
        serde_json::from_str(text.lines().last().unwrap_or("")).unwrap()
    };
    // Both robots at once.
    let children: Vec<_> = routes
        .iter()
        .map(|(robot, _)| {
            std::process::Command::new(env!("CARGO_BIN_EXE_topomap"))
                .args(args(robot))
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let summaries: Vec<serde_json::Value> = children
        .into_iter()
        .map(|c| {
            let out = c.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            last_json(&out)
        })
        .collect();
    // Every frame once, in its robot's order, under its robot.
    let map = PostgresStore::open_read_only(&url).unwrap();
    let frames = map.frames().unwrap();
    assert_eq!(frames.len(), 18);
    for (k, (robot, poses)) in routes.iter().enumerate() {
        let names: Vec<&str> = frames
            .iter()
            .filter(|f| f.track == *robot)
            .map(|f| f.name.as_str())
            .collect();
        let want: Vec<&str> = poses.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, want, "robot {robot}'s frames");
        assert_eq!(summaries[k]["robot"], *robot);
    }
    // They used each other's nodes: a link between the nodes of the two robots, or a frame of
    // one matched to a node of the other; and at least the later one followed the other's nodes.
    let owner: std::collections::HashMap<u32, &str> = frames
        .iter()
        .filter(|f| f.added)
        .map(|f| (f.node, f.track.as_str()))
        .collect();
    let edges = map.edges().unwrap();
    let across_links = edges.iter().filter(|e| owner[&e.a] != owner[&e.b]).count();
    let across_matches = frames
        .iter()
        .filter(|f| !f.added && owner[&f.node] != f.track)
        .count();
    eprintln!(
        "two robots: {} nodes, {} edges ({across_links} between the robots), \
         {across_matches} frames matched the other robot's node; followed {} / {}",
        owner.len(),
        edges.len(),
        summaries[0]["followed"],
        summaries[1]["followed"]
    );
    // Which of the two happens depends on how the robots' frames interleave: when the later robot
    // matches every frame to the earlier one's nodes there is no link between their nodes (seen
    // in 1 of 4 runs: 0 links, 9 frames matched).
    assert!(across_links + across_matches > 0);
    assert!(
        summaries
            .iter()
            .any(|v| v["followed"].as_u64().unwrap() > 0)
    );
    // A rerun of both changes nothing (every frame is in the map).
    let before = (records(&map), frames.clone());
    for (robot, _) in &routes {
        let out = topomap(&strs(&args(robot)));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!((records(&map), map.frames().unwrap()), before);
    // A second build of robot a while another holds its track is refused, naming the robot;
    // robot b goes on meanwhile.
    let mut holder = PostgresStore::open(&url).unwrap();
    holder.lock_track("a").unwrap();
    let out = topomap(&strs(&args("a")));
    assert_eq!(out.status.code(), Some(1));
    let v = last_json(&out);
    assert_eq!(v["error"]["kind"], "busy", "{v}");
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("robot `a`"),
        "{v}"
    );
    let out = topomap(&strs(&args("b")));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(holder);
}

#[test]
fn a_failed_build_leaves_no_map_on_the_server() {
    let Some(server) = server() else {
        return;
    };
    let tmp = TempDir::new("server-failed");
    let dir = tmp.path().join("one");
    render_all(&office(), &survey_poses()[..1], &dir);
    // A batch map needs two images: the map this build created is removed again.
    let url = server.url("too_few");
    let out = topomap(&strs(&build_args(&dir, std::path::Path::new(&url), false)));
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A size limit is for files: refused before anything is made on the server.
    let sized = server.url("sized");
    for online in [false, true] {
        let mut args = build_args(&dir, std::path::Path::new(&sized), online);
        args.extend(["--max-map-size".into(), "10M".into()]);
        let out = topomap(&strs(&args));
        assert_eq!(out.status.code(), Some(1));
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("--max-map-size limits a map file"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        PostgresStore::list_maps(&url).unwrap(),
        Vec::<String>::new()
    );
}

#[test]
fn copy_moves_maps_between_a_file_and_a_server_record_for_record() {
    let Some(server) = server() else {
        return;
    };
    let tmp = TempDir::new("server-copy");
    let dir = tmp.path().join("images");
    let poses: Vec<_> = survey_poses().into_iter().take(10).collect();
    render_all(&office(), &poses, &dir);
    for online in [false, true] {
        let kind = if online { "online" } else { "batch" };
        let file = tmp.path().join(format!("{kind}.sqlite"));
        let out = topomap(&strs(&build_args(&dir, &file, online)));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        topomap_json(&["reduce", "--map", s(&file)]);
        topomap_json(&["cluster", "--map", s(&file), "-k", "2"]);
        let url = server.url(&format!("copied_{kind}"));
        let back = tmp.path().join(format!("{kind}-back.sqlite"));
        let up = topomap_json(&["copy", "--from", s(&file), "--to", &url]);
        let n = SqliteStore::open_read_only(&file)
            .unwrap()
            .image_count()
            .unwrap();
        assert_eq!(up["images"].as_u64(), Some(n as u64), "{up}");
        let frames = if online { poses.len() as u64 } else { 0 };
        assert_eq!(up["frames"].as_u64(), Some(frames), "{up}");
        topomap_json(&["copy", "--from", &url, "--to", s(&back)]);
        let original = SqliteStore::open_read_only(&file).unwrap();
        topomap_map::copy::compare(&original, &PostgresStore::open_read_only(&url).unwrap())
            .unwrap();
        topomap_map::copy::compare(&original, &SqliteStore::open_read_only(&back).unwrap())
            .unwrap();
        // The copy is a map like the original: an online rerun on it changes nothing.
        if online {
            let out = topomap(&strs(&build_args(&dir, std::path::Path::new(&url), true)));
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            topomap_map::copy::compare(&original, &PostgresStore::open_read_only(&url).unwrap())
                .unwrap();
        }
        // Never onto a map that holds something, never over a file.
        topomap_fails(
            &["copy", "--from", s(&file), "--to", &url],
            &["a copy goes into a new map"],
        );
        topomap_fails(&["copy", "--from", &url, "--to", s(&back)], &["exists"]);
    }
}
