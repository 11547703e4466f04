//! A fleet's map: eight robots, each an online builder in its own process with its own track,
//! drive their own routes through one building and add 200 frames each to one map on a
//! throwaway PostgreSQL server at once. During the run the server restarts and two robots are
//! killed (SIGKILL) and started again, resuming their tracks.
//!
//! Checked: every frame is recorded once, in its route's order, under its robot's track; every
//! image holds the features of the frame of that name (nothing misattributed); robots link to and
//! match each other's nodes (loop closures between robots); and **one builder replaying all
//! frames in the order the server recorded them, into an SQLite map, builds the same map**:
//! identical images, features, edges, frames, meta and blobs
//! ([`topomap_map::copy::compare`]).
//!
//! The frames are landmark-level observations ([`LandmarkScene::observe`]) of the office, seen
//! through a forward-looking 640×480 pinhole camera (a panorama sees a whole room from anywhere
//! in it, and the keyframe rule maps a room with one node: 14 nodes for the 1600 frames).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::{HashMap, HashSet};
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use topomap_map::build::Extracted;
use topomap_map::copy::compare;
use topomap_map::online::{FrameOutcome, OnlineBuilder};
use topomap_map::{BuildConfig, SqliteStore};
use topomap_postgres::testing::{MISSING, REQUIRE, TempServer};
use topomap_postgres::{MapStore, Named, PostgresStore};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::landmarks::{LandmarkParams, LandmarkScene, ObserveParams, tour_poses};
use topomap_traits::{ErrorKind, FeatureSet, HasErrorKind};

const ROBOTS: usize = 8;
const FRAMES: usize = 200;
/// The robots killed during the run (and started again).
const KILLED: [usize; 2] = [2, 5];
const SPEC: &str = "pinhole:fx=500,fy=500,cx=320,cy=240";
const WIDTH: u32 = 640;
const HEIGHT: u32 = 480;
const ROBOT_ENV: &str = "TOPOMAP_FLEET_ROBOT";
const URL_ENV: &str = "TOPOMAP_FLEET_URL";

fn track(r: usize) -> String {
    format!("robot{r}")
}

/// Robot `r`'s frames: a tour of the office (its own waypoints), a frame every 0.3 m.
fn route(r: usize) -> Vec<Extracted> {
    let plan = FloorPlan::office();
    let scene = LandmarkScene::generate(&plan, &LandmarkParams::default(), 11).unwrap();
    let camera = topomap_map::map::camera_for(SPEC, WIDTH, HEIGHT).unwrap();
    let spec = SPEC.to_string();
    let params = ObserveParams {
        max_features: 300,
        ..ObserveParams::default()
    };
    let poses = tour_poses(&plan, FRAMES, 0.3, 0.35, 100 + r as u64).unwrap();
    poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let obs = scene
                .observe(p, camera.as_dyn(), 1.2, &params, (r * 10_000 + i) as u64)
                .unwrap();
            Extracted {
                name: format!("r{r}-{i:03}"),
                camera: spec.clone(),
                width: WIDTH,
                height: HEIGHT,
                features: obs.features,
            }
        })
        .collect()
}

fn config() -> BuildConfig {
    BuildConfig {
        camera: SPEC.to_string(),
        candidates: 8,
        ..BuildConfig::default()
    }
}

/// The vocabulary's training frames (the same for every robot; the first robot to store its
/// vocabulary sets the map's).
fn training() -> Vec<FeatureSet> {
    route(0).into_iter().take(40).map(|f| f.features).collect()
}

/// Retries `f` while the server is away (a restart) or the killed robot's session still holds
/// its track: what a robot's supervisor would do.
fn patiently<T>(what: &str, mut f: impl FnMut() -> topomap_traits::Result<T>) -> T {
    let start = Instant::now();
    loop {
        match f() {
            Ok(v) => return v,
            Err(e)
                if matches!(e.kind(), ErrorKind::Io | ErrorKind::Busy)
                    && start.elapsed() < Duration::from_secs(60) =>
            {
                std::thread::sleep(Duration::from_millis(200));
            }
            Err(e) => panic!("{what}: {e}"),
        }
    }
}

