//! The crash test: SIGKILL the online builder mid-run; the map opens and holds every image that
//! was reported as added, and a second run continues it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::io::{BufRead, BufReader};
use std::os::unix::process::ExitStatusExt;
use std::process::{Command, Stdio};

use common::*;
use topomap_map::{Map, MapStore, SqliteStore};
use topomap_sim::pose::Pose2;

/// One pose in each room of the office and three far apart in the corridor.
const SPOTS: [[f64; 2]; 10] = [
    [3.0, 4.5],
    [9.0, -2.5],
    [15.0, 4.5],
    [1.5, 1.0],
    [3.0, -2.5],
    [9.0, 4.5],
    [16.5, 1.0],
    [15.0, -2.5],
    [9.0, 1.0],
    [4.5, 5.5],
];
/// Look-alike buildings with their own textures, so that frames rarely match and most are added.
const WORLDS: u64 = 4;

#[test]
fn killed_online_build_keeps_every_reported_image() {
    let t = std::time::Instant::now();
    let tmp = TempDir::new("crash");
    let dir = tmp.path().join("frames");
    std::fs::create_dir_all(&dir).unwrap();
    let worlds: Vec<_> = (0..WORLDS).map(|s| office_variant(s + 1, 64.0)).collect();
    let n_frames = WORLDS as usize * SPOTS.len();
    for i in 0..n_frames {
        let (w, spot) = (i % WORLDS as usize, SPOTS[i / WORLDS as usize]);
        let pose = Pose2::new(spot[0], spot[1], 0.37 * i as f64 - 3.0);
        render_to(&worlds[w], &pose, &dir.join(format!("frame{i:03}.png")));
    }
    eprintln!(
        "worlds and frames rendered in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let map = tmp.path().join("map.sqlite");
    let spec = panorama_spec();
    let args = [
        "--quiet",
        "build",
        "--online",
        "--images",
        s(&dir),
        "--camera",
        &spec,
        "--map",
        s(&map),
        // The scenario needs a run that adds frames for a while: with the navigation paper's
        // fixed ratio most of these frames become nodes (the default a-contrario acceptance links
        // more of them to the map, and the run ends before the kill).
        "--similarity",
        "inlier-ratio",
    ];
    let mut child = Command::new(env!("CARGO_BIN_EXE_topomap"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut added = Vec::new();
    let mut lines = 0;
    for line in BufReader::new(stdout).lines() {
        let line = line.unwrap();
        lines += 1;
        if let Some(rest) = line.strip_prefix("added ") {
            added.push(rest.split(" as node ").next().unwrap().to_string());
            if added.len() == 10 {
                break;
            }
        }
    }
    eprintln!(
        "{} added of {lines} frames at {:.1} s",
        added.len(),
        t.elapsed().as_secs_f64()
    );
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert_eq!(
        status.signal(),
        Some(9),
        "killed mid-run after {lines} lines: {status:?}"
    );
    assert_eq!(
        added.len(),
        10,
        "ten frames were added before the kill ({lines} lines)"
    );

    let store = SqliteStore::open_read_only(&map).unwrap();
    let names: Vec<String> = store
        .images()
        .unwrap()
        .into_iter()
        .map(|i| i.name)
        .collect();
    for a in &added {
        assert!(
            names.contains(a),
            "{a} was reported as added but is not in the map {names:?}"
        );
    }
    assert!(
        names.len() < n_frames,
        "the build was stopped before the end"
    );
    let loaded = Map::load(&store).unwrap();
    assert_eq!(loaded.len(), names.len());
    assert!(
        store.edges().unwrap().len() + 1 >= names.len().min(2),
        "links were stored"
    );
    drop(store);

    // A second run continues the map: the frames already in it are skipped, the rest processed.
    let v = topomap_json(&args[1..]);
    let skipped: Vec<&str> = v["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    for a in &added {
        assert!(
            skipped.contains(&a.as_str()),
            "{a} should be skipped on the second run: {v}"
        );
    }
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len() + skipped.len(), n_frames, "{v}");
    eprintln!(
        "continued in {:.1} s: {}",
        t.elapsed().as_secs_f64(),
        v["images"]
    );
    let store = SqliteStore::open_read_only(&map).unwrap();
    assert_eq!(
        store.image_count().unwrap(),
        v["images"].as_u64().unwrap() as usize
    );
}

#[test]
fn killed_and_resumed_online_build_stores_the_edges_of_an_uninterrupted_one() {
    let tmp = TempDir::new("resume");
    let dir = tmp.path().join("frames");
    // A drive along the corridor and into office N1, then back: frames match and add nodes.
    let poses = survey_poses();
    let mut tour: Vec<(String, Pose2)> = poses.clone();
    tour.extend(poses.iter().rev().enumerate().map(|(i, (_, p))| {
        (
            format!("img{:03}.png", poses.len() + i),
            Pose2::new(p.x + 0.2, p.y, p.theta + 0.5),
        )
    }));
    render_all(&office(), &tour, &dir);
    let spec = panorama_spec();
    let args = |map: &std::path::Path| -> Vec<String> {
        [
            "--json",
            "--quiet",
            "build",
            "--online",
            "--images",
            s(&dir),
            "--camera",
            &spec,
            "--map",
            s(map),
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };
    let run = |map: &std::path::Path| {
        let a = args(map);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        topomap_json(&a[2..])
    };
    let reference = tmp.path().join("reference.sqlite");
    let v = run(&reference);
    let want = map_records(&reference);
    let frames = v["frames"].as_array().unwrap();
    let matched = frames.iter().filter(|f| f["outcome"] == "matched").count();
    assert!(
        matched > 0 && matched < tour.len(),
        "a tour that matches and adds: {v}"
    );
    // A rerun of a finished build changes nothing.
    let again = run(&reference);
    assert_eq!(
        again["skipped"].as_array().unwrap().len(),
        tour.len(),
        "{again}"
    );
    assert_eq!(map_records(&reference), want, "a rerun changed the map");

    for (k, stop_after) in (3..tour.len()).step_by(4).enumerate() {
        let map = tmp.path().join(format!("killed{k}.sqlite"));
        let a = args(&map);
        let mut child = Command::new(env!("CARGO_BIN_EXE_topomap"))
            .args(&a)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let mut seen = 0;
        for line in BufReader::new(stdout).lines() {
            let line = line.unwrap();
            if line.contains("\"frame\"") {
                seen += 1;
                if seen == stop_after {
                    break;
                }
            }
        }
        child.kill().unwrap();
        child.wait().unwrap();
        let v = run(&map);
        let skipped = v["skipped"].as_array().unwrap().len();
        eprintln!(
            "killed after {stop_after} frame lines: {skipped} of {} frames kept",
            tour.len()
        );
        assert!(
            skipped >= stop_after,
            "{skipped} frames kept of ≥ {stop_after} reported"
        );
        assert_eq!(
            map_records(&map),
            want,
            "killed after {stop_after} frames ({skipped} kept) and resumed: the edges differ"
        );
    }
}

/// `--max-map-size` as a full disk: an online build at 4/5 of the size its map needs stops with an
/// I/O error in JSON and keeps exactly the frames it reported; a batch build at the same limit
/// stores nothing and leaves no map file.
#[test]
fn a_build_at_its_size_limit_keeps_what_it_reported() {
    let tmp = TempDir::new("size-limit");
    let dir = tmp.path().join("frames");
    std::fs::create_dir_all(&dir).unwrap();
    let world = office();
    for (i, spot) in SPOTS.iter().enumerate() {
        let pose = Pose2::new(spot[0], spot[1], 0.5 * i as f64);
        render_to(&world, &pose, &dir.join(format!("frame{i:03}.png")));
    }
    let full = tmp.path().join("full.sqlite");
    let out = topomap(&strs(&build_args(&dir, &full, true)));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let size = std::fs::metadata(&full).unwrap().len();
    let limit = (size * 4 / 5).to_string();
    let limited = tmp.path().join("limited.sqlite");
    let mut args = build_args(&dir, &limited, true);
    args.extend(["--json".into(), "--max-map-size".into(), limit.clone()]);
    let out = topomap(&strs(&args));
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (last, frames) = lines.split_last().expect("JSON lines");
    assert_eq!(last["error"]["kind"], "io", "{last}");
    let message = last["error"]["message"].as_str().unwrap();
    assert!(message.contains("full"), "{message}");
    let reported: Vec<&str> = frames
        .iter()
        .map(|f| f["frame"]["name"].as_str().unwrap())
        .collect();
    assert!(
        !reported.is_empty() && reported.len() < SPOTS.len(),
        "{} of {} frames reported before the limit",
        reported.len(),
        SPOTS.len()
    );
    let store = SqliteStore::open_read_only(&limited).unwrap();
    let stored: Vec<String> = store
        .frames()
        .unwrap()
        .into_iter()
        .map(|f| f.name)
        .collect();
    assert_eq!(
        stored, reported,
        "the map holds exactly the frames reported"
    );
    assert!(std::fs::metadata(&limited).unwrap().len() <= size * 4 / 5 + 4096);
    drop(store);
    eprintln!(
        "limit {limit} bytes (the whole map: {size}): {} of {} frames stored, then: {message}",
        reported.len(),
        SPOTS.len()
    );
    // Batch: nothing stored, no file left behind.
    let batch = tmp.path().join("batch.sqlite");
    let mut args = build_args(&dir, &batch, false);
    args.extend(["--max-map-size".into(), limit]);
    topomap_fails(&strs(&args), &["full"]);
    assert!(!batch.exists(), "a failed batch build left its map file");
    // A bad size is a usage error.
    let mut args = build_args(&dir, &batch, false);
    args.extend(["--max-map-size".into(), "12 parsecs".into()]);
    topomap_usage(&strs(&args), &["unknown size unit `parsecs`"]);
}
