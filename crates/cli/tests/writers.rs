//! Many writers on one map file: concurrent `topomap build` runs (batch, and `--online` on
//! disjoint folders) on one new map. A map has one writer at a time: every run either builds
//! the map or is refused with a message naming the other writer, and the map that results is
//! record for record the map of the same successful runs made one after another.
//!
//! `TOPOMAP_WRITER_RUNS` sets the number of rounds (default 3; the measurement used 100).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use topomap_map::{MapStore, SqliteStore};

fn rounds() -> usize {
    std::env::var("TOPOMAP_WRITER_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3)
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_topomap"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// One finished run: its index, exit code, stderr.
struct Done {
    index: usize,
    code: Option<i32>,
    stderr: String,
}

/// Waits for every child; returns them in the order they finished.
fn wait_all(children: Vec<Child>) -> Vec<Done> {
    let mut pending: Vec<(usize, Child)> = children.into_iter().enumerate().collect();
    let mut done = Vec::new();
    let t = Instant::now();
    while !pending.is_empty() {
        let mut i = 0;
        while i < pending.len() {
            if pending[i].1.try_wait().unwrap().is_some() {
                let (index, child) = pending.remove(i);
                let out = child.wait_with_output().unwrap();
                done.push(Done {
                    index,
                    code: out.status.code(),
                    stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
                });
            } else {
                i += 1;
            }
        }
        assert!(t.elapsed() < Duration::from_secs(600), "writers hang");
        std::thread::sleep(Duration::from_millis(5));
    }
    done
}

/// A refused writer's message: it names the map and says it is in use (or, when it came after
/// the winner had finished, that the batch map is not new).
fn assert_refused(d: &Done, map: &Path) {
    assert_eq!(d.code, Some(1), "run {}: {}", d.index, d.stderr);
    assert!(d.stderr.starts_with("topomap: error: "), "{}", d.stderr);
    assert!(d.stderr.contains(s(map)), "{}", d.stderr);
    assert!(
        d.stderr.contains("in use by another writer")
            || d.stderr.contains("already holds")
            || d.stderr.contains("build in progress"),
        "run {}: {}",
        d.index,
        d.stderr
    );
    assert!(!d.stderr.contains("panicked"), "{}", d.stderr);
}

fn render_set(dir: &Path, poses: &[(String, topomap_sim::pose::Pose2)]) {
    render_all(&office(), poses, dir);
}

#[test]
fn concurrent_batch_builds_leave_one_builder_and_its_map() {
    let tmp = TempDir::new("writers-batch");
    let images = tmp.path().join("images");
    let poses: Vec<_> = survey_poses().into_iter().take(8).collect();
    render_set(&images, &poses);
    let build = |map: &Path| build_args(&images, map, false);
    let reference = tmp.path().join("reference.sqlite");
    let args = build(&reference);
    let args = strs(&args);
    let out = topomap(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let want = map_records(&reference);
    assert_eq!(want.0.len(), 8);
    assert!(!want.1.is_empty());

    let (mut refused, mut busy) = (0, 0);
    for round in 0..rounds() {
        let map = tmp.path().join(format!("map{round}.sqlite"));
        let args = build(&map);
        let args = strs(&args);
        let children: Vec<Child> = (0..3).map(|_| spawn(&args)).collect();
        let done = wait_all(children);
        let winners: Vec<&Done> = done.iter().filter(|d| d.code == Some(0)).collect();
        assert_eq!(
            winners.len(),
            1,
            "round {round}: one build makes the map: {:?}",
            done.iter()
                .map(|d| (&d.code, &d.stderr))
                .collect::<Vec<_>>()
        );
        for d in done.iter().filter(|d| d.code != Some(0)) {
            assert_refused(d, &map);
            refused += 1;
            busy += usize::from(d.stderr.contains("in use by another writer"));
        }
        assert_eq!(
            map_records(&map),
            want,
            "round {round}: the map is the reference's"
        );
        SqliteStore::open_read_only(&map)
            .unwrap()
            .verify_integrity()
            .unwrap();
    }
    eprintln!(
        "{} rounds of 3 concurrent batch builds: {refused} refused ({busy} while the winner wrote)",
        rounds()
    );
}

#[test]
fn concurrent_online_builds_never_misattribute() {
    let tmp = TempDir::new("writers-online");
    let all = survey_poses();
    let folders: Vec<PathBuf> = (0..3)
        .map(|k| {
            let dir = tmp.path().join(format!("robot{k}"));
            // Disjoint frames: robot k takes every third pose of the survey.
            let poses: Vec<_> = all.iter().skip(k).step_by(3).cloned().collect();
            render_set(&dir, &poses);
            dir
        })
        .collect();
    let build = |dir: &Path, map: &Path| build_args(dir, map, true);
    let mut refused = 0;
    for round in 0..rounds() {
        let map = tmp.path().join(format!("map{round}.sqlite"));
        let arg_sets: Vec<Vec<String>> = folders.iter().map(|d| build(d, &map)).collect();
        let children: Vec<Child> = arg_sets
            .iter()
            .map(|a| spawn(&a.iter().map(String::as_str).collect::<Vec<_>>()))
            .collect();
        let done = wait_all(children);
        let winners: Vec<&Done> = done.iter().filter(|d| d.code == Some(0)).collect();
        assert!(!winners.is_empty(), "round {round}: some robot builds");
        for d in done.iter().filter(|d| d.code != Some(0)) {
            assert_refused(d, &map);
            refused += 1;
        }
        // The same successful runs one after another, in the order they finished, into a new map.
        let reference = tmp.path().join(format!("reference{round}.sqlite"));
        for w in &winners {
            let args = build(&folders[w.index], &reference);
            let args = strs(&args);
            let out = topomap(&args);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        assert_eq!(
            map_records(&map),
            map_records(&reference),
            "round {round}: robots {:?} succeeded; the shared map is theirs in turn",
            winners.iter().map(|w| w.index).collect::<Vec<_>>()
        );
    }
    eprintln!(
        "{} rounds of 3 concurrent online builds: {refused} refused",
        rounds()
    );
}

#[test]
fn a_reader_of_a_map_under_construction_hears_build_in_progress() {
    let tmp = TempDir::new("writers-reader");
    let map = tmp.path().join("map.sqlite");
    // Hold the writer lock as a build would, from this process.
    let writer = SqliteStore::create(&map).unwrap();
    let image = tmp.path().join("query.png");
    render_to(&office(), &survey_poses()[0].1, &image);
    let out = topomap(&["--json", "localize", "--map", s(&map), "--image", s(&image)]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["error"]["kind"], "busy", "{v}");
    assert_eq!(v["error"]["input"], s(&map), "{v}");
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("being built"),
        "{v}"
    );
    // A second writer is refused at once, naming this process.
    let out = topomap(&["cluster", "--map", s(&map), "--auto"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("in use by another writer"), "{err}");
    assert!(
        err.contains(&format!("process {}", std::process::id())),
        "{err}"
    );
    // Readers of the lib hear "being built" for a map without a config.
    let reader = SqliteStore::open_read_only(&map).unwrap();
    let e = topomap_map::Map::load(&reader).err().unwrap();
    assert_eq!(
        topomap_traits::HasErrorKind::kind(&e),
        topomap_traits::ErrorKind::Busy,
        "{e}"
    );
    assert!(e.message().contains("being built"), "{e}");
    drop(reader);
    writer.close().unwrap();
    // Once the writer is gone, the same reader is told the map is unfinished, not busy.
    let reader = SqliteStore::open_read_only(&map).unwrap();
    let e = topomap_map::Map::load(&reader).err().unwrap();
    assert_eq!(
        topomap_traits::HasErrorKind::kind(&e),
        topomap_traits::ErrorKind::CorruptData,
        "{e}"
    );
}

#[test]
fn a_live_map_is_backed_up_into_one_consistent_file() {
    let tmp = TempDir::new("writers-backup");
    let images = tmp.path().join("images");
    let poses: Vec<_> = survey_poses().into_iter().take(6).collect();
    render_set(&images, &poses);
    let map = tmp.path().join("map.sqlite");
    let online = build_args(&images, &map, true);
    let online = strs(&online);
    let out = topomap(&online);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // While a writer holds the map, a backup still reads it.
    let writer = SqliteStore::open(&map).unwrap();
    let copy = tmp.path().join("copy.sqlite");
    let v = topomap_json(&["backup", "--map", s(&map), "--to", s(&copy)]);
    drop(writer);
    assert!(v["images"].as_u64().unwrap() >= 1, "{v}");
    assert!(!tmp.path().join("copy.sqlite-wal").exists());
    assert_eq!(map_records(&copy), map_records(&map));
    let store = SqliteStore::open_read_only(&copy).unwrap();
    store.verify_integrity().unwrap();
    assert_eq!(store.frames().unwrap().len(), poses.len());
    drop(store);
    // Never onto an existing file, the map included.
    let before = std::fs::read(&map).unwrap();
    for target in [&copy, &map] {
        let out = topomap(&["backup", "--map", s(&map), "--to", s(target)]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(err.contains("exists"), "{err}");
    }
    assert_eq!(std::fs::read(&map).unwrap(), before);
}