/// One robot: resumes its track (skipping the frames already recorded) and adds the rest.
fn run_robot(url: &str, r: usize) {
    let frames = route(r);
    let training = training();
    let refs: Vec<&FeatureSet> = training.iter().collect();
    let track = track(r);
    let mut store = patiently("open the map", || {
        let (mut s, _) = PostgresStore::open_or_create(url)?;
        s.lock_track(&track)?;
        Ok(s)
    });
    let done: HashSet<String> = patiently("read the frames", || store.frames())
        .into_iter()
        .filter(|f| f.track == track)
        .map(|f| f.name)
        .collect();
    let mut builder = OnlineBuilder::with_track(&mut store, &config(), &refs, &track).unwrap();
    let (mut added, mut matched_other) = (0, 0);
    let mut own: HashSet<u32> = HashSet::new();
    for f in frames.iter().filter(|f| !done.contains(&f.name)) {
        match builder.push(f).unwrap() {
            FrameOutcome::Added { id, .. } => {
                added += 1;
                own.insert(id);
            }
            FrameOutcome::Matched { node, .. } => {
                if !own.contains(&node) {
                    matched_other += 1;
                }
            }
        }
    }
    println!(
        "FLEET robot={r} resumed_after={} added={added} conflicts={} followed={} matched_not_own={matched_other}",
        done.len(),
        builder.conflicts(),
        builder.followed()
    );
}

#[test]
#[ignore = "one robot of fleet_of_eight_robots_builds_one_map (run as a child process)"]
fn fleet_robot_process() {
    if let (Ok(r), Ok(url)) = (std::env::var(ROBOT_ENV), std::env::var(URL_ENV)) {
        run_robot(&url, r.parse().unwrap());
    }
}

fn spawn_robot(url: &str, r: usize) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "fleet_robot_process",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(ROBOT_ENV, r.to_string())
        .env(URL_ENV, url)
        // Eight robots share two cores: one verification thread each.
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn output(mut child: Child) -> (bool, String) {
    let status = child.wait().unwrap();
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (status.success(), format!("{out}{err}"))
}

/// A reader beside the robots: loads the whole map from one snapshot and checks that its parts
/// agree (every edge between loaded images — `Map::load` checks it —, one image per added
/// frame). Returns the images loaded, `None` while the map is not there or the server is away.
fn load_snapshot(url: &str) -> Option<usize> {
    let store = PostgresStore::open_snapshot(url).ok()?;
    match topomap_map::Map::load(&store) {
        Ok(map) => {
            let frames = store.frames().unwrap();
            let added = frames.iter().filter(|f| f.added).count();
            assert_eq!(map.len(), added, "a snapshot's images and frames disagree");
            Some(map.len())
        }
        Err(e) if e.kind() == ErrorKind::Io => None,
        Err(e) => panic!("a reader could not load the map while robots wrote it: {e}"),
    }
}

/// Frames recorded per track, as a reader sees them (empty while the map does not exist yet or
/// the server is away).
fn frames_per_track(url: &str) -> HashMap<String, usize> {
    let mut counts = HashMap::new();
    if let Ok(store) = PostgresStore::open_read_only(url)
        && let Ok(frames) = store.frames()
    {
        for f in frames {
            *counts.entry(f.track).or_insert(0) += 1;
        }
    }
    counts
}

#[test]
fn fleet_of_eight_robots_builds_one_map() {
    let Some(server) = TempServer::start("fleet").expect("start the test server") else {
        assert!(
            std::env::var_os(REQUIRE).is_none(),
            "{REQUIRE} is set (CI) but: {MISSING}"
        );
        eprintln!("skipped: {MISSING}");
        return;
    };
    let url = server.url("fleet");
    let started = Instant::now();
    let mut children: Vec<Option<Child>> =
        (0..ROBOTS).map(|r| Some(spawn_robot(&url, r))).collect();
    let mut killed: Vec<(usize, usize)> = Vec::new();
    let mut restarted_at = None;
    let mut logs = Vec::new();
    let mut loads = Vec::new();
    let mut last_load = Instant::now();
    // Kill two robots once they have 40 frames each, restart the server at 700 frames in all.
    while killed.len() < KILLED.len() || restarted_at.is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(900),
            "the fleet did not reach its fault points in 15 minutes"
        );
        std::thread::sleep(Duration::from_millis(100));
        let counts = frames_per_track(&url);
        for &r in &KILLED {
            let n = counts.get(&track(r)).copied().unwrap_or(0);
            if n >= 40 && !killed.iter().any(|&(k, _)| k == r) {
                let mut child = children[r].take().unwrap();
                child.kill().unwrap();
                let (_, log) = output(child);
                logs.push(format!("robot {r} killed after {n} frames\n{log}"));
                killed.push((r, n));
                children[r] = Some(spawn_robot(&url, r));
            }
        }
        // (Once the map is set up: its config and vocabulary are stored by the first frames.)
        if last_load.elapsed() > Duration::from_millis(500)
            && counts.values().sum::<usize>() >= 50
            && let Some(n) = load_snapshot(&url)
        {
            loads.push(n);
            last_load = Instant::now();
        }
        let total: usize = counts.values().sum();
        if restarted_at.is_none() && total >= 700 {
            server.restart().unwrap();
            restarted_at = Some(total);
        }
    }
    for child in children.iter_mut() {
        let (ok, log) = output(child.take().unwrap());
        assert!(ok, "a robot failed:\n{log}");
        logs.push(log);
    }
    let fleet_seconds = started.elapsed().as_secs_f64();
    eprintln!(
        "a reader loaded the map {} times while the robots wrote: {loads:?} images",
        loads.len()
    );
    assert!(
        loads.len() >= 2,
        "the reader loaded the map only {} times",
        loads.len()
    );
    let stats: Vec<&str> = logs
        .iter()
        .flat_map(|l| l.lines())
        .filter_map(|l| l.find("FLEET").map(|i| &l[i..]))
        .collect();
    eprintln!(
        "fleet: {ROBOTS} robots x {FRAMES} frames in {fleet_seconds:.1} s; killed {killed:?} \
         (robot, frames recorded); server restarted at {restarted_at:?} frames\n{}",
        stats.join("\n")
    );
    assert_eq!(
        stats.len(),
        ROBOTS,
        "every robot finished:\n{}",
        logs.join("\n")
    );

    let map = PostgresStore::open_read_only(&url).unwrap();
    let frames = map.frames().unwrap();
    let routes: Vec<Vec<Extracted>> = (0..ROBOTS).map(route).collect();
    // Nothing lost, nothing duplicated, nothing reordered within a robot's route.
    assert_eq!(frames.len(), ROBOTS * FRAMES);
    for (r, route) in routes.iter().enumerate() {
        let names: Vec<&str> = frames
            .iter()
            .filter(|f| f.track == track(r))
            .map(|f| f.name.as_str())
            .collect();
        let want: Vec<&str> = route.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, want, "robot {r}'s frames");
    }
    // Nothing misattributed: an image holds the features of the frame of its name.
    let by_name: HashMap<&str, &Extracted> = routes
        .iter()
        .flatten()
        .map(|f| (f.name.as_str(), f))
        .collect();
    let images = map.images().unwrap();
    let added: Vec<&str> = frames
        .iter()
        .filter(|f| f.added)
        .map(|f| f.name.as_str())
        .collect();
    assert_eq!(
        images.iter().map(|i| i.name.as_str()).collect::<Vec<_>>(),
        added
    );
    for im in &images {
        let stored = map.features(im.id).unwrap();
        let frame = by_name[im.name.as_str()];
        assert_eq!(
            stored.descriptors(),
            frame.features.descriptors(),
            "{}",
            im.name
        );
        assert_eq!(
            stored.keypoints(),
            frame.features.keypoints(),
            "{}",
            im.name
        );
    }
    // The robots used each other's places.
    let owner: HashMap<u32, &str> = frames
        .iter()
        .filter(|f| f.added)
        .map(|f| (f.node, f.track.as_str()))
        .collect();
    let edges = map.edges().unwrap();
    let across = edges.iter().filter(|e| owner[&e.a] != owner[&e.b]).count();
    let matched_across = frames
        .iter()
        .filter(|f| !f.added && owner[&f.node] != f.track)
        .count();
    eprintln!(
        "map: {} nodes, {} edges ({across} between robots), {matched_across} frames matched \
         another robot's node",
        images.len(),
        edges.len()
    );
    assert!(across > 0 && matched_across > 0);

    // One builder replaying the frames in the server's order builds the same map.
    let t = Instant::now();
    let mut replay = SqliteStore::in_memory().unwrap();
    for key in map.names(Named::Meta).unwrap() {
        replay
            .set_meta(&key, &map.meta(&key).unwrap().unwrap())
            .unwrap();
    }
    for name in map.names(Named::Blobs).unwrap() {
        replay
            .put_blob(&name, &map.blob(&name).unwrap().unwrap())
            .unwrap();
    }
    {
        let mut one = OnlineBuilder::new(&mut replay, &config(), &[]).unwrap();
        for f in &frames {
            let outcome = one.push_as(&f.track, by_name[f.name.as_str()]).unwrap();
            let (node, was_added) = match outcome {
                FrameOutcome::Added { id, .. } => (id, true),
                FrameOutcome::Matched { node, .. } => (node, false),
            };
            assert_eq!((node, was_added), (f.node, f.added), "frame {}", f.name);
        }
        assert_eq!(one.conflicts(), 0);
    }
    eprintln!("replay by one builder: {:.1} s", t.elapsed().as_secs_f64());
    compare(&map, &replay).unwrap();
}
